//! `aim sim`: N simulated robots, each driven by a real [`aim_agent::Agent`]
//! over the configured transport, in real time (a fixed tick rate) or in
//! lockstep (the world waits for the planner at every planning boundary,
//! and a run is step-for-step the in-process environment's episode).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_agent::{Agent, AgentConfig, AgentError, BoundaryAnswer, Reading, RobotBackend};
use aim_mapping::navigate::Action;
use aim_proto::keys::FleetKeys;
use aim_proto::RobotId;
use aim_transport::Transport;
use serde::{Deserialize, Serialize};

use crate::{HorizonTracker, SensorConfig, Simulator, World};

/// One robot of a shared simulator seen as hardware.
pub struct SimBackend {
    sim: Arc<Mutex<Simulator>>,
    robot: usize,
}

impl RobotBackend for SimBackend {
    fn read(&mut self) -> Result<Reading, String> {
        let mut sim = self
            .sim
            .lock()
            .map_err(|_| "simulator lock poisoned".to_owned())?;
        let r = sim
            .read(self.robot)
            .ok_or_else(|| format!("no robot {}", self.robot))?;
        Ok(Reading {
            pose: r.pose,
            scan: r.scan,
        })
    }

    fn act(&mut self, action: Action) -> Result<bool, String> {
        let mut sim = self
            .sim
            .lock()
            .map_err(|_| "simulator lock poisoned".to_owned())?;
        Ok(sim.act(self.robot, action))
    }
}

/// How simulated time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SimMode {
    /// Every agent ticks at `rate_hz`; the planner plans on its own timer.
    #[default]
    RealTime,
    /// Deterministic: at each planning boundary the world publishes a
    /// `LockstepBarrier` and waits for the planner's answer; horizons end as
    /// in the in-process environment (arrival, stuck, `horizon_steps`). Needs
    /// `lockstep = true` on the planner.
    Lockstep,
}

/// `[sim.lockstep]` settings (the in-process environment's defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LockstepConfig {
    pub max_steps: u64,
    pub horizon_steps: u32,
    pub stuck_steps: u32,
    /// A barrier is resent this often until the planner answers, ms.
    pub resend_ms: u64,
    /// Give up (with an error) when the planner has not answered a barrier
    /// for this long, seconds.
    pub answer_timeout_s: f64,
}

impl Default for LockstepConfig {
    fn default() -> Self {
        let env = crate::EnvConfig::default();
        Self {
            max_steps: env.max_steps,
            horizon_steps: env.horizon_steps,
            stuck_steps: env.stuck_steps,
            resend_ms: 500,
            answer_timeout_s: 60.0,
        }
    }
}

/// What a lockstep run did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LockstepReport {
    pub steps: u64,
    /// Explored explorable free area / explorable area, from the union of
    /// the robots' own maps (what the in-process environment measures).
    pub coverage: f64,
    /// The planner reported exploration complete (otherwise the step limit
    /// or a stop ended the run).
    pub complete: bool,
    pub boundaries: u64,
}

/// `[sim]` settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    pub robots: usize,
    /// Agent ticks per second (every robot acts once per tick).
    pub rate_hz: f64,
    /// Seed of the start positions and sensor noise.
    pub seed: u64,
    /// Robot ids are `<prefix><index>`.
    pub robot_prefix: String,
    pub sensor: SensorConfig,
    pub agent: AgentConfig,
    pub mode: SimMode,
    pub lockstep: LockstepConfig,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            robots: 3,
            rate_hz: 20.0,
            seed: 0,
            robot_prefix: "robot".into(),
            sensor: SensorConfig::default(),
            agent: AgentConfig::default(),
            mode: SimMode::RealTime,
            lockstep: LockstepConfig::default(),
        }
    }
}

impl BridgeConfig {
    /// `<robot_prefix>0 .. <robot_prefix>N-1`.
    pub fn robot_ids(&self) -> Result<Vec<RobotId>, aim_proto::WireError> {
        (0..self.robots)
            .map(|i| RobotId::new(format!("{}{i}", self.robot_prefix)))
            .collect()
    }
}

/// Hosts the robots until `stop` is set; returns the agents' final state.
pub fn run(
    transport: Arc<dyn Transport>,
    keys: &FleetKeys,
    world: Arc<World>,
    cfg: &BridgeConfig,
    stop: &AtomicBool,
) -> Result<Vec<Agent>, AgentError> {
    let ids = cfg.robot_ids()?;
    run_robots(transport, keys, world, &ids, cfg, stop)
}

