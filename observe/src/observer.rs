//! The fleet participant behind the live view and the recorder.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

use aim_proto::keys::{FleetKeys, WireMessage};
use aim_transport::{Subscription, Transport};
use foxglove::messages::{Grid, SceneUpdate};
use foxglove::{Channel, Context, McapWriteOptions, PartialMetadata, RawChannel, Schema};

use crate::scene::FleetScene;
use crate::{ObserveError, LIVELINESS_ENCODING, PROTOBUF};

/// Topics of the derived channels (Foxglove schemas): the joint map as a
/// `foxglove.Grid` and the scene as a `foxglove.SceneUpdate`.
pub const DERIVED_TOPICS: [&str; 2] = ["/map", "/scene"];

/// What an [`Observer`] serves and records.
#[derive(Debug, Clone)]
pub struct ObserverOptions {
    /// Serve the live view (Foxglove WebSocket protocol) on `host:port`.
    pub listen: Option<String>,
    /// Record into this MCAP file (it must not exist yet).
    pub record: Option<PathBuf>,
    /// The derived channels are published at most this often, Hz.
    pub derived_hz: f64,
    /// Bytes of received messages that may wait for the observer's thread;
    /// beyond that new messages are dropped and counted (bounded memory).
    pub queue_bytes: usize,
    /// MCAP chunk size, bytes (a crash loses at most the open chunk).
    pub chunk_bytes: u64,
    /// Written into the recording's `aim` metadata record.
    pub metadata: BTreeMap<String, String>,
}

impl Default for ObserverOptions {
    fn default() -> Self {
        Self {
            listen: None,
            record: None,
            derived_hz: 2.0,
            queue_bytes: 256 << 20,
            chunk_bytes: 1 << 20,
            metadata: BTreeMap::new(),
        }
    }
}

/// What an observer saw, when it stops.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ObserverReport {
    /// Wire messages by `aim.v1` type: count and bytes.
    pub messages: BTreeMap<String, (u64, u64)>,
    /// Liveliness changes of the fleet's tokens.
    pub liveliness_events: u64,
    /// Keys under the fleet's prefix that carry no `aim.v1` message (not
    /// recorded).
    pub unknown_keys: u64,
    /// Messages that did not validate for the derived channels (still
    /// recorded as they arrived).
    pub rejected: u64,
    /// Messages dropped because the queue to the observer's thread was full.
    pub dropped: u64,
    pub derived_maps: u64,
    pub derived_scenes: u64,
}

enum Event {
    Sample {
        key: String,
        payload: Vec<u8>,
        recv_ns: u64,
    },
    Alive {
        key: String,
        alive: bool,
        recv_ns: u64,
    },
    Stop,
}

/// Subscribes to a fleet's wire and feeds the live view and the recording.
pub struct Observer {
    tx: mpsc::Sender<Event>,
    worker: Option<std::thread::JoinHandle<Result<ObserverReport, ObserveError>>>,
    subscriptions: Vec<Box<dyn Subscription>>,
    /// The session the subscriptions live on (closing it ends them).
    _transport: Arc<dyn Transport>,
    server: Option<foxglove::WebSocketServerHandle>,
    dropped: Arc<AtomicU64>,
    port: Option<u16>,
}

