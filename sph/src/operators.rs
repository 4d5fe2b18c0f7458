//! SPH operators over particle pairs (DESIGN §2). Each is a parallel loop over
//! the particles that need it; each particle sums over its neighbours in cell
//! order, so results do not depend on the thread count. The kernel gradient
//! factor F of a pair is the one [`CellList::build_weighed_pairs`] evaluated once
//! per build of the pairs.

use crate::kernel::Kernel;
use crate::neighbours::CellList;
use crate::particles::{Kind, Particles};
use rayon::prelude::*;

/// Symmetric 2×2 renormalisation tensor B_i stored as [b00, b01, b11].
pub type Renorm = [f64; 3];

/// The identity tensor (no renormalisation).
pub const IDENTITY: Renorm = [1.0, 0.0, 1.0];

/// Smallest eigenvalue of −Σ V_j ∇W_ij r_ijᵀ below which the inverse is not
/// trusted and B falls back to the identity (a full support gives ≈ 1).
pub const RENORM_MIN_EIGENVALUE: f64 = 0.25;

#[inline(always)]
pub(crate) fn apply(b: &Renorm, g: [f64; 2]) -> [f64; 2] {
    [b[0] * g[0] + b[1] * g[1], b[1] * g[0] + b[2] * g[1]]
}

/// B_i = −(Σ_j V_j ∇_iW_ij r_ijᵀ)⁻¹ (thesis eqs. 3.0.22–3.0.28, the inverse of
/// the whole 2×2 matrix), for every fluid particle; identity elsewhere and where
/// the matrix is ill-conditioned. Returns the number of fallbacks.
pub fn renormalisation(cells: &CellList, particles: &Particles, out: &mut [Renorm]) -> usize {
    renormalisation_over(cells, particles, Walls::Included, out)
}

/// Whether wall particles take part in a sum (bodies and obstacles always do).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Walls {
    /// Wall particles are neighbours like any other.
    Included,
    /// Wall particles are left out: the operator is one-sided at the walls
    /// (renormalisation keeps it exact for linear fields there).
    Excluded,
}

/// [`renormalisation`] with or without the wall particles.
pub fn renormalisation_over(
    cells: &CellList,
    particles: &Particles,
    walls: Walls,
    out: &mut [Renorm],
) -> usize {
    let volume = particles.volumes();
    out.par_iter_mut()
        .enumerate()
        .map(|(i, b)| {
            *b = IDENTITY;
            if particles.kind[i] != Kind::Fluid {
                return 0;
            }
            let mut a = [0.0; 3];
            cells.for_each_neighbour_gradient(i, |j, r, _r2, g| {
                if walls == Walls::Excluded && particles.kind[j] == Kind::Wall {
                    return;
                }
                add_renormalisation_moment(&mut a, volume[j], g, r);
            });
            invert_renormalisation_moment(a, b)
        })
        .sum()
}

/// Adds neighbour j's term, −V_j F r rᵀ, to the moment A whose inverse is
/// B_i (positive definite for a radial kernel, F < 0).
#[inline(always)]
pub(crate) fn add_renormalisation_moment(a: &mut [f64; 3], volume: f64, g: f64, r: [f64; 2]) {
    let f = -volume * g;
    a[0] += f * r[0] * r[0];
    a[1] += f * r[0] * r[1];
    a[2] += f * r[1] * r[1];
}

/// B = A⁻¹ into `b`, or the identity where A is ill-conditioned (its least
/// eigenvalue below [`RENORM_MIN_EIGENVALUE`]); returns 1 for a fallback.
#[inline(always)]
pub(crate) fn invert_renormalisation_moment(a: [f64; 3], b: &mut Renorm) -> usize {
    let det = a[0] * a[2] - a[1] * a[1];
    let half_trace = 0.5 * (a[0] + a[2]);
    let disc = (half_trace * half_trace - det).max(0.0).sqrt();
    let lambda_min = half_trace - disc;
    if lambda_min.is_nan() || lambda_min <= RENORM_MIN_EIGENVALUE || !det.is_finite() {
        *b = IDENTITY;
        return 1;
    }
    *b = [a[2] / det, -a[1] / det, a[0] / det];
    0
}

/// (∇·u)_i = Σ_j V_j (u_j − u_i)·(B_i ∇_iW_ij) at fluid particles (thesis eq.
/// 3.0.22); boundary neighbours contribute their prescribed velocity `vel`.
pub fn divergence(
    cells: &CellList,
    particles: &Particles,
    vel: &[[f64; 2]],
    renorm: &[Renorm],
    out: &mut [f64],
) {
    divergence_over(cells, particles, vel, renorm, Walls::Included, out);
}

/// [`divergence`] with or without the wall particles (`renorm` must have been
/// built the same way).
pub fn divergence_over(
    cells: &CellList,
    particles: &Particles,
    vel: &[[f64; 2]],
    renorm: &[Renorm],
    walls: Walls,
    out: &mut [f64],
) {
    divergence_where(cells, particles, vel, renorm, walls, |_| true, out);
}

