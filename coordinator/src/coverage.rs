//! Coverage planning of one region with the EGA (DESIGN 3.3, coverage mode).
//!
//! The region is cut into swaths ([`crate::swath`]); a chromosome is an order of the
//! swaths plus a direction bit each ([`CoverageChromosome`]); transitions between swath
//! ends are obstacle-free shortest paths on G' ([`crate::transitions`]), computed on
//! first use and cached per pair of swath ends. A transition's cost includes the turns
//! into and out of it (heading is fixed by the swaths it joins), so the route's
//! length, energy and sharp corners are sums over genes and a chromosome is evaluated
//! in O(genes).
//!
//! The paper's operators, made precise for this chromosome:
//! - random walk (3.4.1): from the UAV's position, repeatedly to one of the three
//!   nearest unflown swaths, entered at its nearer end;
//! - `mu_compatibility(p[g_i], q[g_i])` (eq. 3.7): how close the exit points of the two
//!   parents' i-th genes are (1 within one swath width, 0 beyond four); the children
//!   are order crossovers cut after gene i;
//! - `mu_effectiveness(g_k)` (3.4.5): how costly the transition into gene k is
//!   (0 up to 1.5 swath widths, 1 from 6) or 0.9 if it makes a sharp corner; targeted
//!   mutation reconnects gene k's predecessor to a near swath end (2-opt), relocates
//!   the gene next to its nearest neighbour, or flips its direction.
//!
//! Sharp corners (a U-turn narrower than `2 R_min`, a reversal at a short extra swath)
//! are penalised, not forbidden, so the GA trades them for skip patterns where the
//! spacing is too narrow. The best route is then made legal by
//! [`crate::turn::repair_turns`] (redundant excursions cut out, corners replaced by
//! Dubins arcs or a lattice detour) without uncovering a cell; what it cannot repair is
//! counted in [`crate::route::Route::sharp_corners`].

use crate::ega::fitness;
use crate::ega::fitness::{FuzzyFitness, LowerBounds, RouteMeasures};
use crate::ega::{
    self, CrossoverSite, EgaParams, EgaRun, Evaluation, GenerationStats, GeneticProblem,
    MutationMode,
};
use crate::fuzzy::Membership;
use crate::region::{RegionMask, for_each_capsule_cell, mark_capsule};
use crate::route::{Route, exposure_integral};
use crate::swath::{Swath, SwathPlan, decompose};
use crate::transitions::Connector;
use crate::turn::{CoverageKeeper, TurnLimit, repair_turns};
use field_model::energy::EnergyModel;
use field_model::geometry::angle_between;
use field_model::{Cell, Grid, Point, Vector};
use rand::RngExt;
use rand::rngs::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::sync::Arc;

/// A coverage chromosome: swaths in flight order, each with its direction
/// (`true` = flown from `b` to `a`), and the swaths left out because the rest of the
/// route sees their cells.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CoverageChromosome {
    /// `(swath index, reversed)` in flight order; a permutation of the swaths.
    pub genes: Vec<(u32, bool)>,
    /// Per swath index, whether the route skips it (flies from the swath before it
    /// straight to the one after). Empty: none skipped.
    #[serde(default)]
    pub skipped: Vec<bool>,
}

impl CoverageChromosome {
    /// The order `genes` with no swath skipped.
    pub fn ordered(genes: Vec<(u32, bool)>) -> Self {
        Self {
            genes,
            skipped: Vec::new(),
        }
    }

    /// Whether swath `s` is skipped.
    pub fn skips(&self, s: u32) -> bool {
        self.skipped.get(s as usize).copied().unwrap_or(false)
    }

    /// How many swaths are skipped.
    pub fn skipped_count(&self) -> usize {
        self.skipped.iter().filter(|&&k| k).count()
    }

    /// The genes flown, in order.
    pub fn flown(&self) -> impl Iterator<Item = (u32, bool)> + '_ {
        self.genes.iter().copied().filter(|g| !self.skips(g.0))
    }

    fn toggle(&mut self, s: u32, n: usize) {
        if self.skipped.len() != n {
            self.skipped = vec![false; n];
        }
        if let Some(k) = self.skipped.get_mut(s as usize) {
            *k = !*k;
        }
        if !self.skipped.iter().any(|&k| k) {
            self.skipped.clear();
        }
    }
}

/// Coverage parameters. Defaults in brackets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CoverageParams {
    /// Sensor footprint width = swath spacing, metres \[4\].
    pub swath_width_m: f64,
    /// Sweep angles to try, radians (empty = every 15 degrees); the region's
    /// minimum-width direction is always tried too \[empty\].
    pub candidate_angles: Vec<f64>,
    /// Fitness penalty per sharp corner \[0.01\].
    pub sharp_corner_penalty: f64,
    /// Near swath ends kept per end for targeted mutation \[6\].
    pub neighbour_count: usize,
    /// Nearest unflown swaths a random walk chooses among \[3\].
    pub walk_choices: usize,
    /// Blocked transitions longer than this many swath widths are estimated (straight
    /// distance times `far_detour_factor`) instead of searched with A* while the GA
    /// runs; the final route always uses searched paths \[8\].
    pub exact_transition_widths: f64,
    /// Detour factor of estimated transitions \[1.3\].
    pub far_detour_factor: f64,
    /// Put the boustrophedon order into the initial population \[false\]; `false`
    /// leaves it to the random walks (and any warm start), the EGA unhelped.
    pub seed_boustrophedon: bool,
    /// Let mutation skip a swath (no longer than the searched transitions) whose cells
    /// the rest of the route may see; the area and interest terms then judge the
    /// skip \[false\]. Off in the fleet's planner for now: a skip the flown route does
    /// not honour is taken back after the GA, and the order so restored can keep a
    /// corner the turn repair cannot make legal (seen on the synthetic scale farm).
    pub skip_swaths: bool,
    /// Passes of the local search ([`CoverageProblem::improved`]) over the GA's best
    /// order before it is flown; 0 flies the GA's order as it is \[0\].
    pub local_search_passes: usize,
}

impl Default for CoverageParams {
    fn default() -> Self {
        Self {
            swath_width_m: 4.0,
            candidate_angles: Vec::new(),
            sharp_corner_penalty: 0.01,
            neighbour_count: 6,
            walk_choices: 3,
            exact_transition_widths: 8.0,
            far_detour_factor: 1.3,
            seed_boustrophedon: false,
            skip_swaths: false,
            local_search_passes: 0,
        }
    }
}

