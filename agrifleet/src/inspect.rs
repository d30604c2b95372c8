//! `agrifleet inspect F.mcap`: what a fleet log holds, in one summary.
//!
//! Topics and message counts, the time span (simulated and wall), per-UAV distance,
//! energy and replans (from each UAV's last telemetry), coverage of the reachable
//! cells and of the field's free ground (from the last coverage message), global replans (plan versions and planning records), obstacle
//! reports, the mission outcome, and the sensed -> applied latency of every obstacle
//! report (header wall time of the report to the header wall time of each agent's
//! `ReportApplied`). `--svg` draws the field, the regions, planned routes, flown
//! tracks and the sensed obstacles.
//!
//! A log whose recorder died (no summary, a torn last chunk) is read up to its last
//! complete chunk, and the summary says the file was incomplete.

use crate::bench::{Stats, percentile_stats};
use anyhow::{Context, Result};
use clap::Args;
use protocol::guard::{DropReason, Drops, EpochRule, Guard};
use protocol::log::{LogMessage, LogReader, WIRE_MESSAGE_ENCODING};
use protocol::msg::{
    Body, FieldMap, FlightState, MessageRef, MissionPhase, MissionSummary, ObstacleMotion, Plan,
    Region, Telemetry, UavId,
};
use protocol::topic::{FleetId, sender};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `agrifleet inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The MCAP log (e.g. fleet.mcap from `agrifleet up`).
    pub log: PathBuf,
    /// Print the summary as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also draw regions, planned routes, flown tracks, obstacles and obstacle
    /// reports as SVG into this file.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Also write every UAV's track as CSV into this file: one row per tick-closing
    /// telemetry (UAV, tick, time, position, heading, velocity, state, plan version,
    /// distances, energy, battery, clearance, covered cells, counts), sorted by UAV and
    /// tick. Floats are written in full, so two flights' files are equal exactly when
    /// their tracks are.
    #[arg(long)]
    pub tracks: Option<PathBuf>,
}

/// A log read into memory: every readable wire message, decoded, and the counts of
/// every channel (wire and Foxglove).
pub struct LoadedLog {
    /// The file.
    pub path: PathBuf,
    /// Its size, bytes.
    pub file_bytes: u64,
    /// Whether it ends properly (summary and footer).
    pub complete: bool,
    /// The error that ended reading early, if any.
    pub stopped_by: Option<String>,
    /// The `agrifleet` metadata record.
    pub metadata: BTreeMap<String, String>,
    /// Per channel topic: schema, encoding, messages, bytes.
    pub topics: BTreeMap<String, TopicCount>,
    /// Wire messages, decoded, in file order.
    pub messages: Vec<LogMessage>,
    /// Wire messages whose payload did not decode.
    pub undecodable: u64,
    /// The first decoding error, for the summary.
    pub first_undecodable: Option<String>,
    /// Non-wire (Foxglove) messages.
    pub other_messages: u64,
    /// The mission epoch the coordinator stored in the log's metadata, if it did.
    pub epoch: Option<u64>,
    /// Wire messages left out because the fleet's receivers drop them (another
    /// epoch, a sender that may not send them, a repeat), by reason; counted only
    /// when the log names its epoch.
    pub set_aside: Drops,
}

/// Counts of one channel.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TopicCount {
    /// Channel topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// Messages.
    pub messages: u64,
    /// Payload bytes.
    pub bytes: u64,
}

/// The first bytes of every MCAP file.
const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Opens an agrifleet log: the file must exist and start like an MCAP file.
pub fn open_log(path: &Path) -> Result<LogReader> {
    // protocol's error already names the file and the cause.
    let reader = LogReader::open(path).map_err(|e| anyhow::anyhow!("cannot read the log: {e}"))?;
    let mut head = [0u8; 8];
    let n = std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
        .unwrap_or(0);
    if &head[..n] != MCAP_MAGIC {
        anyhow::bail!(
            "{} is not an MCAP file (it does not start with the MCAP magic bytes)",
            path.display()
        );
    }
    Ok(reader)
}

/// Reads every readable message of `path`; a truncated file is read up to its last
/// complete chunk (see [`LoadedLog::stopped_by`]).
pub fn load(path: &Path) -> Result<LoadedLog> {
    let reader = open_log(path)?;
    let file_bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let complete = reader.is_complete();
    let mut log = LoadedLog {
        path: path.to_owned(),
        file_bytes,
        complete,
        stopped_by: None,
        metadata: reader.metadata(),
        topics: BTreeMap::new(),
        messages: Vec::new(),
        undecodable: 0,
        first_undecodable: None,
        other_messages: 0,
        epoch: None,
        set_aside: Drops::new(),
    };
    // The coordinator's log names its mission's epoch: what reached the bus from
    // elsewhere (a replayed log, a forger) is then set aside by the same checks the
    // fleet's receivers make, except the seal and the scenario's bounds.
    log.epoch = log
        .metadata
        .get(protocol::log::EPOCH_KEY)
        .and_then(|e| u64::from_str_radix(e.trim_start_matches("0x"), 16).ok());
    let mut guard = match (log.epoch, log.metadata.get("fleet")) {
        (Some(e), Some(f)) => FleetId::new(f)
            .ok()
            .map(|fleet| Guard::new(&fleet, "inspect", None, None, EpochRule::Own(e))),
        _ => None,
    };
    let stream = reader
        .raw_messages()
        .with_context(|| format!("{} is not an MCAP file", path.display()))?;
    // On stderr, drawn only on a terminal; a spinner when the file has no count.
    let bar = match reader.message_count() {
        Some(n) => indicatif::ProgressBar::new(n),
        None => indicatif::ProgressBar::new_spinner(),
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "reading {bar:40} {human_pos}/{human_len} messages ({elapsed})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    for m in stream {
        bar.inc(1);
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                log.stopped_by = Some(e.to_string());
                break;
            }
        };
        let t = log.topics.entry(m.topic.clone()).or_default();
        t.topic.clone_from(&m.topic);
        t.schema.clone_from(&m.schema_name);
        t.encoding.clone_from(&m.message_encoding);
        t.messages += 1;
        t.bytes += m.data.len() as u64;
        if m.message_encoding != WIRE_MESSAGE_ENCODING {
            log.other_messages += 1;
            continue;
        }
        let decoded = match guard.as_mut() {
            Some(g) => match g.check(&m.topic, &m.data) {
                Ok(Some(env)) => Ok(env),
                Ok(None) => continue,
                Err((DropReason::Undecodable, e)) => Err(e),
                Err((reason, _)) => {
                    *log.set_aside.entry(reason).or_default() += 1;
                    continue;
                }
            },
            None => protocol::codec::decode(&m.data).map_err(|e| e.to_string()),
        };
        match decoded {
            Ok(envelope) => log.messages.push(LogMessage {
                topic: m.topic,
                log_time_ns: m.log_time_ns,
                publish_time_ns: m.publish_time_ns,
                payload: m.data,
                envelope,
            }),
            Err(e) => {
                log.undecodable += 1;
                if log.first_undecodable.is_none() {
                    log.first_undecodable = Some(format!("{}: {e}", m.topic));
                }
            }
        }
    }
    bar.finish_and_clear();
    Ok(log)
}

/// Simulated and wall-clock extent of the log.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TimeSpan {
    /// Earliest header sim time, seconds.
    pub sim_start_s: f64,
    /// Latest header sim time, seconds.
    pub sim_end_s: f64,
    /// Earliest header wall time, ns since the Unix epoch.
    pub wall_start_ns: u64,
    /// Latest header wall time, ns since the Unix epoch.
    pub wall_end_ns: u64,
    /// Wall seconds between them.
    pub wall_span_s: f64,
    /// The start as UTC text.
    pub wall_start_utc: String,
}

/// How the mission ended, from the last mission status.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Outcome {
    /// "completed", "failed", "running", "planning" or "unknown" (no status logged).
    pub phase: String,
    /// Why it failed.
    pub failure: Option<String>,
    /// The coordinator's final summary, when logged.
    pub summary: Option<MissionSummary>,
}

/// Coverage from the last coverage message (docs/CONVENTIONS.md, "What covered
/// means").
#[derive(Clone, Debug, Default, Serialize)]
pub struct CoverageFigures {
    /// Distinct cells covered, of the cells to cover.
    pub covered_cells: u64,
    /// Cells to cover: reachable free cells of G'.
    pub total_cells: u64,
    /// covered / total.
    pub fraction: f64,
    /// The field's free ground: free cells of G at the start, the margin band
    /// included.
    pub free_cells: u64,
    /// Of those, cells some UAV's swath reached.
    pub free_cells_covered: u64,
    /// free_cells_covered / free_cells.
    pub fraction_of_free: f64,
    /// Simulated time of that message, seconds.
    pub at_sim_s: f64,
}

/// One UAV, from its messages.
#[derive(Clone, Debug, Default, Serialize)]
pub struct UavFigures {
    /// The UAV.
    pub uav: UavId,
    /// Telemetry messages.
    pub telemetry_messages: u64,
    /// State in its last telemetry.
    pub final_state: String,
    /// Position in its last telemetry, metres.
    pub final_position: Option<[f64; 2]>,
    /// Distance flown, metres (last telemetry).
    pub distance_m: f64,
    /// Energy used, joules (last telemetry).
    pub energy_j: f64,
    /// Battery left, fraction (last telemetry).
    pub battery: f64,
    /// Cells it covered (last coverage message).
    pub covered_cells: Option<u64>,
    /// Cells of its region (last coverage message).
    pub region_cells: Option<u64>,
    /// Local (ID*) replans (last telemetry's step counters).
    pub local_replans: u64,
    /// ID* planning records it logged.
    pub idstar_records: u64,
    /// Plans it was sent.
    pub plans: u64,
    /// Plans after the first (global replans for it).
    pub global_replans: u64,
    /// Its latest plan version.
    pub last_plan_version: u64,
    /// Obstacle reports it sent.
    pub obstacle_reports: u64,
    /// Smallest clearance it measured, metres (none when nothing was in range).
    pub min_clearance_m: Option<f64>,
    /// Collisions it counted.
    pub collisions: u64,
    /// Stop-and-turn corners flown.
    pub stop_turns: u64,
    /// Largest heading change per cell length, radians.
    pub max_turn_rad: f64,
    /// Its failsafe, step by step, if it lost the coordinator.
    pub failsafe: Vec<FailsafeStep>,
    /// When the coordinator re-admitted it (a restarted agent, or one given up and
    /// back), from the coordinator's welcomes back.
    pub readmitted: Vec<Readmission>,
    /// The altitude of its first telemetry, metres: the one the mission is flown at.
    pub flight_altitude_m: Option<f64>,
    /// The highest altitude in its telemetry, metres.
    pub max_altitude_m: Option<f64>,
    /// Times its telemetry left the flight altitude upward: climbs over machinery.
    pub climbs: u64,
}

/// The coordinator re-admitting a UAV to the mission under way.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Readmission {
    /// The first tick it flew again.
    pub tick: u64,
    /// Simulated time of the welcome back, seconds.
    pub sim_s: f64,
    /// Wall seconds since the log's first message.
    pub wall_s: f64,
    /// Where it went on from, metres.
    pub position: [f64; 2],
    /// The field version it went on from.
    pub field_version: u64,
}

/// One step of a UAV's failsafe: the first telemetry in a new failsafe state, or the
/// first after it resumed.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FailsafeStep {
    /// `Holding`, `Returning`, `Landed`, or the state it resumed in.
    pub state: String,
    /// Simulated time, seconds.
    pub sim_s: f64,
    /// Wall seconds since the log's first message.
    pub wall_s: f64,
    /// Where, metres.
    pub position: [f64; 2],
    /// How far from its start (from its hello), metres.
    pub from_start_m: Option<f64>,
}

/// Replans of the whole fleet.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Replans {
    /// Local (ID*) replans, summed over the UAVs' last telemetry.
    pub local: u64,
    /// Global (EGA remainder) replanning calls.
    pub global_calls: u64,
    /// Plan messages after each UAV's first (global replans that sent a new route).
    pub global_plans: u64,
    /// Planning records per planner.
    pub planning_records: Vec<PlannerCount>,
}

/// Planning records of one planner.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PlannerCount {
    /// Planner name (`ega.fleet`, `ega.remainder`, `idstar.detour`, ...).
    pub planner: String,
    /// Records.
    pub calls: u64,
    /// Sum of the recorded call durations, seconds.
    pub duration_s: f64,
}

/// Obstacle reports and field updates.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Obstacles {
    /// Obstacle reports.
    pub reports: u64,
    /// Of which about static obstacles.
    pub static_reports: u64,
    /// Of which about moving equipment.
    pub moving_reports: u64,
    /// Cells reported blocked (summed over reports).
    pub cells_added: u64,
    /// Cells reported free.
    pub cells_cleared: u64,
    /// Coordinator field updates.
    pub field_updates: u64,
    /// Latest field version.
    pub final_field_version: u64,
    /// Cells the field updates blocked.
    pub field_cells_added: u64,
    /// Cells the field updates freed.
    pub field_cells_cleared: u64,
}

/// Sensed -> applied latency of obstacle reports.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Latency {
    /// Obstacle reports in the log.
    pub reports: u64,
    /// Reports at least one agent acknowledged.
    pub reports_applied: u64,
    /// `ReportApplied` messages naming a report of the log.
    pub applications: u64,
    /// `ReportApplied` messages naming a report the log does not hold.
    pub unmatched_applications: u64,
    /// Applications that made the agent replan.
    pub replanned: u64,
    /// Over every application: report header wall time to ReportApplied header wall
    /// time, milliseconds.
    pub all_ms: Option<Stats>,
    /// Applications taken straight from the reporting peer.
    pub direct_ms: Option<Stats>,
    /// Applications that arrived through a coordinator field update.
    pub via_field_update_ms: Option<Stats>,
    /// The slowest applications, slowest first (at most [`SLOWEST_APPLICATIONS`]):
    /// what the p99 is made of.
    pub slowest: Vec<Application>,
    /// Every application, in log order: what the figures above summarise, kept to
    /// pool flights ([`pooled`]); not written out.
    #[serde(skip)]
    pub each: Vec<Application>,
    /// Reports a tick barrier named, with the peers that had to apply them before
    /// that tick: how many were applied by all of those peers.
    pub named_by_a_barrier: u64,
    /// Reports a barrier named that some peer of that tick did not acknowledge, and
    /// why.
    pub not_applied: Vec<NotApplied>,
}

/// An obstacle report a peer had to apply and did not acknowledge.
#[derive(Clone, Debug, Default, Serialize)]
pub struct NotApplied {
    /// `sender#seq` of the report.
    pub report: String,
    /// The first tick whose barrier named it.
    pub tick: u64,
    /// The peer.
    pub uav: UavId,
    /// Why: the peer never closed that tick (it was lost), or it closed the tick
    /// without acknowledging the report.
    pub why: String,
}

