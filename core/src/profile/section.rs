//! The cross-section behind the freeze line: where to cut it, its 3D points, and its measures.
//!
//! A [`Scene`] is the rectified left camera and the plate under it. Given the pool a
//! [`PoolTracker`] found and the band's disparities (anything that is [`Disparities`]: a whole
//! frame, or the few rows a [`RowStore`] kept as they streamed past), [`Scene::finish`] finds
//! the freeze line's point on the bead, cuts the section the set distance behind it (stepping
//! back over solid metal while a toe is hidden), gathers the 3D points of a thin slab across
//! the weld into caller-provided [`SectionStorage`], resamples them and measures them.
//!
//! A row of the image is not a cross-section: seen from behind and above, lower surfaces on
//! one row lie further forward, so the toes and an undercut's floor level with the crest are
//! seen on rows further back. The section therefore draws its points from every row that can
//! show the slab.

use super::{
    measure, measure_fillet, FilletMeasures, MeasureConfig, Measures, PlatePlane, Pool,
    PoolTracker, Section, Travel,
};
use crate::disparity::INVALID;
use crate::geometry::{Line, Plane, Reprojection};
use crate::wire::Status;
use core::ops::Range;

/// Disparities of the rectified left view, true px (the band's shift added back).
pub trait Disparities {
    /// The disparity at column `u`, row `v`; NaN where there is none (unmatched, invalid, or
    /// not kept).
    fn at(&self, u: usize, v: usize) -> f32;
}

/// A whole frame's disparities, row-major, true px, NaN = none.
///
/// ```
/// use weldstereo_core::profile::section::{Disparities, FrameDisparities};
/// let d = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
/// let frame = FrameDisparities::new(&d, 3);
/// assert_eq!(frame.at(1, 1), 5.0);
/// assert!(frame.at(3, 1).is_nan() && frame.at(0, 2).is_nan());
/// ```
#[derive(Clone, Copy, Debug)]
pub struct FrameDisparities<'a> {
    values: &'a [f32],
    width: usize,
}

impl<'a> FrameDisparities<'a> {
    /// Wrap `values`, rows of `width` pixels.
    pub fn new(values: &'a [f32], width: usize) -> Self {
        Self { values, width }
    }
}

impl Disparities for FrameDisparities<'_> {
    fn at(&self, u: usize, v: usize) -> f32 {
        if u >= self.width {
            return f32::NAN;
        }
        self.values
            .get(v * self.width + u)
            .copied()
            .unwrap_or(f32::NAN)
    }
}

/// The matcher's rows (1/16 px over the band's [`Plane`] shift), kept as they stream past in
/// caller memory of `rows x width` values, whatever the frame's height; every row not kept
/// reads as NaN. It keeps either a fixed span of rows ([`start`](Self::start): a row window
/// whose section is predicted) or, for a frame whose section is not known in advance, two
/// rings ([`start_rings`](Self::start_rings)) that a [`FrameSection`] holds around the pool's
/// two ends as the frame goes by.
///
/// ```
/// use weldstereo_core::geometry::Plane;
/// use weldstereo_core::disparity::INVALID;
/// use weldstereo_core::profile::section::{Disparities, RowStore};
/// let mut storage = [0u16; 2 * 4];
/// // Keep rows 10 and 11 of 4-pixel rows, on a band starting at 20 px.
/// let shift = Plane { a: 0.0, b: 0.0, c: 20.0 };
/// let mut store = RowStore::new(&mut storage, 4, shift);
/// store.start(10..12);
/// assert!(store.push_row(9, &[16; 4]).is_ok()); // not kept
/// assert!(store.push_row(10, &[16, 32, INVALID, 0]).is_ok());
/// assert_eq!(store.at(1, 10), 22.0);
/// assert!(store.at(2, 10).is_nan() && store.at(0, 9).is_nan() && store.at(0, 11).is_nan());
/// // A span longer than the storage keeps its first rows.
/// assert_eq!(store.start(0..5), 0..2);
/// ```
pub struct RowStore<'a> {
    storage: &'a mut [u16],
    /// The first column kept.
    first: usize,
    width: usize,
    shift: Plane,
    /// Rows offered that are kept at all.
    rows: Range<usize>,
    /// The next row of `rows` expected.
    next: usize,
    /// The rows up to just past the pool's leading edge (rings mode; no slots for a span).
    lead: Ring,
    /// The latest rows, held from just past the pool's trailing edge (a span's only ring).
    trail: Ring,
}

impl<'a> RowStore<'a> {
    /// A store of `storage.len() / width` rows of `width` pixels; disparities read back as
    /// `value / 16 + shift(u, v)`.
    pub fn new(storage: &'a mut [u16], width: usize, shift: Plane) -> Self {
        Self::with_columns(storage, 0..width, shift)
    }

    /// A store of the `columns` of each row (rows are offered whole; the other columns read as
    /// NaN), `storage.len() / columns.len()` rows.
    ///
    /// ```
    /// use weldstereo_core::geometry::Plane;
    /// use weldstereo_core::profile::section::{Disparities, RowStore};
    /// let mut storage = [0u16; 2 * 2];
    /// let mut store = RowStore::with_columns(&mut storage, 1..3, Plane { a: 0.0, b: 0.0, c: 0.0 });
    /// store.start(0..2);
    /// store.push_row(0, &[16, 32, 48, 64]).unwrap();
    /// assert_eq!((store.at(1, 0), store.at(2, 0)), (2.0, 3.0));
    /// assert!(store.at(0, 0).is_nan() && store.at(3, 0).is_nan());
    /// ```
    pub fn with_columns(storage: &'a mut [u16], columns: Range<usize>, shift: Plane) -> Self {
        Self {
            storage,
            first: columns.start,
            width: columns.len(),
            shift,
            rows: 0..0,
            next: 0,
            lead: Ring::default(),
            trail: Ring::default(),
        }
    }

    /// Rows the storage holds.
    pub fn capacity_rows(&self) -> usize {
        self.storage.len().checked_div(self.width).unwrap_or(0)
    }

    /// Start a frame that keeps `rows`, clipped to the capacity; returns the rows kept.
    pub fn start(&mut self, rows: Range<usize>) -> Range<usize> {
        let end = rows
            .end
            .min(rows.start.saturating_add(self.capacity_rows()));
        self.rows = rows.start..end.max(rows.start);
        self.next = self.rows.start;
        self.lead = Ring::default();
        self.trail = Ring::new(0, self.rows.len());
        self.rows.clone()
    }

