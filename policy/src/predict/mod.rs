//! A learned predictor of the map just past the frontiers (occupancy
//! anticipation): from the joint map alone, whether each unknown cell of the
//! imagined band ([`aim_sim::imagined_band`], one sensor range past the known
//! free space) is free. The rollout teacher searches the world it predicts
//! (`aim eval` row `predict-<base>`, [`aim_sim::ExplorationEnv::predicted`]).
//!
//! Session 13's probe is the ceiling: with the true band the search is 15 %
//! faster than CoScan; with every band cell imagined free it is 13 % slower.
//!
//! - [`net`]: the U-Net.
//! - [`data`]: windows of joint maps from simulated exploration, with the
//!   ground truth of their band (the supervision).
//! - [`train`]: `aim predictor train`, resumable, with validation metrics
//!   and curves.
//! - [`MapPredictor`]: weights + JSON on disk, and the [`OccupancyPredictor`]
//!   the simulator's predicted world calls.

pub mod bench;
pub mod data;
pub mod net;
pub mod train;

use std::path::Path;

use aim_mapping::{CellState, OccupancyGrid};
use aim_sim::{imagined_band, OccupancyPredictor, SimError};
use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::checkpoint::meta_path;
use crate::PolicyError;
use data::{DataConfig, Window};
use net::{OccupancyNet, INPUT_CHANNELS, STRIDE};

pub const FORMAT: &str = "aim-predictor/1";

/// The shipped predictor's weights and metadata ([`MapPredictor::shipped`]).
const SHIPPED_WEIGHTS: &[u8] = include_bytes!("../../models/predictor.safetensors");
const SHIPPED_META: &str = include_str!("../../models/predictor.json");

/// The predictor's shape and how it is read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictorConfig {
    /// U-Net channels, full resolution to stride 8.
    pub widths: [usize; 4],
    /// The band predicted: unknown space this far from known free space,
    /// metres (the rollout world's horizon).
    pub horizon_m: f64,
    /// The grid resolution trained on; other grids are refused.
    pub resolution_m: f64,
    /// A cell is predicted free above this probability.
    pub threshold: f32,
    /// Known map kept around the band when predicting, cells.
    pub context_cells: usize,
}

impl Default for PredictorConfig {
    fn default() -> Self {
        Self {
            widths: [16, 32, 48, 64],
            horizon_m: aim_sim::sensor::SensorConfig::default().range_m,
            resolution_m: aim_sim::world::WORLD_RESOLUTION_M,
            threshold: 0.5,
            context_cells: 32,
        }
    }
}

impl PredictorConfig {
    pub fn validate(&self) -> Result<(), PolicyError> {
        let bad = |m: String| Err(PolicyError::Config(format!("predictor: {m}")));
        if self.widths.contains(&0) {
            return bad(format!("widths {:?} must all be positive", self.widths));
        }
        aim_sim::check_imagined_horizon(self.horizon_m)?;
        if !(self.resolution_m.is_finite() && self.resolution_m > 0.0) {
            return bad(format!(
                "resolution_m {} must be positive",
                self.resolution_m
            ));
        }
        if !(self.threshold > 0.0 && self.threshold < 1.0) {
            return bad(format!("threshold {} must be in (0, 1)", self.threshold));
        }
        Ok(())
    }
}

/// How well the predictor does on the validation windows' band cells.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BandMetrics {
    pub band_cells: usize,
    /// Mean binary cross-entropy, nats.
    pub loss: f64,
    /// Cells predicted right at the threshold.
    pub accuracy: f64,
    /// The truly free share: the accuracy of calling every band cell free
    /// (the optimistic imagined world).
    pub free_fraction: f64,
    /// Of the cells predicted free, truly free; of the truly free, predicted
    /// free.
    pub free_precision: f64,
    pub free_recall: f64,
    /// What the search reads, whatever the target: the band of the world it
    /// would roll out in (the spread through cells predicted free) against
    /// the peeked world's band (the spread through truly free cells), both
    /// inside each window. Of the cells in either, the share in both (1:
    /// the search sees the peek), and the predicted world's cells per peeked
    /// world's cell (below 1: the prediction closes doorways; above:
    /// opens walls). 0 in metrics written before they were measured.
    #[serde(default)]
    pub world_iou: f64,
    #[serde(default)]
    pub world_cells_ratio: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictorMeta {
    pub format: String,
    pub net: PredictorConfig,
    pub training_command: String,
    /// `git describe` of the tree that trained it, or "unknown".
    pub commit: String,
    pub data: DataConfig,
    pub epochs_done: usize,
    /// After the last epoch.
    pub validation: Option<BandMetrics>,
    /// The full training configuration.
    pub train: serde_json::Value,
    /// A checkpoint taken inside epoch `epochs_done + 1`: how far it got
    /// (`aim predictor train` writes these to `checkpoint.safetensors`; a
    /// finished epoch's file has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partial: Option<PartialEpoch>,
}

