//! The occupancy predictor's examples: square windows of a joint map taken
//! during simulated exploration, centred on frontier cells, with the ground
//! truth of the band past the frontiers, and the input planes built from a
//! window (the same code for training and for prediction).

use std::sync::Arc;

use aim_eval::MapSet;
use aim_mapping::GridGeometry;
use aim_mapping::{Cell, CellState, OccupancyGrid};
use aim_planners::{PlannerConfig, PlannerFactory};
use aim_sim::{band_through, imagined_band, EnvConfig, ExplorationEnv, World};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::net::INPUT_CHANNELS;
use crate::PolicyError;

/// A window cell's joint-map state: bits 0-1.
const UNKNOWN: u8 = 0;
const FREE: u8 = 1;
const OCCUPIED: u8 = 2;
/// Past the grid's edge (input: unknown, never in the band).
const OUTSIDE: u8 = 3;
const STATE: u8 = 0b11;
/// An unknown cell of the imagined band: a cell the predictor predicts and
/// is scored on.
const BAND: u8 = 0b100;
/// The ground truth has the cell free (training windows only).
const TRUTH_FREE: u8 = 0b1000;
/// The cell is in the peeked world: truly free and reached from known free
/// space through truly free cells within the horizon (training windows
/// only; [`aim_sim::ExplorationEnv::peeked`]'s band).
const PEEKED: u8 = 0b1_0000;

/// What a band cell's target says.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BandTarget {
    /// The cell is truly free.
    #[default]
    Free,
    /// The cell is in the peeked world (truly free and reachable through
    /// truly free cells within the horizon): the world the search would
    /// roll out in if the prediction were perfect.
    Peeked,
}

/// A training window's truth: the ground truth and the peeked band's depth
/// ([`band_through`] over the truly free cells).
#[derive(Debug, Clone, Copy)]
pub struct Truth<'a> {
    pub grid: &'a OccupancyGrid,
    pub peeked_depth: &'a [u32],
}

impl<'a> Truth<'a> {
    /// The peeked band of `joint` under `grid`, for [`Window::cut`].
    pub fn peeked_depth(
        joint: &OccupancyGrid,
        grid: &'a OccupancyGrid,
        horizon_m: f64,
    ) -> Vec<u32> {
        band_through(joint, horizon_m, |i| grid.cells()[i] == CellState::Free)
    }
}

/// A window of a joint map, one byte per cell, row-major, `side` x `side`
/// (training) or `width` x `height` (prediction).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Window {
    pub width: usize,
    pub height: usize,
    cells: Vec<u8>,
}

impl Window {
    /// The window of `joint` whose corner cell is `(x0, y0)` (it may reach
    /// past the grid), with the band flags of `band_depth`
    /// ([`imagined_band`]) and, for training, the truth.
    pub fn cut(
        joint: &OccupancyGrid,
        band_depth: &[u32],
        truth: Option<Truth<'_>>,
        (x0, y0): (i32, i32),
        (width, height): (usize, usize),
    ) -> Self {
        let g = joint.geometry();
        let mut cells = vec![OUTSIDE; width * height];
        for y in 0..height {
            for x in 0..width {
                let Some(i) = g.index(Cell::new(x0 + x as i32, y0 + y as i32)) else {
                    continue;
                };
                let state = joint.cells()[i];
                let mut b = match state {
                    CellState::Unknown => UNKNOWN,
                    CellState::Free => FREE,
                    CellState::Occupied => OCCUPIED,
                };
                if state == CellState::Unknown && band_depth[i] != u32::MAX {
                    b |= BAND;
                }
                if let Some(t) = truth {
                    if t.grid.cells()[i] == CellState::Free {
                        b |= TRUTH_FREE;
                        if state == CellState::Unknown && t.peeked_depth[i] != u32::MAX {
                            b |= PEEKED;
                        }
                    }
                }
                cells[y * width + x] = b;
            }
        }
        Self {
            width,
            height,
            cells,
        }
    }

    /// Whether cell `(x, y)` is an unknown band cell.
    pub fn in_band(&self, x: usize, y: usize) -> bool {
        self.cells[y * self.width + x] & BAND != 0
    }

    /// Band cells, and of those the truly free ones.
    pub fn band_counts(&self) -> (usize, usize) {
        let band = self.cells.iter().filter(|&&b| b & BAND != 0);
        let free = band.clone().filter(|&&b| b & TRUTH_FREE != 0).count();
        (band.count(), free)
    }

    /// Whether band cell `i` (row-major) is in `target`.
    fn is_target(&self, i: usize, target: BandTarget) -> bool {
        let bit = match target {
            BandTarget::Free => TRUTH_FREE,
            BandTarget::Peeked => PEEKED,
        };
        self.cells[i] & bit != 0
    }

