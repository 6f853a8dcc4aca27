//! The V4L2 source without devices: conversions from recorded buffers, pairing by timestamp,
//! reconnection after a lost device; and, for real, the errors of a missing device or one that
//! is not a capture device.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use weldstereo_host::camera::format::{split_side_by_side, to_grey, Depth, PixelFormat};
use weldstereo_host::camera::live::{Camera, Grab, Lost, Reconnecting, Stereo};
use weldstereo_host::camera::pair::Pairer;
use weldstereo_host::image_io::Grey;
use weldstereo_host::Error;

#[test]
fn recorded_buffers_convert_with_padding_and_every_format() {
    // 3x2 frames with 2 bytes of padding per line.
    let grey = [1, 2, 3, 0xEE, 0xEE, 4, 5, 6, 0xEE, 0xEE];
    let g = to_grey(PixelFormat::Grey, 3, 2, 5, &grey, Depth::Scale).unwrap();
    assert_eq!(g.pixels, [1, 2, 3, 4, 5, 6]);
    let yuyv = [
        10, 128, 20, 128, 30, 128, 0, 0, 40, 99, 50, 99, 60, 99, 0, 0,
    ];
    let g = to_grey(PixelFormat::Yuyv, 3, 2, 8, &yuyv, Depth::Scale).unwrap();
    assert_eq!(g.pixels, [10, 20, 30, 40, 50, 60]);
    let y16: Vec<u8> = [0u16, 0x1234, 0xFFFF, 0x0100]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let g = to_grey(PixelFormat::Y16, 2, 2, 4, &y16, Depth::Scale).unwrap();
    assert_eq!(g.pixels, [0, 0x12, 0xFF, 0x01]);
    let g = to_grey(PixelFormat::Y16, 2, 2, 4, &y16, Depth::Shift(4)).unwrap();
    assert_eq!(g.pixels, [0, 0xFF, 0xFF, 0x10]);
    // A short buffer and an impossible stride are errors, not panics.
    assert!(to_grey(PixelFormat::Grey, 3, 2, 5, &grey[..7], Depth::Scale).is_err());
    assert!(to_grey(PixelFormat::Y10, 3, 2, 5, &grey, Depth::Scale).is_err());
    let odd = Grey {
        width: 3,
        height: 1,
        pixels: vec![0; 3],
    };
    assert!(split_side_by_side(&odd).is_err());
}

#[test]
fn pairing_never_pairs_frames_of_different_instants() {
    // Two 30 fps cameras 0.3 ms apart, each losing frames at random.
    let mut p = Pairer::new(2_000);
    let mut x = 12345u64;
    let mut rnd = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x % 10
    };
    let (mut paired, mut sent) = (0, 0);
    for n in 0..10_000u64 {
        let t = n * 33_333;
        let (l, r) = (rnd() != 0, rnd() != 0);
        sent += l as usize + r as usize;
        for (side, t, keep) in [(0, t, l), (1, t + 300, r)] {
            if !keep {
                continue;
            }
            let got = if side == 0 {
                p.push_left(t, n)
            } else {
                p.push_right(t, n)
            };
            if let Some((a, b)) = got {
                assert_eq!(a, b, "frames {a} and {b} paired");
                paired += 1;
            }
        }
    }
    assert_eq!(p.pairs, paired);
    assert!(paired > 7_000);
    // Every frame is paired, dropped and counted, or still waiting.
    assert!(sent - 2 * paired - p.unmatched <= 8);
}

/// A camera that fails with "EIO" on chosen grabs.
struct Flaky {
    n: u64,
    fail_at: Vec<u64>,
}

impl Camera for Flaky {
    fn grab(&mut self) -> Result<Grab, Lost> {
        self.n += 1;
        if self.fail_at.contains(&self.n) {
            return Err(Lost("Input/output error (os error 5)".into()));
        }
        let frame = Ok(Grey {
            width: 4,
            height: 1,
            pixels: vec![self.n as u8; 4],
        });
        Ok(Grab {
            frame,
            t_us: self.n * 33_333,
        })
    }
}

