//! Fast Marching Method: geodesic distance over passable cells.
//!
//! First-order upwind scheme on a 4-connected grid with unit speed, solved in
//! increasing distance order with an indexed binary heap (decrease-key, so every
//! cell enters the heap once). Sources are seeded at distance 0 whether or not
//! they are passable (a robot pushed into an inflated wall by noise still gets a
//! field); impassable cells are never entered and stay at infinity.

use crate::{Cell, GridGeometry};

const FAR: u8 = 0;
const TRIAL: u8 = 1;
const FROZEN: u8 = 2;

/// A distance field over a grid, stored in cells; read it in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceField {
    geometry: GridGeometry,
    dist_cells: Vec<f32>,
}

impl DistanceField {
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Distances in cells, row-major; `f32::INFINITY` where unreachable.
    pub fn as_cells(&self) -> &[f32] {
        &self.dist_cells
    }

    /// Distance in cells at a cell; infinity outside the grid or unreachable.
    pub fn cells_at(&self, cell: Cell) -> f32 {
        self.geometry
            .index(cell)
            .map_or(f32::INFINITY, |i| self.dist_cells[i])
    }

    /// Geodesic distance in metres at a cell; infinity when unreachable.
    pub fn metres_at(&self, cell: Cell) -> f64 {
        self.cells_at(cell) as f64 * self.geometry.resolution_m
    }

    pub fn is_reachable(&self, cell: Cell) -> bool {
        self.cells_at(cell).is_finite()
    }
}

/// Reusable FMM solver; keeps its buffers between calls so that repeated calls on
/// the same grid size allocate nothing.
#[derive(Debug, Default)]
pub struct FastMarching {
    dist: Vec<f32>,
    state: Vec<u8>,
    heap: IndexedHeap,
}

impl FastMarching {
    pub fn new() -> Self {
        Self::default()
    }

    /// Distance field from `sources` over cells where `passable[i]` is true.
    ///
    /// # Panics
    /// Never; a `passable` mask of the wrong length is treated as all blocked
    /// beyond its end.
    pub fn solve(
        &mut self,
        geometry: &GridGeometry,
        passable: &[bool],
        sources: &[Cell],
    ) -> DistanceField {
        self.run(geometry, passable, sources);
        DistanceField {
            geometry: *geometry,
            dist_cells: self.dist.clone(),
        }
    }

    /// Like [`FastMarching::solve`] but leaves the result in the solver and returns a
    /// borrowed slice (cells), avoiding a copy on hot paths.
    pub fn solve_in_place(
        &mut self,
        geometry: &GridGeometry,
        passable: &[bool],
        sources: &[Cell],
    ) -> &[f32] {
        self.run(geometry, passable, sources);
        &self.dist
    }

    fn run(&mut self, geometry: &GridGeometry, passable: &[bool], sources: &[Cell]) {
        let w = geometry.width as usize;
        let h = geometry.height as usize;
        let n = w * h;
        self.dist.clear();
        self.dist.resize(n, f32::INFINITY);
        self.state.clear();
        self.state.resize(n, FAR);
        self.heap.reset(n);
        let is_passable = |i: usize| passable.get(i).copied().unwrap_or(false);

        for &s in sources {
            if let Some(i) = geometry.index(s) {
                self.dist[i] = 0.0;
                self.state[i] = FROZEN;
            }
        }
        for &s in sources {
            if let Some(i) = geometry.index(s) {
                self.push_neighbours(i, w, h, &is_passable);
            }
        }
        while let Some(i) = self.heap.pop(&self.dist) {
            self.state[i] = FROZEN;
            self.push_neighbours(i, w, h, &is_passable);
        }
    }

    #[inline]
    fn push_neighbours(&mut self, i: usize, w: usize, h: usize, passable: &impl Fn(usize) -> bool) {
        let x = i % w;
        let y = i / w;
        if x > 0 {
            self.relax(i - 1, w, h, passable);
        }
        if x + 1 < w {
            self.relax(i + 1, w, h, passable);
        }
        if y > 0 {
            self.relax(i - w, w, h, passable);
        }
        if y + 1 < h {
            self.relax(i + w, w, h, passable);
        }
    }

    #[inline]
    fn relax(&mut self, j: usize, w: usize, h: usize, passable: &impl Fn(usize) -> bool) {
        if self.state[j] == FROZEN || !passable(j) {
            return;
        }
        let d = self.upwind(j, w, h);
        if d < self.dist[j] {
            self.dist[j] = d;
            if self.state[j] == TRIAL {
                self.heap.decrease(j, &self.dist);
            } else {
                self.state[j] = TRIAL;
                self.heap.push(j, &self.dist);
            }
        }
    }

    /// First-order upwind update from the frozen 4-neighbours of `j`.
    #[inline]
    fn upwind(&self, j: usize, w: usize, h: usize) -> f32 {
        let x = j % w;
        let y = j / w;
        let frozen = |k: usize| {
            if self.state[k] == FROZEN {
                self.dist[k]
            } else {
                f32::INFINITY
            }
        };
        let mut a = f32::INFINITY;
        if x > 0 {
            a = a.min(frozen(j - 1));
        }
        if x + 1 < w {
            a = a.min(frozen(j + 1));
        }
        let mut b = f32::INFINITY;
        if y > 0 {
            b = b.min(frozen(j - w));
        }
        if y + 1 < h {
            b = b.min(frozen(j + w));
        }
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        let diff = hi - lo;
        if diff < 1.0 {
            0.5 * (lo + hi + (2.0 - diff * diff).sqrt())
        } else {
            lo + 1.0
        }
    }
}

