//! Ray traversal of grid cells and integration of range scans into a map.

use crate::region::RegionBuilder;
use crate::{Cell, CellRegion, CellState, GridGeometry, OccupancyGrid, Pose2, WorldPoint};

/// A planar range scan, as ROS `sensor_msgs/LaserScan`: beam `k` points at
/// `yaw + angle_min_rad + k * angle_increment_rad` in the world frame. A range at or
/// beyond `range_max_m` (or infinite) means "no return within range"; NaN means
/// no measurement (the beam is skipped).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RangeScan {
    pub angle_min_rad: f64,
    pub angle_increment_rad: f64,
    pub range_max_m: f64,
    pub ranges_m: Vec<f32>,
}

impl RangeScan {
    /// Beam angles relative to the robot heading for a `fov_rad` scan with `beams` beams.
    pub fn layout(fov_rad: f64, beams: usize) -> (f64, f64) {
        if beams <= 1 {
            return (0.0, 0.0);
        }
        let full_circle = (fov_rad - std::f64::consts::TAU).abs() < 1e-9;
        if full_circle {
            (-std::f64::consts::PI, fov_rad / beams as f64)
        } else {
            (-fov_rad / 2.0, fov_rad / (beams - 1) as f64)
        }
    }
}

/// Visits the cells a segment crosses, in order (Amanatides-Woo traversal). `visit`
/// gets each cell and the distance in metres at which the segment enters it, and
/// returns `false` to stop.
pub fn trace(
    geometry: &GridGeometry,
    from: WorldPoint,
    to: WorldPoint,
    mut visit: impl FnMut(Cell, f64) -> bool,
) {
    let res = geometry.resolution_m;
    let (gx0, gy0) = geometry.grid_coords_of(from);
    let (gx1, gy1) = geometry.grid_coords_of(to);
    let (dx, dy) = (gx1 - gx0, gy1 - gy0);
    let len_cells = dx.hypot(dy);
    let mut cell = Cell::new(gx0.floor() as i32, gy0.floor() as i32);
    let end = Cell::new(gx1.floor() as i32, gy1.floor() as i32);
    if !visit(cell, 0.0) || len_cells == 0.0 {
        return;
    }
    let step_x = if dx > 0.0 { 1 } else { -1 };
    let step_y = if dy > 0.0 { 1 } else { -1 };
    let inv_x = if dx != 0.0 {
        len_cells / dx.abs()
    } else {
        f64::INFINITY
    };
    let inv_y = if dy != 0.0 {
        len_cells / dy.abs()
    } else {
        f64::INFINITY
    };
    // Distance along the ray (cells) to the first vertical / horizontal boundary.
    let first_boundary = |g: f64, d: f64, inv: f64| {
        if d > 0.0 {
            (g.floor() + 1.0 - g) * inv
        } else if d < 0.0 {
            (g - g.floor()) * inv
        } else {
            f64::INFINITY
        }
    };
    let mut t_x = first_boundary(gx0, dx, inv_x);
    let mut t_y = first_boundary(gy0, dy, inv_y);
    let max_steps = (end.x - cell.x).unsigned_abs() + (end.y - cell.y).unsigned_abs();
    for _ in 0..max_steps {
        let t = if t_x < t_y {
            cell.x += step_x;
            let t = t_x;
            t_x += inv_x;
            t
        } else {
            cell.y += step_y;
            let t = t_y;
            t_y += inv_y;
            t
        };
        if t > len_cells || !visit(cell, t * res) {
            return;
        }
    }
}

/// Range along one beam in a ground-truth grid: distance to the first cell that is
/// not free (unknown ground truth counts as an obstacle), capped at `range_max_m`.
pub fn cast_range(
    truth: &OccupancyGrid,
    from: WorldPoint,
    angle_rad: f64,
    range_max_m: f64,
) -> f64 {
    let to = WorldPoint::new(
        from.x_m + range_max_m * angle_rad.cos(),
        from.y_m + range_max_m * angle_rad.sin(),
    );
    let mut range = range_max_m;
    trace(truth.geometry(), from, to, |cell, t_m| {
        if truth.get(cell) == CellState::Free {
            true
        } else {
            range = t_m;
            false
        }
    });
    range
}

/// Integrates a scan taken at `pose` into `map` with the fusion rule of
/// [`CellState::fuse`]: cells a beam passes are free, the cell a beam ends in is
/// occupied when the beam returned. Infinite ranges (and ranges at or beyond
/// `range_max_m`) count as no return: free out to `range_max_m`. NaN is no
/// measurement (REP 117's invalid reading): the beam is skipped. Returns the
/// region of cells that changed, if any.
pub fn integrate_scan(
    map: &mut OccupancyGrid,
    pose: Pose2,
    scan: &RangeScan,
) -> Option<CellRegion> {
    integrate_scan_with(map, pose, scan, |_, _, _| {})
}

