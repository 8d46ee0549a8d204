//! The rules of an exploration episode that decide what is left to explore:
//! which frontiers are given up, which goals are overridden, and when
//! exploration is complete. The in-process environment and the planner
//! service both run one [`Supervisor`], so they agree decision for decision.
//!
//! - **Completion** means one thing: no frontier of the known map (given-up
//!   cells excepted) is reachable by the robot's footprint from any robot.
//!   Robots that hold, or a planner that returns nothing useful, are never
//!   completion.
//! - **Overrides**: a robot whose goal is not a frontier cluster it can reach
//!   (a hold, an unreachable or a non-frontier point) while it can reach some
//!   frontier is sent to its nearest reachable frontier cluster, and the
//!   override is counted.
//! - **Giving up**: a frontier is given up only after a robot tried it: the
//!   robot stood at its goal for [`SupervisorConfig::reached_grace_steps`]
//!   while the frontier persisted (it cannot be observed from there), or made
//!   no progress towards it for [`SupervisorConfig::stalled_after_steps`] (it
//!   cannot be reached). Only the cells of that frontier which are still
//!   frontier are given up, never a disc around it, so a neighbouring frontier
//!   that can be seen from elsewhere stays open. The given-up cells are counted.

use serde::{Deserialize, Serialize};

use crate::analysis::{analyze_excluding, AnalysisConfig, FrontierAnalysis};
use crate::{Cell, CellState, FastMarching, GridGeometry, OccupancyGrid, WorldPoint};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    /// Steps a robot may spend at its goal while the frontier there persists
    /// before that frontier is given up as unobservable.
    pub reached_grace_steps: u64,
    /// Steps without progress towards a goal after which its frontier is
    /// given up as unreachable.
    pub stalled_after_steps: u64,
    /// A robot this close to its goal's frontier (geodesic, to within
    /// `analysis::REACH_CELLS` of a member) stands at it, metres.
    pub reached_m: f64,
    /// Getting this much closer to the goal's frontier (geodesic) counts as
    /// progress, metres.
    pub progress_m: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            reached_grace_steps: 30,
            stalled_after_steps: 90,
            reached_m: 0.5,
            progress_m: 0.1,
        }
    }
}

/// A goal this close to a cluster's centre is a goal for that cluster, metres.
const SAME_CLUSTER_M: f64 = 0.5;
/// A new goal this close to the tracked one continues the track, metres.
const SAME_GOAL_M: f64 = 0.3;

/// Robot `r`'s attempt at one frontier.
#[derive(Debug, Clone)]
struct Track {
    target: WorldPoint,
    /// The frontier cells of the cluster when it was chosen.
    members: Vec<Cell>,
    best_m: f64,
    since_step: u64,
    /// The step at which the robot first stood at the goal.
    reached_step: Option<u64>,
}

/// Why a goal was replaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Override {
    /// The goal was the robot's own position or no frontier cluster at all.
    NotAFrontier,
    /// The goal's cluster cannot be reached by this robot.
    Unreachable,
}

/// What [`Supervisor::review`] made of one robot's goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reviewed {
    /// The cluster (index into the analysis) the goal is now for, if the
    /// robot can reach any.
    pub cluster: Option<usize>,
    /// Why the planner's goal was replaced, if it was.
    pub replaced: Option<Override>,
}

/// Given-up frontiers, goal tracks and counters of one episode.
#[derive(Debug, Clone, Default)]
pub struct Supervisor {
    cfg: SupervisorConfig,
    /// Row-major; empty until the first cell is given up.
    given_up: Vec<bool>,
    given_up_cells: u64,
    overrides: u64,
    tracks: Vec<Option<Track>>,
}

/// Robot `r`'s geodesic distance (metres, from `analysis`) to the nearest
/// cluster that still holds one of `members`; infinite when none does or
/// none is reachable.
fn geodesic_to(analysis: &FrontierAnalysis, r: usize, members: &[Cell]) -> f64 {
    let wanted: std::collections::HashSet<Cell> = members.iter().copied().collect();
    analysis
        .clusters
        .iter()
        .enumerate()
        .filter(|(_, c)| c.members.iter().any(|m| wanted.contains(m)))
        .map(|(k, _)| analysis.distance_m[r][k])
        .fold(f64::INFINITY, f64::min)
}

/// Whether `c` is a frontier cell of `map`: free with an unknown 4-neighbour.
fn is_frontier(map: &OccupancyGrid, c: Cell) -> bool {
    map.get(c) == CellState::Free
        && [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|&(dx, dy)| {
            let n = Cell::new(c.x + dx, c.y + dy);
            map.geometry().contains(n) && map.get(n) == CellState::Unknown
        })
}

impl Supervisor {
    pub fn new(cfg: SupervisorConfig) -> Self {
        Self {
            cfg,
            ..Self::default()
        }
    }

    pub fn config(&self) -> &SupervisorConfig {
        &self.cfg
    }

