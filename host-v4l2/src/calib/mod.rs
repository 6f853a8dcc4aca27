//! Stereo calibration: OpenCV files in, rectification and the core's remap tables out.
//!
//! Conventions are OpenCV's: `K` camera matrices, `D = k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4]]]`,
//! `X_right = R * X_left + T`, rectified projections `P1 P2` (3x4), rotations `R1 R2` and the
//! disparity-to-depth matrix `Q`. Lengths are in the calibration's unit (usually mm).

pub mod storage;
mod table;

use crate::Error;
use nalgebra::{Matrix3, Matrix3x4, Matrix4, Rotation3, Vector2, Vector3};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use storage::{Entry, Keys, Value};
use weldstereo_core::rectify::{TableShape, NODE_FRAC_BITS};

/// Default remap grid step as `log2` px (16 px): the largest step whose interpolation stays
/// within 0.05 px of the exact map on OpenCV's sample rig (see `tests/calib.rs`).
pub const DEFAULT_GRID_LOG2: u8 = 4;

/// Shortest baseline accepted, in calibration units: below it depth is meaningless.
pub const MIN_BASELINE: f64 = 1e-6;

/// One camera's intrinsics.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Camera matrix.
    pub k: Matrix3<f64>,
    /// Distortion `k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4` (missing ones zero).
    pub d: [f64; 12],
}

impl Camera {
    /// Normalised, undistorted coordinates to raw pixels (OpenCV's model).
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        let [k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4] = self.d;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial =
            (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) + r2 * (s1 + s2 * r2);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y + r2 * (s3 + s4 * r2);
        let k = &self.k;
        Vector2::new(
            k[(0, 0)] * xd + k[(0, 1)] * yd + k[(0, 2)],
            k[(1, 1)] * yd + k[(1, 2)],
        )
    }

    /// Raw pixels to normalised, undistorted coordinates by OpenCV's fixed-point iteration.
    pub fn undistort(&self, px: Vector2<f64>, iterations: usize) -> Vector2<f64> {
        let [k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4] = self.d;
        let k = &self.k;
        let y0 = (px.y - k[(1, 2)]) / k[(1, 1)];
        let x0 = (px.x - k[(0, 2)] - k[(0, 1)] * y0) / k[(0, 0)];
        let (mut x, mut y) = (x0, y0);
        for _ in 0..iterations {
            let r2 = x * x + y * y;
            let icdist =
                (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))) / (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)));
            if icdist < 0.0 {
                return Vector2::new(x0, y0);
            }
            let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) + r2 * (s1 + s2 * r2);
            let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y + r2 * (s3 + s4 * r2);
            x = (x0 - dx) * icdist;
            y = (y0 - dy) * icdist;
        }
        Vector2::new(x, y)
    }
}

/// The rectification: OpenCV's `R1 R2 P1 P2 Q`.
#[derive(Clone, Debug, PartialEq)]
pub struct Rectification {
    /// Left rectifying rotation.
    pub r1: Matrix3<f64>,
    /// Right rectifying rotation.
    pub r2: Matrix3<f64>,
    /// Left rectified projection.
    pub p1: Matrix3x4<f64>,
    /// Right rectified projection.
    pub p2: Matrix3x4<f64>,
    /// Disparity-to-depth matrix.
    pub q: Matrix4<f64>,
}

impl Rectification {
    /// Rectified focal length, px.
    pub fn focal(&self) -> f64 {
        self.p1[(0, 0)]
    }

    /// Baseline from `P2`, in the calibration's unit.
    pub fn baseline(&self) -> f64 {
        -self.p2[(0, 3)] / self.p2[(0, 0)]
    }

    /// Disparity (px) of a point at depth `z` (calibration unit): `f B / z + cx1 - cx2`.
    pub fn disparity_at(&self, z: f64) -> f64 {
        self.focal() * self.baseline() / z + (self.p1[(0, 2)] - self.p2[(0, 2)])
    }

