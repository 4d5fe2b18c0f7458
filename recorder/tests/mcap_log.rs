//! The MCAP log read back by the Rust mcap reader and by Python's `mcap`:
//! schemas on every channel, counts, bit-exact CBOR payloads, the same log from
//! typed messages and from raw bus payloads, and recovery of a cut-off log.

mod common;
#[path = "../../tests/common/python.rs"]
mod python;

use common::{FRAME_EVERY, STEPS, Step, body_node, run, steps};
use protocol::wire::{
    self, BodyCommand, BodyStates, Forces, Header, Message, ParticleFrame, RunId, StepRequest, keys,
};
use python::python_with;
use recorder::{INVALID_TOPIC, McapRecorder, Received, Recorded, RecorderOptions, recover};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A log time for the k-th message: distinct and increasing.
fn log_time(k: u64) -> u64 {
    1_700_000_000_000_000_000 + k * 1_000
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tisph-recorder-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Records the sample run with the typed API; returns the recorder unfinished.
fn record_typed(path: &Path, options: &RecorderOptions) -> McapRecorder {
    let mut recorder = McapRecorder::create(path, &run(), options).unwrap();
    let mut k = 0;
    let mut t = || {
        k += 1;
        log_time(k)
    };
    for step in steps() {
        recorder.record_step_request(&step.request, t()).unwrap();
        recorder
            .record_body_states(&body_node(), &step.states, t())
            .unwrap();
        if let Some(frame) = &step.frame {
            recorder.record_frame(frame, t()).unwrap();
        }
        recorder.record_forces(&step.forces, t()).unwrap();
        recorder.record_diagnostics(&step.diagnostics, t()).unwrap();
    }
    recorder
}

/// The same messages as bus payloads on their keys.
fn raw_payloads(step: &Step) -> Vec<(String, Vec<u8>)> {
    let run = run();
    let mut out = vec![
        (keys::step_request(&run), wire::encode(&step.request)),
        (
            keys::body_states(&run, &body_node()),
            wire::encode(&step.states),
        ),
    ];
    if let Some(frame) = &step.frame {
        out.push((keys::frame(&run), wire::encode(frame)));
    }
    out.push((keys::forces(&run), wire::encode(&step.forces)));
    out.push((keys::diagnostics(&run), wire::encode(&step.diagnostics)));
    out
}

struct Logged {
    topic: String,
    schema: String,
    encoding: String,
    sequence: u32,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

fn read_log(path: &Path) -> Vec<Logged> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let schema = m
                .channel
                .schema
                .as_ref()
                .expect("every channel has a schema");
            assert_eq!(schema.encoding, "jsonschema", "{}", m.channel.topic);
            let _: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            Logged {
                topic: m.channel.topic.clone(),
                schema: schema.name.clone(),
                encoding: m.channel.message_encoding.clone(),
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: m.data.into_owned(),
            }
        })
        .collect()
}

fn counts(log: &[Logged]) -> BTreeMap<String, u64> {
    let mut counts = BTreeMap::new();
    for m in log {
        *counts.entry(m.topic.clone()).or_insert(0) += 1;
    }
    counts
}

fn expected_counts() -> BTreeMap<String, u64> {
    let r = run();
    let frames = STEPS.div_ceil(FRAME_EVERY);
    BTreeMap::from([
        (keys::step_request(&r), STEPS),
        (keys::body_states(&r, &body_node()), STEPS),
        (keys::frame(&r), frames),
        (keys::forces(&r), STEPS),
        (keys::diagnostics(&r), STEPS),
    ])
}

fn bits(v: &[[f64; 2]]) -> Vec<u64> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

