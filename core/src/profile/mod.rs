//! The freeze line and the bead's cross-section, row by row.
//!
//! [`PoolTracker`] watches each rectified left row for the bright pool and reports, at the end
//! of a frame, the pool's rows and on which side of it the bead lies (the side whose rows stand
//! above the plate), so the freeze line is the pool's edge on that side. [`levels`] takes the
//! pool's and the glare's grey levels from the frames themselves. [`Section`] turns one
//! row of 3D points into a cross-section: heights above the plate plane against lateral
//! position, resampled to a fixed spacing in a caller-sized buffer. [`measure`] finds the plate
//! line, the toes, and the bead's measures. [`section`] cuts the cross-section behind the freeze
//! line from the rows that show it and measures it. [`smooth`] takes each measure's median over
//! the last few frames.

use crate::geometry::{Line, LineFit, Plane, PlaneFit, Point, Reprojection};

mod fillet;
pub mod levels;
pub mod section;
pub mod smooth;
pub use fillet::{measure_fillet, FilletMeasures};

/// Where the bead lies relative to the pool in the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Travel {
    /// The bead is below the pool (rows after it): the freeze line is the pool's last row.
    BeadBelow,
    /// The bead is above the pool: the freeze line is the pool's first row.
    BeadAbove,
}

/// The pool seen in one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pool {
    /// First and last rows with pool pixels.
    pub rows: (u32, u32),
    /// First and last rows where the pool covers its own centre column (the freeze line on the
    /// bead's centre line, which a slanted or curved trailing edge would otherwise hide).
    pub centre_rows: (u32, u32),
    /// Most pool pixels in one row (the pool's visible width), px.
    pub width_px: u32,
    /// Mean column of the pool pixels.
    pub column: f32,
    /// The bead's side.
    pub travel: Travel,
}

impl Pool {
    /// The freeze-line row: the pool's edge on the bead's side.
    pub fn freeze_row(&self) -> u32 {
        match self.travel {
            Travel::BeadBelow => self.centre_rows.1,
            Travel::BeadAbove => self.centre_rows.0,
        }
    }

    /// The pool's visible length in rows.
    pub fn length_px(&self) -> u32 {
        self.rows.1 - self.rows.0 + 1
    }
}

/// Rows on each side of the pool whose raised pixels decide the bead's side.
const SIDE_ROWS: usize = 8;

/// Rows without pool pixels that a bright region spans and stays one region (a band of dark
/// oxide across the pool).
pub const POOL_GAP_ROWS: u32 = 3;

/// Bright regions a [`PoolTracker`] keeps per frame; a frame with more drops the smallest.
pub const POOL_REGIONS: usize = 4;

/// A bright region can be the pool when it holds at least 1/this of the largest region's pool
/// pixels: a glint on the bead's ripples beside the pool cannot.
pub const POOL_REGION_FRACTION: f64 = 16.0;

/// One bright region: a run of pool rows (gaps of up to [`POOL_GAP_ROWS`] inside).
#[derive(Clone, Copy, Debug, Default)]
struct Region {
    first: u32,
    last: u32,
    /// First and last rows marked [`on_centre`](PoolTracker::on_centre).
    centre: Option<(u32, u32)>,
    width: u32,
    column_sum: f64,
    count: f64,
    /// Each row's mean column against its row: the region's axis in the image.
    axis: LineFit,
}

impl Region {
    fn starting(y: u32) -> Self {
        Self {
            first: y,
            last: y,
            ..Self::default()
        }
    }

    fn mark_centre(&mut self, y: u32) {
        let first = self.centre.map_or(y, |c| c.0);
        self.centre = Some((first, y));
    }

    fn pool(&self, travel: Travel) -> Pool {
        Pool {
            rows: (self.first, self.last),
            centre_rows: self.centre.unwrap_or((self.first, self.last)),
            width_px: self.width,
            column: (self.column_sum / self.count.max(1.0)) as f32,
            travel,
        }
    }
}

