//! The [`Transport`] trait and its backends.
//!
//! A transport moves opaque byte payloads between processes: publish to a
//! [`Topic`], subscribe to a [`Pattern`], declare liveliness tokens and watch them
//! appear and vanish. It knows nothing of messages; [`crate::codec`] does. The API is
//! synchronous (threads, not async) and object-safe, so the runtime holds an
//! `Arc<dyn Transport>` chosen at start-up with [`open`].
//!
//! Guarantees common to every backend (checked by the conformance suite in
//! `tests/conformance.rs`):
//! - messages of one publisher on one topic arrive in publication order, none lost
//!   while publisher and subscriber are connected (publishers block rather than drop
//!   when a subscriber falls behind);
//! - a subscription sees messages published after it became connected; how soon a
//!   new subscription is connected depends on the backend (zenoh: once its
//!   declaration reached the publisher; iceoryx2: at once for an exact topic, after
//!   discovery for a pattern, with a short history covering the gap);
//! - a liveliness watch reports tokens that exist when it starts, then every
//!   appearance and disappearance, including processes killed with SIGKILL (zenoh:
//!   at once when the TCP link drops, at worst within the lease; iceoryx2: within the
//!   liveliness poll interval).
//!
//! Backends, each behind its cargo feature: [`zenoh`] (peer, client or
//! router sessions; across machines), [`iceoryx2`] (shared memory,
//! one host) and [`inproc`] (std channels inside one process, for unit tests).

use std::any::Any;
use std::fmt;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::time::Duration;

use crate::error::{Error, Result};
use crate::topic::{Pattern, Topic};

#[cfg(feature = "iceoryx2")]
pub mod iceoryx2;
#[cfg(feature = "inproc")]
pub mod inproc;
#[cfg(feature = "zenoh")]
pub mod zenoh;

/// One received message: the concrete topic it was published on and its bytes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Delivery {
    /// The topic the publisher used.
    pub topic: String,
    /// The payload, byte for byte as published.
    pub payload: Vec<u8>,
}

/// A liveliness change seen by a [`LivelinessWatch`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LivelinessEvent {
    /// A token with this key exists (reported at start for existing tokens too).
    Appeared(String),
    /// The token with this key is gone: dropped, or its process died.
    Vanished(String),
}

impl LivelinessEvent {
    /// The token key.
    pub fn key(&self) -> &str {
        match self {
            LivelinessEvent::Appeared(k) | LivelinessEvent::Vanished(k) => k,
        }
    }
}

/// Which backend a transport is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Backend {
    /// zenoh sessions.
    Zenoh,
    /// iceoryx2 shared memory.
    Iceoryx2,
    /// In-process channels.
    InProcess,
}

impl Backend {
    /// Lower-case name: "zenoh", "iceoryx2", "in-process".
    pub fn name(self) -> &'static str {
        match self {
            Backend::Zenoh => "zenoh",
            Backend::Iceoryx2 => "iceoryx2",
            Backend::InProcess => "in-process",
        }
    }
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Something a backend keeps alive for as long as a handle lives (a zenoh
/// subscriber, an iceoryx2 receiving thread, ...). Dropping it undeclares.
pub(crate) type Keepalive = Box<dyn Any + Send>;

/// A backend's receiving end that the reader's own thread drives (no thread in
/// between): [`Transport::subscribe_polled`].
pub(crate) trait Pull: Send {
    /// Waits up to `timeout` for the next message; `Ok(None)` on timeout.
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Delivery>>;
    /// The next message if one is queued, without waiting.
    fn try_recv(&self) -> Result<Option<Delivery>>;
}

/// Where a subscription's messages come from.
enum Source {
    /// A queue a backend's thread or callback fills.
    Queue(Receiver<Delivery>),
    /// Read on the reader's thread.
    Pull(Box<dyn Pull>),
}

/// The receiving end of a subscription. Dropping it unsubscribes.
pub struct Subscription {
    pattern: Pattern,
    source: Source,
    _keep: Keepalive,
}

impl Subscription {
    /// Wraps a receiver fed by a backend; `keep` lives as long as the subscription.
    pub(crate) fn new(pattern: Pattern, rx: Receiver<Delivery>, keep: Keepalive) -> Self {
        Subscription {
            pattern,
            source: Source::Queue(rx),
            _keep: keep,
        }
    }

    /// Wraps a source the reader's thread drives.
    pub(crate) fn pulled(pattern: Pattern, pull: Box<dyn Pull>) -> Self {
        Subscription {
            pattern,
            source: Source::Pull(pull),
            _keep: Box::new(()),
        }
    }

    /// The pattern subscribed to.
    pub fn pattern(&self) -> &Pattern {
        &self.pattern
    }

    /// Waits up to `timeout` for the next message; `Ok(None)` on timeout.
    /// [`Error::Closed`] when the backend side is gone.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<Delivery>> {
        let rx = match &self.source {
            Source::Queue(rx) => rx,
            Source::Pull(p) => return p.recv_timeout(timeout),
        };
        match rx.recv_timeout(timeout) {
            Ok(d) => Ok(Some(d)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(Error::Closed),
        }
    }

    /// The next message if one is queued, without waiting.
    pub fn try_recv(&self) -> Result<Option<Delivery>> {
        let rx = match &self.source {
            Source::Queue(rx) => rx,
            Source::Pull(p) => return p.try_recv(),
        };
        match rx.try_recv() {
            Ok(d) => Ok(Some(d)),
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(Error::Closed),
        }
    }
}

impl fmt::Debug for Subscription {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Subscription")
            .field("pattern", &self.pattern)
            .finish_non_exhaustive()
    }
}

