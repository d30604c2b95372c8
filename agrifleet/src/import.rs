//! `agrifleet import FIELD.geojson --out field.toml`: a field drawn on a map (a
//! GeoJSON FeatureCollection in WGS84 lon/lat) written as a scenario in local
//! metres, to edit: its size, `[field.geo]`, `boundary`, the obstacles, hidden
//! obstacles and zones as polygons and circles rounded to the millimetre, a coverage
//! mission and a fleet whose starts the loader places.

use crate::cli::ImportArgs;
use anyhow::{Context, Result, bail};
use field_model::{Cell, Grid, Point, Shape};
use scenarios::{GeoFeatureKind, GeoField, Scenario, ZoneKind};
use serde::Serialize;
use std::collections::VecDeque;
use std::process::ExitCode;

/// The scenario file as written: the keys of scenarios/README.md, in file order.
#[derive(Serialize)]
struct ScenarioFile {
    name: String,
    description: String,
    field: FieldTable,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    obstacles: Vec<ShapeEntry>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    hidden: Vec<ShapeEntry>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    zones: Vec<ZoneEntry>,
    fleet: FleetTable,
    mission: MissionTable,
}

#[derive(Serialize)]
struct FieldTable {
    width_m: f64,
    height_m: f64,
    cell_size_m: f64,
    boundary: Vec<[f64; 2]>,
    geo: GeoTable,
}

#[derive(Serialize)]
struct GeoTable {
    origin: [f64; 2],
    offset_m: [f64; 2],
}

/// `shape` and the keys that shape needs.
#[derive(Serialize)]
struct ShapeKeys {
    shape: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    min: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    max: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    center: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    radius: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    points: Option<Vec<[f64; 2]>>,
}

#[derive(Serialize)]
struct ShapeEntry {
    name: String,
    #[serde(flatten)]
    shape: ShapeKeys,
}

#[derive(Serialize)]
struct ZoneEntry {
    name: String,
    kind: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    weight: Option<f64>,
    #[serde(flatten)]
    shape: ShapeKeys,
}

#[derive(Serialize)]
struct FleetTable {
    count: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    starts: Option<Vec<[f64; 2]>>,
    max_turn_deg: f64,
    swath_width_m: f64,
}

#[derive(Serialize)]
struct MissionTable {
    kind: &'static str,
}

/// Metres rounded to the millimetre.
fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// The field rectangle shapes are rounded into.
#[derive(Clone, Copy)]
struct Extent {
    width_m: f64,
    height_m: f64,
}

impl Extent {
    /// A point rounded to the millimetre and kept inside the field (rounding must not
    /// push a vertex on the edge past it).
    fn round(&self, p: Point) -> [f64; 2] {
        [
            mm(p.x).clamp(0.0, self.width_m),
            mm(p.y).clamp(0.0, self.height_m),
        ]
    }

    /// A ring rounded to the millimetre, without the repeats rounding may make.
    fn ring(&self, points: &[Point]) -> Vec<[f64; 2]> {
        let mut out: Vec<[f64; 2]> = Vec::with_capacity(points.len());
        for &p in points {
            let q = self.round(p);
            if out.last() != Some(&q) {
                out.push(q);
            }
        }
        if out.len() > 1 && out.first() == out.last() {
            out.pop();
        }
        out
    }

    fn shape(&self, shape: &Shape) -> ShapeKeys {
        let none = ShapeKeys {
            shape: "",
            min: None,
            max: None,
            center: None,
            radius: None,
            points: None,
        };
        match shape {
            Shape::Rect { min, max } => ShapeKeys {
                shape: "rect",
                min: Some(self.round(*min)),
                max: Some(self.round(*max)),
                ..none
            },
            Shape::Circle { center, radius } => {
                let c = self.round(*center);
                // Rounded down to the millimetre and kept inside the field.
                let room = c[0]
                    .min(c[1])
                    .min(self.width_m - c[0])
                    .min(self.height_m - c[1]);
                let r = (radius.min(room) * 1000.0).floor() / 1000.0;
                ShapeKeys {
                    shape: "circle",
                    center: Some(c),
                    radius: Some(r),
                    ..none
                }
            }
            Shape::Polygon { points } => ShapeKeys {
                shape: "polygon",
                points: Some(self.ring(points)),
                ..none
            },
        }
    }
}

/// Shapes of each kind, for the report.
#[derive(Default)]
struct Counts {
    obstacles: usize,
    holes: usize,
    hidden: usize,
    no_fly: usize,
    interest: usize,
}

impl Counts {
    /// The features in words, for the scenario's description and the summary.
    fn describe(&self, boundary_name: &str) -> String {
        format!(
            "boundary '{boundary_name}'; obstacles {} (of them {} the boundary's holes), hidden {}, no-fly zones {}, interest zones {}",
            self.obstacles, self.holes, self.hidden, self.no_fly, self.interest
        )
    }
}

