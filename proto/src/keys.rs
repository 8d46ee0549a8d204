//! Key expressions of the wire contract. Every transport derives its topic or
//! service names from these strings.

use crate::RobotId;

/// The key expressions of one fleet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FleetKeys {
    fleet: RobotId,
}

impl FleetKeys {
    pub fn new(fleet: RobotId) -> Self {
        Self { fleet }
    }

    pub fn fleet(&self) -> &RobotId {
        &self.fleet
    }

    /// `aim/<fleet>/agent/<robot>/pose`
    pub fn agent_pose(&self, robot: &RobotId) -> String {
        format!("aim/{}/agent/{robot}/pose", self.fleet)
    }

    /// `aim/<fleet>/agent/<robot>/map`
    pub fn agent_map(&self, robot: &RobotId) -> String {
        format!("aim/{}/agent/{robot}/map", self.fleet)
    }

    /// `aim/<fleet>/agent/<robot>/status`
    pub fn agent_status(&self, robot: &RobotId) -> String {
        format!("aim/{}/agent/{robot}/status", self.fleet)
    }

    /// `aim/<fleet>/planner/goals`
    pub fn planner_goals(&self) -> String {
        format!("aim/{}/planner/goals", self.fleet)
    }

    /// `aim/<fleet>/planner/map`
    pub fn planner_map(&self) -> String {
        format!("aim/{}/planner/map", self.fleet)
    }

    /// `aim/<fleet>/sim/barrier` (lockstep mode)
    pub fn sim_barrier(&self) -> String {
        format!("aim/{}/sim/barrier", self.fleet)
    }

    /// `aim/<fleet>/planner/status`
    pub fn planner_status(&self) -> String {
        format!("aim/{}/planner/status", self.fleet)
    }

    /// The planner's control queryable: `aim/<fleet>/planner/control`
    pub fn planner_control(&self) -> String {
        format!("aim/{}/planner/control", self.fleet)
    }

    /// Liveliness token of the planner: `aim/<fleet>/alive/planner`
    pub fn alive_planner(&self) -> String {
        format!("aim/{}/alive/planner", self.fleet)
    }

    /// Liveliness token of an agent: `aim/<fleet>/alive/agent/<robot>`
    pub fn alive_agent(&self, robot: &RobotId) -> String {
        format!("aim/{}/alive/agent/{robot}", self.fleet)
    }

    /// Prefix of all agent liveliness tokens: `aim/<fleet>/alive/agent/`
    pub fn alive_agents_prefix(&self) -> String {
        format!("aim/{}/alive/agent/", self.fleet)
    }

    /// Everything robot `robot` publishes: `aim/<fleet>/agent/<robot>/**`
    pub fn agent_all(&self, robot: &RobotId) -> String {
        format!("aim/{}/agent/{robot}/**", self.fleet)
    }

    /// Everything the planner publishes: `aim/<fleet>/planner/**`
    pub fn planner_all(&self) -> String {
        format!("aim/{}/planner/**", self.fleet)
    }

    /// Everything a simulator publishes (lockstep): `aim/<fleet>/sim/**`
    pub fn sim_all(&self) -> String {
        format!("aim/{}/sim/**", self.fleet)
    }

    /// Operator commands: `aim/<fleet>/control/**`
    pub fn control_all(&self) -> String {
        format!("aim/{}/control/**", self.fleet)
    }

    /// Every key of the fleet: `aim/<fleet>/**`
    pub fn fleet_all(&self) -> String {
        format!("aim/{}/**", self.fleet)
    }

    /// Every agent's poses: `aim/<fleet>/agent/*/pose`
    pub fn all_agent_poses(&self) -> String {
        format!("aim/{}/agent/*/pose", self.fleet)
    }

    /// Every agent's map updates: `aim/<fleet>/agent/*/map`
    pub fn all_agent_maps(&self) -> String {
        format!("aim/{}/agent/*/map", self.fleet)
    }

    /// Every agent's liveliness token: `aim/<fleet>/alive/agent/*`
    pub fn all_alive_agents(&self) -> String {
        format!("aim/{}/alive/agent/*", self.fleet)
    }

    /// The robot named by an agent key of this fleet
    /// (`aim/<fleet>/agent/<robot>/<topic>`), if it is one.
    pub fn robot_of_agent_key(&self, key: &str) -> Option<RobotId> {
        let rest = key
            .strip_prefix("aim/")?
            .strip_prefix(self.fleet.as_str())?
            .strip_prefix("/agent/")?;
        let (robot, topic) = rest.split_once('/')?;
        if topic.is_empty() || topic.contains('/') {
            return None;
        }
        RobotId::new(robot).ok()
    }

    /// The robot named by an agent liveliness key, if it is one.
    pub fn robot_of_alive_key(&self, key: &str) -> Option<RobotId> {
        let rest = key.strip_prefix(&self.alive_agents_prefix())?;
        RobotId::new(rest).ok()
    }

