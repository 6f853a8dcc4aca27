//! `run` and `eval-profiles` end to end on the synthetic weld camera.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_weldstereo"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("weldstereo-run-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    exe().args(args).output().unwrap()
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

const HEADER: &str = "frame,timestamp_us,freeze_row,profile_row,width_mm,height_mm,toe_left_deg,toe_right_deg,area_mm2,undercut_left_mm,undercut_right_mm,center_offset_mm,valid_fraction,verdict,flags";

/// Fraction of frames within tolerance per metric, from `eval-profiles --json`.
fn within(dir: &Path) -> std::collections::HashMap<String, f64> {
    let o = run(&[
        "eval-profiles",
        "--json",
        "--truth",
        s(&dir.join("truth.csv")),
        "--profiles",
        s(&dir.join("profiles.csv")),
    ]);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .map(|m| {
            (
                m["metric"].as_str().unwrap().to_string(),
                m["within"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn mock_run_measures_the_bead() {
    for (preset, seed) in [("bead-on-plate", "202"), ("undercut", "101")] {
        let d = tmp(&format!("mock-{preset}"));
        let o = run(&[
            "run",
            "--source",
            &format!("mock:{preset}"),
            "--seed",
            seed,
            "--frames",
            "6",
            "--out",
            s(&d),
        ]);
        ok(&o);
        let csv = std::fs::read_to_string(d.join("profiles.csv")).unwrap();
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some(HEADER));
        assert_eq!(lines.count(), 6);
        assert_eq!(
            std::fs::read_to_string(d.join("profiles.jsonl"))
                .unwrap()
                .lines()
                .count(),
            6
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary["frames"], 6);
        let w = within(&d);
        eprintln!("{preset} seed {seed}: within tolerance {w:?}");
        // Bounds at the figures reached on these unseen seeds (see README), so a regression fails.
        assert_eq!(w["height_mm"], 1.0, "{preset}");
        assert!(w["width_mm"] >= 0.99, "{preset}");
        assert!(
            w["undercut_left_mm"] >= 0.99 && w["undercut_right_mm"] >= 0.99,
            "{preset}"
        );
        assert!(
            w["toe_left_deg"] >= 0.99 && w["toe_right_deg"] >= 0.99,
            "{preset}"
        );
    }
}

#[test]
fn mock_run_measures_the_lap_fillet() {
    let d = tmp("mock-fillet");
    let o = run(&[
        "run",
        "--source",
        "mock:fillet-lap",
        "--seed",
        "404",
        "--frames",
        "6",
        "--out",
        s(&d),
    ]);
    ok(&o);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["joint"], "lap-fillet");
    // Frame 0 locks the sensor on to the plate; the survey on frame 1 finds the lap; frames 2-5
    // measure it.
    assert_eq!(summary["measured"], 4);
    assert_eq!(summary["frames_locking"], 2);
    let more = std::fs::read_to_string(d.join("measures.csv")).unwrap();
    assert!(more.starts_with("frame,joint,throat_mm,convexity_mm,"));
    assert_eq!(
        more.lines().filter(|l| l.contains(",lap-fillet,")).count(),
        5
    );
    let w = within(&d);
    eprintln!("fillet-lap seed 404: within tolerance {w:?}");
    // Bounds at the figures reached on this unseen seed (see README), so a regression fails.
    for metric in [
        "width_mm",
        "height_mm",
        "throat_mm",
        "convexity_mm",
        "toe_right_deg",
    ] {
        assert_eq!(w[metric], 1.0, "{metric}: {w:?}");
    }
}

#[test]
fn save_writes_disparity_cloud_and_rectified_views() {
    let d = tmp("save");
    let o = run(&[
        "run",
        "--source",
        "mock",
        "--frames",
        "3",
        "--save",
        "disparity,cloud,rectified",
        "--out",
        s(&d),
    ]);
    ok(&o);
    // Frame 0 is lock-on's (no band yet: no disparities), frame 1 the survey's (its wide band);
    // frame 2 is matched in the measuring band.
    let disp = weldstereo_host::pfm::read(&d.join("disparity/000002.pfm")).unwrap();
    assert_eq!((disp.width, disp.height), (640, 480));
    let finite: Vec<f32> = disp
        .values
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    assert!(finite.len() > disp.values.len() / 2, "{}", finite.len());
    let ply = std::fs::read(d.join("cloud/000002.ply")).unwrap();
    let end = ply.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let header = String::from_utf8_lossy(&ply[..end]).to_string();
    let count: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .unwrap()
        .parse()
        .unwrap();
    // One vertex per valid disparity: three f32 and three u8.
    assert_eq!(count, finite.len());
    assert_eq!(ply.len() - end, count * 15);
    // The mock's plate is about 175 mm from the cameras.
    let z = f32::from_le_bytes(ply[end + 8..end + 12].try_into().unwrap());
    assert!((120.0..230.0).contains(&z), "{z}");
    for side in ["left", "right"] {
        let img =
            weldstereo_host::image_io::read_grey(&d.join(format!("rectified/{side}/000002.png")))
                .unwrap();
        assert_eq!((img.width, img.height), (640, 480));
    }
    let bad = run(&["run", "--source", "mock", "--save", "depth", "--out", s(&d)]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("--save") && err.lines().count() == 1, "{err}");
}

#[test]
fn searches_for_the_plate_again_after_lost_frames() {
    let d = tmp("relock");
    let shot = d.join("shot");
    ok(&run(&["synth", "--frames", "1", "--out", s(&shot)]));
    // Frame 0 three times (lock-on, the survey, measured), six dark frames (the lens covered,
    // the arc out), frame 0 twice again.
    let session = d.join("session");
    let dark = weldstereo_host::image_io::Grey {
        width: 640,
        height: 480,
        pixels: vec![3; 640 * 480],
    };
    let shot_at = |f: usize| !(3..9).contains(&f);
    for side in ["left", "right"] {
        std::fs::create_dir_all(session.join(side)).unwrap();
        for f in 0..11 {
            let dst = session.join(side).join(format!("{f:06}.png"));
            if shot_at(f) {
                std::fs::copy(shot.join(side).join("000000.png"), dst).unwrap();
            } else {
                weldstereo_host::image_io::write_grey(&dst, &dark).unwrap();
            }
        }
    }
    std::fs::copy(shot.join("calib.yml"), session.join("calib.yml")).unwrap();
    let out = d.join("out");
    let src = format!("frames:{}", s(&session));
    ok(&run(&["run", "--source", &src, "--out", s(&out)]));
    let csv = std::fs::read_to_string(out.join("profiles.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    let width = |r: &str| r.split(',').nth(4).and_then(|v| v.parse::<f64>().ok());
    assert!(rows[0].ends_with(",locking") && rows[1].ends_with(",locking"));
    for r in &rows[3..8] {
        assert_eq!(width(r), None, "{r}");
        assert!(r.ends_with("no-pool"), "{r}");
    }
    // After the fifth dark frame the next one searches again and finds no plate: the old lock
    // stays, and the weld is measured again when it comes back, as before.
    assert!(rows[8].ends_with(",locking|no-lock"), "{}", rows[8]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["relocks"], 1);
    assert_eq!(summary["frames_locking"], 3);
    let (before, after) = (width(rows[2]).unwrap(), width(rows[9]).unwrap());
    assert!((before - after).abs() < 0.1, "{before} then {after}");

    // A session that starts dark has no plate to lock on to: a clear error, not a plane found
    // in a featureless frame.
    let dark_start = d.join("dark-start");
    for side in ["left", "right"] {
        std::fs::create_dir_all(dark_start.join(side)).unwrap();
        let dst = dark_start.join(side).join("000000.png");
        std::fs::copy(session.join(side).join("000003.png"), dst).unwrap();
    }
    std::fs::copy(shot.join("calib.yml"), dark_start.join("calib.yml")).unwrap();
    let src = format!("frames:{}", s(&dark_start));
    let dark_out = d.join("out-dark");
    let o = run(&["run", "--source", &src, "--out", s(&dark_out)]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no plate found"), "{err}");
    // The frames are still written, each flagged.
    let csv = std::fs::read_to_string(dark_out.join("profiles.csv")).unwrap();
    assert!(
        csv.lines().nth(1).unwrap().ends_with(",locking|no-lock"),
        "{csv}"
    );
}

#[test]
fn recorded_session_goes_on_past_a_bad_frame() {
    let d = tmp("frames");
    let session = d.join("session");
    ok(&run(&["synth", "--frames", "5", "--out", s(&session)]));
    std::fs::write(session.join("right/000001.png"), b"not a png").unwrap();
    let out = d.join("out");
    let rows_file = d.join("session.rows");
    let o = run(&[
        "run",
        "--source",
        &format!("frames:{}", s(&session)),
        "--out",
        s(&out),
        "--rows-out",
        s(&rows_file),
    ]);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("000001.png"), "the bad frame is named: {err}");
    // The rows file (docs/firmware.md): the header, then four frames of rows and the
    // unreadable one as a skip with its status and, as the sensor was given, no time stamp.
    let bytes = std::fs::read(&rows_file).unwrap();
    let frame_bytes = 24 + 2 * 640 * 480;
    assert_eq!(bytes.len(), 16 + 4 * frame_bytes + 24);
    assert_eq!(&bytes[..12], b"WSRW\x01\x00\x00\x00\x80\x02\xe0\x01");
    let skip = &bytes[16 + frame_bytes..16 + frame_bytes + 24];
    assert_eq!(&skip[..4], &[1, 0, 0x00, 0x10], "skipped, UNREADABLE");
    let third = &bytes[16 + frame_bytes + 24..];
    assert_eq!(&third[..2], &[0, 1]);
    assert_eq!(u64::from_le_bytes(third[8..16].try_into().unwrap()), 66_667);
    let csv = std::fs::read_to_string(out.join("profiles.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 5);
    assert!(rows[1].ends_with("unreadable"), "{}", rows[1]);
    assert!(rows[1].starts_with("1,,,,,,"), "{}", rows[1]);
    // Frame 0 locks on, frame 2 is the survey's; frames 3 and 4 measure the bead.
    assert!(rows[0].ends_with(",locking") && rows[2].ends_with(",locking"));
    for r in [rows[3], rows[4]] {
        let width: f64 = r.split(',').nth(4).unwrap().parse().unwrap();
        assert!((width - 8.0).abs() < 1.0, "{r}");
    }
    // Time stamps come from timestamps.csv.
    assert!(rows[2].starts_with("2,66667,"), "{}", rows[2]);
    // Frame 4 is matched in a window of rows (frame 3 measured); matching it whole measures
    // the same bead.
    let whole = d.join("whole");
    let src = format!("frames:{}", s(&session));
    ok(&run(&[
        "run",
        "--source",
        &src,
        "--whole",
        "--out",
        s(&whole),
    ]));
    let csv = std::fs::read_to_string(whole.join("profiles.csv")).unwrap();
    let whole_rows: Vec<&str> = csv.lines().skip(1).collect();
    let col = |r: &str, k: usize| -> f64 { r.split(',').nth(k).unwrap().parse().unwrap() };
    for k in [4, 5] {
        let (a, b) = (col(rows[4], k), col(whole_rows[4], k));
        assert!((a - b).abs() < 0.1, "column {k}: window {a}, whole {b}");
    }
    // The window is narrow too: the 8 mm bead, 8 mm of plate each side and the margins, not
    // the 640 columns.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["frames_matched_in_window"], 1, "{summary}");
    let columns = summary["window_columns_mean"].as_f64().unwrap();
    assert!((200.0..480.0).contains(&columns), "{summary}");

    // An unreadable first frame does not end the run: the sensor locks on from the next one.
    std::fs::write(
        session.join("right/000001.png"),
        std::fs::read(session.join("right/000002.png")).unwrap(),
    )
    .unwrap();
    std::fs::write(session.join("left/000000.png"), b"not a png").unwrap();
    let first = d.join("first-bad");
    let o = run(&["run", "--source", &src, "--out", s(&first)]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("000000.png"));
    let csv = std::fs::read_to_string(first.join("profiles.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert!(rows[0].ends_with("unreadable"), "{}", rows[0]);
    assert!(rows[1].ends_with(",locking") && rows[2].ends_with(",locking"));
    for r in [rows[3], rows[4]] {
        let width: f64 = r.split(',').nth(4).unwrap().parse().unwrap();
        assert!((width - 8.0).abs() < 1.0, "{r}");
    }
}

/// Each frame's reported width (profiles.csv) and its own width (profiles.jsonl's `raw`).
/// Frames without measures (frame 0, lock-on's) are left out.
fn widths(dir: &Path) -> Vec<(f64, f64)> {
    let csv = std::fs::read_to_string(dir.join("profiles.csv")).unwrap();
    let jsonl = std::fs::read_to_string(dir.join("profiles.jsonl")).unwrap();
    csv.lines()
        .skip(1)
        .zip(jsonl.lines())
        .filter(|(row, _)| !row.split(',').nth(4).unwrap().is_empty())
        .map(|(row, line)| {
            let width: f64 = row.split(',').nth(4).unwrap().parse().unwrap();
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            (width, v["raw"][0].as_f64().unwrap())
        })
        .collect()
}

#[test]
fn reported_measures_are_the_median_of_the_frames_around() {
    let d = tmp("smooth");
    let args = ["run", "--source", "mock", "--seed", "31", "--frames", "9"];
    ok(&run(&[&args[..], &["--out", s(&d)]].concat()));
    let got = widths(&d);
    assert_eq!(got.len(), 7);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["smooth_frames"], 5);
    let mut moved = 0;
    for (k, &(reported, _)) in got.iter().enumerate() {
        // Centred: frames k-2..=k+2, cut short at the session's ends (every frame after
        // lock-on's is measured here).
        let around = k.saturating_sub(2)..(k + 3).min(got.len());
        let mut window: Vec<f64> = got[around].iter().map(|w| w.1).collect();
        window.sort_by(f64::total_cmp);
        let n = window.len();
        let median = (window[(n - 1) / 2] + window[n / 2]) / 2.0;
        // profiles.csv has 3 decimals, the raw values 4.
        assert!((reported - median).abs() < 0.0011, "frame {k}: {got:?}");
        moved += usize::from((reported - got[k].1).abs() > 0.002);
    }
    assert!(moved > 0, "no frame's width moved: {got:?}");
    // One frame's window: each frame's own measures.
    let own = d.join("own");
    ok(&run(
        &[&args[..], &["--smooth", "1", "--out", s(&own)]].concat()
    ));
    for (k, (reported, raw)) in widths(&own).into_iter().enumerate() {
        assert!(
            (reported - raw).abs() < 0.0006,
            "frame {k}: {reported} {raw}"
        );
        assert!(
            (raw - got[k].1).abs() < 1e-9,
            "frame {k}: same frames, same own width"
        );
    }
}

#[test]
fn bad_sources_are_named() {
    let d = tmp("bad");
    for (args, needle) in [
        (
            vec!["run", "--source", "camera0", "--out", s(&d)],
            "camera0",
        ),
        (
            vec![
                "run",
                "--source",
                "frames:/nonexistent/session",
                "--out",
                s(&d),
            ],
            "/nonexistent/session",
        ),
        (vec!["run", "--source", "mock:nope", "--out", s(&d)], "nope"),
        (vec!["run", "--frames", "0", "--out", s(&d)], "--frames"),
        (vec!["run", "--slab", "0", "--out", s(&d)], "--slab"),
        (vec!["run", "--smooth", "0", "--out", s(&d)], "--smooth"),
        (vec!["run", "--smooth", "16", "--out", s(&d)], "--smooth"),
        (vec!["run", "--behind=-1", "--out", s(&d)], "--behind"),
        (
            vec!["run", "--band-above", "0", "--out", s(&d)],
            "--band-above",
        ),
        (
            vec!["run", "--band-below", "25", "--out", s(&d)],
            "--band-below",
        ),
    ] {
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{needle}: {err}");
    }
}

#[test]
fn true_disparity_agrees_with_the_matcher_and_measures_exactly() {
    let d = tmp("truth-disparity");
    let shot = d.join("shot");
    // Three frames: the sensor locks on to the plate on the first and finds the joint on the
    // second.
    ok(&run(&[
        "synth",
        "--frames",
        "3",
        "--truth-disparity",
        "--out",
        s(&shot),
    ]));
    // Measured from the true disparity, every measure is within tolerance: what the matcher's
    // disparity loses is the matcher's, not the profile stage's.
    let exact = d.join("exact");
    let truth_dir = shot.join("truth_disparity");
    let source = format!("frames:{}", s(&shot));
    let given = ["--disparity", s(&truth_dir)];
    ok(&run(&[
        &["run", "--source", &source, "--out", s(&exact)],
        &given[..],
    ]
    .concat()));
    std::fs::copy(shot.join("truth.csv"), exact.join("truth.csv")).unwrap();
    let w = within(&exact);
    for (metric, frac) in &w {
        if !metric.starts_with("area") {
            assert_eq!(*frac, 1.0, "{metric} from the true disparity: {w:?}");
        }
    }
    // And a lap fillet's legs, toe, throat and convexity (the lower plate lies on the image's
    // left here, so its toe is `toe_left`).
    let fillet = d.join("fillet");
    let scene = [
        "--scene",
        "fillet-lap",
        "--frames",
        "3",
        "--truth-disparity",
    ];
    ok(&run(&[&["synth", "--out", s(&fillet)], &scene[..]].concat()));
    let exact_fillet = d.join("exact-fillet");
    let fillet_source = format!("frames:{}", s(&fillet));
    let fillet_truth = fillet.join("truth_disparity");
    let given = ["--disparity", s(&fillet_truth)];
    let args = ["run", "--source", &fillet_source, "--out", s(&exact_fillet)];
    ok(&run(&[&args[..], &given[..]].concat()));
    std::fs::copy(fillet.join("truth.csv"), exact_fillet.join("truth.csv")).unwrap();
    let measures = "truth_measures.csv";
    std::fs::copy(fillet.join(measures), exact_fillet.join(measures)).unwrap();
    let w = within(&exact_fillet);
    for metric in ["width_mm", "height_mm", "throat_mm", "convexity_mm"] {
        assert_eq!(w[metric], 1.0, "{metric} from the true disparity: {w:?}");
    }
    assert_eq!(w["toe_left_deg"].max(w["toe_right_deg"]), 1.0, "{w:?}");

    // A deep undercut beside a tall bead: seen from behind and above, the groove's floor at the
    // crest's position lies on rows further back than the crest's, which the section must use.
    let deep = d.join("deep");
    let scene = d.join("deep.toml");
    std::fs::write(
        &scene,
        "seed = 5\n[bead]\nundercut_mm = 1.2\nheight_mm = 3.0\n",
    )
    .unwrap();
    let args = ["synth", "--frames", "3", "--truth-disparity", "--scene"];
    ok(&run(&[&args[..], &[s(&scene), "--out", s(&deep)]].concat()));
    let exact_deep = d.join("exact-deep");
    let deep_source = format!("frames:{}", s(&deep));
    let deep_truth = deep.join("truth_disparity");
    let args = ["run", "--source", &deep_source, "--out", s(&exact_deep)];
    ok(&run(&[&args[..], &["--disparity", s(&deep_truth)]].concat()));
    std::fs::copy(deep.join("truth.csv"), exact_deep.join("truth.csv")).unwrap();
    let w = within(&exact_deep);
    for metric in [
        "undercut_left_mm",
        "undercut_right_mm",
        "width_mm",
        "height_mm",
    ] {
        assert_eq!(w[metric], 1.0, "{metric} beside a deep undercut: {w:?}");
    }

    let o = run(&[
        "run",
        "--source",
        &source,
        "--disparity",
        "/nowhere",
        "--out",
        s(&exact),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--disparity: /nowhere is not a folder"));
    let out = d.join("out");
    let source = format!("frames:{}", s(&shot));
    ok(&run(&[
        "run",
        "--source",
        &source,
        "--whole",
        "--save",
        "disparity",
        "--out",
        s(&out),
    ]));
    let read = |p: PathBuf| weldstereo_host::pfm::read(&p).unwrap();
    let truth = read(shot.join("truth_disparity/000002.pfm"));
    let got = read(out.join("disparity/000002.pfm"));
    assert_eq!((truth.width, truth.height), (got.width, got.height));
    assert!(truth.values.iter().all(|v| !v.is_nan()), "inf, never NaN");
    let mut err: Vec<f32> = truth
        .values
        .iter()
        .zip(&got.values)
        .filter(|(t, g)| t.is_finite() && g.is_finite())
        .map(|(t, g)| (t - g).abs())
        .collect();
    // The matcher only searches the plate's band, so it covers part of the view.
    assert!(
        err.len() > truth.values.len() / 4,
        "{} pixels compared",
        err.len()
    );
    err.sort_by(f32::total_cmp);
    let median = err[err.len() / 2];
    let p90 = err[err.len() * 9 / 10];
    assert!(
        median < 0.2 && p90 < 0.6,
        "median {median} px, p90 {p90} px"
    );
}

#[test]
fn spec_fills_verdict_and_flags() {
    let d = tmp("spec");
    // Four frames: the first two lock on and find the joint (not judged), the next two are
    // judged.
    let args = ["run", "--source", "mock:undercut", "--frames", "4"];
    ok(&run(&[
        &args[..],
        &["--spec", "iso5817:B:8", "--out", s(&d)],
    ]
    .concat()));
    let csv = std::fs::read_to_string(d.join("profiles.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 4);
    for r in &rows[..2] {
        assert_eq!((r[13], r[14]), ("", "locking"));
    }
    for r in &rows[2..] {
        // The undercut preset's toes (about 125 degrees) are below level B's 150 for butt welds.
        assert_eq!(r[13], "fail", "{r:?}");
        assert!(r[14].contains("505-toe-angle+"), "{r:?}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["spec"], "iso5817:B:8");
    assert_eq!(summary["verdicts"]["fail"], 2);
    // The whole weld: failed, one stretch over both frames, placed by the mock's travel speed
    // (6 mm/s at 30 fps: 0.2 mm a frame).
    let weld = &summary["weld"];
    assert_eq!(weld["verdict"], "fail");
    assert_eq!(weld["worst"]["rule"], "505-toe-angle");
    assert_eq!(weld["rule_failures"]["505-toe-angle"], 2);
    let stretch = &weld["stretches"][0];
    assert_eq!(
        (stretch["from_frame"].as_u64(), stretch["to_frame"].as_u64()),
        (Some(2), Some(3))
    );
    assert!(
        (stretch["from_mm"].as_f64().unwrap() - 0.4).abs() < 1e-3,
        "{stretch}"
    );
    assert!(
        (stretch["to_mm"].as_f64().unwrap() - 0.6).abs() < 1e-3,
        "{stretch}"
    );
    assert_eq!(weld["stretches"].as_array().unwrap().len(), 1);
    // Level D accepts the same toes (90 degrees).
    let d2 = d.join("level-d");
    ok(&run(&[
        &args[..],
        &["--spec", "iso5817:D:8", "--out", s(&d2)],
    ]
    .concat()));
    let csv = std::fs::read_to_string(d2.join("profiles.csv")).unwrap();
    for line in csv.lines().skip(3) {
        let verdict = line.split(',').nth(13).unwrap();
        assert_eq!(verdict, "pass", "{line}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d2.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["weld"]["verdict"], "pass");
    assert!(summary["weld"]["stretches"].as_array().unwrap().is_empty());
    // A spec file: level D with a nominal width the undercut preset's bead (about 7.6 mm) misses.
    let file = d.join("spec.toml");
    let text =
        "standard = \"iso5817:D:8\"\nwidth_mm = { nominal = 10.0, minus = 0.5, plus = 0.5 }\n";
    std::fs::write(&file, text).unwrap();
    let d3 = d.join("file");
    ok(&run(
        &[&args[..], &["--spec", s(&file), "--out", s(&d3)]].concat()
    ));
    let csv = std::fs::read_to_string(d3.join("profiles.csv")).unwrap();
    for line in csv.lines().skip(3) {
        let cols: Vec<&str> = line.split(',').collect();
        let width: f32 = cols[4].parse().unwrap();
        let by: f32 = cols[14]
            .strip_prefix("width+")
            .unwrap()
            .trim_end_matches("mm")
            .parse()
            .unwrap();
        assert_eq!(cols[13], "fail", "{line}");
        assert!((by - (9.5 - width)).abs() < 0.01, "{line}");
    }
    let typo = d.join("typo.toml");
    std::fs::write(&typo, "widht_mm = 3\n").unwrap();
    let o = run(&[
        "run",
        "--frames",
        "1",
        "--spec",
        s(&typo),
        "--out",
        s(&d.join("bad")),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("typo.toml") && err.contains("unknown field `widht_mm`"),
        "{err}"
    );
    for (bad, says) in [
        ("iso5817:E:8", "quality level is B, C or D"),
        ("iso5817:C:-1", "positive number of mm"),
        ("iso5817:C:2", "t > 3 mm"),
        ("en1090", "expected iso5817:B|C|D:T, aws-d1.1:T"),
    ] {
        let o = run(&[
            "run",
            "--frames",
            "1",
            "--spec",
            bad,
            "--out",
            s(&d.join("bad")),
        ]);
        assert!(!o.status.success(), "{bad}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--spec") && err.contains(says), "{bad}: {err}");
    }
}

#[test]
fn a_rig_too_weak_for_the_tolerances_is_warned_of() {
    let d = tmp("weak-rig");
    let scene = d.join("weak.toml");
    std::fs::create_dir_all(&d).unwrap();
    // A 4 mm baseline at 175 mm: 0.23 px of disparity per mm of height.
    std::fs::write(&scene, "[rig]\nbaseline_mm = 4.0\n").unwrap();
    let shot = d.join("shot");
    ok(&run(&[
        "synth",
        "--frames",
        "2",
        "--scene",
        s(&scene),
        "--out",
        s(&shot),
    ]));
    let source = format!("frames:{}", s(&shot));
    let o = run(&["run", "--source", &source, "--out", s(&d.join("out"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("px of disparity per mm of height"), "{err}");
    let text = std::fs::read_to_string(d.join("out/summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    let r = summary["px_per_mm_height"].as_f64().unwrap();
    assert!((0.2..0.26).contains(&r), "{r}");
    // The default rig is not warned of.
    let o = run(&["run", "--frames", "2", "--out", s(&d.join("mock"))]);
    ok(&o);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("warning"));
}

/// A headless browser on this machine: its command, or `None` (then `WELDSTEREO_REQUIRE_BROWSER`
/// makes the report test fail rather than skip; CI sets it).
fn browser() -> Option<&'static str> {
    let found = ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| {
            std::process::Command::new(b)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        });
    if found.is_none() {
        assert!(
            std::env::var_os("WELDSTEREO_REQUIRE_BROWSER").is_none(),
            "no chromium to render report.html with"
        );
        eprintln!("skipped: no chromium on PATH (apt-get install chromium)");
    }
    found
}

fn headless(browser: &str, args: &[&str], page: &Path) -> std::process::Output {
    let url = format!("file://{}", page.canonicalize().unwrap().display());
    let o = std::process::Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
        ])
        .args(args)
        .arg(url)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

#[test]
fn report_renders_in_a_headless_browser() {
    let d = tmp("report");
    std::fs::create_dir_all(&d).unwrap();
    // An undersize stretch that the section, 2 mm behind the torch, passes over in frames 4-13.
    let scene = d.join("step.toml");
    let steps =
        "steps = [{ at_mm = -1.2, length_mm = 2.0, width_factor = 0.7, height_factor = 0.6 }]";
    std::fs::write(&scene, format!("[bead]\n{steps}\n")).unwrap();
    let spec = d.join("spec.toml");
    let text =
        "standard = \"iso5817:D:10\"\nwidth_mm = { nominal = 8.0, minus = 1.0, plus = 1.0 }\n";
    std::fs::write(&spec, text).unwrap();
    let source = format!("mock:{}", s(&scene));
    let out = d.join("out");
    let args = [
        "run",
        "--source",
        &source,
        "--frames",
        "12",
        "--spec",
        s(&spec),
    ];
    ok(&run(&[&args[..], &["--out", s(&out)]].concat()));
    let page = out.join("report.html");
    let html = std::fs::read_to_string(&page).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["weld"]["verdict"], "fail", "{summary}");
    assert!(html.contains(">FAIL<") && html.contains("stretch-fail"));
    let Some(b) = browser() else {
        return;
    };
    // The page as the browser built it: every plot, the sections and the frame are there.
    let dom = String::from_utf8(headless(b, &["--dump-dom"], &page).stdout).unwrap();
    for id in [
        "plot-width",
        "plot-height",
        "plot-toe",
        "plot-undercut",
        "snapshot",
        "stats",
    ] {
        assert!(
            dom.contains(&format!("id=\"{id}\"")),
            "{id} missing from the rendered page"
        );
    }
    assert!(
        dom.matches("class=\"section\"").count() >= 2,
        "cross-sections"
    );
    // And as a person sees it: the red verdict, the shaded failing stretch, the tolerance band.
    let shot = d.join("report.png");
    let size = "--window-size=800,1400";
    headless(b, &[size, &format!("--screenshot={}", s(&shot))], &page);
    let img = image::open(&shot).unwrap().to_rgb8();
    let count = |want: [u8; 3], tol: i32| {
        img.pixels()
            .filter(|p| (0..3).all(|k| (i32::from(p[k]) - i32::from(want[k])).abs() <= tol))
            .count()
    };
    let red = count([214, 39, 40], 8);
    assert!(red > 2000, "{red} px of the FAIL badge");
    // The fail colour at 25 % over white, and the pass green at 15 %.
    let stretch = count([245, 201, 201], 10);
    let band = count([223, 241, 223], 10);
    assert!(
        stretch > 5000 && band > 5000,
        "stretch {stretch} px, band {band} px"
    );
}

/// Each profile's verdict and the rules in its flags, from a run's profiles.csv; lock-on's
/// frames, which are not judged, are left out.
fn verdicts(dir: &Path) -> Vec<(String, String)> {
    let csv = std::fs::read_to_string(dir.join("profiles.csv")).unwrap();
    csv.lines()
        .skip(1)
        .filter(|l| !l.ends_with(",locking"))
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[13].to_string(), c[14].to_string())
        })
        .collect()
}

#[test]
fn verdicts_follow_each_presets_limits() {
    let d = tmp("verdicts");
    std::fs::create_dir_all(&d).unwrap();
    // Undercut well under, between and over ISO 5817's limits for t = 6 mm (B 0.3, C 0.5,
    // D 1.0 mm; AWS D1.1 1 mm) — 0.15-0.25 mm from each, the matcher's reach — and a bead
    // whose toes (about 100-106 degrees) fail level C's 110 but pass D's 90.
    let scenes = [
        (
            "u015",
            "seed = 77\n[bead]\nshape = 3.0\nundercut_mm = 0.15\n",
        ),
        (
            "u075",
            "seed = 77\n[bead]\nshape = 3.0\nundercut_mm = 0.75\n",
        ),
        (
            "u140",
            "seed = 77\n[bead]\nshape = 3.0\nundercut_mm = 1.4\n",
        ),
        (
            "steep",
            "seed = 78\n[bead]\nwidth_mm = 6.0\nheight_mm = 3.0\nshape = 5.0\n",
        ),
    ];
    for (name, text) in scenes {
        let file = d.join(format!("{name}.toml"));
        std::fs::write(&file, text).unwrap();
        let args = ["synth", "--frames", "2", "--scene", s(&file), "--out"];
        ok(&run(&[&args[..], &[s(&d.join(name))]].concat()));
    }
    // (scene, spec, extra args, verdict, a rule that must be flagged, one that must not)
    type Case<'a> = (&'a str, &'a str, &'a [&'a str], &'a str, &'a str, &'a str);
    let cases: [Case; 13] = [
        ("u015", "iso5817:B:6", &[], "fail", "505-toe-angle", "5011"),
        ("u015", "iso5817:C:6", &[], "pass", "", "5011"),
        ("u015", "iso5817:D:6", &[], "pass", "", "5011"),
        ("u075", "iso5817:B:6", &[], "fail", "5011-undercut", ""),
        ("u075", "iso5817:C:6", &[], "fail", "5011-undercut", "505"),
        ("u075", "iso5817:D:6", &[], "pass", "", "5011"),
        ("u075", "aws-d1.1:10", &[], "pass", "", "5011"),
        ("u140", "iso5817:D:6", &[], "fail", "5011-undercut", ""),
        ("u140", "aws-d1.1:10", &[], "fail", "5011-undercut", ""),
        // Placed along the weld, AWS allows up to 2 mm for 50 mm in any 300 mm.
        (
            "u140",
            "aws-d1.1:10",
            &["--travel-mm-s", "6"],
            "pass",
            "",
            "5011",
        ),
        ("steep", "iso5817:C:6", &[], "fail", "505-toe-angle", ""),
        ("steep", "iso5817:D:6", &[], "fail", "502-excess", "505"),
        ("steep", "aws-d1.1:10", &[], "pass", "", "505"),
    ];
    for (k, (scene, spec, extra, verdict, has, lacks)) in cases.into_iter().enumerate() {
        let out = d.join(format!("out{k}"));
        let source = format!("frames:{}", s(&d.join(scene)));
        let args = ["run", "--source", &source, "--spec", spec, "--out", s(&out)];
        ok(&run(&[&args[..], extra].concat()));
        for (v, flags) in verdicts(&out) {
            let case = format!("{scene} {spec} {extra:?}: {v} {flags}");
            assert_eq!(v, verdict, "{case}");
            assert!(has.is_empty() || flags.contains(has), "{case}");
            assert!(lacks.is_empty() || !flags.contains(lacks), "{case}");
        }
    }
    // ISO 5817's throat limits need a level: a file without one is refused, naming the field.
    let file = d.join("throat.toml");
    std::fs::write(&file, "throat_nominal_mm = 5.0\n").unwrap();
    let o = run(&["run", "--spec", s(&file), "--out", s(&d.join("bad"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("throat_nominal_mm") && err.contains("throat.toml"),
        "{err}"
    );
}

/// A `frames`-frame lap fillet session (0.2 mm a frame) with one size step (`step`: the
/// scene's `steps` entry), rendered into `d/shot`.
fn fillet_with_step(d: &Path, frames: &str, step: &str) -> PathBuf {
    let scene = d.join("step.toml");
    let text = format!("[bead]\nkind = \"fillet-lap\"\noffset_mm = -2.0\nsteps = [{{ {step} }}]\n");
    std::fs::write(&scene, text).unwrap();
    let shot = d.join("shot");
    let args = [
        "synth",
        "--frames",
        frames,
        "--scene",
        s(&scene),
        "--out",
        s(&shot),
    ];
    ok(&run(&args));
    shot
}

#[test]
fn aws_undersized_fillet_is_allowed_for_a_tenth_of_the_length() {
    let d = tmp("undersized");
    std::fs::create_dir_all(&d).unwrap();
    // A lap fillet (legs about 5.7 / 4.75 mm) whose legs shrink to 80 % over 2 mm: the section
    // is on it from frame 13 (truth) at 0.2 mm a frame.
    let shot = fillet_with_step(
        &d,
        "20",
        "at_mm = 0.6, length_mm = 2.0, width_factor = 0.8, height_factor = 0.8",
    );
    let source = format!("frames:{}", s(&shot));
    let judge = |nominal: f32, frames: &str, k: usize, extra: &[&str]| {
        let spec = d.join(format!("aws{k}.toml"));
        let text = format!("standard = \"aws-d1.1:10\"\nleg_nominal_mm = {nominal}\n");
        std::fs::write(&spec, text).unwrap();
        let out = d.join(format!("out{k}"));
        let args = [
            "run",
            "--source",
            &source,
            "--spec",
            s(&spec),
            "--frames",
            frames,
        ];
        ok(&run(&[
            &args[..],
            extra,
            &["--travel-mm-s", "6", "--out", s(&out)],
        ]
        .concat()));
        let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
        let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
        (verdicts(&out), summary["weld"].clone())
    };
    // Nominal 4.5 mm (2 mm underrun allowed): the shrunk legs (about 3.8 mm) are undersized
    // but within the underrun, so every profile passes; over 20 frames they are more than
    // 10 % of the length and the weld fails.
    let (profiles, weld) = judge(4.5, "20", 0, &[]);
    assert!(profiles.iter().all(|(v, _)| v == "pass"), "{profiles:?}");
    let under = profiles
        .iter()
        .filter(|(_, f)| f.contains("undersized"))
        .count();
    assert!((3..=8).contains(&under), "{profiles:?}");
    assert_eq!(weld["verdict"], "fail", "{weld}");
    assert_eq!(weld["worst"]["rule"], "undersized-length", "{weld}");
    let share = weld["undersized"]["percent"].as_f64().unwrap();
    assert!(share > 10.0, "{weld}");
    let page = std::fs::read_to_string(d.join("out0").join("report.html")).unwrap();
    assert!(
        page.contains("undersized within the underrun"),
        "the report's statistics"
    );
    // The first undersized profile alone, in the weld up to it: under 10 %, the weld passes.
    // Each frame's own measures: the centred median of a session's last frame would take
    // frames after it that the cut session does not have.
    let own = ["--smooth", "1"];
    let (profiles, _) = judge(4.5, "20", 5, &own);
    let first = profiles
        .iter()
        .position(|(_, f)| f.contains("undersized"))
        .unwrap();
    // Two frames more for lock-on's and the survey's.
    let (_, weld) = judge(4.5, &(first + 3).to_string(), 1, &own);
    let share = weld["undersized"]["percent"].as_f64().unwrap();
    assert!(
        share > 0.0 && share <= 10.0 && weld["verdict"] == "pass",
        "{weld}"
    );
    // Nominal 3 mm: nothing undersized. Nominal 9 mm (3 mm allowed): the upper leg (about
    // 4.75 mm) is further under than the underrun, and every profile fails. (At 8 mm the limit
    // is 5 mm, within a single frame's leg error of the truth: frame 10 read 5.16 mm.)
    let (_, weld) = judge(3.0, "20", 2, &[]);
    assert_eq!(weld["verdict"], "pass", "{weld}");
    assert_eq!(weld["undersized"]["percent"].as_f64(), Some(0.0), "{weld}");
    let (profiles, _) = judge(9.0, "20", 3, &[]);
    for (v, flags) in &profiles {
        assert!(
            v == "fail" && flags.contains("undersized-fillet"),
            "{v} {flags}"
        );
    }
    // A position column in timestamps.csv places the profiles (the robot's mm, 0.5 a frame
    // from 100 here), with no travel speed given.
    let stamps: String = (0..20)
        .map(|f| format!("{f},{},{:.1}\n", f * 33333, 100.0 + 0.5 * f as f64))
        .collect();
    let text = format!("frame,timestamp_us,position_mm\n{stamps}");
    std::fs::write(shot.join("timestamps.csv"), text).unwrap();
    let out = d.join("placed");
    let aws0 = d.join("aws0.toml");
    let args = ["run", "--source", &source, "--spec", s(&aws0)];
    ok(&run(&[&args[..], &["--out", s(&out)]].concat()));
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    let worst = &summary["weld"]["worst"];
    let frame = worst["frame"].as_f64().unwrap();
    assert_eq!(
        worst["at_mm"].as_f64(),
        Some(100.0 + 0.5 * frame),
        "{worst}"
    );
    // A bad position is named with its file and line.
    let bad = "frame,timestamp_us,position_mm\n0,0,x\n";
    std::fs::write(shot.join("timestamps.csv"), bad).unwrap();
    let o = run(&[&args[..], &["--out", s(&d.join("bad"))]].concat());
    let err = String::from_utf8_lossy(&o.stderr);
    let named = err.contains("timestamps.csv: line 2: bad position_mm");
    assert!(o.status.code() == Some(2) && named, "{err}");
}

#[test]
fn iso_thin_throat_is_allowed_only_as_a_short_imperfection() {
    let d = tmp("thin-throat");
    std::fs::create_dir_all(&d).unwrap();
    // A lap fillet (throat about 3.65 mm) that is 85 % of its size (3.11 mm, the truth) from
    // 6 mm before the start: every section, stepped back or not, is on the smaller fillet. (With
    // the size's step 2 mm before the start, the section reached across it on the first frames
    // and read throats from 2.64 to 3.70 mm there, with the window's rows as they were too.)
    let shot = fillet_with_step(
        &d,
        "14",
        "at_mm = -6.0, length_mm = 50.0, width_factor = 0.85, height_factor = 0.85",
    );
    // ISO 5817 C, a = 3.45 mm: 5213 allows 0.3 + 0.1 a = 0.645 mm under a, as a short
    // imperfection only.
    let (a, floor) = (3.45, 3.45 - 0.645);
    let spec = d.join("iso.toml");
    let text = format!("standard = \"iso5817:C:10\"\nthroat_nominal_mm = {a}\n");
    std::fs::write(&spec, text).unwrap();
    let source = format!("frames:{}", s(&shot));
    // Each frame's own throat (`--smooth 1`): the rule is under test here. The renderer's own
    // grey levels (200, 250) for the pool and the glare, as the test was first laid out with
    // (docs/pool.md).
    let judge = |out: &str, travel: &[&str]| {
        let out = d.join(out);
        let args = [
            "run",
            "--source",
            &source,
            "--spec",
            s(&spec),
            "--smooth",
            "1",
            "--pool-level",
            "200",
            "--glare",
            "250",
            "--out",
            s(&out),
        ];
        ok(&run(&[&args[..], travel].concat()));
        let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
        let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
        let throats: Vec<f32> = std::fs::read_to_string(out.join("measures.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .filter_map(|l| l.split(',').nth(2).unwrap().parse().ok())
            .collect();
        (verdicts(&out), throats, summary["weld"].clone())
    };
    // Placed (6 mm/s): every thin profile passes on its own and is flagged; the thin share of
    // this 2.2 mm weld is over the 25 % a weld under 100 mm may have, so the weld fails.
    let (profiles, throats, weld) = judge("placed", &["--travel-mm-s", "6"]);
    assert_eq!(profiles.len(), throats.len());
    let mut thin = 0;
    for ((v, flags), t) in profiles.iter().zip(&throats) {
        assert_eq!(v, "pass", "{t} mm: {flags}");
        if (t - a).abs() > 1e-3 {
            assert_eq!(flags.contains("thin-throat"), *t < a, "{t} mm: {flags}");
        }
        thin += usize::from(flags.contains("thin-throat"));
    }
    assert!(thin >= 5, "{profiles:?}");
    assert_eq!(weld["verdict"], "fail", "{weld}");
    assert_eq!(weld["worst"]["rule"], "5213-throat-length", "{weld}");
    let limit = weld["worst"]["limit"].as_f64().unwrap();
    // The weld judged runs from frame 2 (lock-on and the survey took frames 0 and 1) to 13.
    assert!(
        (limit - 0.25 * 11.0 * 0.2).abs() < 1e-3,
        "a quarter of 2.2 mm: {weld}"
    );
    // Unplaced, the allowance cannot be checked: a throat under a fails 5213 itself.
    let (profiles, throats, weld) = judge("unplaced", &[]);
    for ((v, flags), t) in profiles.iter().zip(&throats) {
        if *t < a - 1e-3 {
            assert!(
                v == "fail" && flags.contains("5213-insufficient-throat"),
                "{t}: {flags}"
            );
        }
        assert!(
            *t >= floor,
            "{t} mm is under 5213's floor: the scene is wrong"
        );
    }
    assert_eq!(weld["worst"]["rule"], "5213-insufficient-throat", "{weld}");
}

#[test]
fn a_config_file_gives_the_defaults_and_options_win() {
    let d = tmp("config");
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/sensor.toml");
    let spec_of = |out: &Path| {
        let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
        let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
        summary["spec"].clone()
    };
    // The shipped example judges the mock against its ISO 5817 C spec.
    let base = ["run", "--config", s(&example), "--frames", "1"];
    let out = d.join("example");
    ok(&run(&[&base[..], &["--out", s(&out)]].concat()));
    assert_eq!(spec_of(&out), "iso5817:C:10");
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(
        text.contains("sensor.toml"),
        "summary.json names the config file"
    );
    assert!(verdicts(&out).iter().all(|(v, _)| !v.is_empty()));
    // An option on the command line wins over the file.
    let out = d.join("option");
    ok(&run(&[
        &base[..],
        &["--spec", "iso5817:D:10", "--out", s(&out)],
    ]
    .concat()));
    assert_eq!(spec_of(&out), "iso5817:D:10");
    // A size other than the source's, an unknown key and a bad value are refused, named.
    for (text, says) in [
        (
            "[camera]\nwidth = 800\nheight = 600\n",
            "camera.width x height 800x600",
        ),
        (
            "[camera]\nfps = 30\n[wled]\n",
            "line 3: unknown field `wled`",
        ),
        ("[weld]\nbehind_mm = \"far\"\n", "line 2: invalid type"),
    ] {
        let file = d.join("sensor.toml");
        std::fs::write(&file, text).unwrap();
        let o = run(&[
            "run",
            "--config",
            s(&file),
            "--frames",
            "1",
            "--out",
            s(&d.join("bad")),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("sensor.toml") && err.contains(says),
            "{text:?}: {err}"
        );
    }
}

#[test]
fn the_band_heights_set_the_disparities_searched() {
    let d = tmp("band");
    let searched = |extra: &[&str], name: &str| {
        let out = d.join(name);
        ok(&run(&[
            &["run", "--frames", "2", "--out", s(&out)][..],
            extra,
        ]
        .concat()));
        let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
        let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
        summary["band_disparities"].as_u64().unwrap()
    };
    // The mock at 175 mm: 2.3 px per mm of height, 6 px of margin on each side, in blocks of 16.
    let default = searched(&[], "default");
    assert_eq!(default, 48);
    assert_eq!(searched(&["--band-above", "5"], "above5"), 32);
    let config = d.join("band.toml");
    std::fs::write(&config, "[weld]\nband_above_mm = 5.0\n").unwrap();
    assert_eq!(
        searched(&["--config", s(&config)], "config"),
        32,
        "the file's band"
    );
    assert_eq!(
        searched(&["--config", s(&config), "--band-above", "8"], "option"),
        default,
        "the option wins"
    );
}

#[test]
fn frames_streamed_row_by_row_measure_as_whole_frame_buffers_do() {
    // `--save` matches each frame whole once more for its files: the sensor's own outputs must
    // not change (window frames, and with `--whole` whole frames).
    for (name, extra) in [("window", &[][..]), ("whole", &["--whole"][..])] {
        let (streamed, buffered) = (
            tmp(&format!("stream-{name}")),
            tmp(&format!("buffer-{name}")),
        );
        for (dir, save) in [
            (&streamed, &[][..]),
            (&buffered, &["--save", "disparity"][..]),
        ] {
            let mut args = vec![
                "run",
                "--source",
                "mock:fillet-lap",
                "--frames",
                "4",
                "--out",
                s(dir),
            ];
            args.extend_from_slice(extra);
            args.extend_from_slice(save);
            ok(&run(&args));
        }
        for file in ["profiles.csv", "profiles.jsonl", "measures.csv"] {
            let a = std::fs::read(streamed.join(file)).unwrap();
            let b = std::fs::read(buffered.join(file)).unwrap();
            assert!(a == b, "{name}: {file} differs");
        }
        let summary = std::fs::read_to_string(streamed.join("summary.json")).unwrap();
        assert!(
            summary.contains("\"section_points_dropped\": 0"),
            "{summary}"
        );
    }
}

#[test]
fn run_from_a_sensor_image_gives_runs_own_profiles() {
    let d = tmp("sensor-image");
    let img = d.join("sensor.img");
    let weld = [
        "--spec",
        "iso5817:C:10",
        "--smooth",
        "3",
        "--band-above",
        "7",
        "--pool-level",
        "190",
    ];
    let mut export = vec!["calib", "export", "--mock=fillet-lap", "--out", s(&img)];
    export.extend(weld);
    ok(&run(&export));
    let (own, booted) = (d.join("own"), d.join("booted"));
    let mut args = vec![
        "run",
        "--source",
        "mock:fillet-lap",
        "--frames",
        "8",
        "--out",
        s(&own),
    ];
    args.extend(weld);
    ok(&run(&args));
    ok(&run(&[
        "run",
        "--source",
        "mock:fillet-lap",
        "--frames",
        "8",
        "--sensor",
        s(&img),
        "--out",
        s(&booted),
    ]));
    for file in [
        "profiles.csv",
        "profiles.jsonl",
        "measures.csv",
        "truth.csv",
    ] {
        let (a, b) = (
            std::fs::read(own.join(file)).unwrap(),
            std::fs::read(booted.join(file)).unwrap(),
        );
        assert!(a == b, "{file} differs");
    }
    let summary = |dir: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
    };
    let (a, b) = (summary(&own), summary(&booted));
    assert_eq!(a["spec"], "iso5817:C:10");
    for key in [
        "spec",
        "smooth_frames",
        "verdicts",
        "weld",
        "band_disparities",
        "sensor_memory",
    ] {
        assert!(!a[key].is_null(), "{key}");
        assert_eq!(a[key], b[key], "{key}");
    }
    // The image's weld options are the run's: given too, they are refused.
    let o = run(&[
        "run",
        "--sensor",
        s(&img),
        "--behind",
        "3",
        "--out",
        s(&d.join("x")),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--behind"));
    let o = run(&[
        "run",
        "--sensor",
        s(&d.join("absent.img")),
        "--out",
        s(&d.join("x")),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("absent.img"));
}
