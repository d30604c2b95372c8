//! Moving obstacles: other UAVs (from their telemetry) and moving equipment (from
//! sensing or reports), each kept at a separation radius around its predicted
//! positions over a short horizon (DESIGN.md 3.4, last point).
//!
//! A [`DynamicLayer`] rasterises the predictions: cells within the blocking radius of
//! a predicted position are blocked for the planner (a penetration depth, so a UAV
//! already inside can still leave), and a ring beyond costs more, decaying like the
//! safety cost of eq. 4.2. The layer is a sorted sparse list; the planner diffs two
//! layers and feeds the changed cells to the same D* Lite as sensed cells.
//!
//! Prediction is constant velocity: position `p + v tau` for `tau` from the age of the
//! observation to the age plus the horizon, every `step_s`.

use crate::error::{AgentError, non_negative, positive};
use crate::idstar::safety::vertex_threshold_m;
use field_model::geometry::{Point, Vector};
use field_model::{Cell, Grid};
use serde::{Deserialize, Serialize};

/// Prediction and separation parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeparationParams {
    /// Another UAV is an obstacle disc of this radius around each predicted position,
    /// metres. 2.0 by default (twice the default safety margin).
    pub separation_radius_m: f64,
    /// How far ahead positions are predicted, seconds. 3.0 by default.
    pub horizon_s: f64,
    /// Prediction step, seconds. 0.5 by default.
    pub step_s: f64,
    /// Width of the costlier ring beyond the blocking radius, metres. 4.0 by default.
    pub ring_m: f64,
    /// Observations of UAVs older than this are dropped, seconds. 5.0 by default.
    pub max_age_s: f64,
    /// Sightings of machinery are kept this long, seconds; 30.0 by default. A machine
    /// drives on where no UAV sees it (along an alley, say), and a UAV that forgot it
    /// holds in its way until it is 10 m off, boxing in the peers behind it.
    pub machine_max_age_s: f64,
}

impl Default for SeparationParams {
    fn default() -> Self {
        Self {
            separation_radius_m: 2.0,
            horizon_s: 3.0,
            step_s: 0.5,
            ring_m: 4.0,
            max_age_s: 5.0,
            machine_max_age_s: 30.0,
        }
    }
}

impl SeparationParams {
    /// Radii and times must be finite, non-negative, the step positive.
    pub fn validate(&self) -> Result<(), AgentError> {
        non_negative("separation_radius_m", self.separation_radius_m)?;
        non_negative("horizon_s", self.horizon_s)?;
        positive("step_s", self.step_s)?;
        non_negative("ring_m", self.ring_m)?;
        non_negative("max_age_s", self.max_age_s)?;
        non_negative("machine_max_age_s", self.machine_max_age_s)
    }

    /// How long `source`'s observations are kept, seconds.
    pub fn max_age_of(&self, source: &ObstacleSource) -> f64 {
        match source {
            ObstacleSource::Uav(_) => self.max_age_s,
            ObstacleSource::Equipment(_) => self.machine_max_age_s,
        }
    }
}

/// Who a moving obstacle is.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum ObstacleSource {
    /// Another UAV of the fleet, by id.
    Uav(u32),
    /// Moving equipment (a tractor, a sprayer), by name.
    Equipment(String),
}

/// A moving obstacle as last observed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackedObstacle {
    /// Who it is.
    pub source: ObstacleSource,
    /// When it was observed, simulated seconds.
    pub observed_s: f64,
    /// Reference position then, metres.
    pub position: Point,
    /// Velocity, m/s.
    pub velocity: Vector,
    /// Footprint cells at the observation (empty for a UAV, which is a point).
    pub cells: Vec<Cell>,
    /// Keep this far from every predicted position (UAV) or footprint square
    /// (equipment), metres.
    pub radius_m: f64,
    /// Height of a machine's top above the ground, metres, if known (`None` for a
    /// UAV, and for a machine of unknown height: nothing may climb over those).
    #[serde(default)]
    pub height_m: Option<f64>,
}

/// One cell of a [`DynamicLayer`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DynamicCell {
    /// Row-major index.
    pub index: u32,
    /// Penetration into the planner's blocking radius (which includes the slack that
    /// keeps whole grid edges clear), metres; 0 in the ring.
    pub planning_depth_m: f32,
    /// Penetration into the true separation radius, metres; `> 0` is a violation.
    pub violation_m: f32,
    /// Extra cost per metre of edge (eq. 4.2 units) in the ring.
    pub cost_per_m: f32,
}

/// Predicted moving obstacles rasterised on the grid, sorted by cell index.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DynamicLayer {
    cells: Vec<DynamicCell>,
}

impl DynamicLayer {
    /// The empty layer.
    pub fn empty() -> Self {
        Self::default()
    }

