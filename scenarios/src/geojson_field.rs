//! Fields drawn on a map: a GeoJSON FeatureCollection in WGS84 lon/lat, projected
//! into field-frame metres ([`GeoField`]). `field.geojson` loads one into a scenario;
//! `agrifleet import` writes one out as a scenario in metres.
//!
//! Each feature's `agrifleet` property says what it is (`boundary`, `obstacle`,
//! `hidden`, `no_fly`, `interest`); the conventions are in `scenarios/README.md`
//! ("GeoJSON fields").

use crate::error::{GeoJsonFault, ScenarioError};
use crate::geo::GeoReference;
use crate::scenario::ZoneKind;
use crate::shape::{MAX_POLYGON_POINTS, PolygonFault, polygon_fault};
use field_model::{Point, Shape};
use geojson::{Feature, GeoJson, GeometryValue, JsonValue, Position};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Largest GeoJSON file read, bytes (as a scenario file).
pub(crate) const MAX_GEOJSON_BYTES: u64 = crate::scenario::MAX_FILE_BYTES;
/// How far a feature may reach past the boundary's projected bounding box, metres:
/// GeoJSON edges are straight in lon/lat, the field's in metres, and over a few
/// kilometres the two part by centimetres to decimetres.
pub(crate) const FEATURE_SLACK_M: f64 = 1.0;
/// Widest boundary, degrees of longitude: wider, it crosses the 180th meridian (or
/// is no field).
const MAX_LON_SPAN_DEG: f64 = 180.0;

/// What a GeoJSON feature other than the boundary is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum GeoFeatureKind {
    /// `"obstacle"`: a static obstacle the coordinator knows (as `[[obstacles]]`).
    Obstacle,
    /// `"hidden"`: an obstacle only the true world has (as `[[hidden]]`).
    Hidden,
    /// `"no_fly"` or `"interest"` (with its `weight`): a zone (as `[[zones]]`).
    Zone(ZoneKind),
}

impl GeoFeatureKind {
    /// The `agrifleet` property value that names this kind.
    pub fn name(&self) -> &'static str {
        match self {
            GeoFeatureKind::Obstacle => "obstacle",
            GeoFeatureKind::Hidden => "hidden",
            GeoFeatureKind::Zone(ZoneKind::NoFly) => "no_fly",
            GeoFeatureKind::Zone(ZoneKind::Interest { .. }) => "interest",
        }
    }
}

/// One shape from a GeoJSON feature, in field-frame metres.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GeoFeature {
    /// 0-based index of its feature in the FeatureCollection.
    pub feature: usize,
    /// The feature's `name` (or `features[i]`); a MultiPolygon's parts get
    /// ` part k` appended, the boundary's holes are `<boundary name> hole k`.
    pub name: String,
    /// What it is. The boundary's holes are obstacles.
    pub kind: GeoFeatureKind,
    /// A polygon, or a circle for a Point with `radius_m`.
    pub shape: Shape,
}

/// A field read from a GeoJSON FeatureCollection, projected into field-frame metres.
///
/// The projection ([`GeoReference`]) is centred on the boundary's lon/lat bounding
/// box; the frame's origin is the south-west corner of the projected bounding box of
/// the boundary and every feature, so everything lies in `[0, width_m] x [0,
/// height_m]` with x east and y north. Positions are rounded to the millimetre.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GeoField {
    /// The file it was read from.
    pub path: PathBuf,
    /// Where the field frame sits on the earth.
    pub reference: GeoReference,
    /// Extent east of the projected bounding box, metres.
    pub width_m: f64,
    /// Extent north of the projected bounding box, metres.
    pub height_m: f64,
    /// 0-based index of the boundary feature.
    pub boundary_feature: usize,
    /// The boundary feature's `name` (or `features[i]`).
    pub boundary_name: String,
    /// The boundary's outer ring, field-frame metres (not closed explicitly); cells
    /// outside it are not flyable.
    pub boundary: Vec<Point>,
    /// The boundary's holes (as obstacles), then every other feature's shapes, in
    /// file order.
    pub features: Vec<GeoFeature>,
}

