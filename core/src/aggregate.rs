//! Cost aggregation: a local box sum, or semi-global matching over the four causal paths and,
//! by default, the path from the right.
//!
//! Both stages take one row of matching costs (`width * num` bytes) and produce one row of
//! aggregated costs (`u16`, same layout). SGM's rows are laid out by pixel (`x * num + d`,
//! disparity fastest), since its paths run along the disparities of one pixel; the local box's
//! by disparity (`d * width + x`), since its sums and the selection after them run along pixels.
//!
//! SGM runs the paths that reach a pixel from the left, up-left, up and up-right, so one raster
//! pass suffices and only the previous row of path costs is kept. The path from the right needs
//! only the row in hand: it is swept backwards over each cost row before the forward pass, into
//! one row of path costs. With the Hamming cost `C <= Cmax`
//! every path cost stays in `0..=Cmax + P2` (the path minimum of a pixel is at most `Cmax`), so the
//! stage stores path costs in `u8` whenever `Cmax + P2 <= 255`, the way FPGA designs do, and in
//! `u16` otherwise. Both are exact; the choice changes memory, never the result.

use crate::error::ConfigError;
use crate::storage::Carver;
use crate::LANES;

/// Aggregation mode and its parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Aggregation {
    /// Sum of the costs over a `width` x `height` box (running row and column sums).
    Local {
        /// Box width in pixels (odd).
        width: u8,
        /// Box height in rows (odd).
        height: u8,
    },
    /// Semi-global matching over the 4 causal paths (and the path from the right).
    Sgm {
        /// Penalty for a disparity change of one.
        p1: u16,
        /// Penalty for a larger disparity change.
        p2: u16,
        /// Intensity-adaptive P2: across an intensity step `g` the large penalty becomes
        /// `max(p1 + 1, p2 * gamma / (gamma + g))`, so disparity may jump where the image has an
        /// edge. 0 keeps `p2` constant.
        gamma: u8,
        /// Add a fifth path, from the right: a backward sweep over each cost row before the
        /// forward one. It needs only the row in hand, so it is still one raster pass, and it
        /// costs a row of path costs (`width * num`). Without it every path but `up` runs
        /// rightwards or straight down, and the left path's lag biases the disparity of a
        /// surface slanted across the row (a bead's face) by a fraction of a pixel.
        from_right: bool,
    },
}

impl Aggregation {
    /// Rows of delay the stage adds between its input and output.
    pub const fn latency_rows(&self) -> usize {
        match self {
            Aggregation::Local { height, .. } => *height as usize / 2,
            Aggregation::Sgm { .. } => 0,
        }
    }

    pub(crate) fn validate(&self, max_cost: u32, width: usize) -> Result<(), ConfigError> {
        match *self {
            Aggregation::Local {
                width: bw,
                height: bh,
            } => {
                if bw.is_multiple_of(2) || bh.is_multiple_of(2) {
                    return Err(ConfigError::EvenWindow {
                        width: bw,
                        height: bh,
                    });
                }
                if usize::from(bw) > width {
                    return Err(ConfigError::WindowWiderThanImage { window: bw, width });
                }
                let max_sum = u32::from(bw) * u32::from(bh) * max_cost;
                if max_sum > u32::from(u16::MAX) {
                    return Err(ConfigError::BoxTooLarge { max_sum });
                }
            }
            Aggregation::Sgm {
                p1, p2, from_right, ..
            } => {
                if p1 == 0 || p1 >= p2 {
                    return Err(ConfigError::PenaltyOrder { p1, p2 });
                }
                // The u16 sum of the paths must not overflow.
                let paths = if from_right { 5 } else { 4 };
                let max = (u32::from(u16::MAX) / paths).saturating_sub(max_cost) as u16;
                if p2 > max {
                    return Err(ConfigError::PenaltyTooLarge { p2, max });
                }
            }
        }
        Ok(())
    }
}

