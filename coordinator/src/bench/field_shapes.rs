//! The field-shapes table of `agrifleet bench plan` (issue 17): generated fields of
//! the shapes farms have, each planned as `agrifleet plan` plans a scenario.
//!
//! Each [`FieldShape`] is written as scenario text ([`FieldShape::scenario_text`]:
//! a `[field]` with a `boundary` polygon where the field is not a rectangle, obstacles
//! as `[[obstacles]]`), read by [`scenarios::Scenario::parse`] and planned by
//! [`FleetPlanInput::from_scenario`] and [`plan_fleet`]: the same path a scenario file
//! takes. Fleet settings are scenario 01's (1 m cells, 1.5 m margin, 90 deg turns,
//! starts placed by the loader along the south edge, the pentagon's 6 m inside its
//! slanted south edge: [`FieldShape::starts`]); the swath and the UAV count vary.
//!
//! **Area** in the ratio is the project's coverage lower bound: reachable free cells
//! of G' times the cell area, over the swath width (what [`FleetPlan`] calls
//! `coverage_lower_bound_m`), for every row. The polygon's own area is reported beside
//! it; on the two rectangles, whose edges are the grid's (outside the grid counts as
//! free, so nothing dilates in), the two are equal.
//!
//! [`FleetPlan`]: crate::fleet::FleetPlan

use crate::error::PlanError;
use crate::fleet::{FleetPlanInput, plan_fleet};
use serde::Serialize;
use std::fmt::Write;

/// A generated field of the field-shapes table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum FieldShape {
    /// 100 m x 60 m rectangle.
    Rect100x60,
    /// 400 m x 250 m rectangle.
    Rect400x250,
    /// An L: 200 m x 150 m with its north-east 100 m x 75 m quarter cut away.
    LShape,
    /// 200 m x 150 m rectangle with a 40 m x 30 m obstacle (a barn) inside.
    InnerObstacle,
    /// A convex pentagon of 5.11 ha, every edge slanted, in 290 m x 250 m.
    Pentagon,
}

/// An axis-aligned obstacle inside a generated field, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RectObstacle {
    /// South-west corner.
    pub min: [f64; 2],
    /// North-east corner.
    pub max: [f64; 2],
}

/// The L's boundary, counter-clockwise.
const L_BOUNDARY: [[f64; 2]; 6] = [
    [0.0, 0.0],
    [200.0, 0.0],
    [200.0, 75.0],
    [100.0, 75.0],
    [100.0, 150.0],
    [0.0, 150.0],
];

/// The pentagon's boundary, counter-clockwise.
const PENTAGON_BOUNDARY: [[f64; 2]; 5] = [
    [20.0, 0.0],
    [260.0, 30.0],
    [290.0, 175.0],
    [125.0, 250.0],
    [0.0, 135.0],
];

const BARN: [RectObstacle; 1] = [RectObstacle {
    min: [80.0, 60.0],
    max: [120.0, 90.0],
}];

/// Swath widths of the table, metres.
pub const SWATHS_M: [f64; 2] = [6.0, 12.0];
/// Fleet sizes of the table.
pub const FLEET_SIZES: [usize; 2] = [1, 3];

/// Issue 17's target for one UAV where Fields2Cover gives no figure: route over the
/// lower bound at most this.
pub const TARGET_RATIO_ELSEWHERE: f64 = 1.06;
/// Issue 17's target for three UAVs: total route at most this times the one-UAV route.
pub const TARGET_THREE_OVER_ONE: f64 = 1.03;

impl FieldShape {
    /// Every shape, in table order.
    pub const ALL: [FieldShape; 5] = [
        FieldShape::Rect100x60,
        FieldShape::Rect400x250,
        FieldShape::LShape,
        FieldShape::InnerObstacle,
        FieldShape::Pentagon,
    ];

