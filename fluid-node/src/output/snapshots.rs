//! PNG snapshots of speed, pressure and vorticity (`output.png`): at each of
//! `output.snapshot_times` (`t<time>_<field>.png`), where the run stops
//! exactly, and of the final state (`final_<field>.png`).

use super::observer::{Output, OutputError, RunContext, StepDone};
use super::summary::Summary;
use anyhow::Result;
use pictures::ParticleView;
use pictures::fields::write_field_pngs;
use protocol::config::SceneConfig;
use sph::particles::Kind;
use sph::simulation::Simulation;
use std::path::{Path, PathBuf};

/// The snapshot times still to come, and whether PNGs are drawn at all.
pub struct Snapshots {
    out_dir: PathBuf,
    png: bool,
    /// Sorted snapshot times.
    times: Vec<f64>,
    next: usize,
}

impl Snapshots {
    /// The snapshots of `config`, drawn into `out_dir`.
    pub fn new(config: &SceneConfig, out_dir: &Path) -> Self {
        let mut times = config.output.snapshot_times.clone();
        times.sort_by(f64::total_cmp);
        Self {
            out_dir: out_dir.to_path_buf(),
            png: config.output.png,
            times,
            next: 0,
        }
    }
}

impl Output for Snapshots {
    fn name(&self) -> &'static str {
        "PNG snapshots"
    }

    /// The next snapshot time, even with `output.png` off: the steps are the
    /// same whether the pictures are drawn or not.
    fn next_stop(&self) -> Option<f64> {
        self.times.get(self.next).copied()
    }

    /// The snapshots at t = 0 (the start needs no step to reach them).
    fn start(&mut self, run: &mut RunContext) -> Result<(), OutputError> {
        self.take_due(run)
    }

    fn after_step(&mut self, run: &mut RunContext, _step: &StepDone) -> Result<(), OutputError> {
        self.take_due(run)
    }

    fn finish(&mut self, run: &mut RunContext, _summary: &mut Summary) -> Result<(), OutputError> {
        if run.finite && self.png {
            run.files
                .extend(write_pngs(run.sim, &self.out_dir, "final")?);
        }
        Ok(())
    }
}

impl Snapshots {
    /// Draws the snapshot due now, once for every time it stands for (a time
    /// listed twice, or at the start), and moves on past them all, so that
    /// no step of zero length is asked for to reach a time already reached.
    fn take_due(&mut self, run: &mut RunContext) -> Result<(), OutputError> {
        let due = |t: &f64| run.sim.time >= t - 1e-12;
        let before = self.next;
        while self.times.get(self.next).is_some_and(due) {
            self.next += 1;
        }
        if self.next > before && self.png {
            let stem = protocol::config::snapshot_stem(run.sim.time);
            run.files.extend(write_pngs(run.sim, &self.out_dir, &stem)?);
        }
        Ok(())
    }
}

/// `{stem}_speed.png`, `{stem}_pressure.png`, `{stem}_vorticity.png` of `sim` now.
fn write_pngs(sim: &mut Simulation, out_dir: &Path, stem: &str) -> Result<Vec<PathBuf>> {
    let snapshot = ParticleSnapshot::of(sim);
    write_field_pngs(out_dir, stem, &snapshot.view(sim))
}

/// Fluid positions, velocities, pressures and vorticities, and boundary
/// positions, in id order: what a picture or a VTK frame of the particles shows.
pub struct ParticleSnapshot {
    fluid_pos: Vec<[f64; 2]>,
    vel: Vec<[f64; 2]>,
    p: Vec<f64>,
    omega: Vec<f64>,
    boundary_pos: Vec<[f64; 2]>,
}

impl ParticleSnapshot {
    /// The particles of `sim` now (its vorticity computed here).
    pub fn of(sim: &mut Simulation) -> Self {
        let omega_all = sim.vorticity();
        let p = &sim.particles;
        let mut s = Self {
            fluid_pos: Vec::new(),
            vel: Vec::new(),
            p: Vec::new(),
            omega: Vec::new(),
            boundary_pos: Vec::new(),
        };
        for i in p.id_order() {
            if p.kind[i] == Kind::Fluid {
                s.fluid_pos.push(p.pos[i]);
                s.vel.push(p.vel[i]);
                s.p.push(p.p[i]);
                s.omega.push(omega_all[i]);
            } else {
                s.boundary_pos.push(p.pos[i]);
            }
        }
        s
    }

    /// The snapshot as the pictures and VTK writers take it, drawn in the box of `sim`.
    pub fn view<'a>(&'a self, sim: &Simulation) -> ParticleView<'a> {
        let dx = sim.config.resolution.dx;
        let (lo, hi) = sim.geometry.particle_bounds(dx);
        ParticleView {
            time: sim.time,
            spacing: dx,
            bounds: [lo, hi],
            fluid_positions: &self.fluid_pos,
            velocity: &self.vel,
            pressure: &self.p,
            vorticity: &self.omega,
            boundary_positions: &self.boundary_pos,
        }
    }
}
