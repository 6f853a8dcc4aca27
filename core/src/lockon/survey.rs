//! The joint survey: after lock-on, one frame is matched in a wide band around the plate and its
//! disparities are sampled as the rows stream past ([`Samples`], caller memory, never the
//! frame). [`survey`] then fits the dominant plane, a second plane to what lies off it, and
//! tells a bead on one plate from a lap joint's two parallel plates.

use crate::geometry::{fit_plane_robust, Plane, Reprojection};
use crate::profile::PlatePlane;

/// Pixels (and rows) from one sample to the next.
pub const SAMPLE_STEP: usize = 4;

/// Most rows of samples [`Samples::capacity_for`] provides: 480 image rows.
pub const SAMPLE_ROWS: usize = 120;

/// Disparity samples `[u, v, d]` (px) of one frame: every [`SAMPLE_STEP`]th pixel of every
/// [`SAMPLE_STEP`]th row (or, [`for_frame`](Samples::for_frame), of rows further apart where a
/// tall frame needs it), in row order, kept in caller memory as the rows go by.
///
/// ```
/// use weldstereo_core::lockon::survey::Samples;
/// let mut buf = [[0.0f32; 3]; Samples::capacity_for(8, 8)];
/// let mut s = Samples::new(&mut buf);
/// for v in 0..8 {
///     s.push_row(v, 8, |u| if u == 4 { f32::NAN } else { 2.0 });
/// }
/// assert_eq!(s.as_slice(), &[[0.0, 0.0, 2.0], [0.0, 4.0, 2.0]]);
/// assert_eq!(s.dropped(), 0);
/// ```
pub struct Samples<'a> {
    buf: &'a mut [[f32; 3]],
    len: usize,
    dropped: usize,
    /// Rows from one sampled row to the next.
    row_step: usize,
}

impl<'a> Samples<'a> {
    /// An empty set over `buf`.
    pub fn new(buf: &'a mut [[f32; 3]]) -> Self {
        Self {
            buf,
            len: 0,
            dropped: 0,
            row_step: SAMPLE_STEP,
        }
    }

