//! The weld sensor: raw sensor rows in, one wire [`Profile`] per frame out, in fixed memory.
//!
//! [`WeldSensor`] joins the stages into the product's job and keeps what lasts from frame to
//! frame; a [`Frame`] is one frame's pass, borrowed from it: [`WeldSensor::start_frame`], one
//! [`Frame::push_row`] per raw row pair in sensor order, then [`Frame::finish`], which gives the
//! [`Report`] (and its message) now due. No frame is ever stored: each stage sees a row once.
//!
//! The measures reported are each one's median over [`SensorConfig::smooth_frames`] frames
//! centred on the frame ([`Centred`]), so a stretch of defects is reported at the frames and
//! millimetres where it is. The report of frame `f` therefore waits for the frames after it:
//! it leaves with frame `f + k`, `k =` [`SensorConfig::latency_frames`] `= smooth_frames / 2`
//! (2 frames by default: 67 ms at 30 fps; none with a window of one frame). Until then the
//! sensor holds it (at most [`MAX_LATENCY_FRAMES`] `+ 1` reports, in fixed memory), with the
//! frame's own header, section points and flags; the median and the spec's judgement are
//! added when it leaves, in frame order. At the end of a stream, [`WeldSensor::flush`] gives
//! out the last `k` frames' reports, their windows cut short as at the stream's start.
//!
//! What a frame does depends on where the sensor is:
//!
//! | phase | the frame's rows go through | at the frame's end |
//! |---|---|---|
//! | locking | the rectifier with the base tables, then up to [`MAX_PARALLEL_LOCKS`] lock-on windows side by side | the plate plane with the most support (more windows: the next frames) |
//! | surveying | the rectifier with the lock's plane folded into the right table, the band matcher over [`band::SURVEY_MM`] either side and every column, the samples, the pool tracker | the joint (bead or lap) and its plate from the samples, the measuring band, the pool and its bead side (from the samples); not measured |
//! | tracking, whole | the rectifier with the measuring band folded in, the band matcher over every row of [`SensorConfig::band_columns`] around the bead, the store (the rows the section can draw on around the pool the frame before saw; two rings when it saw none) and the samples | the plate refitted, the section, the bead's side and the weld's direction, the next window |
//! | tracking, window | as whole, over the rows and columns the last section drew on ([`plan::next_window`]) and the disparities up to [`band::WINDOW_HEADROOM_MM`] above the heights it saw | the plate's offset refitted (its standoff), the section, the next window |
//!
//! After lock-on, frames are matched whole only until one measures: then window frames follow
//! one another, each placed by the one before. A frame that does not measure is flagged and the
//! next frame recovers: a window miss makes the next frame whole, [`RELOCK_AFTER`] misses in a
//! row make the sensor lock on again (it goes back to the old plate if no new one is found),
//! an unreadable frame is skipped ([`WeldSensor::skip_frame`]). The memory is one
//! caller-provided arena of [`Memory::arena_words`]: lock-on's windows, the survey's stages and
//! a tracking frame's share one region, and the section's points reuse the samples' memory once
//! the plate is refitted.

pub mod band;
mod config;
pub mod image;
pub mod message;
pub mod plan;

use core::ops::Range;

pub use config::{
    band_matcher, Memory, SensorConfig, SensorError, GLARE, MAX_PARALLEL_LOCKS, RING_SLACK_ROWS,
    SAMPLE_ROWS, SECTION_BINS, SMOOTH_FRAMES, WORKING_RANGE_MM,
};

use crate::disparity::INVALID;
use crate::error::RowError;
use crate::geometry::{fit_plane_robust, Plane, Reprojection};
use crate::lockon::survey::{self, plate_plane, Joint, Samples};
use crate::lockon::{Lock, LockOn};
use crate::pipeline::StereoMatcher;
use crate::profile::levels::Levels;
use crate::profile::section::{
    ring_rows, FrameSection, Outcome, RowStore, Scene, SectionPoint, SectionStorage, STRAIGHT,
};
use crate::profile::smooth::{Centred, Shape, SMOOTH_MAX};
use crate::profile::{PlatePlane, Pool, Travel};
use crate::quality::{self, Judgement, Rules};
use crate::rectify::{RectifiedRow, RemapTable, StereoRectifier};
use crate::storage::Carver;
use crate::wire::{Profile, Status};
use band::{Band, BandSetup};
use plan::Window;

/// Frames in a row without measures before the plate is searched for again.
pub const RELOCK_AFTER: usize = 5;
/// Most frames between two plate searches while nothing is measured.
pub const RELOCK_MAX: usize = 320;
/// Heights around the current plate that a plate refit may use, mm.
pub const REFINE_REACH_MM: f32 = 2.0;
/// Over-limit spans each rule over the weld's length keeps.
pub const LENGTH_SPANS: usize = 64;
/// Most frames a report is held back for its median ([`SensorConfig::latency_frames`] of the
/// widest window).
pub const MAX_LATENCY_FRAMES: usize = SMOOTH_MAX / 2;
/// Reports the sensor holds: those waiting for the frames after them, and the one due.
const PENDING: usize = MAX_LATENCY_FRAMES + 1;

/// When a frame was taken and where along the weld.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stamp {
    /// Capture time, µs.
    pub timestamp_us: Option<u64>,
    /// Position along the weld, mm (else the travel speed places the frame, if given).
    pub position_mm: Option<f64>,
}

/// What a frame was used for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FrameKind {
    /// Searching for the plate.
    #[default]
    Locking,
    /// Finding the joint (not measured).
    Survey,
    /// Matched whole.
    Whole,
    /// Matched in a window of rows.
    Window,
    /// Not processed (unreadable, or the caller's error).
    Skipped,
}

/// How the frames so far were used.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Frames spent searching for the plate.
    pub locking: usize,
    /// Frames matched whole and measured from (not the survey's).
    pub whole: usize,
    /// Frames matched in a row window.
    pub windows: usize,
    /// Rows matched over all windows.
    pub window_rows: usize,
    /// Columns matched over all windows.
    pub window_columns: usize,
    /// Windows that gave no measures (the next frame is matched whole).
    pub window_misses: usize,
    /// Plate searches after frames without measures.
    pub relocks: usize,
    /// Section points beyond the point buffer, not measured.
    pub points_dropped: usize,
    /// Rows of whole frames' sections that their rings did not keep.
    pub rows_unkept: usize,
    /// Disparity rows refused by the section's store (out of order), per frame flagged.
    pub rows_refused: usize,
    /// Most rows one frame's section asked its store to keep (whole frames: both rings;
    /// windows: the rows matched), before the store's capacity.
    pub store_rows_asked: usize,
}

/// One frame's result.
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// Frame number since the sensor started.
    pub frame: u32,
    /// What the frame was used for.
    pub kind: FrameKind,
    /// The section and its measures (the median over frames, as reported).
    pub outcome: Outcome,
    /// This frame's own measures before the median (`values()` of the bead's or fillet's).
    pub raw: Option<[f32; 7]>,
    /// The spec's judgement, with a spec.
    pub judged: Option<Judgement>,
    /// Capture time, µs.
    pub timestamp_us: Option<u64>,
    /// Position along the weld, mm.
    pub position_mm: Option<f64>,
    /// The wire message.
    pub profile: Profile,
}

/// The plate the sensor is locked on and the band around it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Track {
    /// The band matched.
    pub setup: BandSetup,
    /// The band's heights.
    pub band: Band,
    /// The plate's disparity plane (a lap joint's lower plate).
    pub plate_disparity: Plane,
    /// The plate in 3D.
    pub plate: PlatePlane,
    /// The joint.
    pub joint: Joint,
    /// The joint is still to be found (the next frame is the survey's).
    pub surveying: bool,
}

