use aim_mapping::navigate::Action;
use aim_mapping::raycast::RangeScan;
use aim_mapping::Pose2;

/// A scan and the pose it was taken at.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    pub pose: Pose2,
    pub scan: RangeScan,
}

/// The robot's hardware: a range sensor with a pose estimate, and the discrete
/// actions of SPEC section 3.
pub trait RobotBackend: Send {
    fn read(&mut self) -> Result<Reading, String>;
    /// Executes one action; returns whether the robot moved.
    fn act(&mut self, action: Action) -> Result<bool, String>;
}
