//! A flyable path: straight lines, circular arcs, cubic Bezier corners (eq. 4.7) and
//! turns in place, placed end to end with arc length, as the smoother builds it and
//! the flight model flies it.
//!
//! It lives apart from the smoother (`idstar::smoothing`) because everything that
//! flies or checks a path reads it: the flight model, the collision check, the agent.

use field_model::geometry::{Point, Vector};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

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

/// The largest curvature of a Bezier piece: sampled at `n + 1` points, then refined
/// around the largest sample.
pub(crate) fn bezier_max_curvature(p: &Piece, n: usize) -> f64 {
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
        self.sample_arcs(s0, s1, step)
            .map(|s| self.point_at(s))
            .collect()
    }

    /// Samples every `step` metres from `s0` to `s1` (both included).
    pub fn samples(&self, s0: f64, s1: f64, step: f64) -> Vec<TrajectorySample> {
        self.sample_arcs(s0, s1, step)
            .map(|s| self.sample(s))
            .collect()
    }

    /// Evenly spaced arc lengths at most `step` apart from `s0` to `s1` (both
    /// included, clamped to the trajectory); none for an empty range or step.
    fn sample_arcs(&self, s0: f64, s1: f64, step: f64) -> impl Iterator<Item = f64> {
        let (s0, s1) = (s0.max(0.0), s1.min(self.length()));
        let n = if s1 < s0 || step <= 0.0 {
            None
        } else {
            Some(((s1 - s0) / step).ceil().max(1.0) as usize)
        };
        n.into_iter()
            .flat_map(move |n| (0..=n).map(move |i| s0 + (s1 - s0) * i as f64 / n as f64))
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
