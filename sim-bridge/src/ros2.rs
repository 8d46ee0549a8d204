//! `aim sim` with `[sim] interface = "ros2"`: simulated robots that speak
//! ROS 2 over rmw_zenoh, as a
//! real robot with a lidar, odometry and Nav2 would: each publishes
//! `LaserScan` on `<ns>/scan`, `/tf`-style `TFMessage`s on `<ns>/tf`
//! (`map` -> `odom` -> `base_link`) and `Odometry` on `<ns>/odom`, and
//! obeys `Twist` on `<ns>/cmd_vel` (stopping when it goes quiet) and a
//! `PoseStamped` goal on `<ns>/goal_pose` (it drives there on the ground
//! truth, as Nav2 would on a good map); it also maps what it has seen and
//! publishes that on `<ns>/map`, as a SLAM node would. Each robot's `odom` frame starts at
//! its start pose, as a real robot's does at boot; `map` is the world's
//! frame. A stand-in to try the ROS 2 backend, and to test it, without ROS.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_mapping::follow::GoalFollower;
use aim_mapping::inflate::costmap;
use aim_mapping::navigate::{Action, MotionConfig};
use aim_mapping::raycast::integrate_scan;
use aim_mapping::{FastMarching, OccupancyGrid, Pose2, WorldPoint};
use aim_ros2::msg::{
    Header, Odometry, Point, Pose, PoseStamped, Quaternion, TfMessage, Time, TransformStamped,
    Twist, Vector3,
};
use aim_ros2::node::{NodeSettings, RosNode, RosPublisher, RosSubscription};
use aim_ros2::rmw::{AttachmentFormat, Qos};
use aim_ros2::{decode, encode, Distro, Message};
use aim_sim::robot::{apply_velocity, RobotState};
use aim_sim::{World, NAV_INFLATION_M, ROBOT_RADIUS_M};
use aim_transport::Transport;
use serde::{Deserialize, Serialize};

use crate::BridgeConfig;
use aim_ros2::convert::laser_scan;

/// `[sim.ros2]`: how the simulated robots speak ROS 2 when `[sim]
/// interface = "ros2"` (robots, seed, rate, world and sensor are `aim
/// sim`'s own settings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Interface {
    /// Robot `i` lives in namespace `<namespace_prefix><i>`.
    pub namespace_prefix: String,
    pub domain_id: u32,
    /// `jazzy` or `humble`.
    pub distro: String,
    /// `binary` or `keyed`.
    pub attachment: String,
    /// Scans per second.
    pub scan_hz: f64,
    /// A robot stops when `cmd_vel` has been quiet this long.
    pub cmd_vel_timeout_s: f64,
    /// How fast the stand-in for Nav2 drives to a goal.
    pub nav_linear_mps: f64,
    pub nav_angular_radps: f64,
    /// Each robot also maps what it has seen and publishes it, as a SLAM
    /// node would, on `<ns>/map` (frame `map`) at this rate; 0 = no map.
    pub map_hz: f64,
}

impl Default for Ros2Interface {
    fn default() -> Self {
        Self {
            namespace_prefix: "/robot".into(),
            domain_id: 0,
            distro: "jazzy".into(),
            attachment: "binary".into(),
            scan_hz: 10.0,
            cmd_vel_timeout_s: 0.5,
            nav_linear_mps: 0.5,
            nav_angular_radps: 1.5,
            map_hz: 0.5,
        }
    }
}

/// The last command a robot got.
#[derive(Debug, Clone, Copy, Default)]
struct Commands {
    twist: Option<(Twist, Instant)>,
    /// A goal in the world frame, and when it came.
    goal: Option<(WorldPoint, Instant)>,
    rejected: u64,
    /// Twists taken, and how many of them were a stop (all zero).
    twists: u64,
    stops: u64,
    /// When the first twist came, and the longest quiet between two.
    first_twist: Option<Instant>,
    longest_gap_s: f64,
}

