//! The checks every message from the bus passes before a process acts on it, the
//! same on every transport (iceoryx2 and plain zenoh have no TLS to lean on), and
//! the count of what they drop, by reason.
//!
//! In order, cheapest and most telling first:
//! 1. the tag, where the fleet seals its messages ([`crate::auth`]): bytes that do
//!    not carry this fleet key's tag are not parsed at all;
//! 2. the codec: magic, version, size, well-formed;
//! 3. the header's fleet is the topic's;
//! 4. the sender may send this type and is a process of this fleet (the coordinator,
//!    or `uav-<id>` with an id inside the fleet), and the topic is the one the
//!    sender and the body's ids give: a UAV's telemetry says its own id, a plan
//!    comes from the coordinator on that UAV's topic;
//! 5. the mission epoch ([`crate::msg::Header::epoch`]): the coordinator's own, or for
//!    an agent the one of the coordinator's [`crate::msg::Welcome`] that repeats its
//!    hello's nonce; a replayed log or an earlier mission carries another. What an
//!    agent hears before that welcome cannot be checked yet: it is kept (at most
//!    [`PENDING_MAX`] messages) and checked once the epoch is known;
//! 6. the body: consistent ([`crate::msg::Body::validate`]) and inside the mission's
//!    [`Bounds`] (cells and spans inside the grid, positions near the field, UAV ids
//!    inside the fleet, lists no longer than the fleet or the grid allow);
//! 7. the sender's sequence number moves forward: each one is taken once, within a
//!    window of [`SEQ_WINDOW`] behind the highest seen (messages of different topics
//!    may overtake each other), at most [`SEQ_MAX_JUMP`] ahead of it, and never
//!    `u64::MAX`.
//!
//! A drop costs a counter and, at counts 1, 2, 4, 8, ..., one warning line, so a
//! flood cannot fill the log.

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::fmt;

use crate::auth::FleetKey;
use crate::msg::{Body, Envelope, MessageKind, Point, Region, UavId};
use crate::topic::{FleetId, sender};

/// How far behind the highest sequence number seen of a sender a message may still
/// arrive (and be taken once).
pub const SEQ_WINDOW: u64 = 1024;

/// How far ahead of the highest sequence number seen of a sender the next may jump
/// (messages a receiver does not subscribe to leave gaps; a forger would jump).
pub const SEQ_MAX_JUMP: u64 = 1 << 32;

/// How many messages an agent keeps unchecked until the coordinator's welcome names
/// the epoch (a live coordinator sends it a scenario text every 500 ms meanwhile).
pub const PENDING_MAX: usize = 256;

/// Why a message was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DropReason {
    /// No valid tag of the fleet key (the fleet seals its messages).
    BadTag,
    /// Not an agrifleet message of this protocol version, or malformed.
    Undecodable,
    /// The header names another fleet than the topic's.
    ForeignFleet,
    /// The sender may not send this type, is no process of the fleet, or the topic is
    /// not the one its sender and body ids give.
    WrongSender,
    /// Another mission's epoch: a replayed log, an earlier mission.
    ForeignEpoch,
    /// The body is inconsistent or outside the mission's bounds.
    Invalid,
    /// A sequence number already taken from this sender.
    Repeated,
    /// A sequence number too far behind or ahead of the sender's highest.
    OutOfWindow,
    /// Refused by the zenoh router's access control before it reached any receiver: a
    /// fleet identity publishing where its certificate may not (counted by the
    /// coordinator, whose process is the router).
    AccessDenied,
    /// Came before the coordinator's welcome named the epoch, past the
    /// [`PENDING_MAX`] kept until then: never checked.
    Unverified,
}

impl DropReason {
    /// Every reason, in report order.
    pub const ALL: [DropReason; 10] = [
        DropReason::BadTag,
        DropReason::Undecodable,
        DropReason::ForeignFleet,
        DropReason::WrongSender,
        DropReason::ForeignEpoch,
        DropReason::Invalid,
        DropReason::Repeated,
        DropReason::OutOfWindow,
        DropReason::AccessDenied,
        DropReason::Unverified,
    ];

