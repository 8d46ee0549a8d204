//! A ROS 2 node over an aim transport session (Zenoh): publishers that put
//! rmw_zenoh's attachment on every sample, subscriptions that read either
//! attachment layout and drop (and count) samples without one, and the graph
//! tokens that make the node and its topics show up in `ros2 node list` and
//! `ros2 topic list`. The planner's RViz output and the agent's ROS 2
//! backend are both built on it.
//!
//! Transient local (latched) topics follow rmw_zenoh's advanced
//! publisher and subscriber (Jazzy >= 0.2.2, Humble >= 0.1.2): a latched
//! publisher keeps its last sample and answers history queries on
//! `<data key>/@adv/pub/<zid>/uhlc/_` (with a liveliness token there, which
//! late subscribers watch for) with that sample on the data key, attachment
//! included; a latched subscription asks `<data key>/@adv/**?_max=1` once
//! when it starts, so a map published before it existed arrives at once.
//! (Older rmw_zenoh releases used a publication cache on `<zid>/<data key>`,
//! not served here: their subscribers get the next publication.)

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use aim_transport::{Publisher, Subscription, Token, Transport, TransportError};

use crate::rmw::{self, Attachment, AttachmentFormat, EntityKind, Node, Qos, RmwError};
use crate::Distro;

#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error(transparent)]
    Rmw(#[from] RmwError),
    #[error(transparent)]
    Transport(#[from] TransportError),
}

/// Called on the transport's thread with each payload that came with a
/// valid rmw_zenoh attachment.
pub type RosHandler = Box<dyn FnMut(&[u8], Attachment) + Send + 'static>;

/// Who the node is on the ROS side.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeSettings {
    /// `ROS_DOMAIN_ID`.
    pub domain_id: u32,
    /// Key form (type hashes) and message layouts.
    pub distro: Distro,
    /// The attachment layout written (both are read).
    pub attachment: AttachmentFormat,
    /// `/` for none, or e.g. `/robot1`; relative topics resolve inside it.
    pub namespace: String,
    pub name: String,
}

/// A node: its graph token, and the entity ids it hands out.
pub struct RosNode {
    node: Node,
    settings: NodeSettings,
    next_entity: u64,
    _token: Box<dyn Token>,
}

impl RosNode {
    pub fn new(transport: &dyn Transport, settings: NodeSettings) -> Result<Self, NodeError> {
        let node = Node::new(
            settings.domain_id,
            &transport.session_id(),
            0,
            &settings.namespace,
            &settings.name,
        )?;
        let token = transport.declare_token(&node.token())?;
        Ok(Self {
            node,
            settings,
            next_entity: 1,
            _token: token,
        })
    }

    pub fn settings(&self) -> &NodeSettings {
        &self.settings
    }

    /// `topic` resolved in the node's namespace (`scan` -> `/robot1/scan`).
    pub fn resolve(&self, topic: &str) -> Result<String, NodeError> {
        Ok(rmw::qualified(&self.settings.namespace, topic)?)
    }

    fn entity(
        &mut self,
        kind: EntityKind,
        topic: &str,
        type_name: &str,
        qos: Qos,
    ) -> Result<(String, String), NodeError> {
        let fq = self.resolve(topic)?;
        let id = self.next_entity;
        self.next_entity += 1;
        let token = self
            .node
            .entity_token(id, kind, &fq, type_name, self.settings.distro, qos)?;
        Ok((fq, token))
    }

