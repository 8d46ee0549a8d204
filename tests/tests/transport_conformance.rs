//! The conformance suite every transport backend must pass. Publishers and
//! subscribers are separate OS processes (`conformance-peer`), talking over real
//! Zenoh sessions on loopback or real iceoryx2 services, except in
//! [`one_process`], where one transport hears its own publisher.

use std::collections::BTreeMap;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aim_tests::{Proc, TestNet};
use aim_transport::TransportKind;

const WAIT: Duration = Duration::from_secs(60);

fn peer(config: &std::path::Path) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_conformance-peer"));
    cmd.arg("--config").arg(config);
    cmd
}

struct Rx {
    key: String,
    id: u32,
    seq: u64,
    len: usize,
    ok: bool,
    shared_memory: bool,
}

fn parse_rx(line: &str) -> Option<Rx> {
    let mut it = line.split_whitespace();
    (it.next()? == "RX").then_some(())?;
    Some(Rx {
        key: it.next()?.to_owned(),
        id: it.next()?.parse().ok()?,
        seq: it.next()?.parse().ok()?,
        len: it.next()?.parse().ok()?,
        ok: it.next()? == "true",
        shared_memory: it.next()? == "shm",
    })
}

fn start_sub(net: &TestNet, pattern: &str, expect: u64) -> Proc {
    let cfg = net.write_config("sub", &net.listener_toml());
    let sub = Proc::spawn(
        "sub",
        peer(&cfg).args(["sub", "--pattern", pattern, "--expect", &expect.to_string()]),
    )
    .expect("spawn subscriber");
    sub.wait_line(WAIT, |l| l == "READY")
        .expect("subscriber ready");
    sub
}

fn start_pub(
    net: &TestNet,
    name: &str,
    key: &str,
    id: u32,
    count: u64,
    size: usize,
    extra: &[&str],
) -> Proc {
    let cfg = net.write_config(name, &net.connector_toml());
    let mut cmd = peer(&cfg);
    cmd.args([
        "pub",
        "--key",
        key,
        "--id",
        &id.to_string(),
        "--count",
        &count.to_string(),
    ]);
    cmd.args(["--size", &size.to_string()]);
    cmd.args(extra);
    Proc::spawn(name, &mut cmd).expect("spawn publisher")
}

/// A publisher that exists before its subscriber and publishes once told to
/// ([`go`]). Bursts longer than a subscriber's buffer are sent this way: an
/// iceoryx2 subscriber attaches to the publishers that exist as it is
/// created, but to a later publisher only on its worker's next poll, and
/// iceoryx2 drops what overflows a queue nobody has attached to yet rather
/// than block on it. (Subscriber-first with bursts within the buffer is
/// `fan_in`.)
fn start_pub_first(net: &TestNet, key: &str, id: u32, count: u64, size: usize) -> Proc {
    let publisher = start_pub(net, "pub", key, id, count, size, &["--start-on-stdin"]);
    publisher
        .wait_line(WAIT, |l| l == "CREATED")
        .expect("publisher created");
    publisher
}

/// Tells a [`start_pub_first`] publisher to publish.
fn go(publisher: &mut Proc) {
    publisher.send_line("go").expect("publisher told to go");
}

/// Lets a publisher that has sent everything go (it exits once its stdin
/// closes) and returns how it exited. Tests call it only after the subscriber
/// has read everything: a sample lives in its publisher's memory, and
/// iceoryx2 discards what a departed publisher's subscribers have not mapped.
fn release(publisher: &mut Proc) -> std::process::ExitStatus {
    publisher.close_stdin();
    publisher.wait_exit(WAIT).expect("publisher exits")
}

/// Checks that every line is intact, that each publisher's messages arrived in
/// order with nothing missing, and returns the count per publisher.
fn check_stream(lines: &[String], size: usize) -> BTreeMap<u32, u64> {
    let mut next: BTreeMap<u32, u64> = BTreeMap::new();
    for line in lines.iter().filter(|l| l.starts_with("RX ")) {
        let rx = parse_rx(line).unwrap_or_else(|| panic!("bad line {line}"));
        assert!(rx.ok, "payload corrupted: {line}");
        assert_eq!(rx.len, size, "{line}");
        assert!(rx.key.starts_with("conf/"), "{line}");
        let expected = next.entry(rx.id).or_insert(0);
        assert_eq!(
            rx.seq, *expected,
            "publisher {} out of order or lost",
            rx.id
        );
        *expected += 1;
    }
    next
}

