//! The agent: one UAV's state machine, without I/O.
//!
//! An [`Agent`] holds the local map (the coordinator's known G, plus what it sensed and
//! what others reported, kept in an [`IdStar`] planner whose distance field and D* Lite
//! search follow every change), the current flight plan (the coordinator's route, its
//! critical nodes and the smoothed [`Trajectory`] being flown), and its simulated
//! flight. The runtime drives it from a loop:
//!
//! - [`Agent::handle`] takes an [`AgentInput`]: a new plan, a sensor reading, another
//!   UAV's obstacle report, another UAV's position, or changes of the known map;
//! - [`Agent::tick`] advances it by `dt` against the true world: it senses, updates its
//!   map, replans if its path ahead is blocked, flies, and records coverage;
//!
//! and both return [`AgentOutput`]s: telemetry, obstacle reports to share, covered
//! cells, state changes, and a [`ReplanRecord`] for every replanning call (serde, so it
//! can be recorded and re-run with [`ReplanRequest::rerun`](crate::idstar::ReplanRequest::rerun)).
//!
//! Replanning: when a sensed or reported obstacle, or a moving obstacle's predicted
//! position, blocks the trajectory ahead, the agent asks ID* for a detour from a lead
//! point ahead of it to a rejoin point on the route beyond the blocked part, splices
//! the detour into its trajectory and continues the route after it (state
//! [`AgentState::Replanning`] while on the detour). A report from another UAV is
//! checked against the whole remaining trajectory at once, so the agent replans long
//! before it could sense the obstacle itself. When no safe detour exists the agent
//! holds position in [`AgentState::Unsafe`] and retries as its map changes.
//!
//! ```
//! use drone_agent::agent::RoutePlan;
//! use drone_agent::sim::sensor::TrueWorld;
//! use drone_agent::{Agent, AgentConfig, AgentInput, AgentOutput, AgentState};
//! use field_model::{dynamic::DynamicField, Grid, Point};
//!
//! let known = Grid::new(80, 20, 1.0).unwrap();
//! let world = TrueWorld::new(DynamicField::new(known.clone(), 1.0));
//! let config = AgentConfig::new(1, 1.0, std::f64::consts::PI / 6.0, 1.5);
//! let mut agent = Agent::new(config, known, Point::new(5.5, 10.5), 0.0).unwrap();
//! agent.handle(AgentInput::Plan(RoutePlan {
//!     plan_version: 1,
//!     route: vec![Point::new(5.5, 10.5), Point::new(75.5, 10.5)],
//!     critical_nodes: vec![],
//! }));
//! let (mut t, mut covered) = (0.0, 0);
//! while agent.state() != AgentState::Done && t < 60.0 {
//!     t += 0.05;
//!     for out in agent.tick(0.05, &world, t) {
//!         if let AgentOutput::Covered(c) = out {
//!             covered += c.cells.len();
//!         }
//!     }
//! }
//! assert_eq!(agent.state(), AgentState::Done);
//! assert!(covered >= 70 * 4, "a 4 m swath along 70 m");
//! ```

use crate::error::{AgentError, non_negative, positive};
use crate::idstar::escape;
use crate::idstar::separation::{ObstacleSource, TrackedObstacle};
use crate::idstar::smoothing::Smoother;
use crate::idstar::{
    DetourQuery, IdStar, IdStarParams, Rejoin, ReplanOutcome, ReplanRecord, ReplanRequest,
};
use crate::sim::flight::{self, FlightParams, StepOutcome, UavState};
use crate::sim::sensor::{self, SensorParams, SensorReading, TrueWorld};
use crate::trajectory::Trajectory;
use field_model::geometry::{Point, Vector, angle_between};
use field_model::{Cell, Grid};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

mod climb;
mod detour;
mod flight_step;
mod map;
mod right_of_way;

pub use climb::CLIMB_HEADROOM_M;

