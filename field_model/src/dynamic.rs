//! The dynamic field (paper 3.1: "the grid environment G' is designed to be dynamic"):
//! crop growth, moving equipment and temporary obstructions over time.
//!
//! A [`DynamicField`] is a static base grid plus timed events. It answers two
//! questions: what the occupancy is at time `t`, and which cells changed between two
//! times. The coordinator's known field and the simulator's true world are two
//! different `DynamicField`s (the true one holds hidden obstacles and unscheduled
//! events in its base and event lists).

use crate::error::FieldError;
use crate::geometry::{Point, Vector};
use crate::grid::{Cell, Grid};
use crate::shapes::Shape;
use serde::{Deserialize, Serialize};

/// A crop zone whose height follows a schedule; above the flight floor it is an obstacle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CropZone {
    /// Name for logs and errors.
    pub name: String,
    /// Where the crop grows.
    pub shape: Shape,
    /// `(time_s, height_m)` pairs, strictly increasing in time; height is linear in
    /// between and held constant before the first and after the last.
    pub schedule: Vec<(f64, f64)>,
}

impl CropZone {
    /// Crop height at time `t`, metres.
    pub fn height_at(&self, t: f64) -> f64 {
        let s = &self.schedule;
        match s.iter().position(|&(ts, _)| ts > t) {
            None => s.last().map_or(0.0, |p| p.1),
            Some(0) => s[0].1,
            Some(i) => {
                let (t0, h0) = s[i - 1];
                let (t1, h1) = s[i];
                h0 + (h1 - h0) * (t - t0) / (t1 - t0)
            }
        }
    }

    /// Times at which the crop crosses `floor_m`, in order (where it becomes or stops
    /// being an obstacle).
    pub fn crossings(&self, floor_m: f64) -> Vec<f64> {
        let mut out = Vec::new();
        for w in self.schedule.windows(2) {
            let ((t0, h0), (t1, h1)) = (w[0], w[1]);
            if (h0 > floor_m) != (h1 > floor_m) && h1 != h0 {
                out.push(t0 + (floor_m - h0) / (h1 - h0) * (t1 - t0));
            }
        }
        out
    }
}

/// How moving equipment repeats its route.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Repeat {
    /// Drives the route once, then leaves the field.
    #[default]
    Once,
    /// Drives the route and back, forever.
    PingPong,
    /// Drives the route closed back to its first point, forever.
    Loop,
}

/// Moving equipment: a footprint carried along a polyline at constant speed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Equipment {
    /// Name for logs and errors.
    pub name: String,
    /// Footprint relative to the equipment's reference point (e.g. a circle centred at
    /// the origin, or a rectangle around it).
    pub footprint: Shape,
    /// Route of the reference point, at least two points, metres.
    pub route: Vec<Point>,
    /// Ground speed, m/s, positive.
    pub speed_mps: f64,
    /// Time it enters the field at the route's first point, seconds. Before that it is
    /// absent.
    pub start_s: f64,
    /// Repetition.
    pub repeat: Repeat,
    /// Height of its top above the ground, metres; `None` when unknown, which the
    /// fleet takes as taller than any altitude a UAV may climb to.
    #[serde(default)]
    pub height_m: Option<f64>,
}

impl Equipment {
    fn legs(&self) -> Vec<(Point, Point)> {
        let mut pts = self.route.clone();
        match self.repeat {
            Repeat::Once => {}
            Repeat::Loop => {
                if let Some(&first) = pts.first() {
                    pts.push(first);
                }
            }
            Repeat::PingPong => {
                let back: Vec<Point> = self.route.iter().rev().skip(1).copied().collect();
                pts.extend(back);
            }
        }
        pts.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Length of one pass of the route (for `Loop` and `PingPong`, one full cycle), metres.
    pub fn cycle_length_m(&self) -> f64 {
        self.legs().iter().map(|(a, b)| (b - a).norm()).sum()
    }

    /// Position and velocity of the reference point at time `t`, or `None` while the
    /// equipment is not in the field.
    pub fn state_at(&self, t: f64) -> Option<(Point, Vector)> {
        if t < self.start_s || self.speed_mps <= 0.0 {
            return None;
        }
        let legs = self.legs();
        let cycle = self.cycle_length_m();
        if legs.is_empty() || cycle <= 0.0 {
            return None;
        }
        let mut s = (t - self.start_s) * self.speed_mps;
        if self.repeat == Repeat::Once {
            if s > cycle {
                return None;
            }
        } else {
            s %= cycle;
        }
        for (a, b) in &legs {
            let l = (b - a).norm();
            if l <= 0.0 {
                continue;
            }
            if s <= l {
                let dir = (b - a) / l;
                return Some((a + dir * s, dir * self.speed_mps));
            }
            s -= l;
        }
        let (a, b) = legs[legs.len() - 1];
        let l = (b - a).norm().max(1e-12);
        Some((b, (b - a) / l * self.speed_mps))
    }

    /// The footprint placed at time `t`, if present.
    pub fn footprint_at(&self, t: f64) -> Option<Shape> {
        self.state_at(t)
            .map(|(p, _)| self.footprint.translated(p.coords))
    }
}

/// A temporary obstruction present during `[start_s, end_s)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Obstruction {
    /// Name for logs and errors.
    pub name: String,
    /// Where it stands.
    pub shape: Shape,
    /// Appears at, seconds.
    pub start_s: f64,
    /// Gone at, seconds (may be infinite).
    pub end_s: f64,
}

