//! The coordinator process: a thin loop that feeds a [`Mission`] from a [`Transport`]
//! and publishes what it says. It owns what the mission does not: the bus, the log,
//! the wall clock (pacing, timeouts, liveliness) and the report file
//! (docs/RUNTIME.md).

pub use crate::mission::{
    CLEANUP_AFTER_DONE_S, EGA_FLEET_PLANNER, EGA_REMAINDER_PLANNER, GLOBAL_REPLAN_INTERVAL_S,
    MissionReport, Progress, RemainderCall, STUCK_UNSAFE_S, UavReport,
};
use crate::mission::{Host, Input, Mission, MissionError, Outputs, RunFigures, Stage};
use protocol::auth::FleetKey;
use protocol::guard::{Bounds, DropReason, Drops, EpochRule, Guard};
use protocol::log::{Recorder, RecorderHandle, RecorderOptions};
use protocol::msg::{Body, Envelope, MissionPhase, MissionStatus, ScenarioText, UavId, Welcome};
use protocol::topic::{self, FleetId, sender};
use protocol::transport::{LivelinessEvent, LivelinessWatch, Outbox, Subscription, Transport};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

/// How a coordinator runs.
#[derive(Clone, Debug)]
pub struct CoordinatorRunConfig {
    /// The scenario.
    pub scenario: scenarios::Scenario,
    /// Fleet id (topic prefix).
    pub fleet: FleetId,
    /// MCAP log to record every message to, if any.
    pub log: Option<PathBuf>,
    /// JSON report to write at the end, if any.
    pub report: Option<PathBuf>,
    /// Simulated seconds per lock-step tick. Default [`default_step_s`].
    pub step_s: f64,
    /// Simulated seconds per wall second; infinite = as fast as the fleet computes.
    /// Default: the scenario's.
    pub time_factor: f64,
    /// Longest wait for agents to say hello or to finish a tick. Default 60 s.
    pub wait_timeout: Duration,
    /// How long to wait for every agent's last message at the end. Default 10 s.
    pub drain_timeout: Duration,
    /// Transport name for the report ("zenoh", "iceoryx2", ...).
    pub transport_name: String,
    /// How long an agent whose liveliness vanished mid-tick may take to come back
    /// before it counts as lost and its cells go to the others. Default 2 s.
    pub rejoin_grace: Duration,
    /// Where the recorder also sends the log's Foxglove messages as it writes them
    /// (a live view); only with `log`. Default none.
    pub live: Option<std::sync::Arc<dyn protocol::log::FoxgloveSink>>,
    /// Called after every tick with the mission's figures (a progress bar). Without
    /// it the coordinator logs them every 5 s instead. Default none.
    pub on_progress: Option<OnProgress>,
    /// The mission epoch stamped on every message ([`protocol::msg::Header::epoch`]).
    /// Default none: a fresh random one per run, so no message of another run (a
    /// replayed log) is taken for this one's.
    pub epoch: Option<u64>,
    /// The fleet key, when the fleet seals its messages ([`protocol::auth`]): every
    /// message sent is sealed and every one received must be. Default none.
    pub key: Option<FleetKey>,
    /// Messages refused outside the coordinator's own checks and counted elsewhere in
    /// its process (the zenoh router's access control denials), added to the report's
    /// drops as [`DropReason::AccessDenied`]. Default none.
    pub access_denials: Option<Arc<AtomicU64>>,
    /// The killed coordinator's log to rebuild the mission from and fly on. Default
    /// none: a new mission.
    pub resume: Option<Arc<Resume>>,
}

/// A progress callback: the mission's figures after each tick. Called on the
/// coordinator's loop: it must be quick.
#[derive(Clone)]
pub struct OnProgress(pub Arc<dyn Fn(&Progress) + Send + Sync>);

impl std::fmt::Debug for OnProgress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("OnProgress")
    }
}

