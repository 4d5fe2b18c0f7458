//! The `[bus]` section of a scene, and (with the `bus` feature) the zenoh
//! session every node binary opens with it.
//!
//! By default the nodes form a zenoh peer network on loopback with multicast
//! scouting off: the hub (the fluid node, the clock of the run) listens on
//! `listen`, the other nodes connect to it at `connect` and listen on
//! `member_listen` (any free loopback port), and zenoh's gossip connects them
//! to each other. To spread the nodes over machines, point them at a zenoh
//! router with `mode = "client"` and `connect`, or hand zenoh a whole
//! configuration file with `zenoh_config` (TLS, access control).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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
    BusError, BusEvent, EventStream, announce, await_nodes, open_session, zenoh_config,
};

#[cfg(feature = "bus")]
mod session {
    use super::{BusConfig, BusConfigError, Role};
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
        let entries = [
            ("mode", "mode", json(&config.mode.name())),
            ("listen", "listen/endpoints", json(&listen)),
            ("connect", "connect/endpoints", json(&connect)),
            (
                "multicast_scouting",
                "scouting/multicast/enabled",
                json(&config.multicast_scouting),
            ),
        ];
        let mut z = zenoh::Config::default();
        for (key, path, value) in entries {
            z.insert_json5(path, &value)
                .map_err(|e| BusError::Rejected {
                    key,
                    value: value.clone(),
                    message: e.to_string(),
                })?;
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
}
