//! Keeping G' up to date after a field change: a full `refine` of the new G against
//! `Refinement::update`, on a 1000 x 1000 farm at 2 m cells like scenario 05.
//!
//! `cargo bench -p field_model --bench refinement`
//!
//! The farm (2 km x 2 km, seeded) has windbreaks of trees, hedges, buildings and ponds.
//! The radii are those scenario 05 refines with (`[refine] gap_radius_m = 4.0`, safety
//! margin 4 m as `dilation_for_cell_clearance(4.0, 2.0)`, no speck removal), and once
//! with a 4 m speck radius too (the reconstruction's clusters in the window). The change
//! is a 5 m obstacle (a disc of 2.5 m radius) appearing either 3 m from a building
//! (`near`: the closing seals the gap) or at the free spot farthest from every obstacle,
//! 100 m or more inside the field (`far`).

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use field_model::distance::DistanceField;
use field_model::morphology::{RefineParams, Refinement, refine};
use field_model::{Cell, Grid, Point, Shape};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

const SIDE: u32 = 1000;
const CELL_M: f64 = 2.0;

fn mark(grid: &mut Grid, shape: &Shape) {
    for c in shape.cells(grid) {
        grid.set_obstacle(c, true);
    }
}

/// A seeded farm: tree windbreaks, hedges, buildings, ponds.
fn farm() -> Grid {
    let mut g = Grid::new(SIDE, SIDE, CELL_M).expect("farm grid");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let extent = SIDE as f64 * CELL_M;
    for _ in 0..6 {
        // A windbreak: a row of trees 25 m apart, crowns 5-7 m.
        let (x0, y) = (rng.random_range(0.0..1000.0), rng.random_range(0.0..extent));
        for k in 0..rng.random_range(20..50) {
            let center = Point::new(x0 + 25.0 * k as f64, y);
            let radius = rng.random_range(2.5..3.5);
            mark(&mut g, &Shape::Circle { center, radius });
        }
    }
    for _ in 0..4 {
        // A hedge 3 m wide and 200-600 m long.
        let (x, y) = (rng.random_range(0.0..1400.0), rng.random_range(0.0..extent));
        let len = rng.random_range(200.0..600.0);
        let max = Point::new(x + len, y + 3.0);
        mark(
            &mut g,
            &Shape::Rect {
                min: Point::new(x, y),
                max,
            },
        );
    }
    for _ in 0..12 {
        let (w, h) = (rng.random_range(10.0..40.0), rng.random_range(8.0..25.0));
        let x = rng.random_range(0.0..extent - w);
        let y = rng.random_range(0.0..extent - h);
        let max = Point::new(x + w, y + h);
        mark(
            &mut g,
            &Shape::Rect {
                min: Point::new(x, y),
                max,
            },
        );
    }
    for _ in 0..3 {
        let center = Point::new(rng.random_range(0.0..extent), rng.random_range(0.0..extent));
        let radius = rng.random_range(15.0..40.0);
        mark(&mut g, &Shape::Circle { center, radius });
    }
    g
}

/// A free cell 3 m (+- one cell) from an obstacle, nearest the field's centre, and the
/// cell farthest from every obstacle among those 100 m or more from the field's edge.
fn spots(g: &Grid) -> (Cell, Cell) {
    let d = DistanceField::new(g);
    let inner = |c: &Cell| (50..SIDE - 50).contains(&c.x) && (50..SIDE - 50).contains(&c.y);
    let far = g
        .cells()
        .filter(inner)
        .max_by_key(|c| d.distance_cells_sq(*c))
        .expect("cells");
    let mid = Cell::new(SIDE / 2, SIDE / 2);
    let near = g
        .cells()
        .filter(|c| (2.9..=4.1).contains(&d.distance_m(*c)))
        .min_by_key(|c| c.chebyshev(mid))
        .expect("a cell near an obstacle");
    (near, far)
}

fn benches(c: &mut Criterion) {
    let g = farm();
    let (near, far) = spots(&g);
    let scenario_05 = RefineParams {
        speck_radius_m: 0.0,
        gap_radius_m: 4.0,
        safety_margin_m: RefineParams::dilation_for_cell_clearance(4.0, CELL_M),
    };
    let with_specks = RefineParams {
        speck_radius_m: 4.0,
        ..scenario_05
    };
    let mut group = c.benchmark_group("refinement_1000x1000_2m");
    group.sample_size(20);
    for (pname, params) in [("05", scenario_05), ("05_specks_4m", with_specks)] {
        let base = Refinement::new(&g, &params).expect("refine");
        if pname == "05" {
            group.bench_function("full_refine", |b| b.iter(|| refine(black_box(&g), &params)));
        }
        for (spot_name, spot) in [("near", near), ("far", far)] {
            let mut changed = g.clone();
            let center = changed.cell_center(spot);
            mark(
                &mut changed,
                &Shape::Circle {
                    center,
                    radius: 2.5,
                },
            );
            // The update must agree with the full refine.
            let mut check = base.clone();
            let stats = check.update(&changed).expect("update");
            assert_eq!(check.grid(), &refine(&changed, &params).expect("refine"));
            eprintln!("{pname} {spot_name} at {spot:?}: {stats:?}");
            group.bench_function(format!("update_{pname}_5m_obstacle_{spot_name}"), |b| {
                b.iter_batched(
                    || base.clone(),
                    |mut r| r.update(black_box(&changed)).map(|s| s.refined_changed),
                    BatchSize::LargeInput,
                )
            });
        }
    }
    group.finish();
}

criterion_group!(refinement, benches);
criterion_main!(refinement);
