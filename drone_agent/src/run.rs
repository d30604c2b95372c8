//! The agent process's loop: one [`Agent`] driven over a [`Transport`] by the
//! coordinator's lock-step clock (docs/RUNTIME.md).
//!
//! This is the only part of the crate that touches the bus and the wall clock. Every
//! tick it waits until it holds what the clock's barrier names, applies it in a fixed
//! order, flies `step_s` of simulated time in fixed
//! sub-steps against the true world, and closes the tick with a telemetry message.

use crate::agent::{
    Agent, AgentConfig, AgentInput, AgentOutput, AgentState, MovingSighting, ObstacleReport,
    PeerState, RoutePlan,
};
use crate::sim::sensor::TrueWorld;
use crate::sim::track::TrackMetrics;
use field_model::{Cell, Point, Vector};
use protocol::msg::{
    AgentHello, Body, Envelope, FieldUpdate, FlightState, MessageRef, MissionPhase, ObstacleMotion,
    Plan, PlanningRecord, Region, ReportApplied, Step, StepDone, Telemetry, UavId,
};
use protocol::topic::{self, FleetId, sender};
use protocol::transport::{LivelinessEvent, Outbox, Subscription, Transport};
use std::collections::{BTreeMap, BTreeSet};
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
        }
    }
}

/// How an agent's mission ended.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentRunSummary {
    /// The UAV.
    pub uav: UavId,
    /// The mission phase the coordinator announced last.
    pub phase: MissionPhase,
    /// The agent's final state.
    pub state: AgentState,
    /// Messages this agent published (including its last one).
    pub messages_published: u64,
    /// Ticks flown.
    pub ticks: u64,
    /// Distance flown, metres.
    pub distance_m: f64,
}

