//! `aim bench mapping`: the map algorithms against baselines measured in the
//! same run.
//!
//! * FMM on a 480 x 480 procedural map with walls against scikit-fmm (installed
//!   from PyPI into a venv under `target/`) on the identical map and source.
//!   Source initialisation: ours seeds the source cell centre at distance 0;
//!   scikit-fmm gets phi = -1 at the source cell and +1 elsewhere, so its zero
//!   level set lies half a cell from the source centre and its distances are
//!   ours minus 0.5 cell. The difference reported is |ours - (skfmm + 0.5)| on
//!   cells both reach.
//! * Scan integration in cell updates per second, against a naive fixed-step
//!   ray marcher (quarter-cell steps) doing the same work.
//! * The planner's per-decision analysis (costmap, frontier clusters, the
//!   distance from every robot to every cluster) on the joint maps of a real
//!   episode (large world, 4 robots, CoScan), marching each robot's field
//!   only until every cluster's distance is settled, against the same
//!   analysis with full marches.
//! * Simulation throughput in robot-steps per second on one core (action,
//!   collision check, 90° / 3 m depth scan, scan fused into the robot's map),
//!   against the same step with the naive marcher.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Instant;

use aim_mapping::generator::SizeClass;
use aim_mapping::navigate::Action;
use aim_mapping::raycast::{integrate_scan_with, RangeScan};
use aim_mapping::{Cell, CellState, FastMarching, OccupancyGrid, Pose2, WorldPoint};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::sensor::{scan, SensorConfig};
use crate::{Simulator, World};

#[derive(Debug, Clone, Serialize)]
pub struct MappingReport {
    pub fmm_ms: f64,
    pub fmm_reached: usize,
    pub skfmm_ms: Option<f64>,
    pub fmm_speedup: Option<f64>,
    pub fmm_max_abs_diff_cells: Option<f64>,
    pub fmm_cells_compared: usize,
    pub skfmm_note: String,
    pub integrate_cell_updates_per_sec: f64,
    pub naive_cell_updates_per_sec: f64,
    pub sim_robot_steps_per_sec: f64,
    pub naive_sim_robot_steps_per_sec: f64,
    /// Decisions of the episode the analysis was timed on.
    pub analysis_decisions: usize,
    pub analysis_ms_mean: f64,
    pub analysis_full_march_ms_mean: f64,
}

/// The (upper) median of the timings.
fn median(v: Vec<f64>) -> f64 {
    let [m] = aim_stats::percentiles(v, [0.5]);
    m
}

/// Runs every mapping benchmark. `work_dir` holds the venv and scratch files.
pub fn run(work_dir: &Path, progress: &mut dyn FnMut(&str)) -> Result<MappingReport, String> {
    let world = World::procedural(SizeClass::Large, 7).map_err(|e| e.to_string())?;
    let (g, passable) = walled_grid();
    let source = Cell::new(17, 23);

    progress("FMM (ours) ...");
    let mut fmm = FastMarching::new();
    let ours = fmm.solve(&g, &passable, &[source]);
    let fmm_ms = median(
        (0..51)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(fmm.solve_in_place(&g, &passable, &[source]));
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    );

    progress("FMM (scikit-fmm, installing it into a venv if needed) ...");
    let (skfmm_ms, diff, compared, note) = match skfmm_side(work_dir, &g, &passable, source) {
        Ok((ms, sk)) => {
            let mut max_diff = 0.0f64;
            let mut n = 0usize;
            for (i, &d) in ours.as_cells().iter().enumerate() {
                let s = sk[i];
                if passable[i] && d.is_finite() && s.is_finite() {
                    max_diff = max_diff.max((d as f64 - (s + 0.5)).abs());
                    n += 1;
                }
            }
            (
                Some(ms),
                Some(max_diff),
                n,
                "scikit-fmm order=1, dx=1".to_owned(),
            )
        }
        Err(e) => (None, None, 0, format!("scikit-fmm unavailable: {e}")),
    };

    progress("scan integration ...");
    let (integrate, naive) = integration_rates(&world);
    progress("per-decision analysis ...");
    let (decisions, analysis_ms, full_ms) = analysis_times()?;
    progress("simulation throughput ...");
    let (sim_rate, naive_sim_rate) = sim_rates(world);
    Ok(MappingReport {
        fmm_ms,
        fmm_reached: ours.as_cells().iter().filter(|d| d.is_finite()).count(),
        skfmm_ms,
        fmm_speedup: skfmm_ms.map(|s| s / fmm_ms),
        fmm_max_abs_diff_cells: diff,
        fmm_cells_compared: compared,
        skfmm_note: note,
        integrate_cell_updates_per_sec: integrate,
        naive_cell_updates_per_sec: naive,
        sim_robot_steps_per_sec: sim_rate,
        naive_sim_robot_steps_per_sec: naive_sim_rate,
        analysis_decisions: decisions,
        analysis_ms_mean: analysis_ms,
        analysis_full_march_ms_mean: full_ms,
    })
}

