//! Reading a log record by record, as far as it is readable, and the repair
//! of a log whose writer died before `finish()`.
//!
//! Such a file has every chunk written before the death but no summary, and
//! the Python `mcap` reader's default `make_reader(f).iter_messages()` then
//! yields no message at all. [`walk`] reads the records in file order up to
//! the first damaged or cut record; [`recover`] writes what it read (messages
//! with their schemas and channels, the file's metadata and attachments) into
//! a complete file, and [`crate::read_log`] keeps it in memory.

use crate::writer::write_options;
use mcap::read::{ChannelAccumulator, ChunkReader, parse_record};
use mcap::records::{MessageHeader, Metadata, Record};
use mcap::{Attachment, Channel};
use std::borrow::Cow;
use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Where a log stops being readable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset of the first record not read whole.
    pub offset: u64,
    /// What is wrong there.
    pub reason: String,
}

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
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not an MCAP file (no magic bytes at its start)")]
    NotMcap { path: PathBuf },
    #[error("the recovered file must not overwrite its input {path}")]
    SamePath { path: PathBuf },
    #[error(
        "{path}: no message is readable, damage from byte {offset}: {reason}; nothing was written"
    )]
    NothingReadable {
        path: PathBuf,
        offset: u64,
        reason: String,
    },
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

impl RecoverError {
    /// True when the input or the arguments are at fault (a missing file,
    /// not MCAP, nothing readable, the output on the input), not the writing.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            Self::Read { .. }
                | Self::NotMcap { .. }
                | Self::SamePath { .. }
                | Self::NothingReadable { .. }
        )
    }
}

/// Bytes of a record's opcode and length.
const RECORD_PREFIX: usize = 1 + 8;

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
    let bytes = read_mcap(input)?;
    let file = File::create(output).map_err(|source| RecoverError::Create {
        path: output.to_path_buf(),
        source,
    })?;
    let write_error = |source| RecoverError::Write {
        path: output.to_path_buf(),
        source,
    };
    let mut copier = Copier {
        output: output.to_path_buf(),
        writer: write_options(mcap::WriteOptions::DEFAULT_CHUNK_SIZE)
            .create(BufWriter::new(file))
            .map_err(write_error)?,
        messages: 0,
    };
    let damage = walk(&bytes, &mut copier)?;
    let messages = copier.messages;
    copier.writer.finish().map_err(write_error)?;
    if let (0, Some(d)) = (messages, &damage) {
        // An empty "recovered" log would only hide that nothing was saved.
        drop(copier);
        let _ = std::fs::remove_file(output);
        return Err(RecoverError::NothingReadable {
            path: input.to_path_buf(),
            offset: d.offset,
            reason: d.reason.clone(),
        });
    }
    Ok(RecoveryReport {
        messages,
        input_bytes: bytes.len() as u64,
        damage,
    })
}

