//! What every planner starts from: the passable mask of the joint map, frontier
//! clusters (Algorithm 1) and the geodesic distance from every robot to every
//! cluster. Shared by the in-process environment and the planner service so both
//! see exactly the same thing.

use serde::{Deserialize, Serialize};

use crate::cluster::{cluster_frontiers, FrontierCluster};
use crate::inflate::costmap;
use crate::{frontier_cells, Cell, FastMarching, GridGeometry, OccupancyGrid, WorldPoint};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisConfig {
    /// Cluster diameter bound `r_clus`, metres.
    pub r_clus_m: f64,
    /// Clusters with fewer cells are dropped (single-cell specks at wall corners).
    pub min_cluster_cells: usize,
    /// The lethal radius: robot centres keep this far from obstacles and
    /// unknown space (the robot's footprint), metres.
    pub footprint_m: f64,
    /// Paths prefer to keep this far from obstacles and unknown space: cells
    /// closer than this (but outside the footprint) cost [`INFLATION_SLOWNESS`]
    /// times as much to cross, metres. A cost, not a wall: a doorway the
    /// footprint fits through stays open.
    pub inflation_m: f64,
}

/// The robot's footprint, the lethal radius of path planning (SPEC's robot
/// radius), metres: the one default of the environment, the simulator's robots,
/// the agents and the planner service.
pub const FOOTPRINT_M: f64 = 0.18;
/// The clearance paths prefer (a cost beyond the footprint), metres: the one
/// default, as [`FOOTPRINT_M`].
pub const INFLATION_M: f64 = 0.25;

/// Cost factor of a cell in the inflation zone (between the footprint and
/// `inflation_m` from an obstacle) for path planning.
pub const INFLATION_SLOWNESS: f32 = 3.0;

impl Default for AnalysisConfig {
    fn default() -> Self {
        Self {
            r_clus_m: 1.0,
            min_cluster_cells: 2,
            footprint_m: FOOTPRINT_M,
            inflation_m: INFLATION_M,
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct FrontierAnalysis {
    /// Where the footprint fits (known free, clear of obstacles and unknown).
    pub passable: Vec<bool>,
    /// Path cost per cell (1 in the open, [`INFLATION_SLOWNESS`] in the
    /// inflation zone), row-major.
    pub slowness: Vec<f32>,
    pub clusters: Vec<FrontierCluster>,
    /// `[robot][cluster]`, metres; infinite when unreachable.
    pub distance_m: Vec<Vec<f64>>,
}

impl FrontierAnalysis {
    /// Whether any robot can reach any cluster.
    pub fn any_reachable(&self) -> bool {
        self.distance_m.iter().flatten().any(|d| d.is_finite())
    }
}

/// Analyses the joint map for robots at `robots`.
pub fn analyze(
    joint: &OccupancyGrid,
    robots: &[WorldPoint],
    cfg: &AnalysisConfig,
    fmm: &mut FastMarching,
) -> FrontierAnalysis {
    analyze_excluding(joint, robots, cfg, fmm, None)
}

/// [`analyze`] without the frontier cells marked in `excluded` (row-major;
/// the given-up cells of [`crate::exploration::Supervisor`]).
pub fn analyze_excluding(
    joint: &OccupancyGrid,
    robots: &[WorldPoint],
    cfg: &AnalysisConfig,
    fmm: &mut FastMarching,
    excluded: Option<&[bool]>,
) -> FrontierAnalysis {
    let g = *joint.geometry();
    let (passable, slowness) = costmap(joint, cfg.footprint_m, cfg.inflation_m);
    let mut frontier = frontier_cells(joint);
    if let Some(excluded) = excluded {
        frontier.retain(|&c| g.index(c).is_none_or(|i| excluded.get(i) != Some(&true)));
    }
    let mut clusters = cluster_frontiers(&g, &frontier, cfg.r_clus_m);
    clusters.retain(|c| c.size() >= cfg.min_cluster_cells);
    for (i, c) in clusters.iter_mut().enumerate() {
        c.id = i as u32;
    }
    let mut own = passable.clone();
    let distance_m = robots
        .iter()
        .map(|p| {
            // The robot stands where it stands: the cells under its footprint
            // that are not occupied are open to it (a robot that drove into
            // the clearance of a wall or of unknown space, e.g. in a doorway
            // looking out, is not cut off from the map).
            let opened = open_footprint(joint, &mut own, *p, cfg.footprint_m);
            let field = fmm.solve_in_place(&g, &own, &[g.cell_of(*p)]);
            let row = clusters
                .iter()
                .map(|c| cluster_distance_cells(field, &g, c) * g.resolution_m)
                .collect();
            for i in opened {
                own[i] = false;
            }
            row
        })
        .collect();
    FrontierAnalysis {
        passable,
        slowness,
        clusters,
        distance_m,
    }
}

/// Marks the cells within `radius_m` (plus one cell) of `p` that are not
/// occupied as passable in `mask`; returns those it changed.
pub fn open_footprint(
    map: &OccupancyGrid,
    mask: &mut [bool],
    p: WorldPoint,
    radius_m: f64,
) -> Vec<usize> {
    let g = map.geometry();
    let centre = g.cell_of(p);
    let reach = (radius_m / g.resolution_m).ceil() as i32 + 1;
    let mut opened = Vec::new();
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            if dx * dx + dy * dy > reach * reach {
                continue;
            }
            let c = Cell::new(centre.x + dx, centre.y + dy);
            if let Some(i) = g.index(c) {
                if !mask[i] && map.get(c) != crate::CellState::Occupied {
                    mask[i] = true;
                    opened.push(i);
                }
            }
        }
    }
    opened
}

/// Cells around a frontier cell from which the robot counts as reaching it.
pub const REACH_CELLS: i32 = 4;

/// Distance to a cluster, cells: the best over its members of the field at a
/// cell within [`REACH_CELLS`] of the member plus the straight remainder
/// (frontier cells border unknown space, so they lie in the inflated zone; the
/// robot sees them from nearby).
pub fn cluster_distance_cells(field: &[f32], g: &GridGeometry, c: &FrontierCluster) -> f64 {
    let mut best = f32::INFINITY;
    for m in &c.members {
        for dy in -REACH_CELLS..=REACH_CELLS {
            for dx in -REACH_CELLS..=REACH_CELLS {
                if let Some(i) = g.index(Cell::new(m.x + dx, m.y + dy)) {
                    let d = field[i];
                    if d.is_finite() {
                        best = best.min(d + ((dx * dx + dy * dy) as f32).sqrt());
                    }
                }
            }
        }
    }
    best as f64
}
