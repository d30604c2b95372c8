//! Planar geometry on the grid: supercover line of sight, point-to-segment distance,
//! polyline clearance, turn angles and inflections, the cells a swath covers.
//!
//! Obstacle cells are closed squares; clearance is the Euclidean distance from a path
//! to the nearest point of any obstacle square, in metres.

use crate::grid::{Cell, Grid};
use nalgebra::{Point2, Vector2};

/// A field-frame point in metres.
pub type Point = Point2<f64>;
/// A field-frame vector in metres.
pub type Vector = Vector2<f64>;

/// Distance from `p` to the closed segment `ab`, by true orthogonal projection clamped
/// to the segment (eq. 4.3-4.5 as this project reads them: the paper's vertical offset
/// breaks on vertical segments).
pub fn point_segment_distance(p: Point, a: Point, b: Point) -> f64 {
    (p - closest_point_on_segment(p, a, b)).norm()
}

/// The point of segment `ab` nearest to `p` (the projection R' of eq. 4.3, clamped).
pub fn closest_point_on_segment(p: Point, a: Point, b: Point) -> Point {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 == 0.0 {
        return a;
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    a + ab * t
}

/// Distance from the closed segment `ab` to the closed axis-aligned box `[lo, hi]`;
/// zero when they intersect.
pub fn segment_box_distance(a: Point, b: Point, lo: Point, hi: Point) -> f64 {
    let inside = |p: Point| p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y;
    if inside(a) || inside(b) || segment_crosses_box(a, b, lo, hi) {
        return 0.0;
    }
    // Disjoint convex sets: the minimum is between a vertex of one and an edge of the other.
    let corners = [lo, Point::new(hi.x, lo.y), hi, Point::new(lo.x, hi.y)];
    let mut best = f64::INFINITY;
    for i in 0..4 {
        let (c, d) = (corners[i], corners[(i + 1) % 4]);
        best = best
            .min(point_segment_distance(a, c, d))
            .min(point_segment_distance(b, c, d))
            .min(point_segment_distance(c, a, b));
    }
    best
}

fn segment_crosses_box(a: Point, b: Point, lo: Point, hi: Point) -> bool {
    let d = b - a;
    let mut t0: f64 = 0.0;
    let mut t1: f64 = 1.0;
    for (p, q) in [
        (-d.x, a.x - lo.x),
        (d.x, hi.x - a.x),
        (-d.y, a.y - lo.y),
        (d.y, hi.y - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Visits, in order from `a` to `b`, every cell (signed column, row) that the closed
/// segment touches, including both side cells where it passes exactly through a
/// grid corner and both rows or columns where it runs along a grid line. Stops early
/// when `visit` returns false; returns whether it ran to the end.
pub fn supercover(
    grid: &Grid,
    a: Point,
    b: Point,
    mut visit: impl FnMut(i64, i64) -> bool,
) -> bool {
    let s = grid.cell_size();
    let (p0, p1) = (a / s, b / s);
    let (dx, dy) = (p1.x - p0.x, p1.y - p0.y);
    let mut cx = p0.x.floor() as i64;
    let mut cy = p0.y.floor() as i64;
    let ex = p1.x.floor() as i64;
    let ey = p1.y.floor() as i64;
    // A segment along a grid line touches the cells on both sides of it.
    let on_vline = dx == 0.0 && p0.x == p0.x.floor();
    let on_hline = dy == 0.0 && p0.y == p0.y.floor();
    let mut visit_cell = |x: i64, y: i64| -> bool {
        if !visit(x, y) {
            return false;
        }
        if on_vline && !visit(x - 1, y) {
            return false;
        }
        if on_hline && !visit(x, y - 1) {
            return false;
        }
        if on_vline && on_hline && !visit(x - 1, y - 1) {
            return false;
        }
        true
    };
    let step_x: i64 = if dx > 0.0 { 1 } else { -1 };
    let step_y: i64 = if dy > 0.0 { 1 } else { -1 };
    let t_delta_x = if dx != 0.0 {
        (1.0 / dx).abs()
    } else {
        f64::INFINITY
    };
    let t_delta_y = if dy != 0.0 {
        (1.0 / dy).abs()
    } else {
        f64::INFINITY
    };
    let mut t_max_x = if dx > 0.0 {
        ((cx + 1) as f64 - p0.x) / dx
    } else if dx < 0.0 {
        (cx as f64 - p0.x) / dx
    } else {
        f64::INFINITY
    };
    let mut t_max_y = if dy > 0.0 {
        ((cy + 1) as f64 - p0.y) / dy
    } else if dy < 0.0 {
        (cy as f64 - p0.y) / dy
    } else {
        f64::INFINITY
    };
    const EPS: f64 = 1e-12;
    let max_steps = (ex - cx).unsigned_abs() + (ey - cy).unsigned_abs() + 2;
    if !visit_cell(cx, cy) {
        return false;
    }
    for _ in 0..max_steps {
        if cx == ex && cy == ey {
            break;
        }
        let t_next = t_max_x.min(t_max_y);
        if t_next > 1.0 + EPS {
            break;
        }
        if (t_max_x - t_max_y).abs() <= EPS {
            // Through a corner: the supercover takes both side cells.
            if !visit_cell(cx + step_x, cy) || !visit_cell(cx, cy + step_y) {
                return false;
            }
            cx += step_x;
            cy += step_y;
            t_max_x += t_delta_x;
            t_max_y += t_delta_y;
        } else if t_max_x < t_max_y {
            cx += step_x;
            t_max_x += t_delta_x;
        } else {
            cy += step_y;
            t_max_y += t_delta_y;
        }
        if !visit_cell(cx, cy) {
            return false;
        }
    }
    true
}

/// The cells of the supercover of segment `ab` that lie inside the grid.
pub fn supercover_cells(grid: &Grid, a: Point, b: Point) -> Vec<Cell> {
    let mut out = Vec::new();
    supercover(grid, a, b, |x, y| {
        if let Some(c) = grid.checked_cell(x, y)
            && out.last() != Some(&c)
            && !out.contains(&c)
        {
            out.push(c);
        }
        true
    });
    out
}

/// Line of sight: every cell the closed segment touches is inside the grid and free.
/// Conservative at corners: a segment through the corner shared by two obstacle-free
/// diagonal cells is blocked if either side cell is an obstacle.
pub fn line_of_sight(grid: &Grid, a: Point, b: Point) -> bool {
    supercover(grid, a, b, |x, y| grid.is_free_xy(x, y))
}

/// Line of sight between two cell centres.
pub fn line_of_sight_cells(grid: &Grid, a: Cell, b: Cell) -> bool {
    line_of_sight(grid, grid.cell_center(a), grid.cell_center(b))
}

/// Distance in metres from segment `ab` to the nearest obstacle square, capped at
/// `max_m` (obstacles farther than that are not searched). Cells outside the grid are
/// not obstacles: the field boundary is a geofence, checked separately.
pub fn segment_clearance(grid: &Grid, a: Point, b: Point, max_m: f64) -> f64 {
    let s = grid.cell_size();
    let r = max_m.max(0.0);
    let x0 = (((a.x.min(b.x) - r) / s).floor() as i64).max(0);
    let y0 = (((a.y.min(b.y) - r) / s).floor() as i64).max(0);
    let x1 = (((a.x.max(b.x) + r) / s).floor() as i64).min(grid.width() as i64 - 1);
    let y1 = (((a.y.max(b.y) + r) / s).floor() as i64).min(grid.height() as i64 - 1);
    let mut best = r;
    for y in y0..=y1 {
        // Only the part of the segment within `r` of this row band can be within `r`
        // of a cell in it: scan the capsule's x-span, not the whole bounding box, so a
        // long diagonal costs its length times the capsule width.
        let band_lo = y as f64 * s - r;
        let band_hi = (y + 1) as f64 * s + r;
        let Some((xa, xb)) = x_span_within_band(a, b, band_lo, band_hi) else {
            continue;
        };
        let rx0 = (((xa - r) / s).floor() as i64).max(x0);
        let rx1 = (((xb + r) / s).floor() as i64).min(x1);
        for x in rx0..=rx1 {
            if grid.is_free_xy(x, y) {
                continue;
            }
            let lo = Point::new(x as f64 * s, y as f64 * s);
            let hi = Point::new(lo.x + s, lo.y + s);
            // Cheap reject: the box is farther than `best` from the segment's bbox.
            let gx = (lo.x - a.x.max(b.x)).max(a.x.min(b.x) - hi.x).max(0.0);
            let gy = (lo.y - a.y.max(b.y)).max(a.y.min(b.y) - hi.y).max(0.0);
            if gx * gx + gy * gy >= best * best {
                continue;
            }
            best = best.min(segment_box_distance(a, b, lo, hi));
            if best == 0.0 {
                return 0.0;
            }
        }
    }
    best
}

/// The x-range of the part of segment `ab` whose y lies in `[lo, hi]`, if any.
fn x_span_within_band(a: Point, b: Point, lo: f64, hi: f64) -> Option<(f64, f64)> {
    let dy = b.y - a.y;
    let (t0, t1) = if dy == 0.0 {
        if a.y < lo || a.y > hi {
            return None;
        }
        (0.0, 1.0)
    } else {
        let ta = (lo - a.y) / dy;
        let tb = (hi - a.y) / dy;
        let (t0, t1) = (ta.min(tb).max(0.0), ta.max(tb).min(1.0));
        if t0 > t1 {
            return None;
        }
        (t0, t1)
    };
    let xa = a.x + (b.x - a.x) * t0;
    let xb = a.x + (b.x - a.x) * t1;
    Some((xa.min(xb), xa.max(xb)))
}

/// Minimum clearance in metres of a polyline, capped at `max_m`.
pub fn polyline_clearance(grid: &Grid, points: &[Point], max_m: f64) -> f64 {
    match points {
        [] => max_m,
        [p] => segment_clearance(grid, *p, *p, max_m),
        _ => points
            .windows(2)
            .map(|w| segment_clearance(grid, w[0], w[1], max_m))
            .fold(max_m, f64::min),
    }
}

/// Total length of a polyline in metres.
pub fn polyline_length(points: &[Point]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Heading change in radians, in `[0, pi]`, at each interior vertex of a polyline.
/// Zero-length segments are skipped, so repeated points do not create turns.
pub fn turn_angles(points: &[Point]) -> Vec<f64> {
    let dirs: Vec<Vector> = points
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| d.norm() > 1e-9)
        .collect();
    dirs.windows(2).map(|w| angle_between(w[0], w[1])).collect()
}

/// Unsigned angle between two vectors, radians in `[0, pi]`.
pub fn angle_between(u: Vector, v: Vector) -> f64 {
    let cross = u.x * v.y - u.y * v.x;
    cross.abs().atan2(u.dot(&v))
}

/// Largest heading change of a polyline (0 for fewer than three distinct points).
pub fn max_turn(points: &[Point]) -> f64 {
    turn_angles(points).into_iter().fold(0.0, f64::max)
}

/// Number of vertices where the heading changes by more than `tol_rad`: the
/// "inflection count" of the paper's Table 5.1, read as turning points of the route.
pub fn inflection_count(points: &[Point], tol_rad: f64) -> usize {
    turn_angles(points)
        .into_iter()
        .filter(|&a| a > tol_rad)
        .count()
}

/// Indices of the vertices of a polyline kept after dropping collinear ones (heading
/// change at most `tol_rad`): the first, the last and every turning point.
pub fn turning_points(points: &[Point], tol_rad: f64) -> Vec<usize> {
    if points.len() <= 2 {
        return (0..points.len()).collect();
    }
    let mut keep = vec![0];
    let mut last = 0;
    let mut i = 1;
    while i < points.len() - 1 {
        // The next point distinct from points[i]; repeated points add no turn.
        let mut j = i + 1;
        while j < points.len() - 1 && (points[j] - points[i]).norm() < 1e-9 {
            j += 1;
        }
        let u = points[i] - points[last];
        let v = points[j] - points[i];
        if u.norm() >= 1e-9 && v.norm() >= 1e-9 && angle_between(u, v) > tol_rad {
            keep.push(i);
            last = i;
        }
        i = j;
    }
    keep.push(points.len() - 1);
    keep
}

/// Marks in `seen` every cell of `grid` whose centre lies within `swath_width_m / 2`
/// of the polyline `points` (of its only point, when there is one): the cells a
/// swath along it covers (docs/CONVENTIONS.md, "What covered means"), whatever their
/// occupancy. `seen` holds one flag per cell, row-major, or this panics.
pub fn mark_swath(grid: &Grid, points: &[Point], swath_width_m: f64, seen: &mut [bool]) {
    assert_eq!(seen.len(), grid.len(), "one flag per cell of the grid");
    let lone = (points.len() == 1).then(|| (points[0], points[0]));
    let segments = points.windows(2).map(|p| (p[0], p[1])).chain(lone);
    for (a, b) in segments {
        for_each_swath_cell(
            grid,
            a,
            b,
            swath_width_m,
            &mut *seen,
            |seen, i| !seen[i],
            |seen, _, i| seen[i] = true,
        );
    }
}

/// Calls `mark(state, cell, index)` for every cell of `grid` whose centre lies within
/// `swath_width_m / 2` of segment `ab` (the covering rule of docs/CONVENTIONS.md),
/// row by row, skipping the distance test for cells `wanted(state, index)` turns down
/// (those already marked). The one scan behind an agent's covered cells and
/// [`mark_swath`].
pub fn for_each_swath_cell<S: ?Sized>(
    grid: &Grid,
    a: Point,
    b: Point,
    swath_width_m: f64,
    state: &mut S,
    wanted: impl Fn(&S, usize) -> bool,
    mut mark: impl FnMut(&mut S, Cell, usize),
) {
    let r = 0.5 * swath_width_m;
    let s = grid.cell_size();
    let (w, h) = (i64::from(grid.width()), i64::from(grid.height()));
    // Cells whose centre may lie within r of the segment's bounding box.
    let x0 = (((a.x.min(b.x) - r) / s - 0.5).floor() as i64).max(0);
    let y0 = (((a.y.min(b.y) - r) / s - 0.5).floor() as i64).max(0);
    let x1 = (((a.x.max(b.x) + r) / s - 0.5).ceil() as i64).min(w - 1);
    let y1 = (((a.y.max(b.y) + r) / s - 0.5).ceil() as i64).min(h - 1);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let c = Cell::new(x as u32, y as u32);
            let i = grid.index(c);
            if wanted(state, i) && point_segment_distance(grid.cell_center(c), a, b) <= r {
                mark(state, c, i);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_swath_marks_exactly_the_cells_within_half_its_width() {
        let g = Grid::new(20, 12, 0.5).expect("grid");
        let route = [pt(1.2, 1.0), pt(8.7, 1.0), pt(8.7, 4.3), pt(-0.4, 5.9)];
        let mut seen = vec![false; g.len()];
        mark_swath(&g, &route, 1.5, &mut seen);
        // Brute force: every cell against every segment.
        let brute: Vec<bool> = g
            .cells()
            .map(|c| {
                route
                    .windows(2)
                    .any(|p| point_segment_distance(g.cell_center(c), p[0], p[1]) <= 0.75)
            })
            .collect();
        assert_eq!(seen, brute);
        assert!(seen.iter().filter(|s| **s).count() > 40);
        // One point: a disc of cells around it, and nothing at all for no point.
        let mut seen = vec![false; g.len()];
        mark_swath(&g, &[pt(5.0, 3.0)], 1.0, &mut seen);
        let disc: Vec<Cell> = g.cells().filter(|c| seen[g.index(*c)]).collect();
        assert_eq!(
            disc,
            [(9, 5), (10, 5), (9, 6), (10, 6)].map(|(x, y)| Cell::new(x, y))
        );
        let mut seen = vec![false; g.len()];
        mark_swath(&g, &[], 1.0, &mut seen);
        assert!(!seen.contains(&true));
    }

    fn pt(x: f64, y: f64) -> Point {
        Point::new(x, y)
    }

    #[test]
    fn projection_is_clamped_and_handles_vertical_segments() {
        // Vertical segment: the paper's eq. 4.3 divides by zero here.
        assert!(
            (point_segment_distance(pt(3.0, 5.0), pt(1.0, 0.0), pt(1.0, 10.0)) - 2.0).abs() < 1e-12
        );
        // Beyond the end: distance to the endpoint.
        assert!(
            (point_segment_distance(pt(4.0, 14.0), pt(1.0, 0.0), pt(1.0, 10.0)) - 5.0).abs()
                < 1e-12
        );
        // Degenerate segment.
        assert!(
            (point_segment_distance(pt(3.0, 4.0), pt(0.0, 0.0), pt(0.0, 0.0)) - 5.0).abs() < 1e-12
        );
    }

    #[test]
    fn supercover_takes_both_cells_at_a_corner() {
        let g = Grid::new(4, 4, 1.0).unwrap();
        let cells = supercover_cells(&g, pt(0.5, 0.5), pt(2.5, 2.5));
        for c in [(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2), (2, 2)] {
            assert!(
                cells.contains(&Cell::new(c.0, c.1)),
                "missing {c:?} in {cells:?}"
            );
        }
        assert_eq!(cells.len(), 7);
    }

    #[test]
    fn supercover_matches_brute_force_on_random_segments() {
        let g = Grid::new(12, 9, 0.7).unwrap();
        let mut rnd = crate::test_uniform(12345);
        for _ in 0..500 {
            let a = pt(rnd() * 8.4, rnd() * 6.3);
            let b = pt(rnd() * 8.4, rnd() * 6.3);
            let fast = supercover_cells(&g, a, b);
            for c in g.cells() {
                let lo = pt(c.x as f64 * 0.7, c.y as f64 * 0.7);
                let hi = pt(lo.x + 0.7, lo.y + 0.7);
                let touches = segment_box_distance(a, b, lo, hi) == 0.0;
                // Every touched cell must be in the supercover; the supercover may add
                // cells only within rounding of touching.
                if touches {
                    assert!(fast.contains(&c), "{a:?}->{b:?} misses {c:?}");
                } else if fast.contains(&c) {
                    assert!(
                        segment_box_distance(a, b, lo, hi) < 1e-9,
                        "{a:?}->{b:?} adds {c:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn line_of_sight_blocked_by_a_corner_squeeze() {
        let g = Grid::from_ascii(&["#.", ".#"], 1.0).unwrap();
        assert!(!line_of_sight(&g, pt(0.5, 0.5), pt(1.5, 1.5)));
        let open = Grid::new(5, 5, 1.0).unwrap();
        assert!(line_of_sight(&open, pt(0.5, 0.5), pt(4.5, 3.5)));
        assert!(
            !line_of_sight(&open, pt(0.5, 0.5), pt(5.5, 3.5)),
            "leaves the grid"
        );
    }

    #[test]
    fn clearance_measures_distance_to_obstacle_squares() {
        let mut g = Grid::new(10, 10, 1.0).unwrap();
        g.set_obstacle(Cell::new(5, 5), true); // square [5,6]x[5,6]
        let c = segment_clearance(&g, pt(0.0, 2.0), pt(10.0, 2.0), 100.0);
        assert!((c - 3.0).abs() < 1e-12, "{c}");
        let diag = segment_clearance(&g, pt(0.0, 0.0), pt(3.0, 3.0), 100.0);
        assert!((diag - 8f64.sqrt()).abs() < 1e-12, "{diag}");
        assert_eq!(
            segment_clearance(&g, pt(0.0, 5.5), pt(10.0, 5.5), 100.0),
            0.0
        );
        assert_eq!(
            segment_clearance(&g, pt(0.0, 0.0), pt(1.0, 0.0), 2.0),
            2.0,
            "capped"
        );
    }

    #[test]
    fn clearance_matches_brute_force_on_random_segments() {
        let mut g = Grid::new(30, 20, 0.5).unwrap();
        let mut rnd = crate::test_uniform(99);
        for c in g.clone().cells() {
            if rnd() < 0.08 {
                g.set_obstacle(c, true);
            }
        }
        for _ in 0..400 {
            let a = pt(rnd() * 15.0, rnd() * 10.0);
            let b = pt(rnd() * 15.0, rnd() * 10.0);
            let cap = rnd() * 4.0;
            let mut brute = cap;
            for c in g.cells().filter(|c| !g.is_free(*c)) {
                let lo = pt(c.x as f64 * 0.5, c.y as f64 * 0.5);
                brute = brute.min(segment_box_distance(a, b, lo, pt(lo.x + 0.5, lo.y + 0.5)));
            }
            let fast = segment_clearance(&g, a, b, cap);
            assert!(
                (fast - brute).abs() < 1e-12,
                "{a:?}->{b:?} cap {cap}: {fast} vs {brute}"
            );
        }
    }

    #[test]
    fn turns_and_inflections() {
        let p = [
            pt(0.0, 0.0),
            pt(1.0, 0.0),
            pt(2.0, 0.0),
            pt(2.0, 1.0),
            pt(2.0, 1.0),
            pt(3.0, 2.0),
        ];
        let t = turn_angles(&p);
        assert_eq!(t.len(), 3);
        assert!(t[0].abs() < 1e-12);
        assert!((t[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((t[2] - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert_eq!(inflection_count(&p, 1e-6), 2);
        assert_eq!(turning_points(&p, 1e-6), vec![0, 2, 3, 5]);
        assert!((max_turn(&p) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
