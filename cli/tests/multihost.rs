//! Planner, router and robots on different hosts: each in its own network
//! namespace, joined by veth pairs (real QUIC across interfaces, not
//! loopback), secured with mutual TLS and the fleet's access control, and
//! exploring to completion. The closest this machine gets to a laptop, a
//! router and robots on a LAN.
//!
//! Topology (addresses only inside namespaces this test creates):
//!
//! ```text
//!   planner 10.201.1.2 --veth-- 10.201.1.1 router 10.201.2.1 --veth-- 10.201.2.2 sim (3 robots)
//! ```
//!
//! Needs root and iproute2 (`ip netns`), as CI has.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use aim_tests::Proc;

/// Network namespaces and links made by this test, removed on drop.
struct Hosts {
    names: Vec<String>,
}

fn ip(args: &[&str]) {
    let out = Command::new("ip")
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("ip {args:?}: {e} (this test needs iproute2)"));
    assert!(
        out.status.success(),
        "ip {args:?}: {} (this test needs root)",
        String::from_utf8_lossy(&out.stderr)
    );
}

impl Hosts {
    /// `planner`, `router` and `sim` namespaces, wired as in the module doc.
    fn new(tag: &str) -> Self {
        let names: Vec<String> = ["p", "r", "s"]
            .iter()
            .map(|h| format!("aim{tag}{h}"))
            .collect();
        let hosts = Self { names };
        for n in &hosts.names {
            let _ = Command::new("ip").args(["netns", "del", n]).output();
            ip(&["netns", "add", n]);
            ip(&["-n", n, "link", "set", "lo", "up"]);
        }
        let [p, r, s] = [&hosts.names[0], &hosts.names[1], &hosts.names[2]];
        for (host, subnet, a, b) in [(p, 1, "vp", "vrp"), (s, 2, "vs", "vrs")] {
            let (a, b) = (format!("{a}{tag}"), format!("{b}{tag}"));
            ip(&[
                "link", "add", &a, "netns", host, "type", "veth", "peer", "name", &b, "netns", r,
            ]);
            ip(&[
                "-n",
                host,
                "addr",
                "add",
                &format!("10.201.{subnet}.2/24"),
                "dev",
                &a,
            ]);
            ip(&[
                "-n",
                r,
                "addr",
                "add",
                &format!("10.201.{subnet}.1/24"),
                "dev",
                &b,
            ]);
            ip(&["-n", host, "link", "set", &a, "up"]);
            ip(&["-n", r, "link", "set", &b, "up"]);
        }
        hosts
    }

    /// `aim <args>` inside host `i`, its log (stderr) in `log`.
    fn spawn(&self, i: usize, name: &str, args: &[&str], config: &Path, log: &Path) -> Proc {
        let file = std::fs::File::create(log).expect("log file");
        Proc::spawn(
            name,
            Command::new("ip")
                .args(["netns", "exec", &self.names[i], env!("CARGO_BIN_EXE_aim")])
                .args(args)
                .arg("--config")
                .arg(config)
                .env("AIM_LOG", "info")
                .stderr(file),
        )
        .expect("spawn")
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // Deleting a namespace deletes its veth ends (and their peers).
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "del", n]).output();
        }
    }
}

fn aim(args: &[&str], dir: &Path) {
    let status = Command::new(env!("CARGO_BIN_EXE_aim"))
        .args(args)
        .arg("--dir")
        .arg(dir)
        .status()
        .expect("aim certs");
    assert!(status.success(), "aim {args:?}");
}

/// The `[transport]` of a secured process: `mode`, endpoints, its identity.
fn transport(certs: &Path, name: &str, mode: &str, endpoints: &str) -> String {
    format!(
        "[transport]\nkind = \"zenoh\"\n[transport.zenoh]\nmode = \"{mode}\"\n{endpoints}\nmulticast_scouting = false\naccess_control_file = {acl:?}\n[transport.zenoh.tls]\nca = {ca:?}\ncert = {cert:?}\nkey = {key:?}\n",
        acl = certs.join("acl.json5"),
        ca = certs.join("ca.pem"),
        cert = certs.join(format!("{name}.pem")),
        key = certs.join(format!("{name}-key.pem")),
    )
}

fn write(path: PathBuf, text: String) -> PathBuf {
    std::fs::write(&path, text).expect("write config");
    path
}

#[test]
fn planner_router_and_robots_on_separate_hosts_explore_to_completion() {
    let tag = format!("{}", std::process::id() % 100_000);
    let hosts = Hosts::new(&tag);
    let scratch = tempfile::tempdir().expect("temp dir");
    let dir = scratch.path();
    let certs = dir.join("certs");
    // The fleet: planner, a router valid for both its addresses, and the sim
    // speaking for its three robots.
    aim(
        &["certs", "init", "--fleet", "lan", "--host", "10.201.1.2"],
        &certs,
    );
    aim(
        &[
            "certs",
            "add-router",
            "--name",
            "router",
            "--host",
            "10.201.1.1",
            "--host",
            "10.201.2.1",
        ],
        &certs,
    );
    aim(
        &[
            "certs",
            "add-robot",
            "--robot",
            "robot0,robot1,robot2",
            "--name",
            "sim",
            "--simulator",
            "--host",
            "10.201.2.2",
        ],
        &certs,
    );
    let router = write(
        dir.join("router.toml"),
        transport(
            &certs,
            "router",
            "router",
            "listen = [\"quic/10.201.1.1:7447\", \"quic/10.201.2.1:7447\"]",
        ),
    );
    let planner = write(
        dir.join("planner.toml"),
        format!(
            "fleet = \"lan\"\n{}[planner]\nplanner = \"hungarian\"\ncycle_ms = 300\n",
            transport(
                &certs,
                "planner",
                "client",
                "connect = [\"quic/10.201.1.1:7447\"]"
            )
        ),
    );
    let sim = write(
        dir.join("sim.toml"),
        format!(
            "fleet = \"lan\"\n{}[world]\nsize_class = \"medium\"\nworld_seed = 3\n[sim]\nrobots = 3\nrate_hz = 40.0\nseed = 2\n",
            transport(&certs, "sim", "client", "connect = [\"quic/10.201.2.1:7447\"]")
        ),
    );
    let planner_log = dir.join("planner.log");
    let report = dir.join("planner.json");
    let _router = hosts.spawn(1, "router", &["router"], &router, &dir.join("router.log"));
    let mut planner_proc = hosts.spawn(
        0,
        "planner",
        &["planner", "--report", report.to_str().expect("utf-8 path")],
        &planner,
        &planner_log,
    );
    let _sim = hosts.spawn(2, "sim", &["sim"], &sim, &dir.join("sim.log"));
    let deadline = Instant::now() + Duration::from_secs(240);
    loop {
        let log = std::fs::read_to_string(&planner_log).unwrap_or_default();
        if log.contains("exploration complete") {
            break;
        }
        if Instant::now() > deadline {
            panic!(
                "no completion across the hosts; planner log:\n{log}\nsim log:\n{}\nrouter log:\n{}",
                std::fs::read_to_string(dir.join("sim.log")).unwrap_or_default(),
                std::fs::read_to_string(dir.join("router.log")).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let status = planner_proc
        .terminate(Duration::from_secs(20))
        .expect("the planner stops on SIGTERM");
    assert!(status.success());
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("json");
    assert_eq!(r["complete"], true, "{r}");
    assert_eq!(r["rejected"], 0, "{r}");
    let poses = r["received"]["agent.pose"]["messages"]
        .as_u64()
        .unwrap_or(0);
    assert!(
        poses > 100,
        "the planner heard the robots across the hosts: {r}"
    );
}
