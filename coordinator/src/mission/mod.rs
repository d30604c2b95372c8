//! The coordinator's mission as a sans-io state machine, as the agent's `Agent` is:
//! messages in through [`Mission::handle`], the lock-step clock driven by
//! [`Mission::begin_tick`] / [`Mission::end_tick`], messages out through an
//! [`Outputs`] sink, and the report from [`Mission::report`]. No bus, no clock, no
//! files: `run::run` feeds it from a transport, the tests feed it by hand.
//!
//! One mission goes through three stages:
//! 1. **Joining**: [`Input::Hello`] admits the expected UAVs; [`Mission::start`] then
//!    publishes the field, the EGA's plans and the running status.
//! 2. **Ticking**: each tick [`Mission::begin_tick`] gives the clock to publish;
//!    telemetry and obstacle reports come in until [`Mission::tick_complete`] (or the
//!    caller gives up on the stragglers with [`Mission::drop_stragglers`]); then
//!    [`Mission::end_tick`] credits coverage, merges reports into the map, replans,
//!    reassigns and decides whether the mission is over.
//! 3. **Ended**: [`Mission::finish`] publishes the final coverage and status; the
//!    agents' last telemetry still comes in, and [`Mission::report`] writes the
//!    figures.
//!
//! Every decision depends on the inputs and their order within a tick as far as the
//! barrier fixes it (UAV order, report sequence), never on arrival times, so the
//! same scenario and seed give the same report whatever the transport.

mod credit;
pub mod rebuild;
mod records;
mod report;
#[cfg(test)]
mod tests;

pub use records::{EGA_FLEET_PLANNER, EGA_REMAINDER_PLANNER, RemainderCall};
pub use report::{MissionReport, RunFigures, UavReport};

use crate::error::PlanError;
use crate::fleet::{FleetPlan, FleetPlanInput, MissionKind, plan_fleet};
use crate::replan::{FieldChange, affected_uavs, replan_remainder_on};
use field_model::dynamic::DynamicField;
use field_model::morphology::Refinement;
use field_model::{Cell, Grid, Point};
use protocol::msg::{
    AgentHello, Barrier, Body, Clock, Envelope, FieldUpdate, FlightState, Joining, MessageRef,
    MissionPhase, MissionStatus, MissionSummary, ObstacleMotion, ObstacleReport, PeerFix, Plan,
    PlanReason, Step, StepDone, Telemetry, UavId, Welcome,
};
use std::collections::{BTreeMap, BTreeSet};

/// Shortest simulated time between two global replans of one UAV, seconds.
pub const GLOBAL_REPLAN_INTERVAL_S: f64 = 5.0;
/// How long a UAV must have reported Done before its region's uncovered cells are
/// replanned for it, seconds (its last covered cells arrive with its telemetry).
pub const CLEANUP_AFTER_DONE_S: f64 = 1.0;
/// A UAV that has held Unsafe this long (no safe route from where it is, say inside a
/// block of crop that grew past the flight floor) hands its uncovered cells to the
/// others, as a lost one does, simulated seconds.
pub const STUCK_UNSAFE_S: f64 = 60.0;
/// Cleanup replans one UAV may get after it reported Done.
const MAX_CLEANUPS: u32 = 5;
/// Ticks between two coverage messages.
const COVERAGE_EVERY_TICKS: u64 = 4;

/// Where the mission's messages go: the bus in a coordinator process, a `Vec` in a
/// test. `sim_s` is the simulated time the message is stamped with.
pub trait Outputs {
    /// Publishes `body`.
    fn send(&mut self, sim_s: f64, body: Body) -> Result<(), protocol::Error>;
}

impl Outputs for Vec<(f64, Body)> {
    fn send(&mut self, sim_s: f64, body: Body) -> Result<(), protocol::Error> {
        self.push((sim_s, body));
        Ok(())
    }
}

/// What the process around the mission provides: where a remainder replan runs, and
/// the wall clock that times planning calls for their records (informative figures,
/// not part of what must reproduce). The coordinator process runs replans on a
/// thread at the lowest priority (they only hold up the next tick, while agents
/// applying a sensed obstacle meanwhile must not queue behind them for a core);
/// [`Inline`] runs them here and reads no clock.
pub trait Host: Sync {
    /// Runs `job` to its end and returns its result.
    fn run_background<T: Send>(&self, name: &str, job: impl FnOnce() -> T + Send) -> T;
    /// Wall seconds since some fixed instant.
    fn wall_s(&self) -> f64;
}

/// Runs background jobs on the calling thread; every planning call takes 0 s.
#[derive(Clone, Copy, Debug, Default)]
pub struct Inline;

impl Host for Inline {
    fn run_background<T: Send>(&self, _name: &str, job: impl FnOnce() -> T + Send) -> T {
        job()
    }

    fn wall_s(&self) -> f64 {
        0.0
    }
}

