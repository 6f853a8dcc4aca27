//! What shapes a [`WeldSensor`](super::WeldSensor), and the memory it needs.

use crate::aggregate::Aggregation;
use crate::error::ConfigError;
use crate::lockon::LockOnConfig;
use crate::pipeline::StereoConfig;
use crate::profile::levels::Level;
use crate::profile::section::{Pinhole, SectionConfig, SectionPoint};
use crate::quality::{SpecError, SpecSource};
use crate::rectify::{RectifyConfig, RemapTable, TableShape};

use super::band::Band;

/// Grey level from which a rectified pixel counts as glare and is not matched.
pub const GLARE: u8 = 250;
/// Working distances lock-on must find the plate within, mm.
pub const WORKING_RANGE_MM: (f32, f32) = (80.0, 400.0);
/// Frames each measure's median is taken over by default: 1 mm of weld at 30 fps and 6 mm/s,
/// the default slab's thickness.
pub const SMOOTH_FRAMES: usize = 5;
/// Rows of disparity samples a survey or whole frame keeps by default: every 8th row of a
/// 480-row frame.
pub const SAMPLE_ROWS: usize = 60;
/// Most bins of a resampled section: 819 mm at the default 0.1 mm.
pub const SECTION_BINS: usize = 8192;
/// Raw rows of slack per camera in the rectifier's rings over what the base tables need: a
/// folded right table reads the base table's rows at shifted columns.
pub const RING_SLACK_ROWS: usize = 8;
/// Most lock-on windows matched side by side in one frame.
pub const MAX_PARALLEL_LOCKS: usize = 8;

/// The band matcher as the weld needs it, over `width` columns and `num` disparities: four
/// causal SGM paths, validity masks, glare from [`GLARE`], the left edge's partial ranges and
/// occlusions left unmatched.
///
/// ```
/// let m = weldstereo_core::sensor::band_matcher(640, 48);
/// assert!(m.validity && m.full_range && !m.fill_occlusions);
/// ```
pub fn band_matcher(width: usize, num: u16) -> StereoConfig {
    let mut matcher = StereoConfig::new(width, num);
    // Four causal paths here: the path from the right takes the bias off a face slanted
    // across the row (0.19 -> 0.05 px against the true disparity of a fillet's face), but the
    // profiles came out worse (fillet upper leg within tolerance 92 % against 100 % on the
    // tuning seeds), and it costs a sweep per row.
    if let Aggregation::Sgm { from_right, .. } = &mut matcher.aggregation {
        *from_right = false;
    }
    matcher.validity = true;
    matcher.glare = Some(GLARE);
    // Near the left edge only the band's first disparities fit in the image, while the
    // plate lies deeper in the band: matched there, those pixels are guesses.
    matcher.full_range = true;
    // Profiles are measured from matched points only: an occluded pixel stays invalid rather
    // than take the background's disparity.
    matcher.fill_occlusions = false;
    matcher
}

