//! D* Lite (Koenig and Likhachev, "D* Lite", AAAI 2002), the optimised version of its
//! Figure 4: the key modifier `km` for a moving start, and a priority queue with
//! `U.Insert`, `U.Update` and `U.Remove`.
//!
//! The search runs backward, from the goal to the start: `g(s)` estimates the cost from
//! `s` to the goal and `rhs(s)` is its one-step lookahead,
//! `rhs(s) = min over s' in Succ(s) of c(s, s') + g(s')`. After a batch of edge-cost
//! changes only the vertices whose `rhs` changes are put back on the queue, and
//! [`DStarLite::compute_shortest_path`] repairs `g` where it matters for the start.
//!
//! A repair is cheap when the change lies near the start, and dearer than a fresh
//! search when it lies near the goal, the root of the tree: most of the tree then rests
//! on it and every vertex of that part is raised and settled again.
//! [`DStarLite::update_or_restart`] (and [`DStarLite::repair`]) counts, from the search
//! state alone, the vertices the changes invalidate ([`DStarLite::invalidated`]) and
//! starts afresh when they are more than [`RESTART_SHARE`] of the tree; the fresh
//! search is then the incremental state for the next change. The choice depends on
//! nothing but the search state and the changes, so it is deterministic.
//!
//! The core is generic over a [`Graph`] (successors and predecessors with costs, and a
//! heuristic) passed in as a value on every call, so a hand-made graph can test it and
//! the grid cost of eq. 4.1-4.2 ([`super::cost::EnhancedCost`]) can drive it. Memory is
//! dense: one 24-byte record per vertex (`g`, `rhs`, generation stamp, whether queued)
//! and an indexed binary heap whose places are kept apart (4 bytes per vertex), so a
//! 1000 x 1000 grid costs 28 MB and no hashing (and 8 MB more of scratch once
//! [`DStarLite::invalidated`] has run, 4 MB once [`DStarLite::path`] has: the
//! position of each vertex of the path it keeps).
//! [`DStarLite::reset`] starts a new search in O(1) by bumping the generation stamp.
//!
//! Ties are broken deterministically: the queue orders by key, then by vertex index; a
//! path follows, from each vertex, the first successor (in the graph's enumeration
//! order) minimising `c + g`. Once [`DStarLite::compute_shortest_path`] has returned,
//! every vertex on that path holds its exact cost to the goal, so the path does not
//! depend on the history of changes: an incremental repair returns the same path, bit
//! for bit, as a fresh search on the final costs.

use std::cmp::Ordering;
use std::sync::{Mutex, MutexGuard, PoisonError};

/// A directed graph with non-negative edge costs over vertices `0..vertex_count()`.
///
/// Preconditions, in the tone of the `pathfinding` crate:
/// - Only edges that exist are enumerated, with a finite cost `>= 0`; an infinite cost
///   is "no edge". `for_each_predecessor(v)` must enumerate exactly the `u` for which
///   `for_each_successor(u)` yields `v`, with the same cost.
/// - The heuristic must be consistent: `heuristic(a, a) == 0` and
///   `heuristic(a, c) <= heuristic(a, b) + cost(b, c)` for every edge `(b, c)` (and
///   symmetrically in its first argument); otherwise a longer path may be returned.
///   Returning 0 everywhere is always correct.
pub trait Graph {
    /// Number of vertices; vertices are `0..vertex_count()`.
    fn vertex_count(&self) -> usize;

    /// Calls `f(v, cost)` for every edge `u -> v`, in a fixed order.
    fn for_each_successor<F: FnMut(usize, f64)>(&self, u: usize, f: F);

    /// Calls `f(u, cost)` for every edge `u -> v`, in a fixed order.
    fn for_each_predecessor<F: FnMut(usize, f64)>(&self, v: usize, f: F);

    /// A lower bound on the cost of the cheapest path between `a` and `b`.
    fn heuristic(&self, a: usize, b: usize) -> f64;
}

/// One directed edge whose cost changed, with its cost before and after (infinite when
/// the edge did not, or no longer does, exist). The graph passed with it must already
/// hold the new cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeChange {
    /// Tail of the edge.
    pub from: usize,
    /// Head of the edge.
    pub to: usize,
    /// Cost before the change (`f64::INFINITY` if the edge did not exist).
    pub old_cost: f64,
    /// Cost after the change (`f64::INFINITY` if the edge no longer exists).
    pub new_cost: f64,
}

/// Work counters, cumulative since the last [`DStarLite::reset`] (or
/// [`DStarLite::take_stats`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DStarStats {
    /// Vertices taken off the queue and made consistent or underconsistent.
    pub expanded: usize,
    /// Calls of UpdateVertex.
    pub vertex_updates: usize,
    /// Full recomputations of `rhs` over all successors.
    pub rhs_recomputations: usize,
    /// Edge changes processed.
    pub edge_changes: usize,
}

/// A vertex reached by [`DStarLite::invalidated`]: how many of its supports still stand.
#[derive(Clone, Copy, Debug, Default)]
struct FloodMark {
    stamp: u32,
    supports: u32,
}

/// Per-vertex state; valid only when `stamp` equals the search's generation.
#[derive(Clone, Copy, Debug)]
struct Node {
    g: f64,
    rhs: f64,
    stamp: u32,
    /// Whether the vertex is on the queue (its place there is in `DStarLite::place`).
    queued: bool,
}

const FRESH: Node = Node {
    g: f64::INFINITY,
    rhs: f64::INFINITY,
    stamp: 0,
    queued: false,
};

/// A D* Lite priority key `[min(g, rhs) + h(s_start, s) + km; min(g, rhs)]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Key(pub f64, pub f64);

impl Key {
    const INFINITE: Key = Key(f64::INFINITY, f64::INFINITY);

    #[inline]
    fn cmp(&self, other: &Key) -> Ordering {
        self.0
            .total_cmp(&other.0)
            .then_with(|| self.1.total_cmp(&other.1))
    }

    #[inline]
    fn lt(&self, other: &Key) -> bool {
        self.cmp(other) == Ordering::Less
    }

