//! Quality rules: a weld specification and the verdict on one profile.
//!
//! A [`Spec`] holds the limits a profile is judged against: tolerance bands on the sizes, and the
//! limits of the standards' imperfections. [`Spec::iso5817`] and [`Spec::aws_d1_1`] build the
//! standard ones for a plate thickness; [`Spec::judge`] turns one profile's [`Measured`] values
//! into a [`Judgement`]: the verdict and each violated rule with how far beyond its limit the
//! profile is. A rule whose measure is missing makes the profile [`Verdict::Unmeasured`], never
//! passing. Rules over the weld's length (AWS D1.1's accumulated undercut, ISO 5817's short
//! imperfections) are [`Rules`]; shares of the whole weld (AWS D1.1's undersized fillet) are
//! [`WeldJudge`]'s. [`SpecSource`] is a spec as written, in a file or compiled into firmware.
//!
//! ```
//! use weldstereo_core::quality::{Joint, Level, Measured, Spec, Verdict};
//! let spec = Spec::iso5817(Level::C, Joint::Butt, 10.0).unwrap();
//! let bead = Measured {
//!     width: Some(8.0),
//!     height: Some(2.0),
//!     toe_angles: (Some(135.0), Some(128.0)),
//!     undercut: (Some(0.2), Some(0.7)),
//!     ..Measured::default()
//! };
//! let j = spec.judge(&bead);
//! assert_eq!(j.verdict, Verdict::Fail);
//! // Undercut (5011) is limited to 0.1 t = 1 mm, capped at 0.5 mm: 0.2 mm too deep.
//! assert_eq!(j.findings.len(), 1);
//! assert_eq!(j.findings[0].rule.name(), "5011-undercut");
//! assert!((j.findings[0].by - 0.2).abs() < 1e-6);
//! ```

use core::fmt;

mod length;
mod source;
mod weld;
pub use length::{LengthRule, Rules};
pub use source::{SpecSource, Standard, Tolerance};
pub use weld::{RuleSet, Share, Stretch, WeldJudge, Worst};

/// The joint the spec is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Joint {
    /// Butt weld or bead on plate: width and reinforcement height.
    Butt,
    /// Fillet weld: legs, throat and convexity.
    Fillet,
}

/// ISO 5817 quality level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// Stringent.
    B,
    /// Intermediate.
    C,
    /// Moderate.
    D,
}

/// A tolerance band, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    /// Smallest value allowed.
    pub min: f32,
    /// Largest value allowed.
    pub max: f32,
}

/// A limit that grows with the weld's width `b`: `min(base + per_width * b, cap)`, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Growing {
    /// Limit at zero width.
    pub base: f32,
    /// Growth per mm of width.
    pub per_width: f32,
    /// Largest limit.
    pub cap: f32,
}

impl Growing {
    /// The limit for width `b`.
    ///
    /// ```
    /// use weldstereo_core::quality::Growing;
    /// let g = Growing { base: 1.0, per_width: 0.1, cap: 5.0 };
    /// assert_eq!((g.at(8.0), g.at(100.0)), (1.8, 5.0));
    /// ```
    pub fn at(&self, b: f32) -> f32 {
        (self.base + self.per_width * b).min(self.cap)
    }
}

