//! The messages of the fleet bus, as plain serde structs.
//!
//! Every message travels as an [`Envelope`]: a [`Header`] (fleet, sender, per-sender
//! sequence number, sim and wall time, protocol version) and a [`Body`], the enum of
//! all message types. [`crate::codec`] turns envelopes into bytes and back;
//! [`Envelope::topic`] names the topic each body belongs on.
//!
//! Units and frames, for every message: points are `[x, y]` metres in the field frame
//! (origin at the field's corner cell (0, 0), x along columns, y along rows); cells are
//! `[x, y]` grid indices; angles are radians, counter-clockwise from +x; times are
//! seconds of simulated time unless the field says wall time.
//!
//! The crate depends on no other agrifleet crate: conversions to `field_model` types
//! live on their side.

mod region;

use serde::{Deserialize, Serialize};

pub use region::{Region, RowSpan};

use crate::error::{Error, Result};
use crate::topic::{self, FleetId, Topic};

/// Version of the wire format and message set. Bumped on every incompatible change;
/// the codec refuses messages of another version with [`Error::VersionMismatch`].
pub const PROTOCOL_VERSION: u16 = 7;

/// A random id that is never 0 (0 means "none yet"): a mission epoch, a hello's
/// nonce.
pub fn random_id() -> u64 {
    use rand::RngExt;
    loop {
        let e: u64 = rand::rng().random();
        if e != 0 {
            return e;
        }
    }
}

/// A point in the field frame, `[x, y]` in metres.
pub type Point = [f64; 2];

/// A planar vector in the field frame, `[vx, vy]` (m/s for velocities).
pub type Vector = [f64; 2];

/// A grid cell, `[x, y]` (column, row).
pub type Cell = [u32; 2];

/// A UAV's number within its fleet (`uav-3` is UAV 3).
pub type UavId = u32;

/// Who sent a message, when, and in which order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Protocol version; always [`PROTOCOL_VERSION`] for messages this build creates.
    /// First field on the wire, so the codec can check it before decoding the rest.
    pub protocol_version: u16,
    /// Fleet id, as in the topic (`agrifleet/<fleet>/...`).
    pub fleet: String,
    /// Sender name: "coordinator", "uav-3", "recorder", ... (see [`crate::topic::sender`]).
    pub sender: String,
    /// Mission epoch: a random id the coordinator draws when the mission starts and
    /// stamps on everything it sends; agents stamp the one they took from it. 0 on an
    /// agent's hellos before it has heard the coordinator. Receivers drop messages
    /// of another epoch (a replayed log, an earlier mission) ([`crate::guard`]).
    pub epoch: u64,
    /// Per-sender sequence number, from 0, +1 per message whatever its topic. A gap
    /// means a lost message, a repeat means a restarted sender.
    pub seq: u64,
    /// Simulated time at sending, seconds since mission start.
    pub sim_time_s: f64,
    /// Wall-clock time at sending, nanoseconds since the Unix epoch.
    pub wall_time_ns: u64,
}

/// A message: header plus body. This is what goes on the wire.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// Sender, order and time.
    pub header: Header,
    /// The message itself.
    pub body: Body,
}

impl Envelope {
    /// The topic this message belongs on, derived from its fleet, sender and body,
    /// so no call site chooses (or mistypes) it.
    ///
    /// Fails when the header's fleet or sender (e.g. of a decoded foreign message)
    /// breaks the naming rules.
    pub fn topic(&self) -> Result<Topic> {
        let fleet = FleetId::new(&self.header.fleet)?;
        let sender = &self.header.sender;
        Ok(match &self.body {
            Body::AgentHello(m) => topic::hello(&fleet, m.uav),
            Body::Plan(m) => topic::plan(&fleet, m.uav),
            Body::Telemetry(m) => topic::telemetry(&fleet, m.uav),
            Body::ObstacleReport(m) => topic::obstacles(&fleet, m.reporter),
            Body::ReportApplied(m) => topic::report_applied(&fleet, m.uav),
            Body::FieldUpdate(_) => topic::field_update(&fleet),
            Body::FieldMap(_) => topic::field_map(&fleet),
            Body::Clock(_) => topic::clock(&fleet),
            Body::Coverage(_) => topic::coverage(&fleet),
            Body::MissionStatus(_) => topic::status(&fleet),
            Body::PlanningRecord(_) => topic::planning(&fleet, sender)?,
            Body::ScenarioText(_) => topic::scenario(&fleet),
            Body::Welcome(m) => topic::welcome(&fleet, m.uav),
        })
    }

    /// The type of the body.
    pub fn kind(&self) -> MessageKind {
        self.body.kind()
    }

    /// Checks what decoding cannot: fleet id and sender follow the naming rules
    /// and the body is consistent ([`Body::validate`]). Receivers call it on
    /// messages from the bus before acting on them.
    pub fn validate(&self) -> Result<()> {
        FleetId::new(&self.header.fleet)?;
        topic::validate_name("sender", &self.header.sender)?;
        self.body.validate()
    }
}

/// All message types. The variant order is part of the wire format: append only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Body {
    /// An agent process announces itself.
    AgentHello(AgentHello),
    /// The coordinator's route for one UAV.
    Plan(Plan),
    /// A UAV's state, a few times per second.
    Telemetry(Telemetry),
    /// A UAV sensed cells the map did not know.
    ObstacleReport(ObstacleReport),
    /// An agent applied an obstacle report.
    ReportApplied(ReportApplied),
    /// The coordinator's merged map changes.
    FieldUpdate(FieldUpdate),
    /// A full occupancy snapshot.
    FieldMap(FieldMap),
    /// The simulated clock.
    Clock(Clock),
    /// Fleet coverage progress.
    Coverage(Coverage),
    /// Mission phase and final summary.
    MissionStatus(MissionStatus),
    /// Inputs and outputs of one planning call.
    PlanningRecord(PlanningRecord),
    /// The scenario the mission flies, for agents started without the file.
    ScenarioText(ScenarioText),
    /// The coordinator answers an agent's hello: names the mission's epoch.
    Welcome(Welcome),
}

