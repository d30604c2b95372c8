//! Evasion from a moving obstacle that will reach a hovering UAV.
//!
//! A detour (ID*) goes around what blocks the route; it cannot help a UAV that holds
//! position because no detour exists (a tractor filling the alley it is in, say) while
//! the obstacle drives at it. Holding there is a collision. The escape is a
//! time-aware search: Dijkstra over the static map from the UAV's cell, each cell
//! reached at `t0 + g / v` (the UAV yawing and accelerating first, then flying at
//! cruise), passable only when every predicted obstacle footprint is farther than its
//! radius at that time, and ending at the nearest cell that stays clear for
//! `hold_s` after arrival. Predictions are constant velocity, as everywhere in
//! [`separation`](super::separation).

use crate::idstar::separation::TrackedObstacle;
use field_model::distance::DistanceField;
use field_model::geometry::Point;
use field_model::{Cell, Grid};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// What an escape search needs besides the map and the obstacles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EscapeQuery {
    /// The UAV's position, metres.
    pub position: Point,
    /// Simulated time now, seconds.
    pub now_s: f64,
    /// Speed flown along the escape, m/s.
    pub speed_mps: f64,
    /// Time before the UAV moves (yaw and acceleration), seconds.
    pub start_delay_s: f64,
    /// A goal must stay clear this long after the UAV reaches it, seconds.
    pub hold_s: f64,
    /// Prediction step for the goal's hold test, seconds.
    pub step_s: f64,
    /// Static clearance every cell of the escape must keep, metres.
    pub static_clearance_m: f64,
    /// The search gives up beyond this path length, metres.
    pub max_length_m: f64,
}

/// Samples along a step that backs out of an obstacle's radius, each of which must be
/// no closer to it than the step's start.
const BACK_OUT_SAMPLES: usize = 4;

