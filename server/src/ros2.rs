//! The joint map, goals and frontiers for ROS tools (`[planner.ros2]`): a
//! ROS 2 node over the planner's own Zenoh session, in rmw_zenoh's wire
//! format, so RViz2 (or any rmw_zenoh subscriber) shows the fleet live. It
//! publishes `nav_msgs/OccupancyGrid` on `map_topic` and
//! `visualization_msgs/MarkerArray` on `markers_topic` (goals as spheres,
//! frontier cluster centres as points, robots as cylinders), with the
//! per-sample attachment, and declares the graph tokens that make the node
//! and its topics show up in `ros2 node list` / `ros2 topic list`.
//!
//! The map is latched in ROS terms (transient local, depth 1): a late
//! subscriber gets the last one from the node's history queryable at once
//! (`aim_ros2::node`), and a fresh one at least every `period_ms`.

use std::time::{Duration, Instant};

use aim_mapping::{OccupancyGrid, Pose2, WorldPoint};
use aim_ros2::convert::grid_to_ros;
use aim_ros2::msg::{
    ColorRgba, Header, Marker, MarkerArray, OccupancyGrid as RosGrid, Point, Pose, Quaternion,
    Time, Vector3,
};
use aim_ros2::node::{NodeError, NodeSettings, RosNode, RosPublisher};
use aim_ros2::rmw::{AttachmentFormat, Qos};
use aim_ros2::{encode, Distro};
use aim_transport::Transport;
use serde::{Deserialize, Serialize};

use crate::ServiceError;

/// `[planner.ros2]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Output {
    pub enabled: bool,
    /// `ROS_DOMAIN_ID` of the ROS side.
    pub domain_id: u32,
    /// `jazzy` or `humble`: the key form (type hashes) and message layouts.
    pub distro: String,
    /// `binary` (current rmw_zenoh releases) or `keyed` (Jazzy <= 0.2.3,
    /// Humble <= 0.1.1).
    pub attachment: String,
    pub node_name: String,
    pub namespace: String,
    pub map_topic: String,
    pub markers_topic: String,
    /// The frame the fleet's map is in, as RViz names it.
    pub frame_id: String,
    /// The map and markers go out at least this often (and after every
    /// decision, at most every `min_period_ms`).
    pub period_ms: u64,
    pub min_period_ms: u64,
}

impl Default for Ros2Output {
    fn default() -> Self {
        Self {
            enabled: false,
            domain_id: 0,
            distro: "jazzy".into(),
            attachment: "binary".into(),
            node_name: "aim_planner".into(),
            namespace: "/".into(),
            map_topic: "/aim/map".into(),
            markers_topic: "/aim/markers".into(),
            frame_id: "map".into(),
            period_ms: 2000,
            min_period_ms: 500,
        }
    }
}

impl Ros2Output {
    fn distro(&self) -> Result<Distro, ServiceError> {
        Distro::from_name(&self.distro).map_err(|e| ServiceError::Ros2(format!("distro {e}")))
    }

    fn attachment_format(&self) -> Result<AttachmentFormat, ServiceError> {
        AttachmentFormat::from_name(&self.attachment)
            .map_err(|e| ServiceError::Ros2(format!("attachment {e}")))
    }
}

/// What the markers show.
pub(crate) struct Overlay<'a> {
    pub(crate) goals: &'a [(String, WorldPoint)],
    pub(crate) frontiers: &'a [WorldPoint],
    pub(crate) robots: &'a [(String, Pose2)],
}

pub(crate) struct Ros2Publisher {
    cfg: Ros2Output,
    distro: Distro,
    _node: RosNode,
    map: RosPublisher,
    markers: RosPublisher,
    last: Option<Instant>,
}

impl Ros2Publisher {
    pub(crate) fn new(transport: &dyn Transport, cfg: &Ros2Output) -> Result<Self, ServiceError> {
        let distro = cfg.distro()?;
        let err = |e: NodeError| ServiceError::Ros2(e.to_string());
        let mut node = RosNode::new(
            transport,
            NodeSettings {
                domain_id: cfg.domain_id,
                distro,
                attachment: cfg.attachment_format()?,
                namespace: cfg.namespace.clone(),
                name: cfg.node_name.clone(),
            },
        )
        .map_err(err)?;
        let map = node
            .publisher(
                transport,
                &cfg.map_topic,
                <RosGrid as aim_ros2::Message>::TYPE_NAME,
                Qos::LATCHED,
            )
            .map_err(err)?;
        let markers = node
            .publisher(
                transport,
                &cfg.markers_topic,
                MarkerArray::TYPE_NAME,
                Qos::DEFAULT,
            )
            .map_err(err)?;
        tracing::info!(
            domain = cfg.domain_id,
            distro = cfg.distro,
            map = cfg.map_topic,
            markers = cfg.markers_topic,
            "ROS 2 output up (rmw_zenoh)"
        );
        Ok(Self {
            cfg: cfg.clone(),
            distro,
            _node: node,
            map,
            markers,
            last: None,
        })
    }