impl Body {
    /// The type of this body.
    pub fn kind(&self) -> MessageKind {
        match self {
            Body::AgentHello(_) => MessageKind::AgentHello,
            Body::Plan(_) => MessageKind::Plan,
            Body::Telemetry(_) => MessageKind::Telemetry,
            Body::ObstacleReport(_) => MessageKind::ObstacleReport,
            Body::ReportApplied(_) => MessageKind::ReportApplied,
            Body::FieldUpdate(_) => MessageKind::FieldUpdate,
            Body::FieldMap(_) => MessageKind::FieldMap,
            Body::Clock(_) => MessageKind::Clock,
            Body::Coverage(_) => MessageKind::Coverage,
            Body::MissionStatus(_) => MessageKind::MissionStatus,
            Body::PlanningRecord(_) => MessageKind::PlanningRecord,
            Body::ScenarioText(_) => MessageKind::ScenarioText,
            Body::Welcome(_) => MessageKind::Welcome,
        }
    }

    /// Checks what the wire format cannot: lengths that must agree, fractions in
    /// range, indices in bounds. Receivers call it on bodies from the bus.
    pub fn validate(&self) -> Result<()> {
        match self {
            Body::Plan(p) => p.validate(),
            Body::FieldMap(m) => m.validate(),
            Body::Telemetry(t) => t.validate(),
            Body::ObstacleReport(r) => r.validate(),
            Body::Clock(c) => c.validate(),
            Body::Coverage(c) => c.validate(),
            Body::MissionStatus(s) => s.summary.as_ref().map_or(Ok(()), |m| m.validate()),
            Body::Welcome(w) => w.joining.as_ref().map_or(Ok(()), |j| j.validate()),
            _ => Ok(()),
        }
    }
}

/// The type of a message, without its content: names MCAP schemas and topics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum MessageKind {
    /// [`AgentHello`]
    AgentHello,
    /// [`Plan`]
    Plan,
    /// [`Telemetry`]
    Telemetry,
    /// [`ObstacleReport`]
    ObstacleReport,
    /// [`ReportApplied`]
    ReportApplied,
    /// [`FieldUpdate`]
    FieldUpdate,
    /// [`FieldMap`]
    FieldMap,
    /// [`Clock`]
    Clock,
    /// [`Coverage`]
    Coverage,
    /// [`MissionStatus`]
    MissionStatus,
    /// [`PlanningRecord`]
    PlanningRecord,
    /// [`ScenarioText`]
    ScenarioText,
    /// [`Welcome`]
    Welcome,
}

impl MessageKind {
    /// Every kind, in wire order.
    pub const ALL: [MessageKind; 13] = [
        MessageKind::AgentHello,
        MessageKind::Plan,
        MessageKind::Telemetry,
        MessageKind::ObstacleReport,
        MessageKind::ReportApplied,
        MessageKind::FieldUpdate,
        MessageKind::FieldMap,
        MessageKind::Clock,
        MessageKind::Coverage,
        MessageKind::MissionStatus,
        MessageKind::PlanningRecord,
        MessageKind::ScenarioText,
        MessageKind::Welcome,
    ];

    /// The type's short name, e.g. "Plan".
    pub fn name(self) -> &'static str {
        match self {
            MessageKind::AgentHello => "AgentHello",
            MessageKind::Plan => "Plan",
            MessageKind::Telemetry => "Telemetry",
            MessageKind::ObstacleReport => "ObstacleReport",
            MessageKind::ReportApplied => "ReportApplied",
            MessageKind::FieldUpdate => "FieldUpdate",
            MessageKind::FieldMap => "FieldMap",
            MessageKind::Clock => "Clock",
            MessageKind::Coverage => "Coverage",
            MessageKind::MissionStatus => "MissionStatus",
            MessageKind::PlanningRecord => "PlanningRecord",
            MessageKind::ScenarioText => "ScenarioText",
            MessageKind::Welcome => "Welcome",
        }
    }

    /// The MCAP schema name of the type, e.g. "agrifleet.Plan".
    pub fn schema_name(self) -> String {
        format!("agrifleet.{}", self.name())
    }

    /// The kind named by `name` ("Plan" or "agrifleet.Plan").
    pub fn from_name(name: &str) -> Option<MessageKind> {
        let short = name.strip_prefix("agrifleet.").unwrap_or(name);
        MessageKind::ALL.into_iter().find(|k| k.name() == short)
    }
}

impl std::fmt::Display for MessageKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

macro_rules! body_from {
    ($($t:ident),* $(,)?) => {
        $(impl From<$t> for Body {
            fn from(m: $t) -> Body {
                Body::$t(m)
            }
        })*
    };
}
body_from!(
    AgentHello,
    Plan,
    Telemetry,
    ObstacleReport,
    ReportApplied,
    FieldUpdate,
    FieldMap,
    Clock,
    Coverage,
    MissionStatus,
    PlanningRecord,
    ScenarioText,
    Welcome,
);

/// The scenario a mission flies, published by the coordinator while it waits for
/// agents, so an agent on another machine needs only the coordinator's endpoint. In
/// simulation the file also holds the true world the agent's sensor sees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioText {
    /// File name it was loaded from (names it in errors).
    pub origin: String,
    /// The TOML text.
    pub text: String,
}

