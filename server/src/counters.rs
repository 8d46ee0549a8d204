use std::collections::BTreeMap;

/// Messages and bytes per topic class, and rejections per reason.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Counters {
    pub received: BTreeMap<&'static str, (u64, u64)>,
    pub sent: BTreeMap<&'static str, (u64, u64)>,
    pub rejected: BTreeMap<String, u64>,
}

impl Counters {
    pub fn received(&mut self, topic: &'static str, bytes: usize) {
        let e = self.received.entry(topic).or_default();
        e.0 += 1;
        e.1 += bytes as u64;
    }

    pub fn sent(&mut self, topic: &'static str, bytes: usize) {
        let e = self.sent.entry(topic).or_default();
        e.0 += 1;
        e.1 += bytes as u64;
    }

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
