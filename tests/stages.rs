//! Each stage of the streaming core against the slow full-frame references in `common`,
//! bit-exact, on random and structured images of odd sizes.

mod common;
use common::*;
use weldstereo_core::aggregate::{Aggregation, Aggregator};
use weldstereo_core::census::{
    match_census_costs, match_costs_by_disparity, AbsDiff, Census, CensusConfig, PixelPlanes,
};
use weldstereo_core::disparity::{Median, Select, Selection, Subpixel};
use weldstereo_core::storage::Carver;
use weldstereo_core::{StereoConfig, StereoMatcher};

const SIZES: [(usize, usize); 3] = [(37, 23), (61, 17), (29, 31)];

fn images() -> Vec<(String, Img, Img)> {
    let mut v = Vec::new();
    for (i, &(w, h)) in SIZES.iter().enumerate() {
        let (l, r) = shifted_pair(w, h, 7 + i as u64);
        v.push((format!("shifted {w}x{h}"), l, r));
        v.push((
            format!("random {w}x{h}"),
            random(w, h, 100 + i as u64),
            random(w, h, 200 + i as u64),
        ));
        for k in 0..4 {
            v.push((
                format!("structured{k} {w}x{h}"),
                structured(w, h, k),
                structured(w, h, (k + 1) % 4),
            ));
        }
    }
    v
}

fn words_for(build: impl Fn(&mut Carver<'_>)) -> usize {
    let mut c = Carver::counting();
    build(&mut c);
    c.used()
}

/// Census words and cost rows from the streaming census stage, full frame.
fn stream_census(
    l: &Img,
    r: &Img,
    cfg: CensusConfig,
    min: u16,
    num: u16,
    ad: AbsDiff,
) -> (Vec<u64>, Vec<u64>, Vec<u8>, Vec<u8>) {
    let w = l.w;
    let words = words_for(|c| {
        Census::new(cfg, w, c).unwrap();
        PixelPlanes::new(&cfg, w, c).unwrap();
    });
    let mut storage = vec![0u64; words];
    let mut carver = Carver::new(&mut storage);
    let mut census = Census::new(cfg, w, &mut carver).unwrap();
    let mut planes = PixelPlanes::new(&cfg, w, &mut carver).unwrap();
    let (mut wl, mut wr) = (vec![0u64; w * l.h], vec![0u64; w * l.h]);
    let mut cost = vec![0u8; w * l.h * usize::from(num)];
    let mut by_d = cost.clone();
    let max_cost = ad.max_cost(cfg.bits()).unwrap();
    let mut take = |y: u32, census: &Census<'_>| {
        let y = y as usize;
        for x in 0..w {
            wl[y * w + x] = census.left.get(x).unwrap();
            wr[y * w + x] = census.right_reversed.get(w - 1 - x).unwrap();
        }
        let n = w * usize::from(num);
        match_census_costs(census, ad, min, num, &mut cost[y * n..(y + 1) * n]);
        planes.fill(census);
        let row = &mut by_d[y * n..(y + 1) * n];
        match_costs_by_disparity(&planes, census.centre_row(), ad, min, num, max_cost, row);
    };
    for y in 0..l.h {
        if let Some(row) = census.push(l.row(y), r.row(y)) {
            take(row, &census);
        }
    }
    while let Some(row) = census.flush() {
        take(row, &census);
    }
    (wl, wr, cost, by_d)
}

#[test]
fn census_and_costs_match_the_full_frame_reference() {
    for (name, l, r) in images() {
        for (cw, ch, sym) in [
            (5, 5, false),
            (7, 7, false),
            (9, 7, false),
            (5, 5, true),
            (9, 7, true),
            (7, 9, true),
            (3, 1, false),
        ] {
            let cfg = CensusConfig::new(cw, ch, sym);
            // 11: remainder loops; 16: whole-block kernels; 33 and 40: the interior pixels'
            // kernel (32 or more disparities, the last block overlapping).
            // Census only, the default intensity term, and one that saturates often.
            let ads = [
                AbsDiff::OFF,
                AbsDiff { shift: 1, cap: 8 },
                AbsDiff { shift: 0, cap: 40 },
            ];
            for ((min, num), ad) in [(2u16, 11u16), (0, 16), (1, 16)]
                .into_iter()
                .zip(ads.into_iter().cycle())
                .chain([((0, 16), ads[2]), ((3, 5), ads[1])])
                .chain([((0, 33), ads[1]), ((4, 40), ads[2]), ((1, 32), ads[0])])
                .filter(|((min, num), _)| usize::from(min + num) <= l.w)
            {
                let (wl, wr, cost, by_d) = stream_census(&l, &r, cfg, min, num, ad);
                let (rl, rr) = (census(&l, cw, ch, sym), census(&r, cw, ch, sym));
                assert_eq!(wl, rl, "{name} left census {cw}x{ch} sym={sym}");
                assert_eq!(wr, rr, "{name} right census {cw}x{ch} sym={sym}");
                let rc = costs(
                    (&rl, &rr),
                    (&l, &r),
                    min.into(),
                    num.into(),
                    cfg.bits(),
                    (ad.shift, ad.cap),
                );
                assert_eq!(
                    cost, rc,
                    "{name} costs {cw}x{ch} sym={sym} num={num} {ad:?}"
                );
                assert_eq!(
                    transpose_rows(&by_d, l.w, num.into()),
                    rc,
                    "{name} costs by disparity {cw}x{ch} sym={sym} num={num} {ad:?}"
                );
            }
        }
    }
}

