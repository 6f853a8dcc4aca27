//! A frame built into the core, and checksums of what the core makes of it: the matcher's
//! disparity rows and a bead profile's measures. Firmware prints them, the host computes them
//! again, and the two must agree bit for bit: the proof that the same core runs on every
//! target with the same results.
//!
//! The frame is an integer texture (a hash of the pixel position) and its right view the same
//! texture shifted by a disparity that steps every 16 rows; the profile is a bead cross-section
//! on a plate, with an undercut, resampled as [`profile::measure`](crate::profile::measure)
//! takes it.
//!
//! ```
//! use weldstereo_core::selftest;
//! let mut storage = vec![0u64; selftest::STORAGE_WORDS];
//! let a = selftest::run(&mut storage).unwrap();
//! let b = selftest::run(&mut storage).unwrap();
//! assert_eq!(a, b);
//! assert_eq!(a.rows, selftest::HEIGHT as u32);
//! assert!(a.valid > a.rows * 40);
//! ```

use crate::disparity::SUBPIXEL_SCALE;
use crate::geometry::{Plane, Reprojection};
use crate::pipeline::{StereoConfig, StereoMatcher};
use crate::profile::section::{
    FrameSection, Outcome, Pinhole, RowStore, Scene, SectionConfig, SectionPoint, SectionStorage,
};
use crate::profile::{measure, MeasureConfig, Measures, PlatePlane, Travel, Unmeasured};
use crate::quality::{Joint, Judgement, Measured, Rules, SpecError, SpecSource};
use crate::rectify::{RectifyConfig, RemapTable, StereoRectifier, TableShape};
use crate::ConfigError;

/// Frame width, px.
pub const WIDTH: usize = 96;
/// Frame height, rows.
pub const HEIGHT: usize = 48;
/// Disparities searched.
pub const DISPARITIES: u16 = 16;
/// Storage words the self-test's matcher needs at most.
pub const STORAGE_WORDS: usize = 4096;
/// Bins of the bead profile (0.1 mm apart).
pub const BINS: usize = 160;

/// What the core made of the built-in frame and profile.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Checksums {
    /// Disparity rows out.
    pub rows: u32,
    /// Valid disparities out.
    pub valid: u32,
    /// FNV-1a over every disparity (1/16 px, little-endian), row by row.
    pub disparity: u32,
    /// FNV-1a over the bits of the profile's measures (width, height, toe angles, area,
    /// undercuts), or of `0xFFFF_FFFF` when it was not measured.
    pub profile: u32,
    /// FNV-1a over the rectified rows (left, right, both validities) of the frame through
    /// [`rectify`]'s tables.
    pub rectified: u32,
    /// FNV-1a over the built-in weld frame's section, streamed row by row through
    /// [`FrameSection`] (see [`section_checksum`]).
    pub section: u32,
}

/// The self-test's remap table shape: the frame, an 8 px grid.
pub const TABLE: TableShape = TableShape {
    width: WIDTH,
    height: HEIGHT,
    step_log2: 3,
};

/// Entries of one [`TABLE`].
pub const TABLE_ENTRIES: usize = TABLE.entries();

/// A camera's remap table for the self-test: a mild rotation and barrel-like bend, different
/// for each camera, in 1/64 px (integer, so every target builds the same table).
pub fn table(right: bool, nodes: &mut [i16; TABLE_ENTRIES]) {
    let sign = if right { -1 } else { 1 };
    let cols = TABLE.cols();
    for (i, pair) in nodes.chunks_exact_mut(2).enumerate() {
        let (u, v) = ((i % cols * 8) as i32 - 48, (i / cols * 8) as i32 - 24);
        let dx = sign * v * 3 + (u * u + v * v) * u / 512;
        let dy = -sign * u * 3 + (u * u + v * v) * v / 512;
        pair[0] = dx as i16;
        pair[1] = dy as i16;
    }
}

/// Storage words the self-test's rectifier needs at most.
pub const RECTIFY_WORDS: usize = 2048;

