//! The weld pipeline on whole frames: plate lock-on (and, to come, band matching and the bead
//! profile), driving the core stage by stage.

use crate::calib::Calibration;
use crate::calib::DEFAULT_GRID_LOG2;
use crate::frame::FrameMatcher;
use crate::image_io::Grey;
use crate::rectify::FrameRectifier;
use crate::Error;
use weldstereo_core::aggregate::Aggregation;
use weldstereo_core::disparity::INVALID;
use weldstereo_core::geometry::{fit_plane_robust, Plane, Reprojection};
use weldstereo_core::lockon::survey::{self, plate_plane, Samples};
use weldstereo_core::lockon::{Lock, LockOn, LockOnConfig};
use weldstereo_core::profile::levels::{Level, Levels};
use weldstereo_core::profile::section::{
    ring_rows, Disparities, FrameDisparities, FrameSection, Outcome, Pinhole, RowStore, Scene,
    SectionConfig, SectionPoint, SectionStorage, STEPS_BACK, STEP_BACK_MM, STRAIGHT,
};
use weldstereo_core::profile::smooth::{Shape, Smoother};
use weldstereo_core::profile::{FilletMeasures, Measures, PlatePlane, Pool, PoolTracker, Travel};
use weldstereo_core::rectify::RectifiedRow;
use weldstereo_core::wire::Status;
use weldstereo_core::StereoConfig;

/// Working distances lock-on must find the plate within, mm.
pub const WORKING_RANGE_MM: (f64, f64) = (80.0, 400.0);

/// Full-resolution disparity windows covering the working range: `(offset, count)`.
pub fn lock_windows(cal: &Calibration, cfg: &LockOnConfig) -> Vec<i32> {
    let near = cal.rect.disparity_at(WORKING_RANGE_MM.0);
    let far = cal.rect.disparity_at(WORKING_RANGE_MM.1);
    let span = i32::from(cfg.disparities) * cfg.factor as i32;
    let step = span * 5 / 6;
    let (lo, hi) = (
        far.min(near).floor() as i32 - span / 6,
        far.max(near).ceil() as i32,
    );
    (0..)
        .map(|k| lo + k * step)
        .take_while(|o| *o <= hi)
        .collect()
}

/// Find the plate: sweep lock-on windows over the working range on one raw frame pair and keep
/// the plane with the most support; pixels at or above `glare` are ignored.
pub fn lock_on(
    cal: &Calibration,
    rect: &mut FrameRectifier,
    left: &Grey,
    right: &Grey,
    glare: u8,
) -> Result<Option<Lock>, Error> {
    let cfg = LockOnConfig {
        glare,
        ..LockOnConfig::new(cal.width)
    };
    let mut storage = vec![0u64; cfg.working_memory_words()?];
    let mut lock = LockOn::new(cfg, &mut storage)?;
    let mut best: Option<Lock> = None;
    for offset in lock_windows(cal, &cfg) {
        lock.start(offset);
        let mut failed = None;
        rect.run(left, right, |r| {
            if let Err(e) = lock.push_row(r.left, r.right, r.left_valid, r.right_valid) {
                failed.get_or_insert(e);
            }
        })?;
        if let Some(e) = failed {
            return Err(Error(format!("lock-on: {e}")));
        }
        if let Some(found) = lock.finish() {
            log_window(offset, &found);
            if best.is_none_or(|b| found.support > b.support) {
                best = Some(found);
            }
        }
    }
    Ok(best)
}

fn log_window(offset: i32, lock: &Lock) {
    if std::env::var_os("WELDSTEREO_DEBUG").is_some() {
        eprintln!(
            "lock-on window {offset}: support {}, plane {:?}",
            lock.support, lock.plane
        );
    }
}

/// Grey level from which a rectified pixel counts as glare and is not matched, while no frame
/// has given one ([`ProfileSettings::glare_level`]).
pub const GLARE: u8 = 250;

/// Heights around the plate that band matching searches, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// Below the plate (undercut, plate wobble).
    pub below_mm: f64,
    /// Above the plate (the bead; a lap joint's band reaches at least 2 mm above its upper
    /// plate whatever this says).
    pub above_mm: f64,
    /// Extra disparity on each side for the lock's error, px.
    pub margin_px: f64,
}

impl Default for Band {
    fn default() -> Self {
        Self {
            below_mm: 1.5,
            above_mm: 8.0,
            margin_px: 6.0,
        }
    }
}

/// Band matching around a locked plate: the right view is shifted by `shift(u, v)` so the band
/// starts at disparity zero, and the matcher searches `num` disparities.
pub struct BandSetup {
    /// `d = matched + shift.at(u, v)`, px.
    pub shift: Plane,
    /// Disparities searched.
    pub num: u16,
    /// Disparity per mm of height at the plate's nearest corner, px.
    pub px_per_mm: f64,
}

/// The band for `lock` on `cal`'s rectified images.
pub fn band(cal: &Calibration, lock: &Lock, band: Band) -> Result<BandSetup, Error> {
    let q = q_rows(cal);
    let reproject = Reprojection::new(q)?;
    let (w, h) = (cal.width as f32 - 1.0, cal.height as f32 - 1.0);
    let (f, b) = (cal.rect.focal(), cal.rect.baseline());
    let mut px_per_mm: f64 = 0.0;
    for (u, v) in [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)] {
        let z = reproject
            .point(u, v, lock.plane.at(u, v))
            .map_or(f64::INFINITY, |p| f64::from(p.z));
        if z.is_finite() && z > 0.0 {
            px_per_mm = px_per_mm.max(f * b / (z * z));
        }
    }
    if px_per_mm == 0.0 {
        return Err(Error(
            "lock-on: the plate plane lies behind the cameras".into(),
        ));
    }
    let lo = band.below_mm * px_per_mm + band.margin_px;
    let hi = band.above_mm * px_per_mm + band.margin_px;
    let num = ((lo + hi) / 16.0).ceil() as u16 * 16;
    if usize::from(num) > cal.width / 2 {
        return Err(Error(format!(
            "band of {num} disparities is more than half the image width; the plate is too near for this band"
        )));
    }
    let shift = Plane {
        c: lock.plane.c - lo as f32,
        ..lock.plane
    };
    Ok(BandSetup {
        shift,
        num,
        px_per_mm,
    })
}