    /// Forgets everything (a new episode, or a changed fleet).
    pub fn reset(&mut self) {
        *self = Self::new(self.cfg);
    }

    /// Forgets the robots' attempts but keeps what was given up (the robots
    /// were renumbered: the fleet changed).
    pub fn forget_attempts(&mut self) {
        self.tracks.clear();
    }

    /// Frontier cells given up so far.
    pub fn given_up_cells(&self) -> u64 {
        self.given_up_cells
    }

    /// Goals replaced so far.
    pub fn overrides(&self) -> u64 {
        self.overrides
    }

    /// Whether a cell has been given up.
    pub fn is_given_up(&self, g: &GridGeometry, c: Cell) -> bool {
        g.index(c)
            .is_some_and(|i| self.given_up.get(i).copied().unwrap_or(false))
    }

    /// The start of a decision: updates every robot's attempt with the map
    /// and positions of now (`step`), gives up what was tried in vain, and
    /// analyses the map without the given-up cells.
    pub fn observe(
        &mut self,
        joint: &OccupancyGrid,
        robots: &[WorldPoint],
        step: u64,
        cfg: &AnalysisConfig,
        fmm: &mut FastMarching,
    ) -> FrontierAnalysis {
        self.tracks.resize(robots.len(), None);
        let excluded = (!self.given_up.is_empty()).then_some(self.given_up.as_slice());
        let analysis = analyze_excluding(joint, robots, cfg, fmm, excluded);
        let mut tried: Vec<Vec<Cell>> = Vec::new();
        for (r, slot) in self.tracks.iter_mut().enumerate() {
            let Some(t) = slot else { continue };
            if !t.members.iter().any(|&c| is_frontier(joint, c)) {
                *slot = None; // observed: the attempt succeeded
                continue;
            }
            // Progress is geodesic: a detour round a wall is progress.
            let d = geodesic_to(&analysis, r, &t.members);
            if d < self.cfg.reached_m {
                let since = *t.reached_step.get_or_insert(step);
                if step.saturating_sub(since) >= self.cfg.reached_grace_steps {
                    tried.push(std::mem::take(&mut t.members));
                    *slot = None;
                }
                continue;
            }
            if d < t.best_m - self.cfg.progress_m {
                t.best_m = d;
                t.since_step = step;
            } else if step.saturating_sub(t.since_step) >= self.cfg.stalled_after_steps {
                tried.push(std::mem::take(&mut t.members));
                *slot = None;
            }
        }
        if tried.is_empty() {
            return analysis;
        }
        for members in tried {
            self.give_up(joint, &members);
        }
        analyze_excluding(joint, robots, cfg, fmm, Some(&self.given_up))
    }

    fn give_up(&mut self, joint: &OccupancyGrid, members: &[Cell]) {
        let g = *joint.geometry();
        if self.given_up.is_empty() {
            self.given_up = vec![false; g.len()];
        }
        for &c in members {
            if !is_frontier(joint, c) {
                continue;
            }
            if let Some(i) = g.index(c) {
                if !self.given_up[i] {
                    self.given_up[i] = true;
                    self.given_up_cells += 1;
                }
            }
        }
    }

    /// Whether exploration is complete for `analysis` (from [`Self::observe`]).
    pub fn complete(analysis: &FrontierAnalysis) -> bool {
        !analysis.any_reachable()
    }

    /// The cluster robot `r`'s goal is for, if it can reach it.
    fn cluster_of(
        analysis: &FrontierAnalysis,
        g: &GridGeometry,
        r: usize,
        goal: WorldPoint,
    ) -> Result<usize, Override> {
        let nearest = (0..analysis.clusters.len())
            .map(|c| (c, g.center_of(analysis.clusters[c].center).distance_m(goal)))
            .filter(|&(_, d)| d <= SAME_CLUSTER_M)
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        match nearest {
            None => Err(Override::NotAFrontier),
            Some((c, _)) if analysis.distance_m[r][c].is_finite() => Ok(c),
            Some(_) => Err(Override::Unreachable),
        }
    }