/// An agent process announces itself (once at start, and again when asked by a
/// fresh coordinator). Liveliness itself is a transport token, not a message: see
/// [`crate::transport::Transport::declare_token`] and [`crate::topic::liveliness`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentHello {
    /// The UAV this agent flies.
    pub uav: UavId,
    /// OS process id of the agent.
    pub pid: u32,
    /// Host name of the machine the agent runs on.
    pub host: String,
    /// agrifleet version of the agent build (`CARGO_PKG_VERSION`).
    pub software_version: String,
    /// Where the UAV is, if it knows (field frame, metres).
    pub position: Option<Point>,
    /// Drawn at random by the agent process at its start: the coordinator's
    /// [`Welcome`] repeats it, so the agent takes the epoch of a coordinator that
    /// heard this process, never one of a replayed log.
    pub nonce: u64,
}

/// The coordinator's answer to an [`AgentHello`], stamped with the mission's epoch.
/// An agent takes its mission's epoch from the welcome that repeats its own hello's
/// nonce and from nothing else: a recorded welcome answers another process.
///
/// A mission under way welcomes a process of a UAV it flew with before (restarted, or
/// given up after a cut link) twice: at once, with the sequence number to go on from,
/// and once the mission re-admits the UAV at a tick's end, with where it [`Joining`]s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Welcome {
    /// The UAV whose hello it answers.
    pub uav: UavId,
    /// The nonce of that hello.
    pub nonce: u64,
    /// The sequence number the agent stamps next, if it is behind: past every number
    /// an earlier process of the UAV used, so receivers take the new process's
    /// messages ([`crate::guard`]). 0 in a mission not started yet.
    pub next_seq: u64,
    /// The mission re-admits the UAV: where it goes on from.
    pub joining: Option<Box<Joining>>,
}

impl Welcome {
    /// The first answer to a hello of `uav` with `nonce`.
    pub fn to(uav: UavId, nonce: u64) -> Self {
        Welcome {
            uav,
            nonce,
            next_seq: 0,
            joining: None,
        }
    }
}

/// What a UAV re-admitted to a mission under way goes on from: the fleet's view of it
/// and of the field at the end of the tick before the one it flies first.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Joining {
    /// The first tick it flies with the fleet again.
    pub tick: u64,
    /// Where the UAV was at the end of the last tick it closed (field frame, metres).
    pub position: Point,
    /// Its heading there, radians counter-clockwise from +x.
    pub heading_rad: f64,
    /// Distance flown since the mission's start, metres.
    pub distance_m: f64,
    /// Energy used since the mission's start, joules.
    pub energy_j: f64,
    /// The known field G the tick's barrier names (its `field_version`), with every
    /// obstacle report merged that the barrier names.
    pub field: FieldMap,
    /// Per peer, the last obstacle report that field holds (the barrier's reports).
    pub reports: Vec<(UavId, u64)>,
}

impl Joining {
    /// Its figures must be finite (distance and energy not negative) and its field
    /// map whole.
    pub fn validate(&self) -> Result<()> {
        let finite = self.heading_rad.is_finite()
            && self.distance_m.is_finite()
            && self.distance_m >= 0.0
            && self.energy_j.is_finite()
            && self.energy_j >= 0.0;
        if !finite {
            return Err(Error::InvalidMessage {
                what: "Joining",
                detail: format!(
                    "heading {} rad, distance {} m, energy {} J",
                    self.heading_rad, self.distance_m, self.energy_j
                ),
            });
        }
        self.field.validate()
    }
}

/// Why the coordinator (re)planned.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlanReason {
    /// First plan of the mission.
    Initial,
    /// The field map changed under the route.
    FieldChanged,
    /// A UAV was lost or joined and the regions were re-partitioned.
    Repartition,
    /// An operator or test asked for it.
    Requested,
}

/// The coordinator's coverage route for one UAV.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Version of this UAV's plan, +1 at every replan; telemetry echoes it.
    pub plan_version: u64,
    /// The UAV that flies it.
    pub uav: UavId,
    /// [`FieldUpdate::field_version`] of the map the plan was made on.
    pub field_version: u64,
    /// Why this plan was made.
    pub reason: PlanReason,
    /// The route as a polyline, field frame, metres; flown from the first point.
    pub route: Vec<Point>,
    /// Indices into `route` of the critical nodes (where the heading changes), in
    /// increasing order; the agent smooths its flight through them.
    pub critical_nodes: Vec<u32>,
    /// The cells this UAV is to cover.
    pub region: Region,
    /// Route length, metres.
    pub length_m: f64,
    /// Predicted energy of the route, joules.
    pub energy_j: f64,
}

impl Plan {
    /// Critical node indices must be increasing and inside the route.
    pub fn validate(&self) -> Result<()> {
        let n = self.route.len();
        if let Some(bad) = self.critical_nodes.iter().find(|&&i| i as usize >= n) {
            return Err(Error::InvalidMessage {
                what: "Plan",
                detail: format!(
                    "critical node index {bad} is outside the {n}-point route of uav-{}",
                    self.uav
                ),
            });
        }
        if self.critical_nodes.windows(2).any(|w| w[0] >= w[1]) {
            return Err(Error::InvalidMessage {
                what: "Plan",
                detail: format!(
                    "critical node indices of uav-{} are not strictly increasing",
                    self.uav
                ),
            });
        }
        Ok(())
    }

    /// The critical nodes as points.
    pub fn critical_points(&self) -> impl Iterator<Item = Point> + '_ {
        self.critical_nodes
            .iter()
            .filter_map(|&i| self.route.get(i as usize).copied())
    }
}

