//! `agrifleet plan`: partition the field and plan every UAV's route with the EGA.

use crate::check::load_scenario;
use crate::cli::PlanArgs;
use crate::export;
use anyhow::{Context, Result};
use coordinator::fleet::{FleetPlan, FleetPlanInput, Progress, plan_fleet};
use field_model::{Cell, Point};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// The plan file of DESIGN.md section 5: per UAV the route in metres (field frame),
/// its critical nodes, length, energy and covered cells; the planning time; the
/// covered shares of the reachable cells and of the field's free ground.
#[derive(Debug, Serialize)]
pub struct PlanFile {
    /// Scenario name.
    pub scenario: String,
    /// Seed the planners used.
    pub seed: u64,
    /// Wall time of partition plus all plans, seconds.
    pub planning_time_s: f64,
    /// Mission kind: "coverage" or "point_to_point".
    pub mission: String,
    /// Grid: columns, rows, cell size.
    pub grid: GridInfo,
    /// Where the field frame sits on the earth, if the field is geo-referenced.
    pub geo: Option<scenarios::GeoReference>,
    /// The field frame in words: the projection, or local metres.
    pub frame: String,
    /// Flight altitude above the ground, metres (the fleet's).
    pub altitude_m: f64,
    /// Free reachable area / swath width (coverage), or the point-to-point reference, m.
    pub coverage_lower_bound_m: f64,
    /// Sum of route lengths, metres.
    pub total_length_m: f64,
    /// total / lower bound.
    pub coverage_ratio: f64,
    /// Cells to cover (reachable free cells of G').
    pub cells_to_cover: usize,
    /// Of those, covered by some route.
    pub cells_covered: usize,
    /// covered / to cover.
    pub coverage_fraction: f64,
    /// The field's free ground: free cells of G (the margin band included).
    pub free_cells: u64,
    /// Of those, cells whose centre lies within half a swath of some route.
    pub free_cells_covered: u64,
    /// free_cells_covered / free_cells (docs/CONVENTIONS.md).
    pub coverage_fraction_of_free: f64,
    /// Region work max / min.
    pub imbalance: f64,
    /// One entry per UAV with a route.
    pub uavs: Vec<UavRoute>,
}

/// Grid shape.
#[derive(Debug, Serialize)]
pub struct GridInfo {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Cell edge, metres.
    pub cell_size_m: f64,
}

/// One UAV's route.
#[derive(Debug, Serialize)]
pub struct UavRoute {
    /// UAV index.
    pub uav: usize,
    /// Route polyline, metres, field frame.
    pub route: Vec<[f64; 2]>,
    /// Critical nodes (where the heading changes), metres.
    pub critical_nodes: Vec<[f64; 2]>,
    /// Route length, metres.
    pub length_m: f64,
    /// Route energy, joules.
    pub energy_j: f64,
    /// Largest heading change at a vertex, radians.
    pub max_turn_rad: f64,
    /// Corners the turn limit forbids (flown by stopping and turning).
    pub sharp_corners: usize,
    /// Cells of its region.
    pub region_cells: usize,
    /// Cells its route covers.
    pub covered_cell_count: usize,
    /// The covered cells as row spans `[y, x0, x1]` (inclusive).
    pub covered_cells: Vec<[u32; 3]>,
    /// length / its lower bound.
    pub ratio: f64,
}

fn spans(cells: &[Cell]) -> Vec<[u32; 3]> {
    let mut sorted: Vec<Cell> = cells.to_vec();
    sorted.sort_unstable_by_key(|c| (c.y, c.x));
    sorted.dedup();
    let mut out: Vec<[u32; 3]> = Vec::new();
    for c in sorted {
        match out.last_mut() {
            Some(s) if s[0] == c.y && s[2] + 1 == c.x => s[2] = c.x,
            _ => out.push([c.y, c.x, c.x]),
        }
    }
    out
}

fn arr(p: &Point) -> [f64; 2] {
    [p.x, p.y]
}

/// Builds the plan file from a fleet plan.
pub fn plan_file(
    name: &str,
    geo: Option<&scenarios::GeoReference>,
    altitude_m: f64,
    input: &FleetPlanInput,
    plan: &FleetPlan,
    planning_time_s: f64,
) -> PlanFile {
    let free_ground = plan.free_ground(&input.grid, input.coverage.swath_width_m);
    PlanFile {
        scenario: name.to_string(),
        geo: geo.copied(),
        altitude_m,
        frame: match geo {
            Some(g) => g.describe(),
            None => crate::export::LOCAL_FRAME.to_string(),
        },
        seed: input.seed,
        planning_time_s,
        mission: match input.mission {
            coordinator::fleet::MissionKind::Coverage => "coverage".into(),
            coordinator::fleet::MissionKind::PointToPoint { .. } => "point_to_point".into(),
        },
        grid: GridInfo {
            width: input.grid.width(),
            height: input.grid.height(),
            cell_size_m: input.grid.cell_size(),
        },
        coverage_lower_bound_m: plan.coverage_lower_bound_m,
        total_length_m: plan.total_length_m,
        coverage_ratio: plan.coverage_ratio,
        cells_to_cover: plan.cells_to_cover,
        cells_covered: plan.cells_covered,
        coverage_fraction: plan.coverage_fraction,
        free_cells: free_ground.free_cells,
        free_cells_covered: free_ground.covered_cells,
        coverage_fraction_of_free: free_ground.fraction(),
        imbalance: plan.partition_stats.imbalance,
        uavs: plan
            .uavs
            .iter()
            .map(|u| UavRoute {
                uav: u.uav,
                route: u.route.iter().map(arr).collect(),
                critical_nodes: u.critical_nodes.iter().map(arr).collect(),
                length_m: u.length_m,
                energy_j: u.energy_j,
                max_turn_rad: u.max_turn_rad,
                sharp_corners: u.sharp_corners,
                region_cells: u.region_cells,
                covered_cell_count: u.covered_cell_count,
                covered_cells: spans(&u.covered_cells),
                ratio: u.ratio,
            })
            .collect(),
    }
}

