//! The streaming matcher: rectified row pairs in, disparity rows out.
//!
//! Stages, in the order rows flow through them:
//! [`Census`] (ring of `census.height` pixel rows) →
//! [`match_census_costs`](crate::census::match_census_costs) (SGM) or
//! [`match_costs_by_disparity`](crate::census::match_costs_by_disparity) (local box) (one cost
//! row) →
//! [`Aggregator`] (SGM: no delay; local box: `height / 2` rows), which hands each pixel's
//! aggregated costs (SGM), or a whole row of box sums by disparity (local), to →
//! [`Select`] (winner, uniqueness, subpixel; left-right check at the end of the row) →
//! [`Median`] (one row of delay).
//!
//! Output row `y` leaves the matcher when input row `y + latency_rows()` goes in; the last rows
//! of a frame leave through [`StereoMatcher::finish`].

use crate::aggregate::{Aggregation, Aggregator};
use crate::census::{self, AbsDiff, Census, CensusConfig, PixelPlanes};
use crate::disparity::{
    Median, Select, Selection, Subpixel, INVALID, MAX_DISPARITY, SUBPIXEL_SCALE,
};
use crate::error::{ConfigError, RowError};
use crate::fmt::debug;
use crate::storage::Carver;

/// Widest image the matcher accepts, in pixels.
pub const MAX_WIDTH: usize = 16384;

/// Operations of one row through the matcher ([`StereoConfig::row_ops`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RowOps {
    /// Pixels: a census window per image, a winner selection, a subpixel fit, a left-right
    /// check and a median window each.
    pub pixels: u64,
    /// Cost cells (pixel x disparity): a Hamming cost and the aggregation's work.
    pub cells: u64,
    /// SGM path updates (cells x paths); 0 for local aggregation.
    pub path_updates: u64,
}

/// Everything that shapes the matcher; fixed at construction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StereoConfig {
    /// Image width in pixels.
    pub width: usize,
    /// Smallest disparity searched, px.
    pub min_disparity: u16,
    /// Number of disparities searched (`min_disparity .. min_disparity + num_disparities`).
    pub num_disparities: u16,
    /// Census window.
    pub census: CensusConfig,
    /// Truncated absolute intensity difference added to the Hamming cost.
    pub intensity: AbsDiff,
    /// Aggregation mode.
    pub aggregation: Aggregation,
    /// Uniqueness ratio in percent (0 disables).
    pub uniqueness_percent: u8,
    /// Left-right consistency tolerance in px (`None` disables).
    pub lr_max_diff: Option<u16>,
    /// Subpixel refinement.
    pub subpixel: Subpixel,
    /// Streaming 3x3 median on the output.
    pub median: bool,
    /// Hold per-pixel validity masks (from [`rectify`](crate::rectify)) for
    /// [`StereoMatcher::push_row_masked`]: a pixel whose left source is invalid, or whose match
    /// lands on an invalid right pixel, comes out [`INVALID`].
    /// Costs `2 * width * (latency_rows() + 1)` bytes.
    pub validity: bool,
    /// With [`validity`](Self::validity): pixels at or above this grey level (the arc, the
    /// pool's specular glare) are invalid too, so saturation gives `INVALID`, never a
    /// confident match. `None` disables.
    pub glare: Option<u8>,
    /// Leave the left edge's pixels whose whole disparity range does not fit in the image
    /// [`INVALID`] (see [`Selection::full_range`](crate::disparity::Selection::full_range)).
    pub full_range: bool,
    /// Fill occluded pixels from the background beside them (see
    /// [`Selection::fill_occlusions`](crate::disparity::Selection::fill_occlusions)); off, they
    /// are [`INVALID`].
    pub fill_occlusions: bool,
}

impl StereoConfig {
    /// The default configuration for an image `width` wide searching `num_disparities` from 0.
    ///
    /// ```
    /// use weldstereo_core::pipeline::StereoConfig;
    /// let cfg = StereoConfig::new(640, 64);
    /// assert!(cfg.working_memory_bytes().unwrap() < 1 << 20);
    /// ```
    pub const fn new(width: usize, num_disparities: u16) -> Self {
        Self {
            width,
            min_disparity: 0,
            num_disparities,
            census: CensusConfig::new(5, 5, false),
            intensity: AbsDiff { shift: 1, cap: 8 },
            aggregation: Aggregation::Sgm {
                p1: 10,
                p2: 120,
                gamma: 4,
                from_right: true,
            },
            uniqueness_percent: 5,
            lr_max_diff: Some(2),
            subpixel: Subpixel::Equiangular,
            median: true,
            validity: false,
            glare: None,
            full_range: false,
            fill_occlusions: true,
        }
    }

