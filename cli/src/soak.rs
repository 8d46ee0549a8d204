//! `aim bench soak`: exploration missions in a loop against one planner
//! process, with the sim (the agents) and the planner killed (SIGKILL) and
//! restarted mid-mission on a schedule, sampling RSS, threads and open file
//! descriptors of both processes all along.
//!
//! A mission: an `aim sim` on the soak's world (starts drawn from the
//! mission's number) explores until the planner reports complete, then
//! leaves; the planner, seeing the whole fleet gone after completion, starts
//! the next mission afresh when the next sim's robots arrive
//! (`PlannerStatus.mission`). What must hold: every mission completes (at 95 %
//! coverage or more, measured by the planner against the ground truth) within
//! its timeout, after every restart, and the planner's memory stays flat.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_mapping::generator::SizeClass;
use aim_mapping::render::{robot_colour, LinePlot, Series};
use aim_proto::keys::FleetKeys;
use aim_proto::{validate, RobotId};
use aim_sim_bridge::{BridgeConfig, SimProcessConfig, WorldSpec};
use aim_transport::{TransportConfig, TransportKind};
use anyhow::Context;
use clap::Args;

use crate::children::ChildGuard;

#[derive(Args)]
pub struct SoakArgs {
    /// Run missions for this long.
    #[arg(long, default_value_t = 60.0)]
    minutes: f64,
    /// Stop after this many missions, if that comes first.
    #[arg(long)]
    missions: Option<u64>,
    /// zenoh (tcp loopback) or zenoh-shm.
    #[arg(long, default_value = "zenoh")]
    transport: TransportKind,
    #[arg(long, default_value_t = 3)]
    robots: usize,
    /// Size class of the procedural world every mission explores.
    #[arg(long, default_value = "small")]
    size_class: SizeClass,
    #[arg(long, default_value_t = 0)]
    world_seed: u64,
    #[arg(long, default_value = "hungarian")]
    planner: String,
    /// Agent ticks per second.
    #[arg(long, default_value_t = 40.0)]
    rate_hz: f64,
    /// Every this many missions, kill the sim (SIGKILL) once the planner
    /// reports 40 % coverage, and start it again (0: never).
    #[arg(long, default_value_t = 2)]
    agent_kill_every: u64,
    /// Every this many missions, kill the planner (SIGKILL) at 60 %
    /// coverage, and start it again (0: never).
    #[arg(long, default_value_t = 10)]
    planner_kill_every: u64,
    /// A mission that takes longer fails the soak.
    #[arg(long, default_value_t = 300)]
    mission_timeout_secs: u64,
    /// Sampling period of the process figures.
    #[arg(long, default_value_t = 1000)]
    sample_ms: u64,
    #[arg(long, default_value = "aim-soak")]
    out: PathBuf,
}

/// The newest `PlannerStatus`, as the soak's observer saw it.
#[derive(Debug, Clone, Copy, Default)]
struct Status {
    robots: usize,
    complete: bool,
    coverage: f64,
    mission: u64,
    /// Statuses seen (all planner lifetimes).
    received: u64,
}

/// The processes being sampled (pids of the current planner and sim).
#[derive(Default)]
struct Pids {
    planner: Option<u32>,
    sim: Option<u32>,
}

/// Where the soak is: mission number and planner lifetime, for the samples.
#[derive(Default, Clone, Copy)]
struct Phase {
    mission: u64,
    planner_life: u64,
}

struct Soak {
    args: SoakArgs,
    exe: PathBuf,
    planner_path: PathBuf,
    sim_cfg: SimProcessConfig,
    status: Arc<Mutex<Status>>,
    pids: Arc<Mutex<Pids>>,
    phase: Arc<Mutex<Phase>>,
    started: Instant,
}

/// One mission's outcome (a row of `missions.csv`).
struct MissionRow {
    mission: u64,
    secs: f64,
    coverage: f64,
    agent_restarts: u32,
    planner_restarts: u32,
    /// `PlannerStatus.mission` at completion (counted per planner lifetime).
    planner_mission: u64,
}

impl Soak {
    fn status(&self) -> Status {
        self.status.lock().map(|s| *s).unwrap_or_default()
    }