/// Where a UAV will be along a trajectory, timed by the flight model.
#[derive(Clone, Copy, Debug, PartialEq)]
struct TimedPoint {
    /// Seconds from now.
    tau_s: f64,
    /// Position, metres.
    position: Point,
    /// Arc length along the trajectory, metres.
    progress_m: f64,
}

/// The first predicted meeting of a timed track with a threat's radius.
#[derive(Clone, Debug, PartialEq)]
struct Conflict {
    /// Seconds from now.
    tau_s: f64,
    /// Predicted distance to the threat then, metres.
    distance_m: f64,
    /// What it meets.
    threat: ObstacleSource,
}

/// How far ahead a UAV with the right of way looks for one that failed to give way,
/// seconds: about the time two UAVs closing at cruise need to stop and turn away.
const EMERGENCY_HORIZON_S: f64 = 1.5;

/// Sampling step of that look-ahead, seconds.
const EMERGENCY_STEP_S: f64 = 0.25;

/// What an agent is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum AgentState {
    /// No plan: hovering.
    Idle,
    /// Following the coordinator's route.
    Flying,
    /// Following an ID* detour until it rejoins the route.
    Replanning,
    /// Route complete.
    Done,
    /// No safe path: holding position and retrying as the map changes.
    Unsafe,
}

/// The coordinator's route for this UAV.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoutePlan {
    /// Version, echoed in telemetry.
    pub plan_version: u64,
    /// The route as a polyline, field frame, metres; flown from the first point.
    pub route: Vec<Point>,
    /// Indices into `route` of the critical nodes, increasing; empty means every point.
    pub critical_nodes: Vec<u32>,
}

/// Another UAV's position and velocity (from its telemetry).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerState {
    /// Its id.
    pub uav: u32,
    /// When, simulated seconds.
    pub time_s: f64,
    /// Position, metres.
    pub position: Point,
    /// Velocity, m/s.
    pub velocity: Vector,
    /// Its route is complete and it has landed where it ended: no longer an airborne
    /// obstacle (it takes off again with a new plan).
    pub landed: bool,
}

/// Moving equipment seen by a UAV.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MovingSighting {
    /// Equipment name.
    pub name: String,
    /// Reference position, metres.
    pub position: Point,
    /// Velocity, m/s.
    pub velocity: Vector,
    /// Footprint cells seen.
    pub cells: Vec<Cell>,
    /// Height of its top above the ground, metres, if known.
    pub height_m: Option<f64>,
}

/// Obstacles a UAV sensed that the map did not know.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObstacleReport {
    /// The UAV that sensed them.
    pub reporter: u32,
    /// When, simulated seconds.
    pub sensed_s: f64,
    /// Static cells newly seen blocked, row-major.
    pub added: Vec<Cell>,
    /// Cells newly seen free, row-major.
    pub cleared: Vec<Cell>,
    /// Moving equipment, with velocity.
    pub moving: Vec<MovingSighting>,
}

/// An input to [`Agent::handle`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum AgentInput {
    /// A new route from the coordinator (replaces the current one).
    Plan(RoutePlan),
    /// A sensor reading (the agent also senses by itself in [`Agent::tick`]).
    Sensed(SensorReading),
    /// Another UAV's obstacle report.
    Report(ObstacleReport),
    /// Other UAVs' positions, all those of one tick together: the moving-obstacle
    /// layer is rebuilt and the route checked once for the lot, not once per peer.
    Peers(Vec<PeerState>),
    /// The coordinator's known map changed (`true` = now an obstacle).
    KnownMap(Vec<(Cell, bool)>),
    /// Cells a known scheduled change (a crop growing past the flight floor, an
    /// obstruction) will block soon: the agent treats them as blocked from now on, so
    /// it leaves or avoids them before they block, and its sensor does not clear them.
    Anticipated(Vec<Cell>),
    /// Failsafe: fly back to `home` by the way the agent's own map allows (the straight
    /// line, with ID* detours around every part of it that map blocks, giving way and
    /// escaping as on any route) and land there. Nothing is covered from now on.
    ReturnHome(Point),
}

