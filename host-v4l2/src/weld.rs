//! The host's side of the core weld sensor: its tables fitted from the calibration, its memory,
//! frames fed row by row, and its reports as the outputs take them; and whole-frame lock-on and
//! band helpers for tests and inspection.

use crate::calib::Calibration;
use crate::calib::DEFAULT_GRID_LOG2;
use crate::frame::FrameMatcher;
use crate::image_io::Grey;
use crate::rectify::FrameRectifier;
use crate::Error;
use weldstereo_core::disparity::INVALID;
use weldstereo_core::geometry::{Plane, Reprojection};
use weldstereo_core::lockon::{Lock, LockOn, LockOnConfig};
use weldstereo_core::profile::levels::Level;
use weldstereo_core::profile::section::{Pinhole, SectionConfig};
use weldstereo_core::profile::{FilletMeasures, Measures, Pool};
use weldstereo_core::quality::SpecSource;
use weldstereo_core::rectify::{RectifiedRow, RemapTable, StereoRectifier, TableShape};
use weldstereo_core::sensor::{Memory, Report, SensorConfig, Stamp, WeldSensor};
use weldstereo_core::wire::Status;
use weldstereo_core::{StereoConfig, StereoMatcher};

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

pub use weldstereo_core::sensor::GLARE;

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

