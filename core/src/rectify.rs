//! Streaming rectification: raw sensor rows in, rectified rows with a validity mask out.
//!
//! The map from a rectified pixel to its raw source pixel is held as a coarse [`RemapTable`]:
//! source offsets on a grid every `2^step_log2` px, in 1/64 px, bilinearly interpolated per
//! pixel in integer arithmetic, as FPGA rectifiers do. Each rectified pixel is then sampled
//! bilinearly from the raw rows with 1/256 px weights.
//!
//! Raw rows go into a ring. A rectified row leaves as soon as every raw row it reads has arrived;
//! the ring depth that guarantees this is computed from the tables at construction and refused
//! ([`ConfigError::RingTooDeep`]) above the configured maximum.
//!
//! A rectified pixel whose source lies outside the raw image is marked invalid (`0` in its
//! validity row) and filled with the nearest edge pixel rather than black, so it adds no false
//! texture to the census windows of its valid neighbours.

use crate::error::{ConfigError, RowError};
use crate::storage::Carver;

/// Fractional bits of the table's node offsets (1/64 px).
pub const NODE_FRAC_BITS: u32 = 6;
/// Fractional bits of the source coordinates the sampler applies (1/256 px).
pub const COORD_FRAC_BITS: u32 = 8;
/// Smallest grid step, as `log2` (4 px).
pub const MIN_STEP_LOG2: u8 = 2;
/// Largest grid step, as `log2` (64 px).
pub const MAX_STEP_LOG2: u8 = 6;

/// Size of the rectified image and the grid step of its remap table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TableShape {
    /// Rectified width in pixels.
    pub width: usize,
    /// Rectified height in pixels.
    pub height: usize,
    /// Grid step as `log2` of pixels.
    pub step_log2: u8,
}

impl TableShape {
    /// Grid step in pixels.
    ///
    /// ```
    /// use weldstereo_core::rectify::TableShape;
    /// assert_eq!(TableShape { width: 640, height: 480, step_log2: 4 }.step(), 16);
    /// ```
    pub const fn step(&self) -> usize {
        1 << self.step_log2
    }

    /// Grid columns: nodes at `u = 0, step, ...`, one past the last pixel.
    ///
    /// ```
    /// use weldstereo_core::rectify::TableShape;
    /// assert_eq!(TableShape { width: 640, height: 480, step_log2: 4 }.cols(), 41);
    /// ```
    pub const fn cols(&self) -> usize {
        (self.width.saturating_sub(1) >> self.step_log2) + 2
    }

    /// Grid rows, as [`cols`](Self::cols).
    pub const fn rows(&self) -> usize {
        (self.height.saturating_sub(1) >> self.step_log2) + 2
    }

    /// Entries (`i16`) of a table of this shape: an `(dx, dy)` pair per node.
    ///
    /// ```
    /// use weldstereo_core::rectify::TableShape;
    /// let shape = TableShape { width: 640, height: 480, step_log2: 4 };
    /// assert_eq!(shape.entries(), 2 * 41 * 31);
    /// ```
    pub const fn entries(&self) -> usize {
        2 * self.cols() * self.rows()
    }

    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        if self.width < 2 || self.height < 2 {
            return Err(ConfigError::ImageTooSmall {
                width: self.width,
                height: self.height,
            });
        }
        if !(MIN_STEP_LOG2..=MAX_STEP_LOG2).contains(&self.step_log2) {
            return Err(ConfigError::TableStep {
                step_log2: self.step_log2,
            });
        }
        // Node offsets reach 2^15 / 64 = 512 px; positions plus offsets must fit i32 at the
        // interpolation's fixed point.
        let bits = NODE_FRAC_BITS + 2 * u32::from(self.step_log2);
        let reach = self.width.max(self.height) as u64 + 1024;
        if reach << bits >= 1 << 31 {
            return Err(ConfigError::TableRange {
                width: self.width,
                height: self.height,
            });
        }
        Ok(())
    }

    /// Fixed-point bits of the interpolated (not yet rounded) coordinates.
    const fn interp_bits(&self) -> u32 {
        NODE_FRAC_BITS + 2 * self.step_log2 as u32
    }
}

/// One camera's remap table: for each grid node `(col, row)`, the raw source of rectified pixel
/// `(col * step, row * step)` as an offset `(dx, dy)` from that pixel, in 1/64 px. Entries are
/// row-major, `dx` then `dy`; the slice may live in flash.
#[derive(Clone, Copy, Debug)]
pub struct RemapTable<'t> {
    shape: TableShape,
    nodes: &'t [i16],
    /// Added to every node's `dx`, 1/64 px: a table whose offsets share a large common part
    /// (a plate's disparity folded into the right view) keeps only the rest in its `i16` nodes.
    dx_base: i32,
}

impl<'t> RemapTable<'t> {
    /// Wrap `nodes`; the length must be [`TableShape::entries`].
    ///
    /// ```
    /// use weldstereo_core::rectify::{RemapTable, TableShape};
    /// let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// let nodes = [0i16; 2 * 3 * 3];
    /// let table = RemapTable::new(shape, &nodes).unwrap();
    /// assert_eq!(table.bytes(), 36);
    /// assert!(RemapTable::new(shape, &nodes[1..]).is_err());
    /// ```
    pub fn new(shape: TableShape, nodes: &'t [i16]) -> Result<Self, ConfigError> {
        shape.validate()?;
        if nodes.len() != shape.entries() {
            return Err(ConfigError::TableLength {
                expected: shape.entries(),
                got: nodes.len(),
            });
        }
        Ok(Self {
            shape,
            nodes,
            dx_base: 0,
        })
    }

    /// [`new`](Self::new) with `dx_base` (1/64 px) added to every node's `dx`, so offsets far
    /// beyond the nodes' +-512 px (a near plate's disparity folded into the right table) fit.
    ///
    /// ```
    /// use weldstereo_core::rectify::{RemapTable, TableShape};
    /// let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// let nodes = [0i16; 2 * 3 * 3];
    /// let table = RemapTable::with_dx_base(shape, &nodes, -700 * 64).unwrap();
    /// assert_eq!(table.source(3, 5), Some(((3 - 700) * 256, 5 * 256)));
    /// assert_eq!(table.dx_base(), -700 * 64);
    /// ```
    pub fn with_dx_base(
        shape: TableShape,
        nodes: &'t [i16],
        dx_base: i32,
    ) -> Result<Self, ConfigError> {
        let table = Self::new(shape, nodes)?;
        // Positions plus offsets must still fit i32 at the interpolation's fixed point.
        let reach = (shape.width.max(shape.height) as u64 + 1024)
            .saturating_add(u64::from(dx_base.unsigned_abs()) >> NODE_FRAC_BITS);
        if reach << shape.interp_bits() >= 1 << 31 {
            return Err(ConfigError::TableRange {
                width: shape.width,
                height: shape.height,
            });
        }
        Ok(Self { dx_base, ..table })
    }

