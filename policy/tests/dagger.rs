//! DAgger from the rollout teacher: soft targets are distributions that
//! favour the best rollout, and a DAgger run trains, checkpoints (with its
//! no-residual ablation) and resumes.

use std::sync::Arc;

use aim_eval::{RolloutTeacher, TeacherConfig};
use aim_mapping::generator::SizeClass;
use aim_planners::PlannerConfig;
use aim_policy::train::rollout::{candidate_scores, soft_targets};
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
        let targets = soft_targets(&candidate_scores(&advice, &input, 0.0), 4.0);
        // With a margin larger than any rollout, every robot's target is
        // its base proposal (where the network sees the proposal at all).
        let loyal = soft_targets(&candidate_scores(&advice, &input, 1e6), 4.0);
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

/// The teacher preset at the size of a test: one round of two short
/// episodes on one small world, every decision labelled, one candidate.
fn tiny_teacher_run() -> TrainConfig {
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
    cfg
}

#[test]
fn a_dagger_run_trains_checkpoints_and_resumes() {
    let scratch = tempfile::tempdir().expect("temp dir");
    let dir = scratch.path().join("run");
    let mut cfg = tiny_teacher_run();
    let opts = |resume| Options {
        out: dir.clone(),
        resume,
        stop_after: None,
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

/// Every variable of the network in `dir` and of its companions, by name.
fn weights_of(dir: &std::path::Path, cfg: &TrainConfig) -> Vec<(String, Vec<f32>)> {
    let mut dirs = vec![dir.to_path_buf()];
    dirs.extend(cfg.companions.iter().map(|c| dir.join(&c.name)));
    let mut out = Vec::new();
    for d in dirs {
        let p = Policy::load(&d.join("model.safetensors")).expect("a saved network");
        let data = p.varmap.data().lock().expect("vars").clone();
        let mut named: Vec<_> = data.into_iter().collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        out.extend(named.into_iter().map(|(n, v)| {
            let values = v.as_tensor().flatten_all().and_then(|t| t.to_vec1());
            (format!("{}/{n}", d.display()), values.expect("f32 values"))
        }));
    }
    out
}

/// Three DAgger rounds straight, or one round, a stop, a resume for one
/// more, a stop and a resume to the end: the same networks, companions
/// included, to the bit (the optimisers' moments and the labelled decisions
/// of the first rounds come back from the checkpoint).
#[test]
fn a_resumed_dagger_run_is_the_run_it_would_have_been() {
    let scratch = tempfile::tempdir().expect("temp dir");
    let mut cfg = tiny_teacher_run();
    cfg.dagger_rounds = 3;
    cfg.episodes_per_round = 1;
    let run = |dir: &std::path::Path, resume, stop_after| {
        let opts = Options {
            out: dir.to_path_buf(),
            resume,
            stop_after,
            command: "test".into(),
            commit: "test".into(),
        };
        let mut rows = Vec::new();
        train(&cfg, &opts, &mut |r| rows.push(r.round)).expect("train");
        rows
    };
    let straight = scratch.path().join("straight");
    assert_eq!(run(&straight, false, None), vec![1, 2, 3]);
    let split = scratch.path().join("split");
    assert_eq!(run(&split, false, Some(1)), vec![1]);
    assert!(split.join("trainer-state.bin").exists());
    assert_eq!(run(&split, true, Some(1)), vec![2]);
    assert_eq!(run(&split, true, None), vec![3]);
    let (a, b) = (weights_of(&straight, &cfg), weights_of(&split, &cfg));
    assert_eq!(a.len(), b.len());
    assert!(a.len() > 3 * 10, "every network's variables: {}", a.len());
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(
            x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()),
            "{name} differs"
        );
    }
    let curves =
        |d: &std::path::Path| std::fs::read_to_string(d.join("curves.csv")).expect("curves");
    let losses = |text: String| -> Vec<String> {
        // Everything but the seconds a round took.
        text.lines()
            .map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f.remove(13);
                f.join(",")
            })
            .collect()
    };
    assert_eq!(losses(curves(&straight)), losses(curves(&split)));

    // A state of another round is refused, not half used.
    std::fs::copy(
        straight.join("trainer-state.bin"),
        scratch.path().join("round3.bin"),
    )
    .expect("copy");
    run(&split, false, Some(1));
    std::fs::copy(
        scratch.path().join("round3.bin"),
        split.join("trainer-state.bin"),
    )
    .expect("copy");
    let opts = Options {
        out: split.clone(),
        resume: true,
        stop_after: None,
        command: "test".into(),
        commit: "test".into(),
    };
    let err = train(&cfg, &opts, &mut |_| {})
        .err()
        .expect("refused")
        .to_string();
    assert!(
        err.contains("from round 3, the model from round 1"),
        "{err}"
    );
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

