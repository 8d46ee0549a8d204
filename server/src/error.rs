#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error(transparent)]
    Transport(#[from] aim_transport::TransportError),
    #[error(transparent)]
    Planner(#[from] aim_planners::PlannerError),
    #[error(transparent)]
    Wire(#[from] aim_proto::WireError),
}
