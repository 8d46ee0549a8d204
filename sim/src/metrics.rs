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
    /// Where the robots' footprint can go on the ground truth (robot-centre
    /// cells connected to the starts), m².
    pub reachable_m2: f64,
    /// Explored fraction of that reachable area, at the end.
    pub reachable_coverage: f64,
    /// Goals replaced by the robot's nearest reachable frontier.
    pub goal_overrides: u64,
    /// Frontier cells given up (tried and not observable or not reachable).
    pub given_up_cells: u64,
    /// Coverage after every step (index = step − 1).
    pub coverage_curve: Vec<f64>,
}

/// SPEC coverage, the one definition: explorable cells that are free in the
/// map (`is_free(index)`), over all explorable cells (1 when nothing is
/// explorable). The environment keeps the same count incrementally; the
/// lockstep bridge (on the fusion of the agents' maps) and the demo (on the
/// planner's joint map) call this.
pub fn coverage(
    explorable: &[bool],
    explorable_cells: usize,
    is_free: impl Fn(usize) -> bool,
) -> f64 {
    if explorable_cells == 0 {
        return 1.0;
    }
    explored_cells(explorable, is_free) as f64 / explorable_cells as f64
}

/// [`coverage`]'s numerator: explorable cells that are free in the map.
pub fn explored_cells(explorable: &[bool], is_free: impl Fn(usize) -> bool) -> usize {
    explorable
        .iter()
        .enumerate()
        .filter(|&(i, &e)| e && is_free(i))
        .count()
}

/// [`coverage`] of one map.
pub fn map_coverage(
    explorable: &[bool],
    explorable_cells: usize,
    map: &aim_mapping::OccupancyGrid,
) -> f64 {
    let cells = map.cells();
    coverage(explorable, explorable_cells, |i| {
        cells[i] == aim_mapping::CellState::Free
    })
}
