use clap::{Parser, Subcommand};

use crate::bench::BenchCommand;

/// AIM-Mapping: multi-robot exploration with a learned goal-assignment policy.
#[derive(Parser)]
#[command(name = "aim", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// The distributed demo: `aim planner` and `aim sim` as two processes.
    Demo(crate::demo::DemoArgs),
    /// The planner service.
    Planner(crate::services::ConfigArg),
    /// One robot's agent (backend chosen in the config: a simulated or a ROS 2 robot).
    Agent(crate::services::ConfigArg),
    /// A Zenoh router in this process (planner and robots connect as clients).
    Router(crate::services::ConfigArg),
    /// The sim-bridge: simulated robots, each a real agent, over the transport
    /// (or, `[sim] interface = "ros2"`, simulated ROS 2 robots over rmw_zenoh).
    Sim(crate::services::ConfigArg),
    /// Evaluate planners on map sets (episodes.csv, summary.json, report.md, plots).
    Eval(crate::eval::EvalArgs),
    /// Train the AIM policy (DAgger from the rollout teacher by default; behaviour cloning and PPO by preset).
    #[cfg(feature = "learned")]
    Train(crate::train::TrainArgs),
    /// The occupancy predictor of `aim eval`'s `predict-<planner>` rows.
    #[cfg(feature = "learned")]
    Predictor {
        #[command(subcommand)]
        which: crate::predictor::PredictorCommand,
    },
    /// Operator commands to a running planner: status, start, pause, resume,
    /// home, stop, exclude / include a robot, set-planner.
    Ctl(crate::ctl::CtlArgs),
    /// Record a fleet's wire into an MCAP file (Foxglove opens it; `aim replay` plays it).
    #[cfg(feature = "observe")]
    Record(crate::observe::RecordArgs),
    /// Replay a recording on the fleet's keys with its original timing, or
    /// print what is in it (`--summary`).
    #[cfg(feature = "observe")]
    Replay(crate::observe::ReplayArgs),
    /// Fleet security: a CA, per-identity certificates and the Zenoh access control.
    Certs(crate::certs::CertsArgs),
    /// Benchmarks (each prints ratios against a baseline measured in the same run).
    Bench {
        #[command(subcommand)]
        which: BenchCommand,
    },
}

/// `git describe --always --dirty` of the working directory ("unknown"
/// outside a checkout): what a result was made with.
pub fn commit() -> String {
    std::process::Command::new("git")
        .args(["describe", "--always", "--dirty"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("AIM_LOG").unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new("info,zenoh=warn,zenoh_transport=warn")
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Bench { which } => crate::bench::run(which),
        Command::Eval(args) => crate::eval::run(args),
        Command::Certs(args) => crate::certs::run(args),
        Command::Ctl(args) => crate::ctl::run(args),
        #[cfg(feature = "observe")]
        Command::Record(args) => crate::observe::record(args),
        #[cfg(feature = "observe")]
        Command::Replay(args) => crate::observe::replay(args),
        #[cfg(feature = "learned")]
        Command::Train(args) => crate::train::run(args),
        #[cfg(feature = "learned")]
        Command::Predictor { which } => crate::predictor::run(which),
        Command::Demo(args) => crate::demo::run(args),
        Command::Planner(arg) => {
            limit_malloc_arenas();
            crate::services::planner(arg)
        }
        Command::Agent(arg) => {
            limit_malloc_arenas();
            crate::services::agent(arg)
        }
        Command::Sim(arg) => {
            limit_malloc_arenas();
            crate::services::sim(arg)
        }
        Command::Router(arg) => {
            limit_malloc_arenas();
            crate::services::router(arg)
        }
    }
}

/// Long-running services use at most two glibc malloc arenas. With glibc's
/// default (eight per core) the planner's resident memory grew in steps
/// across a soak of 521 missions, about 2 MiB per 150 (per-thread arenas
/// of Zenoh's many runtime threads holding freed memory); with two it stayed
/// within 0.4 MiB over the same 8 minutes (`aim bench soak`, BENCHMARKS.md).
/// `MALLOC_ARENA_MAX` in the environment still wins.
fn limit_malloc_arenas() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    if std::env::var_os("MALLOC_ARENA_MAX").is_none() {
        // SAFETY: mallopt only changes allocator tuning; called before the
        // service starts its threads.
        unsafe {
            libc::mallopt(libc::M_ARENA_MAX, 2);
        }
    }
}
