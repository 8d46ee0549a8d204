//! Rectangular cell regions and patches of cells (the payload of map updates).

use crate::{Cell, CellState};

/// An axis-aligned rectangle of cells: columns `x..x+width`, rows `y..y+height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct CellRegion {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl CellRegion {
    pub const fn new(x: u32, y: u32, width: u32, height: u32) -> Self {
        Self {
            x,
            y,
            width,
            height,
        }
    }

    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the region lies inside a `grid_width` x `grid_height` grid (no overflow).
    pub fn fits_in(&self, grid_width: u32, grid_height: u32) -> bool {
        let right = self.x as u64 + self.width as u64;
        let top = self.y as u64 + self.height as u64;
        right <= grid_width as u64 && top <= grid_height as u64
    }

    /// The smallest region holding both.
    pub fn union(self, other: CellRegion) -> CellRegion {
        if self.is_empty() {
            return other;
        }
        if other.is_empty() {
            return self;
        }
        let x0 = self.x.min(other.x);
        let y0 = self.y.min(other.y);
        let x1 = (self.x + self.width).max(other.x + other.width);
        let y1 = (self.y + self.height).max(other.y + other.height);
        CellRegion::new(x0, y0, x1 - x0, y1 - y0)
    }
}

/// Grows a bounding region cell by cell.
#[derive(Debug, Clone, Copy, Default)]
pub struct RegionBuilder {
    bounds: Option<(i32, i32, i32, i32)>,
}

impl RegionBuilder {
    pub fn add(&mut self, cell: Cell) {
        self.bounds = Some(match self.bounds {
            None => (cell.x, cell.y, cell.x, cell.y),
            Some((x0, y0, x1, y1)) => (
                x0.min(cell.x),
                y0.min(cell.y),
                x1.max(cell.x),
                y1.max(cell.y),
            ),
        });
    }

    /// The bounding region, clipped to non-negative coordinates.
    pub fn region(&self) -> Option<CellRegion> {
        let (x0, y0, x1, y1) = self.bounds?;
        let (x0, y0) = (x0.max(0), y0.max(0));
        if x1 < x0 || y1 < y0 {
            return None;
        }
        Some(CellRegion::new(
            x0 as u32,
            y0 as u32,
            (x1 - x0 + 1) as u32,
            (y1 - y0 + 1) as u32,
        ))
    }
}

/// The cells of one region, row-major from the region's bottom-left cell.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MapPatch {
    pub region: CellRegion,
    pub cells: Vec<CellState>,
}
