//! The sensor image: what a board needs at boot (the geometry, both remap tables, the matcher,
//! weld and spec settings) as one versioned, checksummed, little-endian binary that parses
//! without allocating. `weldstereo calib export` writes one and `weldstereo calib show-image`
//! prints it; `docs/sensor-image.md` gives the layout byte by byte.
//!
//! ## Layout
//! A 16-byte header, then tagged sections:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `WSSI` ([`MAGIC`]) |
//! | 4 | 2 | format major version ([`VERSION_MAJOR`]) |
//! | 6 | 2 | format minor version |
//! | 8 | 4 | total length in bytes, header included, a multiple of 4 |
//! | 12 | 4 | CRC-32/ISO-HDLC of bytes `0..12` then `16..length` |
//!
//! A section is a `u16` tag ([`tag`]), a `u16` reserved (0), a `u32` payload length, the
//! payload, then zeros to the next multiple of 4. [`tag::GEOMETRY`] has a fixed layout
//! ([`GEOMETRY_LEN`] bytes), the tables are `i16` arrays, and the settings sections hold
//! records: a `u16` key, a `u8` [`kind`], a `u8` value length, the value, zeros to a multiple
//! of 4. Bytes after `length` (the rest of a flash partition) are ignored.
//!
//! ## Versioning
//! - A reader refuses another major version ([`ImageError::Version`]) and reads any minor.
//! - A minor version may add sections, record keys and fields at the end of a fixed section;
//!   older readers skip them. A key added later has a default in the readers that know it;
//!   every key of 1.0 must be present.
//! - Bit 15 of a tag or key ([`MUST_UNDERSTAND`]) says that a reader that does not know it
//!   must refuse the image; unknown tags and keys without it are skipped.
//!
//! ## Validation
//! [`SensorImage::parse`] checks the header, the checksum, every section's bounds, the table
//! sizes against the shape, every float for finiteness and every value for its range, and
//! hands the matcher and the spec settings to the core's own checks. Each failure is an
//! [`ImageError`]; no input can make it panic. The writer ([`write()`]) checks nothing but the
//! buffer: [`SensorImageParts::check`] applies the parser's checks before writing.
//!
//! ```
//! use weldstereo_core::rectify::TableShape;
//! use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
//!
//! let shape = TableShape { width: 64, height: 48, step_log2: 4 };
//! let left = vec![0i16; shape.entries()];
//! let right = vec![-64i16; shape.entries()]; // every source 1 px up and left
//! let parts = SensorImageParts::new(Geometry::parallel(shape, 500.0, 60.0), &left, &right);
//! parts.check().unwrap();
//! let mut bytes = vec![0u8; image::encoded_len(&parts).unwrap()];
//! image::write(&parts, &mut bytes).unwrap();
//!
//! let img = SensorImage::parse(&bytes).unwrap();
//! assert_eq!(img.geometry(), &parts.geometry);
//! let mut nodes = [0i16; 2 * 5 * 4];
//! let table = img.right_table_into(&mut nodes).unwrap();
//! assert_eq!(table.source(0, 0), Some((-256, -256)));
//! let cfg = img.stereo_config(32); // the sensor picks the disparities
//! assert_eq!((cfg.width, cfg.num_disparities), (64, 32));
//!
//! bytes[100] ^= 1;
//! assert!(matches!(SensorImage::parse(&bytes), Err(image::ImageError::Checksum { .. })));
//! ```

//!
//! ## Booting the weld sensor
//! A board needs nothing but the image: parse it, take the tables in place (aligned flash) or
//! copy them into RAM, build the configuration with [`SensorConfig::from_image`] (the one
//! `weldstereo run` builds for the same calibration and options), size the memory with
//! [`SensorConfig::memory`], and build the [`WeldSensor`](super::WeldSensor). Every step's
//! failure is typed. A board uses static buffers where this example allocates.
//!
//! ```
//! use weldstereo_core::sensor::image::SensorImage;
//! use weldstereo_core::sensor::{FrameKind, SensorConfig, Stamp, WeldSensor};
//! use weldstereo_core::wire::Profile;
//! # use weldstereo_core::rectify::TableShape;
//! # use weldstereo_core::sensor::image::{self, Geometry, ImageError, SensorImageParts};
//! # use weldstereo_core::sensor::SensorError;
//! # #[derive(Debug)]
//! # enum Fail { Image(ImageError), Sensor(SensorError), Row(weldstereo_core::RowError), Wire(weldstereo_core::wire::Error) }
//! # impl From<ImageError> for Fail { fn from(e: ImageError) -> Self { Self::Image(e) } }
//! # impl From<SensorError> for Fail { fn from(e: SensorError) -> Self { Self::Sensor(e) } }
//! # impl From<weldstereo_core::RowError> for Fail { fn from(e: weldstereo_core::RowError) -> Self { Self::Row(e) } }
//! # impl From<weldstereo_core::wire::Error> for Fail { fn from(e: weldstereo_core::wire::Error) -> Self { Self::Wire(e) } }
//! # let shape = TableShape { width: 320, height: 240, step_log2: 4 };
//! # let nodes = vec![0i16; shape.entries()];
//! # let parts = SensorImageParts::new(Geometry::parallel(shape, 400.0, 50.0), &nodes, &nodes);
//! # let mut words = vec![0u32; image::encoded_len(&parts).unwrap() / 4];
//! # let flash: &mut [u8] = bytemuck::cast_slice_mut(&mut words);
//! # image::write(&parts, flash).unwrap();
//! // `flash`: the partition `weldstereo calib export` wrote.
//! let img = SensorImage::parse(flash)?;
//! let cfg = SensorConfig::from_image(&img)?;
//! // The largest tables the board takes: 320x240 at 16 px, 21 x 16 nodes of (dx, dy).
//! const MAX_ENTRIES: usize = 2 * 21 * 16;
//! let (mut left_nodes, mut right_nodes) = ([0i16; MAX_ENTRIES], [0i16; MAX_ENTRIES]);
//! let left = match img.left_table() {
//!     Ok(in_place) => in_place, // aligned flash on a little-endian core
//!     Err(_) => img.left_table_into(&mut left_nodes)?,
//! };
//! let right = img.right_table_into(&mut right_nodes)?; // copied into RAM
//! let memory = cfg.memory(&left, &right)?;
//! let mut arena = vec![0u64; memory.arena_words()];
//! let mut sensor = WeldSensor::new(cfg, left, right, &mut arena)?;
//!
//! // Each frame: the raw rows as the cameras give them, then the wire message.
//! let row = [0u8; 320];
//! let mut frame = sensor.start_frame(Stamp { timestamp_us: Some(0), position_mm: None });
//! for _ in 0..cfg.raw_size.1 {
//!     frame.push_row(&row, &row)?;
//! }
//! // A frame's report leaves `latency_frames()` frames later (the centred median), or at
//! // the stream's end.
//! assert!(frame.finish().is_none() && sensor.latency_frames() > 0);
//! let report = sensor.flush().unwrap();
//! assert_eq!(report.kind, FrameKind::Locking); // a blank frame: no plate yet
//! let mut message = [0u8; Profile::MAX_LEN];
//! let n = report.profile.encode(&mut message)?;
//! assert!(n > 0);
//! # Ok::<(), Fail>(())
//! ```

use core::fmt;

use crate::aggregate::Aggregation;
use crate::census::{AbsDiff, CensusConfig};
use crate::disparity::Subpixel;
use crate::error::ConfigError;
use crate::geometry::Reprojection;
use crate::pipeline::StereoConfig;
use crate::profile::levels::Level as GreyLevel;
use crate::profile::section::{Pinhole, SectionConfig};
use crate::profile::smooth::SMOOTH_MAX;
use crate::quality::{Joint, Level, Rules, SpecError, SpecSource, Standard, Tolerance};
use crate::rectify::{RectifyConfig, RemapTable, TableShape};

use super::band::Band;
use super::{SensorConfig, WORKING_RANGE_MM};

/// First four bytes of every sensor image.
pub const MAGIC: [u8; 4] = *b"WSSI";
/// Format major version this code reads and writes.
pub const VERSION_MAJOR: u16 = 1;
/// Format minor version this code writes.
pub const VERSION_MINOR: u16 = 1;
/// Bytes of the header.
pub const HEADER_LEN: usize = 16;
/// Bytes of a section's header: tag, reserved, payload length.
pub const SECTION_HEADER_LEN: usize = 8;
/// Bytes of a record's header: key, kind, value length.
pub const RECORD_HEADER_LEN: usize = 4;
/// Bit of a section tag or record key: a reader that does not know the tag or key must refuse
/// the image rather than skip it.
pub const MUST_UNDERSTAND: u16 = 0x8000;
/// Payload bytes of [`tag::GEOMETRY`] in this version (later minors may append fields).
pub const GEOMETRY_LEN: usize = 180;

/// Sections and records start on multiples of this many bytes.
const ALIGN: usize = 4;
/// The checksum: CRC-32/ISO-HDLC (the Ethernet and zlib CRC), as the UART framing's.
const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

pub mod tag {
    //! Section tags of format 1.

    /// Sizes, rectification and camera: a fixed layout of
    /// [`GEOMETRY_LEN`](super::GEOMETRY_LEN) bytes. Required.
    pub const GEOMETRY: u16 = 0x0001;
    /// The left camera's remap table: `TableShape::entries` `i16` node offsets, 1/64 px.
    /// Required.
    pub const LEFT_TABLE: u16 = 0x0002;
    /// The right camera's remap table, as [`LEFT_TABLE`]. Required.
    pub const RIGHT_TABLE: u16 = 0x0003;
    /// The matcher's settings (records). Required.
    pub const MATCHER: u16 = 0x0010;
    /// The weld's settings (records). Required.
    pub const WELD: u16 = 0x0011;
    /// The weld spec (records). Optional: without it profiles are not judged.
    pub const SPEC: u16 = 0x0012;

    /// Every tag this version knows.
    pub const ALL: [u16; 6] = [GEOMETRY, LEFT_TABLE, RIGHT_TABLE, MATCHER, WELD, SPEC];

    /// The section's name; `None` for a tag this version does not know.
    ///
    /// ```
    /// use weldstereo_core::sensor::image::tag;
    /// assert_eq!(tag::name(tag::WELD), Some("weld"));
    /// assert_eq!(tag::name(0x7777), None);
    /// ```
    pub const fn name(tag: u16) -> Option<&'static str> {
        match tag {
            GEOMETRY => Some("geometry"),
            LEFT_TABLE => Some("left_table"),
            RIGHT_TABLE => Some("right_table"),
            MATCHER => Some("matcher"),
            WELD => Some("weld"),
            SPEC => Some("spec"),
            _ => None,
        }
    }
}

pub mod kind {
    //! Kinds of a record's value, and the value length each has.

    /// Not set (an optional value left out): 0 bytes.
    pub const NONE: u8 = 0;
    /// `0` or `1`: 1 byte.
    pub const BOOL: u8 = 1;
    /// `u32`: 4 bytes.
    pub const U32: u8 = 2;
    /// `f32`: 4 bytes.
    pub const F32: u8 = 3;
    /// `f64`: 8 bytes.
    pub const F64: u8 = 4;
    /// Three `f32` (a tolerance: nominal, minus, plus): 12 bytes.
    pub const F32X3: u8 = 5;
}

