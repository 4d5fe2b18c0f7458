//! `summary.json`: what a run was, what it reached and what it wrote. The
//! run fills in the scene and the final state; each output its own part
//! (the time steps, the steady state, the Ghia comparison, the swimmers).

use super::ghia::GhiaErrors;
use super::stream::VortexCentre;
use crate::link::CouplingStats;
use protocol::config::SceneConfig;
use protocol::wire::RigidMotion;
use serde::Serialize;
use sph::projection::PressureStats;
use sph::simulation::Simulation;
use sph::start::StartRelaxation;
use sph::timing::PhaseTimes;

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scene: String,
    pub scheme: String,
    pub shifting: bool,
    pub particles: ParticleCounts,
    pub dx: f64,
    pub reynolds: f64,
    pub steps: u64,
    pub t_end: f64,
    pub dt: DtStats,
    pub wall_seconds: f64,
    pub cpu_seconds: f64,
    pub threads: usize,
    /// Fluid particle-steps per wall second.
    pub particle_steps_per_second: f64,
    /// Fluid particles inside a wall or obstacle at the end (must be 0).
    pub penetrations: usize,
    /// Largest count of such particles after any step.
    pub max_penetrations: usize,
    /// What the relaxed start around the bodies did (`initial.body_relaxation`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start: Option<StartRelaxation>,
    /// Fluid particles the wall guard reflected back, over the run.
    pub wall_reflections: u64,
    /// Renormalisation tensors that fell back to the identity, over the run.
    pub renormalisation_fallbacks: u64,
    /// Steps shorter than the shortest advective step whose fixed α took
    /// its rate from that step (README, The method), over the run.
    pub density_rate_floored_steps: u64,
    /// RMS of C − 1, C = Σ V W the kernel concentration, at the end (2e-4 on a lattice).
    pub disorder: f64,
    pub final_state_hash: String,
    pub status: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ghia: Option<GhiaErrors>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub primary_vortex: Option<VortexComparison>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub vortex_centres: Vec<VortexCentre>,
    pub divergence: DivergenceStats,
    pub steady: SteadyState,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pressure: Option<PressureStats>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sound_speed: Option<f64>,
    /// What the body passes left of the correction a further pass would make
    /// (`pressure.body_passes`; README, Bodies in the step).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub body_passes: Option<PassResiduals>,
    /// Seconds per phase of the step, summed over the run.
    pub timing: PhaseTimes,
    /// What the coupling with the bodies and the log cost and saw.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coupling: Option<CouplingStats>,
    /// The drag of each translating body (see `drag.csv`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub drag: Vec<DragSummary>,
    /// The force fit of each oscillating body.
    pub oscillation: Vec<OscillationSummary>,
    /// What each undulating body did (see `swimming_periods.csv`, `body_motion.csv`, `swimming.csv`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub swimming: Vec<SwimmerSummary>,
    pub outputs: Vec<String>,
    /// What the run could not compare or write, and why (a reference that
    /// does not exist for this case, an output that failed).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

/// The drag coefficient of a translating body over the run (t_r = U t / R).
#[derive(Debug, Clone, Serialize)]
pub struct DragSummary {
    pub body: String,
    /// U D / ν.
    pub reynolds: f64,
    /// D, the width across the motion.
    pub frontal_width: f64,
    /// D over the tank's width across the motion.
    pub blockage: f64,
    /// t_r reached.
    pub t_r_end: f64,
    /// Mean C_D over t_r ∈ [1, 5] (what of it the run covers).
    pub cd_mean_t_r_1_5: Option<f64>,
    /// Mean C_D over t_r ≥ 1.
    pub cd_mean_t_r_from_1: Option<f64>,
    /// For t_r ≥ 1: the RMS of C_D about its running mean over one time unit
    /// R/U (t_r ± 1/2), over that mean: the step-to-step scatter.
    pub scatter_about_running_mean: Option<f64>,
    /// The reference curve compared with (a table of `data/`).
    pub reference: Option<String>,
    /// Mean of |C_D − C_D,ref| / C_D,ref over t_r ∈ [1, 5], once the run reached t_r = 5.
    pub mean_relative_error_t_r_1_5: Option<f64>,
    /// A cylinder started from rest whose tank `data/` lists: the impulse
    /// −∫F·û dt of the first step, and of the first five, over the
    /// potential-flow m_a U (1: the fluid answered the start within them).
    pub start_impulse_step_1: Option<f64>,
    pub start_impulse_steps_1_5: Option<f64>,
}