/// One simulated robot per id, each a real agent.
fn start_agents(
    transport: &dyn Transport,
    keys: &FleetKeys,
    world: &Arc<World>,
    ids: &[RobotId],
    cfg: &BridgeConfig,
) -> Result<(Vec<Agent>, Vec<aim_mapping::Pose2>), AgentError> {
    let starts = world
        .sample_starts(ids.len(), cfg.seed)
        .map_err(|e| AgentError::Backend(e.to_string()))?;
    let sim = Simulator::new(Arc::clone(world), &starts, cfg.sensor, cfg.seed)
        .map_err(|e| AgentError::Backend(e.to_string()))?;
    let sim = Arc::new(Mutex::new(sim));
    let mut agents = Vec::with_capacity(ids.len());
    for (i, id) in ids.iter().enumerate() {
        let backend = Box::new(SimBackend {
            sim: Arc::clone(&sim),
            robot: i,
        });
        agents.push(Agent::new(
            transport,
            keys,
            id.clone(),
            *world.truth.geometry(),
            backend,
            cfg.agent,
        )?);
    }
    tracing::info!(
        robots = ids.len(),
        world = world.name,
        mode = ?cfg.mode,
        rate_hz = cfg.rate_hz,
        "sim-bridge up"
    );
    Ok((agents, starts))
}

/// [`run`] with explicit robot ids (one simulated robot per id), real time.
pub fn run_robots(
    transport: Arc<dyn Transport>,
    keys: &FleetKeys,
    world: Arc<World>,
    ids: &[RobotId],
    cfg: &BridgeConfig,
    stop: &AtomicBool,
) -> Result<Vec<Agent>, AgentError> {
    let (mut agents, _) = start_agents(transport.as_ref(), keys, &world, ids, cfg)?;
    let period = Duration::from_secs_f64(1.0 / cfg.rate_hz.max(0.1));
    let mut next = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        for agent in &mut agents {
            agent.tick()?;
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            // Running behind: do not try to catch up in a burst.
            next = now;
        }
    }
    Ok(agents)
}

