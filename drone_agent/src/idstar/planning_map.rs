//! The local map ID* plans on (paper section 4), kept current incrementally: the
//! agent's static map G, its exact [`DistanceField`] (updated locally), the moving
//! obstacles' [`DynamicLayer`] and the refinement penalties, each change turned into
//! the list of changed edges of the [`EnhancedCost`] that D* Lite needs.

use crate::error::{AgentError, non_negative};
use crate::idstar::cost::{CellCost, CostParams, EnhancedCost, OBSTACLE};
use crate::idstar::dstar_lite::EdgeChange;
use crate::idstar::safety::vertex_threshold_m;
use crate::idstar::separation::DynamicLayer;
use field_model::distance::DistanceField;
use field_model::energy::EnergyModel;
use field_model::geometry::Point;
use field_model::{Cell, Grid};
use serde::{Deserialize, Serialize};

/// A refinement penalty: cells near an obstacle that a smoothed path came too close to
/// are treated as lying `depth_m` inside the safety band.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Penalty {
    /// Row-major cell index.
    pub index: u32,
    /// Depth inside the widened band, metres.
    pub depth_m: f32,
}

/// The local map ID* plans on, kept current incrementally: static occupancy G, its
/// capped exact distance transform, moving obstacles, refinement penalties, and the
/// [`EnhancedCost`] derived from them.
#[derive(Clone, Debug)]
pub struct PlanningMap {
    grid: Grid,
    distance: DistanceField,
    dynamic: DynamicLayer,
    penalties: Vec<Penalty>,
    cost: EnhancedCost,
    params: CostParams,
    threshold_m: f64,
    vertex_threshold_m: f64,
    window_cells: i64,
}

impl PlanningMap {
    /// The map over static occupancy `grid`, keeping `threshold_m` (T' of eq. 4.6 for
    /// static obstacles) from every obstacle square along every grid edge.
    pub fn new(
        grid: Grid,
        params: &CostParams,
        energy: &EnergyModel,
        threshold_m: f64,
    ) -> Result<Self, AgentError> {
        params.validate()?;
        non_negative("threshold_m", threshold_m)?;
        let s = grid.cell_size();
        let vt = vertex_threshold_m(threshold_m, s);
        let cap_m = (params.safety_cutoff_cells * s).max(vt + 2.0 * s) + s;
        let distance = DistanceField::with_cap(&grid, cap_m)?;
        let cost = EnhancedCost::new(grid.width(), grid.height(), s, params, energy);
        let mut m = Self {
            window_cells: (cap_m / s).ceil() as i64 + 2,
            grid,
            distance,
            dynamic: DynamicLayer::empty(),
            penalties: Vec::new(),
            cost,
            params: params.clone(),
            threshold_m,
            vertex_threshold_m: vt,
        };
        let all: Vec<(usize, CellCost)> = (0..m.grid.len()).map(|i| (i, m.cell_cost(i))).collect();
        // Initial state: set directly, no edge changes to report.
        for (i, c) in all {
            m.cost.depth[i] = c.depth_m;
            m.cost.per_m[i] = c.per_m;
        }
        Ok(m)
    }

    /// The static occupancy G.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The distance transform of G (capped).
    pub fn distance(&self) -> &DistanceField {
        &self.distance
    }

    /// The cost model.
    pub fn cost(&self) -> &EnhancedCost {
        &self.cost
    }

    /// The moving obstacles' layer.
    pub fn dynamic(&self) -> &DynamicLayer {
        &self.dynamic
    }

    /// The refinement penalties, sorted by index.
    pub fn penalties(&self) -> &[Penalty] {
        &self.penalties
    }

    /// The cost parameters.
    pub fn params(&self) -> &CostParams {
        &self.params
    }

    /// T' for static obstacles, metres.
    pub fn threshold_m(&self) -> f64 {
        self.threshold_m
    }

    /// The clearance a free grid vertex has, metres (T' plus the edge slack).
    pub fn vertex_threshold_m(&self) -> f64 {
        self.vertex_threshold_m
    }

    /// D(p) of eq. 4.9 against the static obstacles: exact distance to the nearest
    /// obstacle square (capped; a lower bound far from obstacles).
    pub fn clearance_m(&self, p: Point) -> f64 {
        self.distance.clearance_m(&self.grid, p)
    }

    /// Whether a cell is free for the planner (not an obstacle, outside every band).
    pub fn is_open(&self, c: Cell) -> bool {
        self.grid.contains(c) && self.cost.is_open(self.grid.index(c))
    }

