//! `tisph`: run scenes (as co-simulated processes, or in one process), list
//! them, benchmark the solver, and run one node of a co-simulation.

mod bench;
mod coupling_bench;
mod launcher;
mod render;
mod replay;
mod router;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use fluid_node::run::{Progress, RunOutcome, run_standalone};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use protocol::config::SceneConfig;
use protocol::wire::RunId;
use std::ffi::OsString;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

/// Truly incompressible SPH (SPH particles + FEM pressure) for flow around
/// moving and undulating bodies.
#[derive(Parser)]
#[command(name = "tisph", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene (a TOML file, or the name of a built-in scene: `tisph scenes`).
    Run {
        /// Scene file or scene name.
        config: String,
        /// Output directory (default: out/<scene>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a config value by its dotted path, e.g. --set resolution.dx=0.01.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Run every node in this one process: the fluid node calls the
        /// body-node library and writes run.mcap itself (no bus).
        #[arg(long)]
        standalone: bool,
        /// Run id: the nodes' keys are tisph/<ID>/... (default: scene, pid and time).
        #[arg(long)]
        run_id: Option<String>,
        /// No progress bar (errors are still printed).
        #[arg(long)]
        quiet: bool,
    },
    /// Run one node of a co-simulation as this process (what `tisph run`
    /// starts); the arguments are the node's own (`tisph node fluid --help`).
    #[command(disable_help_flag = true)]
    Node {
        kind: NodeKind,
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<OsString>,
    },
    /// List the built-in scenes (those of configs/), one line each.
    Scenes,
    /// Rewrite a truncated run.mcap (a recorder killed mid-run, a full disk)
    /// into a complete file with every message that was readable.
    Recover {
        /// The damaged log.
        log: PathBuf,
        /// The complete file to write (default: <LOG stem>.recovered.mcap beside it).
        #[arg(short = 'o', long)]
        output: Option<PathBuf>,
    },
    /// Re-publish a recorded run on the bus as if live, or re-simulate its
    /// fluid from the recorded body states (--fluid).
    Replay(replay::ReplayArgs),
    /// Draw the particle frames of a run.mcap as PNG images and an animated
    /// GIF, on one colour scale for the whole run, with the bodies' outlines
    /// and the simulated time; needs nothing but the log.
    Render {
        /// The log.
        log: PathBuf,
        /// Output directory (default: render/ beside the log).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The field the fluid particles are coloured by: speed, pressure or vorticity.
        #[arg(long, default_value = "speed")]
        field: pictures::fields::Field,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: bench::BenchCommand,
    },
}

/// A node of the co-simulation.
#[derive(Clone, Copy, ValueEnum)]
enum NodeKind {
    /// The fluid node: SPH + FEM pressure, the clock of the run.
    Fluid,
    /// The body node: kinematics of the scene's bodies.
    Body,
    /// The recorder: every message of the run into run.mcap.
    Recorder,
    /// A zenoh router for nodes on other machines (client mode); with TLS,
    /// mutual authentication and access control.
    Router,
}

/// Runs a scene in this process, never stopped early: the benchmarks' runs.
pub(crate) fn run_in_process(config: SceneConfig, out: &Path) -> Result<RunOutcome> {
    let run = RunId::new(&launcher::run_id_for(&config.scene))?;
    run_standalone(config, out, run, &mut |_| {}, &AtomicBool::new(false))
}

/// Options of `tisph run`.
struct RunArgs {
    config: String,
    out: Option<PathBuf>,
    set: Vec<String>,
    standalone: bool,
    run_id: Option<String>,
    quiet: bool,
}

fn run(args: RunArgs) -> Result<ExitCode> {
    let config = match SceneConfig::load_scene(&args.config, &args.set) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    if let Err(e) = fluid_node::run::preflight(&config) {
        eprintln!("error: {e:#}");
        return Ok(ExitCode::from(2));
    }
    let run_id = args
        .run_id
        .clone()
        .unwrap_or_else(|| launcher::run_id_for(&config.scene));
    if let Err(e) = RunId::new(&run_id) {
        eprintln!("error: --run-id: {e}");
        return Ok(ExitCode::from(2));
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("out").join(&config.scene));
    if out.exists() && !out.is_dir() {
        eprintln!(
            "error: --out {}: not a directory (the run writes its outputs into a directory)",
            out.display()
        );
        return Ok(ExitCode::from(2));
    }
    let bar = progress_bar(&config.scene, args.quiet)?;
    // The first Ctrl-C stops the run cleanly (outputs and log written), a second ends tisph.
    let stop = protocol::node::stop_on_signals().context("handling SIGINT and SIGTERM")?;
    let ok = if args.standalone {
        let outcome = run_standalone(
            config.clone(),
            &out,
            RunId::new(&run_id)?,
            &mut bar_progress(&bar),
            &stop,
        )?;
        bar.finish_and_clear();
        if !outcome.ok {
            eprintln!("error: {}: {}", config.scene, outcome.failure());
        }
        outcome.ok
    } else {
        launcher::Launch {
            scene: &args.config,
            config: &config,
            set: &args.set,
            out: &out,
            run_id,
            bar: &bar,
            quiet: args.quiet,
        }
        .run(&stop)?
    };
    if !args.quiet {
        report(&out);
    }
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The progress bar of a run on a terminal (hidden when `quiet` or when
/// stderr is not a terminal).
fn progress_bar(prefix: &str, quiet: bool) -> Result<ProgressBar> {
    if quiet {
        return Ok(ProgressBar::hidden());
    }
    let bar = ProgressBar::with_draw_target(Some(1000), ProgressDrawTarget::stderr());
    if !std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {msg} ETA {eta}")
            .context("progress template")?
            .progress_chars("=> "),
    );
    bar.set_prefix(prefix.to_string());
    Ok(bar)
}

/// A progress callback of a run in this process that moves `bar`.
fn bar_progress(bar: &ProgressBar) -> impl FnMut(&Progress) + '_ {
    move |p: &Progress| {
        bar.set_position((1000.0 * p.time / p.end).round() as u64);
        bar.set_message(format!(
            "t = {:.3}/{:.3}, step {}, {:.0} steps/s",
            p.time,
            p.end,
            p.steps,
            p.steps as f64 / p.elapsed.max(1e-9)
        ));
    }
}

