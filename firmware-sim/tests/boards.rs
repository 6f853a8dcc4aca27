//! Each shipped board's verdict, latency and RAM for the default 640x480 weld session, from the
//! weld firmware's counts on the board's own ISA (firmware-sim/counts/, which CI re-measures
//! under QEMU): deterministic, so a slower core or a heavier configuration fails here.

use weldstereo_sim::board::{Board, SHIPPED};
use weldstereo_sim::counts::{self, Session};
use weldstereo_sim::model::{simulate, sweep_fps, Report, Setup, Split};

/// (board, the counts it plays, verdict at 30 fps, freeze-line-to-sent bound in ms, the
/// highest rate it keeps up with): the counts are deterministic (QEMU), so are these.
#[rustfmt::skip]
const EXPECTED: [(&str, &str, &str, f64, Option<f64>); 5] = [
    ("cortex-m7-600", "thumbv7em-none-eabihf", "FAIL", 95.0, Some(10.8)),
    ("cortex-m4f-180", "thumbv7em-none-eabihf", "FAIL", 900.0, Some(2.1)),
    ("a53-dual-1200", "aarch64-unknown-none", "PASS", 20.0, Some(53.6)),
    ("riscv-mcu-160", "riscv32imac-unknown-none-elf", "FAIL", 28_000.0, Some(0.6)),
    ("fpga-pipeline", "aarch64-unknown-none", "PASS", 14.0, Some(90.1)),
];

fn play(name: &str, s: &Setup) -> (Board, Session, Report) {
    let b = Board::load(name).unwrap();
    let c = counts::shipped(&b.counts).unwrap();
    let r = simulate(&b, &c, s).unwrap();
    (b, c, r)
}

#[test]
fn every_shipped_board_plays_its_own_isas_counts_as_expected() {
    assert_eq!(SHIPPED.len(), EXPECTED.len());
    let s = Setup::default();
    for (name, isa, verdict, latency_ms, fps) in EXPECTED {
        let (b, c, r) = play(name, &s);
        assert_eq!(b.counts, isa, "{name}");
        assert_eq!(r.verdict, verdict, "{name}: {:?}", r.reasons);
        assert!(
            r.freeze_to_sent_ms <= latency_ms,
            "{name}: {} ms",
            r.freeze_to_sent_ms
        );
        assert!(
            r.freeze_to_sent_ms >= 0.9 * latency_ms,
            "{name}: {} ms",
            r.freeze_to_sent_ms
        );
        assert_eq!(sweep_fps(&b, &c, &s), fps, "{name}");
        // The steady state plays the session's window frames.
        let kinds: Vec<&str> = r.frames.iter().map(|f| f.kind.as_str()).collect();
        assert_eq!(kinds, ["window"], "{name}");
        assert_eq!(
            r.frames[0].instructions,
            c.last("window").unwrap().instructions
        );
        // The same input gives the same figures.
        let again = simulate(&b, &c, &s).unwrap();
        assert_eq!(again.freeze_to_sent_ms, r.freeze_to_sent_ms);
    }
}

#[test]
fn a_window_frame_costs_its_rows_and_its_end_at_the_boards_clock() {
    // One core, 1 fps: nothing waits, so the window frame's work is its instructions.
    let s = Setup {
        fps: 1.0,
        ..Setup::default()
    };
    let (b, c, r) = play("cortex-m7-600", &s);
    let w = c.last("window").unwrap();
    assert_eq!(w.instructions, w.rows + w.finish + w.encode);
    assert_eq!(w.rows, w.row_counts.iter().sum::<u64>());
    let ms = w.instructions as f64 * b.cycles_per_instruction / (b.clock_mhz * 1e3);
    assert!(
        (r.frames[0].busy_ms - ms).abs() < 1e-9,
        "{} {ms}",
        r.frames[0].busy_ms
    );
    // Lock-on is its locking and survey frames.
    let lock: u64 = c
        .frames
        .iter()
        .filter(|f| f.kind == "locking" || f.kind == "survey")
        .map(|f| f.instructions)
        .sum();
    assert!((r.lock_on_ms - lock as f64 * 0.8 / 600e3).abs() < 1e-9);
}

