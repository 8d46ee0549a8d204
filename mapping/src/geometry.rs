//! Cells and metres are different types; `GridGeometry` converts between them.

use serde::{Deserialize, Serialize};

/// A grid index: column `x` and row `y`. Row 0 is the row at the grid's origin
/// (the bottom of a rendered image), as in ROS `nav_msgs/OccupancyGrid`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Cell {
    pub x: i32,
    pub y: i32,
}

impl Cell {
    pub const fn new(x: i32, y: i32) -> Self {
        Self { x, y }
    }

    /// Euclidean distance in cells.
    pub fn distance_cells(self, other: Cell) -> f32 {
        let dx = (self.x - other.x) as f32;
        let dy = (self.y - other.y) as f32;
        (dx * dx + dy * dy).sqrt()
    }
}

/// A point in the world frame, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WorldPoint {
    pub x_m: f64,
    pub y_m: f64,
}

impl WorldPoint {
    pub const fn new(x_m: f64, y_m: f64) -> Self {
        Self { x_m, y_m }
    }

    pub fn distance_m(self, other: WorldPoint) -> f64 {
        (self.x_m - other.x_m).hypot(self.y_m - other.y_m)
    }

    pub fn is_finite(self) -> bool {
        self.x_m.is_finite() && self.y_m.is_finite()
    }
}

/// A planar pose in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

impl Pose2 {
    pub const fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self { x_m, y_m, yaw_rad }
    }

    pub fn position(self) -> WorldPoint {
        WorldPoint::new(self.x_m, self.y_m)
    }

    pub fn is_finite(self) -> bool {
        self.x_m.is_finite() && self.y_m.is_finite() && self.yaw_rad.is_finite()
    }

    /// The pose as a rigid transform `world_from_robot`.
    pub fn world_from_robot(self) -> nalgebra::Isometry2<f64> {
        nalgebra::Isometry2::new(nalgebra::Vector2::new(self.x_m, self.y_m), self.yaw_rad)
    }

    /// A rigid transform as a pose (yaw in (-pi, pi]).
    pub fn from_isometry(iso: nalgebra::Isometry2<f64>) -> Self {
        Self::new(iso.translation.x, iso.translation.y, iso.rotation.angle())
    }

    /// `local` (a pose in this pose's frame) in this pose's parent frame:
    /// `world_from_robot * robot_from_local`.
    pub fn then(self, local: Pose2) -> Pose2 {
        Self::from_isometry(self.world_from_robot() * local.world_from_robot())
    }

    /// The parent frame seen from this pose (`robot_from_world`).
    pub fn inverse(self) -> Pose2 {
        Self::from_isometry(self.world_from_robot().inverse())
    }
}

/// Size, resolution and placement of a grid in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridGeometry {
    pub width: u32,
    pub height: u32,
    pub resolution_m: f64,
    /// World position of the outer corner of cell (0, 0).
    pub origin: WorldPoint,
}

impl GridGeometry {
    pub fn new(width: u32, height: u32, resolution_m: f64, origin: WorldPoint) -> Self {
        Self {
            width,
            height,
            resolution_m,
            origin,
        }
    }

    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn contains(&self, cell: Cell) -> bool {
        cell.x >= 0 && cell.y >= 0 && (cell.x as u32) < self.width && (cell.y as u32) < self.height
    }

    /// Row-major index of a cell; `None` outside the grid.
    pub fn index(&self, cell: Cell) -> Option<usize> {
        self.contains(cell)
            .then(|| cell.y as usize * self.width as usize + cell.x as usize)
    }

    pub fn cell_at_index(&self, index: usize) -> Cell {
        let w = self.width as usize;
        Cell::new((index % w) as i32, (index / w) as i32)
    }

    /// The cell holding a world point (may lie outside the grid).
    pub fn cell_of(&self, p: WorldPoint) -> Cell {
        Cell::new(
            ((p.x_m - self.origin.x_m) / self.resolution_m).floor() as i32,
            ((p.y_m - self.origin.y_m) / self.resolution_m).floor() as i32,
        )
    }

    /// Continuous grid coordinates (cells, cell centres at +0.5) of a world point.
    pub fn grid_coords_of(&self, p: WorldPoint) -> (f64, f64) {
        (
            (p.x_m - self.origin.x_m) / self.resolution_m,
            (p.y_m - self.origin.y_m) / self.resolution_m,
        )
    }

    /// The world position of a cell's centre.
    pub fn center_of(&self, cell: Cell) -> WorldPoint {
        WorldPoint::new(
            self.origin.x_m + (cell.x as f64 + 0.5) * self.resolution_m,
            self.origin.y_m + (cell.y as f64 + 0.5) * self.resolution_m,
        )
    }

    pub fn width_m(&self) -> f64 {
        self.width as f64 * self.resolution_m
    }

    pub fn height_m(&self) -> f64 {
        self.height as f64 * self.resolution_m
    }

    pub fn cell_area_m2(&self) -> f64 {
        self.resolution_m * self.resolution_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_and_centre_round_trip() {
        let g = GridGeometry::new(10, 20, 0.1, WorldPoint::new(-1.0, 2.0));
        for cell in [Cell::new(0, 0), Cell::new(9, 19), Cell::new(3, 7)] {
            assert_eq!(g.cell_of(g.center_of(cell)), cell);
        }
        assert_eq!(g.index(Cell::new(3, 2)), Some(23));
        assert_eq!(g.cell_at_index(23), Cell::new(3, 2));
        assert_eq!(g.index(Cell::new(10, 0)), None);
        assert_eq!(g.index(Cell::new(-1, 0)), None);
    }
}