    /// The offset added to every node's `dx`, 1/64 px.
    pub fn dx_base(&self) -> i32 {
        self.dx_base
    }

    /// Fold a horizontal shift into this table: writes into `out` (as long as this table's
    /// nodes) the nodes of a table whose rectified pixel `(u, v)` is this table's pixel
    /// `(u - shift(u, v), v)`, and returns the `dx_base` to build it with
    /// ([`with_dx_base`](Self::with_dx_base)). With a plate's disparity plane as the shift of the
    /// right table, the plate lands at disparity zero over the whole image. `shift` is in px;
    /// each node reads this table between its two nearest nodes on the same row (linearly
    /// beyond the first and last), in integer 1/64 px. A shift varying over the image by more
    /// than the nodes' +-512 px around its value at the image centre is refused
    /// ([`ConfigError::FoldRange`]).
    ///
    /// ```
    /// use weldstereo_core::rectify::{RemapTable, TableShape};
    /// let shape = TableShape { width: 16, height: 8, step_log2: 2 };
    /// let identity = vec![0i16; shape.entries()];
    /// let base = RemapTable::new(shape, &identity).unwrap();
    /// let mut out = vec![0i16; shape.entries()];
    /// // A constant shift of 600.5 px, beyond the nodes' own reach.
    /// let dx_base = base.fold_into(|_, _| 600.5, &mut out).unwrap();
    /// let folded = RemapTable::with_dx_base(shape, &out, dx_base).unwrap();
    /// assert_eq!(folded.source(3, 2), Some(((3 * 256) - 600 * 256 - 128, 2 * 256)));
    /// ```
    pub fn fold_into(
        &self,
        shift: impl Fn(f32, f32) -> f32,
        out: &mut [i16],
    ) -> Result<i32, ConfigError> {
        let shape = self.shape;
        if out.len() != shape.entries() {
            return Err(ConfigError::TableLength {
                expected: shape.entries(),
                got: out.len(),
            });
        }
        let to_64 = |s: f32| {
            let q = libm::roundf(s * (1 << NODE_FRAC_BITS) as f32);
            if q.is_finite() {
                q.clamp(-((1i64 << 30) as f32), (1i64 << 30) as f32) as i64
            } else {
                0
            }
        };
        let centre = to_64(shift(shape.width as f32 / 2.0, shape.height as f32 / 2.0));
        let dx_base = -centre;
        let cell = (shape.step() as i64) << NODE_FRAC_BITS;
        let last_cell = shape.cols().saturating_sub(2) as i64;
        for row in 0..shape.rows() {
            for col in 0..shape.cols() {
                let (u, v) = (col * shape.step(), row * shape.step());
                let s = to_64(shift(u as f32, v as f32));
                let x = ((u as i64) << NODE_FRAC_BITS) - s;
                let k = x.div_euclid(cell).clamp(0, last_cell);
                let fx = x - k * cell;
                let (ax, ay) = self.node(k as usize, row);
                let (bx, by) = self.node(k as usize + 1, row);
                let lerp = |a: i32, b: i32| {
                    let (a, b) = (i64::from(a), i64::from(b));
                    a + ((b - a) * fx).div_euclid(cell)
                };
                let dx = lerp(ax, bx) - s - dx_base;
                let dy = lerp(ay, by);
                let i = 2 * (row * shape.cols() + col);
                let range = i64::from(i16::MIN)..=i64::from(i16::MAX);
                match (
                    out.get_mut(i..i + 2),
                    range.contains(&dx) && range.contains(&dy),
                ) {
                    (Some([ox, oy]), true) => {
                        *ox = dx as i16;
                        *oy = dy as i16;
                    }
                    _ => return Err(ConfigError::FoldRange { col, row }),
                }
            }
        }
        Ok(dx_base as i32)
    }

    /// The table's shape.
    pub fn shape(&self) -> TableShape {
        self.shape
    }

    /// Size of the node data in bytes.
    pub fn bytes(&self) -> usize {
        self.nodes.len() * 2
    }

    /// Raw source of rectified pixel `(u, v)` in 1/256 px, exactly as the sampler applies it;
    /// `None` outside the rectified image.
    ///
    /// ```
    /// use weldstereo_core::rectify::{RemapTable, TableShape};
    /// let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// // Every node shifted by (+1.5, -0.25) px.
    /// let nodes: Vec<i16> = (0..9).flat_map(|_| [96, -16]).collect();
    /// let table = RemapTable::new(shape, &nodes).unwrap();
    /// assert_eq!(table.source(3, 5), Some((4 * 256 + 128, 4 * 256 + 192)));
    /// ```
    pub fn source(&self, u: usize, v: usize) -> Option<(i32, i32)> {
        if u >= self.shape.width || v >= self.shape.height {
            return None;
        }
        let s = self.shape.step_log2;
        let k = u >> s;
        let n0 = self.row_node(k, v);
        let n1 = self.row_node(k + 1, v);
        Some(self.pixel(u, v, n0, n1))
    }

    /// Node `(col, row)` as `(dx, dy)`; zero outside the grid (never reached for valid shapes).
    fn node(&self, col: usize, row: usize) -> (i32, i32) {
        let i = 2 * (row * self.shape.cols() + col);
        let dx = self.nodes.get(i).copied().unwrap_or(0);
        let dy = self.nodes.get(i + 1).copied().unwrap_or(0);
        (i32::from(dx) + self.dx_base, i32::from(dy))
    }

    /// Column `k`'s node interpolated down to row `v`, in `NODE_FRAC_BITS + step_log2` bits.
    fn row_node(&self, k: usize, v: usize) -> (i32, i32) {
        let s = self.shape.step_log2;
        let (j, fy) = (v >> s, (v & ((1 << s) - 1)) as i32);
        let (ax, ay) = self.node(k, j);
        let (bx, by) = self.node(k, j + 1);
        ((ax << s) + (bx - ax) * fy, (ay << s) + (by - ay) * fy)
    }

