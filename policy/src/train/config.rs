//! Training settings. `TrainConfig::default()` is the paper's scale (Table I,
//! 480 x 480 grid); `TrainConfig::cpu()` is the reduced scale that trains a
//! useful model on two CPU cores in about two hours.

use serde::{Deserialize, Serialize};

use aim_eval::TeacherConfig;

use crate::{NetConfig, PolicyError};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub net: NetConfig,
    /// Training map sets (`aim eval --maps` syntax). Procedural worlds are
    /// seeded from `world_seed`, far from the evaluation seeds.
    pub maps: Vec<String>,
    pub world_seed: u64,
    /// Robot counts drawn per episode.
    pub robots: Vec<usize>,
    /// Step limit per training episode.
    pub max_steps: u64,
    /// The classical planner imitated in the warm start.
    pub expert: String,
    /// Behaviour-cloning rounds (episodes driven by the expert).
    pub bc_rounds: usize,
    /// DAgger rounds with the rollout teacher (after cloning, before PPO).
    pub dagger_rounds: usize,
    /// PPO rounds (the paper's "training rounds").
    pub rounds: usize,
    pub episodes_per_round: usize,
    /// Passes over a round's transitions (PPO).
    pub epochs: usize,
    /// Passes over a behaviour-cloning round's transitions (expert data is
    /// cheap to collect, gradient steps are not the bottleneck of imitation).
    pub bc_epochs: usize,
    pub minibatch: usize,
    pub lr: f64,
    pub bc_lr: f64,
    pub gamma: f64,
    pub gae_lambda: f64,
    pub clip: f64,
    /// Value-loss weight c1.
    pub value_coef: f64,
    /// Entropy weight c2.
    pub entropy_coef: f64,
    /// MI-loss weight c3 = mi_coef * exp(mi_growth * t), t = 10 * training
    /// progress (0 at the first PPO round, 10 at the last).
    pub mi_coef: f64,
    pub mi_growth: f64,
    /// Coverage-reward weight d_t = coverage_weight * exp(-coverage_decay * t).
    pub coverage_weight: f64,
    pub coverage_decay: f64,
    /// Reward per m² of newly explored area (before d_t).
    pub reward_per_m2: f64,
    /// Reward per decision (R_time).
    pub time_reward: f64,
    /// Critic on F - F_hat (privileged) or on F only (`--no-privileged`).
    pub privileged: bool,
    /// MI estimator and reward on (`--no-mi` turns both off).
    pub mi: bool,
    pub seed: u64,
    /// Checkpoint every this many rounds (and at the end).
    pub checkpoint_every: usize,
    pub grad_clip: f64,
    /// The DAgger teacher: multi-agent rollout of a base planner on the
    /// simulator's ground truth.
    pub teacher: TeacherConfig,
    /// The teacher's base `teacher.base` is the learned planner with these
    /// weights, not a classical planner: the teacher then improves on that
    /// learner (one step of approximate policy iteration); `teacher.base` is
    /// then the model's label (a label that is also a classical planner's
    /// name means the model). Unset: a classical base.
    pub teacher_model: Option<std::path::PathBuf>,
    /// The map predictor of a `teacher.world = "predicted"` teacher
    /// (`aim predictor train`'s `predictor.safetensors`, or `"shipped"`, the
    /// predictor in the binary: [`crate::checkpoint::SHIPPED_PREDICTOR`];
    /// required there and refused elsewhere).
    pub teacher_predictor: Option<std::path::PathBuf>,
    /// A new run starts the main network from these weights (the same
    /// network config, or with `net.map_gate` its NCM twin: see
    /// `NetConfig::warm_starts_from`) instead of a random initialisation;
    /// round counts start at 0. Ignored on `--resume` when a checkpoint
    /// exists.
    pub init_model: Option<std::path::PathBuf>,
    /// A new run then takes the map encoder (SCNet, `scnet.*`) from these
    /// weights (a model with map features at the same raster size and
    /// channels), e.g. a trained `aim` when `init_model` is an NCM one. Only
    /// the encoder: FUNet and the MI network, which read its output, stay
    /// `init_model`'s. Ignored on `--resume` when a checkpoint exists.
    pub init_map_encoder: Option<std::path::PathBuf>,
    /// Share of the learner's decisions the teacher labels.
    pub label_share: f64,
    /// Soft-target temperature: a candidate whose rollout took this many
    /// more steps than the best gets 1/e of its weight.
    pub soft_target_steps: f64,
    /// The base planner's proposal is credited this many steps before the
    /// soft targets are formed: a deviation must save more than that to be
    /// labelled better (a single rollout's few-step wins are mostly noise).
    pub base_margin_steps: f64,
    /// What DAgger fits to the teacher's rollout scores.
    pub dagger_target: DaggerTarget,
    /// [`DaggerTarget::ExpectedSteps`]: one nat of logit difference per this
    /// many steps of rollout difference.
    pub expected_scale_steps: f64,
    /// [`DaggerTarget::ExpectedSteps`]: rollout differences to the robot's
    /// mean are clipped to this many steps (a rollout that failed to reach
    /// 95 % scores thousands).
    pub expected_clip_steps: f64,
    /// Labelled decisions kept for training (the DAgger aggregate; the
    /// oldest are dropped first; a resumed run starts it empty).
    pub replay_capacity: usize,
    /// Gradient steps per DAgger round: this many passes' worth of the
    /// round's new labels, in minibatches drawn from the aggregate.
    pub dagger_epochs: usize,
    pub dagger_lr: f64,
    /// The DAgger learning rate at the last round: the rate falls from
    /// `dagger_lr` to this on a cosine over the DAgger rounds (`None`:
    /// constant). A resumed run picks the rate up at its round.
    pub dagger_lr_final: Option<f64>,
    /// Networks trained alongside on the same DAgger minibatches, each into
    /// `<out>/<name>/` (data-matched ablations and baselines).
    pub companions: Vec<Companion>,
    /// What PPO maximises.
    pub reward: Reward,
    /// The first PPO rounds train the critic (and the MI estimator) only:
    /// the actor's loss is off, so a policy from DAgger, whose critic never
    /// trained, is not moved by advantages from an untrained critic.
    pub critic_warmup_rounds: usize,
    /// The learning rate of the critic-only rounds.
    pub critic_warmup_lr: f64,
    /// PPO samples each robot's frontier from its assignment probabilities
    /// at this temperature (below 1: closer to the greedy policy that is
    /// deployed; the PPO loss uses the same sharpened distribution).
    pub sample_temperature: f64,
}

