//! The latest planar transform of every `/tf` edge, and chains of them.
//!
//! ROS robots publish a tree (`map` -> `odom` from SLAM or AMCL, `odom` ->
//! `base_link` from odometry); the agent needs `pose_frame` -> `base_frame`,
//! which may be one edge or several. Only the newest transform of each edge
//! is kept (the agent wants the robot's pose now, not at a past time), and
//! each transform is flattened to the plane (x, y, yaw). Freshness is the
//! local arrival time: a robot's clock (or its simulated time) need not be
//! ours.

use std::collections::HashMap;
use std::time::Instant;

use aim_mapping::Pose2;
use aim_ros2::msg::TransformStamped;

use crate::config::frame;

/// Longest chain followed (a tree deeper than this is a loop or a mistake).
const MAX_DEPTH: usize = 16;
/// Edges kept (a hostile or broken publisher cannot grow the buffer).
const MAX_EDGES: usize = 256;

#[derive(Debug, Default)]
pub struct TfBuffer {
    /// child -> (parent, parent_from_child, when it arrived; `None` for a
    /// static transform, from `/tf_static`, which never goes stale).
    edges: HashMap<String, (String, Pose2, Option<Instant>)>,
    /// Transforms refused (non-finite, empty frames, a full buffer).
    pub rejected: u64,
}

impl TfBuffer {
    /// A transform from `/tf`, which stays fresh only while it is repeated.
    pub fn insert(&mut self, t: &TransformStamped, arrived: Instant) {
        self.insert_edge(t, Some(arrived));
    }

    /// A transform from `/tf_static` (a sensor mount, base_footprint ->
    /// base_link): valid until replaced.
    pub fn insert_static(&mut self, t: &TransformStamped) {
        self.insert_edge(t, None);
    }

    fn insert_edge(&mut self, t: &TransformStamped, arrived: Option<Instant>) {
        let parent = frame(&t.header.frame_id);
        let child = frame(&t.child_frame_id);
        let pose = Pose2::new(t.translation.x, t.translation.y, t.rotation.yaw());
        let full = self.edges.len() >= MAX_EDGES && !self.edges.contains_key(child);
        if parent.is_empty() || child.is_empty() || parent == child || !pose.is_finite() || full {
            self.rejected += 1;
            return;
        }
        self.edges
            .insert(child.to_owned(), (parent.to_owned(), pose, arrived));
    }

    /// `parent_from_child`: the pose of `child` in `parent`, through their
    /// nearest common ancestor (either may be above the other, as `odom`
    /// is below `map`), and when the oldest changing edge used arrived (the
    /// pose is only as live as its stalest link: odometry that stopped while
    /// SLAM still publishes `map` -> `odom` is a stale pose); `None` while a
    /// link is missing.
    pub fn lookup(&self, parent: &str, child: &str) -> Option<(Pose2, Instant)> {
        let up = self.ancestors(frame(child));
        let down = self.ancestors(frame(parent));
        // The first ancestor of `child` that is also one of `parent`'s.
        for (frame_c, common_from_child, t_c) in &up {
            if let Some((_, common_from_parent, t_p)) = down.iter().find(|a| a.0 == *frame_c) {
                let oldest = match (t_c, t_p) {
                    (Some(a), Some(b)) => Some((*a).min(*b)),
                    (a, b) => a.or(*b),
                };
                let pose = common_from_parent.inverse().then(*common_from_child);
                // Static links (and a frame's own pose) are live whenever asked.
                return Some((pose, oldest.unwrap_or_else(Instant::now)));
            }
        }
        None
    }

