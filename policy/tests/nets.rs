//! The networks: shapes, Sinkhorn marginals, permutation equivariance, and
//! that one training loss reaches every parameter.

use std::sync::Arc;

use aim_mapping::generator::SizeClass;
use aim_policy::config::{NetConfig, MAP_CHANNELS};
use aim_policy::features::{Node, PolicyInput};
use aim_policy::nets::log_sinkhorn;
use aim_policy::train::{rollout, update, TrainConfig};
use aim_policy::{ModelMeta, Policy};
use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};

fn small_net() -> NetConfig {
    NetConfig {
        raster_cells: 32,
        funet_pool: 2,
        max_frontiers: 8,
        ..NetConfig::default()
    }
}

/// The small network with the session-12 inputs: distance-aware robot and
/// frontier self-attention, and the frontiers' information gain.
fn pairwise_net() -> NetConfig {
    NetConfig {
        pairwise_distances: true,
        frontier_gain_radius_m: Some(3.0),
        ..small_net()
    }
}

fn policy(cfg: NetConfig) -> Policy {
    Policy::init(ModelMeta::new(cfg), 7).expect("init")
}

fn node(rng: &mut impl Rng, robot: bool, side: f64) -> Node {
    let (x, y) = (rng.random::<f64>() * side, rng.random::<f64>() * side);
    let class = if robot { [1.0, 0.0] } else { [0.0, 1.0] };
    Node {
        input: [
            class[0],
            class[1],
            (x / side) as f32,
            (y / side) as f32,
            rng.random(),
            if robot { 0.0 } else { rng.random() },
            if robot { 0.0 } else { rng.random() },
            if robot { rng.random() } else { 0.0 },
            if robot { rng.random() } else { 0.0 },
        ],
        raster_xy: (x, y),
    }
}

/// Pairwise raster-pixel distances inside a node set, `[n * n]` (empty when
/// the network does not use them).
fn within(nodes: &[Node], cfg: &NetConfig) -> Vec<f32> {
    if !cfg.pairwise_distances {
        return Vec::new();
    }
    let d = |a: &Node, b: &Node| {
        let (dx, dy) = (a.raster_xy.0 - b.raster_xy.0, a.raster_xy.1 - b.raster_xy.1);
        (dx.hypot(dy) / cfg.raster_cells as f64) as f32
    };
    nodes
        .iter()
        .flat_map(|a| nodes.iter().map(move |b| d(a, b)))
        .collect()
}

fn random_input(seed: u64, nr: usize, nf: usize, cfg: &NetConfig) -> PolicyInput {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let s = cfg.raster_cells as f64;
    let side = cfg.raster_cells;
    let raster: Vec<f32> = (0..MAP_CHANNELS * side * side)
        .map(|_| f32::from(rng.random_bool(0.3)))
        .collect();
    let robots: Vec<Node> = (0..nr).map(|_| node(&mut rng, true, s)).collect();
    let frontiers: Vec<Node> = (0..nf).map(|_| node(&mut rng, false, s)).collect();
    let past_robots: Vec<Node> = (0..2 * nr).map(|_| node(&mut rng, true, s)).collect();
    let past_goals: Vec<Node> = (0..nr).map(|_| node(&mut rng, false, s)).collect();
    let mut reachable: Vec<bool> = (0..nr * nf).map(|_| rng.random_bool(0.8)).collect();
    reachable[0] = true;
    PolicyInput {
        raster,
        privileged: None,
        robot_frontier: (0..nr * nf).map(|_| rng.random()).collect(),
        robot_frontier_turn: (0..nr * nf).map(|_| rng.random()).collect(),
        reachable,
        robot_past: (0..nr * past_robots.len()).map(|_| rng.random()).collect(),
        frontier_past: (0..nf * past_goals.len()).map(|_| rng.random()).collect(),
        candidates: (0..nf).collect(),
        base_choice: vec![0.0; nr * nf],
        robot_robot: within(&robots, cfg),
        frontier_frontier: within(&frontiers, cfg),
        robots,
        frontiers,
        past_robots,
        past_goals,
    }
}

