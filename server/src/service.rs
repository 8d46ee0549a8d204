use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use aim_mapping::exploration::Supervisor;
use aim_mapping::{CellState, FastMarching, OccupancyGrid, Pose2, WorldPoint};
use aim_planners::{Planner, PlannerConfig, PlannerError, PlannerView};
use aim_proto::encode::{self, MapUpdateParts};
use aim_proto::keys::FleetKeys;
use aim_proto::pb;
use aim_proto::validate::{Barrier, WireLimits};
use aim_proto::{now_ns, GoalSet, RobotGoal, RobotId};
use aim_transport::{Publisher, Transport};
use prost::Message;

use crate::events::{self, Event};
use crate::{Counters, ServiceConfig, ServiceError};

/// Builds the configured planner by name.
pub type PlannerFactory<'a> =
    dyn Fn(&str, PlannerConfig) -> Result<Box<dyn Planner>, PlannerError> + 'a;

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
    /// seq of the last map update fused (0 = none).
    map_seq: u64,
}

impl Robot {
    fn new() -> Self {
        Self {
            pose: None,
            last_seq: None,
            alive: false,
            trajectory: Vec::new(),
            map_seq: 0,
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

struct Publishers {
    goals: Box<dyn Publisher>,
    map: Box<dyn Publisher>,
    status: Box<dyn Publisher>,
}

/// The service's state between events.
struct Service<'a> {
    cfg: &'a ServiceConfig,
    planner: Box<dyn Planner>,
    report: ServiceReport,
    robots: BTreeMap<RobotId, Robot>,
    joint: Option<OccupancyGrid>,
    /// What agents have of the joint map (the last publications).
    published: Option<OccupancyGrid>,
    publications: u64,
    joint_seq: u64,
    goal_history: Vec<Vec<WorldPoint>>,
    active_set: Vec<RobotId>,
    fmm: FastMarching,
    /// Given-up frontiers and goal overrides: the in-process environment's
    /// rule, from the same implementation.
    supervisor: Supervisor,
    frontier_clusters: u32,
    /// Real-time mode: robot steps so far (never decreases).
    realtime_step: u64,
    status_seq: u64,
    /// Lockstep: the barrier waiting for its data.
    barrier: Option<Barrier>,
    /// Lockstep: the last answer, resent when its barrier is resent.
    answered: Option<GoalSet>,
}

/// Runs the planner service until `stop` is set.
pub fn run(
    transport: Arc<dyn Transport>,
    keys: &FleetKeys,
    cfg: &ServiceConfig,
    factory: &PlannerFactory<'_>,
    stop: &AtomicBool,
) -> Result<ServiceReport, ServiceError> {
    let planner = factory(&cfg.planner, cfg.classical)?;
    let pubs = Publishers {
        goals: transport.publisher(&keys.planner_goals())?,
        map: transport.publisher(&keys.planner_map())?,
        status: transport.publisher(&keys.planner_status())?,
    };
    let (tx, rx) = std::sync::mpsc::sync_channel::<Event>(8192);
    let _subs = events::subscribe(transport.as_ref(), keys, tx, WireLimits::default())?;
    let _token = transport.declare_token(&keys.alive_planner())?;
    tracing::info!(planner = cfg.planner, transport = transport.kind(), fleet = %keys.fleet(), lockstep = cfg.lockstep, "planner service up");

    let mut svc = Service {
        cfg,
        planner,
        report: ServiceReport::default(),
        robots: BTreeMap::new(),
        joint: None,
        published: None,
        publications: 0,
        joint_seq: 0,
        goal_history: Vec::new(),
        active_set: Vec::new(),
        fmm: FastMarching::new(),
        supervisor: Supervisor::new(cfg.supervisor),
        frontier_clusters: 0,
        realtime_step: 0,
        status_seq: 0,
        barrier: None,
        answered: None,
    };
    let cycle = Duration::from_millis(cfg.cycle_ms.max(10));
    let status_period = Duration::from_millis(cfg.status_period_ms.max(100));
    let mut next_cycle = Instant::now() + cycle;
    let mut next_status = Instant::now();

    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        let wait = if cfg.lockstep {
            Duration::from_millis(20)
        } else {
            next_cycle
                .saturating_duration_since(now)
                .min(Duration::from_millis(50))
        };
        // Wait for the first event, then take whatever else is queued.
        let first = rx.recv_timeout(wait).ok();
        for event in first
            .into_iter()
            .chain(std::iter::from_fn(|| rx.try_recv().ok()))
        {
            svc.handle(event);
        }
        if Instant::now() >= next_status {
            next_status += status_period;
            svc.publish_status(&pubs)?;
        }
        if cfg.lockstep {
            svc.lockstep(&pubs)?;
            continue;
        }
        if Instant::now() < next_cycle {
            continue;
        }
        next_cycle += cycle;
        // Planning cycle over the robots that are alive and have a pose.
        let active: Vec<RobotId> = svc
            .robots
            .iter()
            .filter(|(_, r)| r.alive && r.pose.is_some())
            .map(|(id, _)| id.clone())
            .collect();
        if !active.is_empty() {
            // Robot steps so far: an agent publishes one pose per tick (one
            // action), so the newest pose seq counts them; the give-up timers
            // of the supervisor are in these steps.
            let ticks = active
                .iter()
                .filter_map(|id| svc.robots[id].last_seq)
                .max()
                .unwrap_or(0);
            svc.realtime_step = svc.realtime_step.max(ticks);
            let step = svc.realtime_step;
            svc.decide(active, step, 0, &pubs)?;
        }
    }
    Ok(svc.report)
}

impl Service<'_> {
    fn handle(&mut self, event: Event) {
        if let Event::Barrier { barrier, bytes } = event {
            self.report.counters.received("sim.barrier", bytes);
            self.barrier = Some(barrier);
            return;
        }
        handle(
            event,
            &mut self.robots,
            &mut self.joint,
            &mut self.report.counters,
            self.cfg.max_robots,
        );
    }

