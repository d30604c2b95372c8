//! The scenario file exactly as written: what serde reads before validation.
//!
//! Every table denies unknown keys, so a typo fails with its key named. Optional keys
//! whose default depends on other keys (the fleet's safety margin, the ID*'s
//! thresholds) are `Option` here and resolved in `resolve.rs`.

use crate::config::{EgaConfig, Environment, PartitionConfig, RefineConfig, TransportConfig};
use serde::Deserialize;

/// A point `[x, y]` in metres.
pub(crate) type XY = [f64; 2];

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawScenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub seed: u64,
    pub time_factor: Option<f64>,
    pub field: RawField,
    #[serde(default)]
    pub refine: RefineConfig,
    #[serde(default)]
    pub obstacles: Vec<RawObstacle>,
    #[serde(default)]
    pub hidden: Vec<RawObstacle>,
    #[serde(default)]
    pub zones: Vec<RawZone>,
    #[serde(default)]
    pub crops: Vec<RawCrop>,
    #[serde(default)]
    pub equipment: Vec<RawEquipment>,
    #[serde(default)]
    pub obstructions: Vec<RawObstruction>,
    pub fleet: RawFleet,
    #[serde(default)]
    pub environment: Environment,
    pub mission: RawMission,
    #[serde(default)]
    pub planner: RawPlanner,
    #[serde(default)]
    pub transport: TransportConfig,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawField {
    pub width_m: Option<f64>,
    pub height_m: Option<f64>,
    pub cell_size_m: f64,
    pub occupancy_png: Option<String>,
    pub geojson: Option<String>,
    pub boundary: Option<Vec<XY>>,
    pub geo: Option<RawGeo>,
    pub flight_floor_m: Option<f64>,
}

/// `[field.geo]`: where a field written in metres sits on the earth.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawGeo {
    /// `[lon, lat]` of the projection centre, degrees.
    pub origin: XY,
    /// `[east, north]` of the field's south-west corner from the centre, metres.
    pub offset_m: Option<XY>,
}

/// Which shape the keys beside `shape` describe.
#[derive(Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub(crate) enum ShapeKind {
    Rect,
    Circle,
    Polygon,
}

/// The shape keys every shaped entry shares, borrowed from it.
pub(crate) struct ShapeKeys<'a> {
    pub shape: ShapeKind,
    pub min: Option<XY>,
    pub max: Option<XY>,
    pub center: Option<XY>,
    pub radius: Option<f64>,
    pub points: Option<&'a [XY]>,
}

macro_rules! shape_keys {
    ($t:ty) => {
        impl $t {
            pub(crate) fn shape_keys(&self) -> ShapeKeys<'_> {
                ShapeKeys {
                    shape: self.shape,
                    min: self.min,
                    max: self.max,
                    center: self.center,
                    radius: self.radius,
                    points: self.points.as_deref(),
                }
            }
        }
    };
}

/// `array = { count = [nx, ny], step = [dx, dy] }`: copies of a shape on a lattice.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawArray {
    pub count: [u32; 2],
    pub step: XY,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawObstacle {
    pub name: Option<String>,
    pub shape: ShapeKind,
    pub min: Option<XY>,
    pub max: Option<XY>,
    pub center: Option<XY>,
    pub radius: Option<f64>,
    pub points: Option<Vec<XY>>,
    pub array: Option<RawArray>,
}
shape_keys!(RawObstacle);

#[derive(Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawZoneKind {
    NoFly,
    Interest,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawZone {
    pub name: Option<String>,
    pub kind: RawZoneKind,
    pub weight: Option<f64>,
    pub shape: ShapeKind,
    pub min: Option<XY>,
    pub max: Option<XY>,
    pub center: Option<XY>,
    pub radius: Option<f64>,
    pub points: Option<Vec<XY>>,
}
shape_keys!(RawZone);

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawCrop {
    pub name: Option<String>,
    pub shape: ShapeKind,
    pub min: Option<XY>,
    pub max: Option<XY>,
    pub center: Option<XY>,
    pub radius: Option<f64>,
    pub points: Option<Vec<XY>>,
    pub schedule: Vec<[f64; 2]>,
    pub known: Option<bool>,
}
shape_keys!(RawCrop);

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawFootprint {
    pub shape: ShapeKind,
    pub min: Option<XY>,
    pub max: Option<XY>,
    pub center: Option<XY>,
    pub radius: Option<f64>,
    pub points: Option<Vec<XY>>,
}
shape_keys!(RawFootprint);

#[derive(Deserialize, Debug, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawRepeat {
    #[default]
    Once,
    PingPong,
    Loop,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawEquipment {
    pub name: Option<String>,
    pub footprint: RawFootprint,
    pub route: Vec<XY>,
    pub speed_mps: f64,
    #[serde(default)]
    pub start_s: f64,
    #[serde(default)]
    pub repeat: RawRepeat,
    pub known: Option<bool>,
    pub height_m: Option<f64>,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawObstruction {
    pub name: Option<String>,
    pub shape: ShapeKind,
    pub min: Option<XY>,
    pub max: Option<XY>,
    pub center: Option<XY>,
    pub radius: Option<f64>,
    pub points: Option<Vec<XY>>,
    #[serde(default)]
    pub start_s: f64,
    pub end_s: Option<f64>,
    pub known: Option<bool>,
}
shape_keys!(RawObstruction);

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawFleet {
    pub count: usize,
    pub starts: Option<Vec<XY>>,
    pub cruise_speed_mps: Option<f64>,
    pub max_turn_deg: Option<f64>,
    pub sensor_radius_m: Option<f64>,
    pub swath_width_m: Option<f64>,
    pub battery_wh: Option<f64>,
    pub safety_margin_m: Option<f64>,
    pub altitude_m: Option<f64>,
    pub max_altitude_m: Option<f64>,
    pub climb_rate_mps: Option<f64>,
    #[serde(default)]
    pub energy: crate::config::EnergyParams,
}

#[derive(Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RawMissionKind {
    Coverage,
    PointToPoint,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawMission {
    pub kind: RawMissionKind,
    pub start: Option<XY>,
    pub goal: Option<XY>,
    pub max_sim_s: Option<f64>,
}

#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawPlanner {
    #[serde(default)]
    pub ega: EgaConfig,
    #[serde(default)]
    pub idstar: RawIdStar,
    #[serde(default)]
    pub partition: PartitionConfig,
}

#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawIdStar {
    pub w_length: Option<f64>,
    pub w_energy: Option<f64>,
    pub w_safety: Option<f64>,
    pub safety_k: Option<f64>,
    pub safety_threshold_m: Option<f64>,
    pub delta_per_mps: Option<f64>,
    pub delta_per_wind_mps: Option<f64>,
    pub delta_moving_m: Option<f64>,
    pub separation_radius_m: Option<f64>,
    pub r_safe_w_d: Option<f64>,
    pub r_safe_w_alpha: Option<f64>,
    pub sample_step_m: Option<f64>,
}
