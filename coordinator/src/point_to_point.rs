//! Point-to-point planning with the EGA: the paper's experiment (section 5).
//!
//! A chromosome is the sequence of interior waypoints of a route from S to D
//! ([`Waypoints`]). It is decoded into the flown polyline by replacing every corner the
//! turn limit forbids with a circular fillet of radius `1.04 R_min`, written as chords
//! turning at most `max_turn_rad` each (so every heading change of the decoded route is
//! within the limit). The decoded route is feasible when every segment keeps the
//! safety margin from G's obstacle squares (`segment_is_clear`, the rule the any-angle
//! reference is built with) and every fillet fits on its legs; infeasible chromosomes
//! are penalised by their violations and never returned.
//!
//! Departure from the paper, in one line: segments are checked by exact clearance on G
//! rather than by line of sight on the dilated G', which is the same constraint without
//! the dilation's cell-sized rounding (that rounding would push routes wider than the
//! reference they are measured against).
//!
//! Segments are checked with a [`ClearanceMap`] of G built once per problem (the same
//! verdicts as `segment_is_clear`, read mostly from a bit map of cells nothing can
//! break the margin in).
//!
//! The run stops early once the best route is as short as the any-angle reference
//! ([`GeneticProblem::quality_bound`]): the bound is the fitness of a route of the
//! reference's length, less its arc tolerance, with the least energy that length
//! allows and no exposure. Departure, in one line: the reference is taken as the
//! shortest route, which it is up to that tolerance where its search runs the full
//! tangent graph (up to `GLOBAL_CORNER_LIMIT` obstacle corners) and only nearly
//! elsewhere; there, a run that matches the reference stops with it.
//!
//! Operators: random walks on G' from S to D, loop-erased and string-pulled (3.4.1);
//! compatibility of waypoints `p_i`, `q_j` is their closeness (eq. 3.7); a waypoint's
//! effectiveness is its local detour or the blocked segments beside it (3.4.5);
//! targeted mutations straighten a waypoint toward its neighbours' chord, push it off
//! an obstacle, delete it or split a leg.

use crate::ega::fitness::{self, FuzzyFitness, LowerBounds, RouteMeasures};
use crate::ega::population::RandomWalker;
use crate::ega::{
    self, CrossoverSite, EgaParams, Evaluation, GenerationStats, GeneticProblem, MutationMode,
};
use crate::fuzzy::Membership;
use crate::route::{Route, exposure_integral};
use crate::turn::TurnLimit;
use field_model::energy::EnergyModel;
use field_model::geometry::angle_between;
use field_model::search::{ARC_STEP_RAD, ClearanceMap, any_angle_path_on};
use field_model::{Grid, Point, Vector};
use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A point-to-point chromosome: the waypoints between S and D.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Waypoints {
    /// Interior waypoints, metres.
    pub points: Vec<Point>,
}

/// Point-to-point parameters. Defaults in brackets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PointToPointParams {
    /// Clearance every segment keeps from G's obstacles, metres \[1000\].
    pub safety_margin_m: f64,
    /// Seed the population with the any-angle path as well as random walks \[true\].
    pub seed_with_any_angle: bool,
    /// Goal bias of the random walks (0 = unbiased) \[2\].
    pub walk_bias: f64,
    /// Fillet radius as a multiple of `R_min` \[1.04\].
    pub fillet_factor: f64,
}

impl Default for PointToPointParams {
    fn default() -> Self {
        Self {
            safety_margin_m: 1000.0,
            seed_with_any_angle: true,
            walk_bias: 2.0,
            fillet_factor: 1.04,
        }
    }
}

/// What a point-to-point call needs besides its parameters.
#[derive(Clone, Copy, Debug)]
pub struct PointToPointSetup<'a> {
    /// G, the known occupancy clearance is measured against.
    pub g: &'a Grid,
    /// G', where random walks run.
    pub gp: &'a Grid,
    /// S, metres.
    pub start: Point,
    /// D, metres.
    pub goal: Point,
    /// Energy model.
    pub energy: &'a EnergyModel,
    /// Turn limit.
    pub turn: TurnLimit,
    /// Fitness weights.
    pub fitness: &'a FuzzyFitness,
    /// Per-cell uncertainty in `[0, 1]` for eq. 3.6.
    pub uncertainty: Option<&'a [f32]>,
}

