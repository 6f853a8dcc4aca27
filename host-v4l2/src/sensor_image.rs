//! The sensor image `weldstereo calib export` writes: a calibration, its remap tables and the
//! weld settings as the core's [`weldstereo_core::sensor::image`] binary, which a board parses
//! at boot without allocating.

use crate::calib::Calibration;
use crate::weld::{band_config, q_rows, rectified_camera, sensor_config, ProfileSettings};
use crate::Error;
use weldstereo_core::profile::levels::Level;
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

/// The profile stage's settings as the image carries them: everything of `s` the sensor's
/// configuration takes ([`sensor_config`](crate::weld::sensor_config)) but the spec.
pub fn weld_settings(s: &ProfileSettings) -> WeldSettings {
    let c = &s.section;
    let fixed = |l: Level| match l {
        Level::Auto => None,
        Level::Fixed(v) => Some(v),
    };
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
        travel_mm_s: s.travel_mm_s,
        tracking: s.tracking,
        positions: s.positions,
        pool_fixed: fixed(s.pool_level),
        glare_fixed: fixed(s.glare_level),
        working_range_mm: weldstereo_core::sensor::WORKING_RANGE_MM,
    }
}

/// The spec of `s` as the image carries it: placed when a travel speed or positions place the
/// profiles, as `run` and the sensor judge.
pub fn spec_settings(s: &ProfileSettings) -> Option<SpecSettings> {
    s.spec.map(|source| SpecSettings {
        source,
        placed: s.travel_mm_s.is_some() || s.positions,
    })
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

/// The image of `cal` (tables of grid step `2^grid_log2`) with the band matcher's settings and
/// `settings` (the weld's, the travel speed, the spec): the core's
/// [`SensorConfig::from_image`](weldstereo_core::sensor::SensorConfig::from_image) gives back
/// the configuration [`SensorParts::new`](crate::weld::SensorParts::new) builds from `cal` and
/// `settings`.
pub fn build(
    cal: &Calibration,
    grid_log2: u8,
    settings: &ProfileSettings,
) -> Result<Vec<u8>, Error> {
    let (geometry, left, right) = geometry(cal, grid_log2)?;
    // What the host's sensor takes from its own defaults, as the host's sensor has it.
    let host = sensor_config(cal, geometry.shape, settings);
    let parts = SensorImageParts {
        matcher: matcher_settings(),
        weld: WeldSettings {
            working_range_mm: host.working_range_mm,
            ..weld_settings(settings)
        },
        spec: spec_settings(settings),
        ..SensorImageParts::new(geometry, &left, &right)
    };
    encode(&parts)
}