    /// The default configuration of the `local` (box sum) mode: a centre-symmetric 9x3 census
    /// (13 bits, two byte planes) with a 9x9 box. A box sum spreads no information across
    /// textureless areas, so the census is wider than SGM's; the box gives the vertical extent.
    /// On the three Middlebury scenes it measured better than centre-symmetric 9x7 (bad-2 0.0857
    /// / 0.0574 / 0.1337 against 0.0862 / 0.0582 / 0.1354) at 9 % fewer instructions.
    ///
    /// ```
    /// use weldstereo_core::pipeline::StereoConfig;
    /// let cfg = StereoConfig::local(640, 64);
    /// assert_eq!(cfg.latency_rows(), 1 + 4 + 1);
    /// ```
    pub const fn local(width: usize, num_disparities: u16) -> Self {
        let mut cfg = Self::new(width, num_disparities);
        cfg.census = CensusConfig::new(9, 3, true);
        cfg.aggregation = Aggregation::Local {
            width: 9,
            height: 9,
        };
        cfg
    }

    /// The operations one row costs the matcher: the same for any pixel content, so a cost model
    /// that multiplies them by a target's instructions per operation is deterministic.
    ///
    /// ```
    /// use weldstereo_core::pipeline::StereoConfig;
    /// let ops = StereoConfig::new(640, 48).row_ops();
    /// assert_eq!((ops.pixels, ops.cells, ops.path_updates), (640, 640 * 48, 640 * 48 * 5));
    /// ```
    pub const fn row_ops(&self) -> RowOps {
        let cells = self.width as u64 * self.num_disparities as u64;
        let paths = match self.aggregation {
            Aggregation::Sgm { from_right, .. } => 4 + from_right as u64,
            Aggregation::Local { .. } => 0,
        };
        RowOps {
            pixels: self.width as u64,
            cells,
            path_updates: cells * paths,
        }
    }

    /// Check the configuration without building anything.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.width == 0 {
            return Err(ConfigError::ZeroWidth);
        }
        if self.width > MAX_WIDTH {
            return Err(ConfigError::WidthTooLarge { width: self.width });
        }
        if self.num_disparities == 0 {
            return Err(ConfigError::ZeroDisparities);
        }
        if usize::from(self.num_disparities) > self.width {
            return Err(ConfigError::TooManyDisparities {
                num: self.num_disparities,
                width: self.width,
            });
        }
        if u32::from(self.min_disparity) + u32::from(self.num_disparities) > MAX_DISPARITY {
            return Err(ConfigError::DisparityRange {
                min: self.min_disparity,
                num: self.num_disparities,
            });
        }
        self.census.validate(self.width)?;
        let max_cost = self.intensity.max_cost(self.census.bits())?;
        self.aggregation.validate(u32::from(max_cost), self.width)?;
        self.selection().validate()
    }

    fn selection(&self) -> Selection {
        Selection {
            min: self.min_disparity,
            num: self.num_disparities,
            uniqueness_percent: self.uniqueness_percent,
            lr_max_diff: self.lr_max_diff,
            subpixel: self.subpixel,
            full_range: self.full_range,
            fill_occlusions: self.fill_occlusions,
        }
    }

    /// Exact size of the storage [`StereoMatcher::new`] needs, in `u64` words.
    /// It depends on the width and disparity range, never on the image height.
    pub fn working_memory_words(&self) -> Result<usize, ConfigError> {
        let mut carver = Carver::counting();
        Parts::new(self, &mut carver)?;
        Ok(carver.used())
    }

    /// [`working_memory_words`](Self::working_memory_words) in bytes.
    pub fn working_memory_bytes(&self) -> Result<usize, ConfigError> {
        Ok(self.working_memory_words()? * 8)
    }

    /// Rows between an input row going in and the same row's disparities coming out.
    ///
    /// ```
    /// use weldstereo_core::pipeline::StereoConfig;
    /// assert_eq!(StereoConfig::new(64, 16).latency_rows(), 2 + 1); // 5-row census + median
    /// ```
    pub const fn latency_rows(&self) -> usize {
        self.census.half_height() + self.aggregation.latency_rows() + self.median as usize
    }
}

