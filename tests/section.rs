//! The bead-on-plate measure on exact sections with the faults real sections show.

use weldstereo_core::profile::{measure, MeasureConfig};

/// A parabolic bead 8 mm wide and 2 mm high at 0 on a flat plate, 0.1 mm bins from -20 mm.
fn bead() -> Vec<f32> {
    (0..500)
        .map(|i| {
            let s = -20.0 + i as f32 * 0.1;
            (2.0 * (1.0 - (s / 4.0).powi(2))).max(0.0)
        })
        .collect()
}

#[test]
fn a_spike_at_the_edge_is_not_the_crest() {
    // Mismatches at the image's edge, as a 195 mm mock frame showed them: runs of three and two
    // bins 3.7-7.5 mm up near the section's end.
    let mut bins = bead();
    for (i, v) in [(480, 6.0), (481, 7.5), (482, 3.7), (485, 7.4), (486, 6.4)] {
        bins[i] = v;
    }
    let m = measure(&bins, -20.0, 0.1, &MeasureConfig::default()).unwrap();
    assert!((m.width - 8.0).abs() < 0.15, "{m:?}");
    assert!((m.height - 2.0).abs() < 0.02, "{m:?}");
}

#[test]
fn the_bead_alone_is_measured_the_same() {
    let m = measure(&bead(), -20.0, 0.1, &MeasureConfig::default()).unwrap();
    assert!(
        (m.width - 8.0).abs() < 0.15 && (m.height - 2.0).abs() < 0.02,
        "{m:?}"
    );
}
