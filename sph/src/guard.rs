//! The thesis's penetration guards (§4.0.8–4.0.9): fluid particles that
//! crossed a wall or entered an obstacle are reflected back at their angle of
//! incidence, those found inside a moving body are put back outside it with
//! its velocity. Each returns how many particles it moved (the run's
//! `wall_reflections`).

use crate::bodies::{BodySet, in_any_box};
use crate::particles::{Kind, Particles};
use crate::scene::Geometry;
use rayon::prelude::*;

/// Wraps periodic coordinates and reflects fluid particles that crossed a
/// wall or entered an obstacle back at their angle of incidence (thesis
/// §4.0.8): the position is mirrored and the normal velocity reversed.
pub fn reflect_at_walls(geometry: &Geometry, particles: &mut Particles) -> u64 {
    move_fluid(particles, |x, v| {
        let mut count = 0;
        for a in 0..2 {
            match geometry.period[a] {
                Some(l) => x[a] = x[a].rem_euclid(l),
                None => {
                    let l = geometry.size[a];
                    if x[a] < 0.0 {
                        x[a] = -x[a];
                        v[a] = v[a].abs();
                        count += 1;
                    } else if x[a] > l {
                        x[a] = 2.0 * l - x[a];
                        v[a] = -v[a].abs();
                        count += 1;
                    }
                }
            }
        }
        for [lo, hi] in &geometry.obstacles {
            if x[0] > lo[0] && x[0] < hi[0] && x[1] > lo[1] && x[1] < hi[1] {
                // Leave through the nearest face.
                let gaps = [x[0] - lo[0], hi[0] - x[0], x[1] - lo[1], hi[1] - x[1]];
                let face = (0..4)
                    .min_by(|&a, &b| gaps[a].total_cmp(&gaps[b]))
                    .unwrap_or(0);
                match face {
                    0 => (x[0], v[0]) = (2.0 * lo[0] - x[0], -v[0].abs()),
                    1 => (x[0], v[0]) = (2.0 * hi[0] - x[0], v[0].abs()),
                    2 => (x[1], v[1]) = (2.0 * lo[1] - x[1], -v[1].abs()),
                    _ => (x[1], v[1]) = (2.0 * hi[1] - x[1], v[1].abs()),
                }
                count += 1;
            }
        }
        count
    })
}

/// The thesis's repulsion for moving objects (§4.0.9): a fluid particle
/// found inside a body is put back half a spacing `dx` outside the nearest
/// surface sample and takes the body's velocity there.
pub fn push_out_of_bodies(bodies: &BodySet, particles: &mut Particles, dx: f64) -> u64 {
    let boxes = bodies.bounds(dx);
    move_fluid(particles, |x, v| {
        if !in_any_box(&boxes, *x) {
            return 0;
        }
        match bodies.enclosing(*x) {
            Some((b, k)) => {
                let s = &bodies.states[b].surface;
                let (q, n) = (s.positions[k], s.normals[k]);
                *x = [q[0] + 0.5 * dx * n[0], q[1] + 0.5 * dx * n[1]];
                *v = s.velocities[k];
                1
            }
            None => 0,
        }
    })
}

/// Applies `f` to the position and velocity of every fluid particle, in
/// parallel; returns the sum of what it returns (how many it moved).
fn move_fluid(p: &mut Particles, f: impl Fn(&mut [f64; 2], &mut [f64; 2]) -> u64 + Sync) -> u64 {
    let kind = &p.kind;
    p.pos
        .par_iter_mut()
        .zip(p.vel.par_iter_mut())
        .zip(kind.par_iter())
        .filter(|(_, k)| **k == Kind::Fluid)
        .map(|((x, v), _)| f(x, v))
        .sum()
}
