//! Real-time mode: every agent ticks at a fixed rate; the planner plans on
//! its own timer.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use aim_agent::{Agent, AgentError};
use aim_proto::keys::FleetKeys;
use aim_proto::RobotId;
use aim_sim::{Simulator, World};
use aim_transport::Transport;

use crate::{BridgeConfig, SimBackend};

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
pub(crate) fn start_agents(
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
    aim_agent::run_real_time(&mut agents, cfg.rate_hz, stop)?;
    Ok(agents)
}