/// The rectification's `Q`, row-major.
pub fn q_rows(cal: &Calibration) -> [[f64; 4]; 4] {
    let mut q = [[0.0; 4]; 4];
    for (r, row) in q.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = cal.rect.q[(r, c)];
        }
    }
    q
}

/// Band matching: the right view's table shifted by the band, and a matcher over the band.
pub struct BandMatcher {
    /// The band's start: the disparity its first searched value stands for, px.
    pub shift: Plane,
    rect: FrameRectifier,
    matcher: FrameMatcher,
}

impl BandMatcher {
    /// Build the shifted tables and the matcher for `setup`.
    pub fn new(cal: &Calibration, setup: &BandSetup) -> Result<Self, Error> {
        let shift = setup.shift;
        let rect = FrameRectifier::shifted(cal, DEFAULT_GRID_LOG2, 128, &|u, v| {
            f64::from(shift.at(u as f32, v as f32))
        })?;
        let mut cfg = StereoConfig::new(cal.width, setup.num);
        // Four causal paths here: the path from the right takes the bias off a face slanted
        // across the row (0.19 -> 0.05 px against the true disparity of a fillet's face, seed 1)
        // but the profiles come out worse (1 mm slab sections, tuning seeds: fillet upper leg
        // within tolerance 92 % against 100 %), and it costs a sweep per row.
        if let Aggregation::Sgm { from_right, .. } = &mut cfg.aggregation {
            *from_right = false;
        }
        cfg.validity = true;
        cfg.glare = Some(GLARE);
        // Near the left edge only the band's first disparities fit in the image, while the
        // plate lies deeper in the band: matched there, those pixels are guesses.
        cfg.full_range = true;
        // Profiles are measured from matched points only: an occluded pixel stays invalid
        // rather than take the background's disparity.
        cfg.fill_occlusions = false;
        let matcher = FrameMatcher::new(cfg)?;
        Ok(Self {
            shift,
            rect,
            matcher,
        })
    }

    /// Working memory of the rectifier (with tables) and the matcher, bytes.
    pub fn working_memory_bytes(&self) -> usize {
        self.rect.memory().total_bytes + self.matcher.working_memory_bytes()
    }

    /// Rows between a rectified row going in and its disparity row coming out.
    pub fn latency_rows(&self) -> usize {
        self.matcher.config().latency_rows()
    }

    /// Set the grey level from which a pixel is glare and not matched, for the next frames.
    pub fn set_glare(&mut self, glare: u8) {
        self.matcher.set_glare(Some(glare));
    }

    /// Rectify the left view only in these rows in the next runs (all by default).
    pub fn set_left_rows(&mut self, rows: std::ops::Range<usize>) {
        self.rect.set_left_rows(rows);
    }

