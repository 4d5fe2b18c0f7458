//! The co-simulation across processes on loopback: the bus run equals the
//! standalone run bit for bit, a dead body node stops the run with a readable
//! log, a malformed body message is rejected and counted, and a Python
//! controller can stand in for the body node.

mod common;

use common::{
    python_with, read_log, spawn_piped, stderr_of, summary, temp_dir, tisph, wait_for_steps,
    wait_within,
};
use protocol::zenoh::Wait;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// A bus file on a free loopback port; returns its path and the endpoint.
fn bus_file(dir: &Path) -> (PathBuf, String) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let path = dir.join("bus.toml");
    std::fs::write(
        &path,
        format!("[bus]\nlisten = [\"{endpoint}\"]\nconnect = [\"{endpoint}\"]\npeer_timeout = 5.0\nstartup_timeout = 20.0\n"),
    )
    .unwrap();
    (path, endpoint)
}

/// A CBOR message with its run id cleared, re-encoded: what two runs of
/// different ids must agree on.
fn without_run_id<M: protocol::wire::Message>(payload: &[u8]) -> Vec<u8> {
    let mut m: M = protocol::wire::decode(payload).unwrap();
    m.header_mut().run_id.clear();
    protocol::wire::encode(&m)
}

/// `tisph node <kind> <args>` with piped stdout and stderr.
fn node<S: AsRef<std::ffi::OsStr>>(kind: &str, args: &[S]) -> Child {
    let mut c = tisph();
    c.args(["node", kind]).args(args);
    spawn_piped(c)
}

/// The recorder, the body node and the fluid node (`--progress`) of fish_single
/// in run `run` on `bus`, writing to `out`, each with the `--set`s of `sets`; the
/// body node waits for the recorder and `body_waits_for`, the fluid node for both.
fn fish_nodes(
    run: &str,
    out: &str,
    bus: &str,
    body_waits_for: &[&str],
    sets: &[&str],
) -> (Child, Child, Child) {
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fish_single.toml");
    scene_nodes(scene, run, out, bus, body_waits_for, sets)
}

/// [`fish_nodes`] of the scene file `scene`.
fn scene_nodes(
    scene: &str,
    run: &str,
    out: &str,
    bus: &str,
    body_waits_for: &[&str],
    sets: &[&str],
) -> (Child, Child, Child) {
    let [recorder, body, fluid] =
        common::node_args(scene, run, out, [bus; 3], body_waits_for, sets);
    (
        node("recorder", &recorder),
        node("body", &body),
        node("fluid", &fluid),
    )
}

/// fish_single on wcsph with its A = 2 at dx = 0.05, for the runs that must
/// last (its isph-fem settings blow up at that spacing, t = 2.2).
const WCSPH_FISH: [&str; 6] = [
    "--set",
    "solver.scheme=wcsph",
    "--set",
    "solver.shifting_coefficient=2",
    "--set",
    "resolution.dx=0.05",
];

/// fish_single on wcsph: its small steps give the bus many exchanges in a
/// short run (isph-fem takes 5 steps to t = 0.05).
const FISH: [&str; 8] = [
    "--set",
    "solver.scheme=wcsph",
    "--set",
    "resolution.dx=0.05",
    "--set",
    "time.end=0.05",
    "--set",
    "output.png=false",
];

