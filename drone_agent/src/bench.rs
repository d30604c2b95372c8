//! The replanning comparison behind `agrifleet bench replan`: D* Lite's incremental
//! repair against A* from scratch, on the same cost model and the same map, after the
//! same events.
//!
//! The field is `width x height` cells with seeded random obstacle blobs (trees,
//! sheds). A UAV flies the D* Lite path from near one corner to near the opposite one;
//! at each event it has advanced `advance_cells` along its path and senses a new
//! obstacle blob `ahead_cells` ahead of it, on its path. Timed per event: D* Lite's
//! repair ([`DStarLite::repair`]: start moved with `km`, the count that chooses between
//! repairing and restarting, the changed edges or the restart, ComputeShortestPath,
//! and the path extraction) and field_model's A* from the UAV to the goal on the
//! updated map (its workspace reused, as a replanner would). The map update itself
//! (distance field and cell costs), common to both, is timed apart. After every event
//! the two path costs must be equal.
//!
//! The bad case is reported too: blobs sensed near the goal while the UAV is far away,
//! where a repair of D* Lite's backward search would redo most of its tree, so
//! [`DStarLite::repair`] restarts it instead and the row compares a fresh D* Lite
//! search (and the count before it) with A*.
//!
//! This module reads the wall clock (it measures) and draws seeded random numbers
//! (`ChaCha8Rng`, for the field and the blobs); nothing else in the crate does either.
//!
//! ```no_run
//! let report = drone_agent::bench::replan_comparison(&Default::default()).unwrap();
//! assert!(report.same_cost);
//! println!("speedup {:.1}", report.speedup);
//! ```

use crate::error::AgentError;
use crate::idstar::collision::CollisionParams;
use crate::idstar::cost::CostParams;
use crate::idstar::dstar_lite::DStarLite;
use crate::idstar::planning_map::PlanningMap;
use crate::idstar::safety::SafetyParams;
use crate::idstar::smooth_and_check;
use crate::idstar::smoothing::{Smoother, SmoothingParams, critical_nodes};
use field_model::energy::EnergyModel;
use field_model::geometry::Point;
use field_model::search::SearchWorkspace;
use field_model::{Cell, Grid};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What to run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplanBenchOptions {
    /// Grid columns; 1000 by default.
    pub width: u32,
    /// Grid rows; 1000 by default.
    pub height: u32,
    /// Cell edge, metres; 1.0 by default.
    pub cell_size_m: f64,
    /// Share of the field covered by obstacle blobs; 0.08 by default.
    pub obstacle_fraction: f64,
    /// Good-case events (obstacle sensed near the UAV); 100 by default.
    pub events: usize,
    /// Bad-case events (obstacle sensed near the goal); 10 by default.
    pub bad_case_events: usize,
    /// Cells the UAV advances along its path between events; 8 by default.
    pub advance_cells: usize,
    /// How far ahead of the UAV, in path cells, the sensed blob lies; 15 by default.
    pub ahead_cells: usize,
    /// Radius of a sensed blob, cells; 2 by default.
    pub blob_radius_cells: u32,
    /// Seed of the field and the events.
    pub seed: u64,
    /// Also smooth every repaired path and check it (turn limit, clearance, length).
    pub check_smoothing: bool,
}

impl Default for ReplanBenchOptions {
    fn default() -> Self {
        Self {
            width: 1000,
            height: 1000,
            cell_size_m: 1.0,
            obstacle_fraction: 0.08,
            events: 100,
            bad_case_events: 10,
            advance_cells: 8,
            ahead_cells: 15,
            blob_radius_cells: 2,
            seed: 7,
            check_smoothing: true,
        }
    }
}