/// The aggregation stage chosen by the configuration.
pub enum Aggregator<'a> {
    /// Box sum.
    Local(Local<'a>),
    /// SGM with 8-bit path costs.
    Sgm8(Sgm<'a, u8>),
    /// SGM with 16-bit path costs.
    Sgm16(Sgm<'a, u16>),
}

impl<'a> Aggregator<'a> {
    /// Build the stage chosen by `mode` for costs up to `max_cost`, taking buffers from `carver`.
    pub fn new(
        mode: Aggregation,
        max_cost: u8,
        width: usize,
        num: usize,
        carver: &mut Carver<'a>,
    ) -> Result<Self, ConfigError> {
        Ok(match mode {
            Aggregation::Local {
                width: bw,
                height: bh,
            } => Aggregator::Local(Local::new(bw, bh, width, num, carver)?),
            Aggregation::Sgm {
                p1,
                p2,
                gamma,
                from_right,
            } if u32::from(max_cost) + u32::from(p2) <= 255 => {
                let (p1, p2) = (p1 as u8, p2 as u8);
                Aggregator::Sgm8(Sgm::new((p1, p2, gamma), from_right, width, num, carver)?)
            }
            Aggregation::Sgm {
                p1,
                p2,
                gamma,
                from_right,
            } => Aggregator::Sgm16(Sgm::new((p1, p2, gamma), from_right, width, num, carver)?),
        })
    }

    /// Aggregate one cost row; `guide` is the left image row the costs belong to (SGM's
    /// adaptive penalty reads it). Returns `true` when `out` holds a new aggregated row.
    /// Rows are by pixel for SGM and by disparity for the local box (see the module docs).
    pub fn push(&mut self, costs: &[u8], guide: &[u8], out: &mut [u16]) -> bool {
        match self {
            Aggregator::Local(a) => a.push(costs, out),
            Aggregator::Sgm8(a) => a.push(costs, guide, out),
            Aggregator::Sgm16(a) => a.push(costs, guide, out),
        }
    }

    /// At the end of a frame, produce the next delayed row; `false` when none is left.
    pub fn flush(&mut self, out: &mut [u16]) -> bool {
        match self {
            Aggregator::Local(a) => a.flush(out),
            Aggregator::Sgm8(_) | Aggregator::Sgm16(_) => false,
        }
    }

    /// Forget the frame in progress.
    pub fn reset(&mut self) {
        match self {
            Aggregator::Local(a) => a.reset(),
            Aggregator::Sgm8(a) => a.reset(),
            Aggregator::Sgm16(a) => a.reset(),
        }
    }

    /// Start a row fed in runs of pixels ([`Sgm::begin_row`]); `false` for the local box,
    /// which takes whole rows only.
    pub fn begin_row(&mut self) -> bool {
        match self {
            Aggregator::Local(_) => return false,
            Aggregator::Sgm8(a) => a.begin_row(),
            Aggregator::Sgm16(a) => a.begin_row(),
        }
        true
    }

    /// The next run of a row's pixels ([`Sgm::push_pixels`]); nothing for the local box.
    // Not inlined into the matcher (nor the warm form): a run is 32 pixels, and the firmware's
    // profile finds the paths' share by the function's name.
    #[inline(never)]
    pub fn push_pixels(
        &mut self,
        first: usize,
        costs: &[u8],
        guide: &[u8],
        each: &mut impl FnMut(usize, &[u16]),
    ) {
        match self {
            Aggregator::Local(_) => {}
            Aggregator::Sgm8(a) => a.push_pixels(first, costs, guide, each),
            Aggregator::Sgm16(a) => a.push_pixels(first, costs, guide, each),
        }
    }

    /// The next run of a warm row's pixels ([`Sgm::warm_pixels`]); nothing for the local box.
    #[inline(never)]
    pub fn warm_pixels(&mut self, first: usize, costs: &[u8], guide: &[u8]) {
        match self {
            Aggregator::Local(_) => {}
            Aggregator::Sgm8(a) => a.warm_pixels(first, costs, guide),
            Aggregator::Sgm16(a) => a.warm_pixels(first, costs, guide),
        }
    }

    /// End a row fed in runs ([`Sgm::end_row`]); nothing for the local box.
    pub fn end_row(&mut self, guide: &[u8]) {
        match self {
            Aggregator::Local(_) => {}
            Aggregator::Sgm8(a) => a.end_row(guide),
            Aggregator::Sgm16(a) => a.end_row(guide),
        }
    }
}

/// An unsigned path-cost integer.
pub trait PathCost: bytemuck::Pod + Ord + Default {
    /// Largest value, the sentinel beyond the disparity range.
    const MAX: Self;
    /// From a matching cost.
    fn from_cost(c: u8) -> Self;
    /// Narrowed from a value known to fit.
    fn narrow(v: u32) -> Self;
    /// Saturating addition.
    fn sat_add(self, other: Self) -> Self;
    /// Subtraction that cannot underflow here (the recurrence keeps `self >= other`).
    fn sub(self, other: Self) -> Self;
    /// Widened for the path sum.
    fn wide(self) -> u16;
    /// The four paths' update of one pixel (`step_blocks`; without `sum` a warm row's three
    /// from the row above) in the target's SIMD lanes (the core's `lanes` module), where it
    /// has a form for this cost type; `None` takes the scalar form. Either gives the same bits.
    #[inline(always)]
    fn step_lanes(
        _costs: &[u8],
        _prev: [&[Self]; 4],
        _prev_min: [Self; 4],
        _penalties: (Self, [Self; 4]),
        _out: &mut [&mut [Self]; 4],
        _sum: Option<&mut [u16]>,
    ) -> Option<[Self; 4]> {
        None
    }
}

impl PathCost for u8 {
    const MAX: Self = u8::MAX;
    #[inline(always)]
    fn from_cost(c: u8) -> Self {
        c
    }
    #[inline(always)]
    fn narrow(v: u32) -> Self {
        v.min(u32::from(u8::MAX)) as u8
    }
    #[inline(always)]
    fn sat_add(self, other: Self) -> Self {
        self.saturating_add(other)
    }
    #[inline(always)]
    fn sub(self, other: Self) -> Self {
        self.wrapping_sub(other)
    }
    #[inline(always)]
    fn wide(self) -> u16 {
        u16::from(self)
    }
    #[inline(always)]
    fn step_lanes(
        costs: &[u8],
        prev: [&[u8]; 4],
        prev_min: [u8; 4],
        penalties: (u8, [u8; 4]),
        out: &mut [&mut [u8]; 4],
        sum: Option<&mut [u16]>,
    ) -> Option<[u8; 4]> {
        crate::lanes::step_u8(costs, prev, prev_min, penalties, out, sum)
    }
}

impl PathCost for u16 {
    const MAX: Self = u16::MAX;
    #[inline(always)]
    fn from_cost(c: u8) -> Self {
        u16::from(c)
    }
    #[inline(always)]
    fn narrow(v: u32) -> Self {
        v.min(u32::from(u16::MAX)) as u16
    }
    #[inline(always)]
    fn sat_add(self, other: Self) -> Self {
        self.saturating_add(other)
    }
    #[inline(always)]
    fn sub(self, other: Self) -> Self {
        self.wrapping_sub(other)
    }
    #[inline(always)]
    fn wide(self) -> u16 {
        self
    }
}

/// Paths kept across rows: up-left, up, up-right.
const ROW_PATHS: usize = 3;

/// Semi-global matching over the left, up-left, up and up-right paths in one raster pass.
///
/// Memory: the three row-crossing paths each in a ring of `num + 2`-entry runs (one `MAX`
/// sentinel at each end of the disparity range, so the `d - 1` and `d + 1` neighbours need no
/// branch), with each run's path minimum. A row is written over the previous one, left to
/// right, without copies: each path writes pixel `x` where the previous row's pixel that no
/// later pixel reads lies, so its ring turns by that many runs a row. The up-right path reads
/// the previous row's `x + 1` and writes `x` in place (`width + 1` runs, the last the right
/// border); the up path reads `x` and writes over `x - 1` (`width + 1` runs, one free); the
/// up-left path reads `x - 1` and writes over `x - 2` (`width + 3` runs: the left border and
/// two free). Border runs stay zero, which starts a path with the plain matching cost. The left
/// path keeps only the previous pixel.
/// With [`from_right`](Aggregation::Sgm::from_right), the right path's costs of the whole row
/// (`width * num`) and two runs of `num + 2` for its sweep.
pub struct Sgm<'a, T> {
    p1: T,
    /// The large penalty for each intensity step 0..=255 along a path.
    p2_table: &'a mut [T],
    /// The guide row of the previous image row.
    guide: &'a mut [u8],
    num: usize,
    width: usize,
    /// The up-left, up and up-right rings, one after the other.
    rows: &'a mut [T],
    /// Each ring run's path minimum, the rings one after the other.
    mins: &'a mut [T],
    /// Where the row being written starts in the up-left and up rings (runs).
    base: [usize; 2],
    left: &'a mut [T],
    /// The left path's minimum carried from one run of pixels to the next.
    left_min: T,
    /// The four path costs summed for the pixel in hand.
    sum: &'a mut [u16],
    /// The right path's costs of the row (empty without it), and its sweep's two runs.
    right: &'a mut [T],
    right_runs: &'a mut [T],
}

/// Runs in the up-left, up and up-right rings of a `width`-pixel row.
const fn ring_runs(width: usize) -> [usize; ROW_PATHS] {
    [width + 3, width + 1, width + 1]
}

/// `i` (below `2 m`) wrapped into a ring of `m`.
#[inline(always)]
fn wrap(i: usize, m: usize) -> usize {
    if i >= m {
        i - m
    } else {
        i
    }
}

/// [`two_runs`] for the usual pair, `write` the run just before `read`: one slice split in two.
#[inline(always)]
fn run_pair<T>(ring: &mut [T], read: usize, write: usize, run: usize) -> (&[T], &mut [T]) {
    if write + 1 != read || (read + 1) * run > ring.len() {
        return two_runs(ring, read, write, run);
    }
    let (w, r) = ring
        .get_mut(write * run..(read + 1) * run)
        .and_then(|pair| pair.split_at_mut_checked(run))
        .unwrap_or_default();
    (r, w)
}

/// Run `read` of `ring` to read and run `write` to write (different runs), `run` long.
#[inline(always)]
fn two_runs<T>(ring: &mut [T], read: usize, write: usize, run: usize) -> (&[T], &mut [T]) {
    if read < write {
        let (a, b) = ring.split_at_mut((write * run).min(ring.len()));
        let r = a.get(read * run..(read + 1) * run).unwrap_or_default();
        (r, b.get_mut(..run).unwrap_or_default())
    } else {
        let (a, b) = ring.split_at_mut((read * run).min(ring.len()));
        let w = a.get_mut(write * run..(write + 1) * run);
        (b.get(..run).unwrap_or_default(), w.unwrap_or_default())
    }
}

impl<'a, T: PathCost> Sgm<'a, T> {
    fn new(
        (p1, p2, gamma): (T, T, u8),
        from_right: bool,
        width: usize,
        num: usize,
        carver: &mut Carver<'a>,
    ) -> Result<Self, ConfigError> {
        let runs: usize = ring_runs(width).iter().sum();
        let right = usize::from(from_right);
        let mut sgm = Self {
            p1,
            p2_table: carver.take(256)?,
            guide: carver.take(width)?,
            num,
            width,
            rows: carver.take(runs * (num + 2))?,
            mins: carver.take(runs)?,
            base: [0; 2],
            left: carver.take(2 * (num + 2))?,
            left_min: T::default(),
            sum: carver.take(num)?,
            right: carver.take(right * width * num)?,
            right_runs: carver.take(right * 2 * (num + 2))?,
        };
        for (step, p) in sgm.p2_table.iter_mut().enumerate() {
            *p = p2_across(p1, p2, gamma, step as u8);
        }
        sgm.reset();
        Ok(sgm)
    }

    /// Forget the frame in progress: every path starts again at the top and left borders.
    pub fn reset(&mut self) {
        let run = self.num + 2;
        for path in self
            .rows
            .chunks_exact_mut(run)
            .chain(self.left.chunks_exact_mut(run))
        {
            path.fill(T::default());
            if let Some(first) = path.first_mut() {
                *first = T::MAX;
            }
            if let Some(last) = path.last_mut() {
                *last = T::MAX;
            }
        }
        self.mins.fill(T::default());
        self.base = [0; 2];
    }

    /// Aggregate one cost row into `out` (sum of the four path costs); always produces a row.
    /// `guide` is the left image row of the costs.
    pub fn push(&mut self, costs: &[u8], guide: &[u8], out: &mut [u16]) -> bool {
        let mut rows = out.chunks_exact_mut(self.num);
        self.push_each(costs, guide, |_, s| {
            if let Some(row) = rows.next() {
                row.copy_from_slice(s);
            }
        })
    }

    /// [`push`](Self::push), handing each pixel's `num` sums to `each(x, sums)` in pixel order
    /// instead of storing the row.
    pub fn push_each(
        &mut self,
        costs: &[u8],
        guide: &[u8],
        mut each: impl FnMut(usize, &[u16]),
    ) -> bool {
        self.begin_row();
        {
            let across = penalty(&*self.p2_table);
            sweep_from_right(costs, guide, self.p1, &across, self.right, self.right_runs);
        }
        self.push_pixels(0, costs, guide, &mut each);
        self.end_row(guide);
        true
    }

    /// Start a row fed in runs of pixels ([`push_pixels`](Self::push_pixels), then
    /// [`end_row`](Self::end_row)), for a matcher that computes its costs a run at a time. Not
    /// with the path from the right, which needs the whole row's costs first.
    ///
    /// ```
    /// use weldstereo_core::aggregate::{Aggregation, Aggregator};
    /// use weldstereo_core::storage::Carver;
    /// let (w, n) = (9usize, 16usize);
    /// let costs: Vec<u8> = (0..w * n).map(|i| (i * 7 % 23) as u8).collect();
    /// let guide: Vec<u8> = (0..w).map(|x| (x * 40) as u8).collect();
    /// let mode = Aggregation::Sgm { p1: 3, p2: 20, gamma: 0, from_right: false };
    /// let (mut a, mut b) = ([0u64; 512], [0u64; 512]);
    /// let (mut ca, mut cb) = (Carver::new(&mut a), Carver::new(&mut b));
    /// let (Aggregator::Sgm8(mut one), Aggregator::Sgm8(mut runs)) = (
    ///     Aggregator::new(mode, 24, w, n, &mut ca).unwrap(),
    ///     Aggregator::new(mode, 24, w, n, &mut cb).unwrap(),
    /// ) else { unreachable!() };
    /// for _ in 0..3 {
    ///     let (mut x, mut y) = (Vec::new(), Vec::new());
    ///     one.push_each(&costs, &guide, |_, s| x.extend_from_slice(s));
    ///     runs.begin_row();
    ///     for first in (0..w).step_by(4) {
    ///         let end = (first + 4).min(w);
    ///         runs.push_pixels(first, &costs[first * n..end * n], &guide, &mut |_, s| y.extend_from_slice(s));
    ///     }
    ///     runs.end_row(&guide);
    ///     assert_eq!(x, y);
    /// }
    /// ```
    pub fn begin_row(&mut self) {
        let run = self.num + 2;
        // The rings turn: the up-left ring by two runs, the up ring by one.
        let [m0, m1, _] = ring_runs(self.width);
        self.base = [
            wrap(self.base[0] + m0 - 2, m0),
            wrap(self.base[1] + m1 - 1, m1),
        ];
        // The new row's left border in the up-left ring (the previous row's data do not use
        // that run), for the first pixel's up-left neighbour.
        let border = self.base[0];
        if let Some(b) = self.rows.get_mut(border * run..(border + 1) * run) {
            b.fill(T::default());
            reset_sentinels(b);
        }
        if let Some(m) = self.mins.get_mut(border) {
            *m = T::default();
        }
        // The left path restarts at x = 0 of every row.
        let left = self.left.get_mut(..run).unwrap_or_default();
        left.fill(T::default());
        reset_sentinels(left);
        self.left_min = T::default();
    }

    /// The pixels from `first` on whose costs `costs` holds (`num` each), in order after those
    /// before them in the row; `guide` is the whole row's left image row.
    pub fn push_pixels(
        &mut self,
        first: usize,
        costs: &[u8],
        guide: &[u8],
        each: &mut impl FnMut(usize, &[u16]),
    ) {
        self.pixels(first, costs, guide, Some(each));
    }

    /// [`push_pixels`](Self::push_pixels) on a warm row, one above the rows whose disparities
    /// are wanted: only the paths from the row above run (the next row's paths read them), and
    /// no pixel's sums are formed. The rows after it get the same path costs as after
    /// `push_pixels`.
    ///
    /// ```
    /// use weldstereo_core::aggregate::{Aggregation, Aggregator};
    /// use weldstereo_core::storage::Carver;
    /// let (w, n) = (9usize, 16usize);
    /// let costs: Vec<u8> = (0..w * n).map(|i| (i * 7 % 23) as u8).collect();
    /// let guide: Vec<u8> = (0..w).map(|x| (x * 40) as u8).collect();
    /// let mode = Aggregation::Sgm { p1: 3, p2: 20, gamma: 0, from_right: false };
    /// let (mut a, mut b) = ([0u64; 512], [0u64; 512]);
    /// let (mut ca, mut cb) = (Carver::new(&mut a), Carver::new(&mut b));
    /// let (Aggregator::Sgm8(mut all), Aggregator::Sgm8(mut warm)) = (
    ///     Aggregator::new(mode, 24, w, n, &mut ca).unwrap(),
    ///     Aggregator::new(mode, 24, w, n, &mut cb).unwrap(),
    /// ) else { unreachable!() };
    /// let (mut x, mut y) = (Vec::new(), Vec::new());
    /// for row in 0..3 {
    ///     all.begin_row();
    ///     all.push_pixels(0, &costs, &guide, &mut |_, s| x.extend_from_slice(s));
    ///     all.end_row(&guide);
    ///     warm.begin_row();
    ///     if row < 2 {
    ///         warm.warm_pixels(0, &costs, &guide);
    ///     } else {
    ///         warm.push_pixels(0, &costs, &guide, &mut |_, s| y.extend_from_slice(s));
    ///     }
    ///     warm.end_row(&guide);
    /// }
    /// assert_eq!(&x[2 * w * n..], &y[..]);
    /// ```
    pub fn warm_pixels(&mut self, first: usize, costs: &[u8], guide: &[u8]) {
        self.pixels(first, costs, guide, None::<&mut fn(usize, &[u16])>);
    }

    /// [`push_pixels`](Self::push_pixels), or without `each` [`warm_pixels`](Self::warm_pixels)
    /// (inlined into each, so that neither tests `each` per pixel).
    #[inline(always)]
    fn pixels(
        &mut self,
        first: usize,
        costs: &[u8],
        guide: &[u8],
        mut each: Option<&mut impl FnMut(usize, &[u16])>,
    ) {
        let (num, run) = (self.num, self.num + 2);
        let [m0, m1, _] = ring_runs(self.width);
        let (ring0, rest) = self.rows.split_at_mut((m0 * run).min(self.rows.len()));
        let (ring1, ring2) = rest.split_at_mut((m1 * run).min(rest.len()));
        let (mins0, rest) = self.mins.split_at_mut(m0.min(self.mins.len()));
        let (mins1, mins2) = rest.split_at_mut(m1.min(rest.len()));
        // Pixel x of the row being written is at `base + x + 1` of the up-left ring and at
        // `base + x` of the up ring; the previous row's two and one runs further on.
        let [b0, b1] = self.base;
        // The left path's two runs swap roles at every pixel: the first pixel's parity says
        // which is which.
        let (left_a, left_b) = self.left.split_at_mut(run.min(self.left.len()));
        let (mut left_prev, mut left_cur) = if first.is_multiple_of(2) {
            (left_a, left_b)
        } else {
            (left_b, left_a)
        };
        let mut left_min = self.left_min;
        let pixel = |row: &[u8], x: usize| row.get(x).copied().unwrap_or(0);
        let (p1, above) = (self.p1, &*self.guide);
        let table: Option<&[T; 256]> = self.p2_table.get(..256).and_then(|t| t.try_into().ok());
        let across = |a: u8, b: u8| table.map_or(T::MAX, |t| t[usize::from(a.abs_diff(b))]);
        let mut right = self.right.chunks_exact(num.max(1)).skip(first);
        let s = &mut *self.sum;
        // The guide pixels the penalties compare, carried along the row: this row's x - 1,
        // the row above's x - 1 and x.
        let (mut left_g, mut above_l, mut above_g) = (
            pixel(guide, first.wrapping_sub(1)),
            pixel(above, first.wrapping_sub(1)),
            pixel(above, first),
        );
        // Each path reads the previous row's run at `read[k]` (x - 1, x and x + 1) and writes
        // pixel x over the run before it, which no later pixel reads.
        let mut read = [
            wrap(b0 + 2 + first, m0),
            wrap(b1 + 1 + first, m1),
            first + 1,
        ];
        for (i, c) in costs.chunks_exact(num.max(1)).enumerate() {
            let x = first + i;
            let (g, above_r) = (pixel(guide, x), pixel(above, x + 1));
            let p2 = [
                across(g, left_g),
                across(g, above_l),
                across(g, above_g),
                across(g, above_r),
            ];
            (left_g, above_l, above_g) = (g, above_g, above_r);
            let write = [
                read[0].checked_sub(1).unwrap_or(m0 - 1),
                read[1].checked_sub(1).unwrap_or(m1 - 1),
                read[2] - 1,
            ];
            let (ul, o_ul) = run_pair(ring0, read[0], write[0], run);
            let (up, o_up) = run_pair(ring1, read[1], write[1], run);
            let (ur, o_ur) = run_pair(ring2, read[2], write[2], run);
            let mins_prev = [
                left_min,
                at_or_default(mins0, read[0]),
                at_or_default(mins1, read[1]),
                at_or_default(mins2, read[2]),
            ];
            read = [wrap(read[0] + 1, m0), wrap(read[1] + 1, m1), read[2] + 1];
            let kernel = if crate::BLOCKS && num.is_multiple_of(LANES) {
                step_blocks
            } else {
                step
            };
            let m = kernel(
                c,
                [left_prev, ul, up, ur],
                mins_prev,
                (p1, p2),
                [left_cur, o_ul, o_up, o_ur],
                each.is_some().then_some(&mut *s),
            );
            left_min = m[0];
            put(mins0, write[0], m[1]);
            put(mins1, write[1], m[2]);
            put(mins2, write[2], m[3]);
            let Some(each) = each.as_deref_mut() else {
                continue;
            };
            if let Some(r) = right.next() {
                for (s, r) in s.iter_mut().zip(r) {
                    *s += r.wide();
                }
            }
            each(x, s);
            core::mem::swap(&mut left_prev, &mut left_cur);
        }
        self.left_min = left_min;
    }

    /// End a row fed in runs: its guide row is the next row's row above.
    pub fn end_row(&mut self, guide: &[u8]) {
        for (a, &g) in self.guide.iter_mut().zip(guide) {
            *a = g;
        }
    }
}

/// The path from the right over one cost row, swept backwards into `out` (`width * num`, empty
/// when the path is off); `runs` holds the sweep's previous and current pixel (`num + 2` each,
/// sentinels at both ends). `across(a, b)` is the large penalty between two guide pixels.
fn sweep_from_right<T: PathCost>(
    costs: &[u8],
    guide: &[u8],
    p1: T,
    across: &impl Fn(u8, u8) -> T,
    out: &mut [T],
    runs: &mut [T],
) {
    let run = runs.len() / 2;
    let num = run.saturating_sub(2);
    if out.is_empty() || num == 0 {
        return;
    }
    let (mut prev, mut cur) = runs.split_at_mut(run);
    prev.fill(T::default());
    reset_sentinels(prev);
    reset_sentinels(cur);
    let mut base = T::default();
    let pixel = |x: usize| guide.get(x).copied().unwrap_or(0);
    let rows = costs.chunks_exact(num).zip(out.chunks_exact_mut(num));
    for (x, (c, o)) in rows.enumerate().rev() {
        let jump = base.sat_add(across(pixel(x), pixel(x + 1)));
        let (Some(pm), Some(p0), Some(pp), Some(dst)) = (
            prev.get(..num),
            prev.get(1..num + 1),
            prev.get(2..num + 2),
            cur.get_mut(1..num + 1),
        ) else {
            return;
        };
        let mut m = T::MAX;
        for ((((d, &c), &a), &b), &e) in dst.iter_mut().zip(c).zip(pm).zip(p0).zip(pp) {
            let v = recurrence(c, (a, b, e), base, jump, p1);
            *d = v;
            m = m.min(v);
        }
        o.copy_from_slice(dst);
        base = m;
        core::mem::swap(&mut prev, &mut cur);
    }
}

/// The large penalty between two guide pixels, from the table of it by intensity step.
fn penalty<T: PathCost>(table: &[T]) -> impl Fn(u8, u8) -> T + '_ {
    |a, b| {
        table
            .get(usize::from(a.abs_diff(b)))
            .copied()
            .unwrap_or(T::MAX)
    }
}

