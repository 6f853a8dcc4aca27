//! ISO 15765-2 (ISO-TP) transport over CAN, normal addressing, on `embedded-can` frames.
//!
//! A message that fits one frame goes as a single frame (SF); a longer one as a first frame
//! (FF), then consecutive frames (CF) once the receiver's flow control (FC) allows them. Classic
//! CAN frames carry 8 bytes; CAN FD frames 64 ([`Link::Fd`], the 2016 edition's escape
//! single frame for 8-62 bytes). Frames are padded with `0xCC` to 8 bytes on classic CAN and to
//! the next valid FD length on CAN FD.
//!
//! The [`Sender`] yields frames and waits where the protocol waits; the [`Receiver`] takes frame
//! data and returns the flow control to send and each whole message. Neither holds a bus: the
//! caller moves frames, so the same code runs on a bxCAN, a SocketCAN socket or a loopback.
//!
//! ```
//! use weldstereo_core::wire::isotp::{CanFrame, Link, Receiver, Rx, Sender, Tx};
//! use embedded_can::{Frame, StandardId};
//! let id = StandardId::new(0x6A0).unwrap();
//! let message: Vec<u8> = (0..100).collect();
//! let mut tx = Sender::new(&message, Link::Classic).unwrap();
//! let mut rx = Receiver::<4095>::new();
//! let mut got = Vec::new();
//! loop {
//!     match tx.poll::<CanFrame>(id.into()) {
//!         Tx::Frame(Ok(f)) => match rx.push(f.data()) {
//!             Rx::FlowControl(fc) => tx.on_flow_control(&fc).unwrap(),
//!             Rx::Message(m) => got = m.to_vec(),
//!             _ => {}
//!         },
//!         Tx::Done => break,
//!         other => panic!("{other:?}"),
//!     }
//! }
//! assert_eq!(got, message);
//! ```

use super::Error;
use embedded_can::{Frame, Id};

/// Padding byte of unused frame bytes.
pub const PADDING: u8 = 0xCC;
/// Longest ISO-TP message with a 12-bit first-frame length.
pub const MAX_MESSAGE: usize = 4095;

/// The bus: classic CAN (8-byte frames) or CAN FD (64-byte frames).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Link {
    /// Classic CAN, 8 data bytes.
    Classic,
    /// CAN FD, 64 data bytes.
    Fd,
}

impl Link {
    /// Data bytes per frame.
    pub const fn frame_len(self) -> usize {
        match self {
            Self::Classic => 8,
            Self::Fd => 64,
        }
    }

    /// Frames that carry a `len`-byte message (flow control not counted).
    ///
    /// ```
    /// use weldstereo_core::wire::isotp::Link;
    /// assert_eq!(Link::Classic.frames_for(7), 1);
    /// assert_eq!(Link::Classic.frames_for(8), 2);
    /// assert_eq!(Link::Classic.frames_for(20), 3);
    /// assert_eq!(Link::Fd.frames_for(62), 1);
    /// assert_eq!(Link::Fd.frames_for(125), 2);
    /// ```
    pub const fn frames_for(self, len: usize) -> usize {
        let f = self.frame_len();
        if len <= f - 2 || len <= 7 {
            return 1;
        }
        1 + (len - (f - 2)).div_ceil(f - 1)
    }

    fn pad(self, n: usize) -> usize {
        match self {
            Self::Classic => 8,
            Self::Fd => match n {
                0..=8 => 8,
                9..=12 => 12,
                13..=16 => 16,
                17..=20 => 20,
                21..=24 => 24,
                25..=32 => 32,
                33..=48 => 48,
                _ => 64,
            },
        }
    }
}

/// A CAN frame of up to 64 data bytes: classic or FD, for loopbacks, logs and firmware without
/// a HAL frame type.
///
/// ```
/// use weldstereo_core::wire::isotp::CanFrame;
/// use embedded_can::{Frame, StandardId};
/// let f = CanFrame::new(StandardId::new(0x12).unwrap(), &[1, 2, 3]).unwrap();
/// assert_eq!(f.data(), &[1, 2, 3]);
/// assert!(CanFrame::new(StandardId::new(0x12).unwrap(), &[0; 65]).is_none());
/// ```
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CanFrame {
    id: Id,
    data: heapless::Vec<u8, 64>,
}

