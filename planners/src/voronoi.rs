//! Voronoi: the map is split into geodesic Voronoi cells seeded by the robots (a
//! frontier cluster belongs to the robot with the smallest geodesic distance to
//! it); each robot goes to the nearest cluster in its own cell, or to the nearest
//! cluster at all when its cell has none (Wurm et al., 2008, "Coordinated
//! multi-robot exploration using a segmentation of the environment").

use crate::{Decision, Planner, PlannerConfig, PlannerView};

pub struct Voronoi {}

impl Voronoi {
    pub fn new(_config: PlannerConfig) -> Self {
        Self {}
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
    fn name(&self) -> &str {
        "voronoi"
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        let owner = owners(view);
        let decision: Decision = (0..view.robot_count())
            .map(|r| {
                view.nearest_reachable(r, |c| owner[c] == Some(r))
                    .or_else(|| view.nearest_reachable(r, |_| true))
                    .map_or(view.hold(r), |c| view.goal_for(c))
            })
            .collect();
        decision
    }

    fn reset(&mut self) {}
}
