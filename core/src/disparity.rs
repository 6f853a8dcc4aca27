//! Disparity selection: winner-take-all with a uniqueness test, subpixel refinement, the
//! left-right consistency check, and a streaming 3x3 median.
//!
//! Disparities are `u16` in 1/16 px, as OpenCV and libSGM write them; [`INVALID`] marks a pixel
//! without an estimate. All arithmetic is integer, so every target gives the same bits.

use crate::error::ConfigError;
use crate::storage::Carver;
use crate::LANES;

/// The one value that marks a pixel without a disparity estimate.
pub const INVALID: u16 = u16::MAX;

/// Fractional steps per pixel of the output disparity.
pub const SUBPIXEL_SCALE: u16 = 16;

/// Largest `min + num` disparity range the 1/16 px output can represent below [`INVALID`].
pub const MAX_DISPARITY: u32 = (INVALID as u32) / SUBPIXEL_SCALE as u32;

/// How the winner's disparity is refined between integer steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Subpixel {
    /// Integer disparities only.
    None,
    /// Fit a parabola through the costs at `d - 1`, `d`, `d + 1`.
    Parabolic,
    /// Fit two lines of equal and opposite slope (better suited to Hamming-like costs).
    Equiangular,
}

impl Subpixel {
    /// Offset of the true minimum from the winner, in 1/16 px, from the costs around it.
    ///
    /// ```
    /// use weldstereo_core::disparity::Subpixel;
    /// assert_eq!(Subpixel::Parabolic.offset(10, 4, 10), 0);
    /// assert_eq!(Subpixel::Equiangular.offset(12, 4, 8), 4); // minimum lies right of d
    /// assert_eq!(Subpixel::None.offset(12, 4, 8), 0);
    /// ```
    #[inline(always)]
    pub fn offset(self, before: u16, at: u16, after: u16) -> i32 {
        let (m, c, p) = (i32::from(before), i32::from(at), i32::from(after));
        let scale = i32::from(SUBPIXEL_SCALE);
        let denom = match self {
            Subpixel::None => return 0,
            Subpixel::Parabolic => m + p - 2 * c,
            Subpixel::Equiangular => m.max(p) - c,
        };
        if denom <= 0 {
            return 0;
        }
        // Rounded to the nearest 1/16, halves upwards: floor((16 (m - p) + denom) / (2 denom))
        // clamped to +-8. Binary lifting finds the largest q in -8..=8 with q * 2 denom <= n,
        // without a division.
        let (n, step) = ((m - p) * scale + denom, 2 * denom);
        if crate::BLOCKS {
            // One division where it is cheap; the same q.
            divided(n, step)
        } else {
            lifted(n, step)
        }
    }
}

/// The largest `q` in `-8..=8` with `q * step <= n` (`step > 0`) by binary lifting, without a
/// division.
#[inline(always)]
fn lifted(n: i32, step: i32) -> i32 {
    let half = i32::from(SUBPIXEL_SCALE) / 2;
    let mut q = -half;
    for lift in [8, 4, 2, 1, 1] {
        let t = q + lift;
        q = if t * step <= n { t } else { q };
    }
    q
}

/// [`lifted`] as one floor division, clamped.
#[inline(always)]
fn divided(n: i32, step: i32) -> i32 {
    let half = i32::from(SUBPIXEL_SCALE) / 2;
    n.div_euclid(step).clamp(-half, half)
}

/// Settings of the selection stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Selection {
    /// Smallest disparity searched, px.
    pub min: u16,
    /// Number of disparities searched.
    pub num: u16,
    /// A winner is rejected when another disparity (not adjacent to it) costs less than
    /// `winner * 100 / (100 - percent)`; 0 disables the test.
    pub uniqueness_percent: u8,
    /// Largest allowed difference (px) between the left disparity and the disparity the right
    /// view finds at the matched pixel; `None` disables the check.
    pub lr_max_diff: Option<u16>,
    /// Subpixel fit.
    pub subpixel: Subpixel,
    /// Leave [`INVALID`] the pixels near the left edge whose whole disparity range does not fit
    /// in the image (OpenCV's rule). Off, they are matched over the disparities that fit, which
    /// is right where the scene's disparity is small there and a guess where it is not.
    pub full_range: bool,
    /// Give a pixel that fails the left-right check as occluded the disparity of the
    /// background beside it: the smaller of the nearest valid disparities left and right of it
    /// in the row. Occluded means no disparity of the pixel is consistent at all: no right
    /// pixel it could match has that very disparity as its own winner (Hirschmüller's test,
    /// the pixel's epipolar line meets the right view's disparities nowhere), as for background
    /// the right camera cannot see. Mismatches, and pixels rejected as not unique, stay
    /// [`INVALID`].
    pub fill_occlusions: bool,
}

impl Selection {
    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        if self.uniqueness_percent >= 100 {
            return Err(ConfigError::Uniqueness {
                percent: self.uniqueness_percent,
            });
        }
        Ok(())
    }
}

/// Selection stage: per pixel winner, uniqueness and subpixel; per row the right view's winners
/// from the same aggregated costs for the consistency check.
///
/// Memory: the right view's best cost and disparity per pixel, in reverse pixel order
/// (so that one left pixel updates consecutive entries), and the left integer winners.
pub struct Select<'a> {
    cfg: Selection,
    /// Divides by `100 - uniqueness_percent`, see [`rival_multiplier`].
    multiplier: u64,
    right_cost: &'a mut [u16],
    right_disp: &'a mut [u16],
    left_best: &'a mut [u16],
}