/// The stages and their buffers, carved from one storage in a fixed order.
struct Parts<'a> {
    census: Census<'a>,
    /// The census words as byte planes in pixel order, for the local box's costs by disparity.
    planes: Option<PixelPlanes<'a>>,
    costs: &'a mut [u8],
    aggregator: Aggregator<'a>,
    /// The local box's output row (by disparity); empty for SGM.
    sums: &'a mut [u16],
    select: Select<'a>,
    raw: &'a mut [u16],
    median: Option<Median<'a>>,
    masks: Option<Masks<'a>>,
}

impl<'a> Parts<'a> {
    fn new(cfg: &StereoConfig, carver: &mut Carver<'a>) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let (w, n) = (cfg.width, usize::from(cfg.num_disparities));
        let max_cost = cfg.intensity.max_cost(cfg.census.bits())?;
        let local = matches!(cfg.aggregation, Aggregation::Local { .. });
        let costs = match runs(cfg) {
            true => COST_RUN.min(w) * n,
            false => w * n,
        };
        Ok(Self {
            census: Census::new(cfg.census, w, carver)?,
            planes: if local {
                Some(PixelPlanes::new(&cfg.census, w, carver)?)
            } else {
                None
            },
            costs: carver.take(costs)?,
            aggregator: Aggregator::new(cfg.aggregation, max_cost, w, n, carver)?,
            sums: carver.take(if local { w * n } else { 0 })?,
            select: Select::new(cfg.selection(), w, carver)?,
            raw: carver.take(w)?,
            median: if cfg.median {
                Some(Median::new(w, carver)?)
            } else {
                None
            },
            masks: if cfg.validity {
                Some(Masks::new(w, cfg.latency_rows() + 1, carver)?)
            } else {
                None
            },
        })
    }
}

/// Pixels whose costs SGM takes at a time when its paths run only left to right and down: the
/// costs of a run, not of a row, are kept (1 byte per pixel and disparity less), with the same
/// bits.
pub const COST_RUN: usize = 32;

/// Whether the matcher computes its costs [`COST_RUN`] pixels at a time.
fn runs(cfg: &StereoConfig) -> bool {
    matches!(
        cfg.aggregation,
        Aggregation::Sgm {
            from_right: false,
            ..
        }
    )
}

/// The streaming census stereo matcher.
///
/// ```
/// use weldstereo_core::pipeline::{StereoConfig, StereoMatcher};
/// use weldstereo_core::disparity::INVALID;
///
/// let cfg = StereoConfig::new(64, 16);
/// let mut storage = vec![0u64; cfg.working_memory_words().unwrap()];
/// let mut matcher = StereoMatcher::new(cfg, &mut storage).unwrap();
/// // Random texture shifted by 5 px.
/// let mut seed = 1u32;
/// let mut rows = Vec::new();
/// for _ in 0..32 {
///     let row: Vec<u8> = (0..69).map(|_| { seed = seed.wrapping_mul(1664525).wrapping_add(1013904223); (seed >> 24) as u8 }).collect();
///     rows.push(row);
/// }
/// let mut out = [0u16; 64];
/// let mut got = 0;
/// for row in &rows {
///     if let Some(y) = matcher.push_row(&row[..64], &row[5..], &mut out).unwrap() {
///         assert_eq!(y, got);
///         got += 1;
///         assert!(out[40].abs_diff(5 * 16) <= 2, "5 px within 1/8 px");
///     }
/// }
/// while let Some(y) = matcher.finish(&mut out) {
///     assert_eq!(y, got);
///     got += 1;
/// }
/// assert_eq!(got, 32);
/// ```
pub struct StereoMatcher<'a> {
    cfg: StereoConfig,
    parts: Parts<'a>,
    /// Next output row number.
    next_out: u32,
    /// Next input row number.
    next_in: u32,
    /// Next row to leave the census stage.
    next_centre: u32,
    /// Rows at the top of each frame that only warm the paths ([`set_warm_rows`](Self::set_warm_rows)).
    warm: u32,
}

impl<'a> StereoMatcher<'a> {
    /// Build the matcher in `storage` (at least
    /// [`StereoConfig::working_memory_words`] words).
    pub fn new(cfg: StereoConfig, storage: &'a mut [u64]) -> Result<Self, ConfigError> {
        let needed = cfg.working_memory_words()?;
        let mut carver = Carver::with_at_least(storage, needed)?;
        let parts = Parts::new(&cfg, &mut carver)?;
        debug!(
            "stereo matcher: {} words, latency {} rows",
            needed,
            cfg.latency_rows()
        );
        Ok(Self {
            cfg,
            parts,
            next_out: 0,
            next_in: 0,
            next_centre: 0,
            warm: 0,
        })
    }

