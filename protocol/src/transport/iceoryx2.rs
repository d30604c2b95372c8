//! iceoryx2 backend: zero-copy shared memory between processes on one host.
//!
//! Mapping onto iceoryx2 (all services of the `ipc_threadsafe` flavour, all under
//! the file prefix of [`IceoryxOptions::prefix`], so fleets and tests are isolated):
//! - a topic is a publish-subscribe service of `[u8]` slices named by the topic
//!   string, plus an event service of the same name that wakes subscribers;
//! - publishing loans a slice of exactly the payload's length from shared memory
//!   (the data segment grows by powers of two past
//!   [`IceoryxOptions::initial_slice_len`]), copies the payload in and sends it: one
//!   copy on each side, none in between;
//! - a pattern subscription runs a thread that opens the services matching the
//!   pattern and waits on all their events in one `WaitSet`; one directory thread
//!   per transport lists the services for all its subscriptions (slow: it reads
//!   every service's files) so that receiving never waits for a listing. New
//!   services are announced on the control event service `agrifleet-control`, so
//!   discovery is immediate (a burst of announcements makes one listing), with a
//!   periodic re-scan as a fallback; every service keeps a short history ([`IceoryxOptions::history`])
//!   that a subscriber joining late receives, which covers what was published
//!   before discovery caught up;
//! - a liveliness token is an iceoryx2 node named by the token key; a watch polls
//!   the node list every [`IceoryxOptions::liveliness_poll`]. A process killed with
//!   SIGKILL leaves its node dead (its monitoring lock is gone): the watch reports it
//!   vanished and removes its stale resources. Opening a transport also cleans up
//!   every dead node of the prefix first, the known trap after `kill -9`.
//!
//! Publishers retry while a subscriber's queue is full (nothing dropped), for at
//! most [`IceoryxOptions::block_timeout`]; past that the sample is discarded for
//! that one subscriber (a frozen process must not stall the fleet). A subscriber
//! attaches to a new publisher port at its next receive (within one 50 ms tick;
//! the port's creation wakes it at once); until then iceoryx2 does not block on
//! it and drops what overflows its queue. Agents and the coordinator advertise
//! their topics at start-up, so no burst goes out on a port that is still new.
//! All processes of one prefix must use the same queue and history sizes.

use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Sender, channel, sync_channel};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ::iceoryx2::node::NodeView;
use ::iceoryx2::port::BackpressureAction;
use ::iceoryx2::port::listener::Listener;
use ::iceoryx2::port::notifier::Notifier;
use ::iceoryx2::port::publisher::Publisher;
use ::iceoryx2::port::subscriber::Subscriber;
use ::iceoryx2::port::update_connections::UpdateConnections;
use ::iceoryx2::prelude::*;
use ::iceoryx2::service::port_factory::event::PortFactory as EventService;
use ::iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubService;
use ::iceoryx2::service::static_config::messaging_pattern::MessagingPattern as StaticPattern;

use super::{
    Backend, Delivery, Keepalive, LivelinessEvent, LivelinessToken, LivelinessWatch, Subscription,
    Transport,
};
use crate::error::{Error, Result};
use crate::topic::{FleetId, Pattern, Topic};

const BACKEND: &str = "iceoryx2";

type Svc = ipc_threadsafe::Service;
type SlicePublisher = Publisher<Svc, [u8], ()>;
type SliceSubscriber = Subscriber<Svc, [u8], ()>;

/// Event service shared by all transports of a prefix.
const CONTROL_SERVICE: &str = "agrifleet-control";
/// Control event: a topic service was created (pattern subscriptions rescan).
const SERVICE_CREATED: EventId = EventId::new(1);
/// Control event: a subscriber connected (publishers deliver their history).
const SUBSCRIBER_JOINED: EventId = EventId::new(2);
/// Control event: wake up and check the stop flags.
const WAKE: EventId = EventId::new(3);
/// The largest event id of every event service (topics notify with id 0). A
/// listener's every `try_wait` visits one counter per id up to it, and iceoryx2's
/// default of 255 made those visits a fifth of a fleet's CPU.
const MAX_EVENT_ID: usize = 3;

/// Tick of the background threads: how often they check their stop flag when
/// nothing else wakes them.
const TICK: Duration = Duration::from_millis(50);

/// How to open an iceoryx2 transport.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IceoryxOptions {
    /// Prefix of every file iceoryx2 creates (in /tmp/iceoryx2 and /dev/shm): the
    /// isolation boundary. 1 to 64 characters of `A-Z a-z 0-9 _ - .`.
    pub prefix: String,
    /// Most publishers per topic (one per transport publishing on it).
    pub max_publishers: usize,
    /// Most subscriptions per topic across all processes.
    pub max_subscribers: usize,
    /// Most nodes (transports, subscriptions, tokens) opening one topic.
    pub max_nodes: usize,
    /// Queue length of one subscriber; the publisher waits when it is full.
    pub subscriber_buffer: usize,
    /// Samples per topic kept for subscribers that connect late.
    pub history: usize,
    /// Initial slice size in bytes; larger payloads grow the segment.
    pub initial_slice_len: usize,
    /// Fallback re-scan period of pattern subscriptions (2 s by default). New
    /// services are announced on the control event, so this only bounds how late a
    /// missed announcement is made up for; each scan reads every service's files, so
    /// a short period costs a fleet much of its CPU (docs/BENCHMARKS.md).
    pub discovery_interval: Duration,
    /// Poll period of liveliness watches: how soon a dead process is seen gone
    /// (500 ms by default; a watch polls every 50 ms at first, while no token
    /// matches and after each change, doubling up to this while nothing changes).
    /// Each poll lists the nodes of the prefix, and iceoryx2 reads every node's
    /// details file (a whole config in TOML) to do it, so a short period costs a
    /// large fleet much of its CPU (docs/BENCHMARKS.md).
    pub liveliness_poll: Duration,
    /// Longest a publisher waits for one full subscriber queue before it drops the
    /// sample for that subscriber.
    pub block_timeout: Duration,
}

