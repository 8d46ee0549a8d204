//! `aim sim`: N simulated robots, each driven by a real [`aim_agent::Agent`]
//! over the configured transport, in real time (a fixed tick rate) or in
//! lockstep (the world waits for the planner at every planning boundary,
//! and a run is step-for-step the in-process environment's episode); or,
//! with `[sim] interface = "ros2"` ([`ros2`]), N simulated ROS 2 robots over
//! rmw_zenoh for `aim agent`s with the ROS 2 backend to join.
//!
//! [`backend`] is one simulated robot as an agent's `RobotBackend`;
//! [`realtime`] and [`lockstep`] are the two ways simulated time advances;
//! [`config`] is the `aim sim` file and the `[backend]` table of a simulated
//! `aim agent`. The simulator itself (`aim-sim`) knows nothing of the wire.

pub mod backend;
pub mod config;
pub mod lockstep;
pub mod realtime;
pub mod ros2;

pub use aim_sim::WorldSpec;
pub use backend::SimBackend;
pub use config::{BridgeConfig, SimBackendConfig, SimInterface, SimMode, SimProcessConfig};
pub use lockstep::{run_lockstep, LockstepConfig, LockstepReport};
pub use realtime::{run, run_robots};
