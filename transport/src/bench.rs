//! `aim bench transport`: one-way latency (p50, p99) and throughput for a 64 B
//! pose-sized and a 230,400 B map-sized message, publisher and subscriber in two
//! processes, for each backend, against a `memcpy` of the same payload measured
//! in the same run.
//!
//! Latency is stamped (CLOCK_MONOTONIC, shared by all processes of a host) when
//! the publisher calls `put_with`, before the message is written into the
//! transport's buffer, and read when the subscriber's handler runs. So it counts
//! writing the payload once into transport memory (shared memory for the
//! zero-copy backends), the hand-over and the wake-up.
//!
//! Messages are written and read by a [`BenchCodec`]: [`RawCodec`] is the
//! transport alone (a 9-byte header and the body); the `aim` binary adds the
//! project's map path (a wire `MapUpdate` built from a map patch, encoded into
//! the loaned buffer, decoded and validated into cells by the receiver). Each
//! 230 KB row is set against its floor measured in the same run: for
//! iceoryx2 the same raw messages through iceoryx2's own API alone
//! ([`iceoryx2_floor`]), for Zenoh (TCP or SHM) Zenoh's 64 B latency.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::{Publisher, TransportConfig, TransportError, TransportKind};

#[cfg(feature = "iceoryx2")]
mod iceoryx2_floor;

/// How the benchmark's messages are written and read back.
pub trait BenchCodec: Send + Sync {
    /// Publishes one message of the case's size, carrying `phase` and
    /// `stamp_ns`.
    fn put(
        &self,
        publisher: &dyn Publisher,
        phase: u8,
        stamp_ns: u64,
    ) -> Result<(), TransportError>;
    /// `(phase, stamp_ns, bytes)` of a received message, after the receiver
    /// has done what it would do with it (decoding, validating).
    fn read(&self, payload: &[u8]) -> Option<(u8, u64, usize)>;
    /// Pause between latency messages: longer than writing and reading one
    /// takes, so the latency phase never queues.
    fn latency_gap(&self) -> Duration {
        Duration::from_micros(300)
    }
}

/// The transport alone: a 9-byte header (phase, stamp) and a body copied in.
pub struct RawCodec {
    body: Vec<u8>,
    len: usize,
}

impl RawCodec {
    pub fn new(payload: usize) -> Self {
        Self {
            // The message body comes from elsewhere in a real system: copy it from here.
            body: (0..payload.saturating_sub(HEADER))
                .map(|i| (i * 7) as u8)
                .collect(),
            len: payload.max(HEADER),
        }
    }
}

impl BenchCodec for RawCodec {
    fn put(
        &self,
        publisher: &dyn Publisher,
        phase: u8,
        stamp_ns: u64,
    ) -> Result<(), TransportError> {
        publisher.put_with(self.len, &mut |buf| {
            buf.write(&[phase]);
            buf.write(&stamp_ns.to_le_bytes());
            buf.write(&self.body);
        })
    }

    fn read(&self, payload: &[u8]) -> Option<(u8, u64, usize)> {
        if payload.len() < HEADER {
            return None;
        }
        let mut stamp = [0u8; 8];
        stamp.copy_from_slice(&payload[1..9]);
        Some((payload[0], u64::from_le_bytes(stamp), payload.len()))
    }
}

/// Makes the codec named `name` for `payload` bytes (`raw` or what the
/// caller knows); both processes of a case call it.
pub type CodecFactory<'a> = &'a dyn Fn(&str, usize) -> Result<Box<dyn BenchCodec>, TransportError>;

/// The codecs this crate knows: `raw`.
pub fn raw_codec(name: &str, payload: usize) -> Result<Box<dyn BenchCodec>, TransportError> {
    match name {
        "raw" => Ok(Box::new(RawCodec::new(payload))),
        other => Err(TransportError::Config(format!(
            "unknown bench codec {other:?}"
        ))),
    }
}

/// Monotonic nanoseconds, comparable across processes on one host.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid pointer.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// What the subscriber process reports.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PeerReport {
    pub received: u64,
    pub latency_p50_ns: u64,
    pub latency_p99_ns: u64,
    pub throughput_bytes_per_sec: f64,
    pub throughput_msgs_per_sec: f64,
}

/// One row of the result table.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub transport: String,
    /// `raw` (the transport alone) or the codec the caller added.
    pub codec: String,
    pub payload_bytes: usize,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub throughput_gb_per_sec: f64,
    pub throughput_msgs_per_sec: f64,
    pub memcpy_us: f64,
    pub p50_over_memcpy: f64,
    pub lost: u64,
    /// p50 of this row's floor in the same run (230 KB rows), µs.
    pub floor_p50_us: Option<f64>,
}

