//! Obstacle and zone shapes in field-frame metres, and their rasterisation to cells.

use crate::error::FieldError;
use crate::geometry::{Point, Vector, segment_box_distance};
use crate::grid::{Cell, Grid};
use serde::{Deserialize, Serialize};

/// A planar shape in field-frame metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// Axis-aligned rectangle from `min` to `max` corner.
    Rect {
        /// South-west corner.
        min: Point,
        /// North-east corner.
        max: Point,
    },
    /// Disc.
    Circle {
        /// Centre.
        center: Point,
        /// Radius, metres.
        radius: f64,
    },
    /// Simple polygon (clockwise or counter-clockwise, not closed explicitly).
    Polygon {
        /// Vertices, at least three.
        points: Vec<Point>,
    },
}

impl Shape {
    /// Checks that the shape is well formed: finite coordinates, `min < max`, positive
    /// radius, a polygon of at least three points.
    pub fn validate(&self) -> Result<(), FieldError> {
        let finite = |p: &Point| p.x.is_finite() && p.y.is_finite();
        match self {
            Shape::Rect { min, max } => {
                if !finite(min) || !finite(max) || min.x >= max.x || min.y >= max.y {
                    return Err(FieldError::InvalidShape(format!(
                        "rectangle needs min < max on both axes, got min {min:?} max {max:?}"
                    )));
                }
            }
            Shape::Circle { center, radius } => {
                if !finite(center) || !radius.is_finite() || *radius <= 0.0 {
                    return Err(FieldError::InvalidShape(format!(
                        "circle needs a finite centre and a positive radius, got radius {radius}"
                    )));
                }
            }
            Shape::Polygon { points } => {
                if points.len() < 3 || !points.iter().all(finite) {
                    return Err(FieldError::InvalidShape(format!(
                        "polygon needs at least 3 finite points, got {}",
                        points.len()
                    )));
                }
            }
        }
        Ok(())
    }

    /// Bounding box `(min, max)`.
    pub fn bbox(&self) -> (Point, Point) {
        match self {
            Shape::Rect { min, max } => (*min, *max),
            Shape::Circle { center, radius } => (
                Point::new(center.x - radius, center.y - radius),
                Point::new(center.x + radius, center.y + radius),
            ),
            Shape::Polygon { points } => {
                let mut lo = Point::new(f64::INFINITY, f64::INFINITY);
                let mut hi = Point::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
                for p in points {
                    lo.x = lo.x.min(p.x);
                    lo.y = lo.y.min(p.y);
                    hi.x = hi.x.max(p.x);
                    hi.y = hi.y.max(p.y);
                }
                (lo, hi)
            }
        }
    }

    /// Whether a point lies inside (boundary counts as inside).
    pub fn contains(&self, p: Point) -> bool {
        match self {
            Shape::Rect { min, max } => {
                p.x >= min.x && p.x <= max.x && p.y >= min.y && p.y <= max.y
            }
            Shape::Circle { center, radius } => (p - center).norm() <= *radius,
            Shape::Polygon { points } => point_in_polygon(p, points),
        }
    }

    /// The same shape moved by `v`.
    pub fn translated(&self, v: Vector) -> Shape {
        match self {
            Shape::Rect { min, max } => Shape::Rect {
                min: min + v,
                max: max + v,
            },
            Shape::Circle { center, radius } => Shape::Circle {
                center: center + v,
                radius: *radius,
            },
            Shape::Polygon { points } => Shape::Polygon {
                points: points.iter().map(|p| p + v).collect(),
            },
        }
    }

    /// Area in square metres.
    pub fn area(&self) -> f64 {
        match self {
            Shape::Rect { min, max } => (max.x - min.x) * (max.y - min.y),
            Shape::Circle { radius, .. } => std::f64::consts::PI * radius * radius,
            Shape::Polygon { points } => {
                let n = points.len();
                (0..n)
                    .map(|i| {
                        let (a, b) = (points[i], points[(i + 1) % n]);
                        a.x * b.y - b.x * a.y
                    })
                    .sum::<f64>()
                    .abs()
                    / 2.0
            }
        }
    }