/// Distance from `p` to obstacle `ob` predicted at time `t_s`, metres (to the nearest
/// footprint square, or to the point of a UAV).
pub fn predicted_distance(ob: &TrackedObstacle, cell_size: f64, p: Point, t_s: f64) -> f64 {
    let shift = ob.velocity * (t_s - ob.observed_s).max(0.0);
    if ob.cells.is_empty() {
        return (ob.position + shift - p).norm();
    }
    ob.cells
        .iter()
        .map(|c| {
            let lo = Point::new(c.x as f64 * cell_size, c.y as f64 * cell_size) + shift;
            let dx = (lo.x - p.x).max(0.0).max(p.x - lo.x - cell_size);
            let dy = (lo.y - p.y).max(0.0).max(p.y - lo.y - cell_size);
            dx.hypot(dy)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Whether some obstacle comes within its radius (plus `slack_m`) of `p` at a time in
/// `[t0_s, t0_s + span_s]`, sampled every `step_s`.
pub fn threatened(
    obstacles: &[TrackedObstacle],
    cell_size: f64,
    p: Point,
    t0_s: f64,
    span_s: f64,
    step_s: f64,
    slack_m: f64,
) -> bool {
    let n = (span_s / step_s.max(1e-3)).ceil().max(0.0) as usize;
    obstacles.iter().any(|ob| {
        (0..=n).any(|k| {
            let t = t0_s + (k as f64 * step_s).min(span_s);
            predicted_distance(ob, cell_size, p, t) < ob.radius_m + slack_m
        })
    })
}

/// Sampling step of [`wait_clear`], seconds.
const WAIT_STEP_S: f64 = 0.05;

/// Whether nothing drives over a UAV at `p` between `now_s` and `move_s`, when the
/// search starts its paths: no obstacle comes within `reach_m` of `p` and closer than
/// it is now. An obstacle that passed over `p` before then would be behind it, and a
/// path through where it was would look clear. Nearer than its radius is allowed:
/// the UAV starts to move at once, and by `move_s` it is ahead of where the search
/// places it.
fn wait_clear(
    obstacles: &[TrackedObstacle],
    cell_size: f64,
    p: Point,
    (now_s, move_s): (f64, f64),
    reach_m: f64,
) -> bool {
    let n = ((move_s - now_s) / WAIT_STEP_S).ceil().max(0.0) as usize;
    obstacles.iter().all(|ob| {
        let d_now = predicted_distance(ob, cell_size, p, now_s);
        (1..=n).all(|k| {
            let t = (now_s + k as f64 * WAIT_STEP_S).min(move_s);
            let d = predicted_distance(ob, cell_size, p, t);
            d >= reach_m || d >= d_now - 1e-9
        })
    })
}

/// The escape path as cell centres from the UAV's position to the first cell that is
/// safe to hold (the position itself first), or `None` when no such cell lies within
/// `max_length_m` along a path that stays clear of every obstacle's predicted
/// footprint as the UAV flies it.
///
/// `also_passable(c)`: cells the path may cross although the grid blocks them (cells
/// blocked ahead of a scheduled change, still free in truth); `goal_ok(p)`: what a
/// goal must satisfy besides staying clear of the predictions (e.g. the static
/// clearance of the map with those cells blocked).
pub fn escape_path(
    grid: &Grid,
    distance: &DistanceField,
    obstacles: &[TrackedObstacle],
    q: &EscapeQuery,
    also_passable: &dyn Fn(Cell) -> bool,
    goal_ok: &dyn Fn(Point) -> bool,
) -> Option<Vec<Point>> {
    let s = grid.cell_size();
    let start = grid.cell_at(q.position)?;
    // Slack for flying between cell centres: half a cell diagonal.
    let slack = 0.5 * std::f64::consts::SQRT_2 * s;
    let v = q.speed_mps.max(1e-3);
    let arrival = |g: f64| q.now_s + q.start_delay_s + g / v;
    // A step is clear when it ends outside every obstacle's radius, or, for an
    // obstacle the UAV is already inside (two hovering UAVs that drifted within each
    // other's separation radius), farther from it than where the step began: a UAV
    // caught inside may only back out: the distance must not fall below where the
    // step began anywhere along it, or the step could pass through the obstacle as
    // it comes the other way.
    let step_clear = |from: Point, t_from: f64, to: Point, t_to: f64| {
        obstacles.iter().all(|ob| {
            let d = predicted_distance(ob, s, to, t_to);
            if d >= ob.radius_m + slack {
                return true;
            }
            let d0 = predicted_distance(ob, s, from, t_from);
            d > d0 + 1e-9
                && (1..BACK_OUT_SAMPLES).all(|k| {
                    let f = k as f64 / BACK_OUT_SAMPLES as f64;
                    let p = from + (to - from) * f;
                    predicted_distance(ob, s, p, t_from + (t_to - t_from) * f) >= d0
                })
        })
    };
    if !wait_clear(obstacles, s, q.position, (q.now_s, arrival(0.0)), slack) {
        return None;
    }
    let holds =
        |p: Point, t: f64| goal_ok(p) && !threatened(obstacles, s, p, t, q.hold_s, q.step_s, slack);
    let passable = |c: Cell| {
        (grid.is_free(c) && distance.clearance_m(grid, grid.cell_center(c)) >= q.static_clearance_m)
            || also_passable(c)
    };
    let n = grid.len();
    let mut best = vec![f64::INFINITY; n];
    let mut parent = vec![u32::MAX; n];
    let mut heap: BinaryHeap<Reverse<(u64, u32)>> = BinaryHeap::new();
    let si = grid.index(start);
    best[si] = 0.0;
    heap.push(Reverse((0, si as u32)));
    while let Some(Reverse((gk, ui))) = heap.pop() {
        let u = ui as usize;
        let g = f64::from_bits(gk);
        if g > best[u] {
            continue;
        }
        let c = grid.cell(u);
        let p = if u == si {
            q.position
        } else {
            grid.cell_center(c)
        };
        if holds(p, arrival(g)) {
            let mut cells = vec![u];
            while let Some(&last) = cells.last() {
                let pu = parent[last];
                if pu == u32::MAX {
                    break;
                }
                cells.push(pu as usize);
            }
            cells.reverse();
            let mut out = vec![q.position];
            out.extend(
                cells
                    .iter()
                    .skip(1)
                    .map(|&i| grid.cell_center(grid.cell(i))),
            );
            return Some(out);
        }
        for (dx, dy) in field_model::grid::MOVES_8 {
            let (x, y) = (c.x as i64 + dx as i64, c.y as i64 + dy as i64);
            let Some(nc) = grid.checked_cell(x, y) else {
                continue;
            };
            if !passable(nc) {
                continue;
            }
            if dx != 0 && dy != 0 {
                // No corner cutting.
                let side_a = grid.checked_cell(c.x as i64 + dx as i64, c.y as i64);
                let side_b = grid.checked_cell(c.x as i64, c.y as i64 + dy as i64);
                if !side_a.is_some_and(passable) || !side_b.is_some_and(passable) {
                    continue;
                }
            }
            let np = grid.cell_center(nc);
            let ng = g + (np - p).norm();
            if ng > q.max_length_m {
                continue;
            }
            let ni = grid.index(nc);
            if ng < best[ni] && step_clear(p, arrival(g), np, arrival(ng)) {
                best[ni] = ng;
                parent[ni] = ui;
                heap.push(Reverse((ng.to_bits(), ni as u32)));
            }
        }
    }
    None
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::idstar::separation::ObstacleSource;
    use field_model::geometry::Vector;

    /// A 60 m x 9 m alley walled in north and south, and a 2 m x 2 m tractor driving
    /// east along its centre line at 2.5 m/s from x = 10 m.
    fn alley() -> (Grid, DistanceField, TrackedObstacle) {
        let mut g = Grid::new(60, 9, 1.0).unwrap();
        for x in 0..50 {
            g.set_obstacle(Cell::new(x, 0), true);
            g.set_obstacle(Cell::new(x, 8), true);
        }
        let d = DistanceField::new(&g);
        let tractor = TrackedObstacle {
            source: ObstacleSource::Equipment("tractor".into()),
            observed_s: 0.0,
            position: Point::new(10.0, 4.5),
            velocity: Vector::new(2.5, 0.0),
            cells: vec![
                Cell::new(9, 3),
                Cell::new(10, 3),
                Cell::new(9, 4),
                Cell::new(10, 4),
            ],
            radius_m: 2.5,
            height_m: None,
        };
        (g, d, tractor)
    }

    /// The escape of one obstacle, no cells blocked ahead of time, any goal allowed.
    fn search(
        g: &Grid,
        d: &DistanceField,
        ob: &TrackedObstacle,
        q: &EscapeQuery,
    ) -> Option<Vec<Point>> {
        escape_path(g, d, std::slice::from_ref(ob), q, &|_| false, &|_| true)
    }

    fn query(at: Point) -> EscapeQuery {
        EscapeQuery {
            position: at,
            now_s: 0.0,
            speed_mps: 6.0,
            start_delay_s: 1.0,
            hold_s: 30.0,
            step_s: 0.25,
            static_clearance_m: 1.0,
            max_length_m: 200.0,
        }
    }

    #[test]
    fn a_uav_ahead_of_a_tractor_in_an_alley_flees_out_of_its_way() {
        let (g, d, tractor) = alley();
        let at = Point::new(20.5, 4.5);
        assert!(threatened(
            std::slice::from_ref(&tractor),
            1.0,
            at,
            0.0,
            6.0,
            0.25,
            0.0
        ));
        let path = search(&g, &d, &tractor, &query(at)).unwrap();
        let end = *path.last().unwrap();
        // Out of the alley (x >= 50), not back past the tractor.
        assert!(end.x >= 50.0, "{end:?}");
        // Every point is clear of the tractor when the UAV gets there.
        let mut len = 0.0;
        for w in path.windows(2) {
            len += (w[1] - w[0]).norm();
            let t = 1.0 + len / 6.0;
            assert!(
                predicted_distance(&tractor, 1.0, w[1], t) >= 2.5,
                "{:?} at {t}",
                w[1]
            );
            assert!(d.clearance_m(&g, w[1]) >= 1.0);
        }
    }

    #[test]
    fn a_uav_out_of_the_way_stays_put() {
        let (g, d, tractor) = alley();
        let at = Point::new(55.5, 8.5);
        let path = search(&g, &d, &tractor, &query(at)).unwrap();
        assert_eq!(path, vec![at]);
    }

    #[test]
    fn a_uav_inside_a_hovering_peers_radius_backs_out() {
        // 2 m cells, an 8 m separation radius and two hovering UAVs 5.35 m apart (as
        // in scenario 05): every neighbouring cell is still inside the radius.
        let g = Grid::new(40, 40, 2.0).unwrap();
        let d = DistanceField::new(&g);
        let peer = TrackedObstacle {
            source: ObstacleSource::Uav(12),
            observed_s: 0.0,
            position: Point::new(40.0, 40.0),
            velocity: Vector::new(0.0, 0.0),
            cells: Vec::new(),
            radius_m: 8.0,
            height_m: None,
        };
        let at = Point::new(45.35, 40.6);
        let q = EscapeQuery {
            static_clearance_m: 4.0,
            ..query(at)
        };
        let path = search(&g, &d, &peer, &q).expect("backs out of the radius");
        let dist: Vec<f64> = path.iter().map(|p| (*p - peer.position).norm()).collect();
        assert!(
            dist.windows(2).all(|w| w[1] > w[0]),
            "only away from the peer: {dist:?}"
        );
        let end = *dist.last().unwrap();
        assert!(end >= 8.0 + std::f64::consts::SQRT_2, "ends outside: {end}");
    }

    #[test]
    fn a_uav_inside_an_oncoming_peers_radius_does_not_back_out_through_it() {
        // A peer 2 m behind, coming on at 3 m/s, the UAV inside its 3 m radius: an
        // escape exists, and it backs out only away from where the peer will be, all
        // along each step.
        let g = Grid::new(60, 20, 1.0).unwrap();
        let d = DistanceField::new(&g);
        let peer = TrackedObstacle {
            source: ObstacleSource::Uav(3),
            observed_s: 0.0,
            position: Point::new(20.5, 10.5),
            velocity: Vector::new(3.0, 0.0),
            cells: Vec::new(),
            radius_m: 3.0,
            height_m: None,
        };
        let at = Point::new(22.5, 10.5);
        let q = EscapeQuery {
            start_delay_s: 0.0,
            ..query(at)
        };
        let path = search(&g, &d, &peer, &q).expect("an escape in the open");
        let d0 = predicted_distance(&peer, 1.0, at, 0.0);
        let mut len = 0.0;
        for w in path.windows(2) {
            for k in 1..=8 {
                let f = k as f64 / 8.0;
                let p = w[0] + (w[1] - w[0]) * f;
                let t = (len + (w[1] - w[0]).norm() * f) / 6.0;
                let dist = predicted_distance(&peer, 1.0, p, t);
                assert!(
                    dist >= d0.min(3.0) - 1e-9,
                    "{p:?} at {t:.2} s is {dist:.2} m from the peer (started {d0:.2} m)"
                );
            }
            len += (w[1] - w[0]).norm();
        }
    }

    #[test]
    fn no_back_out_step_passes_through_a_peer_coming_the_other_way() {
        // The peer 1 m behind at 6 m/s, as fast as the UAV: every way out either
        // loses distance along the step or goes through the peer. Judged by its end
        // alone, the diagonal step to (20.5, 9.5) looked like backing out (the peer
        // has passed by then), and the search returned that path through it (as a
        // step did in an orchard run).
        let g = Grid::new(60, 20, 1.0).unwrap();
        let d = DistanceField::new(&g);
        let peer = TrackedObstacle {
            source: ObstacleSource::Uav(3),
            observed_s: 0.0,
            position: Point::new(20.5, 10.5),
            velocity: Vector::new(6.0, 0.0),
            cells: Vec::new(),
            radius_m: 3.0,
            height_m: None,
        };
        let q = EscapeQuery {
            start_delay_s: 0.0,
            ..query(Point::new(21.5, 10.5))
        };
        let path = search(&g, &d, &peer, &q);
        assert_eq!(path, None, "no escape through the peer");
    }

    #[test]
    fn no_path_through_a_tractor_that_passes_over_the_uav_before_it_moves() {
        // The tractor's front 1.5 m from a UAV that needs 1 s to start: it drives over
        // the UAV's cell first. Judged from the start time alone, the way west (behind
        // the tractor, where its body was) looked like backing out of it, and an
        // orchard fleet's escape flew into the tractor that way.
        let (g, d, tractor) = alley();
        let at = Point::new(12.5, 4.5);
        let path = search(&g, &d, &tractor, &query(at));
        assert_eq!(path, None);
        // Starting at once, it can still flee east ahead of the tractor.
        let q = EscapeQuery {
            start_delay_s: 0.0,
            ..query(Point::new(14.5, 4.5))
        };
        let path = search(&g, &d, &tractor, &q).expect("an escape ahead of the tractor");
        assert!(path.last().unwrap().x >= 50.0, "{path:?}");
    }

    #[test]
    fn no_escape_when_the_tractor_is_too_close_in_a_dead_end() {
        // Close the alley's east end: nowhere to go.
        let (mut g, _, tractor) = alley();
        for y in 0..9 {
            g.set_obstacle(Cell::new(50, y), true);
        }
        for x in 50..60 {
            for y in 0..9 {
                g.set_obstacle(Cell::new(x, y), true);
            }
        }
        let d = DistanceField::new(&g);
        let at = Point::new(20.5, 4.5);
        assert!(search(&g, &d, &tractor, &query(at)).is_none());
    }
}