impl CoordinatorRunConfig {
    /// Defaults for `scenario` in `fleet`.
    pub fn new(scenario: scenarios::Scenario, fleet: FleetId) -> Self {
        let time_factor = scenario.time_factor();
        let step_s = default_step_s(&scenario);
        Self {
            scenario,
            fleet,
            log: None,
            report: None,
            step_s,
            time_factor,
            wait_timeout: Duration::from_secs(60),
            drain_timeout: Duration::from_secs(10),
            transport_name: String::new(),
            rejoin_grace: Duration::from_secs(2),
            live: None,
            on_progress: None,
            epoch: None,
            key: None,
            access_denials: None,
            resume: None,
        }
    }
}

/// A fresh mission epoch: random, never 0 (0 means "none yet" on an agent's hello).
pub fn draw_epoch() -> u64 {
    protocol::msg::random_id()
}

/// The default lock-step tick: a quarter of the time a UAV takes to cross a cell, at
/// least 0.25 s and at most 5 s (an orchard at 1 m cells ticks at 0.25 s; the paper's
/// 500 m cells at 5 s). Agents fly it in 0.05 s sub-steps either way.
pub fn default_step_s(scenario: &scenarios::Scenario) -> f64 {
    let v = scenario.fleet().cruise_speed_mps.max(0.1);
    (scenario.field().cell_size_m / v / 4.0).clamp(0.25, 5.0)
}

/// A coordinator's log to resume its mission from (`coordinator --resume LOG`): the
/// mission is rebuilt from it ([`crate::mission::rebuild`]) and flies on under the
/// same epoch, so the agents holding since their coordinator was lost take the
/// resumed one's messages.
pub struct Resume {
    /// The log's name, for messages.
    pub origin: String,
    /// The epoch its metadata names.
    pub epoch: u64,
    /// Every wire message it holds, in log order: topic and bytes as recorded.
    pub messages: Vec<(String, Vec<u8>)>,
}

impl std::fmt::Debug for Resume {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Resume({}, epoch {:#x}, {} messages)",
            self.origin,
            self.epoch,
            self.messages.len()
        )
    }
}

/// How far past the logged coordinator's last sequence number a resumed one starts:
/// beyond what the killed process can have sent after its log's last complete chunk,
/// within what receivers take as a jump ([`protocol::guard::SEQ_MAX_JUMP`]).
pub const RESUME_SEQ_GAP: u64 = 1 << 24;

/// The mission of `r` rebuilt, the resumed coordinator's first sequence number, and
/// the outputs of its last tick the log does not hold (to publish).
/// `guard` (the coordinator's) learns the agents' sequence numbers the log holds, so
/// what it took before is not taken twice.
fn resume(r: &Resume, cfg: &CoordinatorRunConfig, guard: &mut Guard) -> Result<Resumed, RunError> {
    let field = cfg.scenario.field();
    let bounds = Bounds {
        width: field.width_cells,
        height: field.height_cells,
        cell_size_m: field.cell_size_m,
        uavs: cfg.scenario.fleet().count as u32,
    };
    let mut reader = Guard::new(
        &cfg.fleet,
        "resume",
        Some(bounds),
        cfg.key.clone(),
        EpochRule::Own(r.epoch),
    );
    let mut logged = Vec::new();
    let mut top: Option<u64> = None;
    for (topic, bytes) in &r.messages {
        let _ = guard.check(topic, bytes);
        if let Ok(Some(env)) = reader.check(topic, bytes) {
            if env.header.sender == sender::COORDINATOR {
                top = Some(top.map_or(env.header.seq, |t| t.max(env.header.seq)));
            }
            logged.push(env);
        }
    }
    let rebuilt = crate::mission::rebuild::rebuild(cfg.scenario.clone(), &logged)?;
    if let Some(d) = rebuilt.divergence {
        return Err(RunError::Resume(format!(
            "{} does not reproduce its mission: {d}",
            r.origin
        )));
    }
    // Agents that lose their coordinator before the start stop (nothing to fly), and
    // ones flying cannot be told a mission the log does not hold.
    if rebuilt.mission.stage() == Stage::Joining {
        return Err(RunError::Resume(format!(
            "{} ends before the mission's first tick: there is nothing to resume (start a new mission)",
            r.origin
        )));
    }
    tracing::info!(
        log = %r.origin,
        ticks = rebuilt.ticks,
        outputs = rebuilt.outputs_compared,
        stage = ?rebuilt.mission.stage(),
        "mission rebuilt from the log; resuming"
    );
    let next = top.map_or(0, |t| t.saturating_add(RESUME_SEQ_GAP));
    Ok(Resumed {
        mission: rebuilt.mission,
        next_seq: next,
        unlogged: rebuilt.unlogged,
    })
}