/// The large penalty across an intensity step of `step`.
#[inline(always)]
fn p2_across<T: PathCost>(p1: T, p2: T, gamma: u8, step: u8) -> T {
    if gamma == 0 {
        return p2;
    }
    let g = u32::from(gamma);
    let p = u32::from(p2.wide()) * g / (g + u32::from(step));
    T::narrow(p.max(u32::from(p1.wide()) + 1))
}

fn reset_sentinels<T: PathCost>(path: &mut [T]) {
    if let Some(first) = path.first_mut() {
        *first = T::MAX;
    }
    if let Some(last) = path.last_mut() {
        *last = T::MAX;
    }
}

/// `v[i] = x` where `i` is in `v`.
#[inline(always)]
fn put<T>(v: &mut [T], i: usize, x: T) {
    if let Some(slot) = v.get_mut(i) {
        *slot = x;
    }
}

#[inline(always)]
fn at_or_default<T: PathCost>(v: &[T], i: usize) -> T {
    v.get(i).copied().unwrap_or_default()
}

/// The SGM recurrence for one path, pixel and disparity: the matching cost `c` plus the cheapest
/// way to arrive from the previous pixel of the path (same disparity, one step at `+ p1`, or any
/// jump at `jump = base + p2`), minus that pixel's minimum `base`. Exact in `T` when
/// `Cmax + P2` fits (see the module docs).
#[inline(always)]
fn recurrence<T: PathCost>(c: u8, (below, at, above): (T, T, T), base: T, jump: T, p1: T) -> T {
    let best = at.min(jump).min(below.sat_add(p1)).min(above.sat_add(p1));
    T::from_cost(c).sat_add(best.sub(base))
}

