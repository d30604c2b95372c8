//! Rasterising a scenario onto the grid, and placing UAV starts.
//!
//! The known base is rasterised once; the true field is that same grid plus the
//! hidden obstacles' cells, so the two differ exactly where hidden obstacles are.

use crate::config::FieldSpec;
use crate::picture::Picture;
use crate::scenario::{Obstacle, Scenario, Zone, ZoneKind};
use field_model::{Cell, FieldError, Grid, Point, Shape};
use std::collections::HashSet;

/// The static grid the coordinator knows: the picture (if any), the cells outside
/// the boundary (if any), obstacles, no-fly zones as obstacles and in the no-fly
/// layer, interest weights in the interest layer (the largest weight where interest
/// zones overlap).
pub(crate) fn known_base(
    field: &FieldSpec,
    picture: Option<Picture>,
    obstacles: &[Obstacle],
    zones: &[Zone],
    boundary: Option<&[Point]>,
) -> Result<Grid, FieldError> {
    let mut g = match picture {
        Some(p) => Grid::from_occupancy(p.width, p.height, field.cell_size_m, p.occupancy)?,
        None => Grid::new(field.width_cells, field.height_cells, field.cell_size_m)?,
    };
    if let Some(b) = boundary {
        for c in crate::boundary::outside_cells(&g, b) {
            g.set_obstacle(c, true);
        }
    }
    for o in obstacles {
        for c in o.shape.cells(&g) {
            g.set_obstacle(c, true);
        }
    }
    let n = g.len();
    for z in zones {
        let cells = z.shape.cells(&g);
        match z.kind {
            ZoneKind::NoFly => {
                for c in cells {
                    g.set_obstacle(c, true);
                    let i = g.index(c);
                    g.layers.no_fly.set(i, true, n);
                }
            }
            ZoneKind::Interest { weight } => {
                let w = weight as f32;
                for c in cells {
                    let i = g.index(c);
                    if g.layers.interest.get(i) < w {
                        g.layers.interest.set(i, w, n);
                    }
                }
            }
        }
    }
    Ok(g)
}

/// The cells a set of shapes covers, row-major, without duplicates.
pub(crate) fn shape_cells<'a>(grid: &Grid, shapes: impl Iterator<Item = &'a Shape>) -> Vec<Cell> {
    let mut cells: Vec<Cell> = shapes.flat_map(|s| s.cells(grid)).collect();
    cells.sort_unstable_by_key(|c| (c.y, c.x));
    cells.dedup();
    cells
}

/// Says what blocks a cell at t = 0, for error messages: the first obstacle, hidden
/// obstacle, no-fly zone or event found there.
pub(crate) fn blocker(s: &Scenario, c: Cell) -> String {
    let g = &s.known_base;
    let named = |what: &str, name: &str, key: String| {
        if name == key {
            format!("{what} {key}")
        } else {
            format!("{what} '{name}' ({key})")
        }
    };
    // A shape from field.geojson is named by its feature there.
    let key = |section: &str, i: usize, feature: Option<usize>| match feature {
        Some(f) => format!("features[{f}] of field.geojson"),
        None => format!("{section}[{i}]"),
    };
    if let Some(o) = s.obstacles.iter().find(|o| o.shape.overlaps_cell(g, c)) {
        return named("obstacle", &o.name, key("obstacles", o.entry, o.feature));
    }
    if let Some(o) = s.hidden.iter().find(|o| o.shape.overlaps_cell(g, c)) {
        return named(
            "hidden obstacle",
            &o.name,
            key("hidden", o.entry, o.feature),
        );
    }
    if let Some((i, z)) = s
        .zones
        .iter()
        .enumerate()
        .find(|(_, z)| z.kind == ZoneKind::NoFly && z.shape.overlaps_cell(g, c))
    {
        return named("no-fly zone", &z.name, key("zones", i, z.feature));
    }
    if let Some(b) = &s.boundary
        && crate::boundary::is_outside(g, b, c)
    {
        let from = if s.field.geojson.is_some() {
            "field.geojson"
        } else {
            "field.boundary"
        };
        return format!("the area outside the field boundary ({from})");
    }
    if let Some((i, e)) = s.crops.iter().enumerate().find(|(_, e)| {
        e.event.height_at(0.0) > s.field.flight_floor_m && e.event.shape.overlaps_cell(g, c)
    }) {
        return named(
            "crop taller than the flight floor at t = 0:",
            &e.event.name,
            format!("crops[{i}]"),
        );
    }
    if let Some((i, e)) = s.obstructions.iter().enumerate().find(|(_, e)| {
        e.event.start_s <= 0.0 && e.event.end_s > 0.0 && e.event.shape.overlaps_cell(g, c)
    }) {
        return named(
            "obstruction present at t = 0:",
            &e.event.name,
            format!("obstructions[{i}]"),
        );
    }
    if let Some((i, e)) = s.equipment.iter().enumerate().find(|(_, e)| {
        e.event
            .footprint_at(0.0)
            .is_some_and(|f| f.overlaps_cell(g, c))
    }) {
        return named(
            "equipment at t = 0:",
            &e.event.name,
            format!("equipment[{i}]"),
        );
    }
    if s.field.occupancy_png.is_some() {
        return "a dark pixel of field.occupancy_png".to_string();
    }
    format!("an obstacle cell ({}, {})", c.x, c.y)
}

