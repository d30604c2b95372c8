//! The one error type of this crate.
//!
//! Every variant says what went wrong and, where it helps, what to do about it: a
//! version mismatch names both versions, a bad topic names the topic and the rule it
//! broke, a transport failure names the backend and the operation.

use std::path::PathBuf;

/// Result alias used across the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can fail in `protocol`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A fleet id, sender name or topic chunk broke the naming rules of [`crate::topic`].
    #[error("{what} {value:?} is invalid: {reason}")]
    InvalidName {
        /// What the name is for ("fleet id", "sender", "topic").
        what: &'static str,
        /// The offending value.
        value: String,
        /// The rule it broke.
        reason: String,
    },

    /// The bytes do not start with the agrifleet wire magic: not an agrifleet message.
    #[error(
        "not an agrifleet message: it starts with {found:02x?} where the wire magic {expected:02x?} was expected"
    )]
    BadMagic {
        /// The first bytes found (up to the magic's length).
        found: Vec<u8>,
        /// The magic every agrifleet message starts with.
        expected: [u8; 2],
    },

    /// The message was encoded by a build speaking another protocol version.
    #[error(
        "message speaks agrifleet protocol version {found}, this build speaks version {expected}: \
         run the same agrifleet release on every process of the fleet"
    )]
    VersionMismatch {
        /// Version found in the message header.
        found: u16,
        /// [`crate::msg::PROTOCOL_VERSION`] of this build.
        expected: u16,
    },

    /// A message is larger than the codec's size limit.
    #[error(
        "message of {len} bytes exceeds the {limit}-byte limit of the agrifleet codec \
         (codec::MAX_MESSAGE_BYTES); split the payload or raise the limit on every process"
    )]
    TooLarge {
        /// Size of the message in bytes.
        len: usize,
        /// The limit in bytes.
        limit: usize,
    },

    /// The bytes have the right magic and version but do not decode.
    #[error("malformed agrifleet message: {detail}")]
    Malformed {
        /// What bincode or the consistency check reported.
        detail: String,
    },

    /// A value could not be encoded (only happens for values over the size limit).
    #[error("could not encode {what}: {detail}")]
    Encode {
        /// What was being encoded.
        what: &'static str,
        /// What bincode reported.
        detail: String,
    },

    /// A message is well-formed on the wire but inconsistent (e.g. a field map whose
    /// cell count is not width x height).
    #[error("invalid {what}: {detail}")]
    InvalidMessage {
        /// The message type.
        what: &'static str,
        /// The inconsistency.
        detail: String,
    },

    /// A transport backend failed.
    #[error("{backend} transport: could not {operation}: {detail}")]
    Transport {
        /// Backend name ("zenoh", "iceoryx2", "in-process").
        backend: &'static str,
        /// What was attempted, e.g. "publish on agrifleet/f1/clock".
        operation: String,
        /// What the backend reported.
        detail: String,
    },

    /// A transport option is unusable.
    #[error("transport option {option}: {reason}")]
    InvalidOption {
        /// The option, as named on the CLI or in the options struct.
        option: &'static str,
        /// Why it cannot be used.
        reason: String,
    },

    /// The transport behind a subscription or watch is gone.
    #[error("the transport behind this subscription was closed")]
    Closed,

    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },

    /// An MCAP file could not be written or read.
    #[error("MCAP {path}: {detail}")]
    Mcap {
        /// The file (or `<memory>`).
        path: PathBuf,
        /// What the mcap crate or the consistency check reported.
        detail: String,
    },

    /// The live view's server could not start.
    #[error("live view on {addr}: {detail}")]
    Live {
        /// The address it was to serve on.
        addr: String,
        /// What failed.
        detail: String,
    },

    /// A background thread (recorder, bench peer) panicked or could not be started.
    #[error("{what} thread failed: {detail}")]
    Thread {
        /// Which thread.
        what: &'static str,
        /// What happened.
        detail: String,
    },

    /// A benchmark could not complete.
    #[error("bench {name}: {detail}")]
    Bench {
        /// The benchmark.
        name: String,
        /// Why it stopped.
        detail: String,
    },
}

impl Error {
    /// Shorthand for a [`Error::Transport`].
    pub(crate) fn transport(
        backend: &'static str,
        operation: impl Into<String>,
        detail: impl std::fmt::Display,
    ) -> Self {
        Error::Transport {
            backend,
            operation: operation.into(),
            detail: detail.to_string(),
        }
    }

    /// Shorthand for an [`Error::Io`].
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Shorthand for an [`Error::Mcap`].
    pub(crate) fn mcap(path: impl Into<PathBuf>, detail: impl std::fmt::Display) -> Self {
        Error::Mcap {
            path: path.into(),
            detail: detail.to_string(),
        }
    }
}
