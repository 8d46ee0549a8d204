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
    /// When positive, a robot drives on as it faces whenever that step is
    /// clear and shortens its path to the goal by at least this fraction of
    /// the step, instead of turning until it faces the waypoint within half
    /// a turn. Headings come in whole turns, so the strict rule zigzags along
    /// any path off that lattice, and every correction costs a step. 0 (the
    /// default): the strict rule.
    pub forward_progress: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            step_m: 0.25,
            turn_rad: 15f64.to_radians(),
            lookahead_cells: 4,
            forward_progress: 0.0,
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

/// An action and the heading change it is for: what a robot that turns
/// continuously (velocity commands) needs to turn in proportion, where the
/// discrete action alone would have it turn at full rate and overshoot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Steer {
    pub action: Action,
    /// The signed turn from the robot's heading to the one it is steering
    /// for, radians (positive = left; small, within the forward cone, for
    /// [`Action::Forward`], unless [`MotionConfig::forward_progress`] drives
    /// on off it).
    pub heading_error_rad: f64,
}

impl Steer {
    /// `action` as one whole turn step (or none, forward), for an action
    /// chosen without a heading in mind.
    pub fn step(action: Action, motion: &MotionConfig) -> Self {
        let heading_error_rad = match action {
            Action::Forward => 0.0,
            Action::TurnLeft => motion.turn_rad,
            Action::TurnRight => -motion.turn_rad,
        };
        Self {
            action,
            heading_error_rad,
        }
    }
}

/// Face the target, else drive forward: turn while the heading error exceeds half
/// a turn step.
pub fn face_then_forward(pose: Pose2, target: WorldPoint, motion: &MotionConfig) -> Action {
    steer_towards(pose, target, motion).action
}

/// [`face_then_forward`] with the heading error to the target.
pub fn steer_towards(pose: Pose2, target: WorldPoint, motion: &MotionConfig) -> Steer {
    let bearing = (target.y_m - pose.y_m).atan2(target.x_m - pose.x_m);
    let error = wrap_angle(bearing - pose.yaw_rad);
    let action = if error.abs() <= motion.turn_rad / 2.0 {
        Action::Forward
    } else if error > 0.0 {
        Action::TurnLeft
    } else {
        Action::TurnRight
    };
    Steer {
        action,
        heading_error_rad: error,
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

/// Whether a disc of `radius_m` at `p` overlaps a cell of `grid` for which
/// `obstacle` holds (cells outside the grid count as unknown).
pub fn disc_overlaps(
    grid: &OccupancyGrid,
    p: WorldPoint,
    radius_m: f64,
    obstacle: impl Fn(CellState) -> bool,
) -> bool {
    let g = grid.geometry();
    let r = radius_m / g.resolution_m;
    let (gx, gy) = g.grid_coords_of(p);
    let (x0, x1) = ((gx - r).floor() as i32, (gx + r).floor() as i32);
    let (y0, y1) = ((gy - r).floor() as i32, (gy + r).floor() as i32);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if !obstacle(grid.get(Cell::new(x, y))) {
                continue;
            }
            // Distance from the disc centre to the cell square.
            let nx = gx.clamp(x as f64, x as f64 + 1.0);
            let ny = gy.clamp(y as f64, y as f64 + 1.0);
            if (nx - gx).powi(2) + (ny - gy).powi(2) < r * r {
                return true;
            }
        }
    }
    false
}

/// Whether a footprint of `radius_m` at `p` overlaps an occupied cell of
/// `map` (what a robot knows is in its way).
pub fn touches_occupied(map: &OccupancyGrid, p: WorldPoint, radius_m: f64) -> bool {
    disc_overlaps(map, p, radius_m, |c| c == CellState::Occupied)
}

/// Sub-steps at which a forward move is checked for collisions.
pub const MOVE_CHECKS: usize = 3;

/// Whether driving forward from `pose` would bring a disc of `radius_m` into
/// a cell for which `blocked` holds, checked along the move.
fn forward_blocked(
    pose: Pose2,
    yaw_rad: f64,
    motion: &MotionConfig,
    blocked: &dyn Fn(WorldPoint) -> bool,
) -> bool {
    let (s, c) = yaw_rad.sin_cos();
    (1..=MOVE_CHECKS).any(|k| {
        let t = motion.step_m * k as f64 / MOVE_CHECKS as f64;
        blocked(WorldPoint::new(pose.x_m + t * c, pose.y_m + t * s))
    })
}

/// [`MotionConfig::forward_progress`]: whether a clear step as the robot
/// faces shortens its path to the goal by that fraction of a step or more.
fn drives_on(
    field: &DistanceField,
    pose: Pose2,
    motion: &MotionConfig,
    blocked: &dyn Fn(WorldPoint) -> bool,
) -> bool {
    if motion.forward_progress <= 0.0 {
        return false;
    }
    let g = field.geometry();
    let (s, c) = pose.yaw_rad.sin_cos();
    let end = WorldPoint::new(pose.x_m + motion.step_m * c, pose.y_m + motion.step_m * s);
    let here = field.cells_at(g.cell_of(pose.position()));
    let there = field.cells_at(g.cell_of(end));
    let needed_cells = motion.forward_progress * motion.step_m / g.resolution_m;
    here.is_finite()
        && there.is_finite()
        && f64::from(here - there) >= needed_cells
        && !forward_blocked(pose, pose.yaw_rad, motion, blocked)
}