/// What one coverage planning call needs besides its parameters.
#[derive(Clone, Copy, Debug)]
pub struct CoverageSetup<'a> {
    /// G', where routes fly.
    pub gp: &'a Grid,
    /// The cells to cover (a subset of G' free cells).
    pub region: &'a RegionMask,
    /// Where the UAV is, metres.
    pub start: Point,
    /// Energy model.
    pub energy: &'a EnergyModel,
    /// Turn limit.
    pub turn: TurnLimit,
    /// Fitness weights.
    pub fitness: &'a FuzzyFitness,
    /// Per-cell uncertainty in `[0, 1]` (row-major over the grid) for eq. 3.6.
    pub uncertainty: Option<&'a [f32]>,
}

/// What the swaths see, for the covered fractions of eq. 3.5 and 3.3.
struct Footprints {
    /// Per swath, the region cells (bounding-box indices) within half a swath of it.
    cells: Vec<Vec<u32>>,
    /// Per bounding-box index, how many swaths see the cell.
    seen_by: Vec<u16>,
    /// Per bounding-box index, the interest above the plain weight 1 (`None`: no cell
    /// has any).
    excess: Option<Vec<f32>>,
    /// Region cells some swath sees.
    seen: usize,
    /// Their excess interest.
    seen_excess: f64,
    /// Excess interest of the whole region.
    total_excess: f64,
}

