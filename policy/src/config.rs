//! Network sizes. The defaults are the paper's scale; `NetConfig::cpu()` is the
//! reduced scale the shipped model is trained at on two CPU cores.

use serde::{Deserialize, Serialize};

use crate::PolicyError;

/// Total stride of SCNet (three stride-2 convolutions).
pub const SCNET_STRIDE: usize = 8;
/// Input channels: obstacle, explored free, robots, frontier, trajectory.
pub const MAP_CHANNELS: usize = 5;
/// Node class one-hot (robot, frontier) + geometry (x, y, extra) + the
/// frontier's information gain and its predicted gain (read only with
/// [`NetConfig::frontier_gain_radius_m`] and [`NetConfig::gain_predictor`]),
/// and a robot's heading as its cosine and sine (read only with
/// [`NetConfig::robot_heading`]); see [`NetConfig::node_columns`].
pub const NODE_INPUT: usize = 9;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetConfig {
    /// The joint map is max-pooled onto a square raster of this side before
    /// SCNet, cells. 480 on the paper's 480 x 480 grid means no resampling.
    pub raster_cells: usize,
    /// SCNet output channels C_h (also the node-encoder output width).
    pub feature_channels: usize,
    /// Key, query and value width of the graph attention.
    pub attention_width: usize,
    /// Self-attention layers per graph.
    pub self_layers: usize,
    /// FUNet pools the feature difference to `funet_pool x funet_pool` before
    /// flattening, so its MLP stays small at every raster size.
    pub funet_pool: usize,
    /// At most this many frontier clusters (the nearest by FMM distance) enter
    /// the graph.
    pub max_frontiers: usize,
    /// Past decisions kept as history nodes (robot positions and goals).
    pub history: usize,
    pub sinkhorn_iterations: usize,
    /// Distances enter the network divided by this, metres.
    pub distance_scale_m: f64,
    /// `false` is the NCM baseline: the same graph network without map
    /// features (geometry and FMM distance only).
    pub map_features: bool,
    /// The residual policy: the planner whose assignment the robot-frontier
    /// affinity starts from, so the untrained network is that planner and
    /// training learns corrections (`None`: the paper's network alone). A
    /// classical planner, or a search on one that reads nothing privileged
    /// (`lookahead-<planner>`, `predict-<planner>` with
    /// `residual_predictor`; `aim_eval::SearchPlanner`).
    pub residual_base: Option<String>,
    /// The occupancy predictor of a `predict-<planner>` residual base: the
    /// path of `aim predictor train`'s `predictor.safetensors` (relative
    /// paths from the working directory), or `"shipped"` for the predictor
    /// in the binary ([`crate::checkpoint::SHIPPED_PREDICTOR`]); loaded
    /// with the policy.
    pub residual_predictor: Option<String>,
    /// The robot and frontier self-attention layers score a pair with
    /// phi([k_j || q_i || d_ij]) on the straight-line distance between the
    /// two nodes, as the cross layers do, instead of the dot product alone:
    /// the frontier graph then sees how its frontiers group (the structure
    /// CoScan's k-means and mTSP's tours use). `false`: the paper's
    /// dot-product self-attention (every model trained before session 12).
    pub pairwise_distances: bool,
    /// Each frontier node also carries its information gain: ln(1 + the
    /// unknown area within this radius of its centre, m^2) / 5, the quantity
    /// the `utility` planner maximises (`None`: the paper's node geometry,
    /// every model trained before session 12).
    pub frontier_gain_radius_m: Option<f64>,
    /// The map features enter the node embeddings scaled by a learned gate
    /// that starts at 0 (requires `map_features`): the untrained network is
    /// then its NCM twin exactly, so it can start from an NCM model's weights
    /// (`TrainConfig::init_model`) and learn how much of the map to use.
    /// `false`: the features enter unscaled (every model before session 13).
    pub map_gate: bool,
    /// Each frontier node also carries its predicted information gain:
    /// ln(1 + the unknown area within `frontier_gain_radius_m` of its centre
    /// that this occupancy predictor (`aim predictor train`'s
    /// `predictor.safetensors`, relative paths from the working directory;
    /// `"shipped"`: the one in the binary)
    /// predicts free, m^2) / 5. It tells a dead end from a doorway, which
    /// the unknown area alone cannot (`None`: every model before session 16).
    pub gain_predictor: Option<String>,
    /// The network knows where the robots face: each robot node carries its
    /// heading (cosine, sine), and a robot's distance to a frontier is what
    /// it must turn to set off on its path there (15 degrees a step, as a
    /// 0.25 m step's worth of distance) plus the path's length. A robot
    /// sees 90 degrees ahead and turns half its steps (BENCHMARKS.md,
    /// "Turning less"), so the frontier behind it is further than its path.
    /// `false`: every model before session 32.
    pub robot_heading: bool,
}

