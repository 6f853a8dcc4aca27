//! `run`'s link to the robot or PLC (`--uart`, `--can`), and the `listen` and `decode` commands
//! that turn the wire back into `profiles.csv` rows.

use clap::Args;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;
use weldstereo_core::wire::Profile;
use weldstereo_host::link::budget::{Budget, Form, Link, LinkStats};
use weldstereo_host::link::can::{self, Bus, CanTx, Ids, Logged, Loopback, SocketBus};
use weldstereo_host::link::uart::{self, UartTx, Until};
use weldstereo_host::synth::truth;
use weldstereo_host::Error;

/// `run`'s link options.
#[derive(Args, Clone, Debug, Default)]
pub struct LinkArgs {
    /// Send each profile and verdict over this serial device (a UART, a USB adapter or a
    /// pseudo-terminal), COBS-framed with a CRC-32 (docs/wire.md).
    #[arg(long, value_name = "PATH")]
    uart: Option<PathBuf>,
    /// The UART's baud rate (8N1). The link budget degrades profiles to what it carries.
    #[arg(long, default_value_t = weldstereo_host::config::DEFAULT_BAUD)]
    baud: u32,
    /// Send each verdict (one frame) and profile (ISO-TP) on this SocketCAN interface, or on
    /// `loopback`, an in-memory bus with a PLC that answers flow control.
    #[arg(long, value_name = "IFACE")]
    can: Option<String>,
    /// Send profiles in 64-byte CAN FD frames (bit-rate switch on).
    #[arg(long)]
    can_fd: bool,
    /// The bus's nominal bit rate, bit/s, for the link budget.
    #[arg(long, default_value_t = weldstereo_host::config::DEFAULT_CAN_BITRATE)]
    can_bitrate: u32,
    /// The CAN FD data-phase bit rate, bit/s, for the link budget.
    #[arg(long, default_value_t = 2_000_000)]
    can_data_bitrate: u32,
    /// CAN identifiers VERDICT,PROFILE,FLOW (11-bit, hex).
    #[arg(long, default_value = "0x1A0,0x6A0,0x6A8")]
    can_ids: String,
    /// Log every CAN frame, both ways, to this file in `candump -L` format.
    #[arg(long, value_name = "FILE")]
    candump: Option<PathBuf>,
}

enum Transport {
    Uart(UartTx),
    Can(CanTx<Box<dyn Bus>>),
}

impl LinkArgs {
    /// The config file's `[link]` values where the command line (`m`) gave none.
    pub fn merge(&mut self, m: &clap::ArgMatches, c: &weldstereo_host::config::Link) {
        use weldstereo_host::config::merge;
        merge(m, "uart", &mut self.uart, c.uart.clone().map(Some).as_ref());
        merge(m, "baud", &mut self.baud, c.baud.as_ref());
        merge(m, "can", &mut self.can, c.can.clone().map(Some).as_ref());
        merge(m, "can_fd", &mut self.can_fd, c.can_fd.as_ref());
        merge(
            m,
            "can_bitrate",
            &mut self.can_bitrate,
            c.can_bitrate.as_ref(),
        );
        let data = c.can_data_bitrate.as_ref();
        merge(m, "can_data_bitrate", &mut self.can_data_bitrate, data);
        merge(m, "can_ids", &mut self.can_ids, c.can_ids.as_ref());
    }
}

/// The link of a run: transport, budget, and what went wrong.
pub struct LinkOut {
    transport: Transport,
    budget: Budget,
    buf: Vec<u8>,
    degraded_from: Option<u32>,
    errors: usize,
}

/// What `summary.json` says of the link.
#[derive(serde::Serialize)]
pub struct LinkSummary {
    #[serde(flatten)]
    stats: LinkStats,
    /// The first frame sent in less than full, if any.
    first_degraded_frame: Option<u32>,
    /// Sends that failed (the run went on; files are complete).
    send_errors: usize,
    /// CAN profile transfers the receiver did not answer or refused.
    failed_transfers: Option<usize>,
}

