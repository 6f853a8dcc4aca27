//! Calibration import and rectification against OpenCV's own results on its sample rig
//! (`../shared/data/calib/opencv_chessboard/`).

use nalgebra::Vector2;
use std::path::{Path, PathBuf};
use weldstereo_core::rectify::{RectifyConfig, RemapTable, COORD_FRAC_BITS};
use weldstereo_host::calib::{Calibration, LoadOptions};

fn dir() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/calib/opencv_chessboard");
    if d.is_dir() {
        Some(d)
    } else {
        eprintln!("skipping: {} is absent", d.display());
        None
    }
}

fn load(files: &[&str]) -> Calibration {
    let d = dir().unwrap();
    let files: Vec<PathBuf> = files.iter().map(|f| d.join(f)).collect();
    Calibration::load(&files, LoadOptions::default()).unwrap()
}

fn csv(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

fn num(s: &str) -> f64 {
    s.parse().unwrap()
}

/// Largest distance between the core's applied remap (grid step `2^step_log2`) and OpenCV's
/// `initUndistortRectifyMap`, over samples whose source lies inside the raw image.
fn map_error(cal: &Calibration, step_log2: u8) -> f64 {
    let d = dir().unwrap();
    let tables = [0, 1].map(|cam| cal.remap_table(cam, step_log2).unwrap());
    let tables = tables
        .iter()
        .map(|(shape, nodes)| RemapTable::new(*shape, nodes).unwrap())
        .collect::<Vec<_>>();
    let scale = f64::from(1u32 << COORD_FRAC_BITS);
    let (w, h) = (cal.width as f64 - 1.0, cal.height as f64 - 1.0);
    let mut worst: f64 = 0.0;
    for r in csv(&d.join("map_reference.csv")) {
        let (u, v) = (num(&r[0]) as usize, num(&r[1]) as usize);
        for (cam, table) in tables.iter().enumerate() {
            let (ex, ey) = (num(&r[2 + 2 * cam]), num(&r[3 + 2 * cam]));
            if !(0.0..=w).contains(&ex) || !(0.0..=h).contains(&ey) {
                continue;
            }
            let (x, y) = table.source(u, v).unwrap();
            let err = (f64::from(x) / scale - ex).hypot(f64::from(y) / scale - ey);
            worst = worst.max(err);
        }
    }
    worst
}

/// Largest distance between the core's applied remap and the exact model, over every pixel of
/// both cameras whose source lies inside the raw image.
fn interpolation_error(cal: &Calibration, step_log2: u8) -> f64 {
    let scale = f64::from(1u32 << COORD_FRAC_BITS);
    let (w, h) = (cal.width as f64 - 1.0, cal.height as f64 - 1.0);
    let mut worst: f64 = 0.0;
    for cam in 0..2 {
        let (shape, nodes) = cal.remap_table(cam, step_log2).unwrap();
        let table = RemapTable::new(shape, &nodes).unwrap();
        for v in 0..cal.height {
            for u in 0..cal.width {
                let exact = cal.source(cam, u as f64, v as f64).unwrap();
                if !(0.0..=w).contains(&exact.x) || !(0.0..=h).contains(&exact.y) {
                    continue;
                }
                let (x, y) = table.source(u, v).unwrap();
                let err = (f64::from(x) / scale - exact.x).hypot(f64::from(y) / scale - exact.y);
                worst = worst.max(err);
            }
        }
    }
    worst
}

#[test]
fn grid_step_error() {
    if dir().is_none() {
        return;
    }
    let cal = load(&["stereo.yml", "rectify_reference.yml"]);
    let default = weldstereo_host::calib::DEFAULT_GRID_LOG2;
    let steps = [default - 1, default, default + 1];
    let errors = steps.map(|s| interpolation_error(&cal, s));
    eprintln!("max interpolation error vs exact model, grid 2^{steps:?} px: {errors:?}");
    // The host's default grid must keep the table within 0.05 px of the model everywhere.
    let at_default = errors[1];
    assert!(at_default <= 0.05, "{at_default}");
    assert!(errors.windows(2).all(|e| e[0] <= e[1]), "{errors:?}");
}

#[test]
fn remap_matches_opencv_maps() {
    if dir().is_none() {
        return;
    }
    let cal = load(&["stereo.yml", "rectify_reference.yml"]);
    assert!(cal.rect_given);
    // OpenCV's samples fall every 16 px, on the nodes of grids up to 16 px; the 32 px grid
    // also interpolates some of them.
    let default = weldstereo_host::calib::DEFAULT_GRID_LOG2;
    let error = map_error(&cal, default);
    eprintln!("max remap error vs OpenCV at its samples, grid 2^{default} px: {error}");
    assert!(error <= 0.05, "{error}");
}

#[test]
fn computed_rectification_matches_opencv() {
    if dir().is_none() {
        return;
    }
    let ours = load(&["stereo.yml"]);
    let theirs = load(&["stereo.yml", "rectify_reference.yml"]);
    assert!(!ours.rect_given);
    let dr1 = (ours.rect.r1 - theirs.rect.r1).abs().max();
    let dr2 = (ours.rect.r2 - theirs.rect.r2).abs().max();
    let (p, q) = (&ours.rect.p1, &theirs.rect.p1);
    let dc = (p[(0, 2)] - q[(0, 2)])
        .abs()
        .max((p[(1, 2)] - q[(1, 2)]).abs());
    let df = p[(0, 0)] / q[(0, 0)] - 1.0;
    let db = ours.rect.baseline() / theirs.rect.baseline() - 1.0;
    eprintln!(
        "R1 {dr1:.2e} R2 {dr2:.2e} principal point {dc:.2e} px, focal {df:+.1e}, baseline {db:+.1e}"
    );
    assert!(dr1 <= 1e-4 && dr2 <= 1e-4, "R1 {dr1:e}, R2 {dr2:e}");
    assert!(dc <= 1e-3, "principal point off by {dc} px");
    assert!(db.abs() <= 1e-6, "baseline {db}");
    assert!(df.abs() <= 1e-6, "focal {df}");
    let dp = (ours.rect.p2 - theirs.rect.p2).abs().max();
    let dq = (ours.rect.q - theirs.rect.q).abs().max();
    assert!(dp <= 1e-3 && dq <= 1e-3, "P2 {dp}, Q {dq}");
}

/// Mean and max |row difference| of corresponding chessboard corners after rectification.
fn corner_rows(cal: &Calibration) -> (f64, f64, usize) {
    let d = dir().unwrap();
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0);
    for r in csv(&d.join("corners.csv")) {
        let l = cal.rectify_point(0, Vector2::new(num(&r[2]), num(&r[3])));
        let rr = cal.rectify_point(1, Vector2::new(num(&r[4]), num(&r[5])));
        let dy = (l.y - rr.y).abs();
        sum += dy;
        max = max.max(dy);
        n += 1;
    }
    (sum / n as f64, max, n)
}

