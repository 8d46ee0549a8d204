//! Map algorithms for multi-robot exploration.
//!
//! Pure computation over occupancy grids: geometry, ray casting, fusion, inflation,
//! frontiers and their clustering (Algorithm 1 of the AIM paper), the Fast Marching
//! Method, path extraction, feature interpolation, map files and the procedural
//! world generator. Nothing here knows about transports or processes.

pub mod analysis;
pub mod cluster;
pub mod error;
pub mod exploration;
pub mod fmm;
pub mod follow;
pub mod frontier;
pub mod generator;
pub mod geometry;
pub mod grid;
pub mod inflate;
pub mod interp;
pub mod mapfile;
pub mod navigate;
pub mod path;
pub mod raycast;
pub mod region;
pub mod render;

pub use cluster::{cluster_frontiers, FrontierCluster};
pub use error::MapError;
pub use fmm::{DistanceField, FastMarching};
pub use frontier::frontier_cells;
pub use geometry::{Cell, GridGeometry, Pose2, WorldPoint};
pub use grid::{CellState, OccupancyGrid};
pub use region::{CellRegion, MapPatch};
