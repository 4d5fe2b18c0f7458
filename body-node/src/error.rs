//! Errors of the body node: each names the body and the config field at fault.

use std::path::PathBuf;

/// A body that cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum BodyError {
    /// The body's config is out of range; the message starts with the key.
    #[error("body `{body}`: {message}")]
    Config { body: String, message: String },
    /// The body is not resolved by the particle spacing.
    #[error("body `{body}`: {field}: {message}")]
    Resolution {
        body: String,
        field: &'static str,
        message: String,
    },
    /// A free swimmer cannot take the step it was asked for.
    #[error("body `{body}`: {message}")]
    Motion { body: String, message: String },
    /// A reference-data file selected by `field` could not be used.
    #[error("body `{body}`: {field}: {source}")]
    Data {
        body: String,
        field: &'static str,
        source: DataError,
    },
    /// A change of gait the body cannot take (it does not undulate, or the
    /// change is out of range).
    #[error("body `{body}`: {message}")]
    Gait { body: String, message: String },
}

/// A reference-data file (`naca4_thickness.csv`, `undulating_swimmer_kinematics.csv`)
/// that is missing or does not hold what the body needs.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Content { path: PathBuf, message: String },
    #[error("{path}:{line}: {message}")]
    Format {
        path: PathBuf,
        line: usize,
        message: String,
    },
}