/// A mission rebuilt by [`resume`].
struct Resumed {
    mission: Mission,
    /// The resumed coordinator's first sequence number.
    next_seq: u64,
    /// Outputs of the last logged tick the log does not hold, to publish.
    unlogged: Vec<(f64, Body)>,
}

/// What stops a coordinator.
#[derive(Debug, Error)]
pub enum RunError {
    /// The log to resume from cannot be resumed.
    #[error("resume: {0}")]
    Resume(String),
    /// The bus or the log failed.
    #[error("transport: {0}")]
    Transport(#[from] protocol::Error),
    /// The mission failed: planning (e.g. a start inside an obstacle) or publishing.
    #[error(transparent)]
    Mission(#[from] MissionError),
    /// Agents did not show up.
    #[error("timed out after {0:?} waiting for {1}")]
    Timeout(Duration, String),
    /// The report could not be written.
    #[error("cannot write the report {path}: {detail}")]
    Report {
        /// Report path.
        path: PathBuf,
        /// What failed.
        detail: String,
    },
    /// Asked to stop (signal).
    #[error("stopped")]
    Stopped,
}

/// Runs one mission to its end and returns the report (also written to
/// `cfg.report` when set).
pub fn run(
    transport: Arc<dyn Transport>,
    cfg: &CoordinatorRunConfig,
    stop: &AtomicBool,
) -> Result<MissionReport, RunError> {
    let scenario = &cfg.scenario;
    let fleet = &cfg.fleet;
    let epoch = match &cfg.resume {
        Some(r) => r.epoch,
        None => cfg.epoch.unwrap_or_else(draw_epoch),
    };
    tracing::info!(epoch = format!("{epoch:#x}"), "mission epoch");
    let recorder: Option<RecorderHandle> = match &cfg.log {
        Some(path) => {
            let mut options = RecorderOptions::default();
            options.log.epoch = Some(epoch);
            Some(Recorder::spawn_with_sink(
                transport.clone(),
                fleet,
                path,
                options,
                cfg.live.clone(),
            )?)
        }
        None => None,
    };
    let mut bus = Bus::open(transport, cfg, epoch)?;
    let Resumed {
        mut mission,
        next_seq,
        unlogged,
    } = match &cfg.resume {
        Some(r) => resume(r, cfg, &mut bus.guard)?,
        None => Resumed {
            mission: Mission::new(scenario.clone(), cfg.step_s, cfg.time_factor)?,
            next_seq: 0,
            unlogged: Vec::new(),
        },
    };
    let mut out = bus.outbox(epoch, next_seq, cfg.key.clone())?;
    let _token = bus
        .transport
        .declare_token(&topic::liveliness(fleet, sender::COORDINATOR)?)?;
    let host = Process {
        started: Instant::now(),
    };
    if mission.stage() == Stage::Joining {
        out.send(
            0.0,
            MissionStatus {
                phase: MissionPhase::Planning,
                summary: None,
            },
        )?;
        bus.wait_for_hellos(&mut mission, &mut out, cfg, stop)?;
        mission.start(&mut Sink(&mut out), &host)?;
    }
    bus.started = true;
    if cfg.resume.is_some() && mission.stage() != Stage::Joining {
        bus.wait_reconnected(&mission, cfg.wait_timeout)?;
        for (sim_s, body) in unlogged {
            out.send(sim_s, body)?;
        }
    }
    let wall_start = Instant::now();
    if mission.stage() == Stage::InTick {
        // Resumed from a log that ends inside a tick: its clock again, so the agents
        // send what closed it.
        mission.repeat_for_stragglers(&mut Sink(&mut out))?;
        bus.fly_tick(&mut mission, &mut out, cfg, stop)?;
        mission.end_tick(&mut Sink(&mut out), &host)?;
    }
    let mut last_progress_log = Instant::now();
    // Wall time of the first tick: tick k is released no earlier than its
    // simulated start / time factor after it.
    let mut pace: Option<(Instant, f64)> = None;
    while !mission.is_over() {
        if stop.load(Ordering::Relaxed) {
            return Err(RunError::Stopped);
        }
        let Some((t0, clock)) = mission.begin_tick()? else {
            break;
        };
        pace_to(&mut pace, t0, cfg.time_factor, stop)?;
        out.send(t0, clock)?;
        bus.fly_tick(&mut mission, &mut out, cfg, stop)?;
        mission.end_tick(&mut Sink(&mut out), &host)?;
        if mission.progress().tick == 1
            && let Some(r) = &recorder
        {
            // From here the log can resume the mission (`--resume`): the recorder
            // would otherwise first flush a second in, and a coordinator killed
            // before that leaves a log that holds no tick.
            if let Err(e) = r.flush(Duration::from_secs(2)) {
                tracing::warn!("the log's first flush: {e}");
            }
        }
        if let Some(OnProgress(f)) = &cfg.on_progress {
            f(&mission.progress());
        } else if last_progress_log.elapsed() >= Duration::from_secs(5) {
            last_progress_log = Instant::now();
            let p = mission.progress();
            tracing::info!(
                sim_s = p.sim_s,
                tick = p.tick,
                covered = p.covered,
                to_cover = p.to_cover,
                live = p.live,
                "flying"
            );
        }
        if mission.is_over() {
            break;
        }
    }

    // The end: status, the agents' last counts, the log drained, the report.
    let published = out.published();
    mission.finish(
        &mut Sink(&mut out),
        published,
        wall_start.elapsed().as_secs_f64(),
        drops(&bus, cfg),
    )?;
    bus.drain(&mut mission, &mut out, cfg)?;
    let dropped = drops(&bus, cfg);
    if !dropped.is_empty() {
        tracing::warn!(
            "the coordinator dropped {} messages from the bus: {}",
            protocol::guard::total(&dropped),
            protocol::guard::describe(&dropped)
        );
    }
    let messages_published = out.published().saturating_add(mission.agents_published());
    let messages_logged = match recorder {
        Some(r) => {
            r.wait_logged(messages_published, cfg.drain_timeout);
            r.stop()?.messages_logged
        }
        None => 0,
    };
    let report = mission.report(&RunFigures {
        transport: cfg.transport_name.clone(),
        messages_published,
        messages_logged,
        wall_s: wall_start.elapsed().as_secs_f64(),
        log: cfg.log.clone(),
        dropped,
    })?;
    if let Some(path) = &cfg.report {
        write_report(path, &report)?;
    }
    Ok(report)
}

/// What the coordinator dropped: its own checks' counts and the router's denials.
fn drops(bus: &Bus, cfg: &CoordinatorRunConfig) -> Drops {
    let mut d = bus.guard.drops().clone();
    if let Some(n) = &cfg.access_denials {
        let n = n.load(Ordering::Relaxed);
        if n > 0 {
            d.insert(DropReason::AccessDenied, n);
        }
    }
    d
}

fn write_report(path: &Path, report: &MissionReport) -> Result<(), RunError> {
    let failed = |detail: String| RunError::Report {
        path: path.to_path_buf(),
        detail,
    };
    let text = serde_json::to_string_pretty(report).map_err(|e| failed(e.to_string()))?;
    std::fs::write(path, text).map_err(|e| failed(e.to_string()))
}

/// The mission's outputs go to the bus.
struct Sink<'a>(&'a mut Outbox);

impl Outputs for Sink<'_> {
    fn send(&mut self, sim_s: f64, body: Body) -> Result<(), protocol::Error> {
        self.0.send(sim_s, body).map(|_| ())
    }
}

