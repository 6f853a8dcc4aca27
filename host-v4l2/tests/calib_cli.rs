//! Calibration commands: bad calibration files give one line naming the file and field; good
//! ones give the promised outputs. Self-contained: the calibrations are written here.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_weldstereo"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("weldstereo-calib-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    exe().args(args).output().unwrap()
}

fn fails_with(args: &[&str], needles: &[&str]) {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: expected '{n}' in '{err}'");
    }
}

fn matrix(name: &str, rows: usize, cols: usize, data: &str) -> String {
    format!("{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {data} ]\n")
}

const K: &str = "100., 0., 47.5, 0., 100., 19.5, 0., 0., 1.";
const D: &str = "0., 0., 0., 0., 0.";
const I3: &str = "1., 0., 0., 0., 1., 0., 0., 0., 1.";

/// A rig of two identical, parallel, distortion-free 96x40 cameras 1 unit apart: its
/// rectification is the identity.
fn identity_rig(header: &str) -> String {
    let mut s = format!("{header}\n---\nimage_width: 96\nimage_height: 40\n");
    s += &matrix("K1", 3, 3, K);
    s += &matrix("D1", 1, 5, D);
    s += &matrix("K2", 3, 3, K);
    s += &matrix("D2", 1, 5, D);
    s += &matrix("R", 3, 3, I3);
    s += &matrix("T", 3, 1, "-1., 0., 0.");
    s
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn bad_calibrations_name_file_and_field() {
    let d = tmp("bad");
    let good = identity_rig("%YAML:1.0");
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "malformed.yml",
            good.replace("rows: 3\n   cols: 3", "rows: [3"),
            vec!["malformed.yml"],
        ),
        (
            "no_t.yml",
            good.replace(&matrix("T", 3, 1, "-1., 0., 0."), ""),
            vec!["no_t.yml", "missing matrix T"],
        ),
        (
            "shape.yml",
            good.replace(
                &matrix("K1", 3, 3, K),
                &matrix("K1", 2, 2, "1., 0., 0., 1."),
            ),
            vec!["shape.yml", "K1: is 2x2, expected 3x3"],
        ),
        (
            "nan.yml",
            good.replacen("100., 0., 47.5", ".NaN, 0., 47.5", 1),
            vec!["nan.yml", "K1: data[0]", "not finite"],
        ),
        (
            "inf.yml",
            good.replace("-1., 0., 0.", "-.Inf, 0., 0."),
            vec!["inf.yml", "T: data[0]", "not finite"],
        ),
        (
            "baseline.yml",
            good.replace("-1., 0., 0.", "-1e-12, 0., 0."),
            vec!["baseline.yml", "T: baseline is zero"],
        ),
        (
            "rotation.yml",
            good.replace(
                &matrix("R", 3, 3, I3),
                &matrix("R", 3, 3, "1., 0.2, 0., 0., 1., 0., 0., 0., 1."),
            ),
            vec!["rotation.yml", "R: not a rotation"],
        ),
        (
            "distortion.yml",
            good.replace(&matrix("D1", 1, 5, D), &matrix("D1", 1, 3, "0., 0., 0.")),
            vec!["distortion.yml", "D1:", "4, 5, 8, 12 or 14"],
        ),
        (
            "camera.yml",
            good.replacen("100., 0., 47.5", "-100., 0., 47.5", 1),
            vec!["camera.yml", "K1: not a camera matrix"],
        ),
        (
            "left_right.yml",
            good.replace("-1., 0., 0.", "1., 0., 0."),
            vec!["left_right.yml", "second camera is left of the first"],
        ),
    ];
    for (name, text, needles) in cases {
        let p = write(&d, name, &text);
        fails_with(&["calib", "show", "--calib", s(&p)], &needles);
    }
    let no_size = write(
        &d,
        "no_size.yml",
        &good.replace("image_width: 96\nimage_height: 40\n", ""),
    );
    fails_with(
        &["calib", "show", "--calib", s(&no_size)],
        &["no_size.yml", "--image-size"],
    );
    let ok = run(&[
        "calib",
        "show",
        "--calib",
        s(&no_size),
        "--image-size",
        "96x40",
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let good_file = write(&d, "good.yml", &good);
    fails_with(
        &[
            "calib",
            "show",
            "--calib",
            s(&good_file),
            "--image-size",
            "64x40",
        ],
        &["differs from the given 64x40"],
    );
    fails_with(
        &["calib", "show", "--calib", s(&d.join("absent.yml"))],
        &["absent.yml"],
    );
    fails_with(&["calib", "show"], &["--calib"]);
    fails_with(
        &[
            "calib",
            "show",
            "--calib",
            s(&good_file),
            "--grid-step",
            "12",
        ],
        &["--grid-step"],
    );
    fails_with(
        &[
            "calib",
            "show",
            "--calib",
            s(&good_file),
            "--max-ring-rows",
            "1",
        ],
        &["ring", "maximum is 1"],
    );
}

#[test]
fn show_json_and_opencv_sample_pair() {
    let d = tmp("show");
    // OpenCV's stereo_calib sample writes intrinsics.yml (M1 D1 M2 D2) and extrinsics.yml
    // (R T R1 R2 P1 P2 Q) without the image size; OpenCV 5 writes the YAML 1.2 header.
    let mut intr = "%YAML 1.2\n---\n".to_string();
    intr += &matrix("M1", 3, 3, K);
    intr += &matrix("D1", 1, 4, "0., 0., 0., 0.");
    intr += &matrix("M2", 3, 3, K);
    intr += &matrix("D2", 1, 8, "0., 0., 0., 0., 0., 0., 0., 0.");
    let mut extr = "%YAML:1.0\n".to_string();
    extr += &matrix("R", 3, 3, I3);
    extr += &matrix("T", 3, 1, "-2., 0., 0.");
    extr += &matrix("R1", 3, 3, I3);
    extr += &matrix("R2", 3, 3, I3);
    extr += &matrix(
        "P1",
        3,
        4,
        "100., 0., 47.5, 0., 0., 100., 19.5, 0., 0., 0., 1., 0.",
    );
    extr += &matrix(
        "P2",
        3,
        4,
        "100., 0., 47.5, -200., 0., 100., 19.5, 0., 0., 0., 1., 0.",
    );
    let (i, e) = (
        write(&d, "intrinsics.yml", &intr),
        write(&d, "extrinsics.yml", &extr),
    );
    let args = [
        "calib",
        "show",
        "--calib",
        s(&i),
        "--calib",
        s(&e),
        "--image-size",
        "96x40",
    ];
    let mut json_args = args.to_vec();
    json_args.extend(["--json", "--distance", "50"]);
    let out = run(&json_args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for (key, rows, cols) in [
        ("R1", 3, 3),
        ("R2", 3, 3),
        ("P1", 3, 4),
        ("P2", 3, 4),
        ("Q", 4, 4),
    ] {
        let m = v[key].as_array().unwrap_or_else(|| panic!("{key} missing"));
        assert_eq!(m.len(), rows, "{key}");
        assert!(
            m.iter().all(|r| r.as_array().unwrap().len() == cols),
            "{key}"
        );
    }
    assert_eq!(v["baseline"].as_f64(), Some(2.0));
    assert_eq!(v["focal_px"].as_f64(), Some(100.0));
    // d = f B / Z = 100 * 2 / 50.
    assert_eq!(v["disparity_at_distance_px"].as_f64(), Some(4.0));
    assert_eq!(v["rectification"], "from file");
    assert!(v["remap"]["table_bytes"].as_u64().unwrap() > 0);
}

fn grey_png(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> u8) {
    image::GrayImage::from_fn(w, h, |x, y| image::Luma([f(x, y)]))
        .save(path)
        .unwrap();
}

#[test]
fn identity_rig_rectifies_to_the_input_and_matches() {
    let d = tmp("identity");
    let cal = write(&d, "rig.yml", &identity_rig("%YAML 1.2"));
    let tex = |x: u32, y: u32| ((x * 7919 + y * 104729) % 251) as u8;
    let (l, r) = (d.join("l.png"), d.join("r.png"));
    grey_png(&l, 96, 40, tex);
    grey_png(&r, 96, 40, |x, y| tex(x + 6, y));
    let (ol, or) = (d.join("rl.png"), d.join("rr.png"));
    let out = run(&[
        "rectify",
        "--calib",
        s(&cal),
        "--left",
        s(&l),
        "--right",
        s(&r),
        "--out-left",
        s(&ol),
        "--out-right",
        s(&or),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read = |p: &Path| image::open(p).unwrap().to_luma8().into_raw();
    assert_eq!(
        read(&ol),
        read(&l),
        "identity rig leaves the left image as it is"
    );
    assert_eq!(read(&or), read(&r));

    let stats = d.join("stats.json");
    let out = run(&[
        "disparity",
        "--calib",
        s(&cal),
        "--left",
        s(&l),
        "--right",
        s(&r),
        "--num-disp",
        "16",
        "--stats-json",
        s(&stats),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert!(v["rectifier"]["ring_rows_left"].as_u64().unwrap() >= 2);
    assert!(v["density"].as_f64().unwrap() > 0.5);

    let small = d.join("small.png");
    grey_png(&small, 64, 40, tex);
    fails_with(
        &[
            "rectify",
            "--calib",
            s(&cal),
            "--left",
            s(&small),
            "--right",
            s(&r),
            "--out-left",
            s(&ol),
            "--out-right",
            s(&or),
        ],
        &["small.png", "64x40", "rig.yml", "96x40"],
    );
    fails_with(
        &[
            "disparity",
            "--calib",
            s(&cal),
            "--left",
            s(&l),
            "--right",
            s(&small),
        ],
        &["64x40"],
    );

    let map = d.join("map.csv");
    let out = run(&[
        "calib",
        "map",
        "--calib",
        s(&cal),
        "--step",
        "16",
        "--out",
        s(&map),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&map).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("u,v,left_src_x,left_src_y,right_src_x,right_src_y")
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 6 * 3, "u = 0..96 step 16, v = 0..40 step 16");
    assert_eq!(rows[7], "16,16,16.0000,16.0000,16.0000,16.0000");
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn export_writes_a_sensor_image_and_a_bad_one_is_one_line() {
    let d = tmp("export");
    let cal = write(&d, "rig.yml", &identity_rig("%YAML:1.0"));
    let img = d.join("rig.img");
    let said = ok(&[
        "calib",
        "export",
        "--calib",
        s(&cal),
        "--grid-step",
        "8",
        "--spec",
        "iso5817:C:10",
        "--out",
        s(&img),
    ]);
    assert!(
        said.contains("96x40 raw") && said.contains("with spec"),
        "{said}"
    );
    let shown = ok(&["calib", "show-image", s(&img)]);
    for needle in [
        "format 1.1",
        "weld sensor at the default memory settings (max_disparities 80): 48 disparities exceed the image width 24",
        "raw image: 96x40 px",
        "remap grid 8 px (13x6 nodes, 156 entries per table)",
        "section 0x0012 spec",
        "behind_mm: 2.0",
        "travel_mm_s: None",
        "placed: false",
    ] {
        assert!(shown.contains(needle), "'{needle}' in {shown}");
    }
    // The config file's weld keys, and the command line over them.
    let config = write(
        &d,
        "sensor.toml",
        "[camera]\ncalib = \"rig.yml\"\n[weld]\nbehind_mm = 3.5\nslab_mm = 2.0\ntravel_mm_s = 5.0\n",
    );
    let img2 = d.join("config.img");
    ok(&[
        "calib",
        "export",
        "--config",
        s(&config),
        "--slab",
        "0.5",
        "--out",
        s(&img2),
    ]);
    let shown = ok(&["calib", "show-image", s(&img2)]);
    for needle in [
        "behind_mm: 3.5",
        "slab_mm: 0.5",
        "travel_mm_s: Some(5.0)",
        "spec: none",
    ] {
        assert!(shown.contains(needle), "'{needle}' in {shown}");
    }

    // Corrupt, cut, not an image, from a newer format: one line naming the file, exit 2.
    let bytes = std::fs::read(&img).unwrap();
    let mut flipped = bytes.clone();
    flipped[200] ^= 0x10;
    let bad = write_bytes(&d, "flipped.img", &flipped);
    fails_with(
        &["calib", "show-image", s(&bad)],
        &["flipped.img", "checksum mismatch"],
    );
    let cut = write_bytes(&d, "cut.img", &bytes[..bytes.len() / 2]);
    fails_with(&["calib", "show-image", s(&cut)], &["cut.img", "truncated"]);
    let not = write_bytes(&d, "not.img", b"%YAML:1.0\n---\n");
    fails_with(&["calib", "show-image", s(&not)], &["not.img", "bad magic"]);
    let mut newer = bytes.clone();
    newer[4] = 2;
    let newer = write_bytes(&d, "newer.img", &newer);
    fails_with(
        &["calib", "show-image", s(&newer)],
        &["newer.img", "version 2"],
    );
    fails_with(
        &["calib", "show-image", s(&d.join("absent.img"))],
        &["absent.img", "cannot read"],
    );
    // Bad export options.
    let out = d.join("x.img");
    fails_with(
        &[
            "calib",
            "export",
            "--calib",
            s(&cal),
            "--grid-step",
            "12",
            "--out",
            s(&out),
        ],
        &["--grid-step"],
    );
    fails_with(
        &[
            "calib",
            "export",
            "--calib",
            s(&cal),
            "--behind",
            "30",
            "--out",
            s(&out),
        ],
        &["--behind"],
    );
    fails_with(
        &[
            "calib",
            "export",
            "--calib",
            s(&cal),
            "--spec",
            "iso5817:B:2",
            "--out",
            s(&out),
        ],
        &["--spec"],
    );
    fails_with(
        &["calib", "export", "--mock=nowhere", "--out", s(&out)],
        &["--mock", "nowhere"],
    );
    fails_with(
        &[
            "calib",
            "export",
            "--calib",
            s(&cal),
            "--out",
            s(&d.join("no/such/dir.img")),
        ],
        &["dir.img", "cannot write"],
    );
    assert!(!out.exists());
}

#[test]
fn export_of_the_mock_rig_by_default() {
    let d = tmp("export-mock");
    let img = d.join("mock.img");
    let said = ok(&["calib", "export", "--out", s(&img)]);
    assert!(
        said.contains("640x480 raw") && said.contains("grid 16 px"),
        "{said}"
    );
    let shown = ok(&["calib", "show-image", s(&img)]);
    assert!(shown.contains("travel_mm_s: Some(6.0)"), "{shown}");
    assert!(shown.contains("glare: Some(250)") && shown.contains("from_right: false"));
    assert!(shown.contains("tracking: true, positions: false, pool_fixed: None, glare_fixed: None"));
    assert!(shown.contains("weld sensor: arena "), "{shown}");
    assert_eq!(std::fs::metadata(&img).unwrap().len(), 10_700);
    // run's options that shape the sensor, as run takes them.
    let img = d.join("options.img");
    ok(&[
        "calib",
        "export",
        "--whole",
        "--positions",
        "--pool-level",
        "190",
        "--glare",
        "248",
        "--smooth",
        "3",
        "--band-below",
        "1",
        "--spec",
        "iso5817:C:10",
        "--out",
        s(&img),
    ]);
    let shown = ok(&["calib", "show-image", s(&img)]);
    for needle in [
        "smooth_frames: 3",
        "band_below_mm: 1.0",
        "tracking: false, positions: true, pool_fixed: Some(190), glare_fixed: Some(248)",
        "placed: true",
    ] {
        assert!(shown.contains(needle), "'{needle}' in {shown}");
    }
    fails_with(
        &["calib", "export", "--pool-level", "300", "--out", s(&img)],
        &["--pool-level"],
    );
}

fn write_bytes(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}