/// [`step`] when `num` is a multiple of [`LANES`]: all four paths per block, in the target's
/// SIMD lanes where it has them ([`PathCost::step_lanes`]), else [`step_blocks_scalar`].
#[inline(never)]
fn step_blocks<T: PathCost>(
    costs: &[u8],
    prev: [&[T]; 4],
    prev_min: [T; 4],
    (p1, p2): (T, [T; 4]),
    mut out: [&mut [T]; 4],
    mut sum: Option<&mut [u16]>,
) -> [T; 4] {
    match T::step_lanes(
        costs,
        prev,
        prev_min,
        (p1, p2),
        &mut out,
        sum.as_deref_mut(),
    ) {
        Some(m) => m,
        None => step_blocks_scalar(costs, prev, prev_min, (p1, p2), out, sum),
    }
}

/// [`step_blocks`]' scalar reference: the costs loaded and the sums stored once per block of
/// [`LANES`] disparities, which compilers vectorise where they can.
#[inline(never)]
fn step_blocks_scalar<T: PathCost>(
    costs: &[u8],
    prev: [&[T]; 4],
    prev_min: [T; 4],
    (p1, p2): (T, [T; 4]),
    out: [&mut [T]; 4],
    mut sum: Option<&mut [u16]>,
) -> [T; 4] {
    let n = costs.len();
    // Exact-length views: every block index below is provably in bounds.
    let shifted = |p: &[T], by: usize| p.get(by..by + n).map(|v| v.len());
    if prev.iter().any(|p| shifted(p, 2).is_none()) || sum.as_ref().is_some_and(|s| s.len() < n) {
        return prev_min;
    }
    // A warm row (no sum) runs only the paths from the row above.
    let first = usize::from(sum.is_none());
    let [o0, o1, o2, o3] = out;
    let (Some(o0), Some(o1), Some(o2), Some(o3)) = (
        o0.get_mut(1..n + 1),
        o1.get_mut(1..n + 1),
        o2.get_mut(1..n + 1),
        o3.get_mut(1..n + 1),
    ) else {
        return prev_min;
    };
    let paths = prev.map(|p| Path::new(p, n));
    let jump = [0, 1, 2, 3].map(|k| prev_min[k].sat_add(p2[k]));
    let mut m = [[T::MAX; LANES]; 4];
    for j in 0..n / LANES {
        let Some(c) = block(costs, j) else { break };
        // A warm row's left path is not run (its runs are not written, its minimum is kept).
        let v0 = if first == 0 {
            paths[0].relax(c, j, prev_min[0], jump[0], p1)
        } else {
            [T::MAX; LANES]
        };
        let v1 = paths[1].relax(c, j, prev_min[1], jump[1], p1);
        let v2 = paths[2].relax(c, j, prev_min[2], jump[2], p1);
        let v3 = paths[3].relax(c, j, prev_min[3], jump[3], p1);
        if let Some(s) = sum.as_deref_mut().and_then(|s| block_mut(s, j)) {
            for i in 0..LANES {
                s[i] = v0[i].wide() + v1[i].wide() + v2[i].wide() + v3[i].wide();
            }
        }
        for i in 0..LANES {
            m[0][i] = m[0][i].min(v0[i]);
            m[1][i] = m[1][i].min(v1[i]);
            m[2][i] = m[2][i].min(v2[i]);
            m[3][i] = m[3][i].min(v3[i]);
        }
        for (o, v) in [
            (&mut *o0, v0),
            (&mut *o1, v1),
            (&mut *o2, v2),
            (&mut *o3, v3),
        ]
        .into_iter()
        .skip(first)
        {
            if let Some(dst) = block_mut(o, j) {
                *dst = v;
            }
        }
    }
    core::array::from_fn(|k| match m.get(k) {
        Some(m) if k >= first => m.iter().copied().fold(T::MAX, T::min),
        _ => prev_min[k],
    })
}