/// Remainder replans run on a thread at the lowest priority; planning calls are
/// timed by the monotonic clock.
struct Process {
    started: Instant,
}

impl Host for Process {
    fn run_background<T: Send>(&self, name: &str, job: impl FnOnce() -> T + Send) -> T {
        protocol::sched::in_background(name, job)
    }

    fn wall_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
}

/// The coordinator's end of the bus: what it hears, through one queue, and the
/// agents' liveliness.
struct Bus {
    transport: Arc<dyn Transport>,
    fleet: FleetId,
    inputs: Subscription,
    /// Checks and counts what comes in.
    guard: Guard,
    watch: LivelinessWatch,
    /// Agents whose liveliness vanished and since when, not yet handed to the mission
    /// as lost: they may come back within the rejoin grace.
    missing: BTreeMap<UavId, Instant>,
    /// How often what a waiting tick needs is sent again.
    repeat_period: Duration,
    /// The mission has started: hellos come from processes that join it under way.
    started: bool,
    /// The scenario, for agents started without it, and when it was last sent.
    scenario: ScenarioText,
    scenario_sent: Option<Instant>,
}

/// How often the scenario's text is published for agents that ask for it.
const SCENARIO_PERIOD: Duration = Duration::from_millis(500);

/// While a tick waits for stragglers, the coordinator repeats what they need this often.
const REPEAT_PERIOD: Duration = Duration::from_secs(1);