    /// The band cells of the world a search would roll out in if `free`
    /// (row-major, per window cell) said which unknown cells are free: the
    /// spread from the window's known free cells through cells `free`
    /// accepts, at most `horizon_m` deep, inside the window (row-major).
    pub fn world_band(&self, free: &[bool], horizon_m: f64, resolution_m: f64) -> Vec<bool> {
        let g = GridGeometry::new(
            self.width as u32,
            self.height as u32,
            resolution_m,
            aim_mapping::WorldPoint::new(0.0, 0.0),
        );
        let mut grid = OccupancyGrid::unknown(g);
        for (c, &b) in grid.cells_mut().iter_mut().zip(&self.cells) {
            *c = match b & STATE {
                FREE => CellState::Free,
                OCCUPIED => CellState::Occupied,
                _ => CellState::Unknown,
            };
        }
        let band = |i: usize| self.cells[i] & BAND != 0;
        let depth = band_through(&grid, horizon_m, |i| band(i) && free[i]);
        (0..self.cells.len())
            .map(|i| band(i) && free[i] && depth[i] != u32::MAX)
            .collect()
    }

    /// [`Window::world_band`] under the truth: the peeked world's band cells
    /// inside the window (training windows).
    pub fn peeked_band(&self, horizon_m: f64, resolution_m: f64) -> Vec<bool> {
        let free: Vec<bool> = self.cells.iter().map(|&b| b & TRUTH_FREE != 0).collect();
        self.world_band(&free, horizon_m, resolution_m)
    }

    /// Appends this window, seen through `symmetry` (one of the square's 8:
    /// bit 0 transposes, bit 1 mirrors x, bit 2 mirrors y; 0 for a window that
    /// is not square), to `input` (`INPUT_CHANNELS` planes), `target` (1:
    /// in `band_target`) and `mask` (1: a band cell), each plane row-major.
    pub fn planes(
        &self,
        symmetry: u8,
        band_target: BandTarget,
        input: &mut Vec<f32>,
        target: &mut Vec<f32>,
        mask: &mut Vec<f32>,
    ) {
        let (w, h) = (self.width, self.height);
        debug_assert!(symmetry == 0 || w == h);
        let start = input.len();
        input.resize(start + INPUT_CHANNELS * w * h, 0.0);
        let plane = w * h;
        for y in 0..h {
            for x in 0..w {
                let (mut a, mut b) = if symmetry & 1 != 0 { (y, x) } else { (x, y) };
                if symmetry & 2 != 0 {
                    a = w - 1 - a;
                }
                if symmetry & 4 != 0 {
                    b = h - 1 - b;
                }
                let c = self.cells[b * w + a];
                let is_target = self.is_target(b * w + a, band_target);
                let o = y * w + x;
                match c & STATE {
                    FREE => input[start + o] = 1.0,
                    OCCUPIED => input[start + plane + o] = 1.0,
                    _ => input[start + 2 * plane + o] = 1.0,
                }
                let band = c & BAND != 0;
                if band {
                    input[start + 3 * plane + o] = 1.0;
                }
                target.push(if is_target { 1.0 } else { 0.0 });
                mask.push(if band { 1.0 } else { 0.0 });
            }
        }
    }
}

/// Where the examples come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataConfig {
    /// Map sets (`aim eval --maps` syntax), procedural ones seeded from
    /// `world_seed` (far from the evaluation seeds).
    pub maps: Vec<String>,
    pub world_seed: u64,
    /// Training episodes.
    pub episodes: usize,
    /// Validation episodes run on these map sets, procedural ones seeded
    /// `validation_seed_offset` past `world_seed` (map files would repeat
    /// training worlds).
    pub validation_maps: Vec<String>,
    pub validation_episodes: usize,
    pub validation_seed_offset: u64,
    /// Robot counts and the classical planners that explore, cycled over
    /// the episodes.
    pub robots: Vec<usize>,
    pub planners: Vec<String>,
    pub max_steps: u64,
    /// A snapshot every this many decisions, and this many windows (centred
    /// on distinct frontier cells) per snapshot.
    pub every_decisions: usize,
    pub windows_per_snapshot: usize,
    /// Window side, cells (a multiple of the network's stride).
    pub side_cells: usize,
    /// What the band cells' targets say.
    pub target: BandTarget,
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            maps: vec![
                "procedural:small:60".into(),
                "procedural:medium:60".into(),
                "procedural:large:40".into(),
                "../shared/maps/dungeon/train".into(),
            ],
            world_seed: 2_000_000,
            episodes: 240,
            validation_maps: vec![
                "procedural:small:10".into(),
                "procedural:medium:10".into(),
                "procedural:large:10".into(),
            ],
            validation_episodes: 30,
            validation_seed_offset: 500_000,
            robots: vec![3, 4, 5],
            planners: vec!["coscan".into(), "nearest".into(), "utility".into()],
            max_steps: 3000,
            every_decisions: 2,
            windows_per_snapshot: 4,
            side_cells: 64,
            target: BandTarget::Free,
        }
    }
}

