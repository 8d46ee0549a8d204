//! Publication: goals, the joint map as region updates with full frames, and
//! the status, each counted under its topic.

use aim_mapping::OccupancyGrid;
use aim_proto::encode::{self, MapUpdateParts};
use aim_proto::{now_ns, pb, GoalSet};
use aim_transport::{Publisher, Transport};
use prost::Message;

use crate::counters::Topic;
use crate::{Counters, ServiceError};

pub(crate) struct Publishers {
    goals: Box<dyn Publisher>,
    map: Box<dyn Publisher>,
    status: Box<dyn Publisher>,
}

impl Publishers {
    pub(crate) fn new(
        transport: &dyn Transport,
        keys: &aim_proto::keys::FleetKeys,
    ) -> Result<Self, ServiceError> {
        Ok(Self {
            goals: transport.publisher(&keys.planner_goals())?,
            map: transport.publisher(&keys.planner_map())?,
            status: transport.publisher(&keys.planner_status())?,
        })
    }

    pub(crate) fn goals(&self, set: &GoalSet, counters: &mut Counters) -> Result<(), ServiceError> {
        let msg = encode::goal_assignment(set);
        put(self.goals.as_ref(), Topic::PlannerGoals, &msg, counters)
    }

    pub(crate) fn status(
        &self,
        msg: &pb::PlannerStatus,
        counters: &mut Counters,
    ) -> Result<(), ServiceError> {
        put(self.status.as_ref(), Topic::PlannerStatus, msg, counters)
    }
}

fn put(
    publisher: &dyn Publisher,
    topic: Topic,
    msg: &impl Message,
    counters: &mut Counters,
) -> Result<(), ServiceError> {
    let len = msg.encoded_len();
    publisher.put_with(len, &mut |buf| msg.encode_raw(buf))?;
    counters.sent(topic, len);
    Ok(())
}

/// What agents have of the joint map, and the next update to send them.
#[derive(Default)]
pub(crate) struct JointMapPublisher {
    /// The agents' copy (the last publications).
    published: Option<OccupancyGrid>,
    publications: u64,
    /// seq of the last publication.
    pub(crate) seq: u64,
}

impl JointMapPublisher {
    /// A new mission: the next publication is a full frame (of a grid that
    /// may differ); seq keeps counting.
    pub(crate) fn new_mission(&mut self) {
        self.published = None;
        self.publications = 0;
    }

    /// Publishes the region of `map` that changed since the last publication,
    /// or all of it when `full` (or every `full_frame_every` publications).
    pub(crate) fn publish(
        &mut self,
        map: &OccupancyGrid,
        full: bool,
        full_frame_every: u64,
        pubs: &Publishers,
        counters: &mut Counters,
    ) -> Result<(), ServiceError> {
        let copy = self
            .published
            .get_or_insert_with(|| OccupancyGrid::unknown(*map.geometry()));
        let full = full || self.publications.is_multiple_of(full_frame_every.max(1));
        let region = if full {
            Some(map.full_region())
        } else {
            map.diff_region(copy)
        };
        let Some(region) = region else {
            return Ok(());
        };
        if let Ok(patch) = map.extract(region) {
            self.seq += 1;
            // Cells go from the patch straight into the transport's buffer.
            let msg = encode::joint_map_update_message(MapUpdateParts {
                seq: self.seq,
                stamp_ns: now_ns(),
                geometry: map.geometry(),
                patch: &patch,
                full_frame: full,
                encoding: pb::CellEncoding::RleRosI8,
            });
            let len = msg.encoded_len();
            pubs.map.put_with(len, &mut |buf| msg.encode_raw(buf))?;
            counters.sent(Topic::PlannerMap, len);
            let _ = copy.write_patch(&patch);
            self.publications += 1;
        }
        Ok(())
    }
}
