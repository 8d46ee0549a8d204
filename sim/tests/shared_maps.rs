//! The development maps in `../shared/maps`: exact cell counts of the loaders
//! against the numbers published with the maps, and worlds built from them.
//! When the folder is absent (outside the project's machines) the tests say so
//! and pass nothing off as checked.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use aim_mapping::mapfile::{load_map, LoadOptions};
use aim_mapping::CellState;
use aim_sim::{EnvConfig, ExplorationEnv, World};

fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/maps");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("SKIPPED: {} not found", p.display());
        None
    }
}

fn counts(path: &Path) -> (usize, usize, usize) {
    let map = load_map(path, LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    (
        map.grid.count(CellState::Free),
        map.grid.count(CellState::Occupied),
        map.grid.count(CellState::Unknown),
    )
}

#[test]
fn ros_maps_load_with_the_published_cell_counts() {
    let Some(maps) = shared() else { return };
    let ros = maps.join("ros");
    // Free / occupied / unknown under each YAML's thresholds (maps/ros/SOURCE.md).
    assert_eq!(
        counts(&ros.join("nav2_bringup/depot.yaml")),
        (179_481, 5_947, 0)
    );
    assert_eq!(
        counts(&ros.join("nav2_bringup/tb3_sandbox.yaml")),
        (7_903, 870, 138_683)
    );
    assert_eq!(
        counts(&ros.join("turtlebot3_navigation2/map.yaml")),
        (7_939, 795, 138_722)
    );
    let depot =
        load_map(&ros.join("nav2_bringup/depot.yaml"), LoadOptions::default()).expect("depot");
    assert_eq!((depot.grid.width(), depot.grid.height()), (604, 307));
    assert_eq!(depot.grid.geometry().resolution_m, 0.05);
}

#[test]
fn dungeon_png_matches_free_area_csv() {
    let Some(maps) = shared() else { return };
    let csv = std::fs::read_to_string(maps.join("dungeon/free_area.csv")).expect("csv");
    let mut checked = 0;
    for line in csv.lines().skip(1).take(12) {
        let f: Vec<&str> = line.split(',').collect();
        let path = maps.join("dungeon").join(f[0]).join(f[1]);
        let free: usize = f[2].parse().expect("free_px");
        let obstacle: usize = f[3].parse().expect("obstacle_px");
        let map = load_map(&path, LoadOptions::default()).expect("png");
        assert_eq!(map.grid.count(CellState::Free), free, "{}", f[1]);
        assert_eq!(map.grid.count(CellState::Occupied), obstacle, "{}", f[1]);
        assert_eq!(map.starts.len(), 1, "the start marker is found");
        checked += 1;
    }
    assert_eq!(checked, 12);
}

#[test]
fn worlds_from_map_files_are_explorable() {
    let Some(maps) = shared() else { return };
    for path in [
        maps.join("dungeon/test/img_10000.png"),
        maps.join("ros/turtlebot3_navigation2/map.yaml"),
    ] {
        let world = Arc::new(World::from_file(&path, LoadOptions::default()).expect("world"));
        let g = world.truth.geometry();
        assert!(g.width >= 480 && g.height >= 480);
        assert!(
            world.free_area_m2() > 5.0,
            "{}: {} m2",
            world.name,
            world.free_area_m2()
        );
        let env = ExplorationEnv::reset_sampled(Arc::clone(&world), 3, 1, EnvConfig::default())
            .expect("starts");
        assert!(env.coverage() > 0.0);
        if let Some(hint) = world.start_hint {
            assert!(
                world.is_free(hint),
                "the dungeon start marker is free space"
            );
        }
    }
    // The warehouse (50 m tall) grows the grid beyond 480 cells.
    let warehouse = World::from_file(
        &maps.join("ros/nav2_bringup/warehouse.yaml"),
        LoadOptions::default(),
    )
    .expect("warehouse");
    assert!(
        warehouse.truth.height() > 480,
        "grid grows to {}",
        warehouse.truth.height()
    );
}
