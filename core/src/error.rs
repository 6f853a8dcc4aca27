//! Error types of the core: small, `Copy`, with `Display`.

use core::fmt;

/// A configuration the matcher cannot run, found at construction before any row is processed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// The image width is zero.
    ZeroWidth,
    /// The image width exceeds [`MAX_WIDTH`](crate::pipeline::MAX_WIDTH).
    WidthTooLarge {
        /// Requested width in pixels.
        width: usize,
    },
    /// `num_disparities` is zero.
    ZeroDisparities,
    /// More disparities than the image is wide.
    TooManyDisparities {
        /// Requested number of disparities.
        num: u16,
        /// Image width in pixels.
        width: usize,
    },
    /// `min_disparity + num_disparities` does not fit the 1/16 px `u16` output below
    /// [`INVALID`](crate::disparity::INVALID).
    DisparityRange {
        /// Requested minimum disparity.
        min: u16,
        /// Requested number of disparities.
        num: u16,
    },
    /// A window (census or box) has an even or zero side.
    EvenWindow {
        /// Window width.
        width: u8,
        /// Window height.
        height: u8,
    },
    /// The census window has more comparisons than a 64-bit word holds.
    CensusTooLarge {
        /// Comparison bits the window would need.
        bits: u32,
    },
    /// The intensity term's shift must be at most 7.
    AbsDiffShift {
        /// Requested shift.
        shift: u8,
    },
    /// Census bits plus the intensity cap exceed the 8-bit matching cost.
    CostTooLarge {
        /// Largest cost the configuration would produce.
        max: u32,
    },
    /// A window is wider than the image.
    WindowWiderThanImage {
        /// Window width.
        window: u8,
        /// Image width in pixels.
        width: usize,
    },
    /// The local box sum can overflow the 16-bit aggregated cost.
    BoxTooLarge {
        /// Largest possible box sum.
        max_sum: u32,
    },
    /// SGM needs `0 < p1 < p2`.
    PenaltyOrder {
        /// Small penalty.
        p1: u16,
        /// Large penalty.
        p2: u16,
    },
    /// `p2` is so large that the sum of four path costs overflows 16 bits.
    PenaltyTooLarge {
        /// Large penalty.
        p2: u16,
        /// Largest allowed value for this census window.
        max: u16,
    },
    /// The uniqueness ratio is a percentage below 100.
    Uniqueness {
        /// Requested ratio in percent.
        percent: u8,
    },
    /// The caller's storage is smaller than
    /// [`StereoConfig::working_memory_words`](crate::pipeline::StereoConfig::working_memory_words).
    StorageTooSmall {
        /// Words (u64) needed.
        needed: usize,
        /// Words given.
        given: usize,
    },
    /// A measures smoothing window outside `1..=`[`SMOOTH_MAX`](crate::profile::smooth::SMOOTH_MAX).
    SmoothWindow {
        /// Requested window, frames.
        frames: usize,
        /// Largest window.
        max: usize,
    },
    /// An image (raw or rectified) is smaller than 2x2 pixels.
    ImageTooSmall {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
    /// The remap grid step is outside `2^MIN_STEP_LOG2 ..= 2^MAX_STEP_LOG2`
    /// (see [`rectify`](crate::rectify)).
    TableStep {
        /// Requested `log2` of the step.
        step_log2: u8,
    },
    /// The remap table slice does not have `2 * cols * rows` entries for its shape.
    TableLength {
        /// Entries the shape needs.
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// Image size and grid step together overflow the 32-bit fixed-point source coordinates.
    TableRange {
        /// Rectified width in pixels.
        width: usize,
        /// Rectified height in pixels.
        height: usize,
    },
    /// Left and right remap tables have different rectified sizes.
    TableMismatch,
    /// A plane folded into a remap table varies over the image by more than the nodes' +-512 px
    /// around its mean (a plate tilted steeply across the view).
    FoldRange {
        /// Grid column of the node out of reach.
        col: usize,
        /// Grid row of the node out of reach.
        row: usize,
    },
    /// A `Q` matrix with non-finite entries or without a baseline.
    Reprojection,
    /// The lock-on reduction factor must be 1 to 16.
    LockOnFactor {
        /// Requested factor.
        factor: usize,
    },
    /// The remap table needs more raw rows in the ring buffer than the configured maximum.
    RingTooDeep {
        /// Raw rows the table needs.
        needed: usize,
        /// Configured maximum.
        max: usize,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::ZeroWidth => write!(f, "image width is zero"),
            Self::WidthTooLarge { width } => write!(
                f,
                "image width {width} exceeds the maximum {}",
                crate::pipeline::MAX_WIDTH
            ),
            Self::ZeroDisparities => write!(f, "number of disparities is zero"),
            Self::TooManyDisparities { num, width } => {
                write!(f, "{num} disparities exceed the image width {width}")
            }
            Self::DisparityRange { min, num } => write!(
                f,
                "disparity range {min}..{} does not fit the 1/16 px u16 output (max 4095)",
                u32::from(min) + u32::from(num)
            ),
            Self::EvenWindow { width, height } => {
                write!(f, "window {width}x{height} must have odd, non-zero sides")
            }
            Self::CensusTooLarge { bits } => {
                write!(f, "census window needs {bits} bits, at most 64 fit")
            }
            Self::AbsDiffShift { shift } => {
                write!(f, "intensity term shift {shift} must be at most 7")
            }
            Self::CostTooLarge { max } => {
                write!(
                    f,
                    "matching cost can reach {max}, above the 8-bit range (255)"
                )
            }
            Self::WindowWiderThanImage { window, width } => {
                write!(f, "window width {window} exceeds the image width {width}")
            }
            Self::BoxTooLarge { max_sum } => {
                write!(
                    f,
                    "box sum can reach {max_sum}, above the 16-bit cost range"
                )
            }
            Self::PenaltyOrder { p1, p2 } => {
                write!(f, "SGM needs 0 < p1 < p2, got p1={p1} p2={p2}")
            }
            Self::PenaltyTooLarge { p2, max } => {
                write!(
                    f,
                    "p2={p2} overflows the 16-bit path sum; at most {max} for this census"
                )
            }
            Self::Uniqueness { percent } => {
                write!(f, "uniqueness ratio {percent}% must be below 100")
            }
            Self::ImageTooSmall { width, height } => {
                write!(f, "image {width}x{height} is smaller than 2x2")
            }
            Self::TableStep { step_log2 } => write!(
                f,
                "remap grid step 2^{step_log2} is outside 2^{}..=2^{}",
                crate::rectify::MIN_STEP_LOG2,
                crate::rectify::MAX_STEP_LOG2
            ),
            Self::TableLength { expected, got } => {
                write!(f, "remap table has {got} entries, its shape needs {expected}")
            }
            Self::TableRange { width, height } => write!(
                f,
                "rectified size {width}x{height} overflows the fixed-point coordinates at this grid step"
            ),
            Self::LockOnFactor { factor } => {
                write!(f, "lock-on reduction factor {factor} is outside 1..=16")
            }
            Self::Reprojection => {
                write!(f, "Q matrix has non-finite entries or no baseline")
            }
            Self::TableMismatch => write!(f, "left and right remap tables differ in size"),
            Self::FoldRange { col, row } => write!(
                f,
                "the plate's disparity at remap grid node ({col}, {row}) lies more than 512 px from its mean over the image"
            ),
            Self::RingTooDeep { needed, max } => write!(
                f,
                "remap table needs {needed} raw rows in the ring, the maximum is {max}"
            ),
            Self::StorageTooSmall { needed, given } => {
                write!(
                    f,
                    "storage has {given} words, the configuration needs {needed}"
                )
            }
            Self::SmoothWindow { frames, max } => {
                write!(f, "smoothing window of {frames} frames is outside 1..={max}")
            }
        }
    }
}

/// A row that does not fit the configured matcher; the row is not consumed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowError {
    /// An input or output slice has the wrong length.
    Length {
        /// Which slice: `"left"`, `"right"` or `"out"`.
        which: &'static str,
        /// Expected length (the configured width).
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A raw row beyond the configured frame height; call `finish` to start the next frame.
    FrameFull {
        /// Rows per frame.
        rows: usize,
    },
    /// A raw row the frame reads cannot be skipped.
    Needed {
        /// The raw row.
        row: usize,
    },
}

impl fmt::Display for RowError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Length {
                which,
                expected,
                got,
            } => write!(f, "{which} row has {got} pixels, expected {expected}"),
            Self::FrameFull { rows } => {
                write!(f, "frame already has all {rows} rows; finish it first")
            }
            Self::Needed { row } => {
                write!(
                    f,
                    "raw row {row} is read by the frame and cannot be skipped"
                )
            }
        }
    }
}

#[cfg(feature = "std")]
extern crate std;
#[cfg(feature = "std")]
impl std::error::Error for ConfigError {}
#[cfg(feature = "std")]
impl std::error::Error for RowError {}
