//! The in-process exploration environment: `reset` a world with robot starts,
//! then `step` one planning horizon at a time with one long-term goal per robot.
//!
//! During a horizon (15 steps by default) every robot follows its goal with
//! the agents' own rule ([`aim_mapping::follow::GoalFollower`]; with
//! `EnvConfig::forward_progress` set, a variant the agents do not use) over the joint
//! map's costmap (the footprint lethal, inflation a cost, unknown cells
//! blocked). The horizon ends early when a
//! robot reaches its goal or is stuck (no progress for `stuck_steps`). After every
//! step each robot's depth scan is fused into its own map and the joint map.

use std::sync::Arc;

use aim_mapping::analysis::{AnalysisConfig, FrontierAnalysis};
use aim_mapping::exploration::{Supervisor, SupervisorConfig};
use aim_mapping::follow::GoalFollower;
use aim_mapping::navigate::passable_components;
use aim_mapping::raycast::integrate_scan_with;
use aim_mapping::{CellState, FastMarching, OccupancyGrid, Pose2, WorldPoint};
use aim_planners::{PlannerView, Privileged};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::belief::{imagine, predicted_belief, predicted_beliefs, OccupancyPredictor};
use crate::sensor::SensorConfig;
use crate::{
    EpisodeMetrics, HorizonTracker, SimError, Simulator, World, NAV_INFLATION_M, ROBOT_RADIUS_M,
};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    pub max_steps: u64,
    pub horizon_steps: u32,
    /// Frontier clustering and path clearance.
    pub analysis: AnalysisConfig,
    pub sensor: SensorConfig,
    /// A robot this close to its goal has reached it, metres.
    pub goal_tolerance_m: f64,
    /// A robot whose distance to its goal has not dropped for this many steps is stuck.
    pub stuck_steps: u32,
    /// Giving up frontiers and overriding goals.
    pub supervisor: SupervisorConfig,
    /// The robots' [`MotionConfig::forward_progress`](aim_mapping::navigate::MotionConfig::forward_progress):
    /// 0 (the default, and what agents use) keeps the strict path follower.
    /// In [0, 1].
    pub forward_progress: f64,
}

impl EnvConfig {
    /// A `forward_progress` outside [0, 1] (or not a number) is refused.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(0.0..=1.0).contains(&self.forward_progress) {
            return Err(SimError::BadForwardProgress {
                value: self.forward_progress,
            });
        }
        Ok(())
    }
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            max_steps: 3000,
            horizon_steps: 15,
            analysis: AnalysisConfig {
                footprint_m: ROBOT_RADIUS_M,
                inflation_m: NAV_INFLATION_M,
                ..AnalysisConfig::default()
            },
            sensor: SensorConfig::default(),
            goal_tolerance_m: 0.3,
            stuck_steps: 6,
            supervisor: SupervisorConfig::default(),
            forward_progress: 0.0,
        }
    }
}

/// What one `step` did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutcome {
    pub steps_taken: u32,
    /// Newly explored explorable free area during the horizon, m².
    pub new_area_m2: f64,
    pub coverage: f64,
    pub done: bool,
}

/// Cloning copies the whole episode state (maps, robots, random streams), so a
/// clone continues exactly as the original would: the rollout teacher
/// simulates alternatives on clones.
#[derive(Clone)]
pub struct ExplorationEnv {
    cfg: EnvConfig,
    sim: Simulator,
    explorable: Vec<bool>,
    explorable_cells: usize,
    explored_cells: usize,
    /// Robot-centre cells the footprint can reach on the ground truth.
    reachable: Vec<bool>,
    reachable_cells: usize,
    reached_explored_cells: usize,
    joint: OccupancyGrid,
    local: Vec<OccupancyGrid>,
    local_free: Vec<usize>,
    joint_free: usize,
    poses: Vec<Pose2>,
    trajectories: Vec<Vec<WorldPoint>>,
    goal_history: Vec<Vec<WorldPoint>>,
    coverage_curve: Vec<f64>,
    step: u64,
    t90: Option<u64>,
    t95: Option<u64>,
    analysis: FrontierAnalysis,
    supervisor: Supervisor,
    fmm: FastMarching,
    done: bool,
    complete: bool,
}