/// Mean time of one decision's analysis over the joint maps of a CoScan
/// episode (large procedural world 7, 4 robots, seed 0), with marches that
/// stop once the clusters' distances are settled and with full marches; both
/// must give the same distances (checked). Returns `(decisions, ms, ms)`.
fn analysis_times() -> Result<(usize, f64, f64), String> {
    use aim_mapping::analysis::{analyze_with, March};
    let world = Arc::new(World::procedural(SizeClass::Large, 7).map_err(|e| e.to_string())?);
    let cfg = crate::EnvConfig::default();
    let mut env =
        crate::ExplorationEnv::reset_sampled(world, 4, 0, cfg).map_err(|e| e.to_string())?;
    let mut planner = aim_planners::classical("coscan", aim_planners::PlannerConfig::default())
        .map_err(|e| e.to_string())?;
    let mut states = Vec::new();
    while !env.is_done() {
        let view = env.view(false);
        states.push((
            view.joint.clone(),
            view.robots.iter().map(|p| p.position()).collect::<Vec<_>>(),
        ));
        let goals: Vec<WorldPoint> = planner.decide(&view).iter().map(|g| g.target).collect();
        env.step(&goals).map_err(|e| e.to_string())?;
    }
    let mut fmm = FastMarching::new();
    let mut time = |march: March| {
        let t = Instant::now();
        let out: Vec<_> = states
            .iter()
            .map(|(joint, robots)| {
                analyze_with(joint, robots, &cfg.analysis, &mut fmm, None, march).distance_m
            })
            .collect();
        (
            t.elapsed().as_secs_f64() * 1e3 / states.len().max(1) as f64,
            out,
        )
    };
    // Warm up, then time each twice and keep the faster.
    let _ = time(March::Full);
    let (a1, settled) = time(March::UntilSettled);
    let (f1, full) = time(March::Full);
    let (a2, _) = time(March::UntilSettled);
    let (f2, _) = time(March::Full);
    if settled != full {
        return Err("the settled analysis differs from the full march".into());
    }
    Ok((states.len(), a1.min(a2), f1.min(f2)))
}

/// The FMM benchmark map: 480 x 480 cells, free except for walls on a 40-cell
/// grid of rooms, each wall with a 6-cell door at a position that varies from
/// wall to wall, so fronts must wind through doors.
fn walled_grid() -> (aim_mapping::GridGeometry, Vec<bool>) {
    let g = aim_mapping::GridGeometry::new(480, 480, 0.1, WorldPoint::default());
    let mut passable = vec![true; g.len()];
    let mut block = |x: i32, y: i32| {
        if let Some(i) = g.index(Cell::new(x, y)) {
            passable[i] = false;
        }
    };
    for k in 1..12 {
        let wall = k * 40;
        for t in 0..480 {
            let room = t / 40;
            let door = room * 40 + 5 + ((k * 7 + room * 13) % 28);
            if !(door..door + 6).contains(&t) {
                block(wall, t);
                block(t, wall);
            }
        }
    }
    (g, passable)
}

