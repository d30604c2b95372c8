//! The agent process's loop: one [`AgentNode`] fed from a [`Transport`] and driven by
//! the coordinator's lock-step clock (docs/RUNTIME.md). It owns what the node does
//! not: the bus, the agent's own log, the wall clock (hello period, timeouts, the
//! failsafe's hold and the pace of the way home) and the coordinator's liveliness.

use crate::node::{AgentNode, NodeError, Wire};
pub use crate::node::{AgentRunSummary, Failsafe, IDSTAR_PLANNER};
use protocol::auth::FleetKey;
use protocol::log::{LogOptions, LogWriter};
use protocol::msg::{Envelope, UavId};
use protocol::topic::{self, FleetId, sender};
use protocol::transport::{LivelinessEvent, LivelinessWatch, Subscription, Transport};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

/// How an agent process runs.
#[derive(Clone, Debug)]
pub struct AgentRunConfig {
    /// The scenario (the agent simulates its true world).
    pub scenario: scenarios::Scenario,
    /// The UAV this agent flies, `0..fleet.count`.
    pub uav: UavId,
    /// Fleet id (topic prefix).
    pub fleet: FleetId,
    /// Flight simulation sub-step, seconds. Default 0.05.
    pub sub_step_s: f64,
    /// Longest wait for the coordinator to appear or for a barrier to fill. Default 60 s.
    pub wait_timeout: Duration,
    /// How often the agent says hello until the coordinator answers. Default 0.5 s.
    pub hello_period: Duration,
    /// How long the agent holds once the coordinator is lost mid-mission before it
    /// flies back to its start and lands (docs/RUNTIME.md). Default 10 s.
    pub failsafe: Duration,
    /// The agent's own flight log: every message it publishes, as MCAP. It outlives
    /// the coordinator's log, so it shows the failsafe (`agrifleet inspect`).
    pub log: Option<std::path::PathBuf>,
    /// The fleet key, when the fleet seals its messages ([`protocol::auth`]): every
    /// message sent is sealed and every one received must be. Default none.
    pub key: Option<FleetKey>,
    /// Messages this process published before the run, counted in its totals (the
    /// hellos with which an agent started without the scenario asked for it).
    /// Default 0.
    pub published_before: u64,
}

impl AgentRunConfig {
    /// Defaults for `uav` of `scenario` in `fleet`.
    pub fn new(scenario: scenarios::Scenario, uav: UavId, fleet: FleetId) -> Self {
        Self {
            scenario,
            uav,
            fleet,
            sub_step_s: 0.05,
            wait_timeout: Duration::from_secs(60),
            hello_period: Duration::from_millis(500),
            failsafe: Duration::from_secs(10),
            log: None,
            key: None,
            published_before: 0,
        }
    }
}

/// What stops an agent process.
#[derive(Debug, Error)]
pub enum RunError {
    /// The bus failed.
    #[error("transport: {0}")]
    Transport(#[from] protocol::Error),
    /// The agent failed: its configuration, plan or UAV id, or publishing what it did.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// Nothing arrived in time.
    #[error("timed out after {0:?} waiting for {1}")]
    Timeout(Duration, String),
    /// The coordinator's liveliness token vanished mid-mission.
    #[error("the coordinator vanished at sim time {0:.2} s")]
    CoordinatorLost(f64),
    /// The mission was under way without this UAV when the agent started (it was
    /// restarted, or started late), and the coordinator did not re-admit it within
    /// the wait timeout.
    #[error(
        "the mission is under way without uav-{0} (at tick {1}) and the coordinator did not re-admit it within {2:?}"
    )]
    Late(UavId, u64, Duration),
    /// Asked to stop (signal).
    #[error("stopped")]
    Stopped,
}

/// How often the agent's own log is flushed: a crash loses at most this much of it.
const LOG_FLUSH: Duration = Duration::from_secs(1);

/// The agent's messages go to the bus, and to its own log when it keeps one.
struct Bus {
    transport: Arc<dyn Transport>,
    buf: Vec<u8>,
    log: Option<(LogWriter, Instant)>,
    key: Option<FleetKey>,
}

impl Wire for Bus {
    fn publish(&mut self, env: &Envelope) -> Result<(), protocol::Error> {
        let topic = env.topic()?;
        protocol::codec::encode_into(env, &mut self.buf)?;
        if let Some(key) = &self.key {
            key.seal(&mut self.buf);
        }
        self.transport.publish(&topic, &self.buf)?;
        if let Some((log, flushed)) = self.log.as_mut() {
            log.write_wire(topic.as_str(), &self.buf)?;
            if flushed.elapsed() >= LOG_FLUSH {
                log.flush()?;
                *flushed = Instant::now();
            }
        }
        Ok(())
    }
}