/// The point-to-point problem.
pub struct PointToPointProblem<'a> {
    setup: PointToPointSetup<'a>,
    params: PointToPointParams,
    bounds: LowerBounds,
    /// The margin rule on G, for every segment check.
    clearance: ClearanceMap<'a>,
    /// Random walks on G' toward D; `None` when D is outside G'.
    walker: Option<RandomWalker>,
    /// Upper bound on the fitness of any feasible route, once a reference is known.
    quality_bound: Option<f64>,
}

/// Samples of a control polygon for [`GeneticProblem::distance`].
const DISTANCE_SAMPLES: usize = 15;

/// A decoded route and what is wrong with it.
struct Decoded {
    points: Vec<Point>,
    blocked: usize,
    misfit: f64,
    /// Index into `points` of the end of the longest clear prefix.
    clear_prefix_end: usize,
}

impl<'a> PointToPointProblem<'a> {
    /// The problem for `setup`.
    pub fn new(setup: PointToPointSetup<'a>, params: &PointToPointParams) -> Self {
        let l = (setup.goal - setup.start).norm().max(1e-9);
        let walker = setup
            .gp
            .cell_at(setup.goal)
            .map(|d| RandomWalker::new(setup.gp, d, params.walk_bias));
        Self {
            setup,
            params: params.clone(),
            bounds: LowerBounds {
                length_m: l,
                energy_j: l * setup.energy.cruise_j_per_m * setup.energy.min_wind_factor(),
            },
            clearance: ClearanceMap::new(setup.g, params.safety_margin_m),
            walker,
            quality_bound: None,
        }
    }

    /// Bounds the fitness by a shortest route length: no feasible route is taken to
    /// be shorter than `length_m / (1 + tolerance)`, `tolerance` being the factor by
    /// which the any-angle reference's arcs may exceed true arcs. From then on the run
    /// stops when its best route reaches that bound (module docs).
    pub fn bound_by_shortest_length(&mut self, length_m: f64) {
        // Arc pieces of at most ARC_STEP_RAD circumscribe the disc: tan(d/2) / (d/2).
        let half = 0.5 * ARC_STEP_RAD;
        let tolerance = half.tan() / half - 1.0;
        let l = (length_m / (1.0 + tolerance)).max(self.bounds.length_m);
        if !l.is_finite() {
            return;
        }
        let e = self.setup.energy;
        let best = RouteMeasures {
            length_m: l,
            // Legs at the most favourable heading, no turns, no climbs.
            energy_j: l * e.cruise_j_per_m * e.min_wind_factor(),
            covered_fraction: 1.0,
            interest_fraction: None,
            exposure: 0.0,
            violation: 0.0,
        };
        self.quality_bound = Some(self.setup.fitness.adjusted(&best, &self.bounds));
    }

    /// Points at fractions `k / 16` (`k = 1..=15`) of the control polygon's length.
    fn distance_samples(&self, c: &Waypoints) -> [Point; DISTANCE_SAMPLES] {
        let p = self.control(c);
        let total: f64 = p.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let sample = |f: f64| -> Point {
            let mut target = f * total;
            for w in p.windows(2) {
                let l = (w[1] - w[0]).norm();
                if target <= l && l > 0.0 {
                    return w[0] + (w[1] - w[0]) * (target / l);
                }
                target -= l;
            }
            p[p.len() - 1]
        };
        std::array::from_fn(|i| sample((i + 1) as f64 / 16.0))
    }

