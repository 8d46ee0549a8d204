//! iceoryx2 backend: same-host zero-copy IPC.
//!
//! * Topics: one publish-subscribe service of `[u8]` per key; the service name is
//!   the key. Publishers loan a slice and the message is encoded in place.
//! * Subscriptions to a concrete key share one iceoryx2 subscriber per key and
//!   process (64 simulated agents in one `aim sim` are one subscriber of the
//!   planner's goals, not 64): a publisher's shared memory grows with its
//!   subscriber count times their buffers, and per-handler subscribers made a
//!   64-agent sim spend seconds setting up segments. A concrete subscription
//!   gets everything published after `subscribe` returns (as on Zenoh).
//! * Wildcard subscriptions: `subscribe` opens every matching service that
//!   exists, and a discovery thread lists services every `discovery_period_ms`
//!   and subscribes to new ones that match, so the planner finds robots that
//!   appear later. These subscribers are the subscription's
//!   own and receive the service history (the last `subscriber_buffer`
//!   samples), so nothing sent before discovery is lost.
//! * iceoryx2 connects a publisher to new subscribers (and hands them the
//!   history) only when the publisher sends, so the discovery thread also updates every
//!   publisher's connections each discovery period: an idle publisher's
//!   history still reaches a subscriber that came after its last send.
//! * Liveliness: a token is an iceoryx2 node named by its key. The discovery thread lists
//!   nodes; a node whose process died is reported gone and its stale resources
//!   are removed, so a restarted process is never blocked by them.
//! * Delivery is lossless while the publisher lives: safe overflow is off and
//!   publishers retry until a subscriber has room (bounded queues give
//!   backpressure). A sample stays in its publisher's shared memory, and a
//!   subscriber maps that memory on its first read; what it has not mapped
//!   when the publisher is dropped is lost (iceoryx2 warns "Lost chunk"). A
//!   process whose last messages must be read keeps its publisher until they
//!   are (the conformance suite's publishers wait for the test's word).
//! * A subscriber attaches to the publishers that exist as it is created, but
//!   to a later publisher only when its receiver thread next polls. Until then that
//!   publisher's sends fill the subscriber's queue, and iceoryx2 drops what
//!   overflows a queue with no receiver attached rather than block on it. So
//!   a publisher that comes after its subscribers and bursts more than
//!   `subscriber_buffer` samples at once can lose some; `publisher` gives
//!   existing subscribers 10 ms to attach, which narrows that window but
//!   cannot close it under load.
//! * Two threads per transport: the receiver polls subscribers and calls the
//!   sample handlers (it spins for 100 µs after traffic, yields up to 2 ms,
//!   then sleeps 1 ms between polls while idle); the discovery thread lists
//!   nodes and services (every 5 ms it looks whether a pass is due) and calls
//!   the liveliness handlers. Listing walks every node on the host, the dead
//!   nodes of crashed processes of other prefixes included (about 10 µs
//!   each), and runs outside the registry lock, so it never holds up a poll.
//!   Opening a newly matched wildcard subscriber and the liveliness handlers
//!   do hold the registry; under steady traffic the receiver steps aside for
//!   them, and for `subscribe`, rather than take the lock straight back.
//! * Handlers run holding the registry (sample handlers on the receiver,
//!   liveliness handlers on discovery). A handler that publishes on a key
//!   this process subscribes to, faster than the process reads it, blocks
//!   for good (a send retries until delivered, and nothing drains the queue
//!   meanwhile); one that subscribes or drops a subscription deadlocks.

use std::collections::{BTreeMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, Weak};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as StaticPattern;

use crate::api::{
    LivelinessEvent, LivelinessHandler, Publisher, Sample, SampleHandler, Subscription, Token,
    Transport,
};
use crate::keyexpr::{check_key, check_pattern, matches};
use crate::{Iceoryx2Config, TransportError, WriteBuf};

type Svc = ipc_threadsafe::Service;
type Factory = PubSubFactory<Svc, [u8], ()>;
type IoxSubscriber = iceoryx2::port::subscriber::Subscriber<Svc, [u8], ()>;
type IoxPort = iceoryx2::port::publisher::Publisher<Svc, [u8], ()>;