/// The one-paragraph result of a run, from its summary.json.
fn report(out: &Path) {
    let path = out.join(fluid_node::run::SUMMARY_FILE);
    let Ok(text) = std::fs::read_to_string(&path) else {
        eprintln!("no summary was written ({} is missing)", path.display());
        return;
    };
    let Ok(s) = serde_json::from_str::<serde_json::Value>(&text) else {
        eprintln!("{} is not valid JSON", path.display());
        return;
    };
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    eprintln!(
        "{}: {} {} steps to t = {:.4} in {:.1} s wall ({:.1} CPU-s), {:.3e} particle-steps/s, status {}",
        s["scene"].as_str().unwrap_or("?"),
        s["scheme"].as_str().unwrap_or("?"),
        s["steps"],
        f(&s["t_end"]),
        f(&s["wall_seconds"]),
        f(&s["cpu_seconds"]),
        f(&s["particle_steps_per_second"]),
        s["status"]
    );
    let g = &s["ghia"];
    if g.is_object() {
        eprintln!(
            "Ghia error: u max {:.4} rms {:.4}, v max {:.4} rms {:.4}",
            f(&g["u_max"]),
            f(&g["u_rms"]),
            f(&g["v_max"]),
            f(&g["v_rms"])
        );
    }
    for note in s["notes"].as_array().into_iter().flatten() {
        eprintln!("note: {}", note.as_str().unwrap_or_default());
    }
    eprintln!("outputs in {}", out.display());
}

fn recover(log: &Path, output: Option<PathBuf>) -> Result<ExitCode> {
    let output = output.unwrap_or_else(|| {
        let stem = log
            .file_stem()
            .map_or("run".into(), |s| s.to_string_lossy());
        log.with_file_name(format!("{stem}.recovered.mcap"))
    });
    match recorder::recover(log, &output) {
        Ok(report) => {
            println!("{}: {report}; wrote {}", log.display(), output.display());
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            eprintln!("error: {e}");
            Ok(ExitCode::from(if e.is_bad_input() { 2 } else { 1 }))
        }
    }
}

fn scenes() -> Result<ExitCode> {
    for name in protocol::scenes::names() {
        match SceneConfig::load_scene(name, &[]) {
            Ok(c) => println!(
                "{:<28} {:<9} dx={:<7} t_end={:<6} {}",
                c.scene,
                c.solver.scheme.name(),
                c.resolution.dx,
                c.time.end,
                c.description
            ),
            Err(e) => println!("{name:<28} INVALID: {e}"),
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run {
            config,
            out,
            set,
            standalone,
            run_id,
            quiet,
        } => run(RunArgs {
            config,
            out,
            set,
            standalone,
            run_id,
            quiet,
        }),
        Command::Node { kind, args } => {
            let mut argv = vec![OsString::from(match kind {
                NodeKind::Fluid => "fluid-node",
                NodeKind::Body => "body-node",
                NodeKind::Recorder => "recorder",
                NodeKind::Router => "router",
            })];
            argv.extend(args);
            return match kind {
                NodeKind::Fluid => fluid_node::node::main(argv),
                NodeKind::Body => body_node::node::main(argv),
                NodeKind::Recorder => recorder::node::main(argv),
                NodeKind::Router => router::main(argv),
            };
        }
        Command::Scenes => scenes(),
        Command::Recover { log, output } => recover(&log, output),
        Command::Replay(args) => replay::replay(args),
        Command::Render { log, out, field } => {
            render::render(render::RenderArgs { log, out, field })
        }
        Command::Bench { what } => bench::run(what),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(if e.is::<BadInput>() { 2 } else { 1 })
        }
    }
}

/// An error of the input a command was given (a missing or unreadable
/// file, not what it must be), not of the work: exit 2, like a bad config.
#[derive(Debug)]
pub(crate) struct BadInput(pub String);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadInput {}
