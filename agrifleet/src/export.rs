//! Missions out of `agrifleet plan`, in the formats pilots' tools read:
//!
//! - one QGroundControl `.plan` per UAV (`--qgc DIR`): JSON, MAVLink mission items,
//!   planned home at the UAV's start;
//! - one `QGC WPL 110` waypoint file per UAV (`--waypoints DIR`), the text format
//!   MAVProxy and pymavlink load;
//! - the regions and routes as a GeoJSON FeatureCollection (`--geojson FILE`), in
//!   WGS84 when the field has a geo reference, else in field-frame metres (said in the
//!   file).
//!
//! Both mission formats carry the same items, built once by [`mission_items`]: take
//! off at the start, set the cruise speed, one waypoint per critical node after the
//! start (the route turns only there), land at the last one. Altitudes are the
//! fleet's, relative to home (`MAV_FRAME_GLOBAL_RELATIVE_ALT`).

use anyhow::{Context, Result, bail};
use coordinator::fleet::{FleetPlan, UavPlan};
use coordinator::partition::{NO_REGION, Partition};
use field_model::Point;
use geo::{Coord, LineString, MapCoords, MultiPolygon, Polygon, Rect, coord, unary_union};
use geojson::{Feature, FeatureCollection, Geometry, GeometryValue};
use scenarios::GeoReference;
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;

/// `MAV_CMD_NAV_WAYPOINT` (MAVLink common.xml).
pub const MAV_CMD_NAV_WAYPOINT: u16 = 16;
/// `MAV_CMD_NAV_LAND`.
pub const MAV_CMD_NAV_LAND: u16 = 21;
/// `MAV_CMD_NAV_TAKEOFF`.
pub const MAV_CMD_NAV_TAKEOFF: u16 = 22;
/// `MAV_CMD_DO_CHANGE_SPEED`.
pub const MAV_CMD_DO_CHANGE_SPEED: u16 = 178;
/// `MAV_FRAME_GLOBAL`: altitude above mean sea level (the home item of a WPL file).
pub const MAV_FRAME_GLOBAL: u8 = 0;
/// `MAV_FRAME_MISSION`: a command without a position.
pub const MAV_FRAME_MISSION: u8 = 2;
/// `MAV_FRAME_GLOBAL_RELATIVE_ALT`: altitude above home.
pub const MAV_FRAME_GLOBAL_RELATIVE_ALT: u8 = 3;
/// `MAV_TYPE_QUADROTOR`, the vehicle type the `.plan` names.
const MAV_TYPE_QUADROTOR: u8 = 2;
/// `MAV_AUTOPILOT_PX4`: QGroundControl's firmware type for a generic PX4 vehicle.
const MAV_AUTOPILOT_PX4: u8 = 12;

/// One MAVLink mission item, as both mission formats write it.
#[derive(Clone, Debug, PartialEq)]
pub struct MissionItem {
    /// `MAV_CMD_*`.
    pub command: u16,
    /// `MAV_FRAME_*`.
    pub frame: u8,
    /// param1..param4; `None` is "unset" (QGroundControl writes it as `null`).
    pub params: [Option<f64>; 4],
    /// Latitude, degrees (0 for a command without a position).
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude, metres in `frame`.
    pub alt_m: f64,
}

/// A UAV's mission: where it starts and its items.
#[derive(Clone, Debug, PartialEq)]
pub struct UavMission {
    /// UAV index.
    pub uav: usize,
    /// Planned home (the start): latitude, longitude, degrees.
    pub home_lat_lon: (f64, f64),
    /// The items, in flight order.
    pub items: Vec<MissionItem>,
}

