//! The last few frames' measures combined: each measure's median over a window of frames.
//!
//! A profile's points come from a slab of the bead along the weld
//! ([`SectionConfig::slab_mm`](super::section::SectionConfig::slab_mm), 1 mm by default). At
//! 30 fps and 6 mm/s the weld moves 0.2 mm a frame, so five successive sections share most of
//! their slab: a measure that changes more from one of them to the next than the bead can is
//! the matcher's noise. The median over the window takes that noise and a single frame's
//! outlier out, and follows a step of the bead (a run out of tolerance) within half the window.
//!
//! Two windows: [`Smoother`] is causal (trailing): a frame's smoothed measures are known when
//! the frame is, with no added latency, but a step of the bead shows half the window late.
//! [`Centred`], which the weld sensor uses, centres the window on the frame: frame `f` takes
//! the median of frames `f - (window - 1 - lag) ..= f + lag` with `lag = window / 2` (for the
//! default 5 frames, `f - 2 ..= f + 2`), so a step is reported at the frame where it is, and
//! frame `f`'s value is known `lag` frames later. A frame without a value (unmeasured, or a
//! toe angle not seen) reports none: the window bridges gaps among the frames around it, never
//! the frame itself.

use crate::error::ConfigError;

/// Largest smoothing window, frames.
pub const SMOOTH_MAX: usize = 15;

/// Values per frame: the seven of [`Measures::values`](super::Measures::values).
pub const VALUES: usize = 7;

/// What a frame measured; the window starts again when this changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// A bead on plate.
    Bead,
    /// A lap fillet, with its upper plate on the image's left or right.
    Fillet {
        /// Whether the upper plate lies on the image's right of the weld.
        upper_on_right: bool,
    },
}

/// The median of each measure over the last `window` frames, in a fixed ring of
/// [`SMOOTH_MAX`] frames.
///
/// ```
/// use weldstereo_core::profile::smooth::{Shape, Smoother};
/// let mut s = Smoother::new(3).unwrap();
/// let frame = |w: f32| [w, 2.0, 150.0, f32::NAN, 10.0, 0.0, 0.0];
/// assert_eq!(s.push(Shape::Bead, frame(8.0))[0], 8.0);
/// assert_eq!(s.push(Shape::Bead, frame(8.5))[0], 8.25); // the middle of two
/// let out = s.push(Shape::Bead, frame(9.9)); // an outlier
/// assert_eq!(out[0], 8.5);
/// assert!(out[3].is_nan()); // no value this frame, none reported
/// ```
#[derive(Clone, Debug)]
pub struct Smoother {
    window: usize,
    shape: Option<Shape>,
    frames: [[f32; VALUES]; SMOOTH_MAX],
    next: usize,
    len: usize,
}

impl Smoother {
    /// A smoother over `window` frames (1 passes every frame's measures through).
    ///
    /// ```
    /// use weldstereo_core::error::ConfigError;
    /// use weldstereo_core::profile::smooth::Smoother;
    /// assert_eq!(Smoother::new(5).map(|s| s.window()), Ok(5));
    /// assert_eq!(
    ///     Smoother::new(0).err(),
    ///     Some(ConfigError::SmoothWindow { frames: 0, max: 15 })
    /// );
    /// ```
    pub fn new(window: usize) -> Result<Self, ConfigError> {
        if !(1..=SMOOTH_MAX).contains(&window) {
            return Err(ConfigError::SmoothWindow {
                frames: window,
                max: SMOOTH_MAX,
            });
        }
        Ok(Self {
            window,
            shape: None,
            frames: [[f32::NAN; VALUES]; SMOOTH_MAX],
            next: 0,
            len: 0,
        })
    }

    /// The window, frames.
    pub fn window(&self) -> usize {
        self.window
    }

    /// Add a measured frame's `values` and return each one's median over the window: NaN where
    /// this frame has none. A frame of another [`Shape`] than the last starts the window again.
    ///
    /// ```
    /// use weldstereo_core::profile::smooth::{Shape, Smoother};
    /// let mut s = Smoother::new(5).unwrap();
    /// s.push(Shape::Fillet { upper_on_right: true }, [6.0; 7]);
    /// // The upper plate changed sides: a different series.
    /// let out = s.push(Shape::Fillet { upper_on_right: false }, [5.0; 7]);
    /// assert_eq!(out, [5.0; 7]);
    /// ```
    pub fn push(&mut self, shape: Shape, values: [f32; VALUES]) -> [f32; VALUES] {
        if self.shape != Some(shape) {
            self.clear();
            self.shape = Some(shape);
        }
        self.store(values);
        let mut out = [f32::NAN; VALUES];
        for (k, (o, &v)) in out.iter_mut().zip(&values).enumerate() {
            if v.is_finite() {
                *o = self.median(k);
            }
        }
        out
    }