/// The same for a resumed coordinator's first tick ([`Bus::wait_reconnected`]).
const RESUMED_REPEAT_PERIOD: Duration = Duration::from_millis(100);

impl Bus {
    /// Subscribes to hellos, telemetry and obstacle reports and watches liveliness;
    /// advertises what the coordinator publishes later, so agents are connected to a
    /// topic before its first message (a field update after the first report).
    fn open(
        transport: Arc<dyn Transport>,
        cfg: &CoordinatorRunConfig,
        epoch: u64,
    ) -> Result<Self, RunError> {
        let fleet = &cfg.fleet;
        let uavs = cfg.scenario.fleet().count;
        let field = cfg.scenario.field();
        let bounds = Bounds {
            width: field.width_cells,
            height: field.height_cells,
            cell_size_m: field.cell_size_m,
            uavs: uavs as u32,
        };
        let guard = Guard::new(
            fleet,
            sender::COORDINATOR,
            Some(bounds),
            cfg.key.clone(),
            EpochRule::Own(epoch),
        );
        let inputs = protocol::transport::subscribe_many(
            transport.as_ref(),
            &[
                topic::all_hellos(fleet),
                topic::all_telemetry(fleet),
                topic::all_obstacles(fleet),
            ],
        )?;
        let watch = transport.watch_liveliness(&topic::all_liveliness(fleet))?;
        let mut later = vec![
            topic::field_update(fleet),
            topic::coverage(fleet),
            topic::clock(fleet),
            topic::planning(fleet, sender::COORDINATOR)?,
        ];
        later.extend((0..uavs).map(|u| topic::plan(fleet, u as UavId)));
        later.extend((0..uavs).map(|u| topic::welcome(fleet, u as UavId)));
        for t in &later {
            transport.advertise(t)?;
        }
        Ok(Bus {
            transport,
            fleet: fleet.clone(),
            inputs,
            guard,
            watch,
            missing: BTreeMap::new(),
            repeat_period: REPEAT_PERIOD,
            started: false,
            scenario: ScenarioText {
                origin: cfg.scenario.origin().to_string(),
                text: cfg.scenario.text().to_string(),
            },
            scenario_sent: None,
        })
    }