/// What a UAV is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum FlightState {
    /// On the ground or hovering without a plan.
    Idle,
    /// Following its plan.
    Flying,
    /// Stopped following the route while ID* repairs it.
    Replanning,
    /// Plan complete.
    Done,
    /// A safety check failed (clearance below the margin); holding.
    Unsafe,
    /// The agent gave up (no path, battery, crash); see the mission status.
    Failed,
    /// Failsafe: the coordinator is lost; hovering where it was, waiting for it.
    Holding,
    /// Failsafe: the coordinator did not come back in time; flying back to its start
    /// on its own clock.
    Returning,
    /// Failsafe: landed (at its start, or where the way back ended); the agent exits.
    Landed,
}

/// A UAV's state, sent a few times per second.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    /// The UAV.
    pub uav: UavId,
    /// Position, field frame, metres.
    pub position: Point,
    /// Altitude above ground, metres.
    pub altitude_m: f64,
    /// Velocity, m/s.
    pub velocity: Vector,
    /// Heading, radians counter-clockwise from +x.
    pub heading_rad: f64,
    /// Remaining battery, fraction in [0, 1].
    pub battery: f64,
    /// [`Plan::plan_version`] being flown (0 before the first plan).
    pub plan_version: u64,
    /// Distance flown along the current route, metres.
    pub progress_m: f64,
    /// Cells newly covered since the previous telemetry message of this UAV.
    pub covered: Region,
    /// What the UAV is doing.
    pub state: FlightState,
    /// Smallest clearance to any obstacle seen so far in the mission, metres.
    pub min_clearance_m: f64,
    /// Distance flown since mission start, metres.
    pub distance_m: f64,
    /// Energy used since mission start, joules.
    pub energy_j: f64,
    /// Present when the telemetry closes a lock-step tick (see [`Clock::step`]): what
    /// the coordinator needs to release the next tick and to write the report.
    pub step: Option<StepDone>,
}

/// What an agent says when it has finished a lock-step tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepDone {
    /// The tick finished ([`Step::tick`]).
    pub tick: u64,
    /// [`Header::seq`] of the last [`ObstacleReport`] this agent published, if any:
    /// every agent applies reports up to it before the next tick.
    pub last_report_seq: Option<u64>,
    /// Messages this agent published before this one.
    pub messages_published: u64,
    /// Times the UAV's true clearance to an obstacle reached zero.
    pub collisions: u64,
    /// Largest heading change over any arc of one cell length of the flown track,
    /// radians (the turn limit as docs/CONVENTIONS.md reads it).
    pub max_turn_rad: f64,
    /// Local (ID*) replanning calls so far.
    pub replans: u64,
    /// Obstacle reports published so far.
    pub obstacle_reports: u64,
    /// Corners flown by stopping and turning in place (no curve within the turn limit
    /// existed).
    pub stop_turns: u64,
    /// Whether this is the agent's last message of the mission (sent after the final
    /// mission status), so `messages_published` is its final count.
    pub last: bool,
    /// Messages from the bus this agent dropped so far, by reason ([`crate::guard`]).
    pub dropped: crate::guard::Drops,
}

impl Telemetry {
    /// Battery must be a fraction; where the UAV is and how it moves, finite numbers
    /// (peers predict from them).
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.battery) {
            return Err(Error::InvalidMessage {
                what: "Telemetry",
                detail: format!(
                    "battery {} of uav-{} is not a fraction in [0, 1]",
                    self.battery, self.uav
                ),
            });
        }
        finite_motion("Telemetry", self.uav, self.position, self.velocity)?;
        if !(self.heading_rad.is_finite() && self.altitude_m.is_finite()) {
            return Err(Error::InvalidMessage {
                what: "Telemetry",
                detail: format!(
                    "heading {} or altitude {} of uav-{} is not a finite number",
                    self.heading_rad, self.altitude_m, self.uav
                ),
            });
        }
        Ok(())
    }
}

/// A UAV's position and velocity must be finite numbers.
fn finite_motion(what: &'static str, uav: UavId, position: Point, velocity: Vector) -> Result<()> {
    if position.iter().chain(&velocity).all(|v| v.is_finite()) {
        return Ok(());
    }
    Err(Error::InvalidMessage {
        what,
        detail: format!(
            "position {position:?} or velocity {velocity:?} of uav-{uav} is not finite"
        ),
    })
}

impl Clock {
    /// The pace is a positive number of simulated seconds per wall second (infinite
    /// = unpaced); the peers it relays are where finite numbers say.
    pub fn validate(&self) -> Result<()> {
        let paced = self.time_factor > 0.0; // false for NaN too
        if !paced || !self.sim_time_s.is_finite() {
            return Err(Error::InvalidMessage {
                what: "Clock",
                detail: format!(
                    "time factor {} (must be > 0) or simulated time {} (must be finite)",
                    self.time_factor, self.sim_time_s
                ),
            });
        }
        for p in self.step.iter().flat_map(|s| &s.peers) {
            finite_motion("Clock", p.uav, p.position, p.velocity)?;
        }
        Ok(())
    }
}

/// Whether sensed obstacle cells move.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ObstacleMotion {
    /// A fixed obstacle (tree, pole, parked machine).
    Static,
    /// Moving equipment; its estimated velocity, m/s in the field frame.
    Moving {
        /// Estimated velocity, m/s.
        velocity: Vector,
        /// Where its reference point was when sensed, metres.
        position: Point,
        /// Track number, the same for every sighting of the same machine, so
        /// receivers predict one machine rather than a trail of them.
        track: u32,
        /// Height of its top above the ground, metres, when the sensor measured it
        /// (`None`: unknown, taken as taller than any altitude a UAV may climb to).
        height_m: Option<f64>,
    },
}

