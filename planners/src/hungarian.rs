//! Optimal assignment: robots to frontier clusters minimising the summed
//! geodesic distance, solved exactly by the Hungarian method (Kuhn 1955,
//! Munkres 1957; the `pathfinding` crate's Kuhn-Munkres). With fewer clusters
//! than robots, clusters are shared.

use crate::{assign_min_cost, Decision, Planner, PlannerConfig, PlannerView};

pub struct Hungarian {}

impl Hungarian {
    pub fn new(_config: PlannerConfig) -> Self {
        Self {}
    }
}

impl Planner for Hungarian {
    fn name(&self) -> &str {
        "hungarian"
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        let candidates = view.reachable_clusters();
        let costs = view.distances_to(&candidates);
        let decision: Decision = assign_min_cost(&costs)
            .into_iter()
            .enumerate()
            .map(|(r, col)| col.map_or(view.hold(r), |k| view.goal_for(candidates[k])))
            .collect();
        decision
    }

    fn reset(&mut self) {}
}
