//! The key figures of a scenario, as `agrifleet check SCENARIO` prints them.

use crate::config::MissionKind;
use crate::scenario::{Event, Scenario, ZoneKind};
use field_model::Point;
use field_model::energy::{coverage_lower_bound_m, free_area_m2};
use std::fmt;

/// How many events of one kind, and how many of them the coordinator knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EventCount {
    /// All of them.
    pub total: usize,
    /// Those marked `known`.
    pub known: usize,
}

impl EventCount {
    fn of<T>(events: &[Event<T>]) -> Self {
        Self {
            total: events.len(),
            known: events.iter().filter(|e| e.known).count(),
        }
    }
}

/// Key figures of a scenario. Free figures are at t = 0 (events present then count
/// as obstacles); "known" is the coordinator's field, "true" the simulated world.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// Scenario name.
    pub name: String,
    /// The file it came from.
    pub origin: String,
    /// Columns.
    pub width_cells: u32,
    /// Rows.
    pub height_cells: u32,
    /// Cell edge, metres.
    pub cell_size_m: f64,
    /// Extent east, metres.
    pub width_m: f64,
    /// Extent north, metres.
    pub height_m: f64,
    /// The field frame: [`GeoReference::describe`](crate::GeoReference::describe), or
    /// `local metres (no geo reference)`.
    pub frame: String,
    /// Points of the field boundary, when there is one.
    pub boundary_points: Option<usize>,
    /// Where the boundary came from: `field.boundary` or `field.geojson`.
    pub boundary_from: Option<&'static str>,
    /// Cells outside the boundary (obstacles of the known base); 0 without one.
    pub cells_outside_boundary: usize,
    /// Free cells of the known field at t = 0.
    pub known_free_cells: usize,
    /// Free cells of the true world at t = 0.
    pub true_free_cells: usize,
    /// Free area of the known field at t = 0, m^2.
    pub known_free_area_m2: f64,
    /// Free area of the true world at t = 0, m^2.
    pub true_free_area_m2: f64,
    /// Static obstacles (after `array` expansion).
    pub obstacles: usize,
    /// Hidden obstacles.
    pub hidden: usize,
    /// No-fly zones.
    pub no_fly_zones: usize,
    /// Interest zones.
    pub interest_zones: usize,
    /// Crop zones.
    pub crops: EventCount,
    /// Moving equipment.
    pub equipment: EventCount,
    /// Temporary obstructions.
    pub obstructions: EventCount,
    /// UAV starts, metres, one per UAV.
    pub starts: Vec<Point>,
    /// Whether the starts came from the file.
    pub starts_given: bool,
    /// Cruise speed, m/s.
    pub cruise_speed_mps: f64,
    /// Swath width, metres.
    pub swath_width_m: f64,
    /// Sensor radius, metres.
    pub sensor_radius_m: f64,
    /// Safety margin, metres.
    pub safety_margin_m: f64,
    /// Turn limit, degrees.
    pub max_turn_deg: f64,
    /// `coverage` or `point_to_point`.
    pub mission_kind: &'static str,
    /// Start and goal of a point-to-point mission.
    pub start_goal: Option<(Point, Point)>,
    /// Mission deadline, simulated seconds.
    pub max_sim_s: f64,
    /// Simulated seconds per wall second.
    pub time_factor: f64,
    /// Coverage lower bound, metres: known free area / swath width. No fleet covers
    /// the field with less route in total.
    pub coverage_lower_bound_m: f64,
    /// Point-to-point lower bound, metres: the straight line from start to goal.
    pub straight_line_m: Option<f64>,
    /// Transport backend name.
    pub transport: &'static str,
}

impl Summary {
    pub(crate) fn of(s: &Scenario) -> Summary {
        let known = s.known_field().occupancy_at(0.0);
        let truth = s.true_field().occupancy_at(0.0);
        let known_area = free_area_m2(&known);
        let f = s.field();
        let fleet = s.fleet();
        let start_goal = match s.mission().kind {
            MissionKind::PointToPoint { start, goal } => Some((start, goal)),
            MissionKind::Coverage => None,
        };
        Summary {
            name: s.name().to_string(),
            origin: s.origin().to_string(),
            width_cells: f.width_cells,
            height_cells: f.height_cells,
            cell_size_m: f.cell_size_m,
            width_m: f.width_m(),
            height_m: f.height_m(),
            frame: s.geo().map_or_else(
                || "local metres (no geo reference)".to_string(),
                |g| g.describe(),
            ),
            boundary_points: s.boundary().map(<[Point]>::len),
            boundary_from: s.boundary().map(|_| {
                if f.geojson.is_some() {
                    "field.geojson"
                } else {
                    "field.boundary"
                }
            }),
            cells_outside_boundary: s.boundary().map_or(0, |b| {
                crate::boundary::outside_cells(s.known_base(), b).len()
            }),
            known_free_cells: known.free_count(),
            true_free_cells: truth.free_count(),
            known_free_area_m2: known_area,
            true_free_area_m2: free_area_m2(&truth),
            obstacles: s.obstacles().len(),
            hidden: s.hidden().len(),
            no_fly_zones: s
                .zones()
                .iter()
                .filter(|z| z.kind == ZoneKind::NoFly)
                .count(),
            interest_zones: s
                .zones()
                .iter()
                .filter(|z| matches!(z.kind, ZoneKind::Interest { .. }))
                .count(),
            crops: EventCount::of(s.crops()),
            equipment: EventCount::of(s.equipment()),
            obstructions: EventCount::of(s.obstructions()),
            starts: fleet.starts.clone(),
            starts_given: fleet.starts_given,
            cruise_speed_mps: fleet.cruise_speed_mps,
            swath_width_m: fleet.swath_width_m,
            sensor_radius_m: fleet.sensor_radius_m,
            safety_margin_m: fleet.safety_margin_m,
            max_turn_deg: fleet.max_turn_deg,
            mission_kind: s.mission().kind_name(),
            start_goal,
            max_sim_s: s.mission().max_sim_s,
            time_factor: s.time_factor(),
            coverage_lower_bound_m: coverage_lower_bound_m(known_area, fleet.swath_width_m),
            straight_line_m: start_goal.map(|(a, b)| (b - a).norm()),
            transport: s.transport().kind.name(),
        }
    }

