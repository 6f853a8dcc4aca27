//! Pixel formats a V4L2 device delivers, to the 8-bit grey rows the pipeline takes; and the
//! split of a side-by-side stereo frame.

use crate::image_io::Grey;
use crate::Error;

/// A capture format weldstereo takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelFormat {
    /// `GREY`: 8-bit luma.
    Grey,
    /// `Y10 `: 10-bit luma in the low bits of 16-bit little-endian words.
    Y10,
    /// `Y16 `: 16-bit little-endian luma.
    Y16,
    /// `YUYV`: 4:2:2, luma in every other byte.
    Yuyv,
}

impl PixelFormat {
    /// Every format, in order of preference (grey first: no conversion).
    pub const ALL: [PixelFormat; 4] = [Self::Grey, Self::Y10, Self::Y16, Self::Yuyv];

    /// The V4L2 four-character code.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            Self::Grey => *b"GREY",
            Self::Y10 => *b"Y10 ",
            Self::Y16 => *b"Y16 ",
            Self::Yuyv => *b"YUYV",
        }
    }

    /// The format of a four-character code, if weldstereo takes it.
    ///
    /// ```
    /// use weldstereo_host::camera::format::PixelFormat;
    /// assert_eq!(PixelFormat::from_fourcc(*b"YUYV"), Some(PixelFormat::Yuyv));
    /// assert_eq!(PixelFormat::from_fourcc(*b"MJPG"), None);
    /// ```
    pub fn from_fourcc(code: [u8; 4]) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.fourcc() == code)
    }

    /// Bytes per pixel in the buffer.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Grey => 1,
            _ => 2,
        }
    }

    /// Significant bits per sample.
    pub fn bits(self) -> u32 {
        match self {
            Self::Grey | Self::Yuyv => 8,
            Self::Y10 => 10,
            Self::Y16 => 16,
        }
    }

    /// The name as V4L2 spells it, for messages.
    pub fn name(self) -> String {
        String::from_utf8_lossy(&self.fourcc())
            .trim_end()
            .to_string()
    }
}

/// How samples deeper than 8 bits become 8-bit grey.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Depth {
    /// The top 8 of the significant bits (`Y10 >> 2`, `Y16 >> 8`).
    Scale,
    /// Bits `shift..shift + 8`, saturating above: the arc is bright, and the bead's detail
    /// may sit in the low bits of a 10-bit sensor exposed for the pool.
    Shift(u32),
}

/// One frame's buffer as 8-bit grey. `stride` is the buffer's bytes per line (V4L2's
/// `bytesperline`; at least `width` times the bytes per pixel).
///
/// ```
/// use weldstereo_host::camera::format::{to_grey, Depth, PixelFormat};
/// // Y10 samples 0, 1023 and 512, in 16-bit little-endian words.
/// let buf = [0, 0, 0xFF, 0x03, 0x00, 0x02];
/// let g = to_grey(PixelFormat::Y10, 3, 1, 6, &buf, Depth::Scale).unwrap();
/// assert_eq!(g.pixels, [0, 255, 128]);
/// let g = to_grey(PixelFormat::Y10, 3, 1, 6, &buf, Depth::Shift(0)).unwrap();
/// assert_eq!(g.pixels, [0, 255, 255]);
/// ```
pub fn to_grey(
    format: PixelFormat,
    width: usize,
    height: usize,
    stride: usize,
    buf: &[u8],
    depth: Depth,
) -> Result<Grey, Error> {
    let line = width * format.bytes_per_pixel();
    if width == 0 || height == 0 || stride < line {
        return Err(Error(format!(
            "{}: {width}x{height} with {stride} bytes per line is not a frame",
            format.name()
        )));
    }
    let need = stride * (height - 1) + line;
    if buf.len() < need {
        return Err(Error(format!(
            "{} {width}x{height}: buffer of {} bytes, {need} needed",
            format.name(),
            buf.len()
        )));
    }
    let shift = match depth {
        Depth::Scale => format.bits().saturating_sub(8),
        Depth::Shift(s) => s.min(8),
    };
    let mut pixels = Vec::with_capacity(width * height);
    for row in buf.chunks(stride).take(height) {
        let row = row.get(..line).unwrap_or(&[]);
        match format {
            PixelFormat::Grey => pixels.extend_from_slice(row),
            PixelFormat::Yuyv => pixels.extend(row.iter().step_by(2)),
            PixelFormat::Y10 | PixelFormat::Y16 => pixels.extend(row.chunks_exact(2).map(|w| {
                let v = u16::from_le_bytes([w[0], w[1]]) >> shift;
                v.min(255) as u8
            })),
        }
    }
    Ok(Grey {
        width,
        height,
        pixels,
    })
}

/// The left and right halves of a side-by-side stereo frame.
///
/// ```
/// use weldstereo_host::{camera::format::split_side_by_side, image_io::Grey};
/// let sbs = Grey { width: 4, height: 1, pixels: vec![1, 2, 3, 4] };
/// let (l, r) = split_side_by_side(&sbs).unwrap();
/// assert_eq!((l.pixels, r.pixels), (vec![1, 2], vec![3, 4]));
/// ```
pub fn split_side_by_side(frame: &Grey) -> Result<(Grey, Grey), Error> {
    if !frame.width.is_multiple_of(2) || frame.width == 0 {
        return Err(Error(format!(
            "side-by-side frame {} px wide: not two equal halves",
            frame.width
        )));
    }
    let half = frame.width / 2;
    let (mut l, mut r) = (
        Vec::with_capacity(half * frame.height),
        Vec::with_capacity(half * frame.height),
    );
    for row in frame.pixels.chunks_exact(frame.width) {
        let (a, b) = row.split_at(half);
        l.extend_from_slice(a);
        r.extend_from_slice(b);
    }
    let g = |pixels| Grey {
        width: half,
        height: frame.height,
        pixels,
    };
    Ok((g(l), g(r)))
}
