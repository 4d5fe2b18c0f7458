//! Bodies that leave the tank, enter an obstacle or another body anywhere on
//! their prescribed paths are refused before the run, naming the body; every
//! built-in scene is placed correctly at its defaults.

use body_node::SceneBodies;
use protocol::config::SceneConfig;

fn check(scene: &str, sets: &[&str]) -> Result<(), String> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let config = SceneConfig::load_scene(scene, &sets).map_err(|e| format!("config: {e}"))?;
    let bodies = SceneBodies::new(&config).map_err(|e| format!("sampling: {e}"))?;
    bodies.check_placement(&config).map_err(|e| e.to_string())
}

#[test]
fn every_built_in_scene_keeps_its_bodies_in_the_tank_and_apart() {
    for scene in protocol::scenes::names() {
        check(scene, &[]).unwrap_or_else(|e| panic!("{scene}: {e}"));
    }
}

#[test]
fn a_body_outside_the_tank_or_across_a_wall_is_refused() {
    for (sets, at) in [
        (&["bodies.0.position=[50.0, 4.0]"][..], "t = 0.000000"),
        (&["bodies.0.position=[0.5, 4.0]"][..], "x = -0.5"),
        (&["bodies.0.radius=3.5"][..], "outside the tank"),
    ] {
        let e = check("moving_cylinder_re1000", sets).unwrap_err();
        assert!(
            e.starts_with("body `cylinder`: ") && e.contains(at),
            "{sets:?}: {e}"
        );
    }
    // Wider than the tank: refused by the config, before it is sampled.
    let e = check("moving_cylinder_re1000", &["bodies.0.radius=10"]).unwrap_err();
    assert!(e.starts_with("config: ") && e.contains("cannot fit"), "{e}");
    // Fine at the scene's end time, through the right wall later on.
    let e = check("moving_cylinder_re1000", &["time.end=200"]).unwrap_err();
    assert!(e.contains("x = 15.") && e.contains("time.end"), "{e}");
    // The fish of fish_single held across the top wall.
    let e = check("fish_single", &["bodies.0.position=[1.5, 1.98]"]).unwrap_err();
    assert!(
        e.starts_with("body `fish`: ") && e.contains("reaches y = "),
        "{e}"
    );
}

#[test]
fn a_body_thinner_than_one_spacing_or_waving_finer_than_four_is_refused() {
    // The fish's greatest thickness 0.12 and the leech's 0.06 against dx.
    let e = check("fish_single", &["resolution.dx=0.25"]).unwrap_err();
    assert!(e.contains("thickness: 0.12 is below 1 dx = 0.25"), "{e}");
    let e = check("leech_single", &["resolution.dx=0.1"]).unwrap_err();
    assert!(e.contains("thickness: 0.06 is below 1 dx = 0.1"), "{e}");
    check("leech_single", &["resolution.dx=0.05"]).unwrap();
    // A body wave shorter than four spacings is drawn by no particle.
    let e = check("fish_single", &["bodies.0.wavelength=1e-6"]).unwrap_err();
    assert!(e.contains("wavelength: 0.000001 is below 4 dx"), "{e}");
}

#[test]
fn a_body_faster_than_the_runs_speed_limit_is_refused() {
    // A fish undulating a million times a second: 6e5 against 10 U = 10.
    let e = check("fish_single", &["bodies.0.period=1e-6"]).unwrap_err();
    assert!(
        e.starts_with("body `fish`: ") && e.contains("10 U = 1.0000e1"),
        "{e}"
    );
    let e = check("moving_cylinder_re1000", &["bodies.0.velocity=[5.0, 0.0]"]).unwrap_err();
    assert!(e.contains("fluid.velocity_scale"), "{e}");
}

#[test]
fn overlapping_bodies_and_bodies_in_obstacles_are_refused() {
    let e = check(
        "fish_pair",
        &[
            "bodies.1.position=[1.2, 1.5]",
            "bodies.0.position=[1.0, 1.5]",
        ],
    )
    .unwrap_err();
    assert!(e.contains("lies inside body"), "{e}");
    // An obstacle on the translating cylinder's path (x from 3 to 7, R = 1).
    let text = protocol::scenes::built_in("moving_cylinder_re1000")
        .unwrap()
        .to_string()
        + "\n[[domain.obstacles]]\ncentre = [8.5, 4.0]\nsize = [1.0, 1.0]\n";
    let config = SceneConfig::from_toml(&text, "obstacle", &[]).unwrap();
    let bodies = SceneBodies::new(&config).unwrap();
    let e = bodies.check_placement(&config).unwrap_err().to_string();
    assert!(e.contains("domain.obstacles[0]"), "{e}");
    let config = SceneConfig::from_toml(&text, "obstacle", &["time.end=30".to_string()]).unwrap();
    assert!(
        SceneBodies::new(&config)
            .unwrap()
            .check_placement(&config)
            .is_ok()
    );
}
