//! The coordinator process's loop over a [`Transport`]: owns the known field, plans
//! with the EGA, drives the lock-step clock, merges obstacle reports, tracks coverage,
//! replans, reassigns the work of agents that vanish, decides completion and writes
//! the mission report (docs/RUNTIME.md).
//!
//! This is the only part of the crate that touches the bus, files and the wall clock.

use crate::fleet::{FleetPlan, FleetPlanInput, Mission, UavPlan, plan_fleet};
use crate::partition::NO_REGION;
use crate::replan::replan_remainder;
use field_model::dynamic::DynamicField;
use field_model::{Cell, Grid, Point};
use protocol::log::{Recorder, RecorderHandle, RecorderOptions};
use protocol::msg::{
    Barrier, Body, Clock, Coverage, FieldMap, FieldUpdate, FlightState, MessageRef, MissionPhase,
    MissionStatus, MissionSummary, ObstacleMotion, PeerFix, Plan, PlanReason, PlanningRecord,
    Region, ScenarioText, Step, Telemetry, UavCoverage, UavId, UavSummary,
};
use protocol::topic::{self, FleetId, sender};
use protocol::transport::{LivelinessEvent, Outbox, Subscription, Transport};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Planner name of the initial fleet plan in the log.
pub const EGA_FLEET_PLANNER: &str = "ega.fleet";
/// Planner name of a remainder replan in the log.
pub const EGA_REMAINDER_PLANNER: &str = "ega.remainder";
/// Shortest simulated time between two global replans of one UAV, seconds.
pub const GLOBAL_REPLAN_INTERVAL_S: f64 = 5.0;
/// How long a UAV must have reported Done before its region's uncovered cells are
/// replanned for it, seconds (its last covered cells arrive with its telemetry).
pub const CLEANUP_AFTER_DONE_S: f64 = 1.0;
/// A UAV that has held Unsafe this long (no safe route from where it is, say inside a
/// block of crop that grew past the flight floor) hands its uncovered cells to the
/// others, as a lost one does, simulated seconds.
pub const STUCK_UNSAFE_S: f64 = 60.0;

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
        }
    }
}

/// The default lock-step tick: a quarter of the time a UAV takes to cross a cell, at
/// least 0.25 s and at most 5 s (an orchard at 1 m cells ticks at 0.25 s; the paper's
/// 500 m cells at 5 s). Agents fly it in 0.05 s sub-steps either way.
pub fn default_step_s(scenario: &scenarios::Scenario) -> f64 {
    let v = scenario.fleet().cruise_speed_mps.max(0.1);
    (scenario.field().cell_size_m / v / 4.0).clamp(0.25, 5.0)
}