    /// Waits until `ok` holds for the newest status, or fails after
    /// `timeout` saying what it waited for.
    fn wait(
        &self,
        what: &str,
        timeout: Duration,
        children: &mut [&mut ChildGuard],
        ok: impl Fn(&Status) -> bool,
    ) -> anyhow::Result<Status> {
        let deadline = Instant::now() + timeout;
        loop {
            for c in children.iter_mut() {
                c.check_running()?;
            }
            let s = self.status();
            if ok(&s) {
                return Ok(s);
            }
            if Instant::now() >= deadline {
                anyhow::bail!(
                    "soak: waited {timeout:?} for {what}; the planner's last status: {s:?}"
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn spawn_planner(&self, life: u64) -> anyhow::Result<ChildGuard> {
        let mut cmd = Command::new(&self.exe);
        cmd.arg("planner").arg("--config").arg(&self.planner_path);
        // What it received and rejected, written when it is stopped (not
        // when killed).
        cmd.arg("--report")
            .arg(self.args.out.join(format!("planner-{life}.json")));
        let log = self.args.out.join(format!("planner-{life}.log"));
        let child = ChildGuard::spawn(cmd, "aim planner", &log)?;
        if let Ok(mut p) = self.pids.lock() {
            p.planner = Some(child.id());
        }
        if let Ok(mut p) = self.phase.lock() {
            p.planner_life = life;
        }
        Ok(child)
    }

    /// The mission's sim; `restart` names its log `sim-restarted.log`
    /// (both logs are the current mission's).
    fn spawn_sim(&self, mission: u64, restart: bool) -> anyhow::Result<ChildGuard> {
        let mut cfg = self.sim_cfg.clone();
        cfg.sim.seed = mission;
        let path = self.args.out.join("sim.toml");
        std::fs::write(&path, toml::to_string(&cfg)?)?;
        let mut cmd = Command::new(&self.exe);
        cmd.arg("sim").arg("--config").arg(&path);
        let log = if restart {
            "sim-restarted.log"
        } else {
            "sim.log"
        };
        let child = ChildGuard::spawn(cmd, "aim sim", &self.args.out.join(log))?;
        if let Ok(mut p) = self.pids.lock() {
            p.sim = Some(child.id());
        }
        Ok(child)
    }

    /// One mission; `planner` is replaced when the schedule restarts it.
    fn mission(
        &self,
        m: u64,
        planner: &mut ChildGuard,
        planner_life: &mut u64,
    ) -> anyhow::Result<MissionRow> {
        let n = self.args.robots;
        let timeout = Duration::from_secs(self.args.mission_timeout_secs);
        let started = Instant::now();
        let left = |t: Duration| timeout.saturating_sub(t);
        if let Ok(mut p) = self.phase.lock() {
            p.mission = m;
        }
        let mut sim = self.spawn_sim(m, false)?;
        self.wait(
            &format!("mission {m} to start (all {n} robots, not complete)"),
            timeout,
            &mut [planner, &mut sim],
            |s| s.robots == n && !s.complete,
        )?;
        let (mut agent_restarts, mut planner_restarts) = (0, 0);
        if self.args.agent_kill_every > 0 && m.is_multiple_of(self.args.agent_kill_every) {
            self.wait(
                "40 % coverage before killing the sim",
                left(started.elapsed()),
                &mut [planner, &mut sim],
                |s| s.coverage >= 0.4 || s.complete,
            )?;
            sim.kill();
            self.wait(
                "the killed sim's robots to leave",
                left(started.elapsed()),
                &mut [planner],
                |s| s.robots == 0,
            )?;
            sim = self.spawn_sim(m, true)?;
            agent_restarts += 1;
        }
        if self.args.planner_kill_every > 0 && m.is_multiple_of(self.args.planner_kill_every) {
            self.wait(
                "60 % coverage before killing the planner",
                left(started.elapsed()),
                &mut [planner, &mut sim],
                |s| s.coverage >= 0.6 || s.complete,
            )?;
            let seen = self.status().received;
            planner.kill();
            *planner_life += 1;
            *planner = self.spawn_planner(*planner_life)?;
            // The new planner's first status.
            self.wait(
                "the restarted planner's first status",
                left(started.elapsed()),
                &mut [planner, &mut sim],
                |s| s.received > seen,
            )?;
            planner_restarts += 1;
        }
        let done = self.wait(
            &format!("mission {m} to complete"),
            left(started.elapsed()),
            &mut [planner, &mut sim],
            |s| s.robots == n && s.complete,
        )?;
        let secs = started.elapsed().as_secs_f64();
        if done.coverage < 0.95 {
            anyhow::bail!(
                "mission {m} was declared complete at {:.1} % coverage (the planner's own figure against the ground truth)",
                done.coverage * 100.0
            );
        }
        // The mission is over: the fleet leaves.
        sim.stop();
        if let Ok(mut p) = self.pids.lock() {
            p.sim = None;
        }
        self.wait(
            "the fleet to leave after completion",
            Duration::from_secs(30),
            &mut [planner],
            |s| s.robots == 0,
        )?;
        Ok(MissionRow {
            mission: m,
            secs,
            coverage: done.coverage,
            agent_restarts,
            planner_restarts,
            planner_mission: done.mission,
        })
    }
}

/// Samples the current planner and sim every `period` into `soak.csv`
/// until `stop`.
fn sampler(
    path: &Path,
    period: Duration,
    pids: Arc<Mutex<Pids>>,
    phase: Arc<Mutex<Phase>>,
    started: Instant,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<std::thread::JoinHandle<()>> {
    let mut csv = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        csv,
        "secs,mission,planner_life,process,pid,rss_kib,peak_rss_kib,threads,open_fds,cpu_secs"
    )?;
    Ok(std::thread::Builder::new()
        .name("soak-sampler".into())
        .spawn(move || {
            let mut next = Instant::now();
            while !stop.load(Ordering::Relaxed) {
                let (planner, sim) = pids.lock().map(|p| (p.planner, p.sim)).unwrap_or_default();
                let ph = phase.lock().map(|p| *p).unwrap_or_default();
                let secs = started.elapsed().as_secs_f64();
                for (name, pid) in [("planner", planner), ("sim", sim)] {
                    if let Some(s) = pid.and_then(crate::procfs::sample) {
                        let _ = writeln!(
                            csv,
                            "{secs:.2},{},{},{name},{},{},{},{},{},{:.2}",
                            ph.mission,
                            ph.planner_life,
                            pid.unwrap_or(0),
                            s.rss_kib,
                            s.peak_rss_kib,
                            s.threads,
                            s.open_fds,
                            s.cpu_secs
                        );
                    }
                }
                let _ = csv.flush();
                next += period;
                std::thread::sleep(next.saturating_duration_since(Instant::now()));
            }
        })?)
}

/// A sample row read back from `soak.csv`.
struct Sample {
    secs: f64,
    planner_life: u64,
    process: String,
    pid: u32,
    rss_kib: f64,
    threads: f64,
    open_fds: f64,
}

fn read_samples(path: &Path) -> anyhow::Result<Vec<Sample>> {
    let text = std::fs::read_to_string(path)?;
    let mut out = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < 10 {
            continue;
        }
        let num = |i: usize| f[i].parse::<f64>().unwrap_or(f64::NAN);
        out.push(Sample {
            secs: num(0),
            planner_life: f[2].parse().unwrap_or(0),
            process: f[3].to_owned(),
            pid: f[4].parse().unwrap_or(0),
            rss_kib: num(5),
            threads: num(7),
            open_fds: num(8),
        });
    }
    Ok(out)
}

/// Least-squares slope of y over x.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if n < 2.0 {
        return 0.0;
    }
    let (mx, my) = (
        points.iter().map(|p| p.0).sum::<f64>() / n,
        points.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for &(x, y) in points {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
    }
    if sxx > 0.0 {
        sxy / sxx
    } else {
        0.0
    }
}

/// Per process lifetime: duration, RSS at the start and the end (medians of
/// the first and last tenth after a one-minute warm-up, or of the whole
/// lifetime if shorter), the RSS trend, and the largest thread and file
/// descriptor counts.
fn lifetimes(samples: &[Sample], process: &str) -> Vec<serde_json::Value> {
    let mut pids: Vec<u32> = Vec::new();
    for s in samples.iter().filter(|s| s.process == process) {
        if pids.last() != Some(&s.pid) {
            pids.push(s.pid);
        }
    }
    pids.into_iter()
        .map(|pid| {
            let mine: Vec<&Sample> = samples
                .iter()
                .filter(|s| s.process == process && s.pid == pid)
                .collect();
            let t0 = mine.first().map_or(0.0, |s| s.secs);
            let t1 = mine.last().map_or(0.0, |s| s.secs);
            let warm: Vec<&Sample> = if t1 - t0 > 120.0 {
                mine.iter()
                    .copied()
                    .filter(|s| s.secs >= t0 + 60.0)
                    .collect()
            } else {
                mine.clone()
            };
            let tenth = (warm.len() / 10).max(1);
            let mib = |v: &[&Sample]| {
                let r: Vec<f64> = v.iter().map(|s| s.rss_kib / 1024.0).collect();
                aim_stats::median(&r)
            };
            let first = mib(&warm[..tenth.min(warm.len())]);
            let last = mib(&warm[warm.len().saturating_sub(tenth)..]);
            let trend: Vec<(f64, f64)> = warm
                .iter()
                .map(|s| (s.secs / 3600.0, s.rss_kib / 1024.0))
                .collect();
            serde_json::json!({
                "pid": pid,
                "planner_life": mine.first().map_or(0, |s| s.planner_life),
                "minutes": (t1 - t0) / 60.0,
                "samples": mine.len(),
                "rss_mib_start": first,
                "rss_mib_end": last,
                "rss_mib_max": mine.iter().map(|s| s.rss_kib / 1024.0).fold(0.0, f64::max),
                "rss_mib_per_hour": slope(&trend),
                "threads_max": mine.iter().map(|s| s.threads).fold(0.0, f64::max),
                "threads_end": mine.last().map_or(0.0, |s| s.threads),
                "open_fds_max": mine.iter().map(|s| s.open_fds).fold(0.0, f64::max),
                "open_fds_end": mine.last().map_or(0.0, |s| s.open_fds),
            })
        })
        .collect()
}

pub fn run(args: SoakArgs) -> anyhow::Result<()> {
    if matches!(args.transport, TransportKind::Iceoryx2) {
        anyhow::bail!("bench soak runs over zenoh or zenoh-shm (its kills test liveliness and reconnection over the network)");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let fleet = format!("soak{}", std::process::id());
    let keys = FleetKeys::new(RobotId::new(fleet.clone())?);
    let port = TransportConfig::free_loopback_port()?;
    let prefix = format!("aimsoak{}_", std::process::id());
    let (listen, connect) = TransportConfig::loopback_pair(args.transport, port, &prefix);
    let world = WorldSpec {
        map: None,
        size_class: args.size_class,
        world_seed: args.world_seed,
    };
    let planner_cfg = aim_server::PlannerProcessConfig {
        fleet: fleet.clone(),
        transport: listen,
        planner: aim_server::ServiceConfig {
            planner: args.planner.clone(),
            ground_truth: Some(world.clone()),
            ..Default::default()
        },
        viewer: aim_server::ViewerConfig::default(),
    };
    let planner_path = args.out.join("planner.toml");
    std::fs::write(&planner_path, toml::to_string(&planner_cfg)?)?;
    let sim_cfg = SimProcessConfig {
        fleet,
        transport: connect.clone(),
        world,
        sim: BridgeConfig {
            robots: args.robots,
            rate_hz: args.rate_hz,
            ..Default::default()
        },
    };
    let soak = Soak {
        exe: std::env::current_exe()?,
        planner_path,
        sim_cfg,
        status: Arc::default(),
        pids: Arc::default(),
        phase: Arc::default(),
        started: Instant::now(),
        args,
    };
    let samples_path = soak.args.out.join("soak.csv");
    let stop = Arc::new(AtomicBool::new(false));
    let sampler = sampler(
        &samples_path,
        Duration::from_millis(soak.args.sample_ms.max(100)),
        Arc::clone(&soak.pids),
        Arc::clone(&soak.phase),
        soak.started,
        Arc::clone(&stop),
    )?;

    let mut planner_life = 1;
    let mut planner = soak.spawn_planner(planner_life)?;
    let observer = aim_transport::open(&connect)?;
    let status = Arc::clone(&soak.status);
    let _sub = observer.subscribe(
        &keys.planner_status(),
        Box::new(move |s| {
            if let (Ok(st), Ok(mut o)) = (validate::planner_status(s.payload), status.lock()) {
                *o = Status {
                    robots: st.robots.len(),
                    complete: st.complete,
                    coverage: st.coverage,
                    mission: st.mission,
                    received: o.received + 1,
                };
            }
        }),
    )?;

    let deadline = Duration::from_secs_f64(soak.args.minutes.max(0.0) * 60.0);
    let mut rows: Vec<MissionRow> = Vec::new();
    let mut failure: Option<String> = None;
    let bar = indicatif::ProgressBar::new(deadline.as_secs().max(1));
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} soak [{elapsed_precise}] {bar:30} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut m = 0;
    while soak.started.elapsed() < deadline && soak.args.missions.is_none_or(|n| m < n) {
        m += 1;
        match soak.mission(m, &mut planner, &mut planner_life) {
            Ok(row) => {
                bar.set_position(soak.started.elapsed().as_secs());
                bar.set_message(format!(
                    "mission {m}: {:.1} s, coverage {:.1} %, planner mission {}",
                    row.secs,
                    row.coverage * 100.0,
                    soak.status().mission
                ));
                rows.push(row);
            }
            Err(e) => {
                failure = Some(format!("mission {m}: {e:#}"));
                break;
            }
        }
    }
    bar.finish_and_clear();
    drop(planner);
    stop.store(true, Ordering::Relaxed);
    let _ = sampler.join();

    let mut csv = std::fs::File::create(soak.args.out.join("missions.csv"))?;
    writeln!(
        csv,
        "mission,secs,coverage,agent_restarts,planner_restarts,planner_mission"
    )?;
    for r in &rows {
        writeln!(
            csv,
            "{},{:.2},{:.4},{},{},{}",
            r.mission, r.secs, r.coverage, r.agent_restarts, r.planner_restarts, r.planner_mission
        )?;
    }
    let samples = read_samples(&samples_path)?;
    let planner_lives = lifetimes(&samples, "planner");
    let sim_lives = lifetimes(&samples, "sim");
    let secs: Vec<f64> = rows.iter().map(|r| r.secs).collect();
    let summary = serde_json::json!({
        "minutes": soak.started.elapsed().as_secs_f64() / 60.0,
        "missions_completed": rows.len(),
        "failure": failure,
        "agent_restarts": rows.iter().map(|r| r.agent_restarts).sum::<u32>(),
        "planner_restarts": rows.iter().map(|r| r.planner_restarts).sum::<u32>(),
        "mission_secs_median": aim_stats::median(&secs),
        "min_coverage": rows.iter().map(|r| r.coverage).fold(f64::INFINITY, f64::min),
        "planner": planner_lives,
        "sim_peak_rss_mib_first": sim_lives.first().map(|l| l["rss_mib_max"].clone()),
        "sim_peak_rss_mib_last": sim_lives.last().map(|l| l["rss_mib_max"].clone()),
        "sim_threads_max": sim_lives.iter().map(|l| l["threads_max"].as_f64().unwrap_or(0.0)).fold(0.0, f64::max),
        "sim_open_fds_max": sim_lives.iter().map(|l| l["open_fds_max"].as_f64().unwrap_or(0.0)).fold(0.0, f64::max),
        "sim_lifetimes": sim_lives.len(),
    });
    std::fs::write(
        soak.args.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    plot(&soak.args.out, &samples)?;

    println!("| planner lifetime | minutes | RSS MiB start → end (max) | RSS trend MiB/h | threads max (end) | open fds max (end) |");
    println!("|---:|---:|---|---:|---:|---:|");
    for l in summary["planner"].as_array().into_iter().flatten() {
        println!(
            "| {} | {:.1} | {:.1} → {:.1} ({:.1}) | {:+.2} | {} ({}) | {} ({}) |",
            l["planner_life"],
            l["minutes"].as_f64().unwrap_or(0.0),
            l["rss_mib_start"].as_f64().unwrap_or(0.0),
            l["rss_mib_end"].as_f64().unwrap_or(0.0),
            l["rss_mib_max"].as_f64().unwrap_or(0.0),
            l["rss_mib_per_hour"].as_f64().unwrap_or(0.0),
            l["threads_max"],
            l["threads_end"],
            l["open_fds_max"],
            l["open_fds_end"],
        );
    }
    println!(
        "{} missions in {:.1} min ({} sim kills, {} planner kills), median {:.1} s a mission, lowest final coverage {:.1} %; wrote soak.csv, missions.csv, summary.json, soak.svg to {}",
        rows.len(),
        summary["minutes"].as_f64().unwrap_or(0.0),
        summary["agent_restarts"],
        summary["planner_restarts"],
        summary["mission_secs_median"].as_f64().unwrap_or(0.0),
        summary["min_coverage"].as_f64().unwrap_or(0.0) * 100.0,
        soak.args.out.display()
    );
    if let Some(f) = failure {
        anyhow::bail!("soak failed at {f}");
    }
    Ok(())
}

/// RSS over time of every planner and sim lifetime (`soak.svg`).
fn plot(out: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let mut planner = Vec::new();
    let mut sim = Vec::new();
    for s in samples {
        let p = (s.secs / 60.0, s.rss_kib / 1024.0);
        match s.process.as_str() {
            "planner" => planner.push(p),
            _ => sim.push(p),
        }
    }
    let x_max = samples.iter().map(|s| s.secs / 60.0).fold(1.0, f64::max);
    let y_max = samples
        .iter()
        .map(|s| s.rss_kib / 1024.0)
        .fold(1.0, f64::max)
        * 1.1;
    let series = [
        Series {
            label: "aim planner (one line; drops at its restarts)".into(),
            points: planner,
            colour: robot_colour(0),
        },
        Series {
            label: "aim sim (restarted every mission)".into(),
            points: sim,
            colour: robot_colour(1),
        },
    ];
    let plot = LinePlot {
        title: "aim bench soak: resident memory",
        x_label: "minutes",
        y_label: "RSS, MiB",
        series: &series,
        x_max,
        y_max,
    };
    std::fs::write(out.join("soak.svg"), plot.svg())?;
    Ok(())
}
