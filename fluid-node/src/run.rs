//! Runs a scene to its end time: the loop steps the solver, hands each step
//! to the link (the bodies and the log) and to the outputs of the run
//! ([`crate::output`]), and ends with `summary.json`. A failed run still
//! writes everything it computed, with the failure in `summary.json`'s
//! `status`; an output that fails costs only itself (named in `notes`).

use crate::link::{Link, LocalLink, order_states};
use crate::output::ghia::GhiaReference;
use crate::output::summary::Summary;
use crate::output::{self, References, RunContext, StepDone};
use anyhow::{Context, Result};
use protocol::config::SceneConfig;
use protocol::data::DataSource;
use protocol::wire::{
    Diagnostics, Forces, Header, RunId, RunInfo, STATUS_FINISHED, STATUS_RUNNING, StepRequest,
};
use sph::bodies::BodyForce;
use sph::simulation::Simulation;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Instant, SystemTime};

/// Progress of a running scene, for a progress bar.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Simulated time.
    pub time: f64,
    /// End time.
    pub end: f64,
    /// Steps so far.
    pub steps: u64,
    /// Wall seconds so far.
    pub elapsed: f64,
}

/// A finished or failed run: the summary, and whether it succeeded.
pub struct RunOutcome {
    pub summary: Summary,
    /// The run finished and every output was written.
    pub ok: bool,
    /// The outputs that could not be written, each with why.
    pub failed_outputs: Vec<String>,
}

impl RunOutcome {
    /// Why the run is not ok, in a line: its status, or the outputs it could not write.
    pub fn failure(&self) -> String {
        if self.summary.status != "ok" {
            self.summary.status.clone()
        } else {
            self.failed_outputs.join("; ")
        }
    }
}

/// CPU seconds used by this process (all threads).
pub fn cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes into the struct we pass.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return f64::NAN;
    }
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

/// Runs a scene into `out_dir` through `link` (standalone or over the bus),
/// reporting progress about every 0.2 s, until its end time, a failure, an
/// output that asks to stop, or `stop` is raised (a signal). Every failure
/// after the start still writes every output and ends the log with the
/// failure as the final status.
pub fn run_scene(
    config: SceneConfig,
    out_dir: &Path,
    link: &mut dyn Link,
    progress: &mut dyn FnMut(&Progress),
    stop: &AtomicBool,
) -> Result<RunOutcome> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("creating output directory {}", out_dir.display()))?;
    let started = SystemTime::now();
    let wall = Instant::now();
    let cpu0 = cpu_seconds();
    let mut summary = Summary::new(&config);
    // Everything the run needs is had before step 1: a missing table fails it now.
    let (references, mut sim) = match setup(&config, link, &mut summary) {
        Ok(setup) => setup,
        Err(e) => {
            // Nothing computed yet; the log and summary.json say why.
            summary.status = format!("{e:#}");
            end_log(link, &summary.status);
            summary.wall_seconds = wall.elapsed().as_secs_f64();
            summary.cpu_seconds = cpu_seconds() - cpu0;
            write_summary(out_dir, &summary)?;
            return Err(e);
        }
    };
    let mut outputs = output::for_scene(&config, out_dir, references);
    let mut files = Vec::new();
    let run = &mut RunContext {
        sim: &mut sim,
        link,
        files: &mut files,
        finite: true,
    };
    let end = config.time.end;
    let report = |sim: &Simulation| Progress {
        time: sim.time,
        end,
        steps: sim.steps,
        elapsed: wall.elapsed().as_secs_f64(),
    };
    let mut status = outputs.start(run).err().map(|e| e.to_string());
    let mut last_dt = 0.0;
    let mut last_report = Instant::now();
    while status.is_none() && run.sim.time < end - 1e-12 * end {
        if stop.load(Ordering::SeqCst) {
            status = Some(format!("stopped by a signal at t = {:.6}", run.sim.time));
            break;
        }
        if let Err(e) = outputs.before_step(run) {
            status = Some(e.to_string());
            break;
        }
        // Stop exactly where an output needs it (a snapshot, a VTK frame), or at the end.
        let t_limit = outputs.next_stop().map_or(end, |t| t.min(end));
        let step = match step(&config, run.sim, &mut *run.link, t_limit) {
            Ok(step) => step,
            Err(e) => {
                status = Some(e);
                break;
            }
        };
        last_dt = step.report.dt;
        let published = publish(&config, run.sim, &mut *run.link, &step);
        let observed = outputs.after_step(run, &step).map_err(|e| e.to_string());
        if let Err(e) = published.and(observed) {
            status = Some(e);
            break;
        }
        if outputs.stop_requested() {
            break;
        }
        if last_report.elapsed().as_secs_f64() > 0.2 {
            progress(&report(run.sim));
            last_report = Instant::now();
        }
    }
    progress(&report(run.sim));
    summary.wall_seconds = wall.elapsed().as_secs_f64();
    summary.cpu_seconds = cpu_seconds() - cpu0;
    summary.status = status.unwrap_or_else(|| "ok".to_string());
    let mut outcome = finish(run, &mut outputs, summary, last_dt);
    let stale = stale_files(out_dir, started, &outcome.summary.outputs);
    outcome.summary.notes.extend(stale);
    write_summary(out_dir, &outcome.summary)?;
    Ok(outcome)
}

