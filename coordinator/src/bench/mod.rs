//! The comparison tables `agrifleet bench` prints (DESIGN 6): plan time at scale,
//! coverage ratio per field, and the EGA against its own random-walk initial
//! population and a plain GA on the same seeds.
//!
//! [`plan_bench`] is `agrifleet bench plan [--json]`: every shipped scenario and the
//! synthetic scale farm ([`scale_input`]), each planned as `agrifleet plan` plans it,
//! with planning time, region imbalance, coverage fraction and route length over the
//! coverage lower bound; [`PlanBench::table`] is the printed table, the value itself
//! serialises to the JSON.
//!
//! [`field_shapes`] is the field-shapes table (rectangles, an L, an inner obstacle, a
//! slanted pentagon; one and three UAVs) and [`contenders`] the EGA, a plain GA and the
//! boustrophedon baseline side by side on the shipped scenarios (issue 17).
//!
//! The library reads no clock: the caller passes `now`, a function returning seconds.

pub mod contenders;
pub mod field_shapes;

use crate::coverage::{CoverageParams, CoverageSetup, plan_boustrophedon, plan_coverage};
use crate::ega::EgaParams;
use crate::ega::fitness::FuzzyFitness;
use crate::error::PlanError;
use crate::fleet::{FleetPlanInput, plan_fleet};
use crate::point_to_point::{PointToPointParams, PointToPointSetup, plan_point_to_point};
use crate::region::RegionMask;
use crate::testbed;
use crate::turn::TurnLimit;
use field_model::energy::EnergyModel;
use field_model::morphology::{RefineParams, refine};
use field_model::{Cell, Point};
use serde::Serialize;
use std::fmt::Write;

/// The 1000 x 1000-cell, 16-UAV farm of the scale target (2 m cells, 20 m swaths,
/// starts along the south edge, 60 random obstacles).
pub fn scale_input(seed: u64) -> FleetPlanInput {
    let starts: Vec<Point> = (0..16)
        .map(|i| Point::new(62.5 + i as f64 * 125.0, 5.0))
        .collect();
    let g = testbed::random_field(1000, 1000, 2.0, 60, 30.0, &starts, 20.0, seed);
    let mut input = FleetPlanInput::coverage(g, starts, 20.0, seed);
    input.max_turn_rad = std::f64::consts::FRAC_PI_2;
    input.refine = RefineParams {
        speck_radius_m: 0.0,
        gap_radius_m: 4.0,
        safety_margin_m: 4.0,
    };
    input.ega.population_size = 40;
    input.ega.max_generations = 120;
    input
}

/// The open field of the coverage-ratio target: scenario 01's UAV, swath (6 m), turn
/// limit and margins over 240 m x 120 m without an obstacle. Scenario 01 itself is too
/// small for the target: on 60 m x 40 m with a shed and a tree, even an ideal
/// lawnmower's turns and pass overlap weigh more than 5 % of the route.
pub fn open_field_input() -> Result<FleetPlanInput, PlanError> {
    let scenario = scenarios::find_shipped("01_single_uav_open_field")
        .ok_or_else(|| PlanError::Scenario("01_single_uav_open_field is not shipped".into()))?
        .load()
        .map_err(|e| PlanError::Scenario(e.to_string()))?;
    let mut input = FleetPlanInput::from_scenario(&scenario)?;
    input.grid = field_model::Grid::new(240, 120, 1.0)?;
    Ok(input)
}

/// Plan time at scale and the plan's figures, as a table row.
pub fn scale_row(seed: u64, now: &dyn Fn() -> f64) -> Result<String, PlanError> {
    let input = scale_input(seed);
    let t0 = now();
    let plan = plan_fleet(&input, None)?;
    let dt = now() - t0;
    Ok(format!(
        "| 1000x1000, 16 UAVs | {dt:.2} s | imbalance {:.4} | covered {}/{} | length / lower bound {:.4} |",
        plan.partition_stats.imbalance,
        plan.cells_covered,
        plan.cells_to_cover,
        plan.coverage_ratio
    ))
}

/// Coverage ratio of each named input, as table rows.
pub fn coverage_rows(inputs: &[(String, FleetPlanInput)], now: &dyn Fn() -> f64) -> String {
    let mut out = String::from(
        "| field | UAVs | time | covered | imbalance | length / lower bound |\n|---|---|---|---|---|---|\n",
    );
    for (name, input) in inputs {
        let t0 = now();
        match plan_fleet(input, None) {
            Ok(p) => {
                let _ = writeln!(
                    out,
                    "| {name} | {} | {:.2} s | {}/{} | {:.4} | {:.4} |",
                    input.starts.len(),
                    now() - t0,
                    p.cells_covered,
                    p.cells_to_cover,
                    p.partition_stats.imbalance,
                    p.coverage_ratio
                );
            }
            Err(e) => {
                let _ = writeln!(
                    out,
                    "| {name} | {} | failed: {e} | | | |",
                    input.starts.len()
                );
            }
        }
    }
    out
}

