//! [`LiveView`]: the log's Foxglove channels served live over Foxglove's WebSocket
//! protocol (the `foxglove` crate's server), so Foxglove shows the fleet while it
//! flies: open a connection to `ws://ADDR` in the app.
//!
//! The recorder feeds it ([`super::Recorder::spawn_with_sink`]) with the same
//! messages it writes, at the same log times. A client that subscribes mid-flight
//! first gets the current state of each channel: the latest field grid and poses,
//! and the latest message of every route, flown-path piece and obstacle entity
//! (at most [`MAX_LATCHED`] per channel), then every new message. A slow client
//! loses its oldest queued messages (the crate's backlog), never stalls the
//! recorder.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use ::foxglove::websocket::{ChannelView, Client, ServerListener};
use ::foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};

use super::FoxgloveSink;
use super::foxglove::{self as fox, FoxgloveMessage};
use crate::error::{Error, Result};

/// Where `--live` serves when given no address: Foxglove's default connection.
pub const DEFAULT_LIVE_ADDR: &str = "127.0.0.1:8765";

/// Entities kept per channel for clients that join late.
pub const MAX_LATCHED: usize = 4096;

/// The latest message of one entity (or of the whole channel).
struct Latched {
    order: u64,
    time_ns: u64,
    bytes: Vec<u8>,
}

#[derive(Default)]
struct Latch {
    next: u64,
    by_topic: HashMap<&'static str, HashMap<String, Latched>>,
}

struct Shared {
    channels: HashMap<&'static str, Arc<RawChannel>>,
    latch: Mutex<Latch>,
}

/// The key a message replaces: its entity ids for scene updates, nothing (the whole
/// channel) for grids and poses.
fn entity_key(m: &FoxgloveMessage) -> String {
    match m.json.get("entities").and_then(|e| e.as_array()) {
        Some(entities) => entities
            .iter()
            .filter_map(|e| e.get("id").and_then(|i| i.as_str()))
            .collect::<Vec<_>>()
            .join(","),
        None => String::new(),
    }
}

impl Shared {
    fn remember(&self, m: &FoxgloveMessage, time_ns: u64, bytes: &[u8]) {
        let mut latch = self.latch.lock().unwrap_or_else(|p| p.into_inner());
        let order = latch.next;
        latch.next += 1;
        let entries = latch.by_topic.entry(m.topic).or_default();
        entries.insert(
            entity_key(m),
            Latched {
                order,
                time_ns,
                bytes: bytes.to_vec(),
            },
        );
        if entries.len() > MAX_LATCHED
            && let Some(oldest) = entries
                .iter()
                .min_by_key(|(_, l)| l.order)
                .map(|(k, _)| k.clone())
        {
            entries.remove(&oldest);
        }
    }

    /// Sends the channel's current state to one client, oldest first.
    fn replay_to(&self, topic: &str, client: &Client) {
        let Some(channel) = self.channels.get(topic) else {
            return;
        };
        let Some(sink) = client.sink_id() else {
            return;
        };
        let latch = self.latch.lock().unwrap_or_else(|p| p.into_inner());
        let Some(entries) = latch.by_topic.get(topic) else {
            return;
        };
        let mut state: Vec<&Latched> = entries.values().collect();
        state.sort_by_key(|l| l.order);
        for l in state {
            channel.log_with_meta_to_sink(
                &l.bytes,
                PartialMetadata::with_log_time(l.time_ns),
                Some(sink),
            );
        }
    }
}

struct Listener(Arc<Shared>);

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        self.0.replay_to(channel.topic(), &client);
    }
}

/// A Foxglove WebSocket server showing a fleet's Foxglove channels live. Dropping it
/// stops the server.
pub struct LiveView {
    /// The channels' context: they close when it is dropped.
    _context: Arc<Context>,
    shared: Arc<Shared>,
    addr: SocketAddr,
    server: Option<WebSocketServerHandle>,
}

impl std::fmt::Debug for LiveView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveView")
            .field("addr", &self.addr)
            .finish()
    }
}

impl LiveView {
    /// Starts serving on `addr` (port 0 picks a free port; see [`LiveView::addr`]),
    /// with every Foxglove channel of the log advertised from the start.
    ///
    /// Must not be called from inside a tokio runtime: the server runs on its own.
    pub fn start(addr: SocketAddr) -> Result<LiveView> {
        let failed = |detail: String| Error::Live {
            addr: addr.to_string(),
            detail,
        };
        let context = Context::new();
        let mut channels = HashMap::new();
        for (topic, schema) in fox::CHANNELS {
            let channel = ChannelBuilder::new(topic)
                .context(&context)
                .message_encoding(fox::MESSAGE_ENCODING)
                .schema(Schema::new(
                    schema.name,
                    fox::SCHEMA_ENCODING,
                    schema.text.as_bytes(),
                ))
                .build_raw()
                .map_err(|e| failed(e.to_string()))?;
            channels.insert(topic, channel);
        }
        let shared = Arc::new(Shared {
            channels,
            latch: Mutex::new(Latch::default()),
        });
        let server = WebSocketServer::new()
            .name("agrifleet")
            .context(&context)
            .bind(addr.ip().to_string(), addr.port())
            .listener(Arc::new(Listener(shared.clone())))
            .start_blocking()
            .map_err(|e| failed(e.to_string()))?;
        let addr = SocketAddr::new(addr.ip(), server.port());
        Ok(LiveView {
            _context: context,
            shared,
            addr,
            server: Some(server),
        })
    }

    /// The address it serves on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

impl FoxgloveSink for LiveView {
    fn log(&self, message: &FoxgloveMessage, time_ns: u64) {
        let Some(channel) = self.shared.channels.get(message.topic) else {
            return;
        };
        let Ok(bytes) = serde_json::to_vec(&message.json) else {
            return;
        };
        self.shared.remember(message, time_ns, &bytes);
        channel.log_with_meta(&bytes, PartialMetadata::with_log_time(time_ns));
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            // Closes every client; the server's tasks end on their own.
            server.stop().detach_all();
        }
    }
}
