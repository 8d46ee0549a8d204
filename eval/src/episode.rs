//! One episode: a planner drives an environment until exploration is complete
//! or the step limit is hit.

use std::sync::Arc;
use std::time::Instant;

use aim_mapping::render::Canvas;
use aim_planners::Planner;
use aim_sim::{EnvConfig, ExplorationEnv, World};
use serde::{Deserialize, Serialize};

use crate::EvalError;

/// One row of `episodes.csv` (plus what the summary and plots need).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub planner: String,
    pub map: String,
    pub size_class: String,
    pub robots: usize,
    pub seed: u64,
    pub steps: u64,
    pub coverage: f64,
    pub t90: Option<u64>,
    pub t95: Option<u64>,
    pub total_distance_m: f64,
    pub overlap_ratio: f64,
    pub decision_ms_p50: f64,
    pub decision_ms_p99: f64,
    pub complete: bool,
    /// Explored fraction of the area the robots' footprint can reach.
    pub reachable_coverage: f64,
    /// Goals replaced by the robot's nearest reachable frontier.
    pub goal_overrides: u64,
    /// Frontier cells given up (tried, not observable or not reachable).
    pub given_up_cells: u64,
    #[serde(skip)]
    pub decision_ms: Vec<f64>,
    #[serde(skip)]
    pub coverage_curve: Vec<f64>,
}

/// Below this share of the reachable area, an episode that ended
/// `complete` ended too early.
pub const PREMATURE_BELOW: f64 = 0.99;

impl EpisodeRecord {
    /// Declared complete with part of the reachable area unexplored.
    pub fn premature(&self) -> bool {
        self.complete && self.reachable_coverage < PREMATURE_BELOW
    }

    /// Ran to the step limit without reaching 95 % coverage (robots
    /// oscillating, a goal that can never be reached).
    pub fn stalled(&self) -> bool {
        !self.complete && self.coverage < 0.95
    }
}

/// Runs one episode; with `render`, also returns a picture of the final state.
pub fn run_episode(
    world: Arc<World>,
    robots: usize,
    seed: u64,
    planner: &mut dyn Planner,
    cfg: EnvConfig,
    render: bool,
) -> Result<(EpisodeRecord, Option<Canvas>), EvalError> {
    planner.reset();
    let name = planner.name().to_owned();
    let mut decide = |env: &ExplorationEnv| planner.decide(&env.view(false));
    run_episode_with(world, robots, seed, &name, &mut decide, cfg, render)
}

/// Like [`run_episode`], for a decider that reads the environment itself
/// (the rollout teacher, a privileged reference).
pub fn run_episode_with(
    world: Arc<World>,
    robots: usize,
    seed: u64,
    name: &str,
    decide: &mut dyn FnMut(&ExplorationEnv) -> aim_planners::Decision,
    cfg: EnvConfig,
    render: bool,
) -> Result<(EpisodeRecord, Option<Canvas>), EvalError> {
    let mut env = ExplorationEnv::reset_sampled(Arc::clone(&world), robots, seed, cfg)?;
    let mut decision_ms = Vec::new();
    let mut last_goals = Vec::new();
    while !env.is_done() {
        let t = Instant::now();
        let decision = decide(&env);
        decision_ms.push(t.elapsed().as_secs_f64() * 1e3);
        last_goals = decision.iter().map(|g| g.target).collect();
        env.step(&last_goals)?;
    }
    let m = env.metrics();
    let [p50, p99] = aim_stats::percentiles(decision_ms.iter().copied(), [0.5, 0.99]);
    let picture = render.then(|| aim_sim::render::episode_png(&env, &last_goals, 2));
    Ok((
        EpisodeRecord {
            planner: name.to_owned(),
            map: world.name.clone(),
            size_class: world.size_class.to_string(),
            robots,
            seed,
            steps: m.steps,
            coverage: m.coverage,
            t90: m.t90,
            t95: m.t95,
            total_distance_m: m.total_distance_m,
            overlap_ratio: m.overlap_ratio,
            decision_ms_p50: p50,
            decision_ms_p99: p99,
            complete: m.complete,
            reachable_coverage: m.reachable_coverage,
            goal_overrides: m.goal_overrides,
            given_up_cells: m.given_up_cells,
            decision_ms,
            coverage_curve: m.coverage_curve,
        },
        picture,
    ))
}
