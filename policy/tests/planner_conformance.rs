//! The conformance suite (`aim_eval::conformance`) for the learned planners:
//! the shipped `aim` and `ncm`, and an untrained residual network.

use std::sync::Arc;

use aim_planners::{Planner, PlannerConfig, PlannerFactory};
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

aim_eval::planner_conformance_tests!(learned().into_iter().map(|(name, policy)| {
    let make = move || -> Box<dyn Planner> {
        Box::new(AimPlanner::new(
            Arc::clone(&policy),
            PlannerConfig::default(),
        ))
    };
    (name, make)
}));

#[test]
fn the_registry_builds_every_shipped_planner() {
    let names: Vec<String> = aim_policy::registry::shipped_names()
        .map(String::from)
        .collect();
    let registry = Registry::load(&[], &names).expect("registry");
    for n in &names {
        assert!(registry.names().contains(n), "{n}");
    }
    aim_eval::conformance::factory_makes_every_name_it_lists(&registry);
}

#[test]
fn a_rollout_row_loads_its_learned_base_and_an_unknown_base_is_named() {
    // `rollout-ncm` needs the shipped ncm as the teacher's base.
    let registry = Registry::load(&[], &["rollout-ncm".into()]).expect("registry");
    assert!(registry.names().contains(&"ncm".to_owned()));
    let err = Registry::load(&[], &["rollout-warp-drive".into()])
        .err()
        .expect("an unknown base is refused");
    assert!(err.to_string().contains("\"warp-drive\""), "{err}");
}
