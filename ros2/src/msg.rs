//! The ROS 2 messages an exploring robot and RViz speak, field for field in
//! the order of their `.msg` definitions (builtin_interfaces, std_msgs,
//! geometry_msgs, sensor_msgs, nav_msgs, tf2_msgs, visualization_msgs).
//! `visualization_msgs/Marker` gained texture and mesh-file fields after
//! Humble, so it is encoded per [`Distro`].

use crate::cdr::{CdrError, CdrReader, CdrWriter, Message};

/// The ROS 2 distribution whose message layouts (and rmw_zenoh key forms)
/// to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Distro {
    Humble,
    #[default]
    Jazzy,
}

impl Distro {
    /// `jazzy` or `humble`, as configs name it.
    pub fn from_name(name: &str) -> Result<Self, String> {
        match name {
            "jazzy" => Ok(Self::Jazzy),
            "humble" => Ok(Self::Humble),
            d => Err(format!("{d:?} is not \"jazzy\" or \"humble\"")),
        }
    }
}

/// `builtin_interfaces/Time` (and `Duration`, the same layout).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
    pub fn as_ns(&self) -> u64 {
        u64::try_from(self.sec).unwrap_or(0) * 1_000_000_000 + u64::from(self.nanosec)
    }
    fn write(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.i32("time.sec")?,
            nanosec: r.u32("time.nanosec")?,
        })
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::read(r)?,
            frame_id: r.string("header.frame_id")?,
        })
    }
}

/// `geometry_msgs/Vector3` (and `Point`, the same layout).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vector3 {
    fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            x: r.f64("x")?,
            y: r.f64("y")?,
            z: r.f64("z")?,
        })
    }
}

/// `geometry_msgs/Point`.
pub type Point = Vector3;

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::from_yaw(0.0)
    }
}

impl Quaternion {
    /// A rotation about +z by `yaw_rad` (counter-clockwise, REP 103).
    pub fn from_yaw(yaw_rad: f64) -> Self {
        let h = 0.5 * yaw_rad;
        Self {
            x: 0.0,
            y: 0.0,
            z: h.sin(),
            w: h.cos(),
        }
    }
    /// The rotation about +z of this quaternion (its yaw; roll and pitch
    /// are ignored), radians in (-pi, pi].
    pub fn yaw(&self) -> f64 {
        let siny = 2.0 * (self.w * self.z + self.x * self.y);
        let cosy = 1.0 - 2.0 * (self.y * self.y + self.z * self.z);
        siny.atan2(cosy)
    }
    fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
        w.f64(self.w);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            x: r.f64("quaternion.x")?,
            y: r.f64("quaternion.y")?,
            z: r.f64("quaternion.z")?,
            w: r.f64("quaternion.w")?,
        })
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

impl Pose {
    fn write(&self, w: &mut CdrWriter) {
        self.position.write(w);
        self.orientation.write(w);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            position: Point::read(r)?,
            orientation: Quaternion::read(r)?,
        })
    }
}

/// `geometry_msgs/PoseStamped`: what RViz's "Nav2 Goal" tool sends on
/// `/goal_pose`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

impl Message for PoseStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/PoseStamped";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            pose: Pose::read(r)?,
        })
    }
}

/// `geometry_msgs/Twist`: velocity commands on `/cmd_vel`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

impl Twist {
    fn write_fields(&self, w: &mut CdrWriter) {
        self.linear.write(w);
        self.angular.write(w);
    }
    fn read_fields(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            linear: Vector3::read(r)?,
            angular: Vector3::read(r)?,
        })
    }
}

impl Message for Twist {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Twist";
    fn write(&self, w: &mut CdrWriter) {
        self.write_fields(w);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Self::read_fields(r)
    }
}

/// `geometry_msgs/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    /// `header.frame_id` is the parent frame.
    pub header: Header,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

impl TransformStamped {
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.translation.write(w);
        self.rotation.write(w);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.string("child_frame_id")?,
            translation: Vector3::read(r)?,
            rotation: Quaternion::read(r)?,
        })
    }
}