/// What stops a mission.
#[derive(Debug, thiserror::Error)]
pub enum MissionError {
    /// Publishing an output or encoding a planning record failed.
    #[error("transport: {0}")]
    Transport(#[from] protocol::Error),
    /// Planning failed (e.g. a start inside an obstacle).
    #[error("planning: {0}")]
    Plan(#[from] PlanError),
    /// A call that does not fit the mission's stage (a bug in the caller).
    #[error("{call} called while the mission is {stage:?}")]
    Stage {
        /// The call.
        call: &'static str,
        /// The stage it was called in.
        stage: Stage,
    },
}

/// What a mission hears.
#[derive(Clone, Debug)]
pub enum Input {
    /// An agent is up.
    Hello(AgentHello),
    /// An agent's telemetry.
    Telemetry(Telemetry),
    /// An agent sensed cells the map did not know; `msg` names the message.
    ObstacleReport {
        /// Sender and sequence number of the message.
        msg: MessageRef,
        /// The report.
        report: ObstacleReport,
    },
    /// An agent's liveliness token vanished.
    Vanished(UavId),
}

impl Input {
    /// The input a message from the bus is, if the mission takes it (hellos,
    /// telemetry, obstacle reports).
    pub fn from_envelope(env: Envelope) -> Option<Input> {
        match env.body {
            Body::AgentHello(h) => Some(Input::Hello(h)),
            Body::Telemetry(t) => Some(Input::Telemetry(t)),
            Body::ObstacleReport(report) => Some(Input::ObstacleReport {
                msg: MessageRef::to(&env.header),
                report,
            }),
            _ => None,
        }
    }
}

/// Where a mission is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Waiting for the agents' hellos.
    Joining,
    /// Between two ticks.
    Between,
    /// A tick is released; telemetry closing it is coming in.
    InTick,
    /// The mission is decided; [`Mission::finish`] publishes its end.
    Over,
    /// The end is published; the agents' last messages are coming in.
    Ended,
}

/// What the coordinator knows of one agent.
#[derive(Clone, Debug)]
struct AgentView {
    uav: UavId,
    alive: bool,
    last: Option<Telemetry>,
    plan_version: u64,
    /// Plan versions for which a cleanup replan was already tried after Done.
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
    /// Header sequence number of the last obstacle report it says it sent.
    last_report_seq: Option<u64>,
    /// Header sequence number of the latest obstacle report received from it.
    received_report_seq: Option<u64>,
    /// Messages it published, from its last telemetry after the end.
    final_count: Option<u64>,
    /// The last plan sent to it and when, simulated seconds: sent again when it missed it.
    last_plan: Option<(f64, Plan)>,
    /// Header sequence numbers of the obstacle reports received from it.
    reports_in: BTreeSet<u64>,
    /// The nonce of the agent process flying it ([`AgentHello::nonce`]).
    nonce: Option<u64>,
    /// A process asks to fly it again (restarted, or given up and back): its nonce.
    /// It is re-admitted at the end of the tick.
    rejoin: Option<u64>,
    /// What its earlier processes counted, summed (a restarted process counts
    /// from 0): the report adds it.
    earlier: Option<StepDone>,
    /// The smallest clearance its earlier processes saw, metres.
    earlier_min_clearance_m: f64,
}

impl AgentView {
    fn new(uav: UavId) -> Self {
        AgentView {
            uav,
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
            last_plan: None,
            reports_in: BTreeSet::new(),
            nonce: None,
            rejoin: None,
            earlier: None,
            earlier_min_clearance_m: f64::INFINITY,
        }
    }

    fn state(&self) -> Option<FlightState> {
        self.last.as_ref().map(|t| t.state)
    }

    fn position(&self) -> Option<Point> {
        self.last
            .as_ref()
            .map(|t| Point::new(t.position[0], t.position[1]))
    }

    /// Its telemetry is in for the tick and so is every obstacle report it says it
    /// sent (they travel on another topic).
    fn closed_tick(&self) -> bool {
        self.last_report_seq
            .is_none_or(|s| self.received_report_seq.is_some_and(|r| r >= s))
    }
}

/// The tick being flown.
#[derive(Clone, Debug, Default)]
struct OpenTick {
    /// Agents alive when it was released: the ones it waits for.
    live: Vec<UavId>,
    /// Agents whose telemetry closing it is in.
    telemetry_in: BTreeSet<UavId>,
    /// Agents done with it (telemetry and reports in).
    done: BTreeSet<UavId>,
    /// Cells each agent covered during it.
    covered: BTreeMap<UavId, Vec<Cell>>,
    /// The clock that released it, and its simulated start.
    clock: Option<(f64, Clock)>,
}

/// The closest approach of two airborne UAVs.
#[derive(Clone, Copy, Debug)]
struct Approach {
    distance_m: f64,
    sim_s: f64,
    pair: (UavId, UavId),
    midpoint: Point,
}

/// Progress figures for a log line.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Simulated time, seconds.
    pub sim_s: f64,
    /// Ticks flown.
    pub tick: u64,
    /// Cells covered.
    pub covered: u64,
    /// Cells to cover.
    pub to_cover: u64,
    /// Agents alive.
    pub live: usize,
}

/// One coverage or point-to-point mission, from the agents' hellos to the report.
#[derive(Debug)]
pub struct Mission {
    scenario: scenarios::Scenario,
    step_s: f64,
    time_factor: f64,
    stage: Stage,
    /// The UAVs the mission waits for.
    expected: Vec<UavId>,
    joined: BTreeSet<UavId>,
    /// Known events (growth, obstructions) that change the map over time; known
    /// equipment is left out (agents sense it).
    known_events: DynamicField,
    /// The planning input; its grid is the known field G.
    input: FleetPlanInput,
    /// G' (the refined map) of `input.grid`, updated where the field changes.
    refinement: Refinement,
    field_version: u64,
    plan: Option<FleetPlan>,
    planning_s: f64,
    /// Planning records published so far (the next record's call id).
    calls: u64,
    agents: BTreeMap<UavId, AgentView>,
    /// Free cells of G at the start: the field's free ground.
    free_at_start: Vec<bool>,
    covered: Vec<bool>,
    covered_by: BTreeMap<UavId, u64>,
    /// Obstacle reports received and not merged yet.
    pending_reports: Vec<(MessageRef, ObstacleReport)>,
    open: OpenTick,
    /// UAVs whose uncovered cells went to others.
    reassigned: BTreeSet<UavId>,
    /// Each cell's region in the first plan: a UAV re-admitted takes back what of its
    /// region is still uncovered.
    initial_labels: Vec<u16>,
    /// UAVs re-admitted at the end of the last tick: the next clock relays their last
    /// telemetry to the others (they closed no tick since).
    readmitted: BTreeSet<UavId>,
    /// Every field update published: the tick it closed, its time and the update. A
    /// straggler gets again those since the last tick it closed (its link may have
    /// dropped them, and the barrier waits for them).
    field_updates: Vec<(u64, f64, FieldUpdate)>,
    global_replans: u64,
    collision_distance_m: f64,
    uav_collisions: u64,
    closest: Option<Approach>,
    tick: u64,
    sim_s: f64,
    failure: Option<String>,
    summary: Option<MissionSummary>,
}

