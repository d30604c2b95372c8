//! Path smoothing (paper section 4, "Path Smoothing Optimization"): critical-node
//! extraction from a grid path, piecewise cubic Bezier curves (eq. 4.7) through the
//! critical nodes, the smoothness cost of eq. 4.8 in closed form, and the iterative
//! refinement of corners whose curvature exceeds the UAV's limit.
//!
//! The curve is a [`Trajectory`]: straight [`Piece::Line`]s along the legs of the
//! critical-node polyline and one corner piece per critical node, tangent to both legs
//! (G1). A corner is a cubic Bezier (eq. 4.7) when the legs leave room for it, otherwise
//! a circular [`Piece::Arc`] of the turn radius, the tightest turn the flight model can
//! fly within its turn rate. Departure from the paper in one line: the curve passes
//! *near* each critical node (within `R (sec(theta/2) - 1)`), not through it, because a
//! curve through a sharp corner cannot keep the minimum turn radius.
//!
//! Turn limit (CONVENTIONS.md): heading may change by at most `max_turn_rad` per cell
//! length, i.e. curvature at most `1 / R_min` with `R_min = cell_size / max_turn_rad`.
//! Corners are designed for `R_design = R_min (1 + headroom)`, leaving the flight
//! controller some turn rate to correct tracking errors.

use crate::trajectory::bezier_max_curvature;
pub use crate::trajectory::{Piece, Trajectory, TrajectorySample, wrap_angle};
use field_model::geometry::{Point, Vector, angle_between, polyline_length};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::f64::consts::PI;

// ---------------------------------------------------------------------------------
// Critical nodes
// ---------------------------------------------------------------------------------

/// The critical nodes of a path (paper section 2: "critical path nodes are extracted,
/// marking significant waypoints or transitions"): its first and last points, and
/// among its turning points the fewest that keep every straight leg clear.
///
/// From each node, the next is the farthest turning point (grid paths turn at their
/// vertices only) whose leg `leg_is_clear` accepts, scanning forward until the first
/// refusal; when even the next turning point is refused, the farthest accepted point
/// of the path before it is taken, and failing that the very next point, so the
/// result always follows the path. `leg_is_clear` is eq. 4.6's check.
pub fn critical_nodes(
    path: &[Point],
    leg_is_clear: &mut dyn FnMut(Point, Point) -> bool,
) -> Vec<Point> {
    if path.len() <= 2 {
        return path.to_vec();
    }
    let turns = field_model::geometry::turning_points(path, 1e-9);
    let mut out = vec![path[0]];
    let mut at = 0usize; // index into path
    let mut t = 0usize; // index into turns, turns[t] <= at
    while at + 1 < path.len() {
        // Farthest turning point reachable by a clear leg.
        let mut best: Option<usize> = None;
        let mut k = t + 1;
        while k < turns.len() && leg_is_clear(path[at], path[turns[k]]) {
            best = Some(k);
            k += 1;
        }
        let next = match best {
            Some(k) => {
                t = k;
                turns[k]
            }
            None => {
                // The leg to the next turning point is refused: the farthest clear
                // point before it, else the next point.
                let limit = turns.get(t + 1).copied().unwrap_or(path.len() - 1);
                let mut j = limit.saturating_sub(1);
                while j > at + 1 && !leg_is_clear(path[at], path[j]) {
                    j -= 1;
                }
                let j = j.max(at + 1);
                if j == limit {
                    t += 1;
                }
                j
            }
        };
        out.push(path[next]);
        at = next;
        while t + 1 < turns.len() && turns[t + 1] <= at {
            t += 1;
        }
    }
    out
}

// ---------------------------------------------------------------------------------
// Corner design
// ---------------------------------------------------------------------------------

/// The symmetric corner Bezier of a turn: `P0 = V - d u`, `A = V - lambda d u`,
/// `B = V + lambda d w`, `P1 = V + d w`, for unit legs `u` (in) and `w` (out).
pub fn corner_bezier(v: Point, u: Vector, w: Vector, d: f64, lambda: f64) -> Piece {
    Piece::Bezier {
        p0: v - u * d,
        a: v - u * (lambda * d),
        b: v + w * (lambda * d),
        p1: v + w * d,
    }
}

