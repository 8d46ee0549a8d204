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
    config: PathBuf,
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

pub fn planner(arg: ConfigArg) -> anyhow::Result<()> {
    let cfg: aim_server::PlannerProcessConfig = read_config(&arg.config)?;
    let keys = FleetKeys::new(RobotId::new(cfg.fleet.clone())?);
    let transport = aim_transport::open(&cfg.transport)?;
    let stop = stop_on_signal()?;
    let report = aim_server::run(
        transport,
        &keys,
        &cfg.planner,
        &|n, c| aim_planners::classical(n, c),
        &stop,
    )?;
    tracing::info!(
        decisions = report.decisions,
        complete = report.complete,
        rejected = report.counters.rejected_total(),
        "planner service stopped"
    );
    Ok(())
}

pub fn sim(arg: ConfigArg) -> anyhow::Result<()> {
    let cfg: aim_sim::bridge::SimProcessConfig = read_config(&arg.config)?;
    let keys = FleetKeys::new(RobotId::new(cfg.fleet.clone())?);
    let world = Arc::new(cfg.world.load()?);
    let transport = aim_transport::open(&cfg.transport)?;
    let stop = stop_on_signal()?;
    let agents = aim_sim::bridge::run(transport, &keys, world, &cfg.sim, &stop)?;
    for a in &agents {
        let c = a.counters();
        tracing::info!(robot = %a.id(), steps = c.steps, map_updates = c.map_updates_sent, rejected = c.rejected, "agent stopped");
    }
    Ok(())
}

pub fn agent(arg: ConfigArg) -> anyhow::Result<()> {
    let cfg: aim_sim::bridge::AgentProcessConfig = read_config(&arg.config)?;
    let keys = FleetKeys::new(RobotId::new(cfg.fleet.clone())?);
    let robot = RobotId::new(cfg.robot.clone())?;
    let transport = aim_transport::open(&cfg.transport)?;
    let stop = stop_on_signal()?;
    let aim_sim::bridge::BackendConfig::Sim { world, sim } = &cfg.backend;
    let world = Arc::new(world.load()?);
    let agents = aim_sim::bridge::run_robots(transport, &keys, world, &[robot], sim, &stop)?;
    for a in &agents {
        let c = a.counters();
        tracing::info!(robot = %a.id(), steps = c.steps, map_updates = c.map_updates_sent, rejected = c.rejected, "agent stopped");
    }
    Ok(())
}
