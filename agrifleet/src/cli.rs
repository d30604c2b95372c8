//! Command-line interface: every subcommand and its options.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// Plans and flies a fleet of agricultural UAVs: a coordinator with the fuzzy genetic
/// algorithm (EGA) and one agent process per UAV with the Improved D* (ID*), over zenoh
/// or iceoryx2, every message recorded to MCAP.
#[derive(Debug, Parser)]
#[command(name = "agrifleet", version, about, long_about = None)]
pub struct Cli {
    /// Log filter (tracing EnvFilter syntax), e.g. `info` or `warn,coordinator=debug`.
    /// The default keeps zenoh's own start and close lines out of a normal run.
    #[arg(
        long,
        global = true,
        env = "AGRIFLEET_LOG",
        default_value = "info,zenoh=warn"
    )]
    pub log_level: String,
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// Transport backends a fleet can run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TransportArg {
    /// zenoh: on one host over loopback, or across machines.
    Zenoh,
    /// iceoryx2: shared memory, one host, zero copy.
    Iceoryx2,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Validate a scenario file and print a summary (grid, free area, UAVs, events).
    Check(CheckArgs),
    /// Partition the field and plan every UAV's route with the EGA; write plan.json.
    Plan(PlanArgs),
    /// Fly a scenario on this machine: a coordinator and one agent process per UAV,
    /// every message recorded to MCAP, a report written, a summary printed.
    Up(UpArgs),
    /// Run the coordinator (ground station) of a fleet.
    Coordinator(CoordinatorArgs),
    /// Run one UAV's agent (companion computer).
    Agent(AgentArgs),
    /// Summarise a flight log: topics, time span, per-UAV figures, coverage, replans,
    /// obstacle reports, outcome and sensed -> applied latency; `--svg` draws it.
    Inspect(crate::inspect::InspectArgs),
    /// Make an incomplete log whole (its recorder was killed): every message of its
    /// complete chunks, written as a complete, indexed MCAP file.
    Recover(RecoverArgs),
    /// Re-publish a flight log onto a bus at its recorded pace, or (`--verify`) re-run
    /// every recorded planning call and compare the outputs bit for bit.
    Replay(crate::replay::ReplayArgs),
    /// The comparison tables of DESIGN.md section 6 (replan, bus, plan, table51, latency),
    /// the message handlers' fuzz and the safety sweep.
    Bench(crate::bench::BenchArgs),
    /// Write a scenario in local metres from a field drawn as GeoJSON in WGS84 lon/lat
    /// (its boundary, obstacles, hidden obstacles and zones), to edit.
    Import(ImportArgs),
    /// Fleet keys for mutual TLS: a fleet CA and one identity per process.
    #[command(subcommand)]
    Keys(KeysCommand),
}

/// `agrifleet keys ...`.
#[derive(Debug, Subcommand)]
pub enum KeysCommand {
    /// Make a fleet CA, the identities `coordinator`, `replay`, `observer` and
    /// `uav-0` .. `uav-<N-1>` (certificates with the identity as common name), and a
    /// zenoh configuration per process; use them with `--keys DIR`.
    Init(KeysInitArgs),
}

/// `agrifleet keys init`.
#[derive(Debug, Args)]
pub struct KeysInitArgs {
    /// The fleet id the keys are for (processes of another fleet refuse them).
    #[arg(long)]
    pub fleet: String,
    /// UAV identities to make.
    #[arg(long)]
    pub uavs: u32,
    /// Folder to write them to.
    #[arg(long)]
    pub out: PathBuf,
    /// Host names or addresses the processes are dialled by (repeat for several);
    /// TLS checks the dialled name against the certificate.
    #[arg(long, default_values_t = ["localhost".to_string(), "127.0.0.1".to_string()])]
    pub host: Vec<String>,
}

/// zenoh session roles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ZenohModeArg {
    /// Peer: talks to the peers and routers it connects to.
    Peer,
    /// Client of a router.
    Client,
    /// Router: forwards between the sessions connected to it.
    Router,
}

