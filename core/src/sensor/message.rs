//! A frame's wire [`Profile`] from its section, its judgement and its place along the weld.

use crate::profile::section::Outcome;
use crate::profile::{FilletMeasures, Measures};
use crate::quality::{Judgement, Measured};
use crate::wire::{Profile, Status, WireFinding, MAX_POINTS};

/// `v * scale` rounded to an `i32`, `None` when `v` is none or not finite (`i32::MIN` is "none"
/// on the wire).
fn fixed(v: Option<f32>, scale: f32) -> Option<i32> {
    let v = v.filter(|v| v.is_finite())? * scale;
    Some(libm::roundf(v).clamp(-(i32::MAX as f32), i32::MAX as f32) as i32)
}

/// A lap fillet's toe value on the image's sides, `none` on the upper plate's side.
///
/// ```
/// use weldstereo_core::profile::FilletMeasures;
/// use weldstereo_core::sensor::message::toe_side;
/// let m = FilletMeasures { toe: 0.0, edge: 5.0, ..FilletMeasures::default() };
/// assert_eq!(toe_side(&m, 1, 0), (1, 0));
/// ```
pub fn toe_side<T: Copy>(m: &FilletMeasures, v: T, none: T) -> (T, T) {
    if m.upper_on_right() {
        (v, none)
    } else {
        (none, v)
    }
}

/// The measures in the wire's (and `profiles.csv`'s) columns: width, height, toe angles, area,
/// undercuts. A fillet gives its lower leg as the width, its upper leg as the height, and its
/// toe's angle and undercut on the toe's side.
pub fn columns(measures: Option<&Measures>, fillet: Option<&FilletMeasures>) -> Option<[f32; 7]> {
    if let Some(m) = measures {
        return Some(m.values());
    }
    let m = fillet?;
    let (tl, tr) = toe_side(m, m.toe_angle, f32::NAN);
    let (ul, ur) = toe_side(m, m.undercut, f32::NAN);
    Some([m.leg_lower, m.leg_upper, tl, tr, m.area, ul, ur])
}

/// A frame's measures as the quality rules take them.
pub fn measured(out: &Outcome) -> Measured {
    let some = |v: f32| v.is_finite().then_some(v);
    if let Some(m) = &out.measures {
        return Measured::bead(m);
    }
    let Some(f) = &out.fillet else {
        return Measured::default();
    };
    Measured {
        toe_angles: toe_side(f, some(f.toe_angle), None),
        undercut: toe_side(f, some(f.undercut), None),
        legs: Some((f.leg_lower, f.leg_upper)),
        throat: some(f.throat),
        convexity: some(f.convexity),
        face_width: some(libm::hypotf(f.leg_lower, f.leg_upper)),
        ..Measured::default()
    }
}

/// What a frame's message is built from besides its section.
#[derive(Clone, Copy, Debug, Default)]
pub struct Header {
    /// Message sequence number.
    pub seq: u32,
    /// Frame number.
    pub frame: u32,
    /// Capture time, µs.
    pub timestamp_us: Option<u64>,
    /// Position along the weld, mm.
    pub position_mm: Option<f64>,
    /// A fillet (legs in the width and height fields).
    pub fillet: bool,
}

/// The frame's message. `points` gives the resampled section as `(lateral mm, height above
/// the plate mm)` in order, on a regular grid with gaps.
pub fn profile(
    h: &Header,
    out: &Outcome,
    judged: Option<&Judgement>,
    points: impl Iterator<Item = (f32, f32)> + Clone,
) -> Profile {
    let c = columns(out.measures.as_ref(), out.fillet.as_ref());
    let col = |k: usize, scale: f32| fixed(c.and_then(|c| c.get(k).copied()), scale);
    let mut p = Profile {
        seq: h.seq,
        timestamp_us: h.timestamp_us,
        frame: h.frame,
        verdict: judged.map(|j| j.verdict),
        fillet: h.fillet,
        status: out.flags,
        freeze_row: out
            .pool
            .map(|p| p.freeze_row().min(u16::MAX as u32 - 1) as u16),
        profile_row: out.profile_row.map(|v| v.min(u16::MAX as u32 - 1) as u16),
        valid_e4: libm::roundf(out.valid_fraction.clamp(0.0, 1.0) * 1e4) as u16,
        width_um: col(0, 1e3),
        height_um: col(1, 1e3),
        toe_left_cdeg: col(2, 1e2),
        toe_right_cdeg: col(3, 1e2),
        area_e3mm2: col(4, 1e3),
        undercut_left_um: col(5, 1e3),
        undercut_right_um: col(6, 1e3),
        center_offset_um: fixed(out.center_offset_mm, 1e3),
        throat_um: fixed(out.fillet.map(|m| m.throat), 1e3),
        convexity_um: fixed(out.fillet.map(|m| m.convexity), 1e3),
        position_um: fixed(h.position_mm.map(|v| v as f32), 1e3),
        ..Profile::default()
    };
    if let Some(j) = judged {
        if j.undersized {
            p.status.insert(Status::UNDERSIZED);
        }
        if j.thin {
            p.status.insert(Status::THIN_THROAT);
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
    set_points(&mut p, points);
    p
}

/// The section's points on a regular grid, as the message's `i16` heights; a section wider
/// than [`MAX_POINTS`] is decimated to fit.
fn set_points(p: &mut Profile, points: impl Iterator<Item = (f32, f32)> + Clone) {
    let mut it = points.clone();
    let (Some(first), Some(second)) = (it.next(), it.next()) else {
        return;
    };
    let mut step = second.0 - first.0;
    let (mut prev, mut last, mut top) = (second.0, second.0, first.1.abs().max(second.1.abs()));
    for q in it {
        step = step.min(q.0 - prev);
        prev = q.0;
        last = q.0;
        top = top.max(q.1.abs());
    }
    if !(step.is_finite() && step > 0.0) {
        return;
    }
    let index = |s: f32| libm::roundf((s - first.0) / step) as usize;
    let span = index(last) + 1;
    let k = span.div_ceil(MAX_POINTS).max(1);
    let scale = (libm::ceilf(top * 1e3 / 32_000.0) as u16).max(1);
    p.x0_um = libm::roundf(first.0 * 1e3) as i32;
    p.dx_um = libm::roundf(step * 1e3 * k as f32).clamp(1.0, 65_535.0) as u16;
    p.z_scale_um = scale;
    p.z_offset_um = 0;
    let n = span.div_ceil(k);
    p.points.clear();
    let _ = p.points.resize(n.min(MAX_POINTS), Profile::NO_POINT);
    for q in points {
        let i = index(q.0);
        if i % k == 0 {
            if let Some(slot) = p.points.get_mut(i / k) {
                *slot = libm::roundf(q.1 * 1e3 / f32::from(scale)) as i16;
            }
        }
    }
}