/// Options of the benchmark.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub kinds: Vec<TransportKind>,
    pub payloads: Vec<usize>,
    pub latency_samples: u64,
    pub throughput_secs: f64,
    /// Codecs besides `raw`, measured at the largest payload.
    pub codecs: Vec<String>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            kinds: vec![
                TransportKind::Zenoh,
                TransportKind::ZenohShm,
                TransportKind::Iceoryx2,
            ],
            payloads: vec![64, 230_400],
            latency_samples: 2000,
            throughput_secs: 2.0,
            codecs: Vec::new(),
        }
    }
}

const PHASE_LATENCY: u8 = 1;
const PHASE_THROUGHPUT: u8 = 2;
const PHASE_END: u8 = 3;
const HEADER: usize = 9; // phase (1) + stamp (8)

fn config_for(kind: TransportKind, port: u16, prefix: &str, listen: bool) -> TransportConfig {
    let (listening, connecting) = TransportConfig::loopback_pair(kind, port, prefix);
    let mut cfg = if listen { listening } else { connecting };
    cfg.zenoh.shm_pool_bytes = 256 * 1024 * 1024;
    cfg.iceoryx2.max_payload_bytes = 1024 * 1024;
    cfg
}

/// Median time of one `memcpy` of `len` bytes between two warm buffers, µs.
pub fn memcpy_us(len: usize) -> f64 {
    let src: Vec<u8> = (0..len).map(|i| i as u8).collect();
    let mut dst = vec![0u8; len];
    let mut times: Vec<f64> = (0..2001)
        .map(|_| {
            let t = Instant::now();
            dst.copy_from_slice(std::hint::black_box(&src));
            std::hint::black_box(&mut dst);
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    times.sort_by(f64::total_cmp);
    aim_stats::percentile_of_sorted(&times, 0.5).unwrap_or(0.0)
}

/// Runs the whole benchmark; `exe` is a binary whose `bench transport-peer`
/// subcommand calls [`run_peer`] (or [`run_floor_peer`]) with the same codec
/// factory.
pub fn run(
    exe: &Path,
    options: &BenchOptions,
    codecs: CodecFactory<'_>,
) -> Result<Vec<BenchRow>, TransportError> {
    let largest = options.payloads.iter().copied().max().unwrap_or(0);
    let mut rows = Vec::new();
    for &kind in &options.kinds {
        let mut cases: Vec<(&str, usize)> = options.payloads.iter().map(|&p| ("raw", p)).collect();
        cases.extend(options.codecs.iter().map(|c| (c.as_str(), largest)));
        for (codec, payload) in cases {
            rows.push(run_case(exe, options, codecs, kind, codec, payload, false)?);
        }
        #[cfg(feature = "iceoryx2")]
        if kind == TransportKind::Iceoryx2 {
            for &payload in &options.payloads {
                rows.push(run_case(exe, options, codecs, kind, "raw", payload, true)?);
            }
        }
    }
    // Floors: iceoryx2's API alone at the same payload; Zenoh's 64 B latency.
    let p50 = |transport: &str, codec: &str, payload: usize| {
        rows.iter()
            .find(|r| r.transport == transport && r.codec == codec && r.payload_bytes == payload)
            .map(|r| r.latency_p50_us)
    };
    let floors: Vec<Option<f64>> = rows
        .iter()
        .map(|r| match r.transport.as_str() {
            _ if r.payload_bytes < 1024 => None,
            "iceoryx2" => p50(FLOOR_NAME, "raw", r.payload_bytes),
            "zenoh" | "zenoh-shm" => options
                .payloads
                .iter()
                .copied()
                .min()
                .and_then(|small| p50("zenoh", "raw", small)),
            _ => None,
        })
        .collect();
    for (r, f) in rows.iter_mut().zip(floors) {
        r.floor_p50_us = f;
    }
    Ok(rows)
}

/// The transport name of the iceoryx2 API-floor rows.
const FLOOR_NAME: &str = "iceoryx2 API alone";

#[allow(clippy::too_many_arguments)]
fn run_case(
    exe: &Path,
    options: &BenchOptions,
    codecs: CodecFactory<'_>,
    kind: TransportKind,
    codec: &str,
    payload: usize,
    floor: bool,
) -> Result<BenchRow, TransportError> {
    let memcpy = memcpy_us(payload);
    let port = TransportConfig::free_loopback_port()
        .map_err(|e| TransportError::Config(format!("no free port: {e}")))?;
    let prefix = format!("aimbench{}_{port}_", std::process::id());
    let key = format!("bench/{port}/data");
    let peer_cfg = config_for(kind, port, &prefix, true);
    let cfg_path = std::env::temp_dir().join(format!("aim-bench-{port}.toml"));
    let toml_text =
        toml::to_string(&peer_cfg).map_err(|e| TransportError::Config(e.to_string()))?;
    std::fs::write(&cfg_path, toml_text).map_err(|e| TransportError::Config(e.to_string()))?;
    let mut cmd = Command::new(exe);
    cmd.args(["bench", "transport-peer", "--config"])
        .arg(&cfg_path)
        .args(["--key", &key, "--codec", codec, "--payload"])
        .arg(payload.to_string());
    if floor {
        cmd.arg("--iceoryx2-floor");
    }
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| TransportError::Config(format!("cannot start bench peer: {e}")))?;
    let stdout = child.stdout.take().ok_or(TransportError::Closed)?;
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(stdout));
    let ready = lines.next().and_then(Result::ok).unwrap_or_default();
    if ready != "READY" {
        let _ = child.kill();
        return Err(TransportError::Config(format!(
            "bench peer did not start: {ready:?}"
        )));
    }
    let sent = if floor {
        publish_floor(&prefix, &key, payload, options)?
    } else {
        let codec = codecs(codec, payload)?;
        publish_side(
            &config_for(kind, port, &prefix, false),
            &key,
            codec.as_ref(),
            options,
        )?
    };
    let report_line = lines.next().and_then(Result::ok).unwrap_or_default();
    let _ = child.wait();
    let _ = std::fs::remove_file(&cfg_path);
    let report: PeerReport = serde_json::from_str(&report_line)
        .map_err(|e| TransportError::Config(format!("bad peer report {report_line:?}: {e}")))?;
    let p50_us = report.latency_p50_ns as f64 / 1e3;
    Ok(BenchRow {
        transport: if floor {
            FLOOR_NAME.to_owned()
        } else {
            kind.name().to_owned()
        },
        codec: codec.to_owned(),
        payload_bytes: payload,
        latency_p50_us: p50_us,
        latency_p99_us: report.latency_p99_ns as f64 / 1e3,
        throughput_gb_per_sec: report.throughput_bytes_per_sec / 1e9,
        throughput_msgs_per_sec: report.throughput_msgs_per_sec,
        memcpy_us: memcpy,
        p50_over_memcpy: p50_us / memcpy.max(1e-3),
        lost: sent.saturating_sub(report.received),
        floor_p50_us: None,
    })
}

