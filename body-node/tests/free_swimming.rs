//! Free swimmers without a fluid solver: the placed states are a rigid motion
//! of the prescribed undulation, momentum and angular momentum hold when no
//! force acts, and the added-mass update keeps a light body stable against a
//! model fluid where the plain explicit update diverges.

use body_node::{Body, BodyState, FluidAround, SceneBodies};
use protocol::bodies::{
    BodyConfig, Envelope, FreeSwimming, Freedoms, Motion, Shape, TrailingEdge, Undulation,
};
use protocol::wire::{BodyForce, Header, RunId, StepRequest};
use std::path::PathBuf;

const ALL: Freedoms = Freedoms {
    surge: true,
    sway: true,
    yaw: true,
};

const SURGE: Freedoms = Freedoms {
    surge: true,
    sway: false,
    yaw: false,
};

const WATER: FluidAround = FluidAround {
    density: 1000.0,
    body_force: [0.0, 0.0],
};

/// A NACA0012 eel of length 1 on the Carling envelope, no ramp (so that it
/// deforms from the first step), free in `free`.
fn eel(free: Freedoms, density_ratio: f64, added_mass: f64) -> BodyConfig {
    BodyConfig {
        name: "eel".into(),
        shape: Shape::Naca {
            length: 1.0,
            thickness: 0.12,
            trailing_edge: TrailingEdge::Closed,
        },
        position: [2.0, 1.0],
        motion: Motion::Undulating(Undulation {
            envelope: Envelope::Carling,
            wavelength: 1.0,
            period: 1.0,
            phase: 0.4,
            ramp_periods: 0.0,
        }),
        swimming: Some(FreeSwimming {
            free,
            density_ratio,
            added_mass,
        }),
    }
}

fn force(fx: f64, fy: f64, torque: f64) -> BodyForce {
    BodyForce {
        body: "eel".into(),
        fx,
        fy,
        torque,
        power: 0.0,
        ..BodyForce::default()
    }
}

/// Σ V r / Σ V and Σ V v / Σ V.
fn weighted_means(state: &BodyState, volumes: &[f64]) -> ([f64; 2], [f64; 2]) {
    let area: f64 = volumes.iter().sum();
    let (mut x, mut u) = ([0.0; 2], [0.0; 2]);
    for ((p, v), w) in state.positions.iter().zip(&state.velocities).zip(volumes) {
        for a in 0..2 {
            x[a] += w * p[a] / area;
            u[a] += w * v[a] / area;
        }
    }
    (x, u)
}

/// Σ V (r − X) × (v − U), the angular momentum about the centre of mass over ρ_b.
fn spin(state: &BodyState, volumes: &[f64]) -> f64 {
    let (x, u) = weighted_means(state, volumes);
    state
        .positions
        .iter()
        .zip(&state.velocities)
        .zip(volumes)
        .map(|((p, v), w)| w * ((p[0] - x[0]) * (v[1] - u[1]) - (p[1] - x[1]) * (v[0] - u[0])))
        .sum()
}

