//! The robot-side agent.
//!
//! Hardware sits behind [`RobotBackend`] (the simulator is one implementation,
//! a ROS 2 robot over rmw_zenoh another). A backend is driven by the agent's
//! discrete actions along its own FMM path, or, when the robot navigates
//! itself (Nav2), by handing it the goal ([`Drive`]).
//! Every [`Agent::tick`] reads the sensor, fuses the scan into the local map,
//! publishes the pose and the changed map region (with periodic full frames),
//! takes in goals and joint-map updates from the planner, and drives one action
//! along the FMM path to its goal with the face-then-forward controller. Without
//! a planner the agent keeps going to its last goal.

mod agent;
mod backend;
mod config;
mod error;
mod frame;
mod inbox;
mod process;

pub use agent::{run_real_time, Agent, AgentCounters, BoundaryAnswer};
pub use backend::{Drive, NavState, Reading, RobotBackend};
pub use config::AgentConfig;
pub use error::AgentError;
pub use frame::{FrameTransform, Framed};
pub use process::{AgentProcessConfig, BackendSpec};
