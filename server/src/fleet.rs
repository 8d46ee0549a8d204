//! Fleet state: the robots the service knows (liveliness, newest pose, map
//! seq, trajectory) and the joint map fused from their updates.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use aim_mapping::{OccupancyGrid, Pose2, WorldPoint};
use aim_proto::validate::Barrier;
use aim_proto::RobotId;

use crate::config::FleetLimits;
use crate::counters::Topic;
use crate::events::Event;
use crate::Counters;

pub(crate) struct Robot {
    pub(crate) pose: Option<Pose2>,
    pub(crate) last_seq: Option<u64>,
    pub(crate) alive: bool,
    /// Heard from but its liveliness token never seen, since then.
    pending_since: Option<Instant>,
    pub(crate) trajectory: std::collections::VecDeque<WorldPoint>,
    /// seq of the last map update fused (0 = none).
    pub(crate) map_seq: u64,
    /// Rate limits: poses, map updates.
    buckets: [Bucket; 2],
}

impl Robot {
    fn new(now: Instant, limits: &FleetLimits, pending: bool) -> Self {
        Self {
            pose: None,
            last_seq: None,
            alive: false,
            pending_since: pending.then_some(now),
            trajectory: Default::default(),
            map_seq: 0,
            buckets: [Bucket::full(now, limits.burst_msgs); 2],
        }
    }
}

/// A token bucket: refills at a rate, holds at most a burst.
#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

impl Bucket {
    fn full(now: Instant, burst: f64) -> Self {
        Self {
            tokens: burst,
            at: now,
        }
    }

    /// Takes one token if there is one (`rate <= 0`: unlimited).
    fn take(&mut self, now: Instant, rate: f64, burst: f64) -> bool {
        if rate <= 0.0 || !rate.is_finite() {
            return true;
        }
        let dt = now.saturating_duration_since(self.at).as_secs_f64();
        self.tokens = (self.tokens + dt * rate).min(burst.max(1.0));
        self.at = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

pub(crate) struct Fleet {
    pub(crate) robots: BTreeMap<RobotId, Robot>,
    pub(crate) joint: Option<OccupancyGrid>,
    max_robots: usize,
    limits: FleetLimits,
    /// Lockstep (a simulation that sets the pace and waits for every
    /// message it listed): neither rate limits nor the pending-robot pool.
    lockstep: bool,
}

impl Fleet {
    pub(crate) fn new(max_robots: usize, limits: FleetLimits, lockstep: bool) -> Self {
        Self {
            robots: BTreeMap::new(),
            joint: None,
            max_robots,
            limits,
            lockstep,
        }
    }

    /// The table entry of a robot that sent data (a pose or a map update):
    /// a known robot's, or a new pending one while there is room for pending
    /// robots. Data never evicts anyone.
    fn entry_for_data(&mut self, id: &RobotId, now: Instant) -> Result<&mut Robot, &'static str> {
        if !self.robots.contains_key(id) {
            let pending = self
                .robots
                .values()
                .filter(|r| r.pending_since.is_some())
                .count();
            if !self.lockstep && pending >= self.limits.max_pending_robots {
                return Err("no_liveliness");
            }
            if self.robots.len() >= self.max_robots {
                return Err("too_many_robots");
            }
            self.robots
                .insert(id.clone(), Robot::new(now, &self.limits, true));
        }
        self.robots.get_mut(id).ok_or("too_many_robots")
    }

    /// The table entry of a robot whose liveliness token appeared. A full
    /// table makes room by forgetting the longest-pending robot, else one
    /// whose token is gone: only robots that hold a token can fill it.
    fn entry_for_token(&mut self, id: &RobotId, now: Instant) -> Result<&mut Robot, &'static str> {
        if !self.robots.contains_key(id) {
            if self.robots.len() >= self.max_robots {
                let evict = self
                    .robots
                    .iter()
                    .filter_map(|(k, r)| r.pending_since.map(|t| (t, k)))
                    .min()
                    .map(|(_, k)| k.clone())
                    .or_else(|| {
                        self.robots
                            .iter()
                            .find(|(_, r)| !r.alive)
                            .map(|(k, _)| k.clone())
                    })
                    .ok_or("too_many_robots")?;
                self.robots.remove(&evict);
            }
            self.robots
                .insert(id.clone(), Robot::new(now, &self.limits, false));
        }
        self.robots.get_mut(id).ok_or("too_many_robots")
    }

