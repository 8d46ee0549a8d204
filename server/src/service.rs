//! The service loop: events in, a decision on every cycle (real time) or at
//! every lockstep barrier, the status on a period. Fleet state, the decision
//! cycle, publication and lockstep each have their module.
//!
//! The planner of a decision runs on the decision worker, a thread of its
//! own, on a snapshot ([`crate::decide::Job`]), and comes back through the
//! event channel: a search that takes seconds leaves the loop taking in
//! poses and maps, answering operators and publishing the status. One
//! decision is out at a time; a cycle that comes while it is out starts none.

use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Sender, SyncSender};
use std::sync::Arc;
use std::time::{Duration, Instant};

use aim_mapping::CellState;
use aim_planners::PlannerFactory;
use aim_proto::keys::FleetKeys;
use aim_proto::validate::ControlCommand;
use aim_proto::validate::WireLimits;
use aim_proto::{now_ns, pb, GoalSet, RobotGoal, RobotId};
use aim_transport::Transport;

use crate::control::{self, Control};
use crate::counters::Topic;
use crate::coverage::GroundTruth;
use crate::decide::{DecisionCycle, Job, Planned};
use crate::events::{self, Event};
use crate::fleet::Fleet;
use crate::lockstep::Lockstep;
use crate::publish::{JointMapPublisher, Publishers};
use crate::ros2::{Overlay, Ros2Publisher};
use crate::{Counters, ServiceConfig, ServiceError};

/// Decision latencies kept for the percentiles: the most recent ones, so a
/// status tick costs the same after a day as after a minute.
pub const LATENCY_WINDOW: usize = 4096;

/// What a run of the service did.
#[derive(Debug, Clone, Default)]
pub struct ServiceReport {
    pub decisions: u64,
    pub complete: bool,
    /// Missions started after the first (see `PlannerStatus.mission`).
    pub missions: u64,
    pub counters: Counters,
    /// The last [`LATENCY_WINDOW`] decision latencies, milliseconds.
    decision_ms: std::collections::VecDeque<f64>,
    /// The analysis part of each of those decisions, milliseconds.
    analysis_ms: std::collections::VecDeque<f64>,
}

impl ServiceReport {
    fn record_decision(&mut self, ms: f64, analysis_ms: f64) {
        if self.decision_ms.len() == LATENCY_WINDOW {
            self.decision_ms.pop_front();
            self.analysis_ms.pop_front();
        }
        self.decision_ms.push_back(ms);
        self.analysis_ms.push_back(analysis_ms);
    }

    /// Percentiles of the window's analysis times (the frontier analysis of
    /// each decision), milliseconds.
    pub fn analysis_ms_percentiles<const N: usize>(&self, ps: [f64; N]) -> [f64; N] {
        aim_stats::percentiles(self.analysis_ms.iter().copied(), ps)
    }

    /// Percentiles of the window's assignment times (planner and review: the
    /// decision less its analysis), milliseconds.
    pub fn assign_ms_percentiles<const N: usize>(&self, ps: [f64; N]) -> [f64; N] {
        aim_stats::percentiles(
            self.decision_ms
                .iter()
                .zip(&self.analysis_ms)
                .map(|(d, a)| (d - a).max(0.0)),
            ps,
        )
    }

    /// A percentile (0..1) of the last [`LATENCY_WINDOW`] decision latencies,
    /// milliseconds (0 before any).
    pub fn decision_ms_percentile(&self, p: f64) -> f64 {
        let [v] = self.decision_ms_percentiles([p]);
        v
    }

    /// Several percentiles of the window with one sort.
    pub fn decision_ms_percentiles<const N: usize>(&self, ps: [f64; N]) -> [f64; N] {
        aim_stats::percentiles(self.decision_ms.iter().copied(), ps)
    }
}

/// The decision worker: runs each job's planner off the service loop and
/// hands it back as an [`Event::Planned`] (a panic in the planner as its
/// message). It ends once the service drops it and its job is done.
struct Worker {
    jobs: Sender<Job>,
}

impl Worker {
    fn spawn(events: SyncSender<Event>) -> Result<Self, ServiceError> {
        let (jobs, queue) = std::sync::mpsc::channel::<Job>();
        std::thread::Builder::new()
            .name("aim-decide".into())
            .spawn(move || {
                for job in queue {
                    if events.send(Event::Planned(run_caught(job))).is_err() {
                        break;
                    }
                }
            })
            .map_err(ServiceError::Worker)?;
        Ok(Self { jobs })
    }
}