/// Why bytes are not a sensor image this reader can use, or an image could not be written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ImageError {
    /// The first four bytes are not [`MAGIC`] (erased flash, another file).
    BadMagic,
    /// A format major version this reader does not read.
    Version {
        /// The image's major version.
        found: u16,
    },
    /// The bytes end before the header or the length the header gives.
    Truncated {
        /// Bytes the image needs.
        needed: usize,
        /// Bytes there are.
        available: usize,
    },
    /// The header's length is shorter than the header or not a multiple of 4.
    Length {
        /// The header's length.
        length: u32,
    },
    /// The checksum does not match the contents: the image is corrupt.
    Checksum {
        /// The checksum in the header.
        expected: u32,
        /// The checksum of the contents.
        found: u32,
    },
    /// A section's header or payload runs past the end of the image.
    SectionOverrun {
        /// The section's tag.
        tag: u16,
    },
    /// A section appears twice.
    DuplicateSection {
        /// The section's tag.
        tag: u16,
    },
    /// A section marked [`MUST_UNDERSTAND`] that this reader does not know.
    UnknownSection {
        /// The section's tag.
        tag: u16,
    },
    /// A required section is missing.
    MissingSection {
        /// The section's tag.
        tag: u16,
    },
    /// A section's payload is malformed: shorter than its fixed layout, or a record runs past
    /// its end.
    BadSection {
        /// The section's tag.
        tag: u16,
    },
    /// A remap table's size does not match the geometry's table shape.
    TableSize {
        /// The table's tag.
        tag: u16,
        /// Bytes the shape needs (`2 * entries`).
        expected: usize,
        /// Bytes the section has.
        found: usize,
    },
    /// A record key marked [`MUST_UNDERSTAND`] that this reader does not know.
    UnknownKey {
        /// The section's tag.
        tag: u16,
        /// The record's key.
        key: u16,
    },
    /// A record key appears twice in its section.
    DuplicateKey {
        /// The section's tag.
        tag: u16,
        /// The record's key.
        key: u16,
    },
    /// A record every image of this major version has is missing.
    MissingKey {
        /// The setting, `section.key`.
        field: &'static str,
    },
    /// A record's kind or value length is not the one its key takes.
    KeyType {
        /// The setting, `section.key`.
        field: &'static str,
        /// The record's [`kind`].
        kind: u8,
        /// The record's value length.
        len: u8,
    },
    /// A float is NaN or infinite.
    NotFinite {
        /// The value, `section.field`.
        field: &'static str,
    },
    /// A value outside its range (or an unknown code of an enumeration).
    OutOfRange {
        /// The value, `section.field`.
        field: &'static str,
    },
    /// The geometry or a table is one the rectifier refuses.
    Geometry(ConfigError),
    /// The matcher settings are ones the matcher refuses.
    Matcher(ConfigError),
    /// The spec is one the quality rules refuse.
    Spec(SpecError),
    /// The output buffer is too small.
    BufferTooSmall {
        /// Bytes (for tables: entries) needed.
        needed: usize,
    },
    /// A size does not fit the format's 32 bits.
    TooLarge,
    /// The table's bytes are not 2-byte aligned in memory, or the target is big-endian: copy
    /// them with [`SensorImage::left_table_into`] instead.
    Unaligned,
    /// Settings that each parse but do not fit together, or that the weld sensor cannot take
    /// ([`SensorConfig::from_image`]).
    Mismatch {
        /// The setting, `section.key`.
        field: &'static str,
    },
}

/// A tag by name where it has one.
struct TagName(u16);

impl fmt::Display for TagName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match tag::name(self.0) {
            Some(name) => f.write_str(name),
            None => write!(f, "{:#06x}", self.0),
        }
    }
}

impl fmt::Display for ImageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::BadMagic => f.write_str("not a weldstereo sensor image (bad magic)"),
            Self::Version { found } => write!(
                f,
                "sensor image format version {found}; this reader reads version {VERSION_MAJOR}"
            ),
            Self::Truncated { needed, available } => {
                write!(f, "truncated: {available} of {needed} bytes")
            }
            Self::Length { length } => write!(
                f,
                "header length {length} is not a multiple of 4 of at least {HEADER_LEN}"
            ),
            Self::Checksum { expected, found } => write!(
                f,
                "checksum mismatch (header {expected:#010x}, contents {found:#010x}): the image is corrupt"
            ),
            Self::SectionOverrun { tag } => {
                write!(f, "section {} runs past the end of the image", TagName(tag))
            }
            Self::DuplicateSection { tag } => {
                write!(f, "section {} appears twice", TagName(tag))
            }
            Self::UnknownSection { tag } => write!(
                f,
                "section {tag:#06x} must be understood but this reader does not know it"
            ),
            Self::MissingSection { tag } => write!(f, "section {} is missing", TagName(tag)),
            Self::BadSection { tag } => write!(
                f,
                "section {} is malformed (too short, or a record runs past its end)",
                TagName(tag)
            ),
            Self::TableSize {
                tag,
                expected,
                found,
            } => write!(
                f,
                "{}: {found} bytes, the table shape needs {expected}",
                TagName(tag)
            ),
            Self::UnknownKey { tag, key } => write!(
                f,
                "{}: key {key:#06x} must be understood but this reader does not know it",
                TagName(tag)
            ),
            Self::DuplicateKey { tag, key } => {
                write!(f, "{}: key {key:#06x} appears twice", TagName(tag))
            }
            Self::MissingKey { field } => write!(f, "{field}: missing"),
            Self::KeyType { field, kind, len } => {
                write!(f, "{field}: a value of kind {kind}, {len} bytes, is not its type")
            }
            Self::NotFinite { field } => write!(f, "{field}: not a finite number"),
            Self::OutOfRange { field } => write!(f, "{field}: out of range"),
            Self::Geometry(e) => write!(f, "geometry: {e}"),
            Self::Matcher(e) => write!(f, "matcher: {e}"),
            Self::Spec(e) => write!(f, "spec: {e}"),
            Self::BufferTooSmall { needed } => {
                write!(f, "output buffer too small ({needed} needed)")
            }
            Self::TooLarge => f.write_str("a size does not fit the format's 32 bits"),
            Self::Unaligned => f.write_str(
                "table bytes not 2-byte aligned (or a big-endian target): copy them instead",
            ),
            Self::Mismatch { field } => write!(
                f,
                "{field}: does not fit the image's other settings or the weld sensor"
            ),
        }
    }
}

#[cfg(feature = "std")]
extern crate std;
#[cfg(feature = "std")]
impl std::error::Error for ImageError {}

// ---------------------------------------------------------------------------------------------
// The settings.

/// The cameras as the board sees them: sizes, the remap table shape, the rectification's `Q`
/// and the rectified left camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    /// Raw sensor width, px.
    pub raw_width: usize,
    /// Raw sensor height, px.
    pub raw_height: usize,
    /// The rectified image's size and the remap tables' grid step.
    pub shape: TableShape,
    /// The rectification's disparity-to-depth matrix `Q`, row-major (OpenCV's:
    /// `[X Y Z W] = Q [u v d 1]`, in the calibration's unit, mm).
    pub q: [[f64; 4]; 4],
    /// Rectified focal length, px.
    pub focal_px: f64,
    /// Baseline, mm (the calibration's unit).
    pub baseline_mm: f64,
    /// The rectified left camera (focal length and principal point, px).
    pub camera: Pinhole,
}

impl Geometry {
    /// An ideal parallel rig: rectified images the raw size, each view's principal point at its
    /// centre, so identity tables (all zeros) rectify it.
    ///
    /// ```
    /// use weldstereo_core::rectify::TableShape;
    /// use weldstereo_core::sensor::image::Geometry;
    /// let g = Geometry::parallel(TableShape { width: 640, height: 480, step_log2: 4 }, 800.0, 60.0);
    /// let p = g.reprojection().unwrap().point(319.5, 239.5, 8.0).unwrap();
    /// assert!((p.z - 800.0 * 60.0 / 8.0).abs() < 0.01); // f32 arithmetic
    /// ```
    pub fn parallel(shape: TableShape, focal_px: f64, baseline_mm: f64) -> Self {
        let cx = (shape.width as f64 - 1.0) / 2.0;
        let cy = (shape.height as f64 - 1.0) / 2.0;
        Self {
            raw_width: shape.width,
            raw_height: shape.height,
            shape,
            q: [
                [1.0, 0.0, 0.0, -cx],
                [0.0, 1.0, 0.0, -cy],
                [0.0, 0.0, 0.0, focal_px],
                [0.0, 0.0, 1.0 / baseline_mm, 0.0],
            ],
            focal_px,
            baseline_mm,
            camera: Pinhole {
                f: focal_px as f32,
                cx: cx as f32,
                cy: cy as f32,
            },
        }
    }

    /// The rectifier's configuration: the raw size and the ring limit `max_ring_rows`.
    ///
    /// ```
    /// use weldstereo_core::rectify::TableShape;
    /// use weldstereo_core::sensor::image::Geometry;
    /// let g = Geometry::parallel(TableShape { width: 64, height: 48, step_log2: 4 }, 100.0, 50.0);
    /// assert_eq!(g.rectify_config(32).raw_height, 48);
    /// ```
    pub fn rectify_config(&self, max_ring_rows: usize) -> RectifyConfig {
        RectifyConfig {
            raw_width: self.raw_width,
            raw_height: self.raw_height,
            max_ring_rows,
        }
    }

    /// Disparity to 3D through [`q`](Self::q).
    ///
    /// ```
    /// use weldstereo_core::rectify::TableShape;
    /// use weldstereo_core::sensor::image::Geometry;
    /// let mut g = Geometry::parallel(TableShape { width: 64, height: 48, step_log2: 4 }, 100.0, 50.0);
    /// assert!(g.reprojection().is_ok());
    /// g.q[3][2] = 0.0;
    /// assert!(g.reprojection().is_err());
    /// ```
    pub fn reprojection(&self) -> Result<Reprojection, ConfigError> {
        Reprojection::new(self.q)
    }

    /// The checks [`SensorImage::parse`] applies: sizes the rectifier takes, finite numbers, a
    /// usable `Q`, a positive focal length and baseline.
    ///
    /// ```
    /// use weldstereo_core::rectify::TableShape;
    /// use weldstereo_core::sensor::image::{Geometry, ImageError};
    /// let mut g = Geometry::parallel(TableShape { width: 64, height: 48, step_log2: 4 }, 100.0, 50.0);
    /// assert_eq!(g.check(), Ok(()));
    /// g.q[1][3] = f64::NAN;
    /// assert_eq!(g.check(), Err(ImageError::NotFinite { field: "geometry.q" }));
    /// ```
    pub fn check(&self) -> Result<(), ImageError> {
        range(self.raw_width >= 2, "geometry.raw_width")?;
        range(self.raw_height >= 2, "geometry.raw_height")?;
        self.shape.validate().map_err(ImageError::Geometry)?;
        finite(self.q.iter().flatten().all(|v| v.is_finite()), "geometry.q")?;
        range(self.q[3][2] != 0.0, "geometry.q")?;
        finite(self.focal_px.is_finite(), "geometry.focal_px")?;
        range(self.focal_px > 0.0, "geometry.focal_px")?;
        finite(self.baseline_mm.is_finite(), "geometry.baseline_mm")?;
        range(self.baseline_mm > 0.0, "geometry.baseline_mm")?;
        let c = self.camera;
        finite(
            c.f.is_finite() && c.cx.is_finite() && c.cy.is_finite(),
            "geometry.camera",
        )?;
        range(c.f > 0.0, "geometry.camera")
    }

    fn encode(&self, w: &mut ImageWriter<'_>) -> Result<(), ImageError> {
        let start = w.open(tag::GEOMETRY)?;
        for v in [
            self.raw_width,
            self.raw_height,
            self.shape.width,
            self.shape.height,
        ] {
            w.put(
                &u32::try_from(v)
                    .map_err(|_| ImageError::TooLarge)?
                    .to_le_bytes(),
            )?;
        }
        w.put(&[self.shape.step_log2, 0, 0, 0, 0, 0, 0, 0])?;
        for v in self.q.iter().flatten() {
            w.put(&v.to_le_bytes())?;
        }
        w.put(&self.focal_px.to_le_bytes())?;
        w.put(&self.baseline_mm.to_le_bytes())?;
        for v in [self.camera.f, self.camera.cx, self.camera.cy] {
            w.put(&v.to_le_bytes())?;
        }
        w.close(start)
    }

    fn decode(payload: &[u8]) -> Result<Self, ImageError> {
        let bad = ImageError::BadSection { tag: tag::GEOMETRY };
        if payload.len() < GEOMETRY_LEN {
            return Err(bad);
        }
        let size = |at: usize, field| {
            let v = le_u32(payload, at).ok_or(bad)?;
            usize::try_from(v).map_err(|_| ImageError::OutOfRange { field })
        };
        let f64_at = |at: usize| le_f64(payload, at).ok_or(bad);
        let f32_at = |at: usize| le_f32(payload, at).ok_or(bad);
        let mut q = [[0.0; 4]; 4];
        for (i, v) in q.iter_mut().flatten().enumerate() {
            *v = f64_at(24 + 8 * i)?;
        }
        let g = Self {
            raw_width: size(0, "geometry.raw_width")?,
            raw_height: size(4, "geometry.raw_height")?,
            shape: TableShape {
                width: size(8, "geometry.rect_width")?,
                height: size(12, "geometry.rect_height")?,
                step_log2: payload.get(16).copied().ok_or(bad)?,
            },
            q,
            focal_px: f64_at(152)?,
            baseline_mm: f64_at(160)?,
            camera: Pinhole {
                f: f32_at(168)?,
                cx: f32_at(172)?,
                cy: f32_at(176)?,
            },
        };
        g.check()?;
        Ok(g)
    }
}

