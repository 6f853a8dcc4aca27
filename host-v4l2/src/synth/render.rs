//! Ray casting the weld's height field through two calibrated pinhole cameras.

use super::scene::Scene;
use super::world::{lattice, Material, World};
use crate::calib::{Camera, Rectification};
use crate::image_io::Grey;
use nalgebra::{Matrix3, Vector2, Vector3};
use std::sync::{Arc, OnceLock};

/// One camera placed in the torch frame.
#[derive(Clone, Debug)]
pub struct View {
    /// Intrinsics and distortion.
    pub camera: Camera,
    /// World-to-camera rotation (rows: image right, image down, forward).
    pub r_wc: Matrix3<f64>,
    /// Centre of projection, torch frame, mm.
    pub centre: Vector3<f64>,
    /// Image size.
    pub width: usize,
    /// Image size.
    pub height: usize,
    /// Every pixel's [`ray`](Self::ray), computed on first use: a session renders the same
    /// rays every frame, and undistorting them is a tenth of a frame's work.
    pub rays: Rays,
}

/// A view's rays, row-major, filled once and shared by the view's clones (a raised view has the
/// same rays).
#[derive(Clone, Default)]
pub struct Rays(Arc<OnceLock<Vec<Vector3<f64>>>>);

impl std::fmt::Debug for Rays {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.0.get().map_or(0, Vec::len);
        write!(f, "Rays({n})")
    }
}

impl View {
    /// A camera at `centre` looking at `target`, its image's up as close to `up` as it can be.
    pub fn looking_at(
        camera: Camera,
        centre: Vector3<f64>,
        target: Vector3<f64>,
        up: Vector3<f64>,
        size: (usize, usize),
    ) -> Self {
        let forward = (target - centre).normalize();
        let right = forward.cross(&up).normalize();
        let down = forward.cross(&right);
        let r_wc = Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
        Self {
            camera,
            r_wc,
            centre,
            width: size.0,
            height: size.1,
            rays: Rays::default(),
        }
    }

    /// Unit direction (torch frame) of every raw pixel, row-major.
    fn all_rays(&self) -> &[Vector3<f64>] {
        self.rays.0.get_or_init(|| {
            let mut rays = vec![Vector3::zeros(); self.width * self.height];
            per_pixel(&mut rays, self.width, |x, y| self.ray(x as f64, y as f64));
            rays
        })
    }

    /// Unit direction (torch frame) of raw pixel `(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        let n = self.camera.undistort(Vector2::new(u, v), 10);
        (self.r_wc.transpose() * Vector3::new(n.x, n.y, 1.0)).normalize()
    }

    /// The view `dz` mm higher above the plate, looking the same way.
    pub fn raised(&self, dz: f64) -> Self {
        Self {
            centre: self.centre + Vector3::new(0.0, 0.0, dz),
            ..self.clone()
        }
    }

    /// Raw pixel of a torch-frame point, `None` behind the camera.
    pub fn project(&self, p: Vector3<f64>) -> Option<Vector2<f64>> {
        let c = self.r_wc * (p - self.centre);
        (c.z > 0.0).then(|| self.camera.distort(Vector2::new(c.x / c.z, c.y / c.z)))
    }

    /// The point in camera coordinates.
    pub fn to_camera(&self, p: Vector3<f64>) -> Vector3<f64> {
        self.r_wc * (p - self.centre)
    }
}

/// Heights on a regular grid over the visible part of the plate, for fast ray marching.
struct Grid {
    x0: f64,
    y0: f64,
    step: f64,
    nx: usize,
    ny: usize,
    z: Vec<f32>,
    /// The highest height each [`BLOCK`]-cell block's interpolation can reach, row-major, so a
    /// ray high above a block skips the interpolation.
    tops: Vec<f32>,
    blocks_x: usize,
    per_step: f64,
}

/// Cells per side of a [`Grid`] block.
const BLOCK: usize = 16;
/// Rounding allowance of the block test, mm: a bilinear interpolation exceeds its corners'
/// maximum by a few ulps at most, far below this.
const TOP_MARGIN: f64 = 1e-6;

