//! What a recorded particle frame does not carry, computed from its particles
//! with the solver's own operators: the particle spacing and the vorticity.

use pictures::extent;
use protocol::config::{default_h_over_dx, default_kernel};
use protocol::wire::{KIND_BODY, KIND_FLUID, KIND_WALL, ParticleFrame};
use sph::kernel::AnyKernel;
use sph::neighbours::CellList;
use sph::operators;
use sph::particles::{Kind, Particles};
use sph::with_kernel;

/// The particle spacing dx of a frame: the median distance from a particle
/// to its nearest neighbour, over the wall particles (a lattice of spacing dx)
/// or, in a frame without walls, over every particle. `None` when no two
/// particles are near each other.
pub fn particle_spacing(frame: &ParticleFrame) -> Option<f64> {
    let walls: Vec<[f64; 2]> = finite_positions(frame, Some(KIND_WALL));
    let points = if walls.len() >= 2 {
        walls
    } else {
        finite_positions(frame, None)
    };
    let (lo, hi) = extent(&points)?;
    // One particle per dx² on average: the support holds about 12 of them.
    let area = ((hi[0] - lo[0]) * (hi[1] - lo[1])).max(f64::MIN_POSITIVE);
    let support = 2.0 * (area / points.len() as f64).sqrt();
    if !(support.is_finite() && support > 0.0) {
        return None;
    }
    let mut cells = CellList::new(lo, hi, support, [None, None]);
    let order = cells.sort_order(&points).to_vec();
    let sorted: Vec<[f64; 2]> = order.iter().map(|&i| points[i as usize]).collect();
    cells.build_pairs(&sorted);
    let mut nearest: Vec<f64> = (0..sorted.len())
        .filter_map(|i| {
            let mut best = f64::INFINITY;
            cells.for_each_neighbour(i, |j, _r, r2| {
                if j != i {
                    best = best.min(r2);
                }
            });
            best.is_finite().then(|| best.sqrt())
        })
        .collect();
    if nearest.is_empty() {
        return None;
    }
    let middle = nearest.len() / 2;
    let (_, median, _) = nearest.select_nth_unstable_by(middle, f64::total_cmp);
    (*median > 0.0).then_some(*median)
}

/// Vorticity ω = ∂v/∂x − ∂u/∂y at every particle of `frame`, in its order
/// (zero at boundary particles), by the solver's renormalised velocity
/// gradient with the default kernel and h/dx of a scene, particle spacing
/// `dx` and volumes dx² (a frame carries no densities).
pub fn frame_vorticity(frame: &ParticleFrame, dx: f64) -> Vec<f64> {
    let kernel = AnyKernel::new(default_kernel(), default_h_over_dx() * dx);
    let mut particles = Particles::default();
    for ((&r, &u), &kind) in frame
        .positions
        .iter()
        .zip(&frame.velocities)
        .zip(&frame.kind)
    {
        let kind = match kind {
            KIND_FLUID => Kind::Fluid,
            KIND_BODY => Kind::Body,
            _ => Kind::Wall,
        };
        particles.push(kind, r, u, 1.0, dx * dx);
    }
    let Some((lo, hi)) = extent(&frame.positions) else {
        return vec![0.0; frame.positions.len()];
    };
    let mut cells = CellList::new(lo, hi, kernel.support(), [None, None]);
    particles.permute(cells.sort_order(&particles.pos));
    with_kernel!(kernel, |k| cells.build_weighed_pairs(&particles.pos, &k));
    let omega = operators::particle_vorticity(&cells, &particles);
    let mut in_frame_order = vec![0.0; omega.len()];
    for (&id, w) in particles.id.iter().zip(omega) {
        in_frame_order[id as usize] = w;
    }
    in_frame_order
}

/// The finite positions of the particles of `kind` (every kind for `None`).
fn finite_positions(frame: &ParticleFrame, kind: Option<u8>) -> Vec<[f64; 2]> {
    frame
        .positions
        .iter()
        .zip(&frame.kind)
        .filter(|&(r, &k)| kind.is_none_or(|want| want == k) && r.iter().all(|c| c.is_finite()))
        .map(|(r, _)| *r)
        .collect()
}

/// The box a frame is drawn in: every finite particle, each a square of side `dx`.
pub fn frame_bounds(frame: &ParticleFrame, dx: f64) -> Option<[[f64; 2]; 2]> {
    let (lo, hi) = extent(&frame.positions)?;
    let half = 0.5 * dx;
    Some([[lo[0] - half, lo[1] - half], [hi[0] + half, hi[1] + half]])
}

