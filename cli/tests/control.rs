//! Operator control with real processes: `aim planner` and `aim sim` (three
//! robots) over Zenoh, steered by `aim ctl`. Pause mid-run: no robot moves
//! more than its stopping distance for 5 s; resume: the exploration
//! completes; return home: the run is DONE with every robot within 0.5 m of
//! its start. Commands that cannot apply are refused with the reason.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use aim_proto::pb;
use aim_tests::TestNet;
use aim_transport::TransportKind;
use prost::Message;

const FLEET: &str = "ctl";
/// One step of the simulated robot (0.25 m) and a margin.
const STOPPING_DISTANCE_M: f64 = 0.3;

#[derive(Default)]
struct Heard {
    last: BTreeMap<String, (f64, f64)>,
    goal_sets: u64,
    complete: bool,
    state: i32,
}

fn ctl(net: &TestNet, args: &[&str]) -> (bool, String) {
    net.ctl(env!("CARGO_BIN_EXE_aim"), FLEET, args)
}

fn wait(heard: &Mutex<Heard>, secs: u64, what: &str, done: impl Fn(&Heard) -> bool) {
    aim_tests::wait_until(heard, secs, what, done)
}

#[test]
fn pause_resume_complete_and_return_home() {
    let net = TestNet::new(TransportKind::Zenoh);
    let cfg: aim_transport::TransportConfig =
        toml::from_str(&net.connector_toml()).expect("transport");
    let session = aim_transport::open(&cfg).expect("session");
    let heard = Arc::new(Mutex::new(Heard::default()));
    let h = Arc::clone(&heard);
    let _poses = session
        .subscribe(
            &format!("aim/{FLEET}/agent/*/pose"),
            Box::new(move |s| {
                if let Ok(p) = pb::RobotPose::decode(s.payload) {
                    if let Some(pose) = p.pose {
                        let mut h = h.lock().expect("lock");
                        h.last.insert(p.robot_id, (pose.x_m, pose.y_m));
                    }
                }
            }),
        )
        .expect("poses");
    let h = Arc::clone(&heard);
    let _goals = session
        .subscribe(
            &format!("aim/{FLEET}/planner/goals"),
            Box::new(move |s| {
                if let Ok(g) = pb::GoalAssignment::decode(s.payload) {
                    let mut h = h.lock().expect("lock");
                    h.goal_sets += 1;
                    h.complete |= g.complete;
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
                    h.lock().expect("lock").state = st.state;
                }
            }),
        )
        .expect("status");

    let aim = env!("CARGO_BIN_EXE_aim");
    let _planner = net.spawn_aim(
        aim,
        "planner",
        "planner",
        &format!(
            "fleet = \"{FLEET}\"\n{}[planner]\nplanner = \"hungarian\"\ncycle_ms = 300\nstatus_period_ms = 200\n",
            net.transport_section(true)
        ),
    );
    let _sim = net.spawn_aim(
        aim,
        "sim",
        "sim",
        &format!(
            "fleet = \"{FLEET}\"\n{}[world]\nsize_class = \"medium\"\nworld_seed = 2\n[sim]\nrobots = 3\nrate_hz = 30.0\nseed = 4\n",
            net.transport_section(false)
        ),
    );

    wait(&heard, 60, "the first decisions", |h| {
        h.goal_sets >= 10 && h.last.len() == 3
    });
    // Moving before the pause.
    std::thread::sleep(Duration::from_secs(2));

    let (ok, out) = ctl(&net, &["pause"]);
    assert!(ok && out.contains("state PAUSED"), "{out}");
    std::thread::sleep(Duration::from_millis(500));
    let held = heard.lock().expect("lock").last.clone();
    std::thread::sleep(Duration::from_secs(5));
    {
        let h = heard.lock().expect("lock");
        for (robot, (x, y)) in &held {
            let (nx, ny) = h.last[robot];
            let moved = (nx - x).hypot(ny - y);
            assert!(
                moved <= STOPPING_DISTANCE_M,
                "{robot} moved {moved:.2} m while paused"
            );
        }
        assert_eq!(h.state, pb::PlannerState::Paused as i32);
        assert!(!h.complete, "the pause came after the exploration was done");
    }
    // What cannot apply is refused, with the reason, and changes nothing.
    let (ok, out) = ctl(&net, &["set-planner", "warp-drive"]);
    assert!(!ok && out.contains("refused"), "{out}");
    let (ok, out) = ctl(&net, &["status"]);
    assert!(ok && out.contains("state PAUSED"), "{out}");

    let (ok, out) = ctl(&net, &["resume"]);
    assert!(ok && out.contains("state RUNNING"), "{out}");
    wait(&heard, 240, "exploration complete after the resume", |h| {
        h.complete
    });

    let (ok, out) = ctl(&net, &["home"]);
    assert!(ok && out.contains("state RETURNING"), "{out}");
    wait(&heard, 180, "every robot home (DONE)", |h| {
        h.state == pb::PlannerState::Done as i32
    });
    std::thread::sleep(Duration::from_millis(500));
    // The starts, as the sim samples them.
    let world = aim_sim::WorldSpec {
        size_class: aim_mapping::generator::SizeClass::Medium,
        world_seed: 2,
        map: None,
    }
    .load()
    .expect("world");
    let starts = world.sample_starts(3, 4).expect("starts");
    let h = heard.lock().expect("lock");
    for (i, start) in starts.iter().enumerate() {
        let robot = format!("robot{i}");
        let (x0, y0) = (start.x_m, start.y_m);
        let (x, y) = h.last[&robot];
        let off = (x - x0).hypot(y - y0);
        assert!(
            off <= aim_server::HOME_TOLERANCE_M,
            "{robot} is {off:.2} m from its start"
        );
    }
}
