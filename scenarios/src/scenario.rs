//! [`Scenario`]: a loaded, validated scenario file, and the worlds built from it.

use crate::config::{
    Environment, FieldSpec, Fleet, Mission, PlannerConfig, RefineConfig, TransportConfig,
};
use crate::error::{ScenarioError, Source, column_of_offset, line_of_offset};
use crate::geo::GeoReference;
use crate::summary::Summary;
use field_model::dynamic::{CropZone, DynamicField, Equipment, Obstruction};
use field_model::energy::EnergyModel;
use field_model::morphology::RefineParams;
use field_model::{Cell, Grid, Point, Shape};
use serde::Serialize;
use std::path::Path;

/// Largest scenario file read, bytes: scenario files are text a person writes.
pub const MAX_FILE_BYTES: u64 = 16 * 1024 * 1024;

/// A static obstacle, known or hidden, in field-frame metres.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Obstacle {
    /// Name from the file, or `obstacles[3]`-style when it had none; copies of an
    /// `array` get ` [column, row]` appended.
    pub name: String,
    /// Where it stands.
    pub shape: Shape,
    /// Index of the `[[obstacles]]` (or `[[hidden]]`) entry it came from: an `array`
    /// expands one entry into many obstacles. For an obstacle from `field.geojson`,
    /// the index of its feature there.
    pub entry: usize,
    /// `Some(i)` when it came from feature `i` of `field.geojson` (the boundary's
    /// holes come from the boundary feature).
    pub feature: Option<usize>,
}

/// What a zone means.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum ZoneKind {
    /// No flight: its cells are obstacles in the occupancy and flagged in the no-fly
    /// layer.
    NoFly,
    /// Marked for close monitoring: its cells get this weight in the interest layer
    /// (1 is ordinary).
    Interest {
        /// Interest weight, positive.
        weight: f64,
    },
}

/// A no-fly or interest zone.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Zone {
    /// Name from the file, or `zones[2]`-style.
    pub name: String,
    /// No-fly or interest.
    pub kind: ZoneKind,
    /// Where.
    pub shape: Shape,
    /// `Some(i)` when it came from feature `i` of `field.geojson`.
    pub feature: Option<usize>,
}

/// A dynamic event and whether the coordinator's field knows it in advance.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Event<T> {
    /// `true`: in both the known and the true field. `false`: only in the true world,
    /// for the agents to discover by sensing.
    pub known: bool,
    /// The event itself, as field_model models it.
    pub event: T,
}

/// A loaded, validated scenario: the field, its obstacles and events, the fleet, the
/// mission and the planners' parameters.
///
/// Build the two worlds with [`Scenario::known_field`] (what the coordinator starts
/// from) and [`Scenario::true_field`] (what the simulator flies in). Both share one
/// rasterisation of the static field, so the hidden obstacles and unknown events are
/// the only difference between them.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub(crate) origin: String,
    pub(crate) text: String,
    pub(crate) name: String,
    pub(crate) description: String,
    pub(crate) seed: u64,
    pub(crate) time_factor: f64,
    pub(crate) field: FieldSpec,
    pub(crate) refine: RefineConfig,
    pub(crate) obstacles: Vec<Obstacle>,
    pub(crate) hidden: Vec<Obstacle>,
    pub(crate) zones: Vec<Zone>,
    pub(crate) crops: Vec<Event<CropZone>>,
    pub(crate) equipment: Vec<Event<Equipment>>,
    pub(crate) obstructions: Vec<Event<Obstruction>>,
    pub(crate) fleet: Fleet,
    pub(crate) environment: Environment,
    pub(crate) mission: Mission,
    pub(crate) planner: PlannerConfig,
    pub(crate) transport: TransportConfig,
    /// The static field the coordinator knows: picture, obstacles, no-fly zones, layers.
    pub(crate) known_base: Grid,
    /// Cells of hidden obstacles, row-major, without duplicates.
    pub(crate) hidden_cells: Vec<Cell>,
    /// Where the field frame sits on the earth, when the file says (`[field.geo]`)
    /// or the field came from `field.geojson`.
    pub(crate) geo: Option<GeoReference>,
    /// The field boundary, metres; cells outside it are obstacles.
    pub(crate) boundary: Option<Vec<Point>>,
}

