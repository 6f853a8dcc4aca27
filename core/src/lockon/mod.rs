//! Plate lock-on: find the plate's disparity plane without a hand-set disparity range.
//!
//! Rectified rows are reduced by a `factor` (block means; a block with an invalid or glaring
//! pixel is invalid) and matched by a small coarse matcher searching `disparities` coarse pixels
//! from a window offset the caller picks with [`LockOn::start`] (full-resolution px, any sign:
//! the right row is shifted so the coarse matcher only sees non-negative disparities). Valid
//! coarse disparities are kept as samples (thinned uniformly when the buffer fills), and
//! [`LockOn::finish`] fits the plate's plane `d = a u + b v + c` in full-resolution pixels
//! robustly, so a bead or a pool on the plate does not pull it. The caller sweeps windows over
//! the working-distance range and keeps the plane with the most support.
//!
//! [`survey`] then looks around the lock for a lap joint's second plate.

use crate::aggregate::Aggregation;
use crate::disparity::{INVALID, SUBPIXEL_SCALE};
use crate::error::{ConfigError, RowError};
use crate::geometry::{fit_plane_robust, Plane};
use crate::pipeline::{StereoConfig, StereoMatcher};
use crate::storage::Carver;

pub mod survey;

/// Shape of the lock-on search.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LockOnConfig {
    /// Rectified width, px.
    pub width: usize,
    /// Reduction factor (rows and columns).
    pub factor: usize,
    /// Coarse disparities searched per window.
    pub disparities: u16,
    /// Samples kept for the fit.
    pub samples: usize,
    /// Grey level from which a pixel counts as glare (arc, specular pool) and is ignored.
    pub glare: u8,
    /// Smallest grey-level step between a coarse pixel and one of its left, right and upper
    /// neighbours for it to count as textured. A window whose coarse image is less than a tenth
    /// textured finds no plate: on a featureless frame (a covered lens, the arc out) every
    /// disparity matches equally well, and the matcher's paths carry a disparity in from the
    /// image's borders that no texture supports.
    pub min_texture: u8,
}

impl LockOnConfig {
    /// Defaults for a `width`-px image: factor 4, 48 coarse disparities (192 px per window),
    /// 2048 samples, glare from 250, texture from a step of 1 grey level.
    ///
    /// ```
    /// use weldstereo_core::lockon::LockOnConfig;
    /// let cfg = LockOnConfig::new(640);
    /// assert!(cfg.working_memory_words().unwrap() * 8 < 128 * 1024);
    /// ```
    pub const fn new(width: usize) -> Self {
        Self {
            width,
            factor: 4,
            disparities: 48,
            samples: 2048,
            glare: 250,
            min_texture: 1,
        }
    }

    fn coarse_width(&self) -> usize {
        self.width / self.factor.max(1)
    }

    fn matcher(&self) -> StereoConfig {
        let mut m = StereoConfig::new(self.coarse_width(), self.disparities);
        // Four causal paths: with the path from the right the weld profiles of the tuning
        // seeds came out worse (bead width within 0.3 mm: 83% of frames against 87%).
        if let Aggregation::Sgm { from_right, .. } = &mut m.aggregation {
            *from_right = false;
        }
        m.validity = true;
        // The plate is fitted to matched points only.
        m.fill_occlusions = false;
        m
    }

    /// Exact storage [`LockOn::new`] needs, in `u64` words.
    pub fn working_memory_words(&self) -> Result<usize, ConfigError> {
        let mut c = Carver::counting();
        Parts::new(self, &mut c)?;
        Ok(c.used())
    }
}

struct Parts<'a> {
    /// `None` only while sizing (a counting carver hands out no storage).
    matcher: Option<StereoMatcher<'a>>,
    /// Column sums of the block rows so far: left, right.
    sums: &'a mut [u16],
    /// Whether a block column has seen an invalid pixel: left, right.
    bad: &'a mut [u8],
    /// Coarse rows: left, right pixels, then left, right validity.
    rows: &'a mut [u8],
    /// The coarse left row before, for the texture test.
    above: &'a mut [u8],
    out: &'a mut [u16],
    samples: &'a mut [f32],
}

impl<'a> Parts<'a> {
    fn new(cfg: &LockOnConfig, carver: &mut Carver<'a>) -> Result<Self, ConfigError> {
        if cfg.factor == 0 || cfg.factor > 16 {
            return Err(ConfigError::LockOnFactor { factor: cfg.factor });
        }
        let m = cfg.matcher();
        let words = m.working_memory_words()?;
        let storage = carver.take::<u64>(words)?;
        let wc = cfg.coarse_width();
        let matcher = if storage.len() == words {
            Some(StereoMatcher::new(m, storage)?)
        } else {
            None
        };
        Ok(Self {
            matcher,
            sums: carver.take(2 * wc)?,
            bad: carver.take(2 * wc)?,
            rows: carver.take(4 * wc)?,
            above: carver.take(wc)?,
            out: carver.take(wc)?,
            samples: carver.take(3 * cfg.samples.max(3))?,
        })
    }
}

