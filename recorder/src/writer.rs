//! `McapRecorder`: the MCAP log of one run.

use crate::schemas::{ChannelKind, point_cloud_json, time_ns};
use base64::Engine;
use mcap::records::{MessageHeader, Metadata};
use protocol::wire::{
    self, BodyCommand, BodyStates, DecodeError, Diagnostics, Forces, Header, Message, NodeName,
    PROTOCOL_VERSION, ParticleFrame, RunId, RunInfo, StepRequest, keys,
};
use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Name of the log in a run's output directory.
pub const FILE_NAME: &str = "run.mcap";

/// Topic of the channel that keeps payloads the recorder rejected.
pub const INVALID_TOPIC: &str = "invalid";

/// How the log is chunked.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderOptions {
    /// Uncompressed bytes after which a chunk is compressed and written.
    pub chunk_size: u64,
    /// Longest wall time a recorded message waits in memory before its chunk
    /// is written: what a killed recorder can lose at most.
    pub flush_interval: Duration,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            chunk_size: mcap::WriteOptions::DEFAULT_CHUNK_SIZE,
            flush_interval: Duration::from_secs(1),
        }
    }
}

/// The options of every MCAP file written here: zstd chunks, compressed on the
/// calling thread (the solver has the cores), each chunk buffered in memory and
/// written whole, so a killed writer leaves complete chunks and at most one cut
/// record at the end.
pub(crate) fn write_options(chunk_size: u64) -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .chunk_size(Some(chunk_size))
        .disable_seeking(true)
}

/// Messages and payload bytes recorded on one channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChannelCount {
    pub messages: u64,
    pub bytes: u64,
}

/// What a finished log holds.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingSummary {
    /// The MCAP file.
    pub path: PathBuf,
    /// Per topic.
    pub channels: BTreeMap<String, ChannelCount>,
    /// Size of the file on disk.
    pub file_bytes: u64,
}

impl RecordingSummary {
    /// Messages on every channel.
    pub fn messages(&self) -> u64 {
        self.channels.values().map(|c| c.messages).sum()
    }

    /// Payloads recorded as invalid.
    pub fn invalid(&self) -> u64 {
        self.channels.get(INVALID_TOPIC).map_or(0, |c| c.messages)
    }
}

impl fmt::Display for RecordingSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {} messages, {} bytes;",
            self.path.display(),
            self.messages(),
            self.file_bytes
        )?;
        for (topic, count) in &self.channels {
            write!(f, " {topic} {} ({} B)", count.messages, count.bytes)?;
        }
        Ok(())
    }
}

/// The log could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    #[error("cannot create {path}: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("cannot close {path}: {source}")]
    Close {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is already finished")]
    Finished { path: PathBuf },
    #[error("message of run `{found}` given to the recorder of run `{expected}`")]
    WrongRun { expected: String, found: String },
    #[cfg(feature = "bus")]
    #[error("bus: {0}")]
    Bus(String),
}

/// A payload from the bus, decoded.
#[derive(Debug, Clone, PartialEq)]
pub enum Received {
    StepRequest(StepRequest),
    BodyStates(NodeName, BodyStates),
    RunInfo(RunInfo),
    Frame(ParticleFrame),
    Forces(Forces),
    Diagnostics(Diagnostics),
    /// A controller's command to body node `node`.
    Command(NodeName, BodyCommand),
}

impl Received {
    /// The message's header.
    pub fn header(&self) -> &Header {
        match self {
            Received::StepRequest(m) => m.header(),
            Received::BodyStates(_, m) => m.header(),
            Received::RunInfo(m) => m.header(),
            Received::Frame(m) => m.header(),
            Received::Forces(m) => m.header(),
            Received::Diagnostics(m) => m.header(),
            Received::Command(_, m) => m.header(),
        }
    }
}

/// What [`McapRecorder::record_raw`] made of a payload.
#[derive(Debug, Clone, PartialEq)]
pub enum Recorded {
    /// Decoded and recorded on the channel of its key.
    Message(Received),
    /// Rejected, and recorded as received on the [`INVALID_TOPIC`] channel.
    Invalid { key: String, error: String },
}

