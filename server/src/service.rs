use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use aim_mapping::analysis::analyze;
use aim_mapping::{CellState, FastMarching, OccupancyGrid, Pose2, WorldPoint};
use aim_planners::{Planner, PlannerConfig, PlannerError, PlannerView};
use aim_proto::encode::{self, MapUpdateParts};
use aim_proto::keys::FleetKeys;
use aim_proto::pb;
use aim_proto::validate::WireLimits;
use aim_proto::{now_ns, GoalSet, RobotGoal, RobotId};
use aim_transport::{Publisher, Transport};
use prost::Message;

use crate::events::{self, Event};
use crate::{Counters, ServiceConfig, ServiceError};

/// Builds the configured planner by name.
pub type PlannerFactory<'a> =
    dyn Fn(&str, PlannerConfig) -> Result<Box<dyn Planner>, PlannerError> + 'a;

/// Cycles in which every robot holds before exploration counts as complete.
const HOLDING_CYCLES_DONE: u32 = 3;

/// What a run of the service did.
#[derive(Debug, Clone, Default)]
pub struct ServiceReport {
    pub decisions: u64,
    pub complete: bool,
    pub counters: Counters,
    pub decision_ms: Vec<f64>,
}

impl ServiceReport {
    /// A percentile (0..1) of the decision latencies, milliseconds (0 before any).
    pub fn decision_ms_percentile(&self, p: f64) -> f64 {
        let mut sorted = self.decision_ms.clone();
        sorted.sort_by(f64::total_cmp);
        let Some(last) = sorted.len().checked_sub(1) else {
            return 0.0;
        };
        sorted[(last as f64 * p.clamp(0.0, 1.0)).round() as usize]
    }
}

struct Robot {
    pose: Option<Pose2>,
    last_seq: Option<u64>,
    alive: bool,
    trajectory: Vec<WorldPoint>,
}

impl Robot {
    fn new() -> Self {
        Self {
            pose: None,
            last_seq: None,
            alive: false,
            trajectory: Vec::new(),
        }
    }
}

fn put(
    publisher: &dyn Publisher,
    msg: &impl Message,
    counters: &mut Counters,
    topic: &'static str,
) -> Result<(), ServiceError> {
    let len = msg.encoded_len();
    publisher.put_with(len, &mut |buf| msg.encode_raw(buf))?;
    counters.sent(topic, len);
    Ok(())
}

