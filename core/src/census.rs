//! Census transform on a ring of row buffers, and the Hamming matching cost.
//!
//! Each pixel becomes a bit string: one bit per comparison inside a window around it. The plain
//! census compares every window pixel with the centre (bit set when the neighbour is darker);
//! the centre-symmetric census compares each pixel of the window's first half with its mirror
//! image through the centre (bit set when the first is darker), which halves the bits and drops
//! the dependence on one noisy centre pixel. Words are `u32` when the bits fit, else `u64`.
//!
//! Rows outside the image replicate the first and last row, columns replicate the edge pixels.

use crate::error::ConfigError;
use crate::storage::Carver;
use crate::LANES;
use core::array::from_fn;

/// Census window shape.
///
/// ```
/// use weldstereo_core::census::CensusConfig;
/// assert_eq!(CensusConfig::new(9, 7, true).bits(), 31);
/// assert_eq!(CensusConfig::new(5, 5, false).bits(), 24);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CensusConfig {
    /// Window width in pixels (odd).
    pub width: u8,
    /// Window height in rows (odd).
    pub height: u8,
    /// Centre-symmetric comparisons instead of comparisons with the centre.
    pub symmetric: bool,
}

impl CensusConfig {
    /// A window of `width` x `height`.
    pub const fn new(width: u8, height: u8, symmetric: bool) -> Self {
        Self {
            width,
            height,
            symmetric,
        }
    }

    /// Number of comparison bits per pixel, which is also the largest Hamming cost.
    pub const fn bits(&self) -> u32 {
        let n = self.width as u32 * self.height as u32;
        let others = n.saturating_sub(1);
        if self.symmetric {
            others / 2
        } else {
            others
        }
    }

    /// Rows the window reaches above and below its centre.
    pub const fn half_height(&self) -> usize {
        self.height as usize / 2
    }

    fn half_width(&self) -> usize {
        self.width as usize / 2
    }

    pub(crate) fn validate(&self, image_width: usize) -> Result<(), ConfigError> {
        if self.width.is_multiple_of(2) || self.height.is_multiple_of(2) {
            return Err(ConfigError::EvenWindow {
                width: self.width,
                height: self.height,
            });
        }
        if self.bits() > 64 {
            return Err(ConfigError::CensusTooLarge { bits: self.bits() });
        }
        if usize::from(self.width) > image_width {
            return Err(ConfigError::WindowWiderThanImage {
                window: self.width,
                width: image_width,
            });
        }
        Ok(())
    }

    /// The (dy, dx) pairs compared for bit 0, 1, ...: bit set when pixel `a` < pixel `b`.
    pub fn comparisons(&self) -> impl Iterator<Item = ((i32, i32), (i32, i32))> + '_ {
        let (hw, hh) = (self.half_width() as i32, self.half_height() as i32);
        let w = i32::from(self.width);
        let n = i32::from(self.width) * i32::from(self.height);
        let symmetric = self.symmetric;
        (0..n)
            .filter(move |&i| if symmetric { i < n / 2 } else { i != n / 2 })
            .map(move |i| {
                let a = (i / w - hh, i % w - hw);
                let b = if symmetric { (-a.0, -a.1) } else { (0, 0) };
                (a, b)
            })
    }
}

/// A census bit string.
pub trait Word: bytemuck::Pod + Default + core::ops::BitOr<Output = Self> {
    /// `true` as a one in bit position `bit`.
    fn bit(set: bool, bit: u32) -> Self;
    /// Hamming distance between two words.
    fn distance(self, other: Self) -> u8;
    /// The word's bits `shift .. shift + 8`.
    fn byte(self, shift: u32) -> u8;
    /// The costs `distance(right[j]) + ad.term(px.0, px.1[j])` of the first entries of `out` in
    /// the target's lanes, where it has a form for this word; how many it wrote (a multiple of
    /// 4), 0 where it has none.
    fn lane_costs(self, right: &[Self], px: (u8, &[u8]), ad: AbsDiff, out: &mut [u8]) -> usize {
        let _ = (right, px, ad, out);
        0
    }
}

impl Word for u32 {
    #[inline(always)]
    fn bit(set: bool, bit: u32) -> Self {
        u32::from(set) << bit
    }
    #[inline(always)]
    fn distance(self, other: Self) -> u8 {
        (self ^ other).count_ones() as u8
    }
    #[inline(always)]
    fn byte(self, shift: u32) -> u8 {
        self.checked_shr(shift).unwrap_or(0) as u8
    }
    #[inline(always)]
    fn lane_costs(self, right: &[Self], px: (u8, &[u8]), ad: AbsDiff, out: &mut [u8]) -> usize {
        crate::lanes::census_costs(self, right, px, (ad.shift, ad.cap), out)
    }
}

impl Word for u64 {
    #[inline(always)]
    fn bit(set: bool, bit: u32) -> Self {
        u64::from(set) << bit
    }
    #[inline(always)]
    fn distance(self, other: Self) -> u8 {
        (self ^ other).count_ones() as u8
    }
    #[inline(always)]
    fn byte(self, shift: u32) -> u8 {
        self.checked_shr(shift).unwrap_or(0) as u8
    }
}

/// One row of census words, narrow or wide depending on the window.
pub enum Words<'a> {
    /// Up to 32 comparison bits.
    Narrow(&'a mut [u32]),
    /// 33 to 64 comparison bits.
    Wide(&'a mut [u64]),
}

impl<'a> Words<'a> {
    fn new(cfg: &CensusConfig, width: usize, carver: &mut Carver<'a>) -> Result<Self, ConfigError> {
        Ok(if cfg.bits() <= 32 {
            Words::Narrow(carver.take(width)?)
        } else {
            Words::Wide(carver.take(width)?)
        })
    }

    /// Byte `shift / 8` of each word into `out`, in order.
    fn split<'o>(&self, shift: u32, out: impl Iterator<Item = &'o mut u8>) {
        match self {
            Words::Narrow(w) => split(w, shift, out),
            Words::Wide(w) => split(w, shift, out),
        }
    }

    /// The word of pixel `x` widened to 64 bits, if `x` is inside the row.
    pub fn get(&self, x: usize) -> Option<u64> {
        match self {
            Words::Narrow(w) => w.get(x).map(|&v| u64::from(v)),
            Words::Wide(w) => w.get(x).copied(),
        }
    }
}

