//! Pictures of an episode: the joint map with frontiers, trajectories, robots and
//! goals.

use aim_mapping::render::{region_of, robot_colour, Canvas, FRONTIER};
use aim_mapping::{CellState, WorldPoint};

use crate::{ExplorationEnv, ROBOT_RADIUS_M};

/// Renders the environment's joint map at `scale` pixels per cell with frontier
/// clusters, each robot's trajectory and position, and its current goal (X).
pub fn episode_png(env: &ExplorationEnv, goals: &[WorldPoint], scale: u32) -> Canvas {
    let obs = env.view(false);
    let truth = &env.world().truth;
    let mut canvas = Canvas::from_grid(obs.joint, scale);
    for c in obs.clusters {
        canvas.fill_cells(&c.members, FRONTIER);
    }
    for (r, trajectory) in obs.trajectories.iter().enumerate() {
        canvas.polyline(trajectory, robot_colour(r));
    }
    for (r, pose) in obs.robots.iter().enumerate() {
        canvas.disc(pose.position(), ROBOT_RADIUS_M, robot_colour(r));
        if let Some(goal) = goals.get(r) {
            canvas.cross(*goal, 3 * scale as i64, robot_colour(r));
        }
    }
    // Crop to the world's extent (its free space) plus a 2 m margin.
    match region_of(truth, 2.0, |c| c == CellState::Free) {
        Some(r) => canvas.crop_to_cells(r),
        None => canvas,
    }
}
