//! Obstacle inflation by the robot radius and the passability mask used for paths.
//!
//! A cell is blocked when a disc of the given radius centred on it would overlap
//! the square of an obstacle cell (distance measured from the centre to the
//! nearest point of the square, so it matches a disc-versus-grid collision test).

use crate::{CellState, OccupancyGrid};

/// Offsets (dx, dy) of cells whose square lies closer than `r_cells` to the
/// centre of cell (0, 0).
fn disc_offsets(r_cells: f64) -> Vec<(i32, i32)> {
    let reach = (r_cells + 0.5).ceil() as i32;
    let gap = |d: i32| ((d.abs() as f64) - 0.5).max(0.0);
    (-reach..=reach)
        .flat_map(|dy| (-reach..=reach).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| gap(dx).powi(2) + gap(dy).powi(2) < r_cells * r_cells)
        .collect()
}

/// Cells where a disc of `radius_m` would overlap an obstacle; obstacles are
/// occupied cells, and unknown cells too when `unknown_is_obstacle`.
pub fn inflated_obstacles(
    grid: &OccupancyGrid,
    radius_m: f64,
    unknown_is_obstacle: bool,
) -> Vec<bool> {
    let g = grid.geometry();
    let (w, h) = (g.width as i32, g.height as i32);
    let offsets = disc_offsets(radius_m / g.resolution_m);
    let cells = grid.cells();
    let is_obstacle =
        |c: CellState| c == CellState::Occupied || (unknown_is_obstacle && c == CellState::Unknown);
    let mut blocked: Vec<bool> = cells.iter().map(|&c| is_obstacle(c)).collect();
    let obstacle = |x: i32, y: i32| {
        x < 0 || y < 0 || x >= w || y >= h || is_obstacle(cells[(y * w + x) as usize])
    };
    for y in 0..h {
        for x in 0..w {
            if !is_obstacle(cells[(y * w + x) as usize]) {
                continue;
            }
            // Interior obstacle cells add nothing beyond their boundary neighbours.
            if obstacle(x - 1, y) && obstacle(x + 1, y) && obstacle(x, y - 1) && obstacle(x, y + 1)
            {
                continue;
            }
            for &(dx, dy) in &offsets {
                let (nx, ny) = (x + dx, y + dy);
                if nx >= 0 && ny >= 0 && nx < w && ny < h {
                    blocked[(ny * w + nx) as usize] = true;
                }
            }
        }
    }
    blocked
}

/// Where a robot of `radius_m` may drive: known free cells whose disc overlaps
/// neither an occupied nor an unknown cell.
pub fn passable_mask(grid: &OccupancyGrid, radius_m: f64) -> Vec<bool> {
    inflated_obstacles(grid, radius_m, true)
        .into_iter()
        .map(|b| !b)
        .collect()
}

/// A costmap for paths: where the footprint (`footprint_m`) fits, and the
/// cost of crossing each cell: 1, or [`crate::analysis::INFLATION_SLOWNESS`]
/// within `inflation_m` of an obstacle or unknown space.
pub fn costmap(grid: &OccupancyGrid, footprint_m: f64, inflation_m: f64) -> (Vec<bool>, Vec<f32>) {
    let passable = passable_mask(grid, footprint_m);
    let slowness = if inflation_m > footprint_m {
        inflated_obstacles(grid, inflation_m, true)
            .into_iter()
            .map(|near| {
                if near {
                    crate::analysis::INFLATION_SLOWNESS
                } else {
                    1.0
                }
            })
            .collect()
    } else {
        vec![1.0; passable.len()]
    };
    (passable, slowness)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cell, GridGeometry, WorldPoint};

    #[test]
    fn inflation_blocks_cells_whose_disc_touches_an_obstacle() {
        let g = GridGeometry::new(11, 11, 0.1, WorldPoint::default());
        let mut grid = OccupancyGrid::filled(g, CellState::Free);
        grid.set(Cell::new(5, 5), CellState::Occupied);
        let blocked = inflated_obstacles(&grid, 0.18, false);
        let at = |x, y| blocked[g.index(Cell::new(x, y)).expect("inside")];
        // Centre of (7, 5) is 1.5 cells from the obstacle square: a 1.8-cell disc overlaps.
        assert!(at(5, 5) && at(6, 5) && at(7, 5) && at(7, 6) && at(6, 6));
        // (7, 7): sqrt(1.5² + 1.5²) = 2.12 > 1.8, and (8, 5): 2.5 > 1.8.
        assert!(!at(7, 7) && !at(8, 5));
        // Unknown counts as an obstacle for passability; the border of the grid too.
        let mut unknown = OccupancyGrid::filled(g, CellState::Free);
        unknown.set(Cell::new(0, 0), CellState::Unknown);
        let passable = passable_mask(&unknown, 0.18);
        assert!(!passable[g.index(Cell::new(1, 1)).expect("inside")]);
        assert!(passable[g.index(Cell::new(5, 5)).expect("inside")]);
    }
}
