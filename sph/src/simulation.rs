//! The fluid solver: particles, the neighbour structure and one time step of
//! the configured scheme. No I/O: the caller decides what to write.

use crate::bodies::{BodyForce, BodySet, in_any_box};
use crate::error::SimError;
use crate::forces;
use crate::guard;
use crate::kernel::{AnyKernel, Kernel};
use crate::krylov;
use crate::neighbours::CellList;
use crate::operators::{self, Renorm, Walls};
use crate::particles::{Kind, Particles};
use crate::pressure_fem::FemPressure;
use crate::pressure_sph::SphPressure;
use crate::projection::{self, PoissonProjection};
use crate::scene::{self, Geometry};
use crate::shifting;
use crate::start::{self, StartRelaxation};
use crate::timing::{PhaseTimes, lap};
use crate::wcsph::{self, Tait};
use crate::with_kernel;
use protocol::config::{
    DensityCorrection, DensityMethod, InitialFlow, MAX_SPEED_OVER_U, PassSolver, SceneConfig,
    Scheme, WallVelocity,
};
use protocol::state::BodyState;
use rayon::prelude::*;
use sha2::{Digest, Sha256};
use std::f64::consts::PI;
use std::time::Instant;

/// What one step did.
#[derive(Debug, Clone, Copy)]
pub struct StepReport {
    /// Time step taken.
    pub dt: f64,
    /// Largest fluid speed after the step.
    pub max_speed: f64,
}

/// Where the body states at the next time come from: called once per step
/// with (step index n, t_{n+1}, forces of the last completed step).
pub type BodyProvider<'a> =
    dyn FnMut(u64, f64, &[BodyForce]) -> Result<Vec<BodyState>, String> + 'a;

/// Which time integration the scheme uses.
enum Integrator {
    /// Kick–drift–kick leapfrog with the Tait equation of state.
    Wcsph(Tait),
    /// Projection (predictor, Poisson solve, corrector) with a Poisson solver.
    Projection(Box<dyn PoissonProjection>),
}

/// The solver state: the particles of a scene, its bodies and its scheme.
pub struct Simulation {
    /// The scene as configured.
    pub config: SceneConfig,
    /// Box, walls, obstacles.
    pub geometry: Geometry,
    /// All particles, sorted by cell.
    pub particles: Particles,
    /// Smoothing kernel.
    pub kernel: AnyKernel,
    /// Neighbour structure of the current positions.
    pub cells: CellList,
    /// Simulated time.
    pub time: f64,
    /// Steps taken.
    pub steps: u64,
    /// Kinematic viscosity.
    pub nu: f64,
    /// Time per phase, summed over the run.
    pub timing: PhaseTimes,
    /// Fluid particles reflected back by the wall guard, summed over the run.
    pub wall_reflections: u64,
    /// Renormalisation fallbacks to the identity, summed over the run.
    pub renorm_fallbacks: u64,
    /// Steps whose fixed α took its rate from the shortest advective step
    /// ([`SceneConfig::shortest_advective_dt`]), not from their own Δt.
    pub density_rate_floored: u64,
    /// What each step's body passes left, over the first pass's correction
    /// ‖F(0)‖: ‖F(q)‖ of their GMRES, or the correction the last sequential
    /// pass made (1 with one pass).
    pub pass_residuals: Vec<f64>,
    /// Largest number of fluid particles found inside a wall, obstacle or body after any step.
    pub max_penetrations: usize,
    /// Fluid particles inside a wall, obstacle or body after the last step.
    pub last_penetrations: usize,
    /// The moving bodies at the current time.
    pub bodies: BodySet,
    /// Force of the fluid on each body, from the last completed step.
    pub body_forces: Vec<BodyForce>,
    /// What the relaxed start did (`initial.body_relaxation` > 0 with bodies).
    pub start_relaxation: Option<StartRelaxation>,
    integrator: Integrator,
    /// Velocity the boundary particles show to the fluid in the viscous term.
    wall_vel: Vec<[f64; 2]>,
    renorm: Vec<Renorm>,
    scratch: Scratch,
}

/// Per-particle work arrays of the projection step.
#[derive(Default)]
struct Scratch {
    u_old: Vec<[f64; 2]>,
    u_star: Vec<[f64; 2]>,
    visc: Vec<[f64; 2]>,
    div: Vec<f64>,
    grad_p: Vec<[f64; 2]>,
    grad_u: Vec<[f64; 4]>,
    /// ∇C of the shifting at rⁿ.
    grad_c: Vec<[f64; 2]>,
    shift: Vec<[f64; 2]>,
    pressure: Vec<f64>,
    renorm_source: Vec<Renorm>,
    density: Vec<f64>,
    /// α (ρ0 − ρ)/(ρ0 Δt) of the density-invariant term, the divergence a step aims at.
    density_source: Vec<f64>,
    /// `pressure.density_correction = "position"`: the term's displacement
    /// of the fluid particles, and its potential q.
    density_shift: Vec<[f64; 2]>,
    density_q: Vec<f64>,
    p_over_rho2: Vec<f64>,
    /// The passes near the bodies: the velocity of an evaluation and its divergence.
    pass_u: Vec<[f64; 2]>,
    pass_div: Vec<f64>,
}

impl Simulation {
    /// Builds the particles and the solver of a validated scene without bodies.
    pub fn new(config: SceneConfig) -> Result<Self, SimError> {
        Self::with_bodies(config, Vec::new(), Vec::new())
    }

