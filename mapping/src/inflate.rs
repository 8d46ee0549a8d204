//! Obstacle inflation by the robot radius and the passability mask used for paths.
//!
//! A cell is blocked when a disc of the given radius centred on it would overlap
//! the square of an obstacle cell (distance measured from the centre to the
//! nearest point of the square, so it matches a disc-versus-grid collision test).

use crate::{CellState, OccupancyGrid};

/// Offsets (dx, dy) of cells whose square lies closer than `r_cells` to the
/// centre of cell (0, 0). The reference definition of inflation (the
/// separable pass below must agree with stamping these; tests compare them).
#[cfg(test)]
fn disc_offsets(r_cells: f64) -> Vec<(i32, i32)> {
    let reach = (r_cells + 0.5).ceil() as i32;
    let gap = |d: i32| ((d.abs() as f64) - 0.5).max(0.0);
    (-reach..=reach)
        .flat_map(|dy| (-reach..=reach).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| gap(dx).powi(2) + gap(dy).powi(2) < r_cells * r_cells)
        .collect()
}

/// Four times the squared gap between the centre of a cell and the square of
/// a cell `d` cells away along one axis: `(2|d| - 1)^2`, 0 for `d = 0`. In
/// these units every comparison is exact integer arithmetic.
fn gap4(d: usize) -> u32 {
    if d == 0 {
        0
    } else {
        let g = 2 * d as u32 - 1;
        g * g
    }
}

/// For every cell, four times the squared distance from its centre to the
/// nearest obstacle square, saturated at `cap` (obstacles beyond `reach_cells`
/// rows or columns are not looked at). Separable: nearest obstacle along each
/// row first, then the minimum over the rows within reach. Obstacles are
/// occupied cells, and unknown cells too when `unknown_is_obstacle`; the
/// grid's border is not an obstacle.
fn obstacle_gap4(grid: &OccupancyGrid, reach_cells: usize, unknown_is_obstacle: bool) -> Vec<u32> {
    let g = grid.geometry();
    let (w, h) = (g.width as usize, g.height as usize);
    let cap = gap4(reach_cells + 1);
    let is_obstacle =
        |c: CellState| c == CellState::Occupied || (unknown_is_obstacle && c == CellState::Unknown);
    // When unknown space is an obstacle, everything beyond the known cells'
    // bounding box (grown by the reach) is an obstacle cell itself: only the
    // box needs the passes (early in exploration it is a small part of the map).
    let (x0, x1, y0, y1) = if unknown_is_obstacle {
        match known_bounds(grid) {
            Some((x0, x1, y0, y1)) => (
                x0.saturating_sub(reach_cells + 1),
                (x1 + reach_cells + 2).min(w),
                y0.saturating_sub(reach_cells + 1),
                (y1 + reach_cells + 2).min(h),
            ),
            None => return vec![0; w * h],
        }
    } else {
        (0, w, 0, h)
    };
    let bw = x1 - x0;
    // Per row: gap4 of the distance to the nearest obstacle in the same row.
    let mut row_gap = vec![cap; bw * (y1 - y0)];
    for (y, out) in (y0..y1).zip(row_gap.chunks_mut(bw.max(1))) {
        let cells = &grid.cells()[y * w + x0..y * w + x1];
        let mut last: Option<usize> = None;
        for (x, &c) in cells.iter().enumerate() {
            if is_obstacle(c) {
                last = Some(x);
            }
            if let Some(l) = last {
                if x - l <= reach_cells {
                    out[x] = gap4(x - l);
                }
            }
        }
        let mut next: Option<usize> = None;
        for x in (0..cells.len()).rev() {
            if is_obstacle(cells[x]) {
                next = Some(x);
            }
            if let Some(n) = next {
                if n - x <= reach_cells {
                    out[x] = out[x].min(gap4(n - x));
                }
            }
        }
    }
    // Across rows: min over dy of row_gap[y + dy] + gap4(dy); outside the box
    // every cell is an obstacle (gap 0).
    let mut gap = vec![0; w * h];
    let mut acc = vec![cap; bw];
    for y in y0..y1 {
        acc.fill(cap);
        let lo = y.saturating_sub(reach_cells).max(y0);
        let hi = (y + reach_cells).min(y1 - 1);
        for yy in lo..=hi {
            let add = gap4(y.abs_diff(yy));
            let row = &row_gap[(yy - y0) * bw..(yy - y0 + 1) * bw];
            for (o, &r) in acc.iter_mut().zip(row) {
                *o = (*o).min(r + add);
            }
        }
        gap[y * w + x0..y * w + x1].copy_from_slice(&acc);
    }
    gap
}

/// The bounding box `(x0, x1, y0, y1)` (ends exclusive) of the cells that are
/// not unknown; `None` when all are.
fn known_bounds(grid: &OccupancyGrid) -> Option<(usize, usize, usize, usize)> {
    let w = grid.geometry().width as usize;
    let mut bounds: Option<(usize, usize, usize, usize)> = None;
    for (y, row) in grid.cells().chunks(w.max(1)).enumerate() {
        let Some(first) = row.iter().position(|&c| c != CellState::Unknown) else {
            continue;
        };
        let last = row
            .iter()
            .rposition(|&c| c != CellState::Unknown)
            .unwrap_or(first);
        bounds = Some(match bounds {
            None => (first, last + 1, y, y + 1),
            Some((x0, x1, y0, _)) => (x0.min(first), x1.max(last + 1), y0, y + 1),
        });
    }
    bounds
}