struct SimRobot {
    state: RobotState,
    start: Pose2,
    commands: Arc<Mutex<Commands>>,
    scan: RosPublisher,
    tf: RosPublisher,
    odom: RosPublisher,
    /// The SLAM stand-in: what this robot has seen, in `map`.
    slam: Option<(OccupancyGrid, RosPublisher)>,
    _subs: Vec<RosSubscription>,
    _node: RosNode,
    /// The Nav2 stand-in's path to the current goal.
    path: Option<(WorldPoint, GoalFollower)>,
    steps_driven: u64,
}

/// What a run did, per robot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimRobotReport {
    pub namespace: String,
    pub start: [f64; 3],
    pub pose: [f64; 3],
    pub distance_m: f64,
    pub collisions: u64,
    pub commands_rejected: u64,
    /// `cmd_vel` twists taken, how many were a stop (all zero), and the
    /// last one (linear m/s, angular rad/s) with its age at the end, s.
    pub twists_received: u64,
    pub stops_received: u64,
    pub last_twist: Option<[f64; 3]>,
    /// `cmd_vel` samples the subscription dropped as not newer than one
    /// already taken from their publisher.
    pub cmd_vel_duplicates: u64,
    /// Seconds from the start to the first twist, the longest quiet
    /// between two, and the steps in which a non-zero twist was applied
    /// (whether or not the robot got anywhere: a robot turning left and
    /// right in turn is driven on every step and moves nothing).
    pub first_twist_s: Option<f64>,
    pub longest_twist_gap_s: f64,
    pub steps_driven: u64,
}

