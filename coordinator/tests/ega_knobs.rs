//! The EGA's paper terms are alive (issue 17 item 3): each knob moves the plan the way
//! it says. P_c and P_m are the controller's operating point, the area term reads the
//! route's real covered fraction, interest zones weigh the plan (eq. 3.3's C), and the
//! boustrophedon seed never leaves the EGA behind the order it was given. The area
//! and interest terms vary only where swaths may be skipped
//! (`CoverageParams::skip_swaths`), so those tests allow it.

use coordinator::coverage::{
    CoverageChromosome, CoverageParams, CoverageProblem, CoverageSetup, plan_coverage,
};
use coordinator::ega::fitness::FuzzyFitness;
use coordinator::ega::{self, EgaParams, GeneticProblem};
use coordinator::region::RegionMask;
use coordinator::swath::decompose;
use coordinator::testbed;
use coordinator::turn::TurnLimit;
use field_model::energy::EnergyModel;
use field_model::{Cell, Grid, Point};

const TURN: TurnLimit = TurnLimit {
    max_turn_rad: std::f64::consts::FRAC_PI_2,
    cell_size_m: 1.0,
};

/// The coverage setup of these tests: start in the south-west corner, no
/// uncertainty.
fn setup<'a>(
    gp: &'a Grid,
    region: &'a RegionMask,
    energy: &'a EnergyModel,
    fitness: &'a FuzzyFitness,
) -> CoverageSetup<'a> {
    CoverageSetup {
        gp,
        region,
        start: Point::new(0.5, 0.5),
        energy,
        turn: TURN,
        fitness,
        uncertainty: None,
    }
}

/// A 36 m x 30 m open field: five 36 m swaths at 6 m, short enough to be skipped.
fn open_field() -> (Grid, RegionMask) {
    let g = Grid::new(36, 30, 1.0).expect("grid");
    let cells: Vec<Cell> = g.cells().collect();
    (g.clone(), RegionMask::from_cells(&cells))
}

fn run(
    g: &Grid,
    r: &RegionMask,
    fitness: &FuzzyFitness,
    ega: &EgaParams,
    seed: u64,
) -> (CoverageChromosome, f64, Option<f64>) {
    let e = EnergyModel::default();
    let setup = setup(g, r, &e, fitness);
    let params = CoverageParams {
        swath_width_m: 6.0,
        candidate_angles: vec![0.0],
        skip_swaths: true,
        ..Default::default()
    };
    let plan = decompose(g, r, 6.0, &params.candidate_angles);
    let p = CoverageProblem::new(setup, &params, &plan);
    let best = ega::run(&p, ega, seed, vec![], |_| {}).expect("run").best;
    let (m, _) = p.measures(&best);
    assert!(p.is_valid(&best));
    (best, m.covered_fraction, m.interest_fraction)
}

#[test]
fn mutation_and_crossover_rates_start_from_the_given_ones() {
    let g = testbed::random_field(40, 30, 1.0, 4, 8.0, &[Point::new(0.5, 0.5)], 3.0, 77);
    let cells: Vec<Cell> = g.cells().filter(|c| g.is_free(*c)).collect();
    let r = RegionMask::from_cells(&cells);
    let e = EnergyModel::default();
    let f = FuzzyFitness::default();
    let setup = setup(&g, &r, &e, &f);
    let params = CoverageParams {
        swath_width_m: 3.0,
        ..Default::default()
    };
    let diversity = |p_c: f64, p_m: f64| {
        let ega = EgaParams {
            crossover_probability: p_c,
            mutation_probability: p_m,
            population_size: 30,
            max_generations: 40,
            stall_generations: 1000,
            ..Default::default()
        };
        let plan = plan_coverage(setup, &params, &ega, 5, None, |_| {}).expect("plan");
        let h = &plan.history;
        // The controller's rates (P_c 0.5-0.9, P_m 0.2-0.8 at its reference 0.8 / 0.3),
        // scaled by the given ones.
        for s in &h[1..] {
            let (c, m) = (
                s.crossover_probability * 0.8 / p_c,
                s.mutation_probability * 0.3 / p_m,
            );
            assert!((0.5 - 1e-9..=0.9 + 1e-9).contains(&c), "{s:?}");
            assert!((0.2 - 1e-9..=0.8 + 1e-9).contains(&m), "{s:?}");
        }
        h[1..].iter().map(|s| s.diversity).sum::<f64>() / (h.len() - 1) as f64
    };
    let (low, high) = (diversity(0.8, 0.05), diversity(0.8, 0.6));
    assert!(
        high > low,
        "more mutation keeps the population more diverse: {high} vs {low}"
    );
}

