#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("bad map set {spec:?}: {reason}")]
    MapSet { spec: String, reason: String },
    #[error(transparent)]
    Sim(#[from] aim_sim::SimError),
    #[error(transparent)]
    Map(#[from] aim_mapping::MapError),
    #[error(transparent)]
    Planner(#[from] aim_planners::PlannerError),
    #[error("cannot write {path}: {reason}")]
    Write { path: String, reason: String },
    #[error("cannot resume from {path}: {reason}")]
    Resume { path: String, reason: String },
}