/// Subscribes to several patterns through one queue, so a loop can wait on all of
/// them at once (a message on any wakes it): [`Transport::subscribe_many`].
pub fn subscribe_many(transport: &dyn Transport, patterns: &[Pattern]) -> Result<Subscription> {
    transport.subscribe_many(patterns)
}

/// [`Transport::subscribe_many`] for any backend: one subscription per pattern and
/// one thread per pattern forwarding into a shared queue.
pub fn fan_in<T: Transport + ?Sized>(transport: &T, patterns: &[Pattern]) -> Result<Subscription> {
    let first = first_pattern(patterns)?;
    let (tx, rx) = std::sync::mpsc::channel();
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut threads = Vec::with_capacity(patterns.len());
    for p in patterns {
        let sub = transport.subscribe(p)?;
        let tx = tx.clone();
        let stop = stop.clone();
        let handle = std::thread::Builder::new()
            .name("subscribe-many".into())
            .spawn(move || {
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    match sub.recv_timeout(Duration::from_millis(50)) {
                        Ok(Some(d)) => {
                            if tx.send(d).is_err() {
                                return;
                            }
                        }
                        Ok(None) => {}
                        Err(_) => return,
                    }
                }
            })
            .map_err(|e| Error::Thread {
                what: "subscribe_many",
                detail: e.to_string(),
            })?;
        threads.push(handle);
    }
    Ok(Subscription::new(
        first,
        rx,
        Box::new(FanIn { stop, threads }),
    ))
}

/// The pattern a [`Transport::subscribe_many`] subscription is named by: the first;
/// an empty list is an error.
pub(crate) fn first_pattern(patterns: &[Pattern]) -> Result<Pattern> {
    patterns.first().cloned().ok_or(Error::InvalidOption {
        option: "subscribe_many",
        reason: "no pattern given".into(),
    })
}

/// The forwarding threads of [`fan_in`]; stopped and joined on drop.
struct FanIn {
    stop: Arc<std::sync::atomic::AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Drop for FanIn {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// A declared liveliness token; it exists until dropped or until its process dies.
pub struct LivelinessToken {
    key: Topic,
    _keep: Keepalive,
}

impl LivelinessToken {
    pub(crate) fn new(key: Topic, keep: Keepalive) -> Self {
        LivelinessToken { key, _keep: keep }
    }

    /// The token key.
    pub fn key(&self) -> &Topic {
        &self.key
    }
}

impl fmt::Debug for LivelinessToken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LivelinessToken")
            .field("key", &self.key)
            .finish_non_exhaustive()
    }
}

/// Reports liveliness tokens matching a pattern as they appear and vanish.
pub struct LivelinessWatch {
    pattern: Pattern,
    rx: Receiver<LivelinessEvent>,
    _keep: Keepalive,
}

impl LivelinessWatch {
    pub(crate) fn new(pattern: Pattern, rx: Receiver<LivelinessEvent>, keep: Keepalive) -> Self {
        LivelinessWatch {
            pattern,
            rx,
            _keep: keep,
        }
    }

    /// The pattern watched.
    pub fn pattern(&self) -> &Pattern {
        &self.pattern
    }

    /// Waits up to `timeout` for the next change; `Ok(None)` on timeout.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<LivelinessEvent>> {
        match self.rx.recv_timeout(timeout) {
            Ok(e) => Ok(Some(e)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(Error::Closed),
        }
    }