/// The matcher's settings: every [`StereoConfig`] field but the width (the rectified width)
/// and the disparities searched (the sensor's band, found at lock-on).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MatcherSettings {
    /// Smallest disparity searched, px.
    pub min_disparity: u16,
    /// Census window.
    pub census: CensusConfig,
    /// Intensity term added to the Hamming cost.
    pub intensity: AbsDiff,
    /// Aggregation mode.
    pub aggregation: Aggregation,
    /// Uniqueness ratio, percent (0 disables).
    pub uniqueness_percent: u8,
    /// Left-right consistency tolerance, px (`None` disables).
    pub lr_max_diff: Option<u16>,
    /// Subpixel refinement.
    pub subpixel: Subpixel,
    /// Streaming 3x3 median on the output.
    pub median: bool,
    /// Per-pixel validity masks.
    pub validity: bool,
    /// Grey level from which a pixel is glare and not matched (`None` disables).
    pub glare: Option<u8>,
    /// Leave pixels whose disparity range does not fit in the image invalid.
    pub full_range: bool,
    /// Fill occluded pixels from the background beside them.
    pub fill_occlusions: bool,
}

impl MatcherSettings {
    /// The settings of `cfg` (its width and disparities left out).
    ///
    /// ```
    /// use weldstereo_core::sensor::image::MatcherSettings;
    /// use weldstereo_core::StereoConfig;
    /// let cfg = StereoConfig::local(640, 64);
    /// assert_eq!(MatcherSettings::from_config(&cfg).config(640, 64), cfg);
    /// ```
    pub const fn from_config(cfg: &StereoConfig) -> Self {
        Self {
            min_disparity: cfg.min_disparity,
            census: cfg.census,
            intensity: cfg.intensity,
            aggregation: cfg.aggregation,
            uniqueness_percent: cfg.uniqueness_percent,
            lr_max_diff: cfg.lr_max_diff,
            subpixel: cfg.subpixel,
            median: cfg.median,
            validity: cfg.validity,
            glare: cfg.glare,
            full_range: cfg.full_range,
            fill_occlusions: cfg.fill_occlusions,
        }
    }

    /// The matcher's configuration for images `width` wide searching `num_disparities`.
    ///
    /// ```
    /// use weldstereo_core::sensor::image::MatcherSettings;
    /// let cfg = MatcherSettings::default().config(320, 48);
    /// assert_eq!((cfg.width, cfg.num_disparities), (320, 48));
    /// ```
    pub const fn config(&self, width: usize, num_disparities: u16) -> StereoConfig {
        StereoConfig {
            width,
            min_disparity: self.min_disparity,
            num_disparities,
            census: self.census,
            intensity: self.intensity,
            aggregation: self.aggregation,
            uniqueness_percent: self.uniqueness_percent,
            lr_max_diff: self.lr_max_diff,
            subpixel: self.subpixel,
            median: self.median,
            validity: self.validity,
            glare: self.glare,
            full_range: self.full_range,
            fill_occlusions: self.fill_occlusions,
        }
    }

    /// The matcher's own checks for images `width` wide (with one disparity: the rest depends
    /// on the band).
    ///
    /// ```
    /// use weldstereo_core::sensor::image::{ImageError, MatcherSettings};
    /// let mut m = MatcherSettings::default();
    /// assert_eq!(m.check(640), Ok(()));
    /// m.uniqueness_percent = 100;
    /// assert!(matches!(m.check(640), Err(ImageError::Matcher(_))));
    /// ```
    pub fn check(&self, width: usize) -> Result<(), ImageError> {
        self.config(width, 1)
            .validate()
            .map_err(ImageError::Matcher)
    }

    fn encode(&self, w: &mut ImageWriter<'_>) -> Result<(), ImageError> {
        let start = w.open(tag::MATCHER)?;
        let u = |v: u8| Value::U32(u32::from(v));
        w.record(M_MIN_DISPARITY, Value::U32(u32::from(self.min_disparity)))?;
        w.record(M_CENSUS_WIDTH, u(self.census.width))?;
        w.record(M_CENSUS_HEIGHT, u(self.census.height))?;
        w.record(M_CENSUS_SYMMETRIC, Value::Bool(self.census.symmetric))?;
        w.record(M_INTENSITY_SHIFT, u(self.intensity.shift))?;
        w.record(M_INTENSITY_CAP, u(self.intensity.cap))?;
        match self.aggregation {
            Aggregation::Local { width, height } => {
                w.record(M_AGGREGATION, Value::U32(AGGREGATION_LOCAL))?;
                w.record(M_BOX_WIDTH, u(width))?;
                w.record(M_BOX_HEIGHT, u(height))?;
            }
            Aggregation::Sgm {
                p1,
                p2,
                gamma,
                from_right,
            } => {
                w.record(M_AGGREGATION, Value::U32(AGGREGATION_SGM))?;
                w.record(M_SGM_P1, Value::U32(u32::from(p1)))?;
                w.record(M_SGM_P2, Value::U32(u32::from(p2)))?;
                w.record(M_SGM_GAMMA, u(gamma))?;
                w.record(M_SGM_FROM_RIGHT, Value::Bool(from_right))?;
            }
        }
        w.record(M_UNIQUENESS, u(self.uniqueness_percent))?;
        let lr = self.lr_max_diff.map(u32::from);
        w.record(M_LR_MAX_DIFF, lr.map_or(Value::None, Value::U32))?;
        let subpixel = match self.subpixel {
            Subpixel::None => 0,
            Subpixel::Parabolic => 1,
            Subpixel::Equiangular => 2,
        };
        w.record(M_SUBPIXEL, Value::U32(subpixel))?;
        w.record(M_MEDIAN, Value::Bool(self.median))?;
        w.record(M_VALIDITY, Value::Bool(self.validity))?;
        let glare = self.glare.map(u32::from);
        w.record(M_GLARE, glare.map_or(Value::None, Value::U32))?;
        w.record(M_FULL_RANGE, Value::Bool(self.full_range))?;
        w.record(M_FILL_OCCLUSIONS, Value::Bool(self.fill_occlusions))?;
        w.close(start)
    }

    fn decode(payload: &[u8], width: usize) -> Result<Self, ImageError> {
        let f = Fields::read(tag::MATCHER, &MATCHER_KEYS, payload)?;
        let aggregation = match f.u32(M_AGGREGATION)? {
            AGGREGATION_LOCAL => Aggregation::Local {
                width: f.u8(M_BOX_WIDTH)?,
                height: f.u8(M_BOX_HEIGHT)?,
            },
            AGGREGATION_SGM => Aggregation::Sgm {
                p1: f.u16(M_SGM_P1)?,
                p2: f.u16(M_SGM_P2)?,
                gamma: f.u8(M_SGM_GAMMA)?,
                from_right: f.bool(M_SGM_FROM_RIGHT)?,
            },
            _ => return Err(out_of_range(M_AGGREGATION)),
        };
        let subpixel = match f.u32(M_SUBPIXEL)? {
            0 => Subpixel::None,
            1 => Subpixel::Parabolic,
            2 => Subpixel::Equiangular,
            _ => return Err(out_of_range(M_SUBPIXEL)),
        };
        let m = Self {
            min_disparity: f.u16(M_MIN_DISPARITY)?,
            census: CensusConfig::new(
                f.u8(M_CENSUS_WIDTH)?,
                f.u8(M_CENSUS_HEIGHT)?,
                f.bool(M_CENSUS_SYMMETRIC)?,
            ),
            intensity: AbsDiff {
                shift: f.u8(M_INTENSITY_SHIFT)?,
                cap: f.u8(M_INTENSITY_CAP)?,
            },
            aggregation,
            uniqueness_percent: f.u8(M_UNIQUENESS)?,
            lr_max_diff: f.opt_small(M_LR_MAX_DIFF)?,
            subpixel,
            median: f.bool(M_MEDIAN)?,
            validity: f.bool(M_VALIDITY)?,
            glare: f.opt_small(M_GLARE)?,
            full_range: f.bool(M_FULL_RANGE)?,
            fill_occlusions: f.bool(M_FILL_OCCLUSIONS)?,
        };
        m.check(width)?;
        Ok(m)
    }
}

/// [`StereoConfig::new`]'s settings.
impl Default for MatcherSettings {
    fn default() -> Self {
        Self::from_config(&StereoConfig::new(0, 0))
    }
}

/// The weld's settings: the profile stage's and the band's, as `weldstereo run` takes them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeldSettings {
    /// Distance of the cross-section behind the freeze line, mm (0 to 20).
    pub behind_mm: f32,
    /// Thickness along the weld of the slab of points that makes a section, mm (over 0, to
    /// 10).
    pub slab_mm: f32,
    /// Lateral spacing of the resampled profile, mm (over 0, to 10).
    pub spacing_mm: f32,
    /// Frames each measure is the median of (1 to [`SMOOTH_MAX`]).
    pub smooth_frames: usize,
    /// Depth below the plate band matching searches, mm (0 to 20).
    pub band_below_mm: f64,
    /// Height above the plate band matching searches, mm (over 0, to 50).
    pub band_above_mm: f64,
    /// Extra disparity on each side of the band for the lock's error, px (0 to 64).
    pub band_margin_px: f64,
    /// Height above the plate that marks a pixel as bead, mm (0 to 50).
    pub raised_mm: f32,
    /// Pool pixels a row needs to count as a pool row.
    pub pool_min_px: u32,
    /// Grey level from which a rectified pixel belongs to the pool.
    pub pool_level: u8,
    /// Travel speed, mm/s, which places profiles along the weld (`None`: not known).
    pub travel_mm_s: Option<f64>,
    /// Match only a window of rows after a measured frame (`run` without `--whole`). Since
    /// 1.1; `true` in images without it.
    pub tracking: bool,
    /// Frames come with their positions along the weld (a robot's), which place the profiles.
    /// Since 1.1; `false` in images without it.
    pub positions: bool,
    /// A fixed pool level (`run --pool-level N`); `None`: each frame's from the histogram of
    /// the frames before, [`pool_level`](Self::pool_level) until one has (`auto`). Since 1.1;
    /// `None` in images without it.
    pub pool_fixed: Option<u8>,
    /// A fixed glare level (`run --glare N`); `None`: each frame's from the frames before, the
    /// matcher's glare level until one has (`auto`). Since 1.1; `None` in images without it.
    pub glare_fixed: Option<u8>,
    /// Working distances lock-on searches for the plate, mm (near, far): over 0, far over
    /// near, to 10,000. Since 1.1; [`WORKING_RANGE_MM`] in images without it.
    pub working_range_mm: (f32, f32),
}

/// `weldstereo run`'s defaults.
///
/// ```
/// use weldstereo_core::profile::section::SectionConfig;
/// use weldstereo_core::sensor::image::WeldSettings;
/// let s = WeldSettings::default().section_config();
/// assert_eq!(s, SectionConfig { floor_mm: 1.5, ..SectionConfig::default() });
/// ```
impl Default for WeldSettings {
    fn default() -> Self {
        let s = SectionConfig::default();
        Self {
            behind_mm: s.behind_mm,
            slab_mm: s.slab_mm,
            spacing_mm: s.spacing_mm,
            smooth_frames: 5,
            band_below_mm: 1.5,
            band_above_mm: 8.0,
            band_margin_px: 6.0,
            raised_mm: s.raised_mm,
            pool_min_px: s.pool_min_px,
            pool_level: s.pool_level,
            travel_mm_s: None,
            tracking: true,
            positions: false,
            pool_fixed: None,
            glare_fixed: None,
            working_range_mm: WORKING_RANGE_MM,
        }
    }
}

