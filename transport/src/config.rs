//! The `[transport]` section of every process's TOML config.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Which backend carries the messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TransportKind {
    #[default]
    Zenoh,
    ZenohShm,
    Iceoryx2,
}

impl TransportKind {
    pub fn name(self) -> &'static str {
        match self {
            TransportKind::Zenoh => "zenoh",
            TransportKind::ZenohShm => "zenoh-shm",
            TransportKind::Iceoryx2 => "iceoryx2",
        }
    }
}

impl std::str::FromStr for TransportKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "zenoh" => Ok(TransportKind::Zenoh),
            "zenoh-shm" => Ok(TransportKind::ZenohShm),
            "iceoryx2" => Ok(TransportKind::Iceoryx2),
            other => Err(format!(
                "unknown transport {other:?} (expected zenoh, zenoh-shm or iceoryx2)"
            )),
        }
    }
}

/// `[transport]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TransportConfig {
    pub kind: TransportKind,
    pub zenoh: ZenohConfig,
    pub iceoryx2: Iceoryx2Config,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ZenohMode {
    #[default]
    Peer,
    Client,
    /// Routes for clients and peers (`aim router`).
    Router,
}

/// `[transport.zenoh]`, used by `zenoh` and `zenoh-shm`.
///
/// Zenoh's own settings stay in Zenoh's json5 format: `config_file` and
/// `config_json5` are loaded with Zenoh's loader (file first, then the inline
/// text inserted key by key is not needed: the inline text is a whole config).
/// The fields below are applied on top of that, and only when set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// A Zenoh json5 config file; empty for none.
    pub config_file: Option<PathBuf>,
    /// An inline Zenoh json5 config; used when no file is given.
    pub config_json5: Option<String>,
    /// `peer` or `client`; overrides the json5 `mode` when set.
    pub mode: Option<ZenohMode>,
    /// Endpoints to connect to, e.g. `tcp/192.168.1.10:7447`, `quic/...`
    /// (`tls/` is refused, see `tls`).
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// Multicast scouting (off unless asked for).
    pub multicast_scouting: bool,
    /// Size of the shared-memory pool of a `zenoh-shm` publisher process, bytes.
    pub shm_pool_bytes: usize,
    /// Payloads from this size up go through shared memory (`zenoh-shm`).
    pub shm_threshold_bytes: usize,
    /// Send every message at once instead of batching small ones (lower latency,
    /// lower small-message throughput).
    pub express: bool,
    /// Largest message Zenoh reassembles from a link, bytes; bigger ones are
    /// dropped before they reach the application (Zenoh's own default is
    /// 1 GiB). 0 leaves Zenoh's setting.
    pub max_message_bytes: usize,
    /// Most unicast sessions (peers or clients) this process accepts; 0
    /// leaves Zenoh's setting (1000).
    pub max_sessions: usize,
    /// A client waits for its router at start, retrying, instead of failing
    /// when it is not up yet (processes start in any order; peers always
    /// retry in the background). Zenoh's own default for a client is to fail.
    pub retry_connect: bool,
    /// Mutual TLS (`[transport.zenoh.tls]`): this process's certificate and
    /// the fleet CA; use `quic/` endpoints (TLS 1.3 inside QUIC). Peers
    /// without a certificate from the CA cannot connect. With TLS and no
    /// `listen` endpoints a peer listens on `quic/[::]:0` (Zenoh's default
    /// would be plain TCP). `tls/` endpoints are refused: Zenoh's TLS-over-TCP
    /// link is unsound (eclipse-zenoh/zenoh#2557).
    pub tls: Option<TlsFiles>,
    /// A Zenoh `access_control` object (json5; `aim certs` writes one per
    /// fleet): who may publish and declare what, by certificate common name
    /// or user name.
    pub access_control_file: Option<PathBuf>,
    /// Zenoh user/password authentication (`[transport.zenoh.usrpwd]`), the
    /// alternative to mutual TLS for fleets behind a router: the router
    /// checks who connects and enforces the access control by user name.
    pub usrpwd: Option<UserPassword>,
}

/// `[transport.zenoh.usrpwd]`. Zenoh checks the side that connects, against
/// the dictionary of the side that accepts: clients give `user` and
/// `password_file`, the router a `dictionary_file` (and its own user and
/// password when it connects to other routers). Peers do not learn who the
/// accepting side is, so in peer mode a process cannot insist on the
/// planner's identity this way: secure a peer-to-peer fleet with TLS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct UserPassword {
    /// This process's user name (its identity in the access control).
    pub user: Option<String>,
    /// A file whose first line is the password (`aim certs` writes
    /// `<name>.password`).
    pub password_file: Option<PathBuf>,
    /// `user:password` lines: who may connect (`aim certs` writes
    /// `passwords.txt`).
    pub dictionary_file: Option<PathBuf>,
}

