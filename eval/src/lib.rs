//! The evaluation harness behind `aim eval`: every planner on every map of every
//! map set, for every robot count and episode, on the in-process environment,
//! in parallel; then `episodes.csv`, `summary.json`, `report.md` and plots.

pub mod episode;
pub mod error;
pub mod mapset;
pub mod report;
pub mod view;

pub use episode::{run_episode, EpisodeRecord};
pub use error::EvalError;
pub use mapset::MapSet;
pub use report::{summarize, SummaryRow};
pub use view::planner_view;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use aim_mapping::render::Canvas;
use aim_planners::PlannerConfig;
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
}

/// Builds a planner by name (the classical ones; the learned ones register here
/// when they exist).
pub type PlannerFactory<'a> = dyn Fn(&str, PlannerConfig) -> Result<Box<dyn aim_planners::Planner>, aim_planners::PlannerError>
    + Sync
    + 'a;

/// A planner's name and a picture of its first episode.
pub type Picture = (String, Canvas);

/// Runs every job in parallel. `progress(done, total)` is called after each
/// episode. Returns the records in job order (deterministic) and one picture per
/// planner (its first episode).
pub fn evaluate(
    opts: &EvalOptions,
    factory: &PlannerFactory<'_>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<(Vec<EpisodeRecord>, Vec<Picture>), EvalError> {
    let mut worlds: Vec<Arc<World>> = Vec::new();
    for set in &opts.map_sets {
        worlds.extend(set.worlds(opts.seed)?);
    }
    for p in &opts.planners {
        factory(p, opts.planner)?;
    }
    let mut jobs = Vec::new();
    for pi in 0..opts.planners.len() {
        let mut first = true;
        for w in &worlds {
            for &n in &opts.robots {
                for e in 0..opts.episodes {
                    jobs.push((pi, Arc::clone(w), n, opts.seed + e as u64, first));
                    first = false;
                }
            }
        }
    }
    let done = AtomicUsize::new(0);
    let total = jobs.len();
    let results: Vec<Result<(EpisodeRecord, Option<Canvas>), EvalError>> = jobs
        .into_par_iter()
        .map(|(pi, world, robots, seed, render)| {
            let mut planner = factory(
                &opts.planners[pi],
                PlannerConfig {
                    seed,
                    ..opts.planner
                },
            )?;
            let r = run_episode(world, robots, seed, planner.as_mut(), opts.env, render);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            r
        })
        .collect();
    let mut records = Vec::with_capacity(results.len());
    let mut pictures = Vec::new();
    for r in results {
        let (rec, pic) = r?;
        if let Some(pic) = pic {
            pictures.push((rec.planner.clone(), pic));
        }
        records.push(rec);
    }
    Ok((records, pictures))
}
