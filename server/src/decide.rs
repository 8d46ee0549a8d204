//! The decision cycle: the exploration supervisor's analysis of the joint
//! map, the planner's decision, and the supervisor's review of it (holds and
//! unreachable goals overridden, exactly as in the in-process environment).

use std::time::Instant;

use aim_mapping::analysis::AnalysisConfig;
use aim_mapping::exploration::{Supervisor, SupervisorConfig};
use aim_mapping::{FastMarching, WorldPoint};
use aim_planners::{Planner, PlannerView};
use aim_proto::{RobotGoal, RobotId};

use crate::fleet::Fleet;

pub(crate) struct DecisionCycle {
    planner: Box<dyn Planner>,
    /// Given-up frontiers and goal overrides: the in-process environment's
    /// rule, from the same implementation.
    supervisor: Supervisor,
    fmm: FastMarching,
    goal_history: Vec<Vec<WorldPoint>>,
    /// The robots of the last decision, in the planner's order.
    active_set: Vec<RobotId>,
    /// Clusters of the last analysis.
    pub(crate) frontier_clusters: u32,
    /// Their centres (medoids), world frame.
    pub(crate) frontier_centres: Vec<WorldPoint>,
    complete: bool,
    /// Degraded decisions of the planners this cycle has reset or replaced
    /// ([`Planner::fallback_decisions`] counts since a reset).
    fallbacks_before: u64,
}

/// One decision.
pub(crate) struct Decided {
    pub(crate) goals: Vec<RobotGoal>,
    /// No frontier (given-up cells excepted) is reachable.
    pub(crate) complete: bool,
    /// Analysis, planner and review, milliseconds.
    pub(crate) ms: f64,
    /// Of which the analysis (costmap, clusters, distances), milliseconds.
    pub(crate) analysis_ms: f64,
}

impl DecisionCycle {
    pub(crate) fn new(planner: Box<dyn Planner>, supervisor: SupervisorConfig) -> Self {
        Self {
            planner,
            supervisor: Supervisor::new(supervisor),
            fmm: FastMarching::new(),
            goal_history: Vec::new(),
            active_set: Vec::new(),
            frontier_clusters: 0,
            frontier_centres: Vec::new(),
            complete: false,
            fallbacks_before: 0,
        }
    }

    /// Degraded decisions since the service started, over every planner it
    /// ran and every reset ([`Planner::fallback_decisions`]).
    pub(crate) fn fallback_decisions(&self) -> u64 {
        self.fallbacks_before + self.planner.fallback_decisions()
    }

    /// Resets the planner, keeping its degraded decisions in the total.
    fn reset_planner(&mut self) {
        self.fallbacks_before += self.planner.fallback_decisions();
        self.planner.reset();
    }

    /// A new episode (a new lockstep run): everything starts afresh.
    pub(crate) fn reset(&mut self) {
        self.reset_planner();
        self.supervisor.reset();
        self.goal_history.clear();
        self.active_set.clear();
    }

    /// Plans with `planner` from the next decision on (its robots start
    /// afresh, the supervisor's given-up frontiers stay).
    pub(crate) fn set_planner(&mut self, planner: Box<dyn Planner>) {
        self.fallbacks_before += self.planner.fallback_decisions();
        self.planner = planner;
        self.goal_history.clear();
        self.active_set.clear();
    }

    /// Robots were held (paused, returning, stopped): their attempts at
    /// frontiers made no progress for a reason of the operator's, so none is
    /// given up for it.
    pub(crate) fn forget_attempts(&mut self) {
        self.supervisor.forget_attempts();
    }

