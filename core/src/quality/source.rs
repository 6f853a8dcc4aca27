//! What a spec is written as: a standard and the sizes and limits that override it.
//!
//! A [`SpecSource`] holds a spec file's fields as plain numbers (with the `serde` feature it is
//! read straight from TOML; firmware builds compile one in). [`SpecSource::build`] checks it and
//! turns it into the [`Spec`] for a joint, with typed errors that name the field.

use core::fmt;
use core::str::FromStr;

use super::{Band, Joint, Level, Spec, SpecError, Underrun};

/// A standard a spec starts from, for a plate thickness in mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Standard {
    /// ISO 5817:2014 at a quality level.
    Iso5817 {
        /// Quality level.
        level: Level,
        /// Plate thickness, mm.
        thickness: f32,
    },
    /// AWS D1.1, statically loaded.
    AwsD11 {
        /// Plate thickness, mm.
        thickness: f32,
    },
}

impl Standard {
    /// The standard's limits for `joint`.
    ///
    /// ```
    /// use weldstereo_core::quality::{Joint, Standard};
    /// let s: Standard = "iso5817:C:10".parse().unwrap();
    /// assert_eq!(s.spec(Joint::Butt).unwrap().undercut_max, Some(0.5));
    /// let thin: Standard = "iso5817:b:2".parse().unwrap();
    /// assert!(thin.spec(Joint::Butt).is_err()); // its limits are for t > 3 mm
    /// ```
    pub fn spec(&self, joint: Joint) -> Result<Spec, SpecError> {
        match *self {
            Self::Iso5817 { level, thickness } => Spec::iso5817(level, joint, thickness),
            Self::AwsD11 { thickness } => Spec::aws_d1_1(joint, thickness),
        }
    }

    /// The plate thickness, mm.
    pub fn thickness(&self) -> f32 {
        match *self {
            Self::Iso5817 { thickness, .. } | Self::AwsD11 { thickness } => thickness,
        }
    }
}

/// Parses `iso5817:B|C|D:T` or `aws-d1.1:T`, `T` the plate thickness in mm.
///
/// ```
/// use weldstereo_core::quality::{Level, SpecError, Standard};
/// assert_eq!(
///     "aws-d1.1:12".parse::<Standard>(),
///     Ok(Standard::AwsD11 { thickness: 12.0 })
/// );
/// assert_eq!("iso5817:E:10".parse::<Standard>(), Err(SpecError::Level));
/// assert_eq!("iso5817:C:-3".parse::<Standard>(), Err(SpecError::Thickness(-3.0)));
/// assert_eq!("din:8".parse::<Standard>(), Err(SpecError::Standard));
/// ```
impl FromStr for Standard {
    type Err = SpecError;

    fn from_str(text: &str) -> Result<Self, SpecError> {
        let mut parts = text.split(':');
        let parsed = match (parts.next(), parts.next(), parts.next(), parts.next()) {
            (Some("iso5817"), Some(level), Some(t), None) => Self::Iso5817 {
                level: match level {
                    "B" | "b" => Level::B,
                    "C" | "c" => Level::C,
                    "D" | "d" => Level::D,
                    _ => return Err(SpecError::Level),
                },
                thickness: thickness(t)?,
            },
            (Some("aws-d1.1"), Some(t), None, None) => Self::AwsD11 {
                thickness: thickness(t)?,
            },
            _ => return Err(SpecError::Standard),
        };
        Ok(parsed)
    }
}

fn thickness(text: &str) -> Result<f32, SpecError> {
    match text.parse::<f32>() {
        Ok(t) if t.is_finite() && t > 0.0 => Ok(t),
        Ok(t) => Err(SpecError::Thickness(t)),
        Err(_) => Err(SpecError::Thickness(f32::NAN)),
    }
}

/// A nominal size and how far below and above it may be, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct Tolerance {
    /// Nominal size.
    pub nominal: f32,
    /// How far below it.
    pub minus: f32,
    /// How far above it.
    pub plus: f32,
}

impl Tolerance {
    /// The band `nominal - minus ..= nominal + plus`; every number must be finite and not
    /// negative.
    ///
    /// ```
    /// use weldstereo_core::quality::{Band, Tolerance};
    /// let t = Tolerance { nominal: 8.0, minus: 1.0, plus: 0.5 };
    /// assert_eq!(t.band(), Some(Band { min: 7.0, max: 8.5 }));
    /// assert_eq!(Tolerance { minus: -1.0, ..t }.band(), None);
    /// ```
    pub fn band(&self) -> Option<Band> {
        let ok = |v: f32| v.is_finite() && v >= 0.0;
        (ok(self.nominal) && ok(self.minus) && ok(self.plus)).then_some(Band {
            min: self.nominal - self.minus,
            max: self.nominal + self.plus,
        })
    }
}