    /// Match a raw pair in the band: true disparities (px, NaN = none), row-major. Each
    /// rectified row goes to `seen` on the way.
    pub fn run(
        &mut self,
        left: &Grey,
        right: &Grey,
        seen: impl FnMut(&RectifiedRow<'_>),
    ) -> Result<Vec<f32>, Error> {
        self.run_rows(left, right, 0..usize::MAX, 0..usize::MAX, seen)
    }

    /// Match `rows` and `columns` of a raw pair, handing each rectified row to `seen` and each
    /// disparity row (1/16 px over [`shift`](Self::shift), with its row number) to `emit`.
    pub fn stream_rows(
        &mut self,
        left: &Grey,
        right: &Grey,
        window: (std::ops::Range<usize>, std::ops::Range<usize>),
        seen: impl FnMut(&RectifiedRow<'_>),
        emit: impl FnMut(usize, &[u16]),
    ) -> Result<(), Error> {
        self.matcher
            .stream_raw_rows(&mut self.rect, left, right, window, seen, emit)
    }

    /// [`run`](Self::run) matching only the rectified rows in `rows` and the columns in
    /// `columns` (NaN elsewhere).
    pub fn run_rows(
        &mut self,
        left: &Grey,
        right: &Grey,
        rows: std::ops::Range<usize>,
        columns: std::ops::Range<usize>,
        seen: impl FnMut(&RectifiedRow<'_>),
    ) -> Result<Vec<f32>, Error> {
        let raw = self
            .matcher
            .run_raw_rows(&mut self.rect, left, right, rows, columns, seen)?;
        let w = left.width.max(1);
        let shift = self.shift;
        Ok(raw
            .iter()
            .enumerate()
            .map(|(i, &d)| shift.disparity_above(d, i % w, i / w))
            .collect())
    }
}

/// Match a raw pair in the band once: true disparities (px, NaN = none), row-major.
pub fn band_disparities(
    cal: &Calibration,
    setup: &BandSetup,
    left: &Grey,
    right: &Grey,
) -> Result<Vec<f32>, Error> {
    BandMatcher::new(cal, setup)?.run(left, right, |_| {})
}

pub use weldstereo_core::lockon::survey::Joint;

/// Heights searched around the lock when looking for a lap joint's second plate, mm.
const SURVEY_MM: f64 = 12.0;
/// Disparity samples (every 4th pixel of every 4th row) of a `(width, height)` frame, row by row.
fn samples(disp: &dyn Disparities, (w, h): (usize, usize)) -> Vec<[f32; 3]> {
    let mut buf = vec![[0.0; 3]; Samples::capacity_for(w, h)];
    let mut samples = Samples::for_frame(&mut buf, w, h);
    for v in 0..h {
        samples.push_row(v, w, |u| disp.at(u, v));
    }
    let n = samples.as_slice().len();
    buf.truncate(n);
    buf
}

/// Look around the lock for a second, parallel plate: match one frame in a wide band, fit the
/// dominant plane, then a plane to what lies off it. Returns the lower plate's disparity plane
/// and the joint.
fn survey(
    cal: &Calibration,
    lock: &Lock,
    reproject: &Reprojection,
    (left, right): (&Grey, &Grey),
    glare: u8,
) -> Result<(Plane, Joint), Error> {
    let wide = Band {
        below_mm: SURVEY_MM,
        above_mm: SURVEY_MM,
        ..Band::default()
    };
    let setup = band(cal, lock, wide)?;
    let (w, h) = (cal.width, cal.height);
    let mut buf = vec![[0.0; 3]; Samples::capacity_for(w, h)];
    let mut samples = Samples::for_frame(&mut buf, w, h);
    let all = 0..usize::MAX;
    let mut matcher = BandMatcher::new(cal, &setup)?;
    matcher.set_glare(glare);
    matcher.stream_rows(
        left,
        right,
        (all.clone(), all),
        |_| {},
        |v, row| samples.push_raw_row(v, row, &setup.shift),
    )?;
    let n = samples.as_slice().len();
    let threshold = (0.15 * setup.px_per_mm).max(0.5) as f32;
    let found = survey::survey(
        buf.get_mut(..n).unwrap_or_default(),
        threshold,
        reproject,
        (w, h),
    );
    Ok(found.unwrap_or((lock.plane, Joint::Bead)))
}

/// Frames in a row without measures before the plate is searched for again.
pub const RELOCK_AFTER: usize = 5;
/// Most frames between two plate searches while nothing is measured.
const RELOCK_MAX: usize = 320;

/// Every this many frames a whole frame is matched (plate refit, bead side), window or not.
pub const WHOLE_EVERY: usize = 30;

/// Rows matched above a window for the matcher's semi-global paths from above to settle. The
/// section's own rows towards the pool already warm them: 16, 8, 4 and 0 rows gave the same
/// measures to the fourth decimal on a 60-frame default session and the same tolerance
/// figures on the tuning sessions.
const WARM_ROWS: usize = 4;
/// Rows of margin on each side of a window for the freeze line's drift between frames.
const WINDOW_MARGIN: usize = 6;

/// Rows of margin around the last pool in which a window frame's left view is rectified too.
const POOL_MARGIN: usize = 24;

/// The rows a window frame works on.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Window {
    /// Rows band-matched.
    matched: std::ops::Range<usize>,
    /// Rows whose left view is rectified: the matched rows and the last pool's with a margin.
    left: std::ops::Range<usize>,
    /// Columns band-matched.
    columns: std::ops::Range<usize>,
}

impl Window {
    /// Whether `pool` reaches the edge of the rectified rows (inside a frame `height` tall), so
    /// its visible length is not known.
    fn clips(&self, pool: &Pool, height: usize) -> bool {
        (self.left.start > 0 && pool.rows.0 as usize <= self.left.start)
            || (self.left.end < height && pool.rows.1 as usize + 1 >= self.left.end)
    }
}

/// Columns of margin on each side of a window's columns, for the bead's drift between frames
/// and the semi-global paths to settle.
const COLUMN_MARGIN: usize = 24;

/// Heights around the current plate that the next frame's plate refit may use, mm.
const REFINE_REACH_MM: f32 = 2.0;

/// Frames each reported measure is the median of, by default: 1 mm of weld at 30 fps and
/// 6 mm/s, the default slab's thickness.
pub const SMOOTH_FRAMES: usize = 5;

/// Settings of the profile stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProfileSettings {
    /// The core section stage's (its `floor_mm` is the band's depth below the plate).
    pub section: SectionConfig,
    /// The heights band matching searches around the plate.
    pub band: Band,
    /// Frames each measure's median is taken over (1 = every frame's own measures).
    pub smooth_frames: usize,
    /// The pool's grey level: fixed, or (the default) each frame's from the histogram of the
    /// frame before ([`Levels`]; the first frame's own), replacing `section.pool_level`, which
    /// stands until a frame gives one.
    pub pool_level: Level,
    /// The glare level, likewise ([`GLARE`] until a frame gives one): the matcher and lock-on
    /// ignore pixels at or above it.
    pub glare_level: Level,
}

impl Default for ProfileSettings {
    fn default() -> Self {
        Self {
            section: SectionConfig::default(),
            band: Band::default(),
            smooth_frames: SMOOTH_FRAMES,
            pool_level: Level::Auto,
            glare_level: Level::Auto,
        }
    }
}

/// One frame's result.
#[derive(Clone, Debug, Default)]
pub struct FrameResult {
    /// The pool, when found.
    pub pool: Option<Pool>,
    /// Row of the measured cross-section.
    pub profile_row: Option<u32>,
    /// The measures of a bead on plate.
    pub measures: Option<Measures>,
    /// The measures of a lap fillet.
    pub fillet: Option<FilletMeasures>,
    /// The pool's visible length (along the image columns) and width on the plate, mm.
    pub pool_mm: Option<(f32, f32)>,
    /// Bead centre from the image centre column, mm, positive to the image's right.
    pub center_offset_mm: Option<f32>,
    /// Valid 3D points on the profile row, over the columns matched (all, or a window's).
    pub valid_fraction: f32,
    /// Rows the cross-section's points came from.
    pub section_rows: Option<std::ops::Range<usize>>,
    /// Columns of the section's points within [`SIDE_MM`](weldstereo_core::profile::section::SIDE_MM) of the measured bead (or fillet).
    pub section_columns: Option<std::ops::Range<usize>>,
    /// What went wrong, if anything.
    pub flags: Status,
    /// The resampled profile: lateral position and height above the plate line, mm.
    pub points: Vec<(f32, f32)>,
    /// This frame's own measures before the median over frames (`values()` of the bead's
    /// or the fillet's measures).
    pub raw: Option<[f32; 7]>,
}

/// How frames were matched: whole, or in a row window.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Matched {
    /// Frames matched whole (lock-on frame, periodic refresh, window misses).
    pub whole: usize,
    /// Frames matched in a row window.
    pub windows: usize,
    /// Rows matched over all windows.
    pub window_rows: usize,
    /// Columns matched over all windows.
    pub window_columns: usize,
    /// Windows that gave no measures, so the frame was matched whole again.
    pub window_misses: usize,
    /// New plate searches after frames without measures.
    pub relocks: usize,
    /// Section points beyond the section buffer's capacity, not measured.
    pub points_dropped: usize,
    /// Rows of whole frames' sections that their rings of rows did not keep (read as
    /// unmatched).
    pub rows_unkept: usize,
}

