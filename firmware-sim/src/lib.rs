//! weldstereo-sim: can a board run a weldstereo configuration at a frame rate, with what
//! latency, headroom and RAM? A cost model from the core's deterministic operation counts
//! ([`weldstereo_core::pipeline::StereoConfig::row_ops`]) and per-board instructions per
//! operation measured by running the core as firmware under QEMU (`firmware/`); golden vectors
//! for HDL test benches; and the host side of the firmware self-test.

pub mod board;
pub mod counts;
pub mod firmware;
pub mod model;
pub mod vectors;