    /// Pixel `u` of row `v` between its row nodes `n0` and `n1`, in 1/256 px.
    fn pixel(&self, u: usize, v: usize, n0: (i32, i32), n1: (i32, i32)) -> (i32, i32) {
        let s = self.shape.step_log2;
        let fx = (u & ((1 << s) - 1)) as i32;
        let bits = self.shape.interp_bits();
        let x = (n0.0 << s) + (n1.0 - n0.0) * fx + ((u as i32) << bits);
        let y = (n0.1 << s) + (n1.1 - n0.1) * fx + ((v as i32) << bits);
        let drop = bits - COORD_FRAC_BITS;
        (x >> drop, y >> drop)
    }

    /// Lowest and highest source `y` (1/256 px) over rectified row `v`. Pixels interpolate
    /// between adjacent row nodes, so the nodes bound the row exactly up to the last cell.
    fn row_span(&self, v: usize) -> (i32, i32) {
        let s = self.shape.step_log2;
        let drop = self.shape.interp_bits() - COORD_FRAC_BITS;
        let base = (v as i32) << self.shape.interp_bits();
        let (mut lo, mut hi) = (i32::MAX, i32::MIN);
        let mut see = |ny: i32| {
            let y = ((ny << s) + base) >> drop;
            lo = lo.min(y);
            hi = hi.max(y);
        };
        // The two node rows side by side (`row_node`'s `y`, without its lookups per node).
        let (j, fy) = (v >> s, (v & ((1 << s) - 1)) as i32);
        let run = 2 * self.shape.cols();
        match (
            self.nodes.get(j * run..(j + 1) * run),
            self.nodes.get((j + 1) * run..(j + 2) * run),
        ) {
            (Some(a), Some(b)) => {
                for (a, b) in a.chunks_exact(2).zip(b.chunks_exact(2)) {
                    let (ay, by) = (
                        i32::from(a.get(1).copied().unwrap_or(0)),
                        i32::from(b.get(1).copied().unwrap_or(0)),
                    );
                    see((ay << s) + (by - ay) * fy);
                }
            }
            _ => (0..self.shape.cols()).for_each(|k| see(self.row_node(k, v).1)),
        }
        (lo, hi)
    }

    /// First and last raw row the rectified rows `rows` read, within a raw image `raw_height`
    /// tall; `None` for no rows. A row's source `y` is linear in the row between two node
    /// rows, so the rows' first and last and the node rows between them bound the span.
    fn rows_raw_rows(
        &self,
        rows: core::ops::Range<usize>,
        raw_height: usize,
    ) -> Option<(usize, usize)> {
        let end = rows.end.min(self.shape.height);
        let last = end.checked_sub(1).filter(|l| *l >= rows.start)?;
        let step = 1usize << self.shape.step_log2;
        let nodes = (rows.start / step + 1..=last / step).map(|k| k * step);
        let at = core::iter::once(rows.start)
            .chain(nodes)
            .chain(core::iter::once(last));
        at.map(|v| self.raw_rows(v, raw_height))
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
    }

    /// First and last raw row rectified row `v` reads, within a raw image `raw_height` tall.
    fn raw_rows(&self, v: usize, raw_height: usize) -> (usize, usize) {
        let (lo, hi) = self.row_span(v);
        let last = raw_height.saturating_sub(1) as i32;
        let first = (lo >> COORD_FRAC_BITS).clamp(0, last);
        let end = ((hi >> COORD_FRAC_BITS) + 1).clamp(0, last);
        (first as usize, end as usize)
    }
}

/// Sizes of the raw images and the ring limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RectifyConfig {
    /// Raw sensor width in pixels.
    pub raw_width: usize,
    /// Raw sensor height in pixels.
    pub raw_height: usize,
    /// Most raw rows either camera's ring may hold.
    pub max_ring_rows: usize,
}

impl RectifyConfig {
    /// Raw rows each camera's ring needs for these tables: `(left, right)`.
    ///
    /// Rectified row `v` is emitted when both cameras have every raw row it reads, so after the
    /// last raw row either camera needs; the ring must reach back from there to the first row
    /// `v` reads.
    ///
    /// ```
    /// use weldstereo_core::rectify::{RectifyConfig, RemapTable, TableShape};
    /// let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// let identity = [0i16; 18];
    /// let table = RemapTable::new(shape, &identity).unwrap();
    /// let cfg = RectifyConfig { raw_width: 8, raw_height: 8, max_ring_rows: 64 };
    /// assert_eq!(cfg.ring_rows(&table, &table), Ok((2, 2)));
    /// ```
    pub fn ring_rows(
        &self,
        left: &RemapTable<'_>,
        right: &RemapTable<'_>,
    ) -> Result<(usize, usize), ConfigError> {
        self.validate(left, right)?;
        let (mut need_l, mut need_r, mut arrived) = (1, 1, 0);
        for v in 0..left.shape.height {
            let (lo_l, hi_l) = left.raw_rows(v, self.raw_height);
            let (lo_r, hi_r) = right.raw_rows(v, self.raw_height);
            arrived = arrived.max(hi_l).max(hi_r);
            need_l = need_l.max(arrived + 1 - lo_l.min(arrived));
            need_r = need_r.max(arrived + 1 - lo_r.min(arrived));
        }
        let needed = need_l.max(need_r);
        if needed > self.max_ring_rows {
            return Err(ConfigError::RingTooDeep {
                needed,
                max: self.max_ring_rows,
            });
        }
        Ok((need_l, need_r))
    }

    /// Exact storage [`StereoRectifier::new`] needs for these tables, in `u64` words.
    ///
    /// ```
    /// use weldstereo_core::rectify::{RectifyConfig, RemapTable, TableShape};
    /// let shape = TableShape { width: 8, height: 8, step_log2: 2 };
    /// let identity = [0i16; 18];
    /// let table = RemapTable::new(shape, &identity).unwrap();
    /// let cfg = RectifyConfig { raw_width: 8, raw_height: 8, max_ring_rows: 64 };
    /// // Two 2-row rings, two output rows, two validity rows, all 8 bytes wide.
    /// assert_eq!(cfg.working_memory_words(&table, &table), Ok(8));
    /// ```
    pub fn working_memory_words(
        &self,
        left: &RemapTable<'_>,
        right: &RemapTable<'_>,
    ) -> Result<usize, ConfigError> {
        let mut carver = Carver::counting();
        Buffers::new(self, left, right, &mut carver)?;
        Ok(carver.used())
    }

