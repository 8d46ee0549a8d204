//! Round trips of every message, every rejection class, and random bytes into
//! every decoder.

use aim_mapping::{CellRegion, CellState, GridGeometry, MapPatch, Pose2, WorldPoint};
use aim_proto::encode::{self, MapUpdateParts};
use aim_proto::pb::{self, CellEncoding};
use aim_proto::validate;
use aim_proto::{GoalSet, RobotGoal, RobotId, WireError, WireLimits};
use prost::Message;
use rand::{Rng, SeedableRng};

fn rid(s: &str) -> RobotId {
    RobotId::new(s).expect("valid id")
}

fn geometry() -> GridGeometry {
    GridGeometry::new(40, 30, 0.1, WorldPoint::new(-2.0, -1.5))
}

fn patch() -> MapPatch {
    let region = CellRegion::new(3, 4, 5, 2);
    let cells = (0..10)
        .map(|i| [CellState::Unknown, CellState::Free, CellState::Occupied][i % 3])
        .collect();
    MapPatch { region, cells }
}

fn map_msg(encoding: CellEncoding) -> pb::MapUpdate {
    encode::map_update(
        &rid("r1"),
        MapUpdateParts {
            seq: 7,
            stamp_ns: 99,
            geometry: &geometry(),
            patch: &patch(),
            full_frame: false,
            encoding,
        },
    )
}

#[test]
fn pose_round_trip() {
    let msg = encode::robot_pose(&rid("r1"), 3, 42, Pose2::new(1.5, -2.0, 0.25));
    let got = validate::pose(&msg.encode_to_vec()).expect("valid");
    assert_eq!(got.robot, rid("r1"));
    assert_eq!((got.seq, got.stamp_ns), (3, 42));
    assert_eq!(got.pose, Pose2::new(1.5, -2.0, 0.25));
}

#[test]
fn map_update_round_trip_in_both_encodings() {
    for enc in [CellEncoding::RosI8, CellEncoding::RleRosI8] {
        let got = validate::map_update(&map_msg(enc).encode_to_vec(), &WireLimits::default())
            .expect("valid");
        assert_eq!(got.robot, Some(rid("r1")));
        assert_eq!(got.seq, 7);
        assert_eq!(got.geometry, geometry());
        assert_eq!(got.patch, patch());
        assert!(!got.full_frame);
    }
}

/// Writes a [`encode::PatchMessage`] into a buffer of exactly its length.
fn written<M: Message>(msg: &encode::PatchMessage<'_, M>) -> Vec<u8> {
    let mut out = Vec::with_capacity(msg.encoded_len());
    msg.encode_raw(&mut out);
    assert_eq!(out.len(), msg.encoded_len(), "encoded_len is exact");
    out
}

#[test]
fn map_messages_written_in_place_decode_to_the_built_messages() {
    let g = geometry();
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    // Runs of every length (RLE varints of one and two bytes), an empty patch,
    // a full frame.
    let runs: Vec<CellState> = (0..g.len())
        .map(|i| [CellState::Unknown, CellState::Free, CellState::Occupied][(i / 97 + i / 300) % 3])
        .collect();
    let noisy: Vec<CellState> = (0..g.len())
        .map(|_| [CellState::Unknown, CellState::Free, CellState::Occupied][rng.random_range(0..3)])
        .collect();
    let patches = [
        patch(),
        MapPatch {
            region: CellRegion::new(0, 0, 0, 0),
            cells: Vec::new(),
        },
        MapPatch {
            region: CellRegion::new(0, 0, g.width, g.height),
            cells: runs,
        },
        MapPatch {
            region: CellRegion::new(0, 0, g.width, g.height),
            cells: noisy,
        },
    ];
    for p in &patches {
        for enc in [CellEncoding::RosI8, CellEncoding::RleRosI8] {
            let parts = || MapUpdateParts {
                seq: 7,
                stamp_ns: 99,
                geometry: &g,
                patch: p,
                full_frame: p.region.len() == g.len(),
                encoding: enc,
            };
            let bytes = written(&encode::map_update_message(&rid("r1"), parts()));
            let built = encode::map_update(&rid("r1"), parts());
            assert_eq!(
                pb::MapUpdate::decode(bytes.as_slice()).expect("decodes"),
                built
            );
            let joint = written(&encode::joint_map_update_message(parts()));
            let built = encode::joint_map_update(parts());
            assert_eq!(
                pb::JointMapUpdate::decode(joint.as_slice()).expect("decodes"),
                built
            );
            if !p.cells.is_empty() {
                let got = validate::map_update(&bytes, &WireLimits::default()).expect("valid");
                assert_eq!(&got.patch, p);
            }
        }
    }
}