/// Census stage: a ring of `height` padded pixel rows per image and one word row per image.
///
/// The census row of image row `y` is ready once row `y + half_height` has arrived
/// (or the frame has ended). The right image's words are stored in reverse pixel order, so
/// that the cost of one left pixel over increasing disparity reads consecutive words.
pub struct Census<'a> {
    cfg: CensusConfig,
    width: usize,
    left_rows: &'a mut [u8],
    right_rows: &'a mut [u8],
    /// Ring slot of the newest row.
    head: usize,
    /// Rows pushed this frame, counting replicated rows at the end of the frame.
    pushed: u32,
    /// Real rows received this frame.
    received: u32,
    /// Census rows produced this frame.
    produced: u32,
    /// Left census words, in pixel order.
    pub left: Words<'a>,
    /// Right census words, in reverse pixel order.
    pub right_reversed: Words<'a>,
    /// Right image row of the current census row, in reverse pixel order.
    right_pixels_reversed: &'a mut [u8],
    /// Narrow right words split into byte planes (plane `k` holds bits `8k..8k + 8`), reverse
    /// pixel order: byte-wise Hamming distances vectorise far better than 32-bit ones.
    right_planes: &'a mut [u8],
}

impl<'a> Census<'a> {
    /// Build the stage for `width`-pixel rows, taking its buffers from `carver`.
    pub fn new(
        cfg: CensusConfig,
        width: usize,
        carver: &mut Carver<'a>,
    ) -> Result<Self, ConfigError> {
        cfg.validate(width)?;
        let stride = width + 2 * cfg.half_width();
        let rows = stride * usize::from(cfg.height);
        Ok(Self {
            cfg,
            width,
            left_rows: carver.take(rows)?,
            right_rows: carver.take(rows)?,
            head: 0,
            pushed: 0,
            received: 0,
            produced: 0,
            left: Words::new(&cfg, width, carver)?,
            right_reversed: Words::new(&cfg, width, carver)?,
            right_pixels_reversed: carver.take(width)?,
            right_planes: carver.take(if cfg.bits() <= 32 {
                planes(cfg.bits()) * width
            } else {
                0
            })?,
        })
    }

    fn stride(&self) -> usize {
        self.width + 2 * self.cfg.half_width()
    }

    /// Forget the frame in progress.
    pub fn reset(&mut self) {
        self.head = 0;
        self.pushed = 0;
        self.received = 0;
        self.produced = 0;
    }

    /// Rows received this frame for which no census row has been produced yet.
    pub fn pending(&self) -> u32 {
        self.received - self.produced
    }

    /// Push one row of each image (length = width, checked by the pipeline).
    /// Returns the image row whose census words are now in `left` / `right_reversed`.
    pub fn push(&mut self, left: &[u8], right: &[u8]) -> Option<u32> {
        let (stride, hw) = (self.stride(), self.cfg.half_width());
        if self.pushed == 0 {
            // Top border: the ring starts as copies of the first row.
            for slot in 0..usize::from(self.cfg.height) {
                write_padded(slot_mut(self.left_rows, stride, slot), left, hw);
                write_padded(slot_mut(self.right_rows, stride, slot), right, hw);
            }
        } else {
            self.head = (self.head + 1) % usize::from(self.cfg.height);
            write_padded(slot_mut(self.left_rows, stride, self.head), left, hw);
            write_padded(slot_mut(self.right_rows, stride, self.head), right, hw);
        }
        self.pushed += 1;
        self.received += 1;
        self.emit()
    }

    /// At the end of a frame: replicate the last row until one more census row is produced.
    /// Returns `None` when every received row has its census row.
    pub fn flush(&mut self) -> Option<u32> {
        while self.pending() > 0 {
            let height = usize::from(self.cfg.height);
            let newest = self.head;
            self.head = (self.head + 1) % height;
            copy_slot(self.left_rows, self.stride(), newest, self.head);
            copy_slot(self.right_rows, self.stride(), newest, self.head);
            self.pushed += 1;
            if let Some(row) = self.emit() {
                return Some(row);
            }
        }
        None
    }

    /// The left image row whose census words are current (without padding).
    pub fn centre_row(&self) -> &[u8] {
        let (height, hh, hw) = (
            usize::from(self.cfg.height),
            self.cfg.half_height(),
            self.cfg.half_width(),
        );
        let slot = (self.head + height - hh) % height;
        pixels(self.left_rows, self.stride(), slot, hw, self.width)
    }

    fn emit(&mut self) -> Option<u32> {
        let centre = self.pushed.checked_sub(1 + self.cfg.half_height() as u32)?;
        if centre >= self.received {
            return None;
        }
        let stride = self.stride();
        let (height, head) = (usize::from(self.cfg.height), self.head);
        let hh = self.cfg.half_height();
        // Slot of image row `centre + dy`; the newest row is `centre + hh`.
        let slot = |dy: i32| (head + height - hh).wrapping_add_signed(dy as isize) % height;
        // `right_planes` is free until the right view's planes are split below: the byte-plane
        // transform uses it for both views first.
        let scratch = &mut *self.right_planes;
        for (rows, words) in [
            (&*self.left_rows, &mut self.left),
            (&*self.right_rows, &mut self.right_reversed),
        ] {
            match words {
                Words::Narrow(w) if crate::BLOCKS || crate::lanes::WORDS => {
                    transform_planes(&self.cfg, rows, stride, &slot, self.width, scratch, w)
                }
                _ => transform(&self.cfg, rows, stride, slot, self.width, words),
            }
        }
        let right = pixels(
            self.right_rows,
            stride,
            slot(0),
            self.cfg.half_width(),
            self.width,
        );
        for (dst, &src) in self
            .right_pixels_reversed
            .iter_mut()
            .zip(right.iter().rev())
        {
            *dst = src;
        }
        match &mut self.right_reversed {
            Words::Narrow(w) => {
                w.reverse();
                split_planes(w, self.right_planes);
            }
            Words::Wide(w) => w.reverse(),
        }
        self.produced += 1;
        Some(centre)
    }
}

fn slot_mut(rows: &mut [u8], stride: usize, slot: usize) -> &mut [u8] {
    rows.chunks_exact_mut(stride).nth(slot).unwrap_or_default()
}

fn slot_ref(rows: &[u8], stride: usize, slot: usize) -> &[u8] {
    rows.chunks_exact(stride).nth(slot).unwrap_or_default()
}

fn copy_slot(rows: &mut [u8], stride: usize, from: usize, to: usize) {
    if from != to {
        rows.copy_within(from * stride..(from + 1) * stride, to * stride);
    }
}

