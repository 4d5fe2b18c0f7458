//! The `[bus]` section of a scene, and (with the `bus` feature) the zenoh
//! session every node binary opens with it.
//!
//! By default the nodes form a zenoh peer network on loopback with multicast
//! scouting off: the hub (the fluid node, the clock of the run) listens on
//! `listen`, the other nodes connect to it at `connect` and listen on
//! `member_listen` (any free loopback port), and zenoh's gossip connects them
//! to each other. To spread the nodes over machines, point them at a zenoh
//! router (`tisph node router`, [`router_config`]) with `mode = "client"` and
//! `connect`, with `[bus.tls]` for mutual TLS; or hand zenoh a whole
//! configuration file with `zenoh_config`.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file beside a run's outputs with the `[bus]` table its nodes were
/// started with (written by `tisph run`, read by each node).
pub const BUS_FILE: &str = "bus.toml";

/// Port of the default loopback endpoints (not zenoh's 7447, so a local zenoh router does not collide).
pub const DEFAULT_PORT: u16 = 7449;

/// How the nodes reach each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum BusMode {
    /// Nodes talk to each other directly.
    #[default]
    #[serde(rename = "peer")]
    Peer,
    /// Every node connects to a zenoh router at `connect`; no node listens.
    #[serde(rename = "client")]
    Client,
}

impl BusMode {
    /// zenoh's name for the mode.
    pub fn name(self) -> &'static str {
        match self {
            BusMode::Peer => "peer",
            BusMode::Client => "client",
        }
    }
}

/// The `[bus]` table of a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    /// `"peer"` (default) or `"client"`.
    #[serde(default)]
    pub mode: BusMode,
    /// Endpoints the hub listens on in peer mode (zenoh locators, `tcp/HOST:PORT`).
    #[serde(default = "default_endpoints")]
    pub listen: Vec<String>,
    /// Endpoints the other nodes connect to: the hub in peer mode, the router in client mode.
    #[serde(default = "default_endpoints")]
    pub connect: Vec<String>,
    /// Endpoints the other nodes listen on in peer mode, so that peers learning of
    /// each other by gossip connect directly; port 0 takes any free port.
    #[serde(default = "default_member_listen")]
    pub member_listen: Vec<String>,
    /// zenoh multicast scouting; off, since the endpoints above are explicit.
    #[serde(default)]
    pub multicast_scouting: bool,
    /// Mutual TLS: the certificates for `tls/` endpoints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tls: Option<BusTls>,
    /// A zenoh JSON5 configuration file used unchanged instead of every key
    /// above (for TLS, access control or a router network); a relative path is
    /// taken from the working directory.
    #[serde(default)]
    pub zenoh_config: Option<PathBuf>,
    /// Seconds a node waits for the message it needs next (a body state, a
    /// step request) before it stops the run, naming the silent peer. A peer
    /// that dies is noticed sooner, when its liveliness token disappears.
    #[serde(default = "default_peer_timeout")]
    pub peer_timeout: f64,
    /// Seconds a node waits at the start for the peers it needs to appear.
    #[serde(default = "default_startup_timeout")]
    pub startup_timeout: f64,
}

/// The `[bus.tls]` table: mutual TLS with certificates of one certificate
/// authority. A node presents `certificate` (its common name is the node's
/// name: the router's access control goes by it) and accepts a peer or router
/// only with a certificate signed by `root_ca`; a router or a listening node
/// requires the same of every node that connects. Relative paths are taken
/// from the working directory.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusTls {
    /// PEM file of the certificate authority that signed every certificate of the bus.
    pub root_ca: PathBuf,
    /// PEM file of this node's certificate (for a router: with the addresses
    /// the nodes connect to among its subject alternative names).
    pub certificate: PathBuf,
    /// PEM file of the certificate's private key.
    pub private_key: PathBuf,
}

