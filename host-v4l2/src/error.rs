//! The host's error: one line naming the file or field and what is wrong.

use std::fmt;

/// A one-line, user-facing error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Error(pub String);

impl Error {
    /// An error about `path`.
    pub fn file(path: &std::path::Path, what: impl fmt::Display) -> Self {
        Error(format!("{}: {what}", path.display()))
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Error {}

impl From<weldstereo_core::ConfigError> for Error {
    fn from(e: weldstereo_core::ConfigError) -> Self {
        Error(format!("configuration: {e}"))
    }
}
