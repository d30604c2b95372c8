//! A whole agrifleet fleet flown in one thread, without a bus, a process or a clock:
//! the same mission `agrifleet up` flies over zenoh or iceoryx2 (the system tests
//! compare the reports field for field), at the cost of one core.
//!
//! - [`Harness`]: one coordinator [`Mission`](coordinator::mission::Mission) and one
//!   [`AgentNode`](drone_agent::node::AgentNode) per UAV, their messages carried as
//!   encoded bytes in a fixed order; [`Harness::fly`] returns the mission's report.
//! - [`HarnessError`]: what stops it (a step that failed, a tick that did not close).
//!
//! ```no_run
//! use agrifleet_harness::Harness;
//! let scenario = scenarios::default_scenario()?;
//! let report = Harness::new(&scenario)?.fly()?;
//! println!("{} with {} collisions", report.outcome, report.collisions);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![deny(missing_docs)]

mod fleet;

pub use fleet::{Harness, HarnessError};
