//! Fickian particle shifting (Lind et al. 2012; DESIGN §2 step 7): each fluid
//! particle is displaced down the gradient of the kernel concentration, and
//! its velocity carried to the new position. The thesis has none; the
//! projection step applies it when `solver.shifting` is on.

use crate::kernel::Kernel;
use crate::neighbours::CellList;
use crate::operators::{self, Renorm};
use crate::particles::{Kind, Particles};
use rayon::prelude::*;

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

/// δr_i = −A h |u_i| Δt ∇C_i with ∇C_i = Σ_j V_j (1 + 0.2 (W_ij/W(dx))⁴) ∇_iW_ij
/// (Lind et al. 2012, eqs. 8–12), capped at 0.1 dx, into `shift`; the
/// velocity is carried to the shifted position by u_i += δr·∇u_i, with the
/// renormalised velocity gradient (into `grad_u`) at the positions the
/// particles are binned at in `cells`. The caller adds `shift` to the positions.
pub fn shift_particles<K: Kernel>(
    k: &K,
    cells: &CellList,
    particles: &mut Particles,
    renorm: &[Renorm],
    step: &Shifting,
    grad_u: &mut [[f64; 4]],
    shift: &mut [[f64; 2]],
) {
    let Shifting {
        dx,
        coefficient,
        dt,
    } = *step;
    let cap = 0.1 * dx;
    let w_dx = k.w(dx);
    let h = k.h();
    let p = &*particles;
    // One pass over the pairs for both sums: ∇u as in
    // [`operators::velocity_gradient`], term for term, and ∇C.
    shift
        .par_iter_mut()
        .zip(grad_u.par_iter_mut())
        .enumerate()
        .for_each(|(i, (d, g))| {
            *d = [0.0; 2];
            *g = [0.0; 4];
            if p.kind[i] != Kind::Fluid {
                return;
            }
            let mut su = [0.0; 2];
            let mut sv = [0.0; 2];
            let mut grad_c = [0.0; 2];
            let vi = p.vel[i];
            cells.for_each_neighbour_weighted(
                i,
                |_, r2| {
                    let rr = r2.sqrt();
                    [k.w(rr), k.grad_factor(rr)]
                },
                |j, r, _r2, wf| {
                    let volume = p.mass[j] / p.rho[j];
                    let f = volume * wf[1];
                    let du = p.vel[j][0] - vi[0];
                    let dv = p.vel[j][1] - vi[1];
                    su[0] += du * f * r[0];
                    su[1] += du * f * r[1];
                    sv[0] += dv * f * r[0];
                    sv[1] += dv * f * r[1];
                    if j == i {
                        return;
                    }
                    let ratio = wf[0] / w_dx;
                    let f = volume * (1.0 + 0.2 * ratio.powi(4)) * wf[1];
                    grad_c[0] += f * r[0];
                    grad_c[1] += f * r[1];
                },
            );
            let gu = operators::apply(&renorm[i], su);
            let gv = operators::apply(&renorm[i], sv);
            *g = [gu[0], gu[1], gv[0], gv[1]];
            let speed = p.vel[i][0].hypot(p.vel[i][1]);
            let scale = -coefficient * h * speed * dt;
            let mut delta = [scale * grad_c[0], scale * grad_c[1]];
            let len = delta[0].hypot(delta[1]);
            if len > cap {
                delta = [delta[0] * cap / len, delta[1] * cap / len];
            }
            *d = delta;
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
