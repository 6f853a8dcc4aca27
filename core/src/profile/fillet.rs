//! Lap-joint fillets: the weld in the corner between the lower plate and the upper plate's edge.
//!
//! The section shows two parallel plate lines, the lower plate's and the upper plate's top, with
//! the fillet face rising from the lower plate (the toe) to the upper plate's edge. The edge is
//! where the upper plate's line ends; the face's height there is the upper leg (ISO 5817's legs
//! `z`), the lateral distance from the toe to the edge the lower leg.

use super::{face_fit, walk, MeasureConfig, Unmeasured};
use crate::geometry::{Line, LineFit};

/// The measures of a lap-joint fillet's cross-section. Lengths mm, angles degrees; lateral
/// positions along the section (larger = image right), heights above the lower plate line.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FilletMeasures {
    /// The toe on the lower plate.
    pub toe: f32,
    /// The upper plate's edge: the joint's root line.
    pub edge: f32,
    /// Leg on the lower plate: toe to edge.
    pub leg_lower: f32,
    /// Leg up the upper plate's edge: the face's height at the edge.
    pub leg_upper: f32,
    /// Throat: the height of the right triangle the legs span, `ab / sqrt(a² + b²)`, less any
    /// concavity (a concave face cuts into that triangle).
    pub throat: f32,
    /// Largest distance of the face from the straight line toe to upper toe, perpendicular to
    /// it; positive above it (convex), negative below (concave).
    pub convexity: f32,
    /// Toe angle at the lower toe (ISO 5817: 180 = flush); NaN when the face is too short.
    pub toe_angle: f32,
    /// Weld metal above the lower plate between toe and edge, mm².
    pub area: f32,
    /// Undercut depth below the lower plate beside the toe (0 = none).
    pub undercut: f32,
    /// The upper plate's top above the lower plate at the edge.
    pub step: f32,
    /// The lower plate line (height against lateral position).
    pub lower: Line,
    /// The upper plate line.
    pub upper: Line,
}

impl FilletMeasures {
    /// Whether the upper plate lies on the image's right of the weld.
    pub fn upper_on_right(&self) -> bool {
        self.edge > self.toe
    }

    /// The scalar measures: lower and upper leg, throat, convexity, toe angle, area, undercut.
    ///
    /// ```
    /// use weldstereo_core::profile::FilletMeasures;
    /// let f = FilletMeasures { leg_lower: 6.0, throat: 4.2, ..FilletMeasures::default() };
    /// assert_eq!((f.values()[0], f.values()[2]), (6.0, 4.2));
    /// ```
    pub fn values(&self) -> [f32; 7] {
        [
            self.leg_lower,
            self.leg_upper,
            self.throat,
            self.convexity,
            self.toe_angle,
            self.area,
            self.undercut,
        ]
    }

    /// Set the scalar measures from [`values`](Self::values)' order.
    ///
    /// ```
    /// use weldstereo_core::profile::FilletMeasures;
    /// let mut f = FilletMeasures::default();
    /// f.set_values([6.0, 5.0, 3.9, 0.3, 140.0, 16.0, 0.0]);
    /// assert_eq!((f.leg_upper, f.toe_angle), (5.0, 140.0));
    /// ```
    pub fn set_values(&mut self, v: [f32; 7]) {
        let [leg_lower, leg_upper, throat, convexity, toe_angle, area, undercut] = v;
        self.leg_lower = leg_lower;
        self.leg_upper = leg_upper;
        self.throat = throat;
        self.convexity = convexity;
        self.toe_angle = toe_angle;
        self.area = area;
        self.undercut = undercut;
    }
}

/// Face bins skipped next to the edge: the bin there mixes the edge's vertical face in.
const EDGE_SKIP_MM: f32 = 0.15;
/// Face length next to the edge whose line gives the upper leg, mm.
const EDGE_FACE_MM: f32 = 1.5;
/// Section length either side of the edge that the edge's least-squares split weighs, mm.
const EDGE_FIT_MM: f32 = 1.5;
/// Distance past the rule's edge from which a wall's face line is fitted (the matcher's blur of
/// the wall reaches about this far onto the face), mm.
const EDGE_WALL_MM: f32 = 0.5;

