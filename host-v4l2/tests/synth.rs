//! The synthetic weld camera: deterministic, truthful, and strict about its scene files.

use std::path::{Path, PathBuf};
use std::process::Command;

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_weldstereo"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("weldstereo-synth-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small rig (160x120, same mm per pixel as the default) so the tests render fast.
fn small_scene(dir: &Path, extra: &str) -> PathBuf {
    let text = format!("seed = 3\n{extra}\n[rig]\nwidth = 160\nheight = 120\nfocal_px = 437.5\n");
    let p = dir.join("scene.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn synth(scene: &Path, frames: usize, out: &Path) -> std::process::Output {
    exe()
        .args(["synth", "--scene"])
        .arg(scene)
        .args(["--frames", &frames.to_string(), "--out"])
        .arg(out)
        .output()
        .unwrap()
}

fn truth(dir: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("frame,timestamp_us,freeze_row,profile_row,width_mm,height_mm,toe_left_deg,toe_right_deg,area_mm2,undercut_left_mm,undercut_right_mm,center_offset_mm,valid_fraction,verdict,flags")
    );
    lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

fn num(s: &str) -> f64 {
    s.parse()
        .unwrap_or_else(|_| panic!("`{s}` is not a number"))
}

#[test]
fn same_seed_same_frames_and_a_complete_session() {
    let d = tmp("determinism");
    let scene = small_scene(&d, "");
    let (a, b) = (d.join("a"), d.join("b"));
    for out in [&a, &b] {
        let o = synth(&scene, 2, out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    for f in [
        "left/000001.png",
        "right/000001.png",
        "truth.csv",
        "calib.yml",
    ] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    assert_ne!(
        std::fs::read(a.join("left/000000.png")).unwrap(),
        std::fs::read(a.join("right/000000.png")).unwrap()
    );
    let stamps = std::fs::read_to_string(a.join("timestamps.csv")).unwrap();
    assert_eq!(stamps, "frame,timestamp_us\n0,0\n1,33333\n");
    // The calibration it writes is one the calibration commands accept.
    let o = exe()
        .args(["calib", "show", "--json", "--calib"])
        .arg(a.join("calib.yml"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!((v["baseline"].as_f64().unwrap() - 40.0).abs() < 1e-6);
    let other = small_scene(&d, "").with_file_name("other.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(&scene)
            .unwrap()
            .replace("seed = 3", "seed = 4"),
    )
    .unwrap();
    let c = d.join("c");
    assert!(synth(&other, 1, &c).status.success());
    assert_ne!(
        std::fs::read(a.join("left/000000.png")).unwrap(),
        std::fs::read(c.join("left/000000.png")).unwrap()
    );
}

#[test]
fn truth_follows_the_scene() {
    let d = tmp("truth");
    let scene = small_scene(
        &d,
        "[bead]\nwidth_mm = 7.0\nheight_mm = 1.5\nwander = 0.0\nripple_mm = 0.0\nundercut_mm = 0.3\nshape = 2.0",
    );
    let out = d.join("s");
    assert!(synth(&scene, 2, &out).status.success());
    for r in truth(&out) {
        assert!((num(&r[4]) - 7.0).abs() < 1e-9, "width {}", r[4]);
        assert!((num(&r[5]) - 1.5).abs() < 1e-3, "height {}", r[5]);
        // z = h (1 - (2u/w)^2): toe slope 4h/w, toe angle 180 - atan(4h/w).
        let toe = 180.0 - (4.0f64 * 1.5 / 7.0).atan().to_degrees();
        assert!(
            (num(&r[6]) - toe).abs() < 0.3 && (num(&r[7]) - toe).abs() < 0.3,
            "toe {} vs {toe}",
            r[6]
        );
        // Area of the parabolic segment: 2/3 w h.
        assert!((num(&r[8]) - 7.0).abs() < 0.01, "area {}", r[8]);
        assert!((num(&r[9]) - 0.3).abs() < 1e-3 && (num(&r[10]) - 0.3).abs() < 1e-3);
        let (freeze, profile) = (num(&r[2]), num(&r[3]));
        assert!(
            freeze < profile,
            "the pool lies above the bead in the image"
        );
        assert!((0.0..120.0).contains(&profile));
        assert!(r[12].is_empty() && r[13].is_empty() && r[14].is_empty());
    }
    let fillet = small_scene(
        &d,
        "[bead]\nkind = \"fillet-lap\"\nleg_horizontal_mm = 6.0\nleg_vertical_mm = 4.0\nconvexity_mm = 0.5\nwander = 0.0\nripple_mm = 0.0",
    );
    let out = d.join("f");
    assert!(synth(&fillet, 1, &out).status.success());
    let r = &truth(&out)[0];
    assert_eq!((num(&r[4]), num(&r[5])), (6.0, 4.0));
    // Triangle plus the convex bulge: 6 * 4 / 2 + 2/3 * 6 * 0.5.
    assert!((num(&r[8]) - 14.0).abs() < 0.01, "area {}", r[8]);
    assert!(
        r[6].is_empty() != r[7].is_empty(),
        "one toe on the lower plate"
    );
}

#[test]
fn bad_scenes_are_named() {
    let d = tmp("bad");
    for (text, needle) in [
        ("[bead]\nwidht_mm = 3.0\n", "widht_mm"),
        ("[bead]\nwidth_mm = -3.0\n", "bead.width_mm"),
        ("[rig]\nelevation_deg = 5.0\n", "rig.elevation_deg"),
        ("seed = \"x\"\n", "scene.toml"),
    ] {
        let p = d.join("scene.toml");
        std::fs::write(&p, text).unwrap();
        let o = synth(&p, 1, &d.join("o"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(
            err.contains(needle) && err.contains("scene.toml"),
            "{needle}: {err}"
        );
    }
    let o = synth(Path::new("no-such-preset"), 1, &d.join("o"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("neither a preset") && err.contains("fillet-lap"),
        "{err}"
    );
}

#[test]
fn toed_in_rig_rectifies_with_separate_principal_points() {
    let d = tmp("rig");
    let scene = small_scene(&d, "");
    let out = d.join("s");
    assert!(synth(&scene, 1, &out).status.success());
    let show = |extra: &[&str]| {
        let o = exe()
            .args(["calib", "show", "--json", "--distance", "175", "--calib"])
            .arg(out.join("calib.yml"))
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let own = show(&["--no-zero-disparity"]);
    // The views stay centred and unzoomed: the point the rig converges on (175 mm away) has a
    // disparity near zero, and a rectified row reads few raw rows.
    let f = own["focal_px"].as_f64().unwrap();
    assert!((f / 437.5 - 1.0).abs() < 0.05, "focal {f}");
    let disp = own["disparity_at_distance_px"].as_f64().unwrap();
    assert!(
        disp.abs() < 0.05 * f * 40.0 / 175.0,
        "disparity at the convergence point {disp}"
    );
    assert!(own["remap"]["ring_rows_left"].as_u64().unwrap() < 12);
    // OpenCV's CALIB_ZERO_DISPARITY must zoom far in to keep only valid pixels of both views.
    let shared = show(&[]);
    assert!(shared["focal_px"].as_f64().unwrap() > 2.0 * f);
}