/// One EGA-versus-baselines comparison: route length (metres) of the EGA, of the
/// best random walk of its initial population and of the plain GA, same seed.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// Which problem.
    pub problem: String,
    /// Seed.
    pub seed: u64,
    /// EGA best length.
    pub ega_m: f64,
    /// Best random walk of the initial population.
    pub random_walk_m: f64,
    /// Plain GA best length.
    pub plain_m: f64,
    /// Boustrophedon order as the GA costs it, before turn repair (coverage), or the
    /// any-angle reference (point to point), metres.
    pub reference_m: f64,
    /// Coverage: the boustrophedon order flown, through the same post-processing as
    /// the EGA's and the plain GA's routes ([`plan_boustrophedon`]), metres; NaN for
    /// point to point.
    pub boustrophedon_flown_m: f64,
    /// Fitness Q of the EGA's best.
    pub ega_fitness: f64,
    /// Fitness of the best random walk.
    pub random_walk_fitness: f64,
    /// Fitness of the plain GA's best.
    pub plain_fitness: f64,
}

/// Coverage comparison on a random 80 x 60 field with obstacles.
pub fn compare_coverage(seed: u64, ega: &EgaParams) -> Option<Comparison> {
    let start = Point::new(0.5, 0.5);
    let g = testbed::random_field(80, 60, 1.0, 6, 12.0, &[start], 3.0, seed);
    let cells: Vec<Cell> = g.cells().filter(|c| g.is_free(*c)).collect();
    let region = RegionMask::from_cells(&cells);
    let energy = EnergyModel::default();
    let fitness = FuzzyFitness::default();
    let setup = CoverageSetup {
        gp: &g,
        region: &region,
        start,
        energy: &energy,
        turn: TurnLimit {
            max_turn_rad: std::f64::consts::FRAC_PI_6,
            cell_size_m: 1.0,
        },
        fitness: &fitness,
        uncertainty: None,
    };
    let params = CoverageParams::default();
    let e = plan_coverage(setup, &params, ega, seed, None, |_| {})?;
    let p = plan_coverage(setup, &params, &ega.plain(), seed, None, |_| {})?;
    Some(Comparison {
        problem: "coverage 80x60".into(),
        seed,
        ega_m: e.route.length_m,
        random_walk_m: e.random_walk_best_length_m.unwrap_or(f64::NAN),
        plain_m: p.route.length_m,
        reference_m: e.boustrophedon_length_m,
        boustrophedon_flown_m: plan_boustrophedon(setup, &params)
            .map_or(f64::NAN, |b| b.route.length_m),
        ega_fitness: e.fitness_history.last().copied().unwrap_or(f64::NAN),
        random_walk_fitness: e.random_walk_best_fitness.unwrap_or(f64::NAN),
        plain_fitness: p.fitness_history.last().copied().unwrap_or(f64::NAN),
    })
}

/// Point-to-point comparison on the paper-like map, random walks only (no any-angle
/// seed), so the GA's own contribution shows.
pub fn compare_point_to_point(seed: u64, ega: &EgaParams) -> Option<Comparison> {
    let (g, s, d) = testbed::paper_like_map(seed);
    let gp = refine(
        &g,
        &RefineParams {
            speck_radius_m: 0.0,
            gap_radius_m: 0.0,
            safety_margin_m: 1000.0,
        },
    )
    .ok()?;
    let energy = EnergyModel::default();
    let fitness = FuzzyFitness::default();
    let setup = PointToPointSetup {
        g: &g,
        gp: &gp,
        start: s,
        goal: d,
        energy: &energy,
        turn: TurnLimit {
            max_turn_rad: std::f64::consts::FRAC_PI_6,
            cell_size_m: 500.0,
        },
        fitness: &fitness,
        uncertainty: None,
    };
    let params = PointToPointParams {
        seed_with_any_angle: false,
        ..Default::default()
    };
    let e = plan_point_to_point(setup, &params, ega, seed, None, |_| {})?;
    let p = plan_point_to_point(setup, &params, &ega.plain(), seed, None, |_| {});
    let plain_m = p.as_ref().map_or(f64::NAN, |p| p.route.length_m);
    Some(Comparison {
        problem: "paper map S->D".into(),
        seed,
        ega_m: e.route.length_m,
        random_walk_m: e.random_walk_best_length_m.unwrap_or(f64::NAN),
        plain_m,
        reference_m: e.reference_length_m.unwrap_or(f64::NAN),
        boustrophedon_flown_m: f64::NAN,
        ega_fitness: e.history.last().map_or(f64::NAN, |h| h.best_fitness),
        random_walk_fitness: e.history.first().map_or(f64::NAN, |h| h.best_fitness),
        plain_fitness: p
            .as_ref()
            .and_then(|p| p.history.last())
            .map_or(f64::NAN, |h| h.best_fitness),
    })
}

