//! One agent process without its bus: an [`Agent`] with its flight simulation, what
//! it has received and not applied yet, and the order it applies it in. The process
//! loop (`run::run`) and the single-process fleet harness feed it bytes from the bus
//! ([`AgentNode::accept`]) and publish what it stamps ([`Wire`]). It touches no bus
//! and reads no clock of its own: the process loop hands it one
//! ([`AgentNode::with_wall_clock`]) that only times its debug lines.
//!
//! A tick, as docs/RUNTIME.md describes it: the coordinator's clock names what the
//! barrier needs ([`AgentNode::barrier_missing`]); peers' reports of the tick just
//! flown are applied as they come ([`AgentNode::apply_early`]); once the barrier is
//! complete [`AgentNode::fly_tick`] applies it in a fixed order, flies the tick in
//! fixed sub-steps against the true world and closes it with telemetry.

mod convert;
mod early;

pub use convert::IDSTAR_PLANNER;

use crate::agent::{Agent, AgentConfig, AgentInput, AgentState, PeerState, RoutePlan};
use crate::sim::sensor::TrueWorld;
use crate::sim::track::TrackMetrics;
use convert::{Emitted, cells_of, emit, pt, telemetry};
use early::{EarlyReports, Inbox};
use field_model::dynamic::DynamicField;
use field_model::{Cell, Grid, Point, Vector};
use protocol::auth::FleetKey;
use protocol::guard::{Bounds, Drops, EpochRule, Guard};
use protocol::msg::{
    AgentHello, Barrier, Body, Envelope, FlightState, Joining, MissionPhase, Stamper, Step,
    StepDone, UavId,
};
use protocol::topic::{FleetId, sender};

/// Where an agent's messages go: the bus in a process, a `Vec` in a test.
pub trait Wire {
    /// Publishes one stamped message.
    fn publish(&mut self, env: &Envelope) -> Result<(), protocol::Error>;
}

impl Wire for Vec<Envelope> {
    fn publish(&mut self, env: &Envelope) -> Result<(), protocol::Error> {
        self.push(env.clone());
        Ok(())
    }
}

/// A wire that keeps what a tick closes with: its obstacle reports and telemetry.
struct Keep<'a> {
    inner: &'a mut dyn Wire,
    kept: &'a mut Vec<Envelope>,
}

impl Wire for Keep<'_> {
    fn publish(&mut self, env: &Envelope) -> Result<(), protocol::Error> {
        if matches!(env.body, Body::ObstacleReport(_) | Body::Telemetry(_)) {
            self.kept.push(env.clone());
        }
        self.inner.publish(env)
    }
}

/// Stamps bodies with the agent's sender and sequence and publishes them.
pub(crate) struct Out<'a> {
    stamper: &'a mut Stamper,
    wire: &'a mut dyn Wire,
}

impl Out<'_> {
    fn send(&mut self, sim_s: f64, body: impl Into<Body>) -> Result<Envelope, protocol::Error> {
        let env = self.stamper.stamp(sim_s, body);
        self.wire.publish(&env)?;
        Ok(env)
    }
}

/// What stops an agent node.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// Publishing or encoding failed.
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
    /// [`AgentNode::fly_tick`] without a released tick whose barrier is complete.
    #[error("tick {0} is not released or its barrier is not complete")]
    NotReady(u64),
}

/// What an agent does once the coordinator is lost mid-mission (docs/RUNTIME.md,
/// "When the coordinator is lost").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Failsafe {
    /// Hovering where the last tick left it, waiting for the coordinator. The fleet's
    /// simulated clock is the coordinator's, so the simulated world stands still
    /// meanwhile and the next clock, if it comes, continues the mission unchanged.
    Holding,
    /// The coordinator did not come back in time: flying back to its start on its own
    /// clock, at the coordinator's last pace.
    Returning,
    /// Landed: at its start (`home`), or where the way back ended.
    Landed {
        /// Within a cell of its start.
        home: bool,
    },
}

/// How an agent's mission ended.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentRunSummary {
    /// The UAV.
    pub uav: UavId,
    /// The mission phase the coordinator announced last.
    pub phase: MissionPhase,
    /// The failsafe it ended in, if the coordinator was lost.
    pub failsafe: Option<Failsafe>,
    /// The agent's final state.
    pub state: AgentState,
    /// Messages this agent published (including its last one).
    pub messages_published: u64,
    /// Ticks flown.
    pub ticks: u64,
    /// Distance flown, metres.
    pub distance_m: f64,
    /// Messages from the bus it dropped, by reason.
    pub dropped: Drops,
}

/// Counters that go into every tick's telemetry.
#[derive(Clone, Debug, Default)]
struct Sent {
    /// [`protocol::msg::Header::seq`] of the last obstacle report published.
    last_report_seq: Option<u64>,
    /// Obstacle reports published.
    reports: u64,
}

/// One agent of the fleet, between the bus and its [`Agent`].
pub struct AgentNode {
    me: UavId,
    start: Point,
    agent: Agent,
    world: TrueWorld,
    /// Known scheduled changes (crops growing past the flight floor, obstructions),
    /// anticipated by the agent's `anticipation_s`; equipment moves and is sensed.
    schedule: DynamicField,
    metrics: TrackMetrics,
    /// Checks and counts what comes from the bus.
    guard: Guard,
    inbox: Inbox,
    early: EarlyReports,
    stamper: Stamper,
    sent: Sent,
    /// Flight simulation sub-step, seconds.
    sub_step_s: f64,
    /// How far the true clearance is measured, metres.
    clearance_range_m: f64,
    next_tick: u64,
    sim_s: f64,
    ticks: u64,
    /// Wall seconds, for the timings of debug lines only (0 unless given).
    wall: Box<dyn Fn() -> f64 + Send>,
    failsafe: Option<Failsafe>,
    /// What closed each of the last [`CLOSED_KEPT`] ticks flown (its obstacle reports
    /// and telemetry), oldest first, sent again when the coordinator asks for such a
    /// tick again (its clock repeated, or a coordinator resumed from a log that ends
    /// before it).
    closed: std::collections::VecDeque<(u64, Vec<Envelope>)>,
    /// The newest tick a clock named since the coordinator was last (re)found: only
    /// that tick's clock, if flown already, asks for it again (an older one still
    /// queued was overtaken).
    newest_clock: u64,
    /// Messages sent again that way: they count as published.
    resent: u64,
    /// Messages its process published before the node (they count as published).
    published_before: u64,
    /// Drawn at the node's start; its hellos carry it and the coordinator's welcome
    /// repeats it ([`protocol::msg::Welcome`]).
    nonce: u64,
    /// The epoch its last hello carried (0 before the welcome).
    hello_epoch: u64,
    /// Sequence numbers jumped over to go on past an earlier process's
    /// ([`protocol::msg::Welcome::next_seq`]): not published.
    seq_skipped: u64,
    /// The field G as the scenario knows it at the start (a re-admitted UAV's map is
    /// this with the coordinator's field map over it).
    known_at_start: Grid,
    /// The coordinator re-admits this UAV: where it goes on from, not applied yet,
    /// with the simulated time it was sent at.
    joining: Option<(f64, Box<Joining>)>,
    /// The tick it was re-admitted at last, if it was, and whether the loop has
    /// heard of it yet ([`Self::take_rejoined`]).
    rejoined: Option<(u64, bool)>,
    /// The coordinator flies on without this UAV: it holds and asks to be
    /// re-admitted.
    asking: bool,
    /// When the way home began, simulated seconds.
    return_began_s: f64,
    /// The longest flight home, simulated seconds, before it lands where it is.
    max_return_s: f64,
}

