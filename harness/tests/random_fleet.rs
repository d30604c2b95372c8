//! The safety sweep's generated fleets: the same seed gives the same scenario, every
//! scenario loads, every machine stays inside its field and off every obstacle cell
//! (checked on the loader's own rasterisation and the field model's own motion, not
//! the generator's geometry), and one fleet flies to its end through the harness.

use agrifleet_harness::{Breach, FieldKind, Harness, RandomFleet, breaches, shipped_sweep};
use field_model::dynamic::Equipment;
use field_model::{Grid, Point};

/// Seeds the parse-only tests draw.
const SEEDS: std::ops::Range<u64> = 0..300;

#[test]
fn the_same_seed_gives_the_same_scenario_text() {
    for seed in 0..50 {
        assert_eq!(
            RandomFleet::generate(seed).toml(),
            RandomFleet::generate(seed).toml(),
            "seed {seed}"
        );
    }
    let texts: std::collections::HashSet<String> =
        (0..50).map(|s| RandomFleet::generate(s).toml()).collect();
    assert_eq!(texts.len(), 50, "two seeds gave the same fleet");
}

#[test]
fn every_generated_scenario_loads_and_says_what_the_fleet_is() {
    let mut kinds = [0; 2];
    for seed in SEEDS {
        let fleet = RandomFleet::generate(seed);
        let s = fleet
            .scenario()
            .unwrap_or_else(|e| panic!("seed {seed}: {e}\n{}", fleet.toml()));
        kinds[usize::from(fleet.kind == FieldKind::OpenField)] += 1;
        let field = s.field();
        assert!((80.0..=160.0).contains(&field.width_m()), "seed {seed}");
        assert!((60.0..=120.0).contains(&field.height_m()), "seed {seed}");
        assert!((3..=10).contains(&s.fleet().count), "seed {seed}");
        assert!(
            !s.fleet().starts_given,
            "seed {seed}: starts are the coordinator's"
        );
        assert_eq!(s.fleet().starts.len(), s.fleet().count, "seed {seed}");
        assert!((1..=3).contains(&s.equipment().len()), "seed {seed}");
        for e in s.equipment() {
            assert!(
                !e.known,
                "seed {seed}: machines are unknown to the coordinator"
            );
            assert!((1.0..=4.0).contains(&e.event.speed_mps), "seed {seed}");
            assert!((0.0..=60.0).contains(&e.event.start_s), "seed {seed}");
        }
        assert_eq!(s.seed(), fleet.scenario_seed, "seed {seed}");
        assert_eq!(s.name(), fleet.name());
    }
    assert!(
        kinds.iter().all(|&k| k > 100),
        "orchards and open fields: {kinds:?}"
    );
}

#[test]
fn machines_drive_in_from_outside_and_stay_off_every_obstacle_cell() {
    for seed in SEEDS {
        let s = RandomFleet::generate(seed)
            .scenario()
            .expect("loads (the test above)");
        let (w, h) = (s.field().width_m(), s.field().height_m());
        for e in s.equipment() {
            // It starts outside, its footprint touching the field's edge.
            let start = e.event.route[0];
            let (lo, hi) = e.event.footprint.translated(start.coords).bbox();
            let tol = 1e-6;
            let outside = hi.x <= tol || hi.y <= tol || lo.x >= w - tol || lo.y >= h - tol;
            let touching = hi.x >= -tol && hi.y >= -tol && lo.x <= w + tol && lo.y <= h + tol;
            assert!(
                outside && touching,
                "seed {seed}: {} starts at ({:.2}, {:.2}), not just outside the {w}x{h} m field",
                e.event.name,
                start.x,
                start.y
            );
            for p in positions(&e.event) {
                let at = e.event.footprint.translated(p.coords);
                let (lo, hi) = at.bbox();
                assert!(
                    hi.x >= -tol && hi.y >= -tol && lo.x <= w + tol && lo.y <= h + tol,
                    "seed {seed}: {} at ({:.2}, {:.2}) leaves the {w}x{h} m field",
                    e.event.name,
                    p.x,
                    p.y
                );
                if let Some(c) = obstacle_cell_under(s.known_base(), &at) {
                    panic!(
                        "seed {seed}: {} at ({:.2}, {:.2}) stands on obstacle cell ({}, {})",
                        e.event.name, p.x, p.y, c.x, c.y
                    );
                }
            }
        }
    }
}

