//! The thesis's pressure step (ch. 5, Steps 4–6; DESIGN §2 steps 3–5): MLS
//! from the particles to the nodes of a fixed Q8 grid, a Galerkin Poisson solve
//! with the stiffness factored once, and ∇p back at the particles.

use crate::bodies::in_any_box;
use crate::error::SimError;
use crate::fem::{BoundaryEdge, PoissonSolver, Q8Grid, add_boundary_load};
use crate::fem_internal::InternalNodeMls;
use crate::mls::{FIT_BATCH, MlsFallbackCounts, MlsSettings, fit_batch, fluid_mls};
use crate::neighbours::CellList;
use crate::operators::Walls;
use crate::particles::Kind;
use crate::projection::{PoissonProjection, PressureStats, ProjectionInput};
use crate::scene::Geometry;
use crate::timing::{PhaseTimes, lap};
use protocol::config::{GradientRoute, SceneConfig};
use rayon::prelude::*;
use std::time::Instant;

/// FEM pressure Poisson solver on a fixed structured Q8 grid over the box.
pub struct FemPressure {
    solver: PoissonSolver,
    /// The thesis's sub-node route for ∇p, when configured.
    internal: Option<InternalNodeMls>,
    nodes: Vec<[f64; 2]>,
    mls: MlsSettings,
    node_div: Vec<f64>,
    /// The particles as sources of the MLS to the nodes: positions (wall
    /// particles at infinity) and values.
    source_pos: Vec<[f64; 2]>,
    source_value: Vec<f64>,
    /// Boundary sides with the velocity of their wall, when the wall flux is imposed.
    wall_flux: Option<Vec<(BoundaryEdge, [f64; 2])>>,
    boundary_load: Vec<f64>,
    node_source: Vec<f64>,
    node_p: Vec<f64>,
    /// The step's pressure: its first solve plus the passes near the bodies.
    step_p: Vec<f64>,
    /// The pressure fields of the step's passes, until they are added.
    passes: Vec<Vec<f64>>,
    counts: MlsFallbackCounts,
    solves: u64,
    /// The net source of the steps before the last (`PressureStats::net_source_rms`).
    net_source: NetSource,
    /// The last step's: its first solve's, plus its passes' once added.
    step_net_source: Option<f64>,
    /// The net source of each of the last step's passes, until they are added.
    pass_net_sources: Vec<f64>,
}

/// The net source of the steps: how many, the sum of their squares and the
/// largest |·|.
#[derive(Debug, Clone, Copy, Default)]
struct NetSource {
    steps: u64,
    sum_squares: f64,
    max: f64,
}

impl NetSource {
    fn add(&mut self, value: f64) {
        self.steps += 1;
        self.sum_squares += value * value;
        self.max = self.max.max(value.abs());
    }

    fn rms(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            (self.sum_squares / self.steps as f64).sqrt()
        }
    }
}

impl FemPressure {
    /// Builds the grid of the box and factors its stiffness matrix (a box
    /// with walls on all four sides: [`SceneConfig::validate`] refuses a
    /// periodic one for isph-fem).
    pub fn new(config: &SceneConfig, geometry: &Geometry) -> Result<Self, SimError> {
        let dx = config.resolution.dx;
        let element = config.pressure.element_size_over_dx * dx;
        let nex = ((geometry.size[0] / element).round() as usize).max(2);
        let ney = ((geometry.size[1] / element).round() as usize).max(2);
        let setup = |e: crate::fem::FemError| SimError::Setup(format!("FEM grid: {e}"));
        let grid = Q8Grid::new([0.0, 0.0], geometry.size, nex, ney).map_err(setup)?;
        let nodes = grid.node_positions();
        let internal = match config.pressure.gradient {
            GradientRoute::ShapeFunctions => None,
            GradientRoute::InternalNodes => Some(
                InternalNodeMls::new(
                    &grid,
                    config.pressure.internal_nodes,
                    config.pressure.internal_radius_over_element * element,
                )
                .map_err(setup)?,
            ),
        };
        let walls = &config.domain.walls;
        let wall_flux = config.pressure.wall_flux.then(|| {
            grid.boundary_edges()
                .into_iter()
                .map(|edge| {
                    // Outward normals are exactly ±x or ±y on the box.
                    let velocity = if edge.normal[1] < -0.5 {
                        walls.bottom
                    } else if edge.normal[1] > 0.5 {
                        walls.top
                    } else if edge.normal[0] < -0.5 {
                        walls.left
                    } else {
                        walls.right
                    };
                    (edge, velocity)
                })
                .collect()
        });
        let solver = PoissonSolver::new(&grid).map_err(setup)?;
        let n = nodes.len();
        Ok(Self {
            solver,
            internal,
            wall_flux,
            boundary_load: vec![0.0; n],
            nodes,
            mls: MlsSettings {
                radius: config.pressure.mls_radius_over_dx * dx,
                min_reciprocal_condition: config.pressure.mls_min_reciprocal_condition,
            },
            node_div: vec![0.0; n],
            source_pos: Vec::new(),
            source_value: Vec::new(),
            node_source: vec![0.0; n],
            node_p: vec![0.0; n],
            step_p: vec![0.0; n],
            passes: Vec::new(),
            counts: MlsFallbackCounts::default(),
            solves: 0,
            net_source: NetSource::default(),
            step_net_source: None,
            pass_net_sources: Vec::new(),
        })
    }

