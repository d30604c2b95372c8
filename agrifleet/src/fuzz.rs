//! `agrifleet bench fuzz`: every message handler of the coordinator and the agent fed
//! generated and mutated messages through the checks the real processes use (issue
//! 14), not only the codec.
//!
//! The world is the shipped orchard in flight: a [`Mission`] started with every agent
//! admitted (the real EGA plan) behind the coordinator's [`Guard`], and the
//! [`AgentNode`] of uav 0, which has taken its plan and flown its first tick. Messages
//! come from a seeded generator in four classes ([`Class`]): structurally valid
//! envelopes with random contents (they pass the guard and reach the handlers), the
//! same with one header field wrong, byte-level mutations of encoded valid ones, and
//! random bytes. Each goes to both receive paths as the bus would hand it over: the
//! coordinator's guard then [`Mission::handle`], and [`AgentNode::accept`]. Every
//! [`STEP_EVERY`] messages the handlers that act on what was received run: the node's
//! early reports, repeated clocks and next tick, the mission's tick (merging reports,
//! replanning). A mission that ends is finished and the world set up again.
//!
//! Every call is caught ([`std::panic::catch_unwind`]) and timed; a call longer than
//! the hang limit counts as a hang. The handlers' log lines are muted during the run:
//! a million messages would flood stderr, and formatting them would be timed too.

use anyhow::{Context, Result, anyhow};
use clap::Args;
use coordinator::mission::{Inline, Input, Mission, MissionError, Stage};
use drone_agent::node::AgentNode;
use drone_agent::run::AgentRunConfig;
use protocol::guard::{Bounds, DropReason, Drops, EpochRule, Guard, SEQ_MAX_JUMP, SEQ_WINDOW};
use protocol::msg::{
    AgentHello, Barrier, Body, Clock, Coverage, Envelope, FieldMap, FieldUpdate, FlightState,
    FreeGround, Header, MessageKind, MessageRef, MissionPhase, MissionStatus, MissionSummary,
    ObstacleMotion, ObstacleReport, PROTOCOL_VERSION, PeerFix, Plan, PlanReason, PlanningRecord,
    Point, Region, ReportApplied, RowSpan, ScenarioText, Step, StepDone, Telemetry, UavCoverage,
    UavId, UavSummary, Welcome,
};
use protocol::topic::{self, FleetId, sender};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The scenario the fuzz flies.
const SCENARIO: &str = "02_small_orchard";

/// Messages between two steps of the handlers that act on what was received.
pub const STEP_EVERY: u64 = 32;

/// Steps a mission's tick may wait for its telemetry before its stragglers are
/// dropped, as the coordinator's timeout does.
const TICK_PATIENCE: u32 = 64;

/// Panics kept in the report with their message (all are counted).
const PANICS_KEPT: usize = 20;

/// `agrifleet bench fuzz`.
#[derive(Debug, Args)]
pub struct FuzzArgs {
    /// Messages to generate.
    #[arg(long, default_value_t = 1_000_000)]
    pub messages: u64,
    /// Seed of the generator.
    #[arg(long, default_value_t = 14)]
    pub seed: u64,
    /// A single handling call longer than this is a hang, milliseconds.
    #[arg(long, default_value_t = 1000)]
    pub hang_ms: u64,
    /// Output.
    #[command(flatten)]
    pub output: crate::bench::OutputArgs,
}

/// How a message was made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// Right fleet, epoch, sender, topic and a fresh sequence number; random contents.
    Valid,
    /// A valid message with one of fleet, sender, epoch or sequence number wrong.
    WrongHeader,
    /// Bytes of a valid message flipped, cut, inserted, duplicated, or a length prefix
    /// corrupted.
    Mutated,
    /// Random bytes (half of them behind the codec's magic and version).
    RandomBytes,
}

impl Class {
    const ALL: [Class; 4] = [
        Class::Valid,
        Class::WrongHeader,
        Class::Mutated,
        Class::RandomBytes,
    ];

    fn name(self) -> &'static str {
        match self {
            Class::Valid => "valid",
            Class::WrongHeader => "wrong_header",
            Class::Mutated => "mutated",
            Class::RandomBytes => "random_bytes",
        }
    }
}

/// What one receiving side made of the messages.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Side {
    /// Passed the guard and handed to the handler, per class.
    pub admitted: BTreeMap<&'static str, u64>,
    /// Passed the guard, per message type.
    pub admitted_kinds: BTreeMap<&'static str, u64>,
    /// Its own messages coming back (neither admitted nor dropped).
    pub own: u64,
    /// Dropped by the guard, by reason.
    pub dropped: Drops,
}

impl Side {
    fn admitted(&self, class: Class) -> u64 {
        self.admitted.get(class.name()).copied().unwrap_or(0)
    }
}

/// A caught panic.
#[derive(Clone, Debug, Serialize)]
pub struct PanicRecord {
    /// Index of the message in the run (the seed and this index reproduce it).
    pub index: u64,
    /// The call that panicked.
    pub call: String,
    /// The panic's message.
    pub message: String,
    /// The message's bytes, hex, at most the first 256.
    pub bytes_hex: String,
}

/// Handling times of every call, microseconds.
#[derive(Clone, Debug, Serialize)]
pub struct Timing {
    /// Calls timed.
    pub count: usize,
    /// Median.
    pub median_us: f64,
    /// 99th percentile (nearest rank).
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
    /// The slowest call and what it handled.
    pub slowest: String,
}

/// What a fuzz run found.
#[derive(Clone, Debug, Serialize)]
pub struct FuzzReport {
    /// The scenario flown.
    pub scenario: &'static str,
    /// Messages generated.
    pub messages: u64,
    /// The generator's seed.
    pub seed: u64,
    /// Messages generated per class.
    pub generated: BTreeMap<&'static str, u64>,
    /// The coordinator's side.
    pub coordinator: Side,
    /// The agent's side (uav 0).
    pub agent: Side,
    /// Calls of the handlers acting on what was received, by name.
    pub steps: BTreeMap<&'static str, u64>,
    /// Of those, calls that returned an error (not a panic), by name.
    pub step_errors: BTreeMap<&'static str, u64>,
    /// Missions set up (one more each time one ended).
    pub missions: u64,
    /// Panics caught.
    pub panics: u64,
    /// The first panics, with the message that caused them.
    pub panic_records: Vec<PanicRecord>,
    /// Calls over the hang limit.
    pub hangs: u64,
    /// The hang limit, milliseconds.
    pub hang_limit_ms: u64,
    /// Handling time of every call (receive and step).
    pub timing: Timing,
    /// Wall time of the run, seconds.
    pub wall_s: f64,
}

