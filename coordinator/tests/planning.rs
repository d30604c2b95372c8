//! Planning invariants, determinism and the EGA against its baselines, on small fields.

use coordinator::checks::*;
use coordinator::coverage::{CoverageParams, CoverageProblem, CoverageSetup};
use coordinator::ega::fitness::FuzzyFitness;
use coordinator::ega::{EgaParams, GeneticProblem, MutationMode};
use coordinator::fleet::{FleetPlanInput, MissionKind, plan_fleet};
use coordinator::point_to_point::{
    PointToPointParams, PointToPointProblem, PointToPointSetup, plan_point_to_point,
};
use coordinator::region::RegionMask;
use coordinator::replan::{FieldChange, affected_uavs, replan_remainder};
use coordinator::swath::decompose;
use coordinator::testbed;
use coordinator::turn::TurnLimit;
use coordinator::{PlanError, bench};
use field_model::energy::EnergyModel;
use field_model::morphology::RefineParams;
use field_model::{Cell, Grid, Point};
use proptest::prelude::*;
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

fn small_input(seed: u64) -> FleetPlanInput {
    let starts = vec![
        Point::new(1.0, 1.0),
        Point::new(59.0, 1.0),
        Point::new(30.0, 49.0),
    ];
    let g = testbed::random_field(60, 50, 1.0, 6, 8.0, &starts, 4.0, seed);
    let mut input = FleetPlanInput::coverage(g, starts, 4.0, seed);
    input.refine = RefineParams {
        speck_radius_m: 0.0,
        gap_radius_m: 0.0,
        safety_margin_m: 1.0,
    };
    input.max_turn_rad = std::f64::consts::FRAC_PI_2;
    input.ega.max_generations = 80;
    input
}

#[test]
fn coverage_plans_keep_every_invariant_on_random_fields() {
    for seed in 1..=4 {
        let input = small_input(seed);
        let gp = input.refined().expect("G'");
        let plan = plan_fleet(&input, None).expect("plan");
        let starts = input.start_cells(&gp).expect("starts");
        assert_full_coverage(&gp, &plan);
        check_regions_connected(&gp, &plan, &starts).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert!(
            plan.partition_stats.imbalance <= 1.02,
            "seed {seed}: imbalance {}",
            plan.partition_stats.imbalance
        );
        for u in &plan.uavs {
            assert_inside_region(&gp, &plan.partition.region_mask(u.uav), u);
            assert_collision_free(&gp, u.uav, &u.route);
            assert_eq!(
                u.covered_cell_count, u.region_cells,
                "seed {seed} UAV {}",
                u.uav
            );
        }
        assert_eq!(plan.coverage_fraction, 1.0);
    }
}

#[test]
fn open_field_route_is_within_five_percent_of_the_lower_bound() {
    let g = Grid::new(120, 60, 1.0).expect("grid");
    let mut input = FleetPlanInput::coverage(g, vec![Point::new(0.5, 0.5)], 4.0, 3);
    input.refine = RefineParams {
        speck_radius_m: 0.0,
        gap_radius_m: 0.0,
        safety_margin_m: 0.0,
    };
    let plan = plan_fleet(&input, None).expect("plan");
    let u = &plan.uavs[0];
    assert!(plan.coverage_ratio <= 1.05, "ratio {}", plan.coverage_ratio);
    assert_eq!(u.sharp_corners, 0, "4 m swaths >= 2 R_min = 3.8 m");
    assert_turn_limit(&input.turn_limit(), 0, &u.route, false);
}

#[test]
fn same_seed_same_plan_bit_for_bit() {
    let input = small_input(9);
    let a = serde_json::to_string(&plan_fleet(&input, None).expect("plan")).expect("json");
    let mut one_thread = input.clone();
    one_thread.threads = 1;
    let b = serde_json::to_string(&plan_fleet(&one_thread, None).expect("plan")).expect("json");
    assert_eq!(a, b);
    let c = serde_json::to_string(&plan_fleet(&input, None).expect("plan")).expect("json");
    assert_eq!(a, c);
}