    /// The distance of two chromosomes from their samples.
    fn sampled_distance(
        &self,
        a: &[Point; DISTANCE_SAMPLES],
        b: &[Point; DISTANCE_SAMPLES],
    ) -> f64 {
        let mut sum = 0.0;
        for (pa, pb) in a.iter().zip(b) {
            sum += (pa - pb).norm();
        }
        (sum / DISTANCE_SAMPLES as f64 / (0.25 * self.bounds.length_m)).min(1.0)
    }

    fn control(&self, c: &Waypoints) -> Vec<Point> {
        let mut v = Vec::with_capacity(c.points.len() + 2);
        v.push(self.setup.start);
        v.extend_from_slice(&c.points);
        v.push(self.setup.goal);
        v
    }

    /// The flown polyline of a chromosome (fillets at forbidden corners).
    pub fn decode(&self, c: &Waypoints) -> Vec<Point> {
        self.decode_full(c).points
    }

    fn decode_full(&self, c: &Waypoints) -> Decoded {
        let ctrl = self.control(c);
        let turn = self.setup.turn;
        let r = turn.min_radius_m() * self.params.fillet_factor;
        let mut out: Vec<Point> = vec![ctrl[0]];
        let mut misfit = 0.0;
        let n = ctrl.len();
        // Tangent length used at each vertex (0 = corner kept).
        let tangent = turn.tangent_needs(&ctrl, r);
        for i in 1..n {
            let leg = (ctrl[i] - ctrl[i - 1]).norm();
            let need = tangent[i - 1] + tangent[i];
            if need > leg {
                misfit += if need.is_finite() {
                    (need - leg) / turn.cell_size_m
                } else {
                    10.0
                };
            }
        }
        for i in 1..n - 1 {
            let v = ctrl[i];
            let (a, b) = (ctrl[i - 1], ctrl[i + 1]);
            // Only corners sharper than the limit are replaced; gentler ones whose
            // fillets fit are flown as they are.
            if tangent[i] == 0.0
                || !tangent[i].is_finite()
                || angle_between(v - a, b - v) <= turn.max_turn_rad + 1e-9
            {
                out.push(v);
                continue;
            }
            let (u_in, u_out) = ((v - a).normalize(), (b - v).normalize());
            let t = tangent[i].min((v - a).norm()).min((b - v).norm());
            let p0 = v - u_in * t;
            let phi = angle_between(u_in, u_out);
            let steps = ((phi / turn.max_turn_rad) - 1e-9).ceil().max(1.0) as usize;
            // Arc from p0 (heading u_in) turning by phi in `steps` chords.
            let cross = u_in.x * u_out.y - u_in.y * u_out.x;
            let sign = if cross >= 0.0 { 1.0 } else { -1.0 };
            let rr = t / (phi / 2.0).tan().max(1e-12);
            let normal = Vector::new(-u_in.y, u_in.x) * sign;
            let centre = p0 + normal * rr;
            out.push(p0);
            for k in 1..steps {
                let ang = phi * k as f64 / steps as f64 * sign;
                let rel = p0 - centre;
                let (cs, sn) = (ang.cos(), ang.sin());
                out.push(centre + Vector::new(rel.x * cs - rel.y * sn, rel.x * sn + rel.y * cs));
            }
            out.push(v + u_out * t);
        }
        out.push(ctrl[n - 1]);
        let mut blocked = 0;
        let mut clear_prefix_end = out.len() - 1;
        for k in 1..out.len() {
            if !self.clear(out[k - 1], out[k]) {
                if blocked == 0 {
                    clear_prefix_end = k - 1;
                }
                blocked += 1;
            }
        }
        Decoded {
            points: out,
            blocked,
            misfit,
            clear_prefix_end,
        }
    }

    /// The any-angle shortest path with the same clearance (the reference), if any.
    pub fn reference(&self) -> Option<Vec<Point>> {
        any_angle_path_on(&self.clearance, self.setup.start, self.setup.goal).map(|p| p.points)
    }

    /// `segment_is_clear` on G with the margin.
    fn clear(&self, a: Point, b: Point) -> bool {
        self.clearance.segment_clear(a, b)
    }

