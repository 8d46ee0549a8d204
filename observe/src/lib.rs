//! Watching, recording and replaying a fleet.
//!
//! An [`Observer`] is a fleet participant: it subscribes to every key under
//! `aim/<fleet>/**` (and the fleet's liveliness tokens) on any transport and
//! feeds a Foxglove [`foxglove::Context`]. Every wire message goes to a raw
//! channel named by its key, as its exact `aim.v1` bytes with the protobuf
//! schema ([`aim_proto::FILE_DESCRIPTOR_SET`]); [`scene::FleetScene`] derives
//! channels in Foxglove's own schemas from them (the joint map as a
//! `foxglove.Grid`, robots, trails, goals and frontier clusters as a
//! `foxglove.SceneUpdate`), so Foxglove's 3D panel draws a run without a
//! custom layout. The context's sinks are the live view (Foxglove's
//! WebSocket protocol, [`ObserverOptions::listen`]) and a recording (MCAP,
//! [`ObserverOptions::record`]).
//!
//! [`replay`] reads a recording back: a summary of what is in it, and every
//! wire message republished on its key with its original timing.

mod error;
mod observer;
pub mod replay;
pub mod scene;

pub use error::ObserveError;
pub use observer::{Observer, ObserverOptions, ObserverReport, DERIVED_TOPICS};

/// MCAP message encoding of the wire's channels.
pub const PROTOBUF: &str = "protobuf";
/// MCAP message encoding of liveliness channels (`{"alive": true}`).
pub const LIVELINESS_ENCODING: &str = "json";