    /// The test ComputeShortestPath keeps going on (`U.TopKey() <
    /// CalculateKey(s_start)` of the paper), made robust to rounding: whether a queue
    /// whose smallest key is `self` may still hold a vertex whose key, in exact
    /// arithmetic, comes before `start`'s.
    ///
    /// Only the first components are compared, with [`KEY_TIE_TOLERANCE`]: when they
    /// tie within it the loop goes on whatever the second components say. The queue
    /// orders by the rounded first component, so when the top's first component is
    /// within a rounding error of the start's, a vertex behind the top may have a first
    /// component that is a rounding error larger and a smaller second component, and
    /// precede the start in exact arithmetic (scenario 04: a stale top key
    /// `[123923.88155425122; 62754.8]`, the start's `[123923.88155425132; 62518.3]`,
    /// and behind the top an underconsistent vertex on the start's path at
    /// `[123923.8815542513; 60604.1]`). Comparing the second components of a tolerant
    /// tie stops there. Going on is never wrong (the loop only runs a little longer):
    /// a current key ties the start's first component with a larger second component
    /// only if `h(s_start, s) = 0`, so in practice the extra pops are stale keys,
    /// which are only re-keyed.
    #[inline]
    fn may_precede(&self, start: &Key) -> bool {
        if !(self.0.is_finite() && start.0.is_finite()) {
            return self.lt(start);
        }
        self.0 <= start.0 + KEY_TIE_TOLERANCE * self.0.abs().max(start.0.abs())
    }
}

/// How [`DStarLite::update_or_restart`] took a batch of changes in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Strategy {
    /// The changes went onto the queue; ComputeShortestPath repairs the tree.
    Repair,
    /// They invalidated too much of the tree: the search started afresh on the new
    /// costs.
    Restart,
}

/// Share of the search tree a batch of changes may invalidate before
/// [`DStarLite::update_or_restart`] starts the search afresh instead of repairing:
/// an eighth.
///
/// Why this much: neither way may cost much more than a fresh search. A repair
/// expands every invalidated vertex twice (once to raise it to infinity, once to
/// settle it again) and recomputes the lookahead of its predecessors over all their
/// successors, and the count before it walks the same vertices once more, while a
/// fresh search builds about the tree again, once. If the count and the repair cost
/// `r` fresh expansions per invalidated vertex and the count alone `q`, then with a
/// share `s` the dearest repair costs about `s r` fresh searches and a restart
/// `1 + s q`: the smaller `s`, the closer a restart comes to a fresh search, and the
/// fewer changes are repaired. An eighth keeps both near one fresh search (`r` and
/// `q` as measured in docs/BENCHMARKS.md, issue 19 item 1) and still repairs a wall
/// sensed near the start, safety band included, on the planner's fields
/// (`tests/deferred_edge_changes.rs`).
pub const RESTART_SHARE: f64 = 1.0 / 8.0;

/// Relative tolerance within which two first key components count as equal in
/// [`DStarLite::compute_shortest_path`]'s stopping test: 1e-9.
///
/// Why: path costs are sums of real edge costs (`sqrt 2` on diagonals, energies, the
/// safety cost) added in different orders along different paths, and the key
/// modifier `km` sums heuristic values; keys that are equal in exact arithmetic, which
/// on an open grid is the common case (every vertex on an octile-shortest path from
/// the start has the start's first key component), then differ by a few units in the
/// last place. Stopping on such a key can leave vertices on the start's path
/// inconsistent: a wrong cost and no path. Rounding errors stay below `n * 2^-53`
/// relative for sums of `n` terms, far under 1e-9 for any grid this crate plans on,
/// while keys that truly differ differ by at least a fraction of an edge cost.
pub const KEY_TIE_TOLERANCE: f64 = 1e-9;

/// A queue entry: the key's two components as integers that order as
/// `f64::total_cmp` orders the values (the same map `total_cmp` applies on every
/// call, applied once here), then the vertex, so that comparing two entries compares
/// three integers. The order is exactly [`Key::cmp`]'s, then the vertex index.
#[derive(Clone, Copy, Debug)]
struct Entry {
    k0: i64,
    k1: i64,
    vertex: u32,
}

/// The bits of `x` as an integer whose order is `f64::total_cmp`'s; its own inverse.
#[inline]
fn total_order_bits(x: i64) -> i64 {
    x ^ (((x >> 63) as u64) >> 1) as i64
}

impl Entry {
    #[inline]
    fn new(key: Key, vertex: usize) -> Self {
        Self {
            k0: total_order_bits(key.0.to_bits() as i64),
            k1: total_order_bits(key.1.to_bits() as i64),
            vertex: vertex as u32,
        }
    }

    /// The key, bit for bit as it was given to [`Entry::new`].
    #[inline]
    fn key(&self) -> Key {
        Key(
            f64::from_bits(total_order_bits(self.k0) as u64),
            f64::from_bits(total_order_bits(self.k1) as u64),
        )
    }

    #[inline]
    fn before(&self, other: &Entry) -> bool {
        (self.k0, self.k1, self.vertex) < (other.k0, other.k1, other.vertex)
    }
}

/// The last path [`DStarLite::path`] returned, and from where on it still holds.
#[derive(Clone, Debug, Default)]
struct PathCache {
    /// The path, start first, goal last.
    cells: Vec<usize>,
    /// `best[k]`: `c + g` of the step from `cells[k]` to `cells[k + 1]`, as found.
    best: Vec<f64>,
    /// Index in `cells` of each of its vertices (stale for the others: a position
    /// counts only where `cells` holds the vertex there).
    index: Vec<u32>,
    /// Whether `cells` is a path of the current search at all (false after a reset).
    live: bool,
    /// From this index on, no vertex of `cells` has since had an edge change its cost
    /// or a successor change its `g`, so each still goes on to the next: following
    /// the path from any of them gives the rest of `cells`.
    clean_from: usize,
}

/// [`PathCache`] behind a lock, so that [`DStarLite::path`] can keep it through
/// `&self` while the search stays `Sync` (the planner is shared in an `Arc`); the
/// lock is taken once per path, and never while the search is being mutated
/// (`get_mut`).
#[derive(Debug, Default)]
struct SharedPathCache(Mutex<PathCache>);

impl SharedPathCache {
    fn lock(&self) -> MutexGuard<'_, PathCache> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }

    #[inline]
    fn get_mut(&mut self) -> &mut PathCache {
        self.0.get_mut().unwrap_or_else(PoisonError::into_inner)
    }
}

impl Clone for SharedPathCache {
    fn clone(&self) -> Self {
        Self(Mutex::new(self.lock().clone()))
    }
}

impl PathCache {
    #[inline]
    fn position(&self, v: usize) -> Option<usize> {
        let k = *self.index.get(v)? as usize;
        (self.cells.get(k) == Some(&v)).then_some(k)
    }

