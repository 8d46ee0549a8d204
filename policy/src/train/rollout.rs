//! Episodes on the in-process environment, driven by the expert (behaviour
//! cloning), by the sampled policy (PPO) or by the greedy policy with the
//! rollout teacher labelling its states (DAgger), recorded as transitions.

use std::sync::Arc;

use aim_eval::{Advice, RolloutTeacher};
use aim_planners::{Planner, PlannerConfig};
use aim_sim::{EnvConfig, ExplorationEnv, World};
use rand::{Rng, SeedableRng};

use crate::features::PolicyInput;
use crate::planner::{AimPlanner, Choice};
use crate::{Policy, PolicyError};

#[derive(serde::Serialize, serde::Deserialize)]
pub struct Transition {
    pub input: PolicyInput,
    /// Frontier node per robot (`None`: holds).
    pub actions: Vec<Option<usize>>,
    /// Joint log-probability under the rollout policy (0 for expert steps).
    pub log_prob: f32,
    pub new_area_m2: f64,
    /// Simulation steps this decision's horizon took.
    pub steps: u32,
    /// The episode ended after this decision.
    pub done: bool,
    /// DAgger: the teacher's rollout score per robot and candidate,
    /// `(frontier node, steps to 95 % coverage)`, the base margin applied
    /// (empty: no label for that robot).
    pub scores: Vec<Vec<(usize, f32)>>,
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
    /// DAgger: labelled decisions, and the steps the teacher's decisions
    /// saved over its base proposal's, summed over them.
    pub labels: usize,
    pub teacher_gain_steps: f64,
}

impl EpisodeLog {
    /// The log of the finished episode in `env`.
    fn of(
        env: &ExplorationEnv,
        transitions: Vec<Transition>,
        labels: usize,
        teacher_gain_steps: f64,
    ) -> Self {
        let m = env.metrics();
        Self {
            transitions,
            coverage: m.coverage,
            steps: m.steps,
            t95: m.t95,
            labels,
            teacher_gain_steps,
        }
    }
}

/// Who picks the goals.
pub enum Driver {
    Expert(Box<dyn Planner>),
    /// The policy samples at `temperature` (`TrainConfig::sample_temperature`).
    Policy {
        seed: u64,
        temperature: f64,
    },
}

/// A training episode's environment and the policy as a planner, both
/// seeded with `seed`.
fn start(
    world: Arc<World>,
    robots: usize,
    seed: u64,
    policy: Arc<Policy>,
    env_cfg: EnvConfig,
) -> Result<(ExplorationEnv, AimPlanner), PolicyError> {
    let env = ExplorationEnv::reset_sampled(world, robots, seed, env_cfg)?;
    let planner = AimPlanner::new(
        policy,
        PlannerConfig {
            seed,
            ..PlannerConfig::default()
        },
    );
    Ok((env, planner))
}

/// An episode driven by `driver`; it ends with the environment, or at the
/// first decision after which coverage reached `stop_coverage`.
pub fn run(
    world: Arc<World>,
    robots: usize,
    seed: u64,
    policy: Arc<Policy>,
    driver: Driver,
    env_cfg: EnvConfig,
    stop_coverage: Option<f64>,
) -> Result<EpisodeLog, PolicyError> {
    let (mut env, mut student) = start(world, robots, seed, policy, env_cfg)?;
    let mut driver = driver;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(match driver {
        Driver::Policy { seed, .. } => seed,
        Driver::Expert(_) => 0,
    });
    let mut transitions = Vec::new();
    while !env.is_done() {
        let view = env.view(true);
        let input = student.prepare(&view);
        let (actions, log_prob, decision) = match &mut driver {
            Driver::Expert(expert) => {
                let decision = expert.decide(&view);
                (student.follow(&view, &input, &decision), 0.0, decision)
            }
            Driver::Policy { temperature, .. } => {
                let (actions, lp) =
                    student.choose(&input, Choice::Sample(&mut rng, *temperature))?;
                let decision = student.finish(&view, &input, &actions);
                (actions, lp, decision)
            }
        };
        let goals: Vec<_> = decision.iter().map(|g| g.target).collect();
        let outcome = env.step(&goals)?;
        let stop = stop_coverage.is_some_and(|c| outcome.coverage >= c);
        transitions.push(Transition {
            input,
            actions,
            log_prob,
            new_area_m2: outcome.new_area_m2,
            steps: outcome.steps_taken,
            done: outcome.done || stop,
            scores: Vec::new(),
        });
        if stop {
            break;
        }
    }
    Ok(EpisodeLog::of(&env, transitions, 0, 0.0))
}