/// What stops a coordinator.
#[derive(Debug, Error)]
pub enum RunError {
    /// The bus or the log failed.
    #[error("transport: {0}")]
    Transport(#[from] protocol::Error),
    /// Planning failed (e.g. a start inside an obstacle).
    #[error("planning: {0}")]
    Plan(#[from] crate::error::PlanError),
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

/// One UAV's line of the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UavReport {
    /// UAV id.
    pub uav: UavId,
    /// Distance flown, metres.
    pub distance_m: f64,
    /// Energy used, joules.
    pub energy_j: f64,
    /// Local (ID*) replanning calls.
    pub replans: u64,
    /// Obstacle reports it sent.
    pub obstacle_reports: u64,
    /// Cells it covered (of the cells to cover).
    pub covered_cells: u64,
    /// Smallest true clearance, metres (none when nothing was in measuring range).
    pub min_clearance_m: Option<f64>,
    /// Largest heading change per cell length flown, radians.
    pub max_turn_rad: f64,
    /// Stop-and-turn corners flown.
    pub stop_turns: u64,
    /// Contacts with obstacles.
    pub collisions: u64,
    /// Final state.
    pub final_state: String,
    /// Whether it vanished during the mission.
    pub lost: bool,
    /// Messages it published.
    pub messages_published: u64,
}

/// The mission report (DESIGN.md section 5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MissionReport {
    /// Scenario name.
    pub scenario: String,
    /// Transport it flew over.
    pub transport: String,
    /// "completed" or "failed".
    pub outcome: String,
    /// Why it failed, if it did.
    pub failure: Option<String>,
    /// Mission kind.
    pub mission: String,
    /// Covered / reachable free cells of the known G' at the end (CONVENTIONS.md).
    pub coverage_fraction: f64,
    /// Cells to cover at the end.
    pub cells_to_cover: u64,
    /// Of those, covered.
    pub cells_covered: u64,
    /// Covered share of all free cells of G (the margin band included).
    pub coverage_fraction_of_free: f64,
    /// Contacts with obstacles (true world) plus UAV pairs closer than the collision
    /// distance.
    pub collisions: u64,
    /// Smallest true clearance to an obstacle over the mission, metres (none when no
    /// obstacle was ever within the agents' measuring range).
    pub min_clearance_m: Option<f64>,
    /// The safety margin, metres.
    pub margin_m: f64,
    /// Largest heading change per cell length flown, radians.
    pub max_turn_rad: f64,
    /// The turn limit, radians.
    pub max_turn_limit_rad: f64,
    /// Stop-and-turn corners flown (where no curve within the limit existed).
    pub stop_turns: u64,
    /// Smallest distance between two UAVs, metres (none with a single UAV).
    pub min_separation_m: Option<f64>,
    /// The separation radius the agents keep from each other, metres: a smaller
    /// `min_separation_m` is not a collision but a planning lapse worth a look.
    pub separation_radius_m: f64,
    /// Per UAV.
    pub per_uav: Vec<UavReport>,
    /// Replans: local (ID*) plus global (EGA remainder).
    pub replans: u64,
    /// Global EGA replans.
    pub global_replans: u64,
    /// Obstacle reports sent by agents.
    pub obstacle_reports: u64,
    /// Messages published by every process.
    pub messages_published: u64,
    /// Wire messages in the log.
    pub messages_logged: u64,
    /// Simulated duration, seconds.
    pub sim_duration_s: f64,
    /// Wall duration from the first hello to the end, seconds.
    pub wall_s: f64,
    /// Wall time of the initial plan, seconds.
    pub planning_s: f64,
    /// Lock-step ticks.
    pub ticks: u64,
    /// The log file.
    pub log: Option<PathBuf>,
}

/// A figure that is only defined when something was measured (JSON has no infinity).
fn finite(v: f64) -> Option<f64> {
    (v.is_finite() && v < f64::MAX).then_some(v)
}

fn arr(p: Point) -> [f64; 2] {
    [p.x, p.y]
}

fn pt(p: [f64; 2]) -> Point {
    Point::new(p[0], p[1])
}

fn region_of(cells: &[Cell]) -> Region {
    Region::from_cells(cells.iter().map(|c| [c.x, c.y]))
}

fn cells_of(region: &Region, g: &Grid) -> Vec<Cell> {
    region
        .cells()
        .filter(|c| c[0] < g.width() && c[1] < g.height())
        .map(|c| Cell::new(c[0], c[1]))
        .collect()
}

/// A plan message from a UAV plan: critical nodes become indices into the route.
fn plan_message(
    u: &UavPlan,
    version: u64,
    field_version: u64,
    reason: PlanReason,
    region: Region,
) -> Plan {
    let mut nodes = Vec::new();
    let mut from = 0usize;
    for c in &u.critical_nodes {
        if let Some(i) = u.route[from..].iter().position(|p| (p - c).norm() < 1e-9) {
            let idx = from + i;
            if nodes.last().is_none_or(|&l: &u32| (idx as u32) > l) {
                nodes.push(idx as u32);
            }
            from = idx;
        }
    }
    Plan {
        plan_version: version,
        uav: u.uav as UavId,
        field_version,
        reason,
        route: u.route.iter().map(|p| arr(*p)).collect(),
        critical_nodes: nodes,
        region,
        length_m: u.length_m,
        energy_j: u.energy_j,
    }
}

/// What the coordinator knows of one agent.
#[derive(Clone, Debug)]
struct AgentView {
    uav: UavId,
    alive: bool,
    last: Option<Telemetry>,
    plan_version: u64,
    /// Plan version for which a cleanup replan was already tried after Done.
    cleanup_tried: BTreeSet<u64>,
    cleanups: u32,
    /// Consecutive ticks it reported Done.
    done_ticks: u32,
    /// Consecutive ticks it reported Unsafe.
    unsafe_ticks: u32,
    /// Simulated time of its last global replan.
    last_global_replan_s: f64,
    /// A global replan is wanted (the map changed under its route).
    replan_wanted: bool,
    last_report_seq: Option<u64>,
    /// Header sequence number of the latest obstacle report received from it.
    received_report_seq: Option<u64>,
    final_count: Option<u64>,
}

/// Everything the coordinator listens to, through one queue.
struct Inputs {
    all: Subscription,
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
    let recorder: Option<RecorderHandle> = match &cfg.log {
        Some(path) => Some(Recorder::spawn(
            transport.clone(),
            fleet,
            path,
            RecorderOptions::default(),
        )?),
        None => None,
    };
    let inputs = Inputs {
        all: protocol::transport::subscribe_many(
            transport.as_ref(),
            &[
                topic::all_hellos(fleet),
                topic::all_telemetry(fleet),
                topic::all_obstacles(fleet),
            ],
        )?,
    };
    let watch = transport.watch_liveliness(&topic::all_liveliness(fleet))?;
    // Advertise what the coordinator publishes later, so agents are connected to a
    // topic before its first message (a field update after the first report).
    let mut later = vec![
        topic::field_update(fleet),
        topic::coverage(fleet),
        topic::clock(fleet),
        topic::planning(fleet, sender::COORDINATOR)?,
    ];
    later.extend((0..scenario.fleet().count).map(|u| topic::plan(fleet, u as UavId)));
    for t in &later {
        transport.advertise(t)?;
    }
    let mut out = Outbox::new(
        transport.clone(),
        protocol::msg::Stamper::new(fleet, sender::COORDINATOR)?,
    );
    let _token = transport.declare_token(&topic::liveliness(fleet, sender::COORDINATOR)?)?;
    out.send(
        0.0,
        MissionStatus {
            phase: MissionPhase::Planning,
            summary: None,
        },
    )?;