/// How [`frame_vorticity`] computes ω, in words.
pub fn vorticity_method() -> String {
    let kernel = serde_json::to_value(default_kernel())
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    format!(
        "the renormalised SPH velocity gradient of the frame's particles \
         ({kernel} kernel, h = {} dx, volumes dx²)",
        default_h_over_dx()
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::wire::{Header, RunId};

    /// Fluid on an n × n lattice of spacing dx inside 3 layers of walls, moving with `velocity`.
    fn lattice_frame(n: usize, dx: f64, velocity: impl Fn([f64; 2]) -> [f64; 2]) -> ParticleFrame {
        let layers = 3;
        let side = n + 2 * layers;
        let mut frame = ParticleFrame {
            header: Header::new(&RunId::new("t").unwrap(), 0, 0.0),
            positions: Vec::new(),
            velocities: Vec::new(),
            pressure: Vec::new(),
            kind: Vec::new(),
        };
        for k in 0..side * side {
            let (i, j) = (k % side, k / side);
            let r = [
                (i as f64 - layers as f64 + 0.5) * dx,
                (j as f64 - layers as f64 + 0.5) * dx,
            ];
            let inside = (layers..layers + n).contains(&i) && (layers..layers + n).contains(&j);
            frame.positions.push(r);
            frame
                .velocities
                .push(if inside { velocity(r) } else { [0.0, 0.0] });
            frame.pressure.push(0.0);
            frame.kind.push(if inside { KIND_FLUID } else { KIND_WALL });
        }
        frame
    }

    #[test]
    fn vorticity_of_a_frame_is_the_solvers() {
        // A cavity stepped to t = 0.3: the frame's particles give the vorticity
        // the solver computes from its own state (the projection keeps ρ = ρ0,
        // so V = m/ρ = dx² there too).
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/cavity_re100.toml");
        let set = ["resolution.dx=0.05".to_string(), "time.end=0.3".to_string()];
        let config = protocol::config::SceneConfig::load(&path, &set).unwrap();
        let mut sim = sph::simulation::Simulation::new(config).unwrap();
        while sim.time < 0.3 - 1e-12 {
            sim.step(0.3).unwrap();
        }
        let frame = crate::output::particle_frames::particle_frame(&sim, &RunId::new("t").unwrap());
        let dx = particle_spacing(&frame).unwrap();
        assert!((dx - 0.05).abs() < 1e-12, "{dx}");
        let solver = sim.vorticity();
        let in_id_order: Vec<f64> = sim
            .particles
            .id_order()
            .iter()
            .map(|&i| solver[i])
            .collect();
        let from_frame = frame_vorticity(&frame, dx);
        let largest = in_id_order.iter().fold(0.0f64, |m, w| m.max(w.abs()));
        assert!(
            largest > 1.0,
            "the lid drives the flow: max |ω| = {largest}"
        );
        for (i, (a, b)) in from_frame.iter().zip(&in_id_order).enumerate() {
            assert!(
                (a - b).abs() <= 1e-9 * largest,
                "particle {i}: {a} from the frame, {b} in the solver"
            );
        }
    }

    #[test]
    fn spacing_of_a_lattice_is_its_dx() {
        let frame = lattice_frame(20, 0.05, |_| [0.0, 0.0]);
        let dx = particle_spacing(&frame).unwrap();
        assert!((dx - 0.05).abs() < 1e-12, "{dx}");
    }

    #[test]
    fn vorticity_of_a_solid_rotation_is_twice_its_rate() {
        // u = Ω (−y, x) about the centre: ω = 2Ω everywhere, exactly, wherever
        // the renormalised gradient sees only fluid; the walls at rest lower
        // it within a support of them.
        let (n, dx, rate) = (20, 0.05, 1.5);
        let frame = lattice_frame(n, dx, |[x, y]| [-rate * (y - 0.5), rate * (x - 0.5)]);
        let omega = frame_vorticity(&frame, dx);
        let support = 2.0 * default_h_over_dx() * dx;
        let mut interior = 0;
        for ((r, &k), w) in frame.positions.iter().zip(&frame.kind).zip(&omega) {
            if k != KIND_FLUID {
                assert_eq!(*w, 0.0);
                continue;
            }
            let from_wall = r[0].min(r[1]).min(1.0 - r[0]).min(1.0 - r[1]);
            if from_wall > support {
                interior += 1;
                assert!((w - 2.0 * rate).abs() < 1e-9, "ω = {w} at {r:?}");
            }
        }
        assert!(interior > 100, "{interior} interior particles");
    }
}