fn delivery(kind: TransportKind, size: usize, count: u64) {
    let net = TestNet::new(kind);
    let key = format!("conf/{}/one", net.iox_prefix);
    let mut publisher = start_pub_first(&net, &key, 1, count, size);
    let sub = start_sub(&net, &key, count);
    go(&mut publisher);
    let lines = sub.collect_until_exit(WAIT).expect("subscriber finishes");
    assert!(
        lines.iter().any(|l| l == &format!("DONE {count}")),
        "{:?}",
        lines.last()
    );
    let per_pub = check_stream(&lines, size);
    assert_eq!(per_pub.get(&1), Some(&count));
    let zero_copy = lines
        .iter()
        .filter_map(|l| parse_rx(l))
        .all(|rx| rx.shared_memory);
    let expect_zero_copy = match kind {
        TransportKind::Iceoryx2 => true,
        TransportKind::ZenohShm => size >= 1024,
        TransportKind::Zenoh => false,
    };
    assert_eq!(
        zero_copy, expect_zero_copy,
        "payloads read from shared memory"
    );
    assert!(release(&mut publisher).success());
}

fn fan_in(kind: TransportKind, publishers: u32, count: u64) {
    let net = TestNet::new(kind);
    let pattern = format!("conf/{}/fan/*", net.iox_prefix);
    let sub = start_sub(&net, &pattern, publishers as u64 * count);
    let mut pubs: Vec<Proc> = (0..publishers)
        .map(|i| {
            let key = format!("conf/{}/fan/p{i}", net.iox_prefix);
            start_pub(&net, &format!("pub{i}"), &key, i, count, 64, &[])
        })
        .collect();
    let lines = sub.collect_until_exit(WAIT).expect("subscriber finishes");
    let per_pub = check_stream(&lines, 64);
    assert_eq!(
        per_pub.len(),
        publishers as usize,
        "every publisher was heard"
    );
    assert!(per_pub.values().all(|&n| n == count), "{per_pub:?}");
    for p in &mut pubs {
        assert!(release(p).success());
    }
}

/// Several subscriptions in one process: to the same concrete key twice and
/// to a wildcard over it. Each gets every message in order; dropping some
/// leaves the rest receiving.
fn shared_key(kind: TransportKind, drop_extras_at: Option<u64>) {
    let net = TestNet::new(kind);
    let key = format!("conf/{}/shared/k", net.iox_prefix);
    let wildcard = format!("conf/{}/shared/*", net.iox_prefix);
    let count = 200u64;
    let cfg = net.write_config("sub", &net.listener_toml());
    let mut cmd = peer(&cfg);
    cmd.args(["sub", "--pattern", &key, "--expect", &count.to_string()]);
    cmd.args(["--extra", &key, "--extra", &wildcard]);
    if let Some(at) = drop_extras_at {
        cmd.args(["--drop-extras-at", &at.to_string()]);
    }
    let mut publisher = start_pub_first(&net, &key, 3, count, 64);
    let sub = Proc::spawn("sub", &mut cmd).expect("spawn subscriber");
    sub.wait_line(WAIT, |l| l == "READY")
        .expect("subscriber ready");
    go(&mut publisher);
    let lines = sub.collect_until_exit(WAIT).expect("subscriber finishes");
    assert!(
        lines.iter().any(|l| l == &format!("DONE {count}")),
        "{:?}",
        lines.last()
    );
    assert_eq!(check_stream(&lines, 64).get(&3), Some(&count), "the first");
    let dropped_at = lines.iter().position(|l| l == "DROPPED");
    assert_eq!(dropped_at.is_some(), drop_extras_at.is_some());
    for k in [1, 2] {
        let prefix = format!("X{k} ");
        let extra: Vec<String> = lines
            .iter()
            .filter_map(|l| l.strip_prefix(&prefix).map(str::to_owned))
            .collect();
        let heard = check_stream(&extra, 64).get(&3).copied().unwrap_or(0);
        match drop_extras_at {
            None => assert_eq!(heard, count, "subscription {k} heard {heard}"),
            Some(_) => assert!(heard <= count, "subscription {k} heard {heard}"),
        }
    }
    assert!(release(&mut publisher).success());
}