    /// Nodal pressure of the last solve.
    pub fn nodal_pressure(&self) -> &[f64] {
        &self.node_p
    }

    /// ∮ Nᵢ ∂p/∂n ds with ∂p/∂n = (ρ/Δt)(u* − u_wall)·n on every wall side,
    /// u* at the side's nodes by MLS of the fluid particles' predicted velocity.
    fn wall_flux_load(&mut self, input: &ProjectionInput, dt: f64) {
        let Some(edges) = &self.wall_flux else {
            return;
        };
        let particles = input.particles;
        let settings = &self.mls;
        let nodes = &self.nodes;
        let u_star = input.u_star;
        let scale = input.rho0 / dt;
        let flux: Vec<[f64; 3]> = edges
            .par_iter()
            .map(|(edge, wall)| {
                edge.nodes.map(|node| {
                    let fit =
                        fluid_mls(input.cells, particles, settings, nodes[node], |j| u_star[j]);
                    fit.map_or(0.0, |u| {
                        let n = edge.normal;
                        scale * ((u[0] - wall[0]) * n[0] + (u[1] - wall[1]) * n[1])
                    })
                })
            })
            .collect();
        self.boundary_load.iter_mut().for_each(|b| *b = 0.0);
        let sides: Vec<BoundaryEdge> = edges.iter().map(|(e, _)| *e).collect();
        add_boundary_load(&sides, &flux, &mut self.boundary_load);
    }

    /// MLS of the particle divergence at every FEM node (thesis Step 4), or
    /// at the nodes inside the boxes of `region` (the others get 0).
    /// Fluid particles carry their divergence; obstacle and body particles
    /// carry 0, the divergence of a rigid (or solenoidal) body motion in the
    /// fictitious domain; wall particles take no part (their position is
    /// made infinite in the fits' copy).
    fn particles_to_nodes(
        &mut self,
        input: &ProjectionInput,
        div: &[f64],
        region: Option<&[[[f64; 2]; 2]]>,
    ) {
        let particles = input.particles;
        let n = particles.len();
        self.source_pos.resize(n, [0.0; 2]);
        self.source_value.resize(n, 0.0);
        self.source_pos
            .par_iter_mut()
            .zip(self.source_value.par_iter_mut())
            .enumerate()
            .for_each(|(j, (x, v))| {
                (*x, *v) = match particles.kind[j] {
                    Kind::Fluid => (particles.pos[j], div[j]),
                    Kind::Obstacle | Kind::Body => (particles.pos[j], 0.0),
                    Kind::Wall => ([f64::INFINITY; 2], 0.0),
                };
            });
        let sources = NodeSources {
            cells: input.cells,
            pos: &self.source_pos,
            value: &self.source_value,
            settings: &self.mls,
            region,
        };
        let counts = self
            .nodes
            .par_chunks(FIT_BATCH)
            .zip(self.node_div.par_chunks_mut(FIT_BATCH))
            .map(|(nodes, out)| sources.fit(nodes, out))
            .reduce(MlsFallbackCounts::default, MlsFallbackCounts::merge);
        self.counts = self.counts.merge(counts);
    }
}