    /// Start a frame of `rows` kept in two rings of half the capacity each: both take every
    /// row until [`hold`](Self::hold) keeps what they have.
    ///
    /// ```
    /// use weldstereo_core::geometry::Plane;
    /// use weldstereo_core::profile::section::{Disparities, RowStore};
    /// let mut storage = [0u16; 4 * 2];
    /// let mut store = RowStore::new(&mut storage, 2, Plane { a: 0.0, b: 0.0, c: 0.0 });
    /// assert_eq!(store.ring_rows(), 0);
    /// store.start_rings(0..100);
    /// assert_eq!(store.ring_rows(), 2);
    /// for v in 0..100 {
    ///     store.push_row(v, &[16 * v as u16; 2]).unwrap();
    ///     // Keep rows 9 and 10 in the first ring, and the rows from 50 on in the second.
    ///     store.hold(v >= 10, v >= 51);
    /// }
    /// assert_eq!(store.at(0, 10), 10.0);
    /// assert_eq!(store.at(1, 51), 51.0);
    /// assert!(store.at(0, 8).is_nan() && store.at(0, 52).is_nan() && store.at(0, 99).is_nan());
    /// assert!(store.holds(9) && store.holds(50) && !store.holds(11));
    /// ```
    pub fn start_rings(&mut self, rows: Range<usize>) -> Range<usize> {
        let half = self.capacity_rows() / 2;
        self.rows = rows.clone();
        self.next = rows.start;
        self.lead = Ring::new(0, half);
        self.trail = Ring::new(half, half);
        rows
    }

    /// Rows each ring holds in rings mode; 0 for a span.
    pub fn ring_rows(&self) -> usize {
        self.lead.slots
    }

    /// Hold the rings (`true`): a held ring takes no more rows and keeps those it has. The
    /// first ring, once held, stays held until the next start; the second is released by
    /// `false` and starts again from the next row.
    pub fn hold(&mut self, lead: bool, trail: bool) {
        self.lead.holding |= lead;
        self.trail.holding = trail;
    }

    /// Whether row `v` is kept.
    pub fn holds(&self, v: usize) -> bool {
        self.lead.held.contains(&v) || self.trail.held.contains(&v)
    }

    /// Set the band's shift (after a new lock-on).
    pub fn set_shift(&mut self, shift: Plane) {
        self.shift = shift;
    }

    /// Offer matcher row `v` (1/16 px, [`INVALID`] = none); kept
    /// when `v` is in the span. Rows must come in order; a row out of order is refused with
    /// its number.
    pub fn push_row(&mut self, v: usize, row: &[u16]) -> Result<(), usize> {
        if !self.rows.contains(&v) {
            return Ok(());
        }
        if v != self.next {
            return Err(v);
        }
        self.next = v + 1;
        for slot in [self.lead.take(v), self.trail.take(v)]
            .into_iter()
            .flatten()
        {
            let at = slot * self.width;
            let Some(slot) = self.storage.get_mut(at..at + self.width) else {
                return Err(v);
            };
            let row = row.get(self.first..).unwrap_or_default();
            for (s, &d) in slot
                .iter_mut()
                .zip(row.iter().chain(core::iter::repeat(&INVALID)))
            {
                *s = d;
            }
        }
        Ok(())
    }
}

impl Disparities for RowStore<'_> {
    fn at(&self, u: usize, v: usize) -> f32 {
        let Some(slot) = self.trail.slot(v).or_else(|| self.lead.slot(v)) else {
            return f32::NAN;
        };
        let Some(k) = u.checked_sub(self.first).filter(|&k| k < self.width) else {
            return f32::NAN;
        };
        self.storage
            .get(slot * self.width + k)
            .map_or(f32::NAN, |&d| self.shift.disparity_above(d, u, v))
    }
}

/// Rows kept in `slots` storage rows from row `first`: the last `slots` rows taken, until held.
#[derive(Clone, Debug, Default)]
struct Ring {
    first: usize,
    slots: usize,
    held: Range<usize>,
    holding: bool,
}

impl Ring {
    fn new(first: usize, slots: usize) -> Self {
        Self {
            first,
            slots,
            ..Self::default()
        }
    }

    /// Take row `v`, returning its storage row; a row after a gap starts the ring again.
    fn take(&mut self, v: usize) -> Option<usize> {
        if self.holding || self.slots == 0 {
            return None;
        }
        if self.held.end != v {
            self.held = v..v;
        }
        self.held.end = v + 1;
        self.held.start = self
            .held
            .start
            .max(self.held.end.saturating_sub(self.slots));
        Some(self.first + v % self.slots)
    }

    /// The storage row holding row `v`.
    fn slot(&self, v: usize) -> Option<usize> {
        self.held
            .contains(&v)
            .then(|| self.first + v % self.slots.max(1))
    }
}

/// The rectified left camera's intrinsics, px.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pinhole {
    /// Focal length.
    pub f: f32,
    /// Principal point, column.
    pub cx: f32,
    /// Principal point, row.
    pub cy: f32,
}

/// Settings of the section.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SectionConfig {
    /// Distance of the cross-section behind the freeze line, mm.
    pub behind_mm: f32,
    /// Thickness along the weld of the slab of points that makes a cross-section, mm.
    pub slab_mm: f32,
    /// Lateral spacing of the resampled profile, mm.
    pub spacing_mm: f32,
    /// Grey level from which a rectified pixel belongs to the pool.
    pub pool_level: u8,
    /// Pool pixels a row needs to count as a pool row.
    pub pool_min_px: u32,
    /// Height above the plate that marks a pixel as bead when finding the bead's side, mm.
    pub raised_mm: f32,
    /// Depth below the plate the band reaches, mm: the lowest surface a section can show.
    pub floor_mm: f32,
    /// Height above the plate the band reaches, mm: the highest surface a section can show.
    pub top_mm: f32,
}

impl Default for SectionConfig {
    fn default() -> Self {
        Self {
            behind_mm: 2.0,
            slab_mm: 1.0,
            spacing_mm: 0.1,
            pool_level: 200,
            pool_min_px: 6,
            raised_mm: 0.3,
            floor_mm: 2.0,
            top_mm: 8.0,
        }
    }
}

/// A weld along the plate's `along` axis.
pub const STRAIGHT: (f32, f32) = (0.0, 1.0);
/// Distances beyond the section (behind the freeze line) of the two rows whose centres give the
/// weld's direction, mm.
const DIRECTION_MM: (f32, f32) = (1.0, 4.0);
/// How far the section may step back from its set distance, in steps of [`STEP_BACK_MM`].
pub const STEPS_BACK: usize = 8;
/// Step of the section's retreat when a toe is hidden, mm.
pub const STEP_BACK_MM: f32 = 0.25;
/// Height above the profile row's highest point that the section's rows allow for, mm.
const SECTION_HEADROOM_MM: f32 = 0.5;
/// Rows behind the freeze line whose bead points give the freeze line's height.
const FREEZE_ROWS: i64 = 15;
/// Columns on each side of the pool's column those rows' points come from.
const FREEZE_COLUMNS: i64 = 3;
/// Most rows on each side of the profile row that a cross-section draws points from.
pub const SECTION_ROWS_MAX: usize = 160;
/// Plate kept on each side of the bead (a fillet's toe and edge) in the section's columns, mm.
pub const SIDE_MM: f32 = 8.0;
/// Fewest points a section is measured from.
const MIN_POINTS: usize = 20;
/// Reach (columns) around the pool's column in which the profile row's surface places a
/// section that has no freeze point: the pool's column, then wider where glare hides it.
const PLACE_REACH: [f32; 2] = [3.0, 20.0];

