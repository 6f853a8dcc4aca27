//! # weldstereo-host
//!
//! The Linux host side of weldstereo: image and disparity file formats, evaluation against
//! ground truth, whole-frame driving of the streaming core, and the `weldstereo` CLI.
//!
//! Every fallible function returns [`Error`], a one-line message that names the file or field and
//! what is wrong; the CLI prints it and exits non-zero.

pub mod calib;
pub mod camera;
pub mod config;
pub mod error;
pub mod eval;
pub mod frame;
pub mod image_io;
pub mod link;
pub mod pfm;
pub mod pool;
pub mod queue;
pub mod rds;
pub mod rectify;
pub mod report;
pub mod rows_file;
pub mod sensor_image;
pub mod synth;
pub mod weld;

pub use error::Error;