/// What lasts from frame to frame.
struct State {
    frame: u32,
    reproject: Reprojection,
    /// Lock-on in progress: the next window and the best lock so far.
    locking: Option<(usize, Option<Lock>)>,
    track: Option<Track>,
    /// The band folded into the right table, and the table's `dx_base`.
    folded: Option<(BandSetup, i32)>,
    weld_direction: (f32, f32),
    window: Option<Window>,
    lost: usize,
    relock_at: usize,
    relocked: bool,
    travel: Travel,
    /// The pool the last band frame saw: a whole frame keeps the rows its section can draw on.
    hint: Option<Pool>,
    /// The bead's column last seen: a tracking frame's columns are around it.
    column: Option<f32>,
    smooth: Centred,
    rules: Option<(bool, Rules<LENGTH_SPANS>)>,
    /// Rules for another joint, from the survey of the frame given on: they judge the reports
    /// of that frame and after.
    rules_next: Option<(u32, bool, Rules<LENGTH_SPANS>)>,
    first_us: Option<u64>,
    counts: Counts,
    /// The frames' reports waiting for their medians, oldest at `head`.
    pending: [Report; PENDING],
    head: usize,
    queued: usize,
    /// The last report given out, and whether the last call gave it.
    report: Report,
    due: bool,
    /// The rectified left rows' histogram, and the pool and glare levels the frames so far
    /// give.
    levels: Levels,
    derived: Option<(u8, u8)>,
}

/// The arena's regions; `shared` is carved anew by each frame, for lock-on or the band.
struct Regions<'a> {
    rect: &'a mut [u64],
    folded: &'a mut [i16],
    shared: &'a mut [u64],
    heights: &'a mut [f32],
    counts: &'a mut [u16],
    out_row: &'a mut [u16],
}

/// The weld sensor (see the [module](self) docs).
pub struct WeldSensor<'a> {
    cfg: SensorConfig,
    memory: Memory,
    left: RemapTable<'a>,
    right: RemapTable<'a>,
    mem: Regions<'a>,
    st: State,
}

impl<'a> WeldSensor<'a> {
    /// Build the sensor over the base remap tables (which may live in flash) and `arena` (at
    /// least [`Memory::arena_words`] of [`SensorConfig::memory`]).
    pub fn new(
        cfg: SensorConfig,
        left: RemapTable<'a>,
        right: RemapTable<'a>,
        arena: &'a mut [u64],
    ) -> Result<Self, SensorError> {
        let memory = cfg.memory(&left, &right)?;
        let mut c = Carver::with_at_least(arena, memory.arena_words())?;
        let mem = Regions {
            rect: c.take(memory.rectifier / 8)?,
            folded: c.take(cfg.shape.entries())?,
            shared: c.take(memory.shared() / 8)?,
            heights: c.take(memory.section_bins)?,
            counts: c.take(memory.section_bins)?,
            out_row: c.take(cfg.shape.width)?,
        };
        let rules = match &cfg.spec {
            Some(s) => Some((false, Rules::new(s, quality::Joint::Butt, placed(&cfg))?)),
            None => None,
        };
        let st = State {
            frame: 0,
            reproject: Reprojection::new(cfg.q)?,
            locking: Some((0, None)),
            track: None,
            folded: None,
            weld_direction: STRAIGHT,
            window: None,
            lost: 0,
            relock_at: RELOCK_AFTER,
            relocked: false,
            travel: Travel::BeadBelow,
            hint: None,
            column: None,
            smooth: Centred::new(cfg.smooth_frames)?,
            rules,
            rules_next: None,
            first_us: None,
            counts: Counts::default(),
            pending: core::array::from_fn(|_| Report::default()),
            head: 0,
            queued: 0,
            report: Report::default(),
            due: false,
            levels: Levels::default(),
            derived: None,
        };
        Ok(Self {
            cfg,
            memory,
            left,
            right,
            mem,
            st,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SensorConfig {
        &self.cfg
    }

    /// The memory per stage.
    pub fn memory(&self) -> Memory {
        self.memory
    }

    /// The plate and band the sensor is locked on, once it is.
    pub fn track(&self) -> Option<&Track> {
        self.st.track.as_ref()
    }

    /// The base remap tables, left and right.
    pub fn tables(&self) -> (RemapTable<'a>, RemapTable<'a>) {
        (self.left, self.right)
    }

    /// The right remap table with the last band frame's band folded in, and that band.
    pub fn band_table(&self) -> Option<(RemapTable<'_>, BandSetup)> {
        let (setup, dx_base) = self.st.folded?;
        let table = RemapTable::with_dx_base(self.cfg.shape, self.mem.folded, dx_base).ok()?;
        Some((table, setup))
    }

    /// How the frames so far were used.
    pub fn counts(&self) -> Counts {
        self.st.counts
    }

    /// Frames started or skipped so far: the next frame's number.
    pub fn frames(&self) -> u32 {
        self.st.frame
    }

    /// The report the last [`Frame::finish`], [`skip_frame`](Self::skip_frame) or
    /// [`flush`](Self::flush) gave out: `None` when it gave none.
    pub fn report(&self) -> Option<&Report> {
        self.st.due.then_some(&self.st.report)
    }

    /// Frames a frame's report waits for: the report of frame `f` leaves with frame
    /// `f + latency_frames()` (see [`SensorConfig::latency_frames`]).
    pub fn latency_frames(&self) -> usize {
        self.st.smooth.lag()
    }

    /// Reports held back, waiting for the frames after them.
    pub fn pending(&self) -> usize {
        self.st.queued
    }

    /// Give out the oldest report held back, its median over the frames there are (the window
    /// cut short at the stream's end, as at its start): call it until `None` at the end of a
    /// stream, so that every frame's report leaves, in frame order. Frames after a flush are
    /// reported as before it.
    pub fn flush(&mut self) -> Option<&Report> {
        self.st.release();
        self.report()
    }

    /// What the last finished or skipped frame was used for (its report may be held back).
    pub fn last_kind(&self) -> FrameKind {
        self.st.newest().kind
    }

    /// The last finished or skipped frame's resampled section (its report may be held back):
    /// `(lateral mm, height above the plate mm)` of each bin that has points, in order. Only
    /// the last frame's is kept: the points of a report given out later are in its message.
    pub fn points(&self) -> impl Iterator<Item = (f32, f32)> + Clone + '_ {
        section_points(
            &self.st.newest().outcome,
            self.mem.heights,
            self.cfg.section.spacing_mm,
        )
    }

    /// Disparity per mm of height on the plate at the image centre, px, once locked: below
    /// about 1 the matcher's noise is more than the measures' 0.15 mm tolerance.
    pub fn px_per_mm_height(&self) -> Option<f32> {
        let t = self.st.track.as_ref()?;
        let (u, v) = (
            self.cfg.shape.width as f32 / 2.0,
            self.cfg.shape.height as f32 / 2.0,
        );
        let z = f64::from(self.st.reproject.point(u, v, t.plate_disparity.at(u, v))?.z);
        (z > 0.0).then(|| (self.st.reproject.focal_baseline() / (z * z)) as f32)
    }

    /// A frame that cannot be processed (unreadable): it is flagged `why`, takes its place in
    /// the measures' window, and its message goes out like any other. Gives the report now due
    /// (as [`Frame::finish`]).
    pub fn skip_frame(&mut self, stamp: Stamp, why: Status) -> Option<&Report> {
        let out = Outcome {
            flags: why,
            ..Outcome::default()
        };
        self.st.smooth.skip();
        let frame = self.st.frame;
        self.st.frame += 1;
        let heights: &[f32] = self.mem.heights;
        self.st.conclude(
            &self.cfg,
            frame,
            FrameKind::Skipped,
            stamp,
            out,
            None,
            heights,
        );
        self.report()
    }

    /// Start the next frame.
    pub fn start_frame(&mut self, stamp: Stamp) -> Frame<'_> {
        let cfg = &self.cfg;
        let st = &mut self.st;
        let memory = self.memory;
        let Regions {
            rect,
            folded,
            shared,
            heights,
            counts,
            out_row,
        } = &mut self.mem;
        let frame = st.frame;
        st.frame += 1;
        let mut work = Work::Idle(Status::NO_LOCK);
        let mut rectifier = None;
        match (st.locking, st.track) {
            (Some((next, _)), _) => {
                let lock_bytes = memory.lock_on;
                match lock_work(
                    cfg,
                    shared,
                    next,
                    lock_bytes,
                    (&st.reproject, st.glare(cfg)),
                ) {
                    Ok(w) => {
                        work = w;
                        rectifier =
                            StereoRectifier::new(cfg.rectify(), self.left, self.right, rect).ok();
                    }
                    Err(flags) => work = Work::Idle(flags),
                }
            }
            (None, Some(t)) => {
                let plan = BandPlan::for_frame(cfg, st, &t);
                let survey = plan.kind == FrameKind::Survey;
                let band =
                    BandRegions::carve(&memory, (cfg, survey), folded, rect, shared, out_row);
                match band
                    .ok_or(Status::NO_LOCK)
                    .and_then(|band| start_band(cfg, st, plan, &t, (self.left, self.right), band))
                {
                    Ok((r, w)) => {
                        rectifier = Some(r);
                        work = Work::Band(w);
                    }
                    Err(flags) => work = Work::Idle(flags),
                }
            }
            (None, None) => {}
        }
        Frame {
            cfg,
            st,
            frame,
            stamp,
            rect: rectifier,
            work,
            failed: None,
            bins: (heights, counts),
        }
    }
}

/// The regions a band frame works in.
struct BandRegions<'s> {
    folded: &'s mut [i16],
    rect: &'s mut [u64],
    matcher: &'s mut [u64],
    store: &'s mut [u16],
    waiting: &'s mut [u8],
    samples: &'s mut [[f32; 3]],
    out_row: &'s mut [u16],
}