/// Why a spec cannot be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SpecError {
    /// The plate thickness is not a positive number of mm.
    Thickness(f32),
    /// ISO 5817's limits here are those for plates thicker than 3 mm.
    ThinPlate(f32),
    /// The nominal throat is not a positive number of mm.
    Throat(f32),
    /// The nominal leg is not a positive number of mm.
    Leg(f32),
    /// A standard that is not `iso5817:B|C|D:T` or `aws-d1.1:T`.
    Standard,
    /// An ISO 5817 quality level other than B, C or D.
    Level,
    /// The named limit is not a number, or is negative.
    Limit(&'static str),
    /// The named tolerance has a negative or non-finite number.
    Tolerance(&'static str),
    /// The named field needs an ISO 5817 standard.
    NeedsIso5817(&'static str),
    /// The named field needs the AWS D1.1 standard.
    NeedsAwsD11(&'static str),
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Thickness(t) if t.is_nan() => {
                f.write_str("the plate thickness must be a positive number of mm")
            }
            Self::Thickness(t) => write!(
                f,
                "the plate thickness must be a positive number of mm, not {t}"
            ),
            Self::ThinPlate(t) => write!(
                f,
                "plate thickness {t} mm: the ISO 5817 limits built in are those for t > 3 mm"
            ),
            Self::Throat(a) => write!(f, "nominal throat {a} mm is not a positive number"),
            Self::Leg(v) => write!(f, "leg_nominal_mm: {v} is not a positive number of mm"),
            Self::Standard => {
                f.write_str("expected iso5817:B|C|D:T or aws-d1.1:T (T the plate thickness, mm)")
            }
            Self::Level => f.write_str("the ISO 5817 quality level is B, C or D"),
            Self::Limit(field) => write!(f, "{field}: must be a number, not negative"),
            Self::Tolerance(field) => write!(
                f,
                "{field}: nominal, minus and plus must be numbers of mm, none negative"
            ),
            Self::NeedsIso5817(field) => write!(
                f,
                "{field}: its limits (5213, 5214) need standard = \"iso5817:B|C|D:T\""
            ),
            Self::NeedsAwsD11(field) => {
                write!(f, "{field}: its underrun needs standard = \"aws-d1.1:T\"")
            }
        }
    }
}

/// The limits a profile is judged against; `None` = not judged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spec {
    /// The joint.
    pub joint: Joint,
    /// Bead width (butt).
    pub width: Option<Band>,
    /// Reinforcement height (butt).
    pub height: Option<Band>,
    /// Each fillet leg.
    pub legs: Option<Band>,
    /// Fillet throat.
    pub throat: Option<Band>,
    /// Deepest undercut at either toe, mm.
    pub undercut_max: Option<f32>,
    /// Excess weld metal (butt): the reinforcement height against the bead width.
    pub excess_metal: Option<Growing>,
    /// Excessive convexity (fillet) against the width of the weld face.
    pub convexity: Option<Growing>,
    /// Smallest toe angle, degrees (180 = flush).
    pub toe_angle_min: Option<f32>,
    /// Thinnest fillet throat, mm (ISO 5817 5213, insufficient throat thickness).
    pub throat_min: Option<f32>,
    /// Thickest fillet throat, mm (ISO 5817 5214, excessive throat thickness).
    pub throat_max: Option<f32>,
    /// A fillet's nominal leg and how far under it a leg may be (AWS D1.1's underrun): a leg
    /// further under fails; one under nominal but within it is [`Judgement::undersized`], which
    /// the standard allows for 10 % of the weld's length.
    pub leg_underrun: Option<Underrun>,
    /// A fillet's nominal throat `a` under ISO 5817 5213: a throat under it (and not under
    /// [`throat_min`](Self::throat_min)) is [`Judgement::thin`], a short imperfection that the
    /// standard allows only over part of the weld's length ([`Rules`]).
    pub throat_nominal: Option<f32>,
}

/// A nominal size and the underrun allowed for part of the weld's length, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Underrun {
    /// Nominal size.
    pub nominal: f32,
    /// How far under it a profile may be.
    pub allowed: f32,
}

impl Underrun {
    /// AWS D1.1's fillet weld underrun for nominal leg `leg` mm: 2 mm up to 5 mm (3/16 in),
    /// 2.5 mm under 8 mm (1/4 in), 3 mm from 8 mm (5/16 in).
    ///
    /// ```
    /// use weldstereo_core::quality::Underrun;
    /// assert_eq!(Underrun::aws_fillet(5.0).allowed, 2.0);
    /// assert_eq!(Underrun::aws_fillet(6.0).allowed, 2.5);
    /// assert_eq!(Underrun::aws_fillet(10.0).allowed, 3.0);
    /// ```
    pub fn aws_fillet(leg: f32) -> Self {
        let allowed = if leg <= 5.0 {
            2.0
        } else if leg < 8.0 {
            2.5
        } else {
            3.0
        };
        Self {
            nominal: leg,
            allowed,
        }
    }
}

impl Spec {
    /// No limits: every measured profile passes.
    pub const fn none(joint: Joint) -> Self {
        Self {
            joint,
            width: None,
            height: None,
            legs: None,
            throat: None,
            undercut_max: None,
            excess_metal: None,
            convexity: None,
            toe_angle_min: None,
            throat_min: None,
            throat_max: None,
            leg_underrun: None,
            throat_nominal: None,
        }
    }

