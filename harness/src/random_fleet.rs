//! Random fleets for the safety sweep: from one seed, a whole scenario (an orchard or
//! an open field, 1 to 3 machines driving through it, 3 to 10 UAVs to cover it) as
//! the TOML text `agrifleet up` flies. The same seed gives the same text.
//!
//! The machines are the dangerous part. In an orchard they drive the alleys (6-10 m
//! between canopies: with the margin kept, little or no room to pass a machine or
//! another UAV) and the headlands; in an open field, random polylines of 2 to 4
//! points. Every machine enters at the field's edge, as a real one does, and its
//! footprint stays inside the field and at least [`ROUTE_CLEARANCE_M`] from every
//! obstacle all along its route (back to the start for a loop): a tractor driving
//! through a tree is no world to judge a fleet on, and the scenario loader does not
//! refuse one.
//!
//! The fleet is 02's (6 m/s cruise, 10 m sensor, 5 m swath, 1.5 m margin, 4 m above
//! ground, allowed up to [`MAX_ALTITUDE_M`] over a machine) and the machines are
//! unknown to the coordinator, as 02's tractor is. Every machine is 4 to 6 m tall:
//! never below the flight altitude, so at that altitude the judged clearance is the
//! plane's, as it was before machines had heights; a UAV is above one only by
//! climbing. The heights come from a stream of their own, so the rest of a fleet is
//! the one its seed gave before they were drawn. The
//! EGA is tuned small (population 30, 60 generations) so that a fleet flies in
//! seconds: the sweep judges the agents' safety, not the plan's length.

use field_model::dynamic::{Equipment, Repeat};
use field_model::{Point, Shape, Vector};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use std::fmt::Write as _;

/// Least distance from a machine's footprint to an obstacle, metres. Above a cell's
/// diagonal (the cells are 1 m), so no cell holds both a machine and an obstacle.
pub const ROUTE_CLEARANCE_M: f64 = 1.5;

/// The fleet's cruise speed, m/s (02's).
const CRUISE_MPS: f64 = 6.0;

/// The fleet's swath, metres (02's).
const SWATH_M: f64 = 5.0;

/// The fleet's flight altitude, metres above ground (02's).
pub const ALTITUDE_M: f64 = 4.0;

/// The highest a UAV may climb over a machine, metres above ground.
pub const MAX_ALTITUDE_M: f64 = 15.0;

/// Mixed into the sweep seed for the machines' heights, drawn apart from the rest.
const HEIGHT_STREAM: u64 = 0x6865_6967_6874;

/// Step along a route at which its footprint is checked, metres.
const ROUTE_SAMPLE_M: f64 = 0.25;

/// Routes drawn before a machine falls back to one that is clear by construction.
const ROUTE_TRIES: usize = 100;

/// Obstacles of an open field keep this far from its edges, metres, so a lane along
/// an edge is always free.
const OPEN_FIELD_BORDER_M: f64 = 8.0;

/// What grows on the field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldKind {
    /// Rows of trees with alleys between them and headlands at their ends.
    Orchard,
    /// A few sheds, barns, trees and ponds.
    OpenField,
}

impl FieldKind {
    /// The name in scenario names and sweep lines.
    pub fn name(self) -> &'static str {
        match self {
            FieldKind::Orchard => "orchard",
            FieldKind::OpenField => "open_field",
        }
    }
}

/// Copies of a shape on a lattice (a scenario's `array`): copy `[i, j]` moved by
/// `(i dx, j dy)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lattice {
    /// Copies along x and y.
    pub count: [u32; 2],
    /// Distance between copies along x and y, metres.
    pub step: [f64; 2],
}

/// A static obstacle of a generated field.
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    /// Its name in the scenario.
    pub name: String,
    /// Its shape (the first copy's, with an `array`).
    pub shape: Shape,
    /// Repeated on a lattice (a tree row), or `None`.
    pub array: Option<Lattice>,
}