/// The mission of one UAV's route: take off at its start, set the cruise speed,
/// a waypoint at each critical node after the first, land at the last.
///
/// The critical nodes must hold the start first and the end last, as `UavPlan`'s do.
pub fn mission_items(
    uav: &UavPlan,
    geo: &GeoReference,
    altitude_m: f64,
    speed_mps: f64,
) -> UavMission {
    let at = |p: &Point| {
        let (lon, lat) = geo.to_lon_lat(p.x, p.y);
        (lat, lon)
    };
    let nodes = &uav.critical_nodes;
    let home = nodes
        .first()
        .or(uav.route.first())
        .map(at)
        .unwrap_or((0.0, 0.0));
    let positioned = |command: u16, params: [Option<f64>; 4], p: &Point| {
        let (lat_deg, lon_deg) = at(p);
        MissionItem {
            command,
            frame: MAV_FRAME_GLOBAL_RELATIVE_ALT,
            params,
            lat_deg,
            lon_deg,
            alt_m: altitude_m,
        }
    };
    let mut items = Vec::with_capacity(nodes.len() + 3);
    if let Some(start) = nodes.first() {
        // Takeoff: param1 pitch (ignored by multicopters), param4 yaw unset.
        items.push(positioned(
            MAV_CMD_NAV_TAKEOFF,
            [Some(0.0), Some(0.0), Some(0.0), None],
            start,
        ));
        // Change speed: param1 speed type 1 (ground speed), param2 m/s, param3 no
        // throttle change (-1), param4 absolute.
        items.push(MissionItem {
            command: MAV_CMD_DO_CHANGE_SPEED,
            frame: MAV_FRAME_MISSION,
            params: [Some(1.0), Some(speed_mps), Some(-1.0), Some(0.0)],
            lat_deg: 0.0,
            lon_deg: 0.0,
            alt_m: 0.0,
        });
    }
    for node in nodes.iter().skip(1) {
        // Waypoint: hold 0 s, acceptance radius 0 (the autopilot's default), pass
        // through, yaw unset.
        items.push(positioned(
            MAV_CMD_NAV_WAYPOINT,
            [Some(0.0), Some(0.0), Some(0.0), None],
            node,
        ));
    }
    if let Some(end) = nodes.last() {
        items.push(positioned(
            MAV_CMD_NAV_LAND,
            [Some(0.0), Some(0.0), Some(0.0), None],
            end,
        ));
    }
    UavMission {
        uav: uav.uav,
        home_lat_lon: home,
        items,
    }
}

/// QGroundControl's `.plan` file (format version 1; mission version 2).
#[derive(Debug, Serialize)]
#[serde(rename_all = "camelCase")]
struct QgcPlan {
    file_type: &'static str,
    ground_station: &'static str,
    version: u32,
    geo_fence: QgcGeoFence,
    rally_points: QgcRallyPoints,
    mission: QgcMission,
}

#[derive(Debug, Serialize)]
struct QgcGeoFence {
    circles: Vec<()>,
    polygons: Vec<()>,
    version: u32,
}

#[derive(Debug, Serialize)]
struct QgcRallyPoints {
    points: Vec<()>,
    version: u32,
}

#[derive(Debug, Serialize)]
#[serde(rename_all = "camelCase")]
struct QgcMission {
    cruise_speed: f64,
    hover_speed: f64,
    firmware_type: u8,
    vehicle_type: u8,
    /// Altitude mode of items that do not set one: 1, relative to home.
    global_plan_altitude_mode: u8,
    /// `[lat, lon, alt AMSL]`.
    planned_home_position: [f64; 3],
    version: u32,
    items: Vec<QgcSimpleItem>,
}

#[derive(Debug, Serialize)]
struct QgcSimpleItem {
    #[serde(rename = "type")]
    kind: &'static str,
    #[serde(rename = "autoContinue")]
    auto_continue: bool,
    command: u16,
    #[serde(rename = "doJumpId")]
    do_jump_id: usize,
    frame: u8,
    /// param1..param7: four parameters, then latitude, longitude, altitude.
    params: [Option<f64>; 7],
    /// QGroundControl's own altitude fields, on items with a position.
    #[serde(rename = "Altitude", skip_serializing_if = "Option::is_none")]
    altitude: Option<f64>,
    /// 1: relative to home.
    #[serde(rename = "AltitudeMode", skip_serializing_if = "Option::is_none")]
    altitude_mode: Option<u8>,
    /// Terrain-following altitude: unused (always `null` on items with a position).
    #[serde(
        rename = "AMSLAltAboveTerrain",
        skip_serializing_if = "Option::is_none"
    )]
    amsl_alt_above_terrain: Option<Option<f64>>,
}

/// QGroundControl's `AltitudeMode` "relative to launch".
const QGC_ALTITUDE_RELATIVE: u8 = 1;

