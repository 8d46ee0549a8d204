//! Nearest frontier (greedy): each robot independently drives to the frontier
//! cluster with the shortest geodesic distance. The classic frontier-based
//! exploration of Yamauchi (1997, 1998), as in the paper's Table II.

use crate::{Decision, Planner, PlannerConfig, PlannerView};

pub struct Nearest {}

impl Nearest {
    pub fn new(_config: PlannerConfig) -> Self {
        Self {}
    }
}

impl Planner for Nearest {
    fn name(&self) -> &str {
        "nearest"
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        let decision: Decision = (0..view.robot_count())
            .map(|r| {
                view.nearest_reachable(r, |_| true)
                    .map_or(view.hold(r), |c| view.goal_for(c))
            })
            .collect();
        decision
    }

    fn reset(&mut self) {}
}
