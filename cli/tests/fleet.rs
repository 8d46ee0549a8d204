//! Load-test hosting over iceoryx2, with real processes: one `aim sim` hosts
//! 64 agents against one `aim planner` with the transport's default limits.
//!
//! What must hold: the sim starts all 64 agents (each subscribes to the
//! planner's goals and joint map: they share one iceoryx2 subscriber per key,
//! so the default `max_subscribers` is enough), the planner hears every robot,
//! and every map update the sim sent reached the planner.

use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_proto::pb;
use aim_tests::{Proc, TestNet};
use aim_transport::TransportKind;
use prost::Message;

const FLEET: &str = "load";
const ROBOTS: usize = 64;

fn aim(name: &str, args: &[&str]) -> Proc {
    Proc::spawn(
        name,
        Command::new(env!("CARGO_BIN_EXE_aim"))
            .args(args)
            .env("AIM_LOG", "warn"),
    )
    .expect(name)
}

fn read_json(path: &std::path::Path) -> serde_json::Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).expect("json")
}

#[test]
fn sixty_four_agents_in_one_sim_over_iceoryx2_lose_no_map_update() {
    let net = TestNet::new(TransportKind::Iceoryx2);
    let dir = tempfile::tempdir().expect("temp dir");
    let planner_cfg = net.write_config(
        "planner",
        &format!(
            "fleet = \"{FLEET}\"\n{}[planner]\nplanner = \"nearest\"\n",
            net.transport_section(true)
        ),
    );
    let sim_cfg = net.write_config(
        "sim",
        &format!(
            "fleet = \"{FLEET}\"\n{}[world]\nsize_class = \"small\"\nworld_seed = 5\n[sim]\nrobots = {ROBOTS}\nrate_hz = 5.0\n",
            net.transport_section(false)
        ),
    );
    let (planner_report, sim_report) =
        (dir.path().join("planner.json"), dir.path().join("sim.json"));
    let start = |role: &str, cfg: &std::path::Path, report: &std::path::Path| {
        let (cfg, report) = (cfg.to_str().expect("path"), report.to_str().expect("path"));
        aim(role, &[role, "--config", cfg, "--report", report])
    };
    let mut planner = start("planner", &planner_cfg, &planner_report);
    let mut sim = start("sim", &sim_cfg, &sim_report);

    // Wait until the planner's status names every robot.
    let (_, watcher_cfg) = net.configs();
    let session = aim_transport::open(&watcher_cfg).expect("watcher session");
    let heard: Arc<Mutex<usize>> = Arc::default();
    let h = Arc::clone(&heard);
    let _status = session
        .subscribe(
            &format!("aim/{FLEET}/planner/status"),
            Box::new(move |s| {
                if let Ok(st) = pb::PlannerStatus::decode(s.payload) {
                    let mut h = h.lock().expect("lock");
                    *h = (*h).max(st.robots.len());
                }
            }),
        )
        .expect("status");
    let deadline = Instant::now() + Duration::from_secs(120);
    while *heard.lock().expect("lock") < ROBOTS {
        assert!(
            Instant::now() < deadline,
            "the planner named {} of {ROBOTS} robots in 120 s",
            heard.lock().expect("lock")
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    // Run a little, then stop the senders first and let the last updates
    // arrive before the planner stops.
    std::thread::sleep(Duration::from_secs(2));
    assert!(sim
        .terminate(Duration::from_secs(30))
        .expect("aim sim stops on SIGTERM")
        .success());
    std::thread::sleep(Duration::from_secs(1));
    assert!(planner
        .terminate(Duration::from_secs(30))
        .expect("aim planner stops on SIGTERM")
        .success());

    let s = read_json(&sim_report);
    let p = read_json(&planner_report);
    assert_eq!(s["robots"].as_u64(), Some(ROBOTS as u64), "{s}");
    let sent = s["map_updates_sent"].as_u64().expect("sent");
    let delivered = p["received"]["agent.map"]["messages"]
        .as_u64()
        .expect("delivered");
    eprintln!("{ROBOTS} agents: {sent} map updates sent, {delivered} delivered");
    assert!(
        sent >= ROBOTS as u64,
        "every agent sent its first map: {sent}"
    );
    assert_eq!(delivered, sent, "map updates lost over iceoryx2");
    assert_eq!(p["rejected"].as_u64(), Some(0), "{p}");
}
