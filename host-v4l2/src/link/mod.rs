//! The link to the robot or PLC: the `profiles.csv` row rendered from each frame's wire
//! [`Profile`] (built by the core's sensor) (so a decoded wire gives back the file, digit for
//! digit), the link budget that degrades profiles on a slow link, and the UART and CAN
//! transports.

pub mod budget;
pub mod can;
pub mod uart;

use crate::weld::FrameResult;
use weldstereo_core::quality::Rule;
use weldstereo_core::sensor::message;
use weldstereo_core::wire::{Profile, VerdictMsg};

/// The measures in profiles.csv's columns (the core's [`message::columns`]).
pub fn columns(r: &FrameResult) -> Option<[f32; 7]> {
    message::columns(r.measures.as_ref(), r.fillet.as_ref())
}

pub use weldstereo_core::sensor::message::toe_side;

/// `p` with every `k`th point only (`dx` grows `k` times); `k = 0` drops every point.
///
/// ```
/// use weldstereo_core::wire::Profile;
/// use weldstereo_host::link::decimate;
/// let mut p = Profile::default();
/// p.dx_um = 100;
/// p.points.extend_from_slice(&[1, 2, 3, 4, 5]).unwrap();
/// let d = decimate(&p, 2);
/// assert_eq!((d.dx_um, d.points.as_slice()), (200, &[1, 3, 5][..]));
/// assert!(decimate(&p, 0).points.is_empty());
/// ```
pub fn decimate(p: &Profile, k: usize) -> Profile {
    let mut d = p.clone();
    d.points.clear();
    if k > 0 {
        for v in p.points.iter().step_by(k) {
            let _ = d.points.push(*v);
        }
        d.dx_um = (p.dx_um as usize * k).min(u16::MAX as usize) as u16;
    }
    d
}

/// `v / 10^digits` with exactly `digits` decimals, from the integer (no float rounding).
fn decimal(v: Option<i32>, digits: u32) -> String {
    let Some(v) = v else {
        return String::new();
    };
    let unit = 10i64.pow(digits);
    let a = (v as i64).abs();
    let sign = if v < 0 { "-" } else { "" };
    format!("{sign}{}.{:0w$}", a / unit, a % unit, w = digits as usize)
}

fn finding(rule: Rule, by_centi: i32) -> String {
    format!(
        "{}+{}{}",
        rule.name(),
        decimal(Some(by_centi), 2),
        rule.unit()
    )
}

/// The `verdict` name, empty when not judged.
fn verdict_name(v: Option<weldstereo_core::quality::Verdict>) -> &'static str {
    v.map_or("", |v| v.name())
}

/// The `profiles.csv` row of a message (header: `synth::truth::HEADER`). Lengths in mm with 3
/// decimals (µm), angles with 2, area with 3, the valid fraction with 4: the wire's units.
pub fn csv_row(p: &Profile) -> String {
    let mut flags: Vec<String> = p.status.names().map(str::to_string).collect();
    flags.extend(p.findings.iter().map(|f| finding(f.rule, f.by_centi)));
    [
        p.frame.to_string(),
        p.timestamp_us.map_or(String::new(), |t| t.to_string()),
        p.freeze_row.map_or(String::new(), |v| v.to_string()),
        p.profile_row.map_or(String::new(), |v| v.to_string()),
        decimal(p.width_um, 3),
        decimal(p.height_um, 3),
        decimal(p.toe_left_cdeg, 2),
        decimal(p.toe_right_cdeg, 2),
        decimal(p.area_e3mm2, 3),
        decimal(p.undercut_left_um, 3),
        decimal(p.undercut_right_um, 3),
        decimal(p.center_offset_um, 3),
        decimal(Some(p.valid_e4 as i32), 4),
        verdict_name(p.verdict).to_string(),
        flags.join("|"),
    ]
    .join(",")
}

/// The `profiles.csv` row of a verdict-only message: frame, verdict and flags (rule names
/// without their excess); the measures are empty.
pub fn verdict_row(frame: u32, v: &VerdictMsg) -> String {
    let mut flags: Vec<&str> = v.status.names().collect();
    flags.extend(
        Rule::ALL
            .iter()
            .filter(|r| v.rules & r.bit() != 0)
            .map(|r| r.name()),
    );
    let mut cols = vec![frame.to_string()];
    cols.extend(std::iter::repeat_n(String::new(), 12));
    cols.push(verdict_name(v.verdict).to_string());
    cols.push(flags.join("|"));
    cols.join(",")
}

/// Restores a verdict message's full frame number from its low 16 bits and the last frame seen.
///
/// ```
/// use weldstereo_host::link::FrameUnwrap;
/// let mut u = FrameUnwrap::default();
/// assert_eq!(u.next(65_535), 65_535);
/// assert_eq!(u.next(2), 65_538);
/// ```
#[derive(Default)]
pub struct FrameUnwrap {
    last: Option<u32>,
}

impl FrameUnwrap {
    /// Note a full frame number (from a profile message).
    pub fn seen(&mut self, frame: u32) {
        self.last = Some(frame);
    }

    /// The full frame number after the last one seen whose low bits are `low`.
    pub fn next(&mut self, low: u16) -> u32 {
        let f = match self.last {
            None => low as u32,
            Some(last) => {
                let base = last & !0xFFFF;
                let f = base | low as u32;
                if f < last {
                    f.wrapping_add(1 << 16)
                } else {
                    f
                }
            }
        };
        self.last = Some(f);
        f
    }
}

/// Turns decoded messages into `profiles.csv` rows, counting what came degraded.
#[derive(Default)]
pub struct Rows {
    frames: FrameUnwrap,
    /// Profiles with every point their section had.
    pub profiles: usize,
    /// Verdict-only messages.
    pub verdicts: usize,
}

impl Rows {
    /// The row of one message.
    pub fn row(&mut self, m: &weldstereo_core::wire::Message) -> String {
        match m {
            weldstereo_core::wire::Message::Profile(p) => {
                self.frames.seen(p.frame);
                self.profiles += 1;
                csv_row(p)
            }
            weldstereo_core::wire::Message::Verdict(v) => {
                self.verdicts += 1;
                verdict_row(self.frames.next(v.frame), v)
            }
        }
    }
}