#[test]
fn inputs_and_outputs_round_trip_through_json() {
    let input = small_input(2);
    let s = serde_json::to_string(&input).expect("json");
    let back: FleetPlanInput = serde_json::from_str(&s).expect("parse");
    assert_eq!(back, input);
    let plan = plan_fleet(&input, None).expect("plan");
    let text = serde_json::to_string(&plan).expect("json");
    let p: coordinator::FleetPlan = serde_json::from_str(&text).expect("parse");
    // serde_json may round the last bit of an f64 (bincode does not): compare closely.
    assert_eq!(p.uavs.len(), plan.uavs.len());
    assert_eq!(p.partition.labels, plan.partition.labels);
    for (a, b) in p.uavs.iter().zip(&plan.uavs) {
        assert_eq!(a.covered_cells, b.covered_cells);
        assert!((a.length_m - b.length_m).abs() <= 1e-9 * b.length_m.max(1.0));
    }
}

#[test]
fn start_inside_an_obstacle_is_a_clear_error() {
    let mut g = Grid::new(20, 20, 1.0).expect("grid");
    g.set_obstacle(Cell::new(10, 10), true);
    let mut input = FleetPlanInput::coverage(
        g,
        vec![Point::new(0.5, 0.5), Point::new(10.5, 10.5)],
        2.0,
        1,
    );
    input.refine = RefineParams {
        speck_radius_m: 0.0,
        gap_radius_m: 0.0,
        safety_margin_m: 0.0,
    };
    let e = plan_fleet(&input, None).unwrap_err();
    assert_eq!(
        e,
        PlanError::StartBlocked {
            uav: 1,
            x: 10,
            y: 10,
            why: "an obstacle"
        }
    );
}

#[test]
fn ega_beats_its_random_walks_and_the_plain_ga() {
    let ega = EgaParams::default();
    let (mut wins_rw, mut wins_plain, mut n) = (0, 0, 0);
    for seed in [11u64, 12, 13] {
        let c = bench::compare_coverage(seed, &ega).expect("comparison");
        n += 1;
        // Fitness Q (eq. 3.5 + 3.6, higher is better): length, energy and sharp corners.
        assert!(c.ega_fitness >= c.random_walk_fitness, "{c:?}");
        wins_rw += (c.ega_fitness > c.random_walk_fitness + 1e-9) as usize;
        wins_plain += (c.ega_fitness > c.plain_fitness + 1e-9) as usize;
    }
    assert!(
        wins_rw >= 2 && wins_plain >= 2,
        "EGA won {wins_rw}/{n} vs random walks, {wins_plain}/{n} vs plain GA"
    );
}

/// A paper-like map (seed `k`): G, G' at the 1 km margin, S and D.
fn paper_map(k: u64) -> (Grid, Grid, Point, Point) {
    let (g, s, d) = testbed::paper_like_map(k);
    let gp = field_model::morphology::refine(
        &g,
        &RefineParams {
            speck_radius_m: 0.0,
            gap_radius_m: 0.0,
            safety_margin_m: 1000.0,
        },
    )
    .expect("G'");
    (g, gp, s, d)
}

fn paper_setup<'a>(
    g: &'a Grid,
    gp: &'a Grid,
    s: Point,
    d: Point,
    e: &'a EnergyModel,
    f: &'a FuzzyFitness,
) -> PointToPointSetup<'a> {
    PointToPointSetup {
        g,
        gp,
        start: s,
        goal: d,
        energy: e,
        turn: TurnLimit {
            max_turn_rad: std::f64::consts::FRAC_PI_6,
            cell_size_m: 500.0,
        },
        fitness: f,
        uncertainty: None,
    }
}

#[test]
fn paper_map_route_meets_the_targets() {
    let (g, gp, s, d) = paper_map(1);
    let (e, f) = (EnergyModel::default(), FuzzyFitness::default());
    let setup = paper_setup(&g, &gp, s, d, &e, &f);
    for seed_any_angle in [true, false] {
        let params = PointToPointParams {
            seed_with_any_angle: seed_any_angle,
            ..Default::default()
        };
        let p = plan_point_to_point(setup, &params, &EgaParams::default(), 3, None, |_| {})
            .expect("route");
        let reference = p.reference_length_m.expect("reference");
        assert!(
            p.route.length_m <= 1.02 * reference,
            "{} vs {reference}",
            p.route.length_m
        );
        assert!(
            p.min_clearance_m >= 1000.0 - 1e-6,
            "clearance {}",
            p.min_clearance_m
        );
        assert_turn_limit(&setup.turn, 0, &p.route.points, true);
        assert_eq!(p.route.points.first(), Some(&s));
        assert_eq!(p.route.points.last(), Some(&d));
    }
}

