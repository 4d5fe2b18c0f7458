//! `tisph run`: the co-simulation as separate processes on loopback.
//!
//! The launcher starts exactly the nodes a scene needs, each as `tisph node
//! <kind> ...` in its own process group: the recorder first, then the body
//! node if the scene has bodies, then the fluid node, which waits for the
//! other two before its first step. It shows their progress as one bar, prints
//! their messages prefixed by the node's name, and waits for all of them. On
//! SIGINT or SIGTERM it sends SIGTERM to every node (the fluid node then
//! writes its outputs, the recorder closes the log). When a node fails, the
//! others are given `bus.peer_timeout` + 5 s to notice and stop by themselves
//! before they are terminated.

use anyhow::{Context, Result};
use indicatif::ProgressBar;
use protocol::bus::BusConfig;
use protocol::config::SceneConfig;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Sender, channel};
use std::time::{Duration, Instant};

/// The nodes a launcher may start, in start order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum NodeKind {
    Recorder,
    Body,
    Fluid,
}

impl NodeKind {
    fn name(self) -> &'static str {
        match self {
            NodeKind::Recorder => "recorder",
            NodeKind::Body => "body",
            NodeKind::Fluid => "fluid",
        }
    }
}

/// What a node's output threads report.
enum Line {
    Progress(NodeKind, Vec<String>),
    Text(NodeKind, String),
}

struct Node {
    kind: NodeKind,
    child: Child,
    status: Option<ExitStatus>,
    terminated: bool,
}

/// One co-simulated run of a validated scene.
pub struct Launch<'a> {
    /// The scene argument (a file, or a built-in scene's name), passed on to every node.
    pub scene: &'a str,
    pub config: &'a SceneConfig,
    pub set: &'a [String],
    pub out: &'a Path,
    pub run_id: String,
    pub bar: &'a ProgressBar,
    pub quiet: bool,
}