impl Frame for CanFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        Some(Self {
            id: id.into(),
            data: heapless::Vec::from_slice(data).ok()?,
        })
    }
    fn new_remote(_id: impl Into<Id>, _dlc: usize) -> Option<Self> {
        None
    }
    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }
    fn is_remote_frame(&self) -> bool {
        false
    }
    fn id(&self) -> Id {
        self.id
    }
    fn dlc(&self) -> usize {
        self.data.len()
    }
    fn data(&self) -> &[u8] {
        &self.data
    }
}

/// What a [`Sender`] does next.
#[derive(Debug)]
pub enum Tx<F> {
    /// Send this frame (an error when the frame type refuses its length).
    Frame(Result<F, Error>),
    /// Wait for the receiver's flow control ([`Sender::on_flow_control`]).
    WaitFlowControl,
    /// The whole message is sent.
    Done,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TxState {
    First,
    Wait,
    Send,
    Done,
}

/// Sends one message as ISO-TP frames.
pub struct Sender<'a> {
    data: &'a [u8],
    link: Link,
    at: usize,
    seq: u8,
    block_left: Option<u8>,
    state: TxState,
    separation_us: u32,
}

impl<'a> Sender<'a> {
    /// A sender of `data` (at most [`MAX_MESSAGE`] bytes).
    pub fn new(data: &'a [u8], link: Link) -> Result<Self, Error> {
        if data.len() > MAX_MESSAGE {
            return Err(Error::Length);
        }
        Ok(Self {
            data,
            link,
            at: 0,
            seq: 1,
            block_left: None,
            state: TxState::First,
            separation_us: 0,
        })
    }

    /// The minimum gap between consecutive frames the receiver asked for, µs.
    pub fn separation_us(&self) -> u32 {
        self.separation_us
    }

    /// The next step.
    pub fn poll<F: Frame>(&mut self, id: Id) -> Tx<F> {
        match self.state {
            TxState::First => Tx::Frame(self.first(id)),
            TxState::Wait => Tx::WaitFlowControl,
            TxState::Send => Tx::Frame(self.consecutive(id)),
            TxState::Done => Tx::Done,
        }
    }

    /// Take the receiver's flow-control frame data.
    pub fn on_flow_control(&mut self, fc: &[u8]) -> Result<(), Error> {
        if self.state != TxState::Wait {
            return Err(Error::Sequence);
        }
        let [pci, bs, st] = *fc.get(..3).ok_or(Error::Length)? else {
            return Err(Error::Length);
        };
        match pci {
            0x30 => {
                self.block_left = (bs != 0).then_some(bs);
                self.separation_us = separation_us(st);
                self.state = TxState::Send;
                Ok(())
            }
            0x31 => Ok(()),
            0x32 => {
                self.state = TxState::Done;
                Err(Error::Refused)
            }
            _ => Err(Error::Sequence),
        }
    }

    fn first<F: Frame>(&mut self, id: Id) -> Result<F, Error> {
        let len = self.data.len();
        let f = self.link.frame_len();
        let mut buf = [PADDING; 64];
        if len <= 7 || len <= f - 2 {
            let head = if len <= 7 { 1 } else { 2 };
            if head == 1 {
                put(&mut buf, 0, &[len as u8]);
            } else {
                put(&mut buf, 0, &[0, len as u8]);
            }
            put(&mut buf, head, self.data);
            self.state = TxState::Done;
            return frame(id, &buf, self.link.pad(head + len));
        }
        put(&mut buf, 0, &[0x10 | (len >> 8) as u8, len as u8]);
        let n = f - 2;
        put(&mut buf, 2, self.data.get(..n).unwrap_or(&[]));
        self.at = n;
        self.state = TxState::Wait;
        frame(id, &buf, f)
    }

    fn consecutive<F: Frame>(&mut self, id: Id) -> Result<F, Error> {
        let f = self.link.frame_len();
        let rest = self.data.get(self.at..).unwrap_or(&[]);
        let n = rest.len().min(f - 1);
        let mut buf = [PADDING; 64];
        put(&mut buf, 0, &[0x20 | self.seq]);
        put(&mut buf, 1, rest.get(..n).unwrap_or(&[]));
        self.seq = (self.seq + 1) & 0x0F;
        self.at += n;
        if self.at >= self.data.len() {
            self.state = TxState::Done;
        } else if let Some(left) = self.block_left {
            self.block_left = Some(left - 1).filter(|l| *l > 0);
            if self.block_left.is_none() {
                self.state = TxState::Wait;
            }
        }
        frame(id, &buf, self.link.pad(1 + n))
    }
}