/// The frame's raw rows through two [`table`]s: the checksum of every rectified row.
pub fn rectify(storage: &mut [u64]) -> Result<u32, ConfigError> {
    let (mut tl, mut tr) = ([0i16; TABLE_ENTRIES], [0i16; TABLE_ENTRIES]);
    table(false, &mut tl);
    table(true, &mut tr);
    let (left, right) = (RemapTable::new(TABLE, &tl)?, RemapTable::new(TABLE, &tr)?);
    let cfg = RectifyConfig {
        raw_width: WIDTH,
        raw_height: HEIGHT,
        max_ring_rows: HEIGHT,
    };
    let mut rect = StereoRectifier::new(cfg, left, right, storage)?;
    let mut h = FNV_START;
    let mut sink = |r: crate::rectify::RectifiedRow<'_>| {
        for part in [r.left, r.right, r.left_valid, r.right_valid] {
            h = fnv(h, part);
        }
    };
    let (mut l, mut r) = ([0u8; WIDTH], [0u8; WIDTH]);
    for y in 0..HEIGHT {
        row(y, false, &mut l);
        row(y, true, &mut r);
        let _ = rect.push_row(&l, &r, &mut sink);
    }
    rect.finish(&mut sink);
    Ok(h)
}

/// The matcher configuration of the self-test: the defaults, [`WIDTH`] x [`DISPARITIES`],
/// without the occlusion fill, as the weld pipeline (whose cost the board model predicts from
/// these counts) runs it.
pub const fn config() -> StereoConfig {
    let mut cfg = StereoConfig::new(WIDTH, DISPARITIES);
    cfg.fill_occlusions = false;
    cfg
}

/// Pixel `(x, y)` of the texture.
fn texture(x: usize, y: usize) -> u8 {
    let mut h = (x as u32).wrapping_mul(0x9E37_79B1) ^ (y as u32).wrapping_mul(0x85EB_CA77);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    (h >> 24) as u8
}

/// The true disparity of row `y`, px.
pub fn disparity_of_row(y: usize) -> usize {
    3 + y / 16 * 4
}

/// Row `y` of the left or right view.
pub fn row(y: usize, right: bool, out: &mut [u8; WIDTH]) {
    let shift = if right { disparity_of_row(y) } else { 0 };
    for (x, p) in out.iter_mut().enumerate() {
        // The right view sees the left's point x at x - d.
        *p = texture(x + DISPARITIES as usize + shift, y);
    }
}

/// FNV-1a over `bytes`, continuing from `h`.
pub fn fnv(mut h: u32, bytes: &[u8]) -> u32 {
    for &b in bytes {
        h = (h ^ b as u32).wrapping_mul(0x0100_0193);
    }
    h
}

/// The FNV-1a offset basis.
pub const FNV_START: u32 = 0x811C_9DC5;

/// Run the matcher on the frame and measure the profile.
pub fn run(storage: &mut [u64]) -> Result<Checksums, ConfigError> {
    let mut m = StereoMatcher::new(config(), storage)?;
    let mut sums = Checksums {
        disparity: FNV_START,
        ..Checksums::default()
    };
    let (mut l, mut r, mut out) = ([0u8; WIDTH], [0u8; WIDTH], [0u16; WIDTH]);
    let take = |out: &[u16; WIDTH], sums: &mut Checksums| {
        sums.rows += 1;
        for d in out {
            sums.valid += (*d != crate::disparity::INVALID) as u32;
            sums.disparity = fnv(sums.disparity, &d.to_le_bytes());
        }
    };
    for y in 0..HEIGHT {
        row(y, false, &mut l);
        row(y, true, &mut r);
        if let Ok(Some(_)) = m.push_row(&l, &r, &mut out) {
            take(&out, &mut sums);
        }
    }
    while m.finish(&mut out).is_some() {
        take(&out, &mut sums);
    }
    sums.profile = profile_checksum();
    let mut rect = [0u64; RECTIFY_WORDS];
    sums.rectified = rectify(&mut rect)?;
    sums.section = section_checksum();
    Ok(sums)
}

