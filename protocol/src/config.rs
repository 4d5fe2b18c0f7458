//! The scene configuration: one TOML file per scene, validated at the door.
//!
//! Every table denies unknown keys, so a typo is an error that names the key
//! and the line. `--set KEY=VALUE` overrides go through the same validation.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// A whole scene: what is simulated, how, and what is written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneConfig {
    /// Scene name; also the default output directory `out/<scene>`.
    pub scene: String,
    /// One line for `tisph scenes`.
    #[serde(default)]
    pub description: String,
    pub solver: SolverConfig,
    pub fluid: FluidConfig,
    pub domain: DomainConfig,
    pub resolution: ResolutionConfig,
    pub time: TimeConfig,
    #[serde(default)]
    pub pressure: PressureConfig,
    #[serde(default)]
    pub initial: InitialConfig,
    #[serde(default)]
    pub output: OutputConfig,
    /// Moving, undulating or fixed bodies (`[[bodies]]`), sampled by the body node.
    #[serde(default)]
    pub bodies: Vec<crate::bodies::BodyConfig>,
    /// How the nodes of a co-simulated run reach each other.
    #[serde(default)]
    pub bus: crate::bus::BusConfig,
}

/// Which pressure scheme closes the momentum equation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Scheme {
    /// Weakly compressible: Tait equation of state.
    #[serde(rename = "wcsph")]
    Wcsph,
    /// Projection with the SPH-Laplacian pressure Poisson equation (Cummins & Rudman 1999).
    #[serde(rename = "isph-sph")]
    IsphSph,
    /// Projection with the Q8 finite-element pressure Poisson equation (the thesis).
    #[serde(rename = "isph-fem")]
    IsphFem,
}

impl Scheme {
    /// The name used in configs, summaries and charts.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Wcsph => "wcsph",
            Scheme::IsphSph => "isph-sph",
            Scheme::IsphFem => "isph-fem",
        }
    }
}

/// Smoothing kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum KernelChoice {
    /// Cubic spline, thesis eq. 4.0.11 (the default, as in the thesis).
    #[serde(rename = "cubic-spline")]
    CubicSpline,
    /// Wendland C2, support 2h.
    #[serde(rename = "wendland-c2")]
    WendlandC2,
}

/// How the weakly compressible scheme gets the density.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DensityMethod {
    /// Continuity equation, thesis eq. 4.0.14.
    #[serde(rename = "continuity")]
    Continuity,
    /// Kernel summation, thesis eq. 4.0.12.
    #[serde(rename = "summation")]
    Summation,
}

/// Velocity given to wall particles in the viscous (no-slip) term.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum WallVelocity {
    /// The prescribed wall velocity itself.
    #[serde(rename = "prescribed")]
    Prescribed,
    /// Adami et al. 2012: 2 u_wall − ũ, ũ the Shepard average of the fluid nearby.
    #[serde(rename = "adami")]
    Adami,
}

/// Numerical method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    pub scheme: Scheme,
    #[serde(default = "default_kernel")]
    pub kernel: KernelChoice,
    /// Smoothing length over particle spacing, h/dx.
    #[serde(default = "default_h_over_dx")]
    pub h_over_dx: f64,
    /// Fickian particle shifting (Lind et al. 2012) for the projection schemes.
    #[serde(default)]
    pub shifting: bool,
    /// Shifting coefficient A in δr = −A h |u| Δt ∇C.
    #[serde(default = "default_shifting_coefficient")]
    pub shifting_coefficient: f64,
    /// Density for the weakly compressible scheme.
    #[serde(default = "default_density_method")]
    pub density: DensityMethod,
    /// δ-SPH density diffusion coefficient (0 = off; 0.1 is the usual value).
    #[serde(default)]
    pub delta_sph: f64,
    /// Artificial sound speed c0 over the velocity scale (WCSPH).
    #[serde(default = "default_sound_speed_factor")]
    pub sound_speed_factor: f64,
    /// Background pressure of the equation of state over ρ0 c0² (WCSPH; 0 = thesis form).
    #[serde(default)]
    pub background_pressure: f64,
    /// Courant number on h / u_max (and on h / c0 for WCSPH).
    #[serde(default = "default_cfl")]
    pub cfl: f64,
    /// Viscous limit factor: Δt ≤ factor h² / ν.
    #[serde(default = "default_viscous_dt")]
    pub viscous_dt_factor: f64,
    /// Force limit factor: Δt ≤ factor √(h / |a|max).
    #[serde(default = "default_force_dt")]
    pub force_dt_factor: f64,
    /// Velocity of wall particles in the viscous term.
    #[serde(default = "default_wall_velocity")]
    pub wall_velocity: WallVelocity,
}

/// The kernel of a scene that names none (the thesis's).
pub fn default_kernel() -> KernelChoice {
    KernelChoice::CubicSpline
}
/// The h/dx of a scene that names none.
pub fn default_h_over_dx() -> f64 {
    1.3
}
fn default_shifting_coefficient() -> f64 {
    2.0
}
fn default_density_method() -> DensityMethod {
    // Continuity with static wall particles that carry a tangential (lid)
    // velocity drains the density at the lid's corners; summation does not.
    DensityMethod::Summation
}
fn default_sound_speed_factor() -> f64 {
    10.0
}
fn default_cfl() -> f64 {
    0.25
}
fn default_viscous_dt() -> f64 {
    0.125
}
fn default_force_dt() -> f64 {
    0.25
}
fn default_wall_velocity() -> WallVelocity {
    WallVelocity::Adami
}

/// The fluid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidConfig {
    /// Re = U L / ν with U = `velocity_scale`, L = `length_scale`; sets ν.
    pub reynolds: f64,
    /// Reference density ρ0.
    pub density: f64,
    /// Velocity scale U of the Reynolds number (and of c0 for WCSPH).
    #[serde(default = "one")]
    pub velocity_scale: f64,
    /// Length scale L of the Reynolds number.
    #[serde(default = "one")]
    pub length_scale: f64,
    /// Body force per unit mass (gravity or a driving force); none by default.
    #[serde(default)]
    pub body_force: [f64; 2],
}

impl FluidConfig {
    /// Kinematic viscosity ν = U L / Re.
    pub fn viscosity(&self) -> f64 {
        self.velocity_scale * self.length_scale / self.reynolds
    }
}

/// The name of the PNG snapshots at time `t`: `t0000.100` (`_speed.png` …).
pub fn snapshot_stem(t: f64) -> String {
    format!("t{t:08.3}")
}

/// The fastest fluid a run goes on with, over the scene's U
/// ([`SceneConfig::velocity_scale`]): beyond it the run has blown up.
pub const MAX_SPEED_OVER_U: f64 = 10.0;

/// Most steps the viscous time-step limit alone may ask of a run.
pub const MAX_VISCOUS_STEPS: f64 = 1e7;

/// Most VTK frames a run writes (`output.vtk_interval` ≥ time.end / this).
pub const MAX_VTK_FRAMES: f64 = 100_000.0;

fn one() -> f64 {
    1.0
}