/// Runs `agrifleet plan`.
pub fn run(args: &PlanArgs) -> Result<ExitCode> {
    let scenario = load_scenario(&args.scenario)?;
    if args.qgc.is_some() || args.waypoints.is_some() {
        // Before planning: a mission file needs latitudes and longitudes.
        export::require_geo(scenario.geo(), scenario.origin())?;
    }
    let mut input = FleetPlanInput::from_scenario(&scenario)
        .with_context(|| format!("cannot plan {}", scenario.origin()))?;
    if let Some(seed) = args.seed {
        input.seed = seed;
    }
    if let Some(t) = args.threads {
        input.threads = t.max(1);
    }
    let total = (input.starts.len() * input.ega.max_generations.max(1)) as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("planning {bar:40} {pos}/{len} generations ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    if args.quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let done = AtomicU64::new(0);
    let on_progress = |_p: Progress| {
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        bar.set_position(n.min(total));
    };
    let started = Instant::now();
    let plan = plan_fleet(&input, Some(&on_progress))
        .with_context(|| format!("planning {} failed", scenario.origin()))?;
    let elapsed = started.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let file = plan_file(
        scenario.name(),
        scenario.geo(),
        scenario.fleet().altitude_m,
        &input,
        &plan,
        elapsed,
    );
    let json = serde_json::to_string_pretty(&file)?;
    std::fs::write(&args.out, json)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    if let Some(svg) = &args.svg {
        let gp = input.refined()?;
        let text = coordinator::svg::render_svg(&gp, &plan, &input.starts, 1000.0);
        std::fs::write(svg, text).with_context(|| format!("cannot write {}", svg.display()))?;
    }
    let written = write_missions(args, &scenario, &input, &plan)?;
    println!(
        "{}: {} UAV routes in {:.2} s; {} of {} reachable cells of G' covered ({:.4}), free ground {} of {} cells of G ({:.4}); total {:.1} m = {:.3} x the lower bound {:.1} m; imbalance {:.4}",
        scenario.name(),
        file.uavs.len(),
        elapsed,
        file.cells_covered,
        file.cells_to_cover,
        file.coverage_fraction,
        file.free_cells_covered,
        file.free_cells,
        file.coverage_fraction_of_free,
        file.total_length_m,
        file.coverage_ratio,
        file.coverage_lower_bound_m,
        file.imbalance,
    );
    println!("wrote {}", args.out.display());
    for w in written {
        println!("wrote {w}");
    }
    Ok(
        if file.coverage_fraction >= 1.0 || file.mission == "point_to_point" {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        },
    )
}

/// The mission files `--qgc`, `--waypoints` and `--geojson` ask for; returns what
/// was written, for the user.
fn write_missions(
    args: &PlanArgs,
    scenario: &scenarios::Scenario,
    input: &FleetPlanInput,
    plan: &FleetPlan,
) -> Result<Vec<String>> {
    let fleet = scenario.fleet();
    let mut written = Vec::new();
    if args.qgc.is_some() || args.waypoints.is_some() {
        let missions = export::missions(
            plan,
            scenario.geo(),
            fleet.altitude_m,
            fleet.cruise_speed_mps,
            scenario.origin(),
        )?;
        if let Some(dir) = &args.qgc {
            let files = export::write_qgc(dir, &missions, fleet.cruise_speed_mps)?;
            written.push(format!(
                "{} QGroundControl missions in {}",
                files.len(),
                dir.display()
            ));
        }
        if let Some(dir) = &args.waypoints {
            let files = export::write_waypoints(dir, &missions)?;
            written.push(format!(
                "{} QGC WPL 110 waypoint files in {}",
                files.len(),
                dir.display()
            ));
        }
    }
    if let Some(path) = &args.geojson {
        let fc = export::plan_geojson(
            scenario.name(),
            plan,
            input.grid.cell_size(),
            scenario.geo(),
        );
        let text = serde_json::to_string_pretty(&fc)?;
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
        written.push(format!(
            "{} ({})",
            path.display(),
            if scenario.geo().is_some() {
                "WGS84"
            } else {
                "field metres: the field has no geo reference"
            }
        ));
    }
    Ok(written)
}
