//! The wire protocol between the nodes: message types, key expressions and the codec.
//!
//! Every payload on the bus is one CBOR (RFC 8949) map with two entries:
//!
//! ```text
//! { "kind": "step_request", "message": { "header": { "version": 1, "run_id": "r1",
//!   "step": 7, "time": 0.07 }, "dt": 0.01, "next_time": 0.08, "forces": [ ... ] } }
//! ```
//!
//! `kind` names the message type ([`Message::KIND`]); `message` holds the fields of
//! the struct of that name below, with the same field names. Floats are written in
//! the shortest CBOR float (half, single or double) that holds the value bit for
//! bit, so every `f64` (NaN payloads, −0.0 and subnormals included) decodes to
//! the same bits. `[f64; 2]` is a two-element array, `Vec<u8>` an array of
//! integers. A Python program decodes a payload with `cbor2.loads(payload)`.
//!
//! A decoder rejects a payload of the wrong kind, another protocol version or
//! a malformed body with a [`DecodeError`] that says which; it never panics.

use crate::bodies::UndulationChange;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt;

/// The protocol version this build speaks; carried in every [`Header`].
pub const PROTOCOL_VERSION: u32 = 1;

/// [`Diagnostics::status`] while the run goes on.
pub const STATUS_RUNNING: &str = "running";
/// [`Diagnostics::status`] of a run that reached its end time.
pub const STATUS_FINISHED: &str = "finished";

/// [`ParticleFrame::kind`] of a fluid particle.
pub const KIND_FLUID: u8 = 0;
/// [`ParticleFrame::kind`] of a wall or fixed-obstacle particle.
pub const KIND_WALL: u8 = 1;
/// [`ParticleFrame::kind`] of a body particle.
pub const KIND_BODY: u8 = 2;

/// Common to every message: who sent it for which run, at which step and time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// Protocol version of the sender; must equal [`PROTOCOL_VERSION`].
    pub version: u32,
    /// The run this message belongs to.
    pub run_id: String,
    /// Step index n of the fluid node's clock.
    pub step: u64,
    /// Simulated time of the message (see each message for which time).
    pub time: f64,
}

impl Header {
    /// A header of this protocol version.
    pub fn new(run: &RunId, step: u64, time: f64) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            run_id: run.as_str().to_string(),
            step,
            time,
        }
    }
}

/// Force and power of the fluid on one body (SI units of the scene).
///
/// The pressure and viscous parts were added to version 1 without changing
/// it: a message without them reads with NaN there ("not sent").
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyForce {
    /// Body name, as in the scene.
    pub body: String,
    /// Force on the body, x component: the pressure part plus the viscous part.
    pub fx: f64,
    /// Force on the body, y component.
    pub fy: f64,
    /// Torque about the centroid of the body's particles (counter-clockwise positive).
    pub torque: f64,
    /// Power the body spends on the fluid, P = −∮ (σ·n)·u_body ds.
    pub power: f64,
    /// The pressure part of `fx`, −∮ p n_x ds.
    #[serde(default = "not_sent")]
    pub fx_pressure: f64,
    /// The pressure part of `fy`.
    #[serde(default = "not_sent")]
    pub fy_pressure: f64,
    /// The viscous part of `fx`.
    #[serde(default = "not_sent")]
    pub fx_viscous: f64,
    /// The viscous part of `fy`.
    #[serde(default = "not_sent")]
    pub fy_viscous: f64,
}

/// The value of a field an older sender did not send.
fn not_sent() -> f64 {
    f64::NAN
}

/// Fluid → bodies: the body states of step n, please.
///
/// Step n (n ≥ 1) takes the fluid from t_{n−1} to t_n = t_{n−1} + Δt: its
/// request is sent at `header.time` = t_{n−1}, carries the forces at that time,
/// and asks for the states at `next_time` = t_n. Step 0 is the start: `dt` = 0,
/// `next_time` = `header.time` = 0, zero forces, and it asks for the states
/// at t = 0 (with their particle volumes, which fix the particle masses).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepRequest {
    /// Step n, and the fluid's time now, t_{n−1} (0 for step 0).
    pub header: Header,
    /// Δt = t_n − t_{n−1} (0 for step 0).
    pub dt: f64,
    /// t_n: the time the body states must be given at.
    pub next_time: f64,
    /// Forces on the bodies at `header.time`, so a controller can close the loop.
    pub forces: Vec<BodyForce>,
}

/// The boundary particles of one body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyStateMsg {
    /// Body name, as in the scene.
    pub name: String,
    /// Body particle positions.
    pub positions: Vec<[f64; 2]>,
    /// Body particle velocities (exact time derivative of the kinematics).
    pub velocities: Vec<[f64; 2]>,
    /// Outward unit normals at the body particles.
    pub normals: Vec<[f64; 2]>,
    /// Surface quadrature points for the force integral.
    pub surface_positions: Vec<[f64; 2]>,
    /// Outward unit normals at the surface points.
    pub surface_normals: Vec<[f64; 2]>,
    /// Quadrature weights (arc length) of the surface points.
    pub surface_weights: Vec<f64>,
    /// Body velocity at the surface points.
    pub surface_velocities: Vec<[f64; 2]>,
    /// Area each body particle stands for (its mass is ρ0 times it); constant
    /// in time, read by the fluid node from the states of step 0.
    pub volumes: Vec<f64>,
    /// The rigid motion of a free swimmer (absent for prescribed bodies).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rigid: Option<RigidMotion>,
}

/// Rigid motion of a free-swimming body at the time of its state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigidMotion {
    /// Centre of mass.
    pub position: [f64; 2],
    /// Velocity of the centre of mass.
    pub velocity: [f64; 2],
    /// Rotation of the body's frame from its rest orientation, counter-clockwise, radians.
    pub heading: f64,
    /// d(heading)/dt.
    pub angular_velocity: f64,
}

/// Bodies → fluid: the body states at the requested time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyStates {
    /// Step n of the request answered; `time` is its `next_time`, t_n.
    pub header: Header,
    /// One entry per body this node moves.
    pub bodies: Vec<BodyStateMsg>,
}

/// Fluid → recorder and viewers: every particle, at an output interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleFrame {
    /// Step n and its time t_n.
    pub header: Header,
    /// Particle positions.
    pub positions: Vec<[f64; 2]>,
    /// Particle velocities.
    pub velocities: Vec<[f64; 2]>,
    /// Particle pressures.
    pub pressure: Vec<f64>,
    /// [`KIND_FLUID`], [`KIND_WALL`] or [`KIND_BODY`] per particle.
    pub kind: Vec<u8>,
}

/// Fluid, every step: the forces on the bodies at t_n.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Forces {
    /// Step n and its time t_n.
    pub header: Header,
    /// One entry per body.
    pub forces: Vec<BodyForce>,
}

