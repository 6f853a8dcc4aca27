//! The lap fillet's measures on exact sections: both orientations, convex and concave faces,
//! an undercut toe, and sections that are not a lap fillet.

use weldstereo_core::profile::{measure_fillet, MeasureConfig, Unmeasured};

const START: f32 = -20.0;
const SPACING: f32 = 0.1;

/// A lap fillet: lower plate, a face from the toe `leg` mm from the edge at 0 up to `up` mm,
/// bulging by `c` (convexity along the vertical), the upper plate `t` thick; undercut `cut` mm
/// deep and 0.8 mm wide outside the toe; mirrored when `flip`.
fn section(leg: f32, up: f32, c: f32, t: f32, cut: f32, flip: bool) -> Vec<f32> {
    (0..400)
        .map(|i| {
            let x = START + i as f32 * SPACING;
            let u = if flip { -x } else { x };
            if u >= 0.0 {
                t
            } else if u > -leg {
                let s = -u / leg;
                up * (1.0 - s) + 4.0 * c * s * (1.0 - s)
            } else {
                let d = (-u - leg) / 0.8;
                if (0.0..1.0).contains(&d) {
                    -cut * (1.0 - (2.0 * d - 1.0).powi(2))
                } else {
                    0.0
                }
            }
        })
        .collect()
}

#[test]
fn legs_throat_and_sides_in_both_orientations() {
    for flip in [false, true] {
        let bins = section(6.0, 4.5, 0.0, 6.0, 0.0, flip);
        let m = measure_fillet(&bins, START, SPACING, &MeasureConfig::default()).unwrap();
        assert!((m.leg_lower - 6.0).abs() < 0.12, "{flip}: {m:?}");
        assert!((m.leg_upper - 4.5).abs() < 0.1, "{flip}: {m:?}");
        let throat = 6.0 * 4.5 / (36.0f32 + 4.5 * 4.5).sqrt();
        assert!((m.throat - throat).abs() < 0.1, "{flip}: {m:?}");
        assert!((m.step - 6.0).abs() < 0.01);
        assert_eq!(m.upper_on_right(), !flip);
        let toe = 180.0 - (4.5f32 / 6.0).atan().to_degrees();
        assert!((m.toe_angle - toe).abs() < 2.0, "{flip}: {m:?}");
    }
}

#[test]
fn convex_and_concave_faces() {
    // c is the bulge along the vertical; perpendicular to the face it is c * cos(slope).
    let cos = 6.0 / (36.0f32 + 16.0).sqrt();
    for c in [0.6f32, -0.5] {
        let bins = section(6.0, 4.0, c, 6.0, 0.0, false);
        let m = measure_fillet(&bins, START, SPACING, &MeasureConfig::default()).unwrap();
        assert!((m.convexity - c * cos).abs() < 0.06, "{c}: {m:?}");
        let triangle = 24.0 / 52f32.sqrt();
        let throat = triangle + (c * cos).min(0.0);
        assert!((m.throat - throat).abs() < 0.1, "{c}: {m:?}");
    }
}

#[test]
fn undercut_beside_the_toe() {
    let bins = section(6.0, 4.0, 0.3, 6.0, 0.35, false);
    let m = measure_fillet(&bins, START, SPACING, &MeasureConfig::default()).unwrap();
    assert!((m.undercut - 0.35).abs() < 0.03, "{m:?}");
    assert!((m.leg_lower - 6.0).abs() < 0.15, "{m:?}");
}

#[test]
fn not_a_lap_fillet() {
    let cfg = MeasureConfig::default();
    let flat = vec![0.0f32; 400];
    assert_eq!(
        measure_fillet(&flat, START, SPACING, &cfg),
        Err(Unmeasured::OnePlate)
    );
    // A bead on a plate: no second plate.
    let bead: Vec<f32> = (0..400)
        .map(|i| {
            let s = START + i as f32 * SPACING;
            (2.0 * (1.0 - (s / 4.0).powi(2))).max(0.0)
        })
        .collect();
    assert_eq!(
        measure_fillet(&bead, START, SPACING, &cfg),
        Err(Unmeasured::OnePlate)
    );
    // Nothing seen.
    let empty = vec![f32::NAN; 400];
    assert!(measure_fillet(&empty, START, SPACING, &cfg).is_err());
    assert!(measure_fillet(&[], START, SPACING, &cfg).is_err());
}