impl Default for IceoryxOptions {
    fn default() -> Self {
        IceoryxOptions {
            prefix: "agrifleet_".into(),
            max_publishers: 16,
            max_subscribers: 16,
            max_nodes: 64,
            subscriber_buffer: 16,
            history: 8,
            initial_slice_len: 4096,
            discovery_interval: Duration::from_secs(10),
            liveliness_poll: Duration::from_millis(500),
            block_timeout: Duration::from_secs(10),
        }
    }
}

impl IceoryxOptions {
    /// Options isolating one fleet: prefix `agrifleet_<fleet>_`.
    pub fn for_fleet(fleet: &FleetId) -> Self {
        IceoryxOptions {
            prefix: format!("agrifleet_{}_", fleet.as_str()),
            ..Self::default()
        }
    }

    /// Options with an explicit file prefix (e.g. one per test).
    pub fn with_prefix(prefix: impl Into<String>) -> Self {
        IceoryxOptions {
            prefix: prefix.into(),
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<()> {
        let ok = !self.prefix.is_empty()
            && self.prefix.len() <= 64
            && self
                .prefix
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
            && !self.prefix.starts_with('.');
        if !ok {
            return Err(Error::InvalidOption {
                option: "iceoryx2 prefix",
                reason: format!(
                    "{:?} must be 1 to 64 characters of A-Z a-z 0-9 _ - . not starting with '.'",
                    self.prefix
                ),
            });
        }
        for (name, v) in [
            ("iceoryx2 max_publishers", self.max_publishers),
            ("iceoryx2 max_subscribers", self.max_subscribers),
            ("iceoryx2 max_nodes", self.max_nodes),
            ("iceoryx2 subscriber_buffer", self.subscriber_buffer),
            ("iceoryx2 initial_slice_len", self.initial_slice_len),
        ] {
            if v == 0 {
                return Err(Error::InvalidOption {
                    option: name,
                    reason: "must be at least 1".into(),
                });
            }
        }
        Ok(())
    }

    fn config(&self) -> Result<Config> {
        self.validate()?;
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(self.prefix.as_bytes()).map_err(|e| Error::InvalidOption {
                option: "iceoryx2 prefix",
                reason: format!("{:?}: {e:?}", self.prefix),
            })?;
        Ok(config)
    }
}

fn err(operation: impl Into<String>, e: impl std::fmt::Debug) -> Error {
    Error::transport(BACKEND, operation, format!("{e:?}"))
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn create_node(config: &Config, name: &str) -> Result<Node<Svc>> {
    let node_name = NodeName::new(name).map_err(|e| err(format!("name a node {name:?}"), e))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| err(format!("create node {name:?}"), e))
}

fn service_name(name: &str) -> Result<ServiceName> {
    ServiceName::new(name).map_err(|e| err(format!("name service {name:?}"), e))
}

fn open_pubsub(
    node: &Node<Svc>,
    options: &IceoryxOptions,
    name: &str,
) -> Result<PubSubService<Svc, [u8], ()>> {
    let build = || {
        node.service_builder(&service_name(name)?)
            .publish_subscribe::<[u8]>()
            .max_publishers(options.max_publishers)
            .max_subscribers(options.max_subscribers)
            .max_nodes(options.max_nodes)
            .subscriber_max_buffer_size(options.subscriber_buffer)
            .history_size(options.history)
            .enable_safe_overflow(false)
            .open_or_create()
            .map_err(|e| err(format!("open or create service {name}"), e))
    };
    build().or_else(|first| {
        // Stale state of a killed process can block the open: clean up, retry once.
        let cleaned = node.try_cleanup_dead_nodes();
        if cleaned.cleanups > 0 {
            build()
        } else {
            Err(first)
        }
    })
}

fn open_event(
    node: &Node<Svc>,
    name: &str,
    max_notifiers: usize,
    max_listeners: usize,
    max_nodes: usize,
) -> Result<EventService<Svc>> {
    let build = || {
        node.service_builder(&service_name(name)?)
            .event()
            .max_notifiers(max_notifiers)
            .max_listeners(max_listeners)
            .max_nodes(max_nodes)
            .event_id_max_value(MAX_EVENT_ID)
            .open_or_create()
            .map_err(|e| err(format!("open or create event service {name}"), e))
    };
    build().or_else(|first| {
        let cleaned = node.try_cleanup_dead_nodes();
        if cleaned.cleanups > 0 {
            build()
        } else {
            Err(first)
        }
    })
}

fn open_control(node: &Node<Svc>) -> Result<EventService<Svc>> {
    open_event(node, CONTROL_SERVICE, 512, 512, 512)
}

/// A topic's publishing side inside one transport.
struct TopicPublisher {
    publisher: SlicePublisher,
    notifier: Notifier<Svc>,
    _event: EventService<Svc>,
    _service: PubSubService<Svc, [u8], ()>,
}

struct Inner {
    options: IceoryxOptions,
    config: Config,
    node: Mutex<Node<Svc>>,
    publishers: Mutex<HashMap<String, Arc<TopicPublisher>>>,
    control_notifier: Notifier<Svc>,
    _control: EventService<Svc>,
    /// Lists the services for every pattern subscription of this transport.
    directory: Directory,
    stop: AtomicBool,
}

impl Inner {
    fn publisher(&self, topic: &Topic) -> Result<Arc<TopicPublisher>> {
        let mut map = lock(&self.publishers);
        if let Some(p) = map.get(topic.as_str()) {
            return Ok(p.clone());
        }
        let node = lock(&self.node);
        let o = &self.options;
        let service = open_pubsub(&node, o, topic.as_str())?;
        let event = open_event(
            &node,
            topic.as_str(),
            o.max_publishers + 1,
            o.max_subscribers,
            o.max_nodes,
        )?;
        drop(node);
        let block_timeout = o.block_timeout;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(o.initial_slice_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(move |info: &::iceoryx2::port::BackpressureInfo| {
                if info.elapsed_time < block_timeout {
                    BackpressureAction::Retry
                } else {
                    BackpressureAction::DiscardData
                }
            })
            .create()
            .map_err(|e| err(format!("create a publisher on {topic}"), e))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| err(format!("create a notifier on {topic}"), e))?;
        let p = Arc::new(TopicPublisher {
            publisher,
            notifier,
            _event: event,
            _service: service,
        });
        map.insert(topic.as_str().to_owned(), p.clone());
        drop(map);
        // Pattern subscriptions rescan now rather than at their next period.
        let _ = self
            .control_notifier
            .notify_with_custom_event_id(SERVICE_CREATED);
        Ok(p)
    }

    fn wake_all(&self) {
        let _ = self.control_notifier.notify_with_custom_event_id(WAKE);
    }
}

/// A transport over one iceoryx2 node, which its subscriptions share (plus one node
/// per liveliness token).
pub struct IceoryxTransport {
    inner: Arc<Inner>,
    maintenance: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for IceoryxTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IceoryxTransport")
            .field("prefix", &self.inner.options.prefix)
            .finish_non_exhaustive()
    }
}

impl IceoryxTransport {
    /// Opens a transport: creates its node (cleaning up dead nodes of the prefix
    /// first) and starts its maintenance thread.
    pub fn open(options: &IceoryxOptions) -> Result<Self> {
        let config = options.config()?;
        let node = create_node(&config, "agrifleet-transport")?;
        let cleaned = node.try_cleanup_dead_nodes();
        if cleaned.cleanups > 0 || cleaned.failed_cleanups > 0 {
            tracing::info!(
                prefix = %options.prefix,
                cleaned = cleaned.cleanups,
                failed = cleaned.failed_cleanups,
                "iceoryx2: removed stale resources of dead nodes"
            );
        }
        let control = open_control(&node)?;
        let control_notifier = control
            .notifier_builder()
            .create()
            .map_err(|e| err("create the control notifier", e))?;
        let control_listener = control
            .listener_builder()
            .create()
            .map_err(|e| err("create the control listener", e))?;
        let directory = Directory::start(&config, options.discovery_interval)?;
        let inner = Arc::new(Inner {
            options: options.clone(),
            config,
            node: Mutex::new(node),
            publishers: Mutex::new(HashMap::new()),
            control_notifier,
            _control: control,
            directory,
            stop: AtomicBool::new(false),
        });
        let weak = Arc::downgrade(&inner);
        let maintenance = std::thread::Builder::new()
            .name("iox2-maintenance".into())
            .spawn(move || maintenance_loop(weak, control_listener))
            .map_err(|e| err("start the maintenance thread", e))?;
        Ok(IceoryxTransport {
            inner,
            maintenance: Some(maintenance),
        })
    }