#[test]
fn placed_state_is_a_rigid_motion_of_the_undulation_with_exact_velocities() {
    let config = eel(ALL, 0.8, 1.0);
    let mut body = Body::new(&config, 0.02).unwrap();
    let prescribed_config = BodyConfig {
        swimming: None,
        ..config.clone()
    };
    let prescribed = Body::new(&prescribed_config, 0.02).unwrap();
    // At rest at t = 0 the free body is where the config puts it.
    for (p, q) in body
        .state(0.0)
        .positions
        .iter()
        .zip(&prescribed.state(0.0).positions)
    {
        assert!((p[0] - q[0]).abs() < 1e-12 && (p[1] - q[1]).abs() < 1e-12);
    }
    // Push and twist it for a while.
    let (dt, mut t) = (0.01, 0.0);
    for _ in 0..40 {
        body.advance(&force(-30.0, 12.0, 4.0), &WATER, t, t + dt)
            .unwrap();
        t += dt;
    }
    let state = body.state(t);
    let rigid = state.rigid.expect("a free body reports its rigid motion");
    assert!(
        rigid.velocity[0] < 0.0 && rigid.velocity[1] > 0.0 && rigid.heading.abs() > 1e-3,
        "{rigid:?}"
    );
    let volumes = body.particle_volumes();
    let (x, u) = weighted_means(&state, volumes);
    // The centre of mass is X and the deformation carries no momentum.
    for a in 0..2 {
        assert!((x[a] - rigid.position[a]).abs() < 1e-12, "{x:?} {rigid:?}");
        assert!((u[a] - rigid.velocity[a]).abs() < 1e-12, "{u:?} {rigid:?}");
    }
    // Distances between particles are those of the prescribed body: rigid placement.
    let reference = prescribed.state(t);
    for (i, j) in [
        (0, 7),
        (3, 100),
        (50, 150),
        (10, reference.positions.len() - 1),
    ] {
        let d = |s: &BodyState| {
            let (p, q) = (s.positions[i], s.positions[j]);
            (p[0] - q[0]).hypot(p[1] - q[1])
        };
        assert!((d(&state) - d(&reference)).abs() < 1e-12);
    }
    // Velocities are the time derivative of the positions (central difference
    // across the integrated time, where the rigid motion is continued at
    // constant velocity), particles and surface samples alike.
    let h = 1e-6;
    let (before, after) = (body.state(t - h), body.state(t + h));
    let fd = |a: &[[f64; 2]], b: &[[f64; 2]], k: usize| {
        [
            (b[k][0] - a[k][0]) / (2.0 * h),
            (b[k][1] - a[k][1]) / (2.0 * h),
        ]
    };
    let mut worst: f64 = 0.0;
    for k in 0..state.positions.len() {
        let v = fd(&before.positions, &after.positions, k);
        worst = worst.max((v[0] - state.velocities[k][0]).hypot(v[1] - state.velocities[k][1]));
    }
    for k in 0..state.surface.positions.len() {
        let v = fd(&before.surface.positions, &after.surface.positions, k);
        let exact = state.surface.velocities[k];
        worst = worst.max((v[0] - exact[0]).hypot(v[1] - exact[1]));
    }
    println!("velocity against the central difference: worst {worst:.1e}");
    assert!(worst < 1e-6, "worst {worst:e}");
    // Normals turn with the body.
    let (n, n0) = (state.surface.normals[0], reference.surface.normals[0]);
    let turned = rigid.heading.sin_cos();
    assert!((n[0] - (turned.1 * n0[0] - turned.0 * n0[1])).abs() < 1e-12);
    // The inside test and the velocity field follow the placed body.
    let inside = state.positions[100];
    assert!(body.contains(inside, t));
    let v = body.velocity_at(inside, t).unwrap();
    let exact = state.velocities[100];
    assert!((v[0] - exact[0]).abs() < 1e-9 && (v[1] - exact[1]).abs() < 1e-9);
}

#[test]
fn undulating_body_without_force_keeps_its_momentum_and_angular_momentum() {
    // No fluid, no force: a free body cannot swim. The deformation's recoil
    // turns it (yaw) but its centre stays and its angular momentum holds.
    let mut body = Body::new(&eel(ALL, 1.0, 0.0), 0.02).unwrap();
    let volumes = body.particle_volumes().to_vec();
    let start = body.state(0.0);
    let (x0, _) = weighted_means(&start, &volumes);
    let h0 = spin(&start, &volumes);
    let (dt, mut t) = (0.005, 0.0);
    let mut turned: f64 = 0.0;
    for _ in 0..400 {
        body.advance(&force(0.0, 0.0, 0.0), &WATER, t, t + dt)
            .unwrap();
        t += dt;
        let state = body.state(t);
        let (x, u) = weighted_means(&state, &volumes);
        assert!((x[0] - x0[0]).abs() < 1e-12 && (x[1] - x0[1]).abs() < 1e-12);
        assert!(u[0].abs() < 1e-12 && u[1].abs() < 1e-12);
        let h = spin(&state, &volumes);
        assert!((h - h0).abs() < 1e-12, "t = {t}: H = {h}, H(0) = {h0}");
        turned = turned.max(state.rigid.unwrap().heading.abs());
    }
    println!("yaw recoil without fluid: largest heading {turned:.4} rad");
    assert!(turned > 1e-3, "the recoil must turn the body");
}