    /// The buffer back, for the next stage to use.
    ///
    /// ```
    /// use weldstereo_core::lockon::survey::Samples;
    /// let mut buf = [[0.0f32; 3]; 4];
    /// let s = Samples::new(&mut buf);
    /// assert_eq!(s.into_buf().len(), 4);
    /// ```
    pub fn into_buf(self) -> &'a mut [[f32; 3]] {
        self.buf
    }

    /// An empty set over `buf` for a `width` x `height` frame: every [`SAMPLE_STEP`]th row
    /// where the buffer holds them all, else every row a multiple of that apart so that it
    /// does (a buffer of [`capacity_for`](Self::capacity_for) fits any height).
    ///
    /// ```
    /// use weldstereo_core::lockon::survey::Samples;
    /// let mut buf = vec![[0.0f32; 3]; Samples::capacity_for(8, 4000)];
    /// assert_eq!(buf.len(), 2 * 120);
    /// let mut s = Samples::for_frame(&mut buf, 8, 4000);
    /// for v in 0..4000 {
    ///     s.push_row(v, 8, |_| 1.0);
    /// }
    /// // Every 36th row: 112 rows of 2 samples.
    /// assert_eq!((s.as_slice().len(), s.dropped()), (224, 0));
    /// assert_eq!(s.as_slice()[2], [0.0, 36.0, 1.0]);
    /// ```
    pub fn for_frame(buf: &'a mut [[f32; 3]], width: usize, height: usize) -> Self {
        let rows = (buf.len() / width.div_ceil(SAMPLE_STEP).max(1)).max(1);
        let row_step = SAMPLE_STEP * height.div_ceil(SAMPLE_STEP).div_ceil(rows).max(1);
        Self {
            row_step,
            ..Self::new(buf)
        }
    }

    /// The buffer length that holds every sample of a `width` x `height` frame, up to
    /// [`SAMPLE_ROWS`] rows of samples: the memory stops growing with the height there.
    ///
    /// ```
    /// use weldstereo_core::lockon::survey::Samples;
    /// assert_eq!(Samples::capacity_for(640, 480), 160 * 120);
    /// assert_eq!(Samples::capacity_for(640, 1080), 160 * 120);
    /// ```
    pub const fn capacity_for(width: usize, height: usize) -> usize {
        let rows = height.div_ceil(SAMPLE_STEP);
        let rows = if rows < SAMPLE_ROWS {
            rows
        } else {
            SAMPLE_ROWS
        };
        width.div_ceil(SAMPLE_STEP) * rows
    }

    /// Sample row `v` of a `width`-pixel frame from `at(u)`, the true disparity (px; NaN where
    /// there is none). Rows off the sampling grid are skipped; samples past the buffer's end are
    /// counted in [`dropped`](Self::dropped).
    pub fn push_row(&mut self, v: usize, width: usize, at: impl Fn(usize) -> f32) {
        if !v.is_multiple_of(self.row_step) {
            return;
        }
        for u in (0..width).step_by(SAMPLE_STEP) {
            let d = at(u);
            if !d.is_finite() {
                continue;
            }
            match self.buf.get_mut(self.len) {
                Some(slot) => {
                    *slot = [u as f32, v as f32, d];
                    self.len += 1;
                }
                None => self.dropped += 1,
            }
        }
    }

    /// [`push_row`](Self::push_row) from a matcher's row: 1/16 px above the band's `shift`
    /// plane, [`INVALID`](crate::disparity::INVALID) where there is none.
    ///
    /// ```
    /// use weldstereo_core::geometry::Plane;
    /// use weldstereo_core::lockon::survey::Samples;
    /// let mut buf = [[0.0f32; 3]; 4];
    /// let mut s = Samples::new(&mut buf);
    /// let shift = Plane { a: 0.0, b: 0.0, c: 10.0 };
    /// s.push_raw_row(0, &[8, 0, 0, 0, 0xffff], &shift);
    /// assert_eq!(s.as_slice(), &[[0.0, 0.0, 10.5]]);
    /// ```
    pub fn push_raw_row(&mut self, v: usize, row: &[u16], shift: &Plane) {
        self.push_row(v, row.len(), |u| {
            row.get(u)
                .map_or(f32::NAN, |&d| shift.disparity_above(d, u, v))
        });
    }

    /// The samples so far, in row order.
    pub fn as_slice(&self) -> &[[f32; 3]] {
        self.buf.get(..self.len).unwrap_or_default()
    }

    /// The samples so far, in row order, to reorder in place (the fits partition them).
    ///
    /// ```
    /// use weldstereo_core::lockon::survey::Samples;
    /// let mut buf = [[0.0f32; 3]; 4];
    /// let mut s = Samples::new(&mut buf);
    /// s.push_row(0, 8, |u| u as f32);
    /// s.as_mut_slice().swap(0, 1);
    /// assert_eq!(s.as_slice(), &[[4.0, 0.0, 4.0], [0.0, 0.0, 0.0]]);
    /// ```
    pub fn as_mut_slice(&mut self) -> &mut [[f32; 3]] {
        self.buf.get_mut(..self.len).unwrap_or_default()
    }

    /// Samples that did not fit in the buffer.
    pub fn dropped(&self) -> usize {
        self.dropped
    }
}

/// The joint the survey found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Joint {
    /// One plate: a bead on plate (or a butt joint's flush plates).
    Bead,
    /// Two parallel plates one above the other: a lap joint's fillet, with the upper plate
    /// `step_mm` above the lower one.
    Lap {
        /// Height of the upper plate above the lower, mm.
        step_mm: f32,
    },
}

impl Joint {
    /// A short name for outputs.
    ///
    /// ```
    /// use weldstereo_core::lockon::survey::Joint;
    /// assert_eq!(Joint::Lap { step_mm: 3.0 }.name(), "lap-fillet");
    /// ```
    pub fn name(&self) -> &'static str {
        match self {
            Self::Bead => "bead",
            Self::Lap { .. } => "lap-fillet",
        }
    }
}

