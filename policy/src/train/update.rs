//! One gradient step on a minibatch: behaviour cloning or PPO, plus the value
//! loss (asymmetric critic) and the Donsker-Varadhan MI loss; or DAgger's
//! cross-entropy on the rollout teacher's soft targets.

use candle_core::{backprop::GradStore, Result, Tensor, Var, D};

use super::adam::Adam;
use super::rollout::Transition;
use super::{DaggerTarget, TrainConfig};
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

/// DAgger's loss on a minibatch of labelled transitions, per
/// [`TrainConfig::dagger_target`], averaged over labelled robots, then over
/// transitions; the entropy of the labelled robots' distributions is
/// reported beside it.
pub fn dagger_loss(
    net: &AimNet,
    batch: &[&Transition],
    cfg: &TrainConfig,
) -> Result<(Tensor, Losses)> {
    let features = if net.config().map_features {
        let partial: Vec<&[f32]> = batch.iter().map(|t| t.input.raster.as_slice()).collect();
        Some(net.features(&net.rasters(&partial, MAP_CHANNELS)?)?)
    } else {
        None
    };
    let dev = net.device();
    let mut terms = Vec::new();
    let mut entropies = Vec::new();
    for (i, t) in batch.iter().enumerate() {
        let (nr, nf) = (t.input.robot_count(), t.input.frontier_count());
        let labelled = t.scores.iter().filter(|s| !s.is_empty()).count();
        if labelled == 0 || nf == 0 {
            continue;
        }
        let f = features.as_ref().map(|f| f.get(i)).transpose()?;
        let lp = net.assignment(&t.input, f.as_ref())?;
        let mut rows = vec![0.0f32; nr];
        for (r, s) in t.scores.iter().enumerate().take(nr) {
            rows[r] = f32::from(u8::from(!s.is_empty()));
        }
        let rows = Tensor::from_vec(rows, (nr, 1), dev)?;
        let term = match cfg.dagger_target {
            DaggerTarget::SoftArgmin => {
                let soft = super::rollout::soft_targets(&t.scores, cfg.soft_target_steps);
                let q = dense(&soft, nr, nf, dev)?;
                ((q * &lp)?.sum_all()? / -(labelled as f64))?
            }
            DaggerTarget::ExpectedSteps => expected_steps_term(
                &lp,
                &t.scores,
                cfg.expected_scale_steps,
                cfg.expected_clip_steps,
            )?,
        };
        terms.push(term);
        let h = (lp.exp()? * &lp)?.broadcast_mul(&rows)?.sum_all()?.neg()?;
        entropies.push(h);
    }
    let zero = Tensor::zeros((), candle_core::DType::F32, dev)?;
    let loss = mean(&terms, &zero)?;
    let entropy = mean(&entropies, &zero)?;
    let losses = Losses {
        policy: loss.to_scalar::<f32>()? as f64,
        entropy: entropy.to_scalar::<f32>()? as f64,
        ..Losses::default()
    };
    Ok((loss, losses))
}

/// `(node, value)` lists per robot as a dense `[nr, nf]` matrix (0 elsewhere).
fn dense(
    per_robot: &[Vec<(usize, f32)>],
    nr: usize,
    nf: usize,
    dev: &candle_core::Device,
) -> Result<Tensor> {
    let mut m = vec![0.0f32; nr * nf];
    for (r, row) in per_robot.iter().enumerate().take(nr) {
        for &(j, v) in row {
            if j < nf {
                m[r * nf + j] = v;
            }
        }
    }
    Tensor::from_vec(m, (nr, nf), dev)
}

/// [`DaggerTarget::ExpectedSteps`] for one decision, averaged over its
/// labelled robots: per robot with candidate set C and log-probabilities
/// `lp`, the mean over C of
/// `((lp_j - mean_C lp) - t_j)^2` with `t_j = -clip(s_j - mean_C s) / scale`,
/// plus `-log sum_C exp(lp_j)` (the teacher only ever chooses within C).
/// Least squares makes the logit differences the conditional mean of the
/// rollout differences given the network's input.
pub fn expected_steps_term(
    lp: &Tensor,
    scores: &[Vec<(usize, f32)>],
    scale_steps: f64,
    clip_steps: f64,
) -> Result<Tensor> {
    let (nr, nf) = lp.dims2()?;
    let dev = lp.device();
    let mut member = vec![0.0f32; nr * nf];
    let mut target = vec![0.0f32; nr * nf];
    let mut inv_count = vec![0.0f32; nr];
    let mut labelled = 0usize;
    for (r, row) in scores.iter().enumerate().take(nr) {
        let row: Vec<(usize, f32)> = row.iter().copied().filter(|&(j, _)| j < nf).collect();
        if row.is_empty() {
            continue;
        }
        labelled += 1;
        let mean = row.iter().map(|&(_, s)| f64::from(s)).sum::<f64>() / row.len() as f64;
        for &(j, s) in &row {
            member[r * nf + j] = 1.0;
            let d = (f64::from(s) - mean).clamp(-clip_steps, clip_steps);
            target[r * nf + j] = (-d / scale_steps) as f32;
        }
        inv_count[r] = 1.0 / row.len() as f32;
    }
    if labelled == 0 {
        return Tensor::zeros((), lp.dtype(), dev);
    }
    let member = Tensor::from_vec(member, (nr, nf), dev)?;
    let target = Tensor::from_vec(target, (nr, nf), dev)?;
    let inv_count = Tensor::from_vec(inv_count, (nr, 1), dev)?;
    let in_set = (lp * &member)?;
    let row_mean = in_set.sum_keepdim(1)?.broadcast_mul(&inv_count)?;
    let centred = (lp.broadcast_sub(&row_mean)? * &member)?;
    let squares = (centred - target)?
        .sqr()?
        .sum_keepdim(1)?
        .broadcast_mul(&inv_count)?
        .sum_all()?;
    // Rows without a label have no members: their mass term is skipped by
    // giving them mass 1 (log 1 = 0).
    let labelled_rows = inv_count.gt(0.0)?.to_dtype(lp.dtype())?;
    let mass = ((lp.exp()? * &member)?.sum_keepdim(1)? + labelled_rows.affine(-1.0, 1.0)?)?;
    let mass_term = mass.clamp(1e-12, 1.0)?.log()?.sum_all()?.neg()?;
    (squares + mass_term)? / labelled as f64
}

