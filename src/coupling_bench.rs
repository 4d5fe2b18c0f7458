//! `tisph bench coupling`: what the bus costs. `fish_single` at a few sizes,
//! run over the bus (three processes) and standalone (one process) side by
//! side, alternating, with the particle frames off so that both runs do the
//! same work but the coupling; `coupling.csv` has every run, stdout the
//! medians and the overhead.

use anyhow::{Context, Result, bail};
use std::path::Path;
use std::process::{Command, ExitCode};
use std::time::Instant;

/// The box of `fish_single` (4 × 2), for a particle count → dx.
const FISH_BOX: [f64; 2] = [4.0, 2.0];

/// One run's figures, from its summary.json and the launch's wall time.
struct Row {
    particles: u64,
    steps: u64,
    /// Wall seconds of the fluid node's time loop and outputs.
    wall: f64,
    /// Wall seconds of the whole `tisph run`, process starts included.
    launch: f64,
    cpu: f64,
    round_trip_median_ms: f64,
    round_trip_p90_ms: f64,
    request_bytes: f64,
    states_bytes: f64,
}

fn run_once(dir: &Path, dx: f64, end: f64, standalone: bool) -> Result<Row> {
    let exe = std::env::current_exe()?;
    let mut c = Command::new(exe);
    // On wcsph (its A = 2), as the README's table was measured: its small
    // steps make the most exchanges per second of the run.
    c.args(["run", "fish_single", "--quiet"])
        .args([
            "--set",
            "solver.scheme=wcsph",
            "--set",
            "solver.shifting_coefficient=2",
        ])
        .args(["--set", &format!("resolution.dx={dx}")])
        .args(["--set", &format!("time.end={end}")])
        .args(["--set", "output.png=false", "--set", "output.frames=0"])
        .arg("--out")
        .arg(dir);
    if standalone {
        c.arg("--standalone");
    }
    let started = Instant::now();
    let status = c.status().context("running tisph run")?;
    let launch = started.elapsed().as_secs_f64();
    if !status.success() {
        bail!("tisph run fish_single (dx {dx}) failed: {status}");
    }
    let text = std::fs::read_to_string(dir.join(fluid_node::run::SUMMARY_FILE))?;
    let s: serde_json::Value = serde_json::from_str(&text)?;
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let c = &s["coupling"];
    Ok(Row {
        particles: s["particles"]["fluid"].as_u64().unwrap_or(0),
        steps: s["steps"].as_u64().unwrap_or(0),
        wall: f(&s["wall_seconds"]),
        launch,
        cpu: f(&s["cpu_seconds"]),
        round_trip_median_ms: f(&c["round_trip_ms"]["median"]),
        round_trip_p90_ms: f(&c["round_trip_ms"]["p90"]),
        request_bytes: f(&c["request_bytes"]),
        states_bytes: f(&c["states_bytes"]),
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs the sweep into `out`.
pub fn coupling(sizes: &[usize], end: f64, repeats: usize, out: &Path) -> Result<ExitCode> {
    if !(end.is_finite() && end > 0.0) {
        eprintln!("error: --end {end}: must be a finite time > 0");
        return Ok(ExitCode::from(2));
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut csv = String::from(
        "target,particles,mode,repeat,steps,wall_seconds,launch_seconds,cpu_seconds,round_trip_median_ms,round_trip_p90_ms,request_bytes,states_bytes\n",
    );
    println!(
        "{:>8} {:>6} {:>12} {:>12} {:>9} {:>14} {:>12}",
        "particles",
        "steps",
        "bus wall s",
        "alone wall s",
        "overhead",
        "round trip ms",
        "states bytes"
    );
    for &n in sizes {
        // dx must divide both sides of the box: an even number of particles
        // across the short side (at 141, the nearest to 40 000 particles,
        // wcsph blows up at step 11: measured, not yet understood).
        let across =
            2.0 * (FISH_BOX[1] / (FISH_BOX[0] * FISH_BOX[1] / n as f64).sqrt() / 2.0).round();
        let dx = FISH_BOX[1] / across;
        let mut walls = [Vec::new(), Vec::new()];
        let mut last = None;
        for repeat in 0..repeats {
            for (m, standalone) in [(0, false), (1, true)] {
                let mode = if standalone { "standalone" } else { "bus" };
                let dir = out.join(format!("n{n}_{mode}_{repeat}"));
                let r = run_once(&dir, dx, end, standalone)?;
                csv.push_str(&format!(
                    "{n},{},{mode},{repeat},{},{},{},{},{},{},{},{}\n",
                    r.particles,
                    r.steps,
                    r.wall,
                    r.launch,
                    r.cpu,
                    r.round_trip_median_ms,
                    r.round_trip_p90_ms,
                    r.request_bytes,
                    r.states_bytes
                ));
                walls[m].push(r.wall);
                if !standalone {
                    last = Some(r);
                }
            }
        }
        let (bus, alone) = (median(walls[0].clone()), median(walls[1].clone()));
        let r = last.expect("at least one repeat");
        println!(
            "{:>8} {:>6} {:>12.2} {:>12.2} {:>8.1}% {:>6.3} / {:<6.3} {:>12.0}",
            r.particles,
            r.steps,
            bus,
            alone,
            100.0 * (bus / alone - 1.0),
            r.round_trip_median_ms,
            r.round_trip_p90_ms,
            r.states_bytes
        );
    }
    let path = out.join("coupling.csv");
    std::fs::write(&path, csv).with_context(|| format!("writing {}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(ExitCode::SUCCESS)
}