/// The previous path costs of one path seen three ways: at `d - 1`, `d` and `d + 1`.
struct Path<'p, T> {
    below: &'p [T],
    at: &'p [T],
    above: &'p [T],
}

impl<'p, T: PathCost> Path<'p, T> {
    /// `prev` has the sentinel at index 0, so disparity `d` sits at `d + 1`.
    fn new(prev: &'p [T], n: usize) -> Self {
        let view = |by: usize| prev.get(by..by + n).unwrap_or_default();
        Self {
            below: view(0),
            at: view(1),
            above: view(2),
        }
    }

    /// The recurrence over block `j` of disparities.
    #[inline(always)]
    fn relax(&self, c: &[u8; LANES], j: usize, base: T, jump: T, p1: T) -> [T; LANES] {
        let mut v = [T::MAX; LANES];
        let (Some(a), Some(b), Some(e)) = (
            block(self.below, j),
            block(self.at, j),
            block(self.above, j),
        ) else {
            return v;
        };
        for i in 0..LANES {
            v[i] = recurrence(c[i], (a[i], b[i], e[i]), base, jump, p1);
        }
        v
    }
}

#[inline(always)]
fn block<T>(v: &[T], j: usize) -> Option<&[T; LANES]> {
    v.get(j * LANES..(j + 1) * LANES)?.try_into().ok()
}

