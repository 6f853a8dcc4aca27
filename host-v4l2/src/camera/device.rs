//! The thin V4L2 layer (the `v4l` crate): open and check a capture device, negotiate its
//! format, set its controls, stream by mmap. Everything that can be tested without a device
//! lives in the sibling modules.

use super::controls::Setting;
use super::format::{to_grey, Depth, PixelFormat};
use super::live::{Camera, Grab, Lost};
use super::negotiate::{choose, Offer, Want};
use crate::Error;
use std::path::{Path, PathBuf};
use std::time::Duration;
use v4l::buffer::Type;
use v4l::capability::Flags;
use v4l::control::{Control, Value};
use v4l::framesize::FrameSizeEnum;
use v4l::io::traits::CaptureStream;
use v4l::prelude::{Device, MmapStream};
use v4l::video::Capture;
use v4l::FourCC;

/// How long a frame may take before the stream counts as lost.
const FRAME_TIMEOUT: Duration = Duration::from_secs(2);

/// How to open a camera.
#[derive(Clone, Debug)]
pub struct Settings {
    /// Size and format.
    pub want: Want,
    /// Frame rate to ask for.
    pub fps: Option<u32>,
    /// Controls to set after opening (exposure, gain, ...).
    pub controls: Vec<Setting>,
    /// Deep samples to 8 bits.
    pub depth: Depth,
}

/// Open `path` and check it is a video capture device.
fn open_device(path: &Path) -> Result<Device, Error> {
    let dev = Device::with_path(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => Error::file(path, "no such device"),
        _ => Error::file(path, format!("cannot open: {e}")),
    })?;
    let caps = dev
        .query_caps()
        .map_err(|e| Error::file(path, format!("not a V4L2 device ({e})")))?;
    if !caps.capabilities.contains(Flags::VIDEO_CAPTURE) {
        return Err(Error::file(
            path,
            format!("{} is not a video capture device", caps.card),
        ));
    }
    Ok(dev)
}

/// What a device offers.
fn offers(dev: &Device) -> Vec<Offer> {
    let formats = dev.enum_formats().unwrap_or_default();
    formats
        .iter()
        .map(|f| {
            let sizes = dev
                .enum_framesizes(f.fourcc)
                .unwrap_or_default()
                .into_iter()
                .filter_map(|s| match s.size {
                    FrameSizeEnum::Discrete(d) => Some((d.width, d.height)),
                    FrameSizeEnum::Stepwise(_) => None,
                })
                .collect();
            Offer {
                fourcc: f.fourcc.repr,
                sizes,
            }
        })
        .collect()
}

/// A streaming V4L2 capture device.
pub struct V4l2Camera {
    path: PathBuf,
    stream: MmapStream<'static>,
    format: PixelFormat,
    width: usize,
    height: usize,
    stride: usize,
    depth: Depth,
    // Kept open for the stream's lifetime.
    _dev: Device,
}

impl V4l2Camera {
    /// Open, negotiate and start streaming.
    pub fn open(path: &Path, s: &Settings) -> Result<Self, Error> {
        let dev = open_device(path)?;
        let name = path.display().to_string();
        let format = choose(&name, &offers(&dev), s.want)?;
        let mut fmt = dev
            .format()
            .map_err(|e| Error::file(path, format!("cannot read the format: {e}")))?;
        fmt.width = s.want.width;
        fmt.height = s.want.height;
        fmt.fourcc = FourCC::new(&format.fourcc());
        let got = dev
            .set_format(&fmt)
            .map_err(|e| Error::file(path, format!("cannot set the format: {e}")))?;
        if (got.width, got.height, got.fourcc.repr)
            != (s.want.width, s.want.height, format.fourcc())
        {
            return Err(Error::file(
                path,
                format!(
                    "asked for {} {}x{}, the driver set {} {}x{}",
                    format.name(),
                    s.want.width,
                    s.want.height,
                    String::from_utf8_lossy(&got.fourcc.repr),
                    got.width,
                    got.height
                ),
            ));
        }
        if let Some(fps) = s.fps {
            dev.set_params(&v4l::video::capture::Parameters::with_fps(fps))
                .map_err(|e| Error::file(path, format!("cannot set {fps} fps: {e}")))?;
        }
        for c in &s.controls {
            dev.set_control(Control {
                id: c.id,
                value: Value::Integer(c.value),
            })
            .map_err(|e| Error::file(path, format!("control {} = {}: {e}", c.name, c.value)))?;
        }
        let mut stream = MmapStream::with_buffers(&dev, Type::VideoCapture, 4)
            .map_err(|e| Error::file(path, format!("cannot map buffers: {e}")))?;
        stream.set_timeout(FRAME_TIMEOUT);
        Ok(Self {
            path: path.to_path_buf(),
            stream,
            format,
            width: got.width as usize,
            height: got.height as usize,
            stride: got.stride as usize,
            depth: s.depth,
            _dev: dev,
        })
    }
}

impl Camera for V4l2Camera {
    fn grab(&mut self) -> Result<Grab, Lost> {
        let (buf, meta) = self
            .stream
            .next()
            .map_err(|e| Lost(format!("{}: {e}", self.path.display())))?;
        let t_us = meta.timestamp.sec as u64 * 1_000_000 + meta.timestamp.usec as u64;
        let used = buf.get(..meta.bytesused as usize).unwrap_or(buf);
        let frame = to_grey(
            self.format,
            self.width,
            self.height,
            self.stride,
            used,
            self.depth,
        );
        Ok(Grab { frame, t_us })
    }
}

/// `weldstereo devices`: every capture device with its formats and sizes.
pub fn list() -> Vec<String> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir("/dev")
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("video"))
                })
                .collect()
        })
        .unwrap_or_default();
    paths.sort();
    let mut out = Vec::new();
    for p in paths {
        let Ok(dev) = open_device(&p) else { continue };
        let card = dev.query_caps().map(|c| c.card).unwrap_or_default();
        out.push(format!("{}: {card}", p.display()));
        for o in offers(&dev) {
            let name = String::from_utf8_lossy(&o.fourcc).trim_end().to_string();
            let usable = if PixelFormat::from_fourcc(o.fourcc).is_some() {
                ""
            } else {
                " (not taken by weldstereo)"
            };
            let sizes: Vec<String> = o.sizes.iter().map(|(w, h)| format!("{w}x{h}")).collect();
            let sizes = if sizes.is_empty() {
                "any size".into()
            } else {
                sizes.join(" ")
            };
            out.push(format!("  {name}{usable}: {sizes}"));
        }
    }
    out
}
