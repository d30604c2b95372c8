//! Missions out of `agrifleet plan` on the real binary: the QGroundControl `.plan`
//! and `QGC WPL 110` files of a geo-referenced field follow each route's critical
//! nodes (converted back to metres within 0.1 m), the GeoJSON holds every region,
//! route and start, and a field without a geo reference says so.
//! (`agrifleet/ci/check_missions.py` reads the same files with pymavlink and a
//! JSON schema of QGC's format in `.ci/run`.)

mod common;
use common::run;

use scenarios::GeoReference;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

const NAV_WAYPOINT: u64 = 16;
const NAV_LAND: u64 = 21;
const NAV_TAKEOFF: u64 = 22;
const DO_CHANGE_SPEED: u64 = 178;

fn shipped_field() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/fields/north_field.geojson")
}

/// A two-UAV coverage scenario over the shipped GeoJSON field, in `dir`.
fn geo_scenario(dir: &Path) -> PathBuf {
    let path = dir.join("north_field.toml");
    let text = format!(
        r#"
name = "north_field"
[field]
cell_size_m = 1.0
geojson = "{}"
[fleet]
count = 2
starts = [[60.0, 20.0], [120.0, 20.0]]
swath_width_m = 6.0
altitude_m = 25.0
cruise_speed_mps = 6.0
[mission]
kind = "coverage"
"#,
        shipped_field().display()
    );
    std::fs::write(&path, text).expect("write the scenario");
    path
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn geo_of(plan: &Value) -> GeoReference {
    let g = &plan["geo"];
    let f = |k: &str| g[k].as_f64().unwrap_or_else(|| panic!("plan.json geo.{k}"));
    GeoReference {
        origin_lon_deg: f("origin_lon_deg"),
        origin_lat_deg: f("origin_lat_deg"),
        east_m: f("east_m"),
        north_m: f("north_m"),
    }
}

fn nodes_of(uav: &Value) -> Vec<(f64, f64)> {
    uav["critical_nodes"]
        .as_array()
        .expect("critical nodes")
        .iter()
        .map(|p| (p[0].as_f64().expect("x"), p[1].as_f64().expect("y")))
        .collect()
}

/// One mission item: command, latitude, longitude, altitude.
type Item = (u64, f64, f64, f64);

/// The route as a mission: take off at the first node, set the speed, a waypoint
/// per later node, land at the last; within 0.1 m and at the fleet's altitude.
fn assert_follows(what: &str, items: &[Item], nodes: &[(f64, f64)], geo: &GeoReference) {
    let mut expected = vec![NAV_TAKEOFF, DO_CHANGE_SPEED];
    expected.extend(std::iter::repeat_n(NAV_WAYPOINT, nodes.len() - 1));
    expected.push(NAV_LAND);
    let commands: Vec<u64> = items.iter().map(|i| i.0).collect();
    assert_eq!(commands, expected, "{what}: the commands");
    let positioned: Vec<&Item> = items.iter().filter(|i| i.0 != DO_CHANGE_SPEED).collect();
    let targets: Vec<(f64, f64)> = std::iter::once(nodes[0])
        .chain(nodes[1..].iter().copied())
        .chain(std::iter::once(nodes[nodes.len() - 1]))
        .collect();
    assert_eq!(positioned.len(), targets.len(), "{what}");
    for (k, (item, want)) in positioned.iter().zip(&targets).enumerate() {
        let (x, y) = geo.to_field(item.2, item.1);
        let err = (x - want.0).hypot(y - want.1);
        assert!(
            err <= 0.1,
            "{what}: item {k} at ({x:.3}, {y:.3}) m is {err:.3} m from node {want:?}"
        );
        assert_eq!(item.3, 25.0, "{what}: item {k} altitude");
    }
}

/// The points of the collection's first route.
fn first_route(fc: &geojson::FeatureCollection) -> &[geojson::Position] {
    let route = fc
        .features
        .iter()
        .find(|f| f.property("kind").and_then(Value::as_str) == Some("route"))
        .and_then(|f| f.geometry.as_ref())
        .expect("a route");
    match &route.value {
        geojson::GeometryValue::LineString { coordinates } => coordinates,
        other => panic!("a route is a LineString, not {}", other.type_name()),
    }
}

#[test]
fn qgc_and_waypoint_files_follow_the_routes_of_a_geojson_field() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let scenario = geo_scenario(dir.path());
    let out = run(
        dir.path(),
        &[
            "plan",
            scenario.to_str().expect("utf-8"),
            "--out",
            "plan.json",
            "--qgc",
            "qgc",
            "--waypoints",
            "wpl",
            "--geojson",
            "routes.geojson",
            "--quiet",
        ],
        Duration::from_secs(300),
    );
    assert!(out.success(), "{}\n{}", out.stdout, out.stderr);
    assert!(
        out.stdout.contains("2 QGroundControl missions in qgc"),
        "{}",
        out.stdout
    );

    let plan = read_json(&dir.path().join("plan.json"));
    assert!(
        plan["frame"]
            .as_str()
            .is_some_and(|f| f.starts_with("azimuthal equidistant")),
        "{}",
        plan["frame"]
    );
    let geo = geo_of(&plan);
    let uavs = plan["uavs"].as_array().expect("uavs");
    assert_eq!(uavs.len(), 2);
    for uav in uavs {
        let id = uav["uav"].as_u64().expect("uav id");
        let nodes = nodes_of(uav);
        assert!(nodes.len() > 10, "uav-{id}: {} nodes", nodes.len());

        let qgc = read_json(&dir.path().join(format!("qgc/uav-{id}.plan")));
        assert_eq!(qgc["fileType"], "Plan");
        assert_eq!(qgc["version"], 1);
        assert_eq!(qgc["mission"]["version"], 2);
        assert_eq!(qgc["mission"]["cruiseSpeed"], 6.0);
        let home = &qgc["mission"]["plannedHomePosition"];
        let (hx, hy) = geo.to_field(
            home[1].as_f64().expect("home lon"),
            home[0].as_f64().expect("home lat"),
        );
        assert!(
            (hx - nodes[0].0).hypot(hy - nodes[0].1) <= 0.1,
            "uav-{id}: home"
        );
        let items: Vec<Item> = qgc["mission"]["items"]
            .as_array()
            .expect("items")
            .iter()
            .enumerate()
            .map(|(k, it)| {
                assert_eq!(it["type"], "SimpleItem");
                assert_eq!(it["doJumpId"], k as u64 + 1);
                let p = it["params"].as_array().expect("params");
                assert_eq!(p.len(), 7);
                (
                    it["command"].as_u64().expect("command"),
                    p[4].as_f64().expect("lat"),
                    p[5].as_f64().expect("lon"),
                    p[6].as_f64().expect("alt"),
                )
            })
            .collect();
        assert_follows(&format!("uav-{id}.plan"), &items, &nodes, &geo);

        let wpl = std::fs::read_to_string(dir.path().join(format!("wpl/uav-{id}.waypoints")))
            .expect("the waypoint file");
        let mut lines = wpl.lines();
        assert_eq!(lines.next(), Some("QGC WPL 110"));
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split('\t').collect()).collect();
        assert!(rows.iter().all(|r| r.len() == 12), "12 columns per line");
        for (k, r) in rows.iter().enumerate() {
            assert_eq!(r[0], k.to_string(), "line {k}: its index");
        }
        let field = |r: &Vec<&str>, i: usize| r[i].parse::<f64>().expect("a number");
        let items: Vec<Item> = rows[1..]
            .iter()
            .map(|r| {
                (
                    r[3].parse().expect("command"),
                    field(r, 8),
                    field(r, 9),
                    field(r, 10),
                )
            })
            .collect();
        assert_follows(&format!("uav-{id}.waypoints"), &items, &nodes, &geo);
    }

    let text = std::fs::read_to_string(dir.path().join("routes.geojson")).expect("geojson");
    let fc: geojson::FeatureCollection = text.parse().expect("a FeatureCollection");
    let about = &fc.foreign_members.as_ref().expect("agrifleet member")["agrifleet"];
    assert!(
        about["frame"]
            .as_str()
            .is_some_and(|f| f.starts_with("WGS84"))
    );
    for uav in uavs {
        let id = uav["uav"].as_u64().expect("uav id");
        let of_kind = |kind: &str| {
            fc.features
                .iter()
                .filter(|f| {
                    f.property("kind").and_then(Value::as_str) == Some(kind)
                        && f.property("uav").and_then(Value::as_u64) == Some(id)
                })
                .count()
        };
        assert_eq!(
            (of_kind("region"), of_kind("route"), of_kind("start")),
            (1, 1, 1)
        );
    }
    let coordinates = first_route(&fc);
    let first = coordinates[0].as_slice();
    assert!(
        (5.6..5.7).contains(&first[0]) && (51.9..52.0).contains(&first[1]),
        "{first:?}"
    );
}

