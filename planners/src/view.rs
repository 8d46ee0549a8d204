use aim_mapping::cluster::FrontierCluster;
use aim_mapping::{OccupancyGrid, Pose2, WorldPoint};
use serde::{Deserialize, Serialize};

/// Ground truth, for training only (the asymmetric critic and the MI estimator).
#[derive(Debug, Clone, Copy)]
pub struct Privileged<'a> {
    pub truth: &'a OccupancyGrid,
    pub explorable: &'a [bool],
}

/// Everything a planner may look at for one decision.
#[derive(Debug, Clone, Copy)]
pub struct PlannerView<'a> {
    pub joint: &'a OccupancyGrid,
    pub robots: &'a [Pose2],
    /// Where robots may drive (inflated joint map), row-major.
    pub passable: &'a [bool],
    pub clusters: &'a [FrontierCluster],
    /// Geodesic distance robot -> cluster, metres, `[robot][cluster]`; infinite
    /// when unreachable.
    pub distance_m: &'a [Vec<f64>],
    /// The bearing each robot sets off on along its shortest path to each
    /// cluster, world frame, radians, `[robot][cluster]`; NaN when the
    /// cluster is unreachable or next to the robot
    /// ([`aim_mapping::analysis::FrontierAnalysis::bearing_rad`]). May be
    /// empty (a view built without it): no bearing is known.
    pub bearing_rad: &'a [Vec<f64>],
    pub trajectories: &'a [Vec<WorldPoint>],
    /// The goals of every past decision, oldest first.
    pub goal_history: &'a [Vec<WorldPoint>],
    /// Environment step of this decision.
    pub step: u64,
    pub privileged: Option<Privileged<'a>>,
}

/// One robot's goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    pub target: WorldPoint,
    /// The frontier cluster (index into the view's clusters), or `None` when the
    /// robot holds position (nothing reachable for it).
    pub cluster: Option<u32>,
}

/// One goal per robot, in the view's robot order.
pub type Decision = Vec<Goal>;

/// Settings shared by the classical planners.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Seed for planners with random parts (k-means initialisation).
    pub seed: u64,
    /// Sensor range used by the information-gain planner, and by the
    /// searches' rollouts in the planner service, metres.
    pub sensor_range_m: f64,
    /// mTSP: at most this many clusters (the nearest ones) enter the tours.
    pub mtsp_max_nodes: usize,
    pub kmeans_iterations: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            sensor_range_m: 3.0,
            mtsp_max_nodes: 16,
            kmeans_iterations: 20,
        }
    }
}

impl PlannerConfig {
    /// A sensor range that is not a positive number of metres is refused
    /// (every classical planner is built through this check, and the
    /// searches roll out with this range).
    pub fn validate(&self) -> Result<(), crate::PlannerError> {
        if !(self.sensor_range_m.is_finite() && self.sensor_range_m > 0.0) {
            return Err(crate::PlannerError::Failed {
                planner: "classical planners",
                reason: format!(
                    "sensor_range_m = {} must be a positive number of metres",
                    self.sensor_range_m
                ),
            });
        }
        Ok(())
    }
}

/// Long-term goal selection.
pub trait Planner: Send {
    /// The name `aim eval --planners` uses.
    fn name(&self) -> &str;

    /// One goal per robot of `view.robots`.
    fn decide(&mut self, view: &PlannerView<'_>) -> Decision;

    /// Forget per-episode state (histories, random state).
    fn reset(&mut self);

    /// Decisions since the last reset that this planner made in a degraded
    /// way it could not avoid: a search that could not build its world from
    /// the view and gave its base planner's goals unscored, a learned planner
    /// whose predictor could not read the map. The planner service reports
    /// them (`PlannerStatus.fallback_decisions`). Planners that always
    /// decide as designed report 0.
    fn fallback_decisions(&self) -> u64 {
        0
    }
}

impl PlannerView<'_> {
    pub fn robot_count(&self) -> usize {
        self.robots.len()
    }

    pub fn cluster_centre(&self, cluster: usize) -> WorldPoint {
        self.joint
            .geometry()
            .center_of(self.clusters[cluster].center)
    }

    /// Hold position: the goal of a robot with nothing to do.
    pub fn hold(&self, robot: usize) -> Goal {
        Goal {
            target: self.robots[robot].position(),
            cluster: None,
        }
    }

    /// Whether `robot` can reach `cluster`.
    pub fn reachable(&self, robot: usize, cluster: usize) -> bool {
        self.distance_m[robot][cluster].is_finite()
    }

    /// Clusters some robot can reach.
    pub fn reachable_clusters(&self) -> Vec<usize> {
        (0..self.clusters.len())
            .filter(|&c| (0..self.robot_count()).any(|r| self.reachable(r, c)))
            .collect()
    }

    /// `[robot][k]`: the distance from each robot to `clusters[k]`, metres
    /// (infinite where unreachable).
    pub fn distances_to(&self, clusters: &[usize]) -> Vec<Vec<f64>> {
        self.distance_m
            .iter()
            .map(|row| clusters.iter().map(|&c| row[c]).collect())
            .collect()
    }

    /// The reachable cluster nearest to `robot` among those `keep` accepts
    /// (ties to the lower index).
    pub fn nearest_reachable(&self, robot: usize, keep: impl Fn(usize) -> bool) -> Option<usize> {
        (0..self.clusters.len())
            .filter(|&c| keep(c) && self.reachable(robot, c))
            .min_by(|&a, &b| {
                self.distance_m[robot][a]
                    .total_cmp(&self.distance_m[robot][b])
                    .then(a.cmp(&b))
            })
    }

    pub fn goal_for(&self, cluster: usize) -> Goal {
        Goal {
            target: self.cluster_centre(cluster),
            cluster: Some(self.clusters[cluster].id),
        }
    }
}