    /// A new mission: no joint map (the next map update fixes the grid
    /// again) and no robots (they join again with their tokens).
    pub(crate) fn new_mission(&mut self) {
        self.joint = None;
        self.robots.clear();
    }

    /// Forgets pending robots whose token did not appear in time; returns
    /// how many.
    pub(crate) fn expire_pending(&mut self, now: Instant) -> usize {
        let ttl = Duration::from_millis(self.limits.pending_ttl_ms);
        let before = self.robots.len();
        self.robots.retain(|_, r| {
            r.pending_since
                .is_none_or(|t| now.saturating_duration_since(t) < ttl)
        });
        before - self.robots.len()
    }

    /// Robots in the table: (holding a token, pending, token gone).
    #[cfg(test)]
    pub(crate) fn table(&self) -> (usize, usize, usize) {
        let alive = self.robots.values().filter(|r| r.alive).count();
        let pending = self
            .robots
            .values()
            .filter(|r| r.pending_since.is_some())
            .count();
        (alive, pending, self.robots.len() - alive - pending)
    }

    /// Robots that are alive and have a pose, in id order (the planner's
    /// robot order in real time).
    pub(crate) fn active(&self) -> Vec<RobotId> {
        self.robots
            .iter()
            .filter(|(_, r)| r.alive && r.pose.is_some())
            .map(|(id, _)| id.clone())
            .collect()
    }

    pub(crate) fn alive(&self) -> Vec<String> {
        self.robots
            .iter()
            .filter(|(_, r)| r.alive)
            .map(|(id, _)| id.to_string())
            .collect()
    }

    /// The newest pose seq among `ids`: an agent publishes one pose per
    /// tick (one action), so it counts robot steps.
    pub(crate) fn newest_pose_seq(&self, ids: &[RobotId]) -> u64 {
        ids.iter()
            .filter_map(|id| self.robots.get(id).and_then(|r| r.last_seq))
            .max()
            .unwrap_or(0)
    }

    /// Poses of `ids` in order (`None` if one has none).
    pub(crate) fn poses(&self, ids: &[RobotId]) -> Option<Vec<Pose2>> {
        ids.iter()
            .map(|id| self.robots.get(id).and_then(|r| r.pose))
            .collect()
    }

    pub(crate) fn trajectories(&self, ids: &[RobotId]) -> Vec<Vec<WorldPoint>> {
        ids.iter()
            .map(|id| {
                self.robots
                    .get(id)
                    .map_or_else(Vec::new, |r| r.trajectory.iter().copied().collect())
            })
            .collect()
    }

    /// Has the service every pose and map update the barrier lists?
    pub(crate) fn has_data_of(&self, barrier: &Barrier) -> bool {
        self.joint.is_some()
            && barrier.robots.iter().all(|(id, pose_seq, map_seq)| {
                self.robots.get(id).is_some_and(|r| {
                    r.pose.is_some()
                        && r.last_seq.is_some_and(|s| s >= *pose_seq)
                        && r.map_seq >= *map_seq
                })
            })
    }

