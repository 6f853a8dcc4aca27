//! Rules over the weld's length, and [`Rules`]: a spec with them, judging profile after profile.

use super::WeldJudge;
use super::{Finding, Joint, Judgement, Measured, Rule, Spec, SpecError, SpecSource, Standard};

/// A spec and its rules over the weld's length, judging one profile after another.
///
/// - AWS D1.1 on plates under 25 mm: undercut over 1 mm, up to 2 mm, for an accumulated 50 mm
///   in any 300 mm (unless the source sets its own `undercut_max_mm`).
/// - ISO 5817 5213 at C and D: a throat under its nominal size (within the level's limit) only
///   as a short imperfection, 25 mm in any 100 mm. (A weld shorter than 100 mm allows 25 % of
///   its length, known at its end: [`WeldJudge`](super::WeldJudge)'s.)
///
/// Both need each profile's place along the weld. Unplaced (`placed = false`) they are not
/// granted: the undercut limit stays 1 mm and the throat may not be under its nominal.
/// Memory: `N` over-limit spans per rule ([`LengthRule`]).
///
/// ```
/// use weldstereo_core::quality::{Joint, Measured, Rules, SpecSource, Verdict};
/// let aws = SpecSource::standard("aws-d1.1:12".parse().unwrap());
/// let mut rules = Rules::<8>::new(&aws, Joint::Butt, true).unwrap();
/// let cut = |d: f32| Measured {
///     undercut: (Some(d), Some(0.2)),
///     ..Measured::default()
/// };
/// // 1.5 mm deep for 40 mm passes, the 51st mm fails.
/// for mm in 0..=40 {
///     assert_eq!(rules.judge(&cut(1.5), Some(mm as f32)).verdict, Verdict::Pass);
/// }
/// let late = (41..=51).map(|mm| rules.judge(&cut(1.5), Some(mm as f32)).verdict);
/// assert_eq!(late.last(), Some(Verdict::Fail));
/// ```
#[derive(Clone, Debug)]
pub struct Rules<const N: usize> {
    spec: Spec,
    undercut: Option<LengthRule<N>>,
    thin: Option<LengthRule<N>>,
}

/// AWS D1.1's share of the length an undersized fillet may have, percent.
const UNDERSIZED_SHARE: f32 = 10.0;

/// AWS D1.1's base undercut limit on plates under 25 mm, and the depth allowed for a length.
const AWS_UNDERCUT: (f32, f32) = (1.0, 2.0);

impl<const N: usize> Rules<N> {
    /// The rules of `source` for `joint`; `placed` says whether profiles will come with their
    /// place along the weld.
    pub fn new(source: &SpecSource, joint: Joint, placed: bool) -> Result<Self, SpecError> {
        let mut spec = source.build(joint)?;
        let aws_thin_plate = matches!(
            source.standard,
            Some(Standard::AwsD11 { thickness }) if thickness < 25.0
        );
        let undercut = (aws_thin_plate && placed && source.undercut_max_mm.is_none()).then(|| {
            spec.undercut_max = Some(AWS_UNDERCUT.1);
            LengthRule::new(300.0, 50.0)
        });
        let short = spec
            .throat_nominal
            .filter(|a| spec.throat_min.is_some_and(|m| m < *a));
        let thin = match short {
            Some(_) if placed => Some(LengthRule::new(100.0, 25.0)),
            Some(a) => {
                spec.throat_min = Some(a);
                None
            }
            None => None,
        };
        Ok(Self {
            spec,
            undercut,
            thin,
        })
    }

    /// The per-profile spec (with the limits the length rules allow).
    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    /// A whole-weld judge with the shares of the length this spec limits: AWS D1.1's
    /// undersized fillet (10 %), ISO 5817's short imperfection in a short weld (25 %).
    pub fn weld<const S: usize>(&self) -> WeldJudge<S> {
        let weld = WeldJudge::new(self.spec.leg_underrun.map(|_| UNDERSIZED_SHARE));
        if self.thin.is_some() {
            weld.with_short_throat()
        } else {
            weld
        }
    }

    /// Judge the next profile, at `at` mm along the weld (not decreasing) when placed. A
    /// profile over a length rule's base limit without a place is unmeasured, never passing.
    pub fn judge(&mut self, m: &Measured, at: Option<f32>) -> Judgement {
        let mut j = self.spec.judge(m);
        let deepest = [m.undercut.0, m.undercut.1]
            .into_iter()
            .flatten()
            .fold(0.0f32, f32::max);
        if let Some(rule) = self.undercut.as_mut() {
            let over = deepest > AWS_UNDERCUT.0;
            length(rule, Rule::UndercutLength, &mut j, over, at);
        }
        if let Some(rule) = self.thin.as_mut() {
            let thin = j.thin;
            length(rule, Rule::ThroatLength, &mut j, thin, at);
        }
        j
    }
}

