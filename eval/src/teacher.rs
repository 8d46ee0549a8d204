//! The rollout teacher: multi-agent rollout (Bertsekas, 2021) with a base
//! planner as the base policy.
//!
//! At a decision the base planner proposes one goal per robot. Then robot by
//! robot, each tries its `candidates` nearest reachable frontier clusters
//! while the robots before it keep what they chose and the robots after it
//! keep the base proposal; every trial is scored by simulating it on a clone
//! of the environment and letting the base planner drive from there to 95 %
//! coverage. A robot keeps the candidate with the fewest steps, the base
//! proposal on ties, so the teacher is never worse than its base policy on the
//! simulated continuation.
//!
//! Where the simulation runs is [`RolloutWorld`]: the simulator's ground
//! truth (clairvoyant: a training aid and a privileged reference row, never a
//! planner to deploy), the world the robots imagine from their joint map
//! (unknown space near known free space free): the same search on the
//! planners' own information, so its choices are a function of what a
//! learner sees; or the joint map with the truth revealed near known free
//! space (privileged: a diagnostic of how far past the frontiers the search
//! must see); or the joint map with that space as a map predictor predicts
//! it from the joint map (nothing privileged).
//!
//! The base is any planner a [`PlannerFactory`] makes: a classical one by
//! default, or a learned one (rolling out the learner itself is one step of
//! approximate policy iteration). A base that is a `rollout-<planner>` row
//! is that search on the world each rollout runs in, which it reads as its
//! truth: `rollout-rollout-coscan` is policy iteration on the ground truth,
//! and `predict-rollout-coscan` searches again at every decision inside its
//! predicted worlds, reading nothing privileged.

use aim_mapping::WorldPoint;
use aim_planners::{Decision, Planner, PlannerConfig, PlannerError, PlannerFactory, PlannerView};
use rayon::prelude::*;
use std::sync::Arc;

use aim_sim::{ExplorationEnv, OccupancyPredictor};
use serde::{Deserialize, Serialize};

/// Coverage at which a rollout ends (the T95 metric).
pub const ROLLOUT_TARGET_COVERAGE: f64 = 0.95;

/// Where the teacher's rollouts run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RolloutWorld {
    /// The simulator's ground truth (clairvoyant; `aim eval` row
    /// `rollout-<base>`).
    #[default]
    Truth,
    /// The joint map with unknown space near the frontiers free
    /// ([`ExplorationEnv::imagined`]; row `lookahead-<base>`).
    Imagined,
    /// The joint map with the ground truth revealed near the frontiers
    /// ([`ExplorationEnv::peeked`]; row `peek-<base>`): privileged, a
    /// diagnostic of how far past the frontiers the search must see.
    Peeked,
    /// The joint map with the unknown space near the frontiers as a map
    /// predictor predicts it ([`ExplorationEnv::predicted`]; row
    /// `predict-<base>`): nothing privileged, so a planner to deploy. The
    /// predictor is given with [`RolloutTeacher::with_predictor`].
    Predicted,
}

impl RolloutWorld {
    /// What a rollout in this world is scored by unless the config says:
    /// [`RolloutTarget::Area`] in a predicted world, [`RolloutTarget::Total`]
    /// elsewhere. A predicted world ends at the band, so 95 % of it is the
    /// known space plus a share of the band that shrinks as the known space
    /// grows; the area under the uncovered share of the band is the search's
    /// fastest measured target there (session 18, BENCHMARKS "What a
    /// rollout is scored by"). The truth keeps the T95 metric itself;
    /// the imagined and peeked worlds were not measured with the area
    /// in steps, so they keep the target they were measured with.
    pub fn default_target(self) -> RolloutTarget {
        match self {
            RolloutWorld::Predicted => RolloutTarget::Area,
            RolloutWorld::Truth | RolloutWorld::Imagined | RolloutWorld::Peeked => {
                RolloutTarget::Total
            }
        }
    }

    /// How many frontier clusters each robot of a row in this world tries
    /// besides the base proposal ([`TeacherConfig::for_row`]): 5 in a
    /// predicted world, 3 elsewhere. Five against three is 5.4 % faster on
    /// the 90 procedural episodes and 5.6 % on the dungeon test maps, and
    /// seven are not faster than five (session 21, BENCHMARKS "What the
    /// search reads from a prediction, and five candidates per robot");
    /// the other worlds were measured with three, so they keep it.
    pub fn default_candidates(self) -> usize {
        match self {
            RolloutWorld::Predicted => 5,
            RolloutWorld::Truth | RolloutWorld::Imagined | RolloutWorld::Peeked => 3,
        }
    }
}