    /// The configuration the matcher was built with.
    pub fn config(&self) -> &StereoConfig {
        &self.cfg
    }

    /// From the next frame on, the first `rows` rows of each frame only warm the semi-global
    /// paths for the rows below: nothing selects their disparities, so they come out
    /// [`INVALID`], and the rows after them come out as they would
    /// have. With SGM their costs run along the paths from the row above only (no left path,
    /// no sums, no selection); the local box matches them as before. A window that starts
    /// rows above the ones it needs, for the paths to settle, saves that work.
    ///
    /// ```
    /// use weldstereo_core::pipeline::{StereoConfig, StereoMatcher};
    /// use weldstereo_core::disparity::INVALID;
    ///
    /// let cfg = StereoConfig::new(64, 16);
    /// let words = cfg.working_memory_words().unwrap();
    /// let (mut a, mut b) = (vec![0u64; words], vec![0u64; words]);
    /// let (mut all, mut warm) = (StereoMatcher::new(cfg, &mut a).unwrap(), StereoMatcher::new(cfg, &mut b).unwrap());
    /// warm.set_warm_rows(10);
    /// let row: Vec<u8> = (0..69u32).map(|x| (x * x * 37 % 251) as u8).collect();
    /// let (mut x, mut y) = ([0u16; 64], [0u16; 64]);
    /// for r in 0..20 {
    ///     let (p, q) = (all.push_row(&row[..64], &row[5..], &mut x).unwrap(), warm.push_row(&row[..64], &row[5..], &mut y).unwrap());
    ///     assert_eq!(p, q);
    ///     match p {
    ///         Some(v) if v < 10 => assert!(y.iter().all(|&d| d == INVALID)),
    ///         Some(_) => assert_eq!(x, y),
    ///         None => {}
    ///     }
    /// }
    /// ```
    pub fn set_warm_rows(&mut self, rows: u32) {
        self.warm = rows;
    }

    /// Whether the census row in hand is warm: no selection runs on it. With the median
    /// filter the last warm row is selected, as the first wanted row's median reads it.
    fn centre_is_warm(&self) -> bool {
        let selected_from = if self.parts.median.is_some() {
            self.warm.saturating_sub(1)
        } else {
            self.warm
        };
        self.next_centre < selected_from
    }

    /// Push the next rectified row pair. When a disparity row is ready it is written to `out`
    /// and its row number is returned. Slices must be `width` long; a wrong length is refused
    /// and nothing is consumed.
    pub fn push_row(
        &mut self,
        left: &[u8],
        right: &[u8],
        out: &mut [u16],
    ) -> Result<Option<u32>, RowError> {
        self.push(left, right, None, out)
    }

    /// [`push_row`](Self::push_row) with the rows' validity (`0` = invalid), as
    /// [`rectify`](crate::rectify) gives it. Needs [`StereoConfig::validity`]; without it the
    /// masks are ignored.
    ///
    /// ```
    /// use weldstereo_core::pipeline::{StereoConfig, StereoMatcher};
    /// use weldstereo_core::disparity::INVALID;
    ///
    /// let mut cfg = StereoConfig::new(48, 8);
    /// cfg.validity = true;
    /// let mut storage = vec![0u64; cfg.working_memory_words().unwrap()];
    /// let mut matcher = StereoMatcher::new(cfg, &mut storage).unwrap();
    /// let row: Vec<u8> = (0..52u32).map(|x| (x * x * 37 % 251) as u8).collect();
    /// let mut valid = [1u8; 48];
    /// valid[10] = 0;
    /// let mut out = [0u16; 48];
    /// let mut rows = Vec::new();
    /// for _ in 0..8 {
    ///     if let Some(y) = matcher.push_row_masked(&row[..48], &row[2..50], &valid, &[1; 48], &mut out).unwrap() {
    ///         rows.push((y, out[10]));
    ///     }
    /// }
    /// while let Some(y) = matcher.finish(&mut out) {
    ///     rows.push((y, out[10]));
    /// }
    /// assert!(rows.iter().all(|&(_, d)| d == INVALID));
    /// assert_eq!(rows.len(), 8);
    /// ```
    pub fn push_row_masked(
        &mut self,
        left: &[u8],
        right: &[u8],
        left_valid: &[u8],
        right_valid: &[u8],
        out: &mut [u16],
    ) -> Result<Option<u32>, RowError> {
        let width = self.cfg.width;
        for (which, got) in [
            ("left validity", left_valid.len()),
            ("right validity", right_valid.len()),
        ] {
            if got != width {
                return Err(RowError::Length {
                    which,
                    expected: width,
                    got,
                });
            }
        }
        self.push(left, right, Some((left_valid, right_valid)), out)
    }