/// Where a checkpoint inside an epoch stopped: a resumed run skips the
/// minibatches done (drawing the same shuffle and symmetries) and goes on
/// with the running loss.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialEpoch {
    pub batches_done: usize,
    /// Summed cross-entropy of the band cells so far, nats, and those cells.
    pub loss_sum: f64,
    pub cells_sum: f64,
    /// Seconds spent in the epoch so far.
    pub secs: f64,
}

impl PredictorMeta {
    pub fn new(net: PredictorConfig) -> Self {
        Self {
            format: FORMAT.into(),
            net,
            training_command: String::new(),
            commit: "unknown".into(),
            data: DataConfig::default(),
            epochs_done: 0,
            validation: None,
            train: serde_json::Value::Null,
            partial: None,
        }
    }
}

/// The network, its variables and metadata.
pub struct MapPredictor {
    pub net: OccupancyNet,
    pub varmap: VarMap,
    pub meta: PredictorMeta,
}

impl std::fmt::Debug for MapPredictor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MapPredictor")
            .field("meta", &self.meta)
            .finish_non_exhaustive()
    }
}

impl MapPredictor {
    /// Fresh weights, deterministic in `seed` (Kaiming-uniform weights for
    /// the ReLUs, zero biases).
    pub fn init(meta: PredictorMeta, seed: u64) -> Result<Self, PolicyError> {
        meta.net.validate()?;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let net = OccupancyNet::new(meta.net.widths, vb)?;
        let mut vars = named_vars(&varmap)?;
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        for (_, var) in vars {
            let dims = var.dims().to_vec();
            let n: usize = dims.iter().product();
            let values: Vec<f32> = if dims.len() == 1 {
                vec![0.0; n]
            } else {
                let fan_in: usize = dims[1..].iter().product();
                let bound = (6.0f32 / fan_in as f32).sqrt();
                (0..n).map(|_| rng.random_range(-bound..bound)).collect()
            };
            var.set(&Tensor::from_vec(values, dims, &Device::Cpu)?)?;
        }
        Ok(Self { net, varmap, meta })
    }

    /// Loads `weights` (`.safetensors`) and its `.json` next to it.
    pub fn load(weights: &Path) -> Result<Self, PolicyError> {
        let err = |reason: String| PolicyError::Checkpoint {
            path: weights.display().to_string(),
            reason,
        };
        let meta_file = meta_path(weights);
        let text = std::fs::read_to_string(&meta_file)
            .map_err(|e| err(format!("reading {}: {e}", meta_file.display())))?;
        let tensors = candle_core::safetensors::load(weights, &Device::Cpu)
            .map_err(|e| err(e.to_string()))?;
        Self::from_parts(&text, &tensors).map_err(err)
    }

    /// The predictor shipped in the binary (`policy/models/predictor.*`, a
    /// copy of `benchmarks/predictor`, session 14's): what a `predict-`
    /// search uses when no predictor file is named.
    pub fn shipped() -> Result<Self, PolicyError> {
        let err = |reason: String| PolicyError::Checkpoint {
            path: "the shipped predictor (policy/models/predictor.safetensors)".into(),
            reason,
        };
        let tensors = candle_core::safetensors::load_buffer(SHIPPED_WEIGHTS, &Device::Cpu)
            .map_err(|e| err(e.to_string()))?;
        Self::from_parts(SHIPPED_META, &tensors).map_err(err)
    }

    /// The identity of the shipped predictor, weights and metadata: their
    /// 64-bit FNV-1a digest, `"fnv1a64:<16 hex digits>"`. A model naming
    /// `"shipped"` records it ([`crate::ModelMeta::shipped_predictor`]).
    pub fn shipped_digest() -> String {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for &b in SHIPPED_WEIGHTS.iter().chain(SHIPPED_META.as_bytes()) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        format!("fnv1a64:{h:016x}")
    }

    /// The predictor of a metadata text and its tensors by name, or why not.
    fn from_parts(
        meta: &str,
        tensors: &std::collections::HashMap<String, Tensor>,
    ) -> Result<Self, String> {
        let meta: PredictorMeta = serde_json::from_str(meta).map_err(|e| e.to_string())?;
        if meta.format != FORMAT {
            return Err(format!(
                "format {:?}, this build reads {FORMAT:?}",
                meta.format
            ));
        }
        let predictor = Self::init(meta, 0).map_err(|e| e.to_string())?;
        for (name, var) in named_vars(&predictor.varmap).map_err(|e| e.to_string())? {
            let t = tensors
                .get(&name)
                .ok_or_else(|| format!("weights lack tensor {name}"))?;
            if t.dims() != var.dims() {
                return Err(format!(
                    "tensor {name} has shape {:?}, the config expects {:?}",
                    t.dims(),
                    var.dims()
                ));
            }
            var.set(t).map_err(|e| e.to_string())?;
        }
        Ok(predictor)
    }

