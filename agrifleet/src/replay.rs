//! `agrifleet replay F.mcap`: re-publishes a log's recorded bus onto a transport, and
//! `agrifleet replay --verify F.mcap`: re-runs every recorded planning call from its
//! recorded inputs and compares the outputs bit for bit.
//!
//! Replay publishes the exact recorded bytes on the recorded topics, paced by their
//! log times (the header wall times) divided by `--speed`, or as fast as the bus takes
//! them with `--fast`. `--fleet ID` re-publishes under another fleet's topics
//! (`agrifleet/<ID>/...`), so a replay never mixes with a live fleet; the headers
//! inside the bytes keep the recorded fleet id.
//!
//! Verification knows every planner that records calls: `ega.fleet` (inputs a
//! `FleetPlanInput`, outputs a `FleetPlan`, re-run with `plan_fleet`),
//! `ega.remainder` (a `RemainderCall`, outputs `Option<UavPlan>`,
//! `RemainderCall::rerun`) and `idstar.detour` (a `ReplanRequest`, outputs a
//! `ReplanOutcome`, `ReplanRequest::rerun`). Each re-run output is encoded with the
//! codec and compared with the recorded bytes; on a difference both are decoded and
//! the first differing fields are named. Calls are re-run in parallel.

use crate::cli::{BusArgs, TransportArg, ZenohModeArg};
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use protocol::log::{LogReader, ReplayOptions, ReplaySpeed};
use protocol::msg::{Body, UavId};
use protocol::topic::{FleetId, Pattern, Topic};
use protocol::transport::{LivelinessToken, LivelinessWatch, Subscription, Transport};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// `agrifleet replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The MCAP log.
    pub log: PathBuf,
    /// Instead of publishing: re-run every recorded planning call from its recorded
    /// inputs and compare the outputs bit for bit; exit non-zero on any difference.
    #[arg(long)]
    pub verify: bool,
    /// Threads to re-run calls on with --verify (default: every logical CPU).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print the --verify result as JSON.
    #[arg(long)]
    pub json: bool,
    /// Pace: the recorded gaps divided by X (1 = recorded pace, 10 = ten times faster).
    #[arg(long, default_value_t = 1.0, conflicts_with = "fast")]
    pub speed: f64,
    /// Publish as fast as the bus takes it (no pacing).
    #[arg(long)]
    pub fast: bool,
    /// Only topics matching this key expression (over the recorded topics), e.g.
    /// `agrifleet/*/telemetry/*`.
    #[arg(long)]
    pub topics: Option<String>,
    /// Seconds to wait between joining the bus and the first message, so that
    /// subscribers are connected before it.
    #[arg(long, default_value_t = 1.0)]
    pub delay: f64,
    /// Transport to publish on.
    #[arg(long, value_enum, default_value = "zenoh")]
    pub transport: TransportArg,
    /// Publish under this fleet id (`agrifleet/<ID>/...`). Default: the recorded
    /// id with `-replay` appended, so a replay never reaches the live fleet it was
    /// recorded from by accident; give the recorded id to replay onto it.
    #[arg(long)]
    pub fleet: Option<String>,
    /// zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// zenoh endpoint to connect to, e.g. `tcp/ground:7447` (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// zenoh session mode (default: peer).
    #[arg(long, value_enum)]
    pub mode: Option<ZenohModeArg>,
    /// zenoh JSON5 configuration file, applied before the options above.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// iceoryx2 file prefix (default: derived from the fleet id).
    #[arg(long)]
    pub iceoryx_prefix: Option<String>,
    /// Fleet keys from `agrifleet keys init`: replay as the `replay` identity over
    /// mutual TLS (endpoints `quic/HOST:PORT`).
    #[arg(long, value_name = "DIR")]
    pub keys: Option<PathBuf>,
}

/// Runs `agrifleet replay`.
pub fn run(args: &ReplayArgs) -> Result<ExitCode> {
    if args.verify {
        verify(args)
    } else {
        publish(args)
    }
}