/// A point of the cross-section, mm: across and along the weld on the plate, and its height
/// above the plate.
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct SectionPoint {
    /// Across the weld.
    pub across: f32,
    /// Along the weld.
    pub along: f32,
    /// Above the plate.
    pub height: f32,
    /// The image column it was seen in.
    pub column: u32,
}

/// The caller's memory for one section: its points, and the resampled profile's bins.
pub struct SectionStorage<'a> {
    /// The slab's points; a section with more is measured from the first that fit, and
    /// [`Outcome::dropped`] counts the rest.
    pub points: &'a mut [SectionPoint],
    /// Mean height per bin.
    pub heights: &'a mut [f32],
    /// Points per bin.
    pub counts: &'a mut [u16],
}

/// The result of one frame's section.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Outcome {
    /// The pool, when found.
    pub pool: Option<Pool>,
    /// The pool's visible length (along the image columns) and width on the plate, mm.
    pub pool_mm: Option<(f32, f32)>,
    /// Row of the measured cross-section.
    pub profile_row: Option<u32>,
    /// The measures of a bead on plate.
    pub measures: Option<Measures>,
    /// The measures of a lap fillet.
    pub fillet: Option<FilletMeasures>,
    /// Bead centre from the image centre column, mm, positive to the image's right.
    pub center_offset_mm: Option<f32>,
    /// Valid 3D points on the profile row, over the columns matched.
    pub valid_fraction: f32,
    /// Rows the cross-section's points could come from (a slab's surface between the band's
    /// floor and the bead's top, with headroom).
    pub section_rows: Option<Range<usize>>,
    /// Rows the cross-section's points did come from: the first to the last that held one.
    pub point_rows: Option<Range<usize>>,
    /// Height of the profile row's highest point above the plate (0 at the least), mm.
    pub top_mm: Option<f32>,
    /// Columns of the section's points within [`SIDE_MM`] of the measured bead (or fillet).
    pub section_columns: Option<Range<usize>>,
    /// What went wrong, if anything.
    pub flags: Status,
    /// The resampled profile: its first bin's lateral position, its bin count in
    /// [`SectionStorage::heights`], and the plate line the heights are taken from.
    pub profile: Option<(f32, usize, Line)>,
    /// Slab points that did not fit in [`SectionStorage::points`].
    pub dropped: usize,
}

/// Where a cross-section is cut: `behind` mm along the weld from the freeze line's point on
/// the bead, away from the pool; its rows are found around `row`, the plate's row that far
/// behind. Without the freeze point, the surface seen at `(column, row)` places it.
#[derive(Clone, Copy, Debug)]
struct Cut {
    row: u32,
    column: f32,
    freeze: Option<[f32; 3]>,
    /// A point on the profile row at the freeze point's height: which way is away from the pool.
    away: Option<[f32; 3]>,
    behind: f32,
}

impl Cut {
    /// The section's position along the weld in `axes`.
    fn along(&self, axes: &WeldAxes) -> Option<f32> {
        let f = axes.point(self.freeze?, 0.0).along;
        let a = axes.point(self.away?, 0.0).along;
        Some(f + (a - f).signum() * self.behind)
    }
}

/// The plate's in-plane axes turned to a weld running `(lateral, along)` on them.
struct WeldAxes {
    lateral: [f32; 3],
    along: [f32; 3],
    direction: (f32, f32),
}

impl WeldAxes {
    /// A 3D point `height` mm above the plate, across and along the weld.
    fn point(&self, p: [f32; 3], height: f32) -> SectionPoint {
        let (s, t) = (dot(self.lateral, p), dot(self.along, p));
        let (ws, wt) = self.direction;
        SectionPoint {
            across: wt * s - ws * t,
            along: ws * s + wt * t,
            height,
            column: 0,
        }
    }

    /// The plate axes' `(lateral, along)` of a point `across` and `along` the weld.
    fn on_plate(&self, across: f32, along: f32) -> (f32, f32) {
        let (ws, wt) = self.direction;
        (wt * across + ws * along, -ws * across + wt * along)
    }
}

/// The rectified left camera over the plate: everything a section needs besides the frame.
#[derive(Clone, Copy, Debug)]
pub struct Scene {
    /// Disparity to 3D.
    pub reproject: Reprojection,
    /// The plate (a lap joint's lower plate).
    pub plate: PlatePlane,
    /// The rectified left camera.
    pub camera: Pinhole,
    /// Rectified frame size, px.
    pub size: (usize, usize),
    /// A lap joint's fillet rather than a bead on plate.
    pub lap: bool,
    /// Settings.
    pub cfg: SectionConfig,
}

impl Scene {
    /// Feed rectified left row `v` to the pool tracker, a row black outside `columns`
    /// ([`PoolTracker::push_pixels_in`]). `disp` gives the row's disparities when the bead's
    /// side is to be found (pixels standing above the plate); `None` when it is known already.
    pub fn track_row(
        &self,
        tracker: &mut PoolTracker,
        (row, columns): (&[u8], Range<usize>),
        v: usize,
        disp: Option<&dyn Disparities>,
    ) {
        let raised = disp.map_or(0, |d| self.raised(row, v, d));
        let (level, min) = (self.cfg.pool_level, self.cfg.pool_min_px);
        tracker.push_pixels_in(row, columns, level, raised, min);
    }

    /// Pixels of rectified row `v` that are not pool-bright and stand clearly above the plate.
    fn raised(&self, row: &[u8], v: usize, disp: &dyn Disparities) -> u32 {
        let level = self.cfg.pool_level;
        row.iter()
            .enumerate()
            .filter(|&(u, &p)| {
                p < level
                    && self
                        .reproject
                        .point(u as f32, v as f32, disp.at(u, v))
                        .is_some_and(|pt| self.plate.height(pt) > self.cfg.raised_mm)
            })
            .count() as u32
    }

    /// The frame's section from its pool (`None`: flagged `NO_POOL`) and disparities, over the
    /// matched `columns`. `travel` overrides the pool's bead side (a row window does not show
    /// the rows that decide it); without it the weld's `direction` on the plate is measured
    /// anew where the frame shows it.
    pub fn finish(
        &self,
        pool: Option<Pool>,
        disp: &dyn Disparities,
        columns: Range<usize>,
        travel: Option<Travel>,
        direction: &mut (f32, f32),
        store: &mut SectionStorage<'_>,
    ) -> Outcome {
        self.finish_with(
            pool,
            disp,
            columns,
            (travel, travel.is_none()),
            direction,
            store,
        )
    }

