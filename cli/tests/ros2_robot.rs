//! ROS 2 robots as fleet members, with real processes: `aim sim` with
//! `[sim] interface = "ros2"` simulates two robots that speak only ROS 2 over rmw_zenoh (scan, tf,
//! odom in; cmd_vel and goal_pose out), and each is joined to the fleet by an
//! `aim agent` with `[backend] kind = "ros2"`. Robot 0 takes its pose from
//! the `/tf` chain map -> odom -> base_link and is driven by `cmd_vel` from
//! the agent's follower; robot 1 takes it from `Odometry` in its own `odom`
//! frame (which starts at its start pose, as a real robot's does), so its
//! agent carries that start pose as `fleet_from_robot`, and it is driven by
//! Nav2-style goals in `odom`. Robot 2 maps itself: its agent publishes the
//! robot's SLAM map (`<ns>/map`, frame `map`), resampled into the fleet frame
//! through `odom` <- `map` from `/tf` and its `fleet_from_robot`, instead of
//! fusing scans.
//!
//! What must hold: the exploration completes with the planner's ground-truth
//! coverage >= 0.95; every robot moved; each agent's fleet-frame pose agrees
//! with the robot's true pose once they hold still; robot 2's map on the
//! wire agrees with the ground truth where it is known; the agents are nodes
//! in the ROS graph (`@ros2_lv` tokens for the node and its topics); a
//! hostile peer's malformed and unattached scans are dropped and counted in
//! the agent's status.

use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_proto::pb;
use aim_tests::{Proc, TestNet};
use aim_transport::{TransportConfig, TransportKind};
use prost::Message;

const FLEET: &str = "rosfleet";

#[derive(Default)]
struct Heard {
    complete: bool,
    coverage: f64,
    assigned: std::collections::BTreeSet<String>,
    /// The last fleet-frame pose each agent put on the wire.
    poses: std::collections::BTreeMap<String, (f64, f64)>,
    tokens: Vec<String>,
    /// Robot 2's local map as the fleet hears it.
    slam_robot_map: Option<aim_mapping::OccupancyGrid>,
    /// Robot 0's agent's count of refused messages.
    robot0_rejected: u64,
    /// Robot 0's agent's last status (for failure messages).
    robot0_status: Option<pb::AgentStatus>,
    /// Every agent's status changes (seconds since start, state, goal
    /// decision, distance): what a robot that did not move was doing.
    states: std::collections::BTreeMap<String, Vec<(f64, String, u64, f64)>>,
    /// Every goal each robot was given (seconds since start, decision, x, y).
    goals: std::collections::BTreeMap<String, Vec<(f64, u64, f64, f64)>>,
}

fn world() -> aim_sim::WorldSpec {
    aim_sim::WorldSpec {
        size_class: aim_mapping::generator::SizeClass::Small,
        world_seed: 3,
        map: None,
    }
}