/// The UAV's state after a tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    /// The UAV.
    pub uav: u32,
    /// Simulated time, seconds.
    pub time_s: f64,
    /// Position, metres.
    pub position: Point,
    /// Heading, radians.
    pub heading_rad: f64,
    /// Velocity, m/s.
    pub velocity: Vector,
    /// Remaining battery, joules.
    pub battery_j: f64,
    /// Remaining battery as a fraction of capacity.
    pub battery_fraction: f64,
    /// Distance flown, metres.
    pub distance_m: f64,
    /// Energy used, joules.
    pub energy_j: f64,
    /// Version of the plan flown (0 before the first).
    pub plan_version: u64,
    /// State.
    pub state: AgentState,
    /// Smallest clearance to the agent's known obstacles so far, metres.
    pub min_clearance_m: f64,
}

/// Cells covered since the previous report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoverageReport {
    /// The UAV.
    pub uav: u32,
    /// Period start, simulated seconds.
    pub from_s: f64,
    /// Period end, simulated seconds.
    pub to_s: f64,
    /// Cells whose centre came within half the swath width of the flown path, in the
    /// order first covered.
    pub cells: Vec<Cell>,
}

/// A state change and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateChange {
    /// When, simulated seconds.
    pub time_s: f64,
    /// Before.
    pub from: AgentState,
    /// After.
    pub to: AgentState,
    /// Why, for logs.
    pub reason: String,
}

/// An output of [`Agent::handle`] or [`Agent::tick`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum AgentOutput {
    /// Where the UAV is (once per tick).
    Telemetry(Telemetry),
    /// Obstacles to share with the fleet.
    Report(ObstacleReport),
    /// Cells covered.
    Covered(CoverageReport),
    /// A replanning call, to record.
    Replanned(Box<ReplanRecord>),
    /// The state changed.
    State(StateChange),
}

/// Agent parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentConfig {
    /// This UAV's id.
    pub uav: u32,
    /// The local planner.
    pub idstar: IdStarParams,
    /// The flight model (its `min_turn_radius_m` must match the smoother's).
    pub flight: FlightParams,
    /// The sensor.
    pub sensor: SensorParams,
    /// Width of the strip one pass covers, metres; 4.0 by default.
    pub swath_width_m: f64,
    /// Time between coverage reports, seconds; 1.0 by default.
    pub coverage_period_s: f64,
    /// Time between two reports of the same moving equipment, seconds; 1.0 by default.
    pub moving_report_period_s: f64,
    /// The detour starts at least this far ahead in time, seconds (reaction time);
    /// 0.5 by default.
    pub reaction_time_s: f64,
    /// Rejoin points offered to ID*; 4 by default.
    pub rejoin_candidates: usize,
    /// Replans for moving obstacles at most this often, seconds; 0.5 by default.
    pub moving_replan_period_s: f64,
    /// While unsafe, retry this often even if nothing changed, seconds; 1.0 by default.
    pub unsafe_retry_s: f64,
    /// A hovering UAV flees when a moving obstacle's prediction reaches it within this
    /// time, and an escape ends where it stays clear this long, seconds; 6.0 by
    /// default (twice the separation horizon: time to yaw, accelerate and get away).
    pub escape_horizon_s: f64,
    /// An escape ends where no prediction reaches the UAV for this long, seconds; 30.0
    /// by default (out of the obstacle's way, not just a few seconds ahead of it).
    pub escape_hold_s: f64,
    /// Known scheduled blockings are anticipated this far ahead, seconds; 30.0 by
    /// default (time to fly out of a field that is about to block).
    pub anticipation_s: f64,
    /// Flight altitude above the ground, metres; 10.0 by default.
    pub altitude_m: f64,
    /// Highest altitude the UAV may climb to over moving machinery when nothing else
    /// keeps it clear, metres; `altitude_m` (never climb) by default.
    pub max_altitude_m: f64,
}

