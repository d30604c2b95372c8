//! `DStarLite::update_or_restart` against references, on random fields and random
//! sequences of sensed cells near the start, near the goal and anywhere, with the start
//! moving along the path: whichever way it takes a batch in (repair or restart), the
//! cost equals a fresh A*'s, and the cost and path equal, bit for bit, both a fresh
//! D* Lite's and those of the way not taken.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use drone_agent::idstar::cost::CostParams;
use drone_agent::idstar::dstar_lite::{DStarLite, Strategy as Way};
use drone_agent::idstar::planning_map::PlanningMap;
use field_model::energy::EnergyModel;
use field_model::search::SearchWorkspace;
use field_model::{Cell, Grid};
use proptest::prelude::*;

const W: u32 = 36;
const H: u32 = 28;

/// Where a batch of sensed cells lies.
#[derive(Clone, Copy, Debug)]
enum Near {
    Start,
    Goal,
    Anywhere,
}

/// One event: the start moves `advance` cells along the path, then a square of side
/// `size` (blocked or cleared) appears `offset` cells from the place `near` says.
#[derive(Clone, Copy, Debug)]
struct Event {
    advance: usize,
    near: Near,
    offset: (i64, i64),
    size: u32,
    blocked: bool,
}

fn event() -> impl Strategy<Value = Event> {
    (
        0..4usize,
        prop_oneof![Just(Near::Start), Just(Near::Goal), Just(Near::Anywhere)],
        (-4..=4i64, -4..=4i64),
        1..4u32,
        prop::bool::weighted(0.8),
    )
        .prop_map(|(advance, near, offset, size, blocked)| Event {
            advance,
            near,
            offset,
            size,
            blocked,
        })
}

fn field(blocks: &[(u32, u32)]) -> PlanningMap {
    let mut g = Grid::new(W, H, 1.0).unwrap();
    for &(x, y) in blocks {
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            if let Some(c) = g.checked_cell((x + dx) as i64, (y + dy) as i64) {
                g.set_obstacle(c, true);
            }
        }
    }
    PlanningMap::new(g, &CostParams::default(), &EnergyModel::default(), 0.5).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn either_way_the_cost_and_path_are_a_fresh_search_s(
        blocks in prop::collection::vec((2..W - 4, 2..H - 4), 0..24),
        events in prop::collection::vec(event(), 1..10),
    ) {
        let mut map = field(&blocks);
        let (start, goal) = (Cell::new(1, 1), Cell::new(W - 2, H - 2));
        prop_assume!(map.is_open(start) && map.is_open(goal));
        let (s, g) = (map.grid().index(start), map.grid().index(goal));
        let mut d = DStarLite::new(map.cost(), s, g);
        d.compute_shortest_path(map.cost());
        let mut at = s;
        let mut ws = SearchWorkspace::new();
        for (i, e) in events.iter().enumerate() {
            let path = d.path(map.cost()).unwrap_or_else(|| vec![at]);
            at = path[e.advance.min(path.len() - 1)];
            let base = match e.near {
                Near::Start => map.grid().cell(at),
                Near::Goal => goal,
                Near::Anywhere => map.grid().cell(path[path.len() / 2]),
            };
            let mut cells = Vec::new();
            for dy in 0..e.size as i64 {
                for dx in 0..e.size as i64 {
                    let (x, y) = (base.x as i64 + e.offset.0 + dx, base.y as i64 + e.offset.1 + dy);
                    if let Some(c) = map.grid().checked_cell(x, y)
                        && c.chebyshev(map.grid().cell(at)) > 1
                        && c.chebyshev(goal) > 1
                    {
                        cells.push((c, e.blocked));
                    }
                }
            }
            let changes = map.apply_static(&cells);
            let mut other = d.clone();
            let chosen = d.update_or_restart(map.cost(), at, &changes);
            let cost = d.compute_shortest_path(map.cost());
            match chosen {
                Way::Repair => other.reset(map.cost(), at, g),
                Way::Restart => {
                    other.move_start(map.cost(), at);
                    other.update_edges(map.cost(), &changes);
                }
            }
            let other_cost = other.compute_shortest_path(map.cost());
            let mut fresh = DStarLite::new(map.cost(), at, g);
            let fresh_cost = fresh.compute_shortest_path(map.cost());
            let bits = |c: Option<f64>| c.map(f64::to_bits);
            prop_assert_eq!(bits(cost), bits(fresh_cost), "event {} ({:?})", i, chosen);
            prop_assert_eq!(bits(other_cost), bits(fresh_cost), "event {}", i);
            prop_assert_eq!(d.path(map.cost()), fresh.path(map.cost()), "event {}", i);
            prop_assert_eq!(other.path(map.cost()), fresh.path(map.cost()), "event {}", i);
            let astar = ws.astar(map.grid(), map.cost(), map.grid().cell(at), goal);
            match (cost, astar) {
                (Some(c), Some(a)) => prop_assert!(
                    (c - a.cost).abs() <= 1e-9 * a.cost.max(1.0),
                    "event {}: D* Lite {} vs A* {}", i, c, a.cost
                ),
                (None, None) => {}
                (c, a) => prop_assert!(
                    false,
                    "event {}: D* Lite {:?}, A* {:?}", i, c, a.map(|p| p.cost)
                ),
            }
        }
    }
}