    // 1. Wait for every agent's hello.
    let expected: Vec<UavId> = match &scenario.mission().kind {
        scenarios::MissionKind::Coverage => (0..scenario.fleet().starts.len() as UavId).collect(),
        scenarios::MissionKind::PointToPoint { .. } => vec![0],
    };
    let started = Instant::now();
    let mut hello: BTreeSet<UavId> = BTreeSet::new();
    let mut last_scenario: Option<Instant> = None;
    while hello.len() < expected.len() {
        // Agents started without the file take the scenario from here.
        if last_scenario.is_none_or(|t| t.elapsed() >= Duration::from_millis(500)) {
            out.send(
                0.0,
                ScenarioText {
                    origin: scenario.origin().to_string(),
                    text: scenario.text().to_string(),
                },
            )?;
            last_scenario = Some(Instant::now());
        }
        if stop.load(Ordering::Relaxed) {
            return Err(RunError::Stopped);
        }
        if started.elapsed() > cfg.wait_timeout {
            let missing: Vec<String> = expected
                .iter()
                .filter(|u| !hello.contains(u))
                .map(|u| sender::uav(*u))
                .collect();
            return Err(RunError::Timeout(
                cfg.wait_timeout,
                format!("hello from {}", missing.join(", ")),
            ));
        }
        if let Some(d) = inputs.all.recv_timeout(Duration::from_millis(100))?
            && let Ok(env) = protocol::codec::decode(&d.payload)
            && let Body::AgentHello(h) = env.body
            && expected.contains(&h.uav)
            && hello.insert(h.uav)
        {
            tracing::info!(uav = h.uav, host = %h.host, pid = h.pid, "agent joined");
        }
    }
    let wall_start = Instant::now();

    // 2. The known field and the initial plan.
    let mut known_events: DynamicField = scenario.known_field();
    // Known equipment moves every tick; agents sense it. The map the EGA plans on
    // holds what stays: static obstacles, crops and obstructions.
    known_events.equipment.clear();
    known_events.invalidate();
    let mut input = FleetPlanInput::from_scenario(scenario)?;
    let mut field_version = 0u64;
    out.send(0.0, field_map(&input.grid, field_version))?;
    let t_plan = Instant::now();
    tracing::info!(
        uavs = input.starts.len(),
        cells = input.grid.len(),
        "planning every route with the EGA"
    );
    let mut plan = plan_fleet(&input, None)?;
    let planning_s = t_plan.elapsed().as_secs_f64();
    tracing::info!(planning_s, "plans ready");
    record(
        &mut out,
        0.0,
        EGA_FLEET_PLANNER,
        0,
        None,
        &input,
        &plan,
        planning_s,
    )?;
    let mut calls = 1u64;
    let mut agents: BTreeMap<UavId, AgentView> = expected
        .iter()
        .map(|&u| {
            (
                u,
                AgentView {
                    uav: u,
                    alive: true,
                    last: None,
                    plan_version: 0,
                    cleanup_tried: BTreeSet::new(),
                    cleanups: 0,
                    done_ticks: 0,
                    unsafe_ticks: 0,
                    last_global_replan_s: f64::NEG_INFINITY,
                    replan_wanted: false,
                    last_report_seq: None,
                    received_report_seq: None,
                    final_count: None,
                },
            )
        })
        .collect();
    for u in &plan.uavs {
        let id = u.uav as UavId;
        let region = region_of(&plan.partition.region_cells(u.uav));
        out.send(
            0.0,
            plan_message(u, 1, field_version, PlanReason::Initial, region),
        )?;
        if let Some(a) = agents.get_mut(&id) {
            a.plan_version = 1;
        }
    }
    out.send(
        0.0,
        MissionStatus {
            phase: MissionPhase::Running,
            summary: None,
        },
    )?;

    let point_to_point = matches!(input.mission, Mission::PointToPoint { .. });
    let grid_free_total = input.grid.free_count() as u64;
    let free_at_start: Vec<bool> = (0..input.grid.len())
        .map(|i| input.grid.is_free_index(i))
        .collect();
    let mut covered = vec![false; input.grid.len()];
    let mut covered_by: BTreeMap<UavId, u64> = BTreeMap::new();
    let mut pending_reports: Vec<(MessageRef, protocol::msg::ObstacleReport)> = Vec::new();
    let mut tick_covered: BTreeMap<UavId, Vec<Cell>> = BTreeMap::new();
    let mut global_replans = 0u64;
    let max_sim_s = scenario.mission().max_sim_s;
    let collision_distance_m = 0.5 * scenario.fleet().safety_margin_m.max(input.grid.cell_size());
    let mut uav_collisions = 0u64;
    let mut min_separation = f64::INFINITY;
    // Where the closest approach was: time, the pair, and its midpoint.
    let mut min_separation_at: Option<(f64, UavId, UavId, Point)> = None;
    let mut tick = 0u64;
    let mut failure: Option<String> = None;
    let mut gp = input.refined()?;
    let mut sim_s = 0.0;
    let mut reassigned: BTreeSet<UavId> = BTreeSet::new();
    let mut last_progress_log = Instant::now();
    // Wall time of the first tick: tick k is released no earlier than its
    // simulated start / time factor after it.
    let mut pace: Option<Instant> = None;

