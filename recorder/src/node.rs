//! The recorder as a process: `recorder --run-id ID --out DIR [--bus-config FILE]`
//! (also `tisph node recorder ...`) records every message
//! of a run from the bus into `DIR/run.mcap`, until the fluid node says the run
//! is over, the fluid node dies, or SIGINT/SIGTERM; then finishes the file and
//! prints a one-line summary.
//!
//! Exit codes: 0 when the run finished or the recorder was stopped by a signal;
//! 1 when the run failed, the fluid node died, or the log could not be written;
//! 2 for bad arguments or configuration.

use crate::bus::{BusSubscription, RunEnd};
use crate::{FILE_NAME, McapRecorder, RecorderOptions};
use anyhow::Context;
use clap::Parser;
use protocol::bus::{BusConfig, Role, announce, open_session};
use protocol::node::{BusArgs, parse_args, stop_on_signals};
use protocol::wire::{NodeName, RunId, STATUS_FINISHED};
use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

/// Liveliness name of the recorder: a fluid node can wait for it before its first step.
pub const RECORDER_NODE: &str = "recorder";

#[derive(Parser)]
#[command(
    name = "recorder",
    about = "Record every message of a tisph run from the bus into DIR/run.mcap"
)]
struct Args {
    /// Run id (required) and bus.
    #[command(flatten)]
    bus: BusArgs,
    /// Output directory, created if missing; the log is DIR/run.mcap.
    #[arg(long)]
    out: PathBuf,
}

/// Runs the recorder with command-line `args` (the program name first).
pub fn main(args: impl IntoIterator<Item = OsString>) -> ExitCode {
    let args: Args = match parse_args(args) {
        Ok(args) => args,
        Err(code) => return code,
    };
    let configured = args
        .bus
        .run_id(None)
        .and_then(|run| Ok((run, args.bus.bus(None)?)));
    let (run, bus) = match configured {
        Ok(configured) => configured,
        Err(e) => {
            eprintln!("recorder: {e}");
            return ExitCode::from(2);
        }
    };
    match record(&args, &run, &bus) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("recorder: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn record(args: &Args, run: &RunId, bus: &BusConfig) -> anyhow::Result<ExitCode> {
    // A second signal while the file is being closed ends the process at once.
    let stop = stop_on_signals()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let session = open_session(bus, Role::Member)?;
    let subscription = BusSubscription::subscribe(&session, run)?;
    let path = args.out.join(FILE_NAME);
    let mut recorder = McapRecorder::create(&path, run, &RecorderOptions::default())?;
    // Announced once subscribed, so a node that waits for the recorder misses nothing.
    let node = NodeName::new(RECORDER_NODE).expect("a valid node name");
    let _token = announce(&session, run, &node)?;
    eprintln!("recorder: recording run {run} into {}", path.display());

    let end = subscription.record(&mut recorder, &stop);
    let summary = recorder.finish();
    let (end, summary) = (end?, summary?);
    println!("{summary}");
    Ok(match end {
        RunEnd::Ended { status } if status == STATUS_FINISHED => {
            eprintln!("recorder: the run finished");
            ExitCode::SUCCESS
        }
        RunEnd::Ended { status } => {
            eprintln!("recorder: the run failed: {status}");
            ExitCode::FAILURE
        }
        RunEnd::NodeDied { node } => {
            eprintln!("recorder: node {node} died before the run ended; the log is closed");
            ExitCode::FAILURE
        }
        RunEnd::Stopped => {
            eprintln!("recorder: stopped by a signal; the log is closed");
            ExitCode::SUCCESS
        }
    })
}