/// Measure a lap fillet's section `bins` (heights above a reference plane, NaN = empty; bin `i`
/// at `start + i * spacing`), or why it cannot be measured.
///
/// ```
/// use weldstereo_core::profile::{measure_fillet, MeasureConfig};
/// // Lower plate at 0 left of -6 mm, upper plate 6 mm thick from 0 mm, a straight face from the
/// // toe at -6 mm to 4 mm up the edge.
/// let bins: Vec<f32> = (0..300).map(|i| {
///     let s = -15.0 + i as f32 * 0.1;
///     if s >= 0.0 { 6.0 } else if s > -6.0 { 4.0 * (1.0 + s / 6.0) } else { 0.0 }
/// }).collect();
/// let m = measure_fillet(&bins, -15.0, 0.1, &MeasureConfig::default()).unwrap();
/// assert!((m.leg_lower - 6.0).abs() < 0.1 && (m.leg_upper - 4.0).abs() < 0.1);
/// assert!((m.throat - 24.0 / 52f32.sqrt()).abs() < 0.1 && m.convexity.abs() < 0.05);
/// // The edge is found to half a bin (0.05 mm), which moves the area by up to 0.2 mm².
/// assert!((m.area - 12.0).abs() < 0.3 && m.upper_on_right());
/// ```
pub fn measure_fillet(
    bins: &[f32],
    start: f32,
    spacing: f32,
    cfg: &MeasureConfig,
) -> Result<FilletMeasures, Unmeasured> {
    let at = |i: usize| start + i as f32 * spacing;
    let band = cfg.plate_band;
    let above = |i: usize, l: &Line| bins.get(i).map_or(f32::NAN, |v| v - l.at(at(i)));
    let first = widest_line(bins, start, spacing, band).ok_or(Unmeasured::NoPlate)?;
    let second = parallel_line(bins, &first, start, spacing, band).ok_or(Unmeasured::OnePlate)?;
    let n = bins.len();
    let mid = at(n / 2);
    let (lower, upper) = if first.at(mid) < second.at(mid) {
        (first, second)
    } else {
        (second, first)
    };
    let step = upper.at(mid) - lower.at(mid);
    let inliers = |l: Line| (0..n).filter(move |&i| above(i, &l).abs() <= band);
    let support = |l: &Line| inliers(*l).count() as f32 * spacing;
    if step < cfg.min_height
        || (upper.a - lower.a).abs() > 0.1
        || support(&lower) < cfg.plate_beside
        || support(&upper) < cfg.plate_beside
    {
        return Err(Unmeasured::OnePlate);
    }
    // Plates run off the section: each reaches near one end of what was seen (within a fifth of
    // it: the image's edge columns match poorly), and not the same one.
    let seen = || (0..n).filter(|&i| bins.get(i).is_some_and(|v| v.is_finite()));
    let (first_seen, last_seen) = (seen().next().unwrap_or(0), seen().next_back().unwrap_or(0));
    let reach = (last_seen - first_seen) / 5;
    let ends = |l: &Line| {
        let (lo, hi) = (inliers(*l).next(), inliers(*l).next_back());
        (
            lo.is_some_and(|i| i <= first_seen + reach),
            hi.is_some_and(|i| i + reach >= last_seen),
        )
    };
    let (lower_ends, upper_ends) = (ends(&lower), ends(&upper));
    let opposite = (lower_ends.0 && upper_ends.1) || (lower_ends.1 && upper_ends.0);
    if !opposite {
        return Err(Unmeasured::OnePlate);
    }
    let mean = |l: &Line| {
        let (sum, count) = inliers(*l).fold((0.0f32, 0.0f32), |a, i| (a.0 + i as f32, a.1 + 1.0));
        sum / count.max(1.0)
    };
    // From the upper plate towards the lower one.
    let inward: isize = if mean(&upper) > mean(&lower) { -1 } else { 1 };
    let guess = edge(n, inward, |i| above(i, &upper), band).ok_or(Unmeasured::OnePlate)?;
    let edge = fit_edge(|i| above(i, &upper), (guess, inward), &at, n, band);
    let (edge_bin, edge_at) = (edge.bin, edge.at);
    let h = |i: usize| above(i, &lower);
    let leg_upper = face_at_edge(&h, &edge, inward, at, spacing)
        .ok_or(Unmeasured::ToeHidden)?
        .min(step);
    if leg_upper < cfg.min_height {
        return Err(Unmeasured::NoBead);
    }
    let from = edge_bin as isize + inward;
    if from < 0 {
        return Err(Unmeasured::OnePlate);
    }
    let level = super::toe_level(&h, n, cfg);
    let toe_bin = walk(&h, from as usize, inward, level, n).ok_or(Unmeasured::OnePlate)?;
    let beside = |toe: usize| {
        let outward = (0..n).filter(|&i| (i as isize - toe as isize) * inward > 0);
        outward.filter(|&i| h(i).abs() <= band).count() as f32 * spacing
    };
    if beside(toe_bin) < cfg.plate_beside {
        return Err(Unmeasured::OnePlate);
    }
    if !super::toe_seen(bins, toe_bin, cfg, spacing) {
        return Err(Unmeasured::ToeHidden);
    }
    let face = face_fit(&h, toe_bin, -inward, (cfg.fillet_face_from, leg_upper), at);
    let toe = face.map_or(at(toe_bin), |f| f.0);
    let leg_lower = (edge_at - toe).abs();
    let convexity = convexity(&h, (toe, edge_at), leg_upper, toe_bin, edge_bin, at);
    let throat = leg_lower * leg_upper / libm::sqrtf(leg_lower * leg_lower + leg_upper * leg_upper)
        + convexity.min(0.0);
    Ok(FilletMeasures {
        toe,
        edge: edge_at,
        leg_lower,
        leg_upper,
        throat,
        convexity,
        toe_angle: face.map_or(f32::NAN, |f| f.1),
        area: area(&h, (toe, 0.0), (edge_at, leg_upper), toe_bin, edge_bin, at),
        undercut: super::undercut(&h, toe_bin, inward, cfg.undercut_reach, spacing),
        step,
        lower,
        upper,
    })
}

