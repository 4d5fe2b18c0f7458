//! The renormalised SPH operators on disordered particles.

use protocol::config::SceneConfig;
use sph::operators::{self, IDENTITY};
use sph::particles::Kind;
use sph::simulation::Simulation;

const BOX: &str = r#"
scene = "box"
[solver]
scheme = "isph-fem"
[fluid]
reynolds = 100.0
density = 1.0
[domain]
size = [1.0, 1.0]
[resolution]
dx = 0.05
[time]
end = 1.0
"#;

/// A closed box whose fluid particles are displaced by up to 0.25 dx at random.
fn disordered_box() -> Simulation {
    let mut sim = Simulation::new(SceneConfig::from_toml(BOX, "test", &[]).unwrap()).unwrap();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let p = &mut sim.particles;
    for i in 0..p.len() {
        if p.kind[i] == Kind::Fluid {
            p.pos[i][0] += 0.5 * 0.05 * uniform();
            p.pos[i][1] += 0.5 * 0.05 * uniform();
        }
    }
    sim.refresh_neighbours();
    sim
}

#[test]
fn renormalised_gradient_is_exact_for_linear_fields_on_disordered_particles() {
    let sim = disordered_box();
    let p = &sim.particles;
    let field: Vec<f64> = p
        .pos
        .iter()
        .map(|x| 3.0 - 2.0 * x[0] + 5.0 * x[1])
        .collect();
    let mut renorm = vec![IDENTITY; p.len()];
    let mut grad = vec![[0.0; 2]; p.len()];
    let fallbacks = operators::renormalisation(&sim.cells, p, &mut renorm);
    assert_eq!(fallbacks, 0, "every fluid particle has a full support");
    operators::gradient(&sim.cells, p, &field, &renorm, &mut grad);
    let mut worst: f64 = 0.0;
    for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid) {
        worst = worst
            .max((grad[i][0] + 2.0).abs())
            .max((grad[i][1] - 5.0).abs());
    }
    assert!(worst < 1e-10, "largest gradient error {worst:e}");
}

#[test]
fn renormalised_divergence_is_exact_for_linear_velocity_on_disordered_particles() {
    let sim = disordered_box();
    let p = &sim.particles;
    // ∇·u = 0.7 + (−1.9) = −1.2 everywhere.
    let vel: Vec<[f64; 2]> = p
        .pos
        .iter()
        .map(|x| [0.7 * x[0] + 0.3 * x[1], 0.4 * x[0] - 1.9 * x[1]])
        .collect();
    let mut renorm = vec![IDENTITY; p.len()];
    let mut div = vec![0.0; p.len()];
    operators::renormalisation(&sim.cells, p, &mut renorm);
    operators::divergence(&sim.cells, p, &vel, &renorm, &mut div);
    let worst = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| (div[i] + 1.2).abs())
        .fold(0.0f64, f64::max);
    assert!(worst < 1e-10, "largest divergence error {worst:e}");
}

#[test]
fn unrenormalised_gradient_is_not_exact_there() {
    // The same field without B_i: shows the renormalisation does the work.
    let sim = disordered_box();
    let p = &sim.particles;
    let field: Vec<f64> = p
        .pos
        .iter()
        .map(|x| 3.0 - 2.0 * x[0] + 5.0 * x[1])
        .collect();
    let renorm = vec![IDENTITY; p.len()];
    let mut grad = vec![[0.0; 2]; p.len()];
    operators::gradient(&sim.cells, p, &field, &renorm, &mut grad);
    let worst = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| (grad[i][0] + 2.0).abs())
        .fold(0.0f64, f64::max);
    assert!(worst > 0.05, "plain SPH gradient error only {worst:e}");
}