    /// String-pulls a polyline (start and goal kept) by the clearance rule: first
    /// along it, from each kept point on to a point where sight ends (the next point
    /// is hidden), found by galloping and bisection, so a leg of `n` points costs
    /// `O(log n)` checks; then from each kept point to the farthest kept point in
    /// clear sight.
    fn pull(&self, pts: &[Point]) -> Vec<Point> {
        if pts.len() <= 2 {
            return pts.to_vec();
        }
        let last = pts.len() - 1;
        let mut kept = vec![pts[0]];
        let mut anchor = 0;
        while anchor < last {
            let seen = |j: usize| self.clear(pts[anchor], pts[j]);
            // Gallop: the farthest of anchor + 1, + 2, + 4, ... in sight, and the first
            // hidden one after it.
            let (mut lo, mut hi) = (anchor + 1, None);
            let mut step = 1;
            while lo < last {
                let j = (anchor + 2 * step).min(last);
                if seen(j) {
                    lo = j;
                    step *= 2;
                } else {
                    hi = Some(j);
                    break;
                }
            }
            // Bisect between them: `lo` in sight (or the next point), `hi` hidden.
            if let Some(mut hi) = hi {
                while hi - lo > 1 {
                    let mid = lo + (hi - lo) / 2;
                    if seen(mid) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
            }
            kept.push(pts[lo]);
            anchor = lo;
        }
        self.pull_farthest(&kept)
    }

    /// From each kept point, on to the farthest point of `pts` in clear sight.
    fn pull_farthest(&self, pts: &[Point]) -> Vec<Point> {
        if pts.len() <= 2 {
            return pts.to_vec();
        }
        let mut out = vec![pts[0]];
        let mut i = 0;
        while i < pts.len() - 1 {
            let mut j = i + 1;
            for k in (i + 2..pts.len()).rev() {
                if self.clear(pts[i], pts[k]) {
                    j = k;
                    break;
                }
            }
            out.push(pts[j]);
            i = j;
        }
        out
    }

    fn in_field(&self, p: Point) -> bool {
        let (w, h) = self.setup.g.extent_m();
        p.x.is_finite() && p.y.is_finite() && p.x >= 0.0 && p.y >= 0.0 && p.x <= w && p.y <= h
    }

    fn clamp_in(&self, p: Point) -> Point {
        let (w, h) = self.setup.g.extent_m();
        let e = 1e-6 * self.setup.g.cell_size();
        Point::new(p.x.clamp(e, w - e), p.y.clamp(e, h - e))
    }
}

impl GeneticProblem for PointToPointProblem<'_> {
    type Chromosome = Waypoints;

    fn random_walk(&self, rng: &mut ChaCha8Rng) -> Option<Waypoints> {
        let gp = self.setup.gp;
        let s = gp.cell_at(self.setup.start)?;
        let max_steps = 50 * (gp.width() as usize + gp.height() as usize);
        let cells = self.walker.as_ref()?.walk(s, max_steps, rng)?;
        let mut pts: Vec<Point> = Vec::with_capacity(cells.len() + 2);
        pts.push(self.setup.start);
        pts.extend(
            cells[1..cells.len().saturating_sub(1)]
                .iter()
                .map(|c| gp.cell_center(*c)),
        );
        pts.push(self.setup.goal);
        // Thin the walk to every few cells before pulling, to keep the pull cheap.
        let stride = 3;
        let mut thin: Vec<Point> = pts.iter().step_by(stride).copied().collect();
        if thin.last() != pts.last() {
            thin.push(self.setup.goal);
        }
        let pulled = self.pull(&thin);
        Some(Waypoints {
            points: pulled[1..pulled.len() - 1].to_vec(),
        })
    }