/// Finds the pool and the bead's side from per-row counts. Memory: a few counters for each of
/// at most [`POOL_REGIONS`] bright regions (80 bytes each), whatever the frame's size: 384 bytes
/// on a 64-bit host.
///
/// A frame can show more than one bright region: the arc and the electrode's tip are as bright
/// as the pool or brighter, and stand over the pool's leading part, away from the bead. The
/// pool is the bright region adjoining the bead: of the regions holding at least
/// 1/[`POOL_REGION_FRACTION`] of the largest one's pixels, the last when the bead lies below
/// (rows after it), the first when it lies above; the freeze line is its edge on the bead's
/// side. Rows of a band of dark oxide across the pool (up to [`POOL_GAP_ROWS`]) do not split it.
///
/// ```
/// use weldstereo_core::profile::{PoolTracker, Travel};
/// // The electrode's tip (rows 2-9), the arc's gap, then the pool (rows 20-39), the bead below.
/// let mut t = PoolTracker::default();
/// let mut row = [40u8; 64];
/// for y in 0..60 {
///     row.fill(40);
///     match y {
///         2..10 => row[28..36].fill(250),
///         20..40 => row[20..44].fill(220),
///         _ => {}
///     }
///     t.push_pixels(&row, 200, if y >= 40 { 30 } else { 0 }, 6);
/// }
/// let p = t.finish().unwrap();
/// assert_eq!((p.rows, p.freeze_row(), p.travel), ((20, 39), 39, Travel::BeadBelow));
/// ```
#[derive(Clone, Debug, Default)]
pub struct PoolTracker {
    row: u32,
    /// The frame's bright regions in image order; the first `used` hold.
    regions: [Region; POOL_REGIONS],
    used: usize,
    /// [`on_centre`](Self::on_centre) was called for the row in hand.
    centre_hit: bool,
    /// Raised pixels of the last rows before the first region started (a ring), and after the
    /// last one ended.
    before: [u32; SIDE_ROWS],
    after: u32,
    after_rows: usize,
}

impl PoolTracker {
    /// Forget the frame.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The region still growing at row `y`: the last one, ended at most [`POOL_GAP_ROWS`] rows
    /// before.
    fn open(&mut self, y: u32) -> Option<&mut Region> {
        let last = self.used.checked_sub(1)?;
        self.regions
            .get_mut(last)
            .filter(|r| y.saturating_sub(r.last) <= POOL_GAP_ROWS + 1)
    }

    fn open_ref(&self, y: u32) -> Option<&Region> {
        let last = self.used.checked_sub(1)?;
        self.regions
            .get(last)
            .filter(|r| y.saturating_sub(r.last) <= POOL_GAP_ROWS + 1)
    }

    /// A new region from row `y`; with all slots taken the smallest region gives up its own.
    fn start_region(&mut self, y: u32) -> Option<&mut Region> {
        if self.used == POOL_REGIONS {
            let smallest = (0..POOL_REGIONS)
                .min_by(|&a, &b| {
                    let count = |i: usize| self.regions.get(i).map_or(0.0, |r| r.count);
                    count(a).total_cmp(&count(b))
                })
                .unwrap_or(0);
            if let Some(tail) = self.regions.get_mut(smallest..) {
                tail.rotate_left(1);
            }
            self.used -= 1;
        }
        let slot = self.regions.get_mut(self.used)?;
        *slot = Region::starting(y);
        self.used += 1;
        Some(slot)
    }

    /// The pool's centre column at the next row: on the growing region's axis (fitted to its
    /// rows' mean columns, so a weld slanted in the image is followed) once three of its rows
    /// are seen, else its mean column; `None` between regions. Test the next row's pixel there
    /// for [`on_centre`](Self::on_centre).
    pub fn centre(&self) -> Option<f32> {
        let r = self.open_ref(self.row)?;
        if r.axis.count() >= 3 {
            if let Some(l) = r.axis.solve() {
                return Some(l.at(self.row as f32));
            }
        }
        (r.count > 0.0).then(|| (r.column_sum / r.count) as f32)
    }

    /// The next row's pixel at [`centre`](Self::centre) is pool-bright (call before its
    /// [`push_row`](Self::push_row)).
    pub fn on_centre(&mut self) {
        self.centre_hit = true;
    }

    /// One rectified left row's pixels: those at or above `level` are pool-bright; one of the
    /// three pixels at the pool's centre column being bright marks the row as
    /// [`on_centre`](Self::on_centre). `raised` and `min_bright` are as in
    /// [`push_row`](Self::push_row).
    ///
    /// ```
    /// use weldstereo_core::profile::{PoolTracker, Travel};
    /// let mut t = PoolTracker::default();
    /// let mut row = [40u8; 64];
    /// for y in 0..30 {
    ///     row.fill(40);
    ///     if (5..15).contains(&y) {
    ///         row[20..30].fill(230); // the pool
    ///     }
    ///     t.push_pixels(&row, 200, if y >= 15 { 12 } else { 0 }, 6);
    /// }
    /// let p = t.finish().unwrap();
    /// assert_eq!((p.rows, p.centre_rows, p.width_px), ((5, 14), (6, 14), 10));
    /// assert_eq!((p.column, p.travel), (24.5, Travel::BeadBelow));
    /// ```
    pub fn push_pixels(&mut self, row: &[u8], level: u8, raised: u32, min_bright: u32) {
        self.push_pixels_in(row, 0..row.len(), level, raised, min_bright);
    }

