//! Record, read back, replay, decide the same: a lockstep run of `aim
//! planner` + `aim sim` recorded by the planner (`[planner] record`); `aim
//! replay --summary` describes it; `aim replay --without-planner` plays the
//! sim's side of it to a second `aim planner`, which makes exactly the
//! recorded decisions (same barriers answered with the same goals). Real
//! processes over Zenoh TCP loopback.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use aim_observe::replay::Recording;
use aim_proto::keys::WireMessage;
use aim_proto::pb;
use aim_tests::{Proc, TestNet};
use aim_transport::TransportKind;
use prost::Message;

/// Goals of every answered barrier: boundary -> [(robot, x, y)], complete.
type Decisions = BTreeMap<u64, (Vec<(String, i64, i64)>, bool)>;

fn decisions(path: &Path) -> Decisions {
    let rec = Recording::open(path).expect("recording");
    assert_eq!(rec.truncated(), None, "{} was closed", path.display());
    let mut out = Decisions::new();
    for m in rec.messages() {
        if m.wire != Some(WireMessage::GoalAssignment) {
            continue;
        }
        let g = pb::GoalAssignment::decode(m.data.as_slice()).expect("decodes");
        // Goals to the millimetre (they are cell centres).
        let goals = g
            .goals
            .iter()
            .map(|x| {
                (
                    x.robot_id.clone(),
                    (x.x_m * 1000.0).round() as i64,
                    (x.y_m * 1000.0).round() as i64,
                )
            })
            .collect();
        let e = out.entry(g.boundary).or_insert((goals, g.complete));
        e.1 |= g.complete;
    }
    out
}

fn planner(net: &TestNet, fleet: &str, name: &str, record: &Path) -> Proc {
    let cfg = net.write_config(
        name,
        &format!(
            "fleet = \"{fleet}\"\n{}\n[planner]\nplanner = \"hungarian\"\nlockstep = true\nrecord = \"{}\"\n[planner.classical]\nseed = 3\n",
            net.transport_section(true),
            record.display()
        ),
    );
    Proc::spawn(
        name,
        Command::new(env!("CARGO_BIN_EXE_aim"))
            .args(["planner", "--config"])
            .arg(&cfg)
            .env("AIM_LOG", "warn"),
    )
    .expect("planner")
}

#[test]
fn a_planner_against_a_replay_makes_the_recorded_decisions() {
    let net = TestNet::new(TransportKind::Zenoh);
    let fleet = format!("replay{}", net.port);
    let dir = tempfile::tempdir().expect("tmp");
    let first = dir.path().join("run.mcap");
    let second = dir.path().join("again.mcap");

    // The recorded run.
    let mut p1 = planner(&net, &fleet, "planner-1", &first);
    let sim_cfg = net.write_config(
        "sim",
        &format!(
            "fleet = \"{fleet}\"\n{}\n[world]\nsize_class = \"small\"\nworld_seed = 5\n[sim]\nrobots = 3\nseed = 3\nmode = \"lockstep\"\n",
            net.transport_section(false),
        ),
    );
    let mut sim = Proc::spawn(
        "sim",
        Command::new(env!("CARGO_BIN_EXE_aim"))
            .args(["sim", "--config"])
            .arg(&sim_cfg)
            .env("AIM_LOG", "warn"),
    )
    .expect("sim");
    let status = sim.wait_exit(Duration::from_secs(300)).expect("sim exits");
    assert!(status.success(), "aim sim failed: {status:?}");
    std::thread::sleep(Duration::from_millis(500));
    let status = p1
        .terminate(Duration::from_secs(20))
        .expect("planner stops");
    assert!(status.success(), "planner 1: {status:?}");
    let recorded = decisions(&first);
    assert!(recorded.len() >= 3, "a run with decisions: {recorded:?}");
    assert!(
        recorded.values().any(|(_, complete)| *complete),
        "the recorded run completed"
    );

    // What is in it.
    let out = Command::new(env!("CARGO_BIN_EXE_aim"))
        .args(["replay", "--summary", "--json"])
        .arg(&first)
        .output()
        .expect("summary");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(s["fleet"], fleet.as_str());
    assert_eq!(s["robots"].as_array().map(Vec::len), Some(3));
    assert_eq!(s["complete"], true);
    assert!(
        s["known_free_m2"].as_f64().expect("joint map") > 10.0,
        "{s:#}"
    );
    assert!(
        s["by_type"]["aim.v1.LockstepBarrier"]
            .as_u64()
            .expect("barriers")
            >= 3
    );

    // The sim's side replayed to a fresh planner.
    let mut p2 = planner(&net, &fleet, "planner-2", &second);
    let replay_cfg = net.write_config(
        "replay",
        &format!("fleet = \"{fleet}\"\n{}\n", net.transport_section(false)),
    );
    let mut replay = Proc::spawn(
        "replay",
        Command::new(env!("CARGO_BIN_EXE_aim"))
            .args(["replay", "--without-planner", "--config"])
            .arg(&replay_cfg)
            .arg(&first)
            .env("AIM_LOG", "warn"),
    )
    .expect("replay");
    let status = replay
        .wait_exit(Duration::from_secs(300))
        .expect("replay exits");
    assert!(status.success(), "aim replay failed: {status:?}");
    std::thread::sleep(Duration::from_millis(500));
    let status = p2
        .terminate(Duration::from_secs(20))
        .expect("planner stops");
    assert!(status.success(), "planner 2: {status:?}");
    let again = decisions(&second);
    assert_eq!(
        again, recorded,
        "the planner against the replay decided as the recorded one"
    );
}

