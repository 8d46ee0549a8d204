//! Fast Marching Method: geodesic distance over passable cells.
//!
//! First-order upwind scheme on a 4-connected grid, at unit speed or with a
//! per-cell slowness (the inflation cost), solved in increasing distance order
//! with a bucket queue ([`FastMarching`]). Sources are seeded at distance 0
//! whether or not they are passable (a robot pushed into an inflated wall by noise still gets a
//! field); impassable cells are never entered and stay at infinity.

use crate::{Cell, GridGeometry};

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
///
/// Internally the grid is padded by one blocked cell on every side (no bounds
/// checks in the inner loop), frozen distances live in their own array (infinite
/// until frozen, so the upwind update needs no state test), and the narrow band
/// is a bucket queue (Dial-style, buckets of [`BUCKET_WIDTH_CELLS`]): a cell's
/// tentative distance always lies within one cell above the distance being
/// frozen, so a ring of buckets covers the band and every queue operation is
/// O(1). Cells within one bucket are frozen in arbitrary order, which perturbs
/// the result by at most about the bucket width (the "untidy" FMM of Yatziv,
/// Bartesaghi and Sapiro, 2006); `aim bench mapping` measures the difference
/// against scikit-fmm.
#[derive(Debug, Default, Clone)]
pub struct FastMarching {
    window: Window,
    /// Padded mask of the cells a [`Watch`] is told about (empty: none).
    watched: Vec<bool>,
    frozen: Vec<f32>,
    tentative: Vec<f32>,
    /// Padded per-cell slowness of the current costed solve (empty: unit speed).
    slowness: Vec<f32>,
    buckets: Vec<Vec<u32>>,
    out: Vec<f32>,
}

/// Stops a march once its caller has what it needs (e.g. the planner's
/// analysis stops once every frontier cluster has its distance).
pub trait Watch {
    /// Whether the march calls this watch at all (false only for the march
    /// that runs to the end, whose checks compile away).
    const ACTIVE: bool = true;
    /// A watched cell (row-major index into the grid) froze at `dist_cells`.
    fn frozen(&mut self, cell: usize, dist_cells: f32);
    /// Asked once per cell of distance: every cell not yet frozen will freeze
    /// at `lower_bound_cells` or more, less the untidy tolerance (a small
    /// fraction of a cell); `true` stops the march.
    fn done(&mut self, lower_bound_cells: f32) -> bool;
}

/// The march that runs to the end.
struct Unwatched;

impl Watch for Unwatched {
    const ACTIVE: bool = false;
    #[inline(always)]
    fn frozen(&mut self, _: usize, _: f32) {}
    #[inline(always)]
    fn done(&mut self, _: f32) -> bool {
        false
    }
}

/// Width of one bucket of the narrow band, cells.
pub const BUCKET_WIDTH_CELLS: f32 = 1.0 / 64.0;
/// Buckets in the ring at unit speed: more than one cell's worth (a costed
/// solve grows the ring to cover its largest slowness).
const RING: usize = 128;
/// Tentative value of a blocked cell.
const BLOCKED: f32 = -1.0;

impl FastMarching {
    pub fn new() -> Self {
        Self::default()
    }

    /// Distance field from `sources` over cells where `passable[i]` is true. A
    /// `passable` mask shorter than the grid counts as blocked beyond its end.
    pub fn solve(
        &mut self,
        geometry: &GridGeometry,
        passable: &[bool],
        sources: &[Cell],
    ) -> DistanceField {
        self.solve_in_place(geometry, passable, sources);
        DistanceField {
            geometry: *geometry,
            dist_cells: self.out.clone(),
        }
    }

    /// Like [`FastMarching::solve`] but leaves the result in the solver and returns a
    /// borrowed slice (cells, row-major), avoiding a copy on hot paths.
    pub fn solve_in_place(
        &mut self,
        geometry: &GridGeometry,
        passable: &[bool],
        sources: &[Cell],
    ) -> &[f32] {
        self.window = Window::of(geometry, passable, sources);
        self.run(geometry, passable, sources, &mut Unwatched);
        &self.out
    }

    /// Like [`FastMarching::solve_in_place`], telling `watch` the distance of
    /// every cell where `watched` is true as it freezes and stopping when
    /// `watch` is done; the cells not frozen by then read infinity. The cells
    /// that did freeze hold exactly the values of the full march.
    pub fn solve_watched(
        &mut self,
        geometry: &GridGeometry,
        passable: &[bool],
        sources: &[Cell],
        watched: &[bool],
        watch: &mut impl Watch,
    ) -> &[f32] {
        self.window = Window::of(geometry, passable, sources);
        self.load_watched(geometry, watched);
        self.run(geometry, passable, sources, watch);
        self.watched.clear();
        &self.out
    }

