//! Coverage credit over the fleet partition: what is left to cover, per region, and
//! the reassignment of a lost UAV's uncovered cells.

use crate::fleet::FleetPlan;
use crate::partition::NO_REGION;
use field_model::{Cell, Grid, Point};
use protocol::msg::{Coverage, FreeGround, UavCoverage, UavId};
use std::collections::BTreeSet;

/// Cells to cover (region cells still free in G') and how many are covered.
pub(super) fn coverage_of(plan: &FleetPlan, gp: &Grid, covered: &[bool]) -> (u64, u64) {
    let mut total = 0u64;
    let mut done = 0u64;
    for (i, &l) in plan.partition.labels.iter().enumerate() {
        if l != NO_REGION && gp.is_free_index(i) {
            total += 1;
            if covered[i] {
                done += 1;
            }
        }
    }
    (total, done)
}

/// The field's free ground (cells of G free at the start, `free_at_start`) and how
/// much of it is `covered`: every cell a swath reached counts, the margin band around
/// obstacles and cells blocked since included (docs/CONVENTIONS.md).
pub(super) fn free_ground_of(free_at_start: &[bool], covered: &[bool]) -> FreeGround {
    let mut g = FreeGround::default();
    for (&free, &c) in free_at_start.iter().zip(covered) {
        if free {
            g.free_cells += 1;
            g.covered_cells += u64::from(c);
        }
    }
    g
}

/// Cells of `uav`'s region still free in G' and not covered.
pub(super) fn region_uncovered(plan: &FleetPlan, gp: &Grid, uav: UavId, covered: &[bool]) -> usize {
    plan.partition
        .labels
        .iter()
        .enumerate()
        .filter(|(i, l)| **l == uav as u16 && gp.is_free_index(*i) && !covered[*i])
        .count()
}

/// The coverage message: fleet totals, the field's free ground and, for each of
/// `uavs`, its region's cells.
pub(super) fn coverage_message(
    plan: &FleetPlan,
    gp: &Grid,
    covered: &[bool],
    uavs: &[UavId],
    (to_cover, done): (u64, u64),
    free_ground: FreeGround,
) -> Coverage {
    let per_uav = uavs
        .iter()
        .map(|&u| {
            let mut region = 0u64;
            let mut c = 0u64;
            for (i, &l) in plan.partition.labels.iter().enumerate() {
                if l == u as u16 && gp.is_free_index(i) {
                    region += 1;
                    if covered[i] {
                        c += 1;
                    }
                }
            }
            UavCoverage {
                uav: u,
                covered_cells: c,
                region_cells: region,
            }
        })
        .collect();
    Coverage {
        covered_cells: done,
        total_cells: to_cover,
        free_ground,
        per_uav,
    }
}

/// Gives the uncovered cells of `lost` UAVs' regions (vanished or stuck) to the
/// receiver nearest to each (geodesic distance on G' from where it is; a receiver
/// outside G's free cells takes none); returns the receivers that got cells.
pub(super) fn reassign(
    plan: &mut FleetPlan,
    gp: &Grid,
    receivers: &[(UavId, Point)],
    lost: &[UavId],
    covered: &[bool],
) -> BTreeSet<UavId> {
    let live: Vec<(UavId, Cell)> = receivers
        .iter()
        .filter_map(|&(u, p)| Some((u, gp.cell_at(p).filter(|c| gp.is_free(*c))?)))
        .collect();
    let mut got = BTreeSet::new();
    if live.is_empty() {
        return got;
    }
    let sources: Vec<Cell> = live.iter().map(|(_, c)| *c).collect();
    let field =
        field_model::search::geodesic_distances(gp, &field_model::search::DistanceCost, &sources);
    for (i, label) in plan.partition.labels.iter_mut().enumerate() {
        if *label == NO_REGION || !lost.contains(&(*label as UavId)) {
            continue;
        }
        if covered.get(i).copied().unwrap_or(false) || !gp.is_free_index(i) {
            // Covered cells keep their label: they count for the lost agent's share.
            continue;
        }
        match field.nearest_source(gp.cell(i)) {
            Some(k) => {
                let to = live[k].0;
                *label = to as u16;
                got.insert(to);
            }
            None => *label = NO_REGION,
        }
    }
    for u in lost {
        tracing::info!(uav = u, to = ?got, "reassigned the uncovered cells of an agent gone or stuck");
    }
    got
}