impl AgentConfig {
    /// A configuration for a field of `cell_size` metres and a turn limit of
    /// `max_turn_rad` per cell, with safety margin `margin_m`; everything else at
    /// defaults, the turn radius shared by the smoother and the flight model.
    pub fn new(uav: u32, cell_size: f64, max_turn_rad: f64, margin_m: f64) -> Self {
        let r_min = cell_size / max_turn_rad;
        let mut idstar = IdStarParams::default();
        idstar.smoothing.min_turn_radius_m = r_min;
        idstar.safety.threshold_m = margin_m;
        idstar.safety.delta_moving_m = margin_m;
        idstar.collision.margin_m = margin_m;
        idstar.collision.sample_step_m = 0.25 * cell_size;
        idstar.collision.neighbourhood_m = 3.0 * margin_m.max(cell_size);
        idstar.separation.separation_radius_m = 2.0 * margin_m;
        let flight = FlightParams {
            min_turn_radius_m: r_min,
            turn_window_m: cell_size,
            cruise_speed_mps: idstar.cruise_speed_mps,
            ..FlightParams::default()
        };
        Self {
            uav,
            idstar,
            flight,
            sensor: SensorParams::default(),
            swath_width_m: 4.0,
            coverage_period_s: 1.0,
            moving_report_period_s: 1.0,
            reaction_time_s: 0.5,
            rejoin_candidates: 4,
            moving_replan_period_s: 0.5,
            unsafe_retry_s: 1.0,
            escape_horizon_s: 6.0,
            escape_hold_s: 30.0,
            anticipation_s: 30.0,
            altitude_m: 10.0,
            max_altitude_m: 10.0,
        }
    }

    /// The configuration of UAV `uav` in a scenario: the fleet's speed, turn limit,
    /// sensor, swath, battery and margin, the environment's wind, the energy model and
    /// `[planner.idstar]`.
    pub fn from_scenario(scenario: &scenarios::Scenario, uav: u32) -> Self {
        let fleet = scenario.fleet();
        let cell = scenario.field().cell_size_m;
        let mut c = Self::new(uav, cell, fleet.max_turn_rad(), fleet.safety_margin_m);
        let ids = &scenario.planner().idstar;
        let energy = scenario.energy_model();
        c.idstar.cost.w_length = ids.w_length;
        c.idstar.cost.w_energy = ids.w_energy;
        c.idstar.cost.w_safety = ids.w_safety;
        c.idstar.cost.safety_k = ids.safety_k;
        c.idstar.safety.threshold_m = ids.safety_threshold_m;
        c.idstar.safety.delta_per_mps = ids.delta_per_mps;
        c.idstar.safety.delta_per_wind_mps = ids.delta_per_wind_mps;
        c.idstar.safety.delta_moving_m = ids.delta_moving_m;
        c.idstar.separation.separation_radius_m = ids.separation_radius_m;
        c.idstar.collision.margin_m = fleet.safety_margin_m.max(ids.safety_threshold_m);
        c.idstar.collision.w_d = ids.r_safe_w_d;
        c.idstar.collision.w_alpha = ids.r_safe_w_alpha;
        c.idstar.collision.sample_step_m = ids.sample_step_m;
        c.idstar.cruise_speed_mps = fleet.cruise_speed_mps;
        c.idstar.wind_mps = scenario.environment().wind();
        c.flight.cruise_speed_mps = fleet.cruise_speed_mps;
        c.flight.battery_capacity_j = fleet.battery_j();
        c.flight.energy = energy;
        c.sensor.range_m = fleet.sensor_radius_m;
        c.swath_width_m = fleet.swath_width_m;
        c.altitude_m = fleet.altitude_m;
        c.max_altitude_m = fleet.max_altitude_m;
        c.flight.climb_rate_mps = fleet.climb_rate_mps;
        c
    }

