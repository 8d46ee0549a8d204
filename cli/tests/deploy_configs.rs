//! The process config files in `deploy/` parse with the typed structs (unknown
//! keys are errors).

use std::path::Path;

fn read(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn planner_toml_parses() {
    let cfg: aim_server::PlannerProcessConfig =
        toml::from_str(&read("planner.toml")).expect("planner.toml");
    assert_eq!(cfg.planner.planner, "hungarian");
    assert!(aim_planners::classical(&cfg.planner.planner, cfg.planner.classical).is_ok());
    // The file shows the defaults of the limits.
    assert_eq!(cfg.planner.limits, aim_server::FleetLimits::default());
    // No live view and no recording unless asked for.
    assert_eq!(cfg.viewer.listen, None);
    assert_eq!(cfg.planner.record, None);
    let view: aim_server::PlannerProcessConfig = toml::from_str(&read("planner.toml").replace(
        "# listen = \"127.0.0.1:8765\"",
        "listen = \"127.0.0.1:8765\"",
    ))
    .expect("planner.toml with the viewer on");
    assert_eq!(view.viewer.listen.as_deref(), Some("127.0.0.1:8765"));
    assert_eq!(
        cfg.transport.zenoh.max_message_bytes,
        aim_transport::ZenohConfig::default().max_message_bytes
    );
}

#[test]
fn the_foxglove_layout_is_json_with_the_derived_topics() {
    let layout: serde_json::Value =
        serde_json::from_str(&read("foxglove-layout.json")).expect("foxglove-layout.json");
    let text = layout.to_string();
    for topic in aim_observe::DERIVED_TOPICS {
        assert!(
            text.contains(&format!("\"{topic}\"")),
            "the layout shows {topic}"
        );
    }
    assert!(layout["layout"].is_object(), "a panel arrangement");
}

#[test]
fn sim_toml_parses() {
    let cfg: aim_sim_bridge::SimProcessConfig =
        toml::from_str(&read("sim.toml")).expect("sim.toml");
    assert_eq!(cfg.sim.robots, 3);
    assert!(cfg.world.load().is_ok());
}

#[test]
fn unknown_keys_are_rejected() {
    let bad = format!("{}\nspeed_of_light = 3\n", read("planner.toml"));
    assert!(toml::from_str::<aim_server::PlannerProcessConfig>(&bad).is_err());
}

#[test]
fn agent_toml_parses() {
    let cfg: aim_agent::AgentProcessConfig =
        toml::from_str(&read("agent.toml")).expect("agent.toml");
    assert_eq!(cfg.robot, "robot0");
    assert_eq!(cfg.backend.kind, "sim");
    let sim: aim_sim_bridge::SimBackendConfig = cfg.backend.settings().expect("[backend]");
    assert!(sim.world.load().is_ok());
}

#[test]
fn unknown_backend_keys_are_the_backends_errors() {
    let bad = read("agent.toml").replace("[backend.world]", "warp_drive = true\n\n[backend.world]");
    let cfg: aim_agent::AgentProcessConfig = toml::from_str(&bad).expect("the agent reads it");
    let err = cfg
        .backend
        .settings::<aim_sim_bridge::SimBackendConfig>()
        .expect_err("the sim backend rejects it");
    assert!(err.contains("warp_drive"), "{err}");
}

#[test]
fn secured_configs_parse() {
    let planner: aim_server::PlannerProcessConfig =
        toml::from_str(&read("secure/planner.toml")).expect("secure/planner.toml");
    let tls = planner.transport.zenoh.tls.expect("tls");
    assert!(tls.cert.ends_with("planner.pem"));
    assert!(planner.transport.zenoh.access_control_file.is_some());
    let agent: aim_agent::AgentProcessConfig =
        toml::from_str(&read("secure/agent.toml")).expect("secure/agent.toml");
    assert!(agent.transport.zenoh.tls.is_some());
    assert!(agent
        .transport
        .zenoh
        .connect
        .iter()
        .all(|e| e.starts_with("quic/")));
}

#[test]
fn router_configs_parse() {
    for name in [
        "router.toml",
        "secure/router.toml",
        "secure/usrpwd/router.toml",
    ] {
        let text = read(name);
        let cfg: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let transport: aim_transport::TransportConfig = cfg["transport"]
            .clone()
            .try_into()
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            transport.zenoh.mode,
            Some(aim_transport::ZenohMode::Router),
            "{name}"
        );
        assert!(!transport.zenoh.listen.is_empty(), "{name}");
    }
}

