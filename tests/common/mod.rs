//! Slow, obviously-correct full-frame references for every stage, and test images.
#![allow(dead_code)]

pub const INVALID: u16 = u16::MAX;

/// A grey image in a plain Vec, top row first.
#[derive(Clone)]
pub struct Img {
    pub w: usize,
    pub h: usize,
    pub px: Vec<u8>,
}

impl Img {
    pub fn at(&self, x: i64, y: i64) -> u8 {
        let x = x.clamp(0, self.w as i64 - 1) as usize;
        let y = y.clamp(0, self.h as i64 - 1) as usize;
        self.px[y * self.w + x]
    }
    pub fn row(&self, y: usize) -> &[u8] {
        &self.px[y * self.w..(y + 1) * self.w]
    }
}

pub struct Lcg(pub u64);
impl Lcg {
    pub fn next(&mut self) -> u32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 33) as u32
    }
}

pub fn random(w: usize, h: usize, seed: u64) -> Img {
    let mut r = Lcg(seed);
    Img {
        w,
        h,
        px: (0..w * h).map(|_| r.next() as u8).collect(),
    }
}

/// A pair: right is random texture, left is it shifted by a disparity that varies by region,
/// plus a little noise, so matching has real structure (and occlusions).
pub fn shifted_pair(w: usize, h: usize, seed: u64) -> (Img, Img) {
    let right = random(w, h, seed);
    let mut r = Lcg(seed ^ 0x5555);
    let mut left = right.clone();
    for y in 0..h {
        for x in 0..w {
            let d = if x > w / 3 && y > h / 3 { 9 } else { 4 } as i64;
            let noise = (r.next() % 7) as i64 - 3;
            left.px[y * w + x] =
                (right.at(x as i64 - d, y as i64) as i64 + noise).clamp(0, 255) as u8;
        }
    }
    (left, right)
}

pub fn structured(w: usize, h: usize, kind: u32) -> Img {
    let px = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            match kind {
                0 => 128,                           // flat: every census bit equal
                1 => ((x * 7 + y * 3) % 256) as u8, // ramp
                2 => {
                    if (x / 3 + y / 2) % 2 == 0 {
                        30
                    } else {
                        220
                    }
                } // checker
                _ => {
                    if x % 5 == 0 {
                        255
                    } else {
                        0
                    }
                } // stripes, saturated
            }
        })
        .collect();
    Img { w, h, px }
}

/// Census words of every pixel: bit i of the documented comparison order.
pub fn census(img: &Img, cw: u8, ch: u8, symmetric: bool) -> Vec<u64> {
    let (hw, hh) = (i64::from(cw / 2), i64::from(ch / 2));
    let mut offsets = Vec::new();
    for dy in -hh..=hh {
        for dx in -hw..=hw {
            offsets.push((dy, dx));
        }
    }
    let n = offsets.len();
    let mut out = vec![0u64; img.w * img.h];
    for y in 0..img.h as i64 {
        for x in 0..img.w as i64 {
            let mut word = 0u64;
            let mut bit = 0;
            for (i, &(dy, dx)) in offsets.iter().enumerate() {
                let set = if symmetric {
                    if i >= n / 2 {
                        continue;
                    }
                    img.at(x + dx, y + dy) < img.at(x - dx, y - dy)
                } else {
                    if i == n / 2 {
                        continue;
                    }
                    img.at(x + dx, y + dy) < img.at(x, y)
                };
                if set {
                    word |= 1 << bit;
                }
                bit += 1;
            }
            out[(y as usize) * img.w + x as usize] = word;
        }
    }
    out
}

/// Full cost volume [y][x][d]: Hamming distance plus min(|L - R| >> shift, cap); where the
/// right pixel is off the image, census bits + cap.
pub fn costs(
    (l, r): (&[u64], &[u64]),
    (li, ri): (&Img, &Img),
    min: usize,
    num: usize,
    bits: u32,
    (shift, cap): (u8, u8),
) -> Vec<u8> {
    let (w, h) = (li.w, li.h);
    let mut out = vec![0u8; w * h * num];
    for y in 0..h {
        for x in 0..w {
            for d in 0..num {
                let c = if x >= min + d {
                    let ham = (l[y * w + x] ^ r[y * w + x - min - d]).count_ones();
                    let diff = u32::from(li.px[y * w + x].abs_diff(ri.px[y * w + x - min - d]));
                    (ham + (diff >> shift).min(u32::from(cap))) as u8
                } else {
                    (bits + u32::from(cap)) as u8
                };
                out[(y * w + x) * num + d] = c;
            }
        }
    }
    out
}

