//! From the file as written ([`RawScenario`]) to a validated [`Scenario`]: defaults
//! filled in, ranges checked, shapes built and rasterised, starts placed.
//!
//! Checks run in file order (top level, field, fleet, shapes, events, environment,
//! mission, planner, transport, then the starts against the rasterised world) and
//! the first failure is returned.

use crate::config::{
    EgaConfig, FieldSpec, Fleet, IdStarConfig, Mission, MissionKind, PartitionConfig,
    PlannerConfig, RefineConfig, TransportConfig,
};
use crate::error::{ScenarioError, Source};
use crate::file::{
    RawCrop, RawEquipment, RawField, RawFleet, RawGeo, RawIdStar, RawMission, RawMissionKind,
    RawObstacle, RawObstruction, RawRepeat, RawScenario, RawZone, RawZoneKind, XY,
};
use crate::geo::GeoReference;
use crate::geojson_field::{GeoFeature, GeoFeatureKind, GeoField};
use crate::scenario::{Event, Obstacle, Scenario, Zone, ZoneKind};
use crate::shape::{
    Extent, MAX_POLYGON_POINTS, PolygonFault, array_offsets, build_shape, check_inside, finite_xy,
    fmt_xy, point, polygon_fault,
};
use crate::world;
use field_model::dynamic::{CropZone, Equipment, Obstruction, Repeat};
use field_model::{Point, Shape};
use std::path::{Path, PathBuf};

/// Most cells a field may have (4096 x 4096): beyond that planners and the bus would
/// not keep up anyway, and a typo in `cell_size_m` should not allocate gigabytes.
pub const MAX_CELLS: u64 = 1 << 24;
/// Largest cell edge, metres.
pub const MAX_CELL_SIZE_M: f64 = 100_000.0;
/// Most UAVs in one fleet.
pub const MAX_UAVS: usize = 1_000;
/// Most work rasterising the static shapes and the zone-shaped events may take, in
/// cell tests (bounding-box cells, times the vertex count for polygons): about a
/// second. Beyond it loading would seem to hang; use fewer points or larger cells.
pub const MAX_RASTER_WORK: u64 = 400_000_000;
/// Smallest `fleet.max_turn_deg`, degrees. The planner flies a corner the limit
/// forbids as an arc of chords of at most the limit each, of radius one cell over the
/// limit in radians: below a degree a turn takes hundreds of chords and its radius
/// passes 57 cells, and the work has no bound as the limit goes to 0.
pub const MIN_TURN_DEG: f64 = 1.0;
/// Narrowest `fleet.swath_width_m`, in cells. Passes are laid one swath width apart
/// and coverage is counted per cell, so passes closer than half a cell fly every cell
/// more than twice; the planning work grows as the inverse of the swath.
pub const MIN_SWATH_CELLS: f64 = 0.5;
/// Highest `fleet.max_altitude_m` and `equipment[i].height_m`, metres above ground:
/// the 120 m (400 ft) ceiling most rules set for small UAS.
pub const MAX_ALTITUDE_M: f64 = 120.0;
/// Most work rasterising one equipment footprint may take (it is redone at every
/// simulation step), in cell tests.
pub const MAX_FOOTPRINT_WORK: u64 = 100_000;

/// Cell tests `Shape::cells` makes for `shape` on a grid of `cell` metres, its
/// bounding box clipped to `clip` when given.
fn raster_work(shape: &Shape, clip: Option<Extent>, cell: f64) -> u64 {
    let (lo, hi) = shape.bbox();
    let span = |a: f64, b: f64, max: Option<f64>| -> u64 {
        let (a, b) = match max {
            Some(m) => (a.clamp(0.0, m), b.clamp(0.0, m)),
            None => (a, b),
        };
        ((b - a) / cell).floor() as u64 + 2
    };
    let per_cell = match shape {
        Shape::Polygon { points } => points.len() as u64,
        _ => 1,
    };
    span(lo.x, hi.x, clip.map(|e| e.width_m))
        .saturating_mul(span(lo.y, hi.y, clip.map(|e| e.height_m)))
        .saturating_mul(per_cell)
}

fn check(src: &Source<'_>, key: &str, v: f64, ok: bool, rule: &str) -> Result<f64, ScenarioError> {
    if ok {
        Ok(v)
    } else {
        Err(src.invalid(key, format!("{rule}, got {v}")))
    }
}

fn positive(src: &Source<'_>, key: &str, v: f64) -> Result<f64, ScenarioError> {
    check(src, key, v, v.is_finite() && v > 0.0, "must be positive")
}

fn non_negative(src: &Source<'_>, key: &str, v: f64) -> Result<f64, ScenarioError> {
    check(
        src,
        key,
        v,
        v.is_finite() && v >= 0.0,
        "must be zero or positive",
    )
}

fn probability(src: &Source<'_>, key: &str, v: f64) -> Result<f64, ScenarioError> {
    check(
        src,
        key,
        v,
        (0.0..=1.0).contains(&v),
        "must be a probability in [0, 1]",
    )
}

fn at_most(
    src: &Source<'_>,
    key: &str,
    v: f64,
    max: f64,
    what: &str,
) -> Result<f64, ScenarioError> {
    check(
        src,
        key,
        v,
        v <= max,
        &format!("must be at most {max} ({what})"),
    )
}

fn name_or(
    src: &Source<'_>,
    key: &str,
    name: &Option<String>,
    fallback: String,
) -> Result<String, ScenarioError> {
    match name {
        Some(n) if n.trim().is_empty() => Err(src.invalid(key, "must not be empty")),
        Some(n) => Ok(n.clone()),
        None => Ok(fallback),
    }
}