#[inline(always)]
fn block_mut<T>(v: &mut [T], j: usize) -> Option<&mut [T; LANES]> {
    v.get_mut(j * LANES..(j + 1) * LANES)?.try_into().ok()
}

/// One pixel of all four paths: `prev` and `out` are `num + 2` long (sentinels at both ends),
/// `costs` and `sum` are `num` long. Returns the minimum of each new path. Without `sum` (a
/// warm row, whose disparities nothing selects) only the three paths from the row above run,
/// and the left path keeps `prev_min`.
#[inline(always)]
fn step<T: PathCost>(
    costs: &[u8],
    prev: [&[T]; 4],
    prev_min: [T; 4],
    (p1, p2): (T, [T; 4]),
    mut out: [&mut [T]; 4],
    mut sum: Option<&mut [u16]>,
) -> [T; 4] {
    if let Some(m) = T::step_lanes(
        costs,
        prev,
        prev_min,
        (p1, p2),
        &mut out,
        sum.as_deref_mut(),
    ) {
        return m;
    }
    let num = costs.len();
    let mut mins = prev_min;
    let first = usize::from(sum.is_none());
    if let Some(s) = sum.as_deref_mut() {
        s.fill(0);
    }
    for (k, (prev, o)) in prev.iter().zip(out).enumerate().skip(first) {
        let (Some(pm), Some(p0), Some(pp)) =
            (prev.get(..num), prev.get(1..num + 1), prev.get(2..num + 2))
        else {
            continue;
        };
        let Some(o) = o.get_mut(1..num + 1) else {
            continue;
        };
        let base = prev_min[k];
        let jump = base.sat_add(p2[k]);
        let mut m = T::MAX;
        let cells = o.iter_mut().zip(costs).zip(pm).zip(p0).zip(pp);
        match sum.as_deref_mut() {
            // The sum in the same pass (a second pass over `o` cost the scalar boards more).
            Some(sum) => {
                for (((((o, &c), &a), &b), &e), s) in cells.zip(sum.iter_mut()) {
                    let v = recurrence(c, (a, b, e), base, jump, p1);
                    *o = v;
                    m = m.min(v);
                    *s += v.wide();
                }
            }
            None => {
                for ((((o, &c), &a), &b), &e) in cells {
                    let v = recurrence(c, (a, b, e), base, jump, p1);
                    *o = v;
                    m = m.min(v);
                }
            }
        }
        mins[k] = m;
    }
    mins
}