/// How many of the slowest applications [`Latency::slowest`] keeps.
pub const SLOWEST_APPLICATIONS: usize = 8;

/// One agent's application of one obstacle report.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Application {
    /// The report, as `sender#seq`.
    pub report: String,
    /// Simulated time the report was sent at, seconds.
    pub report_sim_s: f64,
    /// The agent that applied it.
    pub applied_by: String,
    /// Report header wall time to the ReportApplied header wall time, milliseconds.
    pub ms: f64,
    /// Whether applying it made the agent replan.
    pub replanned: bool,
    /// Whether it came through a coordinator field update.
    pub via_field_update: bool,
    /// The log it is from, where several are pooled.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log: Option<String>,
}

/// Everything `agrifleet inspect` reports.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Inspection {
    /// The file.
    pub file: String,
    /// Its size, bytes.
    pub file_bytes: u64,
    /// Whether the file ends properly; `false` for a log whose recorder died.
    pub complete: bool,
    /// What ended reading early, for an incomplete file.
    pub stopped_by: Option<String>,
    /// The `agrifleet` metadata (fleet, protocol version, recorder).
    pub metadata: BTreeMap<String, String>,
    /// The scenario the mission flew (origin of its ScenarioText), if logged.
    pub scenario: Option<String>,
    /// Every channel.
    pub topics: Vec<TopicCount>,
    /// Wire messages decoded.
    pub wire_messages: u64,
    /// Wire messages that did not decode.
    pub undecodable_messages: u64,
    /// Foxglove messages.
    pub foxglove_messages: u64,
    /// Wire messages per type.
    pub messages_by_type: BTreeMap<String, u64>,
    /// Wire messages per sender.
    pub messages_by_sender: BTreeMap<String, u64>,
    /// Time span.
    pub time: TimeSpan,
    /// Outcome.
    pub mission: Outcome,
    /// Coverage.
    pub coverage: Option<CoverageFigures>,
    /// Per UAV.
    pub uavs: Vec<UavFigures>,
    /// Replans.
    pub replans: Replans,
    /// Obstacles.
    pub obstacles: Obstacles,
    /// Sensed -> applied latency.
    pub latency: Latency,
    /// The mission epoch from the log's metadata (hex).
    pub epoch: Option<String>,
    /// Logged messages left out as the fleet's receivers drop them, by reason.
    pub set_aside: Drops,
    /// What each process dropped from the bus, by reason, as it said last: the
    /// coordinator's final summary and each UAV's last telemetry.
    pub dropped: BTreeMap<String, Drops>,
}

