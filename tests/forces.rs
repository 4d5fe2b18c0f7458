//! The force on a body against references, on small, fast versions of the
//! scenes (the release `tisph` binary, standalone): the oscillating
//! cylinder's added mass against potential flow in its tank, the body
//! passes' state independent of the thread count, and what the sequential
//! passes report of their convergence.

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
fn the_oscillating_cylinders_force_is_its_added_mass_at_a_tenth_of_the_radius() {
    // dx = R/10 (the scene's), two periods (the second fitted), 8 pass
    // evaluations by GMRES. Measured: C_a 1.138 against 1.108 + 0.040
    // (−0.9 %), R² 0.973, largest step-to-step jump 0.41 for a force
    // amplitude 0.90, the passes leaving 0.031 of the first correction
    // (median). Four passes one after the other gave R² 0.84 over the
    // scene's four periods; none, 0.21.
    let s = run(
        "cylinder_oscillating",
        "forces_oscillating",
        &["time.end=12.566370614359172"],
    );
    let fit = &s["oscillation"][0];
    println!("{fit}");
    assert_eq!(fit["periods_fitted"], 1);
    assert!((number(fit, "ca_potential") - 1.108391).abs() < 1e-6);
    assert!(number(fit, "ca_relative_error").abs() < 0.05, "{fit}");
    assert!(number(fit, "r_squared") > 0.9, "{fit}");
    assert!(
        number(fit, "max_step_jump") < 0.75 * number(fit, "model_amplitude"),
        "{fit}"
    );
    let passes = &s["body_passes"];
    assert_eq!(passes["evaluations"], 8);
    assert!(number(passes, "median") < 0.1, "{passes}");
}

#[test]
fn the_body_passes_give_the_same_state_on_one_and_two_threads() {
    // GMRES's inner products are summed in fixed chunks, in order.
    let hash = |threads: &str| {
        let out = temp_dir(&format!("forces_threads_{threads}"));
        let status = tisph()
            .args([
                "run",
                "cylinder_oscillating",
                "--standalone",
                "--quiet",
                "--out",
            ])
            .arg(&out)
            .args(["--set", "resolution.dx=0.2", "--set", "time.end=2"])
            .args(["--set", "output.png=false"])
            .env("RAYON_NUM_THREADS", threads)
            .status()
            .expect("tisph runs");
        assert!(status.success());
        let s = summary(&out);
        assert_eq!(s["body_passes"]["evaluations"], 8);
        s["final_state_hash"].as_str().unwrap().to_string()
    };
    assert_eq!(hash("1"), hash("2"));
}

#[test]
fn the_sequential_passes_report_what_their_last_pass_still_corrected() {
    // The translating cylinder at dx = R/5 to t = 4 (7 steps). Measured: the
    // last of 2 passes corrects 0.61 of what the first did (median), the
    // last of 8 0.49: the iteration contracts, slowly (README, Bodies in
    // the step).
    let median = |passes: &str| {
        let s = run(
            "moving_cylinder_re1000",
            &format!("forces_sequential_{passes}"),
            &[
                "resolution.dx=0.2",
                "time.end=4",
                &format!("pressure.body_passes={passes}"),
            ],
        );
        let passes_left = &s["body_passes"];
        println!("{passes_left}");
        assert_eq!(passes_left["evaluations"].to_string(), passes);
        number(passes_left, "median")
    };
    let (two, eight) = (median("2"), median("8"));
    assert!(two > 0.0 && two < 1.0, "{two}");
    assert!(eight < two, "8 passes leave {eight}, 2 leave {two}");
}