#[test]
fn corners_share_rows_after_rectification() {
    if dir().is_none() {
        return;
    }
    let (mean, max, n) = corner_rows(&load(&["stereo.yml"]));
    let (ref_mean, _, _) = corner_rows(&load(&["stereo.yml", "rectify_reference.yml"]));
    eprintln!("corners {n}: mean |drow| {mean:.4} px (OpenCV's R/P {ref_mean:.4}), max {max:.3}");
    assert!(n > 500);
    assert!(mean <= 0.15, "mean |drow| {mean}");
}

#[test]
fn rectifier_memory_for_the_sample_rig() {
    if dir().is_none() {
        return;
    }
    let cal = load(&["stereo.yml"]);
    let tables: Vec<_> = [0, 1].map(|c| cal.remap_table(c, 4).unwrap()).into();
    let left = RemapTable::new(tables[0].0, &tables[0].1).unwrap();
    let right = RemapTable::new(tables[1].0, &tables[1].1).unwrap();
    let cfg = RectifyConfig {
        raw_width: 640,
        raw_height: 480,
        max_ring_rows: 480,
    };
    let (ring_l, ring_r) = cfg.ring_rows(&left, &right).unwrap();
    let work = cfg.working_memory_words(&left, &right).unwrap() * 8;
    let total = work + left.bytes() + right.bytes();
    eprintln!(
        "tables {} + {} B, rings {ring_l} + {ring_r} rows, working memory {work} B, total {total} B",
        left.bytes(),
        right.bytes()
    );
    assert_eq!(work, (ring_l + ring_r + 4) * 640);
    assert!(total <= 64 * 1024, "{total} bytes");
}