fn open_bus(a: &LinkArgs, iface: &str, ids: Ids) -> Result<Box<dyn Bus>, Error> {
    let bus: Box<dyn Bus> = if iface == "loopback" {
        Box::new(Loopback::new(ids))
    } else {
        Box::new(SocketBus::open(iface)?)
    };
    let Some(path) = &a.candump else {
        return Ok(bus);
    };
    let file = std::fs::File::create(path)
        .map_err(|e| Error::file(path, format!("cannot create: {e}")))?;
    Ok(Box::new(Logged::new(
        bus,
        Box::new(std::io::BufWriter::new(file)),
        iface,
    )))
}

impl LinkOut {
    /// The link `a` asks for, if any; `period_s` is the frame period until timestamps tell.
    pub fn open(a: &LinkArgs, period_s: f64) -> Result<Option<Self>, Error> {
        if a.uart.is_some() && a.can.is_some() {
            return Err(Error("--uart and --can: choose one link".into()));
        }
        if a.candump.is_some() && a.can.is_none() {
            return Err(Error(
                "--candump needs --can IFACE (or --can loopback)".into(),
            ));
        }
        let (transport, link) = if let Some(path) = &a.uart {
            let link = Link::Uart { baud: a.baud };
            (Transport::Uart(UartTx::open(path, a.baud)?), link)
        } else if let Some(iface) = &a.can {
            for (name, v) in [
                ("--can-bitrate", a.can_bitrate),
                ("--can-data-bitrate", a.can_data_bitrate),
            ] {
                if v == 0 {
                    return Err(Error(format!("{name}: 0 is not a bit rate")));
                }
            }
            let ids = Ids::parse(&a.can_ids)?;
            let bus = open_bus(a, iface, ids)?;
            let link = Link::Can {
                bitrate: a.can_bitrate,
                fd_data_bitrate: a.can_fd.then_some(a.can_data_bitrate),
            };
            (Transport::Can(CanTx::new(bus, ids, a.can_fd)), link)
        } else {
            return Ok(None);
        };
        Ok(Some(Self {
            transport,
            budget: Budget::new(link, period_s),
            buf: vec![0; Profile::MAX_LEN],
            degraded_from: None,
            errors: 0,
        }))
    }

    /// Send a frame's profile, captured at `t_s`, in the form the budget allows.
    pub fn send(&mut self, p: &Profile, t_s: f64) {
        let (form, msg) = self.budget.plan(p, t_s);
        if form != (Form::Profile { step: 1 }) && self.degraded_from.is_none() {
            self.degraded_from = Some(p.frame);
            eprintln!(
                "weldstereo: warning: {} cannot carry every profile in full at this frame rate: \
                 from frame {} some are sent with fewer points or as the verdict only \
                 (summary.json `link`)",
                self.budget.stats.link, p.frame
            );
        }
        if let Err(e) = self.transmit(p, msg.as_ref()) {
            if self.errors == 0 {
                eprintln!("weldstereo: frame {}: link: {e}", p.frame);
            }
            self.errors += 1;
        }
    }

    fn transmit(&mut self, p: &Profile, msg: Option<&Profile>) -> Result<(), Error> {
        match &mut self.transport {
            Transport::Uart(tx) => match msg {
                Some(m) => {
                    let n = m.encode(&mut self.buf).map_err(|e| Error(e.to_string()))?;
                    tx.send(self.buf.get(..n).unwrap_or(&[]))
                }
                None => tx.send(&p.verdict_msg().encode()),
            },
            Transport::Can(tx) => tx.send(&p.verdict_msg(), msg),
        }
    }

    /// Flush the link and say what it carried.
    pub fn finish(mut self) -> LinkSummary {
        let failed_transfers = match &mut self.transport {
            Transport::Uart(tx) => {
                if let Err(e) = tx.flush() {
                    eprintln!("weldstereo: link: {e}");
                    self.errors += 1;
                }
                None
            }
            Transport::Can(tx) => {
                if let Err(e) = tx.bus.flush() {
                    eprintln!("weldstereo: link: {e}");
                    self.errors += 1;
                }
                Some(tx.failed_transfers)
            }
        };
        if self.errors > 1 {
            eprintln!("weldstereo: link: {} sends failed", self.errors);
        }
        LinkSummary {
            stats: self.budget.stats.clone(),
            first_degraded_frame: self.degraded_from,
            send_errors: self.errors,
            failed_transfers,
        }
    }
}

