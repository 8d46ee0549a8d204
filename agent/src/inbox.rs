//! Messages from the planner, validated on the transport thread and queued
//! (bounded; the newest goal wins, joint-map updates are never dropped while
//! the queue has room, and counted when it has not).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::Arc;

use aim_proto::validate::{self, GoalSet, MapDelta, WireLimits};

pub enum Inbound {
    Goals(GoalSet),
    JointMap(MapDelta),
}

#[derive(Debug, Default)]
pub struct InboxCounters {
    pub rejected: AtomicU64,
    pub dropped: AtomicU64,
}

pub fn channel(capacity: usize) -> (SyncSender<Inbound>, Receiver<Inbound>) {
    std::sync::mpsc::sync_channel(capacity)
}

pub fn push(tx: &SyncSender<Inbound>, counters: &Arc<InboxCounters>, msg: Inbound) {
    if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(msg) {
        counters.dropped.fetch_add(1, Ordering::Relaxed);
    }
}

pub fn decode_goals(
    bytes: &[u8],
    limits: &WireLimits,
    counters: &InboxCounters,
) -> Option<Inbound> {
    match validate::goal_assignment(bytes, limits) {
        Ok(g) => Some(Inbound::Goals(g)),
        Err(e) => {
            counters.rejected.fetch_add(1, Ordering::Relaxed);
            tracing::debug!("rejected goal assignment: {e}");
            None
        }
    }
}

pub fn decode_joint_map(
    bytes: &[u8],
    limits: &WireLimits,
    counters: &InboxCounters,
) -> Option<Inbound> {
    match validate::joint_map_update(bytes, limits) {
        Ok(m) => Some(Inbound::JointMap(m)),
        Err(e) => {
            counters.rejected.fetch_add(1, Ordering::Relaxed);
            tracing::debug!("rejected joint map update: {e}");
            None
        }
    }
}
