//! `agrifleet coordinator`, `agrifleet agent` and `agrifleet up`: the fleet as
//! processes on a bus.

use crate::check::load_scenario;
use crate::cli::{AgentArgs, BusArgs, CoordinatorArgs, TransportArg, UpArgs, ZenohModeArg};
use anyhow::{Context, Result, anyhow, bail};
use protocol::auth::FleetKey;
use protocol::guard::{EpochRule, Guard};
use protocol::msg::{AgentHello, Body, MissionPhase, Stamper, UavId};
use protocol::topic::{self, FleetId};
use protocol::transport::iceoryx2::IceoryxOptions;
use protocol::transport::zenoh::{ZenohMode, ZenohOptions};
use protocol::transport::{self, Transport, TransportConfig};
use scenarios::{Scenario, TransportKind};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// The fleet id: `--fleet`, else the scenario's, else its name.
fn fleet_id(bus: &BusArgs, scenario: Option<&Scenario>) -> Result<FleetId> {
    let id = match (&bus.fleet, scenario) {
        (Some(f), _) => f.clone(),
        (None, Some(s)) => s
            .transport()
            .fleet_id
            .clone()
            .unwrap_or_else(|| s.name().replace('_', "-")),
        (None, None) => bail!("give --fleet (or --scenario) so the agent knows its fleet's topics"),
    };
    FleetId::new(&id).with_context(|| format!("fleet id {id:?}"))
}

fn transport_kind(bus: &BusArgs, scenario: Option<&Scenario>) -> TransportArg {
    match (bus.transport, scenario) {
        (Some(t), _) => t,
        (None, Some(s)) => match s.transport().kind {
            TransportKind::Iceoryx2 => TransportArg::Iceoryx2,
            TransportKind::Zenoh => TransportArg::Zenoh,
        },
        (None, None) => TransportArg::Zenoh,
    }
}

/// iceoryx2 sizes every process of a fleet must agree on: enough subscribers per
/// topic for every agent, the coordinator, the recorder and a viewer. `role` is the
/// process's default zenoh mode, which says what it is (router: the coordinator,
/// peer: an agent).
fn iceoryx_options(bus: &BusArgs, fleet: &FleetId, uavs: usize, role: ZenohMode) -> IceoryxOptions {
    let mut o = match &bus.iceoryx_prefix {
        Some(p) => IceoryxOptions::with_prefix(p.clone()),
        None => IceoryxOptions::for_fleet(fleet),
    };
    let n = uavs.max(16);
    o.max_publishers = o.max_publishers.max(n + 4);
    o.max_subscribers = o.max_subscribers.max(2 * n + 8);
    o.max_nodes = o.max_nodes.max(8 * n + 32);
    if role == ZenohMode::Peer {
        // An agent watches only the coordinator, whose loss ends its flight anyway,
        // and each poll reads every node's details (docs/BENCHMARKS.md, "Figures
        // behind design choices"). The coordinator keeps the default to see agents go.
        o.liveliness_poll = AGENT_LIVELINESS_POLL;
    }
    o
}

/// Liveliness poll period of an agent over iceoryx2 (it still polls fast at first).
const AGENT_LIVELINESS_POLL: Duration = Duration::from_secs(2);

/// The fleet's message key when `--keys` names a keys folder: every message is then
/// sealed and every one received must be ([`protocol::auth`]), on any transport.
pub fn fleet_key(bus: &BusArgs) -> Result<Option<FleetKey>> {
    bus.keys.as_deref().map(crate::keys::fleet_key).transpose()
}