/// An iceoryx2 service name for the floor rows (no Zenoh-style key rules).
#[cfg(feature = "iceoryx2")]
fn floor_service(key: &str) -> String {
    format!("aim-floor/{key}")
}

#[cfg(feature = "iceoryx2")]
fn publish_floor(
    prefix: &str,
    key: &str,
    payload: usize,
    options: &BenchOptions,
) -> Result<u64, TransportError> {
    iceoryx2_floor::publish(prefix, &floor_service(key), payload, options)
}

#[cfg(not(feature = "iceoryx2"))]
fn publish_floor(_: &str, _: &str, _: usize, _: &BenchOptions) -> Result<u64, TransportError> {
    Err(TransportError::NotBuilt {
        kind: "iceoryx2",
        feature: "iceoryx2",
    })
}

/// The subscriber process of a floor row: prints `READY`, then one JSON
/// [`PeerReport`] line. `cfg` gives the iceoryx2 prefix.
pub fn run_floor_peer(cfg: &TransportConfig, key: &str) -> Result<(), TransportError> {
    #[cfg(feature = "iceoryx2")]
    {
        let report = iceoryx2_floor::peer(&cfg.iceoryx2.prefix, &floor_service(key))?;
        println!(
            "{}",
            serde_json::to_string(&report).map_err(|e| TransportError::Config(e.to_string()))?
        );
        Ok(())
    }
    #[cfg(not(feature = "iceoryx2"))]
    {
        let _ = (cfg, key);
        Err(TransportError::NotBuilt {
            kind: "iceoryx2",
            feature: "iceoryx2",
        })
    }
}

