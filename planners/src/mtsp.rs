//! mTSP: open tours over the frontier clusters, one per robot, minimising the
//! longest tour on geodesic distances; each robot goes to the first cluster of
//! its tour (the mTSP baseline of the paper's Table II, after Faigl et al., 2012,
//! "Goal assignment using distance cost in multi-robot exploration"). Tours are
//! built by cheapest min-max insertion over the `mtsp_max_nodes` clusters
//! nearest to the fleet; cluster-to-cluster distances come from one FMM per
//! cluster over the passable map.

use aim_mapping::analysis::{cluster_distance_cells, REACH_CELLS};
use aim_mapping::navigate::snap;
use aim_mapping::FastMarching;

use crate::{Decision, Planner, PlannerConfig, PlannerView};

pub struct Mtsp {
    config: PlannerConfig,
    fmm: FastMarching,
}

impl Mtsp {
    pub fn new(config: PlannerConfig) -> Self {
        Self {
            config,
            fmm: FastMarching::new(),
        }
    }
}

fn tour_length(start: &[f64], between: &[Vec<f64>], tour: &[usize]) -> f64 {
    let Some(&first) = tour.first() else {
        return 0.0;
    };
    start[first] + tour.windows(2).map(|w| between[w[0]][w[1]]).sum::<f64>()
}

impl Planner for Mtsp {
    fn name(&self) -> &str {
        "mtsp"
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        let n_r = view.robot_count();
        let mut nodes = view.reachable_clusters();
        let nearest_to_fleet = |c: usize| {
            (0..n_r)
                .map(|r| view.distance_m[r][c])
                .fold(f64::INFINITY, f64::min)
        };
        nodes.sort_by(|&a, &b| {
            nearest_to_fleet(a)
                .total_cmp(&nearest_to_fleet(b))
                .then(a.cmp(&b))
        });
        nodes.truncate(self.config.mtsp_max_nodes);
        let g = *view.joint.geometry();
        let between: Vec<Vec<f64>> = nodes
            .iter()
            .map(|&a| {
                let centre = view.clusters[a].center;
                let Some(source) = snap(centre, REACH_CELLS, |c| {
                    g.index(c).is_some_and(|i| view.passable[i])
                }) else {
                    return vec![f64::INFINITY; nodes.len()];
                };
                let field = self.fmm.solve_in_place(&g, view.passable, &[source]);
                nodes
                    .iter()
                    .map(|&b| {
                        if a == b {
                            0.0
                        } else {
                            cluster_distance_cells(field, &g, &view.clusters[b]) * g.resolution_m
                        }
                    })
                    .collect()
            })
            .collect();
        let start = view.distances_to(&nodes);
        let mut tours: Vec<Vec<usize>> = vec![Vec::new(); n_r];
        for node in 0..nodes.len() {
            let lengths: Vec<f64> = (0..n_r)
                .map(|r| tour_length(&start[r], &between, &tours[r]))
                .collect();
            // (makespan after insertion, total after insertion, robot, position)
            let mut best: Option<(f64, f64, usize, usize)> = None;
            for r in 0..n_r {
                for pos in 0..=tours[r].len() {
                    let mut t = tours[r].clone();
                    t.insert(pos, node);
                    let len = tour_length(&start[r], &between, &t);
                    if !len.is_finite() {
                        continue;
                    }
                    let makespan = lengths
                        .iter()
                        .enumerate()
                        .map(|(o, &l)| if o == r { len } else { l })
                        .fold(0.0, f64::max);
                    let total = lengths.iter().sum::<f64>() - lengths[r] + len;
                    let key = (makespan, total, r, pos);
                    let better = best.is_none_or(|b| {
                        key.0
                            .total_cmp(&b.0)
                            .then(key.1.total_cmp(&b.1))
                            .then(key.2.cmp(&b.2))
                            .then(key.3.cmp(&b.3))
                            .is_lt()
                    });
                    if better {
                        best = Some(key);
                    }
                }
            }
            if let Some((_, _, r, pos)) = best {
                tours[r].insert(pos, node);
            }
        }
        let decision: Decision = (0..n_r)
            .map(|r| match tours[r].first() {
                Some(&node) => view.goal_for(nodes[node]),
                None => view
                    .nearest_reachable(r, |_| true)
                    .map_or(view.hold(r), |c| view.goal_for(c)),
            })
            .collect();
        decision
    }

    fn reset(&mut self) {}
}