/// What a rollout is scored by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RolloutTarget {
    /// Steps until the rollout's world is 95 % covered (the T95 metric; in
    /// a world built from the joint map, 95 % of the known space plus the
    /// band, which the known space alone may nearly reach).
    Total,
    /// Steps until 95 % of what was unexplored at the decision is covered:
    /// the same 95 % of the band whether the known space is small or large.
    Remaining,
    /// The area under the rollout's uncovered share of that same remaining
    /// space, in steps (each step adds the share still uncovered after it),
    /// until it is 95 % covered: a trial that covers most of the band early
    /// beats one that covers it late, even when both finish together.
    Area,
    /// [`RolloutTarget::Area`] counted in the rollout's decisions, not its
    /// steps: each decision adds the share still uncovered after its
    /// planning horizon, however many steps the horizon took.
    DecisionArea,
}

impl std::str::FromStr for RolloutTarget {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "total" => Ok(Self::Total),
            "remaining" => Ok(Self::Remaining),
            "area" => Ok(Self::Area),
            "decision-area" => Ok(Self::DecisionArea),
            other => Err(format!(
                "unknown rollout target {other:?} (total, remaining, area or decision-area)"
            )),
        }
    }
}

/// `aim eval` rows of the teacher: `rollout-<base>` on the ground truth.
pub const TEACHER_PREFIX: &str = "rollout-";
/// `lookahead-<base>`: the teacher in the imagined world.
pub const LOOKAHEAD_PREFIX: &str = "lookahead-";
/// `peek-<base>`: the teacher in the world revealed near the frontiers.
pub const PEEK_PREFIX: &str = "peek-";
/// `predict-<base>`: the teacher in the world a map predictor predicts.
pub const PREDICT_PREFIX: &str = "predict-";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TeacherConfig {
    /// The base policy (a classical planner's name).
    pub base: String,
    /// Frontier clusters each robot tries besides the base proposal (its
    /// nearest reachable ones). 3 by default; a row's teacher takes its
    /// world's count ([`RolloutWorld::default_candidates`]).
    pub candidates: usize,
    /// A rollout stops after this many steps past the decision (0: run to
    /// the episode's step limit); an area target then scores the area so
    /// far, the others add the coverage shortfall times the step limit. A
    /// search lengthens its rollouts' cap by the drive to the frontiers
    /// its robots try ([`RolloutTeacher::search_rollout_steps`]).
    pub rollout_steps: u64,
    /// Where the rollouts run.
    pub world: RolloutWorld,
    /// [`RolloutWorld::Imagined`]: unknown space this close to known free
    /// space (in 4-connected steps through unknown space) is imagined free,
    /// the rest obstacles, metres (the default is the simulated sensor's
    /// range); [`RolloutWorld::Peeked`]: the ground truth is revealed this
    /// far; [`RolloutWorld::Predicted`]: the prediction is used this far
    /// (in passes past the predictor's own horizon, each predicting from
    /// the map the last one fixed).
    pub imagined_horizon_m: f64,
    /// [`RolloutWorld::Predicted`]: every trial is scored by its mean over
    /// this many predicted worlds, thresholded at the midpoints of equal
    /// strata of the free probability ([`aim_sim::world_thresholds`]); 1 is
    /// one world at the predictor's own threshold.
    pub predicted_worlds: usize,
    /// Rounds of the robot-by-robot search: on a later one each robot
    /// tries its candidates again against the others' kept choices (a round
    /// that changes nothing ends the search). The advice's per-robot scores
    /// are the last round's.
    pub passes: usize,
    /// What each rollout is scored by (`None`: the world's own,
    /// [`RolloutWorld::default_target`]).
    pub target: Option<RolloutTarget>,
    /// [`RolloutTarget::Area`] / [`RolloutTarget::DecisionArea`]: the
    /// area's k-th term (the rollout's k-th step / decision) weighs
    /// `area_discount^(k-1)`, in (0, 1] (1: every term alike).
    pub area_discount: f64,
    /// Other planners (names the factory knows, as `base`) whose whole
    /// decisions are scored beside the base proposal before the
    /// robot-by-robot search, which then starts from the best of them (the
    /// base proposal on ties). Empty: the search starts from the base.
    pub starts: Vec<String>,
    /// A trial replaces the choice kept so far only when it scores below
    /// it by more than this share of the kept score, in [0, 1) (0: any
    /// strictly lower score): a guard against keeping a trial whose lead
    /// is within the prediction's error.
    pub margin: f64,
    /// In a rollout, every robot keeps the scored decision's frontier (the
    /// cluster nearest its goal, within [`COMMIT_RADIUS_M`], followed as
    /// it shifts) until no cluster it can reach is left there; only then
    /// does the base planner's goal take over. Off: the base planner
    /// re-decides every robot after the first horizon, so a trial is one
    /// horizon of its goal.
    pub commit: bool,
    /// After each round of the robot-by-robot search, every pair of robots
    /// that both have a frontier goal tries exchanging the two (a joint
    /// trial: one robot's deviation alone cannot make it); the best
    /// exchange that beats the kept decision is kept.
    pub swaps: bool,
    /// A robot's candidates leave out the clusters other robots' kept
    /// goals stand for, so its `candidates` reach further when the fleet
    /// is crowded (a trial onto another robot's frontier is mostly a
    /// duplicate the base planner splits again).
    pub distinct: bool,
    /// In a rollout, a robot the scored decision moves off the base
    /// planner's proposal keeps its trial frontier as [`TeacherConfig::commit`]
    /// keeps every robot's (until it is gone); the robots on the base's
    /// proposal are re-decided by the base after the first horizon. Off: a
    /// trial is one planning horizon of its goal.
    pub hold: bool,
    /// A robot whose last goal's frontier is still there (the cluster it
    /// can reach nearest the previous decision's goal, within
    /// [`COMMIT_RADIUS_M`]) keeps it against the base proposal on a tie:
    /// the search first tries it, takes it unless it scores worse, and
    /// other trials must then beat it. Off: ties go to the base proposal,
    /// and CoScan, whose k-means is seeded by the step, sends a robot whose
    /// trials all tie (frontiers it cannot observe before a capped
    /// rollout's end) a different way each decision.
    pub keep_last: bool,
}

