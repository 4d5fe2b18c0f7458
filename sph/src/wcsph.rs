//! Weakly compressible SPH (thesis ch. 2 and eq. 4.0.19): Tait equation of
//! state, continuity or summation density, optional δ-SPH density diffusion.

use crate::kernel::Kernel;
use crate::neighbours::CellList;
use crate::particles::{Kind, Particles};
use rayon::prelude::*;

/// Tait equation of state P = B[(ρ/ρ0)^γ − 1] + p_b (thesis eq. 2.0.1), γ = 7.
#[derive(Debug, Clone, Copy)]
pub struct Tait {
    /// Reference density ρ0.
    pub rho0: f64,
    /// Sound speed c0.
    pub c0: f64,
    /// Background pressure p_b.
    pub background: f64,
}

impl Tait {
    const GAMMA: f64 = 7.0;

    /// B = c0² ρ0 / γ.
    pub fn stiffness(&self) -> f64 {
        self.c0 * self.c0 * self.rho0 / Self::GAMMA
    }

    /// Pressure of a density.
    #[inline(always)]
    pub fn pressure(&self, rho: f64) -> f64 {
        self.stiffness() * ((rho / self.rho0).powi(7) - 1.0) + self.background
    }

    /// Density of a pressure (inverse of [`Tait::pressure`]), floored at 0.1 ρ0.
    #[inline(always)]
    pub fn density(&self, p: f64) -> f64 {
        let x = ((p - self.background) / self.stiffness() + 1.0).max(1e-7);
        self.rho0 * x.powf(1.0 / Self::GAMMA)
    }
}

/// Rates of the weakly compressible scheme for every fluid particle, in one
/// pass over the pairs: momentum (pressure, thesis eq. 4.0.19 with its minus
/// sign; Morris viscosity; body force) and continuity (thesis eq. 4.0.14) with
/// the Molteni & Colagrossi 2009 δ-SPH diffusion when `delta > 0`.
/// `wall_vel` is the velocity each particle shows in the viscous term (the
/// fluid's own at fluid particles, as [`crate::operators::wall_extrapolation`]
/// leaves it); `p_over_rho2` is a work array for p/ρ² per particle.
#[allow(clippy::too_many_arguments)]
pub fn rates<K: Kernel>(
    k: &K,
    cells: &CellList,
    particles: &mut Particles,
    wall_vel: &[[f64; 2]],
    nu: f64,
    body_force: [f64; 2],
    delta_h_c0: f64,
    p_over_rho2: &mut Vec<f64>,
) {
    let eta2 = 0.01 * k.h() * k.h();
    p_over_rho2.resize(particles.len(), 0.0);
    p_over_rho2
        .par_iter_mut()
        .zip(particles.p.par_iter().zip(particles.rho.par_iter()))
        .for_each(|(t, (&p, &rho))| *t = p / (rho * rho));
    let (vel, rho, mass, kind) = (
        &particles.vel,
        &particles.rho,
        &particles.mass,
        &particles.kind,
    );
    let p_over_rho2 = &*p_over_rho2;
    particles
        .acc
        .par_iter_mut()
        .zip(particles.drho.par_iter_mut())
        .enumerate()
        .for_each(|(i, (acc, drho))| {
            if kind[i] != Kind::Fluid {
                *acc = [0.0; 2];
                *drho = 0.0;
                return;
            }
            let (ui, rhoi) = (vel[i], rho[i]);
            let pi_term = p_over_rho2[i];
            let mut a = body_force;
            let mut d = 0.0;
            cells.for_each_neighbour_weighted(
                i,
                |_, r2| k.grad_factor(r2.sqrt()),
                |j, r, r2, f| {
                    if j == i {
                        return;
                    }
                    let mj = mass[j];
                    let rhoj = rho[j];
                    let pressure = -mj * (pi_term + p_over_rho2[j]) * f;
                    let uj = wall_vel[j];
                    let visc = mj * 4.0 * nu * f * r2 / ((rhoi + rhoj) * (r2 + eta2));
                    a[0] += pressure * r[0] + visc * (ui[0] - uj[0]);
                    a[1] += pressure * r[1] + visc * (ui[1] - uj[1]);
                    // Continuity with the prescribed wall velocity (no penetration).
                    let uw = vel[j];
                    d += mj * f * ((ui[0] - uw[0]) * r[0] + (ui[1] - uw[1]) * r[1]);
                    if delta_h_c0 > 0.0 {
                        // 2 (ρ_j − ρ_i) r_ji·∇_iW / r² V_j = −2 (ρ_j − ρ_i) F V_j.
                        d -= delta_h_c0 * 2.0 * (rhoj - rhoi) * f * mj / rhoj;
                    }
                },
            );
            *acc = a;
            *drho = d;
        });
}

/// Pressure of every fluid particle from its density.
pub fn equation_of_state(eos: &Tait, particles: &mut Particles) {
    let kind = &particles.kind;
    particles
        .p
        .par_iter_mut()
        .zip(particles.rho.par_iter())
        .enumerate()
        .for_each(|(i, (p, &rho))| {
            if kind[i] == Kind::Fluid {
                *p = eos.pressure(rho);
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tait_density_inverts_pressure() {
        let eos = Tait {
            rho0: 1000.0,
            c0: 10.0,
            background: 50.0,
        };
        for rho in [990.0, 1000.0, 1012.5] {
            assert!((eos.density(eos.pressure(rho)) - rho).abs() < 1e-9 * rho);
        }
        assert!((eos.pressure(1000.0) - 50.0).abs() < 1e-12);
    }
}
