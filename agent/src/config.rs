use serde::{Deserialize, Serialize};

/// `[agent]` settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// A full frame at least every this many ticks (and when a planner appears).
    pub full_frame_every: u64,
    /// Lethal radius: the robot's centre keeps this far from obstacles and
    /// unknown space (its footprint), metres.
    pub footprint_m: f64,
    /// Paths prefer this clearance; closer cells cost more to cross (a cost,
    /// not a wall), metres.
    pub inflation_m: f64,
    /// The goal counts as reached this close, metres.
    pub goal_tolerance_m: f64,
    /// Replan the path every this many ticks (and whenever the goal changes).
    pub replan_every_ticks: u64,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            full_frame_every: 40,
            footprint_m: aim_mapping::analysis::FOOTPRINT_M,
            inflation_m: aim_mapping::analysis::INFLATION_M,
            goal_tolerance_m: 0.3,
            replan_every_ticks: 5,
        }
    }
}
