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
use protocol::wire::{self, Header, Message, ParticleFrame};
use serde::Deserialize;
use serde_json::{Value, json};

/// What a channel carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum ChannelKind {
    StepRequest,
    BodyStates,
    Frame,
    Forces,
    Diagnostics,
    Liveliness,
    Invalid,
}

impl ChannelKind {
    pub(crate) fn message_encoding(self) -> &'static str {
        match self {
            ChannelKind::StepRequest | ChannelKind::BodyStates => "cbor",
            _ => "json",
        }
    }

    pub(crate) fn schema_name(self) -> &'static str {
        match self {
            ChannelKind::StepRequest => "tisph.StepRequest",
            ChannelKind::BodyStates => "tisph.BodyStates",
            ChannelKind::Frame => "foxglove.PointCloud",
            ChannelKind::Forces => "tisph.Forces",
            ChannelKind::Diagnostics => "tisph.Diagnostics",
            ChannelKind::Liveliness => "tisph.Liveliness",
            ChannelKind::Invalid => "tisph.InvalidMessage",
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
                        "items": object(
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
                        ),
                    },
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

/// The particle frame of a `foxglove.PointCloud` JSON message, under `header`:
/// the inverse of [`point_cloud_json`], reading each field where the
/// message's `fields` say it is.
pub(crate) fn point_cloud_frame(message: &[u8], header: Header) -> Result<ParticleFrame, String> {
    #[derive(Deserialize)]
    struct Cloud {
        point_stride: usize,
        fields: Vec<CloudField>,
        data: String,
    }
    #[derive(Deserialize)]
    struct CloudField {
        name: String,
        offset: usize,
        #[serde(rename = "type")]
        numeric_type: u32,
    }
    let cloud: Cloud =
        serde_json::from_slice(message).map_err(|e| format!("not a point cloud: {e}"))?;
    let data = base64::engine::general_purpose::STANDARD
        .decode(&cloud.data)
        .map_err(|e| format!("point cloud data: {e}"))?;
    let stride = cloud.point_stride;
    if stride == 0 || data.len() % stride != 0 {
        return Err(format!(
            "{} bytes of point data are no whole number of points of {stride} bytes",
            data.len()
        ));
    }
    let offset = |name: &str, numeric_type: u32, size: usize| {
        let field = cloud
            .fields
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| format!("the point cloud has no field `{name}`"))?;
        if field.numeric_type != numeric_type || field.offset + size > stride {
            return Err(format!(
                "field `{name}`: type {} at offset {} in points of {stride} bytes; expected type {numeric_type}",
                field.numeric_type, field.offset
            ));
        }
        Ok(field.offset)
    };
    let [x, y, vx, vy, p] = ["x", "y", "vx", "vy", "pressure"].map(|name| offset(name, FLOAT64, 8));
    let (x, y, vx, vy, p, kind) = (x?, y?, vx?, vy?, p?, offset("kind", UINT8, 1)?);
    let points = || data.chunks_exact(stride);
    let f64_at = |point: &[u8], at: usize| {
        f64::from_le_bytes(point[at..at + 8].try_into().expect("8 bytes"))
    };
    let frame = ParticleFrame {
        header,
        positions: points().map(|q| [f64_at(q, x), f64_at(q, y)]).collect(),
        velocities: points().map(|q| [f64_at(q, vx), f64_at(q, vy)]).collect(),
        pressure: points().map(|q| f64_at(q, p)).collect(),
        kind: points().map(|q| q[kind]).collect(),
    };
    frame.check()?;
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::wire::{Header, KIND_BODY, KIND_FLUID, RunId};

    const ALL: [ChannelKind; 7] = [
        ChannelKind::StepRequest,
        ChannelKind::BodyStates,
        ChannelKind::Frame,
        ChannelKind::Forces,
        ChannelKind::Diagnostics,
        ChannelKind::Liveliness,
        ChannelKind::Invalid,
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
    fn every_schema_property_is_required_and_described() {
        fn walk(schema: &Value, path: &str) {
            if let Some(properties) = schema["properties"].as_object() {
                let required: Vec<&str> = schema["required"]
                    .as_array()
                    .unwrap_or_else(|| panic!("{path}: no required list"))
                    .iter()
                    .map(|v| v.as_str().unwrap())
                    .collect();
                for (name, field) in properties {
                    assert!(required.contains(&name.as_str()), "{path}.{name}");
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
            header: Header::new(&run, 7, 0.5),
            positions: vec![[0.5, -0.0], [f64::MIN_POSITIVE / 4.0, 1.0 / 3.0]],
            velocities: vec![[3.0, 4.0], [-1e-300, 0.0]],
            pressure: vec![101.5, -2.0],
            kind: vec![KIND_FLUID, KIND_BODY],
        };
        let back = point_cloud_frame(&point_cloud_json(&frame), frame.header.clone()).unwrap();
        assert_eq!(back, frame);
        assert_eq!(back.positions[0][1].to_bits(), (-0.0f64).to_bits());
    }

    #[test]
    fn point_cloud_without_a_field_or_with_a_bad_kind_is_rejected() {
        let run = RunId::new("r").unwrap();
        let frame = ParticleFrame {
            header: Header::new(&run, 0, 0.0),
            positions: vec![[0.0, 0.0]],
            velocities: vec![[0.0, 0.0]],
            pressure: vec![0.0],
            kind: vec![KIND_FLUID],
        };
        let mut message: Value = serde_json::from_slice(&point_cloud_json(&frame)).unwrap();
        let mut data = base64::engine::general_purpose::STANDARD
            .decode(message["data"].as_str().unwrap())
            .unwrap();
        data[48] = 9;
        message["data"] = json!(base64::engine::general_purpose::STANDARD.encode(&data));
        let e =
            point_cloud_frame(message.to_string().as_bytes(), frame.header.clone()).unwrap_err();
        assert!(e.contains("kind[0] = 9"), "{e}");
        message["fields"].as_array_mut().unwrap().remove(5);
        let e =
            point_cloud_frame(message.to_string().as_bytes(), frame.header.clone()).unwrap_err();
        assert!(e.contains("no field `pressure`"), "{e}");
    }

    #[test]
    fn simulated_time_in_nanoseconds() {
        assert_eq!(time_ns(1.5), 1_500_000_000);
        assert_eq!(time_ns(-1.0), 0);
        assert_eq!(time_ns(f64::NAN), 0);
        assert_eq!(time_ns(1e300), u64::MAX);
    }
}
