//! `aim planner` and `aim sim`: read the config file, open the transport, run
//! until SIGINT or SIGTERM.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use aim_proto::keys::FleetKeys;
use aim_proto::RobotId;
use anyhow::Context;
use clap::Args;

#[derive(Args)]
pub struct ConfigArg {
    /// TOML config file (see deploy/).
    #[arg(long)]
    pub config: PathBuf,
    /// On exit, write a JSON report of what the process did to this file.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

fn write_report(path: &Option<PathBuf>, value: serde_json::Value) -> anyhow::Result<()> {
    if let Some(p) = path {
        std::fs::write(p, serde_json::to_string_pretty(&value)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

pub fn read_config<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// A flag set by SIGINT or SIGTERM (watched on a small tokio runtime).
pub fn stop_on_signal() -> anyhow::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            rt.block_on(async {
                let Ok(mut term) =
                    tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
                else {
                    return;
                };
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
                flag.store(true, Ordering::Relaxed);
            });
        })?;
    Ok(stop)
}

/// Waits until `stop` is set.
pub fn wait_for_stop(stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

pub fn planner(arg: ConfigArg) -> anyhow::Result<()> {
    let cfg: aim_server::PlannerProcessConfig = read_config(&arg.config)?;
    let keys = FleetKeys::new(RobotId::new(cfg.fleet.clone())?);
    let factory = crate::planners::for_service(&cfg.planner)?;
    let transport = aim_transport::open(&cfg.transport)?;
    let stop = stop_on_signal()?;
    #[cfg(feature = "observe")]
    let observer = crate::observe::for_planner(Arc::clone(&transport), &keys, &cfg)?;
    #[cfg(not(feature = "observe"))]
    if cfg.viewer.listen.is_some() || cfg.planner.record.is_some() {
        anyhow::bail!(
            "{}: [viewer] listen and [planner] record need the `observe` feature (this is a slim build)",
            arg.config.display()
        );
    }
    let report = aim_server::run(transport, &keys, &cfg.planner, factory.as_ref(), &stop);
    #[cfg(feature = "observe")]
    if let Some(o) = observer {
        crate::observe::log_report(&o.finish()?);
    }
    let report = report?;
    tracing::info!(
        decisions = report.decisions,
        complete = report.complete,
        rejected = report.counters.rejected_total(),
        "planner service stopped"
    );
    let [p50, p99] = report.decision_ms_percentiles([0.5, 0.99]);
    let analysis = report.analysis_ms_percentiles([0.5, 0.99]);
    let assign = report.assign_ms_percentiles([0.5, 0.99]);
    let received: serde_json::Map<String, serde_json::Value> = report
        .counters
        .received
        .iter()
        .map(|(k, (m, b))| {
            (
                k.to_string(),
                serde_json::json!({"messages": m, "bytes": b}),
            )
        })
        .collect();
    write_report(
        &arg.report,
        serde_json::json!({
            "decisions": report.decisions,
            "complete": report.complete,
            "decision_ms_p50": p50,
            "decision_ms_p99": p99,
            "analysis_ms_p50": analysis[0],
            "analysis_ms_p99": analysis[1],
            "assign_ms_p50": assign[0],
            "assign_ms_p99": assign[1],
            "received": received,
            "rejected": report.counters.rejected_total(),
            "rejected_by_kind": report.counters.rejected,
            "missions": report.missions + 1,
        }),
    )
}

pub fn sim(arg: ConfigArg) -> anyhow::Result<()> {
    let cfg: aim_sim_bridge::SimProcessConfig = read_config(&arg.config)?;
    let world = Arc::new(cfg.world.load()?);
    let transport = aim_transport::open(&cfg.transport)?;
    let stop = stop_on_signal()?;
    if cfg.sim.interface == aim_sim_bridge::SimInterface::Ros2 {
        if cfg.sim.mode != aim_sim_bridge::SimMode::RealTime {
            anyhow::bail!(
                "{}: ROS 2 robots run in real time ([sim] mode = \"lockstep\" needs interface = \"agents\")",
                arg.config.display()
            );
        }
        let robots = aim_sim_bridge::ros2::run(transport, &cfg.sim, world, &stop)
            .map_err(|e| anyhow::anyhow!("{}: {e}", arg.config.display()))?;
        for r in &robots {
            tracing::info!(
                namespace = r.namespace,
                distance_m = r.distance_m,
                collisions = r.collisions,
                "ROS 2 sim robot stopped"
            );
        }
        return write_report(&arg.report, serde_json::json!({ "ros2_robots": robots }));
    }
    // The fleet's own wire (ROS 2 robots speak ROS, not the fleet's keys).
    let keys = FleetKeys::new(RobotId::new(cfg.fleet.clone())?);
    match cfg.sim.mode {
        aim_sim_bridge::SimMode::RealTime => {
            let agents = aim_sim_bridge::run(transport, &keys, world, &cfg.sim, &stop)?;
            report_agents(&agents, &arg.report, serde_json::Value::Null)
        }
        aim_sim_bridge::SimMode::Lockstep => {
            let (agents, run) =
                aim_sim_bridge::run_lockstep(transport, &keys, world, &cfg.sim, &stop)?;
            println!(
                "lockstep: {} steps, coverage {:.4}, complete {}, {} planning boundaries",
                run.steps, run.coverage, run.complete, run.boundaries
            );
            report_agents(&agents, &arg.report, serde_json::to_value(&run)?)
        }
    }
}

fn report_agents(
    agents: &[aim_agent::Agent],
    report: &Option<PathBuf>,
    lockstep: serde_json::Value,
) -> anyhow::Result<()> {
    let mut map_updates = 0;
    let mut poses = 0;
    for a in agents {
        let c = a.counters();
        map_updates += c.map_updates_sent;
        poses += c.poses_sent;
        tracing::info!(robot = %a.id(), steps = c.steps, map_updates = c.map_updates_sent, rejected = c.rejected, "agent stopped");
    }
    write_report(
        report,
        serde_json::json!({"robots": agents.len(), "map_updates_sent": map_updates, "poses_sent": poses, "lockstep": lockstep}),
    )
}

pub fn agent(arg: ConfigArg) -> anyhow::Result<()> {
    let cfg: aim_agent::AgentProcessConfig = read_config(&arg.config)?;
    let keys = FleetKeys::new(RobotId::new(cfg.fleet.clone())?);
    let robot = RobotId::new(cfg.robot.clone())?;
    let file = arg.config.display();
    cfg.fleet_from_robot
        .validate()
        .map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
    // The backends this build has, by `[backend] kind`.
    match cfg.backend.kind.as_str() {
        "sim" => {
            let aim_sim_bridge::SimBackendConfig { world, sim } = cfg
                .backend
                .settings()
                .map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
            if !cfg.fleet_from_robot.is_identity() {
                anyhow::bail!(
                    "{file}: fleet_from_robot is for robots that report poses in a frame of their own; a simulated robot reports in the fleet frame"
                );
            }
            if sim.mode != aim_sim_bridge::SimMode::RealTime {
                anyhow::bail!(
                    "aim agent runs in real time only; lockstep mode is for aim sim (it steps every robot)"
                );
            }
            let transport = aim_transport::open(&cfg.transport)?;
            let stop = stop_on_signal()?;
            let world = Arc::new(world.load()?);
            let agents = aim_sim_bridge::run_robots(transport, &keys, world, &[robot], &sim, &stop)?;
            report_agents(&agents, &arg.report, serde_json::Value::Null)
        }
        "ros2" => {
            let ros: aim_ros2_bridge::Ros2BackendConfig = cfg
                .backend
                .settings()
                .map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
            // Every setting is checked before anything goes on the wire.
            ros.resolve(robot.as_str())
                .map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
            let transport = aim_transport::open(&cfg.transport)?;
            let stop = stop_on_signal()?;
            let backend =
                aim_ros2_bridge::Ros2Backend::connect(transport.as_ref(), robot.as_str(), &ros)
                    .map_err(|e| anyhow::anyhow!("robot {robot}: {e}"))?;
            let geometry = backend.geometry();
            let backend = aim_agent::Framed::new(backend, cfg.fleet_from_robot);
            let agent = aim_agent::Agent::new(
                transport.as_ref(),
                &keys,
                robot,
                geometry,
                Box::new(backend),
                ros.agent,
            )?;
            let mut agents = vec![agent];
            aim_agent::run_real_time(&mut agents, ros.rate_hz, &stop)?;
            report_agents(&agents, &arg.report, serde_json::Value::Null)
        }
        other => anyhow::bail!(
            "{file}: [backend] kind = {other:?} is not a backend of this build (it has: \"sim\", \"ros2\")"
        ),
    }
}

/// `aim router --config F`: the whole file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouterProcessConfig {
    /// `kind = "zenoh"` with `[transport.zenoh] mode = "router"` and the
    /// endpoints to listen on (and the TLS and access control of a secured
    /// fleet).
    pub transport: aim_transport::TransportConfig,
}

/// `aim router`: a Zenoh router in this process, for fleets whose robots
/// come and go (planner and robots are its clients), until SIGINT or SIGTERM.
pub fn router(arg: ConfigArg) -> anyhow::Result<()> {
    let cfg: RouterProcessConfig = read_config(&arg.config)?;
    let z = &cfg.transport.zenoh;
    if !matches!(
        cfg.transport.kind,
        aim_transport::TransportKind::Zenoh | aim_transport::TransportKind::ZenohShm
    ) || z.mode != Some(aim_transport::ZenohMode::Router)
    {
        anyhow::bail!(
            "{}: a router needs [transport] kind = \"zenoh\" and [transport.zenoh] mode = \"router\"",
            arg.config.display()
        );
    }
    if z.listen.is_empty() {
        anyhow::bail!(
            "{}: a router needs [transport.zenoh] listen endpoints",
            arg.config.display()
        );
    }
    let session = aim_transport::open(&cfg.transport)?;
    let stop = stop_on_signal()?;
    tracing::info!(listen = ?z.listen, tls = z.tls.is_some(), usrpwd = z.usrpwd.is_some(), acl = z.access_control_file.is_some(), "router up");
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    drop(session);
    tracing::info!("router stopped");
    write_report(&arg.report, serde_json::json!({"stopped": true}))
}