impl GeoField {
    /// The grid a cell edge of `cell_size_m` metres gives this field, `(columns,
    /// rows)`: the bounding box rounded up to whole cells, where a length at most 1 %
    /// of a cell over a whole number of cells does not add one (the boundary rule's
    /// tolerance: such a column would be all outside the boundary). `u64::MAX` on an
    /// axis with more than [`MAX_CELLS`](crate::MAX_CELLS) cells.
    pub fn grid_cells(&self, cell_size_m: f64) -> (u64, u64) {
        (
            cells_to_fit(self.width_m, cell_size_m),
            cells_to_fit(self.height_m, cell_size_m),
        )
    }
}

fn cells_to_fit(length: f64, cell: f64) -> u64 {
    let n = length / cell;
    if !n.is_finite() || n > crate::MAX_CELLS as f64 {
        return u64::MAX;
    }
    ((n - crate::boundary::BOUNDARY_TOLERANCE).ceil() as u64).max(1)
}

/// A fault, before it is located in a file.
struct Fault {
    json_line: Option<usize>,
    feature: Option<(usize, Option<String>)>,
    message: String,
}

impl Fault {
    fn file(message: impl Into<String>) -> Self {
        Fault {
            json_line: None,
            feature: None,
            message: message.into(),
        }
    }

    fn into_error(self, path: &Path) -> ScenarioError {
        let (feature, feature_name) = match self.feature {
            Some((i, name)) => (Some(i), name),
            None => (None, None),
        };
        ScenarioError::GeoJson {
            file: path.display().to_string(),
            line: self.json_line,
            key: None,
            fault: Box::new(GeoJsonFault {
                path: path.to_path_buf(),
                json_line: self.json_line,
                feature,
                feature_name,
                message: self.message,
            }),
        }
    }
}

/// The feature a fault is about.
#[derive(Clone)]
struct At {
    index: usize,
    name: Option<String>,
}

impl At {
    fn fault(&self, message: impl Into<String>) -> Fault {
        Fault {
            json_line: None,
            feature: Some((self.index, self.name.clone())),
            message: message.into(),
        }
    }

    fn label(&self) -> String {
        match &self.name {
            Some(n) => n.clone(),
            None => format!("features[{}]", self.index),
        }
    }
}

/// What the `agrifleet` property says a feature is.
#[derive(Clone, Copy)]
enum Role {
    Boundary,
    Shape(GeoFeatureKind),
}

/// A ring in lon/lat degrees, not closed.
type Ring = Vec<(f64, f64)>;

impl GeoField {
    /// Reads and projects the GeoJSON file at `path`. Errors name the file, the
    /// feature (index and name) and what is wrong.
    pub fn read(path: impl AsRef<Path>) -> Result<GeoField, ScenarioError> {
        let path = path.as_ref();
        let cannot = |e: std::io::Error| {
            Fault::file(format!("cannot read the GeoJSON file: {e}")).into_error(path)
        };
        let meta = std::fs::metadata(path).map_err(cannot)?;
        if meta.len() > MAX_GEOJSON_BYTES {
            return Err(Fault::file(format!(
                "the file has {} bytes, at most {MAX_GEOJSON_BYTES} are read",
                meta.len()
            ))
            .into_error(path));
        }
        let text = std::fs::read_to_string(path).map_err(cannot)?;
        Self::parse(&text, path)
    }

    /// Parses and projects GeoJSON text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<GeoField, ScenarioError> {
        parse(text, path).map_err(|f| f.into_error(path))
    }
}

