//! Following one long-term goal, the rule the in-process environment and the
//! agents share: the goal is snapped to a passable cell connected to the
//! robot, FMM runs from it over the costmap, and at every step the robot
//! looks towards unknown space once within the goal tolerance, else drives
//! down the distance field around known obstacles, else turns in place.

use crate::fmm::Watch;
use crate::navigate::{
    follow_clear, goal_cell, look_towards_unknown, passable_components, touches_occupied, Action,
    MotionConfig, Steer,
};
use crate::{DistanceField, FastMarching, GridGeometry, OccupancyGrid, Pose2, WorldPoint};

/// How far past the robot the path's distance field reaches, metres: the
/// march from the goal stops this far beyond the robot's own distance (the
/// robot only needs the field between itself and the goal, and a margin for
/// detours before its next replan: a horizon of the environment is at most
/// 15 steps of 0.25 m, an agent replans every few ticks). Beyond it the field
/// reads infinity, as where there is no path.
pub const FIELD_MARGIN_M: f64 = 6.0;

/// Stops the march from the goal once it has passed the robot's cell by the
/// margin.
struct PastRobot {
    margin_cells: f32,
    stop_at_cells: Option<f32>,
}

impl Watch for PastRobot {
    fn frozen(&mut self, _: usize, dist_cells: f32) {
        self.stop_at_cells = Some(dist_cells + self.margin_cells);
    }

    fn done(&mut self, lower_bound_cells: f32) -> bool {
        self.stop_at_cells.is_some_and(|s| lower_bound_cells >= s)
    }
}

/// A planned path to one goal.
#[derive(Debug, Clone)]
pub struct GoalFollower {
    goal: WorldPoint,
    geometry: GridGeometry,
    /// `None`: no passable cell near the goal is connected to the robot.
    field: Option<DistanceField>,
    tolerance_cells: f32,
}

impl GoalFollower {
    /// Plans the path to `goal` for a robot at `from` over `passable` with
    /// the inflation cost `slowness` (see [`crate::inflate::costmap`]).
    #[allow(clippy::too_many_arguments)]
    pub fn plan(
        fmm: &mut FastMarching,
        g: &GridGeometry,
        passable: &[bool],
        slowness: &[f32],
        from: WorldPoint,
        goal: WorldPoint,
        tolerance_m: f64,
    ) -> Self {
        let labels = passable_components(g, passable);
        Self::plan_with_components(fmm, g, passable, slowness, &labels, from, goal, tolerance_m)
    }

    /// [`GoalFollower::plan`] with the passable components already labelled
    /// (one labelling serves every robot of a decision).
    #[allow(clippy::too_many_arguments)]
    pub fn plan_with_components(
        fmm: &mut FastMarching,
        g: &GridGeometry,
        passable: &[bool],
        slowness: &[f32],
        labels: &[u32],
        from: WorldPoint,
        goal: WorldPoint,
        tolerance_m: f64,
    ) -> Self {
        let robot = g.index(g.cell_of(from));
        let mut watched = vec![false; g.len()];
        if let Some(i) = robot {
            watched[i] = true;
        }
        let field = goal_cell(g, passable, labels, from, goal).map(|cell| {
            let mut watch = PastRobot {
                margin_cells: (FIELD_MARGIN_M / g.resolution_m) as f32,
                stop_at_cells: None,
            };
            fmm.solve_costed_watched(g, passable, slowness, &[cell], &watched, &mut watch)
        });
        Self {
            goal,
            geometry: *g,
            field,
            tolerance_cells: (tolerance_m / g.resolution_m) as f32,
        }
    }

    pub fn goal(&self) -> WorldPoint {
        self.goal
    }

    /// A passable cell near the goal is connected to the robot.
    pub fn has_path(&self) -> bool {
        self.field.is_some()
    }

    /// Path distance from `at` to the goal, cells (infinite without a path).
    pub fn distance_cells(&self, at: WorldPoint) -> f32 {
        let here = self.geometry.cell_of(at);
        self.field
            .as_ref()
            .map_or(f32::INFINITY, |f| f.cells_at(here))
    }

    /// Within the goal tolerance along the path.
    pub fn at_goal(&self, at: WorldPoint) -> bool {
        self.field.is_some() && self.distance_cells(at) <= self.tolerance_cells
    }