    /// `v`'s choice of successor may have changed (an edge out of it changed).
    #[inline]
    fn touch(&mut self, v: usize) {
        if self.live
            && let Some(k) = self.position(v)
        {
            self.clean_from = self.clean_from.max(k + 1);
        }
    }

    /// `g(s)` changed, and `c(v, s) + g(s)` is now `value`: `v`'s choice may change if
    /// `s` was it, or if `s` now ties or beats it (a tie goes to the first successor
    /// enumerated, so it counts too). While `v` is not touched, the step it chose
    /// keeps its `c + g`, so `best` stays the value to beat.
    #[inline]
    fn touch_by(&mut self, v: usize, s: usize, value: f64) {
        if self.live
            && let Some(k) = self.position(v)
            && k + 1 < self.cells.len()
            && (self.cells[k + 1] == s || value <= self.best[k])
        {
            self.clean_from = self.clean_from.max(k + 1);
        }
    }
}

/// Incremental shortest paths from a moving start to a fixed goal (D* Lite).
///
/// Typical use, as in the paper's main loop:
/// 1. [`DStarLite::new`] (Initialize), then [`DStarLite::compute_shortest_path`];
/// 2. follow [`DStarLite::path`];
/// 3. when the start moved and costs changed: [`DStarLite::move_start`],
///    [`DStarLite::update_edges`] with every changed edge, then
///    [`DStarLite::compute_shortest_path`] again ([`DStarLite::repair`] does all three).
#[derive(Clone, Debug)]
pub struct DStarLite {
    nodes: Vec<Node>,
    heap: Vec<Entry>,
    /// Index in `heap` of each queued vertex (stale for the others): apart from
    /// `nodes` so that moving entries in the heap touches 4 bytes per vertex, not 24.
    place: Vec<u32>,
    generation: u32,
    start: usize,
    last: usize,
    goal: usize,
    km: f64,
    stats: DStarStats,
    /// Vertices with a finite `g`: the search tree rooted at the goal.
    settled: usize,
    /// Since the last reset the start has not moved and no edge changed: every key on
    /// the queue is then current and no vertex was ever raised, so an expansion need
    /// not update a predecessor whose `rhs` it did not lower (a fresh search is A*).
    pure: bool,
    /// Scratch of [`DStarLite::invalidated`], valid where `stamp` equals
    /// `flood_generation`.
    flood: Vec<FloodMark>,
    flood_generation: u32,
    flood_stack: Vec<usize>,
    /// What [`DStarLite::path`] can reuse; written by `path` (hence the lock), marked
    /// by whatever changes a `g` or an edge.
    path_cache: SharedPathCache,
}

impl DStarLite {
    /// Initialize of the paper: an empty queue except for the goal, `km = 0`.
    /// `start` and `goal` must be vertices of `graph`.
    pub fn new<G: Graph>(graph: &G, start: usize, goal: usize) -> Self {
        let mut d = Self {
            nodes: Vec::new(),
            heap: Vec::new(),
            place: Vec::new(),
            generation: 0,
            start,
            last: start,
            goal,
            km: 0.0,
            stats: DStarStats::default(),
            settled: 0,
            pure: true,
            flood: Vec::new(),
            flood_generation: 0,
            flood_stack: Vec::new(),
            path_cache: SharedPathCache::default(),
        };
        d.reset(graph, start, goal);
        d
    }

    /// Starts a new search to a (possibly different) goal, reusing the memory: O(1)
    /// apart from growing to a larger graph.
    pub fn reset<G: Graph>(&mut self, graph: &G, start: usize, goal: usize) {
        let n = graph.vertex_count();
        if self.nodes.len() < n {
            self.nodes.resize(n, FRESH);
            self.place.resize(n, 0);
        }
        if self.generation == u32::MAX {
            self.nodes.iter_mut().for_each(|x| x.stamp = 0);
            self.generation = 0;
        }
        self.generation += 1;
        self.heap.clear();
        self.start = start;
        self.last = start;
        self.goal = goal;
        self.km = 0.0;
        self.stats = DStarStats::default();
        self.settled = 0;
        self.path_cache.get_mut().live = false;
        self.pure = true;
        let h = graph.heuristic(start, goal);
        self.node_mut(goal).rhs = 0.0;
        self.insert(goal, Key(h, 0.0));
    }

    /// The start vertex the search serves.
    pub fn start(&self) -> usize {
        self.start
    }

    /// The goal vertex.
    pub fn goal(&self) -> usize {
        self.goal
    }

    /// The key modifier `km`: the heuristic distance the start has moved, summed.
    pub fn km(&self) -> f64 {
        self.km
    }

    /// Counters since the last reset.
    pub fn stats(&self) -> DStarStats {
        self.stats
    }

    /// Returns the counters and zeroes them.
    pub fn take_stats(&mut self) -> DStarStats {
        std::mem::take(&mut self.stats)
    }

    /// `g(v)`: the cost from `v` to the goal as far as the search knows it (exact for
    /// every vertex after the start on the current path once `compute_shortest_path`
    /// returned; the start itself may keep `g > rhs`, its cost being `rhs`).
    #[inline]
    pub fn g(&self, v: usize) -> f64 {
        self.node(v).g
    }

    /// `rhs(v)`, the one-step lookahead of `g`.
    #[inline]
    pub fn rhs(&self, v: usize) -> f64 {
        self.node(v).rhs
    }

    /// Number of vertices on the queue.
    pub fn queue_len(&self) -> usize {
        self.heap.len()
    }

    #[inline]
    fn node(&self, v: usize) -> Node {
        let n = self.nodes[v];
        if n.stamp == self.generation { n } else { FRESH }
    }

    #[inline]
    fn node_mut(&mut self, v: usize) -> &mut Node {
        let generation = self.generation;
        let n = &mut self.nodes[v];
        if n.stamp != generation {
            *n = Node {
                stamp: generation,
                ..FRESH
            };
        }
        n
    }

    #[inline]
    fn calculate_key<G: Graph>(&self, graph: &G, v: usize) -> Key {
        let n = self.node(v);
        let m = n.g.min(n.rhs);
        Key(m + graph.heuristic(self.start, v) + self.km, m)
    }

    /// Moves the start to `new_start` (the robot moved): `km += h(s_last, s_start)`
    /// as in the paper, so the keys already on the queue stay valid lower bounds.
    pub fn move_start<G: Graph>(&mut self, graph: &G, new_start: usize) {
        if new_start == self.start {
            return;
        }
        self.start = new_start;
        self.pure = false;
        self.km += graph.heuristic(self.last, self.start);
        self.last = self.start;
    }