// ---------------------------------------------------------------------------------
// publish
// ---------------------------------------------------------------------------------

/// A transport that publishes `agrifleet/<from>/...` topics as `agrifleet/<to>/...`.
struct Remap {
    inner: Arc<dyn Transport>,
    from: String,
    to: String,
}

impl Transport for Remap {
    fn backend(&self) -> protocol::transport::Backend {
        self.inner.backend()
    }

    fn publish(&self, topic: &Topic, payload: &[u8]) -> protocol::Result<()> {
        match topic.as_str().strip_prefix(&self.from) {
            Some(rest) => {
                let t = Topic::parse(&format!("{}{rest}", self.to))?;
                self.inner.publish(&t, payload)
            }
            None => self.inner.publish(topic, payload),
        }
    }

    fn subscribe(&self, pattern: &Pattern) -> protocol::Result<Subscription> {
        self.inner.subscribe(pattern)
    }

    fn subscribe_many(&self, patterns: &[Pattern]) -> protocol::Result<Subscription> {
        self.inner.subscribe_many(patterns)
    }

    fn subscribe_polled(&self, pattern: &Pattern) -> protocol::Result<Subscription> {
        self.inner.subscribe_polled(pattern)
    }

    fn subscribe_batched(
        &self,
        pattern: &Pattern,
        latency: std::time::Duration,
    ) -> protocol::Result<Subscription> {
        self.inner.subscribe_batched(pattern, latency)
    }

    fn declare_token(&self, key: &Topic) -> protocol::Result<LivelinessToken> {
        self.inner.declare_token(key)
    }

    fn watch_liveliness(&self, pattern: &Pattern) -> protocol::Result<LivelinessWatch> {
        self.inner.watch_liveliness(pattern)
    }
}