fn parse(text: &str, path: &Path) -> Result<GeoField, Fault> {
    let features = match text.parse::<GeoJson>() {
        Ok(GeoJson::FeatureCollection(fc)) => fc.features,
        Ok(GeoJson::Feature(_)) => {
            return Err(Fault::file(
                "the file holds a single Feature; a field is a FeatureCollection (a boundary and what is in it)",
            ));
        }
        Ok(GeoJson::Geometry(g)) => {
            return Err(Fault::file(format!(
                "the file holds a bare {} geometry; a field is a FeatureCollection of Features whose `agrifleet` property says what each is",
                g.value.type_name()
            )));
        }
        Err(geojson::Error::MalformedGeoJson(e)) => {
            let full = e.to_string();
            // serde_json ends its message with " at line L column C"; the line goes
            // into the location.
            let message = match full.rfind(" at line ") {
                Some(i) => format!("{} (column {})", &full[..i], e.column()),
                None => full.clone(),
            };
            return Err(Fault {
                json_line: (e.line() > 0).then_some(e.line()),
                feature: None,
                message: format!("not valid GeoJSON: {message}"),
            });
        }
        Err(e) => return Err(Fault::file(format!("not valid GeoJSON: {e}"))),
    };

    // Roles first: the boundary decides the projection every other feature needs.
    let (roles, boundary) = roles(&features)?;
    let (b_at, b_feature) = (roles[boundary].0.clone(), &features[boundary]);
    check_boundary_properties(&b_at, b_feature)?;
    let b_rings = boundary_rings(&b_at, b_feature)?;

    let reference = centre_of(&b_at, &b_rings[0])?;
    let project = |ring: &Ring| projected(&reference, ring);

    // Shapes in projected metres (east, north of the centre), frame shift later.
    let outer = project(&b_rings[0]);
    check_polygon(&b_at, 0, &outer)?;
    let (lo, hi) = bbox(&outer);
    let mut shapes: Vec<GeoFeature> = Vec::new();
    for (k, hole) in b_rings[1..].iter().enumerate() {
        let points = project(hole);
        check_polygon(&b_at, k + 1, &points)?;
        shapes.push(GeoFeature {
            feature: b_at.index,
            name: format!("{} hole {}", b_at.label(), k + 1),
            kind: GeoFeatureKind::Obstacle,
            shape: Shape::Polygon { points },
        });
    }
    for ((at, role), feature) in roles.iter().zip(&features) {
        let Role::Shape(kind) = *role else { continue };
        for (part, shape) in feature_shapes(at, feature, &reference)? {
            let name = match part {
                Some(k) => format!("{} part {k}", at.label()),
                None => at.label(),
            };
            shapes.push(GeoFeature {
                feature: at.index,
                name,
                kind,
                shape,
            });
        }
    }

    // Every shape within the boundary's bounding box, up to the slack.
    let (mut flo, mut fhi) = (lo, hi);
    for s in &shapes {
        let (slo, shi) = s.shape.bbox();
        let beyond = (lo.x - slo.x)
            .max(lo.y - slo.y)
            .max(shi.x - hi.x)
            .max(shi.y - hi.y);
        if beyond > FEATURE_SLACK_M {
            let at = roles[s.feature].0.clone();
            return Err(at.fault(format!(
                "'{}' reaches {beyond:.2} m past the boundary's bounding box ({:.2} x {:.2} m); every feature must lie within {FEATURE_SLACK_M} m of it",
                s.name,
                hi.x - lo.x,
                hi.y - lo.y
            )));
        }
        flo = Point::new(flo.x.min(slo.x), flo.y.min(slo.y));
        fhi = Point::new(fhi.x.max(shi.x), fhi.y.max(shi.y));
    }

    let reference = GeoReference {
        east_m: flo.x,
        north_m: flo.y,
        ..reference
    };
    // Into the frame, rounded to the millimetre (8 decimals of a degree are about
    // one): what `agrifleet import` writes is then the very same field.
    let frame = |p: Point| Point::new(mm(p.x - flo.x), mm(p.y - flo.y));
    let boundary = frame_ring(&b_at, &outer, frame)?;
    let mut features = Vec::with_capacity(shapes.len());
    for f in shapes {
        let shape = match &f.shape {
            Shape::Polygon { points } => Shape::Polygon {
                points: frame_ring(&roles[f.feature].0, points, frame)?,
            },
            Shape::Circle { center, radius } => Shape::Circle {
                center: frame(*center),
                radius: mm(*radius).max(0.001),
            },
            Shape::Rect { min, max } => Shape::Rect {
                min: frame(*min),
                max: frame(*max),
            },
        };
        features.push(GeoFeature { shape, ..f });
    }
    Ok(GeoField {
        path: path.to_path_buf(),
        reference,
        width_m: mm(fhi.x - flo.x),
        height_m: mm(fhi.y - flo.y),
        boundary_feature: b_at.index,
        boundary_name: b_at.label(),
        boundary,
        features,
    })
}