/// The fit F·ê = −m_a a − c u + F0 of an oscillating body's force over the
/// whole periods after the first, against potential flow plus Stokes.
#[derive(Debug, Clone, Serialize)]
pub struct OscillationSummary {
    pub body: String,
    /// T.
    pub period: f64,
    /// Keulegan–Carpenter number U_max T / D (cylinders).
    pub keulegan_carpenter: Option<f64>,
    /// Stokes's frequency parameter β = D²/(ν T) (cylinders).
    pub beta: Option<f64>,
    /// Whole periods in the fit (none before t = 2T).
    pub periods_fitted: usize,
    /// m_a, c, F0 of the fit.
    pub added_mass: Option<f64>,
    /// C_a = m_a / (ρ A).
    pub ca: Option<f64>,
    pub damping: Option<f64>,
    pub offset: Option<f64>,
    /// The share of the force's variance the fit explains.
    pub r_squared: Option<f64>,
    /// RMS of force − fit.
    pub residual_rms: Option<f64>,
    /// Amplitude of the fitted force, |d| ω √(m_a² ω² + c²).
    pub model_amplitude: Option<f64>,
    /// Largest |F_{n+1} − F_n| in the fit's window.
    pub max_step_jump: Option<f64>,
    /// The table of the potential-flow C_a.
    pub reference: Option<String>,
    pub ca_potential: Option<f64>,
    /// 4 (πβ)^−½ + (πβ)^−3/2 (Stokes 1851, Wang 1968).
    pub ca_stokes_correction: Option<f64>,
    /// (C_a − (C_a,potential + correction)) / that.
    pub ca_relative_error: Option<f64>,
}

/// Particle counts.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ParticleCounts {
    pub fluid: usize,
    pub boundary: usize,
}

/// ‖F(q)‖/‖F(0)‖ of each step's body passes: the velocity correction one
/// more pass would make (GMRES), or the one the last pass made (sequential:
/// 1 with one pass), over the one the first pass made.
#[derive(Debug, Clone, Serialize)]
pub struct PassResiduals {
    /// Pass evaluations per step.
    pub evaluations: usize,
    pub steps: usize,
    pub median: f64,
    pub p90: f64,
    pub max: f64,
}

impl PassResiduals {
    fn of(evaluations: usize, residuals: &[f64]) -> Option<Self> {
        if residuals.is_empty() {
            return None;
        }
        let mut sorted = residuals.to_vec();
        sorted.sort_by(f64::total_cmp);
        let at = |q: f64| sorted[((sorted.len() - 1) as f64 * q).round() as usize];
        Some(Self {
            evaluations,
            steps: sorted.len(),
            median: at(0.5),
            p90: at(0.9),
            max: sorted[sorted.len() - 1],
        })
    }
}

/// Time-step statistics (zeros when no step was taken).
#[derive(Debug, Clone, Default, Serialize)]
pub struct DtStats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
}

/// Renormalised divergence of the velocity at the end, over the fluid particles.
#[derive(Debug, Clone, Serialize)]
pub struct DivergenceStats {
    pub rms: f64,
    pub max: f64,
    /// RMS in units of U/L.
    pub rms_over_u_over_l: f64,
}

/// Whether the kinetic energy settled.
#[derive(Debug, Clone, Serialize)]
pub struct SteadyState {
    /// |dE/dt| / E below the tolerance at the end.
    pub reached: bool,
    /// First time from which it stayed below the tolerance, if it did.
    pub since: Option<f64>,
    /// |dE/dt| / E from a straight-line fit over the last `window` time units.
    pub relative_rate: f64,
    pub window: f64,
    pub tolerance: f64,
}

/// Primary vortex (minimum of ψ) against Ghia's.
#[derive(Debug, Clone, Serialize)]
pub struct VortexComparison {
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub reference_x: f64,
    pub reference_y: f64,
    pub reference_psi: f64,
    /// Distance between the centres in units of L.
    pub distance: f64,
}