fn publish(args: &ReplayArgs) -> Result<ExitCode> {
    let speed = if args.fast {
        ReplaySpeed::AsFastAsPossible
    } else if args.speed.is_finite() && args.speed > 0.0 {
        ReplaySpeed::Factor(args.speed)
    } else if args.speed == f64::INFINITY {
        ReplaySpeed::AsFastAsPossible
    } else {
        return Err(anyhow!(
            "--speed {}: give a positive factor (1 = recorded pace), or --fast",
            args.speed
        ));
    };
    let mut reader = crate::inspect::open_log(&args.log)?;
    let mut recovered: Option<tempfile::TempPath> = None;
    if !reader.is_complete() {
        // Replay what the complete chunks hold: recover them into a valid file first.
        let tmp = tempfile::Builder::new()
            .prefix("agrifleet-replay-")
            .suffix(".mcap")
            .tempfile()
            .context("cannot create a temporary file")?
            .into_temp_path();
        let rep = protocol::log::recover(&args.log, &tmp)
            .with_context(|| format!("cannot recover {}", args.log.display()))?;
        eprintln!(
            "warning: {} is incomplete; replaying the {} messages of its complete chunks",
            args.log.display(),
            rep.messages
        );
        reader = LogReader::open(&tmp)?;
        recovered = Some(tmp);
    }
    let recorded_fleet = reader
        .metadata()
        .get("fleet")
        .cloned()
        .or_else(|| first_fleet(&reader))
        .ok_or_else(|| anyhow!("{} names no fleet and holds no message", args.log.display()))?;
    let fleet_name = args
        .fleet
        .clone()
        .unwrap_or_else(|| own_fleet(&recorded_fleet));
    let fleet = FleetId::new(&fleet_name).with_context(|| format!("fleet id {fleet_name:?}"))?;
    let filter = args
        .topics
        .as_deref()
        .map(Pattern::parse)
        .transpose()
        .context("--topics")?;
    if args.transport == TransportArg::Zenoh
        && args.listen.is_empty()
        && args.connect.is_empty()
        && args.zenoh_config.is_none()
    {
        eprintln!(
            "warning: no --listen or --connect: this zenoh peer is reachable by nobody; give --connect tcp/HOST:PORT (a router or peer) or --listen tcp/0.0.0.0:PORT"
        );
    }
    let bus_args = BusArgs {
        transport: Some(args.transport),
        fleet: Some(fleet_name.clone()),
        listen: args.listen.clone(),
        connect: args.connect.clone(),
        mode: args.mode,
        zenoh_config: args.zenoh_config.clone(),
        lease_ms: None,
        iceoryx_prefix: args.iceoryx_prefix.clone(),
        keys: args.keys.clone(),
    };
    let bus = crate::fleet::open_bus(
        &bus_args,
        args.transport,
        &fleet,
        crate::keys::REPLAY,
        protocol::transport::zenoh::ZenohMode::Peer,
        16,
        Some(Duration::from_secs(10)),
    )?;
    let bus: Arc<dyn Transport> = if fleet_name != recorded_fleet {
        Arc::new(Remap {
            inner: bus,
            from: format!("agrifleet/{recorded_fleet}/"),
            to: format!("agrifleet/{fleet_name}/"),
        })
    } else {
        bus
    };
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let _ = signal_hook::flag::register(sig, stop.clone());
    }
    println!(
        "replaying {} onto {} as fleet {fleet_name}{} at {}",
        args.log.display(),
        match args.transport {
            TransportArg::Zenoh => "zenoh",
            TransportArg::Iceoryx2 => "iceoryx2",
        },
        if fleet_name != recorded_fleet {
            format!(" (recorded as {recorded_fleet})")
        } else {
            String::new()
        },
        match speed {
            ReplaySpeed::Factor(f) => format!("{f} x the recorded pace"),
            ReplaySpeed::AsFastAsPossible => "full speed".into(),
        }
    );
    std::thread::sleep(Duration::from_secs_f64(args.delay.clamp(0.0, 3600.0)));
    let stats = protocol::log::replay(
        &reader,
        bus.as_ref(),
        &ReplayOptions {
            speed,
            filter,
            stop: Some(stop.clone()),
        },
    )
    .context("replay failed")?;
    let wall = stats.wall.as_secs_f64();
    println!(
        "published {} messages ({} filtered out) spanning {:.2} s of log time in {:.2} s wall ({:.1} x){}",
        stats.published,
        stats.filtered,
        stats.log_span.as_secs_f64(),
        wall,
        if wall > 0.0 {
            stats.log_span.as_secs_f64() / wall
        } else {
            f64::INFINITY
        },
        if stop.load(Ordering::SeqCst) {
            "; interrupted"
        } else {
            ""
        }
    );
    // Let the last messages leave before the session closes.
    std::thread::sleep(Duration::from_millis(300));
    drop(bus);
    drop(recovered);
    Ok(ExitCode::SUCCESS)
}

fn first_fleet(reader: &LogReader) -> Option<String> {
    reader
        .messages()
        .ok()?
        .find_map(|m| m.ok().map(|m| m.envelope.header.fleet))
}

// ---------------------------------------------------------------------------------
// verify
// ---------------------------------------------------------------------------------

/// One recorded planning call.
struct Call {
    sender: String,
    planner: String,
    call_id: u64,
    uav: Option<UavId>,
    sim_time_s: f64,
    inputs: Vec<u8>,
    outputs: Vec<u8>,
    recorded_s: f64,
}

/// What re-running a call gave.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "verdict", rename_all = "snake_case")]
pub enum Verdict {
    /// The re-encoded outputs equal the recorded bytes.
    Match,
    /// They differ.
    Mismatch {
        /// Lengths and first differing byte.
        bytes: String,
        /// The first differing fields, `path: recorded X, re-run Y`.
        fields: Vec<String>,
        /// How many leaf fields differ (capped at 10 000).
        differing_fields: usize,
    },
    /// The recorded inputs or outputs do not decode as the planner's types.
    Undecodable {
        /// What failed.
        detail: String,
    },
    /// The planner returned an error on the recorded inputs.
    RerunFailed {
        /// Its error.
        detail: String,
    },
    /// No re-runner for this planner name.
    UnknownPlanner,
}

