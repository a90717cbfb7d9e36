//! The validated configuration of a run and its builder.

use crate::{GaError, Genome, ParamSpec};

/// How parents are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Selection {
    /// `size` individuals drawn uniformly (with replacement); the fittest wins (the first drawn
    /// on a tie). Size 2 is the common choice; larger is greedier.
    Tournament {
        /// Individuals per tournament, 1 to the population size.
        size: usize,
    },
    /// Fitness-proportional ("roulette wheel") on the fitness minus the generation's worst
    /// (windowing), so that any fitness scale works; the worst is picked only when all are
    /// equal, and then every individual is equally likely. A `+inf` fitness wins outright.
    Roulette,
}

/// How two parents' bit strings are recombined into two children.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Crossover {
    /// One cut point, uniform in 1..len; the children exchange the tails.
    OnePoint,
    /// Two distinct cut points; the children exchange the segment between them.
    TwoPoint,
    /// Every bit is exchanged with probability 1/2.
    Uniform,
}

/// How a parameter's bits in the genome give its code (the grid index).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Coding {
    /// The bits are the code in plain binary, most significant bit first. Neighbouring codes can
    /// differ in many bits (127 = 01111111, 128 = 10000000: a "Hamming cliff").
    Binary,
    /// The bits are the code's reflected Gray code, most significant bit first: neighbouring
    /// codes differ in exactly one bit, so a single mutation can always step to a grid neighbour.
    Gray,
}

impl Coding {
    /// The code of a parameter's bits read as an integer.
    pub(crate) fn code_of_bits(self, bits: u64) -> u64 {
        match self {
            Self::Binary => bits,
            Self::Gray => {
                // Prefix XOR from the top bit down: code bit i = XOR of Gray bits i and above.
                let mut code = bits;
                let mut shift = 1;
                while shift < 64 {
                    code ^= code >> shift;
                    shift *= 2;
                }
                code
            }
        }
    }

    /// The bits, read as an integer, that give `code`.
    pub(crate) fn bits_of_code(self, code: u64) -> u64 {
        match self {
            Self::Binary => code,
            Self::Gray => code ^ (code >> 1),
        }
    }
}

/// A validated configuration: the parameters and how to search them.
///
/// Build one with [`GaConfig::builder`]; every field is checked there, so a run cannot fail on
/// it.
#[derive(Debug, Clone, PartialEq)]
pub struct GaConfig {
    /// The parameters, in genome order.
    params: Vec<ParamSpec>,
    /// Bit offset of every parameter's code.
    offsets: Vec<usize>,
    /// Genome length in bits.
    genome_len: usize,
    /// Individuals per generation.
    population_size: usize,
    /// Bits to codes.
    coding: Coding,
    /// Parent selection.
    selection: Selection,
    /// Recombination.
    crossover: Crossover,
    /// Probability that a pair of parents is recombined.
    crossover_rate: f64,
    /// Probability that a child's bit is flipped.
    mutation_rate: f64,
    /// Fittest individuals copied unchanged into the next generation.
    elitism: usize,
    /// Stop once the best fitness reaches this.
    target_fitness: Option<f64>,
    /// Generations evaluated at most, the initial population included.
    max_generations: usize,
    /// Stop after this many generations without improvement of the best fitness.
    stall_generations: Option<usize>,
    /// Seed of the ChaCha8 generator.
    seed: u64,
}

impl GaConfig {
    /// A builder for the given parameters with the defaults: population 50, Gray coding, tournaments of 2,
    /// two-point crossover at rate 0.9, mutation rate 1 / genome length, elitism 1, at most 100
    /// generations, no target, no stall rule, seed 0.
    pub fn builder(params: Vec<ParamSpec>) -> GaConfigBuilder {
        GaConfigBuilder {
            params,
            population_size: 50,
            coding: Coding::Gray,
            selection: Selection::Tournament { size: 2 },
            crossover: Crossover::TwoPoint,
            crossover_rate: 0.9,
            mutation_rate: None,
            elitism: 1,
            target_fitness: None,
            max_generations: 100,
            stall_generations: None,
            seed: 0,
        }
    }

    /// The parameters, in genome order.
    pub fn params(&self) -> &[ParamSpec] {
        &self.params
    }

    /// The genome length: the sum of the parameters' bits.
    pub fn genome_len(&self) -> usize {
        self.genome_len
    }

