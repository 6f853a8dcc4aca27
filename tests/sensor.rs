//! The core weld sensor end to end on the synthetic camera: raw rows in, wire messages out;
//! the same messages when an outside matcher (the core's own, standing in for an FPGA) gives
//! the disparity rows, and when a camera interface crops each frame to the rows it reads; its
//! typed configuration errors; a far rig whose plate disparity is past
//! the remap nodes' +-512 px; the median centred on each frame: a stretch of defects reported
//! where it is, every report given out once and in order, a window of one frame at once.

use weldstereo_core::disparity::INVALID;
use weldstereo_core::profile::smooth::{Shape, Smoother};
use weldstereo_core::rectify::{RectifiedRow, RectifyConfig, RemapTable, StereoRectifier};
use weldstereo_core::sensor::{FrameKind, Report, SensorConfig, SensorError, Stamp, WeldSensor};
use weldstereo_core::wire::{Profile, Status};
use weldstereo_core::{ConfigError, StereoMatcher};
use weldstereo_host::image_io::Grey;
use weldstereo_host::synth::{render, scene::Scene, world::World, Rig};
use weldstereo_host::weld::{feed, ProfileSettings, SensorParts};

/// A rig, its frames (left, right) and each frame's true width and height, mm.
type Session = (Rig, Vec<(Grey, Grey)>, Vec<(f64, f64)>);

/// `n` frames of a preset (with `edit` applied to its scene), its rig, and each frame's true
/// width and height 2 mm behind the freeze line.
fn session(preset: &str, n: u64, edit: impl Fn(&mut Scene)) -> Session {
    let mut scene = Scene::preset(preset).unwrap();
    edit(&mut scene);
    // One folder per call: the tests run side by side and each removes its own.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!(
        "weldstereo-sensor-{preset}-{}-{call}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let start = Rig::new(&scene, &dir).unwrap();
    let mut truth = Vec::new();
    let frames = (0..n)
        .map(|f| {
            let time = f as f64 / scene.fps;
            let world = World::new(&scene, scene.travel_mm_s * time);
            let rig = start.at(&scene, time);
            let t = weldstereo_host::synth::truth::row(&scene, &world, &rig, f as usize, 0, 2.0);
            truth.push((t.width_mm, t.height_mm));
            (
                render::render(&scene, &world, &rig.left, time, f, 0),
                render::render(&scene, &world, &rig.right, time, f, 1),
            )
        })
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    (start, frames, truth)
}

fn stamp(f: usize) -> Stamp {
    Stamp {
        timestamp_us: Some(f as u64 * 33_333),
        position_mm: None,
    }
}

/// Every report of a session fed raw rows with `settings`, as given out (then flushed), with
/// whether each came out with the frame it belongs to.
fn reports(
    rig: &Rig,
    frames: &[(Grey, Grey)],
    settings: &ProfileSettings,
) -> (Vec<Report>, Vec<bool>) {
    let mut parts = SensorParts::new(&rig.calib, settings).unwrap();
    let mut sensor = parts.sensor().unwrap();
    let (mut out, mut at_once) = (Vec::new(), Vec::new());
    for (f, (l, r)) in frames.iter().enumerate() {
        if let Some(rep) = feed(&mut sensor, l, r, stamp(f)).unwrap() {
            at_once.push(rep.frame as usize == f);
            out.push(rep.clone());
        }
    }
    assert_eq!(sensor.pending(), sensor.latency_frames().min(frames.len()));
    while let Some(rep) = sensor.flush() {
        out.push(rep.clone());
    }
    assert_eq!(sensor.pending(), 0);
    (out, at_once)
}

/// The encoded messages of a session fed raw rows.
fn messages(rig: &Rig, frames: &[(Grey, Grey)]) -> Vec<Vec<u8>> {
    let (reps, _) = reports(rig, frames, &ProfileSettings::default());
    reps.iter().map(|r| encode(&r.profile)).collect()
}

