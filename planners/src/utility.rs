//! Utility (information gain): each robot takes the frontier cluster with the
//! most unknown area within sensor range of its centre, ignoring distance
//! (the "Utility" baseline of the paper's Table II, after the information-gain
//! exploration of Burgard et al., 2005). Robots choose in turn and skip
//! clusters already taken while others remain.

use aim_mapping::{Cell, CellState};

use crate::{Decision, Planner, PlannerConfig, PlannerView};

pub struct Utility {
    config: PlannerConfig,
}

impl Utility {
    pub fn new(config: PlannerConfig) -> Self {
        Self { config }
    }
}

/// Unknown area within `radius_m` of a cluster centre, in cells.
pub fn information_gain(view: &PlannerView<'_>, cluster: usize, radius_m: f64) -> usize {
    unknown_cells_where(view, cluster, radius_m, |_| true)
}

/// The unknown cells within `radius_m` of a cluster centre that `keep`
/// accepts, in cells (`keep(cell)` is asked only of unknown cells).
pub fn unknown_cells_where(
    view: &PlannerView<'_>,
    cluster: usize,
    radius_m: f64,
    keep: impl Fn(Cell) -> bool,
) -> usize {
    let g = view.joint.geometry();
    let c = view.clusters[cluster].center;
    let r = (radius_m / g.resolution_m).round() as i32;
    let mut count = 0;
    for dy in -r..=r {
        for dx in -r..=r {
            let cell = Cell::new(c.x + dx, c.y + dy);
            if dx * dx + dy * dy <= r * r
                && view.joint.get(cell) == CellState::Unknown
                && keep(cell)
            {
                count += 1;
            }
        }
    }
    count
}

impl Planner for Utility {
    fn name(&self) -> &str {
        "utility"
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        let gains: Vec<usize> = (0..view.clusters.len())
            .map(|c| information_gain(view, c, self.config.sensor_range_m))
            .collect();
        let mut taken = vec![false; view.clusters.len()];
        let mut decision = Vec::with_capacity(view.robot_count());
        for r in 0..view.robot_count() {
            let best = |skip_taken: bool| {
                (0..view.clusters.len())
                    .filter(|&c| view.reachable(r, c) && !(skip_taken && taken[c]))
                    .max_by(|&a, &b| gains[a].cmp(&gains[b]).then(b.cmp(&a)))
            };
            let choice = best(true).or_else(|| best(false));
            if let Some(c) = choice {
                taken[c] = true;
            }
            decision.push(choice.map_or(view.hold(r), |c| view.goal_for(c)));
        }
        decision
    }

    fn reset(&mut self) {}
}
