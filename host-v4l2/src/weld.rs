//! The weld pipeline on whole frames: plate lock-on (and, to come, band matching and the bead
//! profile), driving the core stage by stage.

use crate::calib::Calibration;
use crate::calib::DEFAULT_GRID_LOG2;
use crate::frame::FrameMatcher;
use crate::image_io::Grey;
use crate::rectify::FrameRectifier;
use crate::Error;
use weldstereo_core::disparity::{INVALID, SUBPIXEL_SCALE};
use weldstereo_core::geometry::{fit_plane_robust, Plane, Reprojection};
use weldstereo_core::lockon::{Lock, LockOn, LockOnConfig};
use weldstereo_core::profile::{
    measure, MeasureConfig, Measures, PlatePlane, Pool, PoolTracker, Section, Travel, Unmeasured,
};
use weldstereo_core::rectify::RectifiedRow;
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
/// the plane with the most support.
pub fn lock_on(
    cal: &Calibration,
    rect: &mut FrameRectifier,
    left: &Grey,
    right: &Grey,
) -> Result<Option<Lock>, Error> {
    let cfg = LockOnConfig::new(cal.width);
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

/// Grey level from which a rectified pixel counts as glare and is not matched.
pub const GLARE: u8 = 250;

/// Heights around the plate that band matching searches, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// Below the plate (undercut, plate wobble).
    pub below_mm: f64,
    /// Above the plate (bead, fillet's upper plate).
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
    shift: Plane,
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
        cfg.validity = true;
        cfg.glare = Some(GLARE);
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

    /// Match a raw pair in the band: true disparities (px, NaN = none), row-major. Each
    /// rectified row goes to `seen` on the way.
    pub fn run(
        &mut self,
        left: &Grey,
        right: &Grey,
        seen: impl FnMut(&RectifiedRow<'_>),
    ) -> Result<Vec<f32>, Error> {
        let raw = self
            .matcher
            .run_raw_with(&mut self.rect, left, right, seen)?;
        let w = left.width.max(1);
        let shift = self.shift;
        Ok(raw
            .iter()
            .enumerate()
            .map(|(i, &d)| {
                if d == INVALID {
                    f32::NAN
                } else {
                    let (u, v) = ((i % w) as f32, (i / w) as f32);
                    f32::from(d) / f32::from(SUBPIXEL_SCALE) + shift.at(u, v)
                }
            })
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

/// How far the section may step back from its set distance, in steps of [`STEP_BACK_MM`].
const STEPS_BACK: usize = 8;
/// Step of the section's retreat when a toe is hidden, mm.
const STEP_BACK_MM: f32 = 0.25;

/// Settings of the profile stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProfileSettings {
    /// Distance of the cross-section behind the freeze line, mm.
    pub behind_mm: f32,
    /// Lateral spacing of the resampled profile, mm.
    pub spacing_mm: f32,
    /// Grey level from which a rectified pixel belongs to the pool.
    pub pool_level: u8,
    /// Pool pixels a row needs to count as a pool row.
    pub pool_min_px: u32,
    /// Height above the plate that marks a pixel as bead when finding the bead's side, mm.
    pub raised_mm: f32,
}

impl Default for ProfileSettings {
    fn default() -> Self {
        Self {
            behind_mm: 2.0,
            spacing_mm: 0.1,
            pool_level: 200,
            pool_min_px: 6,
            raised_mm: 0.3,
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
    /// The measures.
    pub measures: Option<Measures>,
    /// Bead centre from the image centre column, mm, positive to the image's right.
    pub center_offset_mm: Option<f32>,
    /// Valid 3D points on the profile rows.
    pub valid_fraction: f32,
    /// What went wrong, if anything.
    pub flags: Vec<&'static str>,
    /// The resampled profile: lateral position and height above the plate line, mm.
    pub points: Vec<(f32, f32)>,
}

/// The weld pipeline on whole frames: band matching around the locked plate, plate refinement,
/// pool and freeze line, the cross-section and its measures.
pub struct WeldPipeline {
    cal: Calibration,
    /// The band in use.
    pub setup: BandSetup,
    /// The plate's disparity plane (full-resolution px).
    pub plate_disparity: Plane,
    band: BandMatcher,
    reproject: Reprojection,
    plate: PlatePlane,
    settings: ProfileSettings,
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
        let lock = lock_on(&cal, &mut plain, left, right)?
            .ok_or_else(|| Error("lock-on: no plate found between 80 and 400 mm".into()))?;
        let setup = band(&cal, &lock, Band::default())?;
        let band = BandMatcher::new(&cal, &setup)?;
        let reproject = Reprojection::new(q_rows(&cal))?;
        let plate = plate_plane(&reproject, &lock.plane, &cal)
            .ok_or_else(|| Error("lock-on: the plate plane is degenerate".into()))?;
        Ok(Self {
            cal,
            setup,
            plate_disparity: lock.plane,
            band,
            reproject,
            plate,
            settings,
        })
    }

    /// Working memory of the core stages (rectifier with tables, matcher), bytes.
    pub fn working_memory_bytes(&self) -> usize {
        self.band.working_memory_bytes()
    }

    /// Process one raw frame pair.
    pub fn process(&mut self, left: &Grey, right: &Grey) -> Result<FrameResult, Error> {
        let (w, h) = (self.cal.width, self.cal.height);
        // The rectified left rows are kept for the pool as they pass into the matcher.
        let mut rectified_left = Vec::with_capacity(w * h);
        let disp = self
            .band
            .run(left, right, |r| rectified_left.extend_from_slice(r.left))?;
        self.refine_plate(&disp);
        let mut tracker = PoolTracker::default();
        for v in 0..h {
            let Some(row) = rectified_left.get(v * w..(v + 1) * w) else {
                break;
            };
            if let Some(c) = tracker.centre() {
                let at = (c.round() as usize).min(w - 1);
                // A pool pixel at the centre column, or next to it (noise).
                let lo = at.saturating_sub(1);
                if row[lo..=(at + 1).min(w - 1)]
                    .iter()
                    .any(|&p| p >= self.settings.pool_level)
                {
                    tracker.on_centre();
                }
            }
            let (mut bright, mut sum, mut raised) = (0u32, 0f64, 0u32);
            for (u, &p) in row.iter().enumerate() {
                if p >= self.settings.pool_level {
                    bright += 1;
                    sum += u as f64;
                } else if let Some(pt) = self.reproject.point(u as f32, v as f32, disp[v * w + u]) {
                    if self.plate.height(pt) > self.settings.raised_mm {
                        raised += 1;
                    }
                }
            }
            tracker.push_row(bright, sum, raised, self.settings.pool_min_px);
        }
        let mut out = FrameResult {
            pool: tracker.finish(),
            ..FrameResult::default()
        };
        let Some(pool) = out.pool else {
            out.flags.push("no-pool");
            return Ok(out);
        };
        // The section `behind_mm` behind the freeze line; where glare or the pool's halo hides a
        // toe there, step back over solid metal until both toes are seen.
        for k in 0..=STEPS_BACK {
            let behind = self.settings.behind_mm + k as f32 * STEP_BACK_MM;
            let Some(row) = self.profile_row(&pool, behind) else {
                break;
            };
            let mut attempt = FrameResult {
                pool: out.pool,
                flags: Vec::new(),
                ..FrameResult::default()
            };
            attempt.profile_row = Some(row);
            self.measure_row(row as usize, &disp, &mut attempt);
            let hidden = attempt.flags.contains(&Unmeasured::ToeHidden.name());
            if !hidden || k == STEPS_BACK {
                if k > 0 && !hidden {
                    attempt.flags.push("moved-back");
                }
                return Ok(attempt);
            }
        }
        out.flags.push("no-profile-row");
        Ok(out)
    }

    /// Refit the plate's disparity plane to this frame's disparities (every 4th pixel).
    fn refine_plate(&mut self, disp: &[f32]) {
        let w = self.cal.width;
        let samples: Vec<[f32; 3]> = disp
            .iter()
            .enumerate()
            .filter(|(i, d)| {
                d.is_finite() && (i % w).is_multiple_of(4) && (i / w).is_multiple_of(4)
            })
            .map(|(i, d)| [(i % w) as f32, (i / w) as f32, *d])
            .collect();
        let threshold = (0.15 * self.setup.px_per_mm).max(0.5) as f32;
        if let Some(p) = fit_plane_robust(&samples, 3, threshold) {
            if let Some(plate) = plate_plane(&self.reproject, &p, &self.cal) {
                self.plate_disparity = p;
                self.plate = plate;
            }
        }
    }

    /// Where the ray through rectified left pixel `(u, v)` meets the plate.
    fn on_plate(&self, u: f32, v: f32) -> Option<[f32; 3]> {
        let p1 = &self.cal.rect.p1;
        let (f, cx, cy) = (p1[(0, 0)] as f32, p1[(0, 2)] as f32, p1[(1, 2)] as f32);
        let dir = [(u - cx) / f, (v - cy) / f, 1.0];
        let n = self.plate.normal;
        let along = n[0] * dir[0] + n[1] * dir[1] + n[2] * dir[2];
        if along.abs() < 1e-9 {
            return None;
        }
        let t = self.plate.offset / along;
        (t > 0.0).then(|| [dir[0] * t, dir[1] * t, dir[2] * t])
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
            if r < 1 || r >= self.cal.height as i64 - 1 {
                return None;
            }
            let p = self.on_plate(pool.column, r as f32)?;
            let d = ((p[0] - origin[0]).powi(2)
                + (p[1] - origin[1]).powi(2)
                + (p[2] - origin[2]).powi(2))
            .sqrt();
            if d >= behind_mm {
                return Some(r as u32);
            }
        }
    }

    /// Section and measures of rectified row `row` (with its neighbours).
    fn measure_row(&self, row: usize, disp: &[f32], out: &mut FrameResult) {
        let w = self.cal.width;
        let lateral = self.plate.lateral();
        let mut pts = Vec::new();
        let mut valid = 0usize;
        for r in row.saturating_sub(1)..=(row + 1).min(self.cal.height - 1) {
            for u in 0..w {
                if let Some(p) = self.reproject.point(u as f32, r as f32, disp[r * w + u]) {
                    let s = lateral[0] * p.x + lateral[1] * p.y + lateral[2] * p.z;
                    pts.push((s, self.plate.height(p)));
                    if r == row {
                        valid += 1;
                    }
                }
            }
        }
        out.valid_fraction = valid as f32 / w as f32;
        if pts.len() < 20 {
            out.flags.push("too-few-points");
            return;
        }
        let spacing = self.settings.spacing_mm;
        let lo = pts.iter().map(|p| p.0).fold(f32::INFINITY, f32::min);
        let hi = pts.iter().map(|p| p.0).fold(f32::NEG_INFINITY, f32::max);
        let n = (((hi - lo) / spacing).ceil() as usize + 1).min(8192);
        let (mut heights, mut counts) = (vec![0f32; n], vec![0u16; n]);
        let mut section = Section::new(lo, spacing, &mut heights, &mut counts);
        for (s, h) in &pts {
            section.add(*s, *h);
        }
        let bins = section.finish();
        match measure(bins, lo, spacing, &MeasureConfig::default()) {
            Ok(m) => {
                let centre = self.on_plate(self.cal.rect.p1[(0, 2)] as f32, row as f32);
                out.center_offset_mm = centre.map(|c| {
                    let sc = lateral[0] * c[0] + lateral[1] * c[1] + lateral[2] * c[2];
                    (m.toes.0 + m.toes.1) / 2.0 - sc
                });
                out.points = bins
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| v.is_finite())
                    .map(|(i, v)| {
                        let s = lo + i as f32 * spacing;
                        (s, v - m.plate.at(s))
                    })
                    .collect();
                out.measures = Some(m);
            }
            Err(why) => out.flags.push(why.name()),
        }
    }
}

/// The plate's 3D plane from its disparity plane, through three well-spread image points.
fn plate_plane(reproject: &Reprojection, plane: &Plane, cal: &Calibration) -> Option<PlatePlane> {
    let (w, h) = (cal.width as f32, cal.height as f32);
    let at = |u: f32, v: f32| reproject.point(u, v, plane.at(u, v));
    PlatePlane::through(
        at(0.1 * w, 0.1 * h)?,
        at(0.9 * w, 0.1 * h)?,
        at(0.5 * w, 0.9 * h)?,
    )
}
