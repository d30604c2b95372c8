//! agrifleet: plans and flies a fleet of agricultural UAVs. See `agrifleet --help`.

mod acl;
mod bench;
mod check;
mod cli;
mod export;
mod fleet;
mod fleet_bench;
mod fuzz;
mod import;
mod inspect;
mod keys;
mod plan;
mod replay;
mod sweep;

use clap::Parser;
use cli::{Cli, Command};
use std::process::ExitCode;

fn main() -> ExitCode {
    quiet_on_broken_pipe();
    let cli = Cli::parse();
    init_tracing(&cli.log_level);
    let result = match &cli.command {
        Command::Check(args) => check::run(args),
        Command::Plan(args) => plan::run(args),
        Command::Up(args) => fleet::up(args),
        Command::Coordinator(args) => fleet::coordinator(args),
        Command::Agent(args) => fleet::agent(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Recover(args) => replay::recover(args),
        Command::Replay(args) => replay::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Import(args) => import::run(args),
        Command::Keys(cli::KeysCommand::Init(args)) => keys::run_init(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// `agrifleet inspect f.mcap | head` closes stdout early: end quietly with the status
/// a shell gives a process killed by SIGPIPE (141), as Unix tools do, rather than
/// with a panic and a backtrace. Every other panic goes to the default hook.
fn quiet_on_broken_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let msg = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if msg.starts_with("failed printing to stdout") && msg.contains("Broken pipe") {
            std::process::exit(141);
        }
        default(info);
    }));
}

/// Logs go to stderr so stdout stays for results (summaries, JSON). Beside the
/// user's filter, the router's access-control denials are counted and shown
/// ([`acl`]), whatever that filter says of zenoh.
fn init_tracing(filter: &str) {
    use tracing_subscriber::Layer as _;
    use tracing_subscriber::layer::SubscriberExt as _;
    use tracing_subscriber::util::SubscriberInitExt as _;
    let filter = tracing_subscriber::EnvFilter::try_new(filter)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_filter(filter);
    let _ = tracing_subscriber::registry()
        .with(fmt)
        .with(acl::layer())
        .try_init();
}
