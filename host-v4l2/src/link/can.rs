//! CAN transport: each frame's verdict in one classic frame, its profile over ISO-TP (classic
//! CAN or CAN FD), on a SocketCAN interface or a loopback; every frame on the bus can be logged
//! in `candump -L` format, and such a log decodes back to `profiles.csv` rows.

use super::Rows;
use crate::Error;
use embedded_can::{Frame as _, Id, StandardId};
use socketcan::dump::CanDumpRecord;
use socketcan::{CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, Socket};
use std::collections::VecDeque;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};
use weldstereo_core::wire::isotp::{Link, Receiver, Rx, Sender, Tx};
use weldstereo_core::wire::{Message, Profile, VerdictMsg};

/// The three identifiers (11-bit).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ids {
    /// Verdict frames, sensor to PLC.
    pub verdict: StandardId,
    /// Profile transfers (ISO-TP), sensor to PLC.
    pub profile: StandardId,
    /// ISO-TP flow control, PLC to sensor.
    pub flow_control: StandardId,
}

impl Default for Ids {
    fn default() -> Self {
        let id = |v| StandardId::new(v).unwrap_or(StandardId::ZERO);
        Self {
            verdict: id(0x1A0),
            profile: id(0x6A0),
            flow_control: id(0x6A8),
        }
    }
}

impl Ids {
    /// Parse `VERDICT,PROFILE,FLOW` (hex, `0x` optional), as `--can-ids` takes them.
    ///
    /// ```
    /// use weldstereo_host::link::can::Ids;
    /// let ids = Ids::parse("0x100,200,0x208").unwrap();
    /// assert_eq!(ids.profile.as_raw(), 0x200);
    /// assert!(Ids::parse("0x100,0x900,0x208").is_err());
    /// assert!(Ids::parse("0x100,0x100,0x208").is_err());
    /// ```
    pub fn parse(text: &str) -> Result<Self, Error> {
        let parts: Vec<&str> = text.split(',').map(str::trim).collect();
        let [v, p, f] = parts.as_slice() else {
            return Err(Error(format!(
                "--can-ids: '{text}' is not VERDICT,PROFILE,FLOW (three hex identifiers)"
            )));
        };
        let id = |s: &str| {
            u16::from_str_radix(s.trim_start_matches("0x").trim_start_matches("0X"), 16)
                .ok()
                .and_then(StandardId::new)
                .ok_or_else(|| Error(format!("--can-ids: '{s}' is not an 11-bit hex identifier")))
        };
        let ids = Self {
            verdict: id(v)?,
            profile: id(p)?,
            flow_control: id(f)?,
        };
        let raw = [ids.verdict, ids.profile, ids.flow_control].map(|i| i.as_raw());
        if raw[0] == raw[1] || raw[1] == raw[2] || raw[0] == raw[2] {
            return Err(Error(format!("--can-ids: '{text}' repeats an identifier")));
        }
        Ok(ids)
    }
}

/// A CAN bus: frames out, frames in.
pub trait Bus {
    /// Send one frame.
    fn send(&mut self, frame: &CanAnyFrame) -> Result<(), Error>;
    /// The next frame from the bus, if one comes within `timeout`.
    fn recv(&mut self, timeout: Duration) -> Result<Option<CanAnyFrame>, Error>;
    /// Write out anything buffered (a log).
    fn flush(&mut self) -> Result<(), Error> {
        Ok(())
    }
}

/// A SocketCAN interface (classic and FD frames).
pub struct SocketBus {
    socket: CanFdSocket,
    name: String,
}

impl SocketBus {
    /// Open interface `name` (e.g. `can0`, `vcan0`).
    pub fn open(name: &str) -> Result<Self, Error> {
        let socket = CanFdSocket::open(name)
            .map_err(|e| Error(format!("--can {name}: cannot open the CAN interface: {e}")))?;
        Ok(Self {
            socket,
            name: name.to_string(),
        })
    }
}

