//! Searches over the any-angle node graph: Lazy Theta* and A*.
//!
//! The node graph has the start point, the goal point and the points of a lattice
//! that keep the clearance ("valid" points): the cell centres when the clearance is
//! below half a cell, the half-cell lattice (centres, corners, edge midpoints) from
//! there up (see [`Lattice::complete_for`]). Two valid lattice points that are 8-neighbours
//! are joined when the segment between them is clear
//! ([`super::clearance::segment_is_clear`]); the start and goal are joined to the
//! valid lattice points within two cells of them (Chebyshev, around the nearest
//! lattice point), again by clear segments. Edge cost is Euclidean length.
//!
//! - A* over this graph (Hart, Nilsson, Raphael 1968) gives the shortest 8-connected
//!   path with that clearance: the bound the any-angle path is never longer than.
//! - Lazy Theta* (Nash, Koenig, Tovey, "Lazy Theta*: Any-Angle Path Planning and Path
//!   Length Analysis in 3D", AAAI 2010; Theta* is Nash, Daniel, Koenig, Felner, AAAI
//!   2007) lets a node take any earlier node as parent when the segment between them
//!   is clear, checking that segment only when the node is expanded.
//!
//! Validity of lattice points is computed lazily and cached; lattice edges lie inside
//! one closed cell (or two, for centres), so most are settled by the
//! [`ClearanceMap`]'s safe cells without geometry. Ties in `f` go to the larger `g`,
//! then the smaller node index, as in [`super::astar`].

use super::astar::{entry, entry_index};
use super::clearance::ClearanceMap;
use crate::geometry::Point;
use crate::grid::{Grid, MOVES_8};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

const UNKNOWN: u8 = 0;
const VALID: u8 = 1;
const INVALID: u8 = 2;
const NO_PARENT: u32 = u32::MAX;
/// Chebyshev radius, in cells, of the block of lattice points the start and goal join.
const LINK_RADIUS_CELLS: i64 = 2;

/// Which lattice a node graph is built on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Lattice {
    /// Cell centres.
    Centres,
    /// Centres, corners and edge midpoints: the half-cell lattice.
    Half,
}

impl Lattice {
    /// The lattice that joins every passage a path with clearance `r` can use.
    ///
    /// Below half a cell of clearance every free cell's centre keeps it, so the
    /// centres do. From half a cell up the half-cell lattice does: obstacle edges lie
    /// on whole cells, so the middle of every gap between two obstacle squares is a
    /// half-cell lattice point, and a gap just wide enough for the clearance is still
    /// crossed.
    pub(crate) fn complete_for(r: f64, cell_size: f64) -> Self {
        if r < 0.49 * cell_size {
            Lattice::Centres
        } else {
            Lattice::Half
        }
    }
}

/// The node graph of one any-angle query.
pub(crate) struct NodeGraph<'a> {
    grid: &'a Grid,
    map: &'a ClearanceMap<'a>,
    /// Lattice: `nx x ny` points at `origin + (i, j) * step` in both axes.
    nx: usize,
    ny: usize,
    origin: f64,
    step: f64,
    /// Lattice points per cell along an axis (1 for centres, 2 for the half lattice).
    per_cell: i64,
    /// Centre lattice with clearance below half a cell: every free centre is valid and
    /// the edges are exactly the 8-connected moves without corner cutting.
    fast: bool,
    validity: Vec<u8>,
    start: Point,
    goal: Point,
    goal_point: (i64, i64),
    start_links: Vec<u32>,
    goal_links: Vec<u32>,
    /// Per lattice point: bit 0 when it is in `start_links`, bit 1 in `goal_links`.
    link_flags: Vec<u8>,
}

impl<'a> NodeGraph<'a> {
    /// The graph for `start -> goal` on `lattice` with the map's clearance; both ends
    /// must already be known clear points.
    pub(crate) fn new(
        map: &'a ClearanceMap<'a>,
        start: Point,
        goal: Point,
        lattice: Lattice,
    ) -> Self {
        let grid = map.grid();
        let clearance = map.clearance();
        let s = grid.cell_size();
        let (nx, ny, origin, step, per_cell) = match lattice {
            Lattice::Centres => (grid.width() as usize, grid.height() as usize, 0.5 * s, s, 1),
            Lattice::Half => (
                2 * grid.width() as usize + 1,
                2 * grid.height() as usize + 1,
                0.0,
                0.5 * s,
                2,
            ),
        };
        let mut g = Self {
            grid,
            map,
            nx,
            ny,
            origin,
            step,
            per_cell,
            fast: lattice == Lattice::Centres && clearance < 0.49 * s,
            validity: vec![UNKNOWN; nx * ny],
            start,
            goal,
            goal_point: (0, 0),
            start_links: Vec::new(),
            goal_links: Vec::new(),
            link_flags: vec![0; nx * ny],
        };
        g.goal_point = g.nearest(goal);
        g.start_links = g.links(start);
        g.goal_links = g.links(goal);
        for &j in &g.start_links {
            g.link_flags[j as usize] |= 1;
        }
        for &j in &g.goal_links {
            g.link_flags[j as usize] |= 2;
        }
        g
    }