/// Metres rounded to the millimetre.
fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// A projected ring moved into the frame by `frame` (which rounds), without the
/// repeats rounding may make, still a simple polygon with area.
fn frame_ring(
    at: &At,
    points: &[Point],
    frame: impl Fn(Point) -> Point,
) -> Result<Vec<Point>, Fault> {
    let mut out: Vec<Point> = Vec::with_capacity(points.len());
    for &p in points {
        let q = frame(p);
        if out.last() != Some(&q) {
            out.push(q);
        }
    }
    if out.len() > 1 && out.first() == out.last() {
        out.pop();
    }
    if out.len() < 3 || polygon_fault(&out).is_some() {
        return Err(at.fault(
            "rounded to the millimetre in the field frame, its positions no longer make a simple polygon (some are less than a millimetre apart)",
        ));
    }
    Ok(out)
}

/// Each feature's reference and role, and the index of the one boundary.
fn roles(features: &[Feature]) -> Result<(Vec<(At, Role)>, usize), Fault> {
    let mut roles: Vec<(At, Role)> = Vec::with_capacity(features.len());
    let mut boundary: Option<usize> = None;
    for (index, feature) in features.iter().enumerate() {
        let at = At {
            index,
            name: name_of(feature).map_err(|m| At { index, name: None }.fault(m))?,
        };
        let role = role_of(&at, feature)?;
        if let Role::Boundary = role {
            if let Some(first) = boundary {
                let first = &roles[first].0;
                return Err(at.fault(format!(
                    "a second boundary; features[{}] ('{}') is already the boundary, and a field has one",
                    first.index,
                    first.label()
                )));
            }
            boundary = Some(index);
        }
        roles.push((at, role));
    }
    let boundary = boundary.ok_or_else(|| {
        Fault::file(
            "no feature has `\"agrifleet\": \"boundary\"`: a field needs exactly one boundary Polygon",
        )
    })?;
    Ok((roles, boundary))
}

/// The feature's `name`: a non-empty string, or absent (null and empty count as
/// absent: GIS tools write them for unnamed features).
fn name_of(feature: &Feature) -> Result<Option<String>, String> {
    match feature.property("name") {
        None | Some(JsonValue::Null) => Ok(None),
        Some(JsonValue::String(s)) if s.trim().is_empty() => Ok(None),
        Some(JsonValue::String(s)) => Ok(Some(s.clone())),
        Some(v) => Err(format!("property `name` must be a string, got {v}")),
    }
}

const ROLES: &str = "\"boundary\", \"obstacle\", \"hidden\", \"no_fly\" or \"interest\"";