impl<'a> Select<'a> {
    /// Build the stage for `width`-pixel rows, taking its buffers from `carver`.
    pub fn new(cfg: Selection, width: usize, carver: &mut Carver<'a>) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            multiplier: rival_multiplier(cfg.uniqueness_percent),
            // Padded by `num` so that a left-edge pixel's whole blocks fit.
            right_cost: carver.take(width + usize::from(cfg.num))?,
            right_disp: carver.take(width + usize::from(cfg.num))?,
            left_best: carver.take(width)?,
        })
    }

    /// Choose the disparity of every pixel of one aggregated row (`width * num` costs).
    pub fn select(&mut self, sums: &[u16], out: &mut [u16]) {
        let num = usize::from(self.cfg.num);
        self.begin_row();
        for (x, (s, o)) in sums.chunks_exact(num).zip(out.iter_mut()).enumerate() {
            *o = self.pixel(x, s);
        }
        self.end_row(out);
    }

    /// Start a row: [`pixel`](Self::pixel) for every `x` in order, then
    /// [`end_row`](Self::end_row).
    pub fn begin_row(&mut self) {
        self.right_cost.fill(u16::MAX);
    }

    /// The disparity of pixel `x` from its `num` aggregated costs, before the left-right check.
    pub fn pixel(&mut self, x: usize, sums: &[u16]) -> u16 {
        let width = self.left_best.len();
        let num = usize::from(self.cfg.num);
        let valid = (x + 1).saturating_sub(usize::from(self.cfg.min)).min(num);
        let s = sums.get(..valid).unwrap_or_default();
        let start = (width - 1).saturating_sub(x) + usize::from(self.cfg.min);
        let whole = (
            sums.get(..num),
            self.right_cost.get_mut(start..start + num),
            self.right_disp.get_mut(start..start + num),
        );
        let scan = match whole {
            (Some(all), Some(rc), Some(rd)) if crate::BLOCKS && num.is_multiple_of(LANES) => {
                // A pixel whose every disparity lands in the image needs no range mask.
                Some(if valid == num {
                    scan_pixel::<false>(all, valid as u16, rc, rd)
                } else {
                    scan_pixel::<true>(all, valid as u16, rc, rd)
                })
            }
            (Some(all), Some(rc), Some(rd)) if valid == num => {
                crate::lanes::select_pass(all, rc, rd).map(|[least, second, first]| {
                    let (cost, best, rival) = pick_lanes(&least, &second, &first);
                    Scan {
                        best: usize::from(best),
                        cost,
                        rival,
                    }
                })
            }
            _ => None,
        };
        let (best, mut disp) = match scan {
            // Saturated or no costs: the general path's tie rules, nothing to fold.
            Some(scan) if scan.cost == u16::MAX => choose(&self.cfg, self.multiplier, s, scan.cost),
            Some(scan) => {
                let is_unique = scan.unique(self.cfg.uniqueness_percent, self.multiplier);
                refine(&self.cfg, s, scan.best, scan.cost, is_unique)
            }
            None => {
                let range = start..start + valid;
                let (rc, rd) = (
                    self.right_cost.get_mut(range.clone()),
                    self.right_disp.get_mut(range),
                );
                let least = update_right(s, rc.unwrap_or_default(), rd.unwrap_or_default());
                choose(&self.cfg, self.multiplier, s, least)
            }
        };
        if self.cfg.full_range && valid < num {
            disp = INVALID;
        }
        if let Some(b) = self.left_best.get_mut(x) {
            *b = best;
        }
        disp
    }

    /// [`select`](Self::select) for a row laid out by disparity (`sums[d * width + x]`, as the
    /// local box stage gives it): the same output as `select` on the transposed row.
    ///
    /// ```
    /// use weldstereo_core::disparity::{Select, Selection, Subpixel, INVALID};
    /// use weldstereo_core::storage::Carver;
    /// let sel = Selection {
    ///     min: 0,
    ///     num: 4,
    ///     uniqueness_percent: 0,
    ///     lr_max_diff: None,
    ///     subpixel: Subpixel::None,
    ///     full_range: false,
    ///     fill_occlusions: false,
    /// };
    /// let mut storage = [0u64; 16];
    /// let mut stage = Select::new(sel, 3, &mut Carver::new(&mut storage)).unwrap();
    /// // Disparity rows of three pixels; pixel 2's cheapest disparity is 1.
    /// let sums = [9, 9, 9, 9, 9, 1, 9, 9, 5, 9, 9, 9];
    /// let mut out = [0u16; 3];
    /// stage.select_by_disparity(&sums, &mut out);
    /// assert_eq!(out, [0, 0, 16]);
    /// ```
    pub fn select_by_disparity(&mut self, sums: &[u16], out: &mut [u16]) {
        let width = self.left_best.len().max(1);
        self.begin_by_disparity();
        for (d, row) in sums
            .chunks_exact(width)
            .take(usize::from(self.cfg.num))
            .enumerate()
        {
            self.right_row(d, row);
        }
        self.row_by_disparity(sums, out);
        self.end_row(out);
    }

    /// Start a row by disparity: [`right_row`](Self::right_row) for every disparity row (as
    /// the box stage finishes each, while it is in the cache), then
    /// [`row_by_disparity`](Self::row_by_disparity) and [`end_row`](Self::end_row).
    pub fn begin_by_disparity(&mut self) {
        let (cost, disp) = self.right_view();
        cost.fill(u16::MAX);
        disp.fill(u16::MAX);
    }

    /// The right view's best cost and disparity of each of the row's right pixels.
    fn right_view(&mut self) -> (&mut [u16], &mut [u16]) {
        let width = self.left_best.len();
        (
            self.right_cost.get_mut(..width).unwrap_or_default(),
            self.right_disp.get_mut(..width).unwrap_or_default(),
        )
    }

    /// Fold disparity row `d` (`width` box sums) into the right view's winners: right pixel
    /// `xr` takes the sum of left pixel `xr + min + d`; the smallest disparity wins ties.
    pub fn right_row(&mut self, d: usize, row: &[u16]) {
        let lefts = crate::storage::tail(row, usize::from(self.cfg.min) + d);
        let (cost, disp) = self.right_view();
        let index = d as u16;
        for (&v, (c, r)) in lefts.iter().zip(cost.iter_mut().zip(disp.iter_mut())) {
            fold_right(v, index, c, r);
        }
    }

    /// Every pixel's disparity from a row by disparity (`sums[d * width + x]`), once every
    /// disparity row went through [`right_row`](Self::right_row); the left-right check is
    /// [`end_row`](Self::end_row)'s.
    pub fn row_by_disparity(&mut self, sums: &[u16], out: &mut [u16]) {
        // The right view's winners in reverse pixel order, as [`pixel`](Self::pixel) leaves them.
        let (cost, disp) = self.right_view();
        cost.reverse();
        disp.reverse();
        let width = self.left_best.len().min(out.len());
        let (min, num) = (usize::from(self.cfg.min), usize::from(self.cfg.num));
        // Pixels left of `edge` have disparities whose right pixel is off the image.
        let edge = (min + num).saturating_sub(1);
        if width < LANES {
            for x in 0..width {
                let tile = left_tile::<1, true>(sums, width, x, (min, num));
                self.finish(&tile, x, out);
            }
            return;
        }
        let mut next = 0;
        while next < width {
            // The last tile ends at the row's end; its overlap recomputes the same outputs.
            let at = next.min(width - LANES);
            next = at + LANES;
            let tile = if at < edge {
                left_tile::<LANES, true>(sums, width, at, (min, num))
            } else {
                left_tile::<LANES, false>(sums, width, at, (min, num))
            };
            self.finish(&tile, at, out);
        }
    }

    /// The outputs of the `N` pixels of `tile` from `at`, as [`refine`] gives them.
    fn finish<const N: usize>(&mut self, tile: &Tile<N>, at: usize, out: &mut [u16]) {
        let (min, num) = (usize::from(self.cfg.min), usize::from(self.cfg.num));
        let percent = self.cfg.uniqueness_percent;
        let keep = keep_percent(percent);
        for i in 0..N {
            let (cost, rival) = (tile.least[i], tile.rival[i]);
            let unique = percent == 0 || beats_rivals(cost, rival, keep);
            let (best, mut disp) = if cost == u16::MAX || !unique {
                (u16::MAX, INVALID)
            } else {
                let (m, p) = (tile.before[i], tile.after[i]);
                let offset = if m == u16::MAX || p == u16::MAX {
                    0
                } else {
                    self.cfg.subpixel.offset(m, cost, p)
                };
                let best = tile.first[i];
                (best, to_output(self.cfg.min, usize::from(best), offset))
            };
            let x = at + i;
            if self.cfg.full_range && (x + 1).saturating_sub(min) < num {
                disp = INVALID;
            }
            if let (Some(o), Some(b)) = (out.get_mut(x), self.left_best.get_mut(x)) {
                *o = disp;
                *b = best;
            }
        }
    }

    /// Finish a row: the left-right check over the row's disparities.
    pub fn end_row(&mut self, out: &mut [u16]) {
        if let Some(max_diff) = self.cfg.lr_max_diff {
            self.check_consistency(max_diff, out);
        }
    }

    /// The left-right check; with [`Selection::fill_occlusions`], `left_best` marks the
    /// occluded pixels (1) for [`fill`](Self::fill).
    fn check_consistency(&mut self, max_diff: u16, out: &mut [u16]) {
        let width = out.len();
        let min = usize::from(self.cfg.min);
        for (x, (o, best)) in out.iter_mut().zip(self.left_best.iter_mut()).enumerate() {
            let b = *best;
            *best = 0;
            if *o == INVALID {
                continue;
            }
            // Right pixel x - min - best sits at reversed index width - 1 - x + min + best.
            let r = (width - 1 - x + min + usize::from(b)).min(width - 1);
            let right = self.right_disp.get(r).copied().unwrap_or(u16::MAX);
            if (i32::from(right) - i32::from(b)).unsigned_abs() > u32::from(max_diff) {
                *o = INVALID;
                *best = 1;
            }
        }
        if self.cfg.fill_occlusions {
            self.mark_occluded();
            self.fill(out);
        }
    }

    /// Among the pixels that failed the check (marked 1 in `left_best`), keep marked the
    /// occluded ones (see [`Selection::fill_occlusions`]); the others are mismatches.
    ///
    /// A failed pixel is a mismatch when some right pixel's winner lands on it, so each right
    /// pixel marks where its winner lands (bit 2) and the failed pixels left unmarked are the
    /// occluded ones: one pass over each view, not one over every failed pixel's disparities.
    fn mark_occluded(&mut self) {
        let width = self.left_best.len();
        let min = usize::from(self.cfg.min);
        let right = self
            .right_cost
            .iter()
            .zip(self.right_disp.iter())
            .take(width);
        for (r, (&cost, &disp)) in right.enumerate() {
            // Reversed index `r` is right pixel `width - 1 - r`; one no left pixel reached this
            // row (cost MAX) has no winner.
            let lands = width - 1 - r + min + usize::from(disp);
            if let (true, Some(mark)) = (cost != u16::MAX, self.left_best.get_mut(lands)) {
                *mark |= 2;
            }
        }
        for mark in self.left_best.iter_mut() {
            *mark = u16::from(*mark == 1);
        }
    }

    /// Fill the occluded pixels marked in `left_best` from the valid disparities beside them.
    /// `right_cost` (free until the next row) holds the nearest valid disparity to the left.
    fn fill(&mut self, out: &mut [u16]) {
        let mut before = INVALID;
        for (&o, b) in out.iter().zip(self.right_cost.iter_mut()) {
            *b = before;
            if o != INVALID {
                before = o;
            }
        }
        let mut after = INVALID;
        let marks = self.left_best.iter().zip(self.right_cost.iter());
        for (o, (&occluded, &before)) in out.iter_mut().zip(marks).rev() {
            if *o != INVALID {
                after = *o;
            } else if occluded == 1 {
                *o = before.min(after);
            }
        }
    }
}

