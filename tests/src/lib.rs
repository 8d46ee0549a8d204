//! Test utilities: per-test transport configs (Zenoh on a fresh loopback port with
//! multicast scouting off, iceoryx2 with a fresh prefix), child processes whose
//! output is read line by line, waits that always carry a timeout, and a
//! fault-injecting TCP proxy (partitions, latency, bandwidth caps).

use std::io::{BufRead, BufReader};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

use aim_transport::{TransportConfig, TransportKind, ZenohMode};

mod proxy;
pub use proxy::TcpProxy;

/// TOML of a config the tests build (serialising our own types cannot fail).
fn to_toml(value: &impl serde::Serialize) -> String {
    toml::to_string(value).unwrap_or_else(|e| panic!("config to TOML: {e}"))
}

pub const ALL_BACKENDS: [TransportKind; 3] = [
    TransportKind::Zenoh,
    TransportKind::ZenohShm,
    TransportKind::Iceoryx2,
];

/// The network of one test: which backend, which port or prefix.
#[derive(Debug, Clone)]
pub struct TestNet {
    pub kind: TransportKind,
    pub port: u16,
    pub iox_prefix: String,
    /// Where [`write_config`](Self::write_config) puts files; removed when the
    /// last clone of this net is dropped.
    scratch: std::sync::Arc<tempfile::TempDir>,
    /// For an iceoryx2 net, removes what its prefix left on the host when
    /// the last clone is dropped: nothing else opens a test's prefix again,
    /// so without this the nodes of the processes a test kills stay, and
    /// every iceoryx2 transport's discovery walks them all (a thousand
    /// after a few dozen runs of the suites made a pass take 10-15 ms), and
    /// each prefix leaves its node counter in `/dev/shm`.
    _prefix: std::sync::Arc<Option<aim_transport::Iceoryx2PrivatePrefix>>,
}

impl TestNet {
    pub fn new(kind: TransportKind) -> Self {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let iox_prefix = format!("aimt{}x{n}_", std::process::id());
        Self {
            kind,
            port: TransportConfig::free_loopback_port().unwrap_or(17447),
            _prefix: std::sync::Arc::new((kind == TransportKind::Iceoryx2).then(|| {
                aim_transport::Iceoryx2PrivatePrefix::new(&aim_transport::Iceoryx2Config {
                    prefix: iox_prefix.clone(),
                    ..Default::default()
                })
            })),
            iox_prefix,
            scratch: std::sync::Arc::new(
                tempfile::Builder::new()
                    .prefix("aim-tests-")
                    .tempdir()
                    .unwrap_or_else(|e| panic!("cannot make a temp dir: {e}")),
            ),
        }
    }

    /// The listening and the connecting transport config of this test's
    /// network: `TransportConfig::loopback_pair` (the one loopback setup) in
    /// Zenoh peer mode.
    pub fn configs(&self) -> (TransportConfig, TransportConfig) {
        let (mut listen, mut connect) =
            TransportConfig::loopback_pair(self.kind, self.port, &self.iox_prefix);
        listen.zenoh.mode = Some(ZenohMode::Peer);
        connect.zenoh.mode = Some(ZenohMode::Peer);
        (listen, connect)
    }

    /// `[transport]` TOML for the process that listens (Zenoh) on the test port.
    pub fn listener_toml(&self) -> String {
        to_toml(&self.configs().0)
    }

    /// `[transport]` TOML for a process that connects to the listener.
    pub fn connector_toml(&self) -> String {
        to_toml(&self.configs().1)
    }

    /// The `[transport]` section of a process config (planner, sim):
    /// listening (Zenoh) or connecting.
    pub fn transport_section(&self, listen: bool) -> String {
        #[derive(serde::Serialize)]
        struct Section {
            transport: TransportConfig,
        }
        let (l, c) = self.configs();
        to_toml(&Section {
            transport: if listen { l } else { c },
        })
    }

    /// Writes a TOML config into a temp file and returns its path.
    pub fn write_config(&self, name: &str, toml: &str) -> std::path::PathBuf {
        let path = self.scratch.path().join(format!("{name}.toml"));
        if let Err(e) = std::fs::write(&path, toml) {
            panic!("cannot write {}: {e}", path.display());
        }
        path
    }
}

impl TestNet {
    /// `aim SUBCOMMAND --config F` (`aim planner`, `aim sim`, ...) with
    /// `toml` written to `F` as `name`, logging warnings only.
    pub fn spawn_aim(&self, aim: &str, subcommand: &str, name: &str, toml: &str) -> Proc {
        let config = self.write_config(name, toml);
        Proc::spawn(
            name,
            Command::new(aim)
                .args([subcommand, "--config"])
                .arg(&config)
                .env("AIM_LOG", "warn"),
        )
        .unwrap_or_else(|e| panic!("cannot start aim {subcommand}: {e}"))
    }

