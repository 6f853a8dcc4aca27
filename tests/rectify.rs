//! The streaming rectifier against a full-frame reference: same table, same integer formula.

mod common;

use common::{random, Img};
use weldstereo_core::rectify::{
    RectifyConfig, RemapTable, StereoRectifier, TableShape, COORD_FRAC_BITS,
};
use weldstereo_core::{ConfigError, RowError};

/// A smooth, strongly warping table: rotation, barrel distortion and a shift, in 1/64 px.
fn warp_table(shape: TableShape, angle: f64, k: f64, shift: (f64, f64)) -> Vec<i16> {
    let (cx, cy) = (shape.width as f64 / 2.0, shape.height as f64 / 2.0);
    let mut nodes = Vec::new();
    for row in 0..shape.rows() {
        for col in 0..shape.cols() {
            let (u, v) = ((col * shape.step()) as f64, (row * shape.step()) as f64);
            let (x, y) = (u - cx, v - cy);
            let r2 = (x * x + y * y) / (cx * cx);
            let (xs, ys) = (x * (1.0 + k * r2), y * (1.0 + k * r2));
            let (c, s) = (angle.cos(), angle.sin());
            let src = (
                c * xs - s * ys + cx + shift.0,
                s * xs + c * ys + cy + shift.1,
            );
            nodes.push(((src.0 - u) * 64.0).round() as i16);
            nodes.push(((src.1 - v) * 64.0).round() as i16);
        }
    }
    nodes
}

/// The rectified image and validity of `raw` through `table`, computed from the whole frame.
fn reference(raw: &Img, table: &RemapTable<'_>) -> (Vec<u8>, Vec<u8>) {
    let shape = table.shape();
    let one = 1i64 << COORD_FRAC_BITS;
    let (lx, ly) = ((raw.w as i64 - 1) * one, (raw.h as i64 - 1) * one);
    let (mut px, mut valid) = (Vec::new(), Vec::new());
    for v in 0..shape.height {
        for u in 0..shape.width {
            let (x, y) = table.source(u, v).unwrap();
            let (x, y) = (i64::from(x), i64::from(y));
            valid.push(u8::from((0..=lx).contains(&x) && (0..=ly).contains(&y)));
            let (x, y) = (x.clamp(0, lx), y.clamp(0, ly));
            let x0 = (x / one).min(raw.w as i64 - 2);
            let y0 = (y / one).min(raw.h as i64 - 2);
            let (fx, fy) = (x - x0 * one, y - y0 * one);
            let p = |dx: i64, dy: i64| i64::from(raw.at(x0 + dx, y0 + dy));
            let top = p(0, 0) * (one - fx) + p(1, 0) * fx;
            let bottom = p(0, 1) * (one - fx) + p(1, 1) * fx;
            px.push(((top * (one - fy) + bottom * fy + one * one / 2) / (one * one)) as u8);
        }
    }
    (px, valid)
}

struct Streamed {
    left: Vec<u8>,
    right: Vec<u8>,
    left_valid: Vec<u8>,
    right_valid: Vec<u8>,
    rows: Vec<u32>,
}

fn stream(rect: &mut StereoRectifier<'_>, left: &Img, right: &Img, rows: usize) -> Streamed {
    let mut s = Streamed {
        left: Vec::new(),
        right: Vec::new(),
        left_valid: Vec::new(),
        right_valid: Vec::new(),
        rows: Vec::new(),
    };
    let mut take = |r: weldstereo_core::rectify::RectifiedRow<'_>| {
        s.rows.push(r.y);
        s.left.extend_from_slice(r.left);
        s.right.extend_from_slice(r.right);
        s.left_valid.extend_from_slice(r.left_valid);
        s.right_valid.extend_from_slice(r.right_valid);
    };
    for y in 0..rows {
        rect.push_row(left.row(y), right.row(y), &mut take).unwrap();
    }
    rect.finish(&mut take);
    s
}

#[test]
fn streaming_matches_full_frame_reference() {
    let (left, right) = (random(67, 43, 1), random(67, 43, 2));
    for (step_log2, w, h) in [(2, 61, 39), (3, 67, 43), (4, 70, 50)] {
        let shape = TableShape {
            width: w,
            height: h,
            step_log2,
        };
        let nodes_l = warp_table(shape, 0.12, -0.1, (6.5, 4.25));
        let nodes_r = warp_table(shape, -0.08, 0.1, (-3.0, -1.0));
        let tl = RemapTable::new(shape, &nodes_l).unwrap();
        let tr = RemapTable::new(shape, &nodes_r).unwrap();
        let cfg = RectifyConfig {
            raw_width: 67,
            raw_height: 43,
            max_ring_rows: 43,
        };
        let mut storage = vec![0u64; cfg.working_memory_words(&tl, &tr).unwrap()];
        let mut rect = StereoRectifier::new(cfg, tl, tr, &mut storage).unwrap();
        let (ring_l, ring_r) = rect.ring_rows();
        assert!(ring_l < 43 && ring_r < 43, "rings {ring_l} {ring_r}");
        // Two frames through the same rectifier: the second must not see the first.
        for _ in 0..2 {
            let s = stream(&mut rect, &left, &right, 43);
            assert_eq!(s.rows, (0..h as u32).collect::<Vec<_>>());
            let (ref_l, valid_l) = reference(&left, &tl);
            let (ref_r, valid_r) = reference(&right, &tr);
            assert_eq!(s.left, ref_l, "left pixels, step 2^{step_log2}");
            assert_eq!(s.right, ref_r, "right pixels, step 2^{step_log2}");
            assert_eq!(s.left_valid, valid_l);
            assert_eq!(s.right_valid, valid_r);
            let invalid = valid_l.iter().filter(|v| **v == 0).count();
            assert!(invalid > 0 && invalid < w * h / 2, "{invalid} invalid");
        }
    }
}