    /// Processes a batch of changed edges (the loop over "all directed edges (u, v)
    /// with changed edge costs" of the paper's main procedure). `graph` must already
    /// hold the new costs. Call [`DStarLite::move_start`] first if the start moved,
    /// then [`DStarLite::compute_shortest_path`].
    pub fn update_edges<G: Graph>(&mut self, graph: &G, changes: &[EdgeChange]) {
        for ch in changes {
            self.stats.edge_changes += 1;
            let (u, v) = (ch.from, ch.to);
            if u == self.goal || ch.old_cost == ch.new_cost {
                continue;
            }
            self.path_cache.get_mut().touch(u);
            let gv = self.node(v).g;
            if ch.old_cost > ch.new_cost {
                let cand = ch.new_cost + gv;
                let n = self.node_mut(u);
                if cand < n.rhs {
                    n.rhs = cand;
                }
            } else if self.node(u).rhs == ch.old_cost + gv {
                self.recompute_rhs(graph, u);
            }
            self.pure = false;
            self.update_vertex(graph, u);
        }
    }

    /// [`DStarLite::move_start`], then either [`DStarLite::update_edges`] or, when the
    /// changes invalidate more than [`RESTART_SHARE`] of the search tree, a fresh
    /// search on the new costs (see [`DStarLite::update_or_restart`]), then
    /// [`DStarLite::compute_shortest_path`]; returns the new cost from the start, `None`
    /// when the goal is unreachable. Either way the cost and the path are those of a
    /// fresh search.
    pub fn repair<G: Graph>(
        &mut self,
        graph: &G,
        new_start: usize,
        changes: &[EdgeChange],
    ) -> Option<f64> {
        self.update_or_restart(graph, new_start, changes);
        self.compute_shortest_path(graph)
    }

    /// Takes in a batch of changed edges the cheaper way, judged from the search state
    /// alone: moves the start to `new_start`, counts the vertices of the search tree
    /// the changes invalidate ([`DStarLite::invalidated`]), and feeds the changes to
    /// the queue ([`DStarLite::update_edges`]) when they are at most
    /// [`RESTART_SHARE`] of the tree, or else starts the search afresh from
    /// `new_start` ([`DStarLite::reset`], keeping the counters). Call
    /// [`DStarLite::compute_shortest_path`] next. `graph` must already hold the new
    /// costs.
    ///
    /// Both ways end, after ComputeShortestPath, on the same cost and path bit for bit
    /// (see the module docs), so the choice changes only the work done.
    pub fn update_or_restart<G: Graph>(
        &mut self,
        graph: &G,
        new_start: usize,
        changes: &[EdgeChange],
    ) -> Strategy {
        self.move_start(graph, new_start);
        let limit = (self.settled as f64 * RESTART_SHARE) as usize;
        if self.invalidated(graph, changes, limit) <= limit {
            self.update_edges(graph, changes);
            return Strategy::Repair;
        }
        let stats = DStarStats {
            edge_changes: self.stats.edge_changes + changes.len(),
            ..self.stats
        };
        let goal = self.goal;
        self.reset(graph, new_start, goal);
        self.stats = stats;
        Strategy::Restart
    }

    /// Number of settled vertices a repair of `changes` raises, counted up to
    /// `limit + 1` (then it stops): those whose every least-cost successor (a
    /// *support*: `c(v, s) + g(s) == rhs(v)`) is lost, because the edge to it got
    /// dearer or it is raised itself, as far as their keys come before the start's (a
    /// repair stops at the start's key). A vertex with a second support left keeps
    /// its cost, as UpdateVertex would find. Reads the state as it is before
    /// [`DStarLite::update_edges`], with `graph` holding the new costs; edges that got
    /// cheaper count nothing (their repair expands only vertices that get cheaper, each
    /// once, as a fresh search would).
    ///
    /// Counting is Kahn's: each vertex reached keeps how many of its supports are
    /// still standing, and is raised when that reaches 0, so the result does not
    /// depend on the order of the walk.
    pub fn invalidated<G: Graph>(
        &mut self,
        graph: &G,
        changes: &[EdgeChange],
        limit: usize,
    ) -> usize {
        let n = graph.vertex_count();
        if self.flood.len() < n {
            self.flood.resize(n, FloodMark::default());
        }
        if self.flood_generation == u32::MAX {
            self.flood.iter_mut().for_each(|m| m.stamp = 0);
            self.flood_generation = 0;
        }
        self.flood_generation += 1;
        let mark = self.flood_generation;
        let (start, goal) = (self.start, self.goal);
        let s = self.node(start);
        let start_cost = s.g.min(s.rhs);
        // The start's first key component, with the tolerance of the stopping test.
        let bound = start_cost + KEY_TIE_TOLERANCE * start_cost;
        let (nodes, generation) = (&self.nodes, self.generation);
        let state = |v: usize| {
            let x = nodes[v];
            if x.stamp == generation {
                (x.g, x.rhs)
            } else {
                (f64::INFINITY, f64::INFINITY)
            }
        };
        // A settled vertex the repair may reach, with its lookahead.
        let reachable = |v: usize| {
            let (g, rhs) = state(v);
            (v != goal && g.is_finite() && g + graph.heuristic(start, v) <= bound).then_some(rhs)
        };
        let supports = |v: usize, rhs: f64| {
            let mut k = 0;
            graph.for_each_successor(v, |s, c| k += u32::from(c + state(s).0 == rhs));
            k
        };
        let flood = &mut self.flood;
        let raised = &mut self.flood_stack;
        raised.clear();
        for ch in changes {
            let u = ch.from;
            // The support test before the heuristic, as below.
            if ch.new_cost > ch.old_cost
                && flood[u].stamp != mark
                && state(u).1 == ch.old_cost + state(ch.to).0
                && let Some(rhs) = reachable(u)
            {
                // Counted on the new costs: the dearer edges support nothing.
                let k = supports(u, rhs);
                flood[u] = FloodMark {
                    stamp: mark,
                    supports: k,
                };
                if k == 0 {
                    raised.push(u);
                }
            }
        }
        let mut count = 0;
        while let Some(w) = raised.pop() {
            count += 1;
            if count > limit {
                break;
            }
            let gw = state(w).0;
            graph.for_each_predecessor(w, |p, c| {
                // Whether w supports p first: cheaper than the heuristic, and most
                // predecessors rest on another vertex.
                if state(p).1 != c + gw {
                    return;
                }
                let Some(rhs) = reachable(p) else { return };
                let m = &mut flood[p];
                if m.stamp != mark {
                    // Reached first now: none of its other supports was raised yet
                    // (that would have reached it), so w is one of the k standing.
                    *m = FloodMark {
                        stamp: mark,
                        supports: supports(p, rhs),
                    };
                }
                m.supports -= 1;
                if m.supports == 0 {
                    raised.push(p);
                }
            });
        }
        count
    }

