//! AimNet: SCNet + FUNet (asymmetric critic) + T_theta (MI estimator) + the
//! multi-agent decision network (node encoder, self and cross graph
//! attention, robot-frontier affinity, Sinkhorn).

use candle_core::{DType, Device, Module, Result, Tensor};
use candle_nn::VarBuilder;

use crate::config::{NetConfig, SCNET_STRIDE};
use crate::features::{Node, PolicyInput};
use crate::nets::attention::MASKED_SCORE;
use crate::nets::{
    log_sinkhorn, Affinity, CrossAttention, FuNet, MiNet, NodeEncoder, ScNet, SelfAttention,
};

/// A self-attention layer of the robot or frontier graph: the paper's dot
/// product, or (`NetConfig::pairwise_distances`) the distance-aware edge score
/// of the cross layers applied to the set and itself.
#[derive(Debug, Clone)]
enum SelfLayer {
    Dot(SelfAttention),
    Distance(CrossAttention),
}

impl SelfLayer {
    /// `distance` is the set's `[n * n]` pairwise distances (unused by `Dot`).
    fn forward(&self, nodes: &Tensor, distance: &[f32]) -> Result<Tensor> {
        match self {
            Self::Dot(layer) => layer.forward(nodes),
            Self::Distance(layer) => {
                let n = nodes.dim(0)?;
                let d = Tensor::from_slice(distance, (n, n), nodes.device())?;
                Ok(layer.forward(nodes, nodes, &d, None)?.0)
            }
        }
    }
}

#[derive(Debug, Clone)]
struct SelfLayers {
    robots: Vec<SelfLayer>,
    frontiers: Vec<SelfLayer>,
    past_robots: Vec<SelfLayer>,
    past_goals: Vec<SelfLayer>,
}

#[derive(Debug, Clone)]
pub struct AimNet {
    cfg: NetConfig,
    device: Device,
    scnet: ScNet,
    funet: FuNet,
    minet: MiNet,
    encoder: NodeEncoder,
    selfs: SelfLayers,
    past_robot_to_robot: CrossAttention,
    past_goal_to_frontier: CrossAttention,
    robot_to_frontier: CrossAttention,
    affinity: Affinity,
    /// `NetConfig::map_gate`: the map features' scale `[1]`, initially 0.
    map_gate: Option<Tensor>,
    residual: Option<Residual>,
}

/// The variable name of `NetConfig::map_gate`'s scale.
pub const MAP_GATE: &str = "map_gate";

/// The residual policy on a base planner: log-probabilities
/// `log_softmax(b * base + g * S(a))` over the reachable frontiers, with
/// `S(a)` the network's own Sinkhorn log-probabilities and `base_ij` 1 where
/// the base planner sends robot i to frontier j. The gain `g` starts at 0, so
/// the untrained network's most probable frontier is the base planner's for
/// every robot, and training learns corrections (residual policy learning,
/// Silver et al., 2018). The base term stays outside Sinkhorn because a base
/// planner may send two robots to one frontier, which Sinkhorn's marginals
/// would forbid.
#[derive(Debug, Clone)]
struct Residual {
    /// Log of `b`.
    log_base_weight: Tensor,
    gain: Tensor,
}

/// The base planner's choice starts this many nats ahead.
pub const INITIAL_BASE_WEIGHT: f64 = 3.0;

impl Residual {
    fn new(vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            log_base_weight: vb.get_with_hints(
                1,
                "log_base_weight",
                candle_nn::Init::Const(INITIAL_BASE_WEIGHT.ln()),
            )?,
            gain: vb.get_with_hints(1, "gain", candle_nn::Init::Const(0.0))?,
        })
    }

    fn forward(&self, network: &Tensor, mask: &Tensor, base: &Tensor) -> Result<Tensor> {
        let b = self.log_base_weight.exp()?.reshape((1, 1))?;
        let g = self.gain.reshape((1, 1))?;
        let logits = (base.broadcast_mul(&b)? + network.broadcast_mul(&g)?)?;
        // Unreachable pairs stay out whatever the gain.
        let logits = ((logits * mask)? + (mask.affine(-1.0, 1.0)? * MASKED_SCORE)?)?;
        candle_nn::ops::log_softmax(&logits, 1)
    }
}

/// `[n, columns]`: the inputs of every node the network reads.
fn nodes_tensor(nodes: &[Node], columns: &[usize], device: &Device) -> Result<Tensor> {
    let flat: Vec<f32> = nodes
        .iter()
        .flat_map(|n| columns.iter().map(|&c| n.input[c]))
        .collect();
    Tensor::from_vec(flat, (nodes.len(), columns.len()), device)
}