    /// The cells (column range, row range) whose closed squares hold the whole
    /// lattice segment between lattice coordinates `a` and `b` (8-neighbours or equal):
    /// if one of them is safe, the segment is clear.
    fn holding_cells(&self, a: (i64, i64), b: (i64, i64)) -> ((i64, i64), (i64, i64)) {
        let axis = |u: i64, v: i64| -> (i64, i64) {
            if self.per_cell == 1 {
                // Centres: the segment lies in the union of both end cells; each end
                // cell must be safe (handled by the caller through `both`).
                (u.min(v), u.max(v))
            } else {
                let (lo, hi) = (u.min(v), u.max(v));
                if lo == hi && lo % 2 == 0 {
                    // On a cell edge: either neighbouring cell holds it.
                    (lo / 2 - 1, lo / 2)
                } else {
                    // Inside one cell column: [2c, 2c + 2] holds [lo, hi].
                    let c = lo.div_euclid(2);
                    (c, c)
                }
            }
        };
        (axis(a.0, b.0), axis(a.1, b.1))
    }

    /// Whether the lattice segment between lattice coordinates `a` and `b` is clear,
    /// using safe cells first.
    fn lattice_segment_clear(&self, a: (i64, i64), b: (i64, i64)) -> bool {
        let ((x0, x1), (y0, y1)) = self.holding_cells(a, b);
        let safe = |x: i64, y: i64| self.map.cell_safe(x, y);
        let shortcut = if self.per_cell == 1 {
            // Both end cells safe (their union holds the segment).
            safe(a.0, a.1) && safe(b.0, b.1)
        } else {
            (x0..=x1).any(|x| (y0..=y1).any(|y| safe(x, y)))
        };
        shortcut
            || self.map.segment_clear(
                self.lattice_point(a.0 as usize, a.1 as usize),
                self.lattice_point(b.0 as usize, b.1 as usize),
            )
    }

    fn n(&self) -> usize {
        self.nx * self.ny
    }

    pub(crate) fn start_node(&self) -> u32 {
        self.n() as u32
    }

    pub(crate) fn goal_node(&self) -> u32 {
        self.n() as u32 + 1
    }

    /// Lattice coordinates of the lattice point nearest to `p`, clamped.
    fn nearest(&self, p: Point) -> (i64, i64) {
        let f = |v: f64, n: usize| {
            let k = ((v - self.origin) / self.step).round();
            if k.is_finite() {
                k.clamp(0.0, n as f64 - 1.0) as i64
            } else {
                0
            }
        };
        (f(p.x, self.nx), f(p.y, self.ny))
    }

    fn lattice_point(&self, i: usize, j: usize) -> Point {
        Point::new(
            self.origin + i as f64 * self.step,
            self.origin + j as f64 * self.step,
        )
    }

    pub(crate) fn point(&self, node: u32) -> Point {
        let n = self.n() as u32;
        if node == n {
            self.start
        } else if node == n + 1 {
            self.goal
        } else {
            let k = node as usize;
            self.lattice_point(k % self.nx, k / self.nx)
        }
    }

    fn valid(&mut self, index: usize) -> bool {
        match self.validity[index] {
            VALID => true,
            INVALID => false,
            _ => {
                let ok = if self.fast {
                    self.grid.is_free_index(index)
                } else {
                    let q = ((index % self.nx) as i64, (index / self.nx) as i64);
                    self.lattice_segment_clear(q, q)
                };
                self.validity[index] = if ok { VALID } else { INVALID };
                ok
            }
        }
    }

    fn links(&mut self, p: Point) -> Vec<u32> {
        let (cx, cy) = self.nearest(p);
        let reach = LINK_RADIUS_CELLS * self.per_cell;
        let mut out = Vec::new();
        for y in (cy - reach).max(0)..=(cy + reach).min(self.ny as i64 - 1) {
            for x in (cx - reach).max(0)..=(cx + reach).min(self.nx as i64 - 1) {
                let i = y as usize * self.nx + x as usize;
                if self.valid(i)
                    && self
                        .map
                        .segment_clear(p, self.lattice_point(x as usize, y as usize))
                {
                    out.push(i as u32);
                }
            }
        }
        out
    }

    /// Whether the segment between two nodes is clear.
    pub(crate) fn clear(&self, a: u32, b: u32) -> bool {
        a == b || self.map.segment_clear(self.point(a), self.point(b))
    }

