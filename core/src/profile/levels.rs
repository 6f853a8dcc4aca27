//! The pool's and the glare's grey levels, taken from the frames rather than fixed.
//!
//! A fixed pool level (the synthetic renderer's 200) and glare level (its 250) hold for one
//! exposure of one scene. [`Levels`] instead counts the grey levels of a frame's rectified left
//! rows as they stream past (a 256-bin histogram: the board keeps no frame) and, at the frame's
//! end, derives from it the levels the *next* frame uses (the rows of the frame in hand are gone
//! by then), folded into the frames before it, which fade to 3/4 a frame
//! ([`Levels::finish`]):
//!
//! - the **body** (plate and bead: the histogram's main mode) ends where the smoothed
//!   histogram falls below 1/[`BODY_FRACTION`] of the mode's height; above it lies the bright
//!   tail: the arc's halo, the pool, the arc and the electrode.
//! - **glare**: when the histogram ends in a clipping spike (the highest populated level holds
//!   [`SPIKE`] times more pixels than the four levels below it, at [`CLIP_FROM`] or above), the
//!   spike's level less [`GLARE_MARGIN`], which also takes in the clipped region's noisy rim.
//!   Unclipped (a high-dynamic-range camera, a short exposure), the tail's brightest class:
//!   Otsu's threshold on the tail, then again on the part above it (the arc, the electrode's
//!   tip; a frame whose tail has no class above the pool has its pool's brightest part taken
//!   for glare, which the matcher loses nothing by, and the pool level then splits the halo
//!   from the pool's dimmer part).
//! - **pool**: Otsu's threshold on the tail below the glare, which splits the pool from the
//!   halo. Otsu on the whole histogram would split the body instead, the pool being a few per
//!   cent of the pixels; with the glare left in, the arc's or the electrode's share pulls the
//!   split above the pool. The arc's light always spreads a halo (and the optics a ramp)
//!   around the pool; a tail holding the pool alone, with nothing between it and the body,
//!   would be split inside the pool. When the tail ends in a clip, the split is taken over the
//!   tail with the clipped pixels in (and kept below the glare): a pool rendered or exposed
//!   into saturation is then split from its halo, where the halo alone, a ramp with no split
//!   of its own, would be cut in its middle and the pool taken to reach into the halo; an arc
//!   clipped over an unclipped pool still leaves the split between the halo and the pool.
//!
//! Both follow the exposure: halve it and the body, its edge and the tail's split all halve.
//! [`Level`] says whether a setting is fixed or taken from the frames.

/// The pool level used while no frame has given one (the synthetic camera's).
pub const DEFAULT_POOL_LEVEL: u8 = 200;
/// The glare level used while no frame has given one.
pub const DEFAULT_GLARE_LEVEL: u8 = 250;
/// Levels below a clipping spike that are glare too: the clipped region's rim, blurred by the
/// optics and the sensor's noise.
pub const GLARE_MARGIN: u8 = 5;
/// How many times the mean of the four levels below it the highest level must hold to be a
/// clipping spike.
pub const SPIKE: u32 = 4;
/// The body ends where the smoothed histogram falls below its mode's height over this.
pub const BODY_FRACTION: u32 = 4;
/// Lowest level a clipping spike can lie at: the sensor's full scale (after any gain or bit
/// shift) is near the top of the range; video-range YUV clips at 235. A spike lower down is a
/// flat surface, not clipping.
pub const CLIP_FROM: usize = 224;
/// Fewest pixels a histogram needs to give levels.
pub const MIN_PIXELS: u32 = 256;

/// A grey level setting: fixed, or taken from the frames by [`Levels`].
///
/// ```
/// use weldstereo_core::profile::levels::Level;
/// assert_eq!(Level::Fixed(180).resolve(Some(150), 200), 180);
/// assert_eq!(Level::Auto.resolve(Some(150), 200), 150);
/// assert_eq!(Level::Auto.resolve(None, 200), 200); // no frame has given one yet
/// assert_eq!("auto".parse(), Ok(Level::Auto));
/// assert_eq!("170".parse(), Ok(Level::Fixed(170)));
/// assert!("bright".parse::<Level>().is_err());
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Level {
    /// Taken from the frames (the previous frame's histogram).
    #[default]
    Auto,
    /// This grey level.
    Fixed(u8),
}

impl Level {
    /// The level to use: the fixed one, else `derived` (from the frame before), else
    /// `fallback` (before any frame has given one).
    pub fn resolve(self, derived: Option<u8>, fallback: u8) -> u8 {
        match self {
            Self::Fixed(v) => v,
            Self::Auto => derived.unwrap_or(fallback),
        }
    }
}