/// `tf2_msgs/TFMessage`: what `/tf` and `/tf_static` carry.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl Message for TfMessage {
    const TYPE_NAME: &'static str = "tf2_msgs/msg/TFMessage";
    fn write(&self, w: &mut CdrWriter) {
        w.seq(&self.transforms, |w, t| t.write(w));
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        // A transform takes at least 8 (stamp) + 4 + 4 (two strings) + 56.
        Ok(Self {
            transforms: r.seq("transforms", 72, TransformStamped::read)?,
        })
    }
}

/// `nav_msgs/Odometry`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Odometry {
    /// `header.frame_id`: the frame of the pose (e.g. `odom`).
    pub header: Header,
    /// The frame of the twist (e.g. `base_link`).
    pub child_frame_id: String,
    pub pose: Pose,
    pub pose_covariance: Vec<f64>,
    pub twist: Twist,
    pub twist_covariance: Vec<f64>,
}

impl Message for Odometry {
    const TYPE_NAME: &'static str = "nav_msgs/msg/Odometry";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.pose.write(w);
        w.array_f64(&covariance(&self.pose_covariance));
        self.twist.write_fields(w);
        w.array_f64(&covariance(&self.twist_covariance));
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.string("child_frame_id")?,
            pose: Pose::read(r)?,
            pose_covariance: r.array_f64::<36>("pose.covariance")?.to_vec(),
            twist: Twist::read_fields(r)?,
            twist_covariance: r.array_f64::<36>("twist.covariance")?.to_vec(),
        })
    }
}

/// A 6 x 6 covariance, zero-filled or cut to 36 values.
fn covariance(v: &[f64]) -> [f64; 36] {
    let mut out = [0.0; 36];
    for (o, x) in out.iter_mut().zip(v) {
        *o = *x;
    }
    out
}

/// `sensor_msgs/LaserScan`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LaserScan {
    pub header: Header,
    pub angle_min: f32,
    pub angle_max: f32,
    pub angle_increment: f32,
    pub time_increment: f32,
    pub scan_time: f32,
    pub range_min: f32,
    pub range_max: f32,
    pub ranges: Vec<f32>,
    pub intensities: Vec<f32>,
}

impl Message for LaserScan {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/LaserScan";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        for v in [
            self.angle_min,
            self.angle_max,
            self.angle_increment,
            self.time_increment,
            self.scan_time,
            self.range_min,
            self.range_max,
        ] {
            w.f32(v);
        }
        w.seq_f32(&self.ranges);
        w.seq_f32(&self.intensities);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            angle_min: r.f32("angle_min")?,
            angle_max: r.f32("angle_max")?,
            angle_increment: r.f32("angle_increment")?,
            time_increment: r.f32("time_increment")?,
            scan_time: r.f32("scan_time")?,
            range_min: r.f32("range_min")?,
            range_max: r.f32("range_max")?,
            ranges: r.seq_f32("ranges")?,
            intensities: r.seq_f32("intensities")?,
        })
    }
}

/// `nav_msgs/MapMetaData`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MapMetaData {
    pub map_load_time: Time,
    /// Metres per cell.
    pub resolution: f32,
    pub width: u32,
    pub height: u32,
    /// The pose of cell (0, 0)'s corner in `header.frame_id`.
    pub origin: Pose,
}

/// `nav_msgs/OccupancyGrid`: row-major from the origin, -1 unknown, 0 free,
/// 100 occupied.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OccupancyGrid {
    pub header: Header,
    pub info: MapMetaData,
    pub data: Vec<i8>,
}

impl Message for OccupancyGrid {
    const TYPE_NAME: &'static str = "nav_msgs/msg/OccupancyGrid";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.info.map_load_time.write(w);
        w.f32(self.info.resolution);
        w.u32(self.info.width);
        w.u32(self.info.height);
        self.info.origin.write(w);
        w.bytes_i8(&self.data);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            info: MapMetaData {
                map_load_time: Time::read(r)?,
                resolution: r.f32("info.resolution")?,
                width: r.u32("info.width")?,
                height: r.u32("info.height")?,
                origin: Pose::read(r)?,
            },
            data: r.bytes_i8("data")?,
        })
    }
}

/// `std_msgs/ColorRGBA`, components in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ColorRgba {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

impl ColorRgba {
    fn write(&self, w: &mut CdrWriter) {
        for v in [self.r, self.g, self.b, self.a] {
            w.f32(v);
        }
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            r: r.f32("color.r")?,
            g: r.f32("color.g")?,
            b: r.f32("color.b")?,
            a: r.f32("color.a")?,
        })
    }
}