/// Lockstep mode: runs until the planner reports exploration complete, the
/// step limit, or `stop`. Robots are `<prefix>0..<prefix>N-1`, in this order
/// everywhere (barriers, the planner's robot order, stepping).
pub fn run_lockstep(
    transport: Arc<dyn Transport>,
    keys: &FleetKeys,
    world: Arc<World>,
    cfg: &BridgeConfig,
    stop: &AtomicBool,
) -> Result<(Vec<Agent>, LockstepReport), AgentError> {
    let ids = cfg.robot_ids()?;
    let (mut agents, starts) = start_agents(transport.as_ref(), keys, &world, &ids, cfg)?;
    let barrier_pub = transport.publisher(&keys.sim_barrier())?;
    let (explorable, explorable_cells) = world.explorable(&starts);
    let lc = cfg.lockstep;
    let g = *world.truth.geometry();
    let tolerance_cells = (cfg.agent.goal_tolerance_m / g.resolution_m) as f32;
    let mut report = LockstepReport {
        steps: 0,
        coverage: 0.0,
        complete: false,
        boundaries: 0,
    };
    'run: while !stop.load(Ordering::Relaxed) {
        report.boundaries += 1;
        let boundary = report.boundaries;
        let asked = Instant::now();
        let mut sent: Option<Instant> = None;
        let answer = loop {
            if stop.load(Ordering::Relaxed) {
                break 'run;
            }
            if sent.is_none_or(|t| t.elapsed() >= Duration::from_millis(lc.resend_ms.max(10))) {
                if sent.is_some() {
                    // Unanswered: the planner may have missed the robots'
                    // data (it subscribed late or restarted). Send it again.
                    for a in &mut agents {
                        a.republish()?;
                    }
                }
                let barrier = aim_proto::Barrier {
                    boundary,
                    step: report.steps,
                    robots: agents
                        .iter()
                        .map(|a| {
                            let (pose_seq, map_seq) = a.last_seqs();
                            (a.id().clone(), pose_seq, map_seq)
                        })
                        .collect(),
                };
                let msg = aim_proto::encode::lockstep_barrier(&barrier, aim_proto::now_ns());
                barrier_pub.put(&prost::Message::encode_to_vec(&msg))?;
                sent = Some(Instant::now());
            }
            let answers: Vec<Option<BoundaryAnswer>> = agents
                .iter_mut()
                .map(|a| a.poll_boundary(boundary))
                .collect();
            if answers.iter().all(Option::is_some) {
                break answers.contains(&Some(BoundaryAnswer::Complete));
            }
            if asked.elapsed().as_secs_f64() > lc.answer_timeout_s {
                return Err(AgentError::Backend(format!(
                    "lockstep: no answer from the planner to barrier {} within {} s \
                     (is `aim planner` running with lockstep = true on the same fleet?)",
                    boundary, lc.answer_timeout_s
                )));
            }
            std::thread::sleep(Duration::from_micros(200));
        };
        if answer {
            report.complete = true;
            break;
        }
        let start: Vec<f32> = agents.iter_mut().map(|a| a.begin_horizon()).collect();
        let mut horizon = HorizonTracker::new(start, tolerance_cells, lc.stuck_steps);
        for _ in 0..lc.horizon_steps {
            let mut end = false;
            for (r, agent) in agents.iter_mut().enumerate() {
                let d = agent.step_in_horizon()?;
                end |= horizon.update(r, d);
            }
            report.steps += 1;
            if report.steps >= lc.max_steps {
                break 'run;
            }
            if end {
                break;
            }
        }
    }
    // Coverage as the environment counts it: explorable cells that are free
    // in the fusion of the robots' maps.
    let explored = (0..g.len())
        .filter(|&i| {
            explorable[i]
                && agents.iter().map(|a| a.local_map().cells()[i]).fold(
                    aim_mapping::CellState::Unknown,
                    aim_mapping::CellState::fuse,
                ) == aim_mapping::CellState::Free
        })
        .count();
    report.coverage = explored as f64 / explorable_cells.max(1) as f64;
    tracing::info!(
        steps = report.steps,
        coverage = report.coverage,
        complete = report.complete,
        "lockstep run finished"
    );
    Ok((agents, report))
}

/// Which world `aim sim` simulates: a map file, or the procedural generator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldSpec {
    /// map_server YAML or dungeon PNG; empty for a procedural world.
    pub map: Option<std::path::PathBuf>,
    pub size_class: aim_mapping::generator::SizeClass,
    pub world_seed: u64,
}

impl Default for WorldSpec {
    fn default() -> Self {
        Self {
            map: None,
            size_class: aim_mapping::generator::SizeClass::Medium,
            world_seed: 0,
        }
    }
}

impl WorldSpec {
    pub fn load(&self) -> Result<World, crate::SimError> {
        match &self.map {
            Some(path) => World::from_file(path, aim_mapping::mapfile::LoadOptions::default()),
            None => World::procedural(self.size_class, self.world_seed),
        }
    }
}

/// The whole `aim sim` config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SimProcessConfig {
    pub fleet: String,
    pub transport: aim_transport::TransportConfig,
    pub world: WorldSpec,
    pub sim: BridgeConfig,
}

/// The whole `aim agent` config file: one robot. The only backend today is a
/// simulated robot (`[backend] kind = "sim"`); a hardware backend implements
/// `aim_agent::RobotBackend` and plugs in here.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentProcessConfig {
    pub fleet: String,
    /// This robot's id (1-64 characters of [A-Za-z0-9_-]).
    pub robot: String,
    pub transport: aim_transport::TransportConfig,
    pub backend: BackendConfig,
}

impl Default for AgentProcessConfig {
    fn default() -> Self {
        Self {
            fleet: "fleet".into(),
            robot: "robot0".into(),
            transport: aim_transport::TransportConfig::default(),
            backend: BackendConfig::default(),
        }
    }
}

/// `[backend]`: where the agent's sensor and motors are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "lowercase")]
pub enum BackendConfig {
    /// A simulated robot in `world` (its start sampled with `sim.seed`).
    Sim { world: WorldSpec, sim: BridgeConfig },
}

impl Default for BackendConfig {
    fn default() -> Self {
        BackendConfig::Sim {
            world: WorldSpec::default(),
            sim: BridgeConfig::default(),
        }
    }
}