/// The teacher's rollout scores per robot over the network's frontier nodes,
/// `(node, steps)`: the base proposal's score lowered by `base_margin_steps`
/// (single rollouts are noisy: a deviation is then labelled better only when
/// it saves more than that; 0 = the raw scores); candidates outside the
/// network's frontier set and failed rollouts are dropped.
pub fn candidate_scores(
    advice: &Advice,
    input: &PolicyInput,
    base_margin_steps: f64,
) -> Vec<Vec<(usize, f32)>> {
    advice
        .robots
        .iter()
        .map(|robot| {
            robot
                .scores
                .iter()
                .filter(|(_, s)| s.is_finite())
                .map(|&(c, s)| {
                    if Some(c) == robot.proposal {
                        (c, s - base_margin_steps)
                    } else {
                        (c, s)
                    }
                })
                .filter_map(|(c, s)| {
                    input
                        .candidates
                        .iter()
                        .position(|&k| k == c)
                        .map(|j| (j, s as f32))
                })
                .collect()
        })
        .collect()
}

/// Soft targets from [`candidate_scores`]: candidate j gets weight
/// `exp(-(s_j - s_min) / temperature_steps)`, normalised per robot.
pub fn soft_targets(
    scores: &[Vec<(usize, f32)>],
    temperature_steps: f64,
) -> Vec<Vec<(usize, f32)>> {
    scores
        .iter()
        .map(|scored| {
            let Some(best) = scored.iter().map(|&(_, s)| s).min_by(f32::total_cmp) else {
                return Vec::new();
            };
            let weights: Vec<f64> = scored
                .iter()
                .map(|&(_, s)| (-f64::from(s - best) / temperature_steps.max(1e-6)).exp())
                .collect();
            let total: f64 = weights.iter().sum();
            scored
                .iter()
                .zip(&weights)
                .map(|(&(j, _), &w)| (j, (w / total) as f32))
                .collect()
        })
        .collect()
}

/// A DAgger episode: the learner drives (greedy), and at a share
/// `label_share` of its decisions the rollout teacher labels the state with
/// its candidates' scores ([`candidate_scores`]). Only labelled decisions are
/// returned as transitions.
#[allow(clippy::too_many_arguments)]
pub fn run_dagger(
    world: Arc<World>,
    robots: usize,
    seed: u64,
    policy: Arc<Policy>,
    teacher: &RolloutTeacher,
    label_share: f64,
    base_margin_steps: f64,
    env_cfg: EnvConfig,
) -> Result<EpisodeLog, PolicyError> {
    let (mut env, mut learner) = start(world, robots, seed, policy, env_cfg)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xDA66);
    let mut transitions = Vec::new();
    let (mut labels, mut gain) = (0, 0.0);
    while !env.is_done() {
        let view = env.view(false);
        let input = learner.prepare(&view);
        let (actions, _) = learner.choose(&input, Choice::Greedy)?;
        let decision = learner.finish(&view, &input, &actions);
        if input.frontier_count() > 0 && rng.random::<f64>() < label_share {
            let advice = teacher.advise(&env);
            labels += 1;
            gain += advice.base_score - advice.score;
            let scores = candidate_scores(&advice, &input, base_margin_steps);
            if scores.iter().any(|t| !t.is_empty()) {
                transitions.push(Transition {
                    input,
                    actions,
                    log_prob: 0.0,
                    new_area_m2: 0.0,
                    steps: 0,
                    done: false,
                    scores,
                });
            }
        }
        let goals: Vec<_> = decision.iter().map(|g| g.target).collect();
        env.step(&goals)?;
    }
    Ok(EpisodeLog::of(&env, transitions, labels, gain))
}
