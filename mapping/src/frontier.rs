//! Frontier cells: known-free cells with an unknown 4-neighbour.

use crate::{Cell, CellState, OccupancyGrid};

/// All frontier cells, in row-major order (deterministic).
pub fn frontier_cells(grid: &OccupancyGrid) -> Vec<Cell> {
    let (w, h) = (grid.width() as usize, grid.height() as usize);
    let cells = grid.cells();
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if cells[i] != CellState::Free {
                continue;
            }
            let unknown = (x > 0 && cells[i - 1] == CellState::Unknown)
                || (x + 1 < w && cells[i + 1] == CellState::Unknown)
                || (y > 0 && cells[i - w] == CellState::Unknown)
                || (y + 1 < h && cells[i + w] == CellState::Unknown);
            if unknown {
                out.push(Cell::new(x as i32, y as i32));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{GridGeometry, WorldPoint};

    #[test]
    fn frontier_is_the_free_border_next_to_unknown() {
        // 5x3: left two columns free, column 2 occupied in the middle row, rest unknown.
        let g = GridGeometry::new(5, 3, 0.1, WorldPoint::default());
        let mut grid = OccupancyGrid::unknown(g);
        for y in 0..3 {
            for x in 0..2 {
                grid.set(Cell::new(x, y), CellState::Free);
            }
        }
        grid.set(Cell::new(2, 1), CellState::Occupied);
        let f = frontier_cells(&grid);
        assert_eq!(f, vec![Cell::new(1, 0), Cell::new(1, 2)]);
    }
}
