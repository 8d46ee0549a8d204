//! Operator control: `PlannerCommand` queries on `aim/<fleet>/planner/control`
//! (a Zenoh queryable), answered with a `PlannerCommandReply` once the
//! service loop has applied the command.
//!
//! The run state: `RUNNING` (exploring), `PAUSED` (every robot holds),
//! `RETURNING` (every robot is sent to its home: where the planner first
//! heard it in this mission) and `DONE` (stopped, or every robot home:
//! everyone holds). Excluded robots get no goals and hold in any state.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::time::{Duration, Instant};

use aim_mapping::WorldPoint;
use aim_proto::keys::FleetKeys;
use aim_proto::validate::{self, ControlCommand};
use aim_proto::{pb, RobotId};
use aim_transport::{Subscription, Transport, TransportError};
use prost::Message;

use crate::events::Event;

/// A robot this close to its home is home, metres.
pub const HOME_TOLERANCE_M: f64 = 0.5;
/// How long a query waits for the service loop.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(3);

/// The run state and what the operator has set.
#[derive(Debug, Clone)]
pub(crate) struct Control {
    pub(crate) state: pb::PlannerState,
    /// What RESUME returns to.
    paused_from: pb::PlannerState,
    pub(crate) excluded: BTreeSet<RobotId>,
    /// Where each robot was first heard in this mission.
    pub(crate) homes: BTreeMap<RobotId, WorldPoint>,
    /// When exploration was first complete in this mission (0: not yet).
    pub(crate) exploration_done_ns: u64,
}

impl Default for Control {
    fn default() -> Self {
        Self {
            state: pb::PlannerState::Running,
            paused_from: pb::PlannerState::Running,
            excluded: BTreeSet::new(),
            homes: BTreeMap::new(),
            exploration_done_ns: 0,
        }
    }
}

impl Control {
    /// A new mission: exploring again, homes and the done event afresh
    /// (exclusions stay: they are the operator's).
    pub(crate) fn new_mission(&mut self) {
        self.state = pb::PlannerState::Running;
        self.homes.clear();
        self.exploration_done_ns = 0;
    }

    pub(crate) fn excluded_names(&self) -> Vec<String> {
        self.excluded.iter().map(ToString::to_string).collect()
    }

    /// Applies a state command; `Err` with the reason when it does not
    /// apply. `SetPlanner` is the service's (it needs the factory).
    pub(crate) fn apply(&mut self, cmd: &ControlCommand) -> Result<(), String> {
        use pb::PlannerState as S;
        match cmd {
            ControlCommand::Status | ControlCommand::SetPlanner(_) => {}
            ControlCommand::Start => self.state = S::Running,
            ControlCommand::Pause => match self.state {
                S::Running | S::Returning => {
                    self.paused_from = self.state;
                    self.state = S::Paused;
                }
                S::Paused => {}
                _ => return Err("nothing to pause: the run is done".into()),
            },
            ControlCommand::Resume => match self.state {
                S::Paused => self.state = self.paused_from,
                S::Running | S::Returning => {}
                _ => return Err("not paused: the run is done (START explores again)".into()),
            },
            ControlCommand::ReturnHome => self.state = S::Returning,
            ControlCommand::Stop => self.state = S::Done,
            ControlCommand::Exclude(r) => {
                self.excluded.insert(r.clone());
            }
            ControlCommand::Include(r) => {
                self.excluded.remove(r);
            }
        }
        Ok(())
    }

    /// Returning: every robot of `at` is within [`HOME_TOLERANCE_M`] of its
    /// home; then the run is done.
    pub(crate) fn check_home(&mut self, at: &[(RobotId, WorldPoint)]) {
        if self.state != pb::PlannerState::Returning || at.is_empty() {
            return;
        }
        let home = at.iter().all(|(r, p)| {
            self.homes
                .get(r)
                .is_none_or(|h| h.distance_m(*p) <= HOME_TOLERANCE_M)
        });
        if home {
            tracing::info!(robots = at.len(), "every robot is home: the run is done");
            self.state = pb::PlannerState::Done;
        }
    }
}

/// A command from the queryable, and where its answer goes.
pub(crate) struct Request {
    pub(crate) command: ControlCommand,
    pub(crate) answer: SyncSender<pb::PlannerCommandReply>,
    /// The querier was told "no answer" after this: a request the loop takes
    /// later is dropped, not applied behind the operator's back.
    pub(crate) deadline: Instant,
}

fn refused(error: String) -> pb::PlannerCommandReply {
    pb::PlannerCommandReply {
        accepted: false,
        error,
        ..pb::PlannerCommandReply::default()
    }
}

/// Declares the control queryable: each query's payload is validated (a
/// malformed one is answered with the reason and counted), handed to the
/// service loop, and answered with the loop's reply.
pub(crate) fn queryable(
    transport: &dyn Transport,
    keys: &FleetKeys,
    tx: SyncSender<Event>,
) -> Result<Box<dyn Subscription>, TransportError> {
    let key = keys.planner_control();
    let reply_key = key.clone();
    transport.declare_queryable(
        &key,
        Box::new(move |mut q| {
            let bytes = q.payload.unwrap_or_default();
            let reply = match validate::planner_command(bytes) {
                Err(e) => {
                    let _ = tx.send(Event::Rejected {
                        topic: "control",
                        kind: e.kind(),
                        bytes: bytes.len(),
                    });
                    refused(format!("malformed PlannerCommand: {e}"))
                }
                Ok(command) => {
                    let (answer, rx) = sync_channel(1);
                    let deadline = Instant::now() + ANSWER_TIMEOUT;
                    // Never block Zenoh's thread on a full queue: a busy
                    // planner says so.
                    match tx.try_send(Event::Command(Request {
                        command,
                        answer,
                        deadline,
                    })) {
                        Ok(()) => rx.recv_timeout(ANSWER_TIMEOUT).unwrap_or_else(|_| {
                            refused(format!(
                                "the planner did not answer within {} s; the command was not applied",
                                ANSWER_TIMEOUT.as_secs()
                            ))
                        }),
                        Err(TrySendError::Full(_)) => {
                            refused("the planner is busy (its event queue is full); ask again".into())
                        }
                        Err(TrySendError::Disconnected(_)) => {
                            refused("the planner is stopping".into())
                        }
                    }
                }
            };
            // The reply goes on the control key itself (the query may have
            // asked with a wildcard).
            if let Err(e) = q.reply(&reply_key, &reply.encode_to_vec(), None) {
                tracing::warn!("could not answer a control query: {e}");
            }
        }),
    )
}