    fn evaluate(&self, c: &Waypoints) -> Evaluation {
        let d = self.decode_full(c);
        let mut m = RouteMeasures {
            covered_fraction: 1.0,
            ..Default::default()
        };
        let mut exposure = 0.0;
        for w in d.points.windows(2) {
            m.length_m += (w[1] - w[0]).norm();
            exposure += exposure_integral(self.setup.g, self.setup.uncertainty, w[0], w[1]);
        }
        m.energy_j = self.setup.energy.path_j(&d.points, None);
        m.exposure = fitness::exposure(exposure, &self.bounds);
        m.violation = d.blocked as f64 * 0.1 + d.misfit * 0.05;
        let feasible = d.blocked == 0 && d.misfit == 0.0;
        let dtt = if feasible {
            0.0
        } else {
            (self.setup.goal - d.points[d.clear_prefix_end]).norm()
        };
        Evaluation {
            fitness: self.setup.fitness.adjusted(&m, &self.bounds),
            feasible,
            length_m: m.length_m,
            distance_to_target_m: dtt,
        }
    }

    fn distance(&self, a: &Waypoints, b: &Waypoints) -> f64 {
        // Mean distance between the two control polygons sampled at 15 fractions of
        // their length, over a quarter of the straight-line distance.
        self.sampled_distance(&self.distance_samples(a), &self.distance_samples(b))
    }

    fn pairwise_distances(&self, chromosomes: &[&Waypoints]) -> Vec<f64> {
        let samples: Vec<_> = chromosomes
            .iter()
            .map(|c| self.distance_samples(c))
            .collect();
        let n = samples.len();
        let mut out = Vec::with_capacity(n * n.saturating_sub(1) / 2);
        for i in 0..n {
            for j in i + 1..n {
                out.push(self.sampled_distance(&samples[i], &samples[j]));
            }
        }
        out
    }

    fn quality_bound(&self) -> Option<f64> {
        self.quality_bound
    }

    fn crossover_sites(&self, p: &Waypoints, q: &Waypoints) -> Vec<CrossoverSite> {
        let cell = self.setup.g.cell_size();
        let mu = Membership::shoulder_left(cell, 10.0 * cell);
        let mut v = Vec::with_capacity(p.points.len() * q.points.len());
        for (i, a) in p.points.iter().enumerate() {
            for (j, b) in q.points.iter().enumerate() {
                v.push(CrossoverSite {
                    i,
                    j,
                    compatibility: mu.degree((a - b).norm()),
                });
            }
        }
        v
    }

    fn random_site(
        &self,
        p: &Waypoints,
        q: &Waypoints,
        rng: &mut ChaCha8Rng,
    ) -> Option<CrossoverSite> {
        if p.points.is_empty() || q.points.is_empty() {
            return None;
        }
        Some(CrossoverSite {
            i: rng.random_range(0..p.points.len()),
            j: rng.random_range(0..q.points.len()),
            compatibility: 0.0,
        })
    }

    fn crossover(&self, p: &Waypoints, q: &Waypoints, s: CrossoverSite) -> (Waypoints, Waypoints) {
        let c1 = p.points[..=s.i]
            .iter()
            .chain(&q.points[s.j + 1..])
            .copied()
            .collect();
        let c2 = q.points[..=s.j]
            .iter()
            .chain(&p.points[s.i + 1..])
            .copied()
            .collect();
        (Waypoints { points: c1 }, Waypoints { points: c2 })
    }

    fn gene_effectiveness(&self, c: &Waypoints) -> Vec<f64> {
        let ctrl = self.control(c);
        let mu = Membership::shoulder_right(0.0, 0.02);
        (1..ctrl.len() - 1)
            .map(|i| {
                let (a, v, b) = (ctrl[i - 1], ctrl[i], ctrl[i + 1]);
                if !self.clear(a, v) || !self.clear(v, b) {
                    return 1.0;
                }
                let chord = (b - a).norm().max(1e-9);
                let detour = ((v - a).norm() + (b - v).norm()) / chord - 1.0;
                mu.degree(detour)
            })
            .collect()
    }

