//! ID*, the Improved D* of paper section 4 (Algorithm 2) as DESIGN.md 3.4 reads it.
//!
//! | step of Algorithm 2 | module |
//! |---|---|
//! | incremental search (D* Lite core) | [`dstar_lite`] |
//! | enhanced cost, eq. 4.1-4.2 | [`cost`] |
//! | safety distance and threshold, eq. 4.3-4.6 | [`safety`] |
//! | Bezier smoothing, eq. 4.7-4.8 | [`smoothing`] |
//! | collision check after smoothing, eq. 4.9-4.12 | [`collision`] |
//! | other UAVs and moving equipment | [`separation`] |
//!
//! [`IdStar`] ties them together for one UAV: it keeps the [`PlanningMap`] current as
//! cells are sensed or reported and moving obstacles move, feeds every change to the
//! same D* Lite search, and [`IdStar::plan`] turns a [`DetourQuery`] (where the UAV
//! is, and where it may rejoin its route) into a smoothed, collision-checked detour or
//! an explicit [`ReplanOutcome::Unsafe`].
//!
//! Reproducibility: a [`ReplanRequest`] holds everything a call depends on (the map
//! as a [`MapSnapshot`], the moving obstacles, the penalties, the query and the
//! parameters) and [`ReplanRequest::rerun`] repeats the call on a fresh planner. The
//! incremental D* Lite returns the same path as a fresh search on the same costs (see
//! [`dstar_lite`]), so a recorded call re-runs bit for bit.

pub mod collision;
pub mod cost;
pub mod dstar_lite;
pub mod escape;
pub mod planning_map;
pub mod safety;
pub mod separation;
pub mod smoothing;

use crate::error::{AgentError, non_negative, positive};
use collision::{CollisionFailure, CollisionParams, CollisionSummary};
use cost::CostParams;
use dstar_lite::{DStarLite, DStarStats, EdgeChange, Graph, Strategy};
use field_model::energy::EnergyModel;
use field_model::geometry::{Point, Vector, supercover};
use field_model::{Cell, Grid};
use planning_map::{Penalty, PlanningMap};
use safety::{SafetyParams, SegmentSafety};
use separation::{DynamicLayer, SeparationParams, TrackedObstacle};
use serde::{Deserialize, Serialize};
use smoothing::{CornerLimit, Smoothed, Smoother, SmoothingParams};

/// Everything ID* is tuned by.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IdStarParams {
    /// Eq. 4.1-4.2 weights.
    pub cost: CostParams,
    /// Eq. 4.3-4.6 threshold and its adjustment.
    pub safety: SafetyParams,
    /// Eq. 4.9-4.12 check.
    pub collision: CollisionParams,
    /// Other UAVs and moving equipment.
    pub separation: SeparationParams,
    /// Eq. 4.7-4.8 smoothing and the turn limit.
    pub smoothing: SmoothingParams,
    /// Cruise speed, m/s (enters Delta of eq. 4.6). 8.0 by default.
    pub cruise_speed_mps: f64,
    /// Wind, m/s (enters Delta of eq. 4.6). Calm by default.
    pub wind_mps: Vector,
    /// Planning attempts per rejoin candidate: after the smoothed path fails the
    /// collision check and tightening its corners did not help, the band around the
    /// offending obstacle is widened and D* Lite repairs the path. 4 by default.
    pub max_attempts: usize,
}

impl Default for IdStarParams {
    fn default() -> Self {
        Self {
            cost: CostParams::default(),
            safety: SafetyParams::default(),
            collision: CollisionParams::default(),
            separation: SeparationParams::default(),
            smoothing: SmoothingParams::default(),
            cruise_speed_mps: 8.0,
            wind_mps: Vector::zeros(),
            max_attempts: 4,
        }
    }
}

impl IdStarParams {
    /// Checks every part.
    pub fn validate(&self) -> Result<(), AgentError> {
        self.cost.validate()?;
        self.safety.validate()?;
        self.collision.validate()?;
        self.separation.validate()?;
        positive("min_turn_radius_m", self.smoothing.min_turn_radius_m)?;
        non_negative("headroom", self.smoothing.headroom)?;
        non_negative("cruise_speed_mps", self.cruise_speed_mps)?;
        Ok(())
    }