/// What DAgger fits to the teacher's rollout scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DaggerTarget {
    /// Cross-entropy against a softmax of minus each robot's rollout scores
    /// (`soft_target_steps`): the network learns how often a candidate is
    /// the best on the true map.
    #[default]
    SoftArgmin,
    /// Least squares between each robot's logit differences and minus its
    /// rollout-score differences (`expected_scale_steps`, clipped at
    /// `expected_clip_steps`), plus the cross-entropy of the candidate set:
    /// the network learns the expected steps of each candidate given what
    /// it sees, so its greedy choice is the one-step improvement on the base
    /// planner under the learner's own uncertainty, not the choice a
    /// clairvoyant teacher makes most often.
    ExpectedSteps,
}

/// PPO's reward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reward {
    /// The paper's: `reward_per_m2` per m² of new area (weighted by d_t),
    /// `time_reward` per decision, and the MI gain (weighted by 1 - d_t).
    #[default]
    Coverage,
    /// The evaluation metric: -1 per 100 simulation steps until coverage
    /// reaches 95 %; a PPO episode ends at the decision that reaches it.
    TimeToT95,
}

impl Reward {
    /// Coverage at which a PPO episode ends early (`None`: it runs to the
    /// environment's own end).
    pub fn stop_coverage(self) -> Option<f64> {
        match self {
            Reward::Coverage => None,
            Reward::TimeToT95 => Some(0.95),
        }
    }
}

/// A network trained alongside the main one on its DAgger minibatches: the
/// main network's config with the residual base and the map features as
/// given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Companion {
    /// Its directory inside the run's `--out`.
    pub name: String,
    /// Keep the main network's residual base planner.
    pub residual: bool,
    /// `false`: the NCM variant (no map features).
    pub map_features: bool,
    /// [`NetConfig::robot_heading`] (absent: the main network's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_heading: Option<bool>,
}