    fn validate(&self, left: &RemapTable<'_>, right: &RemapTable<'_>) -> Result<(), ConfigError> {
        if self.raw_width < 2 || self.raw_height < 2 {
            return Err(ConfigError::ImageTooSmall {
                width: self.raw_width,
                height: self.raw_height,
            });
        }
        let (l, r) = (left.shape, right.shape);
        if (l.width, l.height) != (r.width, r.height) {
            return Err(ConfigError::TableMismatch);
        }
        Ok(())
    }
}

/// The buffers of both cameras, carved in a fixed order.
struct Buffers<'a> {
    left: Camera<'a>,
    right: Camera<'a>,
}

impl<'a> Buffers<'a> {
    fn new(
        cfg: &RectifyConfig,
        left: &RemapTable<'_>,
        right: &RemapTable<'_>,
        carver: &mut Carver<'a>,
    ) -> Result<Self, ConfigError> {
        let (ring_l, ring_r) = cfg.ring_rows(left, right)?;
        let w = left.shape.width;
        Ok(Self {
            left: Camera::new(cfg, ring_l, w, carver)?,
            right: Camera::new(cfg, ring_r, w, carver)?,
        })
    }
}

/// One camera's ring of raw rows and its rectified output row.
struct Camera<'a> {
    raw_width: usize,
    raw_height: usize,
    ring: &'a mut [u8],
    ring_rows: usize,
    out: &'a mut [u8],
    valid: &'a mut [u8],
    /// `out` is all black and `valid` all invalid: a row outside the view's rows leaves them so
    /// without writing them again.
    blank: bool,
}

impl<'a> Camera<'a> {
    fn new(
        cfg: &RectifyConfig,
        ring_rows: usize,
        width: usize,
        carver: &mut Carver<'a>,
    ) -> Result<Self, ConfigError> {
        Ok(Self {
            raw_width: cfg.raw_width,
            raw_height: cfg.raw_height,
            ring: carver.take(ring_rows * cfg.raw_width)?,
            ring_rows,
            out: carver.take(width)?,
            valid: carver.take(width)?,
            blank: false,
        })
    }

    /// Black and invalid, the row of a view outside its rows.
    fn clear(&mut self) {
        if !self.blank {
            self.out.fill(0);
            self.valid.fill(0);
            self.blank = true;
        }
    }

    fn store(&mut self, y: usize, row: &[u8]) {
        let start = (y % self.ring_rows) * self.raw_width;
        if let Some(dst) = self.ring.get_mut(start..start + self.raw_width) {
            dst.copy_from_slice(row);
        }
    }

    /// Rectify row `v`, whose first raw row is `first`, into `out` and `valid` over `columns`
    /// (the rest black and invalid); `arrived` raw rows of the frame are present.
    fn rectify(
        &mut self,
        table: &RemapTable<'_>,
        (v, first): (usize, usize),
        arrived: usize,
        columns: core::ops::Range<usize>,
    ) {
        self.blank = false;
        let (from, to) = (
            columns.start.min(self.out.len()),
            columns.end.min(self.out.len()),
        );
        for range in [0..from, to..self.out.len()] {
            self.out.get_mut(range.clone()).unwrap_or_default().fill(0);
            self.valid.get_mut(range).unwrap_or_default().fill(0);
        }
        let rows = arrived.min(self.raw_height);
        let sampler = Sampler {
            ring: &*self.ring,
            width: self.raw_width,
            rows,
            first,
            first_slot: first % self.ring_rows,
            ring_rows: self.ring_rows,
            last_x: ((self.raw_width - 1) as i32) << COORD_FRAC_BITS,
            last_y: (rows.saturating_sub(1) as i32) << COORD_FRAC_BITS,
        };
        let (s, bits) = (table.shape.step_log2, table.shape.interp_bits());
        let drop = bits - COORD_FRAC_BITS;
        let mut n1 = table.row_node(from >> s, v);
        let mut rows = RowPair::default();
        for k in (from >> s)..table.shape.cols() - 1 {
            let n0 = n1;
            n1 = table.row_node(k + 1, v);
            let cell = k << s;
            let (start, end) = (
                cell.max(from),
                ((k + 1) << s).min(table.shape.width).min(to),
            );
            if start >= to {
                break;
            }
            let (Some(out), Some(valid)) =
                (self.out.get_mut(start..end), self.valid.get_mut(start..end))
            else {
                break;
            };
            // Exactly `RemapTable::pixel`, stepped one pixel at a time from the cell's node.
            let (step_x, step_y) = (n1.0 - n0.0 + (1 << bits), n1.1 - n0.1);
            let skip = (start - cell) as i32;
            let mut x = (n0.0 << s) + ((cell as i32) << bits) + skip * step_x;
            let mut y = (n0.1 << s) + ((v as i32) << bits) + skip * step_y;
            if sampler.inner(
                Step {
                    x,
                    y,
                    step_x,
                    step_y,
                    drop,
                },
                out,
                valid,
            ) {
                continue;
            }
            for (o, m) in out.iter_mut().zip(valid) {
                (*o, *m) = sampler.sample(x >> drop, y >> drop, &mut rows);
                x += step_x;
                y += step_y;
            }
        }
    }
}

/// Bilinear sampling from the ring for one rectified row.
struct Sampler<'r> {
    ring: &'r [u8],
    width: usize,
    /// Raw rows present.
    rows: usize,
    /// First raw row the rectified row reads, and its ring slot.
    first: usize,
    first_slot: usize,
    ring_rows: usize,
    /// Largest in-image coordinates, 1/256 px.
    last_x: i32,
    last_y: i32,
}

