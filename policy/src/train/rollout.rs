//! Episodes on the in-process environment, driven by the expert (behaviour
//! cloning) or by the sampled policy (PPO), recorded as transitions.

use std::sync::Arc;

use aim_eval::planner_view;
use aim_planners::{Planner, PlannerConfig};
use aim_sim::{EnvConfig, ExplorationEnv, World};
use rand::SeedableRng;

use crate::features::PolicyInput;
use crate::planner::{AimPlanner, Choice};
use crate::{Policy, PolicyError};

pub struct Transition {
    pub input: PolicyInput,
    /// Frontier node per robot (`None`: holds).
    pub actions: Vec<Option<usize>>,
    /// Joint log-probability under the rollout policy (0 for expert steps).
    pub log_prob: f32,
    pub new_area_m2: f64,
    /// The episode ended after this decision.
    pub done: bool,
}

impl Transition {
    /// Does this decision train the policy (some robot chose a frontier)?
    pub fn acts(&self) -> bool {
        self.actions.iter().any(Option::is_some)
    }
}

pub struct EpisodeLog {
    pub transitions: Vec<Transition>,
    pub coverage: f64,
    pub steps: u64,
    pub t95: Option<u64>,
}

/// Who picks the goals.
pub enum Driver {
    Expert(Box<dyn Planner>),
    Policy { seed: u64 },
}

pub fn run(
    world: Arc<World>,
    robots: usize,
    seed: u64,
    policy: Arc<Policy>,
    driver: Driver,
    env_cfg: EnvConfig,
) -> Result<EpisodeLog, PolicyError> {
    let mut env = ExplorationEnv::reset_sampled(world, robots, seed, env_cfg)?;
    let mut student = AimPlanner::new(
        policy,
        PlannerConfig {
            seed,
            ..PlannerConfig::default()
        },
    );
    let mut driver = driver;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(match driver {
        Driver::Policy { seed } => seed,
        Driver::Expert(_) => 0,
    });
    let mut transitions = Vec::new();
    while !env.is_done() {
        let view = planner_view(&env, true);
        let input = student.prepare(&view);
        let (actions, log_prob, decision) = match &mut driver {
            Driver::Expert(expert) => {
                let decision = expert.decide(&view);
                (student.follow(&view, &input, &decision), 0.0, decision)
            }
            Driver::Policy { .. } => {
                let (actions, lp) = student.choose(&input, Choice::Sample(&mut rng))?;
                let decision = student.finish(&view, &input, &actions);
                (actions, lp, decision)
            }
        };
        let goals: Vec<_> = decision.iter().map(|g| g.target).collect();
        let outcome = env.step(&goals)?;
        transitions.push(Transition {
            input,
            actions,
            log_prob,
            new_area_m2: outcome.new_area_m2,
            done: outcome.done,
        });
    }
    let m = env.metrics();
    Ok(EpisodeLog {
        transitions,
        coverage: m.coverage,
        steps: m.steps,
        t95: m.t95,
    })
}