impl Mission {
    /// A mission of `scenario` ticking `step_s` simulated seconds at a time (the
    /// clock says `time_factor` to the agents). Fails when the scenario cannot be
    /// planned on (e.g. a start inside an obstacle).
    pub fn new(
        scenario: scenarios::Scenario,
        step_s: f64,
        time_factor: f64,
    ) -> Result<Self, MissionError> {
        let expected: Vec<UavId> = match &scenario.mission().kind {
            scenarios::MissionKind::Coverage => {
                (0..scenario.fleet().starts.len() as UavId).collect()
            }
            scenarios::MissionKind::PointToPoint { .. } => vec![0],
        };
        let mut known_events = scenario.known_field();
        // Known equipment moves every tick; agents sense it. The map the EGA plans on
        // holds what stays: static obstacles, crops and obstructions.
        known_events.equipment.clear();
        known_events.invalidate();
        let input = FleetPlanInput::from_scenario(&scenario)?;
        let refinement = input.refinement()?;
        let cells = input.grid.len();
        let free_at_start = (0..cells).map(|i| input.grid.is_free_index(i)).collect();
        let collision_distance_m =
            0.5 * scenario.fleet().safety_margin_m.max(input.grid.cell_size());
        let agents = expected.iter().map(|&u| (u, AgentView::new(u))).collect();
        Ok(Mission {
            scenario,
            step_s,
            time_factor,
            stage: Stage::Joining,
            expected,
            joined: BTreeSet::new(),
            known_events,
            input,
            refinement,
            field_version: 0,
            plan: None,
            planning_s: 0.0,
            calls: 0,
            agents,
            free_at_start,
            covered: vec![false; cells],
            covered_by: BTreeMap::new(),
            pending_reports: Vec::new(),
            open: OpenTick::default(),
            reassigned: BTreeSet::new(),
            initial_labels: Vec::new(),
            readmitted: BTreeSet::new(),
            field_updates: Vec::new(),
            global_replans: 0,
            collision_distance_m,
            uav_collisions: 0,
            closest: None,
            tick: 0,
            sim_s: 0.0,
            failure: None,
            summary: None,
        })
    }

    /// The stage it is in.
    pub fn stage(&self) -> Stage {
        self.stage
    }

    /// The UAVs it waits for.
    pub fn expected(&self) -> &[UavId] {
        &self.expected
    }

    /// Expected UAVs that have not said hello yet.
    pub fn missing(&self) -> Vec<UavId> {
        let joined = &self.joined;
        self.expected
            .iter()
            .copied()
            .filter(|u| !joined.contains(u))
            .collect()
    }

    /// Whether `uav` is in the mission and not lost.
    pub fn is_alive(&self, uav: UavId) -> bool {
        self.agents.get(&uav).is_some_and(|a| a.alive)
    }

    /// Every expected UAV said hello.
    pub fn all_joined(&self) -> bool {
        self.joined.len() == self.expected.len()
    }

    /// Whether the mission is a point-to-point flight (else coverage).
    pub fn point_to_point(&self) -> bool {
        matches!(self.input.mission, MissionKind::PointToPoint { .. })
    }

    /// The known field G as planned on now.
    pub fn known_field(&self) -> &Grid {
        &self.input.grid
    }

    /// The field map message of version `field_version` for agents that join.
    pub fn field_map(&self) -> protocol::msg::FieldMap {
        records::field_map(&self.input.grid, self.field_version)
    }

    /// Takes one input. What an input means depends on the stage: hellos count while
    /// joining (and, while ticking, ask for a re-admission), telemetry closing the
    /// open tick and obstacle reports while ticking, an agent's last telemetry after
    /// the end; the rest is ignored.
    pub fn handle(&mut self, input: Input) {
        match (self.stage, input) {
            (Stage::Joining, Input::Hello(h)) => self.admit(&h),
            (Stage::InTick | Stage::Between, Input::Hello(h)) => self.ask_rejoin(&h),
            (Stage::InTick | Stage::Between, Input::ObstacleReport { msg, report }) => {
                self.take_report(msg, report);
            }
            (Stage::InTick, Input::Telemetry(t)) => self.tick_telemetry(t),
            (Stage::InTick | Stage::Between, Input::Vanished(u)) => self.vanish(u),
            (Stage::Over | Stage::Ended, Input::Telemetry(t)) => self.last_telemetry(t),
            _ => {}
        }
        if self.stage == Stage::InTick {
            self.update_done();
        }
    }

    fn admit(&mut self, h: &AgentHello) {
        if self.expected.contains(&h.uav) && self.joined.insert(h.uav) {
            tracing::info!(uav = h.uav, host = %h.host, pid = h.pid, "agent joined");
        }
        if let Some(a) = self.agents.get_mut(&h.uav) {
            a.nonce = Some(h.nonce);
        }
    }

    /// A hello while ticking: from a new process of a UAV (restarted; the one before
    /// is gone and closes nothing more) or from one the mission gave up (its link
    /// healed). Either is re-admitted at the end of the tick ([`Self::readmit`]). The
    /// process flying the UAV says hello again only when given up; a new one before
    /// the UAV closed any tick flies from its start like the others.
    fn ask_rejoin(&mut self, h: &AgentHello) {
        if self.point_to_point() {
            return;
        }
        let Some(a) = self.agents.get_mut(&h.uav) else {
            return;
        };
        if (a.alive && a.nonce == Some(h.nonce)) || a.rejoin == Some(h.nonce) {
            return;
        }
        if a.last.is_none() && a.alive {
            a.nonce = Some(h.nonce);
            return;
        }
        tracing::info!(
            uav = h.uav,
            host = %h.host,
            pid = h.pid,
            restarted = a.nonce != Some(h.nonce),
            "an agent asks to rejoin; re-admitting it at the end of the tick"
        );
        a.rejoin = Some(h.nonce);
        if a.alive && self.stage == Stage::InTick && self.open.live.contains(&h.uav) {
            // Its process before this one is gone: the tick waits for it no longer.
            self.open.done.insert(h.uav);
            self.open.covered.remove(&h.uav);
        }
    }