impl Obstacle {
    /// Every copy of the shape, as the scenario loader expands the `array`.
    pub fn copies(&self) -> Vec<Shape> {
        let Some(a) = self.array else {
            return vec![self.shape.clone()];
        };
        let mut out = Vec::with_capacity((a.count[0] * a.count[1]) as usize);
        for j in 0..a.count[1] {
            for i in 0..a.count[0] {
                let v = Vector::new(f64::from(i) * a.step[0], f64::from(j) * a.step[1]);
                out.push(self.shape.translated(v));
            }
        }
        out
    }
}

/// A generated fleet: its field, its machines, its UAVs, everything its scenario says.
#[derive(Clone, Debug, PartialEq)]
pub struct RandomFleet {
    /// The sweep seed it was drawn from.
    pub seed: u64,
    /// Orchard or open field.
    pub kind: FieldKind,
    /// Field size, metres (1 m cells).
    pub width_m: f64,
    /// Field size, metres.
    pub height_m: f64,
    /// Closing radius of G', metres: it seals the gaps between the trees of a row.
    pub gap_radius_m: f64,
    /// Static obstacles the coordinator knows.
    pub obstacles: Vec<Obstacle>,
    /// Moving machines, unknown to the coordinator.
    pub machines: Vec<Equipment>,
    /// UAVs; their starts are left to the coordinator.
    pub uavs: usize,
    /// Wind, m/s.
    pub wind_mps: [f64; 2],
    /// The scenario's own `seed` (the planners').
    pub scenario_seed: u64,
    /// The mission's time limit, simulated seconds: ten times the time the fleet needs
    /// to fly the coverage lower bound at cruise speed, at least 900 s.
    pub max_sim_s: f64,
    /// The highest a UAV may climb over a machine, metres ([`MAX_ALTITUDE_M`];
    /// [`ALTITUDE_M`] forbids climbing).
    pub max_altitude_m: f64,
}

impl RandomFleet {
    /// The fleet of sweep seed `seed`.
    pub fn generate(seed: u64) -> RandomFleet {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let kind = if rng.random_bool(0.5) {
            FieldKind::Orchard
        } else {
            FieldKind::OpenField
        };
        let size = FieldSize {
            width_m: pick(&mut rng, 80.0, 160.0, 1.0),
            height_m: pick(&mut rng, 60.0, 120.0, 1.0),
        };
        let (layout, obstacles) = match kind {
            FieldKind::Orchard => {
                let rows = TreeRows::draw(&mut rng, size);
                let obstacles = rows.obstacles(&mut rng);
                (Layout::Orchard(rows), obstacles)
            }
            FieldKind::OpenField => (Layout::OpenField, open_field_obstacles(&mut rng, size)),
        };
        let gap_radius_m = match &layout {
            Layout::Orchard(rows) => rows.gap_radius_m(),
            Layout::OpenField => 1.0,
        };
        let shapes: Vec<Shape> = obstacles.iter().flat_map(Obstacle::copies).collect();
        let mut machines: Vec<Equipment> = (0..rng.random_range(1..=3usize))
            .map(|i| draw_machine(&mut rng, i, size, &layout, &shapes))
            .collect();
        let mut heights = ChaCha8Rng::seed_from_u64(seed ^ HEIGHT_STREAM);
        for m in &mut machines {
            m.height_m = Some(pick(&mut heights, ALTITUDE_M, ALTITUDE_M + 2.0, 0.1));
        }
        let uavs = rng.random_range(3..=10usize);
        let wind_mps = [
            pick(&mut rng, -1.5, 1.5, 0.1),
            pick(&mut rng, -1.5, 1.5, 0.1),
        ];
        RandomFleet {
            seed,
            kind,
            width_m: size.width_m,
            height_m: size.height_m,
            gap_radius_m,
            obstacles,
            machines,
            uavs,
            wind_mps,
            scenario_seed: rng.random_range(0..1_000_000u64),
            max_sim_s: max_sim_s(size, uavs),
            max_altitude_m: MAX_ALTITUDE_M,
        }
    }