/// Winner index and output disparity of one pixel from its costs and their minimum.
fn choose(cfg: &Selection, multiplier: u64, s: &[u16], cost: u16) -> (u16, u16) {
    let percent = cfg.uniqueness_percent;
    let (best, is_unique) = if s.len().is_multiple_of(LANES) && percent > 0 && cost > 0 {
        // One pass: the winner's index and the span of every cost a rival may not undercut.
        let limit = rival_limit(cost, multiplier);
        let (best, first_low, last_low) =
            crate::lanes::scan(s, cost, limit).unwrap_or_else(|| scan_blocks(s, cost, limit));
        (best, first_low + 1 >= best && last_low <= best + 1)
    } else {
        match first_index(s, cost) {
            Some(best) => (best, unique(s, best, cost, percent)),
            None => (usize::MAX, false),
        }
    };
    refine(cfg, s, best, cost, is_unique)
}

/// The output of a pixel whose winner is `best` (at `cost`): INVALID unless unique, else the
/// winner refined to 1/16 px.
fn refine(cfg: &Selection, s: &[u16], best: usize, cost: u16, is_unique: bool) -> (u16, u16) {
    if !is_unique || best >= s.len() {
        return (u16::MAX, INVALID);
    }
    let around = |i: Option<usize>| i.and_then(|i| s.get(i)).copied();
    let offset = match (around(best.checked_sub(1)), around(Some(best + 1))) {
        (Some(m), Some(p)) => cfg.subpixel.offset(m, cost, p),
        _ => 0,
    };
    (best as u16, to_output(cfg.min, best, offset))
}