    /// Travel cost from `sources` where crossing cell `i` costs `slowness[i]`
    /// (>= 1; 1 is unit speed) per cell: the eikonal equation with speed
    /// 1 / slowness. Paths from it keep clear of costly cells where they can.
    pub fn solve_costed(
        &mut self,
        geometry: &GridGeometry,
        passable: &[bool],
        slowness: &[f32],
        sources: &[Cell],
    ) -> DistanceField {
        self.solve_costed_watched(geometry, passable, slowness, sources, &[], &mut Unwatched)
    }

    /// [`FastMarching::solve_costed`] watched as [`FastMarching::solve_watched`].
    pub fn solve_costed_watched(
        &mut self,
        geometry: &GridGeometry,
        passable: &[bool],
        slowness: &[f32],
        sources: &[Cell],
        watched: &[bool],
        watch: &mut impl Watch,
    ) -> DistanceField {
        self.window = Window::of(geometry, passable, sources);
        self.load_slowness(geometry, slowness);
        if !watched.is_empty() {
            self.load_watched(geometry, watched);
        }
        self.run(geometry, passable, sources, watch);
        self.slowness.clear();
        self.watched.clear();
        DistanceField {
            geometry: *geometry,
            dist_cells: self.out.clone(),
        }
    }

    /// Pads the window's part of `slowness` into the solver (values below 1
    /// or not finite read 1).
    fn load_slowness(&mut self, geometry: &GridGeometry, slowness: &[f32]) {
        let mut padded = std::mem::take(&mut self.slowness);
        self.window.pad(geometry, slowness, 1.0, &mut padded, |s| {
            if s.is_finite() {
                s.max(1.0)
            } else {
                1.0
            }
        });
        self.slowness = padded;
    }

    /// Pads the window's part of the `watched` mask into the solver.
    fn load_watched(&mut self, geometry: &GridGeometry, watched: &[bool]) {
        let mut padded = std::mem::take(&mut self.watched);
        self.window
            .pad(geometry, watched, false, &mut padded, |w| w);
        self.watched = padded;
    }

    fn run<W: Watch>(
        &mut self,
        geometry: &GridGeometry,
        passable: &[bool],
        sources: &[Cell],
        watch: &mut W,
    ) {
        let w = geometry.width as usize;
        let h = geometry.height as usize;
        let win = self.window;
        let pw = win.w + 2;
        let n = win.len();
        self.frozen.clear();
        self.frozen.resize(n, f32::INFINITY);
        // Tentative distances; blocked cells (and the padding) hold a negative
        // sentinel that no update can beat, and a frozen cell's value is never
        // beaten either, so one comparison decides whether a neighbour improves.
        self.tentative.clear();
        self.tentative.resize(n, BLOCKED);
        for wy in 0..win.h {
            let from = (win.y0 + wy) * w + win.x0;
            let row = passable
                .get(from..(from + win.w).min(passable.len()))
                .unwrap_or(&[]);
            let start = win.padded(wy, 0);
            for (t, &p) in self.tentative[start..start + row.len()].iter_mut().zip(row) {
                if p {
                    *t = f32::INFINITY;
                }
            }
        }
        // A tentative value lies at most one cell's cost above the frozen one.
        let max_slowness = self.slowness.iter().copied().fold(1.0f32, f32::max);
        let needed = if max_slowness > 1.0 {
            (((max_slowness + 1.0) / BUCKET_WIDTH_CELLS) as usize + 1).next_power_of_two()
        } else {
            RING
        };
        // A larger ring is as correct; keep it (and its buckets' capacity)
        // when costed and unit-speed solves alternate.
        if self.buckets.len() < needed {
            self.buckets.resize(needed, Vec::new());
        }
        let ring = self.buckets.len();
        for b in &mut self.buckets {
            b.clear();
        }
        let bucket_of = |d: f32| (d * (1.0 / BUCKET_WIDTH_CELLS)) as usize;
        let mut pending = 0usize;
        for s in sources {
            if geometry.contains(*s) {
                let i = win.padded(s.y as usize - win.y0, s.x as usize - win.x0);
                self.tentative[i] = 0.0;
                self.buckets[0].push(i as u32);
                pending += 1;
            }
        }
        let (frozen, tentative, buckets) =
            (&mut self.frozen, &mut self.tentative, &mut self.buckets);
        let slowness = &self.slowness;
        let costed = !slowness.is_empty();
        let watched = &self.watched;
        let watching = W::ACTIVE && !watched.is_empty();
        // Buckets per cell of distance (a power of two).
        let per_cell = (1.0 / BUCKET_WIDTH_CELLS) as usize;
        let mut current = 0usize; // absolute bucket number
        while pending > 0 {
            let Some(item) = buckets[current % ring].pop() else {
                current += 1;
                if watching
                    && current.is_multiple_of(per_cell)
                    && watch.done(current as f32 * BUCKET_WIDTH_CELLS)
                {
                    break;
                }
                continue;
            };
            pending -= 1;
            let i = item as usize;
            if frozen[i] != f32::INFINITY {
                continue; // a duplicate entry of a frozen cell
            }
            let d = tentative[i];
            frozen[i] = d;
            if watching && watched[i] {
                watch.frozen((win.y0 + i / pw - 1) * w + win.x0 + i % pw - 1, d);
            }
            for j in [i - 1, i + 1, i - pw, i + pw] {
                // Blocked (and padding) cells hold a negative sentinel; frozen
                // neighbours are at most about `d`.
                if tentative[j] <= d {
                    continue;
                }
                let a = frozen[j - 1].min(frozen[j + 1]);
                let b = frozen[j - pw].min(frozen[j + pw]);
                let lo = a.min(b);
                let hi = a.max(b);
                let diff = hi - lo;
                let s = if costed { slowness[j] } else { 1.0 };
                let u = if diff < s {
                    0.5 * (lo + hi + (2.0 * s * s - diff * diff).max(0.0).sqrt())
                } else {
                    lo + s
                };
                let old = tentative[j];
                if u < old {
                    tentative[j] = u;
                    let target = bucket_of(u).max(current);
                    // An entry already waiting in the same bucket will see the
                    // lower value when it is popped.
                    if old != f32::INFINITY && bucket_of(old).max(current) == target {
                        continue;
                    }
                    buckets[target % ring].push(j as u32);
                    pending += 1;
                }
            }
        }
        self.out.clear();
        self.out.resize(w * h, f32::INFINITY);
        for wy in 0..win.h {
            let start = win.padded(wy, 0);
            let to = (win.y0 + wy) * w + win.x0;
            self.out[to..to + win.w].copy_from_slice(&frozen[start..start + win.w]);
        }
    }
}