/// The bus all nodes of a run use: the scene's, or (for the default loopback
/// network) the same on a free port, so that runs side by side never collide.
fn bus_for_run(config: &SceneConfig) -> Result<BusConfig> {
    if config.bus != BusConfig::default() {
        return Ok(config.bus.clone());
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .context("finding a free loopback port for the bus")?
        .port();
    let endpoint = vec![format!("tcp/127.0.0.1:{port}")];
    Ok(BusConfig {
        listen: endpoint.clone(),
        connect: endpoint,
        ..BusConfig::default()
    })
}

impl Launch<'_> {
    /// Starts the nodes, waits for them, and returns whether all succeeded.
    pub fn run(&self, stop: &Arc<AtomicBool>) -> Result<bool> {
        std::fs::create_dir_all(self.out)
            .with_context(|| format!("creating output directory {}", self.out.display()))?;
        let bus = bus_for_run(self.config)?;
        #[derive(serde::Serialize)]
        struct BusFile<'a> {
            bus: &'a BusConfig,
        }
        let bus_file = self.out.join(protocol::bus::BUS_FILE);
        std::fs::write(&bus_file, toml::to_string(&BusFile { bus: &bus })?)
            .with_context(|| format!("writing {}", bus_file.display()))?;
        let exe = std::env::current_exe().context("locating the tisph executable")?;
        let mut kinds = vec![NodeKind::Recorder];
        if !self.config.bodies.is_empty() {
            kinds.push(NodeKind::Body);
        }
        kinds.push(NodeKind::Fluid);

        let (sender, lines) = channel();
        let mut nodes: Vec<Node> = Vec::new();
        for &kind in &kinds {
            let mut command = Command::new(&exe);
            command.args(["node", kind.name()]);
            self.node_args(kind, &kinds, &bus_file, &mut command);
            match spawn(kind, command, &sender) {
                Ok(child) => nodes.push(Node {
                    kind,
                    child,
                    status: None,
                    terminated: false,
                }),
                Err(e) => {
                    for node in &mut nodes {
                        signal(node, libc::SIGTERM);
                    }
                    for node in &mut nodes {
                        let _ = node.child.wait();
                    }
                    return Err(e);
                }
            }
        }
        drop(sender);

        let grace = Duration::from_secs_f64(bus.peer_timeout) + Duration::from_secs(5);
        let mut failed_at: Option<Instant> = None;
        let mut stopping = false;
        let mut body_step = None;
        loop {
            while let Ok(line) = lines.try_recv() {
                match line {
                    Line::Progress(NodeKind::Fluid, f) => self.show_fluid(&f, body_step.as_deref()),
                    Line::Progress(_, f) => body_step = f.first().cloned(),
                    Line::Text(kind, text) => self.print(kind, &text),
                }
            }
            if stop.load(Ordering::SeqCst) && !stopping {
                stopping = true;
                for node in &mut nodes {
                    signal(node, libc::SIGTERM);
                }
            }
            for node in &mut nodes {
                if node.status.is_none()
                    && let Some(status) = node.child.try_wait()?
                {
                    node.status = Some(status);
                    if !status.success() {
                        failed_at.get_or_insert_with(Instant::now);
                    }
                }
            }
            if nodes.iter().all(|n| n.status.is_some()) {
                break;
            }
            if let Some(at) = failed_at {
                let late = at.elapsed();
                for node in nodes.iter_mut().filter(|n| n.status.is_none()) {
                    if late > grace + Duration::from_secs(5) {
                        signal(node, libc::SIGKILL);
                    } else if late > grace && !node.terminated {
                        self.print(
                            node.kind,
                            "still running after a node failed: terminating it",
                        );
                        signal(node, libc::SIGTERM);
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        while let Ok(line) = lines.recv_timeout(Duration::from_millis(200)) {
            if let Line::Text(kind, text) = line {
                self.print(kind, &text);
            }
        }
        self.bar.finish_and_clear();
        let mut ok = true;
        for node in &nodes {
            let status = node.status.expect("every node has exited");
            if status.success() {
                continue;
            }
            ok = false;
            let how = match (
                status.code(),
                std::os::unix::process::ExitStatusExt::signal(&status),
            ) {
                (Some(code), _) => format!("exited with status {code}"),
                (None, Some(sig)) => format!("was killed by signal {sig}"),
                (None, None) => "ended abnormally".to_string(),
            };
            eprintln!(
                "error: the {} node (pid {}) {how}",
                node.kind.name(),
                node.child.id()
            );
        }
        Ok(ok)
    }

    /// The command line of a node.
    fn node_args(&self, kind: NodeKind, kinds: &[NodeKind], bus: &Path, c: &mut Command) {
        c.args(["--run-id", &self.run_id])
            .arg("--bus-config")
            .arg(bus);
        match kind {
            NodeKind::Recorder => {
                c.arg("--out").arg(self.out);
            }
            NodeKind::Body => {
                c.arg(self.scene).arg("--progress");
                c.args(["--wait-for", recorder::node::RECORDER_NODE]);
                for s in self.set {
                    c.args(["--set", s]);
                }
            }
            NodeKind::Fluid => {
                c.arg(self.scene)
                    .arg("--progress")
                    .arg("--out")
                    .arg(self.out);
                for s in self.set {
                    c.args(["--set", s]);
                }
                c.args(["--wait-for", recorder::node::RECORDER_NODE]);
                if kinds.contains(&NodeKind::Body) {
                    c.args(["--wait-for", body_node::node::DEFAULT_NAME]);
                }
            }
        }
    }

    /// `progress fluid <time> <end> <steps> <elapsed>` on the bar.
    fn show_fluid(&self, fields: &[String], body_step: Option<&str>) {
        let number = |k: usize| fields.get(k).and_then(|f| f.parse::<f64>().ok());
        let (Some(time), Some(end), Some(steps), Some(elapsed)) =
            (number(0), number(1), number(2), number(3))
        else {
            return;
        };
        self.bar
            .set_position((1000.0 * time / end.max(f64::MIN_POSITIVE)).round() as u64);
        let bodies = body_step.map_or(String::new(), |s| format!(", body node at step {s}"));
        self.bar.set_message(format!(
            "t = {time:.3}/{end:.3}, step {steps}, {:.0} steps/s{bodies}",
            steps / elapsed.max(1e-9)
        ));
    }

    /// A node's message, prefixed by its name (quiet: errors and warnings only).
    fn print(&self, kind: NodeKind, text: &str) {
        if self.quiet && !(text.contains("error") || text.contains("warning")) {
            return;
        }
        let line = format!("[{}] {text}", kind.name());
        if self.bar.is_hidden() {
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }
}

/// Starts a node in its own process group (so that a terminal's Ctrl-C
/// reaches only the launcher, which stops the nodes in order), with threads
/// that forward its stdout and stderr lines.
fn spawn(kind: NodeKind, mut command: Command, lines: &Sender<Line>) -> Result<Child> {
    use std::os::unix::process::CommandExt;
    command
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0);
    let mut child = command
        .spawn()
        .with_context(|| format!("starting the {} node", kind.name()))?;
    let forward = |stream: Box<dyn Read + Send>, progress: bool| {
        let lines = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines().map_while(Result::ok) {
                let prefix = format!("progress {} ", kind.name());
                let message = match line.strip_prefix(&prefix) {
                    Some(rest) if progress => {
                        Line::Progress(kind, rest.split_whitespace().map(str::to_string).collect())
                    }
                    _ => Line::Text(kind, line),
                };
                if lines.send(message).is_err() {
                    break;
                }
            }
        });
    };
    forward(Box::new(child.stdout.take().expect("piped")), true);
    forward(Box::new(child.stderr.take().expect("piped")), false);
    Ok(child)
}

/// Sends `sig` to a node that is still running.
fn signal(node: &mut Node, sig: libc::c_int) {
    if node.status.is_some() {
        return;
    }
    node.terminated = true;
    // SAFETY: kill(2) with the pid of our own child; it has not been reaped
    // (status is None), so the pid cannot have been reused.
    unsafe {
        libc::kill(node.child.id() as libc::pid_t, sig);
    }
}

/// A run id for a launch of `scene`: the scene name, this process and the time,
/// so that two runs of the same scene never share keys.
pub fn run_id_for(scene: &str) -> String {
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() % 1_000_000);
    let scene: String = scene
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(40)
        .collect();
    format!("{scene}-{}-{stamp}", std::process::id())
}
