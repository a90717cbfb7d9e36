//! A generic binary-coded genetic algorithm (Goldberg style) that maximises a fitness function
//! of a few bounded real parameters.
//!
//! The primary things provided by this crate are [`run`] (the fitness evaluated in parallel with
//! rayon) and [`run_batch`] (the caller evaluates a whole generation at once), configured by a
//! validated [`GaConfig`]. Each parameter is quantised on a grid of `2^bits` values over its range
//! ([`ParamSpec`]; a parameter with `min == max` is fixed and costs no bits); a [`Genome`] is the
//! parameters' codes side by side, in reflected Gray code by default ([`Coding`]) so that every
//! grid neighbour is one bit flip away. A run draws a random population, then repeats: evaluate,
//! report, select parents (tournament or roulette), recombine (one-point, two-point, uniform),
//! flip bits, keep the elite; until the target fitness, a stall, the generation limit or the
//! callback stops it.
//!
//! Conventions: fitness is maximised, and a NaN fitness counts as `-inf`. The fitness function
//! must be deterministic: a genome met before in the same run is not evaluated again (a cache by
//! genome bits that keeps every genome of the run, at most population x generations entries;
//! [`GenerationStats`] counts evaluations and cache hits). All randomness comes
//! from one ChaCha8 generator seeded with [`GaConfig::seed`] and is drawn on the calling thread
//! in a fixed order, so a run's result depends only on the configuration and the fitness, never
//! on the number of threads. Generation 0 is the initial population.
//!
//! It is not a continuous optimiser (no gradients, no step-size adaptation: refine its answer
//! with a local search), nor a multi-objective or constrained one, and it knows nothing of what
//! the parameters mean.
//!
//! ```
//! use cloudfit_ga::{Control, GaConfig, ParamSpec, Selection, StopReason, run};
//!
//! // Three parameters on 8-bit grids; the optimum (0.2, 0.8, fixed 0.5) is a grid point.
//! let params = vec![
//!     ParamSpec::new(0.0, 1.0, 8)?,
//!     ParamSpec::new(0.0, 1.0, 8)?,
//!     ParamSpec::fixed(0.5)?,
//! ];
//! let config = GaConfig::builder(params)
//!     .population_size(40)
//!     .selection(Selection::Tournament { size: 3 })
//!     .target_fitness(0.0)
//!     .max_generations(200)
//!     .seed(42)
//!     .build()?;
//! let fitness = |v: &[f64]| -((v[0] - 0.2).powi(2) + (v[1] - 0.8).powi(2));
//! let mut best_so_far = Vec::new();
//! let result = run(&config, fitness, |report| {
//!     best_so_far.push(report.stats.best_fitness);
//!     Control::Continue
//! });
//! assert_eq!(result.stop_reason, StopReason::TargetReached);
//! assert_eq!(result.best_values, [0.2, 0.8, 0.5]);
//! assert_eq!(best_so_far.len(), result.generations);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod config;
mod engine;
mod error;
mod genome;
mod spec;

pub use config::{Coding, Crossover, GaConfig, GaConfigBuilder, Selection};
pub use engine::{
    Control, GaResult, GenerationReport, GenerationStats, StopReason, run, run_batch,
};
pub use error::GaError;
pub use genome::Genome;
pub use spec::ParamSpec;
