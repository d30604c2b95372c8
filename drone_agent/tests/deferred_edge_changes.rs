//! Edge changes reach the D* Lite search only when a plan reuses it (same goal); a
//! plan with another goal drops them, past one change per cell the search is dropped,
//! and changes that invalidate much of its tree restart it. Whichever way, a plan
//! equals a fresh planner's on the same map.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use drone_agent::idstar::{DetourQuery, IdStar, IdStarParams, Rejoin, ReplanOutcome};
use field_model::energy::EnergyModel;
use field_model::{Cell, Grid, Point};

/// The grid: wide enough that a few sensed cells stay below one edge change per cell.
const W: u32 = 120;
const H: u32 = 40;

fn params() -> IdStarParams {
    let mut p = IdStarParams::default();
    p.smoothing.min_turn_radius_m = 1.0 / (std::f64::consts::PI / 6.0);
    p
}

fn query(goal_x: f64) -> DetourQuery {
    DetourQuery {
        position: Point::new(5.5, 15.5),
        heading: 0.0,
        lead: Point::new(10.5, 15.5),
        candidates: vec![Rejoin {
            point: Point::new(goal_x, 15.5),
            exit: Point::new(goal_x + 7.0, 15.5),
            route_s: goal_x,
        }],
    }
}

/// A block of `w x h` cells with its lower left corner at (`x`, `y`).
fn block(x: u32, y: u32, w: u32, h: u32, blocked: bool) -> Vec<(Cell, bool)> {
    (x..x + w)
        .flat_map(|cx| (y..y + h).map(move |cy| (Cell::new(cx, cy), blocked)))
        .collect()
}

/// What a planner that never searched before plans after `changes`.
fn fresh(changes: &[Vec<(Cell, bool)>], q: &DetourQuery) -> ReplanOutcome {
    let mut p = IdStar::new(
        Grid::new(W, H, 1.0).unwrap(),
        params(),
        EnergyModel::default(),
    )
    .unwrap();
    for c in changes {
        p.apply_static(c);
    }
    p.plan(q).0
}

/// A planner on the test field with the first block in it, and that change.
fn planner_with_a_block() -> (IdStar, Vec<Vec<(Cell, bool)>>) {
    let mut p = IdStar::new(
        Grid::new(W, H, 1.0).unwrap(),
        params(),
        EnergyModel::default(),
    )
    .unwrap();
    let changes = vec![block(29, 14, 3, 3, true)];
    p.apply_static(&changes[0]);
    (p, changes)
}

#[test]
fn a_reused_search_plans_what_a_fresh_one_plans() {
    let (mut p, mut changes) = planner_with_a_block();
    let (first, s) = p.plan(&query(FAR_GOAL_X));
    assert!(matches!(first, ReplanOutcome::Planned(_)), "{first:?}");
    assert_eq!(s.fresh_searches, 1);

    // Sensed while the search waits: a wall in its way near the start, then part of
    // it cleared. Few enough that they stay below one change per cell, and near
    // enough to the start that little of the tree rests on them.
    let mut fed = 0;
    for c in [
        block(X_NEAR_START, 13, 1, 3, true),
        block(X_NEAR_START, 13, 1, 1, false),
    ] {
        fed += p.apply_static(&c);
        changes.push(c);
    }
    assert!(fed > 0 && fed <= (W * H) as usize, "{fed} edge changes");
    let (again, s) = p.plan(&query(FAR_GOAL_X));
    assert_eq!(s.fresh_searches, 0, "the search is reused");
    assert!(s.edge_changes > 0);
    assert_eq!(again, fresh(&changes, &query(FAR_GOAL_X)));
    assert_ne!(again, first, "the new wall changed the detour");
}

/// Column of the wall sensed near the start: between the lead (x = 10.5) and the
/// first block.
const X_NEAR_START: u32 = 18;

/// A rejoin point far enough that the wall near the start (whose safety cost reaches
/// 8 cells around it) invalidates little of the search tree.
const FAR_GOAL_X: f64 = 100.5;

#[test]
fn a_wall_near_the_goal_restarts_the_search_and_plans_what_a_fresh_one_plans() {
    let (mut p, mut changes) = planner_with_a_block();
    let (first, _) = p.plan(&query(45.5));
    // Most of the tree rooted at the goal rests on the cells just before it: the
    // repair would redo it, a fresh search costs less.
    for c in [block(37, 13, 1, 3, true), block(37, 13, 1, 1, false)] {
        p.apply_static(&c);
        changes.push(c);
    }
    let (again, s) = p.plan(&query(45.5));
    assert_eq!(s.fresh_searches, 1, "the search restarts");
    assert!(s.edge_changes > 0);
    assert_eq!(again, fresh(&changes, &query(45.5)));
    assert_ne!(again, first, "the new wall changed the detour");
}

#[test]
fn a_new_goal_drops_the_waiting_changes_and_still_plans_what_a_fresh_one_plans() {
    let (mut p, mut changes) = planner_with_a_block();
    p.plan(&query(45.5));
    let c = block(36, 10, 2, 8, true);
    p.apply_static(&c);
    changes.push(c);
    let (other, s) = p.plan(&query(60.5));
    assert_eq!(s.fresh_searches, 1, "another goal: a fresh search");
    assert_eq!(other, fresh(&changes, &query(60.5)));
    // Back to the first goal: that search is gone too, and the plan is still right.
    let (back, _) = p.plan(&query(45.5));
    assert_eq!(back, fresh(&changes, &query(45.5)));
}

#[test]
fn more_changes_than_cells_drop_the_search() {
    let (mut p, mut changes) = planner_with_a_block();
    p.plan(&query(45.5));
    // Rows blocked and freed again and again, far from the route: every round
    // changes the edges around them, and together more edges than the grid has
    // cells.
    let mut fed = 0;
    while fed <= (W * H) as usize {
        for blocked in [true, false] {
            let c = block(0, 27, 80, 2, blocked);
            fed += p.apply_static(&c);
            changes.push(c);
        }
    }
    let (after, s) = p.plan(&query(45.5));
    assert_eq!(s.fresh_searches, 1, "the search was dropped");
    assert_eq!(after, fresh(&changes, &query(45.5)));
}