/// Timings of one kind of event, medians over the events.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseReport {
    /// Events measured.
    pub events: usize,
    /// Median D* Lite repair time, milliseconds.
    pub median_repair_ms: f64,
    /// Median A*-from-scratch time, milliseconds.
    pub median_astar_ms: f64,
    /// `median_astar_ms / median_repair_ms`.
    pub speedup: f64,
    /// Whether every repaired path cost equalled A*'s (relative 1e-9).
    pub same_cost: bool,
    /// Largest relative difference of the costs.
    pub max_cost_rel_diff: f64,
    /// Events after which both searches agreed the goal was unreachable (undone and not
    /// timed).
    pub unreachable_events: usize,
    /// Events where one search found a path and the other did not (0 expected).
    pub mismatches: usize,
    /// Median map update time (distance field and cell costs, common to both), ms.
    pub median_map_update_ms: f64,
    /// Median vertices D* Lite expanded per repair.
    pub median_repair_expanded: usize,
    /// Median cells A* expanded per search.
    pub median_astar_expanded: usize,
}

/// Smoothing checks over the repaired paths.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SmoothingSummary {
    /// Paths smoothed.
    pub paths: usize,
    /// Largest heading change over any one-cell stretch, radians, over the paths
    /// without stop-and-turn corners.
    pub max_turn_per_cell_rad: f64,
    /// The turn limit, radians.
    pub max_turn_rad: f64,
    /// Smallest clearance D(p) over all samples, metres.
    pub min_clearance_m: f64,
    /// Smallest `D(p) - R_safe(p)` over all samples, metres (> 0: every sample clear).
    pub min_slack_m: f64,
    /// Paths the collision check refused even after tightening (ID* would then widen
    /// the band and replan).
    pub failed: usize,
    /// Paths with stop-and-turn corners (a turn the legs left no room for, flown by
    /// stopping and yawing in place: it breaks the per-cell turn limit).
    pub paths_with_stop_turns: usize,
    /// Stop-and-turn corners in them.
    pub stop_turns: usize,
    /// Largest `|smoothed length - polyline length| / polyline length`.
    pub max_length_deviation: f64,
}

/// The result of [`replan_comparison`], as printed by `agrifleet bench replan --json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplanReport {
    /// The options run.
    pub options: ReplanBenchOptions,
    /// Obstacle cells of the generated field.
    pub obstacle_cells: usize,
    /// The initial D* Lite search, milliseconds.
    pub initial_search_ms: f64,
    /// Median D* Lite repair time, good case (obstacle near the UAV), ms.
    pub median_repair_ms: f64,
    /// Median A* time, good case, ms.
    pub median_astar_ms: f64,
    /// Good-case speedup, `median_astar_ms / median_repair_ms`.
    pub speedup: f64,
    /// Whether every repaired cost matched A*'s, good and bad cases.
    pub same_cost: bool,
    /// The good case in full.
    pub near_uav: CaseReport,
    /// The bad case: obstacles sensed near the goal.
    pub near_goal: CaseReport,
    /// Smoothing of the good-case paths, when asked.
    pub smoothing: Option<SmoothingSummary>,
}

/// A generated field with a planning map, for the comparison and the criterion
/// benches.
pub struct ReplanScenario {
    /// The planning map (static G, distance field, cost model).
    pub map: PlanningMap,
    /// Where the UAV starts.
    pub start: Cell,
    /// Where it goes.
    pub goal: Cell,
    rng: ChaCha8Rng,
    /// Obstacle cells of the field.
    pub obstacle_cells: usize,
}

