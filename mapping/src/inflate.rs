//! Obstacle inflation by the robot radius and the passability mask used for paths.

use crate::{CellState, OccupancyGrid};

/// Cells within `radius_m` (centre to centre) of an occupied cell are blocked, as are
/// occupied cells themselves. Returns the blocked mask, row-major.
pub fn inflated_obstacles(grid: &OccupancyGrid, radius_m: f64) -> Vec<bool> {
    let g = grid.geometry();
    let (w, h) = (g.width as i32, g.height as i32);
    let r_cells = radius_m / g.resolution_m;
    let reach = r_cells.floor() as i32;
    let offsets: Vec<(i32, i32)> = (-reach..=reach)
        .flat_map(|dy| (-reach..=reach).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f64).sqrt() <= r_cells + 1e-9)
        .collect();
    let cells = grid.cells();
    let mut blocked: Vec<bool> = cells.iter().map(|&c| c == CellState::Occupied).collect();
    if reach == 0 {
        return blocked;
    }
    let occupied = |x: i32, y: i32| {
        x >= 0 && y >= 0 && x < w && y < h && cells[(y * w + x) as usize] == CellState::Occupied
    };
    for y in 0..h {
        for x in 0..w {
            if !occupied(x, y) {
                continue;
            }
            // Interior obstacle cells add nothing beyond their boundary neighbours.
            if occupied(x - 1, y) && occupied(x + 1, y) && occupied(x, y - 1) && occupied(x, y + 1)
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

/// Where a robot may drive: known free and not within `radius_m` of an obstacle.
pub fn passable_mask(grid: &OccupancyGrid, radius_m: f64) -> Vec<bool> {
    let blocked = inflated_obstacles(grid, radius_m);
    grid.cells()
        .iter()
        .zip(blocked)
        .map(|(&c, b)| c == CellState::Free && !b)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cell, GridGeometry, WorldPoint};

    #[test]
    fn inflation_blocks_a_disc_around_obstacles() {
        let g = GridGeometry::new(11, 11, 0.1, WorldPoint::default());
        let mut grid = OccupancyGrid::filled(g, CellState::Free);
        grid.set(Cell::new(5, 5), CellState::Occupied);
        let blocked = inflated_obstacles(&grid, 0.18);
        let at = |x, y| blocked[g.index(Cell::new(x, y)).expect("inside")];
        assert!(
            at(5, 5) && at(6, 5) && at(6, 6),
            "1 and sqrt(2) cells are within 1.8"
        );
        assert!(!at(7, 5), "2 cells is beyond 1.8");
        let passable = passable_mask(&grid, 0.18);
        assert_eq!(passable.iter().filter(|p| !**p).count(), 9);
    }
}