/// The rectangular fluid box, its walls and fixed obstacles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainConfig {
    /// Width and height of the fluid box, lower-left corner at the origin.
    pub size: [f64; 2],
    /// Periodic in x (then there are no left/right walls).
    #[serde(default)]
    pub periodic_x: bool,
    /// Periodic in y (then there are no bottom/top walls).
    #[serde(default)]
    pub periodic_y: bool,
    /// Tangential velocity of each wall.
    #[serde(default)]
    pub walls: WallsConfig,
    /// Fixed rectangular obstacles inside the box.
    #[serde(default)]
    pub obstacles: Vec<ObstacleConfig>,
}

/// Velocity of each wall (tangential; the walls themselves do not move).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallsConfig {
    #[serde(default)]
    pub top: [f64; 2],
    #[serde(default)]
    pub bottom: [f64; 2],
    #[serde(default)]
    pub left: [f64; 2],
    #[serde(default)]
    pub right: [f64; 2],
}

/// A fixed axis-aligned block, filled with boundary particles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// Centre of the block.
    pub centre: [f64; 2],
    /// Width and height of the block.
    pub size: [f64; 2],
}

impl ObstacleConfig {
    /// The block's lower-left and upper-right corners.
    pub fn corners(&self) -> [[f64; 2]; 2] {
        let [c, s] = [self.centre, self.size];
        [
            [c[0] - 0.5 * s[0], c[1] - 0.5 * s[1]],
            [c[0] + 0.5 * s[0], c[1] + 0.5 * s[1]],
        ]
    }
}

/// Spatial resolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResolutionConfig {
    /// Initial particle spacing dx.
    pub dx: f64,
}

/// Simulated time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeConfig {
    /// End time.
    pub end: f64,
    /// Upper bound on Δt (0 = none).
    #[serde(default)]
    pub dt_max: f64,
    /// Steady when |dE/dt| / E (E the kinetic energy) is below this.
    #[serde(default = "default_steady_tolerance")]
    pub steady_tolerance: f64,
    /// dE/dt is the slope of a straight line fitted to E over this last stretch of time.
    #[serde(default = "one")]
    pub steady_window: f64,
    /// Stop as soon as the run is steady instead of at `end`.
    #[serde(default)]
    pub stop_when_steady: bool,
}

fn default_steady_tolerance() -> f64 {
    1e-3
}

/// Pressure Poisson solve of the projection schemes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PressureConfig {
    /// FEM element size over dx (isph-fem); one Q8 element has nodes every half element.
    #[serde(default = "default_grid_factor")]
    pub element_size_over_dx: f64,
    /// MLS support radius over dx for particle→node transfer (isph-fem).
    #[serde(default = "default_mls_radius")]
    pub mls_radius_over_dx: f64,
    /// MLS fits whose moment matrix has a reciprocal condition number below
    /// this drop to the linear (then Shepard) basis (isph-fem).
    #[serde(default = "default_mls_rcond")]
    pub mls_min_reciprocal_condition: f64,
    /// Impose the wall flux as a Neumann condition, ∂p/∂n = (ρ/Δt)(u* − u_wall)·n,
    /// with a divergence source that leaves the wall particles out (isph-fem);
    /// false (the thesis): homogeneous Neumann, walls inside the divergence.
    #[serde(default)]
    pub wall_flux: bool,
    /// α of the density-invariant term in the Poisson source (Asai et al.
    /// 2012): ∇²p = (ρ0/Δt) ∇·u* + α (ρ0 − ρ)/Δt², ρ the kernel summation
    /// density over all particles, walls included, so that fluid crowded
    /// against a wall, into a corner or into a cluster (ρ > ρ0) is spread out
    /// again; 0 = off (the thesis).
    #[serde(default)]
    pub density_relaxation: f64,
    /// The same term as a relaxation time τ (in the scene's time unit)
    /// instead: α = Δt/τ at each step, so that the density error relaxes at
    /// the same physical rate whatever the time step (a fixed α is a rate of
    /// α/Δt, which grows as Δt falls); 0 = use `density_relaxation`. At most
    /// one of the two is set. Unlike `density_relaxation`, Δt/τ may exceed 1
    /// (a τ shorter than the step asks for more than the whole density error
    /// in one step).
    #[serde(default)]
    pub density_relaxation_time: f64,
    /// Where the density-invariant term acts: in the velocity, as part of
    /// the step's Poisson source ("velocity", Asai et al.), or as a
    /// displacement of the positions from a Poisson solve of its own
    /// ("position"), which the next step's divergence does not see. In the
    /// velocity, the term's pressure is answered by the divergence solve one
    /// or two steps later and the body force is the small remainder of two
    /// large, anti-correlated parts (README, Forces on a body).
    #[serde(default = "default_density_correction")]
    pub density_correction: DensityCorrection,
    /// Evaluations of the pass near the bodies each step (projection
    /// schemes): the divergence the step's correction left within a few
    /// spacings of a body, projected out again. In the fictitious domain the
    /// body's interior takes part in the Poisson problem as fluid would, so
    /// one solve answers only part of a body's motion (half for a circle);
    /// GMRES over the passes' pressures applies the combination that leaves
    /// the least for a further pass. 0 = the thesis's single solve.
    #[serde(default)]
    pub body_passes: usize,
    /// How the passes' pressures combine: one after the other, each pass
    /// correcting the fluid before the next ("sequential"), or GMRES over
    /// them, the combination that leaves the least correction ("gmres").
    #[serde(default = "default_pass_solver")]
    pub body_pass_solver: PassSolver,
    /// How ∇p reaches the particles (isph-fem).
    #[serde(default = "default_gradient_route")]
    pub gradient: GradientRoute,
    /// Sub-nodes per element side for the internal-node route.
    #[serde(default = "default_internal_nodes")]
    pub internal_nodes: usize,
    /// MLS radius of the internal-node route over the element size.
    #[serde(default = "default_internal_radius")]
    pub internal_radius_over_element: f64,
    /// Relative residual of the preconditioned CG (isph-sph).
    #[serde(default = "default_cg_tolerance")]
    pub cg_tolerance: f64,
    /// Iteration cap of the CG (isph-sph).
    #[serde(default = "default_cg_max_iterations")]
    pub cg_max_iterations: usize,
}

impl PressureConfig {
    /// The rate α/Δt of the density-invariant term at a step of `dt`: from
    /// `density_relaxation` (α) or `density_relaxation_time` (1/τ); 0 = off.
    pub fn density_relaxation_rate(&self, dt: f64) -> f64 {
        if self.density_relaxation_time > 0.0 {
            1.0 / self.density_relaxation_time
        } else {
            self.density_relaxation / dt
        }
    }
}

impl Default for PressureConfig {
    fn default() -> Self {
        Self {
            element_size_over_dx: default_grid_factor(),
            mls_radius_over_dx: default_mls_radius(),
            mls_min_reciprocal_condition: default_mls_rcond(),
            wall_flux: false,
            density_relaxation: 0.0,
            density_relaxation_time: 0.0,
            density_correction: default_density_correction(),
            body_passes: 0,
            body_pass_solver: default_pass_solver(),
            gradient: default_gradient_route(),
            internal_nodes: default_internal_nodes(),
            internal_radius_over_element: default_internal_radius(),
            cg_tolerance: default_cg_tolerance(),
            cg_max_iterations: default_cg_max_iterations(),
        }
    }
}