    /// ISO 5817:2014 quality level `level` for plate thickness `t` mm (> 3 mm):
    /// - 5011 continuous undercut: `h <= 0.05 t / 0.1 t / 0.2 t`, at most 0.5 / 0.5 / 1 mm;
    /// - 502 excess weld metal (butt): `h <= 1 mm + 0.1 b / 0.15 b / 0.25 b`, at most 5 / 7 /
    ///   10 mm, `b` the bead width;
    /// - 503 excessive convexity (fillet): `h <= 1 mm + 0.1 b / 0.15 b / 0.25 b`, at most 3 / 4 /
    ///   5 mm, `b` the width of the weld face;
    /// - 505 incorrect toe angle: `alpha >= 150 / 110 / 90` degrees (butt), `110 / 100 / 90`
    ///   (fillet).
    ///
    /// Sizes need the nominal size: set the bands yourself, and the throat's 5213/5214 limits
    /// with [`with_iso5817_throat`](Self::with_iso5817_throat).
    ///
    /// ```
    /// use weldstereo_core::quality::{Joint, Level, Spec};
    /// let b = Spec::iso5817(Level::B, Joint::Fillet, 8.0).unwrap();
    /// assert_eq!((b.undercut_max, b.toe_angle_min), (Some(0.4), Some(110.0)));
    /// assert_eq!(b.convexity.unwrap().at(10.0), 2.0);
    /// assert!(Spec::iso5817(Level::B, Joint::Butt, 2.0).is_err());
    /// ```
    pub fn iso5817(level: Level, joint: Joint, t: f32) -> Result<Self, SpecError> {
        let t = thickness(t)?;
        if t <= 3.0 {
            return Err(SpecError::ThinPlate(t));
        }
        let (cut, cut_cap, grow, metal_cap, convex_cap) = match level {
            Level::B => (0.05, 0.5, 0.1, 5.0, 3.0),
            Level::C => (0.1, 0.5, 0.15, 7.0, 4.0),
            Level::D => (0.2, 1.0, 0.25, 10.0, 5.0),
        };
        let toe = match (joint, level) {
            (Joint::Butt, Level::B) => 150.0,
            (Joint::Butt, Level::C) | (Joint::Fillet, Level::B) => 110.0,
            (Joint::Fillet, Level::C) => 100.0,
            (_, Level::D) => 90.0,
        };
        let growing = |cap| Growing {
            base: 1.0,
            per_width: grow,
            cap,
        };
        let mut spec = Self::none(joint);
        spec.undercut_max = Some((cut * t).min(cut_cap));
        spec.toe_angle_min = Some(toe);
        match joint {
            Joint::Butt => spec.excess_metal = Some(growing(metal_cap)),
            Joint::Fillet => spec.convexity = Some(growing(convex_cap)),
        }
        Ok(spec)
    }

    /// ISO 5817:2014's throat limits for a fillet of nominal throat `a` mm:
    /// - 5213 insufficient throat thickness: `h <= 0.3 mm + 0.1 a`, at most 1 mm (C) / 2 mm
    ///   (D) below `a`; not permitted at B. The standard allows this only for short
    ///   imperfections; judged per profile, every profile must meet it.
    /// - 5214 excessive throat thickness: `h <= 1 mm + 0.15 a` (B), `1 mm + 0.2 a` (C), at
    ///   most 3 / 4 mm above `a`; unlimited at D.
    ///
    /// ```
    /// use weldstereo_core::quality::{Joint, Level, Spec};
    /// let c = Spec::iso5817(Level::C, Joint::Fillet, 8.0).unwrap().with_iso5817_throat(Level::C, 5.0).unwrap();
    /// assert_eq!((c.throat_min, c.throat_max), (Some(4.2), Some(7.0)));
    /// let b = Spec::none(Joint::Fillet).with_iso5817_throat(Level::B, 5.0).unwrap();
    /// assert_eq!(b.throat_min, Some(5.0));
    /// let d = Spec::none(Joint::Fillet).with_iso5817_throat(Level::D, 30.0).unwrap();
    /// assert_eq!((d.throat_min, d.throat_max), (Some(28.0), None));
    /// assert!(Spec::none(Joint::Fillet).with_iso5817_throat(Level::C, -1.0).is_err());
    /// ```
    pub fn with_iso5817_throat(mut self, level: Level, a: f32) -> Result<Self, SpecError> {
        if !(a.is_finite() && a > 0.0) {
            return Err(SpecError::Throat(a));
        }
        let short = (0.3 + 0.1 * a).min(match level {
            Level::B => 0.0,
            Level::C => 1.0,
            Level::D => 2.0,
        });
        let excess = match level {
            Level::B => Some((1.0 + 0.15 * a).min(3.0)),
            Level::C => Some((1.0 + 0.2 * a).min(4.0)),
            Level::D => None,
        };
        self.throat_min = Some(a - short);
        self.throat_max = excess.map(|h| a + h);
        self.throat_nominal = Some(a);
        Ok(self)
    }

