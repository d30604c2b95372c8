//! The grid world every other part of agrifleet stands on.
//!
//! - [`Grid`]: occupancy G (paper convention free = 1, obstacle = 0) with cell size,
//!   field-frame coordinates in metres and the layers crop height, interest and no-fly.
//! - [`morphology`]: disc structuring elements in metres; [`morphology::refine`] turns G
//!   into the refined grid G' planners fly on.
//! - [`distance`]: the exact Euclidean distance transform and its local update.
//! - [`geometry`]: line of sight, point-to-segment distance, clearance, turns.
//! - [`search`]: 8-connected A* over a caller's cost and an any-angle shortest path.
//! - [`dynamic`]: crop growth, moving equipment and temporary obstructions over time.
//! - [`energy`]: the energy model and the coverage lower bound.
//!
//! ```
//! use field_model::{Grid, Cell, geometry::line_of_sight};
//! let g = Grid::from_ascii(&[
//!     "....",
//!     ".##.",
//!     "....",
//! ], 1.0).unwrap();
//! assert!(!g.is_free(Cell::new(1, 1)));
//! assert!(!line_of_sight(&g, g.cell_center(Cell::new(0, 1)), g.cell_center(Cell::new(3, 1))));
//! assert!(line_of_sight(&g, g.cell_center(Cell::new(0, 0)), g.cell_center(Cell::new(3, 0))));
//! ```
#![deny(missing_docs)]

pub mod distance;
pub mod dynamic;
pub mod energy;
pub mod error;
pub mod geometry;
pub mod grid;
pub mod morphology;
pub mod search;
pub mod shapes;

/// Uniform samples in [0, 1) from a 64-bit LCG seeded with `seed`: the one
/// reproducible stream the randomised cross-check tests share.
#[cfg(test)]
pub(crate) fn test_uniform(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    }
}

pub use error::FieldError;
pub use geometry::{Point, Vector};
pub use grid::{Cell, FREE, Grid, Layer, Layers, OBSTACLE};
pub use shapes::Shape;
