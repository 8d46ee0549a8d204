//! Reading a recording back: what is in it ([`Recording::summary`]) and the
//! wire republished on its keys ([`replay`]).
//!
//! A recording that ends early (the recorder was killed) is read up to its
//! last complete chunk; [`Recording::truncated`] says why it stopped.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use aim_proto::keys::{FleetKeys, WireMessage};
use aim_proto::{pb, RobotId};
use aim_transport::{Publisher, Token, Transport};
use mcap::read::Options;
use prost::Message as _;

use crate::{ObserveError, LIVELINESS_ENCODING, PROTOBUF};

/// The magic bytes that start and end an MCAP file.
const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// One recorded message.
#[derive(Debug, Clone)]
pub struct Recorded {
    /// The channel's topic: the wire key for wire and liveliness channels.
    pub topic: String,
    /// The `aim.v1` message of a wire channel (by its schema name).
    pub wire: Option<WireMessage>,
    /// A liveliness channel's change (`Some(alive)`).
    pub liveliness: Option<bool>,
    pub log_time_ns: u64,
    pub schema: Option<String>,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A recording, read into memory.
pub struct Recording {
    path: PathBuf,
    messages: Vec<Recorded>,
    truncated: Option<String>,
}

impl Recording {
    /// Reads `path`; a file cut short is read up to its last complete
    /// chunk.
    pub fn open(path: &Path) -> Result<Self, ObserveError> {
        let bytes = std::fs::read(path).map_err(|source| ObserveError::Io {
            path: path.to_owned(),
            source,
        })?;
        let stream = mcap::MessageStream::new_with_options(
            &bytes,
            Options::IgnoreEndMagic | Options::ValidateChunkCrcs,
        )
        .map_err(|e| ObserveError::NotMcap {
            path: path.to_owned(),
            reason: e.to_string(),
        })?;
        let mut messages = Vec::new();
        let mut truncated = None;
        for m in stream {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    truncated = Some(e.to_string());
                    break;
                }
            };
            let schema = m.channel.schema.as_ref().map(|s| s.name.clone());
            let encoding = m.channel.message_encoding.clone();
            let wire = match (&schema, encoding.as_str()) {
                (Some(s), PROTOBUF) => WireMessage::from_full_name(s),
                _ => None,
            };
            let liveliness = (wire.is_none()
                && encoding == LIVELINESS_ENCODING
                && m.channel.topic.contains("/alive/"))
            .then(|| {
                serde_json::from_slice::<serde_json::Value>(&m.data)
                    .ok()
                    .and_then(|v| v.get("alive").and_then(serde_json::Value::as_bool))
            })
            .flatten();
            messages.push(Recorded {
                topic: m.channel.topic.clone(),
                wire,
                liveliness,
                log_time_ns: m.log_time,
                schema,
                encoding,
                data: m.data.into_owned(),
            });
        }
        if truncated.is_none() && !bytes.ends_with(MCAP_MAGIC) {
            truncated = Some(
                "no footer: the recorder did not close the file (killed, or still writing)".into(),
            );
        }
        if messages.is_empty() {
            if let Some(reason) = &truncated {
                return Err(ObserveError::NotMcap {
                    path: path.to_owned(),
                    reason: reason.clone(),
                });
            }
        }
        // Chunks hold messages in log-time order; across chunks too, as
        // one writer wrote them: keep file order, which replay relies on.
        Ok(Self {
            path: path.to_owned(),
            messages,
            truncated,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn messages(&self) -> &[Recorded] {
        &self.messages
    }

    /// Why reading stopped before the file's end, if it did.
    pub fn truncated(&self) -> Option<&str> {
        self.truncated.as_deref()
    }

    /// The fleet of the recording (from its wire keys `aim/<fleet>/...`).
    pub fn fleet(&self) -> Option<&str> {
        self.messages
            .iter()
            .filter(|m| m.wire.is_some() || m.liveliness.is_some())
            .find_map(|m| m.topic.strip_prefix("aim/")?.split('/').next())
    }

    /// What is in the recording.
    pub fn summary(&self) -> Summary {
        let mut s = Summary {
            path: self.path.display().to_string(),
            messages: self.messages.len() as u64,
            fleet: self.fleet().map(str::to_owned),
            truncated: self.truncated.clone(),
            ..Summary::default()
        };
        let keys = s
            .fleet
            .as_deref()
            .and_then(|f| RobotId::new(f).ok())
            .map(FleetKeys::new);
        let (mut first, mut last) = (u64::MAX, 0u64);
        let mut robots = BTreeSet::new();
        let mut scene = crate::scene::FleetScene::default();
        for m in &self.messages {
            first = first.min(m.log_time_ns);
            last = last.max(m.log_time_ns);
            let kind = match (m.wire, m.liveliness) {
                (Some(w), _) => w.full_name().to_owned(),
                (None, Some(_)) => "liveliness".to_owned(),
                (None, None) => m.schema.clone().unwrap_or_else(|| m.encoding.clone()),
            };
            *s.by_type.entry(kind).or_default() += 1;
            if let (Some(k), Some(_)) = (&keys, m.wire) {
                if let Some(r) = k.robot_of_agent_key(&m.topic) {
                    robots.insert(r.to_string());
                }
            }
            match m.wire {
                Some(WireMessage::PlannerStatus) => {
                    if let Ok(st) = pb::PlannerStatus::decode(m.data.as_slice()) {
                        // -1: the planner had no ground truth to measure against.
                        if st.coverage >= 0.0 {
                            s.final_coverage = Some(st.coverage);
                        }
                        s.complete |= st.complete;
                        s.decisions = s.decisions.max(st.decisions);
                        s.missions = s.missions.max(st.mission + 1);
                        s.planner = Some(st.planner);
                    }
                }
                Some(WireMessage::GoalAssignment) => {
                    s.goal_assignments += 1;
                    if let Ok(g) = pb::GoalAssignment::decode(m.data.as_slice()) {
                        s.complete |= g.complete;
                        s.planner.get_or_insert(g.planner);
                    }
                }
                Some(WireMessage::JointMapUpdate) => {
                    let _ = scene.observe(WireMessage::JointMapUpdate, &m.data);
                }
                _ => {}
            }
        }
        if first <= last {
            s.start_ns = first;
            s.duration_s = (last - first) as f64 * 1e-9;
        }
        s.robots = robots.into_iter().collect();
        if let Some(joint) = scene.joint_map() {
            let cell_m2 = joint.geometry().resolution_m.powi(2);
            s.known_free_m2 = Some(joint.count(aim_mapping::CellState::Free) as f64 * cell_m2);
        }
        s
    }
}

/// [`Recording::summary`].
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Summary {
    pub path: String,
    pub fleet: Option<String>,
    pub robots: Vec<String>,
    pub start_ns: u64,
    pub duration_s: f64,
    pub messages: u64,
    /// Messages by type: `aim.v1.*`, `liveliness`, Foxglove schemas.
    pub by_type: BTreeMap<String, u64>,
    pub goal_assignments: u64,
    pub planner: Option<String>,
    /// The last coverage a `PlannerStatus` reported (planners with a
    /// simulation's ground truth only).
    pub final_coverage: Option<f64>,
    /// Free area of the last joint map in the recording, m².
    pub known_free_m2: Option<f64>,
    /// A goal assignment or status said the exploration was complete.
    pub complete: bool,
    pub decisions: u64,
    pub missions: u64,
    pub truncated: Option<String>,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "{}", self.path)?;
        writeln!(f, "  fleet:      {}", self.fleet.as_deref().unwrap_or("?"))?;
        writeln!(
            f,
            "  robots:     {} ({})",
            self.robots.len(),
            self.robots.join(", ")
        )?;
        writeln!(f, "  duration:   {:.1} s", self.duration_s)?;
        writeln!(f, "  messages:   {}", self.messages)?;
        for (k, n) in &self.by_type {
            writeln!(f, "    {n:>9}  {k}")?;
        }
        if let Some(p) = &self.planner {
            writeln!(
                f,
                "  planner:    {p}, {} decisions, {} missions",
                self.decisions, self.missions
            )?;
        }
        if let Some(m2) = self.known_free_m2 {
            writeln!(f, "  joint map:  {m2:.1} m² known free at the end")?;
        }
        match self.final_coverage {
            Some(c) => writeln!(f, "  coverage:   {:.1} % at the end", 100.0 * c)?,
            None => writeln!(
                f,
                "  coverage:   not reported (the planner had no ground truth)"
            )?,
        }
        writeln!(
            f,
            "  complete:   {}",
            if self.complete { "yes" } else { "no" }
        )?;
        if let Some(t) = &self.truncated {
            writeln!(f, "  truncated:  read up to the last complete chunk ({t})")?;
        }
        Ok(())
    }
}

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Playback speed (2.0: twice as fast); `None`: as fast as possible.
    pub speed: Option<f64>,
    /// Leave out what the recorded planner published (goals, joint map,
    /// status, its liveliness token), so a planner started against the
    /// replay takes its place.
    pub without_planner: bool,
}