    /// The next change if one is queued, without waiting.
    pub fn try_recv(&self) -> Result<Option<LivelinessEvent>> {
        match self.rx.try_recv() {
            Ok(e) => Ok(Some(e)),
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(Error::Closed),
        }
    }
}

impl fmt::Debug for LivelinessWatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LivelinessWatch")
            .field("pattern", &self.pattern)
            .finish_non_exhaustive()
    }
}

/// A pub/sub bus with liveliness. Object-safe: hold it as `Arc<dyn Transport>`.
///
/// All methods may be called from any thread. Calls block (briefly) and must not be
/// made from inside an async runtime's worker threads: use `spawn_blocking` there.
pub trait Transport: Send + Sync {
    /// Which backend this is.
    fn backend(&self) -> Backend;

    /// Publishes `payload` on `topic`. Blocks while a connected subscriber's queue
    /// is full (nothing is dropped), up to a backend-specific bound.
    fn publish(&self, topic: &Topic, payload: &[u8]) -> Result<()>;

    /// Subscribes to every topic matching `pattern`.
    fn subscribe(&self, pattern: &Pattern) -> Result<Subscription>;

    /// Subscribes to several patterns through one queue, so a loop can wait on all
    /// of them at once. Order is kept per publisher within each pattern, as for a
    /// single subscription; across patterns it is arrival order. A topic matching
    /// several patterns is delivered once per pattern it matches. Backends that can
    /// serve the patterns from one receiver override [`fan_in`], the default.
    fn subscribe_many(&self, patterns: &[Pattern]) -> Result<Subscription> {
        fan_in(self, patterns)
    }

    /// [`Transport::subscribe`] for a reader that only ever asks what has arrived
    /// (`try_recv`) and never waits on it: a backend whose every delivery wakes a
    /// thread (iceoryx2) may then skip the thread and the notifications, and read the
    /// queues when asked. Read it often: where the queues are the backend's own,
    /// publishers wait while one is full. Nothing is dropped either way.
    fn subscribe_polled(&self, pattern: &Pattern) -> Result<Subscription> {
        self.subscribe(pattern)
    }

    /// [`Transport::subscribe`] for a reader that can take its messages up to
    /// `latency` late (a log recorder): a backend whose every delivery wakes a
    /// thread may collect them on that period instead. Nothing is dropped either way.
    fn subscribe_batched(&self, pattern: &Pattern, latency: Duration) -> Result<Subscription> {
        let _ = latency;
        self.subscribe(pattern)
    }

    /// Declares that this process will publish on `topic`, so subscribers can connect
    /// before the first message rather than on it. A backend that discovers topics by
    /// scanning (iceoryx2) would otherwise deliver a topic's first message only after
    /// its subscribers' next scan; the others need nothing and ignore it.
    fn advertise(&self, topic: &Topic) -> Result<()> {
        let _ = topic;
        Ok(())
    }

    /// Declares a liveliness token with key `key` (see [`crate::topic::liveliness`]).
    fn declare_token(&self, key: &Topic) -> Result<LivelinessToken>;

    /// Watches liveliness tokens matching `pattern` (see
    /// [`crate::topic::all_liveliness`]).
    fn watch_liveliness(&self, pattern: &Pattern) -> Result<LivelinessWatch>;
}

/// How to open a transport: the backend and its options.
#[derive(Clone, Debug)]
pub enum TransportConfig {
    /// zenoh session.
    #[cfg(feature = "zenoh")]
    Zenoh(self::zenoh::ZenohOptions),
    /// iceoryx2 node.
    #[cfg(feature = "iceoryx2")]
    Iceoryx2(self::iceoryx2::IceoryxOptions),
    /// Endpoint on an in-process hub; transports opened on clones of one hub see
    /// each other.
    #[cfg(feature = "inproc")]
    InProcess(self::inproc::InProcessHub),
}

/// Opens a transport. Built without any backend feature (as the planning crates use
/// this crate) there is nothing to open.
pub fn open(config: &TransportConfig) -> Result<Arc<dyn Transport>> {
    Ok(match *config {
        #[cfg(feature = "zenoh")]
        TransportConfig::Zenoh(ref o) => Arc::new(self::zenoh::ZenohTransport::open(o)?),
        #[cfg(feature = "iceoryx2")]
        TransportConfig::Iceoryx2(ref o) => Arc::new(self::iceoryx2::IceoryxTransport::open(o)?),
        #[cfg(feature = "inproc")]
        TransportConfig::InProcess(ref hub) => Arc::new(hub.transport()),
    })
}