    fn recompute_rhs<G: Graph>(&mut self, graph: &G, u: usize) {
        self.stats.rhs_recomputations += 1;
        let mut best = f64::INFINITY;
        graph.for_each_successor(u, |s, c| {
            let v = c + self.node(s).g;
            if v < best {
                best = v;
            }
        });
        self.node_mut(u).rhs = best;
    }

    fn update_vertex<G: Graph>(&mut self, graph: &G, u: usize) {
        self.stats.vertex_updates += 1;
        let n = self.node(u);
        let queued = n.queued;
        if n.g != n.rhs {
            let key = self.calculate_key(graph, u);
            if queued {
                self.update(u, key);
            } else {
                self.insert(u, key);
            }
        } else if queued {
            self.remove(u);
        }
    }

    /// The predecessor loop of an overconsistent expansion of `u` (now `g(u) = gu`)
    /// in a pure search: `rhs(p) = min(rhs(p), c(p, u) + gu)`, then UpdateVertex on
    /// the predecessors it lowered, the others being left as they are (on a pure
    /// search UpdateVertex would re-key an unchanged vertex to the key it already
    /// has). A pure search never raises a vertex, so `g(p) >= rhs(p)` throughout: a
    /// lowered `p` is inconsistent and its key is `[rhs + h(s_start, p) + km; rhs]`,
    /// smaller than the one it had on the queue, if any. This is
    /// the general loop's UpdateVertex, unfolded, with the same arithmetic.
    #[inline]
    fn lower_predecessors<G: Graph>(&mut self, graph: &G, u: usize, gu: f64) {
        let (goal, start, km, generation) = (self.goal, self.start, self.km, self.generation);
        graph.for_each_predecessor(u, |p, c| {
            if p == goal {
                return;
            }
            let cand = c + gu;
            let pn = &mut self.nodes[p];
            if pn.stamp != generation {
                *pn = Node {
                    stamp: generation,
                    ..FRESH
                };
            }
            if cand < pn.rhs {
                debug_assert!(pn.g > cand);
                pn.rhs = cand;
                let queued = pn.queued;
                self.stats.vertex_updates += 1;
                let key = Key(cand + graph.heuristic(start, p) + km, cand);
                if queued {
                    let at = self.place[p] as usize;
                    self.heap[at] = Entry::new(key, p);
                    self.sift_up(at);
                } else {
                    self.insert(p, key);
                }
            }
        });
    }

    /// ComputeShortestPath of the optimised version. Returns the cost from the start,
    /// `rhs(start)`, when the goal is reachable, `None` otherwise.
    pub fn compute_shortest_path<G: Graph>(&mut self, graph: &G) -> Option<f64> {
        if self.pure {
            // Its expansions do not mark the last path (to keep them lean): drop it.
            self.path_cache.get_mut().live = false;
        }
        while let Some(top) = self.heap.first().copied() {
            // CalculateKey(s_start), with h(s_start, s_start) = 0 (a precondition).
            let s = self.node(self.start);
            let m = s.g.min(s.rhs);
            let start_key = Key(m + self.km, m);
            let k_old = top.key();
            if !(k_old.may_precede(&start_key) || s.rhs > s.g) {
                break;
            }
            let u = top.vertex as usize;
            // A pure search's keys are current.
            let k_new = if self.pure {
                k_old
            } else {
                self.calculate_key(graph, u)
            };
            let n = self.node(u);
            if k_old.lt(&k_new) {
                self.update(u, k_new);
            } else if n.g > n.rhs {
                self.stats.expanded += 1;
                if n.g == f64::INFINITY {
                    self.settled += 1;
                }
                let gu = n.rhs;
                self.node_mut(u).g = gu;
                self.remove(u);
                let goal = self.goal;
                if self.pure {
                    self.lower_predecessors(graph, u, gu);
                } else {
                    graph.for_each_predecessor(u, |p, c| {
                        // g(u) changed: p's choice of successor may change.
                        self.path_cache.get_mut().touch_by(p, u, c + gu);
                        if p != goal {
                            let cand = c + gu;
                            let pn = self.node_mut(p);
                            if cand < pn.rhs {
                                pn.rhs = cand;
                            }
                        }
                        self.update_vertex(graph, p);
                    });
                }
            } else {
                self.stats.expanded += 1;
                self.settled -= 1;
                let g_old = n.g;
                self.node_mut(u).g = f64::INFINITY;
                let goal = self.goal;
                graph.for_each_predecessor(u, |p, c| {
                    self.path_cache.get_mut().touch_by(p, u, f64::INFINITY);
                    if self.node(p).rhs == c + g_old && p != goal {
                        self.recompute_rhs(graph, p);
                    }
                    self.update_vertex(graph, p);
                });
                // s = u itself: rhs(u) does not depend on g(u).
                self.update_vertex(graph, u);
            }
        }
        // As in the paper's main loop, the start may be left overconsistent
        // (g > rhs): rhs(start) is its cost.
        let r = self.node(self.start).rhs;
        r.is_finite().then_some(r)
    }

    /// The current least-cost path from the start to the goal, both included, found by
    /// following from each vertex the first successor minimising `c + g`; `None` when
    /// the goal is unreachable. Call after [`DStarLite::compute_shortest_path`], with
    /// `graph` holding the costs the search was given (every change fed in).
    ///
    /// The last path returned is kept: where the walk reaches a vertex of it from
    /// which nothing it rests on has changed since (no edge of those vertices, no `g`
    /// of their successors), the rest of it is taken as it is, which is what following
    /// it would give. So after a repair near the start only the part from the start
    /// to past the change is walked.
    pub fn path<G: Graph>(&self, graph: &G) -> Option<Vec<usize>> {
        let mut out = vec![self.start];
        if !self.node(self.start).rhs.is_finite() {
            return None;
        }
        let mut cache = self.path_cache.lock();
        let clean_from = cache.live.then_some(cache.clean_from);
        let mut best_of = Vec::new();
        let mut at = self.start;
        let limit = graph.vertex_count();
        while at != self.goal {
            if let Some(from) = clean_from
                && let Some(k) = cache.position(at)
                && k >= from
            {
                out.extend_from_slice(&cache.cells[k + 1..]);
                best_of.extend_from_slice(&cache.best[k..]);
                break;
            }
            let mut best = f64::INFINITY;
            let mut next = usize::MAX;
            graph.for_each_successor(at, |s, c| {
                let v = c + self.node(s).g;
                if v < best {
                    best = v;
                    next = s;
                }
            });
            if next == usize::MAX || !best.is_finite() || out.len() > limit {
                return None;
            }
            out.push(next);
            best_of.push(best);
            at = next;
        }
        let cache = &mut *cache;
        if cache.index.len() < limit {
            cache.index.resize(limit, 0);
        }
        for (k, &v) in out.iter().enumerate() {
            cache.index[v] = k as u32;
        }
        cache.cells.clone_from(&out);
        cache.best = best_of;
        cache.live = true;
        cache.clean_from = 0;
        Some(out)
    }

