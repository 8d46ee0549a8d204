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
    PlannerControl,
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
            Topic::PlannerControl => "planner.control",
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

/// Counters as a `PlannerStatus` carries them, read back by name (the names
/// are [`Counters::to_wire`]'s, so this is the one place that parses them).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WireCounters {
    /// Messages and bytes received per topic name.
    pub received: BTreeMap<String, (u64, u64)>,
    pub sent: BTreeMap<String, (u64, u64)>,
    pub rejected: BTreeMap<String, u64>,
}

impl WireCounters {
    pub fn from_wire(counters: &[aim_proto::pb::Counter]) -> Self {
        let mut out = Self::default();
        for c in counters {
            if let Some(kind) = c.name.strip_prefix("rejected.") {
                out.rejected.insert(kind.to_owned(), c.value);
                continue;
            }
            let Some((dir, rest)) = c.name.split_once('.') else {
                continue;
            };
            let map = match dir {
                "rx" => &mut out.received,
                "tx" => &mut out.sent,
                _ => continue,
            };
            if let Some(topic) = rest.strip_suffix(".msgs") {
                map.entry(topic.to_owned()).or_default().0 = c.value;
            } else if let Some(topic) = rest.strip_suffix(".bytes") {
                map.entry(topic.to_owned()).or_default().1 = c.value;
            }
        }
        out
    }

    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_counters_read_back_what_to_wire_wrote() {
        let mut c = Counters::default();
        c.received(Topic::AgentPose, 40);
        c.received(Topic::AgentPose, 44);
        c.sent(Topic::PlannerGoals, 10);
        c.reject("map", "geometry_mismatch");
        let w = WireCounters::from_wire(&c.to_wire());
        assert_eq!(w.received.get("agent.pose"), Some(&(2, 84)));
        assert_eq!(w.sent.get("planner.goals"), Some(&(1, 10)));
        assert_eq!(w.rejected.get("map.geometry_mismatch"), Some(&1));
        assert_eq!(w.rejected_total(), c.rejected_total());
    }
}
