//! Swappable transports behind one small API.
//!
//! A [`Transport`] publishes bytes on a key, subscribes to a key pattern (`*` is
//! one chunk, `**` any number), declares liveliness tokens and watches them,
//! and (Zenoh only) answers and sends queries.
//! Three backends, chosen by [`TransportConfig`]:
//!
//! * `zenoh`: Zenoh in peer or client mode over tcp/udp/quic (`tls/` is
//!   refused: Zenoh's TLS-over-TCP link is unsound, zenoh#2557);
//! * `zenoh-shm`: Zenoh with large payloads written into a shared-memory provider
//!   buffer, travelling zero-copy between processes on one host;
//! * `iceoryx2`: same-host zero-copy IPC; liveliness tokens are iceoryx2 nodes,
//!   so a killed process's tokens disappear as soon as its node is seen dead
//!   (cargo feature `iceoryx2`, on by default).
//!
//! Received payloads are handed to a callback as `&[u8]` borrowed from transport
//! memory (shared memory for the zero-copy backends): decode there, keep the
//! result, never the slice.

mod api;
pub mod bench;
mod config;
mod error;
#[cfg(feature = "iceoryx2")]
mod iceoryx2_backend;
pub mod keyexpr;
mod writebuf;
mod zenoh_backend;

pub use api::{
    LivelinessEvent, LivelinessHandler, Publisher, Query, QueryHandler, Reply, Sample,
    SampleHandler, Subscription, Token, Transport,
};
pub use config::{
    Iceoryx2Config, TlsFiles, TransportConfig, TransportKind, UserPassword, ZenohConfig, ZenohMode,
};
pub use error::TransportError;
#[cfg(feature = "iceoryx2")]
pub use iceoryx2_backend::{
    remove_prefix as remove_iceoryx2_prefix, PrefixRemoval as Iceoryx2PrefixRemoval,
    PrivatePrefix as Iceoryx2PrivatePrefix,
};
pub use writebuf::WriteBuf;

use std::sync::Arc;

/// Opens the transport described by `config`.
pub fn open(config: &TransportConfig) -> Result<Arc<dyn Transport>, TransportError> {
    match config.kind {
        TransportKind::Zenoh => Ok(Arc::new(zenoh_backend::ZenohTransport::open(
            &config.zenoh,
            false,
        )?)),
        TransportKind::ZenohShm => Ok(Arc::new(zenoh_backend::ZenohTransport::open(
            &config.zenoh,
            true,
        )?)),
        #[cfg(feature = "iceoryx2")]
        TransportKind::Iceoryx2 => Ok(Arc::new(iceoryx2_backend::Iceoryx2Transport::open(
            &config.iceoryx2,
        )?)),
        #[cfg(not(feature = "iceoryx2"))]
        TransportKind::Iceoryx2 => Err(TransportError::NotBuilt {
            kind: "iceoryx2",
            feature: "iceoryx2",
        }),
    }
}
