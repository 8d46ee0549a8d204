//! What every planner starts from: the passable mask of the joint map, frontier
//! clusters (Algorithm 1) and the geodesic distance from every robot to every
//! cluster. Shared by the in-process environment and the planner service so both
//! see exactly the same thing.

use serde::{Deserialize, Serialize};

use crate::cluster::{cluster_frontiers, FrontierCluster};
use crate::inflate::passable_mask;
use crate::{frontier_cells, Cell, FastMarching, GridGeometry, OccupancyGrid, WorldPoint};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisConfig {
    /// Cluster diameter bound `r_clus`, metres.
    pub r_clus_m: f64,
    /// Clusters with fewer cells are dropped (single-cell specks at wall corners).
    pub min_cluster_cells: usize,
    /// Paths keep this far from obstacles and unknown space, metres.
    pub inflation_m: f64,
}

impl Default for AnalysisConfig {
    fn default() -> Self {
        Self {
            r_clus_m: 1.0,
            min_cluster_cells: 2,
            inflation_m: 0.25,
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct FrontierAnalysis {
    pub passable: Vec<bool>,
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
    let g = *joint.geometry();
    let passable = passable_mask(joint, cfg.inflation_m);
    let frontier = frontier_cells(joint);
    let mut clusters = cluster_frontiers(&g, &frontier, cfg.r_clus_m);
    clusters.retain(|c| c.size() >= cfg.min_cluster_cells);
    for (i, c) in clusters.iter_mut().enumerate() {
        c.id = i as u32;
    }
    let distance_m = robots
        .iter()
        .map(|p| {
            let field = fmm.solve_in_place(&g, &passable, &[g.cell_of(*p)]);
            clusters
                .iter()
                .map(|c| cluster_distance_cells(field, &g, c) * g.resolution_m)
                .collect()
        })
        .collect();
    FrontierAnalysis {
        passable,
        clusters,
        distance_m,
    }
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