#[test]
fn a_teacher_on_the_untrained_residual_learner_advises_as_the_teacher_on_its_base() {
    // The untrained residual network is CoScan, so rolling it out must
    // reproduce the classical teacher's every score and choice.
    let mut cfg = TrainConfig::teacher();
    cfg.net.map_features = false;
    let scratch = tempfile::tempdir().expect("temp dir");
    let weights = scratch.path().join("learner.safetensors");
    Policy::init(ModelMeta::new(cfg.net.clone()), 5)
        .expect("init")
        .save_with_meta(&weights, &ModelMeta::new(cfg.net.clone()))
        .expect("save");
    let registry = aim_policy::Registry::load(
        &[aim_policy::ModelSpec {
            label: "learner".into(),
            weights,
        }],
        &[],
    )
    .expect("registry");
    let pc = PlannerConfig {
        seed: 4,
        ..PlannerConfig::default()
    };
    let teacher_cfg = TeacherConfig {
        candidates: 2,
        rollout_steps: 60,
        ..TeacherConfig::default()
    };
    let classical = RolloutTeacher::new(teacher_cfg.clone(), pc).expect("classical teacher");
    let learned = RolloutTeacher::with_factory(
        TeacherConfig {
            base: "learner".into(),
            ..teacher_cfg
        },
        pc,
        &registry,
    )
    .expect("learned teacher");
    let world = Arc::new(World::procedural(SizeClass::Small, 4).expect("world"));
    let mut env = ExplorationEnv::reset_sampled(world, 3, 4, EnvConfig::default()).expect("env");
    let mut compared = 0;
    for _ in 0..2 {
        let (a, b) = (classical.advise(&env), learned.advise(&env));
        compared += a.robots.iter().filter(|r| r.scores.len() >= 2).count();
        assert_eq!(a.decision, b.decision);
        assert_eq!(a.base_score, b.base_score);
        for (x, y) in a.robots.iter().zip(&b.robots) {
            assert_eq!(x, y);
        }
        let goals: Vec<_> = a.decision.iter().map(|g| g.target).collect();
        env.step(&goals).expect("step");
    }
    assert!(compared > 0, "some robot had alternatives to score");
    // An unknown learned base is refused up front.
    assert!(RolloutTeacher::with_factory(TeacherConfig::on("nobody"), pc, &registry).is_err());
}

#[test]
fn a_run_can_start_from_a_model_and_be_taught_by_a_learner() {
    let scratch = tempfile::tempdir().expect("temp dir");
    let mut cfg = tiny_teacher_run();
    cfg.net.map_features = false;
    cfg.companions.clear();
    cfg.dagger_target = aim_policy::train::DaggerTarget::ExpectedSteps;
    let opts = |dir: &std::path::Path| Options {
        out: dir.to_path_buf(),
        resume: false,
        stop_after: None,
        command: "test".into(),
        commit: "test".into(),
    };
    let first_dir = scratch.path().join("first");
    let first = train(&cfg, &opts(&first_dir), &mut |_| {}).expect("first run");
    let first_weights = first_dir.join("model.safetensors");

    // Zero rounds from an initial model: the checkpoint is that model.
    let mut start = cfg.clone();
    start.init_model = Some(first_weights.clone());
    start.dagger_rounds = 0;
    let copy_dir = scratch.path().join("copy");
    let copy = train(&start, &opts(&copy_dir), &mut |_| {}).expect("copy run");
    assert_eq!(copy.meta.dagger_rounds_done, 0);
    let a = first.varmap.data().lock().expect("vars").clone();
    let b = copy.varmap.data().lock().expect("vars").clone();
    assert_eq!(a.len(), b.len());
    for (name, v) in &a {
        let w = b.get(name).expect("same variables");
        let diff = (v.as_tensor() - w.as_tensor())
            .and_then(|d| d.abs())
            .and_then(|d| d.max_all())
            .and_then(|d| d.to_scalar::<f32>())
            .expect("compare");
        assert_eq!(diff, 0.0, "{name} differs");
    }

    // One round taught by the first model as the teacher's base.
    let mut taught = start.clone();
    taught.dagger_rounds = 1;
    taught.teacher.base = "first".into();
    taught.teacher_model = Some(first_weights);
    let mut rows = Vec::new();
    let taught_dir = scratch.path().join("taught");
    let p = train(&taught, &opts(&taught_dir), &mut |r| rows.push(r.clone())).expect("taught");
    assert_eq!(p.meta.dagger_rounds_done, 1);
    assert!(
        rows[0].transitions > 0,
        "the learner-based teacher labelled"
    );
    assert!(rows[0].policy_loss.is_finite());
    // A base model that does not exist is a clear error, not a panic.
    taught.teacher_model = Some(scratch.path().join("missing.safetensors"));
    let err = train(&taught, &opts(&scratch.path().join("bad")), &mut |_| {})
        .err()
        .expect("refused");
    assert!(err.to_string().contains("missing"), "{err}");
}

/// The largest absolute difference between two variables' values.
fn max_diff(a: &candle_core::Var, b: &candle_core::Var) -> f32 {
    (a.as_tensor() - b.as_tensor())
        .and_then(|d| d.abs())
        .and_then(|d| d.max_all())
        .and_then(|d| d.to_scalar::<f32>())
        .expect("compare")
}