/// What a lock-on window found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lock {
    /// The plate's disparity plane, full-resolution px.
    pub plane: Plane,
    /// Valid coarse disparities the window produced.
    pub support: usize,
}

/// The lock-on search (see the [module](self) docs).
pub struct LockOn<'a> {
    cfg: LockOnConfig,
    parts: Parts<'a>,
    shift: i32,
    rows_in_block: usize,
    coarse_row: u32,
    kept: usize,
    stride: usize,
    seen: usize,
    support: usize,
    /// Coarse left pixels with texture, and all coarse left pixels, this window.
    textured: usize,
    pixels: usize,
}

impl<'a> LockOn<'a> {
    /// Build in `storage` (at least [`LockOnConfig::working_memory_words`]).
    pub fn new(cfg: LockOnConfig, storage: &'a mut [u64]) -> Result<Self, ConfigError> {
        let needed = cfg.working_memory_words()?;
        let mut carver = Carver::with_at_least(storage, needed)?;
        let parts = Parts::new(&cfg, &mut carver)?;
        Ok(Self {
            cfg,
            parts,
            shift: 0,
            rows_in_block: 0,
            coarse_row: 0,
            kept: 0,
            stride: 1,
            seen: 0,
            support: 0,
            textured: 0,
            pixels: 0,
        })
    }

    /// Start a window searching full-resolution disparities from `offset_px` up.
    pub fn start(&mut self, offset_px: i32) {
        if let Some(m) = self.parts.matcher.as_mut() {
            m.reset();
        }
        self.shift = offset_px.div_euclid(self.cfg.factor as i32);
        self.rows_in_block = 0;
        self.coarse_row = 0;
        self.kept = 0;
        self.stride = 1;
        self.seen = 0;
        self.support = 0;
        self.textured = 0;
        self.pixels = 0;
        self.parts.sums.fill(0);
        self.parts.bad.fill(0);
    }

    /// Push one rectified row pair with its validity (`0` = invalid).
    pub fn push_row(
        &mut self,
        left: &[u8],
        right: &[u8],
        left_valid: &[u8],
        right_valid: &[u8],
    ) -> Result<(), RowError> {
        let w = self.cfg.width;
        for (which, got) in [
            ("left", left.len()),
            ("right", right.len()),
            ("left validity", left_valid.len()),
            ("right validity", right_valid.len()),
        ] {
            if got != w {
                return Err(RowError::Length {
                    which,
                    expected: w,
                    got,
                });
            }
        }
        self.accumulate(left, left_valid, 0);
        self.accumulate(right, right_valid, 1);
        self.rows_in_block += 1;
        if self.rows_in_block == self.cfg.factor {
            self.rows_in_block = 0;
            self.emit_coarse_row();
        }
        Ok(())
    }

    fn accumulate(&mut self, row: &[u8], valid: &[u8], side: usize) {
        let (f, wc, glare) = (self.cfg.factor, self.cfg.coarse_width(), self.cfg.glare);
        let sums = self
            .parts
            .sums
            .get_mut(side * wc..(side + 1) * wc)
            .unwrap_or_default();
        let bad = self
            .parts
            .bad
            .get_mut(side * wc..(side + 1) * wc)
            .unwrap_or_default();
        for ((s, b), (px, ok)) in sums
            .iter_mut()
            .zip(bad.iter_mut())
            .zip(row.chunks_exact(f).zip(valid.chunks_exact(f)))
        {
            *s += px.iter().map(|&p| u16::from(p)).sum::<u16>();
            if ok.contains(&0) || px.iter().any(|&p| p >= glare) {
                *b = 1;
            }
        }
    }