/// Everything that shapes the weld sensor; fixed at construction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorConfig {
    /// Raw sensor `(width, height)`, px.
    pub raw_size: (usize, usize),
    /// The rectified image and its remap grid (both tables share it).
    pub shape: TableShape,
    /// The rectification's `Q`, row-major.
    pub q: [[f64; 4]; 4],
    /// The rectified left camera.
    pub camera: Pinhole,
    /// The band matcher's settings; its width and disparities are the sensor's to set.
    pub matcher: StereoConfig,
    /// Heights band matching searches around the plate.
    pub band: Band,
    /// The section's settings (its `floor_mm` and `top_mm` follow the band).
    pub section: SectionConfig,
    /// Frames each reported measure is the median of (1 = each frame's own), centred on the
    /// frame: a frame's report waits for [`latency_frames`](Self::latency_frames) frames.
    pub smooth_frames: usize,
    /// Working distances lock-on searches, mm (near, far).
    pub working_range_mm: (f32, f32),
    /// Match only a window of rows after a measured frame.
    pub tracking: bool,
    /// Most disparities the band matcher holds: its memory grows with them.
    pub max_disparities: u16,
    /// Most raw rows either rectifier ring may hold.
    pub max_ring_rows: usize,
    /// Disparity rows the section's store keeps: a window's rows, a whole frame's rows around
    /// the pool the frame before it saw, or, when no frame saw one, two rings of half as many.
    pub store_rows: usize,
    /// Most columns a tracking frame matches and keeps, around the bead: the band matcher's and
    /// the store's width (the survey frame matches every column but keeps no rows).
    pub band_columns: usize,
    /// Section points a frame can measure from (their memory is the samples' of a tracking
    /// frame, at least).
    pub points: usize,
    /// Rows of disparity samples a whole frame keeps for the joint survey and the plate's
    /// refit (every [`SAMPLE_STEP`](crate::lockon::survey::SAMPLE_STEP)th column); the same
    /// memory then holds the section's points.
    pub sample_rows: usize,
    /// The weld spec each profile is judged against.
    pub spec: Option<SpecSource>,
    /// Travel speed, mm/s: places each profile along the weld from its timestamp.
    pub travel_mm_s: Option<f64>,
    /// The pool's grey level: fixed, or each frame's from the histogram of the frames before
    /// ([`Levels`](crate::profile::levels::Levels); `section.pool_level` until one has).
    pub pool_level: Level,
    /// The glare level, likewise ([`GLARE`] until a frame gives one): lock-on and the matcher
    /// ignore pixels at or above it.
    pub glare_level: Level,
    /// Frames come with their positions along the weld ([`Stamp::position_mm`](super::Stamp)).
    pub positions: bool,
}

impl SensorConfig {
    /// Defaults for a rig: the [`band_matcher`], the default band and section, a 5-frame
    /// median, tracking on.
    pub fn new(
        raw_size: (usize, usize),
        shape: TableShape,
        q: [[f64; 4]; 4],
        camera: Pinhole,
    ) -> Self {
        let matcher = band_matcher(shape.width, 16);
        Self {
            raw_size,
            shape,
            q,
            camera,
            matcher,
            band: Band::default(),
            section: SectionConfig::default(),
            smooth_frames: SMOOTH_FRAMES,
            working_range_mm: WORKING_RANGE_MM,
            tracking: true,
            max_disparities: 80,
            max_ring_rows: 128,
            store_rows: 208,
            band_columns: 352,
            points: 4000,
            sample_rows: SAMPLE_ROWS,
            spec: None,
            travel_mm_s: None,
            positions: false,
            pool_level: Level::Auto,
            glare_level: Level::Auto,
        }
    }

    /// The band matcher for `num` disparities over `width` columns, glare from `glare` when
    /// the matcher ignores glare at all.
    pub(crate) fn band_matcher(&self, width: usize, num: u16, glare: u8) -> StereoConfig {
        StereoConfig {
            width,
            min_disparity: 0,
            num_disparities: num,
            glare: self.matcher.glare.map(|_| glare),
            ..self.matcher
        }
    }

    /// Lock-on's search for this rig, glare from `glare`.
    pub(crate) fn lock_on(&self, glare: u8) -> LockOnConfig {
        LockOnConfig {
            glare,
            ..LockOnConfig::new(self.shape.width)
        }
    }

    pub(crate) fn rectify(&self) -> RectifyConfig {
        RectifyConfig {
            raw_width: self.raw_size.0,
            raw_height: self.raw_size.1,
            max_ring_rows: self.max_ring_rows,
        }
    }

    /// Section points a frame can measure from: the tracking frames' samples' memory, reused
    /// once the plate is refitted (at least [`points`](Self::points)).
    pub const fn section_points(&self) -> usize {
        self.samples_bytes(self.tracking_columns()) / core::mem::size_of::<SectionPoint>()
    }

    /// Columns a tracking frame matches: [`band_columns`](Self::band_columns), at most the
    /// width.
    pub const fn tracking_columns(&self) -> usize {
        if self.band_columns < self.shape.width {
            self.band_columns
        } else {
            self.shape.width
        }
    }