impl Companion {
    pub fn net(&self, main: &NetConfig) -> NetConfig {
        NetConfig {
            residual_base: main.residual_base.clone().filter(|_| self.residual),
            residual_predictor: main.residual_predictor.clone().filter(|_| self.residual),
            map_features: self.map_features,
            robot_heading: self.robot_heading.unwrap_or(main.robot_heading),
            // The gate scales map features: none, no gate.
            map_gate: main.map_gate && self.map_features,
            ..main.clone()
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            net: NetConfig::default(),
            maps: vec![
                "procedural:small:60".into(),
                "procedural:medium:60".into(),
                "procedural:large:20".into(),
            ],
            world_seed: 1_000_000,
            robots: vec![3, 4, 5],
            max_steps: 1800,
            expert: "hungarian".into(),
            bc_rounds: 50,
            rounds: 1100,
            episodes_per_round: 8,
            epochs: 4,
            bc_epochs: 4,
            minibatch: 32,
            lr: 1e-5,
            bc_lr: 1e-3,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            value_coef: 3.0,
            entropy_coef: 1.0,
            mi_coef: 1.0,
            mi_growth: 0.1,
            coverage_weight: 1.0,
            coverage_decay: 0.1,
            reward_per_m2: 0.1,
            time_reward: -0.01,
            privileged: true,
            mi: true,
            seed: 0,
            checkpoint_every: 10,
            grad_clip: 1.0,
            dagger_rounds: 0,
            teacher: TeacherConfig::default(),
            teacher_model: None,
            teacher_predictor: None,
            init_model: None,
            init_map_encoder: None,
            label_share: 0.5,
            soft_target_steps: 4.0,
            base_margin_steps: 0.0,
            dagger_target: DaggerTarget::SoftArgmin,
            expected_scale_steps: 8.0,
            expected_clip_steps: 48.0,
            replay_capacity: 20_000,
            dagger_epochs: 4,
            dagger_lr: 1e-3,
            dagger_lr_final: None,
            companions: Vec::new(),
            reward: Reward::Coverage,
            critic_warmup_rounds: 0,
            critic_warmup_lr: 1e-3,
            sample_temperature: 1.0,
        }
    }
}

impl TrainConfig {
    /// Two CPU cores, about two hours: a 64 x 64 raster, small and medium
    /// worlds, fewer and shorter rounds, a larger learning rate, and an
    /// entropy weight scaled to the shorter run.
    pub fn cpu() -> Self {
        Self {
            net: NetConfig::cpu(),
            maps: vec!["procedural:small:40".into(), "procedural:medium:40".into()],
            max_steps: 900,
            bc_rounds: 45,
            bc_lr: 3e-3,
            rounds: 60,
            episodes_per_round: 4,
            epochs: 2,
            lr: 5e-5,
            entropy_coef: 0.01,
            checkpoint_every: 5,
            ..Self::default()
        }
    }

    /// Two CPU cores: the residual policy on CoScan, trained by DAgger from
    /// the rollout teacher with CoScan as its base policy (issue 12). No
    /// cloning and no PPO rounds; small, medium and large training worlds;
    /// half of the learner's decisions labelled, the learning rate falling
    /// on a cosine from 3e-3 to 3e-4 over the 40 rounds (the shipped models;
    /// the first shipped residual models labelled 30 % at a constant 3e-3).
    /// Alongside, on the same labels: the network without the residual
    /// (`no-residual/`, the ablation) and NCM trained the same way (`ncm/`).
    pub fn teacher() -> Self {
        let mut net = NetConfig::cpu();
        net.residual_base = Some("coscan".into());
        Self {
            net,
            maps: vec![
                "procedural:small:40".into(),
                "procedural:medium:40".into(),
                "procedural:large:20".into(),
            ],
            bc_rounds: 0,
            rounds: 0,
            dagger_rounds: 40,
            episodes_per_round: 8,
            label_share: 0.5,
            dagger_epochs: 8,
            dagger_lr: 3e-3,
            dagger_lr_final: Some(3e-4),
            companions: vec![
                Companion {
                    name: "no-residual".into(),
                    residual: false,
                    map_features: true,
                    robot_heading: None,
                },
                Companion {
                    name: "ncm".into(),
                    residual: true,
                    map_features: false,
                    robot_heading: None,
                },
            ],
            checkpoint_every: 2,
            ..Self::cpu()
        }
    }