    /// AWS D1.1, statically loaded, per profile: undercut at most 1 mm (1/32 in) for `t` < 25 mm,
    /// 2 mm (1/16 in) from 25 mm. (The allowance of 2 mm over an accumulated 50 mm in any
    /// 300 mm of a thinner plate is a rule over the weld's length.)
    ///
    /// ```
    /// use weldstereo_core::quality::{Joint, Spec};
    /// assert_eq!(Spec::aws_d1_1(Joint::Butt, 12.0).unwrap().undercut_max, Some(1.0));
    /// assert_eq!(Spec::aws_d1_1(Joint::Fillet, 30.0).unwrap().undercut_max, Some(2.0));
    /// ```
    pub fn aws_d1_1(joint: Joint, t: f32) -> Result<Self, SpecError> {
        let t = thickness(t)?;
        let mut spec = Self::none(joint);
        spec.undercut_max = Some(if t < 25.0 { 1.0 } else { 2.0 });
        Ok(spec)
    }

    /// Judge one profile.
    ///
    /// ```
    /// use weldstereo_core::quality::{Joint, Measured, Spec, Verdict};
    /// let mut spec = Spec::none(Joint::Butt);
    /// spec.undercut_max = Some(0.5);
    /// // The undercut could not be measured: not a pass.
    /// let j = spec.judge(&Measured { width: Some(8.0), ..Measured::default() });
    /// assert_eq!(j.verdict, Verdict::Unmeasured);
    /// ```
    pub fn judge(&self, m: &Measured) -> Judgement {
        let mut j = Judgement::default();
        let butt = self.joint == Joint::Butt;
        if butt {
            j.band(Rule::Width, self.width, m.width);
            j.band(Rule::Height, self.height, m.height);
        } else {
            let (lower, upper) = m.legs.map_or((None, None), |(a, b)| (Some(a), Some(b)));
            j.band(Rule::Leg, self.legs, lower);
            j.band(Rule::Leg, self.legs, upper);
            j.band(Rule::Throat, self.throat, m.throat);
            if let Some(u) = self.leg_underrun {
                j.underrun(u, m.legs);
            }
            let thinnest = self.throat_min.map(|min| Band {
                min,
                max: f32::INFINITY,
            });
            j.band(Rule::InsufficientThroat, thinnest, m.throat);
            if let (Some(a), Some(t)) = (self.throat_nominal, m.throat) {
                j.thin = t < a && self.throat_min.is_none_or(|min| t >= min);
            }
            let thickest = self.throat_max.map(|max| Band {
                min: f32::NEG_INFINITY,
                max,
            });
            j.band(Rule::ExcessiveThroat, thickest, m.throat);
        }
        // A bead has two toes; a lap fillet one on the lower plate (the other side is the upper
        // plate's edge, with no toe angle or undercut).
        let toes = if butt { 2 } else { 1 };
        let cuts = [m.undercut.0, m.undercut.1];
        j.each_at_most(Rule::Undercut, self.undercut_max, cuts, toes);
        let angles = [m.toe_angles.0, m.toe_angles.1].map(|a| a.map(|a| -a));
        j.each_at_most(Rule::ToeAngle, self.toe_angle_min.map(|a| -a), angles, toes);
        let (growing, rule, value, b) = if butt {
            (self.excess_metal, Rule::ExcessMetal, m.height, m.width)
        } else {
            (self.convexity, Rule::Convexity, m.convexity, m.face_width)
        };
        if let Some(g) = growing {
            match b.filter(|b| b.is_finite()) {
                Some(b) => j.at_most(rule, Some(g.at(b)), value),
                None => j.missing = true,
            }
        }
        j.verdict = if !j.findings.is_empty() {
            Verdict::Fail
        } else if j.missing {
            Verdict::Unmeasured
        } else {
            Verdict::Pass
        };
        j
    }
}

fn thickness(t: f32) -> Result<f32, SpecError> {
    if t.is_finite() && t > 0.0 {
        Ok(t)
    } else {
        Err(SpecError::Thickness(t))
    }
}