impl Sampler<'_> {
    /// Raw row `y` (at or after `first`) in the ring.
    fn row(&self, y: usize) -> &[u8] {
        let mut slot = self.first_slot + y.saturating_sub(self.first);
        if slot >= self.ring_rows {
            slot -= self.ring_rows;
        }
        let start = slot * self.width;
        self.ring.get(start..start + self.width).unwrap_or(&[])
    }

    /// [`sample`](Self::sample) over a run of pixels stepped from `at`, when every one of them
    /// lies inside the image and reads the same two raw rows (most runs of a cell): then no
    /// pixel needs the edge clamps. `false`, with nothing written, for any other run.
    fn inner(&self, at: Step, out: &mut [u8], valid: &mut [u8]) -> bool {
        let n = out.len() as i32;
        let Step {
            x,
            y,
            step_x,
            step_y,
            drop,
        } = at;
        // The coordinates step linearly, and so monotonically: the run's ends bound them.
        let (x_end, y_end) = (
            (x + (n - 1) * step_x) >> drop,
            (y + (n - 1) * step_y) >> drop,
        );
        let (x_first, y_first) = (x >> drop, y >> drop);
        let y0 = y_first >> COORD_FRAC_BITS;
        let last_row = self.rows.saturating_sub(2) as i32;
        if n == 0
            || self.rows < 2
            || x_first.min(x_end) < 0
            || x_first.max(x_end) >= self.last_x
            || y_first.min(y_end) < 0
            || y_end >> COORD_FRAC_BITS != y0
            || y0 > last_row
        {
            return false;
        }
        let (top, bottom) = (self.row(y0 as usize), self.row(y0 as usize + 1));
        let (mut x, mut y) = (x, y);
        let mask = (1 << COORD_FRAC_BITS) - 1;
        for o in out.iter_mut() {
            let xs = x >> drop;
            let x0 = (xs >> COORD_FRAC_BITS) as usize;
            let fx = xs & mask;
            let fy = (y >> drop) & mask;
            *o = mix(blend(top, x0, fx), blend(bottom, x0, fx), fy);
            x += step_x;
            y += step_y;
        }
        valid.fill(1);
        true
    }

    /// The pixel at `(x, y)` in 1/256 px and whether it lies inside the raw image; outside,
    /// the nearest edge pixel. `rows` caches the two raw rows of the last call (neighbouring
    /// pixels of a rectified row mostly read the same two).
    fn sample<'s>(&'s self, x: i32, y: i32, rows: &mut RowPair<'s>) -> (u8, u8) {
        let inside = (0..=self.last_x).contains(&x) && (0..=self.last_y).contains(&y);
        let (x, y) = (x.clamp(0, self.last_x), y.clamp(0, self.last_y));
        let one = 1 << COORD_FRAC_BITS;
        let x0 = ((x >> COORD_FRAC_BITS) as usize).min(self.width - 2);
        let y0 = ((y >> COORD_FRAC_BITS) as usize).min(self.rows.saturating_sub(2));
        let fx = x - ((x0 as i32) << COORD_FRAC_BITS);
        // A rectified row on the last raw row has fy = one: the row above (which the ring may
        // no longer hold) gets no weight.
        let fy = (y - ((y0 as i32) << COORD_FRAC_BITS)).clamp(0, one);
        if rows.y0 != Some(y0) {
            let y1 = (y0 + 1).min(self.rows.saturating_sub(1));
            *rows = RowPair {
                y0: Some(y0),
                top: self.row(y0),
                bottom: self.row(y1),
            };
        }
        let value = mix(blend(rows.top, x0, fx), blend(rows.bottom, x0, fx), fy);
        (value, u8::from(inside))
    }
}

/// Pixels `x0` and `x0 + 1` of `row` blended by `fx` (1/256), in 1/256 of a grey level; a pixel
/// past the row's end counts as 0.
#[inline(always)]
fn blend(row: &[u8], x0: usize, fx: i32) -> i32 {
    let (a, b) = match row.get(x0..x0 + 2) {
        Some(&[a, b]) => (i32::from(a), i32::from(b)),
        _ => (
            i32::from(row.get(x0).copied().unwrap_or(0)),
            i32::from(row.get(x0 + 1).copied().unwrap_or(0)),
        ),
    };
    (a << COORD_FRAC_BITS) + (b - a) * fx
}

/// Two rows' [`blend`]s mixed by `fy` (1/256) and rounded to a grey level.
#[inline(always)]
fn mix(top: i32, bottom: i32, fy: i32) -> u8 {
    let value = ((top << COORD_FRAC_BITS) + (bottom - top) * fy + (1 << (2 * COORD_FRAC_BITS - 1)))
        >> (2 * COORD_FRAC_BITS);
    value.clamp(0, 255) as u8
}

/// A run's first source coordinates and their step per pixel, in the table's interpolation
/// bits (`drop` more than the sampler's 1/256 px).
#[derive(Clone, Copy)]
struct Step {
    x: i32,
    y: i32,
    step_x: i32,
    step_y: i32,
    drop: u32,
}

/// The two raw rows a sample blends, cached between samples.
#[derive(Default)]
struct RowPair<'r> {
    /// Upper row's number, `None` before the first sample.
    y0: Option<usize>,
    top: &'r [u8],
    bottom: &'r [u8],
}

/// One rectified row pair, lent to the caller's sink.
#[derive(Debug)]
pub struct RectifiedRow<'r> {
    /// Rectified row number.
    pub y: u32,
    /// Left pixels.
    pub left: &'r [u8],
    /// Right pixels.
    pub right: &'r [u8],
    /// `1` where the left pixel's source lies inside the raw image, else `0`.
    pub left_valid: &'r [u8],
    /// As `left_valid`, for the right image.
    pub right_valid: &'r [u8],
    /// The columns of `left` that were computed: outside them it is black (`0`) and invalid.
    /// All of them (`0..width`) unless the rectifier was told to compute fewer
    /// ([`StereoRectifier::set_columns`], [`StereoRectifier::set_left_rows`]); empty for a
    /// row whose left view was not computed.
    pub left_columns: core::ops::Range<usize>,
}

