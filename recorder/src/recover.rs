//! Repair of a log whose writer died before `finish()`.
//!
//! Such a file has every chunk written before the death but no summary, and
//! the Python `mcap` reader's default `make_reader(f).iter_messages()` then
//! yields no message at all. [`recover`] reads the records in file order
//! ([`crate::read`]), keeps every message up to the first damaged or cut
//! record, and writes them (with their schemas, channels and the file's
//! metadata) into a complete file.

use crate::read::{Damage, Entry, LogError, read_mcap_bytes, walk};
use crate::writer::write_options;
use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// What [`recover`] kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoveryReport {
    /// Messages written to the recovered file.
    pub messages: u64,
    /// Size of the input file.
    pub input_bytes: u64,
    /// `None` when the input was complete.
    pub damage: Option<Damage>,
}

impl fmt::Display for RecoveryReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.damage {
            None => write!(f, "kept {} messages; the file was complete", self.messages),
            Some(d) => write!(
                f,
                "kept {} messages; damage from byte {} of {}: {}",
                self.messages, d.offset, self.input_bytes, d.reason
            ),
        }
    }
}

/// A log that could not be recovered at all.
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    #[error(transparent)]
    Log(#[from] LogError),
    #[error("the recovered file must not overwrite its input {path}")]
    SamePath { path: PathBuf },
    #[error("cannot create {path}: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: mcap::McapError,
    },
}

/// Rewrites the readable part of the MCAP file `input` into a complete file at `output`.
pub fn recover(input: &Path, output: &Path) -> Result<RecoveryReport, RecoverError> {
    if input
        .canonicalize()
        .ok()
        .is_some_and(|i| output.canonicalize().ok() == Some(i))
    {
        return Err(RecoverError::SamePath {
            path: input.to_path_buf(),
        });
    }
    let bytes = read_mcap_bytes(input)?;
    let file = File::create(output).map_err(|source| RecoverError::Create {
        path: output.to_path_buf(),
        source,
    })?;
    let write_error = |source| RecoverError::Write {
        path: output.to_path_buf(),
        source,
    };
    let mut writer = write_options(mcap::WriteOptions::DEFAULT_CHUNK_SIZE)
        .create(BufWriter::new(file))
        .map_err(write_error)?;
    let mut messages = 0;
    let damage = walk(&bytes, |entry| {
        match entry {
            Entry::Message(message) => {
                writer.write(&message)?;
                messages += 1;
            }
            Entry::Metadata(metadata) => writer.write_metadata(&metadata)?,
            Entry::Attachment(attachment) => writer.attach(&attachment)?,
        }
        Ok(())
    })
    .map_err(write_error)?;
    writer.finish().map_err(write_error)?;
    Ok(RecoveryReport {
        messages,
        input_bytes: bytes.len() as u64,
        damage,
    })
}