    /// Free fraction of the known field at t = 0.
    pub fn known_free_fraction(&self) -> f64 {
        self.known_free_cells as f64 / (self.width_cells as f64 * self.height_cells as f64)
    }

    /// Free fraction of the true world at t = 0.
    pub fn true_free_fraction(&self) -> f64 {
        self.true_free_cells as f64 / (self.width_cells as f64 * self.height_cells as f64)
    }
}

/// `1 234.5 m` or `12.35 km`.
fn length(m: f64) -> String {
    if m.abs() >= 10_000.0 {
        format!("{:.2} km", m / 1000.0)
    } else {
        format!("{} m", trim(m))
    }
}

/// `9 600 m2 (0.96 ha)` or `81.00 km2` for large areas.
fn area(m2: f64) -> String {
    if m2 >= 1e7 {
        format!("{:.2} km2", m2 / 1e6)
    } else {
        format!("{} m2 ({:.2} ha)", trim(m2), m2 / 1e4)
    }
}

/// A number without trailing zeros, at most 2 decimals.
fn trim(v: f64) -> String {
    let s = format!("{v:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

fn events(c: EventCount) -> String {
    format!("{} ({} known)", c.total, c.known)
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "scenario    {} ({})", self.name, self.origin)?;
        writeln!(
            f,
            "grid        {} x {} cells of {} = {} x {} ({} cells)",
            self.width_cells,
            self.height_cells,
            length(self.cell_size_m),
            length(self.width_m),
            length(self.height_m),
            self.width_cells as u64 * self.height_cells as u64
        )?;
        writeln!(f, "frame       {}", self.frame)?;
        if let (Some(n), Some(from)) = (self.boundary_points, self.boundary_from) {
            writeln!(
                f,
                "boundary    {n} points from {from}; {} cells outside it",
                self.cells_outside_boundary
            )?;
        }
        writeln!(
            f,
            "free area   known {} = {:.1} %, true {} = {:.1} % (at t = 0)",
            area(self.known_free_area_m2),
            100.0 * self.known_free_fraction(),
            area(self.true_free_area_m2),
            100.0 * self.true_free_fraction()
        )?;
        writeln!(
            f,
            "obstacles   {} static, {} hidden; zones: {} no-fly, {} interest",
            self.obstacles, self.hidden, self.no_fly_zones, self.interest_zones
        )?;
        writeln!(
            f,
            "events      crops {}, equipment {}, obstructions {}",
            events(self.crops),
            events(self.equipment),
            events(self.obstructions)
        )?;
        writeln!(
            f,
            "fleet       {} UAV{} at {} m/s, swath {}, sensor {}, margin {}, max turn {} deg",
            self.starts.len(),
            if self.starts.len() == 1 { "" } else { "s" },
            trim(self.cruise_speed_mps),
            length(self.swath_width_m),
            length(self.sensor_radius_m),
            length(self.safety_margin_m),
            trim(self.max_turn_deg)
        )?;
        let origin = match (self.starts_given, self.start_goal.is_some()) {
            (true, _) => "from fleet.starts",
            (false, true) => "at mission.start",
            (false, false) => "placed along the south edge",
        };
        writeln!(f, "starts      {origin}:")?;
        for (i, p) in self.starts.iter().enumerate() {
            writeln!(f, "            uav {i:<3} ({}, {}) m", trim(p.x), trim(p.y))?;
        }
        match self.start_goal {
            Some((a, b)) => writeln!(
                f,
                "mission     point_to_point from ({}, {}) m to ({}, {}) m, max {} s simulated, time factor {}",
                trim(a.x),
                trim(a.y),
                trim(b.x),
                trim(b.y),
                trim(self.max_sim_s),
                trim(self.time_factor)
            )?,
            None => writeln!(
                f,
                "mission     coverage, max {} s simulated, time factor {}",
                trim(self.max_sim_s),
                trim(self.time_factor)
            )?,
        }
        match self.straight_line_m {
            Some(d) => writeln!(
                f,
                "lower bound route >= {} (straight line from start to goal)",
                length(d)
            )?,
            None => writeln!(
                f,
                "lower bound coverage route >= {} in total (known free area / swath width)",
                length(self.coverage_lower_bound_m)
            )?,
        }
        write!(f, "transport   {}", self.transport)
    }
}
