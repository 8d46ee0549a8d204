//! Goals that lead nowhere: a robot that makes no progress towards its goal for
//! `blacklist_after_steps` gets that goal blacklisted for the rest of the episode
//! (the most common complaint about explore_lite is robots that keep driving at
//! a frontier they cannot reach).

use aim_mapping::WorldPoint;

use crate::{Decision, PlannerConfig, PlannerView};

#[derive(Debug, Clone, Copy)]
struct Track {
    target: WorldPoint,
    best_m: f64,
    since_step: u64,
}

#[derive(Debug, Clone, Default)]
pub struct Blacklist {
    after_steps: u64,
    radius_m: f64,
    banned: Vec<WorldPoint>,
    tracks: Vec<Option<Track>>,
}

/// A robot gets this much closer to count as progress, metres.
const PROGRESS_M: f64 = 0.1;
/// A robot this close to its goal has reached it, metres.
const REACHED_M: f64 = 0.5;
/// Steps a robot may spend at a reached goal whose frontier persists.
const REACHED_GRACE_STEPS: u64 = 30;
/// A new goal this close to the old one continues the old track, metres.
const SAME_GOAL_M: f64 = 0.3;

impl Blacklist {
    pub fn new(config: &PlannerConfig) -> Self {
        Self {
            after_steps: config.blacklist_after_steps,
            radius_m: config.blacklist_radius_m,
            ..Self::default()
        }
    }

    pub fn reset(&mut self) {
        self.banned.clear();
        self.tracks.clear();
    }

    pub fn banned(&self) -> &[WorldPoint] {
        &self.banned
    }

    /// Updates progress at the start of a decision and bans stalled goals.
    pub fn update(&mut self, view: &PlannerView<'_>) {
        self.tracks.resize(view.robot_count(), None);
        for (r, track) in self.tracks.iter_mut().enumerate() {
            let Some(t) = track else { continue };
            let d = view.robots[r].position().distance_m(t.target);
            let waited = view.step.saturating_sub(t.since_step);
            // Reached but the frontier is still there: the robot has looked
            // around for a while; what is left cannot be seen from here.
            let reached_and_stuck = d < REACHED_M && waited >= REACHED_GRACE_STEPS;
            if d < t.best_m - PROGRESS_M && !reached_and_stuck {
                t.best_m = d;
                t.since_step = view.step;
            } else if waited >= self.after_steps || reached_and_stuck {
                self.banned.push(t.target);
                *track = None;
            }
        }
    }

    /// Remembers the goals just decided.
    pub fn record(&mut self, view: &PlannerView<'_>, decision: &Decision) {
        self.tracks.resize(view.robot_count(), None);
        for (r, goal) in decision.iter().enumerate() {
            if goal.cluster.is_none() {
                self.tracks[r] = None;
                continue;
            }
            let same =
                self.tracks[r].is_some_and(|t| t.target.distance_m(goal.target) < SAME_GOAL_M);
            if !same {
                self.tracks[r] = Some(Track {
                    target: goal.target,
                    best_m: view.robots[r].position().distance_m(goal.target),
                    since_step: view.step,
                });
            }
        }
    }

    /// Whether `robot` may be sent to `cluster`: reachable and not blacklisted.
    pub fn allowed(&self, view: &PlannerView<'_>, robot: usize, cluster: usize) -> bool {
        if !view.distance_m[robot][cluster].is_finite() {
            return false;
        }
        let centre = view.cluster_centre(cluster);
        !self
            .banned
            .iter()
            .any(|b| b.distance_m(centre) < self.radius_m)
    }

    /// `[robot][k]`: the distance from each robot to `clusters[k]`, infinite
    /// where that robot may not be sent there.
    pub fn distances(&self, view: &PlannerView<'_>, clusters: &[usize]) -> Vec<Vec<f64>> {
        (0..view.robot_count())
            .map(|r| {
                clusters
                    .iter()
                    .map(|&c| {
                        if self.allowed(view, r, c) {
                            view.distance_m[r][c]
                        } else {
                            f64::INFINITY
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// Clusters some robot may be sent to.
    pub fn allowed_clusters(&self, view: &PlannerView<'_>) -> Vec<usize> {
        (0..view.clusters.len())
            .filter(|&c| (0..view.robot_count()).any(|r| self.allowed(view, r, c)))
            .collect()
    }
}

/// The allowed cluster nearest to `robot` among those `keep` accepts (ties to
/// the lower index).
pub fn nearest_allowed(
    view: &PlannerView<'_>,
    blacklist: &Blacklist,
    robot: usize,
    keep: impl Fn(usize) -> bool,
) -> Option<usize> {
    (0..view.clusters.len())
        .filter(|&c| keep(c) && blacklist.allowed(view, robot, c))
        .min_by(|&a, &b| {
            view.distance_m[robot][a]
                .total_cmp(&view.distance_m[robot][b])
                .then(a.cmp(&b))
        })
}