/// [`TeacherConfig::commit`]: a robot's frontier is still there while a
/// cluster it can reach has its centre this close to where the robot's
/// goal was, metres.
pub const COMMIT_RADIUS_M: f64 = 1.5;

impl Default for TeacherConfig {
    fn default() -> Self {
        Self {
            base: "coscan".into(),
            candidates: 3,
            rollout_steps: 0,
            world: RolloutWorld::Truth,
            imagined_horizon_m: aim_sim::sensor::SensorConfig::default().range_m,
            predicted_worlds: 1,
            passes: 1,
            target: None,
            area_discount: 1.0,
            starts: Vec::new(),
            margin: 0.0,
            commit: false,
            swaps: false,
            distinct: false,
            hold: false,
            keep_last: false,
        }
    }
}

/// Teacher settings given for a whole evaluation (`aim eval`'s teacher
/// options), over each row's own [`TeacherConfig`]; `None` keeps the row's.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TeacherOverrides {
    pub imagined_horizon_m: Option<f64>,
    pub candidates: Option<usize>,
    pub predicted_worlds: Option<usize>,
    pub target: Option<RolloutTarget>,
    pub passes: Option<usize>,
    pub area_discount: Option<f64>,
    pub starts: Option<Vec<String>>,
    pub rollout_steps: Option<u64>,
    pub margin: Option<f64>,
    pub commit: Option<bool>,
    pub swaps: Option<bool>,
    pub distinct: Option<bool>,
    pub hold: Option<bool>,
    pub keep_last: Option<bool>,
}

impl TeacherOverrides {
    /// `row` with these settings where they are given.
    pub fn apply(&self, row: TeacherConfig) -> TeacherConfig {
        TeacherConfig {
            imagined_horizon_m: self.imagined_horizon_m.unwrap_or(row.imagined_horizon_m),
            candidates: self.candidates.unwrap_or(row.candidates),
            predicted_worlds: self.predicted_worlds.unwrap_or(row.predicted_worlds),
            target: self.target.or(row.target),
            passes: self.passes.unwrap_or(row.passes),
            area_discount: self.area_discount.unwrap_or(row.area_discount),
            rollout_steps: self.rollout_steps.unwrap_or(row.rollout_steps),
            margin: self.margin.unwrap_or(row.margin),
            commit: self.commit.unwrap_or(row.commit),
            swaps: self.swaps.unwrap_or(row.swaps),
            distinct: self.distinct.unwrap_or(row.distinct),
            hold: self.hold.unwrap_or(row.hold),
            keep_last: self.keep_last.unwrap_or(row.keep_last),
            starts: match &self.starts {
                Some(starts) => starts.clone(),
                None => row.starts,
            },
            base: row.base,
            world: row.world,
        }
    }
}

impl TeacherConfig {
    /// The default teacher on `base`.
    pub fn on(base: &str) -> Self {
        Self {
            base: base.to_owned(),
            ..Self::default()
        }
    }

    /// What each rollout is scored by: the config's target, or its world's
    /// default.
    pub fn target(&self) -> RolloutTarget {
        self.target.unwrap_or(self.world.default_target())
    }

    /// The teacher an `aim eval` row names (`rollout-<base>`,
    /// `lookahead-<base>`, `peek-<base>`, `predict-<base>`), or `None` for a
    /// plain planner: the default teacher in that world on that base, with
    /// the world's [`RolloutWorld::default_candidates`]. Every search a
    /// row name stands for starts here: `aim eval` rows, the planner
    /// service's `[planner] planner` and a network's `residual_base`.
    pub fn for_row(name: &str) -> Option<Self> {
        let (world, base) = row_world(name)?;
        Some(Self {
            world,
            candidates: world.default_candidates(),
            ..Self::on(base)
        })
    }
}

/// Where a teacher row's rollouts run, and its base planner.
fn row_world(name: &str) -> Option<(RolloutWorld, &str)> {
    [
        (TEACHER_PREFIX, RolloutWorld::Truth),
        (LOOKAHEAD_PREFIX, RolloutWorld::Imagined),
        (PEEK_PREFIX, RolloutWorld::Peeked),
        (PREDICT_PREFIX, RolloutWorld::Predicted),
    ]
    .into_iter()
    .find_map(|(prefix, world)| Some((world, name.strip_prefix(prefix)?)))
}