/// The particles as sources of the MLS fits at the nodes, binned in `cells`
/// at `pos` (wall particles at infinity), particle j carrying `value[j]`;
/// only the nodes inside the boxes of `region` are fitted (when given).
struct NodeSources<'a> {
    cells: &'a CellList,
    pos: &'a [[f64; 2]],
    value: &'a [f64],
    settings: &'a MlsSettings,
    region: Option<&'a [[[f64; 2]; 2]]>,
}

impl NodeSources<'_> {
    /// The fits at a batch of nodes into `out` (0 outside the region), and
    /// their bases counted; compiled for AVX2 when the CPU has it (IEEE
    /// arithmetic in the same order gives the same bits in any lane width).
    fn fit(&self, nodes: &[[f64; 2]], out: &mut [f64]) -> MlsFallbackCounts {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.fit_avx2(nodes, out) };
        }
        self.fit_portable(nodes, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn fit_avx2(&self, nodes: &[[f64; 2]], out: &mut [f64]) -> MlsFallbackCounts {
        self.fit_portable(nodes, out)
    }

    #[inline(always)]
    fn fit_portable(&self, nodes: &[[f64; 2]], out: &mut [f64]) -> MlsFallbackCounts {
        // The nodes of the batch in the region, and where their fits go.
        let mut targets = [[0.0; 2]; FIT_BATCH];
        let mut slots = [0; FIT_BATCH];
        let mut inside = 0;
        for (k, (&node, o)) in nodes.iter().zip(out.iter_mut()).enumerate() {
            *o = 0.0;
            if self.region.is_none_or(|boxes| in_any_box(boxes, node)) {
                targets[inside] = node;
                slots[inside] = k;
                inside += 1;
            }
        }
        let fits = fit_batch(
            self.cells,
            self.pos,
            self.value,
            self.settings,
            &targets[..inside],
        );
        let mut counts = MlsFallbackCounts::default();
        for (&k, fit) in slots[..inside].iter().zip(fits) {
            out[k] = fit.map_or(0.0, |f| f.value);
            counts.add(fit.map(|f| f.basis));
        }
        counts
    }
}

impl FemPressure {
    /// One solve: p2g at the nodes in `region` (every node when None), the
    /// Poisson solve, ∇p and p at the particles; returns the solve's net
    /// source as a divergence (`PressureStats::net_source_rms`). The wall
    /// flux of `pressure.wall_flux` is imposed when `with_wall_flux`, else
    /// the walls are homogeneous Neumann.
    #[allow(clippy::too_many_arguments)]
    fn solve_in(
        &mut self,
        input: &ProjectionInput,
        div: &[f64],
        dt: f64,
        region: Option<&[[[f64; 2]; 2]]>,
        with_wall_flux: bool,
        grad_p: &mut [[f64; 2]],
        p: &mut [f64],
        timing: &mut PhaseTimes,
    ) -> Result<f64, String> {
        let mut clock = Instant::now();
        self.particles_to_nodes(input, div, region);
        lap(&mut clock, &mut timing.p2g);
        // K p = −(ρ/Δt) M D + ∮ N ∂p/∂n (DESIGN §2 step 4): homogeneous Neumann
        // walls (the thesis) or the wall flux (`pressure.wall_flux`).
        let scale = input.rho0 / dt;
        for (s, d) in self.node_source.iter_mut().zip(&self.node_div) {
            *s = scale * d;
        }
        let with_wall_flux = with_wall_flux && self.wall_flux.is_some();
        if with_wall_flux {
            self.wall_flux_load(input, dt);
        }
        let load = with_wall_flux.then_some(self.boundary_load.as_slice());
        let report = self
            .solver
            .solve_with_load(&self.node_source, load, &mut self.node_p)
            .map_err(|e| e.to_string())?;
        self.solves += 1;
        if !self.node_p.iter().all(|v| v.is_finite()) {
            return Err("non-finite nodal pressure (is the divergence finite?)".to_string());
        }
        // The net source as a divergence: what the velocity keeps of this solve.
        let net_source = report.mean_source_removed / scale;
        lap(&mut clock, &mut timing.solve);
        // ∇p_h at every fluid particle (step 5): from the element's shape
        // functions, or by the thesis's sub-nodes and MLS (Steps 5–6).
        if let Some(internal) = &mut self.internal {
            internal.update(&self.node_p).map_err(|e| e.to_string())?;
        }
        let grid = self.solver.grid();
        let internal = self.internal.as_ref();
        let node_p = &self.node_p;
        let particles = input.particles;
        grad_p
            .par_iter_mut()
            .zip(p.par_iter_mut())
            .enumerate()
            .for_each(|(i, (g, pi))| {
                let x = particles.pos[i];
                (*pi, *g) = match (particles.kind[i], internal) {
                    (Kind::Fluid, None) => grid.value_and_gradient(node_p, x),
                    (Kind::Fluid, Some(route)) => {
                        (grid.interpolate(node_p, x), route.gradient_at(x))
                    }
                    _ => (grid.interpolate(node_p, x), [0.0; 2]),
                };
            });
        lap(&mut clock, &mut timing.g2p);
        Ok(net_source)
    }
}

