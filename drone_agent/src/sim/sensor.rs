//! A range-limited obstacle sensor with line of sight over the true world.
//!
//! [`TrueWorld`] wraps the simulator's [`DynamicField`] with a per-cell index of its
//! events, so the occupancy of one cell at time `t` costs a lookup instead of
//! rasterising the whole field. [`sense`] computes the cells visible from the UAV
//! within the sensor range by symmetric shadowcasting (A. Ford, "Symmetric
//! Shadowcasting", 2021: a cell is visible when a line from the centre of the UAV's
//! cell to some point of it is unobstructed, and visibility is symmetric), in exact
//! integer arithmetic, visiting each cell of the footprint at most a few times: the
//! cost is proportional to the footprint, the result deterministic. Obstacle cells
//! are opaque and are seen themselves.
//!
//! The reading compares what is seen with the agent's own map: static obstacles the
//! map does not have (hidden obstacles, grown crop, obstructions) are newly seen, map
//! obstacles seen free are cleared, and moving equipment is reported as moving, with
//! its position and velocity, rather than written into the static map.

use crate::error::{AgentError, positive};
use field_model::dynamic::DynamicField;
use field_model::geometry::{Point, Vector};
use field_model::{Cell, Grid};
use serde::{Deserialize, Serialize};

/// Sensor parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorParams {
    /// Range, metres (cells whose centre is within it, seen from the UAV's cell
    /// centre); 20.0 by default.
    pub range_m: f64,
    /// Time between two readings, seconds; 0.25 by default.
    pub period_s: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        Self {
            range_m: 20.0,
            period_s: 0.25,
        }
    }
}

impl SensorParams {
    /// Range and period must be positive.
    pub fn validate(&self) -> Result<(), AgentError> {
        positive("range_m", self.range_m)?;
        positive("period_s", self.period_s)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum EventRef {
    Crop(u32),
    Obstruction(u32),
}

/// The simulator's true world: a [`DynamicField`] plus a per-cell index of its crop
/// zones and obstructions.
#[derive(Clone, Debug)]
pub struct TrueWorld {
    field: DynamicField,
    /// `(cell index, event)`, sorted.
    events: Vec<(u32, EventRef)>,
}

/// The true world at one instant, for cell queries.
#[derive(Clone, Debug)]
pub struct WorldInstant<'a> {
    world: &'a TrueWorld,
    time_s: f64,
    crop_blocks: Vec<bool>,
    obstruction_live: Vec<bool>,
    /// `(cell index, equipment index)`, sorted.
    equipment_cells: Vec<(u32, u32)>,
    equipment_state: Vec<Option<(Point, Vector)>>,
}

impl TrueWorld {
    /// Indexes `field` (rasterises each crop zone and obstruction once).
    pub fn new(field: DynamicField) -> Self {
        let base = &field.base;
        let mut events = Vec::new();
        for (k, c) in field.crops.iter().enumerate() {
            for cell in c.shape.cells(base) {
                events.push((base.index(cell) as u32, EventRef::Crop(k as u32)));
            }
        }
        for (k, o) in field.obstructions.iter().enumerate() {
            for cell in o.shape.cells(base) {
                events.push((base.index(cell) as u32, EventRef::Obstruction(k as u32)));
            }
        }
        events.sort_unstable();
        events.dedup();
        Self { field, events }
    }

    /// The wrapped field.
    pub fn field(&self) -> &DynamicField {
        &self.field
    }

    /// The static base grid (its shape is the world's).
    pub fn grid(&self) -> &Grid {
        &self.field.base
    }

