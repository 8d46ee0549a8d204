//! Child processes of `aim demo` and `aim bench fleet`: started with their
//! log in a file, watched for an early exit, and stopped (SIGTERM, then
//! SIGKILL after a grace period) when the guard is dropped.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Lines of a child's log shown when it exits early.
const TAIL_LINES: usize = 20;

pub struct ChildGuard {
    child: Child,
    name: String,
    log: PathBuf,
    grace: Duration,
}

impl ChildGuard {
    /// Starts `cmd` with its stderr (the log) in `log`. The child gets
    /// SIGTERM if this process dies, however it dies (even by SIGKILL, when
    /// no guard is dropped), so no planner or simulator outlives its demo.
    /// Spawn from a thread that lives as long as the child: Linux sends the
    /// signal when the spawning thread exits.
    pub fn spawn(mut cmd: Command, name: &str, log: &Path) -> anyhow::Result<Self> {
        let file = std::fs::File::create(log)
            .map_err(|e| anyhow::anyhow!("creating {}: {e}", log.display()))?;
        // SAFETY: prctl is async-signal-safe and touches only the child's own
        // process attributes; nothing is allocated between fork and exec.
        let parent = std::process::id() as libc::pid_t;
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The parent died before the signal was armed.
                if libc::getppid() != parent {
                    return Err(std::io::Error::other("the parent exited"));
                }
                Ok(())
            });
        }
        let child = cmd
            .stderr(Stdio::from(file))
            .spawn()
            .map_err(|e| anyhow::anyhow!("starting {name}: {e}"))?;
        Ok(Self {
            child,
            name: name.to_owned(),
            log: log.to_owned(),
            grace: Duration::from_secs(5),
        })
    }

    /// How long [`ChildGuard::stop`] waits after SIGTERM.
    pub fn with_grace(mut self, grace: Duration) -> Self {
        self.grace = grace;
        self
    }

    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// An error with the child's exit status and the end of its log if it
    /// has exited.
    pub fn check_running(&mut self) -> anyhow::Result<()> {
        match self.child.try_wait() {
            Ok(None) => Ok(()),
            Ok(Some(status)) => Err(self.exited(status)),
            Err(e) => Err(anyhow::anyhow!("{}: {e}", self.name)),
        }
    }

    fn exited(&self, status: ExitStatus) -> anyhow::Error {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        let tail = lines[lines.len().saturating_sub(TAIL_LINES)..].join("\n");
        anyhow::anyhow!(
            "{} exited early ({status}); the end of its log {}:\n{tail}",
            self.name,
            self.log.display()
        )
    }

    /// SIGKILL at once, no grace (what fault tests and the soak inject),
    /// and reap it.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// SIGTERM, then SIGKILL once the grace period has passed.
    pub fn stop(&mut self) {
        if let Ok(Some(_)) = self.child.try_wait() {
            return;
        }
        // SAFETY: kill(2) on our own child, which has not been reaped yet.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
        }
        let deadline = Instant::now() + self.grace;
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        tracing::warn!("{} did not stop on SIGTERM; killing it", self.name);
        self.kill();
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        self.stop();
    }
}