/// Opens the bus as `--transport` and the zenoh options say.
pub fn open_bus(
    bus: &BusArgs,
    kind: TransportArg,
    fleet: &FleetId,
    identity: &str,
    default_mode: ZenohMode,
    uavs: usize,
    connect_wait: Option<Duration>,
) -> Result<Arc<dyn Transport>> {
    let config = match kind {
        TransportArg::Zenoh => {
            let mut o = ZenohOptions {
                mode: Some(match bus.mode {
                    Some(ZenohModeArg::Peer) => ZenohMode::Peer,
                    Some(ZenohModeArg::Client) => ZenohMode::Client,
                    Some(ZenohModeArg::Router) => ZenohMode::Router,
                    None => default_mode,
                }),
                ..ZenohOptions::default()
            };
            if bus.zenoh_config.is_some() && bus.mode.is_none() {
                // A config file's own mode wins unless --mode says otherwise.
                o.mode = None;
            }
            o.listen = bus.listen.clone();
            o.connect = bus.connect.clone();
            o.lease_ms = bus.lease_ms;
            o.config_file = bus.zenoh_config.clone();
            if let Some(dir) = &bus.keys {
                o.tls = Some(crate::keys::load(dir, fleet.as_str(), identity)?);
                // The coordinator's file carries the fleet's access control.
                if o.config_file.is_none() && identity == crate::keys::COORDINATOR {
                    o.config_file = crate::keys::zenoh_config_file(dir, identity);
                    if bus.mode.is_none() {
                        o.mode = Some(default_mode);
                    }
                }
            }
            // Wait for a ground station that is not up yet rather than fail at once.
            o.connect_timeout_ms = connect_wait
                .filter(|_| !bus.connect.is_empty())
                .map(|d| d.as_millis().min(i64::MAX as u128) as i64);
            TransportConfig::Zenoh(o)
        }
        TransportArg::Iceoryx2 => {
            TransportConfig::Iceoryx2(iceoryx_options(bus, fleet, uavs, default_mode))
        }
    };
    let opened = transport::open(&config).context("cannot open the transport");
    if bus.keys.is_some() {
        // With keys a refused certificate looks like an unreachable peer here; the
        // other side logs the reason.
        return opened.context(
            "with --keys: is the peer up, dialled by a name its certificate holds \
             (keys init --host), and are both identities from the same fleet CA?",
        );
    }
    opened
}

fn transport_name(kind: TransportArg) -> &'static str {
    match kind {
        TransportArg::Zenoh => "zenoh",
        TransportArg::Iceoryx2 => "iceoryx2",
    }
}

/// A stop flag set by SIGINT / SIGTERM.
fn stop_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let _ = signal_hook::flag::register(sig, flag.clone());
    }
    flag
}

/// Limits a scenario's fleet to its first `n` UAVs.
fn limit_fleet(scenario: Scenario, n: Option<usize>) -> Result<Scenario> {
    match n {
        None => Ok(scenario),
        Some(n) => {
            let count = scenario.fleet().starts.len();
            if n == 0 || n > count {
                bail!(
                    "--agents {n}: {} has {count} UAV(s); fly 1 to {count} of them",
                    scenario.origin()
                );
            }
            Ok(scenario.with_fleet_size(n))
        }
    }
}

/// The shortest wait for peers a process takes.
const MIN_WAIT: Duration = Duration::from_millis(100);

/// A number of seconds from the command line: finite, at least 0, at most a day.
fn seconds(flag: &str, value: f64) -> Result<Duration> {
    if !(value.is_finite() && (0.0..=86_400.0).contains(&value)) {
        bail!("{flag} must be a number of seconds from 0 to 86400, not {value:?}");
    }
    Ok(Duration::from_secs_f64(value))
}