    /// The scenario's name, e.g. `sweep_orchard_17`.
    pub fn name(&self) -> String {
        format!("sweep_{}_{}", self.kind.name(), self.seed)
    }

    /// One line on what it is ([`describe`]).
    pub fn describe(&self) -> String {
        let machines: Vec<&Equipment> = self.machines.iter().collect();
        describe(
            self.kind.name(),
            [self.width_m, self.height_m],
            self.uavs,
            &machines,
        )
    }

    /// The scenario as TOML text, in the format of `scenarios/README.md`.
    pub fn toml(&self) -> String {
        let mut t = String::new();
        let _ = writeln!(
            t,
            "# Safety sweep fleet {}: {}.",
            self.seed,
            self.describe()
        );
        let _ = writeln!(
            t,
            "# Made by `agrifleet bench safety --seeds {}`; fly it with `agrifleet up FILE`.\n",
            self.seed
        );
        let _ = writeln!(t, "name = \"{}\"", self.name());
        let _ = writeln!(t, "description = \"{}\"", self.describe());
        let _ = writeln!(t, "seed = {}", self.scenario_seed);
        let _ = writeln!(t, "time_factor = 20.0\n");
        let _ = writeln!(t, "[field]");
        let _ = writeln!(t, "width_m = {}", num(self.width_m));
        let _ = writeln!(t, "height_m = {}", num(self.height_m));
        let _ = writeln!(t, "cell_size_m = 1.0\nflight_floor_m = 2.5\n");
        let _ = writeln!(t, "[refine]\ngap_radius_m = {}\n", num(self.gap_radius_m));
        for o in &self.obstacles {
            let _ = writeln!(t, "[[obstacles]]\nname = \"{}\"", o.name);
            let _ = writeln!(t, "{}", shape_keys(&o.shape, "\n"));
            if let Some(a) = o.array {
                let _ = writeln!(
                    t,
                    "array = {{ count = [{}, {}], step = [{}, {}] }}",
                    a.count[0],
                    a.count[1],
                    num(a.step[0]),
                    num(a.step[1])
                );
            }
            t.push('\n');
        }
        for m in &self.machines {
            let _ = writeln!(t, "{}", machine_toml(m));
        }
        let _ = writeln!(
            t,
            "[fleet]\ncount = {}\ncruise_speed_mps = {}\nmax_turn_deg = 90.0\n\
             sensor_radius_m = 10.0\nswath_width_m = {}\nbattery_wh = 150.0\n\
             safety_margin_m = 1.5\naltitude_m = {}\nmax_altitude_m = {}\n",
            self.uavs,
            num(CRUISE_MPS),
            num(SWATH_M),
            num(ALTITUDE_M),
            num(self.max_altitude_m)
        );
        let _ = writeln!(
            t,
            "[environment]\nwind_mps = [{}, {}]\n",
            num(self.wind_mps[0]),
            num(self.wind_mps[1])
        );
        let _ = writeln!(
            t,
            "[mission]\nkind = \"coverage\"\nmax_sim_s = {}\n",
            num(self.max_sim_s)
        );
        let _ = writeln!(t, "[planner.ega]\npopulation = 30\nmax_generations = 60");
        t
    }

    /// The scenario, through the loader `agrifleet up` uses.
    pub fn scenario(&self) -> Result<scenarios::Scenario, scenarios::ScenarioError> {
        scenarios::Scenario::parse(&self.toml(), &format!("{}.toml", self.name()))
    }
}

/// A field's size, metres.
#[derive(Clone, Copy, Debug)]
struct FieldSize {
    width_m: f64,
    height_m: f64,
}

/// Where machines may drive.
enum Layout {
    /// Along the alleys and headlands of these rows.
    Orchard(TreeRows),
    /// Anywhere clear.
    OpenField,
}