/// One call's result, as printed.
#[derive(Clone, Debug, Serialize)]
pub struct CallResult {
    /// Planner name.
    pub planner: String,
    /// Sender of the record.
    pub sender: String,
    /// Per-sender call id.
    pub call_id: u64,
    /// UAV planned for.
    pub uav: Option<UavId>,
    /// Simulated time of the record, seconds.
    pub sim_time_s: f64,
    /// Recorded call duration, seconds.
    pub recorded_s: f64,
    /// Re-run duration, seconds.
    pub rerun_s: f64,
    /// The verdict.
    #[serde(flatten)]
    pub verdict: Verdict,
}

/// Per planner counts.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PlannerTally {
    /// Planner name.
    pub planner: String,
    /// Calls.
    pub calls: usize,
    /// Reproduced bit for bit.
    pub matched: usize,
    /// Outputs differ.
    pub differed: usize,
    /// Undecodable records, re-run errors, unknown planner.
    pub errors: usize,
    /// Sum of re-run times, seconds.
    pub rerun_s: f64,
    /// Sum of recorded times, seconds.
    pub recorded_s: f64,
}

/// The fleet id a replay takes by default: the recorded one with `-replay`
/// appended, shortened to fit a fleet id, and never the recorded one itself.
fn own_fleet(recorded: &str) -> String {
    let max = protocol::topic::MAX_FLEET_ID_LEN;
    let with = |suffix: &str| {
        let keep: String = recorded.chars().take(max - suffix.len()).collect();
        format!("{keep}{suffix}")
    };
    let name = with("-replay");
    if name == recorded {
        with("-replay2")
    } else {
        name
    }
}

/// What `replay --verify` reports.
#[derive(Clone, Debug, Serialize)]
pub struct VerifyReport {
    /// The log.
    pub log: String,
    /// Whether the log is complete.
    pub log_complete: bool,
    /// Planning calls found.
    pub calls: usize,
    /// Threads used.
    pub threads: usize,
    /// Wall time of the verification, seconds.
    pub wall_s: f64,
    /// Per planner.
    pub planners: Vec<PlannerTally>,
    /// Every call that did not match.
    pub failures: Vec<CallResult>,
    /// The mission rebuilt from the log's inputs, when the log is a coordinator's (it
    /// names its epoch and holds the scenario).
    pub mission: Option<MissionCheck>,
    /// True when every call matched and the rebuilt mission's outputs equal the
    /// logged ones (and there was at least a readable log).
    pub ok: bool,
}

/// The coordinator's mission rebuilt from the agents' messages its log holds
/// ([`coordinator::mission::rebuild`]), each output compared with the logged one.
#[derive(Clone, Debug, Serialize)]
pub struct MissionCheck {
    /// Ticks rebuilt and closed.
    pub ticks: u64,
    /// Outputs compared, all equal up to `divergence`.
    pub outputs_compared: u64,
    /// The first difference, if any.
    pub divergence: Option<String>,
    /// Wall time of the rebuild, seconds.
    pub wall_s: f64,
}