fn assignment(p: &Policy, input: &PolicyInput) -> Vec<Vec<f32>> {
    let net = &p.net;
    let f = net
        .features(&net.rasters(&[&input.raster], MAP_CHANNELS).expect("raster"))
        .expect("scnet")
        .squeeze(0)
        .expect("squeeze");
    net.assignment(input, Some(&f))
        .expect("assignment")
        .to_vec2()
        .expect("vec")
}

#[test]
fn output_shapes() {
    let cfg = small_net();
    let p = policy(cfg.clone());
    let inputs: Vec<PolicyInput> = (0..3).map(|s| random_input(s, 3, 5, &cfg)).collect();
    let rasters: Vec<&[f32]> = inputs.iter().map(|i| i.raster.as_slice()).collect();
    let x = p.net.rasters(&rasters, MAP_CHANNELS).expect("stack");
    assert_eq!(x.dims(), &[3, 5, 32, 32]);
    let f = p.net.features(&x).expect("scnet");
    assert_eq!(f.dims(), &[3, 32, 4, 4]);
    assert_eq!(p.net.value(&f, Some(&f)).expect("value").dims(), &[3]);
    assert_eq!(p.net.value(&f, None).expect("value").dims(), &[3]);
    let two = p.net.rasters(&rasters, 2).expect("stack");
    let e = p.net.mi().embed(&two).expect("embed");
    assert_eq!(p.net.mi().score(&e, &e).expect("score").dims(), &[3]);
    assert_eq!(
        p.net.mi().score_pairs(&e, &e).expect("pairs").dims(),
        &[3, 3]
    );
    let a = assignment(&p, &inputs[0]);
    assert_eq!((a.len(), a[0].len()), (3, 5));

    // A distance-aware network reads the pairwise distances; an input built
    // without them is an error, not a panic.
    let pw = pairwise_net();
    let q = policy(pw.clone());
    let input = random_input(4, 3, 5, &pw);
    assert_eq!(input.frontier_frontier.len(), 25);
    assert_eq!(assignment(&q, &input).len(), 3);
    let mut without = input.clone();
    without.frontier_frontier.clear();
    let f = q
        .net
        .features(
            &q.net
                .rasters(&[&input.raster], MAP_CHANNELS)
                .expect("raster"),
        )
        .expect("scnet")
        .squeeze(0)
        .expect("squeeze");
    assert!(q.net.assignment(&without, Some(&f)).is_err());
}

#[test]
fn sinkhorn_marginals() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for (nr, nf) in [(4, 4), (3, 7), (5, 2)] {
        let a: Vec<f32> = (0..nr * nf).map(|_| rng.random_range(-3.0..3.0)).collect();
        let a = Tensor::from_vec(a, (nr, nf), &Device::Cpu).expect("tensor");
        let p = log_sinkhorn(&a, 300).expect("sinkhorn").exp().expect("exp");
        let rows: Vec<f32> = p.sum(1).expect("rows").to_vec1().expect("v");
        let cols: Vec<f32> = p.sum(0).expect("cols").to_vec1().expect("v");
        for r in rows {
            assert!((r - 1.0).abs() < 1e-4, "row sum {r} ({nr}x{nf})");
        }
        // Square: doubly stochastic. More frontiers: each taken at most once
        // (the dustbin holds the rest). More robots: frontiers shared evenly.
        let total: f32 = cols.iter().sum();
        assert!((total - nr as f32).abs() < 1e-3);
        for c in cols {
            if nr == nf {
                assert!((c - 1.0).abs() < 1e-3, "column sum {c} ({nr}x{nf})");
            } else if nf > nr {
                assert!(c <= 1.0 + 1e-3, "column sum {c} ({nr}x{nf})");
            } else {
                let want = nr as f32 / nf as f32;
                assert!(
                    (c - want).abs() < 1e-3,
                    "column sum {c}, want {want} ({nr}x{nf})"
                );
            }
        }
    }
    // A robot may commit to one frontier: one dominant score per row gives
    // probabilities near 1, which uniform column marginals would forbid.
    let mut a = vec![-5.0f32; 2 * 10];
    a[3] = 5.0;
    a[10 + 7] = 5.0;
    let a = Tensor::from_vec(a, (2, 10), &Device::Cpu).expect("tensor");
    let p: Vec<Vec<f32>> = log_sinkhorn(&a, 50)
        .expect("sinkhorn")
        .exp()
        .expect("exp")
        .to_vec2()
        .expect("v");
    assert!(p[0][3] > 0.95 && p[1][7] > 0.95, "{p:?}");
}

