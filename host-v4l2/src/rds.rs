//! A random-dot stereo pair with exact ground truth, for the demo and for tests that must not
//! depend on external data.

use crate::image_io::Grey;
use crate::pfm::FloatImage;

/// A synthetic rectified pair and its left-view disparity.
pub struct Stereogram {
    /// Left image.
    pub left: Grey,
    /// Right image.
    pub right: Grey,
    /// Left-view disparity in px (`inf` where the pixel is occluded in the right view).
    pub truth: FloatImage,
}

fn hash(mut v: u64) -> u64 {
    v ^= v >> 33;
    v = v.wrapping_mul(0xff51_afd7_ed55_8ccd);
    v ^= v >> 33;
    v = v.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    v ^ (v >> 33)
}

/// Integer disparities: a background plane at `base` px and a raised rectangle at `base + step`.
pub fn generate(width: usize, height: usize, base: u16, step: u16, seed: u64) -> Stereogram {
    let d_at = |x: usize, y: usize| {
        let inside = x > width / 3 && x < 2 * width / 3 && y > height / 4 && y < 3 * height / 4;
        usize::from(if inside { base + step } else { base })
    };
    // The texture lives on the right view's pixels, smoothed a little so it is not pure noise.
    let tex = |xr: i64, y: usize| -> u8 {
        let h = |x: i64| (hash(seed ^ ((y as u64) << 32) ^ (x as u64)) & 0xff) as u32;
        ((h(xr) * 2 + h(xr - 1) + h(xr + 1)) / 4) as u8
    };
    let mut left = vec![0u8; width * height];
    let mut right = vec![0u8; width * height];
    let mut truth = vec![f32::INFINITY; width * height];
    for y in 0..height {
        for x in 0..width {
            right[y * width + x] = tex(x as i64, y);
            let d = d_at(x, y);
            left[y * width + x] = tex(x as i64 - d as i64, y);
            // Visible in the right view unless a nearer surface covers the matched pixel.
            let xr = x as i64 - d as i64;
            let covered = (x..width.min(x + 1 + usize::from(step) + d))
                .any(|x2| d_at(x2, y) > d && x2 as i64 - d_at(x2, y) as i64 == xr);
            if xr >= 0 && !covered {
                truth[y * width + x] = d as f32;
            }
        }
    }
    let grey = |pixels| Grey {
        width,
        height,
        pixels,
    };
    Stereogram {
        left: grey(left),
        right: grey(right),
        truth: FloatImage {
            width,
            height,
            values: truth,
        },
    }
}