/// Rebuilds the mission of a coordinator's log, if it is one: the messages the
/// fleet's checks admit (the epoch of its metadata), the scenario of its first
/// scenario text.
fn check_mission(path: &Path) -> Result<Option<MissionCheck>> {
    let started = Instant::now();
    let log = crate::inspect::load(path)?;
    if log.epoch.is_none() {
        return Ok(None);
    }
    let Some(text) = log.messages.iter().find_map(|m| match &m.envelope.body {
        Body::ScenarioText(s) => Some(s.clone()),
        _ => None,
    }) else {
        return Ok(None);
    };
    let scenario = scenarios::Scenario::parse(&text.text, &text.origin)
        .with_context(|| format!("the logged scenario {}", text.origin))?;
    let envelopes: Vec<_> = log.messages.into_iter().map(|m| m.envelope).collect();
    let r = coordinator::mission::rebuild::rebuild(scenario, &envelopes)
        .map_err(|e| anyhow!("rebuilding the mission: {e}"))?;
    Ok(Some(MissionCheck {
        ticks: r.ticks,
        outputs_compared: r.outputs_compared,
        divergence: r.divergence,
        wall_s: started.elapsed().as_secs_f64(),
    }))
}

fn rerun(call: &Call) -> Verdict {
    use coordinator::run::{EGA_FLEET_PLANNER, EGA_REMAINDER_PLANNER, RemainderCall};
    match call.planner.as_str() {
        EGA_FLEET_PLANNER => {
            check::<coordinator::FleetPlanInput, coordinator::FleetPlan, _>(call, |input| {
                coordinator::plan_fleet(input, None).map_err(|e| e.to_string())
            })
        }
        EGA_REMAINDER_PLANNER => {
            check::<RemainderCall, Option<coordinator::fleet::UavPlan>, _>(call, |c| {
                c.rerun().map_err(|e| e.to_string())
            })
        }
        drone_agent::run::IDSTAR_PLANNER => {
            check::<drone_agent::idstar::ReplanRequest, drone_agent::idstar::ReplanOutcome, _>(
                call,
                |r| r.rerun().map_err(|e| e.to_string()),
            )
        }
        _ => Verdict::UnknownPlanner,
    }
}

fn check<I, O, F>(call: &Call, f: F) -> Verdict
where
    I: DeserializeOwned,
    O: Serialize + DeserializeOwned,
    F: FnOnce(&I) -> Result<O, String>,
{
    let input: I = match protocol::codec::decode_value(&call.inputs) {
        Ok(i) => i,
        Err(e) => {
            return Verdict::Undecodable {
                detail: format!("inputs: {e}"),
            };
        }
    };
    let got = match f(&input) {
        Ok(o) => o,
        Err(e) => return Verdict::RerunFailed { detail: e },
    };
    let bytes = match protocol::codec::encode_value(&got) {
        Ok(b) => b,
        Err(e) => {
            return Verdict::RerunFailed {
                detail: format!("cannot encode the re-run outputs: {e}"),
            };
        }
    };
    if bytes == call.outputs {
        return Verdict::Match;
    }
    let first = bytes
        .iter()
        .zip(&call.outputs)
        .position(|(a, b)| a != b)
        .unwrap_or(bytes.len().min(call.outputs.len()));
    let byte_text = format!(
        "recorded {} bytes, re-run {} bytes, first difference at byte {first}",
        call.outputs.len(),
        bytes.len()
    );
    let recorded: O = match protocol::codec::decode_value(&call.outputs) {
        Ok(o) => o,
        Err(e) => {
            return Verdict::Undecodable {
                detail: format!("recorded outputs ({byte_text}): {e}"),
            };
        }
    };
    let (a, b) = (serde_json::to_value(&recorded), serde_json::to_value(&got));
    let (mut fields, mut count) = (Vec::new(), 0usize);
    if let (Ok(a), Ok(b)) = (a, b) {
        diff(
            &a,
            &b,
            &mut String::from("outputs"),
            &mut fields,
            &mut count,
        );
    }
    Verdict::Mismatch {
        bytes: byte_text,
        fields,
        differing_fields: count,
    }
}

const SHOWN_FIELDS: usize = 6;
const MAX_COUNTED: usize = 10_000;

fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 80 {
        let t: String = s.chars().take(77).collect();
        format!("{t}...")
    } else {
        s
    }
}

fn note(out: &mut Vec<String>, count: &mut usize, path: &str, what: String) {
    *count += 1;
    if out.len() < SHOWN_FIELDS {
        out.push(format!("{path}: {what}"));
    }
}