#[test]
fn permuting_robots_or_frontiers_permutes_the_assignment() {
    permutation_equivariance(small_net());
    permutation_equivariance(pairwise_net());
}

fn permutation_equivariance(cfg: NetConfig) {
    let p = policy(cfg.clone());
    let (nr, nf) = (4, 6);
    let input = random_input(11, nr, nf, &cfg);
    let base = assignment(&p, &input);

    let robot_perm = [2, 0, 3, 1];
    let mut by_robot = input.clone();
    by_robot.robots = robot_perm.iter().map(|&r| input.robots[r]).collect();
    let npr = input.past_robots.len();
    by_robot.robot_frontier.clear();
    by_robot.reachable.clear();
    by_robot.robot_past.clear();
    for &r in &robot_perm {
        by_robot
            .robot_frontier
            .extend_from_slice(&input.robot_frontier[r * nf..(r + 1) * nf]);
        by_robot
            .reachable
            .extend_from_slice(&input.reachable[r * nf..(r + 1) * nf]);
        by_robot
            .robot_past
            .extend_from_slice(&input.robot_past[r * npr..(r + 1) * npr]);
    }
    by_robot.robot_robot = within(&by_robot.robots, &cfg);
    let permuted = assignment(&p, &by_robot);
    for (k, &r) in robot_perm.iter().enumerate() {
        for j in 0..nf {
            assert!(
                (permuted[k][j] - base[r][j]).abs() < 1e-3,
                "robot {r} frontier {j}"
            );
        }
    }

    let frontier_perm = [5, 3, 0, 1, 4, 2];
    let mut by_frontier = input.clone();
    by_frontier.frontiers = frontier_perm.iter().map(|&f| input.frontiers[f]).collect();
    by_frontier.candidates = frontier_perm.to_vec();
    let npg = input.past_goals.len();
    by_frontier.frontier_past.clear();
    for &f in &frontier_perm {
        by_frontier
            .frontier_past
            .extend_from_slice(&input.frontier_past[f * npg..(f + 1) * npg]);
    }
    for r in 0..nr {
        for (k, &f) in frontier_perm.iter().enumerate() {
            by_frontier.robot_frontier[r * nf + k] = input.robot_frontier[r * nf + f];
            by_frontier.reachable[r * nf + k] = input.reachable[r * nf + f];
        }
    }
    by_frontier.frontier_frontier = within(&by_frontier.frontiers, &cfg);
    let permuted = assignment(&p, &by_frontier);
    for r in 0..nr {
        for (k, &f) in frontier_perm.iter().enumerate() {
            assert!(
                (permuted[r][k] - base[r][f]).abs() < 1e-3,
                "robot {r} frontier {f}"
            );
        }
    }
}

#[test]
fn one_training_loss_reaches_every_parameter() {
    gradient_reaches_every_parameter(small_net());
    gradient_reaches_every_parameter(pairwise_net());
    gradient_reaches_every_parameter(NetConfig {
        map_gate: true,
        ..small_net()
    });
}