fn state_name(s: FlightState) -> String {
    format!("{s:?}")
}

fn phase_name(p: &MissionPhase) -> (String, Option<String>) {
    match p {
        MissionPhase::Planning => ("planning".into(), None),
        MissionPhase::Running => ("running".into(), None),
        MissionPhase::Completed => ("completed".into(), None),
        MissionPhase::Failed { reason } => ("failed".into(), Some(reason.clone())),
    }
}

/// Computes the sensed -> applied latency figures of a log.
pub fn latency(messages: &[LogMessage]) -> Latency {
    let mut reports: BTreeMap<MessageRef, (u64, f64)> = BTreeMap::new();
    for m in messages {
        if let Body::ObstacleReport(_) = &m.envelope.body {
            let h = &m.envelope.header;
            reports.insert(MessageRef::to(h), (h.wall_time_ns, h.sim_time_s));
        }
    }
    let mut out = Latency {
        reports: reports.len() as u64,
        ..Latency::default()
    };
    let mut applied: BTreeSet<&MessageRef> = BTreeSet::new();
    let mut each: Vec<Application> = Vec::new();
    for m in messages {
        let Body::ReportApplied(a) = &m.envelope.body else {
            continue;
        };
        let Some((key, &(sent, sent_sim_s))) = reports.get_key_value(&a.report) else {
            out.unmatched_applications += 1;
            continue;
        };
        applied.insert(key);
        out.applications += 1;
        if a.replanned {
            out.replanned += 1;
        }
        let ms = (m.envelope.header.wall_time_ns as f64 - sent as f64) / 1e6;
        each.push(Application {
            report: format!("{}#{}", key.sender, key.seq),
            report_sim_s: sent_sim_s,
            applied_by: m.envelope.header.sender.clone(),
            ms,
            replanned: a.replanned,
            via_field_update: a.via_field_version.is_some(),
            log: None,
        });
    }
    out.reports_applied = applied.len() as u64;
    out.each = each;
    summarise(&mut out);
    check_applied(messages, &mut out);
    out
}

/// Which peers had to apply each report, from the tick barriers: a barrier names a
/// reporter's reports up to a sequence number, and every other agent of that tick
/// applies them before it flies it. Fills [`Latency::named_by_a_barrier`] and
/// [`Latency::not_applied`].
fn check_applied(messages: &[LogMessage], out: &mut Latency) {
    let mut barriers: Vec<(u64, &protocol::msg::Barrier)> = Vec::new();
    let mut closed: BTreeSet<(UavId, u64)> = BTreeSet::new();
    let mut acked: BTreeSet<(UavId, &MessageRef)> = BTreeSet::new();
    let mut reports: Vec<(UavId, MessageRef)> = Vec::new();
    for m in messages {
        match &m.envelope.body {
            Body::Clock(c) => {
                if let Some(step) = &c.step
                    && barriers.last().is_none_or(|(t, _)| *t < step.tick)
                {
                    barriers.push((step.tick, &step.barrier));
                }
            }
            Body::Telemetry(t) => {
                if let Some(s) = &t.step {
                    closed.insert((t.uav, s.tick));
                }
            }
            Body::ReportApplied(a) => {
                acked.insert((a.uav, &a.report));
            }
            Body::ObstacleReport(r) => {
                reports.push((r.reporter, MessageRef::to(&m.envelope.header)))
            }
            _ => {}
        }
    }
    for (reporter, key) in &reports {
        let Some((tick, barrier)) = barriers.iter().find(|(_, b)| {
            b.reports
                .iter()
                .any(|(u, upto)| u == reporter && *upto >= key.seq)
        }) else {
            continue;
        };
        out.named_by_a_barrier += 1;
        for &peer in barrier.agents.iter().filter(|u| **u != *reporter) {
            if acked.contains(&(peer, key)) {
                continue;
            }
            out.not_applied.push(NotApplied {
                report: format!("{}#{}", key.sender, key.seq),
                tick: *tick,
                uav: peer,
                why: if closed.contains(&(peer, *tick)) {
                    "closed the tick without acknowledging it".into()
                } else {
                    "never closed that tick (lost)".into()
                },
            });
        }
    }
}

/// Fills the statistics and the slowest applications of `l` from `l.each`.
fn summarise(l: &mut Latency) {
    let ms = |via: Option<bool>| -> Vec<f64> {
        l.each
            .iter()
            .filter(|a| via.is_none_or(|v| a.via_field_update == v))
            .map(|a| a.ms)
            .collect()
    };
    l.all_ms = percentile_stats(&ms(None));
    l.direct_ms = percentile_stats(&ms(Some(false)));
    l.via_field_update_ms = percentile_stats(&ms(Some(true)));
    let mut slowest = l.each.clone();
    slowest.sort_by(|a, b| b.ms.total_cmp(&a.ms));
    slowest.truncate(SLOWEST_APPLICATIONS);
    l.slowest = slowest;
}

