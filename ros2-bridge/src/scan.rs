//! `sensor_msgs/LaserScan` as the mapping crate's range scan, read as REP 117
//! says: `+inf` (or anything at or beyond `range_max`) is "no return within
//! range", `NaN`, `-inf` and readings below `range_min` are invalid and
//! skipped.

use aim_mapping::raycast::RangeScan;
use aim_ros2::msg::LaserScan;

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

#[cfg(test)]
mod tests {
    use super::*;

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