/// An orchard's tree rows, drawn in the rows' own frame: u along the rows, v across.
/// Rows run east-west (u = x) or north-south (u = y).
struct TreeRows {
    along_x: bool,
    /// Field extent along the rows, metres.
    length_m: f64,
    /// Field extent across the rows, metres.
    depth_m: f64,
    /// Canopy radius, metres.
    radius_m: f64,
    /// Between tree centres along a row, metres.
    spacing_m: f64,
    /// Between row centres, metres.
    row_step_m: f64,
    /// First tree's centre (u, v), metres.
    first: [f64; 2],
    /// Trees per row.
    trees: u32,
    /// Rows, at least two.
    rows: u32,
    /// Headland widths (field edge to canopy) at the rows' start and end, metres.
    headlands_m: [f64; 2],
    /// Side strips (field edge to the outer rows' canopy), metres.
    sides_m: [f64; 2],
}

impl TreeRows {
    /// Canopies 1.6-2.4 m across, 3-5 m apart in a row; alleys 6-10 m wide between
    /// canopies; headlands 9-14 m, wide enough to turn a machine in.
    fn draw(rng: &mut ChaCha8Rng, size: FieldSize) -> TreeRows {
        let along_x = rng.random_bool(0.5);
        let (length_m, depth_m) = if along_x {
            (size.width_m, size.height_m)
        } else {
            (size.height_m, size.width_m)
        };
        let radius_m = pick(rng, 0.8, 1.2, 0.1);
        let spacing_m = pick(rng, 3.0, 5.0, 0.5);
        let alley_m = pick(rng, 6.0, 10.0, 0.5);
        let row_step_m = round2(alley_m + 2.0 * radius_m);
        let headland_m = [pick(rng, 9.0, 14.0, 0.5), pick(rng, 9.0, 14.0, 0.5)];
        let side_m = [pick(rng, 5.0, 10.0, 0.5), pick(rng, 5.0, 10.0, 0.5)];
        let trees = ((length_m - headland_m[0] - headland_m[1] - 2.0 * radius_m) / spacing_m)
            .floor() as u32
            + 1;
        let rows =
            (((depth_m - side_m[0] - side_m[1] - 2.0 * radius_m) / row_step_m).floor() as u32 + 1)
                .max(2);
        let first = [
            round2(headland_m[0] + radius_m),
            round2(side_m[0] + radius_m),
        ];
        let last_u = first[0] + f64::from(trees - 1) * spacing_m;
        let last_v = first[1] + f64::from(rows - 1) * row_step_m;
        TreeRows {
            along_x,
            length_m,
            depth_m,
            radius_m,
            spacing_m,
            row_step_m,
            first,
            trees,
            rows,
            headlands_m: [headland_m[0], length_m - last_u - radius_m],
            sides_m: [side_m[0], depth_m - last_v - radius_m],
        }
    }

    /// The point (u, v) of the rows' frame in the field frame.
    fn field_point(&self, u: f64, v: f64) -> Point {
        if self.along_x {
            Point::new(u, v)
        } else {
            Point::new(v, u)
        }
    }

    /// Half-extents (u, v) as half-extents (x, y).
    fn field_extent(&self, u: f64, v: f64) -> [f64; 2] {
        if self.along_x { [u, v] } else { [v, u] }
    }

    /// Closing radius that seals the gaps between the trees of a row, as 02's 1 m
    /// seals its 2 m gaps.
    fn gap_radius_m(&self) -> f64 {
        let gap = self.spacing_m - 2.0 * self.radius_m;
        gap.ceil().max(2.0) / 2.0
    }

