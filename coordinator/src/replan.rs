//! Replanning on change: which routes a field change affects, and a re-plan of only
//! the uncovered remainder of a region, warm-started from the previous chromosome.

use crate::coverage::{covered_cells, plan_coverage_with_swaths, warm_start_order};
use crate::error::PlanError;
use crate::fleet::{FleetPlan, FleetPlanInput, PlanChromosome, UavPlan, uav_seed};
use crate::region::RegionMask;
use crate::swath::decompose;
use field_model::geometry::point_segment_distance;
use field_model::search::{DistanceCost, geodesic_distances};
use field_model::{Cell, Grid, Point};
use serde::{Deserialize, Serialize};

/// One changed cell of the known field.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldChange {
    /// The cell.
    pub cell: Cell,
    /// `true` = it became an obstacle, `false` = it was cleared.
    pub obstacle: bool,
    /// When, simulated seconds.
    pub time_s: f64,
}

/// UAVs whose plan a change touches: a changed cell's centre is within
/// `margin_m + cell_size` of the route, or the cell lies in the UAV's region. Sorted.
pub fn affected_uavs(
    grid: &Grid,
    plan: &FleetPlan,
    changes: &[FieldChange],
    margin_m: f64,
) -> Vec<usize> {
    let reach = margin_m + grid.cell_size();
    let mut out = Vec::new();
    for u in &plan.uavs {
        let hit = changes.iter().any(|ch| {
            if !grid.contains(ch.cell) {
                return false;
            }
            if plan
                .partition
                .labels
                .get(grid.index(ch.cell))
                .is_some_and(|&l| l as usize == u.uav)
            {
                return true;
            }
            let c = grid.cell_center(ch.cell);
            u.route
                .windows(2)
                .any(|w| point_segment_distance(c, w[0], w[1]) <= reach)
                || (u.route.len() == 1 && (u.route[0] - c).norm() <= reach)
        });
        if hit {
            out.push(u.uav);
        }
    }
    out
}

/// Re-plans UAV `uav` over the part of its region not yet covered, from `position`.
/// `input.grid` must already hold the changes. Cells in `already_covered`, cells that
/// became obstacles of G' and cells no longer reachable from `position` are left out.
/// Returns `Ok(None)` when nothing is left to cover.
pub fn replan_remainder(
    input: &FleetPlanInput,
    previous: &FleetPlan,
    uav: usize,
    position: Point,
    already_covered: &[Cell],
) -> Result<Option<UavPlan>, PlanError> {
    let gp = input.refined()?;
    replan_remainder_on(input, &gp, previous, uav, position, already_covered)
}

/// [`replan_remainder`] on a G' the caller holds: `gp` must equal `input.refined()`
/// (e.g. a [`field_model::morphology::Refinement`] kept up to date with `input.grid`),
/// or the plan is made on the wrong map.
pub fn replan_remainder_on(
    input: &FleetPlanInput,
    gp: &Grid,
    previous: &FleetPlan,
    uav: usize,
    position: Point,
    already_covered: &[Cell],
) -> Result<Option<UavPlan>, PlanError> {
    let Some(pc) = gp.cell_at(position).filter(|c| gp.is_free(*c)) else {
        return Err(PlanError::StartBlocked {
            uav,
            x: (position.x / gp.cell_size()).floor() as i64,
            y: (position.y / gp.cell_size()).floor() as i64,
            why: "an obstacle",
        });
    };
    let mut done = vec![false; gp.len()];
    for c in already_covered {
        if gp.contains(*c) {
            done[gp.index(*c)] = true;
        }
    }
    let reach = geodesic_distances(gp, &DistanceCost, &[pc]);
    let cells: Vec<Cell> = previous
        .partition
        .region_cells(uav)
        .into_iter()
        .filter(|c| gp.is_free(*c) && !done[gp.index(*c)] && reach.distance(*c).is_some())
        .collect();
    if cells.is_empty() {
        return Ok(None);
    }
    let region = RegionMask::from_cells(&cells);
    let plan = decompose(
        gp,
        &region,
        input.coverage.swath_width_m,
        &input.coverage.candidate_angles,
    );
    let prev = previous.uavs.iter().find(|u| u.uav == uav);
    let warm = prev.and_then(|p| match &p.chromosome {
        PlanChromosome::Coverage(c) => Some(warm_start_order(&p.swaths, c, &plan.swaths)),
        PlanChromosome::Waypoints(_) => None,
    });
    let setup = input.coverage_setup(gp, &region, position);
    let seed = uav_seed(input.seed, uav) ^ 0x5245_504c_414e;
    let Some(c) = plan_coverage_with_swaths(
        setup,
        &input.coverage,
        &input.ega,
        seed,
        &plan,
        warm,
        |_| {},
    ) else {
        return Ok(None);
    };
    let covered = covered_cells(gp, &region, &c.route.points, input.coverage.swath_width_m);
    Ok(Some(UavPlan {
        uav,
        critical_nodes: c.route.critical_nodes.clone(),
        length_m: c.route.length_m,
        energy_j: c.route.energy_j,
        max_turn_rad: c.route.max_turn_rad,
        sharp_corners: c.route.sharp_corners,
        covered_cell_count: covered.len(),
        covered_cells: covered,
        region_cells: c.region_cells,
        lower_bound_m: c.lower_bound_m,
        ratio: c.route.length_m / c.lower_bound_m.max(1e-9),
        sweep_angle_rad: c.sweep_angle_rad,
        swaths: c.swaths,
        fitness_history: c.fitness_history,
        distance_to_target_history: Vec::new(),
        chromosome: PlanChromosome::Coverage(c.chromosome),
        min_clearance_m: None,
        route: c.route.points,
    }))
}