    /// The reason's name in reports ("bad_tag", ...).
    pub fn name(self) -> &'static str {
        match self {
            DropReason::BadTag => "bad_tag",
            DropReason::Undecodable => "undecodable",
            DropReason::ForeignFleet => "foreign_fleet",
            DropReason::WrongSender => "wrong_sender",
            DropReason::ForeignEpoch => "foreign_epoch",
            DropReason::Invalid => "invalid",
            DropReason::Repeated => "repeated",
            DropReason::OutOfWindow => "out_of_window",
            DropReason::AccessDenied => "access_denied",
            DropReason::Unverified => "unverified",
        }
    }
}

impl fmt::Display for DropReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Messages dropped, by reason (reasons never seen are absent).
pub type Drops = BTreeMap<DropReason, u64>;

/// The sum of `drops` (saturating: counts from the bus may be absurd).
pub fn total(drops: &Drops) -> u64 {
    drops.values().fold(0, |a, b| a.saturating_add(*b))
}

/// `drops` as "reason n, reason n" (or "none").
pub fn describe(drops: &Drops) -> String {
    if drops.is_empty() {
        return "none".into();
    }
    drops
        .iter()
        .map(|(r, n)| format!("{r} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// What a message of the mission can hold: the grid, the fleet, and the field's
/// extent in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Grid columns.
    pub width: u32,
    /// Grid rows.
    pub height: u32,
    /// Cell edge, metres.
    pub cell_size_m: f64,
    /// UAVs in the fleet (ids `0..uavs`).
    pub uavs: u32,
}

impl Bounds {
    /// Positions may lie this far outside the grid (a UAV flying home, a route's
    /// approach): one grid size.
    fn margin_m(&self) -> f64 {
        f64::from(self.width.max(self.height)) * self.cell_size_m
    }

    fn point(&self, what: &str, p: Point) -> Result<(), String> {
        let m = self.margin_m();
        let w = f64::from(self.width) * self.cell_size_m;
        let h = f64::from(self.height) * self.cell_size_m;
        let inside = p[0].is_finite()
            && p[1].is_finite()
            && (-m..=w + m).contains(&p[0])
            && (-m..=h + m).contains(&p[1]);
        if inside {
            Ok(())
        } else {
            Err(format!(
                "{what} ({}, {}) is outside the field's {w} x {h} m and its margin",
                p[0], p[1]
            ))
        }
    }

    fn region(&self, what: &str, r: &Region) -> Result<(), String> {
        match r
            .spans()
            .iter()
            .find(|s| s.y >= self.height || s.x1 >= self.width)
        {
            Some(s) => Err(format!(
                "{what} has the span {}..={} of row {} outside the {} x {} grid",
                s.x0, s.x1, s.y, self.width, self.height
            )),
            None => Ok(()),
        }
    }

    fn uav(&self, what: &str, u: UavId) -> Result<(), String> {
        if u < self.uavs {
            Ok(())
        } else {
            Err(format!(
                "{what} uav-{u} is not in the {}-UAV fleet",
                self.uavs
            ))
        }
    }

    fn list(&self, what: &str, len: usize, max: usize) -> Result<(), String> {
        if len <= max {
            Ok(())
        } else {
            Err(format!(
                "{what} has {len} entries, more than the {max} it can"
            ))
        }
    }

    fn field_map(&self, m: &crate::msg::FieldMap) -> Result<(), String> {
        if (m.width, m.height) != (self.width, self.height) {
            return Err(format!(
                "a {} x {} field map for the {} x {} grid",
                m.width, m.height, self.width, self.height
            ));
        }
        Ok(())
    }

    /// Checks a body against the bounds.
    pub fn check(&self, body: &Body) -> Result<(), String> {
        let fleet = self.uavs as usize;
        let cells = u64::from(self.width) * u64::from(self.height);
        match body {
            Body::AgentHello(h) => {
                self.uav("hello of", h.uav)?;
                if let Some(p) = h.position {
                    self.point("hello position", p)?;
                }
            }
            Body::Plan(p) => {
                self.uav("plan for", p.uav)?;
                self.region("plan region", &p.region)?;
                // A route visits each cell a few times at most (swaths, turns and
                // transitions), so four points per cell is more than any plan holds;
                // an agent samples every point it is given.
                let max_points = usize::try_from(cells.saturating_mul(4))
                    .unwrap_or(usize::MAX)
                    .saturating_add(1024);
                self.list("route", p.route.len(), max_points)?;
                p.route
                    .iter()
                    .try_for_each(|&q| self.point("route point", q))?;
            }
            Body::Telemetry(t) => {
                self.uav("telemetry of", t.uav)?;
                self.point("position", t.position)?;
                self.region("covered region", &t.covered)?;
            }
            Body::ObstacleReport(r) => {
                self.uav("report of", r.reporter)?;
                self.region("sensed cells", &r.added)?;
                self.region("cleared cells", &r.cleared)?;
            }
            Body::ReportApplied(a) => self.uav("report applied by", a.uav)?,
            Body::FieldUpdate(u) => {
                self.region("added cells", &u.added)?;
                self.region("cleared cells", &u.cleared)?;
                self.list("merged reports", u.merged.len(), 1 << 16)?;
            }
            Body::FieldMap(m) => self.field_map(m)?,
            Body::Clock(c) => {
                if let Some(s) = &c.step {
                    self.list("clock barrier agents", s.barrier.agents.len(), fleet)?;
                    self.list("clock barrier plans", s.barrier.plans.len(), fleet)?;
                    self.list("clock barrier reports", s.barrier.reports.len(), fleet)?;
                    self.list("clock peers", s.peers.len(), fleet)?;
                    s.barrier
                        .agents
                        .iter()
                        .chain(s.barrier.plans.iter().map(|(u, _)| u))
                        .chain(s.barrier.reports.iter().map(|(u, _)| u))
                        .try_for_each(|&u| self.uav("barrier", u))?;
                    for p in &s.peers {
                        self.uav("peer", p.uav)?;
                        self.point("peer position", p.position)?;
                    }
                }
            }
            Body::Coverage(c) => {
                self.list("coverage per UAV", c.per_uav.len(), fleet)?;
                if c.total_cells > cells {
                    return Err(format!(
                        "coverage of {} cells in a grid of {cells}",
                        c.total_cells
                    ));
                }
                if c.free_ground.free_cells > cells {
                    return Err(format!(
                        "{} free cells of ground in a grid of {cells}",
                        c.free_ground.free_cells
                    ));
                }
            }
            Body::MissionStatus(s) => {
                if let Some(summary) = &s.summary {
                    self.list("summary per UAV", summary.per_uav.len(), fleet)?;
                }
            }
            Body::Welcome(w) => {
                self.uav("welcome to", w.uav)?;
                if let Some(j) = &w.joining {
                    self.point("joining position", j.position)?;
                    self.field_map(&j.field)?;
                    self.list("joining reports", j.reports.len(), fleet)?;
                    j.reports
                        .iter()
                        .try_for_each(|&(u, _)| self.uav("joining report of", u))?;
                }
            }
            Body::PlanningRecord(_) | Body::ScenarioText(_) => {}
        }
        Ok(())
    }
}

/// Which epoch a receiver takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EpochRule {
    /// The coordinator's own: only messages of it (and agents' hellos of epoch 0,
    /// sent before they heard the coordinator).
    Own(u64),
    /// An agent's: the epoch of the coordinator's [`crate::msg::Welcome`] that
    /// repeats `nonce` (the agent's hellos carry it) and passes every other check,
    /// then only that one.
    FromWelcome {
        /// The nonce of this agent process's hellos.
        nonce: u64,
    },
}

/// One sender's sequence numbers: the highest seen and which of the [`SEQ_WINDOW`]
/// below it were taken.
#[derive(Clone, Debug)]
struct SeqWindow {
    top: u64,
    seen: [u64; (SEQ_WINDOW / 64) as usize],
}

impl SeqWindow {
    fn new(seq: u64) -> Self {
        let mut w = SeqWindow {
            top: seq,
            seen: [0; (SEQ_WINDOW / 64) as usize],
        };
        w.set(seq);
        w
    }

    fn bit(seq: u64) -> (usize, u64) {
        let i = seq % SEQ_WINDOW;
        ((i / 64) as usize, 1 << (i % 64))
    }

    fn set(&mut self, seq: u64) {
        let (w, b) = Self::bit(seq);
        self.seen[w] |= b;
    }

    fn is_set(&self, seq: u64) -> bool {
        let (w, b) = Self::bit(seq);
        self.seen[w] & b != 0
    }

    fn check(&self, seq: u64) -> Result<(), DropReason> {
        if seq == u64::MAX {
            return Err(DropReason::OutOfWindow);
        }
        if seq > self.top {
            return if seq - self.top > SEQ_MAX_JUMP {
                Err(DropReason::OutOfWindow)
            } else {
                Ok(())
            };
        }
        if self.top - seq >= SEQ_WINDOW {
            Err(DropReason::OutOfWindow)
        } else if self.is_set(seq) {
            Err(DropReason::Repeated)
        } else {
            Ok(())
        }
    }

    /// Takes `seq` (after [`SeqWindow::check`] passed).
    fn take(&mut self, seq: u64) {
        if seq > self.top {
            if seq - self.top >= SEQ_WINDOW {
                self.seen = [0; (SEQ_WINDOW / 64) as usize];
            } else {
                for s in self.top + 1..seq {
                    let (w, b) = Self::bit(s);
                    self.seen[w] &= !b;
                }
            }
            let (w, b) = Self::bit(seq);
            self.seen[w] &= !b;
            self.top = seq;
        }
        self.set(seq);
    }
}

/// Whether `sender` may send messages of `kind`, and the UAV it is, if one.
fn sender_may_send(name: &str, kind: MessageKind) -> Option<Option<UavId>> {
    use MessageKind as K;
    if name == sender::COORDINATOR {
        let ok = matches!(
            kind,
            K::Plan
                | K::FieldUpdate
                | K::FieldMap
                | K::Clock
                | K::Coverage
                | K::MissionStatus
                | K::PlanningRecord
                | K::ScenarioText
                | K::Welcome
        );
        return ok.then_some(None);
    }
    let uav = sender::parse_uav(name)?;
    let ok = matches!(
        kind,
        K::AgentHello | K::Telemetry | K::ObstacleReport | K::ReportApplied | K::PlanningRecord
    );
    ok.then_some(Some(uav))
}

/// The receiving end's checks and counts: one per process, fed every message it
/// takes from the bus.
#[derive(Debug)]
pub struct Guard {
    fleet: FleetId,
    me: String,
    key: Option<FleetKey>,
    bounds: Option<Bounds>,
    epoch: Option<u64>,
    /// The nonce a welcome must repeat (an agent's guard before its welcome).
    nonce: Option<u64>,
    /// What came before the welcome, checked once it has come.
    pending: VecDeque<(String, Vec<u8>)>,
    windows: BTreeMap<String, SeqWindow>,
    drops: Drops,
}

impl Guard {
    /// A guard for process `me` of `fleet`; `bounds` of the mission when known (a
    /// reader without the scenario checks everything else); `key` when the fleet seals
    /// its messages.
    pub fn new(
        fleet: &FleetId,
        me: &str,
        bounds: Option<Bounds>,
        key: Option<FleetKey>,
        rule: EpochRule,
    ) -> Self {
        Guard {
            fleet: fleet.clone(),
            me: me.to_owned(),
            key,
            bounds,
            epoch: match rule {
                EpochRule::Own(e) => Some(e),
                EpochRule::FromWelcome { .. } => None,
            },
            nonce: match rule {
                EpochRule::Own(_) => None,
                EpochRule::FromWelcome { nonce } => Some(nonce),
            },
            pending: VecDeque::new(),
            windows: BTreeMap::new(),
            drops: Drops::new(),
        }
    }

    /// Checks the seal of `key` from now on (`None`: the fleet does not seal).
    pub fn set_key(&mut self, key: Option<FleetKey>) {
        self.key = key;
    }

    /// The mission epoch, once known.
    pub fn epoch(&self) -> Option<u64> {
        self.epoch
    }

    /// What was dropped so far.
    pub fn drops(&self) -> &Drops {
        &self.drops
    }

    /// The message in `payload`, received on `topic`, if it passes every check;
    /// otherwise `None`, and the drop is counted. A process's own messages coming
    /// back (an agent hears its own reports) are `None` and not counted.
    pub fn admit(&mut self, topic: &str, payload: &[u8]) -> Option<Envelope> {
        match self.check(topic, payload) {
            Ok(Some(env)) => Some(env),
            Ok(None) => None,
            Err((reason, detail)) => {
                let n = self.drops.entry(reason).or_insert(0);
                *n += 1;
                if n.is_power_of_two() {
                    tracing::warn!(
                        reason = reason.name(),
                        dropped = *n,
                        "dropped a message on {topic}: {detail}"
                    );
                }
                None
            }
        }
    }

    /// What came before the welcome named the epoch, in arrival order, to be fed to
    /// [`Guard::admit`] again now that it is known (empty until then).
    pub fn take_pending(&mut self) -> Vec<(String, Vec<u8>)> {
        if self.epoch.is_none() {
            return Vec::new();
        }
        self.pending.drain(..).collect()
    }

    /// [`Guard::admit`] without counting: the message, `None` for one of our own or
    /// one kept until the welcome, or why it is dropped. Takes the sequence number
    /// (and, for an agent, the epoch of its welcome) of a message it passes.
    pub fn check(
        &mut self,
        topic: &str,
        payload: &[u8],
    ) -> Result<Option<Envelope>, (DropReason, String)> {
        let bytes = match &self.key {
            Some(key) => key.open(payload).ok_or_else(|| {
                (
                    DropReason::BadTag,
                    "no valid tag of the fleet key".to_string(),
                )
            })?,
            None => payload,
        };
        let decoded = if self.key.is_some() {
            crate::codec::decode_unsealed(bytes)
        } else {
            crate::codec::decode(bytes)
        };
        let env = decoded.map_err(|e| (DropReason::Undecodable, e.to_string()))?;
        let h = &env.header;
        if h.fleet != self.fleet.as_str() {
            return Err((
                DropReason::ForeignFleet,
                format!("the header names fleet {:?}", h.fleet),
            ));
        }
        if h.sender == self.me {
            return Ok(None);
        }
        let kind = env.kind();
        let Some(uav) = sender_may_send(&h.sender, kind) else {
            return Err((
                DropReason::WrongSender,
                format!("{:?} may not send a {kind:?}", h.sender),
            ));
        };
        if let (Some(u), Some(b)) = (uav, &self.bounds)
            && u >= b.uavs
        {
            return Err((
                DropReason::WrongSender,
                format!("{:?} is not in the {}-UAV fleet", h.sender, b.uavs),
            ));
        }
        let expected = env
            .topic()
            .map_err(|e| (DropReason::WrongSender, e.to_string()))?;
        if expected.as_str() != topic {
            return Err((
                DropReason::WrongSender,
                format!(
                    "a {kind:?} from {:?} belongs on {}",
                    h.sender,
                    expected.as_str()
                ),
            ));
        }
        if uav.is_some() && kind != MessageKind::PlanningRecord && expected.uav() != uav {
            return Err((
                DropReason::WrongSender,
                format!("{:?} sent a {kind:?} of another UAV", h.sender),
            ));
        }
        let welcome = match (&env.body, self.nonce) {
            (Body::Welcome(w), Some(n)) => w.nonce == n && h.epoch != 0,
            _ => false,
        };
        let epoch_ok = match (self.epoch, h.epoch) {
            (_, 0) => kind == MessageKind::AgentHello,
            (Some(e), got) => got == e,
            (None, _) if welcome => true,
            // An agent before its welcome: nothing can be checked yet. Kept, and
            // checked once the welcome has named the epoch.
            (None, _) => {
                // The oldest goes: a flood before the welcome must not push out
                // what the coordinator sent last.
                let evicted = (self.pending.len() >= PENDING_MAX)
                    .then(|| self.pending.pop_front())
                    .flatten();
                self.pending.push_back((topic.to_owned(), payload.to_vec()));
                return match evicted {
                    Some((t, _)) => Err((
                        DropReason::Unverified,
                        format!(
                            "more than {PENDING_MAX} messages before the welcome; one on {t} goes unchecked"
                        ),
                    )),
                    None => Ok(None),
                };
            }
        };
        if !epoch_ok {
            return Err((
                DropReason::ForeignEpoch,
                format!(
                    "epoch {:#x} from {:?} (the mission's is {})",
                    h.epoch,
                    h.sender,
                    self.epoch
                        .map_or_else(|| "not known yet".to_string(), |e| format!("{e:#x}"))
                ),
            ));
        }
        if !(h.sim_time_s.is_finite() && h.sim_time_s >= 0.0) {
            return Err((
                DropReason::Invalid,
                format!("sim time {} s in the header", h.sim_time_s),
            ));
        }
        env.body
            .validate()
            .map_err(|e| (DropReason::Invalid, e.to_string()))?;
        if let Some(b) = &self.bounds {
            b.check(&env.body).map_err(|e| (DropReason::Invalid, e))?;
        }
        // A hello of no epoch (its agent has not heard the coordinator yet) admits
        // nothing by itself (the coordinator waits for one naming its epoch), and may
        // be a recorded one replayed: it takes no sequence number, or a replayed log
        // would hold the live agent's numbers taken.
        if h.epoch == 0 {
            return Ok(Some(env));
        }
        match self.windows.get_mut(&h.sender) {
            Some(w) => {
                w.check(h.seq).map_err(|r| {
                    (
                        r,
                        format!(
                            "sequence number {} from {:?} (highest {})",
                            h.seq, h.sender, w.top
                        ),
                    )
                })?;
                w.take(h.seq);
            }
            None => {
                if h.seq == u64::MAX {
                    return Err((
                        DropReason::OutOfWindow,
                        format!("sequence number u64::MAX from {:?}", h.sender),
                    ));
                }
                self.windows.insert(h.sender.clone(), SeqWindow::new(h.seq));
            }
        }
        if self.epoch.is_none() && welcome {
            tracing::info!(
                epoch = format!("{:#x}", h.epoch),
                pending = self.pending.len(),
                "mission epoch taken from the coordinator's welcome"
            );
            self.epoch = Some(h.epoch);
        }
        Ok(Some(env))
    }

    /// The highest sequence number taken from `sender`, if any.
    pub fn highest_seq(&self, sender: &str) -> Option<u64> {
        self.windows.get(sender).map(|w| w.top)
    }

    /// Forgets a sender's sequence numbers (a restarted process starts again at 0).
    pub fn forget_sender(&mut self, name: &str) {
        self.windows.remove(name);
    }
}

#[cfg(test)]
mod tests;
