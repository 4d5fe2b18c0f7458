//! A log read back into memory: what `tisph replay` and `tisph render` start from.
//!
//! [`read_log`] keeps every message up to the first damaged or cut record (a
//! recorder killed mid-run still gives everything it wrote), in file order,
//! which is the order the recorder received them in, and says where the damage
//! begins. [`LogMessage::wire_payload`] turns a recorded message back into the
//! CBOR payload it had on the bus.

use crate::recover::{Damage, RecordSink, RecoverError, read_mcap, walk};
use crate::schemas::{ChannelKind, point_cloud_frame};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Channel};
use protocol::wire::{self, BodyCommand, Diagnostics, Forces, ParticleFrame, RunId, RunInfo, keys};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Name of the metadata record the recorder writes first.
pub const METADATA_NAME: &str = "tisph";

/// One recorded message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogMessage {
    pub topic: String,
    /// Name of the channel's schema (`tisph.StepRequest`, `foxglove.PointCloud`, …).
    pub schema: String,
    /// The channel's message encoding (`cbor`, `json`).
    pub encoding: String,
    /// The step (MCAP sequence).
    pub sequence: u32,
    /// Wall time of recording, ns since the Unix epoch.
    pub log_time: u64,
    /// Simulated time, ns.
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// Why a recorded message has no bus payload.
#[derive(Debug, thiserror::Error)]
pub enum PayloadError {
    #[error("message {sequence} on {topic}: {reason}")]
    Unreadable {
        topic: String,
        sequence: u32,
        reason: String,
    },
}

impl LogMessage {
    /// The particle frame of a frame message in run `run` (`None` for other
    /// messages): every particle bit for bit, the time to the nanosecond.
    pub fn particle_frame(&self, run: &RunId) -> Option<Result<ParticleFrame, String>> {
        (self.schema == ChannelKind::Frame.schema_name())
            .then(|| point_cloud_frame(&self.data, run, self.sequence))
    }

    /// True for a message of body states (its data is their CBOR bus payload).
    pub fn is_body_states(&self) -> bool {
        self.schema == ChannelKind::BodyStates.schema_name()
    }

    /// The bus payload this message was recorded from, with its header's run
    /// id replaced by `run` when given, and its topic in `run`'s keys; `None`
    /// for what is not a message of the protocol (liveliness, invalid payloads).
    ///
    /// The CBOR channels hold the bus payload itself, so it comes back bit for
    /// bit; frames come back from their point-cloud data bit for bit; forces,
    /// diagnostics and controller commands are JSON, in which a non-finite number was written as
    /// null, and come back with NaN there.
    pub fn wire_payload(
        &self,
        log_run: &RunId,
        run: &RunId,
    ) -> Result<Option<(String, Vec<u8>)>, PayloadError> {
        let Some(topic) = keys::Topic::parse(log_run, &self.topic) else {
            return Ok(None);
        };
        let unreadable = |reason: String| PayloadError::Unreadable {
            topic: self.topic.clone(),
            sequence: self.sequence,
            reason,
        };
        let text = |e: wire::DecodeError| unreadable(e.to_string());
        let same_run = log_run == run;
        let payload = match &topic {
            // Recorded as sent (CBOR): the same bytes under the same run id.
            keys::Topic::StepRequest | keys::Topic::BodyStates(_) | keys::Topic::RunInfo
                if same_run =>
            {
                self.data.clone()
            }
            keys::Topic::StepRequest => renamed(
                wire::decode::<wire::StepRequest>(&self.data).map_err(text)?,
                run,
            ),
            keys::Topic::BodyStates(_) => renamed(
                wire::decode::<wire::BodyStates>(&self.data).map_err(text)?,
                run,
            ),
            keys::Topic::RunInfo => {
                renamed(wire::decode::<RunInfo>(&self.data).map_err(text)?, run)
            }
            keys::Topic::Frame => renamed(
                point_cloud_frame(&self.data, log_run, self.sequence)
                    .map_err(|e| unreadable(e.to_string()))?,
                run,
            ),
            keys::Topic::Forces => {
                renamed(from_json::<Forces>(&self.data).map_err(unreadable)?, run)
            }
            keys::Topic::Diagnostics => renamed(
                from_json::<Diagnostics>(&self.data).map_err(unreadable)?,
                run,
            ),
            keys::Topic::Control(_) => renamed(
                from_json::<BodyCommand>(&self.data).map_err(unreadable)?,
                run,
            ),
        };
        Ok(Some((topic.key(run), payload)))
    }
}