/// The output disparity (1/16 px) of winner index `best` refined by `offset` (1/16 px).
fn to_output(min: u16, best: usize, offset: i32) -> u16 {
    let scale = i32::from(SUBPIXEL_SCALE);
    let whole = (i32::from(min) + best as i32) * scale;
    (whole + offset).clamp(0, i32::from(INVALID) - 1) as u16
}

/// What one pass over a tile of `N` pixels' costs by disparity finds, lane by lane: the winner's
/// cost and index, its neighbours' costs (`u16::MAX` where absent) and the cheapest rival more
/// than one step from it.
struct Tile<const N: usize> {
    least: [u16; N],
    first: [u16; N],
    before: [u16; N],
    after: [u16; N],
    rival: [u16; N],
}

/// `yes` if `c`, else `no`, as a branch-free select that compiles to a vector blend.
#[inline(always)]
fn pick_lane(c: bool, yes: u16, no: u16) -> u16 {
    let m = 0u16.wrapping_sub(u16::from(c));
    (yes & m) | (no & !m)
}

/// One pass over the disparity rows of the `N` pixels from `at` (`sums[d * width + at + i]`).
/// `MASKED` ignores disparities whose right pixel is off the image (needed left of
/// `min + num - 1`).
///
/// The rival is kept without a second pass: `lag` is the minimum of the costs up to two steps
/// back, which becomes the rival on the winner's left whenever a new winner appears, and `post`
/// gathers the costs from two steps past the winner.
#[inline(never)]
fn left_tile<const N: usize, const MASKED: bool>(
    sums: &[u16],
    width: usize,
    at: usize,
    (min, num): (usize, usize),
) -> Tile<N> {
    let mut valid = [0u16; N];
    for (i, v) in valid.iter_mut().enumerate() {
        *v = (at + i + 1).saturating_sub(min).min(num) as u16;
    }
    let w = width.max(1);
    let lanes = |row: &[u16]| {
        row.get(at..at + N)
            .and_then(|b| b.first_chunk::<N>())
            .copied()
    };
    let mut t = Lanes::<N>::new();
    // Two disparity rows a step: half the loop's bookkeeping.
    let pairs = sums.get(..num * w).unwrap_or_default().chunks_exact(2 * w);
    let odd = pairs.remainder();
    let mut d = 0u16;
    for pair in pairs {
        let (a, b) = pair.split_at(w);
        let (Some(a), Some(b)) = (lanes(a), lanes(b)) else {
            break;
        };
        t.step::<MASKED>(d, &a, &valid);
        t.step::<MASKED>(d + 1, &b, &valid);
        d += 2;
    }
    if let Some(s) = lanes(odd) {
        t.step::<MASKED>(d, &s, &valid);
    }
    t.tile()
}

/// The running state of [`left_tile`], one lane per pixel.
struct Lanes<const N: usize> {
    least: [u16; N],
    first: [u16; N],
    before: [u16; N],
    after: [u16; N],
    pre: [u16; N],
    post: [u16; N],
    lag: [u16; N],
    prev: [u16; N],
    prev2: [u16; N],
}

impl<const N: usize> Lanes<N> {
    fn new() -> Self {
        let none = [u16::MAX; N];
        Self {
            least: none,
            first: none,
            before: none,
            after: none,
            pre: none,
            post: none,
            lag: none,
            prev: none,
            prev2: none,
        }
    }

    /// Take disparity `d`'s costs `s`; `MASKED` ignores the lanes whose `valid` count it
    /// reaches.
    #[inline(always)]
    fn step<const MASKED: bool>(&mut self, d: u16, s: &[u16; N], valid: &[u16; N]) {
        for i in 0..N {
            let v = if MASKED {
                s[i] | 0u16.wrapping_sub(u16::from(d >= valid[i]))
            } else {
                s[i]
            };
            self.lag[i] = self.lag[i].min(self.prev2[i]);
            // The winner is always behind `d`, so "more than one step past it" is "not the next
            // step" (before any winner, every cost seen was `u16::MAX`, which changes nothing).
            let next = self.first[i].wrapping_add(1) == d;
            let m = self.least[i].min(v);
            let keep = m == self.least[i];
            let far_min = self.post[i].min(v);
            self.after[i] = pick_lane(keep, pick_lane(next, v, self.after[i]), u16::MAX);
            self.post[i] = pick_lane(keep, pick_lane(next, self.post[i], far_min), u16::MAX);
            self.before[i] = pick_lane(keep, self.before[i], self.prev[i]);
            self.pre[i] = pick_lane(keep, self.pre[i], self.lag[i]);
            self.first[i] = pick_lane(keep, self.first[i], d);
            self.least[i] = m;
            self.prev2[i] = self.prev[i];
            self.prev[i] = v;
        }
    }

    fn tile(&self) -> Tile<N> {
        let mut rival = [u16::MAX; N];
        for (r, (&pre, &post)) in rival.iter_mut().zip(self.pre.iter().zip(&self.post)) {
            *r = pre.min(post);
        }
        Tile {
            least: self.least,
            first: self.first,
            before: self.before,
            after: self.after,
            rival,
        }
    }
}

/// What one pass over a pixel's costs finds: the winner and its cost, and the cheapest rival
/// more than one step from it (`u16::MAX` when there is none).
struct Scan {
    best: usize,
    cost: u16,
    rival: u16,
}

impl Scan {
    /// The uniqueness test of [`unique`] on the scanned rival.
    fn unique(&self, percent: u8, multiplier: u64) -> bool {
        percent == 0 || self.cost == 0 || self.rival > rival_limit(self.cost, multiplier)
    }
}

