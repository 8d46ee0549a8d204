//! DAgger from the rollout teacher: soft targets are distributions that
//! favour the best rollout, and a DAgger run trains, checkpoints (with its
//! no-residual ablation) and resumes.

use std::sync::Arc;

use aim_eval::{RolloutTeacher, TeacherConfig};
use aim_mapping::generator::SizeClass;
use aim_planners::PlannerConfig;
use aim_policy::train::rollout::{candidate_scores, soft_targets, TargetShape};
use aim_policy::train::{train, Options, TrainConfig};
use aim_policy::{AimPlanner, ModelMeta, Policy};
use aim_sim::{EnvConfig, ExplorationEnv, World};

#[test]
fn soft_targets_are_distributions_favouring_the_best_rollout() {
    let cfg = TrainConfig::teacher();
    let policy = Arc::new(Policy::init(ModelMeta::new(cfg.net.clone()), 2).expect("init"));
    let world = Arc::new(World::procedural(SizeClass::Medium, 2).expect("world"));
    let mut env = ExplorationEnv::reset_sampled(
        world,
        4,
        3,
        EnvConfig {
            max_steps: 600,
            ..EnvConfig::default()
        },
    )
    .expect("env");
    let pc = PlannerConfig {
        seed: 3,
        ..PlannerConfig::default()
    };
    let teacher = RolloutTeacher::new(TeacherConfig::default(), pc).expect("teacher");
    let mut learner = AimPlanner::new(policy, pc);
    let mut labelled = 0;
    for _ in 0..3 {
        let view = env.view(false);
        let input = learner.prepare(&view);
        let advice = teacher.advise(&env);
        let raw = TargetShape {
            temperature_steps: 4.0,
            base_margin_steps: 0.0,
        };
        let targets = soft_targets(&candidate_scores(&advice, &input, raw), raw);
        // With a margin larger than any rollout, every robot's target is
        // its base proposal (where the network sees the proposal at all).
        let loyal_shape = TargetShape {
            base_margin_steps: 1e6,
            ..raw
        };
        let loyal = soft_targets(&candidate_scores(&advice, &input, loyal_shape), loyal_shape);
        for (robot, target) in advice.robots.iter().zip(&loyal) {
            let Some(p) = robot.proposal else { continue };
            let Some(j) = input.candidates.iter().position(|&k| k == p) else {
                continue;
            };
            let mass = target.iter().find(|&&(i, _)| i == j).map(|&(_, m)| m);
            assert!(mass.is_some_and(|m| m > 0.999), "proposal mass {mass:?}");
        }
        assert_eq!(targets.len(), 4);
        for (robot, target) in advice.robots.iter().zip(&targets) {
            if target.is_empty() {
                continue;
            }
            labelled += 1;
            let total: f32 = target.iter().map(|&(_, p)| p).sum();
            assert!((total - 1.0).abs() < 1e-4, "sums to {total}");
            assert!(target
                .iter()
                .all(|&(j, p)| j < input.frontier_count() && p > 0.0));
            // The most probable node is a best-scored candidate.
            let best = robot
                .scores
                .iter()
                .map(|&(_, s)| s)
                .fold(f64::INFINITY, f64::min);
            let &(j, _) = target
                .iter()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .expect("non-empty");
            let cluster = input.candidates[j];
            let score = robot
                .scores
                .iter()
                .find(|&&(c, _)| c == cluster)
                .map(|&(_, s)| s);
            assert_eq!(score, Some(best));
        }
        let goals: Vec<_> = advice.decision.iter().map(|g| g.target).collect();
        env.step(&goals).expect("step");
    }
    assert!(labelled > 0);
}

#[test]
fn a_dagger_run_trains_checkpoints_and_resumes() {
    let scratch = tempfile::tempdir().expect("temp dir");
    let dir = scratch.path().join("run");
    let mut cfg = TrainConfig::teacher();
    cfg.maps = vec!["procedural:small:1".into()];
    cfg.robots = vec![3];
    cfg.max_steps = 120;
    cfg.episodes_per_round = 2;
    cfg.label_share = 1.0;
    cfg.minibatch = 4;
    cfg.dagger_rounds = 1;
    cfg.checkpoint_every = 1;
    cfg.teacher.candidates = 1;
    cfg.teacher.rollout_steps = 40;
    let opts = |resume| Options {
        out: dir.clone(),
        resume,
        command: "test".into(),
        commit: "test".into(),
    };
    let mut rows = Vec::new();
    let first = train(&cfg, &opts(false), &mut |r| rows.push(r.clone())).expect("train");
    assert_eq!(first.meta.dagger_rounds_done, 1);
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0].phase, "dagger");
    assert!(rows[0].transitions > 0, "the teacher labelled decisions");
    assert!(rows[0].policy_loss.is_finite() && rows[0].policy_loss > 0.0);
    // The companions (the no-residual ablation and NCM) trained on the same
    // minibatches and were saved with what they are.
    assert_eq!(rows[0].companion_losses.len(), 2);
    assert!(rows[0]
        .companion_losses
        .iter()
        .all(|l| l.is_finite() && *l > 0.0));
    let no_residual =
        Policy::load(&dir.join("no-residual").join("model.safetensors")).expect("ablation");
    assert_eq!(no_residual.meta.net.residual_base, None);
    assert!(no_residual.meta.net.map_features);
    assert_eq!(no_residual.meta.dagger_rounds_done, 1);
    let ncm = Policy::load(&dir.join("ncm").join("model.safetensors")).expect("ncm");
    assert_eq!(ncm.meta.net.residual_base.as_deref(), Some("coscan"));
    assert!(!ncm.meta.net.map_features);

    cfg.dagger_rounds = 2;
    let second = train(&cfg, &opts(true), &mut |r| rows.push(r.clone())).expect("resume");
    assert_eq!(second.meta.dagger_rounds_done, 2);
    assert_eq!(rows.len(), 2, "only the missing round ran");
    assert_eq!(rows[1].round, 2);
    let csv = std::fs::read_to_string(dir.join("curves.csv")).expect("curves");
    assert_eq!(csv.lines().count(), 3, "header and two rounds:\n{csv}");
    assert!(csv
        .lines()
        .next()
        .is_some_and(|h| h.ends_with(",loss_no-residual,loss_ncm")));
    assert!(dir.join("curves.png").exists());
}

#[test]
fn the_dagger_learning_rate_falls_on_a_cosine_from_first_to_last_round() {
    let mut cfg = TrainConfig::teacher();
    cfg.dagger_rounds = 5;
    cfg.dagger_lr = 1e-3;
    cfg.dagger_lr_final = None;
    assert_eq!(cfg.dagger_lr_at(3), 1e-3, "no final rate: constant");
    cfg.dagger_lr_final = Some(1e-4);
    cfg.validate().unwrap();
    assert!((cfg.dagger_lr_at(0) - 1e-3).abs() < 1e-12);
    assert!(
        (cfg.dagger_lr_at(2) - 5.5e-4).abs() < 1e-12,
        "half way: the mean"
    );
    assert!((cfg.dagger_lr_at(4) - 1e-4).abs() < 1e-12);
    assert!(
        (cfg.dagger_lr_at(9) - 1e-4).abs() < 1e-12,
        "past the end: the final rate"
    );
    let rates: Vec<f64> = (0..5).map(|r| cfg.dagger_lr_at(r)).collect();
    assert!(rates.windows(2).all(|w| w[1] < w[0]), "{rates:?}");
    cfg.dagger_lr_final = Some(2e-3);
    assert!(
        cfg.validate().is_err(),
        "a final rate above the first is refused"
    );
}