/// Section points kept per image column: 16 rows' worth, twice the most seen (5,335 points on
/// 640 columns over the four presets' 40-frame sessions). More are counted as dropped.
const SECTION_POINTS_PER_COLUMN: usize = 16;
/// Bins of a resampled section: 819 mm at the default 0.1 mm.
const SECTION_BINS: usize = 8192;

/// The core section stage's memory: points and bins.
struct SectionBuffers {
    points: Vec<SectionPoint>,
    heights: Vec<f32>,
    counts: Vec<u16>,
}

impl SectionBuffers {
    /// The buffers as the core's section stage takes them.
    fn storage(&mut self) -> SectionStorage<'_> {
        SectionStorage {
            points: &mut self.points,
            heights: &mut self.heights,
            counts: &mut self.counts,
        }
    }

    fn new(width: usize) -> Self {
        Self {
            points: vec![SectionPoint::default(); width * SECTION_POINTS_PER_COLUMN],
            heights: vec![0.0; SECTION_BINS],
            counts: vec![0; SECTION_BINS],
        }
    }
}

/// What the pipeline keeps of the last frame.
#[derive(Clone, Debug, Default)]
pub struct LastFrame {
    /// Band disparities, true px, NaN = none, row-major.
    pub disparity: Vec<f32>,
    /// Rectified left view, row-major.
    pub left: Vec<u8>,
    /// Rectified right view (only with `keep_rectified`), row-major.
    pub right: Vec<u8>,
}

/// The weld pipeline on whole frames: band matching around the locked plate, plate refinement,
/// pool and freeze line, the cross-section and its measures.
pub struct WeldPipeline {
    cal: Calibration,
    /// The band in use.
    pub setup: BandSetup,
    /// The plate's disparity plane (full-resolution px); a lap joint's lower plate.
    pub plate_disparity: Plane,
    /// The joint found at lock-on.
    pub joint: Joint,
    /// The weld's direction on the plate, `(lateral, along)`, from the last frame that showed it.
    pub weld_direction: (f32, f32),
    band: BandMatcher,
    /// Keep the rectified right view of the last frame too (for `--save rectified`).
    pub keep_rectified: bool,
    /// Disparities to measure instead of the matcher's for the next frames (true px, NaN =
    /// none, row-major): recorded maps, or the synthetic camera's truth.
    pub given_disparity: Option<Vec<f32>>,
    /// Match only a window of rows after a measured frame (on by default).
    pub tracking: bool,
    window: Option<Window>,
    /// The columns the frame in hand was matched in.
    columns: std::ops::Range<usize>,
    since_whole: usize,
    /// Frames in a row without measures, and how many make a new plate search.
    lost: usize,
    relock_at: usize,
    /// How the frames so far were matched.
    pub matched: Matched,
    travel: Travel,
    last: LastFrame,
    reproject: Reprojection,
    plate: PlatePlane,
    settings: ProfileSettings,
    band_heights: Band,
    buffers: SectionBuffers,
    /// The window's disparity rows (a [`RowStore`]'s storage).
    kept_rows: Vec<u16>,
    /// Left rows waiting for their disparity rows on whole frames.
    waiting_rows: Vec<u8>,
    /// A whole frame's disparity samples for the plate's refit (a [`Samples`]' storage).
    plate_samples: Vec<[f32; 3]>,
    /// Keep every frame's disparities and rectified left view for [`last`](Self::last)
    /// (`--save`); off, a window frame keeps only its own rows' disparities, row by row.
    pub keep_frames: bool,
    /// Each measure's median over the last frames.
    smooth: Smoother,
    /// The grey levels of the frame in hand's rectified left rows so far, and the frames'
    /// before it, faded.
    levels: Levels,
    /// The levels the last frame that gave any gave, `(pool, glare)`.
    derived: Option<(u8, u8)>,
}

