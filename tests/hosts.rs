//! The co-simulation across machines: each node on a host of its own (a
//! network namespace with its own address, linked only to the router's host),
//! in client mode behind `tisph node router`, in the clear and with mutual TLS
//! and access control. The tests make their namespaces and remove them; where
//! namespaces cannot be made (not root) they say so and pass without running.

mod common;

use common::{
    python_with, read_log, spawn_piped, stderr_of, summary, temp_dir, tisph, wait_for_steps,
    wait_within,
};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

/// Network namespaces of one test: a router host, and hosts each linked to it
/// alone by a veth pair (host `i` of `names` at 10.77.i.2, the router at
/// 10.77.i.1 on that link; no forwarding, so the hosts cannot reach each other).
struct Hosts {
    router: String,
    hosts: Vec<(String, String)>,
}

impl Hosts {
    /// Makes the namespaces, named after this process and `tag`; on failure
    /// removes what it made and says why.
    fn create(tag: &str, names: &[&str]) -> Result<Self, String> {
        let prefix = format!("tisph-{}-{tag}", std::process::id());
        let mut hosts = Hosts {
            router: format!("{prefix}-router"),
            hosts: Vec::new(),
        };
        hosts.add_namespace(&hosts.router.clone())?;
        for (i, name) in names.iter().enumerate() {
            let ns = format!("{prefix}-{name}");
            hosts.add_namespace(&ns)?;
            hosts.hosts.push((name.to_string(), ns.clone()));
            let (link, address) = (format!("h{}", i + 1), Self::host_address(i + 1));
            ip(&[
                "link",
                "add",
                &link,
                "netns",
                &hosts.router,
                "type",
                "veth",
                "peer",
                "name",
                "eth0",
                "netns",
                &ns,
            ])?;
            ip(&[
                "-n",
                &hosts.router,
                "addr",
                "add",
                &format!("{}/24", Self::router_address(i + 1)),
                "dev",
                &link,
            ])?;
            ip(&["-n", &hosts.router, "link", "set", &link, "up"])?;
            ip(&[
                "-n",
                &ns,
                "addr",
                "add",
                &format!("{address}/24"),
                "dev",
                "eth0",
            ])?;
            ip(&["-n", &ns, "link", "set", "eth0", "up"])?;
        }
        Ok(hosts)
    }

    fn add_namespace(&mut self, ns: &str) -> Result<(), String> {
        ip(&["netns", "add", ns])?;
        ip(&["-n", ns, "link", "set", "lo", "up"])
    }

    /// The router's address on the link of host number `i` (from 1).
    fn router_address(i: usize) -> String {
        format!("10.77.{i}.1")
    }

    fn host_address(i: usize) -> String {
        format!("10.77.{i}.2")
    }

    /// The number (from 1) and namespace of host `name`.
    fn host(&self, name: &str) -> (usize, &str) {
        let i = self
            .hosts
            .iter()
            .position(|(n, _)| n == name)
            .expect("a host of the test");
        (i + 1, &self.hosts[i].1)
    }

    /// The router's address as host `name` reaches it.
    fn router_for(&self, name: &str) -> String {
        Self::router_address(self.host(name).0)
    }

    /// `program args` on host `name` (`router` for the router's host).
    fn command(&self, name: &str, program: &str) -> Command {
        let ns = if name == "router" {
            &self.router
        } else {
            self.host(name).1
        };
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns, program]);
        c
    }

    /// `tisph node <kind> <args>` on host `name`, piped.
    fn node<S: AsRef<std::ffi::OsStr>>(&self, name: &str, kind: &str, args: &[S]) -> Child {
        let mut c = self.command(name, env!("CARGO_BIN_EXE_tisph"));
        c.args(["node", kind]).args(args);
        spawn_piped(c)
    }

    /// `tisph <args>` on host `name`, started, its stderr piped.
    fn spawn(&self, name: &str, args: &[&str]) -> Child {
        let mut c = self.command(name, env!("CARGO_BIN_EXE_tisph"));
        c.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    }

    /// `tisph <args>` on host `name`, to its end.
    fn tisph(&self, name: &str, args: &[&str]) -> Output {
        self.command(name, env!("CARGO_BIN_EXE_tisph"))
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap()
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        let namespaces = std::iter::once(&self.router).chain(self.hosts.iter().map(|(_, ns)| ns));
        for ns in namespaces {
            // Whatever a failed test left running in its own namespaces.
            if let Ok(o) = Command::new("ip").args(["netns", "pids", ns]).output() {
                for pid in String::from_utf8_lossy(&o.stdout).split_whitespace() {
                    if let Ok(pid) = pid.parse::<i32>() {
                        unsafe { libc::kill(pid, libc::SIGKILL) };
                    }
                }
            }
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

/// Removes the hosts, then the test's directory.
fn remove(hosts: Hosts, dir: &Path) {
    drop(hosts);
    let _ = std::fs::remove_dir_all(dir);
}

fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        ))
    }
}