/// Copy `row` into `dst` with `pad` replicated edge pixels on each side.
fn write_padded(dst: &mut [u8], row: &[u8], pad: usize) {
    let (first, last) = (row.first().copied(), row.last().copied());
    let (head, rest) = dst.split_at_mut(pad.min(dst.len()));
    head.fill(first.unwrap_or(0));
    let n = row.len().min(rest.len());
    let (body, tail) = rest.split_at_mut(n);
    body.copy_from_slice(row.get(..n).unwrap_or_default());
    tail.fill(last.unwrap_or(0));
}

fn transform(
    cfg: &CensusConfig,
    rows: &[u8],
    stride: usize,
    slot: impl Fn(i32) -> usize,
    width: usize,
    words: &mut Words<'_>,
) {
    match words {
        Words::Narrow(w) => transform_into(cfg, rows, stride, &slot, width, w),
        Words::Wide(w) => transform_into(cfg, rows, stride, &slot, width, w),
    }
}

fn transform_into<W: Word>(
    cfg: &CensusConfig,
    rows: &[u8],
    stride: usize,
    slot: &impl Fn(i32) -> usize,
    width: usize,
    words: &mut [W],
) {
    words.fill(W::default());
    for (bit, pa, pb) in compared_rows(cfg, rows, stride, slot, width) {
        for ((w, &pa), &pb) in words.iter_mut().zip(pa).zip(pb) {
            *w = *w | W::bit(pa < pb, bit as u32);
        }
    }
}

/// [`transform_into`] for words of up to 32 bits through byte planes: each comparison sets one
/// bit of one byte per pixel, 32 pixels to a 256-bit vector instead of 8, then the planes are
/// joined into words. `planes` holds `ceil(bits / 8)` planes of `width` bytes; the same bits
/// come out.
fn transform_planes(
    cfg: &CensusConfig,
    rows: &[u8],
    stride: usize,
    slot: &impl Fn(i32) -> usize,
    width: usize,
    planes: &mut [u8],
    words: &mut [u32],
) {
    let count = planes.len().checked_div(width).unwrap_or(0);
    if count * 8 < cfg.bits() as usize || width == 0 {
        return transform_into(cfg, rows, stride, slot, width, words);
    }
    planes.fill(0);
    for (bit, pa, pb) in compared_rows(cfg, rows, stride, slot, width) {
        let plane = planes
            .chunks_exact_mut(width)
            .nth(bit / 8)
            .unwrap_or_default();
        let mask = 1u8 << (bit % 8);
        let done = crate::lanes::census_plane(plane, pa, pb, mask);
        let rest = plane.get_mut(done..).unwrap_or_default();
        let (pa, pb) = (
            crate::storage::tail(pa, done),
            crate::storage::tail(pb, done),
        );
        for ((p, &pa), &pb) in rest.iter_mut().zip(pa).zip(pb) {
            *p |= mask & 0u8.wrapping_sub(u8::from(pa < pb));
        }
    }
    words.fill(0);
    for (k, plane) in planes.chunks_exact(width).enumerate() {
        for (w, &p) in words.iter_mut().zip(plane) {
            *w |= u32::from(p) << (8 * k);
        }
    }
}

/// Each comparison of the window as `(bit, a, b)`: the row of pixels on each side of it.
fn compared_rows<'r>(
    cfg: &'r CensusConfig,
    rows: &'r [u8],
    stride: usize,
    slot: &'r impl Fn(i32) -> usize,
    width: usize,
) -> impl Iterator<Item = (usize, &'r [u8], &'r [u8])> + 'r {
    let hw = cfg.half_width() as i32;
    cfg.comparisons().enumerate().map(move |(bit, (a, b))| {
        let pa = pixels(rows, stride, slot(a.0), (hw + a.1) as usize, width);
        let pb = pixels(rows, stride, slot(b.0), (hw + b.1) as usize, width);
        (bit, pa, pb)
    })
}

fn pixels(rows: &[u8], stride: usize, slot: usize, start: usize, width: usize) -> &[u8] {
    slot_ref(rows, stride, slot)
        .get(start..start + width)
        .unwrap_or_default()
}

/// The truncated absolute intensity difference added to the Hamming cost (AD-Census):
/// `min(|left - right| >> shift, cap)`. It separates matches that census alone ties, in
/// textureless areas and at edges. `cap = 0` switches it off.
///
/// ```
/// use weldstereo_core::census::AbsDiff;
/// let ad = AbsDiff { shift: 1, cap: 8 };
/// assert_eq!(ad.term(100, 107), 3);
/// assert_eq!(ad.term(0, 255), 8);
/// assert_eq!(AbsDiff::OFF.term(0, 255), 0);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AbsDiff {
    /// Right shift of the absolute difference (divides it by `2^shift`), at most 7.
    pub shift: u8,
    /// Largest contribution to the cost.
    pub cap: u8,
}

impl AbsDiff {
    /// No intensity term: the cost is the Hamming distance alone.
    pub const OFF: Self = Self { shift: 0, cap: 0 };

    /// The term for one pair of pixels.
    #[inline(always)]
    pub fn term(self, a: u8, b: u8) -> u8 {
        (a.abs_diff(b) >> self.shift.min(7)).min(self.cap)
    }

    /// Largest matching cost with `bits` census bits, checked to fit a byte.
    pub fn max_cost(self, bits: u32) -> Result<u8, ConfigError> {
        if self.shift > 7 {
            return Err(ConfigError::AbsDiffShift { shift: self.shift });
        }
        u8::try_from(bits + u32::from(self.cap)).map_err(|_| ConfigError::CostTooLarge {
            max: bits + u32::from(self.cap),
        })
    }
}

/// The pixels of one row pair, for the intensity term of the cost.
#[derive(Clone, Copy)]
pub struct RowPixels<'r> {
    /// Left row, in pixel order.
    pub left: &'r [u8],
    /// Right row, in reverse pixel order (as the census stage stores the right words).
    pub right_reversed: &'r [u8],
    /// The intensity term.
    pub ad: AbsDiff,
}

/// Byte planes needed for `bits` comparison bits.
const fn planes(bits: u32) -> usize {
    bits.div_ceil(8) as usize
}

/// Split words into byte planes: plane `k` of `out` (each `words.len()` long) holds byte `k`.
fn split_planes(words: &[u32], out: &mut [u8]) {
    let width = words.len();
    if width == 0 {
        return;
    }
    for (k, plane) in out.chunks_exact_mut(width).enumerate() {
        split(words, 8 * k as u32, plane.iter_mut());
    }
}