fn start_watch(net: &TestNet, pattern: &str) -> Proc {
    let cfg = net.write_config("watch", &net.listener_toml());
    let watch = Proc::spawn("watch", peer(&cfg).args(["watch", "--pattern", pattern]))
        .expect("spawn watcher");
    watch
        .wait_line(WAIT, |l| l == "READY")
        .expect("watcher ready");
    watch
}

fn liveliness_after_sigkill(kind: TransportKind) {
    let net = TestNet::new(kind);
    let key = format!("conf/{}/alive/robot1", net.iox_prefix);
    let watch = start_watch(&net, &format!("conf/{}/alive/*", net.iox_prefix));
    let cfg = net.write_config("token", &net.connector_toml());
    let mut token =
        Proc::spawn("token", peer(&cfg).args(["token", "--key", &key])).expect("spawn token");
    token
        .wait_line(WAIT, |l| l == "READY")
        .expect("token ready");
    watch
        .wait_line(WAIT, |l| l.starts_with(&format!("UP {key}")))
        .expect("token appears");
    let killed = Instant::now();
    token.kill9();
    watch
        .wait_line(WAIT, |l| l.starts_with(&format!("DOWN {key}")))
        .expect("token disappears after SIGKILL");
    eprintln!("{kind:?}: token gone {:?} after SIGKILL", killed.elapsed());
}

fn clean_shutdown(kind: TransportKind) {
    let net = TestNet::new(kind);
    let key = format!("conf/{}/clean", net.iox_prefix);
    let token_key = format!("conf/{}/alive/clean", net.iox_prefix);
    let watch = start_watch(&net, &format!("conf/{}/alive/*", net.iox_prefix));
    let sub = {
        // A second process on the same test network subscribes to the data.
        let cfg = net.write_config("sub", &net.connector_toml());
        let sub = Proc::spawn(
            "sub",
            peer(&cfg).args(["sub", "--pattern", &key, "--expect", "20"]),
        )
        .expect("spawn");
        sub.wait_line(WAIT, |l| l == "READY").expect("ready");
        sub
    };
    let mut publisher = start_pub(&net, "pub", &key, 3, 20, 64, &["--token", &token_key]);
    watch
        .wait_line(WAIT, |l| l.starts_with(&format!("UP {token_key}")))
        .expect("token appears");
    let lines = sub.collect_until_exit(WAIT).expect("subscriber finishes");
    assert_eq!(check_stream(&lines, 64).get(&3), Some(&20));
    let status = release(&mut publisher);
    assert!(status.success(), "clean exit, got {status:?}");
    watch
        .wait_line(WAIT, |l| l.starts_with(&format!("DOWN {token_key}")))
        .expect("token withdrawn on clean exit");
}

fn restart_after_sigkill(kind: TransportKind) {
    let net = TestNet::new(kind);
    let key = format!("conf/{}/restart", net.iox_prefix);
    let token_key = format!("conf/{}/alive/restart", net.iox_prefix);
    let sub = start_sub(&net, &key, 40);
    let extra = ["--token", token_key.as_str(), "--stay"];
    let mut first = start_pub(&net, "pub-a", &key, 5, 20, 4096, &extra);
    first
        .wait_line(WAIT, |l| l == "SENT 20")
        .expect("first run sent");
    for seq in 0..20 {
        sub.wait_line(WAIT, |l| {
            l.starts_with("RX ") && l.contains(&format!(" 5 {seq} "))
        })
        .expect("first run delivered");
    }
    first.kill9();
    // Restarted at once with the same keys, token and service names.
    let mut second = start_pub(&net, "pub-b", &key, 6, 20, 4096, &extra);
    second
        .wait_line(WAIT, |l| l == "SENT 20")
        .expect("restarted process publishes");
    let lines = sub.collect_until_exit(WAIT).expect("subscriber finishes");
    assert_eq!(
        check_stream(&lines, 4096).get(&6),
        Some(&20),
        "{:?}",
        lines.last()
    );
    second.kill9();
}