/// Walks two JSON values in step, noting the paths where they differ.
fn diff(a: &Value, b: &Value, path: &mut String, out: &mut Vec<String>, count: &mut usize) {
    if *count >= MAX_COUNTED {
        return;
    }
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                let len = path.len();
                let _ = write!(path, ".{k}");
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => diff(p, q, path, out, count),
                    (p, q) => note(
                        out,
                        count,
                        path,
                        format!(
                            "recorded {}, re-run {}",
                            p.map_or("absent".into(), short),
                            q.map_or("absent".into(), short)
                        ),
                    ),
                }
                path.truncate(len);
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            if x.len() != y.len() {
                note(
                    out,
                    count,
                    path,
                    format!("recorded {} elements, re-run {}", x.len(), y.len()),
                );
            }
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                let len = path.len();
                let _ = write!(path, "[{i}]");
                diff(p, q, path, out, count);
                path.truncate(len);
            }
        }
        (p, q) if p == q => {}
        (p, q) => note(
            out,
            count,
            path,
            format!("recorded {}, re-run {}", short(p), short(q)),
        ),
    }
}

fn collect_calls(reader: &LogReader) -> (Vec<Call>, Option<String>) {
    let mut calls = Vec::new();
    let mut stopped = None;
    let stream = match reader.raw_messages() {
        Ok(s) => s,
        Err(e) => return (calls, Some(e.to_string())),
    };
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                stopped = Some(e.to_string());
                break;
            }
        };
        if m.message_encoding != protocol::log::WIRE_MESSAGE_ENCODING
            || (m.schema_name != protocol::msg::MessageKind::PlanningRecord.schema_name()
                && !m.topic.contains("/planning/"))
        {
            continue;
        }
        let Ok(env) = protocol::codec::decode(&m.data) else {
            calls.push(Call {
                sender: String::from("?"),
                planner: String::from("?"),
                call_id: 0,
                uav: None,
                sim_time_s: f64::NAN,
                inputs: Vec::new(),
                outputs: Vec::new(),
                recorded_s: 0.0,
            });
            continue;
        };
        if let Body::PlanningRecord(p) = env.body {
            calls.push(Call {
                sender: env.header.sender,
                planner: p.planner,
                call_id: p.call_id,
                uav: p.uav,
                sim_time_s: env.header.sim_time_s,
                inputs: p.inputs,
                outputs: p.outputs,
                recorded_s: p.duration_s,
            });
        }
    }
    (calls, stopped)
}

