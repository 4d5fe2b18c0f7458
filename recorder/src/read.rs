//! Reading a log in file order, as far as it is readable.
//!
//! A log whose writer died before `finish()` has every chunk written before
//! the death but no summary, and may end inside a record. [`read_log`] (and
//! [`crate::recover`], which rewrites what it reads) walks the records from the
//! start, opens each chunk, and stops at the first damaged or cut record,
//! saying where: a reader of such a file gets every readable message and the
//! place it stopped, never an error for the whole file.

use crate::schemas::{ChannelKind, point_cloud_frame};
use mcap::read::{ChannelAccumulator, ChunkReader, parse_record};
use mcap::records::{Metadata, Record};
use protocol::wire::{Header, PROTOCOL_VERSION, ParticleFrame};
use std::borrow::Cow;
use std::path::{Path, PathBuf};

/// Where a log stops being readable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset of the first record not read whole.
    pub offset: u64,
    /// What is wrong there.
    pub reason: String,
}

/// A file that is no log at all.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not an MCAP file (no magic bytes at its start)")]
    NotMcap { path: PathBuf },
}

/// One message of a log, as [`read_log`] hands it on.
#[derive(Debug, Clone, Copy)]
pub struct LogMessage<'a> {
    /// The channel's topic (the bus key, e.g. `tisph/<run>/frame`).
    pub topic: &'a str,
    /// The channel's schema name (`foxglove.PointCloud`, `tisph.BodyStates`, …; empty without one).
    pub schema: &'a str,
    /// The message's step (MCAP sequence).
    pub sequence: u32,
    /// When it was recorded, nanoseconds since the Unix epoch.
    pub log_time: u64,
    /// Its simulated time in nanoseconds.
    pub publish_time: u64,
    /// The payload as recorded.
    pub data: &'a [u8],
    /// The run id of the log's `tisph` metadata (empty before it, or in a log without it).
    pub run_id: &'a str,
}

impl LogMessage<'_> {
    /// The particle frame of a frame message (`None` for other messages); its
    /// header has the step and simulated time of the message (to the nanosecond).
    pub fn particle_frame(&self) -> Option<Result<ParticleFrame, String>> {
        (self.schema == ChannelKind::Frame.schema_name()).then(|| {
            let header = Header {
                version: PROTOCOL_VERSION,
                run_id: self.run_id.to_string(),
                step: u64::from(self.sequence),
                time: self.publish_time as f64 * 1e-9,
            };
            point_cloud_frame(self.data, header)
        })
    }

    /// True for a message of body states (its payload is their CBOR bus
    /// payload, for [`protocol::wire::decode`]).
    pub fn is_body_states(&self) -> bool {
        self.schema == ChannelKind::BodyStates.schema_name()
    }
}

/// What [`read_log`] read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReadReport {
    /// Messages handed on.
    pub messages: u64,
    /// Size of the file.
    pub input_bytes: u64,
    /// `None` when the file was complete.
    pub damage: Option<Damage>,
}

