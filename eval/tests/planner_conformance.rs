//! The conformance suite (`aim_eval::conformance`) for every classical
//! planner, and the evaluation harness's own determinism.

use aim_planners::{classical, PlannerConfig, CLASSICAL};
use aim_sim::EnvConfig;

aim_eval::planner_conformance_tests!(CLASSICAL.iter().map(|&name| {
    (name, move || {
        classical(name, PlannerConfig::default()).expect("known")
    })
}));

#[test]
fn the_classical_factory_makes_every_classical_planner() {
    aim_eval::conformance::factory_makes_every_name_it_lists(&aim_planners::Classical);
}

#[test]
fn same_seeds_give_the_same_csv() {
    let opts = aim_eval::EvalOptions {
        planners: vec!["nearest".into(), "coscan".into()],
        map_sets: vec![aim_eval::MapSet::parse("procedural:small:2").expect("valid")],
        robots: vec![3],
        episodes: 2,
        seed: 7,
        env: EnvConfig::default(),
        planner: PlannerConfig::default(),
        ..aim_eval::EvalOptions::default()
    };
    let run = || {
        let records = aim_eval::evaluate(&opts, &aim_planners::Classical, &|_, _| {})
            .expect("eval")
            .records;
        // The two latency columns are wall clock; everything else must repeat.
        aim_eval::report::episodes_csv(&records)
            .lines()
            .map(|l| l.rsplitn(3, ',').nth(2).unwrap_or_default().to_owned())
            .collect::<Vec<_>>()
    };
    let a = run();
    assert_eq!(a.len(), 1 + 2 * 2 * 2);
    assert_eq!(a, run());
}