fn skfmm_side(
    work_dir: &Path,
    g: &aim_mapping::GridGeometry,
    passable: &[bool],
    source: Cell,
) -> Result<(f64, Vec<f64>), String> {
    let venv = work_dir.join("aim-bench-venv");
    let python = venv.join("bin/python");
    if !python.exists() {
        run_cmd(Command::new("python3").args(["-m", "venv"]).arg(&venv))?;
    }
    let has = Command::new(&python)
        .args(["-c", "import skfmm, numpy"])
        .output();
    if !has.is_ok_and(|o| o.status.success()) {
        run_cmd(Command::new(&python).args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "numpy",
            "scikit-fmm",
        ]))?;
    }
    let mask_path = work_dir.join("fmm-mask.u8");
    let out_path = work_dir.join("fmm-skfmm.f64");
    let mask: Vec<u8> = passable.iter().map(|&p| u8::from(p)).collect();
    std::fs::write(&mask_path, mask).map_err(|e| e.to_string())?;
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("bench/skfmm_bench.py");
    let script_text = include_str!("../bench/skfmm_bench.py");
    let script = if script.exists() {
        script
    } else {
        let p = work_dir.join("skfmm_bench.py");
        std::fs::write(&p, script_text).map_err(|e| e.to_string())?;
        p
    };
    let out = Command::new(&python)
        .arg(&script)
        .arg(&mask_path)
        .args([
            g.height.to_string(),
            g.width.to_string(),
            source.x.to_string(),
            source.y.to_string(),
        ])
        .arg(&out_path)
        .arg("11")
        .output()
        .map_err(|e| e.to_string())?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    let ms: f64 = String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .map_err(|e| format!("{e}"))?;
    let bytes = std::fs::read(&out_path).map_err(|e| e.to_string())?;
    let d = bytes
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
        .collect();
    Ok((ms, d))
}

fn run_cmd(cmd: &mut Command) -> Result<(), String> {
    let out = cmd.output().map_err(|e| e.to_string())?;
    if out.status.success() {
        Ok(())
    } else {
        Err(String::from_utf8_lossy(&out.stderr)
            .chars()
            .take(400)
            .collect())
    }
}

/// A baseline integrator: march each beam in quarter-cell steps.
fn naive_integrate(map: &mut OccupancyGrid, pose: Pose2, s: &RangeScan) {
    let g = *map.geometry();
    let step = g.resolution_m / 4.0;
    for (k, &r) in s.ranges_m.iter().enumerate() {
        let a = pose.yaw_rad + s.angle_min_rad + k as f64 * s.angle_increment_rad;
        let (sn, cs) = a.sin_cos();
        let r = r as f64;
        let hit = r < s.range_max_m;
        let mut t = 0.0;
        while t < r {
            let c = g.cell_of(WorldPoint::new(pose.x_m + t * cs, pose.y_m + t * sn));
            let old = map.get(c);
            if old != old.fuse(CellState::Free) {
                map.set(c, CellState::Free);
            }
            t += step;
        }
        if hit {
            let c = g.cell_of(WorldPoint::new(
                pose.x_m + (r + 1e-4) * cs,
                pose.y_m + (r + 1e-4) * sn,
            ));
            map.set(c, CellState::Occupied);
        }
    }
}

fn random_poses(world: &World, n: usize) -> Vec<Pose2> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let g = world.truth.geometry();
    let free: Vec<usize> = (0..g.len())
        .filter(|&i| world.truth.cells()[i] == CellState::Free)
        .collect();
    (0..n)
        .map(|_| {
            let p = g.center_of(g.cell_at_index(free[rng.random_range(0..free.len())]));
            Pose2::new(
                p.x_m,
                p.y_m,
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            )
        })
        .collect()
}

