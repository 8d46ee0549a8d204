//! Nearest frontier (greedy): each robot independently drives to the frontier
//! cluster with the shortest geodesic distance. The classic frontier-based
//! exploration of Yamauchi (1997, 1998), as in the paper's Table II.

use crate::{nearest_allowed, Blacklist, Decision, Planner, PlannerConfig, PlannerView};

pub struct Nearest {
    blacklist: Blacklist,
}

impl Nearest {
    pub fn new(config: PlannerConfig) -> Self {
        Self {
            blacklist: Blacklist::new(&config),
        }
    }
}

impl Planner for Nearest {
    fn name(&self) -> &'static str {
        "nearest"
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        self.blacklist.update(view);
        let decision: Decision = (0..view.robot_count())
            .map(|r| {
                nearest_allowed(view, &self.blacklist, r, |_| true)
                    .map_or(view.hold(r), |c| view.goal_for(c))
            })
            .collect();
        self.blacklist.record(view, &decision);
        decision
    }

    fn reset(&mut self) {
        self.blacklist.reset();
    }
}
