//! The weld sensor: what a board runs, and [`image`], what it reads at boot.

pub mod image;