    /// [`finish`](Self::finish), measuring the weld's `direction` anew (where the frame shows
    /// it) when `measure` says so, whatever the `travel`.
    pub fn finish_with(
        &self,
        pool: Option<Pool>,
        disp: &dyn Disparities,
        columns: Range<usize>,
        (travel, measure): (Option<Travel>, bool),
        direction: &mut (f32, f32),
        store: &mut SectionStorage<'_>,
    ) -> Outcome {
        let columns = columns.start.min(self.size.0)..columns.end.min(self.size.0);
        let mut out = Outcome {
            pool: pool.map(|mut p| {
                p.travel = travel.unwrap_or(p.travel);
                p
            }),
            ..Outcome::default()
        };
        let Some(pool) = out.pool else {
            out.flags.insert(Status::NO_POOL);
            return out;
        };
        out.pool_mm = self.pool_size(&pool);
        let freeze = self.freeze_point(&pool, disp);
        let along = Along { disp, columns };
        // The direction needs rows 4 mm beyond the section: only whole frames show them.
        if measure {
            if let Some(d) = self.direction(&pool, freeze, &along, store) {
                *direction = d;
            }
        }
        // The section `behind_mm` behind the freeze line; where glare or the pool's halo hides a
        // toe there, step back over solid metal until both toes are seen.
        for k in 0..=STEPS_BACK {
            let behind = self.cfg.behind_mm + k as f32 * STEP_BACK_MM;
            let Some(cut) = self.cut(&pool, behind, freeze) else {
                break;
            };
            let mut attempt = Outcome {
                pool: out.pool,
                pool_mm: out.pool_mm,
                profile_row: Some(cut.row),
                ..Outcome::default()
            };
            self.measure_cut(cut, &along, &mut attempt, *direction, store);
            let hidden = attempt.flags.contains(Status::TOE_HIDDEN);
            if !hidden || k == STEPS_BACK {
                if k > 0 && !hidden {
                    attempt.flags.insert(Status::MOVED_BACK);
                }
                return attempt;
            }
        }
        out.flags.insert(Status::NO_PROFILE_ROW);
        out
    }

    /// The rows `[behind, far]` mm behind the freeze line span: the rows a section between
    /// those distances is cut at, in image order.
    pub fn profile_rows(&self, pool: &Pool, behind: f32, far: f32) -> Option<(u32, u32)> {
        let (a, b) = (
            self.profile_row(pool, behind)?,
            self.profile_row(pool, far)?,
        );
        Some((a.min(b), a.max(b)))
    }

    /// Rows from a pool's edge, towards the pool and away from it, that a section (at its set
    /// distance, stepped back, or a weld direction's second row) can draw on for surfaces
    /// between the band's floor and top, with [`RING_MARGIN_ROWS`] more on each side: the
    /// most for an edge on any eighth of the image's rows, either way round, and a freeze
    /// point at the floor, on the plate, or half or all the way up to the top; for a weld
    /// running in `direction` (`(lateral, along)` on the plate) or [`RING_TURN`] either side of
    /// it. A weld askew of the image's columns draws on more rows: its section's slab crosses
    /// the rows diagonally out to the image's sides.
    pub fn ring_reach(&self, direction: (f32, f32)) -> (usize, usize) {
        let (far, directions) = (self.far_reach(), turned(direction));
        let h = self.size.1;
        let (mut pool_side, mut bead_side) = (0, 0);
        for edge in (1..8).map(|k| k * h / 8) {
            for travel in [Travel::BeadBelow, Travel::BeadAbove] {
                let (towards, away) = self.reach_at(edge, travel, &directions, far);
                pool_side = pool_side.max(towards);
                bead_side = bead_side.max(away);
            }
        }
        (pool_side + RING_MARGIN_ROWS, bead_side + RING_MARGIN_ROWS)
    }

    /// The rows a whole frame's section can draw on when its pool is `pool`'s (the frame before
    /// saw it; its edge may move `margin` rows): as [`ring_reach`](Self::ring_reach) for that
    /// pool's freeze edge and bead side only.
    ///
    /// ```
    /// # use weldstereo_core::profile::section::{Scene, SectionConfig, Pinhole, STRAIGHT};
    /// # use weldstereo_core::profile::{Pool, PlatePlane, Travel};
    /// # use weldstereo_core::geometry::Reprojection;
    /// # let q = [[1.0, 0.0, 0.0, -320.0], [0.0, 1.0, 0.0, -240.0], [0.0, 0.0, 0.0, 800.0], [0.0, 0.0, 0.02, 0.0]];
    /// # let plate = PlatePlane { normal: [0.0, 0.0, -1.0], offset: -165.0 };
    /// # let camera = Pinhole { f: 800.0, cx: 320.0, cy: 240.0 };
    /// # let reproject = Reprojection::new(q).unwrap();
    /// # let scene = Scene { reproject, plate, camera, size: (640, 480), lap: false, cfg: SectionConfig::default() };
    /// let pool = Pool { rows: (150, 200), centre_rows: (150, 200), width_px: 60, column: 320.0, travel: Travel::BeadBelow };
    /// let span = scene.section_span(&pool, STRAIGHT, 6);
    /// let (pool_side, bead_side) = scene.ring_reach(STRAIGHT);
    /// assert!(span.start < 200 && span.end > 200);
    /// assert!(span.len() <= pool_side + bead_side + 1 + 12, "{span:?}");
    /// ```
    pub fn section_span(&self, pool: &Pool, direction: (f32, f32), margin: usize) -> Range<usize> {
        let (far, directions) = (self.far_reach(), turned(direction));
        let edge = pool.freeze_row() as usize;
        let (towards, away) = self.reach_at(edge, pool.travel, &directions, far);
        let (towards, away) = (
            towards + RING_MARGIN_ROWS + margin,
            away + RING_MARGIN_ROWS + margin,
        );
        let (before, after) = match pool.travel {
            Travel::BeadBelow => (towards, away),
            Travel::BeadAbove => (away, towards),
        };
        edge.saturating_sub(before)..(edge + after + 1).min(self.size.1)
    }

    /// The farthest behind the freeze line a whole frame's section draws on, mm: its step-back
    /// range, or the rows the weld's direction is measured on.
    fn far_reach(&self) -> f32 {
        self.cfg.behind_mm + (STEPS_BACK as f32 * STEP_BACK_MM).max(DIRECTION_MM.1)
    }