    fn push(
        &mut self,
        left: &[u8],
        right: &[u8],
        valid: Option<(&[u8], &[u8])>,
        out: &mut [u16],
    ) -> Result<Option<u32>, RowError> {
        let width = self.cfg.width;
        for (which, got) in [
            ("left", left.len()),
            ("right", right.len()),
            ("out", out.len()),
        ] {
            if got != width {
                return Err(RowError::Length {
                    which,
                    expected: width,
                    got,
                });
            }
        }
        if let Some(masks) = self.parts.masks.as_mut() {
            masks.store(self.next_in, valid, (left, right), self.cfg.glare);
        }
        self.next_in += 1;
        Ok(match self.parts.census.push(left, right) {
            Some(_) => self.after_census(out),
            None => None,
        })
    }

    /// End the frame: each call writes one of the remaining rows to `out` and returns its
    /// number; `None` once every row is out, after which the matcher is ready for a new frame.
    /// An `out` of the wrong length ends the frame without output.
    pub fn finish(&mut self, out: &mut [u16]) -> Option<u32> {
        if out.len() != self.cfg.width {
            self.reset();
            return None;
        }
        loop {
            let row = if self.parts.census.flush().is_some() {
                self.after_census(out)
            } else if self.flush_aggregator() {
                self.after_selection(out, false)
            } else if let Some(median) = self.parts.median.as_mut() {
                if median.flush(out) {
                    Some(self.take_row(out))
                } else {
                    self.reset();
                    return None;
                }
            } else {
                self.reset();
                return None;
            };
            if row.is_some() {
                return row;
            }
        }
    }

    /// Drop the frame in progress; the next row pushed starts a new frame.
    pub fn reset(&mut self) {
        self.parts.census.reset();
        self.parts.aggregator.reset();
        if let Some(m) = self.parts.median.as_mut() {
            m.reset();
        }
        self.next_out = 0;
        self.next_in = 0;
        self.next_centre = 0;
    }

    fn after_census(&mut self, out: &mut [u16]) -> Option<u32> {
        let (ad, min, num) = (
            self.cfg.intensity,
            self.cfg.min_disparity,
            self.cfg.num_disparities,
        );
        let max_cost = ad.max_cost(self.cfg.census.bits()).unwrap_or(u8::MAX);
        let warm = self.centre_is_warm();
        let p = &mut self.parts;
        if runs(&self.cfg) {
            self.after_census_in_runs(max_cost, warm);
            self.next_centre += 1;
            return self.after_selection(out, warm);
        }
        match p.planes.as_mut() {
            Some(planes) => {
                planes.fill(&p.census);
                let left = p.census.centre_row();
                census::match_costs_by_disparity(planes, left, ad, min, num, max_cost, p.costs);
            }
            None => census::match_census_costs(&p.census, ad, min, num, p.costs),
        }
        if let Some(masks) = p.masks.as_ref() {
            let by_disparity = p.planes.is_some();
            masks.invalidate_costs(
                self.next_centre,
                p.costs,
                (min, num),
                max_cost,
                by_disparity,
            );
        }
        self.next_centre += 1;
        let (select, raw) = (&mut p.select, &mut *p.raw);
        let guide = p.census.centre_row();
        let warm = warm && p.aggregator.begin_row();
        if warm {
            p.aggregator.warm_pixels(0, p.costs, guide);
            p.aggregator.end_row(guide);
            return self.after_selection(out, true);
        }
        let row = match &mut p.aggregator {
            Aggregator::Local(a) => {
                select.begin_by_disparity();
                let row = a.push_rows(p.costs, p.sums, |d, sums| select.right_row(d, sums));
                if row {
                    select.row_by_disparity(p.sums, raw);
                }
                row
            }
            // Each pixel's aggregated costs go straight to selection, so SGM's row of sums is
            // never stored.
            Aggregator::Sgm8(a) => {
                select.begin_row();
                a.push_each(p.costs, guide, select_into(select, raw))
            }
            Aggregator::Sgm16(a) => {
                select.begin_row();
                a.push_each(p.costs, guide, select_into(select, raw))
            }
        };
        if row {
            self.after_selection(out, false)
        } else {
            None
        }
    }

