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

use field_model::geometry::{Point, Vector, angle_between, polyline_length};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::f64::consts::PI;

// ---------------------------------------------------------------------------------
// Pieces and trajectories
// ---------------------------------------------------------------------------------

/// One piece of a smoothed path, field frame, metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Piece {
    /// A straight leg from `a` to `b`.
    Line {
        /// Start.
        a: Point,
        /// End.
        b: Point,
    },
    /// The cubic Bezier of eq. 4.7:
    /// `B(t) = (1-t)^3 P0 + 3(1-t)^2 t A + 3(1-t) t^2 B + t^3 P1`, `t` in `[0, 1]`.
    Bezier {
        /// End point P0.
        p0: Point,
        /// Control point A.
        a: Point,
        /// Control point B.
        b: Point,
        /// End point P1.
        p1: Point,
    },
    /// Stop and turn in place: the corner of last resort where the legs leave no room
    /// for any turn of the minimum radius. Zero length; the flight model slows to a
    /// stop at `at`, yaws by `sweep` within its turn rate, and accelerates again.
    Turn {
        /// Where the UAV stops.
        at: Point,
        /// Heading on arrival, radians.
        heading_from: f64,
        /// Signed heading change, radians.
        sweep: f64,
    },
    /// A circular arc: the corner turn of the flight model at a constant turn rate.
    Arc {
        /// Centre of the circle.
        center: Point,
        /// Radius, metres.
        radius: f64,
        /// Polar angle of the start point around the centre, radians.
        start_angle: f64,
        /// Signed angle swept, radians (positive counter-clockwise = left turn).
        sweep: f64,
    },
}

impl Piece {
    /// The point at parameter `t` in `[0, 1]`.
    pub fn point(&self, t: f64) -> Point {
        match self {
            Piece::Line { a, b } => a + (b - a) * t,
            Piece::Turn { at, .. } => *at,
            Piece::Bezier { p0, a, b, p1 } => {
                let s = 1.0 - t;
                Point::from(
                    p0.coords * (s * s * s)
                        + a.coords * (3.0 * s * s * t)
                        + b.coords * (3.0 * s * t * t)
                        + p1.coords * (t * t * t),
                )
            }
            Piece::Arc {
                center,
                radius,
                start_angle,
                sweep,
            } => {
                let phi = start_angle + sweep * t;
                center + Vector::new(phi.cos(), phi.sin()) * *radius
            }
        }
    }

    /// First derivative with respect to `t`.
    pub fn d1(&self, t: f64) -> Vector {
        match self {
            Piece::Line { a, b } => b - a,
            Piece::Turn { .. } => Vector::zeros(),
            Piece::Bezier { p0, a, b, p1 } => {
                let s = 1.0 - t;
                (a - p0) * (3.0 * s * s) + (b - a) * (6.0 * s * t) + (p1 - b) * (3.0 * t * t)
            }
            Piece::Arc {
                radius,
                start_angle,
                sweep,
                ..
            } => {
                let phi = start_angle + sweep * t;
                Vector::new(-phi.sin(), phi.cos()) * (radius * sweep)
            }
        }
    }

    /// Second derivative with respect to `t` (the `d^2 s / dt^2` of eq. 4.8).
    pub fn d2(&self, t: f64) -> Vector {
        match self {
            Piece::Line { .. } | Piece::Turn { .. } => Vector::zeros(),
            Piece::Bezier { p0, a, b, p1 } => {
                let d0 = b.coords - 2.0 * a.coords + p0.coords;
                let d1 = p1.coords - 2.0 * b.coords + a.coords;
                (d0 * (1.0 - t) + d1 * t) * 6.0
            }
            Piece::Arc {
                radius,
                start_angle,
                sweep,
                ..
            } => {
                let phi = start_angle + sweep * t;
                -Vector::new(phi.cos(), phi.sin()) * (radius * sweep * sweep)
            }
        }
    }

    /// Signed curvature at `t`, 1/m (positive = turning left).
    pub fn curvature(&self, t: f64) -> f64 {
        match self {
            Piece::Line { .. } | Piece::Turn { .. } => 0.0,
            Piece::Arc { radius, sweep, .. } => sweep.signum() / radius,
            Piece::Bezier { .. } => {
                let v = self.d1(t);
                let acc = self.d2(t);
                let n = v.norm();
                if n < 1e-12 {
                    return 0.0;
                }
                (v.x * acc.y - v.y * acc.x) / (n * n * n)
            }
        }
    }

