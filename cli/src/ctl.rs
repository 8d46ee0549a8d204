//! `aim ctl`: operator commands to a running planner (a Zenoh query on
//! `aim/<fleet>/planner/control`), printing the state it answers with.

use std::path::PathBuf;
use std::time::Duration;

use aim_proto::keys::FleetKeys;
use aim_proto::{pb, RobotId};
use clap::{Args, Subcommand};
use prost::Message;

/// How a participant that is neither planner nor robot (an operator, a
/// recorder, a replay) joins a fleet.
#[derive(Args, Clone)]
pub struct ParticipantArgs {
    /// A config file with `fleet` and `[transport]` (an operator's; e.g. the
    /// planner's own file works on its host). Without it: a Zenoh peer to
    /// `--connect`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Without `--config`: the fleet.
    #[arg(long, default_value = "fleet")]
    pub fleet: String,
    /// Without `--config`: the Zenoh endpoint of the planner (or router).
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub connect: String,
}

impl ParticipantArgs {
    /// The fleet and the transport config to join it with.
    pub fn session(&self) -> anyhow::Result<(String, aim_transport::TransportConfig)> {
        Ok(match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
                // Only `fleet` and `[transport]` matter here.
                let table: toml::Table = toml::from_str(&text)
                    .map_err(|e| anyhow::anyhow!("parsing {}: {e}", path.display()))?;
                let mut keep = toml::Table::new();
                for k in ["fleet", "transport"] {
                    if let Some(v) = table.get(k) {
                        keep.insert(k.into(), v.clone());
                    }
                }
                let cfg: OperatorConfig = toml::Value::Table(keep)
                    .try_into()
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                let mut t = cfg.transport;
                // A participant connects; it does not take the planner's port.
                if !t.zenoh.listen.is_empty() && t.zenoh.connect.is_empty() {
                    t.zenoh.connect = t
                        .zenoh
                        .listen
                        .iter()
                        .map(|e| e.replace("0.0.0.0", "127.0.0.1"))
                        .collect();
                }
                t.zenoh.listen.clear();
                (cfg.fleet, t)
            }
            None => {
                let mut t = aim_transport::TransportConfig::default();
                t.zenoh.connect = vec![self.connect.clone()];
                (self.fleet.clone(), t)
            }
        })
    }
}

#[derive(Args)]
pub struct CtlArgs {
    #[command(flatten)]
    pub join: ParticipantArgs,
    /// How long to wait for the planner's answer, seconds (the planner
    /// itself answers within 3 s or says it did not apply the command).
    #[arg(long, default_value_t = 5.0)]
    pub timeout_s: f64,
    /// Print the reply as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(subcommand)]
    pub command: CtlCommand,
}

#[derive(Subcommand, Clone)]
pub enum CtlCommand {
    /// The run state, robots and coverage.
    Status,
    /// Explore (from any state).
    Start,
    /// Every robot holds where it is.
    Pause,
    /// Go on from a pause.
    Resume,
    /// Every robot returns to where the planner first heard it; the run is
    /// done when all are within 0.5 m.
    Home,
    /// Every robot holds; the run is done.
    Stop,
    /// ROBOT gets no goals and holds.
    Exclude { robot: String },
    /// ROBOT gets goals again.
    Include { robot: String },
    /// Plan with PLANNER from the next decision on.
    SetPlanner { planner: String },
}

/// `fleet` and `[transport]` of an operator's config (other keys allowed:
/// a planner's or agent's file serves).
#[derive(serde::Deserialize)]
struct OperatorConfig {
    fleet: String,
    #[serde(default)]
    transport: aim_transport::TransportConfig,
}

fn command(c: &CtlCommand) -> pb::PlannerCommand {
    use pb::planner_command::Kind;
    let (kind, robot_id, planner) = match c {
        CtlCommand::Status => (Kind::Status, "", ""),
        CtlCommand::Start => (Kind::Start, "", ""),
        CtlCommand::Pause => (Kind::Pause, "", ""),
        CtlCommand::Resume => (Kind::Resume, "", ""),
        CtlCommand::Home => (Kind::ReturnHome, "", ""),
        CtlCommand::Stop => (Kind::Stop, "", ""),
        CtlCommand::Exclude { robot } => (Kind::Exclude, robot.as_str(), ""),
        CtlCommand::Include { robot } => (Kind::Include, robot.as_str(), ""),
        CtlCommand::SetPlanner { planner } => (Kind::SetPlanner, "", planner.as_str()),
    };
    pb::PlannerCommand {
        kind: kind as i32,
        robot_id: robot_id.into(),
        planner: planner.into(),
    }
}

/// The state's name as the proto spells it, without the prefix.
pub fn state_name(state: i32) -> &'static str {
    match pb::PlannerState::try_from(state) {
        Ok(pb::PlannerState::Running) => "RUNNING",
        Ok(pb::PlannerState::Paused) => "PAUSED",
        Ok(pb::PlannerState::Returning) => "RETURNING",
        Ok(pb::PlannerState::Done) => "DONE",
        _ => "UNKNOWN",
    }
}

pub fn run(args: CtlArgs) -> anyhow::Result<()> {
    let (fleet, transport) = args.join.session()?;
    let keys = FleetKeys::new(RobotId::new(fleet.clone())?);
    if let CtlCommand::Exclude { robot } | CtlCommand::Include { robot } = &args.command {
        RobotId::new(robot.clone())?;
    }
    let session = aim_transport::open(&transport)?;
    let payload = command(&args.command).encode_to_vec();
    // A fresh session may not know the planner's queryable yet: ask again
    // until it answers or the timeout passes.
    let deadline = std::time::Instant::now() + Duration::from_secs_f64(args.timeout_s.max(0.1));
    let reply = loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        // A get nobody answers returns at once, so the loop retries only
        // while the planner's queryable is not known yet; a planner that
        // is slow to answer gets the whole remaining time (a command is
        // never sent twice to a planner that heard it).
        let replies = session.get(
            &keys.planner_control(),
            Some(&payload),
            left.max(Duration::from_millis(100)),
        )?;
        if let Some(r) = replies.first() {
            break pb::PlannerCommandReply::decode(r.payload.as_slice())
                .map_err(|e| anyhow::anyhow!("the planner's reply does not decode: {e}"))?;
        }
        if std::time::Instant::now() >= deadline {
            anyhow::bail!(
                "no planner answered on {} within {} s (is it running, on this fleet and transport?)",
                keys.planner_control(),
                args.timeout_s
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let status = reply.status.clone().unwrap_or_default();
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "accepted": reply.accepted,
                "error": reply.error,
                "state": state_name(reply.state),
                "planner": reply.planner,
                "excluded": reply.excluded,
                "robots": status.robots,
                "coverage": status.coverage,
                "complete": status.complete,
                "mission": status.mission,
                "exploration_done_ns": status.exploration_done_ns,
                "fallback_decisions": status.fallback_decisions,
            })
        );
    } else {
        let coverage = if status.coverage >= 0.0 {
            format!(", coverage {:.1} %", 100.0 * status.coverage)
        } else {
            String::new()
        };
        println!(
            "{}: state {}, planner {}, robots [{}], excluded [{}]{coverage}, exploration {}",
            fleet,
            state_name(reply.state),
            reply.planner,
            status.robots.join(", "),
            reply.excluded.join(", "),
            if status.complete {
                "complete"
            } else {
                "going on"
            }
        );
    }
    if !reply.accepted {
        anyhow::bail!("refused: {}", reply.error);
    }
    Ok(())
}