    /// The census row's costs computed, invalidated and aggregated [`COST_RUN`] pixels at a
    /// time, each pixel's sums straight to selection (none on a `warm` row).
    fn after_census_in_runs(&mut self, max_cost: u8, warm: bool) {
        let p = &mut self.parts;
        let (ad, min, num) = (
            self.cfg.intensity,
            self.cfg.min_disparity,
            self.cfg.num_disparities,
        );
        let (w, n) = (self.cfg.width, usize::from(num));
        let guide = p.census.centre_row();
        let (select, raw) = (&mut p.select, &mut *p.raw);
        if !warm {
            select.begin_row();
        }
        let mut each = select_into(select, raw);
        if !p.aggregator.begin_row() {
            return;
        }
        for first in (0..w).step_by(COST_RUN) {
            let count = COST_RUN.min(w - first);
            let costs = p.costs.get_mut(..count * n).unwrap_or_default();
            census::match_census_costs_from(&p.census, ad, (min, num), first, costs);
            if let Some(masks) = p.masks.as_ref() {
                masks.invalidate_run(self.next_centre, costs, (min, num), max_cost, first);
            }
            if warm {
                p.aggregator.warm_pixels(first, costs, guide);
            } else {
                p.aggregator.push_pixels(first, costs, guide, &mut each);
            }
        }
        p.aggregator.end_row(guide);
    }

    /// At the end of a frame: the next delayed row of the aggregator, selected into `raw`.
    fn flush_aggregator(&mut self) -> bool {
        let p = &mut self.parts;
        match &mut p.aggregator {
            Aggregator::Local(a) => {
                let select = &mut p.select;
                select.begin_by_disparity();
                let row = a.flush_rows(p.sums, |d, sums| select.right_row(d, sums));
                if row {
                    p.select.row_by_disparity(p.sums, p.raw);
                }
                row
            }
            Aggregator::Sgm8(_) | Aggregator::Sgm16(_) => false,
        }
    }

    /// The selected row (none on a `warm` row: it is all invalid) checked, filtered and out.
    fn after_selection(&mut self, out: &mut [u16], warm: bool) -> Option<u32> {
        let p = &mut self.parts;
        if warm {
            p.raw.fill(INVALID);
        } else {
            p.select.end_row(p.raw);
        }
        match p.median.as_mut() {
            Some(median) => {
                // The row the filter gives now is the one before: a warm row needs no median.
                let ready = if self.next_out < self.warm {
                    median.push_unfiltered(p.raw)
                } else {
                    median.push(p.raw, out)
                };
                ready.then(|| self.take_row(out))
            }
            None => {
                out.copy_from_slice(p.raw);
                Some(self.take_row(out))
            }
        }
    }

    fn take_row(&mut self, out: &mut [u16]) -> u32 {
        let row = self.next_out;
        if row < self.warm {
            out.fill(INVALID);
        } else if let Some(masks) = self.parts.masks.as_ref() {
            masks.apply(row, out);
        }
        self.next_out += 1;
        row
    }
}

