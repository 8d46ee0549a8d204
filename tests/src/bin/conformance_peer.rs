//! A process for the transport conformance suite: publisher, subscriber,
//! liveliness token or liveliness watcher over the configured backend.
//!
//! Payload layout: publisher id (u32 LE), sequence (u64 LE), then filler bytes
//! derived from both, so a receiver can check every byte.

use std::time::{Duration, Instant};

use anyhow::Context;
use clap::{Parser, Subcommand};

#[derive(Parser)]
struct Args {
    /// `[transport]` TOML file.
    #[arg(long)]
    config: std::path::PathBuf,
    #[command(subcommand)]
    role: Role,
}

#[derive(Subcommand)]
enum Role {
    /// Publish `count` messages of `size` bytes on `key`, then exit cleanly
    /// once stdin closes (or never, with `--stay`).
    Pub {
        #[arg(long)]
        key: String,
        #[arg(long)]
        id: u32,
        #[arg(long)]
        count: u64,
        #[arg(long)]
        size: usize,
        /// Also hold a liveliness token with this key while running.
        #[arg(long)]
        token: Option<String>,
        /// Keep running after publishing (until killed).
        #[arg(long)]
        stay: bool,
        /// Publish at once, without waiting for a subscriber.
        #[arg(long)]
        no_wait: bool,
        /// Wait for a line on stdin before publishing: the test starts the
        /// subscriber after this publisher exists, then says go.
        #[arg(long)]
        start_on_stdin: bool,
    },
    /// Receive on `pattern` until `expect` messages arrived; print one line each.
    Sub {
        #[arg(long)]
        pattern: String,
        #[arg(long)]
        expect: u64,
        #[arg(long, default_value_t = 60)]
        timeout_secs: u64,
        /// Also watch liveliness on this pattern (printed as UP/DOWN lines).
        #[arg(long)]
        watch: Option<String>,
        /// More subscriptions in this process (each `--extra` one more);
        /// their lines are prefixed `X<k> ` (k from 1).
        #[arg(long)]
        extra: Vec<String>,
        /// Drop the extra subscriptions once the first has received this
        /// many messages (they then need not reach `expect`).
        #[arg(long)]
        drop_extras_at: Option<u64>,
    },
    /// Declare a liveliness token and wait to be killed.
    Token {
        #[arg(long)]
        key: String,
    },
    /// Print liveliness changes on `pattern`.
    Watch {
        #[arg(long)]
        pattern: String,
    },
}

fn filler(id: u32, seq: u64, i: usize) -> u8 {
    (i as u64)
        .wrapping_mul(31)
        .wrapping_add(seq)
        .wrapping_add(id as u64 * 7) as u8
}

fn check(payload: &[u8]) -> Option<(u32, u64, bool)> {
    let id = u32::from_le_bytes(payload.get(0..4)?.try_into().ok()?);
    let seq = u64::from_le_bytes(payload.get(4..12)?.try_into().ok()?);
    let ok = payload[12..]
        .iter()
        .enumerate()
        .all(|(i, &b)| b == filler(id, seq, i));
    Some((id, seq, ok))
}

