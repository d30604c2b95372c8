//! The Enhanced Genetic Algorithm (paper 3.4, Algorithm 1), generic over the
//! chromosome.
//!
//! The engine is the search strategy only. What it optimises is a value implementing
//! [`GeneticProblem`]: the problem owns the chromosome type, its random-walk
//! generator (3.4.1), its fuzzy fitness (eq. 3.5 + 3.6, built from
//! [`fitness::FuzzyFitness`]), the gene compatibility of eq. 3.7 and the gene
//! effectiveness of 3.4.5. Coverage ([`crate::coverage`]) and point to point
//! ([`crate::point_to_point`]) are two such problems.
//!
//! One generation of [`run`], step by step with the file that holds it:
//! 1. evaluation (`fitness.rs`): every chromosome gets its adjusted fitness F';
//! 2. selection (`selection.rs`): `mu_suitability` from fitness rank and diversity
//!    contribution, roulette on it;
//! 3. crossover (`crossover.rs`): at the most compatible gene, eq. 3.7;
//! 4. mutation (`mutation.rs`): of genes whose `mu_effectiveness > theta`;
//! 5. control (`control.rs`): a Sugeno controller adapts P_c and P_m from diversity
//!    and stagnation, around the P_c and P_m given (its operating point);
//! 6. elitism and convergence (`convergence.rs`): eq. 3.9 held for K generations, the
//!    best reached the problem's quality bound (see below), or MaxGen.
//!
//! A problem that knows an upper bound on Q ([`GeneticProblem::quality_bound`]) lets
//! the run stop as soon as the best feasible chromosome is within epsilon of it: from
//! then on no generation can improve Q by epsilon, so eq. 3.9 would hold in every
//! later generation and waiting K of them cannot change the answer. The test runs
//! where eq. 3.9's does, after each generation, so at least one generation of the
//! operators always runs.
//!
//! [`GaVariant::Plain`] runs the same loop as a textbook GA (tournament selection,
//! one-point crossover at a random site, uniform mutation at fixed P_c and P_m), the
//! baseline the EGA is compared against on the same seeds.
//!
//! Determinism: one `ChaCha8Rng::seed_from_u64(seed)` drives every draw, in a fixed
//! order; same seed and inputs give the same result bit for bit.

pub mod control;
pub mod convergence;
pub mod crossover;
pub mod fitness;
pub mod mutation;
pub mod population;
pub mod selection;

pub(crate) use selection::roulette as selection_roulette;

use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// How good a chromosome is, as the problem judges it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Adjusted fitness F' (eq. 3.5 + 3.6) minus any infeasibility penalty; higher is
    /// better. This is the path quality Q of eq. 3.8-3.9.
    pub fitness: f64,
    /// Whether the chromosome meets every hard constraint; infeasible chromosomes are
    /// never returned as the answer.
    pub feasible: bool,
    /// Length of the decoded route, metres.
    pub length_m: f64,
    /// Point to point: distance from the end of the route's longest feasible prefix to
    /// the destination (0 for a feasible route), the paper's "distance to target"
    /// (Fig. 5.4). Coverage: 0.
    pub distance_to_target_m: f64,
}

/// A crossover site: cut parent `p` after gene `i` and parent `q` after gene `j`,
/// with the compatibility `mu_compatibility(p[i], q[j])` of eq. 3.7.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossoverSite {
    /// Gene of the first parent.
    pub i: usize,
    /// Gene of the second parent.
    pub j: usize,
    /// Compatibility in `[0, 1]`.
    pub compatibility: f64,
}

/// How a gene is mutated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MutationMode {
    /// The problem's targeted operator (EGA).
    Targeted,
    /// A uniform random change (plain GA).
    Uniform,
}

/// What the EGA optimises: a chromosome type and the fuzzy judgements about it.
pub trait GeneticProblem {
    /// A candidate solution.
    type Chromosome: Clone;

    /// A random-walk chromosome (3.4.1); `None` if the walk failed.
    fn random_walk(&self, rng: &mut ChaCha8Rng) -> Option<Self::Chromosome>;

    /// Fitness and feasibility of a chromosome.
    fn evaluate(&self, c: &Self::Chromosome) -> Evaluation;