fn cost_rank(planner: &str) -> u8 {
    match planner {
        coordinator::run::EGA_FLEET_PLANNER => 0,
        coordinator::run::EGA_REMAINDER_PLANNER => 1,
        _ => 2,
    }
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

fn verify(args: &ReplayArgs) -> Result<ExitCode> {
    let started = Instant::now();
    let reader = crate::inspect::open_log(&args.log)?;
    let complete = reader.is_complete();
    let (calls, stopped) = collect_calls(&reader);
    let threads = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()))
        .clamp(1, calls.len().max(1));
    // Costliest first, so the long fleet plan does not start last.
    let mut order: Vec<usize> = (0..calls.len()).collect();
    order.sort_by_key(|&i| (cost_rank(&calls[i].planner), i));
    let next = AtomicUsize::new(0);
    let mut results: Vec<Option<(Verdict, f64)>> = (0..calls.len()).map(|_| None).collect();
    // On stderr, drawn only on a terminal.
    let bar = indicatif::ProgressBar::new(calls.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "verifying {bar:40} {pos}/{len} planning calls ({elapsed}, {eta} left)",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&i) = order.get(k) else { break };
                        let call = &calls[i];
                        let t = Instant::now();
                        let verdict = if call.planner == "?" {
                            Verdict::Undecodable {
                                detail: "the planning record itself does not decode".into(),
                            }
                        } else {
                            // A planner that panics on its recorded inputs is a
                            // finding, not a reason to lose the other verdicts.
                            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| rerun(call)))
                                .unwrap_or_else(|p| Verdict::RerunFailed {
                                    detail: format!("the planner panicked: {}", panic_text(&*p)),
                                })
                        };
                        done.push((i, verdict, t.elapsed().as_secs_f64()));
                        bar.inc(1);
                    }
                    done
                })
            })
            .collect();
        for h in handles {
            match h.join() {
                Ok(done) => {
                    for (i, v, dt) in done {
                        results[i] = Some((v, dt));
                    }
                }
                Err(_) => {
                    // A planner panicked: its calls stay without a verdict below.
                }
            }
        }
    });
    bar.finish_and_clear();
    let mut tallies: BTreeMap<String, PlannerTally> = BTreeMap::new();
    let mut failures = Vec::new();
    for (call, r) in calls.iter().zip(results) {
        let (verdict, dt) = r.unwrap_or((
            Verdict::RerunFailed {
                detail: "the re-run panicked".into(),
            },
            0.0,
        ));
        let t = tallies.entry(call.planner.clone()).or_default();
        t.planner.clone_from(&call.planner);
        t.calls += 1;
        t.rerun_s += dt;
        t.recorded_s += call.recorded_s;
        match verdict {
            Verdict::Match => t.matched += 1,
            Verdict::Mismatch { .. } => t.differed += 1,
            _ => t.errors += 1,
        }
        if !matches!(verdict, Verdict::Match) {
            failures.push(CallResult {
                planner: call.planner.clone(),
                sender: call.sender.clone(),
                call_id: call.call_id,
                uav: call.uav,
                sim_time_s: call.sim_time_s,
                recorded_s: call.recorded_s,
                rerun_s: dt,
                verdict,
            });
        }
    }
    let mission = check_mission(&args.log)?;
    let report = VerifyReport {
        log: args.log.display().to_string(),
        log_complete: complete,
        calls: calls.len(),
        threads,
        wall_s: started.elapsed().as_secs_f64(),
        planners: tallies.into_values().collect(),
        ok: failures.is_empty() && mission.as_ref().is_none_or(|m| m.divergence.is_none()),
        mission,
        failures,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", verify_text(&report, stopped.as_deref()));
    }
    if !complete {
        eprintln!(
            "warning: {} is incomplete; verified the calls of its complete chunks",
            args.log.display()
        );
    }
    Ok(if report.ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn verify_text(r: &VerifyReport, stopped: Option<&str>) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "replay --verify {}: {} recorded planning calls, re-run on {} threads in {:.2} s{}",
        r.log,
        r.calls,
        r.threads,
        r.wall_s,
        if r.log_complete {
            String::new()
        } else {
            format!(
                " (INCOMPLETE log, read to its last complete chunk{})",
                stopped.map_or(String::new(), |e| format!(": {e}"))
            )
        }
    );
    for f in &r.failures {
        let who = format!(
            "{} call {} from {} (uav {}, sim {:.2} s)",
            f.planner,
            f.call_id,
            f.sender,
            f.uav.map_or("-".to_string(), |u| u.to_string()),
            f.sim_time_s
        );
        match &f.verdict {
            Verdict::Match => {}
            Verdict::Mismatch {
                bytes,
                fields,
                differing_fields,
            } => {
                let _ = writeln!(
                    s,
                    "DIFFERS  {who}: {bytes}; {differing_fields}{} fields differ",
                    if *differing_fields >= MAX_COUNTED {
                        "+"
                    } else {
                        ""
                    }
                );
                for field in fields {
                    let _ = writeln!(s, "           {field}");
                }
            }
            Verdict::Undecodable { detail } => {
                let _ = writeln!(s, "BROKEN   {who}: record does not decode: {detail}");
            }
            Verdict::RerunFailed { detail } => {
                let _ = writeln!(s, "FAILED   {who}: re-run failed: {detail}");
            }
            Verdict::UnknownPlanner => {
                let _ = writeln!(
                    s,
                    "UNKNOWN  {who}: no re-runner for planner {:?} (known: {}, {}, {})",
                    f.planner,
                    coordinator::run::EGA_FLEET_PLANNER,
                    coordinator::run::EGA_REMAINDER_PLANNER,
                    drone_agent::run::IDSTAR_PLANNER
                );
            }
        }
    }
    let _ = writeln!(
        s,
        "\n{:<16} {:>6} {:>8} {:>8} {:>7} {:>11} {:>10}",
        "planner", "calls", "matched", "differed", "errors", "recorded s", "re-run s"
    );
    for t in &r.planners {
        let _ = writeln!(
            s,
            "{:<16} {:>6} {:>8} {:>8} {:>7} {:>11.3} {:>10.3}",
            t.planner, t.calls, t.matched, t.differed, t.errors, t.recorded_s, t.rerun_s
        );
    }
    if r.mission.is_none() {
        let _ = writeln!(
            s,
            "\nmission          not rebuilt: the log names no mission epoch or holds no scenario (not a coordinator's log)"
        );
    }
    if let Some(m) = &r.mission {
        let _ = writeln!(
            s,
            "\nmission          rebuilt from the log's agent messages: {} ticks, {} outputs compared in {:.2} s: {}",
            m.ticks,
            m.outputs_compared,
            m.wall_s,
            m.divergence.as_ref().map_or(
                "every one equal to the logged one".to_string(),
                |d| format!("DIFFERS: {d}")
            )
        );
    }
    if r.ok {
        let _ = writeln!(
            s,
            "\nOK: every recorded planning call reproduced bit for bit{}{}",
            if r.calls == 0 {
                " (the log holds none)"
            } else {
                ""
            },
            if r.mission.is_some() {
                ", and so did the mission"
            } else {
                ""
            }
        );
    } else if r.failures.is_empty() {
        let _ = writeln!(
            s,
            "\nFAILED: the rebuilt mission differs from the logged one"
        );
    } else {
        let _ = writeln!(
            s,
            "\nFAILED: {} of {} calls did not reproduce",
            r.failures.len(),
            r.calls
        );
    }
    s
}