impl DataConfig {
    pub fn validate(&self) -> Result<(), PolicyError> {
        let bad = |m: &str| Err(PolicyError::Train(format!("[data] {m}")));
        if self.maps.is_empty()
            || self.validation_maps.is_empty()
            || self.robots.is_empty()
            || self.planners.is_empty()
        {
            return bad("maps, validation_maps, robots and planners must not be empty");
        }
        if self.episodes == 0 || self.validation_episodes == 0 {
            return bad("episodes and validation_episodes must be at least 1");
        }
        if self.every_decisions == 0 || self.windows_per_snapshot == 0 {
            return bad("every_decisions and windows_per_snapshot must be at least 1");
        }
        if self.side_cells == 0 || !self.side_cells.is_multiple_of(super::net::STRIDE) {
            return bad(&format!(
                "side_cells {} must be a positive multiple of {}",
                self.side_cells,
                super::net::STRIDE
            ));
        }
        for p in &self.planners {
            aim_planners::Classical
                .create(p, PlannerConfig::default())
                .map_err(|e| PolicyError::Train(format!("[data] planners: {e}")))?;
        }
        for m in self.maps.iter().chain(&self.validation_maps) {
            MapSet::parse(m)?;
        }
        Ok(())
    }

    fn worlds(&self, specs: &[String], seed: u64) -> Result<Vec<Arc<World>>, PolicyError> {
        let mut worlds = Vec::new();
        for spec in specs {
            for w in MapSet::parse(spec)?.worlds(seed) {
                worlds.push(w.map_err(|(map, e)| PolicyError::Train(format!("{map}: {e}")))?);
            }
        }
        Ok(worlds)
    }

    /// The training windows (`validation`: the validation windows), in a
    /// deterministic order. `progress(done, total)` after each episode.
    pub fn collect(
        &self,
        horizon_m: f64,
        validation: bool,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<Vec<Window>, PolicyError> {
        let seed = self.world_seed
            + if validation {
                self.validation_seed_offset
            } else {
                0
            };
        let specs = if validation {
            &self.validation_maps
        } else {
            &self.maps
        };
        let worlds = self.worlds(specs, seed)?;
        let episodes = if validation {
            self.validation_episodes
        } else {
            self.episodes
        };
        let done = std::sync::atomic::AtomicUsize::new(0);
        let per_episode: Vec<Result<Vec<Window>, PolicyError>> = (0..episodes)
            .into_par_iter()
            .map(|k| {
                // Cycle through worlds, robot counts and planners.
                let world = Arc::clone(&worlds[k % worlds.len()]);
                let robots = self.robots[k % self.robots.len()];
                let planner = &self.planners[(k / self.robots.len()) % self.planners.len()];
                let r = self.episode(world, robots, planner, seed + k as u64, horizon_m);
                let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress(n, episodes);
                r
            })
            .collect();
        let mut windows = Vec::new();
        for w in per_episode {
            windows.extend(w?);
        }
        Ok(windows)
    }

    fn episode(
        &self,
        world: Arc<World>,
        robots: usize,
        planner: &str,
        seed: u64,
        horizon_m: f64,
    ) -> Result<Vec<Window>, PolicyError> {
        let env_cfg = EnvConfig {
            max_steps: self.max_steps,
            ..EnvConfig::default()
        };
        let truth = world.truth.clone();
        let mut env = ExplorationEnv::reset_sampled(world, robots, seed, env_cfg)?;
        let mut planner = aim_planners::Classical
            .create(
                planner,
                PlannerConfig {
                    seed,
                    ..PlannerConfig::default()
                },
            )
            .map_err(|e| PolicyError::Train(e.to_string()))?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let side = self.side_cells;
        let mut windows = Vec::new();
        let mut decisions = 0usize;
        while !env.is_done() {
            let view = env.view(false);
            if decisions.is_multiple_of(self.every_decisions) {
                let joint = view.joint;
                let depth = imagined_band(joint, horizon_m);
                let peeked = Truth::peeked_depth(joint, &truth, horizon_m);
                let truth = Truth {
                    grid: &truth,
                    peeked_depth: &peeked,
                };
                let g = joint.geometry();
                let mut frontier: Vec<usize> =
                    (0..depth.len()).filter(|&i| depth[i] == 1).collect();
                frontier.shuffle(&mut rng);
                for &i in frontier.iter().take(self.windows_per_snapshot) {
                    let c = g.cell_at_index(i);
                    let corner = (c.x - side as i32 / 2, c.y - side as i32 / 2);
                    windows.push(Window::cut(
                        joint,
                        &depth,
                        Some(truth),
                        corner,
                        (side, side),
                    ));
                }
            }
            let goals: Vec<_> = planner.decide(&view).iter().map(|g| g.target).collect();
            env.step(&goals)?;
            decisions += 1;
        }
        Ok(windows)
    }
}