#[test]
fn joint_map_full_frame_round_trip() {
    let g = geometry();
    let full = MapPatch {
        region: CellRegion::new(0, 0, g.width, g.height),
        cells: vec![CellState::Free; g.len()],
    };
    let msg = encode::joint_map_update(MapUpdateParts {
        seq: 1,
        stamp_ns: 2,
        geometry: &g,
        patch: &full,
        full_frame: true,
        encoding: CellEncoding::RleRosI8,
    });
    let got =
        validate::joint_map_update(&msg.encode_to_vec(), &WireLimits::default()).expect("valid");
    assert_eq!(got.robot, None);
    assert!(got.full_frame);
    assert_eq!(got.patch, full);
}

#[test]
fn goal_assignment_round_trip() {
    let set = GoalSet {
        decision_id: 12,
        stamp_ns: 5,
        planner: "hungarian".into(),
        goals: vec![
            RobotGoal {
                robot: rid("a"),
                target: WorldPoint::new(1.0, 2.0),
                cluster_id: Some(4),
            },
            RobotGoal {
                robot: rid("b"),
                target: WorldPoint::new(-1.0, 0.5),
                cluster_id: None,
            },
        ],
        complete: false,
        boundary: 3,
        joint_map_seq: 9,
        hold: Vec::new(),
    };
    let bytes = encode::goal_assignment(&set).encode_to_vec();
    assert_eq!(
        validate::goal_assignment(&bytes, &WireLimits::default()),
        Ok(set)
    );
}

#[test]
fn lockstep_barrier_round_trip_and_rejections() {
    let b = validate::Barrier {
        boundary: 2,
        step: 30,
        robots: vec![(rid("robot0"), 31, 30), (rid("robot1"), 31, 0)],
    };
    let bytes = encode::lockstep_barrier(&b, 7).encode_to_vec();
    assert_eq!(
        validate::lockstep_barrier(&bytes, &WireLimits::default()),
        Ok(b.clone())
    );
    let zero = encode::lockstep_barrier(
        &validate::Barrier {
            boundary: 0,
            ..b.clone()
        },
        7,
    );
    assert!(validate::lockstep_barrier(&zero.encode_to_vec(), &WireLimits::default()).is_err());
    let mut bad_id = encode::lockstep_barrier(&b, 7);
    bad_id.robots[0].robot_id = "no spaces allowed".into();
    assert!(validate::lockstep_barrier(&bad_id.encode_to_vec(), &WireLimits::default()).is_err());
}

#[test]
fn status_round_trips() {
    let agent = pb::AgentStatus {
        robot_id: "r2".into(),
        seq: 1,
        stamp_ns: 2,
        state: pb::AgentState::Navigating as i32,
        goal_decision_id: 3,
        distance_travelled_m: 4.5,
        steps: 6,
        map_updates_sent: 7,
        messages_rejected: 0,
        planner_alive: true,
    };
    assert_eq!(validate::agent_status(&agent.encode_to_vec()), Ok(agent));
    let planner = pb::PlannerStatus {
        seq: 1,
        stamp_ns: 2,
        planner: "nearest".into(),
        robots: vec!["r1".into(), "r2".into()],
        known_free_m2: 12.5,
        coverage: 0.4,
        frontier_clusters: 3,
        decisions: 9,
        decision_ms_p50: 1.0,
        decision_ms_p99: 2.0,
        counters: vec![pb::Counter {
            name: "map.rejected".into(),
            value: 1,
        }],
        complete: false,
        goal_overrides: 4,
        given_up_cells: 17,
        mission: 2,
        state: pb::PlannerState::Paused as i32,
        excluded: vec!["r2".into()],
        exploration_done_ns: 0,
        fallback_decisions: 3,
    };
    assert_eq!(
        validate::planner_status(&planner.encode_to_vec()),
        Ok(planner.clone())
    );
    for bad in [
        pb::PlannerStatus {
            state: 99,
            ..planner.clone()
        },
        pb::PlannerStatus {
            excluded: vec!["no such robot!".into()],
            ..planner
        },
    ] {
        assert!(validate::planner_status(&bad.encode_to_vec()).is_err());
    }
}

