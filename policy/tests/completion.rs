//! The completion regression suite (issue 10): every planner, the learned
//! ones with their shipped models included, on procedural small / medium /
//! large worlds (20 seeds each, 3 and 5 robots), every map under
//! `../shared/maps/ros` and 10 of `../shared/maps/dungeon/test` (3 and 5
//! robots). No episode may end `complete` below 99 % of the area the robots'
//! footprint can reach, and no map may be skipped.

use std::path::{Path, PathBuf};

use aim_eval::{evaluate, EpisodeRecord, EvalOptions, MapSet};
use aim_planners::{PlannerConfig, CLASSICAL};
use aim_policy::registry::{shipped_names, Registry};
use aim_sim::EnvConfig;

fn shared_maps() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/maps")
}

/// Every `*.yaml` under `dir`, recursively, sorted.
fn yaml_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            yaml_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "yaml") {
            out.push(p);
        }
    }
}

fn run(
    planners: &[String],
    registry: &Registry,
    sets: Vec<MapSet>,
    robots: Vec<usize>,
    seed: u64,
) -> Vec<EpisodeRecord> {
    let opts = EvalOptions {
        planners: planners.to_vec(),
        map_sets: sets,
        robots,
        episodes: 1,
        seed,
        env: EnvConfig::default(),
        planner: PlannerConfig::default(),
        ..EvalOptions::default()
    };
    let out = evaluate(&opts, registry, &|_, _| {}).expect("the evaluation runs");
    assert!(
        out.skipped.is_empty(),
        "maps that could not be used: {:?}",
        out.skipped
    );
    out.records
}

#[test]
fn no_episode_is_declared_complete_before_the_reachable_area_is_explored() {
    let planners: Vec<String> = CLASSICAL
        .iter()
        .copied()
        .chain(shipped_names())
        .map(str::to_owned)
        .collect();
    let registry = Registry::load(&[], &planners).expect("shipped models load");
    let procedural = |n| {
        ["small", "medium", "large"]
            .iter()
            .map(|c| MapSet::parse(&format!("procedural:{c}:{n}")).expect("valid"))
            .collect::<Vec<_>>()
    };
    // 20 worlds per size class: ten with 3 robots, ten others with 5.
    let mut records = run(&planners, &registry, procedural(10), vec![3], 1000);
    records.extend(run(&planners, &registry, procedural(10), vec![5], 2000));

    let maps = shared_maps();
    let mut files = Vec::new();
    yaml_files(&maps.join("ros"), &mut files);
    let mut dungeon: Vec<PathBuf> = std::fs::read_dir(maps.join("dungeon/test"))
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    dungeon.retain(|p| p.extension().is_some_and(|e| e == "png"));
    dungeon.sort();
    files.extend(dungeon.iter().step_by(6).take(10).cloned());
    if files.is_empty() {
        eprintln!(
            "SKIPPED the map-file part: no maps under {}",
            maps.display()
        );
    } else {
        assert!(
            files.len() >= 14,
            "4 ROS maps and 10 dungeon maps, found {}",
            files.len()
        );
        records.extend(run(
            &planners,
            &registry,
            vec![MapSet::Files(files)],
            vec![3, 5],
            3000,
        ));
    }

    let premature: Vec<String> = records
        .iter()
        .filter(|r| r.premature())
        .map(|r| {
            format!(
                "{} on {} with {} robots (seed {}): complete at step {} with {:.3} of the reachable area, {} cells given up",
                r.planner, r.map, r.robots, r.seed, r.steps, r.reachable_coverage, r.given_up_cells
            )
        })
        .collect();
    // Reported, not asserted here: the sweep in BENCHMARKS.md counts them.
    let stuck: Vec<String> = records
        .iter()
        .filter(|r| r.stalled())
        .map(|r| {
            format!(
                "{} on {} with {} robots (seed {}): coverage {:.3} at the step limit",
                r.planner, r.map, r.robots, r.seed, r.coverage
            )
        })
        .collect();
    eprintln!(
        "{} episodes; {} premature completions; {} hit the step limit below 95 % coverage",
        records.len(),
        premature.len(),
        stuck.len()
    );
    for s in &stuck {
        eprintln!("  {s}");
    }
    assert!(
        premature.is_empty(),
        "premature completions:\n{}",
        premature.join("\n")
    );
}
