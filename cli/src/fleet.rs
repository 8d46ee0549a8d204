//! `aim bench fleet`: N agents in real time, hosted by one or more `aim sim`
//! processes (same world, distinct robot ids), against one `aim planner`, for
//! each transport and N. Reports map updates sent (sims) vs delivered
//! (planner), the agents' achieved tick rate, decision latency (and its
//! analysis and assignment parts), planner CPU and peak RSS, and bytes per
//! second per robot.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use aim_sim_bridge::{BridgeConfig, SimProcessConfig, WorldSpec};
use aim_transport::{TransportConfig, TransportKind};
use anyhow::Context;
use clap::Args;

use crate::children::ChildGuard;

#[derive(Args)]
pub struct FleetArgs {
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "zenoh,zenoh-shm,iceoryx2"
    )]
    transports: Vec<TransportKind>,
    #[arg(long, value_delimiter = ',', default_value = "8,32,64,128")]
    robots: Vec<usize>,
    /// `aim sim` processes the agents are split over (0: one per 64 agents,
    /// at most one per core).
    #[arg(long, default_value_t = 0)]
    sims: usize,
    /// Seconds of running per case.
    #[arg(long, default_value_t = 20)]
    secs: u64,
    /// Agent ticks per second.
    #[arg(long, default_value_t = 10.0)]
    rate_hz: f64,
    #[arg(long, default_value = "target/aim-bench-fleet")]
    work_dir: PathBuf,
}

/// (utime + stime seconds, peak RSS MiB) of a live process (0 once gone).
fn cpu_and_peak_rss(pid: u32) -> (f64, f64) {
    crate::procfs::sample(pid).map_or((0.0, 0.0), |s| (s.cpu_secs, s.peak_rss_kib as f64 / 1024.0))
}

fn read_json(path: &Path) -> anyhow::Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(serde_json::from_str(&text)?)
}

pub fn run(args: FleetArgs) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.work_dir)?;
    let exe = std::env::current_exe()?;
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    println!("| transport | robots | sims | map updates sent | delivered | lost | agent ticks/s (of {}) | decision p50 ms | p99 ms | analysis p99 ms | assignment p99 ms | planner CPU % | planner peak RSS MiB | bytes/s per robot |", args.rate_hz);
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &kind in &args.transports {
        for &n in &args.robots {
            eprintln!(
                "bench fleet: {} with {n} robots for {} s ...",
                kind.name(),
                args.secs
            );
            let port = TransportConfig::free_loopback_port()?;
            let prefix = format!("aimfleet{}_{port}_", std::process::id());
            // The iceoryx2 defaults hold: the sim's agents share one
            // subscriber per service.
            let (listen, connect) = TransportConfig::loopback_pair(kind, port, &prefix);
            let dir = args.work_dir.join(format!("{}-{n}", kind.name()));
            std::fs::create_dir_all(&dir)?;
            let planner_cfg = aim_server::PlannerProcessConfig {
                fleet: "bench".into(),
                transport: listen,
                planner: aim_server::ServiceConfig::default(),
                viewer: aim_server::ViewerConfig::default(),
            };
            let sims = match args.sims {
                0 => n.div_ceil(64).clamp(1, cores),
                k => k.min(n.max(1)),
            };
            let pc = dir.join("planner.toml");
            let pr = dir.join("planner.json");
            std::fs::write(&pc, toml::to_string(&planner_cfg)?)?;
            let _ = std::fs::remove_file(&pr);
            let mut cmd = Command::new(&exe);
            cmd.arg("planner")
                .arg("--config")
                .arg(&pc)
                .arg("--report")
                .arg(&pr)
                .env("AIM_LOG", "warn");
            let mut planner = ChildGuard::spawn(cmd, "aim planner", &dir.join("planner.log"))?
                .with_grace(Duration::from_secs(20));
            std::thread::sleep(Duration::from_secs(1));
            let mut sim_procs = Vec::new();
            let mut sim_reports = Vec::new();
            for k in 0..sims {
                // Agents split as evenly as they go; one world, distinct ids
                // and starts.
                let robots = n / sims + usize::from(k < n % sims);
                let sim_cfg = SimProcessConfig {
                    fleet: "bench".into(),
                    transport: connect.clone(),
                    world: WorldSpec {
                        size_class: aim_mapping::generator::SizeClass::Large,
                        ..WorldSpec::default()
                    },
                    sim: BridgeConfig {
                        robots,
                        rate_hz: args.rate_hz,
                        seed: k as u64,
                        robot_prefix: if sims == 1 {
                            "robot".into()
                        } else {
                            format!("s{k}-robot")
                        },
                        ..BridgeConfig::default()
                    },
                };
                let sc = dir.join(format!("sim{k}.toml"));
                let sr = dir.join(format!("sim{k}.json"));
                std::fs::write(&sc, toml::to_string(&sim_cfg)?)?;
                let _ = std::fs::remove_file(&sr);
                let mut cmd = Command::new(&exe);
                cmd.arg("sim")
                    .arg("--config")
                    .arg(&sc)
                    .arg("--report")
                    .arg(&sr)
                    .env("AIM_LOG", "warn");
                sim_procs.push(
                    ChildGuard::spawn(cmd, "aim sim", &dir.join(format!("sim{k}.log")))?
                        .with_grace(Duration::from_secs(20)),
                );
                sim_reports.push(sr);
            }
            let (cpu0, _) = cpu_and_peak_rss(planner.id());
            let start = Instant::now();
            std::thread::sleep(Duration::from_secs(args.secs));
            let (cpu1, rss) = cpu_and_peak_rss(planner.id());
            let elapsed = start.elapsed().as_secs_f64();
            // Stop the senders first, let the last messages arrive, then the planner.
            for sim in &mut sim_procs {
                sim.stop();
            }
            std::thread::sleep(Duration::from_secs(2));
            planner.stop();
            let sim_json: anyhow::Result<Vec<_>> =
                sim_reports.iter().map(|r| read_json(r)).collect();
            let (p, s) = match (read_json(&pr), sim_json) {
                (Ok(p), Ok(s)) => (p, s),
                (p, s) => {
                    println!(
                        "| {} | {n} | {sims} | failed: {:?} {:?} | | | | | | | | | | |",
                        kind.name(),
                        p.err(),
                        s.err()
                    );
                    continue;
                }
            };
            let total = |key: &str| s.iter().map(|r| r[key].as_u64().unwrap_or(0)).sum::<u64>();
            let sent = total("map_updates_sent");
            // Ticks each agent made, over the run (start-up included): below
            // the rate, the sims fell behind.
            let ticks = total("poses_sent") as f64 / n as f64 / elapsed;
            let delivered = p["received"]["agent.map"]["messages"].as_u64().unwrap_or(0);
            let bytes = p["received"]["agent.map"]["bytes"].as_u64().unwrap_or(0)
                + p["received"]["agent.pose"]["bytes"].as_u64().unwrap_or(0);
            let ms = |key: &str| p[key].as_f64().unwrap_or(0.0);
            println!(
                "| {} | {n} | {sims} | {sent} | {delivered} | {} | {ticks:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0} | {:.0} | {:.0} |",
                kind.name(),
                sent.saturating_sub(delivered),
                ms("decision_ms_p50"),
                ms("decision_ms_p99"),
                ms("analysis_ms_p99"),
                ms("assign_ms_p99"),
                100.0 * (cpu1 - cpu0) / elapsed,
                rss,
                bytes as f64 / elapsed / n as f64,
            );
        }
    }
    Ok(())
}
