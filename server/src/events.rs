//! Transport callbacks validate and hand over to the service loop through one
//! bounded channel (blocking when full: backpressure, nothing dropped).

use std::sync::mpsc::SyncSender;

use aim_proto::keys::FleetKeys;
use aim_proto::validate::{self, Barrier, MapDelta, PoseSample, WireLimits};
use aim_proto::RobotId;
use aim_transport::{Subscription, Transport, TransportError};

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
}

/// `aim/<fleet>/agent/<robot>/<topic>` -> robot.
fn robot_of_key(key: &str) -> Option<RobotId> {
    let mut parts = key.split('/');
    let (_, _, agent, robot) = (parts.next()?, parts.next()?, parts.next()?, parts.next()?);
    (agent == "agent")
        .then(|| RobotId::new(robot).ok())
        .flatten()
}

pub fn subscribe(
    transport: &dyn Transport,
    keys: &FleetKeys,
    tx: SyncSender<Event>,
    limits: WireLimits,
) -> Result<Vec<Box<dyn Subscription>>, TransportError> {
    let fleet = keys.fleet().to_string();
    let mut subs = Vec::new();
    let pose_tx = tx.clone();
    subs.push(transport.subscribe(
        &format!("aim/{fleet}/agent/*/pose"),
        Box::new(move |s| {
            let event = match validate::pose(s.payload) {
                Ok(sample) => Event::Pose {
                    sample,
                    bytes: s.payload.len(),
                    key_robot: robot_of_key(s.key),
                },
                Err(e) => Event::Rejected {
                    topic: "pose",
                    kind: e.kind(),
                    bytes: s.payload.len(),
                },
            };
            let _ = pose_tx.send(event);
        }),
    )?);
    let map_tx = tx.clone();
    subs.push(transport.subscribe(
        &format!("aim/{fleet}/agent/*/map"),
        Box::new(move |s| {
            let event = match validate::map_update(s.payload, &limits) {
                Ok(delta) => Event::Map {
                    delta,
                    bytes: s.payload.len(),
                    key_robot: robot_of_key(s.key),
                },
                Err(e) => Event::Rejected {
                    topic: "map",
                    kind: e.kind(),
                    bytes: s.payload.len(),
                },
            };
            let _ = map_tx.send(event);
        }),
    )?);
    let barrier_tx = tx.clone();
    subs.push(transport.subscribe(
        &keys.sim_barrier(),
        Box::new(move |s| {
            let event = match validate::lockstep_barrier(s.payload, &limits) {
                Ok(barrier) => Event::Barrier {
                    barrier,
                    bytes: s.payload.len(),
                },
                Err(e) => Event::Rejected {
                    topic: "barrier",
                    kind: e.kind(),
                    bytes: s.payload.len(),
                },
            };
            let _ = barrier_tx.send(event);
        }),
    )?);
    let prefix = keys.clone();
    subs.push(transport.watch_liveliness(
        &format!("aim/{fleet}/alive/agent/*"),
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