/// Bilinear interpolation weights of `nodes` on a `side x side` feature grid
/// (pixel (i, j) centred at (i + 0.5, j + 0.5), clamped at the border), as a
/// `[n, side * side]` matrix, so interpolation is one differentiable matmul.
pub fn interpolation_weights(nodes: &[Node], side: usize) -> Vec<f32> {
    let mut w = vec![0.0f32; nodes.len() * side * side];
    let max = (side - 1) as f64;
    for (n, node) in nodes.iter().enumerate() {
        let u = (node.raster_xy.0 / SCNET_STRIDE as f64 - 0.5).clamp(0.0, max);
        let v = (node.raster_xy.1 / SCNET_STRIDE as f64 - 0.5).clamp(0.0, max);
        let (x0, y0) = (u.floor() as usize, v.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(side - 1), (y0 + 1).min(side - 1));
        let (tx, ty) = ((u - x0 as f64) as f32, (v - y0 as f64) as f32);
        let row = &mut w[n * side * side..(n + 1) * side * side];
        row[y0 * side + x0] += (1.0 - tx) * (1.0 - ty);
        row[y0 * side + x1] += tx * (1.0 - ty);
        row[y1 * side + x0] += (1.0 - tx) * ty;
        row[y1 * side + x1] += tx * ty;
    }
    w
}

impl AimNet {
    pub fn new(cfg: &NetConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()
            .map_err(|e| candle_core::Error::Msg(e.to_string()))?;
        let node = 2 * cfg.feature_channels;
        let w = cfg.attention_width;
        // `distances`: the set's layers are distance-aware (robots and
        // frontiers with `pairwise_distances`; the history sets never).
        let layers = |name: &str, distances: bool| -> Result<Vec<SelfLayer>> {
            (0..cfg.self_layers)
                .map(|l| {
                    let vb = vb.pp(format!("self_{name}.{l}"));
                    Ok(if distances {
                        SelfLayer::Distance(CrossAttention::new(node, w, vb)?)
                    } else {
                        SelfLayer::Dot(SelfAttention::new(node, w, vb)?)
                    })
                })
                .collect()
        };
        let pairwise = cfg.pairwise_distances;
        Ok(Self {
            cfg: cfg.clone(),
            device: vb.device().clone(),
            scnet: ScNet::new(cfg, vb.pp("scnet"))?,
            funet: FuNet::new(cfg, vb.pp("funet"))?,
            minet: MiNet::new(vb.pp("mi"))?,
            encoder: NodeEncoder::new(cfg, vb.pp("node_encoder"))?,
            selfs: SelfLayers {
                robots: layers("robots", pairwise)?,
                frontiers: layers("frontiers", pairwise)?,
                past_robots: layers("past_robots", false)?,
                past_goals: layers("past_goals", false)?,
            },
            past_robot_to_robot: CrossAttention::new(node, w, vb.pp("cross_past_robots"))?,
            past_goal_to_frontier: CrossAttention::new(node, w, vb.pp("cross_past_goals"))?,
            robot_to_frontier: CrossAttention::new(node, w, vb.pp("cross_robots_frontiers"))?,
            affinity: Affinity::new(node, w, vb.pp("affinity"))?,
            map_gate: if cfg.map_gate {
                Some(vb.get_with_hints(1, MAP_GATE, candle_nn::Init::Const(0.0))?)
            } else {
                None
            },
            residual: if cfg.residual_base.is_some() {
                Some(Residual::new(vb.pp("residual"))?)
            } else {
                None
            },
        })
    }