fn integration_rates(world: &World) -> (f64, f64) {
    let cfg = SensorConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let poses = random_poses(world, 2000);
    let scans: Vec<RangeScan> = poses
        .iter()
        .map(|&p| scan(&world.truth, p, &cfg, &mut rng))
        .collect();
    // Cell updates: the cells each beam covers (range / resolution + the end
    // cell), counted once from the scans so both integrators get the same figure.
    let res = world.truth.geometry().resolution_m;
    let cells: f64 = scans
        .iter()
        .flat_map(|s| s.ranges_m.iter())
        .map(|&r| (r as f64 / res).ceil() + 1.0)
        .sum();
    let rounds = 5;
    let measure = |f: &mut dyn FnMut(&mut OccupancyGrid, Pose2, &RangeScan)| {
        let t = Instant::now();
        for _ in 0..rounds {
            let mut map = OccupancyGrid::unknown(*world.truth.geometry());
            for (p, s) in poses.iter().zip(&scans) {
                f(&mut map, *p, s);
            }
            std::hint::black_box(&map);
        }
        cells * rounds as f64 / t.elapsed().as_secs_f64()
    };
    let ours = measure(&mut |map, p, s| {
        integrate_scan_with(map, p, s, |_, _, _| {});
    });
    let naive = measure(&mut |map, p, s| naive_integrate(map, p, s));
    (ours, naive)
}

fn sim_rates(world: World) -> (f64, f64) {
    let world = Arc::new(world);
    let starts = random_poses(&world, 8);
    let steps = 4000usize;
    let run = |naive: bool| {
        let mut sim = Simulator::new(Arc::clone(&world), &starts, SensorConfig::default(), 5)
            .expect("free starts");
        let mut maps = vec![OccupancyGrid::unknown(*world.truth.geometry()); starts.len()];
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let t = Instant::now();
        for _ in 0..steps {
            for (r, map) in maps.iter_mut().enumerate() {
                let action = match rng.random_range(0..4) {
                    0 => Action::TurnLeft,
                    1 => Action::TurnRight,
                    _ => Action::Forward,
                };
                sim.act(r, action);
                if let Some(reading) = sim.read(r) {
                    if naive {
                        naive_integrate(map, reading.pose, &reading.scan);
                    } else {
                        integrate_scan_with(map, reading.pose, &reading.scan, |_, _, _| {});
                    }
                }
            }
        }
        (steps * starts.len()) as f64 / t.elapsed().as_secs_f64()
    };
    (run(false), run(true))
}

pub fn markdown(r: &MappingReport) -> String {
    let opt =
        |v: Option<f64>, digits: usize| v.map_or("n/a".to_owned(), |v| format!("{v:.digits$}"));
    format!(
        "| benchmark | ours | baseline | ratio |\n|---|---:|---:|---:|\n\
         | FMM 480 x 480 with walls ({} cells reached), ms (baseline scikit-fmm) | {:.2} | {} | {}x faster |\n\
         | FMM max abs difference on {} free cells, cells | {} | | |\n\
         | scan integration, M cell updates/s (baseline naive ray march) | {:.1} | {:.1} | {:.1}x |\n\
         | planner analysis per decision (large world, 4 robots, mean of {} decisions), ms (baseline full marches) | {:.2} | {:.2} | {:.1}x faster |\n\
         | simulation, robot-steps/s on one core, 90° 3 m scan (baseline naive ray march) | {:.0} | {:.0} | {:.1}x |\n\n{}\n",
        r.fmm_reached,
        r.fmm_ms,
        opt(r.skfmm_ms, 2),
        opt(r.fmm_speedup, 1),
        r.fmm_cells_compared,
        opt(r.fmm_max_abs_diff_cells, 4),
        r.integrate_cell_updates_per_sec / 1e6,
        r.naive_cell_updates_per_sec / 1e6,
        r.integrate_cell_updates_per_sec / r.naive_cell_updates_per_sec,
        r.analysis_decisions,
        r.analysis_ms_mean,
        r.analysis_full_march_ms_mean,
        r.analysis_full_march_ms_mean / r.analysis_ms_mean,
        r.sim_robot_steps_per_sec,
        r.naive_sim_robot_steps_per_sec,
        r.sim_robot_steps_per_sec / r.naive_sim_robot_steps_per_sec,
        r.skfmm_note
    )
}