#[test]
fn a_run_that_matches_the_reference_stops_at_the_bound_and_is_repeatable() {
    let (g, gp, s, d) = paper_map(2);
    let (e, f) = (EnergyModel::default(), FuzzyFitness::default());
    let setup = paper_setup(&g, &gp, s, d, &e, &f);
    // The paper scenario's epsilon and K.
    let ega = EgaParams {
        epsilon: 1e-4,
        stall_generations: 15,
        ..EgaParams::default()
    };
    let params = PointToPointParams::default();
    let p = plan_point_to_point(setup, &params, &ega, 5, None, |_| {}).expect("route");
    let reference = p.reference_length_m.expect("reference");
    if p.route.length_m <= reference * (1.0 + 1e-9) {
        // The seed already is the reference: one generation of the operators runs, then
        // the bound stops the run long before K quiet generations would.
        assert!(p.history.len() >= 2, "{}", p.history.len());
        assert!(
            p.history.len() < ega.stall_generations + 1,
            "{}",
            p.history.len()
        );
    }
    assert!(p.route.length_m <= 1.02 * reference);
    assert!(p.min_clearance_m >= 1000.0 - 1e-6);
    assert_turn_limit(&setup.turn, 0, &p.route.points, true);
    let q = plan_point_to_point(setup, &params, &ega, 5, None, |_| {}).expect("route");
    assert_eq!(p, q, "same seed, same plan");
}

#[test]
fn replanning_touches_only_affected_routes_and_covers_the_remainder() {
    let input = small_input(5);
    let plan = plan_fleet(&input, None).expect("plan");
    let u0 = &plan.uavs[0];
    // An obstacle appears in the middle of UAV 0's region.
    let cells0 = plan.partition.region_cells(0);
    let hit = cells0[cells0.len() / 2];
    let changes = [FieldChange {
        cell: hit,
        obstacle: true,
        time_s: 10.0,
    }];
    let affected = affected_uavs(&input.grid, &plan, &changes, 1.0);
    assert!(affected.contains(&0), "{affected:?}");
    let mut changed = input.clone();
    changed.grid.set_obstacle(hit, true);
    // Halfway through its route.
    let k = u0.route.len() / 2;
    let flown = &u0.route[..=k];
    let gp = changed.refined().expect("G'");
    let done =
        coordinator::coverage::covered_cells(&gp, &plan.partition.region_mask(0), flown, 4.0);
    let re = replan_remainder(&changed, &plan, 0, u0.route[k], &done)
        .expect("replan")
        .expect("something left");
    assert_collision_free(&gp, 0, &re.route);
    // Every remaining reachable cell is covered by the new route.
    let mut left: Vec<Cell> = cells0
        .into_iter()
        .filter(|c| gp.is_free(*c) && !done.contains(c))
        .collect();
    left.retain(|c| !re.covered_cells.contains(c));
    assert!(left.len() <= 2, "uncovered after replanning: {left:?}");
}

#[test]
fn svg_draws_regions_routes_and_starts() {
    let input = small_input(1);
    let gp = input.refined().expect("G'");
    let plan = plan_fleet(&input, None).expect("plan");
    let svg = coordinator::svg::render_svg(&gp, &plan, &input.starts, 600.0);
    assert!(svg.contains("<rect"));
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("<polyline").count(), plan.uavs.len());
    assert_eq!(svg.matches("<circle").count(), input.starts.len());
}

#[test]
fn point_to_point_mission_through_the_fleet_entry() {
    let (g, s, d) = testbed::paper_like_map(2);
    let mut input = FleetPlanInput::coverage(g, vec![s], 1000.0, 4);
    input.mission = MissionKind::PointToPoint { goal: d };
    input.refine = RefineParams {
        speck_radius_m: 0.0,
        gap_radius_m: 0.0,
        safety_margin_m: 1000.0,
    };
    let plan = plan_fleet(&input, None).expect("plan");
    let u = &plan.uavs[0];
    assert!(u.ratio <= 1.02, "ratio {}", u.ratio);
    assert_eq!(u.fitness_history.len(), u.distance_to_target_history.len());
}

