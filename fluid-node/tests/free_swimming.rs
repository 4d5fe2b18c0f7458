//! A free swimmer in the fluid (standalone run: the body-node library answers
//! the step requests with the fluid's forces): it swims from rest against its
//! travelling wave at a finite speed, with what swimmers are judged by
//! (`summary.json` `swimming`) consistent with its forces and its kinematics,
//! and the added-mass update keeps a light body stable where the plain
//! explicit update blows up. A prescribed fish's swimming metrics against
//! its own forces and its kinematics' tail amplitude.

use fluid_node::run::{RunOutcome, run_standalone};
use protocol::config::SceneConfig;
use protocol::wire::RunId;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// `fish_free_swim` at dx = 0.05 in a 5 × 2 tank, the eel's head 1.5 L from
/// the right wall, to t = `end`, with `overrides`; run standalone in a temp dir.
fn swim(name: &str, end: f64, overrides: &[&str]) -> (RunOutcome, PathBuf) {
    let scene = ["domain.size=[5.0, 2.0]", "bodies.0.position=[3.5, 1.0]"];
    let all: Vec<&str> = scene.iter().chain(overrides).copied().collect();
    run("fish_free_swim", name, end, &all)
}

/// A built-in scene at dx = 0.05 to t = `end`, with `overrides`, standalone in a temp dir.
fn run(scene: &str, name: &str, end: f64, overrides: &[&str]) -> (RunOutcome, PathBuf) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../configs/{scene}.toml"));
    let mut all: Vec<String> = ["resolution.dx=0.05", "output.png=false", "output.frames=0"]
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

/// The largest |U| of the eel up to t = 0.1 at CFL 0.0625 (or its blow-up),
/// with `overrides`, and the run's outcome.
fn start_speed(name: &str, overrides: &[&str]) -> (f64, RunOutcome) {
    let all: Vec<&str> = ["solver.cfl=0.0625"]
        .iter()
        .chain(overrides)
        .copied()
        .collect();
    let (outcome, out) = swim(name, 0.1, &all);
    let motion = columns(&out.join("body_motion.csv"), &["u"]);
    let _ = std::fs::remove_dir_all(&out);
    (
        motion.iter().map(|row| row[0].abs()).fold(0.0, f64::max),
        outcome,
    )
}

#[test]
fn the_relaxed_start_keeps_the_free_eel_from_being_kicked_by_the_tank() {
    // Cut half a spacing off the outline, the fluid beside the eel starts up
    // to a fifth below ρ0 and the density term draws the missing fluid in
    // from the whole tank in the first steps: measured with the single solve,
    // |U| up to 1.00 V by t = 0.1 (a thrust of 19.9), against 0.048 V with
    // the scene's relaxed start; with the scene's 4 body passes, 0.74 V and a
    // blow-up at step 4 (t = 0.007), against 0.071 V relaxed, and with its
    // density term as a time (τ = 0.0144) as well, 0.52 V against 0.068 V.
    let (relaxed, outcome) = start_speed("start-relaxed", &[]);
    let (cut, cut_outcome) = start_speed("start-cut", &["initial.body_relaxation=0"]);
    println!(
        "largest |U| to t = 0.1: relaxed start {relaxed:.3} V ({}), lattice cut {cut:.3} V ({})",
        outcome.summary.status, cut_outcome.summary.status
    );
    assert_eq!(outcome.summary.status, "ok");
    assert!(relaxed < 0.15, "{relaxed}");
    assert!(cut > 0.5, "{cut}");
    // What the relaxation reports: the fluid beside the eel brought to ρ0,
    // none inside it.
    let start = outcome.summary.start.expect("the scene relaxes its start");
    println!("{start:?}");
    assert_eq!((start.iterations, start.inside), (100, 0));
    assert!(start.min_density_after > 0.95, "{start:?}");
    assert!(
        start.min_density_after > start.min_density_before,
        "{start:?}"
    );
    assert!(start.min_clearance > 0.2, "{start:?}");
    assert!(cut_outcome.summary.start.is_none());
}

#[test]
fn the_body_passes_keep_the_fluid_on_the_free_eels_tail_at_l_over_50() {
    // With the single solve the pressure answers only part of the thin
    // tail's sideways motion: the fluid on the side the tail leaves does not
    // follow, a void 1.5–2 dx wide opens over and then under the tail within
    // the first half period, and the flow into it blows the run up (at
    // dx = 0.02 in the scene's tank: t = 0.43, step 100). The scene's 4
    // passes keep the fluid on the tail. The scene's own 10 × 2 tank, not
    // the 5 × 2 one of `swim`: there the single solve ran to t = 3 once the
    // surge update took the fluid's force as the answer to its last update
    // (before, when it took it for the one before, it blew up at t = 0.41
    // in both tanks).
    let at = |passes: &str| {
        let (outcome, out) = run(
            "fish_free_swim",
            &format!("tail-{passes}"),
            0.6,
            &[
                "resolution.dx=0.02",
                &format!("pressure.body_passes={passes}"),
            ],
        );
        let _ = std::fs::remove_dir_all(&out);
        println!("{passes} passes: {}", outcome.summary.status);
        outcome.summary
    };
    let single = at("0");
    assert!(single.status.starts_with("blow-up"), "{}", single.status);
    assert!(single.t_end > 0.3 && single.t_end < 0.5, "{}", single.t_end);
    let passes = at("4");
    assert_eq!(passes.status, "ok");
    assert_eq!(passes.max_penetrations, 0);
}