/// The circular arc of radius `r` tangent to both legs of a turn at `v`; it starts
/// `r tan(theta/2)` before `v` on the incoming leg.
pub fn corner_arc(v: Point, u: Vector, w: Vector, r: f64) -> Piece {
    let cross = u.x * w.y - u.y * w.x;
    let theta = angle_between(u, w);
    let sign = if cross >= 0.0 { 1.0 } else { -1.0 };
    let d = r * (theta / 2.0).tan();
    let start = v - u * d;
    // Left turn: the centre is to the left of the incoming direction.
    let normal = Vector::new(-u.y, u.x) * sign;
    let center = start + normal * r;
    let rel = start - center;
    Piece::Arc {
        center,
        radius: r,
        start_angle: rel.y.atan2(rel.x),
        sweep: sign * theta,
    }
}

/// The corner Bezier shape that minimises the peak curvature for a turn of `theta`:
/// `(lambda, kappa_hat)` where the peak curvature is `kappa_hat / d`.
fn min_curvature_shape(theta: f64) -> (f64, f64) {
    let u = Vector::new(1.0, 0.0);
    let w = Vector::new(theta.cos(), theta.sin());
    let peak =
        |lambda: f64| bezier_max_curvature(&corner_bezier(Point::origin(), u, w, 1.0, lambda), 128);
    // Golden-section search; the peak is unimodal in lambda on [0, 0.98].
    let (mut lo, mut hi) = (0.0f64, 0.98f64);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let (mut f1, mut f2) = (peak(x1), peak(x2));
    for _ in 0..40 {
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = peak(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = peak(x2);
        }
    }
    let lambda = 0.5 * (lo + hi);
    (lambda, peak(lambda))
}

/// The eq. 4.8 cost of the symmetric corner Bezier per `d^2`, a quadratic in `lambda`;
/// returns the `lambda` minimising it (closed form from three evaluations).
fn min_smoothness_lambda(theta: f64) -> f64 {
    let u = Vector::new(1.0, 0.0);
    let w = Vector::new(theta.cos(), theta.sin());
    let c = |l: f64| corner_bezier(Point::origin(), u, w, 1.0, l).smoothness_cost();
    let (c0, c1, c2) = (c(0.0), c(0.5), c(1.0));
    // c(l) = a l^2 + b l + c0 with c(0.5) = c1, c(1) = c2.
    let a = 2.0 * c2 - 4.0 * c1 + 2.0 * c0;
    let b = c2 - c0 - a;
    if a > 0.0 {
        (-b / (2.0 * a)).clamp(0.0, 0.98)
    } else {
        0.5
    }
}

/// Parameters of the smoother.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SmoothingParams {
    /// Minimum turn radius R_min, metres: `cell_size / max_turn_rad` (CONVENTIONS.md).
    pub min_turn_radius_m: f64,
    /// Corners are designed for `R_min (1 + headroom)`, so the flight controller keeps
    /// some turn rate for corrections. Dimensionless; 0.1 by default.
    pub headroom: f64,
    /// A Bezier corner is given `(1 + bezier_slack)` times its minimum size when the
    /// legs allow, so eq. 4.8 can pull its handles toward the smoothest shape.
    /// Dimensionless; 0.1 by default.
    pub bezier_slack: f64,
    /// Two neighbouring same-direction turns whose legs are too short are merged into
    /// one when their total turn is below this, radians; 170 degrees by default.
    pub max_merged_turn_rad: f64,
}

impl SmoothingParams {
    /// Parameters for a turn limit of `max_turn_rad` per cell of `cell_size` metres,
    /// other fields at their defaults.
    pub fn for_turn_limit(cell_size: f64, max_turn_rad: f64) -> Self {
        Self {
            min_turn_radius_m: cell_size / max_turn_rad,
            ..Self::default()
        }
    }

    /// The radius corners are designed for, metres.
    pub fn design_radius_m(&self) -> f64 {
        self.min_turn_radius_m * (1.0 + self.headroom)
    }
}

impl Default for SmoothingParams {
    fn default() -> Self {
        Self {
            min_turn_radius_m: 1.0 / (PI / 6.0),
            headroom: 0.1,
            bezier_slack: 0.1,
            max_merged_turn_rad: 170f64.to_radians(),
        }
    }
}

/// How much a corner may deviate from its critical node: the refinement steps of
/// the post-smoothing collision check (eq. 4.9-4.12) pull corners toward the polyline.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum CornerLimit {
    /// Bezier if the legs leave room, else an arc.
    #[default]
    Free,
    /// An arc of the design radius (closer to the node than the Bezier).
    ArcDesign,
    /// An arc of the minimum turn radius: the closest curve the UAV can fly.
    ArcMinimum,
}