/// The base planner of a teacher row (`rollout-<base>`, `lookahead-<base>`,
/// `peek-<base>`, `predict-<base>`).
pub fn row_base(name: &str) -> Option<&str> {
    row_world(name).map(|(_, base)| base)
}

/// The planner at the bottom of a row whose base may itself be a search
/// (`rollout-predict-coscan` is the clairvoyant search rolling out the
/// `predict-coscan` search: `coscan`); a plain planner's name is its own.
pub fn innermost_base(mut name: &str) -> &str {
    while let Some(base) = row_base(name) {
        name = base;
    }
    name
}

/// One robot's tried goals and their rollout scores.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotAdvice {
    /// `(cluster index in the view, rollout score)` per candidate, the base
    /// proposal included (steps to 95 % coverage, or the area of the
    /// config's [`RolloutTarget`]); lower is better.
    pub scores: Vec<(usize, f64)>,
    /// The kept cluster (`None`: the robot holds). After an exchange
    /// ([`TeacherConfig::swaps`]) it is the kept decision's, which need
    /// not be among `scores`.
    pub chosen: Option<usize>,
    /// The base planner's proposal for this robot (`None`: it held).
    pub proposal: Option<usize>,
}

/// What the teacher decided at one state.
#[derive(Debug, Clone)]
pub struct Advice {
    pub decision: Decision,
    pub robots: Vec<RobotAdvice>,
    /// Score of the base proposal and of the kept decision.
    pub base_score: f64,
    pub score: f64,
    pub rollouts: usize,
}

pub struct RolloutTeacher<'f> {
    cfg: TeacherConfig,
    planner: PlannerConfig,
    factory: &'f dyn PlannerFactory,
    predictor: Option<Arc<dyn OccupancyPredictor>>,
    /// The search that is the base, when `cfg.base` is a `rollout-` row: it
    /// decides on the world a rollout runs in, with its row's own settings.
    inner: Option<Box<RolloutTeacher<'f>>>,
}

/// What decides a rollout's later decisions.
enum Driver<'t, 'f> {
    /// A planner, on the rollout's view.
    Planner(Box<dyn Planner>),
    /// A search on the rollout's own world.
    Search(&'t RolloutTeacher<'f>),
}

impl Driver<'_, '_> {
    fn decide(&mut self, world: &ExplorationEnv, view: &PlannerView<'_>) -> Decision {
        match self {
            Driver::Planner(p) => p.decide(view),
            Driver::Search(t) => t.search(view, world).decision,
        }
    }
}

impl RolloutTeacher<'static> {
    /// The teacher on a classical base planner.
    pub fn new(cfg: TeacherConfig, planner: PlannerConfig) -> Result<Self, PlannerError> {
        RolloutTeacher::with_factory(cfg, planner, &aim_planners::Classical)
    }
}

impl<'f> RolloutTeacher<'f> {
    /// The teacher on the base planner `cfg.base` as `factory` makes it.
    pub fn with_factory(
        cfg: TeacherConfig,
        planner: PlannerConfig,
        factory: &'f dyn PlannerFactory,
    ) -> Result<Self, PlannerError> {
        // Fail on an unknown base or start or a bad horizon now, not inside
        // a rollout.
        let inner = match row_world(&cfg.base) {
            Some((RolloutWorld::Truth, _)) => {
                let row = TeacherConfig::for_row(&cfg.base).expect("row_world read it as a row");
                Some(Box::new(RolloutTeacher::with_factory(
                    row, planner, factory,
                )?))
            }
            _ => {
                factory.create(&cfg.base, planner)?;
                None
            }
        };
        for start in &cfg.starts {
            factory.create(start, planner)?;
        }
        aim_sim::check_imagined_horizon(cfg.imagined_horizon_m).map_err(|e| {
            PlannerError::Failed {
                planner: "rollout teacher",
                reason: format!("imagined_horizon_m: {e}"),
            }
        })?;
        if !(cfg.area_discount > 0.0 && cfg.area_discount <= 1.0) {
            return Err(PlannerError::Failed {
                planner: "rollout teacher",
                reason: format!("area_discount {} must be in (0, 1]", cfg.area_discount),
            });
        }
        if !(cfg.margin >= 0.0 && cfg.margin < 1.0) {
            return Err(PlannerError::Failed {
                planner: "rollout teacher",
                reason: format!("margin {} must be in [0, 1)", cfg.margin),
            });
        }
        if cfg.passes == 0 {
            return Err(PlannerError::Failed {
                planner: "rollout teacher",
                reason: "passes is 0: the search needs at least one round".into(),
            });
        }
        if cfg.predicted_worlds == 0 {
            return Err(PlannerError::Failed {
                planner: "rollout teacher",
                reason: "predicted_worlds is 0: a trial needs at least one world to be scored in"
                    .into(),
            });
        }
        Ok(Self {
            cfg,
            planner,
            factory,
            predictor: None,
            inner,
        })
    }