#[test]
fn operator_commands_are_checked() {
    use aim_proto::validate::ControlCommand;
    use pb::planner_command::Kind;
    let cmd = |kind: Kind, robot: &str, planner: &str| {
        pb::PlannerCommand {
            kind: kind as i32,
            robot_id: robot.into(),
            planner: planner.into(),
        }
        .encode_to_vec()
    };
    assert_eq!(
        validate::planner_command(&cmd(Kind::Pause, "", "")),
        Ok(ControlCommand::Pause)
    );
    assert_eq!(
        validate::planner_command(&cmd(Kind::Exclude, "robot1", "")),
        Ok(ControlCommand::Exclude(RobotId::new("robot1").expect("id")))
    );
    assert_eq!(
        validate::planner_command(&cmd(Kind::SetPlanner, "", "coscan")),
        Ok(ControlCommand::SetPlanner("coscan".into()))
    );
    assert_eq!(
        kind_of(validate::planner_command(&cmd(Kind::Unspecified, "", ""))),
        "unknown_enum"
    );
    assert_eq!(
        kind_of(validate::planner_command(&cmd(Kind::Exclude, "", ""))),
        "robot_id"
    );
    assert_eq!(
        kind_of(validate::planner_command(&cmd(
            Kind::SetPlanner,
            "",
            "Warp Drive"
        ))),
        "planner_name"
    );
    let unknown = pb::PlannerCommand {
        kind: 77,
        ..pb::PlannerCommand::default()
    };
    assert_eq!(
        kind_of(validate::planner_command(&unknown.encode_to_vec())),
        "unknown_enum"
    );
    assert_eq!(kind_of(validate::planner_command(&[0xff, 0xff])), "decode");
}

fn kind_of(r: Result<impl std::fmt::Debug, WireError>) -> &'static str {
    match r {
        Ok(v) => panic!("expected a rejection, got {v:?}"),
        Err(e) => e.kind(),
    }
}

