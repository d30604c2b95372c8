//! `agrifleet bench safety`: the randomised safety sweep (issue 20). Generated fleets
//! ([`RandomFleet`]: orchards and open fields, 1-3 machines on random routes, 3-10
//! UAVs) and, with `--shipped`, the shipped orchard sweep, each flown to its end in
//! one thread by the single-process [`Harness`] (the mission `agrifleet up` flies),
//! on `--jobs` threads at once.
//!
//! One line per fleet, in seed order whatever finished first, marked `FAIL` with the
//! targets it missed ([`Breach`]), or `error` when the harness could not fly it; then
//! a summary. Every figure but the wall times depends on the seeds alone. The
//! missions' own log lines are muted: a failing fleet's scenario, written with
//! `--write-failing`, flies again with `agrifleet up FILE`, logs and all.

use crate::bench::OutputArgs;
use agrifleet_harness::{Breach, Harness, RandomFleet, breaches, random_fleet, shipped_sweep};
use anyhow::{Context, Result, anyhow};
use clap::Args;
use coordinator::mission::MissionReport;
use scenarios::Scenario;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Instant;

/// Generated fleets flown when neither `--fleets`, `--seeds` nor `--shipped` says.
const DEFAULT_FLEETS: u64 = 200;

/// `agrifleet bench safety`.
#[derive(Debug, Args)]
pub struct SafetyArgs {
    /// Generated fleets to fly, sweep seeds `--seed`, `--seed` + 1, ... [default: 200,
    /// or none with `--shipped`].
    #[arg(long)]
    pub fleets: Option<u64>,
    /// The first sweep seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Exactly these sweep seeds (comma-separated), instead of `--fleets` from `--seed`.
    #[arg(long, value_delimiter = ',', conflicts_with = "fleets")]
    pub seeds: Vec<u64>,
    /// Also fly the shipped sweep: the orchard (02) with 3 to 10 UAVs, seeds 2 to 4,
    /// starts left to the coordinator, as scripts/orchard-sweep.sh flies it (24 fleets).
    #[arg(long)]
    pub shipped: bool,
    /// Fly every fleet without the climb over machinery: the scenario's
    /// `fleet.max_altitude_m` is left out, so no UAV leaves its flight altitude.
    #[arg(long)]
    pub no_climb: bool,
    /// Fleets flown at once, one thread each [default: the available cores].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Write each fleet that misses a target as a scenario file `<name>.toml` in DIR,
    /// to fly again with `agrifleet up`.
    #[arg(long, value_name = "DIR")]
    pub write_failing: Option<PathBuf>,
    /// Exit with status 1 when any fleet misses a target (or cannot be flown).
    #[arg(long)]
    pub require_safe: bool,
    /// Exit with status 1 when more than this many fleets miss a target: a guard
    /// against getting worse while the targets are not met yet (CI's short sweep).
    #[arg(long, value_name = "N", conflicts_with = "require_safe")]
    pub max_unsafe: Option<usize>,
    /// Output.
    #[command(flatten)]
    pub output: OutputArgs,
}

/// One fleet to fly: how the line names it, its scenario's name and text.
struct SweepFleet {
    /// `seed 17`, or `shipped s2 n3`.
    label: String,
    /// The sweep seed of a generated fleet.
    seed: Option<u64>,
    /// What kind of field, for the line.
    kind: &'static str,
    /// The scenario's name (the file name `--write-failing` gives it).
    name: String,
    /// The scenario text.
    text: String,
}

/// What flying one fleet gave.
struct Flown {
    /// A few words on the scenario: size, UAVs, machines (none if it did not load).
    describe: Option<String>,
    /// The mission's report, or why there is none.
    report: Result<MissionReport, String>,
    /// Wall time, seconds.
    wall_s: f64,
}

impl Flown {
    /// The names of the targets the mission missed ([`Breach::name`]), or `error` alone
    /// when there is no report to judge.
    fn missed(&self) -> Vec<&'static str> {
        match &self.report {
            Ok(r) => breaches(r).into_iter().map(Breach::name).collect(),
            Err(_) => vec!["error"],
        }
    }

    /// Flown, and every target met.
    fn is_safe(&self) -> bool {
        self.missed().is_empty()
    }
}