    /// The smoothness cost of eq. 4.8, `integral over t in [0, 1] of |B''(t)|^2 dt`, in
    /// closed form: 0 for a line (and a stop-and-turn, which has no path), `12 (|D0|^2 +
    /// D0.D1 + |D1|^2)` for a Bezier with `D0 = B - 2A + P0`, `D1 = P1 - 2B + A` (B'' is
    /// linear in t), and `R^2 sweep^4` for an arc parametrised by angle.
    pub fn smoothness_cost(&self) -> f64 {
        match self {
            Piece::Line { .. } | Piece::Turn { .. } => 0.0,
            Piece::Bezier { p0, a, b, p1 } => {
                let d0 = b.coords - 2.0 * a.coords + p0.coords;
                let d1 = p1.coords - 2.0 * b.coords + a.coords;
                12.0 * (d0.norm_squared() + d0.dot(&d1) + d1.norm_squared())
            }
            Piece::Arc { radius, sweep, .. } => radius * radius * sweep.powi(4),
        }
    }

    /// Start point.
    pub fn start(&self) -> Point {
        self.point(0.0)
    }

    /// End point.
    pub fn end(&self) -> Point {
        self.point(1.0)
    }

    /// Largest absolute curvature, 1/m (sampled for Bezier pieces, 256 samples plus a
    /// local refinement around the largest; 0 for a stop-and-turn, counted apart).
    pub fn max_abs_curvature(&self) -> f64 {
        match self {
            Piece::Line { .. } | Piece::Turn { .. } => 0.0,
            Piece::Arc { radius, .. } => 1.0 / radius,
            Piece::Bezier { .. } => bezier_max_curvature(self, 256),
        }
    }
}

fn bezier_max_curvature(p: &Piece, n: usize) -> f64 {
    let mut best = 0.0f64;
    let mut best_i = 0;
    for i in 0..=n {
        let k = p.curvature(i as f64 / n as f64).abs();
        if k > best {
            best = k;
            best_i = i;
        }
    }
    // Refine around the sampled maximum (curvature is smooth in t).
    let (mut lo, mut hi) = (
        (best_i.saturating_sub(1)) as f64 / n as f64,
        ((best_i + 1).min(n)) as f64 / n as f64,
    );
    for _ in 0..30 {
        let m1 = lo + (hi - lo) / 3.0;
        let m2 = hi - (hi - lo) / 3.0;
        if p.curvature(m1).abs() < p.curvature(m2).abs() {
            lo = m1;
        } else {
            hi = m2;
        }
    }
    best.max(p.curvature(0.5 * (lo + hi)).abs())
}

/// Gauss-Legendre nodes and weights on [0, 1], 5 points.
const GL5: [(f64, f64); 5] = [
    (0.046_910_077_030_668, 0.118_463_442_528_094_5),
    (0.230_765_344_947_158_5, 0.239_314_335_249_683_2),
    (0.5, 0.284_444_444_444_444_4),
    (0.769_234_655_052_841_5, 0.239_314_335_249_683_2),
    (0.953_089_922_969_332, 0.118_463_442_528_094_5),
];

/// Intervals of the arc-length table of a Bezier piece.
const LUT_STEPS: usize = 32;

/// A piece with its length and, for Bezier pieces, a table of arc length at
/// `t = i / LUT_STEPS`.
#[derive(Clone, Debug, PartialEq)]
struct Placed {
    piece: Piece,
    length: f64,
    lut: Vec<f64>,
}

impl Placed {
    fn new(piece: Piece) -> Self {
        match &piece {
            Piece::Turn { .. } => Self {
                piece,
                length: 0.0,
                lut: Vec::new(),
            },
            Piece::Line { a, b } => {
                let length = (b - a).norm();
                Self {
                    piece,
                    length,
                    lut: Vec::new(),
                }
            }
            Piece::Arc { radius, sweep, .. } => {
                let length = radius * sweep.abs();
                Self {
                    piece,
                    length,
                    lut: Vec::new(),
                }
            }
            Piece::Bezier { .. } => {
                let mut lut = Vec::with_capacity(LUT_STEPS + 1);
                lut.push(0.0);
                let mut acc = 0.0;
                for i in 0..LUT_STEPS {
                    let (t0, h) = (i as f64 / LUT_STEPS as f64, 1.0 / LUT_STEPS as f64);
                    acc += GL5
                        .iter()
                        .map(|&(x, w)| w * piece.d1(t0 + h * x).norm())
                        .sum::<f64>()
                        * h;
                    lut.push(acc);
                }
                Self {
                    piece,
                    length: acc,
                    lut,
                }
            }
        }
    }