    fn take_report(&mut self, msg: MessageRef, report: ObstacleReport) {
        if let Some(a) = self.agents.get_mut(&report.reporter) {
            // A report sent again (the agent answers a repeated clock) is taken once.
            if !a.reports_in.insert(msg.seq) {
                return;
            }
            a.received_report_seq = Some(a.received_report_seq.map_or(msg.seq, |s| s.max(msg.seq)));
        }
        self.pending_reports.push((msg, report));
    }

    fn vanish(&mut self, u: UavId) {
        if let Some(a) = self.agents.get_mut(&u)
            && a.alive
        {
            tracing::warn!(uav = u, sim_s = self.sim_s, "agent vanished");
            a.alive = false;
        }
    }

    /// An agent's last telemetry, after the end: its final message count.
    fn last_telemetry(&mut self, t: Telemetry) {
        if let Some(step) = &t.step
            && step.last
            && let Some(a) = self.agents.get_mut(&t.uav)
        {
            a.final_count = Some(step.messages_published);
            a.last = Some(t);
        }
    }

    fn tick_telemetry(&mut self, t: Telemetry) {
        let Some(step) = &t.step else { return };
        // Sent again (the agent answers a repeated clock): taken once.
        if step.tick != self.tick || self.open.telemetry_in.contains(&t.uav) {
            return;
        }
        let Some(a) = self.agents.get_mut(&t.uav) else {
            return;
        };
        a.last_report_seq = step.last_report_seq.or(a.last_report_seq);
        let cells = records::cells_of(&t.covered, &self.input.grid);
        self.open.covered.insert(t.uav, cells);
        a.done_ticks = if t.state == FlightState::Done {
            a.done_ticks + 1
        } else {
            0
        };
        a.unsafe_ticks = if t.state == FlightState::Unsafe {
            a.unsafe_ticks + 1
        } else {
            0
        };
        self.open.telemetry_in.insert(t.uav);
        a.last = Some(t);
    }

    fn update_done(&mut self) {
        for u in &self.open.telemetry_in {
            if self.agents.get(u).is_some_and(AgentView::closed_tick) {
                self.open.done.insert(*u);
            }
        }
    }

    /// Publishes the field map (version 0), plans every route with the EGA and
    /// publishes the plans and the running status. Call once every UAV has joined.
    pub fn start(&mut self, out: &mut impl Outputs, host: &impl Host) -> Result<(), MissionError> {
        self.expect(Stage::Joining, "start")?;
        out.send(0.0, Body::FieldMap(self.field_map()))?;
        let t_plan = host.wall_s();
        tracing::info!(
            uavs = self.input.starts.len(),
            cells = self.input.grid.len(),
            "planning every route with the EGA"
        );
        let plan = plan_fleet(&self.input, None)?;
        self.planning_s = host.wall_s() - t_plan;
        tracing::info!(planning_s = self.planning_s, "plans ready");
        let record = records::planning_record(
            EGA_FLEET_PLANNER,
            0,
            None,
            &self.input,
            &plan,
            self.planning_s,
        )?;
        out.send(0.0, Body::PlanningRecord(record))?;
        self.calls = 1;
        for u in &plan.uavs {
            let id = u.uav as UavId;
            let region = records::region_of(&plan.partition.region_cells(u.uav));
            let msg = records::plan_message(u, 1, self.field_version, PlanReason::Initial, region);
            out.send(0.0, Body::Plan(msg.clone()))?;
            if let Some(a) = self.agents.get_mut(&id) {
                a.plan_version = 1;
                a.last_plan = Some((0.0, msg));
            }
        }
        self.initial_labels = plan.partition.labels.clone();
        self.plan = Some(plan);
        out.send(
            0.0,
            Body::MissionStatus(MissionStatus {
                phase: MissionPhase::Running,
                summary: None,
            }),
        )?;
        self.stage = Stage::Between;
        Ok(())
    }

    /// Wall seconds the initial plan took.
    pub fn planning_s(&self) -> f64 {
        self.planning_s
    }

    /// Releases the next tick: the clock to publish, stamped at its start time. `None`
    /// when no agent is left alive, which ends the mission as failed.
    pub fn begin_tick(&mut self) -> Result<Option<(f64, Clock)>, MissionError> {
        self.expect(Stage::Between, "begin_tick")?;
        self.tick += 1;
        let t0 = self.tick_start_s();
        let live: Vec<UavId> = self.alive().map(|a| a.uav).collect();
        if live.is_empty() {
            self.failure = Some("every agent vanished".into());
            self.stage = Stage::Over;
            return Ok(None);
        }
        let barrier = Barrier {
            plans: self.alive().map(|a| (a.uav, a.plan_version)).collect(),
            field_version: self.field_version,
            reports: self
                .agents
                .values()
                .filter_map(|a| a.last_report_seq.map(|s| (a.uav, s)))
                .collect(),
            agents: live.clone(),
        };
        // The telemetry that closed the previous tick, relayed to every agent.
        let tick = self.tick;
        let peers: Vec<PeerFix> = self
            .alive()
            .filter_map(|a| a.last.as_ref())
            .filter(|t| {
                self.readmitted.contains(&t.uav)
                    || t.step
                        .as_ref()
                        .is_some_and(|s| s.tick.checked_add(1) == Some(tick))
            })
            .map(PeerFix::of)
            .collect();
        self.readmitted.clear();
        self.stage = Stage::InTick;
        let clock = Clock {
            sim_time_s: t0,
            time_factor: self.time_factor,
            paused: false,
            step: Some(Step {
                tick,
                step_s: self.step_s,
                barrier,
                peers,
            }),
        };
        self.open = OpenTick {
            live,
            clock: Some((t0, clock.clone())),
            ..OpenTick::default()
        };
        Ok(Some((t0, clock)))
    }

