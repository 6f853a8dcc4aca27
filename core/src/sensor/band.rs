//! The band: the heights around the locked plate that the matcher searches, the plate's
//! disparity plane folded into the right remap table so the band starts at disparity zero, and
//! the lock-on windows over the working range.

use crate::geometry::{Plane, Reprojection};
use crate::lockon::LockOnConfig;

/// Heights around the plate that band matching searches, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// Below the plate (undercut, plate wobble).
    pub below_mm: f32,
    /// Above the plate (the bead; a lap joint's band reaches at least 2 mm above its upper
    /// plate whatever this says).
    pub above_mm: f32,
    /// Extra disparity on each side for the lock's error, px.
    pub margin_px: f32,
}

impl Default for Band {
    /// 1.5 mm below, 8 mm above, 6 px of margin.
    fn default() -> Self {
        Self {
            below_mm: 1.5,
            above_mm: 8.0,
            margin_px: 6.0,
        }
    }
}

/// Heights searched around the lock when looking for a lap joint's second plate, mm.
pub const SURVEY_MM: f32 = 12.0;

/// A lap joint's band reaches this far above its upper plate, mm.
pub const LAP_HEADROOM_MM: f32 = 2.0;

/// Band matching around a plate: the right view is shifted by `shift(u, v)` so the band starts
/// at disparity zero, and the matcher searches `num` disparities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BandSetup {
    /// `d = matched + shift.at(u, v)`, px.
    pub shift: Plane,
    /// Disparities searched (a multiple of 16).
    pub num: u16,
    /// Disparity per mm of height at the plate's nearest corner, px.
    pub px_per_mm: f32,
}

/// Why a band cannot be set up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BandError {
    /// The plate plane lies behind the cameras at every corner of the image.
    BehindCameras,
    /// The band needs more disparities than the matcher holds.
    TooWide {
        /// Disparities the band needs.
        needed: u16,
        /// Most the sensor's matcher holds.
        max: u16,
    },
}

impl core::fmt::Display for BandError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BehindCameras => write!(f, "the plate plane lies behind the cameras"),
            Self::TooWide { needed, max } => write!(
                f,
                "the band needs {needed} disparities, the matcher holds {max}: the plate is too near for this band"
            ),
        }
    }
}

/// The band for a plate whose disparity plane is `plate`, on a rectified `(width, height)`
/// image seen through `reproject`, searching `band`'s heights; at most `max` disparities.
///
/// ```
/// use weldstereo_core::geometry::{Plane, Reprojection};
/// use weldstereo_core::sensor::band::{setup, Band};
/// // f 1000 px, baseline 50 mm: a plate at 200 mm lies at d = 250 px, 1.25 px per mm.
/// let q = [[1.0, 0.0, 0.0, -320.0], [0.0, 1.0, 0.0, -240.0], [0.0, 0.0, 0.0, 1000.0], [0.0, 0.0, 0.02, 0.0]];
/// let r = Reprojection::new(q).unwrap();
/// let plate = Plane { a: 0.0, b: 0.0, c: 250.0 };
/// let s = setup(&r, (640, 480), &plate, Band::default(), 128).unwrap();
/// assert_eq!(s.num, 32);
/// assert!((s.px_per_mm - 1.25).abs() < 0.01);
/// assert!(setup(&r, (640, 480), &plate, Band::default(), 16).is_err());
/// ```
pub fn setup(
    reproject: &Reprojection,
    (w, h): (usize, usize),
    plate: &Plane,
    band: Band,
    max: u16,
) -> Result<BandSetup, BandError> {
    let (wf, hf) = (w as f32 - 1.0, h as f32 - 1.0);
    let mut px_per_mm: f64 = 0.0;
    for (u, v) in [(0.0, 0.0), (wf, 0.0), (0.0, hf), (wf, hf)] {
        let Some(z) = reproject
            .point(u, v, plate.at(u, v))
            .map(|p| f64::from(p.z))
        else {
            continue;
        };
        // The disparity's change per mm of depth there: d = f b / z.
        if z.is_finite() && z > 0.0 {
            px_per_mm = px_per_mm.max(reproject.focal_baseline() / (z * z));
        }
    }
    if px_per_mm <= 0.0 {
        return Err(BandError::BehindCameras);
    }
    let (lo, needed) = band.span(px_per_mm);
    if needed > max || usize::from(needed) > w / 2 {
        return Err(BandError::TooWide { needed, max });
    }
    Ok(BandSetup {
        shift: Plane {
            c: plate.c - lo as f32,
            ..*plate
        },
        num: needed,
        px_per_mm: px_per_mm as f32,
    })
}

