//! A whole agrifleet fleet flown in one thread, without a bus, a process or a clock:
//! the same mission `agrifleet up` flies over zenoh or iceoryx2 (the system tests
//! compare the reports field for field), at the cost of one core. Fleets by the
//! hundred for the safety sweep (`agrifleet bench safety`).
//!
//! - [`Harness`]: one coordinator [`Mission`](coordinator::mission::Mission) and one
//!   [`AgentNode`](drone_agent::node::AgentNode) per UAV, their messages carried as
//!   encoded bytes in a fixed order; [`Harness::fly`] returns the mission's report.
//! - [`HarnessError`]: what stops it (a step that failed, a tick that did not close).
//! - [`random_fleet`]: [`RandomFleet::generate`] draws an orchard or an open field,
//!   machines driving through it and a fleet to cover it from one seed, as scenario
//!   text.
//! - [`shipped_sweep`]: the shipped orchard at 3 to 10 UAVs and seeds 2 to 4, as
//!   `scripts/orchard-sweep.sh` flies it.
//! - [`targets`]: [`breaches`] says which safety targets a mission's report missed.
//!
//! ```no_run
//! use agrifleet_harness::{Harness, RandomFleet, breaches};
//! let scenario = RandomFleet::generate(17).scenario()?;
//! let report = Harness::new(&scenario)?.fly()?;
//! println!("{}: {:?}", report.outcome, breaches(&report));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![deny(missing_docs)]

mod fleet;
pub mod random_fleet;
pub mod shipped_sweep;
pub mod targets;

pub use fleet::{Harness, HarnessError};
pub use random_fleet::{FieldKind, RandomFleet};
pub use targets::{Breach, breaches};