/// Calls `on_message` for every message of the MCAP file at `path` in file
/// order, up to the first damaged or cut record.
pub fn read_log(
    path: &Path,
    mut on_message: impl FnMut(&LogMessage<'_>),
) -> Result<ReadReport, LogError> {
    let bytes = read_mcap_bytes(path)?;
    let mut messages = 0;
    let mut run_id = String::new();
    let damage = walk(&bytes, |entry| {
        match entry {
            Entry::Metadata(m) if m.name == "tisph" => {
                run_id = m.metadata.get("run_id").cloned().unwrap_or_default();
            }
            Entry::Message(m) => {
                messages += 1;
                on_message(&LogMessage {
                    topic: &m.channel.topic,
                    schema: m.channel.schema.as_ref().map_or("", |s| s.name.as_str()),
                    sequence: m.sequence,
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                    data: &m.data,
                    run_id: &run_id,
                });
            }
            Entry::Metadata(_) | Entry::Attachment(_) => {}
        }
        Ok::<(), std::convert::Infallible>(())
    })
    .unwrap_or_else(|never| match never {});
    Ok(ReadReport {
        messages,
        input_bytes: bytes.len() as u64,
        damage,
    })
}

/// The bytes of the file at `path`, which must start with the MCAP magic.
pub(crate) fn read_mcap_bytes(path: &Path) -> Result<Vec<u8>, LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(LogError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    Ok(bytes)
}

/// A record of a log that [`walk`] hands on.
pub(crate) enum Entry<'a> {
    /// A message with its channel.
    Message(mcap::Message<'a>),
    Metadata(Metadata),
    Attachment(mcap::Attachment<'a>),
}

/// Bytes of a record's opcode and length.
const RECORD_PREFIX: usize = 1 + 8;

/// Walks the top-level records of `bytes` after the magic, opening chunks, and
/// hands every message, metadata and attachment to `visit` (schemas and
/// channels it keeps itself, indexes it skips); returns where the damage
/// begins, if anywhere. An error of `visit` stops the walk.
pub(crate) fn walk<E>(
    bytes: &[u8],
    mut visit: impl FnMut(Entry<'_>) -> Result<(), E>,
) -> Result<Option<Damage>, E> {
    let mut channels = ChannelAccumulator::default();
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
        match take(&mut channels, opcode, body, &mut visit) {
            Ok(Step::Next) => offset += RECORD_PREFIX + length as usize,
            Ok(Step::DataEnd) => return Ok(None),
            Err(Failure::Damaged(reason)) => {
                return damage(format!("record 0x{opcode:02x}: {reason}"));
            }
            Err(Failure::Visit(e)) => return Err(e),
        }
    }
}

enum Step {
    Next,
    DataEnd,
}

enum Failure<E> {
    /// The input is unreadable here.
    Damaged(String),
    /// The visitor failed.
    Visit(E),
}

fn damaged<E>(e: mcap::McapError) -> Failure<E> {
    Failure::Damaged(e.to_string())
}

/// One top-level record.
fn take<E>(
    channels: &mut ChannelAccumulator<'static>,
    opcode: u8,
    body: &[u8],
    visit: &mut impl FnMut(Entry<'_>) -> Result<(), E>,
) -> Result<Step, Failure<E>> {
    match parse_record(opcode, body).map_err(damaged)? {
        Record::Chunk { header, data } => {
            // Messages before a damaged record inside the chunk are kept.
            for record in ChunkReader::new(header, &data).map_err(damaged)? {
                hand_on(channels, record.map_err(damaged)?, visit)?;
            }
            Ok(Step::Next)
        }
        Record::DataEnd(_) | Record::Footer(_) => Ok(Step::DataEnd),
        record => {
            hand_on(channels, record, visit)?;
            Ok(Step::Next)
        }
    }
}

/// Keeps a schema or channel, hands a message, metadata or attachment to `visit`; skips indexes.
fn hand_on<E>(
    channels: &mut ChannelAccumulator<'static>,
    record: Record<'_>,
    visit: &mut impl FnMut(Entry<'_>) -> Result<(), E>,
) -> Result<(), Failure<E>> {
    let entry = match record {
        Record::Schema { header, data } => {
            return channels
                .add_schema(header, Cow::Owned(data.into_owned()))
                .map_err(damaged);
        }
        Record::Channel(channel) => return channels.add_channel(channel).map_err(damaged),
        Record::Message { header, data } => {
            let channel = channels.get(header.channel_id).ok_or_else(|| {
                Failure::Damaged(format!(
                    "message {} on channel {} that was never defined",
                    header.sequence, header.channel_id
                ))
            })?;
            Entry::Message(mcap::Message {
                channel,
                sequence: header.sequence,
                log_time: header.log_time,
                publish_time: header.publish_time,
                data,
            })
        }
        Record::Metadata(metadata) => Entry::Metadata(metadata),
        Record::Attachment { header, data, .. } => Entry::Attachment(mcap::Attachment {
            log_time: header.log_time,
            create_time: header.create_time,
            name: header.name,
            media_type: header.media_type,
            data,
        }),
        _ => return Ok(()),
    };
    visit(entry).map_err(Failure::Visit)
}