/// What the text output printed so far, for `--out`; nothing with `--json`.
struct TextOut {
    on: bool,
    text: String,
}

impl TextOut {
    /// Prints `s` (and keeps it) unless the output is JSON.
    fn print(&mut self, s: &str) {
        if self.on {
            print!("{s}");
            self.text.push_str(s);
        }
    }
}

/// Runs `agrifleet bench safety`.
pub fn run(args: &SafetyArgs) -> Result<ExitCode> {
    let fleets = fleets(args)?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, fleets.len().max(1));
    let started = Instant::now();
    let mut out = TextOut {
        on: !args.output.json,
        text: String::new(),
    };
    out.print(&format!(
        "$ {}\n# {}\n\n",
        crate::bench::command_line(),
        crate::bench::machine_line()
    ));
    let mut flown = Vec::with_capacity(fleets.len());
    fly_in_order(&fleets, jobs, |i, f| {
        out.print(&(line(&fleets[i], &f) + "\n"));
        flown.push(f);
    });
    let wall_s = started.elapsed().as_secs_f64();
    out.print(&format!("\n{}", summary(&fleets, &flown, wall_s, jobs)));
    if let Some(dir) = &args.write_failing {
        let written = write_failing(dir, &fleets, &flown)?;
        out.print(&format!(
            "wrote {written} failing scenarios to {}\n",
            dir.display()
        ));
    }
    if args.output.json {
        crate::bench::emit(&args.output, "", to_json(&fleets, &flown, wall_s, jobs))?;
    } else if let Some(path) = &args.output.out {
        std::fs::write(path, &out.text)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let unsafe_fleets = flown.iter().filter(|f| !f.is_safe()).count();
    let allowed = if args.require_safe {
        Some(0)
    } else {
        args.max_unsafe
    };
    Ok(match allowed {
        Some(n) if unsafe_fleets > n => {
            eprintln!("{unsafe_fleets} fleets missed a target; at most {n} may");
            ExitCode::FAILURE
        }
        _ => ExitCode::SUCCESS,
    })
}

/// The fleets the arguments name: generated ones in seed order, then the shipped
/// sweep's.
fn fleets(args: &SafetyArgs) -> Result<Vec<SweepFleet>> {
    let seeds: Vec<u64> = if !args.seeds.is_empty() {
        args.seeds.clone()
    } else {
        let n = args
            .fleets
            .unwrap_or(if args.shipped { 0 } else { DEFAULT_FLEETS });
        (0..n).map(|i| args.seed.wrapping_add(i)).collect()
    };
    let mut out: Vec<SweepFleet> = seeds.into_iter().map(generated).collect();
    if args.shipped {
        for (seed, count) in shipped_sweep::fleets() {
            let text = shipped_sweep::orchard_text(seed, count).ok_or_else(|| {
                anyhow!("the shipped orchard no longer has the lines the shipped sweep edits")
            })?;
            out.push(SweepFleet {
                label: format!("shipped s{seed} n{count}"),
                seed: None,
                kind: "shipped_orchard",
                name: format!("orchard_s{seed}_n{count}"),
                text,
            });
        }
    }
    if args.no_climb {
        for f in &mut out {
            f.text = without_climb(&f.text);
        }
    }
    Ok(out)
}

/// A scenario's text without its `fleet.max_altitude_m`: its UAVs never climb.
fn without_climb(text: &str) -> String {
    text.lines()
        .filter(|l| !l.trim_start().starts_with("max_altitude_m"))
        .map(|l| format!("{l}\n"))
        .collect()
}

/// The generated fleet of sweep seed `seed`.
fn generated(seed: u64) -> SweepFleet {
    let fleet = RandomFleet::generate(seed);
    SweepFleet {
        label: format!("seed {seed}"),
        seed: Some(seed),
        kind: fleet.kind.name(),
        name: fleet.name(),
        text: fleet.toml(),
    }
}