/// How the body passes' pressures combine (`pressure.body_pass_solver`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PassSolver {
    /// Each pass corrects the fluid; the next starts from there (Richardson).
    #[serde(rename = "sequential")]
    Sequential,
    /// GMRES over the passes' pressures, applied once.
    #[serde(rename = "gmres")]
    Gmres,
}

fn default_pass_solver() -> PassSolver {
    PassSolver::Sequential
}

/// Where the density-invariant term acts (`pressure.density_correction`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DensityCorrection {
    /// In the velocity: added to the divergence of the step's Poisson source.
    #[serde(rename = "velocity")]
    Velocity,
    /// In the positions: δr = −Δt² ∇q/ρ0 with ∇²q = (ρ0/Δt) α (ρ0 − ρ)/(ρ0 Δt),
    /// a second solve a step, homogeneous Neumann at the walls.
    #[serde(rename = "position")]
    Position,
}

fn default_density_correction() -> DensityCorrection {
    DensityCorrection::Velocity
}

/// Grid → particle route for ∇p.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GradientRoute {
    /// ∇p from the element's shape-function gradients at the particle.
    #[serde(rename = "shape-functions")]
    ShapeFunctions,
    /// The thesis's Step 5–6: sub-nodes inside elements, MLS back to the particles.
    #[serde(rename = "internal-nodes")]
    InternalNodes,
}

fn default_grid_factor() -> f64 {
    2.0
}
fn default_mls_radius() -> f64 {
    3.0
}
fn default_mls_rcond() -> f64 {
    // 1e-6 let ill-conditioned quadratic fits through (particle voids) and the
    // Re = 1000 cavity blew up at t ≈ 0.33; 5e-4 keeps full and half discs
    // quadratic and sends corners and voids to the linear basis (measured).
    5e-4
}
fn default_gradient_route() -> GradientRoute {
    GradientRoute::ShapeFunctions
}
fn default_internal_nodes() -> usize {
    2
}
fn default_internal_radius() -> f64 {
    0.75
}
fn default_cg_tolerance() -> f64 {
    1e-8
}
fn default_cg_max_iterations() -> usize {
    5000
}

/// Initial flow field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum InitialFlow {
    /// Fluid at rest.
    #[default]
    #[serde(rename = "rest")]
    Rest,
    /// Taylor–Green vortex of amplitude `velocity_scale` (periodic unit box).
    #[serde(rename = "taylor-green")]
    TaylorGreen,
}

/// Initial condition.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    #[serde(default)]
    pub flow: InitialFlow,
    /// Iterations of the relaxed fluid start around the bodies (0 = the
    /// lattice cut half a spacing off each outline): the lattice is cut at
    /// the outline and the fluid within a kernel support of a body is moved
    /// down the gradient of the kernel concentration, walls and bodies
    /// held, so that it starts at ρ0 next to the body.
    #[serde(default)]
    pub body_relaxation: usize,
}

/// The most evaluations `pressure.body_passes` takes (32 sequential passes
/// at dx = 0.1 cost 4 times the 4 of `moving_cylinder_re1000`, and their
/// drag still moves: README, Forces on a body).
pub const MAX_BODY_PASSES: usize = 32;

/// The most iterations `initial.body_relaxation` takes.
pub const MAX_BODY_RELAXATION: usize = 10_000;

/// What the run writes besides `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// PNG snapshots of speed, pressure and vorticity at the end time.
    #[serde(default = "yes")]
    pub png: bool,
    /// Extra snapshot times (PNG, and VTK when on).
    #[serde(default)]
    pub snapshot_times: Vec<f64>,
    /// VTK particle files for ParaView every this much simulated time (0 = off).
    #[serde(default)]
    pub vtk_interval: f64,
    /// Kinetic-energy history sampling interval in simulated time.
    #[serde(default = "default_history_interval")]
    pub history_interval: f64,
    /// Points on each centreline profile (cavity scenes).
    #[serde(default = "default_centerline_points")]
    pub centerline_points: usize,
    /// Particle frames in `run.mcap`, evenly spaced over the run (a frame at
    /// the first step at or after each k · time.end / frames, and one at the
    /// end); 0 = none. Frames never shorten a step.
    #[serde(default = "default_frames")]
    pub frames: usize,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self {
            png: true,
            snapshot_times: Vec::new(),
            vtk_interval: 0.0,
            history_interval: default_history_interval(),
            centerline_points: default_centerline_points(),
            frames: default_frames(),
        }
    }
}

fn default_frames() -> usize {
    50
}
fn yes() -> bool {
    true
}
fn default_history_interval() -> f64 {
    0.05
}
fn default_centerline_points() -> usize {
    101
}

/// A configuration that could not be read, parsed or validated.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("config {path}: {message}")]
    Parse { path: String, message: String },
    #[error("no scene {name:?}: neither a file nor a built-in scene ({known})")]
    NoScene { name: String, known: String },
    #[error("--set {key}: {message}")]
    Override { key: String, message: String },
    #[error("config {path}: {key}: {message}")]
    Invalid {
        path: String,
        key: String,
        message: String,
    },
}