/// [`divergence_over`] at the fluid particles `at(i)` selects, 0 elsewhere.
#[allow(clippy::too_many_arguments)]
pub fn divergence_where(
    cells: &CellList,
    particles: &Particles,
    vel: &[[f64; 2]],
    renorm: &[Renorm],
    walls: Walls,
    at: impl Fn(usize) -> bool + Sync,
    out: &mut [f64],
) {
    let volume = particles.volumes();
    out.par_iter_mut().enumerate().for_each(|(i, d)| {
        *d = 0.0;
        if particles.kind[i] != Kind::Fluid || !at(i) {
            return;
        }
        let ui = vel[i];
        // Σ_j V_j (u_j − u_i) ⊗ ∇W_ij, contracted with B_i at the end.
        let mut m = [0.0; 4];
        cells.for_each_neighbour_gradient(i, |j, r, _r2, g| {
            if walls == Walls::Excluded && particles.kind[j] == Kind::Wall {
                return;
            }
            let f = volume[j] * g;
            let du = [vel[j][0] - ui[0], vel[j][1] - ui[1]];
            m[0] += du[0] * f * r[0];
            m[1] += du[0] * f * r[1];
            m[2] += du[1] * f * r[0];
            m[3] += du[1] * f * r[1];
        });
        let b = &renorm[i];
        *d = m[0] * b[0] + m[1] * b[1] + m[2] * b[1] + m[3] * b[2];
    });
}

/// Renormalised gradient ∇φ_i = Σ_j V_j (φ_j − φ_i) B_i ∇_iW_ij at fluid particles.
pub fn gradient(
    cells: &CellList,
    particles: &Particles,
    field: &[f64],
    renorm: &[Renorm],
    out: &mut [[f64; 2]],
) {
    let volume = particles.volumes();
    out.par_iter_mut().enumerate().for_each(|(i, g)| {
        *g = [0.0; 2];
        if particles.kind[i] != Kind::Fluid {
            return;
        }
        let mut s = [0.0; 2];
        cells.for_each_neighbour_gradient(i, |j, r, _r2, g| {
            let f = volume[j] * g;
            let d = field[j] - field[i];
            s[0] += d * f * r[0];
            s[1] += d * f * r[1];
        });
        *g = apply(&renorm[i], s);
    });
}

/// Renormalised velocity gradient at fluid particles, [∂u/∂x, ∂u/∂y, ∂v/∂x, ∂v/∂y].
pub fn velocity_gradient(
    cells: &CellList,
    particles: &Particles,
    vel: &[[f64; 2]],
    renorm: &[Renorm],
    out: &mut [[f64; 4]],
) {
    let volume = particles.volumes();
    out.par_iter_mut().enumerate().for_each(|(i, g)| {
        *g = [0.0; 4];
        if particles.kind[i] != Kind::Fluid {
            return;
        }
        let mut su = [0.0; 2];
        let mut sv = [0.0; 2];
        cells.for_each_neighbour_gradient(i, |j, r, _r2, g| {
            let f = volume[j] * g;
            let du = vel[j][0] - vel[i][0];
            let dv = vel[j][1] - vel[i][1];
            su[0] += du * f * r[0];
            su[1] += du * f * r[1];
            sv[0] += dv * f * r[0];
            sv[1] += dv * f * r[1];
        });
        let gu = apply(&renorm[i], su);
        let gv = apply(&renorm[i], sv);
        *g = [gu[0], gu[1], gv[0], gv[1]];
    });
}

/// Vorticity ω = ∂v/∂x − ∂u/∂y (thesis eq. 4.0.23) from a velocity gradient.
pub fn vorticity(gradient: &[[f64; 4]]) -> Vec<f64> {
    gradient.iter().map(|g| g[2] - g[1]).collect()
}

/// Vorticity at every particle from the renormalised velocity gradient (zero
/// at boundary particles); `cells` sorted with `particles`, pairs built and
/// weighed.
pub fn particle_vorticity(cells: &CellList, particles: &Particles) -> Vec<f64> {
    let n = particles.len();
    let mut renorm = vec![IDENTITY; n];
    let mut grad = vec![[0.0; 4]; n];
    renormalisation(cells, particles, &mut renorm);
    velocity_gradient(cells, particles, &particles.vel, &renorm, &mut grad);
    vorticity(&grad)
}