/// The hosts, or None after saying why they cannot be made here.
fn hosts_or_skip(tag: &str, names: &[&str]) -> Option<Hosts> {
    match Hosts::create(tag, names) {
        Ok(hosts) => Some(hosts),
        Err(e) => {
            eprintln!(
                "skipped: cannot create network namespaces for the hosts ({e}); this test needs root \
                 and iproute2 (CI runs as root)"
            );
            None
        }
    }
}

/// The router on its host, once it says it is up; its stderr lines come on the receiver.
fn start_router(hosts: &Hosts, args: &[&str]) -> (Child, std::sync::mpsc::Receiver<String>) {
    let mut router = hosts.node("router", "router", args);
    let (sender, lines) = std::sync::mpsc::channel();
    let stderr = router.stderr.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = sender.send(line);
        }
    });
    let up = lines
        .recv_timeout(Duration::from_secs(30))
        .unwrap_or_else(|e| panic!("the router said nothing: {e}"));
    assert!(up.starts_with("router: zenoh id "), "{up}");
    println!("{up}");
    (router, lines)
}

/// Stops the router with SIGTERM; it must say so and exit 0.
fn stop_router(mut router: Child, lines: std::sync::mpsc::Receiver<String>) {
    unsafe { libc::kill(router.id() as i32, libc::SIGTERM) };
    let status = wait_within(&mut router, Duration::from_secs(20), "the router");
    let said: Vec<String> = lines.try_iter().collect();
    assert!(status.success(), "{said:?}");
    assert!(
        said.iter().any(|l| l == "router: stopped by a signal"),
        "{said:?}"
    );
}

/// fish_single on wcsph, whose small steps keep the nodes exchanging long
/// enough for the intruders of the security test (isph-fem reaches
/// t = 0.2 in 9 steps).
const SETS: [&str; 8] = [
    "--set",
    "solver.scheme=wcsph",
    "--set",
    "resolution.dx=0.05",
    "--set",
    "time.end=0.2",
    "--set",
    "output.png=false",
];

/// A standalone run of fish_single with `sets` into `out`: the reference.
fn standalone(out: &Path, sets: &[&str]) -> serde_json::Value {
    let o = tisph()
        .args(["run", "fish_single", "--quiet", "--standalone"])
        .args(sets)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    summary(out)
}

/// A `[bus]` file for host `name`: a client of the router at `router`
/// (`tcp/…` or `tls/…`), with `tls` lines appended.
fn client_bus(dir: &Path, name: &str, router: &str, tls: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(
        &path,
        format!(
            "[bus]\nmode = \"client\"\nconnect = [\"{router}\"]\npeer_timeout = 10.0\nstartup_timeout = 30.0\n{tls}"
        ),
    )
    .unwrap();
    path
}

/// The recorder, body node and fluid node of fish_single in run `run`, each
/// on its host with its bus file; the fluid node reports progress.
fn three_nodes(
    hosts: &Hosts,
    run: &str,
    out: &Path,
    buses: &BTreeMap<&str, PathBuf>,
    sets: &[&str],
) -> [Child; 3] {
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/fish_single.toml");
    let bus = |host: &str| buses[host].to_str().unwrap();
    let [recorder, body, fluid] = common::node_args(
        scene,
        run,
        out.to_str().unwrap(),
        [bus("recorder"), bus("body"), bus("fluid")],
        &[],
        sets,
    );
    [
        hosts.node("recorder", "recorder", &recorder),
        hosts.node("body", "body", &body),
        hosts.node("fluid", "fluid", &fluid),
    ]
}

