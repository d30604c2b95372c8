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
use field_model::{Cell, Point, Vector};
use protocol::msg::{
    AgentHello, Body, Envelope, FlightState, MissionPhase, Stamper, Step, StepDone, UavId,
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
    inbox: Inbox,
    early: EarlyReports,
    stamper: Stamper,
    sent: Sent,
    /// Flight simulation sub-step, seconds.
    sub_step_s: f64,
    altitude_m: f64,
    /// How far the true clearance is measured, metres.
    clearance_range_m: f64,
    next_tick: u64,
    sim_s: f64,
    ticks: u64,
    /// Wall seconds, for the timings of debug lines only (0 unless given).
    wall: Box<dyn Fn() -> f64 + Send>,
}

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
            inbox: Inbox::default(),
            early: EarlyReports::new(names, grid),
            stamper: Stamper::new(fleet, &sender::uav(uav))?,
            sent: Sent::default(),
            sub_step_s,
            altitude_m: fleet_cfg.altitude_m,
            clearance_range_m: 4.0 * fleet_cfg.safety_margin_m.max(cell_m),
            next_tick: 1,
            sim_s: 0.0,
            ticks: 0,
            wall: Box::new(|| 0.0),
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

    /// Messages published so far.
    pub fn published(&self) -> u64 {
        self.stamper.next_seq()
    }

    fn out<'a>(stamper: &'a mut Stamper, wire: &'a mut dyn Wire) -> Out<'a> {
        Out { stamper, wire }
    }

    /// Decodes and files one message from the bus; bytes that do not decode or
    /// validate are dropped with a warning (a bad peer must not crash the agent).
    pub fn accept(&mut self, payload: &[u8]) {
        self.inbox.accept(self.me, payload);
    }

    /// Whether the agent should (still) say hello: no clock has come yet.
    pub fn wants_hello(&self) -> bool {
        self.next_tick == 1 && self.inbox.has_no_clock()
    }

    /// Says hello to the coordinator.
    pub fn hello(&mut self, wire: &mut dyn Wire, pid: u32, host: String) -> Result<(), NodeError> {
        let hello = AgentHello {
            uav: self.me,
            pid,
            host,
            software_version: env!("CARGO_PKG_VERSION").to_string(),
            position: Some([self.start.x, self.start.y]),
        };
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

    /// The next tick to fly, once its clock has come.
    pub fn next_step(&self) -> Option<&(f64, Step)> {
        self.inbox.clocks.get(&self.next_tick)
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
        self.apply_barrier(wire, &step, t0)?;
        let covered = self.fly(wire, &step, t0)?;
        let mut out = Self::out(&mut self.stamper, wire);
        self.sim_s = t0 + step.step_s;
        let done = StepDone {
            tick: step.tick,
            last_report_seq: self.sent.last_report_seq,
            messages_published: out.stamper.next_seq(),
            collisions: self.metrics.collisions,
            max_turn_rad: self.metrics.max_turn_rad,
            replans: self.agent.replans(),
            obstacle_reports: self.sent.reports,
            stop_turns: self.metrics.stop_turns,
            last: false,
        };
        let t = telemetry(&self.agent, &self.metrics, covered, self.altitude_m, done);
        out.send(self.sim_s, t)?;
        self.ticks += 1;
        self.next_tick += 1;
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
            let clearance = self
                .world
                .at(now)
                .clearance_m(u.position, self.clearance_range_m);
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

    /// Once the mission has ended: sends the last telemetry with the final message
    /// count and says how the mission went.
    pub fn farewell(&mut self, wire: &mut dyn Wire) -> Result<AgentRunSummary, NodeError> {
        let phase = self.ended().cloned().unwrap_or(MissionPhase::Running);
        let mut out = Self::out(&mut self.stamper, wire);
        let done = StepDone {
            tick: self.next_tick.saturating_sub(1),
            last_report_seq: self.sent.last_report_seq,
            messages_published: out.stamper.next_seq() + 1,
            collisions: self.metrics.collisions,
            max_turn_rad: self.metrics.max_turn_rad,
            replans: self.agent.replans(),
            obstacle_reports: self.sent.reports,
            stop_turns: self.metrics.stop_turns,
            last: true,
        };
        let t = telemetry(
            &self.agent,
            &self.metrics,
            Vec::new(),
            self.altitude_m,
            done,
        );
        out.send(self.sim_s, t)?;
        let published = out.stamper.next_seq();
        tracing::info!(
            uav = self.me,
            ?phase,
            published,
            max_turn_rad = self.metrics.max_turn_rad,
            max_turn_at = ?self.metrics.max_turn_at,
            stop_turns = self.metrics.stop_turns,
            min_clearance_m = self.metrics.min_clearance_m,
            min_clearance_at = ?self.metrics.min_clearance_at,
            "mission over"
        );
        Ok(AgentRunSummary {
            uav: self.me,
            phase,
            state: self.agent.state(),
            messages_published: published,
            ticks: self.ticks,
            distance_m: self.agent.uav().distance_m,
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