/// The line most bins lie within `band` of, among lines through pairs of seen bins at least an
/// eighth of the section apart (either plate may fill either end), refined by least squares.
fn widest_line(bins: &[f32], start: f32, spacing: f32, band: f32) -> Option<Line> {
    let at = |i: usize| start + i as f32 * spacing;
    let seen = |i: &usize| bins.get(*i).is_some_and(|v| v.is_finite());
    let n = bins.len();
    let stride = (n / 48).max(1);
    let count = |l: &Line| {
        (0..n)
            .filter(|&i| bins.get(i).is_some_and(|v| (v - l.at(at(i))).abs() <= band))
            .count()
    };
    let mut best: Option<(usize, Line)> = None;
    for i in (0..n).step_by(stride).filter(seen) {
        for j in (i + n / 8..n).step_by(stride).filter(seen) {
            let mut fit = LineFit::default();
            fit.add(at(i), bins.get(i).copied().unwrap_or(0.0));
            fit.add(at(j), bins.get(j).copied().unwrap_or(0.0));
            if let Some(l) = fit.solve() {
                let c = count(&l);
                if best.is_none_or(|(k, _)| c > k) {
                    best = Some((c, l));
                }
            }
        }
    }
    refine(bins, best?.1, start, spacing, band)
}

/// Least squares over the bins within `band` of `line`, three times.
fn refine(bins: &[f32], mut line: Line, start: f32, spacing: f32, band: f32) -> Option<Line> {
    for _ in 0..3 {
        let mut fit = LineFit::default();
        for (i, v) in bins.iter().enumerate() {
            let s = start + i as f32 * spacing;
            if (v - line.at(s)).abs() <= band {
                fit.add(s, *v);
            }
        }
        if fit.count() < 10 {
            return None;
        }
        line = fit.solve()?;
    }
    Some(line)
}

/// The other plate: among the bins off `first`, the offset from `first` that most bins lie
/// within `band` of, refined by least squares over those bins (its own slope).
fn parallel_line(bins: &[f32], first: &Line, start: f32, spacing: f32, band: f32) -> Option<Line> {
    let at = |i: usize| start + i as f32 * spacing;
    let off = |i: usize| bins.get(i).map_or(f32::NAN, |v| v - first.at(at(i)));
    let n = bins.len();
    let outliers = || (0..n).filter(|&i| off(i).abs() > 3.0 * band);
    let count = |o: f32| outliers().filter(|&i| (off(i) - o).abs() <= band).count();
    let (best, _) = outliers()
        .step_by(2)
        .map(|i| (off(i), count(off(i))))
        .fold((f32::NAN, 0), |b, c| if c.1 > b.1 { c } else { b });
    if !best.is_finite() {
        return None;
    }
    let line = Line {
        a: first.a,
        c: first.c + best,
    };
    refine(bins, line, start, spacing, band)
}