    /// `aim ctl --fleet FLEET` against this net's listener (`aim` is the
    /// binary, a test's `env!("CARGO_BIN_EXE_aim")`): whether it succeeded,
    /// and its stdout and stderr.
    pub fn ctl(&self, aim: &str, fleet: &str, args: &[&str]) -> (bool, String) {
        let out = Command::new(aim)
            .args(["ctl", "--fleet", fleet, "--connect"])
            .arg(format!("tcp/127.0.0.1:{}", self.port))
            .args(args)
            .env("AIM_LOG", "warn")
            .output()
            .unwrap_or_else(|e| panic!("cannot run aim ctl: {e}"));
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status.success(), text)
    }
}

/// Waits until `done` holds of what `state` holds, polling every 20 ms;
/// panics naming `what` after `secs` seconds.
pub fn wait_until<T>(
    state: &std::sync::Mutex<T>,
    secs: u64,
    what: &str,
    done: impl Fn(&T) -> bool,
) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if done(&state.lock().unwrap_or_else(|e| e.into_inner())) {
            return;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A child process whose stdout lines arrive on a channel. Its stdin is a
/// pipe held open until [`Proc::close_stdin`] (or drop), so a child can wait
/// for the test's word instead of a sleep.
pub struct Proc {
    pub name: String,
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<String>,
}

impl Proc {
    pub fn spawn(name: &str, cmd: &mut Command) -> anyhow::Result<Proc> {
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| anyhow::anyhow!("cannot start {name}: {e}"))?;
        let stdout: ChildStdout = child
            .stdout
            .take()
            .ok_or_else(|| anyhow::anyhow!("{name}: no stdout"))?;
        let (tx, lines) = mpsc::sync_channel(100_000);
        let thread_name = format!("stdout-{name}");
        std::thread::Builder::new()
            .name(thread_name)
            .spawn(move || {
                for line in BufReader::new(stdout).lines() {
                    let Ok(line) = line else { break };
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            })?;
        let stdin = child.stdin.take();
        Ok(Proc {
            name: name.to_owned(),
            child,
            stdin,
            lines,
        })
    }

    /// Writes `line` and a newline to the child's stdin.
    pub fn send_line(&mut self, line: &str) -> anyhow::Result<()> {
        use std::io::Write;
        let stdin = self
            .stdin
            .as_mut()
            .ok_or_else(|| anyhow::anyhow!("{}: stdin already closed", self.name))?;
        writeln!(stdin, "{line}")?;
        stdin.flush()?;
        Ok(())
    }

    /// Closes the child's stdin: it reads end of file.
    pub fn close_stdin(&mut self) {
        self.stdin = None;
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits for the next line satisfying `pred`, collecting the lines passed over.
    pub fn wait_line(
        &self,
        timeout: Duration,
        mut pred: impl FnMut(&str) -> bool,
    ) -> anyhow::Result<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if pred(&line) => return Ok(line),
                Ok(_) => continue,
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    anyhow::bail!("{}: no matching line within {timeout:?}", self.name)
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    anyhow::bail!("{}: exited before the line came", self.name)
                }
            }
        }
    }

    /// All lines until the process closes stdout, or the timeout.
    pub fn collect_until_exit(&self, timeout: Duration) -> anyhow::Result<Vec<String>> {
        let deadline = Instant::now() + timeout;
        let mut out = Vec::new();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => out.push(line),
                Err(mpsc::RecvTimeoutError::Disconnected) => return Ok(out),
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    anyhow::bail!("{}: still running after {timeout:?}", self.name)
                }
            }
        }
    }

    /// SIGKILL, no chance to clean up.
    pub fn kill9(&mut self) {
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGKILL);
        }
        let _ = self.child.wait();
    }

    /// SIGTERM, then waits for the exit status.
    pub fn terminate(&mut self, timeout: Duration) -> anyhow::Result<std::process::ExitStatus> {
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
        }
        self.wait_exit(timeout)
    }

    pub fn wait_exit(&mut self, timeout: Duration) -> anyhow::Result<std::process::ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait()? {
                return Ok(status);
            }
            if Instant::now() > deadline {
                self.kill9();
                anyhow::bail!("{} did not exit within {timeout:?}", self.name);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.kill9();
        }
    }
}