fn set_map_gate(p: &Policy, value: f32) {
    let vars = p.varmap.data().lock().expect("lock");
    vars.get(aim_policy::model::MAP_GATE)
        .expect("the gate")
        .set(&Tensor::new(&[value], &Device::Cpu).expect("tensor"))
        .expect("set");
}

#[test]
fn a_gated_network_started_from_an_ncm_model_is_that_model_until_the_gate_opens() {
    let ncm_cfg = NetConfig {
        map_features: false,
        ..small_net()
    };
    let gated_cfg = NetConfig {
        map_gate: true,
        ..small_net()
    };
    assert!(gated_cfg.warm_starts_from(&ncm_cfg));
    assert!(!small_net().warm_starts_from(&ncm_cfg), "no gate, no twin");
    assert!(
        !gated_cfg.warm_starts_from(&small_net()),
        "a start with map features is not the NCM twin"
    );
    assert!(!gated_cfg.warm_starts_from(&NetConfig {
        max_frontiers: 4,
        ..ncm_cfg.clone()
    }));
    assert!(NetConfig {
        map_gate: true,
        map_features: false,
        ..small_net()
    }
    .validate()
    .is_err());
    let ncm = policy(ncm_cfg);
    let gated = Policy::init(ModelMeta::new(gated_cfg.clone()), 11).expect("init");
    let copied = gated.copy_from(&ncm, "").expect("copy");
    assert_eq!(
        copied + 1,
        gated.varmap.all_vars().len(),
        "all but the gate"
    );
    // Every tensor came over; the map encoder's are the NCM model's unused
    // (random) ones, so the gate alone keeps them out.
    for seed in 0..4 {
        let input = random_input(seed, 3, 6, &gated_cfg);
        assert_eq!(assignment(&ncm, &input), assignment(&gated, &input));
    }
    set_map_gate(&gated, 0.5);
    let input = random_input(9, 3, 6, &gated_cfg);
    assert_ne!(assignment(&ncm, &input), assignment(&gated, &input));
    // A source with a tensor this network lacks is an error.
    let plain = policy(small_net());
    assert!(plain.copy_from(&gated, "").is_err());
}

fn gradient_reaches_every_parameter(net: NetConfig) {
    let train = TrainConfig {
        net,
        ..TrainConfig::cpu()
    };
    let p = Arc::new(policy(train.net.clone()));
    if train.net.map_gate {
        // Opened: at 0 the gate keeps the map encoder out by design.
        set_map_gate(&p, 0.5);
    }
    let world = Arc::new(aim_sim::World::procedural(SizeClass::Small, 3).expect("world"));
    let env = aim_sim::EnvConfig {
        max_steps: 200,
        ..Default::default()
    };
    let episode = rollout::run(
        world,
        3,
        1,
        Arc::clone(&p),
        rollout::Driver::Policy {
            seed: 2,
            temperature: 1.0,
        },
        env,
        None,
    )
    .expect("rollout");
    assert!(
        episode.transitions.iter().any(|t| t.acts()),
        "no decision acted"
    );
    assert!(episode
        .transitions
        .iter()
        .all(|t| t.input.privileged.is_some()));
    let batch: Vec<update::Target> = episode
        .transitions
        .iter()
        .take(8)
        .map(|t| update::Target {
            t,
            advantage: 1.0,
            ret: 0.5,
        })
        .collect();
    let (loss, parts) =
        update::minibatch_loss(&p.net, &batch, &train, &update::Objective::Ppo, 1.0, 1.0)
            .expect("loss");
    assert!(parts.value.is_finite() && parts.policy.is_finite() && parts.mi.is_finite());
    let grads = loss.backward().expect("backward");
    let data = p.varmap.data().lock().expect("lock");
    let mut missing: Vec<&String> = data
        .iter()
        .filter(|(_, v)| {
            grads.get(v).is_none_or(|g| {
                g.abs()
                    .and_then(|a| a.sum_all())
                    .and_then(|s| s.to_scalar::<f32>())
                    .unwrap_or(0.0)
                    == 0.0
            })
        })
        .map(|(k, _)| k)
        .collect();
    missing.sort();
    assert!(
        missing.is_empty(),
        "parameters without gradient: {missing:?}"
    );
}

