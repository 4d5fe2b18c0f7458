//! What the tests that run the `tisph` binary across processes share.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

mod python;
#[allow(unused_imports)] // not every test binary reads from Python
pub use python::python_with;

/// The `tisph` binary under test.
pub fn tisph() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tisph"))
}

/// An empty directory of this test process under the temporary directory.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tisph-bus-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A run directory's summary.json.
pub fn summary(out: &Path) -> serde_json::Value {
    let path = out.join("summary.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Starts `command` with no stdin and piped stdout and stderr.
pub fn spawn_piped(mut command: Command) -> Child {
    command
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Reads the fluid node's progress lines until it reports `steps` steps.
pub fn wait_for_steps(stdout: ChildStdout, steps: u64) -> std::thread::JoinHandle<()> {
    let (sender, receiver) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut sent = false;
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let n = line
                .strip_prefix("progress fluid ")
                .and_then(|rest| rest.split_whitespace().nth(2))
                .and_then(|n| n.parse::<u64>().ok());
            if !sent && n.is_some_and(|n| n >= steps) {
                let _ = sender.send(());
                sent = true;
            }
        }
    });
    receiver
        .recv_timeout(Duration::from_secs(120))
        .expect("the fluid node reports progress");
    reader
}

/// Everything a child wrote on stderr (it must have ended or closed it).
pub fn stderr_of(child: &mut Child) -> String {
    let mut text = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut text).unwrap();
    text
}

/// Waits at most `limit` for a child; kills it on timeout.
pub fn wait_within(child: &mut Child, limit: Duration, what: &str) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("{what} did not stop within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Every message of an MCAP file, as (topic, data); panics if it does not read.
pub fn read_log(path: &Path) -> Vec<(String, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.data.into_owned())
        })
        .collect()
}

/// The arguments of `tisph node recorder|body|fluid` for run `run` of `scene`
/// writing to `out`, each node on its bus file of `buses` (recorder, body,
/// fluid) and with the `--set`s of `sets`: the body node waits for the
/// recorder and `body_waits_for`, the fluid node (`--progress`) for the
/// recorder and the body node.
pub fn node_args(
    scene: &str,
    run: &str,
    out: &str,
    buses: [&str; 3],
    body_waits_for: &[&str],
    sets: &[&str],
) -> [Vec<String>; 3] {
    let owned = |args: &[&str]| args.iter().map(|a| a.to_string()).collect::<Vec<_>>();
    let recorder = owned(&["--run-id", run, "--out", out, "--bus-config", buses[0]]);
    let mut body = owned(&[
        scene,
        "--run-id",
        run,
        "--bus-config",
        buses[1],
        "--wait-for",
        "recorder",
    ]);
    for n in body_waits_for {
        body.extend(owned(&["--wait-for", n]));
    }
    body.extend(owned(sets));
    let mut fluid = owned(&[
        scene,
        "--run-id",
        run,
        "--bus-config",
        buses[2],
        "--out",
        out,
        "--progress",
        "--wait-for",
        "recorder",
        "--wait-for",
        "bodies",
    ]);
    fluid.extend(owned(sets));
    [recorder, body, fluid]
}

/// `examples/heaving_cylinder.py`'s arguments for `moving_cylinder_re1000` at
/// [`CYLINDER`]: a cylinder of radius 1 at (3, 4) heaving by 0.25 over a period of 4.
pub const HEAVING_CYLINDER: [&str; 11] = [
    "--dx",
    "0.2",
    "--centre",
    "3",
    "4",
    "--radius",
    "1",
    "--amplitude",
    "0.25",
    "--period",
    "4",
];

/// The `--set`s of a short `moving_cylinder_re1000` run for the Python body node.
pub const CYLINDER: [&str; 8] = [
    "--set",
    "resolution.dx=0.2",
    "--set",
    "time.end=0.5",
    "--set",
    "time.dt_max=0.04",
    "--set",
    "output.png=false",
];
