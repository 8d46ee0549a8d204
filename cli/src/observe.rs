//! `aim record`, `aim replay`, and the planner's live view and recording
//! (`[viewer] listen`, `[planner] record`): glue to `aim-observe`.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use aim_observe::replay::{self, Recording, ReplayOptions};
use aim_observe::{Observer, ObserverOptions, ObserverReport};
use aim_proto::keys::FleetKeys;
use aim_proto::RobotId;
use anyhow::Context;
use clap::Args;

use crate::ctl::ParticipantArgs;

#[derive(Args)]
pub struct RecordArgs {
    #[command(flatten)]
    pub join: ParticipantArgs,
    /// The MCAP file to write (it must not exist yet).
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this long, seconds (default: at SIGINT or SIGTERM).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Also serve the live view on host:port while recording.
    #[arg(long)]
    pub listen: Option<String>,
}

#[derive(Args)]
pub struct ReplayArgs {
    /// The MCAP file (from `aim record` or `[planner] record`).
    pub file: PathBuf,
    /// Print what is in the file and exit.
    #[arg(long)]
    pub summary: bool,
    /// Playback speed (2.0: twice as fast as recorded).
    #[arg(long, default_value_t = 1.0, conflicts_with = "fast")]
    pub speed: f64,
    /// As fast as possible, in recorded order.
    #[arg(long)]
    pub fast: bool,
    /// Leave out what the recorded planner published, so a planner started
    /// against the replay takes its place.
    #[arg(long)]
    pub without_planner: bool,
    /// Print the summary as JSON (with --summary).
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub join: ParticipantArgs,
}

/// The planner's observer, if its config asks for a live view or a
/// recording.
pub fn for_planner(
    transport: Arc<dyn aim_transport::Transport>,
    keys: &FleetKeys,
    cfg: &aim_server::PlannerProcessConfig,
) -> anyhow::Result<Option<Observer>> {
    if cfg.viewer.listen.is_none() && cfg.planner.record.is_none() {
        return Ok(None);
    }
    let mut options = ObserverOptions {
        listen: cfg.viewer.listen.clone(),
        record: cfg.planner.record.clone(),
        ..ObserverOptions::default()
    };
    options
        .metadata
        .insert("recorded_by".into(), "aim planner".into());
    options
        .metadata
        .insert("planner".into(), cfg.planner.planner.clone());
    let observer = Observer::start(transport, keys, options)?;
    if let Some(port) = observer.port() {
        tracing::info!(
            port,
            url = crate::demo::view_url(port),
            "live view: Foxglove WebSocket on ws://{}",
            cfg.viewer.listen.as_deref().unwrap_or_default()
        );
    }
    if let Some(path) = &cfg.planner.record {
        tracing::info!(path = %path.display(), "recording the fleet's wire");
    }
    Ok(Some(observer))
}

/// Logs what an observer saw.
pub fn log_report(r: &ObserverReport) {
    let messages: u64 = r.messages.values().map(|(n, _)| n).sum();
    tracing::info!(
        messages,
        liveliness = r.liveliness_events,
        dropped = r.dropped,
        rejected = r.rejected,
        maps = r.derived_maps,
        scenes = r.derived_scenes,
        "observer stopped"
    );
    if r.dropped > 0 {
        tracing::warn!(
            dropped = r.dropped,
            "the observer fell behind and dropped messages"
        );
    }
}

pub fn record(args: RecordArgs) -> anyhow::Result<()> {
    let (fleet, transport) = args.join.session()?;
    let keys = FleetKeys::new(RobotId::new(fleet.clone())?);
    let session = aim_transport::open(&transport)?;
    let stop = crate::services::stop_on_signal()?;
    let mut options = ObserverOptions {
        listen: args.listen.clone(),
        record: Some(args.out.clone()),
        ..ObserverOptions::default()
    };
    options
        .metadata
        .insert("recorded_by".into(), "aim record".into());
    let observer = Observer::start(session, &keys, options)?;
    eprintln!(
        "recording fleet {fleet} into {} (Ctrl-C stops){}",
        args.out.display(),
        observer
            .port()
            .map(|p| format!("; live view: {}", crate::demo::view_url(p)))
            .unwrap_or_default()
    );
    let started = Instant::now();
    while !stop.load(Ordering::Relaxed)
        && args
            .duration_s
            .is_none_or(|d| started.elapsed().as_secs_f64() < d)
    {
        std::thread::sleep(Duration::from_millis(100));
    }
    let report = observer.finish()?;
    let messages: u64 = report.messages.values().map(|(n, _)| n).sum();
    eprintln!(
        "recorded {messages} wire messages, {} liveliness changes in {:.1} s into {} ({} dropped)",
        report.liveliness_events,
        started.elapsed().as_secs_f64(),
        args.out.display(),
        report.dropped
    );
    if report.dropped > 0 {
        anyhow::bail!(
            "{} messages were dropped: the recorder fell behind",
            report.dropped
        );
    }
    Ok(())
}

pub fn replay(args: ReplayArgs) -> anyhow::Result<()> {
    let rec = Recording::open(&args.file)?;
    if args.summary {
        let s = rec.summary();
        if args.json {
            println!("{}", serde_json::to_string_pretty(&s)?);
        } else {
            print!("{s}");
        }
        return Ok(());
    }
    if !(args.fast || (args.speed.is_finite() && args.speed > 0.0)) {
        anyhow::bail!("--speed must be a positive number (or use --fast)");
    }
    let fleet = rec
        .fleet()
        .context("the recording holds no aim wire messages")?
        .to_owned();
    let (_, transport) = args.join.session()?;
    let session = aim_transport::open(&transport)?;
    let stop = crate::services::stop_on_signal()?;
    if let Some(t) = rec.truncated() {
        eprintln!("note: the recording ends early; replaying up to its last complete chunk ({t})");
    }
    eprintln!(
        "replaying {} messages of fleet {fleet} from {}{}",
        rec.messages().len(),
        args.file.display(),
        if args.fast {
            " as fast as possible".to_owned()
        } else {
            format!(" at {}x", args.speed)
        }
    );
    let report = replay::replay(
        &rec,
        session,
        &ReplayOptions {
            speed: (!args.fast).then_some(args.speed),
            without_planner: args.without_planner,
        },
        &stop,
    )?;
    // Let the last publications leave before the session closes.
    std::thread::sleep(Duration::from_millis(300));
    eprintln!(
        "published {} messages ({} skipped, {} failed, {} liveliness changes) in {:.1} s",
        report.published, report.skipped, report.failed, report.liveliness_changes, report.wall_s
    );
    if stop.load(Ordering::Relaxed) {
        eprintln!("stopped early");
    }
    Ok(())
}
