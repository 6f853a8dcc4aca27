//! Whole frames through the streaming core, and disparity conversions for the file formats.

use crate::error::Error;
use crate::image_io::Grey;
use crate::pfm::FloatImage;
use crate::rectify::FrameRectifier;
use weldstereo_core::disparity::{INVALID, SUBPIXEL_SCALE};
use weldstereo_core::rectify::RectifiedRow;
use weldstereo_core::{StereoConfig, StereoMatcher};

/// A matcher with its own storage, for matching whole in-memory frames.
pub struct FrameMatcher {
    cfg: StereoConfig,
    storage: Vec<u64>,
}

impl FrameMatcher {
    /// The matcher's configuration.
    pub fn config(&self) -> &StereoConfig {
        &self.cfg
    }

    /// Set the grey level from which a pixel is glare and not matched (`None`: none is),
    /// for the next frames.
    pub fn set_glare(&mut self, glare: Option<u8>) {
        self.cfg.glare = glare;
    }

    /// Allocate the storage `cfg` needs.
    pub fn new(cfg: StereoConfig) -> Result<Self, Error> {
        let words = cfg.working_memory_words()?;
        Ok(Self {
            cfg,
            storage: vec![0; words],
        })
    }

    /// Working memory of the core matcher, bytes.
    pub fn working_memory_bytes(&self) -> usize {
        self.storage.len() * 8
    }

    /// Match one frame: rows go through the core one pair at a time; disparities in 1/16 px.
    pub fn run(&mut self, left: &Grey, right: &Grey) -> Result<Vec<u16>, Error> {
        if (left.width, left.height) != (right.width, right.height) {
            return Err(Error(format!(
                "left image is {}x{} but right image is {}x{}",
                left.width, left.height, right.width, right.height
            )));
        }
        if left.width != self.cfg.width {
            return Err(Error(format!(
                "image width {} does not match the configured width {}",
                left.width, self.cfg.width
            )));
        }
        let mut matcher = StereoMatcher::new(self.cfg, &mut self.storage)?;
        let w = left.width;
        let mut disp = vec![INVALID; w * left.height];
        let mut row = vec![0u16; w];
        let mut store = |y: u32, row: &[u16]| {
            let y = y as usize;
            if let Some(dst) = disp.get_mut(y * w..(y + 1) * w) {
                dst.copy_from_slice(row);
            }
        };
        for y in 0..left.height {
            let got = matcher
                .push_row(left.row(y), right.row(y), &mut row)
                .map_err(|e| Error(format!("row {y}: {e}")))?;
            if let Some(out_y) = got {
                store(out_y, &row);
            }
        }
        while let Some(out_y) = matcher.finish(&mut row) {
            store(out_y, &row);
        }
        Ok(disp)
    }
}

impl FrameMatcher {
    /// Match a raw pair: rows go through the core rectifier and straight on into the matcher,
    /// with their validity; no rectified frame is held. The matcher must be configured with
    /// `validity` on and the rectified width.
    pub fn run_raw(
        &mut self,
        rect: &mut FrameRectifier,
        left: &Grey,
        right: &Grey,
    ) -> Result<Vec<u16>, Error> {
        self.run_raw_with(rect, left, right, |_| {})
    }

