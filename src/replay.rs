//! `tisph replay`: a recorded run re-published on the bus as if live, or its
//! fluid re-simulated from the recorded body states (`--fluid`).

use anyhow::{Context, Result};
use fluid_node::link::LocalLink;
use fluid_node::replay::{RecordedSteps, recorded_run_info};
use fluid_node::run::run_local;
use protocol::bus::{BusConfig, Role, announce, await_nodes, open_session};
use protocol::config::SceneConfig;
use protocol::node::BusArgs;
use protocol::wire::{self, Diagnostics, NodeName, RunId, keys};
use protocol::zenoh::Wait;
use protocol::zenoh::qos::CongestionControl;
use recorder::{RecordedLog, read_log};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Options of `tisph replay`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The recorded run (run.mcap).
    log: PathBuf,
    /// Re-simulate the fluid with the recorded body states instead of
    /// re-publishing the log; writes the outputs of `tisph run`.
    #[arg(long)]
    fluid: bool,
    /// --fluid: output directory (default: out/<scene>_replay).
    #[arg(long, requires = "fluid")]
    out: Option<PathBuf>,
    /// --fluid: the scene to run (default: the one the log recorded); must
    /// be the recorded scene.
    #[arg(long, requires = "fluid")]
    config: Option<String>,
    /// --fluid: override a value of the scene (the replay then differs from
    /// the recording, and stops where the requests first differ).
    #[arg(long = "set", value_name = "KEY=VALUE", requires = "fluid")]
    set: Vec<String>,
    /// Pace: ×X the recorded pace; 0 publishes as fast as possible (not
    /// with --fluid, which runs as fast as it can).
    #[arg(long, default_value_t = 1.0, conflicts_with = "fluid")]
    speed: f64,
    /// Run id to publish (or re-simulate) under (default: the recorded one).
    #[arg(long)]
    run_id: Option<String>,
    /// TOML file with the [bus] table to publish on (default: loopback
    /// peers; not with --fluid, which publishes nothing).
    #[arg(long, conflicts_with = "fluid")]
    bus_config: Option<PathBuf>,
    /// A node whose liveliness token must be up before publishing starts
    /// (repeat); the replay then waits for it to leave before it closes.
    #[arg(long = "wait-for", value_name = "NODE", conflicts_with = "fluid")]
    wait_for: Vec<String>,
    /// No progress bar (errors are still printed).
    #[arg(long)]
    quiet: bool,
}

/// Exit code for a log or arguments that cannot be replayed at all.
const BAD_INPUT: u8 = 2;

pub fn replay(args: ReplayArgs) -> Result<ExitCode> {
    let log = match read_log(&args.log) {
        Ok(log) => log,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(BAD_INPUT));
        }
    };
    let checked = log.check_version().and_then(|()| {
        let recorded = log.run_id()?;
        let run = match &args.run_id {
            Some(id) => RunId::new(id).map_err(|e| format!("--run-id: {e}"))?,
            None => recorded.clone(),
        };
        if !(args.speed.is_finite() && args.speed >= 0.0) {
            return Err(format!("--speed {}: must be 0 or more", args.speed));
        }
        Ok((recorded, run))
    });
    let (recorded, run) = match checked {
        Ok(ids) => ids,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(BAD_INPUT));
        }
    };
    if let Some(d) = &log.damage {
        eprintln!(
            "note: {} is truncated: {} readable messages, damage from byte {} of {} ({}); \
             `tisph recover` writes a complete copy",
            args.log.display(),
            log.messages.len(),
            d.offset,
            log.bytes,
            d.reason
        );
    }
    if log.messages.is_empty() {
        eprintln!(
            "error: {}: no readable message to replay",
            args.log.display()
        );
        return Ok(ExitCode::from(BAD_INPUT));
    }
    if args.fluid {
        fluid(&args, &log, run)
    } else {
        publish(&args, &log, &recorded, &run)
    }
}

