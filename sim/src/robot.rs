//! Disc robots: discrete actions, collision with ground-truth obstacles.

use aim_mapping::navigate::{wrap_angle, Action, MotionConfig};
use aim_mapping::{CellState, OccupancyGrid, Pose2, WorldPoint};

/// Robot radius (SPEC section 3): the footprint path planning uses.
pub const ROBOT_RADIUS_M: f64 = aim_mapping::analysis::FOOTPRINT_M;
/// The clearance paths prefer: the robot radius plus a margin for a pose
/// between cell centres.
pub const NAV_INFLATION_M: f64 = aim_mapping::analysis::INFLATION_M;

/// One robot's state in the simulator.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotState {
    pub pose: Pose2,
    pub distance_m: f64,
    /// Steps whose forward move was blocked.
    pub collisions: u64,
}

impl RobotState {
    pub fn new(pose: Pose2) -> Self {
        Self {
            pose,
            distance_m: 0.0,
            collisions: 0,
        }
    }
}

/// Whether a disc of `radius_m` at `p` overlaps a non-free ground-truth cell.
pub fn disc_collides(truth: &OccupancyGrid, p: WorldPoint, radius_m: f64) -> bool {
    aim_mapping::navigate::disc_overlaps(truth, p, radius_m, |c| c != CellState::Free)
}

/// Applies one action. A forward move that would collide does nothing (the step
/// is still spent). Returns whether the robot moved.
pub fn apply_action(
    state: &mut RobotState,
    action: Action,
    truth: &OccupancyGrid,
    motion: &MotionConfig,
) -> bool {
    match action {
        Action::TurnLeft => {
            state.pose.yaw_rad = wrap_angle(state.pose.yaw_rad + motion.turn_rad);
            false
        }
        Action::TurnRight => {
            state.pose.yaw_rad = wrap_angle(state.pose.yaw_rad - motion.turn_rad);
            false
        }
        Action::Forward => {
            let (s, c) = state.pose.yaw_rad.sin_cos();
            // Check along the move so a thin wall cannot be jumped.
            let sub = aim_mapping::navigate::MOVE_CHECKS;
            for k in 1..=sub {
                let t = motion.step_m * k as f64 / sub as f64;
                let p = WorldPoint::new(state.pose.x_m + t * c, state.pose.y_m + t * s);
                if disc_collides(truth, p, ROBOT_RADIUS_M) {
                    state.collisions += 1;
                    return false;
                }
            }
            state.pose.x_m += motion.step_m * c;
            state.pose.y_m += motion.step_m * s;
            state.distance_m += motion.step_m;
            true
        }
    }
}

/// Moves at `linear_mps` along the heading and turns at `angular_radps`
/// for `dt_s` (a velocity-controlled base, e.g. a simulated ROS robot's
/// `cmd_vel`): the turn first, then the straight move, which is refused
/// whole if it would collide. Returns whether the robot moved.
pub fn apply_velocity(
    state: &mut RobotState,
    linear_mps: f64,
    angular_radps: f64,
    dt_s: f64,
    truth: &OccupancyGrid,
) -> bool {
    if !(linear_mps.is_finite() && angular_radps.is_finite() && dt_s.is_finite()) {
        return false;
    }
    state.pose.yaw_rad = wrap_angle(state.pose.yaw_rad + angular_radps * dt_s);
    let step_m = linear_mps * dt_s;
    if step_m == 0.0 {
        return false;
    }
    let (s, c) = state.pose.yaw_rad.sin_cos();
    let sub = aim_mapping::navigate::MOVE_CHECKS;
    for k in 1..=sub {
        let t = step_m * k as f64 / sub as f64;
        let p = WorldPoint::new(state.pose.x_m + t * c, state.pose.y_m + t * s);
        if disc_collides(truth, p, ROBOT_RADIUS_M) {
            state.collisions += 1;
            return false;
        }
    }
    state.pose.x_m += step_m * c;
    state.pose.y_m += step_m * s;
    state.distance_m += step_m.abs();
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use aim_mapping::Cell;
    use aim_mapping::GridGeometry;

    #[test]
    fn walls_stop_the_robot_and_cost_the_step() {
        let g = GridGeometry::new(20, 20, 0.1, WorldPoint::default());
        let mut truth = OccupancyGrid::filled(g, CellState::Free);
        for y in 0..20 {
            truth.set(Cell::new(12, y), CellState::Occupied);
        }
        let motion = MotionConfig::default();
        let mut r = RobotState::new(Pose2::new(0.5, 1.0, 0.0));
        assert!(apply_action(&mut r, Action::Forward, &truth, &motion));
        assert!((r.pose.x_m - 0.75).abs() < 1e-9);
        // At x = 1.0 the disc edge is at 1.18, short of the wall at 1.2.
        assert!(apply_action(&mut r, Action::Forward, &truth, &motion));
        // The next move would overlap the wall: nothing happens.
        assert!(!apply_action(&mut r, Action::Forward, &truth, &motion));
        assert_eq!(r.collisions, 1);
        assert!((r.pose.x_m - 1.0).abs() < 1e-9);
        assert!(!apply_action(&mut r, Action::TurnLeft, &truth, &motion));
        assert!((r.pose.yaw_rad - 15f64.to_radians()).abs() < 1e-9);
        assert!((r.distance_m - 0.5).abs() < 1e-9);
    }
}
