//! Per-robot frames. A robot reports its pose in its own map or odometry
//! frame (REP 105); the fleet shares one frame. `fleet_from_robot` (x, y,
//! yaw of the robot frame's origin in the fleet frame) maps one to the other:
//! the agent puts every pose, and so every map cell it fuses, on the wire in
//! the fleet frame, and takes goals from the wire back into the robot's
//! frame. Scans and the discrete actions are relative to the robot, so they
//! need no transform.

use aim_mapping::navigate::{Action, Steer};
use aim_mapping::{CellRegion, OccupancyGrid, Pose2, WorldPoint};
use nalgebra::{Isometry2, Point2, Vector2};
use serde::{Deserialize, Serialize};

use crate::{Drive, NavState, Reading, RobotBackend};

/// `[fleet_from_robot]` in `aim agent`'s config: where the robot's own frame
/// sits in the fleet frame. Yaw is counter-clockwise from the fleet's +x
/// (REP 103). The default is the identity (the robot's frame is the fleet's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FrameTransform {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

impl FrameTransform {
    pub fn validate(&self) -> Result<(), String> {
        if [self.x_m, self.y_m, self.yaw_rad]
            .iter()
            .all(|v| v.is_finite())
        {
            Ok(())
        } else {
            Err(format!(
                "fleet_from_robot {self:?}: every value must be finite"
            ))
        }
    }

    pub fn is_identity(&self) -> bool {
        *self == Self::default()
    }

    pub fn isometry(&self) -> Isometry2<f64> {
        Isometry2::new(Vector2::new(self.x_m, self.y_m), self.yaw_rad)
    }

    /// A pose in the robot frame, in the fleet frame.
    pub fn to_fleet(&self, pose: Pose2) -> Pose2 {
        let iso = self.isometry() * pose.world_from_robot();
        Pose2::new(
            iso.translation.x,
            iso.translation.y,
            wrap(iso.rotation.angle()),
        )
    }

    /// A fleet-frame point (a goal) in the robot frame.
    pub fn point_to_robot(&self, p: WorldPoint) -> WorldPoint {
        let q = self
            .isometry()
            .inverse_transform_point(&Point2::new(p.x_m, p.y_m));
        WorldPoint::new(q.x, q.y)
    }

    /// A robot-frame point in the fleet frame.
    pub fn point_to_fleet(&self, p: WorldPoint) -> WorldPoint {
        let q = self.isometry().transform_point(&Point2::new(p.x_m, p.y_m));
        WorldPoint::new(q.x, q.y)
    }

    /// A fleet-frame pose in the robot frame.
    pub fn to_robot(&self, pose: Pose2) -> Pose2 {
        let iso = self.isometry().inverse() * pose.world_from_robot();
        Pose2::new(
            iso.translation.x,
            iso.translation.y,
            wrap(iso.rotation.angle()),
        )
    }
}

/// An angle in (-pi, pi].
fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

/// A backend whose poses are reported in the robot's own frame, seen in the
/// fleet frame.
pub struct Framed<B> {
    inner: B,
    frame: FrameTransform,
}

impl<B: RobotBackend> Framed<B> {
    pub fn new(inner: B, frame: FrameTransform) -> Self {
        Self { inner, frame }
    }
}

impl<B: RobotBackend> RobotBackend for Framed<B> {
    fn read(&mut self) -> Result<Reading, String> {
        let mut r = self.inner.read()?;
        r.pose = self.frame.to_fleet(r.pose);
        Ok(r)
    }

    fn drive(&self) -> Drive {
        self.inner.drive()
    }

    fn act(&mut self, action: Action) -> Result<bool, String> {
        self.inner.act(action)
    }

    fn steer(&mut self, steer: Steer) -> Result<bool, String> {
        // A turn is the same in either frame.
        self.inner.steer(steer)
    }

    fn hold(&mut self) -> Result<(), String> {
        self.inner.hold()
    }

    fn navigate(&mut self, goal: Option<WorldPoint>) -> Result<NavState, String> {
        self.inner
            .navigate(goal.map(|g| self.frame.point_to_robot(g)))
    }

    fn maps_itself(&self) -> bool {
        self.inner.maps_itself()
    }

    fn rejected(&self) -> u64 {
        self.inner.rejected()
    }

    fn own_map(
        &mut self,
        local: &mut OccupancyGrid,
        fleet_from_robot: Pose2,
    ) -> Option<CellRegion> {
        let f = self.frame;
        self.inner.own_map(
            local,
            fleet_from_robot.then(Pose2::new(f.x_m, f.y_m, f.yaw_rad)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_and_goals_go_to_the_fleet_frame_and_back() {
        // The robot's map frame sits at (10, 5) in the fleet frame, turned a
        // quarter turn counter-clockwise.
        let f = FrameTransform {
            x_m: 10.0,
            y_m: 5.0,
            yaw_rad: std::f64::consts::FRAC_PI_2,
        };
        // One metre along the robot's +x is one metre along the fleet's +y.
        let p = f.to_fleet(Pose2::new(1.0, 0.0, 0.0));
        assert!((p.x_m - 10.0).abs() < 1e-12 && (p.y_m - 6.0).abs() < 1e-12);
        assert!((p.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let back = f.to_robot(p);
        assert!(
            back.x_m.abs() - 1.0 < 1e-12 && back.y_m.abs() < 1e-12 && back.yaw_rad.abs() < 1e-12
        );
        let g = f.point_to_robot(WorldPoint::new(10.0, 7.0));
        assert!((g.x_m - 2.0).abs() < 1e-12 && g.y_m.abs() < 1e-12);
        let h = f.point_to_fleet(g);
        assert!((h.x_m - 10.0).abs() < 1e-12 && (h.y_m - 7.0).abs() < 1e-12);
        // Yaw stays in (-pi, pi].
        let t = FrameTransform {
            yaw_rad: 3.0,
            ..FrameTransform::default()
        };
        let y = t.to_fleet(Pose2::new(0.0, 0.0, 3.0)).yaw_rad;
        assert!((y - (6.0 - std::f64::consts::TAU)).abs() < 1e-12, "{y}");
        assert!(FrameTransform::default().is_identity());
        assert!(FrameTransform {
            x_m: f64::NAN,
            ..FrameTransform::default()
        }
        .validate()
        .is_err());
    }
}
