//! Transport callbacks validate and hand over to the service loop through one
//! bounded channel (blocking when full: backpressure, nothing dropped).

use std::sync::mpsc::SyncSender;

use aim_proto::keys::FleetKeys;
use aim_proto::validate::{self, Barrier, MapDelta, PoseSample, WireLimits};
use aim_proto::{RobotId, WireError};
use aim_transport::{Sample, Subscription, Transport, TransportError};

pub enum Event {
    Pose {
        sample: PoseSample,
        bytes: usize,
        key_robot: Option<RobotId>,
    },
    Map {
        delta: MapDelta,
        bytes: usize,
        key_robot: Option<RobotId>,
    },
    Alive {
        robot: RobotId,
        alive: bool,
    },
    /// Lockstep: the sim waits at a planning boundary.
    Barrier {
        barrier: Barrier,
        bytes: usize,
    },
    Rejected {
        topic: &'static str,
        kind: &'static str,
        bytes: usize,
    },
    /// An operator's command (`aim/<fleet>/planner/control`).
    Command(crate::control::Request),
    /// The decision worker is back with a job: decided, or the reason its
    /// planner panicked.
    Planned(Result<Box<crate::decide::Planned>, String>),
}

/// Subscribes to `key`; every sample becomes `decode`'s event, or a counted
/// rejection on `topic`.
fn validated(
    transport: &dyn Transport,
    key: &str,
    topic: &'static str,
    tx: SyncSender<Event>,
    decode: impl Fn(&Sample<'_>) -> Result<Event, WireError> + Send + 'static,
) -> Result<Box<dyn Subscription>, TransportError> {
    transport.subscribe(
        key,
        Box::new(move |s| {
            let event = decode(&s).unwrap_or_else(|e| Event::Rejected {
                topic,
                kind: e.kind(),
                bytes: s.payload.len(),
            });
            let _ = tx.send(event);
        }),
    )
}

pub fn subscribe(
    transport: &dyn Transport,
    keys: &FleetKeys,
    tx: SyncSender<Event>,
    limits: WireLimits,
) -> Result<Vec<Box<dyn Subscription>>, TransportError> {
    let mut subs = Vec::new();
    let pose_keys = keys.clone();
    subs.push(validated(
        transport,
        &keys.all_agent_poses(),
        "pose",
        tx.clone(),
        move |s| {
            validate::pose(s.payload).map(|sample| Event::Pose {
                sample,
                bytes: s.payload.len(),
                key_robot: pose_keys.robot_of_agent_key(s.key),
            })
        },
    )?);
    let map_keys = keys.clone();
    subs.push(validated(
        transport,
        &keys.all_agent_maps(),
        "map",
        tx.clone(),
        move |s| {
            validate::map_update(s.payload, &limits).map(|delta| Event::Map {
                delta,
                bytes: s.payload.len(),
                key_robot: map_keys.robot_of_agent_key(s.key),
            })
        },
    )?);
    subs.push(validated(
        transport,
        &keys.sim_barrier(),
        "barrier",
        tx.clone(),
        move |s| {
            validate::lockstep_barrier(s.payload, &limits).map(|barrier| Event::Barrier {
                barrier,
                bytes: s.payload.len(),
            })
        },
    )?);
    let prefix = keys.clone();
    subs.push(transport.watch_liveliness(
        &keys.all_alive_agents(),
        Box::new(move |e| {
            if let Some(robot) = prefix.robot_of_alive_key(&e.key) {
                let _ = tx.send(Event::Alive {
                    robot,
                    alive: e.alive,
                });
            }
        }),
    )?);
    Ok(subs)
}