    /// The options it was opened with.
    pub fn options(&self) -> &IceoryxOptions {
        &self.inner.options
    }
}

impl IceoryxTransport {
    /// A subscription thread for `patterns`; `batch` collects samples on a period
    /// instead of waking for each.
    fn subscribe_with(
        &self,
        patterns: &[Pattern],
        batch: Option<Duration>,
    ) -> Result<Subscription> {
        let first = super::first_pattern(patterns)?;
        let patterns = Patterns(patterns.to_vec());
        let (tx, rx) = channel();
        let (ready_tx, ready_rx) = sync_channel::<Result<()>>(1);
        let stop = Arc::new(AtomicBool::new(false));
        let inner = self.inner.clone();
        let thread_patterns = patterns.clone();
        let thread_stop = stop.clone();
        let handle = std::thread::Builder::new()
            .name("iox2-subscription".into())
            .spawn(move || {
                match SubscriptionThread::start(inner, thread_patterns, tx, thread_stop, batch) {
                    Ok(s) => {
                        let _ = ready_tx.send(Ok(()));
                        s.run();
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                    }
                }
            })
            .map_err(|e| err("start a subscription thread", e))?;
        let started = ready_rx.recv().map_err(|_| {
            err(
                format!("subscribe to {patterns}"),
                "the thread died while starting",
            )
        })?;
        let guard = ThreadGuard {
            stop,
            handle: Some(handle),
            inner: self.inner.clone(),
        };
        started?;
        Ok(Subscription::new(first, rx, Box::new(guard)))
    }
}

impl Drop for IceoryxTransport {
    fn drop(&mut self) {
        self.inner.stop.store(true, Ordering::SeqCst);
        self.inner.wake_all();
        if let Some(h) = self.maintenance.take() {
            let _ = h.join();
        }
    }
}

/// How often the maintenance thread removes the resources of dead nodes.
const CLEANUP_PERIOD: Duration = Duration::from_secs(15);

/// Delivers history to late subscribers and cleans up dead nodes.
fn maintenance_loop(inner: std::sync::Weak<Inner>, listener: Listener<Svc>) {
    let mut last_cleanup = Instant::now();
    loop {
        let mut joined = false;
        if listener
            .timed_wait(
                |a| {
                    if a.id == SUBSCRIBER_JOINED {
                        joined = true;
                    }
                },
                TICK,
            )
            .is_err()
        {
            std::thread::sleep(TICK);
        }
        let Some(inner) = inner.upgrade() else { return };
        if inner.stop.load(Ordering::SeqCst) {
            return;
        }
        if joined {
            let publishers: Vec<Arc<TopicPublisher>> =
                lock(&inner.publishers).values().cloned().collect();
            for p in publishers {
                // Connects the newcomer and hands it the history, then wakes it.
                if p.publisher.update_connections().is_ok() {
                    let _ = p.notifier.notify();
                }
            }
        }
        // Liveliness watches clean up the dead nodes they list; this catches those of
        // a transport that watches nothing. Each pass lists every node (see
        // `IceoryxOptions::liveliness_poll` for what that costs).
        if last_cleanup.elapsed() > CLEANUP_PERIOD {
            last_cleanup = Instant::now();
            let cleaned = lock(&inner.node).try_cleanup_dead_nodes();
            if cleaned.cleanups > 0 {
                tracing::info!(
                    cleaned = cleaned.cleanups,
                    "iceoryx2: removed stale resources of dead nodes"
                );
            }
        }
    }
}

/// One topic a subscription thread is connected to.
struct Connected {
    topic: String,
    /// How many of the subscription's patterns the topic matches: each sample is
    /// delivered that many times, as separate subscriptions would.
    copies: usize,
    subscriber: SliceSubscriber,
    /// Wakes the subscription when a sample arrives; none for a batched one.
    listener: Option<Listener<Svc>>,
    _event: EventService<Svc>,
    _service: PubSubService<Svc, [u8], ()>,
}

/// The patterns of one subscription; a topic may match several.
#[derive(Clone, Debug)]
struct Patterns(Vec<Pattern>);

impl Patterns {
    /// How many of the patterns `name` matches.
    fn matches(&self, name: &str) -> usize {
        self.0.iter().filter(|p| p.matches(name)).count()
    }

