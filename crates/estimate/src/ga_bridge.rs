//! The genetic search over (extinction, albedo, ambient), through `cloudfit-ga`.

use cloudfit_ga::{Coding, Control, GaConfig, ParamSpec, StopReason, run_batch};

use crate::{EstimateError, Range};

/// The genetic algorithm's settings, as the estimation sets them.
pub(crate) struct GaSettings {
    pub ranges: [Range; 3],
    pub bits: u32,
    pub population: usize,
    pub generations: usize,
    pub stall_generations: usize,
    pub target_fitness: f64,
    pub seed: u64,
    /// Plain binary (the paper) or Gray coding of the genes.
    pub gray: bool,
}

/// What the genetic search reports back.
pub(crate) struct GaOutcome {
    pub generations: usize,
    pub stop_reason: String,
}

/// Runs the search: `evaluate` scores a batch of (extinction, albedo, ambient) triples,
/// `on_generation(generation, best, mean)` follows it.
pub(crate) fn run(
    settings: &GaSettings,
    evaluate: &mut dyn FnMut(&[[f64; 3]]) -> Vec<f64>,
    on_generation: &mut dyn FnMut(usize, f64, f64),
) -> Result<GaOutcome, EstimateError> {
    let search_error = |e: cloudfit_ga::GaError| EstimateError::Search(e.to_string());
    let spec = |r: Range| {
        if r.min == r.max {
            ParamSpec::fixed(r.min)
        } else {
            ParamSpec::new(r.min, r.max, settings.bits)
        }
        .map_err(search_error)
    };
    let params = vec![
        spec(settings.ranges[0])?,
        spec(settings.ranges[1])?,
        spec(settings.ranges[2])?,
    ];
    let config = GaConfig::builder(params)
        .population_size(settings.population)
        .max_generations(settings.generations)
        .stall_generations(settings.stall_generations)
        .target_fitness(settings.target_fitness)
        .coding(if settings.gray {
            Coding::Gray
        } else {
            Coding::Binary
        })
        .seed(settings.seed)
        .build()
        .map_err(search_error)?;
    let result = run_batch(
        &config,
        |batch: &[Vec<f64>]| {
            let triples: Vec<[f64; 3]> = batch.iter().map(|v| [v[0], v[1], v[2]]).collect();
            evaluate(&triples)
        },
        |report| {
            let stats = &report.stats;
            on_generation(stats.generation, stats.best_fitness, stats.mean_fitness);
            Control::Continue
        },
    )
    .map_err(search_error)?;
    Ok(GaOutcome {
        generations: result.generations,
        stop_reason: match result.stop_reason {
            StopReason::TargetReached => "target similarity reached",
            StopReason::Stopped => "stopped",
            StopReason::Stalled => "no improvement for the stall generations",
            StopReason::MaxGenerations => "maximum generations",
            _ => "other",
        }
        .to_string(),
    })
}
