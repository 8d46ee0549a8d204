//! The evaluation journal: a stopped run resumes with only the episodes it
//! lacks, and ends with the records an uninterrupted run has.

use std::sync::atomic::{AtomicUsize, Ordering};

use aim_eval::journal::JOURNAL_FILE;
use aim_eval::{evaluate, evaluate_journaled, EvalOptions, Journal, MapSet};
use aim_planners::{Planner, PlannerConfig, PlannerError, PlannerFactory};
use aim_sim::EnvConfig;

fn opts() -> EvalOptions {
    EvalOptions {
        planners: vec!["nearest".into(), "coscan".into()],
        map_sets: vec![MapSet::parse("procedural:small:2").expect("valid")],
        robots: vec![3],
        episodes: 1,
        seed: 3,
        env: EnvConfig {
            max_steps: 400,
            ..EnvConfig::default()
        },
        planner: PlannerConfig::default(),
        ..EvalOptions::default()
    }
}

/// The classical planners, counting how many it makes.
struct Counting(AtomicUsize);

impl PlannerFactory for Counting {
    fn create(&self, name: &str, cfg: PlannerConfig) -> Result<Box<dyn Planner>, PlannerError> {
        self.0.fetch_add(1, Ordering::Relaxed);
        aim_planners::Classical.create(name, cfg)
    }

    fn names(&self) -> Vec<String> {
        aim_planners::Classical.names()
    }
}

/// Everything of a record but its wall-clock latencies.
fn rows(records: &[aim_eval::EpisodeRecord]) -> Vec<String> {
    records
        .iter()
        .map(|r| {
            format!(
                "{} {} {} {} {} {:?} {:?} {:.6} {:?}",
                r.planner,
                r.map,
                r.robots,
                r.seed,
                r.steps,
                r.t90,
                r.t95,
                r.coverage,
                r.coverage_curve
            )
        })
        .collect()
}

#[test]
fn a_stopped_evaluation_resumes_with_the_episodes_it_lacks() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = opts();
    let whole = rows(
        &evaluate(&o, &aim_planners::Classical, &|_, _| {})
            .expect("eval")
            .records,
    );
    assert_eq!(whole.len(), 4);

    // A journaled run writes a header and one line per episode.
    let journal = Journal::create(dir.path(), "run A").expect("journal");
    let first =
        evaluate_journaled(&o, &aim_planners::Classical, &|_, _| {}, Some(&journal)).expect("eval");
    assert_eq!(rows(&first.records), whole);
    drop(journal);
    let path = dir.path().join(JOURNAL_FILE);
    let text = std::fs::read_to_string(&path).expect("journal");
    assert_eq!(text.lines().count(), 1 + 4);

    // Resumed with every episode done: no planner is made but the one
    // checked up front per planner, and the records are the same.
    let journal = Journal::resume(dir.path(), "run A").expect("resume");
    assert_eq!(journal.len(), 4);
    let made = Counting(AtomicUsize::new(0));
    let seen = AtomicUsize::new(0);
    let again = evaluate_journaled(
        &o,
        &made,
        &|done, total| {
            assert_eq!(total, 4);
            seen.store(done, Ordering::Relaxed);
        },
        Some(&journal),
    )
    .expect("eval");
    assert_eq!(rows(&again.records), whole);
    assert_eq!(
        made.0.load(Ordering::Relaxed),
        2,
        "only the up-front checks"
    );
    assert_eq!(seen.load(Ordering::Relaxed), 4);
    assert!(
        again.pictures.is_empty(),
        "journaled episodes are not redrawn"
    );
    drop(journal);

    // A run stopped while writing: the journal lost its last episode and
    // half of another line. Resuming drops the cut line and runs the two
    // episodes the journal lacks.
    let lines: Vec<&str> = text.lines().collect();
    let cut = format!(
        "{}\n{}\n{}\n{}",
        lines[0],
        lines[1],
        lines[2],
        &lines[3][..lines[3].len() / 2]
    );
    std::fs::write(&path, cut).expect("cut the journal");
    let journal = Journal::resume(dir.path(), "run A").expect("resume");
    assert_eq!(journal.len(), 2);
    let made = Counting(AtomicUsize::new(0));
    let resumed = evaluate_journaled(&o, &made, &|_, _| {}, Some(&journal)).expect("eval");
    assert_eq!(rows(&resumed.records), whole);
    assert_eq!(made.0.load(Ordering::Relaxed), 2 + 2);
    drop(journal);
    let text = std::fs::read_to_string(&path).expect("journal");
    assert_eq!(text.lines().count(), 1 + 4, "the journal is whole again");

    // A journal of other options, or none, is refused with the reason.
    let e = Journal::resume(dir.path(), "run B")
        .err()
        .expect("other options");
    assert!(e.to_string().contains("other options"), "{e}");
    let empty = tempfile::tempdir().expect("tempdir");
    assert!(Journal::resume(empty.path(), "run A").is_err());
}

/// A resumed run draws each planner's first episode that it simulates, even
/// when the set's first episode of every planner is in the journal.
#[test]
fn a_resumed_evaluation_draws_the_first_episode_it_runs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = opts();
    let journal = Journal::create(dir.path(), "run A").expect("journal");
    let whole =
        evaluate_journaled(&o, &aim_planners::Classical, &|_, _| {}, Some(&journal)).expect("eval");
    assert_eq!(whole.pictures.len(), 2, "one per planner");
    drop(journal);
    // Keep only each planner's first episode (world 3 of worlds 3 and 4).
    let path = dir.path().join(JOURNAL_FILE);
    let text = std::fs::read_to_string(&path).expect("journal");
    let mut kept: Vec<&str> = text.lines().take(1).collect();
    kept.extend(text.lines().skip(1).filter(|l| {
        let v: serde_json::Value = serde_json::from_str(l).expect("a record");
        v["map"] == "procedural-small-3"
    }));
    assert_eq!(kept.len(), 1 + 2);
    std::fs::write(&path, kept.join("\n") + "\n").expect("rewrite the journal");

    let journal = Journal::resume(dir.path(), "run A").expect("resume");
    let resumed =
        evaluate_journaled(&o, &aim_planners::Classical, &|_, _| {}, Some(&journal)).expect("eval");
    assert_eq!(rows(&resumed.records), rows(&whole.records));
    let mut drawn: Vec<&str> = resumed.pictures.iter().map(|(p, _)| p.as_str()).collect();
    drawn.sort();
    assert_eq!(drawn, ["coscan", "nearest"], "each planner ran world 4");
}
