use std::path::PathBuf;

/// Why observing, recording or replaying failed.
#[derive(Debug, thiserror::Error)]
pub enum ObserveError {
    #[error("transport: {0}")]
    Transport(#[from] aim_transport::TransportError),
    #[error("foxglove: {0}")]
    Foxglove(#[from] foxglove::FoxgloveError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} already exists; record into a new file")]
    Exists { path: PathBuf },
    #[error("viewer listen address {0:?}: expected host:port, e.g. 127.0.0.1:8765")]
    Listen(String),
    #[error("{path}: not an MCAP file ({reason})")]
    NotMcap { path: PathBuf, reason: String },
    #[error("{path}: {reason}")]
    Recording { path: PathBuf, reason: String },
}
