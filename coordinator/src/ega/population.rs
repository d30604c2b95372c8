//! Initial population by random walks (paper 3.4.1, Algorithm 1 step 1).
//!
//! The engine asks the problem for random-walk chromosomes; this file also holds the
//! grid random walk the point-to-point problem walks with: from S, one 8-connected
//! move at a time over free cells of G' (no corner cutting), until D. Departure from
//! the paper, in one line: the walk is biased toward D (an unbiased walk on a
//! 180 x 180 grid needs ~10^5 steps) and loop-erased, so every walk is a simple path.
//!
//! "Toward D" is measured along the grid, not as the crow flies: a move's progress is
//! how much it shortens the geodesic distance to D (one Dijkstra from D per
//! [`RandomWalker`]), per cell moved. A straight-line bias walks into every pocket
//! that opens toward D and then needs thousands of steps to back out of it; the
//! geodesic one never meets a dead end, since from every cell that reaches D some move
//! makes full progress.

use super::{EgaParams, Evaluation, GeneticProblem, Member};
use field_model::grid::MOVES_8;
use field_model::{Cell, Grid};
use rand::RngExt;
use rand::rngs::ChaCha8Rng;

/// Steps of the progress quantisation of [`RandomWalker`]: progress in `[-1, 1]` is
/// rounded to a multiple of `1 / PROGRESS_STEPS`, so the move weights are a table.
const PROGRESS_STEPS: f64 = 256.0;

/// The initial population and what its random walks alone achieved.
pub(crate) struct InitialPopulation<C> {
    pub(crate) members: Vec<Member<C>>,
    pub(crate) random_walk_best: Option<Evaluation>,
}

/// `n` chromosomes: the valid `seeds` (at most `n / 2`) first, the rest random walks.
pub(crate) fn initial_population<P: GeneticProblem>(
    problem: &P,
    params: &EgaParams,
    n: usize,
    seeds: Vec<P::Chromosome>,
    rng: &mut ChaCha8Rng,
) -> InitialPopulation<P::Chromosome> {
    let mut members = Vec::with_capacity(n);
    for c in seeds.into_iter().take(n / 2) {
        if problem.is_valid(&c) {
            let eval = problem.evaluate(&c);
            members.push(Member {
                chromosome: c,
                eval,
            });
        }
    }
    let mut random_walk_best: Option<Evaluation> = None;
    let mut failures = 0usize;
    let max_failures = params.walk_attempts.max(1) * n;
    while members.len() < n && failures < max_failures {
        match problem.random_walk(rng) {
            Some(c) if problem.is_valid(&c) => {
                let eval = problem.evaluate(&c);
                if random_walk_best.is_none_or(|b| super::better(&eval, &b)) {
                    random_walk_best = Some(eval);
                }
                members.push(Member {
                    chromosome: c,
                    eval,
                });
            }
            _ => failures += 1,
        }
    }
    // Fill up with copies if walks failed, so selection has a full population.
    let k = members.len();
    for i in 0..n.saturating_sub(k) {
        if k == 0 {
            break;
        }
        let m = members[i % k].clone();
        members.push(m);
    }
    InitialPopulation {
        members,
        random_walk_best,
    }
}

/// Goal-biased random walks over the free cells of one grid toward one goal: the
/// geodesic distances to the goal, computed once, and the move weights they give.
#[derive(Clone, Debug)]
pub struct RandomWalker {
    goal: Cell,
    width: u32,
    height: u32,
    /// Per cell and move of `MOVES_8`: index into `weights` of the move's quantised
    /// progress, `NO_MOVE` where the move is not legal or the cell does not reach the
    /// goal.
    moves: Vec<[u16; 8]>,
    /// `exp(bias * k / PROGRESS_STEPS)` for `k` in `-PROGRESS_STEPS..=PROGRESS_STEPS`.
    weights: Vec<f64>,
}

/// Marks an illegal move in [`RandomWalker::moves`].
const NO_MOVE: u16 = u16::MAX;

