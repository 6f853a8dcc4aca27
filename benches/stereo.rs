//! Criterion benches: each stage of the streaming core over one whole frame, and the whole
//! matcher, on Middlebury motorcycle (741x500, 80 disparities) from `../shared/data`, or on a
//! random-dot pair of the same size when the data is absent.
//!
//! The rectifier is benched on OpenCV's sample rig (`calib/opencv_chessboard`). The weld
//! pipeline (rectify, band match, pool, section, measures) is benched per 640x480 frame on the
//! synthetic weld camera's default scene, matching the row window and the whole frame.
//!
//! `cargo bench --bench stereo`; `benches/compare_opencv.sh` puts the whole matcher beside OpenCV.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use std::path::Path;
use weldstereo_core::aggregate::{Aggregation, Aggregator};
use weldstereo_core::census::{match_costs, Census, RowPixels, Words};
use weldstereo_core::disparity::{Median, Select, Selection};
use weldstereo_core::storage::Carver;
use weldstereo_core::StereoConfig;
use weldstereo_host::calib::{Calibration, LoadOptions, DEFAULT_GRID_LOG2};
use weldstereo_host::frame::FrameMatcher;
use weldstereo_host::image_io::{self, Grey};
use weldstereo_host::rectify::FrameRectifier;

const NUM: u16 = 80;

fn pair() -> (Grey, Grey) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/stereo/motorcycle");
    match (
        image_io::read_grey(&dir.join("left.png")),
        image_io::read_grey(&dir.join("right.png")),
    ) {
        (Ok(l), Ok(r)) => (l, r),
        _ => {
            eprintln!(
                "no motorcycle scene at {}; benchmarking a random-dot pair",
                dir.display()
            );
            let s = weldstereo_host::rds::generate(741, 500, 20, 30, 1);
            (s.left, s.right)
        }
    }
}

fn storage(build: impl Fn(&mut Carver<'_>)) -> Vec<u64> {
    let mut c = Carver::counting();
    build(&mut c);
    vec![0u64; c.used()]
}

struct Frame {
    w: usize,
    h: usize,
    left: Grey,
    right: Grey,
    census_l: Vec<Vec<u32>>,
    census_r: Vec<Vec<u32>>,
    right_reversed: Vec<Vec<u8>>,
    costs: Vec<u8>,
    /// `costs` laid out by disparity, as the local box stage takes them.
    costs_by_disparity: Vec<u8>,
    sums: Vec<u16>,
    /// `sums` laid out by disparity, as the local box stage gives them.
    sums_by_disparity: Vec<u16>,
    disp: Vec<u16>,
}

/// Rows of `w * n` entries laid out by pixel (`x * n + d`) turned to by disparity (`d * w + x`).
fn by_disparity<T: Copy>(rows: &[T], w: usize, n: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(rows.len());
    for row in rows.chunks_exact(w * n) {
        for d in 0..n {
            out.extend((0..w).map(|x| row[x * n + d]));
        }
    }
    out
}

/// Every stage's input, computed once through the real stages.
fn frame() -> Frame {
    let (left, right) = pair();
    let (w, h, n) = (left.width, left.height, usize::from(NUM));
    let cfg = StereoConfig::new(w, NUM);
    let cc = cfg.census;
    let mut st = storage(|c| {
        Census::new(cc, w, c).unwrap();
    });
    let mut census = Census::new(cc, w, &mut Carver::new(&mut st)).unwrap();
    let (mut census_l, mut census_r) = (Vec::new(), Vec::new());
    let mut keep = |c: &Census<'_>| {
        if let (Words::Narrow(l), Words::Narrow(r)) = (&c.left, &c.right_reversed) {
            census_l.push(l.to_vec());
            census_r.push(r.to_vec());
        }
    };
    for y in 0..h {
        if census.push(left.row(y), right.row(y)).is_some() {
            keep(&census);
        }
    }
    while census.flush().is_some() {
        keep(&census);
    }
    let right_reversed: Vec<Vec<u8>> = (0..h)
        .map(|y| right.row(y).iter().rev().copied().collect())
        .collect();
    let max = cfg.intensity.max_cost(cc.bits()).unwrap();
    let mut costs = vec![0u8; w * h * n];
    for (y, row) in costs.chunks_exact_mut(w * n).enumerate() {
        let px = RowPixels {
            left: left.row(y),
            right_reversed: &right_reversed[y],
            ad: cfg.intensity,
        };
        match_costs(&census_l[y], &census_r[y], px, 0, NUM, max, row);
    }
    let mut st = storage(|c| {
        Aggregator::new(cfg.aggregation, max, w, n, c).unwrap();
    });
    let mut agg = Aggregator::new(cfg.aggregation, max, w, n, &mut Carver::new(&mut st)).unwrap();
    let mut sums = vec![0u16; w * h * n];
    for (y, (c, s)) in costs
        .chunks_exact(w * n)
        .zip(sums.chunks_exact_mut(w * n))
        .enumerate()
    {
        agg.push(c, left.row(y), s);
    }
    let sel = selection(&cfg);
    let mut st = storage(|c| {
        Select::new(sel, w, c).unwrap();
    });
    let mut select = Select::new(sel, w, &mut Carver::new(&mut st)).unwrap();
    let mut disp = vec![0u16; w * h];
    for (s, d) in sums.chunks_exact(w * n).zip(disp.chunks_exact_mut(w)) {
        select.select(s, d);
    }
    Frame {
        w,
        h,
        left,
        right,
        census_l,
        census_r,
        right_reversed,
        costs_by_disparity: by_disparity(&costs, w, n),
        costs,
        sums_by_disparity: by_disparity(&sums, w, n),
        sums,
        disp,
    }
}

