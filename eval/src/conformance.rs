//! The planner conformance suite: every check written once, generic over the
//! planner, run for every classical planner (`eval/tests/`) and every learned
//! one (`policy/tests/`). Each check panics with the planner's name on a
//! violation (it is test support, called from tests).

use std::sync::Arc;

use aim_mapping::generator::SizeClass;
use aim_mapping::{CellState, Pose2};
use aim_planners::{Goal, Planner, PlannerConfig, PlannerError, PlannerFactory, PlannerView};
use aim_sim::{EnvConfig, ExplorationEnv, World};

use crate::run_episode;

/// Makes a fresh planner (the same one every call).
pub type MakePlanner<'a> = dyn Fn() -> Box<dyn Planner> + 'a;

fn env(class: SizeClass, world_seed: u64, robots: usize, seed: u64) -> ExplorationEnv {
    let world = Arc::new(World::procedural(class, world_seed).expect("world"));
    ExplorationEnv::reset_sampled(world, robots, seed, EnvConfig::default()).expect("reset")
}

/// Every goal is either a reachable frontier cluster's centre or "hold" for a
/// robot that can reach none.
pub fn assert_goals(view: &PlannerView<'_>, decision: &[Goal], planner: &str) {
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

/// Valid goals for 1, 3, 5 and 16 robots.
pub fn valid_goals_for_every_robot_count(make: &MakePlanner<'_>) {
    for robots in [1, 3, 5, 16] {
        let e = env(SizeClass::Large, 4, robots, 2);
        let view = e.view(false);
        let mut p = make();
        let d = p.decide(&view);
        assert_goals(&view, &d, p.name());
    }
}

/// Two fresh planners decide the same on the same view.
pub fn same_view_same_decisions(make: &MakePlanner<'_>) {
    let e = env(SizeClass::Medium, 1, 4, 3);
    let view = e.view(false);
    let (mut a, mut b) = (make(), make());
    assert_eq!(a.decide(&view), b.decide(&view), "{}", a.name());
}

/// Without frontiers every robot holds where it is.
pub fn zero_frontiers_means_everyone_holds(make: &MakePlanner<'_>) {
    let e = env(SizeClass::Small, 2, 3, 1);
    let robots = e.view(false).robots;
    let view = PlannerView {
        clusters: &[],
        distance_m: &[Vec::new(), Vec::new(), Vec::new()],
        ..e.view(false)
    };
    let mut p = make();
    let d = p.decide(&view);
    assert_eq!(d.len(), 3, "{}", p.name());
    for (r, g) in d.iter().enumerate() {
        assert_eq!(g.cluster, None, "{}", p.name());
        assert_eq!(g.target, robots[r].position());
    }
}

/// A robot "measured" inside a wall (it can reach nothing) holds, and the
/// others still get valid goals.
pub fn a_robot_inside_an_obstacle_breaks_nothing(make: &MakePlanner<'_>) {
    let e = env(SizeClass::Medium, 3, 3, 5);
    let base = e.view(false);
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
    let mut p = make();
    let d = p.decide(&view);
    assert_goals(&view, &d, p.name());
    assert_eq!(d[1].cluster, None, "{}", p.name());
}

/// A whole small-world episode completes above 95 % coverage, and a second
/// run repeats it exactly.
pub fn explores_a_small_world_deterministically(make: &MakePlanner<'_>) {
    let world = Arc::new(World::procedural(SizeClass::Small, 5).expect("world"));
    let run = || {
        let mut p = make();
        let (r, _) = run_episode(
            Arc::clone(&world),
            3,
            9,
            p.as_mut(),
            EnvConfig::default(),
            false,
        )
        .expect("episode");
        r
    };
    let (a, b) = (run(), run());
    assert!(
        a.complete && a.coverage > 0.95,
        "{}: coverage {} in {} steps",
        a.planner,
        a.coverage,
        a.steps
    );
    assert_eq!(
        (a.steps, a.coverage, a.t95, a.total_distance_m),
        (b.steps, b.coverage, b.t95, b.total_distance_m),
        "{}",
        a.planner
    );
}

/// The factory half of the suite: every name a factory lists makes a planner
/// of that name, and an unknown name is a typed error, not a panic.
pub fn factory_makes_every_name_it_lists(factory: &dyn PlannerFactory) {
    let names = factory.names();
    assert!(!names.is_empty(), "a factory lists its planners");
    for name in &names {
        let p = factory
            .create(name, PlannerConfig::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(p.name(), name);
    }
    assert!(matches!(
        factory.create("no-such-planner", PlannerConfig::default()),
        Err(PlannerError::UnknownPlanner(_))
    ));
}

/// Every check of the suite.
pub fn run_all(make: &MakePlanner<'_>) {
    valid_goals_for_every_robot_count(make);
    same_view_same_decisions(make);
    zero_frontiers_means_everyone_holds(make);
    a_robot_inside_an_obstacle_breaks_nothing(make);
    explores_a_small_world_deterministically(make);
}

/// Declares one `#[test]` per check of the suite, each running the check for
/// every `(name, make)` that `$planners` yields (`make`: a closure returning a
/// fresh `Box<dyn Planner>`).
#[macro_export]
macro_rules! planner_conformance_tests {
    ($planners:expr) => {
        $crate::planner_conformance_tests!(@each $planners;
            valid_goals_for_every_robot_count,
            same_view_same_decisions,
            zero_frontiers_means_everyone_holds,
            a_robot_inside_an_obstacle_breaks_nothing,
            explores_a_small_world_deterministically);
    };
    (@each $planners:expr; $($check:ident),*) => {$(
        #[test]
        fn $check() {
            for (name, make) in $planners {
                eprintln!("{name}");
                $crate::conformance::$check(&make);
            }
        }
    )*};
}
