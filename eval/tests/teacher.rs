//! The rollout teacher: clones of the environment continue exactly as the
//! original, a rollout of the base proposal reproduces the base planner's own
//! episode, and the teacher's decision never scores worse than the base's.

use std::sync::Arc;

use aim_eval::{RolloutTarget, RolloutTeacher, RolloutWorld, TeacherConfig};
use aim_mapping::generator::SizeClass;
use aim_planners::{Classical, PlannerConfig, PlannerFactory};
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
fn a_rollout_scored_on_the_remaining_space_covers_95_percent_of_it() {
    // In the peeked world, mid-episode: the known space is a large share of
    // that world, so 95 % of it is near and 95 % of the rest is farther.
    let mut e = env(SizeClass::Medium, 2, 3);
    let mut base = aim_planners::classical("coscan", planner_config()).expect("coscan");
    for _ in 0..6 {
        let goals: Vec<_> = base
            .decide(&e.view(false))
            .iter()
            .map(|g| g.target)
            .collect();
        e.step(&goals).expect("step");
    }
    let world = e.peeked(3.0).expect("peeked");
    let start_coverage = world.coverage();
    assert!(
        start_coverage > 0.3 && start_coverage < 0.95,
        "{start_coverage}"
    );
    let decision = base.decide(&world.view(false));
    let teacher = |target| {
        RolloutTeacher::new(
            TeacherConfig {
                target: Some(target),
                ..TeacherConfig::default()
            },
            planner_config(),
        )
        .expect("teacher")
    };
    let score = |target| teacher(target).rollout(&world, &decision);

    // Step the base planner by hand: the steps to 95 % of the world and to
    // 95 % of what was unexplored, and the area under the uncovered share
    // counted in steps and in decisions.
    let goal_coverage = start_coverage + 0.95 * (1.0 - start_coverage);
    let (mut to_total, mut to_remaining) = (None, None);
    let (mut area, mut decision_area, mut last) = (0.0, 0.0, world.step_count());
    let mut sim = world.clone();
    let mut goals: Vec<_> = decision.iter().map(|g| g.target).collect();
    while to_remaining.is_none() {
        sim.step(&goals).expect("step");
        assert!(!sim.is_done() || sim.coverage() >= goal_coverage);
        let steps = (sim.step_count() - world.step_count()) as f64;
        let uncovered = (1.0 - sim.coverage()) / (1.0 - start_coverage);
        area += uncovered * (sim.step_count() - last) as f64;
        decision_area += uncovered;
        last = sim.step_count();
        if to_total.is_none() && sim.coverage() >= 0.95 {
            to_total = Some(steps);
        }
        if sim.coverage() >= goal_coverage {
            to_remaining = Some(steps);
        }
        goals = base
            .decide(&sim.view(false))
            .iter()
            .map(|g| g.target)
            .collect();
    }
    let (to_total, to_remaining) = (to_total.expect("95 %"), to_remaining.expect("reached"));
    assert_eq!(score(RolloutTarget::Total), to_total);
    assert_eq!(score(RolloutTarget::Remaining), to_remaining);
    assert!(to_remaining > to_total, "{to_remaining} vs {to_total}");
    let by_area = score(RolloutTarget::Area);
    assert!((by_area - area).abs() < 1e-9, "{by_area} vs {area}");
    // Each step adds a share below one: the area is below the steps.
    assert!(by_area > 0.0 && by_area < to_remaining);
    let by_decisions = score(RolloutTarget::DecisionArea);
    assert!((by_decisions - decision_area).abs() < 1e-9);
    // A horizon takes more than one step: fewer terms than the steps'.
    assert!(by_decisions > 0.0 && by_decisions < by_area);
    // A discount weighs the later terms less.
    let discounted = RolloutTeacher::new(
        TeacherConfig {
            target: Some(RolloutTarget::Area),
            area_discount: 0.9,
            ..TeacherConfig::default()
        },
        planner_config(),
    )
    .expect("teacher")
    .rollout(&world, &decision);
    assert!(discounted > 0.0 && discounted < by_area);
    for bad in [0.0, 1.5, f64::NAN] {
        let cfg = TeacherConfig {
            area_discount: bad,
            ..TeacherConfig::default()
        };
        assert!(RolloutTeacher::new(cfg, planner_config()).is_err(), "{bad}");
    }

    for (text, target) in [
        ("total", RolloutTarget::Total),
        ("remaining", RolloutTarget::Remaining),
        ("area", RolloutTarget::Area),
        ("decision-area", RolloutTarget::DecisionArea),
    ] {
        assert_eq!(text.parse::<RolloutTarget>(), Ok(target));
        // A config file spells it as the command line does.
        let json = format!("{text:?}");
        assert_eq!(
            serde_json::from_str::<RolloutTarget>(&json).ok(),
            Some(target)
        );
    }
    assert!("t95".parse::<RolloutTarget>().is_err());

    // Each world's default: the area in a predicted world, T95 elsewhere.
    let row = |name| TeacherConfig::for_row(name).expect(name).target();
    assert_eq!(row("predict-coscan"), RolloutTarget::Area);
    for name in ["rollout-coscan", "lookahead-coscan", "peek-coscan"] {
        assert_eq!(row(name), RolloutTarget::Total, "{name}");
    }
    // And its candidates: five per robot in a predicted world, three
    // elsewhere (the config's own default).
    let candidates = |name| TeacherConfig::for_row(name).expect(name).candidates;
    assert_eq!(candidates("predict-coscan"), 5);
    for name in ["rollout-coscan", "lookahead-coscan", "peek-coscan"] {
        assert_eq!(
            candidates(name),
            TeacherConfig::default().candidates,
            "{name}"
        );
        assert_eq!(candidates(name), 3, "{name}");
    }
    let predicted = TeacherConfig {
        world: RolloutWorld::Predicted,
        ..TeacherConfig::default()
    };
    assert_eq!(predicted.target(), RolloutTarget::Area);
    let pinned = TeacherConfig {
        target: Some(RolloutTarget::Total),
        ..predicted
    };
    assert_eq!(pinned.target(), RolloutTarget::Total);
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
fn a_second_round_of_the_search_keeps_the_first_or_improves_it() {
    let mut e = env(SizeClass::Medium, 1, 4);
    let teacher = |passes| {
        RolloutTeacher::new(
            TeacherConfig {
                candidates: 2,
                passes,
                ..TeacherConfig::default()
            },
            planner_config(),
        )
        .expect("teacher")
    };
    let (one, two) = (teacher(1), teacher(2));
    let mut improved = 0;
    for _ in 0..6 {
        if e.is_done() {
            break;
        }
        let (a, b) = (one.advise(&e), two.advise(&e));
        // The second round starts from the first round's decision.
        assert_eq!(a.base_score, b.base_score);
        assert!(b.score <= a.score, "{} > {}", b.score, a.score);
        assert!(b.rollouts >= a.rollouts);
        if b.score < a.score {
            improved += 1;
            assert!(b.rollouts > a.rollouts);
        } else {
            assert_eq!(a.decision, b.decision);
        }
        assert_eq!(two.rollout(&e, &b.decision), b.score);
        let goals: Vec<_> = b.decision.iter().map(|g| g.target).collect();
        e.step(&goals).expect("step");
    }
    eprintln!("the second round improved {improved} of the decisions");
    let cfg = TeacherConfig {
        passes: 0,
        ..TeacherConfig::default()
    };
    assert!(RolloutTeacher::new(cfg, planner_config()).is_err());
}

#[test]
fn a_search_with_a_margin_keeps_only_trials_that_lead_by_it() {
    let mut e = env(SizeClass::Medium, 1, 4);
    let margin = 0.05;
    let guarded = RolloutTeacher::new(
        TeacherConfig {
            candidates: 3,
            margin,
            ..TeacherConfig::default()
        },
        planner_config(),
    )
    .expect("teacher");
    let mut moved = 0;
    for _ in 0..6 {
        if e.is_done() {
            break;
        }
        let b = guarded.advise(&e);
        assert!(b.score <= b.base_score);
        // Every kept trial lowered the score by more than the margin of
        // the score it replaced, so a search that left the base proposal
        // leads it by at least the margin.
        if b.score < b.base_score {
            assert!(
                b.score < b.base_score * (1.0 - margin),
                "{} against the base's {}",
                b.score,
                b.base_score
            );
        }
        // A robot keeps a trial only when it leads the score the robot
        // started from (its proposal's, listed first) by the margin.
        for robot in &b.robots {
            let Some(proposal) = robot.proposal else {
                continue;
            };
            assert_eq!(robot.scores[0].0, proposal);
            if robot.chosen == Some(proposal) {
                continue;
            }
            let start = robot.scores[0].1;
            let kept = robot
                .scores
                .iter()
                .find(|(c, _)| Some(*c) == robot.chosen)
                .expect("the kept trial is scored")
                .1;
            assert!(kept < start * (1.0 - margin), "{kept} against {start}");
            moved += 1;
        }
        assert_eq!(guarded.rollout(&e, &b.decision), b.score);
        let goals: Vec<_> = b.decision.iter().map(|g| g.target).collect();
        e.step(&goals).expect("step");
    }
    eprintln!("{moved} robots moved off the base proposal with the margin");
    assert!(
        moved > 0,
        "no robot left its proposal: the margin rule went untested"
    );
    for bad in [-0.1, 1.0, f64::NAN] {
        let cfg = TeacherConfig {
            margin: bad,
            ..TeacherConfig::default()
        };
        let Err(err) = RolloutTeacher::new(cfg, planner_config()) else {
            panic!("margin {bad} was accepted");
        };
        assert!(err.to_string().contains("margin"), "{err}");
    }
}

#[test]
fn a_committed_rollout_keeps_each_robots_frontier_until_it_is_gone() {
    let mut e = env(SizeClass::Medium, 2, 3);
    // Step into the episode so that there are several frontiers.
    let mut coscan = Classical
        .create("coscan", planner_config())
        .expect("planner");
    for _ in 0..2 {
        let goals: Vec<_> = coscan
            .decide(&e.view(false))
            .iter()
            .map(|g| g.target)
            .collect();
        e.step(&goals).expect("step");
    }
    let view = e.view(false);
    // A frontier is kept where a reachable cluster is, and followed to the
    // nearest one within the radius; it is gone far from every cluster and
    // for a robot that can reach none there.
    let mut checked = 0;
    for c in 0..view.clusters.len() {
        let at = view.cluster_centre(c);
        for r in 0..view.robots.len() {
            let kept = aim_eval::teacher::kept_frontier(&view, r, at);
            if view.reachable(r, c) {
                assert_eq!(kept, Some(at), "robot {r}, cluster {c}");
                checked += 1;
            } else if let Some(p) = kept {
                assert!(p.distance_m(at) <= aim_eval::teacher::COMMIT_RADIUS_M);
            }
        }
    }
    assert!(checked > 0, "no reachable cluster to keep");
    let far = aim_mapping::WorldPoint::new(-1.0e4, -1.0e4);
    assert_eq!(aim_eval::teacher::kept_frontier(&view, 0, far), None);

    // The search on committed rollouts keeps its guarantee on them, and
    // committing changes what a rollout scores.
    let teacher = |commit| {
        RolloutTeacher::new(
            TeacherConfig {
                candidates: 2,
                commit,
                ..TeacherConfig::default()
            },
            planner_config(),
        )
        .expect("teacher")
    };
    let (plain, committed) = (teacher(false), teacher(true));
    let mut differ = 0;
    for _ in 0..4 {
        if e.is_done() {
            break;
        }
        let a = committed.advise(&e);
        assert!(a.score <= a.base_score);
        assert_eq!(committed.rollout(&e, &a.decision), a.score);
        if plain.rollout(&e, &a.decision) != a.score {
            differ += 1;
        }
        let goals: Vec<_> = a.decision.iter().map(|g| g.target).collect();
        e.step(&goals).expect("step");
    }
    assert!(differ > 0, "committing never changed a rollout");
}

/// `hold` keeps the frontier only of a robot the scored decision moves off
/// the base's proposal: the proposal itself rolls out as without it, a
/// trial otherwise, and not as a committed one (which keeps every robot's).
#[test]
fn a_held_rollout_keeps_only_the_frontier_of_a_robot_moved_off_the_proposal() {
    let mut e = env(SizeClass::Medium, 2, 3);
    let teacher = |commit, hold| {
        RolloutTeacher::new(
            TeacherConfig {
                candidates: 2,
                commit,
                hold,
                ..TeacherConfig::default()
            },
            planner_config(),
        )
        .expect("teacher")
    };
    let (plain, committed, held) = (
        teacher(false, false),
        teacher(true, false),
        teacher(false, true),
    );
    let (mut off_plain, mut off_committed, mut tried) = (0, 0, 0);
    for _ in 0..4 {
        if e.is_done() {
            break;
        }
        let view = e.view(false);
        // The teacher's base is a new planner at every decision.
        let proposal = Classical
            .create("coscan", planner_config())
            .expect("planner")
            .decide(&view);
        assert_eq!(held.rollout(&e, &proposal), plain.rollout(&e, &proposal));
        // Robot 0 sent to each other frontier it can reach.
        let current = proposal[0]
            .cluster
            .and_then(|id| view.clusters.iter().position(|c| c.id == id));
        for c in (0..view.clusters.len()).filter(|&c| view.reachable(0, c) && Some(c) != current) {
            let mut trial = proposal.clone();
            trial[0] = view.goal_for(c);
            let h = held.rollout(&e, &trial);
            tried += 1;
            off_plain += usize::from(h != plain.rollout(&e, &trial));
            off_committed += usize::from(h != committed.rollout(&e, &trial));
        }
        let a = held.advise(&e);
        assert!(a.score <= a.base_score);
        assert_eq!(held.rollout(&e, &a.decision), a.score);
        let goals: Vec<_> = a.decision.iter().map(|g| g.target).collect();
        e.step(&goals).expect("step");
    }
    assert!(tried > 0, "no trial to hold");
    assert!(off_plain > 0, "holding never changed a trial's rollout");
    assert!(
        off_committed > 0,
        "holding one robot was always committing all"
    );
}

#[test]
fn an_exchange_of_two_robots_frontiers_is_kept_only_when_it_scores_lower() {
    let mut e = env(SizeClass::Medium, 1, 4);
    let teacher = |swaps| {
        RolloutTeacher::new(
            TeacherConfig {
                candidates: 2,
                swaps,
                ..TeacherConfig::default()
            },
            planner_config(),
        )
        .expect("teacher")
    };
    let (plain, swapping) = (teacher(false), teacher(true));
    let mut exchanged = 0;
    for _ in 0..6 {
        if e.is_done() {
            break;
        }
        let (a, b) = (plain.advise(&e), swapping.advise(&e));
        assert_eq!(a.base_score, b.base_score);
        // Every exchange of the one round is a trial on the same decision.
        let pairs = aim_eval::teacher::swap_pairs(&a.decision);
        assert_eq!(b.rollouts, a.rollouts + pairs.len());
        assert!(b.score <= a.score, "{} > {}", b.score, a.score);
        if b.score < a.score {
            // The kept decision is the search's with one pair exchanged.
            let one_exchange = pairs.iter().any(|&(x, y)| {
                let mut d = a.decision.clone();
                d.swap(x, y);
                d == b.decision
            });
            assert!(one_exchange, "{:?} against {:?}", b.decision, a.decision);
            exchanged += 1;
        } else {
            assert_eq!(a.decision, b.decision);
        }
        let kept: Vec<_> = b.decision.iter().map(|g| g.cluster).collect();
        let view = e.view(false);
        for (advice, c) in b.robots.iter().zip(kept) {
            let id = advice.chosen.map(|i| view.clusters[i].id);
            assert_eq!(id, c, "a robot's advice names its kept frontier");
        }
        assert_eq!(swapping.rollout(&e, &b.decision), b.score);
        let goals: Vec<_> = b.decision.iter().map(|g| g.target).collect();
        e.step(&goals).expect("step");
    }
    eprintln!("an exchange was kept in {exchanged} of the decisions");
}

#[test]
fn distinct_candidates_leave_out_the_other_robots_frontiers() {
    let mut e = env(SizeClass::Medium, 1, 4);
    let teacher = RolloutTeacher::new(
        TeacherConfig {
            candidates: 3,
            distinct: true,
            ..TeacherConfig::default()
        },
        planner_config(),
    )
    .expect("teacher");
    let mut tried = 0;
    for _ in 0..6 {
        if e.is_done() {
            break;
        }
        let b = teacher.advise(&e);
        assert!(b.score <= b.base_score);
        // At robot r's turn the robots before it hold their kept choices
        // and the robots after it the base proposal.
        for (r, robot) in b.robots.iter().enumerate() {
            let taken: Vec<usize> = (0..b.robots.len())
                .filter(|&o| o != r)
                .filter_map(|o| {
                    if o < r {
                        b.robots[o].chosen
                    } else {
                        b.robots[o].proposal
                    }
                })
                .collect();
            let current = robot.proposal.map_or(0, |_| 1);
            for (c, _) in &robot.scores[current..] {
                assert!(!taken.contains(c), "robot {r} tried robot-held cluster {c}");
                tried += 1;
            }
        }
        assert_eq!(teacher.rollout(&e, &b.decision), b.score);
        let goals: Vec<_> = b.decision.iter().map(|g| g.target).collect();
        e.step(&goals).expect("step");
    }
    assert!(tried > 0, "no candidate was tried");
}

#[test]
fn a_search_from_other_planners_decisions_is_no_worse_than_any_of_them() {
    let mut e = env(SizeClass::Medium, 1, 4);
    let cfg = |starts: &[&str]| TeacherConfig {
        candidates: 2,
        starts: starts.iter().map(|s| s.to_string()).collect(),
        ..TeacherConfig::default()
    };
    let plain = RolloutTeacher::new(cfg(&[]), planner_config()).expect("teacher");
    let started =
        RolloutTeacher::new(cfg(&["hungarian", "nearest"]), planner_config()).expect("teacher");
    let mut moved = 0;
    for _ in 0..5 {
        if e.is_done() {
            break;
        }
        let (a, b) = (plain.advise(&e), started.advise(&e));
        assert_eq!(
            a.base_score, b.base_score,
            "the base proposal is scored alike"
        );
        assert!(b.rollouts >= 3, "the base and one rollout per start");
        // The search never ends above a start's decision or the base's.
        let view = e.view(false);
        for name in ["hungarian", "nearest"] {
            let d = Classical
                .create(name, planner_config())
                .expect("planner")
                .decide(&view);
            let s = started.rollout(&e, &d);
            assert!(b.score <= s, "{name}: {} > {s}", b.score);
        }
        assert!(b.score <= b.base_score);
        assert_eq!(started.rollout(&e, &b.decision), b.score);
        if b.decision != a.decision {
            moved += 1;
        }
        let goals: Vec<_> = b.decision.iter().map(|g| g.target).collect();
        e.step(&goals).expect("step");
    }
    eprintln!("the starts changed {moved} of the decisions");
    assert!(RolloutTeacher::new(cfg(&["oracle"]), planner_config()).is_err());
}

#[test]
fn an_area_rollout_at_its_cap_scores_the_area_so_far() {
    let e = env(SizeClass::Medium, 1, 4);
    let teacher = |rollout_steps| {
        RolloutTeacher::new(
            TeacherConfig {
                target: Some(RolloutTarget::Area),
                rollout_steps,
                ..TeacherConfig::default()
            },
            planner_config(),
        )
        .expect("teacher")
    };
    let decision = Classical
        .create("coscan", planner_config())
        .expect("coscan")
        .decide(&e.view(false));
    let (short, long, whole) = (teacher(20), teacher(60), teacher(0));
    let (a, b, c) = (
        short.rollout(&e, &decision),
        long.rollout(&e, &decision),
        whole.rollout(&e, &decision),
    );
    // Every term is a share in [0, 1]: the area grows with the cap and is
    // at most one per step; 20 steps do not cover 95 % of a medium world.
    assert!(a > 0.0 && a <= 20.0 + 15.0, "{a}");
    assert!(a < b && b <= c, "{a} {b} {c}");
}

/// A capped search scores every trial with one cap, lengthened by the
/// drive to the farthest frontier a robot tries, so that no trial is scored
/// before its robot can get to its frontier; the advice's score is a
/// rollout with that cap.
#[test]
fn a_capped_search_lets_every_robot_reach_the_frontiers_it_tries() {
    let (_world, _starts, _cfg, a) = first_scans();
    let view = a.view(false);
    let step_m = a.motion().step_m;
    let cfg = TeacherConfig {
        target: Some(RolloutTarget::Area),
        rollout_steps: 8,
        ..TeacherConfig::default()
    };
    let teacher = RolloutTeacher::new(cfg.clone(), planner_config()).expect("teacher");
    let cap = teacher.search_rollout_steps(&view, step_m);
    // The farthest robot's `candidates + 1`-th nearest reachable frontier.
    let farthest_m = (0..view.robots.len())
        .filter_map(|r| {
            let mut d: Vec<f64> = view.distance_m[r]
                .iter()
                .copied()
                .filter(|d| d.is_finite())
                .collect();
            d.sort_by(f64::total_cmp);
            d.get(cfg.candidates).or(d.last()).copied()
        })
        .fold(0.0, f64::max);
    assert!(farthest_m > 0.0);
    assert_eq!(cap, 8 + (farthest_m / step_m).ceil() as u64);
    let advice = teacher.advise(&a);
    assert!(advice.rollouts > 1);
    let at_cap = RolloutTeacher::new(
        TeacherConfig {
            rollout_steps: cap,
            ..cfg
        },
        planner_config(),
    )
    .expect("teacher");
    assert_eq!(at_cap.rollout(&a, &advice.decision), advice.score);
    let uncapped =
        RolloutTeacher::new(TeacherConfig::default(), planner_config()).expect("teacher");
    assert_eq!(
        uncapped.search_rollout_steps(&view, step_m),
        0,
        "no cap, none"
    );
}

/// The cluster robot `r` can reach nearest its goal of the previous
/// decision, within the commit radius: its last frontier, if still there.
fn last_frontier(view: &aim_planners::PlannerView<'_>, r: usize) -> Option<usize> {
    let at = *view.goal_history.last()?.get(r)?;
    (0..view.clusters.len())
        .filter(|&c| view.reachable(r, c))
        .map(|c| (view.cluster_centre(c).distance_m(at), c))
        .filter(|(d, _)| *d <= aim_eval::COMMIT_RADIUS_M)
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
        .map(|(_, c)| c)
}

#[test]
fn a_robot_keeps_its_last_frontier_against_the_proposal_on_a_tie() {
    let mut e = env(SizeClass::Medium, 1, 4);
    let teacher = RolloutTeacher::new(
        TeacherConfig {
            keep_last: true,
            target: Some(RolloutTarget::Area),
            rollout_steps: 4,
            ..TeacherConfig::default()
        },
        planner_config(),
    )
    .expect("teacher");
    let (mut tried, mut kept_on_tie) = (0, 0);
    for _ in 0..12 {
        if e.is_done() {
            break;
        }
        let b = teacher.advise(&e);
        assert!(b.score <= b.base_score);
        let view = e.view(false);
        for (r, robot) in b.robots.iter().enumerate() {
            let Some(proposal) = robot.proposal else {
                continue;
            };
            // The robot starts from its proposal, listed first ...
            assert_eq!(robot.scores[0].0, proposal);
            let Some(last) = last_frontier(&view, r).filter(|&c| c != proposal) else {
                continue;
            };
            // ... tries its last frontier next ...
            let (c, s) = robot.scores[1];
            assert_eq!(c, last, "robot {r}'s last frontier is its first trial");
            tried += 1;
            let start = robot.scores[0].1;
            // ... and keeps it unless it scores worse; a later trial must
            // score lower still.
            let later_lower = robot.scores[2..].iter().any(|&(_, t)| t < s.min(start));
            if s <= start && !later_lower {
                assert_eq!(robot.chosen, Some(last), "robot {r}: {:?}", robot.scores);
                kept_on_tie += usize::from(s == start);
            }
            if s > start {
                assert_ne!(robot.chosen, Some(last), "robot {r}: {:?}", robot.scores);
            }
        }
        let goals: Vec<_> = b.decision.iter().map(|g| g.target).collect();
        e.step(&goals).expect("step");
    }
    eprintln!("{tried} last frontiers tried, {kept_on_tie} kept on a tie");
    assert!(kept_on_tie > 0, "no tie was kept: the rule went untested");
    // Without history (the first decision) the rule changes nothing.
    let fresh = env(SizeClass::Medium, 1, 4);
    let plain = RolloutTeacher::new(
        TeacherConfig {
            target: Some(RolloutTarget::Area),
            rollout_steps: 4,
            ..TeacherConfig::default()
        },
        planner_config(),
    )
    .expect("teacher");
    assert_eq!(
        teacher.advise(&fresh).decision,
        plain.advise(&fresh).decision
    );
}

#[test]
fn an_unknown_base_planner_is_an_error() {
    let cfg = TeacherConfig {
        base: "oracle".into(),
        ..TeacherConfig::default()
    };
    assert!(RolloutTeacher::new(cfg, planner_config()).is_err());
}

/// A medium world, three starts, and the episode after its first scans.
fn first_scans() -> (World, Vec<aim_mapping::Pose2>, EnvConfig, ExplorationEnv) {
    let world = World::procedural(SizeClass::Medium, 1).expect("world");
    let starts = world.sample_starts(3, 11).expect("starts");
    let cfg = EnvConfig {
        max_steps: 600,
        ..EnvConfig::default()
    };
    let env = ExplorationEnv::reset(Arc::new(world.clone()), &starts, 11, cfg).expect("env");
    (world, starts, cfg, env)
}

/// Whether a cell within `cells` (Chebyshev) of cell `i` is known free.
fn near_free(joint: &aim_mapping::OccupancyGrid, i: usize, cells: i32) -> bool {
    let g = joint.geometry();
    let c = g.cell_at_index(i);
    (-cells..=cells).any(|dy| {
        (-cells..=cells).any(|dx| {
            joint.get(aim_mapping::Cell::new(c.x + dx, c.y + dy)) == aim_mapping::CellState::Free
        })
    })
}

/// The lookahead teacher's world is the joint map with unknown space near
/// known free space free and the rest obstacles, and its advice depends on
/// nothing the robots have not seen: two worlds that differ only where no
/// robot has looked (every unseen room beyond 4 m of the starts walled off in
/// the second) get the same imagined world and the same advice, while the
/// clairvoyant teacher tells them apart.
#[test]
fn the_lookahead_teacher_reads_only_what_the_robots_know() {
    use aim_mapping::CellState;
    let (world, starts, cfg, a) = first_scans();
    let joint = a.view(false).joint.clone();
    let g = *joint.geometry();
    let far = |i: usize| {
        let p = g.center_of(g.cell_at_index(i));
        starts.iter().all(|s| s.position().distance_m(p) > 4.0)
    };
    let mut truth = world.truth.clone();
    let mut walled_off = 0;
    for (i, (t, &j)) in truth.cells_mut().iter_mut().zip(joint.cells()).enumerate() {
        if *t == CellState::Free && j == CellState::Unknown && far(i) {
            *t = CellState::Occupied;
            walled_off += 1;
        }
    }
    assert!(
        walled_off > 1000,
        "{walled_off} unseen free cells walled off"
    );
    let other = Arc::new(World::new("other".into(), truth, None));
    let b = ExplorationEnv::reset(other, &starts, 11, cfg).expect("env");
    assert_eq!(b.view(false).joint, &joint, "the first scans see the same");
    assert!(a.coverage() < b.coverage(), "the truths differ");

    let horizon_m = TeacherConfig::default().imagined_horizon_m;
    let (ia, ib) = (
        a.imagined(horizon_m).expect("imagined"),
        b.imagined(horizon_m).expect("imagined"),
    );
    // Known cells as known; unknown ones free next to known free space,
    // obstacles far from it.
    let g = *joint.geometry();
    let imagined = ia.world().truth.cells();
    let near_free = |i: usize, cells: i32| near_free(&joint, i, cells);
    let (mut freed, mut walled) = (0, 0);
    for (i, (&t, &j)) in imagined.iter().zip(joint.cells()).enumerate() {
        if j != CellState::Unknown {
            assert_eq!(t, j, "known cell {i}");
        } else if near_free(i, 1) {
            assert_eq!(t, CellState::Free, "unknown cell {i} next to free space");
            freed += 1;
        } else if !near_free(i, 2 * (horizon_m / g.resolution_m) as i32) {
            assert_eq!(t, CellState::Occupied, "far unknown cell {i}");
            walled += 1;
        }
        assert_ne!(t, CellState::Unknown);
    }
    assert!(freed > 0 && walled > 0, "freed {freed}, walled {walled}");
    assert_eq!(ia.world().truth, ib.world().truth);
    assert_eq!(ia.explorable(), ib.explorable());
    assert_eq!(ia.coverage(), ib.coverage());
    let privileged = ia.view(true).privileged.expect("privileged part");
    assert_eq!(privileged.truth, &ia.world().truth);
    assert_eq!(ia.view(false).clusters, a.view(false).clusters);
    assert_eq!(ia.step_count(), a.step_count());
    assert!(ia.coverage() > 0.0 && ia.coverage() < 0.95);

    let lookahead = TeacherConfig::for_row("lookahead-coscan").expect("a teacher row");
    assert_eq!(lookahead.world, RolloutWorld::Imagined);
    assert_eq!(
        TeacherConfig::for_row("rollout-coscan").map(|t| t.world),
        Some(RolloutWorld::Truth)
    );
    assert!(TeacherConfig::for_row("coscan").is_none());
    let teacher = RolloutTeacher::new(lookahead, planner_config()).expect("teacher");
    let (da, db) = (teacher.advise(&a), teacher.advise(&b));
    assert_eq!(da.decision, db.decision);
    assert_eq!(da.score, db.score);
    assert!(da.score.is_finite() && da.score <= da.base_score);
    // It scores in the imagined world, not the truth.
    assert_eq!(teacher.rollout(&ia, &da.decision), da.score);
    // The control: the clairvoyant teacher's scores see the walls.
    let clairvoyant =
        RolloutTeacher::new(TeacherConfig::default(), planner_config()).expect("teacher");
    assert_ne!(clairvoyant.advise(&a).score, clairvoyant.advise(&b).score);
    // A bad horizon is refused when the teacher is made.
    let bad = TeacherConfig {
        imagined_horizon_m: f64::NAN,
        ..TeacherConfig::for_row("lookahead-coscan").expect("row")
    };
    assert!(RolloutTeacher::new(bad, planner_config()).is_err());
    assert!(a.imagined(-1.0).is_err());
}

/// The peek teacher's world is the joint map with the ground truth revealed
/// near known free space (and nothing behind a revealed wall, nothing far
/// away): unlike the lookahead's, it tells apart two worlds that differ just
/// past the frontiers.
#[test]
fn the_peek_teacher_sees_the_truth_just_past_the_frontiers() {
    use aim_mapping::CellState;
    let (world, starts, cfg, a) = first_scans();
    let joint = a.view(false).joint.clone();
    let g = *joint.geometry();
    let horizon_m = TeacherConfig::default().imagined_horizon_m;
    let peeked = a.peeked(horizon_m).expect("peeked");
    // The oracle: breadth first from known free cells through unknown
    // cells, at most the horizon deep, either through truly free cells only
    // (what the peek must reveal) or through every unknown cell (what an
    // x-ray of the same depth would).
    let depth = (horizon_m / g.resolution_m).round() as usize;
    let within = |passable: &dyn Fn(usize) -> bool| {
        let mut seen: Vec<bool> = joint
            .cells()
            .iter()
            .map(|&c| c == CellState::Free)
            .collect();
        let mut ring: Vec<usize> = (0..seen.len()).filter(|&i| seen[i]).collect();
        for _ in 0..depth {
            let mut next = Vec::new();
            for i in ring {
                let c = g.cell_at_index(i);
                for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                    if let Some(n) = g.index(aim_mapping::Cell::new(c.x + dx, c.y + dy)) {
                        if !seen[n] && joint.cells()[n] == CellState::Unknown && passable(n) {
                            seen[n] = true;
                            next.push(n);
                        }
                    }
                }
            }
            ring = next;
        }
        seen
    };
    let truly_free = |i: usize| world.truth.cells()[i] == CellState::Free;
    let revealed_oracle = within(&truly_free);
    let xray = within(&|_| true);
    let (mut revealed, mut behind_walls) = (0, 0);
    for (i, (&p, &j)) in peeked
        .world()
        .truth
        .cells()
        .iter()
        .zip(joint.cells())
        .enumerate()
    {
        if j != CellState::Unknown {
            assert_eq!(p, j, "known cell {i}");
            continue;
        }
        let expected = if revealed_oracle[i] {
            CellState::Free
        } else {
            CellState::Occupied
        };
        assert_eq!(p, expected, "unknown cell {i}");
        revealed += usize::from(revealed_oracle[i]);
        behind_walls += usize::from(xray[i] && truly_free(i) && !revealed_oracle[i]);
    }
    assert!(
        revealed > 100 && behind_walls > 10,
        "revealed {revealed}, free but behind walls {behind_walls}"
    );
    // Walling off the unseen free cells the peek revealed changes what it
    // sees, not what the robots know or imagine.
    let mut truth = world.truth.clone();
    for ((t, &p), &j) in truth
        .cells_mut()
        .iter_mut()
        .zip(peeked.world().truth.cells())
        .zip(joint.cells())
    {
        if p == CellState::Free && j == CellState::Unknown {
            *t = CellState::Occupied;
        }
    }
    let b = ExplorationEnv::reset(
        Arc::new(World::new("b".into(), truth, None)),
        &starts,
        11,
        cfg,
    )
    .expect("env");
    assert_eq!(b.view(false).joint, &joint, "the first scans see the same");
    assert_eq!(
        a.imagined(horizon_m).expect("imagined").world().truth,
        b.imagined(horizon_m).expect("imagined").world().truth
    );
    assert_ne!(
        peeked.world().truth,
        b.peeked(horizon_m).expect("peeked").world().truth
    );
    let row = TeacherConfig::for_row("peek-coscan").expect("a teacher row");
    assert_eq!(row.world, RolloutWorld::Peeked);
    assert_eq!(aim_eval::row_base("peek-coscan"), Some("coscan"));
    let teacher = RolloutTeacher::new(row, planner_config()).expect("teacher");
    let advice = teacher.advise(&a);
    assert!(advice.score.is_finite() && advice.score <= advice.base_score);
    assert_eq!(teacher.rollout(&peeked, &advice.decision), advice.score);
    assert!(a.peeked(f64::INFINITY).is_err());
}

