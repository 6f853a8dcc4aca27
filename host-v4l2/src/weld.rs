//! The weld pipeline on whole frames: plate lock-on (and, to come, band matching and the bead
//! profile), driving the core stage by stage.

use crate::calib::Calibration;
use crate::image_io::Grey;
use crate::rectify::FrameRectifier;
use crate::Error;
use weldstereo_core::lockon::{Lock, LockOn, LockOnConfig};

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