pub(crate) fn resolve(
    raw: RawScenario,
    src: &Source<'_>,
    text: &str,
    base_dir: &Path,
) -> Result<Scenario, ScenarioError> {
    if raw.name.trim().is_empty() {
        return Err(src.invalid("name", "must not be empty"));
    }
    let time_factor = raw.time_factor.unwrap_or(10.0);
    positive(src, "time_factor", time_factor)?;
    at_most(
        src,
        "time_factor",
        time_factor,
        1e6,
        "simulated seconds per wall second",
    )?;

    let ResolvedField {
        spec: field,
        picture,
        geo,
        boundary,
        features,
    } = resolve_field(src, &raw, base_dir)?;
    let extent = Extent {
        width_m: field.width_m(),
        height_m: field.height_m(),
    };
    let refine = resolve_refine(src, &raw.refine, extent)?;
    let mut fleet = resolve_fleet(src, &raw.fleet, &field, extent)?;

    let mut obstacles = resolve_obstacles(src, "obstacles", &raw.obstacles, extent)?;
    let mut hidden = resolve_obstacles(src, "hidden", &raw.hidden, extent)?;
    let mut zones = resolve_zones(src, &raw.zones, extent)?;
    // The GeoJSON's shapes after the file's own, so `obstacles[i]` keeps its index.
    for f in features {
        let obstacle = |f: GeoFeature| Obstacle {
            name: f.name,
            shape: f.shape,
            entry: f.feature,
            feature: Some(f.feature),
        };
        match f.kind {
            GeoFeatureKind::Obstacle => obstacles.push(obstacle(f)),
            GeoFeatureKind::Hidden => hidden.push(obstacle(f)),
            GeoFeatureKind::Zone(kind) => zones.push(Zone {
                name: f.name,
                kind,
                shape: f.shape,
                feature: Some(f.feature),
            }),
        }
    }
    let crops = resolve_crops(src, &raw.crops, extent)?;
    let equipment = resolve_equipment(src, &raw.equipment, extent)?;
    let obstructions = resolve_obstructions(src, &raw.obstructions, extent)?;

    let environment = raw.environment.clone();
    if !finite_xy(environment.wind_mps) {
        return Err(src.invalid(
            "environment.wind_mps",
            format!("must be finite, got {}", fmt_xy(environment.wind_mps)),
        ));
    }
    let wind = environment.wind().norm();
    if wind >= fleet.cruise_speed_mps {
        return Err(src.invalid(
            "environment.wind_mps",
            format!(
                "wind of {wind} m/s is not below the cruise speed of {} m/s: the fleet could not hold its ground speed",
                fleet.cruise_speed_mps
            ),
        ));
    }

    let mission = resolve_mission(src, &raw.mission, &raw.fleet, extent)?;
    let planner = PlannerConfig {
        ega: resolve_ega(src, &raw.planner.ega)?,
        idstar: resolve_idstar(src, &raw.planner.idstar, &fleet, &field)?,
        partition: resolve_partition(src, &raw.planner.partition)?,
    };
    let transport = resolve_transport(src, &raw.transport)?;

    check_raster_budget(
        src,
        extent,
        field.cell_size_m,
        &obstacles,
        &hidden,
        &zones,
        &crops,
        &equipment,
        &obstructions,
    )?;

    // The world: one rasterisation shared by the known and the true field.
    let known_base = world::known_base(&field, picture, &obstacles, &zones, boundary.as_deref())
        .map_err(|e| src.invalid("field", format!("cannot build the grid: {e}")))?;
    let hidden_cells = world::shape_cells(&known_base, hidden.iter().map(|o| &o.shape));

    let mut scenario = Scenario {
        origin: src.file.to_string(),
        text: text.to_string(),
        name: raw.name.clone(),
        description: raw.description.clone(),
        seed: raw.seed,
        time_factor,
        field,
        refine,
        obstacles,
        hidden,
        zones,
        crops,
        equipment,
        obstructions,
        fleet: fleet.clone(),
        environment,
        mission,
        planner,
        transport,
        known_base,
        hidden_cells,
        geo,
        boundary,
    };

    let occupied_at_0 = scenario.true_field().occupancy_at(0.0);
    let blocker = |c| world::blocker(&scenario, c);
    if let MissionKind::PointToPoint { start, goal } = scenario.mission.kind {
        for (key, p) in [("mission.start", start), ("mission.goal", goal)] {
            if let Some(c) = scenario.known_base.cell_at(p)
                && !occupied_at_0.is_free(c)
            {
                return Err(src.invalid(
                    key,
                    format!("({}, {}) m is inside {}", p.x, p.y, blocker(c)),
                ));
            }
        }
    }
    fleet.starts = match &raw.fleet.starts {
        Some(starts) => {
            check_starts(src, starts, &scenario, &occupied_at_0, extent)?;
            starts.iter().map(|&xy| point(xy)).collect()
        }
        None => match scenario.mission.kind {
            MissionKind::PointToPoint { start, .. } => vec![start],
            MissionKind::Coverage => {
                world::place_starts(&occupied_at_0, fleet.count, fleet.safety_margin_m).ok_or_else(
                    || {
                        src.invalid(
                            "fleet.count",
                            format!(
                                "there are only {} free cells at t = 0 for {} UAVs to start in",
                                occupied_at_0.free_count(),
                                fleet.count
                            ),
                        )
                    },
                )?
            }
        },
    };
    fleet.starts_given = raw.fleet.starts.is_some();
    scenario.fleet = fleet;
    Ok(scenario)
}

/// The field as resolved: the grid's spec and picture, where it sits on the earth,
/// its boundary, and the shapes a GeoJSON field brings.
struct ResolvedField {
    spec: FieldSpec,
    picture: Option<crate::picture::Picture>,
    geo: Option<GeoReference>,
    boundary: Option<Vec<Point>>,
    /// From `field.geojson`: the boundary's holes and the other features, metres.
    features: Vec<GeoFeature>,
}

const SIZE_OR_PICTURE: &str =
    "give either width_m and height_m, or occupancy_png (whose pixels are the cells), not both";

