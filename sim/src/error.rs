/// Simulation errors.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Map(#[from] aim_mapping::MapError),
    #[error("no free component of {world} holds {robots} robots 0.5 m apart")]
    NoStart { robots: usize, world: String },
    #[error("start {index} at ({x_m:.2}, {y_m:.2}) is not free space")]
    BadStart { index: usize, x_m: f64, y_m: f64 },
    #[error("expected {expected} goals (one per robot), got {got}")]
    GoalCount { expected: usize, got: usize },
    #[error("goal for robot {robot} is not finite")]
    NonFiniteGoal { robot: usize },
    #[error("imagined horizon {horizon_m} m must be finite and not negative")]
    BadHorizon { horizon_m: f64 },
    #[error("occupancy prediction failed: {0}")]
    Prediction(String),
    #[error("forward_progress = {value} must be in [0, 1]")]
    BadForwardProgress { value: f64 },
}