/// The SGM recurrence over the whole volume (4 paths, 5 `from_right`), in u32, with the adaptive
/// P2.
pub fn sgm(
    c: &[u8],
    guide: &Img,
    num: usize,
    (p1, p2, gamma): (u32, u32, u32),
    from_right: bool,
) -> Vec<u16> {
    let (w, h) = (guide.w, guide.h);
    let mut sum = vec![0u32; w * h * num];
    let mut paths = vec![(-1i64, 0i64), (-1, -1), (0, -1), (1, -1)];
    if from_right {
        paths.push((1, 0));
    }
    for (dx, dy) in paths {
        let mut l = vec![0u32; w * h * num];
        for y in 0..h as i64 {
            // Within a row, a path must visit its previous pixel first: the right path runs
            // with x descending, the others ascending.
            let xs: Vec<i64> = if (dx, dy) == (1, 0) {
                (0..w as i64).rev().collect()
            } else {
                (0..w as i64).collect()
            };
            for x in xs {
                let (px, py) = (x + dx, y + dy);
                let here = ((y as usize) * w + x as usize) * num;
                let inside = px >= 0 && py >= 0 && px < w as i64;
                for d in 0..num {
                    let cost = u32::from(c[here + d]);
                    l[here + d] = if !inside {
                        cost
                    } else {
                        let prev = ((py as usize) * w + px as usize) * num;
                        let pl = &l[prev..prev + num];
                        let m = *pl.iter().min().unwrap();
                        let step = u32::from(guide.at(x, y).abs_diff(guide.at(px, py)));
                        let p2e = if gamma == 0 {
                            p2
                        } else {
                            (p2 * gamma / (gamma + step)).max(p1 + 1)
                        };
                        let mut best = pl[d].min(m + p2e);
                        if d > 0 {
                            best = best.min(pl[d - 1] + p1);
                        }
                        if d + 1 < num {
                            best = best.min(pl[d + 1] + p1);
                        }
                        cost + best - m
                    };
                }
            }
        }
        for (s, v) in sum.iter_mut().zip(&l) {
            *s += v;
        }
    }
    sum.into_iter().map(|v| u16::try_from(v).unwrap()).collect()
}

/// Box sum over clamped rows and columns.
pub fn boxsum(c: &[u8], w: usize, h: usize, num: usize, bw: usize, bh: usize) -> Vec<u16> {
    let (rx, ry) = ((bw / 2) as i64, (bh / 2) as i64);
    let mut out = vec![0u16; w * h * num];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            for d in 0..num {
                let mut s = 0u32;
                for yy in y - ry..=y + ry {
                    for xx in x - rx..=x + rx {
                        let (xc, yc) = (
                            xx.clamp(0, w as i64 - 1) as usize,
                            yy.clamp(0, h as i64 - 1) as usize,
                        );
                        s += u32::from(c[(yc * w + xc) * num + d]);
                    }
                }
                out[((y as usize) * w + x as usize) * num + d] = s as u16;
            }
        }
    }
    out
}

pub fn fit(kind: u8, m: i64, c: i64, p: i64) -> i64 {
    let den = match kind {
        1 => m + p - 2 * c,
        2 => m.max(p) - c,
        _ => return 0,
    };
    if den <= 0 {
        return 0;
    }
    // Nearest 1/16 of (m - p) / (2 den), halves rounded up.
    let v = ((16 * (m - p)) as f64 / (2 * den) as f64 + 0.5).floor() as i64;
    v.clamp(-8, 8)
}

/// Winner, uniqueness, subpixel and left-right check of one aggregated row.
pub fn select(
    s: &[u16],
    w: usize,
    min: usize,
    num: usize,
    uniq: u32,
    lr: Option<(u32, bool)>,
    fit_kind: u8,
) -> Vec<u16> {
    // lr: the left-right check's tolerance and whether occluded pixels are filled.
    let valid = |x: usize| (x + 1).saturating_sub(min).min(num);
    // The right view's winner at right pixel xr over every left pixel that can point at it.
    let right_winner = |xr: usize| {
        let mut rb = (u16::MAX, usize::MAX);
        for d in 0..num {
            let xl = xr + min + d;
            if xl < w && d < valid(xl) && s[xl * num + d] < rb.0 {
                rb = (s[xl * num + d], d);
            }
        }
        rb.1
    };
    let mut best = vec![usize::MAX; w];
    let mut out = vec![INVALID; w];
    for x in 0..w {
        let n = valid(x);
        let sx = &s[x * num..x * num + n];
        if n == 0 {
            continue;
        }
        let cost = *sx.iter().min().unwrap();
        let b = sx.iter().position(|&v| v == cost).unwrap();
        let rival = (0..n)
            .filter(|&d| d.abs_diff(b) > 1)
            .map(|d| sx[d])
            .min()
            .unwrap_or(u16::MAX);
        if uniq > 0 && u32::from(rival) * (100 - uniq) < u32::from(cost) * 100 {
            continue;
        }
        let off = if b > 0 && b + 1 < n {
            fit(fit_kind, sx[b - 1].into(), cost.into(), sx[b + 1].into())
        } else {
            0
        };
        best[x] = b;
        out[x] = (((min + b) as i64) * 16 + off) as u16;
    }
    let mut occluded = vec![false; w];
    if let Some((maxdiff, _)) = lr {
        for x in 0..w {
            if out[x] == INVALID {
                continue;
            }
            let xr = x - min - best[x];
            if (right_winner(xr) as i64 - best[x] as i64).unsigned_abs() > u64::from(maxdiff) {
                out[x] = INVALID;
                // Occluded: no disparity of x is the winner of the right pixel it points at.
                occluded[x] = (0..valid(x)).all(|d| right_winner(x - min - d) != d);
            }
        }
    }
    if lr.is_some_and(|(_, fill)| fill) {
        let measured = out.clone();
        for x in (0..w).filter(|&x| occluded[x]) {
            let before = measured[..x].iter().rev().find(|&&v| v != INVALID);
            let after = measured[x + 1..].iter().find(|&&v| v != INVALID);
            out[x] = *before.unwrap_or(&INVALID).min(after.unwrap_or(&INVALID));
        }
    }
    out
}

pub fn median(d: &[u16], w: usize, h: usize) -> Vec<u16> {
    let at = |x: i64, y: i64| {
        d[(y.clamp(0, h as i64 - 1) as usize) * w + x.clamp(0, w as i64 - 1) as usize]
    };
    let mut out = vec![0u16; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let mut v: Vec<u16> = (-1..=1)
                .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
                .map(|(dx, dy)| at(x + dx, y + dy))
                .collect();
            v.sort();
            out[(y as usize) * w + x as usize] = v[4];
        }
    }
    out
}