fn selection(cfg: &StereoConfig) -> Selection {
    Selection {
        min: cfg.min_disparity,
        num: cfg.num_disparities,
        uniqueness_percent: cfg.uniqueness_percent,
        lr_max_diff: cfg.lr_max_diff,
        subpixel: cfg.subpixel,
        full_range: cfg.full_range,
        fill_occlusions: cfg.fill_occlusions,
    }
}

fn stages(c: &mut Criterion) {
    let f = frame();
    let (w, h, n) = (f.w, f.h, usize::from(NUM));
    let cfg = StereoConfig::new(w, NUM);
    let mut g = c.benchmark_group(format!("stage {w}x{h}x{NUM} frame"));
    g.sample_size(10);

    let cc = cfg.census;
    let mut st = storage(|k| {
        Census::new(cc, w, k).unwrap();
    });
    g.bench_function(format!("census {}x{}", cc.width, cc.height), |b| {
        let mut census = Census::new(cc, w, &mut Carver::new(&mut st)).unwrap();
        b.iter(|| {
            for y in 0..h {
                black_box(census.push(f.left.row(y), f.right.row(y)));
            }
            while census.flush().is_some() {}
        })
    });

    let max = cfg.intensity.max_cost(cc.bits()).unwrap();
    let mut row = vec![0u8; w * n];
    g.bench_function("costs (hamming + intensity)", |b| {
        b.iter(|| {
            for y in 0..h {
                let px = RowPixels {
                    left: f.left.row(y),
                    right_reversed: &f.right_reversed[y],
                    ad: cfg.intensity,
                };
                match_costs(&f.census_l[y], &f.census_r[y], px, 0, NUM, max, &mut row);
                black_box(&row);
            }
        })
    });

    let mut sums = vec![0u16; w * n];
    for (name, mode, costs) in [
        ("sgm 5 paths", cfg.aggregation, &f.costs),
        (
            "sgm 4 causal paths",
            Aggregation::Sgm {
                p1: 10,
                p2: 120,
                gamma: 4,
                from_right: false,
            },
            &f.costs,
        ),
        (
            "local 9x9",
            Aggregation::Local {
                width: 9,
                height: 9,
            },
            &f.costs_by_disparity,
        ),
    ] {
        let mut st = storage(|k| {
            Aggregator::new(mode, max, w, n, k).unwrap();
        });
        g.bench_function(name, |b| {
            let mut agg = Aggregator::new(mode, max, w, n, &mut Carver::new(&mut st)).unwrap();
            b.iter(|| {
                for (y, c) in costs.chunks_exact(w * n).enumerate() {
                    black_box(agg.push(c, f.left.row(y), &mut sums));
                }
                while agg.flush(&mut sums) {}
                agg.reset();
            })
        });
    }

    let sel = selection(&cfg);
    let mut st = storage(|k| {
        Select::new(sel, w, k).unwrap();
    });
    let mut disp = vec![0u16; w];
    g.bench_function("select (winner, uniqueness, subpixel, left-right)", |b| {
        let mut select = Select::new(sel, w, &mut Carver::new(&mut st)).unwrap();
        b.iter(|| {
            for s in f.sums.chunks_exact(w * n) {
                select.select(s, &mut disp);
                black_box(&disp);
            }
        })
    });

    g.bench_function("select by disparity (the local box's layout)", |b| {
        let mut select = Select::new(sel, w, &mut Carver::new(&mut st)).unwrap();
        b.iter(|| {
            for s in f.sums_by_disparity.chunks_exact(w * n) {
                select.select_by_disparity(s, &mut disp);
                black_box(&disp);
            }
        })
    });

    let mut st = storage(|k| {
        Median::new(w, k).unwrap();
    });
    g.bench_function("median 3x3", |b| {
        let mut median = Median::new(w, &mut Carver::new(&mut st)).unwrap();
        b.iter(|| {
            for d in f.disp.chunks_exact(w) {
                black_box(median.push(d, &mut disp));
            }
            while median.flush(&mut disp) {}
            median.reset();
        })
    });
    g.finish();

    let mut g = c.benchmark_group(format!("matcher {w}x{h}x{NUM} frame"));
    g.sample_size(10);
    for (name, mcfg) in [("sgm", cfg), ("local", StereoConfig::local(w, NUM))] {
        let mut m = FrameMatcher::new(mcfg).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| black_box(m.run(&f.left, &f.right).unwrap()))
        });
    }
    g.finish();
}

