//! The EGA, a plain GA and the boustrophedon baseline on the same fleet (issue 17
//! item 4): same partition, same regions, same swaths (one decomposition per region,
//! as [`plan_coverage`] cuts it), same seeds, and every route through the same
//! post-processing ([`crate::coverage::CoverageProblem::flown`]: exact transitions,
//! turn repair, covered cells), so the three are in the same units.
//!
//! - **EGA**: [`plan_coverage`] with the input's EGA parameters, as [`plan_fleet`]
//!   plans (its total is `plan_fleet`'s, bit for bit);
//! - **plain GA**: the same call with [`EgaParams::plain`] (tournament selection,
//!   uniform operators, fixed P_c and P_m);
//! - **boustrophedon**: [`plan_boustrophedon`], the order the EGA reports as its
//!   baseline (swaths in line order, alternating), with no GA at all;
//! - **EGA + local search**, **boustrophedon + local search**: the same two with
//!   [`LOCAL_SEARCH_PASSES`] passes of the local search over their order
//!   (`CoverageParams::local_search_passes`, the scenario's `planner.ega.local_search`,
//!   off by default): how much of the EGA's gain over the boustrophedon order a
//!   deterministic search also finds.
//!
//! [`plan_fleet`]: crate::fleet::plan_fleet
//! [`EgaParams::plain`]: crate::ega::EgaParams::plain

use crate::coverage::{plan_boustrophedon, plan_coverage};
use crate::error::PlanError;
use crate::fleet::{FleetPlanInput, MissionKind, uav_seed};
use crate::partition::{parallel_map, partition};
use serde::Serialize;
use std::fmt::Write;

/// Which planner orders the swaths.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Contender {
    /// The EGA as the fleet plans with it.
    Ega,
    /// The plain GA with otherwise the same parameters.
    PlainGa,
    /// The boustrophedon order, no GA.
    Boustrophedon,
    /// The EGA, its best order improved by the local search.
    EgaLocalSearch,
    /// The boustrophedon order improved by the local search.
    BoustrophedonLocalSearch,
}

/// Local-search passes of the `+ local search` rows.
pub const LOCAL_SEARCH_PASSES: usize = 20;

impl Contender {
    /// All five, in table order.
    pub const ALL: [Contender; 5] = [
        Contender::Ega,
        Contender::PlainGa,
        Contender::Boustrophedon,
        Contender::EgaLocalSearch,
        Contender::BoustrophedonLocalSearch,
    ];
}

/// One contender's routes over the whole fleet.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ContenderRoutes {
    /// Who.
    pub contender: Contender,
    /// Sum of the route lengths, metres.
    pub length_m: f64,
    /// `length_m` over the fleet's coverage lower bound.
    pub ratio: f64,
    /// Covered / reachable free cells of G'.
    pub coverage_fraction: f64,
    /// Corners the turn limit forbids, over all routes, after repair.
    pub sharp_corners: usize,
    /// Wall time of all the UAVs' plans (on the input's threads, as `plan_fleet`),
    /// partition excluded, seconds.
    pub plan_s: f64,
}

/// The three contenders on one fleet.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FleetComparison {
    /// Scenario name.
    pub case: String,
    /// UAVs.
    pub uavs: usize,
    /// Seed (the scenario's).
    pub seed: u64,
    /// Reachable free area of G' / swath width, metres (`plan_fleet`'s lower bound).
    pub lower_bound_m: f64,
    /// In [`Contender::ALL`] order.
    pub routes: Vec<ContenderRoutes>,
}

