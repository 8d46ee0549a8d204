//! `aim train`: behaviour cloning from a classical expert, DAgger from the
//! rollout teacher, then PPO with the asymmetric critic and the MI reward, on
//! the in-process environment (each phase's round count may be 0).
//!
//! Every round: run `episodes_per_round` episodes in parallel (rayon), turn
//! them into targets (returns; GAE advantages for PPO), then `epochs` passes
//! of minibatch updates. Curves go to `curves.csv` and `curves.png`, the
//! model to `model.safetensors` + `model.json` every `checkpoint_every`
//! rounds, with the optimisers' moments and DAgger's aggregate of labelled
//! decisions beside it (`trainer-state.bin`, [`state`]); `resume` continues
//! from that checkpoint and takes the steps the uninterrupted run would have
//! taken (tested to the bit). A checkpoint from before the state was kept
//! resumes with Adam and the aggregate afresh.

pub mod adam;
mod config;
pub mod curves;
pub mod rollout;
pub mod state;
pub mod update;

pub use config::{Companion, DaggerTarget, Reward, TrainConfig};

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use aim_eval::MapSet;
use aim_sim::{EnvConfig, World};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

use crate::{ModelMeta, Policy, PolicyError};
use adam::Adam;
use rollout::{Driver, EpisodeLog, Transition};
use update::{Losses, Objective, Target};

/// What one round did (a row of `curves.csv`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct RoundReport {
    pub phase: &'static str,
    /// Round within the phase, from 1.
    pub round: usize,
    pub rounds: usize,
    pub episodes: usize,
    pub transitions: usize,
    pub coverage: f64,
    pub steps: f64,
    /// Mean T95 over episodes that reached 95 % (NaN if none did).
    pub t95: f64,
    /// Mean undiscounted episode return.
    pub episode_return: f64,
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub mi_loss: f64,
    pub mi_estimate: f64,
    pub secs: f64,
    /// DAgger: steps the teacher's decision saved over its base proposal's
    /// per labelled decision (on the simulated continuation).
    pub teacher_gain_steps: f64,
    /// DAgger: the companion networks' losses on the same minibatches, in
    /// `TrainConfig::companions` order (extra `curves.csv` columns).
    pub companion_losses: Vec<f64>,
}

pub struct Options {
    pub out: PathBuf,
    pub resume: bool,
    /// Stop after this many rounds of this invocation, with a checkpoint
    /// (`resume` goes on from it); `None`: run to the config's end.
    pub stop_after: Option<usize>,
    /// Recorded in the model metadata.
    pub command: String,
    pub commit: String,
}

pub fn weights_path(out: &Path) -> PathBuf {
    out.join("model.safetensors")
}

fn load_worlds(cfg: &TrainConfig) -> Result<Vec<Arc<World>>, PolicyError> {
    let mut worlds = Vec::new();
    for spec in &cfg.maps {
        for w in MapSet::parse(spec)?.worlds(cfg.world_seed) {
            // Training maps are chosen by hand: one that does not load is an error.
            worlds.push(w.map_err(|(_, e)| e)?);
        }
    }
    if worlds.is_empty() {
        return Err(PolicyError::Train("the training maps hold no world".into()));
    }
    Ok(worlds)
}

/// [`Reward::TimeToT95`]: each decision costs its horizon's steps (per 100)
/// that fall before the episode's T95 (all of them if it never got there).
fn time_to_t95_rewards(steps: impl Iterator<Item = u32>, t95: Option<u64>) -> Vec<f64> {
    let mut elapsed = 0u64;
    steps
        .map(|s| {
            let start = elapsed;
            elapsed += u64::from(s);
            let end = t95.map_or(elapsed, |t95| elapsed.min(t95));
            -(end.saturating_sub(start) as f64) / 100.0
        })
        .collect()
}

/// Discounted returns and GAE advantages of one episode.
fn gae(rewards: &[f64], values: &[f64], gamma: f64, lambda: f64) -> (Vec<f64>, Vec<f64>) {
    let n = rewards.len();
    let mut adv = vec![0.0; n];
    let mut next_value = 0.0;
    let mut running = 0.0;
    for t in (0..n).rev() {
        let delta = rewards[t] + gamma * next_value - values[t];
        running = delta + gamma * lambda * running;
        adv[t] = running;
        next_value = values[t];
    }
    let ret = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, ret)
}