/// Several flights' latencies as one sample, each application naming its log. A
/// flight of the 8-UAV orchard has about 120 applications, so its own p99 is its
/// second slowest; pooling flights gives a p99 that one report does not decide.
pub fn pooled(flights: &[(String, Latency)]) -> Latency {
    let mut out = Latency::default();
    for (log, l) in flights {
        out.reports += l.reports;
        out.reports_applied += l.reports_applied;
        out.applications += l.applications;
        out.unmatched_applications += l.unmatched_applications;
        out.replanned += l.replanned;
        out.each.extend(l.each.iter().map(|a| Application {
            log: Some(log.clone()),
            ..a.clone()
        }));
    }
    summarise(&mut out);
    out
}

/// Summarises a loaded log.
pub fn inspect(log: &LoadedLog) -> Inspection {
    let mut r = Inspection {
        file: log.path.display().to_string(),
        file_bytes: log.file_bytes,
        complete: log.complete,
        stopped_by: log.stopped_by.clone(),
        metadata: log.metadata.clone(),
        topics: log.topics.values().cloned().collect(),
        wire_messages: log.messages.len() as u64,
        undecodable_messages: log.undecodable,
        foxglove_messages: log.other_messages,
        epoch: log.epoch.map(|e| format!("{e:#x}")),
        set_aside: log.set_aside.clone(),
        mission: Outcome {
            phase: "unknown".into(),
            ..Outcome::default()
        },
        ..Inspection::default()
    };
    let mut last_telemetry: BTreeMap<UavId, &Telemetry> = BTreeMap::new();
    let mut uavs: BTreeMap<UavId, UavFigures> = BTreeMap::new();
    let mut planners: BTreeMap<String, PlannerCount> = BTreeMap::new();
    let mut last_coverage = None;
    let mut starts: BTreeMap<UavId, [f64; 2]> = BTreeMap::new();
    let (mut sim0, mut sim1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut wall0, mut wall1) = (u64::MAX, 0u64);
    for m in &log.messages {
        let h = &m.envelope.header;
        if h.sim_time_s.is_finite() {
            sim0 = sim0.min(h.sim_time_s);
            sim1 = sim1.max(h.sim_time_s);
        }
        wall0 = wall0.min(h.wall_time_ns);
        wall1 = wall1.max(h.wall_time_ns);
        *r.messages_by_type
            .entry(m.envelope.kind().name().to_string())
            .or_default() += 1;
        *r.messages_by_sender.entry(h.sender.clone()).or_default() += 1;
        match &m.envelope.body {
            Body::Telemetry(t) => {
                let u = uavs.entry(t.uav).or_default();
                u.telemetry_messages += 1;
                let flight = *u.flight_altitude_m.get_or_insert(t.altitude_m);
                let was_up = last_telemetry
                    .get(&t.uav)
                    .is_some_and(|p| p.altitude_m > flight);
                if t.altitude_m > flight && !was_up {
                    u.climbs += 1;
                }
                u.max_altitude_m = Some(
                    u.max_altitude_m
                        .map_or(t.altitude_m, |a| a.max(t.altitude_m)),
                );
                let before = last_telemetry.insert(t.uav, t).map(|p| p.state);
                let failsafe = |s: FlightState| {
                    matches!(
                        s,
                        FlightState::Holding | FlightState::Returning | FlightState::Landed
                    )
                };
                if before != Some(t.state) && (failsafe(t.state) || before.is_some_and(failsafe)) {
                    u.failsafe.push(FailsafeStep {
                        state: state_name(t.state),
                        sim_s: h.sim_time_s,
                        wall_s: h.wall_time_ns as f64,
                        position: t.position,
                        from_start_m: starts
                            .get(&t.uav)
                            .map(|s: &[f64; 2]| (t.position[0] - s[0]).hypot(t.position[1] - s[1])),
                    });
                }
            }
            Body::AgentHello(hello) => {
                // The first hello's: later ones ask to rejoin from elsewhere.
                if let Some(p) = hello.position {
                    starts.entry(hello.uav).or_insert(p);
                }
            }
            Body::Welcome(w) => {
                if let Some(j) = &w.joining {
                    uavs.entry(w.uav).or_default().readmitted.push(Readmission {
                        tick: j.tick,
                        sim_s: h.sim_time_s,
                        wall_s: h.wall_time_ns as f64,
                        position: j.position,
                        field_version: j.field.field_version,
                    });
                }
            }
            Body::Plan(p) => {
                let u = uavs.entry(p.uav).or_default();
                u.plans += 1;
                if p.plan_version > 1 {
                    u.global_replans += 1;
                    r.replans.global_plans += 1;
                }
                u.last_plan_version = u.last_plan_version.max(p.plan_version);
            }
            Body::ObstacleReport(o) => {
                uavs.entry(o.reporter).or_default().obstacle_reports += 1;
                r.obstacles.reports += 1;
                match o.motion {
                    ObstacleMotion::Static => r.obstacles.static_reports += 1,
                    ObstacleMotion::Moving { .. } => r.obstacles.moving_reports += 1,
                }
                r.obstacles.cells_added += o.added.cell_count();
                r.obstacles.cells_cleared += o.cleared.cell_count();
            }
            Body::FieldUpdate(f) => {
                r.obstacles.field_updates += 1;
                r.obstacles.final_field_version =
                    r.obstacles.final_field_version.max(f.field_version);
                r.obstacles.field_cells_added += f.added.cell_count();
                r.obstacles.field_cells_cleared += f.cleared.cell_count();
            }
            Body::Coverage(c) => last_coverage = Some((c, h.sim_time_s)),
            Body::MissionStatus(s) => {
                let (phase, failure) = phase_name(&s.phase);
                r.mission.phase = phase;
                r.mission.failure = failure;
                if s.summary.is_some() {
                    r.mission.summary.clone_from(&s.summary);
                }
            }
            Body::PlanningRecord(p) => {
                let c = planners.entry(p.planner.clone()).or_default();
                c.planner.clone_from(&p.planner);
                c.calls += 1;
                c.duration_s += p.duration_s;
                if p.planner == coordinator::run::EGA_REMAINDER_PLANNER {
                    r.replans.global_calls += 1;
                }
                if p.planner == drone_agent::run::IDSTAR_PLANNER
                    && let Some(u) = p.uav
                {
                    uavs.entry(u).or_default().idstar_records += 1;
                }
            }
            Body::ScenarioText(s) if r.scenario.is_none() => {
                r.scenario = Some(s.origin.clone());
            }
            _ => {}
        }
    }
    if wall0 <= wall1 {
        r.time = TimeSpan {
            sim_start_s: sim0.min(sim1),
            sim_end_s: sim1.max(sim0),
            wall_start_ns: wall0,
            wall_end_ns: wall1,
            wall_span_s: (wall1 - wall0) as f64 / 1e9,
            wall_start_utc: utc(wall0),
        };
    }
    if let Some((c, at)) = last_coverage {
        r.coverage = Some(CoverageFigures {
            covered_cells: c.covered_cells,
            total_cells: c.total_cells,
            fraction: c.fraction(),
            free_cells: c.free_ground.free_cells,
            free_cells_covered: c.free_ground.covered_cells,
            fraction_of_free: c.free_ground.fraction(),
            at_sim_s: at,
        });
        for pu in &c.per_uav {
            let u = uavs.entry(pu.uav).or_default();
            u.covered_cells = Some(pu.covered_cells);
            u.region_cells = Some(pu.region_cells);
        }
    }
    for (id, u) in uavs.iter_mut() {
        u.uav = *id;
        for f in &mut u.failsafe {
            f.wall_s = (f.wall_s - wall0 as f64) / 1e9;
        }
        for a in &mut u.readmitted {
            a.wall_s = (a.wall_s - wall0 as f64) / 1e9;
        }
        if let Some(t) = last_telemetry.get(id) {
            u.final_state = state_name(t.state);
            u.final_position = Some(t.position);
            u.distance_m = t.distance_m;
            u.energy_j = t.energy_j;
            u.battery = t.battery;
            u.min_clearance_m = (t.min_clearance_m.is_finite() && t.min_clearance_m < f64::MAX)
                .then_some(t.min_clearance_m);
            if let Some(s) = &t.step {
                r.dropped.insert(sender::uav(*id), s.dropped.clone());
                u.local_replans = s.replans;
                u.collisions = s.collisions;
                u.stop_turns = s.stop_turns;
                u.max_turn_rad = s.max_turn_rad;
            }
        } else {
            u.final_state = "no telemetry".into();
        }
        r.replans.local += u.local_replans;
    }
    if let Some(m) = &r.mission.summary {
        r.dropped
            .insert(sender::COORDINATOR.to_string(), m.dropped.clone());
    }
    r.uavs = uavs.into_values().collect();
    r.replans.planning_records = planners.into_values().collect();
    r.latency = latency(&log.messages);
    r
}