/// A predictor that answers from a fixed grid (the truth, or every cell
/// free), or with the wrong number of cells.
#[derive(Debug)]
struct Fixed {
    free: Vec<bool>,
    horizon_m: f64,
    resolution_m: f64,
}

/// Whether each cell of `world` is truly free: a perfect predictor's answer.
fn truly_free(world: &World) -> Vec<bool> {
    world
        .truth
        .cells()
        .iter()
        .map(|&c| c == aim_mapping::CellState::Free)
        .collect()
}

impl Fixed {
    fn new(free: Vec<bool>) -> Self {
        Self {
            free,
            horizon_m: TeacherConfig::default().imagined_horizon_m,
            resolution_m: aim_sim::world::WORLD_RESOLUTION_M,
        }
    }
}

impl aim_sim::OccupancyPredictor for Fixed {
    fn name(&self) -> &str {
        "fixed"
    }
    fn horizon_m(&self) -> f64 {
        self.horizon_m
    }
    fn resolution_m(&self) -> f64 {
        self.resolution_m
    }
    fn predict_free(
        &self,
        _joint: &aim_mapping::OccupancyGrid,
    ) -> Result<Vec<bool>, aim_sim::SimError> {
        Ok(self.free.clone())
    }
}

/// Past the band of the predictor it wraps, `BeyondBand::optimistic`
/// believes unknown space free: on an optimist it is the optimistic
/// imagination of the longer horizon, and on a perfect predictor it keeps
/// every cell the peek calls free and adds free cells past the predictor's
/// band, and keeps every wall of the band. With an outer predictor that
/// calls everything free it is the same, by flags and by probabilities; an
/// outer predictor that does not reach or reads another grid, or a band
/// that is not positive, is refused.
#[test]
fn past_the_prediction_the_optimistic_band_is_free() {
    use aim_mapping::CellState;
    let (world, _starts, _cfg, a) = first_scans();
    let h = TeacherConfig::default().imagined_horizon_m;
    let beyond_m = 1.5;
    let n = truly_free(&world).len();
    let wrap = |inner: Fixed| {
        aim_sim::BeyondBand::optimistic(Arc::new(inner), beyond_m).expect("a positive band")
    };
    let optimist = wrap(Fixed::new(vec![true; n]));
    assert_eq!(
        aim_sim::OccupancyPredictor::horizon_m(&optimist),
        h + beyond_m
    );
    assert_eq!(
        a.predicted(h + beyond_m, &optimist)
            .expect("predicted")
            .world()
            .truth,
        a.imagined(h + beyond_m).expect("imagined").world().truth
    );
    let perfect = wrap(Fixed::new(truly_free(&world)));
    let believed = a.predicted(h + beyond_m, &perfect).expect("predicted");
    let believed = believed.world().truth.cells();
    let peek = a.peeked(h).expect("peeked");
    let peek = peek.world().truth.cells();
    let joint = a.view(false).joint;
    let band = aim_sim::imagined_band(joint, h);
    let truth = world.truth.cells();
    let (mut past, mut walls) = (0, 0);
    for i in 0..n {
        if peek[i] == CellState::Free {
            assert_eq!(believed[i], CellState::Free, "cell {i} the peek sees free");
        }
        // Inside the band the prediction is kept: no wall there turns free.
        let inside = band[i] != u32::MAX && joint.cells()[i] == CellState::Unknown;
        if inside && truth[i] != CellState::Free {
            assert_ne!(believed[i], CellState::Free, "in-band wall {i}");
            walls += 1;
        }
        let outside = band[i] == u32::MAX && joint.cells()[i] == CellState::Unknown;
        if outside && believed[i] == CellState::Free {
            past += 1;
        }
    }
    assert!(past > 0, "no free cell past the predictor's band");
    assert!(walls > 0, "no wall in the predictor's band");
    // Another predictor past the band: one that calls everything free (and
    // so disagrees with the perfect one inside the band) is the optimistic
    // band, by flags and by probabilities; one that does not reach, or reads
    // another grid, is refused.
    let far_optimist = Fixed {
        horizon_m: h + beyond_m,
        ..Fixed::new(vec![true; n])
    };
    let joined = aim_sim::BeyondBand::with_outer(
        Arc::new(Fixed::new(truly_free(&world))),
        Arc::new(far_optimist),
        beyond_m,
    )
    .expect("an outer predictor that reaches");
    assert_eq!(
        a.predicted(h + beyond_m, &joined)
            .expect("predicted")
            .world()
            .truth
            .cells(),
        believed
    );
    use aim_sim::OccupancyPredictor;
    let p_joined = joined.free_probability(joint).expect("probabilities");
    let p_optimistic = perfect.free_probability(joint).expect("probabilities");
    assert_eq!(p_joined, p_optimistic);
    let flags: Vec<bool> = p_joined.iter().map(|&p| p > 0.5).collect();
    assert_eq!(flags, joined.predict_free(joint).expect("flags"));
    let other_grid = Fixed {
        resolution_m: 0.05,
        horizon_m: h + beyond_m,
        ..Fixed::new(vec![true; n])
    };
    let Err(e) = aim_sim::BeyondBand::with_outer(
        Arc::new(Fixed::new(vec![true; n])),
        Arc::new(other_grid),
        beyond_m,
    ) else {
        panic!("an outer predictor of another grid was accepted");
    };
    assert!(e.to_string().contains("grid"), "{e}");
    let Err(e) = aim_sim::BeyondBand::with_outer(
        Arc::new(Fixed::new(vec![true; n])),
        Arc::new(Fixed::new(vec![true; n])),
        beyond_m,
    ) else {
        panic!("an outer predictor short of the band was accepted");
    };
    assert!(e.to_string().contains("short of"), "{e}");
    for bad in [0.0, -1.0, f64::NAN] {
        let Err(e) = aim_sim::BeyondBand::optimistic(Arc::new(Fixed::new(vec![true; n])), bad)
        else {
            panic!("a band of {bad} m was accepted");
        };
        assert!(e.to_string().contains("positive"), "{e}");
    }
}