    /// Dissimilarity of two chromosomes in `[0, 1]` (0 = identical), for the
    /// diversity contribution of selection and the controller.
    fn distance(&self, a: &Self::Chromosome, b: &Self::Chromosome) -> f64;

    /// [`Self::distance`] of every pair `i < j` of `chromosomes`, in the order
    /// `(0, 1), (0, 2), ..., (0, n-1), (1, 2), ...`. A problem whose distance does most
    /// of its work per chromosome overrides this to do that work once per chromosome;
    /// the values must be those `distance` gives.
    fn pairwise_distances(&self, chromosomes: &[&Self::Chromosome]) -> Vec<f64> {
        let n = chromosomes.len();
        let mut out = Vec::with_capacity(n * n.saturating_sub(1) / 2);
        for i in 0..n {
            for j in i + 1..n {
                out.push(self.distance(chromosomes[i], chromosomes[j]));
            }
        }
        out
    }

    /// An upper bound on the fitness of every feasible chromosome, if the problem
    /// knows one; `None` (the default) when it does not. The bound must hold, or the
    /// run may stop before a better chromosome is found.
    fn quality_bound(&self) -> Option<f64> {
        None
    }

    /// Every admissible crossover site with its compatibility (eq. 3.7).
    fn crossover_sites(&self, p: &Self::Chromosome, q: &Self::Chromosome) -> Vec<CrossoverSite>;

    /// A uniformly random crossover site (one-point crossover of the plain GA).
    fn random_site(
        &self,
        p: &Self::Chromosome,
        q: &Self::Chromosome,
        rng: &mut ChaCha8Rng,
    ) -> Option<CrossoverSite>;

    /// The two children of a crossover at `site`.
    fn crossover(
        &self,
        p: &Self::Chromosome,
        q: &Self::Chromosome,
        site: CrossoverSite,
    ) -> (Self::Chromosome, Self::Chromosome);

    /// `mu_effectiveness` of mutating each gene (3.4.5), in `[0, 1]`.
    fn gene_effectiveness(&self, c: &Self::Chromosome) -> Vec<f64>;

    /// The chromosome with gene `gene` mutated.
    fn mutate_gene(
        &self,
        c: &Self::Chromosome,
        gene: usize,
        mode: MutationMode,
        rng: &mut ChaCha8Rng,
    ) -> Self::Chromosome;

    /// Structural validity (a permutation is a permutation, waypoints start at S and
    /// end at D). Operators must keep chromosomes valid; tests check it.
    fn is_valid(&self, c: &Self::Chromosome) -> bool;
}

/// Which algorithm the engine runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum GaVariant {
    /// The paper's EGA: fuzzy suitability selection, crossover at the most compatible
    /// gene, mutation of effective genes, fuzzy P_c / P_m control.
    #[default]
    Enhanced,
    /// A plain GA: tournament selection, one-point crossover at a random site, uniform
    /// mutation, fixed P_c and P_m.
    Plain,
}

/// EGA parameters (Algorithm 1's inputs). Defaults in brackets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EgaParams {
    /// PopSize \[48\].
    pub population_size: usize,
    /// MaxGen \[400\].
    pub max_generations: usize,
    /// Initial crossover probability P_c \[0.8\]; fixed in the plain GA.
    pub crossover_probability: f64,
    /// Initial mutation probability P_m \[0.3\]; fixed in the plain GA.
    pub mutation_probability: f64,
    /// Convergence threshold epsilon of eq. 3.9 on Q \[1e-5\].
    pub epsilon: f64,
    /// K: eq. 3.9 must hold this many consecutive generations \[40\].
    pub stall_generations: usize,
    /// Best chromosomes copied unchanged into the next generation \[2\].
    pub elite: usize,
    /// theta of 3.4.5: genes with `mu_effectiveness > theta` may mutate \[0.5\].
    pub mutation_threshold: f64,
    /// Adapt P_c and P_m with the fuzzy controller \[true\].
    pub adaptive: bool,
    /// Tournament size of the plain GA \[3\].
    pub tournament_size: usize,
    /// Attempts per random walk before giving up on an individual \[4\].
    pub walk_attempts: usize,
    /// Which algorithm \[Enhanced\].
    pub variant: GaVariant,
}