#[test]
fn orchard_machines_drive_between_the_rows() {
    // An orchard's machines drive its alleys and headlands: somewhere along every route
    // the footprint has trees on both sides within 6 m (across an alley).
    for seed in SEEDS {
        let fleet = RandomFleet::generate(seed);
        if fleet.kind != FieldKind::Orchard {
            continue;
        }
        let s = fleet.scenario().expect("loads");
        let g = s.known_base();
        for e in s.equipment() {
            let between = positions(&e.event).any(|p| {
                let blocked = |dx: f64, dy: f64| {
                    (1..=6).any(|k| {
                        let q = Point::new(p.x + dx * f64::from(k), p.y + dy * f64::from(k));
                        g.cell_at(q).is_some_and(|c| !g.is_free(c))
                    })
                };
                (blocked(0.0, 1.0) && blocked(0.0, -1.0))
                    || (blocked(1.0, 0.0) && blocked(-1.0, 0.0))
            });
            assert!(
                between,
                "seed {seed}: {} never drives between rows",
                e.event.name
            );
        }
    }
}

#[test]
fn the_shipped_sweep_is_the_orchard_at_every_count_and_seed() {
    let fleets = shipped_sweep::fleets();
    assert_eq!(fleets.len(), 24);
    for (seed, count) in fleets {
        let text = shipped_sweep::orchard_text(seed, count).expect("the lines are there");
        let s = scenarios::Scenario::parse(&text, "orchard.toml").expect("loads");
        assert_eq!((s.seed(), s.fleet().count), (seed, count));
        assert!(!s.fleet().starts_given);
        assert_eq!(s.name(), format!("orchard_s{seed}_n{count}"));
        assert_eq!(s.equipment().len(), 1, "the tractor");
    }
}

#[test]
fn a_generated_fleet_flies_to_its_end_through_the_harness() {
    let fleet = RandomFleet::generate(FLOWN_SEED);
    let s = fleet.scenario().expect("loads");
    let report = Harness::new(&s)
        .and_then(Harness::fly)
        .expect("the harness flies it");
    assert_eq!(report.scenario, fleet.name());
    assert_eq!(report.per_uav.len(), fleet.uavs);
    assert!(report.sim_duration_s > 0.0 && report.ticks > 0);
    assert!(report.cells_to_cover > 0);
    // `breaches` reads the report's figures against its own targets.
    let mut r = report.clone();
    r.outcome = "completed".into();
    r.coverage_fraction = 1.0;
    r.collisions = 0;
    r.min_clearance_m = Some(r.margin_m);
    r.min_separation_m = None;
    assert!(breaches(&r).is_empty(), "{:?}", breaches(&r));
    r.outcome = "failed".into();
    r.collisions = 2;
    r.min_clearance_m = Some(r.margin_m - 0.1);
    r.min_separation_m = Some(r.separation_radius_m - 0.1);
    r.coverage_fraction = 0.99;
    assert_eq!(breaches(&r), Breach::ALL.to_vec());
}

/// A small, quick fleet: a small open field.
const FLOWN_SEED: u64 = 3;

/// The reference point every quarter metre of the machine's route, the legs its
/// repeat adds included, as the field model moves it.
fn positions(e: &Equipment) -> impl Iterator<Item = Point> + '_ {
    let cycle = e.cycle_length_m();
    let steps = (cycle / 0.25).ceil() as usize;
    (0..steps).filter_map(move |i| {
        let s = i as f64 * 0.25;
        e.state_at(e.start_s + s / e.speed_mps).map(|(p, _)| p)
    })
}

/// An obstacle cell the shape overlaps, if any.
fn obstacle_cell_under(g: &Grid, shape: &field_model::Shape) -> Option<field_model::Cell> {
    shape.cells(g).into_iter().find(|&c| !g.is_free(c))
}