/// The `.plan` JSON of one UAV's mission. QGroundControl takes the home altitude as
/// above mean sea level; agrifleet's field has no terrain height, so it is 0 and
/// every item's altitude is relative to home.
pub fn qgc_plan(mission: &UavMission, speed_mps: f64) -> Result<String> {
    let items = mission
        .items
        .iter()
        .enumerate()
        .map(|(i, it)| {
            let positioned = it.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT;
            QgcSimpleItem {
                kind: "SimpleItem",
                auto_continue: true,
                command: it.command,
                do_jump_id: i + 1,
                frame: it.frame,
                params: [
                    it.params[0],
                    it.params[1],
                    it.params[2],
                    it.params[3],
                    Some(it.lat_deg),
                    Some(it.lon_deg),
                    Some(it.alt_m),
                ],
                altitude: positioned.then_some(it.alt_m),
                altitude_mode: positioned.then_some(QGC_ALTITUDE_RELATIVE),
                amsl_alt_above_terrain: positioned.then_some(None),
            }
        })
        .collect();
    let plan = QgcPlan {
        file_type: "Plan",
        ground_station: "QGroundControl",
        version: 1,
        geo_fence: QgcGeoFence {
            circles: Vec::new(),
            polygons: Vec::new(),
            version: 2,
        },
        rally_points: QgcRallyPoints {
            points: Vec::new(),
            version: 2,
        },
        mission: QgcMission {
            cruise_speed: speed_mps,
            hover_speed: speed_mps,
            firmware_type: MAV_AUTOPILOT_PX4,
            vehicle_type: MAV_TYPE_QUADROTOR,
            global_plan_altitude_mode: QGC_ALTITUDE_RELATIVE,
            planned_home_position: [mission.home_lat_lon.0, mission.home_lat_lon.1, 0.0],
            version: 2,
            items,
        },
    };
    Ok(serde_json::to_string_pretty(&plan)?)
}

/// The `QGC WPL 110` text of one UAV's mission: line 0 is home (absolute frame,
/// altitude 0), then one line per item; columns are index, current, frame, command,
/// param1..4, latitude, longitude, altitude, autocontinue, tab-separated.
pub fn waypoint_file(mission: &UavMission) -> String {
    let mut out = String::from("QGC WPL 110\n");
    let (lat, lon) = mission.home_lat_lon;
    out.push_str(&format!(
        "0\t1\t{MAV_FRAME_GLOBAL}\t{MAV_CMD_NAV_WAYPOINT}\t0\t0\t0\t0\t{lat:.9}\t{lon:.9}\t0\t1\n"
    ));
    for (i, it) in mission.items.iter().enumerate() {
        let p = it.params.map(|v| v.unwrap_or(0.0));
        out.push_str(&format!(
            "{}\t0\t{}\t{}\t{}\t{}\t{}\t{}\t{:.9}\t{:.9}\t{:.3}\t1\n",
            i + 1,
            it.frame,
            it.command,
            p[0],
            p[1],
            p[2],
            p[3],
            it.lat_deg,
            it.lon_deg,
            it.alt_m
        ));
    }
    out
}