/// Runs `agrifleet bench fuzz`.
pub fn run(args: &FuzzArgs) -> Result<ExitCode> {
    let hang = Duration::from_millis(args.hang_ms);
    let report =
        tracing::subscriber::with_default(tracing::subscriber::NoSubscriber::default(), || {
            fuzz(args.messages, args.seed, hang)
        })?;
    let table = table(&report);
    let value = serde_json::to_value(&report)?;
    crate::bench::emit(&args.output, &table, value)?;
    Ok(if report.panics == 0 && report.hangs == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn table(r: &FuzzReport) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "{} messages (seed {}) to the coordinator and uav-0 of {} in flight, {} mission(s), {:.1} s",
        r.messages, r.seed, r.scenario, r.missions, r.wall_s
    );
    let _ = writeln!(
        t,
        "\n| class | generated | admitted: coordinator | admitted: agent |"
    );
    let _ = writeln!(t, "|---|---|---|---|");
    for c in Class::ALL {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} |",
            c.name(),
            r.generated.get(c.name()).copied().unwrap_or(0),
            r.coordinator.admitted(c),
            r.agent.admitted(c)
        );
    }
    for (name, s) in [("coordinator", &r.coordinator), ("agent", &r.agent)] {
        let kinds: Vec<String> = s
            .admitted_kinds
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect();
        let _ = writeln!(t, "\n{name}: admitted {}", kinds.join(", "));
        let _ = writeln!(
            t,
            "{name}: own messages {}, dropped {} ({})",
            s.own,
            protocol::guard::total(&s.dropped),
            protocol::guard::describe(&s.dropped)
        );
    }
    let steps: Vec<String> = r
        .steps
        .iter()
        .map(|(k, n)| {
            let e = r.step_errors.get(k).copied().unwrap_or(0);
            format!("{k} {n} ({e} errors)")
        })
        .collect();
    let _ = writeln!(t, "\nsteps: {}", steps.join(", "));
    let _ = writeln!(
        t,
        "\npanics {}, hangs {} (calls over {} ms)",
        r.panics, r.hangs, r.hang_limit_ms
    );
    for p in &r.panic_records {
        let _ = writeln!(
            t,
            "  panic at message {} in {}: {} (bytes {})",
            p.index, p.call, p.message, p.bytes_hex
        );
    }
    let tm = &r.timing;
    let _ = writeln!(
        t,
        "handling time over {} calls: median {:.1} us, p99 {:.1} us, max {:.1} us ({})",
        tm.count, tm.median_us, tm.p99_us, tm.max_us, tm.slowest
    );
    t
}

/// A message on its way: its topic, its bytes, and what it is for the report.
struct Delivery {
    topic: String,
    bytes: Vec<u8>,
    class: Class,
    kind: MessageKind,
}

/// Counts, timings and panics of a run.
struct Record {
    hang: Duration,
    times_ns: Vec<u64>,
    slowest: (u64, String),
    hangs: u64,
    panics: u64,
    panic_records: Vec<PanicRecord>,
    coordinator: Side,
    agent: Side,
    steps: BTreeMap<&'static str, u64>,
    step_errors: BTreeMap<&'static str, u64>,
}

impl Record {
    /// Runs `f`, timed and caught; `what` names it for the report, `bytes` is the
    /// message it handles (if one). `None` when it panicked.
    fn call<T>(
        &mut self,
        index: u64,
        what: impl Fn() -> String,
        bytes: &[u8],
        f: impl FnOnce() -> T,
    ) -> Option<T> {
        let t = Instant::now();
        let r = catch_unwind(AssertUnwindSafe(f));
        let took = t.elapsed();
        let ns = u64::try_from(took.as_nanos()).unwrap_or(u64::MAX);
        self.times_ns.push(ns);
        if ns > self.slowest.0 {
            self.slowest = (ns, what());
        }
        if took > self.hang {
            self.hangs += 1;
        }
        match r {
            Ok(v) => Some(v),
            Err(payload) => {
                self.panics += 1;
                if self.panic_records.len() < PANICS_KEPT {
                    let message = payload
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default();
                    self.panic_records.push(PanicRecord {
                        index,
                        call: what(),
                        message,
                        bytes_hex: bytes.iter().take(256).map(|b| format!("{b:02x}")).collect(),
                    });
                }
                None
            }
        }
    }

    /// Runs the step `name`, timed and caught, counting its calls and errors.
    fn step<E>(&mut self, index: u64, name: &'static str, f: impl FnOnce() -> Result<(), E>) {
        *self.steps.entry(name).or_insert(0) += 1;
        if let Some(Err(_)) = self.call(index, || name.to_string(), &[], f) {
            *self.step_errors.entry(name).or_insert(0) += 1;
        }
    }
}

/// The fleet under test: the mission behind its guard, uav 0's node, and the sequence
/// numbers of every sender the generator speaks for.
struct World {
    fleet: FleetId,
    epoch: u64,
    bounds: Bounds,
    mission: Mission,
    guard: Guard,
    node: AgentNode,
    /// Next sequence number per sender.
    seqs: BTreeMap<String, u64>,
    /// Per sender, a sequence number both receivers took (or saw as their own).
    taken: BTreeMap<String, u64>,
    /// Steps the open tick has waited.
    waited: u32,
}