    // ----- the priority queue U: an indexed binary min-heap -----

    /// Smallest key on the queue (`[inf; inf]` when empty): U.TopKey().
    pub fn top_key(&self) -> Key {
        self.heap.first().map_or(Key::INFINITE, Entry::key)
    }

    fn insert(&mut self, v: usize, key: Key) {
        self.node_mut(v).queued = true;
        let at = self.heap.len();
        self.heap.push(Entry::new(key, v));
        self.sift_up(at);
    }

    fn update(&mut self, v: usize, key: Key) {
        let at = self.place[v] as usize;
        let old = self.heap[at].key();
        self.heap[at] = Entry::new(key, v);
        if key.lt(&old) {
            self.sift_up(at);
        } else {
            self.sift_down(at);
        }
    }

    fn remove(&mut self, v: usize) {
        self.node_mut(v).queued = false;
        let at = self.place[v] as usize;
        let Some(last) = self.heap.pop() else {
            return;
        };
        if at < self.heap.len() {
            self.heap[at] = last;
            if at == 0 {
                self.sift_root_down();
            } else {
                self.place[last.vertex as usize] = at as u32;
                self.sift_up(at);
                let p = self.place[last.vertex as usize] as usize;
                self.sift_down(p);
            }
        }
    }

    fn sift_up(&mut self, mut at: usize) {
        let e = self.heap[at];
        while at > 0 {
            let parent = (at - 1) / 2;
            if e.before(&self.heap[parent]) {
                self.heap[at] = self.heap[parent];
                self.place[self.heap[at].vertex as usize] = at as u32;
                at = parent;
            } else {
                break;
            }
        }
        self.heap[at] = e;
        self.place[e.vertex as usize] = at as u32;
    }

    /// The child of `at` that comes first, if `at` has children.
    fn smaller_child(&self, at: usize) -> Option<usize> {
        let l = 2 * at + 1;
        let r = l + 1;
        let n = self.heap.len();
        if l >= n {
            None
        } else if r < n && self.heap[r].before(&self.heap[l]) {
            Some(r)
        } else {
            Some(l)
        }
    }

    fn sift_down(&mut self, mut at: usize) {
        let e = self.heap[at];
        while let Some(c) = self.smaller_child(at) {
            if self.heap[c].before(&e) {
                self.heap[at] = self.heap[c];
                self.place[self.heap[at].vertex as usize] = at as u32;
                at = c;
            } else {
                break;
            }
        }
        self.heap[at] = e;
        self.place[e.vertex as usize] = at as u32;
    }

    /// Restores the heap after the last entry was moved to the root (taking the top
    /// off): the hole goes down along the smaller children to a leaf, one comparison
    /// per level, and the entry rises from there (it came from the bottom, so it
    /// rarely rises far).
    fn sift_root_down(&mut self) {
        let e = self.heap[0];
        let mut at = 0;
        while let Some(c) = self.smaller_child(at) {
            self.heap[at] = self.heap[c];
            self.place[self.heap[at].vertex as usize] = at as u32;
            at = c;
        }
        self.heap[at] = e;
        self.sift_up(at);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A directed graph from an edge list, with a zero heuristic.
    struct Edges {
        n: usize,
        edges: Vec<(usize, usize, f64)>,
    }

    impl Graph for Edges {
        fn vertex_count(&self) -> usize {
            self.n
        }
        fn for_each_successor<F: FnMut(usize, f64)>(&self, u: usize, mut f: F) {
            for &(a, b, c) in &self.edges {
                if a == u && c.is_finite() {
                    f(b, c);
                }
            }
        }
        fn for_each_predecessor<F: FnMut(usize, f64)>(&self, v: usize, mut f: F) {
            for &(a, b, c) in &self.edges {
                if b == v && c.is_finite() {
                    f(a, c);
                }
            }
        }
        fn heuristic(&self, _: usize, _: usize) -> f64 {
            0.0
        }
    }

    /// A 5 x 5 8-connected grid without corner cutting (vertex `y * 5 + x`), costs
    /// `cell` and `cell * sqrt 2`, octile heuristic: the smallest setting in which
    /// keys equal in exact arithmetic differ by rounding.
    struct Grid5 {
        free: [bool; 25],
        cell: f64,
    }

    impl Grid5 {
        fn is_free(&self, x: i64, y: i64) -> bool {
            (0..5).contains(&x) && (0..5).contains(&y) && self.free[(y * 5 + x) as usize]
        }

        /// Every edge out of `u` that exists on an obstacle-free grid, with its cost
        /// on this one (infinite when blocked).
        fn edges(&self, u: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
            let (x, y) = ((u % 5) as i64, (u / 5) as i64);
            [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ]
            .into_iter()
            .filter(move |&(dx, dy)| (0..5).contains(&(x + dx)) && (0..5).contains(&(y + dy)))
            .map(move |(dx, dy)| {
                let v = ((y + dy) * 5 + x + dx) as usize;
                let open = self.is_free(x, y)
                    && self.is_free(x + dx, y + dy)
                    && self.is_free(x + dx, y)
                    && self.is_free(x, y + dy);
                let len = if dx != 0 && dy != 0 {
                    std::f64::consts::SQRT_2
                } else {
                    1.0
                };
                (v, if open { len * self.cell } else { f64::INFINITY })
            })
        }

        /// Blocks `cells` and returns every directed edge whose cost changed.
        fn block(&mut self, cells: &[usize]) -> Vec<EdgeChange> {
            let before: Vec<Vec<(usize, f64)>> = (0..25).map(|u| self.edges(u).collect()).collect();
            cells.iter().for_each(|&c| self.free[c] = false);
            let mut out = Vec::new();
            for (u, old) in before.iter().enumerate() {
                for (&(v, old_cost), (_, new_cost)) in old.iter().zip(self.edges(u)) {
                    if old_cost != new_cost {
                        out.push(EdgeChange {
                            from: u,
                            to: v,
                            old_cost,
                            new_cost,
                        });
                    }
                }
            }
            out
        }

        /// Costs to `goal` by Bellman-Ford: the reference.
        fn costs_to(&self, goal: usize) -> Vec<f64> {
            let mut d = vec![f64::INFINITY; 25];
            d[goal] = 0.0;
            for _ in 0..25 {
                for u in 0..25 {
                    for (v, c) in self.edges(u) {
                        d[u] = d[u].min(c + d[v]);
                    }
                }
            }
            d
        }
    }

    impl Graph for Grid5 {
        fn vertex_count(&self) -> usize {
            25
        }
        fn for_each_successor<F: FnMut(usize, f64)>(&self, u: usize, mut f: F) {
            self.edges(u)
                .filter(|e| e.1.is_finite())
                .for_each(|(v, c)| f(v, c));
        }
        fn for_each_predecessor<F: FnMut(usize, f64)>(&self, v: usize, f: F) {
            self.for_each_successor(v, f);
        }
        fn heuristic(&self, a: usize, b: usize) -> f64 {
            let dx = (a % 5).abs_diff(b % 5) as f64;
            let dy = (a / 5).abs_diff(b / 5) as f64;
            (dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)) * self.cell
        }
    }

