//! D* Lite against references: a brute-force Dijkstra on a hand-made graph, and a
//! fresh A* (field_model) on exactly the same cost model after every random batch of
//! changed cells, with the start moving along the path (km).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use drone_agent::idstar::cost::CostParams;
use drone_agent::idstar::dstar_lite::{DStarLite, EdgeChange, Graph};
use drone_agent::idstar::planning_map::PlanningMap;
use field_model::energy::EnergyModel;
use field_model::geometry::Vector;
use field_model::search::SearchWorkspace;
use field_model::{Cell, Grid};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// A small directed graph given by its edge list.
struct EdgeList {
    n: usize,
    edges: Vec<(usize, usize, f64)>,
    h: Vec<f64>,
}

impl Graph for EdgeList {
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
    fn heuristic(&self, a: usize, b: usize) -> f64 {
        // |h(a) - h(b)| with h a lower bound of the distance to vertex 5 (the goal of
        // the test): consistent on this graph.
        (self.h[a] - self.h[b]).abs()
    }
}

impl EdgeList {
    fn set(&mut self, a: usize, b: usize, c: f64) -> EdgeChange {
        let e = self
            .edges
            .iter_mut()
            .find(|e| e.0 == a && e.1 == b)
            .unwrap_or_else(|| panic!("no edge {a}->{b}"));
        let old = e.2;
        e.2 = c;
        EdgeChange {
            from: a,
            to: b,
            old_cost: old,
            new_cost: c,
        }
    }

    /// Dijkstra from every vertex to `goal` (on reversed edges).
    fn brute(&self, from: usize, goal: usize) -> f64 {
        let mut d = vec![f64::INFINITY; self.n];
        d[goal] = 0.0;
        for _ in 0..self.n {
            for &(a, b, c) in &self.edges {
                if c.is_finite() && d[b] + c < d[a] {
                    d[a] = d[b] + c;
                }
            }
        }
        d[from]
    }
}

#[test]
fn dstar_lite_on_a_hand_made_graph() {
    //      1 --2-- 3
    //    1/  \4     \1
    //    0    \      5
    //    4\    \    /3
    //      2 --1-- 4
    let mut g = EdgeList {
        n: 6,
        edges: vec![
            (0, 1, 1.0),
            (0, 2, 4.0),
            (1, 3, 2.0),
            (1, 4, 4.0),
            (2, 4, 1.0),
            (3, 5, 1.0),
            (4, 5, 3.0),
            (3, 1, 2.0),
            (4, 2, 1.0),
        ],
        h: vec![3.0, 2.0, 3.0, 1.0, 2.0, 0.0],
    };
    let mut d = DStarLite::new(&g, 0, 5);
    assert_eq!(d.compute_shortest_path(&g), Some(4.0));
    assert_eq!(d.path(&g), Some(vec![0, 1, 3, 5]));

    // The edge 3 -> 5 gets expensive: 0-1-4-5 (8) vs 0-2-4-5 (8) vs 0-1-3-5 (1+2+10).
    let ch = g.set(3, 5, 10.0);
    let cost = d.repair(&g, 0, &[ch]);
    assert_eq!(cost, Some(g.brute(0, 5)));
    assert_eq!(cost, Some(8.0));
    let p = d.path(&g).unwrap();
    let walked: f64 = p
        .windows(2)
        .map(|w| {
            g.edges
                .iter()
                .find(|e| e.0 == w[0] && e.1 == w[1])
                .unwrap()
                .2
        })
        .sum();
    assert_eq!(walked, 8.0);

    // The robot moves to 1 (km grows), and 1 -> 4 disappears. Fed to the queue by
    // hand: on a tree this small `repair` may take the change as a restart, which
    // sets km back to 0.
    let ch = g.set(1, 4, f64::INFINITY);
    d.move_start(&g, 1);
    d.update_edges(&g, &[ch]);
    let cost = d.compute_shortest_path(&g);
    assert_eq!(cost, Some(g.brute(1, 5)));
    assert_eq!(cost, Some(12.0));
    assert!(d.km() > 0.0);

    // The edge gets cheap again.
    let ch = g.set(3, 5, 1.0);
    assert_eq!(d.repair(&g, 1, &[ch]), Some(3.0));
    assert_eq!(d.path(&g), Some(vec![1, 3, 5]));

    // Cut every way out of the goal's predecessors: unreachable.
    let a = g.set(3, 5, f64::INFINITY);
    let b = g.set(4, 5, f64::INFINITY);
    assert_eq!(d.repair(&g, 1, &[a, b]), None);
    assert_eq!(d.path(&g), None);
}

fn random_field(rng: &mut ChaCha8Rng, w: u32, h: u32) -> Grid {
    let mut g = Grid::new(w, h, 1.0).unwrap();
    for _ in 0..(w * h / 150) {
        let (x, y) = (rng.random_range(0..w), rng.random_range(0..h));
        let (bw, bh) = (rng.random_range(1..4u32), rng.random_range(1..4u32));
        for yy in y..(y + bh).min(h) {
            for xx in x..(x + bw).min(w) {
                g.set_obstacle(Cell::new(xx, yy), true);
            }
        }
    }
    g
}