/// Local box aggregation with running column sums over a ring of cost rows.
///
/// Rows are laid out by disparity (`d * width + x`, pixel fastest), unlike SGM's: the column
/// sums are the same either way, and the box's horizontal sum and the selection after it then
/// run along contiguous pixels, many pixels to a vector.
pub struct Local<'a> {
    box_width: usize,
    box_height: usize,
    width: usize,
    num: usize,
    ring: &'a mut [u8],
    columns: &'a mut [u16],
    /// A row of partial box sums.
    scratch: &'a mut [u16],
    head: usize,
    pushed: u32,
    received: u32,
    produced: u32,
}

impl<'a> Local<'a> {
    fn new(
        bw: u8,
        bh: u8,
        width: usize,
        num: usize,
        carver: &mut Carver<'a>,
    ) -> Result<Self, ConfigError> {
        Ok(Self {
            box_width: usize::from(bw),
            box_height: usize::from(bh),
            width,
            num,
            ring: carver.take(usize::from(bh) * width * num)?,
            columns: carver.take(width * num)?,
            scratch: carver.take(width)?,
            head: 0,
            pushed: 0,
            received: 0,
            produced: 0,
        })
    }

    /// Forget the frame in progress.
    pub fn reset(&mut self) {
        self.head = 0;
        self.pushed = 0;
        self.received = 0;
        self.produced = 0;
    }

    fn row_len(&self) -> usize {
        self.width * self.num
    }

    /// Push one cost row (by disparity); returns `true` when `out` holds the box sums of a
    /// delayed row (by disparity).
    pub fn push(&mut self, costs: &[u8], out: &mut [u16]) -> bool {
        self.push_rows(costs, out, |_, _| {})
    }

    /// At the end of a frame: replicate the last cost row until one more row is produced.
    pub fn flush(&mut self, out: &mut [u16]) -> bool {
        self.flush_rows(out, |_, _| {})
    }

    /// [`push`](Self::push), handing each disparity's row of box sums to `each(d, row)` as it
    /// is finished, while it is still in the cache.
    pub fn push_rows(
        &mut self,
        costs: &[u8],
        out: &mut [u16],
        each: impl FnMut(usize, &[u16]),
    ) -> bool {
        let n = self.row_len();
        if self.pushed == 0 {
            // Top border: the ring starts as copies of the first row.
            for row in self.ring.chunks_exact_mut(n) {
                row.copy_from_slice(costs.get(..n).unwrap_or_default());
            }
            let h = self.box_height as u16;
            for (col, &c) in self.columns.iter_mut().zip(costs) {
                *col = u16::from(c) * h;
            }
        } else {
            self.head = (self.head + 1) % self.box_height;
            let oldest = self
                .ring
                .chunks_exact_mut(n)
                .nth(self.head)
                .unwrap_or_default();
            update_columns(self.columns, oldest, costs);
        }
        self.pushed += 1;
        self.received += 1;
        self.emit(out, each)
    }

    /// [`flush`](Self::flush), handing each disparity's row to `each(d, row)`.
    pub fn flush_rows(&mut self, out: &mut [u16], mut each: impl FnMut(usize, &[u16])) -> bool {
        let n = self.row_len();
        while self.received > self.produced {
            let newest = self.head;
            self.head = (self.head + 1) % self.box_height;
            let (lo, hi) = self.ring.split_at_mut(newest.max(self.head) * n);
            let (src, dst) = if newest < self.head {
                (&lo[newest * n..], &mut hi[..n])
            } else {
                (&hi[..n], &mut lo[self.head * n..])
            };
            update_columns(self.columns, dst, src);
            self.pushed += 1;
            if self.emit(out, &mut each) {
                return true;
            }
        }
        false
    }

    fn emit(&mut self, out: &mut [u16], mut each: impl FnMut(usize, &[u16])) -> bool {
        let Some(centre) = self.pushed.checked_sub(1 + self.box_height as u32 / 2) else {
            return false;
        };
        if centre >= self.received {
            return false;
        }
        let (w, radius) = (self.width.max(1), self.box_width / 2);
        let rows = self.columns.chunks_exact(w).zip(out.chunks_exact_mut(w));
        for (d, (col, o)) in rows.enumerate() {
            box_row(col, radius, self.scratch, o);
            each(d, o);
        }
        self.produced += 1;
        true
    }
}

/// Column sums: replace the `oldest` cost row by `newest` (entry by entry, any layout).
fn update_columns(columns: &mut [u16], oldest: &mut [u8], newest: &[u8]) {
    for ((col, old), &c) in columns.iter_mut().zip(oldest.iter_mut()).zip(newest) {
        *col = *col - u16::from(*old) + u16::from(c);
        *old = c;
    }
}

/// One disparity's horizontal box sum: `out[x]` = the sum of `col` over `x - radius ..= x +
/// radius`, edge columns replicated. `scratch` (a row) holds a partial sum.
fn box_row(col: &[u16], radius: usize, scratch: &mut [u16], out: &mut [u16]) {
    let (Some(&first), Some(&last)) = (col.first(), col.last()) else {
        return;
    };
    let w = col.len();
    if w > 2 * radius && out.len() == w {
        // The inner pixels straight from `col`, the edges by running sums.
        let inner = out.get_mut(radius..w - radius).unwrap_or_default();
        box_taps(col, radius, scratch, inner);
        box_edges(col, radius, (first, last), out);
        return;
    }
    // A box wider than the row (the configuration check refuses it): every tap clamped.
    for (x, o) in out.iter_mut().enumerate() {
        let tap = |j: usize| col.get((x + j).saturating_sub(radius).min(w - 1)).copied();
        *o = (0..=2 * radius).map(|j| tap(j).unwrap_or(0)).sum();
    }
}

