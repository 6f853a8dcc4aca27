//! Geometry: rectified disparities to millimetres, and robust plane and line fits.
//!
//! Arithmetic is `f32` for points and `f64` for fit sums, in a fixed order of operations with
//! no fused multiply-add, so every target gives the same bits (basic IEEE operations are
//! correctly rounded in hardware and in the soft-float routines alike).

use crate::disparity::{INVALID, SUBPIXEL_SCALE};
use crate::error::ConfigError;
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

/// A point in the rectified left camera's frame, mm (x right, y down, z forward).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Point {
    /// Right, mm.
    pub x: f32,
    /// Down, mm.
    pub y: f32,
    /// Forward (depth), mm.
    pub z: f32,
}

/// Disparity to 3D through the rectification's `Q` (OpenCV's convention:
/// `[X Y Z W]^T = Q [u v d 1]^T`, point `= (X, Y, Z) / W`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reprojection {
    q: [[f32; 4]; 4],
}

impl Reprojection {
    /// From a row-major `Q`; refuses non-finite entries and a `Q` without a baseline
    /// (`Q[3][2] = 0`).
    ///
    /// ```
    /// use weldstereo_core::geometry::Reprojection;
    /// // f = 1000 px, principal point (320, 240), baseline 40 mm, equal principal points.
    /// let q = [[1.0, 0.0, 0.0, -320.0], [0.0, 1.0, 0.0, -240.0],
    ///          [0.0, 0.0, 0.0, 1000.0], [0.0, 0.0, 1.0 / 40.0, 0.0]];
    /// let r = Reprojection::new(q).unwrap();
    /// let p = r.point(320.0, 240.0, 200.0).unwrap();
    /// assert_eq!((p.x, p.y, p.z), (0.0, 0.0, 200.0));
    /// assert!(Reprojection::new([[0.0; 4]; 4]).is_err());
    /// ```
    pub fn new(q: [[f64; 4]; 4]) -> Result<Self, ConfigError> {
        if q.iter().flatten().any(|v| !v.is_finite()) || q[3][2] == 0.0 {
            return Err(ConfigError::Reprojection);
        }
        let mut out = [[0f32; 4]; 4];
        for (o, row) in out.iter_mut().zip(q) {
            for (c, v) in o.iter_mut().zip(row) {
                *c = v as f32;
            }
        }
        Ok(Self { q: out })
    }

    /// Focal length times baseline, px mm (`Q[2][3] / Q[3][2]`, unsigned): a disparity `d`
    /// changes by `f b / z^2` px per mm of depth at depth `z`.
    ///
    /// ```
    /// use weldstereo_core::geometry::Reprojection;
    /// let q = [[1.0, 0.0, 0.0, -320.0], [0.0, 1.0, 0.0, -240.0],
    ///          [0.0, 0.0, 0.0, 1000.0], [0.0, 0.0, 1.0 / 40.0, 0.0]];
    /// assert!((Reprojection::new(q).unwrap().focal_baseline() - 40_000.0).abs() < 1e-2);
    /// ```
    pub fn focal_baseline(&self) -> f64 {
        libm::fabs(f64::from(self.q[2][3]) / f64::from(self.q[3][2]))
    }

    /// The point at rectified left pixel `(u, v)` with disparity `d` px; `None` at or beyond
    /// infinity (`W <= 0`).
    pub fn point(&self, u: f32, v: f32, d: f32) -> Option<Point> {
        let q = &self.q;
        let row = |r: &[f32; 4]| r[0] * u + r[1] * v + r[2] * d + r[3];
        let w = row(&q[3]);
        if w.is_nan() || w <= 0.0 {
            return None;
        }
        Some(Point {
            x: row(&q[0]) / w,
            y: row(&q[1]) / w,
            z: row(&q[2]) / w,
        })
    }

    /// [`point`](Self::point) for a matcher output in 1/16 px; `None` for
    /// [`INVALID`].
    ///
    /// ```
    /// use weldstereo_core::geometry::Reprojection;
    /// use weldstereo_core::disparity::INVALID;
    /// let q = [[1.0, 0.0, 0.0, -320.0], [0.0, 1.0, 0.0, -240.0],
    ///          [0.0, 0.0, 0.0, 1000.0], [0.0, 0.0, 1.0 / 40.0, 0.0]];
    /// let r = Reprojection::new(q).unwrap();
    /// assert_eq!(r.point_sub(320, 240, 200 * 16).unwrap().z, 200.0);
    /// assert!(r.point_sub(0, 0, INVALID).is_none());
    /// ```
    pub fn point_sub(&self, u: usize, v: usize, disparity: u16) -> Option<Point> {
        if disparity == INVALID {
            return None;
        }
        let d = f32::from(disparity) / f32::from(SUBPIXEL_SCALE);
        self.point(u as f32, v as f32, d)
    }