/// One start per UAV along the south edge. UAV `i` aims at the column `(i + 0.5) / n`
/// of the way east. Rows are tried from the first one whose centre keeps the safety
/// margin from the south edge, northward (then the rows below it); in each row the
/// UAVs still without a start take, in order, the nearest free cell that keeps the
/// margin from every obstacle and is not taken. If cells keeping the margin run out,
/// the nearest free cells will do. `None` when there are fewer free cells than UAVs.
pub(crate) fn place_starts(occ: &Grid, count: usize, margin_m: f64) -> Option<Vec<Point>> {
    if occ.free_count() < count {
        return None;
    }
    let (w, h) = (occ.width() as usize, occ.height() as usize);
    let s = occ.cell_size();
    // Distance from a cell centre to the nearest obstacle square is at least the
    // centre-to-centre distance minus half the square's diagonal.
    let dist2 = squared_distance_to_obstacles(occ);
    let keeps_margin = |i: usize| {
        let d = dist2[i].sqrt() * s - s * std::f64::consts::FRAC_1_SQRT_2;
        d >= margin_m
    };
    let first_row = ((margin_m / s - 0.5).ceil().max(0.0) as usize).min(h - 1);
    let rows: Vec<usize> = (first_row..h).chain(0..first_row).collect();
    let targets: Vec<usize> = (0..count)
        .map(|i| ((((i as f64) + 0.5) / count as f64 * w as f64).floor() as usize).min(w - 1))
        .collect();
    let mut starts: Vec<Option<Cell>> = vec![None; count];
    let mut taken: HashSet<usize> = HashSet::with_capacity(count);
    let mut left = count;
    for strict in [true, false] {
        for &y in &rows {
            if left == 0 {
                break;
            }
            let mut columns: Vec<usize> = (0..w)
                .filter(|&x| {
                    let i = y * w + x;
                    occ.is_free_index(i) && (!strict || keeps_margin(i)) && !taken.contains(&i)
                })
                .collect();
            for (uav, start) in starts.iter_mut().enumerate() {
                if columns.is_empty() {
                    break;
                }
                if start.is_some() {
                    continue;
                }
                let t = targets[uav];
                let k = columns.partition_point(|&x| x < t);
                // The nearer of the columns either side of the target (west on a tie).
                let pick = match (k.checked_sub(1), columns.get(k)) {
                    (Some(a), Some(&b)) if t - columns[a] <= b - t => a,
                    (_, Some(_)) => k,
                    (Some(a), None) => a,
                    (None, None) => break,
                };
                let x = columns.remove(pick);
                taken.insert(y * w + x);
                *start = Some(Cell::new(x as u32, y as u32));
                left -= 1;
            }
        }
    }
    starts
        .into_iter()
        .map(|c| c.map(|c| occ.cell_center(c)))
        .collect()
}

