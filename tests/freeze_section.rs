//! The core's section stage on an exact scene: a camera looking straight down at a plate 200 mm
//! away with a parabolic bead trailing a bright pool, its disparities solved by ray casting.

use weldstereo_core::geometry::{Plane, Reprojection};
use weldstereo_core::profile::section::{
    ring_rows, Disparities, FrameDisparities, FrameSection, Outcome, Pinhole, RowStore, Scene,
    SectionConfig, SectionPoint, SectionStorage, STRAIGHT,
};
use weldstereo_core::profile::{PlatePlane, PoolTracker, Travel};

const W: usize = 640;
const H: usize = 480;
const F: f32 = 2000.0;
const BASELINE: f32 = 40.0;
const PLATE_Z: f32 = 200.0;
/// Bead half-width and height, mm.
const HALF: f32 = 3.0;
const TOP: f32 = 1.2;
/// The pool's rows and columns.
const POOL_ROWS: (usize, usize) = (100, 200);
const POOL_COLUMNS: (usize, usize) = (300, 340);
/// Where the band starts, px: the store's values are 1/16 px above it.
const BAND: f32 = 380.0;

fn bead_height(x: f32) -> f32 {
    (TOP * (1.0 - (x / HALF) * (x / HALF))).max(0.0)
}

/// Whether row `v` shows the bead: behind the pool, below it or (mirrored) above it.
fn on_bead(v: usize, above: bool) -> bool {
    if above {
        v < H - 1 - POOL_ROWS.1
    } else {
        v > POOL_ROWS.1
    }
}

/// The true disparity at `(u, v)`, quantised to 1/16 px over the band as the matcher gives it.
fn disparity16(u: usize, v: usize, above: bool) -> u16 {
    let x_ray = (u as f32 - W as f32 / 2.0) / F;
    let mut z = PLATE_Z;
    if on_bead(v, above) {
        for _ in 0..40 {
            z = PLATE_Z - bead_height(x_ray * z);
        }
    }
    ((F * BASELINE / z - BAND) * 16.0).round() as u16
}

fn pool_row(v: usize, above: bool) -> bool {
    let v = if above { H - 1 - v } else { v };
    (POOL_ROWS.0..=POOL_ROWS.1).contains(&v)
}

fn left_row(v: usize, above: bool) -> Vec<u8> {
    (0..W)
        .map(|u| {
            let bright = pool_row(v, above) && (POOL_COLUMNS.0..=POOL_COLUMNS.1).contains(&u);
            if bright {
                250
            } else {
                90
            }
        })
        .collect()
}

fn scene() -> Scene {
    let (cx, cy) = (W as f32 / 2.0, H as f32 / 2.0);
    let q = [
        [1.0, 0.0, 0.0, -f64::from(cx)],
        [0.0, 1.0, 0.0, -f64::from(cy)],
        [0.0, 0.0, 0.0, f64::from(F)],
        [0.0, 0.0, 1.0 / f64::from(BASELINE), 0.0],
    ];
    Scene {
        reproject: Reprojection::new(q).unwrap(),
        plate: PlatePlane {
            normal: [0.0, 0.0, -1.0],
            offset: -PLATE_Z,
        },
        camera: Pinhole { f: F, cx, cy },
        size: (W, H),
        lap: false,
        cfg: SectionConfig::default(),
    }
}

struct Buffers {
    points: Vec<SectionPoint>,
    heights: Vec<f32>,
    counts: Vec<u16>,
}

impl Buffers {
    fn new() -> Self {
        Self {
            points: vec![SectionPoint::default(); 1 << 15],
            heights: vec![0.0; 4096],
            counts: vec![0; 4096],
        }
    }

    fn storage(&mut self) -> SectionStorage<'_> {
        SectionStorage {
            points: &mut self.points,
            heights: &mut self.heights,
            counts: &mut self.counts,
        }
    }
}