/// `[transport.zenoh.tls]`: PEM files, as `aim certs` writes them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsFiles {
    /// The fleet's certificate authority.
    pub ca: PathBuf,
    /// This process's certificate (its common name is its identity in the
    /// access control) and private key.
    pub cert: PathBuf,
    pub key: PathBuf,
    /// Check that the certificate of a peer this process connects to names
    /// the address it connected to (its subject alternative names).
    #[serde(default = "yes")]
    pub verify_name_on_connect: bool,
}

fn yes() -> bool {
    true
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self {
            config_file: None,
            config_json5: None,
            mode: None,
            connect: Vec::new(),
            listen: Vec::new(),
            multicast_scouting: false,
            shm_pool_bytes: 64 * 1024 * 1024,
            shm_threshold_bytes: 1024,
            express: false,
            max_message_bytes: 32 * 1024 * 1024,
            max_sessions: 0,
            retry_connect: true,
            tls: None,
            access_control_file: None,
            usrpwd: None,
        }
    }
}

/// `[transport.iceoryx2]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Iceoryx2Config {
    /// Prefix of every iceoryx2 file; processes talk only within one prefix
    /// (tests give each run its own).
    pub prefix: String,
    /// Largest payload a publisher may send, bytes.
    pub max_payload_bytes: usize,
    /// Samples queued per subscriber before the publisher waits (no loss).
    pub subscriber_buffer: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    /// How often services and nodes are listed to discover new publishers and
    /// liveliness changes, milliseconds.
    pub discovery_period_ms: u64,
    /// Directory of iceoryx2's service and node files, shared by every
    /// process of the fleet (default: iceoryx2's own, `/tmp/iceoryx2/`).
    /// Where `/tmp` is on disk, a tmpfs directory such as
    /// `/dev/shm/iceoryx2/` makes setting up many ports faster (each port
    /// creates and locks files there).
    pub root_path: Option<String>,
}

impl Default for Iceoryx2Config {
    fn default() -> Self {
        Self {
            prefix: "aim_".into(),
            max_payload_bytes: 8 * 1024 * 1024,
            subscriber_buffer: 64,
            max_publishers: 32,
            max_subscribers: 8,
            max_nodes: 64,
            discovery_period_ms: 100,
            root_path: None,
        }
    }
}

impl TransportConfig {
    /// Two processes on this machine: the first config listens on
    /// `tcp/127.0.0.1:<port>` (Zenoh), the second connects to it; both share
    /// the iceoryx2 service prefix `prefix`. The one loopback setup of
    /// `aim demo`, `aim bench fleet` and `aim bench transport`.
    pub fn loopback_pair(kind: TransportKind, port: u16, prefix: &str) -> (Self, Self) {
        let mut listen = Self {
            kind,
            ..Self::default()
        };
        let endpoint = format!("tcp/127.0.0.1:{port}");
        listen.zenoh.listen = vec![endpoint.clone()];
        listen.iceoryx2.prefix = prefix.to_owned();
        let mut connect = listen.clone();
        connect.zenoh.listen = Vec::new();
        connect.zenoh.connect = vec![endpoint];
        (listen, connect)
    }

    /// A port on 127.0.0.1 that was free a moment ago for both TCP and UDP
    /// (`tcp/` and `quic/` endpoints), and that this process has not been
    /// given before: the kernel may hand a just-closed port out again, and
    /// two tests of one binary asking at once must not both listen on it.
    pub fn free_loopback_port() -> std::io::Result<u16> {
        static GIVEN: std::sync::Mutex<std::collections::BTreeSet<u16>> =
            std::sync::Mutex::new(std::collections::BTreeSet::new());
        let mut given = GIVEN.lock().unwrap_or_else(|e| e.into_inner());
        let mut last = None;
        for _ in 0..64 {
            let tcp = std::net::TcpListener::bind("127.0.0.1:0")?;
            let port = tcp.local_addr()?.port();
            if given.contains(&port) {
                continue;
            }
            match std::net::UdpSocket::bind(("127.0.0.1", port)) {
                Ok(_) => {
                    given.insert(port);
                    return Ok(port);
                }
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or_else(|| std::io::Error::other("no free port")))
    }

    /// Parses a TOML document whose top level is this section's contents.
    pub fn from_toml(text: &str) -> Result<Self, crate::TransportError> {
        toml::from_str(text).map_err(|e| crate::TransportError::Config(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::TransportConfig;

    /// Tests of one binary ask for ports at once: none is given twice.
    #[test]
    fn a_process_is_never_given_one_loopback_port_twice() {
        let threads: Vec<_> = (0..8)
            .map(|_| {
                std::thread::spawn(|| {
                    (0..25)
                        .map(|_| TransportConfig::free_loopback_port().expect("a port"))
                        .collect::<Vec<u16>>()
                })
            })
            .collect();
        let mut ports: Vec<u16> = threads
            .into_iter()
            .flat_map(|t| t.join().expect("thread"))
            .collect();
        let n = ports.len();
        ports.sort_unstable();
        ports.dedup();
        assert_eq!(ports.len(), n, "a port was given twice");
    }
}
