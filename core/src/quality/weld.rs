//! The whole weld, judged profile by profile: its verdict, worst finding, failures per rule,
//! the stretches that did not pass, and the share of its length that was undersized.

use super::{Finding, Judgement, Rule, Verdict};

/// A set of [`Rule`]s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RuleSet(u16);

impl RuleSet {
    /// Add `rule`.
    pub fn insert(&mut self, rule: Rule) {
        self.0 |= rule.bit();
    }

    /// Whether `rule` is in the set.
    ///
    /// ```
    /// use weldstereo_core::quality::{Rule, RuleSet};
    /// let mut s = RuleSet::default();
    /// s.insert(Rule::Width);
    /// assert!(s.contains(Rule::Width) && !s.contains(Rule::Height));
    /// ```
    pub fn contains(&self, rule: Rule) -> bool {
        self.0 & rule.bit() != 0
    }

    /// The rules in the set, in [`Rule::ALL`]'s order.
    pub fn iter(&self) -> impl Iterator<Item = Rule> + '_ {
        Rule::ALL.into_iter().filter(|r| self.contains(*r))
    }
}

/// Consecutive profiles with the same verdict other than pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stretch {
    /// `Fail` or `Unmeasured`.
    pub verdict: Verdict,
    /// The rules its profiles failed.
    pub rules: RuleSet,
    /// First and last profile.
    pub first: u32,
    /// Last profile.
    pub last: u32,
    /// Place of the first profile along the weld, mm (when placed).
    pub from: Option<f32>,
    /// Place of the last profile, mm.
    pub to: Option<f32>,
}

impl Stretch {
    /// Take in the profile `profile`: the worse verdict, the rules of both.
    fn extend(&mut self, profile: u32, at: Option<f32>, verdict: Verdict, rules: RuleSet) {
        self.last = profile;
        self.to = at;
        self.rules.0 |= rules.0;
        self.verdict = worse(self.verdict, verdict);
    }
}

/// The worst finding: the largest excess relative to its limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Worst {
    /// The finding.
    pub finding: Finding,
    /// Its profile.
    pub profile: u32,
    /// Its place along the weld, mm.
    pub at: Option<f32>,
}

/// The part of the weld undersized within its allowed underrun.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Share {
    /// Percent of the length (of the profiles, when not placed).
    pub percent: f32,
    /// Undersized length: mm when placed, else profiles.
    pub length: f32,
    /// Whether profiles were placed along the weld.
    pub placed: bool,
    /// Percent allowed.
    pub allowed: f32,
}

/// The whole weld's judge: fixed memory, `S` stretches kept (beyond them, each new stretch is
/// merged into the last, which can only lengthen a reported stretch, never hide one).
///
/// Each profile stands for the weld from the previous profile's place to its own, or for one
/// profile's worth when profiles are not placed.
///
/// ```
/// use weldstereo_core::quality::{Joint, Measured, Spec, Verdict, WeldJudge};
/// let mut spec = Spec::none(Joint::Butt);
/// spec.width = Some(weldstereo_core::quality::Band { min: 7.0, max: 9.0 });
/// let mut weld = WeldJudge::<8>::new(None);
/// for (i, w) in [8.0, 8.1, 6.5, 6.0, 8.0, f32::NAN, 8.0].into_iter().enumerate() {
///     let m = Measured { width: w.is_finite().then_some(w), ..Measured::default() };
///     weld.push(i as u32, Some(i as f32 * 0.5), &spec.judge(&m));
/// }
/// assert_eq!(weld.verdict(), Verdict::Fail);
/// let s = weld.stretches();
/// assert_eq!((s.len(), s[0].first, s[0].last, s[0].to), (2, 2, 3, Some(1.5)));
/// assert_eq!(s[1].verdict, Verdict::Unmeasured);
/// let worst = weld.worst().unwrap();
/// assert_eq!((worst.profile, worst.finding.by), (3, 1.0));
/// ```
#[derive(Clone, Debug)]
pub struct WeldJudge<const S: usize> {
    verdict: Verdict,
    worst: Option<Worst>,
    failures: [u32; Rule::ALL.len()],
    stretches: heapless::Vec<Stretch, S>,
    merged: u32,
    allowed_share: Option<f32>,
    under: f32,
    total: f32,
    placed: Option<bool>,
    last_at: Option<f32>,
    first_undersized: Option<(u32, Option<f32>)>,
    short_throat: bool,
    thin: f32,
    first_thin: Option<(u32, Option<f32>)>,
}

/// ISO 5817's short imperfection in a weld shorter than 100 mm: at most 25 % of its length.
const SHORT_WELD: (f32, f32) = (100.0, 0.25);