#[test]
fn short_frame_marks_missing_rows_invalid() {
    let raw = random(40, 30, 3);
    let shape = TableShape {
        width: 40,
        height: 30,
        step_log2: 3,
    };
    let nodes = warp_table(shape, 0.05, 0.0, (0.0, 0.0));
    let table = RemapTable::new(shape, &nodes).unwrap();
    let cfg = RectifyConfig {
        raw_width: 40,
        raw_height: 30,
        max_ring_rows: 30,
    };
    let mut storage = vec![0u64; cfg.working_memory_words(&table, &table).unwrap()];
    let mut rect = StereoRectifier::new(cfg, table, table, &mut storage).unwrap();
    let s = stream(&mut rect, &raw, &raw, 15);
    assert_eq!(s.rows.len(), 30, "every rectified row still comes out");
    let last_rows = &s.left_valid[25 * 40..];
    assert!(
        last_rows.iter().all(|v| *v == 0),
        "rows past the data are invalid"
    );
    let (_, full_valid) = reference(&raw, &table);
    assert_eq!(&s.left_valid[..5 * 40], &full_valid[..5 * 40]);
}

#[test]
fn construction_and_row_errors() {
    let shape = TableShape {
        width: 40,
        height: 30,
        step_log2: 3,
    };
    let nodes = warp_table(shape, 0.3, 0.0, (0.0, 0.0));
    assert_eq!(
        RemapTable::new(shape, &nodes[..10]).unwrap_err(),
        ConfigError::TableLength {
            expected: nodes.len(),
            got: 10
        }
    );
    let bad_step = TableShape {
        step_log2: 7,
        ..shape
    };
    assert!(matches!(
        RemapTable::new(bad_step, &nodes),
        Err(ConfigError::TableStep { step_log2: 7 })
    ));
    let tiny = TableShape { width: 1, ..shape };
    assert!(matches!(
        RemapTable::new(tiny, &[]),
        Err(ConfigError::ImageTooSmall { .. })
    ));
    let table = RemapTable::new(shape, &nodes).unwrap();
    let other = TableShape { width: 48, ..shape };
    let other_nodes = vec![0; other.entries()];
    let other = RemapTable::new(other, &other_nodes).unwrap();
    let cfg = RectifyConfig {
        raw_width: 40,
        raw_height: 30,
        max_ring_rows: 4,
    };
    assert!(matches!(
        cfg.ring_rows(&table, &table),
        Err(ConfigError::RingTooDeep { max: 4, .. })
    ));
    assert_eq!(
        cfg.ring_rows(&table, &other),
        Err(ConfigError::TableMismatch)
    );
    let cfg = RectifyConfig {
        max_ring_rows: 30,
        ..cfg
    };
    let words = cfg.working_memory_words(&table, &table).unwrap();
    let mut small = vec![0u64; words - 1];
    assert!(matches!(
        StereoRectifier::new(cfg, table, table, &mut small),
        Err(ConfigError::StorageTooSmall { .. })
    ));
    let mut storage = vec![0u64; words];
    let mut rect = StereoRectifier::new(cfg, table, table, &mut storage).unwrap();
    let row = [0u8; 40];
    assert_eq!(
        rect.push_row(&row[..39], &row, |_| {}),
        Err(RowError::Length {
            which: "left",
            expected: 40,
            got: 39
        })
    );
    for _ in 0..30 {
        rect.push_row(&row, &row, |_| {}).unwrap();
    }
    assert_eq!(
        rect.push_row(&row, &row, |_| {}),
        Err(RowError::FrameFull { rows: 30 })
    );
}

#[test]
fn glare_gives_invalid_not_matches() {
    use weldstereo_core::disparity::INVALID;
    use weldstereo_core::{StereoConfig, StereoMatcher};
    let (w, h) = (64, 24);
    let tex = random(w + 8, h, 9);
    let mut left = Vec::new();
    let mut right = Vec::new();
    for y in 0..h {
        let row = tex.row(y);
        let mut l = row[..w].to_vec();
        let mut r = row[6..6 + w].to_vec();
        if (8..16).contains(&y) {
            // A saturated blob, seen by both cameras (6 px apart).
            l[30..40].fill(255);
            r[24..34].fill(255);
        }
        left.push(l);
        right.push(r);
    }
    let run = |glare: Option<u8>| {
        let mut cfg = StereoConfig::new(w, 16);
        cfg.validity = true;
        cfg.glare = glare;
        let mut storage = vec![0u64; cfg.working_memory_words().unwrap()];
        let mut m = StereoMatcher::new(cfg, &mut storage).unwrap();
        let mut out = vec![0u16; w];
        let mut disp = Vec::new();
        for y in 0..h {
            if m.push_row(&left[y], &right[y], &mut out).unwrap().is_some() {
                disp.extend_from_slice(&out);
            }
        }
        while m.finish(&mut out).is_some() {
            disp.extend_from_slice(&out);
        }
        disp
    };
    let masked = run(Some(250));
    for y in 8..16 {
        for x in 30..40 {
            assert_eq!(masked[y * w + x], INVALID, "glare pixel ({x}, {y})");
        }
    }
    // Textured pixels well away from the blob still match (6 px = 96/16).
    assert!(
        masked[2 * w + 50].abs_diff(96) <= 2,
        "{}",
        masked[2 * w + 50]
    );
    let plain = run(None);
    assert!((8..16).any(|y| (30..40).any(|x| plain[y * w + x] != INVALID)));
}
