//! The last few frames' measures combined: each measure's median over a window of frames.
//!
//! A profile's points come from a slab of the bead along the weld
//! ([`SectionConfig::slab_mm`](super::section::SectionConfig::slab_mm), 1 mm by default). At
//! 30 fps and 6 mm/s the weld moves 0.2 mm a frame, so five successive sections share most of
//! their slab: a measure that changes more from one of them to the next than the bead can is
//! the matcher's noise. The median over the window takes that noise and a single frame's
//! outlier out, and follows a step of the bead (a run out of tolerance) within half the window.
//!
//! The window is causal: a frame's smoothed measures are known when the frame is, with no
//! added latency. A frame without a value (unmeasured, or a toe angle not seen) reports none:
//! the window bridges gaps among the frames before, never the frame itself.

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
        let seen = seen.get_mut(..n).unwrap_or_default();
        seen.sort_unstable_by(f32::total_cmp);
        match (seen.get(n.wrapping_sub(1) / 2), seen.get(n / 2)) {
            (Some(&a), Some(&b)) => (a + b) / 2.0,
            _ => f32::NAN,
        }
    }
}