    /// Name in the table.
    pub fn name(self) -> &'static str {
        match self {
            FieldShape::Rect100x60 => "rectangle 100 m x 60 m",
            FieldShape::Rect400x250 => "rectangle 400 m x 250 m",
            FieldShape::LShape => "L 200 m x 150 m less 100 m x 75 m",
            FieldShape::InnerObstacle => "rectangle 200 m x 150 m, 40 m x 30 m barn inside",
            FieldShape::Pentagon => "convex pentagon, slanted edges",
        }
    }

    /// The grid's extent, metres (width, height).
    pub fn extent_m(self) -> (f64, f64) {
        match self {
            FieldShape::Rect100x60 => (100.0, 60.0),
            FieldShape::Rect400x250 => (400.0, 250.0),
            FieldShape::LShape | FieldShape::InnerObstacle => (200.0, 150.0),
            FieldShape::Pentagon => (290.0, 250.0),
        }
    }

    /// The boundary polygon, when the field is not its whole grid.
    pub fn boundary(self) -> Option<&'static [[f64; 2]]> {
        match self {
            FieldShape::LShape => Some(&L_BOUNDARY),
            FieldShape::Pentagon => Some(&PENTAGON_BOUNDARY),
            _ => None,
        }
    }

    /// Obstacles inside the field.
    pub fn obstacles(self) -> &'static [RectObstacle] {
        match self {
            FieldShape::InnerObstacle => &BARN,
            _ => &[],
        }
    }

    /// The field's free area as drawn: the polygon (or the rectangle) less its
    /// obstacles, square metres.
    pub fn polygon_area_m2(self) -> f64 {
        let (w, h) = self.extent_m();
        let outline = self.boundary().map_or(w * h, shoelace_area);
        let holes: f64 = self
            .obstacles()
            .iter()
            .map(|o| (o.max[0] - o.min[0]) * (o.max[1] - o.min[1]))
            .sum();
        outline - holes
    }

    /// Fields2Cover 2.1's published route / (area / swath) for this field and swath
    /// (one vehicle), as issue 17 quotes it; `None` where the issue gives none. Not
    /// measured here: Fields2Cover does not run on this machine (no network).
    pub fn fields2cover_published(self, swath_m: f64) -> Option<f64> {
        let six = (swath_m - 6.0).abs() < 1e-9;
        let twelve = (swath_m - 12.0).abs() < 1e-9;
        match self {
            FieldShape::Rect100x60 if six => Some(1.085),
            FieldShape::Rect100x60 if twelve => Some(1.151),
            FieldShape::Rect400x250 if six => Some(1.031),
            FieldShape::Rect400x250 if twelve => Some(1.053),
            _ => None,
        }
    }

    /// Starts the loader is not left to place, metres. On the pentagon its south-edge
    /// placement (a row the margin away from the edge) lands in a cell G' blocks: the
    /// slanted edge's cut cells are obstacles and the margin dilates them. There UAV
    /// `i` of `n` starts 6 m north of the south edge, `(i + 0.5) / n` of the way along.
    pub fn starts(self, uavs: usize) -> Option<Vec<[f64; 2]>> {
        if self != FieldShape::Pentagon {
            return None;
        }
        let ([x0, y0], [x1, y1]) = (PENTAGON_BOUNDARY[0], PENTAGON_BOUNDARY[1]);
        Some(
            (0..uavs)
                .map(|i| {
                    let f = (i as f64 + 0.5) / uavs as f64;
                    let x = (x0 + f * (x1 - x0)).floor() + 0.5;
                    let y = (y0 + (x - x0) * (y1 - y0) / (x1 - x0) + 6.0).floor() + 0.5;
                    [x, y]
                })
                .collect(),
        )
    }

    /// The field as scenario text: 1 m cells, scenario 01's UAV, `swath_m` swaths,
    /// `uavs` UAVs placed by the loader (or at [`FieldShape::starts`]).
    pub fn scenario_text(self, swath_m: f64, uavs: usize) -> String {
        let (w, h) = self.extent_m();
        let point = |p: &[f64; 2]| format!("[{:.1}, {:.1}]", p[0], p[1]);
        let boundary = self.boundary().map_or(String::new(), |b| {
            let pts: Vec<String> = b.iter().map(point).collect();
            format!("boundary = [{}]\n", pts.join(", "))
        });
        let mut obstacles = String::new();
        for (i, o) in self.obstacles().iter().enumerate() {
            let _ = write!(
                obstacles,
                "\n[[obstacles]]\nname = \"obstacle {i}\"\nshape = \"rect\"\nmin = {}\nmax = {}\n",
                point(&o.min),
                point(&o.max)
            );
        }
        let starts = self.starts(uavs).map_or(String::new(), |v| {
            let pts: Vec<String> = v.iter().map(point).collect();
            format!("starts = [{}]\n", pts.join(", "))
        });
        format!(
            r#"# Generated by `agrifleet bench plan`: {name}, {swath_m} m swaths, {uavs} UAVs.
name = "bench_field_shape"
description = "{name}"
seed = 1

[field]
width_m = {w:.1}
height_m = {h:.1}
cell_size_m = 1.0
flight_floor_m = 2.0
{boundary}{obstacles}
[fleet]
count = {uavs}
{starts}cruise_speed_mps = 6.0
max_turn_deg = 90.0
sensor_radius_m = 15.0
swath_width_m = {swath_m:.1}
battery_wh = 2000.0
safety_margin_m = 1.5
altitude_m = 5.0

[mission]
kind = "coverage"
max_sim_s = 100000.0
"#,
            name = self.name(),
        )
    }

    /// The planning input of [`FieldShape::scenario_text`], as `agrifleet plan` makes it.
    pub fn input(self, swath_m: f64, uavs: usize) -> Result<FleetPlanInput, PlanError> {
        let text = self.scenario_text(swath_m, uavs);
        let s = scenarios::Scenario::parse(&text, "bench_field_shape.toml")
            .map_err(|e| PlanError::Scenario(e.to_string()))?;
        FleetPlanInput::from_scenario(&s)
    }
}

