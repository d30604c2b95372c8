//! Grid search: 8-connected A* and Dijkstra over a caller's cost model, and the
//! any-angle shortest path with clearance.
//!
//! - [`CostModel`]: what a search minimises, passed in as a value; [`DistanceCost`]
//!   is path length in metres. The local planner's C = w1 L + w2 E + w3 S is another.
//! - [`SearchWorkspace::astar`] / [`astar()`]: A* without corner cutting, array-based,
//!   reusing its memory across searches. Returns a [`GridPath`].
//! - [`geodesic_distances`]: multi-source Dijkstra over the same moves, a
//!   [`GeodesicField`] (distance, nearest source, path back).
//! - [`any_angle_path`]: the shortest polyline with a clearance, the reference route
//!   quality is measured against; [`clearance_astar_path`] is the 8-connected path
//!   over the same nodes it is never longer than.
//! - [`segment_is_clear`]: the clearance rule those paths keep; [`ClearanceMap`] gives
//!   the same verdicts fast for many segments on one grid.
//!
//! ```
//! use field_model::{Cell, Grid, Point};
//! use field_model::search::{DistanceCost, SearchWorkspace, any_angle_path};
//! let g = Grid::from_ascii(&[
//!     "......",
//!     "..##..",
//!     "..##..",
//!     "......",
//! ], 1.0).unwrap();
//! let mut ws = SearchWorkspace::new();
//! let p = ws.astar(&g, &DistanceCost, Cell::new(0, 1), Cell::new(5, 2)).unwrap();
//! assert_eq!(p.cells.first(), Some(&Cell::new(0, 1)));
//! assert!((p.cost - (4.0 + 2.0 * 2f64.sqrt())).abs() < 1e-9);
//!
//! let a = any_angle_path(&g, Point::new(0.5, 1.5), Point::new(5.5, 2.5), 0.25).unwrap();
//! assert!(a.length_m < p.cost);
//! ```

pub mod any_angle;
pub mod astar;
pub mod clearance;
pub mod cost;
pub mod dijkstra;
mod taut;
mod theta_star;

pub use any_angle::{
    AnyAnglePath, GLOBAL_CORNER_LIMIT, any_angle_path, any_angle_path_on, clearance_astar_path,
    is_clear_path,
};
pub use astar::{GridPath, SearchStats, SearchWorkspace, astar};
pub use clearance::{ClearanceMap, point_is_clear, segment_is_clear};
pub use cost::{CostModel, DistanceCost, octile_cells};
pub use dijkstra::{GeodesicField, geodesic_distances};
pub use taut::ARC_STEP_RAD;