    /// The tree rows, and half the time a building in a corner between a headland
    /// and a side strip, where no machine drives.
    fn obstacles(&self, rng: &mut ChaCha8Rng) -> Vec<Obstacle> {
        let (du, dv) = (self.spacing_m, self.row_step_m);
        let (count, step) = if self.along_x {
            ([self.trees, self.rows], [du, dv])
        } else {
            ([self.rows, self.trees], [dv, du])
        };
        let mut out = vec![Obstacle {
            name: "tree".into(),
            shape: Shape::Circle {
                center: self.field_point(self.first[0], self.first[1]),
                radius: self.radius_m,
            },
            array: Some(Lattice { count, step }),
        }];
        if rng.random_bool(0.5) {
            let end = rng.random_range(0..2usize);
            let side = rng.random_range(0..2usize);
            let bu = pick(rng, 4.0, self.headlands_m[end] - 2.0, 0.5);
            let bv = pick(rng, 3.0, (self.sides_m[side] - 2.0).max(3.0), 0.5);
            let u0 = if end == 0 {
                1.0
            } else {
                self.length_m - 1.0 - bu
            };
            let v0 = if side == 0 {
                1.0
            } else {
                self.depth_m - 1.0 - bv
            };
            let a = self.field_point(u0, v0);
            let b = self.field_point(u0 + bu, v0 + bv);
            out.push(Obstacle {
                name: "pump house".into(),
                shape: Shape::Rect {
                    min: Point::new(a.x.min(b.x), a.y.min(b.y)),
                    max: Point::new(a.x.max(b.x), a.y.max(b.y)),
                },
                array: None,
            });
        }
        out
    }

    /// v of the centre line of each alley between two rows.
    fn alleys(&self) -> Vec<f64> {
        (0..self.rows - 1)
            .map(|k| round2(self.first[1] + (f64::from(k) + 0.5) * self.row_step_m))
            .collect()
    }

    /// u of the lane down the middle of each headland.
    fn headland_lanes(&self) -> [f64; 2] {
        [
            round2(self.headlands_m[0] / 2.0),
            round2(self.length_m - self.headlands_m[1] / 2.0),
        ]
    }

    /// Edge to edge down the first alley: the route of last resort in an orchard.
    fn straight_alley(&self, half_u: f64) -> Vec<Point> {
        let v = self.alleys()[0];
        vec![
            self.field_point(half_u + 0.5, v),
            self.field_point(self.length_m - half_u - 0.5, v),
        ]
    }

    /// A route (u, v) through the rows for a footprint reaching `half_u` along them:
    /// in from the field's edge down an alley, then one to three alleys joined along
    /// the headlands; a loop comes back to its first alley (its closing leg drives
    /// it), and half the routes driven once leave at the far edge.
    fn route(&self, rng: &mut ChaCha8Rng, half_u: f64, repeat: Repeat) -> Vec<[f64; 2]> {
        let alleys = self.alleys();
        let lanes = self.headland_lanes();
        let edges = [half_u + 0.5, self.length_m - half_u - 0.5];
        let mut at = rng.random_range(0..2usize);
        let first = rng.random_range(0..alleys.len());
        let mut k = first;
        let mut route = vec![[edges[at], alleys[k]]];
        let legs = rng.random_range(1..=3usize);
        for leg in 0..legs {
            at = 1 - at;
            route.push([lanes[at], alleys[k]]);
            if leg + 1 < legs && alleys.len() > 1 {
                let j = (k + rng.random_range(1..alleys.len())) % alleys.len();
                route.push([lanes[at], alleys[j]]);
                k = j;
            }
        }
        match repeat {
            Repeat::Loop if k != first => route.push([lanes[at], alleys[first]]),
            Repeat::Once if rng.random_bool(0.5) => route.push([edges[at], alleys[k]]),
            _ => {}
        }
        route
    }
}