impl SceneConfig {
    /// Reads, parses and validates a scene file, then applies `KEY=VALUE` overrides.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, ConfigError> {
        let display = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: display.clone(),
            source,
        })?;
        Self::from_toml(&text, &display, overrides)
    }

    /// A scene argument: a file if `arg` names an existing one, else the
    /// built-in scene of that name (`configs/<name>.toml`, compiled in), with
    /// `KEY=VALUE` overrides.
    pub fn load_scene(arg: &str, overrides: &[String]) -> Result<Self, ConfigError> {
        let path = Path::new(arg);
        if path.is_file() {
            return Self::load(path, overrides);
        }
        match crate::scenes::built_in(arg) {
            Some(text) => {
                let name = arg.strip_suffix(".toml").unwrap_or(arg);
                Self::from_toml(text, &format!("configs/{name}.toml (built in)"), overrides)
            }
            None => Err(ConfigError::NoScene {
                name: arg.to_string(),
                known: crate::scenes::names().collect::<Vec<_>>().join(", "),
            }),
        }
    }

    /// The scene as TOML with every key; [`SceneConfig::from_toml`] reads it
    /// back to an equal scene, floats bit for bit.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scene serialises to TOML")
    }

    /// Parses a scene from TOML text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str, overrides: &[String]) -> Result<Self, ConfigError> {
        // Parse the file as written first, so its errors carry its line numbers.
        let parsed: SceneConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        let config = if overrides.is_empty() {
            parsed
        } else {
            let mut table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Parse {
                path: origin.to_string(),
                message: e.to_string(),
            })?;
            for item in overrides {
                apply_override(&mut table, item)?;
            }
            let merged = toml::to_string(&table).map_err(|e| ConfigError::Override {
                key: overrides.join(" "),
                message: e.to_string(),
            })?;
            toml::from_str(&merged).map_err(|e: toml::de::Error| {
                let key = e.span().and_then(|span| key_at(&merged, span.start));
                let message = format!("{} (scene {origin})", e.message());
                blame_override(overrides, key.as_deref(), &message).unwrap_or_else(|| {
                    ConfigError::Override {
                        key: overrides.join(" "),
                        message: format!(
                            "{}{}",
                            key.map_or(String::new(), |k| format!("{k}: ")),
                            e.message()
                        ),
                    }
                })
            })?
        };
        config.validate(origin).map_err(|e| match e {
            ConfigError::Invalid { key, message, .. } if !overrides.is_empty() => {
                let blamed = format!("{key}: {message} (scene {origin})");
                // No override sets this key, but one may have made it wrong
                // (a spacing that leaves an obstacle below one spacing).
                blame_override(overrides, Some(&key), &blamed).unwrap_or_else(|| {
                    ConfigError::Invalid {
                        path: format!("{origin} with --set {}", overrides.join(" --set ")),
                        key,
                        message,
                    }
                })
            }
            e => e,
        })?;
        Ok(config)
    }

    /// Checks the values serde cannot: ranges and consistency.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, message: String| {
            Err(ConfigError::Invalid {
                path: origin.to_string(),
                key: key.to_string(),
                message,
            })
        };
        let positive = [
            ("fluid.reynolds", self.fluid.reynolds),
            ("fluid.density", self.fluid.density),
            ("fluid.velocity_scale", self.fluid.velocity_scale),
            ("fluid.length_scale", self.fluid.length_scale),
            ("resolution.dx", self.resolution.dx),
            ("time.end", self.time.end),
            ("solver.h_over_dx", self.solver.h_over_dx),
            ("solver.sound_speed_factor", self.solver.sound_speed_factor),
            ("solver.cfl", self.solver.cfl),
            ("solver.viscous_dt_factor", self.solver.viscous_dt_factor),
            ("solver.force_dt_factor", self.solver.force_dt_factor),
            ("domain.size[0]", self.domain.size[0]),
            ("domain.size[1]", self.domain.size[1]),
            (
                "pressure.element_size_over_dx",
                self.pressure.element_size_over_dx,
            ),
            (
                "pressure.mls_radius_over_dx",
                self.pressure.mls_radius_over_dx,
            ),
            ("pressure.cg_tolerance", self.pressure.cg_tolerance),
            (
                "pressure.mls_min_reciprocal_condition",
                self.pressure.mls_min_reciprocal_condition,
            ),
            (
                "pressure.internal_radius_over_element",
                self.pressure.internal_radius_over_element,
            ),
            ("output.history_interval", self.output.history_interval),
            ("time.steady_window", self.time.steady_window),
            ("time.steady_tolerance", self.time.steady_tolerance),
        ];
        let non_negative = [
            ("solver.delta_sph", self.solver.delta_sph),
            (
                "solver.background_pressure",
                self.solver.background_pressure,
            ),
            (
                "solver.shifting_coefficient",
                self.solver.shifting_coefficient,
            ),
            ("time.dt_max", self.time.dt_max),
            ("output.vtk_interval", self.output.vtk_interval),
        ];
        let bounds = positive
            .iter()
            .map(|&(key, value)| (key, value, true))
            .chain(non_negative.iter().map(|&(key, value)| (key, value, false)));
        for (key, value, strict) in bounds {
            let above = if strict { value > 0.0 } else { value >= 0.0 };
            if !(value.is_finite() && above) {
                let bound = if strict { "> 0" } else { "≥ 0" };
                return bad(key, format!("must be a finite number {bound}, got {value}"));
            }
        }
        if !(1.0..=3.0).contains(&self.solver.h_over_dx) {
            return bad(
                "solver.h_over_dx",
                format!("must lie in [1, 3], got {}", self.solver.h_over_dx),
            );
        }
        if self.solver.cfl > 1.0 {
            return bad(
                "solver.cfl",
                format!(
                    "must lie in (0, 1]: Δt ≤ cfl h/u_max moves a particle at most cfl \
                     smoothing lengths a step, got {}",
                    self.solver.cfl
                ),
            );
        }
        let w = &self.domain.walls;
        let vectors = [
            ("fluid.body_force", self.fluid.body_force),
            ("domain.walls.top", w.top),
            ("domain.walls.bottom", w.bottom),
            ("domain.walls.left", w.left),
            ("domain.walls.right", w.right),
        ];
        for (key, v) in vectors {
            if !(v[0].is_finite() && v[1].is_finite()) {
                return bad(key, format!("must be finite, got {v:?}"));
            }
        }
        // A wall slides along itself: the top and bottom in x, the sides in y.
        for (key, normal) in [
            ("domain.walls.top", w.top[1]),
            ("domain.walls.bottom", w.bottom[1]),
            ("domain.walls.left", w.left[0]),
            ("domain.walls.right", w.right[0]),
        ] {
            if normal != 0.0 {
                return bad(
                    key,
                    format!(
                        "is the wall's tangential velocity: its normal component must be 0 \
                         (the walls do not move), got {normal}"
                    ),
                );
            }
        }
        if let Some(t) = self
            .output
            .snapshot_times
            .iter()
            .find(|t| !(t.is_finite() && **t >= 0.0))
        {
            return bad(
                "output.snapshot_times",
                format!("every time must be a finite number ≥ 0, got {t}"),
            );
        }
        let end = self.time.end;
        // The explicit viscous term's limit alone fixes a least number of
        // steps: Re = 10⁻⁶ on cylinder_oscillating needed 10⁹.
        let viscous_dt = self.viscous_dt_limit();
        if end / viscous_dt > MAX_VISCOUS_STEPS {
            return bad(
                "fluid.reynolds",
                format!(
                    "{} makes ν = {:.3e}, and the viscous limit Δt ≤ {} h²/ν = {viscous_dt:.3e} \
                     needs at least {:.3e} steps to time.end = {end} (more than {MAX_VISCOUS_STEPS:.0e}): \
                     raise fluid.reynolds, coarsen resolution.dx or shorten time.end",
                    self.fluid.reynolds,
                    self.fluid.viscosity(),
                    self.solver.viscous_dt_factor,
                    end / viscous_dt
                ),
            );
        }
        // Snapshots are named by their time to 10⁻³ (`t0000.100_speed.png`).
        let mut named: Vec<(String, f64)> = self
            .output
            .snapshot_times
            .iter()
            .map(|&t| (snapshot_stem(t), t))
            .collect();
        named.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        if let Some(pair) = named
            .windows(2)
            .find(|w| w[0].0 == w[1].0 && w[0].1 != w[1].1)
        {
            return bad(
                "output.snapshot_times",
                format!(
                    "{} and {} would both be drawn as {}_*.png (snapshots are named by their \
                     time to 0.001): space them at least 0.001 apart",
                    pair[0].1, pair[1].1, pair[0].0
                ),
            );
        }
        if let Some(t) = self.output.snapshot_times.iter().find(|&&t| t > end) {
            return bad(
                "output.snapshot_times",
                format!("{t} is after time.end = {end}: it would never be drawn"),
            );
        }
        // Each VTK frame ends a step exactly at its time: a tiny interval cuts
        // the run into as many steps, and writes as many files.
        let vtk_frames = end / self.output.vtk_interval;
        if self.output.vtk_interval > 0.0 && vtk_frames > MAX_VTK_FRAMES {
            return bad(
                "output.vtk_interval",
                format!(
                    "{} would write {vtk_frames:.0} frames over time.end = {end}, each ending a \
                     step; at most {MAX_VTK_FRAMES} are written (an interval of at least {})",
                    self.output.vtk_interval,
                    end / MAX_VTK_FRAMES
                ),
            );
        }
        if self.scene.trim().is_empty() {
            return bad(
                "scene",
                "must name the scene (it names the run and its outputs)".to_string(),
            );
        }
        let periodic = self.domain.periodic_x || self.domain.periodic_y;
        if periodic && self.solver.scheme == Scheme::IsphFem {
            return bad(
                "solver.scheme",
                "isph-fem needs walls on all four sides (periodic FEM grids are not \
                 implemented): set domain.periodic_x and periodic_y to false, or use \
                 isph-sph or wcsph"
                    .to_string(),
            );
        }
        let support = 2.0 * self.smoothing_length();
        for (axis, on) in [self.domain.periodic_x, self.domain.periodic_y]
            .iter()
            .enumerate()
        {
            if *on && self.domain.size[axis] < 3.0 * support {
                return bad(
                    &format!("domain.size[{axis}]"),
                    format!(
                        "a periodic axis must span at least 3 kernel supports (3 × 2h = {:.4}), got {}",
                        3.0 * support,
                        self.domain.size[axis]
                    ),
                );
            }
        }
        if self.solver.scheme == Scheme::IsphSph && self.pressure.cg_max_iterations == 0 {
            return bad(
                "pressure.cg_max_iterations",
                "must be ≥ 1 for isph-sph (its Poisson solve is conjugate gradients)".to_string(),
            );
        }
        for (axis, len) in self.domain.size.iter().enumerate() {
            let cells = len / self.resolution.dx;
            if (cells - cells.round()).abs() > 1e-6 || cells.round() < 4.0 {
                return bad(
                    "resolution.dx",
                    format!(
                        "domain.size[{axis}] = {len} must be a whole multiple (≥ 4) of dx = {}",
                        self.resolution.dx
                    ),
                );
            }
        }
        let alpha = self.pressure.density_relaxation;
        if !(0.0..=1.0).contains(&alpha) {
            return bad(
                "pressure.density_relaxation",
                format!("must lie in [0, 1], got {alpha}"),
            );
        }
        let tau = self.pressure.density_relaxation_time;
        if !(tau >= 0.0 && tau.is_finite() && (tau == 0.0 || (1.0 / tau).is_finite())) {
            return bad(
                "pressure.density_relaxation_time",
                format!("must be a finite time ≥ 0 with a finite 1/τ, got {tau}"),
            );
        }
        if tau > 0.0 && alpha > 0.0 {
            return bad(
                "pressure.density_relaxation_time",
                format!(
                    "set together with pressure.density_relaxation = {alpha}: the term is \
                     a fraction α or a time τ, not both (set the other to 0)"
                ),
            );
        }
        if self.pressure.density_correction == DensityCorrection::Position {
            if self.solver.scheme == Scheme::Wcsph {
                return bad(
                    "pressure.density_correction",
                    "\"position\" is a Poisson solve of the projection schemes, not of wcsph"
                        .to_string(),
                );
            }
            if alpha == 0.0 && tau == 0.0 {
                return bad(
                    "pressure.density_correction",
                    "\"position\" moves the particles by the density-invariant term, which \
                     is off: set pressure.density_relaxation or density_relaxation_time"
                        .to_string(),
                );
            }
        }
        if self.initial.body_relaxation > MAX_BODY_RELAXATION {
            return bad(
                "initial.body_relaxation",
                format!(
                    "at most {MAX_BODY_RELAXATION} iterations (100 close the gaps of a \
                     NACA0012 at L/50), got {}",
                    self.initial.body_relaxation
                ),
            );
        }
        if self.pressure.body_passes > MAX_BODY_PASSES {
            return bad(
                "pressure.body_passes",
                format!(
                    "at most {MAX_BODY_PASSES} (each costs a p2g near the bodies and a solve), got {}",
                    self.pressure.body_passes
                ),
            );
        }
        if self.output.centerline_points < 65 {
            return bad(
                "output.centerline_points",
                format!(
                    "at least 65 points are written, got {}",
                    self.output.centerline_points
                ),
            );
        }
        if self.pressure.internal_nodes == 0 {
            return bad("pressure.internal_nodes", "must be ≥ 1".to_string());
        }
        for (k, o) in self.domain.obstacles.iter().enumerate() {
            let [lo, hi] = o.corners();
            let inside =
                (0..2).all(|a| o.size[a] > 0.0 && lo[a] > 0.0 && hi[a] < self.domain.size[a]);
            if !inside {
                return bad(
                    &format!("domain.obstacles[{k}]"),
                    "must have a positive size and lie strictly inside the box".to_string(),
                );
            }
            if o.size.iter().any(|&side| side < self.resolution.dx) {
                return bad(
                    &format!("domain.obstacles[{k}].size"),
                    format!(
                        "{:?} is below one spacing (dx = {}) on a side: it would hold no \
                         boundary particle and vanish from the flow",
                        o.size, self.resolution.dx
                    ),
                );
            }
        }
        crate::bodies::validate_bodies(&self.bodies, "bodies").map_err(|message| {
            ConfigError::Invalid {
                path: origin.to_string(),
                key: "bodies".to_string(),
                message,
            }
        })?;
        let lid = self.max_wall_speed();
        if self.is_cavity()
            && self.bodies.is_empty()
            && (self.fluid.velocity_scale - lid).abs() > 1e-12 * lid
        {
            return bad(
                "fluid.velocity_scale",
                format!(
                    "{} is not the speed of the fastest wall ({lid}), the velocity of a \
                     cavity's Reynolds number: the flow would run at Re = {} while the \
                     scene and its reference comparisons say {}; set fluid.velocity_scale = {lid}",
                    self.fluid.velocity_scale,
                    lid / self.fluid.velocity_scale * self.fluid.reynolds,
                    self.fluid.reynolds
                ),
            );
        }
        let [w, h] = self.domain.size;
        for (i, body) in self.bodies.iter().enumerate() {
            // Before the body is sampled: a body larger than the tank would
            // take millions of particles to be refused by the placement check.
            let (narrowest, widest) = body.shape.extents();
            if narrowest >= w.min(h) || widest >= w.hypot(h) {
                return bad(
                    &format!("bodies[{i}]"),
                    format!(
                        "`{}` is {narrowest} across at its narrowest and {widest} at its widest: \
                         it cannot fit in the {w} × {h} tank (domain.size)",
                        body.name
                    ),
                );
            }
        }
        if let Err(e) = self.bus.check() {
            return bad(&format!("bus.{}", e.key), e.message);
        }
        if self.initial.flow == InitialFlow::TaylorGreen
            && !(self.domain.periodic_x && self.domain.periodic_y)
        {
            return bad(
                "initial.flow",
                "taylor-green needs domain.periodic_x and periodic_y".to_string(),
            );
        }
        Ok(())
    }

    /// U of the scene: the larger of `fluid.velocity_scale` and the fastest
    /// wall; a run stops when its fluid is faster than [`MAX_SPEED_OVER_U`] U.
    pub fn velocity_scale(&self) -> f64 {
        self.fluid.velocity_scale.max(self.max_wall_speed())
    }

    /// The shortest step the advective limit gives a run that has not blown
    /// up: `cfl` h/(10 U), its fluid, walls and bodies being slower than
    /// [`MAX_SPEED_OVER_U`] U. A shorter step is set by the viscous or the
    /// force limit, `time.dt_max` or an output time.
    pub fn shortest_advective_dt(&self) -> f64 {
        self.solver.cfl * self.smoothing_length() / (MAX_SPEED_OVER_U * self.velocity_scale())
    }

    /// The explicit viscous term's limit on Δt: `viscous_dt_factor` h²/ν.
    pub fn viscous_dt_limit(&self) -> f64 {
        let h = self.smoothing_length();
        self.solver.viscous_dt_factor * h * h / self.fluid.viscosity()
    }

    /// The kernel's smoothing length h = `h_over_dx` dx.
    pub fn smoothing_length(&self) -> f64 {
        self.solver.h_over_dx * self.resolution.dx
    }

    /// Speed of the fastest wall, the velocity the walls impose.
    pub fn max_wall_speed(&self) -> f64 {
        let w = &self.domain.walls;
        [w.top, w.bottom, w.left, w.right]
            .iter()
            .map(|v| v[0].hypot(v[1]))
            .fold(0.0, f64::max)
    }

    /// True for the lid-driven cavity family (closed box, walls moving, no obstacle).
    pub fn is_cavity(&self) -> bool {
        !self.domain.periodic_x && !self.domain.periodic_y && self.max_wall_speed() > 0.0
    }
}