/// `YYYY-MM-DD hh:mm:ss UTC` of a Unix time in ns.
fn utc(ns: u64) -> String {
    let secs = (ns / 1_000_000_000) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil from days (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

fn kb(bytes: u64) -> String {
    if bytes >= 10 << 20 {
        format!("{:.1} MiB", bytes as f64 / (1 << 20) as f64)
    } else if bytes >= 1 << 10 {
        format!("{:.1} KiB", bytes as f64 / 1024.0)
    } else {
        format!("{bytes} B")
    }
}

pub(crate) fn stats_text(s: &Option<Stats>) -> String {
    match s {
        None => "none".into(),
        Some(s) => format!(
            "n {}, median {:.2} ms, p99 {:.2} ms, max {:.2} ms",
            s.count, s.median, s.p99, s.max
        ),
    }
}

/// The latency figures as text (also `agrifleet bench latency`).
pub fn latency_text(l: &Latency) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "sensed -> applied latency (ObstacleReport header wall time -> each ReportApplied header wall time)"
    );
    let _ = writeln!(
        s,
        "  {} obstacle reports, {} applied by some agent; {} applications ({} made the agent replan), {} naming reports not in the log",
        l.reports, l.reports_applied, l.applications, l.replanned, l.unmatched_applications
    );
    let missed: BTreeSet<&str> = l.not_applied.iter().map(|n| n.report.as_str()).collect();
    let _ = writeln!(
        s,
        "  {} of {} reports a tick barrier named were applied by every peer of that tick",
        l.named_by_a_barrier - missed.len() as u64,
        l.named_by_a_barrier
    );
    for n in &l.not_applied {
        let _ = writeln!(
            s,
            "    {} not applied by uav-{} (tick {}): {}",
            n.report, n.uav, n.tick, n.why
        );
    }
    let _ = writeln!(s, "  all applications     {}", stats_text(&l.all_ms));
    let _ = writeln!(s, "  direct from the peer {}", stats_text(&l.direct_ms));
    let _ = writeln!(
        s,
        "  via a field update   {}",
        stats_text(&l.via_field_update_ms)
    );
    if !l.slowest.is_empty() {
        let _ = writeln!(s, "  slowest applications:");
        for a in &l.slowest {
            let _ = writeln!(
                s,
                "    {:>8.2} ms  {} (sent at t = {:.2} s) applied by {}{}{}{}",
                a.ms,
                a.report,
                a.report_sim_s,
                a.applied_by,
                if a.replanned { ", replanned" } else { "" },
                if a.via_field_update {
                    ", via a field update"
                } else {
                    ""
                },
                a.log
                    .as_ref()
                    .map_or(String::new(), |l| format!(", in {l}"))
            );
        }
    }
    s
}

