//! What the network sees of one decision, as plain numbers: the 5-channel map
//! raster (and its privileged twin in training), the graph nodes with their
//! raster positions, and the pairwise distances of the cross graphs.
//!
//! Owned `Vec<f32>`s rather than tensors, so a rollout buffer can keep
//! thousands of them and batch them later.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use aim_mapping::navigate::{wrap_angle, MotionConfig};
use aim_mapping::{CellState, GridGeometry, OccupancyGrid, WorldPoint};
use aim_planners::utility::{information_gain, unknown_cells_where};
use aim_planners::{Decision, PlannerView};

use crate::config::{NetConfig, MAP_CHANNELS, NODE_INPUT};

/// Channel order of the raster.
pub const OBSTACLE: usize = 0;
pub const FREE: usize = 1;
pub const ROBOT: usize = 2;
pub const FRONTIER: usize = 3;
pub const TRAJECTORY: usize = 4;

/// Where a node's input holds the frontier's information gain.
pub const GAIN: usize = 5;
/// Where it holds the frontier's predicted gain.
pub const PREDICTED_GAIN: usize = 6;
/// Where a robot node holds the cosine of its heading (the sine follows).
pub const HEADING: usize = 7;

/// One graph node: class one-hot + geometry, and where it sits on the raster
/// (continuous pixel coordinates).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Node {
    pub input: [f32; NODE_INPUT],
    pub raster_xy: (f64, f64),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyInput {
    /// `[5, S, S]`, row-major, row 0 at the map origin.
    #[serde(with = "crate::train::state::raster")]
    pub raster: Vec<f32>,
    /// The same raster with obstacle and free taken from the ground truth
    /// (training only; not kept in a checkpoint's replay of labelled
    /// decisions, whose loss does not read it).
    #[serde(skip)]
    pub privileged: Option<Vec<f32>>,
    pub robots: Vec<Node>,
    /// The candidate frontier clusters, nearest first.
    pub frontiers: Vec<Node>,
    /// Robot positions at past decisions (oldest first, robots in order).
    pub past_robots: Vec<Node>,
    /// Goals of past decisions.
    pub past_goals: Vec<Node>,
    /// Geodesic robot -> frontier distance / scale, `[robot][frontier]` flat;
    /// unreachable pairs are masked.
    pub robot_frontier: Vec<f32>,
    /// What each robot must turn to set off on its path to each frontier,
    /// as distance (a 15-degree turn step counts as a 0.25 m step) / scale,
    /// `[robot][frontier]` flat; 0 where the bearing is not known.
    pub robot_frontier_turn: Vec<f32>,
    pub reachable: Vec<bool>,
    /// Straight-line distances / scale, `[robot][past robot]` flat.
    pub robot_past: Vec<f32>,
    /// `[frontier][past goal]` flat.
    pub frontier_past: Vec<f32>,
    /// Straight-line distances / scale inside the robot set, `[robot][robot]`
    /// flat; empty unless [`NetConfig::pairwise_distances`].
    pub robot_robot: Vec<f32>,
    /// Between the frontier centres, `[frontier][frontier]` flat; empty unless
    /// [`NetConfig::pairwise_distances`].
    pub frontier_frontier: Vec<f32>,
    /// View cluster index of each frontier node.
    pub candidates: Vec<usize>,
    /// 1 where the residual base planner sends the robot to the frontier,
    /// `[robot][frontier]` flat (all 0 without a residual base).
    pub base_choice: Vec<f32>,
}

impl PolicyInput {
    pub fn robot_count(&self) -> usize {
        self.robots.len()
    }
    pub fn frontier_count(&self) -> usize {
        self.frontiers.len()
    }
}

/// Robot positions at the last `capacity` decisions.
#[derive(Debug, Clone, Default)]
pub struct History {
    capacity: usize,
    positions: VecDeque<Vec<WorldPoint>>,
}

impl History {
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            positions: VecDeque::new(),
        }
    }
    pub fn clear(&mut self) {
        self.positions.clear();
    }
    pub fn push(&mut self, robots: Vec<WorldPoint>) {
        if self.capacity == 0 {
            return;
        }
        if self.positions.len() == self.capacity {
            self.positions.pop_front();
        }
        self.positions.push_back(robots);
    }
}

/// Maps world points onto the raster: `factor` grid cells per raster pixel.
#[derive(Debug, Clone, Copy)]
struct Raster {
    side: usize,
    factor: usize,
    geometry: GridGeometry,
}

impl Raster {
    fn new(geometry: GridGeometry, side: usize) -> Self {
        let longest = geometry.width.max(geometry.height) as usize;
        Self {
            side,
            factor: longest.div_ceil(side).max(1),
            geometry,
        }
    }
    fn xy(&self, p: WorldPoint) -> (f64, f64) {
        let (gx, gy) = self.geometry.grid_coords_of(p);
        (gx / self.factor as f64, gy / self.factor as f64)
    }
    fn normalised(&self, p: WorldPoint) -> (f32, f32) {
        let (x, y) = self.xy(p);
        ((x / self.side as f64) as f32, (y / self.side as f64) as f32)
    }
    fn pixel(&self, p: WorldPoint) -> Option<usize> {
        let (x, y) = self.xy(p);
        let (x, y) = (x.floor(), y.floor());
        let s = self.side as f64;
        (x >= 0.0 && y >= 0.0 && x < s && y < s).then(|| y as usize * self.side + x as usize)
    }
}