/// `agrifleet coordinator`.
pub fn coordinator(args: &CoordinatorArgs) -> Result<ExitCode> {
    // Before the bus starts its threads, so they inherit it.
    let short = protocol::sched::prefer_short_slices();
    tracing::debug!(short, "short time slices");
    let wait = seconds("--wait", args.wait)?.max(MIN_WAIT);
    let rejoin_grace = seconds("--rejoin-s", args.rejoin_s)?;
    let scenario = limit_fleet(load_scenario(&args.scenario)?, args.agents)?;
    let fleet = fleet_id(&args.bus, Some(&scenario))?;
    let kind = transport_kind(&args.bus, Some(&scenario));
    let bus = open_bus(
        &args.bus,
        kind,
        &fleet,
        crate::keys::COORDINATOR,
        ZenohMode::Router,
        scenario.fleet().starts.len(),
        Some(wait),
    )?;
    let mut cfg = coordinator::run::CoordinatorRunConfig::new(scenario, fleet.clone());
    cfg.key = fleet_key(&args.bus)?;
    cfg.log = args.log.clone();
    cfg.report = args.report.clone();
    if let Some(step) = args.step {
        cfg.step_s = step;
    }
    if let Some(f) = args.time_factor {
        cfg.time_factor = f;
    }
    cfg.wait_timeout = wait;
    cfg.rejoin_grace = rejoin_grace;
    cfg.transport_name = transport_name(kind).into();
    cfg.access_denials = Some(crate::acl::denials());
    if let Some(path) = &args.resume {
        if args.log.as_deref() == Some(path.as_path()) {
            bail!(
                "--log {} is the log to resume from: give the resumed coordinator a log of its own",
                path.display()
            );
        }
        cfg.resume = Some(Arc::new(read_resume(path, &fleet)?));
    }
    // Kept alive to the end of the mission: dropping it stops the server.
    let live = match args.live {
        Some(addr) => {
            if cfg.log.is_none() {
                bail!("--live serves what the coordinator records: give --log FILE too");
            }
            let view = Arc::new(protocol::log::LiveView::start(addr)?);
            tracing::info!(
                "live view on ws://{} (Foxglove: Open connection)",
                view.addr()
            );
            cfg.live = Some(view.clone());
            Some(view)
        }
        None => None,
    };
    tracing::info!(
        fleet = fleet.as_str(),
        transport = cfg.transport_name,
        "coordinator up"
    );
    // A bar on a terminal; in a log file (as under `up`), a line every 5 s instead.
    let bar = std::io::IsTerminal::is_terminal(&std::io::stderr()).then(coordinator_bar);
    if let Some(bar) = &bar {
        let bar = bar.clone();
        cfg.on_progress = Some(coordinator::run::OnProgress(Arc::new(move |p| {
            bar.set_length(p.to_cover.max(1));
            bar.set_position(p.covered.min(p.to_cover));
            bar.set_message(format!("sim {:.0} s, {} UAVs flying", p.sim_s, p.live));
        })));
    }
    let stop = stop_flag();
    let result = coordinator::run::run(bus, &cfg, &stop);
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let report = result?;
    drop(live);
    tracing::info!(
        outcome = report.outcome,
        coverage = report.coverage_fraction,
        "coordinator done"
    );
    Ok(if report.outcome == "completed" {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// The wire messages of a coordinator's log, read to its last complete chunk (a
/// killed coordinator's log ends in a torn one), and the epoch it names.
fn read_resume(path: &Path, fleet: &FleetId) -> Result<coordinator::run::Resume> {
    let reader = crate::inspect::open_log(path)?;
    let metadata = reader.metadata();
    let epoch = metadata
        .get(protocol::log::EPOCH_KEY)
        .and_then(|e| u64::from_str_radix(e.trim_start_matches("0x"), 16).ok())
        .ok_or_else(|| {
            anyhow!(
                "{} names no mission epoch: it is not a coordinator's log",
                path.display()
            )
        })?;
    if metadata.get("fleet").map(String::as_str) != Some(fleet.as_str()) {
        bail!(
            "{} is a log of fleet {:?}, not of {fleet}",
            path.display(),
            metadata.get("fleet")
        );
    }
    let mut messages = Vec::new();
    for m in reader
        .raw_messages()
        .with_context(|| format!("{} is not an MCAP file", path.display()))?
    {
        let Ok(m) = m else {
            tracing::warn!(log = %path.display(), "the log ends in a torn chunk; resuming from the chunks before it");
            break;
        };
        if m.message_encoding == protocol::log::WIRE_MESSAGE_ENCODING {
            messages.push((m.topic, m.data));
        }
    }
    Ok(coordinator::run::Resume {
        origin: path.display().to_string(),
        epoch,
        messages,
    })
}

/// An agent's zenoh mode when `--mode` does not say: a client of the router it
/// connects to, or a peer when it connects to nothing. zenoh peers do not forward for
/// each other, so a peer that connects to the coordinator's router without a socket
/// of its own hears no other agent: its peers' obstacle reports never arrive and the
/// fleet waits at the first tick barrier that names one. That is refused.
fn agent_mode(bus: &BusArgs) -> Result<ZenohMode> {
    let configured = bus.zenoh_config.is_some();
    match bus.mode {
        Some(ZenohModeArg::Peer)
            if !bus.connect.is_empty() && bus.listen.is_empty() && !configured =>
        {
            Err(anyhow!(
                "an agent in zenoh peer mode that connects to {} must also --listen: zenoh \
                 peers do not forward for each other, so without a socket of its own it hears \
                 no other agent (their obstacle reports never arrive and the fleet stalls). \
                 Use --mode client to go through the coordinator's router, or add --listen \
                 tcp/0.0.0.0:0",
                bus.connect.join(", ")
            ))
        }
        None if !bus.connect.is_empty() && bus.listen.is_empty() && !configured => {
            Ok(ZenohMode::Client)
        }
        _ => Ok(ZenohMode::Peer),
    }
}

/// `agrifleet agent`.
pub fn agent(args: &AgentArgs) -> Result<ExitCode> {
    let wait = seconds("--wait", args.wait)?.max(MIN_WAIT);
    let failsafe = seconds("--failsafe-s", args.failsafe_s)?;
    let short = protocol::sched::prefer_short_slices();
    tracing::debug!(short, "short time slices");
    let local = args.scenario.as_deref().map(load_scenario).transpose()?;
    let fleet = fleet_id(&args.bus, local.as_ref())?;
    let kind = transport_kind(&args.bus, local.as_ref());
    let uavs = local.as_ref().map_or(16, |s| s.fleet().starts.len());
    let identity = crate::keys::uav(args.id);
    let key = fleet_key(&args.bus)?;
    let bus = open_bus(
        &args.bus,
        kind,
        &fleet,
        &identity,
        match kind {
            TransportArg::Zenoh => agent_mode(&args.bus)?,
            // What an agent is, to the iceoryx2 options.
            _ => ZenohMode::Peer,
        },
        uavs,
        Some(wait),
    )?;
    let stop = stop_flag();
    let (scenario, hellos) = match local {
        Some(s) => (s, 0),
        None => {
            tracing::info!("waiting for the coordinator's scenario");
            fetch_scenario(bus.as_ref(), &fleet, args.id, key.clone(), wait)?
        }
    };
    let mut cfg = drone_agent::run::AgentRunConfig::new(scenario, args.id, fleet);
    cfg.published_before = hellos;
    cfg.wait_timeout = wait;
    cfg.failsafe = failsafe;
    cfg.key = key;
    cfg.log = args.log.clone();
    let summary = drone_agent::run::run(bus.clone(), &cfg, &stop)?;
    Ok(match (summary.failsafe, summary.phase) {
        (Some(drone_agent::run::Failsafe::Landed { home }), _) => {
            // The bus is left open for the process exit to end: a graceful zenoh close
            // waits for a router that may be frozen (seconds), and a landed UAV whose
            // coordinator is gone has nothing more to say on it.
            std::mem::forget(bus);
            eprintln!(
                "uav-{}: the coordinator was lost; failsafe landed {}",
                args.id,
                if home {
                    "at its start"
                } else {
                    "short of its start"
                }
            );
            ExitCode::from(FAILSAFE_EXIT)
        }
        (_, MissionPhase::Completed) => ExitCode::SUCCESS,
        _ => ExitCode::FAILURE,
    })
}

/// An agent's exit status after its failsafe landed it (the coordinator was lost).
pub const FAILSAFE_EXIT: u8 = 3;

/// Asks the coordinator for the scenario: says hello (with a nonce of its own) until
/// the coordinator's welcome to that nonce names the mission's epoch, then takes the
/// scenario text the coordinator repeats while it waits for agents, of that epoch
/// only, so a replayed log's scenario is never taken. Every message passes the same
/// checks as on the mission (a scenario text has no bounds to check yet): sealed with
/// the fleet key if there is one, this fleet's, from the coordinator on its topic.
/// Returns the scenario and the hellos it published.
fn fetch_scenario(
    bus: &dyn Transport,
    fleet: &FleetId,
    uav: UavId,
    key: Option<FleetKey>,
    wait: Duration,
) -> Result<(Scenario, u64)> {
    let identity = topic::sender::uav(uav);
    let sub = transport::subscribe_many(
        bus,
        &[
            topic::scenario(fleet).as_pattern(),
            topic::welcome(fleet, uav).as_pattern(),
        ],
    )?;
    let nonce = protocol::msg::random_id();
    let mut guard = Guard::new(
        fleet,
        &identity,
        None,
        key.clone(),
        EpochRule::FromWelcome { nonce },
    );
    let mut stamper = Stamper::new(fleet, &identity)?;
    let hello_topic = topic::hello(fleet, uav);
    let deadline = Instant::now() + wait;
    // Hellos only once the coordinator (and its recorder) is there, so its log holds
    // every message this process publishes.
    let watch =
        bus.watch_liveliness(&topic::liveliness(fleet, topic::sender::COORDINATOR)?.as_pattern())?;
    let mut coordinator_seen = false;
    let mut last_hello: Option<Instant> = None;
    while Instant::now() < deadline {
        while let Some(ev) = watch.try_recv()? {
            coordinator_seen |= matches!(ev, transport::LivelinessEvent::Appeared(_));
        }
        if coordinator_seen
            && guard.epoch().is_none()
            && last_hello.is_none_or(|t| t.elapsed() >= Duration::from_millis(500))
        {
            let hello = AgentHello {
                uav,
                pid: std::process::id(),
                host: String::new(),
                software_version: env!("CARGO_PKG_VERSION").to_string(),
                position: None,
                nonce,
            };
            let mut bytes = protocol::codec::encode(&stamper.stamp(0.0, hello))?;
            if let Some(k) = &key {
                k.seal(&mut bytes);
            }
            bus.publish(&hello_topic, &bytes)?;
            last_hello = Some(Instant::now());
        }
        let Some(d) = sub.recv_timeout(Duration::from_millis(100))? else {
            continue;
        };
        // What came before the welcome is checked once it has named the epoch.
        let mut taken: Vec<_> = guard.admit(&d.topic, &d.payload).into_iter().collect();
        for (t, p) in guard.take_pending() {
            taken.extend(guard.admit(&t, &p));
        }
        for env in taken {
            if let Body::ScenarioText(s) = env.body {
                let scenario = Scenario::parse(&s.text, &s.origin)
                    .with_context(|| format!("the coordinator's scenario {}", s.origin))?;
                return Ok((scenario, stamper.next_seq()));
            }
        }
    }
    Err(anyhow!(
        "no welcome and scenario from the coordinator of fleet {fleet} within {wait:?}"
    ))
}

/// A child process with its log file and the memory it was last seen holding.
struct Proc {
    name: String,
    child: Child,
    log: PathBuf,
    memory: Memory,
}

/// A process's memory as `/proc/<pid>/status` last showed it while it ran, in KiB: its
/// peak resident set (`VmHWM`, shared pages of the binary and libraries included) and
/// the largest private anonymous resident memory seen (`RssAnon`, what the process
/// itself costs). `None` where the kernel gave no figure (a process that ended before
/// the first look, or a system without `/proc`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Memory {
    /// Peak resident set size, KiB.
    pub peak_rss_kib: Option<u64>,
    /// Largest anonymous resident memory seen, KiB.
    pub peak_anon_kib: Option<u64>,
}

impl Memory {
    /// Reads the process's status file again; the peaks keep their largest value.
    fn sample(&mut self, pid: u32) {
        let Ok(text) = std::fs::read_to_string(format!("/proc/{pid}/status")) else {
            return;
        };
        let kib = |key: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|v| v.trim().strip_suffix("kB"))
                .and_then(|v| v.trim().parse::<u64>().ok())
        };
        let keep = |slot: &mut Option<u64>, v: Option<u64>| {
            if let Some(v) = v {
                *slot = Some(slot.map_or(v, |s| s.max(v)));
            }
        };
        keep(&mut self.peak_rss_kib, kib("VmHWM:"));
        keep(&mut self.peak_anon_kib, kib("RssAnon:"));
    }
}