/// Runs the robots of `sim` as ROS 2 robots until `stop` is set.
pub fn run(
    transport: Arc<dyn Transport>,
    sim: &BridgeConfig,
    world: Arc<World>,
    stop: &AtomicBool,
) -> Result<Vec<SimRobotReport>, String> {
    let cfg = &sim.ros2;
    let distro = Distro::from_name(&cfg.distro).map_err(|e| format!("[sim.ros2] distro: {e}"))?;
    let attachment = AttachmentFormat::from_name(&cfg.attachment)
        .map_err(|e| format!("[sim.ros2] attachment: {e}"))?;
    if !(sim.rate_hz.is_finite() && sim.rate_hz >= 1.0 && cfg.scan_hz > 0.0) {
        return Err(format!(
            "rate_hz = {}, scan_hz = {}: rate_hz >= 1 and scan_hz > 0",
            sim.rate_hz, cfg.scan_hz
        ));
    }
    let starts = world
        .sample_starts(sim.robots, sim.seed)
        .map_err(|e| e.to_string())?;
    let err = |e: aim_ros2::node::NodeError| e.to_string();
    let t = transport.as_ref();
    let mut robots = Vec::new();
    for (i, start) in starts.iter().enumerate() {
        let mut node = RosNode::new(
            t,
            NodeSettings {
                domain_id: cfg.domain_id,
                distro,
                attachment,
                namespace: format!("{}{i}", cfg.namespace_prefix),
                name: "sim_robot".into(),
            },
        )
        .map_err(err)?;
        let commands = Arc::new(Mutex::new(Commands::default()));
        let mut subs = Vec::new();
        {
            let c = Arc::clone(&commands);
            subs.push(
                node.subscribe(
                    t,
                    "cmd_vel",
                    Twist::TYPE_NAME,
                    Qos::DEFAULT,
                    Box::new(move |payload, _| {
                        let mut c = c.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                        match decode::<Twist>(payload) {
                            Ok(t) if t.linear.x.is_finite() && t.angular.z.is_finite() => {
                                c.twists += 1;
                                let now = Instant::now();
                                c.first_twist.get_or_insert(now);
                                if let Some((_, last)) = c.twist {
                                    c.longest_gap_s =
                                        c.longest_gap_s.max((now - last).as_secs_f64());
                                }
                                c.stops += u64::from(t.linear.x == 0.0 && t.angular.z == 0.0);
                                c.twist = Some((t, Instant::now()));
                                c.goal = None;
                            }
                            _ => c.rejected += 1,
                        }
                    }),
                )
                .map_err(err)?,
            );
        }
        {
            let (c, start) = (Arc::clone(&commands), *start);
            subs.push(
                node.subscribe(
                    t,
                    "goal_pose",
                    PoseStamped::TYPE_NAME,
                    Qos::DEFAULT,
                    Box::new(move |payload, _| {
                        let mut c = c.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                        let goal = decode::<PoseStamped>(payload).ok().and_then(|g| {
                            let p = WorldPoint::new(g.pose.position.x, g.pose.position.y);
                            // Goals come in `map` (the world) or `odom`
                            // (the start pose's frame).
                            match g.header.frame_id.trim_start_matches('/') {
                                _ if !p.is_finite() => None,
                                "map" => Some(p),
                                "odom" => {
                                    Some(start.then(Pose2::new(p.x_m, p.y_m, 0.0)).position())
                                }
                                _ => None,
                            }
                        });
                        match goal {
                            Some(g) => c.goal = Some((g, Instant::now())),
                            None => c.rejected += 1,
                        }
                    }),
                )
                .map_err(err)?,
            );
        }
        robots.push(SimRobot {
            state: RobotState::new(*start),
            start: *start,
            commands,
            scan: node
                .publisher(
                    t,
                    "scan",
                    aim_ros2::msg::LaserScan::TYPE_NAME,
                    Qos::SENSOR_DATA,
                )
                .map_err(err)?,
            tf: node
                .publisher(t, "tf", TfMessage::TYPE_NAME, Qos::DEFAULT)
                .map_err(err)?,
            odom: node
                .publisher(t, "odom", Odometry::TYPE_NAME, Qos::DEFAULT)
                .map_err(err)?,
            slam: if cfg.map_hz > 0.0 {
                Some((
                    OccupancyGrid::unknown(*world.truth.geometry()),
                    node.publisher(
                        t,
                        "map",
                        <aim_ros2::msg::OccupancyGrid as Message>::TYPE_NAME,
                        Qos::LATCHED,
                    )
                    .map_err(err)?,
                ))
            } else {
                None
            },
            _subs: subs,
            _node: node,
            path: None,
            steps_driven: 0,
        });
    }
    tracing::info!(
        robots = robots.len(),
        world = world.name,
        starts = ?starts,
        "ROS 2 sim robots up (rmw_zenoh)"
    );
    let passable_cost = costmap(&world.truth, ROBOT_RADIUS_M, NAV_INFLATION_M);
    let mut fmm = FastMarching::new();
    let dt = 1.0 / sim.rate_hz;
    let period = Duration::from_secs_f64(dt);
    let scan_every = (sim.rate_hz / cfg.scan_hz).round().max(1.0) as u64;
    let map_every = if cfg.map_hz > 0.0 {
        (sim.rate_hz / cfg.map_hz).round().max(1.0) as u64
    } else {
        u64::MAX
    };
    let mut rng = rand_seed(sim.seed);
    let mut next = Instant::now();
    let began = next;
    let mut step: u64 = 0;
    while !stop.load(Ordering::Relaxed) {
        for r in &mut robots {
            let cmd = *r
                .commands
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            let (v, w) = match (cmd.goal, cmd.twist) {
                (Some((goal, _)), _) => {
                    let replan = r.path.as_ref().is_none_or(|(g, _)| *g != goal);
                    if replan {
                        let follower = GoalFollower::plan(
                            &mut fmm,
                            world.truth.geometry(),
                            &passable_cost.0,
                            &passable_cost.1,
                            r.state.pose.position(),
                            goal,
                            0.2,
                        );
                        r.path = Some((goal, follower));
                    }
                    nav_velocity(r, &world, cfg)
                }
                (None, Some((t, at))) if at.elapsed().as_secs_f64() <= cfg.cmd_vel_timeout_s => {
                    r.steps_driven += u64::from(t.linear.x != 0.0 || t.angular.z != 0.0);
                    (t.linear.x, t.angular.z)
                }
                _ => (0.0, 0.0),
            };
            apply_velocity(&mut r.state, v, w, dt, &world.truth);
            publish_pose(r, v, w).map_err(err)?;
            if step.is_multiple_of(scan_every) {
                let s = aim_sim::sensor::scan(&world.truth, r.state.pose, &sim.sensor, &mut rng);
                let mut msg = laser_scan(&s, 0.05);
                msg.header = header("base_link");
                r.scan.put(&encode(&msg)).map_err(err)?;
                if let Some((map, _)) = &mut r.slam {
                    integrate_scan(map, r.state.pose, &s);
                }
            }
            if step.is_multiple_of(map_every) {
                if let Some((map, publisher)) = &mut r.slam {
                    let msg = aim_ros2::convert::grid_to_ros(map, header("map"));
                    publisher.put(&encode(&msg)).map_err(err)?;
                }
            }
        }
        step += 1;
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
    Ok(robots
        .iter()
        .map(|r| {
            let p = r.state.pose;
            let c = *r
                .commands
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            SimRobotReport {
                namespace: r._node.settings().namespace.clone(),
                start: [r.start.x_m, r.start.y_m, r.start.yaw_rad],
                pose: [p.x_m, p.y_m, p.yaw_rad],
                distance_m: r.state.distance_m,
                collisions: r.state.collisions,
                commands_rejected: c.rejected,
                twists_received: c.twists,
                stops_received: c.stops,
                last_twist: c
                    .twist
                    .map(|(t, at)| [t.linear.x, t.angular.z, at.elapsed().as_secs_f64()]),
                first_twist_s: c.first_twist.map(|t| (t - began).as_secs_f64()),
                longest_twist_gap_s: c.longest_gap_s,
                steps_driven: r.steps_driven,
                // `cmd_vel` is the first subscription each robot makes.
                cmd_vel_duplicates: r._subs[0].counters().duplicates.load(Ordering::Relaxed),
            }
        })
        .collect())
}

fn rand_seed(seed: u64) -> impl rand::Rng {
    use rand::SeedableRng;
    rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x0205_5eed)
}