/// Byte `shift / 8` of each word into `out`, in order.
fn split<'o, W: Word>(words: &[W], shift: u32, out: impl Iterator<Item = &'o mut u8>) {
    for (p, &v) in out.zip(words) {
        *p = v.byte(shift);
    }
}

/// Cost row: `out[x * num + d]` = Hamming distance between left pixel `x` and right pixel
/// `x - min - d`, plus the intensity term of `pixels`. Disparities whose right pixel lies left of
/// the image get `max_cost`.
///
/// `right_reversed` holds the right words in reverse pixel order, as [`Census`] stores them.
///
/// ```
/// use weldstereo_core::census::{match_costs, AbsDiff, RowPixels};
/// let left = [0b1111u32, 0b0000, 0b0011];
/// let right_reversed = [0b0011u32, 0b1111, 0b0001]; // right pixels 2, 1, 0 reversed
/// let ad = AbsDiff { shift: 1, cap: 8 };
/// let px = RowPixels { left: &[10, 10, 10], right_reversed: &[10, 10, 14], ad };
/// let mut out = [0u8; 6];
/// match_costs(&left, &right_reversed, px, 0, 2, 40, &mut out);
/// assert_eq!(out, [3 + 2, 40, 4, 1 + 2, 0, 2]);
/// ```
pub fn match_costs<W: Word>(
    left: &[W],
    right_reversed: &[W],
    pixels: RowPixels<'_>,
    min: u16,
    num: u16,
    max_cost: u8,
    out: &mut [u8],
) {
    match_costs_from(left, right_reversed, pixels, (min, num, max_cost), 0, out);
}

/// [`match_costs`] of the pixels from `first` on that `out` holds.
fn match_costs_from<W: Word>(
    left: &[W],
    right_reversed: &[W],
    pixels: RowPixels<'_>,
    (min, num, max_cost): (u16, u16, u8),
    first: usize,
    out: &mut [u8],
) {
    let ad = pixels.ad;
    cost_row(
        left,
        right_reversed,
        pixels,
        (min, num, max_cost, first),
        out,
        |l, span, head| {
            let right = right_reversed
                .get(span.start..span.start + head.len())
                .unwrap_or_default();
            if right.len() != head.len() {
                return false;
            }
            if ad.cap == 0 {
                distances_blocks(l, right, head);
            } else {
                ad_distances_blocks(l, right, span.left_px, span.right_px, ad, head);
            }
            true
        },
    );
}

/// Where one left pixel's valid disparities find their right pixels.
struct Span<'r> {
    /// Index of disparity 0 in the reversed right rows.
    start: usize,
    /// The left pixel's intensity.
    left_px: u8,
    /// The right intensities of the valid disparities.
    right_px: &'r [u8],
}