/// Fluid, every step: health of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Diagnostics {
    /// Step n and its time t_n.
    pub header: Header,
    /// Time step Δt of step n.
    pub dt: f64,
    /// Largest particle speed.
    pub max_speed: f64,
    /// Kinetic energy of the fluid, Σ ½ m |u|².
    pub kinetic_energy: f64,
    /// Fluid particles inside a wall, obstacle or body.
    pub penetrations: u64,
    /// RMS of the renormalised ∇·u; NaN when the step did not compute it.
    pub divergence_rms: f64,
    /// [`STATUS_RUNNING`], [`STATUS_FINISHED`], or the error that stopped the run.
    pub status: String,
}

/// Controller → a body node: change the gait of one of its undulating bodies.
///
/// The body node applies it from the time of the last state it has sent (the
/// states already sent stay as they were) and says so on stderr; a command that
/// is malformed, of another run, for a body the node does not move or that does
/// not undulate, or older than the last one applied to that body is counted and
/// not used. Each command is a setpoint: sending the same one again is harmless.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyCommand {
    /// The controller's step n: that of the [`Forces`] it reacted to, and their time.
    pub header: Header,
    /// Body name, as in the scene.
    pub body: String,
    /// New amplitude over the scene's envelope A(x), ≥ 0.
    pub amplitude_scale: f64,
    /// New frequency over the scene's 1/T, ≥ 0.
    pub frequency_scale: f64,
    /// Seconds (> 0) over which the body moves smoothly to the new amplitude and frequency.
    pub transition: f64,
}

impl BodyCommand {
    /// The change of gait this command asks for.
    pub fn change(&self) -> UndulationChange {
        UndulationChange {
            amplitude_scale: self.amplitude_scale,
            frequency_scale: self.frequency_scale,
            transition: self.transition,
        }
    }
}

impl Diagnostics {
    /// True once the run is over, finished or failed: no more messages follow.
    pub fn ends_run(&self) -> bool {
        self.status != STATUS_RUNNING
    }
}

/// Fluid node, once before step 0: which scene the run is, so that its log
/// says what it recorded and can be run again (`tisph replay --fluid`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunInfo {
    /// Step 0, time 0.
    pub header: Header,
    /// The scene's name.
    pub scene: String,
    /// The scene as the fluid node resolved it (file and `--set` overrides),
    /// every key, as TOML.
    pub config: String,
}

/// A message type of the protocol.
pub trait Message: Serialize + DeserializeOwned {
    /// The envelope's `kind` for this type.
    const KIND: &'static str;

    /// The message's header.
    fn header(&self) -> &Header;

    /// The message's header, to change (a replay under another run id).
    fn header_mut(&mut self) -> &mut Header;

    /// Checks what the types cannot: arrays that must have equal lengths, value ranges.
    fn check(&self) -> Result<(), String> {
        Ok(())
    }
}

impl Message for StepRequest {
    const KIND: &'static str = "step_request";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
}

impl Message for BodyStates {
    const KIND: &'static str = "body_states";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn check(&self) -> Result<(), String> {
        for b in &self.bodies {
            let n = b.positions.len();
            for (field, len) in [
                ("velocities", b.velocities.len()),
                ("normals", b.normals.len()),
            ] {
                if len != n {
                    return Err(format!(
                        "body `{}`: {n} positions but {len} {field}",
                        b.name
                    ));
                }
            }
            let m = b.surface_positions.len();
            for (field, len) in [
                ("surface_normals", b.surface_normals.len()),
                ("surface_weights", b.surface_weights.len()),
                ("surface_velocities", b.surface_velocities.len()),
            ] {
                if len != m {
                    return Err(format!(
                        "body `{}`: {m} surface_positions but {len} {field}",
                        b.name
                    ));
                }
            }
        }
        Ok(())
    }
}

impl Message for ParticleFrame {
    const KIND: &'static str = "particle_frame";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn check(&self) -> Result<(), String> {
        let n = self.positions.len();
        for (field, len) in [
            ("velocities", self.velocities.len()),
            ("pressure", self.pressure.len()),
            ("kind", self.kind.len()),
        ] {
            if len != n {
                return Err(format!("{n} positions but {len} {field}"));
            }
        }
        if let Some(i) = self.kind.iter().position(|&k| k > KIND_BODY) {
            return Err(format!(
                "kind[{i}] = {} is not 0 (fluid), 1 (wall) or 2 (body)",
                self.kind[i]
            ));
        }
        Ok(())
    }
}

impl Message for RunInfo {
    const KIND: &'static str = "run_info";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
}

impl Message for Forces {
    const KIND: &'static str = "forces";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
}

impl Message for Diagnostics {
    const KIND: &'static str = "diagnostics";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
}

impl Message for BodyCommand {
    const KIND: &'static str = "body_command";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn check(&self) -> Result<(), String> {
        self.change()
            .validate()
            .map_err(|e| format!("body `{}`: {e}", self.body))
    }
}

/// Why a payload was not accepted as a message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// Not CBOR, not the envelope, a missing or mistyped field, or inconsistent contents.
    #[error("malformed {expected} payload: {reason}")]
    Malformed {
        expected: &'static str,
        reason: String,
    },
    /// A well-formed message of another type.
    #[error("wrong message type: expected {expected}, got {found}")]
    WrongKind {
        expected: &'static str,
        found: String,
    },
    /// A message of another protocol version.
    #[error("{kind} message has protocol version {found}; this node speaks version {expected}")]
    Version {
        kind: &'static str,
        found: u32,
        expected: u32,
    },
}

#[derive(Serialize)]
struct EnvelopeOut<'a, M> {
    kind: &'static str,
    message: &'a M,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvelopeIn<M> {
    kind: String,
    message: M,
}

/// What can still be read from a payload that did not decode: enough to say
/// whether it was another kind or version rather than a malformed body.
#[derive(Deserialize)]
struct Probe {
    kind: Option<String>,
    message: Option<ProbeMessage>,
}

#[derive(Deserialize)]
struct ProbeMessage {
    header: Option<ProbeHeader>,
}

#[derive(Deserialize)]
struct ProbeHeader {
    version: Option<u32>,
}

/// Encodes a message as its CBOR envelope.
pub fn encode<M: Message>(message: &M) -> Vec<u8> {
    let mut bytes = Vec::new();
    // Writing to a Vec cannot fail, and the wire types hold only strings,
    // numbers and sequences, which CBOR always represents.
    ciborium::into_writer(
        &EnvelopeOut {
            kind: M::KIND,
            message,
        },
        &mut bytes,
    )
    .expect("CBOR encoding of a wire message cannot fail");
    bytes
}