/// Selection of one pixel over whole blocks of its `num` costs (`s`, `rc` and `rd` equally
/// long, a multiple of [`LANES`]); the costs at `valid` and above are ignored. One pass finds
/// the winner and its rival (see [`pick`]) and folds the costs into the right view's winners as
/// [`update_right`] does.
/// `MASKED` ignores the costs at `valid` and above; without it every cost counts.
#[inline(never)]
fn scan_pixel<const MASKED: bool>(s: &[u16], valid: u16, rc: &mut [u16], rd: &mut [u16]) -> Scan {
    let mut index = lane_index(0);
    let mut least = [u16::MAX; LANES];
    let (mut second, mut first) = (least, least);
    let blocks = s
        .chunks_exact(LANES)
        .zip(rc.chunks_exact_mut(LANES))
        .zip(rd.chunks_exact_mut(LANES));
    for ((b, c), d) in blocks {
        let (Ok(b), Ok(c), Ok(d)) = (
            <&[u16; LANES]>::try_from(b),
            <&mut [u16; LANES]>::try_from(c),
            <&mut [u16; LANES]>::try_from(d),
        ) else {
            break;
        };
        for i in 0..LANES {
            let v = if MASKED {
                b[i] | 0u16.wrapping_sub(u16::from(index[i] >= valid))
            } else {
                b[i]
            };
            fold_right(v, index[i], &mut c[i], &mut d[i]);
            let earlier = 0u16.wrapping_sub(u16::from(v < least[i]));
            second[i] = (least[i] & earlier) | (second[i].min(v) & !earlier);
            first[i] = (first[i] & !earlier) | (index[i] & earlier);
            least[i] = least[i].min(v);
            index[i] = index[i].wrapping_add(LANES as u16);
        }
    }
    let (cost, best, rival) = pick(&least, &second, &first);
    Scan {
        best: usize::from(best),
        cost,
        rival,
    }
}

/// From the lanes of one pass: the smallest cost, its first index, and the rival (the cheapest
/// cost more than one step from that index).
///
/// Lane `i` holds the indices `i, i + 16, ..`, so at most one of them is within one step of the
/// winner. When that one is the lane's first minimum (`first`), the lane's rival is the minimum
/// of its other entries (`second`); otherwise the lane's minimum (`least`) is far enough.
// Out of line: inlined after the block loop, the compiler unpacks the lanes into scalars.
#[inline(never)]
fn pick(least: &[u16; LANES], second: &[u16; LANES], first: &[u16; LANES]) -> (u16, u16, u16) {
    pick_lanes(least, second, first)
}

/// [`pick`] over `N` lanes (a power of two, at least 4 so that at most one index of a lane is
/// within one step of the winner).
#[inline(always)]
fn pick_lanes<const N: usize>(
    least: &[u16; N],
    second: &[u16; N],
    first: &[u16; N],
) -> (u16, u16, u16) {
    let cost = fold_min(least);
    let mut at = [0u16; N];
    for i in 0..N {
        at[i] = first[i] | !0u16.wrapping_sub(u16::from(least[i] == cost));
    }
    let best = fold_min(&at);
    let mut rivals = [0u16; N];
    for i in 0..N {
        // |first - best| <= 1 as one unsigned comparison.
        let near = first[i].wrapping_sub(best).wrapping_add(1) <= 2;
        let near = 0u16.wrapping_sub(u16::from(near));
        rivals[i] = (second[i] & near) | (least[i] & !near);
    }
    (cost, best, fold_min(&rivals))
}

/// Index and cost of the cheapest disparity (the smallest index among equal costs).
///
/// ```
/// use weldstereo_core::disparity::winner;
/// assert_eq!(winner(&[5, 3, 3, 9]), Some((1, 3)));
/// assert_eq!(winner(&[]), None);
/// ```
pub fn winner(s: &[u16]) -> Option<(usize, u16)> {
    if s.is_empty() {
        return None;
    }
    let cost = s.iter().copied().fold(u16::MAX, u16::min);
    Some((first_index(s, cost)?, cost))
}

/// Index of the first entry of `s` equal to `cost`.
fn first_index(s: &[u16], cost: u16) -> Option<usize> {
    if s.len().is_multiple_of(LANES) {
        let i = first_index_blocks(s, cost);
        return (i < s.len()).then_some(i);
    }
    s.iter().position(|&c| c == cost)
}

/// Fold one left pixel's costs into the right view's best (cost, disparity): entry `d` belongs to
/// the right pixel that disparity `d` points at. The smallest disparity wins ties.
#[inline(always)]
/// Returns the smallest cost of `s` (`u16::MAX` when empty), found on the way.
fn update_right(s: &[u16], cost: &mut [u16], disp: &mut [u16]) -> u16 {
    if let Some(least) = crate::lanes::update_right(s, cost, disp) {
        return least;
    }
    if s.len().is_multiple_of(LANES) && cost.len() == s.len() && disp.len() == s.len() {
        return update_right_blocks(s, cost, disp);
    }
    for (d, ((&c, rc), rd)) in s
        .iter()
        .zip(cost.iter_mut())
        .zip(disp.iter_mut())
        .enumerate()
    {
        if c < *rc {
            *rc = c;
            *rd = d as u16;
        }
    }
    s.iter().copied().fold(u16::MAX, u16::min)
}

/// [`first_index`] for lengths that are a multiple of [`LANES`], in whole vectors;
/// `u16::MAX` when absent.
#[inline(never)]
fn first_index_blocks(s: &[u16], cost: u16) -> usize {
    let mut index = lane_index(0);
    let mut first = [u16::MAX; LANES];
    for b in s.chunks_exact(LANES) {
        let Ok(b) = <&[u16; LANES]>::try_from(b) else {
            break;
        };
        for i in 0..LANES {
            let miss = !0u16.wrapping_sub(u16::from(b[i] == cost));
            first[i] = first[i].min(index[i] | miss);
            index[i] = index[i].wrapping_add(LANES as u16);
        }
    }
    usize::from(fold_min(&first))
}

/// One lane of the right view's update: cost `v` at disparity `index` replaces the right
/// pixel's best `(cost, disp)` when strictly lower (the smallest disparity wins ties), branch-free.
#[inline(always)]
fn fold_right(v: u16, index: u16, cost: &mut u16, disp: &mut u16) {
    let lower = v.min(*cost);
    let keep = 0u16.wrapping_sub(u16::from(lower == *cost));
    *disp = (*disp & keep) | (index & !keep);
    *cost = lower;
}

/// [`update_right`] for lengths that are a multiple of [`LANES`], branch-free.
#[inline(never)]
fn update_right_blocks(s: &[u16], cost: &mut [u16], disp: &mut [u16]) -> u16 {
    let mut least = [u16::MAX; LANES];
    let mut index = lane_index(0);
    let blocks = s
        .chunks_exact(LANES)
        .zip(cost.chunks_exact_mut(LANES))
        .zip(disp.chunks_exact_mut(LANES));
    for ((b, c), d) in blocks {
        let (Ok(b), Ok(c), Ok(d)) = (
            <&[u16; LANES]>::try_from(b),
            <&mut [u16; LANES]>::try_from(c),
            <&mut [u16; LANES]>::try_from(d),
        ) else {
            break;
        };
        for i in 0..LANES {
            least[i] = least[i].min(b[i]);
            fold_right(b[i], index[i], &mut c[i], &mut d[i]);
            index[i] = index[i].wrapping_add(LANES as u16);
        }
    }
    fold_min(&least)
}