/// A moving obstacle at one instant: what a sensor that sees it can report.
#[derive(Clone, Debug, PartialEq)]
pub struct MovingObstacle {
    /// Which equipment.
    pub name: String,
    /// Reference point, metres.
    pub position: Point,
    /// Velocity, m/s.
    pub velocity: Vector,
    /// Cells its footprint covers.
    pub cells: Vec<Cell>,
}

/// A static base grid plus crop growth, moving equipment and temporary obstructions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DynamicField {
    /// Static occupancy (obstacles and no-fly cells) and layers.
    pub base: Grid,
    /// Crop taller than this blocks flight, metres above ground.
    pub flight_floor_m: f64,
    /// Crop zones with growth schedules.
    pub crops: Vec<CropZone>,
    /// Moving equipment.
    pub equipment: Vec<Equipment>,
    /// Temporary obstructions.
    pub obstructions: Vec<Obstruction>,
    #[serde(skip)]
    cache: Option<Box<ShapeCache>>,
}

#[derive(Clone, Debug, PartialEq, Default)]
struct ShapeCache {
    crop_cells: Vec<Vec<Cell>>,
    obstruction_cells: Vec<Vec<Cell>>,
}

impl DynamicField {
    /// A field with no events over `base`.
    pub fn new(base: Grid, flight_floor_m: f64) -> Self {
        Self {
            base,
            flight_floor_m,
            crops: Vec::new(),
            equipment: Vec::new(),
            obstructions: Vec::new(),
            cache: None,
        }
    }

    /// Checks every event for well-formed shapes, schedules and speeds.
    pub fn validate(&self) -> Result<(), FieldError> {
        for c in &self.crops {
            c.shape.validate()?;
            if c.schedule.is_empty()
                || c.schedule.windows(2).any(|w| w[1].0 <= w[0].0)
                || c.schedule
                    .iter()
                    .any(|(t, h)| !t.is_finite() || !h.is_finite())
            {
                return Err(FieldError::InvalidShape(format!(
                    "crop zone '{}': schedule needs finite (time, height) pairs in strictly increasing time",
                    c.name
                )));
            }
        }
        for e in &self.equipment {
            e.footprint.validate()?;
            if e.route.len() < 2 || !(e.speed_mps.is_finite() && e.speed_mps > 0.0) {
                return Err(FieldError::InvalidShape(format!(
                    "equipment '{}': needs a route of at least 2 points and a positive speed",
                    e.name
                )));
            }
        }
        for o in &self.obstructions {
            o.shape.validate()?;
            if !(o.start_s.is_finite() && o.end_s > o.start_s) {
                return Err(FieldError::InvalidShape(format!(
                    "obstruction '{}': needs a finite start before its end",
                    o.name
                )));
            }
        }
        Ok(())
    }

    fn ensure_cache(&mut self) {
        if self.cache.is_none() {
            self.cache = Some(Box::new(ShapeCache {
                crop_cells: self
                    .crops
                    .iter()
                    .map(|c| c.shape.cells(&self.base))
                    .collect(),
                obstruction_cells: self
                    .obstructions
                    .iter()
                    .map(|o| o.shape.cells(&self.base))
                    .collect(),
            }));
        }
    }