/// What a corner became.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CornerKind {
    /// A cubic Bezier (eq. 4.7).
    Bezier,
    /// A circular arc of at least the minimum turn radius.
    Arc,
    /// The legs are too short for any turn of the minimum radius: fly straight to the
    /// node, stop, and turn in place within the turn rate ([`Piece::Turn`]). Breaks the
    /// per-cell turn limit of the flown track; reported, never hidden.
    StopTurn,
}

/// One corner of a smoothed path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Corner {
    /// Index of the critical node in [`Smoothed::nodes`].
    pub node: usize,
    /// The critical node.
    pub at: Point,
    /// Heading change, radians.
    pub turn_rad: f64,
    /// What the corner became.
    pub kind: CornerKind,
    /// Distance along each leg from the node to where the corner starts and ends, m.
    pub tangent_m: f64,
    /// Smallest radius of curvature of the corner piece, metres (0 for a stop-and-turn).
    pub min_radius_m: f64,
    /// Index of the corner's piece in the trajectory.
    pub piece: usize,
}

/// The result of smoothing a critical-node polyline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Smoothed {
    /// The smoothed path.
    pub trajectory: Trajectory,
    /// The critical nodes after merging too-close corners (the polyline smoothed).
    pub nodes: Vec<Point>,
    /// The corners, in order.
    pub corners: Vec<Corner>,
    /// Length of the input polyline, metres.
    pub polyline_length_m: f64,
    /// Length of the smoothed path, metres.
    pub length_m: f64,
    /// Sum of the eq. 4.8 costs.
    pub smoothness_cost: f64,
    /// Largest curvature, 1/m.
    pub max_curvature: f64,
}

impl Smoothed {
    /// Whether every corner keeps the minimum turn radius (no stop-and-turn).
    pub fn within_turn_limit(&self) -> bool {
        self.corners.iter().all(|c| c.kind != CornerKind::StopTurn)
    }

    /// `|length - polyline length| / polyline length`.
    pub fn length_deviation(&self) -> f64 {
        if self.polyline_length_m <= 0.0 {
            return 0.0;
        }
        (self.length_m - self.polyline_length_m).abs() / self.polyline_length_m
    }
}

/// Designs corners; caches the shape of each turn angle seen (deterministic: the cache
/// only saves work).
///
/// Shapes are designed for the turn angle rounded to [`SHAPE_ANGLE_QUANTUM`] radians
/// (about a nanoradian), so the many corners of one circumscribed arc, whose angles
/// differ only in their last bits, share one design. A shape's peak curvature varies
/// smoothly with the angle and Bezier corners are sized with 0.1 % to spare, far more
/// than a nanoradian changes it.
#[derive(Clone, Debug, Default)]
pub struct Smoother {
    /// Parameters.
    pub params: SmoothingParams,
    shapes: BTreeMap<i64, Shape>,
}

/// Turn angles are rounded to a multiple of this (2^-30 rad) before a corner shape is
/// designed for them.
pub const SHAPE_ANGLE_QUANTUM: f64 = 1.0 / (1u64 << 30) as f64;

#[derive(Clone, Copy, Debug)]
struct Shape {
    lambda_kappa: f64,
    kappa_hat: f64,
    lambda_smooth: f64,
}

/// A corner as planned before pieces are built.
#[derive(Clone, Copy, Debug)]
struct Plan {
    kind: CornerKind,
    d: f64,
    lambda: f64,
}

impl Smoother {
    /// A smoother with these parameters.
    pub fn new(params: SmoothingParams) -> Self {
        Self {
            params,
            shapes: BTreeMap::new(),
        }
    }

    fn shape(&mut self, theta: f64) -> Shape {
        let key = (theta / SHAPE_ANGLE_QUANTUM).round() as i64;
        *self.shapes.entry(key).or_insert_with(|| {
            let theta = key as f64 * SHAPE_ANGLE_QUANTUM;
            let (lambda_kappa, kappa_hat) = min_curvature_shape(theta);
            Shape {
                lambda_kappa,
                kappa_hat,
                lambda_smooth: min_smoothness_lambda(theta),
            }
        })
    }