/// The whole frame's disparities, true px, as the band matcher's host path converts them.
fn frame(above: bool) -> Vec<f32> {
    let shift = Plane {
        a: 0.0,
        b: 0.0,
        c: BAND,
    };
    (0..H)
        .flat_map(|v| (0..W).map(move |u| (u, v)))
        .map(|(u, v)| f32::from(disparity16(u, v, above)) / 16.0 + shift.at(u as f32, v as f32))
        .collect()
}

/// A weld direction 11.5 degrees off the true one, which a whole frame measures anew: a
/// section cut across it measures the bead 2 % too wide. (The rings of a streamed whole frame
/// are laid out for the true one, [`STRAIGHT`].)
const SLANTED: (f32, f32) = (0.2, 0.979_795_9);

/// Track the pool over the whole frame (finding the bead's side) and cut the section.
fn whole_frame(above: bool, buffers: &mut Buffers) -> Outcome {
    whole_frame_of(above, &|v| left_row(v, above), buffers)
}

/// [`whole_frame`] of the left rows `left` gives.
fn whole_frame_of(above: bool, left: &dyn Fn(usize) -> Vec<u8>, buffers: &mut Buffers) -> Outcome {
    let scene = scene();
    let values = frame(above);
    let disp = FrameDisparities::new(&values, W);
    let mut tracker = PoolTracker::default();
    for v in 0..H {
        scene.track_row(&mut tracker, (&left(v), 0..W), v, Some(&disp));
    }
    let mut direction = SLANTED;
    scene.finish(
        tracker.finish(),
        &disp,
        0..W,
        None,
        &mut direction,
        &mut buffers.storage(),
    )
}

#[test]
fn a_bead_behind_the_pool_measures_true_either_way_round() {
    for above in [false, true] {
        let mut buffers = Buffers::new();
        let out = whole_frame(above, &mut buffers);
        let pool = out.pool.expect("pool");
        let travel = if above {
            Travel::BeadAbove
        } else {
            Travel::BeadBelow
        };
        assert_eq!(pool.travel, travel, "{out:?}");
        // The pool spans 100 rows and 41 columns at 0.1 mm per pixel.
        let (length, width) = out.pool_mm.unwrap();
        assert!(
            (length - 10.0).abs() < 0.01 && (width - 4.1).abs() < 0.01,
            "{out:?}"
        );
        // 2 mm behind the freeze line is 20 rows behind it.
        let freeze = i64::from(pool.freeze_row());
        let behind = (i64::from(out.profile_row.unwrap()) - freeze).abs();
        assert!((20..=21).contains(&behind), "{out:?}");
        let m = out.measures.expect("measures");
        assert!((m.width - 2.0 * HALF).abs() < 0.15, "{m:?}");
        assert!((m.height - TOP).abs() < 0.03, "{m:?}");
        assert!(m.undercut.0 < 0.02 && m.undercut.1 < 0.02, "{m:?}");
        assert!(out.center_offset_mm.unwrap().abs() < 0.05, "{out:?}");
        assert_eq!((out.flags, out.dropped), (Default::default(), 0));
        assert!(out.valid_fraction > 0.99, "{out:?}");
    }
}

#[test]
fn a_store_of_the_section_rows_cuts_the_same_section_as_the_whole_frame() {
    let mut buffers = Buffers::new();
    let whole = whole_frame(false, &mut buffers);
    let pool = whole.pool.unwrap();
    let rows = whole.section_rows.clone().unwrap();
    let freeze = pool.freeze_row() as usize;
    // The freeze point's rows, the profile row and the section's rows.
    let span = rows.start.min(freeze + 1)..rows.end.max(freeze + 16);
    let streamed = |span: std::ops::Range<usize>, buffers: &mut Buffers| {
        let mut storage = vec![0u16; span.len() * W];
        let shift = Plane {
            a: 0.0,
            b: 0.0,
            c: BAND,
        };
        let mut section = FrameSection::new(scene(), RowStore::new(&mut storage, W, shift));
        assert_eq!(section.start(span.clone()), span);
        for v in 0..H {
            section.push_left(v, &left_row(v, false));
            let row: Vec<u16> = (0..W).map(|u| disparity16(u, v, false)).collect();
            section.push_disparity(v, &row).unwrap();
        }
        let mut direction = (0.0, 1.0);
        section.finish(
            0..W,
            Some(pool.travel),
            &mut direction,
            &mut buffers.storage(),
        )
    };
    let kept = streamed(span.clone(), &mut buffers);
    assert_eq!(kept, whole);
    assert!(span.len() < H / 4, "{span:?}");
    // A store that missed the profile row sees none of its points.
    let profile = whole.profile_row.unwrap() as usize;
    let short = streamed(profile + 1..span.end, &mut buffers);
    assert_eq!(short.valid_fraction, 0.0);
    assert!(whole.valid_fraction > 0.99);
}