/// The predicted world is the peek with a perfect predictor and the
/// optimistic imagination with one that calls everything free, also past
/// the predictor's own horizon (predicted in passes); a prediction of the
/// wrong size and a `predict-` row without a predictor are refused.
#[test]
fn the_predicted_world_is_the_peek_with_a_perfect_predictor() {
    use aim_mapping::CellState;
    let (world, _starts, _cfg, a) = first_scans();
    let h = TeacherConfig::default().imagined_horizon_m;
    let truth = truly_free(&world);
    let n = truth.len();
    let perfect = Fixed::new(truth);
    assert_eq!(
        a.predicted(h, &perfect).expect("predicted").world().truth,
        a.peeked(h).expect("peeked").world().truth
    );
    let optimist = Fixed::new(vec![true; n]);
    assert_eq!(
        a.predicted(h, &optimist).expect("predicted").world().truth,
        a.imagined(h).expect("imagined").world().truth
    );
    let short = Fixed::new(vec![true; n - 1]);
    let Err(e) = a.predicted(h, &short) else {
        panic!("a short prediction was accepted");
    };
    assert!(e.to_string().contains("predicted"), "{e}");
    // The band: known free cells at depth 0, unknown cells up to the horizon.
    let joint = a.view(false).joint;
    let depth = aim_sim::imagined_band(joint, h);
    let cells = (h / joint.geometry().resolution_m).round() as u32;
    for (&d, &c) in depth.iter().zip(joint.cells()) {
        match c {
            CellState::Free => assert_eq!(d, 0),
            CellState::Occupied => assert_eq!(d, u32::MAX),
            CellState::Unknown => assert!(d == u32::MAX || (1..=cells).contains(&d)),
        }
    }

    let row = TeacherConfig::for_row("predict-coscan").expect("a teacher row");
    assert_eq!(row.world, RolloutWorld::Predicted);
    assert_eq!(aim_eval::row_base("predict-coscan"), Some("coscan"));
    let teacher = RolloutTeacher::new(row.clone(), planner_config()).expect("teacher");
    let e = teacher.check().expect_err("no predictor");
    assert!(e.to_string().contains("--predictor"), "{e}");
    let with_perfect = RolloutTeacher::new(row.clone(), planner_config())
        .expect("teacher")
        .with_predictor(Arc::new(perfect));
    with_perfect.check().expect("a predictor");
    // A predictor that stops short of the horizon predicts in passes, each
    // from the map the last one fixed: a perfect one so gives the peek out
    // to the whole horizon, not just to its own.
    for pass_m in [h / 2.0, 1.0] {
        let short = Fixed {
            horizon_m: pass_m,
            ..Fixed::new(truly_free(&world))
        };
        let passes = a
            .predicted(h, &short)
            .expect("predicted")
            .world()
            .truth
            .clone();
        assert_eq!(passes, a.peeked(h).expect("peeked").world().truth);
        assert_ne!(passes, a.peeked(pass_m).expect("peeked").world().truth);
        let worlds = a.predicted_worlds(h, &short, 2).expect("worlds");
        for w in &worlds {
            assert_eq!(w.world().truth, passes, "a certain answer is every world's");
        }
    }
    // A predictor that reads another grid is refused before any rollout,
    // and so is one whose own horizon is not positive.
    let check = |p: Fixed| {
        RolloutTeacher::new(row.clone(), planner_config())
            .expect("teacher")
            .with_predictor(Arc::new(p))
            .check()
            .expect_err("refused")
            .to_string()
    };
    let near = Fixed {
        horizon_m: h - 1.0,
        ..Fixed::new(vec![true; n])
    };
    RolloutTeacher::new(row.clone(), planner_config())
        .expect("teacher")
        .with_predictor(Arc::new(near))
        .check()
        .expect("a shorter predictor predicts in passes");
    let none = Fixed {
        horizon_m: 0.0,
        ..Fixed::new(vec![true; n])
    };
    assert!(check(none).contains("must be positive"));
    let fine = Fixed {
        resolution_m: 0.05,
        ..Fixed::new(vec![true; n])
    };
    assert!(check(fine).contains("0.05 m"));
    // The same search in the same world (a peek row scored as the predict
    // row is: their worlds' default targets differ).
    let peek = RolloutTeacher::new(
        TeacherConfig {
            target: Some(row.target()),
            ..TeacherConfig::for_row("peek-coscan").expect("row")
        },
        planner_config(),
    )
    .expect("teacher");
    let (p, q) = (with_perfect.advise(&a), peek.advise(&a));
    assert_eq!(p.decision, q.decision);
    assert_eq!((p.score, p.base_score), (q.score, q.base_score));
    assert!(p.rollouts > 1);
}

