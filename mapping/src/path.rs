//! Path extraction by descending a distance field.

use crate::{Cell, DistanceField};

/// The 8-neighbourhood, in the fixed order ties are broken in.
pub(crate) const NEIGHBOURS: [(i32, i32); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

/// Walks from `start` to the field's source by always stepping to the 8-neighbour
/// with the smallest distance. Stops at a source (distance 0), at a local minimum,
/// or after `max_len` cells. Returns the visited cells, `start` first; empty if
/// `start` is unreachable.
pub fn descend(field: &DistanceField, start: Cell, max_len: usize) -> Vec<Cell> {
    if !field.is_reachable(start) {
        return Vec::new();
    }
    let mut path = vec![start];
    let mut here = start;
    let mut d_here = field.cells_at(here);
    while d_here > 0.0 && path.len() < max_len {
        let Some((next, d_next)) = best_neighbour(field, here) else {
            break;
        };
        if d_next >= d_here {
            break;
        }
        path.push(next);
        here = next;
        d_here = d_next;
    }
    path
}

/// The 8-neighbour with the least finite distance (first in a fixed order on ties).
pub fn best_neighbour(field: &DistanceField, cell: Cell) -> Option<(Cell, f32)> {
    let mut best: Option<(Cell, f32)> = None;
    for (dx, dy) in NEIGHBOURS {
        let nb = Cell::new(cell.x + dx, cell.y + dy);
        let d = field.cells_at(nb);
        if d.is_finite() && best.is_none_or(|(_, b)| d < b) {
            best = Some((nb, d));
        }
    }
    best
}

/// The reachable cell nearest in the field within `radius` cells of `cell`
/// (the cell itself if reachable). Used when noise puts a robot inside an
/// inflated obstacle.
pub fn nearest_reachable(field: &DistanceField, cell: Cell, radius: i32) -> Option<Cell> {
    if field.is_reachable(cell) {
        return Some(cell);
    }
    let mut best: Option<(i32, f32, Cell)> = None;
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            let c = Cell::new(cell.x + dx, cell.y + dy);
            let d = field.cells_at(c);
            if !d.is_finite() {
                continue;
            }
            let r2 = dx * dx + dy * dy;
            if best.is_none_or(|(br, bd, _)| (r2, d) < (br, bd)) {
                best = Some((r2, d, c));
            }
        }
    }
    best.map(|(_, _, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FastMarching, GridGeometry, WorldPoint};

    #[test]
    fn descent_reaches_the_source_around_a_wall() {
        let g = GridGeometry::new(20, 20, 0.1, WorldPoint::default());
        let mut passable = vec![true; g.len()];
        for y in 0..15 {
            passable[g.index(Cell::new(10, y)).expect("inside")] = false;
        }
        let goal = Cell::new(15, 2);
        let field = FastMarching::new().solve(&g, &passable, &[goal]);
        let path = descend(&field, Cell::new(3, 2), 1000);
        assert_eq!(path.first(), Some(&Cell::new(3, 2)));
        assert_eq!(path.last(), Some(&goal));
        for c in &path {
            assert!(passable[g.index(*c).expect("inside")]);
        }
        assert!(path.iter().any(|c| c.y >= 15), "goes over the wall's end");
        assert!(descend(&field, Cell::new(10, 3), 100).is_empty());
        assert_eq!(
            nearest_reachable(&field, Cell::new(10, 3), 2).map(|c| c.x != 10),
            Some(true)
        );
    }
}