    /// Whether every pattern names one topic (no listing needed).
    fn all_exact(&self) -> bool {
        self.0.iter().all(Pattern::is_exact)
    }
}

impl std::fmt::Display for Patterns {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, p) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            write!(f, "{p}")?;
        }
        Ok(())
    }
}

struct SubscriptionThread {
    patterns: Patterns,
    options: IceoryxOptions,
    /// The transport: its node opens the services (one node per transport keeps
    /// the node list, which every liveliness poll reads, short).
    inner: Arc<Inner>,
    control_listener: Listener<Svc>,
    control_notifier: Notifier<Svc>,
    _control: EventService<Svc>,
    connected: Vec<Connected>,
    known: HashSet<String>,
    tx: Sender<Delivery>,
    stop: Arc<AtomicBool>,
    /// Collect samples every this often instead of waking for each one.
    batch: Option<Duration>,
}

impl SubscriptionThread {
    fn start(
        inner: Arc<Inner>,
        patterns: Patterns,
        tx: Sender<Delivery>,
        stop: Arc<AtomicBool>,
        batch: Option<Duration>,
    ) -> Result<Self> {
        let control = open_control(&lock(&inner.node))?;
        let control_listener = control
            .listener_builder()
            .create()
            .map_err(|e| err("create a control listener", e))?;
        let control_notifier = control
            .notifier_builder()
            .create()
            .map_err(|e| err("create a control notifier", e))?;
        let mut s = SubscriptionThread {
            patterns,
            options: inner.options.clone(),
            inner,
            control_listener,
            control_notifier,
            _control: control,
            connected: Vec::new(),
            known: HashSet::new(),
            tx,
            stop,
            batch,
        };
        let mut initial: Vec<String> = s
            .patterns
            .0
            .iter()
            .filter_map(|p| p.as_topic().map(|t| t.as_str().to_owned()))
            .collect();
        if !s.patterns.all_exact() {
            initial.extend(s.discover()?);
        }
        for name in initial {
            if !s.known.contains(&name) {
                s.connect(&name)?;
            }
        }
        Ok(s)
    }

    /// Names of pub-sub services matching the pattern not yet connected.
    fn discover(&self) -> Result<Vec<String>> {
        let mut found = Vec::new();
        <Svc as ::iceoryx2::service::Service>::list(&self.inner.config, |details| {
            let name = details.static_details.name().as_str();
            if matches!(
                details.static_details.messaging_pattern(),
                StaticPattern::PublishSubscribe(_)
            ) && self.patterns.matches(name) > 0
                && !self.known.contains(name)
            {
                found.push(name.to_owned());
            }
            CallbackProgression::Continue
        })
        .map_err(|e| err(format!("list services for {}", self.patterns), e))?;
        Ok(found)
    }