    /// From vertex 0 to vertex 24 of an open [`Grid5`] with cells of `cell`: at each
    /// step the start moves to `at`, `blocked` cells become obstacles, and the repaired
    /// cost must equal Bellman-Ford's.
    fn replay(cell: f64, steps: &[(usize, &[usize])]) {
        let mut grid = Grid5 {
            free: [true; 25],
            cell,
        };
        let mut d = DStarLite::new(&grid, 0, 24);
        for (i, &(at, blocked)) in steps.iter().enumerate() {
            let changes = grid.block(blocked);
            let cost = d.repair(&grid, at, &changes);
            let want = grid.costs_to(24)[at];
            let got = cost.unwrap_or(f64::INFINITY);
            assert!(
                (got - want).abs() <= 1e-9 * want,
                "step {i} at {at}: {got} instead of {want}"
            );
        }
    }

    /// The queue orders by the rounded first key component. At the last step the top
    /// is a stale key whose first component is a rounding error below the start's and
    /// whose second is larger, and behind it lies an underconsistent vertex on the
    /// start's path whose first component is a rounding error above the start's and
    /// whose second is smaller. A stopping test that counts the first components as
    /// tied and then compares the second ones stops on the top: 1207.1 m instead of
    /// 1500 m.
    #[test]
    fn a_tolerant_tie_of_first_components_does_not_stop_on_the_second() {
        replay(
            500.0,
            &[(0, &[1]), (5, &[]), (6, &[]), (12, &[14, 17]), (13, &[19])],
        );
    }

    /// A strict `U.TopKey() < CalculateKey(s_start)` stops on a key equal to the
    /// start's in exact arithmetic but a rounding error larger: 0.583 instead of 0.641.
    #[test]
    fn a_key_a_rounding_error_after_the_start_is_still_expanded() {
        replay(0.1, &[(0, &[1, 11]), (5, &[8, 17])]);
    }