impl WeldSettings {
    /// The section stage's configuration: its floor and top are the band's.
    ///
    /// ```
    /// use weldstereo_core::sensor::image::WeldSettings;
    /// let w = WeldSettings { band_above_mm: 5.0, ..WeldSettings::default() };
    /// assert_eq!(w.section_config().top_mm, 5.0);
    /// ```
    pub fn section_config(&self) -> SectionConfig {
        SectionConfig {
            behind_mm: self.behind_mm,
            slab_mm: self.slab_mm,
            spacing_mm: self.spacing_mm,
            pool_level: self.pool_level,
            pool_min_px: self.pool_min_px,
            raised_mm: self.raised_mm,
            floor_mm: self.band_below_mm as f32,
            top_mm: self.band_above_mm as f32,
        }
    }

    /// The checks [`SensorImage::parse`] applies: finite numbers in the ranges the fields
    /// give.
    ///
    /// ```
    /// use weldstereo_core::sensor::image::{ImageError, WeldSettings};
    /// let w = WeldSettings { slab_mm: 0.0, ..WeldSettings::default() };
    /// assert_eq!(w.check(), Err(ImageError::OutOfRange { field: "weld.slab_mm" }));
    /// let w = WeldSettings { travel_mm_s: Some(f64::INFINITY), ..WeldSettings::default() };
    /// assert_eq!(w.check(), Err(ImageError::NotFinite { field: "weld.travel_mm_s" }));
    /// ```
    pub fn check(&self) -> Result<(), ImageError> {
        let f32s = [
            (W_BEHIND, self.behind_mm, 0.0, true, 20.0),
            (W_SLAB, self.slab_mm, 0.0, false, 10.0),
            (W_SPACING, self.spacing_mm, 0.0, false, 10.0),
            (W_RAISED, self.raised_mm, 0.0, true, 50.0),
        ];
        for (key, v, lo, closed, hi) in f32s {
            within(key, f64::from(v), lo, closed, hi)?;
        }
        let f64s = [
            (W_BAND_BELOW, self.band_below_mm, 0.0, true, 20.0),
            (W_BAND_ABOVE, self.band_above_mm, 0.0, false, 50.0),
            (W_BAND_MARGIN, self.band_margin_px, 0.0, true, 64.0),
        ];
        for (key, v, lo, closed, hi) in f64s {
            within(key, v, lo, closed, hi)?;
        }
        if let Some(v) = self.travel_mm_s {
            within(W_TRAVEL, v, 0.0, false, f64::MAX)?;
        }
        range((1..=SMOOTH_MAX).contains(&self.smooth_frames), W_SMOOTH.1)?;
        let (near, far) = self.working_range_mm;
        within(W_WORKING_NEAR, f64::from(near), 0.0, false, WORKING_MAX_MM)?;
        within(
            W_WORKING_FAR,
            f64::from(far),
            f64::from(near),
            false,
            WORKING_MAX_MM,
        )
    }

    fn encode(&self, w: &mut ImageWriter<'_>) -> Result<(), ImageError> {
        let start = w.open(tag::WELD)?;
        let smooth = u32::try_from(self.smooth_frames).map_err(|_| ImageError::TooLarge)?;
        w.record(W_BEHIND, Value::F32(self.behind_mm))?;
        w.record(W_SLAB, Value::F32(self.slab_mm))?;
        w.record(W_SPACING, Value::F32(self.spacing_mm))?;
        w.record(W_SMOOTH, Value::U32(smooth))?;
        w.record(W_BAND_BELOW, Value::F64(self.band_below_mm))?;
        w.record(W_BAND_ABOVE, Value::F64(self.band_above_mm))?;
        w.record(W_BAND_MARGIN, Value::F64(self.band_margin_px))?;
        w.record(W_RAISED, Value::F32(self.raised_mm))?;
        w.record(W_POOL_MIN_PX, Value::U32(self.pool_min_px))?;
        w.record(W_POOL_LEVEL, Value::U32(u32::from(self.pool_level)))?;
        let travel = self.travel_mm_s.map_or(Value::None, Value::F64);
        w.record(W_TRAVEL, travel)?;
        w.record(W_TRACKING, Value::Bool(self.tracking))?;
        w.record(W_POSITIONS, Value::Bool(self.positions))?;
        let level = |v: Option<u8>| v.map_or(Value::None, |v| Value::U32(u32::from(v)));
        w.record(W_POOL_FIXED, level(self.pool_fixed))?;
        w.record(W_GLARE_FIXED, level(self.glare_fixed))?;
        w.record(W_WORKING_NEAR, Value::F32(self.working_range_mm.0))?;
        w.record(W_WORKING_FAR, Value::F32(self.working_range_mm.1))?;
        w.close(start)
    }

    fn decode(payload: &[u8]) -> Result<Self, ImageError> {
        let f = Fields::read(tag::WELD, &WELD_KEYS, payload)?;
        let smooth = f.u32(W_SMOOTH)?;
        let w = Self {
            behind_mm: f.f32(W_BEHIND)?,
            slab_mm: f.f32(W_SLAB)?,
            spacing_mm: f.f32(W_SPACING)?,
            smooth_frames: usize::try_from(smooth).map_err(|_| out_of_range(W_SMOOTH))?,
            band_below_mm: f.f64(W_BAND_BELOW)?,
            band_above_mm: f.f64(W_BAND_ABOVE)?,
            band_margin_px: f.f64(W_BAND_MARGIN)?,
            raised_mm: f.f32(W_RAISED)?,
            pool_min_px: f.u32(W_POOL_MIN_PX)?,
            pool_level: f.u8(W_POOL_LEVEL)?,
            travel_mm_s: f.opt_f64(W_TRAVEL)?,
            // Keys of 1.1: the defaults in images without them.
            tracking: f.or(W_TRACKING, true, Fields::bool)?,
            positions: f.or(W_POSITIONS, false, Fields::bool)?,
            pool_fixed: f.or(W_POOL_FIXED, None, Fields::opt_small)?,
            glare_fixed: f.or(W_GLARE_FIXED, None, Fields::opt_small)?,
            working_range_mm: (
                f.or(W_WORKING_NEAR, WORKING_RANGE_MM.0, Fields::f32)?,
                f.or(W_WORKING_FAR, WORKING_RANGE_MM.1, Fields::f32)?,
            ),
        };
        w.check()?;
        Ok(w)
    }
}

/// The weld spec and what [`Rules`] needs besides the joint (found at lock-on).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpecSettings {
    /// The spec as written: a standard and the fields over it.
    pub source: SpecSource,
    /// Whether profiles come with their place along the weld (a travel speed or the robot's
    /// positions), which the rules over the weld's length need.
    pub placed: bool,
}

impl SpecSettings {
    /// The rules for `joint`.
    ///
    /// ```
    /// use weldstereo_core::quality::{Joint, Rules, SpecSource};
    /// use weldstereo_core::sensor::image::SpecSettings;
    /// let s = SpecSettings { source: SpecSource::standard("iso5817:C:10".parse().unwrap()), placed: true };
    /// let rules: Rules<8> = s.rules(Joint::Butt).unwrap();
    /// assert_eq!(rules.spec().undercut_max, Some(0.5));
    /// ```
    pub fn rules<const N: usize>(&self, joint: Joint) -> Result<Rules<N>, SpecError> {
        Rules::new(&self.source, joint, self.placed)
    }

    /// The checks [`SensorImage::parse`] applies: finite numbers, then the spec's own checks
    /// (as `weldstereo run` applies them before the joint is known).
    ///
    /// ```
    /// use weldstereo_core::quality::{SpecError, SpecSource};
    /// use weldstereo_core::sensor::image::{ImageError, SpecSettings};
    /// let thin = SpecSettings { source: SpecSource::standard("iso5817:B:2".parse().unwrap()), placed: false };
    /// assert_eq!(thin.check(), Err(ImageError::Spec(SpecError::ThinPlate(2.0))));
    /// ```
    pub fn check(&self) -> Result<(), ImageError> {
        let s = &self.source;
        if let Some(std) = s.standard {
            finite(std.thickness().is_finite(), S_THICKNESS.1)?;
        }
        let tolerances = [
            (S_WIDTH, s.width_mm),
            (S_HEIGHT, s.height_mm),
            (S_LEG, s.leg_mm),
            (S_THROAT, s.throat_mm),
        ];
        for (key, t) in tolerances {
            let ok = t
                .is_none_or(|t| t.nominal.is_finite() && t.minus.is_finite() && t.plus.is_finite());
            finite(ok, key.1)?;
        }
        let limits = [
            (S_THROAT_NOMINAL, s.throat_nominal_mm),
            (S_LEG_NOMINAL, s.leg_nominal_mm),
            (S_UNDERCUT_MAX, s.undercut_max_mm),
            (S_TOE_ANGLE_MIN, s.toe_angle_min_deg),
        ];
        for (key, v) in limits {
            finite(v.is_none_or(f32::is_finite), key.1)?;
        }
        s.build(Joint::Butt).map_err(ImageError::Spec)?;
        Ok(())
    }

    fn encode(&self, w: &mut ImageWriter<'_>) -> Result<(), ImageError> {
        let start = w.open(tag::SPEC)?;
        let s = &self.source;
        let (code, thickness) = match s.standard {
            None => (Value::None, Value::None),
            Some(std) => {
                let code = match std {
                    Standard::Iso5817 { level, .. } => match level {
                        Level::B => STANDARD_ISO_B,
                        Level::C => STANDARD_ISO_C,
                        Level::D => STANDARD_ISO_D,
                    },
                    Standard::AwsD11 { .. } => STANDARD_AWS_D11,
                };
                (Value::U32(code), Value::F32(std.thickness()))
            }
        };
        w.record(S_STANDARD, code)?;
        w.record(S_THICKNESS, thickness)?;
        let tolerance = |t: Option<Tolerance>| {
            t.map_or(Value::None, |t| Value::F32x3([t.nominal, t.minus, t.plus]))
        };
        w.record(S_WIDTH, tolerance(s.width_mm))?;
        w.record(S_HEIGHT, tolerance(s.height_mm))?;
        w.record(S_LEG, tolerance(s.leg_mm))?;
        w.record(S_THROAT, tolerance(s.throat_mm))?;
        let limit = |v: Option<f32>| v.map_or(Value::None, Value::F32);
        w.record(S_THROAT_NOMINAL, limit(s.throat_nominal_mm))?;
        w.record(S_LEG_NOMINAL, limit(s.leg_nominal_mm))?;
        w.record(S_UNDERCUT_MAX, limit(s.undercut_max_mm))?;
        w.record(S_TOE_ANGLE_MIN, limit(s.toe_angle_min_deg))?;
        w.record(S_PLACED, Value::Bool(self.placed))?;
        w.close(start)
    }

    fn decode(payload: &[u8]) -> Result<Self, ImageError> {
        let f = Fields::read(tag::SPEC, &SPEC_KEYS, payload)?;
        let thickness = f.opt_f32(S_THICKNESS)?;
        let standard = match f.opt_u32(S_STANDARD)? {
            None => None,
            Some(code) => {
                let thickness = thickness.ok_or(out_of_range(S_THICKNESS))?;
                let iso = |level| Standard::Iso5817 { level, thickness };
                Some(match code {
                    STANDARD_ISO_B => iso(Level::B),
                    STANDARD_ISO_C => iso(Level::C),
                    STANDARD_ISO_D => iso(Level::D),
                    STANDARD_AWS_D11 => Standard::AwsD11 { thickness },
                    _ => return Err(out_of_range(S_STANDARD)),
                })
            }
        };
        let tolerance = |key| {
            let t = f.opt_f32x3(key)?;
            Ok(t.map(|[nominal, minus, plus]| Tolerance {
                nominal,
                minus,
                plus,
            }))
        };
        let s = Self {
            source: SpecSource {
                standard,
                width_mm: tolerance(S_WIDTH)?,
                height_mm: tolerance(S_HEIGHT)?,
                leg_mm: tolerance(S_LEG)?,
                throat_mm: tolerance(S_THROAT)?,
                throat_nominal_mm: f.opt_f32(S_THROAT_NOMINAL)?,
                leg_nominal_mm: f.opt_f32(S_LEG_NOMINAL)?,
                undercut_max_mm: f.opt_f32(S_UNDERCUT_MAX)?,
                toe_angle_min_deg: f.opt_f32(S_TOE_ANGLE_MIN)?,
            },
            placed: f.bool(S_PLACED)?,
        };
        s.check()?;
        Ok(s)
    }
}