impl Grid {
    fn new(world: &World<'_>, (x0, x1, y0, y1): (f64, f64, f64, f64), step: f64) -> Self {
        let nx = ((x1 - x0) / step).ceil() as usize + 1;
        let ny = ((y1 - y0) / step).ceil() as usize + 1;
        let mut z = vec![0f32; nx * ny];
        per_pixel(&mut z, nx, |ix, iy| {
            let (x, y) = (x0 + ix as f64 * step, y0 + iy as f64 * step);
            world.surface(x, y).0 as f32
        });
        let (tops, blocks_x) = block_tops(&z, nx, ny);
        Self {
            x0,
            y0,
            step,
            nx,
            ny,
            z,
            tops,
            blocks_x,
            per_step: 1.0 / step,
        }
    }

    /// Whether `p` lies on or under the height field.
    fn below(&self, p: Vector3<f64>) -> bool {
        // The block is found with a multiplication, which may land a cell off the division's
        // cell; each block's top covers its neighbours too, so the test still holds.
        let bx = ((p.x - self.x0) * self.per_step).clamp(0.0, (self.nx - 1) as f64) as usize;
        let by = ((p.y - self.y0) * self.per_step).clamp(0.0, (self.ny - 1) as f64) as usize;
        let block = (by / BLOCK) * self.blocks_x + bx / BLOCK;
        let top = self
            .tops
            .get(block)
            .map_or(f64::INFINITY, |&t| f64::from(t));
        if p.z > top + TOP_MARGIN {
            return false;
        }
        let (gx, gy) = self.cell(p.x, p.y);
        p.z <= self.height_at(gx, gy)
    }

    /// Grid coordinates of `(x, y)`, clamped into the grid.
    fn cell(&self, x: f64, y: f64) -> (f64, f64) {
        let gx = ((x - self.x0) / self.step).clamp(0.0, (self.nx - 1) as f64 - 1e-9);
        let gy = ((y - self.y0) / self.step).clamp(0.0, (self.ny - 1) as f64 - 1e-9);
        (gx, gy)
    }

    /// Bilinear height at grid coordinates from [`cell`](Self::cell).
    fn height_at(&self, gx: f64, gy: f64) -> f64 {
        let (ix, iy) = (gx as usize, gy as usize);
        let (fx, fy) = (gx - ix as f64, gy - iy as f64);
        let at = |dx: usize, dy: usize| {
            let i = (iy + dy).min(self.ny - 1) * self.nx + (ix + dx).min(self.nx - 1);
            f64::from(self.z[i])
        };
        let top = at(0, 0) + (at(1, 0) - at(0, 0)) * fx;
        let bottom = at(0, 1) + (at(1, 1) - at(0, 1)) * fx;
        top + (bottom - top) * fy
    }
}

/// Each block's highest grid height over its cells and those of the blocks around it (a point
/// in a block's last cells interpolates from the next block's first).
fn block_tops(z: &[f32], nx: usize, ny: usize) -> (Vec<f32>, usize) {
    let (bx, by) = (nx.div_ceil(BLOCK), ny.div_ceil(BLOCK));
    let mut own = vec![f32::NEG_INFINITY; bx * by];
    for (i, h) in z.iter().enumerate() {
        let b = (i / nx / BLOCK) * bx + (i % nx) / BLOCK;
        if let Some(top) = own.get_mut(b) {
            *top = top.max(*h);
        }
    }
    let mut tops = own.clone();
    for (i, top) in tops.iter_mut().enumerate() {
        let (x, y) = ((i % bx) as isize, (i / bx) as isize);
        for (dx, dy) in (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (dx, dy))) {
            let (nx_, ny_) = (x + dx, y + dy);
            if (0..bx as isize).contains(&nx_) && (0..by as isize).contains(&ny_) {
                let n = ny_ as usize * bx + nx_ as usize;
                *top = top.max(own.get(n).copied().unwrap_or(f32::NEG_INFINITY));
            }
        }
    }
    (tops, bx)
}

/// March step along a ray, mm; then bisection to 1/64 of it.
const MARCH_MM: f64 = 0.08;
/// Height grid spacing, mm.
const GRID_MM: f64 = 0.04;