impl Band {
    /// The band's disparities below the plate (px) and its disparities searched (a multiple of
    /// 16) where a mm of height is `px_per_mm` px of disparity.
    pub(crate) fn span(&self, px_per_mm: f64) -> (f64, u16) {
        let lo = f64::from(self.below_mm) * px_per_mm + f64::from(self.margin_px);
        let hi = f64::from(self.above_mm) * px_per_mm + f64::from(self.margin_px);
        let needed = libm::ceil((lo + hi) / 16.0).clamp(1.0, 4095.0) as u16 * 16;
        (lo, needed)
    }
}

/// Height above the highest point of a window frame's profile row that the next window frame's
/// band reaches, mm. A bead grows far less from one frame to the next (an undersized stretch's
/// end: 0.8 mm on the synthetic presets); one that outgrows it is capped near the band's top,
/// and the band grows again from there the frame after.
pub const WINDOW_HEADROOM_MM: f32 = 2.0;

/// The disparities a window frame searches after a frame whose profile row rose `top_mm` above
/// the plate: from the floor of `setup` (the same shift, so the right table stays folded) to
/// [`WINDOW_HEADROOM_MM`] above `top_mm`, never above `band`'s top, in the band's multiples of
/// 16.
///
/// ```
/// use weldstereo_core::geometry::Plane;
/// use weldstereo_core::sensor::band::{window_num, Band, BandSetup};
/// let setup = BandSetup { shift: Plane::default(), num: 48, px_per_mm: 2.76 };
/// assert_eq!(window_num(&setup, Band::default(), 1.9), 32);
/// assert_eq!(window_num(&setup, Band::default(), 5.0), 48);
/// assert_eq!(window_num(&setup, Band::default(), f32::NAN), 32);
/// ```
pub fn window_num(setup: &BandSetup, band: Band, top_mm: f32) -> u16 {
    let above = (top_mm.max(0.0) + WINDOW_HEADROOM_MM).min(band.above_mm);
    let (_, num) = Band {
        above_mm: above,
        ..band
    }
    .span(f64::from(setup.px_per_mm));
    num.clamp(16, setup.num.max(16))
}

/// The band's heights for a joint: a lap joint's reaches [`LAP_HEADROOM_MM`] above its upper
/// plate, `step_mm` above the lower.
///
/// ```
/// use weldstereo_core::sensor::band::{for_joint, Band};
/// assert_eq!(for_joint(Band::default(), None).above_mm, 8.0);
/// assert_eq!(for_joint(Band::default(), Some(7.0)).above_mm, 9.0);
/// ```
pub fn for_joint(band: Band, lap_step_mm: Option<f32>) -> Band {
    match lap_step_mm {
        Some(step) => Band {
            above_mm: band.above_mm.max(step + LAP_HEADROOM_MM),
            ..band
        },
        None => band,
    }
}

/// The survey's band: [`SURVEY_MM`] on each side of the lock.
pub fn survey(band: Band) -> Band {
    Band {
        below_mm: SURVEY_MM,
        above_mm: SURVEY_MM,
        ..band
    }
}

/// Most lock-on windows over a working range.
pub const MAX_LOCK_WINDOWS: usize = 32;

/// The lock-on windows' offsets (full-resolution px) covering the working range `range_mm`
/// (near, far): each window spans `disparities x factor` px, and they overlap by a sixth.
///
/// ```
/// use weldstereo_core::geometry::Reprojection;
/// use weldstereo_core::lockon::LockOnConfig;
/// use weldstereo_core::sensor::band::lock_windows;
/// let q = [[1.0, 0.0, 0.0, -320.0], [0.0, 1.0, 0.0, -240.0], [0.0, 0.0, 0.0, 1000.0], [0.0, 0.0, 0.02, 0.0]];
/// let r = Reprojection::new(q).unwrap();
/// // 80 mm: 625 px; 400 mm: 125 px; windows of 192 px every 160 px.
/// let w = lock_windows(&r, &LockOnConfig::new(640), (80.0, 400.0));
/// assert_eq!(w.as_slice(), &[93, 253, 413, 573]);
/// ```
pub fn lock_windows(
    reproject: &Reprojection,
    cfg: &LockOnConfig,
    range_mm: (f32, f32),
) -> heapless::Vec<i32, MAX_LOCK_WINDOWS> {
    let mut out = heapless::Vec::new();
    let (Some(near), Some(far)) = (
        reproject.disparity_at_depth(range_mm.0),
        reproject.disparity_at_depth(range_mm.1),
    ) else {
        return out;
    };
    let span = i32::from(cfg.disparities) * cfg.factor as i32;
    let step = (span * 5 / 6).max(1);
    let lo = libm::floorf(far.min(near)) as i32 - span / 6;
    let hi = libm::ceilf(far.max(near)) as i32;
    let mut o = lo;
    while o <= hi && out.push(o).is_ok() {
        o += step;
    }
    out
}