impl BusTls {
    /// The three files, with the key naming each.
    pub fn files(&self) -> [(&'static str, &Path); 3] {
        [
            ("tls.root_ca", &self.root_ca),
            ("tls.certificate", &self.certificate),
            ("tls.private_key", &self.private_key),
        ]
    }
}

fn default_peer_timeout() -> f64 {
    10.0
}

fn default_startup_timeout() -> f64 {
    30.0
}

fn default_endpoints() -> Vec<String> {
    vec![format!("tcp/127.0.0.1:{DEFAULT_PORT}")]
}

fn default_member_listen() -> Vec<String> {
    vec!["tcp/127.0.0.1:0".to_string()]
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            mode: BusMode::default(),
            listen: default_endpoints(),
            connect: default_endpoints(),
            member_listen: default_member_listen(),
            multicast_scouting: false,
            tls: None,
            zenoh_config: None,
            peer_timeout: default_peer_timeout(),
            startup_timeout: default_startup_timeout(),
        }
    }
}

/// A `[bus]` value that cannot work; `key` is relative to `bus.`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bus.{key}: {message}")]
pub struct BusConfigError {
    pub key: &'static str,
    pub message: String,
}

/// How a node joins the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Listens on `listen`: the node the others connect to (the fluid node).
    Hub,
    /// Connects to `connect` and listens on `member_listen`.
    Member,
}

impl BusConfig {
    /// Reads the `[bus]` table of a TOML file (a scene file will do: its other
    /// tables are ignored); a file without one gives the defaults.
    pub fn load(path: &Path) -> Result<Self, crate::config::ConfigError> {
        #[derive(Deserialize)]
        struct File {
            #[serde(default)]
            bus: BusConfig,
        }
        let display = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| crate::config::ConfigError::Read {
                path: display.clone(),
                source,
            })?;
        let file: File = toml::from_str(&text).map_err(|e| crate::config::ConfigError::Parse {
            path: display.clone(),
            message: e.to_string(),
        })?;
        file.bus
            .check()
            .map_err(|e| crate::config::ConfigError::Invalid {
                path: display,
                key: format!("bus.{}", e.key),
                message: e.message,
            })?;
        Ok(file.bus)
    }

    /// Checks what serde cannot: endpoint syntax, and no key that `zenoh_config` would silently override.
    pub fn check(&self) -> Result<(), BusConfigError> {
        let bad = |key, message: String| Err(BusConfigError { key, message });
        for (key, seconds) in [
            ("peer_timeout", self.peer_timeout),
            ("startup_timeout", self.startup_timeout),
        ] {
            if !(seconds.is_finite() && seconds > 0.0) {
                return bad(
                    key,
                    format!("must be a positive number of seconds, got {seconds}"),
                );
            }
        }
        if self.zenoh_config.is_some() {
            let defaults = BusConfig::default();
            let overridden = [
                ("mode", self.mode != defaults.mode),
                ("listen", self.listen != defaults.listen),
                ("connect", self.connect != defaults.connect),
                (
                    "member_listen",
                    self.member_listen != defaults.member_listen,
                ),
                (
                    "multicast_scouting",
                    self.multicast_scouting != defaults.multicast_scouting,
                ),
                ("tls", self.tls.is_some()),
            ];
            if let Some((key, _)) = overridden.iter().find(|(_, set)| *set) {
                return bad(
                    key,
                    "is set together with bus.zenoh_config, which is used unchanged: \
                     set it in that file instead"
                        .to_string(),
                );
            }
            return Ok(());
        }
        for (key, endpoints) in [
            ("listen", &self.listen),
            ("connect", &self.connect),
            ("member_listen", &self.member_listen),
        ] {
            for endpoint in endpoints {
                let well_formed = endpoint.split_once('/').is_some_and(|(protocol, address)| {
                    !protocol.is_empty()
                        && !address.is_empty()
                        && !endpoint.contains(char::is_whitespace)
                });
                if !well_formed {
                    return bad(
                        key,
                        format!(
                            "`{endpoint}` is not a zenoh endpoint like `tcp/127.0.0.1:{DEFAULT_PORT}`"
                        ),
                    );
                }
            }
        }
        if self.tls.is_none()
            && let Some((key, endpoint)) = [
                ("listen", &self.listen),
                ("connect", &self.connect),
                ("member_listen", &self.member_listen),
            ]
            .iter()
            .find_map(|(key, e)| Some((*key, e.iter().find(|e| e.starts_with("tls/"))?)))
        {
            return bad(
                key,
                format!("`{endpoint}` is a TLS endpoint: it needs the certificates of [bus.tls]"),
            );
        }
        if self.mode == BusMode::Client && self.connect.is_empty() {
            return bad(
                "connect",
                "client mode needs the router's endpoint to connect to".to_string(),
            );
        }
        Ok(())
    }

    /// The endpoints a node of `role` listens on and connects to.
    pub fn endpoints(&self, role: Role) -> (&[String], &[String]) {
        match (self.mode, role) {
            (BusMode::Peer, Role::Hub) => (&self.listen, &[]),
            (BusMode::Peer, Role::Member) => (&self.member_listen, &self.connect),
            (BusMode::Client, _) => (&[], &self.connect),
        }
    }
}