    /// Writes the weights and the metadata, each through a temporary file
    /// and a rename (an interrupted save never leaves a half-written file;
    /// one between the two renames leaves new weights beside the previous
    /// epoch's metadata, and a resume then repeats that epoch).
    pub fn save(&self, weights: &Path) -> Result<(), PolicyError> {
        if let Some(dir) = weights.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let tmp = weights.with_extension("safetensors.tmp");
        self.varmap.save(&tmp)?;
        let meta_tmp = weights.with_extension("json.tmp");
        std::fs::write(&meta_tmp, serde_json::to_string_pretty(&self.meta)?)?;
        std::fs::rename(&tmp, weights)?;
        std::fs::rename(&meta_tmp, meta_path(weights))?;
        Ok(())
    }

    pub fn parameter_count(&self) -> usize {
        self.varmap.all_vars().iter().map(|v| v.elem_count()).sum()
    }

    /// Logits `[B, 1, H, W]` of `windows` (all the same size), each seen
    /// through its symmetry; with the targets and band masks. `training`:
    /// through [`OccupancyNet::forward_train`] (for a backward pass), else
    /// the prediction's own forward pass.
    fn batch(
        &self,
        windows: &[(&Window, u8)],
        training: bool,
    ) -> Result<(Tensor, Vec<f32>, Vec<f32>), PolicyError> {
        let (w, h) = (windows[0].0.width, windows[0].0.height);
        let mut input = Vec::with_capacity(windows.len() * INPUT_CHANNELS * w * h);
        let (mut target, mut mask) = (Vec::new(), Vec::new());
        for (win, symmetry) in windows {
            win.planes(
                *symmetry,
                self.meta.data.target,
                &mut input,
                &mut target,
                &mut mask,
            );
        }
        let input = Tensor::from_vec(input, (windows.len(), INPUT_CHANNELS, h, w), &Device::Cpu)?;
        let logits = if training {
            self.net.forward_train(&input)?
        } else {
            self.net.forward(&input)?
        };
        Ok((logits, target, mask))
    }

    /// The probability that each cell of `joint` is free, for the unknown
    /// cells of its imagined band (0 elsewhere).
    pub fn free_probability(&self, joint: &OccupancyGrid) -> Result<Vec<f32>, PolicyError> {
        let g = *joint.geometry();
        if (g.resolution_m - self.meta.net.resolution_m).abs() > 1e-9 {
            return Err(PolicyError::Config(format!(
                "the predictor was trained on {} m cells, the map has {} m cells",
                self.meta.net.resolution_m, g.resolution_m
            )));
        }
        let depth = imagined_band(joint, self.meta.net.horizon_m);
        let mut out = vec![0.0f32; g.len()];
        let band = |i: usize| depth[i] != u32::MAX && joint.cells()[i] == CellState::Unknown;
        let (mut x0, mut y0, mut x1, mut y1) = (i32::MAX, i32::MAX, i32::MIN, i32::MIN);
        for i in (0..g.len()).filter(|&i| band(i)) {
            let c = g.cell_at_index(i);
            (x0, y0, x1, y1) = (x0.min(c.x), y0.min(c.y), x1.max(c.x), y1.max(c.y));
        }
        if x0 > x1 {
            return Ok(out);
        }
        let m = self.meta.net.context_cells as i32;
        let round_up = |n: i32| (n as usize).div_ceil(STRIDE) * STRIDE;
        let (w, h) = (round_up(x1 - x0 + 1 + 2 * m), round_up(y1 - y0 + 1 + 2 * m));
        let corner = (x0 - m, y0 - m);
        let window = Window::cut(joint, &depth, None, corner, (w, h));
        let (logits, _, _) = self.batch(&[(&window, 0)], false)?;
        let p = candle_nn::ops::sigmoid(&logits)?
            .flatten_all()?
            .to_vec1::<f32>()?;
        for y in 0..h {
            for x in 0..w {
                if !window.in_band(x, y) {
                    continue;
                }
                let c = aim_mapping::Cell::new(corner.0 + x as i32, corner.1 + y as i32);
                if let Some(i) = g.index(c) {
                    out[i] = p[y * w + x];
                }
            }
        }
        Ok(out)
    }
}

/// The variables by name (a `Var` clone shares its storage).
fn named_vars(varmap: &VarMap) -> Result<Vec<(String, candle_core::Var)>, PolicyError> {
    Ok(varmap
        .data()
        .lock()
        .map_err(|_| PolicyError::Config("variable map lock poisoned".into()))?
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect())
}

impl OccupancyPredictor for MapPredictor {
    fn name(&self) -> &str {
        "map predictor"
    }

    fn horizon_m(&self) -> f64 {
        self.meta.net.horizon_m
    }

    fn resolution_m(&self) -> f64 {
        self.meta.net.resolution_m
    }

    fn predict_free(&self, joint: &OccupancyGrid) -> Result<Vec<bool>, SimError> {
        let p = OccupancyPredictor::free_probability(self, joint)?;
        let t = self.meta.net.threshold;
        Ok(p.into_iter().map(|p| p > t).collect())
    }

    fn free_probability(&self, joint: &OccupancyGrid) -> Result<Vec<f32>, SimError> {
        MapPredictor::free_probability(self, joint).map_err(|e| SimError::Prediction(e.to_string()))
    }
}