/// A tick's length on the agent's own clock when no clock ever said one, seconds.
const OWN_STEP_S: f64 = 0.5;

/// Ticks whose closing messages an agent keeps to send again: more than a
/// coordinator's log can lag behind the fleet at time factor inf (its recorder
/// flushes every second).
pub const CLOSED_KEPT: usize = 1024;

impl AgentNode {
    /// The agent of `uav` in `scenario`, flying sub-steps of `sub_step_s` seconds and
    /// publishing as `uav-<id>` of `fleet`.
    pub fn new(
        scenario: &scenarios::Scenario,
        uav: UavId,
        fleet: &FleetId,
        sub_step_s: f64,
    ) -> Result<Self, NodeError> {
        let starts = &scenario.fleet().starts;
        let start = *starts.get(uav as usize).ok_or(NodeError::NoSuchUav {
            uav,
            count: starts.len(),
        })?;
        let known = scenario.known_field().occupancy_at(0.0);
        let known_at_start = known.clone();
        let mut schedule = scenario.known_field();
        schedule.equipment.clear();
        schedule.invalidate();
        let grid = (known.width(), known.height());
        let world = TrueWorld::new(scenario.true_field());
        let names: Vec<String> = world
            .field()
            .equipment
            .iter()
            .map(|e| e.name.clone())
            .collect();
        let agent_cfg = AgentConfig::from_scenario(scenario, uav);
        let agent = Agent::new(agent_cfg, known, start, std::f64::consts::FRAC_PI_2)?;
        let fleet_cfg = scenario.fleet();
        let cell_m = scenario.field().cell_size_m;
        let mut inbox = Inbox::default();
        inbox.fleet_size = starts.len() as u32;
        let bounds = Bounds {
            width: grid.0,
            height: grid.1,
            cell_size_m: cell_m,
            uavs: inbox.fleet_size,
        };
        let nonce = protocol::msg::random_id();
        let guard = Guard::new(
            fleet,
            &sender::uav(uav),
            Some(bounds),
            None,
            EpochRule::FromWelcome { nonce },
        );
        // Three times the field's diagonal at cruise, and a minute to spare: longer
        // than any way around the field's obstacles, short of a UAV circling forever.
        let (w, h) = (grid.0 as f64 * cell_m, grid.1 as f64 * cell_m);
        let max_return_s = 3.0 * w.hypot(h) / fleet_cfg.cruise_speed_mps.max(0.1) + 60.0;
        Ok(AgentNode {
            me: uav,
            start,
            agent,
            world,
            schedule,
            // Below a tenth of cruise speed the multirotor counts as hovering.
            metrics: TrackMetrics::new(
                cell_m,
                fleet_cfg.max_turn_rad(),
                0.1 * fleet_cfg.cruise_speed_mps,
            ),
            guard,
            inbox,
            early: EarlyReports::new(names, grid),
            stamper: Stamper::new(fleet, &sender::uav(uav))?,
            sent: Sent::default(),
            sub_step_s,
            clearance_range_m: 4.0 * fleet_cfg.safety_margin_m.max(cell_m),
            next_tick: 1,
            sim_s: 0.0,
            ticks: 0,
            wall: Box::new(|| 0.0),
            failsafe: None,
            closed: std::collections::VecDeque::new(),
            newest_clock: 0,
            resent: 0,
            published_before: 0,
            nonce,
            hello_epoch: 0,
            seq_skipped: 0,
            known_at_start,
            joining: None,
            rejoined: None,
            asking: false,
            return_began_s: 0.0,
            max_return_s,
        })
    }

    /// Times the debug lines of early report applications (snapshot and apply
    /// milliseconds) with `wall`, in seconds; nothing else reads it.
    pub fn with_wall_clock(mut self, wall: impl Fn() -> f64 + Send + 'static) -> Self {
        self.wall = Box::new(wall);
        self
    }

    /// The UAV.
    pub fn uav(&self) -> UavId {
        self.me
    }

    /// The agent.
    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    /// Simulated time at the end of the last tick flown, seconds.
    pub fn sim_s(&self) -> f64 {
        self.sim_s
    }

    /// Messages published so far (those sent again, and those its process sent
    /// before the node, included).
    pub fn published(&self) -> u64 {
        (self.stamper.next_seq() - self.seq_skipped) + self.resent + self.published_before
    }

    /// Counts `n` messages its process published before the node in its totals.
    pub fn with_published_before(mut self, n: u64) -> Self {
        self.published_before = n;
        self
    }

    /// The coordinator sends the clock of a tick this agent flew already: it still
    /// waits for what closed it (a link that dropped, a coordinator frozen past its
    /// lease), or it was resumed from a log that ends before it. Sends again what
    /// closed each such tick it keeps, same messages, oldest tick first; clocks of
    /// ticks it no longer keeps are dropped. Returns whether it sent anything.
    pub fn answer_repeats(&mut self, wire: &mut dyn Wire) -> Result<bool, NodeError> {
        let old: Vec<u64> = self
            .inbox
            .clocks
            .range(..self.next_tick)
            .map(|(k, _)| *k)
            .collect();
        let mut sent = false;
        for k in old {
            let Some((_, step)) = self.inbox.clocks.remove(&k) else {
                continue;
            };
            if k < self.newest_clock {
                continue;
            }
            // The tick is still open for a straggler, which may wait for this agent's
            // report its barrier names (lost with a link or a killed router): that
            // report again first, if kept. Peers that have it drop it as repeated.
            let named = step
                .barrier
                .reports
                .iter()
                .find(|(u, _)| *u == self.me)
                .map(|(_, seq)| *seq);
            let report = named.and_then(|seq| {
                self.closed
                    .iter()
                    .flat_map(|(_, m)| m)
                    .find(|e| e.header.seq == seq && matches!(e.body, Body::ObstacleReport(_)))
            });
            if let Some(env) = report.cloned() {
                wire.publish(&env)?;
                self.resent += 1;
                sent = true;
            }
            let Some((_, messages)) = self.closed.iter().find(|(t, _)| *t == k) else {
                continue;
            };
            tracing::info!(
                uav = self.me,
                tick = k,
                messages = messages.len(),
                "the coordinator asks for a tick flown already; sending what closed it again"
            );
            for env in messages {
                wire.publish(env)?;
                self.resent += 1;
            }
            sent |= !messages.is_empty();
        }
        Ok(sent)
    }