/// A UAV sensed cells the map did not know: obstacles that appeared, obstacles gone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObstacleReport {
    /// The UAV whose sensor saw it.
    pub reporter: UavId,
    /// Cells newly seen blocked.
    pub added: Region,
    /// Cells newly seen free.
    pub cleared: Region,
    /// Simulated time of the sensing (the header's time is the sending time).
    pub sensed_sim_s: f64,
    /// Static or moving, with velocity.
    pub motion: ObstacleMotion,
}

impl ObstacleReport {
    /// The sensing time, a moving obstacle's position and velocity must be finite and
    /// its height, if given, positive and finite: receivers predict from them.
    pub fn validate(&self) -> Result<()> {
        let bad = |detail: String| Error::InvalidMessage {
            what: "ObstacleReport",
            detail,
        };
        if !self.sensed_sim_s.is_finite() {
            return Err(bad(format!(
                "sensing time {} of uav-{} is not a finite number",
                self.sensed_sim_s, self.reporter
            )));
        }
        if let ObstacleMotion::Moving {
            velocity,
            position,
            height_m,
            ..
        } = self.motion
        {
            if !velocity.iter().chain(&position).all(|v| v.is_finite()) {
                return Err(bad(format!(
                    "moving obstacle at {position:?} with velocity {velocity:?} from uav-{} is not finite",
                    self.reporter
                )));
            }
            if let Some(h) = height_m
                && !(h.is_finite() && h > 0.0)
            {
                return Err(bad(format!(
                    "moving obstacle height {h} from uav-{} is not a positive number",
                    self.reporter
                )));
            }
        }
        Ok(())
    }
}

/// Names one message: its sender and sequence number.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct MessageRef {
    /// [`Header::sender`] of the message.
    pub sender: String,
    /// [`Header::seq`] of the message.
    pub seq: u64,
}

impl MessageRef {
    /// The reference to the message with this header.
    pub fn to(header: &Header) -> Self {
        MessageRef {
            sender: header.sender.clone(),
            seq: header.seq,
        }
    }
}

/// An agent applied an obstacle report to its map; the log then holds sensed ->
/// applied latency per report and per agent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportApplied {
    /// The agent's UAV.
    pub uav: UavId,
    /// The report applied.
    pub report: MessageRef,
    /// The field version it arrived through, if through a coordinator
    /// [`FieldUpdate`] rather than from the reporting peer directly.
    pub via_field_version: Option<u64>,
    /// Whether applying it made the agent replan.
    pub replanned: bool,
}

/// The coordinator's merged map changes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldUpdate {
    /// Field version after these changes (+1 per update; the initial map is 0).
    pub field_version: u64,
    /// Cells now blocked.
    pub added: Region,
    /// Cells now free.
    pub cleared: Region,
    /// The obstacle reports merged into this update.
    pub merged: Vec<MessageRef>,
}

/// A full occupancy snapshot, for late joiners and for the Foxglove grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldMap {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Cell edge, metres.
    pub cell_size_m: f64,
    /// Field version the snapshot shows.
    pub field_version: u64,
    /// Row-major cells, `width * height` bytes: 1 = free, 0 = obstacle (the paper's
    /// convention).
    #[serde(with = "bytes")]
    pub cells: Vec<u8>,
}

impl FieldMap {
    /// Value of a free cell.
    pub const FREE: u8 = 1;
    /// Value of an obstacle cell.
    pub const OBSTACLE: u8 = 0;

    /// The cell count must be `width * height` and every cell 0 or 1.
    pub fn validate(&self) -> Result<()> {
        let expected = u64::from(self.width) * u64::from(self.height);
        if self.cells.len() as u64 != expected {
            return Err(Error::InvalidMessage {
                what: "FieldMap",
                detail: format!(
                    "{} cells for a {}x{} grid (expected {expected})",
                    self.cells.len(),
                    self.width,
                    self.height
                ),
            });
        }
        if let Some(i) = self.cells.iter().position(|&c| c > 1) {
            return Err(Error::InvalidMessage {
                what: "FieldMap",
                detail: format!(
                    "cell ({}, {}) holds {}; only 1 (free) and 0 (obstacle) are allowed",
                    i as u64 % u64::from(self.width.max(1)),
                    i as u64 / u64::from(self.width.max(1)),
                    self.cells[i]
                ),
            });
        }
        Ok(())
    }

    /// Whether `cell` is free; `None` outside the grid.
    pub fn is_free(&self, cell: Cell) -> Option<bool> {
        let [x, y] = cell;
        if x >= self.width || y >= self.height {
            return None;
        }
        self.cells
            .get(y as usize * self.width as usize + x as usize)
            .map(|&c| c == Self::FREE)
    }

    /// Applies a field update in place: `added` cells become obstacles, `cleared`
    /// cells free, cells outside the grid are ignored; the version follows.
    pub fn apply(&mut self, update: &FieldUpdate) {
        let w = self.width as usize;
        let mut set = |region: &Region, value: u8| {
            for s in region.spans() {
                if s.y >= self.height || s.x0 >= self.width {
                    continue;
                }
                let x1 = s.x1.min(self.width - 1) as usize;
                let row = s.y as usize * w;
                if let Some(cells) = self.cells.get_mut(row + s.x0 as usize..=row + x1) {
                    cells.fill(value);
                }
            }
        };
        set(&update.added, Self::OBSTACLE);
        set(&update.cleared, Self::FREE);
        self.field_version = update.field_version;
    }
}