/// Says every cell is free with probability one half.
#[derive(Debug)]
struct Halves;

impl aim_sim::OccupancyPredictor for Halves {
    fn name(&self) -> &str {
        "halves"
    }
    fn horizon_m(&self) -> f64 {
        TeacherConfig::default().imagined_horizon_m
    }
    fn resolution_m(&self) -> f64 {
        aim_sim::world::WORLD_RESOLUTION_M
    }
    fn predict_free(
        &self,
        joint: &aim_mapping::OccupancyGrid,
    ) -> Result<Vec<bool>, aim_sim::SimError> {
        Ok(vec![false; joint.cells().len()])
    }
    fn free_probability(
        &self,
        joint: &aim_mapping::OccupancyGrid,
    ) -> Result<Vec<f32>, aim_sim::SimError> {
        Ok(vec![0.5; joint.cells().len()])
    }
}

/// Several predicted worlds: the thresholds are the strata's midpoints, so a
/// one-half belief gives the optimistic world (0.25) and the world with the
/// whole band blocked (0.75); a certain predictor's worlds all agree; a
/// trial's score is the mean of its rollouts over the worlds; zero worlds is
/// refused.
#[test]
fn a_search_over_predicted_worlds_scores_the_mean_of_its_rollouts() {
    let t = aim_sim::world_thresholds(3);
    assert_eq!(t.len(), 3);
    for (got, want) in t.iter().zip([1.0 / 6.0, 0.5, 5.0 / 6.0]) {
        assert!((got - want).abs() < 1e-6, "{t:?}");
    }
    assert_eq!(aim_sim::world_thresholds(1), vec![0.5]);

    let (world, _starts, _cfg, a) = first_scans();
    let h = TeacherConfig::default().imagined_horizon_m;
    let n = world.truth.cells().len();
    let worlds = a.predicted_worlds(h, &Halves, 2).expect("two worlds");
    assert_eq!(worlds.len(), 2);
    let blocked = a
        .predicted(h, &Fixed::new(vec![false; n]))
        .expect("blocked band");
    assert_eq!(
        worlds[0].world().truth,
        a.imagined(h).expect("imagined").world().truth
    );
    assert_eq!(worlds[1].world().truth, blocked.world().truth);
    assert_ne!(worlds[0].world().truth, worlds[1].world().truth);
    let truth = truly_free(&world);
    let peeked = a.peeked(h).expect("peeked");
    for w in a
        .predicted_worlds(h, &Fixed::new(truth), 3)
        .expect("three worlds")
    {
        assert_eq!(w.world().truth, peeked.world().truth);
    }
    assert!(a.predicted_worlds(h, &Halves, 0).is_err());

    let cfg = TeacherConfig {
        predicted_worlds: 2,
        ..TeacherConfig::for_row("predict-coscan").expect("row")
    };
    let teacher = RolloutTeacher::new(cfg.clone(), planner_config())
        .expect("teacher")
        .with_predictor(Arc::new(Halves));
    teacher.check().expect("a predictor");
    let advice = teacher.advise(&a);
    assert!(advice.rollouts > 1);
    let each: Vec<f64> = worlds
        .iter()
        .map(|w| teacher.rollout(w, &advice.decision))
        .collect();
    assert_eq!(advice.score, (each[0] + each[1]) / 2.0);
    assert_eq!(teacher.score(&worlds, &advice.decision), advice.score);
    let Err(e) = RolloutTeacher::new(
        TeacherConfig {
            predicted_worlds: 0,
            ..cfg
        },
        planner_config(),
    ) else {
        panic!("zero predicted worlds was accepted");
    };
    assert!(e.to_string().contains("predicted_worlds"), "{e}");
}