    /// A frame without measures: it takes its place in the window, so older frames leave it.
    ///
    /// ```
    /// use weldstereo_core::profile::smooth::{Shape, Smoother};
    /// let mut s = Smoother::new(2).unwrap();
    /// s.push(Shape::Bead, [9.0; 7]);
    /// s.skip();
    /// assert_eq!(s.push(Shape::Bead, [8.0; 7]), [8.0; 7]); // 9.0 is two frames back
    /// ```
    pub fn skip(&mut self) {
        self.store([f32::NAN; VALUES]);
    }

    /// Forget every frame (a new plate search, a new weld).
    ///
    /// ```
    /// use weldstereo_core::profile::smooth::{Shape, Smoother};
    /// let mut s = Smoother::new(3).unwrap();
    /// s.push(Shape::Bead, [9.0; 7]);
    /// s.clear();
    /// assert_eq!(s.push(Shape::Bead, [8.0; 7]), [8.0; 7]);
    /// ```
    pub fn clear(&mut self) {
        self.shape = None;
        self.next = 0;
        self.len = 0;
    }

    fn store(&mut self, values: [f32; VALUES]) {
        if let Some(slot) = self.frames.get_mut(self.next) {
            *slot = values;
        }
        self.next = (self.next + 1) % self.window;
        self.len = (self.len + 1).min(self.window);
    }

    /// Median of value `k` over the window's frames that have it (the mean of the middle two
    /// when their count is even).
    fn median(&self, k: usize) -> f32 {
        let mut seen = [0.0f32; SMOOTH_MAX];
        let mut n = 0;
        for frame in self.frames.iter().take(self.len) {
            match (frame.get(k), seen.get_mut(n)) {
                (Some(&v), Some(slot)) if v.is_finite() => {
                    *slot = v;
                    n += 1;
                }
                _ => {}
            }
        }
        middle(seen.get_mut(..n).unwrap_or_default())
    }
}

/// Each measure's median over a window centred on the frame, in a fixed ring of
/// [`SMOOTH_MAX`] frames: frame `f` takes frames `f - (window - 1 - lag) ..= f + lag`, with
/// [`lag`](Self::lag) `= window / 2`, so its value is known `lag` frames after it.
///
/// Every frame takes one place, measured ([`push`](Self::push)) or not ([`skip`](Self::skip));
/// [`median`](Self::median) then gives a recent frame's medians. Frames of another [`Shape`],
/// or on the other side of a [`clear`](Self::clear), never enter each other's windows: at such
/// a change, and at the stream's ends, a frame's window is cut short.
///
/// ```
/// use weldstereo_core::profile::smooth::{Centred, Shape};
/// let mut s = Centred::new(3).unwrap();
/// assert_eq!(s.lag(), 1);
/// let frame = |w: f32| [w, 2.0, 150.0, f32::NAN, 10.0, 0.0, 0.0];
/// s.push(Shape::Bead, frame(8.0));
/// s.push(Shape::Bead, frame(9.9)); // an outlier
/// s.push(Shape::Bead, frame(8.5));
/// // The middle frame (one back), over the three.
/// assert_eq!(s.median(1).map(|m| m[0]), Some(8.5));
/// // The last frame, with the frame after it still to come: the two it has.
/// assert_eq!(s.median(0).map(|m| m[0]), Some((9.9 + 8.5) / 2.0));
/// assert!(s.median(1).is_some_and(|m| m[3].is_nan())); // no value that frame, none reported
/// ```
#[derive(Clone, Debug)]
pub struct Centred {
    window: usize,
    shape: Option<Shape>,
    /// Each place's values and its run (frames of one shape since a clear).
    frames: [([f32; VALUES], u32); SMOOTH_MAX],
    run: u32,
    next: usize,
    len: usize,
}

impl Centred {
    /// A centred median over `window` frames (1 passes every frame's measures through, at
    /// once).
    ///
    /// ```
    /// use weldstereo_core::error::ConfigError;
    /// use weldstereo_core::profile::smooth::Centred;
    /// assert_eq!(Centred::new(5).map(|s| (s.window(), s.lag())), Ok((5, 2)));
    /// assert_eq!(Centred::new(4).map(|s| s.lag()), Ok(2)); // frames f-1 ..= f+2
    /// assert_eq!(
    ///     Centred::new(16).err(),
    ///     Some(ConfigError::SmoothWindow { frames: 16, max: 15 })
    /// );
    /// ```
    pub fn new(window: usize) -> Result<Self, ConfigError> {
        Smoother::new(window)?;
        Ok(Self {
            window,
            shape: None,
            frames: [([f32::NAN; VALUES], 0); SMOOTH_MAX],
            run: 0,
            next: 0,
            len: 0,
        })
    }