    /// [`push_pixels`](Self::push_pixels) of a row that is black (`0`) outside `columns`: only
    /// those are summed, to the same result (a black pixel is pool-bright only at level 0,
    /// where every column is summed).
    ///
    /// ```
    /// use weldstereo_core::profile::PoolTracker;
    /// let mut row = [0u8; 64];
    /// row[20..30].fill(250);
    /// let (mut a, mut b) = (PoolTracker::default(), PoolTracker::default());
    /// for _ in 0..8 {
    ///     a.push_pixels(&row, 200, 0, 4);
    ///     b.push_pixels_in(&row, 16..40, 200, 0, 4);
    /// }
    /// assert_eq!(a.finish(), b.finish());
    /// ```
    pub fn push_pixels_in(
        &mut self,
        row: &[u8],
        columns: core::ops::Range<usize>,
        level: u8,
        raised: u32,
        min_bright: u32,
    ) {
        if let Some(c) = self.centre() {
            let at = (libm::roundf(c.max(0.0)) as usize).min(row.len().saturating_sub(1));
            let near = row.get(at.saturating_sub(1)..(at + 2).min(row.len()));
            // One of the three: the pool's tail narrows to a few pixels at its trailing edge,
            // where asking most of them to be bright ended the pool 2-3 rows early on synthetic
            // fillets (their measures then cut 0.6 mm nearer the pool); the real frames'
            // marked freeze rows are as near with one as with most.
            if near.is_some_and(|px| px.iter().any(|&p| p >= level)) {
                self.on_centre();
            }
        }
        let columns = if level == 0 { 0..row.len() } else { columns };
        // Summed in integers (exact), then converted once: the same f64 as summing in f64
        // (every partial sum is an integer below 2^53), without a software double add per
        // pixel on boards whose FPU is single precision.
        let (mut bright, mut sum) = (0u32, 0u64);
        let (first, end) = (columns.start, columns.end.min(row.len()));
        for (u, &p) in row.get(first..end).unwrap_or_default().iter().enumerate() {
            if p >= level {
                bright += 1;
                sum += (first + u) as u64;
            }
        }
        self.push_row(bright, sum as f64, raised, min_bright);
    }

    /// One row: how many pixels are pool-bright and their column sum, and how many pixels stand
    /// clearly above the plate. A row with at least `min_bright` pool-bright pixels is a pool
    /// row. Call [`on_centre`](Self::on_centre) first when it applies.
    ///
    /// ```
    /// use weldstereo_core::profile::{PoolTracker, Travel};
    /// let mut t = PoolTracker::default();
    /// for y in 0..40 {
    ///     let pool = (10..20).contains(&y);
    ///     let raised = if y >= 20 { 30 } else { 0 }; // the bead below the pool
    ///     t.push_row(if pool { 25 } else { 0 }, if pool { 25.0 * 100.0 } else { 0.0 }, raised, 8);
    /// }
    /// let p = t.finish().unwrap();
    /// assert_eq!((p.rows, p.travel, p.freeze_row()), ((10, 19), Travel::BeadBelow, 19));
    /// assert_eq!(p.column, 100.0);
    /// ```
    pub fn push_row(&mut self, bright: u32, column_sum: f64, raised: u32, min_bright: u32) {
        let y = self.row;
        self.row += 1;
        let hit = core::mem::take(&mut self.centre_hit);
        if bright >= min_bright {
            let region = match self.open(y) {
                Some(r) => Some(r),
                None => self.start_region(y),
            };
            if let Some(r) = region {
                r.last = y;
                r.width = r.width.max(bright);
                r.column_sum += column_sum;
                r.count += f64::from(bright);
                r.axis
                    .add(y as f32, (column_sum / f64::from(bright)) as f32);
                if hit {
                    r.mark_centre(y);
                }
            }
            self.after = 0;
            self.after_rows = 0;
            return;
        }
        if hit {
            if let Some(r) = self.open(y) {
                r.mark_centre(y);
            }
        }
        if self.used == 0 {
            if let Some(slot) = self.before.get_mut(y as usize % SIDE_ROWS) {
                *slot = raised;
            }
        } else if self.after_rows < SIDE_ROWS {
            self.after += raised;
            self.after_rows += 1;
        }
    }

    /// The frame's pool, `None` when no row had enough pool pixels; the bead's side as the
    /// rows beside the bright regions show it.
    pub fn finish(&self) -> Option<Pool> {
        self.finish_toward(None)
    }

