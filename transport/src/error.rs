/// Transport failures.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("invalid transport config: {0}")]
    Config(String),
    #[error("cannot read config {path}: {reason}")]
    ConfigFile { path: String, reason: String },
    #[error("invalid key {key:?}: {reason}")]
    Key { key: String, reason: String },
    #[error("payload of {len} bytes exceeds the configured maximum of {max} bytes")]
    PayloadTooLarge { len: usize, max: usize },
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("zenoh shared memory: {0}")]
    Shm(String),
    #[error("iceoryx2: {0}")]
    Iceoryx2(String),
    #[error("transport {kind:?} is not in this build: rebuild with the cargo feature `{feature}` (on by default), or choose another [transport] kind")]
    NotBuilt {
        kind: &'static str,
        feature: &'static str,
    },
    #[error("endpoint {endpoint:?}: Zenoh's tls/ link is unsound (eclipse-zenoh/zenoh#2557: it reads and writes one TLS stream from two tasks at once, which corrupts memory and aborts the process under traffic both ways); use quic/ instead: the same mutual TLS 1.3, certificates, [transport.zenoh.tls] table and access control")]
    UnsoundEndpoint { endpoint: String },
    #[error("the transport is shut down")]
    Closed,
    #[error("this transport does not support {0}")]
    Unsupported(&'static str),
}