/// Why a [`Level`] could not be read from text.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LevelError;

impl core::fmt::Display for LevelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("expected `auto` or a grey level 0..255")
    }
}

impl core::str::FromStr for Level {
    type Err = LevelError;

    /// `auto`, or a grey level 0..255.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        if s.eq_ignore_ascii_case("auto") {
            return Ok(Self::Auto);
        }
        s.parse().map(Self::Fixed).map_err(|_| LevelError)
    }
}

/// A frame's grey-level histogram, row by row, and the pool and glare levels it and the frames
/// before it give. Memory: the frame's 256 counters and the past frames' (faded), with their
/// totals, 2056 bytes.
///
/// ```
/// use weldstereo_core::profile::levels::Levels;
/// // A textured plate around 90; the pool, 200 to 210, in a halo falling from 190 to the plate
/// // over 40 px; the arc at its middle clipped at 255.
/// let frame = |exposure: f32, u: usize, v: usize| {
///     let r = ((u as f32 - 100.0).powi(2) + (v as f32 - 100.0).powi(2)).sqrt();
///     let texture = ((u * 7 + v * 3) % 21) as f32;
///     let grey = match r {
///         r if r < 8.0 => 400.0,
///         r if r < 30.0 => 200.0 + texture / 2.0,
///         r if r < 70.0 => 190.0 - (r - 30.0) * 2.5 + texture,
///         _ => 80.0 + texture,
///     };
///     (grey * exposure).min(255.0) as u8
/// };
/// let mut levels = Levels::default();
/// let mut row = [0u8; 200];
/// for v in 0..200 {
///     for (u, p) in row.iter_mut().enumerate() {
///         *p = frame(1.0, u, v);
///     }
///     levels.push_row(&row);
/// }
/// assert_eq!(levels.pixels(), 40_000);
/// let (pool, glare) = levels.finish().unwrap(); // for the next frame
/// assert!((150..=200).contains(&pool), "{pool}");
/// assert_eq!(glare, 250);
/// // At half the exposure nothing clips, and the pool level follows.
/// levels.reset();
/// for v in 0..200 {
///     for (u, p) in row.iter_mut().enumerate() {
///         *p = frame(0.5, u, v);
///     }
///     levels.push_row(&row);
/// }
/// let (half, glare) = levels.finish().unwrap();
/// assert!((75..=100).contains(&half), "{half}");
/// assert!(glare > half && glare <= 200, "{glare}"); // the arc's core, unclipped
/// // A dark frame (the arc out) gives no levels of its own and leaves the last ones.
/// levels.push_row(&[3; 200]);
/// assert_eq!(levels.finish(), Some((half, glare)));
/// ```
#[derive(Clone, Debug)]
pub struct Levels {
    /// Pixels of the frame in hand at each grey level.
    frame: [u32; 256],
    /// Pixels of the frame in hand.
    frame_pixels: u32,
    /// The frames before it, each folded in at its end and faded to 3/4 at every later one.
    past: [u32; 256],
    /// Their total.
    past_pixels: u32,
}

impl Default for Levels {
    fn default() -> Self {
        Self {
            frame: [0; 256],
            frame_pixels: 0,
            past: [0; 256],
            past_pixels: 0,
        }
    }
}

impl Levels {
    /// Forget the frame in hand and the frames before it (a new session).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Count one row's pixels (any width; rows need not be whole frames' or in order).
    pub fn push_row(&mut self, row: &[u8]) {
        for &p in row {
            if let Some(c) = self.frame.get_mut(usize::from(p)) {
                *c = c.saturating_add(1);
            }
        }
        self.frame_pixels = self
            .frame_pixels
            .saturating_add(u32::try_from(row.len()).unwrap_or(u32::MAX));
    }

    /// Count the pixels of one row whose `valid` byte is non-zero (a rectified row's pixels
    /// that have a raw source: the others are black fill, not scene).
    ///
    /// ```
    /// use weldstereo_core::profile::levels::Levels;
    /// let mut levels = Levels::default();
    /// levels.push_valid(&[0, 90, 90, 0], &[0, 1, 1, 0]);
    /// assert_eq!((levels.pixels(), levels.count(90), levels.count(0)), (2, 2, 0));
    /// ```
    pub fn push_valid(&mut self, row: &[u8], valid: &[u8]) {
        for (&p, _) in row.iter().zip(valid).filter(|(_, &ok)| ok != 0) {
            if let Some(c) = self.frame.get_mut(usize::from(p)) {
                *c = c.saturating_add(1);
            }
            self.frame_pixels = self.frame_pixels.saturating_add(1);
        }
    }

