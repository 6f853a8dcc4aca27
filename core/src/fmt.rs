//! Logging macros of the core.
//!
//! Every log statement of the crate goes through these macros, so a firmware build picks `log`,
//! `defmt`, or nothing (both features off compiles every statement out).
#![allow(unused_macros)]

#[cfg(feature = "defmt")]
macro_rules! debug { ($($t:tt)*) => { defmt::debug!($($t)*) }; }
#[cfg(all(feature = "log", not(feature = "defmt")))]
macro_rules! debug { ($($t:tt)*) => { log::debug!($($t)*) }; }
#[cfg(not(any(feature = "log", feature = "defmt")))]
macro_rules! debug { ($($t:tt)*) => {{ let _ = ($($t)*,); }}; }

#[cfg(feature = "defmt")]
macro_rules! trace { ($($t:tt)*) => { defmt::trace!($($t)*) }; }
#[cfg(all(feature = "log", not(feature = "defmt")))]
macro_rules! trace { ($($t:tt)*) => { log::trace!($($t)*) }; }
#[cfg(not(any(feature = "log", feature = "defmt")))]
macro_rules! trace { ($($t:tt)*) => {{ let _ = ($($t)*,); }}; }

pub(crate) use debug;
#[allow(unused_imports)]
pub(crate) use trace;