    /// Vertical field of view of the rectified image, degrees.
    pub fn vertical_fov_deg(&self, height: usize) -> f64 {
        let (f, cy) = (self.p1[(1, 1)], self.p1[(1, 2)]);
        ((cy / f).atan() + ((height as f64 - 1.0 - cy) / f).atan()).to_degrees()
    }

    /// `Q` from the projections, as `stereoRectify` builds it.
    fn q_from(p1: &Matrix3x4<f64>, p2: &Matrix3x4<f64>) -> Matrix4<f64> {
        let f = p1[(0, 0)];
        let tx = p2[(0, 3)] / p2[(0, 0)];
        let (cx1, cy1, cx2) = (p1[(0, 2)], p1[(1, 2)], p2[(0, 2)]);
        #[rustfmt::skip]
        let q = Matrix4::new(
            1.0, 0.0, 0.0, -cx1,
            0.0, 1.0, 0.0, -cy1,
            0.0, 0.0, 0.0, f,
            0.0, 0.0, -1.0 / tx, (cx1 - cx2) / tx,
        );
        q
    }
}

/// A stereo calibration with its rectification.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// Raw image width, px.
    pub width: usize,
    /// Raw image height, px.
    pub height: usize,
    /// Left camera.
    pub left: Camera,
    /// Right camera.
    pub right: Camera,
    /// Right camera from left.
    pub r: Matrix3<f64>,
    /// Right camera from left, calibration unit.
    pub t: Vector3<f64>,
    /// The rectification in use.
    pub rect: Rectification,
    /// Whether `rect` came from the files (`true`) or was computed.
    pub rect_given: bool,
    /// The files read.
    pub files: Vec<PathBuf>,
    /// Unshifted remap tables already fitted, shared by clones: lock-on and band matching
    /// build rectifiers on the same views, and a relock builds them again.
    tables: TableCache,
}

/// Fitted remap tables by `(camera, step_log2)`.
#[derive(Clone, Default)]
struct TableCache(Arc<Mutex<Vec<Cached>>>);

/// A remap table's shape and node offsets.
type Table = (TableShape, Vec<i16>);
/// A fitted table and its `(camera, step_log2)`.
type Cached = ((usize, u8), Table);

impl std::fmt::Debug for TableCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.0.lock().map_or(0, |t| t.len());
        write!(f, "TableCache({n})")
    }
}

/// Options of [`Calibration::load`].
#[derive(Clone, Copy, Debug)]
pub struct LoadOptions {
    /// Image size when the files do not give it (or to check it against).
    pub image_size: Option<(usize, usize)>,
    /// `stereoRectify`'s free scaling: 0 keeps only valid pixels, 1 keeps every source pixel.
    pub alpha: f64,
    /// Share one principal point between the views (`CALIB_ZERO_DISPARITY`); off keeps each
    /// view's own, as toed-in rigs need.
    pub zero_disparity: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self {
            image_size: None,
            alpha: 0.0,
            zero_disparity: true,
        }
    }
}

impl Calibration {
    /// Read and merge `files` (e.g. OpenCV's `intrinsics.yml` and `extrinsics.yml`), check every
    /// field, and take `R1 R2 P1 P2` from the files or compute them as `stereoRectify` does.
    pub fn load(files: &[PathBuf], opts: LoadOptions) -> Result<Self, Error> {
        let mut keys = Keys::default();
        for f in files {
            keys.merge_file(f)?;
        }
        let what = describe(files);
        let (width, height) = image_size(&keys, opts.image_size, &what)?;
        let left = camera(&keys, &["K1", "M1"], "D1", &what)?;
        let right = camera(&keys, &["K2", "M2"], "D2", &what)?;
        let r = rotation(&keys, &["R"], &what)?;
        let (tfile, t) = matrix(&keys, &["T"], &[(3, 1), (1, 3)], &what)?;
        let t = Vector3::new(t[0], t[1], t[2]);
        if t.norm() < MIN_BASELINE {
            return Err(Error::file(
                &tfile,
                format!("T: baseline is zero or near zero (|T| = {:.1e})", t.norm()),
            ));
        }
        let (rect, rect_given) = match given_rectification(&keys, &what)? {
            Some(rect) => (rect, true),
            None => (
                stereo_rectify(
                    &left,
                    &right,
                    &r,
                    &t,
                    (width, height),
                    (opts.alpha, opts.zero_disparity),
                )?,
                false,
            ),
        };
        check_rectification(&rect, &what)?;
        Ok(Self {
            width,
            height,
            left,
            right,
            r,
            t,
            rect,
            rect_given,
            files: files.to_vec(),
            tables: TableCache::default(),
        })
    }