/// iceoryx2 keeps a service's history for subscribers that come later. A
/// wildcard subscriber that discovers a publisher after its whole burst, with
/// the publisher idle from then on, still gets every message: iceoryx2 hands
/// history over only when the publisher updates its connections, which it
/// otherwise does only when it sends again.
#[test]
fn iceoryx2_a_late_subscriber_gets_an_idle_publishers_history() {
    let net = TestNet::new(TransportKind::Iceoryx2);
    let key = format!("conf/{}/late/p0", net.iox_prefix);
    let mut publisher = start_pub(&net, "pub", &key, 4, 20, 64, &["--no-wait"]);
    publisher
        .wait_line(WAIT, |l| l == "SENT 20")
        .expect("published with nobody listening");
    let sub = start_sub(&net, &format!("conf/{}/late/*", net.iox_prefix), 20);
    let lines = sub.collect_until_exit(WAIT).expect("subscriber finishes");
    assert_eq!(
        check_stream(&lines, 64).get(&4),
        Some(&20),
        "{:?}",
        lines.last()
    );
    assert!(release(&mut publisher).success());
}

/// The files whose name holds `prefix`, in `/dev/shm` and under
/// iceoryx2's root (`/tmp/iceoryx2`), where iceoryx2 keeps what a prefix owns.
fn iceoryx2_files_of(prefix: &str) -> Vec<std::path::PathBuf> {
    fn walk(dir: &std::path::Path, prefix: &str, out: &mut Vec<std::path::PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let path = e.path();
            if e.file_name().to_string_lossy().contains(prefix) {
                out.push(path.clone());
            }
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                walk(&path, prefix, out);
            }
        }
    }
    let mut out = Vec::new();
    for root in ["/dev/shm", "/tmp/iceoryx2"] {
        walk(std::path::Path::new(root), prefix, &mut out);
    }
    out
}

/// A test net's iceoryx2 prefix is private to it. While a process of the
/// prefix lives, removing the prefix removes nothing; once its processes
/// are killed, it removes their dead nodes and leaves none of the prefix's
/// files on the host (iceoryx2 keeps the prefix's node counter otherwise).
#[test]
fn iceoryx2_a_private_prefix_leaves_nothing_on_the_host() {
    use aim_transport::{remove_iceoryx2_prefix, Iceoryx2Config, Iceoryx2PrefixRemoval};
    let net = TestNet::new(TransportKind::Iceoryx2);
    let cfg = Iceoryx2Config {
        prefix: net.iox_prefix.clone(),
        ..Default::default()
    };
    let key = format!("conf/{}/alive/robot1", net.iox_prefix);
    let token_cfg = net.write_config("token", &net.connector_toml());
    let mut tokens: Vec<Proc> = ["a", "b"]
        .iter()
        .map(|t| {
            let token = Proc::spawn(
                t,
                peer(&token_cfg).args(["token", "--key", &format!("{key}{t}")]),
            )
            .expect("spawn token");
            token
                .wait_line(WAIT, |l| l == "READY")
                .expect("token ready");
            token
        })
        .collect();
    let files = iceoryx2_files_of(&net.iox_prefix);
    assert!(!files.is_empty(), "a live prefix has files");
    match remove_iceoryx2_prefix(&cfg) {
        Ok(Iceoryx2PrefixRemoval::InUse { nodes }) => assert!(nodes >= 2, "{nodes} nodes"),
        other => panic!("a live prefix is in use, got {other:?}"),
    }
    assert_eq!(
        iceoryx2_files_of(&net.iox_prefix),
        files,
        "nothing removed while in use"
    );
    for token in &mut tokens {
        token.kill9();
    }
    match remove_iceoryx2_prefix(&cfg) {
        Ok(Iceoryx2PrefixRemoval::Removed { dead_nodes }) => {
            assert!(dead_nodes >= 2, "{dead_nodes} dead nodes")
        }
        other => panic!("a prefix whose processes are gone is removed, got {other:?}"),
    }
    assert_eq!(
        iceoryx2_files_of(&net.iox_prefix),
        Vec::<std::path::PathBuf>::new()
    );
}

