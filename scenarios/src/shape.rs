//! Shape keys (`shape`, `min`, `max`, `center`, `radius`, `points`) to
//! [`field_model::Shape`], with errors naming the key at fault.

use crate::error::{ScenarioError, Source};
use crate::file::{RawArray, ShapeKeys, ShapeKind, XY};
use field_model::{Point, Shape, Vector};

/// Most vertices a polygon may have (the simplicity check is quadratic).
pub(crate) const MAX_POLYGON_POINTS: usize = 2_000;
/// Most shapes one `array` may expand to.
pub(crate) const MAX_ARRAY_COPIES: u64 = 200_000;

/// The field's extent, for "inside the field" checks.
#[derive(Clone, Copy)]
pub(crate) struct Extent {
    pub width_m: f64,
    pub height_m: f64,
}

impl Extent {
    fn tol(&self) -> f64 {
        1e-9 * self.width_m.max(self.height_m).max(1.0)
    }

    /// Whether a point lies in the closed field rectangle.
    pub fn contains(&self, p: Point) -> bool {
        let t = self.tol();
        p.x >= -t && p.y >= -t && p.x <= self.width_m + t && p.y <= self.height_m + t
    }

    /// Whether the box `p + lo ..= p + hi` (a footprint's bounding box at `p`) touches
    /// the closed field rectangle.
    pub fn touched_by(&self, p: Point, lo: Point, hi: Point) -> bool {
        let t = self.tol();
        p.x + hi.x >= -t
            && p.y + hi.y >= -t
            && p.x + lo.x <= self.width_m + t
            && p.y + lo.y <= self.height_m + t
    }

    /// Whether a point lies in a cell of the field (the east and north edges are
    /// outside: they belong to no cell).
    pub fn contains_in_cells(&self, p: Point) -> bool {
        p.x >= 0.0 && p.y >= 0.0 && p.x < self.width_m && p.y < self.height_m
    }

    pub fn describe(&self) -> String {
        format!("[0, {}] x [0, {}] m", self.width_m, self.height_m)
    }
}

pub(crate) fn point(xy: XY) -> Point {
    Point::new(xy[0], xy[1])
}

pub(crate) fn finite_xy(xy: XY) -> bool {
    xy[0].is_finite() && xy[1].is_finite()
}

pub(crate) fn fmt_xy(xy: XY) -> String {
    format!("[{}, {}]", xy[0], xy[1])
}

/// Builds the shape described by `keys` at `prefix` (e.g. `obstacles[3]`). With
/// `default_center`, a circle without `center` is centred there (equipment
/// footprints are centred on their reference point).
pub(crate) fn build_shape(
    src: &Source<'_>,
    prefix: &str,
    keys: &ShapeKeys<'_>,
    default_center: Option<XY>,
) -> Result<Shape, ScenarioError> {
    let k = |name: &str| format!("{prefix}.{name}");
    let unused = |name: &str, kind: &str| {
        src.invalid(
            k(name),
            format!("not used by a {kind}; remove it or change `shape`"),
        )
    };
    let finite = |name: &str, xy: XY| {
        if finite_xy(xy) {
            Ok(point(xy))
        } else {
            Err(src.invalid(k(name), format!("must be finite, got {}", fmt_xy(xy))))
        }
    };
    match keys.shape {
        ShapeKind::Rect => {
            for (name, set) in [
                ("center", keys.center.is_some()),
                ("radius", keys.radius.is_some()),
                ("points", keys.points.is_some()),
            ] {
                if set {
                    return Err(unused(name, "rect"));
                }
            }
            let min = keys.min.ok_or_else(|| {
                src.invalid(k("min"), "a rect needs `min` = [x, y] (south-west corner)")
            })?;
            let max = keys.max.ok_or_else(|| {
                src.invalid(k("max"), "a rect needs `max` = [x, y] (north-east corner)")
            })?;
            let (lo, hi) = (finite("min", min)?, finite("max", max)?);
            if lo.x >= hi.x || lo.y >= hi.y {
                return Err(src.invalid(
                    k("max"),
                    format!(
                        "must be north-east of min on both axes, got min {} max {}",
                        fmt_xy(min),
                        fmt_xy(max)
                    ),
                ));
            }
            Ok(Shape::Rect { min: lo, max: hi })
        }
        ShapeKind::Circle => {
            for (name, set) in [
                ("min", keys.min.is_some()),
                ("max", keys.max.is_some()),
                ("points", keys.points.is_some()),
            ] {
                if set {
                    return Err(unused(name, "circle"));
                }
            }
            let center = match (keys.center, default_center) {
                (Some(c), _) => finite("center", c)?,
                (None, Some(c)) => point(c),
                (None, None) => {
                    return Err(src.invalid(k("center"), "a circle needs `center` = [x, y]"));
                }
            };
            let radius = keys
                .radius
                .ok_or_else(|| src.invalid(k("radius"), "a circle needs `radius` (metres)"))?;
            if !(radius.is_finite() && radius > 0.0) {
                return Err(src.invalid(k("radius"), format!("must be positive, got {radius}")));
            }
            Ok(Shape::Circle { center, radius })
        }
        ShapeKind::Polygon => {
            for (name, set) in [
                ("min", keys.min.is_some()),
                ("max", keys.max.is_some()),
                ("center", keys.center.is_some()),
                ("radius", keys.radius.is_some()),
            ] {
                if set {
                    return Err(unused(name, "polygon"));
                }
            }
            let pts = keys.points.ok_or_else(|| {
                src.invalid(k("points"), "a polygon needs `points` = [[x, y], ...]")
            })?;
            if pts.len() < 3 {
                return Err(src.invalid(
                    k("points"),
                    format!("a polygon needs at least 3 points, got {}", pts.len()),
                ));
            }
            if pts.len() > MAX_POLYGON_POINTS {
                return Err(src.invalid(
                    k("points"),
                    format!(
                        "a polygon may have at most {MAX_POLYGON_POINTS} points, got {}",
                        pts.len()
                    ),
                ));
            }
            let mut points = Vec::with_capacity(pts.len());
            for (i, &xy) in pts.iter().enumerate() {
                points.push(finite(&format!("points[{i}]"), xy)?);
            }
            match polygon_fault(&points) {
                Some(PolygonFault::Crossing(i, j)) => Err(src.invalid(
                    k("points"),
                    format!(
                        "the polygon crosses itself: edge {i} (points[{i}] to its successor) meets edge {j}"
                    ),
                )),
                Some(PolygonFault::NoArea) => Err(src.invalid(
                    k("points"),
                    "the polygon has no area (all points on a line)",
                )),
                None => Ok(Shape::Polygon { points }),
            }
        }
    }
}