    /// Sends again what the open tick's stragglers need to fly and close it: its
    /// clock (an agent that flew it already answers with what closed it), the field
    /// updates published since the oldest tick a straggler closed, and each
    /// straggler's latest plan. For a link that dropped messages, or a coordinator
    /// frozen past its lease; an agent ignores what it holds already.
    pub fn repeat_for_stragglers(&self, out: &mut impl Outputs) -> Result<(), MissionError> {
        self.expect(Stage::InTick, "repeat_for_stragglers")?;
        let stragglers = self.stragglers();
        if stragglers.is_empty() {
            return Ok(());
        }
        if let Some((t0, clock)) = &self.open.clock {
            out.send(*t0, Body::Clock(clock.clone()))?;
        }
        let since = stragglers
            .iter()
            .map(|u| {
                self.agents
                    .get(u)
                    .and_then(|a| a.last.as_ref())
                    .and_then(|t| t.step.as_ref())
                    .map_or(0, |s| s.tick)
            })
            .min()
            .unwrap_or(0);
        for (tick, sim_s, update) in &self.field_updates {
            if *tick >= since {
                out.send(*sim_s, Body::FieldUpdate(update.clone()))?;
            }
        }
        for u in stragglers {
            if let Some((sim_s, plan)) = self.agents.get(&u).and_then(|a| a.last_plan.as_ref()) {
                out.send(*sim_s, Body::Plan(plan.clone()))?;
            }
        }
        Ok(())
    }

    /// Every agent the open tick waits for is done with it or gone.
    pub fn tick_complete(&self) -> bool {
        self.open
            .live
            .iter()
            .all(|u| self.open.done.contains(u) || self.agents.get(u).is_none_or(|a| !a.alive))
    }

    /// Agents of the open tick not done with it yet.
    pub fn stragglers(&self) -> Vec<UavId> {
        self.open
            .live
            .iter()
            .copied()
            .filter(|u| !self.open.done.contains(u))
            .collect()
    }

    /// Gives up on the agents that did not finish the open tick: they count as gone.
    pub fn drop_stragglers(&mut self) {
        for u in self.stragglers() {
            if let Some(a) = self.agents.get_mut(&u) {
                tracing::warn!(
                    uav = u,
                    tick = self.tick,
                    "agent did not finish the tick in time; dropping it"
                );
                a.alive = false;
            }
        }
    }

    /// Closes the open tick: credits the covered cells, measures separation, merges
    /// reports and known events into the map, replans what changed, reassigns the
    /// work of agents gone or stuck, publishes coverage and decides whether the
    /// mission is over ([`Mission::is_over`]).
    pub fn end_tick(
        &mut self,
        out: &mut impl Outputs,
        host: &impl Host,
    ) -> Result<(), MissionError> {
        self.expect(Stage::InTick, "end_tick")?;
        let t0 = self.tick_start_s();
        self.sim_s = t0 + self.step_s;
        self.credit_coverage();
        self.measure_separation();
        self.merge_changes(t0, out)?;
        let (joining, repartitioned) = self.readmit();
        let mut replanned = self.due_replans();
        replanned.extend(self.reassign_lost());
        replanned.extend(self.due_cleanups());
        replanned.extend(repartitioned.iter().copied());
        for id in replanned {
            let reason = if repartitioned.contains(&id) {
                PlanReason::Repartition
            } else {
                PlanReason::FieldChanged
            };
            let planned = self.replan(id, reason, out, host)?;
            if !planned && joining.iter().any(|(u, _)| *u == id) {
                self.hold_plan(id, out)?;
            }
        }
        for (u, nonce) in joining {
            self.welcome_back(u, nonce, out)?;
        }
        let (to_cover, done_cells) = self.coverage_counts();
        if self.tick.is_multiple_of(COVERAGE_EVERY_TICKS) {
            out.send(self.sim_s, Body::Coverage(self.coverage_message()))?;
        }
        self.stage = match self.decide_end(to_cover, done_cells) {
            Some(failure) => {
                self.failure = failure;
                Stage::Over
            }
            None => Stage::Between,
        };
        Ok(())
    }

    /// The mission is decided: publish its end with [`Mission::finish`].
    pub fn is_over(&self) -> bool {
        matches!(self.stage, Stage::Over | Stage::Ended)
    }

    /// Figures for a progress log line.
    pub fn progress(&self) -> Progress {
        let (to_cover, covered) = self.coverage_counts();
        Progress {
            sim_s: self.sim_s,
            tick: self.tick,
            covered,
            to_cover,
            live: self.alive().count(),
        }
    }

    /// The simulated time the open (or last) tick started at.
    fn tick_start_s(&self) -> f64 {
        self.tick.saturating_sub(1) as f64 * self.step_s
    }

    fn alive(&self) -> impl Iterator<Item = &AgentView> {
        self.agents.values().filter(|a| a.alive)
    }

    fn expect(&self, stage: Stage, call: &'static str) -> Result<(), MissionError> {
        if self.stage == stage {
            Ok(())
        } else {
            Err(MissionError::Stage {
                call,
                stage: self.stage,
            })
        }
    }

    fn plan(&self) -> &FleetPlan {
        self.plan
            .as_ref()
            .expect("a mission past joining has a plan (set by start)")
    }

