//! Bodies in the fluid (standalone: the body-node library gives the states):
//! no fluid inside the undulating fish, finite forces, and a moving cylinder
//! that drags the fluid with it.

use body_node::Body;
use protocol::config::SceneConfig;
use sph::simulation::Simulation;

fn scene(name: &str, overrides: &[&str]) -> (Simulation, Vec<Body>) {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let config = SceneConfig::load_scene(name, &overrides).expect("valid scene");
    let bodies: Vec<Body> = config
        .bodies
        .iter()
        .map(|b| Body::new(b, config.resolution.dx).unwrap())
        .collect();
    let initial = bodies.iter().map(|b| b.state(0.0)).collect();
    let volumes = bodies
        .iter()
        .map(|b| b.particle_volumes().to_vec())
        .collect();
    (
        Simulation::with_bodies(config, initial, volumes).expect("setup"),
        bodies,
    )
}

fn run(sim: &mut Simulation, bodies: &[Body]) {
    run_each(sim, bodies, |_, _| {});
}

/// [`run`], calling `each(sim, dt)` after every step.
fn run_each(sim: &mut Simulation, bodies: &[Body], mut each: impl FnMut(&Simulation, f64)) {
    let end = sim.config.time.end;
    let mut provider = |_: u64, t: f64, _: &[sph::bodies::BodyForce]| {
        Ok(bodies.iter().map(|b| b.state(t)).collect())
    };
    while sim.time < end - 1e-12 {
        let dt = sim
            .step_with_bodies(end, &mut provider)
            .expect("stable step")
            .dt;
        assert_eq!(
            sim.penetrations(),
            0,
            "fluid inside a body at t = {}",
            sim.time
        );
        each(sim, dt);
    }
}

#[test]
fn no_fluid_particle_ends_inside_the_undulating_fish() {
    let (mut sim, bodies) = scene(
        "fish_single",
        &["solver.scheme=wcsph", "resolution.dx=0.04", "time.end=1.5"],
    );
    let fluid_before = sim.fluid_count();
    run(&mut sim, &bodies);
    assert_eq!(sim.fluid_count(), fluid_before);
    assert_eq!(sim.max_penetrations, 0);
    let f = &sim.body_forces[0];
    println!(
        "fish at t = {:.2}: {f:?}, guard moved {} particles",
        sim.time, sim.wall_reflections
    );
    assert!(f.fx.is_finite() && f.fy.is_finite() && f.torque.is_finite() && f.power.is_finite());
    // The body moves the fluid: its lateral motion must show in the force.
    assert!(f.fx.abs() + f.fy.abs() > 0.0);
}

#[test]
fn the_leech_starts_on_isph_fem_at_half_its_default_spacing() {
    // With the density term as a fixed α = 0.3 this start blew up at step 29
    // (t = 0.016): Δt fell to 1.5e-4 and the source's rate α/Δt rose with it.
    // The scene holds it as a relaxation time τ, whose rate does not.
    let sim = runs_ten_steps_at("leech_single", "0.01", "0.1");
    assert!(sim.config.pressure.density_relaxation_time > 0.0);
    let f = &sim.body_forces[0];
    assert!(
        f.fx.is_finite() && f.fy.is_finite() && f.power.is_finite(),
        "{f:?}"
    );
}

#[test]
fn the_fish_pair_keeps_the_fluid_on_its_tails_on_the_projection_at_its_default_spacing() {
    // The scene's defaults: isph-fem with 4 sequential body passes at CFL
    // 0.125. At CFL 0.25 the pair blows up at step 42 (t = 0.375) at fish_a's
    // tail, and on the former isph-fem settings (single solve, shifting
    // A = 2, no wall flux) at t = 0.56 (dx = 0.02, measured); on these it
    // runs 10 periods.
    let sim = runs_ten_steps_at("fish_pair", "0.02", "0.65");
    let cfg = &sim.config;
    assert_eq!(cfg.solver.scheme, protocol::config::Scheme::IsphFem);
    assert!(cfg.pressure.body_passes > 0);
    for f in &sim.body_forces {
        assert!(
            f.fx.is_finite() && f.fy.is_finite() && f.power.is_finite(),
            "{f:?}"
        );
    }
}

