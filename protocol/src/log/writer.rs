//! [`LogWriter`]: wire messages in, MCAP out. No bus, no clock, no thread: the
//! [`super::Recorder`] feeds it from a subscription, tests feed it directly.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use ::mcap::records::{MessageHeader, Metadata};
use ::mcap::{Compression, WriteOptions, Writer};

use super::foxglove::{self, FoxgloveState};
use super::{METADATA_NAME, PROFILE, WIRE_MESSAGE_ENCODING, WIRE_SCHEMA_ENCODING};
use crate::codec;
use crate::error::{Error, Result};
use crate::msg::{MessageKind, PROTOCOL_VERSION};
use crate::topic::FleetId;

/// The metadata key of the mission epoch ([`LogOptions::epoch`]).
pub const EPOCH_KEY: &str = "epoch";

/// How logs are written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogOptions {
    /// Target uncompressed chunk size, bytes (a chunk closes once past it). A
    /// crash loses at most the open chunk. 256 KiB by default.
    pub chunk_size: u64,
    /// zstd level, 0 for the library default (3).
    pub compression_level: u32,
    /// zstd worker threads, 0 to compress on the writing thread (the default: a
    /// recorder inside the coordinator should not take every core).
    pub compression_threads: u32,
    /// Write the Foxglove channels beside the wire channels. On by default.
    pub foxglove: bool,
    /// The mission epoch ([`crate::msg::Header::epoch`]) of the process writing the
    /// log, stored in the metadata (`epoch`, hex) so a reader can tell the mission's
    /// messages from others that reached the bus. None by default.
    pub epoch: Option<u64>,
}

impl Default for LogOptions {
    fn default() -> Self {
        LogOptions {
            chunk_size: 256 * 1024,
            compression_level: 0,
            compression_threads: 0,
            foxglove: true,
            epoch: None,
        }
    }
}

/// What a writer or recorder has logged.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LogStats {
    /// Wire messages written.
    pub messages_logged: u64,
    /// Their payload bytes.
    pub bytes_logged: u64,
    /// Foxglove JSON messages written.
    pub foxglove_messages: u64,
    /// Payloads that did not decode as agrifleet messages, not written.
    pub rejected: u64,
    /// Explicit chunk flushes.
    pub flushes: u64,
    /// Wire messages per topic.
    pub per_topic: BTreeMap<String, u64>,
}

/// Where a writer also sends its Foxglove messages as it writes them, e.g. a live
/// view ([`super::LiveView`]). Called on the writer's thread: it must not block.
pub trait FoxgloveSink: Send + Sync + std::fmt::Debug {
    /// One derived message, with the wall time (ns since the epoch) it is logged at.
    fn log(&self, message: &foxglove::FoxgloveMessage, time_ns: u64);
}

/// Writes an agrifleet MCAP log.
pub struct LogWriter<W: Write + Seek = BufWriter<File>> {
    out: Writer<W>,
    path: PathBuf,
    options: LogOptions,
    schemas: HashMap<MessageKind, u16>,
    channels: HashMap<(String, MessageKind), u16>,
    fox_schemas: HashMap<&'static str, u16>,
    fox_channels: HashMap<&'static str, (u16, u32)>,
    fox: FoxgloveState,
    sink: Option<std::sync::Arc<dyn FoxgloveSink>>,
    stats: LogStats,
}

impl<W: Write + Seek> std::fmt::Debug for LogWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogWriter")
            .field("path", &self.path)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl LogWriter<BufWriter<File>> {
    /// Creates (truncates) the file at `path` and writes the log header.
    pub fn create(path: impl AsRef<Path>, fleet: &FleetId, options: &LogOptions) -> Result<Self> {
        let path = path.as_ref();
        let file = File::create(path).map_err(|e| Error::io(path, e))?;
        LogWriter::new(BufWriter::new(file), path, fleet, options)
    }
}

/// The text of a wire channel's schema: what the bytes are and how to decode them.
pub(crate) fn wire_schema_text(kind: MessageKind) -> String {
    format!(
        "{schema}\n\
         encoding: \"AF\" magic, then bincode 2.0.1 (standard config: little endian, varint) \
         of the Rust type protocol::msg::Envelope\n\
         body: protocol::msg::Body::{name} (protocol::msg::{name})\n\
         protocol version: {PROTOCOL_VERSION}\n",
        schema = kind.schema_name(),
        name = kind.name(),
    )
}