#[test]
fn every_channel_has_its_schema_and_every_message_is_there_bit_exact() {
    let dir = temp_dir("typed");
    let path = dir.join("run.mcap");
    let summary = record_typed(&path, &RecorderOptions::default())
        .finish()
        .unwrap();
    let log = read_log(&path);
    assert_eq!(counts(&log), expected_counts());
    assert_eq!(summary.messages(), log.len() as u64);
    assert_eq!(summary.invalid(), 0);
    assert_eq!(summary.file_bytes, std::fs::metadata(&path).unwrap().len());

    // The summary section (what the Python reader needs) lists every channel.
    let bytes = std::fs::read(&path).unwrap();
    let mcap_summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a finished file has a summary");
    assert_eq!(mcap_summary.channels.len(), expected_counts().len());
    let stats = mcap_summary.stats.unwrap();
    assert_eq!(stats.message_count, log.len() as u64);
    assert!(stats.chunk_count >= 1);

    let r = run();
    let sent = steps();
    for m in &log {
        let expected = match m.topic.as_str() {
            t if t == keys::step_request(&r) => ("tisph.StepRequest", "cbor"),
            t if t == keys::body_states(&r, &body_node()) => ("tisph.BodyStates", "cbor"),
            t if t == keys::frame(&r) => ("foxglove.PointCloud", "json"),
            t if t == keys::forces(&r) => ("tisph.Forces", "json"),
            t if t == keys::diagnostics(&r) => ("tisph.Diagnostics", "json"),
            t => panic!("unexpected topic {t}"),
        };
        assert_eq!((m.schema.as_str(), m.encoding.as_str()), expected);
        let step = &sent[m.sequence as usize];
        // Body states are given at the requested time t_{n+1}; the rest at t_n.
        let time = match expected.0 {
            "tisph.BodyStates" => step.states.header.time,
            _ => step.request.header.time,
        };
        assert_eq!(m.publish_time, (time * 1e9).round() as u64);
        match expected.0 {
            "tisph.StepRequest" => {
                let back: StepRequest = wire::decode(&m.data).unwrap();
                assert_eq!(back.dt.to_bits(), step.request.dt.to_bits());
                assert!(back.forces[0].power.is_nan() == step.request.forces[0].power.is_nan());
                assert_eq!(m.data, wire::encode(&step.request));
            }
            "tisph.BodyStates" => {
                let back: BodyStates = wire::decode(&m.data).unwrap();
                assert_eq!(
                    bits(&back.bodies[0].positions),
                    bits(&step.states.bodies[0].positions)
                );
            }
            "tisph.Forces" => {
                let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                let fx = json["forces"][0]["fx"].as_f64().unwrap();
                assert_eq!(fx.to_bits(), step.forces.forces[0].fx.to_bits());
                if step.forces.forces[0].power.is_nan() {
                    assert!(json["forces"][0]["power"].is_null());
                }
            }
            "tisph.Diagnostics" => {
                let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                assert_eq!(json["status"], step.diagnostics.status.as_str());
                assert_eq!(json["header"]["step"], m.sequence);
            }
            _ => {
                let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                assert_eq!(json["frame_id"], "world");
                assert_eq!(json["fields"].as_array().unwrap().len(), 7);
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_recorder_dropped_without_finish_still_leaves_a_complete_log() {
    let dir = temp_dir("dropped");
    let path = dir.join("run.mcap");
    drop(record_typed(&path, &RecorderOptions::default()));
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("finished on drop");
    let total: u64 = expected_counts().values().sum();
    assert_eq!(summary.stats.unwrap().message_count, total);
    assert_eq!(counts(&read_log(&path)), expected_counts());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn raw_bus_payloads_write_the_same_log_as_the_messages() {
    let dir = temp_dir("raw");
    let typed = dir.join("typed.mcap");
    record_typed(&typed, &RecorderOptions::default())
        .finish()
        .unwrap();

    let raw = dir.join("raw.mcap");
    let mut recorder = McapRecorder::create(&raw, &run(), &RecorderOptions::default()).unwrap();
    let mut k = 0;
    for step in steps() {
        for (key, payload) in raw_payloads(&step) {
            k += 1;
            let recorded = recorder.record_raw(&key, &payload, log_time(k)).unwrap();
            assert!(
                matches!(recorded, Recorded::Message(_)),
                "{key}: {recorded:?}"
            );
        }
    }
    recorder.finish().unwrap();

    let (a, b) = (read_log(&typed), read_log(&raw));
    assert_eq!(a.len(), b.len());
    for (a, b) in a.iter().zip(&b) {
        assert_eq!(
            (&a.topic, &a.schema, a.sequence, a.log_time, a.publish_time),
            (&b.topic, &b.schema, b.sequence, b.log_time, b.publish_time)
        );
        assert_eq!(a.data, b.data, "{}", a.topic);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn rejected_payloads_are_recorded_as_received_with_the_reason() {
    let dir = temp_dir("invalid");
    let path = dir.join("run.mcap");
    let r = run();
    let step = &steps()[0];
    let mut future = step.forces.clone();
    future.header.version = 2;
    let mut foreign = step.forces.clone();
    foreign.header.run_id = "r2".into();
    let rejected: Vec<(String, Vec<u8>, &str)> = vec![
        (
            keys::frame(&r),
            b"\x00not cbor".to_vec(),
            "malformed particle_frame",
        ),
        (
            keys::forces(&r),
            wire::encode(&step.diagnostics),
            "expected forces, got diagnostics",
        ),
        (
            keys::forces(&r),
            wire::encode(&future),
            "protocol version 2",
        ),
        (keys::forces(&r), wire::encode(&foreign), "run `r2`"),
        (
            "tisph/r1/elsewhere".to_string(),
            wire::encode(&step.forces),
            "not a key of run `r1`",
        ),
    ];
    let mut recorder = McapRecorder::create(&path, &r, &RecorderOptions::default()).unwrap();
    for (k, (key, payload, why)) in rejected.iter().enumerate() {
        match recorder
            .record_raw(key, payload, log_time(k as u64))
            .unwrap()
        {
            Recorded::Invalid { key: at, error } => {
                assert_eq!(&at, key);
                assert!(error.contains(why), "{error}");
            }
            other => panic!("{key} accepted: {other:?}"),
        }
    }
    // A good message after the bad ones is recorded as usual.
    recorder
        .record_raw(&keys::forces(&r), &wire::encode(&step.forces), log_time(9))
        .unwrap();
    let summary = recorder.finish().unwrap();
    assert_eq!(summary.invalid(), rejected.len() as u64);

    let log = read_log(&path);
    let invalid: Vec<&Logged> = log.iter().filter(|m| m.topic == INVALID_TOPIC).collect();
    assert_eq!(invalid.len(), rejected.len());
    for (m, (key, payload, _)) in invalid.iter().zip(&rejected) {
        assert_eq!(m.schema, "tisph.InvalidMessage");
        let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        assert_eq!(json["key"], key.as_str());
        use base64::Engine;
        let kept = base64::engine::general_purpose::STANDARD
            .decode(json["payload"].as_str().unwrap())
            .unwrap();
        assert_eq!(&kept, payload);
    }
    assert_eq!(
        log.iter().filter(|m| m.topic == keys::forces(&r)).count(),
        1
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_controllers_commands_are_recorded_on_their_own_channel() {
    let dir = temp_dir("control");
    let path = dir.join("run.mcap");
    let r = run();
    let command = BodyCommand {
        header: Header::new(&r, 40, 0.4),
        body: "fish".into(),
        amplitude_scale: 0.75,
        frequency_scale: 1.0,
        transition: 0.5,
    };
    let mut negative = command.clone();
    negative.frequency_scale = -1.0;
    let key = keys::control(&r, &body_node());
    let mut recorder = McapRecorder::create(&path, &r, &RecorderOptions::default()).unwrap();
    let recorded = recorder
        .record_raw(&key, &wire::encode(&command), log_time(1))
        .unwrap();
    assert_eq!(
        recorded,
        Recorded::Message(Received::Command(body_node(), command.clone()))
    );
    match recorder
        .record_raw(&key, &wire::encode(&negative), log_time(2))
        .unwrap()
    {
        Recorded::Invalid { error, .. } => {
            assert!(
                error.contains("frequency_scale: must be a finite number ≥ 0"),
                "{error}"
            )
        }
        other => panic!("accepted: {other:?}"),
    }
    recorder.finish().unwrap();
    let log = read_log(&path);
    let commands: Vec<&Logged> = log.iter().filter(|m| m.topic == key).collect();
    assert_eq!(commands.len(), 1);
    let m = commands[0];
    assert_eq!(
        (
            m.schema.as_str(),
            m.encoding.as_str(),
            m.sequence,
            m.publish_time
        ),
        ("tisph.BodyCommand", "json", 40, 400_000_000)
    );
    let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
    assert_eq!(json["body"], "fish");
    assert_eq!(json["amplitude_scale"], 0.75);
    assert_eq!(json["transition"], 0.5);
    assert_eq!(log.iter().filter(|m| m.topic == INVALID_TOPIC).count(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn typed_messages_of_another_run_are_refused() {
    let dir = temp_dir("wrong-run");
    let mut recorder =
        McapRecorder::create(&dir.join("run.mcap"), &run(), &RecorderOptions::default()).unwrap();
    let other = RunId::new("r2").unwrap();
    let forces = Forces {
        header: Header::new(&other, 0, 0.0),
        forces: vec![],
    };
    let e = recorder.record_forces(&forces, 1).unwrap_err().to_string();
    assert!(e.contains("r2") && e.contains("r1"), "{e}");
    recorder.finish().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Small chunks, flushed at every message: several chunks on disk.
fn small_chunks() -> RecorderOptions {
    RecorderOptions {
        chunk_size: 512,
        flush_interval: std::time::Duration::ZERO,
    }
}

/// Records the sample run in small chunks, flushes, and dies: no summary, no
/// data-end record, nothing run at drop.
fn record_and_die(path: &Path) {
    let mut recorder = record_typed(path, &small_chunks());
    recorder.flush().unwrap();
    std::mem::forget(recorder);
}

#[test]
fn a_log_whose_writer_died_is_recovered_whole() {
    let dir = temp_dir("died");
    let path = dir.join("run.mcap");
    record_and_die(&path);
    let bytes = std::fs::read(&path).unwrap();
    assert!(mcap::Summary::read(&bytes).is_err() || mcap::Summary::read(&bytes).unwrap().is_none());

    let fixed = dir.join("recovered.mcap");
    let report = recover(&path, &fixed).unwrap();
    let total: u64 = expected_counts().values().sum();
    assert_eq!(report.messages, total);
    let damage = report.damage.as_ref().expect("the file was not finished");
    assert_eq!(damage.offset, bytes.len() as u64);
    assert!(damage.reason.contains("before finish"), "{report}");

    let log = read_log(&fixed);
    assert_eq!(counts(&log), expected_counts());
    let fixed_bytes = std::fs::read(&fixed).unwrap();
    let summary = mcap::Summary::read(&fixed_bytes)
        .unwrap()
        .expect("complete now");
    assert_eq!(summary.stats.unwrap().message_count, total);
    // The run's metadata survives.
    let again = recover(&fixed, &dir.join("again.mcap")).unwrap();
    assert_eq!((again.messages, again.damage), (total, None));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_log_cut_inside_a_chunk_keeps_every_chunk_before_the_cut() {
    let dir = temp_dir("cut");
    let path = dir.join("run.mcap");
    record_typed(&path, &small_chunks()).finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();

    // Where each top-level chunk starts, and how many messages the chunks before it hold.
    let mut chunk_starts = Vec::new();
    let mut messages_before = Vec::new();
    let mut messages = 0u64;
    let mut offset = mcap::MAGIC.len();
    loop {
        let opcode = bytes[offset];
        let length = u64::from_le_bytes(bytes[offset + 1..offset + 9].try_into().unwrap()) as usize;
        let body = &bytes[offset + 9..offset + 9 + length];
        match mcap::parse_record(opcode, body).unwrap() {
            mcap::records::Record::Chunk { header, data } => {
                chunk_starts.push(offset);
                messages_before.push(messages);
                messages += mcap::read::ChunkReader::new(header, &data)
                    .unwrap()
                    .filter(|r| matches!(r, Ok(mcap::records::Record::Message { .. })))
                    .count() as u64;
            }
            mcap::records::Record::DataEnd(_) => break,
            _ => {}
        }
        offset += 9 + length;
    }
    assert!(chunk_starts.len() >= 3, "{} chunks", chunk_starts.len());
    let cut_chunk = chunk_starts.len() - 2;
    let cut = chunk_starts[cut_chunk] + 20;
    let truncated = dir.join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..cut]).unwrap();

    let fixed = dir.join("recovered.mcap");
    let report = recover(&truncated, &fixed).unwrap();
    let damage = report.damage.clone().unwrap();
    assert_eq!(damage.offset, chunk_starts[cut_chunk] as u64, "{report}");
    assert!(damage.reason.contains("cut off"), "{report}");
    assert_eq!(report.messages, messages_before[cut_chunk]);
    assert_eq!(read_log(&fixed).len() as u64, report.messages);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_log_cut_after_its_data_keeps_every_message_and_says_what_is_missing() {
    let dir = temp_dir("footer");
    let path = dir.join("run.mcap");
    record_typed(&path, &small_chunks()).finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let whole = read_log(&path).len() as u64;
    // The last 100 bytes: the footer, the closing magic and part of the summary.
    let truncated = dir.join("no_footer.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() - 100]).unwrap();
    let fixed = dir.join("recovered.mcap");
    let report = recover(&truncated, &fixed).unwrap();
    let damage = report.damage.clone().expect("a cut footer is damage");
    assert!(damage.reason.contains("every message is kept"), "{report}");
    assert_eq!(report.messages, whole, "{report}");
    assert_eq!(read_log(&fixed).len() as u64, whole);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_log_cut_inside_its_first_chunk_is_an_error_and_writes_nothing() {
    let dir = temp_dir("first-chunk");
    let path = dir.join("run.mcap");
    record_typed(&path, &small_chunks()).finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // The magic, the header record and a part of the first chunk after it.
    let truncated = dir.join("cut.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len().min(200)]).unwrap();
    let fixed = dir.join("recovered.mcap");
    let e = recover(&truncated, &fixed).unwrap_err();
    assert!(e.is_bad_input(), "{e}");
    let text = e.to_string();
    assert!(text.contains("no message is readable"), "{text}");
    assert!(text.contains("cut.mcap"), "{text}");
    assert!(!fixed.exists(), "an empty recovered log was left behind");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The frames and body states `recorder::read_log` decodes from a log, by step.
fn frames_and_states(path: &Path) -> (Vec<ParticleFrame>, Vec<BodyStates>, recorder::RecordedLog) {
    let log = recorder::read_log(path).unwrap();
    let run = log.run_id().unwrap();
    let (mut frames, mut states) = (Vec::new(), Vec::new());
    for m in &log.messages {
        if let Some(frame) = m.particle_frame(&run) {
            frames.push(frame.unwrap());
        }
        if m.is_body_states() {
            states.push(wire::decode(&m.data).unwrap());
        }
    }
    (frames, states, log)
}

#[test]
fn read_log_gives_back_every_frame_and_stops_where_a_log_is_cut() {
    let dir = temp_dir("read");
    let path = dir.join("run.mcap");
    record_typed(&path, &small_chunks()).finish().unwrap();
    let (frames, states, report) = frames_and_states(&path);
    let recorded: Vec<Step> = steps();
    let expected: Vec<&ParticleFrame> = recorded.iter().filter_map(|s| s.frame.as_ref()).collect();
    assert_eq!(frames.len(), expected.len());
    for (back, frame) in frames.iter().zip(&expected) {
        assert_eq!(back.header.step, frame.header.step);
        assert_eq!(back.header.run_id, "r1");
        assert!((back.header.time - frame.header.time).abs() < 1e-9);
        assert_eq!(bits(&back.positions), bits(&frame.positions));
        assert_eq!(bits(&back.velocities), bits(&frame.velocities));
        assert_eq!(back.kind, frame.kind);
    }
    assert_eq!(states.len() as u64, STEPS);
    assert_eq!(states[3], recorded[3].states);
    assert_eq!(report.damage, None);
    assert_eq!(
        report.messages.len() as u64,
        expected_counts().values().sum::<u64>()
    );

    // A writer that died: every message, and the end named.
    let died = dir.join("died.mcap");
    record_and_die(&died);
    let (frames, _, report) = frames_and_states(&died);
    assert_eq!(frames.len(), expected.len());
    let damage = report.damage.expect("the file was not finished");
    assert!(damage.reason.contains("before finish()"), "{damage:?}");
    // The same cut in the middle: what comes before the cut, and where it stopped.
    let bytes = std::fs::read(&died).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let (frames, _, report) = frames_and_states(&cut);
    let damage = report.damage.expect("a cut log is damaged");
    assert!(damage.offset <= bytes.len() as u64 / 2, "{damage:?}");
    assert!(
        !frames.is_empty() && frames.len() < expected.len(),
        "{} frames",
        frames.len()
    );
    assert!(
        recorder::read_log(&dir.join("missing.mcap"))
            .unwrap_err()
            .to_string()
            .contains("missing.mcap")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn recover_refuses_what_is_not_mcap_and_its_own_input() {
    let dir = temp_dir("not-mcap");
    let path = dir.join("notes.txt");
    std::fs::write(&path, "not a log").unwrap();
    let e = recover(&path, &dir.join("out.mcap"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("not an MCAP file"), "{e}");
    let e = recover(&path, &path).unwrap_err().to_string();
    assert!(e.contains("must not overwrite"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `recorder/tests/read_mcap.py` on a log, or `None` (with the reason printed)
/// where python3 with `mcap` and `cbor2` is not installed.
fn python_read(path: &Path) -> Option<serde_json::Value> {
    let python = python_with("mcap, cbor2")?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_mcap.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "read_mcap.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

#[test]
fn python_mcap_and_cbor2_read_every_message_bit_exact() {
    let dir = temp_dir("python");
    let path = dir.join("run.mcap");
    let mut recorder = record_typed(&path, &RecorderOptions::default());
    recorder
        .record_raw(&keys::frame(&run()), b"junk", log_time(999))
        .unwrap();
    recorder.finish().unwrap();
    let Some(read) = python_read(&path) else {
        return;
    };
    assert_eq!(read["metadata"]["tisph"]["run_id"], "r1");
    assert_eq!(read["metadata"]["tisph"]["protocol_version"], "1");
    let topics = read["topics"].as_object().unwrap();
    let mut expected = expected_counts();
    expected.insert(INVALID_TOPIC.to_string(), 1);
    let found: BTreeMap<String, u64> = topics
        .iter()
        .map(|(t, v)| (t.clone(), v["count"].as_u64().unwrap()))
        .collect();
    assert_eq!(found, expected);

    let r = run();
    let sent = steps();
    let probe = |topic: &str| topics[topic]["probe"].as_array().unwrap().clone();
    let dts: Vec<u64> = sent.iter().map(|s| s.request.dt.to_bits()).collect();
    let xs: Vec<u64> = sent
        .iter()
        .map(|s| s.states.bodies[0].positions[0][0].to_bits())
        .collect();
    let fxs: Vec<u64> = sent
        .iter()
        .map(|s| s.forces.forces[0].fx.to_bits())
        .collect();
    let as_u64 =
        |v: Vec<serde_json::Value>| v.iter().map(|x| x.as_u64().unwrap()).collect::<Vec<_>>();
    assert_eq!(as_u64(probe(&keys::step_request(&r))), dts);
    assert_eq!(as_u64(probe(&keys::body_states(&r, &body_node()))), xs);
    assert_eq!(as_u64(probe(&keys::forces(&r))), fxs);
    let frames: Vec<&ParticleFrame> = sent.iter().filter_map(|s| s.frame.as_ref()).collect();
    let frame_x: Vec<u64> = frames.iter().map(|f| f.positions[0][0].to_bits()).collect();
    assert_eq!(as_u64(probe(&keys::frame(&r))), frame_x);
    let statuses: Vec<String> = sent.iter().map(|s| s.diagnostics.status.clone()).collect();
    let found: Vec<String> = probe(&keys::diagnostics(&r))
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect();
    assert_eq!(found, statuses);
    let steps_of = |topic: &str| as_u64(topics[topic]["steps"].as_array().unwrap().clone());
    assert_eq!(
        steps_of(&keys::step_request(&r)),
        (0..STEPS).collect::<Vec<_>>()
    );
    assert_eq!(
        steps_of(&keys::frame(&r)),
        frames.iter().map(|f| f.header().step).collect::<Vec<_>>()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn python_reads_a_recovered_log_whole() {
    let dir = temp_dir("python-recovered");
    let path = dir.join("run.mcap");
    record_and_die(&path);
    let fixed = dir.join("recovered.mcap");
    let report = recover(&path, &fixed).unwrap();
    let Some(read) = python_read(&fixed) else {
        return;
    };
    let total: u64 = read["topics"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v["count"].as_u64().unwrap())
        .sum();
    assert_eq!(total, report.messages);
    assert_eq!(total, expected_counts().values().sum::<u64>());
    std::fs::remove_dir_all(&dir).unwrap();
}