fn stream_aggregate(
    mode: Aggregation,
    c: &[u8],
    guide: &Img,
    num: usize,
    max_cost: u8,
) -> Vec<u16> {
    let w = guide.w;
    let words = words_for(|k| {
        Aggregator::new(mode, max_cost, w, num, k).unwrap();
    });
    let mut storage = vec![0u64; words];
    let mut carver = Carver::new(&mut storage);
    let mut agg = Aggregator::new(mode, max_cost, w, num, &mut carver).unwrap();
    let n = w * num;
    let mut out = Vec::new();
    let mut row = vec![0u16; n];
    for y in 0..guide.h {
        if agg.push(&c[y * n..(y + 1) * n], guide.row(y), &mut row) {
            out.extend_from_slice(&row);
        }
    }
    while agg.flush(&mut row) {
        out.extend_from_slice(&row);
    }
    out
}

/// Each row of `a` (`inner * outer` long, `inner` fastest) transposed to `outer` fastest.
fn transpose_rows<T: Copy>(a: &[T], inner: usize, outer: usize) -> Vec<T> {
    let n = inner * outer;
    let mut out = Vec::with_capacity(a.len());
    for row in a.chunks_exact(n) {
        for i in 0..inner {
            out.extend((0..outer).map(|o| row[o * inner + i]));
        }
    }
    out
}

#[test]
fn sgm_matches_the_naive_path_recurrence() {
    for (name, l, r) in images() {
        let cfg = CensusConfig::new(9, 7, true);
        let (rl, rr) = (census(&l, 9, 7, true), census(&r, 9, 7, true));
        for num in [13, 16] {
            let c = costs((&rl, &rr), (&l, &r), 1, num, 31, (1, 8));
            // (p1, p2, gamma): 8-bit paths, 16-bit paths (31 + 300 > 255), adaptive and constant P2.
            for (p1, p2, gamma) in [(10u16, 120u16, 4u8), (7, 60, 0), (20, 300, 8), (3, 224, 0)] {
                for from_right in [false, true] {
                    let mode = Aggregation::Sgm {
                        p1,
                        p2,
                        gamma,
                        from_right,
                    };
                    let got = stream_aggregate(mode, &c, &l, num, cfg.bits() as u8 + 8);
                    let penalties = (p1.into(), p2.into(), gamma.into());
                    let want = sgm(&c, &l, num, penalties, from_right);
                    assert_eq!(
                        got, want,
                        "{name} sgm p1={p1} p2={p2} gamma={gamma} num={num} from_right={from_right}"
                    );
                }
            }
        }
    }
}

#[test]
fn local_box_matches_the_naive_box_sum() {
    for (name, l, r) in images() {
        let (rl, rr) = (census(&l, 5, 5, false), census(&r, 5, 5, false));
        let num = 9;
        let c = costs((&rl, &rr), (&l, &r), 0, num, 24, (0, 0));
        // Every box width the stage sums its own way (1 to 15), and one past them.
        let boxes = [
            (1u8, 1u8),
            (3, 5),
            (9, 9),
            (5, 3),
            (7, 1),
            (11, 3),
            (13, 1),
            (15, 3),
            (17, 1),
        ];
        for (bw, bh) in boxes {
            let mode = Aggregation::Local {
                width: bw,
                height: bh,
            };
            // The box stage takes and gives rows by disparity.
            let by_d = transpose_rows(&c, num, l.w);
            let got = transpose_rows(&stream_aggregate(mode, &by_d, &l, num, 24), l.w, num);
            let want = boxsum(&c, l.w, l.h, num, bw.into(), bh.into());
            assert_eq!(got, want, "{name} box {bw}x{bh}");
        }
    }
}