    fn out<'a>(stamper: &'a mut Stamper, wire: &'a mut dyn Wire) -> Out<'a> {
        Out { stamper, wire }
    }

    /// Checks the sealing key of the fleet's messages ([`protocol::auth`]); the
    /// wire seals what the agent sends with the same key.
    pub fn with_key(mut self, key: Option<FleetKey>) -> Self {
        self.guard.set_key(key);
        self
    }

    /// Checks ([`Guard`]) and files one message from the bus, received on `topic`;
    /// what fails a check is dropped and counted (a bad peer must not crash or steer
    /// the agent). The coordinator's welcome to this node's nonce names the epoch the
    /// agent stamps; what came before it is checked then.
    pub fn accept(&mut self, topic: &str, payload: &[u8]) {
        let Some(env) = self.guard.admit(topic, payload) else {
            return;
        };
        if let Body::Welcome(w) = &env.body
            && w.uav == self.me
            && w.nonce == self.nonce
        {
            // The welcome that names the epoch says where this process's sequence
            // numbers go on from (past an earlier process's of this UAV).
            if self.stamper.epoch() == 0 && w.next_seq > self.stamper.next_seq() {
                self.seq_skipped += w.next_seq - self.stamper.next_seq();
                self.stamper.set_next_seq(w.next_seq);
            }
            if let Some(j) = &w.joining
                && j.tick >= self.next_tick
            {
                self.joining = Some((env.header.sim_time_s, j.clone()));
            }
        }
        if let Body::Clock(c) = &env.body
            && let Some(step) = &c.step
        {
            self.newest_clock = self.newest_clock.max(step.tick);
        }
        self.inbox.accept(self.me, env);
        if self.stamper.epoch() == 0
            && let Some(e) = self.guard.epoch()
        {
            self.stamper.set_epoch(e);
            for (topic, payload) in self.guard.take_pending() {
                if let Some(env) = self.guard.admit(&topic, &payload) {
                    self.inbox.accept(self.me, env);
                }
            }
        }
        if let Some((sim_s, j)) = self.joining.take()
            && let Err(e) = self.rejoin(sim_s, &j)
        {
            tracing::warn!(
                uav = self.me,
                "cannot go on from the coordinator's welcome back: {e}"
            );
        }
    }

    /// The coordinator re-admitted this UAV from tick `j.tick`: the agent goes on from
    /// where the fleet knew it (a restarted process knows nothing of its own; one
    /// given up hovered there since), on the coordinator's field with the reports
    /// it holds, and forgets the ticks flown without it.
    fn rejoin(&mut self, sim_s: f64, j: &Joining) -> Result<(), NodeError> {
        let mut known = self.known_at_start.clone();
        for i in 0..known.len() {
            let c = known.cell(i);
            if let Some(free) = j.field.is_free([c.x, c.y]) {
                known.set_obstacle(c, !free);
            }
        }
        let config = self.agent.config().clone();
        let mut agent = Agent::new(config, known, pt(j.position), j.heading_rad)?;
        agent.continue_from(j.distance_m, j.energy_j);
        self.agent = agent;
        let others: Vec<(UavId, u64)> = j
            .reports
            .iter()
            .copied()
            .filter(|(u, _)| *u != self.me)
            .collect();
        self.inbox.rejoin(j.tick, j.field.field_version, &others);
        self.early = EarlyReports::new(self.early.names().to_vec(), self.early.grid());
        self.early.rejoin(&others);
        self.next_tick = j.tick;
        self.sim_s = sim_s;
        self.failsafe = None;
        self.asking = false;
        self.rejoined = Some((j.tick, false));
        tracing::info!(
            uav = self.me,
            tick = j.tick,
            sim_s,
            at = ?j.position,
            field_version = j.field.field_version,
            "re-admitted: going on from where the fleet knew this UAV"
        );
        Ok(())
    }

    /// Whether the coordinator re-admitted this UAV since the last call.
    pub fn take_rejoined(&mut self) -> bool {
        match &mut self.rejoined {
            Some((_, heard)) if !*heard => {
                *heard = true;
                true
            }
            _ => false,
        }
    }

    /// The tick the coordinator re-admitted this UAV at last, if it did.
    pub fn rejoined_at(&self) -> Option<u64> {
        self.rejoined.map(|(t, _)| t)
    }

    /// The coordinator flies on without this UAV ([`Self::given_up`]): it holds where
    /// it is, says so, and asks to be re-admitted (its hellos, [`Self::wants_hello`]).
    /// Returns whether it began to ask.
    pub fn ask_back(&mut self, wire: &mut dyn Wire) -> Result<bool, NodeError> {
        if !self.given_up() {
            return Ok(false);
        }
        self.asking = true;
        self.failsafe = Some(Failsafe::Holding);
        tracing::warn!(
            uav = self.me,
            sim_s = self.sim_s,
            at = ?self.agent.uav().position,
            "the coordinator flies on without this UAV: holding, asking to be re-admitted"
        );
        self.state_telemetry(wire, Vec::new())?;
        Ok(true)
    }

    /// The nonce of this node's hellos.
    pub fn nonce(&self) -> u64 {
        self.nonce
    }

    /// Whether the coordinator's welcome came after the last hello: the next hello
    /// names the epoch, and the coordinator admits the UAV on it.
    pub fn welcomed_since_hello(&self) -> bool {
        self.stamper.epoch() != self.hello_epoch
    }

    /// Messages from the bus dropped so far, by reason.
    pub fn dropped(&self) -> &Drops {
        self.guard.drops()
    }

    /// Whether the agent should (still) say hello: no clock has come yet, or the
    /// mission goes on without it (started late or restarted, or given up) and it
    /// asks to be re-admitted.
    pub fn wants_hello(&self) -> bool {
        (self.next_tick == 1 && self.inbox.has_no_clock())
            || self.late().is_some()
            || (self.asking && self.failsafe == Some(Failsafe::Holding))
    }