fn resolve_field(
    src: &Source<'_>,
    raw: &RawScenario,
    base_dir: &Path,
) -> Result<ResolvedField, ScenarioError> {
    let f = &raw.field;
    let cell = f.cell_size_m;
    positive(src, "field.cell_size_m", cell)?;
    at_most(src, "field.cell_size_m", cell, MAX_CELL_SIZE_M, "metres")?;
    let flight_floor_m = f.flight_floor_m.unwrap_or(2.0);
    non_negative(src, "field.flight_floor_m", flight_floor_m)?;
    let spec = |width_cells, height_cells, occupancy_png, geojson| FieldSpec {
        width_cells,
        height_cells,
        cell_size_m: cell,
        flight_floor_m,
        occupancy_png,
        geojson,
    };
    if let Some(geojson) = &f.geojson {
        return resolve_geojson_field(src, f, geojson, base_dir, |w, h, path| {
            spec(w, h, None, Some(path))
        });
    }
    let (width_cells, height_cells, picture, png_path) =
        match (&f.occupancy_png, f.width_m, f.height_m) {
            (Some(_), Some(_), _) => return Err(src.invalid("field.width_m", SIZE_OR_PICTURE)),
            (Some(_), None, Some(_)) => {
                return Err(src.invalid("field.height_m", SIZE_OR_PICTURE));
            }
            (Some(png), None, None) => {
                if png.trim().is_empty() {
                    return Err(src.invalid("field.occupancy_png", "must name a PNG file"));
                }
                let path = base_dir.join(png);
                let pic = crate::picture::load(src, &path, MAX_CELLS)?;
                (pic.width, pic.height, Some(pic), Some(path))
            }
            (None, w, h) => {
                let missing = |key: &str| ScenarioError::MissingKey {
                    file: src.file.to_string(),
                    line: src.line_of_key(key),
                    key: key.to_string(),
                };
                let w = w.ok_or_else(|| missing("field.width_m"))?;
                let h = h.ok_or_else(|| missing("field.height_m"))?;
                let wc = whole_cells(src, "field.width_m", w, cell)?;
                let hc = whole_cells(src, "field.height_m", h, cell)?;
                check_cell_count(src, w, h, cell, wc, hc)?;
                (wc as u32, hc as u32, None, None)
            }
        };
    let spec = spec(width_cells, height_cells, png_path, None);
    let extent = Extent {
        width_m: spec.width_m(),
        height_m: spec.height_m(),
    };
    let boundary = match &f.boundary {
        Some(points) => Some(resolve_boundary(src, points, extent)?),
        None => None,
    };
    let geo = match &f.geo {
        Some(g) => Some(resolve_geo(src, g)?),
        None => None,
    };
    Ok(ResolvedField {
        spec,
        picture,
        geo,
        boundary,
        features: Vec::new(),
    })
}

fn check_cell_count(
    src: &Source<'_>,
    w: f64,
    h: f64,
    cell: f64,
    wc: u64,
    hc: u64,
) -> Result<(), ScenarioError> {
    let cells = wc.saturating_mul(hc);
    if cells > MAX_CELLS {
        let count = if wc == u64::MAX || hc == u64::MAX {
            format!("more than {MAX_CELLS} cells")
        } else {
            format!("{wc} x {hc} = {cells} cells")
        };
        return Err(src.invalid(
            "field.cell_size_m",
            format!(
                "a {w} m x {h} m field of {cell} m cells has {count}; at most {MAX_CELLS} are allowed (use larger cells)"
            ),
        ));
    }
    Ok(())
}

/// `field.geojson`: the field, its boundary, geo reference and shapes from a GeoJSON
/// file; the grid is the projected bounding box rounded up to whole cells.
fn resolve_geojson_field(
    src: &Source<'_>,
    f: &RawField,
    geojson: &str,
    base_dir: &Path,
    spec: impl FnOnce(u32, u32, PathBuf) -> FieldSpec,
) -> Result<ResolvedField, ScenarioError> {
    const ALONE: &str = "a field from `geojson` takes its size, boundary and geo reference from the GeoJSON file; remove this key (or `geojson`)";
    for (key, set) in [
        ("field.width_m", f.width_m.is_some()),
        ("field.height_m", f.height_m.is_some()),
        ("field.occupancy_png", f.occupancy_png.is_some()),
        ("field.boundary", f.boundary.is_some()),
        ("field.geo", f.geo.is_some()),
    ] {
        if set {
            return Err(src.invalid(key, ALONE));
        }
    }
    if geojson.trim().is_empty() {
        return Err(src.invalid("field.geojson", "must name a GeoJSON file"));
    }
    let path = base_dir.join(geojson);
    // Located at the key that names the file.
    let field = GeoField::read(&path).map_err(|e| match e {
        ScenarioError::GeoJson { fault, .. } => ScenarioError::GeoJson {
            file: src.file.to_string(),
            line: src.line_of_key("field.geojson"),
            key: Some("field.geojson".to_string()),
            fault,
        },
        other => other,
    })?;
    let cell = f.cell_size_m;
    let (wc, hc) = field.grid_cells(cell);
    check_cell_count(src, field.width_m, field.height_m, cell, wc, hc)?;
    Ok(ResolvedField {
        spec: spec(wc as u32, hc as u32, path),
        picture: None,
        geo: Some(field.reference),
        boundary: Some(field.boundary),
        features: field.features,
    })
}