/// How a process joins the fleet's bus.
#[derive(Debug, Args, Clone)]
pub struct BusArgs {
    /// Transport (default: the scenario's `transport.kind`).
    #[arg(long, value_enum)]
    pub transport: Option<TransportArg>,
    /// Fleet id: the topic prefix `agrifleet/<fleet>/...` (default: the scenario's
    /// `transport.fleet_id`, or the scenario name).
    #[arg(long)]
    pub fleet: Option<String>,
    /// zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// zenoh endpoint to connect to, e.g. `tcp/ground:7447` (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// zenoh session mode (default: router for the coordinator; for an agent, client
    /// of the router it connects to, or peer when it connects to nothing).
    #[arg(long, value_enum)]
    pub mode: Option<ZenohModeArg>,
    /// zenoh JSON5 configuration file, applied before the options above (access
    /// control, buffers...; for mutual TLS use `--keys`).
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// zenoh link lease, milliseconds: a frozen peer is seen gone after about 3/4 of it.
    #[arg(long)]
    pub lease_ms: Option<u64>,
    /// iceoryx2 file prefix (default: derived from the fleet id).
    #[arg(long)]
    pub iceoryx_prefix: Option<String>,
    /// Fleet keys from `agrifleet keys init`. Every message is sealed with the fleet's
    /// message key and every one received must be (any transport). Over zenoh, also
    /// mutual TLS with this process's identity: every endpoint is then
    /// `quic/HOST:PORT`, QUIC with TLS 1.3, and a process without a certificate of
    /// the fleet's CA cannot connect.
    #[arg(long, value_name = "DIR")]
    pub keys: Option<PathBuf>,
}

/// `agrifleet up`.
#[derive(Debug, Args)]
pub struct UpArgs {
    /// Scenario file (TOML) or shipped scenario name; default: the embedded orchard.
    pub scenario: Option<String>,
    /// Fly only the first N UAVs of the scenario's fleet.
    #[arg(long)]
    pub agents: Option<usize>,
    /// Transport (default: the scenario's).
    #[arg(long, value_enum)]
    pub transport: Option<TransportArg>,
    /// MCAP log of every message.
    #[arg(long, default_value = "fleet.mcap")]
    pub log: PathBuf,
    /// JSON report (DESIGN.md section 5).
    #[arg(long, default_value = "report.json")]
    pub report: PathBuf,
    /// Folder for each process's own log (stderr), so a crash leaves a readable trace.
    #[arg(long, default_value = "agrifleet-logs")]
    pub logs_dir: PathBuf,
    /// Simulated seconds per wall second (default: the scenario's); `inf` flies as
    /// fast as the machine computes. The outcome does not depend on it.
    #[arg(long)]
    pub time_factor: Option<f64>,
    /// Lock-step tick, simulated seconds (default: a quarter of a cell's crossing
    /// time, 0.25 s to 5 s).
    #[arg(long)]
    pub step: Option<f64>,
    /// Serve the log's Foxglove channels live over Foxglove's WebSocket protocol while
    /// the fleet flies: `--live` alone serves on 127.0.0.1:8765 (open it in Foxglove
    /// with "Open connection", `ws://127.0.0.1:8765`).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = protocol::log::DEFAULT_LIVE_ADDR)]
    pub live: Option<std::net::SocketAddr>,
    /// Fly with fresh fleet keys (made in the logs folder): every message sealed with
    /// the fleet's key; over zenoh also mutual TLS on QUIC links (`quic/`), so only
    /// processes holding the fleet's certificates connect.
    #[arg(long)]
    pub secure: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `agrifleet coordinator`.
#[derive(Debug, Args)]
pub struct CoordinatorArgs {
    /// Scenario file (TOML) or shipped scenario name.
    #[arg(long)]
    pub scenario: String,
    /// How to join the bus.
    #[command(flatten)]
    pub bus: BusArgs,
    /// Fly only the first N UAVs of the scenario's fleet.
    #[arg(long)]
    pub agents: Option<usize>,
    /// MCAP log of every message.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// JSON report.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Simulated seconds per wall second (default: the scenario's); `inf` = no pacing.
    #[arg(long)]
    pub time_factor: Option<f64>,
    /// Lock-step tick, simulated seconds (default: a quarter of a cell's crossing
    /// time, 0.25 s to 5 s).
    #[arg(long)]
    pub step: Option<f64>,
    /// Seconds to wait for agents to join (and for a tick to finish).
    #[arg(long, default_value_t = 60.0)]
    pub wait: f64,
    /// Seconds an agent whose liveliness vanished mid-tick may take to come back
    /// (a frozen process, a link down for a moment) before it counts as lost and its
    /// cells go to the others; the fleet waits for it meanwhile.
    #[arg(long, default_value_t = 2.0)]
    pub rejoin_s: f64,
    /// Serve the log's Foxglove channels live over Foxglove's WebSocket protocol while
    /// the fleet flies (needs `--log`): `--live` alone serves on 127.0.0.1:8765 (open
    /// it in Foxglove with "Open connection", `ws://127.0.0.1:8765`).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = protocol::log::DEFAULT_LIVE_ADDR)]
    pub live: Option<std::net::SocketAddr>,
    /// A killed coordinator's log (read to its last complete chunk): rebuild its
    /// mission from it and fly on under the same epoch, so agents holding since it
    /// was lost resume. Same scenario and fleet; `--log` must name another file.
    #[arg(long, value_name = "LOG")]
    pub resume: Option<PathBuf>,
}

/// `agrifleet agent`.
#[derive(Debug, Args)]
pub struct AgentArgs {
    /// The UAV this agent flies (index into the scenario's fleet).
    #[arg(long)]
    pub id: u32,
    /// Scenario file or shipped name; without it the agent takes the scenario the
    /// coordinator publishes.
    #[arg(long)]
    pub scenario: Option<String>,
    /// How to join the bus.
    #[command(flatten)]
    pub bus: BusArgs,
    /// Seconds to wait for the coordinator (and for each tick's inputs, and to be
    /// re-admitted when the mission is under way without this UAV).
    #[arg(long, default_value_t = 60.0)]
    pub wait: f64,
    /// Failsafe: seconds the agent holds once the coordinator is lost mid-mission (or
    /// flies on without this UAV and does not re-admit it) before it flies back to
    /// its start, lands and exits with status 3.
    #[arg(long, default_value_t = 10.0)]
    pub failsafe_s: f64,
    /// The agent's own flight log (MCAP): every message it publishes, kept also when
    /// the coordinator and its log are gone.
    #[arg(long)]
    pub log: Option<PathBuf>,
}

/// `agrifleet check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Scenario file (TOML), or the name of a shipped scenario. Without it, every shipped
    /// scenario is checked.
    pub scenario: Option<String>,
}