impl Footprints {
    fn new(setup: &CoverageSetup<'_>, swaths: &[Swath], width: f64) -> Self {
        let (gp, region) = (setup.gp, setup.region);
        let (x0, y0, w, h) = region.bbox();
        let mut seen_by = vec![0u16; w as usize * h as usize];
        let cells: Vec<Vec<u32>> = swaths
            .iter()
            .map(|sw| {
                let mut v = Vec::new();
                for_each_capsule_cell(gp, region, sw.a, sw.b, width / 2.0, |i| v.push(i as u32));
                v.sort_unstable();
                v.dedup();
                for &i in &v {
                    seen_by[i as usize] = seen_by[i as usize].saturating_add(1);
                }
                v
            })
            .collect();
        let excess: Option<Vec<f32>> = match &gp.layers.interest {
            field_model::grid::Layer::Uniform(_) => None,
            field_model::grid::Layer::Dense(_) => {
                let mut ex = vec![0.0f32; seen_by.len()];
                let mut any = false;
                for dy in 0..h {
                    for dx in 0..w {
                        let (x, y) = (x0 + dx, y0 + dy);
                        if !region.contains_xy(x as i64, y as i64) {
                            continue;
                        }
                        let v = gp.layers.interest.get(gp.index(Cell::new(x, y))) - 1.0;
                        if v > 0.0 && v.is_finite() {
                            ex[dy as usize * w as usize + dx as usize] = v;
                            any = true;
                        }
                    }
                }
                any.then_some(ex)
            }
        };
        let seen = seen_by.iter().filter(|&&k| k > 0).count();
        let (seen_excess, total_excess) = excess.as_ref().map_or((0.0, 0.0), |ex| {
            let total = ex.iter().map(|&v| v as f64).sum();
            let seen = ex
                .iter()
                .zip(&seen_by)
                .filter(|(_, k)| **k > 0)
                .map(|(&v, _)| v as f64)
                .sum();
            (seen, total)
        });
        Self {
            cells,
            seen_by,
            excess,
            seen,
            seen_excess,
            total_excess,
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct TransitionCost {
    length_m: f64,
    energy_j: f64,
    exposure: f64,
    sharp: u32,
    reachable: bool,
}

/// The coverage problem of one region, as the EGA sees it.
pub struct CoverageProblem<'a> {
    setup: CoverageSetup<'a>,
    params: CoverageParams,
    swaths: Vec<Swath>,
    swath_len: Vec<f64>,
    swath_energy: Vec<[f64; 2]>,
    swath_exposure: Vec<f64>,
    connector: Connector<'a>,
    cache: RefCell<Vec<Option<TransitionCost>>>,
    /// Searched transition polylines, by the same index as `cache` (estimated ones
    /// have none and are taken to see nothing).
    paths: RefCell<Vec<Option<Arc<[Point]>>>>,
    footprints: Footprints,
    /// Nearest swath ends (endpoint ids) of each endpoint id (and of the start, last).
    neighbours: Vec<Vec<u32>>,
    bounds: LowerBounds,
}

impl<'a> CoverageProblem<'a> {
    /// The problem over the swaths of `plan`.
    pub fn new(setup: CoverageSetup<'a>, params: &CoverageParams, plan: &SwathPlan) -> Self {
        let swaths = plan.swaths.clone();
        let n = swaths.len();
        let swath_len: Vec<f64> = swaths.iter().map(|s| s.length_m()).collect();
        let swath_energy = swaths
            .iter()
            .map(|s| {
                [
                    setup.energy.segment_j(s.a, s.b, 0.0),
                    setup.energy.segment_j(s.b, s.a, 0.0),
                ]
            })
            .collect();
        let swath_exposure = swaths
            .iter()
            .map(|s| exposure_integral(setup.gp, setup.uncertainty, s.a, s.b))
            .collect();
        let s2 = setup.gp.cell_size() * setup.gp.cell_size();
        let lb_len = (setup.region.len() as f64 * s2 / params.swath_width_m.max(1e-9)).max(1e-9);
        let bounds = LowerBounds {
            length_m: lb_len,
            energy_j: lb_len * setup.energy.cruise_j_per_m * setup.energy.min_wind_factor(),
        };
        let mut p = Self {
            setup,
            params: params.clone(),
            swaths,
            swath_len,
            swath_energy,
            swath_exposure,
            connector: Connector::new(setup.gp),
            cache: RefCell::new(vec![None; (2 * n + 1) * (2 * n).max(1)]),
            paths: RefCell::new(vec![None; (2 * n + 1) * (2 * n).max(1)]),
            footprints: Footprints::new(&setup, &plan.swaths, params.swath_width_m),
            neighbours: Vec::new(),
            bounds,
        };
        p.neighbours = (0..=2 * n as u32).map(|e| p.nearest_ends(e)).collect();
        p
    }

    /// The swaths.
    pub fn swaths(&self) -> &[Swath] {
        &self.swaths
    }

    /// The lower bounds the fitness is normalised against (`L_lb` = area / swath width).
    pub fn bounds(&self) -> LowerBounds {
        self.bounds
    }

    fn n(&self) -> usize {
        self.swaths.len()
    }

    fn start_id(&self) -> u32 {
        2 * self.n() as u32
    }

    /// Point of an endpoint id (`2s` = a, `2s + 1` = b, `2n` = start).
    fn point(&self, e: u32) -> Point {
        if e == self.start_id() {
            return self.setup.start;
        }
        let s = &self.swaths[(e / 2) as usize];
        if e.is_multiple_of(2) { s.a } else { s.b }
    }

    fn entry(&self, g: (u32, bool)) -> u32 {
        2 * g.0 + g.1 as u32
    }

    fn exit(&self, g: (u32, bool)) -> u32 {
        2 * g.0 + (!g.1) as u32
    }

    /// Heading of a swath flown so that it is entered or left at endpoint `e`.
    fn heading(&self, e: u32, leaving: bool) -> Option<Vector> {
        if e == self.start_id() {
            return None;
        }
        let s = &self.swaths[(e / 2) as usize];
        let ab = s.b - s.a;
        if ab.norm() < 1e-12 {
            return None;
        }
        let ab = ab.normalize();
        // Leaving at b or entering at a: flown a -> b.
        let forward = (e % 2 == 1) == leaving;
        Some(if forward { ab } else { -ab })
    }

    fn nearest_ends(&self, e: u32) -> Vec<u32> {
        let p = self.point(e);
        let own = if e == self.start_id() {
            u32::MAX
        } else {
            e / 2
        };
        let mut v: Vec<(f64, u32)> = (0..2 * self.n() as u32)
            .filter(|&f| f / 2 != own)
            .map(|f| ((self.point(f) - p).norm(), f))
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        v.into_iter()
            .take(self.params.neighbour_count.max(1))
            .map(|x| x.1)
            .collect()
    }

    /// The connecting polyline from endpoint `from` (an exit or the start) to `to`.
    fn connection(&self, from: u32, to: u32) -> Option<Vec<Point>> {
        self.connector.connect(self.point(from), self.point(to))
    }

    fn transition(&self, from: u32, to: u32) -> TransitionCost {
        let idx = from as usize * (2 * self.n()) + to as usize;
        if let Some(t) = self.cache.borrow()[idx] {
            return t;
        }
        let (t, path) = self.compute_transition(from, to);
        self.cache.borrow_mut()[idx] = Some(t);
        self.paths.borrow_mut()[idx] = path;
        t
    }

    fn compute_transition(&self, from: u32, to: u32) -> (TransitionCost, Option<Arc<[Point]>>) {
        let (p, q) = (self.point(from), self.point(to));
        let max_search = self.params.exact_transition_widths * self.params.swath_width_m;
        let path = match self.connector.connect_near(p, q, max_search) {
            Ok(Some(path)) => path,
            Ok(None) => {
                let t = TransitionCost {
                    reachable: false,
                    ..Default::default()
                };
                return (t, None);
            }
            Err(()) => {
                // Far and blocked: estimated, not searched (the route is built exactly).
                let l = (q - p).norm() * self.params.far_detour_factor;
                let e = self.setup.energy;
                let t = TransitionCost {
                    length_m: l,
                    energy_j: l * e.cruise_j_per_m
                        + 2.0 * e.turn_cost_j(std::f64::consts::FRAC_PI_2),
                    exposure: 0.0,
                    sharp: 0,
                    reachable: true,
                };
                return (t, None);
            }
        };
        let e = self.setup.energy;
        let mut t = TransitionCost {
            reachable: true,
            ..Default::default()
        };
        for w in path.windows(2) {
            t.length_m += (w[1] - w[0]).norm();
            t.energy_j += e.segment_j(w[0], w[1], 0.0);
            t.exposure += exposure_integral(self.setup.gp, self.setup.uncertainty, w[0], w[1]);
        }
        // Turns: incoming swath heading, the legs, the outgoing swath heading.
        let h_in = self.heading(from, true);
        let h_out = self.heading(to, false);
        let mut dirs: Vec<Vector> = Vec::new();
        if let Some(h) = h_in {
            dirs.push(h);
        }
        for w in path.windows(2) {
            let d = w[1] - w[0];
            if d.norm() > 1e-9 {
                dirs.push(d);
            }
        }
        if let Some(h) = h_out {
            dirs.push(h);
        }
        for w in dirs.windows(2) {
            t.energy_j += e.turn_cost_j(angle_between(w[0], w[1]));
        }
        // Sharp corners on the local polyline: half the swath on each side.
        let mut local: Vec<Point> = Vec::with_capacity(path.len() + 2);
        if let Some(h) = h_in {
            let l = self.swath_len[(from / 2) as usize] / 2.0;
            local.push(path[0] - h * l.max(1e-6));
        }
        local.extend_from_slice(&path);
        if let Some(h) = h_out {
            let l = self.swath_len[(to / 2) as usize] / 2.0;
            local.push(path[path.len() - 1] + h * l.max(1e-6));
        }
        t.sharp = self.setup.turn.violations(&local).len() as u32;
        (t, Some(path.into()))
    }

    /// The full route polyline of a chromosome, the UAV's position first.
    pub fn route_points(&self, c: &CoverageChromosome) -> Vec<Point> {
        let mut pts = vec![self.setup.start];
        let mut from = self.start_id();
        for g in c.flown() {
            let to = self.entry(g);
            match self.connection(from, to) {
                Some(p) => pts.extend_from_slice(&p[1..]),
                None => pts.push(self.point(to)),
            }
            pts.push(self.point(self.exit(g)));
            from = self.exit(g);
        }
        pts
    }

    /// What eq. 3.5 and 3.6 read of `c` (length, energy, covered fractions, exposure,
    /// sharp corners as violation), and whether every transition is reachable.
    pub fn measures(&self, c: &CoverageChromosome) -> (RouteMeasures, bool) {
        let mut m = RouteMeasures::default();
        let mut from = self.start_id();
        let mut reachable = true;
        let mut exposure = 0.0;
        let mut sharp = 0u32;
        for g in c.flown() {
            let t = self.transition(from, self.entry(g));
            reachable &= t.reachable;
            m.length_m += t.length_m + self.swath_len[g.0 as usize];
            m.energy_j += t.energy_j + self.swath_energy[g.0 as usize][g.1 as usize];
            exposure += t.exposure + self.swath_exposure[g.0 as usize];
            sharp += t.sharp;
            from = self.exit(g);
        }
        m.exposure = fitness::exposure(exposure, &self.bounds);
        let (lost, lost_excess) = self.unseen(c);
        let fp = &self.footprints;
        m.covered_fraction = (fp.seen - lost) as f64 / (self.setup.region.len().max(1)) as f64;
        m.interest_fraction = fp
            .excess
            .as_ref()
            .map(|_| ((fp.seen_excess - lost_excess) / fp.total_excess.max(1e-12)).clamp(0.0, 1.0));
        m.violation = sharp as f64 * self.params.sharp_corner_penalty
            / self.setup.fitness.violation_penalty.max(1e-12);
        if !reachable {
            m.violation += 10.0;
        }
        (m, reachable)
    }

    /// Cells (and their excess interest) some swath sees but `c`'s route does not: the
    /// cells of its skipped swaths that no flown swath sees and no searched transition
    /// of the route passes within half a swath of.
    fn unseen(&self, c: &CoverageChromosome) -> (usize, f64) {
        if c.skipped.is_empty() {
            return (0, 0.0);
        }
        let fp = &self.footprints;
        let mut cand: Vec<u32> = c
            .skipped
            .iter()
            .enumerate()
            .filter(|(_, k)| **k)
            .flat_map(|(s, _)| fp.cells[s].iter().copied())
            .collect();
        cand.sort_unstable();
        // A cell is unseen when every swath that sees it is skipped.
        let mut unseen: Vec<u32> = Vec::new();
        for run in cand.chunk_by(|a, b| a == b) {
            if run.len() >= fp.seen_by[run[0] as usize] as usize {
                unseen.push(run[0]);
            }
        }
        if unseen.is_empty() {
            return (0, 0.0);
        }
        let (x0, y0, w, _) = self.setup.region.bbox();
        let s = self.setup.gp.cell_size();
        let centre = |i: u32| {
            let (dx, dy) = (i % w, i / w);
            Point::new(
                (x0 + dx) as f64 * s + 0.5 * s,
                (y0 + dy) as f64 * s + 0.5 * s,
            )
        };
        let pts: Vec<Point> = unseen.iter().map(|&i| centre(i)).collect();
        let (lo, hi) = pts.iter().fold(
            (
                Point::new(f64::MAX, f64::MAX),
                Point::new(f64::MIN, f64::MIN),
            ),
            |(lo, hi), p| {
                (
                    Point::new(lo.x.min(p.x), lo.y.min(p.y)),
                    Point::new(hi.x.max(p.x), hi.y.max(p.y)),
                )
            },
        );
        let r = self.params.swath_width_m / 2.0;
        let r2 = r * r * (1.0 + 1e-9) + 1e-12;
        let mut seen = vec![false; pts.len()];
        let paths = self.paths.borrow();
        let mut from = self.start_id();
        for g in c.flown() {
            let to = self.entry(g);
            let idx = from as usize * (2 * self.n()) + to as usize;
            from = self.exit(g);
            let Some(path) = &paths[idx] else { continue };
            for seg in path.windows(2) {
                let (a, b) = (seg[0], seg[1]);
                if a.x.max(b.x) + r < lo.x
                    || a.x.min(b.x) - r > hi.x
                    || a.y.max(b.y) + r < lo.y
                    || a.y.min(b.y) - r > hi.y
                {
                    continue;
                }
                let ab = b - a;
                let len2 = ab.norm_squared();
                for (k, p) in pts.iter().enumerate() {
                    if seen[k] {
                        continue;
                    }
                    let t = if len2 > 0.0 {
                        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    if (p - (a + ab * t)).norm_squared() <= r2 {
                        seen[k] = true;
                    }
                }
            }
        }
        let mut lost = 0;
        let mut lost_excess = 0.0;
        for (k, &i) in unseen.iter().enumerate() {
            if !seen[k] {
                lost += 1;
                if let Some(ex) = &fp.excess {
                    lost_excess += ex[i as usize] as f64;
                }
            }
        }
        (lost, lost_excess)
    }

    /// Whether mutation may skip swath `s`: only a swath no longer than the searched
    /// transitions (`exact_transition_widths` swath widths) can have its cells seen by
    /// one; a skip of a longer one would only cost evaluations.
    fn droppable(&self, s: u32) -> bool {
        self.swath_len[s as usize]
            <= self.params.exact_transition_widths * self.params.swath_width_m
    }

    fn positions(&self, c: &CoverageChromosome) -> Vec<usize> {
        let mut pos = vec![usize::MAX; self.n()];
        for (k, g) in c.genes.iter().enumerate() {
            if let Some(p) = pos.get_mut(g.0 as usize) {
                *p = k;
            }
        }
        pos
    }

    /// Order crossover: `p` up to and including gene `i`, then the remaining swaths in
    /// the order (and directions) of `q` from its gene `i + 1` on, wrapping.
    fn order_crossover(
        &self,
        p: &CoverageChromosome,
        q: &CoverageChromosome,
        i: usize,
    ) -> CoverageChromosome {
        let n = self.n();
        let mut used = vec![false; n];
        let mut genes: Vec<(u32, bool)> = Vec::with_capacity(n);
        for &g in &p.genes[..=i.min(n - 1)] {
            used[g.0 as usize] = true;
            genes.push(g);
        }
        for k in 0..n {
            let g = q.genes[(i + 1 + k) % n];
            if !used[g.0 as usize] {
                used[g.0 as usize] = true;
                genes.push(g);
            }
        }
        // Each swath keeps whether it is skipped from the parent whose genes it came
        // from.
        let skipped = if p.skipped.is_empty() && q.skipped.is_empty() {
            Vec::new()
        } else {
            let mut k = vec![false; n];
            for (j, g) in genes.iter().enumerate() {
                k[g.0 as usize] = if j <= i { p.skips(g.0) } else { q.skips(g.0) };
            }
            if k.iter().any(|&x| x) { k } else { Vec::new() }
        };
        CoverageChromosome { genes, skipped }
    }

    /// A boustrophedon order of the swaths (line order, alternating directions,
    /// starting from the end nearer the UAV): the baseline the EGA is compared with.
    pub fn boustrophedon(&self) -> CoverageChromosome {
        let n = self.n();
        let mut genes = Vec::with_capacity(n);
        let mut cur = self.setup.start;
        // Main swaths in line order, nearest end first; extras greedily after.
        let mut order: Vec<usize> = (0..n).filter(|&s| !self.swaths[s].extra).collect();
        let first_last = (order.first().copied(), order.last().copied());
        if let (Some(f), Some(l)) = first_last {
            let d = |s: usize| {
                let sw = &self.swaths[s];
                (sw.a - cur).norm().min((sw.b - cur).norm())
            };
            if d(l) < d(f) {
                order.reverse();
            }
        }
        for s in order {
            let sw = &self.swaths[s];
            let rev = (sw.b - cur).norm() < (sw.a - cur).norm();
            genes.push((s as u32, rev));
            cur = if rev { sw.a } else { sw.b };
        }
        let mut extras: Vec<usize> = (0..n).filter(|&s| self.swaths[s].extra).collect();
        while !extras.is_empty() {
            let (k, rev) = extras
                .iter()
                .enumerate()
                .map(|(k, &s)| {
                    let sw = &self.swaths[s];
                    let (da, db) = ((sw.a - cur).norm(), (sw.b - cur).norm());
                    (k, da.min(db), db < da)
                })
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
                .map(|(k, _, r)| (k, r))
                .unwrap_or((0, false));
            let s = extras.remove(k);
            let sw = &self.swaths[s];
            genes.push((s as u32, rev));
            cur = if rev { sw.a } else { sw.b };
        }
        CoverageChromosome::ordered(genes)
    }

    /// `c` after a first-improvement local search on the fitness, at most `passes`
    /// passes: each swath, and each run of two or three consecutive swaths, moved
    /// (either way round) to just after or before a swath with an end among the
    /// nearest ends of its own (or-opt), and each gene's predecessor joined to one of
    /// its nearest swath ends by reversing the genes between (2-opt). A move is kept
    /// when it makes the chromosome [`ega::better`] and adds no sharp corner; a pass
    /// with no such move ends the search. Deterministic: moves are tried in a fixed
    /// order.
    pub fn improved(&self, mut c: CoverageChromosome, passes: usize) -> CoverageChromosome {
        let n = self.n();
        if n < 3 {
            return c;
        }
        let mut best = self.evaluate(&c);
        let mut violation = self.measures(&c).0.violation;
        // Keeps `genes` (with `c`'s skips) in `c` if the move is an improvement.
        let mut try_keep = |genes: Vec<(u32, bool)>, c: &mut CoverageChromosome| {
            let cand = CoverageChromosome {
                genes,
                skipped: c.skipped.clone(),
            };
            let e = self.evaluate(&cand);
            if !(ega::better(&e, &best) && e.fitness > best.fitness + 1e-12) {
                return false;
            }
            // No move may add a sharp corner: the turn repair cannot make every one
            // legal, and the fitness prices them below what a shortcut saves.
            let v = self.measures(&cand).0.violation;
            if v > violation + 1e-12 {
                return false;
            }
            best = e;
            violation = v;
            *c = cand;
            true
        };
        for _ in 0..passes {
            let mut moved = false;
            // Or-opt.
            for len in 1..=3usize.min(n - 1) {
                let mut k = 0;
                while k + len <= n {
                    let seg: Vec<(u32, bool)> = c.genes[k..k + len].to_vec();
                    let in_seg = |s: u32| seg.iter().any(|g| g.0 == s);
                    let mut targets: Vec<u32> = self.neighbours[self.entry(seg[0]) as usize]
                        .iter()
                        .chain(&self.neighbours[self.exit(seg[len - 1]) as usize])
                        .map(|&f| f / 2)
                        .filter(|&t| !in_seg(t))
                        .collect();
                    targets.sort_unstable();
                    targets.dedup();
                    let mut done = false;
                    'targets: for t in targets {
                        let mut rest: Vec<(u32, bool)> = c.genes[..k].to_vec();
                        rest.extend_from_slice(&c.genes[k + len..]);
                        let Some(p) = rest.iter().position(|g| g.0 == t) else {
                            continue;
                        };
                        for at in [p + 1, p] {
                            for flip in [false, true] {
                                let mut piece = seg.clone();
                                if flip {
                                    piece.reverse();
                                    piece.iter_mut().for_each(|g| g.1 = !g.1);
                                }
                                let mut genes = rest.clone();
                                genes.splice(at..at, piece);
                                if genes == c.genes {
                                    continue;
                                }
                                if try_keep(genes, &mut c) {
                                    done = true;
                                    break 'targets;
                                }
                            }
                        }
                    }
                    moved |= done;
                    k += 1;
                }
            }
            // 2-opt.
            for k in 0..n {
                let prev_exit = if k == 0 {
                    self.start_id()
                } else {
                    self.exit(c.genes[k - 1])
                };
                let nb = self.neighbours[prev_exit as usize].clone();
                let pos = self.positions(&c);
                for f in nb {
                    let m = pos[(f / 2) as usize];
                    let mut genes = c.genes.clone();
                    if m >= k {
                        Self::reverse_segment(&mut genes, k, m);
                    } else if m + 1 < k {
                        Self::reverse_segment(&mut genes, m + 1, k - 1);
                    } else {
                        continue;
                    }
                    if try_keep(genes, &mut c) {
                        moved = true;
                        break;
                    }
                }
            }
            if !moved {
                break;
            }
        }
        c
    }

    fn reverse_segment(genes: &mut [(u32, bool)], lo: usize, hi: usize) {
        genes[lo..=hi].reverse();
        for g in &mut genes[lo..=hi] {
            g.1 = !g.1;
        }
    }
}

impl GeneticProblem for CoverageProblem<'_> {
    type Chromosome = CoverageChromosome;

    fn random_walk(&self, rng: &mut ChaCha8Rng) -> Option<CoverageChromosome> {
        let n = self.n();
        let mut left: Vec<u32> = (0..n as u32).collect();
        let mut genes = Vec::with_capacity(n);
        let mut cur = self.setup.start;
        let k = self.params.walk_choices.max(1);
        while !left.is_empty() {
            let mut near: Vec<(f64, usize, bool)> = left
                .iter()
                .enumerate()
                .map(|(i, &s)| {
                    let sw = &self.swaths[s as usize];
                    let (da, db) = ((sw.a - cur).norm(), (sw.b - cur).norm());
                    (da.min(db), i, db < da)
                })
                .collect();
            let kk = k.min(near.len());
            near.select_nth_unstable_by(kk - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            near.truncate(kk);
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            // Nearest with weight 1, second 1/2, third 1/3 ...
            let w: Vec<f64> = (0..near.len()).map(|r| 1.0 / (r as f64 + 1.0)).collect();
            let pick = near[ega::selection_roulette(&w, rng)];
            let s = left.swap_remove(pick.1);
            let sw = &self.swaths[s as usize];
            genes.push((s, pick.2));
            cur = if pick.2 { sw.a } else { sw.b };
        }
        Some(CoverageChromosome::ordered(genes))
    }

    fn evaluate(&self, c: &CoverageChromosome) -> Evaluation {
        let (m, reachable) = self.measures(c);
        Evaluation {
            fitness: self.setup.fitness.adjusted(&m, &self.bounds),
            feasible: reachable,
            length_m: m.length_m,
            distance_to_target_m: 0.0,
        }
    }

    fn distance(&self, a: &CoverageChromosome, b: &CoverageChromosome) -> f64 {
        let n = self.n();
        if n < 2 {
            return 0.0;
        }
        let mut succ = vec![u32::MAX; n];
        let mut pred = vec![u32::MAX; n];
        for w in b.genes.windows(2) {
            succ[w[0].0 as usize] = w[1].0;
            pred[w[1].0 as usize] = w[0].0;
        }
        let shared = a
            .genes
            .windows(2)
            .filter(|w| succ[w[0].0 as usize] == w[1].0 || pred[w[0].0 as usize] == w[1].0)
            .count();
        1.0 - shared as f64 / (n - 1) as f64
    }

    fn crossover_sites(
        &self,
        p: &CoverageChromosome,
        q: &CoverageChromosome,
    ) -> Vec<CrossoverSite> {
        let n = self.n();
        let w = self.params.swath_width_m;
        let mu = Membership::shoulder_left(w, 4.0 * w);
        (0..n.saturating_sub(1))
            .map(|i| {
                let (ep, eq) = (
                    self.point(self.exit(p.genes[i])),
                    self.point(self.exit(q.genes[i])),
                );
                CrossoverSite {
                    i,
                    j: i,
                    compatibility: mu.degree((ep - eq).norm()),
                }
            })
            .collect()
    }

    fn random_site(
        &self,
        _p: &CoverageChromosome,
        _q: &CoverageChromosome,
        rng: &mut ChaCha8Rng,
    ) -> Option<CrossoverSite> {
        let n = self.n();
        (n >= 2).then(|| {
            let i = rng.random_range(0..n - 1);
            CrossoverSite {
                i,
                j: i,
                compatibility: 0.0,
            }
        })
    }

    fn crossover(
        &self,
        p: &CoverageChromosome,
        q: &CoverageChromosome,
        site: CrossoverSite,
    ) -> (CoverageChromosome, CoverageChromosome) {
        (
            self.order_crossover(p, q, site.i),
            self.order_crossover(q, p, site.i),
        )
    }

    fn gene_effectiveness(&self, c: &CoverageChromosome) -> Vec<f64> {
        let w = self.params.swath_width_m;
        let mu = Membership::shoulder_right(1.5 * w, 6.0 * w);
        let mut from = self.start_id();
        c.genes
            .iter()
            .map(|&g| {
                if c.skips(g.0) {
                    // A skipped swath may be taken back.
                    return 0.9;
                }
                let t = self.transition(from, self.entry(g));
                from = self.exit(g);
                let e = mu.degree(t.length_m);
                if t.sharp > 0 || !t.reachable {
                    e.max(0.9)
                } else {
                    e
                }
            })
            .collect()
    }

    fn mutate_gene(
        &self,
        c: &CoverageChromosome,
        k: usize,
        mode: MutationMode,
        rng: &mut ChaCha8Rng,
    ) -> CoverageChromosome {
        let n = self.n();
        let mut genes = c.genes.clone();
        if n == 0 || k >= n {
            return c.clone();
        }
        // Operator 10, a skip, exists only where skips are allowed, so that without
        // them the draws are the ones before skips existed.
        let op = rng.random_range(0..if self.params.skip_swaths { 11u32 } else { 10 });
        if op == 10 && self.params.skip_swaths && self.droppable(genes[k].0) {
            // Skip gene k's swath, or fly it again.
            let mut out = c.clone();
            out.toggle(genes[k].0, n);
            return out;
        }
        match mode {
            MutationMode::Uniform => {
                let m = rng.random_range(0..n);
                if op < 4 {
                    let (lo, hi) = (k.min(m), k.max(m));
                    Self::reverse_segment(&mut genes, lo, hi);
                } else if op < 8 {
                    genes.swap(k, m);
                } else {
                    genes[k].1 = !genes[k].1;
                }
            }
            MutationMode::Targeted => {
                let pos = self.positions(c);
                let prev_exit = if k == 0 {
                    self.start_id()
                } else {
                    self.exit(genes[k - 1])
                };
                let nb = &self.neighbours[prev_exit as usize];
                if (4..6).contains(&op) {
                    // 2-opt from gene k to a random later gene: the segment after k's
                    // predecessor is flown backwards.
                    let m = rng.random_range(k..n);
                    Self::reverse_segment(&mut genes, k, m);
                } else if op < 6 && !nb.is_empty() {
                    // 2-opt: make gene k's predecessor continue to a near swath end.
                    let f = nb[rng.random_range(0..nb.len())];
                    let m = pos[(f / 2) as usize];
                    if m >= k {
                        Self::reverse_segment(&mut genes, k, m);
                    } else if m + 1 < k {
                        Self::reverse_segment(&mut genes, m + 1, k - 1);
                    }
                } else if op < 9 {
                    // Relocate gene k next to the swath nearest its entry.
                    let g = genes.remove(k);
                    let entry_nb = &self.neighbours[self.entry(g) as usize];
                    let pos2 = {
                        let mut p = vec![usize::MAX; n];
                        for (i, h) in genes.iter().enumerate() {
                            p[h.0 as usize] = i;
                        }
                        p
                    };
                    let target = entry_nb
                        .iter()
                        .find(|&&f| pos2[(f / 2) as usize] != usize::MAX)
                        .copied();
                    match target {
                        Some(f) => {
                            let at = pos2[(f / 2) as usize];
                            let prev = genes[at];
                            // Insert after `prev`, entering at the end nearer its exit.
                            let pe = self.point(self.exit(prev));
                            let sw = &self.swaths[g.0 as usize];
                            let rev = (sw.b - pe).norm() < (sw.a - pe).norm();
                            genes.insert(at + 1, (g.0, rev));
                        }
                        None => genes.insert(k, g),
                    }
                } else {
                    genes[k].1 = !genes[k].1;
                }
            }
        }
        CoverageChromosome {
            genes,
            skipped: c.skipped.clone(),
        }
    }

    fn is_valid(&self, c: &CoverageChromosome) -> bool {
        let n = self.n();
        if c.genes.len() != n || !(c.skipped.is_empty() || c.skipped.len() == n) {
            return false;
        }
        if n > 0 && c.skipped_count() == n {
            return false;
        }
        let mut seen = vec![false; n];
        for g in &c.genes {
            match seen.get_mut(g.0 as usize) {
                Some(s) if !*s => *s = true,
                _ => return false,
            }
        }
        true
    }
}

/// A coverage plan of one region.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoveragePlan {
    /// The route, starting at the UAV's position.
    pub route: Route,
    /// The swaths the route flies.
    pub swaths: Vec<Swath>,
    /// Sweep angle, radians.
    pub sweep_angle_rad: f64,
    /// Swaths the route does not fly because the rest of it sees their cells.
    pub skipped_swaths: usize,
    /// The best chromosome (for warm starts).
    pub chromosome: CoverageChromosome,
    /// Region cells within half a swath of the route, row-major.
    pub covered_cells: Vec<Cell>,
    /// Cells of the region.
    pub region_cells: usize,
    /// Coverage lower bound of the region (area / swath width), metres.
    pub lower_bound_m: f64,
    /// Fitness of the best chromosome, per generation.
    pub fitness_history: Vec<f64>,
    /// Full per-generation statistics.
    pub history: Vec<GenerationStats>,
    /// Best route length of the random-walk initial population, metres.
    pub random_walk_best_length_m: Option<f64>,
    /// Fitness of the best random walk.
    pub random_walk_best_fitness: Option<f64>,
    /// Route length of the plain boustrophedon order of the same swaths, metres.
    pub boustrophedon_length_m: f64,
    /// Fitness of the boustrophedon order.
    pub boustrophedon_fitness: f64,
    /// Corners of the GA's route replaced by Dubins arcs to meet the turn limit.
    pub turn_repairs: usize,
}

/// Plans the coverage of `setup.region` with the EGA; `None` when the region is empty
/// or no swath order could be built. `warm_start` (a chromosome over these same
/// swaths, e.g. from [`warm_start_order`]) joins the initial population.
pub fn plan_coverage(
    setup: CoverageSetup<'_>,
    params: &CoverageParams,
    ega_params: &EgaParams,
    seed: u64,
    warm_start: Option<CoverageChromosome>,
    on_generation: impl FnMut(&GenerationStats),
) -> Option<CoveragePlan> {
    let plan = region_swaths(&setup, params)?;
    plan_coverage_with_swaths(
        setup,
        params,
        ega_params,
        seed,
        &plan,
        warm_start,
        on_generation,
    )
}

/// [`plan_coverage`] over a given swath decomposition.
pub fn plan_coverage_with_swaths(
    setup: CoverageSetup<'_>,
    params: &CoverageParams,
    ega_params: &EgaParams,
    seed: u64,
    plan: &SwathPlan,
    warm_start: Option<CoverageChromosome>,
    on_generation: impl FnMut(&GenerationStats),
) -> Option<CoveragePlan> {
    if plan.swaths.is_empty() {
        return None;
    }
    let problem = CoverageProblem::new(setup, params, plan);
    let boustro = problem.boustrophedon();
    // The boustrophedon order joins the population: the GA starts from the
    // deterministic construction, not only from random walks.
    let seeds: Vec<CoverageChromosome> = warm_start
        .into_iter()
        .chain(params.seed_boustrophedon.then(|| boustro.clone()))
        .collect();
    let run: EgaRun<CoverageChromosome> =
        ega::run(&problem, ega_params, seed, seeds, on_generation)?;
    let b_eval = problem.evaluate(&boustro);
    let (best, flown) = problem.flown_searched(run.best, params.local_search_passes);
    Some(CoveragePlan {
        route: flown.route,
        swaths: plan.swaths.clone(),
        sweep_angle_rad: plan.angle_rad,
        skipped_swaths: best.skipped_count(),
        chromosome: best,
        covered_cells: flown.covered_cells,
        region_cells: setup.region.len(),
        lower_bound_m: problem.bounds().length_m,
        fitness_history: run.history.iter().map(|h| h.best_fitness).collect(),
        history: run.history,
        random_walk_best_length_m: run.random_walk_best.map(|e| e.length_m),
        random_walk_best_fitness: run.random_walk_best.map(|e| e.fitness),
        boustrophedon_length_m: b_eval.length_m,
        boustrophedon_fitness: b_eval.fitness,
        turn_repairs: flown.turn_repairs,
    })
}

/// A swath order made into the route a UAV flies, as every plan is: exact
/// transitions, corners the turn limit forbids repaired, covered cells counted.
#[derive(Clone, Debug, PartialEq)]
pub struct FlownOrder {
    /// The route, starting at the UAV's position.
    pub route: Route,
    /// Region cells within half a swath of the route, row-major.
    pub covered_cells: Vec<Cell>,
    /// Corners replaced by Dubins arcs or lattice detours to meet the turn limit.
    pub turn_repairs: usize,
}

impl CoverageProblem<'_> {
    /// `c` as the flown route: the post-processing [`plan_coverage`] gives its best
    /// chromosome, so that any order (the EGA's, a plain GA's, the boustrophedon one)
    /// is measured in the same units.
    pub fn flown(&self, c: &CoverageChromosome) -> FlownOrder {
        let setup = &self.setup;
        // Corners the turn limit forbids (short extra swaths, transitions at a steep
        // angle) become Dubins arcs that keep line of sight and every covered cell.
        let mut raw: Vec<Point> = Vec::new();
        for p in self.route_points(c) {
            if raw.last().is_none_or(|q: &Point| (q - p).norm() > 1e-9) {
                raw.push(p);
            }
        }
        let width = self.params.swath_width_m;
        let mut keeper = CoverageKeeper::new(setup.gp, setup.region, width / 2.0, &raw);
        let repair = repair_turns(&raw, &setup.turn, setup.gp, Some(&mut keeper));
        let route = Route::from_points(repair.points, setup.energy, &setup.turn);
        let covered_cells = covered_cells(setup.gp, setup.region, &route.points, width);
        FlownOrder {
            route,
            covered_cells,
            turn_repairs: repair.repaired,
        }
    }