    /// Pixels of the frame in hand counted so far.
    pub fn pixels(&self) -> u32 {
        self.frame_pixels
    }

    /// Pixels of the frame in hand counted at grey level `level`.
    ///
    /// ```
    /// use weldstereo_core::profile::levels::Levels;
    /// let mut levels = Levels::default();
    /// levels.push_row(&[7, 7, 9]);
    /// assert_eq!((levels.count(7), levels.count(8)), (2, 0));
    /// ```
    pub fn count(&self, level: u8) -> u32 {
        self.frame.get(usize::from(level)).copied().unwrap_or(0)
    }

    /// The levels the frame in hand gives on its own, `(pool, glare)`: a pixel at or above
    /// `pool` is pool-bright, one at or above `glare` is glare (see the module's doc). `None`
    /// for fewer than [`MIN_PIXELS`] pixels, or a histogram with no bright tail above its body
    /// (a frame without arc or pool).
    ///
    /// ```
    /// use weldstereo_core::profile::levels::Levels;
    /// let mut levels = Levels::default();
    /// assert_eq!(levels.levels(), None);
    /// levels.push_row(&[100; 1000]); // a grey card: no tail, no pool
    /// assert_eq!(levels.levels(), None);
    /// ```
    pub fn levels(&self) -> Option<(u8, u8)> {
        derive(
            |i| self.frame.get(i).copied().unwrap_or(0),
            self.frame_pixels,
        )
    }

    /// At a frame's end, the levels for the next frame, `(pool, glare)`: the frame in hand is
    /// folded into the frames before it, which fade to 3/4 (they weigh in over about four
    /// frames: the arc flickers and the pool's surface ripples from frame to frame, the
    /// exposure and the scene change slower), and the levels are those of the sum. A frame
    /// that gives no levels of its own (the arc out, the lens covered) is left out, so the last
    /// levels stand. The next frame's counting starts.
    pub fn finish(&mut self) -> Option<(u8, u8)> {
        if self.levels().is_some() {
            for (p, f) in self.past.iter_mut().zip(self.frame.iter()) {
                *p = (*p - (*p >> 2)).saturating_add(*f);
            }
            self.past_pixels =
                (self.past_pixels - (self.past_pixels >> 2)).saturating_add(self.frame_pixels);
        }
        self.frame = [0; 256];
        self.frame_pixels = 0;
        derive(|i| self.past.get(i).copied().unwrap_or(0), self.past_pixels)
    }
}

/// The levels of the histogram `c` of `pixels` pixels (see [`Levels::levels`]).
fn derive(c: impl Fn(usize) -> u32, pixels: u32) -> Option<(u8, u8)> {
    if pixels < MIN_PIXELS {
        return None;
    }
    // The highest level holding more than a few stray pixels.
    let floor = (pixels >> 14).max(1);
    let top = (0..256).rev().find(|&i| c(i) >= floor)?;
    let below = (top.saturating_sub(4)..top).map(&c).sum::<u32>() / 4;
    let clipped = top >= CLIP_FROM && c(top) >= SPIKE.saturating_mul(below.max(1));
    // The bright tail ends below a clip (clipped pixels say nothing of the pool).
    let clip = top.saturating_sub(usize::from(GLARE_MARGIN));
    let hi = if clipped { clip.saturating_sub(1) } else { top };
    // The body: the smoothed histogram's mode, and where it falls off on the bright side.
    let smooth = |i: usize| {
        (i.saturating_sub(2)..=(i + 2).min(255))
            .map(&c)
            .sum::<u32>()
    };
    let (mode, peak) =
        (0..=hi).map(|i| (i, smooth(i))).fold(
            (0, 0),
            |best, (i, s)| if s > best.1 { (i, s) } else { best },
        );
    let edge = (mode..=hi).find(|&i| smooth(i).saturating_mul(BODY_FRACTION) < peak)?;
    // Unclipped, the tail's brightest class (the arc, the electrode's tip) is the glare:
    // Otsu's split of the tail, then of its bright side.
    let glare = if clipped {
        clip
    } else {
        let split = otsu(&c, edge, hi)?;
        // A bright side of one level (the pool alone, flat) is not split: no glare.
        otsu(&c, split, hi).unwrap_or(usize::from(u8::MAX))
    };
    // A clipped top is the brightest class (the pool's core, the arc): the pool is split from
    // the halo against it. Left out, the split would fall inside the halo, a ramp with no
    // split of its own (a synthetic pool rendered into saturation then took the halo down to
    // grey 161 in and moved its freeze line 12 rows onto the bead).
    let pool = if clipped {
        otsu(&c, edge, top)?.min(glare.saturating_sub(1))
    } else {
        otsu(&c, edge, glare.saturating_sub(1))?
    };
    let level = |v: usize| u8::try_from(v).unwrap_or(u8::MAX);
    Some((level(pool), level(glare)))
}