impl Default for EgaParams {
    fn default() -> Self {
        Self {
            population_size: 48,
            max_generations: 400,
            crossover_probability: 0.8,
            mutation_probability: 0.3,
            epsilon: 1e-5,
            stall_generations: 40,
            elite: 2,
            mutation_threshold: 0.5,
            adaptive: true,
            tournament_size: 3,
            walk_attempts: 4,
            variant: GaVariant::Enhanced,
        }
    }
}

impl EgaParams {
    /// The plain-GA baseline with otherwise the same parameters.
    pub fn plain(&self) -> Self {
        Self {
            variant: GaVariant::Plain,
            adaptive: false,
            ..self.clone()
        }
    }
}

/// What one generation looked like, for plots and the progress bar.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GenerationStats {
    /// Generation number, 0 = the initial population.
    pub generation: usize,
    /// Fitness Q of the best chromosome so far.
    pub best_fitness: f64,
    /// Mean fitness of the population.
    pub mean_fitness: f64,
    /// Mean pairwise distance of the population, `[0, 1]`.
    pub diversity: f64,
    /// Crossover probability used for this generation's offspring.
    pub crossover_probability: f64,
    /// Mutation probability used for this generation's offspring.
    pub mutation_probability: f64,
    /// Route length of the best chromosome, metres.
    pub best_length_m: f64,
    /// The best chromosome's remaining distance to target, metres (see
    /// [`Evaluation::distance_to_target_m`]).
    pub distance_to_target_m: f64,
    /// Whether the best so far is feasible.
    pub best_feasible: bool,
}

/// The result of an EGA run.
#[derive(Clone, Debug)]
pub struct EgaRun<C> {
    /// The best chromosome found (feasible if any feasible one was seen).
    pub best: C,
    /// Its evaluation.
    pub evaluation: Evaluation,
    /// Best of the initial population (random walks plus any seeds).
    pub initial_best: Evaluation,
    /// Best of the random walks alone (seeds excluded), if any walk succeeded.
    pub random_walk_best: Option<Evaluation>,
    /// One entry per generation, the initial population first.
    pub history: Vec<GenerationStats>,
    /// Whether eq. 3.9 or the quality bound stopped the run (else MaxGen did).
    pub converged: bool,
    /// Whether the best reached the problem's quality bound (within epsilon), which
    /// stopped the run.
    pub reached_bound: bool,
}

/// One evaluated member of the population.
#[derive(Clone, Debug)]
pub(crate) struct Member<C> {
    pub(crate) chromosome: C,
    pub(crate) eval: Evaluation,
}

/// Orders evaluations: feasible before infeasible, then by fitness.
pub(crate) fn better(a: &Evaluation, b: &Evaluation) -> bool {
    match (a.feasible, b.feasible) {
        (true, false) => true,
        (false, true) => false,
        _ => a.fitness > b.fitness,
    }
}

