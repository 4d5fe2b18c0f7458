//! The `tisph` command line end to end: a real (coarse) scene run, the scene
//! list, and the errors a user sees for bad input.

use std::path::PathBuf;
use std::process::Command;

fn tisph() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tisph"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tisph-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn run_writes_summary_centrelines_and_pngs() {
    let out = temp_dir("run");
    let status = tisph()
        .args([
            "run",
            "cavity_re100",
            "--quiet",
            "--set",
            "resolution.dx=0.05",
            "--set",
            "time.end=1",
        ])
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "ok");
    assert_eq!(summary["scheme"], "isph-fem");
    assert_eq!(summary["particles"]["fluid"], 400);
    assert_eq!(summary["penetrations"], 0);
    assert_eq!(summary["pressure"]["factorizations"], 1);
    assert!(summary["ghia"]["u_max"].as_f64().unwrap() < 0.5);
    assert_eq!(summary["final_state_hash"].as_str().unwrap().len(), 64);
    let csv = std::fs::read_to_string(out.join("centerlines.csv")).unwrap();
    assert!(csv.starts_with("profile,coord,value\n"));
    assert_eq!(
        csv.lines().filter(|l| l.starts_with("u_x0.5,")).count(),
        101
    );
    for png in [
        "final_speed.png",
        "final_pressure.png",
        "final_vorticity.png",
        "centerlines.png",
    ] {
        assert!(out.join(png).metadata().unwrap().len() > 1000, "{png}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn same_config_and_threads_give_the_same_state_hash() {
    let hash = |name: &str| {
        let out = temp_dir(name);
        let status = tisph()
            .args([
                "run",
                "cavity_re100",
                "--quiet",
                "--set",
                "resolution.dx=0.05",
                "--set",
                "time.end=0.3",
            ])
            .args(["--set", "output.png=false"])
            .arg("--out")
            .arg(&out)
            .status()
            .unwrap();
        assert!(status.success());
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let _ = std::fs::remove_dir_all(&out);
        s["final_state_hash"].as_str().unwrap().to_string()
    };
    assert_eq!(hash("hash-a"), hash("hash-b"));
}

#[test]
fn scenes_lists_every_config() {
    let out = tisph().arg("scenes").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let configs = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/configs"))
        .unwrap()
        .count();
    assert_eq!(text.lines().count(), configs);
    assert!(!text.contains("INVALID"), "{text}");
}

#[test]
fn bad_input_gives_errors_that_name_the_cause() {
    let run = |args: &[&str]| {
        let o = tisph()
            .arg("run")
            .args(args)
            .arg("--quiet")
            .output()
            .unwrap();
        (o.status.code(), String::from_utf8(o.stderr).unwrap())
    };
    let (code, err) = run(&["/nonexistent/scene.toml"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("/nonexistent/scene.toml"), "{err}");
    let (code, err) = run(&["cavity_re100", "--set", "solver.shceme=wcsph"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("shceme"), "{err}");
    let (code, err) = run(&["cavity_re100", "--set", "solver.scheme=fast"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("fast") && err.contains("isph-fem"), "{err}");
    let (code, err) = run(&["cavity_re100", "--set", "resolution.dx=-1"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("resolution.dx"), "{err}");
    let (code, err) = run(&["fish_free_swim", "--set", "bodies.0.density_ratio=-1"]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("bodies[0].density_ratio") && err.contains("got -1"),
        "{err}"
    );
    let (code, err) = run(&["fish_free_swim", "--set", "bodies.0.free=[\"heave\"]"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("heave") && err.contains("surge"), "{err}");
}

#[test]
fn an_output_that_cannot_be_written_costs_only_itself() {
    // kinetic_energy.png is a directory: the history cannot be drawn. The run
    // still writes every other output and summary.json, names the failure in
    // its notes, and exits 1; in one process and across the bus alike.
    for (name, mode) in [
        ("unwritable-standalone", &["--standalone"][..]),
        ("unwritable-bus", &[]),
    ] {
        let out = temp_dir(name);
        std::fs::create_dir_all(out.join("kinetic_energy.png")).unwrap();
        let run = tisph()
            .args(["run", "cavity_re100", "--quiet"])
            .args(mode)
            .args(["--set", "resolution.dx=0.05", "--set", "time.end=0.2"])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{name}: {err}");
        let summary = summary(&out);
        assert_eq!(
            summary["status"], "ok",
            "{name}: the computation itself finished"
        );
        let notes = strings(&summary["notes"]);
        assert!(
            notes.len() == 1
                && notes[0].contains("kinetic-energy history")
                && notes[0].contains("kinetic_energy.png"),
            "{name}: {notes:?}"
        );
        let outputs = strings(&summary["outputs"]);
        for file in [
            "final_speed.png",
            "final_pressure.png",
            "final_vorticity.png",
            "centerlines.csv",
            "centerlines.png",
            "centerlines_chart.csv",
        ] {
            assert!(outputs.contains(&file), "{name}: {file} in {outputs:?}");
            assert!(
                out.join(file).metadata().unwrap().len() > 100,
                "{name}: {file}"
            );
        }
        assert!(
            !outputs.contains(&"kinetic_energy.png"),
            "{name}: {outputs:?}"
        );
        assert!(summary["ghia"]["u_max"].as_f64().unwrap() < 1.0, "{name}");
        assert_eq!(summary["final_state_hash"].as_str().unwrap().len(), 64);
        assert!(
            out.join("run.mcap").metadata().unwrap().len() > 1000,
            "{name}"
        );
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn a_vtk_frame_that_cannot_be_written_changes_no_step() {
    // The third VTK frame's file is a directory: every frame from there on
    // fails (the series numbers the frames it wrote), the failure is named in
    // the notes, and the run takes the same steps as one that wrote every
    // frame (a failed output still stops the loop at its times).
    let run = |name: &str, blocked: Option<&str>| {
        let out = temp_dir(name);
        if let Some(file) = blocked {
            std::fs::create_dir_all(out.join(file)).unwrap();
        }
        let status = tisph()
            .args(["run", "cavity_re100", "--quiet", "--standalone"])
            .args(["--set", "resolution.dx=0.05", "--set", "time.end=0.2"])
            .args([
                "--set",
                "output.vtk_interval=0.03",
                "--set",
                "output.png=false",
            ])
            .arg("--out")
            .arg(&out)
            .status()
            .unwrap();
        let s = summary(&out);
        let _ = std::fs::remove_dir_all(&out);
        (status.code(), s)
    };
    let (code, written) = run("vtk-all", None);
    assert_eq!(code, Some(0));
    let (code, blocked) = run("vtk-blocked", Some("particles_00002.vtu"));
    assert_eq!(code, Some(1));
    assert_eq!(blocked["final_state_hash"], written["final_state_hash"]);
    assert_eq!(blocked["steps"], written["steps"]);
    let notes = strings(&blocked["notes"]);
    assert!(
        notes.len() == 1 && notes[0].starts_with("VTK frames failed 5 times, first: writing"),
        "{notes:?}"
    );
    let outputs = strings(&blocked["outputs"]);
    assert!(outputs.contains(&"particles_00001.vtu"), "{outputs:?}");
    assert!(
        !outputs
            .iter()
            .any(|f| f.starts_with("particles_0000") && f > &"particles_00001.vtu"),
        "{outputs:?}"
    );
    assert!(outputs.contains(&"centerlines.csv"), "{outputs:?}");
    assert!(strings(&written["outputs"]).len() > outputs.len());
}

/// The strings of a JSON array.
fn strings(array: &serde_json::Value) -> Vec<&str> {
    array
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect()
}

/// `tisph run cavity_re100 --standalone` into `out` with the `set` overrides and no field PNGs.
fn standalone_cavity(out: &std::path::Path, set: &[&str]) {
    let mut command = tisph();
    command.args(["run", "cavity_re100", "--quiet", "--standalone"]);
    for value in set.iter().chain(&["output.png=false"]) {
        command.args(["--set", value]);
    }
    assert!(command.arg("--out").arg(out).status().unwrap().success());
}

/// A standalone run of `scene` with `sets` into `out` that must succeed; its summary.
fn standalone_ok(scene: &str, sets: &[&str], out: &std::path::Path) -> serde_json::Value {
    let mut command = tisph();
    command.args(["run", scene, "--quiet", "--standalone"]);
    for set in sets {
        command.args(["--set", set]);
    }
    let o = command.arg("--out").arg(out).output().unwrap();
    let s = summary(out);
    assert!(o.status.success(), "{scene}: {}", s["status"]);
    s
}

#[test]
fn each_node_s_help_is_its_own() {
    // `tisph node KIND --help` used to print the launcher's help for `node`.
    for (kind, first) in [
        ("fluid", "as the fluid node"),
        ("body", "step requests with the body states"),
        ("recorder", "into DIR/run.mcap"),
        ("router", "a zenoh router"),
    ] {
        let o = tisph().args(["node", kind, "--help"]).output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{kind}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(
            text.lines().next().unwrap_or("").contains(first),
            "{kind}: {text}"
        );
    }
}

#[test]
fn a_step_cut_short_by_an_output_time_is_as_stable_as_a_whole_one() {
    // Snapshots 10⁻³ apart in a run whose steps are about 0.2: the second is
    // reached by a step of 10⁻³, which with the scene's fixed α corrected
    // the density 200 times as hard as a whole step and blew up (fluid at
    // 4.3 U) until the cut step kept a whole step's rate.
    let out = temp_dir("short-step");
    let sets = ["time.end=0.6", "output.snapshot_times=[0.5, 0.501]"];
    let s = standalone_ok("moving_cylinder_re1000", &sets, &out);
    assert_eq!(s["status"], "ok");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_fixed_density_term_at_a_viscous_step_is_as_stable_as_at_an_advective_one() {
    // At Re 0.3 the viscous limit sets a step of 0.005, a fifth of the
    // shortest advective step C h/(10 U) = 0.026: with α per that step the
    // density term threw the fluid to 16 U at step 1, until a fixed α took
    // its rate from the advective step.
    let out = temp_dir("viscous-step");
    let sets = ["fluid.reynolds=0.3", "resolution.dx=0.2", "time.end=0.05"];
    let s = standalone_ok("cylinder_oscillating", &sets, &out);
    assert_eq!(s["status"], "ok");
    assert_eq!(s["density_rate_floored_steps"], s["steps"], "{s}");
    // Without the term there is no rate to floor.
    let off = [&sets[..], &["pressure.density_relaxation=0"]].concat();
    let s = standalone_ok("cylinder_oscillating", &off, &out);
    assert_eq!(s["density_rate_floored_steps"], 0, "{s}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn snapshots_at_the_start_or_listed_twice_are_drawn_once_without_a_step_of_zero_length() {
    // Both used to ask for a step of length 0 (a non-finite pressure).
    let out = temp_dir("snapshots");
    let sets = [
        "resolution.dx=0.05",
        "time.end=0.2",
        "output.snapshot_times=[0.0, 0.1, 0.1]",
    ];
    standalone_ok("cavity_re100", &sets, &out);
    for stem in ["t0000.000", "t0000.100"] {
        assert!(out.join(format!("{stem}_speed.png")).exists(), "{stem}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_run_into_an_earlier_runs_directory_names_the_files_it_did_not_write() {
    let out = temp_dir("stale");
    standalone_cavity(
        &out,
        &[
            "resolution.dx=0.05",
            "time.end=0.2",
            "output.vtk_interval=0.1",
        ],
    );
    let first = summary(&out);
    let frames: Vec<String> = first["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|o| o.as_str().filter(|o| o.ends_with(".vtu")).map(String::from))
        .collect();
    assert!(!frames.is_empty(), "{first}");
    assert!(
        !first["notes"].to_string().contains("earlier run"),
        "{}",
        first["notes"]
    );
    // The same directory, no VTK frames: the old ones stay, and are named.
    standalone_cavity(&out, &["resolution.dx=0.05", "time.end=0.2"]);
    let notes = summary(&out)["notes"].to_string();
    assert!(notes.contains("files of an earlier run"), "{notes}");
    for frame in &frames {
        assert!(notes.contains(frame.as_str()), "{frame}: {notes}");
        assert!(out.join(frame).exists());
    }
    assert!(
        !notes.contains("run.mcap") && !notes.contains("summary.json"),
        "{notes}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn recover_rewrites_a_truncated_log_and_says_where_the_damage_began() {
    let out = temp_dir("recover");
    standalone_cavity(&out, &["resolution.dx=0.05", "time.end=1"]);
    let log = std::fs::read(out.join("run.mcap")).unwrap();
    // A recorder killed mid-run: the file cut at 60 %, no summary or footer.
    let cut = out.join("cut.mcap");
    std::fs::write(&cut, &log[..log.len() * 6 / 10]).unwrap();
    let o = tisph().arg("recover").arg(&cut).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("damage from byte"), "{text}");
    let fixed = std::fs::read(out.join("cut.recovered.mcap")).unwrap();
    let kept = mcap::MessageStream::new(&fixed).unwrap().count();
    let all = mcap::MessageStream::new(&log).unwrap().count();
    assert!(kept > 0 && kept < all, "kept {kept} of {all}");
    assert!(text.contains(&format!("kept {kept} messages")), "{text}");
    // Cut inside its first chunk: nothing to keep, an error (exit 2) and no
    // empty "recovered" file.
    std::fs::remove_file(out.join("cut.recovered.mcap")).unwrap();
    std::fs::write(&cut, &log[..200]).unwrap();
    let o = tisph().arg("recover").arg(&cut).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no message is readable"), "{err}");
    assert!(!out.join("cut.recovered.mcap").exists());
    // Not an MCAP file at all, or no file: an error that says so, exit 2.
    std::fs::write(&cut, b"not a log").unwrap();
    let o = tisph().arg("recover").arg(&cut).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not an MCAP file"));
    for command in ["recover", "render"] {
        let o = tisph()
            .arg(command)
            .arg(out.join("missing.mcap"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{command}: {err}");
        assert!(err.contains("missing.mcap"), "{command}: {err}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// Frames of a `tisph render` output directory: the PNG files of `field` and the GIF's frames (with their delay).
fn rendered(dir: &std::path::Path, field: &str) -> (usize, usize, Vec<u16>) {
    let pngs = std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            let name = e.as_ref().unwrap().file_name().into_string().unwrap();
            name.starts_with(&format!("{field}_")) && name.ends_with(".png")
        })
        .count();
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::Indexed);
    let file = std::fs::File::open(dir.join(format!("{field}.gif"))).unwrap();
    let mut decoder = options.read_info(file).unwrap();
    let mut delays = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        delays.push(frame.delay);
    }
    (pngs, delays.len(), delays)
}

/// Particle frames in a complete log.
fn frames_in(log: &[u8]) -> usize {
    mcap::MessageStream::new(log)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.schema.as_ref().unwrap().name == "foxglove.PointCloud")
        .count()
}

#[test]
fn render_draws_every_frame_of_a_log_and_what_a_cut_log_still_holds() {
    let out = temp_dir("render");
    standalone_cavity(&out, &["time.end=0.5", "output.frames=10"]);
    let log = std::fs::read(out.join("run.mcap")).unwrap();
    // 10 frames spread over the run and one at its end.
    let frames = frames_in(&log);
    assert_eq!(frames, 11);

    // Default output: render/ beside the log.
    let o = tisph()
        .args(["render", "--field", "vorticity"])
        .arg(out.join("run.mcap"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("11 frames from t = 0"), "{text}");
    let (pngs, gif_frames, delays) = rendered(&out.join("render"), "vorticity");
    assert_eq!((pngs, gif_frames), (frames, frames));
    assert!(
        delays.iter().all(|&d| d == 10),
        "{delays:?} (hundredths of a second)"
    );

    // A recorder killed mid-run: the log cut at 75 % (its first chunk is about
    // half the file). The frames of the chunks before the cut, those that
    // `tisph recover` keeps, are drawn, and the damage is named.
    let cut = out.join("cut.mcap");
    std::fs::write(&cut, &log[..log.len() * 3 / 4]).unwrap();
    let o = tisph().arg("recover").arg(&cut).output().unwrap();
    assert!(o.status.success());
    let readable = frames_in(&std::fs::read(out.join("cut.recovered.mcap")).unwrap());
    assert!(
        readable > 0 && readable < frames,
        "{readable} of {frames} frames before the cut"
    );
    let cut_out = out.join("cut-render");
    let o = tisph()
        .args(["render", "--field", "pressure"])
        .arg(&cut)
        .arg("--out")
        .arg(&cut_out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&format!("rendered the {readable} frames before the damage")),
        "{err}"
    );
    assert!(
        err.contains("stops being readable at byte") && err.contains("tisph recover"),
        "{err}"
    );
    assert_eq!(rendered(&cut_out, "pressure").0, readable);
    assert_eq!(rendered(&cut_out, "pressure").1, readable);

    // An unknown field is a usage error naming the fields.
    let o = tisph()
        .args(["render", "--field", "temperature"])
        .arg(&cut)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("temperature") && err.contains("speed, pressure and vorticity"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Runs fish_single coarsely (`dx`) in one process to `end` into `out`;
/// returns its summary.
fn fish_run(out: &std::path::Path, dx: f64, end: f64) -> serde_json::Value {
    let status = tisph()
        .args(["run", "fish_single", "--quiet", "--standalone", "--set"])
        .arg(format!("resolution.dx={dx}"))
        .arg("--set")
        .arg(format!("time.end={end}"))
        .args(["--set", "output.png=false", "--set", "output.frames=3"])
        .arg("--out")
        .arg(out)
        .status()
        .unwrap();
    assert!(status.success());
    summary(out)
}

fn summary(out: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn replay_fluid_re_simulates_the_recorded_run_bit_for_bit() {
    let dir = temp_dir("replay-fluid");
    let original = fish_run(&dir.join("original"), 0.05, 0.1);
    let log = dir.join("original/run.mcap");
    let o = tisph()
        .args(["replay", "--fluid", "--quiet", "--out"])
        .arg(dir.join("replay"))
        .arg(&log)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let replayed = summary(&dir.join("replay"));
    assert_eq!(replayed["coupling"]["mode"], "replay");
    assert_eq!(replayed["steps"], original["steps"]);
    assert_eq!(replayed["final_state_hash"], original["final_state_hash"]);
    assert!(err.contains("bit-identical to the recording's"), "{err}");

    // A scene setting changed: the replay stops at the first differing request.
    let o = tisph()
        .args([
            "replay",
            "--fluid",
            "--quiet",
            "--set",
            "solver.cfl=0.2",
            "--out",
        ])
        .arg(dir.join("changed"))
        .arg(&log)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let status = summary(&dir.join("changed"))["status"].to_string();
    assert!(
        status.contains("diverged from the recording at step 1"),
        "{status}"
    );

    // Another scene than the log's: refused before anything runs.
    let o = tisph()
        .args(["replay", "--fluid", "--config", "cavity_re100"])
        .arg(&log)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("records scene \"fish_single\""), "{err}");

    // Options of the other kind of replay are usage errors, not ignored.
    for args in [
        &["--fluid", "--speed", "0"][..],
        &["--fluid", "--wait-for", "recorder"],
        &["--out", "elsewhere"],
    ] {
        let o = tisph().arg("replay").args(args).arg(&log).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(args[args.len() - 2]), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn replay_of_a_truncated_log_says_where_it_stopped() {
    let dir = temp_dir("replay-cut");
    // Long enough for the log to have a few chunks, the last of them cut
    // (dx = 0.04: the fish's isph-fem settings blow up at 0.05 by t = 2.2).
    let original = fish_run(&dir.join("original"), 0.04, 1.5);
    let log = std::fs::read(dir.join("original/run.mcap")).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &log[..log.len() * 6 / 10]).unwrap();
    let o = tisph()
        .args(["replay", "--fluid", "--quiet", "--out"])
        .arg(dir.join("replay"))
        .arg(&cut)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("is truncated"), "{err}");
    let replayed = summary(&dir.join("replay"));
    let status = replayed["status"].to_string();
    // The cut falls after the last whole step, or between a step's request
    // and its body states (where depends on the log's bytes).
    assert!(
        status.contains("which the log does not hold") || status.contains("but no state of body"),
        "{status}"
    );
    assert!(status.contains("the log is cut at byte"), "{status}");
    assert!(replayed["steps"].as_u64().unwrap() < original["steps"].as_u64().unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn replay_refuses_a_log_of_another_protocol_version() {
    let dir = temp_dir("replay-version");
    fish_run(&dir.join("original"), 0.05, 0.05);
    let bytes = std::fs::read(dir.join("original/run.mcap")).unwrap();
    // The same messages under metadata that says protocol version 99.
    let other = dir.join("v99.mcap");
    let mut writer = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&other).unwrap(),
    ))
    .unwrap();
    let metadata = mcap::records::Metadata {
        name: "tisph".into(),
        metadata: [("run_id", "r"), ("protocol_version", "99")]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
    };
    writer.write_metadata(&metadata).unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        writer.write(&m.unwrap()).unwrap();
    }
    writer.finish().unwrap();
    drop(writer);
    for args in [&["replay", "--fluid"][..], &["replay", "--speed", "0"][..]] {
        let o = tisph().args(args).arg(&other).output().unwrap();
        assert_eq!(o.status.code(), Some(2));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("protocol version 99"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