    /// Builds a scene whose bodies start in `initial` (one state per
    /// `config.bodies` entry, in order); `volumes` are the areas each body
    /// particle stands for (their mass is ρ0 times it).
    pub fn with_bodies(
        config: SceneConfig,
        initial: Vec<BodyState>,
        volumes: Vec<Vec<f64>>,
    ) -> Result<Self, SimError> {
        if initial.len() != config.bodies.len() || volumes.len() != initial.len() {
            return Err(SimError::Setup(format!(
                "{} initial body states for {} bodies",
                initial.len(),
                config.bodies.len()
            )));
        }
        // What the schemes cannot run (a periodic FEM grid, a periodic axis
        // under 3 supports, CG without iterations) is the config's to refuse.
        config
            .validate(&format!("scene {:?}", config.scene))
            .map_err(|e| SimError::Setup(e.to_string()))?;
        let dx = config.resolution.dx;
        let kernel = AnyKernel::new(config.solver.kernel, config.smoothing_length());
        let geometry = Geometry::new(&config, kernel.support());
        let mut bodies = BodySet {
            names: config.bodies.iter().map(|b| b.name.clone()).collect(),
            states: initial,
            first_id: Vec::new(),
        };
        bodies.check(&bodies.states).map_err(SimError::Setup)?;
        let body_forces = bodies.zero_forces();
        let mut particles = scene::build_particles(&config, &geometry, &mut bodies);
        for (b, v) in volumes.iter().enumerate() {
            if v.len() != bodies.states[b].positions.len()
                || v.iter().any(|v| v.is_nan() || *v <= 0.0)
            {
                return Err(SimError::Setup(format!(
                    "body {:?}: {} particle volumes for {} particles (all must be > 0)",
                    bodies.names[b],
                    v.len(),
                    bodies.states[b].positions.len()
                )));
            }
            let first = bodies.first_id[b] as usize;
            for (k, v) in v.iter().enumerate() {
                particles.mass[first + k] = config.fluid.density * v;
            }
        }
        let (lo, hi) = geometry.particle_bounds(dx);
        let skin = match config.solver.scheme {
            Scheme::Wcsph => VERLET_SKIN_OVER_DX * dx,
            Scheme::IsphFem | Scheme::IsphSph => 0.0,
        };
        let mut cells = CellList::with_skin(lo, hi, kernel.support(), skin, geometry.period);
        particles.permute(cells.sort_order(&particles.pos));
        let iterations = config.initial.body_relaxation;
        let start_relaxation = if iterations > 0 && !bodies.is_empty() {
            let relaxed = with_kernel!(kernel, |k| {
                let rho = lattice_density(&k, dx, config.fluid.density);
                start::relax_near_bodies(
                    &k,
                    &geometry,
                    &mut cells,
                    &mut particles,
                    &bodies,
                    dx,
                    rho,
                    iterations,
                )
            });
            Some(relaxed.map_err(SimError::Setup)?)
        } else {
            None
        };
        list_pairs(
            &mut cells,
            &particles.pos,
            kernel,
            weighs_pairs(config.solver.scheme),
        );
        let nu = config.fluid.viscosity();
        let integrator = match config.solver.scheme {
            Scheme::Wcsph => {
                let c0 = config.solver.sound_speed_factor
                    * config.fluid.velocity_scale.max(config.max_wall_speed());
                let rho0 = config.fluid.density;
                Integrator::Wcsph(Tait {
                    rho0,
                    c0,
                    background: config.solver.background_pressure * rho0 * c0 * c0,
                })
            }
            Scheme::IsphFem => {
                Integrator::Projection(Box::new(FemPressure::new(&config, &geometry)?))
            }
            Scheme::IsphSph => {
                Integrator::Projection(Box::new(SphPressure::new(&config, &geometry)))
            }
        };
        let n = particles.len();
        let mut sim = Self {
            geometry,
            particles,
            kernel,
            cells,
            time: 0.0,
            steps: 0,
            nu,
            timing: PhaseTimes::default(),
            wall_reflections: 0,
            renorm_fallbacks: 0,
            density_rate_floored: 0,
            pass_residuals: Vec::new(),
            max_penetrations: 0,
            last_penetrations: 0,
            bodies,
            body_forces,
            integrator,
            wall_vel: vec![[0.0; 2]; n],
            renorm: vec![operators::IDENTITY; n],
            scratch: Scratch::default(),
            start_relaxation,
            config,
        };
        sim.initialise();
        Ok(sim)
    }

    /// Initial pressure and the first rates (leapfrog needs a⁰).
    fn initialise(&mut self) {
        if let Integrator::Wcsph(eos) = &self.integrator {
            let eos = *eos;
            if self.config.initial.flow == InitialFlow::TaylorGreen {
                // Exact Taylor–Green pressure (data/formulas.md §1), density from the EOS.
                let u0 = self.config.fluid.velocity_scale;
                let rho0 = self.config.fluid.density;
                let l = self.geometry.size;
                let dx = self.config.resolution.dx;
                for i in 0..self.particles.len() {
                    let [x, y] = self.particles.pos[i];
                    let p = -0.25
                        * rho0
                        * u0
                        * u0
                        * ((4.0 * PI * x / l[0]).cos() + (4.0 * PI * y / l[1]).cos());
                    self.particles.p[i] = p + eos.background;
                    self.particles.rho[i] = eos.density(p + eos.background);
                    // Mass follows density on the lattice, so that the kernel
                    // density Σ m W agrees with ρ and a background pressure cancels.
                    self.particles.mass[i] = self.particles.rho[i] * dx * dx;
                }
            } else {
                wcsph::equation_of_state(&eos, &mut self.particles);
            }
            self.wcsph_rates(&eos, &mut Instant::now());
        }
    }

    /// Number of fluid particles.
    pub fn fluid_count(&self) -> usize {
        self.particles.fluid_count()
    }

    /// Number of boundary (wall and obstacle) particles.
    pub fn boundary_count(&self) -> usize {
        self.particles.len() - self.fluid_count()
    }

    /// Advances one step, at most to `t_limit` (a scene without bodies).
    pub fn step(&mut self, t_limit: f64) -> Result<StepReport, SimError> {
        self.step_with_bodies(t_limit, &mut |_, _, _| {
            Err("this scene has bodies: step it with step_with_bodies".to_string())
        })
    }

    /// Advances one step, at most to `t_limit`, taking the body states at the
    /// new time from `bodies` (not called when the scene has none).
    pub fn step_with_bodies(
        &mut self,
        t_limit: f64,
        bodies: &mut BodyProvider,
    ) -> Result<StepReport, SimError> {
        let report = match &self.integrator {
            Integrator::Wcsph(eos) => {
                let eos = *eos;
                self.wcsph_step(&eos, t_limit, bodies)?
            }
            Integrator::Projection(_) => self.projection_step(t_limit, bodies)?,
        };
        self.steps += 1;
        self.last_penetrations = self.penetrations();
        self.max_penetrations = self.max_penetrations.max(self.last_penetrations);
        let limit = MAX_SPEED_OVER_U * self.velocity_scale();
        if !report.max_speed.is_finite() || report.max_speed > limit {
            return Err(SimError::BlowUp {
                time: self.time,
                step: self.steps,
                what: format!(
                    "max fluid speed {:.4e} (limit {MAX_SPEED_OVER_U} U = {limit:.4e})",
                    report.max_speed
                ),
            });
        }
        Ok(report)
    }

