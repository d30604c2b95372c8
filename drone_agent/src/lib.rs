//! drone_agent: what flies on one UAV of an agrifleet fleet, as pure library code.
//!
//! - [`idstar`]: the Improved D* local planner of the paper's section 4. Its core is a
//!   generic D* Lite ([`idstar::dstar_lite::DStarLite`] over any
//!   [`idstar::dstar_lite::Graph`]) driven by the enhanced cost of eq. 4.1-4.2
//!   ([`idstar::cost::EnhancedCost`], also a field_model A* `CostModel`), with the
//!   safety threshold of eq. 4.3-4.6, Bezier smoothing of eq. 4.7-4.8, the collision
//!   check of eq. 4.9-4.12 and other UAVs as moving obstacles.
//!   [`idstar::IdStar`] keeps one UAV's planning map
//!   ([`idstar::planning_map::PlanningMap`]) current incrementally and plans
//!   detours; every call's inputs and outputs are serde structs
//!   ([`idstar::ReplanRequest`], [`idstar::ReplanOutcome`]) that re-run bit for bit.
//! - [`sim`]: the flight model ([`sim::flight::step`]) and the line-of-sight sensor
//!   ([`sim::sensor::sense`]) over the true world.
//! - [`trajectory`]: the flyable path (lines, arcs, Bezier corners) the smoother
//!   builds and the flight model flies.
//! - [`agent`]: the [`Agent`] state machine a runtime drives with
//!   [`Agent::handle`] and [`Agent::tick`], one file per concern (map updates, right
//!   of way and escapes, detours, the flight step).
//! - [`node`]: one agent process without its bus ([`node::AgentNode`]): the agent, its
//!   flight simulation, what it received, and the barrier and early-report ordering;
//!   [`run`] is the thin loop that feeds it from a transport.
//! - [`bench`]: the D* Lite against A* comparison behind `agrifleet bench replan`.
//!
//! Frames, units, the turn limit and what "covered" means follow
//! `docs/CONVENTIONS.md`. No clock, bus or file is touched outside [`run`] and nothing
//! is random (the bench module reads the clock to time and seeds its generated field;
//! nothing else does). The planners need none of the bus: built alone (as `baselines`
//! uses it), this crate compiles no transport backend.
//!
//! A sensed obstacle on the way, and the detour ID* plans around it:
//!
//! ```
//! use drone_agent::idstar::{DetourQuery, IdStar, IdStarParams, Rejoin, ReplanOutcome};
//! use field_model::{energy::EnergyModel, Cell, Grid, Point};
//!
//! let grid = Grid::new(60, 30, 1.0).unwrap();
//! let mut params = IdStarParams::default();
//! params.smoothing.min_turn_radius_m = 1.0 / (std::f64::consts::PI / 6.0);
//! let mut planner = IdStar::new(grid, params, EnergyModel::default()).unwrap();
//! // A 3 x 3 obstacle sensed on the straight route y = 15.5.
//! let sensed: Vec<(Cell, bool)> = (29..32)
//!     .flat_map(|x| (14..17).map(move |y| (Cell::new(x, y), true)))
//!     .collect();
//! planner.apply_static(&sensed);
//! let query = DetourQuery {
//!     position: Point::new(5.5, 15.5),
//!     heading: 0.0,
//!     lead: Point::new(10.5, 15.5),
//!     candidates: vec![Rejoin {
//!         point: Point::new(45.5, 15.5),
//!         exit: Point::new(52.5, 15.5),
//!         route_s: 47.0,
//!     }],
//! };
//! let (outcome, _) = planner.plan(&query);
//! let ReplanOutcome::Planned(detour) = outcome else { panic!("{outcome:?}") };
//! assert!(detour.smoothed.within_turn_limit());
//! assert!(detour.check.min_clearance_m > 1.0);
//! ```
#![deny(missing_docs)]

pub mod agent;
pub mod bench;
pub mod error;
pub mod idstar;
pub mod node;
pub mod run;
pub mod sim;
pub mod trajectory;

pub use agent::{Agent, AgentConfig, AgentInput, AgentOutput, AgentState};
pub use error::AgentError;