/// [`Job::run`], a panic of the planner as its message.
fn run_caught(job: Job) -> Result<Box<Planned>, String> {
    std::panic::catch_unwind(AssertUnwindSafe(|| job.run()))
        .map(Box::new)
        .map_err(panic_message)
}

fn panic_message(panic: Box<dyn std::any::Any + Send>) -> String {
    match panic.downcast::<String>() {
        Ok(s) => *s,
        Err(panic) => panic.downcast_ref::<&str>().map_or_else(
            || "a panic without a message".to_owned(),
            |s| (*s).to_owned(),
        ),
    }
}

/// What the decision out is for: its lockstep boundary (0 in real time) and
/// the robots told to hold beside its goals.
#[derive(Default)]
struct Out {
    boundary: u64,
    hold: Vec<RobotId>,
}

/// The service's state between events.
struct Service<'a> {
    cfg: &'a ServiceConfig,
    factory: &'a dyn PlannerFactory,
    /// The planner deciding now (`SET_PLANNER` changes it).
    planner_name: String,
    /// Operator control: run state, exclusions, homes.
    control: Control,
    report: ServiceReport,
    fleet: Fleet,
    cycle: DecisionCycle,
    joint_map: JointMapPublisher,
    lockstep: Lockstep,
    /// Real-time mode: robot steps so far (never decreases).
    realtime_step: u64,
    status_seq: u64,
    /// `[planner.ground_truth]`, for `PlannerStatus.coverage`.
    truth: Option<GroundTruth>,
    /// A robot arrived: the next joint-map publication is a full frame.
    full_frame_due: bool,
    /// `[planner.ros2]`: the joint map and markers for ROS tools.
    ros2: Option<Ros2Publisher>,
    /// The last goals, by robot (for the ROS markers).
    last_goals: Vec<(String, aim_mapping::WorldPoint)>,
    worker: Worker,
    /// The decision on the worker, if one is out.
    out: Option<Out>,
}

/// Runs the planner service until `stop` is set. A decision still on the
/// worker then is not waited for: its thread ends when its planner is done.
pub fn run(
    transport: Arc<dyn Transport>,
    keys: &FleetKeys,
    cfg: &ServiceConfig,
    factory: &dyn PlannerFactory,
    stop: &AtomicBool,
) -> Result<ServiceReport, ServiceError> {
    let planner = factory.create(&cfg.planner, cfg.classical)?;
    let truth = cfg
        .ground_truth
        .as_ref()
        .map(GroundTruth::load)
        .transpose()?;
    let ros2 = if cfg.ros2.enabled {
        Some(Ros2Publisher::new(transport.as_ref(), &cfg.ros2)?)
    } else {
        None
    };
    let pubs = Publishers::new(transport.as_ref(), keys)?;
    let (tx, rx) = std::sync::mpsc::sync_channel::<Event>(cfg.limits.event_queue.max(1));
    let _subs = events::subscribe(transport.as_ref(), keys, tx.clone(), WireLimits::default())?;
    let worker = Worker::spawn(tx.clone())?;
    let _control = match control::queryable(transport.as_ref(), keys, tx) {
        Ok(q) => Some(q),
        Err(aim_transport::TransportError::Unsupported(_)) => {
            tracing::info!(
                transport = transport.kind(),
                "no operator control on this transport (it has no queries)"
            );
            None
        }
        Err(e) => return Err(e.into()),
    };
    let _token = transport.declare_token(&keys.alive_planner())?;
    tracing::info!(planner = cfg.planner, transport = transport.kind(), fleet = %keys.fleet(), lockstep = cfg.lockstep, "planner service up");

    let mut svc = Service {
        cfg,
        factory,
        planner_name: cfg.planner.clone(),
        control: Control::default(),
        report: ServiceReport::default(),
        fleet: Fleet::new(cfg.max_robots, cfg.limits.clone(), cfg.lockstep),
        cycle: DecisionCycle::new(planner, cfg.supervisor),
        joint_map: JointMapPublisher::default(),
        lockstep: Lockstep::default(),
        realtime_step: 0,
        status_seq: 0,
        truth,
        full_frame_due: false,
        ros2,
        last_goals: Vec::new(),
        worker,
        out: None,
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
            match event {
                Event::Planned(back) => svc.planned(back, &pubs)?,
                event => svc.handle(event),
            }
        }
        if Instant::now() >= next_status {
            next_status += status_period;
            svc.publish_status(&pubs)?;
        }
        svc.publish_ros2(false)?;
        if cfg.lockstep {
            // A barrier waits while its decision is out (a resent one is
            // answered again once it is back).
            if svc.cycle.busy() {
                continue;
            }
            if let Some(due) = svc
                .lockstep
                .poll(&svc.fleet, &pubs, &mut svc.report.counters)?
            {
                if due.new_run {
                    svc.cycle.reset();
                }
                svc.decide(&due.active, due.step, due.boundary, &pubs)?;
            }
            continue;
        }
        if Instant::now() < next_cycle {
            continue;
        }
        next_cycle += cycle;
        // Planning cycle over the robots that are alive and have a pose.
        let active = svc.fleet.active();
        if !active.is_empty() {
            // The supervisor's give-up timers are in robot steps.
            svc.realtime_step = svc.realtime_step.max(svc.fleet.newest_pose_seq(&active));
            let step = svc.realtime_step;
            svc.cycle_real_time(&active, step, &pubs)?;
        }
    }
    Ok(svc.report)
}