impl ReplanScenario {
    /// Generates the field of `opts` (seeded) with the default cost parameters. The
    /// grid is at least 40 x 40 cells.
    pub fn new(opts: &ReplanBenchOptions) -> Result<Self, AgentError> {
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
        let (w, h) = (opts.width.max(40), opts.height.max(40));
        let mut g = Grid::new(w, h, opts.cell_size_m)?;
        let start = Cell::new(20, 20);
        let goal = Cell::new(w - 21, h - 21);
        let target = (opts.obstacle_fraction.clamp(0.0, 0.5) * g.len() as f64) as usize;
        let mut placed = 0usize;
        let mut guard = 0;
        while placed < target && guard < 1_000_000 {
            guard += 1;
            let cx = rng.random_range(0..w) as i64;
            let cy = rng.random_range(0..h) as i64;
            let r = rng.random_range(1..6i64);
            let square = rng.random_bool(0.5);
            if (cx - start.x as i64).abs().max((cy - start.y as i64).abs()) < 15
                || (cx - goal.x as i64).abs().max((cy - goal.y as i64).abs()) < 15
            {
                continue;
            }
            for y in (cy - r).max(0)..=(cy + r).min(h as i64 - 1) {
                for x in (cx - r).max(0)..=(cx + r).min(w as i64 - 1) {
                    let (dx, dy) = (x - cx, y - cy);
                    if (square || dx * dx + dy * dy <= r * r)
                        && g.set_obstacle(Cell::new(x as u32, y as u32), true)
                    {
                        placed += 1;
                    }
                }
            }
        }
        let energy = EnergyModel::default();
        let threshold = SafetyParams::default().adjusted_threshold_m(
            energy.cruise_speed_mps,
            energy.wind_mps,
            false,
        );
        let obstacle_cells = g.len() - g.free_count();
        let map = PlanningMap::new(g, &CostParams::default(), &energy, threshold)?;
        Ok(Self {
            map,
            start,
            goal,
            rng,
            obstacle_cells,
        })
    }

