use aim_planners::{PlannerView, Privileged};
use aim_sim::ExplorationEnv;

/// The planner's view of an environment, with the privileged part when asked.
pub fn planner_view(env: &ExplorationEnv, privileged: bool) -> PlannerView<'_> {
    let o = env.observation();
    PlannerView {
        joint: o.joint,
        robots: o.poses,
        passable: o.passable,
        clusters: o.clusters,
        distance_m: o.cluster_distance_m,
        trajectories: o.trajectories,
        goal_history: o.goal_history,
        step: o.step,
        privileged: privileged.then_some(Privileged {
            truth: o.truth,
            explorable: o.explorable,
        }),
    }
}
