//! The generation loop: evaluation with a cache, reports, stop rules, and the genetic operators.

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::convert::Infallible;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::{Crossover, GaConfig, GaError, Genome, Selection};

/// What the per-generation callback wants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Go on to the next generation (unless a stop rule ends the run).
    Continue,
    /// End the run now.
    Stop,
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum StopReason {
    /// The best fitness reached the configured target.
    TargetReached,
    /// The callback returned [`Control::Stop`].
    Stopped,
    /// The best fitness did not improve for the configured number of generations.
    Stalled,
    /// The configured number of generations was evaluated.
    MaxGenerations,
}

/// The figures of one generation, as kept in [`GaResult::history`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct GenerationStats {
    /// The generation index; the initial population is generation 0.
    pub generation: usize,
    /// The best fitness seen so far in the run.
    pub best_fitness: f64,
    /// The best fitness in this generation's population (non-decreasing with elitism >= 1).
    pub generation_best_fitness: f64,
    /// The mean fitness of this generation's population.
    pub mean_fitness: f64,
    /// Fitness evaluations so far (genomes met for the first time in the run).
    pub evaluations: usize,
    /// Individuals so far whose fitness came from the cache instead;
    /// `evaluations + cache_hits` is the number of individuals met so far.
    pub cache_hits: usize,
}

/// What the per-generation callback sees: the generation's figures and the best individual so
/// far.
#[derive(Debug, Clone, Copy)]
#[non_exhaustive]
pub struct GenerationReport<'a> {
    /// The generation's figures.
    pub stats: GenerationStats,
    /// The decoded parameter values of the best individual so far.
    pub best_values: &'a [f64],
    /// The genome of the best individual so far.
    pub best_genome: &'a Genome,
}

/// The outcome of a run.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct GaResult {
    /// The decoded parameter values of the best individual met.
    pub best_values: Vec<f64>,
    /// Its fitness.
    pub best_fitness: f64,
    /// Its genome.
    pub best_genome: Genome,
    /// Generations evaluated, the initial population included.
    pub generations: usize,
    /// Why the run ended.
    pub stop_reason: StopReason,
    /// Fitness evaluations in the whole run.
    pub evaluations: usize,
    /// Individuals whose fitness came from the cache.
    pub cache_hits: usize,
    /// Every generation's figures, in order.
    pub history: Vec<GenerationStats>,
}