    fn mutate_gene(
        &self,
        c: &Waypoints,
        k: usize,
        mode: MutationMode,
        rng: &mut ChaCha8Rng,
    ) -> Waypoints {
        let mut pts = c.points.clone();
        let cell = self.setup.g.cell_size();
        let op = rng.random_range(0..10u32);
        let gauss = |rng: &mut ChaCha8Rng, sigma: f64| {
            // Sum of uniforms: cheap, deterministic, roughly normal.
            let u: f64 = (0..4).map(|_| rng.random_range(-1.0..1.0)).sum::<f64>() * 0.866;
            u * sigma
        };
        if pts.is_empty() {
            // Insert a waypoint near the straight line.
            let m = self.setup.start
                + (self.setup.goal - self.setup.start) * rng.random_range(0.2..0.8);
            let p = self.clamp_in(Point::new(
                m.x + gauss(rng, 5.0 * cell),
                m.y + gauss(rng, 5.0 * cell),
            ));
            return Waypoints { points: vec![p] };
        }
        let k = k.min(pts.len() - 1);
        let ctrl = self.control(c);
        let (a, v, b) = (ctrl[k], ctrl[k + 1], ctrl[k + 2]);
        match mode {
            MutationMode::Uniform => {
                if op < 6 {
                    pts[k] = self.clamp_in(Point::new(
                        v.x + gauss(rng, 3.0 * cell),
                        v.y + gauss(rng, 3.0 * cell),
                    ));
                } else if op < 8 {
                    pts.remove(k);
                } else {
                    let m = a + (v - a) * 0.5;
                    pts.insert(
                        k,
                        self.clamp_in(Point::new(
                            m.x + gauss(rng, 3.0 * cell),
                            m.y + gauss(rng, 3.0 * cell),
                        )),
                    );
                }
            }
            MutationMode::Targeted => {
                let blocked = !self.clear(a, v) || !self.clear(v, b);
                if blocked && op < 6 {
                    // Push off the obstacle: away from the chord, outward.
                    let chord_mid = a + (b - a) * 0.5;
                    let out = v - chord_mid;
                    let dir = if out.norm() > 1e-9 {
                        out.normalize()
                    } else {
                        Vector::new(-(b - a).y, (b - a).x).normalize()
                    };
                    let step = rng.random_range(0.2..2.0) * cell;
                    pts[k] = self.clamp_in(v + dir * step);
                } else if op < 5 {
                    // Straighten toward the chord of the neighbours.
                    let t =
                        ((v - a).dot(&(b - a)) / (b - a).norm_squared().max(1e-12)).clamp(0.0, 1.0);
                    let foot = a + (b - a) * t;
                    let f = rng.random_range(0.05..0.6);
                    pts[k] = self.clamp_in(v + (foot - v) * f);
                } else if op < 7 {
                    pts[k] =
                        self.clamp_in(Point::new(v.x + gauss(rng, cell), v.y + gauss(rng, cell)));
                } else if op < 9 {
                    if self.clear(a, b) {
                        pts.remove(k);
                    } else {
                        pts[k] = self.clamp_in(Point::new(
                            v.x + gauss(rng, 0.5 * cell),
                            v.y + gauss(rng, 0.5 * cell),
                        ));
                    }
                } else {
                    // Split the longer leg beside the waypoint.
                    let (p, q, at) = if (v - a).norm() > (b - v).norm() {
                        (a, v, k)
                    } else {
                        (v, b, k + 1)
                    };
                    let m = p + (q - p) * 0.5;
                    pts.insert(
                        at,
                        self.clamp_in(Point::new(
                            m.x + gauss(rng, 0.3 * cell),
                            m.y + gauss(rng, 0.3 * cell),
                        )),
                    );
                }
            }
        }
        Waypoints { points: pts }
    }

    fn is_valid(&self, c: &Waypoints) -> bool {
        c.points.iter().all(|p| self.in_field(*p))
    }
}