    fn publish_status(&mut self, pubs: &Publishers) -> Result<(), ServiceError> {
        self.status_seq += 1;
        let known_free_m2 = self.joint.as_ref().map_or(0.0, |j| {
            j.count(CellState::Free) as f64 * j.geometry().cell_area_m2()
        });
        let pct = |p: f64| self.report.decision_ms_percentile(p);
        let msg = pb::PlannerStatus {
            seq: self.status_seq,
            stamp_ns: now_ns(),
            planner: self.cfg.planner.clone(),
            robots: self
                .robots
                .iter()
                .filter(|(_, r)| r.alive)
                .map(|(id, _)| id.to_string())
                .collect(),
            known_free_m2,
            coverage: -1.0,
            frontier_clusters: self.frontier_clusters,
            decisions: self.report.decisions,
            decision_ms_p50: pct(0.5),
            decision_ms_p99: pct(0.99),
            counters: self.report.counters.to_wire(),
            complete: self.report.complete,
            goal_overrides: self.supervisor.overrides(),
            given_up_cells: self.supervisor.given_up_cells(),
        };
        put(
            pubs.status.as_ref(),
            &msg,
            &mut self.report.counters,
            "planner.status",
        )
    }

    /// Lockstep: answer the pending barrier once its data is in.
    fn lockstep(&mut self, pubs: &Publishers) -> Result<(), ServiceError> {
        let Some(barrier) = self.barrier.as_ref() else {
            return Ok(());
        };
        let last = self.answered.as_ref().map_or(0, |a| a.boundary);
        if barrier.boundary == last {
            // The sim resent a barrier we answered: answer again.
            if let Some(set) = &self.answered {
                put(
                    pubs.goals.as_ref(),
                    &encode::goal_assignment(set),
                    &mut self.report.counters,
                    "planner.goals",
                )?;
            }
            self.barrier = None;
            return Ok(());
        }
        if barrier.boundary < last && barrier.boundary != 1 {
            self.barrier = None;
            return Ok(());
        }
        let ready = barrier.robots.iter().all(|(id, pose_seq, map_seq)| {
            self.robots.get(id).is_some_and(|r| {
                r.pose.is_some()
                    && r.last_seq.is_some_and(|s| s >= *pose_seq)
                    && r.map_seq >= *map_seq
            })
        });
        if !ready || self.joint.is_none() {
            return Ok(());
        }
        let Some(barrier) = self.barrier.take() else {
            return Ok(());
        };
        if barrier.boundary == 1 && last > 0 {
            tracing::info!("lockstep: a new simulation run, the planner starts afresh");
            self.planner.reset();
            self.supervisor.reset();
            self.goal_history.clear();
            self.active_set.clear();
        }
        let active = barrier.robots.iter().map(|(id, _, _)| id.clone()).collect();
        self.decide(active, barrier.step, barrier.boundary, pubs)
    }