fn publish_side(
    cfg: &TransportConfig,
    key: &str,
    codec: &dyn BenchCodec,
    options: &BenchOptions,
) -> Result<u64, TransportError> {
    let transport = crate::open(cfg)?;
    let publisher = transport.publisher(key)?;
    let deadline = Instant::now() + Duration::from_secs(20);
    while !publisher.has_subscribers() {
        if Instant::now() > deadline {
            return Err(TransportError::Config("bench peer never matched".into()));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    send_phases(options, codec.latency_gap(), &mut |phase| {
        codec.put(publisher.as_ref(), phase, monotonic_ns())
    })
}

/// The publisher's side of every case: 50 warm-up and the paced latency
/// messages (`gap` apart, so nothing queues), a back-to-back burst, the end
/// marker. Returns the messages sent.
fn send_phases(
    options: &BenchOptions,
    gap: Duration,
    send: &mut dyn FnMut(u8) -> Result<(), TransportError>,
) -> Result<u64, TransportError> {
    let mut sent = 0u64;
    for _ in 0..50 + options.latency_samples {
        send(PHASE_LATENCY)?;
        sent += 1;
        spin_for(gap);
    }
    let burst_end = Instant::now() + Duration::from_secs_f64(options.throughput_secs);
    while Instant::now() < burst_end {
        send(PHASE_THROUGHPUT)?;
        sent += 1;
    }
    std::thread::sleep(Duration::from_millis(200));
    send(PHASE_END)?;
    sent += 1;
    std::thread::sleep(Duration::from_millis(300));
    Ok(sent)
}

/// Paces the latency phase without sleeping, so both processes stay on the warm
/// path (as ping-pong benchmarks do); idle wake-up cost is not measured here.
fn spin_for(d: Duration) {
    let end = Instant::now() + d;
    while Instant::now() < end {
        std::hint::spin_loop();
    }
}

/// Collects what a subscriber saw: latencies of the latency phase (after 50
/// warm-up messages), bytes and messages of the burst.
#[derive(Default)]
struct LatencyRecorder {
    latencies: Vec<u64>,
    received: u64,
    tp_bytes: u64,
    tp_msgs: u64,
    tp_first: Option<u64>,
    tp_last: u64,
    skipped_warmup: u32,
}

impl LatencyRecorder {
    /// Records one message; false once the end marker arrived.
    fn record(&mut self, phase: u8, stamp: u64, now: u64, len: usize) -> bool {
        self.received += 1;
        match phase {
            PHASE_LATENCY => {
                if self.skipped_warmup < 50 {
                    self.skipped_warmup += 1;
                } else {
                    self.latencies.push(now.saturating_sub(stamp));
                }
                true
            }
            PHASE_THROUGHPUT => {
                self.tp_first.get_or_insert(stamp);
                self.tp_last = now;
                self.tp_bytes += len as u64;
                self.tp_msgs += 1;
                true
            }
            _ => false,
        }
    }

    fn report(mut self) -> PeerReport {
        self.latencies.sort_unstable();
        let pct = |p: f64| aim_stats::percentile_of_sorted(&self.latencies, p).unwrap_or(0);
        let secs = self
            .tp_first
            .map_or(0.0, |f| self.tp_last.saturating_sub(f) as f64 / 1e9);
        let rate = |n: u64| if secs > 0.0 { n as f64 / secs } else { 0.0 };
        PeerReport {
            received: self.received,
            latency_p50_ns: pct(0.5),
            latency_p99_ns: pct(0.99),
            throughput_bytes_per_sec: rate(self.tp_bytes),
            throughput_msgs_per_sec: rate(self.tp_msgs),
        }
    }
}

/// The subscriber process: prints `READY`, then one JSON [`PeerReport`] line.
pub fn run_peer(
    cfg: &TransportConfig,
    key: &str,
    codec: Box<dyn BenchCodec>,
) -> Result<(), TransportError> {
    use std::sync::mpsc;
    let transport = crate::open(cfg)?;
    let (tx, rx) = mpsc::sync_channel::<(u8, u64, u64, usize)>(1 << 16);
    let _sub = transport.subscribe(
        key,
        Box::new(move |s| {
            if let Some((phase, stamp, len)) = codec.read(s.payload) {
                let now = monotonic_ns();
                let _ = tx.send((phase, stamp, now, len));
            }
        }),
    )?;
    println!("READY");
    let mut rec = LatencyRecorder::default();
    while let Ok((phase, stamp, now, len)) = rx.recv_timeout(Duration::from_secs(30)) {
        if !rec.record(phase, stamp, now, len) {
            break;
        }
    }
    println!(
        "{}",
        serde_json::to_string(&rec.report()).map_err(|e| TransportError::Config(e.to_string()))?
    );
    Ok(())
}

/// The table printed by `aim bench transport` and kept in BENCHMARKS.md.
pub fn markdown_table(rows: &[BenchRow]) -> String {
    let mut out = String::from(
        "| transport | codec | payload B | p50 µs | p99 µs | throughput GB/s | msgs/s | memcpy µs | p50 / memcpy | floor p50 µs | p50 / floor | lost |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let (floor, ratio) = r.floor_p50_us.map_or(("".to_owned(), "".to_owned()), |f| {
            (
                format!("{f:.1}"),
                format!("{:.2}", r.latency_p50_us / f.max(1e-3)),
            )
        });
        out.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.3} | {:.0} | {:.2} | {:.1} | {floor} | {ratio} | {} |\n",
            r.transport,
            r.codec,
            r.payload_bytes,
            r.latency_p50_us,
            r.latency_p99_us,
            r.throughput_gb_per_sec,
            r.throughput_msgs_per_sec,
            r.memcpy_us,
            r.p50_over_memcpy,
            r.lost
        ));
    }
    out
}
