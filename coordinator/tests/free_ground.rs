//! The share of the field's free ground a fleet plan's swaths see
//! ([`FleetPlan::free_ground`]), against a brute-force count on small fields.

use coordinator::FleetPlan;
use coordinator::fleet::{FleetPlanInput, plan_fleet};
use field_model::geometry::point_segment_distance;
use field_model::morphology::RefineParams;
use field_model::{Cell, Grid, Point};

fn input(g: Grid, safety_margin_m: f64) -> FleetPlanInput {
    let mut input = FleetPlanInput::coverage(g, vec![Point::new(0.5, 0.5)], 4.0, 7);
    input.refine = RefineParams {
        speck_radius_m: 0.0,
        gap_radius_m: 0.0,
        safety_margin_m,
    };
    input.max_turn_rad = std::f64::consts::FRAC_PI_2;
    input.ega.max_generations = 40;
    input
}

/// Free cells of `g` within `r` of some route of `plan`, one by one.
fn brute_force(g: &Grid, plan: &FleetPlan, r: f64) -> u64 {
    let near = |c: Cell| {
        plan.uavs.iter().any(|u| {
            u.route
                .windows(2)
                .any(|s| point_segment_distance(g.cell_center(c), s[0], s[1]) <= r)
        })
    };
    g.cells().filter(|c| g.is_free(*c) && near(*c)).count() as u64
}

#[test]
fn an_open_field_plan_sees_all_its_free_ground() {
    let g = Grid::new(12, 8, 1.0).expect("grid");
    let input = input(g, 0.0);
    let plan = plan_fleet(&input, None).expect("plan");
    let ground = plan.free_ground(&input.grid, 4.0);
    assert_eq!((ground.free_cells, ground.covered_cells), (96, 96));
    assert_eq!(ground.fraction(), 1.0);
    assert_eq!(plan.cells_covered, 96);
}

#[test]
fn the_free_ground_holds_the_margin_band_and_no_obstacle_cell() {
    // 30 x 20 cells with a 4 x 4 block in the middle, 2 m of margin around it.
    let mut g = Grid::new(30, 20, 1.0).expect("grid");
    for y in 8..12 {
        for x in 13..17 {
            g.set_obstacle(Cell::new(x, y), true);
        }
    }
    let input = input(g, 2.0);
    let gp = input.refined().expect("G'");
    let plan = plan_fleet(&input, None).expect("plan");
    assert_eq!(plan.coverage_fraction, 1.0);
    let ground = plan.free_ground(&input.grid, 4.0);
    assert_eq!(ground.free_cells, 600 - 16);
    assert_eq!(ground.covered_cells, brute_force(&input.grid, &plan, 2.0));
    // The band: free in G, not in G'. Routes keep out of it; swaths reach into it.
    let band = input
        .grid
        .cells()
        .filter(|c| input.grid.is_free(*c) && !gp.is_free(*c))
        .count() as u64;
    assert!(band >= 20, "a band of {band} cells");
    assert_eq!(plan.cells_to_cover as u64, ground.free_cells - band);
    assert!(
        ground.covered_cells > plan.cells_covered as u64,
        "{} of the free ground seen, {} cells to cover",
        ground.covered_cells,
        plan.cells_covered
    );
}
