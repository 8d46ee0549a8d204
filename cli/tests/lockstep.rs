//! Equivalence: `aim sim` in lockstep mode against `aim planner` (two real
//! processes, over Zenoh TCP loopback and over iceoryx2) takes exactly the
//! steps and reaches exactly the coverage of the in-process environment for
//! the same world, planner and seed: classical, learned and search planners.

use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

use aim_mapping::generator::SizeClass;
use aim_planners::{PlannerConfig, PlannerFactory};
use aim_sim::{EnvConfig, World};
use aim_tests::{Proc, TestNet};
use aim_transport::TransportKind;

struct Case {
    planner: &'static str,
    /// `[planner] predictor` of a `predict-` search, relative to the
    /// repository root ("": none).
    predictor: &'static str,
    size_class: SizeClass,
    world_seed: u64,
    robots: usize,
    seed: u64,
    /// `[planner] rollout_steps` of a search (`None`: unset).
    rollout_steps: Option<u64>,
}

fn predictor_path(case: &Case) -> Option<std::path::PathBuf> {
    (!case.predictor.is_empty()).then(|| {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(case.predictor)
    })
}

/// (steps, coverage, complete) of the in-process environment.
fn in_process(case: &Case) -> (u64, f64, bool) {
    let world = Arc::new(World::procedural(case.size_class, case.world_seed).expect("world"));
    // The service's factory: the planner, or the search on its base.
    let base = aim_eval::row_base(case.planner).unwrap_or(case.planner);
    let registry = aim_policy::Registry::load(&[], &[base.to_owned()]).expect("planners");
    let predictor = predictor_path(case).map(|p| {
        let p: Arc<dyn aim_sim::OccupancyPredictor> =
            Arc::new(aim_policy::predict::MapPredictor::load(&p).expect("predictor"));
        p
    });
    let factory = aim_eval::WithSearch::new(Box::new(registry), EnvConfig::default(), predictor)
        .with_teacher(aim_eval::TeacherOverrides {
            rollout_steps: case.rollout_steps,
            ..aim_eval::TeacherOverrides::default()
        });
    let mut planner = factory
        .create(
            case.planner,
            PlannerConfig {
                seed: case.seed,
                ..PlannerConfig::default()
            },
        )
        .expect("planner");
    let (rec, _) = aim_eval::run_episode(
        world,
        case.robots,
        case.seed,
        planner.as_mut(),
        EnvConfig::default(),
        false,
    )
    .expect("episode");
    (rec.steps, rec.coverage, rec.complete)
}

/// (steps, coverage, complete) of `aim planner` + `aim sim` in lockstep.
fn distributed(kind: TransportKind, case: &Case) -> (u64, f64, bool) {
    let net = TestNet::new(kind);
    let fleet = format!("lockstep{}", net.port);
    let planner_cfg = net.write_config(
        &format!("planner-{}", case.planner),
        &format!(
            "fleet = \"{fleet}\"\n{}\n[planner]\nplanner = \"{}\"\npredictor = {:?}\nlockstep = true\n{}[planner.classical]\nseed = {}\n",
            net.transport_section(true),
            case.planner,
            predictor_path(case).map(|p| p.display().to_string()).unwrap_or_default(),
            case.rollout_steps.map(|n| format!("rollout_steps = {n}\n")).unwrap_or_default(),
            case.seed
        ),
    );
    let sim_cfg = net.write_config(
        &format!("sim-{}", case.planner),
        &format!(
            "fleet = \"{fleet}\"\n{}\n[world]\nsize_class = \"{}\"\nworld_seed = {}\n[sim]\nrobots = {}\nseed = {}\nmode = \"lockstep\"\n",
            net.transport_section(false),
            case.size_class,
            case.world_seed,
            case.robots,
            case.seed
        ),
    );
    let report = sim_cfg.with_extension("report.json");
    let mut planner = Proc::spawn(
        "planner",
        Command::new(env!("CARGO_BIN_EXE_aim"))
            .args(["planner", "--config"])
            .arg(&planner_cfg)
            .env("AIM_LOG", "warn"),
    )
    .expect("planner");
    let mut sim = Proc::spawn(
        "sim",
        Command::new(env!("CARGO_BIN_EXE_aim"))
            .args(["sim", "--config"])
            .arg(&sim_cfg)
            .arg("--report")
            .arg(&report)
            .env("AIM_LOG", "warn"),
    )
    .expect("sim");
    let status = sim.wait_exit(Duration::from_secs(300)).expect("sim exits");
    let _ = planner.terminate(Duration::from_secs(10));
    assert!(status.success(), "aim sim failed: {status:?}");
    let text = std::fs::read_to_string(&report).expect("report");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    let l = &v["lockstep"];
    (
        l["steps"].as_u64().expect("steps"),
        l["coverage"].as_f64().expect("coverage"),
        l["complete"].as_bool().expect("complete"),
    )
}