/// Values `V(s_t)` for all transitions (no gradient), in chunks.
fn values(policy: &Policy, ts: &[&Transition], cfg: &TrainConfig) -> Result<Vec<f64>, PolicyError> {
    let net = &policy.net;
    let mut out = Vec::with_capacity(ts.len());
    for chunk in ts.chunks(cfg.minibatch) {
        let partial: Vec<&[f32]> = chunk.iter().map(|t| t.input.raster.as_slice()).collect();
        let f = net.features(&net.rasters(&partial, crate::config::MAP_CHANNELS)?)?;
        let v = if cfg.privileged {
            let truth: Vec<&[f32]> = chunk
                .iter()
                .map(|t| t.input.privileged.as_deref())
                .collect::<Option<_>>()
                .ok_or_else(|| {
                    PolicyError::Train("the privileged critic needs privileged inputs".into())
                })?;
            let f_hat = net.features(&net.rasters(&truth, crate::config::MAP_CHANNELS)?)?;
            net.value(&f, Some(&f_hat))?
        } else {
            net.value(&f, None)?
        };
        out.extend(v.to_vec1::<f32>()?.into_iter().map(f64::from));
    }
    Ok(out)
}

/// T(M, m_t) for every transition (the pointwise MI estimate), in chunks.
fn mi_scores(policy: &Policy, ts: &[&Transition], chunk: usize) -> Result<Vec<f64>, PolicyError> {
    let mut out = Vec::with_capacity(ts.len());
    for c in ts.chunks(chunk) {
        match update::mi_embeddings(&policy.net, c)? {
            Some((g, p)) => out.extend(
                policy
                    .net
                    .mi()
                    .score(&g, &p)?
                    .to_vec1::<f32>()?
                    .into_iter()
                    .map(f64::from),
            ),
            None => out.extend(std::iter::repeat_n(0.0, c.len())),
        }
    }
    Ok(out)
}

struct Trainer<'a> {
    cfg: &'a TrainConfig,
    policy: Arc<Policy>,
    meta: ModelMeta,
    worlds: Vec<Arc<World>>,
    opt: Adam,
    opts: &'a Options,
    csv: std::fs::File,
    history: Vec<RoundReport>,
    /// DAgger's aggregate of labelled decisions.
    replay: std::collections::VecDeque<Transition>,
    /// Networks trained on the same minibatches (`TrainConfig::companions`).
    companions: Vec<CompanionRun>,
    /// Makes the teacher's base planner (classical, or the learned
    /// `TrainConfig::teacher_model`).
    teacher_base: Box<dyn aim_planners::PlannerFactory>,
    /// `TrainConfig::teacher_predictor`, loaded.
    teacher_predictor: Option<Arc<dyn aim_sim::OccupancyPredictor>>,
}

/// A companion network being trained, saved in `<out>/<name>/`.
struct CompanionRun {
    name: String,
    policy: Policy,
    opt: Adam,
}

