//! Whole raw frames through the core's streaming rectifier.

use crate::calib::Calibration;
use crate::image_io::Grey;
use crate::Error;
use serde::Serialize;
use std::path::Path;
use weldstereo_core::rectify::{
    RectifiedRow, RectifyConfig, RemapTable, StereoRectifier, TableShape,
};

/// Default limit on raw rows per camera ring.
pub const DEFAULT_MAX_RING_ROWS: usize = 128;

/// Memory figures of a rectifier.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct RectifierMemory {
    /// Remap grid step, px.
    pub grid_step: usize,
    /// Remap table bytes per camera.
    pub table_bytes: usize,
    /// Raw rows in the left ring.
    pub ring_rows_left: usize,
    /// Raw rows in the right ring.
    pub ring_rows_right: usize,
    /// Bytes of both rings.
    pub ring_bytes: usize,
    /// Working memory of the core rectifier (rings and output rows), bytes.
    pub working_memory_bytes: usize,
    /// Tables plus working memory, bytes.
    pub total_bytes: usize,
}

/// A calibration's remap tables and the storage of the core rectifier.
pub struct FrameRectifier {
    cfg: RectifyConfig,
    shape: TableShape,
    left: Vec<i16>,
    right: Vec<i16>,
    storage: Vec<u64>,
    memory: RectifierMemory,
    name: String,
    /// Rectified rows whose left view is computed (see [`Self::set_left_rows`]).
    left_rows: std::ops::Range<usize>,
}

impl FrameRectifier {
    /// Build the tables of `cal` on a `2^grid_log2` px grid and size the rectifier.
    pub fn new(cal: &Calibration, grid_log2: u8, max_ring_rows: usize) -> Result<Self, Error> {
        Self::shifted(cal, grid_log2, max_ring_rows, &|_, _| 0.0)
    }

    /// [`new`](Self::new) with the right view shifted by `shift(u, v)` px (see
    /// [`Calibration::remap_table_shifted`]): the matcher then sees `d - shift(u, v)`.
    pub fn shifted(
        cal: &Calibration,
        grid_log2: u8,
        max_ring_rows: usize,
        shift: &(dyn Fn(f64, f64) -> f64 + Sync),
    ) -> Result<Self, Error> {
        let (shape, left) = cal.remap_table(0, grid_log2)?;
        let (_, right) = cal.remap_table_shifted(1, grid_log2, shift)?;
        let cfg = RectifyConfig {
            raw_width: cal.width,
            raw_height: cal.height,
            max_ring_rows,
        };
        let (tl, tr) = (
            RemapTable::new(shape, &left)?,
            RemapTable::new(shape, &right)?,
        );
        let (ring_rows_left, ring_rows_right) = cfg.ring_rows(&tl, &tr)?;
        let words = cfg.working_memory_words(&tl, &tr)?;
        let memory = RectifierMemory {
            grid_step: shape.step(),
            table_bytes: tl.bytes(),
            ring_rows_left,
            ring_rows_right,
            ring_bytes: (ring_rows_left + ring_rows_right) * cal.width,
            working_memory_bytes: words * 8,
            total_bytes: words * 8 + tl.bytes() + tr.bytes(),
        };
        Ok(Self {
            cfg,
            shape,
            left,
            right,
            storage: vec![0; words],
            memory,
            name: crate::calib::describe(&cal.files),
            left_rows: 0..usize::MAX,
        })
    }

    /// Rectified rows per frame.
    pub fn height(&self) -> usize {
        self.shape.height
    }

    /// Memory figures.
    pub fn memory(&self) -> RectifierMemory {
        self.memory
    }

    /// The left (0) or right (1) remap table as the core applies it.
    pub fn table(&self, cam: usize) -> Result<RemapTable<'_>, Error> {
        let nodes = if cam == 0 { &self.left } else { &self.right };
        Ok(RemapTable::new(self.shape, nodes)?)
    }

    /// Refuse a frame whose size is not the calibration's.
    pub fn check(&self, path: &Path, img: &Grey) -> Result<(), Error> {
        if (img.width, img.height) != (self.cfg.raw_width, self.cfg.raw_height) {
            return Err(Error::file(
                path,
                format!(
                    "image is {}x{} but the calibration ({}) is for {}x{}",
                    img.width, img.height, self.name, self.cfg.raw_width, self.cfg.raw_height
                ),
            ));
        }
        Ok(())
    }

    /// Push a raw pair through the core row by row; each rectified row goes to `sink`.
    pub fn run(
        &mut self,
        left: &Grey,
        right: &Grey,
        sink: impl FnMut(RectifiedRow<'_>),
    ) -> Result<(), Error> {
        self.run_window(left, right, 0..usize::MAX, sink)
    }

    /// Compute the left view only for these rectified rows in the next runs (all by default):
    /// the rows outside come out black and invalid.
    pub fn set_left_rows(&mut self, rows: std::ops::Range<usize>) {
        self.left_rows = rows;
    }

    /// [`run`](Self::run) computing the right view only for the rectified rows in `right_rows`
    /// (see [`StereoRectifier::set_right_rows`]).
    pub fn run_window(
        &mut self,
        left: &Grey,
        right: &Grey,
        right_rows: std::ops::Range<usize>,
        mut sink: impl FnMut(RectifiedRow<'_>),
    ) -> Result<(), Error> {
        let tl = RemapTable::new(self.shape, &self.left)?;
        let tr = RemapTable::new(self.shape, &self.right)?;
        let mut rect = StereoRectifier::new(self.cfg, tl, tr, &mut self.storage)?;
        rect.set_right_rows(right_rows);
        rect.set_left_rows(self.left_rows.clone());
        for y in 0..left.height.min(right.height) {
            rect.push_row(left.row(y), right.row(y), &mut sink)
                .map_err(|e| Error(format!("raw row {y}: {e}")))?;
        }
        rect.finish(&mut sink);
        Ok(())
    }

    /// Rectify a raw pair into whole images and their validity (1 = valid).
    pub fn rectify(&mut self, left: &Grey, right: &Grey) -> Result<Rectified, Error> {
        let (w, h) = (self.shape.width, self.shape.height);
        let mut out = Rectified {
            left: Grey {
                width: w,
                height: h,
                pixels: Vec::with_capacity(w * h),
            },
            right: Grey {
                width: w,
                height: h,
                pixels: Vec::with_capacity(w * h),
            },
            left_valid: Vec::with_capacity(w * h),
            right_valid: Vec::with_capacity(w * h),
        };
        self.run(left, right, |row| {
            out.left.pixels.extend_from_slice(row.left);
            out.right.pixels.extend_from_slice(row.right);
            out.left_valid.extend_from_slice(row.left_valid);
            out.right_valid.extend_from_slice(row.right_valid);
        })?;
        Ok(out)
    }
}

/// A rectified pair with per-pixel validity.
pub struct Rectified {
    /// Left image.
    pub left: Grey,
    /// Right image.
    pub right: Grey,
    /// Left validity, 1 = source inside the raw image.
    pub left_valid: Vec<u8>,
    /// Right validity.
    pub right_valid: Vec<u8>,
}