/// The inspection as the text `agrifleet inspect` prints.
pub fn to_text(r: &Inspection) -> String {
    let mut s = String::new();
    let state = if r.complete {
        "complete".to_string()
    } else {
        format!(
            "INCOMPLETE: the recorder did not finish the file; read up to its last complete chunk{}",
            r.stopped_by
                .as_ref()
                .map_or(String::new(), |e| format!(" (stopped by: {e})"))
        )
    };
    let _ = writeln!(s, "log          {} ({}, {state})", r.file, kb(r.file_bytes));
    let meta = |k: &str| r.metadata.get(k).cloned().unwrap_or_else(|| "?".into());
    let _ = writeln!(
        s,
        "fleet        {} (protocol {}, {})",
        meta("fleet"),
        meta("protocol_version"),
        meta("recorder")
    );
    if let Some(sc) = &r.scenario {
        let _ = writeln!(s, "scenario     {sc}");
    }
    let _ = writeln!(
        s,
        "messages     {} wire ({} undecodable), {} Foxglove, from {} senders",
        r.wire_messages,
        r.undecodable_messages,
        r.foxglove_messages,
        r.messages_by_sender.len()
    );
    if let Some(e) = &r.epoch {
        let _ = writeln!(
            s,
            "epoch        {e}; {}",
            if r.set_aside.is_empty() {
                "every logged message is of it".to_string()
            } else {
                format!(
                    "{} logged messages set aside as the fleet drops them ({})",
                    protocol::guard::total(&r.set_aside),
                    protocol::guard::describe(&r.set_aside)
                )
            }
        );
    }
    let t = &r.time;
    let _ = writeln!(
        s,
        "time         sim {:.2} .. {:.2} s ({:.2} s); wall {:.2} s from {}",
        t.sim_start_s,
        t.sim_end_s,
        t.sim_end_s - t.sim_start_s,
        t.wall_span_s,
        t.wall_start_utc
    );
    let _ = writeln!(
        s,
        "mission      {}{}",
        r.mission.phase.to_uppercase(),
        r.mission
            .failure
            .as_ref()
            .map_or(String::new(), |f| format!(": {f}"))
    );
    if let Some(m) = &r.mission.summary {
        let _ = writeln!(
            s,
            "  summary    coverage {:.4} (free ground {:.4}), {} collisions, min clearance {}, max turn {:.3} rad, {} replans, {} obstacle reports, {:.1} s simulated in {:.1} s",
            m.coverage_fraction,
            m.coverage_fraction_of_free,
            m.collisions,
            if m.min_clearance_m.is_finite() && m.min_clearance_m < f64::MAX {
                format!("{:.2} m", m.min_clearance_m)
            } else {
                "-".into()
            },
            m.max_turn_rad,
            m.replans,
            m.obstacle_reports,
            m.sim_duration_s,
            m.wall_s
        );
    }
    if !r.dropped.is_empty() {
        let total: u64 = r.dropped.values().map(protocol::guard::total).sum();
        let detail: Vec<String> = r
            .dropped
            .iter()
            .filter(|(_, d)| !d.is_empty())
            .map(|(who, d)| format!("{who}: {}", protocol::guard::describe(d)))
            .collect();
        let _ = writeln!(
            s,
            "dropped      {total} messages from the bus{}",
            if detail.is_empty() {
                " by any process".to_string()
            } else {
                format!(" ({})", detail.join("; "))
            }
        );
    }
    match &r.coverage {
        Some(c) => {
            let _ = writeln!(
                s,
                "coverage     {} of {} reachable cells of G' ({:.4}); free ground {} of {} cells of G ({:.4}); at t = {:.2} s",
                c.covered_cells,
                c.total_cells,
                c.fraction,
                c.free_cells_covered,
                c.free_cells,
                c.fraction_of_free,
                c.at_sim_s
            );
        }
        None => {
            let _ = writeln!(s, "coverage     no coverage message");
        }
    }
    let records: Vec<String> = r
        .replans
        .planning_records
        .iter()
        .map(|p| format!("{} {}", p.planner, p.calls))
        .collect();
    let _ = writeln!(
        s,
        "replans      {} local (ID*), {} global (EGA remainder calls; {} sent a new plan); planning records: {}",
        r.replans.local,
        r.replans.global_calls,
        r.replans.global_plans,
        if records.is_empty() {
            "none".into()
        } else {
            records.join(", ")
        }
    );
    let o = &r.obstacles;
    let _ = writeln!(
        s,
        "obstacles    {} reports ({} static, {} moving; {} cells blocked, {} freed); {} field updates (version {}; {} cells blocked, {} freed)",
        o.reports,
        o.static_reports,
        o.moving_reports,
        o.cells_added,
        o.cells_cleared,
        o.field_updates,
        o.final_field_version,
        o.field_cells_added,
        o.field_cells_cleared
    );
    s.push('\n');
    s.push_str(&latency_text(&r.latency));
    s.push('\n');
    let _ = writeln!(
        s,
        "{:<7} {:<10} {:>10} {:>11} {:>7} {:>13} {:>6} {:>7} {:>7} {:>8} {:>10}",
        "uav",
        "state",
        "distance m",
        "energy J",
        "battery",
        "covered",
        "local",
        "global",
        "reports",
        "clear m",
        "telemetry"
    );
    for u in &r.uavs {
        let covered = match (u.covered_cells, u.region_cells) {
            (Some(c), Some(t)) => format!("{c}/{t}"),
            (Some(c), None) => c.to_string(),
            _ => "-".into(),
        };
        let _ = writeln!(
            s,
            "{:<7} {:<10} {:>10.1} {:>11.0} {:>7.3} {:>13} {:>6} {:>7} {:>7} {:>8} {:>10}",
            format!("uav-{}", u.uav),
            u.final_state,
            u.distance_m,
            u.energy_j,
            u.battery,
            covered,
            u.local_replans,
            u.global_replans,
            u.obstacle_reports,
            u.min_clearance_m
                .map_or("-".to_string(), |c| format!("{c:.2}")),
            u.telemetry_messages
        );
    }
    if r.uavs.iter().any(|u| u.climbs > 0) {
        s.push_str("\nclimbs over machinery (the last resort, docs/SAFETY.md)\n");
        for u in r.uavs.iter().filter(|u| u.climbs > 0) {
            let _ = writeln!(
                s,
                "  uav-{:<3} {} climb{}, up to {:.2} m (flies at {:.2} m)",
                u.uav,
                u.climbs,
                if u.climbs == 1 { "" } else { "s" },
                u.max_altitude_m.unwrap_or(f64::NAN),
                u.flight_altitude_m.unwrap_or(f64::NAN)
            );
        }
    }
    if r.uavs.iter().any(|u| !u.failsafe.is_empty()) {
        s.push_str("\nfailsafe (the coordinator was lost)\n");
        for u in &r.uavs {
            for f in &u.failsafe {
                let _ = writeln!(
                    s,
                    "  uav-{:<3} {:<10} sim {:>8.2} s  wall +{:>7.2} s  at ({:.1}, {:.1}){}",
                    u.uav,
                    f.state,
                    f.sim_s,
                    f.wall_s,
                    f.position[0],
                    f.position[1],
                    f.from_start_m
                        .map_or(String::new(), |d| format!("  {d:.1} m from its start"))
                );
            }
        }
    }
    if r.uavs.iter().any(|u| !u.readmitted.is_empty()) {
        s.push_str("\nre-admitted (a restarted agent, or one given up and back)\n");
        for u in &r.uavs {
            for a in &u.readmitted {
                let _ = writeln!(
                    s,
                    "  uav-{:<3} from tick {:<6} sim {:>8.2} s  wall +{:>7.2} s  at ({:.1}, {:.1})  field version {}",
                    u.uav, a.tick, a.sim_s, a.wall_s, a.position[0], a.position[1], a.field_version
                );
            }
        }
    }
    s.push('\n');
    let width = r
        .topics
        .iter()
        .map(|t| t.topic.len())
        .max()
        .unwrap_or(5)
        .max(5);
    let _ = writeln!(
        s,
        "{:<width$}  {:<26} {:>9} {:>11}",
        "topic", "schema", "messages", "bytes"
    );
    for t in &r.topics {
        let _ = writeln!(
            s,
            "{:<width$}  {:<26} {:>9} {:>11}",
            t.topic, t.schema, t.messages, t.bytes
        );
    }
    s
}