/// Runs `agrifleet recover`.
pub fn recover(args: &crate::cli::RecoverArgs) -> Result<ExitCode> {
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args
            .log
            .file_stem()
            .map_or_else(|| "log".into(), |s| s.to_string_lossy().into_owned());
        args.log.with_file_name(format!("{stem}.recovered.mcap"))
    });
    if out == args.log {
        bail!("--out must not be the log being recovered");
    }
    let rep = protocol::log::recover(&args.log, &out)
        .with_context(|| format!("cannot recover {}", args.log.display()))?;
    println!(
        "{}: {} messages on {} channels written to {}",
        args.log.display(),
        rep.messages,
        rep.channels,
        out.display()
    );
    match (rep.input_was_complete, rep.stopped_by) {
        (true, _) => println!("the log was complete already"),
        (false, Some(e)) => println!("the log ends in an incomplete part, dropped: {e}"),
        (false, None) => println!("the log had no summary; every chunk was readable"),
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::own_fleet;
    use protocol::topic::{FleetId, MAX_FLEET_ID_LEN};

    #[test]
    fn a_replay_fleet_is_a_valid_id_other_than_the_recorded_one() {
        let long = "a".repeat(MAX_FLEET_ID_LEN - "-replay".len()) + "-replay";
        for recorded in ["orchard-123", "single-uav-open-field-17081", long.as_str()] {
            let own = own_fleet(recorded);
            assert_ne!(own, recorded);
            assert!(FleetId::new(&own).is_ok(), "{own}");
        }
        assert_eq!(own_fleet("orchard-123"), "orchard-123-replay");
    }
}
