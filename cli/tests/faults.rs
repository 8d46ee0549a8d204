//! Process topologies and faults with real processes, over Zenoh on loopback
//! and over iceoryx2: agents as separate `aim agent` processes, an agent
//! process killed with SIGKILL mid-run, and the planner killed and restarted
//! mid-run.

use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_proto::validate::{self, WireLimits};
use aim_tests::{Proc, TestNet};
use aim_transport::TransportKind;

struct Fleet {
    dir: tempfile::TempDir,
    net: TestNet,
    /// Planner, sims and agents are clients of an `aim router` on this port.
    router: Option<u16>,
}

impl Fleet {
    fn new(name: &str, kind: TransportKind) -> Self {
        let dir = tempfile::Builder::new()
            .prefix(&format!("aim-faults-{name}-{}-", kind.name()))
            .tempdir()
            .expect("temp dir");
        Self {
            dir,
            net: TestNet::new(kind),
            router: None,
        }
    }

    /// A fleet around `aim router` (Zenoh, clients only).
    fn with_router(name: &str) -> Self {
        let mut f = Self::new(name, TransportKind::Zenoh);
        f.router = Some(f.net.port);
        f
    }

    fn transport(&self, listen: bool) -> String {
        match self.router {
            Some(port) => client_section(port),
            None => format!("{}\n", self.net.transport_section(listen)),
        }
    }

    /// `aim router` listening on the fleet's port.
    fn router(&self) -> Proc {
        let port = self.router.expect("a router fleet");
        let path = self.dir.path().join("router.toml");
        let text = format!(
            "[transport]\nkind = \"zenoh\"\n[transport.zenoh]\nmode = \"router\"\nlisten = [\"tcp/127.0.0.1:{port}\"]\n"
        );
        std::fs::write(&path, text).expect("write");
        Proc::spawn(
            "router",
            Command::new(env!("CARGO_BIN_EXE_aim"))
                .args(["router", "--config"])
                .arg(&path)
                .env("AIM_LOG", "warn"),
        )
        .expect("router")
    }
}

/// `[transport]` of a Zenoh client of the router (or listening peer) on
/// `port`: it connects there and nowhere else.
fn client_section(port: u16) -> String {
    format!(
        "[transport]\n{}",
        client_body(port).replace("[zenoh]", "[transport.zenoh]")
    )
}

/// The same as a transport config's own TOML.
fn client_body(port: u16) -> String {
    format!("kind = \"zenoh\"\n[zenoh]\nmode = \"client\"\nconnect = [\"tcp/127.0.0.1:{port}\"]\n")
}

impl Fleet {
    fn planner(&self) -> Proc {
        self.planner_with("")
    }

    /// The planner with extra `[planner]` keys.
    fn planner_with(&self, planner_keys: &str) -> Proc {
        let path = self.dir.path().join("planner.toml");
        let text = format!(
            "fleet = \"faults\"\n{}[planner]\nplanner = \"hungarian\"\ncycle_ms = 300\n{planner_keys}",
            self.transport(true)
        );
        std::fs::write(&path, text).expect("write");
        Proc::spawn(
            "planner",
            Command::new(env!("CARGO_BIN_EXE_aim"))
                .args(["planner", "--config"])
                .arg(&path)
                .env("AIM_LOG", "warn"),
        )
        .expect("planner")
    }

    fn sim(&self, prefix: &str, robots: usize, seed: u64) -> Proc {
        self.sim_on(prefix, robots, seed, &self.transport(false))
    }

    /// An `aim sim` with the `[transport]` section `transport`.
    fn sim_on(&self, prefix: &str, robots: usize, seed: u64, transport: &str) -> Proc {
        let path = self.dir.path().join(format!("sim-{prefix}.toml"));
        let text = format!(
            "fleet = \"faults\"\n{transport}[world]\nsize_class = \"medium\"\nworld_seed = 4\n[sim]\nrobots = {robots}\nrate_hz = 40.0\nseed = {seed}\nrobot_prefix = \"{prefix}\"\n"
        );
        std::fs::write(&path, text).expect("write");
        Proc::spawn(
            prefix,
            Command::new(env!("CARGO_BIN_EXE_aim"))
                .args(["sim", "--config"])
                .arg(&path)
                .env("AIM_LOG", "warn"),
        )
        .expect("sim")
    }
}