    /// Says hello to the coordinator.
    pub fn hello(&mut self, wire: &mut dyn Wire, pid: u32, host: String) -> Result<(), NodeError> {
        let hello = AgentHello {
            uav: self.me,
            pid,
            host,
            software_version: env!("CARGO_PKG_VERSION").to_string(),
            // A process that finds the mission under way without it does not know
            // where its UAV is (the coordinator tells it).
            position: self.late().is_none().then(|| {
                let p = self.agent.uav().position;
                [p.x, p.y]
            }),
            nonce: self.nonce,
        };
        self.hello_epoch = self.stamper.epoch();
        Self::out(&mut self.stamper, wire).send(0.0, hello)?;
        Ok(())
    }

    /// Whether the coordinator has announced a mission phase (it has started).
    pub fn mission_started(&self) -> bool {
        self.inbox.phase.is_some()
    }

    /// The phase that ended the mission, once the coordinator announced it.
    pub fn ended(&self) -> Option<&MissionPhase> {
        self.inbox
            .phase
            .as_ref()
            .filter(|p| matches!(p, MissionPhase::Completed | MissionPhase::Failed { .. }))
    }

    /// The next tick to fly, once its clock has come (none once the failsafe has
    /// taken the agent home: it flies on its own clock, [`Self::fly_alone`]).
    pub fn next_step(&self) -> Option<&(f64, Step)> {
        if matches!(
            self.failsafe,
            Some(Failsafe::Returning | Failsafe::Landed { .. })
        ) {
            return None;
        }
        self.inbox.clocks.get(&self.next_tick)
    }

    /// Whether the coordinator has given this UAV up: it releases later ticks whose
    /// barrier leaves it out, and the tick it waits for is not among them (it was
    /// cut off past the coordinator's rejoin grace, say). It may ask to be
    /// re-admitted ([`Self::ask_back`]).
    pub fn given_up(&self) -> bool {
        let me = self.me;
        self.failsafe.is_none()
            && self.mission_started()
            && self.ended().is_none()
            && self
                .inbox
                .clocks
                .range(self.next_tick.saturating_add(1)..)
                .any(|(_, (_, step))| !step.barrier.agents.contains(&me))
    }

    /// Whether a mission is under way without this agent, which has flown nothing: a
    /// clock of a later tick than the first came (it was restarted, or started late;
    /// tick 2 is never released before every agent has flown tick 1). It says hello
    /// until the coordinator re-admits it.
    pub fn late(&self) -> Option<u64> {
        if self.next_tick != 1 {
            return None;
        }
        self.inbox.clocks.keys().copied().find(|t| *t > 1)
    }

    /// The failsafe the agent is in, if any.
    pub fn failsafe(&self) -> Option<Failsafe> {
        self.failsafe
    }

    /// The coordinator's last pace: simulated seconds per wall second (may be
    /// infinite) and its tick's length, seconds.
    pub fn pace(&self) -> Option<(f64, f64)> {
        self.inbox.pace
    }

    /// The coordinator's liveliness vanished: once the mission has started (and until
    /// it has ended) the agent holds where it is and says so. Returns whether it
    /// began to hold.
    pub fn coordinator_lost(&mut self, wire: &mut dyn Wire) -> Result<bool, NodeError> {
        if !self.mission_started() || self.ended().is_some() || self.failsafe.is_some() {
            return Ok(false);
        }
        self.failsafe = Some(Failsafe::Holding);
        tracing::warn!(
            uav = self.me,
            sim_s = self.sim_s,
            at = ?self.agent.uav().position,
            "coordinator lost: holding"
        );
        self.state_telemetry(wire, Vec::new())?;
        Ok(true)
    }

    /// The coordinator's liveliness is back while the agent holds: it goes on with the
    /// next clock. Returns whether it was holding.
    pub fn coordinator_back(&mut self, wire: &mut dyn Wire) -> Result<bool, NodeError> {
        if self.failsafe != Some(Failsafe::Holding) {
            return Ok(false);
        }
        self.failsafe = None;
        // A coordinator resumed from its log asks again for the ticks its log lacks,
        // from the first of them.
        self.newest_clock = 0;
        tracing::info!(
            uav = self.me,
            sim_s = self.sim_s,
            "coordinator back: resuming"
        );
        self.state_telemetry(wire, Vec::new())?;
        Ok(true)
    }

    /// The coordinator did not come back in time: the agent flies home on its own
    /// clock (or, landed at the end of its route already, stays there).
    pub fn begin_return(&mut self, wire: &mut dyn Wire) -> Result<(), NodeError> {
        if self.failsafe != Some(Failsafe::Holding) {
            return Ok(());
        }
        let out = &mut Self::out(&mut self.stamper, wire);
        self.early
            .apply_without_barrier(&mut self.agent, &mut self.inbox, out, self.sim_s)?;
        let names = self.early.names();
        self.return_began_s = self.sim_s;
        let mut covered = Vec::new();
        if self.agent.state() == AgentState::Done {
            self.failsafe = Some(Failsafe::Landed {
                home: self.at_home(),
            });
            tracing::warn!(
                uav = self.me,
                sim_s = self.sim_s,
                "failsafe: already landed; staying"
            );
        } else {
            covered = handle(
                out,
                &mut self.agent,
                AgentInput::ReturnHome(self.start),
                self.sim_s,
                names,
            )?
            .covered;
            self.failsafe = Some(Failsafe::Returning);
            tracing::warn!(
                uav = self.me,
                sim_s = self.sim_s,
                from = ?self.agent.uav().position,
                home = ?self.start,
                "failsafe: returning to the start"
            );
        }
        self.state_telemetry(wire, covered)?;
        Ok(())
    }

    /// Flies one tick on the agent's own clock while it returns: peers from their own
    /// telemetry, their reports as they come, then the tick as [`Self::fly_tick`]
    /// flies it. Lands at its start, or where it is once the way home has taken
    /// longer than any way around the field could.
    pub fn fly_alone(&mut self, wire: &mut dyn Wire) -> Result<(), NodeError> {
        if self.failsafe != Some(Failsafe::Returning) {
            return Ok(());
        }
        let t0 = self.sim_s;
        let step_s = self.inbox.pace.map_or(OWN_STEP_S, |(_, s)| s);
        {
            let out = &mut Self::out(&mut self.stamper, wire);
            let names = self.early.names();
            let me = self.me;
            let peers: Vec<PeerState> = std::mem::take(&mut self.inbox.peer_fixes)
                .into_iter()
                .filter(|(u, _)| *u != me)
                .map(|(u, (s, t))| PeerState {
                    uav: u,
                    time_s: s,
                    position: pt(t.position),
                    velocity: Vector::new(t.velocity[0], t.velocity[1]),
                    landed: matches!(t.state, FlightState::Done | FlightState::Landed),
                })
                .collect();
            if !peers.is_empty() {
                handle(out, &mut self.agent, AgentInput::Peers(peers), t0, names)?;
            }
            self.early
                .apply_without_barrier(&mut self.agent, &mut self.inbox, out, t0)?;
        }
        let step = Step {
            tick: self.next_tick,
            step_s,
            barrier: Barrier::default(),
            peers: Vec::new(),
        };
        let covered = self.fly(wire, &step, t0)?;
        self.sim_s = t0 + step_s;
        if self.agent.state() == AgentState::Done {
            let home = self.at_home();
            self.failsafe = Some(Failsafe::Landed { home });
            tracing::warn!(uav = self.me, sim_s = self.sim_s, home, at = ?self.agent.uav().position, "failsafe: landed");
        } else if self.sim_s - self.return_began_s > self.max_return_s {
            self.failsafe = Some(Failsafe::Landed { home: false });
            tracing::warn!(uav = self.me, sim_s = self.sim_s, at = ?self.agent.uav().position, "failsafe: no way home in time; landed where it is");
        }
        self.close_tick(wire, step.tick, covered)
    }