/// [`follow`] that does not drive into a known obstacle (`blocked`, e.g. an
/// occupied cell of the robot's maps under the footprint: a path between
/// cell centres can graze a corner). When the move towards the waypoint
/// would touch one, the robot takes the heading nearest to the waypoint's
/// whose forward move is clear and gets closer to the goal: it turns until it
/// faces that heading, then drives (stateless, so it does not swing back and
/// forth); it turns left when no heading is clear. First of all, with
/// [`MotionConfig::forward_progress`] set, a clear step that shortens the
/// path enough is taken as the robot faces.
pub fn follow_clear(
    field: &DistanceField,
    pose: Pose2,
    motion: &MotionConfig,
    blocked: &dyn Fn(WorldPoint) -> bool,
) -> Option<Steer> {
    if drives_on(field, pose, motion, blocked) {
        // The error is what driving on leaves uncorrected, for a robot that
        // turns as it drives.
        let heading_error_rad = next_waypoint(field, pose, motion)
            .map_or(0.0, |w| steer_towards(pose, w, motion).heading_error_rad);
        return Some(Steer {
            action: Action::Forward,
            heading_error_rad,
        });
    }
    let waypoint = next_waypoint(field, pose, motion)?;
    let steer = steer_towards(pose, waypoint, motion);
    let action = steer.action;
    let bearing = (waypoint.y_m - pose.y_m).atan2(waypoint.x_m - pose.x_m);
    // The heading the robot will drive on: the one nearest the bearing that
    // whole turns reach (checking the exact bearing instead would let the
    // robot turn onto a blocked heading, turn away, and swing back forever).
    let turns_to_bearing = (wrap_angle(bearing - pose.yaw_rad) / motion.turn_rad).round();
    let towards = if action == Action::Forward {
        pose.yaw_rad
    } else {
        pose.yaw_rad + turns_to_bearing * motion.turn_rad
    };
    if !forward_blocked(pose, towards, motion, blocked) {
        return Some(steer);
    }
    let g = field.geometry();
    let here = field.cells_at(g.cell_of(pose.position()));
    // Headings reachable by whole turns from the current one, scored by how
    // far they are from the waypoint's bearing.
    let turns = (std::f64::consts::PI / motion.turn_rad).round() as i32;
    let mut best: Option<(f64, i32)> = None;
    for k in -turns..=turns {
        let yaw = pose.yaw_rad + k as f64 * motion.turn_rad;
        if forward_blocked(pose, yaw, motion, blocked) {
            continue;
        }
        let (s, c) = yaw.sin_cos();
        let end = WorldPoint::new(pose.x_m + motion.step_m * c, pose.y_m + motion.step_m * s);
        let d = field.cells_at(g.cell_of(end));
        if !(d.is_finite() && (!here.is_finite() || d < here)) {
            continue;
        }
        let off = wrap_angle(yaw - bearing).abs();
        if best
            .is_none_or(|(b, bk)| off < b - 1e-9 || ((off - b).abs() <= 1e-9 && k.abs() < bk.abs()))
        {
            best = Some((off, k));
        }
    }
    // The heading chosen is `k` whole turns away (none: drive on as it
    // faces); without one, turn left a step.
    let k = best.map_or(1, |(_, k)| k);
    let action = match k {
        0 => Action::Forward,
        k if k < 0 => Action::TurnRight,
        _ => Action::TurnLeft,
    };
    Some(Steer {
        action,
        heading_error_rad: f64::from(k) * motion.turn_rad,
    })
}

/// Labels of the 4-connected components of `passable` (`u32::MAX` where
/// blocked), row-major.
pub fn passable_components(g: &crate::GridGeometry, passable: &[bool]) -> Vec<u32> {
    let mut labels = vec![u32::MAX; g.len()];
    let mut next = 0u32;
    let mut stack = Vec::new();
    for start in 0..g.len().min(passable.len()) {
        if !passable[start] || labels[start] != u32::MAX {
            continue;
        }
        labels[start] = next;
        stack.push(start);
        while let Some(i) = stack.pop() {
            let c = g.cell_at_index(i);
            for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                if let Some(j) = g.index(Cell::new(c.x + dx, c.y + dy)) {
                    if passable.get(j) == Some(&true) && labels[j] == u32::MAX {
                        labels[j] = next;
                        stack.push(j);
                    }
                }
            }
        }
        next += 1;
    }
    labels
}

/// How far from a goal point its path may end, cells: a frontier cluster is
/// up to 1 m across and is reached from within 0.4 m of a member.
pub const GOAL_SNAP_CELLS: i32 = 15;

/// Where a robot at `from` plans its path to `goal`: the passable cell
/// nearest to the goal (within [`GOAL_SNAP_CELLS`]) that is connected to the
/// robot (its own cell, or the nearest passable cell around it), so a goal
/// whose nearest passable cell lies beyond a wall still gets a path to the
/// side the robot can reach; `None` when there is no such cell.
pub fn goal_cell(
    g: &crate::GridGeometry,
    passable: &[bool],
    labels: &[u32],
    from: WorldPoint,
    goal: WorldPoint,
) -> Option<Cell> {
    let label_at = |c: Cell| g.index(c).map_or(u32::MAX, |i| labels[i]);
    let own = snap(g.cell_of(from), 4, |c| label_at(c) != u32::MAX).map(label_at);
    match own {
        Some(l) => snap(g.cell_of(goal), GOAL_SNAP_CELLS, |c| label_at(c) == l),
        None => snap(g.cell_of(goal), 5, |c| {
            g.index(c).is_some_and(|i| passable[i])
        }),
    }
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
) -> Steer {
    let g = decision_map.geometry();
    let reach = (1.0 / g.resolution_m) as i32;
    let target = snap(g.cell_of(goal), reach, |c| {
        g.contains(c)
            && decision_map.get(c) == CellState::Unknown
            && own.get(c) == CellState::Unknown
    });
    match target {
        Some(c) => steer_towards(pose, g.center_of(c), motion),
        None => Steer::step(Action::TurnLeft, motion),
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