    /// Raw source pixel of rectified pixel `(u, v)` of camera 0 (left) or 1 (right); `None` if
    /// the ray points behind the camera.
    pub fn source(&self, cam: usize, u: f64, v: f64) -> Option<Vector2<f64>> {
        self.source_through(cam, &self.unrectify(cam)?, u, v)
    }

    /// Rectified pixel to ray in camera `cam`'s frame (`(P R)^-1` of its 3x3 part).
    fn unrectify(&self, cam: usize) -> Option<Matrix3<f64>> {
        let (_, r, p) = self.view(cam);
        (p.fixed_view::<3, 3>(0, 0) * r).try_inverse()
    }

    /// [`source`](Self::source) with camera `cam`'s [`unrectify`](Self::unrectify) matrix.
    fn source_through(&self, cam: usize, m: &Matrix3<f64>, u: f64, v: f64) -> Option<Vector2<f64>> {
        let ray = m * Vector3::new(u, v, 1.0);
        if ray.z <= 0.0 {
            return None;
        }
        let (camera, _, _) = self.view(cam);
        Some(camera.distort(Vector2::new(ray.x / ray.z, ray.y / ray.z)))
    }

    /// Rectified position of raw pixel `px` of camera `cam` (inverse of [`source`](Self::source)).
    pub fn rectify_point(&self, cam: usize, px: Vector2<f64>) -> Vector2<f64> {
        let (camera, r, p) = self.view(cam);
        let n = camera.undistort(px, 50);
        let x = p.fixed_view::<3, 3>(0, 0) * r * Vector3::new(n.x, n.y, 1.0);
        Vector2::new(x.x / x.z, x.y / x.z)
    }

    fn view(&self, cam: usize) -> (&Camera, &Matrix3<f64>, &Matrix3x4<f64>) {
        if cam == 0 {
            (&self.left, &self.rect.r1, &self.rect.p1)
        } else {
            (&self.right, &self.rect.r2, &self.rect.p2)
        }
    }

    /// The core's remap table of camera `cam` for a rectified image the raw size, grid step
    /// `2^step_log2`: `(dx, dy)` per node in 1/64 px, fitted (least squares) to the exact map
    /// over every pixel whose source lies in or near the raw image.
    /// Fitted once per calibration (and its clones).
    pub fn remap_table(&self, cam: usize, step_log2: u8) -> Result<(TableShape, Vec<i16>), Error> {
        let key = (cam, step_log2);
        let cached = |t: &Vec<Cached>| {
            t.iter()
                .find(|(k, _)| *k == key)
                .map(|(_, table)| table.clone())
        };
        if let Some(table) = self.tables.0.lock().ok().and_then(|t| cached(&t)) {
            return Ok(table);
        }
        let table = self.remap_table_shifted(cam, step_log2, &|_, _| 0.0)?;
        if let Ok(mut t) = self.tables.0.lock() {
            t.push((key, table.clone()));
        }
        Ok(table)
    }