impl Observer {
    /// Starts observing `keys`' fleet on `transport`: the WebSocket server
    /// and the MCAP file (if asked for) are up when this returns.
    pub fn start(
        transport: Arc<dyn Transport>,
        keys: &FleetKeys,
        options: ObserverOptions,
    ) -> Result<Self, ObserveError> {
        let ctx = Context::new();
        let mcap = match &options.record {
            Some(path) => {
                if path.exists() {
                    return Err(ObserveError::Exists { path: path.clone() });
                }
                let writer = ctx
                    .mcap_writer_with_options(
                        McapWriteOptions::new()
                            .compression(Some(foxglove::McapCompression::Zstd))
                            .chunk_size(Some(options.chunk_bytes)),
                    )
                    .create_new_buffered_file(path)
                    .map_err(|e| ObserveError::Recording {
                        path: path.clone(),
                        reason: e.to_string(),
                    })?;
                let mut meta = options.metadata.clone();
                meta.insert("fleet".into(), keys.fleet().to_string());
                meta.insert("aim_version".into(), env!("CARGO_PKG_VERSION").into());
                meta.insert("started_ns".into(), aim_proto::now_ns().to_string());
                writer
                    .write_metadata("aim", meta)
                    .map_err(|e| ObserveError::Recording {
                        path: path.clone(),
                        reason: e.to_string(),
                    })?;
                Some((path.clone(), writer))
            }
            None => None,
        };
        let (server, port) = match &options.listen {
            Some(addr) => {
                let (host, port) = addr
                    .rsplit_once(':')
                    .and_then(|(h, p)| Some((h.to_owned(), p.parse::<u16>().ok()?)))
                    .ok_or_else(|| ObserveError::Listen(addr.clone()))?;
                let handle = foxglove::WebSocketServer::new()
                    .name(format!("aim {}", keys.fleet()))
                    .context(&ctx)
                    .bind(host, port)
                    .start_blocking()?;
                let port = handle.port();
                (Some(handle), Some(port))
            }
            None => (None, None),
        };
        let (tx, rx) = mpsc::channel();
        let queued = Arc::new(AtomicUsize::new(0));
        let dropped = Arc::new(AtomicU64::new(0));
        let worker = {
            let keys = keys.clone();
            let queued = Arc::clone(&queued);
            let derived_period = Duration::from_secs_f64(1.0 / options.derived_hz.max(0.01));
            std::thread::Builder::new()
                .name("observer".into())
                .spawn(move || {
                    let mut w = Worker::new(ctx, keys, mcap);
                    w.run(&rx, &queued, derived_period);
                    w.finish()
                })
                .map_err(|e| ObserveError::Io {
                    path: "observer thread".into(),
                    source: e,
                })?
        };
        let mut subscriptions = Vec::new();
        {
            let tx = tx.clone();
            let queued = Arc::clone(&queued);
            let dropped = Arc::clone(&dropped);
            let limit = options.queue_bytes;
            subscriptions.push(transport.subscribe(
                &keys.fleet_all(),
                Box::new(move |s| {
                    let n = s.payload.len();
                    if queued.fetch_add(n, Ordering::Relaxed) + n > limit {
                        queued.fetch_sub(n, Ordering::Relaxed);
                        dropped.fetch_add(1, Ordering::Relaxed);
                        return;
                    }
                    let _ = tx.send(Event::Sample {
                        key: s.key.to_owned(),
                        payload: s.payload.to_vec(),
                        recv_ns: aim_proto::now_ns(),
                    });
                }),
            )?);
        }
        {
            let tx = tx.clone();
            let pattern = format!("aim/{}/alive/**", keys.fleet());
            subscriptions.push(transport.watch_liveliness(
                &pattern,
                Box::new(move |e| {
                    let _ = tx.send(Event::Alive {
                        key: e.key,
                        alive: e.alive,
                        recv_ns: aim_proto::now_ns(),
                    });
                }),
            )?);
        }
        Ok(Self {
            tx,
            worker: Some(worker),
            subscriptions,
            _transport: transport,
            server,
            dropped,
            port,
        })
    }

    /// The live view's port (the one bound when `listen` asked for port 0).
    pub fn port(&self) -> Option<u16> {
        self.port
    }

    /// Stops observing: unsubscribes, writes what is queued, closes the
    /// recording (its summary and footer) and the server.
    pub fn finish(mut self) -> Result<ObserverReport, ObserveError> {
        self.subscriptions.clear();
        let _ = self.tx.send(Event::Stop);
        let report = match self.worker.take() {
            Some(w) => w.join().unwrap_or_else(|_| {
                Err(ObserveError::Recording {
                    path: "observer thread".into(),
                    reason: "panicked".into(),
                })
            }),
            None => Ok(ObserverReport::default()),
        };
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
        report.map(|mut r| {
            r.dropped += self.dropped.load(Ordering::Relaxed);
            r
        })
    }
}