    // 3. Lock-step ticks.
    loop {
        if stop.load(Ordering::Relaxed) {
            return Err(RunError::Stopped);
        }
        tick += 1;
        let t0 = (tick - 1) as f64 * cfg.step_s;
        let live: Vec<UavId> = agents.values().filter(|a| a.alive).map(|a| a.uav).collect();
        if live.is_empty() {
            failure = Some("every agent vanished".into());
            break;
        }
        let barrier = Barrier {
            plans: agents
                .values()
                .filter(|a| a.alive)
                .map(|a| (a.uav, a.plan_version))
                .collect(),
            field_version,
            reports: agents
                .values()
                .filter_map(|a| a.last_report_seq.map(|s| (a.uav, s)))
                .collect(),
            agents: live.clone(),
        };
        // The telemetry that closed the previous tick, relayed to every agent.
        let peers: Vec<PeerFix> = agents
            .values()
            .filter(|a| a.alive)
            .filter_map(|a| a.last.as_ref())
            .filter(|t| t.step.as_ref().is_some_and(|s| s.tick + 1 == tick))
            .map(PeerFix::of)
            .collect();
        pace_to(&mut pace, t0, cfg.time_factor, stop)?;
        out.send(
            t0,
            Clock {
                sim_time_s: t0,
                time_factor: cfg.time_factor,
                paused: false,
                step: Some(Step {
                    tick,
                    step_s: cfg.step_s,
                    barrier,
                    peers,
                }),
            },
        )?;
        // Wait for every live agent's telemetry closing this tick.
        let mut done: BTreeSet<UavId> = BTreeSet::new();
        let mut telemetry_in: BTreeSet<UavId> = BTreeSet::new();
        let since = Instant::now();
        while live.iter().any(|u| !done.contains(u) && agents[u].alive) {
            if stop.load(Ordering::Relaxed) {
                return Err(RunError::Stopped);
            }
            while let Some(ev) = watch.try_recv()? {
                if let LivelinessEvent::Vanished(key) = ev
                    && let Some(u) = key.rsplit('/').next().and_then(sender::parse_uav)
                    && let Some(a) = agents.get_mut(&u)
                    && a.alive
                {
                    tracing::warn!(uav = u, sim_s = t0, "agent vanished");
                    a.alive = false;
                }
            }
            if since.elapsed() > cfg.wait_timeout {
                for u in &live {
                    if !done.contains(u)
                        && let Some(a) = agents.get_mut(u)
                    {
                        tracing::warn!(
                            uav = u,
                            tick,
                            "agent did not finish the tick in time; dropping it"
                        );
                        a.alive = false;
                    }
                }
                break;
            }
            let Some(d) = inputs.all.recv_timeout(Duration::from_millis(20))? else {
                continue;
            };
            let Ok(env) = protocol::codec::decode(&d.payload) else {
                tracing::warn!("dropped an undecodable message on {}", d.topic);
                continue;
            };
            match env.body {
                Body::ObstacleReport(r) => {
                    if let Some(a) = agents.get_mut(&r.reporter) {
                        a.received_report_seq = Some(
                            a.received_report_seq
                                .map_or(env.header.seq, |s| s.max(env.header.seq)),
                        );
                    }
                    pending_reports.push((MessageRef::to(&env.header), r));
                }
                Body::Telemetry(t) => {
                    if let Some(step) = &t.step
                        && step.tick == tick
                        && let Some(a) = agents.get_mut(&t.uav)
                    {
                        a.last_report_seq = step.last_report_seq.or(a.last_report_seq);
                        tick_covered.insert(t.uav, cells_of(&t.covered, &input.grid));
                        if t.state == FlightState::Done {
                            a.done_ticks += 1;
                        } else {
                            a.done_ticks = 0;
                        }
                        if t.state == FlightState::Unsafe {
                            a.unsafe_ticks += 1;
                        } else {
                            a.unsafe_ticks = 0;
                        }
                        a.last = Some(t.clone());
                        telemetry_in.insert(t.uav);
                    }
                }
                _ => {}
            }
            // A tick is done for an agent once its telemetry is in and so is every
            // obstacle report it says it sent (they travel on another topic).
            for u in &telemetry_in {
                if let Some(a) = agents.get(u)
                    && a.last_report_seq
                        .is_none_or(|s| a.received_report_seq.is_some_and(|r| r >= s))
                {
                    done.insert(*u);
                }
            }
        }
        sim_s = t0 + cfg.step_s;
        // Credit covered cells and merge reports in UAV order, not arrival order, so
        // the report's figures do not depend on scheduling.
        for (uav, cells) in std::mem::take(&mut tick_covered) {
            for c in cells {
                let i = input.grid.index(c);
                if !covered[i] {
                    covered[i] = true;
                    *covered_by.entry(uav).or_default() += 1;
                }
            }
        }
        pending_reports.sort_by_key(|(r, rep)| (rep.reporter, r.seq));

        // Separation between airborne UAVs at this instant (a UAV whose route is
        // complete has landed where it ended; it takes off again with a new plan).
        let positions: Vec<(UavId, Point)> = agents
            .values()
            .filter(|a| a.alive)
            .filter(|a| {
                a.last
                    .as_ref()
                    .is_some_and(|t| t.state != FlightState::Done)
            })
            .filter_map(|a| a.last.as_ref().map(|t| (a.uav, pt(t.position))))
            .collect();
        for i in 0..positions.len() {
            for j in i + 1..positions.len() {
                let d = (positions[i].1 - positions[j].1).norm();
                if d < min_separation {
                    min_separation = d;
                    let mid = positions[i].1 + (positions[j].1 - positions[i].1) * 0.5;
                    min_separation_at = Some((sim_s, positions[i].0, positions[j].0, mid));
                }
                if d < collision_distance_m {
                    uav_collisions += 1;
                }
            }
        }

        // Merge static obstacle reports and known events into the map.
        let mut changes: BTreeMap<Cell, bool> = BTreeMap::new();
        let mut merged: Vec<MessageRef> = Vec::new();
        for (r, rep) in pending_reports.drain(..) {
            if !matches!(rep.motion, ObstacleMotion::Static) {
                continue;
            }
            for c in cells_of(&rep.added, &input.grid) {
                if input.grid.is_free(c) {
                    changes.insert(c, true);
                }
            }
            for c in cells_of(&rep.cleared, &input.grid) {
                if !input.grid.is_free(c) && known_events.base.is_free(c) {
                    changes.insert(c, false);
                }
            }
            merged.push(r);
        }
        for (c, obstacle) in known_events.changes_between(t0, sim_s) {
            changes.insert(c, obstacle);
        }
        let mut replanned: BTreeSet<UavId> = BTreeSet::new();
        if !changes.is_empty() {
            let list: Vec<(Cell, bool)> = changes.into_iter().collect();
            for &(c, b) in &list {
                input.grid.set_obstacle(c, b);
            }
            field_version += 1;
            let (added, cleared): (Vec<_>, Vec<_>) = list.iter().partition(|(_, b)| *b);
            out.send(
                sim_s,
                FieldUpdate {
                    field_version,
                    added: region_of(&added.iter().map(|(c, _)| *c).collect::<Vec<_>>()),
                    cleared: region_of(&cleared.iter().map(|(c, _)| *c).collect::<Vec<_>>()),
                    merged,
                },
            )?;
            gp = input.refined()?;
            let fc: Vec<crate::replan::FieldChange> = list
                .iter()
                .map(|&(cell, obstacle)| crate::replan::FieldChange {
                    cell,
                    obstacle,
                    time_s: sim_s,
                })
                .collect();
            if !point_to_point {
                let margin = scenario.fleet().safety_margin_m;
                for u in crate::replan::affected_uavs(&input.grid, &plan, &fc, margin) {
                    if let Some(a) = agents.get_mut(&(u as UavId))
                        && a.alive
                    {
                        a.replan_wanted = true;
                    }
                }
            }
        }

        // A map change under a route replans its region's remainder, at most once per
        // `GLOBAL_REPLAN_INTERVAL_S` per UAV (the agent detours locally meanwhile).
        for a in agents.values_mut().filter(|a| a.alive && a.replan_wanted) {
            if sim_s - a.last_global_replan_s >= GLOBAL_REPLAN_INTERVAL_S {
                a.replan_wanted = false;
                a.last_global_replan_s = sim_s;
                replanned.insert(a.uav);
            }
        }
        // Agents that vanished, or hold Unsafe for good: their uncovered cells go to
        // the nearest other agents.
        let lost: Vec<UavId> = agents
            .values()
            .filter(|a| !a.alive || a.unsafe_ticks as f64 * cfg.step_s >= STUCK_UNSAFE_S)
            .filter(|a| !reassigned.contains(&a.uav))
            .map(|a| a.uav)
            .collect();
        if !lost.is_empty() && !point_to_point {
            reassigned.extend(lost.iter().copied());
            let receivers = reassign(&mut plan, &gp, &agents, &lost, &reassigned, &covered);
            replanned.extend(receivers);
        }

        // Agents done with their route while cells of their region remain: clean up.
        if !point_to_point {
            for a in agents.values_mut().filter(|a| a.alive) {
                let Some(t) = &a.last else { continue };
                if t.state == FlightState::Done
                    && a.done_ticks as f64 * cfg.step_s >= CLEANUP_AFTER_DONE_S
                    && !a.cleanup_tried.contains(&a.plan_version)
                    && a.cleanups < 5
                    && region_uncovered(&plan, &gp, a.uav, &covered) > 0
                {
                    a.cleanup_tried.insert(a.plan_version);
                    a.cleanups += 1;
                    replanned.insert(a.uav);
                }
            }
        }

        // Replan the uncovered remainder of each affected region.
        for id in replanned {
            let Some(a) = agents.get(&id) else { continue };
            let Some(t) = &a.last else { continue };
            let position = pt(t.position);
            let done_cells: Vec<Cell> = covered
                .iter()
                .enumerate()
                .filter(|(_, c)| **c)
                .map(|(i, _)| input.grid.cell(i))
                .collect();
            // The replan and its record's encoding run at the lowest priority: they
            // only hold up the next tick, while agents applying a sensed obstacle
            // meanwhile must not queue behind them for a core.
            let replan = protocol::sched::in_background("ega-replan", || {
                let t_call = Instant::now();
                let result = replan_remainder(&input, &plan, id as usize, position, &done_cells);
                let duration_s = t_call.elapsed().as_secs_f64();
                result.map(|new_plan| {
                    let call = RemainderCall {
                        input: input.clone(),
                        previous: plan.clone(),
                        uav: id as usize,
                        position,
                        covered: region_of(&done_cells),
                    };
                    let record = protocol::codec::encode_value(&call).and_then(|inputs| {
                        Ok(PlanningRecord {
                            planner: EGA_REMAINDER_PLANNER.to_string(),
                            call_id: calls,
                            uav: Some(id),
                            inputs,
                            outputs: protocol::codec::encode_value(&new_plan)?,
                            duration_s,
                        })
                    });
                    (new_plan, record)
                })
            });
            let (new_plan, record) = match replan {
                Ok(p) => p,
                Err(e) => {
                    tracing::warn!(uav = id, "remainder replan failed: {e}");
                    continue;
                }
            };
            out.send(sim_s, record?)?;
            calls += 1;
            global_replans += 1;
            if let Some(np) = new_plan {
                let version = a.plan_version + 1;
                let region = region_of(&plan.partition.region_cells(id as usize));
                out.send(
                    sim_s,
                    plan_message(
                        &np,
                        version,
                        field_version,
                        PlanReason::FieldChanged,
                        region,
                    ),
                )?;
                if let Some(slot) = plan.uavs.iter_mut().find(|u| u.uav == id as usize) {
                    *slot = np;
                } else {
                    plan.uavs.push(np);
                }
                if let Some(a) = agents.get_mut(&id) {
                    a.plan_version = version;
                }
            }
        }

        // Coverage and completion.
        let (to_cover, done_cells) = coverage_of(&plan, &gp, &covered);
        if tick.is_multiple_of(4) {
            out.send(
                sim_s,
                coverage_message(&plan, &gp, &covered, &agents, to_cover, done_cells),
            )?;
        }
        if last_progress_log.elapsed() >= Duration::from_secs(5) {
            last_progress_log = Instant::now();
            tracing::info!(
                sim_s,
                tick,
                covered = done_cells,
                to_cover,
                live = agents.values().filter(|a| a.alive).count(),
                "flying"
            );
        }
        let all_done = agents.values().filter(|a| a.alive).all(|a| {
            a.last
                .as_ref()
                .is_some_and(|t| t.state == FlightState::Done)
        });
        if point_to_point {
            if all_done {
                break;
            }
        } else if done_cells >= to_cover
            || (all_done
                && agents
                    .values()
                    .filter(|a| a.alive)
                    .all(|a| a.cleanup_tried.contains(&a.plan_version) || a.cleanups >= 5))
        {
            if done_cells < to_cover {
                failure = Some(format!(
                    "{} of {} cells to cover were left uncovered when every UAV had finished",
                    to_cover - done_cells,
                    to_cover
                ));
            }
            break;
        }
        if sim_s >= max_sim_s {
            failure = Some(format!(
                "mission.max_sim_s = {max_sim_s} s reached with {done_cells} of {to_cover} cells covered"
            ));
            break;
        }
    }

