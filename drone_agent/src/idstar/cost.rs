//! The enhanced edge cost of ID* (paper section 4, eq. 4.1-4.2):
//! `C = w1 L + w2 E + w3 S`, `S = k e^(-d)`.
//!
//! - L: edge length, metres.
//! - E: edge energy, joules, from the field_model [`EnergyModel`] (per-metre cost with
//!   the wind factor of the move's heading; turns are priced by smoothing, not here,
//!   since a grid vertex carries no heading).
//! - S: the safety cost, `k e^(-d)` with `d` the distance-transform distance of the
//!   cell in cells (Algorithm 2's `exp(+distance)` is a typo: cost must fall with
//!   distance).
//!
//! Departure from the paper in one line: S is a cost *per metre of edge*, averaged
//! over the edge's two cells, and truncated to vanish beyond `safety_cutoff_cells`
//! (`S = k (e^(-d) - e^(-d_cut))+`), so the three terms are commensurable (all per
//! metre flown with the default weights) and a sensed obstacle changes costs only
//! within a bounded window, which is what keeps D* Lite's repair local.
//!
//! [`EnhancedCost`] is the cost model as a value: it implements both the D* Lite
//! [`Graph`] and field_model's A* [`CostModel`], so the cross-check compares the two
//! searches on exactly the same costs.
//! [`PlanningMap`](crate::idstar::planning_map::PlanningMap) keeps it current: the agent's
//! static map G, its exact [`DistanceField`] (updated locally), the moving obstacles'
//! [`DynamicLayer`] and the refinement penalties, and turns each change into the list of
//! changed edges D* Lite needs.

use crate::error::{AgentError, non_negative, positive};
use crate::idstar::dstar_lite::{EdgeChange, Graph};
use field_model::energy::EnergyModel;
use field_model::geometry::{Point, Vector};
use field_model::grid::MOVES_8;
use field_model::search::CostModel;
use field_model::{Cell, Grid};
use serde::{Deserialize, Serialize};
use std::f64::consts::SQRT_2;

/// Weights and constants of eq. 4.1-4.2.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CostParams {
    /// w1, per metre of edge length. 1.0 by default.
    pub w_length: f64,
    /// w2, per joule of edge energy. 0.04 by default (25 J/m still-air cruise then
    /// costs 1 per metre, like the length).
    pub w_energy: f64,
    /// w3, on the safety cost. 1.0 by default.
    pub w_safety: f64,
    /// k of eq. 4.2, per metre of edge at distance 0. 10.0 by default.
    pub safety_k: f64,
    /// Distance in cells beyond which S is zero. 8.0 by default (`k e^-8` is 0.3% of
    /// `k`).
    pub safety_cutoff_cells: f64,
}

impl Default for CostParams {
    fn default() -> Self {
        Self {
            w_length: 1.0,
            w_energy: 0.04,
            w_safety: 1.0,
            safety_k: 10.0,
            safety_cutoff_cells: 8.0,
        }
    }
}

impl CostParams {
    /// Weights must be finite and `>= 0`, the cutoff positive.
    pub fn validate(&self) -> Result<(), AgentError> {
        non_negative("w_length", self.w_length)?;
        non_negative("w_energy", self.w_energy)?;
        non_negative("w_safety", self.w_safety)?;
        non_negative("safety_k", self.safety_k)?;
        positive("safety_cutoff_cells", self.safety_cutoff_cells)?;
        if self.w_length <= 0.0 && self.w_energy <= 0.0 {
            return Err(AgentError::InvalidParameter {
                name: "w_length",
                value: self.w_length,
                why: "w_length or w_energy must be > 0 so that every edge costs something",
            });
        }
        Ok(())
    }

    /// S of eq. 4.2 at distance `d_cells`, truncated at the cutoff, per metre.
    pub fn safety_cost(&self, d_cells: f64) -> f64 {
        let cut = self.safety_cutoff_cells;
        if d_cells >= cut {
            return 0.0;
        }
        self.safety_k * ((-d_cells).exp() - (-cut).exp())
    }
}