    /// The neighbours of `node` joined to it by an edge, with the edge length, less
    /// the lattice neighbours `skip` marks (their edges are not checked).
    fn neighbours(&mut self, node: u32, out: &mut Vec<(u32, f64)>, skip: Option<&[bool]>) {
        out.clear();
        let n = self.n() as u32;
        let here = self.point(node);
        if node == n || node == n + 1 {
            let links = if node == n {
                &self.start_links
            } else {
                &self.goal_links
            };
            for &j in links {
                out.push((j, (self.point(j) - here).norm()));
            }
            return;
        }
        let (x, y) = (
            (node as usize % self.nx) as i64,
            (node as usize / self.nx) as i64,
        );
        for &(dx, dy) in &MOVES_8 {
            let (tx, ty) = (x + dx as i64, y + dy as i64);
            if tx < 0 || ty < 0 || tx >= self.nx as i64 || ty >= self.ny as i64 {
                continue;
            }
            let j = ty as usize * self.nx + tx as usize;
            if skip.is_some_and(|s| s[j]) || !self.valid(j) {
                continue;
            }
            let diagonal = dx != 0 && dy != 0;
            let ok = if self.fast {
                // Centre lattice: lattice coordinates are cell coordinates.
                !diagonal || (self.grid.is_free_xy(tx, y) && self.grid.is_free_xy(x, ty))
            } else {
                self.lattice_segment_clear((x, y), (tx, ty))
            };
            if ok {
                let len = if diagonal {
                    std::f64::consts::SQRT_2 * self.step
                } else {
                    self.step
                };
                out.push((j as u32, len));
            }
        }
        let flags = self.link_flags[node as usize];
        if flags & 1 != 0 {
            out.push((n, (self.start - here).norm()));
        }
        if flags & 2 != 0 {
            out.push((n + 1, (self.goal - here).norm()));
        }
    }

    /// Lower bound on the remaining length from `node` to the goal.
    fn heuristic(&self, node: u32, octile: bool) -> f64 {
        let p = self.point(node);
        let euclid = (self.goal - p).norm();
        if !octile || node >= self.n() as u32 {
            return euclid;
        }
        // Every path ends lattice point -> goal from a point within the link block of
        // the goal's nearest lattice point, so octile distance to that point less the
        // block's diagonal is a consistent lower bound too.
        let k = node as usize;
        let (x, y) = ((k % self.nx) as i64, (k / self.nx) as i64);
        let dx = (x - self.goal_point.0).unsigned_abs() as f64;
        let dy = (y - self.goal_point.1).unsigned_abs() as f64;
        let octile = dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy);
        let slack = (LINK_RADIUS_CELLS * self.per_cell) as f64 * std::f64::consts::SQRT_2;
        euclid.max((octile - slack) * self.step)
    }
}

/// Which search to run over the node graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Mode {
    /// A*: parents are graph neighbours.
    AStar,
    /// Lazy Theta*: a parent may be any node in clear sight.
    LazyThetaStar,
}

/// Runs `mode` from the start to the goal node; the path as points, start first.
pub(crate) fn search(graph: &mut NodeGraph<'_>, mode: Mode) -> Option<Vec<Point>> {
    let total = graph.n() + 2;
    let mut g = vec![f64::INFINITY; total];
    let mut parent = vec![NO_PARENT; total];
    let mut closed = vec![false; total];
    let mut heap = BinaryHeap::new();
    let mut nbrs = Vec::with_capacity(10);
    let (start, goal) = (graph.start_node(), graph.goal_node());
    let octile = mode == Mode::AStar;
    g[start as usize] = 0.0;
    parent[start as usize] = start;
    heap.push(Reverse(entry(
        graph.heuristic(start, octile),
        0.0,
        start as usize,
    )));
    while let Some(Reverse(top)) = heap.pop() {
        // The first entry of a node to come off the heap carries its least g (h is
        // fixed per node): later ones are stale.
        let s = entry_index(top);
        if closed[s] {
            continue;
        }
        let node = s as u32;
        if mode == Mode::LazyThetaStar && !graph.clear(parent[s], node) {
            // SetVertex: the assumed sight line is blocked; fall back to the best
            // closed neighbour, which exists (the one that generated this node).
            graph.neighbours(node, &mut nbrs, None);
            let best = nbrs
                .iter()
                .filter(|(j, _)| closed[*j as usize])
                .map(|&(j, len)| (g[j as usize] + len, j))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let Some((gs, p)) = best else { continue };
            g[s] = gs;
            parent[s] = p;
        }
        closed[s] = true;
        if node == goal {
            return Some(reconstruct(graph, &parent, start, goal));
        }
        // A* never looks at closed neighbours, so their edges need no check; Lazy
        // Theta* needs them for SetVertex later.
        let skip = (mode == Mode::AStar).then_some(&closed[..]);
        graph.neighbours(node, &mut nbrs, skip);
        for &(j, len) in &nbrs {
            let ju = j as usize;
            if closed[ju] {
                continue;
            }
            let (cand, from) = match mode {
                Mode::AStar => (g[s] + len, node),
                Mode::LazyThetaStar => {
                    let p = parent[s];
                    let d = (graph.point(j) - graph.point(p)).norm();
                    (g[p as usize] + d, p)
                }
            };
            if cand < g[ju] {
                g[ju] = cand;
                parent[ju] = from;
                heap.push(Reverse(entry(cand + graph.heuristic(j, octile), cand, ju)));
            }
        }
    }
    None
}

fn reconstruct(graph: &NodeGraph<'_>, parent: &[u32], start: u32, goal: u32) -> Vec<Point> {
    let mut out = vec![graph.point(goal)];
    let mut at = goal;
    while at != start {
        at = parent[at as usize];
        out.push(graph.point(at));
    }
    out.reverse();
    out
}