/// The simulated clock, published by the coordinator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// Simulated seconds since mission start.
    pub sim_time_s: f64,
    /// Simulated seconds per wall second (1 = real time).
    pub time_factor: f64,
    /// Whether the simulation is paused.
    pub paused: bool,
    /// The lock-step tick this clock releases, if the fleet runs in lock step
    /// (docs/RUNTIME.md): agents advance from `sim_time_s` by `step_s` once they hold
    /// everything the barrier names.
    pub step: Option<Step>,
}

/// One lock-step tick: advance the simulation from [`Clock::sim_time_s`] by `step_s`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Tick number, from 1.
    pub tick: u64,
    /// Simulated seconds this tick advances.
    pub step_s: f64,
    /// What every agent must have applied before it steps.
    pub barrier: Barrier,
    /// Where each agent of the previous tick ended it, copied from its telemetry
    /// (empty on tick 1): agents take their peers from here, so each hears one
    /// message per tick instead of every peer's telemetry.
    pub peers: Vec<PeerFix>,
}

/// A UAV at the end of a lock-step tick, as its telemetry said: what the others need
/// to keep their separation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeerFix {
    /// The UAV.
    pub uav: UavId,
    /// Position, field frame, metres.
    pub position: Point,
    /// Velocity, m/s.
    pub velocity: Vector,
    /// What it was doing.
    pub state: FlightState,
}

impl PeerFix {
    /// The fix a telemetry message gives.
    pub fn of(t: &Telemetry) -> Self {
        Self {
            uav: t.uav,
            position: t.position,
            velocity: t.velocity,
            state: t.state,
        }
    }
}

/// What every agent must have applied before it steps: so all of them see the same
/// inputs at the same simulated instant, whatever the scheduling.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Barrier {
    /// Latest plan version per UAV.
    pub plans: Vec<(UavId, u64)>,
    /// Latest field version.
    pub field_version: u64,
    /// Per reporter, [`Header::seq`] of its latest obstacle report.
    pub reports: Vec<(UavId, u64)>,
    /// UAVs taking part in this tick (their positions at the end of the previous
    /// one are [`Step::peers`]).
    pub agents: Vec<UavId>,
}

/// One UAV's share of the coverage.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct UavCoverage {
    /// The UAV.
    pub uav: UavId,
    /// Cells it covered so far.
    pub covered_cells: u64,
    /// Cells of its current region.
    pub region_cells: u64,
}

/// The field's free ground and how much of it the swaths saw (docs/CONVENTIONS.md,
/// "What covered means"): beside the reachable cells of G' a mission covers, the
/// share of the field itself, the margin band around obstacles included.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FreeGround {
    /// Free cells of G when the mission started (the known field at t = 0).
    pub free_cells: u64,
    /// Of those, cells whose centre some UAV's swath reached.
    pub covered_cells: u64,
}

impl FreeGround {
    /// covered / free, 1 when the field has no free cell.
    pub fn fraction(&self) -> f64 {
        if self.free_cells == 0 {
            1.0
        } else {
            self.covered_cells as f64 / self.free_cells as f64
        }
    }

    /// Covered cells cannot exceed the free ones.
    pub fn validate(&self, what: &'static str) -> Result<()> {
        if self.covered_cells > self.free_cells {
            return Err(Error::InvalidMessage {
                what,
                detail: format!(
                    "{} covered cells of free ground out of {} free cells",
                    self.covered_cells, self.free_cells
                ),
            });
        }
        Ok(())
    }
}

/// Fleet coverage progress, published by the coordinator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    /// Distinct cells covered by any UAV, of the cells to cover.
    pub covered_cells: u64,
    /// Reachable free cells to cover (of G', at this time).
    pub total_cells: u64,
    /// The field's free ground and what of it any UAV's swath saw.
    pub free_ground: FreeGround,
    /// Per UAV.
    pub per_uav: Vec<UavCoverage>,
}

impl Coverage {
    /// covered / total, 1 when there is nothing to cover.
    pub fn fraction(&self) -> f64 {
        if self.total_cells == 0 {
            1.0
        } else {
            self.covered_cells as f64 / self.total_cells as f64
        }
    }

    /// Covered cells cannot exceed the total, nor covered free ground the free cells.
    pub fn validate(&self) -> Result<()> {
        if self.covered_cells > self.total_cells {
            return Err(Error::InvalidMessage {
                what: "Coverage",
                detail: format!(
                    "{} covered cells out of {} total",
                    self.covered_cells, self.total_cells
                ),
            });
        }
        self.free_ground.validate("Coverage")
    }
}

/// The phase of the mission.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum MissionPhase {
    /// Waiting for agents, partitioning, planning.
    Planning,
    /// UAVs are flying.
    Running,
    /// Every reachable cell covered, every UAV done.
    Completed,
    /// The mission stopped short.
    Failed {
        /// Why, in words an operator can act on.
        reason: String,
    },
}

/// One UAV's figures in the final summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UavSummary {
    /// The UAV.
    pub uav: UavId,
    /// Distance flown, metres.
    pub distance_m: f64,
    /// Energy used, joules.
    pub energy_j: f64,
    /// Local (ID*) replans.
    pub replans: u64,
    /// Cells it covered.
    pub covered_cells: u64,
    /// Its final state.
    pub final_state: FlightState,
}

/// The mission's final figures (the fields of the JSON report, DESIGN.md section 5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MissionSummary {
    /// Covered / reachable free cells.
    pub coverage_fraction: f64,
    /// Covered share of the field's free ground ([`FreeGround::fraction`]).
    pub coverage_fraction_of_free: f64,
    /// Collisions with obstacles or other UAVs.
    pub collisions: u64,
    /// Smallest clearance to an obstacle over the mission, metres.
    pub min_clearance_m: f64,
    /// Largest heading change at a critical node, radians.
    pub max_turn_rad: f64,
    /// Per UAV.
    pub per_uav: Vec<UavSummary>,
    /// Replans, global and local.
    pub replans: u64,
    /// Obstacle reports sent.
    pub obstacle_reports: u64,
    /// Messages the coordinator published.
    pub messages_published: u64,
    /// Simulated duration, seconds.
    pub sim_duration_s: f64,
    /// Wall duration, seconds.
    pub wall_s: f64,
    /// Messages from the bus the coordinator dropped, by reason ([`crate::guard`]).
    pub dropped: crate::guard::Drops,
}

