//! Where the reference data (`shared/data`: Ghia's tables, the NACA
//! coefficients, the swimmer kinematics) is found by every node.

use std::path::PathBuf;

/// Environment variable that overrides the reference-data directory.
pub const DATA_DIR_ENV: &str = "TISPH_DATA_DIR";

/// The reference-data directory compiled in: `shared/data` beside the repository.
pub const DEFAULT_DATA_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data");

/// The reference-data directory does not exist.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "reference data directory {dir} ({origin}) does not exist; set {DATA_DIR_ENV} \
     to the directory holding the ghia1982_*.csv tables (default: {DEFAULT_DATA_DIR})"
)]
pub struct DataDirError {
    pub dir: String,
    pub origin: String,
}

/// The reference-data directory: `$TISPH_DATA_DIR` if set, else `shared/data` beside the repository.
pub fn data_dir() -> Result<PathBuf, DataDirError> {
    resolve_data_dir(std::env::var_os(DATA_DIR_ENV))
}

/// The data directory given the value of `TISPH_DATA_DIR`; errors name both places to look.
fn resolve_data_dir(from_env: Option<std::ffi::OsString>) -> Result<PathBuf, DataDirError> {
    let (dir, origin) = match from_env {
        Some(dir) if !dir.is_empty() => (PathBuf::from(dir), format!("from {DATA_DIR_ENV}")),
        _ => (
            PathBuf::from(DEFAULT_DATA_DIR),
            "the compiled-in default".to_string(),
        ),
    };
    if !dir.is_dir() {
        return Err(DataDirError {
            dir: dir.display().to_string(),
            origin,
        });
    }
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_data_dir_names_the_variable_and_the_default() {
        let message = resolve_data_dir(Some("/nonexistent/tisph-data".into()))
            .unwrap_err()
            .to_string();
        assert!(message.contains("/nonexistent/tisph-data"), "{message}");
        assert!(
            message.contains(DATA_DIR_ENV) && message.contains(DEFAULT_DATA_DIR),
            "{message}"
        );
        assert_eq!(
            resolve_data_dir(None).unwrap(),
            PathBuf::from(DEFAULT_DATA_DIR)
        );
    }
}