impl ExplorationEnv {
    /// Starts an episode: robots at `starts`, every robot takes a first scan.
    pub fn reset(
        world: Arc<World>,
        starts: &[Pose2],
        seed: u64,
        cfg: EnvConfig,
    ) -> Result<Self, SimError> {
        let g = *world.truth.geometry();
        let trajectories = starts.iter().map(|p| vec![p.position()]).collect();
        let mut env = Self::assemble(
            world,
            starts,
            seed,
            cfg,
            OccupancyGrid::unknown(g),
            trajectories,
            Vec::new(),
            0,
        )?;
        let n = starts.len();
        for r in 0..n {
            env.sense(r);
        }
        env.refresh();
        Ok(env)
    }

    /// A world, seeded starts and an episode in one call.
    pub fn reset_sampled(
        world: Arc<World>,
        robots: usize,
        seed: u64,
        cfg: EnvConfig,
    ) -> Result<Self, SimError> {
        let starts = world.sample_starts(robots, seed)?;
        Self::reset(world, &starts, seed, cfg)
    }

    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// This episode continued in the world its robots can imagine from what
    /// they know: the joint map, with the unknown cells within `horizon_m` of
    /// known free space (counted in 4-connected steps through unknown space)
    /// free and the unknown cells beyond it obstacles (optimism near the
    /// frontiers; a grid much larger than the building would otherwise be
    /// imagined open space). The robots stand at their believed poses with
    /// fresh noise streams (seeded by the step); their maps, trajectories,
    /// goal history and frontiers are kept. The ground truth, the coverage
    /// denominator, the coverage curve and T90 / T95 are the imagined
    /// world's, so simulating on the result reads nothing the planners
    /// cannot see. A negative or non-finite horizon, or a believed pose off
    /// the known free space, is an error.
    pub fn imagined(&self, horizon_m: f64) -> Result<Self, SimError> {
        check_imagined_horizon(horizon_m)?;
        let belief = imagine(&self.joint, horizon_m, |_| true);
        self.continued_in(belief, "imagined")
    }

    /// Like [`ExplorationEnv::imagined`], but the unknown cells within
    /// `horizon_m` of known free space take their ground-truth state (the
    /// search spreads only through truly free cells, so a wall hides what is
    /// behind it): a planner that could see `horizon_m` past its frontiers.
    /// This reads the ground truth: a diagnostic (how far into the unseen map
    /// a search must see to gain what the clairvoyant teacher gains), never
    /// something a deployed planner has.
    pub fn peeked(&self, horizon_m: f64) -> Result<Self, SimError> {
        check_imagined_horizon(horizon_m)?;
        let truth = self.world().truth.cells();
        let belief = imagine(&self.joint, horizon_m, |i| truth[i] == CellState::Free);
        self.continued_in(belief, "peeked")
    }

    /// Like [`ExplorationEnv::peeked`], but the unknown cells near known free
    /// space take the state `predictor` predicts from the joint map, not the
    /// truth: the search spreads only through cells predicted free. It reads
    /// nothing privileged (the predictor sees only the joint map), so a
    /// planner built on it can be deployed.
    pub fn predicted(
        &self,
        horizon_m: f64,
        predictor: &dyn OccupancyPredictor,
    ) -> Result<Self, SimError> {
        let belief = predicted_belief(&self.joint, horizon_m, predictor)?;
        self.continued_in(belief, "predicted")
    }

    /// [`ExplorationEnv::predicted`] in `worlds` predicted worlds, one per
    /// threshold of [`crate::world_thresholds`] over one probability pass
    /// (one world: [`ExplorationEnv::predicted`] itself). Zero worlds is an
    /// error.
    pub fn predicted_worlds(
        &self,
        horizon_m: f64,
        predictor: &dyn OccupancyPredictor,
        worlds: usize,
    ) -> Result<Vec<Self>, SimError> {
        predicted_beliefs(&self.joint, horizon_m, predictor, worlds)?
            .into_iter()
            .map(|belief| self.continued_in(belief, "predicted"))
            .collect()
    }