    /// The most rows towards the pool and away from it that a section from a pool edge at row
    /// `edge` draws on, for welds running in `directions`, `behind_mm` to `far` mm behind.
    fn reach_at(
        &self,
        edge: usize,
        travel: Travel,
        directions: &[(f32, f32)],
        far: f32,
    ) -> (usize, usize) {
        let cfg = &self.cfg;
        let (mut pool_side, mut bead_side) = (0, 0);
        for axes in directions.iter().map(|&d| self.axes(d)) {
            let heights = [-cfg.floor_mm, 0.0, cfg.top_mm / 2.0, cfg.top_mm];
            for (behind, freeze) in [cfg.behind_mm, far]
                .into_iter()
                .flat_map(|b| heights.map(|h| (b, h)))
            {
                let Some(rows) = self.rows_behind(edge, travel, (behind, freeze), &axes) else {
                    continue;
                };
                let (before, after) = (
                    edge.saturating_sub(rows.start),
                    rows.end.saturating_sub(edge + 1),
                );
                let (towards, away) = match travel {
                    Travel::BeadBelow => (before, after),
                    Travel::BeadAbove => (after, before),
                };
                pool_side = pool_side.max(towards);
                bead_side = bead_side.max(away);
            }
        }
        (pool_side, bead_side)
    }

    /// The rows of a section `behind` mm behind a pool's `edge` row at the image's middle
    /// column, its freeze point `freeze` mm above the plate, for surfaces up to the band's top.
    fn rows_behind(
        &self,
        edge: usize,
        travel: Travel,
        (behind, freeze): (f32, f32),
        axes: &WeldAxes,
    ) -> Option<Range<usize>> {
        let column = self.size.0 as f32 / 2.0;
        let pool = Pool {
            rows: (edge as u32, edge as u32),
            centre_rows: (edge as u32, edge as u32),
            width_px: 0,
            column,
            travel,
        };
        let freeze = self.at_height(column, edge as f32, freeze);
        let cut = self.cut(&pool, behind, freeze)?;
        let at = cut.along(axes)?;
        Some(self.section_rows(cut.row as usize, at, axes, self.cfg.top_mm))
    }

    /// Where the ray through rectified left pixel `(u, v)` meets the plane `h` mm above the
    /// plate.
    fn at_height(&self, u: f32, v: f32, h: f32) -> Option<[f32; 3]> {
        let c = self.camera;
        let dir = [(u - c.cx) / c.f, (v - c.cy) / c.f, 1.0];
        let along = dot(self.plate.normal, dir);
        if along.abs() < 1e-9 {
            return None;
        }
        let t = (self.plate.offset + h) / along;
        (t > 0.0).then(|| [dir[0] * t, dir[1] * t, dir[2] * t])
    }

    /// Where the ray through rectified left pixel `(u, v)` meets the plate.
    fn on_plate(&self, u: f32, v: f32) -> Option<[f32; 3]> {
        self.at_height(u, v, 0.0)
    }

    /// The plate's in-plane axes (lateral: the camera's x laid on the plate; along: normal x
    /// lateral) turned to a weld running in `direction`.
    fn axes(&self, direction: (f32, f32)) -> WeldAxes {
        let (n, l) = (self.plate.normal, self.plate.lateral());
        let along = [
            n[1] * l[2] - n[2] * l[1],
            n[2] * l[0] - n[0] * l[2],
            n[0] * l[1] - n[1] * l[0],
        ];
        WeldAxes {
            lateral: l,
            along,
            direction,
        }
    }

    /// The first row `behind_mm` behind the freeze line, on the bead's side.
    fn profile_row(&self, pool: &Pool, behind_mm: f32) -> Option<u32> {
        let freeze = pool.freeze_row();
        let origin = self.on_plate(pool.column, freeze as f32)?;
        let step: i64 = match pool.travel {
            Travel::BeadBelow => 1,
            Travel::BeadAbove => -1,
        };
        let mut r = i64::from(freeze);
        loop {
            r += step;
            if r < 1 || r >= self.size.1 as i64 - 1 {
                return None;
            }
            let p = self.on_plate(pool.column, r as f32)?;
            if distance(p, origin) >= behind_mm {
                return Some(r as u32);
            }
        }
    }

    /// The pool's length (first to last row, at its mean column) and width (its widest row's
    /// pixels, at its middle row) on the plate, mm.
    fn pool_size(&self, pool: &Pool) -> Option<(f32, f32)> {
        let (first, last) = (pool.rows.0 as f32, pool.rows.1 as f32);
        let length = distance(
            self.on_plate(pool.column, first)?,
            self.on_plate(pool.column, last)?,
        );
        let (mid, half) = ((first + last) / 2.0, pool.width_px as f32 / 2.0);
        let width = distance(
            self.on_plate(pool.column - half, mid)?,
            self.on_plate(pool.column + half, mid)?,
        );
        Some((length, width))
    }

    /// The freeze line's point on the bead: the ray through the pool's trailing edge at its
    /// column, met at the height of the solid bead just behind it (the pool itself is glare,
    /// unmatched). `None` when too little of the bead there was matched.
    fn freeze_point(&self, pool: &Pool, disp: &dyn Disparities) -> Option<[f32; 3]> {
        const MOST: usize = (FREEZE_ROWS as usize) * (2 * FREEZE_COLUMNS as usize + 1);
        let (w, h) = (self.size.0 as i64, self.size.1 as i64);
        let freeze = i64::from(pool.freeze_row());
        let step = match pool.travel {
            Travel::BeadBelow => 1,
            Travel::BeadAbove => -1,
        };
        let column = libm::roundf(pool.column) as i64;
        let mut heights = [0f32; MOST];
        let mut n = 0;
        for r in (1..=FREEZE_ROWS)
            .map(|k| freeze + step * k)
            .filter(|r| (0..h).contains(r))
        {
            for u in
                (column - FREEZE_COLUMNS..=column + FREEZE_COLUMNS).filter(|u| (0..w).contains(u))
            {
                let d = disp.at(u as usize, r as usize);
                if let Some(p) = self.reproject.point(u as f32, r as f32, d) {
                    if let Some(slot) = heights.get_mut(n) {
                        *slot = self.plate.height(p);
                        n += 1;
                    }
                }
            }
        }
        let heights = heights.get_mut(..n)?;
        if heights.len() < 5 {
            return None;
        }
        heights.sort_unstable_by(f32::total_cmp);
        let top = *heights.get(heights.len() / 2)?;
        self.at_height(pool.column, freeze as f32, top)
    }

    /// Where to cut the section `behind` mm behind the freeze line (seen at `freeze`).
    fn cut(&self, pool: &Pool, behind: f32, freeze: Option<[f32; 3]>) -> Option<Cut> {
        let row = self.profile_row(pool, behind)?;
        // At the freeze point's height: seen from low, the plate under the profile row can lie
        // nearer the pool than the crest at the freeze line.
        let height = freeze.map_or(0.0, |p| dot(self.plate.normal, p) - self.plate.offset);
        Some(Cut {
            row,
            column: pool.column,
            freeze,
            away: self.at_height(pool.column, row as f32, height),
            behind,
        })
    }