/// The bytes of the MCAP file at `path`; an error if it cannot be read or is not MCAP.
pub(crate) fn read_mcap(path: &Path) -> Result<Vec<u8>, RecoverError> {
    let bytes = std::fs::read(path).map_err(|source| RecoverError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecoverError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    Ok(bytes)
}

/// What [`walk`] hands on, in file order.
pub(crate) trait RecordSink {
    /// A message on `channel` (its schema included).
    fn message(
        &mut self,
        channel: &std::sync::Arc<Channel<'static>>,
        header: &MessageHeader,
        data: &[u8],
    ) -> Result<(), RecoverError>;
    /// A metadata record.
    fn metadata(&mut self, metadata: &Metadata) -> Result<(), RecoverError>;
    /// An attachment.
    fn attachment(&mut self, attachment: &Attachment<'_>) -> Result<(), RecoverError>;
}

/// Walks the top-level records of `bytes` after the magic, handing every
/// message, metadata and attachment to `sink`; returns where the damage
/// begins, if anywhere.
pub(crate) fn walk(
    bytes: &[u8],
    sink: &mut dyn RecordSink,
) -> Result<Option<Damage>, RecoverError> {
    let mut walker = Walker {
        sink,
        channels: ChannelAccumulator::default(),
    };
    let mut offset = mcap::MAGIC.len();
    loop {
        let damage = |reason: String| {
            Ok(Some(Damage {
                offset: offset as u64,
                reason,
            }))
        };
        let rest = &bytes[offset..];
        if rest.is_empty() {
            return damage(
                "the file ends before its data-end record: the writer stopped before finish()"
                    .to_string(),
            );
        }
        if rest.len() < RECORD_PREFIX {
            return damage(format!(
                "a record header is cut off after {} bytes",
                rest.len()
            ));
        }
        let opcode = rest[0];
        let length = u64::from_le_bytes(rest[1..RECORD_PREFIX].try_into().expect("8 bytes"));
        let available = (rest.len() - RECORD_PREFIX) as u64;
        if length > available {
            return damage(format!(
                "record 0x{opcode:02x} of {length} bytes is cut off after {available}"
            ));
        }
        let body = &rest[RECORD_PREFIX..RECORD_PREFIX + length as usize];
        match walker.take(opcode, body) {
            Ok(Step::Next) => offset += RECORD_PREFIX + length as usize,
            // After the data: the summary section and the footer, then the magic.
            Ok(Step::DataEnd) if !bytes.ends_with(mcap::MAGIC) => {
                return Ok(Some(Damage {
                    offset: (offset + RECORD_PREFIX + length as usize) as u64,
                    reason: "the data section is whole (every message is kept), the summary \
                             or the footer after it is cut off"
                        .to_string(),
                }));
            }
            Ok(Step::DataEnd) => return Ok(None),
            Err(Failure::Damaged(reason)) => {
                return damage(format!("record 0x{opcode:02x}: {reason}"));
            }
            Err(Failure::Output(e)) => return Err(e),
        }
    }
}

enum Step {
    Next,
    DataEnd,
}

enum Failure {
    /// The input is unreadable here.
    Damaged(String),
    /// The output could not be written.
    Output(RecoverError),
}

struct Walker<'s> {
    sink: &'s mut dyn RecordSink,
    channels: ChannelAccumulator<'static>,
}

impl Walker<'_> {
    fn take(&mut self, opcode: u8, body: &[u8]) -> Result<Step, Failure> {
        let damaged = |e: mcap::McapError| Failure::Damaged(e.to_string());
        match parse_record(opcode, body).map_err(damaged)? {
            Record::Chunk { header, data } => {
                // Messages before a damaged record inside the chunk are kept.
                for record in ChunkReader::new(header, &data).map_err(damaged)? {
                    self.take_one(record.map_err(damaged)?)?;
                }
                Ok(Step::Next)
            }
            Record::DataEnd(_) | Record::Footer(_) => Ok(Step::DataEnd),
            record => {
                self.take_one(record)?;
                Ok(Step::Next)
            }
        }
    }

    /// Hands on a message, metadata or attachment record, keeps schemas and
    /// channels, skips indexes.
    fn take_one(&mut self, record: Record<'_>) -> Result<(), Failure> {
        let damaged = |e: mcap::McapError| Failure::Damaged(e.to_string());
        match record {
            Record::Schema { header, data } => self
                .channels
                .add_schema(header, Cow::Owned(data.into_owned()))
                .map_err(damaged),
            Record::Channel(channel) => self.channels.add_channel(channel).map_err(damaged),
            Record::Message { header, data } => {
                let channel = self.channels.get(header.channel_id).ok_or_else(|| {
                    Failure::Damaged(format!(
                        "message {} on channel {} that was never defined",
                        header.sequence, header.channel_id
                    ))
                })?;
                self.sink
                    .message(&channel, &header, &data)
                    .map_err(Failure::Output)
            }
            Record::Metadata(metadata) => self.sink.metadata(&metadata).map_err(Failure::Output),
            Record::Attachment { header, data, .. } => self
                .sink
                .attachment(&Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })
                .map_err(Failure::Output),
            _ => Ok(()),
        }
    }
}

/// The sink of [`recover`]: a complete file.
struct Copier {
    output: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    messages: u64,
}

impl Copier {
    fn write_error(&self, source: mcap::McapError) -> RecoverError {
        RecoverError::Write {
            path: self.output.clone(),
            source,
        }
    }
}

impl RecordSink for Copier {
    fn message(
        &mut self,
        channel: &std::sync::Arc<Channel<'static>>,
        header: &MessageHeader,
        data: &[u8],
    ) -> Result<(), RecoverError> {
        self.writer
            .write(&mcap::Message {
                channel: channel.clone(),
                sequence: header.sequence,
                log_time: header.log_time,
                publish_time: header.publish_time,
                data: Cow::Borrowed(data),
            })
            .map_err(|e| self.write_error(e))?;
        self.messages += 1;
        Ok(())
    }

    fn metadata(&mut self, metadata: &Metadata) -> Result<(), RecoverError> {
        self.writer
            .write_metadata(metadata)
            .map_err(|e| self.write_error(e))
    }

    fn attachment(&mut self, attachment: &Attachment<'_>) -> Result<(), RecoverError> {
        self.writer
            .attach(attachment)
            .map_err(|e| self.write_error(e))
    }
}