/// Flies every fleet on `jobs` threads and hands each result to `each` in the fleets'
/// order, as soon as it and all before it are done.
fn fly_in_order(fleets: &[SweepFleet], jobs: usize, mut each: impl FnMut(usize, Flown)) {
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel();
        for _ in 0..jobs {
            let (tx, next) = (tx.clone(), &next);
            scope.spawn(move || {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(fleet) = fleets.get(i) else { break };
                    if tx.send((i, fly(fleet))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut done = BTreeMap::new();
        let mut due = 0;
        for (i, flown) in rx {
            done.insert(i, flown);
            while let Some(flown) = done.remove(&due) {
                each(due, flown);
                due += 1;
            }
        }
    });
}

/// Flies one fleet to its end with its log lines muted; a scenario that does not
/// load, a harness error or a panic is its report's error.
fn fly(fleet: &SweepFleet) -> Flown {
    let started = Instant::now();
    let mut describe = None;
    let report =
        tracing::subscriber::with_default(tracing::subscriber::NoSubscriber::default(), || {
            catch_unwind(AssertUnwindSafe(|| {
                let scenario = Scenario::parse(&fleet.text, &format!("{}.toml", fleet.name))
                    .map_err(|e| format!("scenario: {e}"))?;
                describe = Some(describe_scenario(fleet.kind, &scenario));
                Harness::new(&scenario)
                    .and_then(Harness::fly)
                    .map_err(|e| format!("harness: {e}"))
            }))
            .unwrap_or_else(|panic| Err(format!("panic: {}", panic_message(&*panic))))
        });
    Flown {
        describe,
        report,
        wall_s: started.elapsed().as_secs_f64(),
    }
}

/// A caught panic's message.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "(no message)".into())
}

/// What the scenario is, in the words of [`random_fleet::describe`].
fn describe_scenario(kind: &str, s: &Scenario) -> String {
    let machines: Vec<_> = s.equipment().iter().map(|e| &e.event).collect();
    let size = [s.field().width_m(), s.field().height_m()];
    random_fleet::describe(kind, size, s.fleet().count, &machines)
}

/// The fleet's line: `ok` or `FAIL`, what it is, what the mission gave, and in
/// brackets the targets it missed.
fn line(fleet: &SweepFleet, f: &Flown) -> String {
    let mark = if f.is_safe() { "ok  " } else { "FAIL" };
    let what = f.describe.as_deref().unwrap_or(&fleet.name);
    let figures = match &f.report {
        Ok(r) => figures(r),
        Err(e) => format!("error: {e}"),
    };
    let missed = f.missed();
    let mut line = format!(
        "{mark} {:<17} {what}: {figures}, wall {:.1} s",
        fleet.label, f.wall_s
    );
    if !missed.is_empty() {
        let _ = write!(line, "  [{}]", missed.join(", "));
    }
    line
}

/// Outcome (with why it failed, unless the collisions say), collisions, clearance
/// against the margin, separation against the radius, cells covered and simulated
/// time.
fn figures(r: &MissionReport) -> String {
    let m = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
    let outcome = match &r.failure {
        Some(why) if r.collisions == 0 => format!("{} ({why})", r.outcome),
        _ => r.outcome.clone(),
    };
    format!(
        "{outcome}, collisions {}, clearance {} (margin {:.2}), separation {} (radius {:.2}), \
         covered {}/{} cells, sim {:.1} s",
        r.collisions,
        m(r.min_clearance_m),
        r.margin_m,
        m(r.min_separation_m),
        r.separation_radius_m,
        r.cells_covered,
        r.cells_to_cover,
        r.sim_duration_s
    )
}

/// Fleets that missed each target (and that could not be flown), by label.
fn failures<'a>(fleets: &'a [SweepFleet], flown: &[Flown]) -> Vec<(&'static str, Vec<&'a str>)> {
    let mut by: Vec<(&'static str, Vec<&str>)> =
        Breach::ALL.iter().map(|b| (b.name(), Vec::new())).collect();
    by.push(("error", Vec::new()));
    for (fleet, f) in fleets.iter().zip(flown) {
        for name in f.missed() {
            if let Some((_, labels)) = by.iter_mut().find(|(n, _)| *n == name) {
                labels.push(&fleet.label);
            }
        }
    }
    by
}

/// Fleets, completed and safe ones, the wall time; then per target how many fleets
/// missed it, and which.
fn summary(fleets: &[SweepFleet], flown: &[Flown], wall_s: f64, jobs: usize) -> String {
    let completed = flown
        .iter()
        .filter(|f| f.report.as_ref().is_ok_and(|r| r.outcome == "completed"))
        .count();
    let safe = flown.iter().filter(|f| f.is_safe()).count();
    let mut out = format!(
        "fleets {}: completed {completed}, safe {safe}, missed a target {}; wall {wall_s:.1} s on {jobs} thread{}\n",
        flown.len(),
        flown.len() - safe,
        if jobs == 1 { "" } else { "s" }
    );
    let heading = |name: &str| match name {
        "failed" => "not completed",
        "coverage" => "incomplete coverage",
        "collision" => "with collisions",
        "clearance" => "clearance breaches",
        "separation" => "separation breaches",
        _ => "harness errors",
    };
    for (name, labels) in failures(fleets, flown) {
        let _ = write!(out, "{:<20} {:>4}", heading(name), labels.len());
        if !labels.is_empty() {
            let _ = write!(out, "  {}", labels.join(", "));
        }
        out.push('\n');
    }
    out
}

/// Writes every fleet that is not safe as `<dir>/<name>.toml`; returns how many.
fn write_failing(dir: &Path, fleets: &[SweepFleet], flown: &[Flown]) -> Result<usize> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = 0;
    for (fleet, f) in fleets.iter().zip(flown) {
        if f.is_safe() {
            continue;
        }
        let path = dir.join(format!("{}.toml", fleet.name));
        std::fs::write(&path, &fleet.text)
            .with_context(|| format!("cannot write {}", path.display()))?;
        written += 1;
    }
    Ok(written)
}