    /// T' (eq. 4.6) for static obstacles, metres.
    pub fn static_threshold_m(&self) -> f64 {
        self.safety
            .adjusted_threshold_m(self.cruise_speed_mps, self.wind_mps, false)
    }

    /// T' (eq. 4.6) for moving equipment, metres.
    pub fn moving_threshold_m(&self) -> f64 {
        self.safety
            .adjusted_threshold_m(self.cruise_speed_mps, self.wind_mps, true)
    }
}

/// A static occupancy grid as row-major runs of obstacle cells: compact for fields,
/// where obstacles come in blocks and rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridSnapshot {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Cell edge, metres.
    pub cell_size_m: f64,
    /// `(first index, length)` of each run of obstacle cells, in increasing order.
    pub obstacle_runs: Vec<(u32, u32)>,
}

impl GridSnapshot {
    /// The runs of `grid`.
    pub fn of(grid: &Grid) -> Self {
        let mut runs = Vec::new();
        let occ = grid.occupancy();
        let mut i = 0;
        while i < occ.len() {
            if occ[i] == field_model::OBSTACLE {
                let start = i;
                while i < occ.len() && occ[i] == field_model::OBSTACLE {
                    i += 1;
                }
                runs.push((start as u32, (i - start) as u32));
            } else {
                i += 1;
            }
        }
        Self {
            width: grid.width(),
            height: grid.height(),
            cell_size_m: grid.cell_size(),
            obstacle_runs: runs,
        }
    }

    /// The grid back (layers default).
    pub fn to_grid(&self) -> Result<Grid, AgentError> {
        let mut g = Grid::new(self.width, self.height, self.cell_size_m)?;
        let n = g.len() as u64;
        let mut occ = vec![field_model::FREE; g.len()];
        for &(start, len) in &self.obstacle_runs {
            if start as u64 + len as u64 > n {
                return Err(AgentError::MapMismatch {
                    what: "grid snapshot",
                    width: self.width,
                    height: self.height,
                    detail: format!("run {start}+{len} runs past the last cell"),
                });
            }
            occ[start as usize..(start + len) as usize].fill(field_model::OBSTACLE);
        }
        g.set_occupancy(occ)?;
        Ok(g)
    }
}

/// The planning map at one instant: static occupancy, moving obstacles and refinement
/// penalties; enough to rebuild the [`PlanningMap`] exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapSnapshot {
    /// Static occupancy G (known plus sensed plus reported).
    pub grid: GridSnapshot,
    /// Moving obstacles as last observed.
    pub tracked: Vec<TrackedObstacle>,
    /// The time their layer was predicted from, simulated seconds.
    pub dynamic_time_s: f64,
    /// Refinement penalties.
    pub penalties: Vec<Penalty>,
}

/// A place where a detour may rejoin the route: it enters the route at `point` and
/// follows it straight to `exit`, where the old trajectory continues unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rejoin {
    /// Where the detour reaches the route, metres.
    pub point: Point,
    /// A point further along the same straight leg of the route, metres.
    pub exit: Point,
    /// Arc length of `exit` along the old trajectory, metres.
    pub route_s: f64,
}

/// Where a detour starts and where it may end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetourQuery {
    /// The UAV's position, metres.
    pub position: Point,
    /// Its heading, radians.
    pub heading: f64,
    /// The first critical node: a point ahead along the heading, so the UAV can turn
    /// into the detour within its turn radius. The search starts from its cell.
    pub lead: Point,
    /// Rejoin points in order of preference (the first beyond the blocked part first).
    pub candidates: Vec<Rejoin>,
}

/// A planned detour.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Detour {
    /// Index of the rejoin candidate reached.
    pub candidate: usize,
    /// The D* Lite grid path, from the lead's cell to the rejoin cell.
    pub cells: Vec<Cell>,
    /// Its cost under eq. 4.2.
    pub grid_cost: f64,
    /// Critical nodes of the grid path, from the lead to the rejoin point.
    pub critical_nodes: Vec<Point>,
    /// The smoothed path from the UAV's position to the rejoin candidate's exit.
    pub smoothed: Smoothed,
    /// What the collision check measured.
    pub check: CollisionSummary,
    /// Planning attempts used (1 = first try).
    pub attempts: usize,
}