    /// Takes in one event (barriers are the lockstep module's): poses,
    /// map updates and liveliness, each checked, the bad ones counted.
    pub(crate) fn handle(&mut self, event: Event, counters: &mut Counters, now: Instant) {
        let (rate, burst) = if !self.lockstep {
            (self.limits.msgs_per_sec_per_robot, self.limits.burst_msgs)
        } else {
            (0.0, 0.0)
        };
        match event {
            // Taken by the service before (lockstep state, operator control,
            // the decision worker).
            Event::Barrier { .. } | Event::Command(_) | Event::Planned(_) => {}
            Event::Rejected { topic, kind, bytes } => {
                counters.received(
                    match topic {
                        "pose" => Topic::AgentPose,
                        "barrier" => Topic::SimBarrier,
                        "control" => Topic::PlannerControl,
                        _ => Topic::AgentMap,
                    },
                    bytes,
                );
                counters.reject(topic, kind);
                tracing::debug!("rejected {topic} message: {kind}");
            }
            Event::Alive { robot, alive } => {
                if !alive {
                    // A token that goes away: the robot stays known (it may
                    // come back) until a new robot needs its slot.
                    if let Some(r) = self.robots.get_mut(&robot) {
                        tracing::info!(%robot, "agent liveliness lost");
                        r.alive = false;
                    }
                    return;
                }
                match self.entry_for_token(&robot, now) {
                    Ok(r) => {
                        if !r.alive {
                            // A token that (re)appears: a new run of the
                            // agent, whose counters start again.
                            r.last_seq = None;
                        }
                        r.alive = true;
                        r.pending_since = None;
                        tracing::info!(%robot, "agent liveliness");
                    }
                    Err(kind) => counters.reject("alive", kind),
                }
            }
            Event::Pose {
                sample,
                bytes,
                key_robot,
            } => {
                counters.received(Topic::AgentPose, bytes);
                if key_robot.as_ref() != Some(&sample.robot) {
                    counters.reject("pose", "robot_mismatch");
                    return;
                }
                let max_points = self.limits.max_trajectory_points;
                let r = match self.entry_for_data(&sample.robot, now) {
                    Ok(r) => r,
                    Err(kind) => return counters.reject("pose", kind),
                };
                if !r.buckets[0].take(now, rate, burst) {
                    return counters.reject("pose", "rate_limited");
                }
                if r.last_seq.is_some_and(|s| sample.seq <= s) {
                    // A restarted agent starts again at 1: accept a big step back.
                    if r.last_seq.is_some_and(|s| sample.seq + 1000 > s) {
                        counters.reject("pose", "stale_seq");
                        return;
                    }
                }
                r.last_seq = Some(sample.seq);
                r.pose = Some(sample.pose);
                if r.trajectory.len() >= max_points.max(1) {
                    r.trajectory.pop_front();
                }
                r.trajectory.push_back(sample.pose.position());
            }
            Event::Map {
                delta,
                bytes,
                key_robot,
            } => {
                counters.received(Topic::AgentMap, bytes);
                if key_robot.as_ref() != delta.robot.as_ref() {
                    counters.reject("map", "robot_mismatch");
                    return;
                }
                let Some(robot) = delta.robot.as_ref() else {
                    counters.reject("map", "robot_mismatch");
                    return;
                };
                match self.entry_for_data(robot, now) {
                    Ok(r) => {
                        if !r.buckets[1].take(now, rate, burst) {
                            return counters.reject("map", "rate_limited");
                        }
                    }
                    Err(kind) => return counters.reject("map", kind),
                }
                let map = self
                    .joint
                    .get_or_insert_with(|| OccupancyGrid::unknown(delta.geometry));
                if *map.geometry() != delta.geometry {
                    counters.reject("map", "geometry_mismatch");
                    return;
                }
                if map.fuse_patch(&delta.patch).is_err() {
                    counters.reject("map", "region_outside");
                    return;
                }
                if let Some(r) = self.robots.get_mut(robot) {
                    r.map_seq = r.map_seq.max(delta.seq);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aim_proto::validate::PoseSample;

    fn id(s: &str) -> RobotId {
        RobotId::new(s).expect("valid id")
    }

    fn pose(robot: &str, seq: u64) -> Event {
        Event::Pose {
            sample: PoseSample {
                robot: id(robot),
                seq,
                stamp_ns: 0,
                pose: Pose2::new(1.0, 2.0, 0.0),
            },
            bytes: 40,
            key_robot: Some(id(robot)),
        }
    }

    fn alive(robot: &str, alive: bool) -> Event {
        Event::Alive {
            robot: id(robot),
            alive,
        }
    }

    fn limits() -> FleetLimits {
        FleetLimits {
            max_pending_robots: 4,
            ..FleetLimits::default()
        }
    }

    #[test]
    fn tokenless_robots_cannot_lock_out_a_robot_with_a_token() {
        let mut fleet = Fleet::new(8, limits(), false);
        let mut c = Counters::default();
        let now = Instant::now();
        for k in 0..520 {
            fleet.handle(pose(&format!("fake{k}"), 1), &mut c, now);
        }
        assert_eq!(fleet.table(), (0, 4, 0), "only the pending pool fills");
        assert_eq!(c.rejected.get("pose.no_liveliness"), Some(&516));
        // Fill the table with robots that hold tokens: each evicts a
        // pending entry once the table is full.
        for k in 0..8 {
            fleet.handle(alive(&format!("real{k}"), true), &mut c, now);
        }
        assert_eq!(fleet.table(), (8, 0, 0));
        fleet.handle(pose("real3", 1), &mut c, now);
        assert_eq!(
            fleet.active(),
            vec![id("real3")],
            "pending robots get no goals"
        );
        // A ninth robot with a token is refused only because eight hold one.
        fleet.handle(alive("real8", true), &mut c, now);
        assert_eq!(c.rejected.get("alive.too_many_robots"), Some(&1));
        // A robot whose token is gone gives its slot to a new one.
        fleet.handle(alive("real0", false), &mut c, now);
        fleet.handle(alive("real8", true), &mut c, now);
        assert!(fleet.robots.contains_key(&id("real8")));
        assert!(!fleet.robots.contains_key(&id("real0")));
    }

    #[test]
    fn a_robot_whose_token_comes_back_starts_its_counters_again() {
        let mut fleet = Fleet::new(8, limits(), false);
        let mut c = Counters::default();
        let now = Instant::now();
        fleet.handle(alive("r", true), &mut c, now);
        fleet.handle(pose("r", 40), &mut c, now);
        // The agent is killed after 40 ticks and starts again at 1.
        fleet.handle(alive("r", false), &mut c, now);
        fleet.handle(pose("r", 1), &mut c, now);
        assert_eq!(c.rejected.get("pose.stale_seq"), Some(&1), "not back yet");
        fleet.handle(alive("r", true), &mut c, now);
        fleet.handle(pose("r", 2), &mut c, now);
        assert_eq!(fleet.robots[&id("r")].last_seq, Some(2), "heard at once");
        // A token seen again while it is held changes nothing.
        fleet.handle(alive("r", true), &mut c, now);
        fleet.handle(pose("r", 2), &mut c, now);
        assert_eq!(c.rejected.get("pose.stale_seq"), Some(&2));
    }

    #[test]
    fn pending_robots_expire_and_a_token_makes_them_members() {
        let mut fleet = Fleet::new(8, limits(), false);
        let mut c = Counters::default();
        let t0 = Instant::now();
        fleet.handle(pose("early", 1), &mut c, t0);
        fleet.handle(pose("ghost", 1), &mut c, t0);
        fleet.handle(alive("early", true), &mut c, t0);
        assert_eq!(fleet.table(), (1, 1, 0));
        assert_eq!(fleet.active(), vec![id("early")], "its early pose counts");
        let later = t0 + Duration::from_millis(limits().pending_ttl_ms + 1);
        assert_eq!(fleet.expire_pending(later), 1);
        assert_eq!(fleet.table(), (1, 0, 0));
        // A token that goes away for an unknown robot leaves no entry.
        fleet.handle(alive("stranger", false), &mut c, later);
        assert_eq!(fleet.robots.len(), 1);
    }

    #[test]
    fn a_flooding_robot_is_rate_limited_and_counted() {
        let l = FleetLimits {
            msgs_per_sec_per_robot: 10.0,
            burst_msgs: 5.0,
            ..limits()
        };
        let mut fleet = Fleet::new(8, l.clone(), false);
        let mut c = Counters::default();
        let now = Instant::now();
        fleet.handle(alive("r", true), &mut c, now);
        for seq in 1..=100 {
            fleet.handle(pose("r", seq), &mut c, now);
        }
        assert_eq!(
            c.rejected.get("pose.rate_limited"),
            Some(&95),
            "the burst passes"
        );
        // A second refills ten, capped at the burst of five.
        let later = now + Duration::from_secs(1);
        for seq in 101..=120 {
            fleet.handle(pose("r", seq), &mut c, later);
        }
        assert_eq!(c.rejected.get("pose.rate_limited"), Some(&110));
        // A tenth of a second refills one.
        fleet.handle(pose("r", 121), &mut c, later + Duration::from_millis(100));
        assert_eq!(c.rejected.get("pose.rate_limited"), Some(&110));
        // Lockstep is never limited.
        let mut lockstep = Fleet::new(8, l, true);
        let mut c = Counters::default();
        for seq in 1..=100 {
            lockstep.handle(pose("r", seq), &mut c, now);
        }
        assert_eq!(c.rejected_total(), 0);
    }

    #[test]
    fn trajectories_are_bounded() {
        let l = FleetLimits {
            max_trajectory_points: 10,
            ..limits()
        };
        let mut fleet = Fleet::new(8, l, true);
        let mut c = Counters::default();
        let now = Instant::now();
        fleet.handle(alive("r", true), &mut c, now);
        for seq in 1..=50 {
            fleet.handle(pose("r", seq), &mut c, now);
        }
        assert_eq!(fleet.trajectories(&[id("r")])[0].len(), 10);
    }
}