    /// The world at time `t`: crop heights, live obstructions and equipment footprints
    /// evaluated once (cost: the number of events plus the equipment footprints).
    pub fn at(&self, t: f64) -> WorldInstant<'_> {
        let floor = self.field.flight_floor_m;
        let base = &self.field.base;
        let mut equipment_cells = Vec::new();
        let mut equipment_state = Vec::with_capacity(self.field.equipment.len());
        for (k, e) in self.field.equipment.iter().enumerate() {
            let st = e.state_at(t);
            if let Some((p, _)) = st {
                for c in e.footprint.translated(p.coords).cells(base) {
                    equipment_cells.push((base.index(c) as u32, k as u32));
                }
            }
            equipment_state.push(st);
        }
        equipment_cells.sort_unstable();
        WorldInstant {
            world: self,
            time_s: t,
            crop_blocks: self
                .field
                .crops
                .iter()
                .map(|c| c.height_at(t) > floor)
                .collect(),
            obstruction_live: self
                .field
                .obstructions
                .iter()
                .map(|o| t >= o.start_s && t < o.end_s)
                .collect(),
            equipment_cells,
            equipment_state,
        }
    }
}

/// What occupies a cell at one instant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CellTruth {
    /// Free to fly.
    Free,
    /// A static obstacle (base obstacle, crop above the floor, obstruction).
    Static,
    /// Moving equipment (by index into the field's equipment).
    Moving(u32),
}

impl WorldInstant<'_> {
    /// The time this instant was taken at, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// What occupies cell `index` (inside the grid).
    pub fn truth(&self, index: usize) -> CellTruth {
        let w = self.world;
        if !w.field.base.is_free_index(index) {
            return CellTruth::Static;
        }
        let key = index as u32;
        let lo = w.events.partition_point(|&(i, _)| i < key);
        for &(i, ev) in &w.events[lo..] {
            if i != key {
                break;
            }
            let blocks = match ev {
                EventRef::Crop(k) => self.crop_blocks[k as usize],
                EventRef::Obstruction(k) => self.obstruction_live[k as usize],
            };
            if blocks {
                return CellTruth::Static;
            }
        }
        let lo = self.equipment_cells.partition_point(|&(i, _)| i < key);
        match self.equipment_cells.get(lo) {
            Some(&(i, k)) if i == key => CellTruth::Moving(k),
            _ => CellTruth::Free,
        }
    }

    /// Every cell equipment `k` covers at this instant, by row then column: what a
    /// detector that sees any part of a machine reports (its box), the far side
    /// included. Predicting only the cells in view would treat a tractor as the one
    /// row of cells facing the UAV, and an escape could plan through its body.
    pub fn footprint(&self, k: u32) -> Vec<Cell> {
        let grid = self.world.grid();
        let mut cells: Vec<Cell> = self
            .equipment_cells
            .iter()
            .filter(|&&(_, e)| e == k)
            .map(|&(i, _)| grid.cell(i as usize))
            .collect();
        cells.sort_unstable_by_key(|c| (c.y, c.x));
        cells
    }

    /// Whether cell `index` blocks flight (and sight).
    pub fn is_obstacle(&self, index: usize) -> bool {
        self.truth(index) != CellTruth::Free
    }

    /// The true distance from `p` to the nearest obstacle square of any kind, metres,
    /// searched up to `max_m` (returns `max_m` when nothing is nearer). For checks
    /// in tests and reports, O((max_m / cell)^2).
    pub fn clearance_m(&self, p: Point, max_m: f64) -> f64 {
        self.clearance_at(p, None, max_m)
    }

    /// [`WorldInstant::clearance_m`] of a UAV flying `altitude_m` above the ground:
    /// a machine of known height below it is that much farther (the distance to its
    /// top), and is touched only from below its top. Static obstacles and machines of
    /// unknown height count as taller than any altitude. `None`: at any altitude,
    /// in the plane.
    pub fn clearance_at(&self, p: Point, altitude_m: Option<f64>, max_m: f64) -> f64 {
        let g = self.world.grid();
        let s = g.cell_size();
        let x0 = (((p.x - max_m) / s).floor() as i64).max(0);
        let y0 = (((p.y - max_m) / s).floor() as i64).max(0);
        let x1 = (((p.x + max_m) / s).floor() as i64).min(g.width() as i64 - 1);
        let y1 = (((p.y + max_m) / s).floor() as i64).min(g.height() as i64 - 1);
        let mut best = max_m;
        for y in y0..=y1 {
            for x in x0..=x1 {
                let i = (y * g.width() as i64 + x) as usize;
                let above_m = match self.truth(i) {
                    CellTruth::Free => continue,
                    CellTruth::Static => 0.0,
                    CellTruth::Moving(k) => {
                        let top = self.world.field.equipment[k as usize].height_m;
                        match (altitude_m, top) {
                            (Some(a), Some(h)) => (a - h).max(0.0),
                            _ => 0.0,
                        }
                    }
                };
                let (lx, ly) = (x as f64 * s, y as f64 * s);
                let dx = (lx - p.x).max(0.0).max(p.x - lx - s);
                let dy = (ly - p.y).max(0.0).max(p.y - ly - s);
                best = best.min(dx.hypot(dy).hypot(above_m));
            }
        }
        best
    }
}

