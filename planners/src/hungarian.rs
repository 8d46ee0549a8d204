//! Optimal assignment: robots to frontier clusters minimising the summed
//! geodesic distance, solved exactly by the Hungarian method (Kuhn 1955,
//! Munkres 1957; the `pathfinding` crate's Kuhn-Munkres). With fewer clusters
//! than robots, clusters are shared.

use crate::{assign_min_cost, Blacklist, Decision, Planner, PlannerConfig, PlannerView};

pub struct Hungarian {
    blacklist: Blacklist,
}

impl Hungarian {
    pub fn new(config: PlannerConfig) -> Self {
        Self {
            blacklist: Blacklist::new(&config),
        }
    }
}

impl Planner for Hungarian {
    fn name(&self) -> &'static str {
        "hungarian"
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        self.blacklist.update(view);
        let candidates = self.blacklist.allowed_clusters(view);
        let costs = self.blacklist.distances(view, &candidates);
        let decision: Decision = assign_min_cost(&costs)
            .into_iter()
            .enumerate()
            .map(|(r, col)| col.map_or(view.hold(r), |k| view.goal_for(candidates[k])))
            .collect();
        self.blacklist.record(view, &decision);
        decision
    }

    fn reset(&mut self) {
        self.blacklist.reset();
    }
}
