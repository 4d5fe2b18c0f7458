//! The force on a body against references, on small, fast versions of the
//! scenes (the release `tisph` binary, standalone): the oscillating
//! cylinder's added mass against potential flow in its tank, and the
//! impulsively started cylinder's drag against Koumoutsakos & Leonard.

mod common;

use common::{summary, temp_dir, tisph};

/// `tisph run <scene> --standalone` with `sets`, and its summary.
fn run(scene: &str, name: &str, sets: &[&str]) -> serde_json::Value {
    let out = temp_dir(name);
    let mut command = tisph();
    command.args(["run", scene, "--standalone", "--quiet", "--out"]);
    command.arg(&out);
    for set in sets {
        command.args(["--set", set]);
    }
    let status = command.status().expect("tisph runs");
    assert!(status.success(), "{scene} {sets:?} failed");
    summary(&out)
}

fn number(value: &serde_json::Value, key: &str) -> f64 {
    value[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {value}"))
}

#[test]
fn the_oscillating_cylinders_force_is_its_added_mass_at_a_fifth_of_the_radius() {
    // dx = R/5, two periods (the second fitted). Measured: C_a 1.109
    // against 1.108 + 0.040, R² 0.785, largest step-to-step jump 0.60 for a
    // force amplitude 0.93; without the body passes R² is 0.08 and the jump 11.
    let s = run(
        "cylinder_oscillating",
        "forces_oscillating",
        &["resolution.dx=0.2", "time.end=12.566370614359172"],
    );
    let fit = &s["oscillation"][0];
    println!("{fit}");
    assert_eq!(fit["periods_fitted"], 1);
    assert!((number(fit, "ca_potential") - 1.108391).abs() < 1e-6);
    assert!(number(fit, "ca_relative_error").abs() < 0.1, "{fit}");
    assert!(number(fit, "r_squared") > 0.6, "{fit}");
    assert!(
        number(fit, "max_step_jump") < number(fit, "model_amplitude"),
        "{fit}"
    );
}