    /// Parameter `t` at arc length `s` along the piece.
    fn t_at(&self, s: f64) -> f64 {
        if self.length <= 0.0 {
            return 0.0;
        }
        let s = s.clamp(0.0, self.length);
        match &self.piece {
            Piece::Line { .. } | Piece::Arc { .. } | Piece::Turn { .. } => s / self.length,
            Piece::Bezier { .. } => {
                let i = match self.lut.binary_search_by(|v| v.total_cmp(&s)) {
                    Ok(i) => i.min(LUT_STEPS - 1),
                    Err(i) => i.saturating_sub(1).min(LUT_STEPS - 1),
                };
                let (s0, s1) = (self.lut[i], self.lut[i + 1]);
                let h = 1.0 / LUT_STEPS as f64;
                let mut t = i as f64 * h
                    + if s1 > s0 {
                        (s - s0) / (s1 - s0) * h
                    } else {
                        0.0
                    };
                // Two Newton steps on the local length, integrated from the table node.
                for _ in 0..2 {
                    let t0 = i as f64 * h;
                    let len = s0
                        + GL5
                            .iter()
                            .map(|&(x, w)| w * self.piece.d1(t0 + (t - t0) * x).norm())
                            .sum::<f64>()
                            * (t - t0);
                    let speed = self.piece.d1(t).norm();
                    if speed > 1e-12 {
                        t = (t - (len - s) / speed).clamp(t0, t0 + h);
                    }
                }
                t
            }
        }
    }
}

/// Where a trajectory is at one arc length.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySample {
    /// Arc length from the trajectory's start, metres.
    pub s: f64,
    /// Position, metres.
    pub point: Point,
    /// Heading of the tangent, radians counter-clockwise from +x.
    pub heading: f64,
    /// Signed curvature, 1/m (positive = left).
    pub curvature: f64,
}

/// A smoothed path: pieces joined end to end, parametrised by arc length.
///
/// Serialises as its list of pieces; lengths and arc-length tables are rebuilt.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "Vec<Piece>", into = "Vec<Piece>")]
pub struct Trajectory {
    placed: Vec<Placed>,
    /// Arc length at the start of each piece; one more entry than pieces.
    cum: Vec<f64>,
    /// Stop-and-turn corners: arc length and heading after the turn.
    stops: Vec<(f64, f64)>,
}

impl From<Vec<Piece>> for Trajectory {
    fn from(pieces: Vec<Piece>) -> Self {
        Trajectory::new(pieces)
    }
}

impl From<Trajectory> for Vec<Piece> {
    fn from(t: Trajectory) -> Self {
        t.placed.into_iter().map(|p| p.piece).collect()
    }
}

impl Trajectory {
    /// A trajectory from pieces (each should start where the previous ended).
    pub fn new(pieces: Vec<Piece>) -> Self {
        let placed: Vec<Placed> = pieces.into_iter().map(Placed::new).collect();
        let mut cum = Vec::with_capacity(placed.len() + 1);
        let mut acc = 0.0;
        cum.push(0.0);
        let mut stops = Vec::new();
        for p in &placed {
            if let Piece::Turn {
                heading_from,
                sweep,
                ..
            } = p.piece
            {
                stops.push((acc, wrap_angle(heading_from + sweep)));
            }
            acc += p.length;
            cum.push(acc);
        }
        Self { placed, cum, stops }
    }

    /// A trajectory of straight legs through `points`.
    pub fn polyline(points: &[Point]) -> Self {
        Self::new(
            points
                .windows(2)
                .filter(|w| (w[1] - w[0]).norm() > 1e-12)
                .map(|w| Piece::Line { a: w[0], b: w[1] })
                .collect(),
        )
    }

    /// Total length, metres.
    pub fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// Whether there is no piece.
    pub fn is_empty(&self) -> bool {
        self.placed.is_empty()
    }

