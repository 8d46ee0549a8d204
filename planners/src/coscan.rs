//! CoScan: k-means on the frontier cells with k = number of robots, then the
//! optimal assignment of robots to the k groups on geodesic distance (after the
//! CoScan baseline of the paper's Table II: clustering frontiers into as many
//! regions as robots, Dong et al., 2019, "Multi-robot collaborative dense scene
//! reconstruction"). A robot sent to a group drives to the group's frontier
//! cluster nearest to it.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{assign_min_cost, Decision, Planner, PlannerConfig, PlannerView};

pub struct CoScan {
    config: PlannerConfig,
}

impl CoScan {
    pub fn new(config: PlannerConfig) -> Self {
        Self { config }
    }
}

/// k-means (k-means++ initialisation, seeded) on 2-D points; returns the group of
/// every point.
pub fn kmeans(points: &[(f64, f64)], k: usize, iterations: usize, seed: u64) -> Vec<usize> {
    if points.is_empty() || k == 0 {
        return vec![0; points.len()];
    }
    let k = k.min(points.len());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let d2 = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2);
    let mut centres = vec![points[rng.random_range(0..points.len())]];
    while centres.len() < k {
        let weights: Vec<f64> = points
            .iter()
            .map(|&p| {
                centres
                    .iter()
                    .map(|&c| d2(p, c))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let total: f64 = weights.iter().sum();
        if total <= 0.0 {
            break;
        }
        let mut pick = rng.random::<f64>() * total;
        let mut chosen = points.len() - 1;
        for (i, w) in weights.iter().enumerate() {
            pick -= w;
            if pick <= 0.0 {
                chosen = i;
                break;
            }
        }
        centres.push(points[chosen]);
    }
    let mut group = vec![0usize; points.len()];
    for _ in 0..iterations.max(1) {
        let mut changed = false;
        for (i, &p) in points.iter().enumerate() {
            let best = (0..centres.len())
                .min_by(|&a, &b| {
                    d2(p, centres[a])
                        .total_cmp(&d2(p, centres[b]))
                        .then(a.cmp(&b))
                })
                .unwrap_or(0);
            changed |= group[i] != best;
            group[i] = best;
        }
        let mut sums = vec![(0.0, 0.0, 0usize); centres.len()];
        for (&p, &g) in points.iter().zip(&group) {
            sums[g] = (sums[g].0 + p.0, sums[g].1 + p.1, sums[g].2 + 1);
        }
        for (c, s) in centres.iter_mut().zip(&sums) {
            if s.2 > 0 {
                *c = (s.0 / s.2 as f64, s.1 / s.2 as f64);
            }
        }
        if !changed {
            break;
        }
    }
    group
}

impl Planner for CoScan {
    fn name(&self) -> &str {
        "coscan"
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        let candidates = view.reachable_clusters();
        let mut points = Vec::new();
        let mut owner = Vec::new();
        for &c in &candidates {
            for m in &view.clusters[c].members {
                points.push((m.x as f64, m.y as f64));
                owner.push(c);
            }
        }
        let k = view.robot_count().min(points.len());
        let group = kmeans(
            &points,
            k,
            self.config.kmeans_iterations,
            self.config.seed ^ view.step,
        );
        // Per robot and group: the group's allowed cluster nearest to the robot.
        let mut best: Vec<Vec<Option<usize>>> = vec![vec![None; k]; view.robot_count()];
        for (&c, &g) in owner.iter().zip(&group) {
            for (r, row) in best.iter_mut().enumerate() {
                if !view.reachable(r, c) {
                    continue;
                }
                let better = row[g].is_none_or(|b| {
                    view.distance_m[r][c]
                        .total_cmp(&view.distance_m[r][b])
                        .then(c.cmp(&b))
                        .is_lt()
                });
                if better {
                    row[g] = Some(c);
                }
            }
        }
        let costs: Vec<Vec<f64>> = best
            .iter()
            .enumerate()
            .map(|(r, row)| {
                row.iter()
                    .map(|c| c.map_or(f64::INFINITY, |c| view.distance_m[r][c]))
                    .collect()
            })
            .collect();
        let decision: Decision = assign_min_cost(&costs)
            .into_iter()
            .enumerate()
            .map(|(r, g)| {
                g.and_then(|g| best[r][g])
                    .map_or(view.hold(r), |c| view.goal_for(c))
            })
            .collect();
        decision
    }

    fn reset(&mut self) {}
}
