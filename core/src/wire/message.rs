//! The [`Profile`] and [`VerdictMsg`] messages.

use super::Error;
use crate::profile::Unmeasured;
use crate::quality::{Rule, Verdict, MAX_FINDINGS};

/// Most profile points one [`Profile`] carries (51.2 mm of section at 0.1 mm).
pub const MAX_POINTS: usize = 512;

const MAGIC: [u8; 2] = *b"WS";
const VERSION: u8 = 1;
const TYPE_PROFILE: u8 = 1;
const TYPE_VERDICT: u8 = 2;
const VERDICT_HEADER: u8 = VERSION << 4 | TYPE_VERDICT;
const NONE_I32: i32 = i32::MIN;
const NONE_U16: u16 = u16::MAX;
const NONE_U64: u64 = u64::MAX;
/// A missing profile point.
const NONE_POINT: i16 = i16::MIN;
const HEADER_LEN: usize = 92;
const FINDING_LEN: usize = 5;

/// Why a profile is flagged, one bit each: the sensor's own conditions (not the spec's rules,
/// which are [`Rule`] bits).
///
/// ```
/// use weldstereo_core::wire::Status;
/// let s = Status::NO_POOL.with(Status::RELOCKED);
/// assert!(s.contains(Status::NO_POOL));
/// let names: Vec<&str> = s.names().collect();
/// assert_eq!(names, ["relocked", "no-pool"]);
/// assert_eq!(Status::from_name("no-pool"), Some(Status::NO_POOL));
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Status(pub u16);

impl Status {
    /// The frame could not be read or had the wrong size.
    pub const BAD_FRAME: Status = Status(1 << 0);
    /// The plate was searched for again on this frame.
    pub const RELOCKED: Status = Status(1 << 1);
    /// No weld pool was found.
    pub const NO_POOL: Status = Status(1 << 2);
    /// The section was moved back from the pool to see both toes.
    pub const MOVED_BACK: Status = Status(1 << 3);
    /// No row for the section.
    pub const NO_PROFILE_ROW: Status = Status(1 << 4);
    /// Too few 3D points in the section.
    pub const TOO_FEW_POINTS: Status = Status(1 << 5);
    /// No plate line in the section.
    pub const NO_PLATE: Status = Status(1 << 6);
    /// Nothing stands out of the plate.
    pub const NO_BEAD: Status = Status(1 << 7);
    /// The raised part has no plate on one side.
    pub const OPEN_SIDE: Status = Status(1 << 8);
    /// Too few points around a toe.
    pub const TOE_HIDDEN: Status = Status(1 << 9);
    /// A lap fillet's section shows one plate only.
    pub const ONE_PLATE: Status = Status(1 << 10);
    /// A fillet leg under nominal but within the allowed underrun (AWS D1.1).
    pub const UNDERSIZED: Status = Status(1 << 11);
    /// The frame could not be decoded at all.
    pub const UNREADABLE: Status = Status(1 << 12);
    /// A fillet throat under nominal but within ISO 5817 5213's limit (a short imperfection).
    pub const THIN_THROAT: Status = Status(1 << 13);
    /// The sensor was searching for the plate on this frame: nothing is measured yet.
    pub const LOCKING: Status = Status(1 << 14);
    /// No plate is locked on: lock-on found none in the working range, or its band could not
    /// be set up.
    pub const NO_LOCK: Status = Status(1 << 15);

    const NAMES: [&'static str; 16] = [
        "bad-frame",
        "relocked",
        "no-pool",
        "moved-back",
        "no-profile-row",
        "too-few-points",
        "no-plate",
        "no-bead",
        "open-side",
        "toe-hidden",
        "one-plate",
        "undersized",
        "unreadable",
        "thin-throat",
        "locking",
        "no-lock",
    ];

    /// Both sets of bits.
    pub const fn with(self, other: Status) -> Status {
        Status(self.0 | other.0)
    }

    /// Add `other`'s bits.
    pub fn insert(&mut self, other: Status) {
        self.0 |= other.0;
    }