impl World {
    /// The orchard in flight: every agent admitted, the mission started, uav 0's node
    /// holding its plan and through its first tick.
    fn new(scenario: &scenarios::Scenario, epoch: u64) -> Result<Self> {
        let fleet = FleetId::new("fuzz")?;
        let field = scenario.field();
        let bounds = Bounds {
            width: field.width_cells,
            height: field.height_cells,
            cell_size_m: field.cell_size_m,
            uavs: scenario.fleet().count as u32,
        };
        let step_s = coordinator::run::default_step_s(scenario);
        let mission = Mission::new(scenario.clone(), step_s, f64::INFINITY)?;
        let guard = Guard::new(
            &fleet,
            sender::COORDINATOR,
            Some(bounds),
            None,
            EpochRule::Own(epoch),
        );
        let sub_step_s = AgentRunConfig::new(scenario.clone(), 0, fleet.clone()).sub_step_s;
        let node = AgentNode::new(scenario, 0, &fleet, sub_step_s)?;
        let mut w = World {
            fleet,
            epoch,
            bounds,
            mission,
            guard,
            node,
            seqs: BTreeMap::new(),
            taken: BTreeMap::new(),
            waited: 0,
        };
        let mut hellos = Vec::new();
        w.node.hello(&mut hellos, 0, "fuzz".into())?;
        for u in 1..bounds.uavs {
            let hello = AgentHello {
                uav: u,
                pid: u,
                host: "fuzz".into(),
                software_version: env!("CARGO_PKG_VERSION").into(),
                position: None,
                nonce: u64::from(u),
            };
            hellos.push(w.envelope(&sender::uav(u), 0, 0.0, hello.into()));
        }
        w.hand_to_mission(&hellos)?;
        // The coordinator welcomes uav-0's hello: its node takes the epoch from it.
        let welcome = Welcome::to(0, w.node.nonce());
        w.hand_to_node(vec![(0.0, welcome.into())])?;
        // The node hears its peers' hellos too: each sender's window opens on a
        // message of the fleet, not on the fuzz's first.
        for env in &hellos[1..] {
            w.node
                .accept(env.topic()?.as_str(), &protocol::codec::encode(env)?);
        }
        if !w.mission.all_joined() {
            return Err(anyhow!("the fleet did not join: {:?}", w.mission.missing()));
        }
        let mut out = Vec::new();
        w.mission.start(&mut out, &Inline)?;
        w.hand_to_node(out)?;
        let (t0, clock) = w
            .mission
            .begin_tick()?
            .ok_or_else(|| anyhow!("the mission released no first tick"))?;
        w.hand_to_node(vec![(t0, Body::Clock(clock))])?;
        if let Some(missing) = w.node.barrier_missing() {
            return Err(anyhow!("uav-0 cannot fly its first tick: {missing}"));
        }
        let mut flown = Vec::new();
        w.node.fly_tick(&mut flown)?;
        w.hand_to_mission(&flown)?;
        // The generator speaks for uav-0 from here, after what its node sent.
        w.seqs.insert(sender::uav(0), w.node.published());
        Ok(w)
    }

    fn envelope(&mut self, from: &str, epoch: u64, sim_s: f64, body: Body) -> Envelope {
        let seq = self.next_seq(from);
        Envelope {
            header: Header {
                protocol_version: PROTOCOL_VERSION,
                fleet: self.fleet.as_str().to_owned(),
                sender: from.to_owned(),
                epoch,
                seq,
                sim_time_s: sim_s,
                wall_time_ns: 0,
            },
            body,
        }
    }

    fn next_seq(&mut self, from: &str) -> u64 {
        let s = self.seqs.entry(from.to_owned()).or_insert(0);
        let seq = *s;
        *s += 1;
        seq
    }

    /// Honest messages of agents to the coordinator, through its guard.
    fn hand_to_mission(&mut self, sent: &[Envelope]) -> Result<()> {
        for env in sent {
            let topic = env.topic()?;
            let bytes = protocol::codec::encode(env)?;
            if let Some(input) = self
                .guard
                .admit(topic.as_str(), &bytes)
                .and_then(Input::from_envelope)
            {
                self.mission.handle(input);
            }
        }
        Ok(())
    }

    /// The mission's outputs, stamped as the coordinator's, to uav 0's node.
    fn hand_to_node(&mut self, out: Vec<(f64, Body)>) -> Result<()> {
        for (sim_s, body) in out {
            let env = self.envelope(sender::COORDINATOR, self.epoch, sim_s, body);
            let bytes = protocol::codec::encode(&env)?;
            self.node.accept(env.topic()?.as_str(), &bytes);
        }
        Ok(())
    }

    /// What the generator needs to aim at live state.
    fn ctx(&self) -> Ctx {
        let p = self.mission.progress();
        Ctx {
            uavs: self.bounds.uavs,
            width: self.bounds.width,
            height: self.bounds.height,
            cell_m: self.bounds.cell_size_m,
            epoch: self.epoch,
            mission_tick: p.tick,
            node_tick: self.node.next_step().map_or(p.tick, |(_, s)| s.tick),
            sim_s: p.sim_s,
        }
    }

    /// Hands `m` to the coordinator's guard then its mission, and to uav 0's node.
    fn deliver(&mut self, rec: &mut Record, index: u64, m: &Delivery) {
        let kind = m.kind.name();
        let before = protocol::guard::total(self.guard.drops());
        let mission = &mut self.mission;
        let guard = &mut self.guard;
        let admitted = rec.call(
            index,
            || format!("coordinator: {:?} {kind}", m.class),
            &m.bytes,
            || {
                let env = guard.admit(&m.topic, &m.bytes)?;
                let kind = env.kind();
                if let Some(input) = Input::from_envelope(env) {
                    mission.handle(input);
                }
                Some(kind)
            },
        );
        let dropped = protocol::guard::total(self.guard.drops()) > before;
        let c_own = admitted == Some(None) && !dropped;
        if c_own {
            rec.coordinator.own += 1;
        }
        let c_kind = admitted.flatten().filter(|_| !dropped);
        let c_taken = c_own || tally(&mut rec.coordinator, m.class, c_kind, dropped);

        let before = protocol::guard::total(self.node.dropped());
        let node = &mut self.node;
        let ok = rec.call(
            index,
            || format!("agent: {:?} {kind}", m.class),
            &m.bytes,
            || node.accept(&m.topic, &m.bytes),
        );
        let dropped = protocol::guard::total(self.node.dropped()) > before;
        // accept says nothing: what was not dropped was taken, or was its own.
        let header = protocol::codec::decode_header(&m.bytes).ok();
        let own = header
            .as_ref()
            .is_some_and(|h| h.sender == sender::uav(self.node.uav()));
        let a_kind = (ok.is_some() && !dropped && !own)
            .then(|| protocol::codec::decode(&m.bytes).ok().map(|e| e.kind()))
            .flatten();
        if own && !dropped {
            rec.agent.own += 1;
        }
        let a_taken = own || tally(&mut rec.agent, m.class, a_kind, dropped);
        let Some(h) = header else { return };
        // A hello of no epoch takes no sequence number (`protocol::guard`).
        if m.class == Class::Valid && c_taken && a_taken && h.epoch != 0 {
            self.taken.insert(h.sender.clone(), h.seq);
        }
        // A mutated sequence number that was taken moved the sender's window ahead:
        // the generator goes on above it, or every later message of that sender would
        // fall behind the window and reach no handler.
        if c_kind.is_some() || a_kind.is_some() {
            let next = self.seqs.entry(h.sender).or_insert(0);
            *next = (*next).max(h.seq.saturating_add(1));
        }
    }