/// Rectifies a raw stereo pair row by row.
///
/// ```
/// use weldstereo_core::rectify::{RectifyConfig, RemapTable, StereoRectifier, TableShape};
///
/// // A table that shifts the image left by 2 px.
/// let shape = TableShape { width: 16, height: 8, step_log2: 2 };
/// let nodes: Vec<i16> = (0..shape.entries() / 2).flat_map(|_| [2 * 64, 0]).collect();
/// let table = RemapTable::new(shape, &nodes).unwrap();
/// let cfg = RectifyConfig { raw_width: 16, raw_height: 8, max_ring_rows: 16 };
/// let mut storage = vec![0u64; cfg.working_memory_words(&table, &table).unwrap()];
/// let mut rect = StereoRectifier::new(cfg, table, table, &mut storage).unwrap();
///
/// let raw: Vec<u8> = (0..16).map(|x| 10 * x).collect();
/// let mut rows = 0;
/// for _ in 0..8 {
///     rect.push_row(&raw, &raw, |row| {
///         assert_eq!(row.left[0], 20);
///         assert_eq!(&row.left_valid[13..], &[1, 0, 0]); // sources 15, 16, 17
///         rows += 1;
///     }).unwrap();
/// }
/// rect.finish(|_| rows += 1);
/// assert_eq!(rows, 8);
/// ```
pub struct StereoRectifier<'a> {
    cfg: RectifyConfig,
    left_table: RemapTable<'a>,
    right_table: RemapTable<'a>,
    parts: Buffers<'a>,
    /// Raw rows of the current frame received so far.
    arrived: usize,
    /// Next rectified row.
    next_out: usize,
    /// The next row's raw rows, once known: the last either view reads and each view's first
    /// (`row_span` walks a row's nodes, so each row's is found once, not at every raw row).
    next_span: Option<RowSources>,
    /// Rectified rows whose right view is computed.
    right_rows: core::ops::Range<usize>,
    /// Rectified rows whose left view is computed.
    left_rows: core::ops::Range<usize>,
    /// Columns of each view's rows that are computed (the rest black and invalid).
    columns: core::ops::Range<usize>,
    /// The raw rows the computed rows read, once asked for ([`Self::raw_rows_needed`]).
    needed: Option<core::ops::Range<usize>>,
}

impl<'a> StereoRectifier<'a> {
    /// Build the rectifier in `storage` (at least [`RectifyConfig::working_memory_words`]).
    pub fn new(
        cfg: RectifyConfig,
        left: RemapTable<'a>,
        right: RemapTable<'a>,
        storage: &'a mut [u64],
    ) -> Result<Self, ConfigError> {
        let needed = cfg.working_memory_words(&left, &right)?;
        let mut carver = Carver::with_at_least(storage, needed)?;
        let parts = Buffers::new(&cfg, &left, &right, &mut carver)?;
        Ok(Self {
            cfg,
            left_table: left,
            right_table: right,
            parts,
            arrived: 0,
            next_out: 0,
            next_span: None,
            right_rows: 0..usize::MAX,
            left_rows: 0..usize::MAX,
            columns: 0..usize::MAX,
            needed: None,
        })
    }

    /// Compute both views only in the rectified columns `columns` (all by default), for a frame
    /// whose later stages look only at those: the other pixels of each row are black and
    /// marked invalid. The columns computed are the same bits as a whole row's.
    ///
    /// ```
    /// use weldstereo_core::rectify::{RectifyConfig, RemapTable, StereoRectifier, TableShape};
    /// let shape = TableShape { width: 32, height: 8, step_log2: 3 };
    /// let nodes = [0i16; 2 * 5 * 2]; // identity: 5 columns x 2 rows of (dx, dy)
    /// let table = || RemapTable::new(shape, &nodes).unwrap();
    /// let cfg = RectifyConfig { raw_width: 32, raw_height: 8, max_ring_rows: 8 };
    /// let mut storage = vec![0u64; cfg.working_memory_words(&table(), &table()).unwrap()];
    /// let mut rect = StereoRectifier::new(cfg, table(), table(), &mut storage).unwrap();
    /// rect.set_columns(5..13);
    /// let raw = [7u8; 32];
    /// let mut lit = Vec::new();
    /// let mut keep = |r: weldstereo_core::rectify::RectifiedRow<'_>| {
    ///     lit.push(r.left.iter().zip(r.right_valid).filter(|(&p, &v)| p == 7 && v == 1).count())
    /// };
    /// for _ in 0..8 {
    ///     rect.push_row(&raw, &raw, &mut keep).unwrap();
    /// }
    /// rect.finish(&mut keep);
    /// assert_eq!(lit, [8; 8]);
    /// ```
    pub fn set_columns(&mut self, columns: core::ops::Range<usize>) {
        self.columns = columns;
    }

    /// Compute the right view only for the rectified rows in `rows` (all rows by default), for a
    /// matcher that looks only at a window of rows while a stage before it still needs every
    /// left row. Outside the window the right row is not computed: its pixels are whatever the
    /// buffer held and all are marked invalid.
    ///
    /// ```
    /// use weldstereo_core::rectify::{RectifyConfig, RemapTable, StereoRectifier, TableShape};
    /// let shape = TableShape { width: 32, height: 8, step_log2: 3 };
    /// let nodes = [0i16; 2 * 5 * 2]; // identity: 5 columns x 2 rows of (dx, dy)
    /// let table = || RemapTable::new(shape, &nodes).unwrap();
    /// let cfg = RectifyConfig { raw_width: 32, raw_height: 8, max_ring_rows: 8 };
    /// let mut storage = vec![0u64; cfg.working_memory_words(&table(), &table()).unwrap()];
    /// let mut rect = StereoRectifier::new(cfg, table(), table(), &mut storage).unwrap();
    /// rect.set_right_rows(2..4);
    /// let raw = [7u8; 32];
    /// let mut seen = Vec::new();
    /// for _ in 0..8 {
    ///     rect.push_row(&raw, &raw, |r| seen.push((r.y, r.right_valid.iter().all(|&v| v == 1)))).unwrap();
    /// }
    /// rect.finish(|r| seen.push((r.y, r.right_valid.iter().all(|&v| v == 1))));
    /// let with_right: Vec<u32> = seen.iter().filter(|s| s.1).map(|s| s.0).collect();
    /// assert_eq!(with_right, [2, 3]);
    /// ```
    pub fn set_right_rows(&mut self, rows: core::ops::Range<usize>) {
        self.right_rows = rows;
        self.needed = None;
    }

