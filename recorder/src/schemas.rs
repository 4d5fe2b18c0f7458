//! The MCAP channels of a run log: their message encodings and JSON Schemas,
//! and the conversion of a particle frame to `foxglove.PointCloud`.
//!
//! Foxglove decodes json, protobuf, flatbuffer, ros1 and cdr channels, not
//! CBOR. So the channels meant for Foxglove (frames, forces, diagnostics,
//! liveliness, invalid payloads) are JSON with a `jsonschema`, kept within what
//! Foxglove's JSON Schema reader accepts (every property typed, no `$ref`, no
//! arrays of arrays, no nullable types: a non-finite number is written as
//! `null`). The coupling messages (step requests, body states) keep their exact
//! CBOR bus payload, bit for bit, so a replay drives a fluid node with the
//! same inputs; their schema documents the decoded CBOR value.

use base64::Engine;
use protocol::wire::{self, Message, ParticleFrame};
use serde_json::{Value, json};

/// What a channel carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum ChannelKind {
    StepRequest,
    BodyStates,
    RunInfo,
    Frame,
    Forces,
    Diagnostics,
    Liveliness,
    Invalid,
    Command,
}

impl ChannelKind {
    pub(crate) fn message_encoding(self) -> &'static str {
        match self {
            ChannelKind::StepRequest | ChannelKind::BodyStates | ChannelKind::RunInfo => "cbor",
            _ => "json",
        }
    }

    pub(crate) fn schema_name(self) -> &'static str {
        match self {
            ChannelKind::StepRequest => "tisph.StepRequest",
            ChannelKind::BodyStates => "tisph.BodyStates",
            ChannelKind::RunInfo => "tisph.RunInfo",
            ChannelKind::Frame => "foxglove.PointCloud",
            ChannelKind::Forces => "tisph.Forces",
            ChannelKind::Diagnostics => "tisph.Diagnostics",
            ChannelKind::Liveliness => "tisph.Liveliness",
            ChannelKind::Invalid => "tisph.InvalidMessage",
            ChannelKind::Command => "tisph.BodyCommand",
        }
    }

    /// The JSON Schema (encoding `jsonschema`) of the channel's messages.
    pub(crate) fn schema(self) -> Value {
        let name = self.schema_name();
        match self {
            ChannelKind::StepRequest => cbor_envelope(
                name,
                wire::StepRequest::KIND,
                "Fluid node → body nodes: the body states of step n at next_time, please; the forces at the fluid's time now. Step 0 (dt = 0, next_time = 0) asks for the initial states.",
                json!({
                    "header": header("step n, and the fluid's time now t_{n-1} (0 for step 0)"),
                    "dt": number("Δt = t_n − t_{n−1} (0 for step 0)"),
                    "next_time": number("t_n, the time the body states are wanted at"),
                    "forces": forces_array(),
                }),
            ),
            ChannelKind::BodyStates => cbor_envelope(
                name,
                wire::BodyStates::KIND,
                "Body node → fluid node: the boundary particles of its bodies at the requested time.",
                json!({
                    "header": header("step n of the request answered; time is its next_time"),
                    "bodies": {
                        "type": "array",
                        "items": with_optional(object(
                            "The boundary particles of one body.",
                            json!({
                                "name": string("body name, as in the scene"),
                                "positions": points("body particle positions"),
                                "velocities": points("body particle velocities"),
                                "normals": points("outward unit normals at the body particles"),
                                "surface_positions": points("surface quadrature points"),
                                "surface_normals": points("outward unit normals at the surface points"),
                                "surface_weights": {
                                    "type": "array",
                                    "items": {"type": "number"},
                                    "description": "quadrature weights (arc length) of the surface points"
                                },
                                "surface_velocities": points("body velocity at the surface points"),
                                "volumes": {
                                    "type": "array",
                                    "items": {"type": "number"},
                                    "description": "area each body particle stands for (constant in time)"
                                },
                            }),
                        ), "rigid", object(
                            "Optional: the rigid motion of a free swimmer (absent for prescribed bodies).",
                            json!({
                                "position": point("centre of mass"),
                                "velocity": point("velocity of the centre of mass"),
                                "heading": number("rotation from the rest orientation, counter-clockwise, radians"),
                                "angular_velocity": number("d(heading)/dt"),
                            }),
                        )),
                    },
                }),
            ),
            ChannelKind::RunInfo => cbor_envelope(
                name,
                wire::RunInfo::KIND,
                "Fluid node, once before step 0: the scene the run is.",
                json!({
                    "header": header("step 0, time 0"),
                    "scene": string("the scene's name"),
                    "config": string("the scene as the fluid node resolved it (file and overrides), every key, as TOML"),
                }),
            ),
            ChannelKind::Frame => point_cloud_schema(),
            ChannelKind::Forces => titled(
                name,
                object(
                    "Forces of the fluid on the bodies at t_n, every step. A non-finite value is null.",
                    json!({"header": header("step n and its time t_n"), "forces": forces_array()}),
                ),
            ),
            ChannelKind::Diagnostics => titled(
                name,
                object(
                    "Health of the run, every step. A non-finite value is null.",
                    json!({
                        "header": header("step n and its time t_n"),
                        "dt": number("time step Δt of step n"),
                        "max_speed": number("largest particle speed"),
                        "kinetic_energy": number("kinetic energy of the fluid, Σ ½ m |u|²"),
                        "penetrations": integer("fluid particles inside a wall, obstacle or body"),
                        "divergence_rms": number("RMS of the renormalised ∇·u; null when not computed"),
                        "status": string("\"running\", \"finished\", or the error that stopped the run"),
                    }),
                ),
            ),
            ChannelKind::Liveliness => titled(
                name,
                object(
                    "A node's liveliness token appeared (alive) or disappeared (the node stopped or died).",
                    json!({
                        "node": string("node name"),
                        "alive": {"type": "boolean", "description": "true when the token appeared"},
                    }),
                ),
            ),
            ChannelKind::Command => titled(
                name,
                object(
                    "A controller's command to a body node: change one body's gait, from the \
                     time of the last state the node sent. As received; whether the node \
                     applied it, it says on stderr.",
                    json!({
                        "header": header("the controller's step n and time: those of the forces it reacted to"),
                        "body": string("body name, as in the scene"),
                        "amplitude_scale": number("new amplitude over the scene's envelope A(x)"),
                        "frequency_scale": number("new frequency over the scene's 1/T"),
                        "transition": number("seconds over which the body moves to the new gait"),
                    }),
                ),
            ),
            ChannelKind::Invalid => titled(
                name,
                object(
                    "A bus payload the recorder could not accept, kept as received.",
                    json!({
                        "key": string("key expression it was published on"),
                        "error": string("why it was rejected"),
                        "payload": {
                            "type": "string",
                            "contentEncoding": "base64",
                            "description": "the payload bytes as received"
                        },
                    }),
                ),
            ),
        }
    }
}

