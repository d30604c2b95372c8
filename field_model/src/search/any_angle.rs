//! The any-angle shortest path with clearance: the reference route quality is
//! measured against ("route <= 1.02 x the any-angle shortest path with the same
//! clearance").
//!
//! [`any_angle_path`] returns a polyline from `start` to `goal` that stays inside the
//! grid and keeps at least `clearance_m` from every obstacle square (the rule of
//! [`segment_is_clear`]). How it is found:
//!
//! 1. A node graph (module `theta_star`): start, goal and the lattice points that
//!    keep the clearance (cell centres below half a cell of clearance, the half-cell
//!    lattice from there up), joined by clear segments.
//! 2. A* on that graph ([`clearance_astar_path`]), string-pulled and tightened
//!    (vertices pressed against the obstacles they turn around): the first proposal
//!    for the way around the obstacles.
//! 3. On fields with at most [`GLOBAL_CORNER_LIMIT`] convex obstacle corners, the
//!    shortest path among all the obstacle corners, bounded by that proposal:
//!    bitangents of the clearance discs at convex corners and arcs of those discs
//!    (module `taut`), the full tangent graph, which chooses the way around each
//!    obstacle exactly.
//! 4. On larger fields, Lazy Theta* (Nash, Koenig, Tovey, AAAI 2010, after Theta*,
//!    Nash, Daniel, Koenig, Felner, AAAI 2007) on the same graph as a second proposal,
//!    and each proposal replaced by the shortest path among the obstacle corners near
//!    it (the same programme on the corners within a quarter cell of the path). On
//!    the small fields of step 3 these add nothing the full tangent graph does not
//!    find, and cost more than half the time, so they are skipped there.
//!
//! The shortest clear candidate wins.
//!
//! What is guaranteed:
//! - every segment of the result is clear: both ends inside the grid and never closer
//!   than `clearance_m` to an obstacle square, nor touching one when `clearance_m` is
//!   0 (each candidate is checked with exact geometry before it is accepted);
//! - the result is never longer than [`clearance_astar_path`], the shortest
//!   8-connected path over the same nodes and clearance rule, since that path is the
//!   first candidate and a candidate is only taken when shorter;
//! - it is never shorter than the true shortest path (it is a clear path);
//! - `None` exactly when the clearance is negative or not finite, the start or goal
//!   is outside the grid or closer than `clearance_m` to an obstacle, or the node
//!   graph does not join them (when the segment from start to goal is itself clear,
//!   that segment is returned);
//! - the same inputs give the same points, bit for bit.
//!
//! What is not guaranteed: global optimality.
//! - Arcs are written as polylines circumscribing the clearance disc, every piece
//!   tangent to it, at most [`crate::search::ARC_STEP_RAD`] per piece: at most 1.0001 x the arc.
//! - On larger fields the way around each obstacle is the one A* or Theta* proposed
//!   (refined only among corners within a quarter cell of the path); an equally good
//!   way on the other side of an obstacle can be missed.
//! - A gap exactly twice the clearance wide is crossed through its middle (pinch
//!   points of the half-cell lattice), but a bend inside such a gap is only
//!   approximated; and a passage exactly as wide as the clearance allows, at an angle
//!   the lattice does not follow, may not be found at all.
//!
//! `tests/search.rs` checks it against an exact tangent-graph optimum on random small
//! fields (the figure is in docs/BENCHMARKS.md, "Grid search").

use super::clearance::{ClearanceMap, point_is_clear, segment_is_clear};
use super::taut::{all_corner_discs, string_pull, tighten, wrap_corners};
use super::theta_star::{Lattice, Mode, NodeGraph, search};
use crate::geometry::{Point, polyline_length};
use crate::grid::Grid;

/// Fields with at most this many convex obstacle corners also get the full tangent
/// graph (every corner a candidate), so the way around each obstacle is chosen
/// exactly rather than taken from A* or Theta*. The programme is searched by A*
/// bounded by the best length already found, which keeps it fast at this size.
pub const GLOBAL_CORNER_LIMIT: usize = 1500;

/// A polyline in field-frame metres and its length.
#[derive(Clone, Debug, PartialEq)]
pub struct AnyAnglePath {
    /// Vertices from start to goal, both included.
    pub points: Vec<Point>,
    /// Total length in metres.
    pub length_m: f64,
}

impl AnyAnglePath {
    fn new(points: Vec<Point>) -> Self {
        let length_m = polyline_length(&points);
        Self { points, length_m }
    }
}

/// Whether a query is well posed: finite non-negative clearance and both ends clear.
fn ends_are_clear(grid: &Grid, start: Point, goal: Point, clearance_m: f64) -> bool {
    clearance_m.is_finite()
        && clearance_m >= 0.0
        && point_is_clear(grid, start, clearance_m)
        && point_is_clear(grid, goal, clearance_m)
}

