//! The secured fleet with real processes: `aim demo --secure` (mutual TLS,
//! the fleet's access control in every process) explores to completion while
//! a peer holding a certificate from the fleet's own CA, but not the
//! planner's, floods forged goal assignments; and `aim demo --secure --auth
//! usrpwd` (Zenoh user/password, every process a client of an `aim router`
//! that enforces the access control) does while a client with a valid
//! fleet password that is not the planner's does the same. Unsecured, such
//! goals sent the robots to an attacker's point and the planner declared
//! exploration complete at 70.7 % coverage.

use aim_proto::pb;
use std::process::Command;
use std::time::{Duration, Instant};

use aim_proto::{GoalSet, RobotGoal, RobotId};
use aim_transport::{TlsFiles, TransportConfig, UserPassword, ZenohMode};

fn aim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aim"))
}

/// Waits for `path` to exist (written by the demo before it starts its
/// processes).
fn wait_for(path: &std::path::Path, timeout: Duration) {
    let deadline = Instant::now() + timeout;
    while !path.exists() {
        assert!(
            Instant::now() < deadline,
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Kills the child if the test fails before it exits.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Goals for every demo robot to one corner, and "complete" every other time.
fn forged(decision_id: u64) -> Vec<u8> {
    let set = GoalSet {
        decision_id: 1_000_000 + decision_id,
        stamp_ns: aim_proto::now_ns(),
        planner: "hungarian".into(),
        goals: (0..3)
            .map(|r| RobotGoal {
                robot: RobotId::new(format!("robot{r}")).expect("id"),
                target: aim_mapping::WorldPoint::new(0.5, 0.5),
                cluster_id: None,
            })
            .collect(),
        complete: decision_id.is_multiple_of(2),
        boundary: 0,
        joint_map_seq: 0,
        hold: Vec::new(),
    };
    prost::Message::encode_to_vec(&aim_proto::encode::goal_assignment(&set))
}

/// Publishes forged goal assignments from `session` every 25 ms until the
/// demo exits (at most 120 s); its exit status and how many were sent.
fn flood_until_done(
    demo: &mut KillOnDrop,
    session: &dyn aim_transport::Transport,
) -> (std::process::ExitStatus, u64) {
    let goals = session
        .publisher("aim/demo/planner/goals")
        .expect("publisher");
    let mut sent = 0u64;
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if let Some(status) = demo.0.try_wait().expect("wait") {
            return (status, sent);
        }
        assert!(Instant::now() < deadline, "the demo did not finish");
        goals.put(&forged(sent)).expect("put");
        sent += 1;
        std::thread::sleep(Duration::from_millis(25));
    }
}

#[test]
fn forged_goals_from_a_certified_intruder_are_not_obeyed() {
    let scratch = tempfile::tempdir().expect("temp dir");
    let out = scratch.path().join("demo");
    let mut demo = KillOnDrop(
        aim()
            .args(["demo", "--secure", "--max-secs", "120", "--out"])
            .arg(&out)
            .env("AIM_LOG", "warn")
            .spawn()
            .expect("aim demo --secure"),
    );
    let certs = out.join("certs");
    wait_for(&out.join("planner.toml"), Duration::from_secs(60));
    // A certificate from the fleet's CA for an identity that is not the
    // planner (issued after the processes loaded the access control).
    let status = aim()
        .args(["certs", "add-robot", "--robot", "intruder", "--dir"])
        .arg(&certs)
        .status()
        .expect("aim certs");
    assert!(status.success());
    let planner: aim_server::PlannerProcessConfig =
        toml::from_str(&std::fs::read_to_string(out.join("planner.toml")).expect("read"))
            .expect("planner.toml");
    let mut cfg = TransportConfig::default();
    cfg.zenoh.connect = planner.transport.zenoh.listen.clone();
    cfg.zenoh.listen = vec!["quic/127.0.0.1:0".into()];
    cfg.zenoh.tls = Some(TlsFiles {
        ca: certs.join("ca.pem"),
        cert: certs.join("intruder.pem"),
        key: certs.join("intruder-key.pem"),
        verify_name_on_connect: true,
    });
    let intruder = aim_transport::open(&cfg).expect("the intruder's session");
    // A peer that trusts the fleet's CA but has no certificate of its own,
    // over QUIC to the same ports, hears nothing (if Zenoh lets it open a
    // session at all).
    let heard = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut plain = TransportConfig::default();
    plain.zenoh.connect = cfg.zenoh.connect.clone();
    plain.zenoh.config_json5 = Some(format!(
        "{{ transport: {{ link: {{ tls: {{ root_ca_certificate: {:?} }} }} }} }}",
        certs.join("ca.pem").display().to_string()
    ));
    let eavesdropper = aim_transport::open(&plain).ok();
    let _eavesdrop = eavesdropper.as_ref().map(|t| {
        let heard = std::sync::Arc::clone(&heard);
        t.subscribe(
            "aim/demo/**",
            Box::new(move |_| {
                heard.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }),
        )
        .expect("subscribe")
    });
    // Only an operator may steer the planner. The fleet's operator asks for
    // the status and is answered (so the planner's control is up); the
    // intruder's PAUSE is denied and gets no answer (a pause it got through
    // would stall the run and fail the demo).
    let control = |kind: pb::planner_command::Kind| {
        prost::Message::encode_to_vec(&pb::PlannerCommand {
            kind: kind as i32,
            ..pb::PlannerCommand::default()
        })
    };
    let mut op = cfg.clone();
    op.zenoh.listen = Vec::new();
    op.zenoh.tls = Some(TlsFiles {
        ca: certs.join("ca.pem"),
        cert: certs.join("operator.pem"),
        key: certs.join("operator-key.pem"),
        verify_name_on_connect: true,
    });
    let operator = aim_transport::open(&op).expect("the operator's session");
    let deadline = Instant::now() + Duration::from_secs(30);
    let answer = loop {
        let r = operator
            .get(
                "aim/demo/planner/control",
                Some(&control(pb::planner_command::Kind::Status)),
                Duration::from_secs(1),
            )
            .expect("get");
        if let Some(r) = r.first() {
            break <pb::PlannerCommandReply as prost::Message>::decode(r.payload.as_slice())
                .expect("reply");
        }
        assert!(Instant::now() < deadline, "the operator got no answer");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(answer.accepted, "{answer:?}");
    assert_eq!(answer.state, pb::PlannerState::Running as i32);
    let denied = intruder
        .get(
            "aim/demo/planner/control",
            Some(&control(pb::planner_command::Kind::Pause)),
            Duration::from_secs(2),
        )
        .expect("get");
    assert!(denied.is_empty(), "the intruder was answered: {denied:?}");
    let (exit, sent) = flood_until_done(&mut demo, intruder.as_ref());
    assert!(exit.success(), "aim demo --secure failed");
    assert!(sent > 50, "the intruder sent {sent} forged assignments");
    assert_eq!(
        heard.load(std::sync::atomic::Ordering::Relaxed),
        0,
        "a peer without a certificate received fleet messages"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
            .expect("json");
    assert_eq!(summary["secure"], true);
    assert_eq!(summary["complete"], true, "{summary}");
    let coverage = summary["coverage"].as_f64().expect("coverage");
    assert!(
        coverage >= 0.99,
        "completed at {coverage} coverage: {summary}"
    );
}

/// A client of the demo's router with this user and password file.
fn router_client(router: &str, user: &str, password_file: std::path::PathBuf) -> TransportConfig {
    let mut cfg = TransportConfig::default();
    cfg.zenoh.mode = Some(ZenohMode::Client);
    cfg.zenoh.connect = vec![router.to_owned()];
    cfg.zenoh.usrpwd = Some(UserPassword {
        user: Some(user.to_owned()),
        password_file: Some(password_file),
        dictionary_file: None,
    });
    cfg
}

#[test]
fn behind_a_router_with_passwords_forged_goals_from_a_fleet_member_are_not_obeyed() {
    let scratch = tempfile::tempdir().expect("temp dir");
    let out = scratch.path().join("demo");
    let mut demo = KillOnDrop(
        aim()
            .args([
                "demo",
                "--secure",
                "--auth",
                "usrpwd",
                "--max-secs",
                "120",
                "--out",
            ])
            .arg(&out)
            .env("AIM_LOG", "warn")
            .spawn()
            .expect("aim demo --secure --auth usrpwd"),
    );
    let certs = out.join("certs");
    wait_for(&out.join("planner.toml"), Duration::from_secs(60));
    let router: toml::Value =
        toml::from_str(&std::fs::read_to_string(out.join("router.toml")).expect("read"))
            .expect("router.toml");
    let endpoint = router["transport"]["zenoh"]["listen"][0]
        .as_str()
        .expect("the router's endpoint")
        .to_owned();
    // The demo's operator: a valid fleet user, but not the planner.
    let member = router_client(&endpoint, "operator", certs.join("operator.password"));
    let member = aim_transport::open(&member).expect("the operator's session");
    // The planner's name with a wrong password, and no credentials at all:
    // the router refuses both (Zenoh's open then waits on, so each tries in
    // a thread of its own; neither may have a session by the end).
    let wrong = scratch.path().join("wrong.password");
    std::fs::write(&wrong, "not-the-password\n").expect("write");
    let mut anonymous = TransportConfig::default();
    anonymous.zenoh.mode = Some(ZenohMode::Client);
    anonymous.zenoh.connect = vec![endpoint.clone()];
    let opened = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    for cfg in [router_client(&endpoint, "planner", wrong), anonymous] {
        let opened = std::sync::Arc::clone(&opened);
        std::thread::spawn(move || {
            if let Ok(session) = aim_transport::open(&cfg) {
                opened.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                std::thread::sleep(Duration::from_secs(600));
                drop(session);
            }
        });
    }
    let (exit, sent) = flood_until_done(&mut demo, member.as_ref());
    assert!(exit.success(), "aim demo --secure --auth usrpwd failed");
    assert!(sent > 50, "the member sent {sent} forged assignments");
    assert_eq!(
        opened.load(std::sync::atomic::Ordering::Relaxed),
        0,
        "a client with a wrong password or none opened a session"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
            .expect("json");
    assert_eq!(summary["auth"], "usrpwd", "{summary}");
    assert_eq!(summary["complete"], true, "{summary}");
    let coverage = summary["coverage"].as_f64().expect("coverage");
    assert!(
        coverage >= 0.99,
        "completed at {coverage} coverage: {summary}"
    );
}