    /// The weld's direction on the plate from its centre on two rows behind the freeze line, as
    /// `(lateral, along)` components with `along > 0`; `None` when either row is unmeasured or
    /// the weld runs more than 45 degrees off the image's columns.
    fn direction(
        &self,
        pool: &Pool,
        freeze: Option<[f32; 3]>,
        along: &Along<'_>,
        store: &mut SectionStorage<'_>,
    ) -> Option<(f32, f32)> {
        let mut centre = |behind: f32| {
            let cut = self.cut(pool, behind, freeze)?;
            let mut probe = Outcome::default();
            self.measure_cut(cut, along, &mut probe, STRAIGHT, store)
        };
        let a = centre(self.cfg.behind_mm + DIRECTION_MM.0)?;
        let b = centre(self.cfg.behind_mm + DIRECTION_MM.1)?;
        let (ds, dt) = (b.0 - a.0, b.1 - a.1);
        let len = libm::sqrtf(ds * ds + dt * dt);
        if len.is_nan() || len <= 0.5 || ds.abs() > dt.abs() {
            return None;
        }
        let sign = dt.signum();
        Some((sign * ds / len, sign * dt / len))
    }

    /// The rows around `row` that can show a surface point `at` along the weld with a height
    /// between the band's floor and `top` mm above the plate.
    fn section_rows(&self, row: usize, at: f32, axes: &WeldAxes, top: f32) -> Range<usize> {
        let w = self.size.0 as f32 - 1.0;
        let floor = -self.cfg.floor_mm;
        let half = self.cfg.slab_mm / 2.0;
        let reaches = |r: usize| {
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for u in [0.0, w / 2.0, w] {
                for h in [floor, top] {
                    if let Some(p) = self.at_height(u, r as f32, h) {
                        let a = axes.point(p, h).along;
                        (lo, hi) = (lo.min(a), hi.max(a));
                    }
                }
            }
            lo - half <= at && at <= hi + half
        };
        let lo = row.saturating_sub(SECTION_ROWS_MAX);
        let hi = (row + SECTION_ROWS_MAX).min(self.size.1.saturating_sub(1));
        let mut reached = (lo..=hi).filter(|r| reaches(*r));
        let start = reached.next().unwrap_or(row);
        let end = reached.next_back().unwrap_or(start);
        start..end + 1
    }

    /// The 3D point of pixel `(u, v)` in `axes`, if it was matched.
    fn section_point(
        &self,
        disp: &dyn Disparities,
        axes: &WeldAxes,
        u: usize,
        v: usize,
    ) -> Option<SectionPoint> {
        let p = self.reproject.point(u as f32, v as f32, disp.at(u, v))?;
        let point = axes.point([p.x, p.y, p.z], self.plate.height(p));
        Some(SectionPoint {
            column: u32::try_from(u).unwrap_or(u32::MAX),
            ..point
        })
    }

    /// Where along the weld the surface seen on `row` near `column` lies: the median of its
    /// points within the first reach of [`PLACE_REACH`] that has any.
    fn place(&self, along: &Along<'_>, axes: &WeldAxes, row: usize, column: f32) -> Option<f32> {
        const MOST: usize = 2 * PLACE_REACH[1] as usize + 1;
        PLACE_REACH.into_iter().find_map(|reach| {
            let mut centre = [0f32; MOST];
            let mut n = 0;
            let near = along
                .columns
                .clone()
                .filter(|u| (*u as f32 - column).abs() <= reach);
            for u in near {
                if let (Some(p), Some(slot)) = (
                    self.section_point(along.disp, axes, u, row),
                    centre.get_mut(n),
                ) {
                    *slot = p.along;
                    n += 1;
                }
            }
            let centre = centre.get_mut(..n)?;
            centre.sort_unstable_by(f32::total_cmp);
            centre.get(centre.len() / 2).copied()
        })
    }

    /// Gather the section's points into `store.points`: every valid 3D point within half the
    /// slab's thickness along the weld of the surface point seen at `(column, row)` (the
    /// bead's centre line, or a fillet face's middle), from as many rows as reach it. Returns
    /// the points kept, or `None` when nothing places the section.
    fn gather(
        &self,
        cut: &Cut,
        along: &Along<'_>,
        axes: &WeldAxes,
        out: &mut Outcome,
        store: &mut SectionStorage<'_>,
    ) -> Option<usize> {
        let row = cut.row as usize;
        let (mut seen, mut top) = (0usize, 0f32);
        for u in along.columns.clone() {
            if let Some(p) = self.section_point(along.disp, axes, u, row) {
                seen += 1;
                top = top.max(p.height);
            }
        }
        let at = match cut.along(axes) {
            Some(at) => at,
            None => self.place(along, axes, row, cut.column)?,
        };
        let rows = self.section_rows(row, at, axes, top + SECTION_HEADROOM_MM);
        let half = self.cfg.slab_mm / 2.0;
        let mut n = 0;
        let mut held = None;
        for v in rows.clone() {
            for u in along.columns.clone() {
                let Some(p) = self.section_point(along.disp, axes, u, v) else {
                    continue;
                };
                if (p.along - at).abs() > half {
                    continue;
                }
                held = Some((held.map_or(v, |(first, _)| first), v));
                match store.points.get_mut(n) {
                    Some(slot) => {
                        *slot = p;
                        n += 1;
                    }
                    None => out.dropped += 1,
                }
            }
        }
        out.valid_fraction = seen as f32 / along.columns.len().max(1) as f32;
        out.section_rows = Some(rows);
        out.point_rows = held.map(|(first, last)| first..last + 1);
        out.top_mm = Some(top);
        Some(n)
    }