impl Trainer<'_> {
    fn env_cfg(&self) -> EnvConfig {
        EnvConfig {
            max_steps: self.cfg.max_steps,
            ..EnvConfig::default()
        }
    }

    fn episodes(&self, phase: Objective, round: usize) -> Result<Vec<EpisodeLog>, PolicyError> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
            self.cfg.seed ^ (phase.seed_bits() << 40) ^ (round as u64).wrapping_mul(0x9E37_79B9),
        );
        let jobs: Vec<(Arc<World>, usize, u64)> = (0..self.cfg.episodes_per_round)
            .map(|_| {
                let w = Arc::clone(&self.worlds[rng.random_range(0..self.worlds.len())]);
                let n = self.cfg.robots[rng.random_range(0..self.cfg.robots.len())];
                (w, n, rng.random_range(0..1_000_000u64))
            })
            .collect();
        let env_cfg = self.env_cfg();
        jobs.into_par_iter()
            .map(|(world, robots, seed)| {
                let driver = if phase == Objective::Imitation {
                    Driver::Expert(
                        aim_planners::classical(
                            &self.cfg.expert,
                            aim_planners::PlannerConfig {
                                seed,
                                ..Default::default()
                            },
                        )
                        .map_err(|e| PolicyError::Train(e.to_string()))?,
                    )
                } else {
                    Driver::Policy {
                        seed: seed ^ 0xA5A5,
                        temperature: self.cfg.sample_temperature,
                    }
                };
                rollout::run(
                    world,
                    robots,
                    seed,
                    Arc::clone(&self.policy),
                    driver,
                    env_cfg,
                    if phase == Objective::Ppo {
                        self.cfg.reward.stop_coverage()
                    } else {
                        None
                    },
                )
            })
            .collect()
    }

    fn round(&mut self, phase: Objective, round: usize) -> Result<RoundReport, PolicyError> {
        let started = Instant::now();
        let cfg = self.cfg;
        let episodes = self.episodes(phase, round)?;
        let ts: Vec<&Transition> = episodes.iter().flat_map(|e| e.transitions.iter()).collect();
        let ppo = phase == Objective::Ppo;
        let mi_on = cfg.mi && ppo;
        let d = if ppo {
            cfg.coverage_weight_at(round)
        } else {
            1.0
        };
        let mi = if mi_on {
            mi_scores(&self.policy, &ts, cfg.minibatch)?
        } else {
            vec![0.0; ts.len()]
        };
        let vals = values(&self.policy, &ts, cfg)?;
        let mut targets = Vec::with_capacity(ts.len());
        let mut returns_sum = 0.0;
        let mut k = 0;
        for e in &episodes {
            let n = e.transitions.len();
            let rewards: Vec<f64> = match cfg.reward {
                Reward::Coverage => (0..n)
                    .map(|i| {
                        let t = &e.transitions[i];
                        let coverage = cfg.reward_per_m2 * t.new_area_m2;
                        let gain = if mi_on && i + 1 < n {
                            mi[k + i + 1] - mi[k + i]
                        } else {
                            0.0
                        };
                        cfg.time_reward + d * coverage + (1.0 - d) * gain
                    })
                    .collect(),
                Reward::TimeToT95 => {
                    time_to_t95_rewards(e.transitions.iter().map(|t| t.steps), e.t95)
                }
            };
            returns_sum += rewards.iter().sum::<f64>();
            let (adv, ret) = gae(&rewards, &vals[k..k + n], cfg.gamma, cfg.gae_lambda);
            for (i, t) in e.transitions.iter().enumerate() {
                targets.push(Target {
                    t,
                    advantage: adv[i] as f32,
                    ret: ret[i] as f32,
                });
            }
            k += n;
        }
        if ppo && targets.len() > 1 {
            let n = targets.len() as f64;
            let m = targets.iter().map(|t| t.advantage as f64).sum::<f64>() / n;
            let s = (targets
                .iter()
                .map(|t| (t.advantage as f64 - m).powi(2))
                .sum::<f64>()
                / n)
                .sqrt();
            for t in &mut targets {
                t.advantage = ((t.advantage as f64 - m) / (s + 1e-8)) as f32;
            }
        }
        // Critic-only rounds: the actor's loss is off.
        let actor_weight = if ppo && round < cfg.critic_warmup_rounds {
            0.0
        } else {
            1.0
        };
        let mi_coef = if ppo {
            cfg.mi_coef_at(round)
        } else if cfg.mi {
            cfg.mi_coef
        } else {
            0.0
        };
        let mut order: Vec<usize> = (0..targets.len()).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
            cfg.seed ^ round as u64 ^ (phase.seed_bits() << 50),
        );
        let mut losses = Losses::default();
        let mut batches = 0usize;
        let epochs = if ppo { cfg.epochs } else { cfg.bc_epochs };
        for _ in 0..epochs {
            for i in (1..order.len()).rev() {
                order.swap(i, rng.random_range(0..=i));
            }
            for chunk in order.chunks(cfg.minibatch) {
                if chunk.len() < 2 {
                    continue;
                }
                let batch: Vec<Target> = chunk.iter().map(|&i| targets[i]).collect();
                let (loss, l) = update::minibatch_loss(
                    &self.policy.net,
                    &batch,
                    cfg,
                    &phase,
                    mi_coef,
                    actor_weight,
                )?;
                update::step(&mut self.opt, &loss, cfg.grad_clip)?;
                losses.add(&l, 1.0);
                batches += 1;
            }
        }
        let w = 1.0 / batches.max(1) as f64;
        let mut mean_losses = Losses::default();
        mean_losses.add(&losses, w);
        let n = episodes.len() as f64;
        let t95: Vec<f64> = episodes
            .iter()
            .filter_map(|e| e.t95.map(|t| t as f64))
            .collect();
        Ok(RoundReport {
            phase: if ppo { "ppo" } else { "bc" },
            round: round + 1,
            rounds: if ppo { cfg.rounds } else { cfg.bc_rounds },
            episodes: episodes.len(),
            transitions: ts.len(),
            coverage: episodes.iter().map(|e| e.coverage).sum::<f64>() / n,
            steps: episodes.iter().map(|e| e.steps as f64).sum::<f64>() / n,
            t95: if t95.is_empty() {
                f64::NAN
            } else {
                t95.iter().sum::<f64>() / t95.len() as f64
            },
            episode_return: returns_sum / n,
            policy_loss: mean_losses.policy,
            value_loss: mean_losses.value,
            entropy: mean_losses.entropy,
            mi_loss: mean_losses.mi,
            mi_estimate: mean_losses.mi_estimate,
            secs: started.elapsed().as_secs_f64(),
            teacher_gain_steps: f64::NAN,
            companion_losses: Vec::new(),
        })
    }

    /// One DAgger round: the greedy policy drives `episodes_per_round`
    /// episodes in parallel, the teacher labels a share of its decisions,
    /// the labels join the aggregate, and the policy takes gradient steps on
    /// minibatches drawn from the aggregate.
    fn dagger_round(&mut self, round: usize) -> Result<RoundReport, PolicyError> {
        let started = Instant::now();
        let cfg = self.cfg;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
            cfg.seed
                ^ (Objective::Dagger.seed_bits() << 40)
                ^ (round as u64).wrapping_mul(0x9E37_79B9),
        );
        let jobs: Vec<(Arc<World>, usize, u64)> = (0..cfg.episodes_per_round)
            .map(|_| {
                let w = Arc::clone(&self.worlds[rng.random_range(0..self.worlds.len())]);
                let n = cfg.robots[rng.random_range(0..cfg.robots.len())];
                (w, n, rng.random_range(0..1_000_000u64))
            })
            .collect();
        let env_cfg = self.env_cfg();
        let episodes: Vec<EpisodeLog> = jobs
            .into_par_iter()
            .map(|(world, robots, seed)| {
                let mut teacher = aim_eval::RolloutTeacher::with_factory(
                    cfg.teacher.clone(),
                    aim_planners::PlannerConfig {
                        seed,
                        ..Default::default()
                    },
                    self.teacher_base.as_ref(),
                )
                .map_err(|e| PolicyError::Train(e.to_string()))?;
                if let Some(p) = &self.teacher_predictor {
                    teacher = teacher.with_predictor(Arc::clone(p));
                }
                teacher
                    .check()
                    .map_err(|e| PolicyError::Train(e.to_string()))?;
                rollout::run_dagger(
                    world,
                    robots,
                    seed,
                    Arc::clone(&self.policy),
                    &teacher,
                    cfg.label_share,
                    cfg.base_margin_steps,
                    env_cfg,
                )
            })
            .collect::<Result<_, _>>()?;
        let n = episodes.len() as f64;
        let labels: usize = episodes.iter().map(|e| e.labels).sum();
        let gain: f64 = episodes.iter().map(|e| e.teacher_gain_steps).sum();
        let t95: Vec<f64> = episodes
            .iter()
            .filter_map(|e| e.t95.map(|t| t as f64))
            .collect();
        let (coverage, steps) = (
            episodes.iter().map(|e| e.coverage).sum::<f64>() / n,
            episodes.iter().map(|e| e.steps as f64).sum::<f64>() / n,
        );
        let mut fresh = 0usize;
        for e in episodes {
            for t in e.transitions {
                fresh += 1;
                self.replay.push_back(t);
                if self.replay.len() > cfg.replay_capacity {
                    self.replay.pop_front();
                }
            }
        }
        let batches = (cfg.dagger_epochs * fresh).div_ceil(cfg.minibatch);
        let mut losses = Losses::default();
        let mut done = 0usize;
        let mut companion_loss = vec![0.0; self.companions.len()];
        if self.replay.len() >= 2 {
            for _ in 0..batches {
                let batch: Vec<&Transition> = (0..cfg.minibatch.min(self.replay.len()))
                    .map(|_| &self.replay[rng.random_range(0..self.replay.len())])
                    .collect();
                let (loss, l) = update::dagger_loss(&self.policy.net, &batch, cfg)?;
                update::step(&mut self.opt, &loss, cfg.grad_clip)?;
                losses.add(&l, 1.0);
                done += 1;
                for (k, c) in self.companions.iter_mut().enumerate() {
                    let (loss, l) = update::dagger_loss(&c.policy.net, &batch, cfg)?;
                    update::step(&mut c.opt, &loss, cfg.grad_clip)?;
                    companion_loss[k] += l.policy;
                }
            }
        }
        let mut mean_losses = Losses::default();
        mean_losses.add(&losses, 1.0 / done.max(1) as f64);
        Ok(RoundReport {
            phase: "dagger",
            round: round + 1,
            rounds: cfg.dagger_rounds,
            episodes: n as usize,
            transitions: fresh,
            coverage,
            steps,
            t95: if t95.is_empty() {
                f64::NAN
            } else {
                t95.iter().sum::<f64>() / t95.len() as f64
            },
            episode_return: f64::NAN,
            policy_loss: mean_losses.policy,
            value_loss: f64::NAN,
            entropy: mean_losses.entropy,
            mi_loss: f64::NAN,
            mi_estimate: f64::NAN,
            secs: started.elapsed().as_secs_f64(),
            teacher_gain_steps: gain / labels.max(1) as f64,
            companion_losses: companion_loss
                .iter()
                .map(|l| l / done.max(1) as f64)
                .collect(),
        })
    }

    /// Takes the optimisers' moments and DAgger's aggregate from the
    /// checkpoint's state file. Without one (a checkpoint from before it was
    /// kept) they start afresh, with a warning; a state from another round
    /// or another set of companions is an error.
    fn restore_state(&mut self) -> Result<(), PolicyError> {
        let path = state::state_path(&self.opts.out);
        if !path.exists() {
            tracing::warn!(
                "{} is missing (a checkpoint from before it was kept): the optimiser and DAgger's labelled decisions start afresh, so this run is not the one it would have been uninterrupted",
                path.display()
            );
            return Ok(());
        }
        let saved = state::load(&path)?;
        let model_rounds = self.meta.rounds_done();
        if saved.rounds_done != model_rounds {
            return Err(PolicyError::Train(format!(
                "{} is from round {}, the model from round {model_rounds} (a checkpoint cut by a crash); delete it to resume with the optimiser and the labelled decisions afresh",
                path.display(),
                saved.rounds_done
            )));
        }
        let names: Vec<&str> = self.companions.iter().map(|c| c.name.as_str()).collect();
        let theirs: Vec<&str> = saved.companions.iter().map(|(n, _)| n.as_str()).collect();
        if names != theirs {
            return Err(PolicyError::Train(format!(
                "{} has the companions {theirs:?}, this config {names:?}",
                path.display()
            )));
        }
        self.opt.restore(&saved.optimizer)?;
        for (c, (_, s)) in self.companions.iter_mut().zip(&saved.companions) {
            c.opt.restore(s)?;
        }
        self.replay = saved.replay;
        Ok(())
    }

    fn record(&mut self, r: RoundReport) -> Result<(), PolicyError> {
        use std::io::Write;
        writeln!(self.csv, "{}", curves::csv_row(&r))?;
        self.history.push(r);
        Ok(())
    }

    fn checkpoint(&self) -> Result<(), PolicyError> {
        let companions = self
            .companions
            .iter()
            .map(|c| Ok((c.name.clone(), c.opt.state()?)))
            .collect::<Result<Vec<_>, PolicyError>>()?;
        state::save(
            &state::state_path(&self.opts.out),
            &state::SavedState {
                rounds_done: self.meta.rounds_done(),
                optimizer: &self.opt.state()?,
                companions: &companions,
                replay: &self.replay,
            },
        )?;
        self.policy
            .save_with_meta(&weights_path(&self.opts.out), &self.meta)?;
        for c in &self.companions {
            let mut meta = c.policy.meta.clone();
            meta.dagger_rounds_done = self.meta.dagger_rounds_done;
            meta.training_command = format!(
                "{} (companion {:?}, trained on the same DAgger minibatches)",
                self.meta.training_command, c.name
            );
            meta.commit = self.meta.commit.clone();
            meta.data = self.meta.data.clone();
            meta.train = self.meta.train.clone();
            c.policy
                .save_with_meta(&weights_path(&self.opts.out.join(&c.name)), &meta)?;
        }
        curves::write_png(
            &self.opts.out.join("curves.png"),
            &self.history,
            self.cfg.max_steps,
        )?;
        Ok(())
    }
}