    /// [`remap_table`](Self::remap_table) with rectified pixel `(u, v)` taken from
    /// `(u - shift(u, v), v)`: a disparity `d` then reads `d - shift(u, v)`. With the plate's
    /// disparity plane as `shift`, the plate lands at disparity zero everywhere (the plane's
    /// homography folded into the table).
    pub fn remap_table_shifted(
        &self,
        cam: usize,
        step_log2: u8,
        shift: &(dyn Fn(f64, f64) -> f64 + Sync),
    ) -> Result<(TableShape, Vec<i16>), Error> {
        let shape = TableShape {
            width: self.width,
            height: self.height,
            step_log2,
        };
        let name = if cam == 0 { "left" } else { "right" };
        let m = self.unrectify(cam);
        let source = |u: usize, v: usize| {
            let (u, v) = (u as f64, v as f64);
            let s = m.and_then(|m| self.source_through(cam, &m, u - shift(u, v), v));
            s.ok_or_else(|| {
                Error(format!(
                    "calibration: {name} rectified pixel ({u}, {v}) looks behind the camera"
                ))
            })
        };
        let nodes = table::fit(shape, (self.width, self.height), source)?;
        let scale = f64::from(1u32 << NODE_FRAC_BITS);
        let mut out = Vec::with_capacity(shape.entries());
        for (i, off) in nodes.iter().enumerate() {
            let q = (off * scale).round();
            if q.abs() > f64::from(i16::MAX) {
                let node = i / 2;
                let (col, row) = (node % shape.cols(), node / shape.cols());
                return Err(Error(format!(
                    "calibration: {name} remap offset {off:.1} px at grid node ({col}, {row}) exceeds the table's +-512 px"
                )));
            }
            out.push(q as i16);
        }
        weldstereo_core::rectify::RemapTable::new(shape, &out)?;
        Ok((shape, out))
    }
}

fn image_size(
    keys: &Keys,
    given: Option<(usize, usize)>,
    what: &str,
) -> Result<(usize, usize), Error> {
    let read = |name: &str| -> Result<Option<usize>, Error> {
        match keys.get(&[name]) {
            None => Ok(None),
            Some((
                _,
                Entry {
                    value: Value::Scalar(x),
                    ..
                },
            )) if *x >= 2.0 && x.fract() == 0.0 => Ok(Some(*x as usize)),
            Some((_, e)) => Err(Error::file(&e.file, format!("{name}: not an image size"))),
        }
    };
    let file = match (read("image_width")?, read("image_height")?) {
        (Some(w), Some(h)) => Some((w, h)),
        _ => None,
    };
    match (file, given) {
        (Some(f), Some(g)) if f != g => Err(Error(format!(
            "{what}: image size {}x{} differs from the given {}x{}",
            f.0, f.1, g.0, g.1
        ))),
        (Some(s), _) | (None, Some(s)) => Ok(s),
        (None, None) => Err(Error(format!(
            "{what}: no image_width/image_height; give --image-size WxH"
        ))),
    }
}

/// Matrix `names` with one of the allowed shapes, as its file and row-major data.
fn matrix(
    keys: &Keys,
    names: &[&str],
    shapes: &[(usize, usize)],
    what: &str,
) -> Result<(PathBuf, Vec<f64>), Error> {
    let Some((name, entry)) = keys.get(names) else {
        return Err(Error(format!(
            "{what}: missing matrix {}",
            names.join(" or ")
        )));
    };
    let Value::Matrix(m) = &entry.value else {
        return Err(Error::file(&entry.file, format!("{name}: not a matrix")));
    };
    if !shapes.contains(&(m.rows, m.cols)) {
        let want: Vec<String> = shapes.iter().map(|(r, c)| format!("{r}x{c}")).collect();
        return Err(Error::file(
            &entry.file,
            format!(
                "{name}: is {}x{}, expected {}",
                m.rows,
                m.cols,
                want.join(" or ")
            ),
        ));
    }
    Ok((entry.file.clone(), m.data.clone()))
}

