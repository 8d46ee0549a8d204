//! Lockstep mode, the world's side: at each planning boundary the world
//! publishes a `LockstepBarrier`, waits for the planner's answer through every
//! agent, then steps the horizon as the in-process environment does.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use aim_agent::{Agent, AgentError, BoundaryAnswer};
use aim_proto::keys::FleetKeys;
use aim_sim::{HorizonTracker, World};
use aim_transport::Transport;
use serde::{Deserialize, Serialize};

use crate::realtime::start_agents;
use crate::BridgeConfig;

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
        let env = aim_sim::EnvConfig::default();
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
    // Coverage as the environment counts it, on the fusion of the robots' maps.
    report.coverage = aim_sim::coverage(&explorable, explorable_cells, |i| {
        agents.iter().map(|a| a.local_map().cells()[i]).fold(
            aim_mapping::CellState::Unknown,
            aim_mapping::CellState::fuse,
        ) == aim_mapping::CellState::Free
    });
    tracing::info!(
        steps = report.steps,
        coverage = report.coverage,
        complete = report.complete,
        "lockstep run finished"
    );
    Ok((agents, report))
}
