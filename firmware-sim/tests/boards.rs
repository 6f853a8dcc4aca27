//! Each shipped board's verdict, latency and RAM for the default 640x480 weld configuration,
//! from the board files' calibration: deterministic, so a slower core (whose QEMU counts CI
//! checks against the board files) or a heavier configuration fails here.

use weldstereo_sim::board::{Board, SHIPPED};
use weldstereo_sim::model::{simulate, sweep, Setup, Sweep};

/// (board, verdict, freeze-line-to-sent bound in ms, highest fps bound).
const EXPECTED: [(&str, &str, f64, Option<f64>); 5] = [
    ("cortex-m7-600", "FAIL", 680.0, Some(1.0)),
    ("cortex-m4f-180", "FAIL", 3_340.0, None),
    ("a53-dual-1200", "FAIL", 585.0, Some(1.0)),
    ("riscv-mcu-160", "FAIL", 5_930.0, None),
    ("fpga-pipeline", "PASS", 12.0, Some(128.0)),
];

#[test]
fn every_shipped_board_loads_and_is_expected() {
    assert_eq!(SHIPPED.len(), EXPECTED.len());
    let s = Setup::default();
    for (name, verdict, latency_ms, fps) in EXPECTED {
        let b = Board::load(name).unwrap();
        let r = simulate(&b, &s).unwrap();
        assert_eq!(r.verdict, verdict, "{name}: {:?}", r.reasons);
        assert!(
            r.freeze_to_sent_us / 1e3 <= latency_ms,
            "{name}: {} us",
            r.freeze_to_sent_us
        );
        assert_eq!(sweep(&b, &s, Sweep::Fps), fps, "{name}");
        // The same input gives the same figures.
        let again = simulate(&b, &s).unwrap();
        assert_eq!(again.freeze_to_sent_us, r.freeze_to_sent_us);
    }
}

#[test]
fn the_fpga_holds_the_default_at_its_pixel_clock_and_fails_past_it() {
    let b = Board::load("fpga-pipeline").unwrap();
    let r = simulate(&b, &Setup::default()).unwrap();
    assert_eq!(r.dropped_rows, 0);
    assert!(
        r.utilisation.iter().all(|u| *u < 0.1),
        "{:?}",
        r.utilisation
    );
    let fast = Setup {
        fps: 200.0,
        line_buffer: 2,
        ..Setup::default()
    };
    let r = simulate(&b, &fast).unwrap();
    assert_eq!(r.verdict, "FAIL");
    assert!(r.dropped_rows > 0);
}

#[test]
fn ram_is_the_matchers_exact_memory_plus_the_buffers() {
    let s = Setup::default();
    let m4 = simulate(&Board::load("cortex-m4f-180").unwrap(), &s).unwrap();
    assert!(m4.ram_needed > m4.ram_board);
    assert!(m4.reasons.iter().any(|r| r.contains("RAM")));
    let small = Setup {
        width: 160,
        disparities: 16,
        rows: 20,
        line_buffer: 20,
        ..s
    };
    let r = simulate(&Board::load("cortex-m4f-180").unwrap(), &small).unwrap();
    assert!(r.ram_needed < r.ram_board);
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
    let fast = simulate(&b, &Setup::default()).unwrap();
    let slow = simulate(&Board::load("cortex-m7-600").unwrap(), &Setup::default()).unwrap();
    assert!(fast.matcher_cycles_per_row == slow.matcher_cycles_per_row);
    assert!(fast.freeze_to_sent_us < slow.freeze_to_sent_us);
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, SHIPPED[0].1.replace("cores = 1", "cores = 0")).unwrap();
    let e = Board::load(bad.to_str().unwrap()).unwrap_err();
    assert!(e.contains("bad.toml") && e.contains("cores"), "{e}");
    std::fs::write(&bad, "name = 3").unwrap();
    assert!(Board::load(bad.to_str().unwrap())
        .unwrap_err()
        .contains("bad.toml"));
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
    let b = Board::load("fpga-pipeline").unwrap();
    let uart = simulate(&b, &Setup::default()).unwrap();
    let can = Setup {
        can_bitrate: Some(500_000),
        ..Setup::default()
    };
    let r = simulate(&b, &can).unwrap();
    // 492 bytes: 71 ISO-TP frames, a flow control and the verdict, ~131 bits each at 500 kbit/s.
    let want = 73.0 * (111.0 + 0.2 * 98.0) / 500_000.0 * 30.0;
    assert!(
        (r.link_utilisation - want).abs() < 1e-9,
        "{}",
        r.link_utilisation
    );
    assert!(r.link_utilisation > uart.link_utilisation);
    assert!(r.freeze_to_sent_us > uart.freeze_to_sent_us);
}