/// Everything an image holds, borrowed, for [`write()`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorImageParts<'p> {
    /// Sizes, table shape, `Q`, camera.
    pub geometry: Geometry,
    /// The left remap table ([`TableShape::entries`] of `geometry.shape`).
    pub left_table: &'p [i16],
    /// The right remap table.
    pub right_table: &'p [i16],
    /// The matcher's settings.
    pub matcher: MatcherSettings,
    /// The weld's settings.
    pub weld: WeldSettings,
    /// The spec, if profiles are to be judged.
    pub spec: Option<SpecSettings>,
}

impl<'p> SensorImageParts<'p> {
    /// `geometry` and its tables with the default matcher and weld settings and no spec.
    ///
    /// ```
    /// use weldstereo_core::rectify::TableShape;
    /// use weldstereo_core::sensor::image::{Geometry, SensorImageParts, WeldSettings};
    /// let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// let nodes = [0i16; 18];
    /// let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// assert_eq!((parts.weld, parts.spec), (WeldSettings::default(), None));
    /// ```
    pub fn new(geometry: Geometry, left_table: &'p [i16], right_table: &'p [i16]) -> Self {
        Self {
            geometry,
            left_table,
            right_table,
            matcher: MatcherSettings::default(),
            weld: WeldSettings::default(),
            spec: None,
        }
    }

    /// The checks [`SensorImage::parse`] applies to what it reads, in the same order.
    ///
    /// ```
    /// use weldstereo_core::rectify::TableShape;
    /// use weldstereo_core::sensor::image::{tag, Geometry, ImageError, SensorImageParts};
    /// let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// let nodes = [0i16; 18];
    /// let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes[1..]);
    /// assert_eq!(
    ///     parts.check(),
    ///     Err(ImageError::TableSize { tag: tag::RIGHT_TABLE, expected: 36, found: 34 })
    /// );
    /// ```
    pub fn check(&self) -> Result<(), ImageError> {
        self.geometry.check()?;
        let expected = table_bytes(self.geometry.shape)?;
        for (tag, table) in [
            (tag::LEFT_TABLE, self.left_table),
            (tag::RIGHT_TABLE, self.right_table),
        ] {
            let found = table.len().saturating_mul(2);
            if found != expected {
                return Err(ImageError::TableSize {
                    tag,
                    expected,
                    found,
                });
            }
        }
        self.matcher.check(self.geometry.shape.width)?;
        self.weld.check()?;
        if let Some(s) = &self.spec {
            s.check()?;
        }
        Ok(())
    }

    fn encode(&self, w: &mut ImageWriter<'_>) -> Result<(), ImageError> {
        self.geometry.encode(w)?;
        for (tag, table) in [
            (tag::LEFT_TABLE, self.left_table),
            (tag::RIGHT_TABLE, self.right_table),
        ] {
            let start = w.open(tag)?;
            for v in table {
                w.put(&v.to_le_bytes())?;
            }
            w.close(start)?;
        }
        self.matcher.encode(w)?;
        self.weld.encode(w)?;
        if let Some(s) = &self.spec {
            s.encode(w)?;
        }
        Ok(())
    }
}

/// Bytes [`write()`] takes for `parts`.
///
/// ```
/// use weldstereo_core::rectify::TableShape;
/// use weldstereo_core::sensor::image::{self, Geometry, SensorImageParts};
/// let shape = TableShape { width: 8, height: 8, step_log2: 2 };
/// let nodes = [0i16; 18];
/// let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
/// let n = image::encoded_len(&parts).unwrap();
/// assert_eq!(image::write(&parts, &mut vec![0; n]), Ok(n));
/// assert_eq!(image::write(&parts, &mut vec![0; n - 1]), Err(image::ImageError::BufferTooSmall { needed: n }));
/// ```
pub fn encoded_len(parts: &SensorImageParts<'_>) -> Result<usize, ImageError> {
    let mut w = ImageWriter::counting();
    parts.encode(&mut w)?;
    w.finish()
}

/// Write `parts` as an image into `out`; returns its length. Values are written as given
/// (check them first with [`SensorImageParts::check`]); the sections go in the order of
/// [`tag::ALL`].
///
/// ```
/// use weldstereo_core::rectify::TableShape;
/// use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
/// let shape = TableShape { width: 8, height: 8, step_log2: 2 };
/// let nodes = [0i16; 18];
/// let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
/// let mut buf = [0u8; 1024];
/// let n = image::write(&parts, &mut buf).unwrap();
/// assert_eq!(&buf[..4], b"WSSI");
/// assert!(SensorImage::parse(&buf[..n]).is_ok());
/// ```
pub fn write(parts: &SensorImageParts<'_>, out: &mut [u8]) -> Result<usize, ImageError> {
    let needed = encoded_len(parts)?;
    if out.len() < needed {
        return Err(ImageError::BufferTooSmall { needed });
    }
    let mut w = ImageWriter::new(out)?;
    parts.encode(&mut w)?;
    w.finish()
}

/// Recompute the checksum of the image at the start of `image` after its bytes were changed
/// in place (a tool that edits a value; a test); returns it.
///
/// ```
/// use weldstereo_core::rectify::TableShape;
/// use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
/// let shape = TableShape { width: 8, height: 8, step_log2: 2 };
/// let nodes = [0i16; 18];
/// let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
/// let mut buf = vec![0u8; image::encoded_len(&parts).unwrap()];
/// image::write(&parts, &mut buf).unwrap();
/// buf[6] = 3; // minor version 3: still readable
/// assert!(SensorImage::parse(&buf).is_err());
/// image::seal(&mut buf).unwrap();
/// assert_eq!(SensorImage::parse(&buf).unwrap().version(), (1, 3));
/// ```
pub fn seal(image: &mut [u8]) -> Result<u32, ImageError> {
    let available = image.len();
    let length = le_u32(image, 8).ok_or(ImageError::Truncated {
        needed: HEADER_LEN,
        available,
    })?;
    let n = usize::try_from(length).map_err(|_| ImageError::Length { length })?;
    if n < HEADER_LEN || n % ALIGN != 0 {
        return Err(ImageError::Length { length });
    }
    let body = image.get_mut(..n).ok_or(ImageError::Truncated {
        needed: n,
        available,
    })?;
    let crc = checksum(body);
    if let Some(field) = body.get_mut(12..16) {
        field.copy_from_slice(&crc.to_le_bytes());
    }
    Ok(crc)
}

/// Writes an image section by section into a caller's buffer: what [`write()`] is built on, and
/// a way to write sections of one's own (tests, later tools).
///
/// ```
/// use weldstereo_core::sensor::image::{ImageError, ImageWriter, SensorImage};
/// let mut buf = [0u8; 64];
/// let mut w = ImageWriter::new(&mut buf).unwrap();
/// w.section(0x0100, b"note").unwrap();
/// let n = w.finish().unwrap();
/// assert_eq!(n, 16 + 8 + 4);
/// // A valid header and checksum, but no geometry.
/// assert_eq!(SensorImage::parse(&buf[..n]).unwrap_err(), ImageError::MissingSection { tag: 1 });
/// ```
#[derive(Debug)]
pub struct ImageWriter<'o> {
    out: &'o mut [u8],
    pos: usize,
    /// Only count the bytes.
    counting: bool,
}

impl<'o> ImageWriter<'o> {
    /// Start an image in `out` (the header is written by [`finish`](Self::finish)).
    pub fn new(out: &'o mut [u8]) -> Result<Self, ImageError> {
        let mut w = Self {
            out,
            pos: 0,
            counting: false,
        };
        w.put(&[0; HEADER_LEN])?;
        Ok(w)
    }

    /// A writer that only counts the bytes it would write.
    ///
    /// ```
    /// use weldstereo_core::sensor::image::ImageWriter;
    /// let mut w = ImageWriter::counting();
    /// w.section(0x0100, &[1, 2, 3]).unwrap();
    /// assert_eq!(w.finish(), Ok(16 + 8 + 4));
    /// ```
    pub fn counting() -> ImageWriter<'static> {
        ImageWriter {
            out: &mut [],
            pos: HEADER_LEN,
            counting: true,
        }
    }

    /// Bytes written so far, header included.
    ///
    /// ```
    /// use weldstereo_core::sensor::image::ImageWriter;
    /// let mut w = ImageWriter::counting();
    /// assert_eq!(w.written(), 16);
    /// w.section(0x0100, &[]).unwrap();
    /// assert_eq!(w.written(), 24);
    /// ```
    pub fn written(&self) -> usize {
        self.pos
    }

    /// Add a section: `tag` and `payload` as given, padded to 4 bytes.
    ///
    /// ```
    /// use weldstereo_core::sensor::image::{ImageError, ImageWriter};
    /// let mut buf = [0u8; 24];
    /// let mut w = ImageWriter::new(&mut buf).unwrap();
    /// assert_eq!(w.section(0x0100, &[0; 4]), Err(ImageError::BufferTooSmall { needed: 28 }));
    /// ```
    pub fn section(&mut self, tag: u16, payload: &[u8]) -> Result<(), ImageError> {
        let start = self.open(tag)?;
        self.put(payload)?;
        self.close(start)
    }

    /// Write the header (magic, version, length, checksum); returns the image's length.
    ///
    /// ```
    /// use weldstereo_core::sensor::image::ImageWriter;
    /// let mut buf = [0u8; 16];
    /// assert_eq!(ImageWriter::new(&mut buf).unwrap().finish(), Ok(16));
    /// assert_eq!(&buf[..8], b"WSSI\x01\x00\x01\x00"); // format 1.1
    /// ```
    pub fn finish(self) -> Result<usize, ImageError> {
        let n = self.pos;
        let length = u32::try_from(n).map_err(|_| ImageError::TooLarge)?;
        if self.counting {
            return Ok(n);
        }
        let image = self
            .out
            .get_mut(..n)
            .ok_or(ImageError::BufferTooSmall { needed: n })?;
        let mut header = [0u8; 12];
        for (dst, src) in header.iter_mut().zip(
            MAGIC
                .iter()
                .chain(&VERSION_MAJOR.to_le_bytes())
                .chain(&VERSION_MINOR.to_le_bytes())
                .chain(&length.to_le_bytes()),
        ) {
            *dst = *src;
        }
        if let Some(dst) = image.get_mut(..12) {
            dst.copy_from_slice(&header);
        }
        let crc = checksum(image);
        if let Some(dst) = image.get_mut(12..16) {
            dst.copy_from_slice(&crc.to_le_bytes());
        }
        Ok(n)
    }

    fn put(&mut self, bytes: &[u8]) -> Result<(), ImageError> {
        let end = self
            .pos
            .checked_add(bytes.len())
            .ok_or(ImageError::TooLarge)?;
        if !self.counting {
            let dst = self
                .out
                .get_mut(self.pos..end)
                .ok_or(ImageError::BufferTooSmall { needed: end })?;
            dst.copy_from_slice(bytes);
        }
        self.pos = end;
        Ok(())
    }

    fn pad(&mut self) -> Result<(), ImageError> {
        let n = self.pos.wrapping_neg() % ALIGN;
        self.put([0u8; ALIGN].get(..n).unwrap_or_default())
    }

    /// Start a section; returns where its header is.
    fn open(&mut self, tag: u16) -> Result<usize, ImageError> {
        let start = self.pos;
        self.put(&tag.to_le_bytes())?;
        self.put(&[0; 6])?;
        Ok(start)
    }

    /// End the section whose header is at `start`: its length, then the padding.
    fn close(&mut self, start: usize) -> Result<(), ImageError> {
        let len = self
            .pos
            .checked_sub(start + SECTION_HEADER_LEN)
            .ok_or(ImageError::TooLarge)?;
        let len = u32::try_from(len).map_err(|_| ImageError::TooLarge)?;
        if !self.counting {
            let at = start + 4;
            let dst = self
                .out
                .get_mut(at..at + 4)
                .ok_or(ImageError::BufferTooSmall { needed: at + 4 })?;
            dst.copy_from_slice(&len.to_le_bytes());
        }
        self.pad()
    }

    fn record(&mut self, key: Key, value: Value) -> Result<(), ImageError> {
        let (kind, bytes, len) = value.encode();
        self.put(&key.0.to_le_bytes())?;
        self.put(&[kind, len as u8])?;
        self.put(bytes.get(..len).unwrap_or_default())?;
        self.pad()
    }
}

