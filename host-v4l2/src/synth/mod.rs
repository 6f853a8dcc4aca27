//! The synthetic weld camera: raw stereo frames of a weld being made, with exact ground truth.
//!
//! A [`scene::Scene`] (TOML or a preset) describes the joint, the bead, the pool and the rig;
//! [`world::World`] is its geometry at one moment; [`render`] ray-casts it through two
//! calibrated cameras (distortion included). [`write_session`] writes the recorded-session
//! layout the `run` command reads, plus `truth.csv`.

pub mod render;
pub mod scene;
pub mod truth;
pub mod world;

use crate::calib::{Calibration, Camera, LoadOptions};
use crate::{image_io, Error};
use nalgebra::{Matrix3, Vector3};
use render::View;
use scene::Scene;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use world::World;

/// The two cameras on the torch and the calibration that describes them.
pub struct Rig {
    /// Left camera.
    pub left: View,
    /// Right camera.
    pub right: View,
    /// The calibration (with its rectification).
    pub calib: Calibration,
    /// The calibration as OpenCV YAML text.
    pub yaml: String,
}

impl Rig {
    /// Place the scene's cameras: the rig's centre `distance_mm` from a point just behind the
    /// pool, viewing it from behind and above; the built-in cameras are toed in on that point.
    pub fn new(scene: &Scene, dir: &Path) -> Result<Self, Error> {
        let r = &scene.rig;
        let target = Vector3::new(0.15 * scene.pool.length_mm, scene.bead.offset_mm, 0.0);
        let (el, az) = (r.elevation_deg.to_radians(), r.azimuth_deg.to_radians());
        let view_dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), -el.sin());
        let centre = target - view_dir * r.distance_mm;
        let right_dir = view_dir.cross(&Vector3::z()).normalize();
        // The cameras sit on a bar across the view; toe-in turns them about the bar's normal,
        // so the two views differ by a rotation about their own vertical axis, as on a real
        // stereo head.
        let up = right_dir.cross(&view_dir);
        let (left, right) = if r.calib.is_empty() {
            let k = Matrix3::new(
                r.focal_px,
                0.0,
                (r.width as f64 - 1.0) / 2.0,
                0.0,
                r.focal_px,
                (r.height as f64 - 1.0) / 2.0,
                0.0,
                0.0,
                1.0,
            );
            let camera = Camera {
                k,
                d: [r.k1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            };
            let half = right_dir * (r.baseline_mm / 2.0);
            let size = (r.width, r.height);
            let left = View::looking_at(camera.clone(), centre - half, target, up, size);
            let right = View::looking_at(camera, centre + half, target, up, size);
            (left, right)
        } else {
            let file = PathBuf::from(&r.calib);
            let cal = Calibration::load(std::slice::from_ref(&file), LoadOptions::default())?;
            let size = (cal.width, cal.height);
            let half = right_dir * (cal.t.norm() / 2.0);
            let left = View::looking_at(cal.left.clone(), centre - half, target, up, size);
            // The right camera where the calibration puts it: X_r = R X_l + T.
            let r_wc = cal.r * left.r_wc;
            let right_centre = left.centre - r_wc.transpose() * cal.t;
            let right = View {
                camera: cal.right.clone(),
                r_wc,
                centre: right_centre,
                width: size.0,
                height: size.1,
                rays: Default::default(),
            };
            (left, right)
        };
        let yaml = calib_yaml(&left, &right);
        let path = dir.join("calib.yml");
        std::fs::write(&path, &yaml)
            .map_err(|e| Error::file(&path, format!("cannot write: {e}")))?;
        // The rectification `run` uses (each view its own principal point), so the truth rows
        // are rows of the same rectified images.
        let opts = LoadOptions {
            zero_disparity: false,
            ..LoadOptions::default()
        };
        let calib = Calibration::load(&[path], opts)?;
        Ok(Self {
            left,
            right,
            calib,
            yaml,
        })
    }
}

impl Rig {
    /// The rig at `time` s into the session: raised by the scene's standoff drift since the
    /// start (the calibration is the same; only the plate is nearer or further).
    pub fn at(&self, scene: &Scene, time: f64) -> Self {
        let dz = scene.rig.standoff_drift_mm_s * time;
        Self {
            left: self.left.raised(dz),
            right: self.right.raised(dz),
            calib: self.calib.clone(),
            yaml: self.yaml.clone(),
        }
    }
}