    fn outbox(&self, epoch: u64, next_seq: u64, key: Option<FleetKey>) -> Result<Outbox, RunError> {
        Ok(Outbox::new(
            self.transport.clone(),
            protocol::msg::Stamper::new(&self.fleet, sender::COORDINATOR)?
                .with_epoch(epoch)
                .with_next_seq(next_seq),
        )
        .with_key(key))
    }

    /// The next message as a mission input, waiting at most `timeout`; `None` when
    /// nothing (or nothing the mission takes) came. A hello is welcomed first.
    fn recv(&mut self, out: &mut Outbox, timeout: Duration) -> Result<Option<Input>, RunError> {
        let Some(env) = self.next(out, timeout)? else {
            return Ok(None);
        };
        // A hello of no epoch is only welcomed: it may be a recorded one replayed, and
        // a live agent says hello again at once, naming the epoch.
        if env.header.epoch == 0 {
            return Ok(None);
        }
        Ok(Input::from_envelope(env))
    }

    /// The next message that passes the guard, waiting at most `timeout`. A hello of
    /// no epoch (its agent has not been welcomed) is answered with a welcome naming
    /// the epoch, addressed to the hello's nonce: an agent takes its epoch from that
    /// welcome only, so a replayed log's coordinator cannot give it another. A
    /// replayed hello gets a welcome no live agent takes.
    fn next(&mut self, out: &mut Outbox, timeout: Duration) -> Result<Option<Envelope>, RunError> {
        let Some(d) = self.inputs.recv_timeout(timeout)? else {
            return Ok(None);
        };
        let Some(env) = self.guard.admit(&d.topic, &d.payload) else {
            return Ok(None);
        };
        if env.header.epoch == 0
            && let Body::AgentHello(h) = &env.body
        {
            tracing::debug!(
                uav = h.uav,
                nonce = format!("{:#x}", h.nonce),
                "welcoming a hello"
            );
            // Under way, the hello may come from a new process of a UAV flown before
            // (restarted): it goes on past every sequence number taken from the UAV,
            // and, started without the scenario, it needs the scenario's text.
            let next_seq = match self.started {
                true => self
                    .guard
                    .highest_seq(&sender::uav(h.uav))
                    .map_or(0, |t| t.saturating_add(RESUME_SEQ_GAP)),
                false => 0,
            };
            out.send(
                env.header.sim_time_s,
                Welcome {
                    next_seq,
                    ..Welcome::to(h.uav, h.nonce)
                },
            )?;
            if self.started
                && self
                    .scenario_sent
                    .is_none_or(|t| t.elapsed() >= SCENARIO_PERIOD)
            {
                out.send(0.0, self.scenario.clone())?;
                self.scenario_sent = Some(Instant::now());
            }
        }
        Ok(Some(env))
    }

    /// UAVs whose liveliness token vanished since the last call.
    fn vanished(&self) -> Result<Vec<UavId>, RunError> {
        Ok(self
            .liveliness()?
            .into_iter()
            .filter_map(|(u, alive)| (!alive).then_some(u))
            .collect())
    }