/// `message` under run id `run`, encoded for the bus.
fn renamed<M: wire::Message>(mut message: M, run: &RunId) -> Vec<u8> {
    message.header_mut().run_id = run.to_string();
    wire::encode(&message)
}

/// A JSON-recorded message, with null (a non-finite number) read as NaN.
fn from_json<T: serde::de::DeserializeOwned>(data: &[u8]) -> Result<T, String> {
    fn cbor(value: serde_json::Value) -> ciborium::Value {
        use serde_json::Value as J;
        match value {
            J::Null => ciborium::Value::Float(f64::NAN),
            J::Bool(b) => ciborium::Value::Bool(b),
            J::Number(n) => match (n.as_u64(), n.as_i64(), n.as_f64()) {
                (Some(u), _, _) => ciborium::Value::Integer(u.into()),
                (None, Some(i), _) => ciborium::Value::Integer(i.into()),
                (None, None, Some(f)) => ciborium::Value::Float(f),
                (None, None, None) => ciborium::Value::Float(f64::NAN),
            },
            J::String(s) => ciborium::Value::Text(s),
            J::Array(a) => ciborium::Value::Array(a.into_iter().map(cbor).collect()),
            J::Object(o) => ciborium::Value::Map(
                o.into_iter()
                    .map(|(k, v)| (ciborium::Value::Text(k), cbor(v)))
                    .collect(),
            ),
        }
    }
    let value: serde_json::Value = serde_json::from_slice(data).map_err(|e| e.to_string())?;
    cbor(value).deserialized().map_err(|e| e.to_string())
}

/// Everything readable of a log.
#[derive(Debug, Clone)]
pub struct RecordedLog {
    pub path: PathBuf,
    /// The entries of the recorder's `tisph` metadata record (run_id,
    /// protocol_version, recorder); empty when the log has none.
    pub metadata: BTreeMap<String, String>,
    /// Every readable message, in file order.
    pub messages: Vec<LogMessage>,
    /// Where the file stops being readable; `None` for a complete log.
    pub damage: Option<Damage>,
    /// Size of the file.
    pub bytes: u64,
}

impl RecordedLog {
    /// The run id the recorder wrote in the metadata.
    pub fn run_id(&self) -> Result<RunId, String> {
        let id = self.metadata.get("run_id").ok_or_else(|| {
            format!(
                "{} has no run_id in its `{METADATA_NAME}` metadata: not a tisph log",
                self.path.display()
            )
        })?;
        RunId::new(id).map_err(|e| format!("{}: run_id: {e}", self.path.display()))
    }

    /// An error unless the log was written by this protocol version.
    pub fn check_version(&self) -> Result<(), String> {
        let this = wire::PROTOCOL_VERSION.to_string();
        match self.metadata.get("protocol_version") {
            Some(v) if *v == this => Ok(()),
            Some(v) => Err(format!(
                "{} was recorded with protocol version {v}; this build speaks version {this}",
                self.path.display()
            )),
            None => Err(format!(
                "{} has no protocol_version in its `{METADATA_NAME}` metadata: not a tisph log",
                self.path.display()
            )),
        }
    }
}

/// Reads every readable message of the MCAP file at `path`.
pub fn read_log(path: &Path) -> Result<RecordedLog, RecoverError> {
    let bytes = read_mcap(path)?;
    let mut sink = Collect::default();
    let damage = walk(&bytes, &mut sink)?;
    Ok(RecordedLog {
        path: path.to_path_buf(),
        metadata: sink.metadata,
        messages: sink.messages,
        damage,
        bytes: bytes.len() as u64,
    })
}

#[derive(Default)]
struct Collect {
    metadata: BTreeMap<String, String>,
    messages: Vec<LogMessage>,
}

impl RecordSink for Collect {
    fn message(
        &mut self,
        channel: &Arc<Channel<'static>>,
        header: &MessageHeader,
        data: &[u8],
    ) -> Result<(), RecoverError> {
        self.messages.push(LogMessage {
            topic: channel.topic.clone(),
            schema: channel
                .schema
                .as_ref()
                .map_or_else(String::new, |s| s.name.clone()),
            encoding: channel.message_encoding.clone(),
            sequence: header.sequence,
            log_time: header.log_time,
            publish_time: header.publish_time,
            data: data.to_vec(),
        });
        Ok(())
    }

    fn metadata(&mut self, metadata: &Metadata) -> Result<(), RecoverError> {
        if metadata.name == METADATA_NAME {
            self.metadata.extend(metadata.metadata.clone());
        }
        Ok(())
    }

    fn attachment(&mut self, _: &Attachment<'_>) -> Result<(), RecoverError> {
        Ok(())
    }
}