impl<'s> BandRegions<'s> {
    /// The band's stages carved from the shared region: a survey frame's over every column
    /// and without a store, a tracking frame's over its columns.
    fn carve(
        memory: &Memory,
        (cfg, survey): (&SensorConfig, bool),
        folded: &'s mut [i16],
        rect: &'s mut [u64],
        shared: &'s mut [u64],
        out_row: &'s mut [u16],
    ) -> Option<Self> {
        let (samples, store, waiting, matcher) = match survey {
            true => (memory.survey_samples, 0, 0, memory.survey_matcher),
            false => (
                memory.samples,
                cfg.store_rows * cfg.tracking_columns(),
                memory.waiting,
                memory.matcher,
            ),
        };
        let mut c = Carver::with_at_least(shared, memory.shared() / 8).ok()?;
        let samples = c.take::<f32>(samples / 4).ok()?;
        let samples = bytemuck::try_cast_slice_mut(
            samples
                .get_mut(..samples.len() / 12 * 12)
                .unwrap_or_default(),
        )
        .ok()?;
        Some(Self {
            folded,
            rect,
            samples,
            store: c.take(store).ok()?,
            waiting: c.take(waiting).ok()?,
            matcher: c.take(matcher / 8).ok()?,
            out_row,
        })
    }
}

/// The rows a band frame's store keeps.
enum Keep {
    /// None: the survey's frame only tracks the pool.
    Nothing,
    /// A window's rows.
    Rows(Range<usize>),
    /// A whole frame's rows around the pool the frame before saw, its bead side known.
    Around(Range<usize>),
    /// Two rings laid out for this reach (a whole frame after one that saw no pool).
    Rings((usize, usize)),
}

/// A band frame's stages: the band's plane folded into the right table (once per band), the
/// rectifier, the band matcher, the section and, on whole frames, the samples.
fn start_band<'s>(
    cfg: &SensorConfig,
    st: &mut State,
    plan: BandPlan,
    t: &Track,
    (left, right): (RemapTable<'s>, RemapTable<'s>),
    mem: BandRegions<'s>,
) -> Result<(StereoRectifier<'s>, BandWork<'s>), Status> {
    let w = cfg.shape.width;
    let shift = plan.setup.shift;
    if st.folded.map(|f| f.0.shift) != Some(shift) {
        st.folded = None;
        let base = right
            .fold_into(|u, v| shift.at(u, v), mem.folded)
            .map_err(|_| Status::NO_LOCK)?;
        st.folded = Some((plan.setup, base));
    }
    let dx_base = st.folded.map_or(0, |f| f.1);
    let folded: &'s [i16] = mem.folded;
    let folded =
        RemapTable::with_dx_base(cfg.shape, folded, dx_base).map_err(|_| Status::NO_LOCK)?;
    let mut rect =
        StereoRectifier::new(cfg.rectify(), left, folded, mem.rect).map_err(|_| Status::NO_LOCK)?;
    rect.set_right_rows(plan.rows.clone());
    if let Some(win) = &plan.window {
        // A window frame's stages look only at its columns: the matcher at both views', the
        // pool tracker at the left view's (the pool lies on the bead, inside them).
        rect.set_left_rows(win.left.clone());
        rect.set_columns(plan.columns.clone());
    }
    let m = cfg.band_matcher(plan.columns.len(), plan.setup.num, st.glare(cfg));
    let mut matcher = StereoMatcher::new(m, mem.matcher).map_err(|_| Status::NO_LOCK)?;
    matcher.set_warm_rows(u32::try_from(plan.warm_rows()).unwrap_or(u32::MAX));
    let scene = st.scene(cfg, t);
    // A whole frame after a frame that saw the pool keeps the rows its section can draw on
    // around that pool; one after none keeps two rings, for either side of a pool anywhere.
    let keep = match (&plan.window, st.hint) {
        _ if plan.kind == FrameKind::Survey => Keep::Nothing,
        (Some(_), _) => Keep::Rows(plan.rows.clone()),
        (None, Some(pool)) => {
            Keep::Around(scene.section_span(&pool, st.weld_direction, plan::WINDOW_MARGIN))
        }
        (None, None) => Keep::Rings(scene.ring_reach(st.weld_direction)),
    };
    let asked = match &keep {
        Keep::Nothing => 0,
        Keep::Rows(rows) | Keep::Around(rows) => rows.len(),
        Keep::Rings(reach) => (2 * ring_rows(*reach)).min(plan.rows.len()),
    };
    st.counts.store_rows_asked = st.counts.store_rows_asked.max(asked);
    let store_rows = asked.min(cfg.store_rows);
    let cols = plan.columns.clone();
    let store = RowStore::with_columns(
        mem.store
            .get_mut(..store_rows * cols.len())
            .unwrap_or_default(),
        cols,
        shift,
    );
    let known_side = matches!(keep, Keep::Around(_));
    let (mut section, rows) = match keep {
        // The survey's rows are not kept: it only tracks the pool, for the frames after it.
        Keep::Nothing => (FrameSection::new(scene, store), plan.rows.clone()),
        Keep::Rows(rows) => (FrameSection::new(scene, store), rows),
        Keep::Around(rows) => (FrameSection::whole(scene, store), rows),
        Keep::Rings(reach) => {
            let waiting = (m.latency_rows() + 2) * w;
            let waiting = mem.waiting.get_mut(..waiting).unwrap_or_default();
            let section = FrameSection::finding_side(scene, store, waiting, reach);
            (section, plan.rows.clone())
        }
    };
    section.start(rows);
    // Every band frame samples its disparities: a whole frame refits the plate to them, a
    // window frame its standoff.
    let samples = Samples::for_frame(mem.samples, plan.columns.len(), plan.rows.len());
    mem.out_row.fill(INVALID);
    let next = plan.rows.start;
    Ok((
        rect,
        BandWork {
            plan,
            matcher,
            section,
            samples: Some(samples),
            row: mem.out_row,
            next,
            refused: None,
            external: false,
            known_side,
        },
    ))
}

fn placed(cfg: &SensorConfig) -> bool {
    cfg.travel_mm_s.is_some() || cfg.positions
}