/// Share of the samples a second plate needs.
pub const SECOND_PLATE_SHARE: f64 = 0.1;
/// Steps between two plates a lap joint may have, mm.
pub const LAP_STEP_MM: (f32, f32) = (1.0, 12.0);
/// Largest angle between the two plates of a lap joint, degrees.
pub const LAP_TILT_DEG: f32 = 5.0;

/// The lower plate's disparity plane and the joint, from a frame's `samples` (reordered: the
/// samples off the dominant plane are moved to the front). `threshold` is the plane fits'
/// inlier distance, px; `size` the rectified frame's `(width, height)`. `None` when no plane
/// fits.
pub fn survey(
    samples: &mut [[f32; 3]],
    threshold: f32,
    reproject: &Reprojection,
    size: (usize, usize),
) -> Option<(Plane, Joint)> {
    let first = fit_plane_robust(samples, 3, threshold)?;
    let all = samples.len();
    let off = partition_off(samples, &first, 3.0 * threshold);
    let off = samples.get(..off).unwrap_or_default();
    let second = fit_plane_robust(off, 3, threshold).filter(|p| {
        let near = off
            .iter()
            .filter(|s| (s[2] - p.at(s[0], s[1])).abs() <= threshold)
            .count();
        near as f64 >= SECOND_PLATE_SHARE * all as f64
    });
    let planes = (
        plate_plane(reproject, &first, size),
        second.and_then(|p| plate_plane(reproject, &p, size).map(|q| (p, q))),
    );
    let (Some(a), Some((second, b))) = planes else {
        return Some((first, Joint::Bead));
    };
    let tilt = libm::acosf(dot(a.normal, b.normal).clamp(-1.0, 1.0)).to_degrees();
    // Height of the second plate above the first, at the image centre.
    let (u, v) = (size.0 as f32 / 2.0, size.1 as f32 / 2.0);
    let step = reproject
        .point(u, v, second.at(u, v))
        .map_or(f32::NAN, |p| a.height(p));
    let lap = tilt <= LAP_TILT_DEG && (LAP_STEP_MM.0..=LAP_STEP_MM.1).contains(&step.abs());
    Some(match (lap, step > 0.0) {
        (false, _) => (first, Joint::Bead),
        (true, true) => (first, Joint::Lap { step_mm: step }),
        (true, false) => (second, Joint::Lap { step_mm: -step }),
    })
}

/// Move the samples farther than `distance` from `plane` to the front, in their order; returns
/// how many there are.
fn partition_off(samples: &mut [[f32; 3]], plane: &Plane, distance: f32) -> usize {
    let mut off = 0;
    for i in 0..samples.len() {
        let Some(&s) = samples.get(i) else { break };
        if (s[2] - plane.at(s[0], s[1])).abs() > distance {
            if let Some(slot) = samples.get_mut(off) {
                *slot = s;
            }
            off += 1;
        }
    }
    off
}

/// The plate's 3D plane from its disparity plane, through three well-spread image points of a
/// `(width, height)` frame.
///
/// ```
/// use weldstereo_core::geometry::{Plane, Reprojection};
/// use weldstereo_core::lockon::survey::plate_plane;
/// // f 1000 px, baseline 50 mm, principal point (320, 240): a plate at 200 mm is d = 250.
/// let q = [[1.0, 0.0, 0.0, -320.0], [0.0, 1.0, 0.0, -240.0], [0.0, 0.0, 0.0, 1000.0], [0.0, 0.0, 0.02, 0.0]];
/// let r = Reprojection::new(q).unwrap();
/// let p = plate_plane(&r, &Plane { a: 0.0, b: 0.0, c: 250.0 }, (640, 480)).unwrap();
/// assert!((p.normal[2].abs() - 1.0).abs() < 1e-6);
/// ```
pub fn plate_plane(
    reproject: &Reprojection,
    plane: &Plane,
    (w, h): (usize, usize),
) -> Option<PlatePlane> {
    let (w, h) = (w as f32, h as f32);
    let at = |u: f32, v: f32| reproject.point(u, v, plane.at(u, v));
    PlatePlane::through(
        at(0.1 * w, 0.1 * h)?,
        at(0.9 * w, 0.1 * h)?,
        at(0.5 * w, 0.9 * h)?,
    )
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