/// Two to six sheds, barns, trees and ponds, [`OPEN_FIELD_BORDER_M`] or more from the
/// edges.
fn open_field_obstacles(rng: &mut ChaCha8Rng, size: FieldSize) -> Vec<Obstacle> {
    let n = rng.random_range(2..=6usize);
    (0..n)
        .map(|_| {
            let (name, half) = match rng.random_range(0..4u32) {
                0 => ("shed", [pick(rng, 2.0, 6.0, 0.5), pick(rng, 1.5, 4.0, 0.5)]),
                1 => (
                    "barn",
                    [pick(rng, 5.0, 10.0, 0.5), pick(rng, 4.0, 7.0, 0.5)],
                ),
                2 => ("tree", [pick(rng, 0.8, 1.5, 0.1); 2]),
                _ => ("pond", [pick(rng, 3.0, 8.0, 0.5); 2]),
            };
            let b = OPEN_FIELD_BORDER_M;
            let c = Point::new(
                pick(rng, b + half[0], size.width_m - b - half[0], 0.5),
                pick(rng, b + half[1], size.height_m - b - half[1], 0.5),
            );
            let shape = match name {
                "tree" | "pond" => Shape::Circle {
                    center: c,
                    radius: half[0],
                },
                _ => Shape::Rect {
                    min: Point::new(c.x - half[0], c.y - half[1]),
                    max: Point::new(c.x + half[0], c.y + half[1]),
                },
            };
            Obstacle {
                name: name.into(),
                shape,
                array: None,
            }
        })
        .collect()
}

/// Machine `i`: a tractor-sized footprint (3-6 m long, 1.5-2.5 m wide), 1-4 m/s,
/// entering at 0-60 s, on a route that [`route_is_clear`].
fn draw_machine(
    rng: &mut ChaCha8Rng,
    i: usize,
    size: FieldSize,
    layout: &Layout,
    obstacles: &[Shape],
) -> Equipment {
    const NAMES: [&str; 3] = ["tractor", "sprayer", "mower"];
    let long = pick(rng, 1.5, 3.0, 0.25);
    let wide = pick(rng, 0.75, 1.25, 0.25);
    let speed_mps = pick(rng, 1.0, 4.0, 0.1);
    let start_s = pick(rng, 0.0, 60.0, 1.0);
    let repeat = [Repeat::Once, Repeat::PingPong, Repeat::Loop][rng.random_range(0..3usize)];
    let points = rng.random_range(2..=4usize);
    let half = match layout {
        Layout::Orchard(rows) => rows.field_extent(long, wide),
        Layout::OpenField if rng.random_bool(0.5) => [long, wide],
        Layout::OpenField => [wide, long],
    };
    let mut machine = Equipment {
        name: NAMES[i % NAMES.len()].into(),
        footprint: Shape::Rect {
            min: Point::new(-half[0], -half[1]),
            max: Point::new(half[0], half[1]),
        },
        route: Vec::new(),
        speed_mps,
        start_s,
        repeat,
        height_m: None,
    };
    for _ in 0..ROUTE_TRIES {
        machine.route = match layout {
            Layout::Orchard(rows) => rows
                .route(rng, long, repeat)
                .into_iter()
                .map(|[u, v]| rows.field_point(u, v))
                .collect(),
            Layout::OpenField => open_field_route(rng, size, half, points),
        };
        if route_is_clear(&machine, size, obstacles) {
            drive_in(&mut machine, size);
            return machine;
        }
    }
    machine.route = match layout {
        Layout::Orchard(rows) => rows.straight_alley(long),
        Layout::OpenField => edge_lane(size, half),
    };
    drive_in(&mut machine, size);
    machine
}