/// `visualization_msgs/Marker`, the fields a map overlay uses (the texture
/// and mesh fields of later distributions are written empty).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    /// `Marker::SPHERE`, `LINE_STRIP`, `POINTS`, ...
    pub kind: i32,
    /// `Marker::ADD`, `DELETE`, `DELETEALL`.
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRgba,
    /// 0: forever.
    pub lifetime: Time,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRgba>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    pub const ARROW: i32 = 0;
    pub const CUBE: i32 = 1;
    pub const SPHERE: i32 = 2;
    pub const CYLINDER: i32 = 3;
    pub const LINE_STRIP: i32 = 4;
    pub const LINE_LIST: i32 = 5;
    pub const CUBE_LIST: i32 = 6;
    pub const SPHERE_LIST: i32 = 7;
    pub const POINTS: i32 = 8;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const ADD: i32 = 0;
    pub const DELETE: i32 = 2;
    pub const DELETEALL: i32 = 3;

    fn write(&self, w: &mut CdrWriter, distro: Distro) {
        self.header.write(w);
        w.string(&self.ns);
        w.i32(self.id);
        w.i32(self.kind);
        w.i32(self.action);
        self.pose.write(w);
        self.scale.write(w);
        self.color.write(w);
        self.lifetime.write(w);
        w.bool(self.frame_locked);
        w.seq(&self.points, |w, p| p.write(w));
        w.seq(&self.colors, |w, c| c.write(w));
        if distro != Distro::Humble {
            // string texture_resource, sensor_msgs/CompressedImage texture
            // (header, format, data), UVCoordinate[] uv_coordinates.
            w.string("");
            Header::default().write(w);
            w.string("");
            w.bytes_u8(&[]);
            w.len(0);
        }
        w.string(&self.text);
        w.string(&self.mesh_resource);
        if distro != Distro::Humble {
            // MeshFile mesh_file: filename, data.
            w.string("");
            w.bytes_u8(&[]);
        }
        w.bool(self.mesh_use_embedded_materials);
    }

    fn read(r: &mut CdrReader<'_>, distro: Distro) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let ns = r.string("ns")?;
        let id = r.i32("id")?;
        let kind = r.i32("type")?;
        let action = r.i32("action")?;
        let pose = Pose::read(r)?;
        let scale = Vector3::read(r)?;
        let color = ColorRgba::read(r)?;
        let lifetime = Time::read(r)?;
        let frame_locked = r.bool("frame_locked")?;
        let points = r.seq("points", 24, Point::read)?;
        let colors = r.seq("colors", 16, ColorRgba::read)?;
        if distro != Distro::Humble {
            r.string("texture_resource")?;
            Header::read(r)?;
            r.string("texture.format")?;
            r.bytes_u8("texture.data")?;
            r.seq("uv_coordinates", 8, |r| {
                r.f32("uv.u")?;
                r.f32("uv.v")
            })?;
        }
        let text = r.string("text")?;
        let mesh_resource = r.string("mesh_resource")?;
        if distro != Distro::Humble {
            r.string("mesh_file.filename")?;
            r.bytes_u8("mesh_file.data")?;
        }
        Ok(Self {
            header,
            ns,
            id,
            kind,
            action,
            pose,
            scale,
            color,
            lifetime,
            frame_locked,
            points,
            colors,
            text,
            mesh_resource,
            mesh_use_embedded_materials: r.bool("mesh_use_embedded_materials")?,
        })
    }
}

/// `visualization_msgs/MarkerArray`. Its layout depends on the distribution
/// (see [`Marker`]), so it has its own encode and decode.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

impl MarkerArray {
    pub const TYPE_NAME: &'static str = "visualization_msgs/msg/MarkerArray";

    pub fn encode(&self, distro: Distro) -> Vec<u8> {
        let mut w = CdrWriter::new();
        w.seq(&self.markers, |w, m| m.write(w, distro));
        w.finish()
    }

    pub fn decode(payload: &[u8], distro: Distro) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(payload)?;
        Ok(Self {
            markers: r.seq("markers", 120, |r| Marker::read(r, distro))?,
        })
    }
}