    /// Bytes of the samples over `columns` columns, at least those of `points` section points.
    const fn samples_bytes(&self, columns: usize) -> usize {
        let samples = 12 * columns.div_ceil(crate::lockon::survey::SAMPLE_STEP) * self.sample_rows;
        let points = self.points * core::mem::size_of::<SectionPoint>();
        if samples > points {
            samples
        } else {
            points
        }
    }

    /// Bins of the resampled section: the image's width on a plate at the far end of the
    /// working range, at the section's spacing.
    fn section_bins(&self) -> usize {
        let fx = f64::from(self.camera.f);
        let span_mm = self.shape.width as f64 * f64::from(self.working_range_mm.1) / fx;
        let bins = libm::ceil(span_mm / f64::from(self.section.spacing_mm));
        if bins.is_finite() && bins > 0.0 {
            (bins as usize).saturating_add(1).min(SECTION_BINS)
        } else {
            SECTION_BINS
        }
    }

    /// Frames after a frame that its median takes, so frames its report waits for:
    /// `smooth_frames / 2` (2 by default, 67 ms at 30 fps; 0 for a window of one frame).
    ///
    pub const fn latency_frames(&self) -> usize {
        self.smooth_frames / 2
    }

    /// Check the settings and size the arena for these base tables.
    pub fn memory(
        &self,
        left: &RemapTable<'_>,
        right: &RemapTable<'_>,
    ) -> Result<Memory, SensorError> {
        let w = self.shape.width;
        if left.shape() != self.shape || right.shape() != self.shape {
            return Err(ConfigError::TableMismatch.into());
        }
        let columns = self.tracking_columns();
        if self.store_rows == 0
            || self.max_disparities < 16
            || self.sample_rows == 0
            || self.points == 0
            || columns <= usize::from(self.max_disparities)
        {
            return Err(SensorError::Memory);
        }
        crate::profile::smooth::Smoother::new(self.smooth_frames)?;
        if let Some(spec) = &self.spec {
            crate::quality::Rules::<1>::new(spec, crate::quality::Joint::Butt, false)?;
        }
        let reproject = crate::geometry::Reprojection::new(self.q)?;
        let survey = self.band_matcher(w, self.max_disparities, GLARE);
        survey.validate()?;
        let band = self.band_matcher(columns, self.max_disparities, GLARE);
        band.validate()?;
        let rect = self.rectify().working_memory_words(left, right)?
            + 2 * (RING_SLACK_ROWS * self.raw_size.0).div_ceil(8);
        let lock_cfg = self.lock_on(GLARE);
        let lock = lock_cfg.working_memory_words()?;
        let windows = super::band::lock_windows(&reproject, &lock_cfg, self.working_range_mm)
            .len()
            .clamp(1, MAX_PARALLEL_LOCKS);
        let words = |bytes: usize| bytes.div_ceil(8) * 8;
        let bins = self.section_bins();
        Ok(Memory {
            rectifier: rect * 8,
            folded_table: words(2 * self.shape.entries()),
            matcher: band.working_memory_words()? * 8,
            lock_on: lock * 8,
            lock_windows: windows,
            store: words(2 * self.store_rows * columns),
            waiting: words((band.latency_rows() + 2) * w),
            samples: words(self.samples_bytes(columns)),
            survey_matcher: survey.working_memory_words()? * 8,
            survey_samples: words(self.samples_bytes(w)),
            bins: words(4 * bins) + words(2 * bins),
            out_row: words(2 * w),
            section_bins: bins,
        })
    }
}

