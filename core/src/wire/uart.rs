//! UART framing: `0x00 ‖ COBS(message ‖ CRC-32) ‖ 0x00`.
//!
//! COBS removes every `0x00` from the frame, so `0x00` marks frame ends: a receiver that starts
//! mid-stream, or loses bytes, is back in step at the next `0x00`. The leading delimiter costs a
//! byte per frame and means a corrupted or cut-off frame never takes the next one with it. The CRC is CRC-32/ISO-HDLC
//! (the Ethernet and zlib CRC) of the message, appended little-endian before the encoding.
//! Any baud rate works; nothing in the framing depends on timing.

use super::{Error, Profile};

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
const CRC_LEN: usize = 4;

/// Longest frame on the line, delimiters included: a [`Profile::MAX_LEN`] message.
pub const MAX_FRAME: usize = frame_len(Profile::MAX_LEN);

/// Longest frame for a `message_len`-byte message, delimiters included.
///
/// ```
/// use weldstereo_core::wire::uart::frame_len;
/// assert_eq!(frame_len(8), 15);
/// ```
pub const fn frame_len(message_len: usize) -> usize {
    cobs::max_encoding_length(message_len + CRC_LEN) + 2
}

/// Frame `message` into `out`; returns the frame's length, delimiters included.
///
/// ```
/// use weldstereo_core::wire::uart;
/// let mut out = [0u8; 32];
/// let n = uart::encode(&[1, 0, 2], &mut out).unwrap();
/// assert_eq!((out[0], out[n - 1]), (0, 0));
/// assert!(!out[1..n - 1].contains(&0));
/// assert!(uart::encode(&[0; 40], &mut out).is_err());
/// ```
pub fn encode(message: &[u8], out: &mut [u8]) -> Result<usize, Error> {
    let crc = CRC.checksum(message).to_le_bytes();
    let (start, body) = out.split_first_mut().ok_or(Error::BufferTooSmall)?;
    *start = 0;
    let mut enc = cobs::CobsEncoder::new(body);
    enc.push(message).map_err(|_| Error::BufferTooSmall)?;
    enc.push(&crc).map_err(|_| Error::BufferTooSmall)?;
    let n = enc.finalize();
    let end = body.get_mut(n).ok_or(Error::BufferTooSmall)?;
    *end = 0;
    Ok(n + 2)
}

/// A streaming receiver: bytes in, checked messages out, in a buffer of `N` bytes.
///
/// ```
/// use weldstereo_core::wire::{uart, Error};
/// let mut framed = [0u8; 32];
/// let n = uart::encode(b"hello", &mut framed).unwrap();
/// let mut rx = uart::Deframer::<64>::new();
/// // Garbage before the frame costs one rejected frame, then the receiver is in step.
/// assert!(matches!(rx.push_all(b"\x13\x37\x00"), Some(Err(Error::Cobs))));
/// let mut got = None;
/// for &b in &framed[..n] {
///     if let Some(r) = rx.push(b) {
///         got = Some(r.map(|m| m.to_vec()));
///     }
/// }
/// assert_eq!(got, Some(Ok(b"hello".to_vec())));
/// ```
pub struct Deframer<const N: usize> {
    buf: [u8; N],
    len: usize,
    overflow: bool,
}

impl<const N: usize> Default for Deframer<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Deframer<N> {
    /// An empty receiver.
    pub const fn new() -> Self {
        Self {
            buf: [0; N],
            len: 0,
            overflow: false,
        }
    }

    /// Take one byte. At a delimiter, returns the frame's message, or why it was rejected;
    /// empty frames (two delimiters in a row) are skipped.
    pub fn push(&mut self, byte: u8) -> Option<Result<&[u8], Error>> {
        if byte != 0 {
            match self.buf.get_mut(self.len) {
                Some(slot) => {
                    *slot = byte;
                    self.len += 1;
                }
                None => self.overflow = true,
            }
            return None;
        }
        let (len, overflow) = (self.len, self.overflow);
        self.len = 0;
        self.overflow = false;
        if overflow {
            return Some(Err(Error::Overflow));
        }
        if len == 0 {
            return None;
        }
        Some(self.check(len))
    }

    /// Take bytes up to the first frame end; returns that frame's result (the rest of `bytes`
    /// is not read). For tests and examples; a real receiver pushes byte by byte.
    pub fn push_all(&mut self, bytes: &[u8]) -> Option<Result<&[u8], Error>> {
        let end = bytes.iter().position(|b| *b == 0);
        let head = bytes.get(..end.unwrap_or(bytes.len())).unwrap_or(&[]);
        for &b in head {
            let _ = self.push(b);
        }
        end.and_then(|_| self.push(0))
    }

    fn check(&mut self, len: usize) -> Result<&[u8], Error> {
        let frame = self.buf.get_mut(..len).ok_or(Error::Overflow)?;
        let n = cobs::decode_in_place(frame).map_err(|_| Error::Cobs)?;
        let body = n.checked_sub(CRC_LEN).ok_or(Error::Length)?;
        let (message, crc) = frame.split_at(body);
        let crc = crc.get(..CRC_LEN).ok_or(Error::Length)?;
        if CRC.checksum(message).to_le_bytes() != crc {
            return Err(Error::Crc);
        }
        Ok(message)
    }
}
