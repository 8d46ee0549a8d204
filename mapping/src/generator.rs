//! Seeded procedural indoor worlds: rooms joined by corridors and doors, with
//! interior clutter, carved out of solid wall on a 0.1 m grid. The free space is
//! always one 4-connected component, and clutter keeps at least
//! [`CLEARANCE_M`] to every other obstacle so a robot fits through every gap.

use std::collections::VecDeque;
use std::fmt;
use std::str::FromStr;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::{Cell, CellState, GridGeometry, MapError, OccupancyGrid, WorldPoint};

/// Minimum gap clutter leaves to walls and to other clutter.
pub const CLEARANCE_M: f64 = 0.7;

/// Size classes by free area (SPEC section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SizeClass {
    /// Less than 60 m² of free area.
    Small,
    /// 60 to 100 m².
    Medium,
    /// More than 100 m².
    Large,
}

impl SizeClass {
    pub const ALL: [SizeClass; 3] = [SizeClass::Small, SizeClass::Medium, SizeClass::Large];

    /// The class of a free area in m².
    pub fn of_area(free_m2: f64) -> SizeClass {
        if free_m2 < 60.0 {
            SizeClass::Small
        } else if free_m2 <= 100.0 {
            SizeClass::Medium
        } else {
            SizeClass::Large
        }
    }

    /// The free-area band the generator aims for (m²), inside the class.
    fn target_band_m2(self) -> (f64, f64) {
        match self {
            SizeClass::Small => (30.0, 57.0),
            SizeClass::Medium => (63.0, 97.0),
            SizeClass::Large => (110.0, 190.0),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            SizeClass::Small => "small",
            SizeClass::Medium => "medium",
            SizeClass::Large => "large",
        }
    }
}

impl fmt::Display for SizeClass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SizeClass {
    type Err = MapError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "small" => Ok(SizeClass::Small),
            "medium" => Ok(SizeClass::Medium),
            "large" => Ok(SizeClass::Large),
            other => Err(MapError::Generator(format!(
                "unknown size class {other:?} (expected small, medium or large)"
            ))),
        }
    }
}

/// Generator settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeneratorConfig {
    pub width_cells: u32,
    pub height_cells: u32,
    pub resolution_m: f64,
}

impl Default for GeneratorConfig {
    fn default() -> Self {
        Self {
            width_cells: 480,
            height_cells: 480,
            resolution_m: 0.1,
        }
    }
}

/// A generated world.
#[derive(Debug, Clone)]
pub struct GeneratedWorld {
    pub grid: OccupancyGrid,
    pub size_class: SizeClass,
    pub free_area_m2: f64,
    pub seed: u64,
}

#[derive(Debug, Clone, Copy)]
struct Rect {
    x0: i32,
    y0: i32,
    x1: i32, // exclusive
    y1: i32,
}