impl Bus for SocketBus {
    fn send(&mut self, frame: &CanAnyFrame) -> Result<(), Error> {
        self.socket
            .write_frame_insist(frame)
            .map_err(|e| Error(format!("{}: write failed: {e}", self.name)))
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<CanAnyFrame>, Error> {
        match self.socket.read_frame_timeout(timeout) {
            Ok(f) => Ok(Some(f)),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::TimedOut) => Ok(None),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(Error(format!("{}: read failed: {e}", self.name))),
        }
    }
}

/// A bus with a PLC on it, in memory: the far end reassembles every profile transfer and
/// answers its flow control, as a PLC's ISO-TP stack does. For tests and for trying the
/// output without hardware (`--can loopback`).
pub struct Loopback {
    ids: Ids,
    rx: Box<Receiver<{ Profile::MAX_LEN }>>,
    replies: VecDeque<CanAnyFrame>,
    /// Every frame that crossed the bus, both directions, in order.
    pub frames: Vec<CanAnyFrame>,
    /// Messages the far end received.
    pub received: Vec<Message>,
}

impl Loopback {
    /// A loopback bus with a PLC on `ids`.
    pub fn new(ids: Ids) -> Self {
        Self {
            ids,
            rx: Box::new(Receiver::new()),
            replies: VecDeque::new(),
            frames: Vec::new(),
            received: Vec::new(),
        }
    }
}

impl Bus for Loopback {
    fn send(&mut self, frame: &CanAnyFrame) -> Result<(), Error> {
        self.frames.push(*frame);
        let id = frame.id();
        if id == Id::Standard(self.ids.verdict) {
            if let Ok(v) = VerdictMsg::decode(frame.data()) {
                self.received.push(Message::Verdict(v));
            }
        } else if id == Id::Standard(self.ids.profile) {
            match self.rx.push(frame.data()) {
                Rx::FlowControl(fc) => {
                    let reply = CanDataFrame::new(self.ids.flow_control, &fc)
                        .ok_or_else(|| Error("loopback: flow-control frame".into()))?;
                    self.replies.push_back(CanAnyFrame::Normal(reply));
                }
                Rx::Message(m) => {
                    if let Ok(msg) = Message::decode(m) {
                        self.received.push(msg);
                    }
                }
                Rx::Nothing | Rx::Error(_) => {}
            }
        }
        Ok(())
    }

    fn recv(&mut self, _timeout: Duration) -> Result<Option<CanAnyFrame>, Error> {
        let f = self.replies.pop_front();
        if let Some(f) = &f {
            self.frames.push(*f);
        }
        Ok(f)
    }
}

/// A bus that writes every frame, both ways, to a `candump -L` log.
pub struct Logged<B> {
    bus: B,
    log: Box<dyn Write + Send>,
    iface: String,
    start: Instant,
    epoch_us: u64,
}

impl<B: Bus> Logged<B> {
    /// Log `bus` as interface `iface` to `log`.
    pub fn new(bus: B, log: Box<dyn Write + Send>, iface: &str) -> Self {
        let epoch_us = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64);
        Self {
            bus,
            log,
            iface: iface.to_string(),
            start: Instant::now(),
            epoch_us,
        }
    }

    /// The bus inside.
    pub fn inner(&self) -> &B {
        &self.bus
    }

    fn write(&mut self, frame: &CanAnyFrame) -> Result<(), Error> {
        let record = CanDumpRecord {
            t_us: self.epoch_us + self.start.elapsed().as_micros() as u64,
            device: self.iface.clone(),
            frame: *frame,
            direction: None,
        };
        writeln!(self.log, "{record}").map_err(|e| Error(format!("--candump: {e}")))
    }
}