fn titled(title: &str, mut schema: Value) -> Value {
    schema["title"] = json!(title);
    schema
}

fn object(description: &str, properties: Value) -> Value {
    let required: Vec<&String> = properties
        .as_object()
        .expect("properties are an object")
        .keys()
        .collect();
    json!({
        "type": "object",
        "description": description,
        "properties": properties,
        "required": required,
    })
}

fn number(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn integer(description: &str) -> Value {
    json!({"type": "integer", "minimum": 0, "description": description})
}

fn string(description: &str) -> Value {
    json!({"type": "string", "description": description})
}

fn point(description: &str) -> Value {
    json!({
        "type": "array",
        "items": {"type": "number"},
        "minItems": 2,
        "maxItems": 2,
        "description": format!("{description}, [x, y]"),
    })
}

/// `schema` (an object) with one more property that is not required; its
/// description starts with "Optional".
fn with_optional(mut schema: Value, key: &str, property: Value) -> Value {
    schema["properties"][key] = property;
    schema
}

fn points(description: &str) -> Value {
    json!({
        "type": "array",
        "items": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
        "description": format!("{description}, [x, y] each"),
    })
}

fn header(description: &str) -> Value {
    object(
        description,
        json!({
            "version": integer("protocol version of the sender"),
            "run_id": string("the run this message belongs to"),
            "step": integer("step index n of the fluid node's clock"),
            "time": number("simulated time of the message"),
        }),
    )
}

fn forces_array() -> Value {
    json!({
        "type": "array",
        "items": object(
            "Force and power of the fluid on one body.",
            json!({
                "body": string("body name, as in the scene"),
                "fx": number("force on the body, x"),
                "fy": number("force on the body, y"),
                "torque": number("torque about the body's reference point"),
                "power": number("power the body spends on the fluid"),
                "fx_pressure": number("the pressure part of fx"),
                "fy_pressure": number("the pressure part of fy"),
                "fx_viscous": number("the viscous part of fx"),
                "fy_viscous": number("the viscous part of fy"),
            }),
        ),
    })
}

/// The schema of a CBOR channel: the `{kind, message}` envelope of the bus.
fn cbor_envelope(title: &str, kind: &str, description: &str, properties: Value) -> Value {
    titled(
        title,
        object(
            &format!("{description} CBOR (RFC 8949), exactly as published on the bus."),
            json!({
                "kind": {"type": "string", "const": kind, "description": "message type"},
                "message": object("the message", properties),
            }),
        ),
    )
}

/// One point of the cloud: name, byte offset, `foxglove.NumericType`.
const POINT_FIELDS: [(&str, u32, u32); 7] = [
    ("x", 0, FLOAT64),
    ("y", 8, FLOAT64),
    ("vx", 16, FLOAT64),
    ("vy", 24, FLOAT64),
    ("speed", 32, FLOAT64),
    ("pressure", 40, FLOAT64),
    ("kind", 48, UINT8),
];
/// Bytes per point: six little-endian f64 and the kind byte.
pub(crate) const POINT_STRIDE: usize = 49;
const UINT8: u32 = 1;
const FLOAT64: u32 = 8;
/// Frame id of the point clouds (the simulation's own axes).
pub(crate) const FRAME_ID: &str = "world";

fn point_cloud_schema() -> Value {
    let numeric_types = [
        "UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32", "FLOAT32", "FLOAT64",
    ];
    let one_of: Vec<Value> = numeric_types
        .iter()
        .enumerate()
        .map(|(value, name)| json!({"title": name, "const": value}))
        .collect();
    let xyz = |description: &str, axes: &[&str]| {
        let properties: serde_json::Map<String, Value> = axes
            .iter()
            .map(|a| (a.to_string(), json!({"type": "number"})))
            .collect();
        object(description, Value::Object(properties))
    };
    titled(
        "foxglove.PointCloud",
        object(
            "Foxglove's well-known point cloud: every particle of the frame, fields x, y, vx, vy, \
             speed, pressure (little-endian f64) and kind (u8: 0 fluid, 1 wall, 2 body). \
             The MCAP sequence is the step, publish_time the simulated time.",
            json!({
                "timestamp": object(
                    "simulated time of the frame",
                    json!({"sec": integer("seconds"), "nsec": integer("nanoseconds")}),
                ),
                "frame_id": string("frame of reference"),
                "pose": object(
                    "origin of the cloud in the frame",
                    json!({
                        "position": xyz("position", &["x", "y", "z"]),
                        "orientation": xyz("orientation quaternion", &["x", "y", "z", "w"]),
                    }),
                ),
                "point_stride": integer("bytes between points in data"),
                "fields": {
                    "type": "array",
                    "items": object(
                        "a field of each point",
                        json!({
                            "name": string("field name"),
                            "offset": integer("byte offset in the point"),
                            "type": {"description": "foxglove.NumericType", "oneOf": one_of},
                        }),
                    ),
                },
                "data": {
                    "type": "string",
                    "contentEncoding": "base64",
                    "description": "the points, point_stride bytes each"
                },
            }),
        ),
    )
}

/// Nanoseconds of a simulated time; a negative or non-finite time is 0.
pub(crate) fn time_ns(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        // `as` saturates at u64::MAX for times beyond 584 years.
        (t * 1e9).round() as u64
    } else {
        0
    }
}