    fn connect(&mut self, name: &str) -> Result<()> {
        let o = &self.options;
        let (service, event) = {
            let node = lock(&self.inner.node);
            let service = open_pubsub(&node, o, name)?;
            let event = open_event(
                &node,
                name,
                o.max_publishers + 1,
                o.max_subscribers,
                o.max_nodes,
            )?;
            (service, event)
        };
        let subscriber = service
            .subscriber_builder()
            .buffer_size(o.subscriber_buffer)
            .create()
            .map_err(|e| err(format!("create a subscriber on {name}"), e))?;
        let listener = match self.batch {
            Some(_) => None,
            None => Some(
                event
                    .listener_builder()
                    .create()
                    .map_err(|e| err(format!("create a listener on {name}"), e))?,
            ),
        };
        self.known.insert(name.to_owned());
        self.connected.push(Connected {
            topic: name.to_owned(),
            copies: self.patterns.matches(name).max(1),
            subscriber,
            listener,
            _event: event,
            _service: service,
        });
        // Publishers connect to us and hand over their history.
        let _ = self
            .control_notifier
            .notify_with_custom_event_id(SUBSCRIBER_JOINED);
        Ok(())
    }

    /// Moves every queued sample into the channel; false once the Subscription is gone.
    fn drain(&self) -> bool {
        self.drain_some(|_| true, |_| {})
    }

    /// [`SubscriptionThread::drain`] of the connected topics `which` selects (by
    /// index), calling `got` with the index of each topic that had samples. A
    /// receive on an empty subscriber only reads shared memory (no syscall).
    fn drain_some(&self, which: impl Fn(usize) -> bool, mut got: impl FnMut(usize)) -> bool {
        for (i, c) in self.connected.iter().enumerate() {
            if !which(i) {
                continue;
            }
            loop {
                match c.subscriber.receive() {
                    Ok(Some(sample)) => {
                        got(i);
                        let d = Delivery {
                            topic: c.topic.clone(),
                            payload: sample.payload().to_vec(),
                        };
                        drop(sample);
                        for _ in 1..c.copies {
                            if self.tx.send(d.clone()).is_err() {
                                return false;
                            }
                        }
                        if self.tx.send(d).is_err() {
                            return false;
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        tracing::warn!(topic = %c.topic, error = ?e, "iceoryx2 receive failed");
                        break;
                    }
                }
            }
        }
        true
    }

    fn run(mut self) {
        // Listing the services is slow (it reads every service's static config and
        // node list), so the transport's directory thread lists them and this one
        // keeps receiving meanwhile.
        let discovery = (!self.patterns.all_exact())
            .then(|| self.inner.directory.watch(&self.patterns, &self.known));
        loop {
            let pending = match self.wait_for_new_services(discovery.as_ref()) {
                Ok(Some(p)) => p,
                Ok(None) => return,
                Err(e) => {
                    tracing::error!(patterns = %self.patterns, error = %e, "iceoryx2 subscription stopped");
                    return;
                }
            };
            for name in pending {
                if self.known.contains(&name) {
                    continue;
                }
                if let Err(e) = self.connect(&name) {
                    tracing::warn!(topic = %name, error = %e, "iceoryx2: cannot connect to a matching topic");
                    // Retried at a later scan: the service may still be under construction.
                    if let Some(d) = &discovery {
                        d.forget(&name);
                    }
                }
            }
            if !self.drain() {
                return;
            }
        }
    }

    /// Receives until new matching services appear (returns them) or the
    /// subscription stops (returns `None`).
    ///
    /// A wake-up takes the pending notifications of the listeners the WaitSet
    /// reported and drains their topics. At most every [`SWEEP_PERIOD`], and at
    /// every tick without a wake-up, it sweeps every topic too: an iceoryx2 0.10
    /// listener that receives a notification while `try_wait` runs can be left
    /// marked "notified" with its socket already emptied, and notifiers then skip
    /// the socket write, so the WaitSet would not see that listener again. A sweep
    /// receives from every topic (shared memory only) and takes the notifications
    /// (`try_wait` until it reports nothing, which clears the mark) only of the
    /// listeners whose topic held samples the WaitSet did not report. Taking every
    /// listener's notifications at each sweep cost several syscalls per listener,
    /// and with one or two messages per tick nearly every wake-up was a sweep.
    fn wait_for_new_services(&self, discovery: Option<&Discovery>) -> Result<Option<Vec<String>>> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| err("create a waitset", e))?;
        let control_guard = waitset
            .attach_notification(&self.control_listener)
            .map_err(|e| err("attach the control listener", e))?;
        let control_id = WaitSetAttachmentId::from_guard(&control_guard);
        let mut guards = Vec::new();
        let mut index: HashMap<WaitSetAttachmentId<Svc>, usize> = HashMap::new();
        for (i, c) in self.connected.iter().enumerate() {
            if let Some(l) = &c.listener {
                let g = waitset
                    .attach_notification(l)
                    .map_err(|e| err("attach a topic listener", e))?;
                index.insert(WaitSetAttachmentId::from_guard(&g), i);
                guards.push(g);
            }
        }
        // A batched subscription wakes only on its period (and the control events)
        // and then drains every topic.
        let period = self.batch.unwrap_or(TICK);
        let mut timeout = period;
        let mut last_sweep = Instant::now();
        let mut fired = vec![false; self.connected.len()];
        loop {
            if self.stop.load(Ordering::SeqCst) {
                return Ok(None);
            }
            fired.fill(false);
            let mut woken = false;
            let mut control = false;
            waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        woken = true;
                        if id == control_id {
                            control = true;
                        } else if let Some(&i) = index.get(&id) {
                            fired[i] = true;
                        }
                        CallbackProgression::Continue
                    },
                    timeout,
                )
                .map_err(|e| err("wait for samples", e))?;
            let sweep = !woken
                || timeout.is_zero()
                || self.batch.is_some()
                || last_sweep.elapsed() >= SWEEP_PERIOD;
            if sweep {
                last_sweep = Instant::now();
            }
            let mut rescan = false;
            let mut settled = true;
            if control || sweep {
                settled &= take_notifications(&self.control_listener, |id| {
                    if id == SERVICE_CREATED {
                        rescan = true;
                    }
                });
            }
            for (i, c) in self.connected.iter().enumerate() {
                if let Some(l) = &c.listener
                    && fired[i]
                {
                    settled &= take_notifications(l, |_| {});
                }
            }
            // Samples are sent before their notification: those of every reported
            // topic are queued. A sweep drains every topic, and a topic that held
            // samples the WaitSet did not report may have its listener marked.
            let mut unreported = vec![false; self.connected.len()];
            if !self.drain_some(|i| sweep || fired[i], |i| unreported[i] |= !fired[i]) {
                return Ok(None);
            }
            for (i, c) in self.connected.iter().enumerate() {
                if let Some(l) = &c.listener
                    && unreported[i]
                {
                    settled &= take_notifications(l, |_| {});
                }
            }
            // A listener still busy may hold the stale mark: look again at once.
            timeout = if settled { period } else { Duration::ZERO };
            if let Some(d) = discovery {
                if rescan {
                    d.rescan_now();
                }
                let new = d.take_found();
                if !new.is_empty() {
                    return Ok(Some(new));
                }
            }
        }
    }
}

