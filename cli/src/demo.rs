//! `aim demo`: starts `aim planner` and `aim sim` as two OS processes over the
//! chosen transport on this host, watches the joint map as a third participant,
//! shows coverage, stops when the planner reports exploration complete, and
//! writes `map.png`, `coverage.png` and `summary.json`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_mapping::generator::SizeClass;
use aim_mapping::render::{robot_colour, Canvas, LinePlot, Series};
use aim_mapping::{OccupancyGrid, WorldPoint};

use crate::children::ChildGuard;
use aim_proto::keys::FleetKeys;
use aim_proto::validate::{self, WireLimits};
use aim_proto::RobotId;
use aim_sim_bridge::{BridgeConfig, SimProcessConfig, WorldSpec};
use aim_transport::{TransportConfig, TransportKind};
use anyhow::Context;
use clap::Args;

#[derive(Args)]
pub struct DemoArgs {
    /// zenoh (tcp loopback), zenoh-shm or iceoryx2.
    #[arg(long, default_value = "zenoh")]
    transport: TransportKind,
    #[arg(long, default_value_t = 3)]
    robots: usize,
    /// A map_server YAML or dungeon PNG; default: an embedded procedural world.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Size class of the procedural world (when no --map is given).
    #[arg(long, default_value = "medium")]
    size_class: SizeClass,
    /// A classical planner, aim / ncm (the shipped models), or a search on a
    /// classical planner: `lookahead-<planner>`, `predict-<planner>` (on
    /// the shipped occupancy predictor, or --predictor).
    #[arg(long, default_value = "hungarian")]
    planner: String,
    /// Weights of a learned planner (`.safetensors` with its `.json`),
    /// instead of the shipped model.
    #[arg(long)]
    model: Option<PathBuf>,
    /// The occupancy predictor of a `predict-<planner>` search
    /// (`aim predictor train`'s `predictor.safetensors`; default: the one
    /// shipped in the binary, a copy of benchmarks/predictor).
    #[arg(long)]
    predictor: Option<PathBuf>,
    /// Seed of the procedural world and the start positions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Agent ticks per second.
    #[arg(long, default_value_t = 40.0)]
    rate_hz: f64,
    /// Give up after this long.
    #[arg(long, default_value_t = 600)]
    max_secs: u64,
    #[arg(long, default_value = "aim-demo")]
    out: PathBuf,
    /// Secured: a fleet CA and certificates made on the fly in `<out>/certs`,
    /// mutual TLS on loopback and the fleet's Zenoh access control in every
    /// process (Zenoh transports only).
    #[arg(long)]
    secure: bool,
    /// How a secured demo authenticates: `tls` (mutual TLS, peer to peer,
    /// every process enforcing the access control) or `usrpwd` (Zenoh
    /// user/password: planner, sim and observer are clients of an
    /// `aim router`, which checks them and enforces the access control).
    #[arg(long, value_enum, default_value = "tls", requires = "secure")]
    auth: Auth,
    /// The planner also publishes the joint map (`nav_msgs/OccupancyGrid` on
    /// /aim/map) and goals, robots and frontiers (`visualization_msgs/MarkerArray`
    /// on /aim/markers) to ROS 2 over rmw_zenoh, domain 0, Jazzy: RViz2 on a
    /// host with rmw_zenoh connected to the planner shows the run.
    #[arg(long)]
    ros2: bool,
    /// What the robots are: `agents` (the simulated robots' agents in the
    /// sim process) or `ros2` (simulated ROS 2 robots over rmw_zenoh, each
    /// joined to the fleet by its own `aim agent` with the ROS 2 backend, in
    /// its own odometry frame).
    #[arg(long, value_enum, default_value = "agents")]
    robot_interface: RobotInterface,
    /// Watch it: the planner serves the live view (Foxglove's WebSocket
    /// protocol) on 127.0.0.1:`--view-port`; the demo prints the address
    /// and keeps the view up after the run until Ctrl-C.
    #[arg(long)]
    view: bool,
    #[arg(long, default_value_t = 8765)]
    view_port: u16,
    /// The planner records the run's wire into this MCAP file (it must not
    /// exist yet): `aim replay --summary FILE`, or open it in Foxglove.
    #[arg(long)]
    record: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RobotInterface {
    Agents,
    Ros2,
}

/// ROS 2 robots of the demo move this fast (the agents-in-the-sim demo
/// steps 0.25 m at 40 ticks/s), metres and radians per second.
const ROS2_DEMO_LINEAR_MPS: f64 = 2.0;
const ROS2_DEMO_ANGULAR_RADPS: f64 = 4.0;

/// One `aim agent` with the ROS 2 backend per simulated ROS 2 robot:
/// robot `k` in namespace `/robot<k>`, its pose in its own `odom` frame
/// (which starts at its start pose, so that is its `fleet_from_robot`),
/// driven by `cmd_vel` (even `k`) or Nav2-style goals with odometry poses
/// (odd `k`); connected to the planner and to the robots' network.
fn ros2_agents(
    fleet: &str,
    connect: &TransportConfig,
    robots_endpoint: &str,
    geometry: &aim_mapping::GridGeometry,
    starts: &[aim_mapping::Pose2],
) -> anyhow::Result<Vec<aim_agent::AgentProcessConfig>> {
    let mut out = Vec::new();
    for (k, start) in starts.iter().enumerate() {
        let mut transport = connect.clone();
        transport.zenoh.connect.push(robots_endpoint.to_owned());
        let cfg = aim_ros2_bridge::Ros2BackendConfig {
            pose_source: if k % 2 == 0 {
                aim_ros2_bridge::PoseSource::Tf
            } else {
                aim_ros2_bridge::PoseSource::Odometry
            },
            pose_frame: "odom".into(),
            output: if k % 2 == 0 {
                aim_ros2_bridge::Output::CmdVel
            } else {
                aim_ros2_bridge::Output::GoalPose
            },
            max_linear_mps: ROS2_DEMO_LINEAR_MPS,
            max_angular_radps: ROS2_DEMO_ANGULAR_RADPS,
            rate_hz: 20.0,
            map: aim_ros2_bridge::MapExtent {
                origin_x_m: geometry.origin.x_m,
                origin_y_m: geometry.origin.y_m,
                width_m: f64::from(geometry.width) * geometry.resolution_m,
                height_m: f64::from(geometry.height) * geometry.resolution_m,
                resolution_m: geometry.resolution_m,
            },
            ..Default::default()
        };
        let settings = match toml::Value::try_from(&cfg)? {
            toml::Value::Table(t) => t,
            _ => anyhow::bail!("the ROS 2 backend settings are not a table"),
        };
        out.push(aim_agent::AgentProcessConfig {
            fleet: fleet.to_owned(),
            robot: format!("robot{k}"),
            transport,
            fleet_from_robot: aim_agent::FrameTransform {
                x_m: start.x_m,
                y_m: start.y_m,
                yaw_rad: start.yaw_rad,
            },
            backend: aim_agent::BackendSpec {
                kind: "ros2".into(),
                settings,
            },
        });
    }
    Ok(out)
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Auth {
    Tls,
    Usrpwd,
}

#[derive(Default)]
struct Observed {
    joint: Option<OccupancyGrid>,
    complete: bool,
    goals: BTreeMap<String, WorldPoint>,
    trajectories: BTreeMap<String, Vec<WorldPoint>>,
    topics: BTreeMap<String, (u64, u64)>,
    rejected_by_planner: u64,
    goal_overrides: u64,
    given_up_cells: u64,
    /// `PlannerStatus.fallback_decisions` of the last status.
    fallback_decisions: u64,
    steps: u64,
    rejected_here: u64,
    /// `PlannerStatus.coverage` of the first status that says complete.
    planner_coverage: Option<f64>,
}

fn transport_configs(kind: TransportKind) -> anyhow::Result<(TransportConfig, TransportConfig)> {
    let port = TransportConfig::free_loopback_port()?;
    let prefix = format!("aimdemo{}_", std::process::id());
    let (mut listen, mut connect) = TransportConfig::loopback_pair(kind, port, &prefix);
    for cfg in [&mut listen, &mut connect] {
        cfg.iceoryx2.max_publishers = 8;
    }
    Ok((listen, connect))
}

/// The secured demo's fleet in `dir`: a fresh CA and the identities of the
/// planner, the sim (speaking for `robots`) and the observer (an operator),
/// each with a certificate and a password; their files in that order.
fn demo_fleet(
    dir: &std::path::Path,
    fleet: &str,
    robots: &[String],
    kind: TransportKind,
) -> anyhow::Result<[crate::certs::CertFiles; 3]> {
    if !matches!(kind, TransportKind::Zenoh | TransportKind::ZenohShm) {
        anyhow::bail!("--secure needs a Zenoh transport (iceoryx2 is same-host shared memory)");
    }
    crate::certs::init(dir, fleet, "planner")?;
    let hosts = ["localhost".to_owned(), "127.0.0.1".to_owned()];
    Ok([
        crate::certs::issue(dir, "planner", &hosts)?,
        crate::certs::add_robots(dir, robots, "sim", true, &hosts)?,
        crate::certs::add_member(dir, crate::certs::Role::Operator, "operator", &hosts)?,
    ])
}

/// Secures the demo's loopback configs (planner listening, sim, observer):
/// a fresh fleet CA in `dir`, a certificate each (planner, the sim speaking
/// for `robots`, the observer as an operator), `quic/` endpoints and the
/// fleet's access control.
fn secure(
    dir: &std::path::Path,
    fleet: &str,
    robots: &[String],
    [planner, sim, observer]: [&mut TransportConfig; 3],
) -> anyhow::Result<()> {
    let identities = demo_fleet(dir, fleet, robots, planner.kind)?;
    let quic = |e: &String| e.replacen("tcp/", "quic/", 1);
    for (cfg, files) in [planner, sim, observer].into_iter().zip(identities) {
        cfg.zenoh.listen = cfg.zenoh.listen.iter().map(quic).collect();
        if cfg.zenoh.listen.is_empty() {
            // Peers reach each other directly, over mutual TLS in QUIC on
            // loopback only.
            cfg.zenoh.listen = vec!["quic/127.0.0.1:0".into()];
        }
        cfg.zenoh.connect = cfg.zenoh.connect.iter().map(quic).collect();
        cfg.zenoh.tls = Some(aim_transport::TlsFiles {
            ca: files.ca,
            cert: files.cert,
            key: files.key,
            verify_name_on_connect: true,
        });
        cfg.zenoh.access_control_file = Some(dir.join("acl.json5"));
    }
    Ok(())
}

/// The user/password variant: a fresh fleet in `dir` (identities as for
/// TLS), an `aim router` config listening on loopback with the fleet's
/// password dictionary and access control, and planner, sim and observer
/// turned into its clients, each with its user and password file.
fn secure_usrpwd(
    dir: &std::path::Path,
    fleet: &str,
    robots: &[String],
    [planner, sim, observer]: [&mut TransportConfig; 3],
) -> anyhow::Result<crate::services::RouterProcessConfig> {
    demo_fleet(dir, fleet, robots, planner.kind)?;
    let hosts = ["localhost".to_owned(), "127.0.0.1".to_owned()];
    crate::certs::add_member(dir, crate::certs::Role::Router, "router", &hosts)?;
    let endpoint = format!("tcp/127.0.0.1:{}", TransportConfig::free_loopback_port()?);
    let mut router = TransportConfig {
        kind: planner.kind,
        ..TransportConfig::default()
    };
    router.zenoh.mode = Some(aim_transport::ZenohMode::Router);
    router.zenoh.listen = vec![endpoint.clone()];
    router.zenoh.access_control_file = Some(dir.join("acl.json5"));
    router.zenoh.usrpwd = Some(aim_transport::UserPassword {
        dictionary_file: Some(dir.join("passwords.txt")),
        ..Default::default()
    });
    for (cfg, user) in [(planner, "planner"), (sim, "sim"), (observer, "operator")] {
        cfg.zenoh.mode = Some(aim_transport::ZenohMode::Client);
        cfg.zenoh.connect = vec![endpoint.clone()];
        cfg.zenoh.listen = Vec::new();
        cfg.zenoh.retry_connect = true;
        cfg.zenoh.usrpwd = Some(aim_transport::UserPassword {
            user: Some(user.to_owned()),
            password_file: Some(dir.join(format!("{user}.password"))),
            dictionary_file: None,
        });
    }
    Ok(crate::services::RouterProcessConfig { transport: router })
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let fleet = "demo".to_owned();
    let keys = FleetKeys::new(RobotId::new(fleet.clone())?);
    let (mut listen, mut connect) = transport_configs(args.transport)?;
    // The demo's iceoryx2 prefix is its own: declared before the children
    // and the observer, it drops after them and takes the prefix's files
    // off the host.
    #[cfg(feature = "iceoryx2")]
    let _prefix = (args.transport == TransportKind::Iceoryx2)
        .then(|| aim_transport::Iceoryx2PrivatePrefix::new(&listen.iceoryx2));
    let world_spec = WorldSpec {
        map: args.map.clone(),
        size_class: args.size_class,
        world_seed: args.seed,
    };
    let world = world_spec.load()?;
    let starts = world.sample_starts(args.robots, args.seed)?;
    let (explorable, explorable_cells) = world.explorable(&starts);

    let ros2_robots = args.robot_interface == RobotInterface::Ros2;
    if ros2_robots && (args.secure || args.transport == TransportKind::Iceoryx2) {
        anyhow::bail!(
            "--robot-interface ros2 runs over plain Zenoh (not with --secure or iceoryx2)"
        );
    }
    let mut bridge = BridgeConfig {
        robots: args.robots,
        rate_hz: args.rate_hz,
        seed: args.seed,
        ..Default::default()
    };
    if ros2_robots {
        bridge.interface = aim_sim_bridge::SimInterface::Ros2;
        bridge.ros2.nav_linear_mps = ROS2_DEMO_LINEAR_MPS;
        bridge.ros2.nav_angular_radps = ROS2_DEMO_ANGULAR_RADPS;
    }
    // The demo's own observer session.
    let mut observer = connect.clone();
    let mut router_cfg = None;
    if args.secure {
        let robots: Vec<String> = bridge.robot_ids()?.iter().map(|r| r.to_string()).collect();
        let dir = std::path::absolute(args.out.join("certs"))?;
        let _ = std::fs::remove_dir_all(&dir);
        let configs = [&mut listen, &mut connect, &mut observer];
        match args.auth {
            Auth::Tls => secure(&dir, &fleet, &robots, configs)?,
            Auth::Usrpwd => router_cfg = Some(secure_usrpwd(&dir, &fleet, &robots, configs)?),
        }
    }
    let planner_cfg = aim_server::PlannerProcessConfig {
        fleet: fleet.clone(),
        transport: listen,
        planner: aim_server::ServiceConfig {
            planner: args.planner.clone(),
            model: match &args.model {
                Some(m) => std::path::absolute(m)?.display().to_string(),
                None => String::new(),
            },
            predictor: match &args.predictor {
                Some(p) => std::path::absolute(p)?.display().to_string(),
                None => String::new(),
            },
            ros2: aim_server::Ros2Output {
                enabled: args.ros2,
                ..Default::default()
            },
            // The planner reports SPEC coverage in its status.
            ground_truth: Some(WorldSpec {
                map: match &world_spec.map {
                    Some(m) => Some(std::path::absolute(m)?),
                    None => None,
                },
                ..world_spec.clone()
            }),
            record: match &args.record {
                Some(r) => Some(std::path::absolute(r)?),
                None => None,
            },
            ..Default::default()
        },
        viewer: aim_server::ViewerConfig {
            listen: args.view.then(|| format!("127.0.0.1:{}", args.view_port)),
        },
    };
    if args.view && cfg!(not(feature = "observe")) {
        anyhow::bail!("--view needs the `observe` feature (this is a slim build)");
    }
    if let Some(r) = &args.record {
        if r.exists() {
            anyhow::bail!("{} already exists; record into a new file", r.display());
        }
    }
    // ROS 2 robots live on a network of their own (as a robot's rmw_zenoh
    // router would), which their agents join besides the fleet's.
    let mut sim_transport = connect.clone();
    let mut agents = Vec::new();
    if ros2_robots {
        let endpoint = format!("tcp/127.0.0.1:{}", TransportConfig::free_loopback_port()?);
        sim_transport.zenoh.connect.clear();
        sim_transport.zenoh.listen = vec![endpoint.clone()];
        agents = ros2_agents(&fleet, &connect, &endpoint, world.truth.geometry(), &starts)?;
    }
    let sim_cfg = SimProcessConfig {
        fleet: fleet.clone(),
        transport: sim_transport,
        world: world_spec,
        sim: bridge,
    };
    let planner_path = args.out.join("planner.toml");
    let sim_path = args.out.join("sim.toml");
    std::fs::write(&planner_path, toml::to_string(&planner_cfg)?)?;
    std::fs::write(&sim_path, toml::to_string(&sim_cfg)?)?;
    let exe = std::env::current_exe()?;
    let mut router = match &router_cfg {
        Some(cfg) => {
            let path = args.out.join("router.toml");
            std::fs::write(&path, toml::to_string(cfg)?)?;
            let mut cmd = Command::new(&exe);
            cmd.arg("router").arg("--config").arg(&path);
            Some(ChildGuard::spawn(
                cmd,
                "aim router",
                &args.out.join("router.log"),
            )?)
        }
        None => None,
    };
    let mut planner_cmd = Command::new(&exe);
    planner_cmd
        .arg("planner")
        .arg("--config")
        .arg(&planner_path);
    let mut planner = ChildGuard::spawn(planner_cmd, "aim planner", &args.out.join("planner.log"))?;
    let mut sim_cmd = Command::new(&exe);
    sim_cmd.arg("sim").arg("--config").arg(&sim_path);
    let mut sim = ChildGuard::spawn(sim_cmd, "aim sim", &args.out.join("sim.log"))?;
    let mut agent_procs = Vec::new();
    for a in &agents {
        let path = args.out.join(format!("agent-{}.toml", a.robot));
        std::fs::write(&path, toml::to_string(a)?)?;
        let mut cmd = Command::new(&exe);
        cmd.arg("agent").arg("--config").arg(&path);
        agent_procs.push(ChildGuard::spawn(
            cmd,
            &format!("aim agent ({})", a.robot),
            &args.out.join(format!("agent-{}.log", a.robot)),
        )?);
    }

    if args.view {
        println!(
            "live view: open Foxglove (app or desktop), \"Open connection\", Foxglove WebSocket, ws://127.0.0.1:{port}\n  or {}\n  layout: deploy/foxglove-layout.json\n  steer: aim ctl --config {} pause|resume|home|status",
            crate::demo::view_url(args.view_port),
            planner_path.display(),
            port = args.view_port
        );
    }
    // Watch as a third participant.
    let transport = aim_transport::open(&observer)?;
    let observed = Arc::new(Mutex::new(Observed::default()));
    let limits = WireLimits::default();
    let count = |o: &mut Observed, topic: &str, len: usize| {
        let e = o.topics.entry(topic.to_owned()).or_default();
        e.0 += 1;
        e.1 += len as u64;
    };
    let mut subs = Vec::new();
    let o = Arc::clone(&observed);
    subs.push(transport.subscribe(
        &keys.planner_map(),
        Box::new(move |s| {
            let Ok(mut o) = o.lock() else { return };
            count(&mut o, "planner/map", s.payload.len());
            match validate::joint_map_update(s.payload, &limits) {
                Ok(d) => {
                    let map = o
                        .joint
                        .get_or_insert_with(|| OccupancyGrid::unknown(d.geometry));
                    if *map.geometry() == d.geometry && map.write_patch(&d.patch).is_ok() {
                        return;
                    }
                    o.rejected_here += 1;
                }
                Err(_) => o.rejected_here += 1,
            }
        }),
    )?);
    let o = Arc::clone(&observed);
    subs.push(transport.subscribe(
        &keys.planner_goals(),
        Box::new(move |s| {
            let Ok(mut o) = o.lock() else { return };
            count(&mut o, "planner/goals", s.payload.len());
            match validate::goal_assignment(s.payload, &limits) {
                Ok(g) => {
                    o.complete |= g.complete;
                    for goal in g.goals {
                        o.goals.insert(goal.robot.to_string(), goal.target);
                    }
                }
                Err(_) => o.rejected_here += 1,
            }
        }),
    )?);
    let o = Arc::clone(&observed);
    subs.push(transport.subscribe(
        &keys.planner_status(),
        Box::new(move |s| {
            let Ok(mut o) = o.lock() else { return };
            count(&mut o, "planner/status", s.payload.len());
            if let Ok(st) = validate::planner_status(s.payload) {
                if st.complete && o.planner_coverage.is_none() {
                    o.planner_coverage = Some(st.coverage);
                }
                o.goal_overrides = st.goal_overrides;
                o.given_up_cells = st.given_up_cells;
                o.fallback_decisions = st.fallback_decisions;
                let counters = aim_server::WireCounters::from_wire(&st.counters);
                o.rejected_by_planner = counters.rejected_total();
                for (topic, &(msgs, bytes)) in &counters.received {
                    o.topics
                        .insert(format!("planner received {topic}"), (msgs, bytes));
                }
            }
        }),
    )?);
    let o = Arc::clone(&observed);
    subs.push(transport.subscribe(
        &keys.all_agent_poses(),
        Box::new(move |s| {
            let Ok(mut o) = o.lock() else { return };
            count(&mut o, "agent/*/pose", s.payload.len());
            if let Ok(p) = validate::pose(s.payload) {
                o.steps = o.steps.max(p.seq.saturating_sub(1));
                o.trajectories
                    .entry(p.robot.to_string())
                    .or_default()
                    .push(p.pose.position());
            }
        }),
    )?);

    let bar = indicatif::ProgressBar::new(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} demo [{elapsed_precise}] coverage {bar:40} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let start = Instant::now();
    let mut curve: Vec<(f64, f64)> = Vec::new();
    let coverage_of =
        |joint: &OccupancyGrid| aim_sim::map_coverage(&explorable, explorable_cells, joint);
    let mut coverage = 0.0;
    let mut complete = false;
    while start.elapsed() < Duration::from_secs(args.max_secs) {
        std::thread::sleep(Duration::from_millis(250));
        // Neither child exits on its own before the planner reports
        // completion: one that did has failed, and waiting is pointless.
        let router_running = router.as_mut().map_or(Ok(()), ChildGuard::check_running);
        let agents_running = agent_procs
            .iter_mut()
            .try_for_each(ChildGuard::check_running);
        if let Err(e) = router_running
            .and_then(|()| planner.check_running())
            .and_then(|()| sim.check_running())
            .and(agents_running)
        {
            bar.finish_and_clear();
            return Err(e);
        }
        let o = observed
            .lock()
            .map_err(|_| anyhow::anyhow!("observer lock poisoned"))?;
        if let Some(j) = &o.joint {
            coverage = coverage_of(j);
        }
        curve.push((start.elapsed().as_secs_f64(), coverage));
        bar.set_position((coverage * 1000.0) as u64);
        bar.set_message(format!("{:.1} %  steps {}", coverage * 100.0, o.steps));
        if o.complete {
            complete = true;
            break;
        }
    }
    if complete {
        // Let the last joint-map update in flight arrive before the final
        // figure, and the planner's status that says complete (one per
        // status period).
        std::thread::sleep(Duration::from_millis(300));
        let wait_status = Instant::now();
        while wait_status.elapsed() < Duration::from_secs(3)
            && observed
                .lock()
                .map_err(|_| anyhow::anyhow!("observer lock poisoned"))?
                .planner_coverage
                .is_none()
        {
            std::thread::sleep(Duration::from_millis(50));
        }
        let o = observed
            .lock()
            .map_err(|_| anyhow::anyhow!("observer lock poisoned"))?;
        if let Some(j) = &o.joint {
            coverage = coverage_of(j);
        }
    }
    bar.finish_and_clear();
    let wall_secs = start.elapsed().as_secs_f64();
    drop(subs);
    let o = observed
        .lock()
        .map_err(|_| anyhow::anyhow!("observer lock poisoned"))?;
    let mut scale_bar_m = None;
    if let Some(joint) = &o.joint {
        let mut canvas = Canvas::from_grid(joint, 2);
        for (k, (robot, t)) in o.trajectories.iter().enumerate() {
            canvas.polyline(t, robot_colour(k));
            if let Some(p) = t.last() {
                canvas.disc(*p, aim_sim::ROBOT_RADIUS_M, robot_colour(k));
            }
            if let Some(g) = o.goals.get(robot) {
                canvas.cross(*g, 6, robot_colour(k));
            }
        }
        // The explored part (known cells and a 1 m margin), with a scale bar.
        let mut canvas = match aim_mapping::render::region_of(joint, 1.0, |c| c.is_known()) {
            Some(r) => canvas.crop_to_cells(r),
            None => canvas,
        };
        scale_bar_m = canvas.scale_bar();
        canvas.save_png(&args.out.join("map.png"))?;
    }
    let title = format!(
        "Coverage, {} robots, {} on {}",
        args.robots, args.planner, world.name
    );
    let series = [Series {
        label: format!("{} over {}", args.planner, args.transport.name()),
        points: curve.clone(),
        colour: robot_colour(2),
    }];
    let plot = LinePlot {
        title: &title,
        x_label: "wall-clock time (s)",
        y_label: "coverage of the explorable free space (0-1)",
        series: &series,
        x_max: wall_secs.max(1.0),
        y_max: 1.0,
    };
    plot.canvas(800, 420)
        .save_png(&args.out.join("coverage.png"))?;
    std::fs::write(args.out.join("coverage.svg"), plot.svg())?;
    let topics: serde_json::Map<String, serde_json::Value> = o
        .topics
        .iter()
        .map(|(k, (m, b))| (k.clone(), serde_json::json!({"messages": m, "bytes": b})))
        .collect();
    let summary = serde_json::json!({
        "command": std::env::args().collect::<Vec<_>>().join(" "),
        "version": env!("CARGO_PKG_VERSION"),
        "commit": crate::cli::commit(),
        "seed": args.seed,
        "map_png_scale_bar_m": scale_bar_m,
        "transport": args.transport.name(),
        "secure": args.secure,
        "auth": args.secure.then_some(match args.auth {
            Auth::Tls => "tls",
            Auth::Usrpwd => "usrpwd",
        }),
        "planner": args.planner,
        "robots": args.robots,
        "map": world.name,
        "steps": o.steps,
        "coverage": coverage,
        "planner_coverage": o.planner_coverage,
        "complete": complete,
        "wall_secs": wall_secs,
        "topics": topics,
        "rejected": o.rejected_by_planner + o.rejected_here,
        "goal_overrides": o.goal_overrides,
        "given_up_cells": o.given_up_cells,
        "fallback_decisions": o.fallback_decisions,
    });
    std::fs::write(
        args.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    println!(
        "{} after {:.1} s: coverage {:.1} %, {} steps; wrote map.png, coverage.png, coverage.svg, summary.json to {}",
        if complete { "exploration complete" } else { "stopped" },
        wall_secs,
        coverage * 100.0,
        o.steps,
        args.out.display()
    );
    if let Some(r) = &args.record {
        println!("recording: {} (aim replay --summary {0})", r.display());
    }
    if args.view {
        drop(o);
        println!("the live view stays up until Ctrl-C");
        crate::services::wait_for_stop(&*crate::services::stop_on_signal()?);
    }
    Ok(())
}

/// The Foxglove app's URL of a live view on this host's `port`.
pub fn view_url(port: u16) -> String {
    format!(
        "https://app.foxglove.dev/~/view?ds=foxglove-websocket&ds.url=ws%3A%2F%2F127.0.0.1%3A{port}"
    )
}