// ---------------------------------------------------------------------------------------------
// The parsed view.

/// One section of an image: its tag, where its header starts, its payload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Section<'a> {
    /// The section's tag.
    pub tag: u16,
    /// Offset of the section's header in the image.
    pub offset: usize,
    /// The payload (without padding).
    pub payload: &'a [u8],
}

/// The sections of an image in order ([`SensorImage::sections`]).
#[derive(Clone, Debug)]
pub struct Sections<'a> {
    image: &'a [u8],
    pos: usize,
}

impl<'a> Sections<'a> {
    fn new(image: &'a [u8]) -> Self {
        Self {
            image,
            pos: HEADER_LEN,
        }
    }

    /// The next section, or why the rest is unreadable (after which there are none).
    fn next_checked(&mut self) -> Option<Result<Section<'a>, ImageError>> {
        if self.pos >= self.image.len() {
            return None;
        }
        let offset = self.pos;
        self.pos = usize::MAX;
        let tag = le_u16(self.image, offset).unwrap_or(0);
        let overrun = ImageError::SectionOverrun { tag };
        let found = (|| {
            let len = le_u32(self.image, offset.checked_add(4)?)?;
            let start = offset.checked_add(SECTION_HEADER_LEN)?;
            let end = start.checked_add(usize::try_from(len).ok()?)?;
            let payload = self.image.get(start..end)?;
            let next = end.checked_add(end.wrapping_neg() % ALIGN)?;
            Some((payload, next))
        })();
        Some(match found {
            Some((payload, next)) => {
                self.pos = next;
                Ok(Section {
                    tag,
                    offset,
                    payload,
                })
            }
            None => Err(overrun),
        })
    }
}

impl<'a> Iterator for Sections<'a> {
    type Item = Section<'a>;

    fn next(&mut self) -> Option<Section<'a>> {
        self.next_checked()?.ok()
    }
}

/// A parsed, checked sensor image: the settings as values, the tables borrowed from the bytes.
#[derive(Clone, Copy, Debug)]
pub struct SensorImage<'a> {
    bytes: &'a [u8],
    minor: u16,
    crc: u32,
    geometry: Geometry,
    left: &'a [u8],
    right: &'a [u8],
    matcher: MatcherSettings,
    weld: WeldSettings,
    spec: Option<SpecSettings>,
}

/// The payloads of the known sections, as found.
#[derive(Default)]
struct Found<'a> {
    geometry: Option<&'a [u8]>,
    left: Option<&'a [u8]>,
    right: Option<&'a [u8]>,
    matcher: Option<&'a [u8]>,
    weld: Option<&'a [u8]>,
    spec: Option<&'a [u8]>,
}

impl<'a> Found<'a> {
    fn slot(&mut self, tag: u16) -> Option<&mut Option<&'a [u8]>> {
        Some(match tag {
            tag::GEOMETRY => &mut self.geometry,
            tag::LEFT_TABLE => &mut self.left,
            tag::RIGHT_TABLE => &mut self.right,
            tag::MATCHER => &mut self.matcher,
            tag::WELD => &mut self.weld,
            tag::SPEC => &mut self.spec,
            _ => return None,
        })
    }
}

fn required(payload: Option<&[u8]>, tag: u16) -> Result<&[u8], ImageError> {
    payload.ok_or(ImageError::MissingSection { tag })
}

impl<'a> SensorImage<'a> {
    /// Check and parse the image at the start of `bytes` (bytes after its length are
    /// ignored): header, checksum, sections, then every value.
    ///
    /// ```
    /// use weldstereo_core::sensor::image::{ImageError, SensorImage};
    /// assert_eq!(SensorImage::parse(&[0xFF; 64]).unwrap_err(), ImageError::BadMagic);
    /// assert_eq!(
    ///     SensorImage::parse(b"WSSI\x02\x00").unwrap_err(),
    ///     ImageError::Version { found: 2 }
    /// );
    /// assert!(matches!(SensorImage::parse(b"WSSI\x01\x00"), Err(ImageError::Truncated { .. })));
    /// ```
    pub fn parse(bytes: &'a [u8]) -> Result<Self, ImageError> {
        let (image, minor, crc) = header(bytes)?;
        let mut found = Found::default();
        let mut sections = Sections::new(image);
        while let Some(s) = sections.next_checked() {
            let s = s?;
            match found.slot(s.tag) {
                Some(slot) if slot.is_some() => {
                    return Err(ImageError::DuplicateSection { tag: s.tag })
                }
                Some(slot) => *slot = Some(s.payload),
                None if s.tag & MUST_UNDERSTAND != 0 => {
                    return Err(ImageError::UnknownSection { tag: s.tag })
                }
                None => {}
            }
        }
        let geometry = Geometry::decode(required(found.geometry, tag::GEOMETRY)?)?;
        let expected = table_bytes(geometry.shape)?;
        let left = required(found.left, tag::LEFT_TABLE)?;
        let right = required(found.right, tag::RIGHT_TABLE)?;
        for (tag, table) in [(tag::LEFT_TABLE, left), (tag::RIGHT_TABLE, right)] {
            if table.len() != expected {
                return Err(ImageError::TableSize {
                    tag,
                    expected,
                    found: table.len(),
                });
            }
        }
        let matcher = required(found.matcher, tag::MATCHER)?;
        let matcher = MatcherSettings::decode(matcher, geometry.shape.width)?;
        let weld = WeldSettings::decode(required(found.weld, tag::WELD)?)?;
        let spec = found.spec.map(SpecSettings::decode).transpose()?;
        Ok(Self {
            bytes: image,
            minor,
            crc,
            geometry,
            left,
            right,
            matcher,
            weld,
            spec,
        })
    }

    /// The image's bytes (its length is the header's).
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// let mut flash = [0xFFu8; 4096]; // a partition larger than the image
    /// let n = image::write(&parts, &mut flash).unwrap();
    /// assert_eq!(SensorImage::parse(&flash).unwrap().bytes().len(), n);
    /// ```
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// The format version, `(major, minor)`.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// # let mut buf = [0u8; 1024];
    /// # let n = image::write(&parts, &mut buf).unwrap();
    /// let img = SensorImage::parse(&buf[..n]).unwrap();
    /// assert_eq!(img.version(), (image::VERSION_MAJOR, image::VERSION_MINOR));
    /// ```
    pub fn version(&self) -> (u16, u16) {
        (VERSION_MAJOR, self.minor)
    }

    /// The checksum (CRC-32/ISO-HDLC), as in the header.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// # let mut buf = [0u8; 1024];
    /// # let n = image::write(&parts, &mut buf).unwrap();
    /// let img = SensorImage::parse(&buf[..n]).unwrap();
    /// assert_eq!(img.checksum().to_le_bytes(), buf[12..16]);
    /// ```
    pub fn checksum(&self) -> u32 {
        self.crc
    }

    /// Sizes, table shape, `Q` and camera.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// # let mut buf = [0u8; 1024];
    /// # let n = image::write(&parts, &mut buf).unwrap();
    /// let img = SensorImage::parse(&buf[..n]).unwrap();
    /// assert_eq!(img.geometry().shape.entries(), 18);
    /// assert_eq!(img.geometry().baseline_mm, 50.0);
    /// ```
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The matcher's settings.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, MatcherSettings, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// # let mut buf = [0u8; 1024];
    /// # let n = image::write(&parts, &mut buf).unwrap();
    /// let img = SensorImage::parse(&buf[..n]).unwrap();
    /// assert_eq!(img.matcher(), &MatcherSettings::default());
    /// ```
    pub fn matcher(&self) -> &MatcherSettings {
        &self.matcher
    }

    /// The matcher's configuration for the rectified width and `num_disparities`.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// # let mut buf = [0u8; 1024];
    /// # let n = image::write(&parts, &mut buf).unwrap();
    /// let img = SensorImage::parse(&buf[..n]).unwrap();
    /// assert!(img.stereo_config(4).validate().is_ok());
    /// ```
    pub fn stereo_config(&self, num_disparities: u16) -> StereoConfig {
        self.matcher
            .config(self.geometry.shape.width, num_disparities)
    }

    /// The weld's settings.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// # let mut buf = [0u8; 1024];
    /// # let n = image::write(&parts, &mut buf).unwrap();
    /// let img = SensorImage::parse(&buf[..n]).unwrap();
    /// assert_eq!(img.weld().behind_mm, 2.0);
    /// ```
    pub fn weld(&self) -> &WeldSettings {
        &self.weld
    }

    /// The spec, when the image has one.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts, SpecSettings};
    /// # use weldstereo_core::quality::SpecSource;
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// let mut parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// let source = SpecSource::standard("aws-d1.1:12".parse().unwrap());
    /// parts.spec = Some(SpecSettings { source, placed: true });
    /// let mut buf = [0u8; 1024];
    /// let n = image::write(&parts, &mut buf).unwrap();
    /// assert_eq!(SensorImage::parse(&buf[..n]).unwrap().spec(), parts.spec.as_ref());
    /// ```
    pub fn spec(&self) -> Option<&SpecSettings> {
        self.spec.as_ref()
    }