/// Otsu's threshold of the counts `c` over the levels `lo..=hi`: the `t` in `lo + 1..=hi`
/// that best separates `lo..t` from `t..=hi` (the largest between-class variance). `None`
/// when no split leaves pixels on both sides.
fn otsu(c: &impl Fn(usize) -> u32, lo: usize, hi: usize) -> Option<usize> {
    let (mut n, mut sum) = (0f64, 0f64);
    for i in lo..=hi {
        n += f64::from(c(i));
        sum += f64::from(c(i)) * i as f64;
    }
    let (mut n0, mut sum0) = (0f64, 0f64);
    let mut best: Option<(f64, usize)> = None;
    for t in lo + 1..=hi {
        let k = f64::from(c(t - 1));
        n0 += k;
        sum0 += k * (t - 1) as f64;
        let n1 = n - n0;
        if n0 <= 0.0 || n1 <= 0.0 {
            continue;
        }
        let d = sum0 / n0 - (sum - sum0) / n1;
        let v = n0 * n1 * d * d;
        if best.is_none_or(|(b, _)| v > b) {
            best = Some((v, t));
        }
    }
    best.map(|(_, t)| t)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Levels of a histogram given as `(level, count)` runs.
    fn levels_of(runs: &[(u8, u32)]) -> Option<(u8, u8)> {
        let mut l = Levels::default();
        for &(level, count) in runs {
            for _ in 0..count {
                l.push_row(&[level]);
            }
        }
        l.levels()
    }

    #[test]
    fn a_clipped_arc_gives_glare_below_the_clip_and_the_pool_above_the_halo() {
        let mut runs = [(0u8, 0u32); 256];
        for (g, run) in runs.iter_mut().enumerate() {
            let g8 = g as u8;
            let d = (g as i32 - 90).unsigned_abs();
            // The body: a broad mode around 90; a thin halo from 131 to 200, the pool at
            // 220-235, the arc clipped at 254.
            *run = match g {
                60..=130 => (g8, 4000u32.saturating_sub(d * 95)),
                131..=200 => (g8, 30),
                220..=235 => (g8, 300),
                254 => (g8, 5000),
                _ => (g8, 0),
            };
        }
        let (pool, glare) = levels_of(&runs).unwrap();
        assert_eq!(glare, 249);
        assert!((131..=220).contains(&pool), "{pool}");
    }

    #[test]
    fn a_pool_clipped_in_its_halo_is_split_from_the_halo_against_the_clip() {
        // A rendered pool (the synthetic camera's, a fillet-lap frame) is clipped at 255, and
        // the arc's halo around it is a ramp falling from the body to the clip: that frame's
        // counts per 8 levels, spread evenly over them.
        let per8 = [
            0u32, 0, 0, 0, 0, 3, 987, 14758, 44211, 57819, 55404, 42659, 27581, 17992, 11553, 7106,
            4977, 3451, 2284, 1585, 1313, 1013, 787, 764, 618, 493, 466, 462, 378, 355, 305, 278,
        ];
        let mut runs = [(0u8, 0u32); 256];
        for (g, run) in runs.iter_mut().enumerate() {
            let n = if g == 255 {
                7598
            } else {
                per8.get(g / 8).map_or(0, |c| c / 8)
            };
            *run = (g as u8, n);
        }
        let (pool, glare) = levels_of(&runs).unwrap();
        assert_eq!(glare, 250);
        // Split within the halo alone, the level fell into the halo (161 on that frame) and
        // the freeze line moved 12 rows onto the bead.
        assert!((180..250).contains(&pool), "{pool}");
    }

    #[test]
    fn the_memory_is_the_counters() {
        assert_eq!(core::mem::size_of::<Levels>(), 2056);
        let tracker = core::mem::size_of::<crate::profile::PoolTracker>();
        assert!(tracker <= 512, "{tracker}");
    }

    #[test]
    fn stray_pixels_and_dark_frames_do_not_make_levels() {
        // A few hot pixels above a flat frame are neither glare nor pool.
        let runs = [(100u8, 100_000u32), (255, 3)];
        assert_eq!(levels_of(&runs), None);
        assert_eq!(levels_of(&[(0, 10_000)]), None);
        assert_eq!(levels_of(&[(255, 10_000)]), None);
    }
}
