//! `tisph bench step`: throughput of the fluid step per scheme and size, with
//! 1 and 2 threads side by side in one run, and the time per phase.

use anyhow::{Context, Result};
use clap::Subcommand;
use fluid_node::run::cpu_seconds;
use protocol::config::SceneConfig;
use serde::Serialize;
use sph::simulation::Simulation;
use sph::timing::PhaseTimes;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Wall time of fish_single over the bus (three processes) against the
    /// standalone run, side by side: coupling.csv.
    Coupling {
        /// Fluid particle counts.
        #[arg(long, value_delimiter = ',', default_value = "10000,40000", value_parser = at_least_one())]
        sizes: Vec<usize>,
        /// Simulated end time of each run.
        #[arg(long, default_value_t = 0.2)]
        end: f64,
        /// Runs per mode and size; the median is reported.
        #[arg(long, default_value_t = 3, value_parser = at_least_one())]
        repeats: usize,
        /// Output directory.
        #[arg(long, default_value = "out/coupling")]
        out: PathBuf,
    },
    /// Which schemes survive where: cavity and fish_single over Reynolds
    /// numbers, classified stable / blow-up / penetration / disordered.
    Stability {
        /// Coarse resolution and Re up to 2500 only.
        #[arg(long)]
        quick: bool,
        /// Output directory for stability.csv and stability.png.
        #[arg(long, default_value = "out/stability")]
        out: PathBuf,
    },
    /// Error against Ghia versus CPU time for every scheme over a ladder of
    /// resolutions: pareto.csv and pareto.png.
    Pareto {
        /// The sweep in under 10 minutes: a coarser ladder, Re = 100 only.
        #[arg(long)]
        quick: bool,
        /// Output directory.
        #[arg(long, default_value = "out/pareto")]
        out: PathBuf,
    },
    /// Particle-steps per second of the cavity step at several sizes.
    Step {
        /// Fluid particle counts (rounded to square lattices).
        #[arg(long, value_delimiter = ',', default_value = "10000,40000,160000", value_parser = at_least_one())]
        sizes: Vec<usize>,
        /// Schemes to measure.
        #[arg(long, value_delimiter = ',', default_value = "wcsph,isph-fem,isph-sph")]
        schemes: Vec<String>,
        /// Thread counts to compare.
        #[arg(long, value_delimiter = ',', default_value = "1,2", value_parser = at_least_one())]
        threads: Vec<usize>,
        /// Repeats per measurement; the median is reported.
        #[arg(long, default_value_t = 3, value_parser = at_least_one())]
        repeats: usize,
        /// Output directory for bench_step.csv and bench_step.json.
        #[arg(long, default_value = "out/bench")]
        out: PathBuf,
    },
}

