//! A synthetic weld scene: TOML in, with named presets. Lengths in mm, angles in degrees.

use crate::Error;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The kind of weld.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeldKind {
    /// A bead laid on a flat plate.
    BeadOnPlate,
    /// A fillet in the corner of a lap joint: the upper plate's edge on the lower plate.
    FilletLap,
}

/// A step of the bead size from some distance along the weld on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SizeStep {
    /// Plate position (mm along the weld) where the step starts.
    pub at_mm: f64,
    /// Length of the stepped stretch (mm).
    pub length_mm: f64,
    /// Factor on the width (bead) or legs (fillet) inside the stretch.
    pub width_factor: f64,
    /// Factor on the height (bead) or convexity (fillet) inside the stretch.
    pub height_factor: f64,
}

/// The weld bead (or fillet) and the joint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Bead {
    /// Bead-on-plate or fillet-lap.
    pub kind: WeldKind,
    /// Nominal width toe to toe (bead-on-plate).
    pub width_mm: f64,
    /// Nominal reinforcement height (bead-on-plate).
    pub height_mm: f64,
    /// Cross-section shape exponent p of `z = h (1 - |2y/w|^p)`: 2 convex, 4 and more flat.
    pub shape: f64,
    /// Relative amplitude of the slow width and height wander along the weld.
    pub wander: f64,
    /// Period of the wander along the weld.
    pub wander_period_mm: f64,
    /// Ripple pitch along the weld.
    pub ripple_pitch_mm: f64,
    /// Ripple amplitude.
    pub ripple_mm: f64,
    /// Undercut groove depth at each toe (0 = none).
    pub undercut_mm: f64,
    /// Undercut groove width.
    pub undercut_width_mm: f64,
    /// Lateral offset of the bead centre from the torch axis.
    pub offset_mm: f64,
    /// Fillet: leg on the lower plate.
    pub leg_horizontal_mm: f64,
    /// Fillet: leg up the upper plate's edge.
    pub leg_vertical_mm: f64,
    /// Fillet: convexity of the face above the straight line between the toes.
    pub convexity_mm: f64,
    /// Fillet: thickness of the upper plate.
    pub plate_thickness_mm: f64,
    /// Size steps (e.g. an undersized stretch).
    pub steps: Vec<SizeStep>,
}

impl Default for Bead {
    fn default() -> Self {
        Self {
            kind: WeldKind::BeadOnPlate,
            width_mm: 8.0,
            height_mm: 2.0,
            shape: 2.0,
            wander: 0.05,
            wander_period_mm: 40.0,
            ripple_pitch_mm: 0.7,
            ripple_mm: 0.05,
            undercut_mm: 0.0,
            undercut_width_mm: 0.8,
            offset_mm: 0.0,
            leg_horizontal_mm: 6.0,
            leg_vertical_mm: 5.0,
            convexity_mm: 0.6,
            plate_thickness_mm: 6.0,
            steps: Vec::new(),
        }
    }
}

/// The molten pool ahead of the freeze line (Ma and Zhang's ellipsoid cap).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Pool {
    /// Length from the freeze line to the pool's front.
    pub length_mm: f64,
    /// Depth of the crater under the arc, relative to the bead height.
    pub crater: f64,
    /// Grey level of the pool before glare (0..255).
    pub brightness: f64,
    /// Number of floating oxide spots.
    pub oxide_spots: u32,
    /// Arc glare peak added at the arc (grey levels; above 255 saturates).
    pub glare: f64,
    /// Glare radius in image pixels.
    pub glare_radius_px: f64,
}

impl Default for Pool {
    fn default() -> Self {
        Self {
            length_mm: 9.0,
            crater: 0.3,
            brightness: 225.0,
            oxide_spots: 6,
            glare: 400.0,
            glare_radius_px: 40.0,
        }
    }
}

/// The stereo rig and how it rides on the torch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Rig {
    /// Calibration file (OpenCV YAML) for the cameras; empty = the built-in rig.
    pub calib: String,
    /// Distance from the rig's centre to the point it looks at.
    pub distance_mm: f64,
    /// Elevation of the viewing direction above the plate.
    pub elevation_deg: f64,
    /// Azimuth of the viewing direction from the travel direction (0 = from straight behind).
    pub azimuth_deg: f64,
    /// Built-in rig: baseline.
    pub baseline_mm: f64,
    /// Built-in rig: focal length in px.
    pub focal_px: f64,
    /// Built-in rig: image width.
    pub width: usize,
    /// Built-in rig: image height.
    pub height: usize,
    /// Built-in rig: radial distortion k1.
    pub k1: f64,
    /// Rate at which the rig rises away from the plate during the session, mm/s (negative:
    /// nearer): a torch height that drifts, or a plate tilted along the weld. The calibration
    /// stays the same.
    pub standoff_drift_mm_s: f64,
}

impl Default for Rig {
    fn default() -> Self {
        Self {
            calib: String::new(),
            distance_mm: 175.0,
            elevation_deg: 55.0,
            azimuth_deg: 0.0,
            baseline_mm: 40.0,
            focal_px: 1750.0,
            width: 640,
            height: 480,
            k1: -0.08,
            standoff_drift_mm_s: 0.0,
        }
    }
}

