//! Live operation end to end: `run --uart` into a real pseudo-terminal pair with `listen` on
//! the far end, `run --can loopback` classic and FD through a candump log, and `decode` (the
//! decoded rows must equal `profiles.csv`); the threaded pipeline paced at the camera's rate,
//! and a clean stop on Ctrl-C.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_weldstereo"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("weldstereo-link-{}-{name}", std::process::id()));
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

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn summary_link(d: &Path) -> serde_json::Value {
    let v: serde_json::Value = serde_json::from_str(&read(&d.join("summary.json"))).unwrap();
    v["link"].clone()
}

/// A pseudo-terminal pair from socat: writes to `a` come out of `b`.
struct Pty {
    socat: Child,
    a: PathBuf,
    b: PathBuf,
}

impl Pty {
    fn new(d: &Path) -> Option<Self> {
        let (a, b) = (d.join("ptyA"), d.join("ptyB"));
        let socat = Command::new("socat")
            .args([
                &format!("pty,raw,echo=0,link={}", a.display()),
                &format!("pty,raw,echo=0,link={}", b.display()),
            ])
            .stderr(Stdio::null())
            .spawn();
        let socat = match socat {
            Ok(c) => c,
            Err(e) => {
                assert!(
                    std::env::var_os("WELDSTEREO_REQUIRE_SOCAT").is_none(),
                    "socat: {e}"
                );
                eprintln!("skipped: socat not found ({e})");
                return None;
            }
        };
        let start = Instant::now();
        while !(a.exists() && b.exists()) {
            assert!(
                start.elapsed() < Duration::from_secs(5),
                "socat made no ptys"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        Some(Self { socat, a, b })
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        let _ = self.socat.kill();
        let _ = self.socat.wait();
    }
}

/// `run --uart` at `baud` into a pty, `listen` on the other end; returns the run's folder and
/// the rows `listen` wrote.
fn uart_session(name: &str, baud: &str, frames: &str, extra: &[&str]) -> Option<(PathBuf, String)> {
    let d = tmp(name);
    let pty = Pty::new(&d)?;
    let rows = d.join("listened.csv");
    let capture = d.join("line.bin");
    let listener = exe()
        .args(["listen", "--uart", s(&pty.b), "--baud", baud, "--idle", "3"])
        .args([
            "--count",
            frames,
            "--out",
            s(&rows),
            "--capture",
            s(&capture),
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = d.join("run");
    let mut args = vec![
        "run",
        "--source",
        "mock",
        "--frames",
        frames,
        "--out",
        s(&out),
        "--uart",
        s(&pty.a),
        "--baud",
        baud,
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    ok(&o);
    let l = listener.wait_with_output().unwrap();
    ok(&l);
    // The raw capture decodes to the same rows.
    let decoded = run(&["decode", "--uart-capture", s(&capture)]);
    ok(&decoded);
    let listened = read(&rows);
    assert_eq!(String::from_utf8_lossy(&decoded.stdout), listened);
    Some((out, listened))
}

#[test]
fn uart_through_a_pty_gives_back_profiles_csv() {
    let Some((out, listened)) = uart_session("uart", "115200", "8", &[]) else {
        return;
    };
    assert_eq!(listened, read(&out.join("profiles.csv")));
    let link = summary_link(&out);
    assert_eq!(link["messages"], 8);
    assert_eq!(link["verdict_only"], 0, "{link}");
    assert_eq!(link["late"], 0, "{link}");
    let u = link["utilisation"].as_f64().unwrap();
    assert!(u > 0.2 && u <= 1.0, "{link}");
}

#[test]
fn a_slow_uart_degrades_to_verdicts_and_says_so() {
    // 9600 baud carries 32 bytes per frame at 30 fps: less than a profile without points.
    let Some((out, listened)) = uart_session("slow", "9600", "8", &["--spec", "iso5817:C:6"])
    else {
        return;
    };
    let link = summary_link(&out);
    let verdicts = link["verdict_only"].as_u64().unwrap();
    assert_eq!(verdicts, 8, "{link}");
    assert!(link["first_degraded_frame"].is_u64(), "{link}");
    let file = read(&out.join("profiles.csv"));
    let (mut same, mut short) = (0, 0);
    for (got, want) in listened.lines().zip(file.lines()) {
        if got == want {
            same += 1;
            continue;
        }
        // A verdict-only row: frame and verdict agree, the measures are empty.
        let (g, w): (Vec<&str>, Vec<&str>) = (got.split(',').collect(), want.split(',').collect());
        assert_eq!((g[0], g[13]), (w[0], w[13]), "{got}\n{want}");
        assert!(g[4..13].iter().all(|c| c.is_empty()), "{got}");
        short += 1;
    }
    assert_eq!(listened.lines().count(), file.lines().count());
    assert_eq!(short as u64, verdicts);
    assert_eq!(same, 1, "the header");
    assert!(listened.contains(",pass,") || listened.contains(",fail,"));
}

fn can_session(name: &str, fd: bool) -> PathBuf {
    let d = tmp(name);
    let log = d.join("bus.log");
    let mut args = vec![
        "run",
        "--source",
        "mock",
        "--frames",
        "6",
        "--out",
        s(&d),
        "--can",
        "loopback",
        "--candump",
        s(&log),
    ];
    if fd {
        args.push("--can-fd");
    }
    ok(&run(&args));
    let decoded = d.join("decoded.csv");
    ok(&run(&[
        "decode",
        "--candump",
        s(&log),
        "--out",
        s(&decoded),
    ]));
    assert_eq!(read(&decoded), read(&d.join("profiles.csv")));
    d
}

#[test]
fn can_classic_through_a_candump_log_gives_back_profiles_csv() {
    let d = can_session("can", false);
    let log = read(&d.join("bus.log"));
    // Every profile went as ISO-TP: a first frame, flow control, consecutive frames.
    assert!(log.lines().all(|l| l.contains(" loopback ")));
    assert_eq!(log.matches("1A0#12").count(), 6, "a verdict per frame");
    assert_eq!(
        log.matches("6A8#30").count(),
        6,
        "a flow control per profile"
    );
    assert!(!log.contains("##"), "no FD frames on classic CAN");
    assert_eq!(summary_link(&d)["failed_transfers"], 0);
}

#[test]
fn can_fd_through_a_candump_log_gives_back_profiles_csv() {
    let d = can_session("canfd", true);
    let log = read(&d.join("bus.log"));
    let fd: Vec<&str> = log.lines().filter(|l| l.contains("6A0##")).collect();
    assert!(!fd.is_empty());
    // 64-byte frames: 128 hex digits after the flags nibble.
    assert!(fd
        .iter()
        .any(|l| l.split("##").nth(1).unwrap().len() == 1 + 128));
    let classic = log.lines().filter(|l| l.contains("6A0#1")).count();
    assert_eq!(classic, 0, "profiles go in FD frames only");
}

#[test]
fn bad_link_options_give_one_line_errors() {
    let d = tmp("bad");
    let cases: [(&[&str], &str); 6] = [
        (&["--uart", "/nonexistent/tty"], "/nonexistent/tty"),
        (&["--can", "nosuchcan0"], "nosuchcan0"),
        (&["--candump", "x.log"], "--candump needs --can"),
        (
            &["--can", "loopback", "--can-ids", "0x1,0x1,0x2"],
            "--can-ids",
        ),
        (&["--can", "loopback", "--can-ids", "0x1,0x2"], "--can-ids"),
        (&["--uart", "/dev/null", "--baud", "0"], "--baud"),
    ];
    for (extra, needle) in cases {
        let mut args = vec!["run", "--source", "mock", "--frames", "1", "--out", s(&d)];
        args.extend_from_slice(extra);
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{extra:?}");
        assert!(err.contains(needle), "{extra:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{extra:?}: {err}");
    }
    let bad = d.join("bad.log");
    std::fs::write(&bad, "(1.000000) can0 1A0#1200\nnot a record\n").unwrap();
    let o = run(&["decode", "--candump", s(&bad)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("bad.log") && err.contains("line 2"), "{err}");
    let o = run(&["decode", "--uart-capture", s(&d.join("missing.bin"))]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.bin"));
    assert!(!o.status.success());
}

/// A recorded session of `frames` frames at 30 fps.
fn recording(name: &str, frames: &str) -> PathBuf {
    let d = tmp(name);
    ok(&run(&["synth", "--frames", frames, "--out", s(&d)]));
    d
}

#[test]
fn a_paced_recording_runs_through_the_threads_and_reports_latency() {
    let rec = recording("paced-rec", "6");
    let out = tmp("paced");
    ok(&run(&[
        "run",
        "--source",
        &format!("frames:{}", s(&rec)),
        "--out",
        s(&out),
        "--pace",
    ]));
    let v: serde_json::Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    let l = &v["latency"];
    let (frames, dropped) = (
        l["frames"].as_u64().unwrap(),
        l["dropped"].as_u64().unwrap(),
    );
    // Drops depend on this machine's load; every frame is either through or counted.
    assert_eq!(frames + dropped, 6, "{l}");
    let rows = read(&out.join("profiles.csv")).lines().count() as u64 - 1;
    assert_eq!(rows, frames);
    let (p50, p99, max) = (
        l["p50_ms"].as_f64().unwrap(),
        l["p99_ms"].as_f64().unwrap(),
        l["max_ms"].as_f64().unwrap(),
    );
    assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{l}");
    assert_eq!(l["interrupted"], false);
}

#[test]
fn ctrl_c_stops_cleanly_and_keeps_every_output() {
    let out = tmp("sigint");
    let child = exe()
        .args([
            "run",
            "--source",
            "mock",
            "--frames",
            "200",
            "--out",
            s(&out),
            "--pace",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Let it lock on and run a few frames.
    let csv = out.join("profiles.csv");
    let start = Instant::now();
    while read_or_empty(&csv).lines().count() < 3 {
        assert!(start.elapsed() < Duration::from_secs(60), "no profiles");
        std::thread::sleep(Duration::from_millis(10));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    ok(&o);
    let v: serde_json::Value = serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    let frames = v["latency"]["frames"].as_u64().unwrap();
    assert_eq!(v["latency"]["interrupted"], true, "{}", v["latency"]);
    assert!(frames < 200, "stopped early: {frames}");
    let text = read(&csv);
    assert_eq!(
        text.lines().count() as u64 - 1,
        frames,
        "every profile flushed"
    );
    assert!(text.ends_with('\n'));
    assert!(text.lines().skip(1).all(|l| l.split(',').count() == 15));
    assert!(out.join("report.html").exists());
    assert!(String::from_utf8_lossy(&o.stdout).contains("stopped by Ctrl-C"));
}

fn read_or_empty(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}