/// Everything an agent listens to, through one queue so any message wakes it, and
/// peers' telemetry, which wakes nobody: it is read only to learn which peers have
/// finished a tick (their positions come with the clock).
struct Inputs {
    all: Subscription,
    peers: Subscription,
}

impl Inputs {
    /// Hands everything available to the node; waits up to `wait` for the first.
    fn pump(&self, node: &mut AgentNode, wait: Duration) -> Result<(), RunError> {
        if let Some(d) = self.all.recv_timeout(wait)? {
            node.accept(&d.topic, &d.payload);
        }
        while let Some(d) = self.all.try_recv()? {
            node.accept(&d.topic, &d.payload);
        }
        Ok(())
    }

    /// Hands peers' telemetry that came in to the node (it is needed only to decide
    /// how to apply a report early, and to keep its queues drained).
    fn read_peers(&self, node: &mut AgentNode) -> Result<(), RunError> {
        while let Some(d) = self.peers.try_recv()? {
            node.accept(&d.topic, &d.payload);
        }
        Ok(())
    }

    /// [`AgentNode::apply_early`], with peers' tick ends read first when a report
    /// waits.
    fn apply_early(&self, node: &mut AgentNode, bus: &mut Bus) -> Result<(), RunError> {
        if node.reports_waiting() {
            self.read_peers(node)?;
        }
        node.apply_early(bus)?;
        node.answer_repeats(bus)?;
        Ok(())
    }
}

/// The coordinator's liveliness as the loop follows it: when it was lost.
/// Longest an agent waits after its last message for the coordinator to take it
/// and leave.
const FAREWELL_LINGER: Duration = Duration::from_secs(2);

struct Coordinator {
    watch: LivelinessWatch,
    lost_at: Option<Instant>,
    /// Since when the agent, given up by a coordinator that flies on, asks to be
    /// re-admitted: the failsafe runs from then too.
    asking_since: Option<Instant>,
    /// Since when the mission has been under way without this agent, which has
    /// flown nothing (restarted, or started late).
    late_since: Option<Instant>,
}

impl Coordinator {
    /// Hands liveliness changes to the node: lost before the mission has started
    /// ends the agent, lost after it holds it ([`AgentNode::coordinator_lost`]).
    fn follow(&mut self, node: &mut AgentNode, bus: &mut Bus) -> Result<(), RunError> {
        while let Some(ev) = self.watch.try_recv()? {
            match ev {
                LivelinessEvent::Vanished(_) if !node.mission_started() => {
                    return Err(RunError::CoordinatorLost(node.sim_s()));
                }
                LivelinessEvent::Vanished(_) => {
                    if node.coordinator_lost(bus)? {
                        self.lost_at = Some(Instant::now());
                    }
                }
                LivelinessEvent::Appeared(_) => {
                    if node.coordinator_back(bus)? {
                        self.lost_at = None;
                    }
                }
            }
        }
        Ok(())
    }

    /// Waits, at most `limit`, for the coordinator to leave: it does once it has
    /// every agent's last message, so an agent that exits only then loses nothing
    /// its link still held (a QUIC connection drops unsent data when closed).
    fn wait_gone(&mut self, limit: Duration) {
        let deadline = Instant::now() + limit;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.watch.recv_timeout(left) {
                Ok(Some(LivelinessEvent::Vanished(_))) | Err(_) => return,
                Ok(_) => {}
            }
        }
    }

    /// Whether the agent has held for `failsafe` without the coordinator, or without
    /// being re-admitted.
    fn failsafe_due(&self, failsafe: Duration) -> bool {
        self.lost_at.is_some_and(|t| t.elapsed() >= failsafe)
            || self.asking_since.is_some_and(|t| t.elapsed() >= failsafe)
    }

    /// Follows the coordinator and whether it flies with this UAV; `true` when the
    /// failsafe takes the UAV home. A UAV given up holds and asks to be re-admitted;
    /// one the mission goes on without since it started waits (saying hello) up to
    /// the wait timeout.
    fn check(
        &mut self,
        node: &mut AgentNode,
        bus: &mut Bus,
        cfg: &AgentRunConfig,
    ) -> Result<bool, RunError> {
        self.follow(node, bus)?;
        if node.take_rejoined() {
            self.asking_since = None;
            self.late_since = None;
        }
        if self.failsafe_due(cfg.failsafe) {
            return Ok(true);
        }
        if node.ask_back(bus)? {
            self.asking_since = Some(Instant::now());
        }
        match node.late() {
            Some(tick) => {
                let since = *self.late_since.get_or_insert_with(|| {
                    tracing::warn!(
                        uav = node.uav(),
                        tick,
                        "the mission is under way without this UAV; asking to be re-admitted"
                    );
                    Instant::now()
                });
                if since.elapsed() > cfg.wait_timeout {
                    return Err(RunError::Late(node.uav(), tick, cfg.wait_timeout));
                }
            }
            None => self.late_since = None,
        }
        Ok(false)
    }
}