    /// Block means into the coarse rows (right shifted by the window), into the matcher.
    fn emit_coarse_row(&mut self) {
        let wc = self.cfg.coarse_width();
        let area = (self.cfg.factor * self.cfg.factor) as u32;
        let p = &mut self.parts;
        let (pixels, validity) = p.rows.split_at_mut((2 * wc).min(p.rows.len()));
        let (lp, rp) = pixels.split_at_mut(wc.min(pixels.len()));
        let (lv, rv) = validity.split_at_mut(wc.min(validity.len()));
        let mean = |side: usize, x: usize| {
            let s = u32::from(p.sums.get(side * wc + x).copied().unwrap_or(0));
            ((s + area / 2) / area) as u8
        };
        let ok = |side: usize, x: usize| p.bad.get(side * wc + x).is_some_and(|b| *b == 0);
        let left = lp.iter_mut().zip(lv.iter_mut());
        for (x, ((l, lok), (r, rok))) in left.zip(rp.iter_mut().zip(rv.iter_mut())).enumerate() {
            *l = mean(0, x);
            *lok = u8::from(ok(0, x));
            // right'(x) = right(x - shift): a disparity d becomes d - shift.
            let src = x as i64 - i64::from(self.shift);
            (*r, *rok) = match usize::try_from(src).ok().filter(|&s| s < wc) {
                Some(s) => (mean(1, s), u8::from(ok(1, s))),
                None => (0, 0),
            };
        }
        p.sums.fill(0);
        p.bad.fill(0);
        // The first coarse row has no row above: it is compared with itself.
        let above: &[u8] = if self.coarse_row == 0 { lp } else { p.above };
        self.textured += textured(lp, above, self.cfg.min_texture);
        self.pixels += wc;
        p.above.iter_mut().zip(lp.iter()).for_each(|(a, r)| *a = *r);
        let got = p
            .matcher
            .as_mut()
            .map(|m| m.push_row_masked(lp, rp, lv, rv, p.out));
        if let Some(Ok(Some(y))) = got {
            self.take(y);
        }
        self.coarse_row += 1;
    }

    /// Keep the valid disparities of coarse output row `y`.
    fn take(&mut self, y: u32) {
        let f = self.cfg.factor as f32;
        let wc = self.cfg.coarse_width();
        for x in 0..wc {
            let d = self.parts.out.get(x).copied().unwrap_or(INVALID);
            // A disparity outside the window settles on its edge, consistently in both views:
            // only the interior counts.
            let edge = 2 * SUBPIXEL_SCALE;
            let top = (self.cfg.disparities.saturating_sub(2)).saturating_mul(SUBPIXEL_SCALE);
            if d == INVALID || d < edge || d > top {
                continue;
            }
            self.support += 1;
            self.seen += 1;
            if !self.seen.is_multiple_of(self.stride) {
                continue;
            }
            if self.kept * 3 + 3 > self.parts.samples.len() {
                self.thin();
                if !self.seen.is_multiple_of(self.stride) {
                    continue;
                }
            }
            let coarse = f32::from(d) / f32::from(SUBPIXEL_SCALE) + self.shift as f32;
            let sample = [
                (x as f32 + 0.5) * f - 0.5,
                (y as f32 + 0.5) * f - 0.5,
                coarse * f,
            ];
            if let Some(dst) = self.parts.samples.get_mut(self.kept * 3..self.kept * 3 + 3) {
                dst.copy_from_slice(&sample);
                self.kept += 1;
            }
        }
    }

    /// Keep every other sample and take half as many from now on.
    fn thin(&mut self) {
        let s = &mut *self.parts.samples;
        let mut k = 0;
        for i in (0..self.kept).step_by(2) {
            s.copy_within(i * 3..i * 3 + 3, k * 3);
            k += 1;
        }
        self.kept = k;
        self.stride *= 2;
    }

    /// End the window: drain the matcher and fit the plate's plane. `None` with too little
    /// support for a plane.
    pub fn finish(&mut self) -> Option<Lock> {
        while let Some(y) = self
            .parts
            .matcher
            .as_mut()
            .and_then(|m| m.finish(self.parts.out))
        {
            self.take(y);
        }
        if self.textured * 10 < self.pixels {
            return None;
        }
        let samples: &[[f32; 3]] =
            bytemuck::try_cast_slice(self.parts.samples.get(..self.kept * 3)?).ok()?;
        let threshold = 0.75 * self.cfg.factor as f32;
        let plane = fit_plane_robust(samples, 3, threshold)?;
        Some(Lock {
            plane,
            support: self.support,
        })
    }
}

/// How many coarse pixels of `row` differ by at least `min` from one of their left, right and
/// upper (`above`) neighbours.
fn textured(row: &[u8], above: &[u8], min: u8) -> usize {
    let at = |x: usize| row.get(x).copied();
    let mut n = 0;
    for (x, &p) in row.iter().enumerate() {
        let step = [
            x.checked_sub(1).and_then(at),
            at(x + 1),
            above.get(x).copied(),
        ]
        .into_iter()
        .flatten()
        .map(|q| p.abs_diff(q))
        .max()
        .unwrap_or(0);
        if step >= min {
            n += 1;
        }
    }
    n
}