    /// U of the scene: the larger of the configured scale and the fastest wall.
    pub fn velocity_scale(&self) -> f64 {
        self.config.velocity_scale()
    }

    /// Largest fluid speed.
    pub fn max_speed(&self) -> f64 {
        self.largest_fluid_norm(&self.particles.vel)
    }

    /// Largest |v_i| over the fluid particles, as the square root of the
    /// largest |v_i|² (the same number as the largest root: one square root,
    /// not a `hypot` per particle). NaN if any is NaN, so that the blow-up
    /// check sees it (`f64::max` would drop it).
    fn largest_fluid_norm(&self, v: &[[f64; 2]]) -> f64 {
        v.par_iter()
            .zip(self.particles.kind.par_iter())
            .filter(|(_, kind)| **kind == Kind::Fluid)
            .map(|(v, _)| v[0] * v[0] + v[1] * v[1])
            .reduce(
                || 0.0,
                |a, b| {
                    if a.is_nan() || b.is_nan() {
                        f64::NAN
                    } else {
                        a.max(b)
                    }
                },
            )
            .sqrt()
    }

    /// Largest speed of a body particle.
    fn max_body_speed(&self) -> f64 {
        self.bodies
            .states
            .iter()
            .flat_map(|s| &s.velocities)
            .map(|v| v[0].hypot(v[1]))
            .fold(0.0, f64::max)
    }

    fn max_acceleration(&self) -> f64 {
        self.largest_fluid_norm(&self.particles.acc)
    }

    /// Δt = min(C h/u_max, 0.125 h²/ν, 0.25 √(h/|a|max)) [, C h/c0 for WCSPH].
    /// The step to take towards `t_limit`: the stability limits' step,
    /// or what is left to `t_limit` when that is less than 1.5 of it
    /// (the second value is the limits' own step either way).
    fn time_step(&self, t_limit: f64) -> (f64, f64) {
        let s = &self.config.solver;
        let h = self.kernel.h();
        let u_max = self
            .max_speed()
            .max(self.config.max_wall_speed())
            .max(self.max_body_speed());
        let u_ref = if u_max > 0.0 {
            u_max
        } else {
            self.velocity_scale()
        };
        let mut dt = (s.cfl * h / u_ref).min(self.config.viscous_dt_limit());
        let a_max = self.max_acceleration();
        if a_max > 0.0 {
            dt = dt.min(s.force_dt_factor * (h / a_max).sqrt());
        }
        if let Integrator::Wcsph(eos) = &self.integrator {
            dt = dt.min(s.cfl * h / (eos.c0 + u_max));
        }
        if self.config.time.dt_max > 0.0 {
            dt = dt.min(self.config.time.dt_max);
        }
        let remaining = t_limit - self.time;
        if remaining < 1.5 * dt {
            (remaining.max(0.0), dt)
        } else {
            (dt, dt)
        }
    }

    /// Re-bins the particles so that neighbour queries see the current positions.
    pub fn refresh_neighbours(&mut self) {
        self.sort();
    }

    /// Re-bins and re-sorts the particles by cell unless the binning holds,
    /// and lists their neighbours, weighed as the scheme's step needs.
    fn sort(&mut self) {
        self.sort_with(weighs_pairs(self.config.solver.scheme));
    }

    /// [`Self::sort`] with the pairs weighed whatever the scheme, for the
    /// operators that read F (outputs between steps).
    fn sort_weighed(&mut self) {
        self.sort_with(true);
    }

    fn sort_with(&mut self, weighed: bool) {
        if !self.cells.binning_holds(&self.particles.pos) {
            self.particles
                .permute(self.cells.sort_order(&self.particles.pos));
        }
        list_pairs(&mut self.cells, &self.particles.pos, self.kernel, weighed);
    }

    fn wcsph_rates(&mut self, eos: &Tait, clock: &mut Instant) {
        let cfg = &self.config;
        let body_force = cfg.fluid.body_force;
        let adami = cfg.solver.wall_velocity == WallVelocity::Adami;
        with_kernel!(self.kernel, |k| {
            if cfg.solver.density == DensityMethod::Summation {
                let mut rho = std::mem::take(&mut self.particles.rho);
                operators::summation_density(&k, &self.cells, &self.particles, &mut rho);
                self.particles.rho = rho;
            }
            wcsph::equation_of_state(eos, &mut self.particles);
            let wall_p = &mut self.scratch.pressure;
            wall_p.resize(self.particles.len(), 0.0);
            operators::wall_extrapolation(
                &k,
                &self.cells,
                &self.particles,
                adami,
                body_force,
                &mut self.wall_vel,
                Some(wall_p),
            );
            std::mem::swap(&mut self.particles.p, wall_p);
            let kind = &self.particles.kind;
            self.particles
                .rho
                .par_iter_mut()
                .zip(self.particles.p.par_iter())
                .enumerate()
                .for_each(|(i, (rho, &p))| {
                    if kind[i] != Kind::Fluid {
                        *rho = eos.density(p);
                    }
                });
            lap(clock, &mut self.timing.density);
            let delta_h_c0 = cfg.solver.delta_sph * k.h() * eos.c0;
            wcsph::rates(
                &k,
                &self.cells,
                &mut self.particles,
                &self.wall_vel,
                self.nu,
                body_force,
                delta_h_c0,
                &mut self.scratch.p_over_rho2,
            );
            lap(clock, &mut self.timing.forces);
        });
    }