/// Waits for the fluid node (after `steps` steps reported, `meanwhile` runs),
/// then the body node and the recorder, each of which must succeed; returns
/// the body node's stderr.
fn finish(nodes: [Child; 3], meanwhile: impl FnOnce()) -> String {
    let [mut recorder, mut body, mut fluid] = nodes;
    let reader = wait_for_steps(fluid.stdout.take().unwrap(), 5);
    meanwhile();
    let status = wait_within(&mut fluid, Duration::from_secs(180), "the fluid node");
    assert!(status.success(), "fluid: {}", stderr_of(&mut fluid));
    reader.join().unwrap();
    let status = wait_within(&mut body, Duration::from_secs(30), "the body node");
    let body_said = stderr_of(&mut body);
    assert!(status.success(), "body: {body_said}");
    let status = wait_within(&mut recorder, Duration::from_secs(30), "the recorder");
    assert!(status.success(), "recorder: {}", stderr_of(&mut recorder));
    body_said
}

/// The messages of a log counted by key, with the run id left out
/// (`step/request` …); liveliness events apart.
fn counted_by_key(log: &Path) -> BTreeMap<String, usize> {
    let mut counts = BTreeMap::new();
    for (topic, _) in read_log(log) {
        let key = topic.splitn(3, '/').nth(2).unwrap_or(&topic).to_string();
        if !key.starts_with("alive") {
            *counts.entry(key).or_default() += 1;
        }
    }
    counts
}

/// Checks the bus run in `out` against the standalone run `alone`: the same
/// state hash, one exchange a step, and a log holding every step's body states
/// once, in order, and the same messages as the standalone run's log.
fn same_as_standalone(out: &Path, alone: &Path) -> serde_json::Value {
    let (b, a) = (summary(out), summary(alone));
    assert_eq!(b["status"], "ok");
    assert_eq!(b["coupling"]["mode"], "bus");
    assert_eq!(b["final_state_hash"], a["final_state_hash"]);
    let steps = b["steps"].as_u64().unwrap();
    assert!(steps > 5, "{steps}");
    assert_eq!(b["coupling"]["exchanges"].as_u64(), Some(steps + 1));
    let states: Vec<u64> = read_log(&out.join("run.mcap"))
        .into_iter()
        .filter(|(topic, _)| topic.ends_with("/step/bodies/bodies"))
        .map(|(_, data)| {
            protocol::wire::decode::<protocol::wire::BodyStates>(&data)
                .unwrap()
                .header
                .step
        })
        .collect();
    assert_eq!(states, (0..=steps).collect::<Vec<_>>());
    assert_eq!(
        counted_by_key(&out.join("run.mcap")),
        counted_by_key(&alone.join("run.mcap"))
    );
    b
}

#[test]
fn three_hosts_behind_the_router_give_the_standalone_runs_hash_and_log_every_step() {
    let Some(hosts) = hosts_or_skip("tcp", &["fluid", "body", "recorder"]) else {
        return;
    };
    let dir = temp_dir("hosts-tcp");
    let alone = dir.join("standalone");
    standalone(&alone, &SETS);
    // The hosts reach the router and nothing else.
    let probe = |host: &str, address: &str| {
        hosts
            .command(host, "bash")
            .args(["-c", &format!("exec 3<>/dev/tcp/{address}/7447")])
            .output()
            .unwrap()
    };
    let blocked = probe("fluid", &Hosts::host_address(hosts.host("body").0));
    assert!(!blocked.status.success());
    assert!(
        String::from_utf8_lossy(&blocked.stderr).contains("unreachable"),
        "{}",
        String::from_utf8_lossy(&blocked.stderr)
    );

    let (router, lines) = start_router(&hosts, &["--listen", "tcp/0.0.0.0:7447"]);
    assert!(probe("fluid", &hosts.router_for("fluid")).status.success());
    let buses = plain_buses(&hosts, &dir);
    let out = dir.join("bus");
    finish(three_nodes(&hosts, "hosts", &out, &buses, &SETS), || {});
    let b = same_as_standalone(&out, &alone);
    println!(
        "through the router: {} steps, body-states round trip {} ms",
        b["steps"], b["coupling"]["round_trip_ms"]
    );
    stop_router(router, lines);
    remove(hosts, &dir);
}