impl<W: Write + Seek> LogWriter<W> {
    /// Starts a log on `out`; `path` only names it in errors.
    pub fn new(
        out: W,
        path: impl Into<PathBuf>,
        fleet: &FleetId,
        options: &LogOptions,
    ) -> Result<Self> {
        let path = path.into();
        let mut out = WriteOptions::new()
            .profile(PROFILE)
            .library(format!("agrifleet-protocol {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(Compression::Zstd))
            .compression_level(options.compression_level)
            .compression_threads(options.compression_threads)
            .chunk_size(Some(options.chunk_size))
            // Chunks are assembled in memory and written whole, never patched in
            // place: a killed writer leaves complete chunks and one torn record.
            .disable_seeking(true)
            .create(out)
            .map_err(|e| Error::mcap(&path, e))?;
        let mut metadata = BTreeMap::from([
            ("fleet".to_owned(), fleet.as_str().to_owned()),
            ("protocol_version".to_owned(), PROTOCOL_VERSION.to_string()),
            (
                "recorder".to_owned(),
                format!("agrifleet-protocol {}", env!("CARGO_PKG_VERSION")),
            ),
            (
                "started_wall_ns".to_owned(),
                crate::msg::wall_clock_ns().to_string(),
            ),
        ]);
        if let Some(e) = options.epoch {
            metadata.insert(EPOCH_KEY.to_owned(), format!("{e:#x}"));
        }
        out.write_metadata(&Metadata {
            name: METADATA_NAME.to_owned(),
            metadata,
        })
        .map_err(|e| Error::mcap(&path, e))?;
        Ok(LogWriter {
            out,
            path,
            options: options.clone(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            fox_schemas: HashMap::new(),
            fox_channels: HashMap::new(),
            fox: FoxgloveState::new(),
            sink: None,
            stats: LogStats::default(),
        })
    }

    /// Also sends every Foxglove message to `sink` (written or not: with
    /// [`LogOptions::foxglove`] off the sink still gets them).
    pub fn with_sink(mut self, sink: std::sync::Arc<dyn FoxgloveSink>) -> Self {
        self.sink = Some(sink);
        self
    }

    /// Logs one message as received from the bus. Returns `Ok(false)` (and counts
    /// it as rejected) when the payload is not a decodable agrifleet message; such
    /// payloads are not written.
    pub fn write_wire(&mut self, topic: &str, payload: &[u8]) -> Result<bool> {
        let envelope = match codec::decode(payload) {
            Ok(e) => e,
            Err(e) => {
                self.stats.rejected += 1;
                tracing::warn!(topic, error = %e, "recorder: not logging an undecodable message");
                return Ok(false);
            }
        };
        let kind = envelope.kind();
        let channel = self.wire_channel(topic, kind)?;
        let t = envelope.header.wall_time_ns;
        let header = MessageHeader {
            channel_id: channel,
            // MCAP sequence numbers are 32 bits; the header keeps all 64.
            sequence: envelope.header.seq as u32,
            log_time: t,
            publish_time: t,
        };
        self.out
            .write_to_known_channel(&header, payload)
            .map_err(|e| Error::mcap(&self.path, e))?;
        self.stats.messages_logged += 1;
        self.stats.bytes_logged += payload.len() as u64;
        *self.stats.per_topic.entry(topic.to_owned()).or_insert(0) += 1;
        if self.options.foxglove || self.sink.is_some() {
            for m in self.fox.on_envelope(&envelope) {
                if let Some(sink) = &self.sink {
                    sink.log(&m, t);
                }
                if self.options.foxglove {
                    self.write_foxglove(&m, t)?;
                }
            }
        }
        Ok(true)
    }

    fn wire_channel(&mut self, topic: &str, kind: MessageKind) -> Result<u16> {
        if let Some(&id) = self.channels.get(&(topic.to_owned(), kind)) {
            return Ok(id);
        }
        let schema = match self.schemas.get(&kind) {
            Some(&id) => id,
            None => {
                let id = self
                    .out
                    .add_schema(
                        &kind.schema_name(),
                        WIRE_SCHEMA_ENCODING,
                        wire_schema_text(kind).as_bytes(),
                    )
                    .map_err(|e| Error::mcap(&self.path, e))?;
                self.schemas.insert(kind, id);
                id
            }
        };
        let metadata = BTreeMap::from([
            ("message_type".to_owned(), kind.name().to_owned()),
            ("protocol_version".to_owned(), PROTOCOL_VERSION.to_string()),
        ]);
        let id = self
            .out
            .add_channel(schema, topic, WIRE_MESSAGE_ENCODING, &metadata)
            .map_err(|e| Error::mcap(&self.path, e))?;
        self.channels.insert((topic.to_owned(), kind), id);
        Ok(id)
    }

    fn write_foxglove(&mut self, m: &foxglove::FoxgloveMessage, time_ns: u64) -> Result<()> {
        let (channel, seq) = match self.fox_channels.get(m.topic) {
            Some(&c) => c,
            None => {
                let schema = match self.fox_schemas.get(m.schema.name) {
                    Some(&id) => id,
                    None => {
                        let id = self
                            .out
                            .add_schema(
                                m.schema.name,
                                foxglove::SCHEMA_ENCODING,
                                m.schema.text.as_bytes(),
                            )
                            .map_err(|e| Error::mcap(&self.path, e))?;
                        self.fox_schemas.insert(m.schema.name, id);
                        id
                    }
                };
                let id = self
                    .out
                    .add_channel(
                        schema,
                        m.topic,
                        foxglove::MESSAGE_ENCODING,
                        &BTreeMap::new(),
                    )
                    .map_err(|e| Error::mcap(&self.path, e))?;
                (id, 0)
            }
        };
        self.fox_channels
            .insert(m.topic, (channel, seq.wrapping_add(1)));
        let bytes = serde_json::to_vec(&m.json).map_err(|e| Error::mcap(&self.path, e))?;
        self.out
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: channel,
                    sequence: seq,
                    log_time: time_ns,
                    publish_time: time_ns,
                },
                &bytes,
            )
            .map_err(|e| Error::mcap(&self.path, e))?;
        self.stats.foxglove_messages += 1;
        Ok(())
    }

    /// Closes the open chunk and flushes it to the file: everything logged so far
    /// survives a crash from now on.
    pub fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| Error::mcap(&self.path, e))?;
        self.stats.flushes += 1;
        Ok(())
    }

    /// What has been logged so far.
    pub fn stats(&self) -> &LogStats {
        &self.stats
    }

    /// Writes the summary (indexes, statistics) and footer, flushes, and returns
    /// the final counts.
    pub fn finish(mut self) -> Result<LogStats> {
        self.out.finish().map_err(|e| Error::mcap(&self.path, e))?;
        let path = std::mem::take(&mut self.path);
        let stats = std::mem::take(&mut self.stats);
        let mut inner = self.out.into_inner();
        inner.flush().map_err(|e| Error::io(&path, e))?;
        Ok(stats)
    }
}