    /// Kick–drift–kick leapfrog (thesis Appendix C, velocity Verlet form).
    fn wcsph_step(
        &mut self,
        eos: &Tait,
        t_limit: f64,
        bodies: &mut BodyProvider,
    ) -> Result<StepReport, SimError> {
        let mut clock = Instant::now();
        let (dt, _) = self.time_step(t_limit);
        let next = self.next_body_states(dt, bodies)?;
        let continuity = self.config.solver.density == DensityMethod::Continuity;
        self.kick(0.5 * dt, continuity);
        self.drift(dt);
        if let Some(states) = next {
            self.apply_body_states(states);
        }
        lap(&mut clock, &mut self.timing.integration);
        self.sort();
        lap(&mut clock, &mut self.timing.neighbours);
        self.wcsph_rates(eos, &mut clock);
        self.kick(0.5 * dt, continuity);
        lap(&mut clock, &mut self.timing.integration);
        self.compute_body_forces();
        lap(&mut clock, &mut self.timing.body_forces);
        self.time += dt;
        Ok(StepReport {
            dt,
            max_speed: self.max_speed(),
        })
    }

    /// Body states at t + dt from the provider, checked against the bodies.
    fn next_body_states(
        &mut self,
        dt: f64,
        provider: &mut BodyProvider,
    ) -> Result<Option<Vec<BodyState>>, SimError> {
        if self.bodies.is_empty() {
            return Ok(None);
        }
        let next_time = self.time + dt;
        let states = provider(self.steps, next_time, &self.body_forces).map_err(|what| {
            SimError::Bodies {
                time: self.time,
                what,
            }
        })?;
        self.bodies
            .check(&states)
            .map_err(|what| SimError::Bodies {
                time: self.time,
                what,
            })?;
        Ok(Some(states))
    }

    /// Moves the body particles to new states and guards the fluid against them.
    fn apply_body_states(&mut self, states: Vec<BodyState>) {
        let bodies = &self.bodies;
        let p = &mut self.particles;
        let (kind, id) = (&p.kind, &p.id);
        p.pos
            .par_iter_mut()
            .zip(p.vel.par_iter_mut())
            .enumerate()
            .for_each(|(i, (x, v))| {
                if kind[i] == Kind::Body
                    && let Some((b, k)) = bodies.owner(id[i])
                {
                    *x = states[b].positions[k];
                    *v = states[b].velocities[k];
                }
            });
        self.bodies.states = states;
        self.guard_bodies();
    }

    /// The thesis's repulsion for moving objects (§4.0.9), [`guard::push_out_of_bodies`].
    fn guard_bodies(&mut self) {
        if self.bodies.is_empty() {
            return;
        }
        let dx = self.config.resolution.dx;
        self.wall_reflections += guard::push_out_of_bodies(&self.bodies, &mut self.particles, dx);
    }

    /// Force, torque and power of the fluid on each body (the `forces` module).
    fn compute_body_forces(&mut self) {
        if self.bodies.is_empty() {
            return;
        }
        let dx = self.config.resolution.dx;
        let input = forces::ForceInput {
            cells: &self.cells,
            particles: &self.particles,
            bodies: &self.bodies,
            wall_velocity: &self.wall_vel,
            nu: self.nu,
            dx,
        };
        let integrator = &self.integrator;
        let field = |x: [f64; 2]| match integrator {
            Integrator::Projection(solver) => solver.pressure_at(x),
            Integrator::Wcsph(_) => None,
        };
        self.body_forces = with_kernel!(self.kernel, |k| forces::body_forces(&k, &input, &field));
    }

    fn kick(&mut self, half_dt: f64, continuity: bool) {
        let p = &mut self.particles;
        let kind = &p.kind;
        p.vel
            .par_iter_mut()
            .zip(p.rho.par_iter_mut())
            .zip(p.acc.par_iter().zip(p.drho.par_iter()))
            .enumerate()
            .for_each(|(i, ((v, rho), (a, d)))| {
                if kind[i] == Kind::Fluid {
                    v[0] += half_dt * a[0];
                    v[1] += half_dt * a[1];
                    if continuity {
                        *rho += half_dt * d;
                    }
                }
            });
    }

    fn drift(&mut self, dt: f64) {
        let p = &mut self.particles;
        let kind = &p.kind;
        let vel = &p.vel;
        p.pos.par_iter_mut().enumerate().for_each(|(i, x)| {
            if kind[i] == Kind::Fluid {
                x[0] += dt * vel[i][0];
                x[1] += dt * vel[i][1];
            }
        });
        self.guard_and_wrap();
    }

    /// Wraps periodic coordinates and reflects fluid particles that crossed a
    /// wall or entered an obstacle ([`guard::reflect_at_walls`]).
    fn guard_and_wrap(&mut self) {
        self.wall_reflections += guard::reflect_at_walls(&self.geometry, &mut self.particles);
    }