/// Writes one `uav-<id>.plan` per UAV into `dir` (created if missing).
pub fn write_qgc(
    dir: &Path,
    missions: &[UavMission],
    speed_mps: f64,
) -> Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = Vec::new();
    for m in missions {
        let path = dir.join(format!("uav-{}.plan", m.uav));
        std::fs::write(&path, qgc_plan(m, speed_mps)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

/// Writes one `uav-<id>.waypoints` per UAV into `dir` (created if missing).
pub fn write_waypoints(dir: &Path, missions: &[UavMission]) -> Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = Vec::new();
    for m in missions {
        let path = dir.join(format!("uav-{}.waypoints", m.uav));
        std::fs::write(&path, waypoint_file(m))
            .with_context(|| format!("cannot write {}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

/// The geo reference mission files need, or an error saying how to give one.
pub fn require_geo<'a>(geo: Option<&'a GeoReference>, origin: &str) -> Result<&'a GeoReference> {
    match geo {
        Some(g) => Ok(g),
        None => bail!(
            "{origin} has no geo reference, so its routes have no latitude and longitude: \
             give the field as GeoJSON (`field.geojson`) or its place (`[field.geo]`), e.g. \
             with `agrifleet import FIELD.geojson`"
        ),
    }
}

/// The missions of every UAV with a route, or an error saying why a mission file
/// cannot be written for this field.
pub fn missions(
    plan: &FleetPlan,
    geo: Option<&GeoReference>,
    altitude_m: f64,
    speed_mps: f64,
    origin: &str,
) -> Result<Vec<UavMission>> {
    let geo = require_geo(geo, origin)?;
    Ok(plan
        .uavs
        .iter()
        .map(|u| mission_items(u, geo, altitude_m, speed_mps))
        .collect())
}

/// How a GeoJSON file's coordinates read when the field has no geo reference.
pub const LOCAL_FRAME: &str = "local metres: the field frame, origin at the field's south-west corner, x east, y north (the field has no geo reference)";

/// The cells of region `uav` as polygons in field metres: row runs merged into
/// rectangles, the rectangles united.
fn region_polygons(partition: &Partition, uav: usize, cell_m: f64) -> MultiPolygon<f64> {
    let (w, h) = (partition.width as usize, partition.height as usize);
    // Runs of the region on each row, as [x0, x1) in cells.
    let mut rects: Vec<Rect<f64>> = Vec::new();
    // Open rectangles: run -> first row, merged while the next row has the same run.
    let mut open: HashMap<(usize, usize), usize> = HashMap::new();
    let close = |x0: usize, x1: usize, y0: usize, y1: usize, rects: &mut Vec<Rect<f64>>| {
        rects.push(Rect::new(
            coord! { x: x0 as f64 * cell_m, y: y0 as f64 * cell_m },
            coord! { x: x1 as f64 * cell_m, y: y1 as f64 * cell_m },
        ));
    };
    for y in 0..=h {
        let mut runs: Vec<(usize, usize)> = Vec::new();
        if y < h {
            let row = &partition.labels[y * w..(y + 1) * w];
            let mut x = 0;
            while x < w {
                if row[x] as usize == uav && row[x] != NO_REGION {
                    let x0 = x;
                    while x < w && row[x] as usize == uav {
                        x += 1;
                    }
                    runs.push((x0, x));
                } else {
                    x += 1;
                }
            }
        }
        let ended: Vec<(usize, usize)> = open
            .keys()
            .filter(|run| !runs.contains(run))
            .copied()
            .collect();
        for run in ended {
            if let Some(y0) = open.remove(&run) {
                close(run.0, run.1, y0, y, &mut rects);
            }
        }
        for run in runs {
            open.entry(run).or_insert(y);
        }
    }
    rects.sort_by(|a, b| {
        (a.min().y, a.min().x)
            .partial_cmp(&(b.min().y, b.min().x))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let polygons: Vec<Polygon<f64>> = rects.iter().map(|r| r.to_polygon()).collect();
    unary_union(&polygons)
}

/// The regions, routes and starts of a plan as a GeoJSON FeatureCollection: WGS84
/// lon/lat when `geo` is given, else field metres (the file's `agrifleet.frame`
/// says which).
pub fn plan_geojson(
    scenario: &str,
    plan: &FleetPlan,
    cell_m: f64,
    geo: Option<&GeoReference>,
) -> FeatureCollection {
    let place = |c: Coord<f64>| match geo {
        Some(g) => {
            let (lon, lat) = g.to_lon_lat(c.x, c.y);
            coord! { x: lon, y: lat }
        }
        None => c,
    };
    let feature = |geometry: GeometryValue, properties: serde_json::Value| Feature {
        geometry: Some(Geometry::new(geometry)),
        properties: properties.as_object().cloned(),
        ..Feature::default()
    };
    let mut features = Vec::new();
    for u in &plan.uavs {
        let region = region_polygons(&plan.partition, u.uav, cell_m).map_coords(place);
        features.push(feature(
            GeometryValue::from(&region),
            serde_json::json!({
                "kind": "region", "uav": u.uav, "cells": u.region_cells,
                "area_m2": u.region_cells as f64 * cell_m * cell_m,
            }),
        ));
        let route: LineString<f64> = u
            .route
            .iter()
            .map(|p| place(coord! { x: p.x, y: p.y }))
            .collect();
        features.push(feature(
            GeometryValue::from(&route),
            serde_json::json!({
                "kind": "route", "uav": u.uav, "length_m": u.length_m,
                "critical_nodes": u.critical_nodes.len(),
            }),
        ));
        if let Some(start) = u.route.first() {
            let at = geo::Point::from(place(coord! { x: start.x, y: start.y }));
            features.push(feature(
                GeometryValue::from(&at),
                serde_json::json!({ "kind": "start", "uav": u.uav }),
            ));
        }
    }
    let frame = match geo {
        Some(g) => format!("WGS84 longitude, latitude; field frame: {}", g.describe()),
        None => LOCAL_FRAME.to_string(),
    };
    let about = serde_json::json!({ "agrifleet": { "scenario": scenario, "frame": frame } });
    FeatureCollection {
        bbox: None,
        features,
        foreign_members: about.as_object().cloned(),
    }
}