    /// Compute the left view only for the rectified rows in `rows` (all rows by default), for a
    /// frame whose later stages look only at a window of rows. Outside the window the left row
    /// is black and all its pixels are marked invalid.
    ///
    /// ```
    /// use weldstereo_core::rectify::{RectifyConfig, RemapTable, StereoRectifier, TableShape};
    /// let shape = TableShape { width: 32, height: 8, step_log2: 3 };
    /// let nodes = [0i16; 2 * 5 * 2]; // identity: 5 columns x 2 rows of (dx, dy)
    /// let table = || RemapTable::new(shape, &nodes).unwrap();
    /// let cfg = RectifyConfig { raw_width: 32, raw_height: 8, max_ring_rows: 8 };
    /// let mut storage = vec![0u64; cfg.working_memory_words(&table(), &table()).unwrap()];
    /// let mut rect = StereoRectifier::new(cfg, table(), table(), &mut storage).unwrap();
    /// rect.set_left_rows(5..7);
    /// let raw = [7u8; 32];
    /// let mut seen = Vec::new();
    /// let mut keep = |r: weldstereo_core::rectify::RectifiedRow<'_>| seen.push((r.y, r.left[0]));
    /// for _ in 0..8 {
    ///     rect.push_row(&raw, &raw, &mut keep).unwrap();
    /// }
    /// rect.finish(&mut keep);
    /// let lit: Vec<u32> = seen.iter().filter(|s| s.1 == 7).map(|s| s.0).collect();
    /// assert_eq!(lit, [5, 6]);
    /// ```
    pub fn set_left_rows(&mut self, rows: core::ops::Range<usize>) {
        self.left_rows = rows;
        self.needed = None;
    }

    /// The raw rows the computed rectified rows read (either view), `first..last + 1`; none
    /// when no row is computed. The others can be skipped ([`skip_row`](Self::skip_row)), as a
    /// camera interface that crops each frame to these rows leaves them out.
    ///
    /// ```
    /// use weldstereo_core::rectify::{RectifyConfig, RemapTable, StereoRectifier, TableShape};
    /// let shape = TableShape { width: 32, height: 16, step_log2: 3 };
    /// let nodes = [0i16; 2 * 5 * 3]; // identity
    /// let table = || RemapTable::new(shape, &nodes).unwrap();
    /// let cfg = RectifyConfig { raw_width: 32, raw_height: 16, max_ring_rows: 16 };
    /// let mut storage = vec![0u64; cfg.working_memory_words(&table(), &table()).unwrap()];
    /// let mut rect = StereoRectifier::new(cfg, table(), table(), &mut storage).unwrap();
    /// assert_eq!(rect.raw_rows_needed(), 0..16);
    /// rect.set_left_rows(5..7);
    /// rect.set_right_rows(6..8);
    /// // Bilinear: a row reads the raw row below it too.
    /// assert_eq!(rect.raw_rows_needed(), 5..9);
    /// ```
    pub fn raw_rows_needed(&mut self) -> core::ops::Range<usize> {
        if let Some(n) = &self.needed {
            return n.clone();
        }
        let h = self.cfg.raw_height;
        let views = [
            self.left_table.rows_raw_rows(self.left_rows.clone(), h),
            self.right_table.rows_raw_rows(self.right_rows.clone(), h),
        ];
        let needed = views
            .into_iter()
            .flatten()
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
            .map_or(0..0, |(first, last)| first..last + 1);
        self.needed = Some(needed.clone());
        needed
    }

    /// Raw rows held by the left and right rings.
    pub fn ring_rows(&self) -> (usize, usize) {
        (self.parts.left.ring_rows, self.parts.right.ring_rows)
    }

