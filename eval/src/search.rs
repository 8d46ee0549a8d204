//! The rollout teacher's search as a planner that needs nothing but a
//! planner's view: `lookahead-<base>` and `predict-<base>` build the world
//! they roll out in from the view's joint map and poses
//! ([`RolloutTeacher::worlds_from_view`]), so they run where the simulator's
//! episode does not exist (the planner service, the residual base of a
//! learned planner). The rows that read the ground truth (`rollout-`,
//! `peek-`) stay `aim eval` rows.
//!
//! On the simulator's own view at a state where the episode's supervisor has
//! not acted yet, it decides as the `aim eval` row (test
//! `a_search_planner_on_the_view_decides_as_the_eval_row`); later the rows
//! can differ, because a view carries no supervisor state (the search starts
//! each decision with a fresh one).

use std::sync::Arc;

use aim_planners::{Decision, Planner, PlannerConfig, PlannerError, PlannerFactory, PlannerView};
use aim_sim::{EnvConfig, OccupancyPredictor};

use crate::teacher::{RolloutTeacher, RolloutWorld, TeacherConfig, TeacherOverrides};

/// The one rule for which searches run as planners: `Ok(Some((world,
/// base)))` for `lookahead-<planner>` and `predict-<planner>` on a classical
/// planner, `Ok(None)` for a name that is no search row, and an error for a
/// search that reads the simulator's ground truth (`rollout-`, `peek-`) or
/// runs on anything but a classical planner.
pub fn deployable(name: &str) -> Result<Option<(RolloutWorld, &str)>, PlannerError> {
    let (Some(t), Some(base)) = (TeacherConfig::for_row(name), crate::teacher::row_base(name))
    else {
        return Ok(None);
    };
    let fail = |reason: String| {
        Err(PlannerError::Failed {
            planner: "search planner",
            reason,
        })
    };
    if matches!(t.world, RolloutWorld::Truth | RolloutWorld::Peeked) {
        return fail(format!(
            "{name} reads the simulator's ground truth: an aim eval row, not a planner to deploy"
        ));
    }
    if !aim_planners::CLASSICAL.contains(&base) {
        return fail(format!(
            "{name}: a search runs on a classical planner ({})",
            aim_planners::CLASSICAL.join(", ")
        ));
    }
    Ok(Some((t.world, base)))
}

pub struct SearchPlanner {
    name: String,
    teacher: RolloutTeacher<'static>,
    env: EnvConfig,
    unscored: u64,
}

impl std::fmt::Debug for SearchPlanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SearchPlanner")
            .field("name", &self.name)
            .field("teacher", self.teacher.config())
            .field("unscored", &self.unscored)
            .finish()
    }
}

impl SearchPlanner {
    /// The search an `aim eval` row name stands for (`lookahead-<base>`,
    /// `predict-<base>`, [`deployable`]) on a classical base, with
    /// `predictor` for `predict-` rows, rolling out with `env`'s sensor,
    /// horizon, frontier analysis and supervisor (`env.max_steps` is the
    /// rollouts' budget past the view's step). A teacher that lacks what
    /// its world needs ([`RolloutTeacher::check`]) is refused.
    pub fn for_row(
        row: &str,
        planner: PlannerConfig,
        env: EnvConfig,
        predictor: Option<Arc<dyn OccupancyPredictor>>,
    ) -> Result<Self, PlannerError> {
        Self::for_row_with(row, &TeacherOverrides::default(), planner, env, predictor)
    }

