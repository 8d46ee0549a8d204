use std::path::PathBuf;

use aim_eval::{EvalOptions, MapSet};
use aim_planners::PlannerConfig;
use aim_sim::EnvConfig;
use clap::Args;

/// `aim eval`: planners x map sets x robot counts x episodes.
#[derive(Args)]
pub struct EvalArgs {
    /// Comma-separated planners (default: the classical ones, plus aim and
    /// ncm when their models are shipped). `rollout-<planner>` adds the
    /// rollout teacher on that base planner (classical or learned), a
    /// privileged reference that reads the simulator's ground truth (slow:
    /// many rollouts per decision); `lookahead-<planner>` the same search in
    /// the world the robots imagine from their map (unknown space within 3 m
    /// of known free space free, the rest obstacles), reading nothing
    /// privileged; `peek-<planner>` the same search with the ground truth
    /// revealed within 3 m of known free space (privileged: a diagnostic of
    /// how far past the frontiers a planner must see).
    #[arg(long, value_delimiter = ',')]
    planners: Vec<String>,
    /// A learned planner under a label: `LABEL=PATH.safetensors` (repeatable;
    /// the label can then be listed in --planners).
    #[arg(long = "model")]
    models: Vec<crate::planners::ModelArg>,
    /// Map sets: `procedural:small|medium|large:N` (the worlds seeded from
    /// `--seed`), `procedural:<class>:FROM..TO` (those worlds' shard FROM to
    /// TO - 1), a directory of maps, or a map file; comma-separated or
    /// repeated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "procedural:small:3,procedural:medium:3,procedural:large:3"
    )]
    maps: Vec<String>,
    /// Robot counts, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "3,4,5")]
    robots: Vec<usize>,
    /// Episodes per map and robot count (seeds seed, seed+1, ...).
    #[arg(long, default_value_t = 2)]
    episodes: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Step limit per episode.
    #[arg(long, default_value_t = 3000)]
    max_steps: u64,
    /// The robots drive on as they face whenever that step shortens their
    /// path by at least this fraction of a step, instead of turning to face
    /// the path exactly (0: the strict follower agents use; in [0, 1]).
    #[arg(long, default_value_t = 0.0)]
    forward_progress: f64,
    /// `lookahead-<planner>` rows: unknown space this close to known free
    /// space is imagined free; `peek-<planner>` rows: the ground truth is
    /// revealed this far; `predict-<planner>` rows: the prediction is used
    /// this far, in passes past the predictor's own horizon; metres
    /// (default: the sensor range, 3 m; with `--beyond-m`, the end of the
    /// joined band).
    #[arg(long)]
    imagined_horizon_m: Option<f64>,
    /// Teacher rows (`rollout-`, `lookahead-`, `peek-`, `predict-<planner>`):
    /// frontier clusters each robot tries besides the base proposal, its
    /// nearest reachable ones (default: 5 for `predict-` rows, 3 for the
    /// others).
    #[arg(long)]
    teacher_candidates: Option<usize>,
    /// Teacher rows: rounds of the robot-by-robot search; on a later round
    /// each robot tries its candidates again against the others' kept
    /// choices (default 1).
    #[arg(long)]
    teacher_passes: Option<usize>,
    /// `predict-<planner>` rows: score every trial by its mean over this
    /// many predicted worlds, thresholded at the midpoints of equal strata
    /// of the predictor's free probability (2: 0.25 and 0.75; 3: 1/6, 1/2,
    /// 5/6); the default is one world at the predictor's own threshold.
    #[arg(long)]
    predicted_worlds: Option<usize>,
    /// Teacher rows: what a rollout is scored by: `total` (steps to 95 %
    /// coverage of its world), `remaining` (steps to 95 % of what was
    /// unexplored at the decision), `area` (the area under the uncovered
    /// share of that space, in steps) or `decision-area` (that area counted
    /// in the rollout's decisions). Default: `area` for `predict-` rows,
    /// `total` for the others.
    #[arg(long)]
    rollout_target: Option<aim_eval::RolloutTarget>,
    /// `--rollout-target area` / `decision-area`: the area's k-th term (the
    /// rollout's k-th step / decision) weighs this to the power k - 1, in
    /// (0, 1] (default 1).
    #[arg(long)]
    area_discount: Option<f64>,
    /// Teacher rows: other planners (comma-separated) whose whole
    /// decisions are scored beside the base proposal; the robot-by-robot
    /// search starts from the best of them (default: none).
    #[arg(long, value_delimiter = ',')]
    teacher_starts: Option<Vec<String>>,
    /// Teacher rows: a rollout stops this many steps past the decision,
    /// plus the steps the farthest robot needs to drive to the frontiers it
    /// tries (an `area` target then scores the area so far; the others add
    /// the coverage shortfall times the step limit); default 0, no cap.
    #[arg(long)]
    rollout_steps: Option<u64>,
    /// Teacher rows: a trial replaces the choice kept so far only when it
    /// scores lower by more than this share of the kept score, in [0, 1)
    /// (default 0: any lower score).
    #[arg(long)]
    teacher_margin: Option<f64>,
    /// Teacher rows: in a rollout every robot keeps the scored decision's
    /// frontier (followed as it shifts, within 1.5 m) until it is gone,
    /// and only then takes the base planner's goal.
    #[arg(long)]
    teacher_commit: bool,
    /// Teacher rows: after each round of the robot-by-robot search, every
    /// pair of robots tries exchanging their frontiers, and the best
    /// exchange that scores lower is kept.
    #[arg(long)]
    teacher_swaps: bool,
    /// Teacher rows: a robot's candidates leave out the frontiers the
    /// other robots' goals stand for.
    #[arg(long)]
    teacher_distinct: bool,
    /// Teacher rows: in a rollout a robot the trial moves off the base
    /// planner's proposal keeps its trial frontier until it is gone; the
    /// others are re-decided by the base.
    #[arg(long)]
    teacher_hold: bool,
    /// Teacher rows: a robot keeps its last goal's frontier (while it is
    /// there) against the base planner's proposal when the two score alike;
    /// other trials must score lower.
    #[arg(long)]
    teacher_keep_last: bool,
    /// The occupancy predictor of `predict-<planner>` rows
    /// (`aim predictor train`'s `predictor.safetensors`; default: the one
    /// shipped in the binary, a copy of benchmarks/predictor).
    #[arg(long)]
    predictor: Option<PathBuf>,
    /// Replaces the predictor's own threshold: a cell is predicted free
    /// above this probability.
    #[arg(long)]
    predictor_threshold: Option<f32>,
    /// `predict-<planner>` rows believe the unknown space this far past the
    /// predictor's band as `--beyond-predictor` predicts it, or free
    /// without one (the optimistic imagination past the prediction),
    /// metres; the rows then predict out to the predictor's horizon plus
    /// this, in one pass, unless `--imagined-horizon-m` says otherwise.
    #[arg(long)]
    beyond_m: Option<f64>,
    /// The occupancy predictor past the band (`--beyond-m`): one trained
    /// for a wider band, such as benchmarks/predictor-6m.
    #[arg(long, requires = "beyond_m")]
    beyond_predictor: Option<PathBuf>,
    /// Replaces `--beyond-predictor`'s own threshold (with
    /// `--predicted-worlds` above 1, each world's threshold applies to both
    /// predictors instead).
    #[arg(long, requires = "beyond_predictor")]
    beyond_threshold: Option<f32>,
    #[arg(long, default_value = "aim-eval")]
    out: PathBuf,
    /// Go on with the run in --out: its journal (`episodes.jsonl`, every
    /// finished episode, written as each ends) must be of the same command
    /// line, and only the episodes it lacks are run.
    #[arg(long)]
    resume: bool,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let planners: Vec<String> = if args.planners.is_empty() {
        crate::planners::default_names()
    } else {
        args.planners.clone()
    };
    let factory = crate::planners::factory(&args.models, &planners)?;
    let map_sets = args
        .maps
        .iter()
        .map(|m| MapSet::parse(m))
        .collect::<Result<Vec<_>, _>>()?;
    let env = EnvConfig {
        max_steps: args.max_steps,
        forward_progress: args.forward_progress,
        ..EnvConfig::default()
    };
    env.validate()?;
    if args.beyond_m.is_some() {
        beyond_rows(&planners, args.imagined_horizon_m.is_some())?;
    }
    let predictor = beyond_band(
        crate::planners::predictor(args.predictor.as_deref(), args.predictor_threshold)?,
        &args,
    )?;
    // With a band past the prediction, the rows predict out to its end in
    // one pass unless told otherwise.
    let imagined_horizon_m = args
        .imagined_horizon_m
        .or_else(|| args.beyond_m.and(predictor.as_ref().map(|p| p.horizon_m())));
    let opts = EvalOptions {
        planners: planners.clone(),
        map_sets,
        robots: args.robots.clone(),
        episodes: args.episodes,
        seed: args.seed,
        env,
        planner: PlannerConfig::default(),
        teacher: aim_eval::TeacherOverrides {
            imagined_horizon_m,
            candidates: args.teacher_candidates,
            passes: args.teacher_passes,
            predicted_worlds: args.predicted_worlds,
            target: args.rollout_target,
            area_discount: args.area_discount,
            starts: args.teacher_starts.clone(),
            rollout_steps: args.rollout_steps,
            margin: args.teacher_margin,
            commit: args.teacher_commit.then_some(true),
            swaps: args.teacher_swaps.then_some(true),
            distinct: args.teacher_distinct.then_some(true),
            hold: args.teacher_hold.then_some(true),
            keep_last: args.teacher_keep_last.then_some(true),
        },
        predictor,
    };
    // A row whose base is itself a search (`rollout-predict-coscan`: the
    // clairvoyant search rolling out the deployable one, a step of policy
    // iteration) gets that base here. It searches with its row's own
    // settings (this run's teacher options are the outer row's), this run's
    // environment and predictor.
    let factory = aim_eval::WithSearch::new(factory, opts.env, opts.predictor.clone());
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} eval [{elapsed_precise}] {bar:40} {pos}/{len} episodes (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        // Without a terminal the bar is hidden: log every 10 %.
        if !tty && (done * 10 / total.max(1)) != ((done - 1) * 10 / total.max(1)) {
            eprintln!("eval: {done}/{total} episodes");
        }
    };
    // The journal names the run by its command line without --resume.
    let options = std::env::args()
        .skip(1)
        .filter(|a| a != "--resume")
        .collect::<Vec<_>>()
        .join(" ");
    let journal = if args.resume {
        let j = aim_eval::Journal::resume(&args.out, &options)?;
        eprintln!(
            "eval: resuming {}: {} episodes done",
            args.out.join(aim_eval::journal::JOURNAL_FILE).display(),
            j.len()
        );
        j
    } else {
        aim_eval::Journal::create(&args.out, &options)?
    };
    let aim_eval::Evaluation {
        records,
        pictures,
        skipped,
    } = aim_eval::evaluate_journaled(&opts, &factory, &progress, Some(&journal))?;
    bar.finish_and_clear();
    for s in &skipped {
        match s.robots {
            Some(n) => eprintln!("eval: skipped {} with {n} robots: {}", s.map, s.reason),
            None => eprintln!("eval: skipped {}: {}", s.map, s.reason),
        }
    }
    let provenance = aim_eval::report::Provenance {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        version: env!("CARGO_PKG_VERSION").into(),
        commit: crate::cli::commit(),
        seed: args.seed,
        max_steps: args.max_steps,
    };
    let rows = aim_eval::report::write_all(&args.out, &records, &pictures, &planners, &provenance)?;
    if !skipped.is_empty() {
        let csv = aim_eval::report::skipped_csv(&skipped);
        let path = args.out.join("skipped.csv");
        std::fs::write(&path, csv)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    }
    println!(
        "{} episodes, {} summary rows, {} maps skipped; wrote episodes.csv, summary.json, report.md, coverage.png and {} trajectory pictures to {}",
        records.len(),
        rows.len(),
        skipped.len(),
        pictures.len(),
        args.out.display()
    );
    Ok(())
}

