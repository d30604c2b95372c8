//! `agrifleet bench ...`: the comparison tables docs/BENCHMARKS.md quotes
//! (DESIGN.md section 6), each printed with the exact command line that made it.
//!
//! - `bench replan`: ID* (D* Lite) incremental repair against A* from scratch
//!   ([`drone_agent::bench::replan_comparison`]);
//! - `bench bus`: bus latency and throughput per backend
//!   ([`protocol::bench::run_bus_bench`]);
//! - `bench plan`: plan time at scale, coverage ratio and imbalance per scenario, the
//!   field-shapes table (route over area / swath on generated rectangles, an L, an
//!   inner obstacle and a slanted pentagon, one and three UAVs), the EGA, a plain GA
//!   and the boustrophedon order on the shipped scenarios, and the EGA against its own
//!   random walks and a plain GA ([`coordinator::bench`]);
//! - `bench table51`: the paper's Table 5.1 with all twelve rows, its EGA row as two
//!   (the EGA as the paper describes it, and as the fleet plans: seeded with the
//!   any-angle path) ([`baselines::run_table`]); the EGA, ID* and EGA+ID* rows are
//!   wired here;
//! - `bench latency F.mcap`: the sensed -> applied latency of a flight log;
//! - `bench fuzz`: every message handler fed generated and mutated messages
//!   ([`crate::fuzz`]);
//! - `bench safety`: generated fleets flown to their end, their safety targets checked
//!   ([`crate::sweep`]);
//! - `bench fleet`: N UAVs as processes on a generated open field, what a flight
//!   costs the machine ([`crate::fleet_bench`]).
//!
//! Each prints a table, or JSON with `--json` (the same figures plus `command` and
//! `machine`), and `--out FILE` writes that text to a file too.

use anyhow::{Context, Result, anyhow};
use baselines::{
    BoxedPlanner, Curve, CurveKind, EGA_PAPER_ROW, EGA_SEEDED_ROW, ExternalPlanners, Failure,
    FailureKind, FnPlanner, PlanOutcome, Problem, TABLE_ROWS, TableMap, paper_lineup,
    paper_problem, random_problem,
};
use clap::{Args, Subcommand};
use coordinator::fleet::{FleetPlanInput, MissionKind, UavPlan, plan_fleet, uav_seed};
use coordinator::point_to_point::{
    PointToPointParams, PointToPointPlan, PointToPointSetup, StopRule, plan_point_to_point_with,
};
use drone_agent::agent::RoutePlan;
use drone_agent::idstar::smoothing::Trajectory;
use drone_agent::idstar::{DetourQuery, IdStar, IdStarParams, Rejoin, ReplanOutcome, UnsafeReason};
use drone_agent::{Agent, AgentConfig, AgentInput, AgentState};
use field_model::Point;
use field_model::energy::EnergyModel;
use serde::Serialize;
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// `agrifleet bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// What to measure.
    #[command(subcommand)]
    pub what: BenchWhat,
}

/// The benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchWhat {
    /// ID* (D* Lite) incremental repair against A* from scratch on the same events.
    Replan(ReplanBenchArgs),
    /// Bus round-trip latency and throughput per backend, and recorder throughput.
    Bus(BusBenchArgs),
    /// Plan time and coverage ratio per shipped scenario and at scale; generated field
    /// shapes with one and three UAVs; EGA, plain GA and boustrophedon side by side.
    Plan(PlanBenchArgs),
    /// The paper's Table 5.1: all twelve planners on the paper map (and random maps
    /// like it), same seeds; writes table51.md, table51.json and table51_paper.svg.
    Table51(Table51Args),
    /// The sensed -> applied latency of obstacle reports in a flight log.
    Latency(LatencyArgs),
    /// Generated and mutated messages to every message handler of the coordinator
    /// and the agent: panics, hangs, handling time; exits non-zero on a panic or hang.
    Fuzz(crate::fuzz::FuzzArgs),
    /// The safety sweep: generated orchards and open fields with machines driving
    /// through them, fleets of 3 to 10 UAVs flown to their end in one process; one line
    /// per fleet and a summary of the targets missed.
    Safety(crate::sweep::SafetyArgs),
    /// The fleet at scale: N UAVs (default 8, 16, 32, 64) as real processes on a
    /// generated open field; wall time per simulated second, messages per second and
    /// memory per process.
    Fleet(crate::fleet_bench::FleetBenchArgs),
}

/// Where and how a bench prints.
#[derive(Debug, Args, Clone)]
pub struct OutputArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write what is printed to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `agrifleet bench replan`.
#[derive(Debug, Args)]
pub struct ReplanBenchArgs {
    /// A 200 x 200 field and 30 events instead of 1000 x 1000 and 100 (seconds, not
    /// minutes).
    #[arg(long)]
    pub quick: bool,
    /// Seed of the field and the events.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Grid size, cells per side (overrides --quick's).
    #[arg(long)]
    pub size: Option<u32>,
    /// Good-case events (overrides --quick's).
    #[arg(long)]
    pub events: Option<usize>,
    /// Output.
    #[command(flatten)]
    pub output: OutputArgs,
}