    /// Drops cached rasterisations; call after editing events or the base grid.
    pub fn invalidate(&mut self) {
        self.cache = None;
    }

    /// Cells blocked by events at time `t` (crop above the floor, equipment,
    /// obstructions), sorted and without duplicates. Base obstacles are not included.
    pub fn event_obstacles_at(&mut self, t: f64) -> Vec<Cell> {
        let floor = self.flight_floor_m;
        let crop_heights: Vec<f64> = self.crops.iter().map(|c| c.height_at(t)).collect();
        let obstruction_live: Vec<bool> = self
            .obstructions
            .iter()
            .map(|o| t >= o.start_s && t < o.end_s)
            .collect();
        let equipment_shapes: Vec<Shape> = self
            .equipment
            .iter()
            .filter_map(|e| e.footprint_at(t))
            .collect();
        let mut out: Vec<Cell> = Vec::new();
        self.ensure_cache();
        let Some(cache) = self.cache.as_deref() else {
            return out;
        };
        for (cells, h) in cache.crop_cells.iter().zip(&crop_heights) {
            if *h > floor {
                out.extend_from_slice(cells);
            }
        }
        for (cells, live) in cache.obstruction_cells.iter().zip(&obstruction_live) {
            if *live {
                out.extend_from_slice(cells);
            }
        }
        for s in &equipment_shapes {
            out.extend(s.cells(&self.base));
        }
        out.sort_unstable_by_key(|c| (c.y, c.x));
        out.dedup();
        out
    }

    /// The true occupancy at time `t`: base obstacles plus event obstacles, with the
    /// crop-height layer set from the schedules.
    pub fn occupancy_at(&mut self, t: f64) -> Grid {
        let cells = self.event_obstacles_at(t);
        let mut g = self.base.clone();
        for c in cells {
            g.set_obstacle(c, true);
        }
        let heights: Vec<f64> = self.crops.iter().map(|c| c.height_at(t)).collect();
        let Some(cache) = self.cache.as_deref() else {
            return g;
        };
        let n = g.len();
        for (cells, h) in cache.crop_cells.iter().zip(heights) {
            for &c in cells {
                let i = g.index(c);
                g.layers.crop_height_m.set(i, h as f32, n);
            }
        }
        g
    }

    /// Cells whose occupancy differs between times `t0` and `t1`, with the state at
    /// `t1` (`true` = obstacle), sorted row-major. Cells that are base obstacles never
    /// change. Equipment that passes through cells and leaves between the two times
    /// does not show: this compares two instants.
    pub fn changes_between(&mut self, t0: f64, t1: f64) -> Vec<(Cell, bool)> {
        let a = self.event_obstacles_at(t0);
        let b = self.event_obstacles_at(t1);
        let base = &self.base;
        let mut out = Vec::new();
        let (mut i, mut j) = (0, 0);
        let key = |c: &Cell| (c.y, c.x);
        while i < a.len() || j < b.len() {
            let take_a = j >= b.len() || (i < a.len() && key(&a[i]) < key(&b[j]));
            let take_b = i >= a.len() || (j < b.len() && key(&b[j]) < key(&a[i]));
            if take_a {
                if base.is_free(a[i]) {
                    out.push((a[i], false));
                }
                i += 1;
            } else if take_b {
                if base.is_free(b[j]) {
                    out.push((b[j], true));
                }
                j += 1;
            } else {
                i += 1;
                j += 1;
            }
        }
        out
    }

    /// Equipment present at time `t`, with position, velocity and covered cells.
    pub fn moving_obstacles_at(&self, t: f64) -> Vec<MovingObstacle> {
        self.equipment
            .iter()
            .filter_map(|e| {
                let (p, v) = e.state_at(t)?;
                let shape = e.footprint.translated(p.coords);
                Some(MovingObstacle {
                    name: e.name.clone(),
                    position: p,
                    velocity: v,
                    cells: shape.cells(&self.base),
                })
            })
            .collect()
    }

