//! Algorithm 1 of the AIM paper: adjacent-neighbour clustering of frontier cells.
//!
//! A cluster grows from a seed (the first unclustered frontier cell in row-major
//! order) by taking 8-adjacent frontier cells while the cluster's diameter stays
//! within `r_clus` (the paper: "the maximum distance between two boundary points in
//! the same cluster cannot exceed r_clus"). Its centre is the member with the least
//! mean distance to the other members (a medoid, so it is always a frontier cell).

use std::collections::VecDeque;

use crate::{Cell, GridGeometry};

/// One frontier cluster.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierCluster {
    /// Index of the cluster in the returned list (stable for identical input).
    pub id: u32,
    /// The medoid member.
    pub center: Cell,
    pub members: Vec<Cell>,
}

impl FrontierCluster {
    pub fn size(&self) -> usize {
        self.members.len()
    }
}

/// Clusters `frontier` cells (any order; duplicates ignored) with diameter at most
/// `r_clus_m`.
pub fn cluster_frontiers(
    geometry: &GridGeometry,
    frontier: &[Cell],
    r_clus_m: f64,
) -> Vec<FrontierCluster> {
    let r_cells = (r_clus_m / geometry.resolution_m) as f32;
    let r2 = r_cells * r_cells + 1e-3;
    let n = geometry.len();
    // 0 = not a frontier cell, 1 = unclustered frontier cell, 2 = clustered.
    let mut mark = vec![0u8; n];
    let mut seeds: Vec<usize> = frontier.iter().filter_map(|&c| geometry.index(c)).collect();
    seeds.sort_unstable();
    seeds.dedup();
    for &i in &seeds {
        mark[i] = 1;
    }
    let mut clusters = Vec::new();
    let mut queue = VecDeque::new();
    for &seed in &seeds {
        if mark[seed] != 1 {
            continue;
        }
        mark[seed] = 2;
        let mut members = vec![geometry.cell_at_index(seed)];
        queue.clear();
        queue.push_back(members[0]);
        while let Some(c) = queue.pop_front() {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if dx == 0 && dy == 0 {
                        continue;
                    }
                    let nb = Cell::new(c.x + dx, c.y + dy);
                    let Some(j) = geometry.index(nb) else {
                        continue;
                    };
                    if mark[j] != 1 {
                        continue;
                    }
                    let fits = members.iter().all(|m| {
                        let (ex, ey) = ((m.x - nb.x) as f32, (m.y - nb.y) as f32);
                        ex * ex + ey * ey <= r2
                    });
                    if fits {
                        mark[j] = 2;
                        members.push(nb);
                        queue.push_back(nb);
                    }
                }
            }
        }
        let center = medoid(&members);
        clusters.push(FrontierCluster {
            id: clusters.len() as u32,
            center,
            members,
        });
    }
    clusters
}

/// The member with the least summed distance to the others (first on ties).
fn medoid(members: &[Cell]) -> Cell {
    let mut best = (f32::INFINITY, members[0]);
    for &a in members {
        let total: f32 = members.iter().map(|&b| a.distance_cells(b)).sum();
        if total < best.0 {
            best = (total, a);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::WorldPoint;

    fn geo() -> GridGeometry {
        GridGeometry::new(50, 50, 0.1, WorldPoint::default())
    }

    #[test]
    fn separate_lines_form_separate_clusters() {
        let mut f: Vec<Cell> = (0..5).map(|x| Cell::new(x, 0)).collect();
        f.extend((0..3).map(|y| Cell::new(20, 10 + y)));
        let clusters = cluster_frontiers(&geo(), &f, 1.0);
        assert_eq!(clusters.len(), 2);
        assert_eq!(clusters[0].size(), 5);
        assert_eq!(clusters[0].center, Cell::new(2, 0));
        assert_eq!(clusters[1].size(), 3);
        assert_eq!(clusters[1].center, Cell::new(20, 11));
    }

    #[test]
    fn long_line_is_split_by_the_diameter_bound() {
        let f: Vec<Cell> = (0..25).map(|x| Cell::new(x, 3)).collect();
        // r_clus = 1 m = 10 cells: a cluster spans at most 11 cells.
        let clusters = cluster_frontiers(&geo(), &f, 1.0);
        let sizes: Vec<usize> = clusters.iter().map(FrontierCluster::size).collect();
        assert_eq!(sizes, vec![11, 11, 3]);
        for c in &clusters {
            for a in &c.members {
                for b in &c.members {
                    assert!(a.distance_cells(*b) <= 10.0 + 1e-3);
                }
            }
        }
        let total: usize = sizes.iter().sum();
        assert_eq!(total, 25, "every frontier cell is in exactly one cluster");
    }

    #[test]
    fn diagonal_neighbours_join_and_empty_input_gives_nothing() {
        let f = vec![Cell::new(1, 1), Cell::new(2, 2), Cell::new(3, 3)];
        let clusters = cluster_frontiers(&geo(), &f, 1.0);
        assert_eq!(clusters.len(), 1);
        assert_eq!(clusters[0].center, Cell::new(2, 2));
        assert!(cluster_frontiers(&geo(), &[], 1.0).is_empty());
    }
}