    /// Credits the tick's covered cells in UAV order, not arrival order, so the
    /// report's figures do not depend on scheduling.
    fn credit_coverage(&mut self) {
        for (uav, cells) in std::mem::take(&mut self.open.covered) {
            for c in cells {
                let i = self.input.grid.index(c);
                if !self.covered[i] {
                    self.covered[i] = true;
                    *self.covered_by.entry(uav).or_default() += 1;
                }
            }
        }
    }

    /// Separation between airborne UAVs at this instant (a UAV whose route is
    /// complete has landed where it ended; it takes off again with a new plan).
    fn measure_separation(&mut self) {
        let airborne: Vec<(UavId, Point)> = self
            .alive()
            .filter(|a| a.state().is_some_and(|s| s != FlightState::Done))
            .filter_map(|a| Some((a.uav, a.position()?)))
            .collect();
        for (i, &(u, p)) in airborne.iter().enumerate() {
            for &(v, q) in &airborne[i + 1..] {
                let d = (p - q).norm();
                if self.closest.is_none_or(|c| d < c.distance_m) {
                    self.closest = Some(Approach {
                        distance_m: d,
                        sim_s: self.sim_s,
                        pair: (u, v),
                        midpoint: p + (q - p) * 0.5,
                    });
                }
                if d < self.collision_distance_m {
                    self.uav_collisions += 1;
                }
            }
        }
    }

    /// Merges the static obstacle reports (in reporter and sequence order) and the
    /// known events of the tick into G, publishes the field update, refines G' and
    /// marks the UAVs whose routes the change crosses for a replan (the replan
    /// interval decides when they replan).
    fn merge_changes(&mut self, t0: f64, out: &mut impl Outputs) -> Result<(), MissionError> {
        let mut reports = std::mem::take(&mut self.pending_reports);
        reports.sort_by_key(|(r, rep)| (rep.reporter, r.seq));
        let grid = &self.input.grid;
        let mut changes: BTreeMap<Cell, bool> = BTreeMap::new();
        let mut merged: Vec<MessageRef> = Vec::new();
        for (r, rep) in reports {
            if !matches!(rep.motion, ObstacleMotion::Static) {
                continue;
            }
            for c in records::cells_of(&rep.added, grid) {
                if grid.is_free(c) {
                    changes.insert(c, true);
                }
            }
            for c in records::cells_of(&rep.cleared, grid) {
                if !grid.is_free(c) && self.known_events.base.is_free(c) {
                    changes.insert(c, false);
                }
            }
            merged.push(r);
        }
        for (c, obstacle) in self.known_events.changes_between(t0, self.sim_s) {
            changes.insert(c, obstacle);
        }
        if changes.is_empty() {
            return Ok(());
        }
        let list: Vec<(Cell, bool)> = changes.into_iter().collect();
        for &(c, b) in &list {
            self.input.grid.set_obstacle(c, b);
        }
        self.field_version += 1;
        let cells_where = |obstacle: bool| -> Vec<Cell> {
            list.iter()
                .filter(|(_, b)| *b == obstacle)
                .map(|(c, _)| *c)
                .collect()
        };
        let update = FieldUpdate {
            field_version: self.field_version,
            added: records::region_of(&cells_where(true)),
            cleared: records::region_of(&cells_where(false)),
            merged,
        };
        out.send(self.sim_s, Body::FieldUpdate(update.clone()))?;
        self.field_updates.push((self.tick, self.sim_s, update));
        self.refinement
            .update(&self.input.grid)
            .map_err(PlanError::from)?;
        if !self.point_to_point() {
            let fc: Vec<FieldChange> = list
                .iter()
                .map(|&(cell, obstacle)| FieldChange {
                    cell,
                    obstacle,
                    time_s: self.sim_s,
                })
                .collect();
            let margin = self.scenario.fleet().safety_margin_m;
            for u in affected_uavs(&self.input.grid, self.plan(), &fc, margin) {
                if let Some(a) = self.agents.get_mut(&(u as UavId))
                    && a.alive
                {
                    a.replan_wanted = true;
                }
            }
        }
        Ok(())
    }

    /// A map change under a route replans its region's remainder, at most once per
    /// [`GLOBAL_REPLAN_INTERVAL_S`] per UAV (the agent detours locally meanwhile).
    fn due_replans(&mut self) -> BTreeSet<UavId> {
        let sim_s = self.sim_s;
        let mut due = BTreeSet::new();
        for a in self.agents.values_mut() {
            if a.alive
                && a.replan_wanted
                && sim_s - a.last_global_replan_s >= GLOBAL_REPLAN_INTERVAL_S
            {
                a.replan_wanted = false;
                a.last_global_replan_s = sim_s;
                due.insert(a.uav);
            }
        }
        due
    }

    /// Agents that vanished, or hold Unsafe for good: their uncovered cells go to the
    /// nearest other agents, which replan.
    fn reassign_lost(&mut self) -> BTreeSet<UavId> {
        let lost: Vec<UavId> = self
            .agents
            .values()
            .filter(|a| !a.alive || a.unsafe_ticks as f64 * self.step_s >= STUCK_UNSAFE_S)
            .filter(|a| !self.reassigned.contains(&a.uav))
            .map(|a| a.uav)
            .collect();
        if lost.is_empty() || self.point_to_point() {
            return BTreeSet::new();
        }
        self.reassigned.extend(lost.iter().copied());
        let receivers: Vec<(UavId, Point)> = self
            .alive()
            .filter(|a| !self.reassigned.contains(&a.uav))
            .filter_map(|a| Some((a.uav, a.position()?)))
            .collect();
        let plan = self.plan.as_mut().expect("a ticking mission has a plan");
        credit::reassign(
            plan,
            self.refinement.grid(),
            &receivers,
            &lost,
            &self.covered,
        )
    }