#[test]
fn a_row_out_of_order_is_refused_and_nothing_is_lost() {
    let mut storage = vec![0u16; 3 * 4];
    let shift = Plane {
        a: 0.0,
        b: 0.0,
        c: 0.0,
    };
    let mut store = RowStore::new(&mut storage, 4, shift);
    assert_eq!(store.start(5..8), 5..8);
    assert_eq!(store.push_row(6, &[16; 4]), Err(6));
    store.push_row(5, &[32; 4]).unwrap();
    assert_eq!(store.push_row(7, &[16; 4]), Err(7));
    assert_eq!(store.at(3, 5), 2.0);
    assert!(store.at(0, 6).is_nan());
    // A short row reads as unmatched past its end.
    store.push_row(6, &[48; 2]).unwrap();
    assert_eq!(store.at(1, 6), 3.0);
    assert!(store.at(2, 6).is_nan());
}

#[test]
fn a_section_with_more_points_than_its_storage_says_how_many_it_dropped() {
    let mut buffers = Buffers::new();
    let whole = whole_frame(false, &mut buffers);
    let n: usize = 500;
    buffers.points.truncate(n);
    let small = whole_frame(false, &mut buffers);
    assert_eq!(whole.dropped, 0);
    assert!(small.dropped > 0, "{small:?}");
}

/// The whole frame streamed through a [`FrameSection`] that finds the bead's side, the
/// disparity rows `lag` rows behind the left rows (the matcher's latency), left rows waiting in
/// `slots` rows.
fn streamed_whole(
    above: bool,
    lag: usize,
    slots: usize,
    buffers: &mut Buffers,
) -> Result<Outcome, usize> {
    streamed_in(above, &|v| left_row(v, above), (lag, slots, H), buffers)
}

/// [`streamed_whole`] of the left rows `left` gives, with the disparity rows kept in `kept`
/// rows of store.
fn streamed_in(
    above: bool,
    left: &dyn Fn(usize) -> Vec<u8>,
    (lag, slots, kept): (usize, usize, usize),
    buffers: &mut Buffers,
) -> Result<Outcome, usize> {
    let mut storage = vec![0u16; kept * W];
    let mut waiting = vec![0u8; slots * W];
    let shift = Plane {
        a: 0.0,
        b: 0.0,
        c: BAND,
    };
    let store = RowStore::new(&mut storage, W, shift);
    let mut section =
        FrameSection::finding_side(scene(), store, &mut waiting, scene().ring_reach(STRAIGHT));
    section.start(0..H);
    let disparity_row =
        |v: usize| -> Vec<u16> { (0..W).map(|u| disparity16(u, v, above)).collect() };
    for v in 0..H + lag {
        if v < H {
            section.push_left(v, &left(v));
        }
        if let Some(d) = v.checked_sub(lag) {
            section.push_disparity(d, &disparity_row(d))?;
        }
    }
    let mut direction = SLANTED;
    Ok(section.finish(0..W, None, &mut direction, &mut buffers.storage()))
}

#[test]
fn a_whole_frame_streamed_finds_the_bead_side_and_cuts_the_same_section() {
    for above in [false, true] {
        let mut buffers = Buffers::new();
        let whole = whole_frame(above, &mut buffers);
        let streamed = streamed_whole(above, 3, 4, &mut buffers).unwrap();
        assert_eq!(streamed, whole);
    }
    // A left row that no longer waits when its disparity row comes is refused, not guessed.
    let mut buffers = Buffers::new();
    assert_eq!(streamed_whole(false, 5, 4, &mut buffers), Err(0));
}