/// What a replay published.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ReplayReport {
    pub published: u64,
    pub skipped: u64,
    pub liveliness_changes: u64,
    pub wall_s: f64,
    /// Publications the transport refused.
    pub failed: u64,
}

/// How long a replay waits for a subscriber before it starts.
const MATCH_WAIT: Duration = Duration::from_secs(3);

/// Republishes the recording's wire messages on their keys, in order, with
/// their recorded spacing divided by the speed; liveliness tokens are
/// declared and withdrawn as recorded. Stops early when `stop` is set.
pub fn replay(
    rec: &Recording,
    transport: Arc<dyn Transport>,
    opts: &ReplayOptions,
    stop: &AtomicBool,
) -> Result<ReplayReport, ObserveError> {
    let mut report = ReplayReport::default();
    let mut publishers: HashMap<String, Box<dyn Publisher>> = HashMap::new();
    let mut tokens: HashMap<String, Box<dyn Token>> = HashMap::new();
    let t0 = rec.messages.first().map_or(0, |m| m.log_time_ns);
    // Every publisher first, then a moment for subscribers to match, so the
    // first messages of a key are not lost to a publisher declared late.
    for m in &rec.messages {
        if m.wire.is_some() && !publishers.contains_key(&m.topic) {
            if opts.without_planner && m.wire.is_some_and(WireMessage::from_planner) {
                continue;
            }
            publishers.insert(m.topic.clone(), transport.publisher(&m.topic)?);
        }
    }
    let deadline = Instant::now() + MATCH_WAIT;
    while Instant::now() < deadline && !publishers.values().any(|p| p.has_subscribers()) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let started = Instant::now();
    for m in &rec.messages {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let planner_own = match (m.wire, m.liveliness) {
            (Some(w), _) => w.from_planner(),
            (None, Some(_)) => m.topic.ends_with("/alive/planner"),
            (None, None) => {
                report.skipped += 1;
                continue;
            }
        };
        if opts.without_planner && planner_own {
            report.skipped += 1;
            continue;
        }
        if let Some(speed) = opts.speed {
            let due =
                Duration::from_secs_f64(m.log_time_ns.saturating_sub(t0) as f64 * 1e-9 / speed);
            while started.elapsed() < due {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                std::thread::sleep(
                    due.saturating_sub(started.elapsed())
                        .min(Duration::from_millis(50)),
                );
            }
        }
        match m.liveliness {
            Some(true) => {
                if !tokens.contains_key(&m.topic) {
                    tokens.insert(m.topic.clone(), transport.declare_token(&m.topic)?);
                    report.liveliness_changes += 1;
                }
            }
            Some(false) => {
                if tokens.remove(&m.topic).is_some() {
                    report.liveliness_changes += 1;
                }
            }
            None => {
                // Every wire key got its publisher above.
                let Some(p) = publishers.get(&m.topic) else {
                    report.skipped += 1;
                    continue;
                };
                match p.put(&m.data) {
                    Ok(()) => report.published += 1,
                    Err(e) => {
                        report.failed += 1;
                        tracing::warn!(key = m.topic, error = %e, "replay: publication failed");
                    }
                }
            }
        }
    }
    report.wall_s = started.elapsed().as_secs_f64();
    Ok(report)
}