/// The per-cell state the edge cost reads.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellCost {
    /// How deep the cell lies inside a blocked zone, metres: 0 free, `> 0` inside the
    /// safety band (enterable only while leaving a deeper cell), infinite for an
    /// obstacle of G.
    pub depth_m: f32,
    /// Cost per metre of edge at this cell beyond w1 L + w2 E: `w3 S` plus the ring
    /// cost of moving obstacles.
    pub per_m: f64,
}

/// The cell state of an obstacle of G.
pub(super) const OBSTACLE: CellCost = CellCost {
    depth_m: f32::INFINITY,
    per_m: 0.0,
};

/// The cost model of eq. 4.1-4.2 on an 8-connected grid without corner cutting.
///
/// Edge `u -> v` exists when `v` is not an obstacle, `v` is free (depth 0) or `u` lies
/// deeper than `v` (so a UAV caught inside a safety band can always fly out of it, and
/// never further in), and, for a diagonal, neither side cell is an obstacle. It costs
/// `w1 L + w2 E(dir) L + L (per_m(u) + per_m(v)) / 2`.
///
/// The heuristic is the octile distance times the cheapest cost per metre
/// (`w1 + w2 cruise_j_per_m min_wind_factor`): consistent, since every edge costs at
/// least its length times that.
#[derive(Clone, Debug, PartialEq)]
pub struct EnhancedCost {
    width: u32,
    height: u32,
    cell_size: f64,
    base: [f64; 8],
    half_len: [f64; 8],
    h_per_m: f64,
    pub(super) depth: Vec<f32>,
    pub(super) per_m: Vec<f64>,
    /// Scratch of [`EnhancedCost::set_cells`]: all zero between calls.
    edge_marks: Vec<u8>,
}

impl EnhancedCost {
    /// A model over a `width x height` grid of `cell_size` metres with every cell free
    /// and costing nothing extra.
    pub fn new(
        width: u32,
        height: u32,
        cell_size: f64,
        params: &CostParams,
        energy: &EnergyModel,
    ) -> Self {
        let mut base = [0.0; 8];
        let mut half_len = [0.0; 8];
        for (k, &(dx, dy)) in MOVES_8.iter().enumerate() {
            let len = if dx != 0 && dy != 0 { SQRT_2 } else { 1.0 } * cell_size;
            let step = Vector::new(dx as f64, dy as f64) * cell_size;
            let e = energy.segment_j(Point::origin(), Point::origin() + step, 0.0);
            base[k] = params.w_length * len + params.w_energy * e;
            half_len[k] = 0.5 * len;
        }
        let h_per_m =
            params.w_length + params.w_energy * energy.cruise_j_per_m * energy.min_wind_factor();
        let n = width as usize * height as usize;
        Self {
            width,
            height,
            cell_size,
            base,
            half_len,
            h_per_m: h_per_m.max(0.0) * (1.0 - 1e-12),
            depth: vec![0.0; n],
            per_m: vec![0.0; n],
            edge_marks: Vec::new(),
        }
    }

    /// Columns.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The state of the cell at row-major `index`.
    pub fn cell(&self, index: usize) -> CellCost {
        CellCost {
            depth_m: self.depth[index],
            per_m: self.per_m[index],
        }
    }

    /// Whether the cell at `index` is free for the planner (depth 0).
    pub fn is_open(&self, index: usize) -> bool {
        self.depth[index] == 0.0
    }

    /// Cost of the move `MOVES_8[k]` out of `from`; infinite when the edge does not
    /// exist.
    #[inline]
    pub fn edge_cost(&self, from: usize, k: usize) -> f64 {
        let (x, y) = self.xy(from);
        self.edge_cost_xy(from, x, y, k)
    }

    /// Column and row of a row-major index (one 32-bit division).
    #[inline]
    fn xy(&self, i: usize) -> (i64, i64) {
        let (i, w) = (i as u32, self.width);
        ((i % w) as i64, (i / w) as i64)
    }