    /// `frame` and each frame above it, with `ancestor_from_frame` and the
    /// oldest arrival of a changing edge on the way.
    fn ancestors<'a>(&'a self, mut at: &'a str) -> Vec<(&'a str, Pose2, Option<Instant>)> {
        let mut out = vec![(at, Pose2::default(), None)];
        let mut pose = Pose2::default();
        let mut oldest: Option<Instant> = None;
        for _ in 0..MAX_DEPTH {
            let Some((up, edge, t)) = self.edges.get(at) else {
                break;
            };
            pose = edge.then(pose);
            if let Some(t) = t {
                oldest = Some(oldest.map_or(*t, |o| o.min(*t)));
            }
            at = up;
            if out.iter().any(|a| a.0 == at) {
                break; // a loop
            }
            out.push((at, pose, oldest));
        }
        out
    }

    /// The frames known, for error messages.
    pub fn edges(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .edges
            .iter()
            .map(|(child, (parent, _, _))| format!("{parent} -> {child}"))
            .collect();
        out.sort();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aim_ros2::msg::{Header, Quaternion, Vector3};

    fn edge(parent: &str, child: &str, x: f64, y: f64, yaw: f64) -> TransformStamped {
        TransformStamped {
            header: Header {
                frame_id: parent.into(),
                ..Header::default()
            },
            child_frame_id: child.into(),
            translation: Vector3 { x, y, z: 0.3 },
            rotation: Quaternion::from_yaw(yaw),
        }
    }

    #[test]
    fn chains_compose_and_missing_links_are_none() {
        let mut tf = TfBuffer::default();
        let t0 = Instant::now();
        tf.insert(&edge("odom", "base_link", 1.0, 0.0, 0.0), t0);
        assert!(tf.lookup("map", "base_link").is_none());
        // map -> odom: a quarter turn at (2, 0).
        let t1 = t0 + std::time::Duration::from_millis(5);
        tf.insert(
            &edge("/map", "odom", 2.0, 0.0, std::f64::consts::FRAC_PI_2),
            t1,
        );
        let (p, arrived) = tf.lookup("map", "/base_link").expect("chain");
        assert!(
            (p.x_m - 2.0).abs() < 1e-9 && (p.y_m - 1.0).abs() < 1e-9,
            "{p:?}"
        );
        assert!((p.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert_eq!(arrived, t0, "the oldest changing edge");
        // A static link does not age the chain.
        tf.insert_static(&edge("base_link", "laser_mount", 0.1, 0.0, 0.0));
        let (_, arrived) = tf
            .lookup("odom", "laser_mount")
            .expect("through a static edge");
        assert_eq!(arrived, t0);
        assert_eq!(
            tf.lookup("odom", "base_link").map(|x| x.0),
            Some(Pose2::new(1.0, 0.0, 0.0))
        );
        // Bad transforms are refused and counted, not stored.
        tf.insert(&edge("odom", "base_link", f64::NAN, 0.0, 0.0), t0);
        tf.insert(&edge("", "base_link", 0.0, 0.0, 0.0), t0);
        tf.insert(&edge("a", "a", 0.0, 0.0, 0.0), t0);
        assert_eq!(tf.rejected, 3);
        assert_eq!(
            tf.lookup("odom", "base_link").map(|x| x.0),
            Some(Pose2::new(1.0, 0.0, 0.0))
        );
        // Down the tree: the map frame seen from odom.
        let (m, _) = tf.lookup("odom", "map").expect("map in odom");
        let round = m.then(tf.lookup("map", "odom").expect("odom in map").0);
        assert!(round.x_m.abs() < 1e-9 && round.y_m.abs() < 1e-9 && round.yaw_rad.abs() < 1e-9);
        // Siblings meet at their common parent.
        tf.insert(&edge("odom", "laser", 0.0, 1.0, 0.0), t0);
        let (l, _) = tf.lookup("base_link", "laser").expect("sibling");
        assert!(
            (l.x_m + 1.0).abs() < 1e-9 && (l.y_m - 1.0).abs() < 1e-9,
            "{l:?}"
        );
        // A loop ends.
        tf.insert(&edge("b", "c", 0.0, 0.0, 0.0), t0);
        tf.insert(&edge("c", "b", 0.0, 0.0, 0.0), t0);
        assert!(tf.lookup("map", "b").is_none());
    }
}
