use thiserror::Error;

#[derive(Debug, Error)]
pub enum PolicyError {
    #[error("network config: {0}")]
    Config(String),
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("checkpoint {path}: {reason}")]
    Checkpoint { path: String, reason: String },
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
    #[error("environment: {0}")]
    Env(#[from] aim_sim::SimError),
    #[error("evaluation: {0}")]
    Eval(#[from] aim_eval::EvalError),
    #[error("map: {0}")]
    Map(#[from] aim_mapping::MapError),
    #[error("{0}")]
    UnknownPlanner(String),
    #[error("training config: {0}")]
    Train(String),
}
