//! Wall-clock time spent in each phase of the step, summed over a run.

use serde::Serialize;
use std::time::Instant;

/// Seconds per phase, summed over all steps.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PhaseTimes {
    /// Cell binning, sort and permutation.
    pub neighbours: f64,
    /// Renormalisation tensors (projection schemes).
    pub renormalisation: f64,
    /// Density and equation of state, wall extrapolation.
    pub density: f64,
    /// Momentum rates: pressure, viscous and body forces (WCSPH); viscous predictor (projection).
    pub forces: f64,
    /// Renormalised divergence of the predicted velocity.
    pub divergence: f64,
    /// Particle → FEM node transfer (MLS).
    pub p2g: f64,
    /// Pressure Poisson solve (back-substitution, or CG for isph-sph).
    pub solve: f64,
    /// SPH Poisson assembly (isph-sph).
    pub assembly: f64,
    /// Pressure gradient at the particles (FEM node → particle, or SPH gradient).
    pub g2p: f64,
    /// Kicks, drift, correction, wall guard.
    pub integration: f64,
    /// Particle shifting.
    pub shifting: f64,
    /// The force of the fluid on the bodies.
    pub body_forces: f64,
    /// Divergence and energy diagnostics.
    pub diagnostics: f64,
}

impl PhaseTimes {
    /// Every phase with its name, in step order.
    pub fn entries(&self) -> [(&'static str, f64); 13] {
        [
            ("neighbours", self.neighbours),
            ("renormalisation", self.renormalisation),
            ("density", self.density),
            ("forces", self.forces),
            ("divergence", self.divergence),
            ("p2g", self.p2g),
            ("assembly", self.assembly),
            ("solve", self.solve),
            ("g2p", self.g2p),
            ("integration", self.integration),
            ("shifting", self.shifting),
            ("body_forces", self.body_forces),
            ("diagnostics", self.diagnostics),
        ]
    }

    /// Sum of all phases.
    pub fn total(&self) -> f64 {
        self.entries().iter().map(|(_, t)| t).sum()
    }
}

/// Adds the time since `start` to `slot` and restarts the clock.
#[inline]
pub fn lap(start: &mut Instant, slot: &mut f64) {
    let now = Instant::now();
    *slot += (now - *start).as_secs_f64();
    *start = now;
}
