//! A policy on disk: `<stem>.safetensors` (the weights) next to `<stem>.json`
//! (what the weights are: network config, how they were trained, from which
//! commit).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::config::NetConfig;
use crate::model::AimNet;
use crate::PolicyError;

pub const FORMAT: &str = "aim-policy/1";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelMeta {
    pub format: String,
    pub net: NetConfig,
    /// The command line that produced the weights.
    pub training_command: String,
    /// Training data (map sets).
    pub data: Vec<String>,
    /// `git describe` of the tree that trained it, or "unknown".
    pub commit: String,
    pub bc_rounds_done: usize,
    pub ppo_rounds_done: usize,
    #[serde(default)]
    pub dagger_rounds_done: usize,
    /// The full training configuration.
    pub train: serde_json::Value,
    /// When the network names [`SHIPPED_PREDICTOR`]: the digest of the
    /// predictor the binary that saved it shipped
    /// ([`crate::predict::MapPredictor::shipped_digest`]). A binary that ships
    /// another predictor refuses the model instead of running it on a
    /// predictor it was not trained with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shipped_predictor: Option<String>,
}

impl ModelMeta {
    pub fn new(net: NetConfig) -> Self {
        Self {
            format: FORMAT.into(),
            net,
            training_command: String::new(),
            data: Vec::new(),
            commit: "unknown".into(),
            bc_rounds_done: 0,
            ppo_rounds_done: 0,
            dagger_rounds_done: 0,
            train: serde_json::Value::Null,
            shipped_predictor: None,
        }
    }

    /// Cloning, DAgger and PPO rounds done.
    pub fn rounds_done(&self) -> usize {
        self.bc_rounds_done + self.dagger_rounds_done + self.ppo_rounds_done
    }

    /// Whether the network reads the predictor shipped in the binary.
    pub fn names_shipped_predictor(&self) -> bool {
        [&self.net.residual_predictor, &self.net.gain_predictor]
            .iter()
            .any(|p| p.as_deref() == Some(SHIPPED_PREDICTOR))
    }
}

/// The network with its variables and metadata.
pub struct Policy {
    pub net: AimNet,
    pub varmap: VarMap,
    pub meta: ModelMeta,
    /// The occupancy predictor of a `predict-<planner>` residual base
    /// ([`NetConfig::residual_predictor`], loaded with the policy).
    pub residual_predictor: Option<Arc<dyn aim_sim::OccupancyPredictor>>,
    /// The predictor of the frontier nodes' predicted gain
    /// ([`NetConfig::gain_predictor`]; the same instance when it is the
    /// residual predictor's file).
    pub gain_predictor: Option<Arc<dyn aim_sim::OccupancyPredictor>>,
}

/// The occupancy predictor at `path` (the config field `field` names it),
/// or the one in the binary when `path` is [`SHIPPED_PREDICTOR`].
pub(crate) fn load_predictor(
    field: &str,
    path: &str,
) -> Result<Arc<dyn aim_sim::OccupancyPredictor>, PolicyError> {
    if path == SHIPPED_PREDICTOR {
        let shipped = crate::predict::MapPredictor::shipped()
            .map_err(|e| PolicyError::Config(format!("{field} {path}: {e}")))?;
        return Ok(Arc::new(shipped));
    }
    let loaded = crate::predict::MapPredictor::load(Path::new(path)).map_err(|e| {
        let cwd = std::env::current_dir()
            .map(|d| d.display().to_string())
            .unwrap_or_else(|_| "?".into());
        PolicyError::Config(format!(
            "{field} {path} (a relative path is read from the working directory, {cwd}): {e}"
        ))
    })?;
    Ok(Arc::new(loaded))
}

/// The name a model's `residual_predictor` or `gain_predictor` gives the
/// predictor shipped in the binary ([`crate::predict::MapPredictor::shipped`])
/// instead of a file's path: what a shipped model names, since its
/// metadata travels inside the binary too.
pub const SHIPPED_PREDICTOR: &str = "shipped";

type Predictors = (
    Option<Arc<dyn aim_sim::OccupancyPredictor>>,
    Option<Arc<dyn aim_sim::OccupancyPredictor>>,
);

/// The predictors `net` reads (its residual base's, its predicted gain's),
/// loaded; the base is built once here so that a predictor it cannot use
/// (another grid, a shorter horizon) is an error now, not a base planner
/// missing later.
fn predictors(net: &NetConfig) -> Result<Predictors, PolicyError> {
    let shared = net.residual_predictor.is_some() && net.residual_predictor == net.gain_predictor;
    let residual = net
        .residual_predictor
        .as_deref()
        .map(|path| load_predictor("residual_predictor", path))
        .transpose()?
        // One file for both: the gain reads the map the base search just
        // predicted, so remember that answer.
        .map(|p| -> Arc<dyn aim_sim::OccupancyPredictor> {
            if shared {
                Arc::new(aim_sim::RememberLast::new(p))
            } else {
                p
            }
        });
    if let Some(base) = net.residual_base.as_deref() {
        crate::planner::residual_base(base, Default::default(), residual.clone())
            .map_err(|e| PolicyError::Config(format!("residual_base: {e}")))?;
    }
    let gain = match net.gain_predictor.as_deref() {
        None => None,
        Some(path) if net.residual_predictor.as_deref() == Some(path) => residual.clone(),
        Some(path) => Some(load_predictor("gain_predictor", path)?),
    };
    Ok((residual, gain))
}