    /// Steps what acts on received messages: the node's early reports, repeated
    /// clocks and ready tick; the mission's tick. Sets the world up again once the
    /// mission has ended.
    fn step(&mut self, rec: &mut Record, index: u64, scenario: &scenarios::Scenario) -> Result<()> {
        let mut sink: Vec<Envelope> = Vec::new();
        let node = &mut self.node;
        rec.step(index, "agent.apply_early", || node.apply_early(&mut sink));
        rec.step(index, "agent.answer_repeats", || {
            node.answer_repeats(&mut sink).map(|_| ())
        });
        if node.next_step().is_some() && node.barrier_missing().is_none() {
            rec.step(index, "agent.fly_tick", || node.fly_tick(&mut sink));
        }
        let mut out = Vec::new();
        match self.mission.stage() {
            Stage::Between => {
                let mission = &mut self.mission;
                let mut released = None;
                rec.step(index, "mission.begin_tick", || {
                    mission.begin_tick().map(|c| released = c)
                });
                self.waited = 0;
                if let Some((t0, clock)) = released {
                    out.push((t0, Body::Clock(clock)));
                }
            }
            Stage::InTick => {
                self.waited += 1;
                let mission = &mut self.mission;
                if !mission.tick_complete() && self.waited.is_multiple_of(8) {
                    rec.step(index, "mission.repeat_for_stragglers", || {
                        mission.repeat_for_stragglers(&mut out)
                    });
                }
                if !mission.tick_complete() && self.waited >= TICK_PATIENCE {
                    rec.step(index, "mission.drop_stragglers", || {
                        mission.drop_stragglers();
                        Ok::<(), MissionError>(())
                    });
                }
                if mission.tick_complete() {
                    rec.step(index, "mission.end_tick", || {
                        mission.end_tick(&mut out, &Inline)
                    });
                }
            }
            _ => {}
        }
        if !out.is_empty() {
            rec.step(index, "agent.accept(the mission's output)", || {
                self.hand_to_node(out)
            });
        }
        if self.mission.is_over() {
            let mission = &mut self.mission;
            let mut out = Vec::new();
            let dropped = self.guard.drops().clone();
            rec.step(index, "mission.finish", || {
                mission.finish(&mut out, 0, 0.0, dropped)
            });
            self.renew(rec, scenario)?;
        }
        Ok(())
    }

    /// A fresh world of the next epoch; the counts of the guards so far are kept.
    fn renew(&mut self, rec: &mut Record, scenario: &scenarios::Scenario) -> Result<()> {
        add_drops(&mut rec.coordinator.dropped, self.guard.drops());
        add_drops(&mut rec.agent.dropped, self.node.dropped());
        *self = World::new(scenario, self.epoch.wrapping_add(1).max(1))?;
        Ok(())
    }
}

fn add_drops(into: &mut Drops, from: &Drops) {
    for (r, n) in from {
        *into.entry(*r).or_insert(0) += n;
    }
}

/// Counts what one side did with a message: admitted (of `kind`), dropped, or its
/// own. Returns whether it was admitted.
fn tally(side: &mut Side, class: Class, kind: Option<MessageKind>, dropped: bool) -> bool {
    match kind {
        Some(k) if !dropped => {
            *side.admitted.entry(class.name()).or_insert(0) += 1;
            *side.admitted_kinds.entry(k.name()).or_insert(0) += 1;
            true
        }
        _ => false,
    }
}

