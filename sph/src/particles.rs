//! Particle storage: struct of arrays, every array in the same (cell-sorted) order.

use rayon::prelude::*;

/// What a particle is. Fluid particles move with the flow; the others carry a
/// prescribed velocity and fill the kernel support near walls and bodies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// Moves with the flow.
    Fluid = 0,
    /// Layer of a box wall; fixed position, prescribed tangential velocity.
    Wall = 1,
    /// Part of a fixed obstacle (fictitious domain: filled, zero velocity).
    Obstacle = 2,
    /// Part of a moving body (fictitious domain: filled, the body's velocity).
    Body = 3,
}

impl Kind {
    /// True for every particle that is not fluid.
    #[inline(always)]
    pub fn is_boundary(self) -> bool {
        self != Kind::Fluid
    }
}

/// All particles of a scene. Arrays are permuted together by [`Particles::permute`].
#[derive(Debug, Clone, Default)]
pub struct Particles {
    /// Position.
    pub pos: Vec<[f64; 2]>,
    /// Velocity (prescribed velocity for boundary particles).
    pub vel: Vec<[f64; 2]>,
    /// Density.
    pub rho: Vec<f64>,
    /// Pressure.
    pub p: Vec<f64>,
    /// Mass.
    pub mass: Vec<f64>,
    /// Acceleration of the last force evaluation (kept between steps by leapfrog).
    pub acc: Vec<[f64; 2]>,
    /// Density rate of the last evaluation.
    pub drho: Vec<f64>,
    /// Kind of particle.
    pub kind: Vec<Kind>,
    /// Stable particle id (creation order); fixes the order of the state hash.
    pub id: Vec<u32>,
    /// Spare arrays that [`Particles::permute`] gathers into.
    buffers: PermuteBuffers,
}

/// One spare array per element type, swapped with each array it reorders.
#[derive(Debug, Clone, Default)]
struct PermuteBuffers {
    vector: Vec<[f64; 2]>,
    scalar: Vec<f64>,
    kind: Vec<Kind>,
    id: Vec<u32>,
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Adds one particle at rest state `rho`, pressure 0.
    pub fn push(&mut self, kind: Kind, pos: [f64; 2], vel: [f64; 2], rho: f64, mass: f64) {
        self.id.push(self.pos.len() as u32);
        self.pos.push(pos);
        self.vel.push(vel);
        self.rho.push(rho);
        self.p.push(0.0);
        self.mass.push(mass);
        self.acc.push([0.0; 2]);
        self.drho.push(0.0);
        self.kind.push(kind);
    }

    /// V_j = m_j/ρ_j of every particle, for a pass over the pairs to read
    /// instead of dividing once per pair (the same quotient, so the same bits).
    pub fn volumes(&self) -> Vec<f64> {
        self.mass
            .par_iter()
            .zip(&self.rho)
            .map(|(m, rho)| m / rho)
            .collect()
    }

    /// Number of fluid particles.
    pub fn fluid_count(&self) -> usize {
        self.kind.iter().filter(|k| **k == Kind::Fluid).count()
    }

    /// Reorders every array so that new index `i` holds old particle `order[i]`.
    /// Gathers into the buffers of the last call, so that a step allocates nothing.
    pub fn permute(&mut self, order: &[u32]) {
        fn gather<T: Copy + Send + Sync>(v: &mut Vec<T>, order: &[u32], buffer: &mut Vec<T>) {
            buffer.clear();
            buffer.par_extend(order.par_iter().map(|&o| v[o as usize]));
            std::mem::swap(v, buffer);
        }
        let b = &mut self.buffers;
        gather(&mut self.pos, order, &mut b.vector);
        gather(&mut self.vel, order, &mut b.vector);
        gather(&mut self.acc, order, &mut b.vector);
        gather(&mut self.rho, order, &mut b.scalar);
        gather(&mut self.p, order, &mut b.scalar);
        gather(&mut self.mass, order, &mut b.scalar);
        gather(&mut self.drho, order, &mut b.scalar);
        gather(&mut self.kind, order, &mut b.kind);
        gather(&mut self.id, order, &mut b.id);
    }

    /// Whether each particle is a fluid particle.
    pub fn fluid_mask(&self) -> Vec<bool> {
        self.kind.iter().map(|k| *k == Kind::Fluid).collect()
    }

    /// Indices of the particles in id order.
    pub fn id_order(&self) -> Vec<usize> {
        let mut order = vec![0usize; self.len()];
        for (i, &id) in self.id.iter().enumerate() {
            order[id as usize] = i;
        }
        order
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volumes_are_each_particles_mass_over_density_to_the_bit_and_follow_a_permutation() {
        let mut p = Particles::default();
        for k in 0..7 {
            let rho = 1000.0 + 3.7 * k as f64;
            let mass = 0.0004 * (1.0 + 0.1 * k as f64);
            p.push(Kind::Fluid, [k as f64, 0.0], [0.0; 2], rho, mass);
        }
        p.permute(&[6, 2, 0, 5, 1, 4, 3]);
        let volumes = p.volumes();
        assert_eq!(volumes.len(), p.len());
        for (j, v) in volumes.iter().enumerate() {
            assert_eq!(
                v.to_bits(),
                (p.mass[j] / p.rho[j]).to_bits(),
                "particle {j}"
            );
        }
        assert_eq!(p.id[0], 6);
    }
}