    /// Checks every part and that the smoother and the flight model agree on R_min.
    pub fn validate(&self) -> Result<(), AgentError> {
        self.idstar.validate()?;
        self.flight.validate()?;
        self.sensor.validate()?;
        positive("swath_width_m", self.swath_width_m)?;
        positive("coverage_period_s", self.coverage_period_s)?;
        non_negative("moving_report_period_s", self.moving_report_period_s)?;
        non_negative("reaction_time_s", self.reaction_time_s)?;
        non_negative("moving_replan_period_s", self.moving_replan_period_s)?;
        positive("unsafe_retry_s", self.unsafe_retry_s)?;
        non_negative("escape_horizon_s", self.escape_horizon_s)?;
        non_negative("escape_hold_s", self.escape_hold_s)?;
        non_negative("anticipation_s", self.anticipation_s)?;
        positive("altitude_m", self.altitude_m)?;
        if !(self.max_altitude_m.is_finite() && self.max_altitude_m >= self.altitude_m) {
            return Err(AgentError::InvalidParameter {
                name: "max_altitude_m",
                value: self.max_altitude_m,
                why: "must be at least altitude_m",
            });
        }
        let (a, b) = (
            self.flight.min_turn_radius_m,
            self.idstar.smoothing.min_turn_radius_m,
        );
        if (a - b).abs() > 1e-9 * a.max(b) {
            return Err(AgentError::InvalidParameter {
                name: "flight.min_turn_radius_m",
                value: a,
                why: "must equal idstar.smoothing.min_turn_radius_m",
            });
        }
        Ok(())
    }
}

/// Trajectory samples bucketed by area, to find the parts of a long route near a
/// changed cell without scanning it all.
#[derive(Clone, Debug, Default)]
struct SampleIndex {
    samples: Vec<(f64, Point)>,
    bucket_m: f64,
    buckets: BTreeMap<(i64, i64), Vec<u32>>,
}

#[derive(Clone, Debug)]
struct FlightPlan {
    version: u64,
    trajectory: Trajectory,
    /// Arc-length range of the current detour, while one is planned or flown.
    detour: Option<(f64, f64)>,
    /// Where the current detour rejoins the route (its `route_s` is the detour's end).
    rejoin: Option<Rejoin>,
    index: SampleIndex,
    /// The blocked interval that made the agent unsafe, to retry.
    pending_block: Option<(f64, f64)>,
}

/// One UAV: local map and planner, plan, flight, sensing and coverage.
#[derive(Clone, Debug)]
pub struct Agent {
    config: AgentConfig,
    /// Shared until changed: the agent node snapshots the agent before applying a
    /// report early (see `drone_agent::node`), a deep copy of the planner is costly
    /// on a large map, and most applications never change the planner.
    planner: std::sync::Arc<IdStar>,
    /// The coordinator's known static map: obstacles absent from it are novel and
    /// must be kept at T' (eq. 4.6), known ones at the margin the route was made with.
    known: Grid,
    uav: UavState,
    state: AgentState,
    plan: Option<FlightPlan>,
    tracked: BTreeMap<ObstacleSource, TrackedObstacle>,
    /// When `tracked` last changed (or its predictions moved on) without the
    /// planner's moving layer following: the layer is rebuilt from this instant only
    /// when the planner next needs it (see [`Agent::sync_moving`]).
    moving_stale_since: Option<f64>,
    covered: Vec<u64>,
    pending_covered: Vec<Cell>,
    timers: Timers,
    calls: u64,
    time_s: f64,
    min_clearance_m: f64,
    smoother: Smoother,
    escape: Option<Escape>,
    /// Cells blocked ahead of a known scheduled change.
    anticipated: std::collections::BTreeSet<Cell>,
    /// Flying home on a failsafe: the route is not the coordinator's and covers nothing.
    returning: bool,
    /// Climbed (or climbing, or coming back down) over moving machinery.
    climb: Option<climb::Climb>,
    /// Climbs begun over moving machinery.
    climbs: u64,
}