/// Checks that a shape lies inside the field; the error names the key at fault.
pub(crate) fn check_inside(
    src: &Source<'_>,
    prefix: &str,
    shape: &Shape,
    extent: Extent,
    what: &str,
) -> Result<(), ScenarioError> {
    let outside = |key: String, detail: String| {
        src.invalid(
            key,
            format!(
                "{detail}: the {what} must lie inside the field {}",
                extent.describe()
            ),
        )
    };
    match shape {
        Shape::Rect { min, max } => {
            if !extent.contains(*min) {
                return Err(outside(
                    format!("{prefix}.min"),
                    format!("corner ({}, {}) m is outside", min.x, min.y),
                ));
            }
            if !extent.contains(*max) {
                return Err(outside(
                    format!("{prefix}.max"),
                    format!("corner ({}, {}) m is outside", max.x, max.y),
                ));
            }
        }
        Shape::Circle { center, radius } => {
            let (lo, hi) = shape.bbox();
            if !extent.contains(*center) {
                return Err(outside(
                    format!("{prefix}.center"),
                    format!("centre ({}, {}) m is outside", center.x, center.y),
                ));
            }
            if !extent.contains(lo) || !extent.contains(hi) {
                return Err(outside(
                    format!("{prefix}.radius"),
                    format!(
                        "radius {radius} m around ({}, {}) reaches past the field edge",
                        center.x, center.y
                    ),
                ));
            }
        }
        Shape::Polygon { points } => {
            if let Some(i) = points.iter().position(|p| !extent.contains(*p)) {
                let p = points[i];
                return Err(outside(
                    format!("{prefix}.points[{i}]"),
                    format!("point ({}, {}) m is outside", p.x, p.y),
                ));
            }
        }
    }
    Ok(())
}

/// One copy of an `array`: its (column, row) label and its offset from the original.
pub(crate) type ArrayCopy = ((u32, u32), Vector);

