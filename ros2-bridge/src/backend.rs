//! A ROS 2 robot as an agent's [`RobotBackend`], over the agent's own Zenoh
//! session in rmw_zenoh's wire format: no ROS install, no ROS code on the
//! robot.
//!
//! In: `sensor_msgs/LaserScan` and the pose (`/tf` chain or
//! `nav_msgs/Odometry`), each decoded on the transport's thread into the
//! latest-value slot; a scan is stored with the pose at its arrival, so the
//! map is built where the scan was taken. Out: `geometry_msgs/Twist` from
//! the agent's path follower (its discrete actions held for one tick, within
//! the speed limits), or a `geometry_msgs/PoseStamped` goal for Nav2 with a
//! progress watch. A stale scan or pose stops the robot at once (a zero
//! velocity, or a Nav2 goal where it stands) and ends the agent if it stays
//! stale; dropping the backend stops the robot the same way.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use aim_agent::{Drive, NavState, Reading, RobotBackend};
use aim_mapping::navigate::{Action, Steer};
use aim_mapping::raycast::RangeScan;
use aim_mapping::{CellRegion, GridGeometry, OccupancyGrid, Pose2, WorldPoint};
use aim_ros2::msg::{
    Header, LaserScan, OccupancyGrid as RosGrid, Odometry, Point, Pose, PoseStamped, Quaternion,
    TfMessage, Time, Twist, Vector3,
};
use aim_ros2::node::{RosNode, RosPublisher, RosSubscription};
use aim_ros2::rmw::Qos;
use aim_ros2::{decode, encode, Message};
use aim_transport::Transport;

use crate::config::{frame, MapSource, Output, PoseSource, Resolved, Ros2BackendConfig};
use crate::tf::TfBuffer;
use aim_ros2::convert::range_scan;

/// A goal that comes this much closer counts as progress, metres.
const PROGRESS_M: f64 = 0.1;

/// `cmd_vel`: the share of the heading error a turn command makes up in one
/// agent tick. Well below 1 so that, with the one tick by which the agent's
/// pose lags its commands, the heading settles instead of oscillating: the
/// error shrinks by about 0.6 a tick, and still settles when a tick runs
/// twice as long as it should (the twist is then held twice as long).
const TURN_SHARE_PER_TICK: f64 = 0.35;

/// What the subscriptions have heard: the latest of each input.
#[derive(Default)]
struct Inputs {
    /// The latest scan, when it arrived, and the pose then (if known).
    scan: Option<(RangeScan, Instant, Option<Pose2>)>,
    tf: TfBuffer,
    odom: Option<(Pose2, Instant)>,
    /// The robot's newest SLAM map and how many have arrived.
    slam: Option<Arc<RosGrid>>,
    slam_maps: u64,
    /// Samples that did not decode or did not make sense, with the last
    /// reason.
    rejected: u64,
    last_rejection: String,
}

impl Inputs {
    fn reject(&mut self, why: String) {
        self.rejected += 1;
        if self.rejected.is_power_of_two() {
            tracing::warn!(rejected = self.rejected, "ROS 2 input refused: {why}");
        }
        self.last_rejection = why;
    }

    fn pose(&self, cfg: &Ros2BackendConfig) -> Option<(Pose2, Instant)> {
        match cfg.pose_source {
            PoseSource::Tf => self.tf.lookup(&cfg.pose_frame, &cfg.base_frame),
            PoseSource::Odometry => self.odom,
        }
    }
}

fn lock(inputs: &Mutex<Inputs>) -> MutexGuard<'_, Inputs> {
    // A panic on the transport's thread while holding the lock leaves
    // plain data behind; keep using it.
    inputs
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// `goal_pose`: the goal handed to Nav2 and the progress made on it.
struct GoalWatch {
    publisher: RosPublisher,
    /// The goal sent, the best distance to it and when that improved.
    active: Option<(WorldPoint, f64, Instant)>,
    resent: u64,
}