impl Default for NetConfig {
    fn default() -> Self {
        Self {
            raster_cells: 480,
            feature_channels: 32,
            attention_width: 32,
            self_layers: 1,
            funet_pool: 4,
            max_frontiers: 32,
            history: 4,
            sinkhorn_iterations: 20,
            distance_scale_m: 20.0,
            map_features: true,
            residual_base: None,
            residual_predictor: None,
            pairwise_distances: false,
            frontier_gain_radius_m: None,
            map_gate: false,
            gain_predictor: None,
            robot_heading: false,
        }
    }
}

impl NetConfig {
    /// The reduced scale for CPU training: a 64 x 64 raster (0.75 m per
    /// pixel on a 48 m map), everything else as in the paper.
    pub fn cpu() -> Self {
        Self {
            raster_cells: 64,
            ..Self::default()
        }
    }

    /// Which of a node's [`NODE_INPUT`] values the network reads, in order:
    /// class and geometry always, the gain and the predicted gain with
    /// their options, the heading with [`NetConfig::robot_heading`].
    pub fn node_columns(&self) -> Vec<usize> {
        use crate::features::{GAIN, HEADING, PREDICTED_GAIN};
        let mut columns: Vec<usize> = (0..GAIN).collect();
        if self.frontier_gain_radius_m.is_some() {
            columns.push(GAIN);
        }
        if self.gain_predictor.is_some() {
            columns.push(PREDICTED_GAIN);
        }
        if self.robot_heading {
            columns.extend([HEADING, HEADING + 1]);
        }
        columns
    }

    /// How many of a node's [`NODE_INPUT`] values the network reads.
    pub fn node_inputs(&self) -> usize {
        self.node_columns().len()
    }

    /// Whether a model with config `from` can start a network with this
    /// config: the same config, or (with `map_gate`) its NCM twin (`from`
    /// without map features, otherwise the same), whose weights lack the
    /// gate, which keeps its initial 0: the start's behaviour exactly.
    pub fn warm_starts_from(&self, from: &NetConfig) -> bool {
        self == from
            || (self.map_gate
                && !from.map_features
                && *self
                    == NetConfig {
                        map_features: true,
                        map_gate: true,
                        ..from.clone()
                    })
    }

    pub fn feature_cells(&self) -> usize {
        self.raster_cells / SCNET_STRIDE
    }

    pub fn validate(&self) -> Result<(), PolicyError> {
        let bad = |reason: String| Err(PolicyError::Config(reason));
        if self.raster_cells == 0 || !self.raster_cells.is_multiple_of(SCNET_STRIDE) {
            return bad(format!(
                "raster_cells = {} must be a positive multiple of {SCNET_STRIDE}",
                self.raster_cells
            ));
        }
        if self.funet_pool == 0 || !self.feature_cells().is_multiple_of(self.funet_pool) {
            return bad(format!(
                "funet_pool = {} must divide raster_cells / {SCNET_STRIDE} = {}",
                self.funet_pool,
                self.feature_cells()
            ));
        }
        if self.feature_cells() < 2 {
            return bad(
                "raster_cells must be at least 16 (the MI network halves it four times)".into(),
            );
        }
        if self.feature_channels == 0 || self.attention_width == 0 {
            return bad("feature_channels and attention_width must be positive".into());
        }
        if let Some(base) = &self.residual_base {
            let search = aim_eval::deployable(base)
                .map_err(|e| PolicyError::Config(format!("residual_base: {e}")))?;
            if search.is_none() {
                aim_planners::classical(base, aim_planners::PlannerConfig::default())
                    .map_err(|e| PolicyError::Config(format!("residual_base: {e}")))?;
            }
        }
        let predict_base = self
            .residual_base
            .as_deref()
            .is_some_and(|b| b.starts_with(aim_eval::PREDICT_PREFIX));
        if predict_base != self.residual_predictor.is_some() {
            return bad(format!(
                "a {}<planner> residual_base needs residual_predictor, and residual_predictor needs such a base",
                aim_eval::PREDICT_PREFIX
            ));
        }
        if let Some(r) = self.frontier_gain_radius_m {
            if !(r.is_finite() && r > 0.0) {
                return bad(format!("frontier_gain_radius_m = {r} must be positive"));
            }
        }
        if self.gain_predictor.is_some() && self.frontier_gain_radius_m.is_none() {
            return bad(
                "gain_predictor needs frontier_gain_radius_m (the radius of the predicted gain)"
                    .into(),
            );
        }
        if self.map_gate && !self.map_features {
            return bad("map_gate needs map_features (it scales them)".into());
        }
        if self.max_frontiers == 0 {
            return bad("max_frontiers must be positive".into());
        }
        if self.sinkhorn_iterations == 0 {
            return bad("sinkhorn_iterations must be positive".into());
        }
        if !(self.distance_scale_m.is_finite() && self.distance_scale_m > 0.0) {
            return bad(format!(
                "distance_scale_m = {} must be positive",
                self.distance_scale_m
            ));
        }
        Ok(())
    }
}