/// `openssl` with `args` in `dir`; panics with its message on failure.
fn openssl(dir: &Path, args: &[&str]) {
    let o = Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "openssl {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// openssl's arguments for a new P-256 key, unencrypted.
const NEW_KEY: [&str; 5] = [
    "-newkey",
    "ec",
    "-pkeyopt",
    "ec_paramgen_curve:prime256v1",
    "-noenc",
];

/// A certificate authority `ca` in `dir` (`ca.pem`, `ca.key`).
fn certificate_authority(dir: &Path, ca: &str) {
    openssl(
        dir,
        &[
            &["req", "-x509"][..],
            &NEW_KEY,
            &[
                "-keyout",
                &format!("{ca}.key"),
                "-out",
                &format!("{ca}.pem"),
                "-days",
                "2",
                "-subj",
                &format!("/CN={ca}"),
            ],
        ]
        .concat(),
    );
}

/// `file.pem` and `file.key` in `dir`: a certificate of common name `name`,
/// signed by `ca`, with `addresses` (IP) among its subject alternative names.
fn certificate(dir: &Path, ca: &str, file: &str, name: &str, addresses: &[String]) {
    let mut san = vec![format!("DNS:{name}")];
    san.extend(addresses.iter().map(|a| format!("IP:{a}")));
    std::fs::write(
        dir.join(format!("{file}.ext")),
        format!(
            "basicConstraints = CA:FALSE\nkeyUsage = digitalSignature\n\
             extendedKeyUsage = serverAuth, clientAuth\nsubjectAltName = {}\n",
            san.join(", ")
        ),
    )
    .unwrap();
    openssl(
        dir,
        &[
            &["req", "-new"][..],
            &NEW_KEY,
            &[
                "-keyout",
                &format!("{file}.key"),
                "-out",
                &format!("{file}.csr"),
                "-subj",
                &format!("/CN={name}"),
            ],
        ]
        .concat(),
    );
    openssl(
        dir,
        &[
            "x509",
            "-req",
            "-in",
            &format!("{file}.csr"),
            "-CA",
            &format!("{ca}.pem"),
            "-CAkey",
            &format!("{ca}.key"),
            "-CAcreateserial",
            "-out",
            &format!("{file}.pem"),
            "-days",
            "2",
            "-extfile",
            &format!("{file}.ext"),
        ],
    );
}

/// The `[bus.tls]` lines of certificate `file` of authority `ca` in `dir`.
fn tls_table(dir: &Path, ca: &str, file: &str) -> String {
    let path = |name: String| dir.join(name).to_str().unwrap().to_string();
    format!(
        "[bus.tls]\nroot_ca = \"{}\"\ncertificate = \"{}\"\nprivate_key = \"{}\"\n",
        path(format!("{ca}.pem")),
        path(format!("{file}.pem")),
        path(format!("{file}.key"))
    )
}

/// `dir/pki` with an authority `ca` and its certificates for the router (with
/// its address on every host's link) and for `fluid`, `bodies`, `recorder`
/// and `controller`.
fn certificates(dir: &Path, hosts: &Hosts) -> PathBuf {
    let pki = dir.join("pki");
    std::fs::create_dir_all(&pki).unwrap();
    certificate_authority(&pki, "ca");
    let router_addresses: Vec<String> =
        (1..=hosts.hosts.len()).map(Hosts::router_address).collect();
    certificate(&pki, "ca", "router", "router", &router_addresses);
    for name in ["fluid", "bodies", "recorder", "controller"] {
        certificate(&pki, "ca", name, name, &[]);
    }
    pki
}

/// The router with mutual TLS and access control for the body node `bodies`
/// and the controller `controller` of it.
fn start_secure_router(
    hosts: &Hosts,
    dir: &Path,
    pki: &Path,
) -> (Child, std::sync::mpsc::Receiver<String>) {
    let router_bus = dir.join("router.toml");
    std::fs::write(
        &router_bus,
        format!("[bus]\n{}", tls_table(pki, "ca", "router")),
    )
    .unwrap();
    start_router(
        hosts,
        &[
            "--bus-config",
            router_bus.to_str().unwrap(),
            "--body-node",
            "bodies",
            "--controller",
            "controller=bodies",
        ],
    )
}

/// The TLS client bus files of the fluid, body and recorder hosts.
fn secure_buses<'a>(hosts: &Hosts, dir: &Path, pki: &Path) -> BTreeMap<&'a str, PathBuf> {
    [
        ("fluid", "fluid"),
        ("body", "bodies"),
        ("recorder", "recorder"),
    ]
    .into_iter()
    .map(|(host, cert)| {
        let endpoint = format!("tls/{}:7447", hosts.router_for(host));
        (
            host,
            client_bus(dir, host, &endpoint, &tls_table(pki, "ca", cert)),
        )
    })
    .collect()
}

/// The plain TCP client bus files of the fluid, body and recorder hosts.
fn plain_buses<'a>(hosts: &Hosts, dir: &Path) -> BTreeMap<&'a str, PathBuf> {
    ["fluid", "body", "recorder"]
        .into_iter()
        .map(|h| {
            (
                h,
                client_bus(dir, h, &format!("tcp/{}:7447", hosts.router_for(h)), ""),
            )
        })
        .collect()
}

/// A node that cannot join must fail to open its session, exit 1, and say so.
fn refused(o: &Output, what: &str) -> String {
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(1), "{what}: {err}");
    assert!(
        err.contains("cannot open the zenoh session"),
        "{what}: {err}"
    );
    err
}