    /// Individuals per generation.
    pub fn population_size(&self) -> usize {
        self.population_size
    }

    /// How bits give codes.
    pub fn coding(&self) -> Coding {
        self.coding
    }

    /// Parent selection.
    pub fn selection(&self) -> Selection {
        self.selection
    }

    /// Recombination.
    pub fn crossover(&self) -> Crossover {
        self.crossover
    }

    /// Probability that a pair of parents is recombined.
    pub fn crossover_rate(&self) -> f64 {
        self.crossover_rate
    }

    /// Probability that each bit of a child is flipped.
    pub fn mutation_rate(&self) -> f64 {
        self.mutation_rate
    }

    /// Fittest individuals copied unchanged into the next generation.
    pub fn elitism(&self) -> usize {
        self.elitism
    }

    /// The fitness at which a run stops, if any.
    pub fn target_fitness(&self) -> Option<f64> {
        self.target_fitness
    }

    /// The most generations a run evaluates, the initial population (generation 0) included.
    pub fn max_generations(&self) -> usize {
        self.max_generations
    }

    /// A run stops after this many generations in a row without a better best fitness, if set.
    pub fn stall_generations(&self) -> Option<usize> {
        self.stall_generations
    }

    /// The seed of the run's ChaCha8 generator.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The parameter values a genome codes.
    ///
    /// # Errors
    ///
    /// [`GaError::GenomeLength`] if the genome's length is not [`genome_len`](Self::genome_len).
    pub fn decode(&self, genome: &Genome) -> Result<Vec<f64>, GaError> {
        if genome.len() != self.genome_len {
            return Err(GaError::GenomeLength {
                expected: self.genome_len,
                got: genome.len(),
            });
        }
        Ok(self.decode_unchecked(genome))
    }

    /// [`decode`](Self::decode) for a genome of the right length.
    pub(crate) fn decode_unchecked(&self, genome: &Genome) -> Vec<f64> {
        self.params
            .iter()
            .zip(&self.offsets)
            .map(|(param, &offset)| {
                let bits = genome.read_bits(offset, param.bits());
                param.decode(self.coding.code_of_bits(bits))
            })
            .collect()
    }

    /// The genome of the grid point nearest to `values` (each value through
    /// [`ParamSpec::encode`]).
    ///
    /// # Errors
    ///
    /// [`GaError::ValueCount`] unless there is one value per parameter.
    pub fn encode(&self, values: &[f64]) -> Result<Genome, GaError> {
        if values.len() != self.params.len() {
            return Err(GaError::ValueCount {
                expected: self.params.len(),
                got: values.len(),
            });
        }
        let mut genome = Genome::zeros(self.genome_len);
        for ((param, &offset), &value) in self.params.iter().zip(&self.offsets).zip(values) {
            let bits = self.coding.bits_of_code(param.encode(value));
            genome.write_bits(offset, param.bits(), bits);
        }
        Ok(genome)
    }
}

/// Sets up a [`GaConfig`]; [`build`](Self::build) validates.
///
/// ```
/// use cloudfit_ga::{Crossover, GaConfig, ParamSpec, Selection};
///
/// let config = GaConfig::builder(vec![ParamSpec::new(0.0, 1.0, 8)?, ParamSpec::fixed(0.5)?])
///     .population_size(40)
///     .selection(Selection::Tournament { size: 3 })
///     .crossover(Crossover::Uniform)
///     .max_generations(60)
///     .seed(7)
///     .build()?;
/// assert_eq!(config.genome_len(), 8);
/// assert_eq!(config.mutation_rate(), 1.0 / 8.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[must_use]
pub struct GaConfigBuilder {
    /// See [`GaConfig`].
    params: Vec<ParamSpec>,
    /// See [`GaConfig`].
    population_size: usize,
    /// See [`GaConfig`].
    coding: Coding,
    /// See [`GaConfig`].
    selection: Selection,
    /// See [`GaConfig`].
    crossover: Crossover,
    /// See [`GaConfig`].
    crossover_rate: f64,
    /// `None`: 1 / genome length.
    mutation_rate: Option<f64>,
    /// See [`GaConfig`].
    elitism: usize,
    /// See [`GaConfig`].
    target_fitness: Option<f64>,
    /// See [`GaConfig`].
    max_generations: usize,
    /// See [`GaConfig`].
    stall_generations: Option<usize>,
    /// See [`GaConfig`].
    seed: u64,
}