pub(crate) const CSV_HEADER: &str = "phase,round,episodes,transitions,coverage,steps,t95,return,policy_loss,value_loss,entropy,mi_loss,mi_estimate,secs,teacher_gain_steps";

/// `curves.csv`'s header: [`CSV_HEADER`], then one loss column per companion.
pub(crate) fn csv_header(cfg: &TrainConfig) -> String {
    let mut h = CSV_HEADER.to_owned();
    for c in &cfg.companions {
        h.push_str(&format!(",loss_{}", c.name));
    }
    h
}

/// Adam without weight decay over all of `policy`'s variables.
fn adam(policy: &Policy, lr: f64) -> Result<Adam, PolicyError> {
    Ok(Adam::new(&policy.varmap, lr)?)
}

/// Trains per `cfg` into `opts.out`; `on_round` sees every round. Returns
/// the final policy.
pub fn train(
    cfg: &TrainConfig,
    opts: &Options,
    on_round: &mut dyn FnMut(&RoundReport),
) -> Result<Arc<Policy>, PolicyError> {
    cfg.validate()?;
    std::fs::create_dir_all(&opts.out)?;
    let worlds = load_worlds(cfg)?;
    let weights = weights_path(&opts.out);
    let csv_path = opts.out.join("curves.csv");
    let (policy, history) = if opts.resume && weights.exists() {
        let p = Policy::load(&weights)?;
        if p.meta.net != cfg.net {
            return Err(PolicyError::Train(format!(
                "{} was trained with a different network config; train into a new --out",
                weights.display()
            )));
        }
        // Rounds after the last checkpoint are redone: drop their rows.
        let mut rows = curves::read_csv(&csv_path).unwrap_or_default();
        rows.truncate(p.meta.rounds_done());
        curves::write_csv(&csv_path, &csv_header(cfg), &rows)?;
        (p, rows)
    } else {
        let mut meta = ModelMeta::new(cfg.net.clone());
        meta.train = serde_json::to_value(cfg)?;
        std::fs::write(&csv_path, format!("{}\n", csv_header(cfg)))?;
        let policy = Policy::init(meta, cfg.seed)?;
        if let Some(path) = &cfg.init_model {
            let start = Policy::load(path)?;
            if !cfg.net.warm_starts_from(&start.meta.net) {
                return Err(PolicyError::Train(format!(
                    "init_model {} has a network config this run's cannot start from",
                    path.display()
                )));
            }
            policy.copy_from(&start, "")?;
        }
        if let Some(path) = &cfg.init_map_encoder {
            let encoder = Policy::load(path)?;
            let (ours, theirs) = (&cfg.net, &encoder.meta.net);
            if !(ours.map_features
                && theirs.map_features
                && ours.raster_cells == theirs.raster_cells
                && ours.feature_channels == theirs.feature_channels)
            {
                return Err(PolicyError::Train(format!(
                    "init_map_encoder {}: both networks need map features at the same raster_cells and feature_channels",
                    path.display()
                )));
            }
            let copied = policy.copy_from(&encoder, "scnet.")?;
            if copied == 0 {
                return Err(PolicyError::Train(format!(
                    "init_map_encoder {} has no map encoder (scnet.*) tensors",
                    path.display()
                )));
            }
        }
        (policy, Vec::new())
    };
    let teacher_base: Box<dyn aim_planners::PlannerFactory> = match &cfg.teacher_model {
        Some(path) => Box::new(crate::Registry::load(
            &[crate::ModelSpec {
                label: cfg.teacher.base.clone(),
                weights: path.clone(),
            }],
            &[],
        )?),
        None => Box::new(aim_planners::Classical),
    };
    let teacher_predictor = match &cfg.teacher_predictor {
        Some(path) => Some(crate::checkpoint::load_predictor(
            "teacher_predictor",
            &path.to_string_lossy(),
        )?),
        None => None,
    };
    let mut meta = policy.meta.clone();
    // A resumed run records every command that trained it.
    meta.training_command = if opts.resume && !meta.training_command.is_empty() {
        format!("{} && {}", meta.training_command, opts.command)
    } else {
        opts.command.clone()
    };
    meta.commit = opts.commit.clone();
    meta.data = cfg.maps.clone();
    meta.train = serde_json::to_value(cfg)?;
    let opt = adam(&policy, cfg.bc_lr)?;
    let mut companions = Vec::new();
    if cfg.dagger_rounds > 0 {
        for c in &cfg.companions {
            let path = weights_path(&opts.out.join(&c.name));
            let policy = if opts.resume && path.exists() {
                Policy::load(&path)?
            } else {
                Policy::init(ModelMeta::new(c.net(&cfg.net)), cfg.seed)?
            };
            let opt = adam(&policy, cfg.dagger_lr)?;
            companions.push(CompanionRun {
                name: c.name.clone(),
                policy,
                opt,
            });
        }
    }
    let csv = std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(&csv_path)?;
    let mut t = Trainer {
        cfg,
        policy: Arc::new(policy),
        meta,
        worlds,
        opt,
        opts,
        csv,
        history,
        replay: std::collections::VecDeque::new(),
        companions,
        teacher_base,
        teacher_predictor,
    };
    if opts.resume && weights.exists() {
        t.restore_state()?;
    }
    let mut ran = 0usize;
    'phases: for phase in [Objective::Imitation, Objective::Dagger, Objective::Ppo] {
        let (done, total) = match phase {
            Objective::Imitation => (t.meta.bc_rounds_done, cfg.bc_rounds),
            Objective::Dagger => (t.meta.dagger_rounds_done, cfg.dagger_rounds),
            Objective::Ppo => (t.meta.ppo_rounds_done, cfg.rounds),
        };
        match phase {
            Objective::Imitation => {}
            Objective::Dagger => t.opt.set_learning_rate(cfg.dagger_lr),
            Objective::Ppo => t.opt.set_learning_rate(cfg.lr),
        }
        for round in done..total {
            if phase == Objective::Ppo {
                t.opt
                    .set_learning_rate(if round < cfg.critic_warmup_rounds {
                        cfg.critic_warmup_lr
                    } else {
                        cfg.lr
                    });
            }
            let r = match phase {
                Objective::Dagger => {
                    let lr = cfg.dagger_lr_at(round);
                    t.opt.set_learning_rate(lr);
                    for c in &mut t.companions {
                        c.opt.set_learning_rate(lr);
                    }
                    t.dagger_round(round)?
                }
                _ => t.round(phase, round)?,
            };
            on_round(&r);
            t.record(r)?;
            match phase {
                Objective::Imitation => t.meta.bc_rounds_done = round + 1,
                Objective::Dagger => t.meta.dagger_rounds_done = round + 1,
                Objective::Ppo => t.meta.ppo_rounds_done = round + 1,
            }
            ran += 1;
            if opts.stop_after.is_some_and(|n| ran >= n) {
                // The checkpoint below is the stop's.
                break 'phases;
            }
            if (round + 1) % cfg.checkpoint_every == 0 {
                t.checkpoint()?;
            }
        }
    }
    t.checkpoint()?;
    let mut out =
        Arc::try_unwrap(t.policy).map_err(|_| PolicyError::Train("policy still shared".into()))?;
    out.meta = t.meta;
    Ok(Arc::new(out))
}

#[cfg(test)]
mod tests {
    use super::time_to_t95_rewards;

    #[test]
    fn time_to_t95_counts_the_steps_before_t95_only() {
        // Horizons of 10, 10 and 10 steps, 95 % reached at step 25.
        let r = time_to_t95_rewards([10, 10, 10].into_iter(), Some(25));
        assert_eq!(r, vec![-0.1, -0.1, -0.05]);
        // Never reached: every step costs.
        let r = time_to_t95_rewards([10, 30].into_iter(), None);
        assert_eq!(r, vec![-0.1, -0.3]);
        // The return is minus T95 / 100.
        let r = time_to_t95_rewards([7, 9, 4, 12].into_iter(), Some(19));
        assert!((r.iter().sum::<f64>() + 0.19).abs() < 1e-12);
    }
}