/// When the agent last did what it does periodically, simulated seconds
/// (`NEG_INFINITY`: never).
#[derive(Clone, Debug)]
struct Timers {
    /// Last sensing.
    sense_s: f64,
    /// Start of the covered cells not yet reported.
    coverage_since_s: f64,
    /// Last report of each tracked machine, by name.
    moving_report_s: BTreeMap<String, f64>,
    /// Last replan for a moving obstacle ahead.
    moving_replan_s: f64,
    /// Last retry while Unsafe.
    unsafe_try_s: f64,
    /// Last warning that no escape exists.
    no_escape_warn_s: f64,
}

impl Default for Timers {
    fn default() -> Self {
        Timers {
            sense_s: f64::NEG_INFINITY,
            coverage_since_s: 0.0,
            moving_report_s: BTreeMap::new(),
            moving_replan_s: f64::NEG_INFINITY,
            unsafe_try_s: f64::NEG_INFINITY,
            no_escape_warn_s: f64::NEG_INFINITY,
        }
    }
}

/// An escape in progress: what the UAV was doing before it fled.
#[derive(Clone, Debug)]
struct Escape {
    /// The plan it was flying (or holding on), to come back to.
    saved: Option<FlightPlan>,
    /// Its progress along that plan.
    saved_progress: (f64, usize),
    /// Its state then.
    saved_state: AgentState,
    /// A plan that arrived while fleeing, installed when the escape ends.
    pending_plan: Option<RoutePlan>,
    /// When the escape was last planned, simulated seconds.
    planned_s: f64,
}

impl Agent {
    /// An idle agent at `position` facing `heading_rad`, with the coordinator's known
    /// static map `known` (free = 1, obstacle = 0).
    pub fn new(
        config: AgentConfig,
        known: Grid,
        position: Point,
        heading_rad: f64,
    ) -> Result<Self, AgentError> {
        config.validate()?;
        let (w, h) = known.extent_m();
        if !(position.x >= 0.0 && position.y >= 0.0 && position.x <= w && position.y <= h) {
            return Err(AgentError::OutsideField {
                what: "start position",
                x: position.x,
                y: position.y,
                width_m: w,
                height_m: h,
            });
        }
        let planner = IdStar::new(
            known.clone(),
            config.idstar.clone(),
            config.flight.energy.clone(),
        )?;
        let n = known.len();
        let mut uav = UavState::new(position, heading_rad, &config.flight);
        uav.altitude_m = config.altitude_m;
        uav.target_altitude_m = config.altitude_m;
        Ok(Self {
            uav,
            smoother: Smoother::new(config.idstar.smoothing.clone()),
            config,
            planner: std::sync::Arc::new(planner),
            known,
            state: AgentState::Idle,
            plan: None,
            tracked: BTreeMap::new(),
            moving_stale_since: None,
            covered: vec![0; n.div_ceil(64)],
            pending_covered: Vec::new(),
            timers: Timers::default(),
            calls: 0,
            time_s: 0.0,
            min_clearance_m: f64::INFINITY,
            escape: None,
            anticipated: std::collections::BTreeSet::new(),
            returning: false,
            climb: None,
            climbs: 0,
        })
    }

    /// The state.
    pub fn state(&self) -> AgentState {
        self.state
    }

    /// The simulated UAV.
    pub fn uav(&self) -> &UavState {
        &self.uav
    }

    /// The configuration.
    pub fn config(&self) -> &AgentConfig {
        &self.config
    }

    /// The local planner and its map. Its moving-obstacle layer is brought up to
    /// date when the agent plans, so between plans it may lag the tracked obstacles.
    pub fn planner(&self) -> &IdStar {
        &self.planner
    }

    /// The trajectory being flown, from the point where it was last replaced.
    pub fn trajectory(&self) -> Option<&Trajectory> {
        self.plan.as_ref().map(|p| &p.trajectory)
    }

    /// Simulated time of the last tick, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Number of replanning calls made.
    pub fn replans(&self) -> u64 {
        self.calls
    }