/// `weldstereo-sim` with the shipped sensor file (README's example, the defaults' values), and
/// with a file that changes them: the same report as the equivalent options.
#[test]
fn a_config_file_is_the_options_it_stands_for() {
    let exe = env!("CARGO_BIN_EXE_weldstereo-sim");
    let sim = |args: &[&str]| {
        let o = std::process::Command::new(exe).args(args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/sensor.toml");
    let board = ["--board", "cortex-m7-600", "--json"];
    assert_eq!(
        sim(&[&["--config", example][..], &board].concat()),
        sim(&board)
    );
    let file = std::env::temp_dir().join(format!("ws-sim-{}.toml", std::process::id()));
    let text = "[camera]\nwidth = 320\nheight = 240\nfps = 15\nv_blank_rows = 20\n\
                [matcher]\ndisparities = 32\n[link]\ncan = \"can0\"\n";
    std::fs::write(&file, text).unwrap();
    let options = [
        "--width",
        "320",
        "--height",
        "240",
        "--fps",
        "15",
        "--v-blank",
        "20",
        "--disparities",
        "32",
        "--can-bitrate",
        "500000",
    ];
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
        sim(&[&options[..4], &["--fps", "5"], &options[6..], &board].concat())
    );
    std::fs::remove_file(&file).unwrap();
}

/// The rectify split moves rectification to core 0 and the matching to core 1, through a FIFO
/// that never holds more than its rows and holds core 0 back when full.
#[test]
fn the_split_moves_stages_between_the_cores_through_a_bounded_fifo() {
    use weldstereo_sim::model::Split;
    let b = Board::load("a53-dual-1200").unwrap();
    let measure = simulate(&b, &Setup::default()).unwrap();
    let s = Setup {
        split: Split::Rectify,
        ..Setup::default()
    };
    let rectify = simulate(&b, &s).unwrap();
    let total = |u: &[f64]| u.iter().sum::<f64>();
    assert!((total(&measure.utilisation) - total(&rectify.utilisation)).abs() < 1e-9);
    assert!(rectify.utilisation[0] < 0.5, "{:?}", rectify.utilisation);
    assert!(rectify.utilisation[1] > 10.0, "{:?}", rectify.utilisation);
    // Core 1 cannot keep up: the FIFO fills to its bound, and the held-back core 0 drops more
    // of the sensor's rows than it did matching them itself.
    assert_eq!(rectify.fifo_high_water, s.fifo_rows);
    assert!(rectify.dropped_rows > measure.dropped_rows);
    // A load both cores keep up with: the FIFO stays within its bound and nothing is dropped.
    let light = Setup {
        width: 64,
        height: 48,
        rows: 16,
        disparities: 16,
        fps: 1.0,
        split: Split::Rectify,
        fifo_rows: 4,
        ..Setup::default()
    };
    let r = simulate(&b, &light).unwrap();
    assert_eq!((r.verdict, r.dropped_rows), ("PASS", 0), "{:?}", r.reasons);
    assert!(r.fifo_high_water <= 4);
}