    /// Section and measures at `cut`, across a weld running in `direction` (`(lateral, along)`
    /// on the plate), so a weld slanted in the image is not measured too wide either. Returns
    /// the weld's centre line point `(lateral, along)` on the plate's axes.
    fn measure_cut(
        &self,
        cut: Cut,
        along: &Along<'_>,
        out: &mut Outcome,
        direction: (f32, f32),
        store: &mut SectionStorage<'_>,
    ) -> Option<(f32, f32)> {
        let axes = self.axes(direction);
        let n = self.gather(&cut, along, &axes, out, store);
        let pts = n.and_then(|n| store.points.get(..n)).unwrap_or_default();
        if n.is_none() || pts.len() < MIN_POINTS {
            out.flags.insert(Status::TOO_FEW_POINTS);
            return None;
        }
        let spacing = self.cfg.spacing_mm;
        let lo = pts.iter().map(|p| p.across).fold(f32::INFINITY, f32::min);
        let hi = pts
            .iter()
            .map(|p| p.across)
            .fold(f32::NEG_INFINITY, f32::max);
        let bins = (libm::ceilf((hi - lo) / spacing) as usize)
            .saturating_add(1)
            .min(store.heights.len())
            .min(store.counts.len());
        let (Some(heights), Some(counts)) =
            (store.heights.get_mut(..bins), store.counts.get_mut(..bins))
        else {
            return None;
        };
        let mut section = Section::new(lo, spacing, heights, counts);
        for p in pts {
            section.add(p.across, p.height);
        }
        let bins = section.finish();
        let cfg = MeasureConfig::default();
        let measured = if self.lap {
            measure_fillet(bins, lo, spacing, &cfg).map(|m| {
                out.fillet = Some(m);
                (m.edge, m.lower, (m.toe.min(m.edge), m.toe.max(m.edge)))
            })
        } else {
            measure(bins, lo, spacing, &cfg).map(|m| {
                out.measures = Some(m);
                ((m.toes.0 + m.toes.1) / 2.0, m.plate, m.toes)
            })
        };
        let (line, plate) = match measured {
            Ok((line, plate, (a, b))) => {
                out.section_columns = columns_within(pts, (a - SIDE_MM, b + SIDE_MM));
                (line, plate)
            }
            // Unmeasured, the section has no bead to keep the columns around: the next window
            // matches all of them.
            Err(why) => {
                out.flags.insert(why.into());
                return None;
            }
        };
        let centre = self.on_plate(self.camera.cx, cut.row as f32);
        out.center_offset_mm = centre.map(|c| line - axes.point(c, 0.0).across);
        out.profile = Some((lo, bins.len(), plate));
        // The centre line's along-weld position: the mean of the points beside it.
        let (mut sum, mut count) = (0f32, 0usize);
        for p in pts.iter().filter(|p| (p.across - line).abs() < 0.5) {
            sum += p.along;
            count += 1;
        }
        (count > 0).then(|| axes.on_plate(line, sum / count as f32))
    }
}

/// Most rows a [`FrameSection`] that finds the bead's side holds back for their disparities.
pub const MAX_WAITING_ROWS: usize = 16;

/// Rows a whole frame's rings keep beyond the reach [`Scene::ring_reach`] computes, on each
/// side: for a weld slanted in the image and a pool's edge off its middle column.
pub const RING_MARGIN_ROWS: usize = 8;

/// The sine of the turn of the weld's direction, either way, from the one last measured that a
/// whole frame's rings allow for (3 degrees).
pub const RING_TURN: f32 = 0.052;

/// One frame's section stage row by row: each rectified left row goes to the pool tracker, each
/// matcher row into the [`RowStore`] (kept when in its span), and [`finish`](Self::finish) cuts
/// the section at the frame's end. Memory: the store's, a few counters and, when the bead's
/// side is to be found, the left rows waiting for their disparity rows.
///
/// A frame whose bead side is known (a row window after a measured frame) tracks each left row
/// as it comes ([`new`](Self::new)). One that must find it ([`finding_side`](Self::finding_side))
/// holds each left row until the matcher gives its disparity row, then counts the row's pixels
/// standing above the plate (the bead's side is the side whose rows stand out).
///
/// ```
/// use weldstereo_core::geometry::Plane;
/// use weldstereo_core::profile::section::*;
/// use weldstereo_core::profile::Travel;
/// use weldstereo_core::selftest::{self, WELD_BAND, WELD_HEIGHT, WELD_WIDTH as W};
/// // The self-test's weld frame: a bead below a bright pool, seen straight down.
/// let mut kept = [0u16; 40 * W];
/// let shift = Plane { a: 0.0, b: 0.0, c: WELD_BAND };
/// let store = RowStore::new(&mut kept, W, shift);
/// let mut section = FrameSection::new(selftest::weld_scene().unwrap(), store);
/// assert_eq!(section.start(40..80), 40..80);
/// let (mut left, mut disp) = ([0u8; W], [0u16; W]);
/// for v in 0..WELD_HEIGHT {
///     selftest::weld_row(v, &mut left);
///     section.push_left(v, &left);
///     for (u, d) in disp.iter_mut().enumerate() {
///         *d = selftest::weld_disparity(u, v);
///     }
///     section.push_disparity(v, &disp).unwrap();
/// }
/// let mut points = vec![SectionPoint::default(); 4096];
/// let (mut heights, mut counts) = (vec![0.0; 512], vec![0; 512]);
/// let mut storage = SectionStorage { points: &mut points, heights: &mut heights, counts: &mut counts };
/// let mut direction = STRAIGHT;
/// let out = section.finish(0..W, Some(Travel::BeadBelow), &mut direction, &mut storage);
/// let m = out.measures.unwrap(); // an 8 mm wide, 1.8 mm high bead
/// assert!((m.width - 8.0).abs() < 0.3 && (m.height - 1.8).abs() < 0.05, "{m:?}");
/// assert_eq!(out.section_rows, Some(58..71));
/// ```
pub struct FrameSection<'a> {
    scene: Scene,
    tracker: PoolTracker,
    store: RowStore<'a>,
    waiting: Option<(&'a mut [u8], [usize; MAX_WAITING_ROWS])>,
    /// Rows each ring keeps on the pool's side of its edge ([`Scene::ring_reach`]).
    pool_side: usize,
    /// The frame shows the rows that give the weld's direction (a whole frame's).
    direction: bool,
}

impl<'a> FrameSection<'a> {
    /// The stage for `scene`, keeping disparity rows in `store`, for a frame whose bead side
    /// is known.
    pub fn new(scene: Scene, store: RowStore<'a>) -> Self {
        Self {
            scene,
            tracker: PoolTracker::default(),
            store,
            waiting: None,
            pool_side: 0,
            direction: false,
        }
    }

    /// The stage for a whole frame whose bead side is known and whose section lies in the rows
    /// [`start`](Self::start) is given ([`Scene::section_span`] of the pool the frame before
    /// saw): the weld's direction is measured anew, as on a frame finding its side.
    pub fn whole(scene: Scene, store: RowStore<'a>) -> Self {
        Self {
            direction: true,
            ..Self::new(scene, store)
        }
    }

    /// The pool seen so far, on the side its rows show.
    pub fn pool(&self) -> Option<Pool> {
        self.tracker.finish()
    }

    /// The stage for a frame whose bead side is to be found: left rows wait in `rows`, whole
    /// rows of the scene's width, at most [`MAX_WAITING_ROWS`] (the matcher's latency in rows
    /// plus one is enough); the store's rings are laid out for `reach`, the scene's
    /// [`ring_reach`](Scene::ring_reach) for the weld direction last measured ([`STRAIGHT`]
    /// when none was), which also sizes the store.
    pub fn finding_side(
        scene: Scene,
        store: RowStore<'a>,
        rows: &'a mut [u8],
        reach: (usize, usize),
    ) -> Self {
        Self {
            waiting: Some((rows, [usize::MAX; MAX_WAITING_ROWS])),
            pool_side: reach.0,
            direction: true,
            ..Self::new(scene, store)
        }
    }