    /// The frame's pool with the bead on the `travel` side (`None`: the side the rows beside
    /// the bright regions show): the bright region adjoining the bead (see [`PoolTracker`]).
    ///
    /// ```
    /// use weldstereo_core::profile::{PoolTracker, Travel};
    /// let mut t = PoolTracker::default();
    /// for y in 0..60 {
    ///     let bright = if (5..15).contains(&y) || (30..45).contains(&y) { 20 } else { 0 };
    ///     t.push_row(bright, f64::from(bright) * 50.0, 0, 6);
    /// }
    /// assert_eq!(t.finish_toward(Some(Travel::BeadBelow)).unwrap().rows, (30, 44));
    /// assert_eq!(t.finish_toward(Some(Travel::BeadAbove)).unwrap().rows, (5, 14));
    /// ```
    pub fn finish_toward(&self, travel: Option<Travel>) -> Option<Pool> {
        let regions = self.regions.get(..self.used)?;
        let before: u32 = self.before.iter().sum();
        let seen = if self.after >= before {
            Travel::BeadBelow
        } else {
            Travel::BeadAbove
        };
        let travel = travel.unwrap_or(seen);
        let largest = regions.iter().map(|r| r.count).fold(0.0, f64::max);
        let mut candidates = regions
            .iter()
            .filter(|r| r.count * POOL_REGION_FRACTION >= largest);
        let pool = match travel {
            Travel::BeadBelow => candidates.next_back(),
            Travel::BeadAbove => candidates.next(),
        }?;
        Some(pool.pool(travel))
    }
}

/// The plate plane in the rectified left camera frame: `normal . p = offset`, unit normal
/// pointing towards the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlatePlane {
    /// Unit normal.
    pub normal: [f32; 3],
    /// Offset.
    pub offset: f32,
}

impl PlatePlane {
    /// The plane through three points, normal turned towards the camera; `None` if they are
    /// collinear.
    ///
    /// ```
    /// use weldstereo_core::geometry::Point;
    /// use weldstereo_core::profile::PlatePlane;
    /// let p = |x, y, z| Point { x, y, z };
    /// let plane = PlatePlane::through(p(0.0, 0.0, 100.0), p(1.0, 0.0, 100.0), p(0.0, 1.0, 100.0)).unwrap();
    /// assert_eq!(plane.height(p(5.0, 5.0, 98.0)), 2.0);
    /// ```
    pub fn through(a: Point, b: Point, c: Point) -> Option<Self> {
        let (u, v) = (sub(b, a), sub(c, a));
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        let len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        if len.is_nan() || len <= 0.0 {
            return None;
        }
        let mut n = [n[0] / len, n[1] / len, n[2] / len];
        let mut offset = dot(n, [a.x, a.y, a.z]);
        // The camera (origin) is on the positive side.
        if offset > 0.0 {
            n = [-n[0], -n[1], -n[2]];
            offset = -offset;
        }
        Some(Self { normal: n, offset })
    }

    /// The plate as a plane in disparity space over a `(w, h)` image: the plane through the
    /// disparities of the three pixels [`plate_plane`](crate::lockon::survey::plate_plane)
    /// takes, so the two are each other's inverse. `None` where a ray misses the plate.
    ///
    /// ```
    /// use weldstereo_core::geometry::{Plane, Reprojection};
    /// use weldstereo_core::lockon::survey::plate_plane;
    /// let q = [[1.0, 0.0, 0.0, -320.0], [0.0, 1.0, 0.0, -240.0], [0.0, 0.0, 0.0, 1000.0], [0.0, 0.0, 0.02, 0.0]];
    /// let r = Reprojection::new(q).unwrap();
    /// let d = Plane { a: 0.01, b: 0.1, c: 200.0 };
    /// let back = plate_plane(&r, &d, (640, 480)).unwrap().disparity_plane(&r, (640, 480)).unwrap();
    /// assert!((back.a - d.a).abs() < 1e-4 && (back.b - d.b).abs() < 1e-4 && (back.c - d.c).abs() < 1e-2);
    /// ```
    pub fn disparity_plane(
        &self,
        reproject: &Reprojection,
        (w, h): (usize, usize),
    ) -> Option<Plane> {
        let (w, h) = (w as f32, h as f32);
        let mut fit = PlaneFit::default();
        for (u, v) in [(0.1 * w, 0.1 * h), (0.9 * w, 0.1 * h), (0.5 * w, 0.9 * h)] {
            fit.add(
                u,
                v,
                reproject.disparity_on_plane(u, v, (self.normal, self.offset))?,
            );
        }
        fit.solve()
    }

    /// Signed height of `p` above the plate, towards the camera.
    pub fn height(&self, p: Point) -> f32 {
        dot(self.normal, [p.x, p.y, p.z]) - self.offset
    }