/// (complete seen, robots of the last assignment, assignments seen, every
/// robot ever assigned)
type WatchState = (bool, Vec<String>, u64, std::collections::BTreeSet<String>);

impl Fleet {
    /// One `aim agent` process (a simulated robot) with its own id.
    fn agent(&self, robot: &str, seed: u64) -> Proc {
        self.agent_on(robot, seed, &self.transport(false))
    }

    /// One `aim agent` process with the `[transport]` section `transport`.
    fn agent_on(&self, robot: &str, seed: u64, transport: &str) -> Proc {
        let path = self.dir.path().join(format!("agent-{robot}.toml"));
        let text = format!(
            "fleet = \"faults\"\nrobot = \"{robot}\"\n{transport}[backend]\nkind = \"sim\"\n[backend.world]\nsize_class = \"medium\"\nworld_seed = 4\n[backend.sim]\nrate_hz = 40.0\nseed = {seed}\n"
        );
        std::fs::write(&path, text).expect("write");
        Proc::spawn(
            robot,
            Command::new(env!("CARGO_BIN_EXE_aim"))
                .args(["agent", "--config"])
                .arg(&path)
                .env("AIM_LOG", "warn"),
        )
        .expect("agent")
    }
}

/// Watches goal assignments over a real Zenoh session.
struct Watcher {
    _transport: Arc<dyn aim_transport::Transport>,
    _sub: Box<dyn aim_transport::Subscription>,
    state: Arc<Mutex<WatchState>>,
}

impl Watcher {
    fn new(net: &TestNet) -> Self {
        Self::on(&net.connector_toml())
    }

    /// A watcher whose transport is the `[transport]` body `toml`.
    fn on(toml: &str) -> Self {
        let cfg: aim_transport::TransportConfig = toml::from_str(toml).expect("transport config");
        // A client waits for the process it connects to (`retry_connect`).
        let transport = aim_transport::open(&cfg).expect("watcher session");
        let state: Arc<Mutex<WatchState>> =
            Arc::new(Mutex::new((false, Vec::new(), 0, Default::default())));
        let s = Arc::clone(&state);
        let sub = transport
            .subscribe(
                "aim/faults/planner/goals",
                Box::new(move |m| {
                    if let Ok(g) = validate::goal_assignment(m.payload, &WireLimits::default()) {
                        if let Ok(mut s) = s.lock() {
                            s.0 |= g.complete;
                            s.1 = g.goals.iter().map(|g| g.robot.to_string()).collect();
                            s.2 += 1;
                            let robots = s.1.clone();
                            s.3.extend(robots);
                        }
                    }
                }),
            )
            .expect("subscribe");
        Self {
            _transport: transport,
            _sub: sub,
            state,
        }
    }

