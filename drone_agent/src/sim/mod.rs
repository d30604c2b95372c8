//! Flight and sensing simulation: pure functions of their inputs, advanced explicitly.
//!
//! - [`flight`]: a kinematic UAV following a smoothed
//!   [`Trajectory`](crate::trajectory::Trajectory) at cruise speed within its turn-rate limit,
//!   battery drawn by the energy model; [`flight::step`] advances it.
//! - [`sensor`]: a range-limited line-of-sight sensor over the true world
//!   ([`sensor::TrueWorld`], a `DynamicField` evaluated at the current sim time).

pub mod flight;
pub mod sensor;
pub mod track;