/// Files an earlier run left in `out_dir` (none of this run's `outputs`,
/// its log, summary or bus file, and last written before it `started`): a
/// note naming them, or none. They are left where they are, since they may
/// be all that is left of that run, but an old frame or chart beside the new
/// ones would pass for this run's.
fn stale_files(out_dir: &Path, started: SystemTime, outputs: &[String]) -> Option<String> {
    let ours = [recorder::FILE_NAME, SUMMARY_FILE, protocol::bus::BUS_FILE];
    let mut stale: Vec<String> = std::fs::read_dir(out_dir)
        .ok()?
        .filter_map(|entry| {
            let entry = entry.ok()?;
            let meta = entry.metadata().ok()?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let older = meta.modified().ok()? < started;
            (meta.is_file() && older && !ours.contains(&name.as_str()) && !outputs.contains(&name))
                .then_some(name)
        })
        .collect();
    if stale.is_empty() {
        return None;
    }
    stale.sort();
    const LISTED: usize = 8;
    let more = stale.len().saturating_sub(LISTED);
    stale.truncate(LISTED);
    Some(format!(
        "{} holds files of an earlier run that this run did not write, left as they were: {}{}; \
         remove them or run into a new --out",
        out_dir.display(),
        stale.join(", "),
        if more > 0 {
            format!(" and {more} more")
        } else {
            String::new()
        }
    ))
}

/// The run's summary in its output directory.
pub const SUMMARY_FILE: &str = "summary.json";