/// One profile's measures, mm and degrees; `None` where not measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measured {
    /// Bead width, toe to toe (butt).
    pub width: Option<f32>,
    /// Reinforcement height (butt).
    pub height: Option<f32>,
    /// Toe angles, image left and right.
    pub toe_angles: (Option<f32>, Option<f32>),
    /// Undercut depths, image left and right.
    pub undercut: (Option<f32>, Option<f32>),
    /// Fillet legs: on the lower plate, up the upper plate.
    pub legs: Option<(f32, f32)>,
    /// Fillet throat.
    pub throat: Option<f32>,
    /// Fillet convexity (negative = concave).
    pub convexity: Option<f32>,
    /// Width of a fillet's face, toe to toe (the `b` of ISO 5817's 503).
    pub face_width: Option<f32>,
}

impl Measured {
    /// A bead's measures from the profile stage (NaN = not measured).
    ///
    /// ```
    /// use weldstereo_core::profile::Measures;
    /// use weldstereo_core::quality::Measured;
    /// let m = Measures { width: 8.0, undercut: (0.2, f32::NAN), ..Measures::default() };
    /// let q = Measured::bead(&m);
    /// assert_eq!((q.width, q.undercut), (Some(8.0), (Some(0.2), None)));
    /// ```
    pub fn bead(m: &crate::profile::Measures) -> Self {
        let some = |v: f32| v.is_finite().then_some(v);
        Self {
            width: some(m.width),
            height: some(m.height),
            toe_angles: (some(m.toe_angles.0), some(m.toe_angles.1)),
            undercut: (some(m.undercut.0), some(m.undercut.1)),
            ..Self::default()
        }
    }
}

/// A rule of the spec.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// Bead width outside its band.
    Width,
    /// Reinforcement height outside its band.
    Height,
    /// A fillet leg outside its band.
    Leg,
    /// Fillet throat outside its band.
    Throat,
    /// Undercut too deep (ISO 5817 5011).
    Undercut,
    /// Excess weld metal (ISO 5817 502).
    ExcessMetal,
    /// Excessive convexity (ISO 5817 503).
    Convexity,
    /// Toe angle too small (ISO 5817 505).
    ToeAngle,
    /// Undercut over its base limit for too long a length of weld ([`LengthRule`]).
    UndercutLength,
    /// Fillet throat too thin (ISO 5817 5213).
    InsufficientThroat,
    /// Fillet throat too thick (ISO 5817 5214).
    ExcessiveThroat,
    /// A fillet leg under its nominal size by more than the allowed underrun (AWS D1.1).
    UndersizedFillet,
    /// Undersized fillet (within the underrun) over more than its share of the weld's length.
    UndersizedLength,
    /// Fillet throat under its nominal size (within 5213's limit) over more than ISO 5817's
    /// short imperfection: 25 mm in any 100 mm, or 25 % of a weld shorter than 100 mm.
    ThroatLength,
}

impl Rule {
    /// Every rule, in [`bit`](Self::bit) order.
    pub const ALL: [Rule; 14] = [
        Self::Width,
        Self::Height,
        Self::Leg,
        Self::Throat,
        Self::Undercut,
        Self::ExcessMetal,
        Self::Convexity,
        Self::ToeAngle,
        Self::UndercutLength,
        Self::InsufficientThroat,
        Self::ExcessiveThroat,
        Self::UndersizedFillet,
        Self::UndersizedLength,
        Self::ThroatLength,
    ];

    /// The rule's bit in a [`RuleSet`].
    ///
    /// ```
    /// use weldstereo_core::quality::Rule;
    /// assert!(Rule::ALL.iter().enumerate().all(|(i, r)| r.bit() == 1 << i));
    /// ```
    pub fn bit(&self) -> u16 {
        1 << (*self as u16)
    }

    /// A short name for flags, with the ISO 5817 reference number where there is one.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Width => "width",
            Self::Height => "height",
            Self::Leg => "leg",
            Self::Throat => "throat",
            Self::Undercut => "5011-undercut",
            Self::ExcessMetal => "502-excess-weld-metal",
            Self::Convexity => "503-convexity",
            Self::ToeAngle => "505-toe-angle",
            Self::UndercutLength => "undercut-length",
            Self::InsufficientThroat => "5213-insufficient-throat",
            Self::ExcessiveThroat => "5214-excessive-throat",
            Self::UndersizedFillet => "undersized-fillet",
            Self::UndersizedLength => "undersized-length",
            Self::ThroatLength => "5213-throat-length",
        }
    }

    /// The unit of [`Finding::by`].
    pub fn unit(&self) -> &'static str {
        match self {
            Self::ToeAngle => "deg",
            Self::UndersizedLength => "%",
            _ => "mm",
        }
    }
}