/// What one configuration measured (medians over the repeats).
struct Measurement {
    wall_per_step: f64,
    cpu_per_step: f64,
    phases: Vec<(&'static str, f64)>,
    fluid: usize,
    peak_bytes: Option<f64>,
}

/// One measured configuration.
#[derive(Debug, Clone, Serialize)]
struct StepMeasurement {
    scheme: String,
    fluid_particles: usize,
    threads: usize,
    steps: u64,
    /// Median wall seconds per step.
    seconds_per_step: f64,
    /// Median CPU seconds per step (all threads of the process).
    cpu_seconds_per_step: f64,
    /// Fluid particle-steps per wall second, divided by the thread count.
    particle_steps_per_second_per_core: f64,
    /// Fluid particle-steps per CPU second (insensitive to other jobs
    /// taking the cores, sensitive to idle threads spinning).
    particle_steps_per_cpu_second: f64,
    /// Peak resident memory of the simulation over its fluid particle count
    /// (Linux: VmHWM reset before the simulation is built); NaN elsewhere.
    peak_bytes_per_particle: f64,
    /// Wall speed-up over the first thread count of the same scheme and size.
    speedup: f64,
    /// Milliseconds per step in each phase (last repeat).
    phase_ms: Vec<(&'static str, f64)>,
}

pub fn run(command: BenchCommand) -> Result<ExitCode> {
    match command {
        BenchCommand::Step {
            sizes,
            schemes,
            threads,
            repeats,
            out,
        } => step(&sizes, &schemes, &threads, repeats, &out),
        BenchCommand::Pareto { quick, out } => pareto(quick, &out),
        BenchCommand::Stability { quick, out } => stability(quick, &out),
        BenchCommand::Coupling {
            sizes,
            end,
            repeats,
            out,
        } => crate::coupling_bench::coupling(&sizes, end, repeats, &out),
    }
}

/// A count given on the command line: 1 or more (0 sizes, threads or
/// repeats would measure nothing, or never end).
fn at_least_one() -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::new().range(1..)
}

/// The cavity scene at `n` fluid particles with `scheme`.
fn cavity(n: usize, scheme: &str) -> Result<SceneConfig> {
    let side = (n as f64).sqrt().round().max(8.0);
    SceneConfig::load_scene(
        "cavity_re100",
        &[
            format!("solver.scheme=\"{scheme}\""),
            format!("resolution.dx={}", 1.0 / side),
        ],
    )
    .context("bench scene from cavity_re100")
}

fn step(
    sizes: &[usize],
    schemes: &[String],
    threads: &[usize],
    repeats: usize,
    out: &PathBuf,
) -> Result<ExitCode> {
    // A scheme the cavity cannot run is an argument error, before any output.
    for scheme in schemes {
        if let Err(e) = cavity(sizes.first().copied().unwrap_or(10_000), scheme) {
            eprintln!("error: --schemes {scheme}: {e:#}");
            return Ok(ExitCode::from(2));
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut rows: Vec<StepMeasurement> = Vec::new();
    println!(
        "{:<10} {:>9} {:>3} {:>7} {:>9} {:>14} {:>13} {:>7} {:>6}  phases (ms/step)",
        "scheme",
        "particles",
        "thr",
        "steps",
        "ms/step",
        "p-steps/s/core",
        "p-steps/CPU-s",
        "speedup",
        "B/part"
    );
    for scheme in schemes {
        for &n in sizes {
            let config = cavity(n, scheme)?;
            // Enough steps for about 2·10⁶ particle-steps, at least 10.
            let steps = ((2.0e6 / n as f64).round() as u64).max(10);
            let mut base: Option<f64> = None;
            for &t in threads {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .context("thread pool")?;
                let m = pool.install(|| -> Result<Measurement> {
                    let rss_before = reset_peak_rss();
                    let mut sim = Simulation::new(config.clone())?;
                    // Spin up: the first steps start the flow and fill caches.
                    for _ in 0..steps.min(20) {
                        sim.step(f64::INFINITY)?;
                    }
                    let mut wall = Vec::with_capacity(repeats);
                    let mut cpu = Vec::with_capacity(repeats);
                    let mut phases = Vec::new();
                    for _ in 0..repeats {
                        sim.timing = PhaseTimes::default();
                        let (start, cpu0) = (Instant::now(), cpu_seconds());
                        for _ in 0..steps {
                            sim.step(f64::INFINITY)?;
                        }
                        cpu.push((cpu_seconds() - cpu0) / steps as f64);
                        wall.push(start.elapsed().as_secs_f64() / steps as f64);
                        phases = sim
                            .timing
                            .entries()
                            .iter()
                            .map(|&(name, t)| (name, t * 1e3 / steps as f64))
                            .collect();
                    }
                    let peak_bytes = rss_before.zip(peak_rss()).map(|(a, b)| b - a);
                    Ok(Measurement {
                        wall_per_step: median(&mut wall),
                        cpu_per_step: median(&mut cpu),
                        phases,
                        fluid: sim.fluid_count(),
                        peak_bytes,
                    })
                })?;
                let (median, fluid) = (m.wall_per_step, m.fluid);
                let speedup = base.map_or(1.0, |b| b / median);
                base.get_or_insert(median);
                let row = StepMeasurement {
                    scheme: scheme.clone(),
                    fluid_particles: fluid,
                    threads: t,
                    steps,
                    seconds_per_step: median,
                    cpu_seconds_per_step: m.cpu_per_step,
                    particle_steps_per_second_per_core: fluid as f64 / median / t as f64,
                    particle_steps_per_cpu_second: fluid as f64 / m.cpu_per_step,
                    peak_bytes_per_particle: m.peak_bytes.map_or(f64::NAN, |b| b / fluid as f64),
                    speedup,
                    phase_ms: m.phases,
                };
                let phases: Vec<String> = row
                    .phase_ms
                    .iter()
                    .filter(|(_, ms)| *ms > 0.0)
                    .map(|(name, ms)| format!("{name} {ms:.2}"))
                    .collect();
                println!(
                    "{:<10} {:>9} {:>3} {:>7} {:>9.3} {:>14.3e} {:>13.3e} {:>7.2} {:>6.0}  {}",
                    row.scheme,
                    row.fluid_particles,
                    row.threads,
                    row.steps,
                    row.seconds_per_step * 1e3,
                    row.particle_steps_per_second_per_core,
                    row.particle_steps_per_cpu_second,
                    row.speedup,
                    row.peak_bytes_per_particle,
                    phases.join(" ")
                );
                rows.push(row);
            }
        }
    }
    let mut csv = String::from(
        "scheme,fluid_particles,threads,steps,seconds_per_step,cpu_seconds_per_step,particle_steps_per_second_per_core,particle_steps_per_cpu_second,speedup,peak_bytes_per_particle",
    );
    for (name, _) in PhaseTimes::default().entries() {
        csv.push_str(&format!(",{name}_ms"));
    }
    csv.push('\n');
    for r in &rows {
        csv.push_str(&format!(
            "{},{},{},{},{:.6e},{:.6e},{:.6e},{:.6e},{:.4},{:.0}",
            r.scheme,
            r.fluid_particles,
            r.threads,
            r.steps,
            r.seconds_per_step,
            r.cpu_seconds_per_step,
            r.particle_steps_per_second_per_core,
            r.particle_steps_per_cpu_second,
            r.speedup,
            r.peak_bytes_per_particle
        ));
        for (_, ms) in &r.phase_ms {
            csv.push_str(&format!(",{ms:.4}"));
        }
        csv.push('\n');
    }
    std::fs::write(out.join("bench_step.csv"), csv)?;
    std::fs::write(
        out.join("bench_step.json"),
        serde_json::to_string_pretty(&rows)? + "\n",
    )?;
    println!("wrote {}", out.join("bench_step.csv").display());
    Ok(ExitCode::SUCCESS)
}

/// Median of a non-empty sample (sorts it).
fn median(samples: &mut [f64]) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

/// A field of /proc/self/status in bytes (Linux; None elsewhere).
fn proc_status_bytes(field: &str) -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    let kb: f64 = line[field.len()..]
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb * 1024.0)
}

/// Resets the peak resident set size to the current one (writing 5 to
/// /proc/self/clear_refs) and returns the current one. With glibc, the free
/// memory of an earlier measurement is first returned to the system
/// (malloc_trim), so that a later one that reuses it still counts it.
fn reset_peak_rss() -> Option<f64> {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only releases free heap pages.
    unsafe {
        libc::malloc_trim(0);
    }
    std::fs::write("/proc/self/clear_refs", "5").ok()?;
    proc_status_bytes("VmRSS:")
}

/// Peak resident set size since the last [`reset_peak_rss`].
fn peak_rss() -> Option<f64> {
    proc_status_bytes("VmHWM:")
}

/// A scheme of the speed–accuracy chart: the config scheme and whether it shifts.
const PARETO_SCHEMES: [(&str, bool); 5] = [
    ("wcsph", false),
    ("isph-sph", false),
    ("isph-sph", true),
    ("isph-fem", false),
    ("isph-fem", true),
];

/// One run of the speed–accuracy sweep.
#[derive(Debug, Clone, Serialize)]
struct ParetoRow {
    scheme: String,
    re: f64,
    dx: f64,
    particles: usize,
    steps: u64,
    cpu_seconds: f64,
    wall_seconds: f64,
    max_err: f64,
    rms_err: f64,
    status: String,
}

fn pareto(quick: bool, out: &std::path::Path) -> Result<ExitCode> {
    use pictures::chart::{AxisScale, ChartSpec, Series, SeriesStyle, write_line_chart};
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let (reynolds, ladder): (&[f64], &[f64]) = if quick {
        (&[100.0], &[1.0 / 20.0, 1.0 / 30.0, 1.0 / 40.0])
    } else {
        (&[100.0, 1000.0], &[1.0 / 25.0, 1.0 / 50.0, 1.0 / 100.0])
    };
    let mut rows = Vec::new();
    for &re in reynolds {
        let base = if re == 100.0 {
            "cavity_re100"
        } else {
            "cavity_re1000"
        };
        for (scheme, shifting) in PARETO_SCHEMES {
            let label = if shifting {
                format!("{scheme}+shift")
            } else {
                scheme.to_string()
            };
            for &dx in ladder {
                let config = SceneConfig::load_scene(
                    base,
                    &[
                        format!("solver.scheme=\"{scheme}\""),
                        format!("solver.shifting={shifting}"),
                        format!("resolution.dx={dx}"),
                        "output.png=false".to_string(),
                    ],
                )?;
                let dir = out.join(format!("{label}_re{re}_n{}", (1.0 / dx).round()));
                let outcome = crate::run_in_process(config, &dir)?;
                let s = outcome.summary;
                let (max_err, rms_err) = s.ghia.map_or((f64::NAN, f64::NAN), |g| {
                    (
                        g.u_max.max(g.v_max),
                        ((g.u_rms.powi(2) + g.v_rms.powi(2)) / 2.0).sqrt(),
                    )
                });
                let row = ParetoRow {
                    scheme: label.clone(),
                    re,
                    dx,
                    particles: s.particles.fluid,
                    steps: s.steps,
                    cpu_seconds: s.cpu_seconds,
                    wall_seconds: s.wall_seconds,
                    max_err: if s.status == "ok" { max_err } else { f64::NAN },
                    rms_err: if s.status == "ok" { rms_err } else { f64::NAN },
                    status: s.status,
                };
                println!(
                    "{:<16} Re {:>5} dx {:.4} {:>6} particles {:>7} steps {:>8.1} CPU-s  max err {:.4}  rms {:.4}  {}",
                    row.scheme,
                    row.re,
                    row.dx,
                    row.particles,
                    row.steps,
                    row.cpu_seconds,
                    row.max_err,
                    row.rms_err,
                    row.status
                );
                rows.push(row);
                // After every run, so that an interrupted sweep keeps what it measured.
                write_pareto_csv(&rows, &out.join("pareto.csv"))?;
            }
        }
    }
    for &re in reynolds {
        let here: Vec<&ParetoRow> = rows
            .iter()
            .filter(|r| r.re == re && r.max_err.is_finite())
            .collect();
        let mut series: Vec<Series> = Vec::new();
        for (scheme, shifting) in PARETO_SCHEMES {
            let label = if shifting {
                format!("{scheme}+shift")
            } else {
                scheme.to_string()
            };
            let points: Vec<(f64, f64)> = here
                .iter()
                .filter(|r| r.scheme == label)
                .map(|r| (r.cpu_seconds, r.max_err))
                .collect();
            if !points.is_empty() {
                series.push(Series::new(label, points, SeriesStyle::LineAndMarkers));
            }
        }
        // Pareto front: runs no other run beats on both CPU time and error.
        let mut front: Vec<(f64, f64)> = here
            .iter()
            .filter(|a| {
                !here.iter().any(|b| {
                    b.cpu_seconds <= a.cpu_seconds
                        && b.max_err <= a.max_err
                        && (b.cpu_seconds < a.cpu_seconds || b.max_err < a.max_err)
                })
            })
            .map(|r| (r.cpu_seconds, r.max_err))
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        series.push(Series::new("Pareto front", front, SeriesStyle::Line));
        let mut spec = ChartSpec::new(
            format!("Lid-driven cavity Re = {re}: max Ghia error vs CPU time"),
            "CPU seconds",
            "max |error| / U (u and v centrelines)",
        );
        spec.x_scale = AxisScale::Log;
        spec.y_scale = AxisScale::Log;
        let stem = if reynolds.len() == 1 {
            "pareto".to_string()
        } else {
            format!("pareto_re{re}")
        };
        write_line_chart(
            &out.join(format!("{stem}.png")),
            &out.join(format!("{stem}_chart.csv")),
            &spec,
            &series,
        )?;
    }
    println!("wrote {}", out.join("pareto.csv").display());
    Ok(ExitCode::SUCCESS)
}

/// `pareto.csv`: one row per run.
fn write_pareto_csv(rows: &[ParetoRow], path: &std::path::Path) -> Result<()> {
    let mut csv =
        String::from("scheme,re,dx,particles,steps,cpu_seconds,wall_seconds,max_err,rms_err\n");
    for r in rows {
        csv.push_str(&format!(
            "{},{},{},{},{},{:.3},{:.3},{:.6},{:.6}\n",
            r.scheme,
            r.re,
            r.dx,
            r.particles,
            r.steps,
            r.cpu_seconds,
            r.wall_seconds,
            r.max_err,
            r.rms_err
        ));
    }
    std::fs::write(path, csv).with_context(|| format!("writing {}", path.display()))
}

/// Particle disorder (RMS of C − 1, see `Simulation::disorder`) above which a
/// run that neither blew up nor penetrated counts as disordered.
const DISORDER_LIMIT: f64 = 0.1;

/// The cavity scene whose settings a run at `re` uses: `cavity_re100` (the
/// thesis's wall treatment, the most accurate at Re 100) below Re 1000, and
/// `cavity_re1000` (wall flux and density-invariant source) from Re 1000 on.
fn cavity_scene(re: f64) -> &'static str {
    if re < 1000.0 {
        "cavity_re100"
    } else {
        "cavity_re1000"
    }
}

