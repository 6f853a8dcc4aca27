//! The weld pipeline on whole frames: plate lock-on (and, to come, band matching and the bead
//! profile), driving the core stage by stage.

use crate::calib::Calibration;
use crate::calib::DEFAULT_GRID_LOG2;
use crate::frame::FrameMatcher;
use crate::image_io::Grey;
use crate::rectify::FrameRectifier;
use crate::Error;
use weldstereo_core::disparity::{INVALID, SUBPIXEL_SCALE};
use weldstereo_core::geometry::{Plane, Reprojection};
use weldstereo_core::lockon::{Lock, LockOn, LockOnConfig};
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

/// Match a raw pair in the band: true disparities (px, NaN = none), row-major.
pub fn band_disparities(
    cal: &Calibration,
    setup: &BandSetup,
    left: &Grey,
    right: &Grey,
) -> Result<Vec<f32>, Error> {
    let shift = setup.shift;
    let mut rect = FrameRectifier::shifted(cal, DEFAULT_GRID_LOG2, 128, &|u, v| {
        f64::from(shift.at(u as f32, v as f32))
    })?;
    let mut cfg = StereoConfig::new(cal.width, setup.num);
    cfg.validity = true;
    cfg.glare = Some(GLARE);
    let mut matcher = FrameMatcher::new(cfg)?;
    let raw = matcher.run_raw(&mut rect, left, right)?;
    let w = cal.width;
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