    // 4. The end: status, the agents' last counts, the log drained, the report.
    let (to_cover, done_cells) = coverage_of(&plan, &gp, &covered);
    out.send(
        sim_s,
        coverage_message(&plan, &gp, &covered, &agents, to_cover, done_cells),
    )?;
    let per_uav: Vec<UavSummary> = agents
        .values()
        .map(|a| {
            let t = a.last.as_ref();
            UavSummary {
                uav: a.uav,
                distance_m: t.map_or(0.0, |t| t.distance_m),
                energy_j: t.map_or(0.0, |t| t.energy_j),
                replans: t.and_then(|t| t.step.as_ref()).map_or(0, |s| s.replans),
                covered_cells: covered_by.get(&a.uav).copied().unwrap_or(0),
                final_state: t.map_or(FlightState::Idle, |t| t.state),
            }
        })
        .collect();
    let fraction = if point_to_point {
        if failure.is_none() { 1.0 } else { 0.0 }
    } else if to_cover == 0 {
        1.0
    } else {
        done_cells as f64 / to_cover as f64
    };
    let step_of = |a: &AgentView| a.last.as_ref().and_then(|t| t.step.clone());
    let collisions = uav_collisions
        + agents
            .values()
            .filter_map(step_of)
            .map(|s| s.collisions)
            .sum::<u64>();
    if failure.is_none() && collisions > 0 {
        failure = Some(format!(
            "{collisions} collisions (contact with an obstacle, or two UAVs closer than {collision_distance_m:.2} m)"
        ));
    }
    let phase = match &failure {
        None => MissionPhase::Completed,
        Some(r) => MissionPhase::Failed { reason: r.clone() },
    };
    let summary = MissionSummary {
        coverage_fraction: fraction,
        collisions,
        min_clearance_m: agents
            .values()
            .filter_map(|a| a.last.as_ref().map(|t| t.min_clearance_m))
            .fold(f64::INFINITY, f64::min),
        max_turn_rad: agents
            .values()
            .filter_map(step_of)
            .map(|s| s.max_turn_rad)
            .fold(0.0, f64::max),
        per_uav: per_uav.clone(),
        replans: global_replans
            + agents
                .values()
                .filter_map(step_of)
                .map(|s| s.replans)
                .sum::<u64>(),
        obstacle_reports: agents
            .values()
            .filter_map(step_of)
            .map(|s| s.obstacle_reports)
            .sum(),
        messages_published: out.published() + 1,
        sim_duration_s: sim_s,
        wall_s: wall_start.elapsed().as_secs_f64(),
    };
    out.send(
        sim_s,
        MissionStatus {
            phase: phase.clone(),
            summary: Some(summary.clone()),
        },
    )?;
    tracing::info!(
        ?phase,
        min_separation_m = finite(min_separation),
        min_separation_at = ?min_separation_at,
        "mission over; waiting for the agents' last messages"
    );
    let drain_start = Instant::now();
    // An agent's last telemetry may still be queued when its token vanishes: a
    // vanished agent gets a short grace before it is taken as gone.
    let mut vanished_at: BTreeMap<UavId, Instant> = BTreeMap::new();
    let grace = Duration::from_millis(500);
    loop {
        let waiting = agents.values().any(|a| {
            a.alive
                && a.final_count.is_none()
                && vanished_at.get(&a.uav).is_none_or(|t| t.elapsed() < grace)
        });
        if !waiting || drain_start.elapsed() >= cfg.drain_timeout {
            break;
        }
        while let Some(ev) = watch.try_recv()? {
            if let LivelinessEvent::Vanished(key) = ev
                && let Some(u) = key.rsplit('/').next().and_then(sender::parse_uav)
            {
                vanished_at.entry(u).or_insert_with(Instant::now);
            }
        }
        if let Some(d) = inputs.all.recv_timeout(Duration::from_millis(20))?
            && let Ok(env) = protocol::codec::decode(&d.payload)
            && let Body::Telemetry(t) = env.body
            && let Some(step) = &t.step
            && step.last
            && let Some(a) = agents.get_mut(&t.uav)
        {
            a.final_count = Some(step.messages_published);
            a.last = Some(t.clone());
        }
    }
    // Agents that vanished: the messages they published are the ones we saw counted
    // in their last telemetry (+ that telemetry itself).
    let agent_published: u64 = agents
        .values()
        .map(|a| {
            a.final_count.unwrap_or_else(|| {
                a.last
                    .as_ref()
                    .and_then(|t| t.step.as_ref())
                    .map_or(0, |s| s.messages_published + 1)
            })
        })
        .sum();
    let coordinator_published = out.published();
    let messages_published = coordinator_published + agent_published;
    let messages_logged = match recorder {
        Some(r) => {
            r.wait_logged(messages_published, cfg.drain_timeout);
            let stats = r.stop()?;
            stats.messages_logged
        }
        None => 0,
    };
    let wall_s = wall_start.elapsed().as_secs_f64();
    let report = MissionReport {
        scenario: scenario.name().to_string(),
        transport: cfg.transport_name.clone(),
        outcome: if failure.is_none() {
            "completed"
        } else {
            "failed"
        }
        .into(),
        failure: failure.clone(),
        mission: if point_to_point {
            "point_to_point"
        } else {
            "coverage"
        }
        .into(),
        coverage_fraction: fraction,
        cells_to_cover: to_cover,
        cells_covered: done_cells,
        coverage_fraction_of_free: if grid_free_total == 0 {
            1.0
        } else {
            covered
                .iter()
                .enumerate()
                .filter(|(i, c)| **c && free_at_start[*i])
                .count() as f64
                / grid_free_total as f64
        },
        collisions: summary.collisions,
        min_clearance_m: finite(summary.min_clearance_m),
        margin_m: scenario.fleet().safety_margin_m,
        max_turn_rad: summary.max_turn_rad,
        max_turn_limit_rad: scenario.fleet().max_turn_rad(),
        stop_turns: agents
            .values()
            .filter_map(step_of)
            .map(|s| s.stop_turns)
            .sum(),
        min_separation_m: finite(min_separation),
        separation_radius_m: scenario.planner().idstar.separation_radius_m,
        per_uav: agents
            .values()
            .map(|a| {
                let t = a.last.as_ref();
                let s = step_of(a);
                UavReport {
                    uav: a.uav,
                    distance_m: t.map_or(0.0, |t| t.distance_m),
                    energy_j: t.map_or(0.0, |t| t.energy_j),
                    replans: s.as_ref().map_or(0, |s| s.replans),
                    obstacle_reports: s.as_ref().map_or(0, |s| s.obstacle_reports),
                    covered_cells: covered_by.get(&a.uav).copied().unwrap_or(0),
                    min_clearance_m: t.and_then(|t| finite(t.min_clearance_m)),
                    max_turn_rad: s.as_ref().map_or(0.0, |s| s.max_turn_rad),
                    stop_turns: s.as_ref().map_or(0, |s| s.stop_turns),
                    collisions: s.as_ref().map_or(0, |s| s.collisions),
                    final_state: t.map_or("Idle".into(), |t| format!("{:?}", t.state)),
                    lost: !a.alive && a.final_count.is_none(),
                    messages_published: a.final_count.unwrap_or(0),
                }
            })
            .collect(),
        replans: summary.replans,
        global_replans,
        obstacle_reports: summary.obstacle_reports,
        messages_published,
        messages_logged,
        sim_duration_s: sim_s,
        wall_s,
        planning_s,
        ticks: tick,
        log: cfg.log.clone(),
    };
    if let Some(path) = &cfg.report {
        let text = serde_json::to_string_pretty(&report).map_err(|e| RunError::Report {
            path: path.clone(),
            detail: e.to_string(),
        })?;
        std::fs::write(path, text).map_err(|e| RunError::Report {
            path: path.clone(),
            detail: e.to_string(),
        })?;
    }
    Ok(report)
}

/// Sleeps until simulated time `t0` is due at `factor` x wall time since the first
/// tick (`pace`): the clock, and so the fleet, does not run ahead of the time factor.
/// Outcomes do not depend on it, only the wall duration does. Agents fly a tick as
/// soon as it is released, so all of them fly it together and wait for the next one
/// where they apply each other's reports as they come.
fn pace_to(
    pace: &mut Option<Instant>,
    t0: f64,
    factor: f64,
    stop: &AtomicBool,
) -> Result<(), RunError> {
    let anchor = *pace.get_or_insert_with(Instant::now);
    if !(factor.is_finite() && factor > 0.0) {
        return Ok(());
    }
    let due = anchor + Duration::from_secs_f64(t0 / factor);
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

/// The inputs of one remainder replan, as recorded for `replay --verify`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RemainderCall {
    /// The planning input with the map as it was.
    pub input: FleetPlanInput,
    /// The fleet plan before the call (partition and previous routes).
    pub previous: FleetPlan,
    /// UAV replanned.
    pub uav: usize,
    /// Where it was.
    pub position: Point,
    /// Cells covered so far by anyone, as row spans (a farm's worth of cells stays
    /// small).
    pub covered: Region,
}

impl RemainderCall {
    /// Re-runs the call.
    pub fn rerun(&self) -> Result<Option<UavPlan>, crate::error::PlanError> {
        let covered = cells_of(&self.covered, &self.input.grid);
        replan_remainder(
            &self.input,
            &self.previous,
            self.uav,
            self.position,
            &covered,
        )
    }
}

#[allow(clippy::too_many_arguments)]
fn record<I: Serialize, O: Serialize>(
    out: &mut Outbox,
    sim_s: f64,
    planner: &str,
    call_id: u64,
    uav: Option<UavId>,
    inputs: &I,
    outputs: &O,
    duration_s: f64,
) -> Result<(), RunError> {
    out.send(
        sim_s,
        PlanningRecord {
            planner: planner.to_string(),
            call_id,
            uav,
            inputs: protocol::codec::encode_value(inputs)?,
            outputs: protocol::codec::encode_value(outputs)?,
            duration_s,
        },
    )?;
    Ok(())
}

fn field_map(g: &Grid, version: u64) -> FieldMap {
    FieldMap {
        width: g.width(),
        height: g.height(),
        cell_size_m: g.cell_size(),
        field_version: version,
        cells: g.occupancy().to_vec(),
    }
}

/// Cells to cover (region cells still free in G') and how many are covered.
fn coverage_of(plan: &FleetPlan, gp: &Grid, covered: &[bool]) -> (u64, u64) {
    let mut total = 0u64;
    let mut done = 0u64;
    for (i, &l) in plan.partition.labels.iter().enumerate() {
        if l != NO_REGION && gp.is_free_index(i) {
            total += 1;
            if covered[i] {
                done += 1;
            }
        }
    }
    (total, done)
}

fn region_uncovered(plan: &FleetPlan, gp: &Grid, uav: UavId, covered: &[bool]) -> usize {
    plan.partition
        .labels
        .iter()
        .enumerate()
        .filter(|(i, l)| **l == uav as u16 && gp.is_free_index(*i) && !covered[*i])
        .count()
}

fn coverage_message(
    plan: &FleetPlan,
    gp: &Grid,
    covered: &[bool],
    agents: &BTreeMap<UavId, AgentView>,
    to_cover: u64,
    done: u64,
) -> Coverage {
    let per_uav = agents
        .keys()
        .map(|&u| {
            let mut region = 0u64;
            let mut c = 0u64;
            for (i, &l) in plan.partition.labels.iter().enumerate() {
                if l == u as u16 && gp.is_free_index(i) {
                    region += 1;
                    if covered[i] {
                        c += 1;
                    }
                }
            }
            UavCoverage {
                uav: u,
                covered_cells: c,
                region_cells: region,
            }
        })
        .collect();
    Coverage {
        covered_cells: done,
        total_cells: to_cover,
        per_uav,
    }
}

/// Gives the uncovered cells of `lost` agents' regions (vanished or stuck) to the
/// live agent nearest to each (geodesic distance on G' from its current position),
/// none of `excluded`; returns the agents that received cells.
fn reassign(
    plan: &mut FleetPlan,
    gp: &Grid,
    agents: &BTreeMap<UavId, AgentView>,
    lost: &[UavId],
    excluded: &BTreeSet<UavId>,
    covered: &[bool],
) -> BTreeSet<UavId> {
    let live: Vec<(UavId, Cell)> = agents
        .values()
        .filter(|a| a.alive && !excluded.contains(&a.uav))
        .filter_map(|a| {
            let p = pt(a.last.as_ref()?.position);
            let c = gp.cell_at(p).filter(|c| gp.is_free(*c))?;
            Some((a.uav, c))
        })
        .collect();
    let mut receivers = BTreeSet::new();
    if live.is_empty() {
        return receivers;
    }
    let sources: Vec<Cell> = live.iter().map(|(_, c)| *c).collect();
    let field =
        field_model::search::geodesic_distances(gp, &field_model::search::DistanceCost, &sources);
    for (i, label) in plan.partition.labels.iter_mut().enumerate() {
        if *label == NO_REGION || !lost.contains(&(*label as UavId)) {
            continue;
        }
        if covered.get(i).copied().unwrap_or(false) || !gp.is_free_index(i) {
            // Covered cells keep their label: they count for the lost agent's share.
            continue;
        }
        match field.nearest_source(gp.cell(i)) {
            Some(k) => {
                let to = live[k].0;
                *label = to as u16;
                receivers.insert(to);
            }
            None => *label = NO_REGION,
        }
    }
    for u in lost {
        tracing::info!(uav = u, to = ?receivers, "reassigned the uncovered cells of an agent gone or stuck");
    }
    receivers
}