/// `field.boundary = [[x, y], ...]`: a simple polygon inside the field.
fn resolve_boundary(
    src: &Source<'_>,
    points: &[XY],
    extent: Extent,
) -> Result<Vec<Point>, ScenarioError> {
    let key = "field.boundary";
    if points.len() < 3 || points.len() > MAX_POLYGON_POINTS {
        return Err(src.invalid(
            key,
            format!(
                "a boundary is a polygon of 3 to {MAX_POLYGON_POINTS} points [x, y], got {}",
                points.len()
            ),
        ));
    }
    let mut out = Vec::with_capacity(points.len());
    for (i, &xy) in points.iter().enumerate() {
        let k = format!("{key}[{i}]");
        if !finite_xy(xy) {
            return Err(src.invalid(k, format!("must be finite, got {}", fmt_xy(xy))));
        }
        if !extent.contains(point(xy)) {
            return Err(src.invalid(
                k,
                format!(
                    "point {} m is outside the field {}",
                    fmt_xy(xy),
                    extent.describe()
                ),
            ));
        }
        out.push(point(xy));
    }
    match polygon_fault(&out) {
        Some(PolygonFault::Crossing(i, j)) => Err(src.invalid(
            key,
            format!(
                "the boundary crosses itself: edge {i} (point {i} to its successor) meets edge {j}"
            ),
        )),
        Some(PolygonFault::NoArea) => {
            Err(src.invalid(key, "the boundary has no area (all points on a line)"))
        }
        None => Ok(out),
    }
}

/// `[field.geo]`: `origin = [lon, lat]` in range, `offset_m` finite.
fn resolve_geo(src: &Source<'_>, g: &RawGeo) -> Result<GeoReference, ScenarioError> {
    let [lon, lat] = g.origin;
    // A range holds no NaN and no infinity.
    if !((-180.0..=180.0).contains(&lon) && (-90.0..=90.0).contains(&lat)) {
        return Err(src.invalid(
            "field.geo.origin",
            format!(
                "must be [longitude, latitude] in degrees, longitude in [-180, 180] and latitude in [-90, 90], got {}",
                fmt_xy(g.origin)
            ),
        ));
    }
    let [east, north] = g.offset_m.unwrap_or([0.0, 0.0]);
    let far = 1e7;
    if !finite_xy([east, north]) || east.hypot(north) > far {
        return Err(src.invalid(
            "field.geo.offset_m",
            format!(
                "must be [east, north] metres at most {far} m from the origin, got {}",
                fmt_xy([east, north])
            ),
        ));
    }
    Ok(GeoReference {
        origin_lon_deg: lon,
        origin_lat_deg: lat,
        east_m: east,
        north_m: north,
    })
}

/// `length / cell` as a whole number of cells, or an error saying why not.
fn whole_cells(src: &Source<'_>, key: &str, length: f64, cell: f64) -> Result<u64, ScenarioError> {
    positive(src, key, length)?;
    let n = length / cell;
    if n > MAX_CELLS as f64 {
        return Err(src.invalid(
            key,
            format!("{length} m is {n} cells of {cell} m; at most {MAX_CELLS} cells are allowed"),
        ));
    }
    let r = n.round();
    if r < 1.0 {
        return Err(src.invalid(key, format!("{length} m is shorter than one {cell} m cell")));
    }
    if (n - r).abs() > 1e-6 * r.max(1.0) {
        return Err(src.invalid(
            key,
            format!("{length} m is not a whole number of {cell} m cells ({n} cells)"),
        ));
    }
    Ok(r as u64)
}

fn resolve_refine(
    src: &Source<'_>,
    r: &RefineConfig,
    extent: Extent,
) -> Result<RefineConfig, ScenarioError> {
    let half = extent.width_m.min(extent.height_m) / 2.0;
    for (key, v) in [
        ("refine.speck_radius_m", r.speck_radius_m),
        ("refine.gap_radius_m", r.gap_radius_m),
    ] {
        non_negative(src, key, v)?;
        at_most(src, key, v, half, "half the field's shorter side")?;
    }
    Ok(r.clone())
}

fn resolve_fleet(
    src: &Source<'_>,
    f: &RawFleet,
    field: &FieldSpec,
    extent: Extent,
) -> Result<Fleet, ScenarioError> {
    if f.count == 0 || f.count > MAX_UAVS {
        return Err(src.invalid(
            "fleet.count",
            format!("must be between 1 and {MAX_UAVS} UAVs, got {}", f.count),
        ));
    }
    let cruise = f.cruise_speed_mps.unwrap_or(8.0);
    positive(src, "fleet.cruise_speed_mps", cruise)?;
    at_most(src, "fleet.cruise_speed_mps", cruise, 100.0, "m/s")?;
    let max_turn = f.max_turn_deg.unwrap_or(30.0);
    check(
        src,
        "fleet.max_turn_deg",
        max_turn,
        (MIN_TURN_DEG..180.0).contains(&max_turn),
        &format!(
            "must be an angle in degrees of at least {MIN_TURN_DEG} and below 180 (the planner flies a turn as chords of at most this angle each)"
        ),
    )?;
    let sensor = f.sensor_radius_m.unwrap_or(20.0);
    positive(src, "fleet.sensor_radius_m", sensor)?;
    let swath = f.swath_width_m.unwrap_or(10.0);
    positive(src, "fleet.swath_width_m", swath)?;
    let min_swath = MIN_SWATH_CELLS * field.cell_size_m;
    check(
        src,
        "fleet.swath_width_m",
        swath,
        swath >= min_swath,
        &format!(
            "must be at least {min_swath} m, half a {} m cell (coverage is counted per cell, and the planner lays one pass per swath width)",
            field.cell_size_m
        ),
    )?;
    if swath > 2.0 * sensor {
        return Err(src.invalid(
            "fleet.swath_width_m",
            format!(
                "a {swath} m swath is wider than the sensor sees (2 x sensor_radius_m = {} m)",
                2.0 * sensor
            ),
        ));
    }
    let battery = f.battery_wh.unwrap_or(500.0);
    positive(src, "fleet.battery_wh", battery)?;
    let margin = f.safety_margin_m.unwrap_or(field.cell_size_m.max(2.0));
    non_negative(src, "fleet.safety_margin_m", margin)?;
    at_most(
        src,
        "fleet.safety_margin_m",
        margin,
        extent.width_m.min(extent.height_m) / 2.0,
        "half the field's shorter side",
    )?;
    let altitude = f.altitude_m.unwrap_or(10.0);
    positive(src, "fleet.altitude_m", altitude)?;
    if altitude <= field.flight_floor_m {
        return Err(src.invalid(
            "fleet.altitude_m",
            format!(
                "must be above field.flight_floor_m ({} m), got {altitude}",
                field.flight_floor_m
            ),
        ));
    }
    let max_altitude = f.max_altitude_m.unwrap_or(altitude);
    check(
        src,
        "fleet.max_altitude_m",
        max_altitude,
        max_altitude.is_finite() && max_altitude >= altitude,
        &format!("must be at least fleet.altitude_m ({altitude} m)"),
    )?;
    if f.max_altitude_m.is_some() {
        at_most(
            src,
            "fleet.max_altitude_m",
            max_altitude,
            MAX_ALTITUDE_M,
            "the usual ceiling of small UAS",
        )?;
    }
    let climb_rate = f.climb_rate_mps.unwrap_or(3.0);
    positive(src, "fleet.climb_rate_mps", climb_rate)?;
    at_most(src, "fleet.climb_rate_mps", climb_rate, 20.0, "m/s")?;
    let e = &f.energy;
    positive(src, "fleet.energy.cruise_j_per_m", e.cruise_j_per_m)?;
    probability(src, "fleet.energy.induced_fraction", e.induced_fraction)?;
    non_negative(src, "fleet.energy.turn_j", e.turn_j)?;
    non_negative(src, "fleet.energy.climb_j_per_m", e.climb_j_per_m)?;
    Ok(Fleet {
        count: f.count,
        starts: Vec::new(),
        starts_given: false,
        cruise_speed_mps: cruise,
        max_turn_deg: max_turn,
        sensor_radius_m: sensor,
        swath_width_m: swath,
        battery_wh: battery,
        safety_margin_m: margin,
        altitude_m: altitude,
        max_altitude_m: max_altitude,
        climb_rate_mps: climb_rate,
        energy: e.clone(),
    })
}