/// The EGA / random-walk / plain-GA table over `seeds`.
pub fn comparison_table(seeds: &[u64]) -> String {
    let ega = EgaParams::default();
    let rows: Vec<Comparison> = seeds
        .iter()
        .flat_map(|&s| [compare_coverage(s, &ega), compare_point_to_point(s, &ega)])
        .flatten()
        .collect();
    comparisons_markdown(&rows)
}

/// `rows` as the markdown table `bench plan` prints.
pub fn comparisons_markdown(rows: &[Comparison]) -> String {
    let mut out = String::from(
        "| problem | seed | EGA m (Q) | best random walk m (Q) | plain GA m (Q) | boustrophedon flown m | reference m |\n|---|---|---|---|---|---|---|\n",
    );
    for c in rows {
        let _ = writeln!(
            out,
            "| {} | {} | {:.1} ({:.4}) | {:.1} ({:.4}) | {:.1} ({:.4}) | {} | {:.1} |",
            c.problem,
            c.seed,
            c.ega_m,
            c.ega_fitness,
            c.random_walk_m,
            c.random_walk_fitness,
            c.plain_m,
            c.plain_fitness,
            flown_text(c.boustrophedon_flown_m),
            c.reference_m
        );
    }
    out
}

/// A flown boustrophedon length as a table cell ("-" where there is none).
pub fn flown_text(m: f64) -> String {
    if m.is_nan() {
        "-".into()
    } else {
        format!("{m:.1}")
    }
}

/// The scale targets the bench table states: partition plus all plans within this
/// many seconds on a 2-core machine...
pub const TARGET_PLAN_S: f64 = 5.0;
/// ... with regions at most this imbalanced.
pub const TARGET_IMBALANCE: f64 = 1.02;
/// Route length over the coverage lower bound on an open field (issue 4).
pub const TARGET_OPEN_FIELD_RATIO: f64 = 1.05;

/// One planning case of [`plan_bench`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlanBenchRow {
    /// Scenario name (`01_single_uav_open_field`, ...) or `synthetic_1000x1000_16`.
    pub case: String,
    /// "coverage" or "point_to_point".
    pub mission: String,
    /// Grid columns.
    pub width: u32,
    /// Grid rows.
    pub height: u32,
    /// Cell edge, metres.
    pub cell_size_m: f64,
    /// UAVs.
    pub uavs: usize,
    /// Wall time of building the input and planning it (refine, partition, every
    /// UAV's plan), seconds: what `agrifleet plan` reports.
    pub planning_s: f64,
    /// Wall time of refine plus partition alone, measured in a separate call, seconds.
    pub partition_s: f64,
    /// Largest region's work over the smallest's.
    pub imbalance: f64,
    /// Covered / reachable free cells of G'.
    pub coverage_fraction: f64,
    /// Cells to cover.
    pub cells_to_cover: usize,
    /// Sum of route lengths, metres.
    pub total_length_m: f64,
    /// Coverage lower bound (area / swath width; point to point: the any-angle
    /// reference), metres.
    pub lower_bound_m: f64,
    /// `total_length_m / lower_bound_m`.
    pub length_over_lower_bound: f64,
    /// Corners the turn limit forbids, over all routes.
    pub sharp_corners: usize,
    /// UAVs whose region does not hold their start.
    pub ferrying_uavs: usize,
    /// Why the case failed, if it did (the other figures are then zero).
    pub error: Option<String>,
}

/// What `agrifleet bench plan` reports.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlanBench {
    /// One row per shipped scenario, then the synthetic scale farm.
    pub rows: Vec<PlanBenchRow>,
    /// [`TARGET_PLAN_S`].
    pub target_plan_s: f64,
    /// [`TARGET_IMBALANCE`].
    pub target_imbalance: f64,
    /// [`TARGET_OPEN_FIELD_RATIO`].
    pub target_open_field_ratio: f64,
}

