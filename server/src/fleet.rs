//! Fleet state: the robots the service knows (liveliness, newest pose, map
//! seq, trajectory) and the joint map fused from their updates.

use std::collections::BTreeMap;

use aim_mapping::{OccupancyGrid, Pose2, WorldPoint};
use aim_proto::validate::Barrier;
use aim_proto::RobotId;

use crate::counters::Topic;
use crate::events::Event;
use crate::Counters;

pub(crate) struct Robot {
    pub(crate) pose: Option<Pose2>,
    pub(crate) last_seq: Option<u64>,
    pub(crate) alive: bool,
    pub(crate) trajectory: Vec<WorldPoint>,
    /// seq of the last map update fused (0 = none).
    pub(crate) map_seq: u64,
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

#[derive(Default)]
pub(crate) struct Fleet {
    pub(crate) robots: BTreeMap<RobotId, Robot>,
    pub(crate) joint: Option<OccupancyGrid>,
}

impl Fleet {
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
                    .map_or_else(Vec::new, |r| r.trajectory.clone())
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
    pub(crate) fn handle(&mut self, event: Event, counters: &mut Counters, max_robots: usize) {
        let (robots, joint) = (&mut self.robots, &mut self.joint);
        let room = |robots: &BTreeMap<RobotId, Robot>, id: &RobotId| {
            robots.contains_key(id) || robots.len() < max_robots
        };
        match event {
            // Taken by the service before (lockstep state).
            Event::Barrier { .. } => {}
            Event::Rejected { topic, kind, bytes } => {
                counters.received(
                    match topic {
                        "pose" => Topic::AgentPose,
                        "barrier" => Topic::SimBarrier,
                        _ => Topic::AgentMap,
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
                counters.received(Topic::AgentPose, bytes);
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
                counters.received(Topic::AgentMap, bytes);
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
}
