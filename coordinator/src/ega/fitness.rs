//! Fuzzy fitness (paper eq. 3.5, with eq. 3.3's interest term) and its uncertainty
//! adjustment (eq. 3.6).
//!
//! `F = w1 mu_length(L) + w2 mu_energy(E) + w3 mu_area(A) + w4 mu_area(C)` (eq. 3.5;
//! the last term is eq. 3.3's `C`, the coverage of the areas of interest), each
//! membership read on a ratio to a lower bound so that the weights mean the same on a
//! 10 m and a 90 km problem:
//! - `mu_length`: "short", 1 at `L <= L_lb`, falling linearly to 0 at
//!   `L = length_ratio_zero * L_lb`. `L_lb` is the straight-line distance S-D (point
//!   to point) or area / swath width (coverage).
//! - `mu_energy`: "frugal", the same shape on `E / E_lb`, `E_lb` the per-metre energy
//!   at the most favourable heading times `L_lb`.
//! - `mu_area`: "complete", 0 at a covered fraction of `area_fraction_zero`, rising
//!   linearly to 1 at full coverage. It is steep on purpose: a route that leaves a
//!   share `f` of the cells unseen loses `w3 f / (1 - area_fraction_zero)`, more than
//!   the `L` and `E` terms gain from not flying them, so the GA drops a swath only
//!   where the rest of the route sees its cells.
//! - `C`: the covered share of the region's interest, each cell weighted by how far
//!   its interest exceeds the plain weight 1 (the interest layer of DESIGN 3.1); read
//!   through `mu_area` too. A problem without such cells has no `C` term.
//!
//! `F' = F - alpha mu_obstacle(omega)` (eq. 3.6). Departures from the paper, in two
//! lines: the paper adds the term, which would reward routes near uncertain
//! obstacles; here it is a penalty. And `omega` is the uncertainty integrated along
//! the route over `L_lb` ([`exposure`]), not over the route's own length, so that a
//! detour over clean ground never lowers it.

use crate::fuzzy::Membership;
use serde::{Deserialize, Serialize};

/// Weights and membership shapes of the fuzzy fitness. Defaults in brackets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FuzzyFitness {
    /// w1, weight of `mu_length` \[0.5\].
    pub w_length: f64,
    /// w2, weight of `mu_energy` \[0.3\].
    pub w_energy: f64,
    /// w3, weight of `mu_area` \[0.2\].
    pub w_area: f64,
    /// w4, weight of the interest coverage `C` of eq. 3.3 \[0.2\].
    pub w_interest: f64,
    /// Covered fraction at which `mu_area` reaches 0 \[0.9\].
    pub area_fraction_zero: f64,
    /// `L / L_lb` at which `mu_length` reaches 0 \[3\].
    pub length_ratio_zero: f64,
    /// `E / E_lb` at which `mu_energy` reaches 0 \[3\].
    pub energy_ratio_zero: f64,
    /// alpha of eq. 3.6 \[0.2\].
    pub alpha: f64,
    /// Exposure `omega` at which `mu_obstacle` reaches 1 \[0.3\].
    pub omega_full: f64,
    /// Fitness subtracted per unit of constraint violation \[1\]; any violation also
    /// marks the chromosome infeasible.
    pub violation_penalty: f64,
}

impl Default for FuzzyFitness {
    fn default() -> Self {
        Self {
            w_length: 0.5,
            w_energy: 0.3,
            w_area: 0.2,
            w_interest: 0.2,
            area_fraction_zero: 0.9,
            length_ratio_zero: 3.0,
            energy_ratio_zero: 3.0,
            alpha: 0.2,
            omega_full: 0.3,
            violation_penalty: 1.0,
        }
    }
}

/// What a decoded route measures, for the fitness.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct RouteMeasures {
    /// Route length L, metres.
    pub length_m: f64,
    /// Energy E, joules.
    pub energy_j: f64,
    /// Covered fraction A of the cells to cover, `[0, 1]`.
    pub covered_fraction: f64,
    /// Covered share C of the interest above the plain weight, `[0, 1]`; `None`
    /// where no cell has any.
    pub interest_fraction: Option<f64>,
    /// Exposure omega to uncertain cells ([`exposure`]).
    pub exposure: f64,
    /// Sum of constraint violations (0 = feasible).
    pub violation: f64,
}

/// Lower bounds the memberships are normalised against.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LowerBounds {
    /// L_lb, metres (positive).
    pub length_m: f64,
    /// E_lb, joules (positive).
    pub energy_j: f64,
}

impl FuzzyFitness {
    /// `mu_length(L)`, "short".
    pub fn mu_length(&self, length_m: f64, lb: &LowerBounds) -> f64 {
        Membership::shoulder_left(1.0, self.length_ratio_zero)
            .degree(length_m / lb.length_m.max(1e-9))
    }

    /// `mu_energy(E)`, "frugal".
    pub fn mu_energy(&self, energy_j: f64, lb: &LowerBounds) -> f64 {
        Membership::shoulder_left(1.0, self.energy_ratio_zero)
            .degree(energy_j / lb.energy_j.max(1e-9))
    }

    /// `mu_area(A)`, "complete".
    pub fn mu_area(&self, covered_fraction: f64) -> f64 {
        Membership::shoulder_right(self.area_fraction_zero.min(1.0 - 1e-9), 1.0)
            .degree(covered_fraction)
    }

    /// `mu_obstacle(omega)`, "exposed to uncertain obstacles".
    pub fn mu_obstacle(&self, exposure: f64) -> f64 {
        Membership::shoulder_right(0.0, self.omega_full.max(1e-9)).degree(exposure)
    }