/// The per-pixel frame shared by the cost kernels: the valid disparities of each left pixel,
/// `whole_blocks` for lengths that are a multiple of [`LANES`] (it returns `false` to decline),
/// a scalar fallback otherwise, and `max_cost` where the right pixel is off the image. `out`
/// holds the pixels from `first` on.
fn cost_row<W: Word>(
    left: &[W],
    right_reversed: &[W],
    pixels: RowPixels<'_>,
    (min, num, max_cost, first): (u16, u16, u8, usize),
    out: &mut [u8],
    mut whole_blocks: impl FnMut(W, &Span<'_>, &mut [u8]) -> bool,
) {
    let (min, num) = (usize::from(min), usize::from(num));
    let width = left.len();
    let lefts = left.iter().enumerate().skip(first);
    for (costs, (x, &l)) in out.chunks_exact_mut(num.max(1)).zip(lefts) {
        let valid = (x + 1).saturating_sub(min).min(num);
        let start = width - 1 - x + min;
        let (head, tail) = costs.split_at_mut(valid);
        let span = Span {
            start,
            left_px: pixels.left.get(x).copied().unwrap_or(0),
            right_px: pixels
                .right_reversed
                .get(start..start + valid)
                .unwrap_or_default(),
        };
        // Whole blocks first (all of a pixel's disparities but near the left edge), then the
        // scalar rest.
        let blocks = if crate::BLOCKS {
            valid / LANES * LANES
        } else {
            0
        };
        let mut done = 0;
        if let (Some(whole), Some(right_px)) = (head.get_mut(..blocks), span.right_px.get(..blocks))
        {
            let span = Span { right_px, ..span };
            if blocks > 0 && whole_blocks(l, &span, whole) {
                done = blocks;
            }
        }
        if done == 0 {
            let right = right_reversed.get(start..start + valid).unwrap_or_default();
            done = l.lane_costs(right, (span.left_px, span.right_px), pixels.ad, head);
        }
        let right = right_reversed
            .get(start + done..start + valid)
            .unwrap_or_default();
        let (rest, right_px) = (
            head.get_mut(done..).unwrap_or_default(),
            span.right_px.get(done..).unwrap_or_default(),
        );
        for ((c, &r), &p) in rest.iter_mut().zip(right).zip(right_px) {
            *c = l.distance(r) + pixels.ad.term(span.left_px, p);
        }
        if !tail.is_empty() {
            tail.fill(max_cost);
        }
    }
}

/// Hamming distances of `l` to each of `right` (a multiple of [`LANES`] long) into `out`.
#[inline(never)]
fn distances_blocks<W: Word>(l: W, right: &[W], out: &mut [u8]) {
    for (cb, rb) in out.chunks_exact_mut(LANES).zip(right.chunks_exact(LANES)) {
        let (Ok(cb), Ok(rb)) = (
            <&mut [u8; LANES]>::try_from(cb),
            <&[W; LANES]>::try_from(rb),
        ) else {
            break;
        };
        for i in 0..LANES {
            cb[i] = l.distance(rb[i]);
        }
    }
}

/// [`distances_blocks`] plus the intensity term.
#[inline(never)]
fn ad_distances_blocks<W: Word>(l: W, right: &[W], lp: u8, rp: &[u8], ad: AbsDiff, out: &mut [u8]) {
    let (shift, cap) = (ad.shift.min(7), ad.cap);
    let blocks = out
        .chunks_exact_mut(LANES)
        .zip(right.chunks_exact(LANES))
        .zip(rp.chunks_exact(LANES));
    for ((cb, rb), pb) in blocks {
        let (Ok(cb), Ok(rb), Ok(pb)) = (
            <&mut [u8; LANES]>::try_from(cb),
            <&[W; LANES]>::try_from(rb),
            <&[u8; LANES]>::try_from(pb),
        ) else {
            break;
        };
        for i in 0..LANES {
            cb[i] = l.distance(rb[i]) + (lp.abs_diff(pb[i]) >> shift).min(cap);
        }
    }
}

/// [`match_costs`] for narrow words whose right row is also given as byte planes
/// (`right_planes`: `ceil(bits / 8)` planes of `width` bytes, reverse pixel order, plane `k`
/// holding bits `8k..8k + 8`). Same result, computed byte-wise.
///
/// ```
/// use weldstereo_core::census::{match_costs, match_costs_planes, AbsDiff, RowPixels};
/// let left = [0x00_12_34u32, 0x00_ff_00, 0x00_00_01];
/// let right_reversed = [0x00_0f_f0u32, 0x00_12_30, 0x00_00_00];
/// let planes = [0xf0, 0x30, 0x00, 0x0f, 0x12, 0x00]; // two planes of three bytes
/// let px = RowPixels { left: &[9, 9, 9], right_reversed: &[1, 9, 30], ad: AbsDiff { shift: 1, cap: 8 } };
/// let (mut a, mut b) = ([0u8; 6], [0u8; 6]);
/// match_costs(&left, &right_reversed, px, 0, 2, 24, &mut a);
/// match_costs_planes(&left, &right_reversed, &planes, px, 0, 2, 24, &mut b);
/// assert_eq!(a, b);
/// ```
#[allow(clippy::too_many_arguments)]
pub fn match_costs_planes(
    left: &[u32],
    right_reversed: &[u32],
    right_planes: &[u8],
    pixels: RowPixels<'_>,
    min: u16,
    num: u16,
    max_cost: u8,
    out: &mut [u8],
) {
    let words = (left, right_reversed, right_planes);
    match_costs_planes_from(words, pixels, (min, num, max_cost), 0, out);
}

/// [`match_costs_planes`] of the pixels from `first` on that `out` holds.
fn match_costs_planes_from(
    (left, right_reversed, right_planes): (&[u32], &[u32], &[u8]),
    pixels: RowPixels<'_>,
    (min, num, max_cost): (u16, u16, u8),
    first: usize,
    out: &mut [u8],
) {
    let width = left.len();
    let count = right_planes.len().checked_div(width).unwrap_or(0);
    let plane = |k: usize| {
        right_planes
            .get(k * width..(k + 1) * width)
            .unwrap_or_default()
    };
    match count {
        1 => planes_row(
            [plane(0)],
            (left, right_reversed),
            pixels,
            (min, num, max_cost, first),
            out,
        ),
        2 => planes_row(
            [plane(0), plane(1)],
            (left, right_reversed),
            pixels,
            (min, num, max_cost, first),
            out,
        ),
        3 => planes_row(
            [plane(0), plane(1), plane(2)],
            (left, right_reversed),
            pixels,
            (min, num, max_cost, first),
            out,
        ),
        4 => planes_row(
            [plane(0), plane(1), plane(2), plane(3)],
            (left, right_reversed),
            pixels,
            (min, num, max_cost, first),
            out,
        ),
        _ => match_costs_from(
            left,
            right_reversed,
            pixels,
            (min, num, max_cost),
            first,
            out,
        ),
    }
}

/// The costs of the pixels from `first` on that `out` holds, from the byte planes.
fn planes_row<const P: usize>(
    planes: [&[u8]; P],
    (left, right_reversed): (&[u32], &[u32]),
    pixels: RowPixels<'_>,
    (min, num, max_cost, first): (u16, u16, u8, usize),
    out: &mut [u8],
) {
    // Pixels whose every disparity lands in the image take whole blocks of 32 costs in one
    // tight loop; the left edge's the general frame.
    let (n, width) = (usize::from(num), left.len());
    let edge = (usize::from(min) + n).saturating_sub(1).min(width);
    let fits = |v: &[u8]| v.len() >= width;
    let tight = crate::BLOCKS
        && n >= 2 * LANES
        && planes.iter().all(|p| fits(p))
        && fits(pixels.left)
        && fits(pixels.right_reversed);
    // The edge's pixels among those `out` holds come first, then the interior's.
    let from = edge.max(first);
    let (out, interior) = if tight {
        out.split_at_mut(((from - first) * n).min(out.len()))
    } else {
        (out, &mut [][..])
    };
    interior_costs(planes, left, pixels, (usize::from(min), n, from), interior);
    let ad = pixels.ad;
    cost_row(
        left,
        right_reversed,
        pixels,
        (min, num, max_cost, first),
        out,
        |l, span, head| {
            let slices = planes.map(|p| {
                p.get(span.start..span.start + head.len())
                    .unwrap_or_default()
            });
            if slices.iter().any(|p| p.len() != head.len()) {
                return false;
            }
            let bytes = core::array::from_fn(|k| (l >> (8 * k)) as u8);
            plane_distances_blocks(bytes, slices, span.left_px, span.right_px, ad, head);
            true
        },
    );
}

/// The costs of interior pixels from `from` on (at least `min + n - 1`, so that each has all
/// `n` disparities in the image) into `out`. Pixel `x` reads the `n`-long window of the
/// reversed right rows that starts at `width - 1 - x + min`, so the windows run back from the
/// far end; every slice the blocks read is `n` long, which lets the compiler drop the
/// per-block checks.
fn interior_costs<const P: usize>(
    planes: [&[u8]; P],
    left: &[u32],
    pixels: RowPixels<'_>,
    (min, n, from): (usize, usize, usize),
    out: &mut [u8],
) {
    let width = left.len();
    let lefts = left.iter().zip(pixels.left).skip(from);
    let rows = out.chunks_exact_mut(n.max(1)).zip(lefts);
    for (i, (costs, (&l, &lp))) in rows.enumerate() {
        let start = (width + min).saturating_sub(from + i + 1).max(min);
        let Some(rp) = pixels.right_reversed.get(start..start + n) else {
            return;
        };
        let mut at = [rp; P];
        for (a, p) in at.iter_mut().zip(planes) {
            match p.get(start..start + n) {
                Some(w) => *a = w,
                None => return,
            }
        }
        let bytes: [u8; P] = core::array::from_fn(|k| (l >> (8 * k)) as u8);
        pixel_costs(bytes, at, lp, rp, pixels.ad, costs);
    }
}

/// One pixel's `out.len()` (at least 32) costs in blocks of 32, the last block ending at the
/// end (it recomputes some costs, to the same bits): `planes` and `rp` start at disparity 0
/// and reach at least as far.
#[inline(always)]
fn pixel_costs<const P: usize>(
    l: [u8; P],
    planes: [&[u8]; P],
    lp: u8,
    rp: &[u8],
    ad: AbsDiff,
    out: &mut [u8],
) {
    const B: usize = 2 * LANES;
    let n = out.len();
    let mut next = 0;
    while next < n {
        let at = next.min(n.saturating_sub(B));
        next = at + B;
        pixel_block::<P, B>(l, planes, lp, rp, ad, at, out);
    }
}

/// The `B` costs of [`pixel_costs`] and [`plane_distances`] from disparity `at`.
#[inline(always)]
fn pixel_block<const P: usize, const B: usize>(
    l: [u8; P],
    planes: [&[u8]; P],
    lp: u8,
    rp: &[u8],
    ad: AbsDiff,
    at: usize,
    out: &mut [u8],
) {
    let (shift, cap) = (ad.shift.min(7), ad.cap);
    let (Some(o), Some(r)) = (
        out.get_mut(at..at + B)
            .and_then(|b| b.first_chunk_mut::<B>()),
        block::<B>(rp, at),
    ) else {
        return;
    };
    let mut h = [0u8; B];
    for (k, plane) in planes.iter().enumerate() {
        let Some(b) = block::<B>(plane, at) else {
            return;
        };
        for i in 0..B {
            h[i] += (l[k] ^ b[i]).count_ones() as u8;
        }
    }
    for i in 0..B {
        o[i] = h[i] + ((lp.max(r[i]) - lp.min(r[i])) >> shift).min(cap);
    }
}

/// The `B` bytes of `v` from `at`.
#[inline(always)]
fn block<const B: usize>(v: &[u8], at: usize) -> Option<&[u8; B]> {
    v.get(at..at + B).and_then(|b| b.first_chunk::<B>())
}

/// Byte-plane Hamming distances plus the intensity term over whole blocks; every slice is
/// `out.len()` long.
#[inline(always)]
fn plane_distances_blocks<const P: usize>(
    l: [u8; P],
    planes: [&[u8]; P],
    lp: u8,
    rp: &[u8],
    ad: AbsDiff,
    out: &mut [u8],
) {
    let mut n = out.len().min(rp.len());
    for p in planes {
        n = n.min(p.len());
    }
    // Double blocks fill a 256-bit vector of bytes; a single block finishes the row.
    let wide = n / (2 * LANES) * (2 * LANES);
    let (o, o_rest) = out.split_at_mut(n).0.split_at_mut(wide);
    let (r, r_rest) = rp.split_at(n).0.split_at(wide);
    let p = planes.map(|p| p.split_at(n).0.split_at(wide));
    plane_distances::<P, { 2 * LANES }>(l, p.map(|p| p.0), lp, r, ad, o);
    plane_distances::<P, LANES>(l, p.map(|p| p.1), lp, r_rest, ad, o_rest);
}

/// [`plane_distances_blocks`] in blocks of `B` bytes; every slice is `out.len()` long.
#[inline(always)]
fn plane_distances<const P: usize, const B: usize>(
    l: [u8; P],
    planes: [&[u8]; P],
    lp: u8,
    rp: &[u8],
    ad: AbsDiff,
    out: &mut [u8],
) {
    for at in (0..out.len() / B * B).step_by(B) {
        pixel_block::<P, B>(l, planes, lp, rp, ad, at, out);
    }
}

/// [`match_costs`] on the census stage's current rows, with the intensity term `ad`.
pub fn match_census_costs(census: &Census<'_>, ad: AbsDiff, min: u16, num: u16, out: &mut [u8]) {
    match_census_costs_from(census, ad, (min, num), 0, out);
}

/// [`match_census_costs`] of the pixels from `first` on that `out` holds (`out.len() / num`
/// of them): the same bits as those pixels' part of the whole row's costs.
///
/// ```
/// use weldstereo_core::census::{match_census_costs, match_census_costs_from, AbsDiff, Census, CensusConfig};
/// use weldstereo_core::storage::Carver;
/// let (w, n) = (40usize, 8u16);
/// let mut storage = [0u64; 512];
/// let mut carver = Carver::new(&mut storage);
/// let mut census = Census::new(CensusConfig::new(5, 5, false), w, &mut carver).unwrap();
/// let row = |y: usize| (0..w).map(|x| ((x * 37 + y * 11) % 251) as u8).collect::<Vec<_>>();
/// let mut y = 0;
/// while census.push(&row(y), &row(y + 1)).is_none() { y += 1; }
/// let ad = AbsDiff { shift: 2, cap: 4 };
/// let mut whole = vec![0u8; w * 8];
/// match_census_costs(&census, ad, 0, n, &mut whole);
/// let mut part = vec![0u8; 12 * 8];
/// match_census_costs_from(&census, ad, (0, n), 5, &mut part);
/// assert_eq!(part, whole[5 * 8..17 * 8]);
/// ```
pub fn match_census_costs_from(
    census: &Census<'_>,
    ad: AbsDiff,
    (min, num): (u16, u16),
    first: usize,
    out: &mut [u8],
) {
    let bits = census.cfg.bits();
    let max_cost = ad.max_cost(bits).unwrap_or(u8::MAX);
    let pixels = RowPixels {
        left: census.centre_row(),
        right_reversed: census.right_pixels_reversed,
        ad,
    };
    match (&census.left, &census.right_reversed) {
        (Words::Narrow(l), Words::Narrow(r)) => {
            let words = (&**l, &**r, &*census.right_planes);
            match_costs_planes_from(words, pixels, (min, num, max_cost), first, out)
        }
        (Words::Wide(l), Words::Wide(r)) => {
            match_costs_from(l, r, pixels, (min, num, max_cost), first, out)
        }
        _ => out.fill(max_cost),
    }
}

/// The census stage's current rows as byte planes in pixel order (plane `k` holds bits
/// `8k..8k + 8` of every word), for cost rows laid out by disparity
/// ([`match_costs_by_disparity`]): one disparity's costs then read both views' planes as two
/// contiguous runs of pixels.
///
/// Memory: `2 * ceil(bits / 8) + 1` bytes per pixel.
pub struct PixelPlanes<'a> {
    width: usize,
    count: usize,
    left: &'a mut [u8],
    right: &'a mut [u8],
    right_pixels: &'a mut [u8],
}