/// Runs the planner service until `stop` is set.
pub fn run(
    transport: Arc<dyn Transport>,
    keys: &FleetKeys,
    cfg: &ServiceConfig,
    factory: &PlannerFactory<'_>,
    stop: &AtomicBool,
) -> Result<ServiceReport, ServiceError> {
    let mut planner = factory(&cfg.planner, cfg.classical)?;
    let goals_pub = transport.publisher(&keys.planner_goals())?;
    let map_pub = transport.publisher(&keys.planner_map())?;
    let status_pub = transport.publisher(&keys.planner_status())?;
    let (tx, rx) = std::sync::mpsc::sync_channel::<Event>(8192);
    let _subs = events::subscribe(transport.as_ref(), keys, tx, WireLimits::default())?;
    let _token = transport.declare_token(&keys.alive_planner())?;
    tracing::info!(planner = cfg.planner, transport = transport.kind(), fleet = %keys.fleet(), "planner service up");

    let mut report = ServiceReport::default();
    let mut robots: BTreeMap<RobotId, Robot> = BTreeMap::new();
    let mut joint: Option<OccupancyGrid> = None;
    let mut published: Option<OccupancyGrid> = None;
    let mut publications = 0u64;
    let mut goal_history: Vec<Vec<WorldPoint>> = Vec::new();
    let mut active_set: Vec<RobotId> = Vec::new();
    let mut fmm = FastMarching::new();
    let cycle = Duration::from_millis(cfg.cycle_ms.max(10));
    let status_period = Duration::from_millis(cfg.status_period_ms.max(100));
    let mut next_cycle = Instant::now() + cycle;
    let mut next_status = Instant::now();
    let mut status_seq = 0u64;
    let mut joint_seq = 0u64;
    let mut holding_cycles = 0u32;

    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        let wait = next_cycle
            .saturating_duration_since(now)
            .min(Duration::from_millis(50));
        // Wait for the first event, then take whatever else is queued.
        let first = rx.recv_timeout(wait).ok();
        for event in first
            .into_iter()
            .chain(std::iter::from_fn(|| rx.try_recv().ok()))
        {
            handle(
                event,
                &mut robots,
                &mut joint,
                &mut report.counters,
                cfg.max_robots,
            );
        }
        if Instant::now() >= next_status {
            next_status += status_period;
            status_seq += 1;
            let known_free_m2 = joint.as_ref().map_or(0.0, |j| {
                j.count(CellState::Free) as f64 * j.geometry().cell_area_m2()
            });
            let pct = |p: f64| report.decision_ms_percentile(p);
            let msg = pb::PlannerStatus {
                seq: status_seq,
                stamp_ns: now_ns(),
                planner: cfg.planner.clone(),
                robots: robots
                    .iter()
                    .filter(|(_, r)| r.alive)
                    .map(|(id, _)| id.to_string())
                    .collect(),
                known_free_m2,
                coverage: -1.0,
                frontier_clusters: 0,
                decisions: report.decisions,
                decision_ms_p50: pct(0.5),
                decision_ms_p99: pct(0.99),
                counters: report.counters.to_wire(),
                complete: report.complete,
            };
            put(
                status_pub.as_ref(),
                &msg,
                &mut report.counters,
                "planner.status",
            )?;
        }
        if Instant::now() < next_cycle {
            continue;
        }
        next_cycle += cycle;
        let Some(map) = joint.as_ref() else { continue };
        // Planning cycle over the robots that are alive and have a pose.
        let active: Vec<RobotId> = robots
            .iter()
            .filter(|(_, r)| r.alive && r.pose.is_some())
            .map(|(id, _)| id.clone())
            .collect();
        if active.is_empty() {
            continue;
        }
        if active != active_set {
            // Robot indices change: start the planner afresh (reassignment).
            tracing::info!(robots = active.len(), "fleet changed, reassigning");
            planner.reset();
            goal_history.clear();
            active_set = active.clone();
        }
        let poses: Vec<Pose2> = active.iter().filter_map(|id| robots[id].pose).collect();
        let positions: Vec<WorldPoint> = poses.iter().map(|p| p.position()).collect();
        let trajectories: Vec<Vec<WorldPoint>> = active
            .iter()
            .map(|id| robots[id].trajectory.clone())
            .collect();
        let t = Instant::now();
        let analysis = analyze(map, &positions, &cfg.analysis, &mut fmm);
        let view = PlannerView {
            joint: map,
            robots: &poses,
            passable: &analysis.passable,
            clusters: &analysis.clusters,
            distance_m: &analysis.distance_m,
            trajectories: &trajectories,
            goal_history: &goal_history,
            step: report.decisions * 15,
            privileged: None,
        };
        let decision = planner.decide(&view);
        report.decision_ms.push(t.elapsed().as_secs_f64() * 1e3);
        report.decisions += 1;
        // Complete when no frontier is reachable, or when the planner has had
        // nothing to send any robot to for a few cycles (every reachable frontier
        // left is blacklisted as one the robots cannot observe).
        holding_cycles = if decision.iter().all(|g| g.cluster.is_none()) {
            holding_cycles + 1
        } else {
            0
        };
        report.complete = !analysis.any_reachable() || holding_cycles >= HOLDING_CYCLES_DONE;
        goal_history.push(decision.iter().map(|g| g.target).collect());
        let set = GoalSet {
            decision_id: report.decisions,
            stamp_ns: now_ns(),
            planner: cfg.planner.clone(),
            goals: active
                .iter()
                .zip(&decision)
                .map(|(id, g)| RobotGoal {
                    robot: id.clone(),
                    target: g.target,
                    cluster_id: g.cluster,
                })
                .collect(),
            complete: report.complete,
        };
        // Joint map: the region that changed since the last publication.
        let copy = published.get_or_insert_with(|| OccupancyGrid::unknown(*map.geometry()));
        let full = publications.is_multiple_of(cfg.full_frame_every.max(1));
        let region = if full {
            Some(map.full_region())
        } else {
            map.diff_region(copy)
        };
        if let Some(region) = region {
            if let Ok(patch) = map.extract(region) {
                joint_seq += 1;
                let msg = encode::joint_map_update(MapUpdateParts {
                    seq: joint_seq,
                    stamp_ns: now_ns(),
                    geometry: map.geometry(),
                    patch: &patch,
                    full_frame: full,
                    encoding: pb::CellEncoding::RleRosI8,
                });
                put(map_pub.as_ref(), &msg, &mut report.counters, "planner.map")?;
                let _ = copy.write_patch(&patch);
                publications += 1;
            }
        }
        // Goals after the map, so whoever sees `complete` has the final map.
        put(
            goals_pub.as_ref(),
            &encode::goal_assignment(&set),
            &mut report.counters,
            "planner.goals",
        )?;
    }
    Ok(report)
}