fn encode(p: &Profile) -> Vec<u8> {
    let mut buf = vec![0u8; Profile::MAX_LEN];
    let n = p.encode(&mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// A matcher outside the sensor: the core's rectifier (base left table, the sensor's folded
/// right table) and band matcher, over the rows and columns the frame asks for. The message
/// now due, if any.
fn outside_frame(sensor: &mut WeldSensor<'_>, l: &Grey, r: &Grey, f: usize) -> Option<Vec<u8>> {
    let cfg = *sensor.config();
    let (base_left, base_right) = sensor.tables();
    // The frame's band is folded into the sensor's table when the frame starts: copy it out.
    let mut frame = sensor.start_frame(stamp(f));
    let Some(band) = frame.band() else {
        for y in 0..l.height {
            frame.push_row(l.row(y), r.row(y)).unwrap();
        }
        return frame.finish().map(|r| encode(&r.profile));
    };
    let mut folded = vec![0i16; cfg.shape.entries()];
    let dx_base = base_right
        .fold_into(|u, v| band.setup.shift.at(u, v), &mut folded)
        .unwrap();
    let right = RemapTable::with_dx_base(cfg.shape, &folded, dx_base).unwrap();
    let rc = RectifyConfig {
        raw_width: cfg.raw_size.0,
        raw_height: cfg.raw_size.1,
        max_ring_rows: cfg.max_ring_rows + 8,
    };
    let mut rect_mem = vec![0u64; rc.working_memory_words(&base_left, &right).unwrap()];
    let mut rect = StereoRectifier::new(rc, base_left, right, &mut rect_mem).unwrap();
    rect.set_right_rows(band.rows.clone());
    rect.set_left_rows(band.left_rows.clone());
    let m = weldstereo_core::sensor::band_matcher(band.columns.len(), band.setup.num);
    let mut matcher_mem = vec![0u64; m.working_memory_words().unwrap()];
    let mut matcher = StereoMatcher::new(m, &mut matcher_mem).unwrap();
    let w = cfg.shape.width;
    // The fabric's output, whole: each rectified left row and each disparity row (INVALID
    // outside the band's rows and columns), in the core's 1/16 px over the band's shift.
    let mut lefts = Vec::new();
    let mut disparity = vec![vec![INVALID; w]; cfg.shape.height];
    let mut out = vec![INVALID; w];
    let c = band.columns.clone();
    let mut next = band.rows.start;
    let mut keep = |row: RectifiedRow<'_>, matcher: &mut StereoMatcher<'_>| {
        lefts.push((row.left.to_vec(), row.left_valid.to_vec()));
        if !band.rows.contains(&(row.y as usize)) {
            return;
        }
        let got = matcher
            .push_row_masked(
                &row.left[c.clone()],
                &row.right[c.clone()],
                &row.left_valid[c.clone()],
                &row.right_valid[c.clone()],
                &mut out[c.clone()],
            )
            .unwrap();
        if got.is_some() {
            disparity[next].copy_from_slice(&out);
            next += 1;
        }
    };
    for y in 0..l.height {
        rect.push_row(l.row(y), r.row(y), |row| keep(row, &mut matcher))
            .unwrap();
    }
    rect.finish(|row| keep(row, &mut matcher));
    while matcher.finish(&mut out[c.clone()]).is_some() {
        disparity[next].copy_from_slice(&out);
        next += 1;
    }
    for (v, ((left, valid), d)) in lefts.iter().zip(&disparity).enumerate() {
        frame.push_matched(v, (left, valid), d).unwrap();
    }
    frame.finish().map(|r| encode(&r.profile))
}

#[test]
fn an_outside_matcher_gives_the_same_messages() {
    let (rig, frames, _) = session("fillet-lap", 8, |_| {});
    let own = messages(&rig, &frames);
    let mut parts = SensorParts::new(&rig.calib, &ProfileSettings::default()).unwrap();
    let mut sensor = parts.sensor().unwrap();
    let mut outside: Vec<Vec<u8>> = frames
        .iter()
        .enumerate()
        .filter_map(|(f, (l, r))| outside_frame(&mut sensor, l, r, f))
        .collect();
    while let Some(rep) = sensor.flush() {
        outside.push(encode(&rep.profile));
    }
    assert_eq!(outside.len(), own.len());
    let measured = own
        .iter()
        .filter(|m| Profile::decode(m).unwrap().width_um.is_some())
        .count();
    assert!(measured >= 5, "{measured} of {} measured", own.len());
    for (f, (a, b)) in own.iter().zip(&outside).enumerate() {
        assert!(
            a == b,
            "frame {f}: {:?}\nagainst {:?}",
            Profile::decode(a),
            Profile::decode(b)
        );
    }
}

/// A camera interface that crops each frame to the rows the sensor reads: the others are
/// skipped, not pushed. The messages now due, with the frame's kind and rows skipped.
fn cropped_frame(
    sensor: &mut WeldSensor<'_>,
    l: &Grey,
    r: &Grey,
    f: usize,
) -> (Option<Vec<u8>>, usize) {
    let mut frame = sensor.start_frame(stamp(f));
    let needed = frame.raw_rows_needed();
    let mut skipped = 0;
    for y in 0..l.height {
        if needed.contains(&y) {
            frame.push_row(l.row(y), r.row(y)).unwrap();
        } else {
            frame.skip_row().unwrap();
            skipped += 1;
        }
    }
    // A row the frame reads is refused, and so is a row past the frame's end.
    assert!(frame.skip_row().is_err());
    (frame.finish().map(|r| encode(&r.profile)), skipped)
}

#[test]
fn a_feed_cropped_to_the_rows_needed_gives_the_same_messages() {
    let (rig, frames, _) = session("bead-on-plate", 8, |_| {});
    let own = messages(&rig, &frames);
    let mut parts = SensorParts::new(&rig.calib, &ProfileSettings::default()).unwrap();
    let mut sensor = parts.sensor().unwrap();
    let (mut cropped, mut skipped) = (Vec::new(), Vec::new());
    for (f, (l, r)) in frames.iter().enumerate() {
        let (m, s) = cropped_frame(&mut sensor, l, r, f);
        cropped.extend(m);
        skipped.push((sensor.last_kind(), s));
    }
    while let Some(rep) = sensor.flush() {
        cropped.push(encode(&rep.profile));
    }
    assert_eq!(cropped, own);
    // Window frames skip most rows; no other frame skips any.
    for (kind, s) in skipped {
        match kind {
            FrameKind::Window => assert!(s > frames[0].0.height / 2, "{s} rows skipped"),
            _ => assert_eq!(s, 0, "{kind:?}"),
        }
    }
    // A row the frame reads cannot be skipped.
    let (l, r) = &frames[4];
    let mut frame = sensor.start_frame(stamp(8));
    let needed = frame.raw_rows_needed();
    for y in 0..needed.start {
        frame.push_row(l.row(y), r.row(y)).unwrap();
    }
    assert_eq!(
        frame.skip_row(),
        Err(weldstereo_core::error::RowError::Needed { row: needed.start })
    );
}

/// A standoff that drifts on past the band's margin (the rig rising 5 mm/s, 5 mm over the
/// session, past the band's 3.7 mm below the plate): the window frames refit the plate's
/// offset, the band follows it, and every frame after lock-on measures as it should. (Before
/// the band followed the plate, `run` on this session measured 25 of the 28 frames, and 6 of
/// them were out of the height tolerance.)
#[test]
fn the_band_follows_a_standoff_that_drifts_on() {
    let (rig, frames, truth) = session("bead-on-plate", 30, |s| {
        s.seed = 9964;
        s.rig.standoff_drift_mm_s = 5.0;
    });
    let one = ProfileSettings {
        smooth_frames: 1,
        ..ProfileSettings::default()
    };
    let (reps, _) = reports(&rig, &frames, &one);
    let measured: Vec<_> = reps
        .iter()
        .filter_map(|r| r.outcome.measures.map(|m| (r.frame as usize, m)))
        .collect();
    assert_eq!(
        measured.len(),
        frames.len() - 2,
        "{} measured",
        measured.len()
    );
    for (f, m) in measured {
        let (w, h) = truth[f];
        assert!(
            (f64::from(m.width) - w).abs() < 0.3 && (f64::from(m.height) - h).abs() < 0.15,
            "frame {f}: {m:?} against {w} x {h} mm"
        );
    }
}

#[test]
fn the_sensor_locks_on_then_measures_row_by_row() {
    let (rig, frames, truth) = session("bead-on-plate", 6, |_| {});
    let mut parts = SensorParts::new(&rig.calib, &ProfileSettings::default()).unwrap();
    let mut sensor = parts.sensor().unwrap();
    let mut reps = Vec::new();
    for (f, (l, r)) in frames.iter().enumerate() {
        reps.extend(feed(&mut sensor, l, r, stamp(f)).unwrap().cloned());
    }
    // The median is centred: the last two frames' reports wait for frames after them.
    assert_eq!((reps.len(), sensor.pending()), (4, 2));
    while let Some(rep) = sensor.flush() {
        reps.push(rep.clone());
    }
    let kinds: Vec<(FrameKind, Status)> = reps.iter().map(|r| (r.kind, r.outcome.flags)).collect();
    assert_eq!(kinds[0], (FrameKind::Locking, Status::LOCKING));
    assert_eq!(kinds[1], (FrameKind::Survey, Status::LOCKING));
    assert_eq!(kinds[2].0, FrameKind::Whole);
    assert!(
        kinds[3..].iter().all(|k| k.0 == FrameKind::Window),
        "{kinds:?}"
    );
    let rep = reps.last().unwrap();
    let m = rep.outcome.measures.unwrap();
    let (w, h) = truth[5];
    assert!(
        (f64::from(m.width) - w).abs() < 0.3 && (f64::from(m.height) - h).abs() < 0.15,
        "{m:?} against {w} x {h} mm"
    );
    assert_eq!(rep.profile.frame, 5);
    assert_eq!(rep.profile.width_um, Some((m.width * 1e3).round() as i32));
    // Frames are numbered by the sensor; a skipped frame takes its number.
    assert!(sensor.skip_frame(stamp(6), Status::UNREADABLE).is_none());
    assert_eq!(sensor.last_kind(), FrameKind::Skipped);
    let skipped = sensor.flush().unwrap();
    assert_eq!((skipped.frame, skipped.kind), (6, FrameKind::Skipped));
    assert!(sensor.flush().is_none() && sensor.report().is_none());
    assert_eq!(sensor.frames(), 7);
}

#[test]
fn configuration_errors_are_typed() {
    let (rig, _, _) = session("bead-on-plate", 0, |_| {});
    let (shape, left) = rig.calib.remap_table(0, 4).unwrap();
    let (_, right) = rig.calib.remap_table(1, 4).unwrap();
    let tl = RemapTable::new(shape, &left).unwrap();
    let tr = RemapTable::new(shape, &right).unwrap();
    let base = weldstereo_host::weld::sensor_config(&rig.calib, shape, &ProfileSettings::default());
    let memory = base.memory(&tl, &tr).unwrap();
    let words = memory.arena_words();
    let try_new = |cfg: SensorConfig, words: usize| {
        let mut arena = vec![0u64; words];
        WeldSensor::new(cfg, tl, tr, &mut arena).map(|_| ()).err()
    };
    assert_eq!(try_new(base, words), None);
    assert!(matches!(
        try_new(base, words - 1),
        Some(SensorError::Config(ConfigError::StorageTooSmall { .. }))
    ));
    let cases: [(SensorConfig, &str); 7] = [
        (
            SensorConfig {
                smooth_frames: 0,
                ..base
            },
            "smooth",
        ),
        (
            SensorConfig {
                store_rows: 0,
                ..base
            },
            "store_rows",
        ),
        (
            SensorConfig {
                max_disparities: 8,
                ..base
            },
            "max_disparities",
        ),
        (
            SensorConfig {
                band_columns: usize::from(base.max_disparities),
                ..base
            },
            "band_columns",
        ),
        (SensorConfig { points: 0, ..base }, "points"),
        (
            SensorConfig {
                q: [[f64::NAN; 4]; 4],
                ..base
            },
            "Q",
        ),
        (
            SensorConfig {
                spec: Some(weldstereo_core::quality::SpecSource::standard(
                    weldstereo_core::quality::Standard::Iso5817 {
                        level: weldstereo_core::quality::Level::B,
                        thickness: -1.0,
                    },
                )),
                ..base
            },
            "spec",
        ),
    ];
    for (cfg, what) in cases {
        let e = cfg.memory(&tl, &tr).err();
        assert!(e.is_some(), "{what}");
        let text = e.unwrap().to_string();
        assert!(!text.is_empty() && !text.contains('\n'), "{what}: {text}");
    }
    // Tables of another shape than the configuration's.
    let other = weldstereo_core::rectify::TableShape {
        width: 64,
        height: 48,
        step_log2: 4,
    };
    let small = vec![0i16; other.entries()];
    let t = RemapTable::new(other, &small).unwrap();
    assert_eq!(
        base.memory(&t, &t),
        Err(SensorError::Config(ConfigError::TableMismatch))
    );
}

#[test]
fn a_plate_disparity_past_the_nodes_reach_folds_exactly() {
    // The plate's disparity folded into a real right table lands beyond the nodes' +-512 px:
    // each folded pixel is the base table's pixel that far to the left.
    let (rig, _, _) = session("bead-on-plate", 0, |_| {});
    let (shape, right) = rig.calib.remap_table(1, 4).unwrap();
    let base = RemapTable::new(shape, &right).unwrap();
    let plane = weldstereo_core::geometry::Plane {
        a: 0.01,
        b: 0.15,
        c: 700.0,
    };
    let mut nodes = vec![0i16; shape.entries()];
    let dx_base = base.fold_into(|u, v| plane.at(u, v), &mut nodes).unwrap();
    let folded = RemapTable::with_dx_base(shape, &nodes, dx_base).unwrap();
    let mut worst = 0i32;
    for v in (0..shape.height).step_by(37) {
        for u in (0..shape.width).step_by(29) {
            let s = plane.at(u as f32, v as f32);
            let (fx, fy) = folded.source(u, v).unwrap();
            // Where the shifted column is a whole pixel, the base table gives its source.
            let k = (u as f32 - s).round();
            let Some((bx, by)) = usize::try_from(k as i64)
                .ok()
                .and_then(|k| base.source(k, v))
            else {
                continue;
            };
            let frac = ((u as f32 - s) - k) * 256.0;
            worst = worst
                .max((fx - bx - frac.round() as i32).abs())
                .max((fy - by).abs());
        }
    }
    // 1/256 px units: node rounding and the shifted cells' interpolation, under 0.1 px.
    assert!(worst <= 24, "worst {worst}/256 px");
}

/// The default sensor's memory for the mock's rig `height` rows tall.
fn default_memory(height: usize) -> weldstereo_core::sensor::Memory {
    let mut scene = Scene::preset("bead-on-plate").unwrap();
    scene.rig.height = height;
    let dir = std::env::temp_dir().join(format!(
        "weldstereo-sensor-memory-{height}-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let rig = Rig::new(&scene, &dir).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let (shape, left) = rig.calib.remap_table(0, 4).unwrap();
    let (_, right) = rig.calib.remap_table(1, 4).unwrap();
    let (tl, tr) = (
        RemapTable::new(shape, &left).unwrap(),
        RemapTable::new(shape, &right).unwrap(),
    );
    let cfg = weldstereo_host::weld::sensor_config(&rig.calib, shape, &ProfileSettings::default());
    cfg.memory(&tl, &tr).unwrap()
}

#[test]
fn the_default_arena_fits_384_kib_and_its_stages_do_not_grow_with_the_height() {
    let (m, tall) = (default_memory(480), default_memory(960));
    assert!(m.total() <= 384 * 1024, "{} B: {m:?}", m.total());
    // The stages that keep rows keep a fixed number of them: the shared region and the matcher
    // row are the same. The folded right table grows with the grid; the rectifier's rings with
    // the lens's bend of the rows at the taller image's corners (capped by `max_ring_rows`);
    // the bins with the rectified focal length. Twice the rows add 17,848 B of 365,744.
    assert_eq!(
        (m.shared(), m.out_row),
        (tall.shared(), tall.out_row),
        "{m:?}\n{tall:?}"
    );
    assert!(tall.total() < m.total() + 32 * 1024, "{m:?}\n{tall:?}");
}

#[test]
fn a_far_rig_measures_as_the_mock() {
    // 800x600 at 210 mm with a 45 mm baseline and a longer lens.
    let (rig, frames, truth) = session("bead-on-plate", 6, |s| {
        s.rig.width = 800;
        s.rig.height = 600;
        s.rig.distance_mm = 210.0;
        s.rig.baseline_mm = 45.0;
        s.rig.focal_px = 2200.0;
    });
    let (reps, _) = reports(&rig, &frames, &ProfileSettings::default());
    let mut measured = 0;
    for (f, rep) in reps.iter().enumerate() {
        let Some(m) = rep.outcome.measures else {
            assert!(f < 2, "frame {f}: {:?}", rep.outcome.flags);
            continue;
        };
        let (w, h) = truth[f];
        assert!(
            (f64::from(m.width) - w).abs() < 0.3 && (f64::from(m.height) - h).abs() < 0.15,
            "frame {f}: {m:?} against {w} x {h} mm"
        );
        measured += 1;
    }
    assert_eq!(measured, 4);
}

/// The frames from `first` on where `under` holds, as (first, last).
fn stretch(under: impl Iterator<Item = bool>) -> Option<(usize, usize)> {
    let hits: Vec<usize> = under
        .enumerate()
        .filter(|(_, u)| *u)
        .map(|(f, _)| f)
        .collect();
    Some((*hits.first()?, *hits.last()?))
}

#[test]
fn a_stretch_of_defects_is_reported_where_it_is() {
    // A bead 30 % narrower over 3 mm from the weld's start: the section, 2 mm behind the
    // freeze line, is on it in frames 10-24 (0.2 mm a frame).
    let n = 30;
    let edit = |s: &mut Scene| {
        s.bead.steps = vec![weldstereo_host::synth::scene::SizeStep {
            at_mm: 0.0,
            length_mm: 3.0,
            width_factor: 0.7,
            height_factor: 1.0,
        }];
    };
    let (rig, frames, truth) = session("bead-on-plate", n, edit);
    let (wide, narrow) = truth
        .iter()
        .fold((0.0f64, f64::MAX), |(a, b), t| (a.max(t.0), b.min(t.0)));
    // Out of tolerance: narrower than halfway between the bead and the stretch.
    let limit = (wide + narrow) / 2.0;
    let centre = stretch(truth.iter().map(|t| t.0 < limit)).unwrap();
    assert!(
        (9..=11).contains(&centre.0) && (23..=25).contains(&centre.1),
        "{centre:?}"
    );
    // A frame measures a slab of 1 mm along the weld (the section's default) around the
    // section: it is in the stretch when its whole slab is.
    let mut scene = Scene::preset("bead-on-plate").unwrap();
    edit(&mut scene);
    let slab = ProfileSettings::default().section.slab_mm as f64;
    let inside = |f: usize| {
        let world = World::new(&scene, scene.travel_mm_s * f as f64 / scene.fps);
        [-0.5, 0.0, 0.5].iter().all(|k| {
            let t = weldstereo_host::synth::truth::row(&scene, &world, &rig, f, 0, 2.0 + k * slab);
            t.width_mm < limit
        })
    };
    let want = stretch((0..n as usize).map(inside)).unwrap();
    let (reps, _) = reports(&rig, &frames, &ProfileSettings::default());
    assert_eq!(reps.len(), n as usize);
    let width = |r: &Report| r.outcome.measures.map(|m| f64::from(m.width));
    let got = stretch(reps.iter().map(|r| width(r).is_some_and(|w| w < limit))).unwrap();
    // The trailing median the sensor had, over the same frames' own widths.
    let mut trailing = Smoother::new(5).unwrap();
    let late = stretch(reps.iter().map(|r| match r.raw {
        Some(raw) => f64::from(trailing.push(Shape::Bead, raw)[0]) < limit,
        None => {
            trailing.skip();
            false
        }
    }))
    .unwrap();
    let off = |a: (usize, usize)| (a.0 as i64 - want.0 as i64, a.1 as i64 - want.1 as i64);
    let (start, end) = off(got);
    assert!(
        start.abs() <= 1 && end.abs() <= 1,
        "reported over {got:?}, the truth's {want:?} (the trailing median's {late:?})"
    );
    // Its middle is the truth's (where the section is on the stretch, slab or not), where the
    // trailing median's was half its window late.
    let middle = |a: (usize, usize)| (a.0 + a.1) as f64 / 2.0 - (centre.0 + centre.1) as f64 / 2.0;
    assert!(
        middle(got).abs() <= 1.0,
        "reported over {got:?}, the truth's {centre:?}"
    );
    assert_eq!(
        (late.0 - got.0, late.1 - got.1),
        (2, 2),
        "{late:?} against {got:?}"
    );
    assert!(middle(late) > 1.0, "{late:?} against {centre:?}");
    // And the messages say so, each with its own frame's number, time and place.
    for (f, r) in reps.iter().enumerate() {
        assert_eq!((r.frame as usize, r.profile.frame as usize), (f, f));
        assert_eq!(r.timestamp_us, stamp(f).timestamp_us);
        assert_eq!(
            r.profile.width_um,
            width(r).map(|w| (w * 1e3).round() as i32)
        );
    }
}

#[test]
fn every_frame_is_reported_once_in_order_with_its_centred_median() {
    let n = 9;
    let (rig, frames, _) = session("bead-on-plate", n, |_| {});
    let (reps, at_once) = reports(&rig, &frames, &ProfileSettings::default());
    let order: Vec<u32> = reps.iter().map(|r| r.frame).collect();
    assert_eq!(order, (0..n as u32).collect::<Vec<_>>());
    // Given out two frames late: none with its own frame.
    assert!(at_once.iter().all(|a| !a), "{at_once:?}");
    // Each measured frame's width is the median of frames f-2..=f+2's own (those measured;
    // the window cut short at the stream's ends).
    let own: Vec<Option<f32>> = reps.iter().map(|r| r.raw.map(|v| v[0])).collect();
    let mut measured = 0;
    for (f, r) in reps.iter().enumerate() {
        let Some(m) = r.outcome.measures else {
            assert!(r.raw.is_none(), "frame {f}");
            continue;
        };
        let mut w: Vec<f32> = own[f.saturating_sub(2)..(f + 3).min(own.len())]
            .iter()
            .flatten()
            .copied()
            .collect();
        w.sort_by(f32::total_cmp);
        let k = w.len();
        let median = if k % 2 == 1 {
            w[k / 2]
        } else {
            (w[k / 2 - 1] + w[k / 2]) / 2.0
        };
        assert_eq!(m.width, median, "frame {f}: {w:?}");
        measured += 1;
    }
    assert!(measured >= 6, "{measured}");
}

#[test]
fn a_window_of_one_frame_reports_each_frame_at_once_unsmoothed() {
    let (rig, frames, _) = session("bead-on-plate", 6, |_| {});
    let one = ProfileSettings {
        smooth_frames: 1,
        ..ProfileSettings::default()
    };
    let (reps, at_once) = reports(&rig, &frames, &one);
    assert_eq!(at_once, vec![true; 6], "every report with its own frame");
    let mut measured = 0;
    for (f, r) in reps.iter().enumerate() {
        assert_eq!(r.frame as usize, f);
        if let (Some(m), Some(raw)) = (r.outcome.measures, r.raw) {
            let same = m
                .values()
                .iter()
                .zip(&raw)
                .all(|(a, b)| a == b || a.is_nan() && b.is_nan());
            assert!(same, "frame {f}: {:?} against its own {raw:?}", m.values());
            assert_eq!(r.profile.width_um, Some((raw[0] * 1e3).round() as i32));
            measured += 1;
        }
    }
    assert_eq!(measured, 4);
}