/// Costs laid out by pixel, of the pixels from `first` on, set to `max_cost` where the left
/// pixel or the right pixel it lands on is invalid (`0` in the validity rows).
fn by_pixel(
    left: &[u8],
    right: &[u8],
    costs: &mut [u8],
    (min, num): (usize, usize),
    max_cost: u8,
    first: usize,
) {
    let is_invalid = |xr: usize| right.get(xr).is_some_and(|v| *v == 0);
    // Most runs have no invalid pixel at all, nor any right pixel they land on (x - min - num
    // + 1 ..= x - min for each of the run's pixels x): nothing to do.
    let count = costs.len() / num.max(1);
    let lands = (first + 1).saturating_sub(min + num)..(first + count).saturating_sub(min);
    let valid = |v: &[u8]| v.iter().all(|&m| m != 0);
    if left.get(first..first + count).is_some_and(valid)
        && valid(
            right
                .get(lands.start.min(right.len())..lands.end.min(right.len()))
                .unwrap_or_default(),
        )
    {
        return;
    }
    // Invalid right pixels among x - min - num + 1 ..= x - min, kept as x advances; for the
    // first pixel those of the pixels before it.
    let before = first.saturating_sub(min + num)..first.saturating_sub(min);
    let mut invalid = before.filter(|&xr| is_invalid(xr)).count();
    let pixels = costs.chunks_exact_mut(num.max(1));
    for (c, (x, &ok)) in pixels.zip(left.iter().enumerate().skip(first)) {
        if let Some(enter) = x.checked_sub(min) {
            invalid += usize::from(is_invalid(enter));
        }
        if let Some(leave) = x.checked_sub(min + num) {
            invalid -= usize::from(is_invalid(leave));
        }
        if ok == 0 {
            c.fill(max_cost);
        } else if invalid > 0 {
            // Disparity `d` lands on right pixel `x - min - d`: the right row backwards from
            // `x - min`; disparities past either end of the row land nowhere.
            let top = (x + 1).saturating_sub(min);
            let past = top.saturating_sub(right.len());
            let end = top - past;
            let reach = c.len().saturating_sub(past);
            let lands = right
                .get(end.saturating_sub(reach)..end)
                .unwrap_or_default();
            for (cost, &v) in c.iter_mut().skip(past).zip(lands.iter().rev()) {
                if v == 0 {
                    *cost = max_cost;
                }
            }
        }
    }
}

/// The per-pixel hand-over from aggregation to selection: pixel `x`'s disparity into `raw[x]`.
fn select_into<'s, 'a: 's>(
    select: &'s mut Select<'a>,
    raw: &'s mut [u16],
) -> impl FnMut(usize, &[u16]) + use<'s, 'a> {
    move |x, sums| {
        if let Some(d) = raw.get_mut(x) {
            *d = select.pixel(x, sums);
        }
    }
}

/// Validity rows of the inputs still inside the matcher, applied to their disparity rows.
struct Masks<'a> {
    width: usize,
    slots: usize,
    /// `slots` rows of left validity then right validity, `width` bytes each.
    rows: &'a mut [u8],
}

impl<'a> Masks<'a> {
    fn new(width: usize, slots: usize, carver: &mut Carver<'a>) -> Result<Self, ConfigError> {
        Ok(Self {
            width,
            slots,
            rows: carver.take(2 * width * slots)?,
        })
    }

    fn slot(&self, row: u32) -> usize {
        2 * self.width * (row as usize % self.slots)
    }

    /// Remember input `row`'s validity; `None` means all valid.
    fn store(
        &mut self,
        row: u32,
        valid: Option<(&[u8], &[u8])>,
        pixels: (&[u8], &[u8]),
        glare: Option<u8>,
    ) {
        let at = self.slot(row);
        let w = self.width;
        if let Some(dst) = self.rows.get_mut(at..at + 2 * w) {
            let (l, r) = dst.split_at_mut(w);
            match valid {
                Some((left, right)) => {
                    l.copy_from_slice(left);
                    r.copy_from_slice(right);
                }
                None => {
                    l.fill(1);
                    r.fill(1);
                }
            }
            if let Some(g) = glare {
                for (m, &p) in l.iter_mut().zip(pixels.0).chain(r.iter_mut().zip(pixels.1)) {
                    if p >= g {
                        *m = 0;
                    }
                }
            }
        }
    }

    /// Give the matching costs of census row `row` that involve an invalid pixel the cost of an
    /// off-image match, so aggregation carries no information from them: all of an invalid
    /// left pixel's, and those of disparities landing on an invalid right pixel.
    /// `by_disparity` says how the cost row is laid out (see [`crate::aggregate`]).
    fn invalidate_costs(
        &self,
        row: u32,
        costs: &mut [u8],
        (min, num): (u16, u16),
        max_cost: u8,
        by_disparity: bool,
    ) {
        if !by_disparity {
            return self.invalidate_run(row, costs, (min, num), max_cost, 0);
        }
        let w = self.width;
        let Some((left, right)) = self.validity(row) else {
            return;
        };
        let (min, num) = (usize::from(min), usize::from(num));
        for (d, row) in costs.chunks_exact_mut(w.max(1)).take(num).enumerate() {
            for (x, (c, &ok)) in row.iter_mut().zip(left).enumerate() {
                let lands = x.checked_sub(min + d).and_then(|xr| right.get(xr));
                if ok == 0 || lands == Some(&0) {
                    *c = max_cost;
                }
            }
        }
    }