    /// The unit lateral direction: the camera's x axis laid on the plate.
    pub fn lateral(&self) -> [f32; 3] {
        let n = self.normal;
        let e = [1.0 - n[0] * n[0], -n[0] * n[1], -n[0] * n[2]];
        let len = sqrt(dot(e, e)).max(f32::MIN_POSITIVE);
        [e[0] / len, e[1] / len, e[2] / len]
    }
}

fn sub(a: Point, b: Point) -> [f32; 3] {
    [a.x - b.x, a.y - b.y, a.z - b.z]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sqrt(x: f32) -> f32 {
    libm::sqrtf(x)
}

/// A cross-section resampled at a fixed lateral spacing: mean height per bin, NaN where no
/// point fell. The caller provides the bins.
pub struct Section<'a> {
    /// Lateral position of bin 0's centre, mm.
    pub start: f32,
    /// Bin spacing, mm.
    pub spacing: f32,
    heights: &'a mut [f32],
    counts: &'a mut [u16],
    used: usize,
}

impl<'a> Section<'a> {
    /// A section over `heights.len()` bins of `spacing` mm from `start` mm; `counts` must be as
    /// long as `heights`.
    pub fn new(start: f32, spacing: f32, heights: &'a mut [f32], counts: &'a mut [u16]) -> Self {
        let n = heights.len().min(counts.len());
        heights.iter_mut().for_each(|h| *h = 0.0);
        counts.iter_mut().for_each(|c| *c = 0);
        Self {
            start,
            spacing,
            heights: &mut heights[..n],
            counts: &mut counts[..n],
            used: 0,
        }
    }

    /// Add a point at lateral position `s` with height `h`; points outside the bins are
    /// dropped and `false` returned.
    pub fn add(&mut self, s: f32, h: f32) -> bool {
        let i = libm::floorf((s - self.start) / self.spacing + 0.5);
        if i.is_nan() || i < 0.0 || i as usize >= self.heights.len() || !h.is_finite() {
            return false;
        }
        let i = i as usize;
        if let (Some(sum), Some(c)) = (self.heights.get_mut(i), self.counts.get_mut(i)) {
            *sum += h;
            *c = c.saturating_add(1);
            self.used += 1;
        }
        true
    }

    /// Turn sums into means (NaN for empty bins); returns the bins.
    pub fn finish(self) -> &'a [f32] {
        for (h, c) in self.heights.iter_mut().zip(self.counts.iter()) {
            *h = if *c > 0 { *h / f32::from(*c) } else { f32::NAN };
        }
        self.heights
    }
}

/// The measures of a bead-on-plate cross-section. Lengths mm, angles degrees; lateral
/// positions along the section (larger = image right).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measures {
    /// Toe positions, image left and right.
    pub toes: (f32, f32),
    /// Width toe to toe.
    pub width: f32,
    /// Reinforcement height above the plate line.
    pub height: f32,
    /// Toe angles (ISO 5817: 180 = flush), left and right; NaN when the face is too short.
    pub toe_angles: (f32, f32),
    /// Area above the plate line between the toes, mm².
    pub area: f32,
    /// Undercut depth below the plate line beside each toe (0 = none), left and right.
    pub undercut: (f32, f32),
    /// The plate line the measures refer to (height against lateral position).
    pub plate: Line,
}

impl Measures {
    /// The scalar measures in `profiles.csv`'s order: width, height, toe angles (left, right),
    /// area, undercuts (left, right).
    ///
    /// ```
    /// use weldstereo_core::profile::Measures;
    /// let m = Measures { width: 8.0, undercut: (0.1, 0.2), ..Measures::default() };
    /// assert_eq!(m.values()[0], 8.0);
    /// assert_eq!(m.values()[6], 0.2);
    /// ```
    pub fn values(&self) -> [f32; 7] {
        [
            self.width,
            self.height,
            self.toe_angles.0,
            self.toe_angles.1,
            self.area,
            self.undercut.0,
            self.undercut.1,
        ]
    }

    /// Set the scalar measures from [`values`](Self::values)' order.
    ///
    /// ```
    /// use weldstereo_core::profile::Measures;
    /// let mut m = Measures::default();
    /// m.set_values([8.0, 2.0, 150.0, 140.0, 12.0, 0.1, 0.2]);
    /// assert_eq!((m.width, m.toe_angles.1, m.undercut.0), (8.0, 140.0, 0.1));
    /// ```
    pub fn set_values(&mut self, v: [f32; 7]) {
        let [width, height, toe_left, toe_right, area, undercut_left, undercut_right] = v;
        self.width = width;
        self.height = height;
        self.toe_angles = (toe_left, toe_right);
        self.area = area;
        self.undercut = (undercut_left, undercut_right);
    }
}