/// The resampled section's bins with points, as `(lateral, height above the plate)`.
fn section_points<'h>(
    out: &Outcome,
    heights: &'h [f32],
    spacing: f32,
) -> impl Iterator<Item = (f32, f32)> + Clone + 'h {
    let (lo, n, plate) = out.profile.unwrap_or((0.0, 0, Default::default()));
    heights
        .get(..n)
        .unwrap_or_default()
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .map(move |(i, v)| {
            let s = lo + i as f32 * spacing;
            (s, v - plate.at(s))
        })
}

/// Lock-on windows for the frame, side by side in the shared region.
fn lock_work<'s>(
    cfg: &SensorConfig,
    shared: &'s mut [u64],
    next: usize,
    lock_bytes: usize,
    (reproject, glare): (&Reprojection, u8),
) -> Result<Work<'s>, Status> {
    let lock_cfg = cfg.lock_on(glare);
    let windows = band::lock_windows(reproject, &lock_cfg, cfg.working_range_mm);
    let words = (lock_bytes / 8).max(1);
    let mut locks = heapless::Vec::new();
    let mut rest = shared;
    for &offset in windows.iter().skip(next) {
        if rest.len() < words || locks.is_full() {
            break;
        }
        let (head, tail) = rest.split_at_mut(words);
        rest = tail;
        let Ok(mut lock) = LockOn::new(lock_cfg, head) else {
            return Err(Status::NO_LOCK);
        };
        lock.start(offset);
        let _ = locks.push(lock);
    }
    if locks.is_empty() {
        return Err(Status::NO_LOCK);
    }
    Ok(Work::Lock {
        first: next,
        total: windows.len(),
        locks,
    })
}

/// What a band frame asks of a matcher outside the sensor ([`Frame::band`]).
#[derive(Clone, Debug, PartialEq)]
pub struct BandRequest {
    /// The band: disparities are 1/16 px above `setup.shift`, `setup.num` of them.
    pub setup: BandSetup,
    /// Rows matched.
    pub rows: Range<usize>,
    /// The first rows of `rows` matched only for the semi-global paths to settle: the sensor
    /// does not read their disparities (a matcher may leave them out).
    pub warm_rows: usize,
    /// Columns matched.
    pub columns: Range<usize>,
    /// Rows whose left view the section reads (the pool's).
    pub left_rows: Range<usize>,
}

/// What a band frame does.
#[derive(Clone, Debug)]
struct BandPlan {
    kind: FrameKind,
    setup: BandSetup,
    rows: Range<usize>,
    columns: Range<usize>,
    window: Option<Window>,
}

impl BandPlan {
    /// The window's warm rows ([`plan::Window::warm`]); none on a whole frame.
    fn warm_rows(&self) -> usize {
        self.window.as_ref().map_or(0, |w| w.warm)
    }

    fn for_frame(cfg: &SensorConfig, st: &mut State, t: &Track) -> Self {
        let (w, h) = (cfg.shape.width, cfg.shape.height);
        let window = st.window.take().filter(|_| !t.surveying);
        match window {
            Some(win) => Self {
                kind: FrameKind::Window,
                setup: BandSetup {
                    num: win.num.min(t.setup.num),
                    ..t.setup
                },
                rows: win.matched.start.min(h)..win.matched.end.min(h),
                columns: plan::within(win.columns.clone(), cfg.tracking_columns(), w),
                window: Some(win),
            },
            None => Self {
                kind: if t.surveying {
                    FrameKind::Survey
                } else {
                    FrameKind::Whole
                },
                setup: t.setup,
                rows: 0..h,
                columns: if t.surveying {
                    0..w
                } else {
                    let c = libm::roundf(st.column.unwrap_or(w as f32 / 2.0)).max(0.0) as usize;
                    plan::around(c, cfg.tracking_columns(), w)
                },
                window: None,
            },
        }
    }
}

/// A frame's working stages. One lives per frame, in place: the core has no heap to box the
/// larger variant into.
#[allow(clippy::large_enum_variant)]
enum Work<'s> {
    /// Nothing to do: the frame is flagged.
    Idle(Status),
    /// Lock-on windows `first..` of `total`.
    Lock {
        first: usize,
        total: usize,
        locks: heapless::Vec<LockOn<'s>, MAX_PARALLEL_LOCKS>,
    },
    /// Band matching and the section.
    Band(BandWork<'s>),
}

impl Work<'_> {
    /// Whether the frame's left rows set the pool and glare levels: not a window's, whose rows
    /// around the pool alone would weigh the histogram towards the pool's grey levels (on a
    /// fillet session that moved the freeze line a row, and the convexity 0.2 mm).
    fn sets_levels(&self) -> bool {
        !matches!(self, Work::Band(b) if b.plan.window.is_some())
    }
}

struct BandWork<'s> {
    plan: BandPlan,
    /// Rows came with their disparities from outside ([`Frame::push_matched`]).
    external: bool,
    /// A whole frame whose bead side the frame before gave.
    known_side: bool,
    matcher: StereoMatcher<'s>,
    section: FrameSection<'s>,
    /// Taken at the frame's end: the plate refitted to them, their memory holds the section's
    /// points.
    samples: Option<Samples<'s>>,
    row: &'s mut [u16],
    next: usize,
    refused: Option<usize>,
}

/// One frame's pass through the sensor (see the [module](self) docs).
pub struct Frame<'s> {
    cfg: &'s SensorConfig,
    st: &'s mut State,
    frame: u32,
    stamp: Stamp,
    rect: Option<StereoRectifier<'s>>,
    work: Work<'s>,
    failed: Option<RowError>,
    /// The resampled section's bins: heights, counts.
    bins: (&'s mut [f32], &'s mut [u16]),
}

impl<'s> Frame<'s> {
    /// The next raw row pair, in sensor order. A row of the wrong length, or one past the
    /// frame's height, is refused and nothing is consumed.
    pub fn push_row(&mut self, left: &[u8], right: &[u8]) -> Result<(), RowError> {
        self.take_row(Some((left, right)))
    }

    /// The raw rows this frame reads, `first..last + 1`: on a window frame the rows its
    /// rectified rows read, else every row. A camera interface that crops each frame to them
    /// need deliver only these; [`skip_row`](Self::skip_row) counts each of the others.
    pub fn raw_rows_needed(&mut self) -> Range<usize> {
        self.rect
            .as_mut()
            .map_or(0..0, |rect| rect.raw_rows_needed())
    }

    /// Count the next raw row pair without its pixels: one outside
    /// [`raw_rows_needed`](Self::raw_rows_needed), left out by the camera interface. The frame
    /// goes on as if it had been pushed. A row the frame reads is refused
    /// ([`RowError::Needed`]), as is one past the frame's height, and nothing is consumed.
    pub fn skip_row(&mut self) -> Result<(), RowError> {
        self.take_row(None)
    }