    /// Push the next raw row pair; every rectified row that becomes ready goes to `sink`, in
    /// order. Returns how many did. Rows must be `raw_width` long; a wrong length, or a row past
    /// `raw_height`, is refused and nothing is consumed.
    pub fn push_row(
        &mut self,
        left: &[u8],
        right: &[u8],
        mut sink: impl FnMut(RectifiedRow<'_>),
    ) -> Result<usize, RowError> {
        let width = self.cfg.raw_width;
        for (which, got) in [("left", left.len()), ("right", right.len())] {
            if got != width {
                return Err(RowError::Length {
                    which,
                    expected: width,
                    got,
                });
            }
        }
        if self.arrived >= self.cfg.raw_height {
            return Err(RowError::FrameFull {
                rows: self.cfg.raw_height,
            });
        }
        self.parts.left.store(self.arrived, left);
        self.parts.right.store(self.arrived, right);
        self.arrived += 1;
        Ok(self.emit_ready(&mut sink, false))
    }

    /// Count the next raw row pair without its pixels, as [`push_row`](Self::push_row) would
    /// take it: for a row outside [`raw_rows_needed`](Self::raw_rows_needed), which no
    /// computed row reads. A row inside is refused ([`RowError::Needed`]), as is one past
    /// `raw_height`, and nothing is consumed.
    ///
    /// ```
    /// use weldstereo_core::error::RowError;
    /// use weldstereo_core::rectify::{RectifyConfig, RemapTable, StereoRectifier, TableShape};
    /// let shape = TableShape { width: 32, height: 16, step_log2: 3 };
    /// let nodes = [0i16; 2 * 5 * 3]; // identity
    /// let table = || RemapTable::new(shape, &nodes).unwrap();
    /// let cfg = RectifyConfig { raw_width: 32, raw_height: 16, max_ring_rows: 16 };
    /// let mut storage = vec![0u64; cfg.working_memory_words(&table(), &table()).unwrap()];
    /// let mut rect = StereoRectifier::new(cfg, table(), table(), &mut storage).unwrap();
    /// rect.set_left_rows(5..7);
    /// rect.set_right_rows(5..7);
    /// let raw = [7u8; 32];
    /// let mut lit = Vec::new();
    /// let mut keep = |r: weldstereo_core::rectify::RectifiedRow<'_>| lit.push((r.y, r.left[0]));
    /// for y in 0..16 {
    ///     if rect.raw_rows_needed().contains(&y) {
    ///         rect.push_row(&raw, &raw, &mut keep).unwrap();
    ///     } else {
    ///         rect.skip_row(&mut keep).unwrap();
    ///     }
    /// }
    /// rect.finish(&mut keep);
    /// assert_eq!(lit.iter().filter(|r| r.1 == 7).count(), 2);
    /// assert_eq!(lit.len(), 16);
    /// ```
    pub fn skip_row(&mut self, mut sink: impl FnMut(RectifiedRow<'_>)) -> Result<usize, RowError> {
        if self.arrived >= self.cfg.raw_height {
            return Err(RowError::FrameFull {
                rows: self.cfg.raw_height,
            });
        }
        let row = self.arrived;
        if self.raw_rows_needed().contains(&row) {
            return Err(RowError::Needed { row });
        }
        self.arrived += 1;
        Ok(self.emit_ready(&mut sink, false))
    }

    /// End the frame: the remaining rectified rows go to `sink` (pixels whose raw rows never
    /// arrived are marked invalid). The rectifier is then ready for the next frame.
    pub fn finish(&mut self, mut sink: impl FnMut(RectifiedRow<'_>)) -> usize {
        let n = if self.arrived > 0 {
            self.emit_ready(&mut sink, true)
        } else {
            0
        };
        self.reset();
        n
    }

    /// Drop the frame in progress.
    pub fn reset(&mut self) {
        self.arrived = 0;
        self.next_out = 0;
        self.next_span = None;
    }

    fn emit_ready(&mut self, sink: &mut impl FnMut(RectifiedRow<'_>), all: bool) -> usize {
        let mut emitted = 0;
        while self.next_out < self.left_table.shape.height {
            let v = self.next_out;
            let h = self.cfg.raw_height;
            let (left_rows, right_rows) = (&self.left_rows, &self.right_rows);
            let (left_table, right_table) = (&self.left_table, &self.right_table);
            let span = *self.next_span.get_or_insert_with(|| {
                // Only the views the row computes read raw rows (a row of neither view leaves as
                // soon as its turn comes); walking a row's nodes costs thousands of instructions.
                let left = left_rows.contains(&v).then(|| left_table.raw_rows(v, h));
                let right = right_rows.contains(&v).then(|| right_table.raw_rows(v, h));
                RowSources {
                    last: left.map_or(0, |l| l.1).max(right.map_or(0, |r| r.1)),
                    first: (left.map_or(0, |l| l.0), right.map_or(0, |r| r.0)),
                }
            });
            if !all && span.last >= self.arrived {
                break;
            }
            let p = &mut self.parts;
            let columns = self.columns.clone();
            let width = p.left.out.len();
            let left_columns = if self.left_rows.contains(&v) {
                let at = (v, span.first.0);
                p.left
                    .rectify(&self.left_table, at, self.arrived, columns.clone());
                columns.start.min(width)..columns.end.min(width)
            } else {
                p.left.clear();
                0..0
            };
            if self.right_rows.contains(&v) {
                let at = (v, span.first.1);
                p.right
                    .rectify(&self.right_table, at, self.arrived, columns);
            } else {
                p.right.valid.fill(0);
            }
            sink(RectifiedRow {
                y: v as u32,
                left: &*p.left.out,
                right: &*p.right.out,
                left_valid: &*p.left.valid,
                right_valid: &*p.right.valid,
                left_columns,
            });
            self.next_out += 1;
            self.next_span = None;
            emitted += 1;
        }
        emitted
    }
}

/// The raw rows one rectified row reads.
#[derive(Clone, Copy, Debug, Default)]
struct RowSources {
    /// The last raw row either view reads.
    last: usize,
    /// The first raw row of the left and the right view.
    first: (usize, usize),
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The run form of the sampler gives the per-pixel form's bits wherever it takes a run, on
    /// random raw rows and runs that reach past every edge of the image.
    #[test]
    fn inner_runs_agree_with_pixels() {
        let mut next = crate::selftest::xorshift(7);
        let (width, ring_rows) = (37, 5);
        let mut ring = [0u8; 37 * 5];
        ring.iter_mut().for_each(|p| *p = next() as u8);
        let mut taken = 0;
        for round in 0..20_000 {
            let rows = 1 + round % ring_rows;
            let first = next() as usize % 3;
            let sampler = Sampler {
                ring: &ring,
                width,
                rows,
                first,
                first_slot: next() as usize % ring_rows,
                ring_rows,
                last_x: ((width - 1) as i32) << COORD_FRAC_BITS,
                last_y: (rows.saturating_sub(1) as i32) << COORD_FRAC_BITS,
            };
            let drop = 6 + next() % 6;
            let span =
                |r: u32, reach: i32| ((r % (reach as u32 + 512)) << drop) as i32 - (256 << drop);
            let at = Step {
                x: span(next(), (width as i32) << COORD_FRAC_BITS),
                y: span(next(), (rows as i32) << COORD_FRAC_BITS),
                step_x: (next() % (600 << drop)) as i32 - (50 << drop),
                step_y: (next() % (8 << drop)) as i32 - (4 << drop),
                drop,
            };
            let n = 1 + next() as usize % 16;
            let (mut out, mut valid) = ([0u8; 16], [0u8; 16]);
            if !sampler.inner(at, &mut out[..n], &mut valid[..n]) {
                continue;
            }
            taken += 1;
            let mut pair = RowPair::default();
            for i in 0..n {
                let (x, y) = (at.x + i as i32 * at.step_x, at.y + i as i32 * at.step_y);
                let want = sampler.sample(x >> drop, y >> drop, &mut pair);
                assert_eq!((out[i], valid[i]), want, "round {round} pixel {i}");
            }
        }
        assert!(taken > 2000, "only {taken} runs took the run form");
    }

    /// A row's source span from the node rows side by side is the span over `row_node`'s.
    #[test]
    fn row_span_is_the_nodes_span() {
        let mut next = crate::selftest::xorshift(11);
        let shape = TableShape {
            width: 61,
            height: 23,
            step_log2: 3,
        };
        let mut nodes = [0i16; 2 * 9 * 4];
        assert_eq!(nodes.len(), shape.entries());
        let mut tables = 0;
        for _ in 0..200 {
            nodes
                .iter_mut()
                .for_each(|n| *n = (next() % 4000) as i16 - 2000);
            let Ok(table) = RemapTable::new(shape, &nodes) else {
                continue;
            };
            tables += 1;
            for v in 0..shape.height {
                let drop = shape.interp_bits() - COORD_FRAC_BITS;
                let base = (v as i32) << shape.interp_bits();
                let ys = (0..shape.cols())
                    .map(|k| ((table.row_node(k, v).1 << shape.step_log2) + base) >> drop);
                let want = (ys.clone().min().unwrap(), ys.max().unwrap());
                assert_eq!(table.row_span(v), want, "row {v}");
            }
            // A range's raw rows from its ends and node rows are every row's.
            for _ in 0..20 {
                let (a, b) = (next() as usize % 30, next() as usize % 30);
                let rows = a.min(b)..a.max(b);
                let each = rows
                    .clone()
                    .filter(|v| *v < shape.height)
                    .map(|v| table.raw_rows(v, 40))
                    .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)));
                assert_eq!(table.rows_raw_rows(rows.clone(), 40), each, "{rows:?}");
            }
        }
        assert_eq!(tables, 200);
    }
}
