//! The crate's error type.

/// What can be wrong with a configuration, a genome or a batch evaluator's answer.
///
/// Every variant carries the offending value; a validated [`GaConfig`](crate::GaConfig) cannot make
/// a run fail.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GaError {
    /// A parameter range that is not finite (bounds or width) or has `min > max`.
    #[error("parameter range [{min}, {max}] must be finite with min <= max")]
    ParamRange {
        /// The lower bound given.
        min: f64,
        /// The upper bound given.
        max: f64,
    },
    /// A bit count outside 1..=32 for a parameter with `min < max`.
    #[error("a parameter needs 1 to {max} bits, got {bits}", max = crate::ParamSpec::MAX_BITS)]
    ParamBits {
        /// The bit count given.
        bits: u32,
    },
    /// A population of fewer than 2 individuals.
    #[error("the population needs at least 2 individuals, got {size}")]
    PopulationSize {
        /// The population size given.
        size: usize,
    },
    /// A tournament of 0 individuals or more than the population.
    #[error("a tournament needs 1 to {population} individuals (the population), got {size}")]
    TournamentSize {
        /// The tournament size given.
        size: usize,
        /// The population size.
        population: usize,
    },
    /// A probability outside [0, 1] (or NaN).
    #[error("the {name} must be a probability in [0, 1], got {value}")]
    Rate {
        /// Which rate: "crossover rate" or "mutation rate".
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// An elite as large as the population (nothing would ever change).
    #[error("elitism keeps {elitism} individuals but the population has only {population}")]
    Elitism {
        /// The elite size given.
        elitism: usize,
        /// The population size.
        population: usize,
    },
    /// A limit of 0 generations.
    #[error("max_generations must be at least 1")]
    MaxGenerations,
    /// A stall limit of 0 generations.
    #[error("stall_generations must be at least 1")]
    StallGenerations,
    /// A NaN target fitness.
    #[error("the target fitness must not be NaN")]
    TargetFitness,
    /// A genome whose length is not the configuration's genome length.
    #[error("the genome has {got} bits but the configuration's genomes have {expected}")]
    GenomeLength {
        /// The configuration's genome length.
        expected: usize,
        /// The genome's length.
        got: usize,
    },
    /// A value list whose length is not the number of parameters.
    #[error("{got} values given for {expected} parameters")]
    ValueCount {
        /// The number of parameters.
        expected: usize,
        /// The number of values given.
        got: usize,
    },
    /// A batch evaluator that returned the wrong number of fitness values.
    #[error("the batch evaluator returned {got} fitness values for {expected} individuals")]
    BatchLength {
        /// Individuals in the batch.
        expected: usize,
        /// Fitness values returned.
        got: usize,
    },
}