/// Every fleet's figures and the summary, as JSON.
fn to_json(fleets: &[SweepFleet], flown: &[Flown], wall_s: f64, jobs: usize) -> Value {
    let lines: Vec<Value> = fleets
        .iter()
        .zip(flown)
        .map(|(fleet, f)| {
            let mut v = json!({
                "label": fleet.label,
                "seed": fleet.seed,
                "kind": fleet.kind,
                "name": fleet.name,
                "describe": f.describe,
                "safe": f.is_safe(),
                "missed": f.missed(),
                "wall_s": f.wall_s,
            });
            match &f.report {
                Ok(r) => {
                    v["outcome"] = json!(r.outcome);
                    v["failure"] = json!(r.failure);
                    v["collisions"] = json!(r.collisions);
                    v["min_clearance_m"] = json!(r.min_clearance_m);
                    v["margin_m"] = json!(r.margin_m);
                    v["min_separation_m"] = json!(r.min_separation_m);
                    v["separation_radius_m"] = json!(r.separation_radius_m);
                    v["coverage_fraction"] = json!(r.coverage_fraction);
                    v["cells_covered"] = json!(r.cells_covered);
                    v["cells_to_cover"] = json!(r.cells_to_cover);
                    v["sim_duration_s"] = json!(r.sim_duration_s);
                }
                Err(e) => v["error"] = json!(e),
            }
            v
        })
        .collect();
    let missed: serde_json::Map<String, Value> = failures(fleets, flown)
        .into_iter()
        .map(|(name, labels)| (name.to_string(), json!(labels)))
        .collect();
    json!({
        "fleets": lines,
        "summary": {
            "fleets": flown.len(),
            "completed": flown.iter().filter(|f| f.report.as_ref().is_ok_and(|r| r.outcome == "completed")).count(),
            "safe": flown.iter().filter(|f| f.is_safe()).count(),
            "missed": missed,
            "wall_s": wall_s,
            "jobs": jobs,
        },
    })
}