    fn cell_cost(&self, i: usize) -> CellCost {
        if !self.grid.is_free_index(i) {
            return OBSTACLE;
        }
        let c = self.grid.cell(i);
        let s = self.grid.cell_size();
        let d = self.distance.distance_m(c);
        // Static depth: exact clearance of the centre only near the band.
        let lower = d - s * std::f64::consts::FRAC_1_SQRT_2;
        let mut depth = if lower >= self.vertex_threshold_m {
            0.0
        } else {
            let exact = self
                .distance
                .clearance_m(&self.grid, self.grid.cell_center(c));
            (self.vertex_threshold_m - exact).max(0.0)
        };
        let mut per_m = self.params.w_safety * self.params.safety_cost(d / s);
        if let Some(dc) = self.dynamic.get(i) {
            depth = depth.max(dc.planning_depth_m as f64);
            per_m += dc.cost_per_m as f64;
        }
        if let Ok(k) = self
            .penalties
            .binary_search_by_key(&(i as u32), |p| p.index)
        {
            depth = depth.max(self.penalties[k].depth_m as f64);
        }
        CellCost {
            depth_m: depth as f32,
            per_m,
        }
    }

    fn recompute(&mut self, mut cells: Vec<usize>) -> Vec<EdgeChange> {
        cells.sort_unstable();
        cells.dedup();
        let updates: Vec<(usize, CellCost)> =
            cells.into_iter().map(|i| (i, self.cell_cost(i))).collect();
        self.cost.set_cells(&updates)
    }

    fn window(&self, changed: &[Cell], r: i64) -> Vec<usize> {
        let mut out = Vec::new();
        let (w, h) = (self.grid.width() as i64, self.grid.height() as i64);
        for c in changed {
            let (x0, x1) = ((c.x as i64 - r).max(0), (c.x as i64 + r).min(w - 1));
            let (y0, y1) = ((c.y as i64 - r).max(0), (c.y as i64 + r).min(h - 1));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    out.push((y * w + x) as usize);
                }
            }
        }
        out
    }

    /// Applies static occupancy changes (`true` = now an obstacle): updates G and the
    /// distance transform locally, recomputes the cell costs within the transform's
    /// cap of each change, and returns the changed edges. Cells outside the grid and
    /// no-op changes are ignored.
    pub fn apply_static(&mut self, changes: &[(Cell, bool)]) -> Vec<EdgeChange> {
        let mut touched = Vec::new();
        for &(c, blocked) in changes {
            if self.grid.contains(c) && self.grid.set_obstacle(c, blocked) {
                touched.push(c);
            }
        }
        if touched.is_empty() {
            return Vec::new();
        }
        self.distance.update(&self.grid, &touched);
        let cells = self.window(&touched, self.window_cells);
        self.recompute(cells)
    }

    /// Replaces the moving obstacles' layer; returns the changed edges.
    pub fn set_dynamic(&mut self, layer: DynamicLayer) -> Vec<EdgeChange> {
        let cells = self.dynamic.changed_cells(&layer);
        self.dynamic = layer;
        self.recompute(cells)
    }

    /// Widens the band around `obstacle` (a cell of G) by `extra_m`: cells closer than
    /// `vertex threshold + extra_m` to its square get a penalty depth. Returns the
    /// changed edges.
    pub fn widen_around(&mut self, obstacle: Cell, extra_m: f64) -> Vec<EdgeChange> {
        let s = self.grid.cell_size();
        let r = self.vertex_threshold_m + extra_m.max(0.0);
        let reach = (r / s).ceil() as i64 + 1;
        let lo = Point::new(obstacle.x as f64 * s, obstacle.y as f64 * s);
        let hi = Point::new(lo.x + s, lo.y + s);
        let mut fresh: Vec<Penalty> = Vec::new();
        for c in self.window(&[obstacle], reach) {
            let p = self.grid.cell_center(self.grid.cell(c));
            let dx = (lo.x - p.x).max(0.0).max(p.x - hi.x);
            let dy = (lo.y - p.y).max(0.0).max(p.y - hi.y);
            let d = dx.hypot(dy);
            if d < r {
                fresh.push(Penalty {
                    index: c as u32,
                    depth_m: (r - d) as f32,
                });
            }
        }
        let cells: Vec<usize> = fresh.iter().map(|p| p.index as usize).collect();
        self.penalties.extend(fresh);
        self.penalties.sort_by_key(|p| p.index);
        let mut merged: Vec<Penalty> = Vec::with_capacity(self.penalties.len());
        for p in self.penalties.drain(..) {
            match merged.last_mut() {
                Some(l) if l.index == p.index => l.depth_m = l.depth_m.max(p.depth_m),
                _ => merged.push(p),
            }
        }
        self.penalties = merged;
        self.recompute(cells)
    }

    /// Replaces all penalties (e.g. from a snapshot); returns the changed edges.
    pub fn set_penalties(&mut self, mut penalties: Vec<Penalty>) -> Vec<EdgeChange> {
        penalties.sort_by_key(|p| p.index);
        penalties.dedup_by_key(|p| p.index);
        let mut cells: Vec<usize> = self.penalties.iter().map(|p| p.index as usize).collect();
        cells.extend(penalties.iter().map(|p| p.index as usize));
        self.penalties = penalties;
        self.recompute(cells)
    }

    /// Ring cost of moving obstacles at `x` metres beyond their blocking radius, per
    /// metre: the safety cost of eq. 4.2 at that distance.
    pub fn ring_cost(params: &CostParams, cell_size: f64) -> impl Fn(f64) -> f64 + '_ {
        move |x| params.w_safety * params.safety_cost(x / cell_size)
    }
}