/// `--fluid`: a fresh fluid node driven by the recorded body states.
fn fluid(args: &ReplayArgs, log: &RecordedLog, run: RunId) -> Result<ExitCode> {
    let bad = |e: String| {
        eprintln!("error: {e}");
        Ok(ExitCode::from(BAD_INPUT))
    };
    let info = match recorded_run_info(log) {
        Ok(info) => info,
        Err(e) => return bad(e),
    };
    let config = match (&args.config, &info) {
        (Some(scene), info) => {
            let config = match SceneConfig::load_scene(scene, &args.set) {
                Ok(c) => c,
                Err(e) => return bad(e.to_string()),
            };
            if let Some(info) = info {
                if info.scene != config.scene {
                    return bad(format!(
                        "{} records scene {:?}; --config {} is scene {:?}",
                        args.log.display(),
                        info.scene,
                        scene,
                        config.scene
                    ));
                }
                let changed = changed_keys(&info.config, &config.to_toml());
                if !changed.is_empty() {
                    eprintln!(
                        "note: --config differs from the recorded scene in {}: the replay \
                         stops at the first step whose request differs",
                        changed.join(", ")
                    );
                }
            }
            config
        }
        (None, Some(info)) => {
            let origin = format!("the run info of {}", args.log.display());
            match SceneConfig::from_toml(&info.config, &origin, &args.set) {
                Ok(c) => c,
                Err(e) => return bad(e.to_string()),
            }
        }
        (None, None) => {
            return bad(format!(
                "{} holds no run info (a log of a tisph older than replay, or cut before \
                 its first message): give the scene with --config",
                args.log.display()
            ));
        }
    };
    let steps = match RecordedSteps::from_log(log) {
        Ok(steps) => steps,
        Err(e) => return bad(e),
    };
    if config.bodies.is_empty() {
        eprintln!(
            "note: scene {} has no bodies: the replay re-runs it from its settings alone",
            config.scene
        );
    } else if log.damage.is_some() {
        eprintln!(
            "note: the replay can go no further than the log: {}",
            steps.ending()
        );
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("out").join(format!("{}_replay", config.scene)));
    let bar = crate::progress_bar(&format!("{} (replay)", config.scene), args.quiet)?;
    let stop = protocol::node::stop_on_signals().context("handling SIGINT and SIGTERM")?;
    let outcome = run_local(
        config.clone(),
        &out,
        &mut crate::bar_progress(&bar),
        &stop,
        |c| LocalLink::replaying(c, steps, run, &out),
    )?;
    bar.finish_and_clear();
    let replayed = read_log(&out.join(recorder::FILE_NAME))
        .map_err(|e| anyhow::anyhow!("reading the replay's own log: {e}"))?;
    eprintln!("{}", compare_diagnostics(log, &replayed)?);
    if !outcome.ok {
        eprintln!("error: {}: {}", config.scene, outcome.failure());
    }
    if !args.quiet {
        crate::report(&out);
    }
    Ok(if outcome.ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Dotted keys whose values differ between two scene TOMLs.
fn changed_keys(recorded: &str, given: &str) -> Vec<String> {
    fn flatten(prefix: &str, value: &toml::Value, out: &mut BTreeMap<String, String>) {
        match value {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    flatten(&key, v, out);
                }
            }
            other => {
                out.insert(prefix.to_string(), other.to_string());
            }
        }
    }
    let table = |text: &str| {
        let mut out = BTreeMap::new();
        if let Ok(value) = text.parse::<toml::Table>() {
            flatten("", &toml::Value::Table(value), &mut out);
        }
        out
    };
    let (a, b) = (table(recorded), table(given));
    let mut keys: Vec<String> = a
        .keys()
        .chain(b.keys())
        .filter(|k| a.get(*k) != b.get(*k))
        .cloned()
        .collect();
    keys.sort();
    keys.dedup();
    keys
}

/// The diagnostics of every step of `replayed` against `recorded`'s.
fn compare_diagnostics(recorded: &RecordedLog, replayed: &RecordedLog) -> Result<String> {
    let diagnostics = |log: &RecordedLog| -> Result<Vec<Diagnostics>> {
        let run = log.run_id().map_err(anyhow::Error::msg)?;
        let mut out = Vec::new();
        for m in &log.messages {
            if keys::Topic::parse(&run, &m.topic) == Some(keys::Topic::Diagnostics) {
                let (_, payload) = m
                    .wire_payload(&run, &run)?
                    .expect("a diagnostics message has a payload");
                out.push(wire::decode(&payload)?);
            }
        }
        Ok(out)
    };
    let (a, b) = (diagnostics(recorded)?, diagnostics(replayed)?);
    let bits = |d: &Diagnostics| {
        (
            d.header.step,
            d.header.time.to_bits(),
            d.dt.to_bits(),
            d.max_speed.to_bits(),
            d.kinetic_energy.to_bits(),
            d.penetrations,
            d.divergence_rms.to_bits(),
        )
    };
    let same = a
        .iter()
        .zip(&b)
        .take_while(|(x, y)| bits(x) == bits(y))
        .count();
    let last = |d: &[Diagnostics]| {
        d.last().map_or("none".to_string(), |d| {
            format!("step {} ({:?})", d.header.step, d.status)
        })
    };
    Ok(if same == a.len() && same == b.len() {
        format!(
            "replay: all {same} steps' diagnostics (time, dt, max speed, kinetic energy, \
             penetrations, divergence) are bit-identical to the recording's; last {}",
            last(&b)
        )
    } else {
        format!(
            "replay: the first {same} steps' diagnostics are bit-identical to the recording's; \
             the recording has {} (last {}), the replay {} (last {})",
            a.len(),
            last(&a),
            b.len(),
            last(&b)
        )
    })
}

