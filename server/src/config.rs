use aim_mapping::analysis::AnalysisConfig;
use aim_mapping::exploration::SupervisorConfig;
use aim_planners::PlannerConfig;
use serde::{Deserialize, Serialize};

/// `[planner]` settings of `aim planner`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceConfig {
    /// nearest, utility, voronoi, coscan, mtsp, hungarian, a learned
    /// planner: aim or ncm (the shipped models unless `model` is given), or
    /// a search on a classical base: `lookahead-<planner>` (rollouts in the
    /// joint map with the unknown space near the frontiers imagined free) or
    /// `predict-<planner>` (that space as `predictor` predicts it).
    pub planner: String,
    /// Weights (`.safetensors`, with its `.json` next to it) of a learned
    /// planner; empty = the shipped model of `planner`.
    pub model: String,
    /// The occupancy predictor of a `predict-<planner>` search (`aim
    /// predictor train`'s `predictor.safetensors`); empty = the one shipped
    /// in the binary (none in a build without the learned planners).
    pub predictor: String,
    /// A search's rollouts (`lookahead-<planner>`, `predict-<planner>`)
    /// stop this many steps past the decision, plus the drive to the
    /// frontiers its robots try, as `aim eval --rollout-steps` (0: no cap);
    /// unset: the search's own default (no cap). A cap bounds a decision's
    /// time on a large map.
    pub rollout_steps: Option<u64>,
    /// Planning period, milliseconds (real-time mode).
    pub cycle_ms: u64,
    /// Lockstep mode: decide once per `LockstepBarrier` from the sim (on
    /// exactly the data it lists) instead of on a timer.
    pub lockstep: bool,
    /// Every this many joint-map publications one is a full frame.
    pub full_frame_every: u64,
    pub status_period_ms: u64,
    /// Largest number of robots served; more are rejected and counted.
    pub max_robots: usize,
    /// What a peer may make the service hold (`[planner.limits]`).
    pub limits: FleetLimits,
    pub analysis: AnalysisConfig,
    /// Giving up frontiers and overriding goals (the in-process
    /// environment's rule, `EnvConfig::supervisor`).
    pub supervisor: SupervisorConfig,
    pub classical: PlannerConfig,
    /// Simulation only: the world the robots are in, so that
    /// `PlannerStatus.coverage` reports SPEC coverage of the joint map (the
    /// free space reachable from the robots; -1 without it).
    pub ground_truth: Option<aim_sim::WorldSpec>,
    /// The joint map, goals and frontiers for RViz2 and other ROS 2 tools
    /// over rmw_zenoh (off by default).
    pub ros2: crate::Ros2Output,
    /// Record the fleet's wire into this MCAP file (it must not exist yet;
    /// `aim replay` reads it, Foxglove opens it). Done by `aim planner`
    /// beside the service (aim-observe), not by the service loop.
    pub record: Option<std::path::PathBuf>,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self {
            planner: "hungarian".into(),
            model: String::new(),
            predictor: String::new(),
            rollout_steps: None,
            cycle_ms: 500,
            lockstep: false,
            full_frame_every: 10,
            status_period_ms: 1000,
            max_robots: 512,
            limits: FleetLimits::default(),
            analysis: AnalysisConfig::default(),
            supervisor: SupervisorConfig::default(),
            classical: PlannerConfig::default(),
            ground_truth: None,
            ros2: crate::Ros2Output::default(),
            record: None,
        }
    }
}

/// Bounds on what peers can make the planner service hold, and how fast they
/// may send. Every bound is counted when it bites (`rejected.<topic>.<kind>`
/// in `PlannerStatus.counters`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FleetLimits {
    /// Robots heard from (pose or map) whose liveliness token has not been
    /// seen yet, at most (their data is refused beyond that, as
    /// `no_liveliness`); a robot's token always gets it a table slot, evicting
    /// such a pending entry (or a robot whose token is gone) if the table is
    /// full. Pending robots never get goals. Lockstep mode (a simulation that
    /// waits for every message it listed) has no pending limit.
    pub max_pending_robots: usize,
    /// A pending robot whose token does not appear within this time is
    /// forgotten, milliseconds.
    pub pending_ttl_ms: u64,
    /// Messages per second each robot may send per topic (pose, map), with
    /// bursts of `burst_msgs`; more are dropped (`rate_limited`). 0: no limit.
    /// Lockstep mode, where the sim sets the pace, is never limited.
    pub msgs_per_sec_per_robot: f64,
    pub burst_msgs: f64,
    /// Trajectory points kept per robot (the oldest are dropped).
    pub max_trajectory_points: usize,
    /// Events queued between the transport's callbacks and the service loop;
    /// when full the callbacks wait (backpressure, nothing dropped).
    pub event_queue: usize,
}

impl Default for FleetLimits {
    fn default() -> Self {
        Self {
            max_pending_robots: 64,
            pending_ttl_ms: 10_000,
            msgs_per_sec_per_robot: 500.0,
            burst_msgs: 1000.0,
            max_trajectory_points: 100_000,
            event_queue: 8192,
        }
    }
}

/// The whole `aim planner` config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerProcessConfig {
    pub fleet: String,
    pub transport: aim_transport::TransportConfig,
    pub planner: ServiceConfig,
    /// The live view (`[viewer]`).
    pub viewer: ViewerConfig,
}

/// `[viewer]`: the planner serves Foxglove's WebSocket protocol (the joint
/// map, robots, trails, goals, frontier clusters and every wire message).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewerConfig {
    /// `host:port` to serve on, e.g. `127.0.0.1:8765`; unset: no live view.
    pub listen: Option<String>,
}

impl Default for PlannerProcessConfig {
    fn default() -> Self {
        Self {
            fleet: "fleet".into(),
            transport: aim_transport::TransportConfig::default(),
            planner: ServiceConfig::default(),
            viewer: ViewerConfig::default(),
        }
    }
}