impl Drop for Observer {
    fn drop(&mut self) {
        self.subscriptions.clear();
        let _ = self.tx.send(Event::Stop);
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

/// The observer's thread: channels, the derived scene and the recording.
struct Worker {
    ctx: Arc<Context>,
    keys: FleetKeys,
    raw: HashMap<String, Arc<RawChannel>>,
    map: Channel<Grid>,
    scene_channel: Channel<SceneUpdate>,
    scene: FleetScene,
    mcap: Option<(PathBuf, foxglove::McapWriterHandle<BufWriter<File>>)>,
    report: ObserverReport,
    map_dirty: bool,
    scene_dirty: bool,
    last_derived: Option<Instant>,
    last_ns: u64,
}

impl Worker {
    fn new(
        ctx: Arc<Context>,
        keys: FleetKeys,
        mcap: Option<(PathBuf, foxglove::McapWriterHandle<BufWriter<File>>)>,
    ) -> Self {
        let map = ctx.channel_builder(DERIVED_TOPICS[0]).build::<Grid>();
        let scene_channel = ctx
            .channel_builder(DERIVED_TOPICS[1])
            .build::<SceneUpdate>();
        Self {
            ctx,
            keys,
            raw: HashMap::new(),
            map,
            scene_channel,
            scene: FleetScene::default(),
            mcap,
            report: ObserverReport::default(),
            map_dirty: false,
            scene_dirty: false,
            last_derived: None,
            last_ns: 0,
        }
    }

    fn run(&mut self, rx: &mpsc::Receiver<Event>, queued: &AtomicUsize, period: Duration) {
        loop {
            match rx.recv_timeout(period / 2) {
                Ok(Event::Stop) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
                Ok(Event::Sample {
                    key,
                    payload,
                    recv_ns,
                }) => {
                    queued.fetch_sub(payload.len(), Ordering::Relaxed);
                    self.sample(key, &payload, recv_ns);
                }
                Ok(Event::Alive {
                    key,
                    alive,
                    recv_ns,
                }) => self.alive(key, alive, recv_ns),
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
            if self.last_derived.is_none_or(|t| t.elapsed() >= period) {
                self.derive();
            }
        }
        // What arrived before the stop.
        while let Ok(e) = rx.try_recv() {
            match e {
                Event::Sample {
                    key,
                    payload,
                    recv_ns,
                } => self.sample(key, &payload, recv_ns),
                Event::Alive {
                    key,
                    alive,
                    recv_ns,
                } => self.alive(key, alive, recv_ns),
                Event::Stop => {}
            }
        }
        self.derive();
    }

    /// The raw channel of `key`, opened on first use (`schema` is only built
    /// then).
    fn channel(
        &mut self,
        key: String,
        encoding: &str,
        schema: impl FnOnce() -> Option<Schema>,
    ) -> Option<Arc<RawChannel>> {
        if let Some(c) = self.raw.get(&key) {
            return Some(Arc::clone(c));
        }
        let built = self
            .ctx
            .channel_builder(key.clone())
            .message_encoding(encoding)
            .schema(schema())
            .build_raw();
        match built {
            Ok(c) => {
                self.raw.insert(key, Arc::clone(&c));
                Some(c)
            }
            Err(e) => {
                tracing::warn!(key, error = %e, "observer: cannot open a channel");
                None
            }
        }
    }

    fn sample(&mut self, key: String, payload: &[u8], recv_ns: u64) {
        let Some(kind) = self.keys.message_of_key(&key) else {
            self.report.unknown_keys += 1;
            return;
        };
        self.last_ns = recv_ns;
        let schema = || {
            Some(Schema::new(
                kind.full_name(),
                PROTOBUF,
                aim_proto::FILE_DESCRIPTOR_SET,
            ))
        };
        if let Some(c) = self.channel(key, PROTOBUF, schema) {
            c.log_with_meta(
                payload,
                PartialMetadata {
                    log_time: Some(recv_ns),
                },
            );
        }
        let e = self
            .report
            .messages
            .entry(kind.full_name().to_owned())
            .or_default();
        e.0 += 1;
        e.1 += payload.len() as u64;
        match self.scene.observe(kind, payload) {
            Ok(changed) => {
                self.map_dirty |= changed.map;
                self.scene_dirty |= changed.scene || changed.map;
            }
            Err(err) => {
                self.report.rejected += 1;
                tracing::debug!(kind = kind.full_name(), error = %err, "observer: rejected");
            }
        }
        if kind == WireMessage::GoalAssignment {
            // Goals change what the scene shows at once.
            self.derive();
        }
    }

    fn alive(&mut self, key: String, alive: bool, recv_ns: u64) {
        self.report.liveliness_events += 1;
        if let Some(c) = self.channel(key, LIVELINESS_ENCODING, || None) {
            let body = serde_json::json!({ "alive": alive }).to_string();
            c.log_with_meta(
                body.as_bytes(),
                PartialMetadata {
                    log_time: Some(recv_ns),
                },
            );
        }
    }

    /// Publishes the derived channels if anything changed.
    fn derive(&mut self) {
        self.last_derived = Some(Instant::now());
        let ns = if self.last_ns == 0 {
            aim_proto::now_ns()
        } else {
            self.last_ns
        };
        let meta = PartialMetadata { log_time: Some(ns) };
        if self.map_dirty {
            self.map_dirty = false;
            self.scene.refresh_clusters();
            if let Some(grid) = self.scene.grid(ns) {
                self.map.log_with_meta(&grid, meta);
                self.report.derived_maps += 1;
            }
        }
        if self.scene_dirty {
            self.scene_dirty = false;
            self.scene_channel
                .log_with_meta(&self.scene.scene(ns), meta);
            self.report.derived_scenes += 1;
        }
    }

    fn finish(mut self) -> Result<ObserverReport, ObserveError> {
        if let Some((path, writer)) = self.mcap.take() {
            writer.close().map_err(|e| ObserveError::Recording {
                path,
                reason: e.to_string(),
            })?;
        }
        Ok(std::mem::take(&mut self.report))
    }
}