/// One profile through a length rule: `over` its base limit adds its length, and beyond the
/// allowance it fails.
fn length<const N: usize>(
    rule: &mut LengthRule<N>,
    name: Rule,
    j: &mut Judgement,
    over: bool,
    at: Option<f32>,
) {
    let Some(at) = at.filter(|a| a.is_finite()) else {
        if over && j.verdict == super::Verdict::Pass {
            j.verdict = super::Verdict::Unmeasured;
        }
        return;
    };
    let accumulated = rule.push(at, over);
    if over && rule.exceeded(accumulated) {
        j.add(Finding {
            rule: name,
            by: accumulated - rule.allowed(),
            limit: rule.allowed(),
        });
    }
}

/// A rule over the weld's length: profiles over a base limit may add up to `allowed` mm in any
/// `window` mm of weld (AWS D1.1, statically loaded, plates under 25 mm: undercut deeper than
/// 1 mm, up to 2 mm, for an accumulated 50 mm in any 300 mm). Each profile stands for the weld
/// from the previous profile's position to its own. Memory: the over-limit spans of the last
/// window, at most `N`; when they do not fit, the two nearest are merged and the gap between
/// them counted as over, so the rule can err towards failing, never towards passing.
///
/// ```
/// use weldstereo_core::quality::LengthRule;
/// let mut rule = LengthRule::<8>::new(300.0, 50.0);
/// let mut worst: f32 = 0.0;
/// for i in 0..=400 {
///     let at = i as f32; // a profile every mm
///     let over = (100..160).contains(&i); // 60 mm of deep undercut
///     worst = worst.max(rule.push(at, over));
/// }
/// assert_eq!(worst, 60.0); // the window ending at 160 mm holds all of it
/// assert!(rule.exceeded(worst));
/// ```
#[derive(Clone, Debug)]
pub struct LengthRule<const N: usize> {
    window: f32,
    allowed: f32,
    spans: heapless::Vec<(f32, f32), N>,
    last: Option<f32>,
}

impl<const N: usize> LengthRule<N> {
    /// A rule allowing `allowed` mm over the limit in any `window` mm.
    pub const fn new(window: f32, allowed: f32) -> Self {
        Self {
            window,
            allowed,
            spans: heapless::Vec::new(),
            last: None,
        }
    }

    /// The next profile, at `at` mm along the weld (not decreasing), and whether it is over the
    /// base limit. Returns the over-limit length in the window that ends here, mm.
    pub fn push(&mut self, at: f32, over: bool) -> f32 {
        if !at.is_finite() {
            return self.in_window(self.last.unwrap_or(0.0));
        }
        let from = self.last.unwrap_or(at).min(at);
        self.last = Some(at);
        if over && at > from {
            match self.spans.last_mut() {
                Some(span) if span.1 >= from => span.1 = at,
                _ => {
                    if let Err(span) = self.spans.push((from, at)) {
                        self.merge_nearest();
                        let _ = self.spans.push(span);
                    }
                }
            }
        }
        let start = at - self.window;
        while self.spans.first().is_some_and(|s| s.1 <= start) {
            self.spans.remove(0);
        }
        self.in_window(at)
    }

    /// Whether `accumulated` (from [`push`](Self::push)) is beyond the allowance.
    pub fn exceeded(&self, accumulated: f32) -> bool {
        accumulated > self.allowed
    }

    /// The allowance, mm.
    pub fn allowed(&self) -> f32 {
        self.allowed
    }

    fn in_window(&self, end: f32) -> f32 {
        let start = end - self.window;
        self.spans
            .iter()
            .map(|&(a, b)| (b - a.max(start)).max(0.0))
            .sum()
    }