/// Area of a simple polygon, square metres (either orientation).
fn shoelace_area(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    let twice: f64 = (0..n)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum();
    twice.abs() / 2.0
}

/// One row of the field-shapes table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FieldShapeRow {
    /// [`FieldShape::name`].
    pub field: String,
    /// The shape.
    pub shape: FieldShape,
    /// Swath width, metres.
    pub swath_m: f64,
    /// UAVs.
    pub uavs: usize,
    /// [`FieldShape::polygon_area_m2`].
    pub polygon_area_m2: f64,
    /// Reachable free cells of G' times the cell area, square metres: the area of
    /// the ratio.
    pub free_area_m2: f64,
    /// `free_area_m2 / swath_m`, metres: the lower-bound unit.
    pub lower_bound_m: f64,
    /// Sum of the route lengths, metres.
    pub route_m: f64,
    /// `route_m / lower_bound_m`.
    pub ratio: f64,
    /// The routes without their approach legs ([`crate::fleet::UavPlan::approach_m`])
    /// over `lower_bound_m`: the pattern alone, as Fields2Cover's routes (which have
    /// no start) measure it. `None` where an approach is not found. Not the target's
    /// figure: `ratio` is.
    pub pattern_ratio: Option<f64>,
    /// `ratio` of the same plan with the local search on
    /// ([`super::contenders::LOCAL_SEARCH_PASSES`] passes; off in the default plan).
    pub local_search_ratio: f64,
    /// Covered / reachable free cells of G'.
    pub coverage_fraction: f64,
    /// Wall time of `plan_fleet` (partition and every UAV's plan), seconds.
    pub plan_s: f64,
    /// Three UAVs: their total route over the one-UAV route on the same field and
    /// swath.
    pub over_one_uav: Option<f64>,
    /// [`FieldShape::fields2cover_published`] (one UAV only).
    pub fields2cover_published: Option<f64>,
    /// Issue 17's target: on `ratio` for one UAV (Fields2Cover's figure, else
    /// [`TARGET_RATIO_ELSEWHERE`]), on `over_one_uav` for three
    /// ([`TARGET_THREE_OVER_ONE`]).
    pub target: f64,
    /// Why the row failed, if it did (the figures are then zero).
    pub error: Option<String>,
}

impl FieldShapeRow {
    /// Whether the row meets its target (full coverage included); `false` on failure.
    pub fn meets_target(&self) -> bool {
        if self.error.is_some() || self.coverage_fraction < 1.0 {
            return false;
        }
        match self.over_one_uav {
            Some(x) => x <= self.target,
            None => self.ratio <= self.target,
        }
    }
}