impl GoalWatch {
    fn send(&mut self, frame_id: &str, at: WorldPoint, yaw: f64) -> Result<(), String> {
        let msg = PoseStamped {
            header: Header {
                stamp: Time::from_ns(aim_ros2::node::now_ns().max(0) as u64),
                frame_id: frame_id.to_owned(),
            },
            pose: Pose {
                position: Point {
                    x: at.x_m,
                    y: at.y_m,
                    z: 0.0,
                },
                orientation: Quaternion::from_yaw(yaw),
            },
        };
        self.publisher
            .put(&encode(&msg))
            .map_err(|e| format!("goal_pose: {e}"))
    }
}

enum Motion {
    /// While connecting: nothing is declared yet.
    Pending,
    CmdVel(RosPublisher),
    Goal(GoalWatch),
}

pub struct Ros2Backend {
    cfg: Ros2BackendConfig,
    resolved: Resolved,
    inputs: Arc<Mutex<Inputs>>,
    motion: Motion,
    _subs: Vec<RosSubscription>,
    _node: RosNode,
    /// The last reading returned (what `navigate` measures progress from).
    last: Option<Pose2>,
    /// SLAM maps written into the local map so far, and the last one
    /// refused for want of a transform.
    slam_applied: u64,
    slam_refused: u64,
    /// Twists published, how many were stops, and the stops for stale data.
    twists_sent: u64,
    stops_sent: u64,
    stale_stops: u64,
}