    /// The map predictor of [`RolloutWorld::Predicted`] (required there:
    /// [`RolloutTeacher::check`] says so).
    pub fn with_predictor(mut self, predictor: Arc<dyn OccupancyPredictor>) -> Self {
        self.inner = self
            .inner
            .map(|inner| Box::new(inner.with_predictor(Arc::clone(&predictor))));
        self.predictor = Some(predictor);
        self
    }

    /// Whether the teacher has what its world needs: for
    /// [`RolloutWorld::Predicted`] a predictor that reads the simulator's
    /// grids and predicts at least as far as the teacher's horizon (so a
    /// prediction cannot fail or fall short inside [`RolloutTeacher::advise`]).
    pub fn check(&self) -> Result<(), PlannerError> {
        if self.cfg.world != RolloutWorld::Predicted {
            return Ok(());
        }
        let fail = |reason: String| {
            Err(PlannerError::Failed {
                planner: "rollout teacher",
                reason,
            })
        };
        let Some(p) = &self.predictor else {
            return fail(format!(
                "a {PREDICT_PREFIX}{} search needs a map predictor (aim eval / aim demo --predictor FILE, [planner] predictor of aim planner)",
                self.cfg.base
            ));
        };
        let grid_m = aim_sim::world::WORLD_RESOLUTION_M;
        if (p.resolution_m() - grid_m).abs() > 1e-9 {
            return fail(format!(
                "the {} reads {} m cells, the simulator's grids have {grid_m} m cells",
                p.name(),
                p.resolution_m()
            ));
        }
        if !(p.horizon_m().is_finite() && p.horizon_m() > 0.0) {
            return fail(format!(
                "the {} predicts {} m past known free space; it must be positive",
                p.name(),
                p.horizon_m()
            ));
        }
        Ok(())
    }

    pub fn config(&self) -> &TeacherConfig {
        &self.cfg
    }

    /// What decides a rollout after its first decision: the base planner,
    /// or the base search on the rollout's world.
    fn driver(&self) -> Driver<'_, 'f> {
        match &self.inner {
            Some(inner) => Driver::Search(inner),
            None => Driver::Planner(self.planner_named(&self.cfg.base)),
        }
    }

    /// The base's proposal at `view`, its search rolling out in `world`.
    fn propose(&self, view: &PlannerView<'_>, world: &ExplorationEnv) -> Decision {
        self.driver().decide(world, view)
    }

    /// The base planner or one of the starts (checked in
    /// [`RolloutTeacher::with_factory`]).
    fn planner_named(&self, name: &str) -> Box<dyn Planner> {
        self.factory
            .create(name, self.planner)
            .expect("the base planner and the starts were checked in RolloutTeacher::with_factory")
    }

    /// The score of a rollout of the base planner from `env`'s state after
    /// one decision with `decision`, by the config's [`RolloutTarget`]:
    /// with [`RolloutTarget::Total`], the steps until 95 % coverage; an
    /// episode that ends below its target scores its score so far plus the
    /// shortfall times the step limit, and so does a rollout that hits the
    /// cap (`rollout_steps`), except that an area target's scores its area
    /// so far (a finite-horizon area).
    ///
    /// `env` is where the rollout runs: [`RolloutTeacher::advise`] passes the
    /// episode itself, its imagined or its peeked twin, as the config says.
    pub fn rollout(&self, env: &ExplorationEnv, decision: &Decision) -> f64 {
        self.rollout_capped(env, decision, self.cfg.rollout_steps)
    }