    /// [`EnhancedCost::edge_cost`] with the column and row of `from` known.
    #[inline]
    fn edge_cost_xy(&self, from: usize, x: i64, y: i64, k: usize) -> f64 {
        let (dx, dy) = MOVES_8[k];
        let (nx, ny) = (x + dx as i64, y + dy as i64);
        if nx < 0 || ny < 0 || nx >= self.width as i64 || ny >= self.height as i64 {
            return f64::INFINITY;
        }
        let w = self.width as isize;
        let to = (from as isize + dy as isize * w + dx as isize) as usize;
        let dv = self.depth[to];
        if dv == f32::INFINITY {
            return f64::INFINITY;
        }
        if dv > 0.0 && self.depth[from] <= dv {
            return f64::INFINITY;
        }
        if dx != 0
            && dy != 0
            && (self.depth[(from as isize + dx as isize) as usize] == f32::INFINITY
                || self.depth[(from as isize + dy as isize * w) as usize] == f32::INFINITY)
        {
            return f64::INFINITY;
        }
        self.base[k] + self.half_len[k] * (self.per_m[from] + self.per_m[to])
    }

    /// The cell reached by move `k` from `from`, if inside the grid.
    #[inline]
    fn neighbour(&self, from: usize, k: usize) -> Option<usize> {
        let (x, y) = self.xy(from);
        let (dx, dy) = MOVES_8[k];
        let (nx, ny) = (x + dx as i64, y + dy as i64);
        (nx >= 0 && ny >= 0 && nx < self.width as i64 && ny < self.height as i64)
            .then(|| ny as usize * self.width as usize + nx as usize)
    }

    /// Sets the state of cells and returns every directed edge whose cost changed, with
    /// its old and new cost, for [`crate::idstar::dstar_lite::DStarLite::update_edges`].
    /// Edges affected by a cell: the 16 edges into and out of it and the 8 diagonals
    /// that pass by its corner.
    pub fn set_cells(&mut self, updates: &[(usize, CellCost)]) -> Vec<EdgeChange> {
        let changed: Vec<(usize, CellCost)> = updates
            .iter()
            .copied()
            .filter(|&(i, c)| {
                self.depth[i].to_bits() != c.depth_m.to_bits()
                    || self.per_m[i].to_bits() != c.per_m.to_bits()
            })
            .collect();
        if changed.is_empty() {
            return Vec::new();
        }
        let w = self.width as i64;
        // Affected edges as one bit per move of their source vertex: neighbouring
        // changed cells share most edges, so marking beats sorting 24 per cell.
        let mut marks = std::mem::take(&mut self.edge_marks);
        marks.resize(self.depth.len(), 0);
        let mut sources: Vec<u32> = Vec::with_capacity(changed.len() * 4);
        let mut mark = |v: usize, k: usize| {
            if marks[v] == 0 {
                sources.push(v as u32);
            }
            marks[v] |= 1 << k;
        };
        for &(c, _) in &changed {
            for (k, &opposite) in OPPOSITE.iter().enumerate() {
                if let Some(n) = self.neighbour(c, k) {
                    mark(c, k);
                    mark(n, opposite);
                }
            }
            let (x, y) = ((c as i64) % w, (c as i64) / w);
            for (k, &(dx, dy)) in MOVES_8.iter().enumerate().skip(4) {
                // c is the side cell (a.x + dx, a.y) or (a.x, a.y + dy) of a -> a + (dx, dy).
                for (ax, ay) in [(x - dx as i64, y), (x, y - dy as i64)] {
                    let (bx, by) = (ax + dx as i64, ay + dy as i64);
                    if ax >= 0
                        && ay >= 0
                        && bx >= 0
                        && by >= 0
                        && ax < w
                        && bx < w
                        && ay < self.height as i64
                        && by < self.height as i64
                    {
                        mark((ay * w + ax) as usize, k);
                    }
                }
            }
        }
        sources.sort_unstable();
        let mut edges: Vec<u64> = Vec::with_capacity(sources.len() * 3);
        for &v in &sources {
            let m = marks[v as usize];
            marks[v as usize] = 0;
            for k in 0..8 {
                if m & (1 << k) != 0 {
                    edges.push((v as u64) << 3 | k as u64);
                }
            }
        }
        self.edge_marks = marks;
        let old: Vec<f64> = edges
            .iter()
            .map(|&e| self.edge_cost((e >> 3) as usize, (e & 7) as usize))
            .collect();
        for &(i, c) in &changed {
            self.depth[i] = c.depth_m;
            self.per_m[i] = c.per_m;
        }
        let mut out = Vec::new();
        for (&e, &old_cost) in edges.iter().zip(&old) {
            let (from, k) = ((e >> 3) as usize, (e & 7) as usize);
            let new_cost = self.edge_cost(from, k);
            if old_cost.to_bits() != new_cost.to_bits() {
                out.push(EdgeChange {
                    from,
                    to: self.neighbour(from, k).unwrap_or(from),
                    old_cost,
                    new_cost,
                });
            }
        }
        out
    }

