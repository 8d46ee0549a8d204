//! The AIM goal-assignment policy (the paper's section IV) in candle.
//!
//! - [`features`]: the 5-channel map raster, graph nodes and distances of one
//!   decision, built from a [`aim_planners::PlannerView`].
//! - [`nets`]: SCNet, FUNet, the MI network, node encoder, self and cross
//!   graph attention, log-domain Sinkhorn.
//! - [`model::AimNet`]: all of them wired together.
//! - [`planner::AimPlanner`]: the `aim` and `ncm` planners.
//! - [`checkpoint`]: safetensors + JSON metadata.
//! - [`train`]: behaviour cloning, then PPO with the asymmetric critic and the
//!   MI reward.

pub mod bench;
pub mod checkpoint;
pub mod config;
mod error;
pub mod features;
pub mod model;
pub mod nets;
pub mod planner;
pub mod predict;
pub mod registry;
pub mod train;

pub use checkpoint::{ModelMeta, Policy};
pub use config::{NetConfig, NODE_INPUT};
pub use error::PolicyError;
pub use planner::AimPlanner;
pub use registry::{ModelSpec, Registry};
