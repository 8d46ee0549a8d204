//! `aim bench policy`: decision latency of the learned planner (features +
//! graph network + Sinkhorn) on a 480 x 480 map with 3 and 5 robots, and the
//! SCNet forward in candle against the same network in PyTorch (CPU wheel
//! from PyPI in a venv), measured in the same run.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Instant;

use aim_mapping::generator::SizeClass;
use aim_planners::{Planner, PlannerConfig};
use aim_sim::{EnvConfig, ExplorationEnv, World};

use crate::config::MAP_CHANNELS;
use crate::{AimPlanner, ModelMeta, NetConfig, Policy, PolicyError};

pub struct BenchOptions {
    /// Holds the PyTorch venv and the script.
    pub work_dir: PathBuf,
    pub decisions: usize,
    pub forwards: usize,
    /// The model measured besides the paper-scale network (the shipped one).
    pub model: Option<Arc<Policy>>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct LatencyRow {
    pub network: String,
    pub raster: usize,
    pub robots: usize,
    pub frontiers: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct ForwardRow {
    pub side: usize,
    /// Medians of candle's stages over the timed runs: per layer
    /// (convolution, bias add, ReLU), milliseconds.
    pub candle_stages_ms: Vec<(f64, f64, f64)>,
    pub candle_p50_ms: f64,
    pub candle_p99_ms: f64,
    pub torch_p50_ms: Option<f64>,
    pub torch_p99_ms: Option<f64>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchReport {
    pub map_cells: (u32, u32),
    pub threads: usize,
    pub torch: Option<String>,
    pub torch_error: Option<String>,
    pub decisions: Vec<LatencyRow>,
    pub forwards: Vec<ForwardRow>,
}

/// The median and the 99th percentile.
fn percentiles(v: Vec<f64>) -> (f64, f64) {
    let [p50, p99] = aim_stats::percentiles(v, [0.5, 0.99]);
    (p50, p99)
}

/// A mid-exploration state of a 480 x 480 world: `robots` robots after a
/// few optimal-assignment decisions.
fn mid_episode(robots: usize) -> Result<ExplorationEnv, PolicyError> {
    let world = Arc::new(World::procedural(SizeClass::Large, 3)?);
    let mut env = ExplorationEnv::reset_sampled(world, robots, 1, EnvConfig::default())?;
    let mut expert = aim_planners::classical("hungarian", PlannerConfig::default())
        .map_err(|e| PolicyError::Train(e.to_string()))?;
    for _ in 0..8 {
        let d = expert.decide(&env.view(false));
        let goals: Vec<_> = d.iter().map(|g| g.target).collect();
        env.step(&goals)?;
    }
    Ok(env)
}

fn decision_latency(
    policy: Arc<Policy>,
    label: &str,
    env: &ExplorationEnv,
    runs: usize,
) -> LatencyRow {
    let view = env.view(false);
    let mut planner = AimPlanner::new(Arc::clone(&policy), PlannerConfig::default());
    let frontiers = planner.prepare(&view).frontier_count();
    planner.reset();
    for _ in 0..3 {
        planner.decide(&view);
    }
    let times: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(planner.decide(&view));
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let (p50, p99) = percentiles(times);
    LatencyRow {
        network: label.to_owned(),
        raster: policy.meta.net.raster_cells,
        robots: view.robot_count(),
        frontiers,
        p50_ms: p50,
        p99_ms: p99,
    }
}

/// Candle's SCNet forward at one side.
struct CandleTimes {
    p50_ms: f64,
    p99_ms: f64,
    /// Per layer: median convolution, bias add and ReLU, milliseconds.
    stages_ms: Vec<(f64, f64, f64)>,
}

/// p50 and p99 of candle's SCNet forward at `side`, and the median time of
/// each stage (per layer: convolution, bias add, ReLU) over as many
/// step-by-step forwards.
fn candle_forward(side: usize, runs: usize) -> Result<CandleTimes, PolicyError> {
    let net = NetConfig {
        raster_cells: side,
        funet_pool: 1,
        ..NetConfig::default()
    };
    let p = Policy::init(ModelMeta::new(net), 0)?;
    let raster: Vec<f32> = (0..MAP_CHANNELS * side * side)
        .map(|i| ((i * 7919) % 10 < 3) as u8 as f32)
        .collect();
    let x = p.net.rasters(&[&raster], MAP_CHANNELS)?;
    for _ in 0..5 {
        p.net.features(&x)?;
    }
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        std::hint::black_box(p.net.features(&x)?);
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let (p50, p99) = percentiles(times);
    let staged: Vec<_> = (0..runs)
        .map(|_| p.net.features_timed(&x).map(|(_, t)| t))
        .collect::<Result<_, _>>()?;
    let median = |f: &dyn Fn(&crate::nets::encoders::ForwardTimes) -> f64| {
        percentiles(staged.iter().map(f).collect()).0
    };
    let layers = staged.first().map_or(0, |t| t.conv_ms.len());
    let stages = (0..layers)
        .map(|l| {
            (
                median(&|t| t.conv_ms[l]),
                median(&|t| t.bias_ms[l]),
                median(&|t| t.relu_ms[l]),
            )
        })
        .collect();
    Ok(CandleTimes {
        p50_ms: p50,
        p99_ms: p99,
        stages_ms: stages,
    })
}

/// Creates the venv with PyTorch if needed and runs the baseline script.
fn torch_forward(
    work_dir: &Path,
    threads: usize,
    runs: usize,
    sides: &[usize],
) -> Result<(String, Vec<(f64, f64)>), String> {
    let venv = work_dir.join("aim-bench-venv");
    let python = venv.join("bin/python");
    let run = |cmd: &mut Command| -> Result<std::process::Output, String> {
        let out = cmd.output().map_err(|e| e.to_string())?;
        if out.status.success() {
            Ok(out)
        } else {
            Err(String::from_utf8_lossy(&out.stderr)
                .chars()
                .rev()
                .take(600)
                .collect::<String>()
                .chars()
                .rev()
                .collect())
        }
    };
    if !python.exists() {
        run(Command::new("python3").args(["-m", "venv"]).arg(&venv))?;
    }
    if run(Command::new(&python).args(["-c", "import torch"])).is_err() {
        eprintln!(
            "bench policy: installing torch from PyPI into {} (a large download, once) ...",
            venv.display()
        );
        run(Command::new(&python).args(["-m", "pip", "install", "--quiet", "torch"]))?;
    }
    let script = work_dir.join("scnet_torch.py");
    std::fs::write(&script, include_str!("../bench/scnet_torch.py")).map_err(|e| e.to_string())?;
    let mut cmd = Command::new(&python);
    cmd.arg(&script)
        .arg(threads.to_string())
        .arg(runs.to_string())
        .arg(NetConfig::default().feature_channels.to_string());
    for s in sides {
        cmd.arg(s.to_string());
    }
    let out = run(&mut cmd)?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).map_err(|e| e.to_string())?;
    let version = v["torch"].as_str().unwrap_or("?").to_owned();
    let rows = sides
        .iter()
        .map(|s| {
            let r = &v["ms"][s.to_string()];
            Ok((
                r[0].as_f64().ok_or("bad torch output")?,
                r[1].as_f64().ok_or("bad torch output")?,
            ))
        })
        .collect::<Result<_, &str>>()?;
    Ok((version, rows))
}

pub fn run(opts: &BenchOptions, progress: &dyn Fn(&str)) -> Result<BenchReport, PolicyError> {
    let threads = rayon::current_num_threads();
    let paper = Arc::new(Policy::init(ModelMeta::new(NetConfig::default()), 0)?);
    let mut decisions = Vec::new();
    let mut map_cells = (0, 0);
    for robots in [3, 5] {
        progress(&format!("decision latency, {robots} robots ..."));
        let env = mid_episode(robots)?;
        let g = env.view(false).joint.geometry();
        map_cells = (g.width, g.height);
        decisions.push(decision_latency(
            Arc::clone(&paper),
            "paper scale (random weights)",
            &env,
            opts.decisions,
        ));
        if let Some(m) = &opts.model {
            decisions.push(decision_latency(
                Arc::clone(m),
                "shipped model",
                &env,
                opts.decisions,
            ));
        }
    }
    // The paper's raster, half of it, and the shipped model's.
    let paper_side = NetConfig::default().raster_cells;
    let mut sides = vec![paper_side, paper_side / 2];
    if let Some(m) = &opts.model {
        sides.push(m.meta.net.raster_cells);
    }
    sides.dedup();
    progress("SCNet forward in candle ...");
    let candle: Vec<CandleTimes> = sides
        .iter()
        .map(|&s| candle_forward(s, opts.forwards))
        .collect::<Result<_, _>>()?;
    progress("SCNet forward in PyTorch ...");
    let (torch, torch_error, torch_rows) =
        match torch_forward(&opts.work_dir, threads, opts.forwards, &sides) {
            Ok((v, rows)) => (Some(v), None, rows.into_iter().map(Some).collect()),
            Err(e) => (None, Some(e), vec![None; sides.len()]),
        };
    let torch_rows: Vec<Option<(f64, f64)>> = torch_rows;
    let forwards = (0..sides.len())
        .map(|i| ForwardRow {
            side: sides[i],
            candle_stages_ms: candle[i].stages_ms.clone(),
            candle_p50_ms: candle[i].p50_ms,
            candle_p99_ms: candle[i].p99_ms,
            torch_p50_ms: torch_rows[i].map(|t| t.0),
            torch_p99_ms: torch_rows[i].map(|t| t.1),
        })
        .collect();
    Ok(BenchReport {
        map_cells,
        threads,
        torch,
        torch_error,
        decisions,
        forwards,
    })
}

/// The report as Markdown tables (what BENCHMARKS.md records).
pub fn markdown(r: &BenchReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Map {} x {} cells, {} threads (candle and PyTorch alike).\n",
        r.map_cells.0, r.map_cells.1, r.threads
    );
    let _ = writeln!(
        s,
        "| network | raster | robots | frontier nodes | decision p50 ms | decision p99 ms |"
    );
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|");
    for d in &r.decisions {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2} | {:.2} |",
            d.network, d.raster, d.robots, d.frontiers, d.p50_ms, d.p99_ms
        );
    }
    let _ = writeln!(
        s,
        "\nSCNet forward, batch 1 (PyTorch {}):\n",
        r.torch.as_deref().unwrap_or("unavailable")
    );
    let _ = writeln!(s, "| input | candle p50 ms | candle p99 ms | PyTorch p50 ms | PyTorch p99 ms | candle / PyTorch (p50) |");
    let _ = writeln!(s, "|---|---:|---:|---:|---:|---:|");
    for f in &r.forwards {
        let t = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.2}"));
        let ratio = f
            .torch_p50_ms
            .map_or("-".to_owned(), |t| format!("{:.2}x", f.candle_p50_ms / t));
        let _ = writeln!(
            s,
            "| 5 x {0} x {0} | {1:.2} | {2:.2} | {3} | {4} | {5} |",
            f.side,
            f.candle_p50_ms,
            f.candle_p99_ms,
            t(f.torch_p50_ms),
            t(f.torch_p99_ms),
            ratio
        );
    }
    let _ = writeln!(
        s,
        "\nWhere candle's SCNet forward spends its time (medians of step-by-step forwards, ms; per layer: convolution / bias add / ReLU):\n"
    );
    let _ = writeln!(s, "| input | layer 1 | layer 2 | layer 3 | layer 4 | layer 5 | conv total | bias + ReLU total |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---:|---:|");
    for f in &r.forwards {
        let cells: Vec<String> = f
            .candle_stages_ms
            .iter()
            .map(|(c, b, r)| format!("{c:.2} / {b:.2} / {r:.2}"))
            .collect();
        let conv: f64 = f.candle_stages_ms.iter().map(|t| t.0).sum();
        let rest: f64 = f.candle_stages_ms.iter().map(|t| t.1 + t.2).sum();
        let _ = writeln!(
            s,
            "| 5 x {0} x {0} | {1} | {conv:.2} | {rest:.2} |",
            f.side,
            cells.join(" | ")
        );
    }
    if let Some(e) = &r.torch_error {
        let _ = writeln!(s, "\nPyTorch baseline failed: {e}");
    }
    s
}
