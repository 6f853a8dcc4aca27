//! The weld in 3D: height field, materials, texture, and the true cross-section.
//!
//! Torch frame: `x` along the travel direction (the pool lies ahead, `x > 0`), `y` lateral,
//! `z` up from the lower plate's surface, mm. The freeze line (the pool's trailing edge) crosses
//! the bead's centre line at `x = 0`. Everything fixed to the plate (texture, ripples, the bead
//! size along the weld) is a function of the plate position `xp = x + travel`.

use super::scene::{Scene, WeldKind};
use std::f64::consts::TAU;

/// What a surface point is made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Material {
    /// Base metal.
    Plate,
    /// Solidified weld metal behind the freeze line.
    Bead,
    /// Molten metal ahead of it.
    Pool,
}

/// The bead's size at one plate position.
#[derive(Clone, Copy, Debug)]
pub struct Size {
    /// Bead width toe to toe, or fillet horizontal leg.
    pub width: f64,
    /// Bead height, or fillet vertical leg.
    pub height: f64,
    /// Fillet convexity (unused for beads).
    pub convexity: f64,
}

/// The scene's geometry at one moment.
pub struct World<'s> {
    s: &'s Scene,
    /// Distance travelled so far, mm.
    pub travel: f64,
    phase: [f64; 2],
}

impl<'s> World<'s> {
    /// The world after `travel` mm.
    pub fn new(s: &'s Scene, travel: f64) -> Self {
        let mut r = Hash(s.seed ^ 0x5eed);
        Self {
            s,
            travel,
            phase: [r.unit() * TAU, r.unit() * TAU],
        }
    }

    /// The size of the solid bead at plate position `xp`.
    pub fn size(&self, xp: f64) -> Size {
        let b = &self.s.bead;
        let wave =
            |k: usize| 1.0 + b.wander * (TAU * xp / b.wander_period_mm + self.phase[k]).sin();
        let (mut fw, mut fh) = (wave(0), wave(1));
        for st in &b.steps {
            if (st.at_mm..st.at_mm + st.length_mm).contains(&xp) {
                fw *= st.width_factor;
                fh *= st.height_factor;
            }
        }
        match b.kind {
            WeldKind::BeadOnPlate => Size {
                width: b.width_mm * fw,
                height: b.height_mm * fh,
                convexity: 0.0,
            },
            WeldKind::FilletLap => Size {
                width: b.leg_horizontal_mm * fw,
                height: (b.leg_vertical_mm * fw).min(b.plate_thickness_mm),
                convexity: b.convexity_mm * fh,
            },
        }
    }

    /// Height of the surface at torch position `(x, y)` and its material.
    pub fn surface(&self, x: f64, y: f64) -> (f64, Material) {
        let b = &self.s.bead;
        let pool_len = self.s.pool.length_mm;
        let xp = x + self.travel;
        let u = y - b.offset_mm;
        if x <= 0.0 {
            let size = self.size(xp);
            let (z, on_bead) = self.cross_section(u, size, xp, true);
            (
                z,
                if on_bead {
                    Material::Bead
                } else {
                    Material::Plate
                },
            )
        } else if x < pool_len {
            // The pool: the freeze-line cross-section shrinking to the pool's front (an
            // ellipsoid cap), with a crater under the arc.
            let k = (1.0 - (x / pool_len).powi(2)).max(0.0).sqrt();
            let at_freeze = self.size(self.travel);
            let crater = 1.0 - self.s.pool.crater * (-((x / pool_len - 0.65) / 0.2).powi(2)).exp();
            let size = Size {
                width: at_freeze.width * k.max(1e-3),
                height: at_freeze.height * k * crater,
                convexity: at_freeze.convexity * k,
            };
            let (z, on_bead) = self.cross_section(u, size, xp, false);
            (
                z,
                if on_bead {
                    Material::Pool
                } else {
                    Material::Plate
                },
            )
        } else {
            (self.joint(u), Material::Plate)
        }
    }

    /// The bare joint: a flat plate, or the lap joint's step at `u = 0`.
    fn joint(&self, u: f64) -> f64 {
        match self.s.bead.kind {
            WeldKind::BeadOnPlate => 0.0,
            WeldKind::FilletLap => {
                if u >= 0.0 {
                    self.s.bead.plate_thickness_mm
                } else {
                    0.0
                }
            }
        }
    }

    /// Height at lateral position `u` from the bead centre (bead) or the upper plate's edge
    /// (fillet), and whether the point is weld metal. `solid` adds ripples and undercut.
    fn cross_section(&self, u: f64, size: Size, xp: f64, solid: bool) -> (f64, bool) {
        let b = &self.s.bead;
        match b.kind {
            WeldKind::BeadOnPlate => {
                let half = size.width / 2.0;
                let s = u.abs() / half;
                if s < 1.0 {
                    let mut z = size.height * (1.0 - s.powf(b.shape));
                    if solid {
                        z += self.ripple(u, xp) * (1.0 - s * s);
                    }
                    (z, true)
                } else {
                    let groove = if solid {
                        self.groove(u.abs() - half)
                    } else {
                        0.0
                    };
                    (groove, false)
                }
            }
            WeldKind::FilletLap => {
                if u >= 0.0 {
                    return (b.plate_thickness_mm, false);
                }
                let s = -u / size.width;
                if s < 1.0 {
                    let mut z = size.height * (1.0 - s) + 4.0 * size.convexity * s * (1.0 - s);
                    if solid {
                        z += self.ripple(u, xp) * 4.0 * s * (1.0 - s);
                    }
                    (z, true)
                } else {
                    let groove = if solid {
                        self.groove(-u - size.width)
                    } else {
                        0.0
                    };
                    (groove, false)
                }
            }
        }
    }

