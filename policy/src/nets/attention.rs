//! Graph attention. Self layers: dot-product attention inside one node set.
//! Cross layers: attention from one node set to another with the score
//! phi([k_j || q_i || d_ij]), phi an MLP and d_ij a distance (FMM geodesic
//! for robots -> frontiers). Both update a node as v + rho([v || aggregate]).

use candle_core::{Module, Result, Tensor, D};
use candle_nn::{linear_no_bias, ops::softmax, Linear, VarBuilder};

use super::Mlp;

/// Added to the score of masked pairs (finite, so a fully masked row stays
/// a valid softmax).
pub const MASKED_SCORE: f64 = -1e4;

#[derive(Debug, Clone)]
struct Projections {
    key: Linear,
    query: Linear,
    value: Linear,
    rho: Mlp,
}

impl Projections {
    fn new(node: usize, width: usize, vb: &VarBuilder) -> Result<Self> {
        Ok(Self {
            key: linear_no_bias(node, width, vb.pp("key"))?,
            query: linear_no_bias(node, width, vb.pp("query"))?,
            value: linear_no_bias(node, width, vb.pp("value"))?,
            rho: Mlp::new(&[node + width, node, node], vb.pp("rho"))?,
        })
    }

    fn update(&self, nodes: &Tensor, aggregate: &Tensor) -> Result<Tensor> {
        nodes + self.rho.forward(&Tensor::cat(&[nodes, aggregate], 1)?)?
    }
}

#[derive(Debug, Clone)]
pub struct SelfAttention {
    p: Projections,
    scale: f64,
}

impl SelfAttention {
    pub fn new(node: usize, width: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            p: Projections::new(node, width, &vb)?,
            scale: 1.0 / (width as f64).sqrt(),
        })
    }

    /// `[n, d] -> [n, d]`; an empty node set passes through.
    pub fn forward(&self, nodes: &Tensor) -> Result<Tensor> {
        if nodes.dim(0)? == 0 {
            return Ok(nodes.clone());
        }
        let k = self.p.key.forward(nodes)?;
        let q = self.p.query.forward(nodes)?;
        let u = self.p.value.forward(nodes)?;
        let scores = (q.matmul(&k.t()?)? * self.scale)?;
        let a = softmax(&scores, D::Minus1)?;
        self.p.update(nodes, &a.matmul(&u)?)
    }
}

/// Robot-frontier affinity: the cross-attention edge score
/// phi([k_j || q_i || d_ij]) alone (the last cross layer; its node update
/// would be unused).
#[derive(Debug, Clone)]
pub struct Affinity {
    key: Linear,
    query: Linear,
    phi: Mlp,
    width: usize,
    /// Log of the weight of a direct `-d_ij` term.
    log_distance_weight: Tensor,
}

/// The affinity starts as this much `-d_ij` (a nearest-frontier prior), so an
/// untrained network already prefers near frontiers and learning refines it.
const INITIAL_DISTANCE_WEIGHT: f64 = 4.0;

impl Affinity {
    pub fn new(node: usize, width: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            key: linear_no_bias(node, width, vb.pp("key"))?,
            query: linear_no_bias(node, width, vb.pp("query"))?,
            phi: Mlp::without_output_bias(&[2 * width + 1, width, 1], vb.pp("phi"))?,
            width,
            log_distance_weight: vb.get_with_hints(
                1,
                "log_distance_weight",
                candle_nn::Init::Const(INITIAL_DISTANCE_WEIGHT.ln()),
            )?,
        })
    }

    /// `[ni, nj]` scores phi([k_j || q_i || d_ij]) - w d_ij, masked pairs set to [`MASKED_SCORE`].
    pub fn forward(
        &self,
        targets: &Tensor,
        sources: &Tensor,
        distance: &Tensor,
        mask: &Tensor,
    ) -> Result<Tensor> {
        let e = edge_scores(
            &self.query,
            &self.key,
            &self.phi,
            self.width,
            targets,
            sources,
            distance,
        )?;
        let w = self.log_distance_weight.exp()?.reshape((1, 1))?;
        let e = (e - distance.broadcast_mul(&w)?)?;
        (e * mask)? + (mask.affine(-1.0, 1.0)? * MASKED_SCORE)?
    }
}

fn edge_scores(
    query: &Linear,
    key: &Linear,
    phi: &Mlp,
    w: usize,
    targets: &Tensor,
    sources: &Tensor,
    distance: &Tensor,
) -> Result<Tensor> {
    let (ni, nj) = (targets.dim(0)?, sources.dim(0)?);
    let q = query
        .forward(targets)?
        .unsqueeze(1)?
        .broadcast_as((ni, nj, w))?;
    let k = key
        .forward(sources)?
        .unsqueeze(0)?
        .broadcast_as((ni, nj, w))?;
    let d = distance.unsqueeze(2)?;
    let pairs = Tensor::cat(&[&k, &q, &d], 2)?.reshape((ni * nj, 2 * w + 1))?;
    phi.forward(&pairs)?.reshape((ni, nj))
}

#[derive(Debug, Clone)]
pub struct CrossAttention {
    p: Projections,
    phi: Mlp,
    width: usize,
}

impl CrossAttention {
    pub fn new(node: usize, width: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            p: Projections::new(node, width, &vb)?,
            phi: Mlp::without_output_bias(&[2 * width + 1, width, 1], vb.pp("phi"))?,
            width,
        })
    }

    /// Edge scores phi([k_j || q_i || d_ij]) for targets `[ni, d]`, sources
    /// `[nj, d]`, distances `[ni, nj]`: `[ni, nj]`.
    pub fn scores(&self, targets: &Tensor, sources: &Tensor, distance: &Tensor) -> Result<Tensor> {
        edge_scores(
            &self.p.query,
            &self.p.key,
            &self.phi,
            self.width,
            targets,
            sources,
            distance,
        )
    }

    /// Updates `targets` from `sources`; `mask` (`[ni, nj]`, 1 = edge, 0 = no
    /// edge) is optional. Returns the new targets and the (masked) edge scores.
    pub fn forward(
        &self,
        targets: &Tensor,
        sources: &Tensor,
        distance: &Tensor,
        mask: Option<&Tensor>,
    ) -> Result<(Tensor, Tensor)> {
        let (ni, nj) = (targets.dim(0)?, sources.dim(0)?);
        if ni == 0 || nj == 0 {
            let empty = Tensor::zeros((ni, nj), targets.dtype(), targets.device())?;
            return Ok((targets.clone(), empty));
        }
        let mut e = self.scores(targets, sources, distance)?;
        if let Some(m) = mask {
            // e * m + MASKED * (1 - m)
            e = ((e * m)? + ((m.affine(-1.0, 1.0)? * MASKED_SCORE)?))?;
        }
        let a = softmax(&e, D::Minus1)?;
        let u = self.p.value.forward(sources)?;
        Ok((self.p.update(targets, &a.matmul(&u)?)?, e))
    }
}