/// The run's predictor, joined past its band to `--beyond-predictor`'s
/// answer (or to free space) when `--beyond-m` is given.
fn beyond_band(
    predictor: Option<std::sync::Arc<dyn aim_sim::OccupancyPredictor>>,
    args: &EvalArgs,
) -> anyhow::Result<Option<std::sync::Arc<dyn aim_sim::OccupancyPredictor>>> {
    let (Some(inner), Some(m)) = (predictor.clone(), args.beyond_m) else {
        return Ok(predictor);
    };
    let joined = match args.beyond_predictor.as_deref() {
        None => aim_sim::BeyondBand::optimistic(inner, m)?,
        Some(path) => {
            // A build without the learned predictor refuses the path itself.
            let outer = crate::planners::predictor(Some(path), args.beyond_threshold)?.ok_or_else(
                || anyhow::anyhow!("--beyond-predictor {}: not loaded", path.display()),
            )?;
            aim_sim::BeyondBand::with_outer(inner, outer, m)?
        }
    };
    Ok(Some(std::sync::Arc::new(joined)))
}

/// `--beyond-m` needs a `predict-<planner>` row to read it, and its default
/// horizon is for those rows alone: beside other search rows (which read
/// the same `--imagined-horizon-m`) the horizon must be given.
fn beyond_rows(planners: &[String], horizon_given: bool) -> anyhow::Result<()> {
    use aim_eval::{RolloutWorld, TeacherConfig, PREDICT_PREFIX};
    let worlds: Vec<(&String, RolloutWorld)> = planners
        .iter()
        .filter_map(|p| Some((p, TeacherConfig::for_row(p)?.world)))
        .collect();
    if !worlds.iter().any(|(_, w)| *w == RolloutWorld::Predicted) {
        anyhow::bail!("--beyond-m: no {PREDICT_PREFIX}<planner> row reads it");
    }
    if let Some((p, _)) = worlds.iter().find(|(_, w)| *w != RolloutWorld::Predicted) {
        if !horizon_given {
            anyhow::bail!(
                "--beyond-m beside {p:?}: give --imagined-horizon-m, which every search row reads \
                 (the default, the prediction's end, is for {PREDICT_PREFIX}<planner> rows alone)"
            );
        }
    }
    Ok(())
}