    /// `c` improved by [`Self::improved`] and flown ([`Self::flown_seeing_all`]), or
    /// `c` flown as it is where the search's route comes out no shorter, or with more
    /// corners the turn repair could not make legal.
    pub fn flown_searched(
        &self,
        c: CoverageChromosome,
        passes: usize,
    ) -> (CoverageChromosome, FlownOrder) {
        let searched = self.improved(c.clone(), passes);
        if searched == c {
            return self.flown_seeing_all(c);
        }
        let (s, sf) = self.flown_seeing_all(searched);
        let (o, of) = self.flown_seeing_all(c);
        if sf.route.length_m < of.route.length_m && sf.route.sharp_corners <= of.route.sharp_corners
        {
            (s, sf)
        } else {
            (o, of)
        }
    }

    /// [`Self::flown`] of `c`, after flying again every skipped swath with a cell the
    /// flown route does not see (turn repair can move a transition off it). The route
    /// then sees every cell some swath sees. Skips are kept only where the flown route
    /// comes out shorter than the same order with every swath, and with no more
    /// corners the turn repair could not make legal.
    pub fn flown_seeing_all(&self, mut c: CoverageChromosome) -> (CoverageChromosome, FlownOrder) {
        if c.skipped.is_empty() {
            let flown = self.flown(&c);
            return (c, flown);
        }
        let all = CoverageChromosome::ordered(c.genes.clone());
        let all_flown = self.flown(&all);
        loop {
            if c.skipped.is_empty() {
                return (all, all_flown);
            }
            let flown = self.flown(&c);
            let (x0, y0, w, _) = self.setup.region.bbox();
            let mut seen = vec![false; self.footprints.seen_by.len()];
            for cell in &flown.covered_cells {
                seen[(cell.y - y0) as usize * w as usize + (cell.x - x0) as usize] = true;
            }
            let missing: Vec<u32> = (0..self.n() as u32)
                .filter(|&s| c.skips(s))
                .filter(|&s| {
                    self.footprints.cells[s as usize]
                        .iter()
                        .any(|&i| !seen[i as usize])
                })
                .collect();
            if missing.is_empty() {
                let better = flown.route.length_m < all_flown.route.length_m
                    && flown.route.sharp_corners <= all_flown.route.sharp_corners;
                return if better { (c, flown) } else { (all, all_flown) };
            }
            for s in missing {
                c.toggle(s, self.n());
            }
        }
    }
}