/// Wall-clock time in nanoseconds since the Unix epoch: the log time of a message received now.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

#[cfg(feature = "bus")]
pub use session::{
    Access, BusError, BusEvent, EventStream, announce, await_nodes, open_session, router_config,
    tls_keys, zenoh_config,
};

#[cfg(feature = "bus")]
mod session {
    use super::{BusConfig, BusConfigError, BusTls, Role};
    use crate::wire::{NodeName, RunId, keys};
    use zenoh::Wait;

    /// A bus session or token that could not be had.
    #[derive(Debug, thiserror::Error)]
    pub enum BusError {
        #[error(transparent)]
        Config(#[from] BusConfigError),
        #[error("zenoh config {path}: {message}")]
        ConfigFile { path: String, message: String },
        #[error("zenoh rejected bus.{key} = {value}: {message}")]
        Rejected {
            key: &'static str,
            value: String,
            message: String,
        },
        #[error("cannot open the zenoh session ({setup}): {message}")]
        Open { setup: String, message: String },
        #[error("cannot declare liveliness token {key}: {message}")]
        Liveliness { key: String, message: String },
        #[error("cannot subscribe to {key}: {message}")]
        Subscribe { key: String, message: String },
        #[error("node(s) {nodes} did not come up within {seconds:.1} s (bus.startup_timeout)")]
        NotUp { nodes: String, seconds: f64 },
    }

    /// The zenoh configuration of a node of `role`: the `zenoh_config` file
    /// unchanged, or zenoh's defaults with the `[bus]` keys inserted.
    pub fn zenoh_config(config: &BusConfig, role: Role) -> Result<zenoh::Config, BusError> {
        config.check()?;
        if let Some(path) = &config.zenoh_config {
            return zenoh::Config::from_file(path).map_err(|e| BusError::ConfigFile {
                path: path.display().to_string(),
                message: e.to_string(),
            });
        }
        let (listen, connect) = config.endpoints(role);
        assemble(config, config.mode.name(), listen, connect)
    }

    /// zenoh's defaults with the mode, the endpoints, the scouting and the TLS keys of `config`.
    fn assemble(
        config: &BusConfig,
        mode: &str,
        listen: &[String],
        connect: &[String],
    ) -> Result<zenoh::Config, BusError> {
        let entries = [
            ("mode", "mode", json(mode)),
            ("listen", "listen/endpoints", json(&listen)),
            ("connect", "connect/endpoints", json(&connect)),
            (
                "multicast_scouting",
                "scouting/multicast/enabled",
                json(&config.multicast_scouting),
            ),
        ];
        let mut z = zenoh::Config::default();
        insert(&mut z, &entries)?;
        if let Some(tls) = &config.tls {
            insert(&mut z, &tls_entries(tls)?)?;
        }
        Ok(z)
    }

