//! What every planner starts from: the passable mask of the joint map, frontier
//! clusters (Algorithm 1) and the geodesic distance from every robot to every
//! cluster. Shared by the in-process environment and the planner service so both
//! see exactly the same thing.

use serde::{Deserialize, Serialize};

use crate::cluster::{cluster_frontiers, FrontierCluster};
use crate::fmm::Watch;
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
    /// `[robot][cluster]`: the bearing the robot sets off on along its
    /// shortest path to the cluster (world frame, radians), the direction to
    /// the path's point [`BEARING_CELLS`] from the robot; NaN when the
    /// cluster is unreachable or nearer than that.
    pub bearing_rad: Vec<Vec<f64>>,
}

/// How far along a path its first bearing is taken, cells.
pub const BEARING_CELLS: f32 = 6.0;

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
    analyze_with(joint, robots, cfg, fmm, excluded, March::UntilSettled)
}

/// How far each robot's march runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum March {
    /// Until every cluster's distance is settled (the same distances).
    UntilSettled,
    /// Over everything reachable (the reference, and the baseline of
    /// `aim bench mapping`).
    Full,
}

/// [`analyze_excluding`] with the choice of [`March`].
pub fn analyze_with(
    joint: &OccupancyGrid,
    robots: &[WorldPoint],
    cfg: &AnalysisConfig,
    fmm: &mut FastMarching,
    excluded: Option<&[bool]>,
    march: March,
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
    // Which cluster each cell near a frontier counts for (the last one
    // written where neighbourhoods overlap: any of them gives a valid bound).
    let mut slot = vec![0u32; g.len()];
    for (k, c) in clusters.iter().enumerate() {
        for m in &c.members {
            for dy in -REACH_CELLS..=REACH_CELLS {
                for dx in -REACH_CELLS..=REACH_CELLS {
                    if let Some(i) = g.index(Cell::new(m.x + dx, m.y + dy)) {
                        slot[i] = k as u32 + 1;
                    }
                }
            }
        }
    }
    let watched: Vec<bool> = slot.iter().map(|&s| s != 0).collect();
    let mut bearing_rad = Vec::with_capacity(robots.len());
    let distance_m = robots
        .iter()
        .map(|p| {
            // The robot stands where it stands: the cells under its footprint
            // that are not occupied are open to it (a robot that drove into
            // the clearance of a wall or of unknown space, e.g. in a doorway
            // looking out, is not cut off from the map).
            let opened = open_footprint(joint, &mut own, *p, cfg.footprint_m);
            let mut watch = ClusterWatch {
                slot: &slot,
                bound_cells: vec![f32::INFINITY; clusters.len()],
            };
            let source = [g.cell_of(*p)];
            let field = match march {
                March::UntilSettled => fmm.solve_watched(&g, &own, &source, &watched, &mut watch),
                March::Full => fmm.solve_in_place(&g, &own, &source),
            };
            let row = clusters
                .iter()
                .map(|c| cluster_distance_cells(field, &g, c) * g.resolution_m)
                .collect();
            bearing_rad.push(
                clusters
                    .iter()
                    .map(|c| first_bearing_rad(field, &g, *p, c))
                    .collect(),
            );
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
        bearing_rad,
    }
}

/// Stops a robot's march once every cluster's distance is settled: a frozen
/// cell within [`REACH_CELLS`] of a member bounds the cluster's distance by its
/// own plus the longest reach, and once every bound lies a margin below the
/// march's front no cell still to freeze can lower any cluster's distance.
/// The distances are then exactly those of the full march.
struct ClusterWatch<'a> {
    slot: &'a [u32],
    bound_cells: Vec<f32>,
}

/// The longest straight remainder [`cluster_distance_cells`] adds, cells.
const MAX_REACH_OFFSET_CELLS: f32 = REACH_CELLS as f32 * std::f32::consts::SQRT_2;
/// Kept between the bounds and the march's front: more than the untidy
/// march's tolerance (a fraction of a cell).
const SETTLED_MARGIN_CELLS: f32 = 2.0;

impl Watch for ClusterWatch<'_> {
    fn frozen(&mut self, cell: usize, dist_cells: f32) {
        let k = self.slot[cell] as usize;
        if k > 0 {
            let b = &mut self.bound_cells[k - 1];
            *b = b.min(dist_cells + MAX_REACH_OFFSET_CELLS);
        }
    }

    fn done(&mut self, lower_bound_cells: f32) -> bool {
        self.bound_cells
            .iter()
            .all(|&b| b + SETTLED_MARGIN_CELLS <= lower_bound_cells)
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
    cluster_entry(field, g, c).map_or(f64::INFINITY, |(_, d)| d as f64)
}

/// The cell the cluster's distance is measured through: the finite cell
/// within [`REACH_CELLS`] of a member with the least distance plus reach.
fn cluster_entry(field: &[f32], g: &GridGeometry, c: &FrontierCluster) -> Option<(Cell, f32)> {
    let mut best: Option<(Cell, f32)> = None;
    for m in &c.members {
        for dy in -REACH_CELLS..=REACH_CELLS {
            for dx in -REACH_CELLS..=REACH_CELLS {
                let cell = Cell::new(m.x + dx, m.y + dy);
                if let Some(i) = g.index(cell) {
                    let d = field[i];
                    let total = d + ((dx * dx + dy * dy) as f32).sqrt();
                    if d.is_finite() && best.is_none_or(|(_, b)| total < b) {
                        best = Some((cell, total));
                    }
                }
            }
        }
    }
    best
}