    /// The image's sections in order, the unknown ones included.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// # let mut buf = [0u8; 1024];
    /// # let n = image::write(&parts, &mut buf).unwrap();
    /// let img = SensorImage::parse(&buf[..n]).unwrap();
    /// let tags: Vec<u16> = img.sections().map(|s| s.tag).collect();
    /// assert_eq!(tags, [1, 2, 3, 0x10, 0x11]);
    /// ```
    pub fn sections(&self) -> Sections<'a> {
        Sections::new(self.bytes)
    }

    /// Copy the left table into `out` (at least [`TableShape::entries`] long; the rest is left
    /// alone) and wrap it: works whatever the bytes' alignment.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, ImageError, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// let nodes: Vec<i16> = (0..18).collect();
    /// let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// let mut buf = [0u8; 1025];
    /// let n = image::write(&parts, &mut buf[1..]).unwrap(); // at an odd address
    /// let img = SensorImage::parse(&buf[1..1 + n]).unwrap();
    /// let mut out = [0i16; 18];
    /// assert_eq!(img.left_table_into(&mut out).unwrap().shape(), shape);
    /// assert_eq!(out[..], nodes[..]);
    /// assert_eq!(img.left_table_into(&mut [0; 17]).unwrap_err(), ImageError::BufferTooSmall { needed: 18 });
    /// ```
    pub fn left_table_into<'o>(&self, out: &'o mut [i16]) -> Result<RemapTable<'o>, ImageError> {
        table_into(self.geometry.shape, self.left, out)
    }

    /// [`left_table_into`](Self::left_table_into) for the right table.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// let right = [64i16; 18]; // every source 1 px right and down
    /// let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &right);
    /// let mut buf = [0u8; 1024];
    /// let n = image::write(&parts, &mut buf).unwrap();
    /// let img = SensorImage::parse(&buf[..n]).unwrap();
    /// let mut out = [0i16; 18];
    /// assert_eq!(img.right_table_into(&mut out).unwrap().source(2, 2), Some((768, 768)));
    /// ```
    pub fn right_table_into<'o>(&self, out: &'o mut [i16]) -> Result<RemapTable<'o>, ImageError> {
        table_into(self.geometry.shape, self.right, out)
    }

    /// The left table in place, without a copy (a table in flash): the bytes must be 2-byte
    /// aligned in memory, as they are when the image starts on an even address, and the target
    /// little-endian; else [`ImageError::Unaligned`].
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, ImageError, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// let mut words = [0u32; 256]; // 4-byte aligned
    /// let buf: &mut [u8] = bytemuck::cast_slice_mut(&mut words);
    /// let n = image::write(&parts, buf).unwrap();
    /// let img = SensorImage::parse(&buf[..n]).unwrap();
    /// if cfg!(target_endian = "little") {
    ///     assert_eq!(img.left_table().unwrap().bytes(), 36);
    /// } else {
    ///     assert_eq!(img.left_table().unwrap_err(), ImageError::Unaligned);
    /// }
    /// ```
    pub fn left_table(&self) -> Result<RemapTable<'a>, ImageError> {
        table_in_place(self.geometry.shape, self.left)
    }

    /// [`left_table`](Self::left_table) for the right table.
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, ImageError, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [0i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// let mut words = [0u32; 257];
    /// let buf: &mut [u8] = bytemuck::cast_slice_mut(&mut words);
    /// let n = image::write(&parts, &mut buf[1..]).unwrap();
    /// let img = SensorImage::parse(&buf[1..1 + n]).unwrap(); // an odd address
    /// assert_eq!(img.right_table().unwrap_err(), ImageError::Unaligned);
    /// ```
    pub fn right_table(&self) -> Result<RemapTable<'a>, ImageError> {
        table_in_place(self.geometry.shape, self.right)
    }

    /// The parts again, the tables copied into `left` and `right`: [`write()`] gives the same
    /// bytes back (for an image of this version).
    ///
    /// ```
    /// # use weldstereo_core::rectify::TableShape;
    /// # use weldstereo_core::sensor::image::{self, Geometry, SensorImage, SensorImageParts};
    /// # let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// # let nodes = [5i16; 18];
    /// # let parts = SensorImageParts::new(Geometry::parallel(shape, 100.0, 50.0), &nodes, &nodes);
    /// # let mut buf = [0u8; 1024];
    /// # let n = image::write(&parts, &mut buf).unwrap();
    /// let img = SensorImage::parse(&buf[..n]).unwrap();
    /// let (mut l, mut r) = ([0i16; 18], [0i16; 18]);
    /// let again = img.parts(&mut l, &mut r).unwrap();
    /// assert_eq!(again, parts);
    /// let mut copy = [0u8; 1024];
    /// assert_eq!(image::write(&again, &mut copy), Ok(n));
    /// assert_eq!(copy[..n], buf[..n]);
    /// ```
    pub fn parts<'o>(
        &self,
        left: &'o mut [i16],
        right: &'o mut [i16],
    ) -> Result<SensorImageParts<'o>, ImageError> {
        let shape = self.geometry.shape;
        Ok(SensorImageParts {
            geometry: self.geometry,
            left_table: copy_table(shape, self.left, left)?,
            right_table: copy_table(shape, self.right, right)?,
            matcher: self.matcher,
            weld: self.weld,
            spec: self.spec,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Booting the weld sensor.

impl SensorConfig {
    /// The weld sensor's configuration from a parsed image: the geometry, the matcher, the band,
    /// the section and every other weld setting as the image gives them, the spec if it has
    /// one. The memory settings ([`max_disparities`](Self::max_disparities),
    /// [`max_ring_rows`](Self::max_ring_rows), [`store_rows`](Self::store_rows),
    /// [`band_columns`](Self::band_columns), [`points`](Self::points),
    /// [`sample_rows`](Self::sample_rows)) are
    /// [`SensorConfig::new`]'s, the board's to raise or lower before [`memory`](Self::memory).
    /// `weldstereo calib export` writes images from which this gives the configuration
    /// `weldstereo run` builds for the same calibration and options.
    ///
    /// Settings that parse but that the sensor cannot honour are
    /// [`ImageError::Mismatch`]: a matcher `min_disparity` other than 0 (the band starts the
    /// search), a spec whose `placed` is not whether a travel speed or positions place the
    /// profiles (the sensor judges by the latter).
    ///
    /// ```
    /// use weldstereo_core::rectify::TableShape;
    /// use weldstereo_core::sensor::image::{self, Geometry, ImageError, SensorImage, SensorImageParts};
    /// use weldstereo_core::sensor::SensorConfig;
    /// let shape = TableShape { width: 64, height: 48, step_log2: 4 };
    /// let nodes = vec![0i16; shape.entries()];
    /// let mut parts = SensorImageParts::new(Geometry::parallel(shape, 300.0, 40.0), &nodes, &nodes);
    /// parts.weld.smooth_frames = 3;
    /// let mut bytes = vec![0u8; image::encoded_len(&parts).unwrap()];
    /// image::write(&parts, &mut bytes).unwrap();
    /// let cfg = SensorConfig::from_image(&SensorImage::parse(&bytes).unwrap()).unwrap();
    /// assert_eq!((cfg.shape, cfg.smooth_frames), (shape, 3));
    ///
    /// parts.matcher.min_disparity = 4;
    /// image::write(&parts, &mut bytes).unwrap();
    /// assert_eq!(
    ///     SensorConfig::from_image(&SensorImage::parse(&bytes).unwrap()),
    ///     Err(ImageError::Mismatch { field: "matcher.min_disparity" })
    /// );
    /// ```
    pub fn from_image(img: &SensorImage<'_>) -> Result<Self, ImageError> {
        let g = img.geometry();
        let w = img.weld();
        if img.matcher().min_disparity != 0 {
            return Err(ImageError::Mismatch {
                field: M_MIN_DISPARITY.1,
            });
        }
        let placed = w.travel_mm_s.is_some() || w.positions;
        if img.spec().is_some_and(|s| s.placed != placed) {
            return Err(ImageError::Mismatch { field: S_PLACED.1 });
        }
        let level = |v: Option<u8>| v.map_or(GreyLevel::Auto, GreyLevel::Fixed);
        let cfg = Self::new((g.raw_width, g.raw_height), g.shape, g.q, g.camera);
        Ok(Self {
            matcher: img.stereo_config(cfg.matcher.num_disparities),
            band: Band {
                below_mm: w.band_below_mm as f32,
                above_mm: w.band_above_mm as f32,
                margin_px: w.band_margin_px as f32,
            },
            section: w.section_config(),
            smooth_frames: w.smooth_frames,
            working_range_mm: w.working_range_mm,
            tracking: w.tracking,
            spec: img.spec().map(|s| s.source),
            travel_mm_s: w.travel_mm_s,
            pool_level: level(w.pool_fixed),
            glare_level: level(w.glare_fixed),
            positions: w.positions,
            ..cfg
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Reading.

/// Check the header and the checksum: the image (its length), its minor version, its CRC.
fn header(bytes: &[u8]) -> Result<(&[u8], u16, u32), ImageError> {
    let available = bytes.len();
    let short = ImageError::Truncated {
        needed: HEADER_LEN,
        available,
    };
    if bytes.get(..4).ok_or(short)? != MAGIC {
        return Err(ImageError::BadMagic);
    }
    let major = le_u16(bytes, 4).ok_or(short)?;
    if major != VERSION_MAJOR {
        return Err(ImageError::Version { found: major });
    }
    let minor = le_u16(bytes, 6).ok_or(short)?;
    let length = le_u32(bytes, 8).ok_or(short)?;
    let expected = le_u32(bytes, 12).ok_or(short)?;
    let n = usize::try_from(length).map_err(|_| ImageError::Length { length })?;
    if n < HEADER_LEN || n % ALIGN != 0 {
        return Err(ImageError::Length { length });
    }
    let image = bytes.get(..n).ok_or(ImageError::Truncated {
        needed: n,
        available,
    })?;
    let found = checksum(image);
    if found != expected {
        return Err(ImageError::Checksum { expected, found });
    }
    Ok((image, minor, expected))
}

/// CRC-32 of `image[..12]` then `image[16..]`: everything but the checksum's own field.
fn checksum(image: &[u8]) -> u32 {
    let mut digest = CRC.digest();
    digest.update(image.get(..12).unwrap_or_default());
    digest.update(image.get(HEADER_LEN..).unwrap_or_default());
    digest.finalize()
}

/// Bytes of one table of `shape`.
fn table_bytes(shape: TableShape) -> Result<usize, ImageError> {
    shape.entries().checked_mul(2).ok_or(ImageError::TooLarge)
}

/// Copy a table's `bytes` into the first [`TableShape::entries`] of `out`.
fn copy_table<'o>(
    shape: TableShape,
    bytes: &[u8],
    out: &'o mut [i16],
) -> Result<&'o [i16], ImageError> {
    let n = shape.entries();
    let nodes = out
        .get_mut(..n)
        .ok_or(ImageError::BufferTooSmall { needed: n })?;
    for (node, pair) in nodes.iter_mut().zip(bytes.chunks_exact(2)) {
        if let &[lo, hi] = pair {
            *node = i16::from_le_bytes([lo, hi]);
        }
    }
    Ok(nodes)
}

fn table_into<'o>(
    shape: TableShape,
    bytes: &[u8],
    out: &'o mut [i16],
) -> Result<RemapTable<'o>, ImageError> {
    RemapTable::new(shape, copy_table(shape, bytes, out)?).map_err(ImageError::Geometry)
}

fn table_in_place(shape: TableShape, bytes: &[u8]) -> Result<RemapTable<'_>, ImageError> {
    if cfg!(target_endian = "big") {
        return Err(ImageError::Unaligned);
    }
    let nodes: &[i16] = bytemuck::try_cast_slice(bytes).map_err(|_| ImageError::Unaligned)?;
    RemapTable::new(shape, nodes).map_err(ImageError::Geometry)
}

fn array<const N: usize>(bytes: &[u8], at: usize) -> Option<[u8; N]> {
    bytes.get(at..at.checked_add(N)?)?.try_into().ok()
}

fn le_u16(bytes: &[u8], at: usize) -> Option<u16> {
    array(bytes, at).map(u16::from_le_bytes)
}

fn le_u32(bytes: &[u8], at: usize) -> Option<u32> {
    array(bytes, at).map(u32::from_le_bytes)
}

fn le_f32(bytes: &[u8], at: usize) -> Option<f32> {
    array(bytes, at).map(f32::from_le_bytes)
}

fn le_f64(bytes: &[u8], at: usize) -> Option<f64> {
    array(bytes, at).map(f64::from_le_bytes)
}

fn range(ok: bool, field: &'static str) -> Result<(), ImageError> {
    if ok {
        Ok(())
    } else {
        Err(ImageError::OutOfRange { field })
    }
}

fn finite(ok: bool, field: &'static str) -> Result<(), ImageError> {
    if ok {
        Ok(())
    } else {
        Err(ImageError::NotFinite { field })
    }
}

fn out_of_range(key: Key) -> ImageError {
    ImageError::OutOfRange { field: key.1 }
}

/// `v` finite and in `lo..=hi` (`closed`) or `lo < v <= hi`.
fn within(key: Key, v: f64, lo: f64, closed: bool, hi: f64) -> Result<(), ImageError> {
    finite(v.is_finite(), key.1)?;
    let above = if closed { v >= lo } else { v > lo };
    range(above && v <= hi, key.1)
}

// ---------------------------------------------------------------------------------------------
// Records.

/// A record key: its number, and its name in messages.
type Key = (u16, &'static str);

const M_MIN_DISPARITY: Key = (0x0001, "matcher.min_disparity");
const M_CENSUS_WIDTH: Key = (0x0002, "matcher.census_width");
const M_CENSUS_HEIGHT: Key = (0x0003, "matcher.census_height");
const M_CENSUS_SYMMETRIC: Key = (0x0004, "matcher.census_symmetric");
const M_INTENSITY_SHIFT: Key = (0x0005, "matcher.intensity_shift");
const M_INTENSITY_CAP: Key = (0x0006, "matcher.intensity_cap");
const M_AGGREGATION: Key = (0x0007, "matcher.aggregation");
const M_BOX_WIDTH: Key = (0x0008, "matcher.box_width");
const M_BOX_HEIGHT: Key = (0x0009, "matcher.box_height");
const M_SGM_P1: Key = (0x000A, "matcher.sgm_p1");
const M_SGM_P2: Key = (0x000B, "matcher.sgm_p2");
const M_SGM_GAMMA: Key = (0x000C, "matcher.sgm_gamma");
const M_SGM_FROM_RIGHT: Key = (0x000D, "matcher.sgm_from_right");
const M_UNIQUENESS: Key = (0x000E, "matcher.uniqueness_percent");
const M_LR_MAX_DIFF: Key = (0x000F, "matcher.lr_max_diff");
const M_SUBPIXEL: Key = (0x0010, "matcher.subpixel");
const M_MEDIAN: Key = (0x0011, "matcher.median");
const M_VALIDITY: Key = (0x0012, "matcher.validity");
const M_GLARE: Key = (0x0013, "matcher.glare");
const M_FULL_RANGE: Key = (0x0014, "matcher.full_range");
const M_FILL_OCCLUSIONS: Key = (0x0015, "matcher.fill_occlusions");
const MATCHER_KEYS: [Key; 21] = [
    M_MIN_DISPARITY,
    M_CENSUS_WIDTH,
    M_CENSUS_HEIGHT,
    M_CENSUS_SYMMETRIC,
    M_INTENSITY_SHIFT,
    M_INTENSITY_CAP,
    M_AGGREGATION,
    M_BOX_WIDTH,
    M_BOX_HEIGHT,
    M_SGM_P1,
    M_SGM_P2,
    M_SGM_GAMMA,
    M_SGM_FROM_RIGHT,
    M_UNIQUENESS,
    M_LR_MAX_DIFF,
    M_SUBPIXEL,
    M_MEDIAN,
    M_VALIDITY,
    M_GLARE,
    M_FULL_RANGE,
    M_FILL_OCCLUSIONS,
];
const AGGREGATION_LOCAL: u32 = 0;
const AGGREGATION_SGM: u32 = 1;

const W_BEHIND: Key = (0x0001, "weld.behind_mm");
const W_SLAB: Key = (0x0002, "weld.slab_mm");
const W_SPACING: Key = (0x0003, "weld.spacing_mm");
const W_SMOOTH: Key = (0x0004, "weld.smooth_frames");
const W_BAND_BELOW: Key = (0x0005, "weld.band_below_mm");
const W_BAND_ABOVE: Key = (0x0006, "weld.band_above_mm");
const W_BAND_MARGIN: Key = (0x0007, "weld.band_margin_px");
const W_RAISED: Key = (0x0008, "weld.raised_mm");
const W_POOL_MIN_PX: Key = (0x0009, "weld.pool_min_px");
const W_POOL_LEVEL: Key = (0x000A, "weld.pool_level");
const W_TRAVEL: Key = (0x000B, "weld.travel_mm_s");
const W_TRACKING: Key = (0x000C, "weld.tracking");
const W_POSITIONS: Key = (0x000D, "weld.positions");
const W_POOL_FIXED: Key = (0x000E, "weld.pool_fixed");
const W_GLARE_FIXED: Key = (0x000F, "weld.glare_fixed");
const W_WORKING_NEAR: Key = (0x0010, "weld.working_near_mm");
const W_WORKING_FAR: Key = (0x0011, "weld.working_far_mm");
/// Farthest working distance an image may give, mm.
const WORKING_MAX_MM: f64 = 10_000.0;
const WELD_KEYS: [Key; 17] = [
    W_BEHIND,
    W_SLAB,
    W_SPACING,
    W_SMOOTH,
    W_BAND_BELOW,
    W_BAND_ABOVE,
    W_BAND_MARGIN,
    W_RAISED,
    W_POOL_MIN_PX,
    W_POOL_LEVEL,
    W_TRAVEL,
    W_TRACKING,
    W_POSITIONS,
    W_POOL_FIXED,
    W_GLARE_FIXED,
    W_WORKING_NEAR,
    W_WORKING_FAR,
];

const S_STANDARD: Key = (0x0001, "spec.standard");
const S_THICKNESS: Key = (0x0002, "spec.thickness_mm");
const S_WIDTH: Key = (0x0003, "spec.width_mm");
const S_HEIGHT: Key = (0x0004, "spec.height_mm");
const S_LEG: Key = (0x0005, "spec.leg_mm");
const S_THROAT: Key = (0x0006, "spec.throat_mm");
const S_THROAT_NOMINAL: Key = (0x0007, "spec.throat_nominal_mm");
const S_LEG_NOMINAL: Key = (0x0008, "spec.leg_nominal_mm");
const S_UNDERCUT_MAX: Key = (0x0009, "spec.undercut_max_mm");
const S_TOE_ANGLE_MIN: Key = (0x000A, "spec.toe_angle_min_deg");
const S_PLACED: Key = (0x000B, "spec.placed");
const SPEC_KEYS: [Key; 11] = [
    S_STANDARD,
    S_THICKNESS,
    S_WIDTH,
    S_HEIGHT,
    S_LEG,
    S_THROAT,
    S_THROAT_NOMINAL,
    S_LEG_NOMINAL,
    S_UNDERCUT_MAX,
    S_TOE_ANGLE_MIN,
    S_PLACED,
];
const STANDARD_ISO_B: u32 = 1;
const STANDARD_ISO_C: u32 = 2;
const STANDARD_ISO_D: u32 = 3;
const STANDARD_AWS_D11: u32 = 4;

/// A record's value.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Value {
    None,
    Bool(bool),
    U32(u32),
    F32(f32),
    F64(f64),
    F32x3([f32; 3]),
}

impl Value {
    /// Kind, value bytes, and how many of them are used.
    fn encode(self) -> (u8, [u8; 12], usize) {
        let mut b = [0u8; 12];
        let mut set = |src: &[u8]| {
            for (d, s) in b.iter_mut().zip(src) {
                *d = *s;
            }
            src.len()
        };
        let (kind, n) = match self {
            Self::None => (kind::NONE, 0),
            Self::Bool(v) => (kind::BOOL, set(&[u8::from(v)])),
            Self::U32(v) => (kind::U32, set(&v.to_le_bytes())),
            Self::F32(v) => (kind::F32, set(&v.to_le_bytes())),
            Self::F64(v) => (kind::F64, set(&v.to_le_bytes())),
            Self::F32x3([a, c, d]) => {
                let mut all = [0u8; 12];
                for (chunk, v) in all.chunks_exact_mut(4).zip([a, c, d]) {
                    chunk.copy_from_slice(&v.to_le_bytes());
                }
                (kind::F32X3, set(&all))
            }
        };
        (kind, b, n)
    }

    /// The value of a record of `kind` with bytes `v`, for the setting `field`.
    fn decode(field: &'static str, kind: u8, v: &[u8]) -> Result<Self, ImageError> {
        let wrong = ImageError::KeyType {
            field,
            kind,
            len: v.len() as u8,
        };
        let f32_at = |at| le_f32(v, at).ok_or(wrong);
        Ok(match (kind, v.len()) {
            (kind::NONE, 0) => Self::None,
            (kind::BOOL, 1) => match v.first() {
                Some(0) => Self::Bool(false),
                Some(1) => Self::Bool(true),
                _ => return Err(ImageError::OutOfRange { field }),
            },
            (kind::U32, 4) => Self::U32(le_u32(v, 0).ok_or(wrong)?),
            (kind::F32, 4) => Self::F32(f32_at(0)?),
            (kind::F64, 8) => Self::F64(le_f64(v, 0).ok_or(wrong)?),
            (kind::F32X3, 12) => Self::F32x3([f32_at(0)?, f32_at(4)?, f32_at(8)?]),
            _ => return Err(wrong),
        })
    }
}

/// One record of a settings section.
struct Record<'a> {
    key: u16,
    kind: u8,
    value: &'a [u8],
}