    /// Times in `[t0, t1]` where something changes: crop floor crossings, obstruction
    /// starts and ends, equipment entering. Moving equipment changes cells
    /// continuously; sample it at the caller's rate.
    pub fn event_times(&self, t0: f64, t1: f64) -> Vec<f64> {
        let mut ts: Vec<f64> = Vec::new();
        for c in &self.crops {
            ts.extend(c.crossings(self.flight_floor_m));
        }
        for o in &self.obstructions {
            ts.push(o.start_s);
            ts.push(o.end_s);
        }
        for e in &self.equipment {
            ts.push(e.start_s);
        }
        ts.retain(|t| t.is_finite() && *t >= t0 && *t <= t1);
        ts.sort_by(f64::total_cmp);
        ts.dedup();
        ts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> DynamicField {
        DynamicField::new(Grid::new(20, 10, 1.0).unwrap(), 1.0)
    }

    #[test]
    fn crop_grows_past_the_floor_and_becomes_an_obstacle() {
        let mut f = field();
        f.crops.push(CropZone {
            name: "maize".into(),
            shape: Shape::Rect {
                min: Point::new(2.0, 2.0),
                max: Point::new(4.0, 4.0),
            },
            schedule: vec![(0.0, 0.2), (100.0, 2.2)],
        });
        assert!(f.event_obstacles_at(10.0).is_empty());
        assert_eq!(f.crops[0].crossings(1.0), vec![40.0]);
        let at60 = f.event_obstacles_at(60.0);
        assert_eq!(at60.len(), 4);
        let changes = f.changes_between(10.0, 60.0);
        assert_eq!(changes.len(), 4);
        assert!(changes.iter().all(|(_, now_blocked)| *now_blocked));
        let g = f.occupancy_at(60.0);
        assert!(!g.is_free(Cell::new(2, 2)));
        assert!((g.layers.crop_height_m.get(g.index(Cell::new(3, 3))) - 1.4).abs() < 1e-6);
    }

    #[test]
    fn equipment_moves_along_its_route_and_leaves() {
        let mut f = field();
        f.equipment.push(Equipment {
            name: "tractor".into(),
            footprint: Shape::Circle {
                center: Point::new(0.0, 0.0),
                radius: 0.4,
            },
            route: vec![Point::new(0.5, 5.5), Point::new(19.5, 5.5)],
            speed_mps: 1.0,
            start_s: 5.0,
            repeat: Repeat::Once,
            height_m: None,
        });
        assert!(f.event_obstacles_at(4.0).is_empty());
        assert_eq!(f.event_obstacles_at(5.0), vec![Cell::new(0, 5)]);
        assert_eq!(f.event_obstacles_at(15.0), vec![Cell::new(10, 5)]);
        let (p, v) = f.equipment[0].state_at(15.0).unwrap();
        assert!((p.x - 10.5).abs() < 1e-9 && (v.x - 1.0).abs() < 1e-12);
        assert!(f.event_obstacles_at(30.0).is_empty(), "left after one pass");
        let ch = f.changes_between(5.0, 15.0);
        assert_eq!(ch, vec![(Cell::new(0, 5), false), (Cell::new(10, 5), true)]);
        assert_eq!(f.moving_obstacles_at(15.0)[0].cells, vec![Cell::new(10, 5)]);
    }

    #[test]
    fn ping_pong_comes_back() {
        let e = Equipment {
            name: "sprayer".into(),
            footprint: Shape::Circle {
                center: Point::new(0.0, 0.0),
                radius: 0.4,
            },
            route: vec![Point::new(0.0, 0.0), Point::new(10.0, 0.0)],
            speed_mps: 2.0,
            start_s: 0.0,
            repeat: Repeat::PingPong,
            height_m: None,
        };
        let (p, v) = e.state_at(7.0).unwrap();
        assert!((p.x - 6.0).abs() < 1e-9 && v.x < 0.0);
        assert!((e.cycle_length_m() - 20.0).abs() < 1e-12);
    }

    #[test]
    fn obstruction_window_and_base_cells_never_change() {
        let mut f = field();
        f.base.set_obstacle(Cell::new(1, 1), true);
        f.obstructions.push(Obstruction {
            name: "trailer".into(),
            shape: Shape::Rect {
                min: Point::new(1.0, 1.0),
                max: Point::new(3.0, 2.0),
            },
            start_s: 10.0,
            end_s: 20.0,
        });
        f.invalidate();
        let ch = f.changes_between(0.0, 15.0);
        assert_eq!(ch, vec![(Cell::new(2, 1), true)]);
        assert!(f.changes_between(0.0, 25.0).is_empty());
        assert_eq!(f.event_times(0.0, 100.0), vec![10.0, 20.0]);
        assert!(f.validate().is_ok());
    }
}
