//! Fickian particle shifting (Lind et al. 2012; DESIGN §2 step 7): each fluid
//! particle is displaced down the gradient of the kernel concentration, and
//! its velocity carried to the new position. The thesis has none; the
//! projection step applies it when `solver.shifting` is on. The
//! concentration gradient depends on rⁿ alone and is summed at the start of
//! the step, in the renormalisation's pass over the pairs
//! ([`renormalisation_and_concentration`]); the shift itself
//! ([`shift_particles`]) waits for u^{n+1}.

use crate::kernel::Kernel;
use crate::neighbours::CellList;
use crate::operators::{self, Renorm};
use crate::particles::{Kind, Particles};
use rayon::prelude::*;

/// The largest displacement of one shift, in spacings (also the relaxed
/// start's per iteration, [`crate::start`]).
pub(crate) const MAX_SHIFT_OVER_DX: f64 = 0.1;

/// `delta` shortened to length `cap` when longer. √(x² + y²), not libm's
/// hypot (a call per particle): no displacement here comes near overflow.
#[inline(always)]
pub(crate) fn capped(delta: [f64; 2], cap: f64) -> [f64; 2] {
    let len = (delta[0] * delta[0] + delta[1] * delta[1]).sqrt();
    if len > cap {
        [delta[0] * cap / len, delta[1] * cap / len]
    } else {
        delta
    }
}

/// The parameters of one shifting step.
#[derive(Debug, Clone, Copy)]
pub struct Shifting {
    /// Particle spacing dx (the displacement is capped at 0.1 dx).
    pub dx: f64,
    /// A of δr = −A h |u| Δt ∇C.
    pub coefficient: f64,
    /// Time step Δt.
    pub dt: f64,
}

/// The renormalisation tensors B_i at rⁿ, as [`operators::renormalisation`]
/// gives them, into `renorm`, and in the same pass over the pairs the
/// concentration gradient ∇C_i = Σ_{j≠i} V_j (1 + 0.2 (W_ij/W(dx))⁴) ∇_iW_ij
/// (Lind et al. 2012, eqs. 8–12) at the fluid particles into `grad_c` (0
/// elsewhere): both depend on the positions alone, which the step does not
/// move before [`shift_particles`]. Returns the renormalisation fallbacks.
pub fn renormalisation_and_concentration<K: Kernel>(
    k: &K,
    cells: &CellList,
    particles: &Particles,
    dx: f64,
    renorm: &mut [Renorm],
    grad_c: &mut [[f64; 2]],
) -> usize {
    // 1/W(dx): the ratio W_ij/W(dx) as a product, not a division per pair.
    let inv_w_dx = 1.0 / k.w(dx);
    let p = particles;
    let volume = p.volumes();
    renorm
        .par_iter_mut()
        .zip(grad_c.par_iter_mut())
        .enumerate()
        .map(|(i, (b, c))| {
            *b = operators::IDENTITY;
            *c = [0.0; 2];
            if p.kind[i] != Kind::Fluid {
                return 0;
            }
            let mut a = [0.0; 3];
            let mut sum = [0.0; 2];
            cells.for_each_neighbour_gradient_weighted(
                i,
                |_, r2| k.w(r2.sqrt()),
                |j, r, _r2, g, w| {
                    let volume = volume[j];
                    operators::add_renormalisation_moment(&mut a, volume, g, r);
                    if j == i {
                        return;
                    }
                    let ratio = w * inv_w_dx;
                    let f = volume * (1.0 + 0.2 * ratio.powi(4)) * g;
                    sum[0] += f * r[0];
                    sum[1] += f * r[1];
                },
            );
            *c = sum;
            operators::invert_renormalisation_moment(a, b)
        })
        .sum()
}

/// δr_i = −A h |u_i| Δt ∇C_i with ∇C_i from
/// [`renormalisation_and_concentration`], capped at 0.1 dx, into `shift`;
/// the velocity is carried to the shifted position by u_i += δr·∇u_i, with
/// the renormalised velocity gradient ([`operators::velocity_gradient`],
/// into `grad_u`) at the positions the particles are binned at in `cells`.
/// The caller adds `shift` to the positions.
#[allow(clippy::too_many_arguments)]
pub fn shift_particles<K: Kernel>(
    k: &K,
    cells: &CellList,
    particles: &mut Particles,
    renorm: &[Renorm],
    grad_c: &[[f64; 2]],
    step: &Shifting,
    grad_u: &mut [[f64; 4]],
    shift: &mut [[f64; 2]],
) {
    let Shifting {
        dx,
        coefficient,
        dt,
    } = *step;
    let cap = MAX_SHIFT_OVER_DX * dx;
    let h = k.h();
    operators::velocity_gradient(cells, particles, &particles.vel, renorm, grad_u);
    let p = &*particles;
    shift.par_iter_mut().enumerate().for_each(|(i, d)| {
        *d = [0.0; 2];
        if p.kind[i] != Kind::Fluid {
            return;
        }
        // √(u² + v²), not libm's hypot (a call per particle).
        let speed = (p.vel[i][0] * p.vel[i][0] + p.vel[i][1] * p.vel[i][1]).sqrt();
        let scale = -coefficient * h * speed * dt;
        *d = capped([scale * grad_c[i][0], scale * grad_c[i][1]], cap);
    });
    let p = particles;
    let kind = &p.kind;
    let (shift, grad_u) = (&*shift, &*grad_u);
    p.vel.par_iter_mut().enumerate().for_each(|(i, v)| {
        if kind[i] != Kind::Fluid {
            return;
        }
        let (d, g) = (shift[i], grad_u[i]);
        v[0] += d[0] * g[0] + d[1] * g[1];
        v[1] += d[0] * g[2] + d[1] * g[3];
    });
}