/// Settings of [`measure`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasureConfig {
    /// Height above the plate line that counts as bead, mm (above the noise).
    pub toe_level: f32,
    /// The toe level rises to this many times the plate's scatter (the RMS height of the plate
    /// line's inlier bins) where that is higher: a rig with less depth resolution, or a
    /// matcher's rounding of the toe's corner, leaves a low shelf beside the face that a fixed
    /// level would walk onto.
    pub toe_noise: f32,
    /// Plate inlier band for the plate line, mm.
    pub plate_band: f32,
    /// How far beside a toe undercut is looked for, mm.
    pub undercut_reach: f32,
    /// Smallest height that is a bead, mm.
    pub min_height: f32,
    /// Plate a bead needs on each side, mm (inlier bins of the plate line).
    pub plate_beside: f32,
    /// Half-width around each toe where 80% of the bins must hold points, mm.
    pub toe_support: f32,
    /// Fraction of a fillet's upper leg below which its face is not used for the toe's fit:
    /// the matcher's windows round the steep corner at a fillet's toe.
    pub fillet_face_from: f32,
}

/// Why a section gave no measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unmeasured {
    /// No plate line could be fitted.
    NoPlate,
    /// Nothing stands out of the plate.
    NoBead,
    /// The raised part has no plate on one side (a fillet's upper plate, or the section's
    /// end): fillet joints are not measured by this bead-on-plate measure.
    OpenSide,
    /// Too few points around a toe (glare, the pool's halo, occlusion).
    ToeHidden,
    /// A lap fillet's section shows only one of the two plates.
    OnePlate,
}

impl Unmeasured {
    /// A short name for flags.
    pub fn name(&self) -> &'static str {
        match self {
            Self::NoPlate => "no-plate",
            Self::NoBead => "no-bead",
            Self::OpenSide => "open-side",
            Self::ToeHidden => "toe-hidden",
            Self::OnePlate => "one-plate",
        }
    }
}

impl Default for MeasureConfig {
    fn default() -> Self {
        Self {
            toe_level: 0.08,
            toe_noise: 3.0,
            plate_band: 0.12,
            undercut_reach: 1.5,
            min_height: 0.3,
            plate_beside: 1.5,
            toe_support: 0.6,
            fillet_face_from: 0.3,
        }
    }
}

/// Measure a resampled section `bins` (heights above the plate plane, NaN = empty) whose bin `i`
/// lies at `start + i * spacing`, or why it cannot be measured.
///
/// ```
/// use weldstereo_core::profile::{measure, MeasureConfig};
/// // A parabolic bead 6 mm wide, 1.5 mm high, on a flat plate, 0.1 mm bins from -10 mm.
/// let bins: Vec<f32> = (0..200).map(|i| {
///     let s = -10.0 + i as f32 * 0.1;
///     if s.abs() < 3.0 { 1.5 * (1.0 - (s / 3.0) * (s / 3.0)) } else { 0.0 }
/// }).collect();
/// let m = measure(&bins, -10.0, 0.1, &MeasureConfig::default()).unwrap();
/// assert!((m.width - 6.0).abs() < 0.1 && (m.height - 1.5).abs() < 0.01);
/// assert!((m.area - 6.0).abs() < 0.1); // 2/3 w h
/// let toe = 180.0 - (2.0f32 * 1.5 / 3.0).atan().to_degrees(); // slope 2h/(w/2) at the toe
/// assert!((m.toe_angles.0 - toe).abs() < 1.0 && (m.toe_angles.1 - toe).abs() < 1.0);
/// ```
pub fn measure(
    bins: &[f32],
    start: f32,
    spacing: f32,
    cfg: &MeasureConfig,
) -> Result<Measures, Unmeasured> {
    let at = |i: usize| start + i as f32 * spacing;
    let plate = plate_line(bins, start, spacing, cfg.plate_band).ok_or(Unmeasured::NoPlate)?;
    let h = |i: usize| bins.get(i).map_or(f32::NAN, |v| v - plate.at(at(i)));
    // The crest: the highest bin of the 11-bin running median, so a spike a few bins wide (a
    // mismatch at the image's edge) is not taken for the bead; its height is the highest bin
    // beside it.
    let (crest, _) = (0..bins.len())
        .map(|i| (i, median11(&h, i)))
        .filter(|(_, v)| v.is_finite())
        .fold((0, f32::MIN), |b, c| if c.1 > b.1 { c } else { b });
    let top = (crest.saturating_sub(5)..crest + 6)
        .map(&h)
        .filter(|v| v.is_finite())
        .fold(f32::MIN, f32::max);
    if top < cfg.min_height {
        return Err(Unmeasured::NoBead);
    }
    let level = toe_level(&h, bins.len(), cfg);
    let toe_left = walk(&h, crest, -1, level, bins.len()).ok_or(Unmeasured::OpenSide)?;
    let toe_right = walk(&h, crest, 1, level, bins.len()).ok_or(Unmeasured::OpenSide)?;
    // A bead on a plate has plate on both sides; a fillet's upper plate on one side does not.
    let plate_beside = |range: core::ops::Range<usize>| {
        range.filter(|&i| h(i).abs() <= cfg.plate_band).count() as f32 * spacing
    };
    if plate_beside(0..toe_left) < cfg.plate_beside
        || plate_beside(toe_right + 1..bins.len()) < cfg.plate_beside
    {
        return Err(Unmeasured::OpenSide);
    }
    if !toe_seen(bins, toe_left, cfg, spacing) || !toe_seen(bins, toe_right, cfg, spacing) {
        return Err(Unmeasured::ToeHidden);
    }
    let left = face_fit(&h, toe_left, 1, (0.0, top), at);
    let right = face_fit(&h, toe_right, -1, (0.0, top), at);
    let sl = left.map_or(at(toe_left), |f| f.0);
    let sr = right.map_or(at(toe_right), |f| f.0);
    let area: f32 = (toe_left..=toe_right)
        .map(&h)
        .filter(|v| v.is_finite())
        .map(|v| v.max(0.0) * spacing)
        .sum();
    Ok(Measures {
        toes: (sl, sr),
        width: sr - sl,
        height: top,
        toe_angles: (
            left.map_or(f32::NAN, |f| f.1),
            right.map_or(f32::NAN, |f| f.1),
        ),
        area,
        undercut: (
            undercut(&h, toe_left, -1, cfg.undercut_reach, spacing),
            undercut(&h, toe_right, 1, cfg.undercut_reach, spacing),
        ),
        plate,
    })
}

