#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error(transparent)]
    Transport(#[from] aim_transport::TransportError),
    #[error(transparent)]
    Planner(#[from] aim_planners::PlannerError),
    #[error(transparent)]
    Wire(#[from] aim_proto::WireError),
    /// `[planner.ground_truth]` could not be loaded.
    #[error("[planner.ground_truth]: {0}")]
    GroundTruth(String),
    /// The decision worker's thread could not start.
    #[error("the decision worker could not start: {0}")]
    Worker(#[source] std::io::Error),
    /// `[planner.ros2]` is not usable.
    #[error("[planner.ros2]: {0}")]
    Ros2(String),
}