    fn merge_nearest(&mut self) {
        let gaps = self.spans.windows(2).map(|w| match w {
            [a, b] => b.0 - a.1,
            _ => f32::INFINITY,
        });
        let nearest =
            gaps.enumerate()
                .fold(None, |best: Option<(usize, f32)>, (i, g)| match best {
                    Some((_, b)) if b <= g => best,
                    _ => Some((i, g)),
                });
        if let Some((i, _)) = nearest {
            let end = self.spans.get(i + 1).map_or(0.0, |s| s.1);
            if let Some(span) = self.spans.get_mut(i) {
                span.1 = end;
            }
            self.spans.remove(i + 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quality::{Level, Verdict};

    fn fillet(throat: f32) -> Measured {
        Measured {
            toe_angles: (Some(130.0), None),
            undercut: (Some(0.1), None),
            legs: Some((6.0, 6.0)),
            throat: Some(throat),
            convexity: Some(0.5),
            face_width: Some(8.0),
            ..Measured::default()
        }
    }

    fn iso_fillet(level: Level) -> SpecSource {
        SpecSource {
            throat_nominal_mm: Some(5.0),
            ..SpecSource::standard(Standard::Iso5817 {
                level,
                thickness: 8.0,
            })
        }
    }

    #[test]
    fn a_thin_throat_passes_for_25_mm_in_any_100() {
        let mut rules = Rules::<8>::new(&iso_fillet(Level::C), Joint::Fillet, true).unwrap();
        // 5213 at C: at most 0.3 + 0.1 a = 0.8 mm under a = 5 mm.
        assert_eq!(rules.spec().throat_min, Some(4.2));
        let mut first_fail = None;
        for mm in 0..200 {
            let thin = (50..90).contains(&mm);
            let j = rules.judge(&fillet(if thin { 4.5 } else { 5.2 }), Some(mm as f32));
            assert_eq!(j.thin, thin);
            if j.verdict == Verdict::Fail && first_fail.is_none() {
                first_fail = Some(mm);
                assert_eq!(j.findings.last().unwrap().rule, Rule::ThroatLength);
            }
        }
        // A profile a mm, each standing for the mm before it: the 26th thin one is the first
        // beyond 25 mm.
        assert_eq!(first_fail, Some(75));
        // Two 20 mm thin stretches 100 mm apart never put more than 25 mm in a window.
        let mut rules = Rules::<8>::new(&iso_fillet(Level::D), Joint::Fillet, true).unwrap();
        for mm in 0..300 {
            let thin = (20..40).contains(&mm) || (140..160).contains(&mm);
            let j = rules.judge(&fillet(if thin { 4.5 } else { 5.2 }), Some(mm as f32));
            assert_eq!(j.verdict, Verdict::Pass, "at {mm} mm");
        }
    }

    #[test]
    fn unplaced_profiles_get_no_length_allowance() {
        let mut rules = Rules::<8>::new(&iso_fillet(Level::C), Joint::Fillet, false).unwrap();
        assert_eq!(rules.spec().throat_min, Some(5.0));
        let j = rules.judge(&fillet(4.5), None);
        assert_eq!(j.verdict, Verdict::Fail);
        assert_eq!(j.findings[0].rule, Rule::InsufficientThroat);
        // Level B never allows a thin throat, placed or not.
        let b = Rules::<8>::new(&iso_fillet(Level::B), Joint::Fillet, true).unwrap();
        assert!(b.thin.is_none() && b.spec().throat_min == Some(5.0));
        // AWS: unplaced, undercut is limited to 1 mm everywhere.
        let aws = SpecSource::standard(Standard::AwsD11 { thickness: 10.0 });
        let deep = Measured {
            undercut: (Some(1.5), Some(0.2)),
            ..Measured::default()
        };
        let mut rules = Rules::<8>::new(&aws, Joint::Butt, false).unwrap();
        assert_eq!(rules.judge(&deep, None).verdict, Verdict::Fail);
        // Placed, a profile that lost its place cannot pass a deep undercut.
        let mut rules = Rules::<8>::new(&aws, Joint::Butt, true).unwrap();
        assert_eq!(rules.judge(&deep, Some(0.0)).verdict, Verdict::Pass);
        assert_eq!(rules.judge(&deep, None).verdict, Verdict::Unmeasured);
        // The source's own undercut limit replaces the standard's rule.
        let own = SpecSource {
            undercut_max_mm: Some(1.2),
            ..aws
        };
        let mut rules = Rules::<8>::new(&own, Joint::Butt, true).unwrap();
        assert_eq!(rules.judge(&deep, Some(0.0)).verdict, Verdict::Fail);
    }

    #[test]
    fn a_short_weld_allows_a_quarter_of_its_length() {
        let rules = Rules::<8>::new(&iso_fillet(Level::C), Joint::Fillet, true).unwrap();
        for (thin_mm, verdict) in [(12, Verdict::Pass), (18, Verdict::Fail)] {
            let mut r = rules.clone();
            let mut weld = r.weld::<4>();
            for mm in 0..=60 {
                let throat = if mm < thin_mm { 4.5 } else { 5.2 };
                let j = r.judge(&fillet(throat), Some(mm as f32));
                assert_eq!(j.verdict, Verdict::Pass);
                weld.push(mm, Some(mm as f32), &j);
            }
            assert_eq!(weld.verdict(), verdict, "{thin_mm} mm thin of 60");
        }
    }
}