/// The height a toe walk stops below: [`MeasureConfig::toe_level`], or
/// [`MeasureConfig::toe_noise`] times the RMS height of the plate line's inlier bins (`h` over
/// `n` bins) where that is higher.
fn toe_level(h: &impl Fn(usize) -> f32, n: usize, cfg: &MeasureConfig) -> f32 {
    let (mut sum, mut count) = (0.0f32, 0u32);
    for v in (0..n).map(h).filter(|v| v.abs() <= cfg.plate_band) {
        sum += v * v;
        count += 1;
    }
    if count == 0 {
        return cfg.toe_level;
    }
    cfg.toe_level.max(cfg.toe_noise * sqrt(sum / count as f32))
}

/// The median of the seen bins among the eleven around `i` (NaN when fewer than six are seen).
fn median11(h: &impl Fn(usize) -> f32, i: usize) -> f32 {
    let mut v = [0.0f32; 11];
    let mut n = 0;
    for j in i.saturating_sub(5)..i + 6 {
        let x = h(j);
        if x.is_finite() {
            if let Some(slot) = v.get_mut(n) {
                *slot = x;
                n += 1;
            }
        }
    }
    if n < 6 {
        return f32::NAN;
    }
    let seen = v.get_mut(..n).unwrap_or(&mut []);
    seen.sort_unstable_by(f32::total_cmp);
    seen.get(n / 2).copied().unwrap_or(f32::NAN)
}

/// Whether most bins around a toe hold points: a gap means the face or the plate beside it is
/// unseen.
fn toe_seen(bins: &[f32], toe: usize, cfg: &MeasureConfig, spacing: f32) -> bool {
    let reach = (cfg.toe_support / spacing) as isize;
    let range = (toe as isize - reach).max(0) as usize..(toe as isize + reach + 1).max(0) as usize;
    let n = range.len().max(1);
    range
        .filter(|&i| bins.get(i).is_some_and(|v| v.is_finite()))
        .count()
        * 10
        >= n * 8
}

/// Undercut depth beside a toe: the lowest height below the plate line within `reach` mm of
/// the toe bin in direction `dir` (0 = none).
fn undercut(h: &impl Fn(usize) -> f32, toe: usize, dir: isize, reach: f32, spacing: f32) -> f32 {
    let mut low: f32 = 0.0;
    for k in 1..=(reach / spacing) as usize {
        let i = toe as isize + dir * k as isize;
        if i < 0 {
            break;
        }
        let v = h(i as usize);
        if v.is_finite() {
            low = low.min(v);
        }
    }
    if low < 0.0 {
        -low
    } else {
        0.0
    }
}

