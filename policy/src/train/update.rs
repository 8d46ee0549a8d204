//! One gradient step on a minibatch: behaviour cloning or PPO, plus the value
//! loss (asymmetric critic) and the Donsker-Varadhan MI loss; or DAgger's
//! cross-entropy on the rollout teacher's soft targets.

use candle_core::{backprop::GradStore, Result, Tensor, Var, D};
use candle_nn::Optimizer;

use super::rollout::Transition;
use super::TrainConfig;
use crate::config::MAP_CHANNELS;
use crate::model::AimNet;
use crate::planner::{action_log_prob, choice_entropy, temper};

/// A transition with its training targets.
#[derive(Clone, Copy)]
pub struct Target<'a> {
    pub t: &'a Transition,
    pub advantage: f32,
    pub ret: f32,
}

#[derive(Debug, Clone, Copy, Default)]
pub struct Losses {
    pub policy: f64,
    pub value: f64,
    pub entropy: f64,
    pub mi: f64,
    /// The DV lower bound on I(M; m) over the batch (minus the MI loss).
    pub mi_estimate: f64,
}

impl Losses {
    pub fn add(&mut self, o: &Losses, w: f64) {
        self.policy += w * o.policy;
        self.value += w * o.value;
        self.entropy += w * o.entropy;
        self.mi += w * o.mi;
        self.mi_estimate += w * o.mi_estimate;
    }
}

/// The two training phases and their policy losses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// Behaviour cloning: episodes driven by the expert, cross-entropy on its
    /// choices.
    Imitation,
    /// PPO on the sampled policy's own episodes.
    Ppo,
    /// DAgger: the greedy policy drives, the rollout teacher labels its
    /// states with soft targets, cross-entropy on them.
    Dagger,
}

impl Objective {
    /// Mixed into the phase's random seeds.
    pub fn seed_bits(self) -> u64 {
        match self {
            Objective::Imitation => 0,
            Objective::Ppo => 1,
            Objective::Dagger => 2,
        }
    }
}

fn mean(terms: &[Tensor], like: &Tensor) -> Result<Tensor> {
    if terms.is_empty() {
        return Tensor::zeros((), like.dtype(), like.device());
    }
    Tensor::stack(terms, 0)?.mean_all()
}

/// DV bound from MI embeddings of the global maps and partial maps `[B, E]`.
pub fn dv_bound(net: &AimNet, global: &Tensor, partial: &Tensor) -> Result<Tensor> {
    let b = global.dim(0)?;
    let positive = net.mi().score(global, partial)?.mean_all()?;
    let all = net.mi().score_pairs(global, partial)?.flatten_all()?;
    let negative = (all.log_sum_exp(D::Minus1)? - ((b * b) as f64).ln())?;
    positive - negative
}

/// The global and partial obstacle + free planes of a batch, as MI
/// embeddings.
pub fn mi_embeddings(net: &AimNet, batch: &[&Transition]) -> Result<Option<(Tensor, Tensor)>> {
    let truth: Option<Vec<&[f32]>> = batch
        .iter()
        .map(|t| t.input.privileged.as_deref())
        .collect();
    let Some(truth) = truth else {
        return Ok(None);
    };
    let partial: Vec<&[f32]> = batch.iter().map(|t| t.input.raster.as_slice()).collect();
    let g = net.mi().embed(&net.rasters(&truth, 2)?)?;
    let p = net.mi().embed(&net.rasters(&partial, 2)?)?;
    Ok(Some((g, p)))
}