/// The `radius` pixels at each end of a row of `w > 2 * radius`: the taps past the row's end are
/// its end column (`ends`), the rest a running sum.
fn box_edges(col: &[u16], radius: usize, (first, last): (u16, u16), out: &mut [u16]) {
    let w = col.len();
    let at = |j: usize| col.get(j).copied().unwrap_or(0);
    let mut sum: u16 = (0..radius).map(at).sum();
    for (x, o) in out.iter_mut().enumerate().take(radius) {
        sum += at(x + radius);
        *o = (radius - x) as u16 * first + sum;
    }
    let mut sum: u16 = (w - radius..w).map(at).sum();
    for x in (w - radius..w).rev() {
        sum += at(x - radius);
        if let Some(o) = out.get_mut(x) {
            *o = (x + radius + 1 - w) as u16 * last + sum;
        }
    }
}

/// `out[i]` = the sum of `p[i..i + 2 * radius + 1]`; `partial` holds a partial sum.
fn box_taps(p: &[u16], radius: usize, partial: &mut [u16], out: &mut [u16]) {
    let at = |k: usize| p.get(k..).unwrap_or_default();
    match radius {
        0 => {
            let n = out.len();
            out.copy_from_slice(p.get(..n).unwrap_or_default())
        }
        1 => add3(out, at(0), at(1), at(2)),
        2 => {
            add3(out, at(0), at(1), at(2));
            acc2(out, at(3), at(4));
        }
        3 => {
            add3(out, at(0), at(1), at(2));
            acc2(out, at(3), at(4));
            acc2(out, at(5), at(6));
        }
        // 9 = 3 x 3: threes, then three of them three apart.
        4 => {
            let t = partial.get_mut(..out.len() + 6).unwrap_or_default();
            add3(t, at(0), at(1), at(2));
            let t = &*t;
            let tt = |k: usize| t.get(k..).unwrap_or_default();
            add3(out, tt(0), tt(3), tt(6));
        }
        _ => {
            add3(out, at(0), at(1), at(2));
            // An odd number of taps: three, then pairs.
            for k in (3..2 * radius + 1).step_by(2) {
                acc2(out, at(k), at(k + 1));
            }
        }
    }
}

/// `out[i] = a[i] + b[i] + c[i]`.
fn add3(out: &mut [u16], a: &[u16], b: &[u16], c: &[u16]) {
    for (((o, &a), &b), &c) in out.iter_mut().zip(a).zip(b).zip(c) {
        *o = a + b + c;
    }
}

/// `out[i] += a[i] + b[i]`.
fn acc2(out: &mut [u16], a: &[u16], b: &[u16]) {
    for ((o, &a), &b) in out.iter_mut().zip(a).zip(b) {
        *o += a + b;
    }
}

/// Whether [`step_blocks`] (the target's lane form, where it has one), the four-lane word form
/// (`lanes::words`: DSP instructions on ARMv7E-M, plain integer arithmetic elsewhere) and
/// [`step_blocks_scalar`] give the same bits for 8-bit paths on `rounds` random pixels
/// (xorshift from `seed`): random costs, previous paths, minima and penalties, 16 to 128
/// disparities. Gives the first round that differs.
pub(crate) fn lanes_agree(seed: u32, rounds: usize) -> Result<(), usize> {
    const MAX: usize = 128;
    let mut next = crate::selftest::xorshift(seed);
    for round in 0..rounds {
        let n = LANES * (1 + next() as usize % (MAX / LANES));
        let mut costs = [0u8; MAX];
        let mut prev = [[0u8; MAX + 2]; 4];
        for c in costs.iter_mut().take(n) {
            *c = next() as u8 % 64;
        }
        let mut prev_min = [0u8; 4];
        for (p, m) in prev.iter_mut().zip(&mut prev_min) {
            for v in p.iter_mut().take(n + 2) {
                *v = next() as u8;
            }
            p[0] = u8::MAX;
            p[n + 1] = u8::MAX;
            *m = p[1..=n].iter().copied().min().unwrap_or(u8::MAX);
        }
        let p1 = next() as u8 % 32;
        let p2 = [0; 4].map(|_: u8| next() as u8);
        let views: [&[u8]; 4] = core::array::from_fn(|k| &prev[k][..n + 2]);
        // Every round runs a full row's pixel and a warm row's (no sum).
        for warm in [false, true] {
            let (mut a, mut b, mut w) = (
                [[0u8; MAX + 2]; 4],
                [[0u8; MAX + 2]; 4],
                [[0u8; MAX + 2]; 4],
            );
            let (mut sa, mut sb, mut sw) = ([0u16; MAX], [0u16; MAX], [0u16; MAX]);
            let [a0, a1, a2, a3] = &mut a;
            let ma = step_blocks(
                &costs[..n],
                views,
                prev_min,
                (p1, p2),
                [&mut a0[..], &mut a1[..], &mut a2[..], &mut a3[..]],
                (!warm).then_some(&mut sa[..n]),
            );
            let [b0, b1, b2, b3] = &mut b;
            let mb = step_blocks_scalar(
                &costs[..n],
                views,
                prev_min,
                (p1, p2),
                [&mut b0[..], &mut b1[..], &mut b2[..], &mut b3[..]],
                (!warm).then_some(&mut sb[..n]),
            );
            let [w0, w1, w2, w3] = &mut w;
            let mw = crate::lanes::words::step(
                &costs[..n],
                views,
                prev_min,
                (p1, p2),
                &mut [&mut w0[..], &mut w1[..], &mut w2[..], &mut w3[..]],
                (!warm).then_some(&mut sw[..n]),
            );
            let mut c = [[0u8; MAX + 2]; 4];
            let mut sc = [0u16; MAX];
            let [c0, c1, c2, c3] = &mut c;
            let scalar = [
                &mut c0[..n + 2],
                &mut c1[..n + 2],
                &mut c2[..n + 2],
                &mut c3[..n + 2],
            ];
            let mc = step::<u8>(
                &costs[..n],
                views,
                prev_min,
                (p1, p2),
                scalar,
                (!warm).then_some(&mut sc[..n]),
            );
            let same = ma == mb && mw == Some(mb) && mc == mb;
            if !same || a != b || w != b || c != b || sa != sb || sw != sb || sc != sb {
                return Err(round);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod lane_tests {
    /// The lane forms this target has (here the portable four-lane words), against the
    /// scalar form on random pixels of 16 to 128 disparities.
    #[test]
    fn the_lane_forms_give_the_scalar_bits() {
        for seed in [1, 0x5eed, 0xdead_beef] {
            assert_eq!(super::lanes_agree(seed, 3000), Ok(()), "seed {seed:#x}");
        }
    }
}