fn role_of(at: &At, feature: &Feature) -> Result<Role, Fault> {
    let kind = match feature.property("agrifleet") {
        None => {
            return Err(at.fault(format!(
                "has no `agrifleet` property; it says what the feature is: {ROLES}"
            )));
        }
        Some(JsonValue::String(s)) => s.as_str(),
        Some(v) => {
            return Err(at.fault(format!(
                "property `agrifleet` must be a string, one of {ROLES}; got {v}"
            )));
        }
    };
    if !["boundary", "obstacle", "hidden", "no_fly", "interest"].contains(&kind) {
        return Err(at.fault(format!(
            "unknown `agrifleet` value \"{kind}\"; expected {ROLES}"
        )));
    }
    let weight = number_property(at, feature, "weight")?;
    if weight.is_some() && kind != "interest" {
        return Err(at.fault(format!(
            "property `weight` is only for interest zones, this is \"{kind}\""
        )));
    }
    Ok(match kind {
        "boundary" => Role::Boundary,
        "obstacle" => Role::Shape(GeoFeatureKind::Obstacle),
        "hidden" => Role::Shape(GeoFeatureKind::Hidden),
        "no_fly" => Role::Shape(GeoFeatureKind::Zone(ZoneKind::NoFly)),
        "interest" => {
            let weight = weight.unwrap_or(2.0);
            if !(weight.is_finite() && weight > 0.0 && weight <= 1000.0) {
                return Err(at.fault(format!(
                    "property `weight` must be in (0, 1000] (times the ordinary interest of 1), got {weight}"
                )));
            }
            Role::Shape(GeoFeatureKind::Zone(ZoneKind::Interest { weight }))
        }
        _ => unreachable!("checked above"),
    })
}

/// A numeric property, if present (null counts as absent).
fn number_property(at: &At, feature: &Feature, key: &str) -> Result<Option<f64>, Fault> {
    match feature.property(key) {
        None | Some(JsonValue::Null) => Ok(None),
        Some(JsonValue::Number(n)) => match n.as_f64() {
            Some(v) => Ok(Some(v)),
            None => Err(at.fault(format!("property `{key}` must be a number, got {n}"))),
        },
        Some(v) => Err(at.fault(format!("property `{key}` must be a number, got {v}"))),
    }
}

fn check_boundary_properties(at: &At, feature: &Feature) -> Result<(), Fault> {
    if number_property(at, feature, "radius_m")?.is_some() {
        return Err(
            at.fault("property `radius_m` is only for Point features; the boundary is a Polygon")
        );
    }
    Ok(())
}

/// The boundary's rings in lon/lat: outer first, then holes. A Polygon, or a
/// MultiPolygon of one part (as GIS tools often write every polygon).
fn boundary_rings(at: &At, feature: &Feature) -> Result<Vec<Ring>, Fault> {
    let value = geometry(at, feature)?;
    let polygon = match value {
        GeometryValue::Polygon { coordinates } => coordinates,
        GeometryValue::MultiPolygon { coordinates } if coordinates.len() == 1 => &coordinates[0],
        GeometryValue::MultiPolygon { coordinates } => {
            return Err(at.fault(format!(
                "the boundary is a MultiPolygon of {} parts; it must be one Polygon (its holes are obstacles): fly the parts as separate scenarios",
                coordinates.len()
            )));
        }
        other => {
            return Err(at.fault(format!(
                "the boundary is a {}; it must be a Polygon",
                other.type_name()
            )));
        }
    };
    polygon_rings(at, polygon, true)
}

fn geometry<'a>(at: &At, feature: &'a Feature) -> Result<&'a GeometryValue, Fault> {
    feature
        .geometry
        .as_ref()
        .map(|g| &g.value)
        .ok_or_else(|| at.fault("has no geometry"))
}