fn main() -> anyhow::Result<()> {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::new("warn"))
        .with_writer(std::io::stderr)
        .try_init();
    let args = Args::parse();
    let text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("reading {}", args.config.display()))?;
    let config = aim_transport::TransportConfig::from_toml(&text)?;
    let transport = aim_transport::open(&config)?;
    match args.role {
        Role::Pub {
            key,
            id,
            count,
            size,
            token,
            stay,
            no_wait,
            start_on_stdin,
        } => {
            let _token = token.map(|t| transport.declare_token(&t)).transpose()?;
            let publisher = transport.publisher(&key)?;
            let mut stdin = std::io::stdin().lock();
            if start_on_stdin {
                println!("CREATED");
                let mut go = String::new();
                std::io::BufRead::read_line(&mut stdin, &mut go).context("waiting for go")?;
            }
            let deadline = Instant::now() + Duration::from_secs(20);
            while !no_wait && !publisher.has_subscribers() {
                anyhow::ensure!(Instant::now() < deadline, "no subscriber matched {key}");
                std::thread::sleep(Duration::from_millis(5));
            }
            println!("READY");
            let size = size.max(12);
            for seq in 0..count {
                publisher.put_with(size, &mut |buf| {
                    buf.write(&id.to_le_bytes());
                    buf.write(&seq.to_le_bytes());
                    let fill: Vec<u8> = (0..size - 12).map(|i| filler(id, seq, i)).collect();
                    buf.write(&fill);
                })?;
            }
            println!("SENT {count}");
            if stay {
                loop {
                    std::thread::sleep(Duration::from_secs(1));
                }
            }
            // A sample lives in its publisher's memory: iceoryx2 discards what
            // a departed publisher's subscribers have not mapped yet. So the
            // test, which knows when the subscriber has everything, lets the
            // publisher go by closing its stdin; no sleep guesses that moment.
            let mut sink = Vec::new();
            std::io::Read::read_to_end(&mut stdin, &mut sink)
                .context("waiting for stdin to close")?;
        }
        Role::Sub {
            pattern,
            expect,
            timeout_secs,
            watch,
            extra,
            drop_extras_at,
        } => {
            let _watch = watch
                .map(|w| {
                    transport.watch_liveliness(
                        &w,
                        Box::new(|e| println!("{} {}", if e.alive { "UP" } else { "DOWN" }, e.key)),
                    )
                })
                .transpose()?;
            // (subscription index, line)
            let (tx, rx) = std::sync::mpsc::sync_channel::<(usize, String)>(4096);
            let subscribe = |k: usize, pattern: &str| {
                let tx = tx.clone();
                transport.subscribe(
                    pattern,
                    Box::new(move |s| {
                        let shm = if s.shared_memory { "shm" } else { "copy" };
                        let (key, len) = (s.key, s.payload.len());
                        let line = match check(s.payload) {
                            Some((id, seq, ok)) => format!("RX {key} {id} {seq} {len} {ok} {shm}"),
                            None => format!("RX {key} ? ? {len} false {shm}"),
                        };
                        let _ = tx.send((k, line));
                    }),
                )
            };
            let _sub = subscribe(0, &pattern)?;
            let mut extras = extra
                .iter()
                .enumerate()
                .map(|(i, p)| subscribe(i + 1, p))
                .collect::<Result<Vec<_>, _>>()?;
            println!("READY");
            let deadline = Instant::now() + Duration::from_secs(timeout_secs);
            let mut got = vec![0u64; 1 + extra.len()];
            let mut dropped = false;
            while got[0] < expect || (!dropped && got[1..].iter().any(|&n| n < expect)) {
                let left = deadline.saturating_duration_since(Instant::now());
                match rx.recv_timeout(left) {
                    Ok((k, line)) => {
                        if k == 0 {
                            println!("{line}");
                        } else if !dropped {
                            println!("X{k} {line}");
                        }
                        got[k] += 1;
                        if k == 0 && drop_extras_at == Some(got[0]) {
                            extras.clear();
                            dropped = true;
                            println!("DROPPED");
                        }
                    }
                    Err(_) => {
                        println!("TIMEOUT {got:?}");
                        std::process::exit(1);
                    }
                }
            }
            println!("DONE {}", got[0]);
        }
        Role::Token { key } => {
            let _token = transport.declare_token(&key)?;
            println!("READY");
            loop {
                std::thread::sleep(Duration::from_secs(1));
            }
        }
        Role::Watch { pattern } => {
            let start = Instant::now();
            let _w = transport.watch_liveliness(
                &pattern,
                Box::new(move |e| {
                    let word = if e.alive { "UP" } else { "DOWN" };
                    println!("{word} {} {}", e.key, start.elapsed().as_millis());
                }),
            )?;
            println!("READY");
            loop {
                std::thread::sleep(Duration::from_secs(1));
            }
        }
    }
    Ok(())
}