fn mark_map(raster: &mut [f32], r: &Raster, grid: &OccupancyGrid) {
    let plane = r.side * r.side;
    let w = grid.width() as usize;
    for (i, &state) in grid.cells().iter().enumerate() {
        let channel = match state {
            CellState::Occupied => OBSTACLE,
            CellState::Free => FREE,
            CellState::Unknown => continue,
        };
        let (x, y) = (i % w / r.factor, i / w / r.factor);
        if x < r.side && y < r.side {
            raster[channel * plane + y * r.side + x] = 1.0;
        }
    }
}

fn node(class_robot: bool, (x, y): (f32, f32), extra: f32, raster_xy: (f64, f64)) -> Node {
    let class = if class_robot { [1.0, 0.0] } else { [0.0, 1.0] };
    Node {
        input: [class[0], class[1], x, y, extra, 0.0, 0.0, 0.0, 0.0],
        raster_xy,
    }
}

/// The whole turn steps a robot facing `yaw_rad` takes before it drives
/// towards `bearing_rad` (the follower drives once within half a step).
pub fn turn_steps(yaw_rad: f64, bearing_rad: f64, motion: &MotionConfig) -> f64 {
    if !bearing_rad.is_finite() {
        return 0.0;
    }
    let error = wrap_angle(bearing_rad - yaw_rad).abs();
    ((error - motion.turn_rad / 2.0) / motion.turn_rad)
        .ceil()
        .max(0.0)
}