/// The translations of an `array`, row by row, with their (column, row) labels.
pub(crate) fn array_offsets(
    src: &Source<'_>,
    prefix: &str,
    array: Option<&RawArray>,
) -> Result<Vec<ArrayCopy>, ScenarioError> {
    let Some(a) = array else {
        return Ok(vec![((0, 0), Vector::zeros())]);
    };
    let key = format!("{prefix}.array");
    let [nx, ny] = a.count;
    if nx == 0 || ny == 0 {
        return Err(src.invalid(
            format!("{key}.count"),
            format!("needs at least one copy on each axis, got [{nx}, {ny}]"),
        ));
    }
    let total = nx as u64 * ny as u64;
    if total > MAX_ARRAY_COPIES {
        return Err(src.invalid(
            format!("{key}.count"),
            format!("expands to {total} shapes, at most {MAX_ARRAY_COPIES} are allowed"),
        ));
    }
    if !finite_xy(a.step) {
        return Err(src.invalid(
            format!("{key}.step"),
            format!("must be finite, got {}", fmt_xy(a.step)),
        ));
    }
    if (nx > 1 && a.step[0] == 0.0) || (ny > 1 && a.step[1] == 0.0) {
        return Err(src.invalid(
            format!("{key}.step"),
            format!(
                "copies would stack on each other: step {} with count [{nx}, {ny}] needs a non-zero step on every axis with more than one copy",
                fmt_xy(a.step)
            ),
        ));
    }
    let mut out = Vec::with_capacity(total as usize);
    for j in 0..ny {
        for i in 0..nx {
            // Column i steps east by step[0]; row j steps north by step[1].
            out.push((
                (i, j),
                Vector::new(i as f64 * a.step[0], j as f64 * a.step[1]),
            ));
        }
    }
    Ok(out)
}

/// Why a polygon of finite points is not a simple polygon with area.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PolygonFault {
    /// Edge `i` (point `i` to its successor) meets edge `j`.
    Crossing(usize, usize),
    /// All points on a line.
    NoArea,
}

/// What is wrong with a polygon of 3 to [`MAX_POLYGON_POINTS`] finite points, if
/// anything: it crosses itself or has no area.
pub(crate) fn polygon_fault(points: &[Point]) -> Option<PolygonFault> {
    if let Some((i, j)) = self_intersection(points) {
        return Some(PolygonFault::Crossing(i, j));
    }
    let area = Shape::Polygon {
        points: points.to_vec(),
    }
    .area();
    if !area.is_finite() || area <= 0.0 {
        return Some(PolygonFault::NoArea);
    }
    None
}

/// The first pair of non-adjacent polygon edges that intersect, if any.
fn self_intersection(points: &[Point]) -> Option<(usize, usize)> {
    let n = points.len();
    let edge = |i: usize| (points[i], points[(i + 1) % n]);
    for i in 0..n {
        for j in (i + 1)..n {
            // Adjacent edges share a vertex: only a fold back along the same line counts.
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            let (a, b) = edge(i);
            let (c, d) = edge(j);
            if adjacent {
                if n > 3 && collinear_overlap(a, b, c, d) {
                    return Some((i, j));
                }
                continue;
            }
            if segments_intersect(a, b, c, d) {
                return Some((i, j));
            }
        }
    }
    None
}

fn orient(a: Point, b: Point, c: Point) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

fn on_segment(a: Point, b: Point, p: Point) -> bool {
    p.x >= a.x.min(b.x) && p.x <= a.x.max(b.x) && p.y >= a.y.min(b.y) && p.y <= a.y.max(b.y)
}

fn segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool {
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    if ((o1 > 0.0 && o2 < 0.0) || (o1 < 0.0 && o2 > 0.0))
        && ((o3 > 0.0 && o4 < 0.0) || (o3 < 0.0 && o4 > 0.0))
    {
        return true;
    }
    (o1 == 0.0 && on_segment(a, b, c))
        || (o2 == 0.0 && on_segment(a, b, d))
        || (o3 == 0.0 && on_segment(c, d, a))
        || (o4 == 0.0 && on_segment(c, d, b))
}

/// Two edges sharing a vertex that run back over each other.
fn collinear_overlap(a: Point, b: Point, c: Point, d: Point) -> bool {
    if orient(a, b, c) != 0.0 || orient(a, b, d) != 0.0 {
        return false;
    }
    let u = b - a;
    let v = d - c;
    u.dot(&v) < 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[(f64, f64)]) -> Vec<Point> {
        v.iter().map(|&(x, y)| Point::new(x, y)).collect()
    }

    #[test]
    fn bow_tie_crosses_itself_and_square_does_not() {
        let square = pts(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]);
        assert_eq!(self_intersection(&square), None);
        let bow = pts(&[(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)]);
        assert!(self_intersection(&bow).is_some());
        let concave = pts(&[(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (2.0, 1.0), (0.0, 4.0)]);
        assert_eq!(self_intersection(&concave), None);
        let spike = pts(&[(0.0, 0.0), (2.0, 0.0), (1.0, 0.0), (1.0, 1.0)]);
        assert!(self_intersection(&spike).is_some(), "folds back on itself");
    }
}
