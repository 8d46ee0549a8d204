//! What lies past the frontiers, as a planner may believe it: the band of
//! unknown space near known free space ([`imagined_band`]), the worlds the
//! rollout teacher continues an episode in ([`imagine`]: every band cell
//! free, the truth, or a prediction), and the [`OccupancyPredictor`] trait
//! a learned map predictor implements (`aim-policy` has one; this crate has
//! no networks).

use std::collections::VecDeque;

use aim_mapping::{Cell, CellState, OccupancyGrid};

use crate::SimError;

/// Predicts the unknown part of a joint map from its known part.
pub trait OccupancyPredictor: Send + Sync + std::fmt::Debug {
    /// A short name for errors and reports.
    fn name(&self) -> &str;

    /// How far past known free space it predicts, metres (cells beyond get
    /// no prediction).
    fn horizon_m(&self) -> f64;

    /// The grid resolution it reads, metres; other grids are an error.
    fn resolution_m(&self) -> f64;

    /// One flag per cell of `joint`, in its index order: whether the cell is
    /// predicted free. Only unknown cells' flags are read; a predictor sees
    /// nothing but `joint`.
    fn predict_free(&self, joint: &OccupancyGrid) -> Result<Vec<bool>, SimError>;
}

/// The 4-connected breadth-first depth, in cells, of every unknown cell
/// within `horizon_m` of a known free cell, spreading through unknown cells
/// only (`u32::MAX`: outside the band, or not unknown). Known free cells
/// have depth 0. The search does not read what the unknown cells are, so
/// this is the band every belief below is drawn in (the cells a map
/// predictor is trained and scored on).
pub fn imagined_band(joint: &OccupancyGrid, horizon_m: f64) -> Vec<u32> {
    band(joint, horizon_m, |_| true)
}

/// `joint` with the band within `horizon_m` of known free space as
/// `predictor` predicts it ([`imagine`] through the cells it calls free): the
/// world of [`crate::ExplorationEnv::predicted`] and
/// [`crate::ExplorationEnv::predicted_from`]. A bad horizon, a failed
/// prediction or one of the wrong size is an error.
pub(crate) fn predicted_belief(
    joint: &OccupancyGrid,
    horizon_m: f64,
    predictor: &dyn OccupancyPredictor,
) -> Result<OccupancyGrid, SimError> {
    crate::check_imagined_horizon(horizon_m)?;
    let free = predictor.predict_free(joint)?;
    if free.len() != joint.cells().len() {
        return Err(SimError::Prediction(format!(
            "{} predicted {} cells for a joint map of {}",
            predictor.name(),
            free.len(),
            joint.cells().len()
        )));
    }
    Ok(imagine(joint, horizon_m, |i| free[i]))
}

/// The joint map with the unknown cells within `horizon_m` of a known free
/// cell (breadth first through unknown cells, 4-connected) set by `free`:
/// the search spreads only through cells `free` says are free (so a
/// believed wall hides what is behind it), those cells become free, the
/// band cells it calls not free become obstacles, and every unknown cell
/// outside the band is an obstacle. `|_| true` is the optimistic imagined
/// world, the truth's free cells the peeked world.
pub(crate) fn imagine(
    joint: &OccupancyGrid,
    horizon_m: f64,
    free: impl Fn(usize) -> bool,
) -> OccupancyGrid {
    let depth = band(joint, horizon_m, &free);
    let mut belief = joint.clone();
    for (i, (c, &d)) in belief.cells_mut().iter_mut().zip(&depth).enumerate() {
        if *c == CellState::Unknown {
            *c = if d != u32::MAX && free(i) {
                CellState::Free
            } else {
                CellState::Occupied
            };
        }
    }
    belief
}

/// Breadth first from every known free cell through unknown cells, at most
/// `horizon_m` deep, continuing only from cells `free` accepts; every
/// unknown cell it reaches gets its depth.
fn band(joint: &OccupancyGrid, horizon_m: f64, free: impl Fn(usize) -> bool) -> Vec<u32> {
    let g = *joint.geometry();
    let depth_cells = (horizon_m / g.resolution_m).round() as u32;
    let mut depth = vec![u32::MAX; g.len()];
    let mut queue = VecDeque::new();
    for (i, &c) in joint.cells().iter().enumerate() {
        if c == CellState::Free {
            depth[i] = 0;
            queue.push_back(i);
        }
    }
    while let Some(i) = queue.pop_front() {
        if depth[i] >= depth_cells {
            continue;
        }
        let c = g.cell_at_index(i);
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            if let Some(n) = g.index(Cell::new(c.x + dx, c.y + dy)) {
                if depth[n] == u32::MAX && joint.cells()[n] == CellState::Unknown {
                    depth[n] = depth[i] + 1;
                    if free(n) {
                        queue.push_back(n);
                    }
                }
            }
        }
    }
    depth
}