    /// Start a frame whose section lies in `rows`; returns the rows the store can keep. A
    /// frame finding the bead's side keeps all its rows where the store holds them, else
    /// keeps them in the store's two rings ([`RowStore::start_rings`], each best
    /// [`ring_rows`] long): one held the reach on the pool's side
    /// ([`Scene::ring_reach`]) past the pool's leading edge (a bead above the pool lies in the
    /// rows before it), the other the rest of its rows past the trailing edge (a bead below).
    pub fn start(&mut self, rows: Range<usize>) -> Range<usize> {
        self.tracker.reset();
        match &mut self.waiting {
            Some((_, tags)) => {
                tags.fill(usize::MAX);
                if self.store.capacity_rows() >= rows.len() {
                    return self.store.start(rows);
                }
                self.store.start_rings(rows)
            }
            None => self.store.start(rows),
        }
    }

    /// Rectified left row `v` (rows in order from 0).
    pub fn push_left(&mut self, v: usize, row: &[u8]) {
        self.push_left_in(v, row, 0..row.len());
    }

    /// [`push_left`](Self::push_left) of a row black outside `columns` (the rectifier's
    /// [`RectifiedRow::left_columns`](crate::rectify::RectifiedRow::left_columns)).
    pub fn push_left_in(&mut self, v: usize, row: &[u8], columns: Range<usize>) {
        let width = self.scene.size.0;
        match &mut self.waiting {
            None => self
                .scene
                .track_row(&mut self.tracker, (row, columns), v, None),
            Some((rows, tags)) => {
                let k = waiting_slot(rows.len(), width, v);
                if let (Some(slot), Some(tag)) =
                    (rows.get_mut(k * width..(k + 1) * width), tags.get_mut(k))
                {
                    for (s, &p) in slot
                        .iter_mut()
                        .zip(row.iter().chain(core::iter::repeat(&0)))
                    {
                        *s = p;
                    }
                    *tag = v;
                }
            }
        }
    }

    /// Matcher row `v`, as [`RowStore::push_row`]. Finding the bead's side, the left row `v`
    /// must still be waiting: a row the waiting rows no longer hold is refused with its number.
    pub fn push_disparity(&mut self, v: usize, row: &[u16]) -> Result<(), usize> {
        self.store.push_row(v, row)?;
        let Some((rows, tags)) = &self.waiting else {
            return Ok(());
        };
        let width = self.scene.size.0;
        let k = waiting_slot(rows.len(), width, v);
        let left = rows.get(k * width..(k + 1) * width);
        let (Some(left), Some(&tag)) = (left, tags.get(k)) else {
            return Err(v);
        };
        if tag != v {
            return Err(v);
        }
        let one = OneRow {
            row,
            v,
            shift: self.store.shift,
        };
        let all = 0..left.len();
        self.scene
            .track_row(&mut self.tracker, (left, all), v, Some(&one));
        self.hold_rings(v);
        Ok(())
    }

    /// Hold the store's rings around the pool seen up to row `v`. The trailing ring lets go
    /// when the pool's trailing edge moves on.
    fn hold_rings(&mut self, v: usize) {
        let Some(pool) = self.tracker.finish().filter(|_| self.store.ring_rows() > 0) else {
            return;
        };
        let (lead, trail) = (pool.centre_rows.0 as usize, pool.centre_rows.1 as usize);
        let after = self.store.ring_rows().saturating_sub(self.pool_side + 1);
        self.store
            .hold(v >= lead + self.pool_side, v >= trail + after);
    }

    /// The disparity rows kept so far.
    pub fn store(&self) -> &RowStore<'a> {
        &self.store
    }

    /// Replace the scene (the joint a survey found on the frame's own rows) before
    /// [`finish`](Self::finish); the store keeps its rows and their shift.
    pub fn set_scene(&mut self, scene: Scene) {
        self.scene = scene;
    }

    /// Replace the plate (a refit from the frame's own rows) before [`finish`](Self::finish).
    pub fn set_plate(&mut self, plate: PlatePlane) {
        self.scene.plate = plate;
    }

    /// The frame's section over the matched `columns`, with the bead on the `travel` side
    /// (`None`: the side the tracker found, and the weld's `direction` measured anew where the
    /// frame shows it).
    pub fn finish(
        &mut self,
        columns: Range<usize>,
        travel: Option<Travel>,
        direction: &mut (f32, f32),
        storage: &mut SectionStorage<'_>,
    ) -> Outcome {
        let pool = self.tracker.finish_toward(travel);
        let measure = self.direction || travel.is_none();
        self.scene.finish_with(
            pool,
            &self.store,
            columns,
            (travel, measure),
            direction,
            storage,
        )
    }
}

/// A weld's `direction` and the two [`RING_TURN`] either side of it.
fn turned(direction: (f32, f32)) -> [(f32, f32); 3] {
    let (s, c) = direction;
    let (ts, tc) = (RING_TURN, libm::sqrtf(1.0 - RING_TURN * RING_TURN));
    [
        direction,
        (s * tc + c * ts, c * tc - s * ts),
        (s * tc - c * ts, c * tc + s * ts),
    ]
}

/// Rows each of a whole frame's two rings ([`RowStore::start_rings`]) must hold for a
/// [`Scene::ring_reach`]: the reach on both sides of a pool's edge and the edge's row. It
/// depends on the camera, the plate, the band's heights and the weld's slant in the image, not
/// on the frame's height.
///
/// ```
/// assert_eq!(weldstereo_core::profile::section::ring_rows((20, 60)), 81);
/// ```
pub fn ring_rows(reach: (usize, usize)) -> usize {
    reach.0 + reach.1 + 1
}

/// The waiting slot of left row `v` in `len` bytes of `width`-pixel rows.
fn waiting_slot(len: usize, width: usize, v: usize) -> usize {
    v % (len / width.max(1)).clamp(1, MAX_WAITING_ROWS)
}

/// One matcher row as disparities (the rows around it read as NaN).
struct OneRow<'r> {
    row: &'r [u16],
    v: usize,
    shift: Plane,
}

impl Disparities for OneRow<'_> {
    fn at(&self, u: usize, v: usize) -> f32 {
        match self.row.get(u) {
            Some(&d) if v == self.v => self.shift.disparity_above(d, u, v),
            _ => f32::NAN,
        }
    }
}

/// A frame's disparities and the columns matched in it.
struct Along<'a> {
    disp: &'a dyn Disparities,
    columns: Range<usize>,
}

/// The image columns of the points lying `across` within `range`, `None` when none does.
fn columns_within(pts: &[SectionPoint], range: (f32, f32)) -> Option<Range<usize>> {
    let inside = pts
        .iter()
        .filter(|p| (range.0..=range.1).contains(&p.across));
    let (lo, hi) = inside.fold((u32::MAX, 0), |(lo, hi), p| {
        (lo.min(p.column), hi.max(p.column))
    });
    (lo <= hi).then(|| lo as usize..hi as usize + 1)
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    libm::sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
}