impl<const S: usize> WeldJudge<S> {
    /// A judge; `undersized_share` is the percent of the length a profile may be undersized
    /// within its underrun ([`Judgement::undersized`]; AWS D1.1: 10), `None` when the spec has
    /// no underrun.
    pub const fn new(undersized_share: Option<f32>) -> Self {
        Self {
            verdict: Verdict::Pass,
            worst: None,
            failures: [0; Rule::ALL.len()],
            stretches: heapless::Vec::new(),
            merged: 0,
            allowed_share: undersized_share,
            under: 0.0,
            total: 0.0,
            placed: None,
            last_at: None,
            first_undersized: None,
            short_throat: false,
            thin: 0.0,
            first_thin: None,
        }
    }

    /// Also judge ISO 5817 5213's short imperfection over the whole weld: a placed weld shorter
    /// than 100 mm may have a thin throat ([`Judgement::thin`]) for at most 25 % of its length.
    /// (Longer welds are judged 25 mm in any 100 mm, profile by profile:
    /// [`Rules`](super::Rules).)
    ///
    /// ```
    /// use weldstereo_core::quality::{Judgement, Rule, Verdict, WeldJudge};
    /// let mut weld = WeldJudge::<4>::new(None).with_short_throat();
    /// for mm in 0..=60 {
    ///     let mut j = Judgement::default();
    ///     j.thin = (20..40).contains(&mm);
    ///     weld.push(mm, Some(mm as f32), &j);
    /// }
    /// // 20 mm thin in a 60 mm weld: 33 %, over the 15 mm allowed.
    /// assert_eq!(weld.verdict(), Verdict::Fail);
    /// let worst = weld.worst().unwrap().finding;
    /// assert_eq!((worst.rule, worst.by, worst.limit), (Rule::ThroatLength, 5.0, 15.0));
    /// ```
    pub const fn with_short_throat(mut self) -> Self {
        self.short_throat = true;
        self
    }

    /// The next profile's judgement, at `at` mm along the weld when placed.
    pub fn push(&mut self, profile: u32, at: Option<f32>, j: &Judgement) {
        self.verdict = worse(self.verdict, j.verdict);
        let mut rules = RuleSet::default();
        for f in &j.findings {
            rules.insert(f.rule);
            let better = self
                .worst
                .is_none_or(|w| f.severity() > w.finding.severity());
            if better {
                self.worst = Some(Worst {
                    finding: *f,
                    profile,
                    at,
                });
            }
        }
        for (count, rule) in self.failures.iter_mut().zip(Rule::ALL) {
            *count += u32::from(rules.contains(rule));
        }
        if j.verdict != Verdict::Pass {
            self.stretch(profile, at, j.verdict, rules);
        }
        self.length(profile, at, j.undersized, j.thin);
    }

    fn stretch(&mut self, profile: u32, at: Option<f32>, verdict: Verdict, rules: RuleSet) {
        if let Some(s) = self.stretches.last_mut() {
            if s.last + 1 == profile && s.verdict == verdict {
                s.extend(profile, at, verdict, rules);
                return;
            }
        }
        let fresh = Stretch {
            verdict,
            rules,
            first: profile,
            last: profile,
            from: at,
            to: at,
        };
        if self.stretches.push(fresh).is_err() {
            self.merged += 1;
            if let Some(s) = self.stretches.last_mut() {
                s.extend(profile, at, verdict, rules);
            }
        }
    }

    fn length(&mut self, profile: u32, at: Option<f32>, undersized: bool, thin: bool) {
        let placed = *self.placed.get_or_insert(at.is_some());
        let step = match (placed, at, self.last_at) {
            (true, Some(at), Some(last)) => (at - last).max(0.0),
            (true, _, _) => 0.0,
            (false, _, _) => 1.0,
        };
        if at.is_some() {
            self.last_at = at;
        }
        self.total += step;
        if undersized {
            self.under += step;
            self.first_undersized.get_or_insert((profile, at));
        }
        if thin {
            self.thin += step;
            self.first_thin.get_or_insert((profile, at));
        }
    }

    /// The weld's verdict so far: fail if any profile failed or the undersized share is over
    /// its allowance, else unmeasured if any profile went unmeasured, else pass.
    pub fn verdict(&self) -> Verdict {
        if self.share_exceeded().is_some() || self.short_weld_thin().is_some() {
            Verdict::Fail
        } else {
            self.verdict
        }
    }

