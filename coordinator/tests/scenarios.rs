//! The shipped scenarios through `FleetPlanInput::from_scenario` and `plan_fleet`: the
//! key mapping, and every invariant of DESIGN 3.3 / CONVENTIONS.md on every plan.
//!
//! `05_large_farm_16_uavs` (a million cells, a few seconds in release) is planned here
//! too, and once more on one thread for determinism across thread counts; its time target is
//! measured by `bench::plan_bench` (`agrifleet bench plan`), never asserted.

use coordinator::checks::*;
use coordinator::fleet::{FleetPlan, FleetPlanInput, MissionKind, plan_fleet};
use field_model::Point;
use scenarios::{Scenario, find_shipped};

fn load(name: &str) -> Scenario {
    find_shipped(name)
        .unwrap_or_else(|| panic!("{name} is shipped"))
        .load()
        .expect("shipped scenarios load")
}

#[test]
fn from_scenario_maps_every_planning_key() {
    let s = load("02_small_orchard");
    let input = FleetPlanInput::from_scenario(&s).expect("input");
    assert_eq!(input.grid.width(), 120);
    assert_eq!(input.grid.height(), 80);
    assert_eq!(input.grid.cell_size(), 1.0);
    // G' is dilated by what keeps whole free cells the fleet's 1.5 m margin away.
    assert_eq!(input.refine, s.refine_params());
    assert!(input.refine.safety_margin_m >= 1.5);
    assert!(input.refine.guaranteed_cell_clearance_m(1.0) >= 1.5 - 1e-9);
    assert_eq!(input.refine.gap_radius_m, 1.0);
    assert_eq!(
        input.starts,
        vec![
            Point::new(30.5, 4.5),
            Point::new(60.5, 4.5),
            Point::new(90.5, 4.5)
        ]
    );
    assert!((input.max_turn_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert_eq!(input.coverage.swath_width_m, 5.0);
    assert_eq!(input.coverage.candidate_angles.len(), 8);
    assert_eq!(input.energy, s.energy_model());
    assert_eq!(input.energy.wind_mps, field_model::Vector::new(1.5, 0.5));
    assert_eq!(input.energy.cruise_speed_mps, 6.0);
    assert_eq!(input.ega.population_size, 50);
    assert_eq!(input.ega.max_generations, 150);
    assert_eq!(input.ega.crossover_probability, 0.8);
    assert_eq!(input.ega.mutation_probability, 0.3);
    assert_eq!(input.ega.epsilon, 1e-4);
    assert_eq!(input.ega.stall_generations, 15);
    assert_eq!(input.ega.mutation_threshold, 0.6);
    assert_eq!(input.ega.elite, 2);
    assert_eq!(
        (
            input.fitness.w_length,
            input.fitness.w_energy,
            input.fitness.w_area
        ),
        (0.4, 0.3, 0.3)
    );
    assert_eq!(input.fitness.alpha, 0.2);
    assert_eq!(input.partition.max_iterations, 200);
    assert_eq!(input.partition.target_imbalance, 1.02);
    assert_eq!(input.seed, 2);
    assert_eq!(input.mission, MissionKind::Coverage);
    // The tractor is unknown to the coordinator: nothing uncertain is known.
    assert!(input.uncertainty.is_none());
    // The hidden branch is not in G.
    assert!(input.grid.is_free(field_model::Cell::new(72, 39)));

    let s = load("03_medium_farm_crop_growth");
    let input = FleetPlanInput::from_scenario(&s).expect("input");
    assert_eq!(input.partition.target_imbalance, 1.01);
    assert_eq!(input.energy.cruise_j_per_m, 28.0);
    assert_eq!(input.starts.len(), 5);
    let u = input
        .uncertainty
        .as_ref()
        .expect("a known sprayer and trailer");
    // The sprayer's route along x = 385 m, and the grain trailer that parks at 120 s.
    let at = |x: f64, y: f64| {
        u[input
            .grid
            .index(input.grid.cell_at(Point::new(x, y)).expect("cell"))]
    };
    assert_eq!(at(385.0, 100.0), 1.0);
    assert_eq!(at(186.0, 33.0), 0.5);
    assert_eq!(at(10.0, 10.0), 0.0);

    let s = load("04_paper_experiment");
    let input = FleetPlanInput::from_scenario(&s).expect("input");
    assert_eq!(
        input.mission,
        MissionKind::PointToPoint {
            goal: Point::new(89_750.0, 89_750.0)
        }
    );
    assert_eq!(input.starts, vec![Point::new(10_000.0, 10_000.0)]);
    assert!((input.max_turn_rad - std::f64::consts::FRAC_PI_6).abs() < 1e-12);
    assert_eq!(input.point_to_point.safety_margin_m, 1000.0);
    assert_eq!(input.refine, s.refine_params());
    assert_eq!(input.ega.population_size, 80);
}

#[test]
fn plan_json_holds_what_agrifleet_plan_writes() {
    let s = load("01_single_uav_open_field");
    let input = FleetPlanInput::from_scenario(&s).expect("input");
    let plan = plan_fleet(&input, None).expect("plan");
    let v: serde_json::Value = serde_json::to_value(&plan).expect("json");
    for key in [
        "uavs",
        "coverage_lower_bound_m",
        "coverage_ratio",
        "coverage_fraction",
        "cells_to_cover",
        "cells_covered",
        "partition_stats",
    ] {
        assert!(v.get(key).is_some(), "FleetPlan JSON lacks {key}");
    }
    let u = &v["uavs"][0];
    for key in [
        "uav",
        "route",
        "critical_nodes",
        "length_m",
        "energy_j",
        "covered_cells",
        "covered_cell_count",
    ] {
        assert!(u.get(key).is_some(), "UavPlan JSON lacks {key}");
    }
    // Points are [x, y] in metres; cells are {x, y}.
    assert_eq!(u["route"][0], serde_json::json!([4.5, 2.5]));
    assert!(u["covered_cells"][0].get("x").is_some());
    assert_eq!(
        u["covered_cell_count"].as_u64(),
        Some(u["covered_cells"].as_array().map_or(0, |a| a.len() as u64))
    );
    let back: FleetPlan = serde_json::from_value(v).expect("parse back");
    assert_eq!(back.uavs.len(), 1);
}

/// Plans `name` and checks every invariant; returns the plan for further checks.
fn plan_and_check(name: &str) -> (FleetPlanInput, FleetPlan) {
    let s = load(name);
    let input = FleetPlanInput::from_scenario(&s).expect("input");
    let plan = plan_fleet(&input, None).unwrap_or_else(|e| panic!("{name}: {e}"));
    let gp = input.refined().expect("G'");
    let starts = input.start_cells(&gp).expect("starts");
    let turn = input.turn_limit();
    match input.mission {
        MissionKind::Coverage => {
            check_cells_to_cover(&gp, &plan, &starts).unwrap_or_else(|e| panic!("{name}: {e}"));
            check_full_coverage(&gp, &plan).unwrap_or_else(|e| panic!("{name}: {e}"));
            check_regions_connected(&gp, &plan, &starts).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(plan.cells_covered, plan.cells_to_cover, "{name}");
            assert_eq!(plan.coverage_fraction, 1.0, "{name}");
            assert_eq!(
                plan.uavs.len(),
                input.starts.len(),
                "{name}: a UAV without a plan"
            );
            assert!(
                plan.partition_stats.imbalance <= input.partition.target_imbalance,
                "{name}: imbalance {} over the scenario's {}",
                plan.partition_stats.imbalance,
                input.partition.target_imbalance
            );
            let masks = plan.partition.region_masks();
            for u in &plan.uavs {
                check_inside_region(&gp, &masks[u.uav], u)
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
                check_collision_free(&gp, u.uav, &u.route)
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
                check_turn_limit(&turn, u.uav, &u.route, false)
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
                assert_eq!(u.sharp_corners, 0, "{name} UAV {}", u.uav);
                assert_eq!(u.covered_cell_count, u.region_cells, "{name} UAV {}", u.uav);
                assert_eq!(u.route.first(), input.starts.get(u.uav), "{name}");
            }
        }
        MissionKind::PointToPoint { goal } => {
            // The paper's experiment keeps its margin by exact clearance on G (see
            // point_to_point.rs), not by line of sight on the dilated G'.
            let u = &plan.uavs[0];
            // The paper's experiment: every heading change within the limit.
            check_turn_limit(&turn, 0, &u.route, true).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(u.route.first(), input.starts.first());
            assert_eq!(u.route.last(), Some(&goal));
            assert!(
                u.min_clearance_m.expect("clearance")
                    >= input.point_to_point.safety_margin_m - 1e-6,
                "{name}: clearance {:?}",
                u.min_clearance_m
            );
        }
    }
    println!(
        "{name}: {} UAVs, imbalance {:.4}, covered {}/{}, length / lower bound {:.4}, ferrying {:?}",
        plan.uavs.len(),
        plan.partition_stats.imbalance,
        plan.cells_covered,
        plan.cells_to_cover,
        plan.coverage_ratio,
        plan.partition_stats.ferrying_uavs
    );
    (input, plan)
}

#[test]
fn every_small_shipped_scenario_plans_within_every_invariant() {
    for sh in scenarios::shipped() {
        if sh.name == "05_large_farm_16_uavs" {
            continue;
        }
        plan_and_check(sh.name);
    }
}

#[test]
fn the_large_farm_plans_within_every_invariant_and_the_same_on_one_thread() {
    let (input, plan) = plan_and_check("05_large_farm_16_uavs");
    assert_eq!(input.starts.len(), 16);
    assert_eq!(input.grid.len(), 1_000_000);
    assert!(plan.partition_stats.imbalance <= 1.02);
    let a = serde_json::to_string(&plan).expect("json");
    let mut one = input.clone();
    one.threads = 1;
    one.partition.threads = 1;
    let b = serde_json::to_string(&plan_fleet(&one, None).expect("plan")).expect("json");
    assert!(a == b, "1 thread gave another plan than {}", input.threads);
}

#[test]
fn the_synthetic_scale_farm_is_balanced_covered_and_the_same_on_any_thread_count() {
    let input = coordinator::bench::scale_input(5);
    let a = plan_fleet(&input, None).expect("plan");
    let gp = input.refined().expect("G'");
    check_full_coverage(&gp, &a).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        a.partition_stats.imbalance <= 1.02,
        "{}",
        a.partition_stats.imbalance
    );
    let turn = input.turn_limit();
    for u in &a.uavs {
        check_collision_free(&gp, u.uav, &u.route).unwrap_or_else(|e| panic!("{e}"));
        check_turn_limit(&turn, u.uav, &u.route, false).unwrap_or_else(|e| panic!("{e}"));
    }
    let mut one = input.clone();
    one.threads = 1;
    one.partition.threads = 1;
    let b = plan_fleet(&one, None).expect("plan");
    assert!(
        serde_json::to_string(&a).expect("json") == serde_json::to_string(&b).expect("json"),
        "1 thread gave another plan"
    );
}

#[test]
fn every_shipped_scenario_is_covered_by_the_scenario_list() {
    let names: Vec<&str> = scenarios::shipped().iter().map(|s| s.name).collect();
    assert!(names.len() >= 5, "{names:?}");
    for n in names {
        assert!(FleetPlanInput::from_scenario(&load(n)).is_ok(), "{n}");
    }
}
