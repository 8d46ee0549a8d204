//! Depth-scan sensor: 90° field of view and 3 m range by default, 360° LiDAR
//! mode, optional Gaussian range and pose noise.

use aim_mapping::raycast::{cast_range, RangeScan};
use aim_mapping::{OccupancyGrid, Pose2};
use rand::Rng;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    pub fov_deg: f64,
    pub range_m: f64,
    /// Beams per scan; 0 picks enough that neighbouring beams are at most one
    /// cell apart at full range.
    pub beams: usize,
    /// Standard deviation of range noise, metres (0 = noise-free).
    pub range_noise_m: f64,
    /// Standard deviation of the pose error the robot believes, metres / radians.
    pub pose_noise_m: f64,
    pub yaw_noise_rad: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            fov_deg: 90.0,
            range_m: 3.0,
            beams: 0,
            range_noise_m: 0.0,
            pose_noise_m: 0.0,
            yaw_noise_rad: 0.0,
        }
    }
}

impl SensorConfig {
    /// The 360° LiDAR variant.
    pub fn lidar() -> Self {
        Self {
            fov_deg: 360.0,
            ..Self::default()
        }
    }

    pub fn beam_count(&self, resolution_m: f64) -> usize {
        if self.beams > 0 {
            return self.beams;
        }
        (self.fov_deg.to_radians() * self.range_m / resolution_m).ceil() as usize + 1
    }

    pub fn is_noisy(&self) -> bool {
        self.range_noise_m > 0.0 || self.pose_noise_m > 0.0 || self.yaw_noise_rad > 0.0
    }
}

/// Standard normal sample (Box-Muller).
fn gaussian(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A scan at the true pose, with range noise when configured.
pub fn scan(
    truth: &OccupancyGrid,
    pose: Pose2,
    cfg: &SensorConfig,
    rng: &mut impl Rng,
) -> RangeScan {
    let beams = cfg.beam_count(truth.geometry().resolution_m);
    let (angle_min_rad, angle_increment_rad) = RangeScan::layout(cfg.fov_deg.to_radians(), beams);
    let from = pose.position();
    let ranges_m = (0..beams)
        .map(|k| {
            let a = pose.yaw_rad + angle_min_rad + k as f64 * angle_increment_rad;
            let mut r = cast_range(truth, from, a, cfg.range_m);
            if cfg.range_noise_m > 0.0 && r < cfg.range_m {
                r = (r + cfg.range_noise_m * gaussian(rng)).clamp(0.0, cfg.range_m);
            }
            r as f32
        })
        .collect();
    RangeScan {
        angle_min_rad,
        angle_increment_rad,
        range_max_m: cfg.range_m,
        ranges_m,
    }
}

/// The pose the robot believes it is at (true pose plus noise when configured).
pub fn believed_pose(pose: Pose2, cfg: &SensorConfig, rng: &mut impl Rng) -> Pose2 {
    if cfg.pose_noise_m <= 0.0 && cfg.yaw_noise_rad <= 0.0 {
        return pose;
    }
    Pose2::new(
        pose.x_m + cfg.pose_noise_m * gaussian(rng),
        pose.y_m + cfg.pose_noise_m * gaussian(rng),
        pose.yaw_rad + cfg.yaw_noise_rad * gaussian(rng),
    )
}
