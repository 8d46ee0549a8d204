//! The evaluation harness behind `aim eval`: every planner on every map of every
//! map set, for every robot count and episode, on the in-process environment,
//! in parallel; then `episodes.csv`, `summary.json`, `report.md` and plots.

pub mod compare;
pub mod conformance;
pub mod episode;
pub mod error;
pub mod journal;
pub mod mapset;
pub mod report;
pub mod search;
pub mod teacher;

pub use episode::{run_episode, run_episode_with, EpisodeRecord};
pub use error::EvalError;
pub use journal::Journal;
pub use mapset::MapSet;
pub use report::{summarize, SummaryRow};
pub use search::{deployable, SearchPlanner, WithSearch};
pub use teacher::{
    innermost_base, row_base, Advice, RolloutTarget, RolloutTeacher, RolloutWorld, TeacherConfig,
    TeacherOverrides, COMMIT_RADIUS_M, LOOKAHEAD_PREFIX, PEEK_PREFIX, PREDICT_PREFIX,
    TEACHER_PREFIX,
};

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use aim_mapping::render::Canvas;
use aim_planners::{PlannerConfig, PlannerFactory};
use aim_sim::{EnvConfig, World};
use rayon::prelude::*;

/// What `aim eval` runs.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub planners: Vec<String>,
    pub map_sets: Vec<MapSet>,
    pub robots: Vec<usize>,
    pub episodes: usize,
    pub seed: u64,
    pub env: EnvConfig,
    pub planner: PlannerConfig,
    /// Teacher settings over each teacher row's own
    /// ([`TeacherConfig::for_row`]); the default overrides nothing.
    pub teacher: TeacherOverrides,
    /// The map predictor of `predict-<base>` rows.
    pub predictor: Option<Arc<dyn aim_sim::OccupancyPredictor>>,
}

impl Default for EvalOptions {
    /// No planners and no maps; one episode per map with 3 robots, seed 0,
    /// the default environment and planner config, no teacher overrides
    /// and no predictor.
    fn default() -> Self {
        Self {
            planners: Vec::new(),
            map_sets: Vec::new(),
            robots: vec![3],
            episodes: 1,
            seed: 0,
            env: EnvConfig::default(),
            planner: PlannerConfig::default(),
            teacher: TeacherOverrides::default(),
            predictor: None,
        }
    }
}

impl EvalOptions {
    /// The teacher a row names, with these options' teacher settings.
    fn teacher_config(&self, row: &str) -> Option<TeacherConfig> {
        TeacherConfig::for_row(row).map(|t| self.teacher.apply(t))
    }

    /// The teacher a row names, with these options' horizon and predictor
    /// (`None`: a plain planner).
    fn teacher<'f>(
        &self,
        row: &str,
        planner: PlannerConfig,
        factory: &'f dyn PlannerFactory,
    ) -> Option<Result<RolloutTeacher<'f>, EvalError>> {
        let cfg = self.teacher_config(row)?;
        Some((|| {
            let mut t = RolloutTeacher::with_factory(cfg, planner, factory)?;
            if let Some(p) = &self.predictor {
                t = t.with_predictor(Arc::clone(p));
            }
            t.check()?;
            Ok(t)
        })())
    }
}

/// A planner's name and a picture of its first episode.
pub type Picture = (String, Canvas);

/// A map (or one robot count on it) the evaluation could not use, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skipped {
    pub map: String,
    pub robots: Option<usize>,
    pub reason: String,
}

/// What [`evaluate`] produced.
#[derive(Debug, Default)]
pub struct Evaluation {
    /// In job order (deterministic).
    pub records: Vec<EpisodeRecord>,
    /// One per planner that simulated an episode in this run: its first.
    pub pictures: Vec<Picture>,
    /// Maps that did not load, and maps without room for a robot count
    /// (reported, the others run).
    pub skipped: Vec<Skipped>,
}