/// [`integrate_scan`] that also reports every changed cell with its old and new
/// state (for incremental statistics such as coverage).
pub fn integrate_scan_with(
    map: &mut OccupancyGrid,
    pose: Pose2,
    scan: &RangeScan,
    mut on_change: impl FnMut(Cell, CellState, CellState),
) -> Option<CellRegion> {
    let geometry = *map.geometry();
    let eps = 1e-3 * geometry.resolution_m;
    let from = pose.position();
    let mut changed = RegionBuilder::default();
    let mut mark = |map: &mut OccupancyGrid, cell: Cell, state: CellState| {
        let old = map.get(cell);
        let new = old.fuse(state);
        if new != old && map.set(cell, new) {
            changed.add(cell);
            on_change(cell, old, new);
        }
    };
    for (k, &r) in scan.ranges_m.iter().enumerate() {
        let angle = pose.yaw_rad + scan.angle_min_rad + k as f64 * scan.angle_increment_rad;
        let (c, s) = (angle.cos(), angle.sin());
        if r.is_nan() {
            continue;
        }
        let r = r as f64;
        let hit = r.is_finite() && r < scan.range_max_m;
        let free_len = if hit {
            (r - eps).max(0.0)
        } else {
            scan.range_max_m
        };
        let to = WorldPoint::new(from.x_m + free_len * c, from.y_m + free_len * s);
        trace(&geometry, from, to, |cell, _| {
            if geometry.contains(cell) {
                mark(map, cell, CellState::Free);
                true
            } else {
                false
            }
        });
        if hit {
            let p = WorldPoint::new(from.x_m + (r + eps) * c, from.y_m + (r + eps) * s);
            mark(map, geometry.cell_of(p), CellState::Occupied);
        }
    }
    changed.region()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn room() -> OccupancyGrid {
        // 20 x 20 free room with an occupied border.
        let g = GridGeometry::new(20, 20, 0.1, WorldPoint::default());
        let mut grid = OccupancyGrid::filled(g, CellState::Free);
        for i in 0..20 {
            for c in [
                Cell::new(i, 0),
                Cell::new(i, 19),
                Cell::new(0, i),
                Cell::new(19, i),
            ] {
                grid.set(c, CellState::Occupied);
            }
        }
        grid
    }

    #[test]
    fn trace_visits_contiguous_cells() {
        let g = GridGeometry::new(20, 20, 0.1, WorldPoint::default());
        let mut cells = Vec::new();
        trace(
            &g,
            WorldPoint::new(0.05, 0.05),
            WorldPoint::new(1.05, 0.55),
            |c, _| {
                cells.push(c);
                true
            },
        );
        assert_eq!(cells.first(), Some(&Cell::new(0, 0)));
        assert_eq!(cells.last(), Some(&Cell::new(10, 5)));
        for pair in cells.windows(2) {
            let d = (pair[1].x - pair[0].x).abs() + (pair[1].y - pair[0].y).abs();
            assert_eq!(d, 1, "4-connected steps");
        }
    }

    #[test]
    fn cast_range_hits_the_wall() {
        let truth = room();
        let r = cast_range(&truth, WorldPoint::new(1.0, 1.0), 0.0, 3.0);
        assert!(
            (r - 0.9).abs() < 1e-9,
            "wall cell 19 starts at 1.9 m, got {r}"
        );
        let r = cast_range(&truth, WorldPoint::new(1.0, 1.0), 0.0, 0.5);
        assert_eq!(r, 0.5);
    }

    #[test]
    fn scan_integration_marks_free_and_hit_cells() {
        let truth = room();
        let pose = Pose2::new(1.0, 1.0, 0.0);
        let (angle_min_rad, angle_increment_rad) = RangeScan::layout(std::f64::consts::TAU, 360);
        let ranges_m = (0..360)
            .map(|k| {
                let a = pose.yaw_rad + angle_min_rad + k as f64 * angle_increment_rad;
                cast_range(&truth, pose.position(), a, 3.0) as f32
            })
            .collect();
        let scan = RangeScan {
            angle_min_rad,
            angle_increment_rad,
            range_max_m: 3.0,
            ranges_m,
        };
        let mut map = OccupancyGrid::unknown(*truth.geometry());
        let region = integrate_scan(&mut map, pose, &scan).expect("something changed");
        assert_eq!(region, CellRegion::new(0, 0, 20, 20));
        // Noise-free: everything the scan saw agrees with the truth, and the interior is seen.
        for (m, t) in map.cells().iter().zip(truth.cells()) {
            if m.is_known() {
                assert_eq!(m, t);
            }
        }
        assert_eq!(map.count(CellState::Free), 18 * 18);
        assert!(
            integrate_scan(&mut map, pose, &scan).is_none(),
            "nothing new"
        );
    }

    #[test]
    fn nan_beams_are_skipped_and_infinite_ones_are_free_to_the_maximum() {
        let truth = room();
        let pose = Pose2::new(1.0, 1.0, 0.0);
        let scan = |r: f32| RangeScan {
            angle_min_rad: 0.0,
            angle_increment_rad: 0.0,
            range_max_m: 0.5,
            ranges_m: vec![r],
        };
        let mut map = OccupancyGrid::unknown(*truth.geometry());
        assert!(integrate_scan(&mut map, pose, &scan(f32::NAN)).is_none());
        assert_eq!(
            map.count(CellState::Free) + map.count(CellState::Occupied),
            0
        );
        assert!(integrate_scan(&mut map, pose, &scan(f32::INFINITY)).is_some());
        assert!(map.count(CellState::Free) >= 5);
        assert_eq!(map.count(CellState::Occupied), 0);
    }
}
