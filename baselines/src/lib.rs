//! The comparison planners of the paper's Table 5.1, the validity rules they are all
//! judged by, and the runner that re-runs the table (DESIGN.md section 6).
//!
//! - [`Problem`]: the experiment in data: G, the refined G', S and D in metres, the
//!   safety margin and the turn limit. [`maps::paper_problem`] is the paper's
//!   90 km x 90 km field (identical to `scenarios/files/04_paper_experiment.toml`);
//!   [`maps::random_problem`] draws fields like it.
//! - [`Planner`]: `name()` and `plan(&Problem, seed) -> PlanOutcome`. The nine baselines
//!   of this crate, one file each: [`pso`], [`aco`], [`ga`], [`dwa`], [`dstar`],
//!   [`astar`], [`iaco`], [`qlearning`], [`astar_dwa`]. The EGA, ID* and EGA+ID* rows come
//!   from other crates through [`registry::ExternalPlanners`] and [`FnPlanner`].
//! - [`validity::check_path`]: the one judge: no segment touches an obstacle of G,
//!   clearance at least the margin (exact geometry), S to D, and the turn limit read as
//!   in CONVENTIONS.md (heading change per cell of travel).
//! - [`table::run_table`]: every planner on every map and seed; success rates, length and
//!   its ratio to the any-angle shortest path with the same clearance, inflections, max
//!   turn, min clearance, planning time (the only place the clock is read), and the
//!   per-iteration curves. [`report`] writes it as Markdown, JSON and SVG.
//!
//! No planner repairs its output beyond its own algorithm: one that fails is reported
//! as failing. Same seed and inputs give the same route, bit for bit.
//!
//! ```
//! use baselines::{AStar, Planner, Problem, check_path};
//! use field_model::{Grid, Point};
//! // A 30 x 20 field of 1 m cells with a wall at x = 15 and a gap in it.
//! let mut rows = vec!["..............................".to_string(); 20];
//! for (y, row) in rows.iter_mut().enumerate() {
//!     if !(7..13).contains(&y) {
//!         row.replace_range(15..16, "#");
//!     }
//! }
//! let rows: Vec<&str> = rows.iter().map(|r| r.as_str()).collect();
//! let grid = Grid::from_ascii(&rows, 1.0).unwrap();
//! let problem = Problem::new(grid, Point::new(2.5, 2.5), Point::new(27.5, 17.5), 1.0, 0.5).unwrap();
//! let out = AStar.plan(&problem, 0);
//! let check = check_path(&problem, &out.path);
//! assert!(check.feasible(), "{:?}", check.first_violation);
//! assert!(!check.turns_ok, "8-connected A* turns by 45 degrees");
//! ```
#![deny(missing_docs)]

pub mod aco;
pub mod astar;
pub mod astar_dwa;
pub mod dstar;
pub mod dwa;
mod error;
pub mod ga;
pub mod gridgraph;
pub mod iaco;
pub mod maps;
pub mod planner;
pub mod problem;
pub mod pso;
pub mod qlearning;
pub mod registry;
pub mod report;
pub mod table;
pub mod validity;
pub mod waypoints;

pub use aco::{Aco, AcoParams};
pub use astar::AStar;
pub use astar_dwa::{AStarDwa, AStarDwaParams};
pub use dstar::DStar;
pub use dwa::{Dwa, DwaParams};
pub use error::BaselineError;
pub use ga::{Ga, GaParams};
pub use iaco::{Iaco, IacoParams};
pub use maps::{paper_map, paper_problem, random_map, random_problem};
pub use planner::{Curve, CurveKind, Failure, FailureKind, PlanOutcome, Planner};
pub use problem::{PAPER_MAX_TURN_RAD, Problem};
pub use pso::{Pso, PsoParams};
pub use qlearning::{QLearning, QLearningParams};
pub use registry::{
    BoxedPlanner, EGA_PAPER_ROW, EGA_SEEDED_ROW, ExternalPlanners, FnPlanner, PAPER_ROWS,
    TABLE_ROWS, baseline_planners, paper_lineup,
};
pub use report::{to_json, to_markdown, to_svg};
pub use table::{Row, Run, Table, TableMap, run_table};
pub use validity::{PathCheck, check_path};