fn handle(
    event: Event,
    robots: &mut BTreeMap<RobotId, Robot>,
    joint: &mut Option<OccupancyGrid>,
    counters: &mut Counters,
    max_robots: usize,
) {
    let room = |robots: &BTreeMap<RobotId, Robot>, id: &RobotId| {
        robots.contains_key(id) || robots.len() < max_robots
    };
    match event {
        Event::Rejected { topic, kind, bytes } => {
            counters.received(
                if topic == "pose" {
                    "agent.pose"
                } else {
                    "agent.map"
                },
                bytes,
            );
            counters.reject(topic, kind);
            tracing::debug!("rejected {topic} message: {kind}");
        }
        Event::Alive { robot, alive } => {
            if !room(robots, &robot) {
                counters.reject("alive", "too_many_robots");
                return;
            }
            tracing::info!(%robot, alive, "agent liveliness");
            robots.entry(robot).or_insert_with(Robot::new).alive = alive;
        }
        Event::Pose {
            sample,
            bytes,
            key_robot,
        } => {
            counters.received("agent.pose", bytes);
            if key_robot.as_ref() != Some(&sample.robot) {
                counters.reject("pose", "robot_mismatch");
                return;
            }
            if !room(robots, &sample.robot) {
                counters.reject("pose", "too_many_robots");
                return;
            }
            let r = robots
                .entry(sample.robot.clone())
                .or_insert_with(Robot::new);
            if r.last_seq.is_some_and(|s| sample.seq <= s) {
                // A restarted agent starts again at 1: accept a big step back.
                if r.last_seq.is_some_and(|s| sample.seq + 1000 > s) {
                    counters.reject("pose", "stale_seq");
                    return;
                }
            }
            r.last_seq = Some(sample.seq);
            r.pose = Some(sample.pose);
            r.trajectory.push(sample.pose.position());
        }
        Event::Map {
            delta,
            bytes,
            key_robot,
        } => {
            counters.received("agent.map", bytes);
            if key_robot.as_ref() != delta.robot.as_ref() {
                counters.reject("map", "robot_mismatch");
                return;
            }
            let map = joint.get_or_insert_with(|| OccupancyGrid::unknown(delta.geometry));
            if *map.geometry() != delta.geometry {
                counters.reject("map", "geometry_mismatch");
                return;
            }
            if map.fuse_patch(&delta.patch).is_err() {
                counters.reject("map", "region_outside");
            }
        }
    }
}