    #[test]
    fn heap_keeps_order_under_updates_and_removals() {
        let g = Edges {
            n: 64,
            edges: vec![],
        };
        let mut d = DStarLite::new(&g, 0, 63);
        d.remove(63);
        let mut x = 7u64;
        for v in 0..64 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
            d.insert(v, Key((x >> 40) as f64, 0.0));
        }
        for v in (0..64).step_by(3) {
            d.remove(v);
        }
        for v in (1..64).step_by(5) {
            if d.node(v).queued {
                d.update(v, Key(v as f64 * 0.5, 0.0));
            }
        }
        for v in 0..64 {
            if d.node(v).queued {
                assert_eq!(d.heap[d.place[v] as usize].vertex as usize, v);
            }
        }
        let mut last = Key(f64::NEG_INFINITY, 0.0);
        while let Some(top) = d.heap.first().copied() {
            assert!(!top.key().lt(&last));
            last = top.key();
            d.remove(top.vertex as usize);
        }
    }

    /// Entries order as `Key::cmp`, then the vertex, and give their key back bit for
    /// bit, signed zeros, infinities and ties of either component included.
    #[test]
    fn entries_order_as_their_keys_then_their_vertices() {
        let values = [
            f64::NEG_INFINITY,
            -1.5,
            -0.0,
            0.0,
            f64::MIN_POSITIVE,
            1.0,
            1.0 + f64::EPSILON,
            2.5e300,
            f64::INFINITY,
        ];
        let mut entries = Vec::new();
        for (i, &a) in values.iter().enumerate() {
            for &b in &values[i % 3..] {
                for v in [3, 0, 7] {
                    entries.push((Key(a, b), v));
                }
            }
        }
        for &(ka, va) in &entries {
            let ea = Entry::new(ka, va);
            assert_eq!(ea.key().0.to_bits(), ka.0.to_bits());
            assert_eq!(ea.key().1.to_bits(), ka.1.to_bits());
            for &(kb, vb) in &entries {
                let want = ka.cmp(&kb).then(va.cmp(&vb)) == Ordering::Less;
                assert_eq!(
                    ea.before(&Entry::new(kb, vb)),
                    want,
                    "{ka:?} {va} {kb:?} {vb}"
                );
            }
        }
    }

    /// A field of `w x h` cells of 1 m with the given obstacle cells, on the
    /// planner's cost model (eq. 4.1-4.2, octile heuristic).
    fn field(w: u32, h: u32, obstacles: &[(u32, u32)]) -> crate::idstar::planning_map::PlanningMap {
        let mut g = field_model::Grid::new(w, h, 1.0).unwrap();
        for &(x, y) in obstacles {
            g.set_obstacle(field_model::Cell::new(x, y), true);
        }
        crate::idstar::planning_map::PlanningMap::new(
            g,
            &crate::idstar::cost::CostParams::default(),
            &field_model::energy::EnergyModel::default(),
            0.0,
        )
        .unwrap()
    }

    /// One vertex as bits: `g`, `rhs`, and its key when queued.
    type Bits = (u64, u64, Option<(u64, u64)>);

    /// `g`, `rhs` and queue key of every vertex, as bits.
    fn state(d: &DStarLite, n: usize) -> Vec<Bits> {
        (0..n)
            .map(|v| {
                let x = d.node(v);
                let key = x.queued.then(|| {
                    let k = d.heap[d.place[v] as usize].key();
                    (k.0.to_bits(), k.1.to_bits())
                });
                (x.g.to_bits(), x.rhs.to_bits(), key)
            })
            .collect()
    }

    /// The shortcut of a pure search (no UpdateVertex on a predecessor whose `rhs` it
    /// did not lower) leaves every `g`, `rhs` and key as the general loop does.
    #[test]
    fn a_pure_search_ends_in_the_state_of_the_general_loop() {
        let obstacles: Vec<(u32, u32)> = (0..40u32)
            .map(|i| ((i * 7 + 3) % 30, (i * 11 + 5) % 20))
            .collect();
        let map = field(30, 20, &obstacles);
        let cost = map.cost();
        let (start, goal) = (2 * 30 + 1, 17 * 30 + 28);
        let mut pure = DStarLite::new(cost, start, goal);
        let mut general = DStarLite::new(cost, start, goal);
        general.pure = false;
        assert_eq!(
            pure.compute_shortest_path(cost).map(f64::to_bits),
            general.compute_shortest_path(cost).map(f64::to_bits)
        );
        assert_eq!(state(&pure, 600), state(&general, 600));
        assert_eq!(pure.settled, general.settled);
        assert_eq!(pure.path(cost), general.path(cost));
    }

    /// Beside a straight open corridor the tree rooted at the goal is a fan: a cell
    /// blocked next to the start invalidates a few vertices, one next to the goal most
    /// of the tree. Either way the cost and path are a fresh search's. The corridor is
    /// long enough for the few vertices invalidated near the start (11 of 296) to
    /// stay under [`RESTART_SHARE`] of the tree.
    #[test]
    fn a_change_near_the_start_is_repaired_and_one_near_the_goal_restarts() {
        let (w, h) = (300u32, 9u32);
        let (start, goal) = (4 * 300 + 2, 4 * 300 + 297);
        for (cell, want) in [((5, 4), Strategy::Repair), ((294, 4), Strategy::Restart)] {
            let mut map = field(w, h, &[]);
            let mut d = DStarLite::new(map.cost(), start, goal);
            d.compute_shortest_path(map.cost());
            // Kept by `path`: the repair's path reuses what the change left of it.
            let before = d.path(map.cost()).unwrap();
            let changes = map.apply_static(&[(field_model::Cell::new(cell.0, cell.1), true)]);
            let mut other = d.clone();
            assert_eq!(d.update_or_restart(map.cost(), start, &changes), want);
            let got = d.compute_shortest_path(map.cost());
            if want == Strategy::Repair {
                // The change touched the kept path near its start only.
                let cache = d.path_cache.lock();
                assert!(cache.live && cache.clean_from > 0 && cache.clean_from < before.len() / 2);
            }
            // The strategy not taken, for comparison.
            match want {
                Strategy::Repair => other.reset(map.cost(), start, goal),
                Strategy::Restart => other.update_edges(map.cost(), &changes),
            }
            let via_other = other.compute_shortest_path(map.cost());
            let mut fresh = DStarLite::new(map.cost(), start, goal);
            let want_cost = fresh.compute_shortest_path(map.cost());
            assert_eq!(got.map(f64::to_bits), want_cost.map(f64::to_bits));
            assert_eq!(via_other.map(f64::to_bits), want_cost.map(f64::to_bits));
            let path = d.path(map.cost()).unwrap();
            assert_eq!(Some(&path), fresh.path(map.cost()).as_ref());
            assert_eq!(other.path(map.cost()), fresh.path(map.cost()));
        }
    }

    /// On a chain `0 -> 1 -> ... -> 9` (the goal) with a dear bypass `0 -> 9` and a
    /// second way `2 -> 10 -> 3` as cheap as `2 -> 3`: making `k -> k + 1` dearer
    /// raises `0..=k` (and 10 when `k >= 3`), except where the second way still
    /// holds (`2 -> 3`); edges
    /// that got cheaper or that no path rested on raise nothing; the count stops
    /// past the limit.
    #[test]
    fn invalidated_counts_the_vertices_a_repair_raises() {
        let mut edges: Vec<(usize, usize, f64)> = (0..9).map(|k| (k, k + 1, 1.0)).collect();
        edges.extend([(0, 9, 100.0), (2, 10, 0.5), (10, 3, 0.5)]);
        let graph = Edges { n: 11, edges };
        let mut d = DStarLite::new(&graph, 0, 9);
        assert_eq!(d.compute_shortest_path(&graph), Some(9.0));
        // The graph with `from -> to` at `new_cost`, and that change.
        let changed = |from: usize, to: usize, new_cost: f64| {
            let mut g = Edges {
                n: graph.n,
                edges: graph.edges.clone(),
            };
            let e = g
                .edges
                .iter_mut()
                .find(|e| (e.0, e.1) == (from, to))
                .unwrap();
            let old_cost = std::mem::replace(&mut e.2, new_cost);
            let ch = EdgeChange {
                from,
                to,
                old_cost,
                new_cost,
            };
            (g, ch)
        };
        let (g, ch) = changed(8, 9, 5.0);
        assert_eq!(d.invalidated(&g, &[ch], 100), 10, "0..=8 and 10");
        assert_eq!(d.invalidated(&g, &[ch], 4), 5, "stops past the limit");
        let (g, ch) = changed(4, 5, 5.0);
        assert_eq!(d.invalidated(&g, &[ch], 100), 6, "0..=4 and 10");
        let (g, ch) = changed(2, 3, 5.0);
        assert_eq!(d.invalidated(&g, &[ch], 100), 0, "2 -> 10 -> 3 still holds");
        let (g, ch) = changed(8, 9, 0.5);
        assert_eq!(d.invalidated(&g, &[ch], 100), 0, "cheaper");
        let (g, ch) = changed(0, 9, 200.0);
        assert_eq!(d.invalidated(&g, &[ch], 100), 0, "nothing rested on it");
        // Whatever was counted, the repair then raises exactly that many vertices:
        // each raised vertex is expanded twice, once raised and once settled again.
        let (g, ch) = changed(4, 5, 5.0);
        let raised = d.invalidated(&g, &[ch], 100);
        d.take_stats();
        d.update_edges(&g, &[ch]);
        assert_eq!(d.compute_shortest_path(&g), Some(9.0 + 4.0));
        assert_eq!(d.stats().expanded, 2 * raised);
    }
}