#[test]
fn the_fpga_keeps_up_at_its_pixel_clock_and_drops_past_it() {
    let (_, _, r) = play("fpga-pipeline", &Setup::default());
    assert_eq!(r.dropped_rows, 0);
    let fast = Setup {
        fps: 200.0,
        line_buffer: 2,
        ..Setup::default()
    };
    let (_, _, r) = play("fpga-pipeline", &fast);
    assert_eq!(r.verdict, "FAIL");
    assert!(r.dropped_rows > 0);
}

#[test]
fn ram_is_the_weld_sensors_arena_tables_and_line_buffer() {
    let s = Setup::default();
    let (_, c, m4) = play("cortex-m4f-180", &s);
    let line = (s.line_buffer * 2 * c.raw.0) as u64;
    assert_eq!(c.arena, 365_168);
    assert_eq!(m4.ram_needed, c.arena + c.tables + line);
    assert!(m4.ram_needed > m4.ram_board);
    assert!(m4.reasons.iter().any(|r| r.contains("RAM")));
    let (_, _, m7) = play("cortex-m7-600", &s);
    assert!(m7.ram_needed < m7.ram_board);
    // Two cores where core 1 measures while core 0 matches the next frame: a second arena.
    let (_, _, a53) = play("a53-dual-1200", &s);
    assert_eq!(a53.ram_needed, 2 * c.arena + c.tables + line);
}

