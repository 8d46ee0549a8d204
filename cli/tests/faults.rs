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
        }
    }

    fn transport(&self, listen: bool) -> String {
        format!("{}\n", self.net.transport_section(listen))
    }

    fn planner(&self) -> Proc {
        let path = self.dir.path().join("planner.toml");
        let text = format!(
            "fleet = \"faults\"\n{}[planner]\nplanner = \"hungarian\"\ncycle_ms = 300\n",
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
        let path = self.dir.path().join(format!("sim-{prefix}.toml"));
        let text = format!(
            "fleet = \"faults\"\n{}[world]\nsize_class = \"medium\"\nworld_seed = 4\n[sim]\nrobots = {robots}\nrate_hz = 40.0\nseed = {seed}\nrobot_prefix = \"{prefix}\"\n",
            self.transport(false)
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

/// (complete seen, robots of the last assignment, assignments seen)
type WatchState = (bool, Vec<String>, u64);

impl Fleet {
    /// One `aim agent` process (a simulated robot) with its own id.
    fn agent(&self, robot: &str, seed: u64) -> Proc {
        let path = self.dir.path().join(format!("agent-{robot}.toml"));
        let text = format!(
            "fleet = \"faults\"\nrobot = \"{robot}\"\n{}[backend]\nkind = \"sim\"\n[backend.world]\nsize_class = \"medium\"\nworld_seed = 4\n[backend.sim]\nrate_hz = 40.0\nseed = {seed}\n",
            self.transport(false)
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
        let cfg: aim_transport::TransportConfig =
            toml::from_str(&net.connector_toml()).expect("transport config");
        let transport = aim_transport::open(&cfg).expect("session");
        let state = Arc::new(Mutex::new((false, Vec::new(), 0)));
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
