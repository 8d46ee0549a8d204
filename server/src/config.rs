use aim_mapping::analysis::AnalysisConfig;
use aim_mapping::exploration::SupervisorConfig;
use aim_planners::PlannerConfig;
use serde::{Deserialize, Serialize};

/// `[planner]` settings of `aim planner`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceConfig {
    /// nearest, utility, voronoi, coscan, mtsp, hungarian, or a learned
    /// planner: aim or ncm (the shipped models unless `model` is given).
    pub planner: String,
    /// Weights (`.safetensors`, with its `.json` next to it) of a learned
    /// planner; empty = the shipped model of `planner`.
    pub model: String,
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
    pub analysis: AnalysisConfig,
    /// Giving up frontiers and overriding goals (the in-process
    /// environment's rule, `EnvConfig::supervisor`).
    pub supervisor: SupervisorConfig,
    pub classical: PlannerConfig,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self {
            planner: "hungarian".into(),
            model: String::new(),
            cycle_ms: 500,
            lockstep: false,
            full_frame_every: 10,
            status_period_ms: 1000,
            max_robots: 512,
            analysis: AnalysisConfig::default(),
            supervisor: SupervisorConfig::default(),
            classical: PlannerConfig::default(),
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
}

impl Default for PlannerProcessConfig {
    fn default() -> Self {
        Self {
            fleet: "fleet".into(),
            transport: aim_transport::TransportConfig::default(),
            planner: ServiceConfig::default(),
        }
    }
}