impl<'a> PixelPlanes<'a> {
    /// Planes for `width`-pixel rows of census `cfg`, taking the buffers from `carver`.
    ///
    /// ```
    /// use weldstereo_core::census::{CensusConfig, PixelPlanes};
    /// use weldstereo_core::storage::Carver;
    /// let mut storage = [0u64; 16];
    /// let mut carver = Carver::new(&mut storage);
    /// // 13 bits: two planes per view (40 bytes each) and the right pixels (20 bytes).
    /// assert!(PixelPlanes::new(&CensusConfig::new(9, 3, true), 20, &mut carver).is_ok());
    /// assert_eq!(carver.used(), 5 + 5 + 3);
    /// ```
    pub fn new(
        cfg: &CensusConfig,
        width: usize,
        carver: &mut Carver<'a>,
    ) -> Result<Self, ConfigError> {
        let count = planes(cfg.bits());
        Ok(Self {
            width,
            count,
            left: carver.take(count * width)?,
            right: carver.take(count * width)?,
            right_pixels: carver.take(width)?,
        })
    }

    /// Split the census stage's current words (and copy its right pixel row) into the planes.
    pub fn fill(&mut self, census: &Census<'_>) {
        let w = self.width;
        for k in 0..self.count {
            let shift = 8 * k as u32;
            let range = k * w..(k + 1) * w;
            let (Some(left), Some(right)) =
                (self.left.get_mut(range.clone()), self.right.get_mut(range))
            else {
                return;
            };
            census.left.split(shift, left.iter_mut());
            // The right words are reversed; the planes are in pixel order.
            census.right_reversed.split(shift, right.iter_mut().rev());
        }
        let reversed = census.right_pixels_reversed.iter().rev();
        for (p, &v) in self.right_pixels.iter_mut().zip(reversed) {
            *p = v;
        }
    }