    /// Closes `tick` with its telemetry (the cells `covered` in it) and counts it.
    fn close_tick(
        &mut self,
        wire: &mut dyn Wire,
        tick: u64,
        covered: Vec<Cell>,
    ) -> Result<(), NodeError> {
        let done = self.step_done(tick, self.published(), false);
        let t = telemetry(
            &self.agent,
            &self.metrics,
            covered,
            self.flight_state(),
            Some(done),
        );
        Self::out(&mut self.stamper, wire).send(self.sim_s, t)?;
        self.ticks += 1;
        // A welcome back names the tick to go on from; one from the bus at u64::MAX
        // must not wrap.
        self.next_tick = self.next_tick.saturating_add(1);
        Ok(())
    }

    fn at_home(&self) -> bool {
        let cell = self.world.field().base.cell_size();
        (self.agent.uav().position - self.start).norm() <= cell
    }

    /// The state telemetry says: the failsafe's, or the agent's.
    fn flight_state(&self) -> Option<FlightState> {
        self.failsafe.map(|f| match f {
            Failsafe::Holding => FlightState::Holding,
            Failsafe::Returning => FlightState::Returning,
            Failsafe::Landed { .. } => FlightState::Landed,
        })
    }

    /// Telemetry outside a tick (it closes none), when the failsafe changes, with the
    /// cells covered that it reports.
    fn state_telemetry(
        &mut self,
        wire: &mut dyn Wire,
        covered: Vec<Cell>,
    ) -> Result<(), NodeError> {
        let t = telemetry(
            &self.agent,
            &self.metrics,
            covered,
            self.flight_state(),
            None,
        );
        Self::out(&mut self.stamper, wire).send(self.sim_s, t)?;
        Ok(())
    }

    /// The figures a tick's telemetry closes it with.
    fn step_done(&self, tick: u64, messages_published: u64, last: bool) -> StepDone {
        StepDone {
            tick,
            last_report_seq: self.sent.last_report_seq,
            messages_published,
            collisions: self.metrics.collisions,
            max_turn_rad: self.metrics.max_turn_rad,
            replans: self.agent.replans(),
            obstacle_reports: self.sent.reports,
            stop_turns: self.metrics.stop_turns,
            last,
            dropped: self.guard.drops().clone(),
        }
    }

    /// What the next tick's barrier still lacks, in words for a timeout message;
    /// `None` when it is complete (or no clock has come).
    pub fn barrier_missing(&self) -> Option<String> {
        let (_, step) = self.next_step()?;
        self.inbox.missing(self.me, step)
    }

    /// Whether peers' reports wait to be applied (so the loop reads peers' tick
    /// ends first, which decide whether one is applied on a snapshot).
    pub fn reports_waiting(&self) -> bool {
        self.inbox.reports_waiting()
    }

    /// Applies, in barrier order, every peer's report received from the tick just
    /// flown (docs/RUNTIME.md).
    pub fn apply_early(&mut self, wire: &mut dyn Wire) -> Result<(), NodeError> {
        let mut out = Self::out(&mut self.stamper, wire);
        self.early
            .apply(&mut self.agent, &mut self.inbox, &mut out, &*self.wall)
    }

    /// Flies the next tick: applies its barrier in a fixed order (reports by reporter
    /// then sequence, field updates, plan, peers), flies `step_s` in fixed sub-steps
    /// and closes the tick with telemetry. Call once [`Self::barrier_missing`] is
    /// `None`.
    pub fn fly_tick(&mut self, wire: &mut dyn Wire) -> Result<(), NodeError> {
        if self.barrier_missing().is_some() {
            return Err(NodeError::NotReady(self.next_tick));
        }
        let Some((t0, step)) = self.inbox.clocks.remove(&self.next_tick) else {
            return Err(NodeError::NotReady(self.next_tick));
        };
        let mut kept = Vec::new();
        let wire = &mut Keep {
            inner: wire,
            kept: &mut kept,
        };
        self.apply_barrier(wire, &step, t0)?;
        let covered = self.fly(wire, &step, t0)?;
        self.sim_s = t0 + step.step_s;
        self.close_tick(wire, step.tick, covered)?;
        if self.closed.len() >= CLOSED_KEPT {
            self.closed.pop_front();
        }
        self.closed.push_back((step.tick, kept));
        Ok(())
    }