#[test]
fn a_box_wider_than_the_row_still_sums_the_replicated_edges() {
    // Built through `Aggregator::new`, which does not check the box against the width.
    let (w, h, num) = (4usize, 3usize, 2usize);
    let c: Vec<u8> = (0..w * h * num).map(|i| (i * 7 % 11) as u8).collect();
    let guide = Img {
        w,
        h,
        px: vec![0; w * h],
    };
    let mode = Aggregation::Local {
        width: 9,
        height: 1,
    };
    let got = transpose_rows(
        &stream_aggregate(mode, &transpose_rows(&c, num, w), &guide, num, 24),
        w,
        num,
    );
    assert_eq!(got, boxsum(&c, w, h, num, 9, 1));
}

#[test]
fn selection_matches_the_naive_winner_and_consistency_check() {
    let mut rng = Lcg(99);
    // Widths under 16 take selection by disparity's pixel-by-pixel path.
    for &(w, _) in SIZES.iter().chain(&[(9, 1), (15, 1)]) {
        for (min, num) in [(0u16, 16u16), (3, 7), (0, 1), (5, 20), (2, 16), (0, 32)] {
            for (uniq, lr, fit, fill) in [
                (0u8, None, Subpixel::None, true),
                (5, Some(1), Subpixel::Equiangular, false),
                (5, Some(1), Subpixel::Equiangular, true),
                (15, Some(0), Subpixel::Parabolic, true),
                (50, Some(3), Subpixel::Equiangular, true),
                (0, Some(2), Subpixel::None, true),
            ] {
                let sel = Selection {
                    min,
                    num,
                    uniqueness_percent: uniq,
                    lr_max_diff: lr,
                    subpixel: fit,
                    full_range: false,
                    fill_occlusions: fill,
                };
                let words = words_for(|k| {
                    Select::new(sel, w, k).unwrap();
                });
                let mut storage = vec![0u64; words];
                let mut carver = Carver::new(&mut storage);
                let mut stage = Select::new(sel, w, &mut carver).unwrap();
                for trial in 0..20 {
                    // Smooth-ish random costs with ties (small range) and without.
                    let range = if trial % 2 == 0 { 6 } else { 1000 };
                    let s: Vec<u16> = (0..w * usize::from(num))
                        .map(|_| (rng.next() % range) as u16)
                        .collect();
                    let mut got = vec![0u16; w];
                    stage.select(&s, &mut got);
                    // The same row by disparity, as the local box stage gives it.
                    let mut by_d = vec![0u16; w];
                    stage.select_by_disparity(&transpose_rows(&s, num.into(), w), &mut by_d);
                    assert_eq!(
                        by_d, got,
                        "by disparity: w={w} min={min} num={num} trial {trial}"
                    );
                    let kind = match fit {
                        Subpixel::None => 0,
                        Subpixel::Parabolic => 1,
                        Subpixel::Equiangular => 2,
                    };
                    let want = select(
                        &s,
                        w,
                        min.into(),
                        num.into(),
                        uniq.into(),
                        lr.map(|d| (u32::from(d), fill)),
                        kind,
                    );
                    assert_eq!(
                        got, want,
                        "w={w} min={min} num={num} uniq={uniq} lr={lr:?} {fit:?} fill={fill} \
                         trial {trial}"
                    );
                }
            }
        }
    }
}

#[test]
fn median_matches_the_naive_3x3_median() {
    let mut rng = Lcg(5);
    for &(w, h) in &SIZES {
        let d: Vec<u16> = (0..w * h)
            .map(|_| {
                if rng.next().is_multiple_of(4) {
                    INVALID
                } else {
                    (rng.next() % 500) as u16
                }
            })
            .collect();
        let words = words_for(|k| {
            Median::new(w, k).unwrap();
        });
        let mut storage = vec![0u64; words];
        let mut carver = Carver::new(&mut storage);
        let mut m = Median::new(w, &mut carver).unwrap();
        let mut out = Vec::new();
        let mut row = vec![0u16; w];
        for y in 0..h {
            if m.push(&d[y * w..(y + 1) * w], &mut row) {
                out.extend_from_slice(&row);
            }
        }
        while m.flush(&mut row) {
            out.extend_from_slice(&row);
        }
        assert_eq!(out, median(&d, w, h), "{w}x{h}");
    }
}