/// A publisher port and the lock its sends hold. iceoryx2 holds the port's
/// own lock through a send, backpressure retries included, and a send can
/// wait as long as its slowest subscriber takes to read. The discovery
/// thread must not wait with it (liveliness would stall), so it takes
/// `sending` with `try_lock` and skips a publisher that is sending (the send
/// updates its connections itself).
struct PubPort {
    port: IoxPort,
    sending: Mutex<()>,
}
/// The body of one of a transport's threads.
type WorkerLoop = fn(&Shared);
/// An open subscription to one service; the factory keeps the service open.
type OpenSub = (Factory, IoxSubscriber);

fn ierr(what: &str, e: impl std::fmt::Debug) -> TransportError {
    TransportError::Iceoryx2(format!("{what}: {e:?}"))
}

struct SubEntry {
    id: u64,
    pattern: String,
    handler: SampleHandler,
    /// A wildcard subscription's own subscribers: service name ->
    /// (factory kept alive, subscriber).
    open: BTreeMap<String, OpenSub>,
}

/// A concrete key this process receives, and the subscriptions it feeds.
struct SharedService {
    /// The factory keeps the service open; the subscriber is shared.
    sub: OpenSub,
    /// Ids of the [`SubEntry`]s fed, in subscription order.
    entries: Vec<u64>,
}

struct WatchEntry {
    id: u64,
    pattern: String,
    handler: LivelinessHandler,
    alive: HashSet<String>,
}

#[derive(Default)]
struct Registry {
    subs: Vec<SubEntry>,
    /// Concrete key -> its shared subscriber.
    shared: BTreeMap<String, SharedService>,
    watches: Vec<WatchEntry>,
    next_id: u64,
}

impl Registry {
    /// Feeds concrete `key` to subscription `id`, opening the key's shared
    /// subscriber if the process does not receive it yet.
    fn attach(&mut self, shared: &Shared, key: &str, id: u64) -> Result<(), TransportError> {
        if let Some(service) = self.shared.get_mut(key) {
            service.entries.push(id);
            return Ok(());
        }
        let sub = shared.open_subscriber(key)?;
        self.shared.insert(
            key.to_owned(),
            SharedService {
                sub,
                entries: vec![id],
            },
        );
        Ok(())
    }

    /// Removes subscription or watch `id`; a shared subscriber nobody reads
    /// any more is closed.
    fn remove(&mut self, id: u64) {
        self.subs.retain(|s| s.id != id);
        self.watches.retain(|w| w.id != id);
        for service in self.shared.values_mut() {
            service.entries.retain(|&e| e != id);
        }
        self.shared.retain(|_, s| !s.entries.is_empty());
    }
}

struct Shared {
    node: Node<Svc>,
    iox_config: iceoryx2::config::Config,
    cfg: Iceoryx2Config,
    registry: Mutex<Registry>,
    stop: AtomicBool,
    /// Set when a subscription or watch is added, so discovery runs at once.
    rediscover: AtomicBool,
    /// Threads other than the receiver waiting for the registry (discovery,
    /// `subscribe`, a dropped subscription): the receiver lets them in.
    registry_waiters: AtomicUsize,
    /// This process's publishers, which the discovery thread connects to new
    /// subscribers every discovery period (see [`connect_publishers`]).
    publishers: Mutex<Vec<Weak<PubPort>>>,
}

pub struct Iceoryx2Transport {
    shared: Arc<Shared>,
    /// The receiver and the discovery thread.
    workers: Vec<JoinHandle<()>>,
}

/// iceoryx2's config for `cfg`: its prefix and root path.
fn iox_config(cfg: &Iceoryx2Config) -> Result<iceoryx2::config::Config, TransportError> {
    let mut iox_config = iceoryx2::config::Config::default();
    iox_config.global.prefix = FileName::new(cfg.prefix.as_bytes())
        .map_err(|e| TransportError::Config(format!("iceoryx2 prefix {:?}: {e:?}", cfg.prefix)))?;
    if let Some(root) = &cfg.root_path {
        let path = Path::new(root.as_bytes())
            .map_err(|e| TransportError::Config(format!("iceoryx2 root_path {root:?}: {e:?}")))?;
        iox_config.global.set_root_path(&path);
    }
    Ok(iox_config)
}

