//! The sensor image `weldstereo calib export` writes: a calibration, its remap tables and the
//! weld settings as the core's [`weldstereo_core::sensor::image`] binary, which a board parses
//! at boot without allocating.

use crate::calib::Calibration;
use crate::weld::{band_config, q_rows, rectified_camera, ProfileSettings};
use crate::Error;
use weldstereo_core::sensor::image::{
    self, Geometry, MatcherSettings, SensorImage, SensorImageParts, SpecSettings, WeldSettings,
};

/// A calibration's geometry and its two remap tables (grid step `2^grid_log2`), fitted as
/// `run` fits them.
pub fn geometry(cal: &Calibration, grid_log2: u8) -> Result<(Geometry, Vec<i16>, Vec<i16>), Error> {
    let (shape, left) = cal.remap_table(0, grid_log2)?;
    let (_, right) = cal.remap_table(1, grid_log2)?;
    let geometry = Geometry {
        raw_width: cal.width,
        raw_height: cal.height,
        shape,
        q: q_rows(cal),
        focal_px: cal.rect.focal(),
        baseline_mm: cal.rect.baseline(),
        camera: rectified_camera(cal),
    };
    Ok((geometry, left, right))
}

/// The band matcher's settings (`run`'s, [`band_config`]).
pub fn matcher_settings() -> MatcherSettings {
    MatcherSettings::from_config(&band_config(0, 0))
}

/// The profile stage's settings and the travel speed as the image carries them.
pub fn weld_settings(s: &ProfileSettings, travel_mm_s: Option<f64>) -> WeldSettings {
    let c = &s.section;
    WeldSettings {
        behind_mm: c.behind_mm,
        slab_mm: c.slab_mm,
        spacing_mm: c.spacing_mm,
        smooth_frames: s.smooth_frames,
        band_below_mm: s.band.below_mm,
        band_above_mm: s.band.above_mm,
        band_margin_px: s.band.margin_px,
        raised_mm: c.raised_mm,
        pool_min_px: c.pool_min_px,
        pool_level: c.pool_level,
        travel_mm_s,
    }
}

/// The parts checked as a board will check them, encoded, and parsed back.
pub fn encode(parts: &SensorImageParts<'_>) -> Result<Vec<u8>, Error> {
    let failed = |e: image::ImageError| Error(format!("sensor image: {e}"));
    parts.check().map_err(failed)?;
    let mut bytes = vec![0; image::encoded_len(parts).map_err(failed)?];
    image::write(parts, &mut bytes).map_err(failed)?;
    SensorImage::parse(&bytes).map_err(failed)?;
    Ok(bytes)
}

/// The image of `cal` with the band matcher's settings, `settings`, `travel_mm_s` and `spec`.
pub fn build(
    cal: &Calibration,
    grid_log2: u8,
    settings: &ProfileSettings,
    travel_mm_s: Option<f64>,
    spec: Option<SpecSettings>,
) -> Result<Vec<u8>, Error> {
    let (geometry, left, right) = geometry(cal, grid_log2)?;
    let parts = SensorImageParts {
        matcher: matcher_settings(),
        weld: weld_settings(settings, travel_mm_s),
        spec,
        ..SensorImageParts::new(geometry, &left, &right)
    };
    encode(&parts)
}