    /// [`invalidate_costs`](Self::invalidate_costs) of the pixels from `first` on whose costs
    /// `costs` holds, laid out by pixel.
    fn invalidate_run(
        &self,
        row: u32,
        costs: &mut [u8],
        (min, num): (u16, u16),
        max_cost: u8,
        first: usize,
    ) {
        if let Some((left, right)) = self.validity(row) {
            let range = (usize::from(min), usize::from(num));
            by_pixel(left, right, costs, range, max_cost, first);
        }
    }

    /// The left and right validity rows of input `row`.
    fn validity(&self, row: u32) -> Option<(&[u8], &[u8])> {
        let (at, w) = (self.slot(row), self.width);
        self.rows.get(at..at + 2 * w).map(|both| both.split_at(w))
    }

    /// Invalidate the disparities of output `row` that start or land on an invalid pixel.
    fn apply(&self, row: u32, out: &mut [u16]) {
        let Some((left, right)) = self.validity(row) else {
            return;
        };
        for (x, (d, &ok)) in out.iter_mut().zip(left).enumerate() {
            if *d == INVALID {
                continue;
            }
            let scale = u32::from(SUBPIXEL_SCALE);
            let shift = ((u32::from(*d) + scale / 2) / scale) as usize;
            let lands = x.checked_sub(shift).and_then(|xr| right.get(xr)).copied();
            if ok == 0 || !matches!(lands, Some(v) if v != 0) {
                *d = INVALID;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `by_pixel` against its definition, disparity by disparity, on random validity rows.
    #[test]
    fn by_pixel_marks_each_disparity_that_lands_on_an_invalid_pixel() {
        let mut next = crate::selftest::xorshift(3);
        for _ in 0..3000 {
            let width = 1 + next() as usize % 40;
            let (min, num) = (next() as usize % 6, 1 + next() as usize % 20);
            let first = next() as usize % width;
            let mut left = [0u8; 40];
            let mut right = [0u8; 40];
            for v in left.iter_mut().chain(right.iter_mut()) {
                *v = u8::from(!next().is_multiple_of(5));
            }
            let (left, right) = (&left[..width], &right[..width]);
            let mut costs = [0u8; 40 * 20];
            let costs = &mut costs[..(width - first) * num];
            costs.iter_mut().for_each(|c| *c = next() as u8 % 100);
            let mut want = [0u8; 40 * 20];
            let want = &mut want[..costs.len()];
            want.copy_from_slice(costs);
            for (i, c) in want.chunks_exact_mut(num).enumerate() {
                let x = first + i;
                for (d, cost) in c.iter_mut().enumerate() {
                    let lands = x.checked_sub(min + d).and_then(|xr| right.get(xr));
                    if left[x] == 0 || lands == Some(&0) {
                        *cost = 200;
                    }
                }
            }
            super::by_pixel(left, right, costs, (min, num), 200, first);
            assert_eq!(
                costs, want,
                "width {width} min {min} num {num} first {first}"
            );
        }
    }

    /// Invalidation by disparity is invalidation by pixel, transposed.
    #[test]
    fn invalidation_is_the_same_in_both_layouts() {
        let (w, min, num) = (23usize, 2u16, 7u16);
        let n = usize::from(num);
        let mut storage = [0u64; 64];
        let mut carver = Carver::new(&mut storage);
        let mut masks = Masks::new(w, 1, &mut carver).unwrap_or_else(|e| panic!("{e}"));
        let left: [u8; 23] = core::array::from_fn(|x| u8::from(x % 5 != 3));
        let right: [u8; 23] = core::array::from_fn(|x| u8::from(x % 7 != 1));
        masks.store(0, Some((&left, &right)), (&[0; 23], &[0; 23]), None);
        let mut seed = 7u32;
        let mut by_pixel = [0u8; 23 * 7];
        for c in by_pixel.iter_mut() {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            *c = (seed >> 27) as u8;
        }
        let mut by_disparity = [0u8; 23 * 7];
        for (i, c) in by_disparity.iter_mut().enumerate() {
            *c = by_pixel[(i % w) * n + i / w];
        }
        masks.invalidate_costs(0, &mut by_pixel, (min, num), 99, false);
        masks.invalidate_costs(0, &mut by_disparity, (min, num), 99, true);
        assert!(by_pixel.contains(&99));
        for (i, &c) in by_disparity.iter().enumerate() {
            assert_eq!(c, by_pixel[(i % w) * n + i / w], "x {} d {}", i % w, i / w);
        }
    }
}
