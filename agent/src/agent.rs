use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::Arc;

use aim_mapping::follow::GoalFollower;
use aim_mapping::inflate::costmap;
use aim_mapping::navigate::{Action, MotionConfig, Steer};
use aim_mapping::raycast::integrate_scan;
use aim_mapping::{CellRegion, FastMarching, GridGeometry, OccupancyGrid, Pose2, WorldPoint};
use aim_proto::encode::{self, MapUpdateParts};
use aim_proto::keys::FleetKeys;
use aim_proto::pb;
use aim_proto::validate::WireLimits;
use aim_proto::{now_ns, RobotId};
use aim_transport::{Publisher, Subscription, Token, Transport};
use prost::Message;

use crate::inbox::{self, Inbound, InboxCounters};
use crate::{AgentConfig, AgentError, Drive, NavState, RobotBackend};

mod lockstep;
pub use lockstep::BoundaryAnswer;

/// What an agent has done, for status and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AgentCounters {
    pub steps: u64,
    pub map_updates_sent: u64,
    pub poses_sent: u64,
    pub goals_received: u64,
    pub joint_updates_received: u64,
    pub rejected: u64,
    pub dropped: u64,
    pub distance_m: f64,
}

pub struct Agent {
    id: RobotId,
    cfg: AgentConfig,
    backend: Box<dyn RobotBackend>,
    pose_pub: Box<dyn Publisher>,
    map_pub: Box<dyn Publisher>,
    status_pub: Box<dyn Publisher>,
    _token: Box<dyn Token>,
    _subs: Vec<Box<dyn Subscription>>,
    rx: Receiver<Inbound>,
    inbox: Arc<InboxCounters>,
    planner_alive: Arc<AtomicBool>,
    local: OccupancyGrid,
    joint: OccupancyGrid,
    pending: Option<CellRegion>,
    goal: Option<(WorldPoint, u64)>,
    /// The path to `goal` (`None` until planned).
    follower: Option<GoalFollower>,
    ticks_since_plan: u64,
    fmm: FastMarching,
    motion: MotionConfig,
    pose: Pose2,
    seq: u64,
    ticks_since_full_frame: u64,
    planner_was_alive: bool,
    counters: AgentCounters,
    /// seq of the last map update sent (0 = none).
    map_seq: u64,
    /// seq of the last joint-map update applied.
    joint_seq: u64,
    /// Lockstep: the last goal set received that answers a barrier
    /// (boundary, joint_map_seq, complete).
    answered: Option<(u64, u64, bool)>,
    /// The planner's last goal set said the exploration is complete: hold.
    complete: bool,
    /// The planner's last goal set told this robot to hold (paused, stopped
    /// or excluded by an operator).
    holding: bool,
    /// A goal-driven backend's last report.
    nav: NavState,
}

fn put_message(publisher: &dyn Publisher, msg: &impl Message) -> Result<(), AgentError> {
    let len = msg.encoded_len();
    publisher.put_with(len, &mut |buf| msg.encode_raw(buf))?;
    Ok(())
}

impl Agent {
    /// Connects an agent for robot `id` of the fleet: declares its liveliness
    /// token, publishers and subscriptions, and takes a first reading.
    pub fn new(
        transport: &dyn Transport,
        keys: &FleetKeys,
        id: RobotId,
        geometry: GridGeometry,
        backend: Box<dyn RobotBackend>,
        cfg: AgentConfig,
    ) -> Result<Self, AgentError> {
        let limits = WireLimits::default();
        let (tx, rx) = inbox::channel(256);
        let counters = Arc::new(InboxCounters::default());
        let mut subs = Vec::new();
        {
            let (tx, counters) = (tx.clone(), Arc::clone(&counters));
            subs.push(transport.subscribe(
                &keys.planner_goals(),
                Box::new(move |s| {
                    if let Some(m) = inbox::decode_goals(s.payload, &limits, &counters) {
                        inbox::push(&tx, &counters, m);
                    }
                }),
            )?);
        }
        {
            let (tx, counters) = (tx, Arc::clone(&counters));
            subs.push(transport.subscribe(
                &keys.planner_map(),
                Box::new(move |s| {
                    if let Some(m) = inbox::decode_joint_map(s.payload, &limits, &counters) {
                        inbox::push(&tx, &counters, m);
                    }
                }),
            )?);
        }
        let planner_alive = Arc::new(AtomicBool::new(false));
        {
            let alive = Arc::clone(&planner_alive);
            subs.push(transport.watch_liveliness(
                &keys.alive_planner(),
                Box::new(move |e| alive.store(e.alive, Ordering::Relaxed)),
            )?);
        }
        let mut agent = Self {
            pose_pub: transport.publisher(&keys.agent_pose(&id))?,
            map_pub: transport.publisher(&keys.agent_map(&id))?,
            status_pub: transport.publisher(&keys.agent_status(&id))?,
            _token: transport.declare_token(&keys.alive_agent(&id))?,
            _subs: subs,
            id,
            cfg,
            backend,
            rx,
            inbox: counters,
            planner_alive,
            local: OccupancyGrid::unknown(geometry),
            joint: OccupancyGrid::unknown(geometry),
            pending: None,
            goal: None,
            follower: None,
            ticks_since_plan: 0,
            fmm: FastMarching::new(),
            motion: MotionConfig::default(),
            pose: Pose2::default(),
            seq: 0,
            ticks_since_full_frame: 0,
            planner_was_alive: false,
            counters: AgentCounters::default(),
            map_seq: 0,
            joint_seq: 0,
            answered: None,
            complete: false,
            holding: false,
            nav: NavState::Idle,
        };
        agent.sense()?;
        Ok(agent)
    }