/// The whole streaming matcher against the references chained over full frames.
fn reference_matcher(cfg: &StereoConfig, l: &Img, r: &Img) -> Vec<u16> {
    let (w, h) = (l.w, l.h);
    let cc = cfg.census;
    let (rl, rr) = (
        census(l, cc.width, cc.height, cc.symmetric),
        census(r, cc.width, cc.height, cc.symmetric),
    );
    let (min, num) = (
        usize::from(cfg.min_disparity),
        usize::from(cfg.num_disparities),
    );
    let ad = cfg.intensity;
    let c = costs((&rl, &rr), (l, r), min, num, cc.bits(), (ad.shift, ad.cap));
    let s = match cfg.aggregation {
        Aggregation::Sgm {
            p1,
            p2,
            gamma,
            from_right,
        } => sgm(&c, l, num, (p1.into(), p2.into(), gamma.into()), from_right),
        Aggregation::Local { width, height } => boxsum(&c, w, h, num, width.into(), height.into()),
    };
    let kind = match cfg.subpixel {
        Subpixel::None => 0,
        Subpixel::Parabolic => 1,
        Subpixel::Equiangular => 2,
    };
    let mut d = Vec::new();
    for y in 0..h {
        let row = &s[y * w * num..(y + 1) * w * num];
        d.extend(select(
            row,
            w,
            min,
            num,
            cfg.uniqueness_percent.into(),
            cfg.lr_max_diff.map(|d| (u32::from(d), cfg.fill_occlusions)),
            kind,
        ));
    }
    if cfg.median {
        median(&d, w, h)
    } else {
        d
    }
}

fn run_matcher(cfg: StereoConfig, l: &Img, r: &Img) -> Vec<u16> {
    let mut storage = vec![0u64; cfg.working_memory_words().unwrap()];
    let mut m = StereoMatcher::new(cfg, &mut storage).unwrap();
    let mut out = vec![INVALID; l.w * l.h];
    let mut row = vec![0u16; l.w];
    let mut next = 0;
    for frame in 0..2 {
        // Two frames through one matcher: the second must not see the first.
        for y in 0..l.h {
            if let Some(oy) = m.push_row(l.row(y), r.row(y), &mut row).unwrap() {
                assert_eq!(oy as usize, next, "rows leave in order");
                assert_eq!(y - oy as usize, cfg.latency_rows(), "documented latency");
                out[next * l.w..(next + 1) * l.w].copy_from_slice(&row);
                next += 1;
            }
        }
        while let Some(oy) = m.finish(&mut row) {
            assert_eq!(oy as usize, next);
            out[next * l.w..(next + 1) * l.w].copy_from_slice(&row);
            next += 1;
        }
        assert_eq!(next, l.h, "frame {frame}: every row comes out once");
        next = 0;
    }
    out
}

#[test]
fn whole_matcher_matches_the_chained_references() {
    for (name, l, r) in images() {
        let mut configs = vec![StereoConfig::new(l.w, 16)];
        let mut cfg = StereoConfig::new(l.w, 12);
        configs.push(cfg);
        cfg.min_disparity = 3;
        cfg.subpixel = Subpixel::Parabolic;
        cfg.median = false;
        configs.push(cfg);
        cfg.aggregation = Aggregation::Local {
            width: 5,
            height: 7,
        };
        cfg.census = CensusConfig::new(7, 7, false);
        cfg.median = true;
        configs.push(cfg);
        cfg.aggregation = Aggregation::Sgm {
            p1: 12,
            p2: 400,
            gamma: 0,
            from_right: true,
        };
        cfg.lr_max_diff = None;
        cfg.uniqueness_percent = 0;
        configs.push(cfg);
        for cfg in configs {
            let got = run_matcher(cfg, &l, &r);
            let want = reference_matcher(&cfg, &l, &r);
            assert_eq!(got, want, "{name}: {cfg:?}");
        }
    }
}

#[test]
fn frames_shorter_than_the_latency_still_come_out_whole() {
    let (l, r) = shifted_pair(40, 2, 3);
    let mut cfg = StereoConfig::new(40, 8);
    cfg.aggregation = Aggregation::Local {
        width: 5,
        height: 9,
    };
    assert!(cfg.latency_rows() > 2);
    assert_eq!(run_matcher(cfg, &l, &r), reference_matcher(&cfg, &l, &r));
}

#[test]
fn full_range_leaves_the_cut_left_edge_invalid_and_nothing_else_changes() {
    let (l, r) = shifted_pair(64, 24, 5);
    let (min, num) = (2u16, 12u16);
    let mut cfg = StereoConfig::new(l.w, num);
    cfg.min_disparity = min;
    // Without the median, whose window would carry the edge's change one column in.
    cfg.median = false;
    let loose = run_matcher(cfg, &l, &r);
    cfg.full_range = true;
    let strict = run_matcher(cfg, &l, &r);
    // Columns below min + num - 1 cannot search every disparity.
    let edge = usize::from(min + num - 1);
    for (i, (a, b)) in loose.iter().zip(&strict).enumerate() {
        if i % l.w < edge {
            assert_eq!(*b, INVALID, "column {}", i % l.w);
        } else {
            assert_eq!(a, b, "pixel {i}");
        }
    }
    // The loose matcher did give values there (so the test could fail).
    assert!((0..l.h).any(|y| loose[y * l.w + edge - 1] != INVALID));
}