impl WeldPipeline {
    /// Lock on to the plate with the first frame and set up band matching.
    pub fn new(
        cal: Calibration,
        left: &Grey,
        right: &Grey,
        settings: ProfileSettings,
    ) -> Result<Self, Error> {
        let mut plain = FrameRectifier::new(&cal, DEFAULT_GRID_LOG2, 128)?;
        // The first frame's levels from its own raw left view, which lock-on sees whole.
        let mut levels = Levels::default();
        for y in 0..left.height {
            levels.push_row(left.row(y));
        }
        let derived = levels.finish();
        let glare = settings.glare_level.resolve(derived.map(|d| d.1), GLARE);
        let lock = lock_on(&cal, &mut plain, left, right, glare)?
            .ok_or_else(|| Error("lock-on: no plate found between 80 and 400 mm".into()))?;
        let reproject = Reprojection::new(q_rows(&cal))?;
        let (plane, joint) = survey(&cal, &lock, &reproject, (left, right), glare)?;
        let lower = Lock { plane, ..lock };
        let mut heights = settings.band;
        if let Joint::Lap { step_mm } = joint {
            heights.above_mm = heights.above_mm.max(f64::from(step_mm) + 2.0);
        }
        let setup = band(&cal, &lower, heights)?;
        let mut band = BandMatcher::new(&cal, &setup)?;
        band.set_glare(glare);
        let plate = plate_plane(&reproject, &plane, (cal.width, cal.height))
            .ok_or_else(|| Error("lock-on: the plate plane is degenerate".into()))?;
        let cal_width = cal.width;
        let smooth =
            Smoother::new(settings.smooth_frames).map_err(|e| Error(format!("smoothing: {e}")))?;
        Ok(Self {
            cal,
            setup,
            plate_disparity: plane,
            joint,
            weld_direction: STRAIGHT,
            band,
            keep_rectified: false,
            given_disparity: None,
            tracking: true,
            window: None,
            columns: 0..usize::MAX,
            since_whole: 0,
            lost: 0,
            relock_at: RELOCK_AFTER,
            matched: Matched::default(),
            travel: Travel::BeadBelow,
            last: LastFrame::default(),
            reproject,
            plate,
            settings,
            band_heights: heights,
            buffers: SectionBuffers::new(cal_width),
            kept_rows: Vec::new(),
            waiting_rows: Vec::new(),
            plate_samples: Vec::new(),
            keep_frames: false,
            smooth,
            levels,
            derived,
        })
    }

    /// The pool and glare levels the next frame uses, `(pool, glare)`: fixed, or from the
    /// last frame that gave them.
    pub fn levels(&self) -> (u8, u8) {
        let s = &self.settings;
        (
            s.pool_level
                .resolve(self.derived.map(|d| d.0), s.section.pool_level),
            s.glare_level.resolve(self.derived.map(|d| d.1), GLARE),
        )
    }

    /// Disparity per mm of height on the plate at the image centre, px: below about 1 the
    /// matcher's noise (about 0.15 px) is more than the measures' 0.15 mm tolerance.
    pub fn px_per_mm_height(&self) -> Option<f64> {
        let (u, v) = (self.cal.width as f32 / 2.0, self.cal.height as f32 / 2.0);
        let z = f64::from(self.reproject.point(u, v, self.plate_disparity.at(u, v))?.z);
        let fb = self.cal.rect.focal() * self.cal.rect.baseline();
        (z > 0.0).then(|| fb / (z * z))
    }

    /// Working memory of the core stages (rectifier with tables, matcher), bytes.
    pub fn working_memory_bytes(&self) -> usize {
        self.band.working_memory_bytes()
    }

    /// Memory of the core's section stage, bytes: the row store as large as the largest window
    /// or a whole frame's two rings so far, a whole frame's plate samples, the section's points
    /// and bins, and the measures' window over frames.
    pub fn section_memory_bytes(&self) -> usize {
        let b = &self.buffers;
        self.kept_rows.len() * std::mem::size_of::<u16>()
            + self.plate_samples.len() * std::mem::size_of::<[f32; 3]>()
            + b.points.len() * std::mem::size_of::<SectionPoint>()
            + b.heights.len() * std::mem::size_of::<f32>()
            + b.counts.len() * std::mem::size_of::<u16>()
            + std::mem::size_of::<Smoother>()
    }

    /// Process one raw frame pair. After a measured frame only the rows the next section needs
    /// are matched (a window around the rows the last freeze line gives, with the plate as the
    /// last whole frame found it); a frame the window does not measure, and every
    /// [`WHOLE_EVERY`]th frame, is matched whole again.
    ///
    /// After [`RELOCK_AFTER`] frames in a row without measures the plate is searched for again
    /// (lock-on and joint survey on this frame, flagged `relocked`): the work may have moved out
    /// of the band. A search that brings no measures back doubles the frames before the next.
    ///
    /// The measures reported are each one's median over the last
    /// [`ProfileSettings::smooth_frames`] frames ([`FrameResult::raw`] keeps the frame's own);
    /// a new plate search starts the window again.
    pub fn process(&mut self, left: &Grey, right: &Grey) -> Result<FrameResult, Error> {
        let mut out = self.process_tracked(left, right)?;
        self.smooth_measures(&mut out);
        Ok(out)
    }

    /// A frame that could not be processed (unreadable, or [`process`](Self::process) failed):
    /// it takes its place in the measures' window, so older frames leave it.
    pub fn skip_frame(&mut self) {
        self.smooth.skip();
    }

    fn smooth_measures(&mut self, out: &mut FrameResult) {
        if let Some(m) = out.measures.as_mut() {
            let raw = m.values();
            out.raw = Some(raw);
            m.set_values(self.smooth.push(Shape::Bead, raw));
        } else if let Some(f) = out.fillet.as_mut() {
            let raw = f.values();
            out.raw = Some(raw);
            let shape = Shape::Fillet {
                upper_on_right: f.upper_on_right(),
            };
            f.set_values(self.smooth.push(shape, raw));
        } else {
            self.smooth.skip();
        }
    }

