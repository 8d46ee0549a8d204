//! A decision that takes long does not hold up the planner service: the
//! service (in this process, on a real Zenoh session) decides with a planner
//! that blocks until the test lets it go, for a real `aim sim` fleet. While
//! the decision is out, the status keeps coming on its period and `aim ctl`
//! is answered; a pause overtakes the decision, so its goals are never
//! published; after the resume the robots get goals again.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Condvar, Mutex};
use std::time::Duration;

use aim_planners::{
    Classical, Decision, Planner, PlannerConfig, PlannerError, PlannerFactory, PlannerView,
};
use aim_proto::keys::FleetKeys;
use aim_proto::{pb, RobotId};
use aim_tests::TestNet;
use aim_transport::TransportKind;
use prost::Message;

const FLEET: &str = "slowdecide";

/// Closed: every decision waits in `decide` until it opens.
#[derive(Default)]
struct Gate {
    open: Mutex<bool>,
    opened: Condvar,
}

impl Gate {
    fn open(&self) {
        *self.open.lock().expect("lock") = true;
        self.opened.notify_all();
    }

    fn pass(&self) {
        let mut open = self.open.lock().expect("lock");
        while !*open {
            open = self.opened.wait(open).expect("lock");
        }
    }
}

/// Nearest-frontier goals once the gate lets the decision through; says
/// when a decision has begun.
struct Gated {
    inner: Box<dyn Planner>,
    gate: Arc<Gate>,
    began: mpsc::Sender<()>,
}

impl Planner for Gated {
    fn name(&self) -> &str {
        "gated"
    }
    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        let _ = self.began.send(());
        self.gate.pass();
        self.inner.decide(view)
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
}

struct GatedFactory {
    gate: Arc<Gate>,
    began: Mutex<mpsc::Sender<()>>,
}

impl PlannerFactory for GatedFactory {
    fn names(&self) -> Vec<String> {
        vec!["gated".into()]
    }
    fn create(&self, name: &str, config: PlannerConfig) -> Result<Box<dyn Planner>, PlannerError> {
        if name != "gated" {
            return Err(PlannerError::UnknownPlanner(name.into()));
        }
        Ok(Box::new(Gated {
            inner: Classical.create("nearest", config)?,
            gate: Arc::clone(&self.gate),
            began: self.began.lock().expect("lock").clone(),
        }))
    }
}

#[derive(Default)]
struct Heard {
    statuses: u64,
    state: i32,
    /// Goal sets with at least one goal, and every goal set, in order.
    with_goals: u64,
    sets: Vec<pb::GoalAssignment>,
}

fn ctl(net: &TestNet, args: &[&str]) -> (bool, String) {
    net.ctl(env!("CARGO_BIN_EXE_aim"), FLEET, args)
}

fn wait(heard: &Mutex<Heard>, secs: u64, what: &str, done: impl Fn(&Heard) -> bool) {
    aim_tests::wait_until(heard, secs, what, done)
}

#[test]
fn a_decision_that_takes_long_leaves_the_service_answering() {
    let net = TestNet::new(TransportKind::Zenoh);
    let (listen, connect) = net.configs();

    // The observer: status and goal sets.
    let observer = aim_transport::open(&connect).expect("observer session");
    let heard = Arc::new(Mutex::new(Heard::default()));
    let h = Arc::clone(&heard);
    let _status = observer
        .subscribe(
            &format!("aim/{FLEET}/planner/status"),
            Box::new(move |s| {
                if let Ok(st) = pb::PlannerStatus::decode(s.payload) {
                    let mut h = h.lock().expect("lock");
                    h.statuses += 1;
                    h.state = st.state;
                }
            }),
        )
        .expect("status");
    let h = Arc::clone(&heard);
    let _goals = observer
        .subscribe(
            &format!("aim/{FLEET}/planner/goals"),
            Box::new(move |s| {
                if let Ok(g) = pb::GoalAssignment::decode(s.payload) {
                    let mut h = h.lock().expect("lock");
                    if !g.goals.is_empty() {
                        h.with_goals += 1;
                    }
                    h.sets.push(g);
                }
            }),
        )
        .expect("goals");

    // The service, in this process, with the gated planner.
    let gate = Arc::new(Gate::default());
    let (began_tx, began) = mpsc::channel();
    let stop = Arc::new(AtomicBool::new(false));
    let service = {
        let gate = Arc::clone(&gate);
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            let transport = aim_transport::open(&listen).expect("service session");
            let keys = FleetKeys::new(RobotId::new(FLEET).expect("fleet id"));
            let cfg = aim_server::ServiceConfig {
                planner: "gated".into(),
                cycle_ms: 200,
                status_period_ms: 200,
                ..aim_server::ServiceConfig::default()
            };
            let factory = GatedFactory {
                gate,
                began: Mutex::new(began_tx),
            };
            aim_server::run(transport, &keys, &cfg, &factory, &stop)
        })
    };

    let _sim = net.spawn_aim(
        env!("CARGO_BIN_EXE_aim"),
        "sim",
        "sim",
        &format!(
            "fleet = \"{FLEET}\"\n{}[world]\nsize_class = \"small\"\nworld_seed = 3\n[sim]\nrobots = 2\nrate_hz = 30.0\nseed = 1\n",
            net.transport_section(false)
        ),
    );

    // The first decision is out, held at the gate.
    began
        .recv_timeout(Duration::from_secs(60))
        .expect("a first decision within 60 s");
    let before = heard.lock().expect("lock").statuses;
    wait(&heard, 30, "five statuses with the decision out", |h| {
        h.statuses >= before + 5
    });
    let (ok, out) = ctl(&net, &["status"]);
    assert!(ok && out.contains("state RUNNING"), "{out}");
    assert_eq!(
        heard.lock().expect("lock").with_goals,
        0,
        "no goals before the first decision is back"
    );

    // A pause overtakes the decision out: the robots hold, and its goals
    // are dropped when it comes back.
    let (ok, out) = ctl(&net, &["pause"]);
    assert!(ok && out.contains("state PAUSED"), "{out}");
    let paused_at = heard.lock().expect("lock").sets.len();
    wait(&heard, 30, "a hold while paused", |h| {
        h.sets[paused_at..].iter().any(|g| !g.hold.is_empty())
    });
    gate.open();
    // The paused service starts no decision, so the next one to begin is
    // the first after the resume.
    let held = heard.lock().expect("lock").sets.len();
    wait(&heard, 30, "three more holds after the gate opened", |h| {
        h.sets.len() >= held + 3
    });
    {
        let h = heard.lock().expect("lock");
        assert_eq!(
            h.with_goals, 0,
            "the overtaken decision's goals were published"
        );
        assert_eq!(h.state, pb::PlannerState::Paused as i32);
    }
    assert!(
        began.try_recv().is_err(),
        "a decision began while the service was paused"
    );

    let (ok, out) = ctl(&net, &["resume"]);
    assert!(ok && out.contains("state RUNNING"), "{out}");
    began
        .recv_timeout(Duration::from_secs(30))
        .expect("a decision after the resume");
    wait(&heard, 30, "goals after the resume", |h| h.with_goals >= 3);

    stop.store(true, Ordering::Relaxed);
    let report = service
        .join()
        .expect("the service thread")
        .expect("the service ran");
    assert!(report.decisions > 0);
    assert_eq!(report.counters.rejected_total(), 0);
}