/// Moving equipment in view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeenEquipment {
    /// Its name.
    pub name: String,
    /// Reference position, metres.
    pub position: Point,
    /// Velocity, m/s.
    pub velocity: Vector,
    /// Its whole footprint's cells (see [`WorldInstant::footprint`]).
    pub cells: Vec<Cell>,
    /// Height of its top above the ground, metres, if the scenario gives it.
    pub height_m: Option<f64>,
}

/// One sensor reading, compared with the agent's map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorReading {
    /// When, simulated seconds.
    pub time_s: f64,
    /// From where, metres.
    pub position: Point,
    /// Cells in view (the footprint actually seen).
    pub visible_cells: usize,
    /// Static obstacle cells the map holds free, row-major.
    pub newly_blocked: Vec<Cell>,
    /// Cells the map holds as obstacles that are seen free, row-major.
    pub cleared: Vec<Cell>,
    /// Moving equipment in view, in the field's order.
    pub moving: Vec<SeenEquipment>,
}

impl SensorReading {
    /// Whether the reading tells the map anything new.
    pub fn is_news(&self) -> bool {
        !self.newly_blocked.is_empty() || !self.cleared.is_empty()
    }
}

/// Calls `reveal(x, y)` for every cell visible from cell `(ox, oy)` within `range`
/// cells (centre to centre), by symmetric shadowcasting. `opaque(x, y)` is asked for
/// cells inside the grid only; cells outside block sight and are not revealed.
pub fn shadowcast(
    grid: &Grid,
    origin: Cell,
    range_cells: f64,
    opaque: &mut dyn FnMut(usize) -> bool,
    reveal: &mut dyn FnMut(Cell),
) {
    let (w, h) = (grid.width() as i64, grid.height() as i64);
    let (ox, oy) = (origin.x as i64, origin.y as i64);
    let r2 = range_cells * range_cells;
    let max_depth = range_cells.floor() as i64;
    reveal(origin);
    // A slope is a fraction num / den with den > 0.
    #[derive(Clone, Copy)]
    struct Row {
        depth: i64,
        start: (i64, i64),
        end: (i64, i64),
    }
    let floor_div = |a: i64, b: i64| a.div_euclid(b);
    for quadrant in 0..4 {
        let tf = |depth: i64, col: i64| -> (i64, i64) {
            match quadrant {
                0 => (ox + col, oy + depth),
                1 => (ox + depth, oy - col),
                2 => (ox - col, oy - depth),
                _ => (ox - depth, oy + col),
            }
        };
        let mut wall = |depth: i64, col: i64| -> Option<bool> {
            let (x, y) = tf(depth, col);
            if x < 0 || y < 0 || x >= w || y >= h {
                Some(true)
            } else {
                Some(opaque((y * w + x) as usize))
            }
        };
        let mut stack = vec![Row {
            depth: 1,
            start: (-1, 1),
            end: (1, 1),
        }];
        while let Some(mut row) = stack.pop() {
            if row.depth > max_depth {
                continue;
            }
            let d = row.depth;
            // min_col = round_ties_up(d * start) = floor(d*n/m + 1/2).
            let min_col = floor_div(2 * d * row.start.0 + row.start.1, 2 * row.start.1);
            // max_col = round_ties_down(d * end) = ceil(d*n/m - 1/2).
            let max_col = -floor_div(-(2 * d * row.end.0 - row.end.1), 2 * row.end.1);
            let mut prev: Option<bool> = None;
            for col in min_col..=max_col {
                let is_wall = wall(d, col).unwrap_or(true);
                let symmetric =
                    col * row.start.1 >= d * row.start.0 && col * row.end.1 <= d * row.end.0;
                let (x, y) = tf(d, col);
                let inside = x >= 0 && y >= 0 && x < w && y < h;
                if inside && (is_wall || symmetric) && (col * col + d * d) as f64 <= r2 {
                    reveal(Cell::new(x as u32, y as u32));
                }
                if prev == Some(true) && !is_wall {
                    row.start = (2 * col - 1, 2 * d);
                }
                if prev == Some(false) && is_wall {
                    stack.push(Row {
                        depth: d + 1,
                        start: row.start,
                        end: (2 * col - 1, 2 * d),
                    });
                }
                prev = Some(is_wall);
            }
            if prev == Some(false) {
                stack.push(Row {
                    depth: d + 1,
                    start: row.start,
                    end: row.end,
                });
            }
        }
    }
}

