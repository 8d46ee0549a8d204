//! The conformance suite (`aim_eval::conformance`) for the learned planners:
//! the shipped `aim` and `ncm`, and an untrained residual network.

use std::sync::Arc;

use aim_eval::conformance;
use aim_planners::{Planner, PlannerConfig};
use aim_policy::{AimPlanner, ModelMeta, NetConfig, Policy, Registry};

fn learned() -> Vec<(String, Arc<Policy>)> {
    let mut out: Vec<(String, Arc<Policy>)> = aim_policy::registry::shipped_names()
        .map(|n| {
            let p = aim_policy::registry::shipped(n)
                .expect("shipped")
                .expect("loads");
            (n.to_owned(), Arc::new(p))
        })
        .collect();
    let mut net = NetConfig::cpu();
    net.residual_base = Some("hungarian".into());
    out.push((
        "untrained residual on hungarian".into(),
        Arc::new(Policy::init(ModelMeta::new(net), 4).expect("init")),
    ));
    out
}

/// One test per check, each run for every learned planner.
macro_rules! for_every_learned_planner {
    ($($check:ident),* $(,)?) => {$(
        #[test]
        fn $check() {
            for (name, policy) in learned() {
                eprintln!("{name}");
                conformance::$check(&|| -> Box<dyn Planner> {
                    Box::new(AimPlanner::new(Arc::clone(&policy), PlannerConfig::default()))
                });
            }
        }
    )*};
}

for_every_learned_planner!(
    valid_goals_for_every_robot_count,
    same_view_same_decisions,
    zero_frontiers_means_everyone_holds,
    a_robot_inside_an_obstacle_breaks_nothing,
    explores_a_small_world_deterministically,
);

#[test]
fn the_registry_builds_every_shipped_planner() {
    let names: Vec<String> = aim_policy::registry::shipped_names()
        .map(String::from)
        .collect();
    let registry = Registry::load(&[], &names).expect("registry");
    for n in &names {
        let p = registry
            .planner(n, PlannerConfig::default())
            .expect("planner");
        assert_eq!(p.name(), n);
    }
}
