//! UART transport: messages framed by the core's [`uart`] framing, through the `serialport`
//! crate; and the receiving side, bytes to `profiles.csv` rows.

use super::Rows;
use crate::Error;
use std::io::{Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};
use weldstereo_core::wire::{uart, Message};

/// The sending end of a serial line.
pub struct UartTx {
    port: Box<dyn serialport::SerialPort>,
    name: String,
    frame: Vec<u8>,
    /// Frame bytes written so far.
    pub bytes: usize,
}

/// Open a serial device (a UART, a USB adapter or a pseudo-terminal) at `baud`, 8N1.
fn open(path: &Path, baud: u32) -> Result<Box<dyn serialport::SerialPort>, Error> {
    if baud == 0 {
        return Err(Error("--baud: 0 is not a baud rate".into()));
    }
    let name = path.to_string_lossy();
    serialport::new(name.as_ref(), baud)
        .timeout(Duration::from_millis(100))
        .open()
        .map_err(|e| Error::file(path, format!("cannot open serial port: {e}")))
}

impl UartTx {
    /// Open `path` at `baud` for sending.
    pub fn open(path: &Path, baud: u32) -> Result<Self, Error> {
        Ok(Self {
            port: open(path, baud)?,
            name: path.display().to_string(),
            frame: vec![0; uart::MAX_FRAME],
            bytes: 0,
        })
    }

    /// Frame and send one encoded message.
    pub fn send(&mut self, message: &[u8]) -> Result<(), Error> {
        let n = uart::encode(message, &mut self.frame)
            .map_err(|e| Error(format!("uart: {e} ({} byte message)", message.len())))?;
        let bytes = self.frame.get(..n).unwrap_or(&[]);
        // A pseudo-terminal whose far end reads slowly times out a write: retry for a while
        // rather than lose the frame.
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut rest = bytes;
        while !rest.is_empty() {
            match self.port.write(rest) {
                Ok(0) => return Err(Error(format!("{}: serial port closed", self.name))),
                Ok(k) => rest = rest.get(k..).unwrap_or(&[]),
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut && Instant::now() < deadline => {
                }
                Err(e) => return Err(Error(format!("{}: write failed: {e}", self.name))),
            }
        }
        self.bytes += n;
        Ok(())
    }

    /// Wait until every byte written has left.
    pub fn flush(&mut self) -> Result<(), Error> {
        self.port
            .flush()
            .map_err(|e| Error(format!("{}: flush failed: {e}", self.name)))
    }
}

/// What a receiver made of a byte stream.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct RxStats {
    /// Messages decoded.
    pub messages: usize,
    /// Profiles among them.
    pub profiles: usize,
    /// Verdict-only messages among them.
    pub verdicts: usize,
    /// Frames rejected (CRC, COBS, length or a field out of range).
    pub rejected: usize,
}

/// Bytes to `profiles.csv` rows: feeds a [`uart::Deframer`], decodes each message.
pub struct UartRx {
    deframer: Box<uart::Deframer<{ uart::MAX_FRAME }>>,
    rows: Rows,
    /// Frames rejected so far.
    pub rejected: usize,
}

impl Default for UartRx {
    fn default() -> Self {
        Self {
            deframer: Box::new(uart::Deframer::new()),
            rows: Rows::default(),
            rejected: 0,
        }
    }
}

impl UartRx {
    /// Take bytes; `row` gets each decoded message's row.
    pub fn push(&mut self, bytes: &[u8], mut row: impl FnMut(String)) {
        for &b in bytes {
            match self.deframer.push(b) {
                Some(Ok(m)) => match Message::decode(m) {
                    Ok(msg) => row(self.rows.row(&msg)),
                    Err(_) => self.rejected += 1,
                },
                Some(Err(_)) => self.rejected += 1,
                None => {}
            }
        }
    }

    /// The counts so far.
    pub fn stats(&self) -> RxStats {
        RxStats {
            messages: self.rows.profiles + self.rows.verdicts,
            profiles: self.rows.profiles,
            verdicts: self.rows.verdicts,
            rejected: self.rejected,
        }
    }
}

/// When `listen` stops.
#[derive(Clone, Copy, Debug, Default)]
pub struct Until {
    /// After this many messages.
    pub messages: Option<usize>,
    /// After this long without a byte (once the first has come).
    pub idle: Option<Duration>,
}

/// Receive from a serial device until `until`, writing rows to `out` (flushed per row) and the
/// raw bytes to `capture`.
pub fn listen(
    path: &Path,
    baud: u32,
    until: Until,
    out: &mut dyn Write,
    mut capture: Option<&mut dyn Write>,
) -> Result<RxStats, Error> {
    let mut port = open(path, baud)?;
    let mut rx = UartRx::default();
    let mut buf = [0u8; 4096];
    let mut last: Option<Instant> = None;
    let mut failed = None;
    loop {
        if until.messages.is_some_and(|n| rx.stats().messages >= n) {
            break;
        }
        match port.read(&mut buf) {
            Ok(0) => {}
            Ok(n) => {
                last = Some(Instant::now());
                let bytes = buf.get(..n).unwrap_or(&[]);
                if let Some(c) = capture.as_mut() {
                    c.write_all(bytes)
                        .map_err(|e| Error(format!("--capture: {e}")))?;
                }
                rx.push(bytes, |row| {
                    if failed.is_none() {
                        failed = writeln!(out, "{row}").and_then(|()| out.flush()).err();
                    }
                });
                if let Some(e) = failed.take() {
                    return Err(Error(format!("writing rows: {e}")));
                }
                continue;
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(e) => return Err(Error::file(path, format!("read failed: {e}"))),
        }
        if until.idle.zip(last).is_some_and(|(d, t)| t.elapsed() >= d) {
            break;
        }
    }
    Ok(rx.stats())
}

/// Decode a raw capture of the line.
pub fn decode(bytes: &[u8], mut row: impl FnMut(String)) -> RxStats {
    let mut rx = UartRx::default();
    rx.push(bytes, &mut row);
    rx.stats()
}