/// One transport subscribes to a key and publishes on it, the publisher
/// first: once a probe is heard, a burst of 500 (beyond the 64-sample
/// buffer) reaches a handler that takes 200 µs a sample, in order and
/// complete. On iceoryx2 the sends wait for the handler (backpressure). (The
/// window of a publisher that comes after its subscriber is a measurement,
/// not a test: `transport/examples/iceoryx2_late_publisher.rs`.)
fn one_process(kind: TransportKind) {
    let net = TestNet::new(kind);
    let (listen, _) = net.configs();
    let t = aim_transport::open(&listen).expect("open the transport");
    let key = format!("conf/{}/self/k", net.iox_prefix);
    let publisher = t.publisher(&key).expect("publisher");
    let heard = Arc::new(Mutex::new(Vec::new()));
    let sink = Arc::clone(&heard);
    let _sub = t
        .subscribe(
            &key,
            Box::new(move |s| {
                std::thread::sleep(Duration::from_micros(200));
                let mut n = [0u8; 4];
                n.copy_from_slice(&s.payload[..4]);
                sink.lock().expect("heard").push(u32::from_le_bytes(n));
            }),
        )
        .expect("subscribe");
    // Zenoh declares a subscriber asynchronously: probe until one is heard.
    const PROBE: u32 = u32::MAX;
    let data = |heard: &Mutex<Vec<u32>>| -> Vec<u32> {
        let all = heard.lock().expect("heard");
        all.iter().copied().filter(|&x| x != PROBE).collect()
    };
    let start = Instant::now();
    while heard.lock().expect("heard").is_empty() && start.elapsed() < WAIT {
        publisher.put(&PROBE.to_le_bytes()).expect("probe");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        !heard.lock().expect("heard").is_empty(),
        "the subscriber never heard its own publisher"
    );
    let count = 500u32;
    for i in 0..count {
        publisher.put(&i.to_le_bytes()).expect("put");
    }
    let start = Instant::now();
    while data(&heard).len() < count as usize && start.elapsed() < WAIT {
        std::thread::sleep(Duration::from_millis(10));
    }
    let got = data(&heard);
    assert_eq!(got, (0..count).collect::<Vec<u32>>());
}

macro_rules! conformance {
    ($name:ident, $kind:expr) => {
        mod $name {
            use super::*;

            #[test]
            fn delivers_64_byte_payloads_in_order() {
                delivery($kind, 64, 500);
            }

            #[test]
            fn delivers_230400_byte_payloads_in_order() {
                delivery($kind, 230_400, 60);
            }

            #[test]
            fn sixteen_publishers_into_one_subscriber() {
                fan_in($kind, 16, 50);
            }

            #[test]
            fn one_process_subscribing_a_key_three_times_hears_it_three_times() {
                shared_key($kind, None);
            }

            #[test]
            fn dropping_some_subscriptions_of_a_key_leaves_the_others_hearing() {
                shared_key($kind, Some(50));
            }

            #[test]
            fn liveliness_disappears_after_sigkill() {
                liveliness_after_sigkill($kind);
            }

            #[test]
            fn clean_shutdown_withdraws_token_and_delivers() {
                clean_shutdown($kind);
            }

            #[test]
            fn killed_process_restarts_at_once() {
                restart_after_sigkill($kind);
            }

            #[test]
            fn one_process_hears_its_own_publisher_through_a_burst() {
                one_process($kind);
            }
        }
    };
}

conformance!(zenoh, TransportKind::Zenoh);
conformance!(zenoh_shm, TransportKind::ZenohShm);
conformance!(iceoryx2, TransportKind::Iceoryx2);