    /// Smooths the polyline `nodes` (critical nodes, field frame) into a trajectory that
    /// starts at the first node heading along the first leg and ends at the last node.
    ///
    /// `limits` (indexed like `nodes`, missing entries `Free`) restricts corners;
    /// `leg_is_clear(a, b)` must say whether a straight leg keeps the safety threshold:
    /// it is asked only when two corners are merged into one (which moves a node).
    ///
    /// Refinement (paper: "if C(s) is too high, refine segment s"): each corner gets the
    /// smallest Bezier whose peak curvature is within `1 / R_design`, its handles pulled
    /// toward the eq. 4.8 minimum as far as the curvature allows; where the legs are too
    /// short it falls back to an arc (the flight model's constant-rate corner turn), then
    /// merges with a neighbouring same-direction turn, and only then reports the corner
    /// [`CornerKind::StopTurn`].
    pub fn smooth(
        &mut self,
        nodes: &[Point],
        limits: &[CornerLimit],
        leg_is_clear: &mut dyn FnMut(Point, Point) -> bool,
    ) -> Smoothed {
        let polyline_length_m = polyline_length(nodes);
        let (mut pts, mut lim) = clean_polyline(nodes, limits);
        let mut plans;
        loop {
            plans = self.plan_corners(&pts, &lim);
            match self.try_merge(&pts, &plans, leg_is_clear) {
                Some(i) => {
                    // Replace nodes i and i + 1 by the intersection of the outer legs.
                    if let Some(x) = line_intersection(pts[i - 1], pts[i], pts[i + 2], pts[i + 1]) {
                        pts[i] = x;
                        pts.remove(i + 1);
                        let l = lim[i].max(lim[i + 1]);
                        lim[i] = l;
                        lim.remove(i + 1);
                    } else {
                        break;
                    }
                }
                None => break,
            }
        }
        let (trajectory, corners) = build(&pts, &plans);
        let length_m = trajectory.length();
        Smoothed {
            smoothness_cost: trajectory.smoothness_cost(),
            max_curvature: trajectory.max_curvature(),
            trajectory,
            nodes: pts,
            corners,
            polyline_length_m,
            length_m,
        }
    }

    /// Corner plans for the interior nodes of `pts` (index 0 and the last are unused).
    fn plan_corners(&mut self, pts: &[Point], lim: &[CornerLimit]) -> Vec<Option<Plan>> {
        let n = pts.len();
        let r_design = self.params.design_radius_m();
        let r_min = self.params.min_turn_radius_m;
        let mut plans: Vec<Option<Plan>> = vec![None; n];
        if n < 3 {
            return plans;
        }
        let leg = |j: usize| (pts[j + 1] - pts[j]).norm();
        let theta: Vec<f64> = (0..n)
            .map(|i| {
                if i == 0 || i == n - 1 {
                    0.0
                } else {
                    angle_between(pts[i] - pts[i - 1], pts[i + 1] - pts[i])
                }
            })
            .collect();
        // Minimum tangent lengths of each kind.
        let mut d_bez = vec![0.0; n];
        let mut d_arc = vec![0.0; n];
        let mut d_min = vec![0.0; n];
        let mut shapes = vec![None; n];
        for i in 1..n - 1 {
            let sh = self.shape(theta[i]);
            shapes[i] = Some(sh);
            d_bez[i] = r_design * sh.kappa_hat * 1.001;
            d_arc[i] = r_design * (theta[i] / 2.0).tan();
            d_min[i] = r_min * (theta[i] / 2.0).tan();
        }
        let want: Vec<f64> = (0..n)
            .map(|i| match lim.get(i).copied().unwrap_or_default() {
                CornerLimit::Free => d_bez[i] * (1.0 + self.params.bezier_slack),
                CornerLimit::ArcDesign => d_arc[i],
                CornerLimit::ArcMinimum => d_min[i],
            })
            .collect();
        // Share each leg between its two corners in proportion to what they want.
        let share = |j: usize, me: usize, want: &[f64]| {
            let (a, b) = (want[j], want[j + 1]);
            let l = leg(j);
            if a + b <= l || a + b <= 0.0 {
                l - if me == j { b } else { a }
            } else {
                l * want[me] / (a + b)
            }
        };
        let room: Vec<f64> = (0..n)
            .map(|i| {
                if i == 0 || i == n - 1 {
                    0.0
                } else {
                    share(i - 1, i, &want).min(share(i, i, &want))
                }
            })
            .collect();
        let mut chosen = vec![0.0; n];
        for i in 1..n - 1 {
            plans[i] = Some(self.choose(
                theta[i],
                room[i],
                want[i],
                lim[i],
                shapes[i],
                (d_bez[i], d_arc[i], d_min[i]),
            ));
            chosen[i] = plans[i].map_or(0.0, |p| p.d);
        }
        // Second pass: corners that fell short get what their neighbours left unused.
        for i in 1..n - 1 {
            let Some(p) = plans[i] else { continue };
            if p.kind == CornerKind::Bezier && p.d >= want[i] {
                continue;
            }
            let left = if i >= 1 {
                leg(i - 1) - chosen[i - 1]
            } else {
                0.0
            };
            let right = leg(i) - chosen[i + 1];
            let r = left.min(right);
            if r > p.d + 1e-12 {
                let q = self.choose(
                    theta[i],
                    r,
                    want[i],
                    lim[i],
                    shapes[i],
                    (d_bez[i], d_arc[i], d_min[i]),
                );
                if q.d <= r {
                    plans[i] = Some(q);
                    chosen[i] = q.d;
                }
            }
        }
        plans
    }