    /// One decision for `active` (in this order): analysis, planner, joint
    /// map publication, goals.
    fn decide(
        &mut self,
        active: Vec<RobotId>,
        step: u64,
        boundary: u64,
        pubs: &Publishers,
    ) -> Result<(), ServiceError> {
        let Some(map) = self.joint.as_ref() else {
            return Ok(());
        };
        if active != self.active_set {
            // Robot indices change: start the planner afresh (reassignment).
            tracing::info!(robots = active.len(), "fleet changed, reassigning");
            self.planner.reset();
            // Robot indices change: attempts start afresh; given-up frontiers stay.
            self.supervisor.forget_attempts();
            self.goal_history.clear();
            self.active_set = active.clone();
        }
        let poses: Vec<Pose2> = active
            .iter()
            .filter_map(|id| self.robots.get(id).and_then(|r| r.pose))
            .collect();
        if poses.len() != active.len() {
            return Ok(());
        }
        let positions: Vec<WorldPoint> = poses.iter().map(|p| p.position()).collect();
        let trajectories: Vec<Vec<WorldPoint>> = active
            .iter()
            .map(|id| self.robots[id].trajectory.clone())
            .collect();
        let t = Instant::now();
        let analysis =
            self.supervisor
                .observe(map, &positions, step, &self.cfg.analysis, &mut self.fmm);
        self.frontier_clusters = analysis.clusters.len() as u32;
        let view = PlannerView {
            joint: map,
            robots: &poses,
            passable: &analysis.passable,
            clusters: &analysis.clusters,
            distance_m: &analysis.distance_m,
            trajectories: &trajectories,
            goal_history: &self.goal_history,
            step,
            privileged: None,
        };
        let mut decision = self.planner.decide(&view);
        // Holds and unreachable goals are replaced while frontiers are
        // reachable, exactly as in the in-process environment.
        let mut targets: Vec<WorldPoint> = decision.iter().map(|g| g.target).collect();
        let reviewed =
            self.supervisor
                .review(&analysis, map.geometry(), &positions, &mut targets, step);
        for ((goal, target), r) in decision.iter_mut().zip(&targets).zip(&reviewed) {
            if r.replaced.is_some() {
                goal.target = *target;
                goal.cluster = r.cluster.map(|c| analysis.clusters[c].id);
            }
        }
        self.report
            .decision_ms
            .push(t.elapsed().as_secs_f64() * 1e3);
        self.report.decisions += 1;
        // Complete when no frontier (given-up cells excepted) is reachable.
        let complete = Supervisor::complete(&analysis);
        if complete && !self.report.complete {
            tracing::info!(
                clusters = analysis.clusters.len(),
                given_up_cells = self.supervisor.given_up_cells(),
                robots = ?positions,
                "exploration complete: no frontier is reachable"
            );
        }
        self.report.complete = complete;
        self.goal_history.push(targets);
        // Joint map: the region that changed since the last publication.
        let copy = self
            .published
            .get_or_insert_with(|| OccupancyGrid::unknown(*map.geometry()));
        // Full frames on a period, and once exploration is complete: whoever
        // sees `complete` then has the whole final map even if it missed
        // earlier frames (a participant that joined after the first one).
        let full = self.report.complete
            || self
                .publications
                .is_multiple_of(self.cfg.full_frame_every.max(1));
        let region = if full {
            Some(map.full_region())
        } else {
            map.diff_region(copy)
        };
        if let Some(region) = region {
            if let Ok(patch) = map.extract(region) {
                self.joint_seq += 1;
                let msg = encode::joint_map_update(MapUpdateParts {
                    seq: self.joint_seq,
                    stamp_ns: now_ns(),
                    geometry: map.geometry(),
                    patch: &patch,
                    full_frame: full,
                    encoding: pb::CellEncoding::RleRosI8,
                });
                put(
                    pubs.map.as_ref(),
                    &msg,
                    &mut self.report.counters,
                    "planner.map",
                )?;
                let _ = copy.write_patch(&patch);
                self.publications += 1;
            }
        }
        let set = GoalSet {
            decision_id: self.report.decisions,
            stamp_ns: now_ns(),
            planner: self.cfg.planner.clone(),
            goals: active
                .iter()
                .zip(&decision)
                .map(|(id, g)| RobotGoal {
                    robot: id.clone(),
                    target: g.target,
                    cluster_id: g.cluster,
                })
                .collect(),
            complete: self.report.complete,
            boundary,
            joint_map_seq: self.joint_seq,
        };
        // Goals after the map, so whoever sees `complete` has the final map.
        put(
            pubs.goals.as_ref(),
            &encode::goal_assignment(&set),
            &mut self.report.counters,
            "planner.goals",
        )?;
        if boundary > 0 {
            self.answered = Some(set);
        }
        Ok(())
    }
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
        // Taken by the service before (lockstep state).
        Event::Barrier { .. } => {}
        Event::Rejected { topic, kind, bytes } => {
            counters.received(
                match topic {
                    "pose" => "agent.pose",
                    "barrier" => "sim.barrier",
                    _ => "agent.map",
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
                return;
            }
            if let Some(robot) = delta.robot {
                if room(robots, &robot) {
                    let r = robots.entry(robot).or_insert_with(Robot::new);
                    r.map_seq = r.map_seq.max(delta.seq);
                }
            }
        }
    }
}
