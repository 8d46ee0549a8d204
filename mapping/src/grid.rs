//! The occupancy grid: one [`CellState`] per cell, row-major, row 0 at the origin.

use crate::{Cell, CellRegion, GridGeometry, MapError, MapPatch};

/// State of one cell. The wire uses the ROS values -1, 0 and 100.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum CellState {
    #[default]
    Unknown = 0,
    Free = 1,
    Occupied = 2,
}

impl CellState {
    pub fn is_known(self) -> bool {
        self != CellState::Unknown
    }

    /// ROS `nav_msgs/OccupancyGrid` value: -1 unknown, 0 free, 100 occupied.
    pub const fn to_ros(self) -> i8 {
        match self {
            CellState::Unknown => -1,
            CellState::Free => 0,
            CellState::Occupied => 100,
        }
    }

    /// Inverse of [`CellState::to_ros`]; other values are rejected.
    pub fn from_ros(v: i8) -> Option<CellState> {
        match v {
            -1 => Some(CellState::Unknown),
            0 => Some(CellState::Free),
            100 => Some(CellState::Occupied),
            _ => None,
        }
    }

    /// Fusion rule for two observations of one cell: occupied beats free beats unknown.
    /// Conservative on purpose: a wall seen by one robot is never erased by another.
    pub fn fuse(self, other: CellState) -> CellState {
        if (other as u8) > (self as u8) {
            other
        } else {
            self
        }
    }
}

/// A 2-D occupancy grid.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    geometry: GridGeometry,
    cells: Vec<CellState>,
}

impl OccupancyGrid {
    /// A grid with every cell unknown.
    pub fn unknown(geometry: GridGeometry) -> Self {
        Self::filled(geometry, CellState::Unknown)
    }

    pub fn filled(geometry: GridGeometry, state: CellState) -> Self {
        Self {
            geometry,
            cells: vec![state; geometry.len()],
        }
    }

    pub fn from_cells(geometry: GridGeometry, cells: Vec<CellState>) -> Result<Self, MapError> {
        if cells.len() != geometry.len() {
            return Err(MapError::PatchSize {
                expected: geometry.len(),
                got: cells.len(),
            });
        }
        Ok(Self { geometry, cells })
    }

    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    pub fn width(&self) -> u32 {
        self.geometry.width
    }

    pub fn height(&self) -> u32 {
        self.geometry.height
    }

    pub fn cells(&self) -> &[CellState] {
        &self.cells
    }

    pub fn cells_mut(&mut self) -> &mut [CellState] {
        &mut self.cells
    }

    /// State of a cell; cells outside the grid are unknown.
    pub fn get(&self, cell: Cell) -> CellState {
        match self.geometry.index(cell) {
            Some(i) => self.cells[i],
            None => CellState::Unknown,
        }
    }

    /// Sets a cell; returns whether it changed. Cells outside the grid are ignored.
    pub fn set(&mut self, cell: Cell, state: CellState) -> bool {
        let Some(i) = self.geometry.index(cell) else {
            return false;
        };
        let changed = self.cells[i] != state;
        self.cells[i] = state;
        changed
    }

    pub fn count(&self, state: CellState) -> usize {
        self.cells.iter().filter(|&&c| c == state).count()
    }

    /// The whole grid as a region.
    pub fn full_region(&self) -> CellRegion {
        CellRegion::new(0, 0, self.width(), self.height())
    }

    /// Copies a region out as a patch.
    pub fn extract(&self, region: CellRegion) -> Result<MapPatch, MapError> {
        self.check_region(region)?;
        let mut cells = Vec::with_capacity(region.len());
        let w = self.width() as usize;
        for row in region.y..region.y + region.height {
            let start = row as usize * w + region.x as usize;
            cells.extend_from_slice(&self.cells[start..start + region.width as usize]);
        }
        Ok(MapPatch { region, cells })
    }

    /// Overwrites a region with a patch (the receiver of a map update that replaces).
    pub fn write_patch(&mut self, patch: &MapPatch) -> Result<(), MapError> {
        self.apply_patch_with(patch, |_, new| new)
    }