    /// The window, frames.
    pub fn window(&self) -> usize {
        self.window
    }

    /// Frames after a frame that its window takes: its medians are known that many frames
    /// later. `window / 2`.
    pub fn lag(&self) -> usize {
        self.window / 2
    }

    /// Add a measured frame's `values`. A frame of another [`Shape`] than the last starts
    /// another run: neither run's frames enter the other's windows.
    pub fn push(&mut self, shape: Shape, values: [f32; VALUES]) {
        if self.shape != Some(shape) {
            self.clear();
            self.shape = Some(shape);
        }
        self.store(values);
    }

    /// A frame without measures: it takes its place in the window as a gap.
    ///
    /// ```
    /// use weldstereo_core::profile::smooth::{Centred, Shape};
    /// let mut s = Centred::new(3).unwrap();
    /// s.push(Shape::Bead, [9.0; 7]);
    /// s.skip();
    /// s.push(Shape::Bead, [8.0; 7]);
    /// assert!(s.median(1).is_some_and(|m| m[0].is_nan())); // the gap reports none
    /// assert_eq!(s.median(0), Some([8.0; 7])); // 9.0 is two frames back, out of the window
    /// ```
    pub fn skip(&mut self) {
        self.store([f32::NAN; VALUES]);
    }

    /// Forget every frame (a new plate search, a new weld): frames after this never take
    /// frames before it into their windows, nor the other way round.
    pub fn clear(&mut self) {
        self.shape = None;
        self.run = self.run.wrapping_add(1);
    }

    /// The medians of the frame `back` frames before the last one added (0: the last), over
    /// its window's frames added so far and of its run: NaN for a value that frame has none
    /// of. `None` when `back` is past [`lag`](Self::lag) or no such frame was added.
    ///
    /// ```
    /// use weldstereo_core::profile::smooth::{Centred, Shape};
    /// let mut s = Centred::new(5).unwrap();
    /// for w in [8.0, 8.0, 5.0, 5.0, 5.0] {
    ///     s.push(Shape::Bead, [w; 7]);
    /// }
    /// // A step at the third frame: it is reported there.
    /// assert_eq!(s.median(2).map(|m| m[0]), Some(5.0));
    /// assert_eq!(s.median(3), None); // its window's frames are no longer all held
    /// ```
    pub fn median(&self, back: usize) -> Option<[f32; VALUES]> {
        if back > self.lag() || back >= self.len {
            return None;
        }
        let at = |b: usize| {
            let i = (self.next + self.window - 1 - b % self.window) % self.window;
            self.frames.get(i)
        };
        let (own, run) = *at(back)?;
        let before = self.window - 1 - self.lag();
        let oldest = (back + before).min(self.len - 1);
        let newest = back.saturating_sub(self.lag());
        let mut out = [f32::NAN; VALUES];
        for (k, o) in out.iter_mut().enumerate() {
            if !own.get(k).is_some_and(|v| v.is_finite()) {
                continue;
            }
            let mut seen = [0.0f32; SMOOTH_MAX];
            let mut n = 0;
            for b in newest..=oldest {
                match (at(b), seen.get_mut(n)) {
                    (Some((frame, r)), Some(slot)) if *r == run => {
                        if let Some(&v) = frame.get(k).filter(|v| v.is_finite()) {
                            *slot = v;
                            n += 1;
                        }
                    }
                    _ => {}
                }
            }
            *o = middle(seen.get_mut(..n).unwrap_or_default());
        }
        Some(out)
    }

    fn store(&mut self, values: [f32; VALUES]) {
        if let Some(slot) = self.frames.get_mut(self.next) {
            *slot = (values, self.run);
        }
        self.next = (self.next + 1) % self.window;
        self.len = (self.len + 1).min(self.window);
    }
}

/// The median of `seen` (the mean of the middle two when their count is even), NaN when empty.
fn middle(seen: &mut [f32]) -> f32 {
    let n = seen.len();
    seen.sort_unstable_by(f32::total_cmp);
    match (seen.get(n.wrapping_sub(1) / 2), seen.get(n / 2)) {
        (Some(&a), Some(&b)) => (a + b) / 2.0,
        _ => f32::NAN,
    }
}