/// Starts the route outside the field, the footprint just touching the edge nearest
/// its first point, so the machine drives in: it comes into view at the edge, as a
/// tractor does from the lane beside a field, instead of appearing in the field
/// (perhaps on a UAV) at its start time. A loop still closes at its first point in
/// the field, then drives out the way it came and in again.
fn drive_in(machine: &mut Equipment, size: FieldSize) {
    let Some(&first) = machine.route.first() else {
        return;
    };
    if machine.repeat == Repeat::Loop {
        machine.route.push(first);
    }
    let (lo, hi) = machine.footprint.bbox();
    let (w, h) = (size.width_m, size.height_m);
    let outside = [
        (first.x, Point::new(round2(-hi.x), first.y)),
        (w - first.x, Point::new(round2(w - lo.x), first.y)),
        (first.y, Point::new(first.x, round2(-hi.y))),
        (h - first.y, Point::new(first.x, round2(h - lo.y))),
    ];
    if let Some(&(_, p)) = outside.iter().min_by(|a, b| a.0.total_cmp(&b.0)) {
        machine.route.insert(0, p);
    }
}

/// `points` points: in at a random point of a random edge, then anywhere.
fn open_field_route(
    rng: &mut ChaCha8Rng,
    size: FieldSize,
    half: [f64; 2],
    points: usize,
) -> Vec<Point> {
    let (lo_x, hi_x) = (half[0] + 0.5, size.width_m - half[0] - 0.5);
    let (lo_y, hi_y) = (half[1] + 0.5, size.height_m - half[1] - 0.5);
    let along_x = pick(rng, lo_x, hi_x, 0.5);
    let along_y = pick(rng, lo_y, hi_y, 0.5);
    let entry = match rng.random_range(0..4u32) {
        0 => Point::new(along_x, lo_y),
        1 => Point::new(along_x, hi_y),
        2 => Point::new(lo_x, along_y),
        _ => Point::new(hi_x, along_y),
    };
    let mut route = vec![entry];
    for _ in 1..points {
        route.push(Point::new(
            pick(rng, lo_x, hi_x, 0.5),
            pick(rng, lo_y, hi_y, 0.5),
        ));
    }
    route
}

/// Along the south edge, where an open field has no obstacle: the route of last
/// resort there.
fn edge_lane(size: FieldSize, half: [f64; 2]) -> Vec<Point> {
    let y = half[1] + 0.5;
    vec![
        Point::new(half[0] + 0.5, y),
        Point::new(size.width_m - half[0] - 0.5, y),
    ]
}

/// Whether the footprint stays inside the field and [`ROUTE_CLEARANCE_M`] from every
/// obstacle at every point of the route, the legs its repeat adds included, checked
/// every [`ROUTE_SAMPLE_M`].
fn route_is_clear(machine: &Equipment, size: FieldSize, obstacles: &[Shape]) -> bool {
    let (w, h) = (size.width_m, size.height_m);
    let (lo, hi) = machine.footprint.bbox();
    let cycle = machine.cycle_length_m();
    let samples = (cycle / ROUTE_SAMPLE_M).ceil() as usize;
    let along = (0..=samples).filter_map(|i| {
        let s = (i as f64 * ROUTE_SAMPLE_M).min(cycle * (1.0 - 1e-12));
        machine
            .state_at(machine.start_s + s / machine.speed_mps)
            .map(|(p, _)| p)
    });
    along.chain(machine.route.iter().copied()).all(|p| {
        let (a, b) = (p + lo.coords, p + hi.coords);
        a.x >= 0.0
            && a.y >= 0.0
            && b.x <= w
            && b.y <= h
            && obstacles
                .iter()
                .all(|o| gap_m(a, b, o) >= ROUTE_CLEARANCE_M)
    })
}

/// Distance from the box `lo..hi` to a shape (a polygon by its bounding box), metres;
/// negative when they overlap.
fn gap_m(lo: Point, hi: Point, shape: &Shape) -> f64 {
    let outside = |p: Point| {
        let dx = (lo.x - p.x).max(p.x - hi.x).max(0.0);
        let dy = (lo.y - p.y).max(p.y - hi.y).max(0.0);
        (dx, dy)
    };
    match shape {
        Shape::Circle { center, radius } => {
            let (dx, dy) = outside(*center);
            dx.hypot(dy) - radius
        }
        _ => {
            let (a, b) = shape.bbox();
            let dx = (a.x - hi.x).max(lo.x - b.x);
            let dy = (a.y - hi.y).max(lo.y - b.y);
            if dx <= 0.0 && dy <= 0.0 {
                dx.max(dy)
            } else {
                dx.max(0.0).hypot(dy.max(0.0))
            }
        }
    }
}