    fn process_tracked(&mut self, left: &Grey, right: &Grey) -> Result<FrameResult, Error> {
        let mut out = self.process_locked(left, right)?;
        if out.measures.is_some() || out.fillet.is_some() {
            self.lost = 0;
            self.relock_at = RELOCK_AFTER;
            return Ok(out);
        }
        self.lost += 1;
        if self.lost < self.relock_at {
            return Ok(out);
        }
        self.lost = 0;
        self.relock_at = (self.relock_at * 2).min(RELOCK_MAX);
        self.matched.relocks += 1;
        if let Ok(fresh) = Self::new(self.cal.clone(), left, right, self.settings) {
            let keep = (
                self.tracking,
                self.keep_rectified,
                self.keep_frames,
                self.matched,
                self.relock_at,
                self.given_disparity.take(),
            );
            *self = fresh;
            (
                self.tracking,
                self.keep_rectified,
                self.keep_frames,
                self.matched,
                self.relock_at,
                self.given_disparity,
            ) = keep;
            out = self.process_locked(left, right)?;
            out.flags.insert(Status::RELOCKED);
            if out.measures.is_some() || out.fillet.is_some() {
                self.relock_at = RELOCK_AFTER;
            }
        }
        Ok(out)
    }

    fn process_locked(&mut self, left: &Grey, right: &Grey) -> Result<FrameResult, Error> {
        self.since_whole += 1;
        let (_, glare) = self.levels();
        self.band.set_glare(glare);
        if let Some(window) = self
            .window
            .take()
            .filter(|_| self.since_whole < WHOLE_EVERY)
        {
            let n = window.matched.len();
            self.band.set_left_rows(window.left.clone());
            let out = self.match_rows(
                left,
                right,
                (window.matched.clone(), window.columns.clone()),
                Some(self.travel),
            );
            self.band.set_left_rows(0..usize::MAX);
            let mut out = out?;
            if out.pool.is_some_and(|p| window.clips(&p, self.cal.height)) {
                out.pool_mm = None;
            }
            self.matched.windows += 1;
            self.matched.window_rows += n;
            self.matched.window_columns += window.columns.len();
            if out.measures.is_some() || out.fillet.is_some() {
                self.window = self.next_window(&out);
                return Ok(out);
            }
            self.matched.window_misses += 1;
        }
        self.since_whole = 0;
        self.matched.whole += 1;
        let out = self.match_rows(left, right, (0..usize::MAX, 0..usize::MAX), None)?;
        if let Some(p) = out.pool {
            self.travel = p.travel;
        }
        if self.tracking {
            self.window = self.next_window(&out);
        }
        Ok(out)
    }

    /// Match `rows` and `columns` of a raw pair and analyse the frame; `travel` overrides the
    /// bead's side (a window does not show the rows that decide it).
    fn match_rows(
        &mut self,
        left: &Grey,
        right: &Grey,
        (rows, columns): (std::ops::Range<usize>, std::ops::Range<usize>),
        travel: Option<Travel>,
    ) -> Result<FrameResult, Error> {
        let w = self.cal.width;
        self.columns = columns.start.min(w)..columns.end.min(w);
        let out = self.match_frame(left, right, (rows, columns), travel);
        // This frame's levels serve the next (a frame without a bright tail keeps the last).
        let pixels = self.levels.pixels();
        if let Some(d) = self.levels.finish() {
            self.derived = Some(d);
        }
        if std::env::var_os("WELDSTEREO_DEBUG").is_some() {
            eprintln!("levels from {pixels} px: {:?}", self.derived);
        }
        out
    }

    fn match_frame(
        &mut self,
        left: &Grey,
        right: &Grey,
        (rows, columns): (std::ops::Range<usize>, std::ops::Range<usize>),
        travel: Option<Travel>,
    ) -> Result<FrameResult, Error> {
        let (w, h) = (self.cal.width, self.cal.height);
        if let (false, None) = (self.keep_frames, &self.given_disparity) {
            return self.stream(left, right, (rows, columns), travel);
        }
        // The rectified left rows are kept for the pool as they pass into the matcher.
        let mut last = std::mem::take(&mut self.last);
        last.left.clear();
        last.right.clear();
        last.left.reserve(w * h);
        let keep_right = self.keep_rectified;
        let levels = &mut self.levels;
        last.disparity = self.band.run_rows(left, right, rows, columns, |r| {
            levels.push_valid(r.left, r.left_valid);
            last.left.extend_from_slice(r.left);
            if keep_right {
                last.right.extend_from_slice(r.right);
            }
        })?;
        if let Some(given) = &self.given_disparity {
            last.disparity.clone_from(given);
        }
        let out = self.analyse(&last.disparity, &last.left, travel);
        self.last = last;
        Ok(out)
    }