/// Decodes a payload as a message of type `M`, checking its kind, version and contents.
pub fn decode<M: Message>(payload: &[u8]) -> Result<M, DecodeError> {
    let mut rest = payload;
    let envelope: EnvelopeIn<M> = match ciborium::from_reader(&mut rest) {
        Ok(envelope) => envelope,
        Err(error) => {
            let reason = cbor_reason(error);
            let reason = match wrong_type_at::<M>(payload, &reason) {
                Some(place) => format!("{place}: {reason}"),
                None => reason,
            };
            return Err(diagnose::<M>(payload, reason));
        }
    };
    if !rest.is_empty() {
        return Err(DecodeError::Malformed {
            expected: M::KIND,
            reason: format!("{} bytes after the end of the message", rest.len()),
        });
    }
    if envelope.kind != M::KIND {
        return Err(DecodeError::WrongKind {
            expected: M::KIND,
            found: envelope.kind,
        });
    }
    let message = envelope.message;
    let version = message.header().version;
    if version != PROTOCOL_VERSION {
        return Err(DecodeError::Version {
            kind: M::KIND,
            found: version,
            expected: PROTOCOL_VERSION,
        });
    }
    message.check().map_err(|reason| DecodeError::Malformed {
        expected: M::KIND,
        reason,
    })?;
    Ok(message)
}

/// What a CBOR decoding error means, in words.
fn cbor_reason(error: ciborium::de::Error<std::io::Error>) -> String {
    use ciborium::de::Error;
    match error {
        Error::Io(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
            "the payload ends inside a value (truncated)".to_string()
        }
        Error::Io(e) => format!("cannot read the payload: {e}"),
        Error::Syntax(at) => format!("not CBOR: syntax error at byte {at}"),
        Error::Semantic(Some(at), message) => format!("{message} (at byte {at})"),
        Error::Semantic(None, message) => message,
        Error::RecursionLimitExceeded => "values nested too deeply".to_string(),
    }
}

/// Where in a payload the value of a wrong type is that `reason` (the
/// decoder's "invalid type: integer `0`, expected f64") speaks of, as a path
/// (`message.bodies[0].velocities[3][1]`), which the decoder does not say.
/// Found by repair: the first value of the found type which, given the
/// expected type instead, makes that error go away. None when the reason is
/// no type error, no single value explains it, or it is not among the
/// values a bounded number of tries reaches.
fn wrong_type_at<M: Message>(payload: &[u8], reason: &str) -> Option<String> {
    use ciborium::Value;
    let rest = reason.strip_prefix("invalid type: ")?;
    let (found, expected) = rest.split_once(", expected ")?;
    let expected = expected.split(" (at byte").next()?;
    let is_found = |v: &Value| match v {
        Value::Integer(_) => found.starts_with("integer"),
        Value::Float(_) => found.starts_with("floating point"),
        Value::Text(_) => found.starts_with("string"),
        Value::Bool(_) => found.starts_with("boolean"),
        Value::Null => found.starts_with("unit") || found.starts_with("null"),
        _ => false,
    };
    let float = ["f64", "f32", "float"].iter().any(|t| expected.contains(t));
    let integer = ["u8", "u16", "u32", "u64", "i32", "i64", "usize", "integer"]
        .iter()
        .any(|t| expected.contains(t));
    let repair = |v: &Value| -> Option<Value> {
        let number = match v {
            Value::Integer(i) => i128::from(*i) as f64,
            Value::Float(x) => *x,
            _ => 0.0,
        };
        if float {
            Some(Value::Float(number))
        } else if integer {
            Some(Value::Integer((number.max(0.0) as u64).into()))
        } else if expected.contains("string") {
            Some(Value::Text(String::new()))
        } else if expected.contains("bool") {
            Some(Value::Bool(false))
        } else {
            None
        }
    };
    let whole: Value = ciborium::from_reader(payload).ok()?;
    let mut paths = Vec::new();
    leaves(&whole, "", &mut Vec::new(), &is_found, &mut paths);
    // Each try decodes the whole payload again: about 200 MB of decoding at
    // most on this error path, whatever the payload (then no place is named).
    let tries = (200_000_000 / payload.len().max(1)).clamp(8, 1000);
    paths.into_iter().take(tries).find_map(|(path, indices)| {
        let mut repaired = whole.clone();
        let leaf = indices.iter().try_fold(&mut repaired, |v, &k| match v {
            Value::Array(items) => items.get_mut(k),
            Value::Map(entries) => entries.get_mut(k).map(|(_, v)| v),
            _ => None,
        })?;
        let replacement = repair(leaf)?;
        // A value that the replacement itself makes wrong is not the one.
        let introduced = format!(
            "invalid type: {}",
            match replacement {
                Value::Float(_) => "floating point",
                Value::Integer(_) => "integer",
                Value::Text(_) => "string",
                _ => "boolean",
            }
        );
        *leaf = replacement;
        let mut bytes = Vec::new();
        ciborium::into_writer(&repaired, &mut bytes).ok()?;
        match ciborium::from_reader::<EnvelopeIn<M>, _>(bytes.as_slice()) {
            Ok(_) => Some(path),
            Err(e) => {
                let now = cbor_reason(e);
                (now != reason && !now.starts_with(&introduced)).then_some(path)
            }
        }
    })
}

/// The paths (printed, and as indices into its arrays and maps) of the
/// leaves of `value` under `path` that `pick` selects, in payload order.
fn leaves(
    value: &ciborium::Value,
    path: &str,
    indices: &mut Vec<usize>,
    pick: &dyn Fn(&ciborium::Value) -> bool,
    out: &mut Vec<(String, Vec<usize>)>,
) {
    use ciborium::Value;
    let mut child = |k: usize, item: &Value, name: String, out: &mut Vec<_>| {
        indices.push(k);
        leaves(item, &name, indices, pick, out);
        indices.pop();
    };
    match value {
        Value::Array(items) => {
            for (k, item) in items.iter().enumerate() {
                child(k, item, format!("{path}[{k}]"), out);
            }
        }
        Value::Map(entries) => {
            for (k, (key, item)) in entries.iter().enumerate() {
                let name = match key {
                    Value::Text(t) if path.is_empty() => t.clone(),
                    Value::Text(t) => format!("{path}.{t}"),
                    _ => format!("{path}[{k}]"),
                };
                child(k, item, name, out);
            }
        }
        leaf if pick(leaf) => out.push((path.to_string(), indices.clone())),
        _ => {}
    }
}

/// Classifies a payload that failed to decode as `M`: another kind, another
/// version, or malformed with the decoder's own reason.
fn diagnose<M: Message>(payload: &[u8], reason: String) -> DecodeError {
    if let Ok(probe) = ciborium::from_reader::<Probe, _>(payload) {
        if let Some(found) = probe.kind.filter(|k| k != M::KIND) {
            return DecodeError::WrongKind {
                expected: M::KIND,
                found,
            };
        }
        if let Some(found) = probe
            .message
            .and_then(|m| m.header)
            .and_then(|h| h.version)
            .filter(|&v| v != PROTOCOL_VERSION)
        {
            return DecodeError::Version {
                kind: M::KIND,
                found,
                expected: PROTOCOL_VERSION,
            };
        }
    }
    DecodeError::Malformed {
        expected: M::KIND,
        reason,
    }
}

/// A name that may stand as one chunk of a key expression: a run id or a node name.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct KeyName(String);

/// A run id: namespaces every key of a run, `tisph/<run>/...`.
pub type RunId = KeyName;

/// A node name: the chunk that tells body nodes and liveliness tokens apart.
pub type NodeName = KeyName;