/// A subscription read only on request ([`Transport::subscribe_polled`]).
struct Polled {
    /// Its topics, connected without listeners; never run as a thread.
    sub: SubscriptionThread,
    discovery: Option<Discovery>,
    /// What the last reads drained and the reader has not taken yet.
    rx: std::sync::mpsc::Receiver<Delivery>,
    /// When the control events were last looked at.
    last_control: Instant,
}

impl Polled {
    /// Connects the topics discovery found and drains every queue. Every
    /// [`TICK`] it also looks at the control events, so a new matching topic is
    /// listed at once rather than at the directory's next periodic scan.
    fn poll(&mut self) {
        if self.last_control.elapsed() >= TICK {
            self.last_control = Instant::now();
            let mut rescan = false;
            take_notifications(&self.sub.control_listener, |id| {
                rescan |= id == SERVICE_CREATED;
            });
            if rescan && let Some(d) = &self.discovery {
                d.rescan_now();
            }
        }
        if let Some(d) = &self.discovery {
            for name in d.take_found() {
                if self.sub.known.contains(&name) {
                    continue;
                }
                if let Err(e) = self.sub.connect(&name) {
                    tracing::warn!(topic = %name, error = %e, "iceoryx2: cannot connect to a matching topic");
                    d.forget(&name);
                }
            }
        }
        self.sub.drain();
    }
}

/// How long a wait on a polled subscription sleeps between reads.
const POLL_SLEEP: Duration = Duration::from_millis(1);

impl super::Pull for Mutex<Polled> {
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Delivery>> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(d) = self.try_recv()? {
                return Ok(Some(d));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            std::thread::sleep((deadline - now).min(POLL_SLEEP));
        }
    }

    fn try_recv(&self) -> Result<Option<Delivery>> {
        let mut p = lock(self);
        if let Ok(d) = p.rx.try_recv() {
            return Ok(Some(d));
        }
        p.poll();
        Ok(p.rx.try_recv().ok())
    }
}

/// Longest a subscription goes between sweeps of all its listeners while woken up
/// (see `SubscriptionThread::wait_for_new_services`): how late a sample may be
/// seen when iceoryx2 leaves its listener marked.
const SWEEP_PERIOD: Duration = Duration::from_millis(2);

/// Most `try_wait` calls per listener and wake-up before the wait loop looks again.
const MAX_TRY_WAITS: usize = 8;

/// Takes the pending notifications of `listener`, calling `on_event` with each
/// event id, until a `try_wait` finds none; false if it gave up before that.
fn take_notifications(listener: &Listener<Svc>, mut on_event: impl FnMut(EventId)) -> bool {
    for _ in 0..MAX_TRY_WAITS {
        match listener.try_wait(|a| on_event(a.id)) {
            Ok(0) => return true,
            Ok(_) => {}
            Err(e) => {
                tracing::warn!(error = ?e, "iceoryx2: cannot take notifications");
                return true;
            }
        }
    }
    false
}

/// After a request to rescan, how long the directory waits for more requests
/// before it lists: a fleet starting up creates dozens of services within a
/// second, and each listing reads every service's static config.
const RESCAN_DEBOUNCE: Duration = Duration::from_millis(25);

/// One thread per transport that lists the services (slow: it reads every
/// service's static config) and reports the new ones matching each pattern
/// subscription of the transport: one listing serves them all.
struct Directory {
    shared: Arc<DirectoryShared>,
    handle: Option<JoinHandle<()>>,
}

/// What one pattern subscription asked the directory for.
struct Watcher {
    patterns: Patterns,
    /// Names reported or connected already.
    known: HashSet<String>,
    /// Names found and not yet taken by the subscription thread.
    found: Vec<String>,
}

#[derive(Default)]
struct DirectoryState {
    watchers: HashMap<u64, Watcher>,
    next_id: u64,
    rescan: bool,
    stop: bool,
}

struct DirectoryShared {
    state: Mutex<DirectoryState>,
    wake: std::sync::Condvar,
}

impl Directory {
    fn start(config: &Config, interval: Duration) -> Result<Self> {
        let shared = Arc::new(DirectoryShared {
            state: Mutex::new(DirectoryState::default()),
            wake: std::sync::Condvar::new(),
        });
        let thread_shared = shared.clone();
        let config = config.clone();
        let handle = std::thread::Builder::new()
            .name("iox2-discovery".into())
            .spawn(move || directory_loop(&config, interval, &thread_shared))
            .map_err(|e| err("start the discovery thread", e))?;
        Ok(Directory {
            shared,
            handle: Some(handle),
        })
    }