/// Runs a body free in surge against a model fluid whose force sent with step
/// n is a thrust minus the added mass m times the velocity change of the
/// last update over the fluid's last step (its late reaction), with steps of
/// alternating length; returns the velocities and step lengths.
fn against_model_fluid(
    density_ratio: f64,
    added_mass: f64,
    m: f64,
    thrust: f64,
) -> (Vec<f64>, Vec<f64>) {
    let mut body = Body::new(&eel(SURGE, density_ratio, added_mass), 0.02).unwrap();
    let mut t = 0.0;
    let (mut velocities, mut steps) = (vec![0.0; 2], vec![1.0; 2]);
    for n in 0..100 {
        let dt = if n % 2 == 0 { 0.01 } else { 0.007 };
        let j = velocities.len();
        let reaction = m * (velocities[j - 1] - velocities[j - 2]) / steps[j - 1];
        let f = force(WATER.density * (thrust - reaction), 0.0, 0.0);
        body.advance(&f, &WATER, t, t + dt).unwrap();
        t += dt;
        velocities.push(body.state(t).rigid.unwrap().velocity[0]);
        steps.push(dt);
    }
    (velocities.split_off(1), steps.split_off(1))
}

#[test]
fn added_mass_update_keeps_a_light_body_stable_where_the_explicit_one_diverges() {
    let body = Body::new(&eel(SURGE, 1.0, 1.0), 0.02).unwrap();
    let area: f64 = body.particle_volumes().iter().sum();
    // The model fluid's added mass is the ellipse estimate ρ π b² (b = 0.06,
    // NACA0012's largest half-thickness), 1.37 times the mass of a body 0.1
    // times as dense as the fluid.
    let m = std::f64::consts::PI * 0.06f64.powi(2);
    let density_ratio = 0.1;
    let mass = density_ratio * area;
    let thrust = 0.01;
    println!("M/ρ = {mass:.5}, m_a/ρ = {m:.5}, m_a/M = {:.2}", m / mass);
    assert!(m / mass > 1.0);
    // Explicit: every step multiplies the velocity change by about −m_a/M.
    let (explicit, _) = against_model_fluid(density_ratio, 0.0, m, thrust);
    let last = explicit.last().unwrap().abs();
    println!("explicit after 100 steps |U| = {last:.3e}");
    assert!(last > 1e4, "{last}");
    // With the added mass on the left: the physical (M + m_a) dU/dt = T (to
    // 1e-3: the body's estimate uses its sampled largest half-thickness).
    let (treated, steps) = against_model_fluid(density_ratio, 1.0, m, thrust);
    let mut time = 0.0;
    for (n, (u, dt)) in treated.iter().zip(&steps).enumerate().skip(1) {
        time += dt;
        let exact = thrust * time / (mass + m);
        assert!((u - exact).abs() < 1e-3 * exact, "step {n}: {u} vs {exact}");
    }
}

#[test]
fn scene_bodies_answer_with_the_request_forces_and_name_what_is_wrong() {
    let path = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/fish_free_swim.toml"
    ));
    let config =
        protocol::config::SceneConfig::load(&path, &["resolution.dx=0.05".to_string()]).unwrap();
    let run = RunId::new("free").unwrap();
    let mut bodies = SceneBodies::new(&config).unwrap();
    let request = |step: u64, time: f64, next: f64, forces: Vec<BodyForce>| StepRequest {
        header: Header::new(&run, step, time),
        dt: next - time,
        next_time: next,
        forces,
    };
    let start = bodies
        .answer(&run, &request(0, 0.0, 0.0, vec![force(0.0, 0.0, 0.0)]))
        .unwrap();
    assert_eq!(start.bodies[0].rigid.unwrap().velocity, [0.0, 0.0]);
    // A push towards −x moves the eel towards −x.
    let moved = bodies
        .answer(&run, &request(1, 0.0, 0.01, vec![force(-1.0, 0.0, 0.0)]))
        .unwrap();
    assert_eq!(moved.header.time, 0.01);
    assert!(moved.bodies[0].rigid.unwrap().velocity[0] < 0.0);
    // No force for the free swimmer.
    let e = bodies
        .answer(&run, &request(2, 0.01, 0.02, Vec::new()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("eel") && e.contains("no force"), "{e}");
    // A step that does not start where the body is (step 2 skipped).
    let e = bodies
        .answer(&run, &request(3, 0.02, 0.03, vec![force(0.0, 0.0, 0.0)]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("skipped or repeated"), "{e}");
    let e = bodies
        .answer(
            &run,
            &request(2, 0.01, 0.02, vec![force(f64::NAN, 0.0, 0.0)]),
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("not finite"), "{e}");
}