fn stability(quick: bool, out: &std::path::Path) -> Result<ExitCode> {
    use pictures::grid::{GridCell, write_cell_grid};
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let reynolds: &[f64] = if quick {
        &[100.0, 1000.0, 2500.0]
    } else {
        &[100.0, 1000.0, 2500.0, 5000.0, 10000.0]
    };
    // (scene, dx, end time) per case; "cavity" runs each Re from its own scene
    // file (see `cavity_scene`).
    let cases: [(&str, f64, f64); 2] = if quick {
        [("cavity", 0.05, 10.0), ("fish_single", 0.04, 2.0)]
    } else {
        [("cavity", 0.02, 20.0), ("fish_single", 0.02, 3.0)]
    };
    // fish_single's A = 6 and body passes are its projection settings (with
    // A = 2 isph-fem+shift blows up at t = 0.56–0.80 for Re ≥ 1000 at
    // dx = 0.02, measured); wcsph keeps the A = 2 it was measured with.
    const FISH_WCSPH_SHIFTING: f64 = 2.0;
    let mut csv = String::from("scheme,scene,re,dx,t_end,status,t_fail,penetrations,disorder\n");
    let mut rows: Vec<String> = Vec::new();
    let mut columns: Vec<String> = Vec::new();
    let mut grid: Vec<Vec<GridCell>> = Vec::new();
    for (scene, _, _) in cases {
        for &re in reynolds {
            columns.push(format!("{scene} Re {re}"));
        }
    }
    for (scheme, shifting) in PARETO_SCHEMES {
        let label = if shifting {
            format!("{scheme}+shift")
        } else {
            scheme.to_string()
        };
        let mut line = Vec::new();
        for (scene, dx, end) in cases {
            for &re in reynolds {
                let scene = if scene == "cavity" {
                    cavity_scene(re)
                } else {
                    scene
                };
                let mut overrides = vec![
                    format!("solver.scheme=\"{scheme}\""),
                    format!("solver.shifting={shifting}"),
                    format!("fluid.reynolds={re}"),
                    format!("resolution.dx={dx}"),
                    format!("time.end={end}"),
                    "output.png=false".to_string(),
                ];
                if scene == "fish_single" && scheme == "wcsph" {
                    overrides.push(format!("solver.shifting_coefficient={FISH_WCSPH_SHIFTING}"));
                }
                let config = SceneConfig::load_scene(scene, &overrides)?;
                let dir = out.join(format!("{label}_{scene}_re{re}"));
                let s = crate::run_in_process(config, &dir)?.summary;
                let (status, t_fail, colour) = if s.status.starts_with("blow-up") {
                    ("blow-up", Some(s.t_end), (214, 96, 77))
                } else if s.status != "ok" {
                    ("failed", Some(s.t_end), (150, 150, 150))
                } else if s.max_penetrations > 0 {
                    ("penetration", None, (244, 165, 130))
                } else if s.disorder > DISORDER_LIMIT {
                    ("disordered", None, (253, 219, 120))
                } else {
                    ("stable", None, (120, 190, 120))
                };
                csv.push_str(&format!(
                    "{label},{scene},{re},{dx},{end},{status},{},{},{:.4}\n",
                    t_fail.map_or(String::new(), |t| format!("{t:.4}")),
                    s.max_penetrations,
                    s.disorder
                ));
                println!(
                    "{label:<16} {scene:<14} Re {re:>6}  {status:<11} {}  disorder {:.3}",
                    t_fail.map_or(String::new(), |t| format!("t_fail {t:.3}")),
                    s.disorder
                );
                line.push(GridCell {
                    label: match t_fail {
                        Some(t) => format!("{status} t={t:.2}"),
                        None => status.to_string(),
                    },
                    colour,
                });
            }
        }
        rows.push(label);
        grid.push(line);
    }
    std::fs::write(out.join("stability.csv"), csv)?;
    write_cell_grid(
        &out.join("stability.png"),
        &format!(
            "Stability map: cavity to t = {}, fish to t = {}, wcsph on the fish shifting with A = {FISH_WCSPH_SHIFTING} (disordered: RMS(C − 1) > {DISORDER_LIMIT})",
            cases[0].2, cases[1].2
        ),
        &rows,
        &columns,
        &grid,
        &[
            ("stable", (120, 190, 120)),
            ("disordered", (253, 219, 120)),
            ("penetration", (244, 165, 130)),
            ("blow-up", (214, 96, 77)),
            ("failed", (150, 150, 150)),
        ],
    )?;
    println!("wrote {}", out.join("stability.csv").display());
    Ok(ExitCode::SUCCESS)
}
