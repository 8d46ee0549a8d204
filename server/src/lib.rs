//! The planner service (`aim planner`).
//!
//! Discovers agents through liveliness, validates every pose and map update
//! (bad ones are dropped and counted), fuses the joint map, and every planning
//! cycle runs the configured planner and publishes one goal per robot. It
//! publishes the joint map as region updates with periodic full frames, and a
//! status with fleet figures (coverage too when given the ground truth), decision latency and counters. A
//! robot whose liveliness disappears is dropped and the rest are reassigned at
//! the next cycle.

mod config;
mod control;
mod counters;
mod coverage;
mod decide;
mod error;
mod events;
mod fleet;
mod lockstep;
mod publish;
mod ros2;
mod service;

pub use config::{FleetLimits, PlannerProcessConfig, ServiceConfig, ViewerConfig};
pub use control::HOME_TOLERANCE_M;
pub use counters::{Counters, Topic, WireCounters};
pub use error::ServiceError;
pub use ros2::Ros2Output;
pub use service::{run, ServiceReport, LATENCY_WINDOW};
