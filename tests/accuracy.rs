//! Accuracy on the shared Middlebury scenes with the one default parameter set (only the number
//! of disparities given, as the issue prescribes). Bounds sit just above the figures reached, so
//! a regression fails; OpenCV StereoSGBM 3WAY's figures are 0.050 / 0.092 / 0.201 (bad-2, all).

use std::path::{Path, PathBuf};
use weldstereo_core::StereoConfig;
use weldstereo_host::{eval, frame, image_io, pfm};

fn data() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/stereo");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!(
            "skipped: no test data at {} (CI always has it)",
            p.display()
        );
        None
    }
}

fn bad2(scene: &str, num: u16, local: bool) -> Option<(f64, f64)> {
    bad2_with(scene, num, local, true)
}

fn bad2_with(scene: &str, num: u16, local: bool, fill: bool) -> Option<(f64, f64)> {
    let dir = data()?.join(scene);
    let left = image_io::read_grey(&dir.join("left.png")).unwrap();
    let right = image_io::read_grey(&dir.join("right.png")).unwrap();
    let gt = pfm::read(&dir.join("gt_disp.pfm")).unwrap();
    let mut cfg = if local {
        StereoConfig::local(left.width, num)
    } else {
        StereoConfig::new(left.width, num)
    };
    cfg.fill_occlusions = fill;
    let disp = frame::FrameMatcher::new(cfg)
        .unwrap()
        .run(&left, &right)
        .unwrap();
    let e = eval::evaluate(&frame::to_float(left.width, left.height, &disp), &gt, None).unwrap();
    eprintln!(
        "{scene} {}: bad-2 {:.4} density {:.4}",
        if local { "local" } else { "sgm" },
        e.all.bad_2,
        e.all.density
    );
    Some((e.all.bad_2, e.all.density))
}

macro_rules! scene_test {
    ($name:ident, $scene:literal, $num:literal, $local:literal, $bound:literal) => {
        #[test]
        fn $name() {
            if let Some((bad, density)) = bad2($scene, $num, $local) {
                assert!(bad <= $bound, "{} bad-2 {bad:.4} above {}", $scene, $bound);
                assert!(density > 0.8, "density {density}");
            }
        }
    };
}

scene_test!(tsukuba_sgm, "tsukuba", 16, false, 0.044);
scene_test!(venus_sgm, "venus", 32, false, 0.038);
scene_test!(motorcycle_sgm, "motorcycle", 80, false, 0.103);
scene_test!(tsukuba_local, "tsukuba", 16, true, 0.087);
scene_test!(venus_local, "venus", 32, true, 0.059);
scene_test!(motorcycle_local, "motorcycle", 80, true, 0.135);

/// The occlusion fill's share: without it tsukuba's invalid occlusions count as bad again.
#[test]
fn tsukuba_without_the_occlusion_fill() {
    if let Some((bad, density)) = bad2_with("tsukuba", 16, false, false) {
        assert!((0.055..=0.059).contains(&bad), "bad-2 {bad:.4}");
        assert!(density < 0.99, "density {density}");
    }
}