/// The rectified left camera, as the core's section stage takes it.
pub fn rectified_camera(cal: &Calibration) -> Pinhole {
    let p1 = &cal.rect.p1;
    Pinhole {
        f: p1[(0, 0)] as f32,
        cx: p1[(0, 2)] as f32,
        cy: p1[(1, 2)] as f32,
    }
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

/// The band matcher's configuration for rectified images `width` wide searching `num`
/// disparities (the settings a sensor image carries).
pub fn band_config(width: usize, num: u16) -> StereoConfig {
    weldstereo_core::sensor::band_matcher(width, num)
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
        let matcher = FrameMatcher::new(band_config(cal.width, setup.num))?;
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

/// Frames each reported measure is the median of, by default.
pub const SMOOTH_FRAMES: usize = weldstereo_core::sensor::SMOOTH_FRAMES;

/// Settings of the profile stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProfileSettings {
    /// The core section stage's (its `floor_mm` and `top_mm` follow the band).
    pub section: SectionConfig,
    /// The heights band matching searches around the plate.
    pub band: Band,
    /// Frames each measure's median is taken over (1 = every frame's own measures).
    pub smooth_frames: usize,
    /// Match only a window of rows after a measured frame (on by default).
    pub tracking: bool,
    /// The weld spec each profile is judged against.
    pub spec: Option<SpecSource>,
    /// Travel speed, mm/s, placing each profile along the weld.
    pub travel_mm_s: Option<f64>,
    /// Frames come with their positions along the weld.
    pub positions: bool,
    /// The pool's grey level: fixed, or (the default) each frame's from the histogram of the
    /// frames before ([`Levels`](weldstereo_core::profile::levels::Levels)).
    pub pool_level: Level,
    /// The glare level, likewise: lock-on and the matcher ignore pixels at or above it.
    pub glare_level: Level,
}

impl Default for ProfileSettings {
    fn default() -> Self {
        Self {
            section: SectionConfig::default(),
            band: Band::default(),
            smooth_frames: SMOOTH_FRAMES,
            tracking: true,
            spec: None,
            travel_mm_s: None,
            positions: false,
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

/// The core weld sensor's configuration for a calibration: its rectified camera, `Q` and the
/// settings.
pub fn sensor_config(cal: &Calibration, shape: TableShape, s: &ProfileSettings) -> SensorConfig {
    let camera = rectified_camera(cal);
    let mut cfg = SensorConfig::new((cal.width, cal.height), shape, q_rows(cal), camera);
    cfg.band = weldstereo_core::sensor::band::Band {
        below_mm: s.band.below_mm as f32,
        above_mm: s.band.above_mm as f32,
        margin_px: s.band.margin_px as f32,
    };
    // The section's floor and top follow the band (the sensor takes them from the band it
    // sets up), as a sensor image's do.
    cfg.section = SectionConfig {
        floor_mm: cfg.band.below_mm,
        top_mm: cfg.band.above_mm,
        ..s.section
    };
    cfg.smooth_frames = s.smooth_frames;
    cfg.tracking = s.tracking;
    cfg.spec = s.spec;
    cfg.travel_mm_s = s.travel_mm_s;
    cfg.positions = s.positions;
    cfg.pool_level = s.pool_level;
    cfg.glare_level = s.glare_level;
    cfg
}

/// What the host holds for the core weld sensor: the base remap tables fitted from the
/// calibration and the arena.
pub struct SensorParts {
    cfg: SensorConfig,
    left: Vec<i16>,
    right: Vec<i16>,
    arena: Vec<u64>,
    memory: Memory,
}

impl SensorParts {
    /// Fit the tables of `cal` and size the sensor's memory for `settings`.
    pub fn new(cal: &Calibration, settings: &ProfileSettings) -> Result<Self, Error> {
        let (shape, left) = cal.remap_table(0, DEFAULT_GRID_LOG2)?;
        let (_, right) = cal.remap_table(1, DEFAULT_GRID_LOG2)?;
        Self::with_tables(sensor_config(cal, shape, settings), left, right)
    }

    /// The parts of a sensor image (`calib export`'s): its configuration
    /// ([`SensorConfig::from_image`]) and tables, as a board boots from it.
    pub fn from_image(bytes: &[u8]) -> Result<Self, Error> {
        let failed =
            |e: weldstereo_core::sensor::image::ImageError| Error(format!("sensor image: {e}"));
        let img = weldstereo_core::sensor::image::SensorImage::parse(bytes).map_err(failed)?;
        let cfg = SensorConfig::from_image(&img).map_err(failed)?;
        let n = cfg.shape.entries();
        let (mut left, mut right) = (vec![0; n], vec![0; n]);
        img.left_table_into(&mut left).map_err(failed)?;
        img.right_table_into(&mut right).map_err(failed)?;
        Self::with_tables(cfg, left, right)
    }

    /// The parts over these tables' nodes: the memory sized, the arena allocated.
    fn with_tables(cfg: SensorConfig, left: Vec<i16>, right: Vec<i16>) -> Result<Self, Error> {
        let memory = cfg
            .memory(
                &RemapTable::new(cfg.shape, &left)?,
                &RemapTable::new(cfg.shape, &right)?,
            )
            .map_err(|e| Error(format!("weld sensor: {e}")))?;
        Ok(Self {
            cfg,
            left,
            right,
            arena: vec![0; memory.arena_words()],
            memory,
        })
    }

    /// The sensor's configuration.
    pub fn config(&self) -> &SensorConfig {
        &self.cfg
    }

    /// The sensor's memory per stage.
    pub fn memory(&self) -> Memory {
        self.memory
    }

    /// The sensor over these parts.
    pub fn sensor(&mut self) -> Result<WeldSensor<'_>, Error> {
        let shape = self.cfg.shape;
        let left = RemapTable::new(shape, &self.left)?;
        let right = RemapTable::new(shape, &self.right)?;
        WeldSensor::new(self.cfg, left, right, &mut self.arena)
            .map_err(|e| Error(format!("weld sensor: {e}")))
    }
}

/// Push a raw pair through the sensor row by row; gives the report now due (that of the frame
/// [`WeldSensor::latency_frames`] before, see [`Frame::finish`]). A pair of the wrong size is
/// skipped, flagged `bad-frame`: the error is returned and the report then due is
/// [`WeldSensor::report`].
///
/// [`Frame::finish`]: weldstereo_core::sensor::Frame::finish
pub fn feed<'s>(
    sensor: &'s mut WeldSensor<'_>,
    left: &Grey,
    right: &Grey,
    stamp: Stamp,
) -> Result<Option<&'s Report>, Error> {
    let (w, h) = sensor.config().raw_size;
    for (name, img) in [("left", left), ("right", right)] {
        if (img.width, img.height) != (w, h) {
            sensor.skip_frame(stamp, Status::BAD_FRAME);
            return Err(Error(format!(
                "{name} frame is {}x{}, the calibration's {w}x{h}",
                img.width, img.height
            )));
        }
    }
    let mut frame = sensor.start_frame(stamp);
    for y in 0..h {
        // Sizes are checked above: a row error here cannot happen, and would be flagged.
        let _ = frame.push_row(left.row(y), right.row(y));
    }
    Ok(frame.finish())
}

/// [`feed`] with the band's disparities given (true px, NaN = none, row-major over the rectified
/// image: recorded maps, another matcher's, the synthetic camera's truth) in place of the
/// sensor's matcher, as an FPGA beside the CPU would give them: the host rectifies the left view
/// with the base table and hands each row with its disparity row to the sensor. Frames that do
/// not match (lock-on) take the raw rows. Gives the report now due, as [`feed`].
pub fn feed_matched<'s>(
    sensor: &'s mut WeldSensor<'_>,
    left: &Grey,
    right: &Grey,
    disparity: &[f32],
    stamp: Stamp,
) -> Result<Option<&'s Report>, Error> {
    let cfg = *sensor.config();
    let (w, h) = cfg.raw_size;
    let (rw, rh) = (cfg.shape.width, cfg.shape.height);
    if (left.width, left.height, right.width, right.height) != (w, h, w, h)
        || disparity.len() != rw * rh
    {
        sensor.skip_frame(stamp, Status::BAD_FRAME);
        return Err(Error(format!(
            "frame or disparities do not fit the calibration's {w}x{h}"
        )));
    }
    let (tl, _) = sensor.tables();
    let rc = weldstereo_core::rectify::RectifyConfig {
        raw_width: w,
        raw_height: h,
        max_ring_rows: cfg.max_ring_rows,
    };
    let mut storage = vec![0u64; rc.working_memory_words(&tl, &tl)?];
    let mut rect = StereoRectifier::new(rc, tl, tl, &mut storage)?;
    let mut frame = sensor.start_frame(stamp);
    let Some(band) = frame.band() else {
        for y in 0..h {
            let _ = frame.push_row(left.row(y), right.row(y));
        }
        return Ok(frame.finish());
    };
    let mut raw = vec![INVALID; rw];
    let shift = band.setup.shift;
    let top = f32::from(band.setup.num) * 16.0;
    let mut give = |r: RectifiedRow<'_>| {
        let v = r.y as usize;
        let row = disparity.get(v * rw..(v + 1) * rw).unwrap_or_default();
        for (u, (o, &d)) in raw.iter_mut().zip(row).enumerate() {
            let q = ((d - shift.at(u as f32, v as f32)) * 16.0).round();
            *o = if q.is_finite() && (0.0..top).contains(&q) {
                q as u16
            } else {
                INVALID
            };
        }
        let _ = frame.push_matched(v, (r.left, r.left_valid), &raw);
    };
    let mut failed = None;
    for y in 0..h {
        if let Err(e) = rect.push_row(left.row(y), right.row(y), &mut give) {
            failed = Some(Error(format!("raw row {y}: {e}")));
            break;
        }
    }
    if failed.is_none() {
        rect.finish(&mut give);
    }
    // The frame is concluded either way: every frame started gives its report.
    let due = frame.finish();
    match failed {
        Some(e) => Err(e),
        None => Ok(due),
    }
}

