//! The journal of a long evaluation: every finished episode is appended to
//! `episodes.jsonl` as it ends (its record with its coverage curve and
//! decision times), so a run that is stopped loses only the episodes in
//! flight, and `aim eval --resume` runs only the episodes the journal lacks.
//! The first line names the run's options; a journal of other options is
//! refused, not mixed in.

use std::collections::HashMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::{EpisodeRecord, EvalError};

/// The journal's file name in an evaluation's output directory.
pub const JOURNAL_FILE: &str = "episodes.jsonl";
const FORMAT: &str = "aim-eval-journal/1";

/// An episode: planner, map, robots, seed.
pub type EpisodeKey = (String, String, usize, u64);

#[derive(Serialize, Deserialize)]
struct Header {
    format: String,
    options: String,
}

/// A journal line: the record with the parts `episodes.csv` leaves out.
#[derive(Serialize, Deserialize)]
struct Entry {
    #[serde(flatten)]
    record: EpisodeRecord,
    decision_ms: Vec<f64>,
    coverage_curve: Vec<f64>,
}

pub struct Journal {
    path: PathBuf,
    file: Mutex<std::fs::File>,
    done: HashMap<EpisodeKey, EpisodeRecord>,
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> EvalError {
    EvalError::Write {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

fn line<T: Serialize>(path: &Path, value: &T) -> Result<String, EvalError> {
    let mut s = serde_json::to_string(value).map_err(|e| write_err(path, e))?;
    s.push('\n');
    Ok(s)
}

impl Journal {
    /// A new journal at `dir/episodes.jsonl` for a run of `options` (an
    /// existing one is replaced).
    pub fn create(dir: &Path, options: &str) -> Result<Self, EvalError> {
        Self::start(dir, options, Vec::new(), HashMap::new())
    }

    /// The journal at `dir/episodes.jsonl`, to go on with: its episodes are
    /// done. Refused when it is missing, unreadable, or of other `options`.
    /// A last line cut short (the run was stopped while writing it) is
    /// dropped.
    pub fn resume(dir: &Path, options: &str) -> Result<Self, EvalError> {
        let path = dir.join(JOURNAL_FILE);
        let fail = |reason: String| EvalError::Resume {
            path: path.display().to_string(),
            reason,
        };
        let file = std::fs::File::open(&path).map_err(|e| fail(e.to_string()))?;
        let lines: Vec<String> = std::io::BufReader::new(file)
            .lines()
            .collect::<Result<_, _>>()
            .map_err(|e| fail(e.to_string()))?;
        let Some((first, rest)) = lines.split_first() else {
            return Err(fail("the journal is empty".into()));
        };
        let header: Header =
            serde_json::from_str(first).map_err(|e| fail(format!("line 1: {e}")))?;
        if header.format != FORMAT {
            return Err(fail(format!(
                "format {:?}, this build reads {FORMAT:?}",
                header.format
            )));
        }
        if header.options != options {
            return Err(fail(format!(
                "it is a run of other options (theirs: {}; these: {options}); \
                 rerun without --resume or with the same options",
                header.options
            )));
        }
        let mut done = HashMap::new();
        let mut kept = Vec::with_capacity(rest.len());
        for (i, l) in rest.iter().enumerate() {
            match serde_json::from_str::<Entry>(l) {
                Ok(e) => {
                    let mut r = e.record;
                    r.decision_ms = e.decision_ms;
                    r.coverage_curve = e.coverage_curve;
                    done.insert(key_of(&r), r);
                    kept.push(l.clone());
                }
                Err(_) if i + 1 == rest.len() => {} // cut short by a stop
                Err(e) => return Err(fail(format!("line {}: {e}", i + 2))),
            }
        }
        Self::start(dir, options, kept, done)
    }

    /// Writes the header and `kept` lines afresh (through a temporary file
    /// and a rename) and opens the journal for appending.
    fn start(
        dir: &Path,
        options: &str,
        kept: Vec<String>,
        done: HashMap<EpisodeKey, EpisodeRecord>,
    ) -> Result<Self, EvalError> {
        std::fs::create_dir_all(dir).map_err(|e| write_err(dir, e))?;
        let path = dir.join(JOURNAL_FILE);
        let tmp = path.with_extension("jsonl.tmp");
        let mut text = line(
            &path,
            &Header {
                format: FORMAT.into(),
                options: options.into(),
            },
        )?;
        for l in kept {
            text.push_str(&l);
            text.push('\n');
        }
        std::fs::write(&tmp, text).map_err(|e| write_err(&tmp, e))?;
        std::fs::rename(&tmp, &path).map_err(|e| write_err(&path, e))?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(|e| write_err(&path, e))?;
        Ok(Self {
            path,
            file: Mutex::new(file),
            done,
        })
    }

    /// The journaled record of an episode, if it is done.
    pub fn done(&self, key: &EpisodeKey) -> Option<&EpisodeRecord> {
        self.done.get(key)
    }

    /// How many episodes the journal holds from before.
    pub fn len(&self) -> usize {
        self.done.len()
    }

    pub fn is_empty(&self) -> bool {
        self.done.is_empty()
    }

    /// Appends a finished episode (one write of one line).
    pub fn append(&self, record: &EpisodeRecord) -> Result<(), EvalError> {
        let text = line(
            &self.path,
            &Entry {
                record: record.clone(),
                decision_ms: record.decision_ms.clone(),
                coverage_curve: record.coverage_curve.clone(),
            },
        )?;
        let mut f = self
            .file
            .lock()
            .map_err(|_| write_err(&self.path, "journal lock poisoned"))?;
        f.write_all(text.as_bytes())
            .and_then(|_| f.flush())
            .map_err(|e| write_err(&self.path, e))
    }
}

/// The key of a record's episode.
pub fn key_of(r: &EpisodeRecord) -> EpisodeKey {
    (r.planner.clone(), r.map.clone(), r.robots, r.seed)
}