#[test]
fn a_user_board_file_is_read_and_bad_ones_are_named() {
    let dir = std::env::temp_dir().join(format!("weldstereo-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("mine.toml");
    let text = SHIPPED[0]
        .1
        .replace("cortex-m7-600", "mine")
        .replace("600.0", "1200.0");
    std::fs::write(&good, text).unwrap();
    let b = Board::load(good.to_str().unwrap()).unwrap();
    let c = counts::shipped(&b.counts).unwrap();
    let fast = simulate(&b, &c, &Setup::default()).unwrap();
    let (_, _, slow) = play("cortex-m7-600", &Setup::default());
    assert!((fast.frames[0].busy_ms * 2.0 - slow.frames[0].busy_ms).abs() < 1e-9);
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, SHIPPED[0].1.replace("cores = 1", "cores = 0")).unwrap();
    let e = Board::load(bad.to_str().unwrap()).unwrap_err();
    assert!(e.contains("bad.toml") && e.contains("cores"), "{e}");
    std::fs::write(
        &bad,
        SHIPPED[0]
            .1
            .replace("counts = \"thumbv7em-none-eabihf\"", ""),
    )
    .unwrap();
    let e = Board::load(bad.to_str().unwrap()).unwrap_err();
    assert!(e.contains("bad.toml") && e.contains("counts"), "{e}");
    std::fs::write(&bad, "name = 3").unwrap();
    assert!(Board::load(bad.to_str().unwrap())
        .unwrap_err()
        .contains("bad.toml"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn golden_vectors_match_the_matcher() {
    let dir = std::env::temp_dir().join(format!("weldstereo-vectors-{}", std::process::id()));
    weldstereo_sim::vectors::write(&dir).unwrap();
    let read = |n: &str| std::fs::read_to_string(dir.join(n)).unwrap();
    let disparity = read("disparity.txt");
    assert_eq!(disparity.lines().count(), 48);
    // The texture's right view is shifted by 3 + 4 (y / 16) px: the vectors hold it.
    let row20: Vec<u16> = disparity
        .lines()
        .nth(20)
        .unwrap()
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    let near = row20
        .iter()
        .filter(|d| (**d as i32 - 7 * 16).abs() <= 4)
        .count();
    assert!(near > 70, "{near} of 96 near 7 px");
    let costs = read("costs.txt");
    let first: Vec<u8> = costs
        .lines()
        .nth(20)
        .unwrap()
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(first.len(), 96 * 16);
    // At a pixel away from the edges the true disparity has the lowest cost.
    let px = &first[48 * 16..49 * 16];
    let best = px.iter().enumerate().min_by_key(|(_, c)| **c).unwrap().0;
    assert_eq!(best, 7, "{px:?}");
    assert_eq!(read("census_left.txt").lines().count(), 48);
    assert!(read("profile.txt").contains("width_mm"));
}

#[test]
fn a_can_link_is_timed_by_its_frames() {
    let (_, c, uart) = play("fpga-pipeline", &Setup::default());
    let can = Setup {
        can_bitrate: Some(500_000),
        ..Setup::default()
    };
    let (_, _, r) = play("fpga-pipeline", &can);
    // The window frame's UART frame holds its message (COBS and CRC around it); on CAN that
    // message goes as ISO-TP frames, a flow control and the verdict, ~131 bits each.
    let sent = c.last("window").unwrap().sent;
    assert!(sent > 400, "{sent}");
    assert!((uart.link_utilisation - sent as f64 * 10.0 / 921_600.0 * 30.0).abs() < 1e-9);
    let message = (0..sent)
        .rev()
        .find(|p| p + 6 + (p + 4).div_ceil(254) <= sent)
        .unwrap();
    let frames = weldstereo_core::wire::isotp::Link::Classic.frames_for(message) + 2;
    let want = frames as f64 * (111.0 + 0.2 * 98.0) / 500_000.0 * 30.0;
    assert!(
        (r.link_utilisation - want).abs() < 1e-9,
        "{}",
        r.link_utilisation
    );
    assert!(r.link_utilisation > uart.link_utilisation);
    assert!(r.freeze_to_sent_ms > uart.freeze_to_sent_ms);
}

/// `weldstereo-sim` with the shipped sensor file (README's example, the defaults' values), and
/// with a file that changes them: the same report as the equivalent options; a file whose
/// camera is not the counts' is an error (weld-on-qemu.sh checks `--sensor` against the image
/// it measured, and another image against it).
#[test]
fn a_config_file_is_the_options_it_stands_for() {
    let exe = env!("CARGO_BIN_EXE_weldstereo-sim");
    let run = |args: &[&str]| std::process::Command::new(exe).args(args).output().unwrap();
    let sim = |args: &[&str]| {
        let o = run(args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/sensor.toml");
    let board = ["--board", "fpga-pipeline", "--json"];
    assert_eq!(
        sim(&[&["--config", example][..], &board].concat()),
        sim(&board)
    );
    let dir = std::env::temp_dir().join(format!("ws-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("sensor.toml");
    let text = "[camera]\nfps = 15\nv_blank_rows = 20\n[link]\ncan = \"can0\"\n";
    std::fs::write(&file, text).unwrap();
    let options = ["--fps", "15", "--v-blank", "20", "--can-bitrate", "500000"];
    let from_file = sim(&[&["--config", file.to_str().unwrap()][..], &board].concat());
    assert_eq!(from_file, sim(&[&options[..], &board].concat()));
    assert_ne!(from_file, sim(&board));
    // An option given wins over the file.
    let fps = sim(&[
        &["--config", file.to_str().unwrap(), "--fps", "5"][..],
        &board,
    ]
    .concat());
    assert_eq!(
        fps,
        sim(&[&["--fps", "5"][..], &options[2..], &board].concat())
    );
    // The counts were measured at 640x480: another camera size is refused, by name.
    std::fs::write(&file, "[camera]\nwidth = 320\nheight = 240\n").unwrap();
    let o = run(&[&["--config", file.to_str().unwrap()][..], &board].concat());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("camera width 320") && err.contains("640x480"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The splits move stages between the cores through a FIFO that never holds more than its
/// rows and holds core 0 back when full; the costs split (the default) is the most even.
#[test]
fn the_split_moves_stages_between_the_cores_through_a_bounded_fifo() {
    let with = |split| Setup {
        split,
        ..Setup::default()
    };
    let (_, c, measure) = play("a53-dual-1200", &with(Split::Measure));
    let (_, _, rectify) = play("a53-dual-1200", &with(Split::Rectify));
    let (_, _, costs) = play("a53-dual-1200", &Setup::default());
    let total = |u: &[f64]| u.iter().sum::<f64>();
    for r in [&rectify, &costs] {
        assert!((total(&measure.utilisation) - total(&r.utilisation)).abs() < 1e-9);
        assert!(r.fifo_high_water <= Setup::default().fifo_rows);
    }
    // A FIFO shorter than core 1's lag fills, and holds core 0 back at its bound.
    for split in [Split::Rectify, Split::Costs] {
        let short = Setup {
            fifo_rows: 4,
            ..with(split)
        };
        let (_, _, r) = play("a53-dual-1200", &short);
        assert_eq!(r.fifo_high_water, 4, "{split:?}");
    }
    // Core 0 rectifies (and computes the costs): the profile's shares of the rows.
    let st = c.stages_for("window").unwrap();
    assert!(st.rectify > 0 && st.matcher() > st.rectify && st.costs > 0 && st.paths > 0);
    assert!(
        rectify.utilisation[0] < 0.5 * rectify.utilisation[1],
        "{:?}",
        rectify.utilisation
    );
    let busiest = |r: &Report| r.utilisation.iter().copied().fold(0.0, f64::max);
    assert!(busiest(&costs) < busiest(&rectify) && busiest(&costs) < busiest(&measure));
    let b = Board::load("a53-dual-1200").unwrap();
    let rate = |split| sweep_fps(&b, &c, &with(split)).unwrap();
    assert!(
        rate(Split::Costs) > rate(Split::Rectify) && rate(Split::Rectify) > rate(Split::Measure)
    );
    // A rate both cores keep up with: the FIFO stays within its bound and nothing is dropped.
    let slow = Setup {
        fps: 2.0,
        ..with(Split::Rectify)
    };
    let (_, _, r) = play("a53-dual-1200", &slow);
    assert_eq!((r.verdict, r.dropped_rows), ("PASS", 0), "{:?}", r.reasons);
    assert!(r.fifo_high_water <= slow.fifo_rows);
}

/// The shipped counts files parse, name their image and hold every frame kind the session had.
#[test]
fn the_shipped_counts_are_one_session_on_each_isa() {
    let sessions: Vec<Session> = counts::SHIPPED
        .iter()
        .map(|(n, _)| counts::shipped(n).unwrap())
        .collect();
    for s in &sessions {
        assert_eq!(s.image, sessions[0].image);
        assert_eq!(s.frames.len(), sessions[0].frames.len());
        for kind in ["locking", "survey", "whole", "window"] {
            let f = s.last(kind).unwrap();
            assert_eq!(f.row_counts.len(), s.raw.1, "{kind}");
        }
        assert!(s.stages_for("window").is_some() && s.stages_for("whole").is_some());
    }
    // Fewer instructions with NEON than with the DSP words, and fewest of all without either.
    let window = |i: usize| sessions[i].last("window").unwrap().instructions;
    assert!(window(1) < window(0) && window(0) < window(2));
}

/// A two-core split shares each frame kind's rows by that kind's own profile: the whole frame's
/// core 1 takes its rows' share past rectification in the whole frame's profile, plus the end.
#[test]
fn each_frame_kind_is_split_by_its_own_profile() {
    let s = Setup {
        fps: 1.0,
        split: Split::Rectify,
        ..Setup::default()
    };
    let (b, c, r) = play("a53-dual-1200", &s);
    let whole = c.last("whole").unwrap();
    let (own, window) = (
        c.stages_for("whole").unwrap(),
        c.stages_for("window").unwrap(),
    );
    assert_ne!(own, window);
    let past = |rectify: u64| {
        let rows = whole.rows as f64;
        rows * (1.0 - rectify as f64 / rows) + (whole.finish + whole.encode) as f64
    };
    let ms = |n: f64| n * b.cycles_per_instruction / (b.clock_mhz * 1e3);
    assert!(
        (r.whole_frame_ms - ms(past(own.rectify))).abs() < 1e-6,
        "{} against {}",
        r.whole_frame_ms,
        ms(past(own.rectify))
    );
}
