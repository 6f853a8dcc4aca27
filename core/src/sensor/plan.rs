//! Which rows, columns and disparities the next frame matches: after a measured frame only a
//! window around the rows its freeze line gives, the columns its section took and the heights
//! it saw; after a miss (and the first frame after lock-on) the whole frame.

use core::ops::Range;

use crate::profile::section::{Outcome, Scene, STEPS_BACK, STEP_BACK_MM};
use crate::profile::Pool;
use crate::wire::Status;

/// Rows matched above a window's first section row for the matcher's semi-global paths from
/// above to settle. With the window drawn around the rows the section's points came from, 4
/// and 12 rows changed a lap fillet's measures (legs 0.1 to 0.4 mm wider on a held-out
/// session), 24 and 40 gave the measures of a window reaching 40 rows further up.
pub const WARM_ROWS: usize = 24;
/// Rows of margin on each side of a window for the freeze line's drift between frames.
pub const WINDOW_MARGIN: usize = 6;
/// Rows of margin around the last pool in which a window frame's left view is rectified too.
pub const POOL_MARGIN: usize = 24;
/// Columns of margin on each side of a window's columns, for the bead's drift between frames
/// and the semi-global paths to settle.
pub const COLUMN_MARGIN: usize = 24;

/// The rows, columns and disparities a window frame works on.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Window {
    /// Rows band-matched.
    pub matched: Range<usize>,
    /// The first rows of `matched` that are there only for the semi-global paths from above
    /// to settle ([`WARM_ROWS`], fewer at the image's top): their disparities are not
    /// selected ([`StereoMatcher::set_warm_rows`](crate::pipeline::StereoMatcher::set_warm_rows)).
    pub warm: usize,
    /// Rows whose left view is rectified: the matched rows and the last pool's with a margin.
    pub left: Range<usize>,
    /// Columns band-matched.
    pub columns: Range<usize>,
    /// Disparities searched ([`band::window_num`](crate::sensor::band::window_num)).
    pub num: u16,
}

impl Window {
    /// Whether `pool` reaches the edge of the rectified rows (inside a frame `height` tall), so
    /// its visible length is not known.
    ///
    /// ```
    /// use weldstereo_core::profile::{Pool, Travel};
    /// use weldstereo_core::sensor::plan::Window;
    /// let w = Window { matched: 100..140, warm: 24, left: 80..160, columns: 0..640, num: 32 };
    /// let pool = |rows| Pool { rows, centre_rows: rows, width_px: 9, column: 300.0, travel: Travel::BeadBelow };
    /// assert!(w.clips(&pool((80, 120)), 480));
    /// assert!(!w.clips(&pool((90, 120)), 480));
    /// ```
    pub fn clips(&self, pool: &Pool, height: usize) -> bool {
        (self.left.start > 0 && pool.rows.0 as usize <= self.left.start)
            || (self.left.end < height && pool.rows.1 as usize + 1 >= self.left.end)
    }
}

/// The window the next frame's section needs after a frame that gave `out`: the section and its
/// step-back range from this freeze line, a margin for the pool's drift, [`WARM_ROWS`] above,
/// and the columns of [`columns`]. `behind_mm` is the section's distance behind the freeze
/// line, `num` the disparities the window searches.
pub fn next_window(scene: &Scene, out: &Outcome, behind_mm: f32, num: u16) -> Option<Window> {
    let pool = out.pool?;
    let height = scene.size.1;
    // A section that did not step back is matched one step further at most: a section that
    // steps back further misses and the next frame is whole. One that stepped back keeps
    // every step (the glare that hid its toe is still there).
    let steps = if out.flags.contains(Status::MOVED_BACK) {
        STEPS_BACK
    } else {
        1
    };
    let far = behind_mm + steps as f32 * STEP_BACK_MM;
    let (lo, hi) = scene.profile_rows(&pool, behind_mm, far)?;
    let (lo, hi) = (lo as usize, hi as usize);
    // The cross-sections draw on rows around their profile rows as this frame's points did;
    // the margin lets a surface that rises or sinks between frames in.
    let (before, after) = match (&out.point_rows, out.profile_row) {
        (Some(r), Some(p)) => (
            (p as usize).saturating_sub(r.start),
            r.end.saturating_sub(p as usize + 1),
        ),
        _ => (0, 0),
    };
    let wanted = lo.saturating_sub(before + WINDOW_MARGIN);
    let start = wanted.saturating_sub(WARM_ROWS);
    let end = (hi + after + WINDOW_MARGIN + 1).min(height);
    // The left view is rectified over the pool too, which the freeze line comes from.
    let (first, last) = (pool.rows.0 as usize, pool.rows.1 as usize);
    let left =
        start.min(first.saturating_sub(POOL_MARGIN))..end.max((last + POOL_MARGIN + 1).min(height));
    Some(Window {
        matched: start..end,
        warm: wanted - start,
        left,
        columns: columns(scene.size.0, out, num),
        num,
    })
}

/// The columns the next frame's section needs: those of this frame's section points within
/// [`SIDE_MM`](crate::profile::section::SIDE_MM) of the bead, [`COLUMN_MARGIN`] more on each
/// side and, on the left, the band's disparities, where the matcher gives nothing. All `width`
/// columns when the section gave none.
///
/// ```
/// use weldstereo_core::profile::section::Outcome;
/// use weldstereo_core::sensor::plan::columns;
/// let out = Outcome { section_columns: Some(200..300), ..Outcome::default() };
/// assert_eq!(columns(640, &out, 48), 128..324);
/// assert_eq!(columns(640, &Outcome::default(), 48), 0..640);
/// ```
pub fn columns(width: usize, out: &Outcome, band_num: u16) -> Range<usize> {
    let Some(c) = out.section_columns.clone().filter(|c| !c.is_empty()) else {
        return 0..width;
    };
    let left = usize::from(band_num) + COLUMN_MARGIN;
    c.start.saturating_sub(left)..(c.end + COLUMN_MARGIN).min(width)
}

/// `columns` inside `0..width`, cut to at most `most` columns around their middle.
///
/// ```
/// use weldstereo_core::sensor::plan::within;
/// assert_eq!(within(100..500, 200, 640), 200..400);
/// assert_eq!(within(300..320, 200, 640), 300..320);
/// assert_eq!(within(0..640, 1000, 640), 0..640);
/// ```
pub fn within(columns: Range<usize>, most: usize, width: usize) -> Range<usize> {
    let (start, end) = (columns.start.min(width), columns.end.min(width));
    if end.saturating_sub(start) <= most {
        return start..end.max(start);
    }
    around((start + end) / 2, most, width)
}

/// `most` columns around column `middle`, moved inside `0..width` (all of them when `most` is
/// wider).
///
/// ```
/// use weldstereo_core::sensor::plan::around;
/// assert_eq!(around(300, 200, 640), 200..400);
/// assert_eq!(around(600, 200, 640), 440..640);
/// assert_eq!(around(10, 1000, 640), 0..640);
/// ```
pub fn around(middle: usize, most: usize, width: usize) -> Range<usize> {
    let most = most.min(width);
    let first = middle.saturating_sub(most / 2).min(width - most);
    first..first + most
}
