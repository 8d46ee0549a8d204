//! The `aim.v1` wire contract.
//!
//! [`pb`] holds the prost types generated from `proto/aim/v1/aim.proto` (the
//! contract itself; other languages generate from the same file). [`validate`]
//! turns received bytes into domain types, rejecting bad input with a typed
//! [`WireError`]; [`encode`] builds messages from domain types; [`keys`] names the
//! key expressions.

pub mod cells;
pub mod encode;
pub mod error;
pub mod fuzz;
pub mod keys;
pub mod robot_id;
pub mod validate;

/// Generated protobuf types of package `aim.v1`.
#[allow(clippy::all, missing_docs)]
pub mod pb {
    include!(concat!(env!("OUT_DIR"), "/aim.v1.rs"));
}

/// The `FileDescriptorSet` of `proto/aim/v1/aim.proto` (protobuf binary, as
/// protox compiled it): the schema of every `aim.v1` message in a recording.
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/aim.v1.fds.bin"));

pub use error::WireError;
pub use robot_id::RobotId;
pub use validate::{Barrier, GoalSet, MapDelta, PoseSample, RobotGoal, WireLimits};

/// Nanoseconds since the UNIX epoch, now.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