/// Removes what the dead nodes of `cfg`'s prefix left behind (a process
/// killed before it closed its transport); returns how many nodes it
/// removed. A running transport does this for its own prefix every discovery
/// period. A prefix nobody opens again (every test process has its own)
/// keeps its dead nodes until this is called, and every node on the host,
/// whatever its prefix, lengthens every transport's discovery pass.
fn remove_dead_nodes(cfg: &Iceoryx2Config) -> Result<usize, TransportError> {
    let iox_config = iox_config(cfg)?;
    let mut removed = 0;
    Node::<Svc>::list(&iox_config, |state| {
        if let NodeState::Dead(view) = state {
            // iceoryx2 lets one thread per process clean at a time; another
            // transport's discovery (or another test net) may be cleaning.
            match view.blocking_remove_stale_resources(Duration::from_secs(1)) {
                Ok(_) => removed += 1,
                Err(e) => tracing::warn!("iceoryx2 stale resources of a dead node: {e:?}"),
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| ierr("cannot list nodes", e))?;
    Ok(removed)
}

/// What [`remove_prefix`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrefixRemoval {
    /// Nothing of the prefix is left: `dead_nodes` nodes of killed processes
    /// were removed, and the prefix's node counter if there was one.
    Removed { dead_nodes: usize },
    /// `nodes` nodes of the prefix are alive (or not ours to judge): nothing
    /// was removed.
    InUse { nodes: usize },
}

/// Removes every file a prefix leaves on the host once its processes are
/// gone: the resources of its dead nodes ([`remove_dead_nodes`]) and
/// iceoryx2's node counter of the prefix (its `.global_mgmt` segment in
/// shared memory, which iceoryx2 keeps on purpose so that a prefix opened
/// again goes on counting). For a prefix private to the caller (a test
/// net, the demo): iceoryx2 requires that no process uses the prefix, so
/// while any of its nodes is not dead this removes nothing and says
/// [`PrefixRemoval::InUse`]. A process that opens the prefix after that
/// check is not seen; a shared prefix (`aim_` of a deployment) is never
/// given to this.
pub fn remove_prefix(cfg: &Iceoryx2Config) -> Result<PrefixRemoval, TransportError> {
    let iox_config = iox_config(cfg)?;
    let mut nodes = 0;
    Node::<Svc>::list(&iox_config, |state| {
        if !matches!(state, NodeState::Dead(_)) {
            nodes += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| ierr("cannot list nodes", e))?;
    if nodes > 0 {
        return Ok(PrefixRemoval::InUse { nodes });
    }
    let dead_nodes = remove_dead_nodes(cfg)?;
    // SAFETY: no node of the prefix is alive (checked above), and the
    // caller promises that no process opens the prefix again. (iceoryx2
    // 0.10 offers this removal only in its hidden `testing` module.)
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Svc>(&iox_config) }
        .map_err(|e| ierr("cannot remove the node counter", e))?;
    Ok(PrefixRemoval::Removed { dead_nodes })
}

/// A prefix private to its owner (a test net, the demo), removed with
/// [`remove_prefix`] when this is dropped. Declare it before the
/// transports and child processes of the prefix, so that it drops after
/// them; if one is still alive then, nothing is removed and a warning
/// says so.
#[derive(Debug)]
pub struct PrivatePrefix {
    cfg: Iceoryx2Config,
}

impl PrivatePrefix {
    /// The prefix (and root path) of `cfg`.
    pub fn new(cfg: &Iceoryx2Config) -> Self {
        Self { cfg: cfg.clone() }
    }
}

impl Drop for PrivatePrefix {
    fn drop(&mut self) {
        match remove_prefix(&self.cfg) {
            Ok(PrefixRemoval::Removed { .. }) => {}
            Ok(PrefixRemoval::InUse { nodes }) => tracing::warn!(
                "iceoryx2 prefix {:?} left on the host: {nodes} of its nodes are alive",
                self.cfg.prefix
            ),
            Err(e) => tracing::warn!("removing the iceoryx2 prefix {:?}: {e}", self.cfg.prefix),
        }
    }
}

impl Iceoryx2Transport {
    pub fn open(cfg: &Iceoryx2Config) -> Result<Self, TransportError> {
        let iox_config = iox_config(cfg)?;
        let node = NodeBuilder::new()
            .config(&iox_config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| ierr("cannot create node", e))?;
        let shared = Arc::new(Shared {
            node,
            iox_config,
            cfg: cfg.clone(),
            registry: Mutex::new(Registry::default()),
            stop: AtomicBool::new(false),
            rediscover: AtomicBool::new(true),
            registry_waiters: AtomicUsize::new(0),
            publishers: Mutex::new(Vec::new()),
        });
        let mut transport = Self {
            shared,
            workers: Vec::with_capacity(2),
        };
        // On an error the transport drops, which stops and joins what started.
        let loops: [(&str, WorkerLoop); 2] = [
            ("iceoryx2-rx", receive_loop),
            ("iceoryx2-disc", discovery_loop),
        ];
        for (name, run) in loops {
            let worker_shared = Arc::clone(&transport.shared);
            let worker = std::thread::Builder::new()
                .name(name.into())
                .spawn(move || run(&worker_shared))
                .map_err(|e| TransportError::Iceoryx2(format!("cannot spawn {name}: {e}")))?;
            transport.workers.push(worker);
        }
        Ok(transport)
    }
}

impl Iceoryx2Transport {
    /// Adds an entry to the registry under a fresh id and asks for an
    /// immediate discovery pass.
    fn register(
        &self,
        add: impl FnOnce(&mut Registry, u64) -> Result<(), TransportError>,
    ) -> Result<Box<dyn Subscription>, TransportError> {
        let mut reg = self
            .shared
            .lock_registry()
            .map_err(|_| TransportError::Closed)?;
        let id = reg.next_id;
        reg.next_id += 1;
        if let Err(e) = add(&mut reg, id) {
            reg.remove(id);
            return Err(e);
        }
        self.shared.rediscover.store(true, Ordering::Release);
        Ok(Box::new(Registered {
            shared: Arc::clone(&self.shared),
            id,
        }))
    }
}

impl Drop for Iceoryx2Transport {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        for worker in self.workers.drain(..) {
            if worker.join().is_err() {
                tracing::error!("iceoryx2 worker thread panicked");
            }
        }
    }
}

impl Shared {
    /// The registry, for any thread but the receiver (which polls with a
    /// plain `lock` and steps aside while this waits).
    fn lock_registry(&self) -> std::sync::LockResult<std::sync::MutexGuard<'_, Registry>> {
        self.registry_waiters.fetch_add(1, Ordering::AcqRel);
        let guard = self.registry.lock();
        self.registry_waiters.fetch_sub(1, Ordering::AcqRel);
        guard
    }

    fn service(&self, key: &str) -> Result<Factory, TransportError> {
        let name = ServiceName::new(key).map_err(|e| ierr("invalid service name", e))?;
        let c = &self.cfg;
        self.node
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .enable_safe_overflow(false)
            .subscriber_max_buffer_size(c.subscriber_buffer)
            .history_size(c.subscriber_buffer)
            .subscriber_max_borrowed_samples(4)
            .max_publishers(c.max_publishers)
            .max_subscribers(c.max_subscribers)
            .max_nodes(c.max_nodes)
            .open_or_create()
            .map_err(|e| ierr(&format!("cannot open service {key}"), e))
    }

    fn open_subscriber(&self, key: &str) -> Result<OpenSub, TransportError> {
        let factory = self.service(key)?;
        let sub = factory
            .subscriber_builder()
            .buffer_size(self.cfg.subscriber_buffer)
            .history_request(self.cfg.subscriber_buffer)
            .create()
            .map_err(|e| ierr(&format!("cannot subscribe to {key}"), e))?;
        Ok((factory, sub))
    }
}

struct IoxPublisher {
    key: String,
    publisher: Arc<PubPort>,
    _factory: Factory,
    max_payload_bytes: usize,
}

impl Publisher for IoxPublisher {
    fn put_with(
        &self,
        len: usize,
        write: &mut dyn FnMut(&mut WriteBuf<'_>),
    ) -> Result<(), TransportError> {
        if len > self.max_payload_bytes {
            return Err(TransportError::PayloadTooLarge {
                len,
                max: self.max_payload_bytes,
            });
        }
        let _sending = self
            .publisher
            .sending
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let mut sample = self
            .publisher
            .port
            .loan_slice_uninit(len)
            .map_err(|e| ierr(&format!("cannot loan {len} bytes on {}", self.key), e))?;
        let mem = sample.payload_mut();
        let mut buf = WriteBuf::from_uninit(mem);
        write(&mut buf);
        let written = buf.written();
        // Never send uninitialised bytes, even if the writer fell short.
        for b in &mut sample.payload_mut()[written..] {
            b.write(0);
        }
        // SAFETY: every byte of the slice was written above.
        let sample = unsafe { sample.assume_init() };
        sample
            .send()
            .map(|_| ())
            .map_err(|e| ierr(&format!("cannot send on {}", self.key), e))
    }

    fn key(&self) -> &str {
        &self.key
    }

    fn has_subscribers(&self) -> bool {
        // `number_of_subscribers` counts a subscriber from the moment it takes
        // a slot, before its details are written and before a publisher can
        // connect to it: a burst sent on that count went to nobody. Count
        // only registered subscribers, and connect to them now.
        let mut registered = 0usize;
        self._factory.dynamic_config().list_subscribers(|_| {
            registered += 1;
            CallbackProgression::Continue
        });
        if let Err(e) = self.publisher.port.update_connections() {
            tracing::debug!("iceoryx2 update_connections on {}: {e:?}", self.key);
        }
        registered > 0
    }
}

struct Registered {
    shared: Arc<Shared>,
    id: u64,
}

impl Subscription for Registered {}

impl Drop for Registered {
    fn drop(&mut self) {
        if let Ok(mut reg) = self.shared.lock_registry() {
            reg.remove(self.id);
        }
    }
}

struct NodeToken(#[allow(dead_code)] Node<Svc>);
impl Token for NodeToken {}

impl Transport for Iceoryx2Transport {
    fn session_id(&self) -> String {
        format!("{:?}", self.shared.node.id())
    }

    fn kind(&self) -> &'static str {
        "iceoryx2"
    }

    fn publisher(&self, key: &str) -> Result<Box<dyn Publisher>, TransportError> {
        check_key(key)?;
        let factory = self.shared.service(key)?;
        let publisher = factory
            .publisher_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| ierr(&format!("cannot create publisher on {key}"), e))?;
        // A connection counts only once both ends have attached; until a
        // subscriber's receiver polls again (at most every 1 ms when idle), a full
        // queue would drop instead of applying backpressure. Give existing
        // subscribers that moment before the first burst. (Subscribers that
        // appear later get the service history instead, so a service nobody
        // subscribes to yet needs no wait.)
        if factory.dynamic_config().number_of_subscribers() > 0 {
            if let Err(e) = publisher.update_connections() {
                tracing::debug!("iceoryx2 update_connections on {key}: {e:?}");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let publisher = Arc::new(PubPort {
            port: publisher,
            sending: Mutex::new(()),
        });
        if let Ok(mut all) = self.shared.publishers.lock() {
            all.retain(|p| p.strong_count() > 0);
            all.push(Arc::downgrade(&publisher));
        }
        Ok(Box::new(IoxPublisher {
            key: key.to_owned(),
            publisher,
            _factory: factory,
            max_payload_bytes: self.shared.cfg.max_payload_bytes,
        }))
    }

    fn subscribe(
        &self,
        pattern: &str,
        handler: SampleHandler,
    ) -> Result<Box<dyn Subscription>, TransportError> {
        check_pattern(pattern)?;
        let concrete = !is_wildcard(pattern);
        let pattern = pattern.to_owned();
        let shared = &self.shared;
        // The services a wildcard matches now, listed before the registry is
        // locked (listing reads every service's static config).
        let existing = if concrete {
            Vec::new()
        } else {
            list_services(shared)
        };
        self.register(move |reg, id| {
            // A concrete key is subscribed at once, and so is every service a
            // wildcard matches now: nothing published on them after this call
            // returns is missed. Services that appear later are discovery's.
            if concrete {
                reg.attach(shared, &pattern, id)?;
            }
            let mut entry = SubEntry {
                id,
                pattern,
                handler,
                open: BTreeMap::new(),
            };
            open_matching(shared, &mut entry, &existing);
            reg.subs.push(entry);
            Ok(())
        })
    }

    fn declare_token(&self, key: &str) -> Result<Box<dyn Token>, TransportError> {
        check_key(key)?;
        let name = NodeName::new(key).map_err(|e| ierr("invalid token name", e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&self.shared.iox_config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| ierr(&format!("cannot declare token {key}"), e))?;
        Ok(Box::new(NodeToken(node)))
    }

    fn watch_liveliness(
        &self,
        pattern: &str,
        handler: LivelinessHandler,
    ) -> Result<Box<dyn Subscription>, TransportError> {
        check_pattern(pattern)?;
        let pattern = pattern.to_owned();
        self.register(|reg, id| {
            reg.watches.push(WatchEntry {
                id,
                pattern,
                handler,
                alive: HashSet::new(),
            });
            Ok(())
        })
    }
}

/// Polls the subscribers. Discovery runs on its own thread: listing the
/// host's nodes and services takes milliseconds (tens with the stale nodes of
/// crashed processes of other prefixes, which iceoryx2 lists too), and a
/// receiver that waited for it would attach late to a new publisher and let
/// its first burst overflow.
fn receive_loop(shared: &Shared) {
    let mut last_traffic = Instant::now();
    while !shared.stop.load(Ordering::Acquire) {
        // Under steady traffic this loop would take the registry again the
        // moment it let go (a mutex is not fair), and discovery or a
        // `subscribe`, which need it too, would wait as long as the traffic
        // lasts.
        while shared.registry_waiters.load(Ordering::Acquire) > 0 {
            std::thread::yield_now();
        }
        if poll(shared) > 0 {
            last_traffic = Instant::now();
            continue;
        }
        // Spin right after traffic (low latency for the next message), then
        // yield, then sleep: an idle process costs almost nothing.
        let idle = last_traffic.elapsed();
        if idle < Duration::from_micros(100) {
            std::hint::spin_loop();
        } else if idle < Duration::from_millis(2) {
            std::thread::yield_now();
        } else {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// Every `discovery_period_ms`, and at once after a subscription or watch is
/// added: new services for wildcard subscriptions, liveliness, and
/// publishers' connections.
fn discovery_loop(shared: &Shared) {
    let period = Duration::from_millis(shared.cfg.discovery_period_ms.max(1));
    let mut last_discovery = Instant::now() - period;
    while !shared.stop.load(Ordering::Acquire) {
        if last_discovery.elapsed() >= period || shared.rediscover.swap(false, Ordering::AcqRel) {
            discover(shared);
            connect_publishers(shared);
            last_discovery = Instant::now();
        }
        // `rediscover` is seen within 5 ms; an idle process wakes 200 times
        // a second here, not 1,000.
        std::thread::sleep(Duration::from_millis(5).min(period));
    }
}

/// Connects this process's publishers to subscribers that registered since
/// their last send. iceoryx2 connects a publisher only when it sends, and
/// hands a new subscriber the service history only then; a subscriber that
/// registers just after a burst (its slot taken, its registration not yet
/// visible) would otherwise wait for the next send, and an idle publisher's
/// history would never reach it.
fn connect_publishers(shared: &Shared) {
    let alive: Vec<Arc<PubPort>> = match shared.publishers.lock() {
        Ok(mut all) => {
            all.retain(|p| p.strong_count() > 0);
            all.iter().filter_map(Weak::upgrade).collect()
        }
        Err(_) => return,
    };
    for publisher in alive {
        // A publisher that is sending is skipped (see [`PubPort`]).
        let Ok(_idle) = publisher.sending.try_lock() else {
            continue;
        };
        if let Err(e) = publisher.port.update_connections() {
            tracing::debug!("iceoryx2 update_connections: {e:?}");
        }
    }
}

/// A pattern with a `*` or `**` chunk (discovered later too), not a key.
fn is_wildcard(pattern: &str) -> bool {
    pattern.split('/').any(|c| c == "*" || c == "**")
}

fn poll(shared: &Shared) -> usize {
    let Ok(mut reg) = shared.registry.lock() else {
        return 0;
    };
    let Registry { subs, shared, .. } = &mut *reg;
    let mut delivered = 0;
    for (key, service) in shared.iter() {
        // Every subscription fed by the key sees the same shared-memory
        // sample, in subscription order.
        delivered += drain(key, &service.sub.1, &mut |sample| {
            for entry in subs.iter_mut().filter(|e| service.entries.contains(&e.id)) {
                (entry.handler)(sample);
            }
        });
    }
    for entry in subs.iter_mut() {
        for (key, (_, sub)) in &entry.open {
            delivered += drain(key, sub, &mut |sample| (entry.handler)(sample));
        }
    }
    delivered
}

/// Hands every queued sample of `sub` to `deliver`; returns how many.
fn drain(key: &str, sub: &IoxSubscriber, deliver: &mut dyn FnMut(Sample<'_>)) -> usize {
    let mut n = 0;
    loop {
        match sub.receive() {
            Ok(Some(sample)) => {
                n += 1;
                deliver(Sample {
                    key,
                    payload: sample.payload(),
                    shared_memory: true,
                    attachment: None,
                });
            }
            Ok(None) => return n,
            Err(e) => {
                tracing::warn!("iceoryx2 receive on {key}: {e:?}");
                return n;
            }
        }
    }
}

/// The names of every publish-subscribe service under this prefix.
fn list_services(shared: &Shared) -> Vec<String> {
    let mut services = Vec::new();
    let listed = Svc::list(&shared.iox_config, |details| {
        if matches!(
            details.static_details.messaging_pattern(),
            StaticPattern::PublishSubscribe(_)
        ) {
            services.push(details.static_details.name().to_string());
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("iceoryx2 service discovery failed: {e:?}");
    }
    services
}

/// Gives wildcard subscription `entry` its own subscriber of every service in
/// `services` that it matches and does not receive yet.
fn open_matching(shared: &Shared, entry: &mut SubEntry, services: &[String]) {
    if !is_wildcard(&entry.pattern) {
        return;
    }
    for name in services {
        if entry.open.contains_key(name) || !matches(&entry.pattern, name) {
            continue;
        }
        match shared.open_subscriber(name) {
            Ok(pair) => {
                entry.open.insert(name.clone(), pair);
            }
            Err(e) => tracing::warn!("{e}"),
        }
    }
}

fn discover(shared: &Shared) {
    let needs_services = shared
        .lock_registry()
        .map(|r| r.subs.iter().any(|s| is_wildcard(&s.pattern)))
        .unwrap_or(false);
    let services = if needs_services {
        list_services(shared)
    } else {
        Vec::new()
    };
    let mut alive_nodes: Vec<String> = Vec::new();
    let listed = Node::<Svc>::list(&shared.iox_config, |state| {
        match state {
            NodeState::Alive(view) => {
                if let Some(details) = view.details() {
                    alive_nodes.push(details.name().to_string());
                }
            }
            NodeState::Dead(view) => {
                if let Err(e) = view.try_remove_stale_resources() {
                    tracing::debug!("iceoryx2 stale resources of a dead node: {e:?}");
                }
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("iceoryx2 node discovery failed: {e:?}");
    }
    let Ok(mut reg) = shared.lock_registry() else {
        return;
    };
    for entry in &mut reg.subs {
        open_matching(shared, entry, &services);
    }
    for watch in &mut reg.watches {
        let now: HashSet<String> = alive_nodes
            .iter()
            .filter(|n| matches(&watch.pattern, n))
            .cloned()
            .collect();
        let mut appeared: Vec<&String> = now.difference(&watch.alive).collect();
        appeared.sort();
        for key in appeared {
            (watch.handler)(LivelinessEvent {
                key: key.clone(),
                alive: true,
            });
        }
        let mut gone: Vec<&String> = watch.alive.difference(&now).collect();
        gone.sort();
        for key in gone {
            (watch.handler)(LivelinessEvent {
                key: key.clone(),
                alive: false,
            });
        }
        watch.alive = now;
    }
}