/// Morris et al. 1997 viscous acceleration (thesis eq. 4.0.17, denominator
/// corrected to ρ_i + ρ_j): Σ_j m_j 4ν (r_ij·∇_iW_ij) / ((ρ_i+ρ_j)(r²+η²)) u_ij,
/// η = 0.1h, at fluid particles; boundary neighbours carry `wall_vel`.
pub fn viscous_acceleration<K: Kernel>(
    k: &K,
    cells: &CellList,
    particles: &Particles,
    wall_vel: &[[f64; 2]],
    nu: f64,
    out: &mut [[f64; 2]],
) {
    let vel = &particles.vel;
    let eta2 = 0.01 * k.h() * k.h();
    out.par_iter_mut().enumerate().for_each(|(i, a)| {
        *a = [0.0; 2];
        if particles.kind[i] != Kind::Fluid {
            return;
        }
        let (ui, rhoi) = (vel[i], particles.rho[i]);
        let mut s = [0.0; 2];
        cells.for_each_neighbour_gradient(i, |j, _r, r2, g| {
            let uj = if particles.kind[j] == Kind::Fluid {
                vel[j]
            } else {
                wall_vel[j]
            };
            let c =
                particles.mass[j] * 4.0 * nu * g * r2 / ((rhoi + particles.rho[j]) * (r2 + eta2));
            s[0] += c * (ui[0] - uj[0]);
            s[1] += c * (ui[1] - uj[1]);
        });
        *a = s;
    });
}

/// Adami et al. 2012 wall treatment: for every boundary particle, the Shepard
/// average ũ of the fluid velocity around it, giving the no-slip velocity
/// 2u_w − ũ in `wall_vel`; and, when `pressure` is given as (body force, eos),
/// the extrapolated pressure p_w = (Σ p_f W + g·Σ ρ_f r_wf W) / Σ W into
/// `wall_p`. Fluid entries get the fluid's own velocity and pressure.
pub fn wall_extrapolation<K: Kernel>(
    k: &K,
    cells: &CellList,
    particles: &Particles,
    adami_velocity: bool,
    body_force: [f64; 2],
    wall_vel: &mut [[f64; 2]],
    wall_p: Option<&mut [f64]>,
) {
    let kind = &particles.kind;
    let compute = |i: usize| -> ([f64; 2], f64) {
        if kind[i] == Kind::Fluid {
            return (particles.vel[i], particles.p[i]);
        }
        let mut sw = 0.0;
        let mut su = [0.0; 2];
        let mut sp = 0.0;
        cells.for_each_neighbour_weighted(
            i,
            |_, r2| k.w(r2.sqrt()),
            |j, r, _r2, w| {
                if kind[j] != Kind::Fluid {
                    return;
                }
                sw += w;
                su[0] += particles.vel[j][0] * w;
                su[1] += particles.vel[j][1] * w;
                sp += (particles.p[j]
                    + particles.rho[j] * (body_force[0] * r[0] + body_force[1] * r[1]))
                    * w;
            },
        );
        let uw = particles.vel[i];
        if sw <= 0.0 {
            return (uw, 0.0);
        }
        let v = if adami_velocity {
            [2.0 * uw[0] - su[0] / sw, 2.0 * uw[1] - su[1] / sw]
        } else {
            uw
        };
        (v, sp / sw)
    };
    match wall_p {
        Some(p) => wall_vel
            .par_iter_mut()
            .zip(p.par_iter_mut())
            .enumerate()
            .for_each(|(i, (v, p))| {
                if kind[i] != Kind::Fluid {
                    (*v, *p) = compute(i);
                } else {
                    (*v, *p) = (particles.vel[i], particles.p[i]);
                }
            }),
        None => wall_vel
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v = compute(i).0),
    }
}

/// Kernel-summation density ρ_i = Σ_j m_j W_ij (thesis eq. 4.0.12) at fluid particles.
pub fn summation_density<K: Kernel>(
    k: &K,
    cells: &CellList,
    particles: &Particles,
    out: &mut [f64],
) {
    out.par_iter_mut().enumerate().for_each(|(i, rho)| {
        if particles.kind[i] != Kind::Fluid {
            return;
        }
        let mut s = 0.0;
        cells.for_each_neighbour_weighted(
            i,
            |_, r2| k.w(r2.sqrt()),
            |j, _r, _r2, w| s += particles.mass[j] * w,
        );
        *rho = s;
    });
}

/// Adds the density-invariant term of the Poisson source at fluid particles
/// (Asai et al. 2012, eq. 20; Hu & Adams 2007): D_i += (α/Δt) (ρ0 − ρ_i)/ρ0,
/// `rate` = α/Δt. With ρ_i a summation density over every particle, walls
/// included, a fluid particle pressed into a wall, a corner or a cluster has
/// ρ_i > ρ0 and the pressure pushes it back out; the velocity-divergence
/// source alone lets such position errors accumulate.
pub fn add_density_invariant_source(
    particles: &Particles,
    density: &[f64],
    rho0: f64,
    rate: f64,
    div: &mut [f64],
) {
    let kind = &particles.kind;
    div.par_iter_mut()
        .zip(density.par_iter())
        .enumerate()
        .for_each(|(i, (d, rho))| {
            if kind[i] == Kind::Fluid {
                *d += rate * (rho0 - rho) / rho0;
            }
        });
}