    /// The pieces, in order.
    pub fn pieces(&self) -> impl ExactSizeIterator<Item = &Piece> + '_ {
        self.placed.iter().map(|p| &p.piece)
    }

    /// Number of pieces.
    pub fn piece_count(&self) -> usize {
        self.placed.len()
    }

    /// The piece at index `i` with its arc-length range `[s0, s1]`.
    pub fn piece(&self, i: usize) -> Option<(&Piece, f64, f64)> {
        let p = self.placed.get(i)?;
        Some((&p.piece, self.cum[i], self.cum[i + 1]))
    }

    /// Index of the piece holding arc length `s` (clamped to the trajectory).
    pub fn piece_index_at(&self, s: f64) -> usize {
        if self.placed.is_empty() {
            return 0;
        }
        let i = self.cum.partition_point(|&c| c <= s);
        i.saturating_sub(1).min(self.placed.len() - 1)
    }

    /// Start point (the origin for an empty trajectory).
    pub fn start(&self) -> Point {
        self.placed
            .first()
            .map_or(Point::origin(), |p| p.piece.start())
    }

    /// End point (the origin for an empty trajectory).
    pub fn end(&self) -> Point {
        self.placed
            .last()
            .map_or(Point::origin(), |p| p.piece.end())
    }

    /// Position at arc length `s` (clamped): [`Self::sample`]'s point, without the
    /// heading and curvature. The flight model projects onto the reference dozens of
    /// times per step and needs only points.
    pub fn point_at(&self, s: f64) -> Point {
        if self.placed.is_empty() {
            return Point::origin();
        }
        let s = s.clamp(0.0, self.length());
        let k = self.piece_index_at(s);
        let p = &self.placed[k];
        p.piece.point(p.t_at(s - self.cum[k]))
    }

    /// Position, heading and curvature at arc length `s` (clamped).
    pub fn sample(&self, s: f64) -> TrajectorySample {
        if self.placed.is_empty() {
            return TrajectorySample {
                s: 0.0,
                point: Point::origin(),
                heading: 0.0,
                curvature: 0.0,
            };
        }
        let s = s.clamp(0.0, self.length());
        let i = self.piece_index_at(s);
        let p = &self.placed[i];
        let t = p.t_at(s - self.cum[i]);
        let d = p.piece.d1(t);
        let heading = match p.piece {
            Piece::Turn {
                heading_from,
                sweep,
                ..
            } => wrap_angle(heading_from + sweep),
            _ => d.y.atan2(d.x),
        };
        TrajectorySample {
            s,
            point: p.piece.point(t),
            heading,
            curvature: p.piece.curvature(t),
        }
    }

    /// The stop-and-turn corners: arc length and heading to turn to, in order.
    pub fn stops(&self) -> &[(f64, f64)] {
        &self.stops
    }

    /// Number of stop-and-turn corners.
    pub fn stop_count(&self) -> usize {
        self.stops.len()
    }

    /// The points of [`Self::samples`], without headings and curvatures (cheaper).
    pub fn sample_points(&self, s0: f64, s1: f64, step: f64) -> Vec<Point> {
        let (s0, s1) = (s0.max(0.0), s1.min(self.length()));
        if s1 < s0 || step <= 0.0 {
            return Vec::new();
        }
        let n = ((s1 - s0) / step).ceil().max(1.0) as usize;
        (0..=n)
            .map(|i| self.point_at(s0 + (s1 - s0) * i as f64 / n as f64))
            .collect()
    }

    /// Samples every `step` metres from `s0` to `s1` (both included).
    pub fn samples(&self, s0: f64, s1: f64, step: f64) -> Vec<TrajectorySample> {
        let (s0, s1) = (s0.max(0.0), s1.min(self.length()));
        if s1 < s0 || step <= 0.0 {
            return Vec::new();
        }
        let n = ((s1 - s0) / step).ceil().max(1.0) as usize;
        (0..=n)
            .map(|i| self.sample(s0 + (s1 - s0) * i as f64 / n as f64))
            .collect()
    }

    /// The part from arc length `s` to the end, as a new trajectory starting at 0.
    pub fn suffix(&self, s: f64) -> Trajectory {
        if self.placed.is_empty() {
            return self.clone();
        }
        let s = s.clamp(0.0, self.length());
        let i = self.piece_index_at(s);
        let p = &self.placed[i];
        let local = s - self.cum[i];
        let mut pieces = Vec::new();
        if let Some(first) = split_piece(&p.piece, p.t_at(local), p.length - local) {
            pieces.push(first);
        }
        pieces.extend(self.placed[i + 1..].iter().map(|p| p.piece.clone()));
        Trajectory::new(pieces)
    }

    /// The part from the start to arc length `s`.
    pub fn prefix(&self, s: f64) -> Trajectory {
        if self.placed.is_empty() {
            return self.clone();
        }
        let s = s.clamp(0.0, self.length());
        let i = self.piece_index_at(s);
        let p = &self.placed[i];
        let local = s - self.cum[i];
        let mut pieces: Vec<Piece> = self.placed[..i].iter().map(|p| p.piece.clone()).collect();
        if let Some(last) = split_piece_left(&p.piece, p.t_at(local), local) {
            pieces.push(last);
        }
        Trajectory::new(pieces)
    }

    /// The part between arc lengths `s0` and `s1`, as a new trajectory starting at 0.
    pub fn slice(&self, s0: f64, s1: f64) -> Trajectory {
        self.suffix(s0).prefix((s1 - s0).max(0.0))
    }

    /// This trajectory followed by `other`.
    pub fn concat(&self, other: &Trajectory) -> Trajectory {
        Trajectory::new(
            self.pieces()
                .cloned()
                .chain(other.pieces().cloned())
                .collect(),
        )
    }

    /// Largest absolute curvature over all pieces, 1/m.
    pub fn max_curvature(&self) -> f64 {
        self.placed
            .iter()
            .map(|p| p.piece.max_abs_curvature())
            .fold(0.0, f64::max)
    }

    /// Sum of the eq. 4.8 smoothness costs of the pieces.
    pub fn smoothness_cost(&self) -> f64 {
        self.placed.iter().map(|p| p.piece.smoothness_cost()).sum()
    }

    /// The largest heading change over any stretch of `window_m` metres, sampling every
    /// `step_m`: the `max_turn_rad` that reports check (CONVENTIONS.md, one cell length).
    pub fn max_heading_change(&self, window_m: f64, step_m: f64) -> f64 {
        let samples = self.samples(0.0, self.length(), step_m);
        if samples.len() < 2 {
            return 0.0;
        }
        // Unwrapped cumulative heading, then a sliding window of max - min.
        let mut unwrapped = Vec::with_capacity(samples.len());
        let mut acc = samples[0].heading;
        unwrapped.push(acc);
        for w in samples.windows(2) {
            acc += wrap_angle(w[1].heading - w[0].heading);
            unwrapped.push(acc);
        }
        let mut best = 0.0f64;
        let mut j = 0;
        for i in 0..samples.len() {
            while samples[i].s - samples[j].s > window_m + 1e-9 {
                j += 1;
            }
            let (lo, hi) = unwrapped[j..=i]
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                    (lo.min(v), hi.max(v))
                });
            best = best.max(hi - lo);
        }
        best
    }
}