/// Builds the network input for `view`. `candidates` are the view's cluster
/// indices the policy may choose from (already filtered, e.g. by
/// reachability); the nearest `max_frontiers` of them are kept. `base` is the
/// residual base planner's decision for this view; `predicted_free` the gain
/// predictor's free cells of `view.joint` (one per cell; `None`: the
/// predicted gains are 0).
pub fn build_input(
    view: &PlannerView<'_>,
    candidates: &[usize],
    history: &History,
    cfg: &NetConfig,
    base: Option<&Decision>,
    predicted_free: Option<&[bool]>,
) -> PolicyInput {
    let g = *view.joint.geometry();
    let r = Raster::new(g, cfg.raster_cells);
    let plane = r.side * r.side;
    let scale = cfg.distance_scale_m;
    let mut raster = vec![0.0f32; MAP_CHANNELS * plane];
    mark_map(&mut raster, &r, view.joint);
    // Dynamic channels, shared by the partial and the privileged raster.
    for pose in view.robots {
        if let Some(i) = r.pixel(pose.position()) {
            raster[ROBOT * plane + i] = 1.0;
        }
    }
    for c in view.clusters {
        for &m in &c.members {
            if let Some(i) = r.pixel(g.center_of(m)) {
                raster[FRONTIER * plane + i] = 1.0;
            }
        }
    }
    for t in view.trajectories {
        for &p in t {
            if let Some(i) = r.pixel(p) {
                raster[TRAJECTORY * plane + i] = 1.0;
            }
        }
    }
    let privileged = view.privileged.map(|p| {
        let mut priv_raster = raster.clone();
        priv_raster[..2 * plane].iter_mut().for_each(|v| *v = 0.0);
        mark_map(&mut priv_raster, &r, p.truth);
        priv_raster
    });

    let min_distance = |c: usize| {
        view.distance_m
            .iter()
            .map(|row| row[c])
            .fold(f64::INFINITY, f64::min)
    };
    let mut ranked: Vec<(f64, usize)> = candidates
        .iter()
        .map(|&c| (min_distance(c), c))
        .filter(|(d, _)| d.is_finite())
        .collect();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    // The residual base planner's choices always enter the graph (so the
    // untrained residual network can be that planner); the nearest others
    // fill the remaining places.
    let chosen: Vec<usize> = base
        .into_iter()
        .flatten()
        .filter_map(|g| {
            let id = g.cluster?;
            ranked
                .iter()
                .map(|&(_, c)| c)
                .find(|&c| view.clusters[c].id == id)
        })
        .collect();
    let mut room = cfg.max_frontiers.saturating_sub(chosen.len());
    ranked.retain(|&(_, c)| {
        let keep = chosen.contains(&c) || room > 0;
        if keep && !chosen.contains(&c) {
            room -= 1;
        }
        keep
    });
    let candidates: Vec<usize> = ranked.iter().map(|&(_, c)| c).collect();

    let robots: Vec<Node> = view
        .robots
        .iter()
        .map(|p| {
            let mut n = node(true, r.normalised(p.position()), 0.0, r.xy(p.position()));
            let (sin, cos) = p.yaw_rad.sin_cos();
            n.input[HEADING] = cos as f32;
            n.input[HEADING + 1] = sin as f32;
            n
        })
        .collect();
    let centres: Vec<WorldPoint> = candidates.iter().map(|&c| view.cluster_centre(c)).collect();
    let frontiers: Vec<Node> = candidates
        .iter()
        .zip(&centres)
        .map(|(&c, &p)| {
            let size = (1.0 + view.clusters[c].size() as f32).ln() / 5.0;
            let mut n = node(false, r.normalised(p), size, r.xy(p));
            let cell_m2 = g.resolution_m.powi(2);
            let encode = |cells: usize| ((1.0 + cells as f64 * cell_m2).ln() / 5.0) as f32;
            if let Some(radius_m) = cfg.frontier_gain_radius_m {
                n.input[GAIN] = encode(information_gain(view, c, radius_m));
                if let Some(free) = predicted_free.filter(|_| cfg.gain_predictor.is_some()) {
                    let predicted = unknown_cells_where(view, c, radius_m, |cell| {
                        g.index(cell).is_some_and(|i| free.get(i) == Some(&true))
                    });
                    n.input[PREDICTED_GAIN] = encode(predicted);
                }
            }
            n
        })
        .collect();
    let mut robot_frontier = Vec::with_capacity(robots.len() * frontiers.len());
    let mut robot_frontier_turn = Vec::with_capacity(robot_frontier.capacity());
    let mut reachable = Vec::with_capacity(robot_frontier.capacity());
    let motion = MotionConfig::default();
    for (i, row) in view.distance_m.iter().take(robots.len()).enumerate() {
        let yaw = view.robots[i].yaw_rad;
        for &c in &candidates {
            let bearing = view
                .bearing_rad
                .get(i)
                .and_then(|b| b.get(c))
                .copied()
                .unwrap_or(f64::NAN);
            let turn_m = turn_steps(yaw, bearing, &motion) * motion.step_m;
            robot_frontier_turn.push((turn_m / scale) as f32);
            let d = row[c];
            reachable.push(d.is_finite());
            robot_frontier.push(if d.is_finite() {
                (d / scale) as f32
            } else {
                0.0
            });
        }
    }

    let ages = |len: usize, k: usize| (len - k) as f32 / len.max(1) as f32;
    let mut past_positions: Vec<(WorldPoint, f32)> = Vec::new();
    let n_hist = history.positions.len();
    for (k, snapshot) in history.positions.iter().enumerate() {
        past_positions.extend(snapshot.iter().map(|&p| (p, ages(n_hist, k))));
    }
    let goal_start = view.goal_history.len().saturating_sub(cfg.history);
    let recent_goals = &view.goal_history[goal_start..];
    let mut past_goal_points: Vec<(WorldPoint, f32)> = Vec::new();
    for (k, goals) in recent_goals.iter().enumerate() {
        past_goal_points.extend(goals.iter().map(|&p| (p, ages(recent_goals.len(), k))));
    }
    let past = |points: &[(WorldPoint, f32)], robot: bool| -> Vec<Node> {
        points
            .iter()
            .filter(|(p, _)| p.is_finite())
            .map(|&(p, age)| node(robot, r.normalised(p), age, r.xy(p)))
            .collect()
    };
    let finite = |points: &[(WorldPoint, f32)]| -> Vec<WorldPoint> {
        points
            .iter()
            .map(|&(p, _)| p)
            .filter(|p| p.is_finite())
            .collect()
    };
    let past_robot_points = finite(&past_positions);
    let past_goal_finite = finite(&past_goal_points);
    let pairwise = |from: &[WorldPoint], to: &[WorldPoint]| -> Vec<f32> {
        from.iter()
            .flat_map(|a| to.iter().map(move |b| (a.distance_m(*b) / scale) as f32))
            .collect()
    };
    let robot_points: Vec<WorldPoint> = view.robots.iter().map(|p| p.position()).collect();
    let nf = candidates.len();
    let mut base_choice = vec![0.0f32; robots.len() * nf];
    for (r, goal) in base.into_iter().flatten().enumerate().take(robots.len()) {
        let node = goal
            .cluster
            .and_then(|id| candidates.iter().position(|&c| view.clusters[c].id == id));
        if let Some(j) = node {
            base_choice[r * nf + j] = 1.0;
        }
    }
    let within = |points: &[WorldPoint]| {
        if cfg.pairwise_distances {
            pairwise(points, points)
        } else {
            Vec::new()
        }
    };
    PolicyInput {
        robot_robot: within(&robot_points),
        frontier_frontier: within(&centres),
        base_choice,
        raster,
        privileged,
        robot_past: pairwise(&robot_points, &past_robot_points),
        frontier_past: pairwise(&centres, &past_goal_finite),
        past_robots: past(&past_positions, true),
        past_goals: past(&past_goal_points, false),
        robots,
        frontiers,
        robot_frontier,
        robot_frontier_turn,
        reachable,
        candidates,
    }
}
