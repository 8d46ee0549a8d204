//! The learned planner behind the `Planner` trait: `aim` (map features on)
//! and `ncm` (the same network without map features).

use std::sync::Arc;

use aim_planners::{Decision, Goal, Planner, PlannerConfig, PlannerView};
use candle_core::{Result, Tensor};
use rand::Rng;

use crate::checkpoint::Policy;
use crate::features::{build_input, History, PolicyInput};

/// How robots pick their frontier from the assignment probabilities.
pub enum Choice<'a> {
    /// The most probable frontier (deployment, evaluation).
    Greedy,
    /// Sampled (PPO rollouts) from the assignment probabilities sharpened
    /// by a temperature ([`temper`]; 1: as they are).
    Sample(&'a mut dyn rand::RngCore, f64),
}

/// Each robot's log-probabilities (`[n_r, n_f]`) at `temperature`:
/// `log_softmax(lp / temperature)` per row (below 1 sharper, 1 unchanged).
pub fn temper(log_probs: &Tensor, temperature: f64) -> Result<Tensor> {
    if temperature == 1.0 {
        return Ok(log_probs.clone());
    }
    candle_nn::ops::log_softmax(&(log_probs / temperature)?, 1)
}

/// The residual base planner `name` ([`crate::NetConfig::residual_base`]):
/// a classical planner, or a search on one that decides from the view alone
/// (rolling out with the in-process environment's default settings).
pub fn residual_base(
    name: &str,
    config: PlannerConfig,
    predictor: Option<Arc<dyn aim_sim::OccupancyPredictor>>,
) -> std::result::Result<Box<dyn Planner>, aim_planners::PlannerError> {
    if aim_eval::row_base(name).is_some() {
        let search = aim_eval::SearchPlanner::for_row(
            name,
            config,
            aim_sim::EnvConfig::default(),
            predictor,
        )?;
        return Ok(Box::new(search));
    }
    aim_planners::classical(name, config)
}

pub struct AimPlanner {
    name: String,
    policy: Arc<Policy>,
    history: History,
    /// The residual base planner (the network config's `residual_base`).
    base: Option<Box<dyn Planner>>,
    /// Its decision for the view being decided, as it made it, with the
    /// frontier node each robot's goal stands for.
    base_decision: Vec<(Goal, Option<usize>)>,
    /// Decisions whose map the gain predictor could not read (for the
    /// warnings; not reset).
    gain_failures: u64,
    /// Degraded decisions since the last reset ([`Planner::fallback_decisions`]).
    fallbacks: u64,
}

/// Log-probability of `actions` under `log_probs` (`[n_r, n_f]`), summed over
/// robots that act.
pub fn action_log_prob(log_probs: &Tensor, actions: &[Option<usize>]) -> Result<Tensor> {
    let mut terms = Vec::new();
    for (r, a) in actions.iter().enumerate() {
        if let Some(a) = a {
            terms.push(log_probs.get(r)?.get(*a)?);
        }
    }
    if terms.is_empty() {
        return Tensor::zeros((), log_probs.dtype(), log_probs.device());
    }
    Tensor::stack(&terms, 0)?.sum_all()
}

/// Entropy of each acting robot's choice, summed.
pub fn choice_entropy(log_probs: &Tensor, actions: &[Option<usize>]) -> Result<Tensor> {
    let rows: Vec<u32> = actions
        .iter()
        .enumerate()
        .filter(|(_, a)| a.is_some())
        .map(|(r, _)| r as u32)
        .collect();
    if rows.is_empty() {
        return Tensor::zeros((), log_probs.dtype(), log_probs.device());
    }
    let idx = Tensor::new(rows.as_slice(), log_probs.device())?;
    let lp = log_probs.index_select(&idx, 0)?;
    (lp.exp()? * &lp)?.sum_all()?.neg()
}