pub use protocol::bus::now_ns;

/// Writes the MCAP log of one run: one channel per key expression, each with
/// its schema (see [`crate::schemas`](self) for the encodings), zstd chunks
/// written at least every [`RecorderOptions::flush_interval`]. The file is
/// finished by [`finish`](Self::finish), or on drop.
pub struct McapRecorder {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    path: PathBuf,
    run: RunId,
    flush_interval: Duration,
    last_flush: Instant,
    schemas: HashMap<ChannelKind, u16>,
    channels: HashMap<String, u16>,
    counts: BTreeMap<String, ChannelCount>,
}

impl McapRecorder {
    /// Creates (or truncates) the log at `path` for `run`.
    pub fn create(
        path: &Path,
        run: &RunId,
        options: &RecorderOptions,
    ) -> Result<Self, RecorderError> {
        let file = File::create(path).map_err(|source| RecorderError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        let mcap_error = |source| RecorderError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let mut writer = write_options(options.chunk_size)
            .create(BufWriter::new(file))
            .map_err(mcap_error)?;
        writer
            .write_metadata(&Metadata {
                name: crate::read::METADATA_NAME.to_string(),
                metadata: BTreeMap::from([
                    ("run_id".to_string(), run.to_string()),
                    ("protocol_version".to_string(), PROTOCOL_VERSION.to_string()),
                    (
                        "recorder".to_string(),
                        env!("CARGO_PKG_VERSION").to_string(),
                    ),
                ]),
            })
            .map_err(mcap_error)?;
        Ok(Self {
            writer: Some(writer),
            path: path.to_path_buf(),
            run: run.clone(),
            flush_interval: options.flush_interval,
            last_flush: Instant::now(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            counts: BTreeMap::new(),
        })
    }

    /// Records a step request as its CBOR bus payload; returns the payload's size in bytes.
    pub fn record_step_request(
        &mut self,
        m: &StepRequest,
        log_time: u64,
    ) -> Result<usize, RecorderError> {
        self.check_run(m.header())?;
        let topic = keys::step_request(&self.run);
        let payload = wire::encode(m);
        self.write(
            ChannelKind::StepRequest,
            &topic,
            m.header(),
            &payload,
            log_time,
        )?;
        Ok(payload.len())
    }

    /// Records the body states published by body node `node` as their CBOR
    /// bus payload; returns the payload's size in bytes.
    pub fn record_body_states(
        &mut self,
        node: &NodeName,
        m: &BodyStates,
        log_time: u64,
    ) -> Result<usize, RecorderError> {
        self.check_run(m.header())?;
        let topic = keys::body_states(&self.run, node);
        let payload = wire::encode(m);
        self.write(
            ChannelKind::BodyStates,
            &topic,
            m.header(),
            &payload,
            log_time,
        )?;
        Ok(payload.len())
    }

    /// Records the run info as its CBOR bus payload.
    pub fn record_run_info(&mut self, m: &RunInfo, log_time: u64) -> Result<(), RecorderError> {
        self.check_run(m.header())?;
        let topic = keys::run_info(&self.run);
        let payload = wire::encode(m);
        self.write(ChannelKind::RunInfo, &topic, m.header(), &payload, log_time)
    }

    /// Records a particle frame as a `foxglove.PointCloud`.
    pub fn record_frame(&mut self, m: &ParticleFrame, log_time: u64) -> Result<(), RecorderError> {
        self.check_run(m.header())?;
        let topic = keys::frame(&self.run);
        self.write(
            ChannelKind::Frame,
            &topic,
            m.header(),
            &point_cloud_json(m),
            log_time,
        )
    }

    /// Records the forces on the bodies as JSON.
    pub fn record_forces(&mut self, m: &Forces, log_time: u64) -> Result<(), RecorderError> {
        self.check_run(m.header())?;
        let topic = keys::forces(&self.run);
        self.write(
            ChannelKind::Forces,
            &topic,
            m.header(),
            &to_json(m),
            log_time,
        )
    }

    /// Records the diagnostics of a step as JSON.
    pub fn record_diagnostics(
        &mut self,
        m: &Diagnostics,
        log_time: u64,
    ) -> Result<(), RecorderError> {
        self.check_run(m.header())?;
        let topic = keys::diagnostics(&self.run);
        self.write(
            ChannelKind::Diagnostics,
            &topic,
            m.header(),
            &to_json(m),
            log_time,
        )
    }

    /// Records that node `node`'s liveliness token appeared or disappeared.
    pub fn record_liveliness(
        &mut self,
        node: &NodeName,
        alive: bool,
        log_time: u64,
    ) -> Result<(), RecorderError> {
        let topic = keys::liveliness(&self.run, node);
        let data = to_json(&serde_json::json!({"node": node.as_str(), "alive": alive}));
        let channel_id = self.channel(ChannelKind::Liveliness, &topic)?;
        self.write_message(channel_id, &topic, 0, log_time, &data, log_time)
    }

    /// Records a payload received on `key`: decoded by the type its key names and
    /// recorded like the typed methods do (the CBOR channels keep the payload as
    /// received); rejected payloads (undefined key, malformed, another type,
    /// version or run) go to the [`INVALID_TOPIC`] channel with the reason.
    pub fn record_raw(
        &mut self,
        key: &str,
        payload: &[u8],
        log_time: u64,
    ) -> Result<Recorded, RecorderError> {
        match self.accept(key, payload) {
            Ok(received) => {
                match &received {
                    Received::StepRequest(m) => {
                        self.write(ChannelKind::StepRequest, key, m.header(), payload, log_time)?
                    }
                    Received::BodyStates(_, m) => {
                        self.write(ChannelKind::BodyStates, key, m.header(), payload, log_time)?
                    }
                    Received::RunInfo(m) => {
                        self.write(ChannelKind::RunInfo, key, m.header(), payload, log_time)?
                    }
                    Received::Frame(m) => self.record_frame(m, log_time)?,
                    Received::Forces(m) => self.record_forces(m, log_time)?,
                    Received::Diagnostics(m) => self.record_diagnostics(m, log_time)?,
                    Received::Command(_, m) => {
                        self.write(ChannelKind::Command, key, m.header(), &to_json(m), log_time)?
                    }
                }
                Ok(Recorded::Message(received))
            }
            Err(error) => {
                let data = to_json(&serde_json::json!({
                    "key": key,
                    "error": error,
                    "payload": base64::engine::general_purpose::STANDARD.encode(payload),
                }));
                let channel_id = self.channel(ChannelKind::Invalid, INVALID_TOPIC)?;
                self.write_message(channel_id, INVALID_TOPIC, 0, log_time, &data, log_time)?;
                Ok(Recorded::Invalid {
                    key: key.to_string(),
                    error,
                })
            }
        }
    }

    /// Decodes a payload by the type its key names, in this recorder's run.
    fn accept(&self, key: &str, payload: &[u8]) -> Result<Received, String> {
        let topic = keys::Topic::parse(&self.run, key)
            .ok_or_else(|| format!("`{key}` is not a key of run `{}`", self.run))?;
        let text = |e: DecodeError| e.to_string();
        let received = match topic {
            keys::Topic::StepRequest => Received::StepRequest(wire::decode(payload).map_err(text)?),
            keys::Topic::BodyStates(node) => {
                Received::BodyStates(node, wire::decode(payload).map_err(text)?)
            }
            keys::Topic::RunInfo => Received::RunInfo(wire::decode(payload).map_err(text)?),
            keys::Topic::Frame => Received::Frame(wire::decode(payload).map_err(text)?),
            keys::Topic::Forces => Received::Forces(wire::decode(payload).map_err(text)?),
            keys::Topic::Diagnostics => Received::Diagnostics(wire::decode(payload).map_err(text)?),
            keys::Topic::Control(node) => {
                Received::Command(node, wire::decode(payload).map_err(text)?)
            }
        };
        self.check_run(received.header())
            .map_err(|e| e.to_string())?;
        Ok(received)
    }

    /// Writes the current chunk to the file now.
    pub fn flush(&mut self) -> Result<(), RecorderError> {
        let path = self.path.clone();
        self.writer_mut()?
            .flush()
            .map_err(|source| RecorderError::Mcap { path, source })?;
        self.last_flush = Instant::now();
        Ok(())
    }

    /// Writes the current chunk if it has waited [`RecorderOptions::flush_interval`].
    pub fn flush_if_due(&mut self) -> Result<(), RecorderError> {
        if self.last_flush.elapsed() >= self.flush_interval {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes the summary and closes the file, synced to disk.
    pub fn finish(mut self) -> Result<RecordingSummary, RecorderError> {
        let file_bytes = self.close()?;
        Ok(RecordingSummary {
            path: self.path.clone(),
            channels: std::mem::take(&mut self.counts),
            file_bytes,
        })
    }

    fn close(&mut self) -> Result<u64, RecorderError> {
        let mut writer = self.writer.take().ok_or_else(|| RecorderError::Finished {
            path: self.path.clone(),
        })?;
        writer.finish().map_err(|source| RecorderError::Mcap {
            path: self.path.clone(),
            source,
        })?;
        let close_error = |source| RecorderError::Close {
            path: self.path.clone(),
            source,
        };
        let mut buffered = writer.into_inner();
        buffered.flush().map_err(close_error)?;
        let file = buffered
            .into_inner()
            .map_err(|e| close_error(e.into_error()))?;
        file.sync_all().map_err(close_error)?;
        Ok(file.metadata().map_err(close_error)?.len())
    }

    fn check_run(&self, header: &Header) -> Result<(), RecorderError> {
        if header.run_id == self.run.as_str() {
            Ok(())
        } else {
            Err(RecorderError::WrongRun {
                expected: self.run.to_string(),
                found: header.run_id.clone(),
            })
        }
    }

    fn writer_mut(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>, RecorderError> {
        self.writer.as_mut().ok_or_else(|| RecorderError::Finished {
            path: self.path.clone(),
        })
    }

    /// The channel of `topic`, added with its schema on first use.
    fn channel(&mut self, kind: ChannelKind, topic: &str) -> Result<u16, RecorderError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let path = self.path.clone();
        let mcap_error = |source| RecorderError::Mcap {
            path: path.clone(),
            source,
        };
        let known_schema = self.schemas.get(&kind).copied();
        let writer = self.writer_mut()?;
        let schema_id = match known_schema {
            Some(id) => id,
            None => {
                let schema = serde_json::to_vec(&kind.schema()).expect("a JSON value serialises");
                writer
                    .add_schema(kind.schema_name(), "jsonschema", &schema)
                    .map_err(&mcap_error)?
            }
        };
        let id = writer
            .add_channel(schema_id, topic, kind.message_encoding(), &BTreeMap::new())
            .map_err(&mcap_error)?;
        self.schemas.insert(kind, schema_id);
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Writes a message with the step as MCAP sequence and the simulated time as publish time.
    fn write(
        &mut self,
        kind: ChannelKind,
        topic: &str,
        header: &Header,
        data: &[u8],
        log_time: u64,
    ) -> Result<(), RecorderError> {
        let channel_id = self.channel(kind, topic)?;
        let sequence = u32::try_from(header.step).unwrap_or(u32::MAX);
        self.write_message(
            channel_id,
            topic,
            sequence,
            time_ns(header.time),
            data,
            log_time,
        )
    }

    fn write_message(
        &mut self,
        channel_id: u16,
        topic: &str,
        sequence: u32,
        publish_time: u64,
        data: &[u8],
        log_time: u64,
    ) -> Result<(), RecorderError> {
        let path = self.path.clone();
        self.writer_mut()?
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
                    sequence,
                    log_time,
                    publish_time,
                },
                data,
            )
            .map_err(|source| RecorderError::Mcap { path, source })?;
        let count = self.counts.entry(topic.to_string()).or_default();
        count.messages += 1;
        count.bytes += data.len() as u64;
        self.flush_if_due()
    }
}

impl Drop for McapRecorder {
    fn drop(&mut self) {
        if self.writer.is_some()
            && let Err(e) = self.close()
        {
            eprintln!("recorder: {e}");
        }
    }
}

fn to_json<T: serde::Serialize>(value: &T) -> Vec<u8> {
    serde_json::to_vec(value).expect("wire messages serialise to JSON (non-finite numbers as null)")
}