/// OpenCV FileStorage YAML of a rig: `K1 D1 K2 D2 R T` and the image size.
fn calib_yaml(left: &View, right: &View) -> String {
    let r = right.r_wc * left.r_wc.transpose();
    let t = right.r_wc * (left.centre - right.centre);
    let mut s = format!(
        "%YAML:1.0\n---\nimage_width: {}\nimage_height: {}\n",
        left.width, left.height
    );
    let mut matrix = |name: &str, rows: usize, cols: usize, data: Vec<f64>| {
        let values: Vec<String> = data.iter().map(|v| format!("{v:.17e}")).collect();
        let _ = write!(
            s,
            "{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]\n",
            values.join(", ")
        );
    };
    let rows = |m: &Matrix3<f64>| {
        (0..3)
            .flat_map(|i| (0..3).map(move |j| m[(i, j)]))
            .collect()
    };
    matrix("K1", 3, 3, rows(&left.camera.k));
    let coeffs = |c: &Camera| {
        let n = if c.d[8..].iter().any(|v| *v != 0.0) {
            12
        } else {
            8
        };
        c.d[..n].to_vec()
    };
    let (d1, d2) = (coeffs(&left.camera), coeffs(&right.camera));
    matrix("D1", 1, d1.len(), d1);
    matrix("K2", 3, 3, rows(&right.camera.k));
    matrix("D2", 1, d2.len(), d2);
    matrix("R", 3, 3, rows(&r));
    matrix("T", 3, 1, t.iter().copied().collect());
    s
}

/// What [`write_session`] wrote.
pub struct Session {
    /// Frames written.
    pub frames: usize,
    /// Milliseconds spent rendering.
    pub render_ms: f64,
}

/// Render `frames` frames of `scene` into `dir`: `left/NNNNNN.png`, `right/NNNNNN.png`,
/// `calib.yml`, `timestamps.csv`, `truth.csv`, `truth_measures.csv` and `scene.toml`; with
/// `disparity`, also `truth_disparity/NNNNNN.pfm`, the true disparity of the rectified left view
/// (px, `inf` where no surface is seen; the rectification `run` uses).
pub fn write_session(
    scene: &Scene,
    frames: usize,
    dir: &Path,
    disparity: bool,
) -> Result<Session, Error> {
    let subs: &[&str] = if disparity {
        &["left", "right", "truth_disparity"]
    } else {
        &["left", "right"]
    };
    for sub in subs {
        let d = dir.join(sub);
        std::fs::create_dir_all(&d)
            .map_err(|e| Error::file(&d, format!("cannot create folder: {e}")))?;
    }
    let start_rig = Rig::new(scene, dir)?;
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| Error::file(&p, format!("cannot write: {e}")))
    };
    write(
        "scene.toml",
        &toml::to_string(scene).map_err(|e| Error(format!("scene: {e}")))?,
    )?;
    let mut stamps = String::from("frame,timestamp_us\n");
    let mut truth = String::from(truth::HEADER);
    truth.push('\n');
    let mut extra = format!("{}\n", truth::MEASURES_HEADER);
    let start = std::time::Instant::now();
    for f in 0..frames {
        let time = f as f64 / scene.fps;
        let world = World::new(scene, scene.travel_mm_s * time);
        let rig = start_rig.at(scene, time);
        let name = format!("{f:06}.png");
        for (cam, (view, sub)) in [(&rig.left, "left"), (&rig.right, "right")]
            .into_iter()
            .enumerate()
        {
            let img = render::render(scene, &world, view, time, f as u64, cam as u64);
            image_io::write_grey(&dir.join(sub).join(&name), &img)?;
        }
        if disparity {
            let mut values = render::true_disparity(&world, &rig.left, &rig.calib.rect);
            values
                .iter_mut()
                .filter(|v| v.is_nan())
                .for_each(|v| *v = f32::INFINITY);
            let img = crate::pfm::FloatImage {
                width: rig.left.width,
                height: rig.left.height,
                values,
            };
            crate::pfm::write(
                &dir.join("truth_disparity").join(format!("{f:06}.pfm")),
                &img,
            )?;
        }
        let us = (time * 1e6).round() as u64;
        let _ = writeln!(stamps, "{f},{us}");
        let t = truth::row(scene, &world, &rig, f, us, truth::PROFILE_BEHIND_MM);
        let _ = writeln!(truth, "{}", t.csv());
        let _ = writeln!(extra, "{}", t.measures_csv());
    }
    write("timestamps.csv", &stamps)?;
    write("truth.csv", &truth)?;
    write("truth_measures.csv", &extra)?;
    Ok(Session {
        frames,
        render_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}
