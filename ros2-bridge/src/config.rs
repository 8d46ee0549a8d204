//! `aim agent`'s `[backend]` table for `kind = "ros2"`.

use aim_agent::AgentConfig;
use aim_mapping::{GridGeometry, Pose2, WorldPoint};
use aim_ros2::node::NodeSettings;
use aim_ros2::rmw::{self, AttachmentFormat, Qos};
use aim_ros2::Distro;
use serde::{Deserialize, Serialize};

/// Where the robot's pose comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// `tf2_msgs/TFMessage` on `tf_topic`: the chain `pose_frame` -> ... ->
    /// `base_frame` (e.g. `map` -> `odom` -> `base_link`).
    Tf,
    /// `nav_msgs/Odometry` on `odom_topic` (its `header.frame_id` must be
    /// `pose_frame`).
    Odometry,
}

/// Where the robot's local map comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapSource {
    /// The agent fuses the scans itself.
    Scans,
    /// The robot's own SLAM map (`nav_msgs/OccupancyGrid` on `map_topic`,
    /// e.g. slam_toolbox's `/map`), resampled into the fleet frame; its
    /// frame is `pose_frame` or reached from it over `/tf`.
    Slam,
}

/// How the agent moves the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Output {
    /// `geometry_msgs/Twist` on `cmd_vel_topic` from the agent's own FMM
    /// path follower, within the speed limits.
    CmdVel,
    /// `geometry_msgs/PoseStamped` on `goal_topic` for the robot's Nav2 (what
    /// RViz's "Nav2 Goal" tool sends), watched with `progress_timeout_s`.
    GoalPose,
}

/// `[backend.map]`: the fleet map's extent in the fleet frame. Every agent
/// of a fleet and the planner must agree on it (the planner refuses map
/// updates of another geometry).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapExtent {
    /// The fleet-frame corner of cell (0, 0).
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    pub width_m: f64,
    pub height_m: f64,
    pub resolution_m: f64,
}

impl Default for MapExtent {
    fn default() -> Self {
        Self {
            origin_x_m: -25.0,
            origin_y_m: -25.0,
            width_m: 50.0,
            height_m: 50.0,
            resolution_m: 0.1,
        }
    }
}

impl MapExtent {
    pub fn geometry(&self) -> Result<GridGeometry, String> {
        let finite = [
            self.origin_x_m,
            self.origin_y_m,
            self.width_m,
            self.height_m,
            self.resolution_m,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite || self.resolution_m < 0.01 || self.width_m <= 0.0 || self.height_m <= 0.0 {
            return Err(format!(
                "[backend.map] {self:?}: finite values, resolution_m >= 0.01, positive width_m and height_m"
            ));
        }
        // Whole cells covering the extent (an extent that is a whole number
        // of cells, up to rounding, gets exactly that many).
        let cells = |m: f64| (m / self.resolution_m - 1e-6).ceil();
        let (w, h) = (cells(self.width_m), cells(self.height_m));
        if w * h > 16_000_000.0 {
            return Err(format!(
                "[backend.map] {w} x {h} cells is more than the 16 M a map update may carry; use a coarser resolution_m or a smaller extent"
            ));
        }
        Ok(GridGeometry::new(
            w as u32,
            h as u32,
            self.resolution_m,
            WorldPoint::new(self.origin_x_m, self.origin_y_m),
        ))
    }
}

/// `[backend.laser]`: the scanner's mount on the robot (in `base_frame`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LaserMount {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

/// The `[backend]` table of a ROS 2 robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2BackendConfig {
    /// `ROS_DOMAIN_ID` of the robot.
    pub domain_id: u32,
    /// `jazzy` or `humble`: key form (type hashes) and message layouts.
    pub distro: String,
    /// Attachment layout written: `binary` (current rmw_zenoh releases) or
    /// `keyed` (Jazzy's rmw_zenoh up to 0.2.3, Humble's up to 0.1.1). Both
    /// are read.
    pub attachment: String,
    /// The robot's ROS namespace; relative topics resolve inside it. Empty
    /// = `/<robot id>` (the robot id must then be a ROS name); `/` = none.
    pub namespace: String,
    /// This agent's node name in the ROS graph.
    pub node_name: String,
    pub scan_topic: String,
    /// `sensor_data` (best effort, what lidar drivers publish) or `default`
    /// (reliable), as announced in the graph.
    pub scan_qos: String,
    pub pose_source: PoseSource,
    pub tf_topic: String,
    /// Static transforms (latched), e.g. base_footprint -> base_link.
    pub tf_static_topic: String,
    pub odom_topic: String,
    /// The frame the robot's pose is taken in (`map` with SLAM or AMCL,
    /// `odom` with odometry only); `fleet_from_robot` places it in the fleet.
    pub pose_frame: String,
    pub base_frame: String,
    pub map_source: MapSource,
    pub map_topic: String,
    pub output: Output,
    pub cmd_vel_topic: String,
    pub goal_topic: String,
    /// Speed limits of `cmd_vel`.
    pub max_linear_mps: f64,
    pub max_angular_radps: f64,
    /// `goal_pose`: a goal that brings the robot no closer by 0.1 m in this
    /// long is reported stuck (and sent again).
    pub progress_timeout_s: f64,
    /// The first scan and pose must arrive within this long.
    pub startup_timeout_s: f64,
    /// A scan or pose older than this stops the robot and, if it stays
    /// stale as long again, the agent.
    pub sensor_timeout_s: f64,
    /// Ranges beyond this count as no return (long-range noise stays out of
    /// the map), metres.
    pub max_range_m: f64,
    /// Agent ticks per second.
    pub rate_hz: f64,
    pub map: MapExtent,
    pub laser: LaserMount,
    pub agent: AgentConfig,
}