/// Why no safe detour exists: the "UNSAFE" notification of Algorithm 2.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum UnsafeReason {
    /// The leg from the UAV to the lead point is blocked.
    LeadBlocked {
        /// The lead point.
        lead: Point,
    },
    /// No rejoin candidate is reachable through the safety band (e.g. a corridor
    /// narrower than twice the threshold).
    NoPath {
        /// Candidates tried.
        candidates: usize,
    },
    /// Every attempt's smoothed path failed the collision check.
    CollisionCheck {
        /// The last failure.
        failure: CollisionFailure,
    },
}

/// The result of one replanning call.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ReplanOutcome {
    /// A safe detour.
    Planned(Box<Detour>),
    /// No safe path: hold and report, do not fly.
    Unsafe(UnsafeReason),
}

/// Work done by a call (not part of what must reproduce: an incremental repair does
/// less of it than a fresh search).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReplanStats {
    /// D* Lite counters.
    pub dstar: DStarStats,
    /// Fresh searches: the search reset for a new goal, or restarted because the
    /// changes invalidated too much of its tree
    /// ([`DStarLite::update_or_restart`]).
    pub fresh_searches: usize,
    /// Edge changes fed to D* Lite since the previous call.
    pub edge_changes: usize,
}

/// Everything one replanning call depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplanRequest {
    /// The UAV.
    pub uav: u32,
    /// Per-UAV call number.
    pub call: u64,
    /// Simulated time of the call, seconds.
    pub time_s: f64,
    /// Planner parameters.
    pub params: IdStarParams,
    /// Energy model of eq. 4.1's E.
    pub energy: EnergyModel,
    /// The map.
    pub map: MapSnapshot,
    /// The query.
    pub query: DetourQuery,
}

impl ReplanRequest {
    /// Repeats the call on a fresh planner built from the snapshot: the outcome equals
    /// the recorded one bit for bit.
    pub fn rerun(&self) -> Result<ReplanOutcome, AgentError> {
        let mut planner =
            IdStar::from_snapshot(&self.map, self.params.clone(), self.energy.clone())?;
        Ok(planner.plan(&self.query).0)
    }
}

/// A recorded replanning call: the request, the outcome, and the work it took.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplanRecord {
    /// Inputs.
    pub request: ReplanRequest,
    /// Outputs (what [`ReplanRequest::rerun`] must reproduce).
    pub outcome: ReplanOutcome,
    /// Work done.
    pub stats: ReplanStats,
}

/// The ID* local planner of one UAV: its planning map and a D* Lite search kept in
/// step with every change.
#[derive(Clone, Debug)]
pub struct IdStar {
    params: IdStarParams,
    energy: EnergyModel,
    map: PlanningMap,
    dstar: Option<DStarLite>,
    smoother: Smoother,
    tracked: Vec<TrackedObstacle>,
    dynamic_time_s: f64,
    pending_changes: usize,
    /// Edge changes since the last search, not yet fed to `dstar`: a plan that reuses
    /// the search (the same goal) feeds them first, one that starts afresh drops
    /// them. Syncing the moving layer changes 10 000-20 000 edges on the orchard, a
    /// third of the cost, and is wasted when the next search has another goal or
    /// none. The path is the same either way (D* Lite's path is a fresh search's).
    deferred: Vec<EdgeChange>,
}

impl IdStar {
    /// A planner over static occupancy `grid`.
    pub fn new(grid: Grid, params: IdStarParams, energy: EnergyModel) -> Result<Self, AgentError> {
        params.validate()?;
        let map = PlanningMap::new(grid, &params.cost, &energy, params.static_threshold_m())?;
        Ok(Self {
            smoother: Smoother::new(params.smoothing.clone()),
            params,
            energy,
            map,
            dstar: None,
            tracked: Vec::new(),
            dynamic_time_s: 0.0,
            pending_changes: 0,
            deferred: Vec::new(),
        })
    }

    /// A planner rebuilt from a snapshot.
    pub fn from_snapshot(
        snapshot: &MapSnapshot,
        params: IdStarParams,
        energy: EnergyModel,
    ) -> Result<Self, AgentError> {
        let mut p = Self::new(snapshot.grid.to_grid()?, params, energy)?;
        p.set_moving(snapshot.tracked.clone(), snapshot.dynamic_time_s);
        p.map.set_penalties(snapshot.penalties.clone());
        Ok(p)
    }