/// `agrifleet bench bus`.
#[derive(Debug, Args)]
pub struct BusBenchArgs {
    /// Fewer round trips and bytes: a few seconds instead of about a minute.
    #[arg(long)]
    pub quick: bool,
    /// Output.
    #[command(flatten)]
    pub output: OutputArgs,
}

/// `agrifleet bench plan`.
#[derive(Debug, Args)]
pub struct PlanBenchArgs {
    /// Seeds of the EGA / random-walk / plain-GA comparison (0 skips it).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Output.
    #[command(flatten)]
    pub output: OutputArgs,
}

/// `agrifleet bench table51`.
#[derive(Debug, Args)]
pub struct Table51Args {
    /// Seeds per planner and map (0, 1, ..., N-1).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Random maps like the paper's, besides it.
    #[arg(long, default_value_t = 0)]
    pub random: u64,
    /// Only these planners (comma-separated row names, e.g. `A*,EGA,EGA+ID*`; `EGA`
    /// names both EGA rows).
    #[arg(long)]
    pub only: Option<String>,
    /// Folder to write table51.md, table51.json and table51_paper.svg into.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Print the JSON instead of the Markdown table.
    #[arg(long)]
    pub json: bool,
    /// No per-run progress lines on stderr.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `agrifleet bench latency`.
#[derive(Debug, Args)]
pub struct LatencyArgs {
    /// The flight logs (MCAP). Several are also pooled into one sample: a flight's own
    /// p99 rests on its one or two slowest applications.
    #[arg(required = true, num_args = 1..)]
    pub logs: Vec<PathBuf>,
    /// Output.
    #[command(flatten)]
    pub output: OutputArgs,
}

/// Order statistics of a sample (latencies in ms, times in s...).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Stats {
    /// Sample size.
    pub count: usize,
    /// Smallest.
    pub min: f64,
    /// Median.
    pub median: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

/// The statistics of `values` (NaNs dropped), `None` when there are none.
pub fn percentile_stats(values: &[f64]) -> Option<Stats> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let rank = |q: f64| {
        let k = (q * v.len() as f64).ceil() as usize;
        v[k.clamp(1, v.len()) - 1]
    };
    Some(Stats {
        count: v.len(),
        min: v[0],
        median: rank(0.5),
        p99: rank(0.99),
        max: v[v.len() - 1],
        mean: v.iter().sum::<f64>() / v.len() as f64,
    })
}

/// This process's command line as a user would type it (`agrifleet bench ...`),
/// arguments with spaces quoted.
pub fn command_line() -> String {
    let mut parts = vec!["agrifleet".to_string()];
    for a in std::env::args().skip(1) {
        if a.is_empty()
            || a.chars()
                .any(|c| c.is_whitespace() || "'\"$\\*?;&|<>()".contains(c))
        {
            parts.push(format!("'{}'", a.replace('\'', r"'\''")));
        } else {
            parts.push(a);
        }
    }
    parts.join(" ")
}

/// The machine a bench ran on, for the docs that quote it.
fn machine() -> Value {
    json!({
        "logical_cpus": std::thread::available_parallelism().map_or(0, |n| n.get()),
        "os": std::env::consts::OS,
        "arch": std::env::consts::ARCH,
        "build": if cfg!(debug_assertions) { "debug" } else { "release" },
    })
}

/// The machine as one line, under the command line of a printed table.
pub(crate) fn machine_line() -> String {
    let m = machine();
    format!(
        "{} logical CPUs, {} {}, {} build",
        m["logical_cpus"],
        m["os"].as_str().unwrap_or("?"),
        m["arch"].as_str().unwrap_or("?"),
        m["build"].as_str().unwrap_or("?")
    )
}