    /// One projection step (DESIGN §2, Cummins & Rudman 1999):
    /// predictor, divergence, Poisson solve, corrector, position update.
    fn projection_step(
        &mut self,
        t_limit: f64,
        bodies: &mut BodyProvider,
    ) -> Result<StepReport, SimError> {
        let mut clock = Instant::now();
        self.sort();
        lap(&mut clock, &mut self.timing.neighbours);
        let n = self.particles.len();
        let s = &mut self.scratch;
        for v in [
            &mut s.u_old,
            &mut s.u_star,
            &mut s.visc,
            &mut s.grad_p,
            &mut s.shift,
        ] {
            v.resize(n, [0.0; 2]);
        }
        s.div.resize(n, 0.0);
        s.pressure.resize(n, 0.0);
        s.grad_u.resize(n, [0.0; 4]);
        let kernel = self.kernel;
        let adami = self.config.solver.wall_velocity == WallVelocity::Adami;
        let body_force = self.config.fluid.body_force;
        let shifting = self.config.solver.shifting;
        with_kernel!(kernel, |k| {
            // B_i at rⁿ, and with shifting ∇C_i in the same pass (both
            // depend on rⁿ alone; the shift itself waits for u^{n+1}).
            let fallbacks = if shifting {
                let s = &mut self.scratch;
                s.grad_c.resize(n, [0.0; 2]);
                shifting::renormalisation_and_concentration(
                    &k,
                    &self.cells,
                    &self.particles,
                    self.config.resolution.dx,
                    &mut self.renorm,
                    &mut s.grad_c,
                )
            } else {
                operators::renormalisation(&self.cells, &self.particles, &mut self.renorm)
            };
            self.renorm_fallbacks += fallbacks as u64;
            lap(&mut clock, &mut self.timing.renormalisation);
            operators::wall_extrapolation(
                &k,
                &self.cells,
                &self.particles,
                adami,
                body_force,
                &mut self.wall_vel,
                None,
            );
            lap(&mut clock, &mut self.timing.density);
        });
        let (dt, free_dt) = self.time_step(t_limit);
        let next = self.next_body_states(dt, bodies)?;
        let walls = match &self.integrator {
            Integrator::Projection(solver) => solver.divergence_walls(),
            Integrator::Wcsph(_) => Walls::Included,
        };
        with_kernel!(kernel, |k| {
            // 1. Predictor: u* = uⁿ + Δt (ν∇²uⁿ + g) (thesis eq. 3.0.18).
            operators::viscous_acceleration(
                &k,
                &self.cells,
                &self.particles,
                &self.wall_vel,
                self.nu,
                &mut self.scratch.visc,
            );
            // Body particles take their velocity at t_{n+1}, so that the
            // projection answers the body's motion of this step, not the last.
            let s = &mut self.scratch;
            let p = &self.particles;
            let bodies = &self.bodies;
            let next = next.as_deref();
            s.u_old.copy_from_slice(&p.vel);
            s.u_star.par_iter_mut().enumerate().for_each(|(i, us)| {
                let u = p.vel[i];
                *us = match p.kind[i] {
                    Kind::Fluid => {
                        let a = s.visc[i];
                        [
                            u[0] + dt * (a[0] + body_force[0]),
                            u[1] + dt * (a[1] + body_force[1]),
                        ]
                    }
                    Kind::Body => match (next, bodies.owner(p.id[i])) {
                        (Some(states), Some((b, k))) => states[b].velocities[k],
                        _ => u,
                    },
                    Kind::Wall | Kind::Obstacle => u,
                };
            });
            lap(&mut clock, &mut self.timing.forces);
            // 2. Source: renormalised ∇·u* (thesis eq. 3.0.22), one-sided at the
            // walls when the Poisson solver imposes the wall flux itself.
            match walls {
                Walls::Included => {
                    operators::divergence(&self.cells, p, &s.u_star, &self.renorm, &mut s.div)
                }
                Walls::Excluded => {
                    s.renorm_source.resize(n, operators::IDENTITY);
                    self.renorm_fallbacks += operators::renormalisation_over(
                        &self.cells,
                        p,
                        Walls::Excluded,
                        &mut s.renorm_source,
                    ) as u64;
                    operators::divergence_over(
                        &self.cells,
                        p,
                        &s.u_star,
                        &s.renorm_source,
                        Walls::Excluded,
                        &mut s.div,
                    );
                }
            }
            // 2b. Density-invariant term (Asai et al. 2012): ∇·u* + α (ρ0 − ρ)/(ρ0 Δt),
            // α/Δt = 1/τ when the scene gives a relaxation time τ. A step cut
            // short to land on an output time or the end keeps the rate of a
            // whole step: with α/Δt of its own Δt, a step of 10⁻⁴ in a run of
            // 0.2 corrected the density 2 000 times as hard and blew up. Nor
            // is α taken per step shorter than any advective step (a viscous
            // or force limit's): at Re 0.3 the oscillating cylinder's step of
            // 0.0013 threw its fluid to 31 U at step 1.
            let pressure = &self.config.pressure;
            let whole = dt.max(free_dt);
            let rate =
                pressure.density_relaxation_rate(whole.max(self.config.shortest_advective_dt()));
            if rate < pressure.density_relaxation_rate(whole) {
                self.density_rate_floored += 1;
            }
            if rate > 0.0 {
                s.density.resize(n, 0.0);
                operators::summation_density(&k, &self.cells, p, &mut s.density);
                let rho0 =
                    lattice_density(&k, self.config.resolution.dx, self.config.fluid.density);
                s.density_source.clear();
                s.density_source.resize(n, 0.0);
                operators::add_density_invariant_source(
                    p,
                    &s.density,
                    rho0,
                    rate,
                    &mut s.density_source,
                );
                if pressure.density_correction == DensityCorrection::Velocity {
                    for (d, source) in s.div.iter_mut().zip(&s.density_source) {
                        *d += source;
                    }
                }
            } else {
                s.density_source.clear();
            }
            lap(&mut clock, &mut self.timing.divergence);
        });
        // 3–5. Poisson solve and ∇p at the particles.
        let Integrator::Projection(solver) = &mut self.integrator else {
            unreachable!("projection_step runs only for projection schemes")
        };
        let input = projection::ProjectionInput {
            kernel,
            cells: &self.cells,
            particles: &self.particles,
            renorm: &self.renorm,
            u_star: &self.scratch.u_star,
            rho0: self.config.fluid.density,
        };
        solver
            .solve(
                &input,
                &self.scratch.div,
                dt,
                &mut self.scratch.grad_p,
                &mut self.scratch.pressure,
                &mut self.timing,
            )
            .map_err(|what| SimError::Pressure {
                time: self.time,
                what,
            })?;
        std::mem::swap(&mut self.particles.p, &mut self.scratch.pressure);
        clock = Instant::now();
        // 6. Corrector u^{n+1} = u* − Δt/ρ ∇p (thesis eq. 3.0.19).
        let rho0 = self.config.fluid.density;
        let s = &self.scratch;
        correct_fluid(
            &mut self.particles,
            Some(&s.u_star),
            &s.grad_p,
            &s.u_old,
            dt,
            rho0,
        );
        lap(&mut clock, &mut self.timing.integration);
        // 6b. Passes near the bodies (`pressure.body_passes`), all within the
        // same boxes: the bodies do not move within the step.
        if self.config.pressure.body_passes > 0 && !self.bodies.is_empty() {
            let region = self
                .bodies
                .bounds(BODY_PASS_REACH_OVER_DX * self.config.resolution.dx);
            match self.config.pressure.body_pass_solver {
                PassSolver::Gmres => self.body_passes_gmres(dt, walls, &region)?,
                PassSolver::Sequential => self.body_passes_sequential(dt, walls, &region)?,
            }
        }
        clock = Instant::now();
        self.compute_body_forces();
        lap(&mut clock, &mut self.timing.body_forces);
        // 6c. The density term as a displacement (`pressure.density_correction
        // = "position"`): δr = −Δt² ∇q/ρ0, its own solve, after the force, so
        // that neither the velocity nor the body's force carry it.
        let displace = self.config.pressure.density_correction == DensityCorrection::Position
            && !self.scratch.density_source.is_empty();
        if displace {
            let Integrator::Projection(solver) = &mut self.integrator else {
                unreachable!("projection_step runs only for projection schemes")
            };
            let s = &mut self.scratch;
            s.density_shift.resize(n, [0.0; 2]);
            s.density_q.resize(n, 0.0);
            let input = projection::ProjectionInput {
                kernel,
                cells: &self.cells,
                particles: &self.particles,
                renorm: &self.renorm,
                u_star: &s.u_star,
                rho0,
            };
            solver
                .solve_displacement(
                    &input,
                    &s.density_source,
                    dt,
                    &mut s.density_shift,
                    &mut s.density_q,
                    &mut self.timing,
                )
                .map_err(|what| SimError::Pressure {
                    time: self.time,
                    what,
                })?;
            // The solve's phases are in its own timers.
            clock = Instant::now();
            let scale = -dt * dt / rho0;
            s.density_shift.par_iter_mut().for_each(|g| {
                g[0] *= scale;
                g[1] *= scale;
            });
            lap(&mut clock, &mut self.timing.integration);
        }
        // 7. Optional Fickian shifting (Lind et al. 2012), evaluated at rⁿ.
        if shifting {
            let s = &mut self.scratch;
            with_kernel!(self.kernel, |k| shifting::shift_particles(
                &k,
                &self.cells,
                &mut self.particles,
                &self.renorm,
                &s.grad_c,
                &shifting::Shifting {
                    dx: self.config.resolution.dx,
                    coefficient: self.config.solver.shifting_coefficient,
                    dt,
                },
                &mut s.grad_u,
                &mut s.shift,
            ));
            lap(&mut clock, &mut self.timing.shifting);
        }
        // r^{n+1} = rⁿ + Δt (uⁿ + u^{n+1})/2 (+ δr).
        {
            let s = &self.scratch;
            let p = &mut self.particles;
            let kind = &p.kind;
            let vel = &p.vel;
            p.pos.par_iter_mut().enumerate().for_each(|(i, x)| {
                if kind[i] != Kind::Fluid {
                    return;
                }
                let (uo, un) = (s.u_old[i], vel[i]);
                x[0] += 0.5 * dt * (uo[0] + un[0]);
                x[1] += 0.5 * dt * (uo[1] + un[1]);
                if shifting {
                    x[0] += s.shift[i][0];
                    x[1] += s.shift[i][1];
                }
                if displace {
                    x[0] += s.density_shift[i][0];
                    x[1] += s.density_shift[i][1];
                }
            });
        }
        self.guard_and_wrap();
        if let Some(states) = next {
            self.apply_body_states(states);
        }
        lap(&mut clock, &mut self.timing.integration);
        self.time += dt;
        Ok(StepReport {
            dt,
            max_speed: self.max_speed(),
        })
    }