#[test]
fn free_swimmer_accelerates_from_rest_against_its_travelling_wave() {
    let (outcome, out) = swim("forward", 3.0, &[]);
    let s = &outcome.summary;
    assert_eq!(s.status, "ok");
    assert_eq!(s.penetrations, 0);
    let eel = &s.swimming[0];
    let end = eel.end.expect("a free swimmer's rigid motion");
    let max_speed = eel.max_speed.expect("a free swimmer's speed");
    let start: f64 = std::fs::read_to_string(out.join("body_motion.csv"))
        .unwrap()
        .lines()
        .nth(1)
        .and_then(|row| row.split(',').nth(2))
        .and_then(|x| x.parse().ok())
        .expect("body_motion.csv starts with the state at t = 0");
    println!(
        "t = {}: x {start:.3} → {:.3}, U = {:?}, period mean {:?} V, largest |U| {:.3}",
        s.t_end, end.position[0], end.velocity, eel.speed_over_wave_speed, max_speed
    );
    // The wave runs head → tail (+x): the eel swims towards −x, and it moves
    // at a sizeable fraction of the wave speed (0.34 V over the third period,
    // 0.69 L from the start, measured at this dx and the scene's CFL 0.125).
    assert!(end.velocity[0] < 0.0, "{end:?}");
    assert!(start - end.position[0] > 0.3, "{start} → {end:?}");
    let v = eel.wave_speed;
    let mean = eel.mean_speed.expect("a run longer than one period");
    assert!(mean > 0.2 * v && mean < v, "{mean}");
    assert!(max_speed < 1.5 * v, "{max_speed}");

    // What it is judged by, over the third period (the only whole one after
    // the first two). Every step's thrust is −fx of forces.csv (heading 0,
    // the head towards −x) and its power forces.csv's.
    assert_eq!((eel.window, eel.periods), (Some([2.0, 3.0]), 1));
    let forces = columns(&out.join("forces.csv"), &["t", "fx", "power"]);
    let motion = columns(&out.join("body_motion.csv"), &["t", "thrust", "power"]);
    assert_eq!(
        motion.len(),
        forces.len() + 1,
        "body_motion.csv has t = 0 too"
    );
    for (f, m) in forces.iter().zip(&motion[1..]) {
        assert_eq!((m[0], m[1], m[2]), (f[0], -f[1], f[2]));
    }
    let thrust_mean = trapezoid_mean(&forces, |r| -r[1], 2.0, 3.0);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-3);
    assert!(
        close(eel.thrust_mean.unwrap(), thrust_mean),
        "{eel:?} {thrust_mean}"
    );
    // Self-propelled: the mean force is the mass times a small mean
    // acceleration, a fraction of the force's swing (0.04 of the RMS, measured).
    let rms = eel.thrust_rms.unwrap();
    assert!(
        thrust_mean.abs() < 0.25 * rms,
        "{thrust_mean} against RMS {rms}"
    );
    let power = eel.power_mean.unwrap();
    assert!(power > 0.0, "the eel spends power: {power}");
    // The tail, relative to the centre of mass, swings at least the
    // envelope's 2 A(L) = 0.25 L (the recoil adds the centroid's sway; 0.286
    // measured at this dx).
    let excursion = eel.tail_excursion.unwrap();
    assert!((0.25..0.32).contains(&excursion), "{excursion}");
    let (u, period) = (eel.speed_mean.unwrap(), eel.period);
    assert!(close(eel.strouhal.unwrap(), excursion / (period * u)));
    assert!(close(
        eel.cost_of_transport.unwrap(),
        power / (eel.mass * u)
    ));
    // The pressure thrust drives it against the viscous drag: a Froude
    // efficiency between 0 and 1 (0.17 measured).
    let eta = eel.froude_efficiency.unwrap();
    assert!(eta > 0.0 && eta < 1.0, "{eta}");
    assert!(close(eta, eel.thrust_pressure_mean.unwrap() * u / power));
    assert_eq!(eel.thrust_per_power, None);
    let _ = std::fs::remove_dir_all(&out);
}

/// The named columns of a CSV file, one row per line.
fn columns(path: &Path, names: &[&str]) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let index: Vec<usize> = names
        .iter()
        .map(|n| header.iter().position(|h| h == n).unwrap())
        .collect();
    lines
        .map(|line| {
            let cells: Vec<&str> = line.split(',').collect();
            index.iter().map(|&k| cells[k].parse().unwrap()).collect()
        })
        .collect()
}