/// A particle frame as a `foxglove.PointCloud` JSON message.
pub(crate) fn point_cloud_json(frame: &ParticleFrame) -> Vec<u8> {
    let n = frame.positions.len();
    let mut data = Vec::with_capacity(n * POINT_STRIDE);
    for i in 0..n {
        let [x, y] = frame.positions[i];
        let [vx, vy] = frame.velocities[i];
        for v in [x, y, vx, vy, vx.hypot(vy), frame.pressure[i]] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.push(frame.kind[i]);
    }
    let ns = time_ns(frame.header.time);
    let fields: Vec<Value> = POINT_FIELDS
        .iter()
        .map(|(name, offset, kind)| json!({"name": name, "offset": offset, "type": kind}))
        .collect();
    let message = json!({
        "timestamp": {"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000},
        "frame_id": FRAME_ID,
        "pose": {
            "position": {"x": 0.0, "y": 0.0, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
        "point_stride": POINT_STRIDE,
        "fields": fields,
        "data": base64::engine::general_purpose::STANDARD.encode(&data),
    });
    serde_json::to_vec(&message).expect("a JSON value serialises")
}

/// The particle frame of step `step` in run `run` back from its
/// `foxglove.PointCloud` JSON: positions, velocities, pressures and kinds bit
/// for bit, the time to the nanosecond of the timestamp.
pub(crate) fn point_cloud_frame(
    data: &[u8],
    run: &wire::RunId,
    step: u32,
) -> Result<ParticleFrame, String> {
    let message: Value =
        serde_json::from_slice(data).map_err(|e| format!("not a JSON point cloud: {e}"))?;
    let stride = message["point_stride"].as_u64();
    if stride != Some(POINT_STRIDE as u64) {
        return Err(format!(
            "point_stride {stride:?}: a tisph frame has {POINT_STRIDE} bytes per point"
        ));
    }
    let fields: Vec<(String, u64, u64)> = message["fields"]
        .as_array()
        .ok_or("no fields")?
        .iter()
        .map(|f| {
            (
                f["name"].as_str().unwrap_or_default().to_string(),
                f["offset"].as_u64().unwrap_or(u64::MAX),
                f["type"].as_u64().unwrap_or(0),
            )
        })
        .collect();
    let expected: Vec<(String, u64, u64)> = POINT_FIELDS
        .iter()
        .map(|(n, o, t)| (n.to_string(), u64::from(*o), u64::from(*t)))
        .collect();
    if fields != expected {
        return Err(format!(
            "fields {fields:?} are not the fields of a tisph frame"
        ));
    }
    let points = base64::engine::general_purpose::STANDARD
        .decode(message["data"].as_str().ok_or("no data")?)
        .map_err(|e| format!("data: {e}"))?;
    if points.len() % POINT_STRIDE != 0 {
        return Err(format!(
            "data has {} bytes, not a whole number of {POINT_STRIDE}-byte points",
            points.len()
        ));
    }
    let (sec, nsec) = (
        message["timestamp"]["sec"]
            .as_u64()
            .ok_or("no timestamp.sec")?,
        message["timestamp"]["nsec"]
            .as_u64()
            .ok_or("no timestamp.nsec")?,
    );
    let n = points.len() / POINT_STRIDE;
    let mut frame = ParticleFrame {
        header: wire::Header::new(run, u64::from(step), sec as f64 + nsec as f64 * 1e-9),
        positions: Vec::with_capacity(n),
        velocities: Vec::with_capacity(n),
        pressure: Vec::with_capacity(n),
        kind: Vec::with_capacity(n),
    };
    for point in points.chunks_exact(POINT_STRIDE) {
        let at =
            |k: usize| f64::from_le_bytes(point[8 * k..8 * k + 8].try_into().expect("8 bytes"));
        frame.positions.push([at(0), at(1)]);
        frame.velocities.push([at(2), at(3)]);
        frame.pressure.push(at(5));
        frame.kind.push(point[48]);
    }
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::wire::{Header, KIND_BODY, KIND_FLUID, RunId};

    const ALL: [ChannelKind; 9] = [
        ChannelKind::StepRequest,
        ChannelKind::BodyStates,
        ChannelKind::RunInfo,
        ChannelKind::Frame,
        ChannelKind::Forces,
        ChannelKind::Diagnostics,
        ChannelKind::Liveliness,
        ChannelKind::Invalid,
        ChannelKind::Command,
    ];

    /// What Foxglove's JSON Schema reader accepts (its `parseJsonSchema`): an
    /// object whose every property is a oneOf of numeric constants, or typed
    /// boolean, string (plain or base64), number, integer, object (recursively),
    /// or an array of booleans, plain strings, numbers, integers or objects.
    fn foxglove_decodable(schema: &Value, path: &str) -> Result<(), String> {
        if schema["type"] != "object" {
            return Err(format!("{path}: not an object"));
        }
        let properties = schema["properties"]
            .as_object()
            .ok_or(format!("{path}: no properties"))?;
        for (name, field) in properties {
            let at = format!("{path}.{name}");
            if let Some(alternatives) = field["oneOf"].as_array() {
                if alternatives.iter().all(|a| a["const"].is_number()) {
                    continue;
                }
                return Err(format!("{at}: oneOf without numeric constants"));
            }
            match field["type"].as_str() {
                Some("boolean" | "number" | "integer") => {}
                Some("string") => match field.get("contentEncoding") {
                    None => {}
                    Some(e) if e == "base64" => {}
                    Some(e) => return Err(format!("{at}: contentEncoding {e}")),
                },
                Some("object") => foxglove_decodable(field, &at)?,
                Some("array") => match field["items"]["type"].as_str() {
                    Some("boolean" | "number" | "integer") => {}
                    Some("string") if field["items"].get("contentEncoding").is_none() => {}
                    Some("object") => foxglove_decodable(&field["items"], &at)?,
                    other => return Err(format!("{at}: array of {other:?}")),
                },
                other => return Err(format!("{at}: type {other:?}")),
            }
        }
        Ok(())
    }

    #[test]
    fn json_channels_stay_within_what_foxglove_decodes() {
        for kind in ALL {
            let schema = kind.schema();
            assert_eq!(schema["title"], kind.schema_name());
            if kind.message_encoding() == "json" {
                foxglove_decodable(&schema, kind.schema_name()).unwrap();
            }
        }
    }

    #[test]
    fn every_schema_property_is_required_or_optional_and_described() {
        fn walk(schema: &Value, path: &str) {
            if let Some(properties) = schema["properties"].as_object() {
                let required: Vec<&str> = schema["required"]
                    .as_array()
                    .unwrap_or_else(|| panic!("{path}: no required list"))
                    .iter()
                    .map(|v| v.as_str().unwrap())
                    .collect();
                for (name, field) in properties {
                    let optional = field["description"]
                        .as_str()
                        .is_some_and(|d| d.starts_with("Optional"));
                    assert!(
                        required.contains(&name.as_str()) != optional,
                        "{path}.{name}: required unless described as optional"
                    );
                    walk(field, &format!("{path}.{name}"));
                    walk(&field["items"], &format!("{path}.{name}[]"));
                }
            }
        }
        for kind in ALL {
            walk(&kind.schema(), kind.schema_name());
        }
    }

    #[test]
    fn point_cloud_packs_every_particle_bit_exactly() {
        let run = RunId::new("r").unwrap();
        let frame = ParticleFrame {
            header: Header::new(&run, 12, 1.25),
            positions: vec![[0.5, -0.0], [f64::MIN_POSITIVE / 4.0, 1.0]],
            velocities: vec![[3.0, 4.0], [0.0, 0.0]],
            pressure: vec![101.5, f64::NAN],
            kind: vec![KIND_FLUID, KIND_BODY],
        };
        let message: Value = serde_json::from_slice(&point_cloud_json(&frame)).unwrap();
        assert_eq!(message["timestamp"], json!({"sec": 1, "nsec": 250_000_000}));
        assert_eq!(message["point_stride"], POINT_STRIDE);
        let data = base64::engine::general_purpose::STANDARD
            .decode(message["data"].as_str().unwrap())
            .unwrap();
        assert_eq!(data.len(), 2 * POINT_STRIDE);
        let f64_at = |point: usize, offset: usize| {
            let at = point * POINT_STRIDE + offset;
            f64::from_le_bytes(data[at..at + 8].try_into().unwrap())
        };
        assert_eq!(f64_at(0, 8).to_bits(), (-0.0f64).to_bits());
        assert_eq!(f64_at(1, 0).to_bits(), (f64::MIN_POSITIVE / 4.0).to_bits());
        assert_eq!(f64_at(0, 32), 5.0); // speed
        assert!(f64_at(1, 40).is_nan());
        assert_eq!(data[POINT_STRIDE + 48], KIND_BODY);
        let fields = message["fields"].as_array().unwrap();
        let last = fields.last().unwrap();
        assert_eq!(last["offset"].as_u64().unwrap() + 1, POINT_STRIDE as u64);
    }

    #[test]
    fn point_cloud_reads_back_bit_exactly() {
        let run = RunId::new("r").unwrap();
        let frame = ParticleFrame {
            header: Header::new(&run, 12, 1.25),
            positions: vec![[0.5, -0.0], [f64::MIN_POSITIVE / 4.0, 1.0]],
            velocities: vec![[3.0, 4.0], [f64::INFINITY, 0.0]],
            pressure: vec![101.5, f64::NAN],
            kind: vec![KIND_FLUID, KIND_BODY],
        };
        let back = point_cloud_frame(&point_cloud_json(&frame), &run, 12).unwrap();
        assert_eq!(back.header, frame.header);
        let bits = |f: &ParticleFrame| {
            let mut v: Vec<u64> = Vec::new();
            for i in 0..f.positions.len() {
                v.extend(f.positions[i].map(f64::to_bits));
                v.extend(f.velocities[i].map(f64::to_bits));
                v.push(f.pressure[i].to_bits());
                v.push(u64::from(f.kind[i]));
            }
            v
        };
        assert_eq!(bits(&back), bits(&frame));
        let mut damaged: Value = serde_json::from_slice(&point_cloud_json(&frame)).unwrap();
        damaged["point_stride"] = json!(48);
        let error =
            point_cloud_frame(&serde_json::to_vec(&damaged).unwrap(), &run, 12).unwrap_err();
        assert!(error.contains("point_stride"), "{error}");
    }

    #[test]
    fn simulated_time_in_nanoseconds() {
        assert_eq!(time_ns(1.5), 1_500_000_000);
        assert_eq!(time_ns(-1.0), 0);
        assert_eq!(time_ns(f64::NAN), 0);
        assert_eq!(time_ns(1e300), u64::MAX);
    }
}