    fn wait(&self, timeout: Duration, what: &str, pred: impl Fn(&WatchState) -> bool) {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(s) = self.state.lock() {
                if pred(&s) {
                    return;
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!(
            "timed out waiting for {what}: {:?}",
            self.state.lock().map(|s| s.clone())
        );
    }
}

fn a_killed_agent_is_dropped_and_the_rest_complete_the_map(kind: TransportKind) {
    let fleet = Fleet::new("agent", kind);
    let _planner = fleet.planner();
    let watcher = Watcher::new(&fleet.net);
    let _a = fleet.sim("a", 2, 1);
    let mut b = fleet.sim("b", 1, 2);
    watcher.wait(Duration::from_secs(60), "three robots assigned", |s| {
        s.1.len() == 3
    });
    b.kill9();
    watcher.wait(Duration::from_secs(30), "the killed robot dropped", |s| {
        s.1.len() == 2 && s.1.iter().all(|r| r.starts_with('a'))
    });
    watcher.wait(Duration::from_secs(240), "exploration complete", |s| s.0);
}

fn agents_keep_going_while_the_planner_restarts(kind: TransportKind) {
    let fleet = Fleet::new("planner", kind);
    let mut planner = fleet.planner();
    let watcher = Watcher::new(&fleet.net);
    let _sim = fleet.sim("r", 3, 3);
    watcher.wait(Duration::from_secs(60), "first decisions", |s| s.2 >= 3);
    planner.kill9();
    std::thread::sleep(Duration::from_secs(2));
    let _planner2 = fleet.planner();
    watcher.wait(
        Duration::from_secs(240),
        "exploration complete after the restart",
        |s| s.0,
    );
}

/// The router of a fleet dies (SIGKILL) mid-run and comes back on the same
/// address: the planner and the sim, both its clients, reconnect and the run
/// completes (agents resend full frames, so the planner's map is whole).
#[test]
fn a_killed_router_restarts_and_the_run_completes() {
    let fleet = Fleet::with_router("router");
    // Clients start before their router and wait for it.
    let _planner = fleet.planner();
    std::thread::sleep(Duration::from_secs(1));
    let mut router = fleet.router();
    let watcher = Watcher::on(&client_body(fleet.router.expect("router")));
    let _sim = fleet.sim("r", 3, 5);
    watcher.wait(Duration::from_secs(60), "first decisions", |s| s.2 >= 3);
    router.kill9();
    std::thread::sleep(Duration::from_secs(2));
    let before = watcher.state.lock().map(|s| s.2).unwrap_or(0);
    let _router2 = fleet.router();
    watcher.wait(
        Duration::from_secs(60),
        "decisions after the restart",
        |s| s.2 > before + 3,
    );
    watcher.wait(
        Duration::from_secs(240),
        "exploration complete after the router restart",
        |s| s.0,
    );
}

/// One robot loses its link to the planner for 10 s (a proxy cuts its TCP
/// connection and refuses new ones): the planner drops it and reassigns the
/// other, the robot keeps its last goal, and when the link heals it rejoins,
/// is assigned again, and the run completes.
#[test]
fn a_partitioned_robot_rejoins_and_the_run_completes() {
    let fleet = Fleet::new("partition", TransportKind::Zenoh);
    let _planner = fleet.planner();
    let proxy = aim_tests::TcpProxy::start(fleet.net.port).expect("proxy");
    let watcher = Watcher::on(&client_body(fleet.net.port));
    let _steady = fleet.agent_on("steady", 1, &client_section(fleet.net.port));
    let _cut = fleet.agent_on("cut", 2, &client_section(proxy.port));
    watcher.wait(Duration::from_secs(60), "both robots assigned", |s| {
        s.1.len() == 2
    });
    let cut_at = Instant::now();
    proxy.partition();
    watcher.wait(
        Duration::from_secs(9),
        "the planner reassigns without the cut robot",
        |s| s.1 == ["steady"],
    );
    std::thread::sleep(Duration::from_secs(10).saturating_sub(cut_at.elapsed()));
    proxy.heal();
    watcher.wait(Duration::from_secs(60), "the cut robot rejoins", |s| {
        s.1.len() == 2
    });
    watcher.wait(Duration::from_secs(240), "exploration complete", |s| s.0);
}

/// Every byte between the simulated robots and the planner waits 50 ms and
/// shares 300 kB/s per direction: the run still completes.
#[test]
fn latency_and_a_bandwidth_cap_still_complete() {
    let fleet = Fleet::new("slow", TransportKind::Zenoh);
    let _planner = fleet.planner();
    let proxy = aim_tests::TcpProxy::start(fleet.net.port).expect("proxy");
    proxy.set_delay(Duration::from_millis(50));
    proxy.set_rate(300_000);
    let watcher = Watcher::on(&client_body(fleet.net.port));
    let _sim = fleet.sim_on("s", 3, 7, &client_section(proxy.port));
    watcher.wait(
        Duration::from_secs(240),
        "exploration complete over a slow link",
        |s| s.0,
    );
    assert!(
        proxy.forwarded() > 10_000,
        "the sim's traffic went through the proxy"
    );
}

#[test]
fn separate_agent_processes_explore_together() {
    let fleet = Fleet::new("agents", TransportKind::Zenoh);
    let _planner = fleet.planner();
    let watcher = Watcher::new(&fleet.net);
    let _a = fleet.agent("left", 1);
    let _b = fleet.agent("right", 2);
    watcher.wait(Duration::from_secs(60), "both agents assigned", |s| {
        s.1.len() == 2
    });
    watcher.wait(Duration::from_secs(240), "exploration complete", |s| s.0);
}

/// The robot-table attack: poses for 520 made-up robot ids without
/// liveliness tokens, sent over a real Zenoh session while a real agent
/// joins a planner with room for 4 robots. Before, the made-up ids took the
/// slots and the real robot was refused (`too_many_robots`) for good; now only
/// a robot that holds a token can take a slot, and pending ids never get
/// goals.
#[test]
fn tokenless_robot_ids_cannot_lock_a_real_robot_out() {
    let fleet = Fleet::new("flood", TransportKind::Zenoh);
    let _planner = fleet.planner_with("max_robots = 4\n");
    let watcher = Watcher::new(&fleet.net);
    let cfg: aim_transport::TransportConfig =
        toml::from_str(&fleet.net.connector_toml()).expect("transport config");
    let attacker = aim_transport::open(&cfg).expect("attacker session");
    let keys = aim_proto::keys::FleetKeys::new(aim_proto::RobotId::new("faults").expect("id"));
    let fakes: Vec<_> = (0..520)
        .map(|k| aim_proto::RobotId::new(format!("intruder{k}")).expect("id"))
        .collect();
    let publishers: Vec<_> = fakes
        .iter()
        .map(|id| attacker.publisher(&keys.agent_pose(id)).expect("publisher"))
        .collect();
    let flood = |seq: u64| {
        for (id, p) in fakes.iter().zip(&publishers) {
            let msg =
                aim_proto::encode::robot_pose(id, seq, 0, aim_mapping::Pose2::new(1.0, 1.0, 0.0));
            p.put(&prost::Message::encode_to_vec(&msg)).expect("put");
        }
    };
    // The planner hears the flood first ...
    for seq in 1..=3 {
        flood(seq);
        std::thread::sleep(Duration::from_millis(200));
    }
    // ... and keeps hearing it while the real robot joins.
    let _agent = fleet.agent("real", 1);
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut seq = 4;
    while Instant::now() < deadline {
        flood(seq);
        seq += 1;
        std::thread::sleep(Duration::from_millis(200));
        if watcher.state.lock().is_ok_and(|s| s.1 == ["real"]) {
            break;
        }
    }
    watcher.wait(
        Duration::from_secs(5),
        "goals for the real robot only",
        |s| s.1 == ["real"] && s.3.iter().all(|r| r == "real"),
    );
}

#[test]
fn zenoh_a_killed_agent_is_dropped_and_the_rest_complete_the_map() {
    a_killed_agent_is_dropped_and_the_rest_complete_the_map(TransportKind::Zenoh);
}

#[test]
fn iceoryx2_a_killed_agent_is_dropped_and_the_rest_complete_the_map() {
    a_killed_agent_is_dropped_and_the_rest_complete_the_map(TransportKind::Iceoryx2);
}

#[test]
fn zenoh_agents_keep_going_while_the_planner_restarts() {
    agents_keep_going_while_the_planner_restarts(TransportKind::Zenoh);
}

#[test]
fn iceoryx2_agents_keep_going_while_the_planner_restarts() {
    agents_keep_going_while_the_planner_restarts(TransportKind::Iceoryx2);
}
