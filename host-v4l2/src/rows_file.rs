//! The rows file: a session's raw sensor rows with their stamps, in the order the weld sensor
//! was fed them, for the firmware to replay on a board under QEMU (`run --rows-out`,
//! docs/firmware.md gives the layout byte by byte).
//!
//! All fields little-endian. A 16-byte header, then one record per frame until the end of the
//! file:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `WSRW` |
//! | 4 | 2 | version, 1 |
//! | 6 | 2 | 0 |
//! | 8 | 2 | raw width, px |
//! | 10 | 2 | raw height, rows |
//! | 12 | 4 | 0 |
//!
//! A frame's record: a 24-byte head, then for a fed frame `height` pairs of rows (the left
//! row's `width` bytes, then the right's):
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 1 | 0: rows follow; 1: skipped, no rows (the sensor's `skip_frame` with the status) |
//! | 1 | 1 | bit 0: a timestamp is given; bit 1: a position is given |
//! | 2 | 2 | the skip's wire status bits (0 for a fed frame) |
//! | 4 | 4 | 0 |
//! | 8 | 8 | capture time, µs (u64) |
//! | 16 | 8 | position along the weld, mm (f64) |

use crate::image_io::Grey;
use crate::Error;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use weldstereo_core::sensor::Stamp;
use weldstereo_core::wire::Status;

/// The file's first four bytes.
pub const MAGIC: &[u8; 4] = b"WSRW";
/// The layout's version.
pub const VERSION: u16 = 1;
/// Bytes of the file's header.
pub const HEADER_LEN: usize = 16;
/// Bytes of a frame record's head.
pub const RECORD_LEN: usize = 24;

/// What the sensor was given for one frame.
pub enum Fed<'a> {
    /// The frame's raw rows.
    Rows(&'a Grey, &'a Grey),
    /// No rows: the frame was skipped with this status.
    Skipped(Status),
}

/// A rows file being written.
pub struct RowsWriter {
    out: BufWriter<std::fs::File>,
    path: PathBuf,
    size: (usize, usize),
}

impl RowsWriter {
    /// Create `path` for frames of `size` (width, height).
    pub fn create(path: &Path, size: (usize, usize)) -> Result<Self, Error> {
        let (w, h) = size;
        let (Ok(w16), Ok(h16)) = (u16::try_from(w), u16::try_from(h)) else {
            return Err(Error::file(
                path,
                format!("{w}x{h} frames do not fit the rows file's 16-bit sizes"),
            ));
        };
        let file = std::fs::File::create(path)
            .map_err(|e| Error::file(path, format!("cannot create: {e}")))?;
        let mut me = Self {
            out: BufWriter::new(file),
            path: path.to_path_buf(),
            size,
        };
        let mut head = [0u8; HEADER_LEN];
        head[..4].copy_from_slice(MAGIC);
        head[4..6].copy_from_slice(&VERSION.to_le_bytes());
        head[8..10].copy_from_slice(&w16.to_le_bytes());
        head[10..12].copy_from_slice(&h16.to_le_bytes());
        me.put(&head)?;
        Ok(me)
    }

    /// Append one frame. A fed frame of another size than the file's is written as skipped
    /// with [`Status::BAD_FRAME`], as the sensor skips it.
    pub fn frame(&mut self, stamp: Stamp, fed: Fed<'_>) -> Result<(), Error> {
        let fed = match fed {
            Fed::Rows(l, r) if [l, r].iter().any(|g| (g.width, g.height) != self.size) => {
                Fed::Skipped(Status::BAD_FRAME)
            }
            fed => fed,
        };
        let mut head = [0u8; RECORD_LEN];
        if let Fed::Skipped(status) = fed {
            head[0] = 1;
            head[2..4].copy_from_slice(&status.0.to_le_bytes());
        }
        head[1] =
            u8::from(stamp.timestamp_us.is_some()) | u8::from(stamp.position_mm.is_some()) << 1;
        head[8..16].copy_from_slice(&stamp.timestamp_us.unwrap_or(0).to_le_bytes());
        head[16..24].copy_from_slice(&stamp.position_mm.unwrap_or(0.0).to_le_bytes());
        self.put(&head)?;
        if let Fed::Rows(l, r) = fed {
            for y in 0..self.size.1 {
                self.put(l.row(y))?;
                self.put(r.row(y))?;
            }
        }
        Ok(())
    }

    /// Write what is buffered.
    pub fn finish(mut self) -> Result<(), Error> {
        let path = self.path.clone();
        self.out
            .flush()
            .map_err(|e| Error::file(&path, format!("write failed: {e}")))
    }

    fn put(&mut self, bytes: &[u8]) -> Result<(), Error> {
        let path = &self.path;
        self.out
            .write_all(bytes)
            .map_err(|e| Error::file(path, format!("write failed: {e}")))
    }
}
