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

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::{TransportConfig, TransportError, TransportKind};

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
    pub transport: &'static str,
    pub payload_bytes: usize,
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub throughput_gb_per_sec: f64,
    pub throughput_msgs_per_sec: f64,
    pub memcpy_us: f64,
    pub p50_over_memcpy: f64,
    pub lost: u64,
}

/// Options of the benchmark.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub kinds: Vec<TransportKind>,
    pub payloads: Vec<usize>,
    pub latency_samples: u64,
    pub throughput_secs: f64,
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
/// subcommand calls [`run_peer`].
pub fn run(exe: &Path, options: &BenchOptions) -> Result<Vec<BenchRow>, TransportError> {
    let mut rows = Vec::new();
    for &kind in &options.kinds {
        for &payload in &options.payloads {
            let memcpy = memcpy_us(payload);
            let port = TransportConfig::free_loopback_port()
                .map_err(|e| TransportError::Config(format!("no free port: {e}")))?;
            let prefix = format!("aimbench{}_{port}_", std::process::id());
            let key = format!("bench/{port}/data");
            let peer_cfg = config_for(kind, port, &prefix, true);
            let cfg_path = std::env::temp_dir().join(format!("aim-bench-{port}.toml"));
            let toml_text =
                toml::to_string(&peer_cfg).map_err(|e| TransportError::Config(e.to_string()))?;
            std::fs::write(&cfg_path, toml_text)
                .map_err(|e| TransportError::Config(e.to_string()))?;
            let mut child = Command::new(exe)
                .args(["bench", "transport-peer", "--config"])
                .arg(&cfg_path)
                .args(["--key", &key])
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
            let sent = publish_side(
                &config_for(kind, port, &prefix, false),
                &key,
                payload,
                options,
            )?;
            let report_line = lines.next().and_then(Result::ok).unwrap_or_default();
            let _ = child.wait();
            let _ = std::fs::remove_file(&cfg_path);
            let report: PeerReport = serde_json::from_str(&report_line).map_err(|e| {
                TransportError::Config(format!("bad peer report {report_line:?}: {e}"))
            })?;
            let p50_us = report.latency_p50_ns as f64 / 1e3;
            rows.push(BenchRow {
                transport: kind.name(),
                payload_bytes: payload,
                latency_p50_us: p50_us,
                latency_p99_us: report.latency_p99_ns as f64 / 1e3,
                throughput_gb_per_sec: report.throughput_bytes_per_sec / 1e9,
                throughput_msgs_per_sec: report.throughput_msgs_per_sec,
                memcpy_us: memcpy,
                p50_over_memcpy: p50_us / memcpy.max(1e-3),
                lost: sent.saturating_sub(report.received),
            });
        }
    }
    Ok(rows)
}

fn publish_side(
    cfg: &TransportConfig,
    key: &str,
    payload: usize,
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
    // The message body comes from elsewhere in a real system: copy it from here.
    let body: Vec<u8> = (0..payload.saturating_sub(HEADER))
        .map(|i| (i * 7) as u8)
        .collect();
    let payload = payload.max(HEADER);
    let mut sent = 0u64;
    let mut send = |phase: u8| -> Result<(), TransportError> {
        let stamp = monotonic_ns();
        publisher.put_with(payload, &mut |buf| {
            buf.write(&[phase]);
            buf.write(&stamp.to_le_bytes());
            buf.write(&body);
        })?;
        sent += 1;
        Ok(())
    };
    // Warm-up, then paced messages for latency (no queueing), then a burst.
    for _ in 0..50 {
        send(PHASE_LATENCY)?;
        spin_for(Duration::from_micros(300));
    }
    for _ in 0..options.latency_samples {
        send(PHASE_LATENCY)?;
        spin_for(Duration::from_micros(300));
    }
    let burst_end = Instant::now() + Duration::from_secs_f64(options.throughput_secs);
    while Instant::now() < burst_end {
        send(PHASE_THROUGHPUT)?;
    }
    std::thread::sleep(Duration::from_millis(200));
    send(PHASE_END)?;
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

/// The subscriber process: prints `READY`, then one JSON [`PeerReport`] line.
pub fn run_peer(cfg: &TransportConfig, key: &str) -> Result<(), TransportError> {
    use std::sync::mpsc;
    let transport = crate::open(cfg)?;
    let (tx, rx) = mpsc::sync_channel::<(u8, u64, u64, usize)>(1 << 16);
    let _sub = transport.subscribe(
        key,
        Box::new(move |s| {
            let now = monotonic_ns();
            if s.payload.len() < HEADER {
                return;
            }
            let phase = s.payload[0];
            let mut stamp = [0u8; 8];
            stamp.copy_from_slice(&s.payload[1..9]);
            let _ = tx.send((phase, u64::from_le_bytes(stamp), now, s.payload.len()));
        }),
    )?;
    println!("READY");
    let mut latencies = Vec::new();
    let (mut received, mut tp_bytes, mut tp_msgs) = (0u64, 0u64, 0u64);
    let (mut tp_first, mut tp_last) = (None::<u64>, 0u64);
    let mut skipped_warmup = 0;
    while let Ok((phase, stamp, now, len)) = rx.recv_timeout(Duration::from_secs(30)) {
        received += 1;
        match phase {
            PHASE_LATENCY => {
                if skipped_warmup < 50 {
                    skipped_warmup += 1;
                } else {
                    latencies.push(now.saturating_sub(stamp));
                }
            }
            PHASE_THROUGHPUT => {
                tp_first.get_or_insert(stamp);
                tp_last = now;
                tp_bytes += len as u64;
                tp_msgs += 1;
            }
            _ => break,
        }
    }
    latencies.sort_unstable();
    let pct = |p: f64| aim_stats::percentile_of_sorted(&latencies, p).unwrap_or(0);
    let secs = tp_first.map_or(0.0, |f| tp_last.saturating_sub(f) as f64 / 1e9);
    let report = PeerReport {
        received,
        latency_p50_ns: pct(0.5),
        latency_p99_ns: pct(0.99),
        throughput_bytes_per_sec: if secs > 0.0 {
            tp_bytes as f64 / secs
        } else {
            0.0
        },
        throughput_msgs_per_sec: if secs > 0.0 {
            tp_msgs as f64 / secs
        } else {
            0.0
        },
    };
    println!(
        "{}",
        serde_json::to_string(&report).map_err(|e| TransportError::Config(e.to_string()))?
    );
    Ok(())
}

/// The table printed by `aim bench transport` and kept in BENCHMARKS.md.
pub fn markdown_table(rows: &[BenchRow]) -> String {
    let mut out = String::from(
        "| transport | payload B | p50 µs | p99 µs | throughput GB/s | msgs/s | memcpy µs | p50 / memcpy | lost |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {:.1} | {:.1} | {:.3} | {:.0} | {:.2} | {:.1} | {} |\n",
            r.transport,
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
