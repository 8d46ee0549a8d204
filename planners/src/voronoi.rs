//! Voronoi: the map is split into geodesic Voronoi cells seeded by the robots (a
//! frontier cluster belongs to the robot with the smallest geodesic distance to
//! it); each robot goes to the nearest cluster in its own cell, or to the nearest
//! cluster at all when its cell has none (Wurm et al., 2008, "Coordinated
//! multi-robot exploration using a segmentation of the environment").

use crate::{nearest_allowed, Blacklist, Decision, Planner, PlannerConfig, PlannerView};

pub struct Voronoi {
    blacklist: Blacklist,
}

impl Voronoi {
    pub fn new(config: PlannerConfig) -> Self {
        Self {
            blacklist: Blacklist::new(&config),
        }
    }
}

/// The robot whose Voronoi cell holds each cluster (ties to the lower robot).
pub fn owners(view: &PlannerView<'_>) -> Vec<Option<usize>> {
    (0..view.clusters.len())
        .map(|c| {
            (0..view.robot_count())
                .filter(|&r| view.distance_m[r][c].is_finite())
                .min_by(|&a, &b| {
                    view.distance_m[a][c]
                        .total_cmp(&view.distance_m[b][c])
                        .then(a.cmp(&b))
                })
        })
        .collect()
}

impl Planner for Voronoi {
    fn name(&self) -> &'static str {
        "voronoi"
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        self.blacklist.update(view);
        let owner = owners(view);
        let decision: Decision = (0..view.robot_count())
            .map(|r| {
                nearest_allowed(view, &self.blacklist, r, |c| owner[c] == Some(r))
                    .or_else(|| nearest_allowed(view, &self.blacklist, r, |_| true))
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