    pub fn id(&self) -> &RobotId {
        &self.id
    }

    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    pub fn goal(&self) -> Option<WorldPoint> {
        self.goal.map(|g| g.0)
    }

    pub fn counters(&self) -> AgentCounters {
        AgentCounters {
            rejected: self.inbox.rejected.load(Ordering::Relaxed) + self.backend.rejected(),
            dropped: self.inbox.dropped.load(Ordering::Relaxed),
            ..self.counters
        }
    }

    pub fn local_map(&self) -> &OccupancyGrid {
        &self.local
    }

    /// One control step: take in planner messages, act, sense, publish.
    pub fn tick(&mut self) -> Result<(), AgentError> {
        self.drain_inbox();
        let before = self.pose.position();
        match self.backend.drive() {
            Drive::Actions if self.complete || self.holding => {
                self.backend.hold().map_err(AgentError::Backend)?;
            }
            Drive::Actions => {
                let steer = self.choose_action();
                self.backend.steer(steer).map_err(AgentError::Backend)?;
            }
            Drive::Goals => {
                let goal = if self.complete || self.holding {
                    None
                } else {
                    self.goal.map(|g| g.0)
                };
                self.nav = self.backend.navigate(goal).map_err(AgentError::Backend)?;
            }
        }
        self.counters.steps += 1;
        self.sense()?;
        // Measured, not commanded: a real robot driven by velocities moves
        // what its controller makes of them, not one simulator step.
        self.counters.distance_m += before.distance_m(self.pose.position());
        if self.counters.steps.is_multiple_of(10) {
            self.publish_status()?;
        }
        Ok(())
    }

    fn distance_to_goal_cells(&self) -> f32 {
        self.follower
            .as_ref()
            .map_or(f32::INFINITY, |f| f.distance_cells(self.pose.position()))
    }

    /// Planned, with a path to the goal.
    fn has_path(&self) -> bool {
        self.follower.as_ref().is_some_and(GoalFollower::has_path)
    }

