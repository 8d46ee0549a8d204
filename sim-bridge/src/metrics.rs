//! Episode metrics exactly as SPEC section 3 defines them.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// Environment steps taken (every robot acts once per step).
    pub steps: u64,
    /// Explored free ∩ explorable / explorable, at the end.
    pub coverage: f64,
    /// Step at which coverage first reached 90 % / 95 %, if it did.
    pub t90: Option<u64>,
    pub t95: Option<u64>,
    pub total_distance_m: f64,
    pub distance_per_robot_m: Vec<f64>,
    /// Σ per-robot explored free area / joint explored free area − 1.
    pub overlap_ratio: f64,
    /// The episode ended because no reachable frontier was left.
    pub complete: bool,
    pub explorable_m2: f64,
    /// Coverage after every step (index = step − 1).
    pub coverage_curve: Vec<f64>,
}