/// The innermost bin of the upper plate: walking from the upper plate's end of the section
/// towards the lower plate (`inward`), the last bin near the upper plate line (within three
/// bands: the bin at the edge mixes face and plate) before three seen bins in a row lie
/// clearly below it.
fn edge(n: usize, inward: isize, above_upper: impl Fn(usize) -> f32, band: f32) -> Option<usize> {
    let order = (0..n).map(|j| if inward < 0 { n - 1 - j } else { j });
    let (mut last, mut below) = (None, 0);
    for i in order {
        let v = above_upper(i);
        if !v.is_finite() {
            continue;
        }
        if v.abs() <= 3.0 * band {
            last = Some(i);
            below = 0;
        } else if v < -3.0 * band {
            below += 1;
            if below >= 3 && last.is_some() {
                break;
            }
        }
    }
    last
}

/// The edge by least squares: from `guess` (the last upper plate bin [`edge`] found) plateward,
/// the last plate bin that best splits the bins within [`EDGE_FIT_MM`] either side into a level
/// plate and a straight face stepping down from it; the guess itself when no split does.
///
/// [`edge`] takes bins within three bands of the plate for plate, so where the face ends only a
/// little below the plate's top (a fillet that fills the edge) it puts the edge up to a few
/// tenths of a millimetre out on the face. The plate side has a level of its own: near the edge
/// the matcher pulls the plate's heights a little towards the face's, and the split follows the
/// change of slope rather than the first bin that leaves the band.
fn fit_edge(
    above_upper: impl Fn(usize) -> f32,
    (guess, inward): (usize, isize),
    at: &impl Fn(usize) -> f32,
    n: usize,
    band: f32,
) -> Edge {
    let spacing = (at(1) - at(0)).abs();
    let reach = (EDGE_FIT_MM / spacing) as isize;
    let value = |i: isize| {
        usize::try_from(i)
            .ok()
            .filter(|&i| i < n)
            .map_or(f32::NAN, &above_upper)
    };
    // Bins inward of the guess lie more than three bands below the plate: never plate.
    let best = (0..=reach)
        .filter_map(|k| {
            let last = guess as isize - k * inward;
            let bin = usize::try_from(last).ok().filter(|&b| b < n)?;
            split(&value, last, inward, reach, band).map(|s| (s, bin))
        })
        .fold(None, |b: Option<(Split, usize)>, c| match b {
            Some(b) if b.0.residual <= c.0.residual => Some(b),
            _ => Some(c),
        });
    let after = |bin: usize| Edge {
        bin,
        at: at(bin) + inward as f32 * spacing / 2.0,
    };
    match best {
        Some((s, bin)) if s.step <= 3.0 * band => after(bin),
        _ => half_step(&value, (guess, inward), reach, at)
            .map_or(after(guess), |(bin, at)| Edge { bin, at }),
    }
}

/// Where the upper plate ends.
struct Edge {
    /// The last upper plate bin.
    bin: usize,
    /// The edge's lateral position, mm.
    at: f32,
}

/// A wall's edge: where the heights, walking in from the plate, cross halfway between the plate
/// and the face's line (fitted from [`EDGE_WALL_MM`] past `guess`) at `guess`: the middle of
/// the matcher's blur of the step. As `(last bin before the crossing, its position)`.
fn half_step(
    value: &impl Fn(isize) -> f32,
    (guess, inward): (usize, isize),
    reach: isize,
    at: &impl Fn(usize) -> f32,
) -> Option<(usize, f32)> {
    let spacing = (at(1) - at(0)).abs();
    let from = (EDGE_WALL_MM / spacing) as isize;
    let g = guess as isize;
    let mut fit = LineFit::default();
    for m in from..=from + reach {
        let v = value(g + m * inward);
        if v.is_finite() {
            fit.add(m as f32, v);
        }
    }
    let face = fit.solve().filter(|_| fit.count() >= 3)?;
    // Halfway at the rule's edge: the line, extrapolated onto the plate, rises through it.
    let half = face.at(0.0) / 2.0;
    let below = |m: isize| value(g + m * inward) - half;
    let mut last: Option<(isize, f32)> = None;
    for m in -reach..from {
        let d = below(m);
        if !d.is_finite() {
            continue;
        }
        if d < 0.0 {
            let (p, dp) = last?;
            let t = dp / (dp - d);
            let bin = usize::try_from(g + p * inward).ok()?;
            let step = (m - p) as f32 * t * spacing * inward as f32;
            return Some((bin, at(bin) + step));
        }
        last = Some((m, d));
    }
    None
}