/// Runs `agrifleet inspect`.
pub fn run(args: &InspectArgs) -> Result<ExitCode> {
    let log = load(&args.log)?;
    let report = inspect(&log);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", to_text(&report));
    }
    if let Some(path) = &args.tracks {
        std::fs::write(path, tracks_csv(&log))
            .with_context(|| format!("cannot write {}", path.display()))?;
        if !args.json {
            println!("\nwrote {}", path.display());
        }
    }
    if let Some(svg) = &args.svg {
        let text = render_svg(&log, 1000.0);
        std::fs::write(svg, text).with_context(|| format!("cannot write {}", svg.display()))?;
        if !args.json {
            println!("\nwrote {}", svg.display());
        }
    }
    if !log.complete {
        eprintln!(
            "warning: {} is incomplete (its recorder did not finish it); the figures above cover its complete chunks only",
            args.log.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The tracks `inspect --tracks` writes: a CSV header, then one row per telemetry
/// message that closes a tick, sorted by UAV and tick. Floats use Rust's shortest
/// round-trip form, so equal text means equal bits.
pub fn tracks_csv(log: &LoadedLog) -> String {
    let mut rows: BTreeMap<(UavId, u64), String> = BTreeMap::new();
    for m in &log.messages {
        let Body::Telemetry(t) = &m.envelope.body else {
            continue;
        };
        let Some(s) = &t.step else { continue };
        if s.last {
            continue;
        }
        let row = format!(
            "{},{},{},{},{},{},{},{},{:?},{},{},{},{},{},{},{},{},{},{},{},{}",
            t.uav,
            s.tick,
            m.envelope.header.sim_time_s,
            t.position[0],
            t.position[1],
            t.heading_rad,
            t.velocity[0],
            t.velocity[1],
            t.state,
            t.plan_version,
            t.progress_m,
            t.distance_m,
            t.energy_j,
            t.battery,
            t.min_clearance_m,
            t.covered.cell_count(),
            s.collisions,
            s.replans,
            s.obstacle_reports,
            s.stop_turns,
            s.max_turn_rad,
        );
        rows.insert((t.uav, s.tick), row);
    }
    let mut out = String::from(
        "uav,tick,sim_s,x_m,y_m,heading_rad,vx_mps,vy_mps,state,plan_version,progress_m,\
         distance_m,energy_j,battery,min_clearance_m,covered_cells,collisions,replans,\
         obstacle_reports,stop_turns,max_turn_rad\n",
    );
    for row in rows.values() {
        out.push_str(row);
        out.push('\n');
    }
    out
}

// ---------------------------------------------------------------------------------
// SVG
// ---------------------------------------------------------------------------------

const REGION: [&str; 12] = [
    "#8dd3c7", "#ffffb3", "#bebada", "#fb8072", "#80b1d3", "#fdb462", "#b3de69", "#fccde5",
    "#d9d9d9", "#bc80bd", "#ccebc5", "#ffed6f",
];
const TRACK: [&str; 6] = [
    "#1b5e20", "#0d47a1", "#b71c1c", "#4a148c", "#e65100", "#004d40",
];

/// The picture `inspect --svg` draws, about `width_px` wide: the known field (the
/// first field map) with the cells later field updates blocked or freed, each UAV's
/// region (its latest plan's), every planned route (the first plan solid, later
/// versions dashed), the flown tracks (telemetry positions), and the cells obstacle
/// reports named (red squares static, orange moving). North is up.
pub fn render_svg(log: &LoadedLog, width_px: f64) -> String {
    let mut map: Option<FieldMap> = None;
    let mut base: Option<Vec<u8>> = None;
    let mut plans: BTreeMap<UavId, Vec<&Plan>> = BTreeMap::new();
    let mut tracks: BTreeMap<UavId, Vec<[f64; 2]>> = BTreeMap::new();
    let mut reported_static = Region::new();
    let mut reported_moving = Region::new();
    for m in &log.messages {
        match &m.envelope.body {
            Body::FieldMap(f) if f.validate().is_ok() && map.is_none() => {
                base = Some(f.cells.clone());
                map = Some(f.clone());
            }
            Body::FieldUpdate(u) => {
                if let Some(mp) = &mut map {
                    mp.apply(u);
                }
            }
            Body::Plan(p) => plans.entry(p.uav).or_default().push(p),
            Body::Telemetry(t) => {
                let tr = tracks.entry(t.uav).or_default();
                if tr.last() != Some(&t.position) {
                    tr.push(t.position);
                }
            }
            Body::ObstacleReport(o) => match o.motion {
                ObstacleMotion::Static => reported_static = reported_static.union(&o.added),
                ObstacleMotion::Moving { .. } => reported_moving = reported_moving.union(&o.added),
            },
            _ => {}
        }
    }
    // Extent: the field map's, else the bounding box of everything drawn.
    let (ew, eh, cell) = match &map {
        Some(m) => (
            m.width as f64 * m.cell_size_m,
            m.height as f64 * m.cell_size_m,
            m.cell_size_m,
        ),
        None => {
            let pts = tracks
                .values()
                .flatten()
                .chain(plans.values().flatten().flat_map(|p| p.route.iter()));
            let (mut w, mut h) = (1.0f64, 1.0f64);
            for p in pts {
                w = w.max(p[0]);
                h = h.max(p[1]);
            }
            (w * 1.05, h * 1.05, 1.0)
        }
    };
    let scale = width_px / ew.max(1e-9);
    let uav_count = plans
        .keys()
        .chain(tracks.keys())
        .collect::<BTreeSet<_>>()
        .len();
    let legend_h = 50.0 + uav_count.div_ceil(8).max(1) as f64 * 18.0;
    let (w, h) = (ew * scale, eh * scale);
    let s = cell * scale;
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{:.0}" viewBox="0 0 {w:.2} {:.2}" font-family="sans-serif">"#,
        h + legend_h,
        h + legend_h
    );
    let _ = writeln!(
        out,
        r##"<rect x="0" y="0" width="{w:.2}" height="{:.2}" fill="#ffffff"/>"##,
        h + legend_h
    );
    let y_of = |y_m: f64| h - y_m * scale;
    // Regions: each UAV's latest plan region.
    for (uav, ps) in &plans {
        if let Some(p) = ps.last() {
            let colour = REGION[*uav as usize % REGION.len()];
            let mut d = String::new();
            for sp in p.region.spans() {
                let _ = write!(
                    d,
                    "M{:.2} {:.2}h{:.2}v{:.2}h{:.2}z",
                    sp.x0 as f64 * s,
                    y_of((sp.y + 1) as f64 * cell),
                    (sp.x1 - sp.x0 + 1) as f64 * s,
                    s,
                    -((sp.x1 - sp.x0 + 1) as f64 * s)
                );
            }
            let _ = writeln!(
                out,
                r#"<path d="{d}" fill="{colour}" fill-opacity="0.55"><title>region of uav-{uav} (plan v{})</title></path>"#,
                p.plan_version
            );
        }
    }
    // Obstacles: known at the start (dark), blocked later (purple), freed later (grey
    // outline).
    if let (Some(m), Some(base)) = (&map, &base) {
        let wcells = m.width as usize;
        for (value_of, fill) in [
            (0u8, "#333333"), // known obstacle
            (1u8, "#7b1fa2"), // blocked by a field update
            (2u8, "#bdbdbd"), // freed by a field update
        ] {
            let class = |i: usize| -> Option<u8> {
                let (b, n) = (base.get(i)?, m.cells.get(i)?);
                match (*b, *n) {
                    (FieldMap::OBSTACLE, FieldMap::OBSTACLE) => Some(0),
                    (FieldMap::FREE, FieldMap::OBSTACLE) => Some(1),
                    (FieldMap::OBSTACLE, FieldMap::FREE) => Some(2),
                    _ => None,
                }
            };
            let mut d = String::new();
            for y in 0..m.height as usize {
                let mut x = 0;
                while x < wcells {
                    if class(y * wcells + x) != Some(value_of) {
                        x += 1;
                        continue;
                    }
                    let x0 = x;
                    while x < wcells && class(y * wcells + x) == Some(value_of) {
                        x += 1;
                    }
                    let _ = write!(
                        d,
                        "M{:.2} {:.2}h{:.2}v{:.2}h{:.2}z",
                        x0 as f64 * s,
                        y_of((y + 1) as f64 * cell),
                        (x - x0) as f64 * s,
                        s,
                        -((x - x0) as f64 * s)
                    );
                }
            }
            if !d.is_empty() {
                let _ = writeln!(out, r#"<path d="{d}" fill="{fill}"/>"#);
            }
        }
    }
    // Reported cells: outlined squares.
    let stroke = (0.12 * s).clamp(0.4, 2.0);
    for (region, colour, what) in [
        (&reported_static, "#d50000", "static"),
        (&reported_moving, "#ff9100", "moving"),
    ] {
        let mut d = String::new();
        for sp in region.spans() {
            let _ = write!(
                d,
                "M{:.2} {:.2}h{:.2}v{:.2}h{:.2}z",
                sp.x0 as f64 * s,
                y_of((sp.y + 1) as f64 * cell),
                (sp.x1 - sp.x0 + 1) as f64 * s,
                s,
                -((sp.x1 - sp.x0 + 1) as f64 * s)
            );
        }
        if !d.is_empty() {
            let _ = writeln!(
                out,
                r#"<path d="{d}" fill="{colour}" fill-opacity="0.35" stroke="{colour}" stroke-width="{stroke:.2}"><title>cells reported by obstacle reports ({what})</title></path>"#
            );
        }
    }
    let polyline = |pts: &mut dyn Iterator<Item = [f64; 2]>| {
        let mut d = String::new();
        for p in pts {
            let _ = write!(d, "{:.2},{:.2} ", p[0] * scale, y_of(p[1]));
        }
        d
    };
    // Planned routes.
    let route_w = (0.18 * s).clamp(0.6, 2.5);
    for (uav, ps) in &plans {
        let colour = TRACK[*uav as usize % TRACK.len()];
        for (k, p) in ps.iter().enumerate() {
            let dash = if k == 0 {
                String::new()
            } else {
                format!(
                    r#" stroke-dasharray="{:.2} {:.2}""#,
                    4.0 * route_w,
                    2.0 * route_w
                )
            };
            let _ = writeln!(
                out,
                r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-opacity="0.45" stroke-width="{route_w:.2}"{dash}><title>uav-{uav} plan v{} ({:?}, {:.1} m)</title></polyline>"#,
                polyline(&mut p.route.iter().copied()),
                p.plan_version,
                p.reason,
                p.length_m
            );
        }
    }
    // Flown tracks.
    let track_w = (0.3 * s).clamp(1.0, 3.5);
    for (uav, tr) in &tracks {
        let colour = TRACK[*uav as usize % TRACK.len()];
        let _ = writeln!(
            out,
            r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="{track_w:.2}" stroke-linejoin="round"><title>uav-{uav} flown track</title></polyline>"#,
            polyline(&mut tr.iter().copied())
        );
        if let (Some(a), Some(b)) = (tr.first(), tr.last()) {
            let r0 = (1.5 * track_w).max(3.0);
            let _ = writeln!(
                out,
                r##"<circle cx="{:.2}" cy="{:.2}" r="{r0:.2}" fill="{colour}"><title>uav-{uav} start</title></circle>"##,
                a[0] * scale,
                y_of(a[1])
            );
            let _ = writeln!(
                out,
                r##"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="#ffffff" stroke="{colour}" stroke-width="{:.2}"><title>uav-{uav} end</title></rect>"##,
                b[0] * scale - r0,
                y_of(b[1]) - r0,
                2.0 * r0,
                2.0 * r0,
                track_w * 0.6
            );
        }
    }
    // Legend: obstacle classes, then one entry per UAV (track and region colours).
    let ly = h + 8.0;
    let items: [(&str, &str); 5] = [
        ("#333333", "known obstacle"),
        ("#7b1fa2", "blocked by a field update"),
        ("#bdbdbd", "freed by a field update"),
        ("#d50000", "reported (static)"),
        ("#ff9100", "reported (moving)"),
    ];
    let col = w / 5.0;
    for (i, (c, label)) in items.iter().enumerate() {
        let x = 10.0 + i as f64 * col;
        let _ = writeln!(
            out,
            r##"<rect x="{x:.1}" y="{ly:.1}" width="12" height="12" fill="{c}"/><text x="{:.1}" y="{:.1}" font-size="12">{label}</text>"##,
            x + 16.0,
            ly + 10.5
        );
    }
    let uav_ids: Vec<UavId> = plans
        .keys()
        .chain(tracks.keys())
        .copied()
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let per_row = 8usize;
    for (i, uav) in uav_ids.iter().enumerate() {
        let x = 10.0 + (i % per_row) as f64 * (w / per_row as f64);
        let y = ly + 20.0 + (i / per_row) as f64 * 18.0;
        let _ = writeln!(
            out,
            r##"<rect x="{x:.1}" y="{y:.1}" width="12" height="12" fill="{}" fill-opacity="0.55"/><line x1="{x:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="3"/><text x="{:.1}" y="{:.1}" font-size="12">uav-{uav}</text>"##,
            REGION[*uav as usize % REGION.len()],
            y + 6.0,
            x + 12.0,
            y + 6.0,
            TRACK[*uav as usize % TRACK.len()],
            x + 16.0,
            y + 10.5
        );
    }
    let rows = uav_ids.len().div_ceil(per_row).max(1) as f64;
    let _ = writeln!(
        out,
        r##"<text x="10" y="{:.1}" font-size="12">thick: flown track (circle start, square end); thin: planned route (solid first plan, dashed replans); fill: region of the latest plan</text>"##,
        ly + 20.0 + rows * 18.0 + 10.0
    );
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::msg::{ObstacleMotion, ObstacleReport, Region, ReportApplied, Stamper};
    use protocol::topic::FleetId;

    fn logged(envelope: protocol::msg::Envelope) -> LogMessage {
        LogMessage {
            topic: String::new(),
            log_time_ns: envelope.header.wall_time_ns,
            publish_time_ns: envelope.header.wall_time_ns,
            payload: Vec::new(),
            envelope,
        }
    }

    #[test]
    fn latency_lists_the_slowest_applications_first() {
        let fleet = FleetId::new("t").expect("valid");
        let mut reporter = Stamper::new(&fleet, "uav-0").expect("valid");
        let report = reporter.stamp_at(
            12.5,
            1_000_000_000,
            ObstacleReport {
                reporter: 0,
                added: Region::new(),
                cleared: Region::new(),
                sensed_sim_s: 12.4,
                motion: ObstacleMotion::Static,
            },
        );
        let to = MessageRef::to(&report.header);
        let mut messages = vec![logged(report)];
        for (uav, delay_ms, replanned) in [(1, 2.0, false), (2, 7.5, true), (3, 0.5, false)] {
            let mut s = Stamper::new(&fleet, &format!("uav-{uav}")).expect("valid");
            messages.push(logged(s.stamp_at(
                12.5,
                1_000_000_000 + (delay_ms * 1e6) as u64,
                ReportApplied {
                    uav,
                    report: to.clone(),
                    via_field_version: None,
                    replanned,
                },
            )));
        }
        let l = latency(&messages);
        assert_eq!((l.reports, l.applications, l.replanned), (1, 3, 1));
        let order: Vec<(&str, f64)> = l
            .slowest
            .iter()
            .map(|a| (a.applied_by.as_str(), a.ms))
            .collect();
        assert_eq!(order, vec![("uav-2", 7.5), ("uav-1", 2.0), ("uav-3", 0.5)]);
        assert_eq!(l.slowest[0].report, "uav-0#0");
        assert!(l.slowest[0].replanned && !l.slowest[1].replanned);
        assert_eq!(l.slowest[0].report_sim_s, 12.5);
        assert!(
            latency_text(&l)
                .contains("7.50 ms  uav-0#0 (sent at t = 12.50 s) applied by uav-2, replanned")
        );

        // Two flights pooled: one sample of six, each application naming its log.
        let p = pooled(&[("a.mcap".into(), l.clone()), ("b.mcap".into(), l)]);
        assert_eq!((p.reports, p.applications, p.replanned), (2, 6, 2));
        let all = p.all_ms.clone().expect("applications");
        assert_eq!((all.count, all.median, all.max), (6, 2.0, 7.5));
        assert_eq!(p.slowest.len(), 6);
        assert_eq!(p.slowest[0].log.as_deref(), Some("a.mcap"));
        assert!(latency_text(&p).contains("applied by uav-2, replanned, in a.mcap"));
    }
}
