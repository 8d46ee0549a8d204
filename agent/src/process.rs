//! The `aim agent` config file: one robot, its transport, and its backend.
//!
//! `[backend] kind` names the backend; the rest of the table is that
//! backend's own settings, read by the backend itself, so a new backend
//! (hardware, ROS 2) is added without touching this crate or the simulator.

use serde::{Deserialize, Serialize};

/// The whole `aim agent` config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentProcessConfig {
    pub fleet: String,
    /// This robot's id (1-64 characters of [A-Za-z0-9_-]).
    pub robot: String,
    pub transport: aim_transport::TransportConfig,
    /// Where the robot's own frame (the one its backend reports poses in)
    /// sits in the fleet frame; the identity by default.
    pub fleet_from_robot: crate::FrameTransform,
    pub backend: BackendSpec,
}

impl Default for AgentProcessConfig {
    fn default() -> Self {
        Self {
            fleet: "fleet".into(),
            robot: "robot0".into(),
            transport: aim_transport::TransportConfig::default(),
            fleet_from_robot: crate::FrameTransform::default(),
            backend: BackendSpec::default(),
        }
    }
}

/// `[backend]`: where the agent's sensor and motors are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BackendSpec {
    /// The backend's name (`sim`: a simulated robot).
    pub kind: String,
    /// Everything else in the table: the backend's settings, which it
    /// checks itself (unknown keys are its errors).
    #[serde(flatten)]
    pub settings: toml::Table,
}

impl Default for BackendSpec {
    fn default() -> Self {
        Self {
            kind: "sim".into(),
            settings: toml::Table::new(),
        }
    }
}

impl BackendSpec {
    /// The settings as the backend's own config type.
    pub fn settings<T: serde::de::DeserializeOwned>(&self) -> Result<T, String> {
        toml::Value::Table(self.settings.clone())
            .try_into()
            .map_err(|e: toml::de::Error| format!("[backend] (kind = {:?}): {e}", self.kind))
    }
}
