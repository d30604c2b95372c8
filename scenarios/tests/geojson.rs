//! Fields drawn as GeoJSON: `field.geojson`, `field.boundary`, `[field.geo]` and the
//! projection, on a ~200 m x 120 m rectangle near Zurich with a rectangular hole,
//! made here from known lon/lat corners.

use geo::{Destination, Geodesic, GeodesicArea};
use geojson::{Feature, FeatureCollection, Geometry, GeometryValue, JsonValue};
use scenarios::{GeoField, GeoReference, Scenario, ScenarioError};
use std::path::Path;

/// South-west corner of the test field, WGS84 degrees.
const SW: (f64, f64) = (8.54, 47.37);

/// The lon/lat `east_m` east and `north_m` north of the south-west corner (along the
/// geodesics east and north from it).
fn offset(east_m: f64, north_m: f64) -> (f64, f64) {
    let o = geo::Point::new(SW.0, SW.1);
    let lon = Geodesic.destination(o, 90.0, east_m).x();
    let lat = Geodesic.destination(o, 0.0, north_m).y();
    (if east_m == 0.0 { SW.0 } else { lon }, lat)
}

/// A closed lon/lat rectangle ring from its south-west to its north-east corner, metres
/// from the field's south-west corner.
fn ring(min: (f64, f64), max: (f64, f64)) -> Vec<(f64, f64)> {
    let (w, s) = offset(min.0, min.1);
    let (e, n) = offset(max.0, max.1);
    vec![(w, s), (e, s), (e, n), (w, n), (w, s)]
}

fn positions(r: &[(f64, f64)]) -> Vec<geojson::Position> {
    r.iter().map(|&(lon, lat)| [lon, lat].into()).collect()
}

fn feature(props: &[(&str, JsonValue)], value: GeometryValue) -> Feature {
    let mut f = Feature::from(Geometry::new(value));
    for (k, v) in props {
        f.set_property(*k, v.clone());
    }
    f
}

const HOLE: ((f64, f64), (f64, f64)) = ((60.37, 40.37), (100.37, 70.37));

/// The test field: a 200 m x 120 m boundary with a 40 m x 30 m hole, a hidden pole
/// (a Point with a radius) and an interest zone.
fn field_features() -> Vec<Feature> {
    let outer = ring((0.0, 0.0), (200.0, 120.0));
    let hole = ring(HOLE.0, HOLE.1);
    let (plon, plat) = offset(150.5, 20.5);
    vec![
        feature(
            &[
                ("agrifleet", "boundary".into()),
                ("name", "zurich field".into()),
            ],
            GeometryValue::new_polygon([positions(&outer), positions(&hole)]),
        ),
        feature(
            &[
                ("agrifleet", "hidden".into()),
                ("name", "pole".into()),
                ("radius_m", 0.4.into()),
            ],
            GeometryValue::new_point([plon, plat]),
        ),
        feature(
            &[
                ("agrifleet", "interest".into()),
                ("name", "blight".into()),
                ("weight", 3.0.into()),
            ],
            GeometryValue::new_polygon([positions(&ring((10.0, 80.0), (40.0, 110.0)))]),
        ),
    ]
}

fn geojson_text(features: Vec<Feature>) -> String {
    FeatureCollection::new(features).to_string()
}

/// Rectangle minus hole, by the geodesic area of the lon/lat polygon.
fn expected_free_area_m2() -> f64 {
    let area = |r: Vec<(f64, f64)>| {
        geo::Polygon::new(geo::LineString::from(r), vec![]).geodesic_area_unsigned()
    };
    area(ring((0.0, 0.0), (200.0, 120.0))) - area(ring(HOLE.0, HOLE.1))
}

const SCENARIO: &str = r#"name = "zurich"
[field]
cell_size_m = 1.0
geojson = "field.geojson"
[fleet]
count = 2
swath_width_m = 4.0
max_turn_deg = 90.0
[mission]
kind = "coverage"
"#;

/// A scenario naming `geojson` in a fresh folder; the folder lives as long as the
/// returned guard.
fn load_with(
    geojson: &str,
    scenario: &str,
) -> (tempfile::TempDir, Result<Scenario, ScenarioError>) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    std::fs::write(dir.path().join("field.geojson"), geojson).expect("write the GeoJSON");
    let path = dir.path().join("zurich.toml");
    std::fs::write(&path, scenario).expect("write the scenario");
    let loaded = Scenario::load(&path);
    (dir, loaded)
}

