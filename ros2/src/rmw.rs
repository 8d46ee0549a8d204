//! rmw_zenoh's wire conventions (ros2/rmw_zenoh `docs/design.md` and
//! `rmw_zenoh_cpp/src/detail/`, Jazzy and Humble releases), so a process
//! that speaks Zenoh is a ROS 2 node without ROS:
//!
//! - data keys `<domain>/<topic without its outer slashes>/<dds type>/<type
//!   hash>`, the hash `RIHS01_<sha256>` on Jazzy and `TypeHashNotSupported`
//!   on Humble (so the two never match each other);
//! - an attachment on every sample (subscribers drop samples without one):
//!   sequence number, source timestamp and the publisher's GID, in the binary
//!   layout of current releases or the string-keyed one of Jazzy up to 0.2.3
//!   and Humble up to 0.1.1 (both read; one chosen for writing);
//! - graph tokens `@ros2_lv/...` that make nodes, publishers and
//!   subscriptions show up in `ros2 node list` and `ros2 topic list`.

use crate::Distro;

/// The RIHS01 hashes (Jazzy) of the types this crate speaks, as the type
/// description files of a Jazzy install give them.
const TYPE_HASHES: [(&str, &str); 8] = [
    (
        "std_msgs/msg/String",
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    ),
    (
        "sensor_msgs/msg/LaserScan",
        "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828",
    ),
    (
        "tf2_msgs/msg/TFMessage",
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    ),
    (
        "nav_msgs/msg/Odometry",
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    ),
    (
        "nav_msgs/msg/OccupancyGrid",
        "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
    ),
    (
        "geometry_msgs/msg/PoseStamped",
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    ),
    (
        "geometry_msgs/msg/Twist",
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    ),
    (
        "visualization_msgs/msg/MarkerArray",
        "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
    ),
];

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RmwError {
    #[error("{0:?} is not a ROS 2 name: [A-Za-z0-9_] segments separated by '/', not starting with a digit")]
    Name(String),
    #[error("no type hash is known for {0}")]
    UnknownType(String),
    #[error("attachment of {0} bytes is neither rmw_zenoh layout")]
    Attachment(usize),
}

/// Checks a ROS 2 name (a topic, namespace or node name): segments of
/// `[A-Za-z0-9_]`, none empty or starting with a digit, `/` between them; a
/// leading `/` is allowed (a `~` or `{}` substitution is not: give the
/// expanded name).
pub fn check_name(name: &str) -> Result<(), RmwError> {
    let bad = || RmwError::Name(name.to_owned());
    let body = name.strip_prefix('/').unwrap_or(name);
    if body.is_empty() {
        return Err(bad());
    }
    for seg in body.split('/') {
        let ok = !seg.is_empty()
            && !seg.starts_with(|c: char| c.is_ascii_digit())
            && seg.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && !seg.contains("__");
        if !ok {
            return Err(bad());
        }
    }
    Ok(())
}

/// A topic's fully qualified name: `topic` inside `namespace` unless it is
/// absolute. `("/robot1", "scan")` -> `/robot1/scan`.
pub fn qualified(namespace: &str, topic: &str) -> Result<String, RmwError> {
    check_name(topic)?;
    if topic.starts_with('/') {
        return Ok(topic.to_owned());
    }
    let ns = namespace.trim_end_matches('/');
    if !ns.is_empty() && ns != "/" {
        check_name(ns)?;
    }
    let ns = if ns.starts_with('/') || ns.is_empty() {
        ns.to_owned()
    } else {
        format!("/{ns}")
    };
    Ok(format!("{ns}/{topic}"))
}

/// `sensor_msgs/msg/LaserScan` -> `sensor_msgs::msg::dds_::LaserScan_`.
pub fn dds_type(type_name: &str) -> String {
    match type_name.rsplit_once('/') {
        Some((pkg, name)) => format!("{}::dds_::{name}_", pkg.replace('/', "::")),
        None => format!("{type_name}_"),
    }
}