/// Runs Algorithm 1 on `problem` from a random-walk population plus `seeds` (extra
/// chromosomes such as a warm start or a grid path; at most half the population).
/// `on_generation` is called after every generation.
///
/// Returns `None` when no valid chromosome could be built at all.
pub fn run<P: GeneticProblem>(
    problem: &P,
    params: &EgaParams,
    seed: u64,
    seeds: Vec<P::Chromosome>,
    mut on_generation: impl FnMut(&GenerationStats),
) -> Option<EgaRun<P::Chromosome>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = params.population_size.max(4);
    let init = population::initial_population(problem, params, n, seeds, &mut rng);
    if init.members.is_empty() {
        return None;
    }
    let mut pop = init.members;
    let initial_best = best_of(&pop).eval;
    let mut best = best_of(&pop).clone();
    let mut p_c = params.crossover_probability;
    let mut p_m = params.mutation_probability;
    let mut conv = convergence::Convergence::new(params.epsilon, params.stall_generations);
    let mut history = Vec::with_capacity(params.max_generations + 1);
    let mut stagnation = 0usize;
    let mut converged = false;
    let mut reached_bound = false;
    let bound = problem.quality_bound();

    let mut scores = selection::score(problem, &pop);
    let stats0 = stats(0, &best, &pop, scores.diversity, p_c, p_m);
    on_generation(&stats0);
    history.push(stats0);
    conv.observe(best.eval.fitness);

    let controller = control::FuzzyController::default();
    let given = (params.crossover_probability, params.mutation_probability);
    for generation in 1..=params.max_generations {
        // The controller's rates around the given P_c and P_m (at the defaults, its
        // rule outputs themselves).
        if params.adaptive && params.variant == GaVariant::Enhanced {
            let stag = stagnation as f64 / params.stall_generations.max(1) as f64;
            (p_c, p_m) = controller.adapt_around(given, scores.diversity, stag);
        }
        let mut next: Vec<Member<P::Chromosome>> = elites(&pop, params.elite.min(n - 1));
        while next.len() < n {
            let (a, b) = match params.variant {
                GaVariant::Enhanced => (
                    selection::by_suitability(
                        &scores.suitability,
                        params.tournament_size,
                        &mut rng,
                    ),
                    selection::by_suitability(
                        &scores.suitability,
                        params.tournament_size,
                        &mut rng,
                    ),
                ),
                GaVariant::Plain => (
                    selection::tournament(&pop, params.tournament_size, &mut rng),
                    selection::tournament(&pop, params.tournament_size, &mut rng),
                ),
            };
            let (pa, pb) = (&pop[a].chromosome, &pop[b].chromosome);
            let (mut c1, mut c2) = if rand::RngExt::random_bool(&mut rng, p_c.clamp(0.0, 1.0)) {
                crossover::cross(problem, params.variant, pa, pb, &mut rng)
            } else {
                (pa.clone(), pb.clone())
            };
            c1 = mutation::mutate(problem, params, p_m, c1, &mut rng);
            c2 = mutation::mutate(problem, params, p_m, c2, &mut rng);
            for c in [c1, c2] {
                if next.len() < n && problem.is_valid(&c) {
                    let eval = problem.evaluate(&c);
                    next.push(Member {
                        chromosome: c,
                        eval,
                    });
                }
            }
        }
        pop = next;
        let gen_best = best_of(&pop);
        if better(&gen_best.eval, &best.eval) {
            if gen_best.eval.fitness - best.eval.fitness > params.epsilon
                || gen_best.eval.feasible != best.eval.feasible
            {
                stagnation = 0;
            } else {
                stagnation += 1;
            }
            best = gen_best.clone();
        } else {
            stagnation += 1;
        }
        scores = selection::score(problem, &pop);
        let s = stats(generation, &best, &pop, scores.diversity, p_c, p_m);
        on_generation(&s);
        history.push(s);
        // eq. 3.9 on the best-so-far quality, K consecutive generations.
        if conv.observe(best.eval.fitness) && best.eval.feasible {
            converged = true;
            break;
        }
        // The bound: no later generation can improve Q by epsilon (module docs).
        if best.eval.feasible && bound.is_some_and(|q| best.eval.fitness >= q - params.epsilon) {
            converged = true;
            reached_bound = true;
            break;
        }
    }
    Some(EgaRun {
        best: best.chromosome,
        evaluation: best.eval,
        initial_best,
        random_walk_best: init.random_walk_best,
        history,
        converged,
        reached_bound,
    })
}

fn best_of<C>(pop: &[Member<C>]) -> &Member<C> {
    let mut b = &pop[0];
    for m in &pop[1..] {
        if better(&m.eval, &b.eval) {
            b = m;
        }
    }
    b
}

fn elites<C: Clone>(pop: &[Member<C>], k: usize) -> Vec<Member<C>> {
    let mut idx: Vec<usize> = (0..pop.len()).collect();
    idx.sort_by(|&a, &b| {
        if better(&pop[a].eval, &pop[b].eval) {
            std::cmp::Ordering::Less
        } else if better(&pop[b].eval, &pop[a].eval) {
            std::cmp::Ordering::Greater
        } else {
            a.cmp(&b)
        }
    });
    idx.into_iter().take(k).map(|i| pop[i].clone()).collect()
}

fn stats<C>(
    generation: usize,
    best: &Member<C>,
    pop: &[Member<C>],
    diversity: f64,
    p_c: f64,
    p_m: f64,
) -> GenerationStats {
    let mean = pop.iter().map(|m| m.eval.fitness).sum::<f64>() / pop.len() as f64;
    GenerationStats {
        generation,
        best_fitness: best.eval.fitness,
        mean_fitness: mean,
        diversity,
        crossover_probability: p_c,
        mutation_probability: p_m,
        best_length_m: best.eval.length_m,
        distance_to_target_m: best.eval.distance_to_target_m,
        best_feasible: best.eval.feasible,
    }
}