fn free_area_m2(s: &Scenario) -> f64 {
    let g = s.known_base();
    g.free_count() as f64 * g.cell_size() * g.cell_size()
}

#[test]
fn a_geojson_field_has_the_area_of_its_boundary_minus_its_hole() {
    let (_dir, loaded) = load_with(&geojson_text(field_features()), SCENARIO);
    let s = loaded.unwrap_or_else(|e| panic!("{e}"));
    let expected = expected_free_area_m2();
    assert!(
        (expected - (24_000.0 - 1_200.0)).abs() < 5.0,
        "geodesic area {expected}"
    );
    let free = free_area_m2(&s);
    assert!(
        (free - expected).abs() <= 0.005 * expected,
        "free area {free} m2, expected {expected} m2 within 0.5 %"
    );
    assert_eq!(
        (s.field().width_cells, s.field().height_cells),
        (200, 120),
        "the bounding box in whole cells"
    );
    // The frame's origin is the south-west corner.
    let g = s.geo().expect("a GeoJSON field is geo-referenced");
    let (lon, lat) = g.to_lon_lat(0.0, 0.0);
    assert!(
        (lon - SW.0).abs() < 1e-9 && (lat - SW.1).abs() < 1e-9,
        "{lon} {lat}"
    );
    // The hole is an obstacle named after the boundary, the pole hidden, the zone kept.
    assert_eq!(s.obstacles().len(), 1);
    assert_eq!(s.obstacles()[0].name, "zurich field hole 1");
    assert_eq!(s.obstacles()[0].feature, Some(0));
    assert_eq!(s.hidden().len(), 1);
    assert!(!s.true_field().base.is_free(field_model::Cell::new(150, 20)));
    assert!(s.known_base().is_free(field_model::Cell::new(150, 20)));
    assert_eq!(s.zones().len(), 1);
    let interest = s
        .known_base()
        .layers
        .interest
        .get(s.known_base().index(field_model::Cell::new(20, 90)));
    assert_eq!(interest, 3.0);
    let summary = s.summary().to_string();
    assert!(
        summary.contains("frame       azimuthal equidistant (WGS84) centred at lon 8.541"),
        "{summary}"
    );
    assert!(
        summary.contains("boundary    4 points from field.geojson"),
        "{summary}"
    );
}

#[test]
fn toml_obstacles_add_on_top_of_a_geojson_field() {
    let text = SCENARIO.replace(
        "[fleet]",
        "[[obstacles]]\nname = \"shed\"\nshape = \"rect\"\nmin = [10.0, 10.0]\nmax = [20.0, 15.0]\n[fleet]",
    );
    let (_dir, plain) = load_with(&geojson_text(field_features()), SCENARIO);
    let (_dir2, with_shed) = load_with(&geojson_text(field_features()), &text);
    let (plain, with_shed) = (plain.expect("loads"), with_shed.expect("loads"));
    assert_eq!(
        plain.known_base().free_count() - with_shed.known_base().free_count(),
        50
    );
    assert_eq!(
        with_shed.obstacles()[0].name,
        "shed",
        "the file's own come first"
    );
}

#[test]
fn the_projection_round_trips_to_the_micrometre() {
    let g = GeoReference {
        origin_lon_deg: 8.5412,
        origin_lat_deg: 47.3706,
        east_m: -100.3,
        north_m: -60.2,
    };
    let mut worst: f64 = 0.0;
    for i in -20..=20 {
        for j in -20..=20 {
            let (x, y) = (i as f64 * 251.3 + 0.25, j as f64 * 173.9 - 0.75);
            let (lon, lat) = g.to_lon_lat(x, y);
            let (bx, by) = g.to_field(lon, lat);
            worst = worst.max((bx - x).hypot(by - y));
            let (blon, blat) = g.to_lon_lat(bx, by);
            assert!((blon - lon).abs() < 1e-11 && (blat - lat).abs() < 1e-11);
        }
    }
    assert!(worst < 1e-6, "worst round trip error {worst} m");
    // Distances from the centre are geodesic distances.
    let (lon, lat) = g.to_lon_lat(100.3 + 3000.0, 60.2 + 4000.0);
    let d = geo::Distance::distance(
        &Geodesic,
        geo::Point::new(8.5412, 47.3706),
        geo::Point::new(lon, lat),
    );
    assert!((d - 5000.0).abs() < 1e-6, "{d}");
}