/// Min-heap of cell indices keyed by an external distance array, with positions
/// so that a key can be decreased in place.
#[derive(Debug, Default)]
struct IndexedHeap {
    items: Vec<u32>,
    pos: Vec<u32>,
}

impl IndexedHeap {
    fn reset(&mut self, n: usize) {
        self.items.clear();
        self.pos.clear();
        self.pos.resize(n, u32::MAX);
    }

    fn push(&mut self, i: usize, key: &[f32]) {
        self.items.push(i as u32);
        let at = self.items.len() - 1;
        self.pos[i] = at as u32;
        self.sift_up(at, key);
    }

    fn decrease(&mut self, i: usize, key: &[f32]) {
        let at = self.pos[i] as usize;
        self.sift_up(at, key);
    }

    fn pop(&mut self, key: &[f32]) -> Option<usize> {
        let top = *self.items.first()? as usize;
        let last = self.items.pop()?;
        if !self.items.is_empty() {
            self.items[0] = last;
            self.pos[last as usize] = 0;
            self.sift_down(0, key);
        }
        self.pos[top] = u32::MAX;
        Some(top)
    }

    fn sift_up(&mut self, mut at: usize, key: &[f32]) {
        let item = self.items[at];
        let k = key[item as usize];
        while at > 0 {
            let parent = (at - 1) / 2;
            let p = self.items[parent];
            if key[p as usize] <= k {
                break;
            }
            self.items[at] = p;
            self.pos[p as usize] = at as u32;
            at = parent;
        }
        self.items[at] = item;
        self.pos[item as usize] = at as u32;
    }

    fn sift_down(&mut self, mut at: usize, key: &[f32]) {
        let n = self.items.len();
        let item = self.items[at];
        let k = key[item as usize];
        loop {
            let left = 2 * at + 1;
            if left >= n {
                break;
            }
            let right = left + 1;
            let child =
                if right < n && key[self.items[right] as usize] < key[self.items[left] as usize] {
                    right
                } else {
                    left
                };
            let c = self.items[child];
            if key[c as usize] >= k {
                break;
            }
            self.items[at] = c;
            self.pos[c as usize] = at as u32;
            at = child;
        }
        self.items[at] = item;
        self.pos[item as usize] = at as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::WorldPoint;

    fn geo(w: u32, h: u32) -> GridGeometry {
        GridGeometry::new(w, h, 0.1, WorldPoint::default())
    }

    #[test]
    fn open_grid_matches_euclidean_distance() {
        let g = geo(101, 101);
        let passable = vec![true; g.len()];
        let src = Cell::new(50, 50);
        let field = FastMarching::new().solve(&g, &passable, &[src]);
        // Exact along the axes.
        for k in 0..=50 {
            assert!((field.cells_at(Cell::new(50 + k, 50)) - k as f32).abs() < 1e-4);
            assert!((field.cells_at(Cell::new(50, 50 - k)) - k as f32).abs() < 1e-4);
        }
        // First-order FMM overestimates off the axes; the relative error is largest
        // near a point source and shrinks with distance (about 10 % at 5 cells,
        // 2.4 % at 50 cells on the diagonal).
        let mut worst_rel = 0.0f32;
        let mut worst_rel_far = 0.0f32;
        for y in 0..101 {
            for x in 0..101 {
                let c = Cell::new(x, y);
                let exact = c.distance_cells(src);
                if exact > 5.0 {
                    let rel = (field.cells_at(c) - exact) / exact;
                    assert!(rel >= -1e-4, "FMM never underestimates: {c:?}");
                    worst_rel = worst_rel.max(rel);
                    if exact > 45.0 {
                        worst_rel_far = worst_rel_far.max(rel);
                    }
                }
            }
        }
        assert!(worst_rel < 0.11, "relative error {worst_rel}");
        assert!(
            worst_rel_far < 0.03,
            "relative error far away {worst_rel_far}"
        );
        assert!((field.metres_at(Cell::new(60, 50)) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn walls_are_impassable_and_detours_counted() {
        // A wall at x = 10 with a gap at the top forces a detour.
        let g = geo(21, 21);
        let mut passable = vec![true; g.len()];
        for y in 0..18 {
            passable[g.index(Cell::new(10, y)).expect("inside")] = false;
        }
        let field = FastMarching::new().solve(&g, &passable, &[Cell::new(5, 0)]);
        assert!(field.cells_at(Cell::new(10, 5)).is_infinite());
        let behind = field.cells_at(Cell::new(15, 0));
        assert!(behind > 2.0 * 17.0, "must go round the wall, got {behind}");
        assert!(behind.is_finite());
    }

    #[test]
    fn multiple_sources_take_the_nearest() {
        let g = geo(30, 1);
        let passable = vec![true; g.len()];
        let field = FastMarching::new().solve(&g, &passable, &[Cell::new(0, 0), Cell::new(29, 0)]);
        assert_eq!(field.cells_at(Cell::new(3, 0)), 3.0);
        assert_eq!(field.cells_at(Cell::new(26, 0)), 3.0);
    }

    #[test]
    fn enclosed_region_is_unreachable_and_blocked_source_still_seeds() {
        let g = geo(10, 10);
        let mut passable = vec![true; g.len()];
        passable[g.index(Cell::new(5, 5)).expect("inside")] = false;
        let field = FastMarching::new().solve(&g, &passable, &[Cell::new(5, 5)]);
        assert_eq!(field.cells_at(Cell::new(5, 5)), 0.0);
        assert!(field.cells_at(Cell::new(5, 6)).is_finite());
        let none = FastMarching::new().solve(&g, &passable, &[]);
        assert!(none.as_cells().iter().all(|d| d.is_infinite()));
    }
}