/// Maximises `fitness` over the configured parameters, evaluating each generation's new genomes
/// in parallel with rayon (in the current thread pool).
///
/// `fitness` gets one value per parameter, in [`GaConfig::params`] order, and returns the
/// fitness to maximise; a NaN counts as `-inf`. It must be deterministic: each genome is
/// evaluated once per run and its fitness cached. `on_generation` is called after each
/// generation is evaluated, the initial population (generation 0) included, and can stop the
/// run.
///
/// The result depends only on the configuration (its seed included) and the fitness function,
/// not on the number of threads: all random draws happen on the calling thread in a fixed order,
/// and the parallel part only fills in fitness values by index.
///
/// ```
/// use cloudfit_ga::{Control, GaConfig, ParamSpec, StopReason, run};
///
/// // The top of a parabola at x = 0.6, a point of the 8-bit grid over [0, 1.7].
/// let config = GaConfig::builder(vec![ParamSpec::new(0.0, 1.7, 8)?])
///     .target_fitness(0.0)
///     .seed(1)
///     .build()?;
/// let result = run(&config, |x| -(x[0] - 0.6).powi(2), |_| Control::Continue);
/// assert_eq!(result.stop_reason, StopReason::TargetReached);
/// assert_eq!(result.best_values, [0.6]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn run<F, C>(config: &GaConfig, fitness: F, on_generation: C) -> GaResult
where
    F: Fn(&[f64]) -> f64 + Sync,
    C: FnMut(&GenerationReport<'_>) -> Control,
{
    let evaluate = |batch: &[Vec<f64>], out: &mut [f64]| -> Result<(), Infallible> {
        out.par_iter_mut()
            .zip(batch.par_iter())
            .for_each(|(slot, values)| *slot = fitness(values));
        Ok(())
    };
    match evolve(config, evaluate, on_generation) {
        Ok(result) => result,
        Err(never) => match never {},
    }
}

/// [`run`] with a caller that evaluates a whole generation at once: `evaluate` gets the decoded
/// values of every genome of the generation not met before in the run (each once, in population
/// order) and returns their fitness in the same order. It may evaluate them in any order or
/// grouping it likes (by one parameter, to share work), on any threads.
///
/// ```
/// use cloudfit_ga::{Control, GaConfig, ParamSpec, run_batch};
///
/// let config = GaConfig::builder(vec![ParamSpec::new(-1.0, 1.0, 6)?; 2])
///     .max_generations(30)
///     .build()?;
/// let result = run_batch(
///     &config,
///     |batch| batch.iter().map(|v| -(v[0] * v[0] + v[1] * v[1])).collect(),
///     |_| Control::Continue,
/// )?;
/// assert!(result.best_fitness > -0.01);
/// assert!(result.evaluations < 30 * 50);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
///
/// [`GaError::BatchLength`] if `evaluate` returns a different number of values than it was given
/// individuals; the run ends there.
pub fn run_batch<E, C>(
    config: &GaConfig,
    mut evaluate: E,
    on_generation: C,
) -> Result<GaResult, GaError>
where
    E: FnMut(&[Vec<f64>]) -> Vec<f64>,
    C: FnMut(&GenerationReport<'_>) -> Control,
{
    let checked = |batch: &[Vec<f64>], out: &mut [f64]| {
        let fitness = evaluate(batch);
        if fitness.len() != out.len() {
            return Err(GaError::BatchLength {
                expected: out.len(),
                got: fitness.len(),
            });
        }
        out.copy_from_slice(&fitness);
        Ok(())
    };
    evolve(config, checked, on_generation)
}

/// The generation loop. `evaluate` fills in the fitness of a batch of decoded genomes.
fn evolve<E, C, Err>(
    config: &GaConfig,
    mut evaluate: E,
    mut on_generation: C,
) -> Result<GaResult, Err>
where
    E: FnMut(&[Vec<f64>], &mut [f64]) -> Result<(), Err>,
    C: FnMut(&GenerationReport<'_>) -> Control,
{
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed());
    let population_size = config.population_size();
    let mut population: Vec<Genome> = (0..population_size)
        .map(|_| Genome::random(config.genome_len(), &mut rng))
        .collect();
    let mut cache = FitnessCache::default();
    let mut fitness = vec![f64::NEG_INFINITY; population_size];
    // Replaced by generation 0's fittest before anyone sees it.
    let mut best = Best {
        genome: population[0].clone(),
        values: Vec::new(),
        fitness: f64::NEG_INFINITY,
    };
    let mut since_improvement = 0;
    let mut history = Vec::new();
    let mut generation = 0;
    let stop_reason = loop {
        cache.evaluate(config, &population, &mut fitness, &mut evaluate)?;

        // The generation's figures and the best so far (a strictly better fitness replaces it).
        let (generation_best, generation_best_fitness) = fittest(&fitness);
        let mean_fitness = fitness.iter().sum::<f64>() / population_size as f64;
        if generation == 0 || generation_best_fitness > best.fitness {
            let genome = population[generation_best].clone();
            best = Best {
                values: config.decode_unchecked(&genome),
                genome,
                fitness: generation_best_fitness,
            };
            since_improvement = 0;
        } else {
            since_improvement += 1;
        }
        let stats = GenerationStats {
            generation,
            best_fitness: best.fitness,
            generation_best_fitness,
            mean_fitness,
            evaluations: cache.evaluations,
            cache_hits: cache.hits,
        };
        history.push(stats);
        let control = on_generation(&GenerationReport {
            stats,
            best_values: &best.values,
            best_genome: &best.genome,
        });

        // The stop rules, most specific first.
        if config
            .target_fitness()
            .is_some_and(|target| best.fitness >= target)
        {
            break StopReason::TargetReached;
        }
        if control == Control::Stop {
            break StopReason::Stopped;
        }
        if config
            .stall_generations()
            .is_some_and(|stall| since_improvement >= stall)
        {
            break StopReason::Stalled;
        }
        if generation + 1 >= config.max_generations() {
            break StopReason::MaxGenerations;
        }

        population = next_generation(config, &population, &fitness, &mut rng);
        generation += 1;
    };
    Ok(GaResult {
        best_values: best.values,
        best_fitness: best.fitness,
        best_genome: best.genome,
        generations: generation + 1,
        stop_reason,
        evaluations: cache.evaluations,
        cache_hits: cache.hits,
        history,
    })
}

/// The best individual met so far.
struct Best {
    /// Its genome.
    genome: Genome,
    /// Its decoded values.
    values: Vec<f64>,
    /// Its fitness.
    fitness: f64,
}

/// Every genome's fitness met in this run, and the counts of evaluations and cache hits.
#[derive(Default)]
struct FitnessCache {
    /// Fitness by genome.
    known: HashMap<Genome, f64>,
    /// Fitness evaluations so far.
    evaluations: usize,
    /// Individuals whose fitness came from `known`.
    hits: usize,
}

impl FitnessCache {
    /// Fills `fitness` for `population`: from the cache where the genome is known, else by one
    /// call of `evaluate` with every new genome once, in population order. NaN becomes -inf.
    fn evaluate<E, Err>(
        &mut self,
        config: &GaConfig,
        population: &[Genome],
        fitness: &mut [f64],
        evaluate: &mut E,
    ) -> Result<(), Err>
    where
        E: FnMut(&[Vec<f64>], &mut [f64]) -> Result<(), Err>,
    {
        // New genomes (first occurrence) and, for every individual, where its fitness will be.
        let mut new_genomes: Vec<&Genome> = Vec::new();
        let mut new_index: HashMap<&Genome, usize> = HashMap::new();
        let mut pending: Vec<(usize, usize)> = Vec::new();
        for (individual, genome) in population.iter().enumerate() {
            if let Some(&known) = self.known.get(genome) {
                fitness[individual] = known;
                self.hits += 1;
                continue;
            }
            match new_index.entry(genome) {
                Entry::Occupied(entry) => {
                    pending.push((individual, *entry.get()));
                    self.hits += 1;
                }
                Entry::Vacant(entry) => {
                    entry.insert(new_genomes.len());
                    pending.push((individual, new_genomes.len()));
                    new_genomes.push(genome);
                }
            }
        }
        if new_genomes.is_empty() {
            return Ok(());
        }
        let batch: Vec<Vec<f64>> = new_genomes
            .iter()
            .map(|genome| config.decode_unchecked(genome))
            .collect();
        let mut new_fitness = vec![f64::NEG_INFINITY; batch.len()];
        evaluate(&batch, &mut new_fitness)?;
        self.evaluations += batch.len();
        for value in &mut new_fitness {
            if value.is_nan() {
                *value = f64::NEG_INFINITY;
            }
        }
        for (genome, &value) in new_genomes.iter().zip(&new_fitness) {
            self.known.insert((*genome).clone(), value);
        }
        for (individual, new) in pending {
            fitness[individual] = new_fitness[new];
        }
        Ok(())
    }
}

/// The index and fitness of the fittest individual (the first on a tie).
fn fittest(fitness: &[f64]) -> (usize, f64) {
    let mut best = (0, fitness[0]);
    for (index, &value) in fitness.iter().enumerate().skip(1) {
        if value > best.1 {
            best = (index, value);
        }
    }
    best
}

/// Selection, crossover, mutation and elitism: the population of the next generation.
fn next_generation(
    config: &GaConfig,
    population: &[Genome],
    fitness: &[f64],
    rng: &mut ChaCha8Rng,
) -> Vec<Genome> {
    let size = population.len();
    let mut next = Vec::with_capacity(size);

    // Elitism: the fittest, unchanged (ties by index, so the order is reproducible).
    if config.elitism() > 0 {
        let mut order: Vec<usize> = (0..size).collect();
        order.sort_by(|&a, &b| fitness[b].total_cmp(&fitness[a]).then(a.cmp(&b)));
        next.extend(
            order[..config.elitism()]
                .iter()
                .map(|&index| population[index].clone()),
        );
    }

    let selector = Selector::new(config.selection(), fitness);
    while next.len() < size {
        let mother = selector.pick(rng);
        let father = selector.pick(rng);
        let mut first = population[mother].clone();
        let mut second = population[father].clone();
        if rng.random::<f64>() < config.crossover_rate() {
            recombine(config.crossover(), &mut first, &mut second, rng);
        }
        mutate(&mut first, config.mutation_rate(), rng);
        next.push(first);
        if next.len() < size {
            mutate(&mut second, config.mutation_rate(), rng);
            next.push(second);
        }
    }
    next
}

/// Parent selection over one generation's fitness.
enum Selector<'a> {
    /// Tournaments of `size`.
    Tournament {
        /// The generation's fitness.
        fitness: &'a [f64],
        /// Individuals per tournament.
        size: usize,
    },
    /// Roulette wheel: cumulative weights, their total > 0.
    Wheel {
        /// `cumulative[i]`: the sum of the weights of individuals 0..=i.
        cumulative: Vec<f64>,
    },
    /// Every individual equally likely (a roulette with no usable weights).
    Uniform {
        /// Population size.
        size: usize,
    },
}

impl<'a> Selector<'a> {
    /// Prepares the selection for one generation.
    fn new(selection: Selection, fitness: &'a [f64]) -> Self {
        match selection {
            Selection::Tournament { size } => Self::Tournament { fitness, size },
            Selection::Roulette => roulette(fitness),
        }
    }

    /// One parent's index.
    fn pick(&self, rng: &mut ChaCha8Rng) -> usize {
        match self {
            Self::Tournament { fitness, size } => {
                let mut winner = rng.random_range(0..fitness.len());
                for _ in 1..*size {
                    let challenger = rng.random_range(0..fitness.len());
                    if fitness[challenger] > fitness[winner] {
                        winner = challenger;
                    }
                }
                winner
            }
            Self::Wheel { cumulative } => {
                let total = cumulative[cumulative.len() - 1];
                let spin = rng.random::<f64>() * total;
                // The first individual whose cumulative weight exceeds the spin; zero-weight
                // individuals are never picked.
                cumulative
                    .partition_point(|&sum| sum <= spin)
                    .min(cumulative.len() - 1)
            }
            Self::Uniform { size } => rng.random_range(0..*size),
        }
    }
}

/// The roulette wheel: weights `fitness - worst` (or 1 for every `+inf` if there is one).
fn roulette(fitness: &[f64]) -> Selector<'_> {
    let weights: Vec<f64> = if fitness.contains(&f64::INFINITY) {
        fitness
            .iter()
            .map(|&f| if f == f64::INFINITY { 1.0 } else { 0.0 })
            .collect()
    } else {
        let worst = fitness
            .iter()
            .copied()
            .filter(|f| f.is_finite())
            .fold(f64::INFINITY, f64::min);
        fitness
            .iter()
            .map(|&f| if f.is_finite() { f - worst } else { 0.0 })
            .collect()
    };
    let mut cumulative = Vec::with_capacity(weights.len());
    let mut sum = 0.0;
    for weight in weights {
        sum += weight;
        cumulative.push(sum);
    }
    if sum > 0.0 && sum.is_finite() {
        Selector::Wheel { cumulative }
    } else {
        Selector::Uniform {
            size: fitness.len(),
        }
    }
}

/// Recombines two children in place.
fn recombine(kind: Crossover, first: &mut Genome, second: &mut Genome, rng: &mut ChaCha8Rng) {
    let len = first.len();
    if len < 2 {
        // No cut point inside a string of fewer than two bits; uniform would only swap whole
        // children, which changes nothing either.
        return;
    }
    match kind {
        Crossover::OnePoint => {
            let cut = rng.random_range(1..len);
            first.swap_range(second, cut, len);
        }
        Crossover::TwoPoint => {
            let a = rng.random_range(1..len);
            if len == 2 {
                first.swap_range(second, a, len);
            } else {
                // A second cut point among the other len - 2 inner positions.
                let mut b = rng.random_range(1..len - 1);
                if b >= a {
                    b += 1;
                }
                first.swap_range(second, a.min(b), a.max(b));
            }
        }
        Crossover::Uniform => first.swap_masked(second, |_| rng.random::<u64>()),
    }
}

/// Flips every bit with probability `rate`.
fn mutate(genome: &mut Genome, rate: f64, rng: &mut ChaCha8Rng) {
    if rate <= 0.0 {
        return;
    }
    for index in 0..genome.len() {
        if rng.random::<f64>() < rate {
            genome.flip(index);
        }
    }
}