/// Surface and sensor appearance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Look {
    /// Mean plate grey level under the lighting.
    pub plate: f64,
    /// Contrast of the plate texture (mill scale, grinding marks).
    pub texture: f64,
    /// Mean grey level of the solid bead.
    pub bead: f64,
    /// Gaussian sensor noise, grey levels.
    pub noise: f64,
    /// Exposure: the scene's light (plate, bead, pool and glare) is scaled by it before the
    /// sensor's noise and clipping; 0.5 is half the exposure.
    pub exposure: f64,
}

impl Default for Look {
    fn default() -> Self {
        Self {
            plate: 110.0,
            texture: 45.0,
            bead: 95.0,
            noise: 2.0,
            exposure: 1.0,
        }
    }
}

/// A whole scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scene {
    /// Random seed: the same scene and seed give the same frames.
    pub seed: u64,
    /// Frames per second.
    pub fps: f64,
    /// Travel speed of the torch.
    pub travel_mm_s: f64,
    /// Bead and joint.
    pub bead: Bead,
    /// Weld pool.
    pub pool: Pool,
    /// Cameras.
    pub rig: Rig,
    /// Appearance.
    pub look: Look,
}

impl Default for Scene {
    fn default() -> Self {
        Self {
            seed: 1,
            fps: 30.0,
            travel_mm_s: 6.0,
            bead: Bead::default(),
            pool: Pool::default(),
            rig: Rig::default(),
            look: Look::default(),
        }
    }
}

/// Names of the built-in presets.
pub const PRESETS: [&str; 4] = ["bead-on-plate", "fillet-lap", "undercut", "undersize-run"];

impl Scene {
    /// A built-in preset by name.
    pub fn preset(name: &str) -> Option<Self> {
        let mut s = Self::default();
        match name {
            "bead-on-plate" => {}
            "fillet-lap" => {
                s.bead.kind = WeldKind::FilletLap;
                s.bead.offset_mm = -2.0;
                s.rig.azimuth_deg = 12.0;
            }
            "undercut" => {
                s.bead.undercut_mm = 0.4;
                s.bead.shape = 3.0;
            }
            "undersize-run" => {
                s.bead.steps = vec![SizeStep {
                    at_mm: 3.0,
                    length_mm: 4.0,
                    width_factor: 0.7,
                    height_factor: 0.6,
                }];
            }
            _ => return None,
        }
        Some(s)
    }

    /// A preset name or a TOML file.
    pub fn load(spec: &str) -> Result<Self, Error> {
        if let Some(s) = Self::preset(spec) {
            return Ok(s);
        }
        let path = Path::new(spec);
        if !path.exists() {
            return Err(Error(format!(
                "--scene: `{spec}` is neither a preset ({}) nor a file",
                PRESETS.join(", ")
            )));
        }
        let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
        let scene: Scene = toml::from_str(&text).map_err(|e| {
            let msg = e.message().to_string();
            Error::file(
                path,
                msg.lines().next().unwrap_or("invalid TOML").to_string(),
            )
        })?;
        scene.validate().map_err(|e| Error::file(path, e))?;
        Ok(scene)
    }

    /// Refuse values that would make no weld or no picture.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("fps", self.fps),
            ("bead.width_mm", self.bead.width_mm),
            ("bead.height_mm", self.bead.height_mm),
            ("bead.ripple_pitch_mm", self.bead.ripple_pitch_mm),
            ("bead.wander_period_mm", self.bead.wander_period_mm),
            ("bead.undercut_width_mm", self.bead.undercut_width_mm),
            ("bead.leg_horizontal_mm", self.bead.leg_horizontal_mm),
            ("bead.leg_vertical_mm", self.bead.leg_vertical_mm),
            ("bead.plate_thickness_mm", self.bead.plate_thickness_mm),
            ("pool.length_mm", self.pool.length_mm),
            ("rig.distance_mm", self.rig.distance_mm),
            ("rig.baseline_mm", self.rig.baseline_mm),
            ("rig.focal_px", self.rig.focal_px),
            ("look.exposure", self.look.exposure),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name}: {v} must be a positive number"));
            }
        }
        if self.bead.shape < 1.0 {
            return Err(format!(
                "bead.shape: {} must be at least 1",
                self.bead.shape
            ));
        }
        if !self.rig.standoff_drift_mm_s.is_finite() {
            return Err(format!(
                "rig.standoff_drift_mm_s: {} must be a number",
                self.rig.standoff_drift_mm_s
            ));
        }
        if !(10.0..=90.0).contains(&self.rig.elevation_deg) {
            return Err(format!(
                "rig.elevation_deg: {} is outside 10..90",
                self.rig.elevation_deg
            ));
        }
        if self.rig.width < 64 || self.rig.height < 32 {
            return Err("rig.width/height: image must be at least 64x32".into());
        }
        if self.bead.leg_vertical_mm > self.bead.plate_thickness_mm {
            return Err("bead.leg_vertical_mm: longer than the upper plate is thick".into());
        }
        Ok(())
    }
}
