//! Wire formats: the messages weldstereo sends to the robot or PLC, and their framings.
//!
//! Two messages, both little-endian with fixed-point measures (layout tables in `docs/wire.md`):
//! - [`Profile`]: one bead cross-section with its measures, verdict, findings and the resampled
//!   profile points as `i16` with a scale and offset, the way laser line profilers send them;
//! - [`VerdictMsg`]: 8 bytes, one classic CAN frame, for a PLC that only needs pass or fail.
//!
//! Framings, each with an encoder and a streaming decoder that resynchronises after garbage:
//! - [`uart`]: COBS with a `0x00` delimiter and a CRC-32 over the message;
//! - [`isotp`]: ISO 15765-2 segmentation over classic CAN (8-byte frames) or CAN FD (64-byte
//!   frames), on `embedded-can` frame types.
//!
//! Every encoder writes into a caller-provided buffer and every decoder validates every field:
//! a corrupted or truncated input is an [`Error`], never a panic or a wrong message.
//!
//! ```
//! use weldstereo_core::wire::{Profile, uart};
//! let mut p = Profile::default();
//! p.frame = 7;
//! p.width_um = Some(8_125);
//! let mut msg = [0u8; Profile::MAX_LEN];
//! let n = p.encode(&mut msg).unwrap();
//! let mut framed = [0u8; uart::MAX_FRAME];
//! let m = uart::encode(&msg[..n], &mut framed).unwrap();
//! let mut rx = uart::Deframer::<{ uart::MAX_FRAME }>::new();
//! let mut got = None;
//! for &b in &framed[..m] {
//!     if let Some(Ok(payload)) = rx.push(b) {
//!         got = Some(Profile::decode(payload).unwrap());
//!     }
//! }
//! assert_eq!(got, Some(p));
//! ```

use core::fmt;

pub mod isotp;
mod message;
pub mod uart;

pub use message::{Message, Profile, Status, VerdictMsg, WireFinding, MAX_POINTS};

/// Why bytes could not be encoded or decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Error {
    /// The output buffer is too small for the message or frame.
    BufferTooSmall,
    /// The input ends before the message does, or has bytes after it.
    Length,
    /// The magic or the header byte is not weldstereo's.
    Magic,
    /// A message version this decoder does not know.
    Version(u8),
    /// A message type this decoder does not know.
    Type(u8),
    /// A field holds a value outside its range.
    Field(&'static str),
    /// The CRC does not match: the frame was corrupted.
    Crc,
    /// The COBS encoding is broken.
    Cobs,
    /// A frame longer than the decoder's buffer: dropped up to the next delimiter.
    Overflow,
    /// An ISO-TP frame out of sequence or of the wrong kind.
    Sequence,
    /// The receiver of an ISO-TP transfer refused it (flow-control overflow).
    Refused,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BufferTooSmall => write!(f, "output buffer too small"),
            Self::Length => write!(f, "wrong length"),
            Self::Magic => write!(f, "not a weldstereo message"),
            Self::Version(v) => write!(f, "unknown message version {v}"),
            Self::Type(t) => write!(f, "unknown message type {t}"),
            Self::Field(name) => write!(f, "field {name} out of range"),
            Self::Crc => write!(f, "CRC mismatch"),
            Self::Cobs => write!(f, "broken COBS encoding"),
            Self::Overflow => write!(f, "frame longer than the receive buffer"),
            Self::Sequence => write!(f, "ISO-TP frame out of sequence"),
            Self::Refused => write!(f, "ISO-TP transfer refused by the receiver"),
        }
    }
}

#[cfg(feature = "std")]
extern crate std;
#[cfg(feature = "std")]
impl std::error::Error for Error {}
