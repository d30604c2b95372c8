//! The coordinator's planning library: fleet partition, the Enhanced Genetic Algorithm
//! (EGA, paper 3.4 / Algorithm 1) with its fuzzy logic, coverage and point-to-point
//! planning on it, replanning on field changes, and the fleet entry point the CLI's
//! `agrifleet plan` calls. Pure: no bus, no clock, no files, no unseeded randomness.
//!
//! - [`fleet::plan_fleet`]: [`fleet::FleetPlanInput`] in, [`fleet::FleetPlan`] out (both
//!   serde, so a planning call can be recorded and re-run bit for bit);
//!   [`fleet::FleetPlanInput::from_scenario`] builds the input from a scenario file
//!   ([`from_scenario`] lists the key mapping).
//! - [`partition`]: DARP-style balanced geodesic partition into connected regions.
//! - [`ega`]: the engine, generic over the chromosome; the problem (what is optimised)
//!   is a value implementing [`ega::GeneticProblem`]. One file per step of Algorithm 1.
//! - [`fuzzy`]: triangular / trapezoidal memberships, Sugeno and Mamdani inference.
//! - [`swath`], [`coverage`]: swath decomposition and the coverage problem.
//! - [`turn`], [`dubins`]: the turn limit of CONVENTIONS.md and the repair of routes
//!   that break it (Dubins arcs, a hybrid-A* detour where none fits).
//! - [`point_to_point`]: the paper's S -> D experiment.
//! - [`replan`]: which routes a change affects; re-plan of the uncovered remainder.
//! - [`checks`]: invariant checkers (`assert_full_coverage`, ...); [`svg`]: a picture;
//!   [`bench`]: the comparison tables `agrifleet bench` prints.
//!
//! ```
//! use coordinator::fleet::{FleetPlanInput, plan_fleet};
//! use field_model::{Grid, Point};
//! let grid = Grid::from_ascii(&[
//!     "....................",
//!     "....................",
//!     "......####..........",
//!     "......####..........",
//!     "....................",
//!     "....................",
//! ], 1.0).unwrap();
//! let mut input = FleetPlanInput::coverage(grid, vec![Point::new(0.5, 0.5), Point::new(19.5, 0.5)], 2.0, 42);
//! input.refine.safety_margin_m = 0.0;
//! input.refine.gap_radius_m = 0.0;
//! input.max_turn_rad = std::f64::consts::FRAC_PI_2;
//! input.ega.max_generations = 30;
//! let plan = plan_fleet(&input, None).unwrap();
//! assert_eq!(plan.uavs.len(), 2);
//! assert_eq!(plan.cells_covered, plan.cells_to_cover);
//! assert!(plan.partition_stats.imbalance <= 1.1);
//! ```
#![deny(missing_docs)]

pub mod bench;
pub mod checks;
pub mod coverage;
pub mod dubins;
pub mod ega;
pub mod error;
pub mod fleet;
pub mod from_scenario;
pub mod fuzzy;
pub mod mission;
pub mod partition;
pub mod point_to_point;
pub mod region;
pub mod replan;
pub mod route;
pub mod run;
pub mod svg;
pub mod swath;
pub mod testbed;
pub mod transitions;
pub mod turn;

pub use error::PlanError;
pub use fleet::{FleetPlan, FleetPlanInput, MissionKind, plan_fleet};
pub use mission::Mission;