/// From the crest, step in `dir` until the height falls below `level`; the last bin above it.
fn walk(
    h: &impl Fn(usize) -> f32,
    crest: usize,
    dir: isize,
    level: f32,
    n: usize,
) -> Option<usize> {
    let mut i = crest as isize;
    let mut last = crest;
    let mut gap = 0;
    loop {
        i += dir;
        if i < 0 || i as usize >= n {
            return None;
        }
        let v = h(i as usize);
        if !v.is_finite() {
            gap += 1;
            if gap > 5 {
                return Some(last);
            }
            continue;
        }
        gap = 0;
        if v < level {
            return Some(last);
        }
        last = i as usize;
    }
}

/// Highest part of the face (fraction of the bead's height) the toe's parabola is fitted to:
/// a curved face flattens a straight fit, and the crest would bend a parabola.
const FACE_TOP: f32 = 0.9;

/// The toe from the face: a parabola fitted to the face from `from` (a fraction of the bead's
/// height `top`, 0 = the toe bin) up to [`FACE_TOP`] of it gives where the face meets the plate line and its slope there. Returns
/// `(toe position, toe angle)`; `None` when the face has too few points.
fn face_fit(
    h: &impl Fn(usize) -> f32,
    toe: usize,
    inward: isize,
    (from, top): (f32, f32),
    at: impl Fn(usize) -> f32,
) -> Option<(f32, f32)> {
    let mut fit = PlaneFit::default();
    let origin = at(toe);
    let mut i = toe as isize;
    for _ in 0..400 {
        let v = h(i as usize);
        if v.is_finite() {
            if v > FACE_TOP * top {
                break;
            }
            let s = at(i as usize) - origin;
            if v >= from * top {
                fit.add(s, s * s, v);
            }
        }
        i += inward;
        if i < 0 {
            break;
        }
    }
    let q = fit.solve().filter(|_| fit.count() >= 4)?;
    // Root of c + a s + b s^2 nearest the toe bin.
    let (a, b, c) = (q.a, q.b, q.c);
    let root = if b.abs() < 1e-6 {
        -c / a
    } else {
        let disc = a * a - 4.0 * b * c;
        if disc < 0.0 {
            -c / a
        } else {
            let r = libm::sqrtf(disc);
            let (r1, r2) = ((-a + r) / (2.0 * b), (-a - r) / (2.0 * b));
            if r1.abs() < r2.abs() {
                r1
            } else {
                r2
            }
        }
    };
    // Trust the root only near the toe bin; else keep the bin.
    let root = if root.is_finite() && root.abs() < 1.0 {
        root
    } else {
        0.0
    };
    let slope = a + 2.0 * b * root;
    Some((origin + root, 180.0 - libm::atanf(slope.abs()).to_degrees()))
}

/// The plate's trace in the section: the line with the most bins within `band` among lines
/// through bins near both ends, refined by least squares over its inliers.
fn plate_line(bins: &[f32], start: f32, spacing: f32, band: f32) -> Option<Line> {
    let at = |i: usize| start + i as f32 * spacing;
    let finite: usize = bins.iter().filter(|v| v.is_finite()).count();
    if finite < 10 {
        return None;
    }
    let n = bins.len();
    let pick = |k: usize, from_end: bool| {
        // The k-th finite bin from one end.
        let mut seen = 0;
        for j in 0..n {
            let i = if from_end { n - 1 - j } else { j };
            if bins.get(i).is_some_and(|v| v.is_finite()) {
                if seen == k {
                    return Some(i);
                }
                seen += 1;
            }
        }
        None
    };
    let inliers = |l: &Line| {
        bins.iter()
            .enumerate()
            .filter(|(i, v)| (**v - l.at(at(*i))).abs() <= band)
            .count()
    };
    let mut best: Option<(usize, Line)> = None;
    let step = (finite / 64).max(1);
    for a in (0..finite / 3).step_by(step) {
        for b in (0..finite / 3).step_by(step * 4) {
            let (Some((i, vi)), Some((j, vj))) = (
                pick(a, false).and_then(|i| Some((i, *bins.get(i)?))),
                pick(b, true).and_then(|j| Some((j, *bins.get(j)?))),
            ) else {
                continue;
            };
            let mut fit = LineFit::default();
            fit.add(at(i), vi);
            fit.add(at(j), vj);
            if let Some(l) = fit.solve() {
                let c = inliers(&l);
                if best.is_none_or(|(k, _)| c > k) {
                    best = Some((c, l));
                }
            }
        }
    }
    let (_, mut line) = best?;
    for _ in 0..3 {
        let mut fit = LineFit::default();
        for (i, v) in bins.iter().enumerate() {
            if (v - line.at(at(i))).abs() <= band {
                fit.add(at(i), *v);
            }
        }
        line = fit.solve()?;
    }
    Some(line)
}
