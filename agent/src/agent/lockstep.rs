//! Lockstep mode, the agent's side: what the simulator bridge calls at a
//! planning boundary (republish, the seqs for the barrier, whether the
//! planner's answer is in) and during a horizon (plan once, then step without
//! replanning), so a lockstep run steps exactly as the in-process environment.

use aim_proto::{encode, now_ns};

use super::{put_message, Agent};
use crate::AgentError;

/// Lockstep: what the planner answered at a barrier.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoundaryAnswer {
    /// Goals are in; the horizon can start.
    Goals,
    /// The planner reports exploration complete.
    Complete,
}

impl Agent {
    /// Publishes the current pose and a full frame of the local map again
    /// (lockstep: for a planner that subscribed after they were first sent,
    /// or restarted; the planner's fusion makes repeats harmless).
    pub fn republish(&mut self) -> Result<(), AgentError> {
        self.seq += 1;
        let pose_msg = encode::robot_pose(&self.id, self.seq, now_ns(), self.pose);
        put_message(self.pose_pub.as_ref(), &pose_msg)?;
        self.counters.poses_sent += 1;
        self.publish_map(true)
    }

    /// seqs of the last pose and map update sent (for a lockstep barrier).
    pub fn last_seqs(&self) -> (u64, u64) {
        (self.seq, self.map_seq)
    }

    /// Lockstep: takes in planner messages and says whether the answer to
    /// barrier `boundary` is complete here (its goals and the joint map they
    /// were decided on have both arrived).
    pub fn poll_boundary(&mut self, boundary: u64) -> Option<BoundaryAnswer> {
        self.drain_inbox();
        match self.answered {
            Some((b, map_seq, complete)) if b == boundary && self.joint_seq >= map_seq => {
                Some(if complete {
                    BoundaryAnswer::Complete
                } else {
                    BoundaryAnswer::Goals
                })
            }
            _ => None,
        }
    }

    /// Lockstep: plans the path to the current goal once, on the joint map
    /// of the decision; returns the distance to the goal, cells (infinite
    /// without a goal or path).
    pub fn begin_horizon(&mut self) -> f32 {
        self.follower = None;
        if let Some((goal, _)) = self.goal {
            self.replan(goal);
        }
        self.distance_to_goal_cells()
    }

    /// Lockstep: one step of the horizon without replanning (act, sense,
    /// publish); returns the distance to the goal afterwards, cells.
    pub fn step_in_horizon(&mut self) -> Result<f32, AgentError> {
        let action = self.horizon_action().action;
        let before = self.pose.position();
        self.backend.act(action).map_err(AgentError::Backend)?;
        self.counters.steps += 1;
        self.sense()?;
        self.counters.distance_m += before.distance_m(self.pose.position());
        Ok(self.distance_to_goal_cells())
    }
}