    /// eq. 3.5 with eq. 3.3's interest term.
    pub fn fitness(&self, m: &RouteMeasures, lb: &LowerBounds) -> f64 {
        let f = self.w_length * self.mu_length(m.length_m, lb)
            + self.w_energy * self.mu_energy(m.energy_j, lb)
            + self.w_area * self.mu_area(m.covered_fraction);
        match m.interest_fraction {
            Some(c) => f + self.w_interest * self.mu_area(c),
            None => f,
        }
    }

    /// eq. 3.6 (as a penalty) minus the violation penalty: the Q the engine maximises.
    pub fn adjusted(&self, m: &RouteMeasures, lb: &LowerBounds) -> f64 {
        self.fitness(m, lb)
            - self.alpha * self.mu_obstacle(m.exposure)
            - self.violation_penalty * m.violation
    }
}

/// Exposure omega of eq. 3.6: the uncertainty integrated along the route (metres of
/// fully uncertain ground, [`crate::route::exposure_integral`] summed over its legs)
/// over the problem's `L_lb`. Unlike a mean over the route's own length, flying more
/// clean ground never lowers it.
pub fn exposure(integral_m: f64, lb: &LowerBounds) -> f64 {
    (integral_m / lb.length_m.max(1e-9)).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fitness_by_hand() {
        let f = FuzzyFitness::default();
        let lb = LowerBounds {
            length_m: 100.0,
            energy_j: 1000.0,
        };
        let m = RouteMeasures {
            length_m: 150.0,  // ratio 1.5 -> mu 0.75
            energy_j: 2000.0, // ratio 2 -> mu 0.5
            covered_fraction: 1.0,
            interest_fraction: None,
            exposure: 0.15, // mu_obstacle 0.5
            violation: 0.0,
        };
        let expect = 0.5 * 0.75 + 0.3 * 0.5 + 0.2 * 1.0;
        assert!((f.fitness(&m, &lb) - expect).abs() < 1e-12);
        assert!((f.adjusted(&m, &lb) - (expect - 0.2 * 0.5)).abs() < 1e-12);
        let at_bound = RouteMeasures {
            length_m: 100.0,
            energy_j: 900.0,
            covered_fraction: 1.0,
            ..m
        };
        assert!((f.mu_length(at_bound.length_m, &lb) - 1.0).abs() < 1e-12);
        assert!((f.mu_energy(at_bound.energy_j, &lb) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_route_that_leaves_cells_unseen_loses_more_than_it_saves() {
        let f = FuzzyFitness::default();
        let lb = LowerBounds {
            length_m: 1000.0,
            energy_j: 10_000.0,
        };
        let full = RouteMeasures {
            length_m: 1200.0,
            energy_j: 12_000.0,
            covered_fraction: 1.0,
            ..Default::default()
        };
        // Not flying a swath of 2 % of the lower bound leaves 2 % of the cells unseen.
        let short = RouteMeasures {
            length_m: 1180.0,
            energy_j: 11_800.0,
            covered_fraction: 0.98,
            ..full
        };
        assert!(f.fitness(&full, &lb) > f.fitness(&short, &lb));
        // Where the rest of the route sees those cells, not flying it is pure gain.
        let seen = RouteMeasures {
            covered_fraction: 1.0,
            ..short
        };
        assert!(f.fitness(&seen, &lb) > f.fitness(&full, &lb));
        assert_eq!(f.mu_area(0.9), 0.0);
        assert!((f.mu_area(0.95) - 0.5).abs() < 1e-9);
    }

    #[test]
    fn interest_counts_only_where_a_problem_has_it() {
        let f = FuzzyFitness::default();
        let lb = LowerBounds {
            length_m: 100.0,
            energy_j: 1000.0,
        };
        let plain = RouteMeasures {
            length_m: 120.0,
            energy_j: 1200.0,
            covered_fraction: 1.0,
            ..Default::default()
        };
        let all_seen = RouteMeasures {
            interest_fraction: Some(1.0),
            ..plain
        };
        let half_seen = RouteMeasures {
            interest_fraction: Some(0.95),
            ..plain
        };
        let base = f.fitness(&plain, &lb);
        assert!((f.fitness(&all_seen, &lb) - base - f.w_interest).abs() < 1e-12);
        assert!((f.fitness(&half_seen, &lb) - base - 0.5 * f.w_interest).abs() < 1e-9);
    }

    #[test]
    fn a_detour_over_clean_ground_does_not_lower_the_exposure() {
        let lb = LowerBounds {
            length_m: 100.0,
            energy_j: 1000.0,
        };
        // 10 m over fully uncertain cells, on a route of 120 m or of 300 m.
        let f = FuzzyFitness::default();
        let near = RouteMeasures {
            length_m: 120.0,
            energy_j: 1200.0,
            covered_fraction: 1.0,
            exposure: exposure(10.0, &lb),
            ..Default::default()
        };
        let detour = RouteMeasures {
            length_m: 300.0,
            energy_j: 3000.0,
            exposure: exposure(10.0, &lb),
            ..near
        };
        assert_eq!(near.exposure, detour.exposure);
        assert!(f.adjusted(&near, &lb) > f.adjusted(&detour, &lb));
        // A clean route of the same length as the exposed one scores higher.
        let clean = RouteMeasures {
            exposure: 0.0,
            ..near
        };
        assert!(f.adjusted(&clean, &lb) > f.adjusted(&near, &lb));
    }
}