    /// Whether a publication is due: `min_period_ms` has passed since the
    /// last one and something changed, or `period_ms` has (a refresh for
    /// late subscribers).
    pub(crate) fn due(&self, changed: bool) -> bool {
        self.last.is_none_or(|t| {
            let since = Instant::now().saturating_duration_since(t);
            since >= Duration::from_millis(self.cfg.period_ms)
                || (changed && since >= Duration::from_millis(self.cfg.min_period_ms))
        })
    }

    /// Publishes the map and the markers now (the caller checked [`Self::due`]).
    pub(crate) fn publish(
        &mut self,
        joint: &OccupancyGrid,
        overlay: &Overlay<'_>,
    ) -> Result<(), ServiceError> {
        let now = Instant::now();
        self.last = Some(now);
        let header = Header {
            stamp: Time::from_ns(aim_proto::now_ns()),
            frame_id: self.cfg.frame_id.clone(),
        };
        let err = |e: NodeError| ServiceError::Ros2(e.to_string());
        self.map
            .put(&encode(&grid_to_ros(joint, header.clone())))
            .map_err(err)?;
        let markers = markers(overlay, &header);
        self.markers.put(&markers.encode(self.distro)).map_err(err)
    }
}

fn colour(k: usize) -> ColorRgba {
    let [r, g, b] = aim_mapping::render::robot_colour(k);
    ColorRgba {
        r: f32::from(r) / 255.0,
        g: f32::from(g) / 255.0,
        b: f32::from(b) / 255.0,
        a: 1.0,
    }
}

fn at(p: WorldPoint, z: f64) -> Pose {
    Pose {
        position: Point {
            x: p.x_m,
            y: p.y_m,
            z,
        },
        orientation: Quaternion::default(),
    }
}

/// Goals (a sphere per robot, in its colour, with its name), frontier
/// cluster centres (one POINTS marker) and robots (a cylinder each); a
/// DELETEALL first, so markers of robots that left disappear.
fn markers(o: &Overlay<'_>, header: &Header) -> MarkerArray {
    let mut out = vec![Marker {
        header: header.clone(),
        action: Marker::DELETEALL,
        ..Marker::default()
    }];
    let base = |ns: &str, id: i32, kind: i32| Marker {
        header: header.clone(),
        ns: ns.into(),
        id,
        kind,
        action: Marker::ADD,
        ..Marker::default()
    };
    for (k, (robot, p)) in o.goals.iter().enumerate() {
        out.push(Marker {
            pose: at(*p, 0.1),
            scale: Vector3 {
                x: 0.3,
                y: 0.3,
                z: 0.3,
            },
            color: colour(k),
            text: robot.clone(),
            ..base("goals", k as i32, Marker::SPHERE)
        });
    }
    for (k, (robot, pose)) in o.robots.iter().enumerate() {
        out.push(Marker {
            pose: Pose {
                orientation: Quaternion::from_yaw(pose.yaw_rad),
                ..at(pose.position(), 0.1)
            },
            scale: Vector3 {
                x: 0.36,
                y: 0.36,
                z: 0.2,
            },
            color: colour(k),
            text: robot.clone(),
            ..base("robots", k as i32, Marker::CYLINDER)
        });
    }
    if !o.frontiers.is_empty() {
        out.push(Marker {
            pose: Pose::default(),
            scale: Vector3 {
                x: 0.15,
                y: 0.15,
                z: 0.0,
            },
            color: ColorRgba {
                r: 1.0,
                g: 0.6,
                b: 0.0,
                a: 1.0,
            },
            points: o.frontiers.iter().map(|p| at(*p, 0.05).position).collect(),
            ..base("frontiers", 0, Marker::POINTS)
        });
    }
    MarkerArray { markers: out }
}