/// The streaming rectifier on OpenCV's sample rig (640x480, real calibration and raw frames),
/// alone and feeding the matcher, beside the matcher on the already rectified pair.
fn rectify(c: &mut Criterion) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/calib/opencv_chessboard");
    let Ok(cal) = Calibration::load(&[dir.join("stereo.yml")], LoadOptions::default()) else {
        eprintln!(
            "no calibration at {}; rectifier benches skipped",
            dir.display()
        );
        return;
    };
    let (Ok(left), Ok(right)) = (
        image_io::read_grey(&dir.join("left01.jpg")),
        image_io::read_grey(&dir.join("right01.jpg")),
    ) else {
        return;
    };
    let mut rect = FrameRectifier::new(&cal, DEFAULT_GRID_LOG2, 128).unwrap();
    let rectified = rect.rectify(&left, &right).unwrap();
    let mut g = c.benchmark_group("rectify 640x480 pair");
    g.sample_size(20);
    g.bench_function("rectifier", |b| {
        b.iter(|| {
            rect.run(&left, &right, |row| {
                black_box(row.left);
            })
            .unwrap()
        })
    });
    let mut cfg = StereoConfig::new(640, 64);
    let mut plain = FrameMatcher::new(cfg).unwrap();
    g.bench_function("matcher on rectified pair (64 disparities)", |b| {
        b.iter(|| black_box(plain.run(&rectified.left, &rectified.right).unwrap()))
    });
    cfg.validity = true;
    let mut masked = FrameMatcher::new(cfg).unwrap();
    g.bench_function("rectifier into matcher (64 disparities)", |b| {
        b.iter(|| black_box(masked.run_raw(&mut rect, &left, &right).unwrap()))
    });
    g.finish();
}

fn weld(c: &mut Criterion) {
    use weldstereo_core::sensor::Stamp;
    use weldstereo_host::synth::{render, scene::Scene, world::World, Rig};
    use weldstereo_host::weld::{feed, ProfileSettings, SensorParts};
    let scene = Scene::preset("bead-on-plate").unwrap();
    let dir = std::env::temp_dir().join(format!("weldstereo-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rig = Rig::new(&scene, &dir).unwrap();
    let frame = |f: u64| {
        let time = f as f64 / scene.fps;
        let world = World::new(&scene, scene.travel_mm_s * time);
        (
            render::render(&scene, &world, &rig.left, time, f, 0),
            render::render(&scene, &world, &rig.right, time, f, 1),
        )
    };
    let ((l0, r0), (l1, r1)) = (frame(0), frame(1));
    let mut g = c.benchmark_group("weld sensor 640x480 frame");
    g.sample_size(20);
    for whole in [false, true] {
        // A window of one frame: each frame's report comes out with it, to be checked here.
        let settings = ProfileSettings {
            tracking: !whole,
            smooth_frames: 1,
            ..ProfileSettings::default()
        };
        let mut parts = SensorParts::new(&rig.calib, &settings).unwrap();
        let mut sensor = parts.sensor().unwrap();
        // Lock-on on the first frame, the survey on the next: then the frames it tracks.
        feed(&mut sensor, &l0, &r0, Stamp::default()).unwrap();
        let first = feed(&mut sensor, &l1, &r1, Stamp::default())
            .unwrap()
            .unwrap();
        assert!(
            first.outcome.measures.is_some(),
            "{:?}",
            first.outcome.flags
        );
        let name = if whole { "whole frame" } else { "row window" };
        g.bench_function(name, |b| {
            b.iter(|| {
                black_box(
                    feed(&mut sensor, &l1, &r1, Stamp::default())
                        .unwrap()
                        .map(|r| r.frame),
                )
            })
        });
    }
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, stages, rectify, weld);
criterion_main!(benches);
