use aim_mapping::navigate::{Action, Steer};
use aim_mapping::raycast::RangeScan;
use aim_mapping::{CellRegion, OccupancyGrid, Pose2, WorldPoint};

/// A scan and the pose it was taken at.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    /// The robot's pose (its base), in the frame the backend reports.
    pub pose: Pose2,
    /// Where the range sensor sits on the robot (its mount in the base
    /// frame; the identity for a sensor at the centre, facing forward).
    pub sensor_in_robot: Pose2,
    pub scan: RangeScan,
}

impl Reading {
    /// The sensor's pose: where the scan's beams start and what their angles
    /// are relative to.
    pub fn sensor_pose(&self) -> Pose2 {
        if self.sensor_in_robot == Pose2::default() {
            return self.pose;
        }
        let iso = self.pose.world_from_robot() * self.sensor_in_robot.world_from_robot();
        Pose2::new(iso.translation.x, iso.translation.y, iso.rotation.angle())
    }
}

/// How a backend's robot is moved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Drive {
    /// The agent plans the path (FMM on its maps) and sends the discrete
    /// actions of SPEC section 3 ([`RobotBackend::act`]).
    Actions,
    /// The robot's own navigation stack (e.g. Nav2) drives to a goal the
    /// agent hands it ([`RobotBackend::navigate`]).
    Goals,
}

/// Where a goal-driven robot stands with its goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NavState {
    /// No goal.
    Idle,
    /// On its way, making progress.
    Navigating,
    /// No progress for the backend's progress timeout.
    Stuck,
}

/// The robot's hardware: a range sensor with a pose estimate, and a way to
/// move: discrete actions, or goals for the robot's own navigation.
pub trait RobotBackend: Send {
    fn read(&mut self) -> Result<Reading, String>;

    /// How this robot is moved; [`Drive::Actions`] unless it navigates
    /// itself.
    fn drive(&self) -> Drive {
        Drive::Actions
    }

    /// [`Drive::Actions`]: executes one action; returns whether the robot
    /// moved.
    fn act(&mut self, action: Action) -> Result<bool, String>;

    /// [`Drive::Actions`] in real time: `steer.action` with the heading
    /// change it is for. A robot driven by velocities turns in proportion
    /// to it (the agent decides on a pose that does not yet show its last
    /// command, so turning at full rate until the next one overshoots and
    /// can swing back and forth for ever); a discrete robot just acts.
    fn steer(&mut self, steer: Steer) -> Result<bool, String> {
        self.act(steer.action)
    }

    /// [`Drive::Actions`]: stay where you are this tick (nothing to do: the
    /// exploration is complete). A real base is told to stop.
    fn hold(&mut self) -> Result<(), String> {
        Ok(())
    }

    /// Whether the robot maps itself (SLAM): the agent then publishes the
    /// robot's own map ([`RobotBackend::own_map`]) instead of fusing scans.
    fn maps_itself(&self) -> bool {
        false
    }

    /// The robot's newest own map written into `local` (the agent's local
    /// map, in the fleet frame), where `fleet_from_robot` places the frame
    /// the backend reports poses in; the region that changed, `None` when
    /// nothing is new.
    fn own_map(
        &mut self,
        local: &mut OccupancyGrid,
        fleet_from_robot: Pose2,
    ) -> Option<CellRegion> {
        let _ = (local, fleet_from_robot);
        None
    }

    /// Inputs the backend refused so far (malformed or senseless sensor
    /// messages); the agent reports them with its own rejections.
    fn rejected(&self) -> u64 {
        0
    }

    /// [`Drive::Goals`]: called every tick with the current goal (in the
    /// backend's frame; `None` = hold where you are). The backend sends a new
    /// goal to its navigation, watches progress and reports it.
    fn navigate(&mut self, goal: Option<WorldPoint>) -> Result<NavState, String> {
        let _ = goal;
        Err("this backend is driven by actions, not goals".into())
    }
}