impl Default for Ros2BackendConfig {
    fn default() -> Self {
        Self {
            domain_id: 0,
            distro: "jazzy".into(),
            attachment: "binary".into(),
            namespace: String::new(),
            node_name: "aim_agent".into(),
            scan_topic: "scan".into(),
            scan_qos: "sensor_data".into(),
            pose_source: PoseSource::Tf,
            tf_topic: "tf".into(),
            tf_static_topic: "tf_static".into(),
            odom_topic: "odom".into(),
            pose_frame: "odom".into(),
            base_frame: "base_link".into(),
            map_source: MapSource::Scans,
            map_topic: "map".into(),
            output: Output::CmdVel,
            cmd_vel_topic: "cmd_vel".into(),
            goal_topic: "goal_pose".into(),
            max_linear_mps: 0.3,
            max_angular_radps: 1.0,
            progress_timeout_s: 15.0,
            startup_timeout_s: 15.0,
            sensor_timeout_s: 1.0,
            max_range_m: 8.0,
            rate_hz: 10.0,
            map: MapExtent::default(),
            laser: LaserMount::default(),
            agent: AgentConfig::default(),
        }
    }
}

/// The checked settings of one robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    pub node: NodeSettings,
    pub scan_qos: Qos,
    pub geometry: GridGeometry,
    pub laser: Pose2,
}

impl Ros2BackendConfig {
    /// Checks every setting for robot `robot`; each error names the key.
    pub fn resolve(&self, robot: &str) -> Result<Resolved, String> {
        let distro =
            Distro::from_name(&self.distro).map_err(|e| format!("[backend] distro: {e}"))?;
        let attachment = AttachmentFormat::from_name(&self.attachment)
            .map_err(|e| format!("[backend] attachment: {e}"))?;
        let namespace = if self.namespace.is_empty() {
            rmw::check_name(robot).map_err(|_| {
                format!(
                    "robot id {robot:?} is not a valid ROS name ([A-Za-z0-9_], not starting with a digit, no \"__\"), so it cannot be the default namespace /{robot}: set [backend] namespace (\"/\" for none)"
                )
            })?;
            format!("/{robot}")
        } else {
            if self.namespace != "/" {
                rmw::check_name(&self.namespace)
                    .map_err(|e| format!("[backend] namespace: {e}"))?;
            }
            self.namespace.clone()
        };
        rmw::check_name(&self.node_name)
            .ok()
            .filter(|()| !self.node_name.contains('/'))
            .ok_or_else(|| {
                format!(
                    "[backend] node_name = {:?} is not a ROS node name",
                    self.node_name
                )
            })?;
        for (key, topic) in [
            ("scan_topic", &self.scan_topic),
            ("tf_topic", &self.tf_topic),
            ("tf_static_topic", &self.tf_static_topic),
            ("odom_topic", &self.odom_topic),
            ("map_topic", &self.map_topic),
            ("cmd_vel_topic", &self.cmd_vel_topic),
            ("goal_topic", &self.goal_topic),
        ] {
            rmw::qualified(&namespace, topic).map_err(|e| format!("[backend] {key}: {e}"))?;
        }
        for (key, frame) in [
            ("pose_frame", &self.pose_frame),
            ("base_frame", &self.base_frame),
        ] {
            if frame.trim_start_matches('/').is_empty() {
                return Err(format!("[backend] {key} is empty"));
            }
        }
        let scan_qos = match self.scan_qos.as_str() {
            "sensor_data" => Qos::SENSOR_DATA,
            "default" => Qos::DEFAULT,
            q => {
                return Err(format!(
                    "[backend] scan_qos = {q:?}: \"sensor_data\" or \"default\""
                ))
            }
        };
        for (key, v, min) in [
            ("max_linear_mps", self.max_linear_mps, 0.0),
            ("max_angular_radps", self.max_angular_radps, 0.0),
            ("progress_timeout_s", self.progress_timeout_s, 0.0),
            ("startup_timeout_s", self.startup_timeout_s, 0.0),
            ("sensor_timeout_s", self.sensor_timeout_s, 0.0),
            ("max_range_m", self.max_range_m, 0.0),
            ("rate_hz", self.rate_hz, 0.1),
        ] {
            if !v.is_finite() || v <= min {
                return Err(format!("[backend] {key} = {v}: must be above {min}"));
            }
        }
        let l = self.laser;
        let laser = Pose2::new(l.x_m, l.y_m, l.yaw_rad);
        if !laser.is_finite() {
            return Err(format!("[backend.laser] {l:?}: every value must be finite"));
        }
        Ok(Resolved {
            node: NodeSettings {
                domain_id: self.domain_id,
                distro,
                attachment,
                namespace,
                name: self.node_name.clone(),
            },
            scan_qos,
            geometry: self.map.geometry()?,
            laser,
        })
    }
}

/// A frame id without tf2's optional leading slash.
pub(crate) fn frame(id: &str) -> &str {
    id.trim_start_matches('/')
}