    /// Fuses a patch into the grid with [`CellState::fuse`]; returns the number of
    /// cells that changed.
    pub fn fuse_patch(&mut self, patch: &MapPatch) -> Result<usize, MapError> {
        let mut changed = 0usize;
        self.apply_patch_with(patch, |old, new| {
            let fused = old.fuse(new);
            changed += usize::from(fused != old);
            fused
        })?;
        Ok(changed)
    }

    fn apply_patch_with(
        &mut self,
        patch: &MapPatch,
        mut op: impl FnMut(CellState, CellState) -> CellState,
    ) -> Result<(), MapError> {
        let region = patch.region;
        self.check_region(region)?;
        if patch.cells.len() != region.len() {
            return Err(MapError::PatchSize {
                expected: region.len(),
                got: patch.cells.len(),
            });
        }
        let w = self.width() as usize;
        let rw = region.width as usize;
        for (r, src) in patch.cells.chunks_exact(rw.max(1)).enumerate() {
            let start = (region.y as usize + r) * w + region.x as usize;
            for (dst, &s) in self.cells[start..start + rw].iter_mut().zip(src) {
                *dst = op(*dst, s);
            }
        }
        Ok(())
    }

    fn check_region(&self, region: CellRegion) -> Result<(), MapError> {
        if region.fits_in(self.width(), self.height()) {
            Ok(())
        } else {
            Err(MapError::RegionOutside {
                region,
                width: self.width(),
                height: self.height(),
            })
        }
    }

    /// The smallest region holding every cell that differs between `self` and `other`
    /// (same geometry), or `None` if they are equal.
    pub fn diff_region(&self, other: &OccupancyGrid) -> Option<CellRegion> {
        let mut bounds = crate::region::RegionBuilder::default();
        let w = self.width() as usize;
        for (i, (a, b)) in self.cells.iter().zip(&other.cells).enumerate() {
            if a != b {
                bounds.add(Cell::new((i % w) as i32, (i / w) as i32));
            }
        }
        bounds.region()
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
    fn ros_values_round_trip() {
        for s in [CellState::Unknown, CellState::Free, CellState::Occupied] {
            assert_eq!(CellState::from_ros(s.to_ros()), Some(s));
        }
        assert_eq!(CellState::from_ros(50), None);
    }

    #[test]
    fn patch_extract_write_and_fuse() {
        let mut a = OccupancyGrid::unknown(geo(8, 6));
        a.set(Cell::new(2, 3), CellState::Free);
        a.set(Cell::new(3, 3), CellState::Occupied);
        let region = CellRegion::new(1, 2, 4, 3);
        let patch = a.extract(region).expect("inside");
        assert_eq!(patch.cells.len(), 12);

        let mut b = OccupancyGrid::unknown(geo(8, 6));
        b.write_patch(&patch).expect("fits");
        assert_eq!(b, a);

        let mut c = OccupancyGrid::filled(geo(8, 6), CellState::Free);
        let changed = c.fuse_patch(&patch).expect("fits");
        assert_eq!(changed, 1, "only the occupied cell overrides free");
        assert_eq!(c.get(Cell::new(3, 3)), CellState::Occupied);
        assert_eq!(a.diff_region(&b), None);
        assert_eq!(
            a.diff_region(&OccupancyGrid::unknown(geo(8, 6))),
            Some(CellRegion::new(2, 3, 2, 1))
        );
    }

    #[test]
    fn patch_outside_is_rejected() {
        let mut a = OccupancyGrid::unknown(geo(4, 4));
        let patch = MapPatch {
            region: CellRegion::new(3, 3, 2, 2),
            cells: vec![CellState::Free; 4],
        };
        assert!(matches!(
            a.write_patch(&patch),
            Err(MapError::RegionOutside { .. })
        ));
        let short = MapPatch {
            region: CellRegion::new(0, 0, 2, 2),
            cells: vec![CellState::Free; 3],
        };
        assert!(matches!(
            a.write_patch(&short),
            Err(MapError::PatchSize { .. })
        ));
    }
}