/// One reading from `position` at the instant `world`, compared with `map` (the
/// agent's static map, same shape as the world). Deterministic; cost proportional to
/// the cells in view.
pub fn sense(
    params: &SensorParams,
    world: &WorldInstant<'_>,
    position: Point,
    map: &Grid,
) -> SensorReading {
    let grid = world.world.grid();
    let origin = grid.nearest_cell(position);
    let range_cells = params.range_m / grid.cell_size();
    let mut seen: Vec<u32> = Vec::new();
    let mut opaque = |i: usize| world.is_obstacle(i);
    let mut reveal = |c: Cell| seen.push(grid.index(c) as u32);
    shadowcast(grid, origin, range_cells, &mut opaque, &mut reveal);
    seen.sort_unstable();
    seen.dedup();
    let mut newly_blocked = Vec::new();
    let mut cleared = Vec::new();
    let mut seen_equipment: Vec<u32> = Vec::new();
    for &i in &seen {
        let i = i as usize;
        let c = grid.cell(i);
        match world.truth(i) {
            CellTruth::Static => {
                if map.is_free_index(i) {
                    newly_blocked.push(c);
                }
            }
            CellTruth::Free => {
                if !map.is_free_index(i) {
                    cleared.push(c);
                }
            }
            CellTruth::Moving(k) => seen_equipment.push(k),
        }
    }
    seen_equipment.sort_unstable();
    seen_equipment.dedup();
    let moving = seen_equipment
        .into_iter()
        .filter_map(|k| {
            let (position, velocity) = world.equipment_state[k as usize]?;
            Some(SeenEquipment {
                name: world.world.field.equipment[k as usize].name.clone(),
                position,
                velocity,
                cells: world.footprint(k),
                height_m: world.world.field.equipment[k as usize].height_m,
            })
        })
        .collect();
    SensorReading {
        time_s: world.time_s,
        position,
        visible_cells: seen.len(),
        newly_blocked,
        cleared,
        moving,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use field_model::dynamic::{Equipment, Obstruction, Repeat};
    use field_model::shapes::Shape;

    #[test]
    fn a_wall_hides_what_is_behind_it() {
        let mut base = Grid::new(40, 40, 1.0).unwrap();
        for y in 15..25 {
            base.set_obstacle(Cell::new(20, y), true);
        }
        base.set_obstacle(Cell::new(25, 20), true); // behind the wall
        base.set_obstacle(Cell::new(10, 30), true); // in the open
        let world = TrueWorld::new(DynamicField::new(base, 1.0));
        let map = Grid::new(40, 40, 1.0).unwrap();
        let r = sense(
            &SensorParams::default(),
            &world.at(0.0),
            Point::new(10.5, 20.5),
            &map,
        );
        assert!(r.newly_blocked.contains(&Cell::new(20, 20)));
        assert!(r.newly_blocked.contains(&Cell::new(10, 30)));
        assert!(
            !r.newly_blocked.contains(&Cell::new(25, 20)),
            "behind the wall"
        );
        // Range: nothing farther than 20 cells.
        assert!(
            r.newly_blocked
                .iter()
                .all(|c| c.euclid(Cell::new(10, 20)) <= 20.0)
        );
        // Footprint: about the disc's area, never the whole grid.
        assert!(r.visible_cells < 1300, "{}", r.visible_cells);
    }

    #[test]
    fn open_field_footprint_is_the_disc() {
        let world = TrueWorld::new(DynamicField::new(Grid::new(101, 101, 1.0).unwrap(), 1.0));
        let map = Grid::new(101, 101, 1.0).unwrap();
        let r = sense(
            &SensorParams {
                range_m: 10.0,
                period_s: 1.0,
            },
            &world.at(0.0),
            Point::new(50.5, 50.5),
            &map,
        );
        let disc = (-10i64..=10)
            .flat_map(|x| (-10i64..=10).map(move |y| (x, y)))
            .filter(|(x, y)| x * x + y * y <= 100)
            .count();
        assert_eq!(r.visible_cells, disc);
    }

    #[test]
    fn equipment_is_reported_moving_and_obstructions_clear() {
        let mut f = DynamicField::new(Grid::new(40, 20, 1.0).unwrap(), 1.0);
        f.equipment.push(Equipment {
            name: "tractor".into(),
            footprint: Shape::Rect {
                min: Point::new(-1.0, -1.0),
                max: Point::new(1.0, 1.0),
            },
            route: vec![Point::new(5.0, 10.0), Point::new(35.0, 10.0)],
            speed_mps: 2.0,
            start_s: 0.0,
            repeat: Repeat::Once,
            height_m: None,
        });
        f.obstructions.push(Obstruction {
            name: "trailer".into(),
            shape: Shape::Rect {
                min: Point::new(20.0, 3.0),
                max: Point::new(22.0, 4.0),
            },
            start_s: 0.0,
            end_s: 5.0,
        });
        let world = TrueWorld::new(f);
        let mut map = Grid::new(40, 20, 1.0).unwrap();
        let r = sense(
            &SensorParams::default(),
            &world.at(2.0),
            Point::new(15.5, 5.5),
            &map,
        );
        assert_eq!(r.moving.len(), 1);
        assert!((r.moving[0].velocity.x - 2.0).abs() < 1e-12);
        // The whole 2 m x 2 m body, the cells on its far side from the UAV too.
        let body = vec![
            Cell::new(8, 9),
            Cell::new(9, 9),
            Cell::new(8, 10),
            Cell::new(9, 10),
        ];
        assert_eq!(r.moving[0].cells, body);
        assert_eq!(world.at(2.0).footprint(0), body);
        assert!(r.newly_blocked.contains(&Cell::new(20, 3)));
        assert!(
            !r.newly_blocked
                .iter()
                .any(|c| c.y >= 9 && c.y <= 10 && c.x >= 8 && c.x <= 10)
        );
        for c in &r.newly_blocked {
            map.set_obstacle(*c, true);
        }
        let later = sense(
            &SensorParams::default(),
            &world.at(6.0),
            Point::new(15.5, 5.5),
            &map,
        );
        assert!(later.cleared.contains(&Cell::new(20, 3)));
    }
}
