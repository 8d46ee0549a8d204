//! The `aim` and `ncm` planners behind the `Planner` trait: every goal is a
//! candidate cluster centre or a hold, for any fleet size, deterministically.

use std::sync::Arc;

use aim_mapping::generator::SizeClass;
use aim_planners::{Planner, PlannerConfig};
use aim_policy::{AimPlanner, ModelMeta, NetConfig, Policy};
use aim_sim::{EnvConfig, ExplorationEnv, World};

fn planner(map_features: bool) -> AimPlanner {
    let net = NetConfig {
        map_features,
        ..NetConfig::cpu()
    };
    AimPlanner::new(
        Arc::new(Policy::init(ModelMeta::new(net), 1).expect("init")),
        PlannerConfig::default(),
    )
}

#[test]
fn goals_are_cluster_centres_for_any_fleet_size() {
    let world = Arc::new(World::procedural(SizeClass::Medium, 4).expect("world"));
    for map_features in [true, false] {
        for robots in [1, 3, 5, 16] {
            let mut p = planner(map_features);
            assert_eq!(p.name(), if map_features { "aim" } else { "ncm" });
            let cfg = EnvConfig {
                max_steps: 150,
                ..EnvConfig::default()
            };
            let mut env =
                ExplorationEnv::reset_sampled(Arc::clone(&world), robots, 9, cfg).expect("env");
            let mut decisions = 0;
            while !env.is_done() {
                let view = env.view(false);
                let d = p.decide(&view);
                assert_eq!(d.len(), robots);
                for (r, g) in d.iter().enumerate() {
                    match g.cluster {
                        Some(id) => {
                            let c = view
                                .clusters
                                .iter()
                                .position(|c| c.id == id)
                                .expect("cluster exists");
                            assert_eq!(g.target, view.cluster_centre(c));
                            assert!(
                                view.distance_m[r][c].is_finite(),
                                "robot {r} sent to an unreachable cluster"
                            );
                        }
                        None => assert_eq!(g.target, view.robots[r].position()),
                    }
                }
                let goals: Vec<_> = d.iter().map(|g| g.target).collect();
                env.step(&goals).expect("step");
                decisions += 1;
            }
            assert!(decisions > 0);
        }
    }
}

#[test]
fn same_input_same_decisions() {
    let world = Arc::new(World::procedural(SizeClass::Small, 2).expect("world"));
    let run = || {
        let mut p = planner(true);
        let mut env = ExplorationEnv::reset_sampled(Arc::clone(&world), 3, 4, EnvConfig::default())
            .expect("env");
        let mut trace = Vec::new();
        while !env.is_done() {
            let d = p.decide(&env.view(false));
            let goals: Vec<_> = d.iter().map(|g| g.target).collect();
            trace.push(goals.clone());
            env.step(&goals).expect("step");
        }
        (trace, env.metrics().steps)
    };
    assert_eq!(run(), run());
}

/// The residual network before training is its base planner: the same goal
/// for every robot at every decision of whole episodes (so training only
/// learns corrections).
#[test]
fn the_untrained_residual_policy_is_its_base_planner() {
    let mut net = NetConfig::cpu();
    net.residual_base = Some("coscan".into());
    let policy = Arc::new(Policy::init(ModelMeta::new(net), 3).expect("init"));
    let cfg = EnvConfig {
        max_steps: 400,
        ..EnvConfig::default()
    };
    for (class, index, robots) in [
        (SizeClass::Small, 1, 3),
        (SizeClass::Medium, 4, 5),
        (SizeClass::Medium, 3, 3),
    ] {
        let world = Arc::new(World::procedural(class, index).expect("world"));
        let pc = PlannerConfig {
            seed: 5,
            ..PlannerConfig::default()
        };
        let mut base = aim_planners::classical("coscan", pc).expect("coscan");
        let mut residual = AimPlanner::new(Arc::clone(&policy), pc);
        let mut env = ExplorationEnv::reset_sampled(world, robots, 5, cfg).expect("env");
        let mut decisions = 0;
        while !env.is_done() {
            let view = env.view(false);
            let expected = base.decide(&view);
            let got = residual.decide(&view);
            assert_eq!(got, expected, "{class:?} {index}, decision {decisions}");
            let goals: Vec<_> = expected.iter().map(|g| g.target).collect();
            env.step(&goals).expect("step");
            decisions += 1;
        }
        assert!(decisions > 3);
    }
}
