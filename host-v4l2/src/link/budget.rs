//! The link budget: how long each message occupies the link, and which form of a profile to
//! send so that the link never falls more than one frame behind.
//!
//! The budget runs on the frames' capture times, not the wall clock, so the same session
//! degrades the same frames on every run, however fast the host processes it. Each message is
//! sent in the richest form that is on the wire before the next frame is due:
//! every point, every 2nd, every 4th, no points, then the verdict alone. A verdict is always
//! sent, even late; late ones are counted.

use weldstereo_core::wire::isotp::Link as CanLink;
use weldstereo_core::wire::{Profile, VerdictMsg};

/// The physical link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Link {
    /// A UART at this many bit/s, 8N1 (10 bit times per byte).
    Uart {
        /// Bits per second.
        baud: u32,
    },
    /// A CAN bus: the verdict in one classic frame on every frame, the profile over ISO-TP.
    Can {
        /// Nominal (arbitration) bit rate, bit/s.
        bitrate: u32,
        /// CAN FD data-phase bit rate, bit/s; `None` for classic CAN.
        fd_data_bitrate: Option<u32>,
    },
}

/// Bits of a classic data frame besides its data, with stuffing at its worst-case average
/// (SOF, 11-bit id, control, CRC, ACK, EOF, interframe: 47 bits, plus 20 % stuff bits).
const CAN_OVERHEAD_BITS: f64 = 47.0 * 1.2;
/// Bits of an FD frame sent at the nominal rate (arbitration, control, ACK, EOF, interframe).
const FD_NOMINAL_BITS: f64 = 30.0;
/// Bits of an FD frame's data phase besides the data (CRC-17/21, stuff count, BRS/ESI).
const FD_DATA_OVERHEAD_BITS: f64 = 28.0;

impl Link {
    /// Seconds on the wire for one message of `len` bytes in the link's framing (a CAN profile:
    /// its ISO-TP frames and the receiver's flow control).
    ///
    /// ```
    /// use weldstereo_host::link::budget::Link;
    /// let uart = Link::Uart { baud: 115_200 };
    /// // 100 bytes + CRC + COBS + 2 delimiters = 107 bytes of 10 bits.
    /// assert!((uart.seconds(100) - 1070.0 / 115_200.0).abs() < 1e-9);
    /// ```
    pub fn seconds(&self, len: usize) -> f64 {
        match *self {
            Self::Uart { baud } => {
                let bytes = len + 4 + 2 + (len + 4).div_ceil(254);
                bytes as f64 * 10.0 / baud as f64
            }
            Self::Can {
                bitrate,
                fd_data_bitrate,
            } => {
                let frame = |data: usize| match fd_data_bitrate {
                    None => (CAN_OVERHEAD_BITS + 64.0) / bitrate as f64,
                    Some(rate) => {
                        FD_NOMINAL_BITS / bitrate as f64
                            + (data as f64 * 8.0 + FD_DATA_OVERHEAD_BITS) * 1.1 / rate as f64
                    }
                };
                let link = if fd_data_bitrate.is_some() {
                    CanLink::Fd
                } else {
                    CanLink::Classic
                };
                let frames = link.frames_for(len);
                let fc = if frames > 1 { frame(8) } else { 0.0 };
                frames as f64 * frame(link.frame_len()) + fc
            }
        }
    }

    /// Seconds on the wire for a frame's messages: the profile in `profile_len` bytes (`None`:
    /// the verdict alone). On CAN the verdict frame goes with every profile.
    pub fn message_seconds(&self, profile_len: Option<usize>) -> f64 {
        let verdict = self.seconds(VerdictMsg::LEN);
        match (self, profile_len) {
            (_, None) => verdict,
            (Self::Uart { .. }, Some(n)) => self.seconds(n),
            (Self::Can { .. }, Some(n)) => self.seconds(n) + verdict,
        }
    }

    /// A short name, e.g. `UART 115200 baud`.
    pub fn describe(&self) -> String {
        match self {
            Self::Uart { baud } => format!("UART {baud} baud"),
            Self::Can {
                bitrate,
                fd_data_bitrate: None,
            } => format!("CAN {bitrate} bit/s"),
            Self::Can {
                bitrate,
                fd_data_bitrate: Some(d),
            } => format!("CAN FD {bitrate}/{d} bit/s"),
        }
    }
}

/// The form a profile was sent in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    /// Every point (`step` 1), or every `step`th point, or none (`step` 0).
    Profile {
        /// Points kept: every `step`th; 0 = none.
        step: usize,
    },
    /// The verdict message only.
    VerdictOnly,
}