    /// Goes on from what an earlier process of this UAV flew and used (a UAV
    /// re-admitted to a mission under way): its odometer, energy and battery.
    pub fn continue_from(&mut self, distance_m: f64, energy_j: f64) {
        self.uav.distance_m = distance_m;
        self.uav.energy_j = energy_j;
        self.uav.battery_j = (self.config.flight.battery_capacity_j - energy_j).max(0.0);
    }

    /// Climbs begun over moving machinery, the last resort when no way out on the
    /// level was clear.
    pub fn climbs(&self) -> u64 {
        self.climbs
    }

    /// Whether it flies home on a failsafe ([`AgentInput::ReturnHome`]).
    pub fn returning(&self) -> bool {
        self.returning
    }

    fn set_state(&mut self, to: AgentState, reason: &str, out: &mut Vec<AgentOutput>) {
        if self.state != to {
            out.push(AgentOutput::State(StateChange {
                time_s: self.time_s,
                from: self.state,
                to,
                reason: reason.to_string(),
            }));
            self.state = to;
        }
    }

    /// Handles one input; returns what it caused (state changes, replans).
    pub fn handle(&mut self, input: AgentInput) -> Vec<AgentOutput> {
        let mut out = Vec::new();
        match input {
            AgentInput::Plan(plan) => match (self.climb.as_mut(), self.escape.as_mut()) {
                (Some(c), _) => c.pending_plan = Some(plan),
                (None, Some(e)) => e.pending_plan = Some(plan),
                (None, None) => self.set_plan(plan, &mut out),
            },
            AgentInput::Sensed(reading) => self.apply_reading(reading, &mut out),
            AgentInput::Report(report) => {
                let changes: Vec<(Cell, bool)> = report
                    .added
                    .iter()
                    .map(|&c| (c, true))
                    .chain(report.cleared.iter().map(|&c| (c, false)))
                    .filter(|(c, _)| self.known.contains(*c))
                    .collect();
                for m in &report.moving {
                    self.track_equipment(m, report.sensed_s);
                }
                if !report.moving.is_empty() {
                    self.refresh_moving();
                }
                self.apply_static(&changes, &mut out);
            }
            AgentInput::Peers(peers) => {
                let mut changed = false;
                let mut airborne = false;
                for peer in peers.into_iter().filter(|p| p.uav != self.config.uav) {
                    let key = ObstacleSource::Uav(peer.uav);
                    if peer.landed {
                        changed |= self.tracked.remove(&key).is_some();
                        continue;
                    }
                    self.tracked.insert(
                        key.clone(),
                        TrackedObstacle {
                            source: key,
                            observed_s: peer.time_s,
                            position: peer.position,
                            velocity: peer.velocity,
                            cells: Vec::new(),
                            radius_m: self.config.idstar.separation.separation_radius_m,
                            height_m: None,
                        },
                    );
                    changed = true;
                    airborne = true;
                }
                if changed {
                    self.refresh_moving();
                }
                if airborne {
                    self.check_moving(&mut out);
                }
            }
            AgentInput::KnownMap(changes) => {
                for &(c, b) in &changes {
                    if self.known.contains(c) {
                        self.known.set_obstacle(c, b);
                    }
                    if !b {
                        self.anticipated.remove(&c);
                    }
                }
                // The coordinator's echo of a report this agent applied already (or
                // sensed itself) only moves the cells into the known map; the planner
                // takes the cells it does not hold yet, so a report is applied once.
                let grid = self.planner.map().grid();
                let new: Vec<(Cell, bool)> = changes
                    .into_iter()
                    .filter(|&(c, b)| grid.contains(c) && grid.is_free(c) == b)
                    .collect();
                self.apply_static(&new, &mut out);
            }
            AgentInput::Anticipated(cells) => {
                let grid = self.planner.map().grid();
                let new: Vec<(Cell, bool)> = cells
                    .into_iter()
                    .filter(|&c| grid.contains(c) && grid.is_free(c))
                    .map(|c| (c, true))
                    .collect();
                self.anticipated.extend(new.iter().map(|&(c, _)| c));
                self.apply_static(&new, &mut out);
            }
            AgentInput::ReturnHome(home) => {
                // What the mission covered is reported now; the way home covers nothing.
                self.flush_coverage(&mut out);
                self.returning = true;
                let version = self
                    .escape
                    .as_ref()
                    .and_then(|e| e.saved.as_ref())
                    .or(self.plan.as_ref())
                    .map_or(0, |p| p.version);
                // The route is the home point alone: a plan is flown from where the UAV
                // is, also when it is installed at the end of an escape.
                let plan = RoutePlan {
                    plan_version: version,
                    route: vec![home],
                    critical_nodes: Vec::new(),
                };
                match (self.climb.as_mut(), self.escape.as_mut()) {
                    (Some(c), _) => c.pending_plan = Some(plan),
                    (None, Some(e)) => e.pending_plan = Some(plan),
                    (None, None) => self.set_plan(plan, &mut out),
                }
            }
        }
        out
    }

