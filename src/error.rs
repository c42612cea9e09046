//! Errors the engine reports to users. Each names the file (and line or field) it concerns and
//! says what to do; paths come last in messages.

use std::path::PathBuf;

/// Result with the engine's error.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong with user data or the engine's inputs.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("cannot read {}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },

    #[error("cannot write {}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },

    /// A file whose content is malformed; `location` is "line L" / "line L, column C" / "field F".
    #[error("{location}: {message} (in {})", path.display())]
    Parse { path: PathBuf, location: String, message: String },

    /// A value that parsed but makes no sense (NaN, non-invertible K, duplicates…).
    #[error("invalid {field}: {message} (in {})", path.display())]
    Invalid { path: PathBuf, field: String, message: String },

    #[error("project {} was written by a newer aviary (schema version {found}, this build reads up to {supported}); upgrade aviary to open it — it was not modified", path.display())]
    NewerSchema { path: PathBuf, found: u32, supported: u32 },

    #[error("video: {message} ({})", path.display())]
    Video { path: PathBuf, message: String },

    #[error("calibration: {0}")]
    Calibration(String),

    #[error("geometry: {0}")]
    Geometry(String),

    #[error("{0}")]
    Usage(String),

    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

impl Error {
    pub fn parse(path: impl Into<PathBuf>, location: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Parse { path: path.into(), location: location.into(), message: message.into() }
    }

    pub fn invalid(path: impl Into<PathBuf>, field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid { path: path.into(), field: field.into(), message: message.into() }
    }

    pub fn video(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Video { path: path.into(), message: message.into() }
    }
}