    /// A publisher of `type_name` on `topic`.
    pub fn publisher(
        &mut self,
        transport: &dyn Transport,
        topic: &str,
        type_name: &str,
        qos: Qos,
    ) -> Result<RosPublisher, NodeError> {
        let (fq, token) = self.entity(EntityKind::Publisher, topic, type_name, qos)?;
        let key = rmw::data_key(
            self.settings.domain_id,
            &fq,
            type_name,
            self.settings.distro,
        )?;
        let latched = if qos.transient_local {
            let last: LastSample = Arc::default();
            let history = format!("{key}/@adv/pub/{}/uhlc/_", transport.session_id());
            let (held, reply_key) = (Arc::clone(&last), key.clone());
            let queryable = transport.declare_queryable(
                &history,
                Box::new(move |mut q| {
                    let sample = held
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner)
                        .clone();
                    if let Some((payload, attachment)) = sample {
                        if let Err(e) = q.reply(&reply_key, &payload, Some(&attachment)) {
                            tracing::debug!("history reply on {reply_key}: {e}");
                        }
                    }
                }),
            )?;
            let token = transport.declare_token(&history)?;
            Some(Latched {
                last,
                _queryable: queryable,
                _token: token,
            })
        } else {
            None
        };
        Ok(RosPublisher {
            publisher: transport.publisher(&key)?,
            gid: rmw::gid(&token),
            _token: transport.declare_token(&token)?,
            seq: 0,
            format: self.settings.attachment,
            topic: fq,
            latched,
        })
    }

    /// Subscribes to `type_name` on `topic`, from publishers of either
    /// distribution's key form. `handler` runs on the transport's thread
    /// with each payload that came with a valid attachment.
    pub fn subscribe(
        &mut self,
        transport: &dyn Transport,
        topic: &str,
        type_name: &str,
        qos: Qos,
        mut handler: RosHandler,
    ) -> Result<RosSubscription, NodeError> {
        let (fq, token) = self.entity(EntityKind::Subscription, topic, type_name, qos)?;
        let pattern = rmw::data_pattern(self.settings.domain_id, &fq, type_name)?;
        let counters = Arc::new(SubscriptionCounters::default());
        // Live samples and history replies go through the same checks, and
        // each publisher's samples are taken in order, once: a history reply
        // that arrives after a newer live sample is dropped.
        let deliver = {
            let c = Arc::clone(&counters);
            let mut newest: std::collections::HashMap<[u8; 16], i64> = Default::default();
            Arc::new(Mutex::new(
                move |payload: &[u8], attachment: Option<&[u8]>| match attachment
                    .map(Attachment::decode)
                {
                    Some(Ok(a)) if newest.get(&a.gid).is_some_and(|&n| a.sequence_number <= n) => {
                        c.duplicates.fetch_add(1, Ordering::Relaxed);
                    }
                    Some(Ok(a)) => {
                        if newest.len() >= MAX_PUBLISHERS && !newest.contains_key(&a.gid) {
                            newest.clear();
                        }
                        newest.insert(a.gid, a.sequence_number);
                        c.received.fetch_add(1, Ordering::Relaxed);
                        handler(payload, a);
                    }
                    Some(Err(_)) => {
                        c.bad_attachment.fetch_add(1, Ordering::Relaxed);
                    }
                    None => {
                        c.no_attachment.fetch_add(1, Ordering::Relaxed);
                    }
                },
            ))
        };
        let live = Arc::clone(&deliver);
        let sub = transport.subscribe(
            &pattern,
            Box::new(move |s| {
                let mut d = live
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                d(s.payload, s.attachment);
            }),
        )?;
        if qos.transient_local {
            // The latched sample published before this subscription.
            let history = format!("{pattern}/@adv/**?_max=1;_anyke");
            match transport.get(&history, None, HISTORY_TIMEOUT) {
                Ok(replies) => {
                    let mut d = deliver
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                    for r in &replies {
                        d(&r.payload, r.attachment.as_deref());
                    }
                }
                Err(e) => tracing::debug!("no history for {fq}: {e}"),
            }
        }
        Ok(RosSubscription {
            _sub: sub,
            _token: transport.declare_token(&token)?,
            counters,
            topic: fq,
        })
    }
}

/// Publishers per subscription whose newest sequence number is kept.
const MAX_PUBLISHERS: usize = 1024;

/// How long a latched subscription waits for history when it starts.
const HISTORY_TIMEOUT: Duration = Duration::from_secs(2);

/// A latched publisher's last payload and attachment.
type LastSample = Arc<Mutex<Option<(Vec<u8>, Vec<u8>)>>>;

/// A latched publisher's last sample and what serves it.
struct Latched {
    last: LastSample,
    _queryable: Box<dyn Subscription>,
    _token: Box<dyn Token>,
}

/// One ROS topic this node publishes: its data publisher, graph token, GID
/// and sequence counter (and, latched, its last sample).
pub struct RosPublisher {
    publisher: Box<dyn Publisher>,
    _token: Box<dyn Token>,
    gid: [u8; 16],
    seq: i64,
    format: AttachmentFormat,
    topic: String,
    latched: Option<Latched>,
}

impl RosPublisher {
    /// Publishes one CDR payload with the next attachment.
    pub fn put(&mut self, payload: &[u8]) -> Result<(), NodeError> {
        self.seq += 1;
        let attachment = Attachment {
            sequence_number: self.seq,
            source_timestamp_ns: now_ns(),
            gid: self.gid,
        };
        let attachment = attachment.encode(self.format);
        self.publisher.put_attached(payload, &attachment)?;
        if let Some(l) = &self.latched {
            *l.last
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner) =
                Some((payload.to_vec(), attachment));
        }
        Ok(())
    }

    /// The fully qualified topic.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    pub fn gid(&self) -> [u8; 16] {
        self.gid
    }

    /// Whether a subscriber is matched (as far as the transport can tell).
    pub fn has_subscribers(&self) -> bool {
        self.publisher.has_subscribers()
    }

    /// Samples put so far.
    pub fn sent(&self) -> i64 {
        self.seq
    }
}

/// What a subscription let through and what it dropped.
#[derive(Debug, Default)]
pub struct SubscriptionCounters {
    pub received: AtomicU64,
    /// Samples without an attachment (not from an rmw_zenoh publisher).
    pub no_attachment: AtomicU64,
    /// Samples whose attachment is neither layout.
    pub bad_attachment: AtomicU64,
    /// Samples not newer than one already taken from their publisher (a
    /// history reply after the live sample, a repeat).
    pub duplicates: AtomicU64,
}

/// Keeps a subscription and its graph token alive.
pub struct RosSubscription {
    _sub: Box<dyn Subscription>,
    _token: Box<dyn Token>,
    counters: Arc<SubscriptionCounters>,
    topic: String,
}

impl RosSubscription {
    pub fn counters(&self) -> &SubscriptionCounters {
        &self.counters
    }

    /// The fully qualified topic.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// Nanoseconds since the UNIX epoch (the attachment's source timestamp).
pub fn now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}
