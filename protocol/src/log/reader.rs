//! [`LogReader`]: the messages of an agrifleet MCAP log, typed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ::mcap::MessageStream;
use ::mcap::read::Options;
use ::mcap::records::Record;

use super::{METADATA_NAME, WIRE_MESSAGE_ENCODING};
use crate::codec;
use crate::error::{Error, Result};
use crate::msg::Envelope;

/// A wire message read back from a log.
#[derive(Clone, Debug, PartialEq)]
pub struct LogMessage {
    /// The bus topic.
    pub topic: String,
    /// MCAP log time, ns since the Unix epoch (the header's wall time).
    pub log_time_ns: u64,
    /// MCAP publish time, ns.
    pub publish_time_ns: u64,
    /// The exact bytes that crossed the bus.
    pub payload: Vec<u8>,
    /// The payload, decoded.
    pub envelope: Envelope,
}

/// Any message of a log, wire or Foxglove, undecoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawLogMessage {
    /// Channel topic.
    pub topic: String,
    /// Channel message encoding (`agrifleet-bincode`, `json`).
    pub message_encoding: String,
    /// Schema name (`agrifleet.Plan`, `foxglove.Grid`), empty without a schema.
    pub schema_name: String,
    /// MCAP log time, ns.
    pub log_time_ns: u64,
    /// MCAP publish time, ns.
    pub publish_time_ns: u64,
    /// MCAP sequence number.
    pub sequence: u32,
    /// The message bytes.
    pub data: Vec<u8>,
}

/// Counts of one channel.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TopicSummary {
    /// Schema name.
    pub schema_name: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Messages.
    pub messages: u64,
    /// Payload bytes.
    pub bytes: u64,
}

/// What a log holds, from one pass over it.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LogSummary {
    /// Per channel topic.
    pub topics: BTreeMap<String, TopicSummary>,
    /// Wire messages (those that [`LogReader::messages`] yields).
    pub wire_messages: u64,
    /// Foxglove and other non-wire messages.
    pub other_messages: u64,
    /// Earliest and latest log time, ns.
    pub time_range_ns: Option<(u64, u64)>,
    /// The `agrifleet` metadata record (fleet, protocol version, ...).
    pub metadata: BTreeMap<String, String>,
    /// Whether the file ends properly (summary and footer present). A log whose
    /// recorder was killed is not complete but reads up to its last whole chunk.
    pub complete: bool,
    /// The error that ended reading early, for an incomplete file.
    pub stopped_by: Option<String>,
}

/// Reads an agrifleet MCAP log (held in memory).
///
/// A truncated file (recorder killed) is read up to its last complete chunk:
/// iterators yield what is readable and then one error; the `lenient` helpers stop
/// quietly there instead.
pub struct LogReader {
    data: Vec<u8>,
    path: PathBuf,
}

impl std::fmt::Debug for LogReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogReader")
            .field("path", &self.path)
            .field("bytes", &self.data.len())
            .finish()
    }
}

impl LogReader {
    /// Reads the file at `path`.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let data = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Ok(LogReader {
            data,
            path: path.to_owned(),
        })
    }

    /// A reader over bytes already in memory.
    pub fn from_bytes(data: Vec<u8>) -> Self {
        LogReader {
            data,
            path: PathBuf::from("<memory>"),
        }
    }

    /// The raw file bytes.
    pub(crate) fn bytes(&self) -> &[u8] {
        &self.data
    }

    /// The file path (or `<memory>`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the file ends with a valid footer and summary.
    pub fn is_complete(&self) -> bool {
        matches!(::mcap::Summary::read(&self.data), Ok(Some(_)))
    }

    /// Messages in the file (every channel), as its statistics record counts them;
    /// `None` for a file without a summary (its recorder was killed).
    pub fn message_count(&self) -> Option<u64> {
        match ::mcap::Summary::read(&self.data) {
            Ok(Some(s)) => s.stats.map(|st| st.message_count),
            _ => None,
        }
    }

    /// Every message, in file order, undecoded.
    pub fn raw_messages(&self) -> Result<impl Iterator<Item = Result<RawLogMessage>> + '_> {
        // Truncated files have no end magic; without this option the stream would
        // report that only after the last message, which is the same to us.
        let options = if self.is_complete() {
            Default::default()
        } else {
            Options::IgnoreEndMagic.into()
        };
        let stream = MessageStream::new_with_options(&self.data, options)
            .map_err(|e| Error::mcap(&self.path, e))?;
        let path = self.path.clone();
        Ok(stream.map(move |m| {
            let m = m.map_err(|e| Error::mcap(&path, e))?;
            Ok(RawLogMessage {
                topic: m.channel.topic.clone(),
                message_encoding: m.channel.message_encoding.clone(),
                schema_name: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                log_time_ns: m.log_time,
                publish_time_ns: m.publish_time,
                sequence: m.sequence,
                data: m.data.into_owned(),
            })
        }))
    }

    /// The wire messages, decoded, in file order (the order the recorder
    /// received them).
    pub fn messages(&self) -> Result<impl Iterator<Item = Result<LogMessage>> + '_> {
        Ok(self.raw_messages()?.filter_map(|m| match m {
            Err(e) => Some(Err(e)),
            Ok(m) if m.message_encoding != WIRE_MESSAGE_ENCODING => None,
            Ok(m) => Some(codec::decode(&m.data).map(|envelope| LogMessage {
                topic: m.topic,
                log_time_ns: m.log_time_ns,
                publish_time_ns: m.publish_time_ns,
                payload: m.data,
                envelope,
            })),
        }))
    }

    /// All readable wire messages; reading stops quietly at the first damaged
    /// record, whose error is returned beside them.
    pub fn messages_lenient(&self) -> Result<(Vec<LogMessage>, Option<Error>)> {
        let mut out = Vec::new();
        for m in self.messages()? {
            match m {
                Ok(m) => out.push(m),
                Err(e) => return Ok((out, Some(e))),
            }
        }
        Ok((out, None))
    }

    /// The `agrifleet` metadata record, if readable.
    pub fn metadata(&self) -> BTreeMap<String, String> {
        let Ok(reader) = ::mcap::read::LinearReader::new_with_options(
            &self.data,
            Options::IgnoreEndMagic.into(),
        ) else {
            return BTreeMap::new();
        };
        for record in reader {
            match record {
                Ok(Record::Metadata(m)) if m.name == METADATA_NAME => return m.metadata,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        BTreeMap::new()
    }

    /// Counts per topic, time range, completeness; reads the whole file once.
    pub fn summary(&self) -> Result<LogSummary> {
        let mut s = LogSummary {
            complete: self.is_complete(),
            metadata: self.metadata(),
            ..LogSummary::default()
        };
        for m in self.raw_messages()? {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    s.stopped_by = Some(e.to_string());
                    break;
                }
            };
            let t = s.topics.entry(m.topic.clone()).or_default();
            t.schema_name.clone_from(&m.schema_name);
            t.message_encoding.clone_from(&m.message_encoding);
            t.messages += 1;
            t.bytes += m.data.len() as u64;
            if m.message_encoding == WIRE_MESSAGE_ENCODING {
                s.wire_messages += 1;
            } else {
                s.other_messages += 1;
            }
            s.time_range_ns = Some(match s.time_range_ns {
                None => (m.log_time_ns, m.log_time_ns),
                Some((a, b)) => (a.min(m.log_time_ns), b.max(m.log_time_ns)),
            });
        }
        Ok(s)
    }
}