fn camera(keys: &Keys, k_names: &[&str], d_name: &str, what: &str) -> Result<Camera, Error> {
    let (file, k) = matrix(keys, k_names, &[(3, 3)], what)?;
    let k = Matrix3::from_row_slice(&k);
    let name = keys.get(k_names).map_or("K", |(n, _)| n);
    let zeros = [k[(1, 0)], k[(2, 0)], k[(2, 1)]];
    if k[(0, 0)] <= 0.0 || k[(1, 1)] <= 0.0 || zeros.iter().any(|z| *z != 0.0) || k[(2, 2)] != 1.0 {
        return Err(Error::file(
            &file,
            format!("{name}: not a camera matrix (needs fx, fy > 0, zeros below the diagonal, 1 in the corner)"),
        ));
    }
    let Some((_, entry)) = keys.get(&[d_name]) else {
        return Err(Error(format!("{what}: missing matrix {d_name}")));
    };
    let Value::Matrix(d) = &entry.value else {
        return Err(Error::file(&entry.file, format!("{d_name}: not a matrix")));
    };
    let n = d.data.len();
    if d.rows.min(d.cols) != 1 || ![4, 5, 8, 12, 14].contains(&n) {
        return Err(Error::file(
            &entry.file,
            format!(
                "{d_name}: {}x{} is not a list of 4, 5, 8, 12 or 14 distortion coefficients",
                d.rows, d.cols
            ),
        ));
    }
    if n == 14 && (d.data[12] != 0.0 || d.data[13] != 0.0) {
        return Err(Error::file(
            &entry.file,
            format!("{d_name}: tilted-sensor coefficients (tauX, tauY) are not supported"),
        ));
    }
    let mut coeffs = [0.0; 12];
    for (c, v) in coeffs.iter_mut().zip(&d.data) {
        *c = *v;
    }
    Ok(Camera { k, d: coeffs })
}

fn rotation(keys: &Keys, names: &[&str], what: &str) -> Result<Matrix3<f64>, Error> {
    let (file, data) = matrix(keys, names, &[(3, 3), (3, 1), (1, 3)], what)?;
    let name = keys.get(names).map_or("R", |(n, _)| n);
    if data.len() == 3 {
        // A rotation vector (Rodrigues), as OpenCV also accepts.
        return Ok(*Rotation3::new(Vector3::new(data[0], data[1], data[2])).matrix());
    }
    let r = Matrix3::from_row_slice(&data);
    let off = (r.transpose() * r - Matrix3::identity()).abs().max();
    if off > 1e-6 || r.determinant() < 0.0 {
        return Err(Error::file(
            &file,
            format!(
                "{name}: not a rotation (|R^T R - I| = {off:.1e}, det = {:.4})",
                r.determinant()
            ),
        ));
    }
    Ok(r)
}

fn given_rectification(keys: &Keys, what: &str) -> Result<Option<Rectification>, Error> {
    let present = ["R1", "R2", "P1", "P2"].map(|k| keys.get(&[k]).is_some());
    if present.iter().all(|p| !p) {
        return Ok(None);
    }
    let r1 = rotation(keys, &["R1"], what)?;
    let r2 = rotation(keys, &["R2"], what)?;
    let (_, p1) = matrix(keys, &["P1"], &[(3, 4)], what)?;
    let (_, p2) = matrix(keys, &["P2"], &[(3, 4)], what)?;
    let (p1, p2) = (
        Matrix3x4::from_row_slice(&p1),
        Matrix3x4::from_row_slice(&p2),
    );
    let q = match keys.get(&["Q"]) {
        Some(_) => Matrix4::from_row_slice(&matrix(keys, &["Q"], &[(4, 4)], what)?.1),
        None => Rectification::q_from(&p1, &p2),
    };
    Ok(Some(Rectification { r1, r2, p1, p2, q }))
}

