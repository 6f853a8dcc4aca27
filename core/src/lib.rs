//! # weldstereo-core
//!
//! The `no_std`, heap-free core of weldstereo: a streaming rectifier that turns raw sensor rows
//! into rectified rows through a coarse remap table, and a streaming census stereo matcher that
//! takes rectified rows one pair at a time, in sensor order, and gives disparity rows after a
//! fixed latency. The same code runs on a microcontroller, a smart-camera SoC and a Linux host.
//!
//! ## Architecture
//! One module per pipeline stage; data flows one way:
//!
//! | module | stage | memory it holds |
//! |---|---|---|
//! | [`rectify`] | raw rows to rectified rows through a coarse remap table | ring of raw rows per camera |
//! | [`census`] | census transform, Hamming cost (rows by pixel for SGM, by disparity for the box) | `census.height` padded pixel rows per image; for the box, byte planes in pixel order |
//! | [`aggregate`] | local box sum or SGM (4 causal paths, and by default the path from the right) | box: ring of cost rows; SGM: previous row of path costs (and the row's right-path costs) |
//! | [`disparity`] | winner, uniqueness, subpixel, left-right check, 3x3 median | a few rows |
//! | [`geometry`] | disparity to mm through `Q`; robust plane and line fits | none |
//! | [`lockon`] | plate plane from a coarse, shifted wide search; [`lockon::survey`]: the joint (bead or lap) from a wide band's rows | a small coarse matcher, samples; the survey's caller-provided samples |
//! | [`profile`] | pool and freeze line per row; the section behind the freeze line ([`profile::section`]: freeze point, cut, slab points from the rows that show it, kept row by row in a [`profile::section::RowStore`]); cross-section resampling; bead-on-plate measures ([`profile::measure`]) and lap-fillet measures ([`profile::measure_fillet`]: legs, throat, convexity) | counters; the caller's store rows, points and bins |
//! | [`quality`] | a weld spec (tolerance bands, ISO 5817 B/C/D, AWS D1.1 undercut) and the verdict on one profile | the findings (fixed capacity) |
//! | [`wire`] | the profile and verdict messages; UART (COBS + CRC-32) and CAN (ISO-TP, classic and FD) framing | the caller's buffers; a receiver's frame buffer |
//! | [`sensor`] | [`sensor::image`]: what a board reads at boot (geometry, both remap tables, matcher, weld and spec settings) as one versioned, checksummed binary, parsed in place | none: a view of the caller's bytes (tables copied into the caller's buffer, or used in place) |
//! | [`selftest`] | a built-in frame and bead section, and checksums of the matcher's rows and the measures: firmware and host must agree | the caller's storage |
//! | [`pipeline`] | joins the stages; SGM hands each pixel to selection, the box a row by disparity | one cost row; for the box, one row of box sums |
//!
//! The rectifier ([`rectify::StereoRectifier`]) hands each rectified row pair, with its
//! validity, to a sink; feeding it to
//! [`StereoMatcher::push_row_masked`](pipeline::StereoMatcher::push_row_masked) makes pixels
//! without a raw source invalid rather than black texture. A matcher that looks only at a window
//! of rows can have the rectifier skip the right view elsewhere
//! ([`StereoRectifier::set_right_rows`](rectify::StereoRectifier::set_right_rows)).
//!
//! All memory is one caller-provided `&mut [u64]` whose exact size
//! [`StereoConfig::working_memory_words`](pipeline::StereoConfig::working_memory_words) gives
//! before construction; it grows with width x disparities, never with the image height.
//! Configuration errors are typed ([`ConfigError`]) and returned at construction; no pixel
//! content can make the core panic. Arithmetic is integer only, so every target produces the
//! same bits.
//!
//! Disparities are `u16` in 1/16 px with [`disparity::INVALID`] (`0xFFFF`) for "no estimate".
//!
//! ## Features
//! - `log` (default): log through the `log` crate; `defmt`: through defmt; neither: no logging.
//! - `std`: `std::error::Error` for the error types.
#![no_std]
#![deny(missing_docs)]
#![deny(unsafe_code)]

mod fmt;
pub mod storage;

pub mod aggregate;
pub mod census;
pub mod disparity;
pub mod error;
pub mod geometry;
mod lanes;
pub mod lockon;
pub mod pipeline;
pub mod profile;
pub mod quality;
pub mod rectify;
pub mod selftest;
pub mod sensor;
pub mod wire;

pub use error::{ConfigError, RowError};

/// Disparities per fixed-size block in the hot loops: whole blocks compile to full vector
/// operations with no remainder loop; other lengths take an exact scalar path.
pub(crate) const LANES: usize = 16;

/// Whether the hot loops take their 16-lane block forms (the SGM paths four at a time, the
/// byte-plane Hamming costs). On targets with vector units that is how they vectorise; without
/// (Cortex-M, RISC-V MCUs) the blocks' working set spills to the stack and the byte planes pay
/// three software popcounts where the scalar path pays one. Both forms are exact: the output
/// is the same bits (firmware-sim checks it on QEMU). Without them the Cortex-M4 runs the
/// self-test in 9.3 % fewer instructions (README, "Boards").
pub(crate) const BLOCKS: bool = cfg!(any(
    target_arch = "x86_64",
    target_arch = "x86",
    target_arch = "aarch64",
    target_arch = "wasm32"
));
pub use pipeline::{StereoConfig, StereoMatcher};