    /// Rasterises `obstacles` as seen at time `now_s` on the grid shape of `grid`.
    /// `ring_cost(x)` is the extra cost per metre at `x` metres beyond the blocking
    /// radius (`0 <= x <= ring_m`). Observations older than their kind's age limit ([`SeparationParams::max_age_of`]) are skipped.
    pub fn build(
        grid: &Grid,
        obstacles: &[TrackedObstacle],
        now_s: f64,
        params: &SeparationParams,
        ring_cost: &dyn Fn(f64) -> f64,
    ) -> Self {
        let s = grid.cell_size();
        let mut raw: Vec<DynamicCell> = Vec::new();
        let steps = (params.horizon_s / params.step_s).floor() as usize;
        for ob in obstacles {
            let age = now_s - ob.observed_s;
            if !(age >= -1e-9 && age <= params.max_age_of(&ob.source)) {
                continue;
            }
            let r = ob.radius_m;
            let rv = vertex_threshold_m(r, s);
            let reach = rv + params.ring_m;
            for k in 0..=steps {
                let tau = age.max(0.0) + k as f64 * params.step_s;
                let shift = ob.velocity * tau;
                // Boxes of the predicted footprint (a point for a UAV).
                let boxes: Vec<(Point, Point)> = if ob.cells.is_empty() {
                    let p = ob.position + shift;
                    vec![(p, p)]
                } else {
                    ob.cells
                        .iter()
                        .map(|c| {
                            let lo = Point::new(c.x as f64 * s, c.y as f64 * s) + shift;
                            (lo, Point::new(lo.x + s, lo.y + s))
                        })
                        .collect()
                };
                for (lo, hi) in boxes {
                    let x0 = (((lo.x - reach) / s).floor() as i64).max(0);
                    let y0 = (((lo.y - reach) / s).floor() as i64).max(0);
                    let x1 = (((hi.x + reach) / s).floor() as i64).min(grid.width() as i64 - 1);
                    let y1 = (((hi.y + reach) / s).floor() as i64).min(grid.height() as i64 - 1);
                    for y in y0..=y1 {
                        for x in x0..=x1 {
                            let cx = (x as f64 + 0.5) * s;
                            let cy = (y as f64 + 0.5) * s;
                            let dx = (lo.x - cx).max(0.0).max(cx - hi.x);
                            let dy = (lo.y - cy).max(0.0).max(cy - hi.y);
                            let d = dx.hypot(dy);
                            if d > reach {
                                continue;
                            }
                            raw.push(DynamicCell {
                                index: (y as u64 * grid.width() as u64 + x as u64) as u32,
                                planning_depth_m: (rv - d).max(0.0) as f32,
                                violation_m: (r - d).max(0.0) as f32,
                                cost_per_m: ring_cost((d - rv).clamp(0.0, params.ring_m)) as f32,
                            });
                        }
                    }
                }
            }
        }
        raw.sort_unstable_by_key(|c| c.index);
        let mut cells: Vec<DynamicCell> = Vec::with_capacity(raw.len());
        for c in raw {
            match cells.last_mut() {
                Some(l) if l.index == c.index => {
                    l.planning_depth_m = l.planning_depth_m.max(c.planning_depth_m);
                    l.violation_m = l.violation_m.max(c.violation_m);
                    l.cost_per_m = l.cost_per_m.max(c.cost_per_m);
                }
                _ => cells.push(c),
            }
        }
        for c in &mut cells {
            if c.planning_depth_m > 0.0 {
                c.cost_per_m = 0.0;
            }
        }
        Self { cells }
    }

    /// The entry of a cell, if any.
    pub fn get(&self, index: usize) -> Option<&DynamicCell> {
        self.cells
            .binary_search_by_key(&(index as u32), |c| c.index)
            .ok()
            .map(|i| &self.cells[i])
    }

    /// All entries, sorted by index.
    pub fn cells(&self) -> &[DynamicCell] {
        &self.cells
    }

    /// Indices whose entry differs between `self` and `other`, sorted.
    pub fn changed_cells(&self, other: &DynamicLayer) -> Vec<usize> {
        let (a, b) = (&self.cells, &other.cells);
        let (mut i, mut j) = (0, 0);
        let mut out = Vec::new();
        while i < a.len() || j < b.len() {
            if j >= b.len() || (i < a.len() && a[i].index < b[j].index) {
                out.push(a[i].index as usize);
                i += 1;
            } else if i >= a.len() || b[j].index < a[i].index {
                out.push(b[j].index as usize);
                j += 1;
            } else {
                if a[i] != b[j] {
                    out.push(a[i].index as usize);
                }
                i += 1;
                j += 1;
            }
        }
        out
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_uav_blocks_its_predicted_corridor_and_diffs_are_local() {
        let g = Grid::new(60, 20, 1.0).unwrap();
        let params = SeparationParams::default();
        let peer = TrackedObstacle {
            source: ObstacleSource::Uav(2),
            observed_s: 10.0,
            position: Point::new(10.5, 10.5),
            velocity: Vector::new(4.0, 0.0),
            cells: vec![],
            radius_m: 2.0,
            height_m: None,
        };
        let l0 = DynamicLayer::build(&g, std::slice::from_ref(&peer), 10.0, &params, &|_| 1.0);
        let at = |x: u32, y: u32| l0.get(g.index(Cell::new(x, y))).map(|c| c.violation_m);
        assert!(at(10, 10).unwrap() > 0.0);
        assert!(at(22, 10).unwrap() > 0.0, "at +3 s the peer is at x = 22.5");
        assert!(at(30, 10).is_none_or(|v| v == 0.0));
        let l1 = DynamicLayer::build(&g, &[peer], 10.5, &params, &|_| 1.0);
        let ch = l0.changed_cells(&l1);
        assert!(!ch.is_empty() && ch.len() < 200);
        assert!(
            DynamicLayer::empty()
                .changed_cells(&DynamicLayer::empty())
                .is_empty()
        );
    }
}