    /// The next raw row pair, or a skipped one, through the rectifier into the frame's work.
    fn take_row(&mut self, row: Option<(&[u8], &[u8])>) -> Result<(), RowError> {
        let Some(rect) = self.rect.as_mut() else {
            return Ok(());
        };
        let counted = self.work.sets_levels();
        let work = &mut self.work;
        let failed = &mut self.failed;
        let levels = &mut self.st.levels;
        let sink = |r: RectifiedRow<'_>| {
            if counted {
                levels.push_valid(r.left, r.left_valid);
            }
            push_rectified(work, failed, &r)
        };
        match row {
            Some((left, right)) => rect.push_row(left, right, sink)?,
            None => rect.skip_row(sink)?,
        };
        Ok(())
    }

    /// What a band frame asks of a matcher outside the sensor (an FPGA's, or recorded maps):
    /// the band, the rows and columns it matches, the rows whose left view it reads. `None` on
    /// a frame that does not match (lock-on, or nothing locked).
    pub fn band(&self) -> Option<BandRequest> {
        let Work::Band(b) = &self.work else {
            return None;
        };
        Some(BandRequest {
            setup: b.plan.setup,
            rows: b.plan.rows.clone(),
            warm_rows: b.plan.warm_rows(),
            columns: b.plan.columns.clone(),
            left_rows: b
                .plan
                .window
                .as_ref()
                .map_or(0..self.cfg.shape.height, |w| w.left.clone()),
        })
    }

    /// One rectified row pair from a rectifier outside the sensor, in row order: lock-on
    /// windows, or the band matcher and the section, take it as they take the sensor's own.
    pub fn push_rectified(&mut self, row: &RectifiedRow<'_>) -> Result<(), RowError> {
        let w = self.cfg.shape.width;
        for (which, got) in [
            ("left", row.left.len()),
            ("right", row.right.len()),
            ("left validity", row.left_valid.len()),
            ("right validity", row.right_valid.len()),
        ] {
            if got != w {
                return Err(RowError::Length {
                    which,
                    expected: w,
                    got,
                });
            }
        }
        if self.work.sets_levels() {
            self.st.levels.push_valid(row.left, row.left_valid);
        }
        push_rectified(&mut self.work, &mut self.failed, row);
        Ok(())
    }

    /// Rectified left row `v` (with its validity, `0` where the row has no raw source) and its
    /// disparity row from a matcher outside the sensor, in row order: 1/16 px above the band's
    /// shift ([`band`](Self::band)), [`INVALID`] where there is none. The stages after matching
    /// run as on the sensor's own rows. Ignored on a frame that does not match.
    pub fn push_matched(
        &mut self,
        v: usize,
        (left, left_valid): (&[u8], &[u8]),
        disparity: &[u16],
    ) -> Result<(), RowError> {
        let w = self.cfg.shape.width;
        for (which, got) in [
            ("left", left.len()),
            ("left validity", left_valid.len()),
            ("disparity", disparity.len()),
        ] {
            if got != w {
                return Err(RowError::Length {
                    which,
                    expected: w,
                    got,
                });
            }
        }
        if self.work.sets_levels() {
            self.st.levels.push_valid(left, left_valid);
        }
        let Work::Band(b) = &mut self.work else {
            return Ok(());
        };
        b.external = true;
        b.section.push_left(v, left);
        if b.plan.rows.contains(&v) {
            // A warm row's disparities are not read, whoever matched them (the sensor's own
            // matcher leaves them invalid).
            if v < b.plan.rows.start + b.plan.warm_rows() {
                b.row.fill(INVALID);
            } else {
                b.row.copy_from_slice(disparity);
            }
            b.next = v;
            b.emit();
        }
        Ok(())
    }

    /// End the frame: the last rows drain and the frame is concluded. Returns the report (with
    /// its message) now due: that of the frame [`WeldSensor::latency_frames`] before this one,
    /// whose median this frame completes; `None` while the first frames wait (or all of
    /// theirs, with a window of one frame, this frame's own).
    pub fn finish(mut self) -> Option<&'s Report> {
        if let Some(rect) = self.rect.as_mut() {
            let counted = self.work.sets_levels();
            let work = &mut self.work;
            let failed = &mut self.failed;
            let levels = &mut self.st.levels;
            rect.finish(|r| {
                if counted {
                    levels.push_valid(r.left, r.left_valid);
                }
                push_rectified(work, failed, &r)
            });
        }
        let Frame {
            cfg,
            st,
            frame,
            stamp,
            work,
            failed,
            bins: (heights, counts),
            ..
        } = self;
        let (kind, mut out) = match work {
            Work::Idle(flags) => (
                FrameKind::Skipped,
                Outcome {
                    flags,
                    ..Outcome::default()
                },
            ),
            Work::Lock {
                first,
                total,
                mut locks,
            } => (
                FrameKind::Locking,
                st.finish_lock(cfg, first, total, &mut locks),
            ),
            Work::Band(b) => st.finish_band(cfg, b, (&mut *heights, &mut *counts)),
        };
        if failed.is_some() {
            out.flags.insert(Status::BAD_FRAME);
        }
        // The levels of this frame's left rows are the next frame's.
        if let Some(d) = st.levels.finish() {
            st.derived = Some(d);
        }
        let raw = st.after(kind, &mut out);
        st.conclude(cfg, frame, kind, stamp, out, raw, heights);
        st.due.then_some(&st.report)
    }
}

/// One rectified row through the frame's stages.
fn push_rectified(work: &mut Work<'_>, failed: &mut Option<RowError>, r: &RectifiedRow<'_>) {
    match work {
        Work::Idle(_) => {}
        Work::Lock { locks, .. } => {
            for lock in locks.iter_mut() {
                if let Err(e) = lock.push_row(r.left, r.right, r.left_valid, r.right_valid) {
                    failed.get_or_insert(e);
                }
            }
        }
        Work::Band(b) => b.push(r, failed),
    }
}

impl BandWork<'_> {
    fn push(&mut self, r: &RectifiedRow<'_>, failed: &mut Option<RowError>) {
        self.section
            .push_left_in(r.y as usize, r.left, r.left_columns.clone());
        if !self.plan.rows.contains(&(r.y as usize)) {
            return;
        }
        let c = &self.plan.columns;
        fn cut<'r>(s: &'r [u8], c: &Range<usize>) -> &'r [u8] {
            s.get(c.clone()).unwrap_or_default()
        }
        let out = self.row.get_mut(c.clone()).unwrap_or_default();
        match self.matcher.push_row_masked(
            cut(r.left, c),
            cut(r.right, c),
            cut(r.left_valid, c),
            cut(r.right_valid, c),
            out,
        ) {
            Ok(Some(_)) => self.emit(),
            Ok(None) => {}
            Err(e) => {
                failed.get_or_insert(e);
            }
        }
    }

    /// The matcher's row out: into the section's store and the samples.
    fn emit(&mut self) {
        let v = self.next;
        self.next += 1;
        if let Err(y) = self.section.push_disparity(v, self.row) {
            self.refused.get_or_insert(y);
        }
        if let Some(s) = self.samples.as_mut() {
            s.push_raw_row(v, self.row, &self.plan.setup.shift);
        }
    }

    fn drain(&mut self) {
        if self.external {
            return;
        }
        let c = self.plan.columns.clone();
        while self
            .matcher
            .finish(self.row.get_mut(c.clone()).unwrap_or_default())
            .is_some()
        {
            self.emit();
        }
    }
}

impl State {
    /// The camera and plate as the section sees them.
    fn scene(&self, cfg: &SensorConfig, t: &Track) -> Scene {
        Scene {
            reproject: self.reproject,
            plate: t.plate,
            camera: cfg.camera,
            size: (cfg.shape.width, cfg.shape.height),
            lap: matches!(t.joint, Joint::Lap { .. }),
            cfg: crate::profile::section::SectionConfig {
                floor_mm: t.band.below_mm,
                top_mm: t.band.above_mm,
                pool_level: cfg
                    .pool_level
                    .resolve(self.derived.map(|d| d.0), cfg.section.pool_level),
                ..cfg.section
            },
        }
    }

    /// The glare level for this frame.
    fn glare(&self, cfg: &SensorConfig) -> u8 {
        cfg.glare_level.resolve(
            self.derived.map(|d| d.1),
            cfg.matcher.glare.unwrap_or(GLARE),
        )
    }