#[test]
fn a_field_without_a_geo_reference_has_no_mission_files_and_says_so() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let out = run(
        dir.path(),
        &[
            "plan",
            "01_single_uav_open_field",
            "--qgc",
            "qgc",
            "--quiet",
        ],
        Duration::from_secs(300),
    );
    assert!(!out.success());
    assert!(
        out.stderr.contains("has no geo reference"),
        "{}",
        out.stderr
    );
    assert!(!dir.path().join("qgc").exists());

    let out = run(
        dir.path(),
        &[
            "plan",
            "01_single_uav_open_field",
            "--geojson",
            "routes.geojson",
            "--quiet",
        ],
        Duration::from_secs(300),
    );
    assert!(out.success(), "{}", out.stderr);
    let text = std::fs::read_to_string(dir.path().join("routes.geojson")).expect("geojson");
    let fc: geojson::FeatureCollection = text.parse().expect("a FeatureCollection");
    let frame = fc.foreign_members.as_ref().expect("agrifleet member")["agrifleet"]["frame"]
        .as_str()
        .expect("a frame")
        .to_string();
    assert!(frame.starts_with("local metres"), "{frame}");
    let coordinates = first_route(&fc);
    // Field metres: inside the 60 m x 40 m field.
    assert!(coordinates.iter().all(
        |c| (0.0..=60.0).contains(&c.as_slice()[0]) && (0.0..=40.0).contains(&c.as_slice()[1])
    ));
}
