//! The plain configuration a scenario carries: field size, fleet, mission, planner,
//! transport. These are values, not behaviour; the coordinator and drone_agent crates
//! map them onto their own parameter types.
//!
//! Every struct here is what a loaded, validated scenario holds: defaults are filled
//! in and ranges have been checked (see `scenarios/README.md` for each key's unit,
//! default and range).

use field_model::{Point, Vector};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The grid the field is rasterised on.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FieldSpec {
    /// Columns (east).
    pub width_cells: u32,
    /// Rows (north).
    pub height_cells: u32,
    /// Cell edge, metres.
    pub cell_size_m: f64,
    /// Crop taller than this blocks flight, metres above ground.
    pub flight_floor_m: f64,
    /// The occupancy picture the grid came from, resolved against the scenario file's
    /// folder, if the field was drawn rather than sized.
    pub occupancy_png: Option<PathBuf>,
    /// The GeoJSON file the field came from (`field.geojson`), resolved against the
    /// scenario file's folder.
    pub geojson: Option<PathBuf>,
}

impl FieldSpec {
    /// Field extent east, metres.
    pub fn width_m(&self) -> f64 {
        self.width_cells as f64 * self.cell_size_m
    }

    /// Field extent north, metres.
    pub fn height_m(&self) -> f64 {
        self.height_cells as f64 * self.cell_size_m
    }
}

/// `[refine]`: the morphology radii that turn G into G' (paper 3.1). The safety
/// margin of the dilation comes from the fleet; `Scenario::refine_params` joins them
/// into `field_model::morphology::RefineParams`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RefineConfig {
    /// Opening radius, metres: obstacle specks smaller than this disc are removed.
    /// Default 0 (off): a pole is small and real, so removing specks is opt-in.
    pub speck_radius_m: f64,
    /// Closing radius, metres: gaps between obstacles narrower than about this disc's
    /// diameter are sealed. Default 1 (as field_model's): a gap under 2 m is narrower
    /// than a spraying UAV's span.
    pub gap_radius_m: f64,
}

impl Default for RefineConfig {
    fn default() -> Self {
        let d = field_model::morphology::RefineParams::default();
        Self {
            speck_radius_m: d.speck_radius_m,
            gap_radius_m: d.gap_radius_m,
        }
    }
}

/// `[fleet.energy]`: the field_model energy model's parameters, without speed and
/// wind (those come from `fleet.cruise_speed_mps` and `[environment]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnergyParams {
    /// Energy per metre of ground track in still air at cruise speed, J/m. Default 25.
    pub cruise_j_per_m: f64,
    /// Share of the per-metre energy that does not depend on airspeed, in [0, 1].
    /// Default 0.6.
    pub induced_fraction: f64,
    /// Turn energy scale, J: a turn by angle `a` costs `turn_j * (1 - cos a)`.
    /// Default 160.
    pub turn_j: f64,
    /// Energy per metre climbed, J/m. Default 80.
    pub climb_j_per_m: f64,
}

impl Default for EnergyParams {
    fn default() -> Self {
        let m = field_model::energy::EnergyModel::default();
        Self {
            cruise_j_per_m: m.cruise_j_per_m,
            induced_fraction: m.induced_fraction,
            turn_j: m.turn_j,
            climb_j_per_m: m.climb_j_per_m,
        }
    }
}

/// `[fleet]`: how many UAVs, where they start, and what each can do.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Fleet {
    /// Number of UAVs, at least 1.
    pub count: usize,
    /// One start per UAV, field-frame metres; always `count` long once loaded (placed
    /// along the south edge when the file gave none).
    pub starts: Vec<Point>,
    /// Whether `starts` came from the file (`false`: placed automatically).
    pub starts_given: bool,
    /// Cruise ground speed, m/s.
    pub cruise_speed_mps: f64,
    /// Largest heading change allowed at any route vertex, degrees, in (0, 180).
    pub max_turn_deg: f64,
    /// Range of the obstacle sensor, metres.
    pub sensor_radius_m: f64,
    /// Width of the ground strip one pass covers, metres.
    pub swath_width_m: f64,
    /// Usable battery energy, watt-hours.
    pub battery_wh: f64,
    /// Clearance every route keeps from every obstacle, metres (also the dilation
    /// radius of G').
    pub safety_margin_m: f64,
    /// Flight altitude above ground, metres.
    pub altitude_m: f64,
    /// Highest altitude a UAV may climb to over moving machinery as a last resort,
    /// metres above ground; `altitude_m` (no climbing) by default.
    pub max_altitude_m: f64,
    /// Climb and descent rate, m/s.
    pub climb_rate_mps: f64,
    /// Energy model parameters.
    pub energy: EnergyParams,
}

