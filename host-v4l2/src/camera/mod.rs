//! Live cameras: V4L2 devices (two synchronised sensors, or one side-by-side stereo device).
//! The device layer needs the `v4l2` feature (the `v4l` crate, whose bindgen needs
//! libclang-dev); the rest builds everywhere.
//!
//! The device layer ([`device`]) is thin; format conversion and side-by-side splitting
//! ([`format`]), format negotiation ([`negotiate`]), controls ([`controls`]), pairing by
//! timestamp ([`pair`]) and reconnection ([`live`]) are plain code, tested without devices.

pub mod controls;
#[cfg(feature = "v4l2")]
pub mod device;
pub mod format;
pub mod live;
pub mod negotiate;
pub mod pair;