#[test]
fn mutual_tls_and_access_control_admit_the_run_and_refuse_the_rest() {
    if Command::new("openssl").arg("version").output().is_err() {
        eprintln!("skipped: openssl is not installed (it makes the test's certificates)");
        return;
    }
    let Some(hosts) = hosts_or_skip("tls", &["fluid", "body", "recorder", "intruder"]) else {
        return;
    };
    let dir = temp_dir("hosts-tls");
    let pki = certificates(&dir, &hosts);
    // Another authority's certificate, with the fluid node's name.
    certificate_authority(&pki, "rogue-ca");
    certificate(&pki, "rogue-ca", "rogue-fluid", "fluid", &[]);

    let alone = dir.join("standalone");
    standalone(&alone, &SETS);
    // What the intruder will publish: a run of the same scene at other steps.
    let other = dir.join("other");
    standalone(&other, &[&SETS[..], &["--set", "solver.cfl=0.2"]].concat());

    let (router, lines) = start_secure_router(&hosts, &dir, &pki);
    let endpoint = |host: &str| format!("tls/{}:7447", hosts.router_for(host));
    let buses = secure_buses(&hosts, &dir, &pki);
    let controller = client_bus(
        &dir,
        "controller",
        &endpoint("intruder"),
        &tls_table(&pki, "ca", "controller"),
    );
    let rogue = client_bus(
        &dir,
        "rogue",
        &endpoint("intruder"),
        &tls_table(&pki, "rogue-ca", "rogue-fluid"),
    );
    // No certificate at all: zenoh's own configuration, trusting the router's.
    let bare_json = dir.join("bare.json5");
    std::fs::write(
        &bare_json,
        format!(
            "{{ mode: \"client\", connect: {{ endpoints: [\"{}\"] }}, scouting: {{ multicast: {{ enabled: false }} }},\n  \
             transport: {{ link: {{ tls: {{ root_ca_certificate: \"{}\" }} }} }} }}\n",
            endpoint("intruder"),
            pki.join("ca.pem").display()
        ),
    )
    .unwrap();
    let bare = dir.join("bare.toml");
    std::fs::write(
        &bare,
        format!("[bus]\nzenoh_config = \"{}\"\n", bare_json.display()),
    )
    .unwrap();

    let out = dir.join("bus");
    let run = "secure";
    // A node with a valid certificate publishes where it may not: the other
    // run's requests, states, diagnostics (its last one ends the run) under
    // this run's id, once it sees the body node (so the routes to it are up).
    // zenoh accepts the puts; the router drops them. It starts before the
    // run and waits for the body node, which a run this short could
    // otherwise finish before the replay's session is open.
    let mut replay = hosts.spawn(
        "intruder",
        &[
            "replay",
            other.join("run.mcap").to_str().unwrap(),
            "--run-id",
            run,
            "--speed",
            "0",
            "--wait-for",
            "bodies",
            "--bus-config",
            controller.to_str().unwrap(),
        ],
    );
    let mut said = Vec::new();
    let body_said = finish(three_nodes(&hosts, run, &out, &buses, &SETS), || {
        let status = wait_within(&mut replay, Duration::from_secs(60), "the replay");
        assert!(status.success(), "replay: {}", stderr_of(&mut replay));
        said.push(
            "the controller's certificate replaying another run: published, dropped by the router"
                .to_string(),
        );
        // The refused sessions need only the router.
        let mut join = |bus: &Path, what: &str| {
            let o = hosts.tisph(
                "intruder",
                &[
                    "node",
                    "recorder",
                    "--run-id",
                    run,
                    "--out",
                    dir.join(what).to_str().unwrap(),
                    "--bus-config",
                    bus.to_str().unwrap(),
                ],
            );
            said.push(format!("{what}: {}", refused(&o, what).trim()));
        };
        join(&bare, "no certificate");
        join(&rogue, "another authority's certificate");
    });
    for line in &said {
        println!("{line}");
    }
    // The run is the standalone run's, and nothing the intruder sent arrived:
    // the body node refused no request (none reached it) and the recorder's
    // log holds exactly the standalone run's messages.
    let b = same_as_standalone(&out, &alone);
    let counts = body_said
        .lines()
        .rev()
        .find(|l| l.contains(" requests answered, "))
        .unwrap_or_else(|| panic!("{body_said}"));
    let refused_counts = counts
        .split("; refused: ")
        .nth(1)
        .unwrap()
        .split(", ")
        .take(6);
    for c in refused_counts {
        assert!(c.starts_with("0 "), "{counts}");
    }
    println!(
        "with mutual TLS: {} steps, body-states round trip {} ms; body node: {counts}",
        b["steps"], b["coupling"]["round_trip_ms"]
    );
    stop_router(router, lines);
    remove(hosts, &dir);
}