/// The shortest polyline from `start` to `goal` that stays inside the grid and keeps
/// at least `clearance_m` metres from every obstacle square, as close to the true
/// shortest as the module docs describe; `None` when the ends are not clear points
/// (outside the grid, inside or nearer than `clearance_m` to an obstacle), the
/// clearance is negative or not finite, or no path exists on the node graph.
///
/// Deterministic: the same grid and arguments give the same points, bit for bit.
pub fn any_angle_path(
    grid: &Grid,
    start: Point,
    goal: Point,
    clearance_m: f64,
) -> Option<AnyAnglePath> {
    if !ends_are_clear(grid, start, goal, clearance_m) {
        return None;
    }
    if segment_is_clear(grid, start, goal, clearance_m) {
        return Some(AnyAnglePath::new(vec![start, goal]));
    }
    any_angle_path_on(&ClearanceMap::new(grid, clearance_m), start, goal)
}

/// [`any_angle_path`] with the clearance rule of a [`ClearanceMap`] the caller has
/// already built (its grid and clearance), for callers that check segments on the same
/// grid themselves. Same result as `any_angle_path(map.grid(), start, goal,
/// clearance)`, bit for bit, when the map was built with a finite non-negative
/// clearance; `None` when it was not.
pub fn any_angle_path_on(
    map: &ClearanceMap<'_>,
    start: Point,
    goal: Point,
) -> Option<AnyAnglePath> {
    let (grid, r) = (map.grid(), map.clearance());
    if !(map.segment_clear(start, start) && map.segment_clear(goal, goal)) {
        return None;
    }
    if map.segment_clear(start, goal) {
        return Some(AnyAnglePath::new(vec![start, goal]));
    }
    let lattice = Lattice::complete_for(r, grid.cell_size());
    let mut graph = NodeGraph::new(map, start, goal, lattice);
    let astar = search(&mut graph, Mode::AStar)?;
    let all = all_corner_discs(grid, r, GLOBAL_CORNER_LIMIT);
    let mut best = AnyAnglePath::new(astar.clone());
    let consider = |points: Vec<Point>, best: &mut AnyAnglePath| {
        let candidate = AnyAnglePath::new(points);
        if candidate.length_m < best.length_m && is_clear_path(grid, &candidate.points, r) {
            *best = candidate;
        }
    };
    if let Some(all) = all {
        // Few obstacle corners: the full tangent graph, every corner a candidate, so
        // the way around each obstacle is chosen exactly too.
        let pulled = string_pull(map, &astar);
        let tight = tighten(map, pulled.clone());
        for candidate in [pulled, tight] {
            consider(candidate, &mut best);
        }
        if let Some(global) = wrap_corners(map, &best.points, Some(&all)) {
            consider(global, &mut best);
        }
        return Some(best);
    }
    let theta = search(&mut graph, Mode::LazyThetaStar);
    for path in [Some(astar), theta].into_iter().flatten() {
        let pulled = string_pull(map, &path);
        let tight = tighten(map, pulled.clone());
        let wrapped = wrap_corners(map, &tight, None);
        for candidate in [Some(pulled), Some(tight), wrapped].into_iter().flatten() {
            consider(candidate, &mut best);
        }
    }
    Some(best)
}

/// The shortest 8-connected path with the same clearance rule and nodes as
/// [`any_angle_path`]: start, then clear cell centres, then goal, by A*. The bound the
/// any-angle path is never longer than, and the "A* with clearance" of comparisons.
/// `None` in the same cases as [`any_angle_path`], and also when the direct segment
/// is clear but the node graph does not join the ends. From a point to itself the
/// path is that point twice, of length 0.
pub fn clearance_astar_path(
    grid: &Grid,
    start: Point,
    goal: Point,
    clearance_m: f64,
) -> Option<AnyAnglePath> {
    if !ends_are_clear(grid, start, goal, clearance_m) {
        return None;
    }
    if start == goal {
        return Some(AnyAnglePath::new(vec![start, goal]));
    }
    let map = ClearanceMap::new(grid, clearance_m);
    let lattice = Lattice::complete_for(clearance_m, grid.cell_size());
    let mut graph = NodeGraph::new(&map, start, goal, lattice);
    search(&mut graph, Mode::AStar).map(AnyAnglePath::new)
}

/// Whether every segment of a polyline is clear ([`segment_is_clear`]); a single point
/// must be a clear point. An empty polyline is not a path.
pub fn is_clear_path(grid: &Grid, points: &[Point], clearance_m: f64) -> bool {
    match points {
        [] => false,
        [p] => point_is_clear(grid, *p, clearance_m),
        _ => points
            .windows(2)
            .all(|w| segment_is_clear(grid, w[0], w[1], clearance_m)),
    }
}