/// A cell outside every safety band (a start or goal a planner would be given).
fn free_cell(rng: &mut ChaCha8Rng, m: &PlanningMap) -> Cell {
    let g = m.grid();
    loop {
        let c = Cell::new(
            rng.random_range(0..g.width()),
            rng.random_range(0..g.height()),
        );
        if m.is_open(c) {
            return c;
        }
    }
}

#[test]
fn dstar_lite_repairs_match_a_fresh_astar_on_random_change_sequences() {
    let mut compared = 0;
    let mut unreachable = 0;
    for seed in 0..24u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (w, h) = (rng.random_range(30..60u32), rng.random_range(25..50u32));
        let grid = random_field(&mut rng, w, h);
        let wind = if seed % 3 == 0 {
            Vector::new(3.0, -2.0)
        } else {
            Vector::zeros()
        };
        let energy = EnergyModel {
            wind_mps: wind,
            ..EnergyModel::default()
        };
        let threshold = [0.0, 0.5, 1.0][seed as usize % 3];
        let mut map = PlanningMap::new(grid, &CostParams::default(), &energy, threshold).unwrap();
        let start = free_cell(&mut rng, &map);
        let goal = free_cell(&mut rng, &map);
        let mut d = DStarLite::new(map.cost(), map.grid().index(start), map.grid().index(goal));
        let mut ws = SearchWorkspace::new();
        let mut at = start;
        let mut added: Vec<Cell> = Vec::new();
        d.compute_shortest_path(map.cost());
        for step in 0..30 {
            // Move the start a few cells along the current path.
            if let Some(p) = d.path(map.cost())
                && p.len() > 3
                && step % 2 == 1
            {
                at = map.grid().cell(p[rng.random_range(1..p.len().min(6))]);
            }
            // A batch of changes: obstacles appear near the current path and anywhere,
            // and some of those added earlier (or of the field's own) disappear.
            let mut batch: Vec<(Cell, bool)> = Vec::new();
            let path = d.path(map.cost()).unwrap_or_default();
            for _ in 0..rng.random_range(1..7) {
                let c = if !path.is_empty() && rng.random_bool(0.5) {
                    let base = map.grid().cell(path[rng.random_range(0..path.len())]);
                    let dx = rng.random_range(-3..=3i64);
                    let dy = rng.random_range(-3..=3i64);
                    map.grid()
                        .checked_cell(base.x as i64 + dx, base.y as i64 + dy)
                } else {
                    Some(Cell::new(rng.random_range(0..w), rng.random_range(0..h)))
                };
                if let Some(c) = c
                    && c != at
                    && c != goal
                {
                    batch.push((c, true));
                    added.push(c);
                }
            }
            for _ in 0..rng.random_range(0..5) {
                if !added.is_empty() && rng.random_bool(0.7) {
                    let i = rng.random_range(0..added.len());
                    batch.push((added.swap_remove(i), false));
                } else {
                    let c = Cell::new(rng.random_range(0..w), rng.random_range(0..h));
                    batch.push((c, false));
                }
            }
            let changes = map.apply_static(&batch);
            let cost = d.repair(map.cost(), map.grid().index(at), &changes);
            let astar = ws.astar(map.grid(), map.cost(), at, goal);
            match (cost, &astar) {
                (Some(c), Some(a)) => {
                    compared += 1;
                    let tol = 1e-9 * a.cost.max(1.0);
                    assert!(
                        (c - a.cost).abs() <= tol,
                        "seed {seed} step {step}: D* Lite {c} vs A* {}",
                        a.cost
                    );
                    let p = d.path(map.cost()).expect("a path when the cost is finite");
                    assert_eq!(p.first(), Some(&map.grid().index(at)));
                    assert_eq!(p.last(), Some(&map.grid().index(goal)));
                    let walked = map.cost().path_cost(&p);
                    assert!(
                        (walked - a.cost).abs() <= tol,
                        "seed {seed} step {step}: walked {walked} vs {}",
                        a.cost
                    );
                    // History independence: a fresh D* Lite on the same costs returns the
                    // same path, bit for bit.
                    let mut fresh =
                        DStarLite::new(map.cost(), map.grid().index(at), map.grid().index(goal));
                    let fc = fresh.compute_shortest_path(map.cost());
                    assert_eq!(
                        fc.map(f64::to_bits),
                        Some(c.to_bits()),
                        "seed {seed} step {step}"
                    );
                    assert_eq!(fresh.path(map.cost()), Some(p), "seed {seed} step {step}");
                }
                (None, None) => unreachable += 1,
                (c, a) => panic!(
                    "seed {seed} step {step}: D* Lite {c:?} but A* {:?}",
                    a.as_ref().map(|p| p.cost)
                ),
            }
        }
    }
    assert!(
        compared > 300,
        "only {compared} comparisons ({unreachable} unreachable)"
    );
}
