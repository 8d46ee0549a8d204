use std::collections::BTreeMap;

/// The topics the service receives and sends, by their counter names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    AgentPose,
    AgentMap,
    SimBarrier,
    PlannerGoals,
    PlannerMap,
    PlannerStatus,
}

impl Topic {
    /// The name in counters (`rx.<name>.msgs`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Topic::AgentPose => "agent.pose",
            Topic::AgentMap => "agent.map",
            Topic::SimBarrier => "sim.barrier",
            Topic::PlannerGoals => "planner.goals",
            Topic::PlannerMap => "planner.map",
            Topic::PlannerStatus => "planner.status",
        }
    }
}

/// Messages and bytes per topic class, and rejections per reason.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Counters {
    pub received: BTreeMap<&'static str, (u64, u64)>,
    pub sent: BTreeMap<&'static str, (u64, u64)>,
    pub rejected: BTreeMap<String, u64>,
}

impl Counters {
    pub fn received(&mut self, topic: Topic, bytes: usize) {
        let e = self.received.entry(topic.name()).or_default();
        e.0 += 1;
        e.1 += bytes as u64;
    }

    pub fn sent(&mut self, topic: Topic, bytes: usize) {
        let e = self.sent.entry(topic.name()).or_default();
        e.0 += 1;
        e.1 += bytes as u64;
    }

    /// A rejected message: `topic` is the short name validation uses
    /// (`pose`, `map`, `alive`, `barrier`), `kind` the reason.
    pub fn reject(&mut self, topic: &str, kind: &str) {
        *self.rejected.entry(format!("{topic}.{kind}")).or_default() += 1;
    }

    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }

    /// As wire counters: `rx.<topic>.msgs`, `rx.<topic>.bytes`, `tx...`,
    /// `rejected.<topic>.<kind>`.
    pub fn to_wire(&self) -> Vec<aim_proto::pb::Counter> {
        let mut out = Vec::new();
        for (dir, map) in [("rx", &self.received), ("tx", &self.sent)] {
            for (topic, (msgs, bytes)) in map {
                out.push(aim_proto::pb::Counter {
                    name: format!("{dir}.{topic}.msgs"),
                    value: *msgs,
                });
                out.push(aim_proto::pb::Counter {
                    name: format!("{dir}.{topic}.bytes"),
                    value: *bytes,
                });
            }
        }
        for (k, v) in &self.rejected {
            out.push(aim_proto::pb::Counter {
                name: format!("rejected.{k}"),
                value: *v,
            });
        }
        out
    }
}