impl Service<'_> {
    fn handle(&mut self, event: Event) {
        let event = match event {
            Event::Barrier { barrier, bytes } => {
                self.report.counters.received(Topic::SimBarrier, bytes);
                self.lockstep.offer(barrier);
                return;
            }
            Event::Command(request) => {
                if Instant::now() <= request.deadline {
                    let reply = self.command(&request.command);
                    let _ = request.answer.send(reply);
                } else {
                    tracing::warn!(command = ?request.command, "an operator command came too late and was dropped");
                }
                return;
            }
            other => other,
        };
        // Real time: once exploration is complete and the whole fleet has
        // left, the next robot to arrive starts a new mission. (A lockstep
        // simulation starts its runs itself.)
        if !self.cfg.lockstep
            && self.report.complete
            && matches!(event, Event::Alive { alive: true, .. })
            && self.fleet.alive().is_empty()
        {
            self.new_mission();
        }
        if let Event::Alive {
            robot, alive: true, ..
        } = &event
        {
            // A robot that arrives (or comes back, perhaps restarted with an
            // empty copy) gets the whole joint map with the next publication:
            // the diffs alone would leave it blind where the map does not
            // change.
            if !self.fleet.robots.get(robot).is_some_and(|r| r.alive) {
                self.full_frame_due = true;
            }
        }
        self.fleet
            .handle(event, &mut self.report.counters, Instant::now());
    }

    /// The ROS 2 view (when configured): after a decision (`changed`), and
    /// on its refresh period.
    fn publish_ros2(&mut self, changed: bool) -> Result<(), ServiceError> {
        let (Some(ros2), Some(joint)) = (self.ros2.as_mut(), self.fleet.joint.as_ref()) else {
            return Ok(());
        };
        // Called on every loop turn: nothing is built until a publication is due.
        if !ros2.due(changed) {
            return Ok(());
        }
        let robots: Vec<(String, aim_mapping::Pose2)> = self
            .fleet
            .robots
            .iter()
            .filter(|(_, r)| r.alive)
            .filter_map(|(id, r)| r.pose.map(|p| (id.to_string(), p)))
            .collect();
        let overlay = Overlay {
            goals: &self.last_goals,
            frontiers: &self.cycle.frontier_centres,
            robots: &robots,
        };
        ros2.publish(joint, &overlay)
    }

    fn new_mission(&mut self) {
        tracing::info!(
            missions = self.report.missions + 1,
            "a new mission: exploration was complete and the fleet left; the joint map starts afresh"
        );
        self.report.missions += 1;
        self.report.complete = false;
        self.fleet.new_mission();
        self.cycle.reset();
        self.joint_map.new_mission();
        self.realtime_step = 0;
        self.control.new_mission();
    }

    /// Applies an operator command; the reply carries the resulting state.
    fn command(&mut self, cmd: &ControlCommand) -> pb::PlannerCommandReply {
        self.report.counters.received(Topic::PlannerControl, 0);
        let before = (self.control.state, self.control.excluded.clone());
        let result = if self.cfg.lockstep && *cmd != ControlCommand::Status {
            Err(
                "a lockstep run is driven by its simulator; operator control is for real time"
                    .to_owned(),
            )
        } else if let ControlCommand::SetPlanner(name) = cmd {
            self.factory
                .create(name, self.cfg.classical)
                .map(|planner| {
                    self.cycle.set_planner(planner);
                    self.planner_name = name.clone();
                })
                .map_err(|e| e.to_string())
        } else if let ControlCommand::Exclude(r) = cmd {
            if self.fleet.robots.contains_key(r) {
                self.control.apply(cmd)
            } else {
                Err(format!("no robot {r} in the fleet"))
            }
        } else {
            let applied = self.control.apply(cmd);
            if before.0 != pb::PlannerState::Running
                && self.control.state == pb::PlannerState::Running
            {
                self.cycle.forget_attempts();
            }
            applied
        };
        if (self.control.state, &self.control.excluded) != (before.0, &before.1) {
            // A decision out was for the run state and exclusions before
            // the command (a new planner overtakes it in `set_planner`).
            self.cycle.overtake();
        }
        tracing::info!(command = ?cmd, state = ?self.control.state, error = result.as_ref().err(), "operator command");
        pb::PlannerCommandReply {
            accepted: result.is_ok(),
            error: result.err().unwrap_or_default(),
            state: self.control.state as i32,
            excluded: self.control.excluded_names(),
            planner: self.planner_name.clone(),
            status: Some(self.status_message()),
        }
    }

    /// One real-time cycle in the current run state: a decision while
    /// running (excluded robots hold), home goals while returning, holds
    /// otherwise.
    fn cycle_real_time(
        &mut self,
        active: &[RobotId],
        step: u64,
        pubs: &Publishers,
    ) -> Result<(), ServiceError> {
        let poses = self.fleet.poses(active).unwrap_or_default();
        let at: Vec<(RobotId, aim_mapping::WorldPoint)> = active
            .iter()
            .cloned()
            .zip(poses.iter().map(|p| p.position()))
            .collect();
        for (r, p) in &at {
            self.control.homes.entry(r.clone()).or_insert(*p);
        }
        let (moving, held): (Vec<RobotId>, Vec<RobotId>) = active
            .iter()
            .cloned()
            .partition(|r| !self.control.excluded.contains(r));
        match self.control.state {
            pb::PlannerState::Running if !moving.is_empty() => {
                self.decide_holding(&moving, step, 0, held, pubs)
            }
            pb::PlannerState::Returning => {
                let moving_at: Vec<_> =
                    at.into_iter().filter(|(r, _)| moving.contains(r)).collect();
                self.control.check_home(&moving_at);
                if self.control.state != pb::PlannerState::Returning {
                    return self.hold(active.to_vec(), pubs);
                }
                let goals = moving_at
                    .iter()
                    .map(|(r, p)| RobotGoal {
                        robot: r.clone(),
                        target: self.control.homes.get(r).copied().unwrap_or(*p),
                        cluster_id: None,
                    })
                    .collect();
                self.publish_goals(goals, held, 0, pubs).map(drop)
            }
            _ => self.hold(active.to_vec(), pubs),
        }
    }

    /// Every robot of `robots` holds (no goals).
    fn hold(&mut self, robots: Vec<RobotId>, pubs: &Publishers) -> Result<(), ServiceError> {
        self.publish_goals(Vec::new(), robots, 0, pubs).map(drop)
    }

    /// Publishes a goal set (a decision's, or the run state's) with the next
    /// decision id.
    fn publish_goals(
        &mut self,
        goals: Vec<RobotGoal>,
        hold: Vec<RobotId>,
        boundary: u64,
        pubs: &Publishers,
    ) -> Result<GoalSet, ServiceError> {
        self.report.decisions += 1;
        let set = GoalSet {
            decision_id: self.report.decisions,
            stamp_ns: now_ns(),
            planner: self.planner_name.clone(),
            goals,
            // Robots on their way home follow their goals, complete or not.
            complete: self.report.complete && self.control.state != pb::PlannerState::Returning,
            boundary,
            joint_map_seq: self.joint_map.seq,
            hold,
        };
        pubs.goals(&set, &mut self.report.counters)?;
        self.last_goals = set
            .goals
            .iter()
            .map(|g| (g.robot.to_string(), g.target))
            .collect();
        self.publish_ros2(true)?;
        Ok(set)
    }

    fn publish_status(&mut self, pubs: &Publishers) -> Result<(), ServiceError> {
        for _ in 0..self.fleet.expire_pending(Instant::now()) {
            self.report
                .counters
                .reject("robot", "expired_without_liveliness");
        }
        self.status_seq += 1;
        let msg = self.status_message();
        pubs.status(&msg, &mut self.report.counters)
    }

    fn status_message(&mut self) -> pb::PlannerStatus {
        let known_free_m2 = self.fleet.joint.as_ref().map_or(0.0, |j| {
            j.count(CellState::Free) as f64 * j.geometry().cell_area_m2()
        });
        let coverage = match (&mut self.truth, &self.fleet.joint) {
            (Some(truth), Some(joint)) => {
                let poses = self
                    .fleet
                    .robots
                    .values()
                    .filter(|r| r.alive)
                    .filter_map(|r| r.pose);
                truth.coverage(joint, poses).unwrap_or(-1.0)
            }
            _ => -1.0,
        };
        let [p50, p99] = self.report.decision_ms_percentiles([0.5, 0.99]);
        pb::PlannerStatus {
            seq: self.status_seq,
            stamp_ns: now_ns(),
            planner: self.planner_name.clone(),
            robots: self.fleet.alive(),
            known_free_m2,
            coverage,
            frontier_clusters: self.cycle.frontier_clusters,
            decisions: self.report.decisions,
            decision_ms_p50: p50,
            decision_ms_p99: p99,
            counters: self.report.counters.to_wire(),
            complete: self.report.complete,
            goal_overrides: self.cycle.supervisor().overrides(),
            given_up_cells: self.cycle.supervisor().given_up_cells(),
            mission: self.report.missions + 1,
            state: self.control.state as i32,
            excluded: self.control.excluded_names(),
            exploration_done_ns: self.control.exploration_done_ns,
            fallback_decisions: self.cycle.fallback_decisions(),
        }
    }

    /// One decision for `active` (in this order), then the joint map and the
    /// goals (after the map, so whoever sees `complete` has the final map).
    fn decide(
        &mut self,
        active: &[RobotId],
        step: u64,
        boundary: u64,
        pubs: &Publishers,
    ) -> Result<(), ServiceError> {
        self.decide_holding(active, step, boundary, Vec::new(), pubs)
    }

    /// [`Self::decide`] for `active`, with `hold` told to hold: the
    /// analysis now, the planner on the worker (nothing starts while a
    /// decision is out).
    fn decide_holding(
        &mut self,
        active: &[RobotId],
        step: u64,
        boundary: u64,
        hold: Vec<RobotId>,
        pubs: &Publishers,
    ) -> Result<(), ServiceError> {
        let Some(job) = self
            .cycle
            .start(&self.fleet, active, step, &self.cfg.analysis)
        else {
            return Ok(());
        };
        self.out = Some(Out { boundary, hold });
        if let Err(std::sync::mpsc::SendError(job)) = self.worker.jobs.send(job) {
            // The worker is gone (it catches its planners' panics, so this
            // is not expected): decide here rather than lose the decision.
            tracing::warn!("the decision worker is gone; deciding on the service loop");
            return self.planned(run_caught(job), pubs);
        }
        Ok(())
    }

    /// A decision back from the worker: the review, then the joint map and
    /// the goals (after the map, so whoever sees `complete` has the final
    /// map). An overtaken decision publishes nothing; one whose planner
    /// panicked is a degraded decision, and a new planner of the same name
    /// decides from the next cycle.
    fn planned(
        &mut self,
        back: Result<Box<Planned>, String>,
        pubs: &Publishers,
    ) -> Result<(), ServiceError> {
        let Out { boundary, hold } = self.out.take().unwrap_or_default();
        let planned = match back {
            Ok(planned) => planned,
            Err(reason) => {
                tracing::error!(
                    planner = self.planner_name,
                    reason,
                    "the planner panicked in a decision; a new one takes over"
                );
                let planner = self
                    .factory
                    .create(&self.planner_name, self.cfg.classical)?;
                self.cycle.lost(planner);
                return Ok(());
            }
        };
        let Some(decided) = self.cycle.finish(*planned) else {
            return Ok(());
        };
        self.report.record_decision(decided.ms, decided.analysis_ms);
        self.report.complete = decided.complete;
        if decided.complete && self.control.exploration_done_ns == 0 {
            self.control.exploration_done_ns = now_ns();
        }
        if let Some(map) = self.fleet.joint.as_ref() {
            // Full frames on a period, when a robot arrives, and once
            // exploration is complete: whoever sees `complete` then has the
            // whole final map even if it missed earlier frames (a participant
            // that joined late).
            self.joint_map.publish(
                map,
                self.report.complete || std::mem::take(&mut self.full_frame_due),
                self.cfg.full_frame_every,
                pubs,
                &mut self.report.counters,
            )?;
        }
        let set = self.publish_goals(decided.goals, hold, boundary, pubs)?;
        if boundary > 0 {
            self.lockstep.answered(set);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_percentiles_cover_the_most_recent_window() {
        let mut r = ServiceReport::default();
        assert_eq!(r.decision_ms_percentile(0.5), 0.0, "0 before any decision");
        let n = LATENCY_WINDOW + 904;
        for ms in 0..n {
            r.record_decision(ms as f64, 0.0);
        }
        assert_eq!(r.decision_ms.len(), LATENCY_WINDOW);
        assert_eq!(
            r.decision_ms_percentile(0.0),
            904.0,
            "the oldest are dropped"
        );
        assert_eq!(r.decision_ms_percentile(1.0), (n - 1) as f64);
    }
}
