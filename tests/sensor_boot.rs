//! A board boots the weld sensor from the sensor image alone: `calib export`'s image gives the
//! configuration `run` builds for the same calibration and options
//! (`SensorConfig::from_image`), and the sensor built from the image's bytes (configuration and
//! tables) sends byte for byte the wire messages of the host's own sensor; settings the sensor
//! cannot take give typed errors, at the image or at construction, never a panic.

use weldstereo_core::profile::levels::Level;
use weldstereo_core::quality::SpecSource;
use weldstereo_core::rectify::TableShape;
use weldstereo_core::sensor::image::{
    self, Geometry, ImageError, SensorImage, SensorImageParts, SpecSettings,
};
use weldstereo_core::sensor::{SensorConfig, SensorError, Stamp, WeldSensor};
use weldstereo_core::wire::Profile;
use weldstereo_host::calib::DEFAULT_GRID_LOG2;
use weldstereo_host::image_io::Grey;
use weldstereo_host::sensor_image;
use weldstereo_host::synth::{render, scene::Scene, world::World, Rig};
use weldstereo_host::weld::{feed, sensor_config, Band, ProfileSettings, SensorParts};

/// A preset's rig and `n` frames (left, right), and its travel speed.
fn session(preset: &str, n: u64) -> (Rig, Vec<(Grey, Grey)>, f64) {
    let scene = Scene::preset(preset).unwrap();
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!(
        "weldstereo-boot-{preset}-{}-{call}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let rig = Rig::new(&scene, &dir).unwrap();
    let frames = (0..n)
        .map(|f| {
            let time = f as f64 / scene.fps;
            let world = World::new(&scene, scene.travel_mm_s * time);
            (
                render::render(&scene, &world, &rig.left, time, f, 0),
                render::render(&scene, &world, &rig.right, time, f, 1),
            )
        })
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    (rig, frames, scene.travel_mm_s)
}

fn stamp(f: usize) -> Stamp {
    Stamp {
        timestamp_us: Some(f as u64 * 33_333),
        position_mm: None,
    }
}

fn encode(p: &Profile) -> Vec<u8> {
    let mut buf = vec![0u8; Profile::MAX_LEN];
    let n = p.encode(&mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// The host's own path, as `weldstereo run` takes it: the sensor's parts from the calibration
/// and the settings, frames fed whole.
fn host_messages(rig: &Rig, settings: &ProfileSettings, frames: &[(Grey, Grey)]) -> Vec<Vec<u8>> {
    let mut parts = SensorParts::new(&rig.calib, settings).unwrap();
    let mut sensor = parts.sensor().unwrap();
    let mut out = Vec::new();
    for (f, (l, r)) in frames.iter().enumerate() {
        if let Some(report) = feed(&mut sensor, l, r, stamp(f)).unwrap() {
            out.push(encode(&report.profile));
        }
    }
    while let Some(report) = sensor.flush() {
        out.push(encode(&report.profile));
    }
    out
}

/// The board's path: nothing but the image's bytes and the core. Parse, the configuration,
/// both tables copied into RAM, the memory, the sensor; then raw rows.
fn board_messages(bytes: &[u8], frames: &[(Grey, Grey)]) -> Vec<Vec<u8>> {
    let img = SensorImage::parse(bytes).unwrap();
    let cfg = SensorConfig::from_image(&img).unwrap();
    let n = cfg.shape.entries();
    let (mut left, mut right) = (vec![0i16; n], vec![0i16; n]);
    let tl = img.left_table_into(&mut left).unwrap();
    let tr = img.right_table_into(&mut right).unwrap();
    let memory = cfg.memory(&tl, &tr).unwrap();
    let mut arena = vec![0u64; memory.arena_words()];
    let mut sensor = WeldSensor::new(cfg, tl, tr, &mut arena).unwrap();
    let (w, h) = cfg.raw_size;
    let mut out = Vec::new();
    for (f, (l, r)) in frames.iter().enumerate() {
        assert_eq!((l.width, l.height, r.width, r.height), (w, h, w, h));
        let mut frame = sensor.start_frame(stamp(f));
        for y in 0..h {
            frame.push_row(l.row(y), r.row(y)).unwrap();
        }
        if let Some(report) = frame.finish() {
            out.push(encode(&report.profile));
        }
    }
    while let Some(report) = sensor.flush() {
        out.push(encode(&report.profile));
    }
    out
}

/// The settings `run` gives the sensor for the mock with these options (travel speed the
/// scene's, no positions), as `cli_run::sensor_settings` composes them.
fn run_settings(base: ProfileSettings, spec: Option<&str>, travel: f64) -> ProfileSettings {
    ProfileSettings {
        spec: spec.map(|s| SpecSource::standard(s.parse().unwrap())),
        travel_mm_s: Some(travel),
        ..base
    }
}

/// `run`'s settings with every option off its default.
fn options_off_default() -> ProfileSettings {
    let mut s = ProfileSettings {
        band: Band {
            below_mm: 1.0,
            above_mm: 7.0,
            ..Band::default()
        },
        smooth_frames: 3,
        tracking: false,
        pool_level: Level::Fixed(190),
        glare_level: Level::Fixed(248),
        ..ProfileSettings::default()
    };
    s.section.behind_mm = 2.5;
    s.section.slab_mm = 1.5;
    s
}

fn assert_same(host: &[Vec<u8>], board: &[Vec<u8>], least_measured: usize) {
    assert_eq!(host.len(), board.len());
    for (f, (a, b)) in host.iter().zip(board).enumerate() {
        assert!(
            a == b,
            "frame {f}: host {:?}\nboard {:?}",
            Profile::decode(a),
            Profile::decode(b)
        );
    }
    let measured = host
        .iter()
        .filter(|m| Profile::decode(m).unwrap().width_um.is_some())
        .count();
    assert!(
        measured >= least_measured,
        "{measured} of {} measured",
        host.len()
    );
}

#[test]
fn the_image_gives_runs_configuration_for_every_option() {
    let (rig, _, travel) = session("bead-on-plate", 0);
    let cal = &rig.calib;
    let (shape, _) = cal.remap_table(0, DEFAULT_GRID_LOG2).unwrap();
    let cases = [
        run_settings(ProfileSettings::default(), None, travel),
        run_settings(ProfileSettings::default(), Some("iso5817:C:10"), travel),
        run_settings(options_off_default(), Some("aws-d1.1:12"), travel),
        // A recording without a travel speed; one with positions.
        ProfileSettings {
            spec: Some(SpecSource::standard("iso5817:B:10".parse().unwrap())),
            ..ProfileSettings::default()
        },
        ProfileSettings {
            positions: true,
            spec: Some(SpecSource::standard("iso5817:D:8".parse().unwrap())),
            ..options_off_default()
        },
    ];
    for (i, settings) in cases.iter().enumerate() {
        let bytes = sensor_image::build(cal, DEFAULT_GRID_LOG2, settings).unwrap();
        let img = SensorImage::parse(&bytes).unwrap();
        assert_eq!(img.version(), (1, 1));
        let from_image = SensorConfig::from_image(&img).unwrap();
        let host = sensor_config(cal, shape, settings);
        assert_eq!(from_image, host, "case {i}");
        // And the host's own parts from the image are the same as its parts from the
        // calibration.
        let parts = SensorParts::from_image(&bytes).unwrap();
        assert_eq!(*parts.config(), host);
        assert_eq!(
            parts.memory(),
            SensorParts::new(cal, settings).unwrap().memory()
        );
    }
}

#[test]
fn a_sensor_booted_from_the_image_sends_the_hosts_messages() {
    let (rig, frames, travel) = session("bead-on-plate", 8);
    let settings = run_settings(ProfileSettings::default(), Some("iso5817:C:10"), travel);
    let bytes = sensor_image::build(&rig.calib, DEFAULT_GRID_LOG2, &settings).unwrap();
    let host = host_messages(&rig, &settings, &frames);
    assert_same(&host, &board_messages(&bytes, &frames), 5);
}

#[test]
fn with_every_option_off_its_default_the_messages_are_the_same_too() {
    let (rig, frames, travel) = session("fillet-lap", 8);
    let settings = run_settings(options_off_default(), Some("aws-d1.1:12"), travel);
    let bytes = sensor_image::build(&rig.calib, DEFAULT_GRID_LOG2, &settings).unwrap();
    let host = host_messages(&rig, &settings, &frames);
    assert_same(&host, &board_messages(&bytes, &frames), 4);
}

/// A small image of an ideal rig (320x240), which the sensor takes as it is.
fn small(edit: impl Fn(&mut SensorImageParts<'_>), right: &[i16]) -> Vec<u8> {
    let shape = TableShape {
        width: 320,
        height: 240,
        step_log2: 4,
    };
    let left = vec![0i16; shape.entries()];
    let right = if right.is_empty() { &left } else { right };
    let mut parts = SensorImageParts::new(Geometry::parallel(shape, 400.0, 50.0), &left, right);
    edit(&mut parts);
    let mut bytes = vec![0u8; image::encoded_len(&parts).unwrap()];
    image::write(&parts, &mut bytes).unwrap();
    bytes
}

/// The board's boot, each step's error typed.
fn boot(bytes: &[u8]) -> Result<(), String> {
    let img = SensorImage::parse(bytes).map_err(|e| format!("parse: {e:?}"))?;
    let cfg = SensorConfig::from_image(&img).map_err(|e| format!("config: {e:?}"))?;
    let n = cfg.shape.entries();
    let (mut l, mut r) = (vec![0i16; n], vec![0i16; n]);
    let tl = img.left_table_into(&mut l).unwrap();
    let tr = img.right_table_into(&mut r).unwrap();
    let memory = cfg.memory(&tl, &tr).map_err(|e| format!("memory: {e:?}"))?;
    let mut arena = vec![0u64; memory.arena_words()];
    WeldSensor::new(cfg, tl, tr, &mut arena)
        .map(|_| ())
        .map_err(|e| format!("new: {e:?}"))
}

#[test]
fn settings_the_sensor_cannot_take_are_typed_errors() {
    assert_eq!(boot(&small(|_| {}, &[])), Ok(()));
    // A spec placed without a travel speed or positions; not placed with one.
    let spec = |placed| SpecSettings {
        source: SpecSource::standard("iso5817:C:10".parse().unwrap()),
        placed,
    };
    let cases: [(Vec<u8>, ImageError); 3] = [
        (
            small(|p| p.spec = Some(spec(true)), &[]),
            ImageError::Mismatch {
                field: "spec.placed",
            },
        ),
        (
            small(
                |p| {
                    p.spec = Some(spec(false));
                    p.weld.positions = true;
                },
                &[],
            ),
            ImageError::Mismatch {
                field: "spec.placed",
            },
        ),
        (
            small(|p| p.matcher.min_disparity = 8, &[]),
            ImageError::Mismatch {
                field: "matcher.min_disparity",
            },
        ),
    ];
    for (bytes, e) in cases {
        let img = SensorImage::parse(&bytes).unwrap();
        assert_eq!(SensorConfig::from_image(&img), Err(e));
        assert!(boot(&bytes).unwrap_err().starts_with("config: Mismatch"));
        assert!(!e.to_string().contains('\n'));
    }
    for (placed, travel, positions) in [(true, Some(6.0), false), (true, None, true)] {
        let ok = small(
            |p| {
                p.spec = Some(spec(placed));
                p.weld.travel_mm_s = travel;
                p.weld.positions = positions;
            },
            &[],
        );
        assert_eq!(boot(&ok), Ok(()));
    }
    // A working range the format refuses, by name.
    let bad = small(|p| p.weld.working_range_mm = (300.0, 100.0), &[]);
    assert_eq!(
        SensorImage::parse(&bad).unwrap_err(),
        ImageError::OutOfRange {
            field: "weld.working_far_mm"
        }
    );
    // Tables that parse but reach farther than the sensor's rectifier rings hold: a typed
    // error when the board sizes the sensor.
    let shape = TableShape {
        width: 320,
        height: 240,
        step_log2: 4,
    };
    // Every other column's sources 200 rows down: a rectified row reads 200 raw rows.
    let far: Vec<i16> = (0..shape.entries())
        .map(|i| {
            let col = (i / 2) % shape.cols();
            if i % 2 == 1 && col % 2 == 1 {
                200 * 64
            } else {
                0
            }
        })
        .collect();
    let bytes = small(|_| {}, &far);
    let img = SensorImage::parse(&bytes).unwrap();
    let cfg = SensorConfig::from_image(&img).unwrap();
    let n = shape.entries();
    let (mut l, mut r) = (vec![0i16; n], vec![0i16; n]);
    let tl = img.left_table_into(&mut l).unwrap();
    let tr = img.right_table_into(&mut r).unwrap();
    let e = cfg.memory(&tl, &tr).unwrap_err();
    assert!(matches!(e, SensorError::Config(_)), "{e:?}");
    let mut arena = vec![0u64; 1 << 16];
    assert_eq!(WeldSensor::new(cfg, tl, tr, &mut arena).err(), Some(e));
    // The board's own memory settings too (the image does not hold them).
    let cfg = SensorConfig {
        max_disparities: 8,
        ..SensorConfig::from_image(&SensorImage::parse(&small(|_| {}, &[])).unwrap()).unwrap()
    };
    assert_eq!(cfg.memory(&tl, &tl).unwrap_err(), SensorError::Memory);
}