/// Runs `scene` with `args` over the bus on 2 threads and standalone on 1,
/// checks that both give the same state hash and the same body states in
/// their logs and that the bus run's log replayed into a fresh fluid node
/// (`tisph replay --fluid`) gives that hash again, and returns the run
/// directories' parent and the states.
fn bus_equals_standalone(
    name: &str,
    scene: &str,
    args: &[&str],
) -> (PathBuf, Vec<Vec<protocol::wire::BodyStateMsg>>) {
    let dir = temp_dir(name);
    let run = |out: &Path, standalone: bool| {
        let mut c = tisph();
        c.args(["run", scene, "--quiet"])
            .args(args)
            .arg("--out")
            .arg(out);
        // Different thread counts too: each particle sums its neighbours in
        // cell order, so the hash does not depend on them.
        if standalone {
            c.arg("--standalone").env("RAYON_NUM_THREADS", "1");
        } else {
            c.env("RAYON_NUM_THREADS", "2");
        }
        let o = c.output().unwrap();
        assert!(
            o.status.success(),
            "standalone={standalone}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        summary(out)
    };
    let (bus, alone) = (dir.join("bus"), dir.join("standalone"));
    let (b, s) = (run(&bus, false), run(&alone, true));
    assert_eq!(b["status"], "ok");
    assert!(b["steps"].as_u64().unwrap() > 5, "{}", b["steps"]);
    assert_eq!(
        (b["threads"].as_u64(), s["threads"].as_u64()),
        (Some(2), Some(1))
    );
    assert_eq!(b["final_state_hash"], s["final_state_hash"]);
    assert_eq!(b["coupling"]["mode"], "bus");
    assert_eq!(s["coupling"]["mode"], "standalone");
    assert_eq!(b["coupling"]["rejected"]["malformed"], 0);
    // Step 0 and one exchange per step.
    assert_eq!(
        b["coupling"]["exchanges"].as_u64().unwrap(),
        b["steps"].as_u64().unwrap() + 1
    );
    // Both logs hold the same coupling messages: the step requests and body
    // states of every step, bit for bit.
    let coupling = |log: Vec<(String, Vec<u8>)>| -> Vec<Vec<u8>> {
        log.into_iter()
            .filter(|(topic, _)| topic.contains("/step/"))
            .map(|(_, data)| data)
            .collect()
    };
    let (from_bus, from_alone) = (
        coupling(read_log(&bus.join("run.mcap"))),
        coupling(read_log(&alone.join("run.mcap"))),
    );
    assert_eq!(
        from_bus.len(),
        2 * (b["steps"].as_u64().unwrap() as usize + 1)
    );
    // The run ids differ, so compare the decoded states rather than the bytes.
    let states = |payloads: &[Vec<u8>]| -> Vec<Vec<protocol::wire::BodyStateMsg>> {
        payloads
            .iter()
            .filter_map(|p| protocol::wire::decode::<protocol::wire::BodyStates>(p).ok())
            .map(|s| s.bodies)
            .collect()
    };
    let (states_bus, states_alone) = (states(&from_bus), states(&from_alone));
    assert_eq!(states_bus, states_alone);

    // The bus run's fluid again, from its log alone: the same end state.
    let o = tisph()
        .args(["replay", "--fluid", "--quiet", "--out"])
        .arg(dir.join("replay"))
        .arg(bus.join("run.mcap"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        summary(&dir.join("replay"))["final_state_hash"],
        b["final_state_hash"]
    );
    (dir, states_bus)
}

#[test]
fn three_processes_on_two_threads_equal_the_standalone_run_on_one_bit_for_bit() {
    let (dir, _) = bus_equals_standalone("identical", "fish_single", &FISH);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn free_swimmer_over_the_bus_equals_the_standalone_run_bit_for_bit() {
    // The body node and the standalone link both move the eel with the forces
    // of the step requests, through the same library call.
    let args = [
        "--set",
        "resolution.dx=0.05",
        "--set",
        "time.end=0.3",
        "--set",
        "output.png=false",
        "--set",
        "domain.size=[5.0, 2.0]",
        "--set",
        "bodies.0.position=[3.5, 1.0]",
    ];
    let (dir, states) = bus_equals_standalone("free-swim", "fish_free_swim", &args);
    let rigid: Vec<_> = states
        .iter()
        .map(|s| s[0].rigid.expect("a free swimmer"))
        .collect();
    assert_eq!(rigid[0].velocity, [0.0, 0.0]);
    // The forces moved it (which way during the ramp is the fluid's business).
    let last = rigid.last().unwrap();
    assert!(last.velocity[0] != 0.0, "{last:?}");
    let motion =
        |run: &str| std::fs::read_to_string(dir.join(run).join("body_motion.csv")).unwrap();
    assert_eq!(motion("bus"), motion("standalone"));
    assert_eq!(motion("bus").lines().count(), states.len() + 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_replayed_log_reaches_a_recorder_as_a_live_run_under_a_new_run_id() {
    let dir = temp_dir("republish");
    let original = dir.join("original");
    let o = tisph()
        .args(["run", "fish_single", "--quiet", "--standalone"])
        .args(FISH)
        .args(["--set", "output.frames=2", "--out"])
        .arg(&original)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (bus, _) = bus_file(&dir);
    let bus = bus.to_str().unwrap();
    let again = dir.join("again");
    let mut recorder = node(
        "recorder",
        &[
            "--run-id",
            "again",
            "--out",
            again.to_str().unwrap(),
            "--bus-config",
            bus,
        ],
    );
    let o = tisph()
        .args([
            "replay",
            "--speed",
            "0",
            "--run-id",
            "again",
            "--wait-for",
            "recorder",
        ])
        .args(["--bus-config", bus])
        .arg(original.join("run.mcap"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let status = wait_within(&mut recorder, Duration::from_secs(30), "the recorder");
    assert!(status.success(), "{}", stderr_of(&mut recorder));
    let (a, b) = (
        read_log(&original.join("run.mcap")),
        read_log(&again.join("run.mcap")),
    );
    let renamed: Vec<String> = a
        .iter()
        .map(|(t, _)| t.replacen(t.split('/').nth(1).unwrap(), "again", 1))
        .collect();
    // The recorder adds its own liveliness; everything else arrives, in order.
    let received: Vec<&(String, Vec<u8>)> =
        b.iter().filter(|(t, _)| !t.contains("/alive/")).collect();
    assert_eq!(
        received.iter().map(|(t, _)| t.clone()).collect::<Vec<_>>(),
        renamed
    );
    for ((topic, x), (_, y)) in a.iter().zip(received) {
        if topic.ends_with("/frame") {
            assert_eq!(x, y, "frames carry no run id: the same bytes");
        } else if topic.contains("/step/request") {
            assert_eq!(
                without_run_id::<protocol::wire::StepRequest>(x),
                without_run_id::<protocol::wire::StepRequest>(y)
            );
        } else if topic.contains("/step/bodies/") {
            assert_eq!(
                without_run_id::<protocol::wire::BodyStates>(x),
                without_run_id::<protocol::wire::BodyStates>(y)
            );
        } else if topic.ends_with("/run_info") {
            assert_eq!(
                without_run_id::<protocol::wire::RunInfo>(x),
                without_run_id::<protocol::wire::RunInfo>(y)
            );
        } else {
            let json = |p: &[u8]| {
                let mut v: serde_json::Value = serde_json::from_slice(p).unwrap();
                v["header"]["run_id"] = serde_json::Value::Null;
                v
            };
            assert_eq!(json(x), json(y), "{topic}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_recorder_leaves_a_log_that_recover_makes_readable_to_python() {
    let Some(python) = python_with("mcap") else {
        return;
    };
    let dir = temp_dir("kill-recorder");
    let (bus, _) = bus_file(&dir);
    let bus = bus.to_str().unwrap();
    let out = dir.to_str().unwrap();
    // The run must outlive the recorder.
    let sets = [
        &WCSPH_FISH[..],
        &["--set", "time.end=30", "--set", "output.png=false"],
    ]
    .concat();
    let (mut recorder, mut body, mut fluid) = fish_nodes("killrec", out, bus, &[], &sets);
    let reader = wait_for_steps(fluid.stdout.take().unwrap(), 20);
    // Past the recorder's 1 s flush interval, so whole chunks are on disk.
    std::thread::sleep(Duration::from_millis(2500));
    recorder.kill().unwrap();
    let status = wait_within(&mut fluid, Duration::from_secs(30), "the fluid node");
    assert_eq!(status.code(), Some(1), "{}", stderr_of(&mut fluid));
    reader.join().unwrap();
    let _ = wait_within(&mut body, Duration::from_secs(30), "the body node");
    let _ = recorder.wait();
    let log = dir.join("run.mcap");
    let o = tisph().arg("recover").arg(&log).output().unwrap();
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(report.contains("damage from byte"), "{report}");
    let kept: usize = report
        .split("kept ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{report}"));
    assert!(kept > 40, "{report}");
    // The Python reader with its defaults (summary and index) reads every kept message.
    let script = "import sys\nfrom mcap.reader import make_reader\n\
        print(sum(1 for _ in make_reader(open(sys.argv[1], 'rb')).iter_messages()))";
    let py = Command::new(&python)
        .args(["-c", script])
        .arg(dir.join("run.recovered.mcap"))
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&py.stdout).trim(), kept.to_string());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn killing_the_body_node_stops_the_run_and_keeps_the_log() {
    let dir = temp_dir("kill");
    let (bus, _) = bus_file(&dir);
    let bus = bus.to_str().unwrap();
    let out = dir.to_str().unwrap();
    let long = [&WCSPH_FISH[..], &["--set", "output.png=false"]].concat();
    let (mut recorder, mut body, mut fluid) = fish_nodes("kill", out, bus, &[], &long);
    let reader = wait_for_steps(fluid.stdout.take().unwrap(), 20);
    body.kill().unwrap();
    let killed = Instant::now();
    let status = wait_within(&mut fluid, Duration::from_secs(30), "the fluid node");
    let noticed = killed.elapsed();
    assert_eq!(status.code(), Some(1));
    assert!(
        noticed < Duration::from_secs(10),
        "noticed after {noticed:?}"
    );
    let err = stderr_of(&mut fluid);
    assert!(err.contains("node bodies died"), "{err}");
    reader.join().unwrap();
    let s = summary(&dir);
    assert!(
        s["status"].as_str().unwrap().contains("bodies"),
        "{}",
        s["status"]
    );
    let status = wait_within(&mut recorder, Duration::from_secs(30), "the recorder");
    assert_eq!(
        status.code(),
        Some(1),
        "the run failed, so does the recorder"
    );
    let log = read_log(&dir.join("run.mcap"));
    let last = log
        .iter()
        .rev()
        .find(|(topic, _)| topic.ends_with("/diagnostics"))
        .expect("diagnostics in the log");
    let last: serde_json::Value = serde_json::from_slice(&last.1).unwrap();
    assert!(
        last["status"].as_str().unwrap().contains("died"),
        "{}",
        last["status"]
    );
    assert!(
        log.iter()
            .filter(|(t, _)| t.contains("/step/bodies/"))
            .count()
            >= 20,
        "the states before the kill are in the log"
    );
    let _ = body.wait();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_malformed_body_message_is_rejected_and_counted() {
    let dir = temp_dir("malformed");
    let (bus_path, endpoint) = bus_file(&dir);
    let bus = bus_path.to_str().unwrap();
    let out = dir.to_str().unwrap();
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fish_single.toml");
    // Long enough (49 steps, about 0.5 s alone) for the test's session to
    // connect and publish after step 5 while the run still listens: at t =
    // 0.3 (13 steps) the run ended first about once in 40 runs.
    let run = ["--set", "resolution.dx=0.05", "--set", "time.end=1.0"];
    let mut body = node(
        "body",
        &[&[scene, "--run-id", "bad", "--bus-config", bus][..], &run].concat(),
    );
    let mut fluid = node(
        "fluid",
        &[
            &[
                scene,
                "--run-id",
                "bad",
                "--bus-config",
                bus,
                "--out",
                out,
                "--progress",
                "--wait-for",
                "bodies",
            ][..],
            &run,
        ]
        .concat(),
    );
    let reader = wait_for_steps(fluid.stdout.take().unwrap(), 5);
    let session = test_session(&endpoint);
    // Two on the body node's key: not a body-states message; one from a node
    // that is not a body node of the run (the fluid node waits for `bodies`).
    let publisher = session
        .declare_publisher("tisph/bad/step/bodies/bodies")
        .wait()
        .unwrap();
    for payload in [
        &b"not cbor at all"[..],
        &[0xa1, 0x64, b'k', b'i', b'n', b'd'],
    ] {
        publisher.put(payload.to_vec()).wait().unwrap();
    }
    session
        .put(
            "tisph/bad/step/bodies/intruder",
            b"not cbor either".to_vec(),
        )
        .wait()
        .unwrap();
    let status = wait_within(&mut fluid, Duration::from_secs(120), "the fluid node");
    let err = stderr_of(&mut fluid);
    assert!(status.success(), "{status}: {err}");
    assert!(
        err.contains("rejected a payload on tisph/bad/step/bodies/bodies"),
        "{err}"
    );
    assert!(
        err.contains("refused a payload on tisph/bad/step/bodies/intruder: node intruder is not a body node of this run"),
        "{err}"
    );
    reader.join().unwrap();
    let s = summary(&dir);
    assert_eq!(s["status"], "ok");
    let rejected = &s["coupling"]["rejected"];
    assert_eq!(
        (rejected["malformed"].as_u64(), rejected["foreign"].as_u64()),
        (Some(2), Some(1)),
        "{}",
        s["coupling"]
    );
    assert!(wait_within(&mut body, Duration::from_secs(30), "the body node").success());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The body node's closing count of the requests it answered and refused.
fn request_counts(body_stderr: &str) -> &str {
    body_stderr
        .lines()
        .rev()
        .find(|l| l.contains(" requests answered, "))
        .unwrap_or_else(|| panic!("no request counts in {body_stderr}"))
}

#[test]
fn forged_step_requests_and_body_states_are_refused_and_the_run_keeps_its_hash() {
    use protocol::wire::{BodyStates, StepRequest, decode, encode};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Arc, Mutex};
    let dir = temp_dir("forged");
    let (bus_path, endpoint) = bus_file(&dir);
    let bus = bus_path.to_str().unwrap();
    // As the README's refusal counts were measured.
    let sets = [
        &WCSPH_FISH[..],
        &["--set", "time.end=1.0", "--set", "output.png=false"],
    ]
    .concat();
    let alone = dir.join("standalone");
    let o = tisph()
        .args(["run", "fish_single", "--quiet", "--standalone"])
        .args(&sets)
        .arg("--out")
        .arg(&alone)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("bus");
    let (mut recorder, mut body, mut fluid) =
        fish_nodes("forge", out.to_str().unwrap(), bus, &[], &sets);

    // A peer of the bus that reads the real requests and states and, as fast
    // as it can, sends requests for the step just answered, the next one and
    // the one after (each at a wrong time), and the last real states again
    // for each new step, at its step and time, from a node of its own.
    let session = test_session(&endpoint);
    type Seen = Option<(StepRequest, Option<BodyStates>)>;
    let seen: Arc<Mutex<Seen>> = Arc::default();
    let on_request = seen.clone();
    let _requests = session
        .declare_subscriber("tisph/forge/step/request")
        .allowed_origin(protocol::zenoh::sample::Locality::Remote)
        .callback(move |sample| {
            if let Ok(r) = decode::<StepRequest>(&sample.payload().to_bytes()) {
                let mut seen = on_request.lock().unwrap();
                let states = seen.take().and_then(|(_, s)| s);
                *seen = Some((r, states));
            }
        })
        .wait()
        .unwrap();
    let on_states = seen.clone();
    let _states = session
        .declare_subscriber("tisph/forge/step/bodies/bodies")
        .allowed_origin(protocol::zenoh::sample::Locality::Remote)
        .callback(move |sample| {
            if let Ok(s) = decode::<BodyStates>(&sample.payload().to_bytes())
                && let Some((_, states)) = on_states.lock().unwrap().as_mut()
            {
                *states = Some(s);
            }
        })
        .wait()
        .unwrap();
    let done = Arc::new(AtomicBool::new(false));
    let forger = {
        let (done, seen) = (done.clone(), seen.clone());
        let requests = session
            .declare_publisher("tisph/forge/step/request")
            .wait()
            .unwrap();
        let intruder = session
            .declare_publisher("tisph/forge/step/bodies/intruder")
            .wait()
            .unwrap();
        std::thread::spawn(move || {
            let (mut requests_sent, mut states_sent, mut last_step) = (0u64, 0u64, None);
            let started = Instant::now();
            while !done.load(Ordering::SeqCst)
                && requests_sent < 30_000
                && started.elapsed() < Duration::from_secs(60)
            {
                let latest = seen.lock().unwrap().clone();
                if let Some((real, states)) = latest {
                    for ahead in 0..3 {
                        let mut forged = real.clone();
                        forged.header.step = real.header.step + ahead;
                        forged.header.time = real.next_time + 1e-3 * (ahead + 1) as f64;
                        forged.next_time = forged.header.time + real.dt;
                        forged.dt = forged.next_time - forged.header.time;
                        forged.forces.clear();
                        requests.put(encode(&forged)).wait().unwrap();
                        requests_sent += 1;
                    }
                    if let Some(mut states) = states
                        && last_step != Some(real.header.step)
                    {
                        states.header.step = real.header.step;
                        states.header.time = real.next_time;
                        intruder.put(encode(&states)).wait().unwrap();
                        states_sent += 1;
                        last_step = Some(real.header.step);
                    }
                }
                std::thread::sleep(Duration::from_micros(500));
            }
            (requests_sent, states_sent, started.elapsed())
        })
    };
    let reader = wait_for_steps(fluid.stdout.take().unwrap(), 1);
    let status = wait_within(&mut fluid, Duration::from_secs(180), "the fluid node");
    done.store(true, Ordering::SeqCst);
    let (requests_sent, states_sent, seconds) = forger.join().unwrap();
    let fluid_said = stderr_of(&mut fluid);
    assert!(status.success(), "{fluid_said}");
    reader.join().unwrap();
    assert!(wait_within(&mut body, Duration::from_secs(30), "the body node").success());
    assert!(wait_within(&mut recorder, Duration::from_secs(30), "the recorder").success());
    let body_said = stderr_of(&mut body);
    let counts = request_counts(&body_said);
    let (b, a) = (summary(&out), summary(&alone));
    println!(
        "forged {requests_sent} requests and {states_sent} body states in {:.1} s; body node: {counts}; \
         fluid node refused body states: {}",
        seconds.as_secs_f64(),
        b["coupling"]["rejected"]
    );
    assert_eq!(b["status"], "ok");
    assert_eq!(b["final_state_hash"], a["final_state_hash"]);
    let steps = b["steps"].as_u64().unwrap();
    assert_eq!(b["coupling"]["exchanges"].as_u64(), Some(steps + 1));
    assert!(requests_sent > 1000, "{requests_sent}");
    // Every request answered was the fluid node's, one a step.
    assert!(
        counts.contains(&format!(": {} requests answered,", steps + 1)),
        "{counts}"
    );
    for reason in ["conflicting", "ahead of the run", "at another time"] {
        let n: u64 = counts
            .split("; refused: ")
            .nth(1)
            .and_then(|r| r.split(", ").find(|c| c.contains(reason)))
            .and_then(|c| c.split(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{reason} in {counts}"));
        assert!(n > 0, "{reason}: {counts}");
    }
    assert!(b["coupling"]["rejected"]["foreign"].as_u64().unwrap() > 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `examples/gait_controller.py` of run `run` at `endpoint` with `args`
/// (a 60 s timeout), its output piped.
fn gait_controller(python: &str, run: &str, endpoint: &str, args: &[&str]) -> Child {
    let mut c = Command::new(python);
    c.arg(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/gait_controller.py"
    ))
    .args(["--run-id", run, "--connect", endpoint, "--timeout", "60"])
    .args(args);
    spawn_piped(c)
}

/// Waits for a controller that should stop by itself saying `stopped`, then
/// for the fluid node (and its progress `reader`), the body node and the
/// recorder, each to succeed; returns what the controller printed and the
/// body node's stderr.
fn finish_controlled_run(
    controller: Child,
    (recorder, body, fluid): (&mut Child, &mut Child, &mut Child),
    reader: std::thread::JoinHandle<()>,
    stopped: &str,
) -> (String, String) {
    let controller = controller.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&controller.stdout).to_string();
    assert!(
        controller.status.success(),
        "controller: {said}\n{}",
        String::from_utf8_lossy(&controller.stderr)
    );
    assert!(said.contains(stopped), "{said}");
    let status = wait_within(fluid, Duration::from_secs(120), "the fluid node");
    assert!(status.success(), "{}", stderr_of(fluid));
    reader.join().unwrap();
    assert!(wait_within(body, Duration::from_secs(30), "the body node").success());
    assert!(wait_within(recorder, Duration::from_secs(30), "the recorder").success());
    (said, stderr_of(body))
}

/// A zenoh session of the test's own, connected to `endpoint`.
fn test_session(endpoint: &str) -> protocol::zenoh::Session {
    let mut config = protocol::zenoh::Config::default();
    for (key, value) in [
        ("mode", "\"peer\"".to_string()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
        ("listen/endpoints", "[]".to_string()),
        ("scouting/multicast/enabled", "false".to_string()),
    ] {
        config.insert_json5(key, &value).unwrap();
    }
    protocol::zenoh::open(config).wait().unwrap()
}

#[test]
fn a_python_controller_drives_the_fluid_node() {
    let Some(python) = python_with("zenoh, cbor2") else {
        return;
    };
    let dir = temp_dir("python");
    let (bus_path, endpoint) = bus_file(&dir);
    let out = dir.to_str().unwrap();
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/moving_cylinder_re1000.toml"
    );
    let mut fluid = node(
        "fluid",
        &[
            &[
                scene,
                "--run-id",
                "py",
                "--bus-config",
                bus_path.to_str().unwrap(),
                "--out",
                out,
                "--wait-for",
                "controller",
            ][..],
            &common::CYLINDER,
        ]
        .concat(),
    );
    let controller = Command::new(&python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/examples/heaving_cylinder.py"
        ))
        .args(["--run-id", "py", "--connect", &endpoint])
        .args(common::HEAVING_CYLINDER)
        .output()
        .unwrap();
    let status = wait_within(&mut fluid, Duration::from_secs(120), "the fluid node");
    let err = stderr_of(&mut fluid);
    assert!(
        controller.status.success(),
        "controller: {}\n{}",
        String::from_utf8_lossy(&controller.stdout),
        String::from_utf8_lossy(&controller.stderr)
    );
    assert!(status.success(), "{err}");
    let s = summary(&dir);
    assert_eq!(s["status"], "ok");
    let steps = s["steps"].as_u64().unwrap();
    assert!(steps > 5);
    assert_eq!(s["coupling"]["exchanges"].as_u64().unwrap(), steps + 1);
    let forces = std::fs::read_to_string(dir.join("forces.csv")).unwrap();
    assert_eq!(forces.lines().count() as u64, steps + 1);
    let stdout = String::from_utf8_lossy(&controller.stdout);
    assert!(stdout.contains("the run ended"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_python_controller_changes_the_fishs_amplitude_and_the_log_shows_it() {
    let Some(python) = python_with("zenoh, cbor2") else {
        return;
    };
    let dir = temp_dir("control");
    let (bus_path, endpoint) = bus_file(&dir);
    let bus = bus_path.to_str().unwrap();
    let out = dir.to_str().unwrap();
    // On wcsph: the controller needs 250 force messages before t = 0.45.
    let run = [
        "--set",
        "solver.scheme=wcsph",
        "--set",
        "resolution.dx=0.05",
        "--set",
        "time.end=0.45",
        "--set",
        "output.png=false",
    ];
    // The body node starts once the controller listens, so it sees every force.
    let (mut recorder, mut body, mut fluid) = fish_nodes("ctl", out, bus, &["controller"], &run);
    // A thrust far above what the ramping fish gives: the amplitude goes up,
    // updated every 0.1 s, each command taking effect over 0.05 s; the
    // controller stops by itself after 250 steps (t ≈ 0.35).
    let controller = gait_controller(
        &python,
        "ctl",
        &endpoint,
        &[
            "--target", "1.0", "--period", "0.1", "--start", "0.1", "--ki", "0.2", "--kp", "0",
            "--steps", "250",
        ],
    );
    let reader = wait_for_steps(fluid.stdout.take().unwrap(), 5);
    // Two bad commands: not CBOR, and a body the node does not move; sent
    // once the test's session sees the tokens (declared after the
    // subscriptions) of the body node and the recorder.
    let session = test_session(&endpoint);
    let ctl = protocol::wire::RunId::new("ctl").unwrap();
    let nodes = ["bodies", "recorder"].map(|n| protocol::wire::NodeName::new(n).unwrap());
    protocol::bus::await_nodes(&session, &ctl, &nodes, Duration::from_secs(20)).unwrap();
    let publisher = session
        .declare_publisher("tisph/ctl/control/bodies")
        .wait()
        .unwrap();
    let shark = protocol::wire::BodyCommand {
        header: protocol::wire::Header::new(&ctl, 5, 0.0),
        body: "shark".into(),
        amplitude_scale: 2.0,
        frequency_scale: 1.0,
        transition: 0.1,
    };
    for payload in [b"not cbor".to_vec(), protocol::wire::encode(&shark)] {
        publisher.put(payload).wait().unwrap();
    }
    let (_, body_said) = finish_controlled_run(
        controller,
        (&mut recorder, &mut body, &mut fluid),
        reader,
        "stopped after 250 force messages",
    );

    // Recorded: the controller's three commands and the unknown body's, as JSON.
    let log = read_log(&dir.join("run.mcap"));
    let commands: Vec<serde_json::Value> = log
        .iter()
        .filter(|(topic, _)| topic == "tisph/ctl/control/bodies")
        .map(|(_, data)| serde_json::from_slice(data).unwrap())
        .collect();
    let fish: Vec<&serde_json::Value> = commands.iter().filter(|c| c["body"] == "fish").collect();
    assert_eq!((commands.len(), fish.len()), (4, 3), "{commands:?}");
    let last_scale = fish[2]["amplitude_scale"].as_f64().unwrap();
    assert!(last_scale > 1.1, "the amplitude went up: {fish:?}");
    // Applied, and the bad ones counted by reason.
    assert_eq!(
        body_said.matches("body `fish`: amplitude × ").count(),
        3,
        "{body_said}"
    );
    assert!(
        body_said.contains(
            "3 commands applied; not applied: 1 malformed, 0 of another run, 1 for an unknown body"
        ),
        "{body_said}"
    );

    // The recorded body states move by the commanded amplitude: the tail's
    // displacement from rest over that of the uncontrolled law
    // r(t) (A x / L) sin(2π (x/λ − t/T)) (A = 0.1, L = λ = T = 1, r = sin(π t / 2)
    // for t < 1, head at x = 1.5), fitted over the last 20 states, after the
    // last transition, is the last amplitude scale.
    let states: Vec<protocol::wire::BodyStates> = log
        .iter()
        .filter(|(topic, _)| topic == "tisph/ctl/step/bodies/bodies")
        .map(|(_, data)| protocol::wire::decode(data).unwrap())
        .collect();
    let rest = &states[0].bodies[0].positions;
    let tail_x = rest.iter().map(|p| p[0]).fold(0.0, f64::max);
    let tail: Vec<usize> = (0..rest.len())
        .filter(|&i| rest[i][0] > tail_x - 0.06)
        .collect();
    let (mut product, mut square) = (0.0, 0.0);
    for s in &states[states.len() - 20..] {
        let t = s.header.time;
        for &i in &tail {
            let x = rest[i][0] - 1.5;
            let free = (std::f64::consts::FRAC_PI_2 * t).sin()
                * 0.1
                * x
                * (std::f64::consts::TAU * (x - t)).sin();
            product += (s.bodies[0].positions[i][1] - rest[i][1]) * free;
            square += free * free;
        }
    }
    let scale = product / square;
    println!("tail amplitude over the uncontrolled one: {scale}, last command {last_scale}");
    assert!((scale - last_scale).abs() < 1e-9, "{scale} vs {last_scale}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_python_controller_holds_a_free_swimmers_speed_from_its_body_states() {
    let Some(python) = python_with("zenoh, cbor2") else {
        return;
    };
    let dir = temp_dir("speed");
    let (bus_path, endpoint) = bus_file(&dir);
    let (bus, out) = (bus_path.to_str().unwrap(), dir.to_str().unwrap());
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fish_free_swim.toml");
    let sets = [
        "--set",
        "resolution.dx=0.05",
        "--set",
        "domain.size=[5.0, 2.0]",
        "--set",
        "bodies.0.position=[3.5, 1.0]",
        "--set",
        "time.end=2.0",
        "--set",
        "output.png=false",
    ];
    let (mut recorder, mut body, mut fluid) =
        scene_nodes(scene, "speed", out, bus, &["controller"], &sets);
    // A speed far above what the eel reaches from rest (|U| < 0.2 V in its
    // first second): the amplitude goes up at every update (every 0.25 s from
    // t = 0.25); it stops after 60 states (about 33 a second at this dx).
    let controller = gait_controller(
        &python,
        "speed",
        &endpoint,
        &[
            "--hold", "speed", "--body", "eel", "--target", "1.0", "--period", "0.25", "--start",
            "0.25", "--ki", "0.1", "--kp", "0", "--steps", "60",
        ],
    );
    let reader = wait_for_steps(fluid.stdout.take().unwrap(), 1);
    let (said, body_said) = finish_controlled_run(
        controller,
        (&mut recorder, &mut body, &mut fluid),
        reader,
        "stopped after 60 body state messages",
    );

    // Every command the controller printed was recorded and applied, each
    // with a larger amplitude than the one before (the eel is slower than 1 V).
    let log = read_log(&dir.join("run.mcap"));
    let scales: Vec<f64> = log
        .iter()
        .filter(|(topic, _)| topic == "tisph/speed/control/bodies")
        .map(|(_, data)| {
            let c: serde_json::Value = serde_json::from_slice(data).unwrap();
            assert_eq!(c["body"], "eel");
            c["amplitude_scale"].as_f64().unwrap()
        })
        .collect();
    let sent = said.matches("controller: t = ").count();
    println!("{said}amplitude scales recorded: {scales:?}");
    assert!(sent >= 2, "{said}");
    assert_eq!(scales.len(), sent, "{said}");
    assert!(scales.windows(2).all(|w| w[1] > w[0]), "{scales:?}");
    assert!(scales[0] > 1.0, "{scales:?}");
    assert_eq!(
        body_said.matches("body `eel`: amplitude × ").count(),
        sent,
        "{body_said}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