    /// The heuristic between two cells by row-major index.
    #[inline]
    fn h(&self, a: usize, b: usize) -> f64 {
        let (ax, ay) = self.xy(a);
        let (bx, by) = self.xy(b);
        let (dx, dy) = (
            (ax - bx).unsigned_abs() as f64,
            (ay - by).unsigned_abs() as f64,
        );
        let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
        (hi + (SQRT_2 - 1.0) * lo) * self.cell_size * self.h_per_m
    }

    /// Move index of `(dx, dy)` in `MOVES_8`.
    fn move_index(dx: i64, dy: i64) -> Option<usize> {
        MOVES_8
            .iter()
            .position(|&(mx, my)| mx as i64 == dx && my as i64 == dy)
    }

    /// Sum of edge costs along a path of row-major indices (infinite if any edge is
    /// missing).
    pub fn path_cost(&self, path: &[usize]) -> f64 {
        let w = self.width as i64;
        path.windows(2)
            .map(|p| {
                let (a, b) = (p[0] as i64, p[1] as i64);
                match Self::move_index(b % w - a % w, b / w - a / w) {
                    Some(k) => self.edge_cost(p[0], k),
                    None => f64::INFINITY,
                }
            })
            .sum()
    }
}

/// Opposite move of each `MOVES_8` entry.
const OPPOSITE: [usize; 8] = [1, 0, 3, 2, 7, 6, 5, 4];

impl Graph for EnhancedCost {
    fn vertex_count(&self) -> usize {
        self.depth.len()
    }

    #[inline]
    fn for_each_successor<F: FnMut(usize, f64)>(&self, u: usize, mut f: F) {
        let (x, y) = self.xy(u);
        let w = self.width as isize;
        for (k, &(dx, dy)) in MOVES_8.iter().enumerate() {
            let c = self.edge_cost_xy(u, x, y, k);
            if c.is_finite() {
                f((u as isize + dy as isize * w + dx as isize) as usize, c);
            }
        }
    }

    #[inline]
    fn for_each_predecessor<F: FnMut(usize, f64)>(&self, v: usize, mut f: F) {
        let (x, y) = self.xy(v);
        let (wi, hi) = (self.width as i64, self.height as i64);
        let w = self.width as isize;
        for (k, &(dx, dy)) in MOVES_8.iter().enumerate() {
            // u = v - MOVES_8[k].
            let (ux, uy) = (x - dx as i64, y - dy as i64);
            if ux < 0 || uy < 0 || ux >= wi || uy >= hi {
                continue;
            }
            let u = (v as isize - dy as isize * w - dx as isize) as usize;
            let c = self.edge_cost_xy(u, ux, uy, k);
            if c.is_finite() {
                f(u, c);
            }
        }
    }

    #[inline]
    fn heuristic(&self, a: usize, b: usize) -> f64 {
        self.h(a, b)
    }
}

impl CostModel for EnhancedCost {
    fn step_cost(&self, grid: &Grid, from: Cell, to: Cell) -> Option<f64> {
        let k = Self::move_index(to.x as i64 - from.x as i64, to.y as i64 - from.y as i64)?;
        let c = self.edge_cost(grid.index(from), k);
        c.is_finite().then_some(c)
    }

