//! Short-term navigation: a goal's FMM distance field over the inflated map, the
//! next waypoint down that field, and the paper's face-then-forward controller.

use crate::path::{best_neighbour, nearest_reachable};
use crate::{Cell, CellState, DistanceField, OccupancyGrid, Pose2, WorldPoint};

/// One discrete robot action (SPEC section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Action {
    /// Drive `step_m` forward (nothing happens if that would collide).
    Forward,
    /// Turn `turn_rad` counter-clockwise.
    TurnLeft,
    /// Turn `turn_rad` clockwise.
    TurnRight,
}

/// Kinematic step sizes and controller settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionConfig {
    pub step_m: f64,
    pub turn_rad: f64,
    /// How far down the path the controller aims, cells.
    pub lookahead_cells: usize,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            step_m: 0.25,
            turn_rad: 15f64.to_radians(),
            lookahead_cells: 4,
        }
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// Face the target, else drive forward: turn while the heading error exceeds half
/// a turn step.
pub fn face_then_forward(pose: Pose2, target: WorldPoint, motion: &MotionConfig) -> Action {
    let bearing = (target.y_m - pose.y_m).atan2(target.x_m - pose.x_m);
    let error = wrap_angle(bearing - pose.yaw_rad);
    if error.abs() <= motion.turn_rad / 2.0 {
        Action::Forward
    } else if error > 0.0 {
        Action::TurnLeft
    } else {
        Action::TurnRight
    }
}

/// The point `lookahead_cells` down the goal's distance field from the robot, or
/// `None` when the robot cannot reach the goal. A robot inside an inflated
/// obstacle first heads for the nearest reachable cell.
pub fn next_waypoint(
    field: &DistanceField,
    pose: Pose2,
    motion: &MotionConfig,
) -> Option<WorldPoint> {
    let g = field.geometry();
    let here = g.cell_of(pose.position());
    if !field.is_reachable(here) {
        let entry = nearest_reachable(field, here, 4)?;
        return Some(g.center_of(entry));
    }
    let mut cell = here;
    for _ in 0..motion.lookahead_cells {
        let d = field.cells_at(cell);
        if d <= 0.0 {
            break;
        }
        match best_neighbour(field, cell) {
            Some((next, dn)) if dn < d => cell = next,
            _ => break,
        }
    }
    if cell == here {
        // At the goal cell (or a local minimum): aim at its centre.
        return (field.cells_at(here) <= 0.0).then(|| g.center_of(here));
    }
    Some(g.center_of(cell))
}

/// The action that follows the goal's field, or `None` when unreachable.
pub fn follow(field: &DistanceField, pose: Pose2, motion: &MotionConfig) -> Option<Action> {
    next_waypoint(field, pose, motion).map(|w| face_then_forward(pose, w, motion))
}

/// Nearest cell to `cell` (within `radius` cells) for which `ok` holds.
pub fn snap(cell: Cell, radius: i32, ok: impl Fn(Cell) -> bool) -> Option<Cell> {
    if ok(cell) {
        return Some(cell);
    }
    let mut best: Option<(i32, Cell)> = None;
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            let c = Cell::new(cell.x + dx, cell.y + dy);
            let r2 = dx * dx + dy * dy;
            if r2 <= radius * radius && best.is_none_or(|(b, _)| r2 < b) && ok(c) {
                best = Some((r2, c));
            }
        }
    }
    best.map(|(_, c)| c)
}

/// At its goal, a robot faces the cell nearest to `goal` (within 1 m) that
/// is unknown both in the joint map of the decision and in its own map, else
/// turns in place. The in-process environment and the agents both use it.
pub fn look_towards_unknown(
    decision_map: &OccupancyGrid,
    own: &OccupancyGrid,
    pose: Pose2,
    goal: WorldPoint,
    motion: &MotionConfig,
) -> Action {
    let g = decision_map.geometry();
    let reach = (1.0 / g.resolution_m) as i32;
    let target = snap(g.cell_of(goal), reach, |c| {
        g.contains(c)
            && decision_map.get(c) == CellState::Unknown
            && own.get(c) == CellState::Unknown
    });
    match target {
        Some(c) => face_then_forward(pose, g.center_of(c), motion),
        None => Action::TurnLeft,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FastMarching, GridGeometry};

    #[test]
    fn controller_turns_towards_then_drives() {
        let m = MotionConfig::default();
        let pose = Pose2::new(0.0, 0.0, 0.0);
        assert_eq!(
            face_then_forward(pose, WorldPoint::new(1.0, 0.05), &m),
            Action::Forward
        );
        assert_eq!(
            face_then_forward(pose, WorldPoint::new(0.0, 1.0), &m),
            Action::TurnLeft
        );
        assert_eq!(
            face_then_forward(pose, WorldPoint::new(0.0, -1.0), &m),
            Action::TurnRight
        );
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-9);
    }

    #[test]
    fn waypoints_lead_to_the_goal() {
        let g = GridGeometry::new(30, 30, 0.1, WorldPoint::default());
        let passable = vec![true; g.len()];
        let goal = Cell::new(25, 5);
        let field = FastMarching::new().solve(&g, &passable, &[goal]);
        let m = MotionConfig::default();
        let pose = Pose2::new(0.55, 0.55, 0.0);
        let w = next_waypoint(&field, pose, &m).expect("reachable");
        assert!(w.x_m > pose.x_m, "heads east");
        let at_goal = Pose2::new(2.55, 0.55, 0.0);
        assert_eq!(next_waypoint(&field, at_goal, &m), Some(g.center_of(goal)));
        assert_eq!(
            snap(Cell::new(0, 0), 3, |c| c.x >= 2),
            Some(Cell::new(2, 0))
        );
    }
}