/// The time mean over [a, b] of value(row), rows (t first) joined by straight lines.
fn trapezoid_mean(rows: &[Vec<f64>], value: impl Fn(&[f64]) -> f64, a: f64, b: f64) -> f64 {
    let at = |t: f64| {
        let k = rows.partition_point(|r| r[0] < t).clamp(1, rows.len() - 1);
        let (r0, r1) = (&rows[k - 1], &rows[k]);
        let w = (t - r0[0]) / (r1[0] - r0[0]);
        value(r0) + w * (value(r1) - value(r0))
    };
    let mut points = vec![(a, at(a))];
    points.extend(
        rows.iter()
            .filter(|r| r[0] > a && r[0] < b)
            .map(|r| (r[0], value(r))),
    );
    points.push((b, at(b)));
    let integral: f64 = points
        .windows(2)
        .map(|w| 0.5 * (w[1].0 - w[0].0) * (w[0].1 + w[1].1))
        .sum();
    integral / (b - a)
}

#[test]
fn a_prescribed_fish_is_judged_by_its_own_forces_and_its_kinematics_tail() {
    // fish_single on wcsph (A = 2) at dx = 0.05, where its isph-fem settings
    // blow up (t = 2.2): the fish undulates in place, so the quantities that
    // divide by a swimming speed are null, and its tail swings the linear
    // envelope's 2 A = 0.2 L (0.2015 measured: the tip extrapolated from the
    // outline's last stations).
    let wcsph = ["solver.scheme=wcsph", "solver.shifting_coefficient=2"];
    let (outcome, out) = run("fish_single", "prescribed", 3.0, &wcsph);
    let s = &outcome.summary;
    assert_eq!(s.status, "ok");
    let fish = &s.swimming[0];
    assert!(!fish.free);
    assert_eq!((fish.window, fish.periods), (Some([2.0, 3.0]), 1));
    let excursion = fish.tail_excursion.unwrap();
    assert!((excursion - 0.2).abs() < 0.004, "{excursion}");
    let forces = columns(&out.join("forces.csv"), &["t", "fx", "fy", "power"]);
    let per_step = columns(
        &out.join("swimming.csv"),
        &["t", "thrust", "lateral", "power"],
    );
    assert_eq!(per_step.len(), forces.len() + 1);
    for (f, m) in forces.iter().zip(&per_step[1..]) {
        assert_eq!((m[0], m[1], m[2], m[3]), (f[0], -f[1], f[2], f[3]));
    }
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-3);
    let thrust = trapezoid_mean(&forces, |r| -r[1], 2.0, 3.0);
    let power = trapezoid_mean(&forces, |r| r[3], 2.0, 3.0);
    let lateral = trapezoid_mean(&forces, |r| r[2] * r[2], 2.0, 3.0).sqrt();
    assert!(close(fish.thrust_mean.unwrap(), thrust), "{fish:?}");
    assert!(close(fish.power_mean.unwrap(), power), "{fish:?}");
    assert!(close(fish.lateral_rms.unwrap(), lateral), "{fish:?}");
    // A fish undulating in place pushes itself forward (−x) and spends power.
    assert!(thrust > 0.0 && power > 0.0, "{thrust} {power}");
    assert!(close(fish.thrust_per_power.unwrap(), thrust / power));
    for (what, v) in [
        ("speed", fish.speed_mean),
        ("Froude efficiency", fish.froude_efficiency),
        ("Strouhal number", fish.strouhal),
        ("cost of transport", fish.cost_of_transport),
    ] {
        assert_eq!(v, None, "{what} of a fish held in place");
    }
    assert!(!out.join("body_motion.csv").exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn added_mass_update_keeps_a_light_eel_stable_where_the_explicit_update_blows_up() {
    // ρ_b/ρ = 0.03: the eel's mass is a quarter of the ellipse's surge added
    // mass ρ π b² (b = 0.06). Measured at this dx on the scene's settings (4
    // body passes, τ, CFL 0.125): the plain explicit update blows up at step
    // 10 (t = 0.036); with the added mass the eel reaches t = 2 with
    // |U| ≤ 0.97 V. The update takes the fluid's force as the answer to its
    // last velocity change: with the two-step lag it assumed before (the
    // fluid took the body state at the end of its step then) this eel blew
    // up at t = 0.17, and at t = 0.55 at CFL 0.25.
    let light = ["bodies.0.density_ratio=0.03"];
    let explicit_case: Vec<&str> = light
        .iter()
        .copied()
        .chain(["bodies.0.added_mass=0"])
        .collect();
    let (explicit, out) = swim("explicit", 1.0, &explicit_case);
    let _ = std::fs::remove_dir_all(&out);
    println!("explicit: {}", explicit.summary.status);
    assert!(!explicit.ok);
    assert!(explicit.summary.steps <= 40, "{}", explicit.summary.steps);
    assert!(
        explicit.summary.status.contains("blow-up"),
        "{}",
        explicit.summary.status
    );
    let (treated, out) = swim("added-mass", 1.0, &light);
    let _ = std::fs::remove_dir_all(&out);
    let eel = &treated.summary.swimming[0];
    let max_speed = eel.max_speed.expect("a free swimmer's speed");
    println!(
        "added mass: {}, largest |U| {max_speed:.3}",
        treated.summary.status
    );
    assert_eq!(treated.summary.status, "ok");
    assert!(max_speed < 1.5 * eel.wave_speed, "{max_speed}");
}
