//! Collision check after smoothing (paper section 4, eq. 4.9-4.12).
//!
//! The smoothed curve is sampled every `sample_step_m`; at each sample `p` the distance
//! function `D(p)` of eq. 4.9 (the exact distance to the nearest obstacle square, from
//! the field_model distance transform) must exceed the adaptive radius `R_safe` of
//! eq. 4.12, computed from the distances (eq. 4.10) and bearings (eq. 4.11) of the
//! obstacles near `p` relative to the heading there, and never below the configured
//! safety margin. Moving obstacles are checked against their predicted positions (the
//! [`DynamicLayer`](super::separation::DynamicLayer)): no sample may lie inside one's
//! separation radius.
//!
//! Departure from the paper in one line: `A(o)` enters eq. 4.12 as `pi - alpha`, so an
//! obstacle dead ahead widens `R_safe` most (the literal `alpha` would weigh obstacles
//! behind the UAV most).

use crate::error::{AgentError, non_negative, positive};
use crate::idstar::planning_map::PlanningMap;
use crate::trajectory::Trajectory;
use field_model::geometry::{Point, Vector, angle_between};
use field_model::{Cell, Grid};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Parameters of the post-smoothing collision check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollisionParams {
    /// The configured safety margin, metres: R_safe never goes below it. 1.0 by default.
    pub margin_m: f64,
    /// w_d of eq. 4.12, per metre of obstacle distance (dimensionless). 0.05 by default.
    pub w_d: f64,
    /// w_alpha of eq. 4.12, metres per radian of bearing. 0.5 by default.
    pub w_alpha: f64,
    /// Obstacles within this distance of a sample form the set O of eq. 4.10-4.12,
    /// metres. 3.0 by default.
    pub neighbourhood_m: f64,
    /// Sampling step along the curve, metres (at most a quarter cell is sensible).
    /// 0.25 by default.
    pub sample_step_m: f64,
}

impl Default for CollisionParams {
    fn default() -> Self {
        Self {
            margin_m: 1.0,
            w_d: 0.05,
            w_alpha: 0.5,
            neighbourhood_m: 3.0,
            sample_step_m: 0.25,
        }
    }
}

impl CollisionParams {
    /// Radii and weights finite and `>= 0`, the step positive.
    pub fn validate(&self) -> Result<(), AgentError> {
        non_negative("margin_m", self.margin_m)?;
        non_negative("w_d", self.w_d)?;
        non_negative("w_alpha", self.w_alpha)?;
        non_negative("neighbourhood_m", self.neighbourhood_m)?;
        positive("sample_step_m", self.sample_step_m)
    }
}

/// R_safe of eq. 4.12 at `p` for heading `heading` (radians):
/// `max(margin, sum over o in O of (w_d D(o) + w_alpha (pi - alpha(o))) / |O|)`, where O
/// holds the obstacle cells whose square lies within `neighbourhood_m` of `p`, `D(o)`
/// (eq. 4.10) is the distance to the square and `alpha(o)` (eq. 4.11) the angle between
/// the heading and the direction to the square's centre. With no obstacle near, the
/// margin.
pub fn r_safe(grid: &Grid, p: Point, heading: f64, params: &CollisionParams) -> f64 {
    let s = grid.cell_size();
    let r = params.neighbourhood_m;
    let x0 = (((p.x - r) / s).floor() as i64).max(0);
    let y0 = (((p.y - r) / s).floor() as i64).max(0);
    let x1 = (((p.x + r) / s).floor() as i64).min(grid.width() as i64 - 1);
    let y1 = (((p.y + r) / s).floor() as i64).min(grid.height() as i64 - 1);
    let dir = Vector::new(heading.cos(), heading.sin());
    let (mut sum, mut n) = (0.0, 0usize);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if grid.is_free_xy(x, y) {
                continue;
            }
            let (lx, ly) = (x as f64 * s, y as f64 * s);
            let dx = (lx - p.x).max(0.0).max(p.x - lx - s);
            let dy = (ly - p.y).max(0.0).max(p.y - ly - s);
            let d = dx.hypot(dy); // eq. 4.10
            if d > r {
                continue;
            }
            let to = Point::new(lx + 0.5 * s, ly + 0.5 * s) - p;
            let alpha = if to.norm() > 0.0 {
                angle_between(dir, to)
            } else {
                0.0
            }; // eq. 4.11
            sum += params.w_d * d + params.w_alpha * (PI - alpha);
            n += 1;
        }
    }
    if n == 0 {
        params.margin_m
    } else {
        (sum / n as f64).max(params.margin_m) // eq. 4.12, floored at the margin
    }
}