/// The matcher needs a horizontal baseline with the second camera on the right.
fn check_rectification(rect: &Rectification, what: &str) -> Result<(), Error> {
    let (p1, p2) = (&rect.p1, &rect.p2);
    if p1[(0, 0)] <= 0.0 || p2[(0, 0)] <= 0.0 {
        return Err(Error(format!(
            "{what}: P1/P2: focal length is not positive"
        )));
    }
    if p2[(1, 3)].abs() > 1e-9 * p2[(0, 3)].abs().max(1.0) || p2[(0, 3)].abs() < 1e-9 {
        return Err(Error(format!(
            "{what}: P2: not a horizontal baseline (P2[0][3] = {}, P2[1][3] = {}); vertical stereo is not supported",
            p2[(0, 3)],
            p2[(1, 3)]
        )));
    }
    let f = p1[(1, 1)];
    if (p2[(1, 1)] - f).abs() > 1e-6 * f || (p2[(1, 2)] - p1[(1, 2)]).abs() > 1e-6 * f {
        return Err(Error(format!(
            "{what}: P1/P2: different vertical focal length or principal point; rectified rows would not align"
        )));
    }
    if rect.baseline() < 0.0 {
        return Err(Error(format!(
            "{what}: P2: the second camera is left of the first; swap the cameras"
        )));
    }
    Ok(())
}

/// Bouguet's rectification as OpenCV's `stereoRectify`: with `zero_disparity`
/// (`CALIB_ZERO_DISPARITY`) both views share one principal point, so points at infinity have
/// disparity 0; without it each view keeps its own horizontal principal point, which keeps a
/// toed-in rig's views centred (a point at the convergence distance then has disparity near 0).
pub fn stereo_rectify(
    left: &Camera,
    right: &Camera,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    size: (usize, usize),
    (alpha, zero_disparity): (f64, bool),
) -> Result<Rectification, Error> {
    // Split the rotation in half, then turn both views so the baseline lies along x.
    let om = Rotation3::from_matrix_unchecked(*r).scaled_axis();
    let r_half = *Rotation3::new(-om * 0.5).matrix();
    let t_half = r_half * t;
    let idx = if t_half.x.abs() > t_half.y.abs() {
        0
    } else {
        1
    };
    if idx != 0 {
        return Err(Error(
            "calibration: T: the baseline is vertical; weldstereo needs side-by-side cameras"
                .into(),
        ));
    }
    let c = t_half[idx];
    let mut uu = Vector3::zeros();
    uu[idx] = if c > 0.0 { 1.0 } else { -1.0 };
    let mut ww = t_half.cross(&uu);
    let nw = ww.norm();
    if nw > 0.0 {
        ww *= (c.abs() / t_half.norm()).acos() / nw;
    }
    let w_r = *Rotation3::new(ww).matrix();
    let r1 = w_r * r_half.transpose();
    let r2 = w_r * r_half;
    let t_rect = r2 * t;

    let (nx, ny) = (size.0 as f64, size.1 as f64);
    // Starting focal length: the mean fy (OpenCV 4.x+); the zoom below rescales it.
    let fc0 = (left.k[(1, 1)] + right.k[(1, 1)]) / 2.0;
    // Principal points: centre the undistorted image corners, then share them.
    let mut cc = [Vector2::zeros(); 2];
    for (k, (cam, rk)) in [(left, &r1), (right, &r2)].into_iter().enumerate() {
        let mut sum = Vector2::zeros();
        for (x, y) in [
            (0.0, 0.0),
            (nx - 1.0, 0.0),
            (0.0, ny - 1.0),
            (nx - 1.0, ny - 1.0),
        ] {
            let n = cam.undistort(Vector2::new(x, y), 5);
            let p = rk * Vector3::new(n.x, n.y, 1.0);
            sum += Vector2::new(p.x / p.z, p.y / p.z) * fc0;
        }
        cc[k] = Vector2::new((nx - 1.0) / 2.0, (ny - 1.0) / 2.0) - sum / 4.0;
    }
    let c_mid = (cc[0] + cc[1]) / 2.0;
    if zero_disparity {
        cc = [c_mid; 2];
    } else {
        cc[0].y = c_mid.y;
        cc[1].y = c_mid.y;
    }
    let projection = |f: f64, c: Vector2<f64>, tx: f64| {
        #[rustfmt::skip]
        let p = Matrix3x4::new(
            f, 0.0, c.x, tx * f,
            0.0, f, c.y, 0.0,
            0.0, 0.0, 1.0, 0.0,
        );
        p
    };
    let (p1, p2) = (
        projection(fc0, cc[0], 0.0),
        projection(fc0, cc[1], t_rect.x),
    );
    let scale = if alpha >= 0.0 {
        let alpha = alpha.min(1.0);
        let (in1, out1) = rectangles(left, &r1, &p1, size);
        let (in2, out2) = rectangles(right, &r2, &p2, size);
        let s0 = zoom(cc[0], size, &in1, f64::max).max(zoom(cc[1], size, &in2, f64::max));
        let s1 = zoom(cc[0], size, &out1, f64::min).min(zoom(cc[1], size, &out2, f64::min));
        s0 * (1.0 - alpha) + s1 * alpha
    } else {
        1.0
    };
    let f = fc0 * scale;
    let (p1, p2) = (projection(f, cc[0], 0.0), projection(f, cc[1], t_rect.x));
    let q = Rectification::q_from(&p1, &p2);
    Ok(Rectification { r1, r2, p1, p2, q })
}

