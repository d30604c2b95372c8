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
use crate::idstar::smoothing::{Smoother, Trajectory};
use crate::idstar::{
    DetourQuery, IdStar, IdStarParams, Rejoin, ReplanOutcome, ReplanRecord, ReplanRequest,
};
use crate::sim::flight::{self, FlightParams, StepOutcome, UavState};
use crate::sim::sensor::{self, SensorParams, SensorReading, TrueWorld};
use field_model::geometry::{Point, Vector, angle_between, point_segment_distance};
use field_model::{Cell, Grid};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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

impl SampleIndex {
    fn new(t: &Trajectory, step: f64, bucket_m: f64) -> Self {
        let samples: Vec<(f64, Point)> = t
            .samples(0.0, t.length(), step)
            .into_iter()
            .map(|s| (s.s, s.point))
            .collect();
        let mut buckets: BTreeMap<(i64, i64), Vec<u32>> = BTreeMap::new();
        for (i, (_, p)) in samples.iter().enumerate() {
            let k = (
                (p.x / bucket_m).floor() as i64,
                (p.y / bucket_m).floor() as i64,
            );
            buckets.entry(k).or_default().push(i as u32);
        }
        Self {
            samples,
            bucket_m,
            buckets,
        }
    }

    /// Samples within `r` of the box `[lo, hi]` (candidates; callers test exactly).
    fn near_box(&self, lo: Point, hi: Point, r: f64, mut f: impl FnMut(f64, Point)) {
        let b = self.bucket_m;
        let (x0, x1) = (
            ((lo.x - r) / b).floor() as i64,
            ((hi.x + r) / b).floor() as i64,
        );
        let (y0, y1) = (
            ((lo.y - r) / b).floor() as i64,
            ((hi.y + r) / b).floor() as i64,
        );
        for bx in x0..=x1 {
            for by in y0..=y1 {
                if let Some(v) = self.buckets.get(&(bx, by)) {
                    for &i in v {
                        let (s, p) = self.samples[i as usize];
                        f(s, p);
                    }
                }
            }
        }
    }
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
    /// Shared until changed: the run loop snapshots the agent before applying a
    /// report early (see `drone_agent::run`), and on a 1000 x 1000 map a deep copy
    /// of the planner took 56 ms; most applications never change the planner.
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
    coverage_since_s: f64,
    last_sense_s: f64,
    last_moving_report: BTreeMap<String, f64>,
    last_moving_replan_s: f64,
    last_unsafe_try_s: f64,
    calls: u64,
    time_s: f64,
    min_clearance_m: f64,
    smoother: Smoother,
    escape: Option<Escape>,
    last_no_escape_warn_s: f64,
    /// Cells blocked ahead of a known scheduled change.
    anticipated: std::collections::BTreeSet<Cell>,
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
        Ok(Self {
            uav: UavState::new(position, heading_rad, &config.flight),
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
            coverage_since_s: 0.0,
            last_sense_s: f64::NEG_INFINITY,
            last_moving_report: BTreeMap::new(),
            last_moving_replan_s: f64::NEG_INFINITY,
            last_unsafe_try_s: f64::NEG_INFINITY,
            calls: 0,
            time_s: 0.0,
            min_clearance_m: f64::INFINITY,
            escape: None,
            last_no_escape_warn_s: f64::NEG_INFINITY,
            anticipated: std::collections::BTreeSet::new(),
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
            AgentInput::Plan(plan) => match self.escape.as_mut() {
                Some(e) => e.pending_plan = Some(plan),
                None => self.set_plan(plan, &mut out),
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
                self.apply_static(&changes, &mut out);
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
        if now - self.last_sense_s >= self.config.sensor.period_s - 1e-9 {
            self.last_sense_s = now;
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
        //    while unsafe.
        self.check_escape(&mut out);
        if self.state == AgentState::Unsafe
            && now - self.last_unsafe_try_s >= self.config.unsafe_retry_s
        {
            self.retry_unsafe(&mut out);
        }
        // 3. Fly.
        self.fly(dt, &mut out);
        // 4. Report coverage and telemetry.
        if now - self.coverage_since_s >= self.config.coverage_period_s - 1e-9 {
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

    fn flush_coverage(&mut self, out: &mut Vec<AgentOutput>) {
        if !self.pending_covered.is_empty() {
            out.push(AgentOutput::Covered(CoverageReport {
                uav: self.config.uav,
                from_s: self.coverage_since_s,
                to_s: self.time_s,
                cells: std::mem::take(&mut self.pending_covered),
            }));
        }
        self.coverage_since_s = self.time_s;
    }

    // ----- plans -----

    fn set_plan(&mut self, plan: RoutePlan, out: &mut Vec<AgentOutput>) {
        self.sync_moving();
        let mut pts: Vec<Point> = if plan.critical_nodes.is_empty() {
            plan.route.clone()
        } else {
            let mut v: Vec<Point> = plan
                .critical_nodes
                .iter()
                .filter_map(|&i| plan.route.get(i as usize).copied())
                .collect();
            if let (Some(first), Some(last)) = (plan.route.first(), plan.route.last()) {
                if v.first() != Some(first) {
                    v.insert(0, *first);
                }
                if v.last() != Some(last) {
                    v.push(*last);
                }
            }
            v
        };
        if pts.is_empty() {
            self.plan = None;
            self.set_state(AgentState::Idle, "empty plan", out);
            return;
        }
        // Fly from where the UAV is.
        if (pts[0] - self.uav.position).norm() > 1e-6 {
            pts.insert(0, self.uav.position);
        }
        if pts.len() >= 2
            && matches!(
                self.state,
                AgentState::Idle | AgentState::Done | AgentState::Unsafe
            )
        {
            // A hovering multirotor yaws in place onto the first leg.
            let d = pts[1] - pts[0];
            self.uav.yaw_to(d.y.atan2(d.x));
        }
        self.lead_in(&mut pts);
        let planner = &self.planner;
        let mut leg = |a: Point, b: Point| planner.leg_is_clear(a, b);
        let smoothed = crate::idstar::smooth_keeping_clearance(
            planner.map(),
            &mut self.smoother,
            &pts,
            self.config.idstar.collision.margin_m,
            &mut leg,
        );
        let trajectory = smoothed.trajectory;
        self.install(plan.plan_version, trajectory, None);
        self.uav.restart_progress();
        self.set_state(AgentState::Flying, "new plan", out);
        // The whole route against what this UAV already knows.
        let block = self.scan_blocked(0.0);
        if let Some(b) = block {
            self.replan(b, "route blocked by known obstacles", out);
        }
    }

    /// A UAV in flight cannot leave along a leg that points elsewhere: the first node
    /// after its position becomes a lead point straight ahead (one reaction time of
    /// flight, at least a cell), when that leg keeps the margin, so the smoother turns
    /// from the heading it has instead of the flight model cutting across.
    fn lead_in(&self, pts: &mut Vec<Point>) {
        let f = &self.config.flight;
        if pts.len() < 2 || self.uav.speed_mps < 0.1 * f.cruise_speed_mps {
            return;
        }
        let h = self.uav.heading_rad;
        let dir = Vector::new(h.cos(), h.sin());
        let first = pts[1] - pts[0];
        if first.norm() < 1e-9 || angle_between(dir, first) < 1e-3 {
            return;
        }
        let len = (f.cruise_speed_mps * self.config.reaction_time_s).max(self.known.cell_size());
        let lead = pts[0] + dir * len;
        let map = self.planner.map();
        let margin = self.config.idstar.collision.margin_m;
        let need = margin.min(map.clearance_m(pts[0]) * (1.0 - 1e-9));
        if map.grid().cell_at(lead).is_some()
            && map.distance().segment_clear(map.grid(), pts[0], lead, need)
        {
            pts.insert(1, lead);
        }
    }

    fn install(
        &mut self,
        version: u64,
        trajectory: Trajectory,
        detour: Option<((f64, f64), Rejoin)>,
    ) {
        let step = self.config.idstar.collision.sample_step_m;
        let bucket = 8.0 * self.known.cell_size();
        let index = SampleIndex::new(&trajectory, step, bucket);
        self.plan = Some(FlightPlan {
            version,
            trajectory,
            detour: detour.map(|d| d.0),
            rejoin: detour.map(|d| d.1),
            index,
            pending_block: None,
        });
    }

    // ----- map updates -----

    fn apply_reading(&mut self, mut reading: SensorReading, out: &mut Vec<AgentOutput>) {
        if !self.anticipated.is_empty() {
            let a = &self.anticipated;
            reading.cleared.retain(|c| !a.contains(c));
        }
        let changes: Vec<(Cell, bool)> = reading
            .newly_blocked
            .iter()
            .map(|&c| (c, true))
            .chain(reading.cleared.iter().map(|&c| (c, false)))
            .filter(|(c, _)| self.known.contains(*c))
            .collect();
        let mut moving = Vec::new();
        for m in &reading.moving {
            self.track_equipment(
                &MovingSighting {
                    name: m.name.clone(),
                    position: m.position,
                    velocity: m.velocity,
                    cells: m.cells.clone(),
                },
                reading.time_s,
            );
            let due = self
                .last_moving_report
                .get(&m.name)
                .is_none_or(|&t| reading.time_s - t >= self.config.moving_report_period_s - 1e-9);
            if due {
                self.last_moving_report
                    .insert(m.name.clone(), reading.time_s);
                moving.push(MovingSighting {
                    name: m.name.clone(),
                    position: m.position,
                    velocity: m.velocity,
                    cells: m.cells.clone(),
                });
            }
        }
        if !reading.moving.is_empty() {
            self.refresh_moving();
        }
        if !changes.is_empty() || !moving.is_empty() {
            out.push(AgentOutput::Report(ObstacleReport {
                reporter: self.config.uav,
                sensed_s: reading.time_s,
                added: reading.newly_blocked.clone(),
                cleared: reading.cleared.clone(),
                moving,
            }));
        }
        self.apply_static(&changes, out);
    }

    fn track_equipment(&mut self, m: &MovingSighting, observed_s: f64) {
        let key = ObstacleSource::Equipment(m.name.clone());
        if self
            .tracked
            .get(&key)
            .is_some_and(|t| t.observed_s > observed_s)
        {
            return;
        }
        self.tracked.insert(
            key.clone(),
            TrackedObstacle {
                source: key,
                observed_s,
                position: m.position,
                velocity: m.velocity,
                cells: m.cells.clone(),
                radius_m: self.config.idstar.moving_threshold_m(),
            },
        );
    }

    fn prune_tracked(&mut self, now: f64) {
        let max_age = self.config.idstar.separation.max_age_s;
        self.tracked.retain(|_, t| now - t.observed_s <= max_age);
    }

    /// The tracked obstacles changed (or time moved their predictions): the planner's
    /// moving layer is due at this instant.
    fn refresh_moving(&mut self) {
        self.moving_stale_since = Some(self.time_s);
    }

    /// Brings the planner's moving layer up to date, predicted from the instant it
    /// fell due. Only the planner's searches and leg checks read that layer, and
    /// rebuilding it at every peer update and sensing was most of an agent's CPU.
    /// The layer equals the one an eager rebuild would have left: every change of
    /// `tracked` calls [`Agent::refresh_moving`].
    fn sync_moving(&mut self) {
        if let Some(t) = self.moving_stale_since.take() {
            let list: Vec<TrackedObstacle> = self.tracked.values().cloned().collect();
            std::sync::Arc::make_mut(&mut self.planner).set_moving(list, t);
        }
    }

    /// Static changes into the map, then a check of the trajectory near them.
    fn apply_static(&mut self, changes: &[(Cell, bool)], out: &mut Vec<AgentOutput>) {
        if changes.is_empty() {
            return;
        }
        std::sync::Arc::make_mut(&mut self.planner).apply_static(changes);
        let added: Vec<Cell> = changes
            .iter()
            .filter(|(_, b)| *b)
            .map(|(c, _)| *c)
            .collect();
        if self.escape.is_some() {
            // The escape is re-checked against the map every sensing period.
            return;
        }
        if matches!(self.state, AgentState::Unsafe) {
            self.retry_unsafe(out);
            return;
        }
        if !matches!(self.state, AgentState::Flying | AgentState::Replanning) || added.is_empty() {
            return;
        }
        if let Some(b) = self.blocked_near(&added) {
            self.replan(b, "obstacle on the path ahead", out);
        }
    }

    /// The clearance the trajectory must keep from obstacle cell `c`: T' for an
    /// obstacle the coordinator did not know, the margin for one it did.
    fn required_clearance(&self, c: Cell) -> f64 {
        if self.known.is_free(c) {
            self.planner.map().threshold_m()
        } else {
            self.config.idstar.collision.margin_m
        }
    }

    /// The first blocked interval of the trajectory ahead caused by newly blocked
    /// `cells` (samples closer than the required clearance, grouped where they lie
    /// within a detour's length of each other).
    fn blocked_near(&self, cells: &[Cell]) -> Option<(f64, f64)> {
        let plan = self.plan.as_ref()?;
        let s_now = self.uav.progress_m;
        let grid = self.planner.map().grid();
        let s = grid.cell_size();
        let mut hits: Vec<f64> = Vec::new();
        for &c in cells {
            if grid.is_free(c) {
                continue;
            }
            let need = self.required_clearance(c);
            let bl = Point::new(c.x as f64 * s, c.y as f64 * s);
            let tr = Point::new(bl.x + s, bl.y + s);
            plan.index.near_box(bl, tr, need, |smp_s, p| {
                if smp_s < s_now {
                    return;
                }
                let dx = (bl.x - p.x).max(0.0).max(p.x - tr.x);
                let dy = (bl.y - p.y).max(0.0).max(p.y - tr.y);
                if dx.hypot(dy) < need {
                    hits.push(smp_s);
                }
            });
        }
        hits.sort_by(f64::total_cmp);
        let join = 2.0
            * (self.planner.map().vertex_threshold_m()
                + 2.0 * self.config.idstar.smoothing.design_radius_m());
        let first = *hits.first()?;
        let mut last = first;
        for &h in &hits[1..] {
            if h - last > join {
                break;
            }
            last = h;
        }
        Some((first, last))
    }

    /// Scans the whole trajectory from `s_from`: the first blocked interval, if any.
    fn scan_blocked(&self, s_from: f64) -> Option<(f64, f64)> {
        let plan = self.plan.as_ref()?;
        let map = self.planner.map();
        let grid = map.grid();
        let s = grid.cell_size();
        let t_static = map.threshold_m();
        let margin = self.config.idstar.collision.margin_m;
        let mut first: Option<(f64, f64)> = None;
        for &(smp_s, p) in &plan.index.samples {
            if smp_s < s_from {
                continue;
            }
            let d = map.clearance_m(p);
            let blocked = if d < margin {
                true
            } else if d >= t_static {
                false
            } else {
                // A novel obstacle within T'?
                let r = t_static;
                let x0 = (((p.x - r) / s).floor() as i64).max(0);
                let y0 = (((p.y - r) / s).floor() as i64).max(0);
                let x1 = (((p.x + r) / s).floor() as i64).min(grid.width() as i64 - 1);
                let y1 = (((p.y + r) / s).floor() as i64).min(grid.height() as i64 - 1);
                let mut hit = false;
                'scan: for y in y0..=y1 {
                    for x in x0..=x1 {
                        let c = Cell::new(x as u32, y as u32);
                        if grid.is_free(c) || !self.known.is_free(c) {
                            continue;
                        }
                        let (lx, ly) = (x as f64 * s, y as f64 * s);
                        let dx = (lx - p.x).max(0.0).max(p.x - lx - s);
                        let dy = (ly - p.y).max(0.0).max(p.y - ly - s);
                        if dx.hypot(dy) < r {
                            hit = true;
                            break 'scan;
                        }
                    }
                }
                hit
            };
            match (&mut first, blocked) {
                (None, true) => first = Some((smp_s, smp_s)),
                (Some(b), true) => b.1 = smp_s,
                (Some(_), false) => break,
                (None, false) => {}
            }
        }
        first
    }

    /// Where the UAV will be along `reference`, flown from `state` as the flight model
    /// flies it: one `(tau, position, progress)` every half separation step up to
    /// `horizon_s` seconds ahead. The timing is the flight model's along the path
    /// (accelerating to cruise, braking to stop at stop-and-turn corners and the end,
    /// yawing in place there at the cruise turn rate), which a constant cruise speed
    /// would miss; positions are the reference's, cross-track error left out.
    fn fly_ahead(
        &self,
        reference: &Trajectory,
        state: &UavState,
        horizon_s: f64,
    ) -> Vec<(f64, Point, f64)> {
        let f = &self.config.flight;
        let (cruise, accel, rate) = (f.cruise_speed_mps, f.max_accel_mps2, f.max_turn_rate());
        // Half the prediction step: a UAV crossing a tractor's path at right angles is
        // within the radius for about a second, and the 0.5 s samples of the layer
        // can straddle that.
        let step = 0.5 * self.config.idstar.separation.step_s;
        let h = (0.1 * step).max(1e-3);
        let per_step = (step / h).round().max(1.0) as usize;
        let n = (horizon_s / step).ceil().max(0.0) as usize;
        let len = reference.length();
        let stops = reference.stops();
        let (mut s, mut next_stop) = state.progress();
        let mut v = state.speed_mps;
        let mut heading = state.heading_rad;
        let mut yaw_left_s = 0.0;
        let mut track = Vec::with_capacity(n + 1);
        track.push((0.0, state.position, s));
        for k in 1..=n {
            for _ in 0..per_step {
                if yaw_left_s > 0.0 {
                    yaw_left_s -= h;
                    continue;
                }
                let stop_s = stops.get(next_stop).map_or(len, |st| st.0);
                let to_stop = (stop_s - s).max(0.0);
                if to_stop <= 1e-9 && v <= 1e-9 {
                    let Some(&(_, after)) = stops.get(next_stop) else {
                        break;
                    };
                    yaw_left_s = crate::idstar::smoothing::wrap_angle(after - heading).abs() / rate;
                    heading = after;
                    next_stop += 1;
                    continue;
                }
                v = cruise
                    .min(v + accel * h)
                    .min((2.0 * accel * to_stop).sqrt());
                if to_stop <= v * h + 1e-9 {
                    s = stop_s;
                    v = 0.0;
                    heading = reference.sample((s - 1e-6).max(0.0)).heading;
                } else {
                    s += v * h;
                }
            }
            track.push((k as f64 * step, reference.sample(s).point, s));
            if s >= len && v <= 1e-9 {
                break;
            }
        }
        track
    }

    /// The first point of `track` (from [`Agent::fly_ahead`]) where a threat is
    /// predicted within its radius, as `(tau, progress, distance, threat)`. With
    /// `from_inside`, a threat already within its radius now counts only where the
    /// track comes closer to it than it is now: leaving a radius is allowed.
    fn first_conflict(
        &self,
        track: &[(f64, Point, f64)],
        threats: &[TrackedObstacle],
        from_inside: bool,
    ) -> Option<(f64, f64, f64, ObstacleSource)> {
        let cell = self.known.cell_size();
        let &(_, p0, _) = track.first()?;
        threats.iter().find_map(|ob| {
            let d0 = escape::predicted_distance(ob, cell, p0, self.time_s);
            let limit = if from_inside {
                ob.radius_m.min(d0 - 1e-6)
            } else {
                ob.radius_m
            };
            track.iter().find_map(|&(tau, p, s)| {
                let d = escape::predicted_distance(ob, cell, p, self.time_s + tau);
                (d < limit).then(|| (tau, s, d, ob.source.clone()))
            })
        })
    }

    /// Predicted conflicts with moving obstacles over the separation horizon, the
    /// trajectory timed by [`Agent::fly_ahead`]; replans (rate-limited) when one lies
    /// ahead.
    fn check_moving(&mut self, out: &mut Vec<AgentOutput>) {
        if !matches!(self.state, AgentState::Flying | AgentState::Replanning)
            || self.tracked.is_empty()
            || self.escape.is_some()
        {
            return;
        }
        if self.time_s - self.last_moving_replan_s < self.config.moving_replan_period_s {
            return;
        }
        let Some(plan) = self.plan.as_ref() else {
            return;
        };
        let sep = &self.config.idstar.separation;
        let v = self.config.flight.cruise_speed_mps;
        let s_now = self.uav.progress_m;
        let track = self.fly_ahead(&plan.trajectory, &self.uav, sep.horizon_s);
        let mut block: Option<(f64, f64)> = None;
        // Right of way (see `threats`): a lower id keeps its route and this UAV gives
        // way to it; a higher id gives way to this one, unless it hovers or is about
        // to come within the radius anyway.
        for ob in self.threats() {
            for &(tau, p, s_k) in &track {
                let d =
                    escape::predicted_distance(&ob, self.known.cell_size(), p, self.time_s + tau);
                if d < ob.radius_m {
                    tracing::debug!(
                        uav = self.config.uav,
                        t = self.time_s,
                        obstacle = ?ob.source,
                        in_s = tau,
                        predicted_m = d,
                        "conflict predicted on the trajectory"
                    );
                    let r = ob.radius_m + v * sep.step_s;
                    let (a, b) = ((s_k - r).max(s_now), s_k + r);
                    block = Some(block.map_or((a, b), |(x, y)| (x.min(a), y.max(b))));
                }
            }
        }
        if let Some(b) = block {
            self.last_moving_replan_s = self.time_s;
            self.replan(b, "moving obstacle ahead", out);
            // No detour: holding in the path of what has the right of way deadlocks
            // once it stops for this UAV in turn (two UAVs facing each other in an
            // alley). Get out of its way now, not when it is about to arrive.
            if self.state == AgentState::Unsafe && self.escape.is_none() {
                self.give_way(b, "giving way to a moving obstacle", out);
            }
        }
    }

    // ----- escape -----

    /// The moving obstacles this UAV must keep away from: equipment, and the UAVs it
    /// gives way to (lower ids, and any that hover) unless it has landed. A UAV that
    /// should give way to this one but is about to come within its radius anyway (it
    /// could not get out of the way in time, or creeps about in small escapes) is one
    /// too: right of way does not extend to a collision.
    fn threats(&self) -> Vec<TrackedObstacle> {
        // A UAV done with its route has landed: others fly over it, equipment does not.
        let landed = self.state == AgentState::Done && self.escape.is_none();
        self.tracked
            .values()
            .filter(|t| match t.source {
                ObstacleSource::Uav(_) if landed => false,
                ObstacleSource::Uav(id) => {
                    id < self.config.uav || t.velocity.norm() <= 0.1 || self.closing_in(t)
                }
                ObstacleSource::Equipment(_) => true,
            })
            .cloned()
            .collect()
    }

    /// Whether `ob` and this UAV, both holding their velocities, come within `ob`'s
    /// radius over the next [`EMERGENCY_HORIZON_S`].
    fn closing_in(&self, ob: &TrackedObstacle) -> bool {
        let cell = self.known.cell_size();
        let v = self.uav.velocity();
        let n = (EMERGENCY_HORIZON_S / EMERGENCY_STEP_S).ceil() as usize;
        (0..=n).any(|k| {
            let tau = k as f64 * EMERGENCY_STEP_S;
            let p = self.uav.position + v * tau;
            escape::predicted_distance(ob, cell, p, self.time_s + tau) < ob.radius_m
        })
    }

    /// Starts an escape when a moving obstacle would reach the UAV where it holds
    /// (unsafe, done or idle); while escaping, re-plans the escape when its trajectory
    /// ahead no longer keeps clear of the predictions or of the static map.
    fn check_escape(&mut self, out: &mut Vec<AgentOutput>) {
        let threats = self.threats();
        let cell = self.known.cell_size();
        let span = self.config.escape_horizon_s;
        let step = self.config.idstar.separation.step_s;
        match &self.escape {
            Some(e) => {
                if self.time_s - e.planned_s < self.config.moving_replan_period_s
                    || self.escape_holds(&threats)
                {
                    return;
                }
                self.start_escape(&threats, "escape no longer clear", out);
            }
            None => {
                if !matches!(
                    self.state,
                    AgentState::Unsafe | AgentState::Done | AgentState::Idle
                ) {
                    return;
                }
                // Caught inside a part of the map about to block (a crop growing).
                let margin = self.config.idstar.collision.margin_m;
                if !self.anticipated.is_empty()
                    && self.planner.map().clearance_m(self.uav.position) < margin
                {
                    self.start_escape(&threats, "leaving a field about to block", out);
                    return;
                }
                if threats.is_empty()
                    || !escape::threatened(
                        &threats,
                        cell,
                        self.uav.position,
                        self.time_s,
                        span,
                        step,
                        0.0,
                    )
                {
                    return;
                }
                self.start_escape(&threats, "evading a moving obstacle", out);
            }
        }
    }

    /// Whether the rest of the escape trajectory, flown from here, keeps clear of every
    /// threat's prediction over the escape horizon and of the static map.
    fn escape_holds(&self, threats: &[TrackedObstacle]) -> bool {
        let Some(plan) = self.plan.as_ref() else {
            return true;
        };
        let t = &plan.trajectory;
        let cell = self.known.cell_size();
        let map = self.planner.map();
        let margin = self.config.idstar.collision.margin_m;
        let s_now = self.uav.progress_m;
        let step = self.config.idstar.collision.sample_step_m;
        if t.samples(s_now, t.length(), step)
            .iter()
            .any(|smp| map.clearance_m(smp.point) < margin)
        {
            return false;
        }
        let f = &self.config.flight;
        let (v, a, v0) = (f.cruise_speed_mps, f.max_accel_mps2, self.uav.speed_mps);
        let sep_step = self.config.idstar.separation.step_s;
        let n = (self.config.escape_horizon_s / sep_step).ceil() as usize;
        (0..=n).all(|k| {
            let tau = k as f64 * sep_step;
            // Distance flown in tau, accelerating from the current speed to cruise.
            let t_acc = ((v - v0) / a).clamp(0.0, tau);
            let d = v0 * t_acc + 0.5 * a * t_acc * t_acc + v * (tau - t_acc);
            let p = t.sample((s_now + d).min(t.length())).point;
            threats
                .iter()
                .all(|ob| escape::predicted_distance(ob, cell, p, self.time_s + tau) >= ob.radius_m)
        })
    }

    /// Plans and installs an escape from the UAV's position; keeps holding (and says
    /// so) when none exists.
    fn start_escape(&mut self, threats: &[TrackedObstacle], why: &str, out: &mut Vec<AgentOutput>) {
        let f = &self.config.flight;
        // A UAV that holds (unsafe, done, idle) hovers: the flight model stops it at
        // once, so a first escape starts from rest and yaws in place.
        let hovering = self.escape.is_none() || self.uav.speed_mps < 0.1 * f.cruise_speed_mps;
        // A moving UAV's escape leads in along its heading before it turns, and that
        // lead-in is not part of the timed search: when it meets a threat, stop and
        // turn in place instead.
        if !self.try_escape(threats, why, out, hovering) {
            self.try_escape(threats, why, out, true);
        }
    }

    /// One escape attempt of [`Agent::start_escape`], from rest (`hovering`) or at
    /// speed; false only when the attempt at speed would meet a threat in time.
    fn try_escape(
        &mut self,
        threats: &[TrackedObstacle],
        why: &str,
        out: &mut Vec<AgentOutput>,
        hovering: bool,
    ) -> bool {
        let f = &self.config.flight;
        let query = escape::EscapeQuery {
            position: self.uav.position,
            now_s: self.time_s,
            speed_mps: f.cruise_speed_mps,
            // The UAV yaws onto the escape at once (below), then accelerates to
            // cruise: past the distance that takes, a start from rest arrives v / 2a
            // later than at cruise all along. A later start would be no margin: the
            // search would place the UAV behind where it is, which toward an
            // oncoming threat is closer to it.
            start_delay_s: if hovering {
                0.5 * f.cruise_speed_mps / f.max_accel_mps2
            } else {
                0.0
            },
            hold_s: self.config.escape_hold_s.max(self.config.escape_horizon_s),
            step_s: self.config.idstar.separation.step_s,
            // Half a cell inside the margin: room for tracking and for the detour back.
            static_clearance_m: self.config.idstar.collision.margin_m
                + 0.5 * self.known.cell_size(),
            max_length_m: 60.0 * f.cruise_speed_mps,
        };
        let map = self.planner.map();
        let anticipated = &self.anticipated;
        let goal_clearance = query.static_clearance_m;
        let found = escape::escape_path(
            map.grid(),
            map.distance(),
            threats,
            &query,
            // Cells blocked ahead of time, and free cells whose nearest obstacle is one
            // of them: the way out of a field about to block.
            &|c| {
                anticipated.contains(&c)
                    || (map.grid().is_free(c)
                        && map
                            .distance()
                            .nearest_obstacle(c)
                            .is_some_and(|o| anticipated.contains(&o)))
            },
            &|p| map.clearance_m(p) >= goal_clearance,
        );
        let Some(path) = found else {
            if let Some(e) = self.escape.as_mut() {
                e.planned_s = self.time_s;
            }
            if self.time_s - self.last_no_escape_warn_s >= 5.0 {
                self.last_no_escape_warn_s = self.time_s;
                tracing::warn!(uav = self.config.uav, t = self.time_s, at = ?self.uav.position, "no escape from a moving obstacle");
            }
            return true;
        };
        if path.len() < 2 {
            // Already where it may hold.
            if self.escape.is_some() {
                self.finish_escape(out);
            }
            return true;
        }
        let margin = self.config.idstar.collision.margin_m;
        let mut leg = |a: Point, b: Point| map.distance().segment_clear(map.grid(), a, b, margin);
        let mut nodes = crate::idstar::smoothing::critical_nodes(&path, &mut leg);
        if !hovering {
            self.lead_in(&mut nodes);
        }
        let map = self.planner.map();
        let mut leg = |a: Point, b: Point| map.distance().segment_clear(map.grid(), a, b, margin);
        let smoothed = self.smoother.smooth(&nodes, &[], &mut leg);
        let step = self.config.idstar.collision.sample_step_m;
        let t = &smoothed.trajectory;
        let trajectory = if t
            .samples(0.0, t.length(), step)
            .iter()
            .all(|smp| map.clearance_m(smp.point) >= margin)
        {
            smoothed.trajectory
        } else {
            // Corners the smoother cut too close: turn on the spot at each node.
            let tight = vec![crate::idstar::smoothing::CornerLimit::ArcMinimum; nodes.len()];
            self.smoother.smooth(&nodes, &tight, &mut leg).trajectory
        };
        if !hovering {
            let mut state = self.uav.clone();
            state.restart_progress();
            let track = self.fly_ahead(&trajectory, &state, self.config.escape_horizon_s);
            if let Some((tau, _, d, source)) = self.first_conflict(&track, threats, true) {
                tracing::debug!(uav = self.config.uav, t = self.time_s, obstacle = ?source, in_s = tau, predicted_m = d, "escape at speed meets a moving obstacle");
                return false;
            }
        }
        if self.escape.is_none() {
            self.escape = Some(Escape {
                saved: self.plan.take(),
                saved_progress: self.uav.progress(),
                saved_state: self.state,
                pending_plan: None,
                planned_s: self.time_s,
            });
        }
        if let Some(e) = self.escape.as_mut() {
            e.planned_s = self.time_s;
        }
        if hovering && nodes.len() >= 2 {
            let d = nodes[1] - nodes[0];
            self.uav.speed_mps = 0.0;
            self.uav.yaw_to(d.y.atan2(d.x));
        }
        let version = self.plan.as_ref().map_or(0, |p| p.version);
        let version = self
            .escape
            .as_ref()
            .and_then(|e| e.saved.as_ref().map(|p| p.version))
            .unwrap_or(version);
        tracing::info!(
            uav = self.config.uav,
            t = self.time_s,
            from = ?self.uav.position,
            to = ?nodes.last(),
            length_m = trajectory.length(),
            threats = threats.len(),
            "escape planned"
        );
        self.install(version, trajectory, None);
        self.uav.restart_progress();
        self.set_state(AgentState::Replanning, why, out);
        true
    }

    /// Back from an escape: a plan that came meanwhile, or the saved one, from here.
    fn finish_escape(&mut self, out: &mut Vec<AgentOutput>) {
        let Some(e) = self.escape.take() else {
            return;
        };
        if let Some(plan) = e.pending_plan {
            self.state = AgentState::Unsafe;
            self.set_plan(plan, out);
            return;
        }
        self.plan = e.saved;
        self.uav.restore_progress(e.saved_progress);
        match (e.saved_state, self.plan.as_mut()) {
            (AgentState::Flying | AgentState::Replanning | AgentState::Unsafe, Some(p)) => {
                let s = e.saved_progress.0;
                p.pending_block.get_or_insert((s, s));
                // Rejoin the route (retried at once, then as the map changes).
                self.last_unsafe_try_s = f64::NEG_INFINITY;
                self.set_state(AgentState::Unsafe, "escaped; rejoining the route", out);
            }
            (state, _) => self.set_state(state, "escaped", out),
        }
    }

    // ----- replanning -----

    fn retry_unsafe(&mut self, out: &mut Vec<AgentOutput>) {
        self.last_unsafe_try_s = self.time_s;
        let Some(b) = self.plan.as_ref().and_then(|p| p.pending_block) else {
            return;
        };
        self.replan(b, "retry", out);
    }

    /// Rejoin points on straight legs of the trajectory beyond `s_clear`; the current
    /// detour's rejoin point first when it lies beyond, so D* Lite keeps its goal and
    /// repairs instead of searching afresh.
    fn rejoin_candidates(&self, s_clear: f64) -> Vec<Rejoin> {
        let Some(plan) = self.plan.as_ref() else {
            return Vec::new();
        };
        let t = &plan.trajectory;
        let r = self.config.idstar.smoothing.design_radius_m();
        let exit_gap = 3.0 * r;
        let spacing = (10.0 * self.known.cell_size()).max(2.0 * exit_gap);
        let mut out: Vec<Rejoin> = Vec::new();
        if let Some(rj) = plan.rejoin
            && rj.route_s - exit_gap >= s_clear - 1e-9
            && let Some(c) = self.planner.map().grid().cell_at(rj.point)
            && self.planner.map().is_open(c)
        {
            out.push(rj);
        }
        let mut next_s = s_clear;
        for i in t.piece_index_at(s_clear)..t.piece_count() {
            let Some((piece, s0, s1)) = t.piece(i) else {
                break;
            };
            if !matches!(piece, crate::idstar::smoothing::Piece::Line { .. }) {
                continue;
            }
            let mut s_r = s0.max(next_s);
            while s_r + exit_gap <= s1 && out.len() < self.config.rejoin_candidates {
                let point = t.sample(s_r).point;
                let exit = t.sample(s_r + exit_gap).point;
                if self
                    .planner
                    .map()
                    .grid()
                    .cell_at(point)
                    .is_some_and(|c| self.planner.map().is_open(c))
                {
                    out.push(Rejoin {
                        point,
                        exit,
                        route_s: s_r + exit_gap,
                    });
                    next_s = s_r + spacing;
                    s_r = next_s;
                } else {
                    s_r += self.known.cell_size();
                }
            }
            if out.len() >= self.config.rejoin_candidates {
                break;
            }
        }
        if out.len() < self.config.rejoin_candidates && t.length() >= s_clear {
            let end = t.end();
            if out.iter().all(|c| (c.point - end).norm() > 1e-9) {
                out.push(Rejoin {
                    point: end,
                    exit: end,
                    route_s: t.length(),
                });
            }
        }
        out
    }

    fn replan(&mut self, block: (f64, f64), why: &str, out: &mut Vec<AgentOutput>) {
        self.replan_depth(block, why, out, 0);
    }

    /// Plans a detour around `block` (an arc-length interval of the trajectory): it
    /// leaves the trajectory shortly before the blocked part (or right here when that
    /// is already close), so the route up to there is still flown, and rejoins beyond.
    /// Further blocked parts beyond the detour get their own detours.
    fn replan_depth(
        &mut self,
        block: (f64, f64),
        why: &str,
        out: &mut Vec<AgentOutput>,
        depth: usize,
    ) {
        self.sync_moving();
        let Some(plan) = self.plan.as_ref() else {
            return;
        };
        let traj_len = plan.trajectory.length();
        let s_now = self.uav.progress_m.min(traj_len);
        let cfg = &self.config;
        let r_design = cfg.idstar.smoothing.design_radius_m();
        let cell = self.known.cell_size();
        let v = cfg.flight.cruise_speed_mps;
        let vt = self.planner.map().vertex_threshold_m();
        let lead_default = (2.5 * r_design).max(v * cfg.reaction_time_s);
        let approach = lead_default + 2.0 * r_design + vt;
        let on_detour = plan.detour.is_some_and(|(a, b)| s_now >= a && s_now < b);
        // Back from an escape (or pushed aside), the UAV is off its trajectory: the
        // detour must start where it is, or the flight model would cut straight
        // across to the trajectory, through whatever lies between.
        let off_track = (plan.trajectory.sample(s_now).point - self.uav.position).norm() > cell;
        let s_a = if !on_detour && !off_track && block.0 - approach > s_now + cell {
            block.0 - approach
        } else {
            s_now
        };
        let (position, heading) = if s_a > s_now {
            let smp = plan.trajectory.sample(s_a);
            (smp.point, smp.heading)
        } else {
            (self.uav.position, self.uav.heading_rad)
        };
        // A hovering multirotor yaws in place onto the detour: no lead ahead of it.
        let hovering = self.uav.speed_mps < 0.1 * v;
        let mut lead_m = if hovering && s_a <= s_now {
            0.0
        } else if block.0 > s_a {
            lead_default.min((0.8 * (block.0 - s_a)).max(cell))
        } else {
            lead_default.min(cell)
        };
        let dir = Vector::new(heading.cos(), heading.sin());
        let (w, h) = self.known.extent_m();
        let mut lead = position + dir * lead_m;
        while !(lead.x > 0.0 && lead.y > 0.0 && lead.x < w && lead.y < h) && lead_m > 1e-3 {
            lead_m *= 0.5;
            lead = position + dir * lead_m;
        }
        // Rejoin beyond the blocked part, leaving room to turn back onto the route.
        let candidates = self.rejoin_candidates((block.1 + vt + r_design).min(traj_len));
        let query = DetourQuery {
            position,
            heading,
            lead,
            candidates,
        };
        self.calls += 1;
        let request = ReplanRequest {
            uav: self.config.uav,
            call: self.calls,
            time_s: self.time_s,
            params: self.planner.params().clone(),
            energy: self.planner.energy().clone(),
            map: self.planner.snapshot(),
            query,
        };
        let (outcome, stats) = std::sync::Arc::make_mut(&mut self.planner).plan(&request.query);
        let mut next_block = None;
        match &outcome {
            ReplanOutcome::Planned(detour) => {
                let Some(plan) = self.plan.as_ref() else {
                    return;
                };
                let cand = request.query.candidates[detour.candidate];
                let head = plan.trajectory.slice(s_now, s_a);
                let rest = plan.trajectory.suffix(cand.route_s);
                let d0 = head.length();
                let d1 = d0 + detour.smoothed.trajectory.length();
                let traj = head.concat(&detour.smoothed.trajectory).concat(&rest);
                let version = plan.version;
                let rejoin = Rejoin {
                    route_s: d1,
                    ..cand
                };
                // The planner keeps the detour clear of where moving obstacles will be
                // over the horizon, not of when: flown in time, a detour that turns
                // back in an alley can still meet the peer coming down it. Such a
                // detour is not flown: the UAV escapes (a timed search) or holds.
                if let Some((tau, _, d, source)) =
                    self.detour_conflict(&traj, hovering && d0 <= 1e-9)
                {
                    tracing::info!(uav = self.config.uav, t = self.time_s, obstacle = ?source, in_s = tau, predicted_m = d, "detour meets a moving obstacle");
                    out.push(AgentOutput::Replanned(Box::new(ReplanRecord {
                        request,
                        outcome,
                        stats,
                    })));
                    self.give_way(block, "detour meets a moving obstacle", out);
                    return;
                }
                self.install(version, traj, Some(((d0, d1), rejoin)));
                self.uav.restart_progress();
                if hovering
                    && d0 <= 1e-9
                    && let Some(p) = self.plan.as_ref()
                {
                    let t = &p.trajectory;
                    self.uav
                        .yaw_to(t.sample((0.5 * cell).min(t.length())).heading);
                }
                if d0 <= 1e-9 {
                    self.set_state(AgentState::Replanning, why, out);
                } else {
                    self.set_state(AgentState::Flying, why, out);
                }
                next_block = self.scan_blocked(d1);
            }
            ReplanOutcome::Unsafe(reason) => {
                tracing::debug!(uav = self.config.uav, t = self.time_s, at = ?self.uav.position, ?reason, "no safe detour");
                if let Some(p) = self.plan.as_mut() {
                    p.pending_block = Some(block);
                }
                self.last_unsafe_try_s = self.time_s;
                self.set_state(AgentState::Unsafe, why, out);
            }
        }
        out.push(AgentOutput::Replanned(Box::new(ReplanRecord {
            request,
            outcome,
            stats,
        })));
        if let Some(b) = next_block
            && depth < 8
        {
            self.replan_depth(b, "further obstacle on the route", out, depth + 1);
        }
    }

    /// Gives way to a moving obstacle this UAV cannot detour around in time: escapes
    /// out of its predicted path (a timed search, see [`escape`]) or, when there is no
    /// escape or the UAV is already out of the way, holds and retries `block` later.
    fn give_way(&mut self, block: (f64, f64), why: &str, out: &mut Vec<AgentOutput>) {
        let threats = self.threats();
        self.start_escape(&threats, why, out);
        if self.escape.is_some() {
            return;
        }
        if let Some(p) = self.plan.as_mut() {
            p.pending_block = Some(block);
        }
        self.last_unsafe_try_s = self.time_s;
        self.set_state(AgentState::Unsafe, why, out);
    }

    /// Where a candidate trajectory (starting at the UAV) first comes within a
    /// threat's radius, timed by [`Agent::fly_ahead`] over the escape horizon;
    /// `yaw_first` when the UAV hovers and will yaw onto it in place.
    fn detour_conflict(
        &self,
        trajectory: &Trajectory,
        yaw_first: bool,
    ) -> Option<(f64, f64, f64, ObstacleSource)> {
        let threats = self.threats();
        if threats.is_empty() {
            return None;
        }
        let mut state = self.uav.clone();
        state.restart_progress();
        if yaw_first {
            let cell = self.known.cell_size();
            state.yaw_to(
                trajectory
                    .sample((0.5 * cell).min(trajectory.length()))
                    .heading,
            );
        }
        let track = self.fly_ahead(trajectory, &state, self.config.escape_horizon_s);
        self.first_conflict(&track, &threats, true)
    }

    // ----- flight -----

    fn fly(&mut self, dt: f64, out: &mut Vec<AgentOutput>) {
        let flying = matches!(self.state, AgentState::Flying | AgentState::Replanning);
        let max_step = self.config.flight.max_step_s;
        let n = (dt / max_step).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        let mut arrived = false;
        for _ in 0..n {
            let from = self.uav.position;
            // Borrowed, not cloned: a route's trajectory holds a table per piece, and
            // copying it every step was a tenth of an agent's CPU.
            let reference = self
                .plan
                .as_ref()
                .map(|p| &p.trajectory)
                .filter(|_| flying && !arrived);
            let outcome = flight::step(&self.config.flight, reference, &mut self.uav, h);
            self.cover(from, self.uav.position);
            if outcome == StepOutcome::Arrived {
                arrived = true;
            }
        }
        if flying
            && let Some(p) = self.plan.as_mut()
            && let Some((a, b)) = p.detour
        {
            let s = self.uav.progress_m;
            if s >= b {
                p.detour = None;
                p.rejoin = None;
                self.set_state(AgentState::Flying, "rejoined the route", out);
            } else if s >= a {
                self.set_state(AgentState::Replanning, "on the detour", out);
            }
        }
        if arrived && flying {
            self.flush_coverage(out);
            if self.escape.is_some() {
                self.finish_escape(out);
            } else {
                self.set_state(AgentState::Done, "route complete", out);
            }
        }
    }

    /// Marks cells whose centre lies within half the swath of segment `a b`.
    fn cover(&mut self, a: Point, b: Point) {
        if self.plan.is_none() || !matches!(self.state, AgentState::Flying | AgentState::Replanning)
        {
            return;
        }
        let g = &self.known;
        let s = g.cell_size();
        let r = 0.5 * self.config.swath_width_m;
        let x0 = (((a.x.min(b.x) - r) / s - 0.5).floor() as i64).max(0);
        let y0 = (((a.y.min(b.y) - r) / s - 0.5).floor() as i64).max(0);
        let x1 = (((a.x.max(b.x) + r) / s - 0.5).ceil() as i64).min(g.width() as i64 - 1);
        let y1 = (((a.y.max(b.y) + r) / s - 0.5).ceil() as i64).min(g.height() as i64 - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let c = Cell::new(x as u32, y as u32);
                let i = g.index(c);
                if self.covered[i / 64] >> (i % 64) & 1 == 1 {
                    continue;
                }
                if point_segment_distance(g.cell_center(c), a, b) <= r {
                    self.covered[i / 64] |= 1 << (i % 64);
                    self.pending_covered.push(c);
                }
            }
        }
    }

    /// Whether cell `c` has been covered.
    pub fn is_covered(&self, c: Cell) -> bool {
        let i = self.known.index(c);
        self.covered[i / 64] >> (i % 64) & 1 == 1
    }
}
