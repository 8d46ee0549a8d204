//! The `aim` and `ncm` planners behind the `Planner` trait: every goal is a
//! candidate cluster centre or a hold, for any fleet size, deterministically.

use std::sync::Arc;

use aim_mapping::generator::SizeClass;
use aim_planners::{Planner, PlannerConfig};
use aim_policy::{AimPlanner, ModelMeta, NetConfig, Policy};
use aim_sim::{EnvConfig, ExplorationEnv, World};

fn planner(map_features: bool) -> AimPlanner {
    planner_with(NetConfig {
        map_features,
        ..NetConfig::cpu()
    })
}

/// Both session-12 inputs on: distance-aware self-attention and the
/// frontiers' information gain.
fn extended() -> NetConfig {
    NetConfig {
        pairwise_distances: true,
        frontier_gain_radius_m: Some(3.0),
        ..NetConfig::cpu()
    }
}

fn planner_with(net: NetConfig) -> AimPlanner {
    AimPlanner::new(
        Arc::new(Policy::init(ModelMeta::new(net), 1).expect("init")),
        PlannerConfig::default(),
    )
}

#[test]
fn goals_are_cluster_centres_for_any_fleet_size() {
    let world = Arc::new(World::procedural(SizeClass::Medium, 4).expect("world"));
    let nets = [true, false].map(|map_features| NetConfig {
        map_features,
        ..NetConfig::cpu()
    });
    for net in nets.into_iter().chain([extended()]) {
        for robots in [1, 3, 5, 16] {
            let map_features = net.map_features;
            let mut p = planner_with(net.clone());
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

/// The extended inputs hold what their docs say: straight-line distances
/// inside the robot and frontier sets, and each frontier's unknown area.
#[test]
fn pairwise_distances_and_frontier_gain_are_measured_on_the_view() {
    let world = Arc::new(World::procedural(SizeClass::Medium, 4).expect("world"));
    let env =
        ExplorationEnv::reset_sampled(Arc::clone(&world), 3, 9, EnvConfig::default()).expect("env");
    let view = env.view(false);
    let net = extended();
    let input = planner_with(net.clone()).prepare(&view);
    let (nr, nf) = (input.robot_count(), input.frontier_count());
    assert!(nf > 1, "the first view has several frontiers");
    let scale = net.distance_scale_m;
    let robots: Vec<_> = view.robots.iter().map(|p| p.position()).collect();
    for i in 0..nr {
        for j in 0..nr {
            let want = robots[i].distance_m(robots[j]) / scale;
            assert!((f64::from(input.robot_robot[i * nr + j]) - want).abs() < 1e-5);
        }
    }
    let res = view.joint.geometry().resolution_m;
    for (j, &c) in input.candidates.iter().enumerate() {
        for (k, &d) in input.candidates.iter().enumerate() {
            let want = view.cluster_centre(c).distance_m(view.cluster_centre(d)) / scale;
            assert!((f64::from(input.frontier_frontier[j * nf + k]) - want).abs() < 1e-5);
        }
        let area_m2 = aim_planners::utility::information_gain(&view, c, 3.0) as f64 * res * res;
        let gain = f64::from(input.frontiers[j].input[aim_policy::features::GAIN]);
        assert!((gain - (1.0 + area_m2).ln() / 5.0).abs() < 1e-5);
    }
    assert!(
        input
            .frontiers
            .iter()
            .any(|n| n.input[aim_policy::features::GAIN] > 0.0),
        "the first frontiers border unknown space"
    );
    // The paper's network does not compute them.
    let plain = planner(false).prepare(&view);
    assert!(plain.robot_robot.is_empty() && plain.frontier_frontier.is_empty());
    assert!(plain
        .frontiers
        .iter()
        .all(|n| n.input[aim_policy::features::GAIN] == 0.0));
}

/// Robot nodes carry their heading; the turn to set off on the path to a
/// frontier is the follower's whole turn steps from the heading to the
/// path's first bearing, as 0.25 m a step; and a net with `robot_heading`
/// reads the two heading columns.
#[test]
fn a_frontier_behind_a_robot_is_further_by_the_turn_to_it() {
    use aim_mapping::navigate::MotionConfig;
    use aim_policy::features::{turn_steps, HEADING};
    let world = Arc::new(World::procedural(SizeClass::Medium, 4).expect("world"));
    let env =
        ExplorationEnv::reset_sampled(Arc::clone(&world), 3, 9, EnvConfig::default()).expect("env");
    let view = env.view(false);
    let net = NetConfig {
        robot_heading: true,
        ..NetConfig::cpu()
    };
    assert_eq!(
        net.node_columns(),
        vec![0, 1, 2, 3, 4, HEADING, HEADING + 1]
    );
    let input = planner_with(net.clone()).prepare(&view);
    let nf = input.frontier_count();
    let motion = MotionConfig::default();
    let mut turning = 0;
    for (i, pose) in view.robots.iter().enumerate() {
        let n = &input.robots[i].input;
        assert!((f64::from(n[HEADING]) - pose.yaw_rad.cos()).abs() < 1e-6);
        assert!((f64::from(n[HEADING + 1]) - pose.yaw_rad.sin()).abs() < 1e-6);
        for (j, &c) in input.candidates.iter().enumerate() {
            let steps = turn_steps(pose.yaw_rad, view.bearing_rad[i][c], &motion);
            let want = steps * motion.step_m / net.distance_scale_m;
            let got = f64::from(input.robot_frontier_turn[i * nf + j]);
            assert!(
                (got - want).abs() < 1e-6,
                "robot {i} frontier {j}: {got} vs {want}"
            );
            assert!(steps <= 12.0, "at most half a turn");
            turning += usize::from(steps > 0.0);
        }
    }
    assert!(
        turning > 0,
        "some robot must turn to set off to some frontier"
    );
    // Straight ahead: no turn; half a step off: none; a step and a bit: two.
    assert_eq!(turn_steps(0.3, 0.3, &motion), 0.0);
    assert_eq!(turn_steps(0.0, 7f64.to_radians(), &motion), 0.0);
    assert_eq!(turn_steps(0.0, -(23f64).to_radians(), &motion), 2.0);
    assert_eq!(turn_steps(0.0, std::f64::consts::PI, &motion), 12.0);
    assert_eq!(turn_steps(0.0, f64::NAN, &motion), 0.0);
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

/// The same with a search as the base: an untrained residual network on
/// `lookahead-coscan`, and on `predict-coscan` with the session-14
/// predictor named by its file or as `shipped` (the binary's), decides as
/// that search planner (the first decisions of an episode; every decision
/// runs the search).
#[test]
fn the_untrained_residual_policy_on_a_search_is_that_search() {
    let predictor = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../benchmarks/predictor/predictor.safetensors");
    let loaded: Arc<dyn aim_sim::OccupancyPredictor> =
        Arc::new(aim_policy::predict::MapPredictor::load(&predictor).expect("the predictor"));
    let shipped: Arc<dyn aim_sim::OccupancyPredictor> =
        Arc::new(aim_policy::predict::MapPredictor::shipped().expect("the shipped predictor"));
    let file = predictor.display().to_string();
    for (base, named, searched) in [
        ("lookahead-coscan", None, None),
        ("predict-coscan", Some(file.as_str()), Some(&loaded)),
        // What a shipped model names: the predictor in the binary.
        (
            "predict-coscan",
            Some(aim_policy::checkpoint::SHIPPED_PREDICTOR),
            Some(&shipped),
        ),
    ] {
        let mut net = NetConfig::cpu();
        net.residual_base = Some(base.into());
        net.residual_predictor = named.map(str::to_owned);
        let policy = Arc::new(Policy::init(ModelMeta::new(net), 3).expect("init"));
        let pc = PlannerConfig {
            seed: 5,
            ..PlannerConfig::default()
        };
        let mut search = aim_eval::SearchPlanner::for_row(
            base,
            pc,
            EnvConfig::default(),
            searched.map(Arc::clone),
        )
        .expect("search");
        let mut residual = AimPlanner::new(Arc::clone(&policy), pc);
        let world = Arc::new(World::procedural(SizeClass::Small, 2).expect("world"));
        let mut env =
            ExplorationEnv::reset_sampled(world, 3, 5, EnvConfig::default()).expect("env");
        for decision in 0..4 {
            let view = env.view(false);
            let expected = search.decide(&view);
            assert_eq!(
                residual.decide(&view),
                expected,
                "{base}, decision {decision}"
            );
            let goals: Vec<_> = expected.iter().map(|g| g.target).collect();
            env.step(&goals).expect("step");
        }
        assert_eq!(search.unscored(), 0, "{base}: every decision searched");
    }
}

/// A residual base that reads the ground truth, a `predict-` base without
/// its predictor, and a predictor without such a base are config errors.
#[test]
fn a_residual_base_a_planner_cannot_run_is_refused() {
    let with = |base: Option<&str>, predictor: Option<&str>| NetConfig {
        residual_base: base.map(str::to_owned),
        residual_predictor: predictor.map(str::to_owned),
        ..NetConfig::cpu()
    };
    for (cfg, reason) in [
        (with(Some("peek-coscan"), None), "ground truth"),
        (with(Some("rollout-coscan"), None), "ground truth"),
        (with(Some("predict-coscan"), None), "residual_predictor"),
        (
            with(Some("coscan"), Some("p.safetensors")),
            "residual_predictor",
        ),
        (with(None, Some("p.safetensors")), "residual_predictor"),
        (with(Some("lookahead-warp"), None), "classical planner"),
        (with(Some("warp"), None), "residual_base"),
    ] {
        let e = cfg.validate().expect_err(reason);
        assert!(e.to_string().contains(reason), "{e}");
    }
    with(Some("lookahead-coscan"), None)
        .validate()
        .expect("a search on the view alone");
    // A predictor file that is not there is an error when the policy loads.
    let missing = with(
        Some("predict-coscan"),
        Some("/nonexistent/predictor.safetensors"),
    );
    let Err(e) = Policy::init(ModelMeta::new(missing), 0) else {
        panic!("a missing predictor was accepted");
    };
    let e = e.to_string();
    assert!(
        e.contains("residual_predictor") && e.contains("/nonexistent/predictor.safetensors"),
        "{e}"
    );
}

/// The predicted gain holds what its doc says: the unknown cells within the
/// gain radius that the gain predictor predicts free, encoded as the gain
/// is; it never exceeds the unknown area, some frontier of the first view
/// has some, and a net without `gain_predictor` reads 0 there.
#[test]
fn the_predicted_gain_counts_the_predicted_free_unknown_cells() {
    use aim_policy::features::{GAIN, PREDICTED_GAIN};
    use aim_sim::OccupancyPredictor;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../benchmarks/predictor/predictor.safetensors");
    let predictor = aim_policy::predict::MapPredictor::load(&path).expect("the predictor");
    let world = Arc::new(World::procedural(SizeClass::Medium, 4).expect("world"));
    let env =
        ExplorationEnv::reset_sampled(Arc::clone(&world), 3, 9, EnvConfig::default()).expect("env");
    let view = env.view(false);
    let net = NetConfig {
        gain_predictor: Some(path.display().to_string()),
        ..extended()
    };
    assert_eq!(
        net.node_columns(),
        vec![0, 1, 2, 3, 4, GAIN, PREDICTED_GAIN]
    );
    let input = planner_with(net).prepare(&view);
    let free = predictor.predict_free(view.joint).expect("prediction");
    let g = *view.joint.geometry();
    let encode = |cells: usize| (1.0 + cells as f64 * g.resolution_m.powi(2)).ln() / 5.0;
    let mut some = false;
    for (j, &c) in input.candidates.iter().enumerate() {
        let centre = view.clusters[c].center;
        let r = (3.0 / g.resolution_m).round() as i32;
        let mut want = 0;
        for dy in -r..=r {
            for dx in -r..=r {
                let cell = aim_mapping::Cell::new(centre.x + dx, centre.y + dy);
                let inside = dx * dx + dy * dy <= r * r;
                let unknown = view.joint.get(cell) == aim_mapping::CellState::Unknown;
                if inside && unknown && g.index(cell).is_some_and(|i| free[i]) {
                    want += 1;
                }
            }
        }
        let node = &input.frontiers[j].input;
        assert!((f64::from(node[PREDICTED_GAIN]) - encode(want)).abs() < 1e-5);
        assert!(node[PREDICTED_GAIN] <= node[GAIN] + 1e-6);
        some |= want > 0;
    }
    assert!(
        some,
        "the predictor sees free space behind some first frontier"
    );
    let plain = planner_with(extended()).prepare(&view);
    assert_eq!(extended().node_columns(), vec![0, 1, 2, 3, 4, GAIN]);
    assert!(plain
        .frontiers
        .iter()
        .all(|n| n.input[PREDICTED_GAIN] == 0.0));
}

/// A gain predictor without a gain radius is a config error, and one whose
/// file is not there is an error naming the field and the path when the
/// policy loads.
#[test]
fn a_gain_predictor_it_cannot_use_is_refused() {
    let no_radius = NetConfig {
        gain_predictor: Some("p.safetensors".into()),
        ..NetConfig::cpu()
    };
    let e = no_radius.validate().expect_err("no radius").to_string();
    assert!(e.contains("frontier_gain_radius_m"), "{e}");
    let missing = NetConfig {
        gain_predictor: Some("/nonexistent/gain.safetensors".into()),
        ..extended()
    };
    let Err(e) = Policy::init(ModelMeta::new(missing), 0) else {
        panic!("a missing gain predictor was accepted");
    };
    let e = e.to_string();
    assert!(
        e.contains("gain_predictor") && e.contains("/nonexistent/gain.safetensors"),
        "{e}"
    );
}

/// A model naming the shipped predictor records that predictor's digest
/// when it is saved, and a binary shipping another predictor refuses it
/// (a digest that does not match); one saved before the digest existed
/// still loads.
#[test]
fn a_model_on_the_shipped_predictor_records_which_one() {
    let mut net = NetConfig::cpu();
    net.residual_base = Some("predict-coscan".into());
    net.residual_predictor = Some(aim_policy::checkpoint::SHIPPED_PREDICTOR.into());
    let policy = Policy::init(ModelMeta::new(net), 3).expect("init");
    let dir = std::env::temp_dir().join(format!("aim-shipped-digest-{}", std::process::id()));
    let weights = dir.join("model.safetensors");
    policy.save(&weights).expect("save");
    let meta_file = aim_policy::checkpoint::meta_path(&weights);
    let meta: ModelMeta =
        serde_json::from_str(&std::fs::read_to_string(&meta_file).expect("meta")).expect("json");
    let digest = aim_policy::predict::MapPredictor::shipped_digest();
    assert!(
        digest.starts_with("fnv1a64:") && digest.len() == 24,
        "{digest}"
    );
    assert_eq!(meta.shipped_predictor.as_deref(), Some(digest.as_str()));
    Policy::load(&weights).expect("the same predictor loads");

    let mut other = meta.clone();
    other.shipped_predictor = Some("fnv1a64:0000000000000000".into());
    std::fs::write(&meta_file, serde_json::to_string(&other).expect("json")).expect("write");
    let err = Policy::load(&weights)
        .err()
        .expect("another predictor is refused");
    assert!(
        err.to_string().contains("fnv1a64:0000000000000000"),
        "{err}"
    );

    let mut older = meta;
    older.shipped_predictor = None;
    std::fs::write(&meta_file, serde_json::to_string(&older).expect("json")).expect("write");
    Policy::load(&weights).expect("a model without the digest loads");
    std::fs::remove_dir_all(&dir).ok();

    // A model on a predictor file records nothing.
    let mut net = NetConfig::cpu();
    net.residual_base = Some("coscan".into());
    let plain = Policy::init(ModelMeta::new(net), 3).expect("init");
    assert!(!plain.meta.names_shipped_predictor());
}