    /// Whether every bit of `other` is set.
    pub fn contains(&self, other: Status) -> bool {
        self.0 & other.0 == other.0
    }

    /// No bit set.
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }

    /// The names of the set bits, in bit order.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES
            .iter()
            .enumerate()
            .filter(move |(i, _)| self.0 & (1 << i) != 0)
            .map(|(_, n)| *n)
    }

    /// The bit of a name, if it is one.
    pub fn from_name(name: &str) -> Option<Status> {
        let i = Self::NAMES.iter().position(|n| *n == name)?;
        Some(Status(1 << i))
    }
}

impl From<Unmeasured> for Status {
    /// The flag of a section that gave no measures.
    ///
    /// ```
    /// use weldstereo_core::{profile::Unmeasured, wire::Status};
    /// assert_eq!(Status::from(Unmeasured::ToeHidden), Status::TOE_HIDDEN);
    /// ```
    fn from(why: Unmeasured) -> Self {
        match why {
            Unmeasured::NoPlate => Self::NO_PLATE,
            Unmeasured::NoBead => Self::NO_BEAD,
            Unmeasured::OpenSide => Self::OPEN_SIDE,
            Unmeasured::ToeHidden => Self::TOE_HIDDEN,
            Unmeasured::OnePlate => Self::ONE_PLATE,
        }
    }
}

/// A finding on the wire: the rule and by how much, in hundredths of the rule's
/// [unit](Rule::unit) (0.01 mm, 0.01 deg or 0.01 %).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WireFinding {
    /// The rule.
    pub rule: Rule,
    /// Beyond the limit by this many hundredths of the rule's unit.
    pub by_centi: i32,
}

/// One bead profile: measures, verdict and the resampled cross-section.
///
/// Lengths are micrometres, angles hundredths of a degree, area thousandths of mm², the valid
/// fraction ten-thousandths; `None` is sent as the field's reserved value (`i32::MIN`,
/// `u16::MAX`, `u64::MAX`).
///
/// ```
/// use weldstereo_core::wire::Profile;
/// let mut p = Profile::default();
/// p.height_um = Some(2_410);
/// p.points.extend_from_slice(&[0, 120, i16::MIN]).unwrap();
/// let mut buf = [0u8; Profile::MAX_LEN];
/// let n = p.encode(&mut buf).unwrap();
/// assert_eq!(n, Profile::len_for(0, 3));
/// assert_eq!(Profile::decode(&buf[..n]), Ok(p));
/// ```
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Profile {
    /// Message counter of the sender, wrapping.
    pub seq: u32,
    /// Capture time of the frame, µs.
    pub timestamp_us: Option<u64>,
    /// Frame number in the session.
    pub frame: u32,
    /// The profile's verdict; `None` when no spec is judged.
    pub verdict: Option<Verdict>,
    /// `true` for a fillet (legs in the width and height fields), `false` for a bead.
    pub fillet: bool,
    /// The sensor's flags.
    pub status: Status,
    /// Bits of every violated [`Rule`] (also those beyond the findings that fit).
    pub rules: u16,
    /// Rectified row of the freeze line.
    pub freeze_row: Option<u16>,
    /// Rectified row of the section.
    pub profile_row: Option<u16>,
    /// Valid 3D points in the section, 1/10000.
    pub valid_e4: u16,
    /// Bead width (fillet: lower leg), µm.
    pub width_um: Option<i32>,
    /// Reinforcement height (fillet: upper leg), µm.
    pub height_um: Option<i32>,
    /// Left toe angle, 0.01 deg.
    pub toe_left_cdeg: Option<i32>,
    /// Right toe angle, 0.01 deg.
    pub toe_right_cdeg: Option<i32>,
    /// Cross-section area above the plate, 0.001 mm².
    pub area_e3mm2: Option<i32>,
    /// Undercut beside the left toe, µm.
    pub undercut_left_um: Option<i32>,
    /// Undercut beside the right toe, µm.
    pub undercut_right_um: Option<i32>,
    /// Bead centre from the image centre, µm.
    pub center_offset_um: Option<i32>,
    /// Fillet throat, µm.
    pub throat_um: Option<i32>,
    /// Fillet convexity, µm.
    pub convexity_um: Option<i32>,
    /// Position along the weld, µm.
    pub position_um: Option<i32>,
    /// The findings that fit, most important first.
    pub findings: heapless::Vec<WireFinding, MAX_FINDINGS>,
    /// Lateral position of the first point, µm.
    pub x0_um: i32,
    /// Lateral step between points, µm.
    pub dx_um: u16,
    /// Height of one point unit, µm.
    pub z_scale_um: u16,
    /// Height of point value 0, µm.
    pub z_offset_um: i32,
    /// Heights above the plate line: `z_offset_um + v * z_scale_um` µm; `i16::MIN` = no point.
    pub points: heapless::Vec<i16, MAX_POINTS>,
}

