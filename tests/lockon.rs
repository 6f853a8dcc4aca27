//! Plate lock-on on synthetic weld sessions: the plane found without any disparity range set
//! must match the true plate disparity, anywhere in the 80-400 mm working range.

use nalgebra::Vector3;
use std::path::PathBuf;
use weldstereo_host::calib::{Calibration, LoadOptions};
use weldstereo_host::image_io;
use weldstereo_host::rectify::FrameRectifier;
use weldstereo_host::synth::{scene::Scene, write_session, Rig};
use weldstereo_host::weld::lock_on;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("weldstereo-lockon-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The true plate disparity at rectified left pixel `(u, v)`.
fn plate_disparity(rig: &Rig, cal: &Calibration, u: f64, v: f64) -> Option<f64> {
    let r = &cal.rect;
    let m1 = r.p1.fixed_view::<3, 3>(0, 0) * r.r1;
    let ray = rig.left.r_wc.transpose() * (m1.try_inverse()? * Vector3::new(u, v, 1.0));
    let t = -rig.left.centre.z / ray.z;
    let world = rig.left.centre + ray * t;
    let c = rig.right.to_camera(world);
    let q = r.p2.fixed_view::<3, 3>(0, 0) * r.r2 * (c / c.z);
    Some(u - q.x / q.z)
}

/// One rendered frame of `scene` with its rig, the run's calibration and the lock on it.
struct Session {
    dir: PathBuf,
    rig: Rig,
    cal: Calibration,
    left: weldstereo_host::image_io::Grey,
    right: weldstereo_host::image_io::Grey,
    lock: weldstereo_core::lockon::Lock,
}

fn session(name: &str, scene: &Scene) -> Session {
    let dir = tmp(name);
    write_session(scene, 1, &dir, false).unwrap();
    let rig = Rig::new(scene, &dir).unwrap();
    let opts = LoadOptions {
        zero_disparity: false,
        ..LoadOptions::default()
    };
    let cal = Calibration::load(&[dir.join("calib.yml")], opts).unwrap();
    let mut rect = FrameRectifier::new(&cal, 4, 128).unwrap();
    let left = image_io::read_grey(&dir.join("left/000000.png")).unwrap();
    let right = image_io::read_grey(&dir.join("right/000000.png")).unwrap();
    let lock = lock_on(&cal, &mut rect, &left, &right, weldstereo_host::weld::GLARE)
        .unwrap()
        .expect("no lock");
    Session {
        dir,
        rig,
        cal,
        left,
        right,
        lock,
    }
}

fn check(preset: &str, distance: f64) {
    let mut scene = Scene::preset(preset).unwrap();
    scene.rig.distance_mm = distance;
    (scene.rig.width, scene.rig.height, scene.rig.focal_px) = (320, 240, 875.0);
    let Session {
        dir,
        rig,
        cal,
        lock,
        ..
    } = session(&format!("{preset}-{distance}"), &scene);
    let mut worst: f64 = 0.0;
    // Plate pixels away from the bead and the pool: the image's left and right quarters.
    for (u, v) in [
        (40.0, 40.0),
        (280.0, 40.0),
        (40.0, 200.0),
        (280.0, 200.0),
        (60.0, 120.0),
    ] {
        let truth = plate_disparity(&rig, &cal, u, v).unwrap();
        let found = f64::from(lock.plane.at(u as f32, v as f32));
        if std::env::var_os("WELDSTEREO_DEBUG").is_some() {
            eprintln!("  ({u}, {v}): truth {truth:.2} found {found:.2}");
        }
        worst = worst.max((found - truth).abs());
    }
    eprintln!(
        "{preset} at {distance} mm: support {}, worst plane error {worst:.2} px",
        lock.support
    );
    // Lock-on only places the search band (margins of several px); the band pass refines.
    assert!(
        worst < 4.0,
        "{preset} at {distance} mm: plane off by {worst} px"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn locks_on_across_the_working_range() {
    for d in [175.0, 80.0, 400.0] {
        check("bead-on-plate", d);
    }
    check("fillet-lap", 175.0);
}

/// Height errors (mm) of band-matched 3D points against the true surface, behind the freeze
/// line: plate and bead points separately.
fn reconstruction_errors(preset: &str) -> (Vec<f64>, Vec<f64>, f64) {
    use weldstereo_core::geometry::Reprojection;
    use weldstereo_host::synth::world::{Material, World};
    use weldstereo_host::weld::{band, band_disparities, q_rows, Band};
    let scene = Scene::preset(preset).unwrap();
    let Session {
        dir,
        rig,
        cal,
        left,
        right,
        lock,
    } = session(&format!("band-{preset}"), &scene);
    let setup = band(&cal, &lock, Band::default()).unwrap();
    let disp = band_disparities(&cal, &setup, &left, &right).unwrap();
    let reproject = Reprojection::new(q_rows(&cal)).unwrap();
    let world = World::new(&scene, 0.0);
    let (mut plate, mut bead, mut valid) = (Vec::new(), Vec::new(), 0usize);
    let w = cal.width;
    for (i, d) in disp.iter().enumerate() {
        let Some(p) = reproject.point((i % w) as f32, (i / w) as f32, *d) else {
            continue;
        };
        valid += 1;
        let cam =
            cal.rect.r1.transpose() * Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
        let x = rig.left.r_wc.transpose() * cam + rig.left.centre;
        if !(-20.0..-1.5).contains(&x.x) {
            continue;
        }
        let (z, m) = world.surface(x.x, x.y);
        let err = x.z - z;
        match m {
            Material::Plate => plate.push(err),
            Material::Bead => bead.push(err),
            Material::Pool => {}
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    (plate, bead, valid as f64 / disp.len() as f64)
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    v[((v.len() - 1) as f64 * p) as usize].abs()
}

#[test]
fn band_matching_reconstructs_the_surface() {
    for preset in ["bead-on-plate", "undercut"] {
        let (mut plate, mut bead, valid) = reconstruction_errors(preset);
        let (p50, p95) = (percentile(&mut plate, 0.5), percentile(&mut plate, 0.95));
        let (b50, b95) = (percentile(&mut bead, 0.5), percentile(&mut bead, 0.95));
        eprintln!(
            "{preset}: valid {valid:.3}; |height error| plate median {p50:.3} p95 {p95:.3} mm ({} pts), bead median {b50:.3} p95 {b95:.3} mm ({} pts)",
            plate.len(),
            bead.len()
        );
        assert!(plate.len() > 10_000 && bead.len() > 5_000);
        // Just above the figures reached (0.12-0.13 mm p95), so a regression fails.
        assert!(
            p95 < 0.14 && b95 < 0.15,
            "{preset}: plate p95 {p95}, bead p95 {b95}"
        );
    }
}

/// The joint survey streams the band-matched rows into samples: the same samples as the whole
/// frame's disparities give, and a lap joint's step within 0.1 mm of the upper plate's thickness.
#[test]
fn the_survey_samples_rows_as_the_whole_frame_does_and_finds_the_joint() {
    use weldstereo_core::geometry::Reprojection;
    use weldstereo_core::lockon::survey::{survey, Joint, Samples};
    use weldstereo_host::weld::{band, band_disparities, q_rows, Band, BandMatcher};
    for preset in ["fillet-lap", "bead-on-plate"] {
        let scene = Scene::preset(preset).unwrap();
        let s = session(&format!("survey-{preset}"), &scene);
        let wide = Band {
            below_mm: 12.0,
            above_mm: 12.0,
            ..Band::default()
        };
        let setup = band(&s.cal, &s.lock, wide).unwrap();
        let (w, h) = (s.cal.width, s.cal.height);
        let disp = band_disparities(&s.cal, &setup, &s.left, &s.right).unwrap();
        let mut frame_buf = vec![[0.0; 3]; Samples::capacity_for(w, h)];
        let mut from_frame = Samples::new(&mut frame_buf);
        for v in 0..h {
            from_frame.push_row(v, w, |u| disp[v * w + u]);
        }
        let mut row_buf = vec![[0.0; 3]; Samples::capacity_for(w, h)];
        let mut from_rows = Samples::new(&mut row_buf);
        let all = 0..usize::MAX;
        let mut matcher = BandMatcher::new(&s.cal, &setup).unwrap();
        let push = |v: usize, row: &[u16]| from_rows.push_raw_row(v, row, &setup.shift);
        matcher
            .stream_rows(&s.left, &s.right, (all.clone(), all), |_| {}, push)
            .unwrap();
        assert!(
            from_rows.as_slice().len() > 1000,
            "{preset}: too few samples"
        );
        assert_eq!(from_rows.as_slice(), from_frame.as_slice(), "{preset}");
        assert_eq!(from_rows.dropped(), 0);
        let n = from_rows.as_slice().len();
        let reproject = Reprojection::new(q_rows(&s.cal)).unwrap();
        let threshold = (0.15 * setup.px_per_mm).max(0.5) as f32;
        let found = survey(&mut row_buf[..n], threshold, &reproject, (w, h));
        match (preset, found.map(|f| f.1)) {
            ("fillet-lap", Some(Joint::Lap { step_mm })) => {
                let want = scene.bead.plate_thickness_mm as f32;
                eprintln!("{preset}: step {step_mm:.3} mm, upper plate {want} mm");
                assert!(
                    (step_mm - want).abs() < 0.1,
                    "step {step_mm} mm, plate {want} mm"
                );
            }
            ("bead-on-plate", Some(Joint::Bead)) => {}
            (_, got) => panic!("{preset}: survey found {got:?}"),
        }
        let _ = std::fs::remove_dir_all(&s.dir);
    }
}

/// A buffer too small for the frame keeps the first samples and counts the rest.
#[test]
fn samples_past_the_buffer_are_counted_not_lost_silently() {
    use weldstereo_core::lockon::survey::Samples;
    let mut buf = [[0.0f32; 3]; 5];
    let mut s = Samples::new(&mut buf);
    for v in 0..16 {
        s.push_row(v, 16, |u| u as f32);
    }
    assert_eq!(s.as_slice().len(), 5);
    assert_eq!(s.dropped(), 16 - 5);
    assert_eq!(s.as_slice()[4], [0.0, 4.0, 0.0]);
}