    pub fn config(&self) -> &NetConfig {
        &self.cfg
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Stacks rasters (`[5, S, S]` each) into `[B, 5, S, S]`.
    pub fn rasters(&self, rasters: &[&[f32]], channels: usize) -> Result<Tensor> {
        let s = self.cfg.raster_cells;
        let plane = s * s;
        let mut flat = Vec::with_capacity(rasters.len() * channels * plane);
        for r in rasters {
            flat.extend_from_slice(&r[..channels * plane]);
        }
        Tensor::from_vec(flat, (rasters.len(), channels, s, s), &self.device)
    }

    /// SCNet: `[B, 5, S, S] -> [B, C, S/8, S/8]`.
    pub fn features(&self, rasters: &Tensor) -> Result<Tensor> {
        self.scnet.forward(rasters)
    }

    /// [`AimNet::features`] with the time of every stage (`aim bench policy`).
    pub fn features_timed(
        &self,
        rasters: &Tensor,
    ) -> Result<(Tensor, crate::nets::encoders::ForwardTimes)> {
        self.scnet.forward_timed(rasters)
    }

    /// State value `[B]`: FUNet(F - F_hat) with the privileged features, or
    /// FUNet(F) without (the `--no-privileged` ablation and deployment).
    pub fn value(&self, features: &Tensor, privileged: Option<&Tensor>) -> Result<Tensor> {
        match privileged {
            Some(f_hat) => self.funet.forward(&(features - f_hat)?),
            None => self.funet.forward(features),
        }
    }

    pub fn mi(&self) -> &MiNet {
        &self.minet
    }

    fn node_features(&self, nodes: &[Node], features: Option<&Tensor>) -> Result<Tensor> {
        let c = self.cfg.feature_channels;
        let encoded = self.encoder.forward(&nodes_tensor(
            nodes,
            &self.cfg.node_columns(),
            &self.device,
        )?)?;
        let rep = match (features, self.cfg.map_features) {
            (Some(f), true) => {
                let side = self.cfg.feature_cells();
                let w = Tensor::from_vec(
                    interpolation_weights(nodes, side),
                    (nodes.len(), side * side),
                    &self.device,
                )?;
                let rep = w.matmul(&f.reshape((c, side * side))?.t()?)?;
                match &self.map_gate {
                    Some(gate) => rep.broadcast_mul(&gate.reshape((1, 1))?)?,
                    None => rep,
                }
            }
            _ => Tensor::zeros((nodes.len(), c), DType::F32, &self.device)?,
        };
        Tensor::cat(&[&encoded, &rep], 1)
    }

    /// Log assignment probabilities `[n_r, n_f]` for one decision. `features`
    /// is this decision's SCNet output `[C, h, w]` (unused by NCM).
    pub fn assignment(&self, input: &PolicyInput, features: Option<&Tensor>) -> Result<Tensor> {
        let (nr, nf) = (input.robot_count(), input.frontier_count());
        let dev = &self.device;
        let mut robots = self.node_features(&input.robots, features)?;
        let mut frontiers = self.node_features(&input.frontiers, features)?;
        let mut past_robots = self.node_features(&input.past_robots, features)?;
        let mut past_goals = self.node_features(&input.past_goals, features)?;
        for l in 0..self.cfg.self_layers {
            robots = self.selfs.robots[l].forward(&robots, &input.robot_robot)?;
            frontiers = self.selfs.frontiers[l].forward(&frontiers, &input.frontier_frontier)?;
            past_robots = self.selfs.past_robots[l].forward(&past_robots, &[])?;
            past_goals = self.selfs.past_goals[l].forward(&past_goals, &[])?;
        }
        let (npr, npg) = (input.past_robots.len(), input.past_goals.len());
        let d_rp = Tensor::from_slice(&input.robot_past, (nr, npr), dev)?;
        let (robots, _) = self
            .past_robot_to_robot
            .forward(&robots, &past_robots, &d_rp, None)?;
        let d_fp = Tensor::from_slice(&input.frontier_past, (nf, npg), dev)?;
        let (frontiers, _) =
            self.past_goal_to_frontier
                .forward(&frontiers, &past_goals, &d_fp, None)?;
        let d_rf = if self.cfg.robot_heading {
            let travel: Vec<f32> = input
                .robot_frontier
                .iter()
                .zip(&input.robot_frontier_turn)
                .map(|(d, t)| d + t)
                .collect();
            Tensor::from_vec(travel, (nr, nf), dev)?
        } else {
            Tensor::from_slice(&input.robot_frontier, (nr, nf), dev)?
        };
        let mask: Vec<f32> = input
            .reachable
            .iter()
            .map(|&r| f32::from(u8::from(r)))
            .collect();
        let mask = Tensor::from_vec(mask, (nr, nf), dev)?;
        let (frontiers, _) = self.robot_to_frontier.forward(
            &frontiers,
            &robots,
            &d_rf.t()?.contiguous()?,
            Some(&mask.t()?.contiguous()?),
        )?;
        let affinity = self.affinity.forward(&robots, &frontiers, &d_rf, &mask)?;
        let network = log_sinkhorn(&affinity, self.cfg.sinkhorn_iterations)?;
        match &self.residual {
            Some(residual) => {
                let base = Tensor::from_slice(&input.base_choice, (nr, nf), dev)?;
                residual.forward(&network, &mask, &base)
            }
            None => Ok(network),
        }
    }
}