impl Profile {
    /// Longest encoded profile, bytes.
    pub const MAX_LEN: usize = HEADER_LEN + FINDING_LEN * MAX_FINDINGS + 2 * MAX_POINTS;

    /// A missing point.
    pub const NO_POINT: i16 = NONE_POINT;

    /// Encoded length with `findings` findings and `points` points.
    pub const fn len_for(findings: usize, points: usize) -> usize {
        HEADER_LEN + FINDING_LEN * findings + 2 * points
    }

    /// Encode into `out`; returns the length written.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, Error> {
        let len = Self::len_for(self.findings.len(), self.points.len());
        let out = out.get_mut(..len).ok_or(Error::BufferTooSmall)?;
        let mut w = Writer { out, at: 0 };
        w.bytes(&MAGIC);
        w.bytes(&[VERSION, TYPE_PROFILE]);
        w.bytes(&self.seq.to_le_bytes());
        w.bytes(&self.timestamp_us.unwrap_or(NONE_U64).to_le_bytes());
        w.bytes(&self.frame.to_le_bytes());
        w.bytes(&[verdict_code(self.verdict), self.fillet as u8]);
        for v in [self.status.0, self.rules] {
            w.bytes(&v.to_le_bytes());
        }
        for v in [self.freeze_row, self.profile_row] {
            w.bytes(&v.unwrap_or(NONE_U16).to_le_bytes());
        }
        w.bytes(&self.valid_e4.to_le_bytes());
        for v in self.measures() {
            w.bytes(&v.unwrap_or(NONE_I32).to_le_bytes());
        }
        w.bytes(&[self.findings.len() as u8, 0]);
        w.bytes(&(self.points.len() as u16).to_le_bytes());
        w.bytes(&self.x0_um.to_le_bytes());
        w.bytes(&self.dx_um.to_le_bytes());
        w.bytes(&self.z_scale_um.to_le_bytes());
        w.bytes(&self.z_offset_um.to_le_bytes());
        for f in &self.findings {
            w.bytes(&[f.rule as u8]);
            w.bytes(&f.by_centi.to_le_bytes());
        }
        for p in &self.points {
            w.bytes(&p.to_le_bytes());
        }
        Ok(len)
    }

    /// Decode one whole message; every field is checked.
    pub fn decode(bytes: &[u8]) -> Result<Self, Error> {
        let mut r = Reader { bytes, at: 0 };
        if r.array::<2>()? != MAGIC {
            return Err(Error::Magic);
        }
        let [version, kind] = r.array::<2>()?;
        if version != VERSION {
            return Err(Error::Version(version));
        }
        if kind != TYPE_PROFILE {
            return Err(Error::Type(kind));
        }
        let mut p = Profile {
            seq: r.u32()?,
            timestamp_us: some_if(r.u64()?, NONE_U64),
            frame: r.u32()?,
            ..Profile::default()
        };
        let [verdict, fillet] = r.array::<2>()?;
        p.verdict = verdict_from(verdict)?;
        p.fillet = match fillet {
            0 => false,
            1 => true,
            _ => return Err(Error::Field("joint")),
        };
        // Every status bit has a meaning: no value is out of range.
        p.status = Status(r.u16()?);
        p.rules = r.u16()?;
        if p.rules >> Rule::ALL.len() != 0 {
            return Err(Error::Field("rules"));
        }
        p.freeze_row = some_if(r.u16()?, NONE_U16);
        p.profile_row = some_if(r.u16()?, NONE_U16);
        p.valid_e4 = r.u16()?;
        if p.valid_e4 > 10_000 {
            return Err(Error::Field("valid"));
        }
        let mut m = [None; 11];
        for v in &mut m {
            *v = some_if(r.i32()?, NONE_I32);
        }
        p.set_measures(m);
        let [findings, _] = r.array::<2>()?;
        let points = r.u16()? as usize;
        if findings as usize > MAX_FINDINGS || points > MAX_POINTS {
            return Err(Error::Field("count"));
        }
        if bytes.len() != Self::len_for(findings as usize, points) {
            return Err(Error::Length);
        }
        p.x0_um = r.i32()?;
        p.dx_um = r.u16()?;
        p.z_scale_um = r.u16()?;
        p.z_offset_um = r.i32()?;
        for _ in 0..findings {
            let rule = *Rule::ALL
                .get(r.array::<1>()?[0] as usize)
                .ok_or(Error::Field("finding"))?;
            let f = WireFinding {
                rule,
                by_centi: r.i32()?,
            };
            p.findings.push(f).map_err(|_| Error::Field("count"))?;
        }
        for _ in 0..points {
            let v = i16::from_le_bytes(r.array::<2>()?);
            p.points.push(v).map_err(|_| Error::Field("count"))?;
        }
        Ok(p)
    }

    /// The short verdict message of this profile.
    ///
    /// ```
    /// use weldstereo_core::{quality::Verdict, wire::{Profile, VerdictMsg}};
    /// let mut p = Profile::default();
    /// p.frame = 70_000;
    /// p.verdict = Some(Verdict::Fail);
    /// let v = p.verdict_msg();
    /// assert_eq!(v.frame, (70_000 % 65_536) as u16);
    /// assert_eq!(VerdictMsg::decode(&v.encode()), Ok(v));
    /// ```
    pub fn verdict_msg(&self) -> VerdictMsg {
        VerdictMsg {
            frame: self.frame as u16,
            verdict: self.verdict,
            rules: self.rules,
            status: self.status,
        }
    }

    fn measures(&self) -> [Option<i32>; 11] {
        [
            self.width_um,
            self.height_um,
            self.toe_left_cdeg,
            self.toe_right_cdeg,
            self.area_e3mm2,
            self.undercut_left_um,
            self.undercut_right_um,
            self.center_offset_um,
            self.throat_um,
            self.convexity_um,
            self.position_um,
        ]
    }

    fn set_measures(&mut self, m: [Option<i32>; 11]) {
        [
            self.width_um,
            self.height_um,
            self.toe_left_cdeg,
            self.toe_right_cdeg,
            self.area_e3mm2,
            self.undercut_left_um,
            self.undercut_right_um,
            self.center_offset_um,
            self.throat_um,
            self.convexity_um,
            self.position_um,
        ] = m;
    }
}

