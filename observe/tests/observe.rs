//! The live view and the recording over a real Zenoh session pair: a
//! WebSocket client connects, subscribes and receives the map; a recording
//! reads back every message with its schema, replays onto the wire, and
//! reads up to its last complete chunk when cut short.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_mapping::{CellRegion, CellState, GridGeometry, MapPatch, Pose2, WorldPoint};
use aim_observe::replay::{self, Recording, ReplayOptions};
use aim_observe::{Observer, ObserverOptions};
use aim_proto::encode::{self, MapUpdateParts};
use aim_proto::keys::{FleetKeys, WireMessage};
use aim_proto::{pb, GoalSet, RobotGoal, RobotId};
use aim_transport::{TransportConfig, TransportKind};
use prost::Message;

fn pair(
    prefix: &str,
) -> (
    Arc<dyn aim_transport::Transport>,
    Arc<dyn aim_transport::Transport>,
) {
    let port = TransportConfig::free_loopback_port().expect("port");
    let (a, b) = TransportConfig::loopback_pair(TransportKind::Zenoh, port, prefix);
    let a = aim_transport::open(&a).expect("listen");
    let b = aim_transport::open(&b).expect("connect");
    (a, b)
}

fn geometry() -> GridGeometry {
    GridGeometry::new(20, 10, 0.1, WorldPoint::new(-1.0, -0.5))
}

/// A full-frame joint map: the left half free, one occupied cell at (3, 2).
fn joint_map(seq: u64) -> Vec<u8> {
    let g = geometry();
    let mut cells = vec![CellState::Unknown; g.len()];
    for y in 0..10 {
        for x in 0..10 {
            cells[y * 20 + x] = CellState::Free;
        }
    }
    cells[2 * 20 + 3] = CellState::Occupied;
    let patch = MapPatch {
        region: CellRegion {
            x: 0,
            y: 0,
            width: 20,
            height: 10,
        },
        cells,
    };
    encode::joint_map_update(MapUpdateParts {
        seq,
        stamp_ns: seq * 1000,
        geometry: &g,
        patch: &patch,
        full_frame: true,
        encoding: pb::CellEncoding::RleRosI8,
    })
    .encode_to_vec()
}

fn pose(robot: &RobotId, seq: u64) -> Vec<u8> {
    encode::robot_pose(
        robot,
        seq,
        aim_proto::now_ns(),
        Pose2::new(0.1 * seq as f64, 0.2, 0.3),
    )
    .encode_to_vec()
}

fn goals(robot: &RobotId, decision: u64) -> Vec<u8> {
    encode::goal_assignment(&GoalSet {
        decision_id: decision,
        stamp_ns: aim_proto::now_ns(),
        planner: "hungarian".into(),
        goals: vec![RobotGoal {
            robot: robot.clone(),
            target: WorldPoint::new(0.5, 0.1),
            cluster_id: Some(0),
        }],
        complete: false,
        boundary: 0,
        joint_map_seq: 1,
        hold: Vec::new(),
    })
    .encode_to_vec()
}