impl AimPlanner {
    pub fn new(policy: Arc<Policy>, config: PlannerConfig) -> Self {
        let name = if policy.meta.net.map_features {
            "aim"
        } else {
            "ncm"
        }
        .to_owned();
        let history = History::new(policy.meta.net.history);
        // `Policy::init` built this base once (the only inputs that differ
        // here are the seed and the planners' settings, which no base
        // refuses), so a failure is a bug, not bad input.
        let base = policy.meta.net.residual_base.as_deref().map(|b| {
            residual_base(b, config, policy.residual_predictor.clone())
                .unwrap_or_else(|e| panic!("the residual base {b} was built in Policy::init: {e}"))
        });
        Self {
            name,
            policy,
            history,
            base,
            base_decision: Vec::new(),
            gain_failures: 0,
            fallbacks: 0,
        }
    }

    /// The same planner reported under another name (ablation rows of
    /// `aim eval`).
    pub fn named(name: &str, policy: Arc<Policy>, config: PlannerConfig) -> Self {
        Self {
            name: name.to_owned(),
            ..Self::new(policy, config)
        }
    }

    /// Log assignment probabilities for `input`.
    pub fn log_probs(&self, input: &PolicyInput) -> Result<Tensor> {
        let net = &self.policy.net;
        let features = if net.config().map_features {
            let raster = net.rasters(&[&input.raster], crate::config::MAP_CHANNELS)?;
            Some(net.features(&raster)?.squeeze(0)?)
        } else {
            None
        };
        net.assignment(input, features.as_ref())
    }

    /// Runs the residual base planner, updates the history with `view` and
    /// builds the network input (the first half of a decision).
    pub fn prepare(&mut self, view: &PlannerView<'_>) -> PolicyInput {
        let allowed = view.reachable_clusters();
        // A robot the base planner holds stands for its nearest reachable
        // frontier, where the supervisor's override sends it.
        let raw = self.base.as_mut().map(|b| b.decide(view));
        let base = raw.as_ref().map(|raw| {
            let mut decision = raw.clone();
            for (r, goal) in decision.iter_mut().enumerate() {
                if goal.cluster.is_none() {
                    if let Some(c) = view.nearest_reachable(r, |_| true) {
                        *goal = view.goal_for(c);
                    }
                }
            }
            decision
        });
        let predicted_free = self.predicted_free(view);
        let input = build_input(
            view,
            &allowed,
            &self.history,
            &self.policy.meta.net,
            base.as_ref(),
            predicted_free.as_deref(),
        );
        self.base_decision = match (raw, base) {
            (Some(raw), Some(base)) => raw
                .into_iter()
                .zip(base)
                .map(|(goal, stands_for)| {
                    let node = stands_for.cluster.and_then(|id| {
                        input
                            .candidates
                            .iter()
                            .position(|&c| view.clusters[c].id == id)
                    });
                    (goal, node)
                })
                .collect(),
            _ => Vec::new(),
        };
        self.history
            .push(view.robots.iter().map(|p| p.position()).collect());
        input
    }

    /// The gain predictor's free cells of `view.joint` (`None` without one,
    /// or when it cannot read this map: then the predicted gains are 0, and
    /// the first failure and every 100th are logged).
    fn predicted_free(&mut self, view: &PlannerView<'_>) -> Option<Vec<bool>> {
        let predictor = self.policy.gain_predictor.as_ref()?;
        match predictor.predict_free(view.joint) {
            Ok(free) => Some(free),
            Err(e) => {
                self.gain_failures += 1;
                if self.gain_failures % 100 == 1 {
                    tracing::warn!(
                        failures = self.gain_failures,
                        "{}: no predicted gain for this map ({e}); the network reads 0",
                        self.name
                    );
                }
                None
            }
        }
    }

