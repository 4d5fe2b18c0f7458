//! A free swimmer in the fluid (standalone run: the body-node library answers
//! the step requests with the fluid's forces): it swims from rest against its
//! travelling wave at a finite speed, and the added-mass update keeps a light
//! body stable where the plain explicit update blows up.

use fluid_node::run::{RunOutcome, run_standalone};
use protocol::config::SceneConfig;
use protocol::wire::RunId;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// `fish_free_swim` at dx = 0.05 in a 5 × 2 tank, the eel's head 1.5 L from
/// the right wall, to t = `end`, with `overrides`; run standalone in a temp dir.
fn swim(name: &str, end: f64, overrides: &[&str]) -> (RunOutcome, PathBuf) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/fish_free_swim.toml");
    let mut all: Vec<String> = [
        "resolution.dx=0.05",
        "domain.size=[5.0, 2.0]",
        "bodies.0.position=[3.5, 1.0]",
        "output.png=false",
        "output.frames=0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    all.push(format!("time.end={end}"));
    all.extend(overrides.iter().map(|s| s.to_string()));
    let config = SceneConfig::load(&path, &all).expect("valid scene");
    let out = std::env::temp_dir().join(format!("tisph-free-{name}-{}", std::process::id()));
    let outcome = run_standalone(
        config,
        &out,
        RunId::new(name).unwrap(),
        &mut |_| {},
        &AtomicBool::new(false),
    )
    .expect("the run starts");
    (outcome, out)
}

#[test]
fn free_swimmer_accelerates_from_rest_against_its_travelling_wave() {
    let (outcome, out) = swim("forward", 3.0, &[]);
    let s = &outcome.summary;
    assert_eq!(s.status, "ok");
    assert_eq!(s.penetrations, 0);
    let eel = &s.swimming[0];
    let start: f64 = std::fs::read_to_string(out.join("body_motion.csv"))
        .unwrap()
        .lines()
        .nth(1)
        .and_then(|row| row.split(',').nth(2))
        .and_then(|x| x.parse().ok())
        .expect("body_motion.csv starts with the state at t = 0");
    println!(
        "t = {}: x {start:.3} → {:.3}, U = {:?}, period mean {:?} V, largest |U| {:.3}",
        s.t_end, eel.end.position[0], eel.end.velocity, eel.speed_over_wave_speed, eel.max_speed
    );
    // The wave runs head → tail (+x): the eel swims towards −x, and it moves
    // at a sizeable fraction of the wave speed (0.38 V over the third period,
    // 0.63 L from the start, measured at this dx).
    assert!(eel.end.velocity[0] < 0.0, "{:?}", eel.end);
    assert!(start - eel.end.position[0] > 0.3, "{start} → {:?}", eel.end);
    let v = eel.wave_speed;
    let mean = eel.mean_speed.expect("a run longer than one period");
    assert!(mean > 0.2 * v && mean < v, "{mean}");
    assert!(eel.max_speed < 1.5 * v, "{}", eel.max_speed);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn added_mass_update_keeps_a_light_eel_stable_where_the_explicit_update_blows_up() {
    // ρ_b/ρ = 0.03: the eel's mass is a quarter of the ellipse's surge added
    // mass ρ π b² (b = 0.06). Measured at this dx: the plain explicit update
    // blows up at step 13 (t = 0.072); with the added mass the eel reaches
    // t = 0.5 with |U| ≤ 0.90 V.
    let light = ["bodies.0.density_ratio=0.03"];
    let (explicit, out) = swim("explicit", 0.5, &[light[0], "bodies.0.added_mass=0"]);
    let _ = std::fs::remove_dir_all(&out);
    println!("explicit: {}", explicit.summary.status);
    assert!(!explicit.ok);
    assert!(
        explicit.summary.status.contains("blow-up"),
        "{}",
        explicit.summary.status
    );
    let (treated, out) = swim("added-mass", 0.5, &light);
    let _ = std::fs::remove_dir_all(&out);
    let eel = &treated.summary.swimming[0];
    println!(
        "added mass: {}, largest |U| {:.3}",
        treated.summary.status, eel.max_speed
    );
    assert_eq!(treated.summary.status, "ok");
    assert!(eel.max_speed < 1.5 * eel.wave_speed, "{}", eel.max_speed);
}