#[test]
fn a_lost_device_is_reported_and_reopened_with_back_off() {
    let opens = Arc::new(Mutex::new(0));
    let log = Arc::new(Mutex::new(Vec::<String>::new()));
    let (o, l) = (opens.clone(), log.clone());
    let cam = Reconnecting::new(Box::new(move || {
        let mut n = o.lock().unwrap();
        *n += 1;
        // The second open fails (the device is still away), the third works.
        match *n {
            2 => Err(Error("/dev/video0: no such device".into())),
            k => Ok(Flaky {
                n: 10 * k,
                fail_at: vec![13],
            }),
        }
    }))
    .unwrap()
    .with_hooks(
        |_| {},
        Box::new(move |m| l.lock().unwrap().push(m.to_string())),
    );
    let mut sbs = Stereo::SideBySide(cam);
    let stop = AtomicBool::new(false);
    let mut got = Vec::new();
    for _ in 0..6 {
        let g = sbs.grab(&stop).unwrap();
        got.push(g.frames.unwrap().0.pixels[0]);
    }
    // 11, 12, then lost at 13; reopened (third open) from 31.
    assert_eq!(got, [11, 12, 31, 32, 33, 34]);
    assert_eq!(*opens.lock().unwrap(), 3);
    let log = log.lock().unwrap();
    assert!(
        log[0].contains("camera lost") && log[0].contains("os error 5"),
        "{log:?}"
    );
    assert!(
        log[1].contains("no such device") && log[1].contains("retrying"),
        "{log:?}"
    );
    assert_eq!(log[2], "camera back");
    assert_eq!(log.len(), 3);
}

#[test]
fn a_stop_while_the_device_is_away_ends_the_stream() {
    let cam = Reconnecting::new(Box::new(|| {
        Ok(Flaky {
            n: 0,
            fail_at: (1..100).collect(),
        })
    }))
    .unwrap()
    .with_hooks(|_| {}, Box::new(|_| {}));
    let mut sbs = Stereo::SideBySide(cam);
    assert!(sbs.grab(&AtomicBool::new(true)).is_none());
}

#[cfg(feature = "v4l2")]
fn weldstereo(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_weldstereo"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
#[cfg(feature = "v4l2")]
fn missing_and_non_capture_devices_are_named() {
    let d = std::env::temp_dir().join(format!("weldstereo-camera-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    let rig = d.join("rig");
    let synth = weldstereo(&["synth", "--frames", "1", "--out", rig.to_str().unwrap()]);
    assert!(synth.status.success());
    let calib = rig.join("calib.yml");
    let calib = calib.to_str().unwrap();
    let out = d.join("out");
    let out = out.to_str().unwrap();
    let not_a_device = format!("v4l2-sbs:{calib}");
    let cases = [
        (
            "v4l2:/dev/weldstereo-missing0,/dev/video0",
            "/dev/weldstereo-missing0: no such device",
        ),
        ("v4l2-sbs:/dev/null", "/dev/null: not a V4L2 device"),
        (not_a_device.as_str(), "not a V4L2 device"),
        ("v4l2:/dev/video0", "is not v4l2:LEFT,RIGHT"),
    ];
    for (source, needle) in cases {
        let o = weldstereo(&["run", "--source", source, "--calib", calib, "--out", out]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{source}");
        assert!(err.contains(needle), "{source}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
    let o = weldstereo(&["run", "--source", "v4l2-sbs:/dev/null", "--out", out]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("needs --calib"));
    let o = weldstereo(&["devices"]);
    assert!(o.status.success());
}

#[test]
#[cfg(not(feature = "v4l2"))]
fn a_build_without_v4l2_says_how_to_get_it() {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_weldstereo"))
        .arg("devices")
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("--features v4l2"));
}
