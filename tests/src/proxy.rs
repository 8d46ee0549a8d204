//! A fault-injecting TCP proxy for tests: forwards `127.0.0.1:<port>` to a
//! target port, and on command cuts every connection and refuses new ones
//! (a partition), delays every chunk, or caps the bandwidth per direction.

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

#[derive(Default)]
struct Faults {
    partitioned: AtomicBool,
    delay_ms: AtomicU64,
    /// Bytes per second per direction (0: unlimited).
    rate_bytes_per_sec: AtomicU64,
    /// Bytes forwarded, both directions.
    forwarded: AtomicU64,
    live: Mutex<Vec<TcpStream>>,
    stop: AtomicBool,
}

/// A running proxy; stops (and closes its connections) when dropped.
pub struct TcpProxy {
    pub port: u16,
    faults: Arc<Faults>,
}

impl TcpProxy {
    /// Forwards a fresh loopback port to `127.0.0.1:<target>`.
    pub fn start(target: u16) -> std::io::Result<Self> {
        let listener = TcpListener::bind("127.0.0.1:0")?;
        let port = listener.local_addr()?.port();
        listener.set_nonblocking(true)?;
        let faults = Arc::new(Faults::default());
        let f = Arc::clone(&faults);
        std::thread::Builder::new()
            .name(format!("proxy-{port}"))
            .spawn(move || accept_loop(listener, target, f))?;
        Ok(Self { port, faults })
    }

    /// Cuts every connection now and refuses new ones until
    /// [`heal`](Self::heal).
    pub fn partition(&self) {
        self.faults.partitioned.store(true, Ordering::SeqCst);
        cut_all(&self.faults);
    }

    pub fn heal(&self) {
        self.faults.partitioned.store(false, Ordering::SeqCst);
    }

    /// Every chunk waits this long before it is forwarded.
    pub fn set_delay(&self, delay: Duration) {
        self.faults
            .delay_ms
            .store(delay.as_millis() as u64, Ordering::SeqCst);
    }

    /// Caps each direction of each connection (0: no cap).
    pub fn set_rate(&self, bytes_per_sec: u64) {
        self.faults
            .rate_bytes_per_sec
            .store(bytes_per_sec, Ordering::SeqCst);
    }

    /// Bytes forwarded so far (both directions).
    pub fn forwarded(&self) -> u64 {
        self.faults.forwarded.load(Ordering::Relaxed)
    }
}

impl Drop for TcpProxy {
    fn drop(&mut self) {
        self.faults.stop.store(true, Ordering::SeqCst);
        cut_all(&self.faults);
    }
}

fn cut_all(faults: &Faults) {
    if let Ok(mut live) = faults.live.lock() {
        for s in live.drain(..) {
            let _ = s.shutdown(Shutdown::Both);
        }
    }
}

fn accept_loop(listener: TcpListener, target: u16, faults: Arc<Faults>) {
    while !faults.stop.load(Ordering::SeqCst) {
        let client = match listener.accept() {
            Ok((s, _)) => s,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
            Err(_) => return,
        };
        if faults.partitioned.load(Ordering::SeqCst) {
            let _ = client.shutdown(Shutdown::Both);
            continue;
        }
        let Ok(server) = TcpStream::connect(("127.0.0.1", target)) else {
            let _ = client.shutdown(Shutdown::Both);
            continue;
        };
        let _ = client.set_nonblocking(false);
        let _ = client.set_nodelay(true);
        let _ = server.set_nodelay(true);
        let clones = (
            client.try_clone(),
            server.try_clone(),
            client.try_clone(),
            server.try_clone(),
        );
        let (Ok(c2), Ok(s2), Ok(c3), Ok(s3)) = clones else {
            continue;
        };
        if let Ok(mut live) = faults.live.lock() {
            live.push(c3);
            live.push(s3);
        }
        for (from, to) in [(client, s2), (server, c2)] {
            let f = Arc::clone(&faults);
            let _ = std::thread::Builder::new()
                .name("proxy-pump".into())
                .spawn(move || pump(from, to, f));
        }
    }
}

/// Copies `from` to `to` with the current delay and rate cap until either
/// side closes.
fn pump(mut from: TcpStream, mut to: TcpStream, faults: Arc<Faults>) {
    let mut buf = vec![0u8; 16 * 1024];
    loop {
        let n = match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        if faults.partitioned.load(Ordering::SeqCst) {
            break;
        }
        let delay = faults.delay_ms.load(Ordering::Relaxed);
        let rate = faults.rate_bytes_per_sec.load(Ordering::Relaxed);
        let wait_ms = delay + (n as u64 * 1000).checked_div(rate).unwrap_or(0);
        if wait_ms > 0 {
            std::thread::sleep(Duration::from_millis(wait_ms));
        }
        if to.write_all(&buf[..n]).is_err() {
            break;
        }
        faults.forwarded.fetch_add(n as u64, Ordering::Relaxed);
    }
    let _ = to.shutdown(Shutdown::Both);
    let _ = from.shutdown(Shutdown::Both);
}