#[derive(Args)]
pub struct ListenArgs {
    /// The serial device to read (the far end of `run --uart`).
    #[arg(long, value_name = "PATH")]
    uart: PathBuf,
    /// Baud rate (8N1).
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// Write the rows here (default: stdout); flushed per row.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also keep the raw bytes received, for `decode --uart-capture`.
    #[arg(long, value_name = "FILE")]
    capture: Option<PathBuf>,
    /// Stop after this many messages (default: run until stopped).
    #[arg(long)]
    count: Option<usize>,
    /// Stop after this many seconds without a byte, once data has come.
    #[arg(long, value_name = "S")]
    idle: Option<f64>,
}

fn create(path: &Path) -> Result<Box<dyn Write>, Error> {
    let f = std::fs::File::create(path)
        .map_err(|e| Error::file(path, format!("cannot create: {e}")))?;
    Ok(Box::new(std::io::BufWriter::new(f)))
}

fn rows_out(path: Option<&PathBuf>) -> Result<Box<dyn Write>, Error> {
    let mut out = match path {
        Some(p) => create(p)?,
        None => Box::new(std::io::stdout()),
    };
    writeln!(out, "{}", truth::HEADER).map_err(|e| Error(format!("writing rows: {e}")))?;
    Ok(out)
}

pub fn listen(a: &ListenArgs) -> Result<(), Error> {
    let idle = match a.idle {
        Some(s) if !(s.is_finite() && s > 0.0) => {
            return Err(Error(format!("--idle: {s} is not a positive time")))
        }
        s => s.map(Duration::from_secs_f64),
    };
    let mut out = rows_out(a.out.as_ref())?;
    let mut capture = a.capture.as_deref().map(create).transpose()?;
    let until = Until {
        messages: a.count,
        idle,
    };
    let stats = uart::listen(
        &a.uart,
        a.baud,
        until,
        &mut out,
        capture.as_mut().map(|c| c as &mut dyn Write),
    )?;
    out.flush()
        .map_err(|e| Error(format!("writing rows: {e}")))?;
    if let Some(c) = capture.as_mut() {
        c.flush().map_err(|e| Error(format!("--capture: {e}")))?;
    }
    eprintln!(
        "weldstereo: {} messages ({} profiles, {} verdicts only), {} frames rejected",
        stats.messages, stats.profiles, stats.verdicts, stats.rejected
    );
    Ok(())
}

#[derive(Args)]
pub struct DecodeArgs {
    /// Raw bytes of a UART line (`listen --capture`, or `cat /dev/ttyUSB0 > FILE`).
    #[arg(long, value_name = "FILE", conflicts_with = "candump")]
    uart_capture: Option<PathBuf>,
    /// A `candump -L` log of the CAN bus (`run --candump`, or `candump -L can0`).
    #[arg(long, value_name = "FILE")]
    candump: Option<PathBuf>,
    /// CAN identifiers VERDICT,PROFILE,FLOW (11-bit, hex).
    #[arg(long, default_value = "0x1A0,0x6A0,0x6A8")]
    can_ids: String,
    /// Write the rows here (default: stdout).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn decode(a: &DecodeArgs) -> Result<(), Error> {
    let ids = Ids::parse(&a.can_ids)?;
    let mut rows = Vec::new();
    let (profiles, verdicts, rejected) = match (&a.uart_capture, &a.candump) {
        (Some(path), None) => {
            let bytes =
                std::fs::read(path).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
            let s = uart::decode(&bytes, |r| rows.push(r));
            (s.profiles, s.verdicts, s.rejected)
        }
        (None, Some(path)) => can::decode_log(path, ids, |r| rows.push(r))?,
        _ => {
            return Err(Error(
                "decode: give --uart-capture FILE or --candump FILE".into(),
            ))
        }
    };
    let mut out = rows_out(a.out.as_ref())?;
    for r in &rows {
        writeln!(out, "{r}").map_err(|e| Error(format!("writing rows: {e}")))?;
    }
    out.flush()
        .map_err(|e| Error(format!("writing rows: {e}")))?;
    eprintln!(
        "weldstereo: {} rows ({profiles} profiles, {verdicts} verdicts only), {rejected} frames rejected",
        rows.len()
    );
    Ok(())
}