    /// [`run_raw`](Self::run_raw), also lending each rectified row to `seen` on its way into
    /// the matcher (for stages that need the rectified pixels, without rectifying twice).
    pub fn run_raw_with(
        &mut self,
        rect: &mut FrameRectifier,
        left: &Grey,
        right: &Grey,
        seen: impl FnMut(&RectifiedRow<'_>),
    ) -> Result<Vec<u16>, Error> {
        self.run_raw_rows(rect, left, right, 0..usize::MAX, 0..usize::MAX, seen)
    }

    /// [`run_raw_with`](Self::run_raw_with) matching only the rectified rows in `rows` and the
    /// columns in `columns` (every row still goes to `seen` whole); pixels outside are
    /// [`INVALID`]. The matcher sees the window as an image of its own, so its first rows lack
    /// the semi-global paths from above, and its first columns those from the left.
    pub fn run_raw_rows(
        &mut self,
        rect: &mut FrameRectifier,
        left: &Grey,
        right: &Grey,
        rows: core::ops::Range<usize>,
        columns: core::ops::Range<usize>,
        seen: impl FnMut(&RectifiedRow<'_>),
    ) -> Result<Vec<u16>, Error> {
        let w = self.cfg.width;
        let mut disp = vec![INVALID; rect.height() * w];
        self.stream_raw_rows(rect, left, right, (rows, columns), seen, |y, row| {
            if let Some(d) = disp.get_mut(y * w..(y + 1) * w) {
                d.copy_from_slice(row);
            }
        })?;
        Ok(disp)
    }

    /// [`run_raw_rows`](Self::run_raw_rows) handing each disparity row to `emit` with its
    /// rectified row number as the matcher gives it out, instead of collecting a frame.
    pub fn stream_raw_rows(
        &mut self,
        rect: &mut FrameRectifier,
        left: &Grey,
        right: &Grey,
        (rows, columns): (core::ops::Range<usize>, core::ops::Range<usize>),
        mut seen: impl FnMut(&RectifiedRow<'_>),
        mut emit: impl FnMut(usize, &[u16]),
    ) -> Result<(), Error> {
        let w = self.cfg.width;
        let columns = columns.start.min(w)..columns.end.min(w);
        let cfg = StereoConfig {
            width: columns.len(),
            ..self.cfg
        };
        let mut matcher = StereoMatcher::new(cfg, &mut self.storage)?;
        let mut row = vec![INVALID; w];
        let mut next = rows.start;
        let mut failed = None;
        fn cut<'r>(r: &'r [u8], c: &core::ops::Range<usize>) -> &'r [u8] {
            r.get(c.clone()).unwrap_or_default()
        }
        rect.run_window(left, right, rows.clone(), |r| {
            seen(&r);
            if !rows.contains(&(r.y as usize)) {
                return;
            }
            let (l, r_) = (cut(r.left, &columns), cut(r.right, &columns));
            let (lv, rv) = (cut(r.left_valid, &columns), cut(r.right_valid, &columns));
            let out = row.get_mut(columns.clone()).unwrap_or_default();
            match matcher.push_row_masked(l, r_, lv, rv, out) {
                Ok(Some(_)) => {
                    emit(next, &row);
                    next += 1;
                }
                Ok(None) => {}
                Err(e) => {
                    if failed.is_none() {
                        failed = Some(Error(format!("rectified row {}: {e}", r.y)));
                    }
                }
            }
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
        while matcher
            .finish(row.get_mut(columns.clone()).unwrap_or_default())
            .is_some()
        {
            emit(next, &row);
            next += 1;
        }
        Ok(())
    }
}

/// 1/16 px disparities to float px, `inf` where invalid.
pub fn to_float(width: usize, height: usize, disp: &[u16]) -> FloatImage {
    let scale = f32::from(SUBPIXEL_SCALE);
    FloatImage {
        width,
        height,
        values: disp
            .iter()
            .map(|&d| {
                if d == INVALID {
                    f32::INFINITY
                } else {
                    f32::from(d) / scale
                }
            })
            .collect(),
    }
}

/// 1/16 px disparities to the 16-bit PNG convention: value x16, 0 = invalid. A valid disparity
/// of exactly 0 would read as invalid, so it is written as 1 (1/16 px).
pub fn to_png16(disp: &[u16]) -> Vec<u16> {
    disp.iter()
        .map(|&d| if d == INVALID { 0 } else { d.max(1) })
        .collect()
}

/// A colour preview: near is warm, far is cool, invalid is black.
pub fn preview(disp: &[u16], min: u16, num: u16) -> Vec<u8> {
    let lo = f32::from(min) * 16.0;
    let span = (f32::from(num) * 16.0).max(1.0);
    let mut rgb = Vec::with_capacity(disp.len() * 3);
    for &d in disp {
        if d == INVALID {
            rgb.extend_from_slice(&[0, 0, 0]);
            continue;
        }
        let t = ((f32::from(d) - lo) / span).clamp(0.0, 1.0);
        // A 'jet'-like ramp: blue, cyan, yellow, red.
        let r = (1.5 - (4.0 * t - 3.0).abs()).clamp(0.0, 1.0);
        let g = (1.5 - (4.0 * t - 2.0).abs()).clamp(0.0, 1.0);
        let b = (1.5 - (4.0 * t - 1.0).abs()).clamp(0.0, 1.0);
        rgb.extend_from_slice(&[(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8]);
    }
    rgb
}