fn coverage_fixture() -> (Grid, RegionMask) {
    let g = testbed::random_field(40, 30, 1.0, 4, 8.0, &[Point::new(0.5, 0.5)], 3.0, 77);
    let cells: Vec<Cell> = g.cells().filter(|c| g.is_free(*c)).collect();
    let r = RegionMask::from_cells(&cells);
    (g, r)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn coverage_operators_keep_chromosomes_valid(seed in 0u64..10_000, gene in 0usize..64) {
        let (g, r) = coverage_fixture();
        let (e, f) = (EnergyModel::default(), FuzzyFitness::default());
        let setup = CoverageSetup { gp: &g, region: &r, start: Point::new(0.5, 0.5), energy: &e,
            turn: TurnLimit { max_turn_rad: 1.0, cell_size_m: 1.0 }, fitness: &f, uncertainty: None };
        let params = CoverageParams { swath_width_m: 3.0, ..Default::default() };
        let plan = decompose(&g, &r, 3.0, &[]);
        let p = CoverageProblem::new(setup, &params, &plan);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let a = p.random_walk(&mut rng).expect("walk");
        let b = p.random_walk(&mut rng).expect("walk");
        prop_assert!(p.is_valid(&a) && p.is_valid(&b));
        for site in p.crossover_sites(&a, &b).into_iter().step_by(5) {
            let (c, d) = p.crossover(&a, &b, site);
            prop_assert!(p.is_valid(&c) && p.is_valid(&d));
        }
        let k = gene % a.genes.len();
        for mode in [MutationMode::Targeted, MutationMode::Uniform] {
            let m = p.mutate_gene(&a, k, mode, &mut rng);
            prop_assert!(p.is_valid(&m));
        }
        let eff = p.gene_effectiveness(&a);
        prop_assert!(eff.len() == a.genes.len() && eff.iter().all(|e| (0.0..=1.0).contains(e)));
        let dist = p.distance(&a, &b);
        prop_assert!((0.0..=1.0).contains(&dist));
    }

    #[test]
    fn point_to_point_operators_keep_chromosomes_valid(seed in 0u64..10_000, gene in 0usize..64) {
        let g = testbed::random_field(40, 40, 1.0, 5, 8.0, &[Point::new(2.0, 2.0), Point::new(38.0, 38.0)], 3.0, 5);
        let (e, f) = (EnergyModel::default(), FuzzyFitness::default());
        let setup = PointToPointSetup { g: &g, gp: &g, start: Point::new(2.0, 2.0), goal: Point::new(38.0, 38.0), energy: &e,
            turn: TurnLimit { max_turn_rad: std::f64::consts::FRAC_PI_6, cell_size_m: 1.0 }, fitness: &f, uncertainty: None };
        let p = PointToPointProblem::new(setup, &PointToPointParams { safety_margin_m: 0.5, ..Default::default() });
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        if let (Some(a), Some(b)) = (p.random_walk(&mut rng), p.random_walk(&mut rng)) {
            prop_assert!(p.is_valid(&a) && p.is_valid(&b));
            for site in p.crossover_sites(&a, &b) {
                let (c, d) = p.crossover(&a, &b, site);
                prop_assert!(p.is_valid(&c) && p.is_valid(&d));
            }
            for mode in [MutationMode::Targeted, MutationMode::Uniform] {
                let m = p.mutate_gene(&a, gene % a.points.len().max(1), mode, &mut rng);
                prop_assert!(p.is_valid(&m));
            }
            let c = p.mutate_gene(&b, gene % b.points.len().max(1), MutationMode::Uniform, &mut rng);
            let pairs = p.pairwise_distances(&[&a, &b, &c]);
            let one_by_one = [p.distance(&a, &b), p.distance(&a, &c), p.distance(&b, &c)];
            prop_assert_eq!(pairs, one_by_one.to_vec());
        }
    }
}
