//! Fitting the core's coarse remap grid to the exact map.
//!
//! The core interpolates node offsets bilinearly; sampling the exact map at the nodes leaves all
//! the curvature error on one side of each cell. A least-squares fit of the nodes over every
//! pixel halves the worst error for the same table size.

use crate::Error;
use nalgebra::Vector2;
use weldstereo_core::rectify::TableShape;

/// Raw pixels of margin around the raw image inside which the fit counts a pixel.
const MARGIN: f64 = 2.0;
/// Reweighting rounds after the least-squares fit.
const LAWSON_ROUNDS: usize = 6;
/// Conjugate-gradient iterations; the normal matrix is a well-conditioned bilinear mass matrix.
const ITERATIONS: usize = 40;

/// Node offsets `(dx, dy)` interleaved, in px, for `shape` over a raw image `raw` in size;
/// `source(u, v)` is the exact raw source of rectified pixel `(u, v)`.
pub fn fit(
    shape: TableShape,
    raw: (usize, usize),
    source: impl Fn(usize, usize) -> Result<Vector2<f64>, Error> + Sync,
) -> Result<Vec<f64>, Error> {
    let grid = Grid::new(shape);
    let mut targets = [Vec::new(), Vec::new()];
    let mut weights = Vec::with_capacity(shape.width * shape.height);
    let (rw, rh) = (raw.0 as f64 - 1.0, raw.1 as f64 - 1.0);
    for v in 0..shape.height {
        for u in 0..shape.width {
            let s = source(u, v)?;
            let near =
                (-MARGIN..=rw + MARGIN).contains(&s.x) && (-MARGIN..=rh + MARGIN).contains(&s.y);
            weights.push(if near { 1.0 } else { 0.0 });
            targets[0].push(s.x - u as f64);
            targets[1].push(s.y - v as f64);
        }
    }
    // The two axes are independent fits: one thread each.
    let fits: Vec<Result<Vec<f64>, Error>> = std::thread::scope(|scope| {
        let (grid, weights, source) = (&grid, &weights, &source);
        let jobs: Vec<_> = targets
            .iter()
            .enumerate()
            .map(|(axis, target)| {
                scope.spawn(move || fit_axis(grid, axis, target, weights, source))
            })
            .collect();
        jobs.into_iter()
            .map(|job| {
                job.join()
                    .unwrap_or_else(|_| Err(Error("remap table fit failed".into())))
            })
            .collect()
    });
    let mut out = vec![0.0; shape.entries()];
    for (axis, nodes) in fits.into_iter().enumerate() {
        for (i, n) in nodes?.into_iter().enumerate() {
            out[2 * i + axis] = n;
        }
    }
    Ok(out)
}

/// One axis's node offsets (`axis` 0: x, 1: y) fitted to `target`, the exact offsets per pixel.
fn fit_axis(
    grid: &Grid,
    axis: usize,
    target: &[f64],
    weights: &[f64],
    source: &impl Fn(usize, usize) -> Result<Vector2<f64>, Error>,
) -> Result<Vec<f64>, Error> {
    let shape = grid.shape;
    let mut nodes = Vec::with_capacity(grid.len());
    for row in 0..shape.rows() {
        for col in 0..shape.cols() {
            let (u, v) = (col * shape.step(), row * shape.step());
            let s = source(u, v)?;
            nodes.push(if axis == 0 {
                s.x - u as f64
            } else {
                s.y - v as f64
            });
        }
    }
    grid.solve(&mut nodes, target, weights, ITERATIONS);
    // Lawson's reweighting turns the least-squares fit towards the smallest worst error.
    let mut w = weights.to_vec();
    for _ in 0..LAWSON_ROUNDS {
        let mut total = 0.0;
        for (i, wi) in w.iter_mut().enumerate() {
            let e = (grid.at(&nodes, i) - target[i]).abs();
            *wi *= e;
            total += *wi;
        }
        if total <= 0.0 {
            break;
        }
        let norm = w.iter().filter(|x| **x > 0.0).count() as f64 / total;
        w.iter_mut().for_each(|x| *x *= norm);
        grid.solve(&mut nodes, target, &w, ITERATIONS / 4);
    }
    Ok(nodes)
}

/// The bilinear interpolation operator of a table shape.
struct Grid {
    shape: TableShape,
}

impl Grid {
    fn new(shape: TableShape) -> Self {
        Self { shape }
    }

    fn len(&self) -> usize {
        self.shape.cols() * self.shape.rows()
    }

    /// The four nodes and weights of pixel `(u, v)`.
    fn stencil(&self, u: usize, v: usize) -> [(usize, f64); 4] {
        let s = self.shape.step_log2;
        let step = self.shape.step() as f64;
        let (k, j) = (u >> s, v >> s);
        let fx = (u & (self.shape.step() - 1)) as f64 / step;
        let fy = (v & (self.shape.step() - 1)) as f64 / step;
        let cols = self.shape.cols();
        let at = |c: usize, r: usize| r * cols + c;
        [
            (at(k, j), (1.0 - fx) * (1.0 - fy)),
            (at(k + 1, j), fx * (1.0 - fy)),
            (at(k, j + 1), (1.0 - fx) * fy),
            (at(k + 1, j + 1), fx * fy),
        ]
    }