    /// A frame row by row: each rectified left row goes to the pool tracker as it passes into
    /// the matcher, and each disparity row into a store of `rows`; the section is cut from those
    /// at the frame's end. A window frame (`travel` given) keeps only its rows. A whole frame
    /// (`None`) keeps every row, holds each left row back until its disparity row shows which
    /// pixels stand above the plate (the bead's side), and refits the plate to the kept rows
    /// before the section.
    fn stream(
        &mut self,
        left: &Grey,
        right: &Grey,
        (rows, columns): (std::ops::Range<usize>, std::ops::Range<usize>),
        travel: Option<Travel>,
    ) -> Result<FrameResult, Error> {
        let (w, h) = (self.cal.width, self.cal.height);
        let kept = rows.start.min(h)..rows.end.min(h);
        let scene = self.scene();
        // A whole frame keeps two rings of rows around the pool's edges, sized by the camera,
        // the plate and the weld's slant, not by the frame's height (or all its rows, if fewer).
        let reach = match travel {
            Some(_) => (0, 0),
            None => scene.ring_reach(self.weld_direction),
        };
        let store_rows = match travel {
            Some(_) => kept.len(),
            None => (2 * ring_rows(reach)).min(kept.len()),
        };
        let mut kept_rows = std::mem::take(&mut self.kept_rows);
        kept_rows.resize(kept_rows.len().max(store_rows * w), INVALID);
        let mut waiting = std::mem::take(&mut self.waiting_rows);
        waiting.resize((self.band.latency_rows() + 2) * w, 0);
        let mut sampled = std::mem::take(&mut self.plate_samples);
        sampled.resize(Samples::capacity_for(w, h), [0.0; 3]);
        let mut samples = Samples::for_frame(&mut sampled, w, h);
        let store = RowStore::new(&mut kept_rows, w, self.band.shift);
        let mut section = match travel {
            Some(_) => FrameSection::new(scene, store),
            None => FrameSection::finding_side(scene, store, &mut waiting, reach),
        };
        section.start(kept);
        let mut refused = None;
        let cell = std::cell::RefCell::new(&mut section);
        let shift = self.band.shift;
        let levels = &mut self.levels;
        self.band.stream_rows(
            left,
            right,
            (rows, columns),
            |r| {
                levels.push_valid(r.left, r.left_valid);
                cell.borrow_mut().push_left(r.y as usize, r.left);
            },
            |y, row| {
                if let Err(y) = cell.borrow_mut().push_disparity(y, row) {
                    refused.get_or_insert(y);
                }
                if travel.is_none() {
                    samples.push_raw_row(y, row, &shift);
                }
            },
        )?;
        if let Some(y) = refused {
            return Err(Error(format!(
                "disparity row {y} came out of order or too late for its left row"
            )));
        }
        self.last = LastFrame::default();
        // The plate refitted to a whole frame is kept only if the frame measures: a frame of
        // nothing (the lens covered, the arc out) must not move the plate.
        let kept_plate = (self.plate_disparity, self.plate);
        if travel.is_none() {
            let n = samples.as_slice().len();
            self.refine_plate(sampled.get(..n).unwrap_or_default());
            section.set_plate(self.plate);
        }
        let mut direction = self.weld_direction;
        let outcome = section.finish(
            self.columns.clone(),
            travel,
            &mut direction,
            &mut self.buffers.storage(),
        );
        if travel.is_none() {
            let rows = outcome.section_rows.clone().unwrap_or(0..0);
            self.matched.rows_unkept += rows.filter(|v| !section.store().holds(*v)).count();
        }
        self.kept_rows = kept_rows;
        self.waiting_rows = waiting;
        self.plate_samples = sampled;
        self.weld_direction = direction;
        if outcome.measures.is_none() && outcome.fillet.is_none() {
            (self.plate_disparity, self.plate) = kept_plate;
        }
        Ok(self.result(outcome, scene.cfg.spacing_mm))
    }

    /// The rows the next frame's section needs, from this frame's freeze line: the section and
    /// its step-back range, a margin for the pool's drift, and
    /// [`WARM_ROWS`] above for the matcher's semi-global paths to settle.
    fn next_window(&self, out: &FrameResult) -> Option<Window> {
        let pool = out.pool?;
        let behind = self.settings.section.behind_mm;
        let far = behind + STEPS_BACK as f32 * STEP_BACK_MM;
        let (lo, hi) = self.scene().profile_rows(&pool, behind, far)?;
        let (lo, hi) = (lo as usize, hi as usize);
        // The cross-sections draw on rows around their profile rows as this frame's did.
        let (before, after) = match (&out.section_rows, out.profile_row) {
            (Some(r), Some(p)) => (
                (p as usize).saturating_sub(r.start),
                r.end.saturating_sub(p as usize + 1),
            ),
            _ => (0, 0),
        };
        let start = lo.saturating_sub(before + WINDOW_MARGIN + WARM_ROWS);
        let end = (hi + after + WINDOW_MARGIN + 1).min(self.cal.height);
        // The left view is rectified over the pool too, which the freeze line comes from.
        let (first, last) = (pool.rows.0 as usize, pool.rows.1 as usize);
        let left = start.min(first.saturating_sub(POOL_MARGIN))
            ..end.max((last + POOL_MARGIN + 1).min(self.cal.height));
        Some(Window {
            matched: start..end,
            left,
            columns: self.window_columns(out),
        })
    }

    /// The columns the next frame's section needs: those of this frame's section points within
    /// [`SIDE_MM`](weldstereo_core::profile::section::SIDE_MM) of the bead (a fillet's toe and edge), [`COLUMN_MARGIN`] more on each side
    /// and, on the left, the band's disparities, where the matcher gives nothing. All columns
    /// when the section gave none.
    fn window_columns(&self, out: &FrameResult) -> std::ops::Range<usize> {
        let w = self.cal.width;
        let Some(c) = out.section_columns.clone().filter(|c| !c.is_empty()) else {
            return 0..w;
        };
        let left = usize::from(self.setup.num) + COLUMN_MARGIN;
        c.start.saturating_sub(left)..(c.end + COLUMN_MARGIN).min(w)
    }

