//! The pool and freeze-line stage on one grey view (`weldstereo pool`): the core's
//! [`PoolTracker`] fed row by row at the grey level the core's [`Levels`] takes from a frame's
//! histogram, and an overlay of what it found.

use crate::image_io::Grey;
use serde::Serialize;
use weldstereo_core::profile::levels::{Level, Levels, DEFAULT_GLARE_LEVEL, DEFAULT_POOL_LEVEL};
use weldstereo_core::profile::section::SectionConfig;
use weldstereo_core::profile::{Pool, PoolTracker, Travel};

/// Settings of [`find`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoolSettings {
    /// The pool's grey level: fixed, or from the levels' frame's histogram.
    pub pool_level: Level,
    /// The glare level (reported and drawn; the pool stage does not use it).
    pub glare_level: Level,
    /// Pool pixels a row needs to count as a pool row.
    pub min_px: u32,
    /// The bead's side: one view shows no heights to find it from.
    pub travel: Travel,
}

impl Default for PoolSettings {
    fn default() -> Self {
        Self {
            pool_level: Level::Auto,
            glare_level: Level::Auto,
            min_px: SectionConfig::default().pool_min_px,
            travel: Travel::BeadBelow,
        }
    }
}

/// What [`find`] found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoolFound {
    /// The levels the histogram gave, `(pool, glare)` (`None`: no bright tail).
    pub derived: Option<(u8, u8)>,
    /// The pool level used.
    pub pool_level: u8,
    /// The glare level.
    pub glare_level: u8,
    /// The pool, when found.
    pub pool: Option<Pool>,
    /// First and last columns of the pool's pixels.
    pub columns: Option<(u32, u32)>,
}

impl PoolFound {
    /// The one-line report: freeze row and the pool's extent.
    ///
    /// ```
    /// use weldstereo_host::image_io::Grey;
    /// use weldstereo_host::pool::{find, levels_of, PoolSettings};
    /// let mut img = Grey { width: 64, height: 48, pixels: vec![60; 64 * 48] };
    /// for v in 10..30 {
    ///     for u in 20..40 {
    ///         img.pixels[v * 64 + u] = 220; // the pool
    ///     }
    /// }
    /// for v in 0..48 {
    ///     img.pixels[v * 64 + 5] = 140; // a halo's worth of grey between body and pool
    ///     img.pixels[v * 64 + 6] = 100;
    /// }
    /// let found = find(&img, levels_of([&img]), &PoolSettings::default());
    /// assert!(found.line().starts_with("freeze row 29, pool rows 10..29 (20), columns 20..39"), "{}", found.line());
    /// ```
    pub fn line(&self) -> String {
        let levels = format!(
            "pool level {}, glare level {}",
            self.pool_level, self.glare_level
        );
        let Some(p) = self.pool else {
            return format!("no pool ({levels})");
        };
        let (c0, c1) = self.columns.unwrap_or((0, 0));
        let side = match p.travel {
            Travel::BeadBelow => "below",
            Travel::BeadAbove => "above",
        };
        format!(
            "freeze row {}, pool rows {}..{} ({}), columns {c0}..{c1} (widest row {} px), centre column {:.1}, bead {side} ({levels})",
            p.freeze_row(),
            p.rows.0,
            p.rows.1,
            p.length_px(),
            p.width_px,
            p.column,
        )
    }

    /// The report as JSON.
    pub fn json(&self) -> Json {
        Json {
            pool_level: self.pool_level,
            glare_level: self.glare_level,
            derived: self.derived,
            pool: self.pool.map(|p| JsonPool {
                freeze_row: p.freeze_row(),
                rows: p.rows,
                centre_rows: p.centre_rows,
                columns: self.columns.unwrap_or((0, 0)),
                width_px: p.width_px,
                centre_column: p.column,
                bead: match p.travel {
                    Travel::BeadBelow => "below",
                    Travel::BeadAbove => "above",
                },
            }),
        }
    }
}

/// [`PoolFound`] as `pool --json` prints it.
#[derive(Serialize)]
pub struct Json {
    /// The pool level used.
    pub pool_level: u8,
    /// The glare level.
    pub glare_level: u8,
    /// The levels the histogram gave, `[pool, glare]`.
    pub derived: Option<(u8, u8)>,
    /// The pool, `null` when none was found.
    pub pool: Option<JsonPool>,
}

/// The pool in [`Json`].
#[derive(Serialize)]
pub struct JsonPool {
    /// The freeze line's row on the pool's centre line.
    pub freeze_row: u32,
    /// First and last rows of the pool.
    pub rows: (u32, u32),
    /// First and last rows where the pool covers its centre column.
    pub centre_rows: (u32, u32),
    /// First and last columns of its pixels.
    pub columns: (u32, u32),
    /// Its most pixels in one row.
    pub width_px: u32,
    /// Its mean column.
    pub centre_column: f32,
    /// The bead's side, `below` or `above`.
    pub bead: &'static str,
}