#[test]
fn ros2_robots_explore_with_the_fleet_over_rmw_zenoh() {
    let dir = tempfile::tempdir().expect("temp dir");
    let net = TestNet::new(TransportKind::Zenoh);
    let robot_port = TransportConfig::free_loopback_port().expect("a port");
    let spec = world();
    let truth = spec.load().expect("world");
    let g = *truth.truth.geometry();
    let starts = truth.sample_starts(3, 7).expect("starts");
    let world_toml = "[world]\nsize_class = \"small\"\nworld_seed = 3\n";
    let write = |name: &str, text: String| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).expect("write");
        p
    };
    let aim = |name: &str, args: &[&str], path: &std::path::Path| {
        Proc::spawn(
            name,
            Command::new(env!("CARGO_BIN_EXE_aim"))
                .args(args)
                .arg(path)
                .env(
                    "AIM_LOG",
                    std::env::var("ROS2_TEST_LOG").unwrap_or("warn".into()),
                ),
        )
        .expect(name)
    };
    // The planner (listening on the fleet's port) knows the ground truth,
    // so its status carries the coverage.
    let planner = write(
        "planner.toml",
        format!(
            "fleet = \"{FLEET}\"\n{}[planner]\nplanner = \"hungarian\"\ncycle_ms = 300\n[planner.ground_truth]\nsize_class = \"small\"\nworld_seed = 3\n",
            net.transport_section(true)
        ),
    );
    let _planner = aim("planner", &["planner", "--config"], &planner);
    // The robots' own Zenoh network: the simulated robots listen on their
    // port, as a robot's rmw_zenoh router would.
    let sim = write(
        "sim-ros2.toml",
        format!(
            "[transport]\nkind = \"zenoh\"\n[transport.zenoh]\nmode = \"peer\"\nlisten = [\"tcp/127.0.0.1:{robot_port}\"]\nmulticast_scouting = false\n{world_toml}[sim]\nrobots = 3\nseed = 7\ninterface = \"ros2\"\n[sim.sensor]\nfov_deg = 360.0\nrange_m = 4.0\n[sim.ros2]\nmap_hz = 1.0\n"
        ),
    );
    let mut sim_proc = Proc::spawn(
        "sim",
        Command::new(env!("CARGO_BIN_EXE_aim"))
            .args(["sim", "--config"])
            .arg(&sim)
            .arg("--report")
            .arg(dir.path().join("sim.json"))
            .env("AIM_LOG", "warn"),
    )
    .expect("aim sim");
    // Each agent joins both networks.
    let map = format!(
        "[backend.map]\norigin_x_m = {}\norigin_y_m = {}\nwidth_m = {}\nheight_m = {}\nresolution_m = {}\n",
        g.origin.x_m,
        g.origin.y_m,
        f64::from(g.width) * g.resolution_m,
        f64::from(g.height) * g.resolution_m,
        g.resolution_m
    );
    let transport = format!(
        "[transport]\nkind = \"zenoh\"\n[transport.zenoh]\nmode = \"peer\"\nconnect = [\"tcp/127.0.0.1:{}\", \"tcp/127.0.0.1:{robot_port}\"]\nmulticast_scouting = false\n",
        net.port
    );
    let (s1, s2) = (starts[1], starts[2]);
    let agents = [
        format!(
            "fleet = \"{FLEET}\"\nrobot = \"robot0\"\n{transport}[backend]\nkind = \"ros2\"\npose_source = \"tf\"\npose_frame = \"map\"\noutput = \"cmd_vel\"\nmax_linear_mps = 0.5\nmax_angular_radps = 1.5\n{map}"
        ),
        format!(
            "fleet = \"{FLEET}\"\nrobot = \"robot1\"\n{transport}[fleet_from_robot]\nx_m = {}\ny_m = {}\nyaw_rad = {}\n[backend]\nkind = \"ros2\"\npose_source = \"odometry\"\npose_frame = \"odom\"\noutput = \"goal_pose\"\n{map}",
            s1.x_m, s1.y_m, s1.yaw_rad
        ),
        format!(
            "fleet = \"{FLEET}\"\nrobot = \"robot2\"\n{transport}[fleet_from_robot]\nx_m = {}\ny_m = {}\nyaw_rad = {}\n[backend]\nkind = \"ros2\"\npose_source = \"tf\"\npose_frame = \"odom\"\nmap_source = \"slam\"\noutput = \"cmd_vel\"\nmax_linear_mps = 0.5\nmax_angular_radps = 1.5\n{map}",
            s2.x_m, s2.y_m, s2.yaw_rad
        ),
    ];
    let _agents: Vec<Proc> = agents
        .into_iter()
        .enumerate()
        .map(|(i, text)| {
            let p = write(&format!("agent{i}.toml"), text);
            aim(&format!("agent{i}"), &["agent", "--config"], &p)
        })
        .collect();

    // Watch the fleet's wire and the ROS graph.
    let cfg: TransportConfig = toml::from_str(&format!(
        "kind = \"zenoh\"\n[zenoh]\nmode = \"peer\"\nconnect = [\"tcp/127.0.0.1:{}\", \"tcp/127.0.0.1:{robot_port}\"]\nmulticast_scouting = false\n",
        net.port
    ))
    .expect("watcher config");
    let session = aim_transport::open(&cfg).expect("watcher session");
    let heard = Arc::new(Mutex::new(Heard::default()));
    let h = Arc::clone(&heard);
    let t0 = Instant::now();
    let _goals = session
        .subscribe(
            &format!("aim/{FLEET}/planner/goals"),
            Box::new(move |s| {
                if let Ok(g) = pb::GoalAssignment::decode(s.payload) {
                    let mut h = h.lock().expect("lock");
                    h.complete |= g.complete;
                    let t = t0.elapsed().as_secs_f64();
                    for goal in &g.goals {
                        let (x, y) = (goal.x_m, goal.y_m);
                        let log = h.goals.entry(goal.robot_id.clone()).or_default();
                        if log.last().is_none_or(|l| (l.2, l.3) != (x, y)) {
                            log.push((t, g.decision_id, x, y));
                        }
                    }
                    h.assigned
                        .extend(g.goals.iter().map(|g| g.robot_id.clone()));
                }
            }),
        )
        .expect("goals");
    let h = Arc::clone(&heard);
    let _status = session
        .subscribe(
            &format!("aim/{FLEET}/planner/status"),
            Box::new(move |s| {
                if let Ok(st) = pb::PlannerStatus::decode(s.payload) {
                    h.lock().expect("lock").coverage = st.coverage;
                }
            }),
        )
        .expect("status");
    let h = Arc::clone(&heard);
    let _poses = session
        .subscribe(
            &format!("aim/{FLEET}/agent/*/pose"),
            Box::new(move |s| {
                if let Ok(p) = pb::RobotPose::decode(s.payload) {
                    if let Some(pose) = p.pose {
                        h.lock()
                            .expect("lock")
                            .poses
                            .insert(p.robot_id, (pose.x_m, pose.y_m));
                    }
                }
            }),
        )
        .expect("poses");
    let h = Arc::clone(&heard);
    let _slam_map = session
        .subscribe(
            &format!("aim/{FLEET}/agent/robot2/map"),
            Box::new(move |s| {
                let limits = aim_proto::validate::WireLimits::default();
                if let Ok(d) = aim_proto::validate::map_update(s.payload, &limits) {
                    let mut h = h.lock().expect("lock");
                    let map = h
                        .slam_robot_map
                        .get_or_insert_with(|| aim_mapping::OccupancyGrid::unknown(d.geometry));
                    if *map.geometry() == d.geometry {
                        let _ = map.write_patch(&d.patch);
                    }
                }
            }),
        )
        .expect("robot2 map");
    let h = Arc::clone(&heard);
    let _status = session
        .subscribe(
            &format!("aim/{FLEET}/agent/*/status"),
            Box::new(move |s| {
                if let Ok(st) = pb::AgentStatus::decode(s.payload) {
                    let mut h = h.lock().expect("lock");
                    let state = format!("{:?}", st.state());
                    let log = h.states.entry(st.robot_id.clone()).or_default();
                    if log
                        .last()
                        .is_none_or(|l| (&l.1, l.2) != (&state, st.goal_decision_id))
                    {
                        log.push((
                            t0.elapsed().as_secs_f64(),
                            state,
                            st.goal_decision_id,
                            st.distance_travelled_m,
                        ));
                    }
                    if st.robot_id == "robot0" {
                        h.robot0_rejected = h.robot0_rejected.max(st.messages_rejected);
                        h.robot0_status = Some(st);
                    }
                }
            }),
        )
        .expect("agent status");
    // A hostile peer on the robots' network: LaserScans on robot 0's topic
    // that are not CDR, and one without the rmw attachment. The agent drops
    // and counts them (and keeps exploring).
    let bad_scan = session
        .publisher("0/robot0/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828")
        .expect("bad publisher");
    let mut bad_seq = 0i64;
    let h = Arc::clone(&heard);
    let _graph = session
        .watch_liveliness(
            "@ros2_lv/0/**",
            Box::new(move |e| {
                if e.alive {
                    h.lock().expect("lock").tokens.push(e.key);
                }
            }),
        )
        .expect("graph");

    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        // Until the agent has counted them (bounded by the run's deadline).
        if heard.lock().expect("lock").robot0_rejected < 2 {
            bad_seq += 1;
            let attachment = aim_ros2::rmw::Attachment {
                sequence_number: bad_seq,
                source_timestamp_ns: 0,
                gid: [7; 16],
            }
            .encode(aim_ros2::rmw::AttachmentFormat::Binary);
            bad_scan
                .put_attached(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff], &attachment)
                .expect("put");
            bad_scan.put(b"no attachment").expect("put");
        }
        {
            let h = heard.lock().expect("lock");
            if h.complete && h.coverage > 0.0 && h.robot0_rejected >= 2 {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "no completion in 300 s: coverage {}, robots assigned {:?}, robot 0 refused {}",
                h.coverage,
                h.assigned,
                h.robot0_rejected
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    // Let the robots come to rest, and the last status and poses arrive.
    std::thread::sleep(Duration::from_secs(3));
    sim_proc
        .terminate(Duration::from_secs(10))
        .expect("aim sim stops on SIGTERM");
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("sim.json")).expect("the sim report"),
    )
    .expect("json");
    let h = heard.lock().expect("lock");
    eprintln!(
        "coverage {:.3}, assigned {:?}, final poses on the wire {:?}, robots {}, states {:?}",
        h.coverage, h.assigned, h.poses, report["ros2_robots"], h.states
    );
    assert!(h.coverage >= 0.95, "coverage {}", h.coverage);
    assert!(
        h.robot0_rejected >= 2,
        "robot 0's agent counted {} refused messages",
        h.robot0_rejected
    );
    assert!(
        ["robot0", "robot1", "robot2"]
            .iter()
            .all(|r| h.assigned.contains(*r)),
        "{:?}",
        h.assigned
    );
    // Robot 2's map (its SLAM map placed in the fleet frame) is the ground
    // truth where it knows anything: a wrong frame would put walls on free
    // floor.
    let m = h.slam_robot_map.as_ref().expect("robot2 published its map");
    let (mut known, mut agree) = (0usize, 0usize);
    for (a, t) in m.cells().iter().zip(truth.truth.cells()) {
        if a.is_known() {
            known += 1;
            agree += usize::from(a == t);
        }
    }
    assert!(known > 500, "robot2's map knows {known} cells");
    assert!(
        agree as f64 >= 0.97 * known as f64,
        "robot2's map agrees with the truth on {agree} of {known} known cells"
    );
    for (i, r) in report["ros2_robots"]
        .as_array()
        .expect("robots")
        .iter()
        .enumerate()
    {
        let moved = r["distance_m"].as_f64().expect("distance");
        let name = format!("robot{i}");
        assert!(
            moved > 2.0,
            "robot{i} moved {moved} m; its states {:?}; its goals {:?}; robot 0's last status {:?}",
            h.states.get(&name),
            h.goals.get(&name),
            h.robot0_status
        );
        let (x, y) = (
            r["pose"][0].as_f64().unwrap_or(f64::NAN),
            r["pose"][1].as_f64().unwrap_or(f64::NAN),
        );
        let (fx, fy) = h.poses[&format!("robot{i}")];
        let off = (fx - x).hypot(fy - y);
        assert!(
            off < 0.1,
            "robot{i}: the agent put ({fx:.3}, {fy:.3}) on the wire, the robot is at ({x:.3}, {y:.3})"
        );
    }
    for want in [
        "/NN/%/%robot0/aim_agent",
        "/MS/%/%robot0/aim_agent/%robot0%scan/sensor_msgs::msg::dds_::LaserScan_/",
        "/MP/%/%robot0/aim_agent/%robot0%cmd_vel/geometry_msgs::msg::dds_::Twist_/",
        "/MS/%/%robot1/aim_agent/%robot1%odom/nav_msgs::msg::dds_::Odometry_/",
        "/MP/%/%robot1/aim_agent/%robot1%goal_pose/geometry_msgs::msg::dds_::PoseStamped_/",
    ] {
        assert!(
            h.tokens.iter().any(|t| t.contains(want)),
            "no graph token with {want} in {:#?}",
            h.tokens
        );
    }
}