/// The loss of one minibatch and its parts; `actor_weight` scales the
/// policy and entropy terms (0 in critic-only rounds).
pub fn minibatch_loss(
    net: &AimNet,
    batch: &[Target<'_>],
    cfg: &TrainConfig,
    objective: &Objective,
    mi_coef: f64,
    actor_weight: f64,
) -> Result<(Tensor, Losses)> {
    let dev = net.device();
    let partial: Vec<&[f32]> = batch.iter().map(|b| b.t.input.raster.as_slice()).collect();
    let features = net.features(&net.rasters(&partial, MAP_CHANNELS)?)?;
    let value = if cfg.privileged {
        let truth: Option<Vec<&[f32]>> = batch
            .iter()
            .map(|b| b.t.input.privileged.as_deref())
            .collect();
        match truth {
            Some(truth) => {
                let f_hat = net.features(&net.rasters(&truth, MAP_CHANNELS)?)?;
                net.value(&features, Some(&f_hat))?
            }
            None => candle_core::bail!("the privileged critic needs privileged inputs"),
        }
    } else {
        net.value(&features, None)?
    };
    let returns: Vec<f32> = batch.iter().map(|b| b.ret).collect();
    let returns = Tensor::from_vec(returns, batch.len(), dev)?;
    let value_loss = (value - returns)?.sqr()?.mean_all()?;

    let mut policy_terms = Vec::new();
    let mut entropy_terms = Vec::new();
    for (i, b) in batch.iter().enumerate() {
        if !b.t.acts() {
            continue;
        }
        let f = if net.config().map_features {
            Some(features.get(i)?)
        } else {
            None
        };
        let lp = net.assignment(&b.t.input, f.as_ref())?;
        // PPO's policy is the one that sampled the rollouts.
        let lp = match objective {
            Objective::Ppo => temper(&lp, cfg.sample_temperature)?,
            Objective::Imitation | Objective::Dagger => lp,
        };
        let new_lp = action_log_prob(&lp, &b.t.actions)?;
        match objective {
            Objective::Imitation | Objective::Dagger => {
                let acting = b.t.actions.iter().filter(|a| a.is_some()).count() as f64;
                policy_terms.push((new_lp / acting)?.neg()?);
            }
            Objective::Ppo => {
                let ratio = (new_lp - b.t.log_prob as f64)?.exp()?;
                let a = b.advantage as f64;
                let s1 = (&ratio * a)?;
                let s2 = (ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip)? * a)?;
                policy_terms.push(s1.minimum(&s2)?.neg()?);
            }
        }
        entropy_terms.push(choice_entropy(&lp, &b.t.actions)?);
    }
    let policy_loss = mean(&policy_terms, &value_loss)?;
    let entropy = mean(&entropy_terms, &value_loss)?;
    // Cloning matches the expert; the entropy bonus is a PPO term.
    let entropy_coef = match objective {
        Objective::Imitation | Objective::Dagger => 0.0,
        Objective::Ppo => cfg.entropy_coef,
    };
    let mut total = (((&policy_loss * actor_weight)? + (&value_loss * cfg.value_coef)?)?
        - (&entropy * (entropy_coef * actor_weight))?)?;
    let mut losses = Losses {
        policy: policy_loss.to_scalar::<f32>()? as f64,
        value: value_loss.to_scalar::<f32>()? as f64,
        entropy: entropy.to_scalar::<f32>()? as f64,
        ..Losses::default()
    };
    if cfg.mi && mi_coef > 0.0 {
        let ts: Vec<&Transition> = batch.iter().map(|b| b.t).collect();
        if let Some((g, p)) = mi_embeddings(net, &ts)? {
            let bound = dv_bound(net, &g, &p)?;
            let mi_loss = bound.neg()?;
            losses.mi = mi_loss.to_scalar::<f32>()? as f64;
            losses.mi_estimate = -losses.mi;
            total = (total + (mi_loss * mi_coef)?)?;
        }
    }
    Ok((total, losses))
}

/// DAgger's loss on a minibatch of labelled transitions: the cross-entropy
/// of each labelled robot's assignment distribution against the teacher's
/// soft target, averaged over labelled robots, then over transitions.
pub fn dagger_loss(net: &AimNet, batch: &[&Transition]) -> Result<(Tensor, Losses)> {
    let features = if net.config().map_features {
        let partial: Vec<&[f32]> = batch.iter().map(|t| t.input.raster.as_slice()).collect();
        Some(net.features(&net.rasters(&partial, MAP_CHANNELS)?)?)
    } else {
        None
    };
    let mut terms = Vec::new();
    let mut entropies = Vec::new();
    for (i, t) in batch.iter().enumerate() {
        let (nr, nf) = (t.input.robot_count(), t.input.frontier_count());
        let labelled = t.soft_targets.iter().filter(|s| !s.is_empty()).count();
        if labelled == 0 || nf == 0 {
            continue;
        }
        let f = features.as_ref().map(|f| f.get(i)).transpose()?;
        let lp = net.assignment(&t.input, f.as_ref())?;
        let mut q = vec![0.0f32; nr * nf];
        let mut rows = vec![0.0f32; nr];
        for (r, target) in t.soft_targets.iter().enumerate().take(nr) {
            for &(j, p) in target {
                q[r * nf + j] = p;
            }
            rows[r] = f32::from(u8::from(!target.is_empty()));
        }
        let q = Tensor::from_vec(q, (nr, nf), net.device())?;
        let rows = Tensor::from_vec(rows, (nr, 1), net.device())?;
        terms.push(((q * &lp)?.sum_all()? / -(labelled as f64))?);
        let h = (lp.exp()? * &lp)?.broadcast_mul(&rows)?.sum_all()?.neg()?;
        entropies.push(h);
    }
    let zero = Tensor::zeros((), candle_core::DType::F32, net.device())?;
    let loss = mean(&terms, &zero)?;
    let entropy = mean(&entropies, &zero)?;
    let losses = Losses {
        policy: loss.to_scalar::<f32>()? as f64,
        entropy: entropy.to_scalar::<f32>()? as f64,
        ..Losses::default()
    };
    Ok((loss, losses))
}

/// Backward, clip the global gradient norm to `max_norm`, step.
pub fn step(opt: &mut candle_nn::AdamW, vars: &[Var], loss: &Tensor, max_norm: f64) -> Result<f64> {
    let mut grads: GradStore = loss.backward()?;
    let mut sq = 0.0f64;
    for v in vars {
        if let Some(g) = grads.get(v) {
            sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
        }
    }
    let norm = sq.sqrt();
    if norm.is_finite() && norm > max_norm && max_norm > 0.0 {
        let scale = max_norm / norm;
        for v in vars {
            if let Some(g) = grads.remove(v) {
                grads.insert(v, (g * scale)?);
            }
        }
    }
    if norm.is_finite() {
        opt.step(&grads)?;
    }
    Ok(norm)
}