/// The rings of one GeoJSON polygon in lon/lat, checked: positions in range, rings
/// closed or not, 3 to 2 000 distinct points each. Holes only where `holes_allowed`.
fn polygon_rings(
    at: &At,
    polygon: &[Vec<Position>],
    holes_allowed: bool,
) -> Result<Vec<Ring>, Fault> {
    if polygon.is_empty() {
        return Err(at.fault("the polygon has no rings"));
    }
    if !holes_allowed && polygon.len() > 1 {
        return Err(at.fault(format!(
            "the polygon has {} hole{}; only the boundary's holes are used (as obstacles): draw the parts around a hole as separate polygons",
            polygon.len() - 1,
            if polygon.len() == 2 { "" } else { "s" }
        )));
    }
    let mut rings = Vec::with_capacity(polygon.len());
    for (r, ring) in polygon.iter().enumerate() {
        let mut points: Ring = Vec::with_capacity(ring.len());
        for (i, p) in ring.iter().enumerate() {
            let ll = lon_lat(p).map_err(|m| at.fault(format!("ring {r}, position {i}: {m}")))?;
            // Repeated positions (GIS exports have them) add nothing.
            if points.last() != Some(&ll) {
                points.push(ll);
            }
        }
        if points.len() > 1 && points.first() == points.last() {
            points.pop();
        }
        if points.len() < 3 {
            return Err(at.fault(format!(
                "ring {r} has {} distinct positions; a polygon ring needs at least 3",
                points.len()
            )));
        }
        if points.len() > MAX_POLYGON_POINTS {
            return Err(at.fault(format!(
                "ring {r} has {} positions, at most {MAX_POLYGON_POINTS} are allowed (simplify it)",
                points.len()
            )));
        }
        rings.push(points);
    }
    Ok(rings)
}

/// A position's (lon, lat), finite and in range; a third value (altitude) is ignored.
fn lon_lat(p: &Position) -> Result<(f64, f64), String> {
    let v = p.as_slice();
    let (lon, lat) = match v {
        [lon, lat, ..] => (*lon, *lat),
        _ => return Err(format!("needs [longitude, latitude], got {v:?}")),
    };
    if !(lon.is_finite() && (-180.0..=180.0).contains(&lon)) {
        return Err(format!(
            "longitude {lon} is outside [-180, 180] degrees (positions are [lon, lat])"
        ));
    }
    if !(lat.is_finite() && (-90.0..=90.0).contains(&lat)) {
        return Err(format!(
            "latitude {lat} is outside [-90, 90] degrees (positions are [lon, lat])"
        ));
    }
    Ok((lon, lat))
}

/// The projection centred on the ring's lon/lat bounding box.
fn centre_of(at: &At, ring: &Ring) -> Result<GeoReference, Fault> {
    let (mut lon0, mut lon1, mut lat0, mut lat1) = (180.0_f64, -180.0_f64, 90.0_f64, -90.0_f64);
    for &(lon, lat) in ring {
        lon0 = lon0.min(lon);
        lon1 = lon1.max(lon);
        lat0 = lat0.min(lat);
        lat1 = lat1.max(lat);
    }
    if lon1 - lon0 >= MAX_LON_SPAN_DEG {
        return Err(at.fault(format!(
            "the boundary spans {:.3} degrees of longitude; a field must not cross the 180th meridian",
            lon1 - lon0
        )));
    }
    Ok(GeoReference {
        origin_lon_deg: (lon0 + lon1) / 2.0,
        origin_lat_deg: (lat0 + lat1) / 2.0,
        east_m: 0.0,
        north_m: 0.0,
    })
}

/// A projected ring must be a simple polygon with area.
fn check_polygon(at: &At, ring: usize, points: &[Point]) -> Result<(), Fault> {
    match polygon_fault(points) {
        Some(PolygonFault::Crossing(i, j)) => Err(at.fault(format!(
            "ring {ring} crosses itself: edge {i} (position {i} to its successor) meets edge {j}"
        ))),
        Some(PolygonFault::NoArea) => {
            Err(at.fault(format!("ring {ring} has no area (all positions on a line)")))
        }
        None => Ok(()),
    }
}

