//! The CLI on bad input: one line naming the problem, exit code 2, never a panic; and on good
//! input, the outputs it promises.

use std::path::{Path, PathBuf};
use std::process::Command;

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_weldstereo"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("weldstereo-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run and expect failure with a single stderr line containing `needle`.
fn fails_with(args: &[&str], needle: &str) {
    let out = exe().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
        "{args:?}: {err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(
        err.contains(needle),
        "{args:?}: expected '{needle}' in '{err}'"
    );
}

/// A small random-dot pair written by the demo command.
fn pair(test: &str) -> PathBuf {
    let d = tmp(test);
    let out = exe()
        .args(["demo", "--out"])
        .arg(&d)
        .args(["--width", "96", "--height", "40"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn missing_and_unreadable_inputs_are_named() {
    let d = pair("missing_and_unreadable_inputs_are_named");
    let (l, r) = (d.join("left.png"), d.join("right.png"));
    fails_with(
        &[
            "disparity",
            "--left",
            "/nonexistent/l.png",
            "--right",
            s(&r),
            "--num-disp",
            "16",
        ],
        "/nonexistent/l.png: cannot open",
    );
    let junk = d.join("junk.png");
    std::fs::write(&junk, b"not an image at all").unwrap();
    fails_with(
        &[
            "disparity",
            "--left",
            s(&l),
            "--right",
            s(&junk),
            "--num-disp",
            "16",
        ],
        "junk.png",
    );
    fails_with(
        &[
            "eval",
            "--disp",
            s(&junk),
            "--gt",
            s(&d.join("gt_disp.pfm")),
        ],
        "junk.png: not a PFM file",
    );
    let trunc = d.join("trunc.pfm");
    std::fs::write(&trunc, b"Pf\n10 10\n-1.0\n\0\0\0\0").unwrap();
    fails_with(
        &[
            "eval",
            "--disp",
            s(&trunc),
            "--gt",
            s(&d.join("gt_disp.pfm")),
        ],
        "truncated",
    );
}

#[test]
fn size_mismatches_are_refused() {
    let d = pair("size_mismatches_are_refused");
    let other = tmp("size_mismatches_other");
    assert!(exe()
        .args([
            "demo",
            "--out",
            s(&other),
            "--width",
            "80",
            "--height",
            "40"
        ])
        .status()
        .unwrap()
        .success());
    fails_with(
        &[
            "disparity",
            "--left",
            s(&d.join("left.png")),
            "--right",
            s(&other.join("right.png")),
            "--num-disp",
            "16",
        ],
        "is 96x40 but",
    );
    fails_with(
        &[
            "eval",
            "--disp",
            s(&d.join("disp.pfm")),
            "--gt",
            s(&other.join("gt_disp.pfm")),
        ],
        "is 96x40 but",
    );
    fails_with(
        &[
            "eval",
            "--disp",
            s(&d.join("disp.pfm")),
            "--gt",
            s(&d.join("gt_disp.pfm")),
            "--mask",
            s(&other.join("left.png")),
        ],
        "mask is 80x40",
    );
}

#[test]
fn impossible_parameters_are_refused() {
    let d = pair("impossible_parameters_are_refused");
    let (l, r) = (d.join("left.png"), d.join("right.png"));
    let base = ["disparity", "--left", s(&l), "--right", s(&r)];
    let run = |extra: &[&str], needle: &str| {
        let mut a: Vec<&str> = base.to_vec();
        a.extend_from_slice(extra);
        fails_with(&a, needle);
    };
    run(&["--num-disp", "0"], "number of disparities is zero");
    run(
        &["--num-disp", "200"],
        "200 disparities exceed the image width 96",
    );
    run(&["--census", "8x7"], "window 8x7 must have odd");
    run(&["--census", "nine"], "--census: expected WxH");
    run(&["--census", "9x9"], "80 bits");
    run(&["--p1", "50", "--p2", "20"], "0 < p1 < p2");
    run(&["--mode", "local", "--block", "6x6"], "window 6x6");
    run(&["--uniqueness", "100"], "uniqueness ratio 100%");
    run(&["--repeat", "0"], "--repeat");
    run(
        &["--num-disp", "many"],
        "invalid value 'many' for '--num-disp",
    );
    run(&["--mode", "fast"], "invalid value 'fast' for '--mode");
    fails_with(
        &["disparity", "--left", "x.png"],
        "required arguments were not provided",
    );
    fails_with(&["frobnicate"], "unrecognized subcommand 'frobnicate'");
}

#[test]
fn outputs_are_written_in_the_promised_formats() {
    let d = pair("outputs_are_written_in_the_promised_formats");
    let (pfm, png, prev, stats) = (
        d.join("o.pfm"),
        d.join("o.png"),
        d.join("p.png"),
        d.join("s.json"),
    );
    let out = exe()
        .args([
            "disparity",
            "--left",
            s(&d.join("left.png")),
            "--right",
            s(&d.join("right.png")),
            "--num-disp",
            "32",
        ])
        .args([
            "--out",
            s(&pfm),
            "--out-png",
            s(&png),
            "--preview",
            s(&prev),
            "--repeat",
            "3",
            "--stats-json",
            s(&stats),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let disp = weldstereo_host::pfm::read(&pfm).unwrap();
    assert_eq!((disp.width, disp.height), (96, 40));
    let png16 = image::open(&png).unwrap().into_luma16();
    // Same pixels: PNG value = 16 x PFM disparity, 0 where the PFM says inf.
    for (v, f) in png16.pixels().zip(&disp.values) {
        if f.is_finite() {
            assert_eq!(f32::from(v.0[0]), (f * 16.0).max(1.0));
        } else {
            assert_eq!(v.0[0], 0);
        }
    }
    assert_eq!(
        image::open(&prev).unwrap().into_rgb8().dimensions(),
        (96, 40)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    for key in [
        "width",
        "height",
        "min_disp",
        "num_disp",
        "mode",
        "compute_ms_median",
        "working_memory_bytes",
    ] {
        assert!(json.get(key).is_some(), "stats lack {key}");
    }
    assert_eq!(json["width"], 96);
    assert_eq!(json["mode"], "sgm");
    // The demo's own pair has exact ground truth; eval over it must be near perfect.
    let e = exe()
        .args([
            "eval",
            "--disp",
            s(&pfm),
            "--gt",
            s(&d.join("gt_disp.pfm")),
            "--json",
        ])
        .output()
        .unwrap();
    let e: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
    assert!(e["all"]["bad_2"].as_f64().unwrap() < 0.1, "{e}");
}