#[test]
fn without_the_area_term_the_ega_leaves_cells_unseen() {
    let (g, r) = open_field();
    let ega = EgaParams {
        population_size: 30,
        max_generations: 80,
        ..Default::default()
    };
    let careless = FuzzyFitness {
        w_area: 0.0,
        ..Default::default()
    };
    let (best, covered, _) = run(&g, &r, &careless, &ega, 3);
    assert!(
        best.skipped_count() > 0 && covered < 0.95,
        "{best:?} {covered}"
    );
    let (best, covered, _) = run(&g, &r, &FuzzyFitness::default(), &ega, 3);
    assert_eq!(covered, 1.0, "{best:?}");
}

#[test]
fn interest_zones_keep_their_swaths_flown() {
    let (mut g, r) = open_field();
    // The top swath's strip is marked for close monitoring.
    let n = g.len();
    for c in g.cells().filter(|c| c.y >= 24).collect::<Vec<_>>() {
        let i = g.index(c);
        g.layers.interest.set(i, 3.0, n);
    }
    let ega = EgaParams {
        population_size: 30,
        max_generations: 80,
        ..Default::default()
    };
    // Only length and energy count: the GA skips what it can.
    let blind = FuzzyFitness {
        w_area: 0.0,
        w_interest: 0.0,
        ..Default::default()
    };
    let watchful = FuzzyFitness {
        w_interest: 1.0,
        ..blind.clone()
    };
    let (mut blind_lost, mut rest_unseen) = (0, 0);
    for seed in 1..=6 {
        let (_, _, seen) = run(&g, &r, &blind, &ega, seed);
        blind_lost += (seen.expect("interest") < 1.0) as usize;
        let (best, covered, seen) = run(&g, &r, &watchful, &ega, seed);
        assert_eq!(seen, Some(1.0), "seed {seed}: {best:?}");
        rest_unseen += (covered < 1.0) as usize;
    }
    assert!(blind_lost > 0, "a GA blind to interest skips the strip too");
    assert!(rest_unseen > 0, "the rest may still go unseen");
}

#[test]
fn a_plan_sees_every_cell_its_swaths_see_and_never_loses_to_its_seed() {
    let g = testbed::random_field(60, 40, 1.0, 5, 8.0, &[Point::new(0.5, 0.5)], 3.0, 91);
    let cells: Vec<Cell> = g.cells().filter(|c| g.is_free(*c)).collect();
    let r = RegionMask::from_cells(&cells);
    let e = EnergyModel::default();
    let f = FuzzyFitness {
        w_area: 0.0,
        ..Default::default()
    };
    let setup = setup(&g, &r, &e, &f);
    let params = CoverageParams {
        swath_width_m: 4.0,
        skip_swaths: true,
        seed_boustrophedon: true,
        ..Default::default()
    };
    let ega = EgaParams {
        population_size: 30,
        max_generations: 60,
        ..Default::default()
    };
    let plan = plan_coverage(setup, &params, &ega, 8, None, |_| {}).expect("plan");
    // Even a fitness blind to coverage gets a route that sees what its swaths see.
    let swath_seen: std::collections::BTreeSet<Cell> = plan
        .swaths
        .iter()
        .flat_map(|s| coordinator::coverage::covered_cells(&g, &r, &[s.a, s.b], 4.0))
        .collect();
    let route_seen: std::collections::BTreeSet<Cell> = plan.covered_cells.iter().copied().collect();
    assert!(
        swath_seen.is_subset(&route_seen),
        "{} unseen",
        swath_seen.difference(&route_seen).count()
    );
    // Elitism keeps the seeded boustrophedon order's fitness as a floor.
    let best = plan.fitness_history.last().copied().expect("history");
    assert!(
        best >= plan.boustrophedon_fitness,
        "{best} < {}",
        plan.boustrophedon_fitness
    );
}

#[test]
fn a_skipped_swath_whose_cells_go_unseen_is_flown_again() {
    let (g, r) = open_field();
    let e = EnergyModel::default();
    let f = FuzzyFitness::default();
    let setup = setup(&g, &r, &e, &f);
    let params = CoverageParams {
        swath_width_m: 6.0,
        candidate_angles: vec![0.0],
        ..Default::default()
    };
    let plan = decompose(&g, &r, 6.0, &params.candidate_angles);
    let p = CoverageProblem::new(setup, &params, &plan);
    let mut c = p.boustrophedon();
    let n = c.genes.len();
    c.skipped = vec![false; n];
    c.skipped[n / 2] = true;
    let (m, _) = p.measures(&c);
    assert!(
        m.covered_fraction < 1.0,
        "the middle swath's cells go unseen"
    );
    let (c, flown) = p.flown_seeing_all(c);
    assert_eq!(c.skipped_count(), 0);
    assert_eq!(flown.covered_cells.len(), r.len());
}