/// Prints `table` (or `json` with `--json`) headed by the command line, and writes
/// the same text to `--out`.
pub(crate) fn emit(out: &OutputArgs, table: &str, mut json: Value) -> Result<()> {
    let text = if out.json {
        if let Value::Object(m) = &mut json {
            m.insert("command".into(), Value::String(command_line()));
            m.insert("machine".into(), machine());
        }
        serde_json::to_string_pretty(&json)? + "\n"
    } else {
        format!("$ {}\n# {}\n\n{table}", command_line(), machine_line())
    };
    print!("{text}");
    if let Some(path) = &out.out {
        std::fs::write(path, &text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// Runs `agrifleet bench`.
pub fn run(args: &BenchArgs) -> Result<ExitCode> {
    match &args.what {
        BenchWhat::Replan(a) => replan(a),
        BenchWhat::Bus(a) => bus(a),
        BenchWhat::Plan(a) => plan(a),
        BenchWhat::Table51(a) => table51(a),
        BenchWhat::Latency(a) => latency(a),
        BenchWhat::Fuzz(a) => crate::fuzz::run(a),
        BenchWhat::Safety(a) => crate::sweep::run(a),
        BenchWhat::Fleet(a) => crate::fleet_bench::run(a),
    }
}

// ---------------------------------------------------------------------------------
// replan
// ---------------------------------------------------------------------------------

fn replan(args: &ReplanBenchArgs) -> Result<ExitCode> {
    let mut opts = drone_agent::bench::ReplanBenchOptions::default();
    if args.quick {
        opts.width = 200;
        opts.height = 200;
        opts.events = 30;
        opts.bad_case_events = 5;
    }
    if let Some(n) = args.size {
        opts.width = n;
        opts.height = n;
    }
    if let Some(e) = args.events {
        opts.events = e;
    }
    if let Some(s) = args.seed {
        opts.seed = s;
    }
    let r = drone_agent::bench::replan_comparison(&opts).context("the replan bench failed")?;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "ID* (D* Lite) incremental repair vs A* from scratch: {} x {} cells of {} m, {:.0}% obstacles ({} cells), seed {}",
        r.options.width,
        r.options.height,
        r.options.cell_size_m,
        r.options.obstacle_fraction * 100.0,
        r.obstacle_cells,
        r.options.seed
    );
    let _ = writeln!(t, "initial D* Lite search {:.2} ms\n", r.initial_search_ms);
    let _ = writeln!(
        t,
        "| case | events | median repair ms | median A* ms | speedup | same cost | max rel. cost diff | expanded (repair / A*) | map update ms | unreachable | mismatches |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, c) in [
        ("obstacle sensed near the UAV", &r.near_uav),
        ("obstacle sensed near the goal (bad case)", &r.near_goal),
    ] {
        let _ = writeln!(
            t,
            "| {name} | {} | {:.3} | {:.3} | {:.1} | {} | {:.1e} | {} / {} | {:.3} | {} | {} |",
            c.events,
            c.median_repair_ms,
            c.median_astar_ms,
            c.speedup,
            c.same_cost,
            c.max_cost_rel_diff,
            c.median_repair_expanded,
            c.median_astar_expanded,
            c.median_map_update_ms,
            c.unreachable_events,
            c.mismatches
        );
    }
    let _ = writeln!(
        t,
        "\nspeedup (good case) {:.1}; every repaired cost equal to A*'s: {}",
        r.speedup, r.same_cost
    );
    if let Some(s) = &r.smoothing {
        let _ = writeln!(
            t,
            "smoothing of {} repaired paths: max turn {:.3} rad per cell (limit {:.3}), min clearance {:.2} m, min slack {:.2} m, {} refused by the collision check, {} with stop-and-turn corners ({} corners), max length deviation {:.3}",
            s.paths,
            s.max_turn_per_cell_rad,
            s.max_turn_rad,
            s.min_clearance_m,
            s.min_slack_m,
            s.failed,
            s.paths_with_stop_turns,
            s.stop_turns,
            s.max_length_deviation
        );
    }
    emit(&args.output, &t, serde_json::to_value(&r)?)?;
    Ok(if r.same_cost {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

// ---------------------------------------------------------------------------------
// bus
// ---------------------------------------------------------------------------------

fn bus(args: &BusBenchArgs) -> Result<ExitCode> {
    let mut config = if args.quick {
        protocol::bench::BusBenchConfig::quick()
    } else {
        protocol::bench::BusBenchConfig::default()
    };
    // Fresh keys for the mutual-TLS rows, beside plain zenoh.
    let keys = tempfile::tempdir().context("a folder for the bench's keys")?;
    crate::keys::init("bench", 1, &["127.0.0.1".into()], keys.path())?;
    config.identities = Some(protocol::bench::BenchIdentities {
        router: crate::keys::load(keys.path(), "bench", crate::keys::COORDINATOR)?,
        peer: crate::keys::load(keys.path(), "bench", &crate::keys::uav(0))?,
    });
    if let Some(i) = config
        .backends
        .iter()
        .position(|b| *b == protocol::bench::BenchBackend::Zenoh)
    {
        config
            .backends
            .insert(i + 1, protocol::bench::BenchBackend::ZenohQuicMtls);
    }
    let report = protocol::bench::run_bus_bench(&config).context("the bus bench failed")?;
    emit(
        &args.output,
        &report.to_table(),
        serde_json::to_value(&report)?,
    )?;
    Ok(ExitCode::SUCCESS)
}

// ---------------------------------------------------------------------------------
// plan
// ---------------------------------------------------------------------------------

/// One EGA / random-walk / plain-GA comparison, as JSON.
#[derive(Debug, Serialize)]
struct ComparisonRow {
    problem: String,
    seed: u64,
    ega_m: f64,
    random_walk_m: f64,
    plain_ga_m: f64,
    boustrophedon_flown_m: f64,
    reference_m: f64,
    ega_fitness: f64,
    random_walk_fitness: f64,
    plain_ga_fitness: f64,
}

fn plan(args: &PlanBenchArgs) -> Result<ExitCode> {
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    eprintln!("planning every shipped scenario and the 1000 x 1000, 16-UAV farm...");
    let pb = coordinator::bench::plan_bench(&now);
    let ega = coordinator::ega::EgaParams::default();
    let mut rows = Vec::new();
    let mut comparisons = Vec::new();
    for seed in 0..args.seeds {
        eprintln!("comparison, seed {seed}...");
        for c in [
            coordinator::bench::compare_coverage(seed, &ega),
            coordinator::bench::compare_point_to_point(seed, &ega),
        ]
        .into_iter()
        .flatten()
        {
            comparisons.push(c.clone());
            rows.push(ComparisonRow {
                problem: c.problem,
                seed: c.seed,
                ega_m: c.ega_m,
                random_walk_m: c.random_walk_m,
                plain_ga_m: c.plain_m,
                boustrophedon_flown_m: c.boustrophedon_flown_m,
                reference_m: c.reference_m,
                ega_fitness: c.ega_fitness,
                random_walk_fitness: c.random_walk_fitness,
                plain_ga_fitness: c.plain_fitness,
            });
        }
    }
    eprintln!("the EGA, a plain GA and the boustrophedon order on the shipped scenarios...");
    let contenders = coordinator::bench::contenders::shipped_comparisons(&now);
    eprintln!("field shapes...");
    let shapes = coordinator::bench::field_shapes::field_shape_rows(&now);
    let mut t = String::from("Planning per case (as `agrifleet plan` plans it)\n\n");
    t.push_str(&pb.table());
    t.push_str(&field_shapes_text(&shapes, &pb));
    t.push_str(
        "\nEGA, plain GA and boustrophedon order on each shipped coverage scenario: same partition, regions, swaths and seeds, every route through the same post-processing (exact transitions, turn repair); length m (ratio to the lower bound = reachable free G' area / swath, covered fraction)\n\n",
    );
    t.push_str(&coordinator::bench::contenders::comparison_markdown(
        &contenders,
    ));
    if !rows.is_empty() {
        t.push_str(
            "\nEGA against the best random walk of its initial population, a plain GA and the boustrophedon order flown (same seed; lengths in m, fitness Q in brackets, higher is better: the EGA maximises Q; reference: coverage, the boustrophedon order as the GA costs it before turn repair; S->D, the any-angle path)\n\n",
        );
        t.push_str(&coordinator::bench::comparisons_markdown(&comparisons));
    }
    let mut json = serde_json::to_value(&pb)?;
    if let Value::Object(m) = &mut json {
        m.insert("comparison".into(), serde_json::to_value(&rows)?);
        m.insert("field_shapes".into(), serde_json::to_value(&shapes)?);
        let contenders_json: Vec<Value> = contenders
            .iter()
            .map(|c| match c {
                Ok(c) => serde_json::to_value(c).unwrap_or(Value::Null),
                Err(e) => json!({ "error": e }),
            })
            .collect();
        m.insert("contenders".into(), Value::Array(contenders_json));
    }
    emit(&args.output, &t, json)?;
    let failed = pb.rows.iter().any(|r| r.error.is_some())
        || shapes.iter().any(|r| r.error.is_some())
        || contenders.iter().any(|c| c.is_err());
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

/// The field-shapes table with its heading, and the ratios of the shipped 01 and 02
/// to their lower bound (from the per-case table) against issue 17's targets.
fn field_shapes_text(
    shapes: &[coordinator::bench::field_shapes::FieldShapeRow],
    pb: &coordinator::bench::PlanBench,
) -> String {
    use coordinator::bench::field_shapes::{
        TARGET_RATIO_ELSEWHERE, TARGET_THREE_OVER_ONE, field_shape_table,
    };
    let mut t = String::from(
        "\nField shapes (issue 17), 1 m grid, scenario 01's UAV (1.5 m margin, 90 deg turns), starts placed by the loader on the south edge (the pentagon's 6 m inside its slanted south edge: the loader's own choice there is blocked in G'). Area = reachable free cells of G' x cell area (the lower bound `agrifleet plan` reports); the polygon's own area beside it. The Fields2Cover column is Fields2Cover 2.1's published figure as issue 17 quotes it, not run here.\n\n",
    );
    t.push_str(&field_shape_table(shapes));
    let _ = writeln!(
        t,
        "\nTargets (issue 17): one UAV at or below Fields2Cover's figure where given, else <= {TARGET_RATIO_ELSEWHERE}, with full coverage; three UAVs total <= {TARGET_THREE_OVER_ONE} x the one-UAV route."
    );
    for (case, target) in [
        ("01_single_uav_open_field", 1.12),
        ("02_small_orchard", 1.35),
    ] {
        if let Some(r) = pb.rows.iter().find(|r| r.case == case && r.error.is_none()) {
            let _ = writeln!(
                t,
                "{case}: route / lower bound (reachable free G' area / swath) {:.4}, target <= {target}: {}",
                r.length_over_lower_bound,
                if r.length_over_lower_bound <= target {
                    "met"
                } else {
                    "not met"
                }
            );
        }
    }
    t
}

// ---------------------------------------------------------------------------------
// latency
// ---------------------------------------------------------------------------------

fn latency(args: &LatencyArgs) -> Result<ExitCode> {
    let mut t = String::new();
    let mut flights: Vec<(String, crate::inspect::Latency)> = Vec::new();
    let mut jsons = Vec::new();
    for path in &args.logs {
        let log = crate::inspect::load(path)?;
        let l = crate::inspect::latency(&log.messages);
        let name = path.display().to_string();
        let _ = writeln!(t, "{name}");
        if !log.complete {
            t.push_str("(incomplete file: read up to its last complete chunk)\n");
        }
        t.push_str(&crate::inspect::latency_text(&l));
        let mut json = serde_json::to_value(&l)?;
        if let Value::Object(m) = &mut json {
            m.insert("log".into(), Value::String(name.clone()));
            m.insert("log_complete".into(), Value::Bool(log.complete));
        }
        jsons.push(json);
        flights.push((name, l));
    }
    let json = if flights.len() == 1 {
        jsons.remove(0)
    } else {
        let p = crate::inspect::pooled(&flights);
        let _ = writeln!(t, "\npooled over {} flights", flights.len());
        t.push_str(&crate::inspect::latency_text(&p));
        let _ = writeln!(t, "per flight (all applications):");
        for (name, l) in &flights {
            let _ = writeln!(t, "  {name}: {}", crate::inspect::stats_text(&l.all_ms));
        }
        serde_json::json!({ "flights": jsons, "pooled": serde_json::to_value(&p)? })
    };
    emit(&args.output, &t, json)?;
    Ok(ExitCode::SUCCESS)
}

// ---------------------------------------------------------------------------------
// table51
// ---------------------------------------------------------------------------------

/// The shipped scenario the paper's experiment lives in; its planner settings are the
/// ones the EGA and ID* rows use.
const PAPER_SCENARIO: &str = "04_paper_experiment";

/// What the EGA, ID* and EGA+ID* rows are configured with: the paper scenario's fleet
/// planning input (EGA parameters, fitness, energy) and its agent's ID* parameters.
#[derive(Clone)]
pub struct PaperPlanners {
    template: FleetPlanInput,
    idstar: IdStarParams,
    energy: EnergyModel,
}

impl PaperPlanners {
    /// The settings of the shipped paper scenario.
    pub fn from_shipped() -> Result<Self> {
        let scenario = scenarios::find_shipped(PAPER_SCENARIO)
            .ok_or_else(|| anyhow!("the shipped scenario {PAPER_SCENARIO} is missing"))?
            .load()?;
        let template = FleetPlanInput::from_scenario(&scenario)
            .with_context(|| format!("cannot plan {PAPER_SCENARIO}"))?;
        let agent = AgentConfig::from_scenario(&scenario, 0);
        Ok(Self {
            template,
            idstar: agent.idstar,
            energy: agent.flight.energy,
        })
    }

    /// ID* parameters for `problem`: the scenario's, with the problem's cell size,
    /// margin and turn limit (what `AgentConfig::new` derives from them).
    fn idstar_params(&self, problem: &Problem) -> IdStarParams {
        let mut p = self.idstar.clone();
        let fresh = AgentConfig::new(
            0,
            problem.cell_size(),
            problem.max_turn_rad(),
            problem.safety_margin_m(),
        )
        .idstar;
        p.smoothing.min_turn_radius_m = fresh.smoothing.min_turn_radius_m;
        p.safety.threshold_m = p.safety.threshold_m.max(problem.safety_margin_m());
        p.collision.margin_m = p.collision.margin_m.max(problem.safety_margin_m());
        p.collision.sample_step_m = fresh.collision.sample_step_m;
        p.collision.neighbourhood_m = fresh.collision.neighbourhood_m;
        p
    }

    /// The fleet planning input of `problem`: the problem's G, start and goal, the
    /// paper scenario's other settings, `seed`, one thread.
    fn point_to_point_input(&self, problem: &Problem, seed: u64) -> FleetPlanInput {
        let mut input = self.template.clone();
        input.grid = problem.grid().clone();
        input.starts = vec![problem.start()];
        input.mission = MissionKind::PointToPoint {
            goal: problem.goal(),
        };
        input.point_to_point.safety_margin_m = problem.safety_margin_m();
        input.max_turn_rad = problem.max_turn_rad();
        input.seed = seed;
        input.threads = 1;
        input
    }

    /// The EGA's route for `problem` as the fleet plans it (row [`EGA_SEEDED_ROW`]):
    /// `plan_fleet` with `MissionKind::PointToPoint` on [`Self::point_to_point_input`].
    /// The population is seeded with the any-angle shortest path and the run stops at
    /// the quality bound of that same path.
    pub fn ega(&self, problem: &Problem, seed: u64) -> Result<UavPlan, Failure> {
        let input = self.point_to_point_input(problem, seed);
        match plan_fleet(&input, None) {
            Ok(plan) => plan.uavs.into_iter().next().ok_or_else(|| {
                Failure::new(
                    FailureKind::BudgetExhausted,
                    "EGA: no feasible route within MaxGen generations",
                )
            }),
            Err(e) => Err(Failure::new(FailureKind::EndBlocked, format!("EGA: {e}"))),
        }
    }

    /// The EGA on `problem` called directly on the same input as [`Self::ega`] (same
    /// G', parameters and UAV seed), with the any-angle seed on or off and the stop
    /// rule given. `None` when no feasible route was found.
    fn point_to_point_plan(
        &self,
        problem: &Problem,
        seed: u64,
        seed_with_any_angle: bool,
        stop: StopRule,
    ) -> Result<PointToPointPlan, Failure> {
        let input = self.point_to_point_input(problem, seed);
        let gp = input
            .refined()
            .map_err(|e| Failure::new(FailureKind::EndBlocked, format!("EGA: {e}")))?;
        let setup = PointToPointSetup {
            g: &input.grid,
            gp: &gp,
            start: problem.start(),
            goal: problem.goal(),
            energy: &input.energy,
            turn: input.turn_limit(),
            fitness: &input.fitness,
            uncertainty: None,
        };
        let params = PointToPointParams {
            seed_with_any_angle,
            ..input.point_to_point.clone()
        };
        plan_point_to_point_with(
            setup,
            &params,
            &input.ega,
            uav_seed(input.seed, 0),
            None,
            stop,
            |_| {},
        )
        .ok_or_else(|| {
            Failure::new(
                FailureKind::BudgetExhausted,
                "EGA: no feasible route within MaxGen generations",
            )
        })
    }

    /// The EGA as the paper describes it (row [`EGA_PAPER_ROW`]): random-walk initial
    /// population only (no any-angle seed, and no any-angle search at all), no quality
    /// bound: it runs until eq. 3.9 holds K generations or MaxGen.
    pub fn ega_paper(&self, problem: &Problem, seed: u64) -> Result<PointToPointPlan, Failure> {
        self.point_to_point_plan(problem, seed, false, StopRule::Convergence)
    }

    /// The paper EGA row: its route flown as is.
    pub fn ega_paper_outcome(&self, problem: &Problem, seed: u64) -> PlanOutcome {
        match self.ega_paper(problem, seed) {
            Ok(p) => PlanOutcome::success(
                p.route.points,
                p.history.len(),
                Some(Curve {
                    kind: CurveKind::DistanceToTarget,
                    values: p.history.iter().map(|h| h.distance_to_target_m).collect(),
                }),
            ),
            Err(f) => PlanOutcome::failed(f, Vec::new(), 0, None),
        }
    }

    /// The seeded EGA row: its route flown as is.
    pub fn ega_outcome(&self, problem: &Problem, seed: u64) -> PlanOutcome {
        match self.ega(problem, seed) {
            Ok(u) => PlanOutcome::success(
                u.route.clone(),
                u.fitness_history.len(),
                Some(Curve {
                    kind: CurveKind::DistanceToTarget,
                    values: u.distance_to_target_history,
                }),
            ),
            Err(f) => PlanOutcome::failed(f, Vec::new(), 0, None),
        }
    }

    /// The ID* row: ID* plans S -> D with no global plan: one detour query from the
    /// start (heading at the goal) whose only rejoin point is the goal, on the known
    /// map; D* Lite, critical nodes, Bezier smoothing and the collision check.
    pub fn idstar_outcome(&self, problem: &Problem) -> PlanOutcome {
        let params = self.idstar_params(problem);
        let mut planner =
            match IdStar::new(problem.grid().clone(), params.clone(), self.energy.clone()) {
                Ok(p) => p,
                Err(e) => {
                    return PlanOutcome::failed(
                        Failure::new(FailureKind::EndBlocked, format!("ID*: {e}")),
                        Vec::new(),
                        0,
                        None,
                    );
                }
            };
        let (s, d) = (problem.start(), problem.goal());
        let query = DetourQuery {
            position: s,
            heading: (d - s).y.atan2((d - s).x),
            lead: s,
            candidates: vec![Rejoin {
                point: d,
                exit: d,
                route_s: 0.0,
            }],
        };
        let (outcome, stats) = planner.plan(&query);
        let expanded = stats.dstar.expanded;
        match outcome {
            ReplanOutcome::Planned(det) => PlanOutcome::success(
                sampled(&det.smoothed.trajectory, problem.cell_size(), s, d),
                expanded,
                None,
            ),
            ReplanOutcome::Unsafe(reason) => {
                PlanOutcome::failed(unsafe_failure("ID*", &reason), Vec::new(), expanded, None)
            }
        }
    }

    /// The EGA+ID* row: the EGA route flown by drone_agent's [`Agent`] as a fleet
    /// agent flies a coordinator plan: its critical nodes smoothed by ID*'s smoother
    /// (eq. 4.7-4.8), the smoothed trajectory checked against the known map, and
    /// wherever it comes closer than the margin, an ID* detour (D* Lite, smoothing,
    /// the collision check of eq. 4.9-4.12) spliced in. The row's route is the
    /// trajectory the agent then holds, sampled finely.
    pub fn ega_idstar_outcome(&self, problem: &Problem, seed: u64) -> PlanOutcome {
        let uav = match self.ega(problem, seed) {
            Ok(u) => u,
            Err(f) => return PlanOutcome::failed(f, Vec::new(), 0, None),
        };
        let iterations = uav.fitness_history.len();
        let mut config = AgentConfig::new(
            0,
            problem.cell_size(),
            problem.max_turn_rad(),
            problem.safety_margin_m(),
        );
        config.idstar = self.idstar_params(problem);
        config.flight.energy = self.energy.clone();
        config.flight.cruise_speed_mps = config.idstar.cruise_speed_mps;
        let (s, d) = (problem.start(), problem.goal());
        let first = uav.route.get(1).copied().unwrap_or(d) - s;
        let mut agent = match Agent::new(config, problem.grid().clone(), s, first.y.atan2(first.x))
        {
            Ok(a) => a,
            Err(e) => {
                return PlanOutcome::failed(
                    Failure::new(FailureKind::EndBlocked, format!("EGA+ID*: {e}")),
                    uav.route,
                    iterations,
                    None,
                );
            }
        };
        let plan = RoutePlan {
            plan_version: 1,
            critical_nodes: node_indices(&uav.route, &uav.critical_nodes),
            route: uav.route.clone(),
        };
        agent.handle(AgentInput::Plan(plan));
        let replans = agent.replans() as usize;
        match (agent.state(), agent.trajectory()) {
            (AgentState::Unsafe, _) => PlanOutcome::failed(
                Failure::new(
                    FailureKind::Trapped,
                    "EGA+ID*: the smoothed EGA route comes closer than the margin and ID* found no safe detour (UNSAFE)",
                ),
                agent
                    .trajectory()
                    .map_or(uav.route.clone(), |t| sampled(t, problem.cell_size(), s, d)),
                iterations + replans,
                None,
            ),
            (_, Some(t)) => PlanOutcome::success(
                sampled(t, problem.cell_size(), s, d),
                iterations + replans,
                None,
            ),
            (_, None) => PlanOutcome::failed(
                Failure::new(
                    FailureKind::PolicyFailed,
                    "EGA+ID*: the agent holds no trajectory",
                ),
                uav.route,
                iterations + replans,
                None,
            ),
        }
    }
}

/// Indices into `route` of `nodes` (in order), as a Plan message carries them.
fn node_indices(route: &[Point], nodes: &[Point]) -> Vec<u32> {
    let mut out: Vec<u32> = Vec::new();
    let mut from = 0usize;
    for c in nodes {
        if let Some(i) = route[from..].iter().position(|p| (p - c).norm() < 1e-9) {
            let idx = (from + i) as u32;
            if out.last().is_none_or(|&l| idx > l) {
                out.push(idx);
            }
            from += i;
        }
    }
    out
}

fn unsafe_failure(who: &str, reason: &UnsafeReason) -> Failure {
    match reason {
        UnsafeReason::LeadBlocked { lead } => Failure::new(
            FailureKind::EndBlocked,
            format!(
                "{who}: the start ({:.0}, {:.0}) m is blocked",
                lead.x, lead.y
            ),
        ),
        UnsafeReason::NoPath { candidates } => Failure::new(
            FailureKind::NoPath,
            format!("{who}: no path through the safety band ({candidates} rejoin points tried)"),
        ),
        UnsafeReason::CollisionCheck { failure } => Failure::new(
            FailureKind::Trapped,
            format!(
                "{who}: every smoothed path failed the collision check, last at ({:.0}, {:.0}) m (clearance {:.1} m < R_safe {:.1} m)",
                failure.point.x, failure.point.y, failure.clearance_m, failure.r_safe_m
            ),
        ),
    }
}

/// A trajectory as a polyline: sampled every 1/256 cell, so that its chords neither
/// add to the heading change over a cell (the validity check's turn measure) by more
/// than 1/256 nor cut inside a curve by more than a few millimetres at 500 m cells;
/// collinear samples dropped; from exactly `s` to exactly `d` (the validity check
/// compares the ends with S and D).
fn sampled(t: &Trajectory, cell_m: f64, s: Point, d: Point) -> Vec<Point> {
    let mut pts: Vec<Point> = Vec::new();
    for x in t.sample_points(0.0, t.length(), cell_m / 256.0) {
        if pts
            .last()
            .is_none_or(|q: &Point| (q - x).norm() > 1e-9 * cell_m)
        {
            pts.push(x);
        }
    }
    let mut out: Vec<Point> = Vec::with_capacity(pts.len());
    for (i, &p) in pts.iter().enumerate() {
        if let (Some(&a), Some(&b)) = (out.last(), pts.get(i + 1)) {
            let (u, w): (field_model::Vector, field_model::Vector) = (p - a, b - p);
            if (u.x * w.y - u.y * w.x).abs() <= 1e-12 * u.norm() * w.norm() && u.dot(&w) > 0.0 {
                continue;
            }
        }
        out.push(p);
    }
    if let Some(first) = out.first_mut()
        && (*first - s).norm() < 1e-3 * cell_m
    {
        *first = s;
    }
    if let Some(last) = out.last_mut()
        && (*last - d).norm() < 1e-3 * cell_m
    {
        *last = d;
    }
    out
}

/// All twelve planners of Table 5.1 in the paper's order, its EGA row as two: the
/// EGA as the paper describes it, then as the fleet plans with it ([`TABLE_ROWS`]).
pub fn lineup(paper: &PaperPlanners) -> Vec<BoxedPlanner> {
    let (a, b, c, d) = (paper.clone(), paper.clone(), paper.clone(), paper.clone());
    paper_lineup(ExternalPlanners {
        ega_paper: Some(Box::new(FnPlanner::new(
            EGA_PAPER_ROW,
            move |p: &Problem, seed| d.ega_paper_outcome(p, seed),
        ))),
        ega: Some(Box::new(FnPlanner::new(
            EGA_SEEDED_ROW,
            move |p: &Problem, seed| a.ega_outcome(p, seed),
        ))),
        idstar: Some(Box::new(FnPlanner::new(
            "ID*",
            move |p: &Problem, _seed| b.idstar_outcome(p),
        ))),
        ega_idstar: Some(Box::new(FnPlanner::new(
            "EGA+ID*",
            move |p: &Problem, seed| c.ega_idstar_outcome(p, seed),
        ))),
    })
}

fn table51(args: &Table51Args) -> Result<ExitCode> {
    let paper = paper_problem();
    let mut maps = vec![TableMap::new("paper", paper.clone())];
    for k in 0..args.random {
        maps.push(TableMap::new(
            format!("random-{k}"),
            random_problem(k, &paper).with_context(|| format!("random map {k}"))?,
        ));
    }
    let planners = PaperPlanners::from_shipped()?;
    let only: Option<Vec<String>> = args
        .only
        .as_ref()
        .map(|v| v.split(',').map(|s| s.trim().to_string()).collect());
    let lineup: Vec<BoxedPlanner> = lineup(&planners)
        .into_iter()
        .filter(|p| {
            only.as_ref().is_none_or(|o| {
                o.iter()
                    .any(|n| n == p.name() || (n == "EGA" && p.name().starts_with("EGA (")))
            })
        })
        .collect();
    if lineup.is_empty() {
        return Err(anyhow!(
            "--only {:?} names no planner; the rows are {}",
            args.only.as_deref().unwrap_or(""),
            TABLE_ROWS.join(", ")
        ));
    }
    let seeds: Vec<u64> = (0..args.seeds).collect();
    let quiet = args.quiet;
    let table = baselines::table::run_table_with(&lineup, &maps, &seeds, &mut |r| {
        if !quiet {
            eprintln!(
                "{:>10} map {} seed {}: valid {} feasible {} length {:.1} km, max turn {:.1} deg, {:.3} s{}",
                r.planner,
                r.map,
                r.seed,
                r.success(),
                r.feasible(),
                r.check.length_m / 1000.0,
                r.check.max_turn_rad.to_degrees(),
                r.time_s,
                r.failure
                    .as_ref()
                    .map_or(String::new(), |f| format!(" [{:?}: {}]", f.kind, f.detail))
            );
        }
    });
    let cmd = command_line();
    let md = format!(
        "Command: `{cmd}` ({})\n\n{}",
        machine_line(),
        baselines::to_markdown(&table)
    );
    let json_text = baselines::to_json(&table)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let write = |name: &str, text: &str| -> Result<PathBuf> {
        let p = args.out.join(name);
        std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?;
        Ok(p)
    };
    let files = [
        write("table51.md", &md)?,
        write("table51.json", &json_text)?,
        write("table51_paper.svg", &baselines::to_svg(&table, 0, &paper))?,
    ];
    if args.json {
        let mut v: Value = serde_json::from_str(&json_text)?;
        if let Value::Object(m) = &mut v {
            m.insert("command".into(), Value::String(cmd));
            m.insert("machine".into(), machine());
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("$ {cmd}\n# {}\n", machine_line());
        println!("{}", baselines::to_markdown(&table));
        for f in &files {
            println!("wrote {}", display(f));
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn display(p: &Path) -> String {
    p.display().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_ega_row_is_unseeded_and_runs_its_generations() -> Result<()> {
        let planners = PaperPlanners::from_shipped()?;
        let problem = paper_problem();
        let ega = &planners.template.ega;
        let paper = planners
            .ega_paper(&problem, 0)
            .map_err(|f| anyhow!("paper EGA: {}", f.detail))?;
        let seeded = planners
            .point_to_point_plan(&problem, 0, true, StopRule::AtReference)
            .map_err(|f| anyhow!("seeded EGA: {}", f.detail))?;
        // No any-angle path went in, and none was even searched.
        assert_eq!(paper.seed_length_m, None);
        assert_eq!(paper.reference_length_m, None);
        let seed_m = seeded.seed_length_m.expect("the seeded run has its seed");
        // The initial population's best is its best random walk, and no walk is the
        // any-angle path: the seeded run starts at the seed, the paper run above it.
        let first = paper.history[0];
        assert!(first.best_feasible, "a feasible walk in generation 0");
        assert_eq!(Some(first.best_length_m), paper.random_walk_best_length_m);
        assert!(
            first.best_length_m > seed_m,
            "initial best {} m is not above the any-angle seed's {seed_m} m",
            first.best_length_m
        );
        assert_eq!(seeded.history[0].best_length_m, seed_m);
        // No quality bound: only eq. 3.9 (K quiet generations) or MaxGen stops it,
        // while the seeded run stops at its bound after one generation.
        let generations = paper.history.len() - 1;
        assert!(
            generations >= ega.stall_generations.min(ega.max_generations),
            "{generations} generations, K = {}",
            ega.stall_generations
        );
        assert_eq!(
            seeded.history.len(),
            2,
            "initial population + one generation"
        );
        // The seeded row is plan_fleet's route, unchanged by this path.
        let fleet = planners
            .ega(&problem, 0)
            .map_err(|f| anyhow!("fleet EGA: {}", f.detail))?;
        assert_eq!(fleet.route, seeded.route.points);
        Ok(())
    }

    #[test]
    fn the_table51_lineup_names_both_ega_rows() -> Result<()> {
        let planners = PaperPlanners::from_shipped()?;
        let names: Vec<String> = lineup(&planners)
            .iter()
            .map(|p| p.name().to_string())
            .collect();
        assert_eq!(names, TABLE_ROWS);
        Ok(())
    }
}