    /// The pass operator at a fluid velocity `u` (None: the fluid's own;
    /// body and wall particles at u*): the divergence near the bodies less
    /// the density target, solved near them; returns ∇p and p of that pass
    /// at the particles. The particles are not changed; the solver keeps the
    /// pass's field.
    fn pass_evaluation(
        &mut self,
        dt: f64,
        walls: Walls,
        region: &[[[f64; 2]; 2]],
        u: Option<&[[f64; 2]]>,
    ) -> Result<(Vec<[f64; 2]>, Vec<f64>), SimError> {
        let n = self.particles.len();
        let s = &mut self.scratch;
        s.pass_u.resize(n, [0.0; 2]);
        s.pass_div.resize(n, 0.0);
        let p = &self.particles;
        s.pass_u.par_iter_mut().enumerate().for_each(|(i, v)| {
            *v = if p.kind[i] == Kind::Fluid {
                u.map_or(p.vel[i], |u| u[i])
            } else {
                s.u_star[i]
            };
        });
        let renorm = match walls {
            Walls::Included => &self.renorm,
            Walls::Excluded => &s.renorm_source,
        };
        let near = |i: usize| in_any_box(region, p.pos[i]);
        let mut clock = Instant::now();
        operators::divergence_where(
            &self.cells,
            p,
            &s.pass_u,
            renorm,
            walls,
            near,
            &mut s.pass_div,
        );
        // In the positions, the density term has no part in the velocity.
        let target: &[f64] = match self.config.pressure.density_correction {
            DensityCorrection::Velocity => &s.density_source,
            DensityCorrection::Position => &[],
        };
        s.pass_div.par_iter_mut().enumerate().for_each(|(i, d)| {
            if let Some(source) = target.get(i).filter(|_| near(i)) {
                *d += source;
            }
        });
        lap(&mut clock, &mut self.timing.divergence);
        let Integrator::Projection(solver) = &mut self.integrator else {
            unreachable!("body passes run only for projection schemes")
        };
        let input = projection::ProjectionInput {
            kernel: self.kernel,
            cells: &self.cells,
            particles: p,
            renorm: &self.renorm,
            u_star: &s.pass_u,
            rho0: self.config.fluid.density,
        };
        let mut grad = vec![[0.0; 2]; n];
        let mut pressure = vec![0.0; n];
        solver
            .solve_near(
                &input,
                &s.pass_div,
                dt,
                region,
                &mut grad,
                &mut pressure,
                &mut self.timing,
            )
            .map_err(|what| SimError::Pressure {
                time: self.time,
                what,
            })?;
        Ok((grad, pressure))
    }