/// The squared residual of splitting after plate bin `last`: the `reach` bins up to it about
/// their mean level, and the `reach` bins past it about their line. `None` when a side has fewer
/// than three seen bins, the plate side lies more than three bands off the plate, or a face bin
/// lies within a band of the plate side's level or the face rises (the split is then not at
/// the step).
fn split(
    value: &impl Fn(isize) -> f32,
    last: isize,
    inward: isize,
    reach: isize,
    band: f32,
) -> Option<Split> {
    let plate = || {
        (0..reach)
            .map(|j| value(last - j * inward))
            .filter(|v| v.is_finite())
    };
    let (sum, count) = plate().fold((0.0f32, 0u16), |(s, c), v| (s + v, c + 1));
    let level = sum / f32::from(count.max(1));
    let face = || (1..=reach).map(|j| (j as f32, value(last + j * inward)));
    let mut fit = LineFit::default();
    for (x, v) in face().filter(|(_, v)| v.is_finite()) {
        fit.add(x, v);
    }
    let line = fit.solve().filter(|_| fit.count() >= 3 && count >= 3)?;
    // Unseen bins (NaN) do not count against the step.
    let stepped = line.at(0.5) <= level - band;
    if level < -3.0 * band || !stepped || line.a > 0.0 {
        return None;
    }
    let plate_sse: f32 = plate().map(|v| (v - level) * (v - level)).sum();
    let face_sse: f32 = face()
        .map(|(x, v)| v - line.at(x))
        .filter(|r| r.is_finite())
        .map(|r| r * r)
        .sum();
    Some(Split {
        residual: plate_sse + face_sse,
        step: level - line.at(0.5),
    })
}

/// A split of the bins around the edge into plate and face.
struct Split {
    /// Squared residual of both sides' fits.
    residual: f32,
    /// The plate's level above the face line at the split.
    step: f32,
}

/// The face's height at the edge: a line through the face bins within [`EDGE_FACE_MM`] of it.
fn face_at_edge(
    h: &impl Fn(usize) -> f32,
    edge: &Edge,
    inward: isize,
    at: impl Fn(usize) -> f32,
    spacing: f32,
) -> Option<f32> {
    let mut fit = LineFit::default();
    let reach = (EDGE_FACE_MM / spacing) as isize + 1;
    for k in 1..=reach {
        let i = edge.bin as isize + inward * k;
        if i < 0 {
            break;
        }
        let (s, v) = (at(i as usize), h(i as usize));
        if v.is_finite() && (s - edge.at).abs() >= EDGE_SKIP_MM {
            fit.add(s - edge.at, v);
        }
    }
    if fit.count() < 3 {
        return None;
    }
    fit.solve().map(|l| l.c)
}

/// Bins strictly between `a` and `b`, in either order.
fn between(a: usize, b: usize) -> core::ops::Range<usize> {
    a.min(b) + 1..a.max(b)
}

/// Signed perpendicular distance of the face from the line toe to upper toe with the largest
/// magnitude.
fn convexity(
    h: &impl Fn(usize) -> f32,
    (toe, edge): (f32, f32),
    leg_upper: f32,
    toe_bin: usize,
    edge_bin: usize,
    at: impl Fn(usize) -> f32,
) -> f32 {
    let run = edge - toe;
    if run == 0.0 {
        return 0.0;
    }
    let cos = libm::fabsf(run) / libm::sqrtf(run * run + leg_upper * leg_upper);
    let (mut hi, mut lo) = (0.0f32, 0.0f32);
    for i in between(toe_bin, edge_bin) {
        let (s, v) = (at(i), h(i));
        let t = (s - toe) / run;
        if !v.is_finite() || (s - edge).abs() < EDGE_SKIP_MM || !(0.0..=1.0).contains(&t) {
            continue;
        }
        let d = (v - leg_upper * t) * cos;
        hi = hi.max(d);
        lo = lo.min(d);
    }
    if hi >= -lo {
        hi
    } else {
        lo
    }
}

