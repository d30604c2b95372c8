//! The fleet log: MCAP recording, reading, recovery and replay.
//!
//! A log holds two kinds of channel:
//! - **wire channels**, one per bus topic (`agrifleet/<fleet>/...`), whose messages
//!   are the exact bytes that crossed the bus (message encoding
//!   [`WIRE_MESSAGE_ENCODING`], schema named after the message type, e.g.
//!   `agrifleet.Plan`). Log time and publish time are the header's wall time, the
//!   MCAP sequence number is the header's (truncated to 32 bits). Replay publishes
//!   these bytes unchanged;
//! - **Foxglove channels** (`/foxglove/...`), JSON messages with Foxglove's
//!   well-known schemas derived from the wire messages, so the file opens in
//!   Foxglove: the field as a `foxglove.Grid`, UAV poses as `foxglove.PosesInFrame`,
//!   planned routes, flown paths and sensed obstacles as `foxglove.SceneUpdate`.
//!   All in frame [`foxglove::FRAME`].
//!
//! Files are chunked and zstd-compressed; chunks are written whole (the writer does
//! not seek back into them) and closed at least every
//! [`RecorderOptions::flush_interval`], so a recorder killed with SIGKILL loses at
//! most the open chunk: [`LogReader`] reads such a file up to its last complete
//! chunk and [`recover`] rewrites it as a valid, indexed file.
//!
//! Entry points: [`Recorder::spawn`] (a thread inside another process) or
//! [`Recorder::run`] (the body of a recorder process), [`LogWriter`] (the sans-bus
//! core), [`LogReader`], [`replay`], [`recover`].

pub mod foxglove;
#[cfg(feature = "live")]
mod live;
mod reader;
mod recorder;
mod recover;
mod replay;
mod writer;

#[cfg(feature = "live")]
pub use live::{DEFAULT_LIVE_ADDR, LiveView};
pub use reader::{LogMessage, LogReader, LogSummary, RawLogMessage, TopicSummary};
pub use recorder::{Recorder, RecorderHandle, RecorderOptions};
pub use recover::{RecoverReport, recover};
pub use replay::{ReplayOptions, ReplaySpeed, ReplayStats, replay};
pub use writer::{EPOCH_KEY, FoxgloveSink, LogOptions, LogStats, LogWriter};

/// MCAP profile of agrifleet logs.
pub const PROFILE: &str = "agrifleet";

/// Message encoding of the wire channels: the codec's bytes
/// (`"AF"` magic + bincode 2 standard configuration of `protocol::msg::Envelope`).
pub const WIRE_MESSAGE_ENCODING: &str = "agrifleet-bincode";

/// Schema encoding of the wire channels' schemas; their data is a text naming the
/// Rust type and protocol version.
pub const WIRE_SCHEMA_ENCODING: &str = "agrifleet-rust";

/// Name of the metadata record every log starts with (fleet, protocol version,
/// recorder version).
pub const METADATA_NAME: &str = "agrifleet";