    /// A resumed coordinator never saw the agents' tokens vanish: waits until every
    /// agent the mission flies with has its token back, at most `grace` (the wait
    /// timeout: an agent sees its coordinator lost only after the lease where no
    /// link closes, as over QUIC, and reconnects after that). One not back by then
    /// (its failsafe took it home meanwhile, say) counts as vanished now, and is lost
    /// if the rejoin grace passes again without it. Until the first tick has
    /// closed, what the tick needs is repeated every [`RESUMED_REPEAT_PERIOD`]: a
    /// token is back before the agent's subscriptions are, so the first clock may
    /// reach no one.
    fn wait_reconnected(&mut self, mission: &Mission, grace: Duration) -> Result<(), RunError> {
        let want: BTreeSet<UavId> = mission
            .expected()
            .iter()
            .copied()
            .filter(|&u| mission.is_alive(u))
            .collect();
        let mut back = BTreeSet::new();
        let since = Instant::now();
        while !want.is_subset(&back) && since.elapsed() < grace {
            for (u, alive) in self.liveliness()? {
                if alive {
                    back.insert(u);
                } else {
                    back.remove(&u);
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        for &u in want.difference(&back) {
            tracing::warn!(uav = u, "agent not back with the resumed coordinator");
            self.missing.insert(u, Instant::now());
        }
        tracing::info!(
            back = back.len(),
            waited_s = since.elapsed().as_secs_f64(),
            "agents connected to the resumed coordinator"
        );
        self.repeat_period = RESUMED_REPEAT_PERIOD;
        Ok(())
    }

    /// Liveliness changes of UAVs since the last call: (uav, alive now).
    fn liveliness(&self) -> Result<Vec<(UavId, bool)>, RunError> {
        let mut changes = Vec::new();
        while let Some(ev) = self.watch.try_recv()? {
            let (key, alive) = match ev {
                LivelinessEvent::Vanished(key) => (key, false),
                LivelinessEvent::Appeared(key) => (key, true),
            };
            if let Some(u) = key.rsplit('/').next().and_then(sender::parse_uav) {
                changes.push((u, alive));
            }
        }
        Ok(changes)
    }

    /// Follows agents' liveliness during a tick: a vanished agent is handed to the
    /// mission as lost only once the rejoin grace has passed without it coming back
    /// (the tick waits for it meanwhile); one back in time is sent what the tick needs.
    fn follow_liveliness(
        &mut self,
        mission: &mut Mission,
        out: &mut Outbox,
        grace: Duration,
    ) -> Result<(), RunError> {
        for (u, alive) in self.liveliness()? {
            if !alive {
                if mission.is_alive(u) && !self.missing.contains_key(&u) {
                    tracing::warn!(
                        uav = u,
                        grace_s = grace.as_secs_f64(),
                        "agent's liveliness vanished; waiting for it to come back"
                    );
                    self.missing.insert(u, Instant::now());
                }
            } else if let Some(since) = self.missing.remove(&u) {
                tracing::info!(
                    uav = u,
                    after_s = since.elapsed().as_secs_f64(),
                    "agent back"
                );
                mission.repeat_for_stragglers(&mut Sink(out))?;
            } else if !mission.is_alive(u) {
                tracing::info!(
                    uav = u,
                    "a lost agent's liveliness is back; it is re-admitted once it says hello"
                );
            }
        }
        let gone: Vec<UavId> = self
            .missing
            .iter()
            .filter(|(_, t)| t.elapsed() >= grace)
            .map(|(u, _)| *u)
            .collect();
        for u in gone {
            self.missing.remove(&u);
            mission.handle(Input::Vanished(u));
        }
        Ok(())
    }

    /// Waits for every expected agent's hello, publishing the scenario twice a second
    /// for agents started without the file.
    fn wait_for_hellos(
        &mut self,
        mission: &mut Mission,
        out: &mut Outbox,
        cfg: &CoordinatorRunConfig,
        stop: &AtomicBool,
    ) -> Result<(), RunError> {
        let started = Instant::now();
        while !mission.all_joined() {
            if self
                .scenario_sent
                .is_none_or(|t| t.elapsed() >= SCENARIO_PERIOD)
            {
                out.send(0.0, self.scenario.clone())?;
                self.scenario_sent = Some(Instant::now());
            }
            if stop.load(Ordering::Relaxed) {
                return Err(RunError::Stopped);
            }
            if started.elapsed() > cfg.wait_timeout {
                let missing: Vec<String> = mission.missing().into_iter().map(sender::uav).collect();
                return Err(RunError::Timeout(
                    cfg.wait_timeout,
                    format!("hello from {}", missing.join(", ")),
                ));
            }
            let Some(env) = self.next(out, Duration::from_millis(100))? else {
                continue;
            };
            // A hello counts once it names this mission's epoch, that is once its agent
            // has been welcomed (by [`Bus::next`]). One of epoch 0 may be a hello of
            // another mission, replayed from its log; a live agent says hello again at
            // once when welcomed, and that one names the epoch.
            if env.header.epoch == 0 {
                tracing::debug!(sender = ?env.header.sender, "a hello without the epoch: waiting for the next");
                continue;
            }
            if let Some(input @ Input::Hello(_)) = Input::from_envelope(env) {
                mission.handle(input);
            }
        }
        Ok(())
    }

    /// Feeds the mission until every live agent has closed the released tick, or
    /// drops the ones that take longer than the wait timeout.
    fn fly_tick(
        &mut self,
        mission: &mut Mission,
        out: &mut Outbox,
        cfg: &CoordinatorRunConfig,
        stop: &AtomicBool,
    ) -> Result<(), RunError> {
        let since = Instant::now();
        let mut repeated = Instant::now();
        while !mission.tick_complete() {
            if stop.load(Ordering::Relaxed) {
                return Err(RunError::Stopped);
            }
            self.follow_liveliness(mission, out, cfg.rejoin_grace)?;
            if repeated.elapsed() >= self.repeat_period {
                repeated = Instant::now();
                tracing::debug!(stragglers = ?mission.stragglers(), "repeating the tick for stragglers");
                mission.repeat_for_stragglers(&mut Sink(out))?;
            }
            if since.elapsed() > cfg.wait_timeout {
                mission.drop_stragglers();
                break;
            }
            if let Some(input) = self.recv(out, Duration::from_millis(20))? {
                mission.handle(input);
            }
        }
        self.repeat_period = REPEAT_PERIOD;
        Ok(())
    }

    /// Waits (at most the drain timeout) for every agent's last telemetry. An agent's
    /// last telemetry may still be queued when its token vanishes: a vanished agent
    /// gets a short grace before it is taken as gone.
    fn drain(
        &mut self,
        mission: &mut Mission,
        out: &mut Outbox,
        cfg: &CoordinatorRunConfig,
    ) -> Result<(), RunError> {
        let drain_start = Instant::now();
        let mut vanished_at: BTreeMap<UavId, Instant> = BTreeMap::new();
        let grace = Duration::from_millis(500);
        loop {
            let waiting = mission
                .awaiting_last()
                .iter()
                .any(|u| vanished_at.get(u).is_none_or(|t| t.elapsed() < grace));
            if !waiting || drain_start.elapsed() >= cfg.drain_timeout {
                return Ok(());
            }
            for u in self.vanished()? {
                vanished_at.entry(u).or_insert_with(Instant::now);
            }
            if let Some(input @ Input::Telemetry(_)) = self.recv(out, Duration::from_millis(20))? {
                mission.handle(input);
            }
        }
    }
}

/// Sleeps until simulated time `t0` is due at `factor` x wall time since the first
/// tick this process released (`pace`: its wall time and simulated start; a resumed
/// mission's first is not at 0): the clock, and so the fleet, does not run ahead of
/// the time factor. Outcomes do not depend on it, only the wall duration does.
/// Agents fly a tick as soon as it is released, so all of them fly it together and
/// wait for the next one where they apply each other's reports as they come.
fn pace_to(
    pace: &mut Option<(Instant, f64)>,
    t0: f64,
    factor: f64,
    stop: &AtomicBool,
) -> Result<(), RunError> {
    let (anchor, first) = *pace.get_or_insert_with(|| (Instant::now(), t0));
    if !(factor.is_finite() && factor > 0.0) {
        return Ok(());
    }
    let due = anchor + Duration::from_secs_f64(((t0 - first) / factor).max(0.0));
    loop {
        if stop.load(Ordering::Relaxed) {
            return Err(RunError::Stopped);
        }
        let now = Instant::now();
        if now >= due {
            return Ok(());
        }
        std::thread::sleep((due - now).min(Duration::from_millis(50)));
    }
}