/// Render one camera's raw frame of `world` at `time` s; `frame` seeds the sensor noise.
pub fn render(
    scene: &Scene,
    world: &World<'_>,
    view: &View,
    time: f64,
    frame: u64,
    cam: u64,
) -> Grey {
    let (zmin, zmax) = world.height_range();
    let bounds = footprint(view, zmin);
    let grid = Grid::new(world, bounds, GRID_MM);
    let arc = Vector3::new(0.65 * scene.pool.length_mm, scene.bead.offset_mm, 6.0);
    let glare_at = view.project(arc);
    let (w, h) = (view.width, view.height);
    let rays = view.all_rays();
    let mut pixels = vec![0u8; w * h];
    per_pixel(&mut pixels, w, |x, y| {
        let (u, v) = (x as f64, y as f64);
        let Some(&dir) = rays.get(y * w + x) else {
            return 0;
        };
        let mut value = match hit(view.centre, dir, &grid, (zmin, zmax)) {
            Some(p) => shade(world, view, p, arc, time),
            None => 0.0,
        };
        if let Some(g) = glare_at {
            let r2 = ((u - g.x).powi(2) + (v - g.y).powi(2)) / scene.pool.glare_radius_px.powi(2);
            value += scene.pool.glare * ((-r2).exp() + 0.15 / (1.0 + r2 / 9.0));
        }
        let index = (y * w + x) as u64;
        value *= scene.look.exposure;
        value += scene.look.noise * gaussian(scene.seed, frame, cam, index);
        value.round().clamp(0.0, 255.0) as u8
    });
    Grey {
        width: w,
        height: h,
        pixels,
    }
}

/// The true disparity (px, NaN where a ray meets no surface) of every pixel of the rectified
/// left image of `rect`: a ray through each rectified pixel from `left`'s centre, its hit's depth
/// `Z` in the rectified frame, and `d = cx1 - cx2 - P2[0,3] / Z`, the disparity a perfect
/// matcher finds on the rectified pair.
pub fn true_disparity(world: &World<'_>, left: &View, rect: &Rectification) -> Vec<f32> {
    let (zmin, zmax) = world.height_range();
    let bounds = footprint(left, zmin);
    let grid = Grid::new(world, bounds, GRID_MM);
    let (p1, p2) = (&rect.p1, &rect.p2);
    let (f, cx1, cy, cx2) = (p1[(0, 0)], p1[(0, 2)], p1[(1, 2)], p2[(0, 2)]);
    // Rectified left frame -> torch frame, and back.
    let to_world = left.r_wc.transpose() * rect.r1.transpose();
    let to_rect = rect.r1 * left.r_wc;
    let w = left.width;
    let mut out = vec![f32::NAN; w * left.height];
    per_pixel(&mut out, w, |x, y| {
        let (u, v) = (x as f64, y as f64);
        let ray = (to_world * Vector3::new((u - cx1) / f, (v - cy) / f, 1.0)).normalize();
        hit(left.centre, ray, &grid, (zmin, zmax))
            .map(|p| (to_rect * (p - left.centre)).z)
            .filter(|&z| z > 0.0)
            .map_or(f32::NAN, |z| (cx1 - cx2 - p2[(0, 3)] / z) as f32)
    });
    out
}

/// `out[y * w + x] = f(x, y)` over a `w`-wide image, its rows shared among up to 8 threads.
fn per_pixel<T: Send>(out: &mut [T], w: usize, f: impl Fn(usize, usize) -> T + Sync) {
    let w = w.max(1);
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(8);
    let rows_per = out.len().div_ceil(w).div_ceil(threads).max(1);
    let f = &f;
    std::thread::scope(|scope| {
        for (t, chunk) in out.chunks_mut(rows_per * w).enumerate() {
            scope.spawn(move || {
                for (i, px) in chunk.iter_mut().enumerate() {
                    *px = f(i % w, t * rows_per + i / w);
                }
            });
        }
    });
}

/// The torch-frame rectangle the camera sees on the plane `z`, with a margin.
fn footprint(view: &View, z: f64) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    let (w, h) = ((view.width - 1) as f64, (view.height - 1) as f64);
    for i in 0..=8 {
        let f = f64::from(i) / 8.0;
        for (u, v) in [(f * w, 0.0), (f * w, h), (0.0, f * h), (w, f * h)] {
            let d = view.ray(u, v);
            let t = if d.z < -1e-6 {
                (z - view.centre.z) / d.z
            } else {
                1000.0
            };
            let p = view.centre + d * t.min(1000.0);
            x0 = x0.min(p.x);
            x1 = x1.max(p.x);
            y0 = y0.min(p.y);
            y1 = y1.max(p.y);
        }
    }
    let clamp = |v: f64| v.clamp(-200.0, 200.0);
    (
        clamp(x0 - 2.0),
        clamp(x1 + 2.0),
        clamp(y0 - 2.0),
        clamp(y1 + 2.0),
    )
}

