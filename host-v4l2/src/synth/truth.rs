//! The true measurements of each synthetic frame, in the columns and conventions of
//! `profiles.csv`.
//!
//! - `freeze_row`: rectified left row where the freeze line crosses the bead's centre line
//!   (bead-on-plate) or the fillet face's middle.
//! - `profile_row`: rectified left row of the cross-section `behind` mm behind it
//!   ([`PROFILE_BEHIND_MM`] for `synth`; `run` uses its own setting).
//! - The cross-section is the plane across the weld at that plate position. Bead-on-plate:
//!   width toe to toe, height above the plate, toe angles (ISO 5817: between the plate surface
//!   and the bead face at the toe, 180 = flush), area above the plate, undercut depth below the
//!   plate beside each toe. Fillet-lap: `width_mm` is the leg on the lower plate, `height_mm` the
//!   leg up the upper plate's edge, the area is the weld metal's, and the toe angle and undercut
//!   are those of the toe on the lower plate (the other side's are empty).
//! - Left and right are as seen in the image.
//! - `center_offset_mm`: lateral distance, positive to the image's right, from the plate point
//!   seen at the rectified image's centre column on the profile row to the bead's centre line
//!   (fillet: the joint's root).

use super::scene::{Scene, WeldKind};
use super::world::World;
use super::Rig;
use nalgebra::{Vector2, Vector3};

/// The header of `truth.csv` and `profiles.csv`.
pub const HEADER: &str = "frame,timestamp_us,freeze_row,profile_row,width_mm,height_mm,toe_left_deg,toe_right_deg,area_mm2,undercut_left_mm,undercut_right_mm,center_offset_mm,valid_fraction,verdict,flags";

/// The header of `truth_measures.csv` and `measures.csv`: the measures `profiles.csv`'s fixed
/// columns do not hold. Fillets: throat and convexity as [`weldstereo_core::profile::FilletMeasures`]
/// defines them (empty for beads).
/// The pool columns are the pool's visible extent in the image (truth leaves them empty).
pub const MEASURES_HEADER: &str =
    "frame,joint,throat_mm,convexity_mm,pool_length_px,pool_width_px,pool_length_mm,pool_width_mm";

/// Default distance behind the freeze line of the measured cross-section, mm.
pub const PROFILE_BEHIND_MM: f64 = 2.0;

/// Lateral sampling of the true cross-section, mm.
const DU: f64 = 0.002;

/// One frame's truth.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Truth {
    /// Frame number.
    pub frame: usize,
    /// Time since the first frame, µs.
    pub timestamp_us: u64,
    /// Rectified left row of the freeze line.
    pub freeze_row: f64,
    /// Rectified left row of the cross-section.
    pub profile_row: f64,
    /// Width (fillet: lower leg), mm.
    pub width_mm: f64,
    /// Height (fillet: upper leg), mm.
    pub height_mm: f64,
    /// Image-left toe angle, degrees.
    pub toe_left_deg: Option<f64>,
    /// Image-right toe angle, degrees.
    pub toe_right_deg: Option<f64>,
    /// Cross-section area, mm².
    pub area_mm2: f64,
    /// Image-left undercut depth, mm.
    pub undercut_left_mm: Option<f64>,
    /// Image-right undercut depth, mm.
    pub undercut_right_mm: Option<f64>,
    /// Centre-line offset, mm.
    pub center_offset_mm: f64,
    /// Fillet throat, mm.
    pub throat_mm: Option<f64>,
    /// Fillet convexity, mm (negative = concave).
    pub convexity_mm: Option<f64>,
}

impl Truth {
    /// The `truth_measures.csv` row (no trailing newline).
    pub fn measures_csv(&self) -> String {
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
        let joint = if self.throat_mm.is_some() {
            "lap-fillet"
        } else {
            "bead"
        };
        format!(
            "{},{joint},{},{},,,,",
            self.frame,
            opt(self.throat_mm),
            opt(self.convexity_mm)
        )
    }

    /// The CSV row (no trailing newline).
    pub fn csv(&self) -> String {
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
        format!(
            "{},{},{:.2},{:.2},{:.4},{:.4},{},{},{:.4},{},{},{:.4},,,",
            self.frame,
            self.timestamp_us,
            self.freeze_row,
            self.profile_row,
            self.width_mm,
            self.height_mm,
            opt(self.toe_left_deg),
            opt(self.toe_right_deg),
            self.area_mm2,
            opt(self.undercut_left_mm),
            opt(self.undercut_right_mm),
            self.center_offset_mm,
        )
    }
}

/// Rectified left pixel of a torch-frame point.
fn rectified(rig: &Rig, p: Vector3<f64>) -> Vector2<f64> {
    let c = rig.left.to_camera(p);
    let q = rig.calib.rect.p1.fixed_view::<3, 3>(0, 0) * rig.calib.rect.r1 * (c / c.z);
    Vector2::new(q.x / q.z, q.y / q.z)
}

/// Where the ray through rectified left pixel `(u, v)` meets the plane `z`.
fn on_plane(rig: &Rig, u: f64, v: f64, z: f64) -> Option<Vector3<f64>> {
    let m = rig.calib.rect.p1.fixed_view::<3, 3>(0, 0) * rig.calib.rect.r1;
    let cam = m.try_inverse()? * Vector3::new(u, v, 1.0);
    let dir = rig.left.r_wc.transpose() * cam;
    if dir.z.abs() < 1e-9 {
        return None;
    }
    let t = (z - rig.left.centre.z) / dir.z;
    (t > 0.0).then(|| rig.left.centre + dir * t)
}