/// A run id or node name that cannot be a key-expression chunk.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid name `{name}`: {reason}")]
pub struct KeyNameError {
    pub name: String,
    pub reason: String,
}

impl KeyName {
    /// Longest name accepted.
    pub const MAX_LEN: usize = 64;

    /// Accepts ASCII letters, digits, `-`, `_` and `.`, starting with a letter or
    /// digit: never a key-expression separator or wildcard (`/ * $ ? #`), never
    /// zenoh's admin space (`@`), and safe as a directory name.
    pub fn new(name: &str) -> Result<Self, KeyNameError> {
        let bad = |reason: String| {
            Err(KeyNameError {
                name: name.to_string(),
                reason,
            })
        };
        let Some(first) = name.chars().next() else {
            return bad("must not be empty".to_string());
        };
        if name.len() > Self::MAX_LEN {
            return bad(format!("longer than {} characters", Self::MAX_LEN));
        }
        if let Some(c) = name
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
        {
            return bad(format!(
                "character {c:?} is not allowed (use letters, digits, '-', '_' or '.')"
            ));
        }
        if !first.is_ascii_alphanumeric() {
            return bad("must start with a letter or digit".to_string());
        }
        Ok(Self(name.to_string()))
    }

    /// The name as written.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for KeyName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for KeyName {
    type Err = KeyNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

/// Key expressions of a run, all under `tisph/<run>/`.
pub mod keys {
    use super::{KeyName, NodeName, RunId};

    /// First chunk of every key.
    pub const PREFIX: &str = "tisph";
    /// Liveliness name of the fluid node, the clock of the run.
    pub const FLUID_NODE: &str = "fluid";

    /// `tisph/<run>/step/request`: [`super::StepRequest`].
    pub fn step_request(run: &RunId) -> String {
        format!("{PREFIX}/{run}/step/request")
    }

    /// `tisph/<run>/step/bodies/<node>`: [`super::BodyStates`] from one body node.
    pub fn body_states(run: &RunId, node: &NodeName) -> String {
        format!("{PREFIX}/{run}/step/bodies/{node}")
    }

    /// `tisph/<run>/step/bodies/*`: the body states of every body node.
    pub fn all_body_states(run: &RunId) -> String {
        format!("{PREFIX}/{run}/step/bodies/*")
    }

    /// `tisph/<run>/run_info`: [`super::RunInfo`].
    pub fn run_info(run: &RunId) -> String {
        format!("{PREFIX}/{run}/run_info")
    }

    /// `tisph/<run>/frame`: [`super::ParticleFrame`].
    pub fn frame(run: &RunId) -> String {
        format!("{PREFIX}/{run}/frame")
    }

    /// `tisph/<run>/forces`: [`super::Forces`].
    pub fn forces(run: &RunId) -> String {
        format!("{PREFIX}/{run}/forces")
    }

    /// `tisph/<run>/diagnostics`: [`super::Diagnostics`].
    pub fn diagnostics(run: &RunId) -> String {
        format!("{PREFIX}/{run}/diagnostics")
    }

    /// `tisph/<run>/control/<node>`: [`super::BodyCommand`]s to body node `node`.
    pub fn control(run: &RunId, node: &NodeName) -> String {
        format!("{PREFIX}/{run}/control/{node}")
    }

    /// `tisph/<run>/alive/<node>`: the liveliness token of a node.
    pub fn liveliness(run: &RunId, node: &NodeName) -> String {
        format!("{PREFIX}/{run}/alive/{node}")
    }

    /// `tisph/<run>/alive/*`: every node's liveliness token.
    pub fn all_liveliness(run: &RunId) -> String {
        format!("{PREFIX}/{run}/alive/*")
    }

    /// `tisph/<run>/**`: everything published in the run.
    pub fn all(run: &RunId) -> String {
        format!("{PREFIX}/{run}/**")
    }

    /// The node a liveliness key `tisph/<run>/alive/<node>` names.
    pub fn liveliness_node(run: &RunId, key: &str) -> Option<NodeName> {
        let rest = key.strip_prefix(&format!("{PREFIX}/{run}/alive/"))?;
        KeyName::new(rest).ok()
    }

    /// What is published on a key of the run.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub enum Topic {
        StepRequest,
        BodyStates(NodeName),
        RunInfo,
        Frame,
        Forces,
        Diagnostics,
        Control(NodeName),
    }

    impl Topic {
        /// The topic of `key` in `run`, or `None` for a key the protocol does not define.
        pub fn parse(run: &RunId, key: &str) -> Option<Topic> {
            let rest = key.strip_prefix(&format!("{PREFIX}/{run}/"))?;
            Some(match rest {
                "step/request" => Topic::StepRequest,
                "run_info" => Topic::RunInfo,
                "frame" => Topic::Frame,
                "forces" => Topic::Forces,
                "diagnostics" => Topic::Diagnostics,
                _ => match rest.strip_prefix("control/") {
                    Some(node) => Topic::Control(KeyName::new(node).ok()?),
                    None => {
                        Topic::BodyStates(KeyName::new(rest.strip_prefix("step/bodies/")?).ok()?)
                    }
                },
            })
        }

        /// The key of this topic in `run`.
        pub fn key(&self, run: &RunId) -> String {
            match self {
                Topic::StepRequest => step_request(run),
                Topic::BodyStates(node) => body_states(run, node),
                Topic::RunInfo => run_info(run),
                Topic::Frame => frame(run),
                Topic::Forces => forces(run),
                Topic::Diagnostics => diagnostics(run),
                Topic::Control(node) => control(run, node),
            }
        }
    }
}

/// How an incoming message relates to the step a node waits for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// The expected run and step: use it.
    Ok,
    /// The step accepted last, again.
    Duplicate,
    /// An older step.
    Late,
    /// A future step.
    OutOfOrder,
    /// Another run's message.
    WrongRun,
}

/// How many messages of each [`Arrival`] a [`SequenceCheck`] has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ArrivalCounts {
    pub ok: u64,
    pub duplicate: u64,
    pub late: u64,
    pub out_of_order: u64,
    pub wrong_run: u64,
}

impl ArrivalCounts {
    /// Messages that were not used.
    pub fn rejected(&self) -> u64 {
        self.duplicate + self.late + self.out_of_order + self.wrong_run
    }
}

/// Classifies the headers of one stream of messages (one sender, one key) against
/// the step the receiver expects, and counts each class, so a node never uses a
/// stale, repeated or foreign message silently.
#[derive(Debug, Clone)]
pub struct SequenceCheck {
    run_id: String,
    last_accepted: Option<u64>,
    /// The step accepted before `last_accepted`, for [`SequenceCheck::reopen`].
    before_last: Option<u64>,
    counts: ArrivalCounts,
}

impl SequenceCheck {
    /// A check for the messages of `run`; nothing accepted yet.
    pub fn new(run: &RunId) -> Self {
        Self {
            run_id: run.as_str().to_string(),
            last_accepted: None,
            before_last: None,
            counts: ArrivalCounts::default(),
        }
    }