/// The matcher alone on the frame with `disparities` disparities (firmware timing: two ranges
/// separate the cost per pixel from the cost per disparity). Returns the rows out.
pub fn match_only(disparities: u16, storage: &mut [u64]) -> Result<u32, ConfigError> {
    let mut cfg = config();
    cfg.num_disparities = disparities;
    match_with(cfg, storage)
}

/// The matcher alone on the frame with configuration `cfg` (its width must be [`WIDTH`]).
/// Returns the rows out.
pub fn match_with(cfg: StereoConfig, storage: &mut [u64]) -> Result<u32, ConfigError> {
    let mut m = StereoMatcher::new(cfg, storage)?;
    let (mut l, mut r, mut out) = ([0u8; WIDTH], [0u8; WIDTH], [0u16; WIDTH]);
    let mut rows = 0;
    for y in 0..HEIGHT {
        row(y, false, &mut l);
        row(y, true, &mut r);
        if let Ok(Some(_)) = m.push_row(&l, &r, &mut out) {
            rows += 1;
        }
    }
    while m.finish(&mut out).is_some() {
        rows += 1;
    }
    Ok(rows)
}

/// The configurations the firmware times, each the default with one stage changed, so the
/// differences give each stage's share: `(name, config)`.
pub fn stage_variants() -> [(&'static str, StereoConfig); 8] {
    let base = config();
    let with = |f: fn(&mut StereoConfig)| {
        let mut c = base;
        f(&mut c);
        c
    };
    [
        ("base", base),
        ("d24", with(|c| c.num_disparities = 24)),
        ("d32", with(|c| c.num_disparities = 32)),
        ("d48", with(|c| c.num_disparities = 48)),
        ("no_median", with(|c| c.median = false)),
        ("no_lr", with(|c| c.lr_max_diff = None)),
        (
            "no_subpixel",
            with(|c| c.subpixel = crate::disparity::Subpixel::None),
        ),
        (
            "four_paths",
            with(|c| {
                if let crate::aggregate::Aggregation::Sgm { from_right, .. } = &mut c.aggregation {
                    *from_right = false;
                }
            }),
        ),
    ]
}

/// Height of the built-in bead section at bin `i`, mm: a plate 0.01 mm/mm sloped, a 6 mm wide
/// bead 1.8 mm high, and a 0.3 mm undercut beside its left toe.
pub fn section_height(i: usize) -> f32 {
    let x = i as f32 * 0.1 - 8.0;
    let plate = 0.01 * x;
    let bead = if x.abs() < 3.0 {
        1.8 * (1.0 - (x / 3.0) * (x / 3.0))
    } else {
        0.0
    };
    let groove = if (-3.6..-3.0).contains(&x) { -0.3 } else { 0.0 };
    plate + bead + groove
}

/// FNV-1a over the built-in section's measures (see [`Checksums::profile`]).
pub fn profile_checksum() -> u32 {
    match section_measures() {
        Ok(m) => m
            .values()
            .iter()
            .fold(FNV_START, |h, v| fnv(h, &v.to_bits().to_le_bytes())),
        Err(_) => fnv(FNV_START, &u32::MAX.to_le_bytes()),
    }
}

/// The built-in section's measures.
pub fn section_measures() -> Result<Measures, Unmeasured> {
    let mut bins = [0f32; BINS];
    for (i, b) in bins.iter_mut().enumerate() {
        *b = section_height(i);
    }
    measure(&bins, -8.0, 0.1, &MeasureConfig::default())
}

/// The built-in section (a bead) judged against `source`, as one unplaced profile, and an
/// FNV-1a over the judgement: the verdict's name, then each finding's rule bit and excess bits.
///
/// ```
/// use weldstereo_core::quality::{SpecSource, Verdict};
/// use weldstereo_core::selftest;
/// // ISO 5817 B: the 1.8 mm high, 6 mm wide bead is over 502's 1 mm + 0.1 b.
/// let b = SpecSource::standard("iso5817:B:10".parse().unwrap());
/// let (j, _) = selftest::judge(&b).unwrap();
/// assert_eq!(j.verdict, Verdict::Fail);
/// assert!(j.findings.iter().any(|f| f.rule.name() == "502-excess-weld-metal"));
/// let d = SpecSource::standard("iso5817:D:10".parse().unwrap());
/// assert_eq!(selftest::judge(&d).unwrap().0.verdict, Verdict::Pass);
/// ```
pub fn judge(source: &SpecSource) -> Result<(Judgement, u32), SpecError> {
    let mut rules = Rules::<1>::new(source, Joint::Butt, false)?;
    let measured = section_measures().map_or(Measured::default(), |m| Measured::bead(&m));
    let j = rules.judge(&measured, None);
    let mut h = fnv(FNV_START, j.verdict.name().as_bytes());
    for f in &j.findings {
        h = fnv(h, &f.rule.bit().to_le_bytes());
        h = fnv(h, &f.by.to_bits().to_le_bytes());
    }
    Ok((j, h))
}

/// Width of the built-in weld frame, px.
pub const WELD_WIDTH: usize = 192;
/// Height of the built-in weld frame, rows.
pub const WELD_HEIGHT: usize = 96;
/// Rows of the weld frame the section's store keeps: the row window a measured frame predicts.
pub const WELD_ROWS: core::ops::Range<usize> = 40..80;
/// Section points the self-test keeps at most.
pub const WELD_POINTS: usize = 4096;
/// The weld frame's camera: focal length px, baseline mm, plate distance mm.
const WELD_RIG: (f32, f32, f32) = (2400.0, 40.0, 200.0);
/// The band's start in the weld frame, px: [`weld_disparity`] is 1/16 px above it.
pub const WELD_BAND: f32 = 470.0;
/// The pool's rows and columns in the weld frame.
const WELD_POOL: ((usize, usize), (usize, usize)) = ((20, 40), (88, 104));

/// Height of the weld frame's bead at lateral position `x` mm: 8 mm wide, 1.8 mm high.
fn weld_bead(x: f32) -> f32 {
    let half = 4.0;
    (1.8 * (1.0 - (x / half) * (x / half))).max(0.0)
}

/// The weld frame's disparity at `(u, v)`, 1/16 px over the band: a camera looking straight
/// down at the plate, the bead on the rows after the pool, found by ray casting.
pub fn weld_disparity(u: usize, v: usize) -> u16 {
    let (f, baseline, plate) = WELD_RIG;
    let ray = (u as f32 - WELD_WIDTH as f32 / 2.0) / f;
    let mut z = plate;
    if v > WELD_POOL.0 .1 {
        for _ in 0..24 {
            z = plate - weld_bead(ray * z);
        }
    }
    let d = (f * baseline / z - WELD_BAND) * f32::from(SUBPIXEL_SCALE);
    libm::roundf(d.max(0.0)) as u16
}

/// Rectified left row `v` of the weld frame: the bright pool on a grey plate.
pub fn weld_row(v: usize, out: &mut [u8; WELD_WIDTH]) {
    let ((top, bottom), (left, right)) = WELD_POOL;
    for (u, p) in out.iter_mut().enumerate() {
        let pool = (top..=bottom).contains(&v) && (left..=right).contains(&u);
        *p = if pool { 250 } else { 90 };
    }
}

/// The weld frame's scene: the camera, and the plate facing it.
pub fn weld_scene() -> Result<Scene, ConfigError> {
    let (f, baseline, plate) = WELD_RIG;
    let (cx, cy) = (WELD_WIDTH as f32 / 2.0, WELD_HEIGHT as f32 / 2.0);
    let q = [
        [1.0, 0.0, 0.0, -f64::from(cx)],
        [0.0, 1.0, 0.0, -f64::from(cy)],
        [0.0, 0.0, 0.0, f64::from(f)],
        [0.0, 0.0, 1.0 / f64::from(baseline), 0.0],
    ];
    Ok(Scene {
        reproject: Reprojection::new(q)?,
        plate: PlatePlane {
            normal: [0.0, 0.0, -1.0],
            offset: -plate,
        },
        camera: Pinhole { f, cx, cy },
        size: (WELD_WIDTH, WELD_HEIGHT),
        lap: false,
        cfg: SectionConfig::default(),
    })
}

/// The weld frame streamed row by row through [`FrameSection`], as a row window after a
/// measured frame: each left row to the pool tracker, each disparity row to a store of
/// [`WELD_ROWS`], the section cut at the end.
///
/// ```
/// use weldstereo_core::selftest;
/// let out = selftest::weld_section().unwrap();
/// let m = out.measures.unwrap();
/// assert!((m.width - 8.0).abs() < 0.3 && (m.height - 1.8).abs() < 0.05, "{m:?}");
/// assert_eq!((out.dropped, out.flags), (0, Default::default()));
/// ```
pub fn weld_section() -> Result<Outcome, ConfigError> {
    let mut kept = [0u16; WELD_WIDTH * (WELD_ROWS.end - WELD_ROWS.start)];
    let shift = Plane {
        a: 0.0,
        b: 0.0,
        c: WELD_BAND,
    };
    let mut section = FrameSection::new(weld_scene()?, RowStore::new(&mut kept, WELD_WIDTH, shift));
    section.start(WELD_ROWS);
    // The bead runs along the columns: two rows of disparities make the frame.
    let (mut plate, mut bead) = ([0u16; WELD_WIDTH], [0u16; WELD_WIDTH]);
    for (u, (p, b)) in plate.iter_mut().zip(bead.iter_mut()).enumerate() {
        (*p, *b) = (weld_disparity(u, 0), weld_disparity(u, WELD_HEIGHT - 1));
    }
    let mut left = [0u8; WELD_WIDTH];
    for v in 0..WELD_HEIGHT {
        weld_row(v, &mut left);
        section.push_left(v, &left);
        let disp = if v > WELD_POOL.0 .1 { &bead } else { &plate };
        // Rows come in order, so none is refused.
        let _ = section.push_disparity(v, disp);
    }
    let mut points = [SectionPoint::default(); WELD_POINTS];
    let (mut heights, mut counts) = ([0f32; BINS * 2], [0u16; BINS * 2]);
    let mut storage = SectionStorage {
        points: &mut points,
        heights: &mut heights,
        counts: &mut counts,
    };
    let mut direction = crate::profile::section::STRAIGHT;
    Ok(section.finish(
        0..WELD_WIDTH,
        Some(Travel::BeadBelow),
        &mut direction,
        &mut storage,
    ))
}

/// FNV-1a over the weld frame's section (see [`Checksums::section`]): profile row, valid
/// fraction's bits and the measures' bits, or of `0xFFFF_FFFF` when it was not measured.
pub fn section_checksum() -> u32 {
    match weld_section() {
        Ok(Outcome {
            measures: Some(m),
            profile_row: Some(row),
            valid_fraction,
            ..
        }) => {
            let h = fnv(FNV_START, &row.to_le_bytes());
            let h = fnv(h, &valid_fraction.to_bits().to_le_bytes());
            m.values()
                .iter()
                .fold(h, |h, v| fnv(h, &v.to_bits().to_le_bytes()))
        }
        _ => fnv(FNV_START, &u32::MAX.to_le_bytes()),
    }
}

/// Whether the target's SIMD lane forms of the hot loops ([`crate::aggregate`]'s SGM path
/// update: NEON on AArch64, DSP words on ARMv7E-M; [`crate::disparity`]'s selection passes
/// and [`crate::census`]'s costs: DSP words on ARMv7E-M) give the same bits as their scalar references on `rounds` random
/// pixels from `seed`; on targets without a lane form both sides are the scalar form. Gives the
/// first round that differs. The firmware runs it on each target under QEMU.
///
/// ```
/// assert_eq!(weldstereo_core::selftest::lanes_agree(7, 200), Ok(()));
/// ```
pub fn lanes_agree(seed: u32, rounds: usize) -> Result<(), usize> {
    crate::aggregate::lanes_agree(seed, rounds)?;
    crate::disparity::lanes_agree(seed, rounds)?;
    crate::census::lanes_agree(seed, rounds)
}

/// The lane checks' random numbers: xorshift32 from `seed` (0 counts as 1).
pub(crate) fn xorshift(seed: u32) -> impl FnMut() -> u32 {
    let mut x = seed.max(1);
    move || {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        x
    }
}