    fn choose(
        &self,
        theta: f64,
        room: f64,
        want: f64,
        limit: CornerLimit,
        shape: Option<Shape>,
        (d_bez, d_arc, d_min): (f64, f64, f64),
    ) -> Plan {
        let r_design = self.params.design_radius_m();
        if limit == CornerLimit::Free
            && room >= d_bez
            && let Some(sh) = shape
        {
            let d = room.min(want).max(d_bez);
            // Handles toward the eq. 4.8 minimum as far as the curvature allows.
            let ok = |l: f64| {
                let u = Vector::new(1.0, 0.0);
                let w = Vector::new(theta.cos(), theta.sin());
                bezier_max_curvature(&corner_bezier(Point::origin(), u, w, d, l), 128)
                    <= 1.0 / r_design
            };
            let lambda = if ok(sh.lambda_smooth) {
                sh.lambda_smooth
            } else {
                let (mut good, mut bad) = (sh.lambda_kappa, sh.lambda_smooth);
                for _ in 0..24 {
                    let m = 0.5 * (good + bad);
                    if ok(m) {
                        good = m;
                    } else {
                        bad = m;
                    }
                }
                good
            };
            return Plan {
                kind: CornerKind::Bezier,
                d,
                lambda,
            };
        }
        if limit <= CornerLimit::ArcDesign && room >= d_arc {
            return Plan {
                kind: CornerKind::Arc,
                d: d_arc,
                lambda: 0.0,
            };
        }
        if room >= d_min * (1.0 - 1e-9) {
            let d = room.min(d_arc).max(d_min);
            return Plan {
                kind: CornerKind::Arc,
                d,
                lambda: 0.0,
            };
        }
        Plan {
            kind: CornerKind::StopTurn,
            d: 0.0,
            lambda: 0.0,
        }
    }

    /// A corner to merge with its next neighbour: the first too-sharp corner whose
    /// neighbour across its shorter leg turns the same way, with a total turn below the
    /// limit and outer legs that stay clear. Returns the index of the first of the two.
    fn try_merge(
        &self,
        pts: &[Point],
        plans: &[Option<Plan>],
        leg_is_clear: &mut dyn FnMut(Point, Point) -> bool,
    ) -> Option<usize> {
        let n = pts.len();
        for i in 1..n.saturating_sub(1) {
            if plans[i].is_none_or(|p| p.kind != CornerKind::StopTurn) {
                continue;
            }
            let cand: [usize; 2] = if (pts[i] - pts[i - 1]).norm() < (pts[i + 1] - pts[i]).norm() {
                [i - 1, i]
            } else {
                [i, i - 1]
            };
            for j in cand {
                // Merge nodes j and j + 1; both must be interior.
                if j == 0 || j + 2 >= n {
                    continue;
                }
                let turn = |k: usize| {
                    let (u, w) = (pts[k] - pts[k - 1], pts[k + 1] - pts[k]);
                    (u.x * w.y - u.y * w.x, angle_between(u, w))
                };
                let ((c1, t1), (c2, t2)) = (turn(j), turn(j + 1));
                if c1 * c2 <= 0.0 || t1 + t2 >= self.params.max_merged_turn_rad {
                    continue;
                }
                let Some(x) = line_intersection(pts[j - 1], pts[j], pts[j + 2], pts[j + 1]) else {
                    continue;
                };
                if leg_is_clear(pts[j - 1], x) && leg_is_clear(x, pts[j + 2]) {
                    return Some(j);
                }
            }
        }
        None
    }
}