#[test]
fn a_gated_run_starts_from_an_ncm_model_with_another_models_map_encoder() {
    let scratch = tempfile::tempdir().expect("temp dir");
    let mut cfg = tiny_teacher_run();
    cfg.net.map_gate = true;
    cfg.dagger_rounds = 0;
    // The NCM companion of a gated network has no gate (nothing to scale).
    assert!(cfg.validate().is_ok());
    let save = |net: aim_policy::config::NetConfig, seed: u64, name: &str| {
        let path = scratch.path().join(name).join("model.safetensors");
        let p = Policy::init(aim_policy::ModelMeta::new(net), seed).expect("init");
        p.save(&path).expect("save");
        (p, path)
    };
    let (ncm, ncm_path) = save(
        aim_policy::config::NetConfig {
            map_features: false,
            map_gate: false,
            ..cfg.net.clone()
        },
        1,
        "ncm",
    );
    let (aim, aim_path) = save(
        aim_policy::config::NetConfig {
            map_gate: false,
            ..cfg.net.clone()
        },
        2,
        "aim",
    );
    cfg.init_model = Some(ncm_path.clone());
    cfg.init_map_encoder = Some(aim_path.clone());
    let opts = |dir: &str| Options {
        out: scratch.path().join(dir),
        resume: false,
        stop_after: None,
        command: "test".into(),
        commit: "test".into(),
    };
    let gated = train(&cfg, &opts("gated"), &mut |_| {}).expect("gated run");
    let (g, n, a) = (
        gated.varmap.data().lock().expect("vars").clone(),
        ncm.varmap.data().lock().expect("vars").clone(),
        aim.varmap.data().lock().expect("vars").clone(),
    );
    assert_eq!(g.len(), n.len() + 1, "the gate is the one new variable");
    // (Biases start at 0 in both sources, so only weights can tell them apart.)
    let mut encoder_not_ncm = 0;
    for (name, v) in &g {
        if name == aim_policy::model::MAP_GATE {
            assert_eq!(v.as_tensor().to_vec1::<f32>().expect("gate"), vec![0.0]);
        } else if name.starts_with("scnet.") {
            assert_eq!(max_diff(v, &a[name]), 0.0, "{name} is the encoder's");
            encoder_not_ncm += usize::from(max_diff(v, &n[name]) > 0.0);
        } else {
            assert_eq!(max_diff(v, &n[name]), 0.0, "{name} is the NCM model's");
        }
    }
    assert!(
        encoder_not_ncm > 0,
        "the encoder's weights differ from the NCM's"
    );
    // A start with map features is not a gated network's twin; an encoder
    // from a network without map features is refused.
    let mut bad = cfg.clone();
    bad.init_model = Some(aim_path);
    assert!(train(&bad, &opts("bad-start"), &mut |_| {}).is_err());
    let mut bad = cfg.clone();
    bad.init_map_encoder = Some(ncm_path);
    let err = train(&bad, &opts("bad-encoder"), &mut |_| {})
        .err()
        .expect("refused");
    assert!(err.to_string().contains("init_map_encoder"), "{err}");
}

/// The `train.toml` a run recorded in `benchmarks/<dir>`.
fn recorded_run(dir: &str) -> TrainConfig {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../benchmarks")
        .join(dir)
        .join("train.toml");
    let text = std::fs::read_to_string(&path).expect("the run's train.toml");
    toml::from_str(&text).expect("it parses")
}

/// `aim train --preset search` is the run recorded in
/// `benchmarks/train-search-residual` (BENCHMARKS "The paper's network on
/// the search"), and it is a valid config.
#[test]
fn the_search_preset_is_the_recorded_run() {
    assert_eq!(recorded_run("train-search-residual"), TrainConfig::search());
    TrainConfig::search().validate().expect("a valid config");
}

/// `aim train --preset distill` is the run recorded in
/// `benchmarks/train-distill` (session 31), a valid config, and its
/// teacher searches the world of the predictor shipped in the binary.
#[test]
fn the_distill_preset_is_the_recorded_run() {
    assert_eq!(recorded_run("train-distill"), TrainConfig::distill());
    let cfg = TrainConfig::distill();
    cfg.validate().expect("a valid config");
    assert_eq!(cfg.teacher.world, aim_eval::RolloutWorld::Predicted);
    assert_eq!(
        cfg.teacher_predictor.as_deref(),
        Some(std::path::Path::new(
            aim_policy::checkpoint::SHIPPED_PREDICTOR
        ))
    );
}

/// `aim train --preset heading` is the run recorded in
/// `benchmarks/train-heading` (session 32), a valid config, with networks
/// that know where the robots face and the data-matched one that does not.
#[test]
fn the_heading_preset_is_the_recorded_run() {
    assert_eq!(recorded_run("train-heading"), TrainConfig::heading());
    let cfg = TrainConfig::heading();
    cfg.validate().expect("a valid config");
    assert!(cfg.net.robot_heading);
    let blind = cfg
        .companions
        .iter()
        .find(|c| c.name == "no-heading")
        .expect("the ablation");
    assert!(!blind.net(&cfg.net).robot_heading);
    assert_eq!(blind.net(&cfg.net).residual_base, cfg.net.residual_base);
}