    /// The disparity (px) at which the ray through rectified left pixel `(u, v)` meets the
    /// plane `normal . p = offset` (mm); `None` where the ray runs along the plane or meets it
    /// at or beyond infinity.
    ///
    /// ```
    /// use weldstereo_core::geometry::Reprojection;
    /// let q = [[1.0, 0.0, 0.0, -320.0], [0.0, 1.0, 0.0, -240.0],
    ///          [0.0, 0.0, 0.0, 1000.0], [0.0, 0.0, 1.0 / 40.0, 0.0]];
    /// let r = Reprojection::new(q).unwrap();
    /// // The plane z = 200 mm, its normal towards the camera.
    /// assert_eq!(r.disparity_on_plane(100.0, 50.0, ([0.0, 0.0, -1.0], -200.0)), Some(200.0));
    /// assert_eq!(r.disparity_on_plane(100.0, 50.0, ([1.0, 0.0, 0.0], 0.0)), None);
    /// ```
    pub fn disparity_on_plane(
        &self,
        u: f32,
        v: f32,
        (normal, offset): ([f32; 3], f32),
    ) -> Option<f32> {
        // The point is (A + B d) / (C + D d) with A, C affine in (u, v): the plane's equation
        // is linear in d.
        let q = &self.q;
        let base = |r: &[f32; 4]| r[0] * u + r[1] * v + r[3];
        let along = |f: &dyn Fn(&[f32; 4]) -> f32| {
            normal[0] * f(&q[0]) + normal[1] * f(&q[1]) + normal[2] * f(&q[2])
        };
        let d = (offset * base(&q[3]) - along(&base)) / (along(&|r| r[2]) - offset * q[3][2]);
        (d.is_finite() && self.point(u, v, d).is_some()).then_some(d)
    }

    /// The disparity (px) of a point at depth `z` mm seen at column `u`, row `v`
    /// (inverse of [`point`](Self::point) in depth).
    ///
    /// ```
    /// use weldstereo_core::geometry::Reprojection;
    /// let q = [[1.0, 0.0, 0.0, -320.0], [0.0, 1.0, 0.0, -240.0],
    ///          [0.0, 0.0, 0.0, 1000.0], [0.0, 0.0, 1.0 / 40.0, 0.0]];
    /// let r = Reprojection::new(q).unwrap();
    /// assert_eq!(r.disparity_at_depth(200.0), Some(200.0));
    /// ```
    pub fn disparity_at_depth(&self, z: f32) -> Option<f32> {
        // Z / W = z with Z = q23 and W = q32 d + q33.
        let q = &self.q;
        let d = (q[2][3] / z - q[3][3]) / q[3][2];
        d.is_finite().then_some(d)
    }
}

/// `d = a u + b v + c`: a plane in disparity space (or any value over the image).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Plane {
    /// Change per column.
    pub a: f32,
    /// Change per row.
    pub b: f32,
    /// Value at `(0, 0)`.
    pub c: f32,
}

impl Plane {
    /// The plane's value at `(u, v)`.
    ///
    /// ```
    /// use weldstereo_core::geometry::Plane;
    /// assert_eq!(Plane { a: 0.5, b: -1.0, c: 10.0 }.at(4.0, 2.0), 10.0);
    /// ```
    pub fn at(&self, u: f32, v: f32) -> f32 {
        self.a * u + self.b * v + self.c
    }

    /// A band matcher's disparity `d` at pixel `(u, v)`, px: `d` counts 1/16 px above this
    /// plane (the band's start); NaN where `d` is [`INVALID`].
    ///
    /// ```
    /// use weldstereo_core::geometry::Plane;
    /// let band = Plane { a: 0.0, b: 0.5, c: 10.0 };
    /// assert_eq!(band.disparity_above(8, 3, 4), 12.5);
    /// assert!(band.disparity_above(0xffff, 3, 4).is_nan());
    /// ```
    pub fn disparity_above(&self, d: u16, u: usize, v: usize) -> f32 {
        if d == INVALID {
            return f32::NAN;
        }
        f32::from(d) / f32::from(SUBPIXEL_SCALE) + self.at(u as f32, v as f32)
    }
}

/// Least-squares sums for a [`Plane`] through `(u, v, d)` samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlaneFit {
    n: f64,
    s: [f64; 9],
}

impl PlaneFit {
    /// Add a sample.
    pub fn add(&mut self, u: f32, v: f32, d: f32) {
        let (u, v, d) = (f64::from(u), f64::from(v), f64::from(d));
        self.n += 1.0;
        for (s, t) in self
            .s
            .iter_mut()
            .zip([u, v, d, u * u, u * v, v * v, u * d, v * d, d * d])
        {
            *s += t;
        }
    }

    /// Samples added.
    pub fn count(&self) -> usize {
        self.n as usize
    }