/// Plans every shape, swath and fleet size of the table, timing `plan_fleet` with
/// `now` (seconds). Rows: shape, then swath, then UAVs (1 before 3).
pub fn field_shape_rows(now: &dyn Fn() -> f64) -> Vec<FieldShapeRow> {
    let mut rows = Vec::new();
    for shape in FieldShape::ALL {
        for swath_m in SWATHS_M {
            let mut one_uav_m: Option<f64> = None;
            for uavs in FLEET_SIZES {
                let mut row = FieldShapeRow {
                    field: shape.name().to_string(),
                    shape,
                    swath_m,
                    uavs,
                    polygon_area_m2: shape.polygon_area_m2(),
                    free_area_m2: 0.0,
                    lower_bound_m: 0.0,
                    route_m: 0.0,
                    ratio: 0.0,
                    pattern_ratio: None,
                    local_search_ratio: 0.0,
                    coverage_fraction: 0.0,
                    plan_s: 0.0,
                    over_one_uav: None,
                    fields2cover_published: if uavs == 1 {
                        shape.fields2cover_published(swath_m)
                    } else {
                        None
                    },
                    target: if uavs == 1 {
                        shape
                            .fields2cover_published(swath_m)
                            .unwrap_or(TARGET_RATIO_ELSEWHERE)
                    } else {
                        TARGET_THREE_OVER_ONE
                    },
                    error: None,
                };
                let planned = shape.input(swath_m, uavs).and_then(|input| {
                    let t0 = now();
                    let plan = plan_fleet(&input, None)?;
                    let dt = now() - t0;
                    let mut searched = input.clone();
                    searched.coverage.local_search_passes = super::contenders::LOCAL_SEARCH_PASSES;
                    let ls = plan_fleet(&searched, None)?;
                    Ok((input, plan, dt, ls.coverage_ratio))
                });
                match planned {
                    Ok((input, plan, dt, ls_ratio)) => {
                        row.local_search_ratio = ls_ratio;
                        let s = input.grid.cell_size();
                        row.free_area_m2 = plan.cells_to_cover as f64 * s * s;
                        row.lower_bound_m = plan.coverage_lower_bound_m;
                        row.route_m = plan.total_length_m;
                        row.ratio = plan.coverage_ratio;
                        row.pattern_ratio = plan
                            .uavs
                            .iter()
                            .map(|u| u.approach_m().map(|a| u.length_m - a))
                            .sum::<Option<f64>>()
                            .map(|m| m / plan.coverage_lower_bound_m.max(1e-9));
                        row.coverage_fraction = plan.coverage_fraction;
                        row.plan_s = dt;
                        if uavs == 1 {
                            one_uav_m = Some(plan.total_length_m);
                        } else {
                            row.over_one_uav = one_uav_m.map(|one| plan.total_length_m / one);
                        }
                    }
                    Err(e) => row.error = Some(e.to_string()),
                }
                rows.push(row);
            }
        }
    }
    rows
}