    /// The message accepted last turned out unusable (nothing in it could be
    /// taken): its step is open again, so that a corrected message of that
    /// step is not refused as a duplicate.
    pub fn reopen(&mut self) {
        self.last_accepted = self.before_last.take();
    }

    /// Classifies `header` against `expected_step` and counts it; an
    /// [`Arrival::Ok`] becomes the step accepted last.
    pub fn classify(&mut self, header: &Header, expected_step: u64) -> Arrival {
        let arrival = if header.run_id != self.run_id {
            Arrival::WrongRun
        } else if self.last_accepted == Some(header.step) {
            Arrival::Duplicate
        } else if header.step == expected_step {
            self.before_last = self.last_accepted.replace(header.step);
            Arrival::Ok
        } else if header.step < expected_step {
            Arrival::Late
        } else {
            Arrival::OutOfOrder
        };
        let c = &mut self.counts;
        match arrival {
            Arrival::Ok => c.ok += 1,
            Arrival::Duplicate => c.duplicate += 1,
            Arrival::Late => c.late += 1,
            Arrival::OutOfOrder => c.out_of_order += 1,
            Arrival::WrongRun => c.wrong_run += 1,
        }
        arrival
    }

    /// What has been seen so far.
    pub fn counts(&self) -> ArrivalCounts {
        self.counts
    }
}

/// Why a body node does not answer a step request: what [`RequestChain`] refuses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Another run's request.
    WrongRun,
    /// The request answered last, byte for byte (step 0 is re-sent until answered): ignored, not a fault.
    Repeat,
    /// The step answered last, with other contents: someone else speaks for the fluid node.
    Conflicting,
    /// An older step.
    Late,
    /// A step beyond the next one.
    Ahead,
    /// `header.time` is not the last request's `next_time` bit for bit (0 for step 0).
    Time,
    /// `dt` is not `next_time − header.time` bit for bit, or not > 0 (0 for step 0, with `next_time` 0).
    Dt,
}

/// What a [`RequestChain`] has seen, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RequestCounts {
    pub answered: u64,
    pub wrong_run: u64,
    pub repeat: u64,
    pub conflicting: u64,
    pub late: u64,
    pub ahead: u64,
    pub time: u64,
    pub dt: u64,
}

impl RequestCounts {
    /// How many requests were refused for `reason`.
    pub fn of(&self, reason: Refusal) -> u64 {
        match reason {
            Refusal::WrongRun => self.wrong_run,
            Refusal::Repeat => self.repeat,
            Refusal::Conflicting => self.conflicting,
            Refusal::Late => self.late,
            Refusal::Ahead => self.ahead,
            Refusal::Time => self.time,
            Refusal::Dt => self.dt,
        }
    }

    /// Requests refused (repeats are ignored, not refused).
    pub fn refused(&self) -> u64 {
        self.wrong_run + self.conflicting + self.late + self.ahead + self.time + self.dt
    }
}

impl fmt::Display for RequestCounts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} requests answered, {} repeats ignored; refused: {} of another run, {} conflicting \
             with the request answered, {} late, {} ahead of the run, {} at another time than \
             the last next_time, {} with a dt that is not next_time − time",
            self.answered,
            self.repeat,
            self.wrong_run,
            self.conflicting,
            self.late,
            self.ahead,
            self.time,
            self.dt
        )
    }
}

/// The step requests a body node may answer: each must continue the one
/// answered last. Step n + 1 follows step n, at `header.time` = step n's
/// `next_time` bit for bit, with `dt` = `next_time − header.time` bit for bit
/// and > 0; step 0 has time, dt and next_time 0. Anything else is refused and
/// counted by reason, so a request that someone else publishes for the fluid
/// node (or a stray replay) never moves the bodies.
#[derive(Debug, Clone)]
pub struct RequestChain {
    run_id: String,
    /// The request answered last, and its payload.
    last: Option<(u64, f64, Vec<u8>)>,
    counts: RequestCounts,
}

impl RequestChain {
    /// A chain of `run`'s requests; nothing answered yet.
    pub fn new(run: &RunId) -> Self {
        Self {
            run_id: run.as_str().to_string(),
            last: None,
            counts: RequestCounts::default(),
        }
    }

    /// The step the next answer is for.
    pub fn expected(&self) -> u64 {
        self.last.as_ref().map_or(0, |(step, _, _)| step + 1)
    }

    /// Whether `request` (received as `payload`) is the next one to answer;
    /// counts it either way, and on `Ok` it becomes the request answered last.
    pub fn accept(&mut self, request: &StepRequest, payload: &[u8]) -> Result<(), Refusal> {
        let verdict = self.judge(request, payload);
        let c = &mut self.counts;
        match verdict {
            Ok(()) => {
                c.answered += 1;
                self.last = Some((request.header.step, request.next_time, payload.to_vec()));
            }
            Err(Refusal::WrongRun) => c.wrong_run += 1,
            Err(Refusal::Repeat) => c.repeat += 1,
            Err(Refusal::Conflicting) => c.conflicting += 1,
            Err(Refusal::Late) => c.late += 1,
            Err(Refusal::Ahead) => c.ahead += 1,
            Err(Refusal::Time) => c.time += 1,
            Err(Refusal::Dt) => c.dt += 1,
        }
        verdict
    }

    fn judge(&self, request: &StepRequest, payload: &[u8]) -> Result<(), Refusal> {
        let h = &request.header;
        if h.run_id != self.run_id {
            return Err(Refusal::WrongRun);
        }
        if let Some((step, _, bytes)) = &self.last
            && h.step == *step
        {
            return Err(if bytes == payload {
                Refusal::Repeat
            } else {
                Refusal::Conflicting
            });
        }
        let expected = self.expected();
        if h.step < expected {
            return Err(Refusal::Late);
        }
        if h.step > expected {
            return Err(Refusal::Ahead);
        }
        match &self.last {
            None => {
                if h.time != 0.0 {
                    return Err(Refusal::Time);
                }
                if request.dt != 0.0 || request.next_time != 0.0 {
                    return Err(Refusal::Dt);
                }
            }
            Some((_, next_time, _)) => {
                if h.time.to_bits() != next_time.to_bits() {
                    return Err(Refusal::Time);
                }
                let dt = request.next_time - h.time;
                if !(request.dt > 0.0 && request.dt.is_finite())
                    || request.dt.to_bits() != dt.to_bits()
                {
                    return Err(Refusal::Dt);
                }
            }
        }
        Ok(())
    }