/// `agrifleet plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Scenario file (TOML), or the name of a shipped scenario.
    pub scenario: String,
    /// Where to write the plan (JSON).
    #[arg(long, default_value = "plan.json")]
    pub out: PathBuf,
    /// Also draw regions, obstacles and routes as SVG.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Also write one QGroundControl mission (`uav-<id>.plan`) per UAV into DIR:
    /// take off at the start, a waypoint per critical node at the fleet's altitude and
    /// speed, land at the end. Needs a geo-referenced field.
    #[arg(long, value_name = "DIR")]
    pub qgc: Option<PathBuf>,
    /// Also write the same missions as `QGC WPL 110` waypoint files
    /// (`uav-<id>.waypoints`, read by MAVProxy and pymavlink) into DIR.
    #[arg(long, value_name = "DIR")]
    pub waypoints: Option<PathBuf>,
    /// Also write the regions, routes and starts as a GeoJSON FeatureCollection:
    /// WGS84 for a geo-referenced field, else field metres (the file says which).
    #[arg(long, value_name = "FILE")]
    pub geojson: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Threads to plan UAVs on (the plan does not depend on it).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `agrifleet import`.
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The field: a GeoJSON FeatureCollection in WGS84 lon/lat whose features'
    /// `agrifleet` property says what each is (scenarios/README.md, "GeoJSON fields").
    pub geojson: PathBuf,
    /// Where to write the scenario (TOML); its name is the GeoJSON file's stem.
    #[arg(long)]
    pub out: PathBuf,
    /// Cell edge, metres.
    #[arg(long, default_value_t = 1.0)]
    pub cell_size_m: f64,
    /// UAVs in the fleet.
    #[arg(long, default_value_t = 3)]
    pub uavs: usize,
    /// Swath width, metres.
    #[arg(long, default_value_t = 4.0)]
    pub swath_m: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }
}

/// `agrifleet recover`.
#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// The incomplete MCAP log (e.g. the fleet.mcap of a coordinator killed mid-flight).
    pub log: PathBuf,
    /// Where to write the whole log (default: `<log stem>.recovered.mcap` beside it).
    #[arg(long)]
    pub out: Option<PathBuf>,
}