    fn plane(planes: &[u8], width: usize, k: usize) -> &[u8] {
        planes.get(k * width..(k + 1) * width).unwrap_or_default()
    }
}

/// Cost rows laid out by disparity: `out[d * width + x]` is the Hamming distance between left
/// pixel `x` and right pixel `x - min - d`, plus the intensity term; disparities whose right
/// pixel lies left of the image get `max_cost`. The same costs as [`match_costs`], transposed.
///
/// `left_pixels` is the left image row the planes were made from.
///
/// ```
/// use weldstereo_core::census::{match_costs_by_disparity, AbsDiff, Census, CensusConfig, PixelPlanes};
/// use weldstereo_core::storage::Carver;
/// let cfg = CensusConfig::new(3, 1, false);
/// let mut storage = [0u64; 64];
/// let mut carver = Carver::new(&mut storage);
/// let mut census = Census::new(cfg, 4, &mut carver).unwrap();
/// let mut planes = PixelPlanes::new(&cfg, 4, &mut carver).unwrap();
/// let (left, right) = ([10u8, 50, 20, 60], [50u8, 20, 60, 60]); // shifted by one pixel
/// assert_eq!(census.push(&left, &right), Some(0));
/// planes.fill(&census);
/// let mut out = [0u8; 8];
/// let ad = AbsDiff { shift: 0, cap: 0 };
/// match_costs_by_disparity(&planes, census.centre_row(), ad, 0, 2, 9, &mut out);
/// // At disparity 1, pixel 0 has no right pixel and pixels 2 and 3 match exactly.
/// assert_eq!((out[4], out[6], out[7]), (9, 0, 0));
/// ```
pub fn match_costs_by_disparity(
    planes: &PixelPlanes<'_>,
    left_pixels: &[u8],
    ad: AbsDiff,
    min: u16,
    num: u16,
    max_cost: u8,
    out: &mut [u8],
) {
    let w = planes.width;
    for (d, row) in out
        .chunks_exact_mut(w.max(1))
        .take(usize::from(num))
        .enumerate()
    {
        let start = (usize::from(min) + d).min(w);
        let (off, on) = row.split_at_mut(start);
        off.fill(max_cost);
        let n = on.len();
        let runs = Runs {
            left_px: left_pixels.get(start..).unwrap_or_default(),
            right_px: planes.right_pixels.get(..n).unwrap_or_default(),
            ad,
        };
        let l = |k| {
            PixelPlanes::plane(planes.left, w, k)
                .get(start..)
                .unwrap_or_default()
        };
        let r = |k| {
            PixelPlanes::plane(planes.right, w, k)
                .get(..n)
                .unwrap_or_default()
        };
        match planes.count {
            1 => runs.costs::<1>(from_fn(l), from_fn(r), on),
            2 => runs.costs::<2>(from_fn(l), from_fn(r), on),
            3 => runs.costs::<3>(from_fn(l), from_fn(r), on),
            4 => runs.costs::<4>(from_fn(l), from_fn(r), on),
            5 => runs.costs::<5>(from_fn(l), from_fn(r), on),
            6 => runs.costs::<6>(from_fn(l), from_fn(r), on),
            7 => runs.costs::<7>(from_fn(l), from_fn(r), on),
            _ => runs.costs::<8>(from_fn(l), from_fn(r), on),
        }
    }
}

/// The first `n` entries of `v` (empty when shorter).
fn head(v: &[u8], n: usize) -> &[u8] {
    v.get(..n).unwrap_or_default()
}

/// `v` from `at` (empty past its end).
fn from(v: &[u8], at: usize) -> &[u8] {
    v.get(at..).unwrap_or_default()
}

/// The pixel runs one disparity's costs pair up: left pixels from `min + d`, right pixels from 0.
struct Runs<'r> {
    left_px: &'r [u8],
    right_px: &'r [u8],
    ad: AbsDiff,
}