    /// The worst finding, the undersized share's included (by percent over the allowance).
    pub fn worst(&self) -> Option<Worst> {
        let share = self.share_exceeded().map(|share| Worst {
            finding: Finding {
                rule: Rule::UndersizedLength,
                by: share.percent - share.allowed,
                limit: share.allowed,
            },
            profile: self.first_undersized.map_or(0, |f| f.0),
            at: self.first_undersized.and_then(|f| f.1),
        });
        let thin = self.short_weld_thin().map(|finding| Worst {
            finding,
            profile: self.first_thin.map_or(0, |f| f.0),
            at: self.first_thin.and_then(|f| f.1),
        });
        [share, thin]
            .into_iter()
            .flatten()
            .fold(self.worst, |worst, w| match worst {
                Some(k) if k.finding.severity() >= w.finding.severity() => Some(k),
                _ => Some(w),
            })
    }

    /// Profiles that failed `rule` (the undersized share counts once when over).
    pub fn failures(&self, rule: Rule) -> u32 {
        let i = Rule::ALL.iter().position(|r| *r == rule).unwrap_or(0);
        let share = u32::from(rule == Rule::UndersizedLength && self.share_exceeded().is_some());
        let thin = u32::from(rule == Rule::ThroatLength && self.short_weld_thin().is_some());
        self.failures.get(i).copied().unwrap_or(0) + share + thin
    }

    /// The stretches that did not pass, in order.
    pub fn stretches(&self) -> &[Stretch] {
        &self.stretches
    }

    /// Stretches merged into the last kept one for want of room.
    pub fn merged(&self) -> u32 {
        self.merged
    }

    /// The undersized share, when the spec has an underrun.
    pub fn undersized(&self) -> Option<Share> {
        let allowed = self.allowed_share?;
        let percent = if self.total > 0.0 {
            100.0 * self.under / self.total
        } else {
            0.0
        };
        Some(Share {
            percent,
            length: self.under,
            placed: self.placed.unwrap_or(false),
            allowed,
        })
    }

    fn share_exceeded(&self) -> Option<Share> {
        self.undersized().filter(|s| s.percent > s.allowed)
    }

    /// The short-weld thin-throat finding, when a placed weld under 100 mm is over 25 %.
    fn short_weld_thin(&self) -> Option<Finding> {
        let placed = self.placed.unwrap_or(false);
        let short = placed && self.total > 0.0 && self.total < SHORT_WELD.0;
        let limit = SHORT_WELD.1 * self.total;
        (self.short_throat && short && self.thin > limit).then_some(Finding {
            rule: Rule::ThroatLength,
            by: self.thin - limit,
            limit,
        })
    }
}

/// Fail over unmeasured over pass.
fn worse(a: Verdict, b: Verdict) -> Verdict {
    match (a, b) {
        (Verdict::Fail, _) | (_, Verdict::Fail) => Verdict::Fail,
        (Verdict::Unmeasured, _) | (_, Verdict::Unmeasured) => Verdict::Unmeasured,
        _ => Verdict::Pass,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quality::Finding;

    fn judged(verdict: Verdict, rule: Option<Rule>, undersized: bool) -> Judgement {
        let mut j = Judgement {
            verdict,
            undersized,
            ..Judgement::default()
        };
        if let Some(rule) = rule {
            let _ = j.findings.push(Finding {
                rule,
                by: 1.0,
                limit: 2.0,
            });
        }
        j
    }

    #[test]
    fn a_full_list_merges_into_its_last_stretch() {
        let mut w = WeldJudge::<2>::new(None);
        for p in [0u32, 2, 4, 6] {
            w.push(p, None, &judged(Verdict::Fail, Some(Rule::Width), false));
            w.push(p + 1, None, &judged(Verdict::Pass, None, false));
        }
        let s = w.stretches();
        assert_eq!((s.len(), w.merged()), (2, 2));
        assert_eq!((s[1].first, s[1].last), (2, 6));
        assert_eq!(w.failures(Rule::Width), 4);
    }

    #[test]
    fn undersized_over_a_tenth_fails_the_weld() {
        let mut w = WeldJudge::<4>::new(Some(10.0));
        for p in 0..20u32 {
            let under = (10..13).contains(&p);
            w.push(p, Some(p as f32), &judged(Verdict::Pass, None, under));
        }
        let share = w.undersized().unwrap();
        // 3 mm of the 19 mm between the first and last profile.
        assert!((share.percent - 300.0 / 19.0).abs() < 1e-3, "{share:?}");
        assert_eq!(w.verdict(), Verdict::Fail);
        let worst = w.worst().unwrap();
        assert_eq!(
            (worst.finding.rule, worst.profile),
            (Rule::UndersizedLength, 10)
        );
        assert_eq!(w.failures(Rule::UndersizedLength), 1);
        let mut w = WeldJudge::<4>::new(Some(10.0));
        for p in 0..20u32 {
            w.push(p, None, &judged(Verdict::Pass, None, p == 5));
        }
        assert_eq!(w.undersized().unwrap().percent, 5.0);
        assert_eq!(w.verdict(), Verdict::Pass);
    }
}