fn resolve_obstacles(
    src: &Source<'_>,
    section: &str,
    raw: &[RawObstacle],
    extent: Extent,
) -> Result<Vec<Obstacle>, ScenarioError> {
    let mut out = Vec::new();
    let mut total = 0u64;
    for (i, o) in raw.iter().enumerate() {
        let prefix = format!("{section}[{i}]");
        let name = name_or(src, &format!("{prefix}.name"), &o.name, prefix.clone())?;
        let shape = build_shape(src, &prefix, &o.shape_keys(), None)?;
        let offsets = array_offsets(src, &prefix, o.array.as_ref())?;
        total += offsets.len() as u64;
        if total > crate::shape::MAX_ARRAY_COPIES {
            return Err(src.invalid(
                format!("{prefix}.array"),
                format!(
                    "[[{section}]] expands to more than {} shapes",
                    crate::shape::MAX_ARRAY_COPIES
                ),
            ));
        }
        let arrayed = o.array.is_some();
        for ((col, row), v) in offsets {
            let copy = shape.translated(v);
            if arrayed {
                let inside = check_inside(src, &prefix, &copy, extent, "copy");
                if let Err(ScenarioError::Invalid { message, .. }) = inside {
                    return Err(src.invalid(
                        format!("{prefix}.array"),
                        format!("copy [{col}, {row}]: {message}"),
                    ));
                }
                inside?;
            } else {
                check_inside(src, &prefix, &copy, extent, section_noun(section))?;
            }
            out.push(Obstacle {
                name: if arrayed {
                    format!("{name} [{col}, {row}]")
                } else {
                    name.clone()
                },
                shape: copy,
                entry: i,
                feature: None,
            });
        }
    }
    Ok(out)
}

fn section_noun(section: &str) -> &'static str {
    match section {
        "hidden" => "hidden obstacle",
        "zones" => "zone",
        "crops" => "crop zone",
        "obstructions" => "obstruction",
        _ => "obstacle",
    }
}

fn resolve_zones(
    src: &Source<'_>,
    raw: &[RawZone],
    extent: Extent,
) -> Result<Vec<Zone>, ScenarioError> {
    let mut out = Vec::with_capacity(raw.len());
    for (i, z) in raw.iter().enumerate() {
        let prefix = format!("zones[{i}]");
        let name = name_or(src, &format!("{prefix}.name"), &z.name, prefix.clone())?;
        let kind = match (z.kind, z.weight) {
            (RawZoneKind::NoFly, Some(_)) => {
                return Err(src.invalid(
                    format!("{prefix}.weight"),
                    "only interest zones have a weight; a no-fly zone is simply closed",
                ));
            }
            (RawZoneKind::NoFly, None) => ZoneKind::NoFly,
            (RawZoneKind::Interest, w) => {
                let weight = w.unwrap_or(2.0);
                let key = format!("{prefix}.weight");
                positive(src, &key, weight)?;
                at_most(
                    src,
                    &key,
                    weight,
                    1000.0,
                    "times the ordinary interest of 1",
                )?;
                ZoneKind::Interest { weight }
            }
        };
        let shape = build_shape(src, &prefix, &z.shape_keys(), None)?;
        check_inside(src, &prefix, &shape, extent, "zone")?;
        out.push(Zone {
            name,
            kind,
            shape,
            feature: None,
        });
    }
    Ok(out)
}