#[test]
fn translating_cylinder_feels_drag_opposite_to_its_motion() {
    let (mut sim, bodies) = scene(
        "moving_cylinder_re1000",
        &["resolution.dx=0.2", "time.end=6"],
    );
    // Moving +x through fluid at rest: the fluid pushes back (fx < 0) and the
    // cylinder does work on the fluid (power > 0), on average over t ∈ [4, 6]
    // (at dx = R/5 a single step's force can take either sign).
    let (mut fx, mut power, mut span) = (0.0, 0.0, 0.0);
    run_each(&mut sim, &bodies, |sim, dt| {
        if sim.time > 4.0 {
            let f = &sim.body_forces[0];
            (fx, power, span) = (fx + f.fx * dt, power + f.power * dt, span + dt);
        }
    });
    let (fx, power) = (fx / span, power / span);
    println!("cylinder over t = 4–6: fx {fx}, power {power}");
    assert!(fx < 0.0 && power > 0.0, "fx {fx}, power {power}");
}

/// The fluid particles of a fresh simulation of `name` that the body node's
/// own geometry (`Body::contains`, not the solver's outline polygon) finds
/// inside a body, and those within `margin` of one (a point `margin` away in
/// one of 16 directions inside it).
fn start_overlaps(name: &str, overrides: &[&str], margin_over_dx: f64) -> (usize, usize, usize) {
    let (sim, bodies) = scene(name, overrides);
    let dx = sim.config.resolution.dx;
    let p = &sim.particles;
    let fluid: Vec<[f64; 2]> = (0..p.len())
        .filter(|&i| p.kind[i] == sph::particles::Kind::Fluid)
        .map(|i| p.pos[i])
        .collect();
    let inside = fluid
        .iter()
        .filter(|&&x| bodies.iter().any(|b| b.contains(x, 0.0)))
        .count();
    let near = fluid
        .iter()
        .filter(|&&x| {
            (0..16).any(|k| {
                let a = std::f64::consts::TAU * k as f64 / 16.0;
                let y = [
                    x[0] + margin_over_dx * dx * a.cos(),
                    x[1] + margin_over_dx * dx * a.sin(),
                ];
                bodies.iter().any(|b| b.contains(y, 0.0))
            })
        })
        .count();
    (inside, near, fluid.len())
}

#[test]
fn no_fluid_particle_starts_inside_a_cylinder_at_any_depth() {
    // At dx = 0.1 the old reach-limited test left 24 fluid particles inside
    // this cylinder (radii 0.21 to 0.70 for R = 1), 206 at dx = 0.05.
    for dx in ["0.1", "0.05", "0.025"] {
        let set = format!("resolution.dx={dx}");
        let (inside, near, fluid) = start_overlaps("moving_cylinder_re1000", &[&set], 0.45);
        assert_eq!(
            (inside, near),
            (0, 0),
            "dx = {dx}: of {fluid} fluid particles"
        );
    }
}

#[test]
fn no_fluid_particle_starts_inside_or_against_a_block_a_fish_or_a_leech() {
    // fish_free_swim's relaxed start (initial.body_relaxation) cuts the
    // lattice at the outline and relaxes it to ρ0: its fluid ends about 0.3
    // dx off the outline (`summary.json` `start` `min_clearance`), not the
    // half spacing of the plain cut.
    for (scene, dx, margin) in [
        ("moving_block_re1000", "0.05", 0.45),
        ("fish_single", "0.02", 0.45),
        ("fish_free_swim", "0.04", 0.2),
        ("fish_free_swim", "0.025", 0.2),
        ("leech_single", "0.02", 0.45),
        ("fish_four_staggered", "0.04", 0.45),
    ] {
        let set = format!("resolution.dx={dx}");
        let (inside, near, fluid) = start_overlaps(scene, &[&set], margin);
        assert_eq!(
            (inside, near),
            (0, 0),
            "{scene} at dx = {dx}: of {fluid} fluid particles"
        );
    }
}

#[test]
fn the_cylinder_runs_at_half_its_default_spacing() {
    // dx = 0.05 blew up within its first 3–11 steps with fluid left inside the body.
    runs_ten_steps_at("moving_cylinder_re1000", "0.05", "1.5");
}

/// `name` at spacing `dx` to time `end`: at least 10 steps, and no fluid
/// particle inside a body after any of them ([`run`]).
fn runs_ten_steps_at(name: &str, dx: &str, end: &str) -> Simulation {
    let (dx, end) = (format!("resolution.dx={dx}"), format!("time.end={end}"));
    let (mut sim, bodies) = scene(name, &[&dx, &end, "output.png=false"]);
    run(&mut sim, &bodies);
    assert!(sim.steps >= 10, "{name}: {} steps", sim.steps);
    assert_eq!(sim.max_penetrations, 0);
    sim
}