/// The levels `frames` give as a sensor takes them, `(pool, glare)`: each frame counted, then
/// [`Levels::finish`]ed (faded), in order; what the last gives serves the frame after it.
pub fn levels_of<'a>(frames: impl IntoIterator<Item = &'a Grey>) -> Option<(u8, u8)> {
    let mut levels = Levels::default();
    let mut derived = None;
    for frame in frames {
        for row in frame.pixels.chunks(frame.width.max(1)) {
            levels.push_row(row);
        }
        derived = levels.finish().or(derived);
    }
    derived
}

/// The pool and freeze line of `img` at the levels `derived` (from [`levels_of`] the frames
/// before, or `img` itself for a single view; `None`: the defaults) or the fixed ones `s` gives.
pub fn find(img: &Grey, derived: Option<(u8, u8)>, s: &PoolSettings) -> PoolFound {
    let pool_level = s
        .pool_level
        .resolve(derived.map(|d| d.0), DEFAULT_POOL_LEVEL);
    let glare_level = s
        .glare_level
        .resolve(derived.map(|d| d.1), DEFAULT_GLARE_LEVEL);
    let mut tracker = PoolTracker::default();
    for row in img.pixels.chunks(img.width.max(1)) {
        tracker.push_pixels(row, pool_level, 0, s.min_px);
    }
    let pool = tracker.finish_toward(Some(s.travel));
    let columns = pool.and_then(|p| {
        let rows = img.pixels.chunks(img.width.max(1));
        let inside = rows.enumerate().filter(|(v, _)| {
            let v = *v as u32;
            (p.rows.0..=p.rows.1).contains(&v)
        });
        let (lo, hi) = inside
            .flat_map(|(_, row)| row.iter().enumerate().filter(|(_, &g)| g >= pool_level))
            .fold((u32::MAX, 0), |(lo, hi), (u, _)| {
                (lo.min(u as u32), hi.max(u as u32))
            });
        (lo <= hi).then_some((lo, hi))
    });
    PoolFound {
        derived,
        pool_level,
        glare_level,
        pool,
        columns,
    }
}

/// `img` in colour with what [`find`] found drawn over it, RGB rows: the pool's pixels red,
/// other pixels as bright (an electrode, the arc, glints) blue, glare yellow, the pool's extent
/// a cyan box, the freeze row a green line and the pool's centre on it a magenta cross.
pub fn overlay(img: &Grey, found: &PoolFound) -> Vec<u8> {
    let (w, h) = (img.width, img.height);
    let mut rgb = Vec::with_capacity(w * h * 3);
    let rows = found.pool.map(|p| p.rows);
    for (i, &g) in img.pixels.iter().enumerate() {
        let v = (i / w.max(1)) as u32;
        let in_pool = rows.is_some_and(|(a, b)| (a..=b).contains(&v));
        let tint = if g >= found.glare_level {
            Some([255.0, 230.0, 0.0])
        } else if g >= found.pool_level && in_pool {
            Some([255.0, 40.0, 40.0])
        } else if g >= found.pool_level {
            Some([60.0, 120.0, 255.0])
        } else {
            None
        };
        let grey = f32::from(g);
        let px = match tint {
            Some(t) => t.map(|c| 0.45 * grey + 0.55 * c),
            None => [grey; 3],
        };
        rgb.extend(px.map(|c| c.round().clamp(0.0, 255.0) as u8));
    }
    let mut put = |u: i64, v: i64, c: [u8; 3]| {
        if (0..w as i64).contains(&u) && (0..h as i64).contains(&v) {
            let at = (v as usize * w + u as usize) * 3;
            if let Some(px) = rgb.get_mut(at..at + 3) {
                px.copy_from_slice(&c);
            }
        }
    };
    let (Some(p), Some((c0, c1))) = (found.pool, found.columns) else {
        return rgb;
    };
    let cyan = [0, 230, 230];
    let (r0, r1) = (i64::from(p.rows.0), i64::from(p.rows.1));
    for u in i64::from(c0)..=i64::from(c1) {
        put(u, r0, cyan);
        put(u, r1, cyan);
    }
    for v in r0..=r1 {
        put(i64::from(c0), v, cyan);
        put(i64::from(c1), v, cyan);
    }
    let freeze = i64::from(p.freeze_row());
    for u in 0..w as i64 {
        for dv in [-1, 0, 1] {
            put(u, freeze + dv, [0, 255, 0]);
        }
    }
    let cu = p.column.round() as i64;
    for d in -12i64..=12 {
        for t in [-1, 0, 1] {
            put(cu + d, freeze + t, [255, 0, 255]);
            put(cu + t, freeze + d, [255, 0, 255]);
        }
    }
    rgb
}