    fn heuristic(&self, grid: &Grid, from: Cell, goal: Cell) -> f64 {
        self.h(grid.index(from), grid.index(goal))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::idstar::dstar_lite::DStarLite;
    use crate::idstar::planning_map::PlanningMap;

    fn map(rows: &[&str]) -> PlanningMap {
        let g = Grid::from_ascii(rows, 1.0).unwrap();
        PlanningMap::new(g, &CostParams::default(), &EnergyModel::default(), 1.0).unwrap()
    }

    #[test]
    fn safety_cost_falls_with_distance_and_vanishes_at_the_cutoff() {
        let p = CostParams::default();
        assert!(p.safety_cost(0.0) > p.safety_cost(1.0));
        assert!(p.safety_cost(1.0) > p.safety_cost(3.0));
        assert_eq!(p.safety_cost(8.0), 0.0);
        assert!(p.safety_cost(7.99) >= 0.0);
    }

    #[test]
    fn edges_avoid_the_band_but_let_a_uav_out_of_it() {
        let m = map(&[
            "..........",
            "..........",
            ".....#....",
            "..........",
            "..........",
        ]);
        let c = m.cost();
        let g = m.grid();
        let next_to = g.index(Cell::new(4, 2));
        assert!(!c.is_open(next_to));
        let far = g.index(Cell::new(0, 2));
        assert!(c.is_open(far));
        // Into the band from outside: no edge. Out of it: allowed.
        let band_west = g.index(Cell::new(3, 2));
        let depth = |i: usize| c.cell(i).depth_m;
        assert!(depth(next_to) > depth(band_west));
        let mut outs = vec![];
        c.for_each_successor(next_to, |v, _| outs.push(v));
        assert!(outs.contains(&band_west));
        let mut ins = vec![];
        c.for_each_successor(band_west, |v, _| ins.push(v));
        assert!(!ins.contains(&next_to));
    }

    #[test]
    fn set_cells_reports_exactly_the_changed_edges() {
        let mut m = map(&[
            ".........",
            ".........",
            ".........",
            ".........",
            ".........",
        ]);
        let before = m.cost().clone();
        let ch = m.apply_static(&[(Cell::new(4, 2), true)]);
        assert!(!ch.is_empty());
        let after = m.cost();
        let n = after.vertex_count();
        let listed: std::collections::BTreeSet<(usize, usize)> =
            ch.iter().map(|e| (e.from, e.to)).collect();
        for u in 0..n {
            for k in 0..8 {
                let (a, b) = (before.edge_cost(u, k), after.edge_cost(u, k));
                if a.to_bits() != b.to_bits() {
                    let v = after.neighbour(u, k).unwrap();
                    assert!(
                        listed.contains(&(u, v)),
                        "edge {u}->{v} changed but not listed"
                    );
                }
            }
        }
        for e in &ch {
            assert_eq!(
                e.new_cost.to_bits(),
                after.edge_cost_between(e.from, e.to).to_bits()
            );
        }
    }

    #[test]
    fn dstar_and_astar_agree_on_a_small_map() {
        let m = map(&[
            "..............................",
            "..............................",
            "..............................",
            "........#..............#......",
            "........#..............#......",
            "........#.......#......#......",
            "........#.......#......#......",
            "................#......#......",
            "................#.............",
            "................#.............",
            "..............................",
            "..............................",
        ]);
        let g = m.grid();
        let (s, t) = (Cell::new(0, 0), Cell::new(29, 11));
        let mut d = DStarLite::new(m.cost(), g.index(s), g.index(t));
        let a = field_model::search::astar(g, m.cost(), s, t).unwrap();
        let cost = d.compute_shortest_path(m.cost()).unwrap();
        assert!(
            (cost - a.cost).abs() <= 1e-9 * a.cost,
            "{cost} vs {}",
            a.cost
        );
        let p = d.path(m.cost()).unwrap();
        assert!((m.cost().path_cost(&p) - a.cost).abs() <= 1e-9 * a.cost);
    }

    impl EnhancedCost {
        fn edge_cost_between(&self, u: usize, v: usize) -> f64 {
            let w = self.width as i64;
            let (a, b) = (u as i64, v as i64);
            Self::move_index(b % w - a % w, b / w - a / w)
                .map_or(f64::INFINITY, |k| self.edge_cost(u, k))
        }
    }
}