/// Backward, clip the global gradient norm to `max_norm`, step.
pub fn step(opt: &mut Adam, loss: &Tensor, max_norm: f64) -> Result<f64> {
    let mut grads: GradStore = loss.backward()?;
    let mut sq = 0.0f64;
    for v in opt.vars() {
        if let Some(g) = grads.get(v) {
            sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
        }
    }
    let norm = sq.sqrt();
    if norm.is_finite() && norm > max_norm && max_norm > 0.0 {
        let scale = max_norm / norm;
        let vars: Vec<Var> = opt.vars().cloned().collect();
        for v in &vars {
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

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor, Var};
    use candle_nn::Optimizer;

    use super::expected_steps_term;

    /// Log-probabilities of one robot over three frontiers from logits.
    fn log_probs(logits: &Tensor) -> Tensor {
        candle_nn::ops::log_softmax(logits, 1).unwrap()
    }

    #[test]
    fn logits_that_match_the_score_differences_cost_only_the_outside_mass() {
        let dev = Device::Cpu;
        // Candidates 0 and 1 (2 nats apart = 16 steps at 8 steps a nat),
        // frontier 2 outside the set and far down.
        let logits = Tensor::new(&[[1.0f32, -1.0, -30.0]], &dev).unwrap();
        let scores = vec![vec![(0, 100.0f32), (1, 116.0)]];
        let loss = expected_steps_term(&log_probs(&logits), &scores, 8.0, 48.0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(loss.abs() < 1e-4, "{loss}");
        // The same differences with mass outside the set cost more.
        let leaky = Tensor::new(&[[1.0f32, -1.0, 1.0]], &dev).unwrap();
        let leak = expected_steps_term(&log_probs(&leaky), &scores, 8.0, 48.0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(leak > 0.3, "{leak}");
        // Unlabelled robots add nothing.
        let two = Tensor::new(&[[1.0f32, -1.0, -30.0], [5.0, 0.0, 0.0]], &dev).unwrap();
        let with_unlabelled = expected_steps_term(
            &log_probs(&two),
            &[scores[0].clone(), Vec::new()],
            8.0,
            48.0,
        )
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
        assert!((with_unlabelled - loss).abs() < 1e-5);
    }

    #[test]
    fn fitted_on_noisy_labels_the_logits_learn_the_expected_steps() {
        // Candidate 0 is best in three worlds of four by 4 steps and worse
        // in the fourth by 40: most often best, but 7 steps worse on average.
        // A soft-argmin target would prefer it; the expected-steps fit must
        // not.
        let dev = Device::Cpu;
        let logits =
            Var::from_tensor(&Tensor::zeros((1, 3), candle_core::DType::F32, &dev).unwrap())
                .unwrap();
        let mut opt = candle_nn::AdamW::new(
            vec![logits.clone()],
            candle_nn::ParamsAdamW {
                lr: 0.05,
                weight_decay: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        let labels = [
            vec![(0, 96.0f32), (1, 100.0)],
            vec![(0, 96.0), (1, 100.0)],
            vec![(0, 96.0), (1, 100.0)],
            vec![(0, 140.0), (1, 100.0)],
        ];
        for step in 0..3000 {
            let scores = vec![labels[step % 4].clone()];
            let loss =
                expected_steps_term(&log_probs(logits.as_tensor()), &scores, 8.0, 48.0).unwrap();
            opt.backward_step(&loss).unwrap();
        }
        let l = logits.as_tensor().to_vec2::<f32>().unwrap()[0].clone();
        // Expected difference s0 - s1 = (3 * -4 + 40) / 4 = +7 steps, so
        // logit 0 - logit 1 = -7 / 8 nats (up to the optimiser's noise).
        let d = l[0] - l[1];
        assert!((d + 7.0 / 8.0).abs() < 0.1, "logit difference {d}");
        assert!(
            l[2] < l[0].min(l[1]),
            "the outside frontier stays down: {l:?}"
        );
    }
}