    /// The last frame's 3D points as a binary PLY: x, y, z in mm in the rectified left camera's
    /// frame, coloured by the rectified left view's grey level.
    pub fn last_cloud_ply(&self) -> Vec<u8> {
        let w = self.cal.width.max(1);
        let mut body = Vec::new();
        let mut count = 0usize;
        for (i, d) in self.last.disparity.iter().enumerate() {
            let Some(p) = self.reproject.point((i % w) as f32, (i / w) as f32, *d) else {
                continue;
            };
            for c in [p.x, p.y, p.z] {
                body.extend_from_slice(&c.to_le_bytes());
            }
            let g = self.last.left.get(i).copied().unwrap_or(0);
            body.extend_from_slice(&[g, g, g]);
            count += 1;
        }
        let mut out = format!(
            "ply\nformat binary_little_endian 1.0\ncomment weldstereo band points, mm, rectified left camera frame\nelement vertex {count}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
        )
        .into_bytes();
        out.extend_from_slice(&body);
        out
    }

    /// The last frame's band disparities and rectified views.
    pub fn last(&self) -> &LastFrame {
        &self.last
    }

    /// Pool, freeze line, section and measures of one frame's disparities (true px, NaN =
    /// none) and rectified left view.
    fn analyse(
        &mut self,
        disp: &[f32],
        rectified_left: &[u8],
        travel: Option<Travel>,
    ) -> FrameResult {
        // The plate refitted to a whole frame is kept only if the frame measures: a frame of
        // nothing (the lens covered, the arc out) must not move the plate.
        let kept = (self.plate_disparity, self.plate);
        if travel.is_none() {
            let frame = FrameDisparities::new(disp, self.cal.width);
            self.refine_plate(&samples(&frame, (self.cal.width, self.cal.height)));
        }
        let out = self.analyse_refined(disp, rectified_left, travel);
        if out.measures.is_none() && out.fillet.is_none() {
            (self.plate_disparity, self.plate) = kept;
        }
        out
    }

    fn analyse_refined(
        &mut self,
        disp: &[f32],
        rectified_left: &[u8],
        travel: Option<Travel>,
    ) -> FrameResult {
        let (w, h) = (self.cal.width, self.cal.height);
        let scene = self.scene();
        let frame = FrameDisparities::new(disp, w);
        let mut tracker = PoolTracker::default();
        for v in 0..h {
            let Some(row) = rectified_left.get(v * w..(v + 1) * w) else {
                break;
            };
            // A window's frame keeps the bead's side it is given: no raised pixels needed.
            let raised = travel.is_none().then_some(&frame as &dyn Disparities);
            scene.track_row(&mut tracker, row, v, raised);
        }
        self.section(&scene, tracker.finish_toward(travel), &frame, travel)
    }

    /// The section of a frame whose pool the tracker found, converted for the host.
    fn section(
        &mut self,
        scene: &Scene,
        pool: Option<Pool>,
        disp: &dyn Disparities,
        travel: Option<Travel>,
    ) -> FrameResult {
        let outcome = scene.finish(
            pool,
            disp,
            self.columns.clone(),
            travel,
            &mut self.weld_direction,
            &mut self.buffers.storage(),
        );
        self.result(outcome, scene.cfg.spacing_mm)
    }

    /// The host's frame result from the core's, the profile resampled at `spacing` mm read
    /// from the section buffers.
    fn result(&mut self, outcome: Outcome, spacing: f32) -> FrameResult {
        self.matched.points_dropped += outcome.dropped;
        let points = match outcome.profile {
            Some((lo, n, plate)) => self
                .buffers
                .heights
                .get(..n)
                .unwrap_or_default()
                .iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .map(|(i, v)| {
                    let s = lo + i as f32 * spacing;
                    (s, v - plate.at(s))
                })
                .collect(),
            None => Vec::new(),
        };
        FrameResult {
            pool: outcome.pool,
            profile_row: outcome.profile_row,
            measures: outcome.measures,
            fillet: outcome.fillet,
            pool_mm: outcome.pool_mm,
            center_offset_mm: outcome.center_offset_mm,
            valid_fraction: outcome.valid_fraction,
            section_rows: outcome.section_rows,
            section_columns: outcome.section_columns,
            flags: outcome.flags,
            points,
            raw: None,
        }
    }

    /// The camera and plate as the core's section stage sees them.
    fn scene(&self) -> Scene {
        let p1 = &self.cal.rect.p1;
        Scene {
            reproject: self.reproject,
            plate: self.plate,
            camera: Pinhole {
                f: p1[(0, 0)] as f32,
                cx: p1[(0, 2)] as f32,
                cy: p1[(1, 2)] as f32,
            },
            size: (self.cal.width, self.cal.height),
            lap: matches!(self.joint, Joint::Lap { .. }),
            cfg: SectionConfig {
                floor_mm: self.band_heights.below_mm as f32,
                top_mm: self.band_heights.above_mm as f32,
                pool_level: self.levels().0,
                ..self.settings.section
            },
        }
    }

    /// Refit the plate's disparity plane to this frame's disparities (every 4th pixel) near the
    /// current plane, so a bead or a lap joint's upper plate cannot take its place.
    fn refine_plate(&mut self, samples: &[[f32; 3]]) {
        let reach = match self.joint {
            Joint::Bead => REFINE_REACH_MM,
            Joint::Lap { step_mm } => REFINE_REACH_MM.min(step_mm / 2.0),
        } * self.setup.px_per_mm as f32;
        let current = self.plate_disparity;
        let near: Vec<[f32; 3]> = samples
            .iter()
            .copied()
            .filter(|s| (s[2] - current.at(s[0], s[1])).abs() <= reach)
            .collect();
        let threshold = (0.15 * self.setup.px_per_mm).max(0.5) as f32;
        if let Some(p) = fit_plane_robust(&near, 3, threshold) {
            if let Some(plate) = plate_plane(&self.reproject, &p, (self.cal.width, self.cal.height))
            {
                self.plate_disparity = p;
                self.plate = plate;
            }
        }
    }
}