/// See [`FrontierAnalysis::bearing_rad`]: descends the robot's field from the
/// cluster's entry cell until [`BEARING_CELLS`] from the robot.
fn first_bearing_rad(
    field: &[f32],
    g: &GridGeometry,
    robot: WorldPoint,
    c: &FrontierCluster,
) -> f64 {
    let Some((mut here, _)) = cluster_entry(field, g, c) else {
        return f64::NAN;
    };
    let at = |cell: Cell| g.index(cell).map_or(f32::INFINITY, |i| field[i]);
    let mut d = at(here);
    if d <= BEARING_CELLS {
        return f64::NAN;
    }
    while d > BEARING_CELLS {
        let mut next: Option<(Cell, f32)> = None;
        for (dx, dy) in crate::path::NEIGHBOURS {
            let nb = Cell::new(here.x + dx, here.y + dy);
            let dn = at(nb);
            if dn < d && next.is_none_or(|(_, b)| dn < b) {
                next = Some((nb, dn));
            }
        }
        let Some((nb, dn)) = next else { break };
        here = nb;
        d = dn;
    }
    let p = g.center_of(here);
    (p.y_m - robot.y_m).atan2(p.x_m - robot.x_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generator::{generate, GeneratorConfig, SizeClass};
    use crate::CellState;

    #[test]
    fn stopping_the_march_early_gives_the_full_marchs_distances() {
        let cfg = AnalysisConfig::default();
        let mut fmm = FastMarching::new();
        let mut compared = 0;
        for (class, seed) in [
            (SizeClass::Small, 3),
            (SizeClass::Medium, 4),
            (SizeClass::Large, 5),
        ] {
            let world = generate(&GeneratorConfig::default(), class, seed).expect("generates");
            let g = *world.grid.geometry();
            let free: Vec<Cell> = (0..g.len())
                .filter(|&i| world.grid.cells()[i] == CellState::Free)
                .map(|i| g.cell_at_index(i))
                .collect();
            // Partial maps: the truth revealed in discs around a few points,
            // growing as exploration would.
            for revealed in [1usize, 3, 8] {
                let points: Vec<Cell> = (0..revealed)
                    .map(|k| free[(k * 7919 + seed as usize * 104_729) % free.len()])
                    .collect();
                let mut joint = OccupancyGrid::filled(g, CellState::Unknown);
                let r = (3.0 / g.resolution_m) as i32;
                for p in &points {
                    for dy in -r..=r {
                        for dx in -r..=r {
                            let c = Cell::new(p.x + dx, p.y + dy);
                            if dx * dx + dy * dy <= r * r && g.contains(c) {
                                joint.set(c, world.grid.get(c));
                            }
                        }
                    }
                }
                let robots: Vec<WorldPoint> = points.iter().map(|c| g.center_of(*c)).collect();
                let analysis = analyze(&joint, &robots, &cfg, &mut fmm);
                let full = analyze_with(&joint, &robots, &cfg, &mut fmm, None, March::Full);
                assert_eq!(analysis.clusters, full.clusters);
                assert_eq!(
                    analysis.distance_m, full.distance_m,
                    "{class} seed {seed}, {revealed} discs"
                );
                compared += analysis.clusters.len() * robots.len();
            }
        }
        assert!(compared > 50, "only {compared} distances compared");
    }

    /// A room open to the east and to the north: a robot in its south-west
    /// sets off east to the eastern frontier and north to the northern one,
    /// along its path's first cells, whatever way it faces.
    #[test]
    fn a_robot_sets_off_along_its_path() {
        let g = GridGeometry::new(60, 60, 0.1, WorldPoint::new(0.0, 0.0));
        let mut joint = OccupancyGrid::filled(g, CellState::Unknown);
        for y in 0..40 {
            for x in 0..40 {
                joint.set(Cell::new(x, y), CellState::Free);
            }
        }
        // Walls close the room but for a gap at the east's south end and
        // at the north's west end.
        for k in 0..40 {
            if k > 12 {
                joint.set(Cell::new(40, k), CellState::Occupied);
                joint.set(Cell::new(k, 40), CellState::Occupied);
            }
        }
        let robot = g.center_of(Cell::new(6, 6));
        let analysis = analyze(
            &joint,
            &[robot],
            &AnalysisConfig::default(),
            &mut FastMarching::new(),
        );
        assert_eq!(analysis.bearing_rad.len(), 1);
        assert_eq!(analysis.bearing_rad[0].len(), analysis.clusters.len());
        let mut seen = (false, false);
        for (k, c) in analysis.clusters.iter().enumerate() {
            let b = analysis.bearing_rad[0][k];
            assert!(
                b.is_finite(),
                "cluster {k} is reachable and not next to the robot"
            );
            let centre = g.center_of(c.center);
            if centre.x_m > 3.5 {
                assert!(b.abs() < 0.5, "east: {b}");
                seen.0 = true;
            } else if centre.y_m > 3.5 {
                assert!((b - std::f64::consts::FRAC_PI_2).abs() < 0.5, "north: {b}");
                seen.1 = true;
            }
        }
        assert_eq!(
            seen,
            (true, true),
            "{:?}",
            analysis
                .clusters
                .iter()
                .map(|c| c.center)
                .collect::<Vec<_>>()
        );
    }
}