/// The uniqueness test: no disparity more than one step from the winner may cost less than
/// `cost * 100 / (100 - percent)`.
///
/// ```
/// use weldstereo_core::disparity::unique;
/// assert!(unique(&[9, 4, 5, 12], 1, 4, 10));
/// assert!(!unique(&[9, 4, 5, 4], 1, 4, 10));
/// ```
pub fn unique(s: &[u16], best: usize, cost: u16, percent: u8) -> bool {
    if percent == 0 {
        return true;
    }
    let below = s.get(..best.saturating_sub(1)).unwrap_or_default();
    let above = s.get(best + 2..).unwrap_or_default();
    beats_rivals(
        cost,
        slice_min(below).min(slice_min(above)),
        keep_percent(percent),
    )
}

/// [`unique`]'s test on the cheapest rival, for `percent > 0`: it must cost at least
/// `cost * 100 / keep`, `keep` being [`keep_percent`].
#[inline(always)]
fn beats_rivals(cost: u16, rival: u16, keep: u32) -> bool {
    u32::from(rival) * keep >= u32::from(cost) * 100
}

/// `100 - percent` (a percent of 100 and over counts as 99, which a configuration refuses).
fn keep_percent(percent: u8) -> u32 {
    100 - u32::from(percent.min(99))
}

/// Largest cost a rival may have and still break the uniqueness test with `percent` against
/// the winner's `cost` (> 0): rival `r` breaks it when `r * (100 - percent) < cost * 100`.
///
/// That is `floor((cost * 100 - 1) / keep)` with `keep = 100 - percent`, computed with the
/// multiplier from [`rival_multiplier`]; exact for every `u16` cost and `keep` in 1..=100.
#[inline(always)]
fn rival_limit(cost: u16, multiplier: u64) -> u16 {
    let n = (u64::from(cost) * 100).saturating_sub(1);
    ((n * multiplier) >> 40).min(u64::from(u16::MAX)) as u16
}

/// `ceil(2^40 / keep)` for `keep = 100 - percent`: multiplying by it and shifting by 40 divides
/// exactly by `keep` for numerators below `2^40 / keep^2` (more than the 6.6 million needed).
fn rival_multiplier(percent: u8) -> u64 {
    (1u64 << 40).div_ceil(u64::from(keep_percent(percent)))
}

/// In one pass over whole blocks: the first index holding `cost`, and the first and last index
/// of the costs at or below `limit` (`usize::MAX`, 0 when there are none).
#[inline(never)]
fn scan_blocks(s: &[u16], cost: u16, limit: u16) -> (usize, usize, usize) {
    let mut index = lane_index(0);
    let (mut first, mut low_first, mut low_last) =
        ([u16::MAX; LANES], [u16::MAX; LANES], [0u16; LANES]);
    for b in s.chunks_exact(LANES) {
        let Ok(b) = <&[u16; LANES]>::try_from(b) else {
            break;
        };
        for i in 0..LANES {
            let hit = 0u16.wrapping_sub(u16::from(b[i] == cost));
            let low = 0u16.wrapping_sub(u16::from(b[i] <= limit));
            first[i] = first[i].min(index[i] | !hit);
            low_first[i] = low_first[i].min(index[i] | !low);
            low_last[i] = low_last[i].max(index[i] & low);
            index[i] = index[i].wrapping_add(LANES as u16);
        }
    }
    let last = low_last.iter().copied().fold(0, u16::max);
    (
        usize::from(fold_min(&first)),
        usize::from(fold_min(&low_first)),
        usize::from(last),
    )
}

/// `[start, start + 1, ..]` across the lanes.
#[inline(always)]
fn lane_index(start: u16) -> [u16; LANES] {
    let mut v = [0u16; LANES];
    for (i, v) in v.iter_mut().enumerate() {
        *v = start + i as u16;
    }
    v
}

/// The smallest lane, folded as a tree of halves (which compiles to vector minima).
#[inline(always)]
fn fold_min<T: Copy + Ord, const N: usize>(m: &[T; N]) -> T {
    let mut v = *m;
    let mut half = N / 2;
    while half > 0 {
        for i in 0..half {
            v[i] = v[i].min(v[i + half]);
        }
        half /= 2;
    }
    v[0]
}

/// Smallest value of `v` (`u16::MAX` when empty), in whole blocks plus a short tail.
#[inline(always)]
fn slice_min(v: &[u16]) -> u16 {
    let mut m = [u16::MAX; LANES];
    let mut blocks = v.chunks_exact(LANES);
    for b in &mut blocks {
        let Ok(b) = <&[u16; LANES]>::try_from(b) else {
            break;
        };
        for i in 0..LANES {
            m[i] = m[i].min(b[i]);
        }
    }
    let tail = blocks.remainder().iter().copied().fold(u16::MAX, u16::min);
    fold_min(&m).min(tail)
}

/// Streaming 3x3 median on a ring of three disparity rows (edges replicated).
///
/// [`INVALID`] sorts above every disparity, so a pixel becomes invalid when five or more of its
/// nine neighbours are, and an isolated invalid pixel takes its neighbours' median.
pub struct Median<'a> {
    width: usize,
    rows: &'a mut [u16],
    /// Each column of the three rows sorted (low, middle, high), with one replicated column at
    /// each end.
    sorted: &'a mut [u16],
    head: usize,
    pushed: u32,
    received: u32,
    produced: u32,
}