#[test]
fn a_recorder_killed_mid_run_leaves_a_file_that_reads_up_to_its_last_chunk() {
    use aim_mapping::{CellRegion, CellState, GridGeometry, MapPatch, WorldPoint};
    use aim_proto::encode::{self, MapUpdateParts};
    use aim_proto::RobotId;

    let net = TestNet::new(TransportKind::Zenoh);
    let fleet = format!("kill{}", net.port);
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("killed.mcap");
    // The test's session listens; the recorder connects to it.
    let (listen, _) = net.configs();
    let session = aim_transport::open(&listen).expect("session");
    let rec_cfg = net.write_config(
        "recorder",
        &format!("fleet = \"{fleet}\"\n{}\n", net.transport_section(false)),
    );
    let mut recorder = Proc::spawn(
        "recorder",
        Command::new(env!("CARGO_BIN_EXE_aim"))
            .args(["record", "--config"])
            .arg(&rec_cfg)
            .arg("--out")
            .arg(&path)
            .env("AIM_LOG", "warn"),
    )
    .expect("recorder");
    let robot = RobotId::new("r1").expect("id");
    let keys = aim_proto::keys::FleetKeys::new(RobotId::new(fleet.clone()).expect("fleet"));
    let publisher = session
        .publisher(&keys.agent_map(&robot))
        .expect("publisher");
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while !publisher.has_subscribers() {
        assert!(
            std::time::Instant::now() < deadline,
            "the recorder never subscribed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // About 4 MB of map updates with noisy cells (they compress poorly),
    // several 1 MiB chunks.
    let g = GridGeometry::new(64, 64, 0.1, WorldPoint::new(0.0, 0.0));
    let mut x = 12345u64;
    for seq in 1..=1000u64 {
        let cells = (0..64 * 64)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                [CellState::Unknown, CellState::Free, CellState::Occupied][(x % 3) as usize]
            })
            .collect();
        let patch = MapPatch {
            region: CellRegion::new(0, 0, 64, 64),
            cells,
        };
        let msg = encode::map_update(
            &robot,
            MapUpdateParts {
                seq,
                stamp_ns: seq,
                geometry: &g,
                patch: &patch,
                full_frame: true,
                encoding: pb::CellEncoding::RosI8,
            },
        );
        publisher.put(&msg.encode_to_vec()).expect("put");
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(500));
    recorder.kill9();
    let _ = recorder.wait_exit(Duration::from_secs(10));
    let rec = Recording::open(&path).expect("a killed recorder's file opens");
    assert!(rec.truncated().is_some(), "it says it was not closed");
    let n = rec
        .messages()
        .iter()
        .filter(|m| m.wire == Some(WireMessage::MapUpdate))
        .count();
    assert!(n >= 500, "{n} of 1000 map updates survive the kill");
    // What survives is the beginning of the run, in order.
    for (i, m) in rec
        .messages()
        .iter()
        .filter(|m| m.wire == Some(WireMessage::MapUpdate))
        .enumerate()
    {
        let u = pb::MapUpdate::decode(m.data.as_slice()).expect("decodes");
        assert_eq!(u.seq, i as u64 + 1);
    }
}