/// A spec as written: an optional standard, nominal sizes with tolerances, and limits that
/// override the standard's. Field names are the spec file's keys; `None` = not given.
///
/// ```
/// use weldstereo_core::quality::{Joint, SpecSource, Tolerance};
/// let source = SpecSource {
///     standard: Some("iso5817:C:10".parse().unwrap()),
///     width_mm: Some(Tolerance { nominal: 8.0, minus: 1.0, plus: 1.0 }),
///     undercut_max_mm: Some(0.3),
///     ..SpecSource::default()
/// };
/// let spec = source.build(Joint::Butt).unwrap();
/// assert_eq!((spec.width.unwrap().min, spec.undercut_max), (7.0, Some(0.3)));
/// assert_eq!(spec.toe_angle_min, Some(110.0)); // from the standard
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct SpecSource {
    /// The standard whose limits apply where no field overrides them.
    pub standard: Option<Standard>,
    /// Bead width (butt).
    pub width_mm: Option<Tolerance>,
    /// Reinforcement height (butt).
    pub height_mm: Option<Tolerance>,
    /// Each fillet leg.
    pub leg_mm: Option<Tolerance>,
    /// Fillet throat.
    pub throat_mm: Option<Tolerance>,
    /// A fillet's nominal throat `a`, from which an ISO 5817 standard's 5213 and 5214 limits
    /// are taken.
    pub throat_nominal_mm: Option<f32>,
    /// A fillet's nominal leg, from which AWS D1.1's allowed underrun is taken.
    pub leg_nominal_mm: Option<f32>,
    /// Deepest undercut at either toe.
    pub undercut_max_mm: Option<f32>,
    /// Smallest toe angle, degrees.
    pub toe_angle_min_deg: Option<f32>,
}

impl SpecSource {
    /// A source that is only `standard`.
    pub const fn standard(standard: Standard) -> Self {
        Self {
            standard: Some(standard),
            width_mm: None,
            height_mm: None,
            leg_mm: None,
            throat_mm: None,
            throat_nominal_mm: None,
            leg_nominal_mm: None,
            undercut_max_mm: None,
            toe_angle_min_deg: None,
        }
    }

    /// Check the fields that do not depend on the joint.
    ///
    /// ```
    /// use weldstereo_core::quality::{SpecError, SpecSource};
    /// let s = SpecSource { throat_nominal_mm: Some(5.0), ..SpecSource::default() };
    /// assert_eq!(s.check(), Err(SpecError::NeedsIso5817("throat_nominal_mm")));
    /// let s = SpecSource { undercut_max_mm: Some(f32::NAN), ..SpecSource::default() };
    /// assert_eq!(s.check(), Err(SpecError::Limit("undercut_max_mm")));
    /// ```
    pub fn check(&self) -> Result<(), SpecError> {
        let limits = [
            ("undercut_max_mm", self.undercut_max_mm),
            ("toe_angle_min_deg", self.toe_angle_min_deg),
        ];
        for (field, v) in limits {
            if v.is_some_and(|v| !(v.is_finite() && v >= 0.0)) {
                return Err(SpecError::Limit(field));
            }
        }
        let bands = [
            ("width_mm", self.width_mm),
            ("height_mm", self.height_mm),
            ("leg_mm", self.leg_mm),
            ("throat_mm", self.throat_mm),
        ];
        for (field, t) in bands {
            if t.is_some_and(|t| t.band().is_none()) {
                return Err(SpecError::Tolerance(field));
            }
        }
        if let Some(a) = self.throat_nominal_mm {
            self.iso_level()
                .ok_or(SpecError::NeedsIso5817("throat_nominal_mm"))?;
            if !(a.is_finite() && a > 0.0) {
                return Err(SpecError::Throat(a));
            }
        }
        if let Some(leg) = self.leg_nominal_mm {
            if !matches!(self.standard, Some(Standard::AwsD11 { .. })) {
                return Err(SpecError::NeedsAwsD11("leg_nominal_mm"));
            }
            if !(leg.is_finite() && leg > 0.0) {
                return Err(SpecError::Leg(leg));
            }
        }
        Ok(())
    }

    /// The spec for `joint`: the standard's limits, then each given field over them.
    pub fn build(&self, joint: Joint) -> Result<Spec, SpecError> {
        self.check()?;
        let mut spec = match &self.standard {
            Some(s) => s.spec(joint)?,
            None => Spec::none(joint),
        };
        let band = |t: Option<Tolerance>| t.and_then(|t| t.band());
        spec.width = band(self.width_mm).or(spec.width);
        spec.height = band(self.height_mm).or(spec.height);
        spec.legs = band(self.leg_mm).or(spec.legs);
        spec.throat = band(self.throat_mm).or(spec.throat);
        spec.undercut_max = self.undercut_max_mm.or(spec.undercut_max);
        spec.toe_angle_min = self.toe_angle_min_deg.or(spec.toe_angle_min);
        if let (Some(a), Some(level)) = (self.throat_nominal_mm, self.iso_level()) {
            spec = spec.with_iso5817_throat(level, a)?;
        }
        spec.leg_underrun = self.leg_nominal_mm.map(Underrun::aws_fillet);
        Ok(spec)
    }

    fn iso_level(&self) -> Option<Level> {
        match self.standard {
            Some(Standard::Iso5817 { level, .. }) => Some(level),
            _ => None,
        }
    }
}

/// The text form, as on the command line.
///
/// ```
/// use weldstereo_core::quality::{Level, Standard};
/// let s = Standard::Iso5817 { level: Level::C, thickness: 10.0 };
/// assert_eq!(format!("{s}"), "iso5817:C:10");
/// ```
impl fmt::Display for Standard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Iso5817 { level, thickness } => write!(f, "iso5817:{level:?}:{thickness}"),
            Self::AwsD11 { thickness } => write!(f, "aws-d1.1:{thickness}"),
        }
    }
}

#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for Standard {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Text;
        impl serde::de::Visitor<'_> for Text {
            type Value = Standard;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a standard: iso5817:B|C|D:T or aws-d1.1:T")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Standard, E> {
                v.parse()
                    .map_err(|e| E::custom(format_args!("standard: `{v}`: {e}")))
            }
        }
        d.deserialize_str(Text)
    }
}