    /// Advances the agent to simulated time `now` (the end of the tick) by `dt`
    /// seconds against the true world: senses (every `sensor.period_s`), updates the
    /// map, replans when the path ahead is blocked, flies, and reports.
    ///
    /// `dt`: seconds, `>= 0` (0.05 is a good tick); `now`: simulated seconds.
    pub fn tick(&mut self, dt: f64, world: &TrueWorld, now: f64) -> Vec<AgentOutput> {
        let mut out = Vec::new();
        let dt = if dt.is_finite() { dt.max(0.0) } else { 0.0 };
        self.time_s = now;
        // 1. Sense.
        if now - self.timers.sense_s >= self.config.sensor.period_s - 1e-9 {
            self.timers.sense_s = now;
            let instant = world.at(now);
            let reading = sensor::sense(
                &self.config.sensor,
                &instant,
                self.uav.position,
                self.planner.map().grid(),
            );
            self.apply_reading(reading, &mut out);
            // Predictions move with time even without news.
            if !self.tracked.is_empty() {
                self.prune_tracked(now);
                self.refresh_moving();
            }
            self.check_moving(&mut out);
        }
        // 2. Flee a moving obstacle that would reach the UAV where it holds; retry
        //    while unsafe. Climb over machinery about to reach the UAV when nothing
        //    on the level keeps it clear; while climbed, hold until it has passed.
        self.check_climb(&mut out);
        self.check_escape(&mut out);
        if self.state == AgentState::Unsafe
            && now - self.timers.unsafe_try_s >= self.config.unsafe_retry_s
        {
            self.retry_unsafe(&mut out);
        }
        // 3. Fly.
        self.fly(dt, &mut out);
        // 4. Report coverage and telemetry.
        if now - self.timers.coverage_since_s >= self.config.coverage_period_s - 1e-9 {
            self.flush_coverage(&mut out);
        }
        let clearance = self.planner.map().clearance_m(self.uav.position);
        self.min_clearance_m = self.min_clearance_m.min(clearance);
        out.push(AgentOutput::Telemetry(self.telemetry()));
        out
    }

    /// The telemetry of the current instant.
    pub fn telemetry(&self) -> Telemetry {
        let cap = self.config.flight.battery_capacity_j;
        Telemetry {
            uav: self.config.uav,
            time_s: self.time_s,
            position: self.uav.position,
            heading_rad: self.uav.heading_rad,
            velocity: self.uav.velocity(),
            battery_j: self.uav.battery_j,
            battery_fraction: if cap > 0.0 {
                (self.uav.battery_j / cap).clamp(0.0, 1.0)
            } else {
                0.0
            },
            distance_m: self.uav.distance_m,
            energy_j: self.uav.energy_j,
            plan_version: self.plan.as_ref().map_or(0, |p| p.version),
            state: self.state,
            min_clearance_m: self.min_clearance_m,
        }
    }
}