    /// [`RolloutTeacher::rollout`] with a cap of `rollout_steps` (0: none).
    fn rollout_capped(&self, env: &ExplorationEnv, decision: &Decision, rollout_steps: u64) -> f64 {
        let mut sim = env.clone();
        let start = sim.step_count();
        let cap = match rollout_steps {
            0 => u64::MAX,
            n => start + n,
        };
        let kind = self.cfg.target();
        let start_coverage = sim.coverage();
        let (target, remaining) = match kind {
            RolloutTarget::Total => (ROLLOUT_TARGET_COVERAGE, 1.0 - start_coverage),
            RolloutTarget::Remaining | RolloutTarget::Area | RolloutTarget::DecisionArea => (
                start_coverage + ROLLOUT_TARGET_COVERAGE * (1.0 - start_coverage),
                1.0 - start_coverage,
            ),
        };
        let mut base = self.driver();
        let mut goals: Vec<_> = decision.iter().map(|g| g.target).collect();
        // The frontier each robot keeps (`commit`, or `hold` for a robot off
        // the base's proposal): where its goal was.
        let proposal = self.cfg.hold.then(|| self.propose(&sim.view(false), &sim));
        let mut kept: Vec<Option<WorldPoint>> = decision
            .iter()
            .enumerate()
            .map(|(r, g)| {
                let moved = proposal
                    .as_ref()
                    .is_some_and(|p| p.get(r).map(|p| p.cluster) != Some(g.cluster));
                (g.cluster.is_some() && (self.cfg.commit || moved)).then_some(g.target)
            })
            .collect();
        let (mut area, mut weight, mut last) = (0.0, 1.0, start);
        loop {
            if sim.step(&goals).is_err() {
                return f64::INFINITY;
            }
            let step = sim.step_count();
            let coverage = sim.coverage();
            let uncovered = if remaining > 0.0 {
                ((1.0 - coverage) / remaining).max(0.0)
            } else {
                0.0
            };
            // The weights of this horizon's terms: one per step (`Area`) or
            // one for the decision (`DecisionArea`), discounted in turn.
            let terms = match kind {
                RolloutTarget::DecisionArea => 1,
                _ => step - last,
            };
            for _ in 0..terms {
                area += weight * uncovered;
                weight *= self.cfg.area_discount;
            }
            last = step;
            let score = match kind {
                RolloutTarget::Total | RolloutTarget::Remaining => (step - start) as f64,
                RolloutTarget::Area | RolloutTarget::DecisionArea => area,
            };
            if coverage >= target {
                return score;
            }
            // An area rollout that reaches the cap scores the area so far:
            // every trial that reaches it has as many terms.
            let area_kind = matches!(kind, RolloutTarget::Area | RolloutTarget::DecisionArea);
            if step >= cap && area_kind && !sim.is_done() {
                return score;
            }
            if sim.is_done() || step >= cap {
                let limit = sim.config().max_steps as f64;
                return score + (target - coverage) * limit;
            }
            let view = sim.view(false);
            goals = base.decide(&sim, &view).iter().map(|g| g.target).collect();
            for (r, kept) in kept.iter_mut().enumerate() {
                if let Some(at) = *kept {
                    *kept = kept_frontier(&view, r, at);
                    if let Some(goal) = *kept {
                        goals[r] = goal;
                    }
                }
            }
        }
    }

    /// How far past the decision the rollouts of a search at `view` run (0:
    /// to the end): with a cap (`rollout_steps` > 0), the cap plus the steps
    /// a robot needs to drive, `step_m` a step, to the farthest of its
    /// `candidates + 1` nearest reachable frontiers (every frontier it tries
    /// when the base proposal is among them), the farthest robot's. Every
    /// trial of the search is scored with this one cap, so all have as many
    /// terms. Without the drive, a trial whose frontier lies beyond the
    /// cap's reach gains nothing before the cap and ties every other such
    /// trial: far from every frontier (the end of a large map) the search
    /// then repeats the base planner's proposals, and a base that changes
    /// its mind each decision (CoScan's k-means) turned a robot back and
    /// forth in place until the step limit (the nav2 warehouse, BENCHMARKS
    /// "The cap's reach"). Trials to frontiers that cannot be observed still
    /// tie.
    pub fn search_rollout_steps(&self, view: &PlannerView<'_>, step_m: f64) -> u64 {
        let cap = self.cfg.rollout_steps;
        if cap == 0 {
            return 0;
        }
        let mut farthest_m = 0.0_f64;
        for r in 0..view.robots.len() {
            let near = nearest_reachable(view, r);
            if let Some(&c) = near.get(self.cfg.candidates).or(near.last()) {
                farthest_m = farthest_m.max(view.distance_m[r][c]);
            }
        }
        let drive = if step_m > 0.0 {
            (farthest_m / step_m).ceil() as u64
        } else {
            0
        };
        cap.saturating_add(drive)
    }

    /// The score of `decision` over `worlds`: the mean of its
    /// [`RolloutTeacher::rollout`]s, one per world.
    pub fn score(&self, worlds: &[ExplorationEnv], decision: &Decision) -> f64 {
        self.score_capped(worlds, decision, self.cfg.rollout_steps)
    }

    /// [`RolloutTeacher::score`] with a cap of `rollout_steps` (0: none).
    fn score_capped(
        &self,
        worlds: &[ExplorationEnv],
        decision: &Decision,
        rollout_steps: u64,
    ) -> f64 {
        let total: f64 = worlds
            .iter()
            .map(|w| self.rollout_capped(w, decision, rollout_steps))
            .sum();
        total / worlds.len() as f64
    }

    /// The teacher's decision at `env`'s state, with every candidate's score.
    pub fn advise(&self, env: &ExplorationEnv) -> Advice {
        let view = env.view(false);
        let h = self.cfg.imagined_horizon_m;
        let worlds = match self.cfg.world {
            RolloutWorld::Truth => return self.search(&view, env),
            RolloutWorld::Imagined => env.imagined(h).map(|w| vec![w]),
            RolloutWorld::Peeked => env.peeked(h).map(|w| vec![w]),
            RolloutWorld::Predicted => match &self.predictor {
                Some(p) => env.predicted_worlds(h, p.as_ref(), self.cfg.predicted_worlds),
                None => Err(aim_sim::SimError::Prediction("no map predictor".into())),
            },
        };
        match worlds {
            Ok(worlds) => self.search_in(&view, &worlds),
            // The horizon was checked in `with_factory` and the predictor's
            // grid and horizon in `check`, so this fails only when a
            // believed pose is off the known free space (pose noise), or a
            // prediction fails inside candle: the base proposal is then the
            // advice, unscored (`rollouts == 0` marks it).
            Err(_) => self.unscored(&view),
        }
    }