/// The part of the grid a march covers: the bounding box of the passable
/// cells and the sources (nothing outside it can be reached), padded by one
/// blocked cell on every side. Early in exploration it is a small part of the
/// map, and every buffer of the march is sized to it.
#[derive(Debug, Default, Clone, Copy)]
struct Window {
    x0: usize,
    y0: usize,
    /// Width and height without the padding, cells.
    w: usize,
    h: usize,
}

impl Window {
    fn of(geometry: &GridGeometry, passable: &[bool], sources: &[Cell]) -> Self {
        let w = geometry.width as usize;
        let h = geometry.height as usize;
        let (mut x0, mut x1, mut y0, mut y1) = (w, 0, h, 0);
        let mut grow = |x: usize, y: usize| {
            x0 = x0.min(x);
            x1 = x1.max(x + 1);
            y0 = y0.min(y);
            y1 = y1.max(y + 1);
        };
        for (y, row) in passable.chunks(w.max(1)).take(h).enumerate() {
            if let Some(first) = row.iter().position(|&p| p) {
                let last = row.iter().rposition(|&p| p).unwrap_or(first);
                grow(first, y);
                grow(last, y);
            }
        }
        for s in sources {
            if geometry.contains(*s) {
                grow(s.x as usize, s.y as usize);
            }
        }
        if x1 <= x0 {
            return Self::default();
        }
        Self {
            x0,
            y0,
            w: x1 - x0,
            h: y1 - y0,
        }
    }

    /// Copies the window's part of the grid-sized `values` into `padded`
    /// (resized to the padded window, `fill` elsewhere), through `map`;
    /// values beyond the end of `values` stay `fill`.
    fn pad<T: Copy>(
        &self,
        geometry: &GridGeometry,
        values: &[T],
        fill: T,
        padded: &mut Vec<T>,
        map: impl Fn(T) -> T,
    ) {
        let w = geometry.width as usize;
        padded.clear();
        padded.resize(self.len(), fill);
        for wy in 0..self.h {
            let from = (self.y0 + wy) * w + self.x0;
            let row = values
                .get(from..(from + self.w).min(values.len()))
                .unwrap_or(&[]);
            let start = self.padded(wy, 0);
            for (d, &v) in padded[start..start + row.len()].iter_mut().zip(row) {
                *d = map(v);
            }
        }
    }

    /// Cells of the padded window.
    fn len(&self) -> usize {
        (self.w + 2) * (self.h + 2)
    }

    /// Padded index of the window's cell (`wx`, `wy`) (window coordinates).
    fn padded(&self, wy: usize, wx: usize) -> usize {
        (wy + 1) * (self.w + 2) + wx + 1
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
    fn costed_cells_are_avoided_but_not_walls() {
        // A 1-cell costly strip across the grid at x = 10: crossing it costs 3.
        let g = geo(21, 5);
        let passable = vec![true; g.len()];
        let mut slowness = vec![1.0f32; g.len()];
        for y in 0..5 {
            slowness[g.index(Cell::new(10, y)).expect("inside")] = 3.0;
        }
        let mut fmm = FastMarching::new();
        let field = fmm.solve_costed(&g, &passable, &slowness, &[Cell::new(0, 2)]);
        let across = field.cells_at(Cell::new(20, 2));
        assert!(
            (across - 22.0).abs() < 0.1,
            "20 cells + 2 extra for the strip: {across}"
        );
        // Unit speed again afterwards.
        let plain = fmm.solve(&g, &passable, &[Cell::new(0, 2)]);
        assert!((plain.cells_at(Cell::new(20, 2)) - 20.0).abs() < 1e-4);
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