fn resolve_crops(
    src: &Source<'_>,
    raw: &[RawCrop],
    extent: Extent,
) -> Result<Vec<Event<CropZone>>, ScenarioError> {
    let mut out = Vec::with_capacity(raw.len());
    for (i, c) in raw.iter().enumerate() {
        let prefix = format!("crops[{i}]");
        let name = name_or(src, &format!("{prefix}.name"), &c.name, prefix.clone())?;
        let shape = build_shape(src, &prefix, &c.shape_keys(), None)?;
        check_inside(src, &prefix, &shape, extent, "crop zone")?;
        let key = format!("{prefix}.schedule");
        if c.schedule.is_empty() {
            return Err(src.invalid(key, "needs at least one [time_s, height_m] pair"));
        }
        let mut schedule = Vec::with_capacity(c.schedule.len());
        for (j, &[t, h]) in c.schedule.iter().enumerate() {
            let k = format!("{key}[{j}]");
            if !t.is_finite() || t < 0.0 {
                return Err(
                    src.invalid(k, format!("time must be zero or positive seconds, got {t}"))
                );
            }
            if !h.is_finite() || !(0.0..=200.0).contains(&h) {
                return Err(src.invalid(k, format!("height must be between 0 and 200 m, got {h}")));
            }
            if let Some(&(t_prev, _)) = schedule.last()
                && t <= t_prev
            {
                return Err(src.invalid(
                    k,
                    format!("times must increase: {t} s does not come after {t_prev} s"),
                ));
            }
            schedule.push((t, h));
        }
        out.push(Event {
            known: c.known.unwrap_or(true),
            event: CropZone {
                name,
                shape,
                schedule,
            },
        });
    }
    Ok(out)
}

fn resolve_equipment(
    src: &Source<'_>,
    raw: &[RawEquipment],
    extent: Extent,
) -> Result<Vec<Event<Equipment>>, ScenarioError> {
    let mut out = Vec::with_capacity(raw.len());
    for (i, e) in raw.iter().enumerate() {
        let prefix = format!("equipment[{i}]");
        let name = name_or(src, &format!("{prefix}.name"), &e.name, prefix.clone())?;
        let footprint = build_shape(
            src,
            &format!("{prefix}.footprint"),
            &e.footprint.shape_keys(),
            Some([0.0, 0.0]),
        )?;
        let (lo, hi) = footprint.bbox();
        if (hi - lo).norm() > (extent.width_m.powi(2) + extent.height_m.powi(2)).sqrt() {
            return Err(src.invalid(
                format!("{prefix}.footprint"),
                "the footprint is larger than the whole field; it is relative to the equipment's reference point",
            ));
        }
        let key = format!("{prefix}.route");
        if e.route.len() < 2 || e.route.len() > MAX_POLYGON_POINTS {
            return Err(src.invalid(
                key,
                format!(
                    "needs 2 to {MAX_POLYGON_POINTS} points [x, y], got {}",
                    e.route.len()
                ),
            ));
        }
        let mut route = Vec::with_capacity(e.route.len());
        for (j, &xy) in e.route.iter().enumerate() {
            let k = format!("{key}[{j}]");
            if !finite_xy(xy) {
                return Err(src.invalid(k, format!("must be finite, got {}", fmt_xy(xy))));
            }
            // A machine may stand outside, as long as its footprint there still
            // touches the field: it drives in from a lane or a yard beside it.
            if !extent.touched_by(point(xy), lo, hi) {
                return Err(src.invalid(
                    k,
                    format!(
                        "point {} m is outside the field {}, and the footprint there does not reach it",
                        fmt_xy(xy),
                        extent.describe()
                    ),
                ));
            }
            route.push(point(xy));
        }
        if route.windows(2).all(|w| (w[1] - w[0]).norm() == 0.0) {
            return Err(src.invalid(
                key,
                "all route points are the same: the equipment would not move",
            ));
        }
        let speed_key = format!("{prefix}.speed_mps");
        positive(src, &speed_key, e.speed_mps)?;
        at_most(src, &speed_key, e.speed_mps, 100.0, "m/s")?;
        non_negative(src, &format!("{prefix}.start_s"), e.start_s)?;
        if let Some(h) = e.height_m {
            let key = format!("{prefix}.height_m");
            positive(src, &key, h)?;
            at_most(src, &key, h, MAX_ALTITUDE_M, "m")?;
        }
        let repeat = match e.repeat {
            RawRepeat::Once => Repeat::Once,
            RawRepeat::PingPong => Repeat::PingPong,
            RawRepeat::Loop => Repeat::Loop,
        };
        out.push(Event {
            known: e.known.unwrap_or(false),
            event: Equipment {
                name,
                footprint,
                route,
                speed_mps: e.speed_mps,
                start_s: e.start_s,
                repeat,
                height_m: e.height_m,
            },
        });
    }
    Ok(out)
}

fn resolve_obstructions(
    src: &Source<'_>,
    raw: &[RawObstruction],
    extent: Extent,
) -> Result<Vec<Event<Obstruction>>, ScenarioError> {
    let mut out = Vec::with_capacity(raw.len());
    for (i, o) in raw.iter().enumerate() {
        let prefix = format!("obstructions[{i}]");
        let name = name_or(src, &format!("{prefix}.name"), &o.name, prefix.clone())?;
        let shape = build_shape(src, &prefix, &o.shape_keys(), None)?;
        check_inside(src, &prefix, &shape, extent, "obstruction")?;
        non_negative(src, &format!("{prefix}.start_s"), o.start_s)?;
        let end = o.end_s.unwrap_or(f64::INFINITY);
        check(
            src,
            &format!("{prefix}.end_s"),
            end,
            end > o.start_s,
            &format!("must be after start_s ({} s)", o.start_s),
        )?;
        out.push(Event {
            known: o.known.unwrap_or(true),
            event: Obstruction {
                name,
                shape,
                start_s: o.start_s,
                end_s: end,
            },
        });
    }
    Ok(out)
}