    /// Whether the shape overlaps the open square of a cell (area in common; touching
    /// an edge does not count).
    pub fn overlaps_cell(&self, grid: &Grid, c: Cell) -> bool {
        let s = grid.cell_size();
        let lo = Point::new(c.x as f64 * s, c.y as f64 * s);
        let hi = Point::new(lo.x + s, lo.y + s);
        match self {
            Shape::Rect { min, max } => {
                min.x < hi.x && max.x > lo.x && min.y < hi.y && max.y > lo.y
            }
            Shape::Circle { center, radius } => {
                let dx = (lo.x - center.x).max(0.0).max(center.x - hi.x);
                let dy = (lo.y - center.y).max(0.0).max(center.y - hi.y);
                dx * dx + dy * dy < radius * radius
            }
            Shape::Polygon { points } => {
                let centre = Point::new(lo.x + s / 2.0, lo.y + s / 2.0);
                if point_in_polygon(centre, points) {
                    return true;
                }
                let strictly_inside =
                    |p: &Point| p.x > lo.x && p.x < hi.x && p.y > lo.y && p.y < hi.y;
                if points.iter().any(strictly_inside) {
                    return true;
                }
                let n = points.len();
                (0..n).any(|i| {
                    let (a, b) = (points[i], points[(i + 1) % n]);
                    // An edge through the open square: distance zero and not merely
                    // running along its boundary.
                    segment_box_distance(a, b, lo, hi) == 0.0 && {
                        let m = Point::new((a.x + b.x) / 2.0, (a.y + b.y) / 2.0);
                        let clipped_inside = segment_crosses_open_box(a, b, lo, hi);
                        clipped_inside || strictly_inside(&m)
                    }
                })
            }
        }
    }

    /// The cells the shape overlaps (conservative for obstacles: a cell partly covered
    /// counts), clipped to the grid, in row-major order.
    pub fn cells(&self, grid: &Grid) -> Vec<Cell> {
        let (lo, hi) = self.bbox();
        let s = grid.cell_size();
        let x0 = ((lo.x / s).floor().max(0.0)) as i64;
        let y0 = ((lo.y / s).floor().max(0.0)) as i64;
        let x1 = ((hi.x / s).floor()).min(grid.width() as f64 - 1.0) as i64;
        let y1 = ((hi.y / s).floor()).min(grid.height() as f64 - 1.0) as i64;
        let mut out = Vec::new();
        for y in y0..=y1 {
            for x in x0..=x1 {
                if let Some(c) = grid.checked_cell(x, y)
                    && self.overlaps_cell(grid, c)
                {
                    out.push(c);
                }
            }
        }
        out
    }
}

/// Whether segment `ab` passes through the interior of the box `lo..hi` (touching its
/// edge or a corner is not enough).
pub fn segment_crosses_open_box(a: Point, b: Point, lo: Point, hi: Point) -> bool {
    // Liang-Barsky clip against the closed box, then test the clipped midpoint.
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
        }
    }
    if t0 >= t1 {
        return false;
    }
    let m = a + d * ((t0 + t1) / 2.0);
    m.x > lo.x && m.x < hi.x && m.y > lo.y && m.y < hi.y
}

/// Even-odd point-in-polygon test; points on an edge count as inside.
pub fn point_in_polygon(p: Point, poly: &[Point]) -> bool {
    let n = poly.len();
    if n < 3 {
        return false;
    }
    let mut inside = false;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if crate::geometry::point_segment_distance(p, a, b) < 1e-12 {
            return true;
        }
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rect_rasterises_to_overlapped_cells() {
        let g = Grid::new(10, 10, 1.0).unwrap();
        let r = Shape::Rect {
            min: Point::new(2.0, 3.0),
            max: Point::new(4.5, 4.0),
        };
        let cells = r.cells(&g);
        // x in 2..=4, y = 3 only (touching y = 4 does not count).
        assert_eq!(
            cells,
            vec![Cell::new(2, 3), Cell::new(3, 3), Cell::new(4, 3)]
        );
    }

    #[test]
    fn small_circle_still_marks_its_cell() {
        let g = Grid::new(10, 10, 1.0).unwrap();
        let c = Shape::Circle {
            center: Point::new(5.2, 5.7),
            radius: 0.1,
        };
        assert_eq!(c.cells(&g), vec![Cell::new(5, 5)]);
    }

    #[test]
    fn polygon_triangle_covers_its_interior() {
        let g = Grid::new(10, 10, 1.0).unwrap();
        let t = Shape::Polygon {
            points: vec![
                Point::new(0.0, 0.0),
                Point::new(6.0, 0.0),
                Point::new(0.0, 6.0),
            ],
        };
        let cells = t.cells(&g);
        assert!(cells.contains(&Cell::new(0, 0)));
        assert!(cells.contains(&Cell::new(2, 2)));
        assert!(
            !cells.contains(&Cell::new(3, 3)),
            "(3,3) touches the hypotenuse only at a corner"
        );
        assert!(!cells.contains(&Cell::new(5, 5)));
        assert!((t.area() - 18.0).abs() < 1e-9);
    }

    #[test]
    fn degenerate_shapes_are_rejected() {
        assert!(
            Shape::Circle {
                center: Point::new(0.0, 0.0),
                radius: -1.0
            }
            .validate()
            .is_err()
        );
        assert!(
            Shape::Rect {
                min: Point::new(1.0, 0.0),
                max: Point::new(0.0, 1.0)
            }
            .validate()
            .is_err()
        );
        assert!(
            Shape::Polygon {
                points: vec![Point::new(0.0, 0.0)]
            }
            .validate()
            .is_err()
        );
    }
}
