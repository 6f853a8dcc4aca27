//! The core weld sensor end to end on the synthetic camera: raw rows in, wire messages out;
//! the same messages when an outside matcher (the core's own, standing in for an FPGA) gives
//! the disparity rows; its typed configuration errors; a far rig whose plate disparity is past
//! the remap nodes' +-512 px.

use weldstereo_core::disparity::INVALID;
use weldstereo_core::rectify::{RectifiedRow, RectifyConfig, RemapTable, StereoRectifier};
use weldstereo_core::sensor::{FrameKind, SensorConfig, SensorError, Stamp, WeldSensor};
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
    let rig = Rig::new(&scene, &dir).unwrap();
    let mut truth = Vec::new();
    let frames = (0..n)
        .map(|f| {
            let time = f as f64 / scene.fps;
            let world = World::new(&scene, scene.travel_mm_s * time);
            let t = weldstereo_host::synth::truth::row(&scene, &world, &rig, f as usize, 0, 2.0);
            truth.push((t.width_mm, t.height_mm));
            (
                render::render(&scene, &world, &rig.left, time, f, 0),
                render::render(&scene, &world, &rig.right, time, f, 1),
            )
        })
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    (rig, frames, truth)
}

fn stamp(f: usize) -> Stamp {
    Stamp {
        timestamp_us: Some(f as u64 * 33_333),
        position_mm: None,
    }
}

/// The encoded messages of a session fed raw rows.
fn messages(rig: &Rig, frames: &[(Grey, Grey)]) -> Vec<Vec<u8>> {
    let mut parts = SensorParts::new(&rig.calib, &ProfileSettings::default()).unwrap();
    let mut sensor = parts.sensor().unwrap();
    frames
        .iter()
        .enumerate()
        .map(|(f, (l, r))| encode(&feed(&mut sensor, l, r, stamp(f)).unwrap().profile))
        .collect()
}

fn encode(p: &Profile) -> Vec<u8> {
    let mut buf = vec![0u8; Profile::MAX_LEN];
    let n = p.encode(&mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// A matcher outside the sensor: the core's rectifier (base left table, the sensor's folded
/// right table) and band matcher, over the rows and columns the frame asks for.
fn outside_frame(sensor: &mut WeldSensor<'_>, l: &Grey, r: &Grey, f: usize) -> Vec<u8> {
    let cfg = *sensor.config();
    let (base_left, base_right) = sensor.tables();
    // The frame's band is folded into the sensor's table when the frame starts: copy it out.
    let mut frame = sensor.start_frame(stamp(f));
    let Some(band) = frame.band() else {
        for y in 0..l.height {
            frame.push_row(l.row(y), r.row(y)).unwrap();
        }
        return encode(&frame.finish().profile);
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
    encode(&frame.finish().profile)
}

#[test]
fn an_outside_matcher_gives_the_same_messages() {
    let (rig, frames, _) = session("fillet-lap", 8, |_| {});
    let own = messages(&rig, &frames);
    let mut parts = SensorParts::new(&rig.calib, &ProfileSettings::default()).unwrap();
    let mut sensor = parts.sensor().unwrap();
    let outside: Vec<Vec<u8>> = frames
        .iter()
        .enumerate()
        .map(|(f, (l, r))| outside_frame(&mut sensor, l, r, f))
        .collect();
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

#[test]
fn the_sensor_locks_on_then_measures_row_by_row() {
    let (rig, frames, truth) = session("bead-on-plate", 6, |_| {});
    let mut parts = SensorParts::new(&rig.calib, &ProfileSettings::default()).unwrap();
    let mut sensor = parts.sensor().unwrap();
    let kinds: Vec<(FrameKind, Status)> = frames
        .iter()
        .enumerate()
        .map(|(f, (l, r))| {
            let rep = feed(&mut sensor, l, r, stamp(f)).unwrap();
            (rep.kind, rep.outcome.flags)
        })
        .collect();
    assert_eq!(kinds[0], (FrameKind::Locking, Status::LOCKING));
    assert_eq!(kinds[1], (FrameKind::Survey, Status::LOCKING));
    assert_eq!(kinds[2].0, FrameKind::Whole);
    assert!(
        kinds[3..].iter().all(|k| k.0 == FrameKind::Window),
        "{kinds:?}"
    );
    let rep = sensor.report();
    let m = rep.outcome.measures.unwrap();
    let (w, h) = truth[5];
    assert!(
        (f64::from(m.width) - w).abs() < 0.3 && (f64::from(m.height) - h).abs() < 0.15,
        "{m:?} against {w} x {h} mm"
    );
    assert_eq!(rep.profile.frame, 5);
    assert_eq!(rep.profile.width_um, Some((m.width * 1e3).round() as i32));
    // Frames are numbered by the sensor; a skipped frame takes its number.
    let skipped = sensor.skip_frame(stamp(6), Status::UNREADABLE);
    assert_eq!((skipped.frame, skipped.kind), (6, FrameKind::Skipped));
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
    let cases: [(SensorConfig, &str); 5] = [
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
    let mut parts = SensorParts::new(&rig.calib, &ProfileSettings::default()).unwrap();
    let mut sensor = parts.sensor().unwrap();
    let mut measured = 0;
    for (f, (l, r)) in frames.iter().enumerate() {
        let rep = feed(&mut sensor, l, r, stamp(f)).unwrap();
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