/// The part of `piece` from parameter `t` to its end (`remaining` metres long), or
/// `None` when nothing is left.
fn split_piece(piece: &Piece, t: f64, remaining: f64) -> Option<Piece> {
    if remaining <= 1e-9 {
        return None;
    }
    Some(match piece {
        Piece::Turn { .. } => piece.clone(),
        Piece::Line { b, .. } => Piece::Line {
            a: piece.point(t),
            b: *b,
        },
        Piece::Arc {
            center,
            radius,
            start_angle,
            sweep,
        } => Piece::Arc {
            center: *center,
            radius: *radius,
            start_angle: start_angle + sweep * t,
            sweep: sweep * (1.0 - t),
        },
        Piece::Bezier { p0, a, b, p1 } => {
            // De Casteljau: the right half at t.
            let lerp = |u: &Point, v: &Point| u + (v - u) * t;
            let (ab, bc, cd) = (lerp(p0, a), lerp(a, b), lerp(b, p1));
            let (abc, bcd) = (lerp(&ab, &bc), lerp(&bc, &cd));
            let m = lerp(&abc, &bcd);
            Piece::Bezier {
                p0: m,
                a: bcd,
                b: cd,
                p1: *p1,
            }
        }
    })
}

/// The part of `piece` from its start to parameter `t` (`kept` metres long), or `None`
/// when nothing is kept.
fn split_piece_left(piece: &Piece, t: f64, kept: f64) -> Option<Piece> {
    if kept <= 1e-9 {
        return None;
    }
    Some(match piece {
        Piece::Turn { .. } => piece.clone(),
        Piece::Line { a, .. } => Piece::Line {
            a: *a,
            b: piece.point(t),
        },
        Piece::Arc {
            center,
            radius,
            start_angle,
            sweep,
        } => Piece::Arc {
            center: *center,
            radius: *radius,
            start_angle: *start_angle,
            sweep: sweep * t,
        },
        Piece::Bezier { p0, a, b, p1 } => {
            let lerp = |u: &Point, v: &Point| u + (v - u) * t;
            let (ab, bc, cd) = (lerp(p0, a), lerp(a, b), lerp(b, p1));
            let (abc, bcd) = (lerp(&ab, &bc), lerp(&bc, &cd));
            Piece::Bezier {
                p0: *p0,
                a: ab,
                b: abc,
                p1: lerp(&abc, &bcd),
            }
        }
    })
}

/// An angle wrapped into `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a <= -PI {
        a += 2.0 * PI;
    } else if a > PI {
        a -= 2.0 * PI;
    }
    a
}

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