    /// The worlds a search planner deployed without the simulator rolls out
    /// in: built from `view` alone for [`RolloutWorld::Imagined`] (one) and
    /// [`RolloutWorld::Predicted`] (`predicted_worlds` of them)
    /// ([`ExplorationEnv::imagined_from`],
    /// [`ExplorationEnv::predicted_worlds_from`]); `None` for the worlds
    /// that read the simulator's ground truth.
    pub fn worlds_from_view(
        &self,
        view: &PlannerView<'_>,
        env: aim_sim::EnvConfig,
    ) -> Option<Result<Vec<ExplorationEnv>, aim_sim::SimError>> {
        let h = self.cfg.imagined_horizon_m;
        match self.cfg.world {
            RolloutWorld::Truth | RolloutWorld::Peeked => None,
            RolloutWorld::Imagined => {
                Some(ExplorationEnv::imagined_from(view, h, env).map(|w| vec![w]))
            }
            RolloutWorld::Predicted => Some(match &self.predictor {
                Some(p) => ExplorationEnv::predicted_worlds_from(
                    view,
                    h,
                    p.as_ref(),
                    self.cfg.predicted_worlds,
                    env,
                ),
                None => Err(aim_sim::SimError::Prediction("no map predictor".into())),
            }),
        }
    }

    /// The base proposal for `view`, unscored (`rollouts == 0`): the advice
    /// when the world to search in could not be built. A base search has
    /// no world either: its own base proposes.
    pub fn unscored(&self, view: &PlannerView<'_>) -> Advice {
        match &self.inner {
            Some(inner) => inner.unscored(view),
            None => Advice {
                robots: Vec::new(),
                base_score: 0.0,
                score: 0.0,
                rollouts: 0,
                decision: self.planner_named(&self.cfg.base).decide(view),
            },
        }
    }

    /// The search at the state `view` shows, every trial rolled out in
    /// `env` (the episode itself or a world built for it; its robots must
    /// be `view`'s): what [`RolloutTeacher::advise`] does once it has the
    /// world its config names.
    pub fn search(&self, view: &PlannerView<'_>, env: &ExplorationEnv) -> Advice {
        self.search_in(view, std::slice::from_ref(env))
    }