/// A non-boundary feature's shapes in projected metres, each with its part number
/// (1-based) when the feature is a MultiPolygon of several parts.
/// A ring's points in projected metres (east, north of the projection centre).
fn projected(reference: &GeoReference, ring: &Ring) -> Vec<Point> {
    ring.iter()
        .map(|&(lon, lat)| {
            let (e, n) = reference.project(lon, lat);
            Point::new(e, n)
        })
        .collect()
}

fn feature_shapes(
    at: &At,
    feature: &Feature,
    reference: &GeoReference,
) -> Result<Vec<(Option<usize>, Shape)>, Fault> {
    let radius = number_property(at, feature, "radius_m")?;
    let project = |ring: &Ring| projected(reference, ring);
    let polygon = |p: &[Vec<Position>]| -> Result<Shape, Fault> {
        let rings = polygon_rings(at, p, false)?;
        let points = project(&rings[0]);
        check_polygon(at, 0, &points)?;
        Ok(Shape::Polygon { points })
    };
    let not_a_point = || {
        at.fault(format!(
            "property `radius_m` is only for Point features (a circle); this is a {}",
            geometry(at, feature).map_or("feature without geometry", |g| g.type_name())
        ))
    };
    match geometry(at, feature)? {
        GeometryValue::Polygon { coordinates } => {
            if radius.is_some() {
                return Err(not_a_point());
            }
            Ok(vec![(None, polygon(coordinates)?)])
        }
        GeometryValue::MultiPolygon { coordinates } => {
            if radius.is_some() {
                return Err(not_a_point());
            }
            if coordinates.is_empty() {
                return Err(at.fault("the MultiPolygon has no parts"));
            }
            let several = coordinates.len() > 1;
            coordinates
                .iter()
                .enumerate()
                .map(|(k, p)| {
                    polygon(p)
                        .map(|s| (several.then_some(k + 1), s))
                        .map_err(|f| Fault {
                            message: format!("part {k}: {}", f.message),
                            ..f
                        })
                })
                .collect()
        }
        GeometryValue::Point { coordinates } => {
            let Some(radius) = radius else {
                return Err(at.fault(
                    "a Point needs a `radius_m` property (metres) to be a circle",
                ));
            };
            if !(radius.is_finite() && radius > 0.0) {
                return Err(at.fault(format!(
                    "property `radius_m` must be a positive number of metres, got {radius}"
                )));
            }
            let (lon, lat) =
                lon_lat(coordinates).map_err(|m| at.fault(format!("position: {m}")))?;
            let (e, n) = reference.project(lon, lat);
            Ok(vec![(
                None,
                Shape::Circle {
                    center: Point::new(e, n),
                    radius,
                },
            )])
        }
        other => Err(at.fault(format!(
            "the geometry is a {}; a feature is a Polygon, a MultiPolygon, or a Point with `radius_m`",
            other.type_name()
        ))),
    }
}

