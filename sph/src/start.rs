//! The relaxed fluid start around bodies (`initial.body_relaxation`). Cut
//! half a spacing off each body's outline ([`crate::scene`]), the fluid
//! lattice leaves the first fluid particle one to two spacings from the
//! body's outer particles next to a curved or inclined surface, and the
//! summation density there up to a fifth below ρ0 (a NACA0012 at L/50: 88
//! fluid particles below 0.95 ρ0, 13 particles' worth of fluid missing). The
//! projection's density term draws that fluid in from the whole closed tank,
//! which sets all of it moving and kicks a free swimmer (README, Stability).
//! The relaxed start cuts the lattice at the outline itself, which leaves
//! the fluid's volume right, and before step 1 moves the fluid particles
//! within reach of a body down the gradient of the kernel concentration,
//! walls and bodies held, until the gaps close (as SPHinXsys relaxes its
//! particles around complex geometry before a run).

use crate::bodies::{BodySet, in_any_box};
use crate::guard;
use crate::kernel::Kernel;
use crate::neighbours::CellList;
use crate::operators;
use crate::particles::{Kind, Particles};
use crate::scene::Geometry;
use crate::shifting::{MAX_SHIFT_OVER_DX, capped};
use rayon::prelude::*;
use serde::Serialize;

/// δr_i = −C h² Σ_j V_j ∇W_ij per iteration, the concentration gradient of
/// Lind et al. 2012 (eq. 8) without its anti-clumping term.
const STEP_OVER_H2: f64 = 0.25;

/// How far beyond a kernel support round a body's particles the fluid may
/// move, in spacings; the statistics watch one support further out.
const REACH_OVER_DX: f64 = 1.0;

/// What the relaxation did to the fluid near the bodies. Densities are
/// summation densities over ρ0 as the density term takes it (the lattice's
/// own, [`crate::simulation`]), over the fluid within a kernel support of
/// the moved region.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StartRelaxation {
    /// Iterations run.
    pub iterations: usize,
    /// Fluid particles it may move (within reach of a body).
    pub movable: usize,
    /// Σ (1 − ρ_i/ρ0) near the bodies on the lattice cut at the outline.
    pub deficit_before: f64,
    /// The same after the relaxation.
    pub deficit_after: f64,
    /// Smallest ρ_i/ρ0 near the bodies on the cut lattice.
    pub min_density_before: f64,
    /// Smallest ρ_i/ρ0 near the bodies after.
    pub min_density_after: f64,
    /// Smallest distance of a fluid particle to a body's outline after, over dx.
    pub min_clearance: f64,
    /// Fluid particles inside a body's outline after (refused when any).
    pub inside: usize,
}

/// Relaxes, for `iterations`, the fluid particles within a kernel support
/// and a spacing of a body's particles, sorted by `cells` (re-sorted here
/// each iteration; walls reflect and periodic axes wrap as in a step);
/// `rho_lattice` is the summation density of a particle inside the lattice.
/// An error when fluid ends inside a body.
#[allow(clippy::too_many_arguments)]
pub fn relax_near_bodies<K: Kernel>(
    k: &K,
    geometry: &Geometry,
    cells: &mut CellList,
    particles: &mut Particles,
    bodies: &BodySet,
    dx: f64,
    rho_lattice: f64,
    iterations: usize,
) -> Result<StartRelaxation, String> {
    let reach = k.support() + REACH_OVER_DX * dx;
    let moving = bodies.bounds(reach);
    let watched = bodies.bounds(reach + k.support());
    let fluid_in = |boxes: &[[[f64; 2]; 2]], p: &Particles, i: usize| {
        p.kind[i] == Kind::Fluid && in_any_box(boxes, p.pos[i])
    };
    // Σ (1 − ρ/ρ0) and min ρ/ρ0 over the watched fluid, from the pairs
    // listed for the current positions.
    let mut density = vec![0.0; particles.len()];
    let mut density_stats = |cells: &CellList, p: &Particles| -> (f64, f64) {
        operators::summation_density(k, cells, p, &mut density);
        let ratios: Vec<f64> = (0..p.len())
            .filter(|&i| fluid_in(&watched, p, i))
            .map(|i| density[i] / rho_lattice)
            .collect();
        // Summed in cell order: the same bits for any thread count.
        let deficit = ratios.iter().map(|r| 1.0 - r).sum();
        (
            deficit,
            ratios.iter().copied().fold(f64::INFINITY, f64::min),
        )
    };
    let movable = (0..particles.len())
        .filter(|&i| fluid_in(&moving, particles, i))
        .count();
    // The caller sorted the particles; each iteration re-sorts and re-lists
    // after moving them.
    cells.build_pairs(&particles.pos);
    let (deficit_before, min_density_before) = density_stats(cells, particles);
    let cap = MAX_SHIFT_OVER_DX * dx;
    let scale = -STEP_OVER_H2 * k.h() * k.h();
    let mut shift = vec![[0.0; 2]; particles.len()];
    for _ in 0..iterations {
        let (p, c) = (&*particles, &*cells);
        let volume = p.volumes();
        shift.par_iter_mut().enumerate().for_each(|(i, d)| {
            *d = [0.0; 2];
            if !fluid_in(&moving, p, i) {
                return;
            }
            let mut g = [0.0; 2];
            c.for_each_neighbour(i, |j, r, r2| {
                if j != i {
                    let f = volume[j] * k.grad_factor(r2.sqrt());
                    g[0] += f * r[0];
                    g[1] += f * r[1];
                }
            });
            *d = capped([scale * g[0], scale * g[1]], cap);
        });
        for (x, d) in particles.pos.iter_mut().zip(&shift) {
            x[0] += d[0];
            x[1] += d[1];
        }
        guard::reflect_at_walls(geometry, particles);
        particles.permute(cells.sort_order(&particles.pos));
        cells.build_pairs(&particles.pos);
    }
    let (deficit_after, min_density_after) = density_stats(cells, particles);
    let p = &*particles;
    let (min_clearance, inside) = (0..p.len())
        .into_par_iter()
        .filter(|&i| fluid_in(&watched, p, i))
        .map(|i| {
            let x = p.pos[i];
            let inside = (0..bodies.states.len()).any(|b| bodies.encloses(b, x)) as usize;
            let distance = (0..bodies.states.len())
                .map(|b| bodies.outline_distance(b, x))
                .fold(f64::INFINITY, f64::min);
            (distance / dx, inside)
        })
        .reduce(|| (f64::INFINITY, 0), |a, b| (a.0.min(b.0), a.1 + b.1));
    if inside > 0 {
        return Err(format!(
            "initial.body_relaxation = {iterations} left {inside} fluid particles inside a body"
        ));
    }
    Ok(StartRelaxation {
        iterations,
        movable,
        deficit_before,
        deficit_after,
        min_density_before,
        min_density_after,
        min_clearance,
        inside,
    })
}