impl<B: Bus> Bus for Logged<B> {
    fn send(&mut self, frame: &CanAnyFrame) -> Result<(), Error> {
        self.bus.send(frame)?;
        self.write(frame)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<CanAnyFrame>, Error> {
        let f = self.bus.recv(timeout)?;
        if let Some(f) = &f {
            self.write(f)?;
        }
        Ok(f)
    }

    fn flush(&mut self) -> Result<(), Error> {
        self.bus.flush()?;
        self.log
            .flush()
            .map_err(|e| Error(format!("--candump: {e}")))
    }
}

/// How long the sender waits for the receiver's flow control (ISO 15765-2's N_Bs is 1 s; a
/// profile older than this is no use to the robot).
pub const FLOW_CONTROL_TIMEOUT: Duration = Duration::from_millis(100);

/// The sending end: verdicts and profiles on a [`Bus`].
pub struct CanTx<B> {
    /// The bus.
    pub bus: B,
    ids: Ids,
    link: Link,
    buf: Vec<u8>,
    /// Profile transfers the receiver did not answer in time or refused.
    pub failed_transfers: usize,
    /// Frames sent.
    pub frames: usize,
}

impl<B: Bus> CanTx<B> {
    /// A sender on `bus`; `fd` sends profiles in 64-byte CAN FD frames (with bit-rate switch).
    pub fn new(bus: B, ids: Ids, fd: bool) -> Self {
        Self {
            bus,
            ids,
            link: if fd { Link::Fd } else { Link::Classic },
            buf: vec![0; Profile::MAX_LEN],
            failed_transfers: 0,
            frames: 0,
        }
    }

    /// Send one frame's verdict, then its profile when given.
    pub fn send(&mut self, verdict: &VerdictMsg, profile: Option<&Profile>) -> Result<(), Error> {
        let v = CanDataFrame::new(self.ids.verdict, &verdict.encode())
            .ok_or_else(|| Error("can: verdict frame".into()))?;
        self.bus.send(&CanAnyFrame::Normal(v))?;
        self.frames += 1;
        if let Some(p) = profile {
            let n = p
                .encode(&mut self.buf)
                .map_err(|e| Error(format!("can: profile: {e}")))?;
            let bytes = self.buf.get(..n).unwrap_or(&[]).to_vec();
            if let Err(e) = self.transfer(&bytes) {
                self.failed_transfers += 1;
                if !matches!(e, Transfer::NoAnswer | Transfer::Refused) {
                    return Err(Error(format!("can: {e:?}")));
                }
            }
        }
        Ok(())
    }

    fn frame(&self, data: &[u8]) -> Option<CanAnyFrame> {
        match self.link {
            Link::Classic => CanDataFrame::new(self.ids.profile, data).map(CanAnyFrame::Normal),
            Link::Fd => CanFdFrame::new(self.ids.profile, data).map(|mut f| {
                f.set_brs(true);
                CanAnyFrame::Fd(f)
            }),
        }
    }

    fn transfer(&mut self, bytes: &[u8]) -> Result<(), Transfer> {
        let mut tx = Sender::new(bytes, self.link).map_err(|_| Transfer::Frame)?;
        let id = Id::Standard(self.ids.profile);
        loop {
            match tx.poll::<weldstereo_core::wire::isotp::CanFrame>(id) {
                Tx::Frame(Ok(f)) => {
                    let frame = self.frame(f.data()).ok_or(Transfer::Frame)?;
                    self.bus.send(&frame).map_err(Transfer::Bus)?;
                    self.frames += 1;
                    let gap = tx.separation_us();
                    if gap > 0 {
                        std::thread::sleep(Duration::from_micros(gap as u64));
                    }
                }
                Tx::Frame(Err(_)) => return Err(Transfer::Frame),
                Tx::WaitFlowControl => {
                    let fc = self.flow_control()?;
                    tx.on_flow_control(&fc).map_err(|_| Transfer::Refused)?;
                }
                Tx::Done => return Ok(()),
            }
        }
    }