    /// Two CPU cores, about 30 minutes: the residual policy on the search
    /// `predict-coscan` with the shipped occupancy predictor, so the
    /// untrained network is that search (16 % faster than CoScan, BENCHMARKS
    /// "The powered evaluation of the search"), trained by DAgger from the
    /// clairvoyant search (`rollout-coscan`: five candidates per robot,
    /// scored by the area target on the ground truth). Ten rounds, the
    /// learning rate on a cosine from 1e-3 to 1e-4 so that the corrections
    /// stay small; NCM and the no-residual ablation alongside, as
    /// [`Self::teacher`].
    pub fn search() -> Self {
        let mut cfg = Self::teacher();
        cfg.net.residual_base = Some(format!("{}coscan", aim_eval::PREDICT_PREFIX));
        cfg.net.residual_predictor = Some(crate::checkpoint::SHIPPED_PREDICTOR.into());
        cfg.dagger_rounds = 10;
        cfg.dagger_lr = 1e-3;
        cfg.dagger_lr_final = Some(1e-4);
        cfg.checkpoint_every = 1;
        cfg.teacher.candidates = 5;
        cfg.teacher.world = aim_eval::RolloutWorld::Truth;
        cfg.teacher.target = Some(aim_eval::RolloutTarget::Area);
        // The order of `benchmarks/train-search-residual/train.toml`.
        cfg.companions.reverse();
        cfg
    }

    /// Two CPU cores, about an hour: the residual policy on CoScan, as
    /// [`Self::teacher`] (the same 40 rounds), trained by DAgger from the search that reads
    /// nothing privileged, `predict-coscan` (five candidates per robot,
    /// scored by the area target in the world the shipped occupancy
    /// predictor predicts from the joint map): its labels are a function of
    /// what the robots know, which the clairvoyant teacher's are not, and
    /// the network decides in milliseconds where the search takes a second.
    /// Only the teacher differs from [`Self::teacher`]; NCM and the
    /// no-residual ablation alongside.
    pub fn distill() -> Self {
        let mut cfg = Self::teacher();
        cfg.checkpoint_every = 1;
        cfg.teacher.candidates = 5;
        cfg.teacher.world = aim_eval::RolloutWorld::Predicted;
        cfg.teacher.target = Some(aim_eval::RolloutTarget::Area);
        cfg.teacher_predictor = Some(crate::checkpoint::SHIPPED_PREDICTOR.into());
        cfg
    }

    /// Two CPU cores, about an hour: [`Self::distill`] with networks that
    /// know where the robots face ([`NetConfig::robot_heading`]: the
    /// heading on each robot node, and the turn to set off on a path added
    /// to its distance). The teacher's rollouts drive robots that see 90
    /// degrees ahead and turn 15 degrees a step; the distilled network could
    /// not see a heading at all. Alongside, on the same labels: the
    /// network without the heading (the data-matched ablation), NCM and
    /// the no-residual network, both with it.
    pub fn heading() -> Self {
        let mut cfg = Self::distill();
        cfg.net.robot_heading = true;
        cfg.companions.push(Companion {
            name: "no-heading".into(),
            residual: true,
            map_features: true,
            robot_heading: Some(false),
        });
        cfg
    }