/// The metadata file next to a weights file.
pub fn meta_path(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

impl Policy {
    /// Fresh weights, deterministic in `seed` (LeCun-uniform weights, zero
    /// biases; candle's CPU generator cannot be seeded).
    pub fn init(meta: ModelMeta, seed: u64) -> Result<Self, PolicyError> {
        meta.net.validate()?;
        let (residual_predictor, gain_predictor) = predictors(&meta.net)?;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let net = AimNet::new(&meta.net, vb)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut vars: Vec<(String, candle_core::Var)> = varmap
            .data()
            .lock()
            .map_err(|_| PolicyError::Config("variable map lock poisoned".into()))?
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        for (name, var) in vars {
            let dims = var.dims().to_vec();
            let n: usize = dims.iter().product();
            let values: Vec<f32> =
                if name.ends_with("log_distance_weight") || name.starts_with("residual.") {
                    continue;
                } else if dims.len() == 1 {
                    vec![0.0; n]
                } else {
                    let fan_in: usize = dims[1..].iter().product();
                    let bound = (3.0f32 / fan_in as f32).sqrt();
                    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
                };
            var.set(&Tensor::from_vec(values, dims, &Device::Cpu)?)?;
        }
        Ok(Self {
            net,
            varmap,
            meta,
            residual_predictor,
            gain_predictor,
        })
    }

    /// Loads `weights` (`.safetensors`) and its metadata (`.json` next to it).
    pub fn load(weights: &Path) -> Result<Self, PolicyError> {
        let err = |reason: String| PolicyError::Checkpoint {
            path: weights.display().to_string(),
            reason,
        };
        let meta_file = meta_path(weights);
        let meta_text = std::fs::read_to_string(&meta_file)
            .map_err(|e| err(format!("reading {}: {e}", meta_file.display())))?;
        let bytes = std::fs::read(weights).map_err(|e| err(e.to_string()))?;
        Self::from_bytes(&bytes, &meta_text).map_err(|e| err(e.to_string()))
    }

    /// From in-memory safetensors bytes and metadata JSON (the embedded models).
    pub fn from_bytes(weights: &[u8], meta_json: &str) -> Result<Self, PolicyError> {
        let meta: ModelMeta = serde_json::from_str(meta_json)?;
        if meta.format != FORMAT {
            return Err(PolicyError::Config(format!(
                "model format {:?}, this build reads {FORMAT:?}",
                meta.format
            )));
        }
        if meta.names_shipped_predictor() {
            let shipped = crate::predict::MapPredictor::shipped_digest();
            if let Some(trained) = meta.shipped_predictor.as_deref().filter(|d| *d != shipped) {
                return Err(PolicyError::Config(format!(
                    "the model was trained with the shipped predictor {trained}, this binary ships {shipped}: \
                     name the predictor file it was trained with in residual_predictor / gain_predictor"
                )));
            }
        }
        let policy = Self::init(meta, 0)?;
        let tensors = candle_core::safetensors::load_buffer(weights, &Device::Cpu)?;
        let vars = policy
            .varmap
            .data()
            .lock()
            .map_err(|_| PolicyError::Config("variable map lock poisoned".into()))?;
        for (name, var) in vars.iter() {
            let t = tensors
                .get(name)
                .ok_or_else(|| PolicyError::Config(format!("weights lack tensor {name}")))?;
            if t.dims() != var.dims() {
                return Err(PolicyError::Config(format!(
                    "tensor {name} has shape {:?}, the config expects {:?}",
                    t.dims(),
                    var.dims()
                )));
            }
            var.set(t)?;
        }
        drop(vars);
        Ok(policy)
    }

    /// Writes `weights` and its metadata next to it (through temporary files,
    /// so an interrupted save never leaves a torn checkpoint).
    pub fn save(&self, weights: &Path) -> Result<(), PolicyError> {
        self.save_with_meta(weights, &self.meta)
    }

    /// Like [`Policy::save`] with other metadata (training updates it).
    pub fn save_with_meta(&self, weights: &Path, meta: &ModelMeta) -> Result<(), PolicyError> {
        if let Some(dir) = weights.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let tmp = weights.with_extension("safetensors.tmp");
        self.varmap.save(&tmp)?;
        let meta_tmp = weights.with_extension("json.tmp");
        let mut meta = meta.clone();
        if meta.names_shipped_predictor() {
            meta.shipped_predictor = Some(crate::predict::MapPredictor::shipped_digest());
        }
        std::fs::write(&meta_tmp, serde_json::to_string_pretty(&meta)?)?;
        std::fs::rename(&tmp, weights)?;
        std::fs::rename(&meta_tmp, meta_path(weights))?;
        Ok(())
    }

    /// Copies into this network every variable of `from` whose name starts
    /// with `prefix`; the number copied. Each must exist here with the same
    /// shape, or nothing more is copied and it is an error.
    pub fn copy_from(&self, from: &Policy, prefix: &str) -> Result<usize, PolicyError> {
        // Snapshots (a Var clone shares its storage), so `from` may be `self`.
        let vars = |p: &Policy| {
            p.varmap
                .data()
                .lock()
                .map(|v| v.clone())
                .map_err(|_| PolicyError::Config("variable map lock poisoned".into()))
        };
        let (to, source) = (vars(self)?, vars(from)?);
        let mut copied = 0;
        for (name, var) in source.iter().filter(|(k, _)| k.starts_with(prefix)) {
            let target = to
                .get(name)
                .ok_or_else(|| PolicyError::Config(format!("this network lacks tensor {name}")))?;
            if target.dims() != var.dims() {
                return Err(PolicyError::Config(format!(
                    "tensor {name} has shape {:?} here and {:?} in the source",
                    target.dims(),
                    var.dims()
                )));
            }
            target.set(var.as_tensor())?;
            copied += 1;
        }
        Ok(copied)
    }

    pub fn parameter_count(&self) -> usize {
        self.varmap.all_vars().iter().map(|v| v.elem_count()).sum()
    }
}