fn resolve_mission(
    src: &Source<'_>,
    m: &RawMission,
    fleet: &RawFleet,
    extent: Extent,
) -> Result<Mission, ScenarioError> {
    let max_sim_s = m.max_sim_s.unwrap_or(3600.0);
    positive(src, "mission.max_sim_s", max_sim_s)?;
    at_most(src, "mission.max_sim_s", max_sim_s, 1e9, "seconds")?;
    let kind = match m.kind {
        RawMissionKind::Coverage => {
            for (key, set) in [
                ("mission.start", m.start.is_some()),
                ("mission.goal", m.goal.is_some()),
            ] {
                if set {
                    return Err(src.invalid(
                        key,
                        "only a point_to_point mission has a start and a goal; a coverage mission starts from fleet.starts",
                    ));
                }
            }
            MissionKind::Coverage
        }
        RawMissionKind::PointToPoint => {
            let get = |key: &str, v: Option<XY>| -> Result<Point, ScenarioError> {
                let xy = v.ok_or_else(|| ScenarioError::MissingKey {
                    file: src.file.to_string(),
                    line: src.line_of_key(key),
                    key: key.to_string(),
                })?;
                if !finite_xy(xy) || !extent.contains_in_cells(point(xy)) {
                    return Err(src.invalid(
                        key,
                        format!(
                            "{} m is outside the field [0, {}) x [0, {}) m",
                            fmt_xy(xy),
                            extent.width_m,
                            extent.height_m
                        ),
                    ));
                }
                Ok(point(xy))
            };
            let start = get("mission.start", m.start)?;
            let goal = get("mission.goal", m.goal)?;
            if fleet.count != 1 {
                return Err(src.invalid(
                    "fleet.count",
                    format!(
                        "a point_to_point mission flies one UAV, got {}",
                        fleet.count
                    ),
                ));
            }
            if let Some(starts) = &fleet.starts
                && let Some(first) = starts.first()
                && point(*first) != start
            {
                return Err(src.invalid(
                    "fleet.starts[0]",
                    format!(
                        "must equal mission.start {} for a point_to_point mission (or leave fleet.starts out), got {}",
                        fmt_xy([start.x, start.y]),
                        fmt_xy(*first)
                    ),
                ));
            }
            MissionKind::PointToPoint { start, goal }
        }
    };
    Ok(Mission { kind, max_sim_s })
}

fn resolve_ega(src: &Source<'_>, e: &EgaConfig) -> Result<EgaConfig, ScenarioError> {
    let p = "planner.ega";
    let count = |key: &str, v: usize, min: usize, max: usize| {
        if v < min || v > max {
            Err(src.invalid(
                format!("{p}.{key}"),
                format!("must be between {min} and {max}, got {v}"),
            ))
        } else {
            Ok(())
        }
    };
    count("population", e.population, 2, 100_000)?;
    count("max_generations", e.max_generations, 1, 1_000_000)?;
    count(
        "convergence_generations",
        e.convergence_generations,
        1,
        1_000_000,
    )?;
    count("sweep_angles", e.sweep_angles, 1, 180)?;
    count("local_search", e.local_search, 0, 1000)?;
    if e.elitism >= e.population {
        return Err(src.invalid(
            format!("{p}.elitism"),
            format!(
                "must be less than the population ({}), got {}",
                e.population, e.elitism
            ),
        ));
    }
    probability(src, &format!("{p}.crossover_prob"), e.crossover_prob)?;
    probability(src, &format!("{p}.mutation_prob"), e.mutation_prob)?;
    probability(
        src,
        &format!("{p}.mutation_threshold"),
        e.mutation_threshold,
    )?;
    non_negative(
        src,
        &format!("{p}.convergence_epsilon"),
        e.convergence_epsilon,
    )?;
    non_negative(src, &format!("{p}.uncertainty_alpha"), e.uncertainty_alpha)?;
    let w = &e.weights;
    non_negative(src, &format!("{p}.weights.length"), w.length)?;
    non_negative(src, &format!("{p}.weights.energy"), w.energy)?;
    non_negative(src, &format!("{p}.weights.area"), w.area)?;
    non_negative(src, &format!("{p}.weights.interest"), w.interest)?;
    if w.length + w.energy + w.area + w.interest <= 0.0 {
        return Err(src.invalid(
            format!("{p}.weights"),
            "at least one fitness weight must be positive",
        ));
    }
    Ok(e.clone())
}

fn resolve_idstar(
    src: &Source<'_>,
    r: &RawIdStar,
    fleet: &Fleet,
    field: &FieldSpec,
) -> Result<IdStarConfig, ScenarioError> {
    let p = "planner.idstar";
    let nn = |key: &str, v: Option<f64>, default: f64| -> Result<f64, ScenarioError> {
        non_negative(src, &format!("{p}.{key}"), v.unwrap_or(default))
    };
    let margin = fleet.safety_margin_m;
    let c = IdStarConfig {
        w_length: nn("w_length", r.w_length, 1.0)?,
        w_energy: nn("w_energy", r.w_energy, 0.04)?,
        w_safety: nn("w_safety", r.w_safety, 1.0)?,
        safety_k: nn("safety_k", r.safety_k, 10.0)?,
        safety_threshold_m: nn("safety_threshold_m", r.safety_threshold_m, margin)?,
        delta_per_mps: nn("delta_per_mps", r.delta_per_mps, 0.1)?,
        delta_per_wind_mps: nn("delta_per_wind_mps", r.delta_per_wind_mps, 0.2)?,
        delta_moving_m: nn("delta_moving_m", r.delta_moving_m, margin)?,
        separation_radius_m: nn("separation_radius_m", r.separation_radius_m, 2.0 * margin)?,
        r_safe_w_d: nn("r_safe_w_d", r.r_safe_w_d, 0.05)?,
        r_safe_w_alpha: nn("r_safe_w_alpha", r.r_safe_w_alpha, 0.5)?,
        sample_step_m: r.sample_step_m.unwrap_or(field.cell_size_m / 4.0),
    };
    if c.w_length + c.w_energy + c.w_safety <= 0.0 {
        return Err(src.invalid(
            format!("{p}.w_length"),
            "at least one of w_length, w_energy, w_safety must be positive",
        ));
    }
    let key = format!("{p}.sample_step_m");
    positive(src, &key, c.sample_step_m)?;
    at_most(
        src,
        &key,
        c.sample_step_m,
        field.cell_size_m,
        "one cell, or the check could step over a cell",
    )?;
    Ok(c)
}