fn bbox(points: &[Point]) -> (Point, Point) {
    Shape::Polygon {
        points: points.to_vec(),
    }
    .bbox()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(lon: f64, lat: f64, d: f64) -> String {
        format!(
            "[[[{lon}, {lat}], [{}, {lat}], [{}, {}], [{lon}, {}], [{lon}, {lat}]]]",
            lon + d,
            lon + d,
            lat + d,
            lat + d
        )
    }

    fn collection(features: &[String]) -> String {
        format!(
            r#"{{"type": "FeatureCollection", "features": [{}]}}"#,
            features.join(",")
        )
    }

    fn feature(props: &str, geometry: &str) -> String {
        format!(r#"{{"type": "Feature", "properties": {{{props}}}, "geometry": {geometry}}}"#)
    }

    fn polygon(coords: &str) -> String {
        format!(r#"{{"type": "Polygon", "coordinates": {coords}}}"#)
    }

    fn parse_err(text: &str) -> String {
        match GeoField::parse(text, Path::new("f.geojson")) {
            Ok(_) => panic!("accepted: {text}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_boundary_with_a_circle_fits_the_first_quadrant() {
        let text = collection(&[
            feature(
                r#""agrifleet": "boundary", "name": "north""#,
                &polygon(&square(8.54, 47.37, 0.002)),
            ),
            feature(
                r#""agrifleet": "hidden", "radius_m": 2.5"#,
                r#"{"type": "Point", "coordinates": [8.541, 47.371]}"#,
            ),
        ]);
        let f = GeoField::parse(&text, Path::new("f.geojson")).expect("valid");
        assert_eq!(f.boundary.len(), 4);
        assert_eq!(f.boundary_name, "north");
        assert!(f.width_m > 140.0 && f.width_m < 160.0, "{}", f.width_m);
        assert!(f.height_m > 215.0 && f.height_m < 230.0, "{}", f.height_m);
        for p in &f.boundary {
            assert!(p.x >= 0.0 && p.y >= 0.0 && p.x <= f.width_m && p.y <= f.height_m);
        }
        assert_eq!(f.features.len(), 1);
        assert_eq!(f.features[0].name, "features[1]");
        assert!(matches!(f.features[0].shape, Shape::Circle { radius, .. } if radius == 2.5));
        let (lon, lat) = f.reference.to_lon_lat(0.0, 0.0);
        assert!((lon - 8.54).abs() < 1e-9 && (lat - 47.37).abs() < 1e-9);
    }

    #[test]
    fn faults_name_the_feature() {
        let b = feature(
            r#""agrifleet": "boundary""#,
            &polygon(&square(8.54, 47.37, 0.002)),
        );
        let line =
            r#"{"type": "LineString", "coordinates": [[8.5401, 47.3701], [8.5402, 47.3702]]}"#;
        let e = parse_err(&collection(&[
            b.clone(),
            b.clone(),
            feature(r#""agrifleet": "obstacle", "name": "pond""#, line),
        ]));
        assert!(
            e.starts_with("f.geojson: features[1]: a second boundary; features[0]"),
            "{e}"
        );
        let e = parse_err(&collection(&[
            b.clone(),
            feature(
                r#""agrifleet": "obstacle""#,
                &polygon(&square(8.5405, 47.3705, 0.0001)),
            ),
            feature(r#""agrifleet": "obstacle", "name": "pond""#, line),
        ]));
        assert_eq!(
            e,
            "f.geojson: features[2] ('pond'): the geometry is a LineString; a feature is a Polygon, a MultiPolygon, or a Point with `radius_m`"
        );
        let e = parse_err(&collection(&[b.clone(), feature(r#""name": "x""#, line)]));
        assert!(
            e.contains("features[1] ('x'): has no `agrifleet` property"),
            "{e}"
        );
        let e = parse_err(&collection(&[feature(
            r#""agrifleet": "boundary""#,
            &polygon("[[[8.54, 47.37], [8.55, 47.38], [8.55, 47.37], [8.54, 47.38]]]"),
        )]));
        assert!(e.contains("ring 0 crosses itself"), "{e}");
        let e = parse_err(&collection(&[feature(
            r#""agrifleet": "boundary""#,
            &polygon("[[[8.54, 47.37], [190.0, 47.37], [8.55, 47.38]]]"),
        )]));
        assert!(e.contains("ring 0, position 1: longitude 190"), "{e}");
        let e = parse_err("{\"type\": \"FeatureCollection\",\n \"features\": [}");
        assert!(e.starts_with("f.geojson:2: not valid GeoJSON"), "{e}");
        let far = feature(
            r#""agrifleet": "no_fly", "name": "airstrip""#,
            &polygon(&square(8.56, 47.37, 0.001)),
        );
        let e = parse_err(&collection(&[b, far]));
        assert!(
            e.contains("features[1] ('airstrip'): 'airstrip' reaches"),
            "{e}"
        );
    }
}
