//! The decision cycle: the exploration supervisor's analysis of the joint
//! map, the planner's decision, and the supervisor's review of it (holds and
//! unreachable goals overridden, exactly as in the in-process environment).
//!
//! A decision is three parts so the planner can run off the service loop: the
//! analysis ([`DecisionCycle::start`], on the loop: it updates the
//! supervisor), the planner on an owned snapshot ([`Job::run`], anywhere),
//! and the review ([`DecisionCycle::finish`], on the loop). While a [`Job`] is
//! out it holds the planner; whatever overtakes it (a reset, a new planner, an
//! operator's command) takes effect when it comes back, and its goals are
//! dropped.

use std::time::Instant;

use aim_mapping::analysis::{AnalysisConfig, FrontierAnalysis};
use aim_mapping::exploration::{Supervisor, SupervisorConfig};
use aim_mapping::{FastMarching, OccupancyGrid, Pose2, WorldPoint};
use aim_planners::{Decision, Planner, PlannerView};
use aim_proto::{RobotGoal, RobotId};

use crate::fleet::Fleet;

pub(crate) struct DecisionCycle {
    /// The planner; `None` while a [`Job`] has it.
    planner: Option<Box<dyn Planner>>,
    /// A planner given while a job was out: it takes over when the job is
    /// back.
    replacement: Option<Box<dyn Planner>>,
    /// The job out was overtaken: its goals are dropped when it is back.
    drop_out: bool,
    /// The job out was overtaken by a reset: its planner is reset when back.
    reset_out: bool,
    /// The planner's degraded decisions when it left with the job out.
    fallbacks_out: u64,
    /// Given-up frontiers and goal overrides: the in-process environment's
    /// rule, from the same implementation.
    supervisor: Supervisor,
    fmm: FastMarching,
    /// The goals of every past decision (out with the job, as the planner).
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

/// A decision's planner and everything it reads, owned: the planner runs on
/// it off the service loop.
pub(crate) struct Job {
    planner: Box<dyn Planner>,
    goal_history: Vec<Vec<WorldPoint>>,
    joint: OccupancyGrid,
    poses: Vec<Pose2>,
    trajectories: Vec<Vec<WorldPoint>>,
    analysis: FrontierAnalysis,
    active: Vec<RobotId>,
    step: u64,
    started: Instant,
    analysis_ms: f64,
}

/// A job the planner has decided.
pub(crate) struct Planned {
    job: Job,
    decision: Decision,
}

impl Job {
    /// The planner's decision on the snapshot.
    pub(crate) fn run(mut self) -> Planned {
        let view = PlannerView {
            joint: &self.joint,
            robots: &self.poses,
            passable: &self.analysis.passable,
            clusters: &self.analysis.clusters,
            distance_m: &self.analysis.distance_m,
            bearing_rad: &self.analysis.bearing_rad,
            trajectories: &self.trajectories,
            goal_history: &self.goal_history,
            step: self.step,
            privileged: None,
        };
        let decision = self.planner.decide(&view);
        Planned {
            job: self,
            decision,
        }
    }
}

/// One decision.
pub(crate) struct Decided {
    pub(crate) goals: Vec<RobotGoal>,
    /// No frontier (given-up cells excepted) is reachable.
    pub(crate) complete: bool,
    /// Analysis, planner and review, milliseconds (from the start of the
    /// analysis to the end of the review, the planner's wait included).
    pub(crate) ms: f64,
    /// Of which the analysis (costmap, clusters, distances), milliseconds.
    pub(crate) analysis_ms: f64,
}

impl DecisionCycle {
    pub(crate) fn new(planner: Box<dyn Planner>, supervisor: SupervisorConfig) -> Self {
        Self {
            planner: Some(planner),
            replacement: None,
            drop_out: false,
            reset_out: false,
            fallbacks_out: 0,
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

    /// Whether a job is out (no other starts until it is back).
    pub(crate) fn busy(&self) -> bool {
        self.planner.is_none()
    }

    /// Degraded decisions since the service started, over every planner it
    /// ran and every reset ([`Planner::fallback_decisions`]).
    pub(crate) fn fallback_decisions(&self) -> u64 {
        self.fallbacks_before
            + self
                .planner
                .as_ref()
                .map_or(self.fallbacks_out, |p| p.fallback_decisions())
    }

    /// Resets the planner, keeping its degraded decisions in the total.
    fn reset_planner(&mut self) {
        if let Some(planner) = self.planner.as_mut() {
            self.fallbacks_before += planner.fallback_decisions();
            planner.reset();
        } else {
            self.reset_out = true;
            self.drop_out = true;
        }
    }

    /// A new episode (a new lockstep run): everything starts afresh.
    pub(crate) fn reset(&mut self) {
        self.reset_planner();
        self.supervisor.reset();
        self.goal_history.clear();
        self.active_set.clear();
    }

    /// Plans with `planner` from the next decision on (its robots start
    /// afresh, the supervisor's given-up frontiers stay); with a job out,
    /// once it is back, its goals dropped.
    pub(crate) fn set_planner(&mut self, planner: Box<dyn Planner>) {
        if self.busy() {
            self.replacement = Some(planner);
            self.drop_out = true;
            return;
        }
        self.install(planner);
    }

    fn install(&mut self, planner: Box<dyn Planner>) {
        if let Some(old) = self.planner.replace(planner) {
            self.fallbacks_before += old.fallback_decisions();
        }
        self.goal_history.clear();
        self.active_set.clear();
    }

    /// The job out decides for a state that no longer holds (an operator
    /// changed the run state or the exclusions): its goals are dropped.
    pub(crate) fn overtake(&mut self) {
        if self.busy() {
            self.drop_out = true;
        }
    }

    /// The job out is lost (its planner panicked): `planner` decides from
    /// the next decision on, afresh (a replacement given meanwhile takes
    /// precedence). The lost decision counts as a degraded one.
    pub(crate) fn lost(&mut self, planner: Box<dyn Planner>) {
        self.fallbacks_before += self.fallbacks_out + 1;
        self.fallbacks_out = 0;
        self.planner = Some(self.replacement.take().unwrap_or(planner));
        self.drop_out = false;
        self.reset_out = false;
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

    /// The analysis for `active` (in this order) at robot step `step`, and
    /// the job of the planner's decision; `None` without a joint map or a
    /// pose of every robot, or while a job is out.
    pub(crate) fn start(
        &mut self,
        fleet: &Fleet,
        active: &[RobotId],
        step: u64,
        analysis: &AnalysisConfig,
    ) -> Option<Job> {
        if self.busy() {
            return None;
        }
        let map = fleet.joint.as_ref()?;
        let poses = fleet.poses(active)?;
        if active != self.active_set {
            // Robot indices change: start the planner afresh (reassignment).
            tracing::info!(robots = active.len(), "fleet changed, reassigning");
            self.reset_planner();
            // Robot indices change: attempts start afresh; given-up frontiers stay.
            self.supervisor.forget_attempts();
            self.goal_history.clear();
            self.active_set = active.to_vec();
        }
        let positions: Vec<WorldPoint> = poses.iter().map(|p| p.position()).collect();
        let started = Instant::now();
        let analysis = self
            .supervisor
            .observe(map, &positions, step, analysis, &mut self.fmm);
        let analysis_ms = started.elapsed().as_secs_f64() * 1e3;
        self.frontier_clusters = analysis.clusters.len() as u32;
        self.frontier_centres = analysis
            .clusters
            .iter()
            .map(|c| map.geometry().center_of(c.center))
            .collect();
        let planner = self.planner.take()?;
        self.fallbacks_out = planner.fallback_decisions();
        Some(Job {
            planner,
            goal_history: std::mem::take(&mut self.goal_history),
            joint: map.clone(),
            poses,
            trajectories: fleet.trajectories(active),
            analysis,
            active: active.to_vec(),
            step,
            started,
            analysis_ms,
        })
    }

    /// Takes a job back: the supervisor's review of its decision and the
    /// goals; `None` when the job was overtaken (its planner is then reset
    /// or replaced as asked, and its goals dropped).
    pub(crate) fn finish(&mut self, planned: Planned) -> Option<Decided> {
        let Planned { job, mut decision } = planned;
        self.planner = Some(job.planner);
        self.goal_history = job.goal_history;
        if std::mem::take(&mut self.reset_out) {
            self.reset_planner();
            self.goal_history.clear();
        }
        if let Some(planner) = self.replacement.take() {
            self.install(planner);
        }
        if std::mem::take(&mut self.drop_out) {
            return None;
        }
        let map = &job.joint;
        let analysis = &job.analysis;
        let step = job.step;
        let positions: Vec<WorldPoint> = job.poses.iter().map(|p| p.position()).collect();
        let mut targets: Vec<WorldPoint> = decision.iter().map(|g| g.target).collect();
        let reviewed =
            self.supervisor
                .review(analysis, map.geometry(), &positions, &mut targets, step);
        for ((goal, target), r) in decision.iter_mut().zip(&targets).zip(&reviewed) {
            if r.replaced.is_some() {
                goal.target = *target;
                goal.cluster = r.cluster.map(|c| analysis.clusters[c].id);
            }
        }
        let ms = job.started.elapsed().as_secs_f64() * 1e3;
        let complete = Supervisor::complete(analysis);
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
        let goals = job
            .active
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
            analysis_ms: job.analysis_ms,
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

    fn id(s: &str) -> RobotId {
        RobotId::new(s).expect("valid id")
    }

    /// A fleet of two robots at the starts of a small world, with the joint
    /// map of their first scans.
    fn fleet() -> Fleet {
        let world =
            aim_sim::World::procedural(aim_mapping::generator::SizeClass::Small, 2).expect("world");
        let env = aim_sim::ExplorationEnv::reset_sampled(
            std::sync::Arc::new(world),
            2,
            5,
            aim_sim::EnvConfig::default(),
        )
        .expect("env");
        let view = env.view(false);
        let mut fleet = Fleet::new(4, crate::FleetLimits::default(), false);
        let mut counters = crate::Counters::default();
        let now = Instant::now();
        for (r, pose) in view.robots.iter().enumerate() {
            let robot = id(&format!("robot{r}"));
            fleet.handle(
                crate::events::Event::Alive {
                    robot: robot.clone(),
                    alive: true,
                },
                &mut counters,
                now,
            );
            fleet.handle(
                crate::events::Event::Pose {
                    sample: aim_proto::validate::PoseSample {
                        robot: robot.clone(),
                        seq: 1,
                        stamp_ns: 0,
                        pose: *pose,
                    },
                    bytes: 40,
                    key_robot: Some(robot),
                },
                &mut counters,
                now,
            );
        }
        fleet.joint = Some(view.joint.clone());
        fleet
    }

    /// A job out keeps the planner: nothing else starts; whatever overtakes
    /// it (an operator, a new planner, a reset) drops its goals once it is
    /// back and takes effect then; a lost job counts as a degraded decision.
    #[test]
    fn a_decision_out_is_dropped_when_overtaken_and_its_planner_comes_back() {
        let fleet = fleet();
        let active = fleet.active();
        assert_eq!(active.len(), 2);
        let analysis = AnalysisConfig::default();
        let mut cycle = DecisionCycle::new(degraded(), SupervisorConfig::default());
        let start = |cycle: &mut DecisionCycle, step| {
            cycle
                .start(&fleet, &active, step, &analysis)
                .expect("a job starts")
        };

        // Decided and back: goals for both robots.
        let job = start(&mut cycle, 1);
        assert!(cycle.busy());
        assert!(cycle.start(&fleet, &active, 2, &analysis).is_none());
        assert_eq!(cycle.fallback_decisions(), 0, "counted when it left");
        let decided = cycle.finish(job.run()).expect("decided");
        assert!(!cycle.busy());
        assert_eq!(decided.goals.len(), 2);
        assert_eq!(cycle.goal_history.len(), 1, "its goals are history");
        assert_eq!(cycle.fallback_decisions(), 1);

        // An operator's command while it is out: dropped, history unchanged.
        let job = start(&mut cycle, 2);
        cycle.overtake();
        assert!(cycle.finish(job.run()).is_none());
        assert_eq!(cycle.goal_history.len(), 1);
        assert_eq!(cycle.fallback_decisions(), 2);

        // A new planner while it is out: installed once it is back.
        let job = start(&mut cycle, 3);
        cycle.set_planner(nearest());
        assert!(cycle.busy(), "the old planner is still out");
        assert!(cycle.finish(job.run()).is_none());
        assert_eq!(cycle.planner.as_ref().map(|p| p.name()), Some("nearest"));
        assert!(
            cycle.goal_history.is_empty(),
            "the new planner starts afresh"
        );
        assert_eq!(
            cycle.fallback_decisions(),
            3,
            "the old planner's count stays"
        );

        // A reset while it is out: its planner is reset once back.
        cycle.set_planner(degraded());
        let job = start(&mut cycle, 1);
        cycle.reset();
        assert!(cycle.finish(job.run()).is_none());
        assert_eq!(
            cycle.planner.as_ref().map(|p| p.fallback_decisions()),
            Some(0)
        );
        assert_eq!(cycle.fallback_decisions(), 4);
        let job = start(&mut cycle, 2);
        let decided = cycle.finish(job.run()).expect("decided");
        assert_eq!(decided.goals.len(), 2);

        // A lost job (its planner panicked): a new planner, one degraded
        // decision more.
        let before = cycle.fallback_decisions();
        let job = start(&mut cycle, 3);
        drop(job);
        cycle.lost(nearest());
        assert!(!cycle.busy());
        assert_eq!(cycle.fallback_decisions(), before + 1);
        let job = start(&mut cycle, 4);
        assert!(cycle.finish(job.run()).is_some());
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
            let d = cycle
                .planner
                .as_mut()
                .expect("no job is out")
                .decide(&env.view(false));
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