    /// Registers a pattern subscription that already knows `known`.
    fn watch(&self, patterns: &Patterns, known: &HashSet<String>) -> Discovery {
        let mut state = lock(&self.shared.state);
        let id = state.next_id;
        state.next_id += 1;
        state.watchers.insert(
            id,
            Watcher {
                patterns: patterns.clone(),
                known: known.clone(),
                found: Vec::new(),
            },
        );
        Discovery {
            shared: self.shared.clone(),
            id,
        }
    }
}

impl Drop for Directory {
    fn drop(&mut self) {
        lock(&self.shared.state).stop = true;
        self.shared.wake.notify_one();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// A pattern subscription's registration with its transport's [`Directory`].
struct Discovery {
    shared: Arc<DirectoryShared>,
    id: u64,
}

impl Discovery {
    fn rescan_now(&self) {
        lock(&self.shared.state).rescan = true;
        self.shared.wake.notify_one();
    }

    fn take_found(&self) -> Vec<String> {
        lock(&self.shared.state)
            .watchers
            .get_mut(&self.id)
            .map(|w| std::mem::take(&mut w.found))
            .unwrap_or_default()
    }

    /// Makes a later scan report `name` again.
    fn forget(&self, name: &str) {
        if let Some(w) = lock(&self.shared.state).watchers.get_mut(&self.id) {
            w.known.remove(name);
        }
    }
}

impl Drop for Discovery {
    fn drop(&mut self) {
        lock(&self.shared.state).watchers.remove(&self.id);
    }
}

/// Lists the services every `interval` while some subscription watches, or
/// sooner (after [`RESCAN_DEBOUNCE`]) when asked to.
fn directory_loop(config: &Config, interval: Duration, shared: &DirectoryShared) {
    loop {
        {
            let mut state = lock(&shared.state);
            let deadline = Instant::now() + interval;
            while !state.stop && !state.rescan {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    break;
                }
                state = shared
                    .wake
                    .wait_timeout(state, left)
                    .map(|(g, _)| g)
                    .unwrap_or_else(|p| p.into_inner().0);
            }
            if state.stop {
                return;
            }
            if state.rescan {
                // Let a burst of creations settle: one listing for all of them.
                drop(state);
                std::thread::sleep(RESCAN_DEBOUNCE);
                state = lock(&shared.state);
            }
            state.rescan = false;
            if state.watchers.is_empty() {
                continue;
            }
        }
        let mut names = Vec::new();
        let listed = <Svc as ::iceoryx2::service::Service>::list(config, |details| {
            if matches!(
                details.static_details.messaging_pattern(),
                StaticPattern::PublishSubscribe(_)
            ) {
                names.push(details.static_details.name().as_str().to_owned());
            }
            CallbackProgression::Continue
        });
        if let Err(e) = listed {
            tracing::warn!(error = ?e, "iceoryx2: cannot list services");
            continue;
        }
        let mut state = lock(&shared.state);
        for w in state.watchers.values_mut() {
            for name in &names {
                if w.patterns.matches(name) > 0 && w.known.insert(name.clone()) {
                    w.found.push(name.clone());
                }
            }
        }
    }
}

/// Stops a subscription thread (or a liveliness watch) when dropped.
struct ThreadGuard {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
    inner: Arc<Inner>,
}

impl Drop for ThreadGuard {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        self.inner.wake_all();
        if let Some(h) = self.handle.take()
            && h.thread().id() != std::thread::current().id()
        {
            let _ = h.join();
        }
    }
}

/// The liveliness watch loop: diff the node list every poll.
fn watch_loop(
    config: Config,
    pattern: Pattern,
    poll: Duration,
    mut alive: HashMap<String, HashSet<UniqueNodeIdKey>>,
    tx: Sender<LivelinessEvent>,
    stop: Arc<AtomicBool>,
) {
    // Fast while tokens come and go (a fleet starting up), backing off to `poll`.
    let mut wait = FAST_LIVELINESS_POLL.min(poll);
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(wait);
        let now = match token_nodes(&config, &pattern) {
            Ok(n) => n,
            Err(e) => {
                tracing::warn!(error = %e, "iceoryx2: cannot list nodes");
                continue;
            }
        };
        for key in now.keys() {
            if !alive.contains_key(key) && tx.send(LivelinessEvent::Appeared(key.clone())).is_err()
            {
                return;
            }
        }
        for key in alive.keys() {
            if !now.contains_key(key) && tx.send(LivelinessEvent::Vanished(key.clone())).is_err() {
                return;
            }
        }
        // Fast too while nothing matches: a process waiting for another to appear
        // (an agent for its coordinator) should not wait a long poll for it.
        let settled = !now.is_empty()
            && now.len() == alive.len()
            && now.keys().all(|k| alive.contains_key(k));
        wait = if settled {
            (wait * 2).min(poll)
        } else {
            FAST_LIVELINESS_POLL.min(poll)
        };
        alive = now;
    }
}

/// First poll period of a liveliness watch, and again after each change.
const FAST_LIVELINESS_POLL: Duration = Duration::from_millis(50);

type UniqueNodeIdKey = ::iceoryx2::identifiers::UniqueNodeId;