impl RandomWalker {
    /// Walks toward `goal` on `grid` with goal bias `bias` (0 = unbiased; finite, and
    /// at most 700 in size, or the weights of moves away from the goal underflow).
    pub fn new(grid: &Grid, goal: Cell, bias: f64) -> Self {
        let w = grid.width() as i64;
        let legal = legal_moves(grid);
        let distance = geodesic_cells(grid, goal, &legal);
        let k = PROGRESS_STEPS as i64;
        let weights = (-k..=k)
            .map(|i| (bias * i as f64 / PROGRESS_STEPS).exp())
            .collect();
        let mut moves = vec![[NO_MOVE; 8]; grid.len()];
        for (i, m) in moves.iter_mut().enumerate() {
            let here = distance[i];
            if !here.is_finite() {
                continue;
            }
            for (d, (slot, &(dx, dy))) in m.iter_mut().zip(&MOVES_8).enumerate() {
                if legal[i] & (1 << d) == 0 {
                    continue;
                }
                let diagonal = dx != 0 && dy != 0;
                let len = if diagonal {
                    std::f64::consts::SQRT_2
                } else {
                    1.0
                };
                let there = distance[(i as i64 + dy as i64 * w + dx as i64) as usize];
                let progress = ((here - there) / len).clamp(-1.0, 1.0);
                // Round half away from zero, without a libm call.
                let q = progress * PROGRESS_STEPS;
                let q = if q >= 0.0 {
                    (q + 0.5) as i64
                } else {
                    -((0.5 - q) as i64)
                };
                *slot = (q + k) as u16;
            }
        }
        Self {
            goal,
            width: grid.width(),
            height: grid.height(),
            moves,
            weights,
        }
    }

    /// A random walk over free cells of the walker's grid from `start` to the goal:
    /// each step moves to a free 8-neighbour (no corner cutting) with weight
    /// `exp(bias * progress)`, `progress` being the decrease of the geodesic distance
    /// to the goal per cell moved, in `[-1, 1]` (rounded to 1/256). Loops are erased as
    /// they close. Returns the cell path, or `None` when the goal is not reached from
    /// `start` (or `start` is off the grid or blocked) or after `max_steps` moves.
    pub fn walk(&self, start: Cell, max_steps: usize, rng: &mut ChaCha8Rng) -> Option<Vec<Cell>> {
        let goal = self.goal;
        let w = self.width as usize;
        if start.x >= self.width || start.y >= self.height {
            return None;
        }
        let index = |c: Cell| c.y as usize * w + c.x as usize;
        if self.moves[index(start)].iter().all(|&m| m == NO_MOVE) && start != goal {
            return None;
        }
        const OFF_PATH: u32 = u32::MAX;
        let mut path = vec![start];
        // Position of each cell on the current (loop-erased) path, for loop erasure.
        let mut on_path = vec![OFF_PATH; self.moves.len()];
        on_path[index(start)] = 0;
        let mut cur = start;
        for _ in 0..max_steps {
            if cur == goal {
                return Some(path);
            }
            let moves = &self.moves[index(cur)];
            let mut weights = [0.0f64; 8];
            let mut total = 0.0;
            let mut last = None;
            for (k, &m) in moves.iter().enumerate() {
                if m != NO_MOVE {
                    weights[k] = self.weights[m as usize];
                    total += weights[k];
                    last = Some(k);
                }
            }
            let mut pick = last?;
            if !(total > 0.0 && total.is_finite()) {
                return None;
            }
            let mut r = rng.random_range(0.0..total);
            for (k, &m) in moves.iter().enumerate() {
                if m == NO_MOVE {
                    continue;
                }
                if r < weights[k] {
                    pick = k;
                    break;
                }
                r -= weights[k];
            }
            let (dx, dy) = MOVES_8[pick];
            let next = Cell::new(
                (cur.x as i64 + dx as i64) as u32,
                (cur.y as i64 + dy as i64) as u32,
            );
            let pos = on_path[index(next)];
            if pos != OFF_PATH {
                // Loop closed: erase it.
                for c in path.drain(pos as usize + 1..) {
                    on_path[index(c)] = OFF_PATH;
                }
            } else {
                on_path[index(next)] = path.len() as u32;
                path.push(next);
            }
            cur = next;
        }
        (cur == goal).then_some(path)
    }
}

/// Per cell, bit `k` set when move `MOVES_8[k]` is legal: from a free cell to a free
/// 8-neighbour inside the grid, a diagonal only with both cells beside it free.
fn legal_moves(grid: &Grid) -> Vec<u8> {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let occupancy = grid.occupancy();
    let free =
        |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && occupancy[(y * w + x) as usize] != 0;
    let mut legal = vec![0u8; grid.len()];
    for y in 0..h {
        for x in 0..w {
            if !free(x, y) {
                continue;
            }
            let mut m = 0u8;
            for (d, &(dx, dy)) in MOVES_8.iter().enumerate() {
                let (nx, ny) = (x + dx as i64, y + dy as i64);
                let ok = free(nx, ny) && (dx == 0 || dy == 0 || (free(nx, y) && free(x, ny)));
                m |= u8::from(ok) << d;
            }
            legal[(y * w + x) as usize] = m;
        }
    }
    legal
}

