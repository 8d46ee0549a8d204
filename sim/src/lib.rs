//! Simulated hardware and the in-process exploration environment.
//!
//! [`world`] holds a ground-truth floor plan; [`robot`] moves disc robots with the
//! discrete actions of SPEC section 3 and collides them with walls; [`sensor`]
//! produces depth scans; [`sim`] ties them together for many robots,
//! deterministically for a seed; [`env`] is the exploration environment that
//! training and evaluation step one planning horizon at a time. Nothing here
//! touches the wire: driving real agents over a transport is `aim-sim-bridge`.

pub mod belief;
pub mod bench;
pub mod env;
pub mod error;
pub mod horizon;
pub mod metrics;
pub mod render;
pub mod robot;
pub mod sensor;
pub mod sim;
pub mod world;

pub use belief::{
    band_through, imagined_band, world_thresholds, BeyondBand, OccupancyPredictor, RememberLast,
};
pub use env::{check_imagined_horizon, EnvBatch, EnvConfig, ExplorationEnv, StepOutcome};
pub use error::SimError;
pub use horizon::HorizonTracker;
pub use metrics::{coverage, map_coverage, EpisodeMetrics};
pub use robot::{RobotState, NAV_INFLATION_M, ROBOT_RADIUS_M};
pub use sensor::SensorConfig;
pub use sim::Simulator;
pub use world::{World, WorldSpec};
