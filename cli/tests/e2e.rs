//! End to end with real processes: `aim demo` starts `aim planner` and `aim sim`
//! as separate OS processes over a real transport and must explore a small
//! procedural world to completion.

use std::process::Command;

fn demo(transport: &str, seed: u64) -> serde_json::Value {
    demo_with(transport, seed, "hungarian")
}

fn demo_with(transport: &str, seed: u64, planner: &str) -> serde_json::Value {
    demo_args(transport, seed, planner, &[])
}

fn demo_args(transport: &str, seed: u64, planner: &str, extra: &[&str]) -> serde_json::Value {
    let scratch = tempfile::Builder::new()
        .prefix(&format!("aim-e2e-{transport}-{planner}-"))
        .tempdir()
        .expect("temp dir");
    let out = scratch.path().join("demo");
    let status = Command::new(env!("CARGO_BIN_EXE_aim"))
        .args([
            "demo",
            "--transport",
            transport,
            "--size-class",
            "small",
            "--robots",
            "3",
        ])
        .args([
            "--seed",
            &seed.to_string(),
            "--max-secs",
            "240",
            "--rate-hz",
            "40",
            "--planner",
            planner,
        ])
        .args(extra)
        .arg("--out")
        .arg(&out)
        .env("AIM_LOG", "warn")
        .status()
        .expect("aim demo runs");
    assert!(status.success(), "aim demo exited with {status:?}");
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json written");
    for f in ["map.png", "coverage.png"] {
        assert!(out.join(f).exists(), "{f} written");
    }
    let summary: serde_json::Value = serde_json::from_str(&text).expect("json");
    summary
}

fn check(summary: &serde_json::Value, transport: &str) {
    assert_eq!(summary["transport"], transport);
    assert_eq!(summary["complete"], true, "{summary}");
    assert!(
        summary["coverage"].as_f64().unwrap_or(0.0) > 0.95,
        "{summary}"
    );
    assert_eq!(summary["rejected"], 0, "{summary}");
    // The planner, told the ground truth, reports the same SPEC coverage
    // of its joint map as the demo measures on the copy it receives.
    let planner = summary["planner_coverage"].as_f64().unwrap_or(-1.0);
    let demo = summary["coverage"].as_f64().unwrap_or(0.0);
    assert!(
        (planner - demo).abs() < 0.01 && planner <= 1.0,
        "planner coverage {planner} vs demo {demo}: {summary}"
    );
    assert!(summary["steps"].as_u64().unwrap_or(0) > 0);
    for key in ["robots", "planner", "wall_secs", "topics"] {
        assert!(!summary[key].is_null(), "summary has {key}");
    }
}

#[test]
fn zenoh_tcp_loopback_explores_a_small_world() {
    check(&demo("zenoh", 1), "zenoh");
}

#[test]
fn iceoryx2_explores_a_small_world() {
    check(&demo("iceoryx2", 2), "iceoryx2");
}

#[test]
fn zenoh_shm_explores_a_small_world() {
    check(&demo("zenoh-shm", 3), "zenoh-shm");
}

#[test]
fn the_shipped_aim_model_explores_a_small_world() {
    let summary = demo_with("zenoh", 4, "aim");
    check(&summary, "zenoh");
    assert_eq!(summary["planner"], "aim");
}

/// A child that dies ends the demo at once with a failure and the child's
/// own last words (its log is kept next to the results), instead of a demo
/// that waits out `--max-secs` for a planner that is gone.
#[test]
fn a_demo_whose_planner_fails_stops_with_the_planners_log() {
    let scratch = tempfile::tempdir().expect("temp dir");
    let out = scratch.path().join("demo");
    let result = Command::new(env!("CARGO_BIN_EXE_aim"))
        .args(["demo", "--planner", "warp-drive", "--max-secs", "3600"])
        .arg("--out")
        .arg(&out)
        .env("AIM_LOG", "warn")
        .output()
        .expect("aim demo runs");
    assert!(!result.status.success(), "the demo failed");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("aim planner exited early"), "{stderr}");
    assert!(
        stderr.contains("unknown planner \"warp-drive\""),
        "{stderr}"
    );
    let log = std::fs::read_to_string(out.join("planner.log")).expect("planner.log kept");
    assert!(log.contains("unknown planner"), "{log}");
}

/// `aim demo --robot-interface ros2`: every robot a simulated ROS 2 robot
/// over rmw_zenoh, each joined to the fleet by its own `aim agent` process
/// with the ROS 2 backend, in its own odometry frame (cmd_vel and Nav2-goal
/// robots both).
#[test]
fn ros2_robots_explore_a_small_world() {
    let summary = demo_args("zenoh", 0, "hungarian", &["--robot-interface", "ros2"]);
    check(&summary, "zenoh");
}