    fn drain_inbox(&mut self) {
        while let Ok(msg) = self.rx.try_recv() {
            match msg {
                Inbound::Goals(set) => {
                    self.counters.goals_received += 1;
                    if set.boundary > 0 {
                        self.answered = Some((set.boundary, set.joint_map_seq, set.complete));
                    }
                    self.complete = set.complete;
                    self.holding = set.hold.contains(&self.id);
                    if set.complete || self.holding {
                        self.goal = None;
                        self.follower = None;
                        continue;
                    }
                    let newer = self.goal.is_none_or(|(_, d)| set.decision_id != d);
                    if let Some(g) = set.goals.iter().find(|g| g.robot == self.id) {
                        if newer {
                            self.goal = Some((g.target, set.decision_id));
                            self.follower = None;
                        }
                    }
                }
                Inbound::JointMap(delta) => {
                    self.counters.joint_updates_received += 1;
                    if delta.geometry != *self.joint.geometry() {
                        self.inbox.rejected.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                    if self.joint.write_patch(&delta.patch).is_err() {
                        self.inbox.rejected.fetch_add(1, Ordering::Relaxed);
                    } else {
                        self.joint_seq = self.joint_seq.max(delta.seq);
                    }
                }
            }
        }
    }

    fn choose_action(&mut self) -> Steer {
        let Some((goal, _)) = self.goal else {
            // No goal yet: look around, which also maps the surroundings.
            return Steer::step(Action::TurnLeft, &self.motion);
        };
        if !self.has_path() || self.ticks_since_plan >= self.cfg.replan_every_ticks {
            self.replan(goal);
        }
        self.ticks_since_plan += 1;
        self.horizon_action()
    }

    /// The action towards the goal on the current path (no replanning),
    /// with the heading change it is for.
    fn horizon_action(&self) -> Steer {
        match (&self.goal, &self.follower) {
            (Some(_), Some(follower)) => follower.steer(
                self.pose,
                &self.joint,
                &self.local,
                self.cfg.footprint_m,
                &self.motion,
            ),
            _ => Steer::step(Action::TurnLeft, &self.motion),
        }
    }

    /// FMM from the goal over the joint map fused with the local map.
    fn replan(&mut self, goal: WorldPoint) {
        self.ticks_since_plan = 0;
        let mut nav = self.joint.clone();
        for (n, &l) in nav.cells_mut().iter_mut().zip(self.local.cells()) {
            *n = n.fuse(l);
        }
        let (passable, slowness) = costmap(&nav, self.cfg.footprint_m, self.cfg.inflation_m);
        self.follower = Some(GoalFollower::plan(
            &mut self.fmm,
            nav.geometry(),
            &passable,
            &slowness,
            self.pose.position(),
            goal,
            self.cfg.goal_tolerance_m,
        ));
    }

    fn sense(&mut self) -> Result<(), AgentError> {
        let reading = self.backend.read().map_err(AgentError::Backend)?;
        if !reading.pose.is_finite() {
            return Err(AgentError::Backend(
                "the backend reported a non-finite pose".into(),
            ));
        }
        self.pose = reading.pose;
        let changed = if self.backend.maps_itself() {
            self.backend.own_map(&mut self.local, Pose2::default())
        } else {
            integrate_scan(&mut self.local, reading.sensor_pose(), &reading.scan)
        };
        if let Some(region) = changed {
            self.pending = Some(self.pending.map_or(region, |p| p.union(region)));
        }
        self.seq += 1;
        let pose_msg = encode::robot_pose(&self.id, self.seq, now_ns(), self.pose);
        put_message(self.pose_pub.as_ref(), &pose_msg)?;
        self.counters.poses_sent += 1;
        // Full frames on a period and whenever a planner appears, so a planner
        // that starts (or restarts) after the agents gets the whole map even when
        // nothing new is being seen.
        let planner_alive = self.planner_alive.load(Ordering::Relaxed);
        let planner_appeared = planner_alive && !self.planner_was_alive;
        self.planner_was_alive = planner_alive;
        let full = self.counters.map_updates_sent == 0
            || planner_appeared
            || self.ticks_since_full_frame >= self.cfg.full_frame_every;
        self.ticks_since_full_frame = if full {
            0
        } else {
            self.ticks_since_full_frame + 1
        };
        self.publish_map(full)
    }

    /// Sends the pending changed region (or a full frame) with the current seq.
    fn publish_map(&mut self, full: bool) -> Result<(), AgentError> {
        let region = if full {
            Some(self.local.full_region())
        } else {
            self.pending
        };
        if let Some(region) = region {
            let patch = self
                .local
                .extract(region)
                .map_err(|e| AgentError::Backend(e.to_string()))?;
            // Cells go from the patch straight into the transport's buffer.
            let msg = encode::map_update_message(
                &self.id,
                MapUpdateParts {
                    seq: self.seq,
                    stamp_ns: now_ns(),
                    geometry: self.local.geometry(),
                    patch: &patch,
                    full_frame: full,
                    encoding: pb::CellEncoding::RleRosI8,
                },
            );
            self.map_pub
                .put_with(msg.encoded_len(), &mut |buf| msg.encode_raw(buf))?;
            self.counters.map_updates_sent += 1;
            self.map_seq = self.seq;
            self.pending = None;
        }
        Ok(())
    }

    fn publish_status(&self) -> Result<(), AgentError> {
        let c = self.counters();
        let state = match (self.backend.drive(), self.goal, self.has_path()) {
            _ if self.complete || self.holding => pb::AgentState::Holding,
            (Drive::Goals, _, _) => match self.nav {
                NavState::Idle => pb::AgentState::Idle,
                NavState::Navigating => pb::AgentState::Navigating,
                NavState::Stuck => pb::AgentState::Stuck,
            },
            (Drive::Actions, None, _) => pb::AgentState::Idle,
            (Drive::Actions, Some(_), false) => pb::AgentState::Stuck,
            (Drive::Actions, Some(_), true) => pb::AgentState::Navigating,
        };
        let msg = pb::AgentStatus {
            robot_id: self.id.to_string(),
            seq: self.seq,
            stamp_ns: now_ns(),
            state: state as i32,
            goal_decision_id: self.goal.map_or(0, |g| g.1),
            distance_travelled_m: c.distance_m,
            steps: c.steps,
            map_updates_sent: c.map_updates_sent,
            messages_rejected: c.rejected,
            planner_alive: self.planner_alive.load(Ordering::Relaxed),
        };
        put_message(self.status_pub.as_ref(), &msg)
    }
}

/// Ticks every agent at `rate_hz` until `stop` is set (a tick that runs
/// late is not caught up in a burst).
pub fn run_real_time(
    agents: &mut [Agent],
    rate_hz: f64,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<(), AgentError> {
    let period = std::time::Duration::from_secs_f64(1.0 / rate_hz.max(0.1));
    let mut next = std::time::Instant::now();
    while !stop.load(Ordering::Relaxed) {
        for agent in agents.iter_mut() {
            agent.tick()?;
        }
        next += period;
        let now = std::time::Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
    Ok(())
}