impl GaConfigBuilder {
    /// Individuals per generation (at least 2).
    pub fn population_size(mut self, size: usize) -> Self {
        self.population_size = size;
        self
    }

    /// How a parameter's bits give its code (default [`Coding::Gray`]).
    pub fn coding(mut self, coding: Coding) -> Self {
        self.coding = coding;
        self
    }

    /// Parent selection.
    pub fn selection(mut self, selection: Selection) -> Self {
        self.selection = selection;
        self
    }

    /// Recombination.
    pub fn crossover(mut self, crossover: Crossover) -> Self {
        self.crossover = crossover;
        self
    }

    /// Probability in [0, 1] that a pair of parents is recombined (else they are copied).
    pub fn crossover_rate(mut self, rate: f64) -> Self {
        self.crossover_rate = rate;
        self
    }

    /// Probability in [0, 1] that each bit of a child is flipped (default 1 / genome length).
    pub fn mutation_rate(mut self, rate: f64) -> Self {
        self.mutation_rate = Some(rate);
        self
    }

    /// Fittest individuals copied unchanged into the next generation (below the population
    /// size; 0 for none).
    pub fn elitism(mut self, count: usize) -> Self {
        self.elitism = count;
        self
    }

    /// Stop as soon as the best fitness is at least `fitness`.
    pub fn target_fitness(mut self, fitness: f64) -> Self {
        self.target_fitness = Some(fitness);
        self
    }

    /// The most generations to evaluate, the initial population included (at least 1).
    pub fn max_generations(mut self, generations: usize) -> Self {
        self.max_generations = generations;
        self
    }

    /// Stop after `generations` (at least 1) generations in a row without a better best fitness.
    pub fn stall_generations(mut self, generations: usize) -> Self {
        self.stall_generations = Some(generations);
        self
    }

    /// The seed of the ChaCha8 generator: equal seeds give equal runs.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Checks everything and returns the configuration.
    ///
    /// # Errors
    ///
    /// [`GaError::PopulationSize`] below 2 individuals; [`GaError::TournamentSize`] for a
    /// tournament of 0 or more than the population; [`GaError::Rate`] for a rate outside [0, 1];
    /// [`GaError::Elitism`] for an elite not smaller than the population;
    /// [`GaError::MaxGenerations`] or [`GaError::StallGenerations`] for a limit of 0;
    /// [`GaError::TargetFitness`] for a NaN target.
    pub fn build(self) -> Result<GaConfig, GaError> {
        let population = self.population_size;
        if population < 2 {
            return Err(GaError::PopulationSize { size: population });
        }
        if let Selection::Tournament { size } = self.selection
            && !(1..=population).contains(&size)
        {
            return Err(GaError::TournamentSize { size, population });
        }
        let mut offsets = Vec::with_capacity(self.params.len());
        let mut genome_len = 0;
        for param in &self.params {
            offsets.push(genome_len);
            genome_len += param.bits() as usize;
        }
        let default_mutation = if genome_len == 0 {
            0.0
        } else {
            1.0 / genome_len as f64
        };
        let mutation_rate = self.mutation_rate.unwrap_or(default_mutation);
        check_rate("crossover rate", self.crossover_rate)?;
        check_rate("mutation rate", mutation_rate)?;
        if self.elitism >= population {
            return Err(GaError::Elitism {
                elitism: self.elitism,
                population,
            });
        }
        if self.max_generations == 0 {
            return Err(GaError::MaxGenerations);
        }
        if self.stall_generations == Some(0) {
            return Err(GaError::StallGenerations);
        }
        if self.target_fitness.is_some_and(f64::is_nan) {
            return Err(GaError::TargetFitness);
        }
        Ok(GaConfig {
            params: self.params,
            offsets,
            genome_len,
            population_size: population,
            coding: self.coding,
            selection: self.selection,
            crossover: self.crossover,
            crossover_rate: self.crossover_rate,
            mutation_rate,
            elitism: self.elitism,
            target_fitness: self.target_fitness,
            max_generations: self.max_generations,
            stall_generations: self.stall_generations,
            seed: self.seed,
        })
    }
}

/// A probability in [0, 1].
fn check_rate(name: &'static str, value: f64) -> Result<(), GaError> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(GaError::Rate { name, value })
    }
}