/// Runs every job in parallel. `progress(done, total)` is called after each
/// episode. A map that cannot be used is skipped and reported, not fatal.
pub fn evaluate(
    opts: &EvalOptions,
    factory: &dyn PlannerFactory,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Evaluation, EvalError> {
    evaluate_journaled(opts, factory, progress, None)
}

/// [`evaluate`] with a [`Journal`]: the episodes it holds are not run again
/// (their records are the journal's, in job order as the others; a
/// planner whose first episode is journaled has no trajectory picture),
/// and every episode run is appended to it as it ends.
pub fn evaluate_journaled(
    opts: &EvalOptions,
    factory: &dyn PlannerFactory,
    progress: &(dyn Fn(usize, usize) + Sync),
    journal: Option<&Journal>,
) -> Result<Evaluation, EvalError> {
    let mut worlds: Vec<Arc<World>> = Vec::new();
    let mut skipped = Vec::new();
    for set in &opts.map_sets {
        for w in set.worlds(opts.seed) {
            match w {
                Ok(w) => worlds.push(w),
                Err((map, e)) => skipped.push(Skipped {
                    map,
                    robots: None,
                    reason: e.to_string(),
                }),
            }
        }
    }
    for p in &opts.planners {
        match opts.teacher(p, opts.planner, factory) {
            Some(teacher) => {
                teacher?;
            }
            None => {
                factory.create(p, opts.planner)?;
            }
        }
    }
    let journaled = |pi: usize, world: &World, robots: usize, seed: u64| {
        let key = (opts.planners[pi].clone(), world.name.clone(), robots, seed);
        journal.and_then(|j| j.done(&key))
    };
    // Each planner's picture is of the first episode this run simulates: the
    // set's first, unless a resumed run finds that one in its journal.
    let mut jobs = Vec::new();
    for pi in 0..opts.planners.len() {
        let mut render = true;
        for w in &worlds {
            for &n in &opts.robots {
                for e in 0..opts.episodes {
                    let seed = opts.seed + e as u64;
                    let simulated = journaled(pi, w, n, seed).is_none();
                    jobs.push((pi, Arc::clone(w), n, seed, render && simulated));
                    render &= !simulated;
                }
            }
        }
    }
    let before = jobs
        .iter()
        .filter(|(pi, w, n, seed, _)| journaled(*pi, w, *n, *seed).is_some())
        .count();
    let done = AtomicUsize::new(before);
    let total = jobs.len();
    if before > 0 {
        progress(before, total);
    }
    let results: Vec<Result<(EpisodeRecord, Option<Canvas>), EvalError>> = jobs
        .into_par_iter()
        .map(|(pi, world, robots, seed, render)| {
            if let Some(r) = journaled(pi, &world, robots, seed) {
                return Ok((r.clone(), None));
            }
            let config = PlannerConfig {
                seed,
                ..opts.planner
            };
            let name = &opts.planners[pi];
            let r = match opts.teacher(name, config, factory) {
                Some(teacher) => {
                    let teacher = teacher?;
                    let mut decide = |env: &aim_sim::ExplorationEnv| teacher.advise(env).decision;
                    run_episode_with(world, robots, seed, name, &mut decide, opts.env, render)
                }
                None => {
                    let mut planner = factory.create(name, config)?;
                    run_episode(world, robots, seed, planner.as_mut(), opts.env, render)
                }
            };
            if let (Ok((rec, _)), Some(j)) = (&r, journal) {
                j.append(rec)?;
            }
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            r
        })
        .collect();
    let mut out = Evaluation {
        skipped,
        ..Evaluation::default()
    };
    for r in results {
        match r {
            Ok((rec, pic)) => {
                if let Some(pic) = pic {
                    out.pictures.push((rec.planner.clone(), pic));
                }
                out.records.push(rec);
            }
            Err(EvalError::Sim(aim_sim::SimError::NoStart { robots, world })) => {
                let s = Skipped {
                    reason: aim_sim::SimError::NoStart {
                        robots,
                        world: world.clone(),
                    }
                    .to_string(),
                    map: world,
                    robots: Some(robots),
                };
                if !out.skipped.contains(&s) {
                    out.skipped.push(s);
                }
            }
            Err(e) => return Err(e),
        }
    }
    Ok(out)
}