    /// The barrier of `step` in its fixed order. A plan is checked against the field
    /// it was made on: after a crop grows, the coordinator's new route keeps the
    /// margin from the now known block, which as a novel obstacle would need T' and
    /// fail the check.
    fn apply_barrier(
        &mut self,
        wire: &mut dyn Wire,
        step: &Step,
        t0: f64,
    ) -> Result<(), NodeError> {
        let out = &mut Self::out(&mut self.stamper, wire);
        self.early
            .commit(&mut self.agent, &mut self.inbox, step, out, t0)?;
        let names = self.early.names();
        let (gw, gh) = self.early.grid();
        for u in self.inbox.take_field_updates(step.barrier.field_version) {
            let mut changes: Vec<(Cell, bool)> = cells_of(&u.added, gw, gh)
                .into_iter()
                .map(|c| (c, true))
                .collect();
            changes.extend(cells_of(&u.cleared, gw, gh).into_iter().map(|c| (c, false)));
            handle(
                out,
                &mut self.agent,
                AgentInput::KnownMap(changes),
                t0,
                names,
            )?;
        }
        if let Some(p) = self.inbox.take_plan() {
            let plan = RoutePlan {
                plan_version: p.plan_version,
                route: p.route.iter().map(|&q| pt(q)).collect(),
                critical_nodes: p.critical_nodes.clone(),
            };
            handle(out, &mut self.agent, AgentInput::Plan(plan), t0, names)?;
        }
        let me = self.me;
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
            handle(out, &mut self.agent, AgentInput::Peers(peers), t0, names)?;
        }
        Ok(())
    }

    /// Flies `step` from `t0` in fixed sub-steps against the true world; returns the
    /// cells covered.
    fn fly(&mut self, wire: &mut dyn Wire, step: &Step, t0: f64) -> Result<Vec<Cell>, NodeError> {
        let out = &mut Self::out(&mut self.stamper, wire);
        let n = ((step.step_s / self.sub_step_s).round() as u64).max(1);
        let dt = step.step_s / n as f64;
        let names = self.early.names();
        let ahead = self.agent.config().anticipation_s;
        let soon: Vec<Cell> = self
            .schedule
            .changes_between(t0, t0 + step.step_s + ahead)
            .into_iter()
            .filter_map(|(c, blocked)| blocked.then_some(c))
            .collect();
        if !soon.is_empty() {
            handle(
                out,
                &mut self.agent,
                AgentInput::Anticipated(soon),
                t0,
                names,
            )?;
        }
        let mut covered: Vec<Cell> = Vec::new();
        for i in 1..=n {
            let now = t0 + dt * i as f64;
            let outs = self.agent.tick(dt, &self.world, now);
            let mut e = Emitted::default();
            emit(out, &self.agent, &outs, now, &mut e, names)?;
            covered.extend(e.covered);
            self.sent.reports += e.reports;
            if let Some(s) = e.last_report_seq {
                self.sent.last_report_seq = Some(s);
            }
            let u = self.agent.uav();
            let clearance = self.world.at(now).clearance_at(
                u.position,
                Some(u.altitude_m),
                self.clearance_range_m,
            );
            self.metrics.sample(
                u.position,
                u.heading_rad,
                u.speed_mps,
                u.distance_m,
                clearance,
            );
        }
        self.early.flown(step.tick, t0, t0 + step.step_s, dt);
        Ok(covered)
    }

    /// Once the mission has ended (or the failsafe has landed the UAV): sends the last
    /// telemetry with the final message count and says how the mission went.
    pub fn farewell(&mut self, wire: &mut dyn Wire) -> Result<AgentRunSummary, NodeError> {
        let phase = self.ended().cloned().unwrap_or(MissionPhase::Running);
        // The coordinator's end reached the agent after its token had gone: the
        // mission is over, there is nothing to hold for.
        if self.ended().is_some() && self.failsafe == Some(Failsafe::Holding) {
            self.failsafe = None;
        }
        let done = self.step_done(self.next_tick.saturating_sub(1), self.published() + 1, true);
        let t = telemetry(
            &self.agent,
            &self.metrics,
            Vec::new(),
            self.flight_state(),
            Some(done),
        );
        let mut out = Self::out(&mut self.stamper, wire);
        out.send(self.sim_s, t)?;
        let published = self.published();
        tracing::info!(
            uav = self.me,
            ?phase,
            published,
            max_turn_rad = self.metrics.max_turn_rad,
            max_turn_at = ?self.metrics.max_turn_at,
            stop_turns = self.metrics.stop_turns,
            min_clearance_m = self.metrics.min_clearance_m,
            min_clearance_at = ?self.metrics.min_clearance_at,
            failsafe = ?self.failsafe,
            dropped = protocol::guard::describe(self.guard.drops()),
            "mission over"
        );
        Ok(AgentRunSummary {
            uav: self.me,
            phase,
            failsafe: self.failsafe,
            state: self.agent.state(),
            messages_published: published,
            ticks: self.ticks,
            distance_m: self.agent.uav().distance_m,
            dropped: self.guard.drops().clone(),
        })
    }
}