    /// Picks a frontier node per robot; returns the choices and their joint
    /// log-probability.
    pub fn choose(
        &self,
        input: &PolicyInput,
        choice: Choice<'_>,
    ) -> Result<(Vec<Option<usize>>, f32)> {
        let nf = input.frontier_count();
        if nf == 0 {
            return Ok((vec![None; input.robot_count()], 0.0));
        }
        let lp = match &choice {
            Choice::Sample(_, t) => temper(&self.log_probs(input)?, *t)?,
            Choice::Greedy => self.log_probs(input)?,
        };
        let rows: Vec<Vec<f32>> = lp.to_vec2()?;
        let mut actions = Vec::with_capacity(rows.len());
        let mut choice = choice;
        for (r, row) in rows.iter().enumerate() {
            let reachable = &input.reachable[r * nf..(r + 1) * nf];
            let mut open = (0..nf).filter(|&j| reachable[j]).peekable();
            if open.peek().is_none() {
                actions.push(None);
                continue;
            }
            let a = match &mut choice {
                Choice::Greedy => open.max_by(|&a, &b| row[a].total_cmp(&row[b]).then(b.cmp(&a))),
                Choice::Sample(rng, _) => {
                    let u: f32 = rng.random();
                    let mut acc = 0.0;
                    let mut pick = None;
                    for j in open {
                        acc += row[j].exp();
                        pick = Some(j);
                        if u < acc {
                            break;
                        }
                    }
                    pick
                }
            };
            actions.push(a);
        }
        let log_prob = action_log_prob(&lp, &actions)?.to_scalar::<f32>()?;
        Ok((actions, log_prob))
    }

    /// Turns choices into goals (the second half). A robot that chose what
    /// the residual base planner chose for it gets the base planner's goal
    /// as it stands (a hold stays a hold).
    pub fn finish(
        &mut self,
        view: &PlannerView<'_>,
        input: &PolicyInput,
        actions: &[Option<usize>],
    ) -> Decision {
        let decision: Decision = actions
            .iter()
            .enumerate()
            .map(|(r, a)| match (a, self.base_decision.get(r)) {
                (Some(j), Some((goal, Some(node)))) if j == node => *goal,
                (Some(j), _) => view.goal_for(input.candidates[*j]),
                (None, _) => view.hold(r),
            })
            .collect();
        decision
    }

    /// Records a decision made by someone else (the expert in behaviour
    /// cloning) and returns it as frontier-node choices of `input`.
    pub fn follow(
        &mut self,
        view: &PlannerView<'_>,
        input: &PolicyInput,
        decision: &Decision,
    ) -> Vec<Option<usize>> {
        decision
            .iter()
            .map(|g| {
                let cluster = g.cluster?;
                input
                    .candidates
                    .iter()
                    .position(|&c| view.clusters[c].id == cluster)
            })
            .collect()
    }
}

impl Planner for AimPlanner {
    fn name(&self) -> &str {
        &self.name
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        let degraded_parts =
            |p: &Self| p.gain_failures + p.base.as_ref().map_or(0, |b| b.fallback_decisions());
        let before = degraded_parts(self);
        let input = self.prepare(view);
        let decision = match self.choose(&input, Choice::Greedy) {
            Ok((actions, _)) => self.finish(view, &input, &actions),
            Err(e) => {
                // The network failing on a valid view is a bug; hold rather
                // than panic inside a running service, and say so.
                tracing::error!("aim planner: {e}; robots hold this cycle");
                self.fallbacks += 1;
                return (0..view.robot_count()).map(|r| view.hold(r)).collect();
            }
        };
        if degraded_parts(self) > before {
            self.fallbacks += 1;
        }
        decision
    }

    fn reset(&mut self) {
        self.history.clear();
        self.fallbacks = 0;
        if let Some(b) = &mut self.base {
            b.reset();
        }
    }

    /// Decisions that held every robot because the network failed, or that
    /// ran without the predicted gain or with a base search's unscored
    /// goals (each decision counted once).
    fn fallback_decisions(&self) -> u64 {
        self.fallbacks
    }
}