impl MissionSummary {
    /// Its coverage figures must be fractions in [0, 1].
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("coverage_fraction", self.coverage_fraction),
            ("coverage_fraction_of_free", self.coverage_fraction_of_free),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::InvalidMessage {
                    what: "MissionStatus",
                    detail: format!("summary {name} {v} is not a fraction in [0, 1]"),
                });
            }
        }
        Ok(())
    }
}

/// Mission phase, and the summary once it ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MissionStatus {
    /// Where the mission is.
    pub phase: MissionPhase,
    /// Present once the phase is `Completed` or `Failed`.
    pub summary: Option<MissionSummary>,
}

/// The inputs and outputs of one planning call, enough to re-run it later
/// (`agrifleet replay --verify`). Planner-agnostic: each planner crate bincodes its
/// own input and output structs into `inputs` and `outputs` (with
/// [`crate::codec::encode_value`]) and decodes them back to check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanningRecord {
    /// Planner name, e.g. "ega.coverage", "idstar.repair".
    pub planner: String,
    /// Per-sender call number, to pair a record with logs.
    pub call_id: u64,
    /// The UAV planned for, if the call was for one UAV.
    pub uav: Option<UavId>,
    /// Encoded planner inputs (including seeds).
    #[serde(with = "bytes")]
    pub inputs: Vec<u8>,
    /// Encoded planner outputs.
    #[serde(with = "bytes")]
    pub outputs: Vec<u8>,
    /// Wall time the call took, seconds (informative; not part of what must reproduce).
    pub duration_s: f64,
}

/// Serde helper writing `Vec<u8>` as one byte string, so bincode copies it in one go
/// instead of visiting every byte.
mod bytes {
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        struct BytesVisitor;
        impl<'de> Visitor<'de> for BytesVisitor {
            type Value = Vec<u8>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a byte string")
            }
            fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
                Ok(v.to_vec())
            }
            fn visit_byte_buf<E: Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
                Ok(v)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
                let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 16));
                while let Some(b) = seq.next_element()? {
                    out.push(b);
                }
                Ok(out)
            }
        }
        d.deserialize_byte_buf(BytesVisitor)
    }
}

/// Stamps outgoing messages of one sender with headers: fleet, sender, the next
/// sequence number and the time.
#[derive(Clone, Debug)]
pub struct Stamper {
    fleet: FleetId,
    sender: String,
    epoch: u64,
    next_seq: u64,
}

impl Stamper {
    /// A stamper for `sender` in `fleet`, starting at sequence number 0.
    ///
    /// Fails if `sender` breaks the naming rules of [`crate::topic::validate_name`].
    pub fn new(fleet: &FleetId, sender: &str) -> Result<Self> {
        topic::validate_name("sender", sender)?;
        Ok(Stamper {
            fleet: fleet.clone(),
            sender: sender.to_owned(),
            epoch: 0,
            next_seq: 0,
        })
    }

    /// Continues at sequence number `seq` (a process resumed after one that sent
    /// up to some number below it).
    pub fn with_next_seq(mut self, seq: u64) -> Self {
        self.next_seq = seq;
        self
    }

    /// The same stamper, stamping `epoch` ([`Header::epoch`]).
    pub fn with_epoch(mut self, epoch: u64) -> Self {
        self.epoch = epoch;
        self
    }

    /// Stamps `epoch` from the next message on (an agent, once it knows the mission's).
    pub fn set_epoch(&mut self, epoch: u64) {
        self.epoch = epoch;
    }

    /// Stamps `seq` next: a process that goes on from an earlier one's numbers.
    pub fn set_next_seq(&mut self, seq: u64) {
        self.next_seq = seq;
    }

    /// The epoch stamped (0: none known yet).
    pub fn epoch(&self) -> u64 {
        self.epoch
    }

    /// The fleet.
    pub fn fleet(&self) -> &FleetId {
        &self.fleet
    }

    /// The sender name.
    pub fn sender(&self) -> &str {
        &self.sender
    }

    /// The sequence number the next message will get (= messages stamped so far).
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// Wraps `body` in an envelope stamped with the current wall-clock time.
    pub fn stamp(&mut self, sim_time_s: f64, body: impl Into<Body>) -> Envelope {
        self.stamp_at(sim_time_s, wall_clock_ns(), body)
    }

    /// Like [`Stamper::stamp`] with an explicit wall time (for deterministic tests
    /// and replays).
    pub fn stamp_at(
        &mut self,
        sim_time_s: f64,
        wall_time_ns: u64,
        body: impl Into<Body>,
    ) -> Envelope {
        let seq = self.next_seq;
        // Receivers refuse u64::MAX (no sequence number could follow it); a sender
        // never gets there, but it must not wrap to 0 if it did.
        self.next_seq = self.next_seq.saturating_add(1);
        Envelope {
            header: Header {
                protocol_version: PROTOCOL_VERSION,
                fleet: self.fleet.as_str().to_owned(),
                sender: self.sender.clone(),
                epoch: self.epoch,
                seq,
                sim_time_s,
                wall_time_ns,
            },
            body: body.into(),
        }
    }
}