/// A point-to-point plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointToPointPlan {
    /// The flown route, S to D.
    pub route: Route,
    /// The best chromosome.
    pub chromosome: Waypoints,
    /// Length of the any-angle shortest path with the same clearance, if one exists.
    pub reference_length_m: Option<f64>,
    /// Smallest clearance of the route from G's obstacles, metres (capped at 10 x margin).
    pub min_clearance_m: f64,
    /// Per-generation statistics (best fitness, distance to target...).
    pub history: Vec<GenerationStats>,
    /// Best feasible length among the random walks alone, if any was feasible.
    pub random_walk_best_length_m: Option<f64>,
    /// Whether the random-walk population held a feasible route at all.
    pub random_walk_feasible: bool,
    /// Length of the decoded seed from the any-angle path, if seeded.
    pub seed_length_m: Option<f64>,
}

/// Plans S -> D with the EGA. `None` when no feasible route was found (never an
/// infeasible one). The run stops at the any-angle reference's quality bound (module
/// docs), at eq. 3.9 or at MaxGen: [`plan_point_to_point_with`] and
/// [`StopRule::AtReference`].
pub fn plan_point_to_point(
    setup: PointToPointSetup<'_>,
    params: &PointToPointParams,
    ega_params: &EgaParams,
    seed: u64,
    warm_start: Option<Waypoints>,
    on_generation: impl FnMut(&GenerationStats),
) -> Option<PointToPointPlan> {
    plan_point_to_point_with(
        setup,
        params,
        ega_params,
        seed,
        warm_start,
        StopRule::AtReference,
        on_generation,
    )
}

/// What may stop a point-to-point run besides MaxGen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopRule {
    /// eq. 3.9, or the best route reaching the any-angle reference's quality bound
    /// (what the fleet plans with).
    AtReference,
    /// eq. 3.9 alone, as the paper's Algorithm 1 has it. With
    /// `seed_with_any_angle = false` no any-angle path is searched at all, and
    /// [`PointToPointPlan::reference_length_m`] is `None`.
    Convergence,
}

/// [`plan_point_to_point`] with the stop rule chosen.
pub fn plan_point_to_point_with(
    setup: PointToPointSetup<'_>,
    params: &PointToPointParams,
    ega_params: &EgaParams,
    seed: u64,
    warm_start: Option<Waypoints>,
    stop: StopRule,
    on_generation: impl FnMut(&GenerationStats),
) -> Option<PointToPointPlan> {
    let mut problem = PointToPointProblem::new(setup, params);
    let reference = if stop == StopRule::AtReference || params.seed_with_any_angle {
        problem.reference()
    } else {
        None
    };
    if stop == StopRule::AtReference
        && let Some(r) = &reference
    {
        problem.bound_by_shortest_length(field_model::geometry::polyline_length(r));
    }
    let mut seeds: Vec<Waypoints> = warm_start.into_iter().collect();
    let mut seed_length_m = None;
    if params.seed_with_any_angle
        && let Some(r) = &reference
    {
        let w = Waypoints {
            points: r[1..r.len() - 1].to_vec(),
        };
        seed_length_m = Some(problem.evaluate(&w).length_m);
        seeds.push(w);
    }
    let run = ega::run(&problem, ega_params, seed, seeds, on_generation)?;
    if !run.evaluation.feasible {
        return None;
    }
    let points = problem.decode(&run.best);
    let m = params.safety_margin_m;
    let min_clearance_m = field_model::geometry::polyline_clearance(
        setup.g,
        &points,
        10.0 * m.max(setup.g.cell_size()),
    );
    Some(PointToPointPlan {
        route: Route::from_points(points, setup.energy, &setup.turn),
        chromosome: run.best,
        reference_length_m: reference
            .as_ref()
            .map(|r| field_model::geometry::polyline_length(r)),
        min_clearance_m,
        history: run.history,
        random_walk_best_length_m: run
            .random_walk_best
            .filter(|e| e.feasible)
            .map(|e| e.length_m),
        random_walk_feasible: run.random_walk_best.is_some_and(|e| e.feasible),
        seed_length_m,
    })
}