/// A violated rule and by how much the profile is beyond its limit (always positive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Finding {
    /// The rule.
    pub rule: Rule,
    /// How far beyond the limit, in the rule's [unit](Rule::unit).
    pub by: f32,
    /// The limit crossed, same unit.
    pub limit: f32,
}

impl Finding {
    /// How far beyond its limit, as a fraction of the limit: comparable across rules.
    ///
    /// ```
    /// use weldstereo_core::quality::{Finding, Rule};
    /// let f = Finding { rule: Rule::Undercut, by: 0.25, limit: 0.5 };
    /// assert_eq!(f.severity(), 0.5);
    /// ```
    pub fn severity(&self) -> f32 {
        self.by / self.limit.abs().max(1e-3)
    }
}

impl fmt::Display for Finding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}+{:.2}{}", self.rule.name(), self.by, self.rule.unit())
    }
}

/// A profile's verdict.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Verdict {
    /// Every judged measure is within its limits.
    #[default]
    Pass,
    /// At least one rule is violated.
    Fail,
    /// No rule is violated, but a judged measure is missing.
    Unmeasured,
}

impl Verdict {
    /// `pass`, `fail` or `unmeasured`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Pass => "pass",
            Self::Fail => "fail",
            Self::Unmeasured => "unmeasured",
        }
    }
}

/// Findings kept per profile: one per rule and side.
pub const MAX_FINDINGS: usize = 13;

/// The verdict on one profile and what it violates.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Judgement {
    /// The verdict.
    pub verdict: Verdict,
    /// The violated rules, in the order the spec judges them.
    pub findings: heapless::Vec<Finding, MAX_FINDINGS>,
    /// A fillet leg under its nominal size but within the allowed underrun
    /// ([`Spec::leg_underrun`]): allowed only over part of the weld's length.
    pub undersized: bool,
    /// The fillet throat under its nominal size but within ISO 5817 5213's limit
    /// ([`Spec::throat_nominal`]): a short imperfection, allowed only over part of the length.
    pub thin: bool,
    missing: bool,
}

impl Judgement {
    /// Add a finding from a rule over the weld's length: the profile fails.
    ///
    /// ```
    /// use weldstereo_core::quality::{Finding, Judgement, Rule, Verdict};
    /// let mut j = Judgement::default();
    /// j.add(Finding { rule: Rule::UndercutLength, by: 4.0, limit: 50.0 });
    /// assert_eq!(j.verdict, Verdict::Fail);
    /// ```
    pub fn add(&mut self, finding: Finding) {
        // Capacity covers every per-profile rule and side plus this one.
        let _ = self.findings.push(finding);
        self.verdict = Verdict::Fail;
    }

    fn found(&mut self, rule: Rule, by: f32, limit: f32) {
        if by > 0.0 {
            // Capacity covers every rule and side, so nothing is dropped.
            let limit = limit.abs();
            let _ = self.findings.push(Finding { rule, by, limit });
        }
    }

    fn underrun(&mut self, u: Underrun, legs: Option<(f32, f32)>) {
        let Some(least) = legs.map(|(a, b)| a.min(b)).filter(|v| v.is_finite()) else {
            self.missing = true;
            return;
        };
        let floor = u.nominal - u.allowed;
        self.found(Rule::UndersizedFillet, floor - least, floor);
        self.undersized = least < u.nominal && least >= floor;
    }

    fn band(&mut self, rule: Rule, band: Option<Band>, value: Option<f32>) {
        let Some(band) = band else { return };
        match value {
            Some(v) if v.is_finite() && v < band.min => self.found(rule, band.min - v, band.min),
            Some(v) if v.is_finite() => self.found(rule, v - band.max, band.max),
            _ => self.missing = true,
        }
    }

    /// [`at_most`](Self::at_most) for each side; fewer than `needed` sides measured is missing.
    fn each_at_most(&mut self, rule: Rule, limit: Option<f32>, v: [Option<f32>; 2], needed: usize) {
        let Some(limit) = limit else { return };
        let seen = v.iter().flatten().filter(|x| x.is_finite()).count();
        for x in v.iter().flatten().filter(|x| x.is_finite()) {
            self.found(rule, x - limit, limit);
        }
        if seen < needed {
            self.missing = true;
        }
    }

    fn at_most(&mut self, rule: Rule, limit: Option<f32>, value: Option<f32>) {
        let Some(limit) = limit else { return };
        match value {
            Some(v) if v.is_finite() => self.found(rule, v - limit, limit),
            _ => self.missing = true,
        }
    }
}