    pub(crate) fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// Decides for `active` (in this order) at robot step `step`; `None`
    /// without a joint map or a pose of every robot.
    pub(crate) fn decide(
        &mut self,
        fleet: &Fleet,
        active: &[RobotId],
        step: u64,
        analysis: &AnalysisConfig,
    ) -> Option<Decided> {
        let map = fleet.joint.as_ref()?;
        if active != self.active_set {
            // Robot indices change: start the planner afresh (reassignment).
            tracing::info!(robots = active.len(), "fleet changed, reassigning");
            self.reset_planner();
            // Robot indices change: attempts start afresh; given-up frontiers stay.
            self.supervisor.forget_attempts();
            self.goal_history.clear();
            self.active_set = active.to_vec();
        }
        let poses = fleet.poses(active)?;
        let positions: Vec<WorldPoint> = poses.iter().map(|p| p.position()).collect();
        let trajectories = fleet.trajectories(active);
        let t = Instant::now();
        let analysis = self
            .supervisor
            .observe(map, &positions, step, analysis, &mut self.fmm);
        let analysis_ms = t.elapsed().as_secs_f64() * 1e3;
        self.frontier_clusters = analysis.clusters.len() as u32;
        self.frontier_centres = analysis
            .clusters
            .iter()
            .map(|c| map.geometry().center_of(c.center))
            .collect();
        let view = PlannerView {
            joint: map,
            robots: &poses,
            passable: &analysis.passable,
            clusters: &analysis.clusters,
            distance_m: &analysis.distance_m,
            trajectories: &trajectories,
            goal_history: &self.goal_history,
            step,
            privileged: None,
        };
        let mut decision = self.planner.decide(&view);
        let mut targets: Vec<WorldPoint> = decision.iter().map(|g| g.target).collect();
        let reviewed =
            self.supervisor
                .review(&analysis, map.geometry(), &positions, &mut targets, step);
        for ((goal, target), r) in decision.iter_mut().zip(&targets).zip(&reviewed) {
            if r.replaced.is_some() {
                goal.target = *target;
                goal.cluster = r.cluster.map(|c| analysis.clusters[c].id);
            }
        }
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let complete = Supervisor::complete(&analysis);
        if complete && !self.complete {
            tracing::info!(
                clusters = analysis.clusters.len(),
                given_up_cells = self.supervisor.given_up_cells(),
                robots = ?positions,
                "exploration complete: no frontier is reachable"
            );
        }
        self.complete = complete;
        self.goal_history.push(targets);
        let goals = active
            .iter()
            .zip(&decision)
            .map(|(id, g)| RobotGoal {
                robot: id.clone(),
                target: g.target,
                cluster_id: g.cluster,
            })
            .collect();
        Some(Decided {
            goals,
            complete,
            ms,
            analysis_ms,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use aim_planners::{Decision, PlannerConfig};

    /// Nearest-frontier goals, every decision reported as a fallback (what
    /// a search whose predictor cannot read the map reports; the searches'
    /// own count is tested in aim-eval).
    struct Degraded {
        inner: Box<dyn Planner>,
        since_reset: u64,
    }

    impl Planner for Degraded {
        fn name(&self) -> &str {
            "degraded"
        }
        fn decide(&mut self, view: &PlannerView<'_>) -> Decision {
            self.since_reset += 1;
            self.inner.decide(view)
        }
        fn reset(&mut self) {
            self.since_reset = 0;
            self.inner.reset();
        }
        fn fallback_decisions(&self) -> u64 {
            self.since_reset
        }
    }

    fn nearest() -> Box<dyn Planner> {
        aim_planners::classical("nearest", PlannerConfig::default()).expect("nearest")
    }

    fn degraded() -> Box<dyn Planner> {
        Box::new(Degraded {
            inner: nearest(),
            since_reset: 0,
        })
    }

    /// The service's count of degraded decisions survives the planner's
    /// resets (a new episode, a changed fleet) and a planner swap.
    #[test]
    fn fallback_decisions_add_up_over_resets_and_planner_swaps() {
        let world =
            aim_sim::World::procedural(aim_mapping::generator::SizeClass::Small, 1).expect("world");
        let mut env = aim_sim::ExplorationEnv::reset_sampled(
            std::sync::Arc::new(world),
            2,
            3,
            aim_sim::EnvConfig::default(),
        )
        .expect("env");
        let mut decide = |cycle: &mut DecisionCycle| {
            let d = cycle.planner.decide(&env.view(false));
            let goals: Vec<_> = d.iter().map(|g| g.target).collect();
            env.step(&goals).expect("step");
        };
        let mut cycle = DecisionCycle::new(degraded(), SupervisorConfig::default());
        decide(&mut cycle);
        decide(&mut cycle);
        assert_eq!(cycle.fallback_decisions(), 2);
        cycle.reset();
        decide(&mut cycle);
        assert_eq!(cycle.fallback_decisions(), 3);
        cycle.set_planner(degraded());
        assert_eq!(cycle.fallback_decisions(), 3);
        decide(&mut cycle);
        assert_eq!(cycle.fallback_decisions(), 4);
        cycle.set_planner(nearest());
        decide(&mut cycle);
        assert_eq!(cycle.fallback_decisions(), 4);
    }
}
