//! Lockstep mode, the planner's side: a barrier from the simulator waits
//! until the service has exactly the poses and map updates it lists, then
//! gets one decision; a resent barrier gets the same answer again.

use aim_proto::validate::Barrier;
use aim_proto::{GoalSet, RobotId};

use crate::fleet::Fleet;
use crate::publish::Publishers;
use crate::{Counters, ServiceError};

#[derive(Default)]
pub(crate) struct Lockstep {
    /// The barrier waiting for its data.
    barrier: Option<Barrier>,
    /// The last answer, resent when its barrier is resent.
    answered: Option<GoalSet>,
}

/// A barrier whose data is in: decide for these robots.
pub(crate) struct Due {
    pub(crate) active: Vec<RobotId>,
    pub(crate) step: u64,
    pub(crate) boundary: u64,
    /// Boundary 1 after others: a new simulation run.
    pub(crate) new_run: bool,
}

impl Lockstep {
    pub(crate) fn offer(&mut self, barrier: Barrier) {
        self.barrier = Some(barrier);
    }

    /// Answers a resent barrier again, drops a stale one, and returns the
    /// pending barrier once `fleet` has its data.
    pub(crate) fn poll(
        &mut self,
        fleet: &Fleet,
        pubs: &Publishers,
        counters: &mut Counters,
    ) -> Result<Option<Due>, ServiceError> {
        let Some(barrier) = self.barrier.as_ref() else {
            return Ok(None);
        };
        let last = self.answered.as_ref().map_or(0, |a| a.boundary);
        if barrier.boundary == last {
            // The sim resent a barrier we answered: answer again.
            if let Some(set) = &self.answered {
                pubs.goals(set, counters)?;
            }
            self.barrier = None;
            return Ok(None);
        }
        if barrier.boundary < last && barrier.boundary != 1 {
            self.barrier = None;
            return Ok(None);
        }
        if !fleet.has_data_of(barrier) {
            return Ok(None);
        }
        let Some(barrier) = self.barrier.take() else {
            return Ok(None);
        };
        let new_run = barrier.boundary == 1 && last > 0;
        if new_run {
            tracing::info!("lockstep: a new simulation run, the planner starts afresh");
        }
        Ok(Some(Due {
            active: barrier.robots.iter().map(|(id, _, _)| id.clone()).collect(),
            step: barrier.step,
            boundary: barrier.boundary,
            new_run,
        }))
    }

    /// The answer to the barrier just decided.
    pub(crate) fn answered(&mut self, set: GoalSet) {
        self.answered = Some(set);
    }
}
