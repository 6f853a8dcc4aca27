//! Middlebury-style evaluation of a disparity map against ground truth.

use crate::error::Error;
use crate::pfm::FloatImage;
use serde::Serialize;

/// Thresholds of the bad-δ figures, px.
pub const THRESHOLDS: [f32; 3] = [0.5, 1.0, 2.0];

/// Figures over one set of pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Figures {
    /// Pixels with known ground truth in the set.
    pub pixels: usize,
    /// Fraction of them with |d - gt| > 0.5 px, a pixel without estimate counting as bad.
    pub bad_0_5: f64,
    /// Same for 1 px.
    pub bad_1: f64,
    /// Same for 2 px.
    pub bad_2: f64,
    /// Fraction with a valid estimate.
    pub density: f64,
    /// Mean |d - gt| over pixels with a valid estimate, px.
    pub mae: f64,
}

/// Evaluation over all known pixels and, with a mask, over the masked ones.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Evaluation {
    /// All pixels with finite ground truth.
    pub all: Figures,
    /// Pixels with finite ground truth where the mask is set (e.g. non-occluded).
    pub masked: Option<Figures>,
}

fn known(v: f32) -> bool {
    v.is_finite()
}

fn figures(disp: &[f32], gt: &[f32], include: impl Fn(usize) -> bool) -> Figures {
    let (mut n, mut valid, mut sum) = (0usize, 0usize, 0f64);
    let mut bad = [0usize; 3];
    for (i, (&d, &g)) in disp.iter().zip(gt).enumerate() {
        if !known(g) || !include(i) {
            continue;
        }
        n += 1;
        if !d.is_finite() {
            bad.iter_mut().for_each(|b| *b += 1);
            continue;
        }
        valid += 1;
        let e = (d - g).abs();
        sum += f64::from(e);
        for (b, t) in bad.iter_mut().zip(THRESHOLDS) {
            if e > t {
                *b += 1;
            }
        }
    }
    let frac = |k: usize| if n == 0 { 0.0 } else { k as f64 / n as f64 };
    Figures {
        pixels: n,
        bad_0_5: frac(bad[0]),
        bad_1: frac(bad[1]),
        bad_2: frac(bad[2]),
        density: frac(valid),
        mae: if valid == 0 { 0.0 } else { sum / valid as f64 },
    }
}

/// Evaluate `disp` (non-finite = no estimate) against `gt` (non-finite = unknown); the mask, if
/// given, is `width * height` flags in the same row order.
pub fn evaluate(
    disp: &FloatImage,
    gt: &FloatImage,
    mask: Option<&[bool]>,
) -> Result<Evaluation, Error> {
    if (disp.width, disp.height) != (gt.width, gt.height) {
        return Err(Error(format!(
            "disparity is {}x{} but ground truth is {}x{}",
            disp.width, disp.height, gt.width, gt.height
        )));
    }
    if let Some(m) = mask {
        if m.len() != gt.values.len() {
            return Err(Error("mask size does not match the ground truth".into()));
        }
    }
    Ok(Evaluation {
        all: figures(&disp.values, &gt.values, |_| true),
        masked: mask.map(|m| figures(&disp.values, &gt.values, |i| m[i])),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_count_missing_estimates_as_bad() {
        let inf = f32::INFINITY;
        let gt = FloatImage {
            width: 4,
            height: 1,
            values: vec![10.0, 10.0, 10.0, inf],
        };
        let disp = FloatImage {
            width: 4,
            height: 1,
            values: vec![10.4, 11.5, inf, 3.0],
        };
        let e = evaluate(&disp, &gt, Some(&[true, false, true, true])).unwrap();
        assert_eq!(e.all.pixels, 3);
        assert!((e.all.bad_0_5 - 2.0 / 3.0).abs() < 1e-9);
        assert!((e.all.bad_1 - 2.0 / 3.0).abs() < 1e-9);
        assert!((e.all.bad_2 - 1.0 / 3.0).abs() < 1e-9);
        assert!((e.all.density - 2.0 / 3.0).abs() < 1e-9);
        assert!((e.all.mae - 0.95).abs() < 1e-6);
        let m = e.masked.unwrap();
        assert_eq!(m.pixels, 2);
        assert!((m.bad_2 - 0.5).abs() < 1e-9);
    }
}
