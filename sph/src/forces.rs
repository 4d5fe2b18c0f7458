//! The force, torque and power of the fluid on each body (DESIGN §2, "Forces
//! on a body"), in two parts:
//!
//! - pressure: −Σ_k p(x_k) n_k w_k over the body's surface samples, p the
//!   pressure field the Poisson solve of the step produced (the FEM nodal
//!   field itself for isph-fem; an MLS of the fluid particles' pressure where
//!   the scheme has no field, wcsph and isph-sph);
//! - viscous: the reaction on each body particle j of the Morris viscous
//!   force it exerts on the fluid particles i near it, with the velocity the
//!   fluid saw for j in that term (the Adami extrapolation 2u_b − ũ or the
//!   body's own), so that the body receives exactly what the fluid gave.
//!
//! Torque is about the centroid of the body's particles, power is −Σ F·u_body.

use crate::bodies::{BodyForce, BodySet, in_any_box};
use crate::kernel::Kernel;
use crate::mls::{MlsSettings, fluid_mls};
use crate::neighbours::CellList;
use crate::particles::{Kind, Particles};
use rayon::prelude::*;

/// A piece of the force on a body: (point of action, force, body velocity there).
type ForcePiece = ([f64; 2], [f64; 2], [f64; 2]);

/// What the force on the bodies is made of at the end of a step.
pub struct ForceInput<'a> {
    /// Neighbours of the particles' current positions.
    pub cells: &'a CellList,
    /// The particles, with the pressure and velocities of the step.
    pub particles: &'a Particles,
    /// The bodies where the fluid saw them.
    pub bodies: &'a BodySet,
    /// The velocity each boundary particle showed the fluid in the viscous term.
    pub wall_velocity: &'a [[f64; 2]],
    /// Kinematic viscosity.
    pub nu: f64,
    /// Particle spacing (the pressure MLS reaches 3 dx).
    pub dx: f64,
}

/// Force, torque and power of the fluid on each body, with their pressure and
/// viscous parts. `pressure_at(x)` is the pressure field of the step at x
/// where the scheme has one (None: an MLS of the fluid particles' pressure).
pub fn body_forces<K: Kernel>(
    kernel: &K,
    input: &ForceInput,
    pressure_at: &(dyn Fn([f64; 2]) -> Option<f64> + Sync),
) -> Vec<BodyForce> {
    let settings = MlsSettings::with_radius(3.0 * input.dx);
    let (cells, p, bodies) = (input.cells, input.particles, input.bodies);
    let centroids = bodies.centroids();
    let mut forces = bodies.zero_forces();
    for (b, state) in bodies.states.iter().enumerate() {
        let s = &state.surface;
        let pieces: Vec<ForcePiece> = (0..s.positions.len())
            .into_par_iter()
            .map(|k| {
                let x = s.positions[k];
                let pressure = pressure_at(x).unwrap_or_else(|| {
                    fluid_mls(cells, p, &settings, x, |j| [p.p[j]]).map_or(0.0, |[v]| v)
                });
                let (n, w) = (s.normals[k], s.weights[k]);
                (
                    x,
                    [-pressure * n[0] * w, -pressure * n[1] * w],
                    s.velocities[k],
                )
            })
            .collect();
        let part = accumulate(&mut forces[b], centroids[b], &pieces);
        (forces[b].fx_pressure, forces[b].fy_pressure) = (part[0], part[1]);
    }
    let viscous = viscous_pieces(kernel, input);
    for (b, pieces) in viscous.iter().enumerate() {
        let part = accumulate(&mut forces[b], centroids[b], pieces);
        (forces[b].fx_viscous, forces[b].fy_viscous) = (part[0], part[1]);
    }
    forces
}

/// Viscous force of each fluid–body particle pair on the body particle j:
/// the reaction of the Morris term m_i c_ij (u_i − u_j^wall) on fluid
/// particle i (DESIGN §2 viscous term, u_j^wall the velocity the fluid saw).
fn viscous_pieces<K: Kernel>(k: &K, input: &ForceInput) -> Vec<Vec<ForcePiece>> {
    let (cells, p, bodies) = (input.cells, input.particles, input.bodies);
    let eta2 = 0.01 * k.h() * k.h();
    let boxes = bodies.bounds(k.support());
    let mut out = vec![Vec::new(); bodies.states.len()];
    for i in 0..p.len() {
        if p.kind[i] != Kind::Fluid || !in_any_box(&boxes, p.pos[i]) {
            continue;
        }
        cells.for_each_neighbour_weighted(
            i,
            |_, r2| k.grad_factor(r2.sqrt()),
            |j, _r, r2, g| {
                if p.kind[j] != Kind::Body {
                    return;
                }
                let Some((b, _)) = bodies.owner(p.id[j]) else {
                    return;
                };
                let c = p.mass[j] * 4.0 * input.nu * g * r2 / ((p.rho[i] + p.rho[j]) * (r2 + eta2));
                let uj = input.wall_velocity[j];
                let on_fluid = [
                    p.mass[i] * c * (p.vel[i][0] - uj[0]),
                    p.mass[i] * c * (p.vel[i][1] - uj[1]),
                ];
                out[b].push((p.pos[j], [-on_fluid[0], -on_fluid[1]], p.vel[j]));
            },
        );
    }
    out
}

/// Adds force pieces (point, force, velocity) to a body's total force,
/// torque about `centre` and power −Σ F·u; returns the force they add.
fn accumulate(total: &mut BodyForce, centre: [f64; 2], pieces: &[ForcePiece]) -> [f64; 2] {
    let mut part = [0.0; 2];
    for (x, f, u) in pieces {
        part[0] += f[0];
        part[1] += f[1];
        total.torque += (x[0] - centre[0]) * f[1] - (x[1] - centre[1]) * f[0];
        total.power -= f[0] * u[0] + f[1] * u[1];
    }
    total.fx += part[0];
    total.fy += part[1];
    part
}
