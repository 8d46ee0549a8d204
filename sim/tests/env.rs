//! Environment behaviour: determinism for a seed, progress under a simple greedy
//! goal choice, input checks, metrics.

use std::sync::Arc;

use aim_mapping::generator::SizeClass;
use aim_mapping::WorldPoint;
use aim_planners::PlannerView;
use aim_sim::{EnvConfig, ExplorationEnv, SimError, World};

/// Each robot heads for its nearest reachable cluster centre (a test driver,
/// not one of the product's planners).
fn greedy(obs: &PlannerView<'_>) -> Vec<WorldPoint> {
    let g = obs.joint.geometry();
    obs.robots
        .iter()
        .enumerate()
        .map(|(r, pose)| {
            obs.distance_m[r]
                .iter()
                .enumerate()
                .filter(|(_, d)| d.is_finite())
                .min_by(|a, b| a.1.total_cmp(b.1))
                .map_or(pose.position(), |(c, _)| {
                    g.center_of(obs.clusters[c].center)
                })
        })
        .collect()
}

fn run(world: Arc<World>, robots: usize, seed: u64) -> (aim_sim::EpisodeMetrics, u64) {
    let mut env =
        ExplorationEnv::reset_sampled(world, robots, seed, EnvConfig::default()).expect("reset");
    let mut decisions = 0;
    while !env.is_done() {
        let goals = greedy(&env.view(false));
        env.step(&goals).expect("step");
        decisions += 1;
    }
    (env.metrics(), decisions)
}

#[test]
fn greedy_exploration_completes_a_small_world_deterministically() {
    let world = Arc::new(World::procedural(SizeClass::Small, 3).expect("world"));
    let (a, decisions) = run(Arc::clone(&world), 3, 11);
    eprintln!(
        "small world: {} steps, coverage {:.3}, t95 {:?}, {decisions} decisions",
        a.steps, a.coverage, a.t95
    );
    assert!(a.complete, "ran out of reachable frontiers, not of steps");
    assert!(a.coverage > 0.95, "coverage {}", a.coverage);
    assert!(a.t90.is_some() && a.t95.is_some());
    assert!(a.t90 <= a.t95);
    assert!(a.total_distance_m > 0.0);
    assert!(a.overlap_ratio >= 0.0);
    assert_eq!(a.coverage_curve.len() as u64, a.steps);
    let (b, _) = run(world, 3, 11);
    assert_eq!(a, b, "same seed, same episode");
}

#[test]
fn an_episode_renders_to_png() {
    let world = Arc::new(World::procedural(SizeClass::Small, 2).expect("world"));
    let mut env = ExplorationEnv::reset_sampled(world, 3, 4, EnvConfig::default()).expect("reset");
    let goals = greedy(&env.view(false));
    env.step(&goals).expect("step");
    let canvas = aim_sim::render::episode_png(&env, &goals, 2);
    assert!(
        canvas.width() > 40 && canvas.width() < 960,
        "cropped to the building"
    );
    let scratch = tempfile::tempdir().expect("temp dir");
    let path = scratch.path().join("episode.png");
    canvas.save_png(&path).expect("write");
    assert!(std::fs::metadata(&path).expect("written").len() > 1000);
}

#[test]
fn goals_are_checked() {
    let world = Arc::new(World::procedural(SizeClass::Small, 1).expect("world"));
    let mut env = ExplorationEnv::reset_sampled(world, 2, 5, EnvConfig::default()).expect("reset");
    assert!(matches!(
        env.step(&[WorldPoint::default()]),
        Err(SimError::GoalCount { .. })
    ));
    let nan = WorldPoint::new(f64::NAN, 0.0);
    assert!(matches!(
        env.step(&[nan, nan]),
        Err(SimError::NonFiniteGoal { robot: 0 })
    ));
    // An unreachable goal (far outside the building) is survivable.
    let far = WorldPoint::new(-100.0, -100.0);
    let out = env.step(&[far, far]).expect("step");
    assert!(out.steps_taken > 0);
}

#[test]
fn observation_distances_match_clusters() {
    let world = Arc::new(World::procedural(SizeClass::Medium, 2).expect("world"));
    let env = ExplorationEnv::reset_sampled(world, 4, 9, EnvConfig::default()).expect("reset");
    let obs = env.view(true);
    assert_eq!(obs.robots.len(), 4);
    assert!(!obs.clusters.is_empty(), "a first scan leaves frontiers");
    for row in obs.distance_m {
        assert_eq!(row.len(), obs.clusters.len());
    }
    assert!(obs.distance_m.iter().flatten().any(|d| d.is_finite()));
    let truth = obs.privileged.expect("asked for the privileged view");
    assert_eq!(truth.explorable.len(), truth.truth.cells().len());
}

#[test]
fn a_batch_steps_in_parallel_like_one_by_one() {
    let make = |seed| {
        let world = Arc::new(World::procedural(SizeClass::Medium, seed).expect("world"));
        ExplorationEnv::reset_sampled(world, 3, seed, EnvConfig::default()).expect("reset")
    };
    let mut batch = aim_sim::EnvBatch {
        envs: (0..4).map(make).collect(),
    };
    let mut single: Vec<ExplorationEnv> = (0..4).map(make).collect();
    for _ in 0..5 {
        let goals: Vec<Vec<WorldPoint>> =
            batch.envs.iter().map(|e| greedy(&e.view(false))).collect();
        for r in batch.step(&goals) {
            r.expect("step");
        }
        for (env, g) in single.iter_mut().zip(&goals) {
            env.step(g).expect("step");
        }
    }
    for (a, b) in batch.envs.iter().zip(&single) {
        assert_eq!(a.metrics(), b.metrics());
    }
}

/// The environment's incremental coverage is the one definition
/// (`aim_sim::map_coverage`) on its joint map, at every decision.
#[test]
fn incremental_coverage_is_the_one_definition() {
    let world = Arc::new(World::procedural(SizeClass::Small, 4).expect("world"));
    let mut env = ExplorationEnv::reset_sampled(world, 3, 2, EnvConfig::default()).expect("reset");
    let mut checked = 0;
    while !env.is_done() {
        let o = env.view(false);
        let cells = env.explorable().iter().filter(|&&e| e).count();
        let expected = aim_sim::map_coverage(env.explorable(), cells, o.joint);
        assert!(
            (env.coverage() - expected).abs() < 1e-12,
            "{} vs {expected}",
            env.coverage()
        );
        let goals = greedy(&o);
        env.step(&goals).expect("step");
        checked += 1;
    }
    assert!(checked > 3);
}