    fn finish_lock(
        &mut self,
        cfg: &SensorConfig,
        first: usize,
        total: usize,
        locks: &mut [LockOn<'_>],
    ) -> Outcome {
        self.counts.locking += 1;
        let mut flags = Status::LOCKING;
        let (_, mut best) = self.locking.unwrap_or((0, None));
        for lock in locks.iter_mut() {
            if let Some(found) = lock.finish() {
                if best.is_none_or(|b| found.support > b.support) {
                    best = Some(found);
                }
            }
        }
        let next = first + locks.len();
        if next < total {
            self.locking = Some((next, best));
            return Outcome {
                flags,
                ..Outcome::default()
            };
        }
        self.locking = None;
        match best.and_then(|lock| self.survey_track(cfg, &lock)) {
            Some(t) => {
                let relock = self.track.is_some();
                self.track = Some(t);
                self.weld_direction = STRAIGHT;
                self.travel = Travel::BeadBelow;
                self.hint = None;
                self.column = None;
                self.window = None;
                self.lost = 0;
                self.smooth.clear();
                self.relocked = relock;
            }
            None => {
                flags.insert(Status::NO_LOCK);
                // A first search goes on; a relock keeps the old plate.
                if self.track.is_none() {
                    self.locking = Some((0, None));
                }
            }
        }
        Outcome {
            flags,
            ..Outcome::default()
        }
    }

    /// The survey's band around a lock: as wide as [`band::SURVEY_MM`] where the matcher holds
    /// it, narrower where it does not.
    fn survey_track(&self, cfg: &SensorConfig, lock: &Lock) -> Option<Track> {
        let size = (cfg.shape.width, cfg.shape.height);
        let plate = plate_plane(&self.reproject, &lock.plane, size)?;
        let wide = band::survey(cfg.band);
        let setup = [1.0f32, 0.75, 0.5, 0.25]
            .into_iter()
            .map(|k| Band {
                below_mm: (wide.below_mm * k).max(cfg.band.below_mm),
                above_mm: (wide.above_mm * k).max(cfg.band.above_mm),
                ..wide
            })
            .chain(core::iter::once(cfg.band))
            .find_map(|b| {
                band::setup(&self.reproject, size, &lock.plane, b, cfg.max_disparities).ok()
            })?;
        Some(Track {
            setup,
            band: cfg.band,
            plate_disparity: lock.plane,
            plate,
            joint: Joint::Bead,
            surveying: true,
        })
    }

    fn finish_band(
        &mut self,
        cfg: &SensorConfig,
        mut b: BandWork<'_>,
        (heights, counts): (&mut [f32], &mut [u16]),
    ) -> (FrameKind, Outcome) {
        b.drain();
        let kind = b.plan.kind;
        let Some(mut t) = self.track else {
            return (kind, Outcome::default());
        };
        let kept = (t.plate_disparity, t.plate);
        let mut samples = b.samples.take();
        if kind == FrameKind::Survey {
            if let Some(s) = samples.as_mut() {
                self.survey(cfg, &mut t, s);
            }
            b.section.set_scene(self.scene(cfg, &t));
        }
        if let Some(s) = samples.as_mut() {
            match b.plan.window {
                None => refine_plate(cfg, &self.reproject, &mut t, s),
                Some(_) => refit_standoff(cfg, &self.reproject, &mut t, s),
            }
            b.section.set_plate(t.plate);
        }
        if kind == FrameKind::Survey {
            self.hint = b.section.pool().map(|pool| {
                let travel = samples
                    .as_ref()
                    .and_then(|s| bead_side(s.as_slice(), &t, &pool))
                    .unwrap_or(pool.travel);
                Pool { travel, ..pool }
            });
            self.travel = self.hint.map_or(self.travel, |p| p.travel);
            self.column = self.hint.map(|p| p.column).or(self.column);
            // The survey's frame is part of the acquisition: its rows were matched in the wide
            // band around the coarse lock, and its bead side was judged against that coarse
            // plate, so it is not measured. The next frame is matched whole in the measuring
            // band.
            self.track = Some(t);
            self.window = None;
            self.counts.locking += 1;
            return (
                kind,
                Outcome {
                    flags: Status::LOCKING,
                    ..Outcome::default()
                },
            );
        }
        let travel = (b.plan.window.is_some() || b.known_side).then_some(self.travel);
        let columns = b.plan.columns.clone();
        let mut direction = self.weld_direction;
        // The plate is refitted: the samples' memory now holds the section's points.
        let buf = samples.map(Samples::into_buf).unwrap_or_default();
        let n = buf.len() / 4 * 4;
        let points: &mut [SectionPoint] =
            bytemuck::try_cast_slice_mut(buf.get_mut(..n).unwrap_or_default()).unwrap_or_default();
        let mut storage = SectionStorage {
            points,
            heights,
            counts,
        };
        let mut out = b
            .section
            .finish(columns, travel, &mut direction, &mut storage);
        if let Some(y) = b.refused {
            let _ = y;
            self.counts.rows_refused += 1;
            out.flags.insert(Status::BAD_FRAME);
        }
        self.counts.points_dropped += out.dropped;
        self.weld_direction = direction;
        self.hint = out.pool;
        let section_middle = out
            .section_columns
            .as_ref()
            .filter(|c| !c.is_empty())
            .map(|c| (c.start + c.end) as f32 / 2.0);
        self.column = section_middle
            .or(out.pool.map(|p| p.column))
            .or(self.column);
        let measured = out.measures.is_some() || out.fillet.is_some();
        // The plate refitted to a frame is kept only if the frame measures: a frame of nothing
        // (the lens covered, the arc out) must not move the plate.
        if !measured {
            (t.plate_disparity, t.plate) = kept;
        } else {
            self.follow_plate(cfg, &mut t);
        }
        match &b.plan.window {
            Some(win) => {
                if out.pool.is_some_and(|p| win.clips(&p, cfg.shape.height)) {
                    out.pool_mm = None;
                }
                self.counts.windows += 1;
                self.counts.window_rows += win.matched.len();
                self.counts.window_columns += win.columns.len();
                if !measured {
                    self.counts.window_misses += 1;
                }
            }
            None => {
                self.counts.whole += 1;
                let rows = out.section_rows.clone().unwrap_or(0..0);
                self.counts.rows_unkept += rows.filter(|v| !b.section.store().holds(*v)).count();
                if let Some(p) = out.pool {
                    self.travel = p.travel;
                }
            }
        }
        self.window = match (&b.plan.window, measured, cfg.tracking) {
            (_, _, false) => None,
            (Some(_), false, _) => None,
            _ => plan::next_window(
                &self.scene(cfg, &t),
                &out,
                cfg.section.behind_mm,
                band::window_num(
                    &t.setup,
                    t.band,
                    out.top_mm.unwrap_or(f32::INFINITY) + plate_rise_mm(cfg, &t).max(0.0),
                ),
            ),
        };
        self.track = Some(t);
        (kind, out)
    }

    /// Set the band up again around the refitted plate once it has moved half the band's
    /// margin for the plate's fit from where the band was set up (at the image's centre), so
    /// a standoff that drifts on stays inside the band. The next frame folds the new band into
    /// the right table.
    fn follow_plate(&self, cfg: &SensorConfig, t: &mut Track) {
        let size = (cfg.shape.width, cfg.shape.height);
        let (u, v) = (size.0 as f32 / 2.0, size.1 as f32 / 2.0);
        let Ok(setup) = band::setup(
            &self.reproject,
            size,
            &t.plate_disparity,
            t.band,
            cfg.max_disparities,
        ) else {
            return;
        };
        if (setup.shift.at(u, v) - t.setup.shift.at(u, v)).abs() > t.band.margin_px / 2.0 {
            t.setup = setup;
        }
    }

    /// The joint from the survey frame's samples; the band for the frames after it.
    fn survey(&mut self, cfg: &SensorConfig, t: &mut Track, samples: &mut Samples<'_>) {
        let size = (cfg.shape.width, cfg.shape.height);
        let threshold = (0.15 * t.setup.px_per_mm).max(0.5);
        let n = samples.as_slice().len();
        let buf = samples.as_mut_slice();
        let found = survey::survey(
            buf.get_mut(..n).unwrap_or_default(),
            threshold,
            &self.reproject,
            size,
        );
        let (plane, joint) = found.unwrap_or((t.plate_disparity, Joint::Bead));
        let heights = band::for_joint(
            cfg.band,
            match joint {
                Joint::Lap { step_mm } => Some(step_mm),
                Joint::Bead => None,
            },
        );
        t.surveying = false;
        let (Some(plate), Ok(setup)) = (
            plate_plane(&self.reproject, &plane, size),
            band::setup(&self.reproject, size, &plane, heights, cfg.max_disparities),
        ) else {
            return;
        };
        // The frame in hand was matched in the survey's band: its store reads its own shift.
        t.plate_disparity = plane;
        t.plate = plate;
        t.joint = joint;
        t.band = heights;
        let fillet = matches!(joint, Joint::Lap { .. });
        let was = match (&self.rules_next, &self.rules) {
            (Some((_, was, _)), _) | (None, Some((was, _))) => Some(*was),
            (None, None) => None,
        };
        if let (Some(spec), Some(was)) = (&cfg.spec, was) {
            if was != fillet {
                let j = if fillet {
                    quality::Joint::Fillet
                } else {
                    quality::Joint::Butt
                };
                if let Ok(r) = Rules::new(spec, j, placed(cfg)) {
                    // The reports still held back were the other joint's.
                    self.rules_next = Some((self.frame.saturating_sub(1), fillet, r));
                }
            }
        }
        // The frames after this one match the measuring band.
        t.setup = setup;
    }

    /// Relock bookkeeping and the median over frames: returns the frame's own measures.
    fn after(&mut self, kind: FrameKind, out: &mut Outcome) -> Option<[f32; 7]> {
        if self.relocked && kind == FrameKind::Survey {
            out.flags.insert(Status::RELOCKED);
            self.relocked = false;
        }
        // Lock-on and survey frames are not part of the weld: they do not count as lost, and
        // are gaps in the median's window.
        if !matches!(kind, FrameKind::Whole | FrameKind::Window) {
            self.smooth.skip();
            return None;
        }
        if out.measures.is_some() || out.fillet.is_some() {
            self.lost = 0;
            self.relock_at = RELOCK_AFTER;
        } else {
            self.lost += 1;
            if self.lost >= self.relock_at {
                self.lost = 0;
                self.relock_at = (self.relock_at * 2).min(RELOCK_MAX);
                self.counts.relocks += 1;
                self.locking = Some((0, None));
            }
        }
        self.smooth_measures(out)
    }

    /// The frame's own measures into the median's window; its median is set when its report
    /// is given out ([`release`](Self::release)).
    fn smooth_measures(&mut self, out: &mut Outcome) -> Option<[f32; 7]> {
        if let Some(m) = out.measures.as_ref() {
            let raw = m.values();
            self.smooth.push(Shape::Bead, raw);
            Some(raw)
        } else if let Some(f) = out.fillet.as_ref() {
            let raw = f.values();
            let shape = Shape::Fillet {
                upper_on_right: f.upper_on_right(),
            };
            self.smooth.push(shape, raw);
            Some(raw)
        } else {
            self.smooth.skip();
            None
        }
    }

    /// Place the frame and encode its own section; hold its report back until the frames its
    /// median takes are in, and give out the report now due.
    #[allow(clippy::too_many_arguments)]
    fn conclude(
        &mut self,
        cfg: &SensorConfig,
        frame: u32,
        kind: FrameKind,
        stamp: Stamp,
        out: Outcome,
        raw: Option<[f32; 7]>,
        heights: &[f32],
    ) {
        if let (None, Some(t)) = (self.first_us, stamp.timestamp_us) {
            self.first_us = Some(t);
        }
        let position_mm = stamp.position_mm.or_else(|| {
            let v = cfg.travel_mm_s?;
            let (t, t0) = (stamp.timestamp_us?, self.first_us?);
            Some(v * t.saturating_sub(t0) as f64 * 1e-6)
        });
        let fillet = self
            .track
            .is_some_and(|t| matches!(t.joint, Joint::Lap { .. }));
        let header = message::Header {
            seq: frame,
            frame,
            timestamp_us: stamp.timestamp_us,
            position_mm,
            fillet,
        };
        // The frame's own section: the points are gone by the time its median is known.
        let profile = message::profile(
            &header,
            &out,
            None,
            section_points(&out, heights, cfg.section.spacing_mm),
        );
        let held = Report {
            frame,
            kind,
            outcome: out,
            raw,
            judged: None,
            timestamp_us: stamp.timestamp_us,
            position_mm,
            profile,
        };
        if self.queued >= PENDING {
            // Cannot happen (at most the lag's frames wait): give the oldest out unsmoothed
            // rather than lose it.
            self.release();
        }
        if let Some(slot) = self.pending.get_mut((self.head + self.queued) % PENDING) {
            *slot = held;
            self.queued += 1;
        }
        self.due = false;
        if self.queued > self.smooth.lag() {
            self.release();
        }
    }

    /// The last concluded frame's report: the newest held back, else the last given out.
    fn newest(&self) -> &Report {
        match self.queued {
            0 => &self.report,
            n => self
                .pending
                .get((self.head + n - 1) % PENDING)
                .unwrap_or(&self.report),
        }
    }

    /// Give out the oldest report held back: its measures become their median over its window
    /// (the frames there are so far), then it is judged and its message encoded. Sets `due`.
    fn release(&mut self) {
        self.due = false;
        if self.queued == 0 {
            return;
        }
        let back = self.queued - 1;
        let Some(slot) = self.pending.get_mut(self.head) else {
            return;
        };
        let mut r = core::mem::take(slot);
        self.head = (self.head + 1) % PENDING;
        self.queued -= 1;
        if let (Some(_), Some(values)) = (r.raw, self.smooth.median(back)) {
            if let Some(m) = r.outcome.measures.as_mut() {
                m.set_values(values);
            } else if let Some(f) = r.outcome.fillet.as_mut() {
                f.set_values(values);
            }
        }
        if self.rules_next.as_ref().is_some_and(|n| r.frame >= n.0) {
            if let Some((_, fillet, rules)) = self.rules_next.take() {
                self.rules = Some((fillet, rules));
            }
        }
        let placed_mm = r.position_mm.map(|v| v as f32);
        let input = message::measured(&r.outcome);
        // Lock-on and survey frames are not part of the weld's inspection: nothing is judged
        // on them.
        r.judged = match r.kind {
            FrameKind::Locking | FrameKind::Survey => None,
            _ => self
                .rules
                .as_mut()
                .map(|(_, rules)| rules.judge(&input, placed_mm)),
        };
        let header = message::Header {
            seq: r.frame,
            frame: r.frame,
            timestamp_us: r.timestamp_us,
            position_mm: r.position_mm,
            fillet: r.profile.fillet,
        };
        let mut p = message::profile(&header, &r.outcome, r.judged.as_ref(), core::iter::empty());
        p.x0_um = r.profile.x0_um;
        p.dx_um = r.profile.dx_um;
        p.z_scale_um = r.profile.z_scale_um;
        p.z_offset_um = r.profile.z_offset_um;
        p.points = core::mem::take(&mut r.profile.points);
        r.profile = p;
        self.report = r;
        self.due = true;
    }
}

/// Heights above the plate a sample must stand to count as the bead's, mm.
const BEAD_SIDE_MM: f32 = 0.5;
/// Reach of the samples beside a pool that decide its bead side, mm.
const BEAD_SIDE_REACH_MM: f32 = 10.0;

/// The pool's bead side from the survey frame's samples, against the plate refitted to them:
/// the side, along the image's rows, where more samples near the pool's column stand on the
/// bead (the survey's pool tracker judged its side against the coarse lock's plate). `None`
/// when neither side has such samples.
fn bead_side(samples: &[[f32; 3]], t: &Track, pool: &Pool) -> Option<Travel> {
    let px = t.setup.px_per_mm;
    let (raised, reach) = (BEAD_SIDE_MM * px, BEAD_SIDE_REACH_MM * px);
    let half = pool.width_px as f32 / 2.0 + 2.0 * px;
    let (first, last) = (pool.rows.0 as f32, pool.rows.1 as f32);
    let (mut above, mut below) = (0usize, 0usize);
    for &[u, v, d] in samples {
        if (u - pool.column).abs() > half || d - t.plate_disparity.at(u, v) < raised {
            continue;
        }
        if v < first && first - v <= reach {
            above += 1;
        } else if v > last && v - last <= reach {
            below += 1;
        }
    }
    match above.cmp(&below) {
        core::cmp::Ordering::Greater => Some(Travel::BeadAbove),
        core::cmp::Ordering::Less => Some(Travel::BeadBelow),
        core::cmp::Ordering::Equal => None,
    }
}

/// The samples a plate refit may use, moved to the front of `samples`: those within
/// [`REFINE_REACH_MM`] (or half a lap joint's step) of the current plate; with the largest
/// distance from a plane an inlier of the plate has, px.
fn near_plate<'b>(t: &Track, samples: &'b mut Samples<'_>) -> (&'b mut [[f32; 3]], f32) {
    let mm = match t.joint {
        Joint::Bead => REFINE_REACH_MM,
        Joint::Lap { step_mm } => REFINE_REACH_MM.min(step_mm / 2.0),
    };
    let n = samples.as_slice().len();
    let buf = samples.as_mut_slice().get_mut(..n).unwrap_or_default();
    let near = partition_near(buf, &t.plate_disparity, mm * t.setup.px_per_mm);
    let inlier = (0.15 * t.setup.px_per_mm).max(0.5);
    (buf.get_mut(..near).unwrap_or_default(), inlier)
}