    /// A blob of `radius` cells around `centre`, as newly blocked cells (free ones
    /// only, never the start or goal cell's neighbourhood).
    pub fn blob(&mut self, centre: Cell, radius: u32, avoid: &[Cell]) -> Vec<(Cell, bool)> {
        let g = self.map.grid();
        let r = radius as i64;
        let jitter = self.rng.random_range(0..=1i64);
        let mut out = Vec::new();
        for y in (centre.y as i64 - r)..=(centre.y as i64 + r + jitter) {
            for x in (centre.x as i64 - r)..=(centre.x as i64 + r) {
                let Some(c) = g.checked_cell(x, y) else {
                    continue;
                };
                let (dx, dy) = (x - centre.x as i64, y - centre.y as i64);
                if dx * dx + dy * dy > (r + 1) * (r + 1) || !g.is_free(c) {
                    continue;
                }
                if avoid.iter().any(|a| a.chebyshev(c) <= 2) {
                    continue;
                }
                out.push((c, true));
            }
        }
        out
    }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn median_usize(v: &mut [usize]) -> usize {
    if v.is_empty() {
        return 0;
    }
    v.sort_unstable();
    v[v.len() / 2]
}

struct Sample {
    repair_ms: f64,
    astar_ms: f64,
    update_ms: f64,
    rel_diff: f64,
    repair_expanded: usize,
    astar_expanded: usize,
}

fn summarise(samples: &[Sample], unreachable: usize, mismatches: usize) -> CaseReport {
    let mut r: Vec<f64> = samples.iter().map(|s| s.repair_ms).collect();
    let mut a: Vec<f64> = samples.iter().map(|s| s.astar_ms).collect();
    let mut u: Vec<f64> = samples.iter().map(|s| s.update_ms).collect();
    let mut re: Vec<usize> = samples.iter().map(|s| s.repair_expanded).collect();
    let mut ae: Vec<usize> = samples.iter().map(|s| s.astar_expanded).collect();
    let max_diff = samples.iter().map(|s| s.rel_diff).fold(0.0, f64::max);
    let (mr, ma) = (median(&mut r), median(&mut a));
    CaseReport {
        events: samples.len(),
        median_repair_ms: mr,
        median_astar_ms: ma,
        speedup: if mr > 0.0 { ma / mr } else { f64::INFINITY },
        same_cost: max_diff <= 1e-9 && mismatches == 0,
        max_cost_rel_diff: max_diff,
        unreachable_events: unreachable,
        mismatches,
        median_map_update_ms: median(&mut u),
        median_repair_expanded: median_usize(&mut re),
        median_astar_expanded: median_usize(&mut ae),
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Runs the comparison (see the module docs). Deterministic apart from the timings;
/// fails only on an invalid cell size.
pub fn replan_comparison(opts: &ReplanBenchOptions) -> Result<ReplanReport, AgentError> {
    let mut sc = ReplanScenario::new(opts)?;
    let (s0, g0) = (sc.map.grid().index(sc.start), sc.map.grid().index(sc.goal));
    let t = Instant::now();
    let mut dstar = DStarLite::new(sc.map.cost(), s0, g0);
    let first = dstar.compute_shortest_path(sc.map.cost());
    let initial_search_ms = ms(t);
    let mut ws = SearchWorkspace::new();
    let mut near_uav = Vec::new();
    let (mut unreachable_uav, mut mismatches_uav) = (0, 0);
    let mut smoothing = SmoothingSummary {
        paths: 0,
        max_turn_per_cell_rad: 0.0,
        max_turn_rad: std::f64::consts::PI / 6.0,
        min_clearance_m: f64::INFINITY,
        min_slack_m: f64::INFINITY,
        failed: 0,
        paths_with_stop_turns: 0,
        stop_turns: 0,
        max_length_deviation: 0.0,
    };
    let mut smoother = Smoother::new(SmoothingParams::for_turn_limit(
        opts.cell_size_m,
        std::f64::consts::PI / 6.0,
    ));
    if first.is_some() {
        let mut tries = 0;
        while near_uav.len() < opts.events && tries < 3 * opts.events {
            tries += 1;
            let Some(path) = dstar.path(sc.map.cost()) else {
                break;
            };
            if path.len() <= opts.advance_cells + opts.ahead_cells + 5 {
                break;
            }
            let at = path[opts.advance_cells];
            let centre = sc
                .map
                .grid()
                .cell(path[opts.advance_cells + opts.ahead_cells]);
            let avoid = [sc.map.grid().cell(at), sc.goal];
            let blob = sc.blob(centre, opts.blob_radius_cells, &avoid);
            match event(&mut sc, &mut dstar, &mut ws, at, &blob) {
                Event::Timed(sample) => near_uav.push(sample),
                Event::Unreachable => unreachable_uav += 1,
                Event::Mismatch => mismatches_uav += 1,
            }
            if opts.check_smoothing
                && let Some(p) = dstar.path(sc.map.cost())
            {
                check_smoothing(&sc, &p, &mut smoother, &mut smoothing);
            }
        }
    }
    // Bad case: blobs on the path near the goal while the UAV waits at the start, on
    // a fresh copy of the field.
    let mut sc = ReplanScenario::new(opts)?;
    let mut dstar = DStarLite::new(sc.map.cost(), s0, g0);
    dstar.compute_shortest_path(sc.map.cost());
    let at = s0;
    let mut near_goal = Vec::new();
    let (mut unreachable_goal, mut mismatches_goal) = (0, 0);
    for k in 0..opts.bad_case_events {
        let Some(path) = dstar.path(sc.map.cost()) else {
            break;
        };
        let back = 12 + 3 * k;
        if path.len() <= back + 5 {
            break;
        }
        let centre = sc.map.grid().cell(path[path.len() - 1 - back]);
        let avoid = [sc.map.grid().cell(at), sc.goal];
        let blob = sc.blob(centre, opts.blob_radius_cells, &avoid);
        match event(&mut sc, &mut dstar, &mut ws, at, &blob) {
            Event::Timed(sample) => near_goal.push(sample),
            Event::Unreachable => unreachable_goal += 1,
            Event::Mismatch => mismatches_goal += 1,
        }
    }
    let near_uav = summarise(&near_uav, unreachable_uav, mismatches_uav);
    let near_goal = summarise(&near_goal, unreachable_goal, mismatches_goal);
    Ok(ReplanReport {
        options: opts.clone(),
        obstacle_cells: sc.obstacle_cells,
        initial_search_ms,
        median_repair_ms: near_uav.median_repair_ms,
        median_astar_ms: near_uav.median_astar_ms,
        speedup: near_uav.speedup,
        same_cost: near_uav.same_cost && near_goal.same_cost,
        near_uav,
        near_goal,
        smoothing: (opts.check_smoothing && smoothing.paths > 0).then_some(smoothing),
    })
}

/// What one event gave.
enum Event {
    /// Both searches found a path; timings and the cost difference.
    Timed(Sample),
    /// Both agree the goal is now unreachable (the blob closed the last passage).
    Unreachable,
    /// They disagree: a bug.
    Mismatch,
}

/// One event: apply the blob, repair, A* from scratch, compare. An event that makes
/// the goal unreachable is undone (untimed) so the sequence can go on.
fn event(
    sc: &mut ReplanScenario,
    dstar: &mut DStarLite,
    ws: &mut SearchWorkspace,
    at: usize,
    blob: &[(Cell, bool)],
) -> Event {
    let t = Instant::now();
    let changes = sc.map.apply_static(blob);
    let update_ms = ms(t);
    let _ = dstar.take_stats();
    let t = Instant::now();
    let cost = dstar.repair(sc.map.cost(), at, &changes);
    let path = dstar.path(sc.map.cost());
    let repair_ms = ms(t);
    let repair_expanded = dstar.stats().expanded;
    let start = sc.map.grid().cell(at);
    let t = Instant::now();
    let a = ws.astar(sc.map.grid(), sc.map.cost(), start, sc.goal);
    let astar_ms = ms(t);
    let astar_expanded = ws.stats().expanded;
    match (cost, a, path) {
        (Some(cost), Some(a), Some(path)) => {
            let walked = sc.map.cost().path_cost(&path);
            let rel = |x: f64| (x - a.cost).abs() / a.cost.max(1e-300);
            Event::Timed(Sample {
                repair_ms,
                astar_ms,
                update_ms,
                rel_diff: rel(cost).max(rel(walked)),
                repair_expanded,
                astar_expanded,
            })
        }
        (None, None, _) => {
            let undo: Vec<(Cell, bool)> = blob.iter().map(|&(c, _)| (c, false)).collect();
            let changes = sc.map.apply_static(&undo);
            dstar.repair(sc.map.cost(), at, &changes);
            Event::Unreachable
        }
        _ => Event::Mismatch,
    }
}

fn check_smoothing(
    sc: &ReplanScenario,
    path: &[usize],
    smoother: &mut Smoother,
    out: &mut SmoothingSummary,
) {
    let map = &sc.map;
    let g = map.grid();
    let pts: Vec<Point> = path.iter().map(|&i| g.cell_center(g.cell(i))).collect();
    let t = map.threshold_m();
    let mut leg = |a: Point, b: Point| map.distance().segment_clear(g, a, b, t);
    let nodes = critical_nodes(&pts, &mut leg);
    let collision = CollisionParams::default();
    out.paths += 1;
    match smooth_and_check(map, smoother, &collision, nodes) {
        Ok((sm, check)) => {
            let traj = &sm.trajectory;
            if sm.within_turn_limit() {
                out.max_turn_per_cell_rad = out
                    .max_turn_per_cell_rad
                    .max(traj.max_heading_change(g.cell_size(), 0.05 * g.cell_size()));
            } else {
                out.paths_with_stop_turns += 1;
                out.stop_turns += traj.stop_count();
            }
            out.min_clearance_m = out.min_clearance_m.min(check.min_clearance_m);
            out.min_slack_m = out.min_slack_m.min(check.min_slack_m);
            out.max_length_deviation = out.max_length_deviation.max(sm.length_deviation());
        }
        Err(_) => out.failed += 1,
    }
}