/// The Nav2 stand-in: the follower's action as a velocity, nothing once
/// there.
fn nav_velocity(r: &SimRobot, world: &World, cfg: &Ros2Interface) -> (f64, f64) {
    let Some((_, follower)) = &r.path else {
        return (0.0, 0.0);
    };
    if !follower.has_path() || follower.at_goal(r.state.pose.position()) {
        return (0.0, 0.0);
    }
    let motion = MotionConfig::default();
    match follower.action(
        r.state.pose,
        &world.truth,
        &world.truth,
        ROBOT_RADIUS_M,
        &motion,
    ) {
        Action::Forward => (cfg.nav_linear_mps, 0.0),
        Action::TurnLeft => (0.0, cfg.nav_angular_radps),
        Action::TurnRight => (0.0, -cfg.nav_angular_radps),
    }
}

fn header(frame_id: &str) -> Header {
    Header {
        stamp: Time::from_ns(aim_ros2::node::now_ns().max(0) as u64),
        frame_id: frame_id.into(),
    }
}

fn pose_msg(p: Pose2) -> Pose {
    Pose {
        position: Point {
            x: p.x_m,
            y: p.y_m,
            z: 0.0,
        },
        orientation: Quaternion::from_yaw(p.yaw_rad),
    }
}

fn transform(parent: &str, child: &str, p: Pose2) -> TransformStamped {
    TransformStamped {
        header: header(parent),
        child_frame_id: child.into(),
        translation: Vector3 {
            x: p.x_m,
            y: p.y_m,
            z: 0.0,
        },
        rotation: Quaternion::from_yaw(p.yaw_rad),
    }
}

/// `map` -> `odom` (the start pose) and `odom` -> `base_link`, and the
/// odometry in `odom`.
fn publish_pose(r: &mut SimRobot, v: f64, w: f64) -> Result<(), aim_ros2::node::NodeError> {
    let in_odom = r.start.inverse().then(r.state.pose);
    let tf = TfMessage {
        transforms: vec![
            transform("map", "odom", r.start),
            transform("odom", "base_link", in_odom),
        ],
    };
    r.tf.put(&encode(&tf))?;
    let odom = Odometry {
        header: header("odom"),
        child_frame_id: "base_link".into(),
        pose: pose_msg(in_odom),
        twist: Twist {
            linear: Vector3 {
                x: v,
                ..Vector3::default()
            },
            angular: Vector3 {
                z: w,
                ..Vector3::default()
            },
        },
        ..Odometry::default()
    };
    r.odom.put(&encode(&odom))
}