/// The override an error at `key` (dotted, `bodies.0.radius`; `[N]` read as
/// `.N`) comes from: the last `--set` whose key is `key`, or lies above or
/// below it. None when no override touches it (the error is the file's).
fn blame_override(overrides: &[String], key: Option<&str>, message: &str) -> Option<ConfigError> {
    let key = key?.replace('[', ".").replace(']', "");
    let related = |set: &str| {
        set == key || key.starts_with(&format!("{set}.")) || set.starts_with(&format!("{key}."))
    };
    overrides
        .iter()
        .rev()
        .find(|item| item.split_once('=').is_some_and(|(k, _)| related(k.trim())))
        .map(|item| ConfigError::Override {
            key: item.clone(),
            message: message.to_string(),
        })
}

/// The dotted key at byte `offset` of `text`, a TOML document as
/// `toml::to_string` writes it (`[a.b]` and `[[a]]` headers, one `key =
/// value` a line): `a.b.key`, with the index of an array of tables
/// (`bodies.1.radius`). None past the end.
fn key_at(text: &str, offset: usize) -> Option<String> {
    let mut section = String::new();
    let mut arrays: Vec<(String, usize)> = Vec::new();
    let mut end = 0;
    for line in text.split_inclusive('\n') {
        end += line.len();
        let l = line.trim();
        if let Some(name) = l.strip_prefix("[[").and_then(|l| l.strip_suffix("]]")) {
            let name = name.trim().to_string();
            match arrays.iter_mut().find(|(a, _)| *a == name) {
                Some((_, count)) => *count += 1,
                None => arrays.push((name.clone(), 1)),
            }
            let count = arrays.iter().find(|(a, _)| *a == name).map_or(1, |a| a.1);
            section = format!("{name}.{}", count - 1);
        } else if let Some(name) = l.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            let name = name.trim();
            // A table inside the current element of an array of tables.
            section = arrays
                .iter()
                .find_map(|(a, count)| {
                    name.strip_prefix(&format!("{a}."))
                        .map(|rest| format!("{a}.{}.{rest}", count - 1))
                })
                .unwrap_or_else(|| name.to_string());
        }
        if offset < end {
            let key = l.split_once('=').map(|(k, _)| k.trim().trim_matches('"'));
            return Some(match (section.is_empty(), key) {
                (_, None) => section,
                (true, Some(k)) => k.to_string(),
                (false, Some(k)) => format!("{section}.{k}"),
            });
        }
    }
    None
}