/// The scenario for `field`: its entries and what they count.
fn scenario_file(field: &GeoField, name: &str, args: &ImportArgs) -> (ScenarioFile, Counts) {
    let cell = args.cell_size_m;
    let (wc, hc) = field.grid_cells(cell);
    let extent = Extent {
        width_m: wc as f64 * cell,
        height_m: hc as f64 * cell,
    };
    let mut file = ScenarioFile {
        name: name.to_string(),
        description: String::new(),
        field: FieldTable {
            width_m: extent.width_m,
            height_m: extent.height_m,
            cell_size_m: cell,
            boundary: extent.ring(&field.boundary),
            geo: GeoTable {
                origin: [
                    field.reference.origin_lon_deg,
                    field.reference.origin_lat_deg,
                ],
                offset_m: [field.reference.east_m, field.reference.north_m],
            },
        },
        obstacles: Vec::new(),
        hidden: Vec::new(),
        zones: Vec::new(),
        fleet: FleetTable {
            count: args.uavs,
            starts: None,
            max_turn_deg: 90.0,
            swath_width_m: args.swath_m,
        },
        mission: MissionTable { kind: "coverage" },
    };
    let mut counts = Counts::default();
    for f in &field.features {
        let entry = || ShapeEntry {
            name: f.name.clone(),
            shape: extent.shape(&f.shape),
        };
        match f.kind {
            GeoFeatureKind::Obstacle => {
                if f.feature == field.boundary_feature {
                    counts.holes += 1;
                }
                counts.obstacles += 1;
                file.obstacles.push(entry());
            }
            GeoFeatureKind::Hidden => {
                counts.hidden += 1;
                file.hidden.push(entry());
            }
            GeoFeatureKind::Zone(kind) => {
                let (name, weight) = match kind {
                    ZoneKind::NoFly => {
                        counts.no_fly += 1;
                        ("no_fly", None)
                    }
                    ZoneKind::Interest { weight } => {
                        counts.interest += 1;
                        ("interest", Some(weight))
                    }
                };
                file.zones.push(ZoneEntry {
                    name: f.name.clone(),
                    kind: name,
                    weight,
                    shape: extent.shape(&f.shape),
                });
            }
        }
    }
    file.description = format!(
        "Imported from {}: {}.",
        file_name(field),
        counts.describe(&field.boundary_name)
    );
    (file, counts)
}

fn file_name(field: &GeoField) -> String {
    field.path.file_name().map_or_else(
        || field.path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// One start per UAV, free in G' (the refined grid the planner flies: dilated by the
/// safety margin, so stricter than the loader's placement near a boundary) and in the
/// true world at t = 0, all in G''s largest 4-connected free region so every UAV
/// reaches the same cells, and at least twice the separation radius from each other
/// (on a slanted south edge the loader packs them into the few free cells of one
/// row): the loader's placement, each moved to the nearest such cell (breadth first
/// from it).
fn starts_free_in_refined_grid(s: &Scenario) -> Result<Vec<[f64; 2]>> {
    let gp = coordinator::fleet::FleetPlanInput::from_scenario(s)
        .and_then(|input| input.refined())
        .context("cannot build the refined grid G' of the imported field")?;
    let truth = s.true_field().occupancy_at(0.0);
    let usable = |c: Cell| gp.is_free(c) && truth.is_free(c);
    let region = largest_region(&gp, &usable);
    let spacing = 2.0 * s.planner().idstar.separation_radius_m;
    let mut starts: Vec<[f64; 2]> = Vec::with_capacity(s.fleet().starts.len());
    for (uav, p) in s.fleet().starts.iter().enumerate() {
        let from = gp.nearest_cell(*p);
        let cell = nearest(&gp, from, |c| {
            let centre = gp.cell_center(c);
            region[gp.index(c)]
                && starts
                    .iter()
                    .all(|o| (o[0] - centre.x).hypot(o[1] - centre.y) >= spacing)
        })
        .with_context(|| {
            format!("no free cell of the refined grid G' is left for UAV {uav} to start in")
        })?;
        let c = gp.cell_center(cell);
        starts.push([c.x, c.y]);
    }
    Ok(starts)
}

fn neighbours(g: &Grid, c: Cell) -> impl Iterator<Item = Cell> + '_ {
    let (x, y) = (c.x as i64, c.y as i64);
    [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)]
        .into_iter()
        .filter_map(|(x, y)| g.checked_cell(x, y))
}