/// Where a smoothed path failed the check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollisionFailure {
    /// Arc length of the failing sample, metres.
    pub s: f64,
    /// The sample.
    pub point: Point,
    /// Index of the trajectory piece holding it.
    pub piece: usize,
    /// D(p), metres (for a moving obstacle, the separation still missing, negated).
    pub clearance_m: f64,
    /// R_safe there, metres.
    pub r_safe_m: f64,
    /// The nearest static obstacle cell, when the failure is static.
    pub obstacle: Option<Cell>,
    /// Whether a moving obstacle's predicted position caused it.
    pub moving: bool,
}

/// What a passing check measured.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollisionSummary {
    /// Smallest D(p) over the samples, metres (capped by the distance transform).
    pub min_clearance_m: f64,
    /// Smallest `D(p) - R_safe(p)`, metres.
    pub min_slack_m: f64,
    /// Samples checked.
    pub samples: usize,
}

/// Collision Check of Algorithm 2 on `trajectory[s0, s1]`: every sample must have
/// `D(p) > R_safe(p)` and lie outside every moving obstacle's separation radius.
pub fn check(
    trajectory: &Trajectory,
    map: &PlanningMap,
    params: &CollisionParams,
    s0: f64,
    s1: f64,
) -> Result<CollisionSummary, CollisionFailure> {
    let grid = map.grid();
    let mut summary = CollisionSummary {
        min_clearance_m: f64::INFINITY,
        min_slack_m: f64::INFINITY,
        samples: 0,
    };
    let (w_m, h_m) = grid.extent_m();
    for smp in trajectory.samples(s0, s1, params.sample_step_m) {
        summary.samples += 1;
        let p = smp.point;
        let piece = trajectory.piece_index_at(smp.s);
        if !(p.x >= 0.0 && p.y >= 0.0 && p.x <= w_m && p.y <= h_m) {
            return Err(CollisionFailure {
                s: smp.s,
                point: p,
                piece,
                clearance_m: 0.0,
                r_safe_m: params.margin_m,
                obstacle: None,
                moving: false,
            });
        }
        let d = map.clearance_m(p); // eq. 4.9
        let rs = if d < params.neighbourhood_m.max(params.margin_m) {
            r_safe(grid, p, smp.heading, params)
        } else {
            params.margin_m
        };
        summary.min_clearance_m = summary.min_clearance_m.min(d);
        summary.min_slack_m = summary.min_slack_m.min(d - rs);
        if d <= rs {
            let obstacle = map.distance().nearest_obstacle(grid.nearest_cell(p));
            return Err(CollisionFailure {
                s: smp.s,
                point: p,
                piece,
                clearance_m: d,
                r_safe_m: rs,
                obstacle,
                moving: false,
            });
        }
        if let Some(dc) = map.dynamic().get(grid.index(grid.nearest_cell(p)))
            && dc.violation_m > 0.0
        {
            return Err(CollisionFailure {
                s: smp.s,
                point: p,
                piece,
                clearance_m: -(dc.violation_m as f64),
                r_safe_m: 0.0,
                obstacle: None,
                moving: true,
            });
        }
    }
    Ok(summary)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::idstar::cost::CostParams;
    use field_model::energy::EnergyModel;

    #[test]
    fn r_safe_is_floored_and_weighs_obstacles_ahead() {
        let mut g = Grid::new(20, 20, 1.0).unwrap();
        g.set_obstacle(Cell::new(12, 10), true);
        let p = Point::new(10.5, 10.5);
        let params = CollisionParams {
            w_alpha: 2.0,
            ..Default::default()
        };
        let ahead = r_safe(&g, p, 0.0, &params);
        let behind = r_safe(&g, p, PI, &params);
        assert!(ahead > behind, "{ahead} {behind}");
        assert_eq!(behind, params.margin_m);
        let empty = Grid::new(20, 20, 1.0).unwrap();
        assert_eq!(r_safe(&empty, p, 0.0, &params), params.margin_m);
    }

    #[test]
    fn a_line_through_an_obstacle_fails_where_it_enters() {
        let mut g = Grid::new(30, 10, 1.0).unwrap();
        g.set_obstacle(Cell::new(15, 5), true);
        let m = PlanningMap::new(g, &CostParams::default(), &EnergyModel::default(), 1.0).unwrap();
        let t = Trajectory::polyline(&[Point::new(0.5, 5.5), Point::new(29.5, 5.5)]);
        let f = check(&t, &m, &CollisionParams::default(), 0.0, t.length()).unwrap_err();
        assert!(f.point.x < 15.0 && f.point.x > 12.0, "{f:?}");
        assert_eq!(f.obstacle, Some(Cell::new(15, 5)));
        let ok = Trajectory::polyline(&[Point::new(0.5, 1.5), Point::new(29.5, 1.5)]);
        assert!(check(&ok, &m, &CollisionParams::default(), 0.0, ok.length()).is_ok());
    }
}