impl Fleet {
    /// The turn limit in radians (the paper's pi/6 for 30 degrees).
    pub fn max_turn_rad(&self) -> f64 {
        self.max_turn_deg.to_radians()
    }

    /// Usable battery energy in joules.
    pub fn battery_j(&self) -> f64 {
        self.battery_wh * 3600.0
    }
}

/// `[environment]`: the air the fleet flies in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Environment {
    /// Wind velocity `[east, north]`, m/s, the direction the air moves toward.
    /// Default calm `[0, 0]`; its speed must stay below the cruise speed.
    pub wind_mps: [f64; 2],
}

impl Environment {
    /// The wind as a vector, m/s.
    pub fn wind(&self) -> Vector {
        Vector::new(self.wind_mps[0], self.wind_mps[1])
    }
}

/// What the fleet is asked to do.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum MissionKind {
    /// Cover every reachable free cell (the fleet's job).
    Coverage,
    /// Fly one UAV from `start` to `goal` (the paper's experiment).
    PointToPoint {
        /// Start, field-frame metres.
        start: Point,
        /// Goal, field-frame metres.
        goal: Point,
    },
}

/// `[mission]`: the job and its deadline.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Mission {
    /// Coverage or point to point.
    pub kind: MissionKind,
    /// Simulated seconds after which an unfinished mission has failed.
    pub max_sim_s: f64,
}

impl Mission {
    /// `"coverage"` or `"point_to_point"`, as written in the file.
    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            MissionKind::Coverage => "coverage",
            MissionKind::PointToPoint { .. } => "point_to_point",
        }
    }
}

/// `[planner]`: parameters of the global planner, the local replanner and the region
/// partition.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlannerConfig {
    /// The EGA (paper 3.4, Algorithm 1).
    pub ega: EgaConfig,
    /// The ID* (paper 4, Algorithm 2).
    pub idstar: IdStarConfig,
    /// The balanced region partition that gives each UAV its share of a coverage.
    pub partition: PartitionConfig,
}

/// Weights of the fuzzy fitness (eq. 3.5 with eq. 3.3's interest term):
/// `w1 mu_length + w2 mu_energy + w3 mu_area + w4 mu_interest`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitnessWeights {
    /// w1, weight of the route-length membership. Default 0.4.
    pub length: f64,
    /// w2, weight of the energy membership. Default 0.3.
    pub energy: f64,
    /// w3, weight of the covered-area membership. Default 0.3.
    pub area: f64,
    /// w4, weight of the covered share of the interest zones' weight (eq. 3.3's C).
    /// Default 0.2.
    pub interest: f64,
}

impl Default for FitnessWeights {
    fn default() -> Self {
        Self {
            length: 0.4,
            energy: 0.3,
            area: 0.3,
            interest: 0.2,
        }
    }
}

/// `[planner.ega]`: the Enhanced Genetic Algorithm's parameters (Algorithm 1's inputs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EgaConfig {
    /// PopSize: chromosomes per generation, at least 2. Default 60.
    pub population: usize,
    /// MaxGen: generations before giving up on convergence, at least 1. Default 200.
    pub max_generations: usize,
    /// P_c: initial crossover probability in [0, 1] (the fuzzy controller adapts it).
    /// Default 0.8.
    pub crossover_prob: f64,
    /// P_m: initial mutation probability in [0, 1] (the fuzzy controller adapts it). Default 0.3.
    pub mutation_prob: f64,
    /// epsilon of eq. 3.9: the best quality changing by less than this counts as
    /// converged. Default 1e-4.
    pub convergence_epsilon: f64,
    /// K: generations eq. 3.9 must hold in a row to stop. Default 15.
    pub convergence_generations: usize,
    /// theta of 3.4.5: a gene mutates when its mu_effectiveness exceeds this, in
    /// [0, 1]. Default 0.6.
    pub mutation_threshold: f64,
    /// Best chromosomes copied unchanged into the next generation; less than the
    /// population. Default 2.
    pub elitism: usize,
    /// Fitness weights of eq. 3.5.
    pub weights: FitnessWeights,
    /// alpha of eq. 3.6: weight of the uncertain/moving obstacle membership. Default 0.2.
    pub uncertainty_alpha: f64,
    /// How many sweep directions, evenly spread over 180 degrees, the coverage planner
    /// tries per region, in 1..=180. Default 8 (every 22.5 degrees).
    pub sweep_angles: usize,
    /// Passes of the coverage planner's local search over the GA's best order (or-opt
    /// and 2-opt moves, kept where they improve the fitness), 0 to 1000; 0 flies the
    /// GA's order. Default 0.
    pub local_search: usize,
}