/// The 8-byte verdict of one profile: one classic CAN frame.
///
/// ```
/// use weldstereo_core::{quality::Verdict, wire::{Status, VerdictMsg}};
/// let v = VerdictMsg { frame: 12, verdict: Some(Verdict::Pass), rules: 0, status: Status::MOVED_BACK };
/// let bytes = v.encode();
/// assert_eq!(bytes[0], 0x12);
/// assert_eq!(VerdictMsg::decode(&bytes), Ok(v));
/// assert!(VerdictMsg::decode(&bytes[..7]).is_err());
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct VerdictMsg {
    /// The frame number's low 16 bits.
    pub frame: u16,
    /// The verdict; `None` when no spec is judged.
    pub verdict: Option<Verdict>,
    /// Bits of the violated [`Rule`]s.
    pub rules: u16,
    /// The sensor's flags.
    pub status: Status,
}

impl VerdictMsg {
    /// Encoded length, bytes.
    pub const LEN: usize = 8;

    /// The 8 bytes.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let [f0, f1] = self.frame.to_le_bytes();
        let [r0, r1] = self.rules.to_le_bytes();
        let [s0, s1] = self.status.0.to_le_bytes();
        [
            VERDICT_HEADER,
            verdict_code(self.verdict),
            f0,
            f1,
            r0,
            r1,
            s0,
            s1,
        ]
    }

    /// Decode 8 bytes; every field is checked.
    pub fn decode(bytes: &[u8]) -> Result<Self, Error> {
        let [h, v, f0, f1, r0, r1, s0, s1] =
            <[u8; 8]>::try_from(bytes).map_err(|_| Error::Length)?;
        if h != VERDICT_HEADER {
            return Err(Error::Magic);
        }
        let rules = u16::from_le_bytes([r0, r1]);
        let status = Status(u16::from_le_bytes([s0, s1]));
        if rules >> Rule::ALL.len() != 0 {
            return Err(Error::Field("rules"));
        }
        Ok(Self {
            frame: u16::from_le_bytes([f0, f1]),
            verdict: verdict_from(v)?,
            rules,
            status,
        })
    }
}

