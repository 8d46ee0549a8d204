//! The rollout teacher: clones of the environment continue exactly as the
//! original, a rollout of the base proposal reproduces the base planner's own
//! episode, and the teacher's decision never scores worse than the base's.

use std::sync::Arc;

use aim_eval::{RolloutTeacher, TeacherConfig};
use aim_mapping::generator::SizeClass;
use aim_planners::PlannerConfig;
use aim_sim::{EnvConfig, ExplorationEnv, World};

fn env(class: SizeClass, index: u64, robots: usize) -> ExplorationEnv {
    let world = Arc::new(World::procedural(class, index).expect("world"));
    let cfg = EnvConfig {
        max_steps: 600,
        ..EnvConfig::default()
    };
    ExplorationEnv::reset_sampled(world, robots, 11, cfg).expect("env")
}

fn planner_config() -> PlannerConfig {
    PlannerConfig {
        seed: 11,
        ..PlannerConfig::default()
    }
}

#[test]
fn a_clone_continues_exactly_as_the_original() {
    let mut a = env(SizeClass::Small, 2, 3);
    let mut base = aim_planners::classical("coscan", planner_config()).expect("coscan");
    // Part-way into the episode, with noise streams and supervisor state in use.
    for _ in 0..3 {
        let goals: Vec<_> = base
            .decide(&a.view(false))
            .iter()
            .map(|g| g.target)
            .collect();
        a.step(&goals).expect("step");
    }
    let mut b = a.clone();
    while !a.is_done() {
        let goals: Vec<_> = base
            .decide(&a.view(false))
            .iter()
            .map(|g| g.target)
            .collect();
        let (oa, ob) = (a.step(&goals).expect("step"), b.step(&goals).expect("step"));
        assert_eq!(oa, ob);
        assert_eq!(a.view(false).robots, b.view(false).robots);
    }
    assert!(b.is_done());
    assert_eq!(a.metrics().coverage_curve, b.metrics().coverage_curve);
}

#[test]
fn the_base_proposal_rollout_is_the_base_planners_episode() {
    let start = env(SizeClass::Small, 3, 4);
    let teacher = RolloutTeacher::new(TeacherConfig::default(), planner_config()).expect("teacher");
    let mut base = aim_planners::classical("coscan", planner_config()).expect("coscan");
    let first = base.decide(&start.view(false));
    let predicted = teacher.rollout(&start, &first);
    let mut e = start.clone();
    let mut goals: Vec<_> = first.iter().map(|g| g.target).collect();
    loop {
        e.step(&goals).expect("step");
        if e.coverage() >= 0.95 || e.is_done() {
            break;
        }
        goals = base
            .decide(&e.view(false))
            .iter()
            .map(|g| g.target)
            .collect();
    }
    assert!(e.coverage() >= 0.95, "the base planner reaches 95 %");
    let steps = e.step_count() - start.step_count();
    assert_eq!(predicted, steps as f64);
}

#[test]
fn the_teacher_never_scores_worse_than_its_base() {
    let mut e = env(SizeClass::Medium, 1, 3);
    let teacher = RolloutTeacher::new(
        TeacherConfig {
            candidates: 2,
            ..TeacherConfig::default()
        },
        planner_config(),
    )
    .expect("teacher");
    for _ in 0..4 {
        if e.is_done() {
            break;
        }
        let view = e.view(false);
        let advice = teacher.advise(&e);
        assert!(advice.score <= advice.base_score);
        assert_eq!(advice.robots.len(), 3);
        assert!(advice.rollouts <= 1 + 3 * 2);
        for (r, robot) in advice.robots.iter().enumerate() {
            assert!(robot.scores.len() <= 3);
            if let Some(c) = robot.chosen {
                assert!(view.reachable(r, c));
                assert!(robot.scores.iter().any(|&(k, _)| k == c));
                assert_eq!(advice.decision[r], view.goal_for(c));
            }
        }
        // The kept decision scores what its rollout says.
        assert_eq!(teacher.rollout(&e, &advice.decision), advice.score);
        let goals: Vec<_> = advice.decision.iter().map(|g| g.target).collect();
        e.step(&goals).expect("step");
    }
}

#[test]
fn an_unknown_base_planner_is_an_error() {
    let cfg = TeacherConfig {
        base: "oracle".into(),
        ..TeacherConfig::default()
    };
    assert!(RolloutTeacher::new(cfg, planner_config()).is_err());
}