/// The boustrophedon baseline of one region, flown: the swaths [`plan_coverage`]
/// would cut (same decomposition, same sweep angle), in
/// [`CoverageProblem::boustrophedon`] order, through [`CoverageProblem::flown`]. No
/// GA runs. `None` when the region is empty or has no swath.
pub fn plan_boustrophedon(setup: CoverageSetup<'_>, params: &CoverageParams) -> Option<FlownOrder> {
    let plan = region_swaths(&setup, params)?;
    if plan.swaths.is_empty() {
        return None;
    }
    let problem = CoverageProblem::new(setup, params, &plan);
    Some(
        problem
            .flown_searched(problem.boustrophedon(), params.local_search_passes)
            .1,
    )
}

/// The swaths [`plan_coverage`] cuts in `setup`'s region; `None` for an empty region.
fn region_swaths(setup: &CoverageSetup<'_>, params: &CoverageParams) -> Option<SwathPlan> {
    if setup.region.is_empty() {
        return None;
    }
    Some(decompose(
        setup.gp,
        setup.region,
        params.swath_width_m,
        &params.candidate_angles,
    ))
}

/// Region cells whose centre is within `swath_width_m / 2` of the polyline, row-major.
pub fn covered_cells(
    grid: &Grid,
    region: &RegionMask,
    points: &[Point],
    swath_width_m: f64,
) -> Vec<Cell> {
    let (x0, y0, w, h) = region.bbox();
    let mut covered = vec![false; w as usize * h as usize];
    if points.len() == 1 {
        mark_capsule(
            grid,
            region,
            &mut covered,
            points[0],
            points[0],
            swath_width_m / 2.0,
        );
    }
    for s in points.windows(2) {
        mark_capsule(grid, region, &mut covered, s[0], s[1], swath_width_m / 2.0);
    }
    let mut out = Vec::new();
    for dy in 0..h {
        for dx in 0..w {
            if covered[dy as usize * w as usize + dx as usize] {
                out.push(Cell::new(x0 + dx, y0 + dy));
            }
        }
    }
    out
}