/// Publishes `msgs` (key, bytes) once the observer's subscription is matched.
fn publish_matched(t: &Arc<dyn aim_transport::Transport>, msgs: &[(String, Vec<u8>)]) {
    let pubs: Vec<_> = msgs
        .iter()
        .map(|(k, _)| t.publisher(k).expect("publisher"))
        .collect();
    let deadline = Instant::now() + Duration::from_secs(10);
    while !pubs.iter().all(|p| p.has_subscribers()) {
        if Instant::now() >= deadline {
            let unmatched: Vec<_> = pubs
                .iter()
                .filter(|p| !p.has_subscribers())
                .map(|p| p.key().to_owned())
                .collect();
            panic!(
                "the observer never matched {} of {}: {:?}",
                unmatched.len(),
                pubs.len(),
                &unmatched[..unmatched.len().min(5)]
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    for (p, (_, bytes)) in pubs.iter().zip(msgs) {
        p.put(bytes).expect("put");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn wire(keys: &FleetKeys, robot: &RobotId) -> Vec<(String, Vec<u8>)> {
    let mut msgs = vec![(keys.planner_map(), joint_map(1))];
    for seq in 1..=5 {
        msgs.push((keys.agent_pose(robot), pose(robot, seq)));
    }
    msgs.push((keys.planner_goals(), goals(robot, 1)));
    msgs
}

#[test]
fn a_websocket_client_subscribes_and_receives_the_map() {
    let (a, b) = pair("obs-ws");
    let keys = FleetKeys::new(RobotId::new("wsfleet").expect("id"));
    let robot = RobotId::new("r1").expect("id");
    let observer = Observer::start(
        a,
        &keys,
        ObserverOptions {
            listen: Some("127.0.0.1:0".into()),
            ..ObserverOptions::default()
        },
    )
    .expect("observer");
    let port = observer.port().expect("port");
    let mut request = tungstenite::client::IntoClientRequest::into_client_request(format!(
        "ws://127.0.0.1:{port}"
    ))
    .expect("request");
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.sdk.v1".parse().expect("header"),
    );
    let stream = std::net::TcpStream::connect(("127.0.0.1", port)).expect("tcp");
    stream
        .set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    let (mut ws, _) = tungstenite::client(request, stream).expect("handshake");

    let deadline = Instant::now() + Duration::from_secs(20);
    let mut channels: Vec<serde_json::Value> = Vec::new();
    let mut subscribed = Vec::new();
    let mut grid = None;
    let mut raw_map = None;
    let published = joint_map(1);
    let mut last_publish = Instant::now() - Duration::from_secs(10);
    while (grid.is_none() || raw_map.is_none()) && Instant::now() < deadline {
        if last_publish.elapsed() > Duration::from_secs(1) {
            // The derived map appears once the wire has one; keep it coming.
            publish_matched(&b, &wire(&keys, &robot));
            last_publish = Instant::now();
        }
        let msg = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(e) => panic!("websocket: {e}"),
        };
        match msg {
            tungstenite::Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).expect("json");
                if v["op"] == "advertise" {
                    for c in v["channels"].as_array().expect("channels") {
                        channels.push(c.clone());
                        let topic = c["topic"].as_str().expect("topic");
                        let id = c["id"].as_u64().expect("id");
                        if topic == "/map" || topic == keys.planner_map() {
                            let sub = subscribed.len() as u64 + 1;
                            subscribed.push((sub, topic.to_owned()));
                            let req = serde_json::json!({
                                "op": "subscribe",
                                "subscriptions": [{"id": sub, "channelId": id}],
                            });
                            ws.send(tungstenite::Message::Text(req.to_string().into()))
                                .expect("subscribe");
                        }
                    }
                }
            }
            tungstenite::Message::Binary(bytes) => {
                assert_eq!(bytes[0], 1, "message data opcode");
                let sub = u32::from_le_bytes(bytes[1..5].try_into().expect("u32")) as u64;
                let payload = &bytes[13..];
                let topic = &subscribed
                    .iter()
                    .find(|(s, _)| *s == sub)
                    .expect("a subscription of ours")
                    .1;
                if topic == "/map" {
                    grid = Some(foxglove::messages::Grid::decode(payload).expect("grid"));
                } else {
                    raw_map = Some(payload.to_vec());
                }
            }
            _ => {}
        }
    }
    let grid = grid.expect("the client received the derived map");
    assert_eq!(grid.column_count, 20);
    assert_eq!(grid.frame_id, "map");
    assert_eq!(grid.cell_stride, 4);
    assert_eq!(grid.data.len(), 20 * 10 * 4);
    let rgba = |x: usize, y: usize| &grid.data[(y * 20 + x) * 4..(y * 20 + x) * 4 + 4];
    assert_eq!(rgba(3, 2)[3], 255, "occupied is opaque");
    assert!(rgba(3, 2)[0] < 100, "occupied is dark");
    assert!(rgba(5, 5)[0] > 200, "free is light");
    assert!(rgba(15, 5)[3] < 255, "unknown is translucent");
    let names: Vec<&str> = channels
        .iter()
        .map(|c| c["schemaName"].as_str().unwrap_or(""))
        .collect();
    assert!(names.contains(&"foxglove.Grid"), "{names:?}");
    assert!(names.contains(&"foxglove.SceneUpdate"), "{names:?}");
    assert!(names.contains(&"aim.v1.JointMapUpdate"), "{names:?}");
    // The raw channel carries the wire bytes as they were published.
    assert_eq!(
        pb::JointMapUpdate::decode(raw_map.expect("raw map").as_slice()).expect("decodes"),
        pb::JointMapUpdate::decode(published.as_slice()).expect("decodes"),
    );
    let _ = ws.close(None);
    observer.finish().expect("finish");
}

#[test]
fn a_recording_reads_back_every_message_with_its_schema_and_replays_it() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("run.mcap");
    let (a, b) = pair("obs-rec");
    let keys = FleetKeys::new(RobotId::new("recfleet").expect("id"));
    let robot = RobotId::new("r1").expect("id");
    let observer = Observer::start(
        Arc::clone(&a),
        &keys,
        ObserverOptions {
            record: Some(path.clone()),
            ..ObserverOptions::default()
        },
    )
    .expect("observer");
    let token = b.declare_token(&keys.alive_agent(&robot)).expect("token");
    let sent = wire(&keys, &robot);
    publish_matched(&b, &sent);
    std::thread::sleep(Duration::from_millis(500));
    drop(token);
    std::thread::sleep(Duration::from_millis(500));
    let report = observer.finish().expect("finish");
    assert_eq!(report.dropped, 0);
    assert_eq!(report.rejected, 0);
    assert!(
        Observer::start(
            Arc::clone(&a),
            &keys,
            ObserverOptions {
                record: Some(path.clone()),
                ..ObserverOptions::default()
            },
        )
        .is_err(),
        "an existing recording is not overwritten"
    );

    let rec = Recording::open(&path).expect("open");
    assert_eq!(rec.truncated(), None);
    let wire_msgs: Vec<_> = rec.messages().iter().filter(|m| m.wire.is_some()).collect();
    assert_eq!(wire_msgs.len(), sent.len(), "every wire message recorded");
    for (m, (key, bytes)) in wire_msgs.iter().zip(&sent) {
        assert_eq!(&m.topic, key);
        assert_eq!(&m.data, bytes, "exact bytes of {key}");
        assert_eq!(
            m.schema.as_deref(),
            keys.message_of_key(key).map(WireMessage::full_name)
        );
        assert_eq!(m.encoding, "protobuf");
    }
    let alive: Vec<_> = rec
        .messages()
        .iter()
        .filter_map(|m| m.liveliness.map(|a| (m.topic.clone(), a)))
        .collect();
    assert_eq!(
        alive,
        vec![
            (keys.alive_agent(&robot), true),
            (keys.alive_agent(&robot), false)
        ]
    );
    let summary = rec.summary();
    assert_eq!(summary.fleet.as_deref(), Some("recfleet"));
    assert_eq!(summary.robots, vec!["r1".to_owned()]);
    assert_eq!(summary.by_type.get("aim.v1.RobotPose"), Some(&5));
    assert_eq!(summary.goal_assignments, 1);
    assert!(
        summary.by_type.contains_key("foxglove.Grid"),
        "derived map recorded"
    );

    // Replay onto the wire: a subscriber gets the same bytes in order.
    let got = Arc::new(Mutex::new(Vec::<(String, Vec<u8>)>::new()));
    let g = Arc::clone(&got);
    let _sub = a
        .subscribe(
            &keys.fleet_all(),
            Box::new(move |s| {
                if let Ok(mut g) = g.lock() {
                    g.push((s.key.to_owned(), s.payload.to_vec()));
                }
            }),
        )
        .expect("subscribe");
    let report = replay::replay(
        &rec,
        Arc::clone(&b),
        &ReplayOptions {
            speed: Some(4.0),
            without_planner: false,
        },
        &AtomicBool::new(false),
    )
    .expect("replay");
    assert_eq!(report.published, sent.len() as u64);
    let deadline = Instant::now() + Duration::from_secs(5);
    while got.lock().expect("lock").len() < sent.len() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(
        *got.lock().expect("lock"),
        sent,
        "replayed in order, byte for byte"
    );

    // Without the planner: only the agents' messages.
    got.lock().expect("lock").clear();
    let report = replay::replay(
        &rec,
        b,
        &ReplayOptions {
            speed: None,
            without_planner: true,
        },
        &AtomicBool::new(false),
    )
    .expect("replay");
    assert_eq!(report.published, 5);
    let deadline = Instant::now() + Duration::from_secs(5);
    while got.lock().expect("lock").len() < 5 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(got
        .lock()
        .expect("lock")
        .iter()
        .all(|(k, _)| k == &keys.agent_pose(&robot)));
}

