//! `pressure.density_correction`: the density-invariant term in the
//! velocity (Asai et al.) or as a displacement of the positions. A closed
//! box of fluid at rest with a patch of it squeezed: the flow has no
//! divergence, so only the density term acts in the step.

use protocol::config::SceneConfig;
use sph::particles::Kind;
use sph::simulation::Simulation;

const BOX: &str = r#"
scene = "density_correction"
[solver]
scheme = "isph-fem"
shifting = false
[fluid]
reynolds = 100.0
density = 1.0
velocity_scale = 1.0
length_scale = 1.0
[domain]
size = [1.0, 1.0]
[resolution]
dx = 0.05
[time]
end = 1.0
[output]
png = false
"#;

/// The box after one step from a patch of fluid (r < 0.2 about the
/// centre) squeezed to 0.8 of its radius: the fluid velocities (in id
/// order), and the patch's RMS radius.
fn one_step(sets: &[&str]) -> (Vec<[f64; 2]>, f64) {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let config = SceneConfig::from_toml(BOX, "box.toml", &sets).expect("valid scene");
    let mut sim = Simulation::new(config).expect("simulation");
    let centre = [0.5, 0.5];
    let radius = |x: [f64; 2]| (x[0] - centre[0]).hypot(x[1] - centre[1]);
    let p = &mut sim.particles;
    let mut patch = Vec::new();
    for k in 0..p.len() {
        if p.kind[k] == Kind::Fluid && radius(p.pos[k]) < 0.2 {
            for (x, c) in p.pos[k].iter_mut().zip(centre) {
                *x = c + 0.8 * (*x - c);
            }
            patch.push(p.id[k]);
        }
    }
    sim.step(1.0).expect("one step");
    let p = &sim.particles;
    let mut squares = 0.0;
    let mut velocities: Vec<_> = (0..p.len())
        .filter(|&k| p.kind[k] == Kind::Fluid)
        .map(|k| {
            if patch.contains(&p.id[k]) {
                squares += radius(p.pos[k]).powi(2);
            }
            (p.id[k], p.vel[k])
        })
        .collect();
    velocities.sort_by_key(|&(id, _)| id);
    (
        velocities.into_iter().map(|(_, v)| v).collect(),
        (squares / patch.len() as f64).sqrt(),
    )
}

#[test]
fn the_density_term_in_the_positions_stays_out_of_the_velocity_and_spreads_a_squeezed_patch() {
    let (still, squeezed) = one_step(&["pressure.density_relaxation=0"]);
    let (in_velocity, _) = one_step(&["pressure.density_relaxation=0.5"]);
    let (in_positions, spread) = one_step(&[
        "pressure.density_relaxation=0.5",
        "pressure.density_correction=\"position\"",
    ]);
    // The flow has no divergence: without the term nothing moves.
    let largest = |v: &[[f64; 2]]| v.iter().fold(0.0_f64, |m, u| m.max(u[0].hypot(u[1])));
    assert!(largest(&still) < 1e-12, "{}", largest(&still));
    // In the velocity the term sets the fluid moving; in the positions it
    // leaves the velocity as it was, to the bit.
    assert!(largest(&in_velocity) > 1e-3, "{}", largest(&in_velocity));
    assert_eq!(still, in_positions);
    // And it spreads the squeezed patch out again (by 11 % in this step).
    assert!(
        spread > 1.05 * squeezed,
        "RMS radius {spread} against {squeezed} without the term"
    );
}