impl Default for EgaConfig {
    fn default() -> Self {
        Self {
            population: 60,
            max_generations: 200,
            crossover_prob: 0.8,
            mutation_prob: 0.3,
            convergence_epsilon: 1e-4,
            convergence_generations: 15,
            mutation_threshold: 0.6,
            elitism: 2,
            weights: FitnessWeights::default(),
            uncertainty_alpha: 0.2,
            sweep_angles: 8,
            local_search: 0,
        }
    }
}

/// `[planner.idstar]`: the Improved D*'s cost, safety and smoothing-check parameters.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IdStarConfig {
    /// w1 of eq. 4.1, per metre of edge length. Default 1.
    pub w_length: f64,
    /// w2 of eq. 4.1, per joule of edge energy. Default 0.04 (a still-air metre's
    /// energy then costs about as much as the metre).
    pub w_energy: f64,
    /// w3 of eq. 4.1, on the safety cost. Default 1.
    pub w_safety: f64,
    /// k of eq. 4.2, `S = k exp(-d)` with `d` the clearance in cells. Default 10.
    pub safety_k: f64,
    /// T of eq. 4.6, metres. Default: the fleet's safety margin.
    pub safety_threshold_m: f64,
    /// Delta growth per m/s of UAV speed, metres per (m/s) = seconds. Default 0.1.
    pub delta_per_mps: f64,
    /// Delta growth per m/s of wind speed, seconds. Default 0.2.
    pub delta_per_wind_mps: f64,
    /// Delta added near a moving obstacle, metres. Default: the safety margin.
    pub delta_moving_m: f64,
    /// Another UAV is an obstacle disc of this radius, metres. Default: twice the
    /// safety margin.
    pub separation_radius_m: f64,
    /// w_d of eq. 4.12, per metre of obstacle distance (dimensionless). Default 0.05.
    pub r_safe_w_d: f64,
    /// w_alpha of eq. 4.12, metres per radian of bearing. Default 0.5.
    pub r_safe_w_alpha: f64,
    /// Sampling step of the post-smoothing collision check, metres, at most one cell.
    /// Default: a quarter cell.
    pub sample_step_m: f64,
}

/// `[planner.partition]`: the balanced geodesic Voronoi partition of the coverage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PartitionConfig {
    /// Balancing rounds before settling, at least 1. Default 200.
    pub max_iterations: usize,
    /// Largest accepted ratio of the biggest region's work to the smallest's, at
    /// least 1. Default 1.02.
    pub imbalance_tolerance: f64,
}

impl Default for PartitionConfig {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            imbalance_tolerance: 1.02,
        }
    }
}

/// Which bus the processes talk over.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TransportKind {
    /// zenoh: across machines, peer mode on loopback by default.
    #[default]
    Zenoh,
    /// iceoryx2: shared memory on one host.
    Iceoryx2,
}

impl TransportKind {
    /// The name as written in the file.
    pub fn name(self) -> &'static str {
        match self {
            TransportKind::Zenoh => "zenoh",
            TransportKind::Iceoryx2 => "iceoryx2",
        }
    }
}

/// `[transport]`: the bus and the fleet's name on it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TransportConfig {
    /// Backend. Default zenoh.
    pub kind: TransportKind,
    /// Fleet id in topic names (`agrifleet/<fleet_id>/...`): letters, digits, `_` and
    /// `-` only. Default none (the CLI picks one).
    pub fleet_id: Option<String>,
}