impl Proc {
    /// The exit status once the process has ended; samples its memory while it runs.
    fn poll(&mut self) -> Result<Option<std::process::ExitStatus>> {
        self.memory.sample(self.child.id());
        Ok(self.child.try_wait()?)
    }
}

/// How one process of a flight ended.
#[derive(Debug, Clone)]
pub struct ProcessEnd {
    /// `coordinator` or `uav-<id>`.
    pub name: String,
    /// Its stderr log.
    pub log: PathBuf,
    /// Its exit status; `None` when it had to be killed.
    pub status: Option<std::process::ExitStatus>,
    /// Its memory while it ran.
    pub memory: Memory,
}

/// What one flight of `agrifleet up` left: the coordinator's report (when it wrote
/// one) and how each process ended.
#[derive(Debug)]
pub struct Flight {
    /// The scenario's name.
    pub scenario: String,
    /// The transport flown over.
    pub transport: &'static str,
    /// The coordinator's report, `None` when it wrote none or it does not parse.
    pub report: Option<coordinator::run::MissionReport>,
    /// Wall time from the first process started to the last one ended.
    pub wall_s: f64,
    /// The coordinator.
    pub coordinator: ProcessEnd,
    /// The agents, in id order.
    pub agents: Vec<ProcessEnd>,
}