    /// Inserts `(bus key, zenoh path, JSON value)`s into `z`.
    fn insert(
        z: &mut zenoh::Config,
        entries: &[(&'static str, &str, String)],
    ) -> Result<(), BusError> {
        for (key, path, value) in entries {
            z.insert_json5(path, value)
                .map_err(|e| BusError::Rejected {
                    key,
                    value: value.clone(),
                    message: e.to_string(),
                })?;
        }
        Ok(())
    }

    /// zenoh's TLS keys for `[bus.tls]`: the same certificate for the links a
    /// node opens and those it accepts, both sides checked against `root_ca`.
    fn tls_entries(tls: &BusTls) -> Result<Vec<(&'static str, &'static str, String)>, BusError> {
        for (key, path) in tls.files() {
            if !path.is_file() {
                return Err(BusError::Config(BusConfigError {
                    key,
                    message: format!("{} is not a readable file", path.display()),
                }));
            }
        }
        let path = |p: &std::path::Path| json(&p.to_string_lossy());
        Ok(vec![
            ("tls.root_ca", tls_keys::ROOT_CA, path(&tls.root_ca)),
            (
                "tls.certificate",
                tls_keys::CONNECT_CERTIFICATE,
                path(&tls.certificate),
            ),
            (
                "tls.private_key",
                tls_keys::CONNECT_PRIVATE_KEY,
                path(&tls.private_key),
            ),
            (
                "tls.certificate",
                tls_keys::LISTEN_CERTIFICATE,
                path(&tls.certificate),
            ),
            (
                "tls.private_key",
                tls_keys::LISTEN_PRIVATE_KEY,
                path(&tls.private_key),
            ),
            ("tls", tls_keys::ENABLE_MTLS, json(&true)),
        ])
    }

    /// The zenoh configuration keys `[bus.tls]` sets (see the README).
    pub mod tls_keys {
        pub const ROOT_CA: &str = "transport/link/tls/root_ca_certificate";
        pub const CONNECT_CERTIFICATE: &str = "transport/link/tls/connect_certificate";
        pub const CONNECT_PRIVATE_KEY: &str = "transport/link/tls/connect_private_key";
        pub const LISTEN_CERTIFICATE: &str = "transport/link/tls/listen_certificate";
        pub const LISTEN_PRIVATE_KEY: &str = "transport/link/tls/listen_private_key";
        pub const ENABLE_MTLS: &str = "transport/link/tls/enable_mtls";
    }

    /// What each node of a secure bus may do, by the common name of its
    /// certificate (which is its node name): the router's access control.
    /// The fluid node (`fluid`) and the recorder (`recorder`) are always there.
    #[derive(Debug, Clone, Default, PartialEq, Eq)]
    pub struct Access {
        /// Body nodes: each publishes `step/bodies/<its name>`.
        pub body_nodes: Vec<NodeName>,
        /// Controllers: (name, the body node it commands on `control/<node>`).
        pub controllers: Vec<(NodeName, NodeName)>,
    }

    impl Access {
        /// zenoh's `access_control` section: everything is denied but what
        /// each certificate's node needs. Every node of the bus may subscribe
        /// to `tisph/**` and receive what is published there and every node's
        /// liveliness; each publishes (and declares its `alive/<name>` token)
        /// on its own keys only, in any run:
        ///
        /// - `fluid`: `step/request`, `run_info`, `forces`, `diagnostics`, `frame`;
        /// - a body node `<b>`: `step/bodies/<b>`;
        /// - a controller `<c>` of body node `<b>`: `control/<b>`;
        /// - `recorder`: nothing.
        ///
        /// A certificate of another name can connect and do nothing.
        pub fn zenoh_acl(&self) -> serde_json::Value {
            use serde_json::json;
            let run_keys = |suffixes: &[String]| -> Vec<String> {
                suffixes
                    .iter()
                    .map(|s| format!("{}/*/{s}", keys::PREFIX))
                    .collect()
            };
            let mut rules = vec![
                json!({
                    "id": "subscribe",
                    "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
                    "flows": ["ingress", "egress"],
                    "permission": "allow",
                    "key_exprs": [format!("{}/**", keys::PREFIX)],
                }),
                json!({
                    "id": "receive",
                    "messages": ["put", "liveliness_token", "reply"],
                    "flows": ["egress"],
                    "permission": "allow",
                    "key_exprs": [format!("{}/**", keys::PREFIX)],
                }),
            ];
            let mut subjects = Vec::new();
            let mut policies = Vec::new();
            // (node name, the keys it publishes on)
            let mut nodes: Vec<(String, Vec<String>)> = vec![
                (
                    keys::FLUID_NODE.to_string(),
                    ["step/request", "run_info", "forces", "diagnostics", "frame"]
                        .map(String::from)
                        .to_vec(),
                ),
                ("recorder".to_string(), Vec::new()),
            ];
            for b in &self.body_nodes {
                nodes.push((b.to_string(), vec![format!("step/bodies/{b}")]));
            }
            for (c, b) in &self.controllers {
                let key = format!("control/{b}");
                match nodes.iter_mut().find(|(n, _)| n == c.as_str()) {
                    Some((_, own)) => own.push(key),
                    None => nodes.push((c.to_string(), vec![key])),
                }
            }
            for (node, own) in &nodes {
                let mut allowed = vec!["subscribe".to_string(), "receive".to_string()];
                rules.push(json!({
                    "id": format!("alive-{node}"),
                    "messages": ["liveliness_token"],
                    "flows": ["ingress"],
                    "permission": "allow",
                    "key_exprs": run_keys(&[format!("alive/{node}")]),
                }));
                allowed.push(format!("alive-{node}"));
                if !own.is_empty() {
                    rules.push(json!({
                        "id": format!("publish-{node}"),
                        "messages": ["put"],
                        "flows": ["ingress"],
                        "permission": "allow",
                        "key_exprs": run_keys(own),
                    }));
                    allowed.push(format!("publish-{node}"));
                }
                subjects.push(json!({"id": node, "cert_common_names": [node]}));
                policies.push(json!({"id": node, "rules": allowed, "subjects": [node]}));
            }
            json!({
                "enabled": true,
                "default_permission": "deny",
                "rules": rules,
                "subjects": subjects,
                "policies": policies,
            })
        }
    }

    /// The zenoh configuration of a router (`tisph node router`): router
    /// mode on `listen` (or `[bus].listen`), no multicast scouting, and with
    /// `[bus.tls]` mutual TLS and the access control of `access`; or the
    /// `zenoh_config` file unchanged.
    pub fn router_config(
        config: &BusConfig,
        listen: &[String],
        access: &Access,
    ) -> Result<zenoh::Config, BusError> {
        config.check()?;
        if let Some(path) = &config.zenoh_config {
            if !listen.is_empty() || *access != Access::default() {
                return Err(BusError::Config(BusConfigError {
                    key: "zenoh_config",
                    message: "is used unchanged: set the listen endpoints and the access control in that file, not on the command line".to_string(),
                }));
            }
            return zenoh::Config::from_file(path).map_err(|e| BusError::ConfigFile {
                path: path.display().to_string(),
                message: e.to_string(),
            });
        }
        let listen = if listen.is_empty() {
            &config.listen[..]
        } else {
            listen
        };
        if config.tls.is_none() && *access != Access::default() {
            return Err(BusError::Config(BusConfigError {
                key: "tls",
                message: "access control goes by the nodes' certificates: it needs [bus.tls]"
                    .to_string(),
            }));
        }
        let probe = BusConfig {
            listen: listen.to_vec(),
            ..config.clone()
        };
        probe.check()?;
        let mut z = assemble(config, "router", listen, &[])?;
        if config.tls.is_some() {
            let acl = access.zenoh_acl().to_string();
            insert(&mut z, &[("tls", "access_control", acl)])?;
        }
        Ok(z)
    }

    fn json<T: serde::Serialize + ?Sized>(value: &T) -> String {
        serde_json::to_string(value).expect("strings, string lists and booleans serialise to JSON")
    }

    /// Opens the zenoh session of a node of `role`.
    pub fn open_session(config: &BusConfig, role: Role) -> Result<zenoh::Session, BusError> {
        let z = zenoh_config(config, role)?;
        let setup = match &config.zenoh_config {
            Some(path) => format!("config file {}", path.display()),
            None => {
                let (listen, connect) = config.endpoints(role);
                format!(
                    "{} mode, listen {listen:?}, connect {connect:?}",
                    config.mode.name()
                )
            }
        };
        zenoh::open(z).wait().map_err(|e| BusError::Open {
            setup,
            message: e.to_string(),
        })
    }

    /// A sample off the bus, stamped with [`super::now_ns`] when it arrived.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub enum BusEvent {
        /// A payload put on `key`.
        Sample {
            key: String,
            payload: Vec<u8>,
            received: u64,
        },
        /// The liveliness token `key` appeared (`alive`) or disappeared.
        Liveliness {
            key: String,
            alive: bool,
            received: u64,
        },
    }

    /// Samples of some keys and liveliness tokens, in arrival order, on one
    /// channel: a node waits on one queue for a message or a peer's death.
    pub struct EventStream {
        /// The events; bounded, so a slow consumer holds the publishers back
        /// (with congestion control `Block`) rather than losing messages.
        pub events: std::sync::mpsc::Receiver<BusEvent>,
        _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    }

    impl EventStream {
        /// Subscribes to `keys` and to the liveliness tokens matching
        /// `liveliness` (those alive already included); from here on nothing
        /// put on them is missed. `capacity` events wait at most.
        pub fn subscribe(
            session: &zenoh::Session,
            keys: &[String],
            liveliness: Option<&str>,
            capacity: usize,
        ) -> Result<Self, BusError> {
            use zenoh::sample::SampleKind;
            let (sender, events) = std::sync::mpsc::sync_channel(capacity);
            let mut subscribers = Vec::new();
            for key in keys {
                let sender = sender.clone();
                let subscriber = session
                    .declare_subscriber(key.as_str())
                    .callback(move |sample| {
                        // The receiver is gone only once the node stopped listening.
                        let _ = sender.send(BusEvent::Sample {
                            key: sample.key_expr().as_str().to_string(),
                            payload: sample.payload().to_bytes().into_owned(),
                            received: super::now_ns(),
                        });
                    })
                    .wait()
                    .map_err(|e| BusError::Subscribe {
                        key: key.clone(),
                        message: e.to_string(),
                    })?;
                subscribers.push(subscriber);
            }
            if let Some(key) = liveliness {
                let subscriber = session
                    .liveliness()
                    .declare_subscriber(key)
                    .history(true)
                    .callback(move |sample| {
                        let _ = sender.send(BusEvent::Liveliness {
                            key: sample.key_expr().as_str().to_string(),
                            alive: sample.kind() == SampleKind::Put,
                            received: super::now_ns(),
                        });
                    })
                    .wait()
                    .map_err(|e| BusError::Subscribe {
                        key: format!("liveliness {key}"),
                        message: e.to_string(),
                    })?;
                subscribers.push(subscriber);
            }
            Ok(Self {
                events,
                _subscribers: subscribers,
            })
        }
    }

    /// Waits up to `limit` until the liveliness token of every node of
    /// `nodes` in `run` is up.
    pub fn await_nodes(
        session: &zenoh::Session,
        run: &RunId,
        nodes: &[NodeName],
        limit: std::time::Duration,
    ) -> Result<(), BusError> {
        if nodes.is_empty() {
            return Ok(());
        }
        let stream = EventStream::subscribe(session, &[], Some(&keys::all_liveliness(run)), 64)?;
        let started = std::time::Instant::now();
        let mut alive = std::collections::BTreeSet::new();
        while nodes.iter().any(|n| !alive.contains(n.as_str())) {
            match stream
                .events
                .recv_timeout(limit.saturating_sub(started.elapsed()))
            {
                Ok(BusEvent::Liveliness { key, alive: up, .. }) => {
                    if let Some(n) = keys::liveliness_node(run, &key) {
                        if up {
                            alive.insert(n.to_string());
                        } else {
                            alive.remove(n.as_str());
                        }
                    }
                }
                Ok(BusEvent::Sample { .. }) => {}
                Err(_) => {
                    let missing: Vec<&str> = nodes
                        .iter()
                        .map(NodeName::as_str)
                        .filter(|n| !alive.contains(*n))
                        .collect();
                    return Err(BusError::NotUp {
                        nodes: missing.join(", "),
                        seconds: limit.as_secs_f64(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Declares `node`'s liveliness token in `run`: it disappears for every
    /// liveliness subscriber when the token is dropped or the process dies.
    pub fn announce(
        session: &zenoh::Session,
        run: &RunId,
        node: &NodeName,
    ) -> Result<zenoh::liveliness::LivelinessToken, BusError> {
        let key = keys::liveliness(run, node);
        session
            .liveliness()
            .declare_token(key.clone())
            .wait()
            .map_err(|e| BusError::Liveliness {
                key,
                message: e.to_string(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[cfg(feature = "bus")]
    use crate::wire::NodeName;

    fn parse(text: &str) -> Result<BusConfig, String> {
        let c: BusConfig = toml::from_str(text).map_err(|e| e.to_string())?;
        c.check().map_err(|e| e.to_string())?;
        Ok(c)
    }

    #[test]
    fn defaults_are_loopback_peers_without_multicast() {
        let c = parse("").unwrap();
        assert_eq!(c, BusConfig::default());
        assert_eq!(c.mode, BusMode::Peer);
        assert!(!c.multicast_scouting);
        let (listen, connect) = c.endpoints(Role::Hub);
        assert_eq!(listen, ["tcp/127.0.0.1:7449"]);
        assert!(connect.is_empty());
        let (listen, connect) = c.endpoints(Role::Member);
        assert_eq!(listen, ["tcp/127.0.0.1:0"]);
        assert_eq!(connect, ["tcp/127.0.0.1:7449"]);
    }

    #[test]
    fn client_mode_only_connects() {
        let c = parse("mode = \"client\"\nconnect = [\"tcp/10.0.0.5:7447\"]").unwrap();
        for role in [Role::Hub, Role::Member] {
            let (listen, connect) = c.endpoints(role);
            assert!(listen.is_empty());
            assert_eq!(connect, ["tcp/10.0.0.5:7447"]);
        }
        let e = parse("mode = \"client\"\nconnect = []").unwrap_err();
        assert!(e.contains("bus.connect") && e.contains("router"), "{e}");
    }

    #[test]
    fn bad_values_are_named() {
        let e = parse("mode = \"router\"").unwrap_err();
        assert!(e.contains("router") && e.contains("peer"), "{e}");
        let e = parse("listen = [\"127.0.0.1:7449\"]").unwrap_err();
        assert!(
            e.contains("bus.listen") && e.contains("127.0.0.1:7449"),
            "{e}"
        );
        let e = parse("conect = []").unwrap_err();
        assert!(e.contains("conect"), "{e}");
    }

    #[test]
    fn zenoh_config_file_excludes_the_keys_it_replaces() {
        let c = parse("zenoh_config = \"tls.json5\"").unwrap();
        assert_eq!(c.zenoh_config.as_deref(), Some(Path::new("tls.json5")));
        let e =
            parse("zenoh_config = \"tls.json5\"\nconnect = [\"tcp/10.0.0.5:7447\"]").unwrap_err();
        assert!(
            e.contains("bus.connect") && e.contains("zenoh_config"),
            "{e}"
        );
    }

    #[test]
    fn load_reads_the_bus_table_of_a_scene_file() {
        let dir = std::env::temp_dir().join(format!("tisph-bus-load-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("scene.toml");
        std::fs::write(
            &path,
            "scene = \"s\"\n[solver]\nscheme = \"wcsph\"\n[bus]\nlisten = [\"tcp/127.0.0.1:9000\"]\n",
        )
        .unwrap();
        let c = BusConfig::load(&path).unwrap();
        assert_eq!(c.listen, ["tcp/127.0.0.1:9000"]);
        std::fs::write(&path, "[bus]\nlisten = [\"nonsense\"]\n").unwrap();
        let e = BusConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("scene.toml") && e.contains("bus.listen"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(feature = "bus")]
    #[test]
    fn the_bus_keys_reach_the_zenoh_config() {
        let mut c = BusConfig {
            multicast_scouting: true,
            ..BusConfig::default()
        };
        let z = zenoh_config(&c, Role::Member).unwrap();
        assert_eq!(z.get_json("mode").unwrap(), "\"peer\"");
        assert_eq!(
            z.get_json("connect/endpoints").unwrap(),
            "[\"tcp/127.0.0.1:7449\"]"
        );
        assert_eq!(
            z.get_json("listen/endpoints").unwrap(),
            "[\"tcp/127.0.0.1:0\"]"
        );
        assert_eq!(z.get_json("scouting/multicast/enabled").unwrap(), "true");
        c.zenoh_config = Some("/nonexistent/zenoh.json5".into());
        c.multicast_scouting = false;
        let e = zenoh_config(&c, Role::Hub).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/zenoh.json5"), "{e}");
    }
    #[test]
    fn tls_endpoints_need_the_certificates_and_exclude_zenoh_config() {
        let e = parse("mode = \"client\"\nconnect = [\"tls/10.0.0.5:7447\"]").unwrap_err();
        assert!(e.contains("bus.connect") && e.contains("[bus.tls]"), "{e}");
        let tls = "[tls]\nroot_ca = \"ca.pem\"\ncertificate = \"n.pem\"\nprivate_key = \"n.key\"\n";
        let c = parse(&format!(
            "mode = \"client\"\nconnect = [\"tls/10.0.0.5:7447\"]\n{tls}"
        ))
        .unwrap();
        assert_eq!(c.tls.as_ref().unwrap().root_ca, Path::new("ca.pem"));
        let e = parse(&format!("zenoh_config = \"z.json5\"\n{tls}")).unwrap_err();
        assert!(e.contains("bus.tls") && e.contains("zenoh_config"), "{e}");
        let e = parse("[tls]\nroot_ca = \"ca.pem\"\ncertificate = \"n.pem\"\n").unwrap_err();
        assert!(e.contains("private_key"), "{e}");
    }

    #[cfg(feature = "bus")]
    #[test]
    fn bus_tls_sets_zenohs_mutual_tls_keys_and_names_a_missing_file() {
        let dir = std::env::temp_dir().join(format!("tisph-bus-tls-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = |name: &str| {
            let path = dir.join(name);
            std::fs::write(&path, "-----BEGIN CERTIFICATE-----\n").unwrap();
            path
        };
        let tls = BusTls {
            root_ca: file("ca.pem"),
            certificate: file("node.pem"),
            private_key: file("node.key"),
        };
        let c = BusConfig {
            mode: BusMode::Client,
            connect: vec!["tls/10.0.0.5:7447".into()],
            tls: Some(tls.clone()),
            ..BusConfig::default()
        };
        let z = zenoh_config(&c, Role::Member).unwrap();
        let quoted = |p: &Path| format!("{:?}", p.display().to_string());
        assert_eq!(z.get_json(tls_keys::ROOT_CA).unwrap(), quoted(&tls.root_ca));
        for key in [tls_keys::CONNECT_CERTIFICATE, tls_keys::LISTEN_CERTIFICATE] {
            assert_eq!(z.get_json(key).unwrap(), quoted(&tls.certificate));
        }
        for key in [tls_keys::CONNECT_PRIVATE_KEY, tls_keys::LISTEN_PRIVATE_KEY] {
            assert_eq!(z.get_json(key).unwrap(), quoted(&tls.private_key));
        }
        assert_eq!(z.get_json(tls_keys::ENABLE_MTLS).unwrap(), "true");
        let missing = BusConfig {
            tls: Some(BusTls {
                private_key: dir.join("absent.key"),
                ..tls
            }),
            ..c
        };
        let e = zenoh_config(&missing, Role::Member)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bus.tls.private_key") && e.contains("absent.key"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(feature = "bus")]
    #[test]
    fn the_routers_access_control_lets_each_node_publish_on_its_own_keys_only() {
        let name = |n: &str| NodeName::new(n).unwrap();
        let access = Access {
            body_nodes: vec![name("bodies")],
            controllers: vec![(name("pilot"), name("bodies"))],
        };
        let acl = access.zenoh_acl();
        assert_eq!(acl["default_permission"], "deny");
        let rule = |id: &str| {
            acl["rules"]
                .as_array()
                .unwrap()
                .iter()
                .find(|r| r["id"] == id)
                .unwrap_or_else(|| panic!("no rule {id} in {acl}"))
                .clone()
        };
        let keys = |id: &str| -> Vec<String> {
            serde_json::from_value(rule(id)["key_exprs"].clone()).unwrap()
        };
        assert_eq!(
            keys("publish-fluid"),
            ["step/request", "run_info", "forces", "diagnostics", "frame"]
                .map(|k| format!("tisph/*/{k}"))
        );
        assert_eq!(keys("publish-bodies"), ["tisph/*/step/bodies/bodies"]);
        assert_eq!(keys("publish-pilot"), ["tisph/*/control/bodies"]);
        assert_eq!(keys("alive-recorder"), ["tisph/*/alive/recorder"]);
        assert_eq!(
            rule("publish-bodies")["flows"],
            serde_json::json!(["ingress"])
        );
        // The recorder publishes nothing; everyone may subscribe and receive.
        let policy = |id: &str| {
            acl["policies"]
                .as_array()
                .unwrap()
                .iter()
                .find(|p| p["id"] == id)
                .unwrap()["rules"]
                .clone()
        };
        assert_eq!(
            policy("recorder"),
            serde_json::json!(["subscribe", "receive", "alive-recorder"])
        );
        assert_eq!(
            policy("pilot"),
            serde_json::json!(["subscribe", "receive", "alive-pilot", "publish-pilot"])
        );
        // zenoh takes it as its access_control section.
        let mut z = zenoh::Config::default();
        z.insert_json5("access_control", &acl.to_string()).unwrap();
    }
}