/// [`SUMMARY_FILE`] in `out_dir`.
fn write_summary(out_dir: &Path, summary: &Summary) -> Result<()> {
    let path = out_dir.join(SUMMARY_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(summary)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}

/// One step of the solver to at most `t_limit`, the body states of the new
/// time asked for through `link`.
fn step(
    config: &SceneConfig,
    sim: &mut Simulation,
    link: &mut dyn Link,
    t_limit: f64,
) -> Result<StepDone, String> {
    let run = link.run_id().clone();
    let t_now = sim.time;
    let mut provider = |steps: u64, next_time: f64, forces: &[BodyForce]| {
        let request = StepRequest {
            header: Header::new(&run, steps + 1, t_now),
            dt: next_time - t_now,
            next_time,
            forces: forces.to_vec(),
        };
        let received = link.exchange(&request).map_err(|e| e.to_string())?;
        order_states(config, received, next_time)
            .map(|(states, _)| states)
            .map_err(|e| e.to_string())
    };
    let report = sim
        .step_with_bodies(t_limit, &mut provider)
        .map_err(|e| e.to_string())?;
    Ok(StepDone {
        report,
        kinetic_energy: sim.kinetic_energy(),
    })
}

/// The step to the link: the forces on the bodies (when there are any) and the diagnostics.
fn publish(
    config: &SceneConfig,
    sim: &Simulation,
    link: &mut dyn Link,
    step: &StepDone,
) -> Result<(), String> {
    let header = Header::new(link.run_id(), sim.steps, sim.time);
    if !config.bodies.is_empty() {
        let forces = Forces {
            header: header.clone(),
            forces: sim.body_forces.clone(),
        };
        link.forces(&forces).map_err(|e| e.to_string())?;
    }
    link.diagnostics(&Diagnostics {
        header,
        dt: step.report.dt,
        max_speed: step.report.max_speed,
        kinetic_energy: step.kinetic_energy,
        penetrations: sim.last_penetrations as u64,
        divergence_rms: f64::NAN,
        status: STATUS_RUNNING.to_string(),
    })
    .map_err(|e| e.to_string())
}

/// After the last step: the final state, every output, the last message to
/// the log (the final status) and the summary of the run.
fn finish(
    run: &mut RunContext,
    outputs: &mut output::Outputs,
    mut summary: Summary,
    last_dt: f64,
) -> RunOutcome {
    let started = Instant::now();
    run.finite = run
        .sim
        .particles
        .vel
        .iter()
        .all(|v| v[0].is_finite() && v[1].is_finite());
    if run.finite {
        summary.final_state(run.sim);
    }
    // The outputs end with the last particle frame: a failure there is the link's.
    let mut link_failure = outputs
        .finish(run, &mut summary)
        .err()
        .map(|e| e.to_string());
    run.sim.timing.diagnostics += started.elapsed().as_secs_f64();
    let sim = &*run.sim;
    let last = Diagnostics {
        header: Header::new(run.link.run_id(), sim.steps, sim.time),
        dt: last_dt,
        max_speed: sim.max_speed(),
        kinetic_energy: sim.kinetic_energy(),
        penetrations: sim.penetrations() as u64,
        divergence_rms: summary.divergence.rms,
        status: if summary.status == "ok" {
            STATUS_FINISHED.to_string()
        } else {
            summary.status.clone()
        },
    };
    if let Err(e) = run.link.diagnostics(&last) {
        link_failure.get_or_insert(e.to_string());
    }
    summary.coupling = match run.link.finish() {
        Ok(stats) => Some(stats),
        Err(e) => {
            link_failure.get_or_insert(e.to_string());
            None
        }
    };
    if let Some(failure) = link_failure
        && summary.status == "ok"
    {
        summary.status = failure;
    }
    summary.solver(sim);
    summary.outputs = run
        .files
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    let failed_outputs = outputs.failures();
    RunOutcome {
        ok: summary.status == "ok" && failed_outputs.is_empty(),
        summary,
        failed_outputs,
    }
}

/// Ends the log of a run that could not start, with the reason as its status.
fn end_log(link: &mut dyn Link, status: &str) {
    let _ = link.diagnostics(&Diagnostics {
        header: Header::new(link.run_id(), 0, 0.0),
        dt: 0.0,
        max_speed: f64::NAN,
        kinetic_energy: f64::NAN,
        penetrations: 0,
        divergence_rms: f64::NAN,
        status: status.to_string(),
    });
    let _ = link.finish();
}

/// What a run needs before step 1: the references it compares with (a note
/// in `summary` for each that does not exist for the case) and the
/// simulation at t = 0.
fn setup(
    config: &SceneConfig,
    link: &mut dyn Link,
    summary: &mut Summary,
) -> Result<(References, Simulation)> {
    let (references, notes) = references(config)?;
    let sim = start(config, link)?;
    summary.notes = notes;
    Ok((references, sim))
}

/// The references of the comparisons a run of `config` makes, with a note
/// for each comparison that has none for this case.
fn references(config: &SceneConfig) -> Result<(References, Vec<String>)> {
    let (ghia, mut notes) = ghia_reference(config)?;
    let (drag, drag_notes) = output::drag::references(config)?;
    notes.extend(drag_notes);
    let (added_mass, added_mass_notes) = output::oscillation::references(config)?;
    notes.extend(added_mass_notes);
    Ok((
        References {
            ghia,
            drag,
            added_mass,
        },
        notes,
    ))
}

/// Checks, before anything runs, what a run of `config` reads besides its
/// scene: the reference tables of its comparisons and of its bodies (the
/// NACA coefficients, the swimmer kinematics), that its bodies can be
/// sampled, and that they stay in the tank and apart over their paths
/// ([`body_node::SceneBodies::check_placement`]). An error names the table
/// or the body.
pub fn preflight(config: &SceneConfig) -> Result<()> {
    check_memory(config, available_memory())?;
    references(config)?;
    if !config.bodies.is_empty() {
        let bodies = body_node::SceneBodies::new(config).context("sampling the bodies")?;
        bodies
            .check_placement(config)
            .context("placing the bodies in the tank")?;
    }
    Ok(())
}

/// The least peak resident memory a fluid particle costs: the README's
/// speed table measures 0.9–1.3 kB (wcsph) and 1.7–2.5 kB (the projection
/// schemes) at 10 000–160 000 particles, the lower ends at the larger sizes.
fn bytes_per_particle(config: &SceneConfig) -> f64 {
    match config.solver.scheme {
        protocol::config::Scheme::Wcsph => 0.9e3,
        protocol::config::Scheme::IsphFem | protocol::config::Scheme::IsphSph => 1.7e3,
    }
}

/// The memory this machine has free for a run (`MemAvailable` of
/// /proc/meminfo, in bytes); None where it cannot be read.
fn available_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// An error, before anything is allocated, when the scene's particles
/// (the box over dx², the walls aside) would need more memory than
/// `available` bytes: an allocation failure after minutes of setup names
/// nothing.
fn check_memory(config: &SceneConfig, available: Option<f64>) -> Result<()> {
    let Some(available) = available else {
        return Ok(());
    };
    let [w, h] = config.domain.size;
    let dx = config.resolution.dx;
    let particles = w * h / (dx * dx);
    let needed = particles * bytes_per_particle(config);
    if needed > available {
        anyhow::bail!(
            "resolution.dx = {dx}: the {w} × {h} box holds about {particles:.3e} fluid particles, \
             which need at least {:.1} GB ({:.1} kB each on {}), more than the {:.1} GB this \
             machine has available",
            needed / 1e9,
            bytes_per_particle(config) / 1e3,
            config.solver.scheme.name(),
            available / 1e9
        );
    }
    Ok(())
}

/// Ghia et al.'s tables for a single-lid unit cavity (the lid y = 1 moving
/// +x), with a note when they have no column for its Reynolds number.
fn ghia_reference(config: &SceneConfig) -> Result<(Option<GhiaReference>, Vec<String>)> {
    let walls = &config.domain.walls;
    let single_lid = config.is_cavity()
        && walls.top[0] > 0.0
        && walls.top[1] == 0.0
        && [walls.bottom, walls.left, walls.right]
            .iter()
            .all(|w| *w == [0.0, 0.0])
        && config.domain.size == [1.0, 1.0]
        && config.domain.obstacles.is_empty();
    if !single_lid {
        return Ok((None, Vec::new()));
    }
    let data = DataSource::from_env();
    let re = config.fluid.reynolds;
    let reference = GhiaReference::load(&data, re).context("Ghia et al. (1982) reference")?;
    let notes = match reference {
        Some(_) => Vec::new(),
        None => {
            let tabulated: Vec<String> = GhiaReference::tabulated(&data)?
                .iter()
                .map(|re| re.to_string())
                .collect();
            vec![format!(
                "no Ghia et al. (1982) centreline table for Re = {re} (data/ has Re {}): \
                 no centreline errors and no primary-vortex comparison",
                tabulated.join(", ")
            )]
        }
    };
    Ok((reference, notes))
}

/// The simulation at t = 0: the body states of step 0 come through the link.
fn start(config: &SceneConfig, link: &mut dyn Link) -> Result<Simulation> {
    link.run_info(&RunInfo {
        header: Header::new(link.run_id(), 0, 0.0),
        scene: config.scene.clone(),
        config: config.to_toml(),
    })
    .context("publishing the run info")?;
    let (initial, volumes) = if config.bodies.is_empty() {
        (Vec::new(), Vec::new())
    } else {
        let run = link.run_id().clone();
        let request = StepRequest {
            header: Header::new(&run, 0, 0.0),
            dt: 0.0,
            next_time: 0.0,
            forces: config
                .bodies
                .iter()
                .map(|b| BodyForce {
                    body: b.name.clone(),
                    ..BodyForce::default()
                })
                .collect(),
        };
        let received = link
            .exchange(&request)
            .context("getting the initial body states")?;
        order_states(config, received, 0.0).context("the initial body states")?
    };
    Simulation::with_bodies(config.clone(), initial, volumes).context("setting up the scene")
}

/// Runs a scene in this process (bodies from the body-node library, the log
/// written here) under run id `run`, until its end or until `stop` is raised.
pub fn run_standalone(
    config: SceneConfig,
    out_dir: &Path,
    run: RunId,
    progress: &mut dyn FnMut(&Progress),
    stop: &AtomicBool,
) -> Result<RunOutcome> {
    run_local(config, out_dir, progress, stop, |c| {
        LocalLink::new(c, run, out_dir)
    })
}

/// A run in this process through the local link that `link` makes for
/// `config` in `out_dir` (a standalone run, or a replay with
/// [`LocalLink::replaying`]).
pub fn run_local(
    config: SceneConfig,
    out_dir: &Path,
    progress: &mut dyn FnMut(&Progress),
    stop: &AtomicBool,
    link: impl FnOnce(&SceneConfig) -> Result<LocalLink>,
) -> Result<RunOutcome> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("creating output directory {}", out_dir.display()))?;
    let mut link = link(&config)?;
    run_scene(config, out_dir, &mut link, progress, stop)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_too_large_for_the_memory_is_refused_naming_the_spacing() {
        // A short end time: the viscous limit would refuse dx = 10⁻⁴ to t = 10.
        let at = |dx: &str| {
            let sets = [format!("resolution.dx={dx}"), "time.end=0.01".to_string()];
            SceneConfig::load_scene("cavity_re100", &sets).unwrap()
        };
        // 10⁸ particles against 8 GB free; 400 particles fit anywhere.
        let e = check_memory(&at("0.0001"), Some(8e9))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("resolution.dx = 0.0001:") && e.contains("1.000e8"),
            "{e}"
        );
        assert!(check_memory(&at("0.05"), Some(8e9)).is_ok());
        assert!(check_memory(&at("0.0001"), None).is_ok());
    }
}
