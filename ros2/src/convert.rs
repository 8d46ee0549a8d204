//! ROS messages as the mapping crate's types and back.
//!
//! `sensor_msgs/LaserScan` is read as REP 117 says: `+inf` (or anything at
//! or beyond `range_max`) is "no return within range", `NaN`, `-inf` and
//! readings below `range_min` are invalid and skipped. `nav_msgs/
//! OccupancyGrid` values are read with map_server's trinary thresholds
//! (>= 65 occupied, 0..=25 free, anything else unknown), and a grid whose
//! origin is rotated or that sits in another frame is resampled cell by cell.

use aim_mapping::raycast::RangeScan;
use aim_mapping::{CellRegion, CellState, OccupancyGrid, Pose2, WorldPoint};

use crate::msg::{
    Header, LaserScan, MapMetaData, OccupancyGrid as RosGrid, Point, Pose, Quaternion, Time,
};

/// Beams accepted per scan.
pub const MAX_BEAMS: usize = 16_384;

/// The scan, with ranges beyond `max_range_m` (the agent's limit, below the
/// sensor's own `range_max` for long-range lidars) counted as no return.
pub fn range_scan(s: &LaserScan, max_range_m: f64) -> Result<RangeScan, String> {
    let finite = [s.angle_min, s.angle_increment, s.range_min, s.range_max]
        .iter()
        .all(|v| v.is_finite());
    if !finite || s.range_max <= 0.0 || s.range_min < 0.0 {
        return Err(format!(
            "LaserScan with angle_min {}, angle_increment {}, range_min {}, range_max {}",
            s.angle_min, s.angle_increment, s.range_min, s.range_max
        ));
    }
    if s.ranges.is_empty() || s.ranges.len() > MAX_BEAMS {
        return Err(format!(
            "LaserScan with {} ranges (1 to {MAX_BEAMS})",
            s.ranges.len()
        ));
    }
    let range_max_m = f64::from(s.range_max).min(max_range_m);
    let range_min = f64::from(s.range_min);
    let ranges_m = s
        .ranges
        .iter()
        .map(|&r| {
            let r64 = f64::from(r);
            if r.is_nan() || r64 < range_min {
                f32::NAN
            } else if r64 >= range_max_m {
                f32::INFINITY
            } else {
                r
            }
        })
        .collect();
    Ok(RangeScan {
        angle_min_rad: f64::from(s.angle_min),
        angle_increment_rad: f64::from(s.angle_increment),
        range_max_m,
        ranges_m,
    })
}

/// The mapping crate's scan as a `LaserScan` (what a simulated ROS robot
/// publishes): no return is `+inf`.
pub fn laser_scan(scan: &RangeScan, range_min_m: f32) -> LaserScan {
    let n = scan.ranges_m.len();
    LaserScan {
        angle_min: scan.angle_min_rad as f32,
        angle_max: (scan.angle_min_rad + scan.angle_increment_rad * n.saturating_sub(1) as f64)
            as f32,
        angle_increment: scan.angle_increment_rad as f32,
        range_min: range_min_m,
        range_max: scan.range_max_m as f32,
        ranges: scan
            .ranges_m
            .iter()
            .map(|&r| {
                if f64::from(r) >= scan.range_max_m {
                    f32::INFINITY
                } else {
                    r
                }
            })
            .collect(),
        ..LaserScan::default()
    }
}

/// Cells accepted in one `OccupancyGrid`.
pub const MAX_GRID_CELLS: usize = 16_000_000;

/// A fleet-frame map as a `nav_msgs/OccupancyGrid` (same cells, same
/// origin, axis-aligned).
pub fn grid_to_ros(map: &OccupancyGrid, header: Header) -> RosGrid {
    let g = map.geometry();
    RosGrid {
        header,
        info: MapMetaData {
            map_load_time: Time::default(),
            resolution: g.resolution_m as f32,
            width: g.width,
            height: g.height,
            origin: Pose {
                position: Point {
                    x: g.origin.x_m,
                    y: g.origin.y_m,
                    z: 0.0,
                },
                orientation: Quaternion::default(),
            },
        },
        data: map.cells().iter().map(|c: &CellState| c.to_ros()).collect(),
    }
}