/// One agent process: runs until the coordinator ends the mission, the failsafe has
/// landed the UAV, `stop` is set, or something fails.
pub fn run(
    transport: Arc<dyn Transport>,
    cfg: &AgentRunConfig,
    stop: &AtomicBool,
) -> Result<AgentRunSummary, RunError> {
    let log = match &cfg.log {
        Some(path) => Some((
            LogWriter::create(path, &cfg.fleet, &LogOptions::default())?,
            Instant::now(),
        )),
        None => None,
    };
    let mut bus = Bus {
        transport: transport.clone(),
        buf: Vec::new(),
        log,
        key: cfg.key.clone(),
    };
    let result = fly(transport, cfg, stop, &mut bus);
    if let Some((log, _)) = bus.log.take() {
        let stats = log.finish()?;
        tracing::info!(messages = stats.messages_logged, "agent log written");
    }
    result
}

fn fly(
    transport: Arc<dyn Transport>,
    cfg: &AgentRunConfig,
    stop: &AtomicBool,
    bus: &mut Bus,
) -> Result<AgentRunSummary, RunError> {
    let me = cfg.uav;
    let count = cfg.scenario.fleet().starts.len();
    if me as usize >= count {
        return Err(NodeError::NoSuchUav { uav: me, count }.into());
    }
    let fleet = &cfg.fleet;
    let name = sender::uav(me);

    // Subscribe before announcing, so nothing addressed to us is missed.
    let inputs = Inputs {
        all: protocol::transport::subscribe_many(
            transport.as_ref(),
            &[
                topic::plan(fleet, me).as_pattern(),
                topic::clock(fleet).as_pattern(),
                topic::all_obstacles(fleet),
                topic::field_update(fleet).as_pattern(),
                topic::status(fleet).as_pattern(),
                // The coordinator's answer to this agent's hellos: it names the
                // mission's epoch, which the next hello carries.
                topic::welcome(fleet, me).as_pattern(),
            ],
        )?,
        peers: transport.subscribe_polled(&topic::all_telemetry(fleet))?,
    };
    // Advertise what this agent will publish mid-flight, so peers are connected to
    // its first obstacle report before it is sent.
    for t in [
        topic::obstacles(fleet, me),
        topic::report_applied(fleet, me),
        topic::telemetry(fleet, me),
        topic::planning(fleet, &name)?,
    ] {
        transport.advertise(&t)?;
    }
    let coordinator_key = topic::liveliness(fleet, sender::COORDINATOR)?;
    let watch = transport.watch_liveliness(&coordinator_key.as_pattern())?;
    let _token = transport.declare_token(&topic::liveliness(fleet, &name)?)?;

    // The agent says hello only once the coordinator (and its recorder) is there, so
    // the log holds every message the agent publishes.
    let waited = Instant::now();
    let mut coordinator_alive = false;
    while !coordinator_alive {
        if stop.load(Ordering::Relaxed) {
            return Err(RunError::Stopped);
        }
        if waited.elapsed() > cfg.wait_timeout {
            return Err(RunError::Timeout(
                cfg.wait_timeout,
                "the coordinator".into(),
            ));
        }
        if let Some(LivelinessEvent::Appeared(_)) =
            watch.recv_timeout(Duration::from_millis(100))?
        {
            coordinator_alive = true;
        }
    }
    tracing::info!(uav = me, "coordinator found; saying hello");
    let started = Instant::now();
    let mut node = AgentNode::new(&cfg.scenario, me, fleet, cfg.sub_step_s)?
        .with_key(cfg.key.clone())
        .with_published_before(cfg.published_before)
        .with_wall_clock(move || started.elapsed().as_secs_f64());
    let mut coordinator = Coordinator {
        watch,
        lost_at: None,
        asking_since: None,
        late_since: None,
    };
    let mut last_hello: Option<Instant> = None;
    'flying: loop {
        if stop.load(Ordering::Relaxed) {
            return Err(RunError::Stopped);
        }
        // Hello until the coordinator's first tick arrives; at once when its welcome
        // has come (the coordinator admits the UAV on a hello naming the epoch).
        if node.wants_hello()
            && (last_hello.is_none_or(|t| t.elapsed() >= cfg.hello_period)
                || node.welcomed_since_hello())
        {
            node.hello(bus, std::process::id(), hostname())?;
            last_hello = Some(Instant::now());
        }
        if coordinator.check(&mut node, bus, cfg)? {
            return fly_home(&mut node, bus, &inputs, stop);
        }
        // The mission ended: send the last telemetry with the message count and stop.
        if node.ended().is_some() {
            let summary = node.farewell(bus)?;
            coordinator.wait_gone(FAREWELL_LINGER);
            return Ok(summary);
        }
        let Some(tick) = node.next_step().map(|(_, s)| s.tick) else {
            // Reports that came in while the tick was flown are applied before the
            // wait, not when the next message happens to wake the agent.
            inputs.pump(&mut node, Duration::ZERO)?;
            inputs.apply_early(&mut node, bus)?;
            if node.next_step().is_none() {
                inputs.pump(&mut node, Duration::from_millis(50))?;
                inputs.apply_early(&mut node, bus)?;
            }
            continue;
        };
        // Wait until the barrier is complete (not timed while the coordinator is
        // lost: then the failsafe decides).
        let mut since = Instant::now();
        while let Some(what) = node.barrier_missing() {
            if since.elapsed() > Duration::from_millis(10) {
                tracing::trace!(uav = me, tick, "waiting for {what}");
            }
            if coordinator.check(&mut node, bus, cfg)? {
                return fly_home(&mut node, bus, &inputs, stop);
            }
            if node.next_step().is_none_or(|(_, s)| s.tick != tick) {
                // Re-admitted meanwhile: it goes on from another tick.
                continue 'flying;
            }
            if coordinator.lost_at.is_some() || coordinator.asking_since.is_some() {
                since = Instant::now();
            }
            if since.elapsed() > cfg.wait_timeout {
                return Err(RunError::Timeout(
                    cfg.wait_timeout,
                    format!("{what} before tick {tick}"),
                ));
            }
            if stop.load(Ordering::Relaxed) {
                return Err(RunError::Stopped);
            }
            inputs.pump(&mut node, Duration::from_millis(20))?;
            inputs.apply_early(&mut node, bus)?;
        }
        let waited_s = since.elapsed().as_secs_f64();
        if waited_s > 0.01 {
            tracing::debug!(uav = me, tick, waited_s, "barrier wait");
        }
        // No pacing here: the coordinator releases ticks at the time factor, so the
        // agent flies a tick as soon as it may and waits for the next one where it
        // applies peers' reports as they arrive.
        node.fly_tick(bus)?;
        inputs.read_peers(&mut node)?;
    }
}