/// The host's view of a sensor report, with its frame's section `points` (from
/// [`WeldSensor::points`] right after that frame: the report may leave frames later).
pub fn frame_result(r: &Report, points: Vec<(f32, f32)>) -> FrameResult {
    let o = &r.outcome;
    FrameResult {
        pool: o.pool,
        profile_row: o.profile_row,
        measures: o.measures,
        fillet: o.fillet,
        pool_mm: o.pool_mm,
        center_offset_mm: o.center_offset_mm,
        valid_fraction: o.valid_fraction,
        section_rows: o.section_rows.clone(),
        section_columns: o.section_columns.clone(),
        flags: o.flags,
        points,
        raw: r.raw,
    }
}

/// A raw pair matched whole in the sensor's current band, for the files `--save` writes and the
/// report's snapshot: the rectified views and the band's disparities (true px, NaN = none). The
/// left view only, before the sensor is locked on.
pub fn inspect(sensor: &WeldSensor<'_>, left: &Grey, right: &Grey) -> Result<LastFrame, Error> {
    let cfg = sensor.config();
    let (w, h) = (cfg.shape.width, cfg.shape.height);
    let (tl, tr) = sensor.tables();
    let band = sensor.band_table();
    let right_table = band.map_or(tr, |b| b.0);
    let rc = weldstereo_core::rectify::RectifyConfig {
        raw_width: cfg.raw_size.0,
        raw_height: cfg.raw_size.1,
        max_ring_rows: cfg.max_ring_rows + weldstereo_core::sensor::RING_SLACK_ROWS,
    };
    let mut storage = vec![0u64; rc.working_memory_words(&tl, &right_table)?];
    let mut rect = StereoRectifier::new(rc, tl, right_table, &mut storage)?;
    let mut last = LastFrame::default();
    let mut valid = (Vec::with_capacity(w * h), Vec::with_capacity(w * h));
    let mut keep = |r: RectifiedRow<'_>| {
        last.left.extend_from_slice(r.left);
        last.right.extend_from_slice(r.right);
        valid.0.extend_from_slice(r.left_valid);
        valid.1.extend_from_slice(r.right_valid);
    };
    for y in 0..left.height.min(right.height) {
        rect.push_row(left.row(y), right.row(y), &mut keep)
            .map_err(|e| Error(format!("raw row {y}: {e}")))?;
    }
    rect.finish(&mut keep);
    let Some((_, setup)) = band else {
        last.disparity = vec![f32::NAN; w * h];
        return Ok(last);
    };
    let m = StereoConfig {
        width: w,
        min_disparity: 0,
        num_disparities: setup.num,
        ..cfg.matcher
    };
    let mut storage = vec![0u64; m.working_memory_words()?];
    let mut matcher = StereoMatcher::new(m, &mut storage)?;
    let mut out = vec![INVALID; w];
    let mut disp = Vec::with_capacity(w * h);
    let mut put = |row: &[u16], v: usize| {
        disp.extend(
            row.iter()
                .enumerate()
                .map(|(u, &d)| setup.shift.disparity_above(d, u, v)),
        );
    };
    let rows = last.left.len() / w.max(1);
    let mut next = 0;
    for v in 0..rows {
        let at = v * w..(v + 1) * w;
        let (Some(l), Some(r), Some(lv), Some(rv)) = (
            last.left.get(at.clone()),
            last.right.get(at.clone()),
            valid.0.get(at.clone()),
            valid.1.get(at),
        ) else {
            break;
        };
        let got = matcher
            .push_row_masked(l, r, lv, rv, &mut out)
            .map_err(|e| Error(format!("rectified row {v}: {e}")))?;
        if got.is_some() {
            put(&out, next);
            next += 1;
        }
    }
    while matcher.finish(&mut out).is_some() {
        put(&out, next);
        next += 1;
    }
    last.disparity = disp;
    Ok(last)
}

/// A frame's 3D points as a binary PLY: x, y, z in mm in the rectified left camera's frame,
/// coloured by the rectified left view's grey level.
pub fn cloud_ply(sensor: &WeldSensor<'_>, last: &LastFrame) -> Result<Vec<u8>, Error> {
    let cfg = sensor.config();
    let reproject = Reprojection::new(cfg.q)?;
    let w = cfg.shape.width.max(1);
    let mut body = Vec::new();
    let mut count = 0usize;
    for (i, d) in last.disparity.iter().enumerate() {
        let Some(p) = reproject.point((i % w) as f32, (i / w) as f32, *d) else {
            continue;
        };
        for c in [p.x, p.y, p.z] {
            body.extend_from_slice(&c.to_le_bytes());
        }
        let g = last.left.get(i).copied().unwrap_or(0);
        body.extend_from_slice(&[g, g, g]);
        count += 1;
    }
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment weldstereo band points, mm, rectified left camera frame\nelement vertex {count}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    .into_bytes();
    out.extend_from_slice(&body);
    Ok(out)
}