#[test]
fn checkpoint_round_trip_and_bad_files() {
    let cfg = small_net();
    let p = policy(cfg.clone());
    let scratch = tempfile::tempdir().expect("temp dir");
    let dir = scratch.path();
    let path = dir.join("m.safetensors");
    p.save(&path).expect("save");
    let q = Policy::load(&path).expect("load");
    let input = random_input(5, 3, 4, &cfg);
    assert_eq!(assignment(&p, &input), assignment(&q, &input));
    assert_eq!(q.meta, p.meta);

    // Weights from another network size are refused with a clear error.
    let other = policy(NetConfig {
        feature_channels: 16,
        ..cfg.clone()
    });
    let other_path = dir.join("other.safetensors");
    other.save(&other_path).expect("save");
    let bytes = std::fs::read(&other_path).expect("read");
    let meta = serde_json::to_string(&p.meta).expect("json");
    let err = Policy::from_bytes(&bytes, &meta)
        .err()
        .expect("shape mismatch refused");
    assert!(err.to_string().contains("shape"), "{err}");
    // Garbage weights and a missing metadata file are errors, not panics.
    assert!(Policy::from_bytes(b"not safetensors", &meta).is_err());
    std::fs::remove_file(path.with_extension("json")).expect("rm");
    assert!(Policy::load(&path).is_err());
}

/// The MI network learns: on pairs (global map, partial view of it) the
/// Donsker-Varadhan bound rises well above zero when trained on its own
/// loss (shuffled in-batch negatives), at the learning rate 1e-3.
#[test]
fn the_mi_estimator_learns_a_positive_bound() {
    use candle_nn::Optimizer;
    let cfg = small_net();
    let p = policy(cfg.clone());
    let s = cfg.raster_cells;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let b = 8;
    let mut global = Vec::new();
    let mut partial = Vec::new();
    for _ in 0..b {
        let m: Vec<f32> = (0..2 * s * s)
            .map(|_| f32::from(rng.random_bool(0.4)))
            .collect();
        let seen: Vec<f32> = m
            .iter()
            .enumerate()
            .map(|(i, &v)| if (i % s) < s / 2 { v } else { 0.0 })
            .collect();
        global.extend(m);
        partial.extend(seen);
    }
    let g = Tensor::from_vec(global, (b, 2, s, s), &Device::Cpu).expect("g");
    let m = Tensor::from_vec(partial, (b, 2, s, s), &Device::Cpu).expect("m");
    let vars: Vec<candle_core::Var> = p
        .varmap
        .data()
        .lock()
        .expect("lock")
        .iter()
        .filter(|(k, _)| k.starts_with("mi."))
        .map(|(_, v)| v.clone())
        .collect();
    let mut opt = candle_nn::AdamW::new(
        vars,
        candle_nn::ParamsAdamW {
            lr: 1e-3,
            weight_decay: 0.0,
            ..Default::default()
        },
    )
    .expect("opt");
    let bound = |p: &Policy| {
        let eg = p.net.mi().embed(&g).expect("embed");
        let em = p.net.mi().embed(&m).expect("embed");
        update::dv_bound(&p.net, &eg, &em).expect("bound")
    };
    let before = bound(&p).to_scalar::<f32>().expect("scalar");
    for _ in 0..150 {
        let loss = bound(&p).neg().expect("neg");
        opt.backward_step(&loss).expect("step");
    }
    let after = bound(&p).to_scalar::<f32>().expect("scalar");
    assert!(before.abs() < 0.1, "untrained bound {before}");
    // The bound is at most ln(B) = 2.08 for B = 8 in-batch negatives.
    assert!(
        after > 1.0,
        "DV bound after training: {after} (before {before})"
    );
}