/// Membership of the largest 4-connected region of `usable` cells, by cell index.
fn largest_region(g: &Grid, usable: &dyn Fn(Cell) -> bool) -> Vec<bool> {
    let mut label = vec![u32::MAX; g.len()];
    let (mut best, mut best_size) = (u32::MAX, 0usize);
    let mut queue = VecDeque::new();
    for start in g.cells() {
        if label[g.index(start)] != u32::MAX || !usable(start) {
            continue;
        }
        let id = g.index(start) as u32;
        label[g.index(start)] = id;
        queue.push_back(start);
        let mut size = 0;
        while let Some(c) = queue.pop_front() {
            size += 1;
            for n in neighbours(g, c) {
                let i = g.index(n);
                if label[i] == u32::MAX && usable(n) {
                    label[i] = id;
                    queue.push_back(n);
                }
            }
        }
        if size > best_size {
            (best, best_size) = (id, size);
        }
    }
    label
        .into_iter()
        .map(|l| l == best && l != u32::MAX)
        .collect()
}

/// The first cell breadth first from `from` (over every cell) that is `wanted`.
fn nearest(g: &Grid, from: Cell, wanted: impl Fn(Cell) -> bool) -> Option<Cell> {
    let mut seen = vec![false; g.len()];
    let mut queue = VecDeque::from([from]);
    seen[g.index(from)] = true;
    while let Some(c) = queue.pop_front() {
        if wanted(c) {
            return Some(c);
        }
        for n in neighbours(g, c) {
            if !std::mem::replace(&mut seen[g.index(n)], true) {
                queue.push_back(n);
            }
        }
    }
    None
}

/// Runs `agrifleet import`.
pub fn run(args: &ImportArgs) -> Result<ExitCode> {
    let cell = args.cell_size_m;
    if !(cell.is_finite() && cell > 0.0) {
        bail!("--cell-size-m must be a positive number of metres, got {cell}");
    }
    // What `check` would refuse in the written file, refused before writing it.
    let min_swath = scenarios::MIN_SWATH_CELLS * cell;
    if !(args.swath_m.is_finite() && args.swath_m >= min_swath) {
        bail!(
            "--swath-m {} is under half a cell: with --cell-size-m {cell} it must be at least {min_swath} m",
            args.swath_m
        );
    }
    let field = GeoField::read(&args.geojson)?;
    let name = args
        .geojson
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.trim().is_empty())
        .unwrap_or_else(|| "imported_field".to_string());
    let (mut file, counts) = scenario_file(&field, &name, args);
    let frame = field.reference.describe();
    let out = args.out.display().to_string();
    let render = |file: &ScenarioFile| -> Result<String> {
        let body = toml::to_string(file).context("cannot write the scenario as TOML")?;
        Ok(format!(
            "# {name}: imported from {} by `agrifleet import`.\n\
             #\n\
             # Field frame: {frame}.\n\
             # Metres, x east, y north; the boundary and shapes are rounded to the millimetre.\n\
             # Cells outside `field.boundary` are obstacles; the boundary's holes are [[obstacles]].\n\
             # The starts are the loader's placement along the south edge, each moved to the\n\
             # nearest cell the planner's refined grid G' keeps free.\n\n{body}",
            file_name(&field)
        ))
    };
    let load = |text: &str| {
        Scenario::parse(text, &out).with_context(|| {
            format!(
                "the scenario imported from {} does not load",
                field.path.display()
            )
        })
    };
    // The loader places the starts; the planner needs them free in G' as well.
    let placed = load(&render(&file)?)?;
    file.fleet.starts = Some(starts_free_in_refined_grid(&placed)?);
    let text = render(&file)?;
    let scenario = load(&text)?;
    std::fs::write(&args.out, &text).with_context(|| format!("cannot write {out}"))?;

    let summary = scenario.summary();
    let boundary_area = Shape::Polygon {
        points: field.boundary.clone(),
    }
    .area();
    println!(
        "wrote {out}: scenario '{name}', {} x {} cells of {} m",
        summary.width_cells, summary.height_cells, cell
    );
    println!(
        "area        boundary {:.1} m2 ({:.2} ha); free {:.1} m2 in {} cells",
        boundary_area,
        boundary_area / 1e4,
        summary.known_free_area_m2,
        summary.known_free_cells
    );
    println!("features    {}", counts.describe(&field.boundary_name));
    println!("frame       {frame}");
    println!(
        "fleet       {} UAV{}, swath {} m, starts {}",
        args.uavs,
        if args.uavs == 1 { "" } else { "s" },
        args.swath_m,
        scenario
            .fleet()
            .starts
            .iter()
            .map(|p| format!("({}, {})", p.x, p.y))
            .collect::<Vec<_>>()
            .join(" ")
    );
    Ok(ExitCode::SUCCESS)
}