/// Re-publishes `log` on the bus under `run`, at the recorded pace × speed.
fn publish(
    args: &ReplayArgs,
    log: &RecordedLog,
    recorded: &RunId,
    run: &RunId,
) -> Result<ExitCode> {
    let bus_args = BusArgs {
        run_id: None,
        bus_config: args.bus_config.clone(),
    };
    let prepared = bus_args.bus(None).and_then(|bus| {
        let wait_for = args
            .wait_for
            .iter()
            .map(|n| NodeName::new(n).map_err(|e| format!("--wait-for: {e}")))
            .collect::<Result<Vec<_>, _>>()?;
        Ok((bus, wait_for))
    });
    let (bus, wait_for): (BusConfig, Vec<NodeName>) = match prepared {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(BAD_INPUT));
        }
    };
    // Every payload first, so a damaged message stops the replay before it starts.
    let mut plan = Vec::with_capacity(log.messages.len());
    for m in &log.messages {
        if let Some(node) = keys::liveliness_node(recorded, &m.topic) {
            let alive = serde_json::from_slice::<serde_json::Value>(&m.data)
                .ok()
                .and_then(|v| v["alive"].as_bool())
                .with_context(|| format!("the liveliness record of node {node}"))?;
            plan.push((m.log_time, Out::Liveliness { node, alive }));
        } else if let Some((key, payload)) = m.wire_payload(recorded, run)? {
            plan.push((m.log_time, Out::Put { key, payload }));
        }
    }
    // The replay takes the fluid node's place: the hub the other nodes connect to.
    let session = open_session(&bus, Role::Hub)?;
    await_nodes(
        &session,
        run,
        &wait_for,
        Duration::from_secs_f64(bus.startup_timeout),
    )?;
    let started = Instant::now();
    let first = plan.first().map_or(0, |(t, _)| *t);
    let mut tokens = BTreeMap::new();
    let (mut puts, mut bytes) = (0u64, 0u64);
    for (log_time, out) in plan {
        if args.speed > 0.0 {
            let due =
                Duration::from_secs_f64(log_time.saturating_sub(first) as f64 * 1e-9 / args.speed);
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        match out {
            Out::Put { key, payload } => {
                bytes += payload.len() as u64;
                session
                    .put(&key, payload)
                    .congestion_control(CongestionControl::Block)
                    .wait()
                    .map_err(|e| anyhow::anyhow!("cannot publish on {key}: {e}"))?;
                puts += 1;
            }
            Out::Liveliness { node, alive: true } => {
                tokens.insert(node.clone(), announce(&session, run, &node)?);
            }
            Out::Liveliness { node, alive: false } => {
                tokens.remove(&node);
            }
        }
    }
    drop(tokens);
    let elapsed = started.elapsed().as_secs_f64();
    // The nodes waited for leave once they have what they need (a recorder:
    // the final diagnostics); until then the session keeps its queue alive.
    let deadline = Instant::now() + Duration::from_secs_f64(bus.peer_timeout);
    for node in &wait_for {
        let key = keys::liveliness(run, node);
        while Instant::now() < deadline {
            let alive = session
                .liveliness()
                .get(&key)
                .wait()
                .map_err(|e| anyhow::anyhow!("liveliness query {key}: {e}"))?
                .recv()
                .is_ok();
            if !alive {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    session
        .close()
        .wait()
        .map_err(|e| anyhow::anyhow!("closing the zenoh session: {e}"))?;
    println!(
        "replayed {puts} messages ({:.1} MB) of run {recorded} as run {run} in {elapsed:.2} s{}",
        bytes as f64 / 1e6,
        if log.damage.is_some() {
            "; the log was truncated, so the run it shows does not end"
        } else {
            ""
        }
    );
    Ok(ExitCode::SUCCESS)
}

/// One step of a re-publication.
enum Out {
    Put { key: String, payload: Vec<u8> },
    Liveliness { node: NodeName, alive: bool },
}