    /// [`SearchPlanner::for_row`] with `overrides` over the row's own
    /// teacher settings (the planner service's `[planner] rollout_steps`).
    pub fn for_row_with(
        row: &str,
        overrides: &TeacherOverrides,
        planner: PlannerConfig,
        env: EnvConfig,
        predictor: Option<Arc<dyn OccupancyPredictor>>,
    ) -> Result<Self, PlannerError> {
        if deployable(row)?.is_none() {
            return Err(PlannerError::Failed {
                planner: "search planner",
                reason: format!("{row:?} is not a search (lookahead-<planner>, predict-<planner>)"),
            });
        }
        let cfg =
            overrides.apply(TeacherConfig::for_row(row).expect("deployable() read it as a row"));
        let mut teacher = RolloutTeacher::new(cfg, planner)?;
        if let Some(p) = predictor {
            teacher = teacher.with_predictor(p);
        }
        teacher.check()?;
        Ok(Self {
            name: row.to_owned(),
            teacher,
            env,
            unscored: 0,
        })
    }

    /// The teacher settings it searches with.
    pub fn config(&self) -> &TeacherConfig {
        self.teacher.config()
    }

    /// Decisions since the last reset that fell back to the base proposal
    /// unscored, because the world could not be built from the view (a pose
    /// off known free space, a failed prediction).
    pub fn unscored(&self) -> u64 {
        self.unscored
    }
}

impl Planner for SearchPlanner {
    fn name(&self) -> &str {
        &self.name
    }

    fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
        let error = match self.teacher.worlds_from_view(view, self.env) {
            Some(Ok(worlds)) => return self.teacher.search_in(view, &worlds).decision,
            Some(Err(e)) => e.to_string(),
            None => "its world reads the ground truth".to_owned(),
        };
        self.unscored += 1;
        // The first failure and then every hundredth: a search that has
        // quietly become its base planner must not go unnoticed.
        if self.unscored % 100 == 1 {
            tracing::warn!(
                planner = %self.name,
                unscored = self.unscored,
                error = %error,
                "the search could not build its world from the view: the base planner's decision, unscored"
            );
        }
        self.teacher.unscored(view).decision
    }

    fn reset(&mut self) {
        self.unscored = 0;
    }

    fn fallback_decisions(&self) -> u64 {
        self.unscored
    }
}

/// A factory that makes `inner`'s planners and the search planners on
/// classical bases: `lookahead-<planner>`, and `predict-<planner>` when it
/// has a predictor. The planner service gets its factory through this, so
/// `planner = "predict-coscan"` runs the search the `aim eval` row measures.
pub struct WithSearch {
    inner: Box<dyn PlannerFactory>,
    env: EnvConfig,
    predictor: Option<Arc<dyn OccupancyPredictor>>,
    teacher: TeacherOverrides,
}

impl WithSearch {
    /// Search planners roll out with `env`'s sensor, horizon, frontier
    /// analysis and supervisor.
    pub fn new(
        inner: Box<dyn PlannerFactory>,
        env: EnvConfig,
        predictor: Option<Arc<dyn OccupancyPredictor>>,
    ) -> Self {
        Self {
            inner,
            env,
            predictor,
            teacher: TeacherOverrides::default(),
        }
    }

    /// Every search it makes takes `overrides` over its row's own teacher
    /// settings.
    pub fn with_teacher(mut self, overrides: TeacherOverrides) -> Self {
        self.teacher = overrides;
        self
    }
}

impl PlannerFactory for WithSearch {
    fn names(&self) -> Vec<String> {
        let mut names = self.inner.names();
        let prefixes = if self.predictor.is_some() {
            &[crate::LOOKAHEAD_PREFIX, crate::PREDICT_PREFIX][..]
        } else {
            &[crate::LOOKAHEAD_PREFIX][..]
        };
        for prefix in prefixes {
            names.extend(
                aim_planners::CLASSICAL
                    .iter()
                    .map(|base| format!("{prefix}{base}")),
            );
        }
        names
    }

    fn create(&self, name: &str, config: PlannerConfig) -> Result<Box<dyn Planner>, PlannerError> {
        if crate::teacher::row_base(name).is_none() {
            return self.inner.create(name, config);
        }
        let planner = SearchPlanner::for_row_with(
            name,
            &self.teacher,
            config,
            self.env,
            self.predictor.clone(),
        )?;
        Ok(Box::new(planner))
    }
}