impl Runs<'_> {
    /// `out[i]` = the distance between left plane bytes `i` and right plane bytes `i`, plus the
    /// intensity term; in blocks of 32 (the last one ending at the end, recomputing some costs
    /// to the same bits), a run shorter than a block pixel by pixel.
    fn costs<const P: usize>(&self, left: [&[u8]; P], right: [&[u8]; P], out: &mut [u8]) {
        const B: usize = 2 * LANES;
        let n = out.len();
        let short = |v: &[u8]| v.len() < n;
        if left.iter().chain(&right).any(|v| short(v))
            || short(self.left_px)
            || short(self.right_px)
        {
            return;
        }
        if let ([l0, l1], [r0, r1]) = (left.as_slice(), right.as_slice()) {
            if n >= B {
                self.costs2((l0, l1), (r0, r1), out);
                return;
            }
        }
        if n < B {
            for (i, o) in out.iter_mut().enumerate() {
                let byte = |v: &[u8]| v.get(i).copied().unwrap_or(0);
                let h: u32 = (0..P)
                    .map(|k| (byte(left[k]) ^ byte(right[k])).count_ones())
                    .sum();
                *o = h as u8 + self.ad.term(byte(self.left_px), byte(self.right_px));
            }
            return;
        }
        let mut next = 0;
        while next < n {
            let at = next.min(n - B);
            next = at + B;
            if let Some(o) = out
                .get_mut(at..at + B)
                .and_then(|b| b.first_chunk_mut::<B>())
            {
                *o = self.block::<P, B>(left, right, at);
            }
        }
    }

    /// [`costs`](Self::costs) for two planes (census windows of 9 to 16 bits, the local
    /// mode's), with every slice cut to the run first so that the blocks need no checks; the
    /// last block ends at the end.
    fn costs2(&self, (l0, l1): (&&[u8], &&[u8]), (r0, r1): (&&[u8], &&[u8]), out: &mut [u8]) {
        const B: usize = 2 * LANES;
        let n = out.len();
        let (l0, l1, r0, r1) = (head(l0, n), head(l1, n), head(r0, n), head(r1, n));
        let (lp, rp) = (head(self.left_px, n), head(self.right_px, n));
        let (shift, cap) = (self.ad.shift.min(7), self.ad.cap);
        let kernel =
            |o: &mut [u8], l0: &[u8], l1: &[u8], r0: &[u8], r1: &[u8], lp: &[u8], rp: &[u8]| {
                let cells = o.iter_mut().zip(l0.iter().zip(l1)).zip(r0.iter().zip(r1));
                for (((o, (&a0, &a1)), (&b0, &b1)), (&x, &y)) in cells.zip(lp.iter().zip(rp)) {
                    let h = (a0 ^ b0).count_ones() + (a1 ^ b1).count_ones();
                    *o = h as u8 + ((x.max(y) - x.min(y)) >> shift).min(cap);
                }
            };
        let blocks = out
            .chunks_exact_mut(B)
            .zip(l0.chunks_exact(B).zip(l1.chunks_exact(B)))
            .zip(r0.chunks_exact(B).zip(r1.chunks_exact(B)))
            .zip(lp.chunks_exact(B).zip(rp.chunks_exact(B)));
        for (((o, (a0, a1)), (b0, b1)), (x, y)) in blocks {
            kernel(o, a0, a1, b0, b1, x, y);
        }
        if !n.is_multiple_of(B) {
            let at = n.saturating_sub(B);
            let o = out.get_mut(at..).unwrap_or_default();
            let (l0, l1, r0, r1) = (from(l0, at), from(l1, at), from(r0, at), from(r1, at));
            kernel(o, l0, l1, r0, r1, from(lp, at), from(rp, at));
        }
    }

    /// The `B` costs from `at` (every slice reaches `at + B`, checked by the caller).
    #[inline(always)]
    fn block<const P: usize, const B: usize>(
        &self,
        left: [&[u8]; P],
        right: [&[u8]; P],
        at: usize,
    ) -> [u8; B] {
        let (shift, cap) = (self.ad.shift.min(7), self.ad.cap);
        let bytes = |v: &[u8]| *block::<B>(v, at).unwrap_or(&[0; B]);
        let (lp, rp) = (bytes(self.left_px), bytes(self.right_px));
        let mut o = [0u8; B];
        for i in 0..B {
            o[i] = ((lp[i].max(rp[i]) - lp[i].min(rp[i])) >> shift).min(cap);
        }
        for k in 0..P {
            let (l, r) = (bytes(left[k]), bytes(right[k]));
            for i in 0..B {
                o[i] += (l[i] ^ r[i]).count_ones() as u8;
            }
        }
        o
    }
}

/// The census costs' and transform's word forms (`lanes::words`: DSP instructions on ARMv7E-M,
/// plain integer arithmetic elsewhere) against the scalar forms on `rounds` random pixels
/// (random words, up to 130 disparities, every shift, caps up to 223; one comparison of
/// random pixels into a random plane); `Err` gives the first round that differs.
pub(crate) fn lanes_agree(seed: u32, rounds: usize) -> Result<(), usize> {
    const MAX: usize = 130;
    let mut next = crate::selftest::xorshift(seed);
    for round in 0..rounds {
        let n = next() as usize % (MAX + 1);
        let l = next();
        let (mut right, mut px) = ([0u32; MAX], [0u8; MAX]);
        for (r, p) in right.iter_mut().zip(px.iter_mut()) {
            *r = next();
            *p = next() as u8;
        }
        let ad = AbsDiff {
            shift: (next() % 8) as u8,
            cap: (next() % 224) as u8,
        };
        let lp = next() as u8;
        let (mut a, mut b) = ([0u8; MAX], [0u8; MAX]);
        let m = crate::lanes::words::census_costs(
            l,
            &right[..n],
            (lp, &px[..n]),
            (ad.shift, ad.cap),
            &mut a[..n],
        );
        for ((c, &r), &p) in b.iter_mut().zip(&right).zip(&px).take(m) {
            *c = l.distance(r) + ad.term(lp, p);
        }
        // One comparison of the transform: `px` against `a` (the costs, as bytes), into a plane.
        let (mut plane, mut want) = ([0u8; MAX], [0u8; MAX]);
        for (p, w) in plane.iter_mut().zip(want.iter_mut()) {
            *p = next() as u8;
            *w = *p;
        }
        let mask = 1u8 << (next() % 8);
        let done = crate::lanes::words::census_plane(&mut plane[..n], &px[..n], &a[..n], mask);
        for ((w, &p), &c) in want.iter_mut().zip(&px).zip(&a).take(done) {
            *w |= mask & 0u8.wrapping_sub(u8::from(p < c));
        }
        if m != n / 4 * 4 || a != b || done != m || plane != want {
            return Err(round);
        }
    }
    Ok(())
}

#[cfg(test)]
mod lane_tests {
    /// The census costs' and transform's word forms this target has (here the portable ones)
    /// against the scalar forms.
    #[test]
    fn the_word_form_gives_the_scalar_bits() {
        for seed in [1, 0x5eed, 0xdead_beef] {
            assert_eq!(super::lanes_agree(seed, 3000), Ok(()), "seed {seed:#x}");
        }
    }
}