/// What the budget sent, for `summary.json`.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct LinkStats {
    /// The link, e.g. `UART 115200 baud`.
    pub link: String,
    /// Messages sent.
    pub messages: usize,
    /// Profiles with every point.
    pub full: usize,
    /// Profiles with every 2nd point.
    pub half_points: usize,
    /// Profiles with every 4th point.
    pub quarter_points: usize,
    /// Profiles with their measures but no points.
    pub no_points: usize,
    /// Frames sent as a verdict only.
    pub verdict_only: usize,
    /// Messages on the wire after the next frame was due (only verdicts can be).
    pub late: usize,
    /// Bytes of messages (before framing).
    pub bytes: usize,
    /// Time the link was busy over the session's span, 0-1 (above 1: the link fell behind).
    pub utilisation: f64,
}

/// Chooses each frame's form and keeps the link's backlog.
pub struct Budget {
    link: Link,
    busy_until: f64,
    busy: f64,
    last_t: Option<f64>,
    first_t: Option<f64>,
    period: f64,
    /// What was sent so far.
    pub stats: LinkStats,
}

impl Budget {
    /// A budget for `link`, with frames `period_s` apart until their timestamps tell.
    pub fn new(link: Link, period_s: f64) -> Self {
        Self {
            link,
            busy_until: 0.0,
            busy: 0.0,
            last_t: None,
            first_t: None,
            period: period_s,
            stats: LinkStats {
                link: link.describe(),
                ..LinkStats::default()
            },
        }
    }

    /// The form to send `p` in, captured at `t_s` seconds, and the message in that form.
    ///
    /// ```
    /// use weldstereo_core::wire::Profile;
    /// use weldstereo_host::link::budget::{Budget, Form, Link};
    /// let mut p = Profile::default();
    /// p.points.extend_from_slice(&[0; 120]).unwrap();
    /// // 332 bytes: 29.5 ms on a 115200-baud UART, so in full at 30 fps, not at 60 fps.
    /// let uart = Link::Uart { baud: 115_200 };
    /// for (fps, full) in [(30.0, true), (60.0, false)] {
    ///     let mut b = Budget::new(uart, 1.0 / fps);
    ///     for i in 0..10 {
    ///         let (form, _) = b.plan(&p, i as f64 / fps);
    ///         assert_eq!(form == Form::Profile { step: 1 }, full);
    ///     }
    /// }
    /// ```
    pub fn plan(&mut self, p: &Profile, t_s: f64) -> (Form, Option<Profile>) {
        if let Some(last) = self.last_t.filter(|l| t_s > *l) {
            self.period = t_s - last;
        }
        self.last_t = Some(t_s);
        self.first_t.get_or_insert(t_s);
        let start = self.busy_until.max(t_s);
        let due = t_s + self.period;
        // The length of each form follows from the point count: only the chosen form is built.
        let len_at = |step: usize| {
            let points = if step == 0 {
                0
            } else {
                p.points.len().div_ceil(step)
            };
            Profile::len_for(p.findings.len(), points)
        };
        let step = [1, 2, 4, 0]
            .into_iter()
            .find(|&step| start + self.link.message_seconds(Some(len_at(step))) <= due);
        let (form, msg, len) = match step {
            Some(step) => (
                Form::Profile { step },
                Some(super::decimate(p, step)),
                Some(len_at(step)),
            ),
            None => (Form::VerdictOnly, None, None),
        };
        let secs = self.link.message_seconds(len);
        self.busy_until = start + secs;
        self.busy += secs;
        self.count(form, len.unwrap_or(VerdictMsg::LEN), due);
        (form, msg)
    }

    fn count(&mut self, form: Form, len: usize, due: f64) {
        let s = &mut self.stats;
        s.messages += 1;
        s.bytes += len;
        match form {
            Form::Profile { step: 1 } => s.full += 1,
            Form::Profile { step: 0 } => s.no_points += 1,
            Form::Profile { step: 2 } => s.half_points += 1,
            Form::Profile { .. } => s.quarter_points += 1,
            Form::VerdictOnly => s.verdict_only += 1,
        }
        if self.busy_until > due {
            s.late += 1;
        }
        let span = self.last_t.unwrap_or(0.0) - self.first_t.unwrap_or(0.0) + self.period;
        s.utilisation = if span > 0.0 { self.busy / span } else { 0.0 };
    }
}