/// The type hash field of keys and tokens for `distro`.
pub fn type_hash(type_name: &str, distro: Distro) -> Result<&'static str, RmwError> {
    match distro {
        Distro::Humble => Ok("TypeHashNotSupported"),
        Distro::Jazzy => TYPE_HASHES
            .iter()
            .find(|(t, _)| *t == type_name)
            .map(|(_, h)| *h)
            .ok_or_else(|| RmwError::UnknownType(type_name.to_owned())),
    }
}

/// The data key of a fully qualified topic.
pub fn data_key(
    domain: u32,
    fq_topic: &str,
    type_name: &str,
    distro: Distro,
) -> Result<String, RmwError> {
    check_name(fq_topic)?;
    Ok(format!(
        "{domain}/{}/{}/{}",
        fq_topic.trim_matches('/'),
        dds_type(type_name),
        type_hash(type_name, distro)?
    ))
}

/// The key a subscriber uses to hear a topic from either distribution.
pub fn data_pattern(domain: u32, fq_topic: &str, type_name: &str) -> Result<String, RmwError> {
    check_name(fq_topic)?;
    Ok(format!(
        "{domain}/{}/{}/*",
        fq_topic.trim_matches('/'),
        dds_type(type_name)
    ))
}

/// QoS as far as the graph token tells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub reliable: bool,
    pub transient_local: bool,
    /// KEEP_LAST depth.
    pub depth: u32,
}

impl Qos {
    /// rclcpp's default: reliable, volatile, keep last 10.
    pub const DEFAULT: Self = Self {
        reliable: true,
        transient_local: false,
        depth: 10,
    };
    /// SensorDataQoS: best effort, volatile, keep last 5.
    pub const SENSOR_DATA: Self = Self {
        reliable: false,
        transient_local: false,
        depth: 5,
    };
    /// A latched topic (`/map`, `/tf_static`): reliable, transient local,
    /// keep last 1.
    pub const LATCHED: Self = Self {
        reliable: true,
        transient_local: true,
        depth: 1,
    };

    /// rmw_zenoh's token form: `rel:dur:hist,depth:deadline:lifespan:liveliness`,
    /// each part empty where it is rmw_zenoh's default (reliable, volatile,
    /// keep last 42, infinite durations, automatic liveliness).
    pub fn token(&self) -> String {
        let rel = if self.reliable { "" } else { "2" };
        let dur = if self.transient_local { "1" } else { "" };
        let depth = if self.depth == 42 {
            String::new()
        } else {
            self.depth.to_string()
        };
        format!("{rel}:{dur}:,{depth}:,:,:,,")
    }
}

/// `/` -> `%` (names inside graph tokens); an empty name is `%`.
fn mangle(name: &str) -> String {
    if name.is_empty() {
        "%".into()
    } else {
        name.replace('/', "%")
    }
}

/// What a graph token announces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    Publisher,
    Subscription,
}

/// A node's identity in the graph: domain, the Zenoh session's id, the node
/// id and its namespace and name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Node {
    pub domain: u32,
    pub zid: String,
    pub id: u64,
    /// `/` for none, or e.g. `/robot1`.
    pub namespace: String,
    pub name: String,
}

impl Node {
    pub fn new(
        domain: u32,
        zid: &str,
        id: u64,
        namespace: &str,
        name: &str,
    ) -> Result<Self, RmwError> {
        check_name(name)?;
        if name.contains('/') {
            return Err(RmwError::Name(name.to_owned()));
        }
        if namespace != "/" && !namespace.is_empty() {
            check_name(namespace)?;
        }
        Ok(Self {
            domain,
            zid: zid.to_owned(),
            id,
            namespace: if namespace.is_empty() {
                "/".into()
            } else {
                namespace.to_owned()
            },
            name: name.to_owned(),
        })
    }

    fn prefix(&self, entity_id: u64, kind: &str) -> String {
        format!(
            "@ros2_lv/{}/{}/{}/{entity_id}/{kind}/%/{}/{}",
            self.domain,
            self.zid,
            self.id,
            mangle(&self.namespace),
            mangle(&self.name)
        )
    }

    /// The node's own token.
    pub fn token(&self) -> String {
        self.prefix(self.id, "NN")
    }