/// The truth of frame `frame` at time stamp `us`, the section `behind` mm behind the freeze line.
pub fn row(
    scene: &Scene,
    world: &World<'_>,
    rig: &Rig,
    frame: usize,
    us: u64,
    behind: f64,
) -> Truth {
    let b = &scene.bead;
    let x = -behind;
    let size = world.size(world.travel + x);
    let freeze_size = world.size(world.travel);
    // Image right, projected on the plate.
    let right = {
        let r = rig.left.r_wc.row(0).transpose();
        Vector3::new(r.x, r.y, 0.0).normalize()
    };
    let image_sign = if right.y >= 0.0 { 1.0 } else { -1.0 };
    let z = |u: f64| world.surface(x, b.offset_mm + u).0;
    let (centre_u, freeze_u) = match b.kind {
        WeldKind::BeadOnPlate => (0.0, 0.0),
        WeldKind::FilletLap => (0.0, -freeze_size.width / 2.0),
    };
    let freeze_z = world.surface(0.0, b.offset_mm + freeze_u).0;
    let freeze_row = rectified(rig, Vector3::new(0.0, b.offset_mm + freeze_u, freeze_z)).y;
    let top_u = if b.kind == WeldKind::FilletLap {
        -size.width / 2.0
    } else {
        0.0
    };
    let profile_row = rectified(rig, Vector3::new(x, b.offset_mm + top_u, z(top_u))).y;
    let cx = rig.calib.rect.p1[(0, 2)];
    let center_offset_mm = on_plane(rig, cx, profile_row, 0.0).map_or(0.0, |p| {
        (Vector3::new(x, b.offset_mm + centre_u, 0.0) - p).dot(&right)
    });

    let toe_angle = |toe: f64, inward: f64| {
        let e = 0.01;
        let slope = (z(toe + inward * e) - z(toe)) / e;
        180.0 - slope.abs().atan().to_degrees()
    };
    let undercut = |from: f64, outward: f64| {
        let n = ((b.undercut_width_mm + 0.1) / DU) as usize;
        let low = (0..=n)
            .map(|i| z(from + outward * i as f64 * DU))
            .fold(0.0, f64::min);
        if low < 0.0 {
            -low
        } else {
            0.0
        }
    };
    let mut t = Truth {
        frame,
        timestamp_us: us,
        freeze_row,
        profile_row,
        width_mm: size.width,
        height_mm: size.height,
        center_offset_mm,
        ..Truth::default()
    };
    match b.kind {
        WeldKind::BeadOnPlate => {
            let half = size.width / 2.0;
            let n = (size.width / DU) as usize;
            let samples = (0..=n).map(|i| z(-half + i as f64 * DU));
            let (mut top, mut area) = (0.0f64, 0.0);
            for v in samples {
                top = top.max(v);
                area += v.max(0.0) * DU;
            }
            t.height_mm = top;
            t.area_mm2 = area;
            // Toe at +u is on the image's right when +y points right.
            let (pos, neg) = (toe_angle(half, -1.0), toe_angle(-half, 1.0));
            let (upos, uneg) = (undercut(half, 1.0), undercut(-half, -1.0));
            if image_sign > 0.0 {
                (t.toe_right_deg, t.toe_left_deg) = (Some(pos), Some(neg));
                (t.undercut_right_mm, t.undercut_left_mm) = (Some(upos), Some(uneg));
            } else {
                (t.toe_right_deg, t.toe_left_deg) = (Some(neg), Some(pos));
                (t.undercut_right_mm, t.undercut_left_mm) = (Some(uneg), Some(upos));
            }
        }
        WeldKind::FilletLap => {
            let n = (size.width / DU) as usize;
            t.area_mm2 = (0..n)
                .map(|i| z(-size.width + (i as f64 + 0.5) * DU).max(0.0) * DU)
                .sum();
            let toe = toe_angle(-size.width, 1.0);
            let cut = undercut(-size.width, -1.0);
            // Convexity: the face's largest perpendicular distance from the line toe to upper
            // toe; the throat: the legs' right triangle's height, less any concavity.
            let (a, h) = (size.width, size.height);
            let cos = a / (a * a + h * h).sqrt();
            let (mut hi, mut lo) = (0.0f64, 0.0f64);
            for i in 1..n {
                let u = -size.width + i as f64 * DU;
                let d = (z(u) - h * (i as f64 * DU) / a) * cos;
                hi = hi.max(d);
                lo = lo.min(d);
            }
            let convexity = if hi >= -lo { hi } else { lo };
            t.convexity_mm = Some(convexity);
            t.throat_mm = Some(a * h / (a * a + h * h).sqrt() + convexity.min(0.0));
            // The lower plate lies at -u.
            if image_sign > 0.0 {
                (t.toe_left_deg, t.undercut_left_mm) = (Some(toe), Some(cut));
            } else {
                (t.toe_right_deg, t.undercut_right_mm) = (Some(toe), Some(cut));
            }
        }
    }
    t
}