fn resolve_partition(
    src: &Source<'_>,
    r: &PartitionConfig,
) -> Result<PartitionConfig, ScenarioError> {
    if r.max_iterations == 0 || r.max_iterations > 1_000_000 {
        return Err(src.invalid(
            "planner.partition.max_iterations",
            format!("must be between 1 and 1000000, got {}", r.max_iterations),
        ));
    }
    let t = r.imbalance_tolerance;
    check(
        src,
        "planner.partition.imbalance_tolerance",
        t,
        t.is_finite() && t >= 1.0,
        "must be a ratio of at least 1 (largest region's work over the smallest's)",
    )?;
    Ok(r.clone())
}

fn resolve_transport(
    src: &Source<'_>,
    t: &TransportConfig,
) -> Result<TransportConfig, ScenarioError> {
    if let Some(id) = &t.fleet_id {
        let ok = !id.is_empty()
            && id.len() <= 64
            && id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok {
            return Err(src.invalid(
                "transport.fleet_id",
                format!(
                    "must be 1 to 64 letters, digits, `_` or `-` (it becomes a topic name chunk), got {id:?}"
                ),
            ));
        }
    }
    Ok(t.clone())
}

fn check_starts(
    src: &Source<'_>,
    starts: &[XY],
    scenario: &Scenario,
    occupied_at_0: &field_model::Grid,
    extent: Extent,
) -> Result<(), ScenarioError> {
    let count = scenario.fleet.count;
    if starts.len() != count {
        return Err(src.invalid(
            "fleet.starts",
            format!(
                "has {} starts but fleet.count is {count}: give one [x, y] per UAV, or leave starts out to place them along the south edge",
                starts.len()
            ),
        ));
    }
    let mut cells = Vec::with_capacity(count);
    for (i, &xy) in starts.iter().enumerate() {
        let key = format!("fleet.starts[{i}]");
        if !finite_xy(xy) || !extent.contains_in_cells(point(xy)) {
            return Err(src.invalid(
                key,
                format!(
                    "start {} m is outside the field [0, {}) x [0, {}) m",
                    fmt_xy(xy),
                    extent.width_m,
                    extent.height_m
                ),
            ));
        }
        let Some(c) = scenario.known_base.cell_at(point(xy)) else {
            return Err(src.invalid(key, format!("start {} m is outside the grid", fmt_xy(xy))));
        };
        if !occupied_at_0.is_free(c) {
            return Err(src.invalid(
                key,
                format!(
                    "start {} m is inside {}",
                    fmt_xy(xy),
                    world::blocker(scenario, c)
                ),
            ));
        }
        if let Some(j) = cells.iter().position(|&d| d == c) {
            return Err(src.invalid(
                key,
                format!(
                    "UAVs {j} and {i} would start in the same cell ({}, {})",
                    c.x, c.y
                ),
            ));
        }
        cells.push(c);
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn check_raster_budget(
    src: &Source<'_>,
    extent: Extent,
    cell: f64,
    obstacles: &[Obstacle],
    hidden: &[Obstacle],
    zones: &[Zone],
    crops: &[Event<CropZone>],
    equipment: &[Event<Equipment>],
    obstructions: &[Event<Obstruction>],
) -> Result<(), ScenarioError> {
    let mut total: u64 = 0;
    let mut add = |key: String, shape: &Shape| -> Result<(), ScenarioError> {
        total = total.saturating_add(raster_work(shape, Some(extent), cell));
        if total > MAX_RASTER_WORK {
            return Err(src.invalid(
                key,
                format!(
                    "rasterising the shapes up to here takes over {MAX_RASTER_WORK} cell tests; use fewer polygon points, fewer copies or larger cells"
                ),
            ));
        }
        Ok(())
    };
    let key = |section: &str, i: usize, feature: Option<usize>| match feature {
        Some(_) => "field.geojson".to_string(),
        None => format!("{section}[{i}]"),
    };
    for o in obstacles {
        add(key("obstacles", o.entry, o.feature), &o.shape)?;
    }
    for o in hidden {
        add(key("hidden", o.entry, o.feature), &o.shape)?;
    }
    for (i, z) in zones.iter().enumerate() {
        add(key("zones", i, z.feature), &z.shape)?;
    }
    for (i, c) in crops.iter().enumerate() {
        add(format!("crops[{i}]"), &c.event.shape)?;
    }
    for (i, o) in obstructions.iter().enumerate() {
        add(format!("obstructions[{i}]"), &o.event.shape)?;
    }
    let mut sweep: u64 = 0;
    for (i, e) in equipment.iter().enumerate() {
        let work = raster_work(&e.event.footprint, None, cell);
        if work > MAX_FOOTPRINT_WORK {
            return Err(src.invalid(
                format!("equipment[{i}].footprint"),
                format!(
                    "the footprint spans about {work} cell tests, at most {MAX_FOOTPRINT_WORK} (it is rasterised at every step); is it in metres around the reference point?"
                ),
            ));
        }
        if e.known {
            sweep = sweep.saturating_add(sweep_positions(&e.event, cell).saturating_mul(work));
            if sweep > MAX_RASTER_WORK {
                return Err(src.invalid(
                    format!("equipment[{i}].route"),
                    format!(
                        "the coordinator sweeps known footprints along their routes every half cell, and up to here that takes over {MAX_RASTER_WORK} cell tests; use a shorter route, a smaller footprint or larger cells"
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Footprint positions the coordinator's uncertainty map rasterises along a known
/// equipment's route: every half cell along each leg, both ends included (and the leg
/// back to the first point for a loop).
fn sweep_positions(e: &Equipment, cell: f64) -> u64 {
    let step = cell / 2.0;
    let closing = match (e.repeat, e.route.first(), e.route.last()) {
        (Repeat::Loop, Some(&first), Some(&last)) => Some([last, first]),
        _ => None,
    };
    let legs = e.route.windows(2).map(|w| [w[0], w[1]]).chain(closing);
    legs.map(|[a, b]| ((b - a).norm() / step).ceil().max(1.0) as u64 + 1)
        .fold(0, u64::saturating_add)
}