    /// Ripples: arcs trailing behind the pool, frozen into the bead.
    fn ripple(&self, u: f64, xp: f64) -> f64 {
        let b = &self.s.bead;
        b.ripple_mm * (TAU * (xp + 0.08 * u * u) / b.ripple_pitch_mm).cos()
    }

    /// The undercut groove `d` mm outside a toe (negative height).
    fn groove(&self, d: f64) -> f64 {
        let b = &self.s.bead;
        let t = d / b.undercut_width_mm;
        if b.undercut_mm > 0.0 && (0.0..1.0).contains(&t) {
            -b.undercut_mm * (1.0 - (2.0 * t - 1.0).powi(2))
        } else {
            0.0
        }
    }

    /// Lowest and highest heights the surface can reach.
    pub fn height_range(&self) -> (f64, f64) {
        let b = &self.s.bead;
        let grow = (1.0 + b.wander)
            * b.steps
                .iter()
                .map(|s| s.width_factor.max(s.height_factor))
                .fold(1.0, f64::max);
        let top = match b.kind {
            WeldKind::BeadOnPlate => b.height_mm * grow,
            WeldKind::FilletLap => b.plate_thickness_mm + b.convexity_mm * grow,
        };
        (-b.undercut_mm - 0.1, top + b.ripple_mm + 0.1)
    }

    /// Surface grey level before lighting at torch `(x, y)`: texture fixed to the plate, or
    /// the pool's weak, drifting texture and oxide spots.
    pub fn albedo(&self, x: f64, y: f64, m: Material, time: f64) -> f64 {
        let look = &self.s.look;
        let (xp, seed) = (x + self.travel, self.s.seed);
        match m {
            Material::Plate => {
                let mill = fractal(xp, y, 0.25, 4, seed);
                // Grinding marks: fine streaks across the plate at a slant.
                let (a, c) = (0.35f64.cos(), 0.35f64.sin());
                let (gu, gv) = (a * xp + c * y, -c * xp + a * y);
                let marks = value_noise(gu / 3.0, gv / 0.06, seed ^ 7);
                look.plate + look.texture * (0.8 * mill + 0.35 * (marks - 0.5))
            }
            Material::Bead => look.bead + 0.6 * look.texture * fractal(xp, y, 0.2, 3, seed ^ 11),
            Material::Pool => {
                let drift = 0.8 * time;
                let weak = 6.0 * fractal(x - drift, y, 0.6, 2, seed ^ 13);
                let spot = self.oxide(x, y, time);
                (self.s.pool.brightness + weak) * (1.0 - 0.7 * spot)
            }
        }
    }

    /// Oxide spot coverage (0..1) at torch `(x, y)`: dark islands circling on the pool.
    fn oxide(&self, x: f64, y: f64, time: f64) -> f64 {
        let mut r = Hash(self.s.seed ^ 0x0c1de);
        let pool = self.s.pool.length_mm;
        let half = self.size(self.travel).width / 2.0;
        let mut cover: f64 = 0.0;
        for _ in 0..self.s.pool.oxide_spots {
            let (fx, fy, speed, radius) = (
                r.unit(),
                r.unit() * 2.0 - 1.0,
                r.unit(),
                0.25 + 0.35 * r.unit(),
            );
            let phase = fx + 0.15 * speed * time;
            let cx = pool * (0.1 + 0.5 * (phase.fract()));
            let cy = self.s.bead.offset_mm + 0.6 * half * fy * (1.0 - phase.fract());
            let d = ((x - cx).powi(2) + (y - cy).powi(2)).sqrt() / radius;
            cover = cover.max((1.0 - d * d).clamp(0.0, 1.0));
        }
        cover
    }
}

/// A deterministic stream of numbers (splitmix64).
pub struct Hash(pub u64);

impl Hash {
    /// The next 64 bits.
    pub fn bits(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix(self.0)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.bits() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Uniform in `[0, 1)` for a lattice point.
pub fn lattice(ix: i64, iy: i64, seed: u64) -> f64 {
    let h = mix(seed ^ mix((ix as u64).wrapping_mul(0x9e37_79b9) ^ mix(iy as u64)));
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in `[0, 1)` at lattice coordinates `(x, y)`.
pub fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (ix, iy) = (x0 as i64, y0 as i64);
    let v = |dx, dy| lattice(ix + dx, iy + dy, seed);
    let top = v(0, 0) + (v(1, 0) - v(0, 0)) * sx;
    let bottom = v(0, 1) + (v(1, 1) - v(0, 1)) * sx;
    top + (bottom - top) * sy
}

/// Octaves of value noise from `cell` mm down, centred on zero, about `[-0.5, 0.5]`.
pub fn fractal(x: f64, y: f64, cell: f64, octaves: u32, seed: u64) -> f64 {
    let (mut sum, mut amp, mut scale) = (0.0, 0.5, cell);
    for o in 0..octaves {
        sum += amp * (value_noise(x / scale, y / scale, seed.wrapping_add(u64::from(o))) - 0.5);
        amp *= 0.6;
        scale *= 2.2;
    }
    sum * 1.6
}