    /// The interpolated value of pixel `i` (row-major).
    fn at(&self, x: &[f64], i: usize) -> f64 {
        let w = self.shape.width;
        self.stencil(i % w, i / w)
            .iter()
            .map(|&(n, a)| a * x[n])
            .sum()
    }

    /// `A^T W b`.
    fn rhs(&self, b: &[f64], w: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.len()];
        let width = self.shape.width.max(1);
        let step = self.shape.step();
        // As in `matrix`: a cell's run of pixels sums in registers, in pixel order.
        for (v, (brow, wrow)) in b.chunks(width).zip(w.chunks(width)).enumerate() {
            for (cell, (bs, ws)) in brow.chunks(step).zip(wrow.chunks(step)).enumerate() {
                let u0 = cell * step;
                let nodes = self.stencil(u0, v).map(|(n, _)| n);
                let mut acc = nodes.map(|n| out[n]);
                for (du, (&bi, &wi)) in bs.iter().zip(ws).enumerate() {
                    if wi != 0.0 {
                        for (s, (_, a)) in acc.iter_mut().zip(self.stencil(u0 + du, v)) {
                            *s += a * wi * bi;
                        }
                    }
                }
                for (n, s) in nodes.iter().zip(acc) {
                    out[*n] = s;
                }
            }
        }
        out
    }

    /// `A^T W A`, assembled once per weighting: each node couples only with its 3x3
    /// neighbourhood, so a row is nine coefficients (neighbour `(dc, dr)` at
    /// `(dr + 1) * 3 + dc + 1`).
    fn matrix(&self, w: &[f64]) -> Vec<[f64; 9]> {
        // The stencil's nodes sit at these (dc, dr) from its first.
        const AT: [(isize, isize); 4] = [(0, 0), (1, 0), (0, 1), (1, 1)];
        let mut m = vec![[0.0; 9]; self.len()];
        let width = self.shape.width;
        let step = self.shape.step();
        for (v, row) in w.chunks(width.max(1)).enumerate() {
            // The pixels of one cell's run in a row share their four nodes: their sums stay in
            // registers for the run, added in the same order as one at a time, so the result
            // is the same to the bit without a chain of stores and reloads per pixel.
            for (cell, run) in row.chunks(step).enumerate() {
                let u0 = cell * step;
                let nodes = self.stencil(u0, v).map(|(n, _)| n);
                let mut acc = [[0.0f64; 4]; 4];
                for (i, p) in nodes.iter().enumerate() {
                    for (j, qa) in AT.iter().enumerate() {
                        acc[i][j] = m[*p][((qa.1 - AT[i].1 + 1) * 3 + qa.0 - AT[i].0 + 1) as usize];
                    }
                }
                for (du, &wi) in run.iter().enumerate() {
                    if wi == 0.0 {
                        continue;
                    }
                    let st = self.stencil(u0 + du, v);
                    for (i, &(_, a)) in st.iter().enumerate() {
                        for (j, &(_, c)) in st.iter().enumerate() {
                            acc[i][j] += a * c * wi;
                        }
                    }
                }
                for (i, p) in nodes.iter().enumerate() {
                    for (j, qa) in AT.iter().enumerate() {
                        m[*p][((qa.1 - AT[i].1 + 1) * 3 + qa.0 - AT[i].0 + 1) as usize] = acc[i][j];
                    }
                }
            }
        }
        m
    }

    /// `M x` for a matrix from [`matrix`](Self::matrix).
    fn apply(&self, m: &[[f64; 9]], x: &[f64]) -> Vec<f64> {
        let (cols, rows) = (self.shape.cols() as isize, self.shape.rows() as isize);
        let mut out = vec![0.0; x.len()];
        for (n, (o, row)) in out.iter_mut().zip(m).enumerate() {
            let (r, c) = (n as isize / cols, n as isize % cols);
            for dr in -1..=1 {
                for dc in -1..=1 {
                    let (rr, cc) = (r + dr, c + dc);
                    if (0..rows).contains(&rr) && (0..cols).contains(&cc) {
                        let k = ((dr + 1) * 3 + dc + 1) as usize;
                        *o += row[k] * x[(rr * cols + cc) as usize];
                    }
                }
            }
        }
        out
    }

    /// Least-squares nodes by conjugate gradients on the normal equations, from `x`.
    fn solve(&self, x: &mut [f64], b: &[f64], w: &[f64], iterations: usize) {
        let dot = |a: &[f64], c: &[f64]| a.iter().zip(c).map(|(p, q)| p * q).sum::<f64>();
        let rhs = self.rhs(b, w);
        let m = self.matrix(w);
        let ax = self.apply(&m, x);
        let mut r: Vec<f64> = rhs.iter().zip(&ax).map(|(p, q)| p - q).collect();
        let mut p = r.clone();
        let mut rr = dot(&r, &r);
        for _ in 0..iterations {
            if rr < 1e-20 {
                break;
            }
            let ap = self.apply(&m, &p);
            let alpha = rr / dot(&p, &ap);
            for i in 0..x.len() {
                x[i] += alpha * p[i];
                r[i] -= alpha * ap[i];
            }
            let next = dot(&r, &r);
            for i in 0..p.len() {
                p[i] = r[i] + next / rr * p[i];
            }
            rr = next;
        }
    }
}