impl Ros2Backend {
    /// Joins the ROS graph as node `node_name` in the robot's namespace,
    /// subscribes to the scan and the pose, declares the output, and waits
    /// (up to `startup_timeout_s`) until a scan and a pose have arrived.
    pub fn connect(
        transport: &dyn Transport,
        robot: &str,
        cfg: &Ros2BackendConfig,
    ) -> Result<Self, String> {
        let resolved = cfg.resolve(robot)?;
        let err = |e: aim_ros2::node::NodeError| format!("ROS 2 node: {e}");
        let mut node = RosNode::new(transport, resolved.node.clone()).map_err(err)?;
        let distro = resolved.node.distro;
        let inputs = Arc::new(Mutex::new(Inputs::default()));
        let mut subs = Vec::new();
        {
            let (inputs, own, max_range) = (Arc::clone(&inputs), cfg.clone(), cfg.max_range_m);
            subs.push(
                node.subscribe(
                    transport,
                    &cfg.scan_topic,
                    LaserScan::TYPE_NAME,
                    resolved.scan_qos,
                    Box::new(move |payload, _| {
                        let now = Instant::now();
                        let scan = decode::<LaserScan>(payload)
                            .map_err(|e| format!("LaserScan: {e}"))
                            .and_then(|s| range_scan(&s, max_range));
                        let mut i = lock(&inputs);
                        match scan {
                            Ok(s) => {
                                let pose = i.pose(&own).map(|p| p.0);
                                i.scan = Some((s, now, pose));
                            }
                            Err(e) => i.reject(e),
                        }
                    }),
                )
                .map_err(err)?,
            );
        }
        // The frame tree: for a tf pose, and to place a SLAM map whose frame
        // is not pose_frame; static links from tf_static (latched).
        if cfg.pose_source == PoseSource::Tf || cfg.map_source == MapSource::Slam {
            for (topic, qos, is_static) in [
                (&cfg.tf_topic, Qos::DEFAULT, false),
                (&cfg.tf_static_topic, Qos::LATCHED, true),
            ] {
                let inputs = Arc::clone(&inputs);
                subs.push(
                    node.subscribe(
                        transport,
                        topic,
                        TfMessage::TYPE_NAME,
                        qos,
                        Box::new(move |payload, _| {
                            let now = Instant::now();
                            let mut i = lock(&inputs);
                            match decode::<TfMessage>(payload) {
                                Ok(m) => {
                                    for t in &m.transforms {
                                        if is_static {
                                            i.tf.insert_static(t);
                                        } else {
                                            i.tf.insert(t, now);
                                        }
                                    }
                                }
                                Err(e) => i.reject(format!("TFMessage: {e}")),
                            }
                        }),
                    )
                    .map_err(err)?,
                );
            }
        }
        match cfg.pose_source {
            PoseSource::Tf => {}
            PoseSource::Odometry => {
                let (inputs, want) = (Arc::clone(&inputs), cfg.pose_frame.clone());
                subs.push(
                    node.subscribe(
                        transport,
                        &cfg.odom_topic,
                        Odometry::TYPE_NAME,
                        Qos::DEFAULT,
                        Box::new(move |payload, _| {
                            let now = Instant::now();
                            let mut i = lock(&inputs);
                            match decode::<Odometry>(payload) {
                                Ok(m) if frame(&m.header.frame_id) != frame(&want) => {
                                    i.reject(format!(
                                        "Odometry in frame {:?}, not pose_frame {want:?}",
                                        m.header.frame_id
                                    ))
                                }
                                Ok(m) => {
                                    let p = m.pose;
                                    let pose =
                                        Pose2::new(p.position.x, p.position.y, p.orientation.yaw());
                                    if pose.is_finite() {
                                        i.odom = Some((pose, now));
                                    } else {
                                        i.reject(format!(
                                            "Odometry with a non-finite pose {pose:?}"
                                        ));
                                    }
                                }
                                Err(e) => i.reject(format!("Odometry: {e}")),
                            }
                        }),
                    )
                    .map_err(err)?,
                );
            }
        }
        if cfg.map_source == MapSource::Slam {
            let inputs = Arc::clone(&inputs);
            subs.push(
                node.subscribe(
                    transport,
                    &cfg.map_topic,
                    <RosGrid as Message>::TYPE_NAME,
                    Qos::LATCHED,
                    Box::new(move |payload, _| {
                        let grid = decode::<RosGrid>(payload)
                            .map_err(|e| format!("OccupancyGrid: {e}"))
                            .and_then(|g| aim_ros2::convert::check_grid(&g).map(|()| g));
                        let mut i = lock(&inputs);
                        match grid {
                            Ok(g) => {
                                i.slam = Some(Arc::new(g));
                                i.slam_maps += 1;
                            }
                            Err(e) => i.reject(e),
                        }
                    }),
                )
                .map_err(err)?,
            );
        }
        let mut backend = Self {
            cfg: cfg.clone(),
            resolved,
            inputs,
            motion: Motion::Pending,
            _subs: subs,
            _node: node,
            last: None,
            slam_applied: 0,
            slam_refused: 0,
            twists_sent: 0,
            stops_sent: 0,
            stale_stops: 0,
        };
        backend.wait_for_data(distro)?;
        // The output is declared once the robot's network is reached (its
        // data has arrived), so the publisher is matched to the robot's
        // subscriber from the start.
        backend.motion = match cfg.output {
            Output::CmdVel => Motion::CmdVel(
                backend
                    ._node
                    .publisher(
                        transport,
                        &cfg.cmd_vel_topic,
                        Twist::TYPE_NAME,
                        Qos::DEFAULT,
                    )
                    .map_err(err)?,
            ),
            Output::GoalPose => Motion::Goal(GoalWatch {
                publisher: backend
                    ._node
                    .publisher(
                        transport,
                        &cfg.goal_topic,
                        PoseStamped::TYPE_NAME,
                        Qos::DEFAULT,
                    )
                    .map_err(err)?,
                active: None,
                resent: 0,
            }),
        };
        backend.check_listener();
        tracing::info!(
            robot,
            namespace = backend.resolved.node.namespace,
            scan = backend.topic(&backend.cfg.scan_topic),
            output = ?backend.cfg.output,
            "ROS 2 robot connected (rmw_zenoh)"
        );
        Ok(backend)
    }

    /// The fleet map geometry of `[backend.map]`.
    pub fn geometry(&self) -> GridGeometry {
        self.resolved.geometry
    }