    /// The episode a planner can simulate from what it sees: `view`'s joint
    /// map with the unknown cells within `horizon_m` of known free space
    /// imagined free (as [`ExplorationEnv::imagined`]), the robots at the
    /// view's poses, `cfg`'s sensor, a fresh supervisor. It is what a
    /// deployed search planner (one without the simulator's episode) rolls
    /// out on; see [`ExplorationEnv::believed`].
    pub fn imagined_from(
        view: &PlannerView<'_>,
        horizon_m: f64,
        cfg: EnvConfig,
    ) -> Result<Self, SimError> {
        check_imagined_horizon(horizon_m)?;
        let belief = imagine(view.joint, horizon_m, |_| true);
        Self::believed(view, belief, "imagined", cfg)
    }

    /// [`ExplorationEnv::predicted`] from a planner's view: the band past
    /// the frontiers as `predictor` predicts it from `view`'s joint map.
    pub fn predicted_from(
        view: &PlannerView<'_>,
        horizon_m: f64,
        predictor: &dyn OccupancyPredictor,
        cfg: EnvConfig,
    ) -> Result<Self, SimError> {
        let belief = predicted_belief(view.joint, horizon_m, predictor)?;
        Self::believed(view, belief, "predicted", cfg)
    }

    /// [`ExplorationEnv::predicted_worlds`] from a planner's view.
    pub fn predicted_worlds_from(
        view: &PlannerView<'_>,
        horizon_m: f64,
        predictor: &dyn OccupancyPredictor,
        worlds: usize,
        cfg: EnvConfig,
    ) -> Result<Vec<Self>, SimError> {
        predicted_beliefs(view.joint, horizon_m, predictor, worlds)?
            .into_iter()
            .map(|belief| Self::believed(view, belief, "predicted", cfg))
            .collect()
    }