fn check(kind: TransportKind, case: &Case) {
    let want = in_process(case);
    let got = distributed(kind, case);
    assert_eq!(
        got.0,
        want.0,
        "{} {}: steps (distributed, in-process)",
        kind.name(),
        case.planner
    );
    assert!(
        (got.1 - want.1).abs() < 1e-9,
        "{} {}: coverage {} vs {}",
        kind.name(),
        case.planner,
        got.1,
        want.1
    );
    assert_eq!(got.2, want.2, "{} {}: complete", kind.name(), case.planner);
}

const PREDICT: Case = Case {
    planner: "predict-coscan",
    predictor: "benchmarks/predictor/predictor.safetensors",
    size_class: SizeClass::Small,
    world_seed: 5,
    robots: 3,
    seed: 1,
    rollout_steps: None,
};

const CASES: [Case; 6] = [
    Case {
        planner: "hungarian",
        predictor: "",
        size_class: SizeClass::Small,
        world_seed: 4,
        robots: 3,
        seed: 2,
        rollout_steps: None,
    },
    Case {
        planner: "coscan",
        predictor: "",
        size_class: SizeClass::Medium,
        world_seed: 7,
        robots: 4,
        seed: 5,
        rollout_steps: None,
    },
    Case {
        planner: "aim",
        predictor: "",
        size_class: SizeClass::Medium,
        world_seed: 4,
        robots: 5,
        seed: 2,
        rollout_steps: None,
    },
    // The searches decide from the service's view alone.
    Case {
        planner: "lookahead-coscan",
        predictor: "",
        size_class: SizeClass::Small,
        world_seed: 4,
        robots: 3,
        seed: 2,
        rollout_steps: None,
    },
    PREDICT,
    // `[planner] rollout_steps` reaches the service's search (a cap of one
    // step: its rollouts drive to the frontiers and stop).
    Case {
        rollout_steps: Some(1),
        ..PREDICT
    },
];

#[test]
fn lockstep_over_zenoh_equals_the_in_process_environment() {
    for case in &CASES {
        check(TransportKind::Zenoh, case);
    }
}

/// The capped case would prove nothing if the cap did not change its
/// episode: in process, it ends otherwise than the uncapped one.
#[test]
fn the_capped_search_case_is_another_episode() {
    let [.., uncapped, capped] = &CASES;
    assert_eq!(uncapped.rollout_steps, None);
    assert!(capped.rollout_steps.is_some());
    assert_ne!(in_process(capped), in_process(uncapped));
}

#[test]
fn lockstep_over_iceoryx2_equals_the_in_process_environment() {
    for case in &CASES {
        check(TransportKind::Iceoryx2, case);
    }
}

/// A search planner the service cannot run is a config error at start-up,
/// with the reason: a `predict-` search on a file that is no predictor (a
/// policy's weights), a search that reads the ground truth, one on a learned base, a predictor file that is
/// not there, one with a model, a sensor range its rollouts cannot simulate.
#[test]
fn a_search_the_service_cannot_run_is_refused_at_start_up() {
    let net = TestNet::new(TransportKind::Zenoh);
    for (k, (planner, extra, reason)) in [
        (
            "predict-coscan",
            concat!(
                "predictor = \"",
                env!("CARGO_MANIFEST_DIR"),
                "/../policy/models/aim.safetensors\"\n"
            ),
            "unknown field `raster_cells`",
        ),
        ("peek-coscan", "", "ground truth"),
        ("lookahead-aim", "", "a search runs on a classical planner"),
        (
            "coscan",
            "predictor = \"/nonexistent/predictor.safetensors\"\n",
            "predictor /nonexistent/predictor.safetensors",
        ),
        (
            "lookahead-coscan",
            "model = \"policy/models/aim.safetensors\"\n",
            "model is set",
        ),
        (
            "lookahead-coscan",
            "[planner.classical]\nsensor_range_m = -1.0\n",
            "sensor_range_m = -1 must be a positive number of metres",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let cfg = net.write_config(
            &format!("bad-{k}"),
            &format!(
                "fleet = \"bad{k}\"\n{}\n[planner]\nplanner = \"{planner}\"\n{extra}",
                net.transport_section(true)
            ),
        );
        let out = Command::new(env!("CARGO_BIN_EXE_aim"))
            .args(["planner", "--config"])
            .arg(&cfg)
            .env("AIM_LOG", "warn")
            .output()
            .expect("aim planner runs");
        assert!(!out.status.success(), "{planner} started");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(reason), "{planner}: {stderr}");
    }
}