/// Sets `a.b.c = value` in a TOML table; the value is parsed as TOML, or taken
/// as a string. A number after an array of tables indexes it (`bodies.0.period`).
fn apply_override(table: &mut toml::Table, item: &str) -> Result<(), ConfigError> {
    let (key, raw) = item.split_once('=').ok_or_else(|| ConfigError::Override {
        key: item.to_string(),
        message: "expected KEY=VALUE".to_string(),
    })?;
    let key = key.trim();
    let value = parse_value(raw.trim());
    let error = |message: String| ConfigError::Override {
        key: key.to_string(),
        message,
    };
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts
        .pop()
        .filter(|s| !s.is_empty())
        .ok_or_else(|| error("empty key".to_string()))?;
    let mut node = table;
    let mut parts = parts.into_iter();
    while let Some(part) = parts.next() {
        if !node.contains_key(part)
            && parts
                .clone()
                .next()
                .is_some_and(|i| i.parse::<usize>().is_ok())
        {
            return Err(error(format!(
                "the scene has no `{part}` to index: a number after `{part}` selects an \
                 existing entry of an array (`{part}.0.…`), and this scene defines none"
            )));
        }
        let entry = node
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        node = match entry {
            toml::Value::Table(t) => t,
            toml::Value::Array(items) => {
                let len = items.len();
                let index = parts
                    .next()
                    .and_then(|i| i.parse::<usize>().ok())
                    .filter(|&i| i < len)
                    .ok_or_else(|| {
                        error(format!(
                            "`{part}` is an array of {len}: index it with a number below {len} (`{part}.0.…`)"
                        ))
                    })?;
                items[index]
                    .as_table_mut()
                    .ok_or_else(|| error(format!("`{part}.{index}` is not a table")))?
            }
            _ => return Err(error(format!("`{part}` is not a table"))),
        };
    }
    node.insert(last.to_string(), value);
    Ok(())
}