    /// The episode state at `step` in `world` with the robots at `poses`
    /// (noise streams seeded by `seed`) knowing `joint` (every robot's own
    /// map is the joint map), a fresh supervisor and no frontier analysis
    /// yet: what [`ExplorationEnv::reset`] and [`ExplorationEnv::believed`]
    /// start from.
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        world: Arc<World>,
        poses: &[Pose2],
        seed: u64,
        cfg: EnvConfig,
        joint: OccupancyGrid,
        trajectories: Vec<Vec<WorldPoint>>,
        goal_history: Vec<Vec<WorldPoint>>,
        step: u64,
    ) -> Result<Self, SimError> {
        let mut sim = Simulator::new(Arc::clone(&world), poses, cfg.sensor, seed)?;
        cfg.validate()?;
        sim.set_motion(aim_mapping::navigate::MotionConfig {
            forward_progress: cfg.forward_progress,
            ..*sim.motion()
        });
        let (explorable, explorable_cells) = world.explorable(poses);
        let (reachable, reachable_cells) = world.reachable(poses, cfg.analysis.footprint_m);
        let cells = joint.cells();
        let is_free = |i: usize| cells[i] == CellState::Free;
        let joint_free = (0..cells.len()).filter(|&i| is_free(i)).count();
        let explored_cells = crate::metrics::explored_cells(&explorable, is_free);
        let reached_explored_cells = crate::metrics::explored_cells(&reachable, is_free);
        let n = poses.len();
        Ok(Self {
            cfg,
            sim,
            explorable,
            explorable_cells,
            explored_cells,
            reachable,
            reachable_cells,
            reached_explored_cells,
            local: vec![joint.clone(); n],
            local_free: vec![joint_free; n],
            joint,
            joint_free,
            poses: poses.to_vec(),
            trajectories,
            goal_history,
            coverage_curve: Vec::new(),
            step,
            t90: None,
            t95: None,
            analysis: FrontierAnalysis::default(),
            supervisor: Supervisor::new(cfg.supervisor),
            fmm: FastMarching::new(),
            done: false,
            complete: false,
        })
    }

    /// An episode in `belief` built from a planner's view alone: its joint
    /// map (every robot's own map is the joint map), poses (noise streams
    /// seeded by the view's step, as [`ExplorationEnv::imagined`] seeds
    /// them), trajectories, goal history and step; a fresh supervisor; the
    /// frontier analysis recomputed at the poses. Coverage, T90 and T95 are
    /// `belief`'s. `cfg.max_steps` counts from the view's step (a planner
    /// service's step is its newest pose sequence number, which grows
    /// without bound in real time). On a simulator's own view at step 0
    /// with no pose noise, this is the episode [`ExplorationEnv::imagined`]
    /// continues.
    fn believed(
        view: &PlannerView<'_>,
        belief: OccupancyGrid,
        how: &str,
        cfg: EnvConfig,
    ) -> Result<Self, SimError> {
        let cfg = EnvConfig {
            max_steps: view.step.saturating_add(cfg.max_steps),
            ..cfg
        };
        let world = Arc::new(World::new(format!("planner view ({how})"), belief, None));
        let trajectories = if view.trajectories.len() == view.robots.len() {
            view.trajectories.to_vec()
        } else {
            view.robots.iter().map(|p| vec![p.position()]).collect()
        };
        let mut env = Self::assemble(
            world,
            view.robots,
            view.step,
            cfg,
            view.joint.clone(),
            trajectories,
            view.goal_history.to_vec(),
            view.step,
        )?;
        env.refresh();
        let coverage = env.coverage();
        env.t90 = (coverage >= 0.90).then_some(env.step);
        env.t95 = (coverage >= 0.95).then_some(env.step);
        Ok(env)
    }

    /// This episode continued in `belief` (see [`ExplorationEnv::imagined`]).
    fn continued_in(&self, belief: OccupancyGrid, how: &str) -> Result<Self, SimError> {
        let name = format!("{} ({how})", self.world().name);
        let world = Arc::new(World::new(name, belief, None));
        let mut sim = Simulator::new(
            Arc::clone(&world),
            &self.poses,
            *self.sim.sensor(),
            self.step,
        )?;
        sim.set_motion(*self.sim.motion());
        let (explorable, explorable_cells) = world.explorable(&self.poses);
        let (reachable, reachable_cells) =
            world.reachable(&self.poses, self.cfg.analysis.footprint_m);
        let cells = self.joint.cells();
        let known_free =
            |mask: &[bool]| crate::metrics::explored_cells(mask, |i| cells[i] == CellState::Free);
        let mut env = self.clone();
        env.sim = sim;
        env.explored_cells = known_free(&explorable);
        env.reached_explored_cells = known_free(&reachable);
        env.explorable = explorable;
        env.explorable_cells = explorable_cells;
        env.reachable = reachable;
        env.reachable_cells = reachable_cells;
        env.coverage_curve.clear();
        let coverage = env.coverage();
        env.t90 = (coverage >= 0.90).then_some(env.step);
        env.t95 = (coverage >= 0.95).then_some(env.step);
        Ok(env)
    }

    pub fn world(&self) -> &Arc<World> {
        self.sim.world()
    }

    pub fn robots(&self) -> usize {
        self.poses.len()
    }

    /// What a planner sees now: the planners' own view type, so the
    /// environment, the planner service and every planner share one shape.
    /// `privileged` adds the ground truth (training and evaluation only).
    pub fn view(&self, privileged: bool) -> PlannerView<'_> {
        PlannerView {
            joint: &self.joint,
            robots: &self.poses,
            passable: &self.analysis.passable,
            clusters: &self.analysis.clusters,
            distance_m: &self.analysis.distance_m,
            bearing_rad: &self.analysis.bearing_rad,
            trajectories: &self.trajectories,
            goal_history: &self.goal_history,
            step: self.step,
            privileged: privileged.then_some(Privileged {
                truth: &self.sim.world().truth,
                explorable: &self.explorable,
            }),
        }
    }

    /// Environment steps taken so far.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Explorable cells of the ground truth (the coverage denominator's mask).
    pub fn explorable(&self) -> &[bool] {
        &self.explorable
    }

    /// Each robot's own map (what its sensor saw).
    pub fn local_maps(&self) -> &[OccupancyGrid] {
        &self.local
    }

    /// The passable mask (inflated joint map) of the current observation.
    pub fn passable(&self) -> &[bool] {
        &self.analysis.passable
    }

    pub fn coverage(&self) -> f64 {
        if self.explorable_cells == 0 {
            return 1.0;
        }
        self.explored_cells as f64 / self.explorable_cells as f64
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    /// How the robots move (a step's drive and turn).
    pub fn motion(&self) -> &aim_mapping::navigate::MotionConfig {
        self.sim.motion()
    }

    /// Advances one planning horizon with one goal per robot.
    pub fn step(&mut self, goals: &[WorldPoint]) -> Result<StepOutcome, SimError> {
        if goals.len() != self.robots() {
            return Err(SimError::GoalCount {
                expected: self.robots(),
                got: goals.len(),
            });
        }
        if let Some(robot) = goals.iter().position(|g| !g.is_finite()) {
            return Err(SimError::NonFiniteGoal { robot });
        }
        let before = self.explored_cells;
        if self.done {
            return Ok(self.outcome(0, before));
        }
        let g = *self.joint.geometry();
        // Holds and goals no robot can reach are replaced while frontiers are
        // reachable (the planner service reviews its goals the same way).
        let mut goals = goals.to_vec();
        let positions: Vec<WorldPoint> = self.poses.iter().map(|p| p.position()).collect();
        self.supervisor
            .review(&self.analysis, &g, &positions, &mut goals, self.step);
        self.goal_history.push(goals.clone());
        let a = &self.analysis;
        let labels = passable_components(&g, &a.passable);
        let followers: Vec<GoalFollower> = goals
            .iter()
            .zip(&positions)
            .map(|(goal, from)| {
                GoalFollower::plan_with_components(
                    &mut self.fmm,
                    &g,
                    &a.passable,
                    &a.slowness,
                    &labels,
                    *from,
                    *goal,
                    self.cfg.goal_tolerance_m,
                )
            })
            .collect();
        let tolerance_cells = (self.cfg.goal_tolerance_m / g.resolution_m) as f32;
        let start_distance: Vec<f32> = followers
            .iter()
            .enumerate()
            .map(|(r, f)| f.distance_cells(self.sim.robots()[r].pose.position()))
            .collect();
        let mut horizon =
            HorizonTracker::new(start_distance, tolerance_cells, self.cfg.stuck_steps);
        // What a robot knows of the map during the horizon: the joint map of
        // the decision and its own observations since (as a distributed agent).
        let decision_map = self.joint.clone();
        let mut taken = 0;
        'horizon: while taken < self.cfg.horizon_steps {
            let mut end_horizon = false;
            for (r, follower) in followers.iter().enumerate() {
                let pose = self.sim.robots()[r].pose;
                // Known obstacles and unknown space: the decision's joint map
                // and the robot's own map (what an agent knows).
                let action = follower.action(
                    pose,
                    &decision_map,
                    &self.local[r],
                    self.cfg.analysis.footprint_m,
                    self.sim.motion(),
                );
                self.sim.act(r, action);
                self.sense(r);
                let d = follower.distance_cells(self.sim.robots()[r].pose.position());
                end_horizon |= horizon.update(r, d);
            }
            taken += 1;
            self.step += 1;
            let coverage = self.coverage();
            self.coverage_curve.push(coverage);
            if coverage >= 0.90 && self.t90.is_none() {
                self.t90 = Some(self.step);
            }
            if coverage >= 0.95 && self.t95.is_none() {
                self.t95 = Some(self.step);
            }
            if self.step >= self.cfg.max_steps {
                self.done = true;
                break 'horizon;
            }
            if end_horizon {
                break;
            }
        }
        self.refresh();
        Ok(self.outcome(taken, before))
    }

    fn outcome(&self, steps_taken: u32, explored_before: usize) -> StepOutcome {
        StepOutcome {
            steps_taken,
            // Signed: an occupied observation can override a free cell, so
            // the explored count may shrink during a horizon.
            new_area_m2: (self.explored_cells as f64 - explored_before as f64)
                * self.joint.geometry().cell_area_m2(),
            coverage: self.coverage(),
            done: self.done,
        }
    }

    /// Scans with robot `r` and fuses the scan into its map and the joint map.
    fn sense(&mut self, r: usize) {
        let Some(reading) = self.sim.read(r) else {
            return;
        };
        let truth_pose = self.sim.robots()[r].pose;
        self.poses[r] = reading.pose;
        self.trajectories[r].push(truth_pose.position());
        let local_free = &mut self.local_free[r];
        integrate_scan_with(
            &mut self.local[r],
            reading.pose,
            &reading.scan,
            |_, old, new| {
                if new == CellState::Free && old != CellState::Free {
                    *local_free += 1;
                } else if old == CellState::Free {
                    *local_free -= 1;
                }
            },
        );
        let g = *self.joint.geometry();
        let (explorable, explored, joint_free) = (
            &self.explorable,
            &mut self.explored_cells,
            &mut self.joint_free,
        );
        let (reachable, reached) = (&self.reachable, &mut self.reached_explored_cells);
        integrate_scan_with(
            &mut self.joint,
            reading.pose,
            &reading.scan,
            |cell, old, new| {
                let i = g.index(cell);
                let counted = i.is_some_and(|i| explorable[i]);
                let in_reach = i.is_some_and(|i| reachable[i]);
                if new == CellState::Free && old != CellState::Free {
                    *joint_free += 1;
                    *explored += usize::from(counted);
                    *reached += usize::from(in_reach);
                } else if old == CellState::Free {
                    *joint_free -= 1;
                    *explored -= usize::from(counted);
                    *reached -= usize::from(in_reach);
                }
            },
        );
    }

    /// Recomputes passability, frontier clusters and robot-to-cluster
    /// distances (without given-up frontiers); complete when no frontier is
    /// reachable.
    fn refresh(&mut self) {
        let robots: Vec<WorldPoint> = self
            .sim
            .robots()
            .iter()
            .map(|r| r.pose.position())
            .collect();
        self.analysis = self.supervisor.observe(
            &self.joint,
            &robots,
            self.step,
            &self.cfg.analysis,
            &mut self.fmm,
        );
        if Supervisor::complete(&self.analysis) {
            self.done = true;
            self.complete = true;
        }
    }

    pub fn metrics(&self) -> EpisodeMetrics {
        let per_robot: Vec<f64> = self.sim.robots().iter().map(|r| r.distance_m).collect();
        let sum_local: usize = self.local_free.iter().sum();
        EpisodeMetrics {
            steps: self.step,
            coverage: self.coverage(),
            t90: self.t90,
            t95: self.t95,
            total_distance_m: per_robot.iter().sum(),
            distance_per_robot_m: per_robot,
            overlap_ratio: if self.joint_free > 0 {
                sum_local as f64 / self.joint_free as f64 - 1.0
            } else {
                0.0
            },
            complete: self.complete,
            explorable_m2: self.explorable_cells as f64 * self.joint.geometry().cell_area_m2(),
            reachable_m2: self.reachable_cells as f64 * self.joint.geometry().cell_area_m2(),
            reachable_coverage: if self.reachable_cells == 0 {
                1.0
            } else {
                self.reached_explored_cells as f64 / self.reachable_cells as f64
            },
            goal_overrides: self.supervisor.overrides(),
            given_up_cells: self.supervisor.given_up_cells(),
            coverage_curve: self.coverage_curve.clone(),
        }
    }
}

/// Many environments stepped in parallel (one rayon task each).
pub struct EnvBatch {
    pub envs: Vec<ExplorationEnv>,
}

impl EnvBatch {
    pub fn step(&mut self, goals: &[Vec<WorldPoint>]) -> Vec<Result<StepOutcome, SimError>> {
        self.envs
            .par_iter_mut()
            .zip(goals.par_iter())
            .map(|(env, g)| env.step(g))
            .collect()
    }
}

/// The one rule for [`ExplorationEnv::imagined`]'s horizon: finite and not
/// negative (callers that take a horizon in their config check it up front).
pub fn check_imagined_horizon(horizon_m: f64) -> Result<(), SimError> {
    if horizon_m.is_finite() && horizon_m >= 0.0 {
        Ok(())
    } else {
        Err(SimError::BadHorizon { horizon_m })
    }
}