/// Hands `input` to the agent and publishes what it caused at `sim_s`.
fn handle(
    out: &mut Out<'_>,
    agent: &mut Agent,
    input: AgentInput,
    sim_s: f64,
    names: &[String],
) -> Result<Emitted, NodeError> {
    let outs = agent.handle(input);
    let mut e = Emitted::default();
    emit(out, agent, &outs, sim_s, &mut e, names)?;
    Ok(e)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use protocol::msg::{Clock, MissionStatus, Plan, PlanReason, Region, Welcome};

    /// One UAV on an open 40 m x 20 m field.
    const FIELD: &str = r#"
name = "node_unit"
seed = 1
time_factor = 4.0

[field]
width_m = 40.0
height_m = 20.0
cell_size_m = 1.0

[fleet]
count = 2
starts = [[2.5, 10.5], [2.5, 2.5]]
cruise_speed_mps = 4.0
max_turn_deg = 90.0
sensor_radius_m = 6.0
swath_width_m = 4.0
safety_margin_m = 1.0

[mission]
kind = "coverage"
max_sim_s = 60.0
"#;

    struct Coordinator {
        stamper: Stamper,
    }

    impl Coordinator {
        /// A coordinator of epoch `epoch` that has welcomed `node`.
        fn welcoming(node: &mut AgentNode, epoch: u64) -> Coordinator {
            let fleet = FleetId::new("node-unit").unwrap();
            let mut c = Coordinator {
                stamper: Stamper::new(&fleet, sender::COORDINATOR)
                    .unwrap()
                    .with_epoch(epoch),
            };
            let welcome = Welcome::to(node.uav(), node.nonce());
            c.send(node, 0.0, welcome);
            c
        }

        fn send(&mut self, node: &mut AgentNode, sim_s: f64, body: impl Into<Body>) {
            let env = self.stamper.stamp(sim_s, body);
            node.accept(
                env.topic().unwrap().as_str(),
                &protocol::codec::encode(&env).unwrap(),
            );
        }

        fn clock(&mut self, node: &mut AgentNode, tick: u64, agents: Vec<UavId>) {
            let t0 = (tick - 1) as f64 * 0.5;
            let clock = Clock {
                sim_time_s: t0,
                time_factor: 4.0,
                paused: false,
                step: Some(Step {
                    tick,
                    step_s: 0.5,
                    barrier: Barrier {
                        plans: vec![(0, 1)],
                        field_version: 0,
                        reports: Vec::new(),
                        agents,
                    },
                    peers: Vec::new(),
                }),
            };
            self.send(node, t0, clock);
        }
    }

    /// uav-0 flying east along y = 10.5 for `ticks` ticks of 0.5 s.
    fn flying(ticks: u64) -> (AgentNode, Coordinator, Vec<Envelope>) {
        let scenario = scenarios::Scenario::parse(FIELD, "node_unit.toml").unwrap();
        let fleet = FleetId::new("node-unit").unwrap();
        let mut node = AgentNode::new(&scenario, 0, &fleet, 0.05).unwrap();
        let mut c = Coordinator::welcoming(&mut node, 1);
        c.send(
            &mut node,
            0.0,
            Plan {
                plan_version: 1,
                uav: 0,
                field_version: 0,
                reason: PlanReason::Initial,
                route: vec![[2.5, 10.5], [37.5, 10.5]],
                critical_nodes: Vec::new(),
                region: Region::new(),
                length_m: 35.0,
                energy_j: 0.0,
            },
        );
        c.send(
            &mut node,
            0.0,
            MissionStatus {
                phase: MissionPhase::Running,
                summary: None,
            },
        );
        let mut out = Vec::new();
        for tick in 1..=ticks {
            c.clock(&mut node, tick, vec![0]);
            assert!(node.barrier_missing().is_none());
            node.fly_tick(&mut out).unwrap();
        }
        (node, c, out)
    }

    #[test]
    fn a_repeated_clock_of_the_tick_flown_last_is_answered_with_what_closed_it() {
        let (mut node, mut c, out) = flying(3);
        let closed: Vec<Envelope> = out
            .iter()
            .filter(|e| matches!(&e.body, Body::Telemetry(t) if t.step.as_ref().is_some_and(|s| s.tick == 3)))
            .cloned()
            .collect();
        assert_eq!(closed.len(), 1);
        let before = node.published();
        // A clock of an older tick is dropped unanswered.
        c.clock(&mut node, 2, vec![0]);
        let mut again = Vec::new();
        assert!(!node.answer_repeats(&mut again).unwrap());
        assert!(again.is_empty());
        c.clock(&mut node, 3, vec![0]);
        assert!(node.answer_repeats(&mut again).unwrap());
        assert_eq!(again, closed, "the same messages, sent again");
        assert_eq!(node.published(), before + 1, "and counted as published");
    }

    #[test]
    fn a_coordinator_resumed_from_a_lagging_log_gets_every_tick_it_lacks_again() {
        let (mut node, mut c, out) = flying(5);
        let closing = |tick: u64| -> Vec<Envelope> {
            out.iter()
                .filter(|e| match &e.body {
                    Body::Telemetry(t) => t.step.as_ref().is_some_and(|s| s.tick == tick),
                    _ => false,
                })
                .cloned()
                .collect()
        };
        let mut held = Vec::new();
        assert!(node.coordinator_lost(&mut held).unwrap());
        assert!(node.coordinator_back(&mut held).unwrap());
        // The resumed coordinator's log ends after tick 2: it releases 3, 4 and 5
        // again, and each is answered with what closed it then.
        for tick in 3..=5 {
            c.clock(&mut node, tick, vec![0]);
            let mut again = Vec::new();
            assert!(node.answer_repeats(&mut again).unwrap(), "tick {tick}");
            assert_eq!(again, closing(tick), "tick {tick}: the same messages");
            assert!(node.next_step().is_none(), "nothing new to fly yet");
        }
        c.clock(&mut node, 6, vec![0]);
        assert_eq!(node.next_step().map(|(_, s)| s.tick), Some(6));
        let mut flown = Vec::new();
        node.fly_tick(&mut flown).unwrap();
        assert!(flown.iter().any(|e| matches!(&e.body, Body::Telemetry(t) if t.step.as_ref().is_some_and(|s| s.tick == 6))));
    }

    #[test]
    fn an_agent_that_flew_nothing_sees_a_mission_under_way_without_it() {
        let scenario = scenarios::Scenario::parse(FIELD, "node_unit.toml").unwrap();
        let fleet = FleetId::new("node-unit").unwrap();
        let mut node = AgentNode::new(&scenario, 0, &fleet, 0.05).unwrap();
        let mut c = Coordinator::welcoming(&mut node, 1);
        c.clock(&mut node, 1, vec![0, 1]);
        assert_eq!(node.late(), None, "its first tick");
        c.clock(&mut node, 40, vec![0, 1]);
        assert_eq!(node.late(), Some(40));
        let (flown, _, _) = flying(1);
        assert_eq!(flown.late(), None);
    }

    #[test]
    fn messages_of_another_mission_are_dropped_counted_and_reported() {
        let (mut node, mut c, _) = flying(2);
        let fleet = FleetId::new("node-unit").unwrap();
        let mut old = Coordinator {
            stamper: Stamper::new(&fleet, sender::COORDINATOR)
                .unwrap()
                .with_epoch(2),
        };
        old.send(
            &mut node,
            1.0,
            MissionStatus {
                phase: MissionPhase::Completed,
                summary: None,
            },
        );
        old.clock(&mut node, 3, vec![0]);
        assert_eq!(node.ended(), None, "another mission's status ends nothing");
        let want: Drops = [(protocol::guard::DropReason::ForeignEpoch, 2)].into();
        assert_eq!(node.dropped(), &want);
        c.clock(&mut node, 3, vec![0]);
        let mut out = Vec::new();
        node.fly_tick(&mut out).unwrap();
        let step = out.iter().find_map(|e| match &e.body {
            Body::Telemetry(t) => t.step.clone(),
            _ => None,
        });
        assert_eq!(step.map(|s| s.dropped), Some(want), "its telemetry says so");
        assert!(
            out.iter().all(|e| e.header.epoch == 1),
            "it stamps its mission's epoch"
        );
    }

    #[test]
    fn a_replay_heard_before_the_welcome_neither_names_the_epoch_nor_is_lost_count() {
        let scenario = scenarios::Scenario::parse(FIELD, "node_unit.toml").unwrap();
        let fleet = FleetId::new("node-unit").unwrap();
        let mut node = AgentNode::new(&scenario, 0, &fleet, 0.05).unwrap();
        let mut old = Coordinator {
            stamper: Stamper::new(&fleet, sender::COORDINATOR)
                .unwrap()
                .with_epoch(2),
        };
        // A replayed log: its welcome (to the recorded process's nonce), its status,
        // its first clock.
        let recorded = Welcome::to(0, node.nonce() ^ 1);
        old.send(&mut node, 0.0, recorded);
        old.send(
            &mut node,
            0.0,
            MissionStatus {
                phase: MissionPhase::Running,
                summary: None,
            },
        );
        old.clock(&mut node, 1, vec![0]);
        assert!(!node.mission_started(), "nothing taken before the welcome");
        assert!(node.dropped().is_empty(), "kept, not yet judged");
        let mut out = Vec::new();
        node.hello(&mut out, 1, "h".into()).unwrap();
        assert_eq!(
            out[0].header.epoch, 0,
            "a hello before the welcome names none"
        );
        let mut c = Coordinator::welcoming(&mut node, 1);
        assert!(node.welcomed_since_hello());
        let want: Drops = [(protocol::guard::DropReason::ForeignEpoch, 3)].into();
        assert_eq!(node.dropped(), &want, "judged once the welcome came");
        assert!(!node.mission_started());
        node.hello(&mut out, 1, "h".into()).unwrap();
        assert_eq!(
            out[1].header.epoch, 1,
            "the next hello names the live epoch"
        );
        assert!(!node.welcomed_since_hello());
        c.send(
            &mut node,
            0.0,
            MissionStatus {
                phase: MissionPhase::Running,
                summary: None,
            },
        );
        assert!(node.mission_started());
    }

    #[test]
    fn later_clocks_without_this_uav_mean_it_was_given_up() {
        let (mut node, mut c, _) = flying(2);
        assert!(!node.given_up());
        // Tick 3 lost on the way; tick 4 waits for uav-1 only.
        c.clock(&mut node, 4, vec![1]);
        assert!(node.given_up());
    }

    /// A welcome back re-admitting uav-0 at `tick`, at `position`, on a field where
    /// the cell (20, 5) is known blocked (field version 3), uav-1's reports up to 7
    /// in it.
    fn welcome_back(node: &AgentNode, tick: u64, position: [f64; 2]) -> Welcome {
        let (w, h) = (40, 20);
        let mut cells = vec![protocol::msg::FieldMap::FREE; w * h];
        cells[5 * w + 20] = protocol::msg::FieldMap::OBSTACLE;
        Welcome {
            joining: Some(Box::new(Joining {
                tick,
                position,
                heading_rad: 0.0,
                distance_m: 12.0,
                energy_j: 900.0,
                field: protocol::msg::FieldMap {
                    width: w as u32,
                    height: h as u32,
                    cell_size_m: 1.0,
                    field_version: 3,
                    cells,
                },
                reports: vec![(1, 7)],
            })),
            ..Welcome::to(node.uav(), node.nonce())
        }
    }

    #[test]
    fn a_uav_given_up_holds_asks_back_and_goes_on_from_its_welcome_back() {
        let (mut node, mut c, _) = flying(2);
        c.clock(&mut node, 4, vec![1]);
        let mut out = Vec::new();
        assert!(node.ask_back(&mut out).unwrap());
        assert_eq!(node.failsafe(), Some(Failsafe::Holding));
        assert!(node.wants_hello(), "it asks to be re-admitted");
        // A welcome back for another process is not its own.
        let mut other = welcome_back(&node, 6, [10.5, 10.5]);
        other.nonce ^= 1;
        c.send(&mut node, 2.5, other);
        assert!(!node.take_rejoined());
        let back = welcome_back(&node, 6, [10.5, 10.5]);
        c.send(&mut node, 2.5, back);
        assert!(node.take_rejoined());
        assert!(!node.take_rejoined(), "heard once");
        assert_eq!(node.failsafe(), None);
        assert!(!node.wants_hello());
        assert_eq!(node.rejoined_at(), Some(6));
        let u = node.agent().uav();
        assert_eq!((u.position.x, u.position.y), (10.5, 10.5));
        assert_eq!(u.distance_m, 12.0);
        assert!(
            !node
                .agent()
                .planner()
                .map()
                .grid()
                .is_free(Cell::new(20, 5))
        );
        // Tick 6's barrier names field version 3 and uav-1's report 7: both held.
        let clock = Clock {
            sim_time_s: 2.5,
            time_factor: 4.0,
            paused: false,
            step: Some(Step {
                tick: 6,
                step_s: 0.5,
                barrier: Barrier {
                    plans: vec![(0, 1)],
                    field_version: 3,
                    reports: vec![(1, 7)],
                    agents: vec![0, 1],
                },
                peers: Vec::new(),
            }),
        };
        c.send(&mut node, 2.5, clock);
        assert_eq!(node.barrier_missing(), None);
        node.fly_tick(&mut out).unwrap();
        assert_eq!(node.sim_s(), 3.0);
    }

    #[test]
    fn a_restarted_process_goes_on_past_the_sequence_numbers_of_the_one_before() {
        let scenario = scenarios::Scenario::parse(FIELD, "node_unit.toml").unwrap();
        let fleet = FleetId::new("node-unit").unwrap();
        let mut node = AgentNode::new(&scenario, 0, &fleet, 0.05).unwrap();
        let mut out = Vec::new();
        node.hello(&mut out, 1, "test".into()).unwrap();
        let mut c = Coordinator {
            stamper: Stamper::new(&fleet, sender::COORDINATOR)
                .unwrap()
                .with_epoch(1),
        };
        let welcome = Welcome {
            next_seq: 1 << 24,
            ..Welcome::to(0, node.nonce())
        };
        c.send(&mut node, 0.0, welcome);
        // A clock of a tick under way: the mission goes on without it.
        c.clock(&mut node, 40, vec![1]);
        assert_eq!(node.late(), Some(40));
        assert!(node.wants_hello());
        node.hello(&mut out, 1, "test".into()).unwrap();
        assert_eq!(out[1].header.seq, 1 << 24);
        assert_eq!(node.published(), 2, "numbers jumped over are not messages");
        let back = welcome_back(&node, 41, [30.5, 4.5]);
        c.send(&mut node, 20.0, back);
        assert!(node.take_rejoined());
        assert_eq!(node.late(), None);
        assert!(!node.wants_hello());
    }

    #[test]
    fn lost_coordinator_holding_then_home_on_its_own_clock() {
        let (mut node, _, _) = flying(8);
        let mut out = Vec::new();
        assert!(node.coordinator_lost(&mut out).unwrap());
        assert_eq!(node.failsafe(), Some(Failsafe::Holding));
        let at = node.agent().uav().position;
        assert!(at.x > 6.0, "it flew east before: {at:?}");
        assert!(
            node.coordinator_back(&mut out).unwrap(),
            "back in time: resumes"
        );
        assert_eq!(node.failsafe(), None);
        assert!(node.coordinator_lost(&mut out).unwrap());
        node.begin_return(&mut out).unwrap();
        assert_eq!(node.failsafe(), Some(Failsafe::Returning));
        assert_eq!(node.pace(), Some((4.0, 0.5)));
        for _ in 0..200 {
            if node.failsafe() != Some(Failsafe::Returning) {
                break;
            }
            node.fly_alone(&mut out).unwrap();
        }
        assert_eq!(node.failsafe(), Some(Failsafe::Landed { home: true }));
        let home = node.agent().uav().position;
        assert!((home - Point::new(2.5, 10.5)).norm() <= 1.0, "{home:?}");
        let states: Vec<FlightState> = out
            .iter()
            .filter_map(|e| match &e.body {
                Body::Telemetry(t) => Some(t.state),
                _ => None,
            })
            .collect();
        assert_eq!(states.first(), Some(&FlightState::Holding));
        assert_eq!(states.last(), Some(&FlightState::Landed));
        assert!(states.contains(&FlightState::Returning));
        let summary = node.farewell(&mut out).unwrap();
        assert_eq!(summary.failsafe, Some(Failsafe::Landed { home: true }));
    }
}