#[test]
fn a_whole_frame_in_two_rings_of_rows_cuts_the_same_section() {
    for above in [false, true] {
        let mut buffers = Buffers::new();
        let whole = whole_frame(above, &mut buffers);
        let left = |v| left_row(v, above);
        // Two rings as the scene sizes them, which hold the section 20 rows behind the freeze
        // line and the weld's direction 60 rows behind (10 px per mm).
        let rows = ring_rows(scene().ring_reach(STRAIGHT));
        assert!((100..130).contains(&rows), "{rows}");
        let ringed = streamed_in(above, &left, (3, 4, 2 * rows), &mut buffers).unwrap();
        assert_eq!(ringed, whole, "bead above: {above}");
        // Rings too short for the direction's rows measure across the old direction.
        let short = streamed_in(above, &left, (3, 4, 96), &mut buffers).unwrap();
        let (short, whole) = (short.measures.unwrap(), whole.measures.unwrap());
        assert!(short.width > whole.width * 1.015, "{short:?} {whole:?}");
        // Rings too short for the section's rows lose it rather than read the wrong rows.
        let shorter = streamed_in(above, &left, (3, 4, 48), &mut buffers).unwrap();
        assert_eq!(shorter.measures, None);
    }
}

#[test]
fn a_trailing_edge_that_moves_on_lets_the_ring_go() {
    // A bright patch on the bead's centre line 90 rows past the pool, a sixteenth of its size:
    // the tracker's pool is the bright region adjoining the bead, so it ends there, after the
    // trailing ring was held, and the section is cut behind the patch.
    let patch = |rows: std::ops::Range<usize>| {
        move |v: usize| {
            let mut row = left_row(v, false);
            if rows.contains(&v) {
                row[310..330].fill(250);
            }
            row
        }
    };
    let moved = patch(290..305);
    let mut buffers = Buffers::new();
    let whole = whole_frame_of(false, &moved, &mut buffers);
    assert_eq!(whole.pool.map(|p| p.centre_rows.1), Some(304));
    let rows = ring_rows(scene().ring_reach(STRAIGHT));
    let ringed = streamed_in(false, &moved, (3, 4, 2 * rows), &mut buffers).unwrap();
    assert_eq!(ringed, whole);
    assert!(whole.measures.is_some());
    // A spark (three rows) there is a glint, not the pool: the freeze line stays put.
    let spark = patch(290..293);
    let whole = whole_frame_of(false, &spark, &mut buffers);
    assert_eq!(
        whole.pool.map(|p| p.centre_rows.1),
        Some(POOL_ROWS.1 as u32)
    );
    let ringed = streamed_in(false, &spark, (3, 4, 2 * rows), &mut buffers).unwrap();
    assert_eq!(ringed, whole);
}

#[test]
fn settings_out_of_range_give_flags_not_panics() {
    let values = frame(false);
    let disp = FrameDisparities::new(&values, W);
    let mut tracker = PoolTracker::default();
    let base = scene();
    for v in 0..H {
        base.track_row(&mut tracker, (&left_row(v, false), 0..W), v, Some(&disp));
    }
    for (spacing, slab, behind) in [
        (0.0, 1.0, 2.0),
        (-0.1, 1.0, 2.0),
        (f32::NAN, 1.0, 2.0),
        (0.1, -1.0, 2.0),
        (0.1, 1.0, f32::NAN),
        (0.1, 1.0, 1e9),
    ] {
        let mut s = scene();
        (s.cfg.spacing_mm, s.cfg.slab_mm, s.cfg.behind_mm) = (spacing, slab, behind);
        let mut buffers = Buffers::new();
        let mut direction = (0.0, 1.0);
        let out = s.finish(
            tracker.finish(),
            &disp,
            0..W,
            None,
            &mut direction,
            &mut buffers.storage(),
        );
        assert!(out.measures.is_none(), "{spacing} {slab} {behind}: {out:?}");
        assert_ne!(out.flags, Default::default());
    }
}