/// The sensor's memory, bytes per stage: one arena. A frame either locks on or matches a band,
/// so lock-on's windows and the band's stages (the store, the waiting rows, the matcher, the
/// samples) share one region ([`shared`](Self::shared)); the section's points reuse the
/// samples' memory once the plate is refitted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Memory {
    /// The rectifier's rings and output rows.
    pub rectifier: usize,
    /// The right remap table with the plate folded in.
    pub folded_table: usize,
    /// The band matcher at its most disparities over a tracking frame's columns.
    pub matcher: usize,
    /// One lock-on window's coarse matcher and samples.
    pub lock_on: usize,
    /// Lock-on windows the working range takes (at most [`MAX_PARALLEL_LOCKS`]): the shared
    /// region holds them side by side, so that lock-on takes one frame.
    pub lock_windows: usize,
    /// The section's store of disparity rows.
    pub store: usize,
    /// Left rows waiting for their disparity rows on whole frames.
    pub waiting: usize,
    /// A tracking frame's disparity samples (the plate's refit), then the section's points.
    pub samples: usize,
    /// The survey frame's band matcher, over every column.
    pub survey_matcher: usize,
    /// The survey frame's samples, over every column.
    pub survey_samples: usize,
    /// The resampled section's bins.
    pub bins: usize,
    /// One matcher output row.
    pub out_row: usize,
    /// Bins of the resampled section.
    pub section_bins: usize,
}

impl Memory {
    /// A tracking frame's stages together: the store, the waiting rows, the matcher and the
    /// samples.
    ///
    /// ```
    /// use weldstereo_core::sensor::Memory;
    /// let m = Memory { store: 8, waiting: 8, matcher: 16, samples: 24, lock_on: 40, ..Memory::default() };
    /// assert_eq!((m.band(), m.shared()), (56, 56));
    /// ```
    pub fn band(&self) -> usize {
        self.store + self.waiting + self.matcher + self.samples
    }

    /// The survey frame's stages together: its matcher and its samples (it keeps no rows).
    ///
    /// ```
    /// use weldstereo_core::sensor::Memory;
    /// let m = Memory { waiting: 8, survey_matcher: 32, survey_samples: 48, ..Memory::default() };
    /// assert_eq!((m.survey(), m.shared()), (80, 80));
    /// ```
    pub fn survey(&self) -> usize {
        self.survey_matcher + self.survey_samples
    }

    /// The region lock-on, the survey and tracking frames share, bytes.
    pub fn shared(&self) -> usize {
        let locks = self.lock_on * self.lock_windows.max(1);
        self.band().max(self.survey()).max(locks)
    }

    /// Lock-on windows one frame runs side by side in the shared region: at least
    /// [`lock_windows`](Self::lock_windows).
    ///
    /// ```
    /// use weldstereo_core::sensor::Memory;
    /// let m = Memory { matcher: 100, lock_on: 40, lock_windows: 2, ..Memory::default() };
    /// assert_eq!((m.shared(), m.parallel_locks()), (100, 2));
    /// let m = Memory { lock_windows: 4, ..m };
    /// assert_eq!((m.shared(), m.parallel_locks()), (160, 4));
    /// ```
    pub fn parallel_locks(&self) -> usize {
        (self.shared() / self.lock_on.max(1)).min(MAX_PARALLEL_LOCKS)
    }

    /// The arena [`WeldSensor::new`](super::WeldSensor::new) takes, in `u64` words.
    pub fn arena_words(&self) -> usize {
        (self.rectifier + self.folded_table + self.shared() + self.bins + self.out_row) / 8
    }

    /// All the sensor's memory, bytes.
    pub fn total(&self) -> usize {
        self.arena_words() * 8
    }
}

/// Why a sensor cannot be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SensorError {
    /// A stage's configuration (or the tables, or the arena's size).
    Config(ConfigError),
    /// The weld spec.
    Spec(SpecError),
    /// A memory setting is zero or too small (`store_rows`, `sample_rows`, `points`,
    /// `max_disparities`, or `band_columns` not above `max_disparities`).
    Memory,
}

impl From<ConfigError> for SensorError {
    fn from(e: ConfigError) -> Self {
        Self::Config(e)
    }
}

impl From<SpecError> for SensorError {
    fn from(e: SpecError) -> Self {
        Self::Spec(e)
    }
}

impl core::fmt::Display for SensorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "{e}"),
            Self::Spec(e) => write!(f, "spec: {e}"),
            Self::Memory => write!(
                f,
                "store_rows, sample_rows and points must be at least 1, max_disparities at least 16, and band_columns above max_disparities"
            ),
        }
    }
}

#[cfg(feature = "std")]
extern crate std;
#[cfg(feature = "std")]
impl std::error::Error for SensorError {}