    fn flow_control(&mut self) -> Result<Vec<u8>, Transfer> {
        let deadline = Instant::now() + FLOW_CONTROL_TIMEOUT;
        let want = Id::Standard(self.ids.flow_control);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(Transfer::NoAnswer);
            }
            match self.bus.recv(left).map_err(Transfer::Bus)? {
                Some(f) if f.id() == want => return Ok(f.data().to_vec()),
                Some(_) => {}
                None => return Err(Transfer::NoAnswer),
            }
        }
    }
}

#[derive(Debug)]
enum Transfer {
    NoAnswer,
    Refused,
    Frame,
    #[allow(dead_code)] // shown through Debug
    Bus(Error),
}

/// Frames off the bus to `profiles.csv` rows: the verdict of a frame waits for its profile;
/// a frame whose profile did not come (verdict only) gives the verdict's row.
pub struct CanRx {
    ids: Ids,
    rx: Box<Receiver<{ Profile::MAX_LEN }>>,
    pending: Option<VerdictMsg>,
    rows: Rows,
    /// Frames on the two sensor identifiers that did not decode.
    pub rejected: usize,
}

impl CanRx {
    /// A receiver for `ids`.
    pub fn new(ids: Ids) -> Self {
        Self {
            ids,
            rx: Box::new(Receiver::new()),
            pending: None,
            rows: Rows::default(),
            rejected: 0,
        }
    }

    /// Take one frame off the bus.
    pub fn push(&mut self, id: Id, data: &[u8], mut row: impl FnMut(String)) {
        if id == Id::Standard(self.ids.verdict) {
            match VerdictMsg::decode(data) {
                Ok(v) => {
                    if let Some(p) = self.pending.replace(v) {
                        row(self.rows.row(&Message::Verdict(p)));
                    }
                }
                Err(_) => self.rejected += 1,
            }
        } else if id == Id::Standard(self.ids.profile) {
            match self.rx.push(data) {
                Rx::Message(m) => match Message::decode(m) {
                    Ok(Message::Profile(p)) => {
                        if let Some(v) = self.pending.take() {
                            if v.frame != p.frame as u16 {
                                row(self.rows.row(&Message::Verdict(v)));
                            }
                        }
                        row(self.rows.row(&Message::Profile(p)));
                    }
                    _ => self.rejected += 1,
                },
                Rx::Error(_) => self.rejected += 1,
                Rx::Nothing | Rx::FlowControl(_) => {}
            }
        }
    }

    /// The last frame's verdict, if its profile never came.
    pub fn finish(&mut self, mut row: impl FnMut(String)) {
        if let Some(v) = self.pending.take() {
            row(self.rows.row(&Message::Verdict(v)));
        }
    }

    /// Profiles and verdict-only rows so far.
    pub fn counts(&self) -> (usize, usize) {
        (self.rows.profiles, self.rows.verdicts)
    }
}

/// Decode a `candump -L` log (`candump -L can0 > FILE`, or `run --candump FILE`).
pub fn decode_log(
    path: &Path,
    ids: Ids,
    mut row: impl FnMut(String),
) -> Result<(usize, usize, usize), Error> {
    let reader = socketcan::dump::Reader::from_file(path)
        .map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    let mut rx = CanRx::new(ids);
    for (line, record) in reader.enumerate() {
        let record = record.map_err(|e| {
            Error::file(
                path,
                format!("line {}: not a candump -L record: {e}", line + 1),
            )
        })?;
        let f = &record.frame;
        rx.push(f.id(), f.data(), &mut row);
    }
    rx.finish(&mut row);
    let (p, v) = rx.counts();
    Ok((p, v, rx.rejected))
}

impl<B: Bus + ?Sized> Bus for Box<B> {
    fn send(&mut self, frame: &CanAnyFrame) -> Result<(), Error> {
        (**self).send(frame)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<CanAnyFrame>, Error> {
        (**self).recv(timeout)
    }

    fn flush(&mut self) -> Result<(), Error> {
        (**self).flush()
    }
}