/// A warm-start chromosome over `new_swaths` from a previous plan: each new swath
/// takes the flight rank of the previous swath nearest to it (by midpoint), ties in
/// order along that swath, and the direction that agrees with it.
pub fn warm_start_order(
    prev_swaths: &[Swath],
    prev: &CoverageChromosome,
    new_swaths: &[Swath],
) -> CoverageChromosome {
    let mut rank = vec![(usize::MAX, false); prev_swaths.len()];
    for (k, g) in prev.genes.iter().enumerate() {
        if let Some(r) = rank.get_mut(g.0 as usize) {
            *r = (k, g.1);
        }
    }
    let mid = |s: &Swath| Point::from((s.a.coords + s.b.coords) / 2.0);
    let mut keyed: Vec<(usize, f64, u32, bool)> = new_swaths
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let m = mid(s);
            let (j, _) = prev_swaths
                .iter()
                .enumerate()
                .map(|(j, p)| (j, (mid(p) - m).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
                .unwrap_or((0, 0.0));
            let (r, rev) = rank.get(j).copied().unwrap_or((usize::MAX, false));
            let p = prev_swaths.get(j).copied().unwrap_or(*s);
            let dir = if rev { p.a - p.b } else { p.b - p.a };
            let along = (m - p.a).dot(&dir);
            let agree = (s.b - s.a).dot(&dir) >= 0.0;
            (r, along, i as u32, !agree)
        })
        .collect();
    keyed.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
    CoverageChromosome::ordered(keyed.into_iter().map(|k| (k.2, k.3)).collect())
}