/// First point where the ray from `origin` along `dir` meets the height field.
fn hit(
    origin: Vector3<f64>,
    dir: Vector3<f64>,
    grid: &Grid,
    (zmin, zmax): (f64, f64),
) -> Option<Vector3<f64>> {
    if dir.z >= -1e-6 {
        return None;
    }
    let t0 = ((zmax - origin.z) / dir.z).max(0.0);
    let t1 = (zmin - origin.z) / dir.z;
    let below = |t: f64| grid.below(origin + dir * t);
    let mut t = t0;
    while t < t1 {
        let next = (t + MARCH_MM).min(t1);
        if below(next) {
            let (mut lo, mut hi) = (t, next);
            for _ in 0..6 {
                let mid = 0.5 * (lo + hi);
                if below(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return Some(origin + dir * hi);
        }
        t = next;
    }
    Some(origin + dir * t1)
}

/// Grey level of the surface at `p` lit by the arc.
fn shade(world: &World<'_>, view: &View, p: Vector3<f64>, arc: Vector3<f64>, time: f64) -> f64 {
    let (_, material) = world.surface(p.x, p.y);
    let e = 0.02;
    let dzdx = (world.surface(p.x + e, p.y).0 - world.surface(p.x - e, p.y).0) / (2.0 * e);
    let dzdy = (world.surface(p.x, p.y + e).0 - world.surface(p.x, p.y - e).0) / (2.0 * e);
    let n = Vector3::new(-dzdx, -dzdy, 1.0).normalize();
    let to_light = arc - p;
    let l = to_light.normalize();
    let lambert = n.dot(&l).max(0.0);
    let falloff = 1.0 / (1.0 + to_light.norm_squared() / 2500.0);
    let albedo = world.albedo(p.x, p.y, material, time);
    match material {
        Material::Pool => {
            let view_dir = (view.centre - p).normalize();
            let half = (l + view_dir).normalize();
            albedo + 120.0 * n.dot(&half).max(0.0).powi(40)
        }
        _ => albedo * (0.5 + 0.5 * lambert) * (0.75 + 0.5 * falloff),
    }
}

/// Standard normal sample for one pixel of one frame (Box-Muller on two lattice values).
fn gaussian(seed: u64, frame: u64, cam: u64, index: u64) -> f64 {
    let key = seed ^ (frame << 40) ^ (cam << 38);
    let a = lattice(index as i64, 0, key).max(1e-12);
    let b = lattice(index as i64, 1, key);
    (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The block test only skips interpolations whose answer it knows: `below` agrees with the
    /// interpolated height everywhere, near block edges, off the grid and near the surface.
    #[test]
    fn block_test_agrees_with_the_interpolated_height() {
        let (nx, ny) = (53, 41);
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        // Mostly flat with a few tall spikes, so blocks' tops differ widely.
        let z: Vec<f32> = (0..nx * ny)
            .map(|_| {
                let h = next();
                (if h > 0.97 { 5.0 * h } else { 0.1 * h }) as f32
            })
            .collect();
        let (tops, blocks_x) = block_tops(&z, nx, ny);
        let grid = Grid {
            x0: -1.0,
            y0: 2.0,
            step: 0.04,
            nx,
            ny,
            z,
            tops,
            blocks_x,
            per_step: 1.0 / 0.04,
        };
        for _ in 0..200_000 {
            let x = -1.2 + 2.5 * next();
            let y = 1.8 + 2.0 * next();
            let (gx, gy) = grid.cell(x, y);
            let h = grid.height_at(gx, gy);
            let z = h + (next() - 0.5) * if next() < 0.5 { 1e-9 } else { 8.0 };
            let p = Vector3::new(x, y, z);
            assert_eq!(grid.below(p), z <= h, "at {p:?}, height {h}");
        }
    }
}
