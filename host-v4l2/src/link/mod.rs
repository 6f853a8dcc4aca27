//! The link to the robot or PLC: each frame's result as a wire [`Profile`], the `profiles.csv`
//! row rendered from that same message (so a decoded wire gives back the file, digit for
//! digit), the link budget that degrades profiles on a slow link, and the UART and CAN
//! transports.

pub mod budget;
pub mod can;
pub mod uart;

use crate::weld::FrameResult;
use weldstereo_core::profile::FilletMeasures;
use weldstereo_core::quality::{Judgement, Rule};
use weldstereo_core::wire::{Profile, VerdictMsg, WireFinding, MAX_POINTS};

/// What a frame's message is built from.
pub struct Outcome<'a> {
    /// Frame number.
    pub frame: usize,
    /// Capture time, µs.
    pub timestamp_us: Option<u64>,
    /// The pipeline's result.
    pub result: &'a FrameResult,
    /// The spec's judgement, when a spec is given.
    pub judged: Option<&'a Judgement>,
    /// Position along the weld, mm.
    pub position_mm: Option<f64>,
    /// A fillet (legs in the width and height fields).
    pub fillet: bool,
}

fn fixed(v: Option<f32>, scale: f32) -> Option<i32> {
    let v = v.filter(|v| v.is_finite())? * scale;
    // i32::MIN is "none" on the wire.
    Some(v.round().clamp(-(i32::MAX as f32), i32::MAX as f32) as i32)
}

/// The measures in profiles.csv's columns: width, height, toe angles, area, undercuts. A fillet
/// gives its lower leg as the width, its upper leg as the height, and its toe's angle and
/// undercut on the toe's side.
pub fn columns(r: &FrameResult) -> Option<[f32; 7]> {
    if let Some(m) = &r.measures {
        return Some(m.values());
    }
    let m = r.fillet.as_ref()?;
    let (tl, tr) = toe_side(m, m.toe_angle, f32::NAN);
    let (ul, ur) = toe_side(m, m.undercut, f32::NAN);
    Some([m.leg_lower, m.leg_upper, tl, tr, m.area, ul, ur])
}

/// A lap fillet's toe value on the image's sides, `none` on the upper plate's side.
pub fn toe_side<T: Copy>(m: &FilletMeasures, v: T, none: T) -> (T, T) {
    if m.upper_on_right() {
        (v, none)
    } else {
        (none, v)
    }
}

/// The frame's message, with every point of its section.
pub fn profile(o: &Outcome) -> Profile {
    let r = o.result;
    let c = columns(r);
    let col = |k: usize, scale: f32| fixed(c.and_then(|c| c.get(k).copied()), scale);
    let mut p = Profile {
        timestamp_us: o.timestamp_us,
        frame: o.frame as u32,
        verdict: o.judged.map(|j| j.verdict),
        fillet: o.fillet,
        status: r.flags,
        freeze_row: r
            .pool
            .map(|p| p.freeze_row().min(u16::MAX as u32 - 1) as u16),
        profile_row: r.profile_row.map(|v| v.min(u16::MAX as u32 - 1) as u16),
        valid_e4: (r.valid_fraction.clamp(0.0, 1.0) * 1e4).round() as u16,
        width_um: col(0, 1e3),
        height_um: col(1, 1e3),
        toe_left_cdeg: col(2, 1e2),
        toe_right_cdeg: col(3, 1e2),
        area_e3mm2: col(4, 1e3),
        undercut_left_um: col(5, 1e3),
        undercut_right_um: col(6, 1e3),
        center_offset_um: fixed(r.center_offset_mm, 1e3),
        throat_um: fixed(r.fillet.map(|m| m.throat), 1e3),
        convexity_um: fixed(r.fillet.map(|m| m.convexity), 1e3),
        position_um: fixed(o.position_mm.map(|v| v as f32), 1e3),
        ..Profile::default()
    };
    if let Some(j) = o.judged {
        if j.undersized {
            p.status.insert(weldstereo_core::wire::Status::UNDERSIZED);
        }
        if j.thin {
            p.status.insert(weldstereo_core::wire::Status::THIN_THROAT);
        }
        for f in &j.findings {
            p.rules |= f.rule.bit();
            let by_centi = fixed(Some(f.by), 1e2).unwrap_or(0);
            let _ = p.findings.push(WireFinding {
                rule: f.rule,
                by_centi,
            });
        }
    }
    set_points(&mut p, &r.points);
    p
}

/// The section's points `(lateral mm, height mm)`, on a regular grid, as the message's `i16`
/// heights; a section wider than [`MAX_POINTS`] is decimated to fit.
fn set_points(p: &mut Profile, points: &[(f32, f32)]) {
    let (Some(first), Some(second)) = (points.first(), points.get(1)) else {
        return;
    };
    let step = points
        .windows(2)
        .map(|w| w[1].0 - w[0].0)
        .fold(second.0 - first.0, f32::min);
    if !(step.is_finite() && step > 0.0) {
        return;
    }
    let index = |s: f32| ((s - first.0) / step).round() as usize;
    let span = points.last().map_or(0, |l| index(l.0)) + 1;
    let k = span.div_ceil(MAX_POINTS).max(1);
    let top = points.iter().map(|q| q.1.abs()).fold(0.0, f32::max);
    let scale = ((top * 1e3 / 32_000.0).ceil() as u16).max(1);
    p.x0_um = (first.0 * 1e3).round() as i32;
    p.dx_um = (step * 1e3 * k as f32).round().clamp(1.0, 65_535.0) as u16;
    p.z_scale_um = scale;
    p.z_offset_um = 0;
    let n = span.div_ceil(k);
    p.points.clear();
    let _ = p.points.resize(n, Profile::NO_POINT);
    for q in points {
        let i = index(q.0);
        if i % k == 0 {
            if let Some(slot) = p.points.get_mut(i / k) {
                *slot = (q.1 * 1e3 / scale as f32).round() as i16;
            }
        }
    }
}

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
