//! A planning input from a scenario file: what `agrifleet plan SCENARIO` plans.
//!
//! [`FleetPlanInput::from_scenario`] maps every key of a loaded
//! [`scenarios::Scenario`] that global planning depends on (see `scenarios/README.md`
//! for the keys):
//!
//! | scenario | planning input |
//! | --- | --- |
//! | known field at t = 0 (`known_field().occupancy_at(0)`) | `grid` (G) |
//! | `[refine]` + the dilation that keeps whole G' cells `fleet.safety_margin_m` clear (`refine_params()`) | `refine` |
//! | `fleet.starts` (placed or given) | `starts` |
//! | `[fleet.energy]`, `fleet.cruise_speed_mps`, `environment.wind_mps` (`energy_model()`) | `energy` |
//! | `fleet.max_turn_deg` (degrees) | `max_turn_rad` (radians) |
//! | `fleet.swath_width_m` | `coverage.swath_width_m` |
//! | `planner.ega.sweep_angles` (n) | `coverage.candidate_angles` = `k pi / n`, k < n |
//! | `planner.ega.local_search` | `coverage.local_search_passes` |
//! | `fleet.safety_margin_m` | `point_to_point.safety_margin_m` |
//! | `planner.ega.population`, `max_generations`, `crossover_prob`, `mutation_prob`, `convergence_epsilon`, `convergence_generations`, `mutation_threshold`, `elitism` | `ega` (PopSize, MaxGen, P_c, P_m, epsilon and K of eq. 3.9, theta of 3.4.5, elite) |
//! | `planner.ega.weights`, `uncertainty_alpha` | `fitness` (w1, w2, w3 of eq. 3.5, w4 of eq. 3.3's interest term, alpha of eq. 3.6) |
//! | `planner.partition.max_iterations`, `imbalance_tolerance` | `partition` |
//! | known equipment routes, known obstructions and crops that block later in the mission | `uncertainty` (omega of eq. 3.6) |
//! | `seed` | `seed` |
//! | `mission.kind` (+ `goal`) | `mission` |
//!
//! Not mapped, because global planning does not depend on them: the ID* parameters,
//! sensor radius, battery, altitude, time factor, transport and the hidden obstacles
//! and unknown events (the coordinator does not know them). Interest zones stay in the
//! grid's interest layer, which the coverage fitness reads (w4); partition work counts
//! cells (flight work is area), see
//! [`crate::partition::PartitionParams::weight_by_interest`].

use crate::error::PlanError;
use crate::fleet::{FleetPlanInput, MissionKind};
use field_model::{Grid, Point};
use scenarios::Scenario;

/// Uncertainty of a cell an equipment footprint sweeps over along its known route.
pub const EQUIPMENT_UNCERTAINTY: f32 = 1.0;
/// Uncertainty of a cell a known event blocks later in the mission (an obstruction
/// that appears, a crop that grows past the flight floor).
pub const LATER_EVENT_UNCERTAINTY: f32 = 0.5;