/// map_server's trinary reading of an occupancy value.
pub fn cell_from_ros(v: i8) -> CellState {
    match v {
        65..=100 => CellState::Occupied,
        0..=25 => CellState::Free,
        _ => CellState::Unknown,
    }
}

/// Checks a received grid: positive finite resolution, a finite origin,
/// `width * height` values, at most [`MAX_GRID_CELLS`].
pub fn check_grid(g: &RosGrid) -> Result<(), String> {
    let i = &g.info;
    let cells = i.width as usize * i.height as usize;
    let o = &i.origin;
    let q = &o.orientation;
    let finite = [o.position.x, o.position.y, q.x, q.y, q.z, q.w]
        .iter()
        .all(|v| v.is_finite() && v.abs() < 1e7);
    if !(i.resolution.is_finite() && i.resolution > 0.0 && finite) {
        return Err(format!(
            "OccupancyGrid with resolution {} and origin {:?}",
            i.resolution, o
        ));
    }
    if cells > MAX_GRID_CELLS || cells != g.data.len() {
        return Err(format!(
            "OccupancyGrid of {} x {} cells with {} values (at most {MAX_GRID_CELLS})",
            i.width,
            i.height,
            g.data.len()
        ));
    }
    Ok(())
}

/// Writes a checked grid into `into` (another geometry, in a frame where
/// the grid's own frame sits at `into_from_grid_frame`): every cell of
/// `into` whose centre falls on the grid takes the grid's value there
/// (replaced, not fused: a SLAM map may clear what it once marked). Returns
/// the region that changed.
pub fn resample_into(
    grid: &RosGrid,
    into_from_grid_frame: Pose2,
    into: &mut OccupancyGrid,
) -> Option<CellRegion> {
    let i = &grid.info;
    let res = f64::from(i.resolution);
    let origin = Pose2::new(
        i.origin.position.x,
        i.origin.position.y,
        i.origin.orientation.yaw(),
    );
    // into-frame <- grid cells' frame.
    let placed = into_from_grid_frame.then(origin);
    let back = placed.inverse();
    let g = *into.geometry();
    // The grid's corners in `into`, for the cells worth visiting.
    let (w, h) = (f64::from(i.width) * res, f64::from(i.height) * res);
    let corners = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
        .map(|(x, y)| placed.then(Pose2::new(x, y, 0.0)).position());
    let lo = |f: fn(&WorldPoint) -> f64| corners.iter().map(f).fold(f64::INFINITY, f64::min);
    let hi = |f: fn(&WorldPoint) -> f64| corners.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
    let a = g.cell_of(WorldPoint::new(lo(|p| p.x_m), lo(|p| p.y_m)));
    let b = g.cell_of(WorldPoint::new(hi(|p| p.x_m), hi(|p| p.y_m)));
    let (x0, y0) = (a.x.max(0), a.y.max(0));
    let (x1, y1) = (b.x.min(g.width as i32 - 1), b.y.min(g.height as i32 - 1));
    let mut changed = aim_mapping::region::RegionBuilder::default();
    for y in y0..=y1 {
        for x in x0..=x1 {
            let cell = aim_mapping::Cell::new(x, y);
            let p = back.then(Pose2::new(
                g.center_of(cell).x_m,
                g.center_of(cell).y_m,
                0.0,
            ));
            let (gx, gy) = ((p.x_m / res).floor(), (p.y_m / res).floor());
            if !(0.0..f64::from(i.width)).contains(&gx) || !(0.0..f64::from(i.height)).contains(&gy)
            {
                continue;
            }
            let v = grid.data[gy as usize * i.width as usize + gx as usize];
            if into.get(cell) != cell_from_ros(v) && into.set(cell, cell_from_ros(v)) {
                changed.add(cell);
            }
        }
    }
    changed.region()
}