#[test]
fn a_python_body_node_with_its_certificate_drives_a_fluid_node_through_the_router() {
    let Some(python) = python_with("zenoh, cbor2") else {
        return;
    };
    if Command::new("openssl").arg("version").output().is_err() {
        eprintln!("skipped: openssl is not installed (it makes the test's certificates)");
        return;
    }
    let Some(hosts) = hosts_or_skip("python", &["fluid", "python"]) else {
        return;
    };
    let dir = temp_dir("hosts-python");
    let pki = certificates(&dir, &hosts);
    certificate(&pki, "ca", "cylinder", "cylinder", &[]);
    let router_bus = dir.join("router.toml");
    std::fs::write(
        &router_bus,
        format!("[bus]\n{}", tls_table(&pki, "ca", "router")),
    )
    .unwrap();
    let (router, lines) = start_router(
        &hosts,
        &[
            "--bus-config",
            router_bus.to_str().unwrap(),
            "--body-node",
            "cylinder",
        ],
    );
    let fluid_bus = client_bus(
        &dir,
        "fluid",
        &format!("tls/{}:7447", hosts.router_for("fluid")),
        &tls_table(&pki, "ca", "fluid"),
    );
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/moving_cylinder_re1000.toml"
    );
    let mut fluid = hosts.node(
        "fluid",
        "fluid",
        &[
            &[
                scene,
                "--run-id",
                "py",
                "--bus-config",
                fluid_bus.to_str().unwrap(),
                "--out",
                dir.to_str().unwrap(),
                "--wait-for",
                "cylinder",
            ][..],
            &common::CYLINDER,
        ]
        .concat(),
    );
    // The README's third-party node: zenoh's Python API, client mode, its own certificate.
    let key = |f: &str| pki.join(f).to_str().unwrap().to_string();
    let controller = hosts
        .command("python", &python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/examples/heaving_cylinder.py"
        ))
        .args([
            "--run-id",
            "py",
            "--mode",
            "client",
            "--name",
            "cylinder",
            "--connect",
        ])
        .arg(format!("tls/{}:7447", hosts.router_for("python")))
        .arg("--tls")
        .args([key("ca.pem"), key("cylinder.pem"), key("cylinder.key")])
        .args(common::HEAVING_CYLINDER)
        .output()
        .unwrap();
    let status = wait_within(&mut fluid, Duration::from_secs(120), "the fluid node");
    let said = String::from_utf8_lossy(&controller.stdout).to_string();
    assert!(
        controller.status.success(),
        "{said}\n{}",
        String::from_utf8_lossy(&controller.stderr)
    );
    assert!(status.success(), "{}", stderr_of(&mut fluid));
    let s = summary(&dir);
    let steps = s["steps"].as_u64().unwrap();
    assert!(steps > 5, "{steps}");
    assert_eq!(s["coupling"]["exchanges"].as_u64(), Some(steps + 1));
    assert!(
        said.contains(&format!("{} requests answered, ", steps + 1))
            && said.contains("the run ended"),
        "{said}"
    );
    println!("{said}");
    stop_router(router, lines);
    remove(hosts, &dir);
}