    /// The passes near the bodies (`pressure.body_passes` evaluations of the
    /// pass operator, DESIGN §2 and README "Bodies in the step"): F(q) is the
    /// correction −Δt/ρ ∇ of the pressure one more pass would add once the
    /// pressure q is applied; GMRES ([`krylov::gmres_weights`]) takes the q
    /// among the passes' span that leaves the least of it (in the norm of the
    /// velocity correction over the fluid particles) and applies it once:
    /// fluid velocity, particle pressure and the solver's step field.
    fn body_passes_gmres(
        &mut self,
        dt: f64,
        walls: Walls,
        region: &[[[f64; 2]; 2]],
    ) -> Result<(), SimError> {
        let rho0 = self.config.fluid.density;
        let u0 = self.particles.vel.clone();
        let fluid = self.particles.fluid_mask();
        let dot = |a: &[[f64; 2]], b: &[[f64; 2]]| fluid_dot(a, b, &fluid);
        // ∇p and p of each evaluation, in order.
        let mut grads: Vec<Vec<[f64; 2]>> = Vec::new();
        let mut pressures: Vec<Vec<f64>> = Vec::new();
        let combine = |grads: &[Vec<[f64; 2]>], c: &[f64], i: usize| -> [f64; 2] {
            let mut g = [0.0; 2];
            for (cj, gj) in c.iter().zip(grads) {
                g[0] += cj * gj[i][0];
                g[1] += cj * gj[i][1];
            }
            g
        };
        let (weights, residual) =
            krylov::gmres_weights(self.config.pressure.body_passes, |c: &[f64]| {
                let u: Vec<[f64; 2]> = (0..u0.len())
                    .into_par_iter()
                    .map(|i| {
                        let g = combine(&grads, c, i);
                        [u0[i][0] - dt / rho0 * g[0], u0[i][1] - dt / rho0 * g[1]]
                    })
                    .collect();
                let (g, p) = self.pass_evaluation(dt, walls, region, Some(&u))?;
                let row: Vec<f64> = grads.iter().chain([&g]).map(|e| dot(e, &g)).collect();
                grads.push(g);
                pressures.push(p);
                Ok(row)
            })?;
        self.pass_residuals.push(residual);
        let clock = &mut Instant::now();
        let weights = &weights[..grads.len()];
        let grad: Vec<[f64; 2]> = (0..u0.len())
            .into_par_iter()
            .map(|i| combine(&grads, weights, i))
            .collect();
        let p = &mut self.particles;
        p.p.par_iter_mut().enumerate().for_each(|(i, pressure)| {
            *pressure += weights
                .iter()
                .zip(&pressures)
                .map(|(w, pj)| w * pj[i])
                .sum::<f64>();
        });
        correct_fluid(p, Some(&u0), &grad, &self.scratch.u_old, dt, rho0);
        if let Integrator::Projection(solver) = &mut self.integrator {
            solver.add_passes(weights);
        }
        lap(clock, &mut self.timing.integration);
        Ok(())
    }

    /// The passes near the bodies one after the other
    /// (`pressure.body_pass_solver = "sequential"`): each evaluation's
    /// correction is applied to the fluid, its pressure added to the step's,
    /// and the next starts from there.
    fn body_passes_sequential(
        &mut self,
        dt: f64,
        walls: Walls,
        region: &[[[f64; 2]; 2]],
    ) -> Result<(), SimError> {
        let rho0 = self.config.fluid.density;
        let fluid = self.particles.fluid_mask();
        // ‖correction‖ of the first pass and of the last.
        let (mut first, mut last) = (None, 0.0);
        for _ in 0..self.config.pressure.body_passes {
            let (grad, pressure) = self.pass_evaluation(dt, walls, region, None)?;
            let clock = &mut Instant::now();
            last = fluid_dot(&grad, &grad, &fluid).sqrt();
            first.get_or_insert(last);
            let p = &mut self.particles;
            p.p.par_iter_mut()
                .zip(&pressure)
                .for_each(|(total, pass)| *total += pass);
            correct_fluid(p, None, &grad, &self.scratch.u_old, dt, rho0);
            lap(clock, &mut self.timing.integration);
        }
        if let Some(first) = first {
            self.pass_residuals
                .push(if first > 0.0 { last / first } else { 0.0 });
        }
        if let Integrator::Projection(solver) = &mut self.integrator {
            solver.add_passes(&vec![1.0; self.config.pressure.body_passes]);
        }
        Ok(())
    }

    /// Fluid particles inside a wall, an obstacle or a body now.
    pub fn penetrations(&self) -> usize {
        let p = &self.particles;
        let dx = self.config.resolution.dx;
        let boxes = self.bodies.bounds(dx);
        (0..p.len())
            .into_par_iter()
            .filter(|&i| {
                p.kind[i] == Kind::Fluid
                    && (self.geometry.is_penetrating(p.pos[i])
                        || (in_any_box(&boxes, p.pos[i])
                            && self.bodies.enclosing(p.pos[i]).is_some()))
            })
            .count()
    }

    /// Kinetic energy Σ ½ m |u|² of the fluid.
    pub fn kinetic_energy(&self) -> f64 {
        let p = &self.particles;
        // Sequential sum in id order is deterministic across thread counts.
        p.id_order()
            .into_iter()
            .filter(|&i| p.kind[i] == Kind::Fluid)
            .map(|i| 0.5 * p.mass[i] * (p.vel[i][0].powi(2) + p.vel[i][1].powi(2)))
            .sum()
    }

    /// Renormalised divergence of the current velocity at the fluid particles
    /// (RMS, max |·|), with the current cell list (rebuilt here).
    pub fn divergence_stats(&mut self) -> (f64, f64) {
        self.sort_weighed();
        let n = self.particles.len();
        let mut renorm = vec![operators::IDENTITY; n];
        let mut div = vec![0.0; n];
        operators::renormalisation(&self.cells, &self.particles, &mut renorm);
        operators::divergence(
            &self.cells,
            &self.particles,
            &self.particles.vel,
            &renorm,
            &mut div,
        );
        let kind = &self.particles.kind;
        let fluid: Vec<f64> = (0..n)
            .filter(|&i| kind[i] == Kind::Fluid)
            .map(|i| div[i])
            .collect();
        let rms = (fluid.iter().map(|d| d * d).sum::<f64>() / fluid.len().max(1) as f64).sqrt();
        let max = fluid.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        (rms, max)
    }