    /// After the planner: replaces every goal that is not a frontier cluster
    /// its robot can reach (when that robot can reach one) by the robot's
    /// nearest reachable cluster, records the attempts, and returns per robot
    /// the cluster of its goal and what was replaced.
    pub fn review(
        &mut self,
        analysis: &FrontierAnalysis,
        g: &GridGeometry,
        robots: &[WorldPoint],
        goals: &mut [WorldPoint],
        step: u64,
    ) -> Vec<Reviewed> {
        self.tracks.resize(robots.len(), None);
        let mut out = vec![
            Reviewed {
                cluster: None,
                replaced: None,
            };
            goals.len()
        ];
        for (r, goal) in goals.iter_mut().enumerate() {
            let cluster = match Self::cluster_of(analysis, g, r, *goal) {
                Ok(c) => Some(c),
                Err(why) => {
                    let nearest = (0..analysis.clusters.len())
                        .filter(|&c| analysis.distance_m[r][c].is_finite())
                        .min_by(|&a, &b| {
                            analysis.distance_m[r][a]
                                .total_cmp(&analysis.distance_m[r][b])
                                .then(a.cmp(&b))
                        });
                    if let Some(c) = nearest {
                        *goal = g.center_of(analysis.clusters[c].center);
                        out[r].replaced = Some(why);
                        self.overrides += 1;
                    }
                    nearest
                }
            };
            out[r].cluster = cluster;
            let Some(c) = cluster else {
                self.tracks[r] = None; // nothing reachable for this robot
                continue;
            };
            let same = self.tracks[r]
                .as_ref()
                .is_some_and(|t| t.target.distance_m(*goal) < SAME_GOAL_M);
            if !same {
                self.tracks[r] = Some(Track {
                    target: *goal,
                    members: analysis.clusters[c].members.clone(),
                    best_m: analysis.distance_m[r][c],
                    since_step: step,
                    reached_step: None,
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20 x 10 free room, its east half unknown.
    fn half_known() -> OccupancyGrid {
        let g = GridGeometry::new(20, 10, 0.1, WorldPoint::default());
        let mut m = OccupancyGrid::unknown(g);
        for y in 0..10 {
            for x in 0..10 {
                m.set(Cell::new(x, y), CellState::Free);
            }
        }
        m
    }

    /// Paths right up to walls and unknown space (a 1-cell-wide world).
    fn open_analysis() -> AnalysisConfig {
        AnalysisConfig {
            footprint_m: 0.0,
            inflation_m: 0.0,
            ..AnalysisConfig::default()
        }
    }

    /// A supervisor whose robot at `at` was just sent to the first cluster,
    /// and that goal.
    fn attempt(
        map: &OccupancyGrid,
        at: &[WorldPoint],
        fmm: &mut FastMarching,
    ) -> (Supervisor, [WorldPoint; 1]) {
        let g = *map.geometry();
        let mut s = Supervisor::new(SupervisorConfig::default());
        let a = s.observe(map, at, 0, &open_analysis(), fmm);
        let mut goals = [g.center_of(a.clusters[0].center)];
        s.review(&a, &g, at, &mut goals, 0);
        (s, goals)
    }

    #[test]
    fn a_hold_is_overridden_and_counted_and_completion_needs_no_reachable_frontier() {
        let map = half_known();
        let g = *map.geometry();
        let mut s = Supervisor::new(SupervisorConfig::default());
        let cfg = open_analysis();
        let mut fmm = FastMarching::new();
        let robots = [WorldPoint::new(0.25, 0.55)];
        let a = s.observe(&map, &robots, 0, &cfg, &mut fmm);
        assert!(!Supervisor::complete(&a), "the east frontier is reachable");
        let mut goals = [robots[0]];
        let why = s.review(&a, &g, &robots, &mut goals, 0);
        assert_eq!(why[0].replaced, Some(Override::NotAFrontier));
        assert_eq!(why[0].cluster, Some(0));
        assert_eq!(s.overrides(), 1);
        assert!(goals[0].x_m > 0.8, "sent to the frontier at x = 0.95");
        // A goal for the cluster is kept.
        let why = s.review(&a, &g, &robots, &mut goals, 0);
        assert_eq!(why[0].replaced, None);
        assert_eq!(why[0].cluster, Some(0));
        assert_eq!(s.overrides(), 1);
    }

    #[test]
    fn a_frontier_is_given_up_only_after_standing_at_it_in_vain() {
        let map = half_known();
        let g = *map.geometry();
        let cfg = SupervisorConfig::default();
        let acfg = open_analysis();
        let mut fmm = FastMarching::new();
        let at = [WorldPoint::new(0.85, 0.55)];
        let (mut s, mut goals) = attempt(&map, &at, &mut fmm);
        // Standing at it: not given up before the grace period.
        let a = s.observe(&map, &at, 15, &acfg, &mut fmm);
        assert_eq!(s.given_up_cells(), 0);
        s.review(&a, &g, &at, &mut goals, 15);
        let a = s.observe(&map, &at, 15 + cfg.reached_grace_steps, &acfg, &mut fmm);
        assert_eq!(s.given_up_cells(), 10, "the ten frontier cells of column 9");
        assert!(Supervisor::complete(&a), "nothing else is left");
        assert!(s.is_given_up(&g, Cell::new(9, 3)));
    }

    #[test]
    fn an_observed_frontier_ends_the_attempt_without_giving_up() {
        let mut map = half_known();
        let mut fmm = FastMarching::new();
        let at = [WorldPoint::new(0.85, 0.55)];
        let (mut s, _) = attempt(&map, &at, &mut fmm);
        for y in 0..10 {
            for x in 10..20 {
                map.set(Cell::new(x, y), CellState::Free);
            }
        }
        let a = s.observe(&map, &at, 1000, &open_analysis(), &mut fmm);
        assert_eq!(s.given_up_cells(), 0);
        assert!(Supervisor::complete(&a));
    }
}
