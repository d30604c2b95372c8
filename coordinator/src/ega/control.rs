//! Fuzzy adaptation of P_c and P_m (DESIGN 3.3: "a small Mamdani or Sugeno fuzzy
//! controller adapts P_c and P_m from diversity and stagnation").
//!
//! Two zero-order Sugeno systems over the same inputs: population diversity (mean
//! pairwise distance, `[0, 1]`) and stagnation (generations since the best improved,
//! divided by K, clamped to `[0, 1]`). A diverse, improving population exploits
//! (crossover high, mutation low); a converged or stalled one explores (mutation high).
//! The paper names P_c and P_m as fixed inputs of Algorithm 1; adapting them is this
//! project's reading of "enhanced". The inputs stay meaningful: the controller's rule
//! outputs are written for the operating point [`REFERENCE`], and
//! [`FuzzyController::adapt_around`] scales them by the given P_c and P_m over that
//! point (a scenario's `mutation_prob = 0.15` halves every mutation rate the rules
//! give at the reference 0.3).

use crate::fuzzy::{Membership, SugenoRule, SugenoSystem};
use serde::{Deserialize, Serialize};

/// The `(P_c, P_m)` the rule tables are written for: [`super::EgaParams`]'s defaults.
pub const REFERENCE: (f64, f64) = (0.8, 0.3);

/// The controller: rule tables for P_c and P_m.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FuzzyController {
    /// P_c = f(diversity, stagnation).
    pub crossover: SugenoSystem,
    /// P_m = f(diversity, stagnation).
    pub mutation: SugenoSystem,
}

impl Default for FuzzyController {
    fn default() -> Self {
        // Diversity: low below 0.05, high above 0.3. Stagnation: low / high.
        let diversity = vec![
            Membership::shoulder_left(0.05, 0.3),
            Membership::shoulder_right(0.05, 0.3),
        ];
        let stagnation = vec![
            Membership::shoulder_left(0.0, 0.6),
            Membership::shoulder_right(0.0, 0.6),
        ];
        let (lo, hi) = (Some(0), Some(1));
        let inputs = vec![diversity, stagnation];
        Self {
            crossover: SugenoSystem {
                inputs: inputs.clone(),
                rules: vec![
                    SugenoRule::new(vec![hi, lo], 0.9),
                    SugenoRule::new(vec![hi, hi], 0.75),
                    SugenoRule::new(vec![lo, lo], 0.7),
                    SugenoRule::new(vec![lo, hi], 0.5),
                ],
                default_output: 0.8,
            },
            mutation: SugenoSystem {
                inputs,
                rules: vec![
                    SugenoRule::new(vec![hi, lo], 0.2),
                    SugenoRule::new(vec![hi, hi], 0.45),
                    SugenoRule::new(vec![lo, lo], 0.5),
                    SugenoRule::new(vec![lo, hi], 0.8),
                ],
                default_output: 0.3,
            },
        }
    }
}

impl FuzzyController {
    /// `(P_c, P_m)` for the given diversity and normalised stagnation.
    pub fn adapt(&self, diversity: f64, stagnation: f64) -> (f64, f64) {
        let x = [diversity.clamp(0.0, 1.0), stagnation.clamp(0.0, 1.0)];
        (
            self.crossover.infer(&x).clamp(0.0, 1.0),
            self.mutation.infer(&x).clamp(0.0, 1.0),
        )
    }

    /// [`Self::adapt`] around the operating point `(p_c, p_m)`: each output scaled by
    /// the given probability over [`REFERENCE`]'s, clamped to `[0, 1]`. At the
    /// reference itself the outputs are [`Self::adapt`]'s bit for bit.
    pub fn adapt_around(
        &self,
        (p_c, p_m): (f64, f64),
        diversity: f64,
        stagnation: f64,
    ) -> (f64, f64) {
        let (c, m) = self.adapt(diversity, stagnation);
        let scale = |out: f64, given: f64, reference: f64| {
            if given == reference {
                out
            } else {
                (out * (given / reference)).clamp(0.0, 1.0)
            }
        };
        (scale(c, p_c, REFERENCE.0), scale(m, p_m, REFERENCE.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explores_when_stalled_and_exploits_when_diverse() {
        let c = FuzzyController::default();
        let (pc, pm) = c.adapt(0.5, 0.0);
        assert!((pc - 0.9).abs() < 1e-12 && (pm - 0.2).abs() < 1e-12);
        let (pc, pm) = c.adapt(0.0, 1.0);
        assert!((pc - 0.5).abs() < 1e-12 && (pm - 0.8).abs() < 1e-12);
        // Halfway in both: every rule fires at 0.5, outputs average.
        let (pc, pm) = c.adapt(0.175, 0.3);
        assert!((pc - (0.9 + 0.75 + 0.7 + 0.5) / 4.0).abs() < 1e-12, "{pc}");
        assert!((pm - (0.2 + 0.45 + 0.5 + 0.8) / 4.0).abs() < 1e-12, "{pm}");
    }

    #[test]
    fn rates_follow_the_given_operating_point() {
        let c = FuzzyController::default();
        assert_eq!(c.adapt_around(REFERENCE, 0.5, 0.0), c.adapt(0.5, 0.0));
        let (pc, pm) = c.adapt_around((0.4, 0.15), 0.5, 0.0);
        assert!(
            (pc - 0.45).abs() < 1e-12 && (pm - 0.1).abs() < 1e-12,
            "{pc} {pm}"
        );
        let (pc, pm) = c.adapt_around((1.0, 0.9), 0.0, 1.0);
        assert!((pc - 0.625).abs() < 1e-12 && pm == 1.0, "{pc} {pm}");
    }
}