    /// Agents done with their route while cells of their region remain: clean up.
    fn due_cleanups(&mut self) -> BTreeSet<UavId> {
        if self.point_to_point() {
            return BTreeSet::new();
        }
        let plan = self.plan.as_ref().expect("a ticking mission has a plan");
        let mut due = BTreeSet::new();
        for a in self.agents.values_mut().filter(|a| a.alive) {
            if a.state() == Some(FlightState::Done)
                && a.done_ticks as f64 * self.step_s >= CLEANUP_AFTER_DONE_S
                && !a.cleanup_tried.contains(&a.plan_version)
                && a.cleanups < MAX_CLEANUPS
                && credit::region_uncovered(plan, self.refinement.grid(), a.uav, &self.covered) > 0
            {
                a.cleanup_tried.insert(a.plan_version);
                a.cleanups += 1;
                due.insert(a.uav);
            }
        }
        due
    }

    /// Replans the uncovered remainder of `id`'s region from where it is, records
    /// the call and publishes the new plan (if the region has anything left).
    /// Returns whether it published a plan.
    fn replan(
        &mut self,
        id: UavId,
        reason: PlanReason,
        out: &mut impl Outputs,
        host: &impl Host,
    ) -> Result<bool, MissionError> {
        let Some(position) = self.agents.get(&id).and_then(AgentView::position) else {
            return Ok(false);
        };
        let done_cells: Vec<Cell> = self
            .covered
            .iter()
            .enumerate()
            .filter(|(_, c)| **c)
            .map(|(i, _)| self.input.grid.cell(i))
            .collect();
        let (input, plan, call_id) = (&self.input, self.plan(), self.calls);
        let gp = self.refinement.grid();
        // The record's encoding runs with the replan: both only hold up the next tick.
        let replanned = host.run_background("ega-replan", || {
            let t_call = host.wall_s();
            let result = replan_remainder_on(input, gp, plan, id as usize, position, &done_cells);
            let duration_s = host.wall_s() - t_call;
            result.map(|new_plan| {
                let call = RemainderCall {
                    input: input.clone(),
                    previous: plan.clone(),
                    uav: id as usize,
                    position,
                    covered: records::region_of(&done_cells),
                };
                let record = records::planning_record(
                    EGA_REMAINDER_PLANNER,
                    call_id,
                    Some(id),
                    &call,
                    &new_plan,
                    duration_s,
                );
                (new_plan, record)
            })
        });
        let (new_plan, record) = match replanned {
            Ok(p) => p,
            Err(e) => {
                tracing::warn!(uav = id, "remainder replan failed: {e}");
                return Ok(false);
            }
        };
        out.send(self.sim_s, Body::PlanningRecord(record?))?;
        self.calls += 1;
        self.global_replans += 1;
        let Some(np) = new_plan else { return Ok(false) };
        let Some(a) = self.agents.get_mut(&id) else {
            return Ok(false);
        };
        a.plan_version += 1;
        let version = a.plan_version;
        let plan = self.plan.as_mut().expect("a ticking mission has a plan");
        let region = records::region_of(&plan.partition.region_cells(id as usize));
        let msg = records::plan_message(&np, version, self.field_version, reason, region);
        out.send(self.sim_s, Body::Plan(msg.clone()))?;
        a.last_plan = Some((self.sim_s, msg));
        match plan.uavs.iter_mut().find(|u| u.uav == id as usize) {
            Some(slot) => *slot = np,
            None => plan.uavs.push(np),
        }
        Ok(true)
    }

    /// The UAVs asking to rejoin are in the mission again from the next tick: alive,
    /// with their process's nonce. One whose uncovered cells went to others takes
    /// back those of its first region that are still uncovered (nothing else: the
    /// others' work stays theirs), and every UAV that gives cells back replans.
    /// Returns the UAVs re-admitted with their nonces, and the UAVs to replan (the
    /// re-admitted ones from where the fleet last knew them).
    fn readmit(&mut self) -> (Vec<(UavId, u64)>, BTreeSet<UavId>) {
        let joining: Vec<(UavId, u64)> = self
            .agents
            .values()
            .filter_map(|a| Some((a.uav, a.rejoin?)))
            .collect();
        let mut replan = BTreeSet::new();
        if joining.is_empty() || self.point_to_point() {
            return (joining, replan);
        }
        for &(u, nonce) in &joining {
            let a = self.agents.get_mut(&u).expect("asked by a known UAV");
            if a.nonce != Some(nonce) {
                // A new process: what the one before counted stays in the report.
                // Its last telemetry counted the messages before it.
                let mut last = a.last.as_mut().and_then(|t| t.step.take());
                if let Some(s) = &mut last {
                    s.messages_published = s.messages_published.saturating_add(1);
                }
                a.earlier = Some(merge_counts(a.earlier.as_ref(), last.as_ref()));
                if let Some(t) = &a.last {
                    a.earlier_min_clearance_m = a.earlier_min_clearance_m.min(t.min_clearance_m);
                }
                a.final_count = None;
            }
            a.alive = true;
            a.nonce = Some(nonce);
            a.rejoin = None;
            a.done_ticks = 0;
            a.unsafe_ticks = 0;
            a.replan_wanted = false;
            a.cleanups = 0;
            a.cleanup_tried.clear();
            self.readmitted.insert(u);
            replan.insert(u);
            if self.reassigned.remove(&u) {
                let plan = self.plan.as_mut().expect("a ticking mission has a plan");
                let gp = self.refinement.grid();
                let mine = u as u16;
                let mut givers = BTreeSet::new();
                for (i, label) in plan.partition.labels.iter_mut().enumerate() {
                    if self.initial_labels.get(i) == Some(&mine)
                        && *label != mine
                        && !self.covered[i]
                        && gp.is_free_index(i)
                    {
                        if *label != crate::partition::NO_REGION {
                            givers.insert(*label as UavId);
                        }
                        *label = mine;
                    }
                }
                tracing::info!(uav = u, from = ?givers, "a re-admitted UAV takes back its uncovered cells");
                replan.extend(givers);
            }
        }
        replan.retain(|u| self.is_alive(*u));
        (joining, replan)
    }