/// Squared Euclidean distance, in cells, from each cell centre to the nearest
/// obstacle cell centre (Felzenszwalb and Huttenlocher's linear-time transform);
/// `f64::INFINITY` everywhere when there is no obstacle.
fn squared_distance_to_obstacles(g: &Grid) -> Vec<f64> {
    let (w, h) = (g.width() as usize, g.height() as usize);
    let inf = f64::INFINITY;
    let mut d: Vec<f64> = (0..g.len())
        .map(|i| if g.is_free_index(i) { inf } else { 0.0 })
        .collect();
    let mut f = vec![0.0; w.max(h)];
    let mut out = vec![0.0; w.max(h)];
    let mut v = vec![0usize; w.max(h)];
    let mut z = vec![0.0; w.max(h) + 1];
    // Columns, then rows.
    for x in 0..w {
        for y in 0..h {
            f[y] = d[y * w + x];
        }
        edt_1d(&f[..h], &mut out[..h], &mut v, &mut z);
        for y in 0..h {
            d[y * w + x] = out[y];
        }
    }
    for y in 0..h {
        f[..w].copy_from_slice(&d[y * w..(y + 1) * w]);
        edt_1d(&f[..w], &mut out[..w], &mut v, &mut z);
        d[y * w..(y + 1) * w].copy_from_slice(&out[..w]);
    }
    d
}

/// One-dimensional squared distance transform of sampled function `f` (lower
/// envelope of parabolas). Infinite samples are skipped; all-infinite stays infinite.
fn edt_1d(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let mut k: isize = -1;
    for q in 0..n {
        if !f[q].is_finite() {
            continue;
        }
        loop {
            if k < 0 {
                k = 0;
                v[0] = q;
                z[0] = f64::NEG_INFINITY;
                z[1] = f64::INFINITY;
                break;
            }
            let p = v[k as usize];
            let sep =
                ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            if sep <= z[k as usize] {
                k -= 1;
                continue;
            }
            k += 1;
            v[k as usize] = q;
            z[k as usize] = sep;
            z[k as usize + 1] = f64::INFINITY;
            break;
        }
    }
    if k < 0 {
        out.iter_mut().for_each(|o| *o = f64::INFINITY);
        return;
    }
    let mut j = 0usize;
    for (q, o) in out.iter_mut().enumerate() {
        while z[j + 1] < q as f64 {
            j += 1;
        }
        let p = v[j];
        let dq = q as f64 - p as f64;
        *o = dq * dq + f[p];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_spread_along_the_south_edge_and_keep_the_margin() {
        let mut g = Grid::new(40, 20, 1.0).expect("grid");
        // A wall on the south edge under the second UAV's column.
        for x in 25..35 {
            for y in 0..4 {
                g.set_obstacle(Cell::new(x, y), true);
            }
        }
        let starts = place_starts(&g, 2, 2.0).expect("room for two");
        assert_eq!(starts.len(), 2);
        for p in &starts {
            let c = g.cell_at(*p).expect("inside");
            assert!(g.is_free(c));
            assert!(p.y >= 2.0, "keeps the margin from the south edge: {p:?}");
        }
        assert!(starts[0].x < starts[1].x, "spread west to east: {starts:?}");
    }

    #[test]
    fn distance_transform_matches_brute_force() {
        let g = Grid::from_ascii(
            &[
                "#.........",
                "..........",
                "....#.....",
                "..........",
                ".........#",
            ],
            1.0,
        )
        .expect("grid");
        let d = squared_distance_to_obstacles(&g);
        let obstacles: Vec<Cell> = g.cells().filter(|&c| !g.is_free(c)).collect();
        for c in g.cells() {
            let brute = obstacles
                .iter()
                .map(|o| {
                    let (dx, dy) = (c.x as f64 - o.x as f64, c.y as f64 - o.y as f64);
                    dx * dx + dy * dy
                })
                .fold(f64::INFINITY, f64::min);
            assert_eq!(d[g.index(c)], brute, "{c:?}");
        }
        let open = Grid::new(4, 3, 1.0).expect("grid");
        assert!(
            squared_distance_to_obstacles(&open)
                .iter()
                .all(|v| v.is_infinite())
        );
    }

    #[test]
    fn too_few_free_cells_is_none() {
        let g = Grid::from_ascii(&["#.#"], 1.0).expect("grid");
        assert!(place_starts(&g, 2, 0.0).is_none());
        assert_eq!(
            place_starts(&g, 1, 5.0).map(|v| v.len()),
            Some(1),
            "falls back past the margin"
        );
    }
}