fn bench_row(
    case: &str,
    input: Result<FleetPlanInput, PlanError>,
    build_s: f64,
    now: &dyn Fn() -> f64,
) -> PlanBenchRow {
    let mut row = PlanBenchRow {
        case: case.to_string(),
        mission: String::new(),
        width: 0,
        height: 0,
        cell_size_m: 0.0,
        uavs: 0,
        planning_s: 0.0,
        partition_s: 0.0,
        imbalance: 0.0,
        coverage_fraction: 0.0,
        cells_to_cover: 0,
        total_length_m: 0.0,
        lower_bound_m: 0.0,
        length_over_lower_bound: 0.0,
        sharp_corners: 0,
        ferrying_uavs: 0,
        error: None,
    };
    let input = match input {
        Ok(i) => i,
        Err(e) => {
            row.error = Some(e.to_string());
            return row;
        }
    };
    row.mission = match input.mission {
        crate::fleet::MissionKind::Coverage => "coverage".into(),
        crate::fleet::MissionKind::PointToPoint { .. } => "point_to_point".into(),
    };
    row.width = input.grid.width();
    row.height = input.grid.height();
    row.cell_size_m = input.grid.cell_size();
    row.uavs = input.starts.len();
    let t0 = now();
    let plan = plan_fleet(&input, None);
    row.planning_s = build_s + (now() - t0);
    match plan {
        Ok(p) => {
            row.imbalance = p.partition_stats.imbalance;
            row.coverage_fraction = p.coverage_fraction;
            row.cells_to_cover = p.cells_to_cover;
            row.total_length_m = p.total_length_m;
            row.lower_bound_m = p.coverage_lower_bound_m;
            row.length_over_lower_bound = p.coverage_ratio;
            row.sharp_corners = p.uavs.iter().map(|u| u.sharp_corners).sum();
            row.ferrying_uavs = p.partition_stats.ferrying_uavs.len();
        }
        Err(e) => row.error = Some(e.to_string()),
    }
    if row.error.is_none() && input.mission == crate::fleet::MissionKind::Coverage {
        let t0 = now();
        let part = input.refined().and_then(|gp| {
            let starts = input.start_cells(&gp)?;
            crate::partition::partition(&gp, &starts, &input.partition)
        });
        row.partition_s = now() - t0;
        if let Err(e) = part {
            row.error = Some(e.to_string());
        }
    }
    row
}

/// Plans every shipped scenario (as `agrifleet plan` does: `from_scenario`, then
/// `plan_fleet`), the open field [`open_field_input`] and the synthetic scale farm
/// [`scale_input`]`(5)`, timing each with
/// `now` (seconds).
pub fn plan_bench(now: &dyn Fn() -> f64) -> PlanBench {
    let mut rows = Vec::new();
    for sh in scenarios::shipped() {
        let t0 = now();
        let input = sh
            .load()
            .map_err(|e| PlanError::Scenario(e.to_string()))
            .and_then(|s| FleetPlanInput::from_scenario(&s));
        let build = now() - t0;
        rows.push(bench_row(sh.name, input, build, now));
    }
    let t0 = now();
    let input = open_field_input();
    let build = now() - t0;
    rows.push(bench_row("synthetic_open_field_240x120", input, build, now));
    let t0 = now();
    let input = scale_input(5);
    let build = now() - t0;
    rows.push(bench_row("synthetic_1000x1000_16", Ok(input), build, now));
    PlanBench {
        rows,
        target_plan_s: TARGET_PLAN_S,
        target_imbalance: TARGET_IMBALANCE,
        target_open_field_ratio: TARGET_OPEN_FIELD_RATIO,
    }
}

impl PlanBench {
    /// The Markdown table `agrifleet bench plan` prints.
    pub fn table(&self) -> String {
        let mut out = String::from(
            "| case | grid | UAVs | plan s | partition s | imbalance | covered | length / lower bound | sharp corners | ferrying |\n|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for r in &self.rows {
            if let Some(e) = &r.error {
                let _ = writeln!(
                    out,
                    "| {} | | {} | failed: {e} | | | | | | |",
                    r.case, r.uavs
                );
                continue;
            }
            let _ = writeln!(
                out,
                "| {} | {}x{} of {} m | {} | {:.2} | {:.2} | {:.4} | {:.4} | {:.4} | {} | {} |",
                r.case,
                r.width,
                r.height,
                r.cell_size_m,
                r.uavs,
                r.planning_s,
                r.partition_s,
                r.imbalance,
                r.coverage_fraction,
                r.length_over_lower_bound,
                r.sharp_corners,
                r.ferrying_uavs
            );
        }
        let _ = writeln!(
            out,
            "\nTargets: at 1000 x 1000 cells and 16 UAVs plan <= {} s on a 2-core machine; imbalance <= {}; coverage 1; length / lower bound <= {} on the open field. Point to point: length / lower bound is over the any-angle reference.",
            self.target_plan_s, self.target_imbalance, self.target_open_field_ratio
        );
        out
    }
}
