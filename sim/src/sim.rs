//! Many simulated robots in one world: actions, collisions and depth scans,
//! deterministic for a seed.

use std::sync::Arc;

use aim_mapping::navigate::{Action, MotionConfig};
use aim_mapping::raycast::RangeScan;
use aim_mapping::Pose2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::robot::{apply_action, RobotState};
use crate::sensor::{believed_pose, scan, SensorConfig};
use crate::{SimError, World};

/// A scan with the pose the robot believes it was taken at.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    pub pose: Pose2,
    pub scan: RangeScan,
}

#[derive(Clone)]
pub struct Simulator {
    world: Arc<World>,
    robots: Vec<RobotState>,
    sensor: SensorConfig,
    motion: MotionConfig,
    /// One stream per robot, so robots stay deterministic whatever the others do.
    rngs: Vec<ChaCha8Rng>,
}

impl Simulator {
    pub fn new(
        world: Arc<World>,
        starts: &[Pose2],
        sensor: SensorConfig,
        seed: u64,
    ) -> Result<Self, SimError> {
        for (index, s) in starts.iter().enumerate() {
            if !s.is_finite() || !world.is_free(s.position()) {
                return Err(SimError::BadStart {
                    index,
                    x_m: s.x_m,
                    y_m: s.y_m,
                });
            }
        }
        Ok(Self {
            world,
            robots: starts.iter().map(|&p| RobotState::new(p)).collect(),
            sensor,
            motion: MotionConfig::default(),
            rngs: (0..starts.len())
                .map(|i| {
                    ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9).wrapping_add(i as u64))
                })
                .collect(),
        })
    }

    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    pub fn robots(&self) -> &[RobotState] {
        &self.robots
    }

    pub fn motion(&self) -> &MotionConfig {
        &self.motion
    }

    /// Every robot moves and is steered by `motion` from now on.
    pub fn set_motion(&mut self, motion: MotionConfig) {
        self.motion = motion;
    }

    pub fn sensor(&self) -> &SensorConfig {
        &self.sensor
    }

    /// Applies one action to one robot; returns whether it moved.
    pub fn act(&mut self, robot: usize, action: Action) -> bool {
        match self.robots.get_mut(robot) {
            Some(r) => apply_action(r, action, &self.world.truth, &self.motion),
            None => false,
        }
    }

    /// A depth scan of one robot at its current pose.
    pub fn read(&mut self, robot: usize) -> Option<Reading> {
        let state = self.robots.get(robot)?;
        let rng = self.rngs.get_mut(robot)?;
        let s = scan(&self.world.truth, state.pose, &self.sensor, rng);
        let pose = believed_pose(state.pose, &self.sensor, rng);
        Some(Reading { pose, scan: s })
    }
}
