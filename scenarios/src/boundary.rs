//! The field boundary (`field.boundary`, or the boundary feature of `field.geojson`):
//! which cells lie outside it and so are not flyable.
//!
//! The rule is the obstacles' one applied to the region outside the boundary: a cell
//! is an obstacle when the outside overlaps its open square, so a cell is free only
//! when its square lies inside the (closed) boundary polygon. The outside must reach
//! more than [`BOUNDARY_TOLERANCE`] of the cell edge into the square to count, so a
//! boundary drawn along a cell edge (a surveyed rectangle, which the projection bends
//! by millimetres) does not cost the row of cells beside it.

use field_model::shapes::{point_in_polygon, segment_crosses_open_box};
use field_model::{Cell, Grid, Point};

/// How far, as a share of the cell edge, the outside of the boundary may reach into
/// a cell's square before the cell is outside.
pub(crate) const BOUNDARY_TOLERANCE: f64 = 0.01;

/// The corners of a cell's square shrunk by the tolerance on every side.
fn shrunk_square(grid: &Grid, c: Cell) -> (Point, Point) {
    let s = grid.cell_size();
    let t = BOUNDARY_TOLERANCE * s;
    (
        Point::new(c.x as f64 * s + t, c.y as f64 * s + t),
        Point::new((c.x + 1) as f64 * s - t, (c.y + 1) as f64 * s - t),
    )
}

/// Whether cell `c` lies outside the boundary polygon (see the module docs). One
/// cell at a time, for messages; [`outside_cells`] does the whole grid.
pub(crate) fn is_outside(grid: &Grid, boundary: &[Point], c: Cell) -> bool {
    let (lo, hi) = shrunk_square(grid, c);
    let centre = Point::new((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0);
    let n = boundary.len();
    !point_in_polygon(centre, boundary)
        || (0..n).any(|i| segment_crosses_open_box(boundary[i], boundary[(i + 1) % n], lo, hi))
}

/// The cells outside the boundary polygon, row-major: those whose centre lies outside
/// it (by scanlines through the centres) and those a boundary edge passes through
/// (walked edge by edge, row by row). About `rows x points + cells` work.
pub(crate) fn outside_cells(grid: &Grid, boundary: &[Point]) -> Vec<Cell> {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let s = grid.cell_size();
    let n = boundary.len();
    let mut inside = vec![false; grid.len()];
    let mut xs: Vec<f64> = Vec::new();
    for j in 0..h {
        let y = (j as f64 + 0.5) * s;
        xs.clear();
        for i in 0..n {
            let (a, b) = (boundary[i], boundary[(i + 1) % n]);
            if (a.y > y) != (b.y > y) {
                xs.push(a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y));
            }
        }
        xs.sort_by(f64::total_cmp);
        for span in xs.chunks_exact(2) {
            // Columns whose centre (i + 0.5) s lies strictly between the crossings; a
            // centre on an edge is settled by the edge walk below.
            let first = ((span[0] / s - 0.5).floor() + 1.0).max(0.0) as i64;
            let last = ((span[1] / s - 0.5).ceil() - 1.0).min((w - 1) as f64) as i64;
            for i in first..=last {
                inside[(j * w + i) as usize] = true;
            }
        }
    }
    for i in 0..n {
        let (a, b) = (boundary[i], boundary[(i + 1) % n]);
        let rows = (a.y.min(b.y) / s).floor() as i64 - 1..=(a.y.max(b.y) / s).floor() as i64 + 1;
        for j in rows.filter(|&j| (0..h).contains(&j)) {
            let Some((x0, x1)) = x_range_in_band(a, b, j as f64 * s, (j + 1) as f64 * s) else {
                continue;
            };
            let cols = (x0 / s).floor() as i64 - 1..=(x1 / s).floor() as i64 + 1;
            for col in cols.filter(|&col| (0..w).contains(&col)) {
                let k = (j * w + col) as usize;
                if inside[k] {
                    let (lo, hi) = shrunk_square(grid, grid.cell(k));
                    if segment_crosses_open_box(a, b, lo, hi) {
                        inside[k] = false;
                    }
                }
            }
        }
    }
    (0..grid.len())
        .filter(|&k| !inside[k])
        .map(|k| grid.cell(k))
        .collect()
}

/// The x extent of segment `ab` within the band `y0 <= y <= y1`, if it meets it.
fn x_range_in_band(a: Point, b: Point, y0: f64, y1: f64) -> Option<(f64, f64)> {
    let (ylo, yhi) = (a.y.min(b.y), a.y.max(b.y));
    if yhi < y0 || ylo > y1 {
        return None;
    }
    if a.y == b.y {
        return Some((a.x.min(b.x), a.x.max(b.x)));
    }
    let x_at = |y: f64| a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y);
    let (xa, xb) = (x_at(y0.max(ylo)), x_at(y1.min(yhi)));
    Some((xa.min(xb), xa.max(xb)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(w: u32, h: u32, s: f64) -> Grid {
        Grid::new(w, h, s).expect("grid")
    }

    fn pts(v: &[(f64, f64)]) -> Vec<Point> {
        v.iter().map(|&(x, y)| Point::new(x, y)).collect()
    }

    #[test]
    fn a_rectangle_on_cell_edges_keeps_every_cell_inside() {
        let g = grid(10, 8, 1.0);
        let b = pts(&[(2.0, 1.0), (8.0, 1.0), (8.0, 6.0), (2.0, 6.0)]);
        let outside = outside_cells(&g, &b);
        assert_eq!(g.len() - outside.len(), 6 * 5);
        assert!(!outside.contains(&Cell::new(2, 1)) && outside.contains(&Cell::new(8, 1)));
        // Bent by a millimetre, as a projected rectangle is: still 30 cells.
        let bent = pts(&[(2.0, 1.0), (8.0, 1.0), (8.001, 6.0), (1.999, 6.0)]);
        assert_eq!(g.len() - outside_cells(&g, &bent).len(), 30);
    }

    #[test]
    fn a_cell_the_boundary_cuts_is_outside() {
        let g = grid(10, 10, 1.0);
        let tri = pts(&[(0.0, 0.0), (10.0, 0.0), (0.0, 10.0)]);
        let outside = outside_cells(&g, &tri);
        assert!(!outside.contains(&Cell::new(0, 0)));
        assert!(
            !outside.contains(&Cell::new(4, 4)),
            "touches the edge at a corner"
        );
        assert!(outside.contains(&Cell::new(5, 4)), "the edge cuts it");
        assert!(outside.contains(&Cell::new(9, 9)));
        assert_eq!(g.len() - outside.len(), 45);
    }

    #[test]
    fn outside_cells_match_the_cell_by_cell_rule() {
        // Star-ish polygons of varied sizes and offsets, against the per-cell test.
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for case in 0..40 {
            let g = grid(23, 17, 0.5 + (case % 3) as f64 * 0.25);
            let (wm, hm) = g.extent_m();
            let (cx, cy) = (wm * (0.3 + 0.4 * next()), hm * (0.3 + 0.4 * next()));
            let n = 3 + case % 9;
            let poly: Vec<Point> = (0..n)
                .map(|k| {
                    let a = k as f64 / n as f64 * std::f64::consts::TAU;
                    let r = (0.2 + 0.9 * next()) * wm.min(hm) * 0.6;
                    Point::new(cx + r * a.cos(), cy + r * a.sin())
                })
                .collect();
            let fast = outside_cells(&g, &poly);
            let slow: Vec<Cell> = g.cells().filter(|&c| is_outside(&g, &poly, c)).collect();
            assert_eq!(fast, slow, "case {case}: {poly:?}");
        }
    }
}