/// Not a check, a measurement (`cargo test --release --test hosts -- --ignored
/// --nocapture round_trip`): the body-states round trip per step of
/// fish_single at about 10 000 and 40 000 fluid particles (the sizes of
/// `tisph bench coupling`), on loopback peers (`tisph run`), and through the
/// router on the hosts, in the clear and with mutual TLS; written to
/// `docs/router_coupling.csv`.
#[test]
#[ignore]
fn round_trip_through_the_router_against_loopback() {
    let Some(hosts) = hosts_or_skip("measure", &["fluid", "body", "recorder"]) else {
        return;
    };
    let dir = temp_dir("hosts-measure");
    let pki = certificates(&dir, &hosts);
    let repeats: usize = std::env::var("TISPH_REPEATS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(2);
    let mut csv = String::from(
        "target,particles,transport,repeat,steps,round_trip_median_ms,round_trip_p90_ms,round_trip_max_ms,states_bytes,wall_seconds\n",
    );
    for target in [10_000usize, 40_000] {
        // The dx of `tisph bench coupling` for this many particles in the 4 × 2 tank.
        let across = 2.0 * (2.0 / (8.0 / target as f64).sqrt() / 2.0).round();
        let dx = format!("resolution.dx={}", 2.0 / across);
        // On wcsph, as the README's round-trip table was measured.
        let sets = [
            "--set",
            "solver.scheme=wcsph",
            "--set",
            &dx,
            "--set",
            "time.end=0.2",
            "--set",
            "output.png=false",
            "--set",
            "output.frames=0",
        ];
        for repeat in 0..repeats {
            for transport in ["loopback", "router", "router-tls"] {
                let out = dir.join(format!("{target}-{transport}-{repeat}"));
                match transport {
                    "loopback" => {
                        let o = tisph()
                            .args(["run", "fish_single", "--quiet"])
                            .args(sets)
                            .arg("--out")
                            .arg(&out)
                            .output()
                            .unwrap();
                        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
                    }
                    _ => {
                        let (router, lines, buses) = if transport == "router" {
                            let (r, l) = start_router(&hosts, &["--listen", "tcp/0.0.0.0:7447"]);
                            (r, l, plain_buses(&hosts, &dir))
                        } else {
                            let (r, l) = start_secure_router(&hosts, &dir, &pki);
                            (r, l, secure_buses(&hosts, &dir, &pki))
                        };
                        finish(three_nodes(&hosts, "measure", &out, &buses, &sets), || {});
                        stop_router(router, lines);
                    }
                }
                let s = summary(&out);
                let c = &s["coupling"];
                let row = format!(
                    "{target},{},{transport},{repeat},{},{},{},{},{},{}",
                    s["particles"]["fluid"],
                    s["steps"],
                    c["round_trip_ms"]["median"],
                    c["round_trip_ms"]["p90"],
                    c["round_trip_ms"]["max"],
                    c["states_bytes"],
                    s["wall_seconds"]
                );
                println!("{row}");
                csv.push_str(&row);
                csv.push('\n');
            }
        }
    }
    let docs = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/router_coupling.csv");
    std::fs::write(docs, csv).unwrap();
    remove(hosts, &dir);
}