/// The failsafe's way home: holding ran out, so the agent flies back to its start on
/// its own clock, paced as the coordinator last paced the fleet, and lands.
fn fly_home(
    node: &mut AgentNode,
    bus: &mut Bus,
    inputs: &Inputs,
    stop: &AtomicBool,
) -> Result<AgentRunSummary, RunError> {
    node.begin_return(bus)?;
    // The pace came from the bus: never slower than real time (a drone flies home in
    // real time at least), and a simulated instant that cannot be a wall time is no
    // reason to wait.
    let factor = node.pace().map_or(1.0, |(f, _)| f).max(1.0);
    let (began, sim0) = (Instant::now(), node.sim_s());
    while node.failsafe() == Some(Failsafe::Returning) {
        if stop.load(Ordering::Relaxed) {
            return Err(RunError::Stopped);
        }
        inputs.pump(node, Duration::ZERO)?;
        inputs.read_peers(node)?;
        node.fly_alone(bus)?;
        if let Ok(ahead) = Duration::try_from_secs_f64((node.sim_s() - sim0) / factor) {
            let due = began + ahead;
            while let Some(left) = due.checked_duration_since(Instant::now()) {
                inputs.pump(node, left.min(Duration::from_millis(50)))?;
            }
        }
    }
    Ok(node.farewell(bus)?)
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}