/// Drops repeated and collinear nodes, carrying limits along.
fn clean_polyline(nodes: &[Point], limits: &[CornerLimit]) -> (Vec<Point>, Vec<CornerLimit>) {
    let mut pts: Vec<Point> = Vec::with_capacity(nodes.len());
    let mut lim: Vec<CornerLimit> = Vec::with_capacity(nodes.len());
    for (i, p) in nodes.iter().enumerate() {
        let l = limits.get(i).copied().unwrap_or_default();
        if pts.last().is_some_and(|q| (p - q).norm() < 1e-9) {
            continue;
        }
        pts.push(*p);
        lim.push(l);
    }
    let mut i = 1;
    while i + 1 < pts.len() {
        let (u, w) = (pts[i] - pts[i - 1], pts[i + 1] - pts[i]);
        if angle_between(u, w) < 1e-9 {
            pts.remove(i);
            lim.remove(i);
        } else {
            i += 1;
        }
    }
    (pts, lim)
}

/// Intersection of the line through `a` toward `b` (beyond `b`) with the line through
/// `c` toward `d` (beyond `d`): the virtual node of two merged corners. `None` when the
/// lines are parallel or the intersection lies behind either leg.
fn line_intersection(a: Point, b: Point, c: Point, d: Point) -> Option<Point> {
    let r = b - a;
    let s = d - c;
    let denom = r.x * s.y - r.y * s.x;
    if denom.abs() < 1e-12 * r.norm() * s.norm() {
        return None;
    }
    let q = c - a;
    let t = (q.x * s.y - q.y * s.x) / denom;
    let u = (q.x * r.y - q.y * r.x) / denom;
    (t >= 1.0 && u >= 1.0).then(|| a + r * t)
}

