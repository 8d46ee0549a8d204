//! One robot of the shared simulator as an agent's hardware.

use std::sync::{Arc, Mutex};

use aim_agent::{Reading, RobotBackend};
use aim_mapping::navigate::Action;
use aim_sim::Simulator;

/// One robot of a shared simulator seen as hardware.
pub struct SimBackend {
    pub(crate) sim: Arc<Mutex<Simulator>>,
    pub(crate) robot: usize,
}

impl RobotBackend for SimBackend {
    fn read(&mut self) -> Result<Reading, String> {
        let mut sim = self
            .sim
            .lock()
            .map_err(|_| "simulator lock poisoned".to_owned())?;
        let r = sim
            .read(self.robot)
            .ok_or_else(|| format!("no robot {}", self.robot))?;
        Ok(Reading {
            pose: r.pose,
            sensor_in_robot: aim_mapping::Pose2::default(),
            scan: r.scan,
        })
    }

    fn act(&mut self, action: Action) -> Result<bool, String> {
        let mut sim = self
            .sim
            .lock()
            .map_err(|_| "simulator lock poisoned".to_owned())?;
        Ok(sim.act(self.robot, action))
    }
}
