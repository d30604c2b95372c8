//! Fuzzy-enhanced selection (paper 3.4.3, Algorithm 1 step 3).
//!
//! `mu_suitability(c_i)` is a zero-order Sugeno inference over two inputs: the
//! chromosome's fitness rank (1 = best, 0 = worst) and its diversity contribution
//! (mean distance to the rest of the population, divided by the population's
//! largest). A good chromosome is suitable; a mediocre but unusual one is kept in
//! play, which is what protects the EGA from premature convergence. Parents are then
//! drawn by roulette on `mu_suitability`, the most suitable of `tournament_size`
//! draws winning. (The eq. 3.6 adjustment is already part of
//! the fitness the problem returns.)

use super::{GeneticProblem, Member, better};
use crate::fuzzy::{Membership, SugenoRule, SugenoSystem};
use rand::RngExt;
use rand::rngs::ChaCha8Rng;

/// Suitability of every member and the population's diversity.
pub(crate) struct Scores {
    pub(crate) suitability: Vec<f64>,
    /// Mean pairwise distance, `[0, 1]`.
    pub(crate) diversity: f64,
}

/// The suitability rule base: inputs (rank, diversity contribution), both in `[0, 1]`
/// with terms low / medium / high.
pub fn suitability_system() -> SugenoSystem {
    let lmh = vec![
        Membership::shoulder_left(0.0, 0.5),
        Membership::triangle(0.0, 0.5, 1.0),
        Membership::shoulder_right(0.5, 1.0),
    ];
    let (l, m, h) = (Some(0), Some(1), Some(2));
    SugenoSystem {
        inputs: vec![lmh.clone(), lmh],
        rules: vec![
            SugenoRule::new(vec![h, None], 1.0),
            SugenoRule::new(vec![m, h], 0.7),
            SugenoRule::new(vec![m, m], 0.5),
            SugenoRule::new(vec![m, l], 0.3),
            SugenoRule::new(vec![l, h], 0.35),
            SugenoRule::new(vec![l, m], 0.12),
            SugenoRule::new(vec![l, l], 0.02),
        ],
        default_output: 0.1,
    }
}

/// `mu_suitability` for every member.
pub(crate) fn score<P: GeneticProblem>(problem: &P, pop: &[Member<P::Chromosome>]) -> Scores {
    let n = pop.len();
    let mut contrib = vec![0.0; n];
    let mut total = 0.0;
    let chromosomes: Vec<&P::Chromosome> = pop.iter().map(|m| &m.chromosome).collect();
    let mut distances = problem.pairwise_distances(&chromosomes).into_iter();
    for i in 0..n {
        for j in i + 1..n {
            let d = distances.next().unwrap_or(0.0).clamp(0.0, 1.0);
            contrib[i] += d;
            contrib[j] += d;
            total += d;
        }
    }
    let pairs = (n * n.saturating_sub(1) / 2).max(1);
    let diversity = total / pairs as f64;
    let max_c = contrib.iter().copied().fold(0.0, f64::max).max(1e-12);
    // Rank: 1 for the best, 0 for the worst (stable order on ties).
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        if better(&pop[a].eval, &pop[b].eval) {
            std::cmp::Ordering::Less
        } else if better(&pop[b].eval, &pop[a].eval) {
            std::cmp::Ordering::Greater
        } else {
            a.cmp(&b)
        }
    });
    let mut rank = vec![0.0; n];
    for (pos, &i) in order.iter().enumerate() {
        rank[i] = if n > 1 {
            1.0 - pos as f64 / (n - 1) as f64
        } else {
            1.0
        };
    }
    let sys = suitability_system();
    let suitability = (0..n)
        .map(|i| sys.infer(&[rank[i], contrib[i] / max_c]))
        .collect();
    Scores {
        suitability,
        diversity,
    }
}

/// Roulette-wheel draw of an index with probability proportional to `weights`.
pub(crate) fn roulette(weights: &[f64], rng: &mut ChaCha8Rng) -> usize {
    let total: f64 = weights.iter().map(|w| w.max(0.0)).sum();
    if total <= 0.0 {
        return rng.random_range(0..weights.len());
    }
    let mut r = rng.random_range(0.0..total);
    for (i, w) in weights.iter().enumerate() {
        let w = w.max(0.0);
        if r < w {
            return i;
        }
        r -= w;
    }
    weights.len() - 1
}

/// The EGA's parent draw: `k` roulette draws on `mu_suitability`, the most suitable
/// of them wins (roulette alone is too weak a pressure for long chromosomes).
pub(crate) fn by_suitability(suitability: &[f64], k: usize, rng: &mut ChaCha8Rng) -> usize {
    let mut best = roulette(suitability, rng);
    for _ in 1..k.max(1) {
        let c = roulette(suitability, rng);
        if suitability[c] > suitability[best] {
            best = c;
        }
    }
    best
}

/// Tournament selection of the plain GA: the best of `k` uniform draws.
pub(crate) fn tournament<C>(pop: &[Member<C>], k: usize, rng: &mut ChaCha8Rng) -> usize {
    let mut best = rng.random_range(0..pop.len());
    for _ in 1..k.max(1) {
        let c = rng.random_range(0..pop.len());
        if better(&pop[c].eval, &pop[best].eval) {
            best = c;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suitability_prefers_good_and_diverse() {
        let s = suitability_system();
        let best = s.infer(&[1.0, 0.0]);
        let mediocre_diverse = s.infer(&[0.5, 1.0]);
        let mediocre_common = s.infer(&[0.5, 0.0]);
        let worst = s.infer(&[0.0, 0.0]);
        assert!((best - 1.0).abs() < 1e-12);
        assert!((mediocre_diverse - 0.7).abs() < 1e-12);
        assert!((mediocre_common - 0.3).abs() < 1e-12);
        assert!((worst - 0.02).abs() < 1e-12);
        // Between terms: rank 0.75 -> medium 0.5, high 0.5; diversity 1 -> high.
        // rules: (h,*) 0.5 -> 1.0, (m,h) 0.5 -> 0.7: (0.5 + 0.35) / 1.0.
        assert!((s.infer(&[0.75, 1.0]) - 0.85).abs() < 1e-12);
    }
}