fn spawn(exe: &Path, name: &str, args: &[String], logs: &Path) -> Result<Proc> {
    let log = logs.join(format!("{name}.log"));
    let file = std::fs::File::create(&log)
        .with_context(|| format!("cannot create the process log {}", log.display()))?;
    let child = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(file)
        .spawn()
        .with_context(|| format!("cannot start {name}"))?;
    Ok(Proc {
        name: name.into(),
        child,
        log,
        memory: Memory::default(),
    })
}

/// `agrifleet up`: coordinator and agents as child processes of this one, then the
/// summary.
pub fn up(args: &UpArgs) -> Result<ExitCode> {
    let flight = fly(args, Say::Stdout)?;
    let Some(report) = &flight.report else {
        if args.report.exists() {
            eprintln!("the report {} does not parse", args.report.display());
        }
        let c = &flight.coordinator;
        eprintln!(
            "the coordinator exited ({}) without a report; its log: {}",
            c.status.map_or("killed".into(), |s| s.to_string()),
            c.log.display()
        );
        print_tail(&c.log);
        return Ok(ExitCode::FAILURE);
    };
    print_summary(report, flight.wall_s);
    for a in &flight.agents {
        if let Ok(text) = std::fs::read_to_string(&a.log)
            && (text.contains("panicked") || text.contains("Error:"))
        {
            eprintln!(
                "{} reported a failure; its log: {}",
                a.name,
                a.log.display()
            );
        }
    }
    let success = flight.coordinator.status.is_some_and(|s| s.success());
    Ok(if success && report.outcome == "completed" {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Where [`fly`] says which fleet it started: `up` on standard output, a bench (whose
/// standard output is its table or JSON) on standard error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Say {
    /// Standard output.
    Stdout,
    /// Standard error.
    Stderr,
}

/// Flies `args`'s scenario as `agrifleet up` does (a coordinator and one agent per
/// UAV, child processes of this one) and returns what it left, without printing a
/// summary. Fails when it cannot start the processes or is interrupted.
pub fn fly(args: &UpArgs, say: Say) -> Result<Flight> {
    let (spec, scenario) = match &args.scenario {
        Some(s) => (s.clone(), load_scenario(s)?),
        None => (
            scenarios::DEFAULT_SCENARIO.to_string(),
            scenarios::default_scenario()?,
        ),
    };
    let scenario = limit_fleet(scenario, args.agents)?;
    let n = match scenario.mission().kind {
        scenarios::MissionKind::Coverage => scenario.fleet().starts.len(),
        scenarios::MissionKind::PointToPoint { .. } => 1,
    };
    let bus_args = BusArgs {
        transport: args.transport,
        fleet: None,
        listen: Vec::new(),
        connect: Vec::new(),
        mode: None,
        zenoh_config: None,
        lease_ms: None,
        iceoryx_prefix: None,
        keys: None,
    };
    let kind = transport_kind(&bus_args, Some(&scenario));
    // A fleet id of its own, so parallel runs on one machine never hear each other.
    let fleet = format!(
        "{}-{}",
        fleet_id(&bus_args, Some(&scenario))?.as_str(),
        std::process::id()
    );
    std::fs::create_dir_all(&args.logs_dir)
        .with_context(|| format!("cannot create {}", args.logs_dir.display()))?;
    let exe = std::env::current_exe().context("cannot find this executable")?;
    let mut common = vec![
        "--fleet".to_string(),
        fleet.clone(),
        "--transport".into(),
        transport_name(kind).into(),
    ];
    let mut coord_bus = Vec::new();
    let mut agent_bus = Vec::new();
    let mut bus_args = bus_args;
    if args.secure {
        let keys = crate::keys::fresh(&args.logs_dir, &fleet, n as u32)?;
        common.extend(["--keys".into(), keys.display().to_string()]);
        bus_args.keys = Some(keys);
    }
    if kind == TransportArg::Zenoh {
        let mut endpoint = protocol::transport::zenoh::free_loopback_endpoint()?;
        if args.secure {
            endpoint = endpoint.replacen("tcp/", "quic/", 1);
        }
        // The coordinator routes; agents are its clients (zenoh peers do not forward
        // for each other). A killed agent is seen gone
        // when its TCP link closes, a frozen one after 3/4 of the lease.
        coord_bus.extend([
            "--mode".into(),
            "router".into(),
            "--listen".into(),
            endpoint.clone(),
        ]);
        agent_bus.extend([
            "--mode".into(),
            "client".into(),
            "--connect".into(),
            endpoint,
        ]);
        common.extend(["--lease-ms".into(), "2000".into()]);
    }
    let mut coord_args = vec!["coordinator".to_string(), "--scenario".into(), spec.clone()];
    coord_args.extend(common.clone());
    coord_args.extend(coord_bus);
    coord_args.extend([
        "--log".into(),
        args.log.display().to_string(),
        "--report".into(),
        args.report.display().to_string(),
    ]);
    if let Some(step) = args.step {
        coord_args.extend(["--step".into(), step.to_string()]);
    }
    if let Some(a) = args.agents {
        coord_args.extend(["--agents".into(), a.to_string()]);
    }
    if let Some(f) = args.time_factor {
        coord_args.extend(["--time-factor".into(), f.to_string()]);
    }
    if let Some(addr) = args.live {
        coord_args.extend(["--live".into(), addr.to_string()]);
    }
    let _ = std::fs::remove_file(&args.report);
    let started = Instant::now();
    let mut coord = spawn(&exe, "coordinator", &coord_args, &args.logs_dir)?;
    let mut agents: Vec<Proc> = Vec::new();
    for id in 0..n {
        let mut a = vec![
            "agent".to_string(),
            "--id".into(),
            id.to_string(),
            "--scenario".into(),
            spec.clone(),
        ];
        a.extend(common.clone());
        a.extend(agent_bus.clone());
        agents.push(spawn(&exe, &format!("uav-{id}"), &a, &args.logs_dir)?);
    }
    let started_line = format!(
        "agrifleet up: {} ({} UAV{}) over {} as fleet {fleet}; process logs in {}",
        scenario.name(),
        n,
        if n == 1 { "" } else { "s" },
        transport_name(kind),
        args.logs_dir.display()
    );
    match say {
        Say::Stdout => println!("{started_line}"),
        Say::Stderr => eprintln!("{started_line}"),
    }
    if let Some(addr) = args.live {
        println!("live view: ws://{addr} (Foxglove: Open connection)");
    }
    let mut progress = if args.quiet {
        None
    } else {
        watch_progress(&bus_args, kind, &fleet, n, &coord_args)
    };
    let stop = stop_flag();
    let status = loop {
        for a in &mut agents {
            a.memory.sample(a.child.id());
        }
        if let Some(s) = coord.poll()? {
            break Some(s);
        }
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            break None;
        }
        if let Some(p) = &mut progress {
            p.tick();
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    if let Some(p) = progress {
        p.finish();
    }
    // Agents end by themselves once the mission status is out; give them a moment.
    let deadline = Instant::now() + Duration::from_secs(15);
    let mut ends = Vec::with_capacity(agents.len());
    for mut a in agents {
        let status = loop {
            match a.poll()? {
                Some(s) => break Some(s),
                None if Instant::now() > deadline || status.is_none() => {
                    let _ = a.child.kill();
                    let _ = a.child.wait();
                    tracing::warn!("{} did not stop by itself; killed", a.name);
                    break None;
                }
                None => std::thread::sleep(Duration::from_millis(50)),
            }
        };
        ends.push(ProcessEnd {
            name: a.name,
            log: a.log,
            status,
            memory: a.memory,
        });
    }
    let Some(status) = status else {
        let _ = coord.child.kill();
        let _ = coord.child.wait();
        bail!("interrupted");
    };
    let wall_s = started.elapsed().as_secs_f64();
    let report = std::fs::read_to_string(&args.report)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    Ok(Flight {
        scenario: scenario.name().to_string(),
        transport: transport_name(kind),
        report,
        wall_s,
        coordinator: ProcessEnd {
            name: coord.name,
            log: coord.log,
            status: Some(status),
            memory: coord.memory,
        },
        agents: ends,
    })
}

fn print_tail(path: &Path) {
    if let Ok(text) = std::fs::read_to_string(path) {
        let lines: Vec<&str> = text.lines().collect();
        for l in &lines[lines.len().saturating_sub(20)..] {
            eprintln!("  {l}");
        }
    }
}

/// The summary `up` prints.
pub fn print_summary(r: &coordinator::run::MissionReport, wall_s: f64) {
    println!();
    println!(
        "mission      {} ({}) {}",
        r.scenario,
        r.mission,
        r.outcome.to_uppercase()
    );
    if let Some(f) = &r.failure {
        println!("failure      {f}");
    }
    if r.mission == "point_to_point" {
        println!(
            "goal         {}",
            if r.outcome == "completed" {
                "reached"
            } else {
                "not reached"
            }
        );
    } else {
        println!(
            "coverage     {:.4} of {} reachable free cells of G' ({} covered); free ground {:.4} of {} free cells of G ({} covered)",
            r.coverage_fraction,
            r.cells_to_cover,
            r.cells_covered,
            r.coverage_fraction_of_free,
            r.free_cells,
            r.free_cells_covered
        );
    }
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2} m"));
    println!(
        "safety       {} collisions, min clearance {} (margin {:.2} m), min separation {} (radius {:.2} m)",
        r.collisions,
        opt(r.min_clearance_m),
        r.margin_m,
        opt(r.min_separation_m),
        r.separation_radius_m
    );
    println!(
        "turns        max {:.3} rad per cell (limit {:.3}), {} stop-and-turn corners",
        r.max_turn_rad, r.max_turn_limit_rad, r.stop_turns
    );
    println!(
        "planning     {:.2} s initial EGA plan, {} replans ({} global), {} obstacle reports",
        r.planning_s, r.replans, r.global_replans, r.obstacle_reports
    );
    println!(
        "messages     {} published, {} logged{}",
        r.messages_published,
        r.messages_logged,
        if r.messages_published == r.messages_logged {
            ""
        } else {
            " (MISMATCH)"
        }
    );
    println!(
        "time         {:.1} s simulated in {:.1} s wall ({} ticks; {:.1} s including start-up)",
        r.sim_duration_s, r.wall_s, r.ticks, wall_s
    );
    for u in &r.per_uav {
        println!(
            "  uav-{:<3} {:>8.1} m {:>10.0} J  {:>6} cells  {:>3} replans  {:>3} reports  clearance {}  {}{}",
            u.uav,
            u.distance_m,
            u.energy_j,
            u.covered_cells,
            u.replans,
            u.obstacle_reports,
            opt(u.min_clearance_m),
            u.final_state,
            if u.lost { " (lost)" } else { "" }
        );
    }
    if let Some(log) = &r.log {
        println!("log          {}", log.display());
    }
}

/// A progress bar fed by the coordinator's coverage and status messages: `up` joins
/// the bus as a listener (it publishes nothing, so the message counts are unchanged).
struct Progress {
    bar: indicatif::ProgressBar,
    coverage: protocol::transport::Subscription,
    clock: protocol::transport::Subscription,
    _bus: Arc<dyn Transport>,
    sim_s: f64,
}

impl Progress {
    fn tick(&mut self) {
        while let Ok(Some(d)) = self.clock.try_recv() {
            if let Ok(env) = protocol::codec::decode(&d.payload)
                && let Body::Clock(c) = env.body
            {
                self.sim_s = c.sim_time_s;
            }
        }
        while let Ok(Some(d)) = self.coverage.try_recv() {
            if let Ok(env) = protocol::codec::decode(&d.payload)
                && let Body::Coverage(c) = env.body
            {
                self.bar.set_length(c.total_cells.max(1));
                self.bar.set_position(c.covered_cells);
            }
        }
        self.bar.set_message(format!("t = {:.0} s", self.sim_s));
    }

    fn finish(self) {
        self.bar.finish_and_clear();
    }
}

/// The standalone coordinator's bar: cells covered of the cells to cover.
fn coordinator_bar() -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "flying {bar:40} {pos}/{len} cells covered, {msg} ({elapsed})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

fn watch_progress(
    bus_args: &BusArgs,
    kind: TransportArg,
    fleet: &str,
    uavs: usize,
    coord_args: &[String],
) -> Option<Progress> {
    let fleet = FleetId::new(fleet).ok()?;
    let mut b = bus_args.clone();
    if kind == TransportArg::Zenoh {
        let endpoint = coord_args
            .iter()
            .position(|a| a == "--listen")
            .and_then(|i| coord_args.get(i + 1))?
            .clone();
        b.mode = Some(ZenohModeArg::Client);
        b.connect = vec![endpoint];
    }
    // The coordinator may not listen yet; retry briefly.
    let deadline = Instant::now() + Duration::from_secs(5);
    let bus = loop {
        match open_bus(
            &b,
            kind,
            &fleet,
            crate::keys::OBSERVER,
            ZenohMode::Client,
            uavs,
            None,
        ) {
            Ok(bus) => break bus,
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(200)),
            Err(e) => {
                tracing::debug!("no progress bar: {e:#}");
                return None;
            }
        }
    };
    let coverage = bus.subscribe(&topic::coverage(&fleet).as_pattern()).ok()?;
    let clock = bus.subscribe(&topic::clock(&fleet).as_pattern()).ok()?;
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "flying {bar:40} {pos}/{len} cells covered, {msg} ({elapsed})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    Some(Progress {
        bar,
        coverage,
        clock,
        _bus: bus,
        sim_s: 0.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bus(mode: Option<ZenohModeArg>, connect: &[&str], listen: &[&str]) -> BusArgs {
        BusArgs {
            transport: None,
            fleet: None,
            listen: listen.iter().map(|s| s.to_string()).collect(),
            connect: connect.iter().map(|s| s.to_string()).collect(),
            mode,
            zenoh_config: None,
            lease_ms: None,
            iceoryx_prefix: None,
            keys: None,
        }
    }

    #[test]
    fn an_agent_that_connects_is_a_client_and_a_peer_that_cannot_hear_its_peers_is_refused() {
        let ground = ["tcp/10.0.0.1:7447"];
        assert_eq!(
            agent_mode(&bus(None, &ground, &[])).unwrap(),
            ZenohMode::Client
        );
        assert_eq!(agent_mode(&bus(None, &[], &[])).unwrap(), ZenohMode::Peer);
        let meshed = bus(Some(ZenohModeArg::Peer), &ground, &["tcp/0.0.0.0:0"]);
        assert_eq!(agent_mode(&meshed).unwrap(), ZenohMode::Peer);
        let deaf = agent_mode(&bus(Some(ZenohModeArg::Peer), &ground, &[]))
            .unwrap_err()
            .to_string();
        assert!(deaf.contains("must also --listen"), "{deaf}");
    }
}