/// Alive token nodes matching `pattern`, by key; dead nodes found on the way get
/// their stale resources removed.
fn token_nodes(
    config: &Config,
    pattern: &Pattern,
) -> Result<HashMap<String, HashSet<UniqueNodeIdKey>>> {
    let mut alive: HashMap<String, HashSet<UniqueNodeIdKey>> = HashMap::new();
    let mut dead = Vec::new();
    Node::<Svc>::list(config, |state| {
        match state {
            NodeState::Alive(view) => {
                if let Some(details) = view.details() {
                    let name = details.name().as_str();
                    if pattern.matches(name) && Topic::parse(name).is_ok() {
                        alive.entry(name.to_owned()).or_default().insert(*view.id());
                    }
                }
            }
            NodeState::Dead(view) => dead.push(view),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| err("list nodes", e))?;
    for view in dead {
        let name = view
            .details()
            .as_ref()
            .map(|d| d.name().as_str().to_owned())
            .unwrap_or_default();
        match view.try_remove_stale_resources() {
            Ok(()) => {
                tracing::info!(node = %name, "iceoryx2: removed stale resources of a dead node")
            }
            Err(e) => {
                tracing::debug!(node = %name, error = ?e, "iceoryx2: dead node cleanup deferred")
            }
        }
    }
    Ok(alive)
}

impl Transport for IceoryxTransport {
    fn backend(&self) -> Backend {
        Backend::Iceoryx2
    }

    fn publish(&self, topic: &Topic, payload: &[u8]) -> Result<()> {
        let p = self.inner.publisher(topic)?;
        let sample = p
            .publisher
            .loan_slice_uninit(payload.len())
            .map_err(|e| err(format!("loan {} bytes on {topic}", payload.len()), e))?;
        let sample = sample.write_from_slice(payload);
        sample
            .send()
            .map_err(|e| err(format!("send on {topic}"), e))?;
        p.notifier
            .notify()
            .map_err(|e| err(format!("notify subscribers of {topic}"), e))?;
        Ok(())
    }

    fn advertise(&self, topic: &Topic) -> Result<()> {
        self.inner.publisher(topic).map(|_| ())
    }

    fn subscribe(&self, pattern: &Pattern) -> Result<Subscription> {
        self.subscribe_many(std::slice::from_ref(pattern))
    }

    /// One subscription thread (and one `WaitSet`) for all the patterns.
    fn subscribe_many(&self, patterns: &[Pattern]) -> Result<Subscription> {
        self.subscribe_with(patterns, None)
    }

    /// Without listeners: publishers do not notify it, and its thread wakes every
    /// `latency` to collect what its queues hold. A recorder woken by every message
    /// wakes twice per message (its thread, then the reader), when the fleet's own
    /// receivers need the cores most.
    fn subscribe_batched(&self, pattern: &Pattern, latency: Duration) -> Result<Subscription> {
        self.subscribe_with(std::slice::from_ref(pattern), Some(latency))
    }

    /// No thread and no listeners: publishing never notifies it, and each read
    /// drains its queues (shared memory) on the reader's thread.
    fn subscribe_polled(&self, pattern: &Pattern) -> Result<Subscription> {
        let first = super::first_pattern(std::slice::from_ref(pattern))?;
        let patterns = Patterns(vec![pattern.clone()]);
        let (tx, rx) = channel();
        let sub = SubscriptionThread::start(
            self.inner.clone(),
            patterns.clone(),
            tx,
            Arc::new(AtomicBool::new(false)),
            Some(Duration::ZERO),
        )?;
        let discovery =
            (!patterns.all_exact()).then(|| self.inner.directory.watch(&patterns, &sub.known));
        let polled = Polled {
            sub,
            discovery,
            rx,
            last_control: Instant::now(),
        };
        Ok(Subscription::pulled(first, Box::new(Mutex::new(polled))))
    }

    fn declare_token(&self, key: &Topic) -> Result<LivelinessToken> {
        let node = create_node(&self.inner.config, key.as_str())?;
        let keep: Keepalive = Box::new(node);
        Ok(LivelinessToken::new(key.clone(), keep))
    }

    fn watch_liveliness(&self, pattern: &Pattern) -> Result<LivelinessWatch> {
        let (tx, rx) = channel();
        let initial = token_nodes(&self.inner.config, pattern)?;
        let mut keys: Vec<&String> = initial.keys().collect();
        keys.sort();
        for key in keys {
            let _ = tx.send(LivelinessEvent::Appeared(key.clone()));
        }
        let stop = Arc::new(AtomicBool::new(false));
        let config = self.inner.config.clone();
        let thread_pattern = pattern.clone();
        let poll = self.inner.options.liveliness_poll;
        let thread_stop = stop.clone();
        let handle = std::thread::Builder::new()
            .name("iox2-liveliness".into())
            .spawn(move || watch_loop(config, thread_pattern, poll, initial, tx, thread_stop))
            .map_err(|e| err("start a liveliness thread", e))?;
        let guard = ThreadGuard {
            stop,
            handle: Some(handle),
            inner: self.inner.clone(),
        };
        Ok(LivelinessWatch::new(pattern.clone(), rx, Box::new(guard)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_validated() {
        assert!(IceoryxOptions::with_prefix("t_1-a.b").validate().is_ok());
        for bad in ["", ".hidden", "a/b", "sp ace", &"x".repeat(65)] {
            assert!(
                IceoryxOptions::with_prefix(bad).validate().is_err(),
                "{bad}"
            );
        }
        let fleet = FleetId::new("north").expect("valid");
        assert_eq!(IceoryxOptions::for_fleet(&fleet).prefix, "agrifleet_north_");
    }
}