/// Geodesic distance to `goal` in cells over the legal moves of `grid` (8-connected,
/// no corner cutting, 1 or sqrt 2 per move), `INFINITY` where the goal is not reached.
///
/// Dial's bucket queue with buckets one cell wide: no move is shorter than a bucket,
/// so a cell's distance is final once its bucket comes up, and each distance is the
/// least `d(u) + len` over its neighbours, the value Dijkstra's algorithm gives.
fn geodesic_cells(grid: &Grid, goal: Cell, legal: &[u8]) -> Vec<f64> {
    let w = grid.width() as i64;
    let mut distance = vec![f64::INFINITY; grid.len()];
    if goal.x >= grid.width() || goal.y >= grid.height() || !grid.is_free(goal) {
        return distance;
    }
    let mut settled = vec![false; grid.len()];
    // Distances in a bucket lie in [b, b + 1) and moves add at most sqrt 2, so three
    // buckets in a ring hold everything not yet settled.
    let mut ring: [Vec<u32>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    let g = grid.index(goal);
    distance[g] = 0.0;
    ring[0].push(g as u32);
    let mut bucket = 0usize;
    let mut pending = 1usize;
    while pending > 0 {
        let mut current = std::mem::take(&mut ring[bucket % 3]);
        pending -= current.len();
        for &i in &current {
            let i = i as usize;
            // Distances are non-negative: truncation is the floor.
            if settled[i] || distance[i] as usize != bucket {
                continue;
            }
            settled[i] = true;
            for (d, &(dx, dy)) in MOVES_8.iter().enumerate() {
                if legal[i] & (1 << d) == 0 {
                    continue;
                }
                let diagonal = dx != 0 && dy != 0;
                let j = (i as i64 + dy as i64 * w + dx as i64) as usize;
                let len = if diagonal {
                    std::f64::consts::SQRT_2
                } else {
                    1.0
                };
                let nd = distance[i] + len;
                if !settled[j] && nd < distance[j] {
                    distance[j] = nd;
                    ring[nd as usize % 3].push(j as u32);
                    pending += 1;
                }
            }
        }
        current.clear();
        ring[bucket % 3] = current;
        bucket += 1;
    }
    distance
}

/// One [`RandomWalker::walk`] from `start` to `goal` with goal bias `bias`; to walk
/// more than once toward the same goal, build the walker once.
pub fn grid_random_walk(
    grid: &Grid,
    start: Cell,
    goal: Cell,
    bias: f64,
    max_steps: usize,
    rng: &mut ChaCha8Rng,
) -> Option<Vec<Cell>> {
    RandomWalker::new(grid, goal, bias).walk(start, max_steps, rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn walk_reaches_the_goal_as_a_simple_path() {
        let g = Grid::from_ascii(
            &[
                "..........",
                "....##....",
                "....##....",
                "..........",
                "..........",
            ],
            1.0,
        )
        .expect("grid");
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let p = grid_random_walk(&g, Cell::new(0, 0), Cell::new(9, 4), 1.5, 10_000, &mut rng)
            .expect("walk");
        assert_eq!(p[0], Cell::new(0, 0));
        assert_eq!(*p.last().expect("nonempty"), Cell::new(9, 4));
        let mut seen = std::collections::BTreeSet::new();
        for w in p.windows(2) {
            assert!(w[0].chebyshev(w[1]) == 1 && g.is_free(w[1]));
        }
        for c in &p {
            assert!(seen.insert(*c), "loop left at {c:?}");
        }
    }

    #[test]
    fn walk_backs_out_of_a_pocket_facing_the_goal() {
        // The goal lies behind a cup that opens toward the start: a straight-line
        // bias walks into the cup; the geodesic one goes round.
        let g = Grid::from_ascii(
            &[
                "....................",
                "....................",
                "........#######.....",
                "..............#.....",
                "..............#.....",
                "..............#.....",
                "........#######.....",
                "....................",
                "....................",
            ],
            1.0,
        )
        .expect("grid");
        let walker = RandomWalker::new(&g, Cell::new(19, 4), 2.0);
        for seed in 0..20 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let p = walker.walk(Cell::new(0, 4), 2_000, &mut rng).expect("walk");
            assert_eq!(*p.last().expect("nonempty"), Cell::new(19, 4));
        }
        let blocked = Grid::from_ascii(&["..#..", "..#..", "..#.."], 1.0).expect("grid");
        let walker = RandomWalker::new(&blocked, Cell::new(4, 1), 2.0);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert!(walker.walk(Cell::new(0, 1), 1_000, &mut rng).is_none());
    }
}
