//! The suite every planner must pass (classical now; the learned ones join it).

use std::sync::Arc;

use aim_eval::{planner_view, run_episode};
use aim_mapping::generator::SizeClass;
use aim_mapping::{CellState, Pose2};
use aim_planners::{classical, Planner, PlannerConfig, PlannerView, CLASSICAL};
use aim_sim::{EnvConfig, ExplorationEnv, World};

fn planners() -> Vec<Box<dyn Planner>> {
    CLASSICAL
        .iter()
        .map(|n| classical(n, PlannerConfig::default()).expect("known"))
        .collect()
}

fn env(class: SizeClass, world_seed: u64, robots: usize, seed: u64) -> ExplorationEnv {
    let world = Arc::new(World::procedural(class, world_seed).expect("world"));
    ExplorationEnv::reset_sampled(world, robots, seed, EnvConfig::default()).expect("reset")
}

/// Every goal is either a reachable frontier cluster's centre or "hold" for a
/// robot that can reach none.
fn assert_goals(view: &PlannerView<'_>, decision: &[aim_planners::Goal], planner: &str) {
    assert_eq!(
        decision.len(),
        view.robot_count(),
        "{planner}: one goal per robot"
    );
    for (r, goal) in decision.iter().enumerate() {
        assert!(goal.target.is_finite(), "{planner}: finite goal");
        let reachable_any = view.distance_m[r].iter().any(|d| d.is_finite());
        match goal.cluster {
            Some(c) => {
                let c = c as usize;
                assert!(
                    view.distance_m[r][c].is_finite(),
                    "{planner}: robot {r} sent to an unreachable cluster"
                );
                assert_eq!(
                    goal.target,
                    view.cluster_centre(c),
                    "{planner}: goal is the cluster centre"
                );
            }
            None => assert!(
                !reachable_any,
                "{planner}: robot {r} holds although a frontier is reachable"
            ),
        }
    }
}

#[test]
fn valid_goals_for_every_robot_and_robot_count() {
    for robots in [1, 3, 5, 16] {
        let e = env(SizeClass::Large, 4, robots, 2);
        let view = planner_view(&e, false);
        for mut p in planners() {
            let d = p.decide(&view);
            assert_goals(&view, &d, p.name());
        }
    }
}

#[test]
fn same_seed_same_decisions() {
    let e = env(SizeClass::Medium, 1, 4, 3);
    let view = planner_view(&e, false);
    for (mut a, mut b) in planners().into_iter().zip(planners()) {
        assert_eq!(a.decide(&view), b.decide(&view), "{}", a.name());
    }
}

#[test]
fn zero_frontiers_means_everyone_holds() {
    let e = env(SizeClass::Small, 2, 3, 1);
    let o = e.observation();
    let view = PlannerView {
        clusters: &[],
        distance_m: &[Vec::new(), Vec::new(), Vec::new()],
        ..planner_view(&e, false)
    };
    for mut p in planners() {
        let d = p.decide(&view);
        assert_eq!(d.len(), 3, "{}", p.name());
        for (r, g) in d.iter().enumerate() {
            assert_eq!(g.cluster, None, "{}", p.name());
            assert_eq!(g.target, o.poses[r].position());
        }
    }
}

#[test]
fn a_robot_inside_an_obstacle_does_not_break_anyone() {
    let e = env(SizeClass::Medium, 3, 3, 5);
    let base = planner_view(&e, false);
    // Robot 1 "measured" inside a wall: it can reach nothing.
    let g = base.joint.geometry();
    let wall = (0..g.len())
        .find(|&i| base.joint.cells()[i] == CellState::Occupied)
        .map(|i| g.center_of(g.cell_at_index(i)))
        .expect("a wall is known");
    let mut poses = base.robots.to_vec();
    poses[1] = Pose2::new(wall.x_m, wall.y_m, 0.0);
    let mut distances = base.distance_m.to_vec();
    distances[1] = vec![f64::INFINITY; base.clusters.len()];
    let view = PlannerView {
        robots: &poses,
        distance_m: &distances,
        ..base
    };
    for mut p in planners() {
        let d = p.decide(&view);
        assert_goals(&view, &d, p.name());
        assert_eq!(d[1].cluster, None, "{}", p.name());
    }
}

#[test]
fn every_planner_explores_a_small_world_and_is_deterministic() {
    let world = Arc::new(World::procedural(SizeClass::Small, 5).expect("world"));
    for name in CLASSICAL {
        let mut p = classical(name, PlannerConfig::default()).expect("known");
        let (a, _) = run_episode(
            Arc::clone(&world),
            3,
            9,
            p.as_mut(),
            EnvConfig::default(),
            false,
        )
        .expect("episode");
        assert!(
            a.complete && a.coverage > 0.95,
            "{name}: coverage {} in {} steps",
            a.coverage,
            a.steps
        );
        let mut q = classical(name, PlannerConfig::default()).expect("known");
        let (b, _) = run_episode(
            Arc::clone(&world),
            3,
            9,
            q.as_mut(),
            EnvConfig::default(),
            false,
        )
        .expect("episode");
        assert_eq!(
            (a.steps, a.coverage, a.t95, a.total_distance_m),
            (b.steps, b.coverage, b.t95, b.total_distance_m),
            "{name}"
        );
    }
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
    };
    let run = || {
        let records = aim_eval::evaluate(&opts, &|n, c| classical(n, c), &|_, _| {})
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