/// The records of a settings section's payload.
struct Records<'a> {
    tag: u16,
    payload: &'a [u8],
    pos: usize,
}

impl<'a> Iterator for Records<'a> {
    type Item = Result<Record<'a>, ImageError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.pos >= self.payload.len() {
            return None;
        }
        let at = self.pos;
        self.pos = usize::MAX;
        let record = (|| {
            let key = le_u16(self.payload, at)?;
            let [kind, len] = array(self.payload, at.checked_add(2)?)?;
            let start = at.checked_add(RECORD_HEADER_LEN)?;
            let end = start.checked_add(usize::from(len))?;
            let value = self.payload.get(start..end)?;
            // The last record's padding may be cut by the section's end.
            let next = end.checked_add(end.wrapping_neg() % ALIGN)?;
            Some((Record { key, kind, value }, next))
        })();
        Some(match record {
            Some((r, next)) => {
                self.pos = next;
                Ok(r)
            }
            None => Err(ImageError::BadSection { tag: self.tag }),
        })
    }
}

/// A settings section's known records by key.
struct Fields<const N: usize> {
    keys: &'static [Key; N],
    values: [Option<Value>; N],
}

impl<const N: usize> Fields<N> {
    fn read(tag: u16, keys: &'static [Key; N], payload: &[u8]) -> Result<Self, ImageError> {
        let mut values = [None; N];
        let records = Records {
            tag,
            payload,
            pos: 0,
        };
        for r in records {
            let r = r?;
            let known = keys
                .iter()
                .zip(values.iter_mut())
                .find(|(k, _)| k.0 == r.key);
            match known {
                Some((_, slot)) if slot.is_some() => {
                    return Err(ImageError::DuplicateKey { tag, key: r.key })
                }
                Some((&(_, name), slot)) => *slot = Some(Value::decode(name, r.kind, r.value)?),
                None if r.key & MUST_UNDERSTAND != 0 => {
                    return Err(ImageError::UnknownKey { tag, key: r.key })
                }
                None => {}
            }
        }
        Ok(Self { keys, values })
    }

    fn value(&self, key: Key) -> Result<Value, ImageError> {
        self.keys
            .iter()
            .zip(&self.values)
            .find(|(k, _)| k.0 == key.0)
            .and_then(|(_, v)| *v)
            .ok_or(ImageError::MissingKey { field: key.1 })
    }

    /// `read`'s value of `key`, or `default` when the image has no record of it (a key added
    /// in a later minor version).
    fn or<T>(
        &self,
        key: Key,
        default: T,
        read: impl Fn(&Self, Key) -> Result<T, ImageError>,
    ) -> Result<T, ImageError> {
        match self.value(key) {
            Err(ImageError::MissingKey { .. }) => Ok(default),
            _ => read(self, key),
        }
    }

    fn wrong(key: Key, v: Value) -> ImageError {
        let (kind, _, len) = v.encode();
        ImageError::KeyType {
            field: key.1,
            kind,
            len: len as u8,
        }
    }

    fn opt_u32(&self, key: Key) -> Result<Option<u32>, ImageError> {
        match self.value(key)? {
            Value::None => Ok(None),
            Value::U32(v) => Ok(Some(v)),
            v => Err(Self::wrong(key, v)),
        }
    }

    fn u32(&self, key: Key) -> Result<u32, ImageError> {
        match self.value(key)? {
            Value::U32(v) => Ok(v),
            v => Err(Self::wrong(key, v)),
        }
    }

    fn u8(&self, key: Key) -> Result<u8, ImageError> {
        u8::try_from(self.u32(key)?).map_err(|_| out_of_range(key))
    }

    fn u16(&self, key: Key) -> Result<u16, ImageError> {
        u16::try_from(self.u32(key)?).map_err(|_| out_of_range(key))
    }

    /// An optional `u8` or `u16`.
    fn opt_small<T: TryFrom<u32>>(&self, key: Key) -> Result<Option<T>, ImageError> {
        self.opt_u32(key)?
            .map(|v| T::try_from(v).map_err(|_| out_of_range(key)))
            .transpose()
    }

    fn bool(&self, key: Key) -> Result<bool, ImageError> {
        match self.value(key)? {
            Value::Bool(v) => Ok(v),
            v => Err(Self::wrong(key, v)),
        }
    }

    fn f32(&self, key: Key) -> Result<f32, ImageError> {
        match self.value(key)? {
            Value::F32(v) if v.is_finite() => Ok(v),
            Value::F32(_) => Err(ImageError::NotFinite { field: key.1 }),
            v => Err(Self::wrong(key, v)),
        }
    }

    fn opt_f32(&self, key: Key) -> Result<Option<f32>, ImageError> {
        match self.value(key)? {
            Value::None => Ok(None),
            _ => self.f32(key).map(Some),
        }
    }

    fn f64(&self, key: Key) -> Result<f64, ImageError> {
        match self.value(key)? {
            Value::F64(v) if v.is_finite() => Ok(v),
            Value::F64(_) => Err(ImageError::NotFinite { field: key.1 }),
            v => Err(Self::wrong(key, v)),
        }
    }

    fn opt_f64(&self, key: Key) -> Result<Option<f64>, ImageError> {
        match self.value(key)? {
            Value::None => Ok(None),
            _ => self.f64(key).map(Some),
        }
    }

    fn opt_f32x3(&self, key: Key) -> Result<Option<[f32; 3]>, ImageError> {
        match self.value(key)? {
            Value::None => Ok(None),
            Value::F32x3(v) if v.iter().all(|x| x.is_finite()) => Ok(Some(v)),
            Value::F32x3(_) => Err(ImageError::NotFinite { field: key.1 }),
            v => Err(Self::wrong(key, v)),
        }
    }
}