/// Refit the plate's disparity plane to a whole frame's samples near the current plane, so a
/// bead or a lap joint's upper plate cannot take its place.
fn refine_plate(
    cfg: &SensorConfig,
    reproject: &Reprojection,
    t: &mut Track,
    samples: &mut Samples<'_>,
) {
    let (near, threshold) = near_plate(t, samples);
    let size = (cfg.shape.width, cfg.shape.height);
    if let Some(p) = fit_plane_robust(near, 3, threshold) {
        if let Some(plate) = plate_plane(reproject, &p, size) {
            t.plate_disparity = p;
            t.plate = plate;
        }
    }
}

/// How far the plate has risen since the band was set up around it, mm, at the image's centre:
/// the band's floor stays where it was set up, so a window's band reaches this much less above
/// the plate ([`WeldSensor`]'s band follows the plate once it has moved half its margin).
fn plate_rise_mm(cfg: &SensorConfig, t: &Track) -> f32 {
    let (u, v) = (cfg.shape.width as f32 / 2.0, cfg.shape.height as f32 / 2.0);
    let px = t.setup.px_per_mm.max(f32::MIN_POSITIVE);
    let (below, _) = t.band.span(f64::from(px));
    let band_plate = t.setup.shift.at(u, v) + below as f32;
    (t.plate_disparity.at(u, v) - band_plate) / px
}

