//! The pressure Poisson interface of the projection schemes: given the
//! divergence of the predicted velocity at the particles, return ∇p at the
//! fluid particles (and p for output). One time loop (the simulation's
//! projection step), two implementations: the thesis's FEM grid
//! (`pressure_fem`) and the SPH-Laplacian matrix (`pressure_sph`).

use crate::kernel::AnyKernel;
use crate::neighbours::CellList;
use crate::operators::{Renorm, Walls};
use crate::particles::Particles;
use crate::timing::PhaseTimes;
use serde::Serialize;

/// What a Poisson solver sees of the particles at time n.
pub struct ProjectionInput<'a> {
    /// Smoothing kernel.
    pub kernel: AnyKernel,
    /// Neighbour structure of the current positions.
    pub cells: &'a CellList,
    /// Particles (positions at time n, sorted by cell).
    pub particles: &'a Particles,
    /// Renormalisation tensors of the fluid particles.
    pub renorm: &'a [Renorm],
    /// Predicted velocity u* of every particle (prescribed for boundaries).
    pub u_star: &'a [[f64; 2]],
    /// Reference density.
    pub rho0: f64,
}

/// Counters of a pressure solver over a run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PressureStats {
    /// Matrix factorizations (1 for the whole run with the FEM grid).
    pub factorizations: u64,
    /// Poisson solves.
    pub solves: u64,
    /// Unknowns of the last solve.
    pub unknowns: usize,
    /// Nonzeros of the Cholesky factor L (isph-fem): 12 bytes each (value
    /// and 32-bit row index), the largest array of the run.
    pub factor_nonzeros: usize,
    /// CG iterations summed over the run (isph-sph).
    pub iterations: u64,
    /// Largest CG iteration count of one solve (isph-sph).
    pub max_iterations: u64,
    /// Solves that hit the iteration cap before the tolerance (isph-sph).
    pub unconverged: u64,
    /// MLS fits that used the full quadratic basis (isph-fem).
    pub mls_quadratic: u64,
    /// MLS fits that fell back to the linear basis (isph-fem).
    pub mls_linear: u64,
    /// MLS fits that fell back to Shepard averaging (isph-fem).
    pub mls_shepard: u64,
    /// FEM nodes with no particle in reach (value set to 0; isph-fem).
    pub mls_empty: u64,
    /// The net source of a step that its Poisson solves cannot honour in the
    /// closed box, (∫D dΩ − ∮(u* − u_wall)·n ds)/|Ω| (1/time): D the nodal
    /// source over ρ/Δt (the MLS of ∇·u* plus the density term), |Ω| the box
    /// with the bodies in it, the wall integral only with
    /// `pressure.wall_flux`; the step's first solve plus its body passes in
    /// the weights they are applied with. The all-Neumann problem has a
    /// solution only without it, so each solve removes it as a uniform
    /// source and the step's velocity keeps it as a uniform dilatation of the
    /// box. RMS over the steps (isph-fem; 0 for the other schemes).
    pub net_source_rms: f64,
    /// Largest |·| of the same over the steps (isph-fem; 0 for the other schemes).
    pub net_source_max: f64,
}

/// A pressure Poisson solver of the projection step.
pub trait PoissonProjection: Send + Sync {
    /// Solves ∇²p = (ρ/Δt) ∇·u* for the divergence `div` at the fluid
    /// particles; writes ∇p at the fluid particles into `grad_p` and p at every
    /// particle into `p`. Adds its phase times to `timing`.
    fn solve(
        &mut self,
        input: &ProjectionInput,
        div: &[f64],
        dt: f64,
        grad_p: &mut [[f64; 2]],
        p: &mut [f64],
        timing: &mut PhaseTimes,
    ) -> Result<(), String>;

    /// A pass near the bodies after the step's correction: as [`Self::solve`]
    /// for a divergence `div` that is zero outside the boxes of `region`, so
    /// that a solver may transfer it there only; the solver keeps its
    /// pressure field as the step's next pass ([`Self::add_passes`]).
    #[allow(clippy::too_many_arguments)]
    fn solve_near(
        &mut self,
        input: &ProjectionInput,
        div: &[f64],
        dt: f64,
        _region: &[[[f64; 2]; 2]],
        grad_p: &mut [[f64; 2]],
        p: &mut [f64],
        timing: &mut PhaseTimes,
    ) -> Result<(), String> {
        self.solve(input, div, dt, grad_p, p, timing)
    }

    /// Adds Σ_k w_k (pass k's pressure) to the step's pressure field and
    /// forgets the passes.
    fn add_passes(&mut self, _weights: &[f64]) {}

    /// ∇q at the fluid particles for a source `source` (a divergence, as in
    /// `solve`), with homogeneous Neumann walls: the density-invariant
    /// term as a displacement of the positions
    /// (`pressure.density_correction = "position"`). The step's pressure
    /// field (`pressure_at`, the body force) is left as `solve` made it.
    fn solve_displacement(
        &mut self,
        input: &ProjectionInput,
        source: &[f64],
        dt: f64,
        grad_q: &mut [[f64; 2]],
        q: &mut [f64],
        timing: &mut PhaseTimes,
    ) -> Result<(), String> {
        self.solve(input, source, dt, grad_q, q, timing)
    }

    /// The step's pressure field at `x` (its solve and passes), where the
    /// solver has a field between the particles: the FEM grid does, the SPH
    /// Poisson matrix does not (None).
    fn pressure_at(&self, _x: [f64; 2]) -> Option<f64> {
        None
    }

    /// Counters so far.
    fn stats(&self) -> PressureStats;

    /// Which wall treatment the divergence source must use: `Excluded` when
    /// the solver imposes the wall flux itself as a Neumann condition.
    fn divergence_walls(&self) -> Walls {
        Walls::Included
    }
}