/// Whether a cell at four-times-squared gap `gap4` is within `r_cells`
/// (the disc overlaps the obstacle's square: gap < r).
fn within(gap4: u32, r_cells: f64) -> bool {
    (gap4 as f64) < 4.0 * (r_cells * r_cells)
}

/// Cells where a disc of `radius_m` would overlap an obstacle; obstacles are
/// occupied cells, and unknown cells too when `unknown_is_obstacle`.
pub fn inflated_obstacles(
    grid: &OccupancyGrid,
    radius_m: f64,
    unknown_is_obstacle: bool,
) -> Vec<bool> {
    let r_cells = radius_m / grid.geometry().resolution_m;
    let reach = (r_cells.max(0.0) + 0.5).ceil() as usize;
    let gap = obstacle_gap4(grid, reach, unknown_is_obstacle);
    // An obstacle cell is blocked even at radius 0 (gap 0 is not < 0).
    gap.into_iter()
        .map(|g| g == 0 || within(g, r_cells))
        .collect()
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
/// within `inflation_m` of an obstacle or unknown space. One pass over the
/// map serves both radii.
pub fn costmap(grid: &OccupancyGrid, footprint_m: f64, inflation_m: f64) -> (Vec<bool>, Vec<f32>) {
    let res = grid.geometry().resolution_m;
    let (foot_cells, infl_cells) = (footprint_m / res, inflation_m / res);
    let reach = (foot_cells.max(infl_cells).max(0.0) + 0.5).ceil() as usize;
    let gap = obstacle_gap4(grid, reach, true);
    let passable = gap
        .iter()
        .map(|&g| !(g == 0 || within(g, foot_cells)))
        .collect();
    let slowness = if inflation_m > footprint_m {
        gap.iter()
            .map(|&g| {
                if g == 0 || within(g, infl_cells) {
                    crate::analysis::INFLATION_SLOWNESS
                } else {
                    1.0
                }
            })
            .collect()
    } else {
        vec![1.0; gap.len()]
    };
    (passable, slowness)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cell, GridGeometry, WorldPoint};

    /// Inflation as first defined: stamp the disc around every obstacle cell.
    fn stamped(grid: &OccupancyGrid, radius_m: f64, unknown_is_obstacle: bool) -> Vec<bool> {
        let g = grid.geometry();
        let (w, h) = (g.width as i32, g.height as i32);
        let offsets = disc_offsets(radius_m / g.resolution_m);
        let is_obstacle = |c: CellState| {
            c == CellState::Occupied || (unknown_is_obstacle && c == CellState::Unknown)
        };
        let mut blocked: Vec<bool> = grid.cells().iter().map(|&c| is_obstacle(c)).collect();
        for y in 0..h {
            for x in 0..w {
                if is_obstacle(grid.cells()[(y * w + x) as usize]) {
                    for &(dx, dy) in &offsets {
                        let (nx, ny) = (x + dx, y + dy);
                        if nx >= 0 && ny >= 0 && nx < w && ny < h {
                            blocked[(ny * w + nx) as usize] = true;
                        }
                    }
                }
            }
        }
        blocked
    }

    #[test]
    fn the_separable_pass_equals_stamping_discs() {
        let g = GridGeometry::new(67, 41, 0.05, WorldPoint::default());
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as u32
        };
        for (density, boxed) in [
            (1u32, false),
            (5, false),
            (20, false),
            (60, false),
            (5, true),
            (20, true),
        ] {
            let mut grid = OccupancyGrid::filled(g, CellState::Free);
            for (i, c) in grid.cells_mut().iter_mut().enumerate() {
                let r = next() % 100;
                // Boxed: everything outside a box is unknown (the bounding-box
                // path); otherwise scattered states everywhere.
                let (x, y) = (i % 67, i / 67);
                if boxed && !((20..40).contains(&x) && (10..25).contains(&y)) {
                    *c = CellState::Unknown;
                    continue;
                }
                *c = if r < density {
                    CellState::Occupied
                } else if r < 2 * density {
                    CellState::Unknown
                } else {
                    CellState::Free
                };
            }
            for radius_m in [0.0, 0.04, 0.05, 0.1, 0.18, 0.25, 0.33] {
                for unknown in [false, true] {
                    assert_eq!(
                        inflated_obstacles(&grid, radius_m, unknown),
                        stamped(&grid, radius_m, unknown),
                        "density {density} %, boxed {boxed}, radius {radius_m} m, unknown {unknown}"
                    );
                }
            }
            let (passable, slowness) = costmap(&grid, 0.18, 0.25);
            assert_eq!(passable, passable_mask(&grid, 0.18));
            let near = stamped(&grid, 0.25, true);
            for (s, n) in slowness.iter().zip(near) {
                assert_eq!(
                    *s,
                    if n {
                        crate::analysis::INFLATION_SLOWNESS
                    } else {
                        1.0
                    }
                );
            }
        }
    }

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