/// Refit the plate's offset to a window frame's samples near the current plane, its normal
/// kept: the standoff as it drifts (the torch height, a plate tilted along the weld) between
/// whole frames, from the plate beside the bead in the window's rows. A window's rows are too
/// few to refit the tilt along them; a whole frame (after a miss) refits the whole plane.
fn refit_standoff(
    cfg: &SensorConfig,
    reproject: &Reprojection,
    t: &mut Track,
    samples: &mut Samples<'_>,
) {
    let (near, inlier_px) = near_plate(t, samples);
    let inlier_mm = inlier_px / t.setup.px_per_mm.max(f32::MIN_POSITIVE);
    let size = (cfg.shape.width, cfg.shape.height);
    let Some(rise) = standoff_change(reproject, &t.plate, near, inlier_mm) else {
        return;
    };
    let plate = PlatePlane {
        offset: t.plate.offset + rise,
        ..t.plate
    };
    if let Some(p) = plate.disparity_plane(reproject, size) {
        t.plate_disparity = p;
        t.plate = plate;
    }
}

/// Fewest plate samples a standoff refit takes.
const STANDOFF_SAMPLES: usize = 64;

/// How far above `plate` the samples' plate lies, mm: the mean height of those within
/// `inlier_mm` of their median. `None` with fewer than [`STANDOFF_SAMPLES`] samples. The
/// samples' disparities are overwritten with their heights.
fn standoff_change(
    reproject: &Reprojection,
    plate: &PlatePlane,
    samples: &mut [[f32; 3]],
    inlier_mm: f32,
) -> Option<f32> {
    let mut n = 0;
    for i in 0..samples.len() {
        let Some(&[u, v, d]) = samples.get(i) else {
            break;
        };
        let (Some(p), Some(slot)) = (reproject.point(u, v, d), samples.get_mut(n)) else {
            continue;
        };
        *slot = [u, v, plate.height(p)];
        n += 1;
    }
    let heights = samples.get_mut(..n)?;
    if heights.len() < STANDOFF_SAMPLES {
        return None;
    }
    let middle = heights.len() / 2;
    let (_, median, _) = heights.select_nth_unstable_by(middle, |a, b| a[2].total_cmp(&b[2]));
    let median = median[2];
    let (mut sum, mut count) = (0.0f32, 0u32);
    for h in heights.iter().map(|s| s[2]) {
        if (h - median).abs() <= inlier_mm {
            sum += h;
            count += 1;
        }
    }
    (count > 0).then(|| sum / count as f32)
}

/// Move the samples within `reach` of `plane` to the front, in their order; returns how many.
fn partition_near(samples: &mut [[f32; 3]], plane: &Plane, reach: f32) -> usize {
    let mut near = 0;
    for i in 0..samples.len() {
        let Some(&s) = samples.get(i) else { break };
        if (s[2] - plane.at(s[0], s[1])).abs() <= reach {
            if let Some(slot) = samples.get_mut(near) {
                *slot = s;
            }
            near += 1;
        }
    }
    near
}
#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    fn track() -> Track {
        let plate = Plane {
            a: 0.0,
            b: 0.0,
            c: 100.0,
        };
        Track {
            setup: BandSetup {
                shift: plate,
                num: 48,
                px_per_mm: 2.0,
            },
            band: Band::default(),
            plate_disparity: plate,
            plate: PlatePlane {
                normal: [0.0, 0.0, -1.0],
                offset: -200.0,
            },
            joint: Joint::Bead,
            surveying: false,
        }
    }

    #[test]
    fn the_bead_side_is_where_the_samples_beside_the_pool_stand_on_the_bead() {
        let pool = Pool {
            rows: (100, 140),
            centre_rows: (100, 140),
            width_px: 20,
            column: 320.0,
            travel: Travel::BeadAbove,
        };
        // Plate everywhere; 2 mm of bead (4 px) on rows 141-160 at the pool's column.
        let sample = |u: f32, v: f32| {
            let bead = (141.0..=160.0).contains(&v) && (u - 320.0).abs() < 8.0;
            [u, v, if bead { 104.0 } else { 100.0 }]
        };
        let mut samples = std::vec::Vec::new();
        for v in (80..180).step_by(4) {
            for u in (200..440).step_by(4) {
                samples.push(sample(u as f32, v as f32));
            }
        }
        assert_eq!(
            bead_side(&samples, &track(), &pool),
            Some(Travel::BeadBelow)
        );
        // The same bead before the pool.
        let flipped: std::vec::Vec<_> =
            samples.iter().map(|&[u, v, d]| [u, 240.0 - v, d]).collect();
        assert_eq!(
            bead_side(&flipped, &track(), &pool),
            Some(Travel::BeadAbove)
        );
        // A bead off the pool's column, or none, decides nothing.
        let aside: std::vec::Vec<_> = samples.iter().map(|&[u, v, d]| [u + 60.0, v, d]).collect();
        assert_eq!(bead_side(&aside, &track(), &pool), None);
    }
}