impl FleetPlanInput {
    /// The planning input of scenario `s` (see the module docs for the key mapping).
    ///
    /// Errors: a start of a coverage fleet or the point-to-point start outside the
    /// field, or a fleet too large for the partition's labels, as [`PlanError`]s that
    /// name the UAV or the parameter. A start on an obstacle of G' is reported by
    /// [`crate::fleet::plan_fleet`], which refines the grid.
    pub fn from_scenario(s: &Scenario) -> Result<FleetPlanInput, PlanError> {
        let mut known = s.known_field();
        let grid = known.occupancy_at(0.0);
        let fleet = s.fleet();
        let (starts, mission) = match &s.mission().kind {
            scenarios::MissionKind::Coverage => (fleet.starts.clone(), MissionKind::Coverage),
            scenarios::MissionKind::PointToPoint { start, goal } => {
                (vec![*start], MissionKind::PointToPoint { goal: *goal })
            }
        };
        if starts.is_empty() {
            return Err(PlanError::EmptyFleet);
        }
        if starts.len() >= crate::partition::NO_REGION as usize {
            return Err(PlanError::InvalidParameter {
                name: "fleet.count",
                value: starts.len() as f64,
                why: "at most 65534 UAVs",
            });
        }
        for (uav, p) in starts.iter().enumerate() {
            if grid.cell_at(*p).is_none() {
                return Err(PlanError::StartBlocked {
                    uav,
                    x: (p.x / grid.cell_size()).floor() as i64,
                    y: (p.y / grid.cell_size()).floor() as i64,
                    why: "outside the grid",
                });
            }
        }
        let max_turn_rad = fleet.max_turn_rad();
        // The loader already refuses what is outside [MIN_TURN_DEG, 180); a scenario
        // built in code is checked the same way here.
        if !(scenarios::MIN_TURN_DEG..180.0).contains(&fleet.max_turn_deg) {
            return Err(PlanError::InvalidParameter {
                name: "fleet.max_turn_deg",
                value: fleet.max_turn_deg,
                why: "must be in [1, 180) degrees (scenarios::MIN_TURN_DEG)",
            });
        }
        let planner = s.planner();
        let ega_cfg = &planner.ega;
        let mut input = FleetPlanInput::coverage(grid, starts, fleet.swath_width_m, s.seed());
        input.refine = s.refine_params();
        input.energy = s.energy_model();
        input.max_turn_rad = max_turn_rad;
        let n_angles = ega_cfg.sweep_angles.max(1);
        input.coverage.candidate_angles = (0..n_angles)
            .map(|k| k as f64 * std::f64::consts::PI / n_angles as f64)
            .collect();
        input.coverage.local_search_passes = ega_cfg.local_search;
        input.point_to_point.safety_margin_m = fleet.safety_margin_m;
        input.ega.population_size = ega_cfg.population;
        input.ega.max_generations = ega_cfg.max_generations;
        input.ega.crossover_probability = ega_cfg.crossover_prob;
        input.ega.mutation_probability = ega_cfg.mutation_prob;
        input.ega.epsilon = ega_cfg.convergence_epsilon;
        input.ega.stall_generations = ega_cfg.convergence_generations;
        input.ega.mutation_threshold = ega_cfg.mutation_threshold;
        input.ega.elite = ega_cfg.elitism;
        input.fitness.w_length = ega_cfg.weights.length;
        input.fitness.w_energy = ega_cfg.weights.energy;
        input.fitness.w_area = ega_cfg.weights.area;
        input.fitness.w_interest = ega_cfg.weights.interest;
        input.fitness.alpha = ega_cfg.uncertainty_alpha;
        input.partition.max_iterations = planner.partition.max_iterations;
        input.partition.target_imbalance = planner.partition.imbalance_tolerance;
        input.mission = mission;
        input.uncertainty = uncertainty_map(s, &input.grid);
        // Results do not depend on the thread count (see `plan_fleet`).
        let threads = std::thread::available_parallelism().map_or(2, |n| n.get().min(16));
        input.threads = threads;
        input.partition.threads = threads;
        Ok(input)
    }
}

/// Per-cell uncertainty (omega of eq. 3.6) from what the coordinator knows will move
/// or appear: cells swept by a known equipment footprint along its route
/// ([`EQUIPMENT_UNCERTAINTY`]), cells of known obstructions that appear after t = 0
/// and of known crops that pass the flight floor before `mission.max_sim_s`
/// ([`LATER_EVENT_UNCERTAINTY`]). `None` when there is nothing of the kind.
pub fn uncertainty_map(s: &Scenario, grid: &Grid) -> Option<Vec<f32>> {
    let mut map = vec![0.0f32; grid.len()];
    let mut any = false;
    let mut mark = |cells: Vec<field_model::Cell>, v: f32, map: &mut Vec<f32>| {
        for c in cells {
            let i = grid.index(c);
            if map[i] < v {
                map[i] = v;
                any = true;
            }
        }
    };
    let horizon = s.mission().max_sim_s;
    let step = grid.cell_size() / 2.0;
    for e in s.equipment().iter().filter(|e| e.known) {
        let eq = &e.event;
        let mut pts: Vec<Point> = eq.route.clone();
        if eq.repeat == field_model::dynamic::Repeat::Loop
            && let Some(&first) = pts.first()
        {
            pts.push(first);
        }
        for w in pts.windows(2) {
            let len = (w[1] - w[0]).norm();
            let n = ((len / step).ceil() as usize).clamp(1, 1_000_000);
            for k in 0..=n {
                let p = w[0] + (w[1] - w[0]) * (k as f64 / n as f64);
                mark(
                    eq.footprint.translated(p.coords).cells(grid),
                    EQUIPMENT_UNCERTAINTY,
                    &mut map,
                );
            }
        }
    }
    for o in s.obstructions().iter().filter(|o| o.known) {
        let ob = &o.event;
        if ob.start_s > 0.0 && ob.start_s < horizon {
            mark(ob.shape.cells(grid), LATER_EVENT_UNCERTAINTY, &mut map);
        }
    }
    let floor = s.field().flight_floor_m;
    for c in s.crops().iter().filter(|c| c.known) {
        let crop = &c.event;
        let later = crop.height_at(0.0) <= floor
            && crop
                .crossings(floor)
                .iter()
                .any(|&t| t > 0.0 && t < horizon);
        if later {
            mark(crop.shape.cells(grid), LATER_EVENT_UNCERTAINTY, &mut map);
        }
    }
    any.then_some(map)
}