impl Rect {
    fn new(x0: i32, y0: i32, w: i32, h: i32) -> Rect {
        Rect {
            x0,
            y0,
            x1: x0 + w,
            y1: y0 + h,
        }
    }
    fn grown(self, m: i32) -> Rect {
        Rect {
            x0: self.x0 - m,
            y0: self.y0 - m,
            x1: self.x1 + m,
            y1: self.y1 + m,
        }
    }
    fn overlaps(self, o: Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    fn area(self) -> i64 {
        (self.x1 - self.x0) as i64 * (self.y1 - self.y0) as i64
    }
}

/// Generates a world of the given size class. Deterministic for `(config, class, seed)`.
pub fn generate(
    config: &GeneratorConfig,
    class: SizeClass,
    seed: u64,
) -> Result<GeneratedWorld, MapError> {
    if config.width_cells < 64 || config.height_cells < 64 || config.resolution_m <= 0.0 {
        return Err(MapError::Generator(format!(
            "grid {} x {} at {} m is too small (need at least 64 x 64 cells)",
            config.width_cells, config.height_cells, config.resolution_m
        )));
    }
    for attempt in 0..64u64 {
        let mut rng =
            ChaCha8Rng::seed_from_u64(seed ^ (attempt.wrapping_mul(0x9E37_79B9_7F4A_7C15)));
        if let Some(world) = try_generate(config, class, seed, &mut rng) {
            return Ok(world);
        }
    }
    Err(MapError::Generator(format!(
        "no {class} world fits a {} x {} grid at {} m (seed {seed})",
        config.width_cells, config.height_cells, config.resolution_m
    )))
}

fn try_generate(
    config: &GeneratorConfig,
    class: SizeClass,
    seed: u64,
    rng: &mut ChaCha8Rng,
) -> Option<GeneratedWorld> {
    let res = config.resolution_m;
    let m = |metres: f64| (metres / res).round() as i32;
    let (w, h) = (config.width_cells as i32, config.height_cells as i32);
    let (lo_m2, hi_m2) = class.target_band_m2();
    let target_m2 = rng.random_range(lo_m2..hi_m2);
    let cell_m2 = res * res;
    let wall = m(0.2).max(1);
    let bounds = Rect::new(2, 2, w - 4, h - 4);

    let mut carved: Vec<Rect> = Vec::new(); // rooms and corridors, free space
    let mut rooms: Vec<Rect> = Vec::new();
    let first = Rect::new(
        w / 2 - m(2.0),
        h / 2 - m(2.0),
        m(rng.random_range(3.0..5.5)),
        m(rng.random_range(3.0..5.5)),
    );
    rooms.push(first);
    carved.push(first);
    let mut area_cells: i64 = first.area();
    let mut failures = 0;
    while (area_cells as f64 * cell_m2) < target_m2 * 0.93 && failures < 400 {
        let parent = rooms[rng.random_range(0..rooms.len())];
        let side = rng.random_range(0..4);
        let door = rng.random_bool(0.45);
        let corridor_w = if door {
            m(rng.random_range(0.8..1.1))
        } else {
            m(rng.random_range(0.9..1.4))
        };
        let corridor_len = if door {
            wall
        } else {
            m(rng.random_range(1.0..4.0))
        };
        let room_w = m(rng.random_range(2.4..5.5));
        let room_h = m(rng.random_range(2.4..5.5));
        let Some((corr, room)) =
            attach(rng, parent, side, corridor_w, corridor_len, room_w, room_h)
        else {
            failures += 1;
            continue;
        };
        let inside = |r: Rect| {
            r.x0 >= bounds.x0 && r.y0 >= bounds.y0 && r.x1 <= bounds.x1 && r.y1 <= bounds.y1
        };
        // The new room keeps a wall to everything carved; the corridor may touch only
        // the parent it leaves (and the new room it enters).
        let room_ok = inside(room) && carved.iter().all(|c| !room.grown(wall).overlaps(*c));
        let corr_ok = inside(corr)
            && carved
                .iter()
                .all(|c| rect_eq(*c, parent) || !corr.grown(wall).overlaps(*c));
        if !(room_ok && corr_ok) {
            failures += 1;
            continue;
        }
        area_cells += room.area() + corr.area();
        rooms.push(room);
        carved.push(corr);
        carved.push(room);
    }

    let geometry = GridGeometry::new(
        config.width_cells,
        config.height_cells,
        res,
        WorldPoint::default(),
    );
    let mut grid = OccupancyGrid::filled(geometry, CellState::Occupied);
    for r in &carved {
        fill(&mut grid, *r, CellState::Free);
    }

    // Clutter: small boxes inside rooms, clear of walls and of each other.
    let clearance = m(CLEARANCE_M);
    let mut clutter: Vec<Rect> = Vec::new();
    let clutter_count = rng.random_range(rooms.len() / 2..=rooms.len() + 1);
    for _ in 0..clutter_count * 4 {
        if clutter.len() >= clutter_count {
            break;
        }
        let room = rooms[rng.random_range(0..rooms.len())];
        let bw = m(rng.random_range(0.2..0.7)).max(1);
        let bh = m(rng.random_range(0.2..0.7)).max(1);
        let (fx0, fx1) = (room.x0 + clearance, room.x1 - clearance - bw);
        let (fy0, fy1) = (room.y0 + clearance, room.y1 - clearance - bh);
        if fx1 <= fx0 || fy1 <= fy0 {
            continue;
        }
        let b = Rect::new(
            rng.random_range(fx0..fx1),
            rng.random_range(fy0..fy1),
            bw,
            bh,
        );
        if clutter.iter().any(|o| o.grown(clearance).overlaps(b)) {
            continue;
        }
        if !region_all_free(&grid, b.grown(clearance)) {
            continue;
        }
        clutter.push(b);
    }
    for b in &clutter {
        fill(&mut grid, *b, CellState::Occupied);
    }

    let free_cells = grid.count(CellState::Free);
    let free_area_m2 = free_cells as f64 * cell_m2;
    if SizeClass::of_area(free_area_m2) != class || !is_connected(&grid) {
        return None;
    }
    Some(GeneratedWorld {
        grid,
        size_class: class,
        free_area_m2,
        seed,
    })
}

/// A corridor of `len` cells of wall gap leaving `parent` on `side` (0 east, 1 west,
/// 2 north, 3 south) and the room at its far end. The corridor overlaps both rooms
/// by one cell so they connect.
fn attach(
    rng: &mut ChaCha8Rng,
    parent: Rect,
    side: u32,
    cw: i32,
    len: i32,
    room_w: i32,
    room_h: i32,
) -> Option<(Rect, Rect)> {
    let along = |lo: i32, hi: i32, rng: &mut ChaCha8Rng| {
        (hi - lo > cw).then(|| rng.random_range(lo..=hi - cw))
    };
    // Offset of the room along the wall so that it covers the corridor's mouth.
    let offset = |start: i32, extent: i32, rng: &mut ChaCha8Rng| {
        (extent >= cw).then(|| rng.random_range(start + cw - extent..=start))
    };
    match side {
        0 | 1 => {
            let cy = along(parent.y0, parent.y1, rng)?;
            let ry = offset(cy, room_h, rng)?;
            if side == 0 {
                let corr = Rect::new(parent.x1 - 1, cy, len + 2, cw);
                Some((corr, Rect::new(parent.x1 + len, ry, room_w, room_h)))
            } else {
                let corr = Rect::new(parent.x0 - len - 1, cy, len + 2, cw);
                Some((
                    corr,
                    Rect::new(parent.x0 - len - room_w, ry, room_w, room_h),
                ))
            }
        }
        _ => {
            let cx = along(parent.x0, parent.x1, rng)?;
            let rx = offset(cx, room_w, rng)?;
            if side == 2 {
                let corr = Rect::new(cx, parent.y1 - 1, cw, len + 2);
                Some((corr, Rect::new(rx, parent.y1 + len, room_w, room_h)))
            } else {
                let corr = Rect::new(cx, parent.y0 - len - 1, cw, len + 2);
                Some((
                    corr,
                    Rect::new(rx, parent.y0 - len - room_h, room_w, room_h),
                ))
            }
        }
    }
}

fn rect_eq(a: Rect, b: Rect) -> bool {
    (a.x0, a.y0, a.x1, a.y1) == (b.x0, b.y0, b.x1, b.y1)
}

fn fill(grid: &mut OccupancyGrid, r: Rect, state: CellState) {
    for y in r.y0..r.y1 {
        for x in r.x0..r.x1 {
            grid.set(Cell::new(x, y), state);
        }
    }
}

fn region_all_free(grid: &OccupancyGrid, r: Rect) -> bool {
    (r.y0..r.y1).all(|y| (r.x0..r.x1).all(|x| grid.get(Cell::new(x, y)) == CellState::Free))
}

/// Labels the 4-connected components of free cells; returns per-cell labels
/// (`u32::MAX` for non-free) and the size of each component.
pub fn free_components(grid: &OccupancyGrid) -> (Vec<u32>, Vec<usize>) {
    let g = grid.geometry();
    let (w, h) = (g.width as usize, g.height as usize);
    let cells = grid.cells();
    let mut label = vec![u32::MAX; cells.len()];
    let mut sizes = Vec::new();
    let mut queue = VecDeque::new();
    for start in 0..cells.len() {
        if cells[start] != CellState::Free || label[start] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        let mut size = 0usize;
        label[start] = id;
        queue.push_back(start);
        while let Some(i) = queue.pop_front() {
            size += 1;
            let (x, y) = (i % w, i / w);
            let mut visit = |j: usize| {
                if cells[j] == CellState::Free && label[j] == u32::MAX {
                    label[j] = id;
                    queue.push_back(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w);
            }
            if y + 1 < h {
                visit(i + w);
            }
        }
        sizes.push(size);
    }
    (label, sizes)
}

/// Whether all free cells form one 4-connected component.
pub fn is_connected(grid: &OccupancyGrid) -> bool {
    free_components(grid).1.len() == 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inflate::passable_mask;

    #[test]
    fn every_class_is_connected_in_band_and_deterministic() {
        let config = GeneratorConfig::default();
        for class in SizeClass::ALL {
            for seed in 0..6 {
                let world = generate(&config, class, seed).expect("generates");
                assert_eq!(SizeClass::of_area(world.free_area_m2), class, "seed {seed}");
                assert!(is_connected(&world.grid), "{class} seed {seed}");
                // A robot (0.18 m plus a 0.07 m path margin) can drive through every gap.
                let passable = passable_mask(&world.grid, 0.25);
                let (labels, sizes) = {
                    let g = *world.grid.geometry();
                    let mut pg = OccupancyGrid::filled(g, CellState::Occupied);
                    for (i, p) in passable.iter().enumerate() {
                        if *p {
                            pg.cells_mut()[i] = CellState::Free;
                        }
                    }
                    free_components(&pg)
                };
                drop(labels);
                assert_eq!(
                    sizes.len(),
                    1,
                    "{class} seed {seed}: configuration space is one piece"
                );
                let again = generate(&config, class, seed).expect("generates");
                assert_eq!(again.grid, world.grid);
            }
        }
        let a = generate(&config, SizeClass::Medium, 1).expect("generates");
        let b = generate(&config, SizeClass::Medium, 2).expect("generates");
        assert_ne!(a.grid, b.grid, "seeds differ");
    }
}