/// `aim eval --teacher-candidates 0`: a teacher row whose robots try nothing
/// besides the base proposal drives exactly as its base planner.
#[test]
fn a_teacher_row_without_candidates_is_its_base_planner() {
    let opts = |planner: &str, candidates: Option<usize>| aim_eval::EvalOptions {
        planners: vec![planner.into()],
        map_sets: vec![aim_eval::MapSet::parse("procedural:small:1").expect("valid")],
        robots: vec![3],
        episodes: 1,
        seed: 3,
        env: EnvConfig::default(),
        planner: planner_config(),
        teacher: aim_eval::TeacherOverrides {
            candidates,
            ..aim_eval::TeacherOverrides::default()
        },
        ..aim_eval::EvalOptions::default()
    };
    let run = |o: &aim_eval::EvalOptions| {
        let r = aim_eval::evaluate(o, &aim_planners::Classical, &|_, _| {})
            .expect("eval")
            .records;
        assert_eq!(r.len(), 1);
        (r[0].steps, r[0].t95, r[0].total_distance_m)
    };
    let base = run(&opts("coscan", None));
    assert_eq!(run(&opts("lookahead-coscan", Some(0))), base);
    // With its default candidates the search is a different planner here.
    assert_ne!(run(&opts("lookahead-coscan", None)), base);
}

