#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Transport(#[from] aim_transport::TransportError),
    #[error(transparent)]
    Wire(#[from] aim_proto::WireError),
    #[error("robot backend: {0}")]
    Backend(String),
}
