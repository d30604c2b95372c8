//! What the mission publishes besides its own state: plan and field messages built
//! from planner values, and the planning records `replay --verify` re-runs.

use crate::error::PlanError;
use crate::fleet::{FleetPlan, FleetPlanInput, UavPlan};
use crate::replan::replan_remainder;
use field_model::{Cell, Grid, Point};
use protocol::msg::{FieldMap, Plan, PlanReason, PlanningRecord, Region, UavId};
use serde::{Deserialize, Serialize};

/// Planner name of the initial fleet plan in the log.
pub const EGA_FLEET_PLANNER: &str = "ega.fleet";
/// Planner name of a remainder replan in the log.
pub const EGA_REMAINDER_PLANNER: &str = "ega.remainder";

/// The inputs of one remainder replan, as recorded for `replay --verify`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RemainderCall {
    /// The planning input with the map as it was.
    pub input: FleetPlanInput,
    /// The fleet plan before the call (partition and previous routes).
    pub previous: FleetPlan,
    /// UAV replanned.
    pub uav: usize,
    /// Where it was.
    pub position: Point,
    /// Cells covered so far by anyone, as row spans (a farm's worth of cells stays
    /// small).
    pub covered: Region,
}

impl RemainderCall {
    /// Re-runs the call.
    pub fn rerun(&self) -> Result<Option<UavPlan>, PlanError> {
        let covered = cells_of(&self.covered, &self.input.grid);
        replan_remainder(
            &self.input,
            &self.previous,
            self.uav,
            self.position,
            &covered,
        )
    }
}

/// A planning record of one call: its inputs and outputs encoded as the codec does.
pub(super) fn planning_record<I: Serialize, O: Serialize>(
    planner: &str,
    call_id: u64,
    uav: Option<UavId>,
    inputs: &I,
    outputs: &O,
    duration_s: f64,
) -> Result<PlanningRecord, protocol::Error> {
    Ok(PlanningRecord {
        planner: planner.to_string(),
        call_id,
        uav,
        inputs: protocol::codec::encode_value(inputs)?,
        outputs: protocol::codec::encode_value(outputs)?,
        duration_s,
    })
}

pub(super) fn field_map(g: &Grid, version: u64) -> FieldMap {
    FieldMap {
        width: g.width(),
        height: g.height(),
        cell_size_m: g.cell_size(),
        field_version: version,
        cells: g.occupancy().to_vec(),
    }
}

pub(super) fn region_of(cells: &[Cell]) -> Region {
    Region::from_cells(cells.iter().map(|c| [c.x, c.y]))
}

/// The cells of `region` inside `g`.
pub(super) fn cells_of(region: &Region, g: &Grid) -> Vec<Cell> {
    region
        .cells_within(g.width(), g.height())
        .map(|[x, y]| Cell::new(x, y))
        .collect()
}

/// A plan message from a UAV plan: critical nodes become indices into the route.
pub(super) fn plan_message(
    u: &UavPlan,
    version: u64,
    field_version: u64,
    reason: PlanReason,
    region: Region,
) -> Plan {
    let mut nodes = Vec::new();
    let mut from = 0usize;
    for c in &u.critical_nodes {
        if let Some(i) = u.route[from..].iter().position(|p| (p - c).norm() < 1e-9) {
            let idx = from + i;
            if nodes.last().is_none_or(|&l: &u32| (idx as u32) > l) {
                nodes.push(idx as u32);
            }
            from = idx;
        }
    }
    Plan {
        plan_version: version,
        uav: u.uav as UavId,
        field_version,
        reason,
        route: u.route.iter().map(|p| [p.x, p.y]).collect(),
        critical_nodes: nodes,
        region,
        length_m: u.length_m,
        energy_j: u.energy_j,
    }
}
