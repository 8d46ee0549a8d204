//! `aim sim`: N simulated robots, each driven by a real [`aim_agent::Agent`]
//! over the configured transport, in real time (a fixed tick rate).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_agent::{Agent, AgentConfig, AgentError, Reading, RobotBackend};
use aim_mapping::navigate::Action;
use aim_proto::keys::FleetKeys;
use aim_proto::RobotId;
use aim_transport::Transport;
use serde::{Deserialize, Serialize};

use crate::{SensorConfig, Simulator, World};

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
        }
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
    let ids = (0..cfg.robots)
        .map(|i| RobotId::new(format!("{}{i}", cfg.robot_prefix)))
        .collect::<Result<Vec<_>, _>>()?;
    run_robots(transport, keys, world, &ids, cfg, stop)
}

/// [`run`] with explicit robot ids (one simulated robot per id).
pub fn run_robots(
    transport: Arc<dyn Transport>,
    keys: &FleetKeys,
    world: Arc<World>,
    ids: &[RobotId],
    cfg: &BridgeConfig,
    stop: &AtomicBool,
) -> Result<Vec<Agent>, AgentError> {
    let starts = world
        .sample_starts(ids.len(), cfg.seed)
        .map_err(|e| AgentError::Backend(e.to_string()))?;
    let sim = Simulator::new(Arc::clone(&world), &starts, cfg.sensor, cfg.seed)
        .map_err(|e| AgentError::Backend(e.to_string()))?;
    let sim = Arc::new(Mutex::new(sim));
    let mut agents = Vec::with_capacity(ids.len());
    for (i, id) in ids.iter().enumerate() {
        let id = id.clone();
        let backend = Box::new(SimBackend {
            sim: Arc::clone(&sim),
            robot: i,
        });
        agents.push(Agent::new(
            transport.as_ref(),
            keys,
            id,
            *world.truth.geometry(),
            backend,
            cfg.agent,
        )?);
    }
    tracing::info!(
        robots = cfg.robots,
        world = world.name,
        rate_hz = cfg.rate_hz,
        "sim-bridge up"
    );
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