    fn topic(&self, t: &str) -> String {
        aim_ros2::rmw::qualified(&self.resolved.node.namespace, t).unwrap_or_else(|_| t.into())
    }

    /// Warns when nobody on the robot listens to the output (a robot that
    /// would not move), after giving the declaration a moment to match.
    fn check_listener(&self) {
        let (publisher, what) = match &self.motion {
            Motion::CmdVel(p) => (p, "its base controller"),
            Motion::Goal(w) => (&w.publisher, "Nav2's bt_navigator"),
            Motion::Pending => return,
        };
        let deadline = Instant::now() + Duration::from_secs(2);
        while !publisher.has_subscribers() {
            if Instant::now() >= deadline {
                tracing::warn!(
                    topic = publisher.topic(),
                    "nobody subscribes to the robot's command topic yet: the robot will not move until {what} listens"
                );
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn wait_for_data(&self, distro: aim_ros2::Distro) -> Result<(), String> {
        let deadline = Instant::now() + Duration::from_secs_f64(self.cfg.startup_timeout_s);
        loop {
            {
                let i = lock(&self.inputs);
                if i.scan.as_ref().is_some_and(|s| s.2.is_some()) && i.pose(&self.cfg).is_some() {
                    return Ok(());
                }
                if Instant::now() >= deadline {
                    return Err(self.missing(&i, distro));
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// What is missing, and what to check.
    fn missing(&self, i: &Inputs, distro: aim_ros2::Distro) -> String {
        let c = &self.cfg;
        let mut what = Vec::new();
        if i.scan.is_none() {
            what.push(format!("no LaserScan on {}", self.topic(&c.scan_topic)));
        }
        if i.pose(c).is_none() {
            what.push(match c.pose_source {
                PoseSource::Tf => format!(
                    "no transform {} -> {} on {} (edges heard: {:?})",
                    c.pose_frame,
                    c.base_frame,
                    self.topic(&c.tf_topic),
                    i.tf.edges()
                ),
                PoseSource::Odometry => {
                    format!(
                        "no Odometry in {} on {}",
                        c.pose_frame,
                        self.topic(&c.odom_topic)
                    )
                }
            });
        }
        if i.rejected > 0 {
            what.push(format!(
                "{} samples refused, the last: {}",
                i.rejected, i.last_rejection
            ));
        }
        format!(
            "the ROS 2 robot sent nothing usable in {} s: {}. Check domain_id ({}), distro ({distro:?}), namespace ({}), the frame names, and that this agent's Zenoh session reaches the robot's rmw_zenoh router",
            c.startup_timeout_s,
            what.join("; "),
            c.domain_id,
            self.resolved.node.namespace
        )
    }

    fn twist(&mut self, linear_mps: f64, angular_radps: f64) -> Result<(), String> {
        if let Motion::CmdVel(p) = &mut self.motion {
            let t = Twist {
                linear: Vector3 {
                    x: linear_mps,
                    ..Vector3::default()
                },
                angular: Vector3 {
                    z: angular_radps,
                    ..Vector3::default()
                },
            };
            p.put(&encode(&t)).map_err(|e| format!("cmd_vel: {e}"))?;
            self.twists_sent += 1;
            self.stops_sent += u64::from(linear_mps == 0.0 && angular_radps == 0.0);
            if self.twists_sent.is_multiple_of(50) {
                tracing::debug!(
                    sent = self.twists_sent,
                    stops = self.stops_sent,
                    stale_stops = self.stale_stops,
                    matched = p.has_subscribers(),
                    "cmd_vel"
                );
            }
        }
        Ok(())
    }

    /// Stops the robot now: a zero velocity, or a Nav2 goal where it
    /// stands (which ends the goal it is driving to).
    fn stop(&mut self) -> Result<(), String> {
        let last = self.last;
        let frame_id = self.cfg.pose_frame.clone();
        match &mut self.motion {
            Motion::CmdVel(_) => self.twist(0.0, 0.0),
            Motion::Goal(watch) => match (watch.active.take(), last) {
                (Some(_), Some(pose)) => watch.send(&frame_id, pose.position(), pose.yaw_rad),
                _ => Ok(()),
            },
            Motion::Pending => Ok(()),
        }
    }

    /// The latest scan and pose, if both are fresh.
    fn fresh(&self) -> Option<Reading> {
        let i = lock(&self.inputs);
        let max_age = Duration::from_secs_f64(self.cfg.sensor_timeout_s);
        let (scan, scan_at, scan_pose) = i.scan.as_ref()?;
        let (pose_now, pose_at) = i.pose(&self.cfg)?;
        if scan_at.elapsed() > max_age || pose_at.elapsed() > max_age {
            return None;
        }
        Some(Reading {
            pose: scan_pose.unwrap_or(pose_now),
            sensor_in_robot: self.resolved.laser,
            scan: scan.clone(),
        })
    }
}

/// The twist (linear m/s, angular rad/s) that carries out `steer`: a turn
/// in place, or forward at full speed with a correction, turning by a share
/// of the heading error each tick, not at full rate: the agent's next
/// decision reads a pose that does not show this command yet, and full-rate
/// turns then overshoot the forward cone both ways and can swing the robot
/// back and forth for ever.
fn cmd_vel(steer: Steer, cfg: &Ros2BackendConfig) -> (f64, f64) {
    let angular_radps = (TURN_SHARE_PER_TICK * steer.heading_error_rad * cfg.rate_hz)
        .clamp(-cfg.max_angular_radps, cfg.max_angular_radps);
    match steer.action {
        Action::Forward => (cfg.max_linear_mps, angular_radps),
        Action::TurnLeft | Action::TurnRight => (0.0, angular_radps),
    }
}

impl RobotBackend for Ros2Backend {
    fn read(&mut self) -> Result<Reading, String> {
        if let Some(r) = self.fresh() {
            self.last = Some(r.pose);
            return Ok(r);
        }
        // Stale: stop now, and give the robot as long again to come back.
        self.stale_stops += 1;
        if self.stale_stops.is_power_of_two() {
            tracing::warn!(
                stale_stops = self.stale_stops,
                "the scan or the pose is older than {} s: the robot was stopped until both are fresh",
                self.cfg.sensor_timeout_s
            );
        }
        self.stop()?;
        let deadline = Instant::now() + Duration::from_secs_f64(self.cfg.sensor_timeout_s);
        while Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
            if let Some(r) = self.fresh() {
                self.last = Some(r.pose);
                return Ok(r);
            }
        }
        Err(format!(
            "the scan on {} or the pose has been older than {} s for {} s; the robot was stopped",
            self.topic(&self.cfg.scan_topic),
            self.cfg.sensor_timeout_s,
            self.cfg.sensor_timeout_s
        ))
    }

    fn drive(&self) -> Drive {
        match self.cfg.output {
            Output::CmdVel => Drive::Actions,
            Output::GoalPose => Drive::Goals,
        }
    }

    fn act(&mut self, action: Action) -> Result<bool, String> {
        let (v, w) = (self.cfg.max_linear_mps, self.cfg.max_angular_radps);
        match action {
            Action::Forward => self.twist(v, 0.0)?,
            Action::TurnLeft => self.twist(0.0, w)?,
            Action::TurnRight => self.twist(0.0, -w)?,
        }
        Ok(action == Action::Forward)
    }

    fn steer(&mut self, steer: Steer) -> Result<bool, String> {
        let (linear_mps, angular_radps) = cmd_vel(steer, &self.cfg);
        self.twist(linear_mps, angular_radps)?;
        Ok(steer.action == Action::Forward)
    }

    fn hold(&mut self) -> Result<(), String> {
        self.stop()
    }

    fn rejected(&self) -> u64 {
        use std::sync::atomic::Ordering::Relaxed;
        // Samples that did not decode or made no sense, and those dropped
        // before decoding for a missing or broken rmw attachment.
        let unattached: u64 = self
            ._subs
            .iter()
            .map(|s| {
                s.counters().no_attachment.load(Relaxed) + s.counters().bad_attachment.load(Relaxed)
            })
            .sum();
        lock(&self.inputs).rejected + unattached
    }

    fn maps_itself(&self) -> bool {
        self.cfg.map_source == MapSource::Slam
    }

    fn own_map(
        &mut self,
        local: &mut OccupancyGrid,
        fleet_from_robot: Pose2,
    ) -> Option<CellRegion> {
        let (grid, n, pose_from_map) = {
            let mut i = lock(&self.inputs);
            if i.slam_maps == self.slam_applied {
                return None;
            }
            let grid = Arc::clone(i.slam.as_ref()?);
            // The map's frame, seen from the frame poses are reported in.
            let map_frame = frame(&grid.header.frame_id);
            let pose_from_map = if map_frame.is_empty() || map_frame == frame(&self.cfg.pose_frame)
            {
                Some(Pose2::default())
            } else {
                i.tf.lookup(&self.cfg.pose_frame, map_frame).map(|t| t.0)
            };
            let Some(pose_from_map) = pose_from_map else {
                let why = format!(
                    "a SLAM map in frame {map_frame:?} with no transform from pose_frame {:?}",
                    self.cfg.pose_frame
                );
                // Counted once per map; tried again every tick (the
                // transform may come later).
                if self.slam_refused != i.slam_maps {
                    self.slam_refused = i.slam_maps;
                    i.reject(why);
                }
                return None;
            };
            (grid, i.slam_maps, pose_from_map)
        };
        self.slam_applied = n;
        aim_ros2::convert::resample_into(&grid, fleet_from_robot.then(pose_from_map), local)
    }

    fn navigate(&mut self, goal: Option<WorldPoint>) -> Result<NavState, String> {
        let Motion::Goal(watch) = &mut self.motion else {
            return Err("output = \"cmd_vel\" is driven by actions".into());
        };
        let Some(pose) = self.last else {
            return Ok(NavState::Idle);
        };
        let frame_id = self.cfg.pose_frame.clone();
        let send = |watch: &mut GoalWatch, at: WorldPoint, yaw: f64| watch.send(&frame_id, at, yaw);
        let here = pose.position();
        let Some(goal) = goal else {
            // Hold: a goal where the robot stands ends Nav2's current one.
            if watch.active.take().is_some() {
                send(watch, here, pose.yaw_rad)?;
            }
            return Ok(NavState::Idle);
        };
        let d = here.distance_m(goal);
        let now = Instant::now();
        if d <= self.cfg.agent.goal_tolerance_m {
            // Arrived: waiting there for the next goal is not being stuck.
            if let Some((_, best, since)) = watch.active.as_mut() {
                *best = d;
                *since = now;
            }
            watch.resent = 0;
            return Ok(NavState::Idle);
        }
        let heading = (goal.y_m - here.y_m).atan2(goal.x_m - here.x_m);
        let same = watch
            .active
            .is_some_and(|(sent, _, _)| sent.distance_m(goal) < 1e-6);
        if !same {
            watch.active = Some((goal, d, now));
            watch.resent = 0;
            send(watch, goal, heading)?;
            return Ok(NavState::Navigating);
        }
        let Some((_, best, since)) = watch.active.as_mut() else {
            return Ok(NavState::Idle);
        };
        if d < *best - PROGRESS_M {
            *best = d;
            *since = now;
            watch.resent = 0;
            Ok(NavState::Navigating)
        } else if since.elapsed().as_secs_f64() > self.cfg.progress_timeout_s {
            // Nav2 may have given up (aborted): ask again, and report the
            // robot stuck until it makes progress.
            *since = now;
            watch.resent += 1;
            send(watch, goal, heading)?;
            Ok(NavState::Stuck)
        } else if watch.resent > 0 {
            Ok(NavState::Stuck)
        } else {
            Ok(NavState::Navigating)
        }
    }
}

impl Drop for Ros2Backend {
    fn drop(&mut self) {
        if let Err(e) = self.stop() {
            tracing::warn!("could not stop the robot: {e}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aim_mapping::navigate::{steer_towards, wrap_angle, MotionConfig};

    /// Ticks until a robot turning on the spot towards a far target faces
    /// it (the agent's action is Forward), or `None` within 100 ticks. The
    /// agent decides on the heading of one tick before (its pose does not
    /// show its last command yet), and the robot carries out each twist for
    /// `held` of a tick (the simulator's and the network's phase).
    fn ticks_to_face(
        start_error_rad: f64,
        held: f64,
        twist: &dyn Fn(Steer) -> (f64, f64),
        rate_hz: f64,
    ) -> Option<usize> {
        let motion = MotionConfig::default();
        let target = WorldPoint::new(100.0, 0.0);
        let (mut yaw, mut seen) = (-start_error_rad, -start_error_rad);
        for tick in 0..100 {
            let steer = steer_towards(Pose2::new(0.0, 0.0, seen), target, &motion);
            if steer.action == Action::Forward {
                return Some(tick);
            }
            seen = yaw;
            yaw = wrap_angle(yaw + twist(steer).1 * held / rate_hz);
        }
        None
    }

    #[test]
    fn a_cmd_vel_robot_turns_to_face_its_waypoint_without_swinging_back_and_forth() {
        let cfg = Ros2BackendConfig {
            max_angular_radps: 1.5,
            rate_hz: 10.0,
            ..Ros2BackendConfig::default()
        };
        let proportional = |s: Steer| cmd_vel(s, &cfg);
        // What it did before: a turn at full rate until the next command.
        let full_rate = |s: Steer| match s.action {
            Action::Forward => (cfg.max_linear_mps, 0.0),
            Action::TurnLeft => (0.0, cfg.max_angular_radps),
            Action::TurnRight => (0.0, -cfg.max_angular_radps),
        };
        let mut swung = 0;
        for i in 0..=72 {
            let error = -std::f64::consts::PI + f64::from(i) * 5f64.to_radians();
            for held in [0.5, 1.0, 1.5, 2.0] {
                let ticks = ticks_to_face(error, held, &proportional, cfg.rate_hz);
                // As long as turning at full rate takes, and a little more
                // to settle into the forward cone.
                let at_full_rate = error.abs() / (cfg.max_angular_radps * held / cfg.rate_hz);
                assert!(
                    ticks.is_some_and(|t| t as f64 <= at_full_rate.ceil() + 10.0),
                    "start {:.0} deg off, twists held {held} ticks: faced after {ticks:?} ticks",
                    error.to_degrees()
                );
                swung += usize::from(ticks_to_face(error, held, &full_rate, cfg.rate_hz).is_none());
            }
        }
        // The model shows the bug it guards against: at full rate some
        // starts never face their waypoint.
        assert!(swung > 0, "full-rate turns settled from every start");
    }

    #[test]
    fn forward_drives_at_full_speed_and_turns_stay_within_the_limit() {
        let cfg = Ros2BackendConfig::default();
        let motion = MotionConfig::default();
        let (v, w) = cmd_vel(Steer::step(Action::Forward, &motion), &cfg);
        assert_eq!((v, w), (cfg.max_linear_mps, 0.0));
        let (v, w) = cmd_vel(
            Steer {
                action: Action::TurnLeft,
                heading_error_rad: 3.0,
            },
            &cfg,
        );
        assert_eq!((v, w), (0.0, cfg.max_angular_radps));
        let (v, w) = cmd_vel(Steer::step(Action::TurnRight, &motion), &cfg);
        assert!(v == 0.0 && w < 0.0 && w >= -cfg.max_angular_radps, "{w}");
    }
}