#[test]
fn every_rejection_class() {
    let limits = WireLimits::default();
    let map = |m: pb::MapUpdate| validate::map_update(&m.encode_to_vec(), &limits);

    // Cell count not equal to width x height.
    let mut m = map_msg(CellEncoding::RosI8);
    m.patch.as_mut().expect("patch").cells.pop();
    assert_eq!(kind_of(map(m)), "cell_count");
    // Dimensions above the configured limit.
    let mut m = map_msg(CellEncoding::RosI8);
    m.grid.as_mut().expect("grid").width = 100_000;
    assert_eq!(kind_of(map(m)), "too_large");
    let small = WireLimits {
        max_grid_side_cells: 16,
        ..WireLimits::default()
    };
    assert_eq!(
        kind_of(validate::map_update(
            &map_msg(CellEncoding::RosI8).encode_to_vec(),
            &small
        )),
        "too_large"
    );
    // Unknown encoding.
    let mut m = map_msg(CellEncoding::RosI8);
    m.patch.as_mut().expect("patch").encoding = 17;
    assert_eq!(kind_of(map(m)), "unknown_encoding");
    // Non-finite numbers.
    let mut m = map_msg(CellEncoding::RosI8);
    m.grid.as_mut().expect("grid").origin_x_m = f64::NAN;
    assert_eq!(kind_of(map(m)), "non_finite");
    let mut pose = encode::robot_pose(&rid("r1"), 1, 1, Pose2::new(0.0, 0.0, 0.0));
    pose.pose.as_mut().expect("pose").yaw_rad = f64::INFINITY;
    assert_eq!(kind_of(validate::pose(&pose.encode_to_vec())), "non_finite");
    // Regions outside the grid, including overflow.
    let mut m = map_msg(CellEncoding::RosI8);
    m.patch.as_mut().expect("patch").x = 38;
    assert_eq!(kind_of(map(m)), "region_outside");
    let mut m = map_msg(CellEncoding::RosI8);
    m.patch.as_mut().expect("patch").x = u32::MAX;
    assert_eq!(kind_of(map(m)), "region_outside");
    // Others: bad cell value, full frame that is not full, bad robot id, missing
    // fields, bad resolution, negative cluster id, too many goals, bad enum.
    let mut m = map_msg(CellEncoding::RosI8);
    m.patch.as_mut().expect("patch").cells[0] = 55;
    assert_eq!(kind_of(map(m)), "cell_value");
    let mut m = map_msg(CellEncoding::RosI8);
    m.full_frame = true;
    assert_eq!(kind_of(map(m)), "partial_full_frame");
    let mut m = map_msg(CellEncoding::RosI8);
    m.robot_id = "a/b".into();
    assert_eq!(kind_of(map(m)), "robot_id");
    let mut m = map_msg(CellEncoding::RosI8);
    m.grid = None;
    assert_eq!(kind_of(map(m)), "missing_field");
    let mut m = map_msg(CellEncoding::RosI8);
    m.grid.as_mut().expect("grid").resolution_m = -0.1;
    assert_eq!(kind_of(map(m)), "out_of_range");
    let mut m = map_msg(CellEncoding::RleRosI8);
    m.patch.as_mut().expect("patch").cells = vec![0x00, 0x00];
    assert_eq!(kind_of(map(m)), "run_length");
    let goal = |g: pb::Goal| {
        let msg = pb::GoalAssignment {
            goals: vec![g],
            ..Default::default()
        };
        validate::goal_assignment(&msg.encode_to_vec(), &limits)
    };
    let ok_goal = pb::Goal {
        robot_id: "r".into(),
        x_m: 0.0,
        y_m: 0.0,
        cluster_id: -1,
    };
    assert!(goal(ok_goal.clone()).is_ok());
    assert_eq!(
        kind_of(goal(pb::Goal {
            cluster_id: -5,
            ..ok_goal.clone()
        })),
        "out_of_range"
    );
    assert_eq!(
        kind_of(goal(pb::Goal {
            y_m: f64::NAN,
            ..ok_goal.clone()
        })),
        "non_finite"
    );
    let many = pb::GoalAssignment {
        goals: vec![ok_goal; 5],
        ..Default::default()
    };
    let few = WireLimits {
        max_goals: 4,
        ..WireLimits::default()
    };
    assert_eq!(
        kind_of(validate::goal_assignment(&many.encode_to_vec(), &few)),
        "too_many_goals"
    );
    let status = pb::AgentStatus {
        robot_id: "r".into(),
        state: 99,
        ..Default::default()
    };
    assert_eq!(
        kind_of(validate::agent_status(&status.encode_to_vec())),
        "unknown_enum"
    );
    assert_eq!(kind_of(validate::pose(&[0xff, 0xff, 0xff])), "decode");
}

#[test]
fn random_bytes_never_panic_any_decoder() {
    let limits = WireLimits::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let seeds: Vec<Vec<u8>> = vec![
        map_msg(CellEncoding::RosI8).encode_to_vec(),
        map_msg(CellEncoding::RleRosI8).encode_to_vec(),
        encode::robot_pose(&rid("r1"), 1, 1, Pose2::default()).encode_to_vec(),
    ];
    for round in 0..20_000 {
        let bytes: Vec<u8> = if round % 2 == 0 {
            let n = rng.random_range(0..256);
            (0..n).map(|_| rng.random()).collect()
        } else {
            // Mutations of valid messages reach deeper into the validators.
            let mut b = seeds[round % seeds.len()].clone();
            for _ in 0..rng.random_range(1..6) {
                let i = rng.random_range(0..b.len());
                b[i] = rng.random();
            }
            b
        };
        let _ = validate::pose(&bytes);
        let _ = validate::map_update(&bytes, &limits);
        let _ = validate::joint_map_update(&bytes, &limits);
        let _ = validate::goal_assignment(&bytes, &limits);
        let _ = validate::lockstep_barrier(&bytes, &limits);
        let _ = validate::agent_status(&bytes);
        let _ = validate::planner_status(&bytes);
    }
}