/// Either message, told apart by its first bytes.
// No heap to box the profile in; a receiver holds one decoded message at a time.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Message {
    /// A whole profile.
    Profile(Profile),
    /// A verdict only.
    Verdict(VerdictMsg),
}

impl Message {
    /// Decode a profile (starts with the magic `WS`) or a verdict (8 bytes, header `0x12`).
    ///
    /// ```
    /// use weldstereo_core::wire::{Message, VerdictMsg};
    /// let v = VerdictMsg::default();
    /// assert_eq!(Message::decode(&v.encode()), Ok(Message::Verdict(v)));
    /// assert!(Message::decode(b"junk").is_err());
    /// ```
    pub fn decode(bytes: &[u8]) -> Result<Self, Error> {
        if bytes.starts_with(&MAGIC) {
            Profile::decode(bytes).map(Self::Profile)
        } else {
            VerdictMsg::decode(bytes).map(Self::Verdict)
        }
    }
}

fn verdict_code(v: Option<Verdict>) -> u8 {
    match v {
        None => 0,
        Some(Verdict::Pass) => 1,
        Some(Verdict::Fail) => 2,
        Some(Verdict::Unmeasured) => 3,
    }
}

fn verdict_from(code: u8) -> Result<Option<Verdict>, Error> {
    Ok(match code {
        0 => None,
        1 => Some(Verdict::Pass),
        2 => Some(Verdict::Fail),
        3 => Some(Verdict::Unmeasured),
        _ => return Err(Error::Field("verdict")),
    })
}

fn some_if<T: PartialEq>(v: T, none: T) -> Option<T> {
    (v != none).then_some(v)
}

struct Writer<'a> {
    out: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    /// The caller sized `out` exactly, so a short write would be a bug; it is skipped, never
    /// a panic.
    fn bytes(&mut self, b: &[u8]) {
        if let Some(dst) = self.out.get_mut(self.at..self.at + b.len()) {
            dst.copy_from_slice(b);
        }
        self.at += b.len();
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn array<const N: usize>(&mut self) -> Result<[u8; N], Error> {
        let s = self.bytes.get(self.at..self.at + N).ok_or(Error::Length)?;
        self.at += N;
        <[u8; N]>::try_from(s).map_err(|_| Error::Length)
    }
    fn u16(&mut self) -> Result<u16, Error> {
        self.array().map(u16::from_le_bytes)
    }
    fn u32(&mut self) -> Result<u32, Error> {
        self.array().map(u32::from_le_bytes)
    }
    fn i32(&mut self) -> Result<i32, Error> {
        self.array().map(i32::from_le_bytes)
    }
    fn u64(&mut self) -> Result<u64, Error> {
        self.array().map(u64::from_le_bytes)
    }
}