    pub fn validate(&self) -> Result<(), PolicyError> {
        self.net.validate()?;
        for c in &self.companions {
            c.net(&self.net)
                .validate()
                .map_err(|e| PolicyError::Train(format!("companion {:?}: {e}", c.name)))?;
        }
        let bad = |r: &str| Err(PolicyError::Train(r.to_owned()));
        if self.maps.is_empty() {
            return bad("maps is empty");
        }
        if self.robots.is_empty() || self.robots.contains(&0) {
            return bad("robots must list positive robot counts");
        }
        if self.episodes_per_round == 0 || self.minibatch < 2 || self.epochs == 0 {
            return bad("episodes_per_round and epochs must be positive, minibatch at least 2");
        }
        for (name, v) in [
            ("lr", self.lr),
            ("bc_lr", self.bc_lr),
            ("gamma", self.gamma),
            ("gae_lambda", self.gae_lambda),
            ("clip", self.clip),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(PolicyError::Train(format!("{name} = {v} must be positive")));
            }
        }
        if self.dagger_rounds > 0 && self.teacher_model.is_none() {
            aim_planners::classical(&self.teacher.base, aim_planners::PlannerConfig::default())
                .map_err(|e| PolicyError::Train(format!("teacher.base: {e}")))?;
        }
        let predicted = self.teacher.world == aim_eval::RolloutWorld::Predicted;
        let has_predictor = self.teacher_predictor.is_some();
        if (self.dagger_rounds > 0 && predicted && !has_predictor) || (has_predictor && !predicted)
        {
            return bad(
                "teacher.world = \"predicted\" needs teacher_predictor, and teacher_predictor needs that world",
            );
        }
        if self.dagger_rounds > 0 {
            if !(self.label_share > 0.0 && self.label_share <= 1.0) {
                return bad("label_share must lie in (0, 1]");
            }
            if !(self.soft_target_steps.is_finite() && self.soft_target_steps > 0.0) {
                return bad("soft_target_steps must be positive");
            }
            if !(self.base_margin_steps.is_finite() && self.base_margin_steps >= 0.0) {
                return bad("base_margin_steps must be zero or positive");
            }
            let positive = |v: f64| v.is_finite() && v > 0.0;
            if !positive(self.expected_scale_steps) || !positive(self.expected_clip_steps) {
                return bad("expected_scale_steps and expected_clip_steps must be positive");
            }
            if self.replay_capacity < self.minibatch || self.dagger_epochs == 0 {
                return bad("replay_capacity must hold a minibatch, dagger_epochs be positive");
            }
            if !(self.dagger_lr.is_finite() && self.dagger_lr > 0.0) {
                return bad("dagger_lr must be positive");
            }
            if let Some(f) = self.dagger_lr_final {
                if !(f.is_finite() && f > 0.0 && f <= self.dagger_lr) {
                    return bad("dagger_lr_final must be positive and at most dagger_lr");
                }
            }
        }
        let mut names: Vec<&str> = self.companions.iter().map(|c| c.name.as_str()).collect();
        names.sort_unstable();
        if names.windows(2).any(|w| w[0] == w[1])
            || names
                .iter()
                .any(|n| n.is_empty() || n.contains(['/', '\\']) || n.starts_with('.'))
        {
            return bad("companion names must be distinct plain directory names");
        }
        if !(self.sample_temperature.is_finite() && self.sample_temperature > 0.0) {
            return bad("sample_temperature must be positive");
        }
        if !(self.critic_warmup_lr.is_finite() && self.critic_warmup_lr > 0.0) {
            return bad("critic_warmup_lr must be positive");
        }
        if self.critic_warmup_rounds > self.rounds {
            return bad("critic_warmup_rounds must not exceed rounds");
        }
        if self.checkpoint_every == 0 {
            return bad("checkpoint_every must be positive");
        }
        Ok(())
    }

    /// The DAgger learning rate at `round` (0-based): `dagger_lr` at the
    /// first round, `dagger_lr_final` at the last, a cosine between.
    pub fn dagger_lr_at(&self, round: usize) -> f64 {
        match self.dagger_lr_final {
            Some(end) if self.dagger_rounds > 1 => {
                let x = round.min(self.dagger_rounds - 1) as f64 / (self.dagger_rounds - 1) as f64;
                end + (self.dagger_lr - end) * 0.5 * (1.0 + (std::f64::consts::PI * x).cos())
            }
            _ => self.dagger_lr,
        }
    }

    /// Training progress t in [0, 10] at PPO round `round`.
    pub fn schedule_t(&self, round: usize) -> f64 {
        10.0 * round as f64 / self.rounds.max(1) as f64
    }

    pub fn coverage_weight_at(&self, round: usize) -> f64 {
        if !self.mi {
            return 1.0;
        }
        self.coverage_weight * (-self.coverage_decay * self.schedule_t(round)).exp()
    }

    pub fn mi_coef_at(&self, round: usize) -> f64 {
        if !self.mi {
            return 0.0;
        }
        self.mi_coef * (self.mi_growth * self.schedule_t(round)).exp()
    }
}