    /// The least-squares plane; `None` for fewer than 3 samples or collinear ones.
    ///
    /// ```
    /// use weldstereo_core::geometry::{Plane, PlaneFit};
    /// let mut fit = PlaneFit::default();
    /// for (u, v) in [(0.0, 0.0), (10.0, 0.0), (0.0, 10.0), (10.0, 10.0)] {
    ///     fit.add(u, v, 2.0 * u - v + 3.0);
    /// }
    /// let p = fit.solve().unwrap();
    /// assert!((p.a - 2.0).abs() < 1e-5 && (p.b + 1.0).abs() < 1e-5 && (p.c - 3.0).abs() < 1e-4);
    /// ```
    pub fn solve(&self) -> Option<Plane> {
        if self.n < 3.0 {
            return None;
        }
        let [su, sv, sd, suu, suv, svv, sud, svd, _] = self.s;
        let m = Matrix3::new(suu, suv, su, suv, svv, sv, su, sv, self.n);
        let x = m.lu().solve(&Vector3::new(sud, svd, sd))?;
        let p = Plane {
            a: x[0] as f32,
            b: x[1] as f32,
            c: x[2] as f32,
        };
        (p.a.is_finite() && p.b.is_finite() && p.c.is_finite()).then_some(p)
    }
}

/// Candidate planes [`fit_plane_robust`] tries.
const CANDIDATES: usize = 96;

/// A robust plane through `samples` (`[u, v, d]`) whose inliers lie within `threshold` of it:
/// the best of 96 planes through sample triples (drawn by a fixed generator, so the
/// result is deterministic), refined by `rounds` least-squares fits over its inliers. Tolerates
/// large outlier fractions (a bead standing on the plate, a pool, mismatches).
///
/// ```
/// use weldstereo_core::geometry::fit_plane_robust;
/// let mut s: Vec<[f32; 3]> = (0..100).map(|i| {
///     let (u, v) = ((i % 10) as f32 * 8.0, (i / 10) as f32 * 8.0);
///     [u, v, 0.1 * u + 0.2 * v + 5.0]
/// }).collect();
/// for o in s.iter_mut().take(30) { o[2] += 30.0; } // a bump
/// let p = fit_plane_robust(&s, 3, 0.5).unwrap();
/// assert!((p.a - 0.1).abs() < 1e-4 && (p.b - 0.2).abs() < 1e-4 && (p.c - 5.0).abs() < 1e-3);
/// ```
pub fn fit_plane_robust(samples: &[[f32; 3]], rounds: usize, threshold: f32) -> Option<Plane> {
    let n = samples.len();
    if n < 3 {
        return None;
    }
    let inliers = |p: &Plane| {
        samples
            .iter()
            .filter(|s| (s[2] - p.at(s[0], s[1])).abs() <= threshold)
            .count()
    };
    let mut seed = 0x2545_f491u32;
    let mut draw = || {
        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        samples.get((seed >> 8) as usize % n)
    };
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..CANDIDATES {
        let (Some(a), Some(b), Some(c)) = (draw(), draw(), draw()) else {
            continue;
        };
        let mut fit = PlaneFit::default();
        for s in [a, b, c] {
            fit.add(s[0], s[1], s[2]);
        }
        if let Some(p) = fit.solve() {
            let count = inliers(&p);
            if best.is_none_or(|(k, _)| count > k) {
                best = Some((count, p));
            }
        }
    }
    let (_, mut plane) = best?;
    for _ in 0..rounds {
        let mut fit = PlaneFit::default();
        for s in samples {
            if (s[2] - plane.at(s[0], s[1])).abs() <= threshold {
                fit.add(s[0], s[1], s[2]);
            }
        }
        plane = fit.solve()?;
    }
    Some(plane)
}

/// `y = a x + c`: a line (a plate's trace in a cross-section).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Line {
    /// Slope.
    pub a: f32,
    /// Value at `x = 0`.
    pub c: f32,
}

impl Line {
    /// The line's value at `x`.
    pub fn at(&self, x: f32) -> f32 {
        self.a * x + self.c
    }
}

/// Least-squares sums for a [`Line`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LineFit {
    n: f64,
    s: [f64; 4],
}

impl LineFit {
    /// Add a sample.
    pub fn add(&mut self, x: f32, y: f32) {
        let (x, y) = (f64::from(x), f64::from(y));
        self.n += 1.0;
        for (s, t) in self.s.iter_mut().zip([x, y, x * x, x * y]) {
            *s += t;
        }
    }

    /// Samples added.
    pub fn count(&self) -> usize {
        self.n as usize
    }

    /// The least-squares line; `None` for fewer than 2 distinct `x`.
    ///
    /// ```
    /// use weldstereo_core::geometry::LineFit;
    /// let mut fit = LineFit::default();
    /// fit.add(0.0, 1.0);
    /// fit.add(2.0, 5.0);
    /// let l = fit.solve().unwrap();
    /// assert_eq!((l.a, l.c), (2.0, 1.0));
    /// ```
    pub fn solve(&self) -> Option<Line> {
        let [sx, sy, sxx, sxy] = self.s;
        let m = Matrix2::new(sxx, sx, sx, self.n);
        let x = m.lu().solve(&Vector2::new(sxy, sy))?;
        let l = Line {
            a: x[0] as f32,
            c: x[1] as f32,
        };
        (self.n >= 2.0 && l.a.is_finite() && l.c.is_finite()).then_some(l)
    }
}