impl<T: Transport + ?Sized> Transport for Arc<T> {
    fn backend(&self) -> Backend {
        (**self).backend()
    }
    fn publish(&self, topic: &Topic, payload: &[u8]) -> Result<()> {
        (**self).publish(topic, payload)
    }
    fn subscribe(&self, pattern: &Pattern) -> Result<Subscription> {
        (**self).subscribe(pattern)
    }
    fn subscribe_many(&self, patterns: &[Pattern]) -> Result<Subscription> {
        (**self).subscribe_many(patterns)
    }
    fn subscribe_batched(&self, pattern: &Pattern, latency: Duration) -> Result<Subscription> {
        (**self).subscribe_batched(pattern, latency)
    }
    fn subscribe_polled(&self, pattern: &Pattern) -> Result<Subscription> {
        (**self).subscribe_polled(pattern)
    }
    fn advertise(&self, topic: &Topic) -> Result<()> {
        (**self).advertise(topic)
    }
    fn declare_token(&self, key: &Topic) -> Result<LivelinessToken> {
        (**self).declare_token(key)
    }
    fn watch_liveliness(&self, pattern: &Pattern) -> Result<LivelinessWatch> {
        (**self).watch_liveliness(pattern)
    }
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn backend(&self) -> Backend {
        (**self).backend()
    }
    fn publish(&self, topic: &Topic, payload: &[u8]) -> Result<()> {
        (**self).publish(topic, payload)
    }
    fn subscribe(&self, pattern: &Pattern) -> Result<Subscription> {
        (**self).subscribe(pattern)
    }
    fn subscribe_many(&self, patterns: &[Pattern]) -> Result<Subscription> {
        (**self).subscribe_many(patterns)
    }
    fn subscribe_batched(&self, pattern: &Pattern, latency: Duration) -> Result<Subscription> {
        (**self).subscribe_batched(pattern, latency)
    }
    fn subscribe_polled(&self, pattern: &Pattern) -> Result<Subscription> {
        (**self).subscribe_polled(pattern)
    }
    fn advertise(&self, topic: &Topic) -> Result<()> {
        (**self).advertise(topic)
    }
    fn declare_token(&self, key: &Topic) -> Result<LivelinessToken> {
        (**self).declare_token(key)
    }
    fn watch_liveliness(&self, pattern: &Pattern) -> Result<LivelinessWatch> {
        (**self).watch_liveliness(pattern)
    }
}

/// Encodes and publishes messages of one sender on their canonical topics,
/// counting what it sent (`messages_published` of the mission report).
pub struct Outbox {
    transport: Arc<dyn Transport>,
    stamper: crate::msg::Stamper,
    buf: Vec<u8>,
    published: u64,
    key: Option<crate::auth::FleetKey>,
}

impl Outbox {
    /// An outbox for `stamper`'s sender over `transport`.
    pub fn new(transport: Arc<dyn Transport>, stamper: crate::msg::Stamper) -> Self {
        Outbox {
            transport,
            stamper,
            buf: Vec::new(),
            published: 0,
            key: None,
        }
    }

    /// The same outbox, sealing every message with `key` ([`crate::auth`]).
    pub fn with_key(mut self, key: Option<crate::auth::FleetKey>) -> Self {
        self.key = key;
        self
    }

    /// Stamps `body` (sequence number, wall time now), encodes it and publishes it on
    /// [`crate::msg::Envelope::topic`]. Returns the envelope sent.
    pub fn send(
        &mut self,
        sim_time_s: f64,
        body: impl Into<crate::msg::Body>,
    ) -> Result<crate::msg::Envelope> {
        let envelope = self.stamper.stamp(sim_time_s, body);
        self.send_envelope(&envelope)?;
        Ok(envelope)
    }

    /// Publishes an already stamped envelope on its canonical topic.
    pub fn send_envelope(&mut self, envelope: &crate::msg::Envelope) -> Result<()> {
        let topic = envelope.topic()?;
        crate::codec::encode_into(envelope, &mut self.buf)?;
        if let Some(key) = &self.key {
            key.seal(&mut self.buf);
        }
        self.transport.publish(&topic, &self.buf)?;
        self.published += 1;
        Ok(())
    }

    /// Messages published so far.
    pub fn published(&self) -> u64 {
        self.published
    }

    /// The stamper (sender name, next sequence number).
    pub fn stamper(&self) -> &crate::msg::Stamper {
        &self.stamper
    }

    /// The transport.
    pub fn transport(&self) -> &Arc<dyn Transport> {
        &self.transport
    }
}

impl fmt::Debug for Outbox {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Outbox")
            .field("backend", &self.transport.backend())
            .field("sender", &self.stamper.sender())
            .field("published", &self.published)
            .finish()
    }
}