/// Area under the face from the toe point to the edge point, trapezoids over the seen bins (a
/// gap is bridged by a straight line).
fn area(
    h: &impl Fn(usize) -> f32,
    from: (f32, f32),
    to: (f32, f32),
    toe_bin: usize,
    edge_bin: usize,
    at: impl Fn(usize) -> f32,
) -> f32 {
    let (lo, hi) = if from.0 <= to.0 {
        (from, to)
    } else {
        (to, from)
    };
    let mut last = lo;
    let mut sum = 0.0;
    let inside = between(toe_bin, edge_bin)
        .map(|i| (at(i), h(i)))
        .filter(|(s, v)| v.is_finite() && *s > lo.0 && *s < hi.0);
    for p in inside.chain(core::iter::once(hi)) {
        sum += (p.0 - last.0) * (p.1.max(0.0) + last.1.max(0.0)) / 2.0;
        last = p;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A lap fillet over `spacing` mm bins: the lower plate at 0 left of the toe at -6 mm, a
    /// straight face up to `leg_upper` at the edge at 0 mm, the upper plate 6 mm thick beyond,
    /// the bin over the edge mixing both by its overlap.
    fn fillet(leg_upper: f32, spacing: f32, offset: f32) -> [f32; 300] {
        let face = |s: f32| leg_upper * (1.0 + s / 6.0);
        core::array::from_fn(|i| {
            let s = -15.0 + offset + i as f32 * spacing;
            let (lo, hi) = (s - spacing / 2.0, s + spacing / 2.0);
            if lo >= 0.0 {
                6.0
            } else if hi > 0.0 {
                (face(lo.max(-6.0)) * -lo + 6.0 * hi) / spacing
            } else if s > -6.0 {
                face(s)
            } else {
                0.0
            }
        })
    }

    #[test]
    fn a_face_that_stops_just_under_the_plate_top_gives_its_legs() {
        // The face ends 0.25 mm under the plate's top, which three bands (0.36 mm) take for
        // plate: the rule alone put the edge 0.2 mm out on the face.
        for offset in [0.0, 0.02, 0.05, 0.08] {
            let bins = fillet(5.75, 0.1, offset);
            let m = measure_fillet(&bins, -15.0 + offset, 0.1, &MeasureConfig::default()).unwrap();
            assert!((m.edge).abs() <= 0.06, "edge {} at offset {offset}", m.edge);
            assert!(
                (m.leg_lower - 6.0).abs() <= 0.06,
                "lower leg {}",
                m.leg_lower
            );
            assert!(
                (m.leg_upper - 5.75).abs() <= 0.06,
                "upper leg {}",
                m.leg_upper
            );
        }
    }

    #[test]
    fn a_blurred_wall_has_its_edge_at_the_blur_s_middle() {
        // A matcher blurs a 2.5 mm wall over about half a millimetre: a 5-bin box here.
        for offset in [0.0, 0.05] {
            let sharp = fillet(3.5, 0.1, offset);
            let bins: [f32; 300] = core::array::from_fn(|i| {
                let near = sharp
                    .get(i.saturating_sub(2)..(i + 3).min(300))
                    .unwrap_or(&[]);
                near.iter().sum::<f32>() / near.len() as f32
            });
            let m = measure_fillet(&bins, -15.0 + offset, 0.1, &MeasureConfig::default()).unwrap();
            assert!(m.edge.abs() <= 0.06, "edge {} at offset {offset}", m.edge);
        }
    }

    #[test]
    fn a_tall_step_keeps_its_edge() {
        for offset in [0.0, 0.05] {
            let bins = fillet(3.5, 0.1, offset);
            let m = measure_fillet(&bins, -15.0 + offset, 0.1, &MeasureConfig::default()).unwrap();
            assert!(
                m.edge.abs() <= 0.06 && (m.leg_upper - 3.5).abs() <= 0.06,
                "{m:?}"
            );
        }
    }
}