impl Scenario {
    /// Reads and validates the scenario file at `path`. A relative `occupancy_png` or
    /// `geojson` is resolved against the file's folder.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let too_big = |len: u64| ScenarioError::Read {
            file: file.clone(),
            source: std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("the file has {len} bytes; a scenario file has at most {MAX_FILE_BYTES}"),
            ),
        };
        let meta = std::fs::metadata(path).map_err(|source| ScenarioError::Read {
            file: file.clone(),
            source,
        })?;
        if meta.len() > MAX_FILE_BYTES {
            return Err(too_big(meta.len()));
        }
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            file: file.clone(),
            source,
        })?;
        Self::parse(&text, &file)
    }

    /// Parses and validates scenario text. `origin` names the file in errors (usually
    /// its path); a relative `occupancy_png` or `geojson` is resolved against
    /// `origin`'s folder (the current directory when `origin` has none).
    pub fn parse(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let base_dir = Path::new(origin)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        Self::parse_in(text, origin, &base_dir)
    }

    /// Like [`Scenario::parse`], with relative picture and GeoJSON paths resolved
    /// against `base_dir` instead of `origin`'s folder.
    pub fn parse_in(text: &str, origin: &str, base_dir: &Path) -> Result<Scenario, ScenarioError> {
        if text.len() as u64 > MAX_FILE_BYTES {
            return Err(ScenarioError::Read {
                file: origin.to_string(),
                source: std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!(
                        "the text has {} bytes; a scenario file has at most {MAX_FILE_BYTES}",
                        text.len()
                    ),
                ),
            });
        }
        let doc = toml::de::DeTable::parse(text).map_err(|e| {
            let offset = e.span().map(|s| s.start);
            ScenarioError::Syntax {
                file: origin.to_string(),
                line: offset.map(|o| line_of_offset(text, o)),
                column: offset.map(|o| column_of_offset(text, o)),
                message: e.message().to_string(),
            }
        })?;
        let src = Source::new(origin, text, &doc);
        let raw: crate::file::RawScenario =
            serde_path_to_error::deserialize(toml::de::Deserializer::from(doc.clone()))
                .map_err(|e| src.serde_error(e))?;
        crate::resolve::resolve(raw, &src, text, base_dir)
    }

    /// The file name errors and summaries use.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// The scenario's text as read (for recording alongside a flight).
    pub fn text(&self) -> &str {
        &self.text
    }

    /// Short name (`name`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// What the scenario shows (`description`).
    pub fn description(&self) -> &str {
        &self.description
    }

    /// The planners' seed (`seed`): same seed and inputs give the same routes.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Simulated seconds per wall second (`time_factor`).
    pub fn time_factor(&self) -> f64 {
        self.time_factor
    }

    /// The grid: size, cell size, flight floor.
    pub fn field(&self) -> &FieldSpec {
        &self.field
    }

    /// Where the field frame sits on the earth: from `[field.geo]`, or computed for a
    /// field from `field.geojson`. `None` for a field in local metres only.
    pub fn geo(&self) -> Option<&GeoReference> {
        self.geo.as_ref()
    }

    /// The field boundary polygon, field-frame metres (`field.boundary`, or the
    /// boundary feature of `field.geojson`); cells outside it are obstacles of the
    /// known base. `None` when the whole rectangle is the field.
    pub fn boundary(&self) -> Option<&[Point]> {
        self.boundary.as_deref()
    }

    /// `[refine]` as written; see [`Scenario::refine_params`] for the full set.
    pub fn refine(&self) -> &RefineConfig {
        &self.refine
    }

    /// The morphology parameters of G -> G' (`field_model::morphology::refine`):
    /// `[refine]` plus a dilation radius that keeps every point of every free G' cell
    /// at least the fleet's safety margin from every obstacle square
    /// ([`RefineParams::dilation_for_cell_clearance`]), so any route that stays in
    /// free G' cells keeps the margin exactly (docs/CONVENTIONS.md).
    pub fn refine_params(&self) -> RefineParams {
        RefineParams {
            speck_radius_m: self.refine.speck_radius_m,
            gap_radius_m: self.refine.gap_radius_m,
            safety_margin_m: RefineParams::dilation_for_cell_clearance(
                self.fleet.safety_margin_m,
                self.field.cell_size_m,
            ),
        }
    }

    /// Static obstacles the coordinator knows, `array`s expanded.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Static obstacles only the true world has.
    pub fn hidden(&self) -> &[Obstacle] {
        &self.hidden
    }

    /// No-fly and interest zones.
    pub fn zones(&self) -> &[Zone] {
        &self.zones
    }

    /// Crop zones with growth schedules.
    pub fn crops(&self) -> &[Event<CropZone>] {
        &self.crops
    }

    /// Moving equipment.
    pub fn equipment(&self) -> &[Event<Equipment>] {
        &self.equipment
    }

    /// Temporary obstructions.
    pub fn obstructions(&self) -> &[Event<Obstruction>] {
        &self.obstructions
    }

    /// The fleet, with one start per UAV.
    pub fn fleet(&self) -> &Fleet {
        &self.fleet
    }

    /// The same scenario flown by only the first `n` UAVs of its fleet (`n` at least
    /// 1 and at most the fleet's count; other values leave the fleet unchanged).
    pub fn with_fleet_size(mut self, n: usize) -> Self {
        if n >= 1 && n <= self.fleet.starts.len() {
            self.fleet.count = n;
            self.fleet.starts.truncate(n);
        }
        self
    }

    /// Wind.
    pub fn environment(&self) -> &Environment {
        &self.environment
    }

    /// The job and its deadline.
    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    /// EGA, ID* and partition parameters.
    pub fn planner(&self) -> &PlannerConfig {
        &self.planner
    }

    /// Bus backend and fleet id.
    pub fn transport(&self) -> &TransportConfig {
        &self.transport
    }

    /// The field_model energy model: `[fleet.energy]`, the cruise speed and the wind.
    pub fn energy_model(&self) -> EnergyModel {
        let e = &self.fleet.energy;
        EnergyModel {
            cruise_j_per_m: e.cruise_j_per_m,
            induced_fraction: e.induced_fraction,
            cruise_speed_mps: self.fleet.cruise_speed_mps,
            turn_j: e.turn_j,
            climb_j_per_m: e.climb_j_per_m,
            wind_mps: self.environment.wind(),
        }
    }

    /// The static grid the coordinator knows (picture, obstacles, no-fly zones,
    /// interest and no-fly layers), without events.
    pub fn known_base(&self) -> &Grid {
        &self.known_base
    }

    /// The cells of the hidden obstacles, row-major.
    pub fn hidden_cells(&self) -> &[Cell] {
        &self.hidden_cells
    }

    /// The field the coordinator starts from: static obstacles and no-fly zones in
    /// the base, and the events marked `known`.
    pub fn known_field(&self) -> DynamicField {
        let mut f = DynamicField::new(self.known_base.clone(), self.field.flight_floor_m);
        f.crops = known(&self.crops);
        f.equipment = known(&self.equipment);
        f.obstructions = known(&self.obstructions);
        f
    }

    /// The world the simulator flies in: the known base plus the hidden obstacles,
    /// and every event.
    pub fn true_field(&self) -> DynamicField {
        let mut base = self.known_base.clone();
        for &c in &self.hidden_cells {
            base.set_obstacle(c, true);
        }
        let mut f = DynamicField::new(base, self.field.flight_floor_m);
        f.crops = self.crops.iter().map(|e| e.event.clone()).collect();
        f.equipment = self.equipment.iter().map(|e| e.event.clone()).collect();
        f.obstructions = self.obstructions.iter().map(|e| e.event.clone()).collect();
        f
    }

    /// Key figures for `agrifleet check`: grid, free area, obstacles, events, fleet,
    /// mission and the coverage lower bound. Its `Display` is the printed summary.
    pub fn summary(&self) -> Summary {
        Summary::of(self)
    }
}

fn known<T: Clone>(events: &[Event<T>]) -> Vec<T> {
    events
        .iter()
        .filter(|e| e.known)
        .map(|e| e.event.clone())
        .collect()
}