/// Ten times the time `uavs` UAVs need to fly the coverage lower bound (area over
/// swath) at cruise speed, rounded up to 100 s, at least 900 s.
fn max_sim_s(size: FieldSize, uavs: usize) -> f64 {
    let bound_s = size.width_m * size.height_m / SWATH_M / uavs as f64 / CRUISE_MPS;
    ((10.0 * bound_s / 100.0).ceil() * 100.0).max(900.0)
}

/// The scenario's `[[equipment]]` table of a machine.
fn machine_toml(m: &Equipment) -> String {
    let route: Vec<String> = m
        .route
        .iter()
        .map(|p| format!("[{}, {}]", num(p.x), num(p.y)))
        .collect();
    let height = m
        .height_m
        .map_or(String::new(), |h| format!("height_m = {}\n", num(h)));
    format!(
        "[[equipment]]\nname = \"{}\"\nfootprint = {{ {} }}\nroute = [{}]\n\
         speed_mps = {}\nstart_s = {}\nrepeat = \"{}\"\n{height}",
        m.name,
        shape_keys(&m.footprint, ", "),
        route.join(", "),
        num(m.speed_mps),
        num(m.start_s),
        repeat_name(m.repeat)
    )
}

/// A shape's keys, joined by `sep` (a newline in a table, ", " inline).
fn shape_keys(shape: &Shape, sep: &str) -> String {
    let xy = |p: &Point| format!("[{}, {}]", num(p.x), num(p.y));
    match shape {
        Shape::Rect { min, max } => {
            format!(
                "shape = \"rect\"{sep}min = {}{sep}max = {}",
                xy(min),
                xy(max)
            )
        }
        Shape::Circle { center, radius } => format!(
            "shape = \"circle\"{sep}center = {}{sep}radius = {}",
            xy(center),
            num(*radius)
        ),
        Shape::Polygon { points } => {
            let pts: Vec<String> = points.iter().map(xy).collect();
            format!("shape = \"polygon\"{sep}points = [{}]", pts.join(", "))
        }
    }
}

/// `orchard 137x94 m, 7 UAVs, 2 machines (2.3 m/s ping_pong, 3.9 m/s once)`: a
/// fleet's kind, field size, UAVs, and its machines' speeds and repeats.
pub fn describe(kind: &str, size_m: [f64; 2], uavs: usize, machines: &[&Equipment]) -> String {
    let each: Vec<String> = machines
        .iter()
        .map(|m| format!("{:.1} m/s {}", m.speed_mps, repeat_name(m.repeat)))
        .collect();
    format!(
        "{kind} {}x{} m, {uavs} UAVs, {} machine{} ({})",
        size_m[0],
        size_m[1],
        machines.len(),
        if machines.len() == 1 { "" } else { "s" },
        each.join(", ")
    )
}

/// A repeat as the scenario writes it.
pub fn repeat_name(r: Repeat) -> &'static str {
    match r {
        Repeat::Once => "once",
        Repeat::PingPong => "ping_pong",
        Repeat::Loop => "loop",
    }
}

/// A TOML float that reads back as the same `f64` (always with a decimal point).
fn num(x: f64) -> String {
    format!("{x:?}")
}

/// A value from `lo` to `hi` (both included) in whole steps from `lo`, at two
/// decimals.
fn pick(rng: &mut ChaCha8Rng, lo: f64, hi: f64, step: f64) -> f64 {
    let steps = ((hi - lo) / step + 1e-9).floor().max(0.0) as u32;
    round2(lo + f64::from(rng.random_range(0..=steps)) * step)
}

/// `x` rounded to two decimals, so the text reads as the value drawn.
fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}