/// A predictor that predicts `world`'s ground truth.
fn perfect_predictor(world: &World) -> Arc<dyn aim_sim::OccupancyPredictor> {
    let truth: Vec<bool> = world
        .truth
        .cells()
        .iter()
        .map(|&c| c == aim_mapping::CellState::Free)
        .collect();
    Arc::new(Fixed::new(truth))
}

/// A search planner that has only the view (what the planner service
/// gives) decides as the `aim eval` row that has the whole episode, at a
/// state whose supervisor has not acted yet; the rows that read the ground
/// truth are refused as planners.
#[test]
fn a_search_planner_on_the_view_decides_as_the_eval_row() {
    use aim_eval::SearchPlanner;
    use aim_planners::Planner;
    let (world, _starts, cfg, a) = first_scans();
    let perfect = perfect_predictor(&world);
    for row in ["lookahead-coscan", "predict-coscan"] {
        let teacher =
            RolloutTeacher::new(TeacherConfig::for_row(row).expect("row"), planner_config())
                .expect("teacher")
                .with_predictor(Arc::clone(&perfect));
        let advice = teacher.advise(&a);
        assert!(advice.rollouts > 1, "{row}: the eval row searched");
        let mut planner =
            SearchPlanner::for_row(row, planner_config(), cfg, Some(Arc::clone(&perfect)))
                .expect("planner");
        assert_eq!(planner.name(), row);
        assert_eq!(planner.decide(&a.view(false)), advice.decision, "{row}");
        assert_eq!(planner.unscored(), 0);
    }
    // The search found a better decision than the base somewhere, so the
    // equality above is not the base planner's twice.
    let base = aim_planners::classical("coscan", planner_config())
        .expect("coscan")
        .decide(&a.view(false));
    let lookahead = SearchPlanner::for_row("lookahead-coscan", planner_config(), cfg, None)
        .expect("planner")
        .decide(&a.view(false));
    let predicted = SearchPlanner::for_row(
        "predict-coscan",
        planner_config(),
        cfg,
        Some(Arc::clone(&perfect)),
    )
    .expect("planner")
    .decide(&a.view(false));
    assert!(
        lookahead != base || predicted != base,
        "neither search changed the base decision"
    );
    for row in ["rollout-coscan", "peek-coscan"] {
        let e = SearchPlanner::for_row(row, planner_config(), cfg, None).expect_err(row);
        assert!(e.to_string().contains("ground truth"), "{e}");
    }
    let e = SearchPlanner::for_row("predict-coscan", planner_config(), cfg, None)
        .expect_err("no predictor");
    assert!(e.to_string().contains("--predictor"), "{e}");
    assert!(SearchPlanner::for_row("coscan", planner_config(), cfg, None).is_err());
}

