//! `agrifleet import` on the real binary: a GeoJSON field made here from known
//! lon/lat corners (a ~200 m x 120 m rectangle near Zurich with a rectangular hole and
//! a barn) is imported, checked and planned, and the imported scenario has the cells
//! of the same field loaded directly with `field.geojson`. Every run has a timeout
//! and its own temporary folder.

use geo::{Destination, Geodesic, GeodesicArea};
use geojson::{Feature, FeatureCollection, Geometry, GeometryValue, JsonValue};
use scenarios::Scenario;
use std::path::Path;
use std::time::Duration;

mod common;
use common::run;

const SW: (f64, f64) = (8.54, 47.37);
const HOLE: ((f64, f64), (f64, f64)) = ((60.37, 40.37), (100.37, 70.37));

/// The lon/lat `east_m` east and `north_m` north of the field's south-west corner.
fn offset(east_m: f64, north_m: f64) -> (f64, f64) {
    let o = geo::Point::new(SW.0, SW.1);
    let lon = if east_m == 0.0 {
        SW.0
    } else {
        Geodesic.destination(o, 90.0, east_m).x()
    };
    (lon, Geodesic.destination(o, 0.0, north_m).y())
}

/// A closed lon/lat rectangle, corners in metres from the south-west corner.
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

fn features() -> Vec<Feature> {
    vec![
        feature(
            &[("agrifleet", "boundary".into()), ("name", "zurich".into())],
            GeometryValue::new_polygon([
                positions(&ring((0.0, 0.0), (200.0, 120.0))),
                positions(&ring(HOLE.0, HOLE.1)),
            ]),
        ),
        feature(
            &[("agrifleet", "obstacle".into()), ("name", "barn".into())],
            GeometryValue::new_polygon([positions(&ring((150.2, 80.6), (165.2, 92.6)))]),
        ),
    ]
}

fn write_geojson(dir: &Path, name: &str, features: Vec<Feature>) {
    std::fs::write(dir.join(name), FeatureCollection::new(features).to_string())
        .expect("write the GeoJSON");
}

/// Rectangle minus hole minus barn, by the geodesic areas of the lon/lat polygons.
fn expected_free_area_m2() -> f64 {
    let area = |r: Vec<(f64, f64)>| {
        geo::Polygon::new(geo::LineString::from(r), vec![]).geodesic_area_unsigned()
    };
    area(ring((0.0, 0.0), (200.0, 120.0)))
        - area(ring(HOLE.0, HOLE.1))
        - area(ring((150.2, 80.6), (165.2, 92.6)))
}

fn free_area_m2(s: &Scenario) -> f64 {
    let g = s.known_base();
    g.free_count() as f64 * g.cell_size() * g.cell_size()
}

const TIMEOUT: Duration = Duration::from_secs(300);

#[test]
fn an_imported_field_checks_plans_and_matches_the_geojson_field() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let d = dir.path();
    write_geojson(d, "zurich.geojson", features());

    let import = run(
        d,
        &[
            "import",
            "zurich.geojson",
            "--out",
            "zurich.toml",
            "--uavs",
            "2",
            "--swath-m",
            "4",
        ],
        TIMEOUT,
    );
    assert_eq!(import.code, Some(0), "{}{}", import.stdout, import.stderr);
    for line in [
        "wrote zurich.toml: scenario 'zurich', 200 x 120 cells of 1 m",
        "obstacles 2 (of them 1 the boundary's holes)",
        "frame       azimuthal equidistant (WGS84) centred at lon 8.541",
    ] {
        assert!(
            import.stdout.contains(line),
            "{line:?} in {}",
            import.stdout
        );
    }

    let check = run(d, &["check", "zurich.toml"], TIMEOUT);
    assert_eq!(check.code, Some(0), "{}{}", check.stdout, check.stderr);
    assert!(
        check
            .stdout
            .contains("boundary    4 points from field.boundary"),
        "{}",
        check.stdout
    );

    // The same field loaded straight from the GeoJSON has the same cells.
    let imported = Scenario::load(d.join("zurich.toml")).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(
        d.join("direct.toml"),
        "name = \"direct\"\n[field]\ncell_size_m = 1.0\ngeojson = \"zurich.geojson\"\n[fleet]\ncount = 2\n[mission]\nkind = \"coverage\"\n",
    )
    .expect("write the direct scenario");
    let direct = Scenario::load(d.join("direct.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        imported.known_base().free_count(),
        direct.known_base().free_count()
    );
    assert_eq!(
        imported.known_base().occupancy(),
        direct.known_base().occupancy()
    );
    let geo = imported.geo().expect("import writes [field.geo]");
    assert_eq!(Some(geo), direct.geo());
    let (lon, lat) = geo.to_lon_lat(0.0, 0.0);
    assert!((lon - SW.0).abs() < 1e-9 && (lat - SW.1).abs() < 1e-9);

    let expected = expected_free_area_m2();
    let free = free_area_m2(&imported);
    assert!(
        (free - expected).abs() <= 0.005 * expected,
        "free area {free} m2, expected {expected} m2 within 0.5 %"
    );

    let plan = run(
        d,
        &["plan", "zurich.toml", "--out", "plan.json", "-q"],
        TIMEOUT,
    );
    assert_eq!(plan.code, Some(0), "{}{}", plan.stdout, plan.stderr);
    let text = std::fs::read_to_string(d.join("plan.json")).expect("plan.json is written");
    let json: serde_json::Value = serde_json::from_str(&text).expect("plan.json is JSON");
    let fraction = json["coverage_fraction"]
        .as_f64()
        .expect("coverage_fraction");
    assert!(fraction >= 0.99, "coverage fraction {fraction}");
    assert_eq!(json["grid"]["width"].as_u64(), Some(200));
    assert_eq!(json["grid"]["height"].as_u64(), Some(120));
    assert_eq!(json["uavs"].as_array().map(Vec::len), Some(2));
    // The planner covers the free cells of G' (the field less the safety margin):
    // fewer than the free area, but most of it.
    let to_cover = json["cells_to_cover"].as_f64().expect("cells_to_cover");
    assert!(
        to_cover <= free && to_cover >= 0.8 * free,
        "{to_cover} cells to cover of {free} free"
    );
}

#[test]
fn a_broken_geojson_is_refused_naming_the_feature() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let d = dir.path();
    let mut broken = features();
    broken.push(feature(
        &[("agrifleet", "obstacle".into()), ("name", "pond".into())],
        GeometryValue::new_line_string(positions(&ring((5.0, 5.0), (9.0, 9.0)))),
    ));
    write_geojson(d, "broken.geojson", broken);
    let out = run(
        d,
        &["import", "broken.geojson", "--out", "broken.toml"],
        TIMEOUT,
    );
    assert_ne!(out.code, Some(0));
    assert!(
        out.stderr
            .contains("broken.geojson: features[2] ('pond'): the geometry is a LineString"),
        "{}",
        out.stderr
    );
    assert!(!d.join("broken.toml").exists(), "nothing is written");
}