    /// The `aim.v1` message a key of this fleet carries (`None`: not one of
    /// the contract's publication keys).
    pub fn message_of_key(&self, key: &str) -> Option<WireMessage> {
        let rest = key
            .strip_prefix("aim/")?
            .strip_prefix(self.fleet.as_str())?
            .strip_prefix('/')?;
        let parts: Vec<&str> = rest.split('/').collect();
        Some(match parts.as_slice() {
            ["agent", robot, topic] if RobotId::new(*robot).is_ok() => match *topic {
                "pose" => WireMessage::RobotPose,
                "map" => WireMessage::MapUpdate,
                "status" => WireMessage::AgentStatus,
                _ => return None,
            },
            ["planner", "goals"] => WireMessage::GoalAssignment,
            ["planner", "map"] => WireMessage::JointMapUpdate,
            ["planner", "status"] => WireMessage::PlannerStatus,
            ["sim", "barrier"] => WireMessage::LockstepBarrier,
            _ => return None,
        })
    }
}

/// The message types published on a fleet's keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum WireMessage {
    RobotPose,
    MapUpdate,
    AgentStatus,
    GoalAssignment,
    JointMapUpdate,
    PlannerStatus,
    LockstepBarrier,
}

impl WireMessage {
    pub const ALL: [WireMessage; 7] = [
        WireMessage::RobotPose,
        WireMessage::MapUpdate,
        WireMessage::AgentStatus,
        WireMessage::GoalAssignment,
        WireMessage::JointMapUpdate,
        WireMessage::PlannerStatus,
        WireMessage::LockstepBarrier,
    ];

    /// The protobuf full name, `aim.v1.<Message>`.
    pub fn full_name(self) -> &'static str {
        match self {
            WireMessage::RobotPose => "aim.v1.RobotPose",
            WireMessage::MapUpdate => "aim.v1.MapUpdate",
            WireMessage::AgentStatus => "aim.v1.AgentStatus",
            WireMessage::GoalAssignment => "aim.v1.GoalAssignment",
            WireMessage::JointMapUpdate => "aim.v1.JointMapUpdate",
            WireMessage::PlannerStatus => "aim.v1.PlannerStatus",
            WireMessage::LockstepBarrier => "aim.v1.LockstepBarrier",
        }
    }

    pub fn from_full_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.full_name() == name)
    }

    /// Published by the planner (what a planner replacing it republishes).
    pub fn from_planner(self) -> bool {
        matches!(
            self,
            WireMessage::GoalAssignment | WireMessage::JointMapUpdate | WireMessage::PlannerStatus
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_publication_key_names_its_message() {
        let keys = FleetKeys::new(RobotId::new("f1").expect("valid"));
        let r = RobotId::new("r7").expect("valid");
        let cases = [
            (keys.agent_pose(&r), WireMessage::RobotPose),
            (keys.agent_map(&r), WireMessage::MapUpdate),
            (keys.agent_status(&r), WireMessage::AgentStatus),
            (keys.planner_goals(), WireMessage::GoalAssignment),
            (keys.planner_map(), WireMessage::JointMapUpdate),
            (keys.planner_status(), WireMessage::PlannerStatus),
            (keys.sim_barrier(), WireMessage::LockstepBarrier),
        ];
        for (key, m) in cases {
            assert_eq!(keys.message_of_key(&key), Some(m), "{key}");
            assert_eq!(WireMessage::from_full_name(m.full_name()), Some(m));
        }
        for other in [
            "aim/f2/planner/goals",
            "aim/f1/planner/control",
            "aim/f1/alive/agent/r7",
            "aim/f1/agent/r7/pose/x",
            "aim/f1/agent//pose",
        ] {
            assert_eq!(keys.message_of_key(other), None, "{other}");
        }
    }

    #[test]
    fn keys_follow_the_contract() {
        let keys = FleetKeys::new(RobotId::new("f1").expect("valid"));
        let r = RobotId::new("r7").expect("valid");
        assert_eq!(keys.agent_map(&r), "aim/f1/agent/r7/map");
        assert_eq!(keys.planner_goals(), "aim/f1/planner/goals");
        assert_eq!(
            keys.robot_of_alive_key(&keys.alive_agent(&r)),
            Some(r.clone())
        );
        assert_eq!(keys.robot_of_alive_key("aim/f1/alive/planner"), None);
        assert_eq!(keys.all_agent_poses(), "aim/f1/agent/*/pose");
        assert_eq!(
            keys.robot_of_agent_key(&keys.agent_pose(&r)).as_ref(),
            Some(&r)
        );
        assert_eq!(
            keys.robot_of_agent_key(&keys.agent_map(&r)).as_ref(),
            Some(&r)
        );
        for other in [
            "aim/f2/agent/r7/pose",
            "aim/f1/agent/r7",
            "aim/f1/agent/r7/a/b",
            "aim/f1/planner/map",
            "aim/f1/agent/bad id/pose",
        ] {
            assert_eq!(keys.robot_of_agent_key(other), None, "{other}");
        }
    }
}