    /// [`RolloutTeacher::search`] with every trial scored over `worlds`
    /// ([`RolloutTeacher::score`]; at least one, all with `view`'s robots).
    pub fn search_in(&self, view: &PlannerView<'_>, worlds: &[ExplorationEnv]) -> Advice {
        // A base search proposes from the first world.
        let mut decision = match worlds.first() {
            Some(world) => self.propose(view, world),
            None => return self.unscored(view),
        };
        let step_m = worlds[0].motion().step_m;
        let cap = self.search_rollout_steps(view, step_m);
        let score = |d: &Decision| self.score_capped(worlds, d, cap);
        let base_score = score(&decision);
        // The view's index of the cluster a goal stands for.
        let index = |g: &aim_planners::Goal| {
            g.cluster
                .and_then(|id| view.clusters.iter().position(|c| c.id == id))
        };
        let proposals: Vec<Option<usize>> = decision.iter().map(index).collect();
        let mut best = base_score;
        let mut rollouts = 1;
        // Other planners' whole decisions; the first strictly better one of
        // the best score is where the search starts. Scored in parallel,
        // kept in order, so the result is the sequential one.
        let starts: Vec<(Decision, f64)> = self
            .cfg
            .starts
            .par_iter()
            .map(|name| {
                let d = self.planner_named(name).decide(view);
                let s = score(&d);
                (d, s)
            })
            .collect();
        let beats = |s: f64, best: f64| s < best - self.cfg.margin * best.abs();
        for (d, s) in starts {
            rollouts += 1;
            if beats(s, best) {
                best = s;
                decision = d;
            }
        }
        let mut robots = Vec::new();
        for pass in 0..self.cfg.passes {
            let before = best;
            robots = Vec::with_capacity(decision.len());
            for r in 0..decision.len() {
                // What the robot does now: the base proposal (or the best
                // start) on the first pass, its kept choice on later ones.
                let current = index(&decision[r]);
                let mut scores = Vec::new();
                if let Some(p) = current {
                    scores.push((p, best));
                }
                let taken: Vec<usize> = if self.cfg.distinct {
                    (0..decision.len())
                        .filter(|&o| o != r)
                        .filter_map(|o| index(&decision[o]))
                        .collect()
                } else {
                    Vec::new()
                };
                // The robot's last frontier, tried first on the first pass
                // and kept on a tie ([`TeacherConfig::keep_last`]).
                let last = if self.cfg.keep_last && pass == 0 {
                    last_frontier(view, r).filter(|&c| Some(c) != current)
                } else {
                    None
                };
                let mut near = nearest_reachable(view, r);
                near.retain(|&c| Some(c) != current && Some(c) != last && !taken.contains(&c));
                near.truncate(self.cfg.candidates);
                // Each trial changes robot `r` only, so the trials are
                // independent: scored in parallel, compared in order.
                let trials: Vec<(usize, Decision)> = last
                    .into_iter()
                    .chain(near)
                    .map(|c| {
                        let mut trial = decision.clone();
                        trial[r] = view.goal_for(c);
                        (c, trial)
                    })
                    .collect();
                let trial_scores: Vec<f64> =
                    trials.par_iter().map(|(_, trial)| score(trial)).collect();
                let mut chosen = current;
                for ((c, trial), s) in trials.into_iter().zip(trial_scores) {
                    rollouts += 1;
                    scores.push((c, s));
                    let kept_on_tie = Some(c) == last && s <= best;
                    if kept_on_tie || beats(s, best) {
                        best = s;
                        chosen = Some(c);
                        decision = trial;
                    }
                }
                robots.push(RobotAdvice {
                    scores,
                    chosen,
                    proposal: proposals[r],
                });
            }
            if self.cfg.swaps {
                // Every exchange is a trial on the same kept decision:
                // scored in parallel, the lowest kept (the first on ties).
                let trials: Vec<Decision> = swap_pairs(&decision)
                    .into_iter()
                    .map(|(a, b)| {
                        let mut trial = decision.clone();
                        trial.swap(a, b);
                        trial
                    })
                    .collect();
                let scores: Vec<f64> = trials.par_iter().map(&score).collect();
                rollouts += trials.len();
                let lowest = scores
                    .iter()
                    .enumerate()
                    .min_by(|a, b| a.1.total_cmp(b.1).then(a.0.cmp(&b.0)));
                if let Some((i, &s)) = lowest {
                    if beats(s, best) {
                        best = s;
                        decision = trials[i].clone();
                        let chosen: Vec<Option<usize>> = decision.iter().map(index).collect();
                        for (advice, c) in robots.iter_mut().zip(chosen) {
                            advice.chosen = c;
                        }
                    }
                }
            }
            // A round that kept every robot's choice leaves the next the same.
            if best >= before {
                break;
            }
        }
        Advice {
            decision,
            robots,
            base_score,
            score: best,
            rollouts,
        }
    }
}

/// The clusters robot `r` can reach (view indices), nearest first (the
/// lower index on ties): where a search's candidates come from.
fn nearest_reachable(view: &PlannerView<'_>, r: usize) -> Vec<usize> {
    let mut near: Vec<usize> = (0..view.clusters.len())
        .filter(|&c| view.reachable(r, c))
        .collect();
    near.sort_by(|&a, &b| {
        view.distance_m[r][a]
            .total_cmp(&view.distance_m[r][b])
            .then(a.cmp(&b))
    });
    near
}

/// The robot pairs `(a, b)`, `a < b`, whose goals in `decision` are two
/// different frontier clusters ([`TeacherConfig::swaps`]): the exchanges
/// that change the decision.
pub fn swap_pairs(decision: &Decision) -> Vec<(usize, usize)> {
    let mut pairs = Vec::new();
    for a in 0..decision.len() {
        for b in a + 1..decision.len() {
            let (ca, cb) = (decision[a].cluster, decision[b].cluster);
            if ca.is_some() && cb.is_some() && ca != cb {
                pairs.push((a, b));
            }
        }
    }
    pairs
}

/// Where robot `r`'s kept frontier ([`TeacherConfig::commit`]) is now: the
/// centre of the cluster `r` can reach nearest `at`, if within
/// [`COMMIT_RADIUS_M`] of it; `None` once the frontier there is gone.
pub fn kept_frontier(view: &PlannerView<'_>, r: usize, at: WorldPoint) -> Option<WorldPoint> {
    frontier_near(view, r, at).map(|c| view.cluster_centre(c))
}

/// The view's index of the cluster robot `r` can reach whose centre is
/// nearest `at`, if within [`COMMIT_RADIUS_M`] of it.
fn frontier_near(view: &PlannerView<'_>, r: usize, at: WorldPoint) -> Option<usize> {
    (0..view.clusters.len())
        .filter(|&c| view.reachable(r, c))
        .map(|c| (view.cluster_centre(c).distance_m(at), c))
        .filter(|(d, _)| *d <= COMMIT_RADIUS_M)
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
        .map(|(_, c)| c)
}

/// Robot `r`'s last frontier ([`TeacherConfig::keep_last`]): the cluster
/// it can reach nearest its goal of the previous decision, if that
/// frontier is still there.
fn last_frontier(view: &PlannerView<'_>, r: usize) -> Option<usize> {
    let at = *view.goal_history.last()?.get(r)?;
    frontier_near(view, r, at)
}