    /// The next action of a robot at `pose`. `decision_map` is the joint map
    /// the goal was chosen on and `own` the robot's own map: both hold the
    /// obstacles it knows (a disc of `footprint_m` must not touch them) and
    /// the unknown space it looks at when it has arrived.
    pub fn action(
        &self,
        pose: Pose2,
        decision_map: &OccupancyGrid,
        own: &OccupancyGrid,
        footprint_m: f64,
        motion: &MotionConfig,
    ) -> Action {
        self.steer(pose, decision_map, own, footprint_m, motion)
            .action
    }

    /// [`GoalFollower::action`] with the heading change it is for.
    pub fn steer(
        &self,
        pose: Pose2,
        decision_map: &OccupancyGrid,
        own: &OccupancyGrid,
        footprint_m: f64,
        motion: &MotionConfig,
    ) -> Steer {
        let Some(field) = &self.field else {
            // No path: look around in place, which also reveals the map.
            return Steer::step(Action::TurnLeft, motion);
        };
        if self.at_goal(pose.position()) {
            return look_towards_unknown(decision_map, own, pose, self.goal, motion);
        }
        let blocked = |p: WorldPoint| {
            touches_occupied(decision_map, p, footprint_m) || touches_occupied(own, p, footprint_m)
        };
        follow_clear(field, pose, motion, &blocked)
            .unwrap_or_else(|| Steer::step(Action::TurnLeft, motion))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CellState;

    fn room() -> OccupancyGrid {
        let g = GridGeometry::new(40, 20, 0.1, WorldPoint::default());
        let mut m = OccupancyGrid::unknown(g);
        for x in 0..40 {
            for y in 0..20 {
                let wall = x == 0 || y == 0 || x == 39 || y == 19 || (x == 20 && y < 14);
                m.set(
                    crate::Cell::new(x, y),
                    if wall {
                        CellState::Occupied
                    } else {
                        CellState::Free
                    },
                );
            }
        }
        m
    }

    #[test]
    fn drives_round_the_wall_then_looks_at_unknown_space() {
        let map = room();
        let g = *map.geometry();
        let (passable, slowness) = crate::inflate::costmap(&map, 0.18, 0.25);
        let mut fmm = FastMarching::new();
        let from = WorldPoint::new(1.0, 0.6);
        let goal = WorldPoint::new(3.0, 0.6);
        let f = GoalFollower::plan(&mut fmm, &g, &passable, &slowness, from, goal, 0.3);
        let start = f.distance_cells(from);
        assert!(
            start.is_finite() && start > 25.0,
            "the path goes round the wall: {start}"
        );
        assert!(!f.at_goal(from));
        let motion = MotionConfig::default();
        let action = f.action(
            Pose2::new(from.x_m, from.y_m, 0.0),
            &map,
            &map,
            0.18,
            &motion,
        );
        assert_ne!(action, Action::Forward, "facing the wall, it turns first");
        // At the goal with nothing unknown nearby, it turns in place.
        assert!(f.at_goal(goal));
        let at = Pose2::new(goal.x_m, goal.y_m, 0.0);
        assert_eq!(f.action(at, &map, &map, 0.18, &motion), Action::TurnLeft);
        // A goal sealed off from the robot, with no cell of the robot's side
        // within the snap radius, has no path.
        let goal = WorldPoint::new(3.7, 0.6);
        let mut sealed = map.clone();
        for y in 0..20 {
            sealed.set(crate::Cell::new(20, y), CellState::Occupied);
        }
        let (passable, slowness) = crate::inflate::costmap(&sealed, 0.18, 0.25);
        let f = GoalFollower::plan(&mut fmm, &g, &passable, &slowness, from, goal, 0.3);
        assert_eq!(f.distance_cells(from), f32::INFINITY);
        assert_eq!(
            f.action(Pose2::new(1.0, 0.6, 0.0), &sealed, &sealed, 0.18, &motion),
            Action::TurnLeft
        );
    }

    /// Drives `motion`'s follower from `from` (facing +x) to `goal` in an
    /// open room; returns (steps, turns) on arrival.
    fn drive(motion: &MotionConfig, from: WorldPoint, goal: WorldPoint) -> (u32, u32) {
        let g = GridGeometry::new(60, 40, 0.1, WorldPoint::default());
        let mut map = OccupancyGrid::unknown(g);
        for x in 0..60 {
            for y in 0..40 {
                let wall = x == 0 || y == 0 || x == 59 || y == 39;
                let state = if wall {
                    CellState::Occupied
                } else {
                    CellState::Free
                };
                map.set(crate::Cell::new(x, y), state);
            }
        }
        let (passable, slowness) = crate::inflate::costmap(&map, 0.18, 0.25);
        let mut fmm = FastMarching::new();
        let f = GoalFollower::plan(&mut fmm, &g, &passable, &slowness, from, goal, 0.3);
        let mut pose = Pose2::new(from.x_m, from.y_m, 0.0);
        let (mut steps, mut turns) = (0, 0);
        while !f.at_goal(pose.position()) {
            assert!(steps < 300, "never arrived: {pose:?}");
            match f.action(pose, &map, &map, 0.18, motion) {
                Action::Forward => {
                    let (s, c) = pose.yaw_rad.sin_cos();
                    pose = Pose2::new(
                        pose.x_m + motion.step_m * c,
                        pose.y_m + motion.step_m * s,
                        pose.yaw_rad,
                    );
                }
                Action::TurnLeft => {
                    pose = Pose2::new(pose.x_m, pose.y_m, pose.yaw_rad + motion.turn_rad);
                    turns += 1;
                }
                Action::TurnRight => {
                    pose = Pose2::new(pose.x_m, pose.y_m, pose.yaw_rad - motion.turn_rad);
                    turns += 1;
                }
            }
            steps += 1;
        }
        (steps, turns)
    }

    #[test]
    fn driving_on_while_the_path_shortens_saves_the_correction_turns() {
        // 22 degrees off +x: between two headings whole 15-degree turns reach.
        let (from, goal) = (WorldPoint::new(0.6, 0.6), WorldPoint::new(5.0, 2.4));
        let strict = MotionConfig::default();
        let (strict_steps, strict_turns) = drive(&strict, from, goal);
        let eager = MotionConfig {
            forward_progress: 0.8,
            ..strict
        };
        let (eager_steps, eager_turns) = drive(&eager, from, goal);
        // Both arrive; the strict follower zigzags between the two headings.
        assert!(
            strict_turns >= eager_turns + 3,
            "turns: strict {strict_turns}, driving on {eager_turns}"
        );
        assert!(
            eager_steps < strict_steps,
            "steps: strict {strict_steps}, driving on {eager_steps}"
        );
        // A step that does not shorten the path enough still turns first:
        // facing away from the goal, the robot turns.
        let away = Pose2::new(from.x_m, from.y_m, std::f64::consts::PI);
        let g = GridGeometry::new(60, 40, 0.1, WorldPoint::default());
        let mut map = OccupancyGrid::unknown(g);
        for x in 1..59 {
            for y in 1..39 {
                map.set(crate::Cell::new(x, y), CellState::Free);
            }
        }
        let (passable, slowness) = crate::inflate::costmap(&map, 0.18, 0.25);
        let mut fmm = FastMarching::new();
        let f = GoalFollower::plan(&mut fmm, &g, &passable, &slowness, from, goal, 0.3);
        assert_ne!(f.action(away, &map, &map, 0.18, &eager), Action::Forward);
    }

    #[test]
    fn the_field_reaches_past_the_robot_by_the_margin_and_matches_the_full_march() {
        // A 30 m open corridor at 5 cm; goal near one end, robot 3 m from it.
        let g = GridGeometry::new(600, 40, 0.05, WorldPoint::default());
        let passable = vec![true; g.len()];
        let slowness = vec![1.0f32; g.len()];
        let mut fmm = FastMarching::new();
        let goal = g.center_of(crate::Cell::new(20, 20));
        let from = g.center_of(crate::Cell::new(80, 20));
        let f = GoalFollower::plan(&mut fmm, &g, &passable, &slowness, from, goal, 0.3);
        let full = fmm.solve_costed(&g, &passable, &slowness, &[crate::Cell::new(20, 20)]);
        let field = f.field.as_ref().expect("a path");
        let reach = f.distance_cells(from) + (FIELD_MARGIN_M / g.resolution_m) as f32;
        let mut marched = 0;
        for (a, b) in field.as_cells().iter().zip(full.as_cells()) {
            if a.is_finite() {
                assert_eq!(a, b, "a marched cell holds the full march's value");
                marched += 1;
            } else {
                assert!(
                    *b >= reach - 1.0,
                    "only cells beyond the margin are left out: {b}"
                );
            }
        }
        assert!(
            marched < g.len() / 2,
            "the march stopped early ({marched} cells)"
        );
        assert!(f
            .distance_cells(g.center_of(crate::Cell::new(590, 20)))
            .is_infinite());
    }
}