/// What a [`Receiver`] made of a frame.
#[derive(Debug, PartialEq, Eq)]
pub enum Rx<'a> {
    /// Nothing yet: part of a message.
    Nothing,
    /// Send this flow control (continue to send, all frames, no gap).
    FlowControl([u8; 8]),
    /// A whole message.
    Message(&'a [u8]),
    /// The frame does not fit the transfer in progress; the transfer is dropped.
    Error(Error),
}

/// Reassembles ISO-TP messages of up to `N` bytes. It accepts a new first or single frame at
/// any time; an interrupted transfer is counted in [`aborted`](Self::aborted).
pub struct Receiver<const N: usize> {
    buf: [u8; N],
    len: usize,
    expected: usize,
    seq: u8,
    active: bool,
    /// Transfers dropped before their end (a frame lost, out of order, or a new transfer).
    pub aborted: u32,
}

impl<const N: usize> Default for Receiver<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Receiver<N> {
    /// An idle receiver.
    pub const fn new() -> Self {
        Self {
            buf: [0; N],
            len: 0,
            expected: 0,
            seq: 0,
            active: false,
            aborted: 0,
        }
    }

    /// Take one frame's data.
    pub fn push(&mut self, data: &[u8]) -> Rx<'_> {
        let Some(&pci) = data.first() else {
            return Rx::Error(Error::Length);
        };
        match pci >> 4 {
            0 => self.single(data),
            1 => self.first(data),
            2 => self.consecutive(data),
            3 => Rx::Nothing,
            _ => Rx::Error(Error::Sequence),
        }
    }

    fn abort(&mut self) {
        if self.active {
            self.aborted += 1;
        }
        self.active = false;
    }

    fn single(&mut self, data: &[u8]) -> Rx<'_> {
        self.abort();
        let (len, head) = match data.first().map(|b| b & 0x0F) {
            Some(0) => (data.get(1).copied().unwrap_or(0) as usize, 2),
            Some(n) => (n as usize, 1),
            None => return Rx::Error(Error::Length),
        };
        match (data.get(head..head + len), self.buf.get_mut(..len)) {
            (Some(src), Some(dst)) if len > 0 => {
                dst.copy_from_slice(src);
                Rx::Message(dst)
            }
            _ => Rx::Error(Error::Length),
        }
    }

    fn first(&mut self, data: &[u8]) -> Rx<'_> {
        self.abort();
        let (Some(&a), Some(&b)) = (data.first(), data.get(1)) else {
            return Rx::Error(Error::Length);
        };
        let len = ((a as usize & 0x0F) << 8) | b as usize;
        let part = data.get(2..).unwrap_or(&[]);
        if len > N || len <= part.len() {
            let mut fc = [PADDING; 8];
            put(&mut fc, 0, &[0x32, 0, 0]);
            return if len > N {
                Rx::FlowControl(fc)
            } else {
                Rx::Error(Error::Length)
            };
        }
        put(&mut self.buf, 0, part);
        self.len = part.len();
        self.expected = len;
        self.seq = 1;
        self.active = true;
        let mut fc = [PADDING; 8];
        put(&mut fc, 0, &[0x30, 0, 0]);
        Rx::FlowControl(fc)
    }

    fn consecutive(&mut self, data: &[u8]) -> Rx<'_> {
        let seq = data.first().map_or(0xFF, |b| b & 0x0F);
        if !self.active || seq != self.seq {
            self.abort();
            return Rx::Error(Error::Sequence);
        }
        let n = (self.expected - self.len).min(data.len().saturating_sub(1));
        put(&mut self.buf, self.len, data.get(1..1 + n).unwrap_or(&[]));
        self.len += n;
        self.seq = (self.seq + 1) & 0x0F;
        if self.len < self.expected {
            return Rx::Nothing;
        }
        self.active = false;
        Rx::Message(self.buf.get(..self.expected).unwrap_or(&[]))
    }
}

/// STmin: 0-127 ms, or 100-900 µs as 0xF1-0xF9; reserved values mean the longest, 127 ms.
fn separation_us(st: u8) -> u32 {
    match st {
        0..=0x7F => st as u32 * 1000,
        0xF1..=0xF9 => (st as u32 - 0xF0) * 100,
        _ => 127_000,
    }
}

fn put(buf: &mut [u8], at: usize, src: &[u8]) {
    if let Some(dst) = buf.get_mut(at..at + src.len()) {
        dst.copy_from_slice(src);
    }
}

fn frame<F: Frame>(id: Id, buf: &[u8; 64], len: usize) -> Result<F, Error> {
    let data = buf.get(..len).ok_or(Error::Length)?;
    F::new(id, data).ok_or(Error::BufferTooSmall)
}