impl PoissonProjection for FemPressure {
    fn solve(
        &mut self,
        input: &ProjectionInput,
        div: &[f64],
        dt: f64,
        grad_p: &mut [[f64; 2]],
        p: &mut [f64],
        timing: &mut PhaseTimes,
    ) -> Result<(), String> {
        let net_source = self.solve_in(input, div, dt, None, true, grad_p, p, timing)?;
        if let Some(last) = self.step_net_source.replace(net_source) {
            self.net_source.add(last);
        }
        self.step_p.clone_from(&self.node_p);
        self.passes.clear();
        self.pass_net_sources.clear();
        Ok(())
    }

    fn solve_near(
        &mut self,
        input: &ProjectionInput,
        div: &[f64],
        dt: f64,
        region: &[[[f64; 2]; 2]],
        grad_p: &mut [[f64; 2]],
        p: &mut [f64],
        timing: &mut PhaseTimes,
    ) -> Result<(), String> {
        let net_source = self.solve_in(input, div, dt, Some(region), true, grad_p, p, timing)?;
        self.passes.push(self.node_p.clone());
        self.pass_net_sources.push(net_source);
        Ok(())
    }

    fn solve_displacement(
        &mut self,
        input: &ProjectionInput,
        source: &[f64],
        dt: f64,
        grad_q: &mut [[f64; 2]],
        q: &mut [f64],
        timing: &mut PhaseTimes,
    ) -> Result<(), String> {
        // No wall flux: a density error is spread by moving particles within
        // the box, not through its walls. Its net source is not the step's.
        self.solve_in(input, source, dt, None, false, grad_q, q, timing)
            .map(|_| ())
    }

    fn add_passes(&mut self, weights: &[f64]) {
        for (pass, w) in self.passes.iter().zip(weights) {
            for (total, v) in self.step_p.iter_mut().zip(pass) {
                *total += w * v;
            }
        }
        if let Some(step) = &mut self.step_net_source {
            *step += weights
                .iter()
                .zip(&self.pass_net_sources)
                .map(|(w, v)| w * v)
                .sum::<f64>();
        }
        self.passes.clear();
        self.pass_net_sources.clear();
    }

    fn pressure_at(&self, x: [f64; 2]) -> Option<f64> {
        Some(self.solver.grid().interpolate(&self.step_p, x))
    }

    fn divergence_walls(&self) -> Walls {
        if self.wall_flux.is_some() {
            Walls::Excluded
        } else {
            Walls::Included
        }
    }