/// Generates `messages` messages from `seed` and feeds them to the orchard in flight.
pub fn fuzz(messages: u64, seed: u64, hang: Duration) -> Result<FuzzReport> {
    let started = Instant::now();
    let scenario = scenarios::find_shipped(SCENARIO)
        .ok_or_else(|| anyhow!("no shipped scenario {SCENARIO}"))?
        .load()
        .context("the fuzz scenario")?;
    let mut world = World::new(&scenario, 0x0f0f_1414)?;
    let mut missions = 1;
    let mut rec = Record {
        hang,
        times_ns: Vec::with_capacity(messages as usize * 2 + 16),
        slowest: (0, String::new()),
        hangs: 0,
        panics: 0,
        panic_records: Vec::new(),
        coordinator: Side::default(),
        agent: Side::default(),
        steps: BTreeMap::new(),
        step_errors: BTreeMap::new(),
    };
    let mut gen_ = Gen {
        rng: ChaCha8Rng::seed_from_u64(seed),
    };
    let mut generated: BTreeMap<&'static str, u64> = BTreeMap::new();
    for index in 0..messages {
        let m = gen_.message(&mut world)?;
        *generated.entry(m.class.name()).or_insert(0) += 1;
        let panics = rec.panics;
        world.deliver(&mut rec, index, &m);
        if (index + 1).is_multiple_of(STEP_EVERY) {
            let epoch = world.epoch;
            world.step(&mut rec, index, &scenario)?;
            if world.epoch != epoch {
                missions += 1;
            }
        }
        // State a panic left half-changed is no fleet's: start again.
        if rec.panics != panics {
            world.renew(&mut rec, &scenario)?;
            missions += 1;
        }
    }
    add_drops(&mut rec.coordinator.dropped, world.guard.drops());
    add_drops(&mut rec.agent.dropped, world.node.dropped());
    let timing = timing(&mut rec.times_ns, &rec.slowest.1);
    Ok(FuzzReport {
        scenario: SCENARIO,
        messages,
        seed,
        generated,
        coordinator: rec.coordinator,
        agent: rec.agent,
        steps: rec.steps,
        step_errors: rec.step_errors,
        missions,
        panics: rec.panics,
        panic_records: rec.panic_records,
        hangs: rec.hangs,
        hang_limit_ms: u64::try_from(hang.as_millis()).unwrap_or(u64::MAX),
        timing,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

fn timing(ns: &mut [u64], slowest: &str) -> Timing {
    ns.sort_unstable();
    let us = |i: usize| ns.get(i).map_or(0.0, |&v| v as f64 / 1000.0);
    let rank = |q: f64| ((q * ns.len() as f64).ceil() as usize).clamp(1, ns.len().max(1)) - 1;
    Timing {
        count: ns.len(),
        median_us: us(rank(0.5)),
        p99_us: us(rank(0.99)),
        max_us: us(ns.len().saturating_sub(1)),
        slowest: slowest.to_string(),
    }
}

/// Live state the generator aims at (ticks near the open ones, ids in the fleet).
struct Ctx {
    uavs: u32,
    width: u32,
    height: u32,
    cell_m: f64,
    epoch: u64,
    mission_tick: u64,
    node_tick: u64,
    sim_s: f64,
}

/// Message types by weight: the ones with the most handling behind them more often.
const KINDS: [(MessageKind, u32); 13] = [
    (MessageKind::AgentHello, 1),
    (MessageKind::Plan, 2),
    (MessageKind::Telemetry, 4),
    (MessageKind::ObstacleReport, 3),
    (MessageKind::ReportApplied, 1),
    (MessageKind::FieldUpdate, 2),
    (MessageKind::FieldMap, 1),
    (MessageKind::Clock, 3),
    (MessageKind::Coverage, 1),
    (MessageKind::MissionStatus, 1),
    (MessageKind::PlanningRecord, 1),
    (MessageKind::ScenarioText, 1),
    (MessageKind::Welcome, 1),
];

/// The seeded message generator.
struct Gen {
    rng: ChaCha8Rng,
}

impl Gen {
    /// The next message, of a class drawn 40 / 15 / 30 / 15 %.
    fn message(&mut self, w: &mut World) -> Result<Delivery> {
        let c = w.ctx();
        let roll = self.rng.random_range(0..100u32);
        let class = match roll {
            0..40 => Class::Valid,
            40..55 => Class::WrongHeader,
            55..85 => Class::Mutated,
            _ => Class::RandomBytes,
        };
        if class == Class::RandomBytes {
            return Ok(self.random_bytes(&c, &w.fleet));
        }
        // A body past the codec's limit cannot be sent: draw another.
        let (mut env, mut bytes) = loop {
            let env = self.valid(w, &c);
            match protocol::codec::encode(&env) {
                Ok(bytes) => break (env, bytes),
                Err(protocol::Error::TooLarge { .. }) => continue,
                Err(e) => return Err(e.into()),
            }
        };
        let topic = env.topic()?.as_str().to_owned();
        let kind = env.kind();
        if class == Class::WrongHeader {
            self.break_header(&mut env, w, &c);
            bytes = protocol::codec::encode(&env)?;
        }
        if class == Class::Mutated {
            self.mutate(&mut bytes);
        }
        Ok(Delivery {
            topic,
            bytes,
            class,
            kind,
        })
    }

    /// A valid envelope of a random type from its rightful sender.
    fn valid(&mut self, w: &mut World, c: &Ctx) -> Envelope {
        let total: u32 = KINDS.iter().map(|(_, n)| n).sum();
        let mut roll = self.rng.random_range(0..total);
        let mut kind = MessageKind::Clock;
        for (k, n) in KINDS {
            if roll < n {
                kind = k;
                break;
            }
            roll -= n;
        }
        let wild = self.rng.random_bool(0.15);
        let body = self.body(kind, c, wild);
        let from = match &body {
            Body::AgentHello(h) => sender::uav(h.uav),
            Body::Telemetry(t) => sender::uav(t.uav),
            Body::ObstacleReport(r) => sender::uav(r.reporter),
            Body::ReportApplied(a) => sender::uav(a.uav),
            Body::PlanningRecord(_) if self.rng.random_bool(0.5) => {
                sender::uav(self.rng.random_range(0..c.uavs))
            }
            _ => sender::COORDINATOR.to_string(),
        };
        let epoch = if kind == MessageKind::AgentHello && self.rng.random_bool(0.5) {
            0
        } else {
            c.epoch
        };
        let sim_s = if wild {
            self.any_f64().abs()
        } else {
            c.sim_s + self.rng.random_range(0.0..2.0)
        };
        let sim_s = if sim_s.is_finite() { sim_s } else { 1e300 };
        w.envelope(&from, epoch, sim_s, body)
    }

    /// One of fleet, sender, epoch or sequence number made wrong.
    fn break_header(&mut self, env: &mut Envelope, w: &World, c: &Ctx) {
        let h = &mut env.header;
        match self.rng.random_range(0..4u32) {
            0 => h.fleet = ["other", "fuzz2", "f"][self.rng.random_range(0..3usize)].into(),
            1 => {
                let uav_kind = sender::parse_uav(&h.sender).is_some();
                h.sender = match self.rng.random_range(0..4u32) {
                    0 => sender::uav(c.uavs + self.rng.random_range(0..1000)),
                    1 => sender::RECORDER.into(),
                    2 if uav_kind => sender::COORDINATOR.into(),
                    2 => sender::uav(self.rng.random_range(0..c.uavs)),
                    _ => {
                        // Another UAV than the one the body names.
                        let me = sender::parse_uav(&h.sender);
                        let other = self.rng.random_range(0..c.uavs);
                        if uav_kind
                            && me != Some(other)
                            && env.body.kind() != MessageKind::PlanningRecord
                        {
                            sender::uav(other)
                        } else {
                            sender::REPLAY.into()
                        }
                    }
                };
            }
            2 => {
                h.epoch = loop {
                    let e = if self.rng.random_bool(0.3) {
                        0
                    } else {
                        self.rng.random::<u64>()
                    };
                    let allowed =
                        e == c.epoch || (e == 0 && env.body.kind() == MessageKind::AgentHello);
                    if !allowed {
                        break e;
                    }
                };
            }
            _ => {
                // A hello of no epoch takes no sequence number, so none is wrong for
                // it: give it the mission's, whose numbers count.
                if h.epoch == 0 {
                    h.epoch = c.epoch;
                }
                // Past the highest number handed out, behind one both receivers
                // took, or one they took: wrong for both, whatever they dropped.
                let top = w.seqs.get(&h.sender).copied().unwrap_or(0);
                let taken = w.taken.get(&h.sender).copied();
                h.seq = match (self.rng.random_range(0..4u32), taken) {
                    (0, _) | (_, None) => u64::MAX,
                    (1, _) => top + SEQ_MAX_JUMP + 1 + self.rng.random_range(0..1u64 << 40),
                    (2, Some(t)) if t >= SEQ_WINDOW => {
                        t - SEQ_WINDOW - self.rng.random_range(0..=t - SEQ_WINDOW)
                    }
                    (_, Some(t)) => t,
                };
            }
        }
    }

    /// Flips, cuts, inserts, duplicates or corrupts a length prefix, one to three
    /// times; mostly after the magic and version so the decoder gets going.
    fn mutate(&mut self, b: &mut Vec<u8>) {
        for _ in 0..self.rng.random_range(1..=3u32) {
            let len = b.len();
            let at = |rng: &mut ChaCha8Rng| {
                if len > 3 && rng.random_bool(0.9) {
                    rng.random_range(3..len)
                } else {
                    rng.random_range(0..len.max(1))
                }
            };
            match self.rng.random_range(0..5u32) {
                0 if len > 0 => {
                    for _ in 0..self.rng.random_range(1..=8u32) {
                        let i = at(&mut self.rng);
                        b[i] ^= 1 << self.rng.random_range(0..8u32);
                    }
                }
                1 => b.truncate(self.rng.random_range(0..=len)),
                2 => {
                    let i = at(&mut self.rng).min(len);
                    let n = self.rng.random_range(1..=16usize);
                    let mut extra = vec![0u8; n];
                    self.rng.fill(&mut extra[..]);
                    b.splice(i..i, extra);
                }
                3 if len > 0 => {
                    let a = at(&mut self.rng);
                    let e = (a + self.rng.random_range(1..=4096usize)).min(len);
                    let copy = b[a..e].to_vec();
                    let i = at(&mut self.rng).min(b.len());
                    b.splice(i..i, copy);
                }
                _ if len > 3 => {
                    // bincode varints: 251, 252, 253, 254 announce u16, u32, u64, u128.
                    let i = at(&mut self.rng);
                    let prefix: Vec<u8> = match self.rng.random_range(0..5u32) {
                        0 => vec![250],
                        1 => [vec![251], u16::MAX.to_le_bytes().to_vec()].concat(),
                        2 => [vec![252], u32::MAX.to_le_bytes().to_vec()].concat(),
                        3 => [vec![253], (u64::MAX - 7).to_le_bytes().to_vec()].concat(),
                        _ => [vec![254], u128::MAX.to_le_bytes().to_vec()].concat(),
                    };
                    let e = (i + if self.rng.random_bool(0.5) {
                        prefix.len()
                    } else {
                        1
                    })
                    .min(len);
                    b.splice(i..e, prefix);
                }
                _ => {}
            }
        }
        b.truncate(protocol::codec::MAX_MESSAGE_BYTES + 1);
    }

    /// Random bytes on a topic of the fleet.
    fn random_bytes(&mut self, c: &Ctx, fleet: &FleetId) -> Delivery {
        let n = if self.rng.random_bool(0.05) {
            self.rng.random_range(0..4096usize)
        } else {
            self.rng.random_range(0..64usize)
        };
        let mut bytes = vec![0u8; n];
        self.rng.fill(&mut bytes[..]);
        if self.rng.random_bool(0.5) {
            let mut head = protocol::codec::MAGIC.to_vec();
            head.push(PROTOCOL_VERSION as u8);
            bytes.splice(0..0, head);
        }
        let u = self.rng.random_range(0..c.uavs);
        let (kind, topic) = match self.rng.random_range(0..6u32) {
            0 => (MessageKind::Clock, topic::clock(fleet)),
            1 => (MessageKind::Plan, topic::plan(fleet, u)),
            2 => (MessageKind::Telemetry, topic::telemetry(fleet, u)),
            3 => (MessageKind::ObstacleReport, topic::obstacles(fleet, u)),
            4 => (MessageKind::FieldUpdate, topic::field_update(fleet)),
            _ => (MessageKind::AgentHello, topic::hello(fleet, u)),
        };
        Delivery {
            topic: topic.as_str().to_owned(),
            bytes,
            class: Class::RandomBytes,
            kind,
        }
    }

    fn body(&mut self, kind: MessageKind, c: &Ctx, wild: bool) -> Body {
        match kind {
            MessageKind::AgentHello => AgentHello {
                uav: self.uav(c, wild),
                pid: self.rng.random(),
                host: self.text(wild),
                software_version: self.text(wild),
                position: self.rng.random_bool(0.7).then(|| self.point(c, wild)),
                nonce: self.rng.random(),
            }
            .into(),
            MessageKind::Plan => {
                let route = self.route(c, wild);
                let critical_nodes = self.indices(route.len(), wild);
                Plan {
                    plan_version: self.version(wild),
                    uav: self.uav(c, wild),
                    field_version: self.version(wild),
                    reason: [
                        PlanReason::Initial,
                        PlanReason::FieldChanged,
                        PlanReason::Repartition,
                        PlanReason::Requested,
                    ][self.rng.random_range(0..4usize)],
                    route,
                    critical_nodes,
                    region: self.region(c, wild),
                    length_m: self.any_f64(),
                    energy_j: self.any_f64(),
                }
                .into()
            }
            MessageKind::Telemetry => self.telemetry(c, wild).into(),
            MessageKind::ObstacleReport => ObstacleReport {
                reporter: self.uav(c, wild),
                added: self.region(c, wild),
                cleared: self.region(c, wild),
                sensed_sim_s: self.any_f64(),
                motion: if self.rng.random_bool(0.5) {
                    ObstacleMotion::Static
                } else {
                    ObstacleMotion::Moving {
                        velocity: [self.any_f64(), self.any_f64()],
                        position: [self.any_f64(), self.any_f64()],
                        track: self.rng.random(),
                        height_m: self.rng.random_bool(0.5).then(|| self.any_f64()),
                    }
                },
            }
            .into(),
            MessageKind::ReportApplied => ReportApplied {
                uav: self.uav(c, wild),
                report: self.message_ref(c, wild),
                via_field_version: self.rng.random_bool(0.5).then(|| self.version(wild)),
                replanned: self.rng.random(),
            }
            .into(),
            MessageKind::FieldUpdate => {
                let n = self.list_len(wild, 1 << 16);
                FieldUpdate {
                    field_version: self.version(wild),
                    added: self.region(c, wild),
                    cleared: self.region(c, wild),
                    merged: (0..n).map(|_| self.message_ref(c, wild)).collect(),
                }
                .into()
            }
            MessageKind::FieldMap => {
                let (width, height) = if wild && self.rng.random_bool(0.5) {
                    (self.rng.random_range(0..300), self.rng.random_range(0..300))
                } else {
                    (c.width, c.height)
                };
                let n = u64::from(width) * u64::from(height);
                let n = if wild && self.rng.random_bool(0.3) {
                    self.rng.random_range(0..=n + 2)
                } else {
                    n
                };
                let top = if wild { 255 } else { 1 };
                FieldMap {
                    width,
                    height,
                    cell_size_m: if wild { self.any_f64() } else { c.cell_m },
                    field_version: self.version(wild),
                    cells: (0..n).map(|_| self.rng.random_range(0..=top)).collect(),
                }
                .into()
            }
            MessageKind::Clock => self.clock(c, wild).into(),
            MessageKind::Coverage => {
                let cells = u64::from(c.width) * u64::from(c.height);
                let total_cells = if wild {
                    self.rng.random()
                } else {
                    self.rng.random_range(0..=cells)
                };
                let free_cells = if wild {
                    self.rng.random()
                } else {
                    self.rng.random_range(0..=cells)
                };
                let n = self.list_len(wild, c.uavs as usize);
                Coverage {
                    covered_cells: self.rng.random_range(0..=total_cells),
                    total_cells,
                    free_ground: FreeGround {
                        free_cells,
                        covered_cells: self.rng.random_range(0..=free_cells),
                    },
                    per_uav: (0..n)
                        .map(|_| UavCoverage {
                            uav: self.uav(c, wild),
                            covered_cells: self.rng.random(),
                            region_cells: self.rng.random(),
                        })
                        .collect(),
                }
                .into()
            }
            MessageKind::MissionStatus => {
                let phase = match self.rng.random_range(0..6u32) {
                    0 => MissionPhase::Planning,
                    1 => MissionPhase::Completed,
                    2 => MissionPhase::Failed {
                        reason: self.text(wild),
                    },
                    _ => MissionPhase::Running,
                };
                let summary = self.rng.random_bool(0.3).then(|| self.summary(c, wild));
                MissionStatus { phase, summary }.into()
            }
            MessageKind::PlanningRecord => PlanningRecord {
                planner: self.text(wild),
                call_id: self.rng.random(),
                uav: self.rng.random_bool(0.5).then(|| self.uav(c, wild)),
                inputs: self.blob(wild),
                outputs: self.blob(wild),
                duration_s: self.any_f64(),
            }
            .into(),
            MessageKind::ScenarioText => ScenarioText {
                origin: self.text(wild),
                text: self.text(wild),
            }
            .into(),
            MessageKind::Welcome => Welcome {
                next_seq: self.rng.random(),
                ..Welcome::to(self.uav(c, wild), self.rng.random())
            }
            .into(),
        }
    }

    fn telemetry(&mut self, c: &Ctx, wild: bool) -> Telemetry {
        let finite = |g: &mut Self| {
            if wild {
                g.any_f64()
            } else {
                g.rng.random_range(-1e3..1e3)
            }
        };
        let step = self.rng.random_bool(0.7).then(|| StepDone {
            tick: self.tick(c.mission_tick, wild),
            last_report_seq: self.rng.random_bool(0.3).then(|| self.version(wild)),
            messages_published: self.rng.random(),
            collisions: self.version(wild),
            max_turn_rad: self.any_f64(),
            replans: self.version(wild),
            obstacle_reports: self.version(wild),
            stop_turns: self.version(wild),
            last: self.rng.random_bool(0.1),
            dropped: self.drops(),
        });
        Telemetry {
            uav: self.uav(c, wild),
            position: self.point(c, wild),
            altitude_m: finite(self),
            velocity: [finite(self), finite(self)],
            heading_rad: finite(self),
            battery: if wild {
                self.any_f64()
            } else {
                self.rng.random_range(0.0..=1.0)
            },
            plan_version: self.version(wild),
            progress_m: self.any_f64(),
            covered: self.region(c, wild),
            state: self.state(),
            min_clearance_m: self.any_f64(),
            distance_m: self.any_f64(),
            energy_j: self.any_f64(),
            step,
        }
    }

    fn clock(&mut self, c: &Ctx, wild: bool) -> Clock {
        let fleet = c.uavs as usize;
        let step = self.rng.random_bool(0.9).then(|| {
            let n = self.list_len(wild, fleet);
            let plans = (0..n)
                .map(|_| (self.uav(c, wild), self.version(wild)))
                .collect();
            let n = self.list_len(wild, fleet);
            let reports = (0..n)
                .map(|_| (self.uav(c, wild), self.version(wild)))
                .collect();
            let n = self.list_len(wild, fleet);
            let agents = (0..n).map(|_| self.uav(c, wild)).collect();
            let n = self.list_len(wild, fleet);
            let peers = (0..n)
                .map(|_| PeerFix {
                    uav: self.uav(c, wild),
                    position: self.point(c, wild),
                    velocity: [self.small(wild), self.small(wild)],
                    state: self.state(),
                })
                .collect();
            Step {
                tick: self.tick(c.node_tick, wild),
                step_s: if wild {
                    self.any_f64()
                } else {
                    self.rng.random_range(0.05..=2.0)
                },
                barrier: Barrier {
                    plans,
                    field_version: if self.rng.random_bool(0.8) {
                        0
                    } else {
                        self.version(wild)
                    },
                    reports,
                    agents,
                },
                peers,
            }
        });
        Clock {
            sim_time_s: if wild {
                self.any_f64()
            } else {
                c.sim_s + self.rng.random_range(0.0..2.0)
            },
            time_factor: if wild {
                self.any_f64()
            } else {
                [1.0, 20.0, f64::INFINITY][self.rng.random_range(0..3usize)]
            },
            paused: self.rng.random_bool(0.1),
            step,
        }
    }

    fn summary(&mut self, c: &Ctx, wild: bool) -> MissionSummary {
        let n = self.list_len(wild, c.uavs as usize);
        let fraction = |g: &mut Self| {
            if wild {
                g.any_f64()
            } else {
                g.rng.random_range(0.0..=1.0)
            }
        };
        MissionSummary {
            coverage_fraction: fraction(self),
            coverage_fraction_of_free: fraction(self),
            collisions: self.version(wild),
            min_clearance_m: self.any_f64(),
            max_turn_rad: self.any_f64(),
            per_uav: (0..n)
                .map(|_| UavSummary {
                    uav: self.uav(c, wild),
                    distance_m: self.any_f64(),
                    energy_j: self.any_f64(),
                    replans: self.version(wild),
                    covered_cells: self.version(wild),
                    final_state: self.state(),
                })
                .collect(),
            replans: self.version(wild),
            obstacle_reports: self.version(wild),
            messages_published: self.version(wild),
            sim_duration_s: self.any_f64(),
            wall_s: self.any_f64(),
            dropped: self.drops(),
        }
    }

    fn drops(&mut self) -> Drops {
        let mut d = Drops::new();
        for r in DropReason::ALL {
            if self.rng.random_bool(0.2) {
                d.insert(r, self.rng.random());
            }
        }
        d
    }

    fn state(&mut self) -> FlightState {
        [
            FlightState::Idle,
            FlightState::Flying,
            FlightState::Replanning,
            FlightState::Done,
            FlightState::Unsafe,
            FlightState::Failed,
            FlightState::Holding,
            FlightState::Returning,
            FlightState::Landed,
        ][self.rng.random_range(0..9usize)]
    }

    /// A UAV id: of the fleet, or (wild) any.
    fn uav(&mut self, c: &Ctx, wild: bool) -> UavId {
        if wild && self.rng.random_bool(0.3) {
            [c.uavs, u32::MAX, self.rng.random()][self.rng.random_range(0..3usize)]
        } else {
            self.rng.random_range(0..c.uavs)
        }
    }

    /// A version or count: small, or (wild) extreme.
    fn version(&mut self, wild: bool) -> u64 {
        if wild && self.rng.random_bool(0.3) {
            [0, u64::MAX, u64::MAX - 1, self.rng.random()][self.rng.random_range(0..4usize)]
        } else {
            self.rng.random_range(0..6)
        }
    }

    /// A tick near `near` (the open one), or (wild) any.
    fn tick(&mut self, near: u64, wild: bool) -> u64 {
        if wild && self.rng.random_bool(0.3) {
            [0, u64::MAX, self.rng.random()][self.rng.random_range(0..3usize)]
        } else {
            near.saturating_add(self.rng.random_range(0..4))
                .saturating_sub(1)
        }
    }

    /// Any float: ordinary, tiny, huge, infinite or NaN.
    fn any_f64(&mut self) -> f64 {
        match self.rng.random_range(0..12u32) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => f64::NEG_INFINITY,
            3 => f64::MAX,
            4 => f64::MIN,
            5 => f64::MIN_POSITIVE,
            6 => -0.0,
            7 => 1e300,
            8 => f64::from_bits(self.rng.random()),
            _ => self.rng.random_range(-1e4..1e4),
        }
    }

    fn small(&mut self, wild: bool) -> f64 {
        if wild {
            self.any_f64()
        } else {
            self.rng.random_range(-10.0..10.0)
        }
    }

    /// A point in the field and its margin, or (wild) anywhere.
    fn point(&mut self, c: &Ctx, wild: bool) -> Point {
        if wild && self.rng.random_bool(0.3) {
            return [self.any_f64(), self.any_f64()];
        }
        let w = f64::from(c.width) * c.cell_m;
        let h = f64::from(c.height) * c.cell_m;
        let m = w.max(h);
        if self.rng.random_bool(0.8) {
            [self.rng.random_range(0.0..w), self.rng.random_range(0.0..h)]
        } else {
            [
                self.rng.random_range(-m..=w + m),
                self.rng.random_range(-m..=h + m),
            ]
        }
    }

    /// A list length: short, sometimes up to `max`, rarely (wild) past it.
    fn list_len(&mut self, wild: bool, max: usize) -> usize {
        if wild && self.rng.random_bool(0.2) {
            self.rng.random_range(0..=max.saturating_mul(4).max(8))
        } else {
            self.rng.random_range(0..=max.min(8))
        }
    }

    /// How many elements a list gets: a few, sometimes thousands, and one message in
    /// a few thousand a huge one (still inside the codec's limit).
    fn bulk(&mut self) -> usize {
        match self.rng.random_range(0..5000u32) {
            0 => self.rng.random_range(1 << 18..1 << 20),
            1..100 => self.rng.random_range(0..5000),
            _ => self.rng.random_range(0..12),
        }
    }

    fn route(&mut self, c: &Ctx, wild: bool) -> Vec<Point> {
        let n = self.bulk();
        (0..n).map(|_| self.point(c, wild)).collect()
    }

    /// Critical node indices into a route of `len` points: increasing, or (wild) any.
    fn indices(&mut self, len: usize, wild: bool) -> Vec<u32> {
        if wild && self.rng.random_bool(0.3) {
            let n = self.rng.random_range(0..8);
            return (0..n).map(|_| self.rng.random()).collect();
        }
        (0..len as u32)
            .filter(|_| self.rng.random_bool(0.3))
            .collect()
    }

    /// A region inside the grid, or (wild) with spans anywhere, u32::MAX included.
    fn region(&mut self, c: &Ctx, wild: bool) -> Region {
        let n = self.bulk();
        let spans = (0..n)
            .map(|_| {
                if wild && self.rng.random_bool(0.3) {
                    let mut v = || {
                        [0, u32::MAX, u32::MAX - 1, self.rng.random()]
                            [self.rng.random_range(0..4usize)]
                    };
                    RowSpan {
                        y: v(),
                        x0: v(),
                        x1: v(),
                    }
                } else {
                    let x0 = self.rng.random_range(0..c.width);
                    RowSpan {
                        y: self.rng.random_range(0..c.height),
                        x0,
                        x1: self.rng.random_range(x0..c.width),
                    }
                }
            })
            .collect();
        Region::from_spans(spans)
    }

    fn message_ref(&mut self, c: &Ctx, wild: bool) -> MessageRef {
        MessageRef {
            sender: if wild && self.rng.random_bool(0.3) {
                self.name()
            } else {
                sender::uav(self.uav(c, wild))
            },
            seq: self.version(wild),
        }
    }

    /// A sender name of any characters, up to 24 of them.
    fn name(&mut self) -> String {
        let n = self.rng.random_range(0..24);
        self.chars(n, true)
    }

    /// A text: short, or (wild) sometimes long, with any characters.
    fn text(&mut self, wild: bool) -> String {
        let n = if wild && self.rng.random_bool(0.05) {
            self.rng.random_range(0..1 << 16)
        } else {
            self.rng.random_range(0..24)
        };
        self.chars(n, wild)
    }

    fn chars(&mut self, n: usize, wild: bool) -> String {
        (0..n)
            .map(|_| {
                if wild && self.rng.random_bool(0.1) {
                    char::from_u32(self.rng.random_range(0x80..0x11_0000)).unwrap_or('\u{fffd}')
                } else {
                    char::from(self.rng.random_range(b' '..=b'~'))
                }
            })
            .collect()
    }

    fn blob(&mut self, wild: bool) -> Vec<u8> {
        let n = if wild {
            self.bulk()
        } else {
            self.rng.random_range(0..64)
        };
        let mut b = vec![0u8; n];
        self.rng.fill(&mut b[..]);
        b
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn twenty_thousand_messages_no_panic_and_every_class_reaches_its_handler() {
        let r = fuzz(20_000, 7, Duration::from_secs(3600)).expect("the fuzz runs");
        assert_eq!(r.panics, 0, "{:#?}", r.panic_records);
        for side in [&r.coordinator, &r.agent] {
            assert!(side.admitted(Class::Valid) > 0, "{side:?}");
            assert!(side.admitted(Class::Mutated) > 0, "{side:?}");
            assert_eq!(side.admitted(Class::WrongHeader), 0, "{side:?}");
            assert_eq!(side.admitted(Class::RandomBytes), 0, "{side:?}");
        }
        for k in [
            MessageKind::AgentHello,
            MessageKind::Telemetry,
            MessageKind::ObstacleReport,
            MessageKind::ReportApplied,
            MessageKind::PlanningRecord,
        ] {
            assert!(
                r.coordinator.admitted_kinds.contains_key(k.name()),
                "the coordinator admitted no {k}: {:?}",
                r.coordinator
            );
        }
        for k in MessageKind::ALL {
            assert!(
                r.agent.admitted_kinds.contains_key(k.name()),
                "the agent admitted no {k}: {:?}",
                r.agent
            );
        }
        for step in ["agent.fly_tick", "mission.begin_tick", "mission.end_tick"] {
            assert!(
                r.steps.get(step).is_some_and(|&n| n > 0),
                "{step}: {:?}",
                r.steps
            );
        }
    }
}