#[cfg(test)]
mod tests {
    use super::*;
    use aim_mapping::GridGeometry;

    #[test]
    fn a_grid_in_a_turned_frame_lands_where_it_belongs() {
        // A 4 x 2 robot map at 0.5 m: the left half free, the right half
        // occupied, its frame a quarter turn from the fleet's at (10, 10).
        let ros = RosGrid {
            info: MapMetaData {
                resolution: 0.5,
                width: 4,
                height: 2,
                ..MapMetaData::default()
            },
            data: vec![0, 0, 100, 100, 0, 0, 100, 100],
            ..RosGrid::default()
        };
        check_grid(&ros).expect("valid");
        let mut fleet =
            OccupancyGrid::unknown(GridGeometry::new(40, 40, 0.25, WorldPoint::new(5.0, 5.0)));
        let region = resample_into(
            &ros,
            Pose2::new(10.0, 10.0, std::f64::consts::FRAC_PI_2),
            &mut fleet,
        )
        .expect("changed");
        let g = *fleet.geometry();
        // Robot-frame +x is fleet +y: the free half is just above (10, 10),
        // the occupied half above that; robot +y is fleet -x.
        let at = |x: f64, y: f64| fleet.get(g.cell_of(WorldPoint::new(x, y)));
        assert_eq!(at(9.6, 10.4), CellState::Free);
        assert_eq!(at(9.6, 11.6), CellState::Occupied);
        assert_eq!(at(10.4, 10.4), CellState::Unknown, "outside the grid");
        assert_eq!(
            fleet.count(CellState::Free) + fleet.count(CellState::Occupied),
            32
        );
        assert!(region.width >= 4 && region.height >= 8, "{region:?}");
        assert!(resample_into(
            &ros,
            Pose2::new(10.0, 10.0, std::f64::consts::FRAC_PI_2),
            &mut fleet
        )
        .is_none());
        for bad in [
            RosGrid {
                data: vec![0; 7],
                ..ros.clone()
            },
            RosGrid {
                info: MapMetaData {
                    resolution: f32::NAN,
                    ..ros.info
                },
                ..ros.clone()
            },
        ] {
            assert!(check_grid(&bad).is_err());
        }
        assert_eq!(cell_from_ros(30), CellState::Unknown);
        assert_eq!(cell_from_ros(70), CellState::Occupied);
        assert_eq!(cell_from_ros(-1), CellState::Unknown);
    }

    #[test]
    fn rep_117_readings() {
        let s = LaserScan {
            angle_min: -1.0,
            angle_increment: 0.5,
            range_min: 0.1,
            range_max: 30.0,
            ranges: vec![2.0, f32::INFINITY, f32::NAN, f32::NEG_INFINITY, 0.05, 12.0],
            ..LaserScan::default()
        };
        let r = range_scan(&s, 8.0).expect("valid");
        assert_eq!(r.range_max_m, 8.0);
        assert_eq!(r.ranges_m[0], 2.0);
        assert_eq!(r.ranges_m[1], f32::INFINITY);
        assert!(r.ranges_m[2].is_nan() && r.ranges_m[3].is_nan() && r.ranges_m[4].is_nan());
        assert_eq!(r.ranges_m[5], f32::INFINITY, "beyond max_range_m");
        for bad in [
            LaserScan {
                angle_increment: f32::NAN,
                ..s.clone()
            },
            LaserScan {
                ranges: vec![],
                ..s.clone()
            },
            LaserScan {
                ranges: vec![1.0; MAX_BEAMS + 1],
                ..s.clone()
            },
            LaserScan {
                range_max: 0.0,
                ..s.clone()
            },
        ] {
            assert!(range_scan(&bad, 8.0).is_err());
        }
        let back = laser_scan(&r, 0.1);
        assert_eq!(back.ranges[1], f32::INFINITY);
        assert_eq!(back.angle_max, 1.5);
    }
}