/// What stops an agent process.
#[derive(Debug, Error)]
pub enum RunError {
    /// The bus failed.
    #[error("transport: {0}")]
    Transport(#[from] protocol::Error),
    /// The agent refused its configuration or plan.
    #[error("agent: {0}")]
    Agent(#[from] crate::AgentError),
    /// The scenario has no such UAV.
    #[error("uav {uav} is not in the scenario's fleet of {count}")]
    NoSuchUav {
        /// Asked for.
        uav: UavId,
        /// Fleet size.
        count: usize,
    },
    /// Nothing arrived in time.
    #[error("timed out after {0:?} waiting for {1}")]
    Timeout(Duration, String),
    /// The coordinator's liveliness token vanished mid-mission.
    #[error("the coordinator vanished at sim time {0:.2} s")]
    CoordinatorLost(f64),
    /// Asked to stop (signal).
    #[error("stopped")]
    Stopped,
}

/// Converts between the bus's plain arrays and the field model's points.
fn pt(p: [f64; 2]) -> Point {
    Point::new(p[0], p[1])
}

fn arr(p: Point) -> [f64; 2] {
    [p.x, p.y]
}

fn region_of(cells: &[Cell]) -> Region {
    Region::from_cells(cells.iter().map(|c| [c.x, c.y]))
}

fn cells_of(region: &Region, grid_w: u32, grid_h: u32) -> Vec<Cell> {
    region
        .cells()
        .filter(|c| c[0] < grid_w && c[1] < grid_h)
        .map(|c| Cell::new(c[0], c[1]))
        .collect()
}

fn flight_state(s: AgentState) -> FlightState {
    match s {
        AgentState::Idle => FlightState::Idle,
        AgentState::Flying => FlightState::Flying,
        AgentState::Replanning => FlightState::Replanning,
        AgentState::Done => FlightState::Done,
        AgentState::Unsafe => FlightState::Unsafe,
    }
}

/// What the agent has received and not yet applied, kept apart so a tick applies it
/// in a fixed order whatever order it arrived in.
#[derive(Default)]
struct Inbox {
    plan: Option<Plan>,
    plan_version_applied: u64,
    field_updates: BTreeMap<u64, FieldUpdate>,
    field_version_applied: u64,
    /// Per reporter: received reports by header sequence number.
    reports: BTreeMap<UavId, BTreeMap<u64, Envelope>>,
    /// Per reporter: the highest sequence number received.
    report_seen: BTreeMap<UavId, u64>,
    clocks: BTreeMap<u64, (f64, Step)>,
    /// Per peer: the last tick it finished and the last report it said it sent.
    ends: BTreeMap<UavId, (u64, Option<u64>)>,
    phase: Option<MissionPhase>,
}

/// Everything an agent listens to, through one queue so any message wakes it, and
/// peers' telemetry, which wakes nobody: it is read only to learn which peers have
/// finished a tick (their positions come with the clock).
struct Inputs {
    all: Subscription,
    peers: Subscription,
}

impl Inputs {
    /// Drains everything available into the inbox; waits up to `wait` for the first.
    fn pump(&self, me: UavId, inbox: &mut Inbox, wait: Duration) -> Result<bool, RunError> {
        let mut got = false;
        if let Some(d) = self.all.recv_timeout(wait)? {
            got = true;
            accept(me, inbox, &d.payload);
        }
        while let Some(d) = self.all.try_recv()? {
            accept(me, inbox, &d.payload);
        }
        Ok(got)
    }

    /// Reads peers' telemetry that came in (decoding it only now: it is needed only
    /// to decide how to apply a report early, and to keep its queues drained).
    fn read_peers(&self, me: UavId, inbox: &mut Inbox) -> Result<(), RunError> {
        while let Some(d) = self.peers.try_recv()? {
            accept(me, inbox, &d.payload);
        }
        Ok(())
    }

    /// [`EarlyReports::apply`], with peers' tick ends read first when a report waits.
    fn apply_early(
        &self,
        early: &mut EarlyReports,
        agent: &mut Agent,
        inbox: &mut Inbox,
        out: &mut Outbox,
    ) -> Result<(), RunError> {
        if inbox.reports.values().any(|m| !m.is_empty()) {
            self.read_peers(agent.config().uav, inbox)?;
        }
        early.apply(agent, inbox, out)
    }
}

/// Decodes and files one message; bytes that do not decode or validate are dropped
/// with a warning (a bad peer must not crash the agent).
fn accept(me: UavId, inbox: &mut Inbox, payload: &[u8]) {
    let env = match protocol::codec::decode(payload).and_then(|e| e.validate().map(|_| e)) {
        Ok(e) => e,
        Err(e) => {
            tracing::warn!("dropped an undecodable message: {e}");
            return;
        }
    };
    match &env.body {
        Body::Plan(p)
            if p.uav == me
                && inbox
                    .plan
                    .as_ref()
                    .is_none_or(|q| q.plan_version < p.plan_version) =>
        {
            inbox.plan = Some(p.clone());
        }
        Body::FieldUpdate(u) => {
            inbox.field_updates.insert(u.field_version, u.clone());
        }
        Body::ObstacleReport(r) if r.reporter != me => {
            let seq = env.header.seq;
            let seen = inbox.report_seen.entry(r.reporter).or_insert(seq);
            *seen = (*seen).max(seq);
            inbox
                .reports
                .entry(r.reporter)
                .or_default()
                .insert(seq, env.clone());
        }
        Body::Telemetry(t) if t.uav != me => {
            if let Some(s) = &t.step {
                let end = inbox
                    .ends
                    .entry(t.uav)
                    .or_insert((s.tick, s.last_report_seq));
                if s.tick >= end.0 {
                    *end = (s.tick, s.last_report_seq);
                }
            }
        }
        Body::Clock(c) => {
            if let Some(step) = &c.step {
                inbox.clocks.insert(step.tick, (c.sim_time_s, step.clone()));
            }
        }
        Body::MissionStatus(s) => inbox.phase = Some(s.phase.clone()),
        _ => {}
    }
}

/// What a barrier still lacks, in words for a timeout message; `None` when complete.
fn missing(me: UavId, inbox: &Inbox, step: &Step) -> Option<String> {
    let b = &step.barrier;
    if let Some((_, v)) = b.plans.iter().find(|(u, _)| *u == me)
        && inbox
            .plan
            .as_ref()
            .map_or(inbox.plan_version_applied, |p| p.plan_version)
            < *v
    {
        return Some(format!("plan version {v}"));
    }
    let have_field = inbox
        .field_updates
        .keys()
        .next_back()
        .copied()
        .unwrap_or(0)
        .max(inbox.field_version_applied);
    if have_field < b.field_version {
        return Some(format!("field version {}", b.field_version));
    }
    for (reporter, seq) in &b.reports {
        if *reporter != me && inbox.report_seen.get(reporter).is_none_or(|s| s < seq) {
            return Some(format!("obstacle report {seq} of uav-{reporter}"));
        }
    }
    None
}

/// One agent process: runs until the coordinator ends the mission, `stop` is set, or
/// something fails.
pub fn run(
    transport: Arc<dyn Transport>,
    cfg: &AgentRunConfig,
    stop: &AtomicBool,
) -> Result<AgentRunSummary, RunError> {
    let scenario = &cfg.scenario;
    let me = cfg.uav;
    let starts = &scenario.fleet().starts;
    let start = *starts.get(me as usize).ok_or(RunError::NoSuchUav {
        uav: me,
        count: starts.len(),
    })?;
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
    let mut out = Outbox::new(
        transport.clone(),
        protocol::msg::Stamper::new(fleet, &name)?,
    );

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

    let known = scenario.known_field().occupancy_at(0.0);
    // Known scheduled changes (crops growing past the flight floor, obstructions),
    // anticipated by `anticipation_s`; equipment moves and is sensed instead.
    let mut schedule = scenario.known_field();
    schedule.equipment.clear();
    schedule.invalidate();
    let (gw, gh) = (known.width(), known.height());
    let world = TrueWorld::new(scenario.true_field());
    let names: Vec<String> = world
        .field()
        .equipment
        .iter()
        .map(|e| e.name.clone())
        .collect();
    let altitude_m = scenario.fleet().altitude_m;
    let agent_cfg = AgentConfig::from_scenario(scenario, me);
    let mut agent = Agent::new(agent_cfg, known, start, std::f64::consts::FRAC_PI_2)?;
    // Below a tenth of cruise speed the multirotor counts as hovering.
    let mut metrics = TrackMetrics::new(
        scenario.field().cell_size_m,
        scenario.fleet().max_turn_rad(),
        0.1 * scenario.fleet().cruise_speed_mps,
    );
    let mut inbox = Inbox::default();
    let mut last_report_seq: Option<u64> = None;
    let mut reports_sent = 0u64;
    let mut early = EarlyReports::new(names.clone(), (gw, gh));
    let mut next_tick = 1u64;
    let mut sim_s = 0.0f64;
    let mut last_hello: Option<Instant> = None;
    let mut ticks = 0u64;

    let send_hello = |out: &mut Outbox| -> Result<(), RunError> {
        out.send(
            0.0,
            AgentHello {
                uav: me,
                pid: std::process::id(),
                host: hostname(),
                software_version: env!("CARGO_PKG_VERSION").to_string(),
                position: Some(arr(start)),
            },
        )?;
        Ok(())
    };

    loop {
        if stop.load(Ordering::Relaxed) {
            return Err(RunError::Stopped);
        }
        // Hello until the coordinator's first tick arrives.
        if next_tick == 1
            && inbox.clocks.is_empty()
            && last_hello.is_none_or(|t| t.elapsed() >= cfg.hello_period)
        {
            send_hello(&mut out)?;
            last_hello = Some(Instant::now());
        }
        while let Some(ev) = watch.try_recv()? {
            if let LivelinessEvent::Vanished(_) = ev
                && inbox.phase.is_none()
            {
                return Err(RunError::CoordinatorLost(sim_s));
            }
        }
        // The mission ended: send the last telemetry with the message count and stop.
        if let Some(phase) = inbox.phase.clone()
            && matches!(phase, MissionPhase::Completed | MissionPhase::Failed { .. })
        {
            let t = telemetry(
                &agent,
                &metrics,
                Vec::new(),
                altitude_m,
                StepDone {
                    tick: next_tick.saturating_sub(1),
                    last_report_seq,
                    messages_published: out.published() + 1,
                    collisions: metrics.collisions,
                    max_turn_rad: metrics.max_turn_rad,
                    replans: agent.replans(),
                    obstacle_reports: reports_sent,
                    stop_turns: metrics.stop_turns,
                    last: true,
                },
            );
            out.send(sim_s, t)?;
            let published = out.published();
            tracing::info!(
                uav = me,
                ?phase,
                published,
                max_turn_rad = metrics.max_turn_rad,
                max_turn_at = ?metrics.max_turn_at,
                stop_turns = metrics.stop_turns,
                min_clearance_m = metrics.min_clearance_m,
                min_clearance_at = ?metrics.min_clearance_at,
                "mission over"
            );
            return Ok(AgentRunSummary {
                uav: me,
                phase,
                state: agent.state(),
                messages_published: published,
                ticks,
                distance_m: agent.uav().distance_m,
            });
        }

        let Some((t0, step)) = inbox.clocks.get(&next_tick).cloned() else {
            // Reports that came in while the tick was flown are applied before the
            // wait, not when the next message happens to wake the agent.
            inputs.pump(me, &mut inbox, Duration::ZERO)?;
            inputs.apply_early(&mut early, &mut agent, &mut inbox, &mut out)?;
            if !inbox.clocks.contains_key(&next_tick) {
                inputs.pump(me, &mut inbox, Duration::from_millis(50))?;
                inputs.apply_early(&mut early, &mut agent, &mut inbox, &mut out)?;
            }
            continue;
        };
        // Wait until the barrier is complete.
        let since = Instant::now();
        while let Some(what) = missing(me, &inbox, &step) {
            if since.elapsed() > Duration::from_millis(10) {
                tracing::trace!(uav = me, tick = step.tick, "waiting for {what}");
            }
            if since.elapsed() > cfg.wait_timeout {
                return Err(RunError::Timeout(
                    cfg.wait_timeout,
                    format!("{what} before tick {}", step.tick),
                ));
            }
            if stop.load(Ordering::Relaxed) {
                return Err(RunError::Stopped);
            }
            inputs.pump(me, &mut inbox, Duration::from_millis(20))?;
            inputs.apply_early(&mut early, &mut agent, &mut inbox, &mut out)?;
        }
        let waited_s = since.elapsed().as_secs_f64();
        if waited_s > 0.01 {
            tracing::debug!(uav = me, tick = step.tick, waited_s, "barrier wait");
        }
        inbox.clocks.remove(&next_tick);

        // Apply in a fixed order: reports by reporter then sequence (most of them
        // already applied while waiting, see `EarlyReports`), field updates, plan,
        // peers. A plan is checked against the field it was made on: after a crop
        // grows, the coordinator's new route keeps the margin from the now known
        // block, which as a novel obstacle would need T' and fail the check.
        early.commit(&mut agent, &mut inbox, &step, &mut out, t0)?;
        let updates: Vec<u64> = inbox
            .field_updates
            .keys()
            .copied()
            .filter(|v| *v > inbox.field_version_applied && *v <= step.barrier.field_version)
            .collect();
        for v in updates {
            if let Some(u) = inbox.field_updates.remove(&v) {
                let mut changes: Vec<(Cell, bool)> = cells_of(&u.added, gw, gh)
                    .into_iter()
                    .map(|c| (c, true))
                    .collect();
                changes.extend(cells_of(&u.cleared, gw, gh).into_iter().map(|c| (c, false)));
                handle(
                    &mut out,
                    &mut agent,
                    AgentInput::KnownMap(changes),
                    t0,
                    &names,
                )?;
                inbox.field_version_applied = v;
            }
        }
        if let Some(p) = inbox.plan.take()
            && p.plan_version > inbox.plan_version_applied
        {
            inbox.plan_version_applied = p.plan_version;
            let plan = RoutePlan {
                plan_version: p.plan_version,
                route: p.route.iter().map(|&q| pt(q)).collect(),
                critical_nodes: p.critical_nodes.clone(),
            };
            handle(&mut out, &mut agent, AgentInput::Plan(plan), t0, &names)?;
        }
        let peers: Vec<PeerState> = step
            .peers
            .iter()
            .filter(|p| p.uav != me && step.barrier.agents.contains(&p.uav))
            .map(|p| PeerState {
                uav: p.uav,
                time_s: t0,
                position: pt(p.position),
                velocity: Vector::new(p.velocity[0], p.velocity[1]),
                landed: p.state == FlightState::Done,
            })
            .collect();
        if !peers.is_empty() {
            handle(&mut out, &mut agent, AgentInput::Peers(peers), t0, &names)?;
        }

        // No pacing here: the coordinator releases ticks at the time factor, so the
        // agent flies a tick as soon as it may and waits for the next one where it
        // applies peers' reports as they arrive. (Sleeping before the flight held
        // back every report that came in meanwhile by up to a tick of wall time.)

        // Fly the tick in fixed sub-steps.
        let n = ((step.step_s / cfg.sub_step_s).round() as u64).max(1);
        let dt = step.step_s / n as f64;
        let mut covered: Vec<Cell> = Vec::new();
        let ahead = agent.config().anticipation_s;
        let soon: Vec<Cell> = schedule
            .changes_between(t0, t0 + step.step_s + ahead)
            .into_iter()
            .filter_map(|(c, blocked)| blocked.then_some(c))
            .collect();
        if !soon.is_empty() {
            handle(
                &mut out,
                &mut agent,
                AgentInput::Anticipated(soon),
                t0,
                &names,
            )?;
        }
        for i in 1..=n {
            let now = t0 + dt * i as f64;
            let outs = agent.tick(dt, &world, now);
            let mut e = Emitted::default();
            emit(&mut out, &mut agent, &outs, now, &mut e, &names)?;
            covered.extend(e.covered);
            reports_sent += e.reports;
            if let Some(s) = e.last_report_seq {
                last_report_seq = Some(s);
            }
            let u = agent.uav();
            let clearance = world.at(now).clearance_m(
                u.position,
                4.0 * scenario
                    .fleet()
                    .safety_margin_m
                    .max(scenario.field().cell_size_m),
            );
            metrics.sample(
                u.position,
                u.heading_rad,
                u.speed_mps,
                u.distance_m,
                clearance,
            );
        }
        sim_s = t0 + step.step_s;
        early.flown(step.tick, t0, sim_s, dt);
        let done = StepDone {
            tick: step.tick,
            last_report_seq,
            messages_published: out.published(),
            collisions: metrics.collisions,
            max_turn_rad: metrics.max_turn_rad,
            replans: agent.replans(),
            obstacle_reports: reports_sent,
            stop_turns: metrics.stop_turns,
            last: false,
        };
        let t = telemetry(&agent, &metrics, covered, altitude_m, done);
        out.send(sim_s, t)?;
        inputs.read_peers(me, &mut inbox)?;
        ticks += 1;
        next_tick += 1;
    }
}

/// The reports a barrier names that are not applied yet, in barrier order.
fn barrier_reports(
    me: UavId,
    inbox: &mut Inbox,
    step: &Step,
    applied: &BTreeMap<UavId, u64>,
) -> Vec<Envelope> {
    let mut due = Vec::new();
    for (reporter, upto) in &step.barrier.reports {
        if *reporter == me {
            continue;
        }
        let from = applied.get(reporter).map_or(0, |s| s + 1);
        if from > *upto {
            continue;
        }
        if let Some(m) = inbox.reports.get_mut(reporter) {
            let keys: Vec<u64> = m.range(from..=*upto).map(|(k, _)| *k).collect();
            due.extend(keys.into_iter().filter_map(|k| m.remove(&k)));
        }
    }
    due
}

/// The barrier's order of a report: reporter id, then its sequence number.
fn report_key(env: &Envelope) -> (UavId, u64) {
    match &env.body {
        Body::ObstacleReport(r) => (r.reporter, env.header.seq),
        _ => (UavId::MAX, env.header.seq),
    }
}

/// A report from the bus as the agent's input (cells outside the grid dropped).
fn report_input(env: &Envelope, names: &[String], (gw, gh): (u32, u32)) -> Option<ObstacleReport> {
    let Body::ObstacleReport(r) = &env.body else {
        return None;
    };
    Some(ObstacleReport {
        reporter: r.reporter,
        sensed_s: r.sensed_sim_s,
        added: if matches!(r.motion, ObstacleMotion::Static) {
            cells_of(&r.added, gw, gh)
        } else {
            Vec::new()
        },
        cleared: cells_of(&r.cleared, gw, gh),
        moving: match r.motion {
            ObstacleMotion::Static => Vec::new(),
            ObstacleMotion::Moving {
                velocity,
                position,
                track,
            } => vec![MovingSighting {
                name: equipment_name(names, track),
                position: pt(position),
                velocity: Vector::new(velocity[0], velocity[1]),
                cells: cells_of(&r.added, gw, gh),
            }],
        },
    })
}

/// Peers' obstacle reports of the tick just flown, applied while the agent waits for
/// the next tick rather than at its barrier: a report reaches this agent's map and
/// plan within the bus latency, not a tick later, and the outcome does not change.
///
/// The outcome stays a function of the inputs because reports are applied in the
/// barrier's order (reporter id, then sequence). A report that a not yet received one
/// could still precede (a lower-id peer has not finished the tick) is applied after a
/// snapshot of the agent, with its outputs held back; if a report that sorts earlier
/// then turns up, the barrier restores the snapshot and applies everything in order.
#[derive(Default)]
struct EarlyReports {
    /// The scenario's equipment names (reports carry an index).
    names: Vec<String>,
    /// Grid width and height, cells.
    grid: (u32, u32),
    /// Per reporter, the highest sequence number applied.
    applied: BTreeMap<UavId, u64>,
    /// The UAVs of the last barrier.
    agents: Vec<UavId>,
    /// The tick flown last (0 before the first).
    tick: u64,
    /// Its start and end, simulated seconds.
    span: (f64, f64),
    /// Its flight sub-step, seconds.
    dt: f64,
    /// The agent and its applied sequence numbers before the first application that
    /// may have to be undone.
    snapshot: Option<(Box<Agent>, BTreeMap<UavId, u64>)>,
    /// Reports applied since the snapshot.
    since_snapshot: Vec<Envelope>,
    /// Outputs held back since the snapshot.
    held: Vec<AgentOutput>,
    /// The greatest report key applied early this tick.
    last_key: Option<(UavId, u64)>,
    /// A report was applied after one that sorts later.
    out_of_order: bool,
    /// Reports acknowledged with `ReportApplied` this tick.
    acked: BTreeSet<(UavId, u64)>,
}

impl EarlyReports {
    /// Nothing applied yet, on a `grid` (width, height) with equipment `names`.
    fn new(names: Vec<String>, grid: (u32, u32)) -> Self {
        Self {
            names,
            grid,
            ..Self::default()
        }
    }

    /// The agent has flown `tick`, from `t0` to `t1` in sub-steps of `dt`.
    fn flown(&mut self, tick: u64, t0: f64, t1: f64, dt: f64) {
        self.tick = tick;
        self.span = (t0, t1);
        self.dt = dt;
    }

    /// Whether a report of `reporter` could still be preceded in barrier order by one
    /// this agent has not received: some lower-id peer has not finished the tick, or
    /// not every report its telemetry names has arrived. Without this a report is
    /// applied on a snapshot whenever a lower-id peer flies, and on a 1000 x 1000
    /// field the snapshot and the planner copy it forces cost up to hundreds of ms.
    fn may_be_preceded(&self, me: UavId, reporter: UavId, inbox: &Inbox) -> bool {
        self.agents.iter().any(|&u| {
            if u >= reporter || u == me {
                return false;
            }
            let Some(&(tick, named)) = inbox.ends.get(&u) else {
                return true;
            };
            tick < self.tick
                || named.is_some_and(|n| inbox.report_seen.get(&u).is_none_or(|s| *s < n))
        })
    }

    /// Applies, in barrier order, every report received from the tick just flown.
    fn apply(
        &mut self,
        agent: &mut Agent,
        inbox: &mut Inbox,
        out: &mut Outbox,
    ) -> Result<(), RunError> {
        if self.tick == 0 {
            return Ok(());
        }
        let me = agent.config().uav;
        let eps = 0.25 * self.dt;
        let (t0, t1) = self.span;
        let mut candidates: Vec<(UavId, u64)> = Vec::new();
        for (r, m) in &inbox.reports {
            let from = self.applied.get(r).map_or(0, |s| s + 1);
            for (seq, env) in m.range(from..) {
                if let Body::ObstacleReport(rep) = &env.body
                    && rep.sensed_sim_s > t0 + eps
                    && rep.sensed_sim_s <= t1 + eps
                {
                    candidates.push((*r, *seq));
                }
            }
        }
        for key in candidates {
            let (r, seq) = key;
            let Some(env) = inbox.reports.get_mut(&r).and_then(|m| m.remove(&seq)) else {
                continue;
            };
            let Some(report) = report_input(&env, &self.names, self.grid) else {
                continue;
            };
            if self.last_key.is_some_and(|k| key < k) {
                self.out_of_order = true;
                if self.snapshot.is_none() {
                    tracing::warn!(
                        uav = me,
                        ?key,
                        "obstacle report applied out of barrier order"
                    );
                }
            }
            if self.snapshot.is_none() && !self.out_of_order && self.may_be_preceded(me, r, inbox) {
                let began = Instant::now();
                self.snapshot = Some((Box::new(agent.clone()), self.applied.clone()));
                tracing::debug!(
                    uav = me,
                    snapshot_ms = began.elapsed().as_secs_f64() * 1e3,
                    "snapshot before an early application"
                );
            }
            let began = Instant::now();
            let outs = agent.handle(AgentInput::Report(report));
            let replanned = outs.iter().any(|o| matches!(o, AgentOutput::Replanned(_)));
            tracing::debug!(
                uav = me,
                reporter = r,
                seq,
                replanned,
                apply_ms = began.elapsed().as_secs_f64() * 1e3,
                "applied a report while waiting"
            );
            if self.snapshot.is_some() {
                self.held.extend(outs);
                self.since_snapshot.push(env.clone());
            } else {
                emit(out, agent, &outs, t1, &mut Emitted::default(), &self.names)?;
            }
            out.send(
                t1,
                ReportApplied {
                    uav: me,
                    report: MessageRef::to(&env.header),
                    via_field_version: None,
                    replanned,
                },
            )?;
            self.acked.insert(key);
            self.applied.insert(r, seq);
            self.last_key = Some(self.last_key.map_or(key, |k| k.max(key)));
        }
        Ok(())
    }

    /// At the barrier of `step`: keeps what was applied early when it was in barrier
    /// order (or restores the snapshot and re-applies it all in order), then applies
    /// the barrier's reports not applied yet. Starts the next tick afresh.
    fn commit(
        &mut self,
        agent: &mut Agent,
        inbox: &mut Inbox,
        step: &Step,
        out: &mut Outbox,
        t0: f64,
    ) -> Result<(), RunError> {
        let me = agent.config().uav;
        let mut due = barrier_reports(me, inbox, step, &self.applied);
        let late = |e: &Envelope| self.last_key.is_some_and(|k| report_key(e) < k);
        let rollback = self.out_of_order || due.iter().any(late);
        match self.snapshot.take() {
            Some((saved, saved_applied)) if rollback => {
                tracing::debug!(
                    uav = me,
                    t = t0,
                    "reports arrived out of order; re-applied in order"
                );
                *agent = *saved;
                self.applied = saved_applied;
                self.held.clear();
                due.append(&mut self.since_snapshot);
            }
            _ => {
                if rollback {
                    tracing::warn!(
                        uav = me,
                        t = t0,
                        "obstacle reports applied out of barrier order"
                    );
                }
                let held = std::mem::take(&mut self.held);
                emit(out, agent, &held, t0, &mut Emitted::default(), &self.names)?;
            }
        }
        due.sort_by_key(report_key);
        for env in due {
            let key = report_key(&env);
            let Some(report) = report_input(&env, &self.names, self.grid) else {
                continue;
            };
            let e = handle(out, agent, AgentInput::Report(report), t0, &self.names)?;
            if !self.acked.contains(&key) {
                out.send(
                    t0,
                    ReportApplied {
                        uav: me,
                        report: MessageRef::to(&env.header),
                        via_field_version: None,
                        replanned: e.replanned,
                    },
                )?;
            }
            let seq = self.applied.entry(key.0).or_insert(key.1);
            *seq = (*seq).max(key.1);
        }
        *self = Self {
            names: std::mem::take(&mut self.names),
            grid: self.grid,
            applied: std::mem::take(&mut self.applied),
            agents: step.barrier.agents.clone(),
            tick: self.tick,
            span: self.span,
            dt: self.dt,
            ..Self::default()
        };
        Ok(())
    }
}

/// Hands `input` to the agent and publishes what it caused at `sim_s`.
fn handle(
    out: &mut Outbox,
    agent: &mut Agent,
    input: AgentInput,
    sim_s: f64,
    names: &[String],
) -> Result<Emitted, RunError> {
    let outs = agent.handle(input);
    let mut e = Emitted::default();
    emit(out, agent, &outs, sim_s, &mut e, names)?;
    Ok(e)
}

/// What a batch of agent outputs led to.
#[derive(Default)]
struct Emitted {
    replanned: bool,
    covered: Vec<Cell>,
    reports: u64,
    last_report_seq: Option<u64>,
}

/// Publishes what the agent produced: obstacle reports and planning records; keeps
/// covered cells for the tick's telemetry.
fn emit(
    out: &mut Outbox,
    agent: &mut Agent,
    outs: &[AgentOutput],
    sim_s: f64,
    e: &mut Emitted,
    names: &[String],
) -> Result<(), RunError> {
    let me = agent.config().uav;
    for o in outs {
        match o {
            AgentOutput::Report(r) => {
                if !r.added.is_empty() || !r.cleared.is_empty() {
                    let env = out.send(
                        sim_s,
                        protocol::msg::ObstacleReport {
                            reporter: me,
                            added: region_of(&r.added),
                            cleared: region_of(&r.cleared),
                            sensed_sim_s: r.sensed_s,
                            motion: ObstacleMotion::Static,
                        },
                    )?;
                    e.reports += 1;
                    e.last_report_seq = Some(env.header.seq);
                }
                for m in &r.moving {
                    let env = out.send(
                        sim_s,
                        protocol::msg::ObstacleReport {
                            reporter: me,
                            added: region_of(&m.cells),
                            cleared: Region::new(),
                            sensed_sim_s: r.sensed_s,
                            motion: ObstacleMotion::Moving {
                                velocity: [m.velocity.x, m.velocity.y],
                                position: arr(m.position),
                                track: equipment_track(names, &m.name),
                            },
                        },
                    )?;
                    e.reports += 1;
                    e.last_report_seq = Some(env.header.seq);
                }
            }
            AgentOutput::Covered(c) => e.covered.extend_from_slice(&c.cells),
            AgentOutput::Replanned(rec) => {
                e.replanned = true;
                let inputs = protocol::codec::encode_value(&rec.request)?;
                let outputs = protocol::codec::encode_value(&rec.outcome)?;
                out.send(
                    sim_s,
                    PlanningRecord {
                        planner: IDSTAR_PLANNER.to_string(),
                        call_id: rec.request.call,
                        uav: Some(me),
                        inputs,
                        outputs,
                        duration_s: 0.0,
                    },
                )?;
            }
            AgentOutput::State(s) => {
                tracing::info!(uav = me, t = s.time_s, from = ?s.from, to = ?s.to, "{}", s.reason);
            }
            AgentOutput::Telemetry(_) => {}
        }
    }
    Ok(())
}

/// Planner name of ID* detour records in the log.
pub const IDSTAR_PLANNER: &str = "idstar.detour";

/// Equipment travels on the bus as its index in the scenario, so every agent tracks
/// one machine per index whatever the names.
fn equipment_track(names: &[String], name: &str) -> u32 {
    names
        .iter()
        .position(|n| n == name)
        .map_or(u32::MAX, |i| i as u32)
}

/// The scenario's name of a tracked machine (a made-up one for an unknown index).
fn equipment_name(names: &[String], track: u32) -> String {
    names
        .get(track as usize)
        .cloned()
        .unwrap_or_else(|| format!("unknown machine {track}"))
}

fn telemetry(
    agent: &Agent,
    metrics: &TrackMetrics,
    covered: Vec<Cell>,
    altitude_m: f64,
    step: StepDone,
) -> Telemetry {
    let t = agent.telemetry();
    let u = agent.uav();
    Telemetry {
        uav: t.uav,
        position: arr(t.position),
        altitude_m,
        velocity: [t.velocity.x, t.velocity.y],
        heading_rad: t.heading_rad,
        battery: t.battery_fraction.clamp(0.0, 1.0),
        plan_version: t.plan_version,
        progress_m: u.progress_m,
        covered: region_of(&covered),
        state: flight_state(t.state),
        min_clearance_m: if metrics.min_clearance_m.is_finite() {
            metrics.min_clearance_m
        } else {
            f64::MAX
        },
        distance_m: t.distance_m,
        energy_j: t.energy_j,
        step: Some(step),
    }
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use field_model::Grid;
    use protocol::transport::inproc::InProcessHub;

    /// An agent flying east along y = 30.5 over an open 200 x 60 field.
    fn flying_agent() -> Agent {
        let config = AgentConfig::new(0, 1.0, std::f64::consts::FRAC_PI_6, 1.5);
        let grid = Grid::new(200, 60, 1.0).unwrap();
        let mut agent = Agent::new(config, grid, Point::new(5.5, 30.5), 0.0).unwrap();
        agent.handle(AgentInput::Plan(RoutePlan {
            plan_version: 1,
            route: vec![Point::new(5.5, 30.5), Point::new(195.5, 30.5)],
            critical_nodes: vec![],
        }));
        assert_eq!(agent.state(), AgentState::Flying);
        agent
    }

    /// A static report by `reporter` of a block across the route at `x0`.
    fn report(fleet: &FleetId, reporter: UavId, x0: u32) -> Envelope {
        let mut stamper = protocol::msg::Stamper::new(fleet, &sender::uav(reporter)).unwrap();
        let cells = (x0..x0 + 4).flat_map(|x| (28..33).map(move |y| [x, y]));
        stamper.stamp_at(
            0.25,
            1,
            protocol::msg::ObstacleReport {
                reporter,
                added: Region::from_cells(cells),
                cleared: Region::new(),
                sensed_sim_s: 0.25,
                motion: ObstacleMotion::Static,
            },
        )
    }

    fn receive(inbox: &mut Inbox, env: &Envelope) {
        accept(0, inbox, &protocol::codec::encode(env).unwrap());
    }

    struct Run {
        agent: Agent,
        acks: usize,
        records: usize,
    }

    /// An agent that has flown tick 1 receives `arrivals` one by one while it waits
    /// (applying them as they come when `early`), then the barrier of tick 2 naming
    /// them. Returns the agent after the barrier and what it sent.
    fn wait_and_commit(arrivals: &[&Envelope], early_too: bool) -> Run {
        let fleet = FleetId::new("early").unwrap();
        let hub = InProcessHub::new();
        let transport: Arc<dyn Transport> = Arc::new(hub.transport());
        let seen = transport
            .subscribe(&topic::all(&fleet))
            .expect("subscribes");
        let mut out = Outbox::new(
            transport.clone(),
            protocol::msg::Stamper::new(&fleet, "uav-0").unwrap(),
        );
        let mut agent = flying_agent();
        let mut inbox = Inbox::default();
        let mut early = EarlyReports {
            agents: vec![0, 1, 2],
            ..EarlyReports::new(Vec::new(), (200, 60))
        };
        early.flown(1, 0.0, 0.25, 0.05);
        for env in arrivals {
            receive(&mut inbox, env);
            if !early_too {
                continue;
            }
            early.apply(&mut agent, &mut inbox, &mut out).unwrap();
        }
        let step = Step {
            tick: 2,
            step_s: 0.25,
            barrier: protocol::msg::Barrier {
                agents: vec![0, 1, 2],
                plans: vec![],
                field_version: 0,
                reports: arrivals
                    .iter()
                    .map(|e| (report_key(e).0, e.header.seq))
                    .collect(),
            },
            peers: vec![],
        };
        early
            .commit(&mut agent, &mut inbox, &step, &mut out, 0.25)
            .unwrap();
        let (mut acks, mut records) = (0, 0);
        while let Some(d) = seen.try_recv().unwrap() {
            match protocol::codec::decode(&d.payload).unwrap().body {
                Body::ReportApplied(_) => acks += 1,
                Body::PlanningRecord(_) => records += 1,
                _ => {}
            }
        }
        Run {
            agent,
            acks,
            records,
        }
    }

    #[test]
    fn reports_applied_early_in_any_order_leave_the_agent_as_the_barrier_would() {
        let fleet = FleetId::new("early").unwrap();
        let (a, b) = (report(&fleet, 1, 120), report(&fleet, 2, 150));
        let at_barrier = wait_and_commit(&[&b, &a], false);
        let reference = format!("{:?}", at_barrier.agent);
        // In order: uav-2's report could still be preceded (uav-1 has not finished
        // its tick), so it is applied on a snapshot that is kept.
        let in_order = wait_and_commit(&[&a, &b], true);
        assert_eq!(format!("{:?}", in_order.agent), reference);
        // Out of order: the snapshot is restored and both re-applied in order.
        let reversed = wait_and_commit(&[&b, &a], true);
        assert_eq!(format!("{:?}", reversed.agent), reference);
        // Each report acknowledged exactly once, and the replans published once.
        for run in [&at_barrier, &in_order, &reversed] {
            assert_eq!(run.acks, 2);
            assert!(
                run.records >= 1,
                "the block across the route makes it replan"
            );
        }
        assert_eq!(in_order.records, at_barrier.records);
        assert_eq!(reversed.records, at_barrier.records);
    }
}