/// Plans `input`'s coverage fleet with each contender; `now` returns seconds.
pub fn compare_fleet(
    case: &str,
    input: &FleetPlanInput,
    now: &dyn Fn() -> f64,
) -> Result<FleetComparison, PlanError> {
    if input.mission != MissionKind::Coverage {
        return Err(PlanError::Scenario(format!(
            "{case}: the contenders compare coverage plans; this mission is point to point"
        )));
    }
    let gp = input.refined()?;
    let starts = input.start_cells(&gp)?;
    let part = partition(&gp, &starts, &input.partition)?;
    let s2 = gp.cell_size() * gp.cell_size();
    let to_cover = part.total_cells();
    let lower_bound_m = to_cover as f64 * s2 / input.coverage.swath_width_m;
    let plain = input.ega.plain();
    let searched = crate::coverage::CoverageParams {
        local_search_passes: LOCAL_SEARCH_PASSES,
        ..input.coverage.clone()
    };
    let mut routes = Vec::new();
    for contender in Contender::ALL {
        let t0 = now();
        // Per UAV: (length, covered cells, sharp corners), `None` for an empty region.
        let per_uav: Vec<Option<(f64, usize, usize)>> =
            parallel_map(starts.len(), input.threads, |uav| {
                let region = part.region_mask(uav);
                let setup = input.coverage_setup(&gp, &region, input.starts[uav]);
                let seed = uav_seed(input.seed, uav);
                let summary = |r: &crate::route::Route, covered: usize| {
                    (r.length_m, covered, r.sharp_corners)
                };
                match contender {
                    Contender::Ega => {
                        plan_coverage(setup, &input.coverage, &input.ega, seed, None, |_| {})
                            .map(|c| summary(&c.route, c.covered_cells.len()))
                    }
                    Contender::PlainGa => {
                        plan_coverage(setup, &input.coverage, &plain, seed, None, |_| {})
                            .map(|c| summary(&c.route, c.covered_cells.len()))
                    }
                    Contender::Boustrophedon => plan_boustrophedon(setup, &input.coverage)
                        .map(|f| summary(&f.route, f.covered_cells.len())),
                    Contender::EgaLocalSearch => {
                        plan_coverage(setup, &searched, &input.ega, seed, None, |_| {})
                            .map(|c| summary(&c.route, c.covered_cells.len()))
                    }
                    Contender::BoustrophedonLocalSearch => plan_boustrophedon(setup, &searched)
                        .map(|f| summary(&f.route, f.covered_cells.len())),
                }
            });
        let plan_s = now() - t0;
        let length_m: f64 = per_uav.iter().flatten().map(|u| u.0).sum();
        let covered: usize = per_uav.iter().flatten().map(|u| u.1).sum();
        routes.push(ContenderRoutes {
            contender,
            length_m,
            ratio: length_m / lower_bound_m.max(1e-9),
            coverage_fraction: if to_cover > 0 {
                covered as f64 / to_cover as f64
            } else {
                1.0
            },
            sharp_corners: per_uav.iter().flatten().map(|u| u.2).sum(),
            plan_s,
        });
    }
    Ok(FleetComparison {
        case: case.to_string(),
        uavs: starts.len(),
        seed: input.seed,
        lower_bound_m,
        routes,
    })
}

/// [`compare_fleet`] on every shipped coverage scenario (04 is point to point: its
/// comparison is Table 5.1), as `agrifleet plan` loads them.
pub fn shipped_comparisons(now: &dyn Fn() -> f64) -> Vec<Result<FleetComparison, String>> {
    let mut out = Vec::new();
    for sh in scenarios::shipped() {
        let input = sh
            .load()
            .map_err(|e| PlanError::Scenario(e.to_string()))
            .and_then(|s| FleetPlanInput::from_scenario(&s));
        match input {
            Ok(i) if i.mission != MissionKind::Coverage => continue,
            Ok(i) => {
                out.push(compare_fleet(sh.name, &i, now).map_err(|e| format!("{}: {e}", sh.name)))
            }
            Err(e) => out.push(Err(format!("{}: {e}", sh.name))),
        }
    }
    out
}

