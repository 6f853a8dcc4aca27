//! Live cameras behind one small trait, so the retry and pairing logic is tested with fake
//! devices: a lost device (unplugged, EIO) is reported and reopened with back-off.

use super::format::split_side_by_side;
use super::pair::Pairer;
use crate::image_io::Grey;
use crate::Error;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// One grabbed frame: its pixels (or why they are bad) and the driver's timestamp.
pub struct Grab {
    /// The frame as 8-bit grey; an error is a bad frame, the stream goes on.
    pub frame: Result<Grey, Error>,
    /// Capture time, µs.
    pub t_us: u64,
}

/// The device is gone or failing (unplugged, EIO, timed out): reopen it.
#[derive(Debug)]
pub struct Lost(pub String);

/// A capture device.
pub trait Camera: Send {
    /// The next frame.
    fn grab(&mut self) -> Result<Grab, Lost>;
}

impl<C: Camera + ?Sized> Camera for Box<C> {
    fn grab(&mut self) -> Result<Grab, Lost> {
        (**self).grab()
    }
}

/// Opens a camera (again).
pub type Opener<C> = Box<dyn FnMut() -> Result<C, Error> + Send>;

/// Back-off after a loss: 0.1 s, doubling, at most 5 s.
pub fn backoff(attempt: u32) -> Duration {
    Duration::from_millis((100u64 << attempt.min(6)).min(5_000))
}

/// A camera that reopens itself when lost, with back-off, until it is back or `stop` is set.
pub struct Reconnecting<C> {
    open: Opener<C>,
    camera: Option<C>,
    /// Times the device was lost.
    pub losses: usize,
    sleep: fn(Duration),
    report: Box<dyn FnMut(&str) + Send>,
}

impl<C: Camera> Reconnecting<C> {
    /// Open the camera now; a failure here is the caller's error (a wrong path, a missing
    /// device at start).
    pub fn new(mut open: Opener<C>) -> Result<Self, Error> {
        let camera = open()?;
        Ok(Self {
            open,
            camera: Some(camera),
            losses: 0,
            sleep: std::thread::sleep,
            report: Box::new(|m| eprintln!("weldstereo: {m}")),
        })
    }

    /// Replace the sleep and the report (tests).
    pub fn with_hooks(mut self, sleep: fn(Duration), report: Box<dyn FnMut(&str) + Send>) -> Self {
        self.sleep = sleep;
        self.report = report;
        self
    }

    /// The next frame; `None` once `stop` is set while the device is away.
    pub fn grab(&mut self, stop: &AtomicBool) -> Option<Grab> {
        let mut attempt = 0;
        loop {
            if let Some(cam) = &mut self.camera {
                match cam.grab() {
                    Ok(g) => return Some(g),
                    Err(Lost(why)) => {
                        self.losses += 1;
                        (self.report)(&format!("camera lost ({why}); reopening"));
                        self.camera = None;
                    }
                }
            }
            if stop.load(Ordering::Relaxed) {
                return None;
            }
            (self.sleep)(backoff(attempt));
            attempt += 1;
            match (self.open)() {
                Ok(c) => {
                    (self.report)("camera back");
                    self.camera = Some(c);
                }
                Err(e) => (self.report)(&format!(
                    "{e}; retrying in {:.1} s",
                    backoff(attempt).as_secs_f64()
                )),
            }
        }
    }
}

/// A stereo pair: two synchronised sensors, or one side-by-side device.
pub enum Stereo<C> {
    /// Two devices, paired by timestamp.
    Two {
        /// Left camera.
        left: Reconnecting<C>,
        /// Right camera.
        right: Reconnecting<C>,
        /// The pairer.
        pairer: Pairer<Result<Grey, Error>>,
    },
    /// One device delivering left|right.
    SideBySide(Reconnecting<C>),
}

/// A stereo frame pair and its capture time.
pub struct StereoGrab {
    /// Left and right views, or why the frame is bad.
    pub frames: Result<(Grey, Grey), Error>,
    /// Capture time, µs (the left camera's).
    pub t_us: u64,
}

impl<C: Camera> Stereo<C> {
    /// The next stereo pair; `None` once `stop` is set while a device is away.
    pub fn grab(&mut self, stop: &AtomicBool) -> Option<StereoGrab> {
        match self {
            Stereo::SideBySide(cam) => {
                let g = cam.grab(stop)?;
                let frames = g.frame.and_then(|f| split_side_by_side(&f));
                Some(StereoGrab {
                    frames,
                    t_us: g.t_us,
                })
            }
            Stereo::Two {
                left,
                right,
                pairer,
            } => loop {
                let l = left.grab(stop)?;
                let t_us = l.t_us;
                if let Some(pair) = pairer.push_left(l.t_us, l.frame) {
                    return Some(stereo(pair, t_us));
                }
                let r = right.grab(stop)?;
                if let Some(pair) = pairer.push_right(r.t_us, r.frame) {
                    return Some(stereo(pair, t_us));
                }
            },
        }
    }

    /// Frames dropped without a partner (two devices).
    pub fn unmatched(&self) -> usize {
        match self {
            Stereo::Two { pairer, .. } => pairer.unmatched,
            Stereo::SideBySide(_) => 0,
        }
    }
}

fn stereo(pair: (Result<Grey, Error>, Result<Grey, Error>), t_us: u64) -> StereoGrab {
    let frames = match pair {
        (Ok(l), Ok(r)) => Ok((l, r)),
        (Err(e), _) | (_, Err(e)) => Err(e),
    };
    StereoGrab { frames, t_us }
}

/// A frame of `grey` for the pipeline, checked for the size it should have.
pub fn expect_size(g: Grey, size: (usize, usize)) -> Result<Grey, Error> {
    if (g.width, g.height) != size {
        return Err(Error(format!(
            "frame is {}x{}, the calibration is for {}x{}",
            g.width, g.height, size.0, size.1
        )));
    }
    Ok(g)
}