/// Wall-clock time now, nanoseconds since the Unix epoch (0 if the clock is before
/// 1970).
pub fn wall_clock_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A plausible telemetry message of uav-2, for tests.
    pub(crate) fn telemetry() -> Telemetry {
        Telemetry {
            uav: 2,
            position: [10.0, 5.0],
            altitude_m: 4.0,
            velocity: [1.0, 0.0],
            heading_rad: 0.0,
            battery: 0.9,
            plan_version: 1,
            progress_m: 3.0,
            covered: Region::new(),
            state: FlightState::Flying,
            min_clearance_m: f64::MAX,
            distance_m: 3.0,
            energy_j: 10.0,
            step: None,
        }
    }

    #[test]
    fn telemetry_and_clocks_from_the_bus_must_hold_finite_motion() {
        assert!(Body::Telemetry(telemetry()).validate().is_ok());
        for bad in [f64::NAN, f64::INFINITY] {
            let mut t = telemetry();
            t.position[1] = bad;
            assert!(Body::Telemetry(t).validate().is_err());
            let mut t = telemetry();
            t.velocity[0] = bad;
            assert!(Body::Telemetry(t).validate().is_err());
        }
        let clock = |time_factor: f64, peer_x: f64| Clock {
            sim_time_s: 1.0,
            time_factor,
            paused: false,
            step: Some(Step {
                tick: 2,
                step_s: 0.5,
                barrier: Barrier::default(),
                peers: vec![PeerFix {
                    uav: 0,
                    position: [peer_x, 1.0],
                    velocity: [0.0, 0.0],
                    state: FlightState::Flying,
                }],
            }),
        };
        assert!(Body::Clock(clock(20.0, 3.0)).validate().is_ok());
        assert!(
            Body::Clock(clock(f64::INFINITY, 3.0)).validate().is_ok(),
            "unpaced"
        );
        for (f, x) in [(0.0, 3.0), (f64::NAN, 3.0), (-1.0, 3.0), (20.0, f64::NAN)] {
            assert!(Body::Clock(clock(f, x)).validate().is_err(), "{f} {x}");
        }
    }

    #[test]
    fn a_moving_obstacle_from_the_bus_must_be_finite_and_of_positive_height() {
        let report = |velocity: f64, height_m: Option<f64>| {
            Body::ObstacleReport(ObstacleReport {
                reporter: 1,
                added: Region::from_cells([[3, 4]]),
                cleared: Region::new(),
                sensed_sim_s: 2.0,
                motion: ObstacleMotion::Moving {
                    velocity: [velocity, 0.0],
                    position: [3.5, 4.5],
                    track: 0,
                    height_m,
                },
            })
        };
        assert!(report(1.0, Some(3.5)).validate().is_ok());
        assert!(report(1.0, None).validate().is_ok(), "height unknown");
        for (v, h) in [
            (f64::NAN, None),
            (f64::INFINITY, Some(3.5)),
            (1.0, Some(0.0)),
            (1.0, Some(-2.0)),
            (1.0, Some(f64::NAN)),
        ] {
            assert!(report(v, h).validate().is_err(), "{v} {h:?}");
        }
    }

    #[test]
    fn kinds_round_trip_their_names() {
        for k in MessageKind::ALL {
            assert_eq!(MessageKind::from_name(k.name()), Some(k));
            assert_eq!(MessageKind::from_name(&k.schema_name()), Some(k));
        }
        assert_eq!(MessageKind::from_name("agrifleet.Nope"), None);
    }

    #[test]
    fn plan_validation_names_the_bad_index() {
        let mut p = Plan {
            plan_version: 1,
            uav: 2,
            field_version: 0,
            reason: PlanReason::Initial,
            route: vec![[0.0, 0.0], [1.0, 0.0]],
            critical_nodes: vec![0, 1],
            region: Region::new(),
            length_m: 1.0,
            energy_j: 1.0,
        };
        assert!(p.validate().is_ok());
        p.critical_nodes = vec![0, 5];
        let e = p.validate().expect_err("index 5 is outside");
        assert!(e.to_string().contains("critical node index 5"), "{e}");
    }

    #[test]
    fn field_map_apply_and_validate() {
        let mut m = FieldMap {
            width: 4,
            height: 2,
            cell_size_m: 1.0,
            field_version: 0,
            cells: vec![1; 8],
        };
        m.validate().expect("valid map");
        m.apply(&FieldUpdate {
            field_version: 3,
            added: Region::from_cells([[1, 1], [2, 1], [9, 9]]),
            cleared: Region::new(),
            merged: vec![],
        });
        assert_eq!(m.cells, vec![1, 1, 1, 1, 1, 0, 0, 1]);
        assert_eq!(m.field_version, 3);
        assert_eq!(m.is_free([1, 1]), Some(false));
        assert_eq!(m.is_free([4, 0]), None);
        m.cells.push(1);
        assert!(m.validate().is_err());
    }

    #[test]
    fn stamper_counts_per_sender() {
        let fleet = FleetId::new("f1").expect("valid");
        let mut s = Stamper::new(&fleet, "uav-3").expect("valid");
        let a = s.stamp(
            0.5,
            Clock {
                sim_time_s: 0.5,
                time_factor: 1.0,
                paused: false,
                step: None,
            },
        );
        let b = s.stamp_at(
            1.0,
            7,
            Clock {
                sim_time_s: 1.0,
                time_factor: 1.0,
                paused: false,
                step: None,
            },
        );
        assert_eq!((a.header.seq, b.header.seq), (0, 1));
        assert_eq!(b.header.wall_time_ns, 7);
        assert_eq!(a.topic().expect("valid").as_str(), "agrifleet/f1/clock");
        assert!(Stamper::new(&fleet, "bad name").is_err());
    }
}