    /// The current map as a snapshot.
    pub fn snapshot(&self) -> MapSnapshot {
        MapSnapshot {
            grid: GridSnapshot::of(self.map.grid()),
            tracked: self.tracked.clone(),
            dynamic_time_s: self.dynamic_time_s,
            penalties: self.map.penalties().to_vec(),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &IdStarParams {
        &self.params
    }

    /// The energy model.
    pub fn energy(&self) -> &EnergyModel {
        &self.energy
    }

    /// The planning map.
    pub fn map(&self) -> &PlanningMap {
        &self.map
    }

    /// The moving obstacles last set.
    pub fn tracked(&self) -> &[TrackedObstacle] {
        &self.tracked
    }

    fn feed(&mut self, changes: Vec<EdgeChange>) -> usize {
        let n = changes.len();
        if self.dstar.is_some() {
            self.deferred.extend(changes);
            // Bounded by the grid: past one change per cell a fresh search costs no
            // more than the repair, and gives the same path.
            if self.deferred.len() > self.map.grid().len() {
                self.dstar = None;
                self.deferred = Vec::new();
            }
        }
        self.pending_changes += n;
        n
    }

    /// Static cells changed (`true` = now an obstacle): updates the map locally and
    /// feeds the changed edges to D* Lite. Returns how many edges changed.
    pub fn apply_static(&mut self, changes: &[(Cell, bool)]) -> usize {
        let ch = self.map.apply_static(changes);
        self.feed(ch)
    }

    /// Replaces the moving obstacles, predicted from time `now_s`. Returns how many
    /// edges changed.
    pub fn set_moving(&mut self, tracked: Vec<TrackedObstacle>, now_s: f64) -> usize {
        let s = self.map.grid().cell_size();
        let layer = {
            let ring = PlanningMap::ring_cost(&self.params.cost, s);
            DynamicLayer::build(
                self.map.grid(),
                &tracked,
                now_s,
                &self.params.separation,
                &ring,
            )
        };
        self.tracked = tracked;
        self.dynamic_time_s = now_s;
        let ch = self.map.set_dynamic(layer);
        self.feed(ch)
    }

    /// Whether the leg `a -> b` passes eq. 4.6 against static obstacles and stays out of
    /// every moving obstacle's blocking zone.
    pub fn leg_is_clear(&self, a: Point, b: Point) -> bool {
        leg_clear(&self.map, a, b)
    }

    /// Plans a detour for `query` (Algorithm 2 steps 7-8): for each rejoin candidate in
    /// turn, D* Lite from the lead's cell (repaired incrementally when the goal is the
    /// one already searched for), critical nodes, Bezier smoothing, and the collision
    /// check; a failing corner is tightened toward its node, then the band around the
    /// offending obstacle is widened and D* Lite repairs the path, up to
    /// `max_attempts` times. Returns the outcome and the work done.
    pub fn plan(&mut self, query: &DetourQuery) -> (ReplanOutcome, ReplanStats) {
        let mut stats = ReplanStats {
            edge_changes: std::mem::take(&mut self.pending_changes),
            ..Default::default()
        };
        let grid_len = self.map.grid().len();
        let Some(start_cell) = self.map.grid().cell_at(query.lead) else {
            return (
                ReplanOutcome::Unsafe(UnsafeReason::LeadBlocked { lead: query.lead }),
                stats,
            );
        };
        let margin = self.params.collision.margin_m;
        if !self.map.grid().is_free(start_cell)
            || !lead_leg_ok(&self.map, query.position, query.lead, margin)
        {
            return (
                ReplanOutcome::Unsafe(UnsafeReason::LeadBlocked { lead: query.lead }),
                stats,
            );
        }
        // A detour starts where the UAV is (or where it leaves the route): inside a
        // moving obstacle's separation radius there, the collision check fails every
        // candidate at s = 0, so none is searched.
        let grid = self.map.grid();
        if let Some(dc) = self
            .map
            .dynamic()
            .get(grid.index(grid.nearest_cell(query.position)))
            && dc.violation_m > 0.0
        {
            let failure = CollisionFailure {
                s: 0.0,
                point: query.position,
                piece: 0,
                clearance_m: -(dc.violation_m as f64),
                r_safe_m: 0.0,
                obstacle: None,
                moving: true,
            };
            return (
                ReplanOutcome::Unsafe(UnsafeReason::CollisionCheck { failure }),
                stats,
            );
        }
        let start = self.map.grid().index(start_cell);
        // A candidate D* Lite cannot reach costs a search of everything that reaches
        // it; when the start lies in a small enclosed part of the graph (boxed in by
        // moving obstacles, say), the few cells it reaches rule those candidates out.
        // A quarter of the map: on the orchard (9600 cells) the start's part was just
        // over 1000 cells where every search failed, and a flood costs a small part of
        // a search.
        let limit = (grid_len / 4).clamp(1024, 16384);
        let enclosed = reachable_within(self.map.cost(), start, limit);
        let mut last_failure = None;
        let mut tried = 0;
        for (ci, cand) in query.candidates.iter().enumerate() {
            let Some(goal_cell) = self.map.grid().cell_at(cand.point) else {
                continue;
            };
            if !self.map.is_open(goal_cell) || !leg_clear(&self.map, cand.point, cand.exit) {
                continue;
            }
            tried += 1;
            let goal = self.map.grid().index(goal_cell);
            if enclosed
                .as_ref()
                .is_some_and(|r| r[goal / 64] >> (goal % 64) & 1 == 0)
            {
                continue;
            }
            debug_assert!(goal < grid_len);
            let cost = self.map.cost();
            match self.dstar.as_mut() {
                Some(d) if d.goal() == goal => {
                    let changes = std::mem::take(&mut self.deferred);
                    if d.update_or_restart(cost, start, &changes) == Strategy::Restart {
                        stats.fresh_searches += 1;
                    }
                }
                Some(d) => {
                    self.deferred.clear();
                    d.reset(cost, start, goal);
                    stats.fresh_searches += 1;
                }
                None => {
                    self.deferred.clear();
                    self.dstar = Some(DStarLite::new(cost, start, goal));
                    stats.fresh_searches += 1;
                }
            }
            for attempt in 1..=self.params.max_attempts.max(1) {
                let Some(dstar) = self.dstar.as_mut() else {
                    break;
                };
                let cost = self.map.cost();
                let Some(grid_cost) = dstar.compute_shortest_path(cost) else {
                    break;
                };
                let Some(path) = dstar.path(cost) else { break };
                stats.dstar = add_stats(stats.dstar, dstar.take_stats());
                match self.shape(query, cand, &path) {
                    Ok((critical_nodes, smoothed, check)) => {
                        let grid = self.map.grid();
                        let detour = Detour {
                            candidate: ci,
                            cells: path.iter().map(|&i| grid.cell(i)).collect(),
                            grid_cost,
                            critical_nodes,
                            smoothed,
                            check,
                            attempts: attempt,
                        };
                        return (ReplanOutcome::Planned(Box::new(detour)), stats);
                    }
                    Err(failure) => {
                        // Widen the band around the offending obstacle; D* Lite repairs.
                        let extra = (failure.r_safe_m - failure.clearance_m).max(0.0)
                            + 0.5 * self.map.grid().cell_size();
                        let changes = match failure.obstacle {
                            Some(o) if !failure.moving => self.map.widen_around(o, extra),
                            _ => Vec::new(),
                        };
                        let no_change = changes.is_empty();
                        if let Some(d) = self.dstar.as_mut()
                            && d.update_or_restart(self.map.cost(), start, &changes)
                                == Strategy::Restart
                        {
                            stats.fresh_searches += 1;
                        }
                        last_failure = Some(failure);
                        if no_change {
                            break;
                        }
                    }
                }
            }
            if let Some(d) = self.dstar.as_mut() {
                stats.dstar = add_stats(stats.dstar, d.take_stats());
            }
        }
        let reason = match last_failure {
            Some(failure) => UnsafeReason::CollisionCheck { failure },
            None => UnsafeReason::NoPath { candidates: tried },
        };
        (ReplanOutcome::Unsafe(reason), stats)
    }

    /// Critical nodes, smoothing with corner tightening, and the collision check for
    /// one grid path.
    fn shape(
        &mut self,
        query: &DetourQuery,
        cand: &Rejoin,
        path: &[usize],
    ) -> Result<(Vec<Point>, Smoothed, CollisionSummary), CollisionFailure> {
        let map = &self.map;
        let grid = map.grid();
        let mut pts: Vec<Point> = Vec::with_capacity(path.len() + 2);
        pts.push(query.lead);
        for &i in path {
            let c = grid.cell_center(grid.cell(i));
            if pts.last().is_none_or(|q| (q - c).norm() > 1e-9) {
                pts.push(c);
            }
        }
        if pts.last().is_none_or(|q| (q - cand.point).norm() > 1e-9) {
            pts.push(cand.point);
        }
        let mut leg = |a: Point, b: Point| leg_clear(map, a, b);
        let critical = smoothing::critical_nodes(&pts, &mut leg);
        let mut nodes = Vec::with_capacity(critical.len() + 2);
        nodes.push(query.position);
        nodes.extend(critical.iter().copied());
        nodes.push(cand.exit);
        smooth_and_check(map, &mut self.smoother, &self.params.collision, nodes)
            .map(|(smoothed, summary)| (critical, smoothed, summary))
    }
}

/// Every vertex reachable from `start` along finite edges (a bitset by index), when
/// there are at most `limit` of them; `None` when there are more (then the searches
/// decide).
fn reachable_within<G: Graph>(graph: &G, start: usize, limit: usize) -> Option<Vec<u64>> {
    let n = graph.vertex_count();
    let mut seen = vec![0u64; n.div_ceil(64)];
    let mut count = 1;
    let mut stack = vec![start];
    seen[start / 64] |= 1 << (start % 64);
    while let Some(u) = stack.pop() {
        graph.for_each_successor(u, |v, _| {
            if seen[v / 64] >> (v % 64) & 1 == 0 {
                seen[v / 64] |= 1 << (v % 64);
                count += 1;
                stack.push(v);
            }
        });
        if count > limit {
            return None;
        }
    }
    Some(seen)
}

/// Smooths `nodes` and runs the collision check of eq. 4.9-4.12 on the result; a
/// corner that fails is tightened toward its node (Bezier, then an arc of the design
/// radius, then one of the minimum radius) and checked again. Returns the first
/// failure that tightening could not fix.
pub fn smooth_and_check(
    map: &PlanningMap,
    smoother: &mut Smoother,
    collision: &CollisionParams,
    mut nodes: Vec<Point>,
) -> Result<(Smoothed, CollisionSummary), CollisionFailure> {
    let mut leg = |a: Point, b: Point| leg_clear(map, a, b);
    let mut limits: Vec<CornerLimit> = vec![CornerLimit::Free; nodes.len()];
    let mut last = None;
    for _ in 0..3 {
        let smoothed = smoother.smooth(&nodes, &limits, &mut leg);
        let t = &smoothed.trajectory;
        match collision::check(t, map, collision, 0.0, t.length()) {
            Ok(summary) => return Ok((smoothed, summary)),
            Err(f) => {
                // Tighten the corner that failed, if it was a corner.
                let carried = limits_for(&smoothed, &nodes, &limits);
                let tightened = smoothed
                    .corners
                    .iter()
                    .find(|c| c.piece == f.piece)
                    .and_then(|c| {
                        let next = match carried.get(c.node).copied()? {
                            CornerLimit::Free => CornerLimit::ArcDesign,
                            CornerLimit::ArcDesign => CornerLimit::ArcMinimum,
                            CornerLimit::ArcMinimum => return None,
                        };
                        Some((c.node, next))
                    });
                last = Some(f);
                match tightened {
                    Some((node, next)) => {
                        limits = carried;
                        nodes = smoothed.nodes.clone();
                        limits[node] = next;
                    }
                    None => break,
                }
            }
        }
    }
    Err(last.unwrap_or(CollisionFailure {
        s: 0.0,
        point: nodes.first().copied().unwrap_or(Point::origin()),
        piece: 0,
        clearance_m: 0.0,
        r_safe_m: collision.margin_m,
        obstacle: None,
        moving: false,
    }))
}

/// Smooths `nodes` so that the curve keeps `clearance_m` from the static obstacles
/// wherever the polyline does. A Bezier or arc cuts the inside of its corner; where
/// that dips below the clearance (a route wrapping round an obstacle's corner at the
/// margin), the corner's node moves outward along the bisector by the dip, if both of
/// its legs still keep the clearance, and the path is smoothed again (a few rounds).
/// Corners are sampled every 1/16 cell and keep the clearance plus 1e-4 cell.
pub fn smooth_keeping_clearance(
    map: &PlanningMap,
    smoother: &mut Smoother,
    nodes: &[Point],
    clearance_m: f64,
    leg_is_clear: &mut dyn FnMut(Point, Point) -> bool,
) -> Smoothed {
    let grid = map.grid();
    let cell = grid.cell_size();
    let step = cell / 16.0;
    let need = clearance_m * (1.0 - 1e-9);
    // Corners keep a hair more (1e-4 cell): a polyline of the curve, as a log or a
    // validity check draws it, cuts its chords inside by up to that much.
    let want = clearance_m + 1e-4 * cell;
    let mut nodes = nodes.to_vec();
    let mut smoothed = smoother.smooth(&nodes, &[], leg_is_clear);
    for _ in 0..6 {
        let t = &smoothed.trajectory;
        let mut next = smoothed.nodes.clone();
        let mut moved = false;
        for c in &smoothed.corners {
            if c.kind == smoothing::CornerKind::StopTurn || c.node == 0 || c.node + 1 >= next.len()
            {
                continue;
            }
            let Some((_, s0, s1)) = t.piece(c.piece) else {
                continue;
            };
            let dip = t
                .samples(s0, s1, step)
                .iter()
                .map(|smp| map.clearance_m(smp.point))
                .fold(f64::INFINITY, f64::min);
            if dip >= want || !dip.is_finite() {
                continue;
            }
            let (a, p, b) = (next[c.node - 1], next[c.node], next[c.node + 1]);
            let (u, w) = ((p - a), (b - p));
            if u.norm() < 1e-9 || w.norm() < 1e-9 {
                continue;
            }
            let inward = w.normalize() - u.normalize();
            if inward.norm() < 1e-9 {
                continue;
            }
            let q = p - inward.normalize() * (want - dip + 1e-4 * cell);
            let clear = |x: Point, y: Point| map.distance().segment_clear(grid, x, y, need);
            if grid.cell_at(q).is_some() && clear(a, q) && clear(q, b) {
                next[c.node] = q;
                moved = true;
            }
        }
        if !moved {
            break;
        }
        nodes = next;
        smoothed = smoother.smooth(&nodes, &[], leg_is_clear);
    }
    smoothed
}

/// Limits carried over to the smoother's merged node list (a merged node keeps the
/// stricter limit of the nodes it replaced; nodes are matched by position).
fn limits_for(smoothed: &Smoothed, nodes: &[Point], limits: &[CornerLimit]) -> Vec<CornerLimit> {
    smoothed
        .nodes
        .iter()
        .map(|p| {
            nodes
                .iter()
                .position(|q| (q - p).norm() < 1e-12)
                .and_then(|i| limits.get(i).copied())
                .unwrap_or_default()
        })
        .collect()
}

fn add_stats(a: DStarStats, b: DStarStats) -> DStarStats {
    DStarStats {
        expanded: a.expanded + b.expanded,
        vertex_updates: a.vertex_updates + b.vertex_updates,
        rhs_recomputations: a.rhs_recomputations + b.rhs_recomputations,
        edge_changes: a.edge_changes + b.edge_changes,
    }
}

/// Eq. 4.6 against static obstacles plus the moving obstacles' blocking zones.
fn leg_clear(map: &PlanningMap, a: Point, b: Point) -> bool {
    let grid = map.grid();
    if safety::check_segment(grid, map.distance(), a, b, map.threshold_m()) != SegmentSafety::Safe {
        return false;
    }
    let dynamic = map.dynamic();
    if dynamic.cells().is_empty() {
        return true;
    }
    supercover(grid, a, b, |x, y| {
        grid.checked_cell(x, y).is_none_or(|c| {
            dynamic
                .get(grid.index(c))
                .is_none_or(|d| d.planning_depth_m <= 0.0)
        })
    })
}

/// The leg from the UAV to the lead point: it must keep the margin, or at least not
/// get closer to the obstacles than the UAV already is (a UAV caught inside the margin
/// may fly out of it).
fn lead_leg_ok(map: &PlanningMap, from: Point, lead: Point, margin: f64) -> bool {
    let grid = map.grid();
    let here = map.clearance_m(from);
    let need = margin.min(here * (1.0 - 1e-9));
    map.distance().segment_clear(grid, from, lead, need) || (from - lead).norm() < 1e-9
}