#[test]
fn a_recording_cut_short_reads_up_to_its_last_complete_chunk() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("run.mcap");
    let (a, b) = pair("obs-cut");
    let keys = FleetKeys::new(RobotId::new("cutfleet").expect("id"));
    let robot = RobotId::new("r1").expect("id");
    let observer = Observer::start(
        a,
        &keys,
        ObserverOptions {
            record: Some(path.clone()),
            chunk_bytes: 2048,
            ..ObserverOptions::default()
        },
    )
    .expect("observer");
    let mut sent = vec![(keys.planner_map(), joint_map(1))];
    for seq in 1..=400 {
        sent.push((keys.agent_pose(&robot), pose(&robot, seq)));
    }
    publish_matched(&b, &sent);
    std::thread::sleep(Duration::from_millis(500));
    observer.finish().expect("finish");
    let whole = std::fs::read(&path).expect("read");
    let all = Recording::open(&path).expect("open").messages().len();
    // Cut the data section in the middle, as a crash would leave it.
    let data_end = mcap::read::footer(&whole).expect("footer").summary_start as usize;
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &whole[..data_end / 2]).expect("write");
    let rec = Recording::open(&cut).expect("a cut file still opens");
    assert!(rec.truncated().is_some(), "it says it was cut short");
    let n = rec.messages().len();
    assert!(n > 0 && n < all, "{n} of {all} messages");
    // What it holds is a prefix of the whole recording.
    let full = Recording::open(&path).expect("open");
    for (m, w) in rec.messages().iter().zip(full.messages()) {
        assert_eq!((&m.topic, &m.data), (&w.topic, &w.data));
    }
    assert!(Recording::open(&dir.path().join("missing.mcap")).is_err());
    std::fs::write(dir.path().join("junk.mcap"), b"not an mcap file").expect("write");
    assert!(Recording::open(&dir.path().join("junk.mcap")).is_err());
}