/// `[x0, y0, x1, y1]` of a rectangle.
type Rect = [f64; 4];

/// Inscribed and bounding rectangles of the image border after rectification (OpenCV's
/// `getUndistortRectangles`: the border of a 9x9 grid of points, corners excluded).
fn rectangles(
    cam: &Camera,
    r: &Matrix3<f64>,
    p: &Matrix3x4<f64>,
    size: (usize, usize),
) -> (Rect, Rect) {
    const N: usize = 9;
    let (w, h) = ((size.0 - 1) as f64, (size.1 - 1) as f64);
    let mut inner = [f64::MIN, f64::MIN, f64::MAX, f64::MAX];
    let mut outer = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for y in 0..N {
        for x in 0..N {
            let border = x == 0 || x == N - 1 || y == 0 || y == N - 1;
            let corner = (x == 0 || x == N - 1) && (y == 0 || y == N - 1);
            // Only the border counts; OpenCV 4.6+ also skips the corners, where undistortion
            // is least reliable.
            if !border || corner {
                continue;
            }
            let raw = Vector2::new(x as f64 * w / (N - 1) as f64, y as f64 * h / (N - 1) as f64);
            let n = cam.undistort(raw, 5);
            let q = p.fixed_view::<3, 3>(0, 0) * r * Vector3::new(n.x, n.y, 1.0);
            let (px, py) = (q.x / q.z, q.y / q.z);
            outer = [
                outer[0].min(px),
                outer[1].min(py),
                outer[2].max(px),
                outer[3].max(py),
            ];
            if x == 0 {
                inner[0] = inner[0].max(px);
            }
            if x == N - 1 {
                inner[2] = inner[2].min(px);
            }
            if y == 0 {
                inner[1] = inner[1].max(py);
            }
            if y == N - 1 {
                inner[3] = inner[3].min(py);
            }
        }
    }
    (inner, outer)
}

/// The zoom that maps `rect` onto the image around `c`, combined over its four sides by `pick`.
fn zoom(c: Vector2<f64>, size: (usize, usize), rect: &Rect, pick: fn(f64, f64) -> f64) -> f64 {
    let (w, h) = (size.0 as f64, size.1 as f64);
    [
        c.x / (c.x - rect[0]),
        c.y / (c.y - rect[1]),
        (w - 1.0 - c.x) / (rect[2] - c.x),
        (h - 1.0 - c.y) / (rect[3] - c.y),
    ]
    .into_iter()
    .reduce(pick)
    .unwrap_or(1.0)
}

/// Name a file for messages.
pub fn describe(files: &[PathBuf]) -> String {
    files
        .iter()
        .map(|p| Path::new(p).display().to_string())
        .collect::<Vec<_>>()
        .join(" + ")
}