#[test]
fn user_password_configs_parse() {
    let planner: aim_server::PlannerProcessConfig =
        toml::from_str(&read("secure/usrpwd/planner.toml")).expect("planner.toml");
    let auth = planner.transport.zenoh.usrpwd.expect("usrpwd");
    assert_eq!(auth.user.as_deref(), Some("planner"));
    assert!(auth
        .password_file
        .is_some_and(|p| p.ends_with("planner.password")));
    assert_eq!(
        planner.transport.zenoh.mode,
        Some(aim_transport::ZenohMode::Client)
    );
    let agent: aim_agent::AgentProcessConfig =
        toml::from_str(&read("secure/usrpwd/agent.toml")).expect("agent.toml");
    let auth = agent.transport.zenoh.usrpwd.expect("usrpwd");
    assert_eq!(auth.user.as_deref(), Some(agent.robot.as_str()));
    let router: toml::Table =
        toml::from_str(&read("secure/usrpwd/router.toml")).expect("router.toml");
    let transport: aim_transport::TransportConfig =
        router["transport"].clone().try_into().expect("[transport]");
    assert!(transport
        .zenoh
        .usrpwd
        .and_then(|u| u.dictionary_file)
        .is_some_and(|d| d.ends_with("passwords.txt")));
}

#[test]
fn agent_ros2_toml_parses_and_shows_the_defaults() {
    let cfg: aim_agent::AgentProcessConfig =
        toml::from_str(&read("agent-ros2.toml")).expect("agent-ros2.toml");
    assert_eq!(cfg.backend.kind, "ros2");
    assert!(!cfg.fleet_from_robot.is_identity());
    let ros: aim_ros2_bridge::Ros2BackendConfig = cfg.backend.settings().expect("[backend]");
    assert_eq!(ros, aim_ros2_bridge::Ros2BackendConfig::default());
    let r = ros.resolve(&cfg.robot).expect("valid");
    assert_eq!(r.node.namespace, "/robot1");
    assert_eq!((r.geometry.width, r.geometry.height), (500, 500));
}

#[test]
fn robot_ids_that_are_not_ros_names_are_config_errors() {
    let ros = aim_ros2_bridge::Ros2BackendConfig::default();
    for bad in ["robot-1", "1robot", "a__b"] {
        let err = ros.resolve(bad).expect_err(bad);
        assert!(
            err.contains("not a valid ROS name") && err.contains("namespace"),
            "{err}"
        );
    }
    // With a namespace of its own, any fleet robot id is fine.
    let named = aim_ros2_bridge::Ros2BackendConfig {
        namespace: "/robot_1".into(),
        ..ros.clone()
    };
    assert_eq!(
        named.resolve("robot-1").expect("ok").node.namespace,
        "/robot_1"
    );
    for (key, cfg) in [
        (
            "distro",
            aim_ros2_bridge::Ros2BackendConfig {
                distro: "iron".into(),
                ..ros.clone()
            },
        ),
        (
            "scan_topic",
            aim_ros2_bridge::Ros2BackendConfig {
                scan_topic: "my-scan".into(),
                ..ros.clone()
            },
        ),
        (
            "max_linear_mps",
            aim_ros2_bridge::Ros2BackendConfig {
                max_linear_mps: f64::NAN,
                ..ros.clone()
            },
        ),
        (
            "[backend.map]",
            aim_ros2_bridge::Ros2BackendConfig {
                map: aim_ros2_bridge::MapExtent {
                    resolution_m: 0.0,
                    ..Default::default()
                },
                ..ros.clone()
            },
        ),
    ] {
        let err = cfg.resolve("robot1").expect_err(key);
        assert!(err.contains(key), "{key}: {err}");
    }
}

#[test]
fn sim_ros2_toml_parses() {
    let cfg: aim_sim_bridge::SimProcessConfig =
        toml::from_str(&read("sim-ros2.toml")).expect("sim-ros2.toml");
    assert_eq!(cfg.sim.interface, aim_sim_bridge::SimInterface::Ros2);
    assert_eq!(cfg.sim.ros2, aim_sim_bridge::ros2::Ros2Interface::default());
    assert!(cfg.world.load().is_ok());
}