fn parse_value(raw: &str) -> toml::Value {
    let wrapped = format!("v = {raw}");
    match toml::from_str::<toml::Table>(&wrapped) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
scene = "t"
[solver]
scheme = "wcsph"
[fluid]
reynolds = 100.0
density = 1.0
[domain]
size = [1.0, 1.0]
walls.top = [1.0, 0.0]
[resolution]
dx = 0.05
[time]
end = 1.0
"#;

    #[test]
    fn minimal_scene_parses_with_defaults() {
        let c = SceneConfig::from_toml(MINIMAL, "t.toml", &[]).unwrap();
        assert_eq!(c.solver.scheme, Scheme::Wcsph);
        assert!((c.fluid.viscosity() - 0.01).abs() < 1e-15);
        assert!(c.is_cavity());
    }

    #[test]
    fn every_scene_round_trips_through_its_toml() {
        for name in crate::scenes::names() {
            let c =
                SceneConfig::load_scene(name, &["time.end=0.123456789012345".to_string()]).unwrap();
            let back = SceneConfig::from_toml(&c.to_toml(), "round trip", &[]).unwrap();
            assert_eq!(back, c, "{name}");
            assert_eq!(back.to_toml(), c.to_toml(), "{name}");
        }
        assert!(crate::scenes::names().count() >= 10);
    }

    #[test]
    fn a_scene_argument_is_a_file_first_then_a_built_in_name() {
        let c = SceneConfig::load_scene("cavity_re100", &[]).unwrap();
        assert_eq!(c.scene, "cavity_re100");
        let e = SceneConfig::load_scene("cavity_re100", &["resolution.dx=-1".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("configs/cavity_re100.toml (built in)"), "{e}");
        let e = SceneConfig::load_scene("no_such_scene", &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no_such_scene") && e.contains("cavity_re100") && e.contains("fish_single"),
            "{e}"
        );
        let dir = std::env::temp_dir().join(format!("tisph-scene-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("cavity_re100");
        std::fs::write(&file, MINIMAL).unwrap();
        let from_file = SceneConfig::load_scene(file.to_str().unwrap(), &[]).unwrap();
        assert_eq!(
            from_file,
            SceneConfig::from_toml(MINIMAL, "t", &[]).unwrap()
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn body_relaxation_is_a_bounded_count_of_iterations() {
        let with = |set: &str| SceneConfig::from_toml(MINIMAL, "t.toml", &[set.to_string()]);
        assert_eq!(
            with("initial.body_relaxation=100")
                .unwrap()
                .initial
                .body_relaxation,
            100
        );
        let e = with("initial.body_relaxation=100000")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("initial.body_relaxation") && e.contains("at most"),
            "{e}"
        );
        let e = with("initial.body_relaxation=-1").unwrap_err().to_string();
        assert!(e.contains("initial.body_relaxation"), "{e}");
    }

    #[test]
    fn body_passes_are_bounded() {
        let with = |set: &str| SceneConfig::from_toml(MINIMAL, "t.toml", &[set.to_string()]);
        let most = format!("pressure.body_passes={MAX_BODY_PASSES}");
        assert_eq!(with(&most).unwrap().pressure.body_passes, MAX_BODY_PASSES);
        let e = with(&format!("pressure.body_passes={}", MAX_BODY_PASSES + 1))
            .unwrap_err()
            .to_string();
        let most = format!("at most {MAX_BODY_PASSES}");
        assert!(
            e.contains("pressure.body_passes") && e.contains(&most),
            "{e}"
        );
    }

    #[test]
    fn density_correction_in_the_positions_needs_a_projection_and_the_term() {
        let with = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            SceneConfig::load_scene("moving_cylinder_re1000", &sets)
        };
        let position = with(&["pressure.density_correction=\"position\""]).unwrap();
        assert_eq!(
            position.pressure.density_correction,
            DensityCorrection::Position
        );
        assert_eq!(
            with(&[]).unwrap().pressure.density_correction,
            DensityCorrection::Velocity
        );
        for sets in [
            &[
                "pressure.density_correction=\"position\"",
                "solver.scheme=\"wcsph\"",
            ][..],
            &[
                "pressure.density_correction=\"position\"",
                "pressure.density_relaxation=0",
            ][..],
        ] {
            let err = with(sets).unwrap_err().to_string();
            assert!(err.contains("pressure.density_correction"), "{err}");
        }
        assert!(with(&["pressure.density_correction=\"positions\""]).is_err());
    }

    #[test]
    fn density_relaxation_is_a_fraction_or_a_time_not_both() {
        let with = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            SceneConfig::from_toml(MINIMAL, "t.toml", &sets)
        };
        let alpha = with(&["pressure.density_relaxation=0.3"]).unwrap();
        assert_eq!(alpha.pressure.density_relaxation_rate(0.01), 0.3 / 0.01);
        assert_eq!(alpha.pressure.density_relaxation_rate(0.005), 0.3 / 0.005);
        let tau = with(&["pressure.density_relaxation_time=0.03"]).unwrap();
        for dt in [0.01, 0.005, 0.0025] {
            assert_eq!(tau.pressure.density_relaxation_rate(dt), 1.0 / 0.03);
        }
        let off = with(&[]).unwrap();
        assert_eq!(off.pressure.density_relaxation_rate(0.01), 0.0);
        let e = with(&[
            "pressure.density_relaxation=0.3",
            "pressure.density_relaxation_time=0.03",
        ])
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("pressure.density_relaxation_time") && e.contains("not both"),
            "{e}"
        );
        for bad in ["-1", "nan", "inf", "1e-320"] {
            let e = with(&[&format!("pressure.density_relaxation_time={bad}")])
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("pressure.density_relaxation_time") && e.contains("≥ 0"),
                "{bad}: {e}"
            );
        }
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let text = MINIMAL.replace("reynolds = 100.0", "reynolds = 100.0\nreynold = 3");
        let e = SceneConfig::from_toml(&text, "t.toml", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("reynold"), "{e}");
        assert!(e.contains("line 7"), "{e}");
    }

    #[test]
    fn wrong_type_is_named() {
        let text = MINIMAL.replace("dx = 0.05", "dx = \"fine\"");
        let e = SceneConfig::from_toml(&text, "t.toml", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 12") && e.contains("expected f64"), "{e}");
    }

    #[test]
    fn missing_file_is_named() {
        let e = SceneConfig::load(Path::new("/nonexistent/scene.toml"), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/scene.toml"), "{e}");
    }

    #[test]
    fn bus_section_is_optional_and_validated_at_the_door() {
        let c = SceneConfig::from_toml(MINIMAL, "t.toml", &[]).unwrap();
        assert_eq!(c.bus, crate::bus::BusConfig::default());
        let text = format!("{MINIMAL}[bus]\nconnect = [\"localhost\"]\n");
        let e = SceneConfig::from_toml(&text, "t.toml", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("bus.connect") && e.contains("localhost"), "{e}");
    }

    #[test]
    fn overrides_are_applied_and_validated() {
        let c = SceneConfig::from_toml(
            MINIMAL,
            "t.toml",
            &[
                "solver.scheme=\"isph-fem\"".into(),
                "resolution.dx=0.025".into(),
            ],
        )
        .unwrap();
        assert_eq!(c.solver.scheme, Scheme::IsphFem);
        assert_eq!(c.resolution.dx, 0.025);
        let e = SceneConfig::from_toml(MINIMAL, "t.toml", &["solver.shceme=wcsph".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("shceme"), "{e}");
        let e = SceneConfig::from_toml(MINIMAL, "t.toml", &["resolution.dx=0.3".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("whole multiple"), "{e}");
    }

    #[test]
    fn overrides_index_the_bodies_by_number() {
        let text = format!(
            "{MINIMAL}\n[[bodies]]\nname = \"c\"\nshape = \"cylinder\"\nradius = 0.1\nposition = [0.5, 0.5]\nmotion = \"fixed\"\n"
        );
        let c = SceneConfig::from_toml(&text, "t.toml", &["bodies.0.radius=0.2".into()]).unwrap();
        assert_eq!(
            c.bodies[0].shape,
            crate::bodies::Shape::Cylinder { radius: 0.2 }
        );
        for bad in ["bodies.1.radius=0.2", "bodies.radius=0.2"] {
            let e = SceneConfig::from_toml(&text, "t.toml", &[bad.into()])
                .unwrap_err()
                .to_string();
            assert!(e.contains("`bodies` is an array of 1"), "{bad}: {e}");
        }
    }

    #[test]
    fn non_finite_and_out_of_range_values_are_refused_naming_the_key() {
        for (set, key) in [
            (
                "solver.shifting_coefficient=nan",
                "solver.shifting_coefficient",
            ),
            (
                "solver.shifting_coefficient=-6",
                "solver.shifting_coefficient",
            ),
            ("solver.delta_sph=nan", "solver.delta_sph"),
            (
                "solver.background_pressure=nan",
                "solver.background_pressure",
            ),
            ("solver.cfl=1e9", "solver.cfl"),
            ("time.dt_max=nan", "time.dt_max"),
            ("time.dt_max=inf", "time.dt_max"),
            ("time.steady_tolerance=-1", "time.steady_tolerance"),
            ("output.vtk_interval=nan", "output.vtk_interval"),
            ("output.snapshot_times=[-1.0]", "output.snapshot_times"),
            ("output.snapshot_times=[nan]", "output.snapshot_times"),
            ("fluid.body_force=[nan, 0.0]", "fluid.body_force"),
            ("domain.walls.top=[inf, 0.0]", "domain.walls.top"),
            ("domain.walls.top=[0.0, 1.0]", "domain.walls.top"),
            ("domain.walls.left=[1.0, 0.0]", "domain.walls.left"),
            (
                "domain.obstacles=[{centre = [0.5, 0.5], size = [0.01, 0.2]}]",
                "domain.obstacles[0].size",
            ),
            ("scene=", "scene"),
            ("output.snapshot_times=[0.5, 30.0]", "output.snapshot_times"),
            (
                "output.snapshot_times=[0.1001, 0.1004]",
                "output.snapshot_times",
            ),
            ("output.vtk_interval=1e-9", "output.vtk_interval"),
            ("fluid.reynolds=1e-9", "fluid.reynolds"),
        ] {
            let e = SceneConfig::from_toml(MINIMAL, "t.toml", &[set.to_string()])
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("--set {set}: {key}:")), "{set}: {e}");
            assert!(e.contains("t.toml"), "{set}: {e}");
        }
    }

    #[test]
    fn an_error_no_override_sets_names_the_overrides_that_may_have_caused_it() {
        let e = SceneConfig::load_scene("cavity4_block_re2500", &["resolution.dx=0.25".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("with --set resolution.dx=0.25: domain.obstacles[0].size"),
            "{e}"
        );
    }

    #[test]
    fn a_cavity_whose_velocity_scale_is_not_its_lid_speed_is_refused() {
        let e = SceneConfig::load_scene("cavity_re100", &["domain.walls.top=[2.0, 0.0]".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("fluid.velocity_scale") && e.contains("Re = 200"),
            "{e}"
        );
        let sets = [
            "domain.walls.top=[2.0, 0.0]".into(),
            "fluid.velocity_scale=2".into(),
        ];
        let c = SceneConfig::load_scene("cavity_re100", &sets).unwrap();
        assert_eq!(c.fluid.viscosity(), 0.02);
    }

    #[test]
    fn a_body_larger_than_its_tank_is_refused_before_it_is_sampled() {
        for (scene, set) in [
            ("cylinder_start", "bodies.0.radius=100"),
            ("cylinder_start", "domain.size=[0.9, 20.0]"),
            ("moving_block_re1000", "bodies.0.size=[40.0, 0.5]"),
        ] {
            let e = SceneConfig::load_scene(scene, &[set.to_string()])
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("bodies[0]") && e.contains("cannot fit"),
                "{set}: {e}"
            );
        }
        for scene in crate::scenes::names() {
            SceneConfig::load_scene(scene, &[]).unwrap();
        }
    }

    #[test]
    fn settings_the_schemes_cannot_run_are_refused_before_the_run() {
        let periodic = ["domain.periodic_x=true".to_string()];
        let e = SceneConfig::from_toml(&MINIMAL.replace("wcsph", "isph-fem"), "t.toml", &periodic)
            .unwrap_err()
            .to_string();
        assert!(e.contains("isph-fem needs walls on all four sides"), "{e}");
        let narrow = [
            "domain.periodic_x=true".to_string(),
            "domain.size=[0.25, 1.0]".to_string(),
        ];
        let e = SceneConfig::from_toml(MINIMAL, "t.toml", &narrow)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("domain.size[0]") && e.contains("3 kernel supports"),
            "{e}"
        );
        let cg = ["pressure.cg_max_iterations=0".to_string()];
        let e = SceneConfig::from_toml(&MINIMAL.replace("wcsph", "isph-sph"), "t.toml", &cg)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--set pressure.cg_max_iterations=0"), "{e}");
        assert!(SceneConfig::from_toml(MINIMAL, "t.toml", &cg).is_ok());
    }

    #[test]
    fn a_type_error_names_the_override_it_comes_from() {
        let sets = [
            "time.end=0.5".to_string(),
            "fluid.reynolds=abc".to_string(),
            "solver.cfl=0.2".to_string(),
        ];
        let e = SceneConfig::from_toml(MINIMAL, "t.toml", &sets)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("--set fluid.reynolds=abc: invalid type"),
            "{e}"
        );
        let e = SceneConfig::from_toml(MINIMAL, "t.toml", &["solver.schme=x".to_string()])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("--set solver.schme=x: unknown field `schme`"),
            "{e}"
        );
        let e = SceneConfig::from_toml(MINIMAL, "t.toml", &["bodies.0.radius=1".to_string()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("the scene has no `bodies` to index"), "{e}");
    }

    #[test]
    fn the_key_at_an_offset_of_a_written_scene() {
        let text = "scene = \"t\"\n[fluid]\nreynolds = 1.0\n[[bodies]]\nname = \"a\"\n[[bodies]]\nname = \"b\"\n[bodies.motion]\nkind = 1\n";
        let at = |needle: &str| key_at(text, text.find(needle).unwrap());
        assert_eq!(at("scene").as_deref(), Some("scene"));
        assert_eq!(at("reynolds").as_deref(), Some("fluid.reynolds"));
        assert_eq!(at("\"a\"").as_deref(), Some("bodies.0.name"));
        assert_eq!(at("\"b\"").as_deref(), Some("bodies.1.name"));
        assert_eq!(at("kind").as_deref(), Some("bodies.1.motion.kind"));
        assert_eq!(key_at(text, text.len()), None);
    }
}
