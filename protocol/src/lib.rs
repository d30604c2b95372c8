//! `protocol`: the fleet bus of agrifleet.
//!
//! Layered the way zenoh is, from plain data up:
//! - [`msg`]: the messages, plain serde structs. Every message is an
//!   [`msg::Envelope`]: a [`msg::Header`] (fleet, sender, per-sender sequence number,
//!   sim and wall time, protocol version) and a [`msg::Body`]. [`msg::Stamper`] fills
//!   headers in.
//! - [`codec`]: envelope <-> bytes (bincode 2 with a size limit and a version
//!   check; decoding untrusted bytes never panics).
//! - [`topic`]: topic names (`agrifleet/<fleet>/...`), built by functions, never by
//!   hand; the same names are zenoh key expressions and iceoryx2 service names.
//! - [`transport`]: the object-safe [`transport::Transport`] trait (publish bytes,
//!   subscribe to patterns, liveliness tokens) with zenoh, iceoryx2 and in-process
//!   backends, each behind a cargo feature; [`transport::Outbox`] stamps, encodes
//!   and publishes in one call.
//! - [`log`]: MCAP recording ([`log::Recorder`]), reading ([`log::LogReader`]),
//!   crash recovery ([`log::recover`]) and replay ([`log::replay`]), with Foxglove
//!   channels beside the wire channels.
//! - [`bench`](mod@bench): latency and throughput benchmarks for `agrifleet bench bus`.
//!
//! # Example
//!
//! Two endpoints of an in-process bus: the coordinator publishes the clock, an
//! agent receives and decodes it.
//!
//! ```
//! use std::sync::Arc;
//! use std::time::Duration;
//! use protocol::msg::{Body, Clock, Stamper};
//! use protocol::topic::{self, FleetId, sender};
//! use protocol::transport::{Outbox, Transport, inproc::InProcessHub};
//!
//! # fn main() -> protocol::Result<()> {
//! let fleet = FleetId::new("demo")?;
//! let hub = InProcessHub::new();
//! let agent = hub.transport();
//! let clock_sub = agent.subscribe(&topic::clock(&fleet).as_pattern())?;
//!
//! let mut coordinator = Outbox::new(
//!     Arc::new(hub.transport()),
//!     Stamper::new(&fleet, sender::COORDINATOR)?,
//! );
//! coordinator.send(12.5, Clock { sim_time_s: 12.5, time_factor: 20.0, paused: false , step: None})?;
//!
//! let delivery = clock_sub.recv_timeout(Duration::from_secs(1))?.expect("a clock message");
//! let envelope = protocol::codec::decode(&delivery.payload)?;
//! assert_eq!(delivery.topic, "agrifleet/demo/clock");
//! assert_eq!(envelope.header.sender, "coordinator");
//! assert_eq!(envelope.header.seq, 0);
//! assert!(matches!(envelope.body, Body::Clock(Clock { time_factor, .. }) if time_factor == 20.0));
//! # Ok(())
//! # }
//! ```

#![deny(missing_docs)]
// Built without a backend (the planning crates need only messages, codec and logs),
// the transport plumbing the backends share has no user.
#![cfg_attr(
    not(any(feature = "zenoh", feature = "iceoryx2", feature = "inproc")),
    allow(dead_code, unused_variables, unreachable_code)
)]

pub mod auth;
pub mod bench;
pub mod codec;
pub mod error;
pub mod guard;
pub mod log;
pub mod msg;
pub mod sched;
pub mod topic;
pub mod transport;

pub use error::{Error, Result};