    /// The token of a publisher or subscription of this node.
    pub fn entity_token(
        &self,
        entity_id: u64,
        kind: EntityKind,
        fq_topic: &str,
        type_name: &str,
        distro: Distro,
        qos: Qos,
    ) -> Result<String, RmwError> {
        check_name(fq_topic)?;
        let kind = match kind {
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
        };
        Ok(format!(
            "{}/{}/{}/{}/{}",
            self.prefix(entity_id, kind),
            mangle(fq_topic),
            dds_type(type_name),
            mangle(type_hash(type_name, distro)?),
            qos.token()
        ))
    }
}

/// An entity's GID: XXH3-128 of its graph token, the low 64 bits then the
/// high 64 bits, little endian.
pub fn gid(token: &str) -> [u8; 16] {
    let h = xxhash_rust::xxh3::xxh3_128(token.as_bytes());
    let mut out = [0u8; 16];
    out[..8].copy_from_slice(&(h as u64).to_le_bytes());
    out[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
    out
}

/// Which attachment layout to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AttachmentFormat {
    /// Jazzy >= 0.2.4 (apt: 0.2.5), Humble >= 0.1.2, Rolling >= 0.6.0:
    /// i64 seq, i64 timestamp, length byte 16, 16-byte GID (33 bytes).
    #[default]
    Binary,
    /// Jazzy 0.2.0-0.2.3, Humble 0.1.0-0.1.1: the same fields, each after a
    /// LEB128-length key string (77 bytes).
    Keyed,
}

impl AttachmentFormat {
    /// `binary` or `keyed`, as configs name it.
    pub fn from_name(name: &str) -> Result<Self, String> {
        match name {
            "binary" => Ok(Self::Binary),
            "keyed" => Ok(Self::Keyed),
            a => Err(format!("{a:?} is not \"binary\" or \"keyed\"")),
        }
    }
}

/// rmw_zenoh's per-sample attachment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// Per publisher, from 1.
    pub sequence_number: i64,
    /// Nanoseconds since the UNIX epoch.
    pub source_timestamp_ns: i64,
    pub gid: [u8; 16],
}

const KEYS: [&str; 3] = ["sequence_number", "source_timestamp", "source_gid"];

impl Attachment {
    pub fn encode(&self, format: AttachmentFormat) -> Vec<u8> {
        let mut out = Vec::with_capacity(77);
        let key = |out: &mut Vec<u8>, k: &str| {
            if format == AttachmentFormat::Keyed {
                out.push(k.len() as u8);
                out.extend_from_slice(k.as_bytes());
            }
        };
        key(&mut out, KEYS[0]);
        out.extend_from_slice(&self.sequence_number.to_le_bytes());
        key(&mut out, KEYS[1]);
        out.extend_from_slice(&self.source_timestamp_ns.to_le_bytes());
        key(&mut out, KEYS[2]);
        out.push(16);
        out.extend_from_slice(&self.gid);
        out
    }

    /// Reads either layout.
    pub fn decode(bytes: &[u8]) -> Result<Self, RmwError> {
        let bad = || RmwError::Attachment(bytes.len());
        let mut rest = bytes;
        let keyed = bytes.first() == Some(&(KEYS[0].len() as u8))
            && bytes.get(1..1 + KEYS[0].len()) == Some(KEYS[0].as_bytes());
        let mut take = |n: usize| -> Result<&[u8], RmwError> {
            if rest.len() < n {
                return Err(bad());
            }
            let (a, b) = rest.split_at(n);
            rest = b;
            Ok(a)
        };
        let mut field = |k: &str, n: usize| -> Result<Vec<u8>, RmwError> {
            if keyed {
                let len = take(1)?[0] as usize;
                if take(len)? != k.as_bytes() {
                    return Err(bad());
                }
            }
            Ok(take(n)?.to_vec())
        };
        let i64_of = |b: Vec<u8>| -> i64 {
            let mut a = [0u8; 8];
            a.copy_from_slice(&b);
            i64::from_le_bytes(a)
        };
        let sequence_number = i64_of(field(KEYS[0], 8)?);
        let source_timestamp_ns = i64_of(field(KEYS[1], 8)?);
        let g = field(KEYS[2], 17)?;
        if g[0] != 16 {
            return Err(bad());
        }
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&g[1..]);
        Ok(Self {
            sequence_number,
            source_timestamp_ns,
            gid,
        })
    }
}