/// What an undulating body did, for `summary.json` `swimming`: the speed a
/// free swimmer reached, and for every undulating body (prescribed ones too)
/// what swimmers are judged by, over the whole periods after the first two
/// (README, "What swimmers are judged by"). A quantity that the run does not
/// define is null: the speed of a body held in place, and with it the
/// Froude efficiency, Strouhal number and cost of transport; any of them
/// when the run is shorter than three periods.
#[derive(Debug, Clone, Serialize)]
pub struct SwimmerSummary {
    pub body: String,
    /// True for a free swimmer (its rigid motion comes from the fluid's force).
    pub free: bool,
    /// V = λ/T of its undulation.
    pub wave_speed: f64,
    /// T of its undulation (the scene's).
    pub period: f64,
    /// M = ρ_b Σ V_j, the body's mass (ρ_b = ρ for a prescribed body).
    pub mass: f64,
    /// The rigid motion at the end (free swimmers).
    pub end: Option<RigidMotion>,
    /// |X(end) − X(0)| (free swimmers).
    pub distance: Option<f64>,
    /// Ū over the last period (null when the run is shorter than T).
    pub mean_speed: Option<f64>,
    /// Ū / V.
    pub speed_over_wave_speed: Option<f64>,
    /// Ū L/ν, L the body's length.
    pub reynolds: Option<f64>,
    /// (Ū(end) − Ū(end − T)) / Ū(end): still accelerating when not small.
    pub change_over_last_period: Option<f64>,
    /// First time Ū reached 95 % of its final value.
    pub time_to_95_percent: Option<f64>,
    /// Largest instantaneous speed |U| of the centre of mass (free swimmers).
    pub max_speed: Option<f64>,
    /// [2T, K T], the whole periods after the first two that the means
    /// below are taken over (K = ⌊t_end/T⌋ ≥ 3); null when the run is shorter.
    pub window: Option<[f64; 2]>,
    /// K − 2, the periods in the window.
    pub periods: usize,
    /// Ū_w = |X(KT) − X(2T)| / ((K − 2) T), the swimming speed over the window (free swimmers).
    pub speed_mean: Option<f64>,
    /// ⟨T⟩, T = F·ê the fluid's force along the swimming direction ê.
    pub thrust_mean: Option<f64>,
    /// √⟨T²⟩.
    pub thrust_rms: Option<f64>,
    /// ⟨T_p⟩, T_p = F_p·ê the pressure part of the thrust.
    pub thrust_pressure_mean: Option<f64>,
    /// √⟨L²⟩, L = F·n̂ the force across ê.
    pub lateral_rms: Option<f64>,
    /// ⟨P⟩, P the power the body spends on the fluid (`forces.csv` `power`).
    pub power_mean: Option<f64>,
    /// The mean over the window's periods of the peak-to-peak lateral excursion of the tail.
    pub tail_excursion: Option<f64>,
    /// ⟨T_p⟩ Ū_w / ⟨P⟩ (free swimmers).
    pub froude_efficiency: Option<f64>,
    /// f A_pp / Ū_w, f = 1/T, A_pp = `tail_excursion` (free swimmers).
    pub strouhal: Option<f64>,
    /// ⟨P⟩ / (M Ū_w): energy per unit mass and distance (free swimmers).
    pub cost_of_transport: Option<f64>,
    /// ⟨T⟩ / ⟨P⟩ (prescribed bodies): net thrust per unit input power.
    pub thrust_per_power: Option<f64>,
}

impl Summary {
    /// The summary of a run of `config` before it starts: the scene, and
    /// nothing reached, measured or written yet.
    pub fn new(config: &SceneConfig) -> Self {
        Self {
            scene: config.scene.clone(),
            scheme: config.solver.scheme.name().to_string(),
            shifting: config.solver.shifting,
            particles: ParticleCounts::default(),
            dx: config.resolution.dx,
            reynolds: config.fluid.reynolds,
            steps: 0,
            t_end: 0.0,
            dt: DtStats::default(),
            wall_seconds: 0.0,
            cpu_seconds: 0.0,
            threads: rayon::current_num_threads(),
            particle_steps_per_second: 0.0,
            penetrations: 0,
            max_penetrations: 0,
            start: None,
            wall_reflections: 0,
            renormalisation_fallbacks: 0,
            density_rate_floored_steps: 0,
            disorder: f64::NAN,
            final_state_hash: String::new(),
            status: "ok".to_string(),
            ghia: None,
            primary_vortex: None,
            vortex_centres: Vec::new(),
            divergence: DivergenceStats {
                rms: f64::NAN,
                max: f64::NAN,
                rms_over_u_over_l: f64::NAN,
            },
            steady: SteadyState {
                reached: false,
                since: None,
                relative_rate: f64::NAN,
                window: config.time.steady_window,
                tolerance: config.time.steady_tolerance,
            },
            pressure: None,
            sound_speed: None,
            body_passes: None,
            timing: PhaseTimes::default(),
            coupling: None,
            drag: Vec::new(),
            oscillation: Vec::new(),
            swimming: Vec::new(),
            outputs: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// The renormalised divergence and the particle disorder of the final
    /// state (left NaN when the velocities are not finite).
    pub fn final_state(&mut self, sim: &mut Simulation) {
        let (rms, max) = sim.divergence_stats();
        let u_over_l = sim.velocity_scale() / sim.config.fluid.length_scale;
        self.divergence = DivergenceStats {
            rms,
            max,
            rms_over_u_over_l: rms / u_over_l,
        };
        self.disorder = sim.disorder();
    }

    /// What the solver counted over the run and where it ended, after the
    /// last step and every output.
    pub fn solver(&mut self, sim: &Simulation) {
        let fluid = sim.fluid_count();
        self.particles = ParticleCounts {
            fluid,
            boundary: sim.boundary_count(),
        };
        self.steps = sim.steps;
        self.t_end = sim.time;
        self.particle_steps_per_second =
            fluid as f64 * sim.steps as f64 / self.wall_seconds.max(1e-9);
        self.penetrations = sim.penetrations();
        self.max_penetrations = sim.max_penetrations;
        self.start = sim.start_relaxation;
        self.wall_reflections = sim.wall_reflections;
        self.renormalisation_fallbacks = sim.renorm_fallbacks;
        self.density_rate_floored_steps = sim.density_rate_floored;
        self.final_state_hash = sim.state_hash();
        self.pressure = sim.pressure_stats();
        self.sound_speed = sim.sound_speed();
        self.body_passes = PassResiduals::of(sim.config.pressure.body_passes, &sim.pass_residuals);
        self.timing = sim.timing.clone();
    }
}