/// A factory's teacher settings reach every search it makes (the planner
/// service's `[planner] rollout_steps`): a capped `predict-coscan` from
/// [`aim_eval::WithSearch`] has the cap and decides as the `aim eval` row
/// with `--rollout-steps`, while the rest of its row's settings stay.
#[test]
fn a_search_factory_applies_its_teacher_settings_to_every_search() {
    use aim_planners::Planner;
    let (world, _starts, cfg, a) = first_scans();
    let perfect = perfect_predictor(&world);
    let capped = aim_eval::TeacherOverrides {
        rollout_steps: Some(8),
        ..aim_eval::TeacherOverrides::default()
    };
    let factory = aim_eval::WithSearch::new(Box::new(Classical), cfg, Some(Arc::clone(&perfect)))
        .with_teacher(capped.clone());
    for row in ["lookahead-coscan", "predict-coscan"] {
        let row_cfg = TeacherConfig::for_row(row).expect("row");
        let want = capped.apply(row_cfg.clone());
        assert_eq!(want.rollout_steps, 8);
        let advice = RolloutTeacher::new(want.clone(), planner_config())
            .expect("teacher")
            .with_predictor(Arc::clone(&perfect))
            .advise(&a);
        assert!(advice.rollouts > 1, "{row}: the eval row searched");
        let uncapped = RolloutTeacher::new(row_cfg.clone(), planner_config())
            .expect("teacher")
            .with_predictor(Arc::clone(&perfect))
            .advise(&a);
        assert_ne!(
            advice.base_score, uncapped.base_score,
            "{row}: the cap shortens the rollouts it scores"
        );
        let mut search = aim_eval::SearchPlanner::for_row_with(
            row,
            &capped,
            planner_config(),
            cfg,
            Some(Arc::clone(&perfect)),
        )
        .expect("planner");
        assert_eq!(search.config(), &want, "{row}: the cap and nothing else");
        assert_eq!(search.config().candidates, row_cfg.candidates);
        assert_eq!(search.decide(&a.view(false)), advice.decision, "{row}");
        let mut made = factory.create(row, planner_config()).expect("planner");
        assert_eq!(
            made.decide(&a.view(false)),
            advice.decision,
            "{row}: from the factory"
        );
    }
    // Plain planners pass through the factory untouched.
    assert_eq!(
        factory
            .create("coscan", planner_config())
            .expect("coscan")
            .name(),
        "coscan"
    );
}