fn build(pts: &[Point], plans: &[Option<Plan>]) -> (Trajectory, Vec<Corner>) {
    let n = pts.len();
    let mut pieces = Vec::new();
    let mut corners = Vec::new();
    if n < 2 {
        return (Trajectory::new(pieces), corners);
    }
    let mut at = pts[0];
    for i in 1..n - 1 {
        let Some(plan) = plans[i] else { continue };
        let u = (pts[i] - pts[i - 1]).normalize();
        let w = (pts[i + 1] - pts[i]).normalize();
        let theta = angle_between(u, w);
        let entry = pts[i] - u * plan.d;
        if (entry - at).norm() > 1e-9 {
            pieces.push(Piece::Line { a: at, b: entry });
        }
        let piece = match plan.kind {
            CornerKind::Bezier => corner_bezier(pts[i], u, w, plan.d, plan.lambda),
            CornerKind::Arc => {
                let tan = (theta / 2.0).tan();
                corner_arc(pts[i], u, w, if tan > 0.0 { plan.d / tan } else { 0.0 })
            }
            CornerKind::StopTurn => {
                let cross = u.x * w.y - u.y * w.x;
                Piece::Turn {
                    at: pts[i],
                    heading_from: u.y.atan2(u.x),
                    sweep: if cross >= 0.0 { theta } else { -theta },
                }
            }
        };
        let min_radius_m = match &piece {
            Piece::Arc { radius, .. } => *radius,
            Piece::Turn { .. } => 0.0,
            p => 1.0 / p.max_abs_curvature().max(1e-300),
        };
        corners.push(Corner {
            node: i,
            at: pts[i],
            turn_rad: theta,
            kind: plan.kind,
            tangent_m: plan.d,
            min_radius_m,
            piece: pieces.len(),
        });
        at = piece.end();
        pieces.push(piece);
    }
    if (pts[n - 1] - at).norm() > 1e-9 {
        pieces.push(Piece::Line {
            a: at,
            b: pts[n - 1],
        });
    }
    (Trajectory::new(pieces), corners)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn pt(x: f64, y: f64) -> Point {
        Point::new(x, y)
    }

    #[test]
    fn bezier_cost_closed_form_matches_quadrature() {
        let p = Piece::Bezier {
            p0: pt(0.0, 0.0),
            a: pt(1.0, 2.0),
            b: pt(3.0, -1.0),
            p1: pt(4.0, 1.0),
        };
        let n = 20000;
        let num: f64 = (0..n)
            .map(|i| p.d2((i as f64 + 0.5) / n as f64).norm_squared() / n as f64)
            .sum();
        assert!((num - p.smoothness_cost()).abs() < 1e-6 * num, "{num}");
    }

    #[test]
    fn right_angle_corner_keeps_the_design_radius() {
        let mut s = Smoother::new(SmoothingParams::for_turn_limit(1.0, PI / 6.0));
        let r = s.smooth(
            &[pt(0.0, 0.0), pt(20.0, 0.0), pt(20.0, 20.0)],
            &[],
            &mut |_, _| true,
        );
        assert_eq!(r.corners.len(), 1);
        assert_eq!(r.corners[0].kind, CornerKind::Bezier);
        assert!(r.max_curvature <= 1.0 / s.params.design_radius_m() + 1e-9);
        let t = &r.trajectory;
        assert!((t.start() - pt(0.0, 0.0)).norm() < 1e-12);
        assert!((t.end() - pt(20.0, 20.0)).norm() < 1e-12);
        // Continuous heading at the joins.
        for w in t.samples(0.0, t.length(), 0.01).windows(2) {
            assert!(wrap_angle(w[1].heading - w[0].heading).abs() < 0.05);
        }
    }

    #[test]
    fn u_turn_at_twice_the_radius_falls_back_to_arcs() {
        let p = SmoothingParams::for_turn_limit(1.0, PI / 6.0);
        let r_min = p.min_turn_radius_m;
        let mut s = Smoother::new(p);
        let w = 2.0 * r_min;
        let r = s.smooth(
            &[pt(0.0, 0.0), pt(30.0, 0.0), pt(30.0, w), pt(0.0, w)],
            &[],
            &mut |_, _| true,
        );
        assert!(r.within_turn_limit(), "{:?}", r.corners);
        assert!(r.corners.iter().all(|c| c.kind == CornerKind::Arc));
        assert!(r.max_curvature <= 1.0 / r_min * (1.0 + 1e-9));
    }

    #[test]
    fn suffix_and_sample_agree() {
        let mut s = Smoother::new(SmoothingParams::default());
        let r = s.smooth(
            &[pt(0.0, 0.0), pt(10.0, 0.0), pt(14.0, 8.0), pt(30.0, 9.0)],
            &[],
            &mut |_, _| true,
        );
        let t = &r.trajectory;
        for k in 1..20 {
            let s0 = t.length() * k as f64 / 20.0;
            let suf = t.suffix(s0);
            assert!((suf.length() - (t.length() - s0)).abs() < 1e-6);
            let a = t.sample(s0 + 0.5 * suf.length());
            let b = suf.sample(0.5 * suf.length());
            assert!((a.point - b.point).norm() < 1e-6, "{a:?} {b:?}");
            let pre = t.prefix(s0);
            assert!((pre.length() - s0).abs() < 1e-6);
            assert!((pre.end() - t.sample(s0).point).norm() < 1e-6);
            let sl = t.slice(0.5 * s0, s0);
            assert!((sl.start() - t.sample(0.5 * s0).point).norm() < 1e-6);
            assert!((sl.end() - t.sample(s0).point).norm() < 1e-6);
        }
        for (s0, s1, step) in [(0.0, t.length(), 0.01), (3.0, 17.5, 0.7), (5.0, 2.0, 1.0)] {
            let points: Vec<Point> = t.samples(s0, s1, step).iter().map(|x| x.point).collect();
            assert_eq!(t.sample_points(s0, s1, step), points);
        }
    }

    #[test]
    fn corners_of_nearly_equal_angles_share_a_shape() {
        let mut s = Smoother::new(SmoothingParams::for_turn_limit(1.0, PI / 6.0));
        let a = s.shape(0.3);
        let b = s.shape(0.3 + 1e-13);
        assert_eq!(s.shapes.len(), 1);
        assert_eq!(a.kappa_hat.to_bits(), b.kappa_hat.to_bits());
        let c = s.shape(0.3 + 1e-6);
        assert_eq!(s.shapes.len(), 2);
        assert!((c.kappa_hat - a.kappa_hat).abs() < 1e-4 * a.kappa_hat);
    }
}