/// The comparisons as Markdown: length m (ratio to the lower bound, covered) per
/// contender.
pub fn comparison_markdown(rows: &[Result<FleetComparison, String>]) -> String {
    let mut out = String::from(
        "| scenario | UAVs | seed | lower bound m | EGA m (ratio, covered) | plain GA m (ratio, covered) | boustrophedon m (ratio, covered) | EGA + local search m (ratio, covered) | boustrophedon + local search m (ratio, covered) | EGA / boustrophedon | EGA + LS / boustrophedon + LS | sharp corners E / G / B / E+LS / B+LS | plan s E / G / B / E+LS / B+LS |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let c = match r {
            Ok(c) => c,
            Err(e) => {
                let _ = writeln!(out, "| failed: {e} | | | | | | | | | | | | | |");
                continue;
            }
        };
        let cell = |k: usize| {
            c.routes.get(k).map_or("-".to_string(), |r| {
                format!(
                    "{:.1} ({:.4}, {:.4})",
                    r.length_m, r.ratio, r.coverage_fraction
                )
            })
        };
        let of = |k: usize, f: &dyn Fn(&ContenderRoutes) -> String| {
            c.routes.get(k).map_or("-".to_string(), f)
        };
        let over = |a: usize, b: usize| match (c.routes.get(a), c.routes.get(b)) {
            (Some(e), Some(b)) if b.length_m > 0.0 => format!("{:.4}", e.length_m / b.length_m),
            _ => "-".to_string(),
        };
        let (vs, vs_ls) = (over(0, 2), over(3, 4));
        let _ = writeln!(
            out,
            "| {} | {} | {} | {:.1} | {} | {} | {} | {} | {} | {vs} | {vs_ls} | {} | {} |",
            c.case,
            c.uavs,
            c.seed,
            c.lower_bound_m,
            cell(0),
            cell(1),
            cell(2),
            cell(3),
            cell(4),
            (0..5)
                .map(|k| of(k, &|r| r.sharp_corners.to_string()))
                .collect::<Vec<_>>()
                .join(" / "),
            (0..5)
                .map(|k| of(k, &|r| format!("{:.2}", r.plan_s)))
                .collect::<Vec<_>>()
                .join(" / "),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fleet::plan_fleet;

    fn shipped_input(name: &str) -> FleetPlanInput {
        let s = scenarios::find_shipped(name)
            .expect("shipped")
            .load()
            .expect("loads");
        FleetPlanInput::from_scenario(&s).expect("plannable")
    }

    #[test]
    fn the_ega_column_is_plan_fleets_route_and_all_contenders_cover_the_same_cells() {
        let now = || 0.0;
        for name in ["01_single_uav_open_field", "02_small_orchard"] {
            let input = shipped_input(name);
            let c = compare_fleet(name, &input, &now).expect("compares");
            let plan = plan_fleet(&input, None).expect("plans");
            let who: Vec<Contender> = c.routes.iter().map(|r| r.contender).collect();
            assert_eq!(who, Contender::ALL);
            assert_eq!(c.routes[0].length_m, plan.total_length_m, "{name}");
            assert_eq!(c.lower_bound_m, plan.coverage_lower_bound_m, "{name}");
            assert_eq!(c.routes[0].coverage_fraction, plan.coverage_fraction);
            for r in &c.routes {
                assert!(r.coverage_fraction > 0.99, "{name} {:?}", r.contender);
                assert!(r.ratio >= 1.0, "{name} {:?}: {}", r.contender, r.ratio);
            }
            // The plain GA and the boustrophedon order are other routes; the local
            // search never lengthens a flown route.
            assert_ne!(c.routes[1].length_m, c.routes[0].length_m, "{name}");
            assert_ne!(c.routes[2].length_m, c.routes[0].length_m, "{name}");
            assert!(c.routes[3].length_m <= c.routes[0].length_m, "{name}");
            assert!(c.routes[4].length_m <= c.routes[2].length_m, "{name}");
        }
    }

    #[test]
    fn point_to_point_is_refused() {
        let input = shipped_input("04_paper_experiment");
        assert!(compare_fleet("04", &input, &|| 0.0).is_err());
    }
}