    /// What has been seen so far.
    pub fn counts(&self) -> RequestCounts {
        self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run() -> RunId {
        RunId::new("r1").unwrap()
    }

    /// Values whose bits a lossy codec would change.
    const AWKWARD: [f64; 9] = [
        0.1,
        -0.0,
        f64::MIN_POSITIVE / 3.0, // subnormal
        5e-324,                  // smallest subnormal
        f64::MAX,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1.0 / 3.0,
        65504.0, // exactly representable as a half float
    ];

    fn nan_payload() -> f64 {
        f64::from_bits(0x7ff8_0000_dead_beef)
    }

    fn frame() -> ParticleFrame {
        let values: Vec<f64> = AWKWARD
            .iter()
            .copied()
            .chain([f64::NAN, nan_payload()])
            .collect();
        ParticleFrame {
            header: Header::new(&run(), 3, 0.3),
            positions: values.iter().map(|&v| [v, -v]).collect(),
            velocities: values.iter().map(|&v| [v * 0.5, v]).collect(),
            pressure: values.clone(),
            kind: (0..values.len()).map(|i| (i % 3) as u8).collect(),
        }
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    fn bits2(v: &[[f64; 2]]) -> Vec<u64> {
        v.iter().flatten().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn f64_round_trips_bit_exactly_nan_negative_zero_and_subnormals_included() {
        let f = frame();
        let back: ParticleFrame = decode(&encode(&f)).unwrap();
        assert_eq!(bits2(&back.positions), bits2(&f.positions));
        assert_eq!(bits2(&back.velocities), bits2(&f.velocities));
        assert_eq!(bits(&back.pressure), bits(&f.pressure));
        assert_eq!(back.kind, f.kind);
        assert_eq!(back.header, f.header);
        // -0.0 keeps its sign, the NaN its payload.
        assert_eq!(back.pressure[1].to_bits(), (-0.0f64).to_bits());
        assert_eq!(back.pressure[10].to_bits(), nan_payload().to_bits());
    }

    #[test]
    fn every_message_type_round_trips() {
        let force = BodyForce {
            body: "fish".into(),
            fx: -0.0,
            fy: 1e-310,
            torque: 0.25,
            power: f64::NAN,
            fx_pressure: -0.5,
            fy_pressure: 1.0,
            fx_viscous: 0.5,
            fy_viscous: f64::MIN_POSITIVE,
        };
        let request = StepRequest {
            header: Header::new(&run(), 7, 0.07),
            dt: 0.01,
            next_time: 0.07 + 0.01,
            forces: vec![force.clone()],
        };
        let info = RunInfo {
            header: Header::new(&run(), 0, 0.0),
            scene: "fish".into(),
            config: "scene = \"fish\"\n".into(),
        };
        assert_eq!(decode::<RunInfo>(&encode(&info)).unwrap(), info);
        let back: StepRequest = decode(&encode(&request)).unwrap();
        assert_eq!(encode(&back), encode(&request));
        assert_eq!(back.forces[0].power.to_bits(), f64::NAN.to_bits());

        let states = BodyStates {
            header: Header::new(&run(), 7, 0.08),
            bodies: vec![BodyStateMsg {
                name: "fish".into(),
                positions: vec![[0.1, 0.2], [0.3, -0.0]],
                velocities: vec![[1.0, 2.0], [3.0, 4.0]],
                normals: vec![[0.0, 1.0], [1.0, 0.0]],
                surface_positions: vec![[0.5, 0.5]],
                surface_normals: vec![[0.0, -1.0]],
                surface_weights: vec![0.01],
                surface_velocities: vec![[0.1, 0.0]],
                volumes: vec![1e-4, 1e-4],
                rigid: Some(RigidMotion {
                    position: [0.2, 0.1],
                    velocity: [-0.5, 1e-3],
                    heading: -0.0,
                    angular_velocity: 0.25,
                }),
            }],
        };
        assert_eq!(decode::<BodyStates>(&encode(&states)).unwrap(), states);

        let forces = Forces {
            header: Header::new(&run(), 7, 0.07),
            forces: vec![force],
        };
        let back: Forces = decode(&encode(&forces)).unwrap();
        assert_eq!(encode(&back), encode(&forces));

        let diagnostics = Diagnostics {
            header: Header::new(&run(), 7, 0.07),
            dt: 0.01,
            max_speed: 1.2,
            kinetic_energy: 0.4,
            penetrations: 2,
            divergence_rms: f64::NAN,
            status: STATUS_RUNNING.into(),
        };
        let back: Diagnostics = decode(&encode(&diagnostics)).unwrap();
        assert!(back.divergence_rms.is_nan() && !back.ends_run());
        assert_eq!(encode(&back), encode(&diagnostics));
    }

    /// `message` re-encoded with the value at `path` (keys and indices) replaced.
    fn with_value_at(bytes: &[u8], path: &[&str], value: ciborium::Value) -> Vec<u8> {
        use ciborium::Value;
        let mut whole: Value = ciborium::from_reader(bytes).unwrap();
        let mut at = &mut whole;
        for step in path {
            at = match at {
                Value::Map(entries) => {
                    &mut entries
                        .iter_mut()
                        .find(|(k, _)| k.as_text() == Some(step))
                        .unwrap()
                        .1
                }
                Value::Array(items) => &mut items[step.parse::<usize>().unwrap()],
                _ => panic!("no {step} in the payload"),
            };
        }
        *at = value;
        let mut out = Vec::new();
        ciborium::into_writer(&whole, &mut out).unwrap();
        out
    }

    #[test]
    fn a_value_of_the_wrong_type_is_named_by_its_place_in_the_message() {
        use ciborium::Value;
        let f = encode(&frame());
        // What a Python client writes for 0.0: an integer where a float is expected.
        let bytes = with_value_at(
            &f,
            &["message", "velocities", "2", "1"],
            Value::Integer(0.into()),
        );
        let e = decode::<ParticleFrame>(&bytes).unwrap_err().to_string();
        assert!(
            e.contains("message.velocities[2][1]: invalid type: integer `0`, expected float"),
            "{e}"
        );
        let bytes = with_value_at(&f, &["message", "header", "time"], Value::Integer(0.into()));
        let e = decode::<ParticleFrame>(&bytes).unwrap_err().to_string();
        assert!(
            e.contains("message.header.time: invalid type: integer"),
            "{e}"
        );
        let bytes = with_value_at(&f, &["message", "header", "step"], Value::Text("3".into()));
        let e = decode::<ParticleFrame>(&bytes).unwrap_err().to_string();
        assert!(
            e.contains("message.header.step: invalid type: string"),
            "{e}"
        );
    }

    #[test]
    fn malformed_bytes_are_an_error_naming_the_expected_type() {
        for payload in [&b""[..], b"\xff\x00garbage", b"\xa1\x64kind"] {
            let e = decode::<StepRequest>(payload).unwrap_err();
            assert!(
                matches!(
                    e,
                    DecodeError::Malformed {
                        expected: "step_request",
                        ..
                    }
                ),
                "{e}"
            );
        }
        let e = decode::<StepRequest>(b"").unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        let e = decode::<Forces>(b"\x01").unwrap_err().to_string();
        assert_eq!(
            e,
            "malformed forces payload: invalid type: integer `1`, expected map"
        );
        // A truncated payload, or one with bytes after the message, is malformed, not a panic.
        let mut bytes = encode(&frame());
        bytes.push(0);
        let e = decode::<ParticleFrame>(&bytes).unwrap_err().to_string();
        assert!(e.contains("1 bytes after the end"), "{e}");
        bytes.pop();
        for cut in [1, bytes.len() / 2, bytes.len() - 1] {
            let e = decode::<ParticleFrame>(&bytes[..cut]).unwrap_err();
            assert!(matches!(e, DecodeError::Malformed { .. }), "{e}");
        }
    }

    fn command() -> BodyCommand {
        BodyCommand {
            header: Header::new(&run(), 12, 0.25),
            body: "fish".into(),
            amplitude_scale: 0.8,
            frequency_scale: 1.25,
            transition: 0.5,
        }
    }

    #[test]
    fn a_body_command_round_trips_and_out_of_range_values_are_malformed() {
        let c = command();
        assert_eq!(decode::<BodyCommand>(&encode(&c)).unwrap(), c);
        for (field, value, reason) in [
            (
                "amplitude_scale",
                -0.1,
                "amplitude_scale: must be a finite number ≥ 0, got -0.1",
            ),
            (
                "amplitude_scale",
                f64::NAN,
                "amplitude_scale: must be a finite number ≥ 0, got NaN",
            ),
            (
                "frequency_scale",
                f64::INFINITY,
                "frequency_scale: must be a finite number ≥ 0, got inf",
            ),
            (
                "transition",
                0.0,
                "transition: must be a finite number > 0, got 0",
            ),
        ] {
            let mut bad = command();
            match field {
                "amplitude_scale" => bad.amplitude_scale = value,
                "frequency_scale" => bad.frequency_scale = value,
                _ => bad.transition = value,
            }
            let e = decode::<BodyCommand>(&encode(&bad)).unwrap_err();
            assert_eq!(
                e,
                DecodeError::Malformed {
                    expected: "body_command",
                    reason: format!("body `fish`: {reason}"),
                }
            );
        }
        // A command without its transition, as a hand-written controller might send it.
        #[derive(Serialize)]
        struct NoTransition {
            header: Header,
            body: String,
            amplitude_scale: f64,
            frequency_scale: f64,
        }
        let mut payload = Vec::new();
        ciborium::into_writer(
            &EnvelopeOut {
                kind: "body_command",
                message: &NoTransition {
                    header: c.header.clone(),
                    body: c.body.clone(),
                    amplitude_scale: 1.0,
                    frequency_scale: 1.0,
                },
            },
            &mut payload,
        )
        .unwrap();
        let e = decode::<BodyCommand>(&payload).unwrap_err().to_string();
        assert!(e.contains("missing field `transition`"), "{e}");
        assert_eq!(
            decode::<BodyCommand>(&encode(&Forces {
                header: c.header.clone(),
                forces: vec![],
            }))
            .unwrap_err(),
            DecodeError::WrongKind {
                expected: "body_command",
                found: "forces".into()
            }
        );
    }

    #[test]
    fn a_missing_field_is_named() {
        #[derive(Serialize)]
        struct NoDt {
            header: Header,
            next_time: f64,
            forces: Vec<BodyForce>,
        }
        let mut payload = Vec::new();
        let message = NoDt {
            header: Header::new(&run(), 1, 0.0),
            next_time: 0.1,
            forces: vec![],
        };
        ciborium::into_writer(
            &EnvelopeOut {
                kind: "step_request",
                message: &message,
            },
            &mut payload,
        )
        .unwrap();
        let e = decode::<StepRequest>(&payload).unwrap_err().to_string();
        assert!(e.contains("dt"), "{e}");
    }

    #[test]
    fn forces_of_a_sender_without_their_parts_read_with_nan_parts() {
        #[derive(Serialize)]
        struct OldForce {
            body: &'static str,
            fx: f64,
            fy: f64,
            torque: f64,
            power: f64,
        }
        #[derive(Serialize)]
        struct OldForces {
            header: Header,
            forces: Vec<OldForce>,
        }
        let message = OldForces {
            header: Header::new(&run(), 3, 0.3),
            forces: vec![OldForce {
                body: "fish",
                fx: -1.5,
                fy: 0.25,
                torque: 0.0,
                power: 2.0,
            }],
        };
        let mut payload = Vec::new();
        ciborium::into_writer(
            &EnvelopeOut {
                kind: "forces",
                message: &message,
            },
            &mut payload,
        )
        .unwrap();
        let f = &decode::<Forces>(&payload).unwrap().forces[0];
        assert_eq!((f.fx, f.fy, f.power), (-1.5, 0.25, 2.0));
        assert!(f.fx_pressure.is_nan() && f.fy_pressure.is_nan());
        assert!(f.fx_viscous.is_nan() && f.fy_viscous.is_nan());
    }

    #[test]
    fn inconsistent_lengths_are_malformed() {
        let mut f = frame();
        f.pressure.pop();
        let e = decode::<ParticleFrame>(&encode(&f))
            .unwrap_err()
            .to_string();
        assert!(e.contains("pressure"), "{e}");
        let mut f = frame();
        f.kind[4] = 7;
        let e = decode::<ParticleFrame>(&encode(&f))
            .unwrap_err()
            .to_string();
        assert!(e.contains("kind[4] = 7"), "{e}");
    }

    #[test]
    fn wrong_message_type_is_named() {
        let forces = Forces {
            header: Header::new(&run(), 1, 0.0),
            forces: vec![],
        };
        // Forces' fields are a subset of StepRequest's: the kind tag tells them apart.
        let e = decode::<StepRequest>(&encode(&forces)).unwrap_err();
        assert_eq!(
            e,
            DecodeError::WrongKind {
                expected: "step_request",
                found: "forces".into()
            }
        );
        let e = decode::<Forces>(&encode(&frame())).unwrap_err();
        assert_eq!(
            e.to_string(),
            "wrong message type: expected forces, got particle_frame"
        );
    }

    #[test]
    fn version_mismatch_is_named_even_when_the_layout_changed() {
        let mut f = frame();
        f.header.version = 2;
        let e = decode::<ParticleFrame>(&encode(&f)).unwrap_err();
        assert_eq!(
            e,
            DecodeError::Version {
                kind: "particle_frame",
                found: 2,
                expected: 1
            }
        );
        // A version-2 sender whose body no longer matches version 1.
        #[derive(Serialize)]
        struct FutureForces {
            header: Header,
            wrenches: Vec<u8>,
        }
        let mut header = Header::new(&run(), 1, 0.0);
        header.version = 2;
        let mut payload = Vec::new();
        ciborium::into_writer(
            &EnvelopeOut {
                kind: "forces",
                message: &FutureForces {
                    header,
                    wrenches: vec![1],
                },
            },
            &mut payload,
        )
        .unwrap();
        let e = decode::<Forces>(&payload).unwrap_err().to_string();
        assert!(e.contains("version 2") && e.contains("version 1"), "{e}");
    }

    #[test]
    fn run_ids_that_are_not_one_key_chunk_are_rejected() {
        for good in ["r1", "cavity_re100-2026.05", "A"] {
            assert_eq!(RunId::new(good).unwrap().as_str(), good);
        }
        for (bad, why) in [
            ("", "empty"),
            ("a/b", "'/'"),
            ("a*", "'*'"),
            ("**", "'*'"),
            ("$x", "'$'"),
            ("a?b", "'?'"),
            ("a#b", "'#'"),
            ("@admin", "'@'"),
            ("a b", "' '"),
            ("-x", "start with a letter or digit"),
            ("..", "start with a letter or digit"),
        ] {
            let e = RunId::new(bad).unwrap_err().to_string();
            assert!(e.contains(why), "{bad}: {e}");
        }
        let long = "x".repeat(KeyName::MAX_LEN + 1);
        assert!(RunId::new(&long).is_err());
    }

    #[test]
    fn keys_are_namespaced_by_run_and_parse_back() {
        let r = run();
        let fish = NodeName::new("fish-0").unwrap();
        assert_eq!(keys::step_request(&r), "tisph/r1/step/request");
        assert_eq!(keys::body_states(&r, &fish), "tisph/r1/step/bodies/fish-0");
        assert_eq!(keys::all_body_states(&r), "tisph/r1/step/bodies/*");
        assert_eq!(keys::all_liveliness(&r), "tisph/r1/alive/*");
        assert_eq!(keys::frame(&r), "tisph/r1/frame");
        assert_eq!(keys::run_info(&r), "tisph/r1/run_info");
        assert_eq!(keys::forces(&r), "tisph/r1/forces");
        assert_eq!(keys::diagnostics(&r), "tisph/r1/diagnostics");
        assert_eq!(keys::liveliness(&r, &fish), "tisph/r1/alive/fish-0");
        assert_eq!(keys::control(&r, &fish), "tisph/r1/control/fish-0");
        assert_eq!(keys::all(&r), "tisph/r1/**");
        for topic in [
            keys::Topic::StepRequest,
            keys::Topic::BodyStates(fish.clone()),
            keys::Topic::RunInfo,
            keys::Topic::Frame,
            keys::Topic::Forces,
            keys::Topic::Diagnostics,
            keys::Topic::Control(fish.clone()),
        ] {
            assert_eq!(keys::Topic::parse(&r, &topic.key(&r)), Some(topic));
        }
        let other = RunId::new("r2").unwrap();
        assert_eq!(keys::Topic::parse(&other, &keys::frame(&r)), None);
        assert_eq!(keys::Topic::parse(&r, "tisph/r1/step/bodies/a/b"), None);
        assert_eq!(keys::Topic::parse(&r, "tisph/r1/unknown"), None);
        assert_eq!(keys::Topic::parse(&r, "tisph/r1/control/a/b"), None);
        assert_eq!(
            keys::liveliness_node(&r, &keys::liveliness(&r, &fish)),
            Some(fish)
        );
    }

    #[test]
    fn sequence_check_classifies_and_counts_every_case() {
        let r = run();
        let mut check = SequenceCheck::new(&r);
        let h = |step| Header::new(&r, step, step as f64 * 0.1);
        assert_eq!(check.classify(&h(0), 0), Arrival::Ok);
        assert_eq!(check.classify(&h(0), 0), Arrival::Duplicate);
        assert_eq!(check.classify(&h(2), 1), Arrival::OutOfOrder);
        assert_eq!(check.classify(&h(1), 1), Arrival::Ok);
        // The receiver moved on to step 2: step 1 again is a duplicate, step 0 late.
        assert_eq!(check.classify(&h(1), 2), Arrival::Duplicate);
        assert_eq!(check.classify(&h(0), 2), Arrival::Late);
        let mut foreign = h(2);
        foreign.run_id = "r2".into();
        assert_eq!(check.classify(&foreign, 2), Arrival::WrongRun);
        assert_eq!(check.classify(&h(2), 2), Arrival::Ok);
        // Step 2's message could not be used: a corrected one is taken, once.
        check.reopen();
        assert_eq!(check.classify(&h(2), 2), Arrival::Ok);
        assert_eq!(check.classify(&h(2), 2), Arrival::Duplicate);
        assert_eq!(
            check.counts(),
            ArrivalCounts {
                ok: 4,
                duplicate: 3,
                late: 1,
                out_of_order: 1,
                wrong_run: 1
            }
        );
        assert_eq!(check.counts().rejected(), 6);
    }
    #[test]
    fn a_request_chain_answers_only_the_continuation_of_the_last_request() {
        let r = run();
        let request = |step, time: f64, next_time: f64| StepRequest {
            header: Header::new(&r, step, time),
            dt: next_time - time,
            next_time,
            forces: Vec::new(),
        };
        let mut chain = RequestChain::new(&r);
        let offer = |chain: &mut RequestChain, m: &StepRequest| chain.accept(m, &encode(m));
        let zero = request(0, 0.0, 0.0);
        assert_eq!(offer(&mut chain, &zero), Ok(()));
        assert_eq!(offer(&mut chain, &zero), Err(Refusal::Repeat));
        // Step 1 from t = 0 to 0.1; a forger's step 1 at another time, one ahead, one behind.
        assert_eq!(
            offer(&mut chain, &request(1, 0.05, 0.1)),
            Err(Refusal::Time)
        );
        assert_eq!(
            offer(&mut chain, &request(2, 0.1, 0.2)),
            Err(Refusal::Ahead)
        );
        let mut bad_dt = request(1, 0.0, 0.1);
        bad_dt.dt = 0.1 + 1e-17 * 8.0;
        assert_eq!(offer(&mut chain, &bad_dt), Err(Refusal::Dt));
        assert_eq!(offer(&mut chain, &request(1, 0.0, -0.1)), Err(Refusal::Dt));
        let one = request(1, 0.0, 0.1);
        assert_eq!(offer(&mut chain, &one), Ok(()));
        assert_eq!(chain.expected(), 2);
        // The same step again with other contents is a conflict; an older one late.
        assert_eq!(
            offer(&mut chain, &request(1, 0.0, 0.2)),
            Err(Refusal::Conflicting)
        );
        assert_eq!(offer(&mut chain, &zero), Err(Refusal::Late));
        let mut foreign = request(2, 0.1, 0.2);
        foreign.header.run_id = "r2".into();
        assert_eq!(offer(&mut chain, &foreign), Err(Refusal::WrongRun));
        // The next time is the last next_time bit for bit: 0.1 + 0.2 is not 0.3.
        assert_eq!(offer(&mut chain, &request(2, 0.1, 0.1 + 0.2)), Ok(()));
        assert_eq!(offer(&mut chain, &request(3, 0.3, 0.4)), Err(Refusal::Time));
        assert_eq!(offer(&mut chain, &request(3, 0.1 + 0.2, 0.4)), Ok(()));
        let c = chain.counts();
        assert_eq!(
            c,
            RequestCounts {
                answered: 4,
                wrong_run: 1,
                repeat: 1,
                conflicting: 1,
                late: 1,
                ahead: 1,
                time: 2,
                dt: 2,
            }
        );
        assert_eq!(c.refused(), 8);
        let said = c.to_string();
        assert!(
            said.starts_with("4 requests answered, 1 repeats ignored; refused: 1 of another run"),
            "{said}"
        );
    }
}