    /// A re-admitted UAV whose region has nothing left (or no route from where it
    /// is): a plan that holds where it is, so it flies the next tick's barrier with
    /// a plan of its own and lands (done) there.
    fn hold_plan(&mut self, id: UavId, out: &mut impl Outputs) -> Result<(), MissionError> {
        let Some(a) = self.agents.get_mut(&id) else {
            return Ok(());
        };
        let Some(p) = a.position() else {
            return Ok(());
        };
        a.plan_version += 1;
        let plan = self.plan.as_ref().expect("a ticking mission has a plan");
        let msg = Plan {
            plan_version: a.plan_version,
            uav: id,
            field_version: self.field_version,
            reason: PlanReason::Repartition,
            route: vec![[p.x, p.y]],
            critical_nodes: Vec::new(),
            region: records::region_of(&plan.partition.region_cells(id as usize)),
            length_m: 0.0,
            energy_j: 0.0,
        };
        out.send(self.sim_s, Body::Plan(msg.clone()))?;
        a.last_plan = Some((self.sim_s, msg));
        Ok(())
    }

    /// Tells a re-admitted UAV's process where it goes on from: the tick it flies
    /// first, where the fleet last knew it, and the field and reports of that tick's
    /// barrier.
    fn welcome_back(
        &mut self,
        uav: UavId,
        nonce: u64,
        out: &mut impl Outputs,
    ) -> Result<(), MissionError> {
        let Some(a) = self.agents.get(&uav) else {
            return Ok(());
        };
        let start = self.input.starts.get(uav as usize).copied();
        let (position, heading_rad, distance_m, energy_j) = match &a.last {
            Some(t) => (t.position, t.heading_rad, t.distance_m, t.energy_j),
            None => match start {
                Some(p) => ([p.x, p.y], std::f64::consts::FRAC_PI_2, 0.0, 0.0),
                None => return Ok(()),
            },
        };
        let joining = Joining {
            tick: self.tick + 1,
            position,
            heading_rad,
            distance_m,
            energy_j,
            field: self.field_map(),
            reports: self
                .agents
                .values()
                .filter_map(|a| a.last_report_seq.map(|s| (a.uav, s)))
                .collect(),
        };
        tracing::info!(uav, tick = joining.tick, at = ?position, "re-admitted");
        out.send(
            self.sim_s,
            Body::Welcome(Welcome {
                joining: Some(Box::new(joining)),
                ..Welcome::to(uav, nonce)
            }),
        )?;
        Ok(())
    }

    /// Cells to cover (region cells still free in G') and how many are covered.
    fn coverage_counts(&self) -> (u64, u64) {
        match &self.plan {
            Some(plan) => credit::coverage_of(plan, self.refinement.grid(), &self.covered),
            None => (0, 0),
        }
    }

    /// The field's free ground (free cells of G at the start) and how much of it is
    /// covered.
    fn free_ground(&self) -> protocol::msg::FreeGround {
        credit::free_ground_of(&self.free_at_start, &self.covered)
    }

    fn coverage_message(&self) -> protocol::msg::Coverage {
        let uavs: Vec<UavId> = self.agents.keys().copied().collect();
        credit::coverage_message(
            self.plan(),
            self.refinement.grid(),
            &self.covered,
            &uavs,
            self.coverage_counts(),
            self.free_ground(),
        )
    }

    /// `Some(failure)` when the mission is over after this tick: every cell covered,
    /// every UAV done with nothing left to clean up, the point-to-point UAV arrived, or
    /// the simulated time limit reached.
    fn decide_end(&self, to_cover: u64, done_cells: u64) -> Option<Option<String>> {
        let all_done = self.alive().all(|a| a.state() == Some(FlightState::Done));
        if self.point_to_point() {
            if all_done {
                return Some(None);
            }
        } else if done_cells >= to_cover
            || (all_done
                && self.alive().all(|a| {
                    a.cleanup_tried.contains(&a.plan_version) || a.cleanups >= MAX_CLEANUPS
                }))
        {
            return Some((done_cells < to_cover).then(|| {
                format!(
                    "{} of {} cells to cover were left uncovered when every UAV had finished",
                    to_cover - done_cells,
                    to_cover
                )
            }));
        }
        let max_sim_s = self.scenario.mission().max_sim_s;
        if self.sim_s >= max_sim_s {
            return Some(Some(format!(
                "mission.max_sim_s = {max_sim_s} s reached with {done_cells} of {to_cover} cells covered"
            )));
        }
        None
    }
}

/// What `earlier` processes of a UAV counted and what `now`'s last telemetry counts,
/// summed (the largest turn, the latest tick and report).
fn merge_counts(earlier: Option<&StepDone>, now: Option<&StepDone>) -> StepDone {
    let zero = StepDone {
        tick: 0,
        last_report_seq: None,
        messages_published: 0,
        collisions: 0,
        max_turn_rad: 0.0,
        replans: 0,
        obstacle_reports: 0,
        stop_turns: 0,
        last: false,
        dropped: Default::default(),
    };
    let (Some(e), Some(n)) = (earlier, now) else {
        return earlier.or(now).cloned().unwrap_or(zero);
    };
    let mut dropped = e.dropped.clone();
    for (r, c) in &n.dropped {
        let d = dropped.entry(*r).or_default();
        *d = d.saturating_add(*c);
    }
    StepDone {
        tick: n.tick.max(e.tick),
        last_report_seq: n.last_report_seq.or(e.last_report_seq),
        messages_published: e.messages_published.saturating_add(n.messages_published),
        collisions: e.collisions.saturating_add(n.collisions),
        max_turn_rad: e.max_turn_rad.max(n.max_turn_rad),
        replans: e.replans.saturating_add(n.replans),
        obstacle_reports: e.obstacle_reports.saturating_add(n.obstacle_reports),
        stop_turns: e.stop_turns.saturating_add(n.stop_turns),
        last: n.last,
        dropped,
    }
}