impl<'a> Median<'a> {
    /// Build the filter for `width`-pixel rows, taking its buffers from `carver`.
    pub fn new(width: usize, carver: &mut Carver<'a>) -> Result<Self, ConfigError> {
        Ok(Self {
            width,
            rows: carver.take(3 * width)?,
            sorted: carver.take(3 * (width + 2))?,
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

    /// Push one disparity row; returns `true` when `out` holds the filtered previous row.
    pub fn push(&mut self, row: &[u16], out: &mut [u16]) -> bool {
        self.store(row);
        self.emit(out)
    }

    /// [`push`](Self::push) where the filtered previous row is not wanted (a matcher's warm
    /// row): `row` is kept for the rows after it, and the previous row is passed over
    /// unfiltered. Returns `true` where `push` would have filtered one.
    ///
    /// ```
    /// use weldstereo_core::disparity::Median;
    /// use weldstereo_core::storage::Carver;
    /// let (mut a, mut b) = ([0u64; 16], [0u64; 16]);
    /// let mut all = Median::new(4, &mut Carver::new(&mut a)).unwrap();
    /// let mut skip = Median::new(4, &mut Carver::new(&mut b)).unwrap();
    /// let rows = [[1u16, 5, 2, 8], [3, 3, 9, 1], [7, 2, 2, 6], [4, 4, 4, 4]];
    /// let (mut x, mut y) = ([0u16; 4], [0u16; 4]);
    /// for (i, r) in rows.iter().enumerate() {
    ///     let filtered = all.push(r, &mut x);
    ///     let passed = if i < 2 { skip.push_unfiltered(r) } else { skip.push(r, &mut y) };
    ///     assert_eq!(filtered, passed);
    ///     if i >= 2 {
    ///         assert_eq!(x, y, "row {i}'s predecessor filtered from the same rows");
    ///     }
    /// }
    /// ```
    pub fn push_unfiltered(&mut self, row: &[u16]) -> bool {
        self.store(row);
        if self.pushed < 2 {
            return false;
        }
        self.produced += 1;
        true
    }

    /// Keep `row` as the newest of the three.
    fn store(&mut self, row: &[u16]) {
        let w = self.width;
        if self.pushed == 0 {
            for slot in self.rows.chunks_exact_mut(w) {
                slot.copy_from_slice(row.get(..w).unwrap_or_default());
            }
        } else {
            self.head = (self.head + 1) % 3;
            if let Some(slot) = self.rows.chunks_exact_mut(w).nth(self.head) {
                slot.copy_from_slice(row.get(..w).unwrap_or_default());
            }
        }
        self.pushed += 1;
        self.received += 1;
    }

    /// At the end of a frame: produce the last filtered row; `false` when none is left.
    pub fn flush(&mut self, out: &mut [u16]) -> bool {
        if self.received <= self.produced {
            return false;
        }
        let w = self.width;
        let newest = self.head;
        self.head = (self.head + 1) % 3;
        self.rows
            .copy_within(newest * w..(newest + 1) * w, self.head * w);
        self.pushed += 1;
        self.emit(out)
    }

    fn emit(&mut self, out: &mut [u16]) -> bool {
        if self.pushed < 2 {
            return false;
        }
        let w = self.width;
        let row = |k: usize| {
            self.rows
                .chunks_exact(w)
                .nth((self.head + k) % 3)
                .unwrap_or_default()
        };
        let (top, middle, bottom) = (row(1), row(2), row(0));
        median_rows([top, middle, bottom], self.sorted, out);
        self.produced += 1;
        true
    }
}

#[inline(always)]
fn sort3(a: u16, b: u16, c: u16) -> (u16, u16, u16) {
    let (lo, hi) = (a.min(b), a.max(b));
    (lo.min(c), lo.max(c).min(hi), hi.max(c))
}

/// 3x3 median of three rows (top, middle, bottom) into `out`, columns replicated at the edges.
///
/// Sorting each column first, the median of nine is the median of (largest low, median mid,
/// smallest high) over the three columns. Both steps are lane-wise over the row, so they
/// vectorise; `sorted` holds `3 * (width + 2)` values.
fn median_rows(rows: [&[u16]; 3], sorted: &mut [u16], out: &mut [u16]) {
    let w = out.len();
    let (lo, rest) = sorted.split_at_mut((w + 2).min(sorted.len()));
    let (mid, hi) = rest.split_at_mut((w + 2).min(rest.len()));
    let columns = rows[0].iter().zip(rows[1]).zip(rows[2]);
    let inner = lo
        .iter_mut()
        .skip(1)
        .zip(mid.iter_mut().skip(1))
        .zip(hi.iter_mut().skip(1));
    for (((l, m), h), ((&a, &b), &c)) in inner.zip(columns) {
        (*l, *m, *h) = sort3(a, b, c);
    }
    for v in [&mut *lo, &mut *mid, &mut *hi] {
        replicate_ends(v);
    }
    let (l0, l1, l2) = (shifted(lo, 0, w), shifted(lo, 1, w), shifted(lo, 2, w));
    let (m0, m1, m2) = (shifted(mid, 0, w), shifted(mid, 1, w), shifted(mid, 2, w));
    let (h0, h1, h2) = (shifted(hi, 0, w), shifted(hi, 1, w), shifted(hi, 2, w));
    let lows = l0.iter().zip(l1).zip(l2);
    let mids = m0.iter().zip(m1).zip(m2);
    let highs = h0.iter().zip(h1).zip(h2);
    for (o, ((l, m), h)) in out.iter_mut().zip(lows.zip(mids).zip(highs)) {
        let low = (*l.0 .0).max(*l.0 .1).max(*l.1);
        let middle = sort3(*m.0 .0, *m.0 .1, *m.1).1;
        let high = (*h.0 .0).min(*h.0 .1).min(*h.1);
        *o = sort3(low, middle, high).1;
    }
}

/// `v[k..k + w]`, or empty.
fn shifted(v: &[u16], k: usize, w: usize) -> &[u16] {
    v.get(k..k + w).unwrap_or_default()
}

/// Copy the second and the second-to-last value to the ends.
fn replicate_ends(v: &mut [u16]) {
    if let [first, second, _, ..] = v {
        *first = *second;
    }
    if let [.., _, before_last, last] = v {
        *last = *before_last;
    }
}

/// The selection's lane forms (`lanes::words`: DSP instructions on ARMv7E-M, plain integer
/// arithmetic elsewhere) against the block forms, on `rounds` random pixels of 16 to 128
/// disparities (sums from a narrow range, so ties are common); `Err` gives the first round
/// that differs.
pub(crate) fn lanes_agree(seed: u32, rounds: usize) -> Result<(), usize> {
    const MAX: usize = 128;
    let mut next = crate::selftest::xorshift(seed);
    for round in 0..rounds {
        let n = LANES * (1 + next() as usize % (MAX / LANES));
        let spread = [4, 64, 4096, 65536][next() as usize % 4];
        let mut s = [0u16; MAX];
        for v in s.iter_mut().take(n) {
            *v = (next() % spread) as u16;
        }
        let s = &s[..n];
        let mut cost = [0u16; MAX];
        let mut disp = [0u16; MAX];
        for (c, d) in cost.iter_mut().zip(disp.iter_mut()) {
            *c = (next() % spread) as u16;
            *d = next() as u16;
        }
        let (mut c1, mut d1, mut c2, mut d2) = (cost, disp, cost, disp);
        let a = crate::lanes::words::update_right(s, &mut c1[..n], &mut d1[..n]);
        let b = update_right_blocks(s, &mut c2[..n], &mut d2[..n]);
        let least = b;
        let pick = next();
        let target = if pick.is_multiple_of(2) {
            least
        } else {
            pick as u16
        };
        let limit = least.saturating_add((next() % 8) as u16);
        let scanned = crate::lanes::words::scan(s, target, limit);
        if a != Some(b) || c1 != c2 || d1 != d2 || scanned != Some(scan_blocks(s, target, limit)) {
            return Err(round);
        }
        // The four-lane pass against the sixteen-lane one, both folding into the right view.
        let (mut c3, mut d3, mut c4, mut d4) = (cost, disp, cost, disp);
        let four = crate::lanes::words::select_pass(s, &mut c3[..n], &mut d3[..n]);
        let four = four.map(|[l, s, f]| pick_lanes(&l, &s, &f));
        let sixteen = scan_pixel::<false>(s, n as u16, &mut c4[..n], &mut d4[..n]);
        if four != Some((sixteen.cost, sixteen.best as u16, sixteen.rival)) || c3 != c4 || d3 != d4
        {
            return Err(round);
        }
    }
    Ok(())
}

#[cfg(test)]
mod lane_tests {
    /// The selection's lane forms this target has (here the portable words), against the
    /// block forms.
    #[test]
    fn the_lane_forms_give_the_block_forms_bits() {
        for seed in [1, 0x5eed, 0xdead_beef] {
            assert_eq!(super::lanes_agree(seed, 3000), Ok(()), "seed {seed:#x}");
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_subpixel_division_equals_the_lifting() {
        // Every numerator and denominator the fit gives for costs up to 1023, and a sparse grid
        // up to the u16 costs' reach.
        let check = |diff: i32, denom: i32| {
            let (n, step) = (diff * 16 + denom, 2 * denom);
            assert_eq!(
                super::divided(n, step),
                super::lifted(n, step),
                "{n} / {step}"
            );
        };
        for denom in 1..=1023 {
            (-1023..=1023).for_each(|diff| check(diff, denom));
        }
        for denom in (1..=65535).step_by(257) {
            (-65535..=65535)
                .step_by(263)
                .for_each(|diff| check(diff, denom));
        }
    }

    use super::*;

    #[test]
    fn one_pass_scan_agrees_with_the_general_path() {
        let mut seed = 7u32;
        let mut next = |m: u32| {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) % m
        };
        for case in 0..20_000 {
            let num = LANES * (1 + next(4) as usize);
            let valid = next(num as u32 + 1) as usize;
            // Few distinct costs, so ties and close rivals are common; sometimes saturated.
            let range = [3, 8, 60, 2][case % 4];
            let s: [u16; 4 * LANES] = core::array::from_fn(|_| match range {
                2 => u16::MAX - next(2) as u16,
                r => next(r) as u16,
            });
            let cfg = Selection {
                min: 0,
                num: num as u16,
                uniqueness_percent: [0, 5, 15, 40][next(4) as usize],
                lr_max_diff: Some(1),
                subpixel: Subpixel::Equiangular,
                full_range: false,
                fill_occlusions: false,
            };
            let m = rival_multiplier(cfg.uniqueness_percent);
            let rc0: [u16; 4 * LANES] = core::array::from_fn(|_| next(70) as u16);
            let rd0: [u16; 4 * LANES] = core::array::from_fn(|_| next(64) as u16);
            let (mut rc, mut rd) = (rc0, rd0);
            let (mut rc2, mut rd2) = (rc0, rd0);
            let scan = scan_pixel::<true>(&s[..num], valid as u16, &mut rc[..num], &mut rd[..num]);
            let got = if scan.cost == u16::MAX {
                choose(&cfg, m, &s[..valid], scan.cost)
            } else {
                let unique = scan.unique(cfg.uniqueness_percent, m);
                refine(&cfg, &s[..valid], scan.best, scan.cost, unique)
            };
            let least = update_right(&s[..valid], &mut rc2[..valid], &mut rd2[..valid]);
            let want = choose(&cfg, m, &s[..valid], least);
            assert_eq!(
                got,
                want,
                "case {case}: valid {valid} of {num}, {:?}",
                &s[..num]
            );
            assert_eq!((rc, rd), (rc2, rd2), "case {case}: right view");
        }
    }

    #[test]
    fn rival_limit_is_exact_division() {
        for percent in 0..100u8 {
            let (keep, m) = (100 - u64::from(percent), rival_multiplier(percent));
            let check = |cost: u16| {
                let want = ((u64::from(cost) * 100).saturating_sub(1) / keep).min(65535) as u16;
                assert_eq!(rival_limit(cost, m), want, "cost {cost} percent {percent}");
            };
            // Every cost whose numerator sits next to a multiple of keep, plus the ends.
            for cost in (0..=u16::MAX)
                .step_by(97)
                .chain([1, 2, u16::MAX - 1, u16::MAX])
            {
                check(cost);
            }
            for q in (1..6_553_500 / keep).step_by(331) {
                for n in [q * keep, q * keep + 1] {
                    check(u16::try_from(n.div_ceil(100)).unwrap_or(u16::MAX));
                }
            }
        }
    }

    #[test]
    fn subpixel_offset_is_rounded_floor_division() {
        for fit in [Subpixel::Parabolic, Subpixel::Equiangular] {
            for m in 0..60u16 {
                for c in 0..20u16 {
                    for p in 0..60u16 {
                        let (mi, ci, pi) = (i32::from(m), i32::from(c), i32::from(p));
                        let den = match fit {
                            Subpixel::Parabolic => mi + pi - 2 * ci,
                            _ => mi.max(pi) - ci,
                        };
                        let want = if den <= 0 {
                            0
                        } else {
                            ((mi - pi) * 16 + den).div_euclid(2 * den).clamp(-8, 8)
                        };
                        assert_eq!(fit.offset(m, c, p), want, "{fit:?} {m} {c} {p}");
                    }
                }
            }
        }
    }
}