/// A teacher's base may itself be a search (`rollout-predict-coscan`: the
/// clairvoyant search rolling out the deployable one, a step of policy
/// iteration) when its factory makes searches ([`aim_eval::WithSearch`], as
/// `aim eval`'s does): its base proposal is that search's decision, and it
/// never scores worse than it. A factory that makes no searches refuses
/// the base, and a search on the ground truth is no base at all.
#[test]
fn a_teacher_rolls_out_a_search_as_its_base() {
    let (_world, _starts, cfg, a) = first_scans();
    let row = "rollout-lookahead-hungarian";
    assert_eq!(aim_eval::innermost_base(row), "hungarian");
    assert_eq!(aim_eval::innermost_base("hungarian"), "hungarian");
    let teacher_cfg = TeacherConfig {
        candidates: 1,
        rollout_steps: 20,
        ..TeacherConfig::for_row(row).expect("a teacher row")
    };
    assert_eq!(teacher_cfg.base, "lookahead-hungarian");
    assert!(RolloutTeacher::new(teacher_cfg.clone(), planner_config()).is_err());
    let factory = aim_eval::WithSearch::new(Box::new(Classical), cfg, None);
    let teacher =
        RolloutTeacher::with_factory(teacher_cfg, planner_config(), &factory).expect("teacher");
    let advice = teacher.advise(&a);
    let inner = factory
        .create("lookahead-hungarian", planner_config())
        .expect("the inner search")
        .decide(&a.view(false));
    assert_searched_from(&advice, &a.view(false), &inner);
    let peek = TeacherConfig::for_row("rollout-peek-hungarian").expect("a teacher row");
    let e = RolloutTeacher::with_factory(peek, planner_config(), &factory)
        .err()
        .expect("a base that reads the ground truth");
    assert!(e.to_string().contains("ground truth"), "{e}");
}

/// A `rollout-` base is that search on the world each rollout runs in:
/// `rollout-rollout-hungarian` proposes what `rollout-hungarian` advises at
/// the state, and never scores worse than that proposal.
#[test]
fn a_rollout_base_searches_the_world_each_rollout_runs_in() {
    let a = env(SizeClass::Small, 2, 3);
    let outer_cfg = TeacherConfig {
        candidates: 1,
        rollout_steps: 20,
        ..TeacherConfig::for_row("rollout-rollout-hungarian").expect("a teacher row")
    };
    let outer = RolloutTeacher::new(outer_cfg, planner_config()).expect("teacher");
    let inner = RolloutTeacher::new(
        TeacherConfig::for_row("rollout-hungarian").expect("a teacher row"),
        planner_config(),
    )
    .expect("teacher");
    let proposal = inner.advise(&a).decision;
    assert_searched_from(&outer.advise(&a), &a.view(false), &proposal);
}

/// `advice`'s base proposal at `view` is `proposal` (robot by robot, the
/// cluster each goal stands for), it tried candidates besides, and it
/// scores no worse than the proposal.
fn assert_searched_from(
    advice: &aim_eval::Advice,
    view: &aim_planners::PlannerView<'_>,
    proposal: &aim_planners::Decision,
) {
    assert_eq!(advice.robots.len(), proposal.len());
    for (r, goal) in proposal.iter().enumerate() {
        let proposed = advice.robots[r].proposal.map(|c| view.clusters[c].id);
        assert_eq!(proposed, goal.cluster, "robot {r}: the base's proposal");
    }
    assert!(advice.rollouts > 1, "the search tried candidates");
    assert!(advice.score <= advice.base_score);
}

/// A planner service's step is its newest pose sequence number, far past
/// any episode's step limit in a long real-time run: the search's rollouts
/// count their budget from the view's step, so it decides the same at step
/// 5,000 as at step 0. (The sensor here is noise-free, so the step-seeded
/// noise streams do not matter, and the base is Hungarian, whose decisions
/// do not depend on the step; CoScan seeds its k-means with it.)
#[test]
fn a_search_decides_the_same_at_any_step_number() {
    use aim_eval::SearchPlanner;
    use aim_planners::Planner;
    let (_world, _starts, cfg, a) = first_scans();
    let mut search = SearchPlanner::for_row("lookahead-hungarian", planner_config(), cfg, None)
        .expect("planner");
    let early = search.decide(&a.view(false));
    let late_view = aim_planners::PlannerView {
        step: 5_000,
        ..a.view(false)
    };
    let teacher = RolloutTeacher::new(
        TeacherConfig::for_row("lookahead-hungarian").expect("row"),
        planner_config(),
    )
    .expect("teacher");
    let mut worlds = teacher
        .worlds_from_view(&late_view, cfg)
        .expect("a world from the view")
        .expect("built");
    assert_eq!(worlds.len(), 1);
    let world = worlds.pop().expect("one world");
    assert_eq!(world.step_count(), 5_000);
    assert_eq!(world.config().max_steps, 5_000 + cfg.max_steps);
    assert!(!world.is_done());
    // Every trial scores the same steps to 95 % as at step 0.
    let early_view = a.view(false);
    let mut worlds = teacher
        .worlds_from_view(&early_view, cfg)
        .expect("a world from the view")
        .expect("built");
    assert_eq!(worlds.len(), 1);
    let early_world = worlds.pop().expect("one world");
    let (late, first) = (
        teacher.search(&late_view, &world),
        teacher.search(&early_view, &early_world),
    );
    assert!(late.rollouts > 1);
    assert_eq!(late.robots, first.robots);
    assert_eq!(search.decide(&late_view), early);
    assert_eq!(search.unscored(), 0);
}

/// A search whose predictor cannot read the map decides as its base planner,
/// unscored, and reports that decision as a fallback
/// (`Planner::fallback_decisions`, what the planner service publishes) until
/// it is reset.
#[test]
fn a_search_that_cannot_build_its_world_reports_a_fallback() {
    use aim_eval::SearchPlanner;
    use aim_planners::Planner;
    let (_world, _starts, cfg, a) = first_scans();
    let wrong_size: Arc<dyn aim_sim::OccupancyPredictor> = Arc::new(Fixed::new(vec![true; 7]));
    let mut search =
        SearchPlanner::for_row("predict-coscan", planner_config(), cfg, Some(wrong_size))
            .expect("planner");
    let view = a.view(false);
    let base = aim_planners::classical("coscan", planner_config())
        .expect("coscan")
        .decide(&view);
    assert_eq!(search.fallback_decisions(), 0);
    assert_eq!(
        search.decide(&view),
        base,
        "unscored: the base planner's goals"
    );
    assert_eq!(search.decide(&view), base);
    assert_eq!((search.unscored(), search.fallback_decisions()), (2, 2));
    search.reset();
    assert_eq!(search.fallback_decisions(), 0);
    // A classical planner never falls back.
    let mut coscan = aim_planners::classical("coscan", planner_config()).expect("coscan");
    coscan.decide(&view);
    assert_eq!(coscan.fallback_decisions(), 0);
}

/// `aim eval`'s teacher options replace a row's settings where given and
/// leave the rest as the row has them.
#[test]
fn teacher_overrides_replace_only_the_settings_they_give() {
    let row = TeacherConfig::for_row("predict-coscan").expect("a teacher row");
    assert_eq!(
        aim_eval::TeacherOverrides::default().apply(row.clone()),
        row
    );
    let given = aim_eval::TeacherOverrides {
        candidates: Some(row.candidates + 2),
        starts: Some(vec!["nearest".into()]),
        ..aim_eval::TeacherOverrides::default()
    };
    let t = given.apply(row.clone());
    assert_eq!(t.candidates, row.candidates + 2);
    assert_eq!(t.starts, vec!["nearest".to_owned()]);
    assert_eq!(
        TeacherConfig {
            candidates: row.candidates,
            starts: row.starts.clone(),
            ..t
        },
        row
    );
}