    fn stats(&self) -> PressureStats {
        let mut net_source = self.net_source;
        if let Some(last) = self.step_net_source {
            net_source.add(last);
        }
        PressureStats {
            factorizations: self.solver.factorizations() as u64,
            solves: self.solves,
            unknowns: self.nodes.len(),
            factor_nonzeros: self.solver.factor_nonzeros(),
            mls_quadratic: self.counts.quadratic as u64,
            mls_linear: self.counts.linear as u64,
            mls_shepard: self.counts.shepard as u64,
            mls_empty: self.counts.empty as u64,
            net_source_rms: net_source.rms(),
            net_source_max: net_source.max,
            ..PressureStats::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::operators::{self, Renorm};
    use crate::simulation::Simulation;
    use protocol::config::SceneConfig;
    use std::f64::consts::PI;

    /// A closed unit box of isph-fem at dx = 1/40, ρ = 1000 (homogeneous
    /// Neumann walls: no wall flux), and its FEM solver.
    fn unit_box() -> (Simulation, FemPressure, Vec<Renorm>) {
        let text = "scene = \"t\"\n[solver]\nscheme = \"isph-fem\"\n[fluid]\nreynolds = 100.0\n\
                    density = 1000.0\n[domain]\nsize = [1.0, 1.0]\n[resolution]\ndx = 0.025\n\
                    [time]\nend = 1.0\n";
        let config = SceneConfig::from_toml(text, "test.toml", &[]).expect("valid scene");
        let sim = Simulation::new(config).expect("simulation");
        let solver = FemPressure::new(&sim.config, &sim.geometry).expect("grid");
        let mut renorm = vec![operators::IDENTITY; sim.particles.len()];
        operators::renormalisation(&sim.cells, &sim.particles, &mut renorm);
        (sim, solver, renorm)
    }

    /// One solve of the particle divergence `div(x)`, a step's first when
    /// `region` is None, else one of its passes in those boxes.
    fn solve(
        sim: &Simulation,
        solver: &mut FemPressure,
        renorm: &[Renorm],
        region: Option<&[[[f64; 2]; 2]]>,
        div: impl Fn([f64; 2]) -> f64,
    ) {
        let p = &sim.particles;
        let input = ProjectionInput {
            kernel: sim.kernel,
            cells: &sim.cells,
            particles: p,
            renorm,
            u_star: &p.vel,
            rho0: sim.config.fluid.density,
        };
        let d: Vec<f64> = (0..p.len())
            .map(|i| {
                if p.kind[i] == Kind::Fluid {
                    div(p.pos[i])
                } else {
                    0.0
                }
            })
            .collect();
        let (mut grad_p, mut pressure) = (vec![[0.0; 2]; p.len()], vec![0.0; p.len()]);
        let timing = &mut PhaseTimes::default();
        match region {
            None => solver.solve(&input, &d, 0.01, &mut grad_p, &mut pressure, timing),
            Some(r) => solver.solve_near(&input, &d, 0.01, r, &mut grad_p, &mut pressure, timing),
        }
        .expect("solve");
    }

    /// The net source (RMS, max) of one step that solves `div(x)`.
    fn net_source_of(div: impl Fn([f64; 2]) -> f64) -> (f64, f64) {
        let (sim, mut solver, renorm) = unit_box();
        solve(&sim, &mut solver, &renorm, None, div);
        let stats = solver.stats();
        (stats.net_source_rms, stats.net_source_max)
    }

    #[test]
    fn the_net_source_is_the_part_of_the_divergence_the_closed_box_cannot_take() {
        // A uniform divergence is all net source: fluid made in a closed box.
        let (rms, max) = net_source_of(|_| 0.7);
        assert!(
            (rms - 0.7).abs() < 1e-9 && (max - 0.7).abs() < 1e-9,
            "{rms} {max}"
        );
        // x² over the unit box: 1/3 (exact for the nodal fit and the
        // quadrature, both quadratic).
        let (_, max) = net_source_of(|[x, _]| x * x);
        assert!((max - 1.0 / 3.0).abs() < 1e-6, "{max}");
        // cos πx cos πy integrates to zero over the box: none.
        let (_, max) = net_source_of(|[x, y]| (PI * x).cos() * (PI * y).cos());
        assert!(max < 1e-3, "{max}");
    }

    #[test]
    fn the_net_source_of_a_step_adds_its_passes_in_their_weights_and_steps_are_averaged() {
        let (sim, mut solver, renorm) = unit_box();
        let whole = [[[0.0, 0.0], [1.0, 1.0]]];
        // Step 1: 0.7, and a pass of 0.2 applied with weight 0.5: 0.8.
        solve(&sim, &mut solver, &renorm, None, |_| 0.7);
        solve(&sim, &mut solver, &renorm, Some(&whole), |_| 0.2);
        solver.add_passes(&[0.5]);
        let stats = solver.stats();
        assert!((stats.net_source_max - 0.8).abs() < 1e-9, "{stats:?}");
        // Step 2: −0.6, no passes. RMS of 0.8 and −0.6: √0.5; largest 0.8.
        solve(&sim, &mut solver, &renorm, None, |_| -0.6);
        let stats = solver.stats();
        assert!(
            (stats.net_source_rms - 0.5f64.sqrt()).abs() < 1e-9,
            "{stats:?}"
        );
        assert!((stats.net_source_max - 0.8).abs() < 1e-9, "{stats:?}");
    }
}