    /// Particle disorder: RMS over the fluid particles of C_i − 1, with the
    /// kernel concentration C_i = Σ_j V_j W_ij (all neighbours, boundaries
    /// included, so that the supports are full): 2e-4 on the initial lattice,
    /// 0.016 in a shifted cavity, 0.26 in an unshifted one about to blow up.
    pub fn disorder(&mut self) -> f64 {
        self.sort();
        let p = &self.particles;
        let volume = p.volumes();
        let c: Vec<f64> = with_kernel!(self.kernel, |k| {
            (0..p.len())
                .into_par_iter()
                .filter(|&i| p.kind[i] == Kind::Fluid)
                .map(|i| {
                    let mut sum = 0.0;
                    self.cells.for_each_neighbour_weighted(
                        i,
                        |_, r2| k.w(r2.sqrt()),
                        |j, _r, _r2, w| {
                            sum += volume[j] * w;
                        },
                    );
                    sum
                })
                .collect()
        });
        (c.iter().map(|v| (v - 1.0).powi(2)).sum::<f64>() / c.len().max(1) as f64).sqrt()
    }

    /// Vorticity at every particle (zero at boundary particles).
    pub fn vorticity(&mut self) -> Vec<f64> {
        self.sort_weighed();
        operators::particle_vorticity(&self.cells, &self.particles)
    }

    /// SHA-256 of the bits of every fluid particle's position and velocity, in id order.
    pub fn state_hash(&self) -> String {
        let p = &self.particles;
        let mut hasher = Sha256::new();
        for i in p.id_order() {
            if p.kind[i] != Kind::Fluid {
                continue;
            }
            for v in [p.pos[i][0], p.pos[i][1], p.vel[i][0], p.vel[i][1]] {
                hasher.update(v.to_bits().to_le_bytes());
            }
        }
        hasher
            .finalize()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// Statistics of the pressure solver (projection schemes).
    pub fn pressure_stats(&self) -> Option<projection::PressureStats> {
        match &self.integrator {
            Integrator::Projection(s) => Some(s.stats()),
            Integrator::Wcsph(_) => None,
        }
    }

    /// Replaces the Poisson solver of a projection scheme, e.g. to run the
    /// same scene with another preconditioner.
    pub fn set_poisson_solver(
        &mut self,
        solver: Box<dyn PoissonProjection>,
    ) -> Result<(), SimError> {
        match &mut self.integrator {
            Integrator::Projection(current) => {
                *current = solver;
                Ok(())
            }
            Integrator::Wcsph(_) => Err(SimError::Setup(
                "wcsph has no Poisson solver to replace".to_string(),
            )),
        }
    }

    /// The sound speed c0 of the weakly compressible scheme.
    pub fn sound_speed(&self) -> Option<f64> {
        match &self.integrator {
            Integrator::Wcsph(eos) => Some(eos.c0),
            Integrator::Projection(_) => None,
        }
    }
}

/// The corrector at the fluid particles: u = base − (Δt/ρ0) ∇p, `base` u*
/// (None: the velocity itself, for a pass after the first correction), and
/// the acceleration (u − u_old)/Δt over the step.
fn correct_fluid(
    p: &mut Particles,
    base: Option<&[[f64; 2]]>,
    grad_p: &[[f64; 2]],
    u_old: &[[f64; 2]],
    dt: f64,
    rho0: f64,
) {
    let kind = &p.kind;
    p.vel
        .par_iter_mut()
        .zip(p.acc.par_iter_mut())
        .enumerate()
        .for_each(|(i, (v, a))| {
            if kind[i] != Kind::Fluid {
                return;
            }
            let (b, g, uo) = (base.map_or(*v, |u| u[i]), grad_p[i], u_old[i]);
            let un = [b[0] - dt / rho0 * g[0], b[1] - dt / rho0 * g[1]];
            *a = [(un[0] - uo[0]) / dt, (un[1] - uo[1]) / dt];
            *v = un;
        });
}

/// Σ a_i·b_i over the fluid particles, in fixed chunks summed in order, so
/// that the sum does not depend on the thread count.
fn fluid_dot(a: &[[f64; 2]], b: &[[f64; 2]], fluid: &[bool]) -> f64 {
    const CHUNK: usize = 4096;
    let partial: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .zip(fluid.par_chunks(CHUNK))
        .map(|((x, y), f)| {
            x.iter()
                .zip(y)
                .zip(f)
                .filter(|(_, f)| **f)
                .map(|((x, y), _)| x[0] * y[0] + x[1] * y[1])
                .sum()
        })
        .collect();
    partial.iter().sum()
}

/// How far from a body (bounding box, in spacings) the passes near the
/// bodies reach: the MLS support of the transfer to the grid (3 dx) and one
/// spacing more.
pub const BODY_PASS_REACH_OVER_DX: f64 = 4.0;

/// Kernel summation density Σ m W of a particle inside a full square lattice
/// of spacing `dx` and density `rho0` (the ρ0 of the density-invariant term:
/// a lattice sum is not exactly ρ0).
fn lattice_density<K: Kernel>(k: &K, dx: f64, rho0: f64) -> f64 {
    let reach = (k.support() / dx).ceil() as i64;
    let mut sum = 0.0;
    for a in -reach..=reach {
        for b in -reach..=reach {
            sum += k.w((a as f64).hypot(b as f64) * dx);
        }
    }
    rho0 * dx * dx * sum
}

/// Whether a scheme's step weighs its pairs as they are listed: the
/// projection step reads the kernel's F in four passes over the pairs, the
/// weakly compressible one in one, which evaluates it itself.
fn weighs_pairs(scheme: Scheme) -> bool {
    scheme != Scheme::Wcsph
}

/// Lists the pairs of the sorted positions `pos` binned in `cells`, each
/// with the kernel's gradient factor when `weighed`.
fn list_pairs(cells: &mut CellList, pos: &[[f64; 2]], kernel: AnyKernel, weighed: bool) {
    if weighed {
        with_kernel!(kernel, |k| cells.build_weighed_pairs(pos, &k));
    } else {
        cells.build_pairs(pos);
    }
}

/// Verlet skin of the weakly compressible scheme's neighbour list, in
/// spacings: its binning holds until a particle has moved half of it (a
/// few steps at its acoustic time step); the projection schemes move
/// particles a good part of a spacing per step and bin every step.
const VERLET_SKIN_OVER_DX: f64 = 0.4;