/// What `agrifleet import` writes: `boundary`, `[field.geo]` and the holes as
/// obstacles, in metres rounded to the millimetre.
fn in_metres(f: &GeoField) -> String {
    let mm = |v: f64| (v * 1000.0).round() / 1000.0;
    let points = |pts: &[field_model::Point]| {
        pts.iter()
            .map(|p| format!("[{}, {}]", mm(p.x).min(200.0), mm(p.y).min(120.0)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut text = format!(
        "name = \"zurich\"\n[field]\nwidth_m = 200.0\nheight_m = 120.0\ncell_size_m = 1.0\nboundary = [{}]\n[field.geo]\norigin = [{}, {}]\noffset_m = [{}, {}]\n",
        points(&f.boundary),
        f.reference.origin_lon_deg,
        f.reference.origin_lat_deg,
        f.reference.east_m,
        f.reference.north_m
    );
    for s in &f.features {
        if let field_model::Shape::Polygon { points: p } = &s.shape
            && s.kind == scenarios::GeoFeatureKind::Obstacle
        {
            text += &format!(
                "[[obstacles]]\nname = \"{}\"\nshape = \"polygon\"\npoints = [{}]\n",
                s.name,
                points(p)
            );
        }
    }
    text + "[fleet]\ncount = 2\nswath_width_m = 4.0\n[mission]\nkind = \"coverage\"\n"
}

#[test]
fn the_field_in_metres_has_the_cells_and_the_frame_of_the_geojson_field() {
    let text = geojson_text(field_features()[..1].to_vec());
    let (_dir, direct) = load_with(&text, SCENARIO);
    let direct = direct.unwrap_or_else(|e| panic!("{e}"));
    let field = GeoField::parse(&text, Path::new("field.geojson")).expect("a valid field");
    let metres =
        Scenario::parse(&in_metres(&field), "zurich_m.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        metres.known_base().free_count(),
        direct.known_base().free_count()
    );
    assert_eq!(
        metres.known_base().occupancy(),
        direct.known_base().occupancy()
    );
    assert_eq!(metres.geo(), direct.geo());
    assert_eq!(metres.boundary().map(<[_]>::len), Some(4));
    assert!(
        metres
            .summary()
            .to_string()
            .contains("boundary    4 points from field.boundary"),
        "{}",
        metres.summary()
    );
}

const TRIANGLE: &str = r#"name = "triangle"
[field]
width_m = 10.0
height_m = 10.0
cell_size_m = 1.0
boundary = [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]]
[fleet]
count = 1
starts = [[1.5, 1.5]]
safety_margin_m = 0.0
[mission]
kind = "coverage"
"#;

#[test]
fn cells_outside_a_boundary_are_obstacles_and_a_start_there_is_refused() {
    let s = Scenario::parse(TRIANGLE, "t.toml").unwrap_or_else(|e| panic!("{e}"));
    // Free: the 45 cells whose square lies in the triangle x + y <= 10.
    assert_eq!(s.known_base().free_count(), 45);
    assert!(s.geo().is_none());
    assert!(
        s.summary()
            .to_string()
            .contains("frame       local metres (no geo reference)")
    );
    let err = Scenario::parse(&TRIANGLE.replace("[[1.5, 1.5]]", "[[8.5, 8.5]]"), "t.toml")
        .expect_err("a start outside the boundary");
    assert_eq!(
        err.to_string(),
        "t.toml:9: key fleet.starts[0]: start [8.5, 8.5] m is inside the area outside the field boundary (field.boundary)"
    );
    let err = Scenario::parse(
        &TRIANGLE.replace("[0.0, 10.0]]", "[0.0, 10.0], [10.0, 10.0]]"),
        "t.toml",
    )
    .expect_err("a bow tie");
    assert_eq!(err.key(), Some("field.boundary"));
    assert!(
        err.to_string().contains("the boundary crosses itself"),
        "{err}"
    );
    let err = Scenario::parse(&TRIANGLE.replace("[10.0, 0.0]", "[11.0, 0.0]"), "t.toml")
        .expect_err("outside the field");
    assert_eq!(err.key(), Some("field.boundary[1]"));
}

#[test]
fn field_geo_is_checked() {
    let with = |geo: &str| TRIANGLE.replace("[fleet]", &format!("[field.geo]\n{geo}\n[fleet]"));
    let s = Scenario::parse(
        &with("origin = [8.54, 47.37]\noffset_m = [-5.0, 2.5]"),
        "t.toml",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        s.geo().map(GeoReference::describe).as_deref(),
        Some(
            "azimuthal equidistant (WGS84) centred at lon 8.540000, lat 47.370000; field origin 5.0 m west, 2.5 m north of it"
        )
    );
    let err = Scenario::parse(&with("origin = [47.37, 98.54]"), "t.toml").expect_err("latitude 98");
    assert_eq!((err.key(), err.line()), (Some("field.geo.origin"), Some(8)));
    let err = Scenario::parse(&with("offset_m = [1.0, 1.0]"), "t.toml").expect_err("no origin");
    assert!(err.to_string().contains("field.geo.origin"), "{err}");
    let err = Scenario::parse(&with("origin = [8.5, 47.3]\nzoom = 3"), "t.toml").expect_err("typo");
    assert_eq!(err.key(), Some("field.geo.zoom"));
}

#[test]
fn geojson_excludes_the_other_ways_to_give_a_field() {
    let text = SCENARIO.replace("cell_size_m = 1.0", "cell_size_m = 1.0\nwidth_m = 200.0");
    let (_dir, loaded) = load_with(&geojson_text(field_features()), &text);
    let err = loaded.expect_err("geojson and width_m");
    assert_eq!(err.key(), Some("field.width_m"));
    assert!(
        err.to_string()
            .contains("takes its size, boundary and geo reference from the GeoJSON file"),
        "{err}"
    );
}

/// The error of loading the test scenario with `features`.
fn geojson_error(features: Vec<Feature>) -> ScenarioError {
    let (dir, loaded) = load_with(&geojson_text(features), SCENARIO);
    let err = loaded.expect_err("a broken GeoJSON field");
    assert_eq!((err.key(), err.line()), (Some("field.geojson"), Some(4)));
    let ScenarioError::GeoJson { fault, .. } = &err else {
        panic!("not a GeoJSON error: {err}");
    };
    assert_eq!(fault.path, dir.path().join("field.geojson"));
    err
}

fn message(err: &ScenarioError) -> String {
    // What follows `zurich.toml:4: key field.geojson: <path>: `.
    let s = err.to_string();
    let at = s
        .find("field.geojson: ")
        .map_or(0, |i| i + "field.geojson: ".len());
    let rest = &s[at..];
    rest.split_once("field.geojson")
        .map_or(rest.to_string(), |(_, m)| {
            m.trim_start_matches(": ").to_string()
        })
}

#[test]
fn broken_geojson_fields_name_the_feature_at_fault() {
    let line = GeometryValue::new_line_string(positions(&ring((5.0, 5.0), (9.0, 9.0))));
    let mut pond = field_features();
    pond.insert(
        2,
        feature(
            &[("agrifleet", "obstacle".into()), ("name", "pond".into())],
            line,
        ),
    );
    let err = geojson_error(pond);
    let ScenarioError::GeoJson { fault, .. } = &err else {
        unreachable!()
    };
    assert_eq!(
        (fault.feature, fault.feature_name.as_deref()),
        (Some(2), Some("pond"))
    );
    assert_eq!(
        message(&err),
        "features[2] ('pond'): the geometry is a LineString; a feature is a Polygon, a MultiPolygon, or a Point with `radius_m`"
    );

    let mut unnamed = field_features();
    unnamed[1].remove_property("agrifleet");
    assert_eq!(
        message(&geojson_error(unnamed)),
        "features[1] ('pole'): has no `agrifleet` property; it says what the feature is: \"boundary\", \"obstacle\", \"hidden\", \"no_fly\" or \"interest\""
    );

    let mut two = field_features();
    two.push(two[0].clone());
    assert_eq!(
        message(&geojson_error(two)),
        "features[3] ('zurich field'): a second boundary; features[0] ('zurich field') is already the boundary, and a field has one"
    );

    let mut unknown = field_features();
    unknown[2].set_property("agrifleet", "pond");
    assert!(
        message(&geojson_error(unknown))
            .starts_with("features[2] ('blight'): unknown `agrifleet` value \"pond\"")
    );

    let mut outside = field_features();
    outside[1] = feature(
        &[("agrifleet", "no_fly".into()), ("name", "airstrip".into())],
        GeometryValue::new_polygon([positions(&ring((180.0, 100.0), (260.0, 130.0)))]),
    );
    assert!(message(&geojson_error(outside)).starts_with(
        "features[1] ('airstrip'): 'airstrip' reaches 60.00 m past the boundary's bounding box"
    ),);

    let mut crossing = field_features();
    let (a, b) = (offset(0.0, 0.0), offset(200.0, 120.0));
    crossing[0].geometry = Some(Geometry::new(GeometryValue::new_polygon([positions(&[
        a,
        (b.0, b.1),
        (b.0, a.1),
        (a.0, b.1),
    ])])));
    assert!(message(&geojson_error(crossing)).contains("ring 0 crosses itself"));

    let mut far = field_features();
    far[1].geometry = Some(Geometry::new(GeometryValue::new_point([8.54, 91.0])));
    assert!(message(&geojson_error(far)).contains("latitude 91 is outside [-90, 90] degrees"));

    let mut big = field_features();
    let many: Vec<(f64, f64)> = (0..2001)
        .map(|k| {
            let t = k as f64 / 2001.0 * std::f64::consts::TAU;
            offset(100.0 + 10.0 * t.cos(), 60.0 + 10.0 * t.sin())
        })
        .collect();
    big[2].geometry = Some(Geometry::new(GeometryValue::new_polygon([positions(
        &many,
    )])));
    assert!(message(&geojson_error(big)).contains("ring 0 has 2001 positions, at most 2000"));

    let mut holed = field_features();
    holed[2].geometry = Some(Geometry::new(GeometryValue::new_polygon([
        positions(&ring((10.0, 80.0), (40.0, 110.0))),
        positions(&ring((20.0, 90.0), (30.0, 100.0))),
    ])));
    assert!(
        message(&geojson_error(holed))
            .contains("the polygon has 1 hole; only the boundary's holes are used")
    );

    let mut no_radius = field_features();
    no_radius[1].remove_property("radius_m");
    assert!(message(&geojson_error(no_radius)).contains("a Point needs a `radius_m` property"));
}

#[test]
fn invalid_json_gives_its_line_and_a_missing_boundary_is_named() {
    let (_dir, loaded) = load_with(
        "{\"type\": \"FeatureCollection\",\n\"features\": [\n{\"type\": \"Feature\",, }]}",
        SCENARIO,
    );
    let err = loaded.expect_err("invalid JSON");
    let ScenarioError::GeoJson { fault, .. } = &err else {
        panic!("{err}");
    };
    assert_eq!(fault.json_line, Some(3));
    assert!(
        err.to_string()
            .contains("field.geojson:3: not valid GeoJSON"),
        "{err}"
    );

    let err = geojson_error(field_features()[1..].to_vec());
    assert!(
        message(&err).starts_with("no feature has `\"agrifleet\": \"boundary\"`"),
        "{err}"
    );

    let (_dir, loaded) = load_with(
        &geojson_text(field_features()),
        &SCENARIO.replace("field.geojson", "missing.geojson"),
    );
    let err = loaded.expect_err("no such file");
    assert!(
        err.to_string().contains("cannot read the GeoJSON file"),
        "{err}"
    );
}

#[test]
fn a_geojson_file_read_on_its_own_names_itself() {
    let mut broken = field_features();
    broken[1].remove_property("agrifleet");
    let err = GeoField::parse(&geojson_text(broken), Path::new("maps/north.geojson"))
        .expect_err("broken");
    assert_eq!(err.file(), "maps/north.geojson");
    assert_eq!(err.key(), None);
    assert!(
        err.to_string()
            .starts_with("maps/north.geojson: features[1] ('pole'): has no `agrifleet`"),
        "{err}"
    );
}