/// The field-shapes table as Markdown.
pub fn field_shape_table(rows: &[FieldShapeRow]) -> String {
    let mut out = String::from(
        "| field | swath m | UAVs | polygon area m2 | free G' area m2 | area / swath m | route m | route / (area / swath) | same without the approach from the start | route / (area / swath) with `local_search = 20` | Fields2Cover 2.1, published (quoted in issue 17) | covered | plan s | 3 UAVs total / 1 UAV | target | met |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        if let Some(e) = &r.error {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {:.0} | failed: {e} | | | | | | | | | | | no |",
                r.field, r.swath_m, r.uavs, r.polygon_area_m2
            );
            continue;
        }
        let target = if r.uavs == 1 {
            format!("ratio <= {}", r.target)
        } else {
            format!("total / 1 UAV <= {}", r.target)
        };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {:.0} | {:.0} | {:.1} | {:.1} | {:.4} | {} | {:.4} | {} | {:.4} | {:.2} | {} | {target} | {} |",
            r.field,
            r.swath_m,
            r.uavs,
            r.polygon_area_m2,
            r.free_area_m2,
            r.lower_bound_m,
            r.route_m,
            r.ratio,
            r.pattern_ratio
                .map_or("-".to_string(), |x| format!("{x:.4}")),
            r.local_search_ratio,
            r.fields2cover_published
                .map_or("-".to_string(), |x| format!("{x:.3}")),
            r.coverage_fraction,
            r.plan_s,
            r.over_one_uav
                .map_or("-".to_string(), |x| format!("{x:.4}")),
            if r.meets_target() { "yes" } else { "no" },
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shapes_have_the_stated_areas_and_outlines() {
        assert_eq!(FieldShape::Rect100x60.polygon_area_m2(), 6000.0);
        assert_eq!(FieldShape::Rect400x250.polygon_area_m2(), 100_000.0);
        assert_eq!(FieldShape::LShape.polygon_area_m2(), 30_000.0 - 7500.0);
        assert_eq!(
            FieldShape::InnerObstacle.polygon_area_m2(),
            30_000.0 - 1200.0
        );
        let pentagon = FieldShape::Pentagon.polygon_area_m2();
        assert_eq!(pentagon, 51_100.0);
        // Convex, five-sided, every edge slanted (neither axis-parallel).
        let b = FieldShape::Pentagon.boundary().expect("a boundary");
        assert_eq!(b.len(), 5);
        for i in 0..5 {
            let (p, q, r) = (b[i], b[(i + 1) % 5], b[(i + 2) % 5]);
            let cross = (q[0] - p[0]) * (r[1] - q[1]) - (q[1] - p[1]) * (r[0] - q[0]);
            assert!(cross > 0.0, "turn at vertex {} is not convex", (i + 1) % 5);
            assert!(q[0] != p[0] && q[1] != p[1], "edge {i} is axis-parallel");
        }
    }

    #[test]
    fn the_scenario_text_loads_into_the_field_drawn() {
        for shape in FieldShape::ALL {
            let input = shape
                .input(6.0, 3)
                .unwrap_or_else(|e| panic!("{shape:?}: {e}"));
            let (w, h) = shape.extent_m();
            assert_eq!(
                (input.grid.width(), input.grid.height()),
                (w as u32, h as u32)
            );
            assert_eq!(input.grid.cell_size(), 1.0);
            assert_eq!(input.starts.len(), 3);
            assert_eq!(input.coverage.swath_width_m, 6.0);
            // Free cells of G (before the margin): a cell is free only when its square
            // lies inside the polygon, so the free area is at most the polygon's and,
            // with edges on cell lines, exactly it.
            let free = input
                .grid
                .cells()
                .filter(|c| input.grid.is_free(*c))
                .count() as f64;
            let area = shape.polygon_area_m2();
            if shape == FieldShape::Pentagon {
                // Slanted edges lose the cells they cut: at most about one cell per
                // metre of perimeter (about 870 m).
                assert!(free < area && free > area - 900.0, "pentagon free {free}");
            } else {
                assert_eq!(free, area, "{shape:?}");
            }
        }
    }

    #[test]
    fn the_table_has_every_row_and_its_figures_agree() {
        let t0 = std::time::Instant::now();
        let now = || t0.elapsed().as_secs_f64();
        let rows = field_shape_rows(&now);
        assert_eq!(
            rows.len(),
            FieldShape::ALL.len() * SWATHS_M.len() * FLEET_SIZES.len()
        );
        let mut k = 0;
        for shape in FieldShape::ALL {
            for swath in SWATHS_M {
                for uavs in FLEET_SIZES {
                    let r = &rows[k];
                    k += 1;
                    let at = format!("{shape:?}, {swath} m, {uavs} UAVs");
                    assert_eq!((r.shape, r.swath_m, r.uavs), (shape, swath, uavs), "{at}");
                    assert_eq!(r.error, None, "{at}");
                    assert_eq!(r.polygon_area_m2, shape.polygon_area_m2(), "{at}");
                    // The area of the ratio is G''s: never more than the polygon's, equal
                    // on the rectangles (their edges are the grid's).
                    assert!(r.free_area_m2 <= r.polygon_area_m2, "{at}");
                    if shape.boundary().is_none() && shape.obstacles().is_empty() {
                        assert_eq!(r.free_area_m2, r.polygon_area_m2, "{at}");
                    }
                    assert!(
                        (r.lower_bound_m - r.free_area_m2 / swath).abs() < 1e-6,
                        "{at}"
                    );
                    assert!((r.ratio - r.route_m / r.lower_bound_m).abs() < 1e-9, "{at}");
                    assert!(r.coverage_fraction > 0.99, "{at}: {}", r.coverage_fraction);
                    // The pattern is the route less a positive approach.
                    let pattern = r.pattern_ratio.expect("every route enters a swath");
                    assert!(pattern < r.ratio && pattern > 0.9, "{at}: {pattern}");
                    // The local search keeps only routes that fly shorter.
                    assert!(r.local_search_ratio <= r.ratio, "{at}");
                    assert_eq!(
                        r.fields2cover_published,
                        if uavs == 1 {
                            shape.fields2cover_published(swath)
                        } else {
                            None
                        },
                        "{at}"
                    );
                    if uavs == 1 {
                        assert_eq!(r.over_one_uav, None, "{at}");
                    } else {
                        let one = &rows[k - 2];
                        assert_eq!(one.uavs, 1);
                        assert_eq!(r.over_one_uav, Some(r.route_m / one.route_m), "{at}");
                        assert_eq!(r.target, TARGET_THREE_OVER_ONE);
                    }
                }
            }
        }
        let md = field_shape_table(&rows);
        assert_eq!(md.lines().count(), 2 + rows.len());
        assert!(md.contains("| 1.085 |") && md.contains("| 1.053 |"));
    }

    #[test]
    fn fields2cover_figures_are_the_ones_issue_17_quotes_and_nowhere_else() {
        use FieldShape::*;
        assert_eq!(Rect100x60.fields2cover_published(6.0), Some(1.085));
        assert_eq!(Rect100x60.fields2cover_published(12.0), Some(1.151));
        assert_eq!(Rect400x250.fields2cover_published(6.0), Some(1.031));
        assert_eq!(Rect400x250.fields2cover_published(12.0), Some(1.053));
        for s in [LShape, InnerObstacle, Pentagon] {
            for w in SWATHS_M {
                assert_eq!(s.fields2cover_published(w), None);
            }
        }
    }
}
