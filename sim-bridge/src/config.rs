//! The `aim sim` config file and the simulated backend's `[backend]` table
//! of `aim agent`.

use aim_agent::AgentConfig;
use aim_proto::RobotId;
use aim_sim::{SensorConfig, WorldSpec};
use serde::{Deserialize, Serialize};

use crate::lockstep::LockstepConfig;

/// How simulated time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SimMode {
    /// Every agent ticks at `rate_hz`; the planner plans on its own timer.
    #[default]
    RealTime,
    /// Deterministic: at each planning boundary the world publishes a
    /// `LockstepBarrier` and waits for the planner's answer; horizons end as
    /// in the in-process environment (arrival, stuck, `horizon_steps`). Needs
    /// `lockstep = true` on the planner.
    Lockstep,
}

/// What the simulated robots are to the fleet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SimInterface {
    /// Each robot is driven by a real agent in this process (the fleet's
    /// own wire).
    #[default]
    Agents,
    /// Each robot is a ROS 2 robot over rmw_zenoh (scan, tf, odom, map out;
    /// cmd_vel and Nav2 goals in, `[sim.ros2]`), for `aim agent` processes
    /// with `[backend] kind = "ros2"` to join to the fleet.
    Ros2,
}

/// `[sim]` settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    pub robots: usize,
    /// Agent ticks per second (every robot acts once per tick).
    pub rate_hz: f64,
    /// Seed of the start positions and sensor noise.
    pub seed: u64,
    /// Robot ids are `<prefix><index>`.
    pub robot_prefix: String,
    pub sensor: SensorConfig,
    pub agent: AgentConfig,
    pub mode: SimMode,
    pub lockstep: LockstepConfig,
    pub interface: SimInterface,
    pub ros2: crate::ros2::Ros2Interface,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            robots: 3,
            rate_hz: 20.0,
            seed: 0,
            robot_prefix: "robot".into(),
            sensor: SensorConfig::default(),
            agent: AgentConfig::default(),
            mode: SimMode::RealTime,
            lockstep: LockstepConfig::default(),
            interface: SimInterface::Agents,
            ros2: crate::ros2::Ros2Interface::default(),
        }
    }
}

impl BridgeConfig {
    /// `<robot_prefix>0 .. <robot_prefix>N-1`.
    pub fn robot_ids(&self) -> Result<Vec<RobotId>, aim_proto::WireError> {
        (0..self.robots)
            .map(|i| RobotId::new(format!("{}{i}", self.robot_prefix)))
            .collect()
    }
}

/// The whole `aim sim` config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SimProcessConfig {
    pub fleet: String,
    pub transport: aim_transport::TransportConfig,
    pub world: WorldSpec,
    pub sim: BridgeConfig,
}

/// `aim agent`'s `[backend]` table for `kind = "sim"`: a simulated robot in
/// `world` (its start sampled with `sim.seed`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SimBackendConfig {
    pub world: WorldSpec,
    pub sim: BridgeConfig,
}
