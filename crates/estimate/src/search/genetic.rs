//! The genetic phase of the histogram search (paper section 5): a binary-coded genetic algorithm
//! over extinction, albedo and ambient, each individual's air extinction searched per channel.

use std::sync::Arc;

use cloudfit_integrator::CloudTerms;
use cloudfit_lightpath::ViewSamples;
use rayon::prelude::*;

use super::terms::TermCache;
use super::{Genes, HistoryEntry, Phase, Problem, Progress, objective_for, stratified_pixels};
use crate::pixel_rays::PixelEvaluator;
use crate::{EstimateError, Evaluation, Metric};

/// What the genetic phase found.
pub(super) struct GeneticOutcome {
    /// The best individual.
    pub best: Genes,
    /// Every individual evaluated and its score, in the order they were evaluated.
    pub evaluated: Vec<(Genes, f64)>,
    /// Generations run.
    pub generations: usize,
    /// Why the genetic algorithm stopped.
    pub stop_reason: String,
    /// Individuals evaluated.
    pub evaluations: usize,
    /// Distinct extinctions whose cloud terms were computed.
    pub distinct_extinctions: usize,
    /// Seconds since the search began, at the phase's end.
    pub seconds: f64,
}

/// The best individual so far: its genes, its evaluation by the search's metric, and its
/// similarity by eq. 5 (for the history).
struct BestSeen {
    genes: Genes,
    evaluation: Evaluation,
    paper_similarity: f64,
}

/// With an automatic mask, the render's densest pixels, as many as the photo's mask holds: the
/// faint rims that the photo's mask cannot see are left out (`None`: every cloud pixel).
fn densest_candidates(problem: &Problem<'_>) -> Option<Vec<u32>> {
    let n_cloud = problem.samples.len();
    match (
        problem.facts.visibility_threshold,
        problem.facts.photo_cloud_pixels,
    ) {
        (Some(_), Some(count)) if count < n_cloud => {
            let depths = problem.samples.view_depths();
            let mut order: Vec<u32> = (0..n_cloud as u32).collect();
            order.sort_by(|&a, &b| depths[b as usize].total_cmp(&depths[a as usize]));
            order.truncate(count.max(1));
            order.sort_unstable();
            Some(order)
        }
        _ => None,
    }
}

/// The compared pixels the genetic search scores (indices into the samples' pixels): the
/// densest candidates where the paper's rule asks for them, a stratified subset of at most
/// [`crate::Tuning::ga_pixels`], or all (`None`).
fn ga_pixels(problem: &Problem<'_>) -> Option<Vec<u32>> {
    let candidates = densest_candidates(problem);
    stratified_pixels(
        candidates.as_deref(),
        problem.samples.len(),
        problem.config.tuning.ga_pixels,
    )
}

/// The rays the genetic search sums, when not all of `subset`'s: before a refinement it only
/// has to find the right basin, so it may take one ray a pixel (the middle sub-pixel ray) and
/// merge runs of samples, as if marched at a coarser step. Returns those samples (`None`: the
/// problem's own) and the rays a pixel they hold.
fn ga_rays(problem: &Problem<'_>, subset: Option<&[u32]>) -> (Option<ViewSamples>, usize) {
    let config = problem.config;
    let samples = problem.samples;
    let merge = if config.tuning.refine {
        config.tuning.ga_sample_merge
    } else {
        1
    };
    let centre_only = config.tuning.refine && samples.rays_per_pixel > 1;
    let rays = if centre_only {
        let all: Vec<u32> = (0..samples.len() as u32).collect();
        Some(samples.middle_ray_indices(subset.unwrap_or(&all)))
    } else {
        subset.map(|s| samples.ray_indices(s))
    };
    let rays_per_pixel = if centre_only {
        1
    } else {
        samples.rays_per_pixel
    };
    let merged =
        (merge > 1 || centre_only).then(|| samples.rays.merged(rays.as_deref(), merge.max(1)));
    (merged, rays_per_pixel)
}

/// The genetic search's cloud terms: over the merged rays when there are any, else over the
/// subset of pixels or every pixel; by term panels when the refinement follows and
/// interpolates extinction.
fn ga_cache<'a>(
    problem: &Problem<'a>,
    subset: Option<&'a [u32]>,
    merged_samples: Option<&'a ViewSamples>,
    rays_per_pixel: usize,
) -> TermCache<'a> {
    let config = problem.config;
    let evaluator = match (merged_samples, subset) {
        (Some(merged), _) => {
            PixelEvaluator::of_rays(merged, rays_per_pixel, config.tuning.evaluator)
        }
        (None, Some(s)) => PixelEvaluator::with_subset(problem.samples, s, config.tuning.evaluator),
        (None, None) => PixelEvaluator::new(problem.samples, config.tuning.evaluator),
    };
    if config.tuning.refine
        && config.tuning.ga_term_panels
        && config.tuning.evaluator.interpolate_extinction
    {
        TermCache::with_panels(evaluator)
    } else {
        TermCache::new(evaluator)
    }
}

/// Runs the genetic phase, each generation into `history` and `progress`.
pub(super) fn run(
    problem: &Problem<'_>,
    history: &mut Vec<HistoryEntry>,
    progress: &mut dyn FnMut(&Progress),
) -> Result<GeneticOutcome, EstimateError> {
    let config = problem.config;
    let subset = ga_pixels(problem);
    let objective = |metric| objective_for(problem, subset.as_deref(), config.air_search(), metric);
    let ga_objective = objective(config.tuning.ga_metric);
    // Eq. 5 of the best individual, for the history, when the search scores by another metric.
    let ga_paper_objective = objective(Metric::Similarity);
    let (merged_samples, rays_per_pixel) = ga_rays(problem, subset.as_deref());
    let mut cache = ga_cache(
        problem,
        subset.as_deref(),
        merged_samples.as_ref(),
        rays_per_pixel,
    );
    let settings = ga_settings(config);
    let scoreboard = std::cell::RefCell::new(Scoreboard::default());
    let ga = crate::ga_bridge::run(
        &settings,
        &mut |batch: &[[f64; 3]]| {
            // Cloud terms once per distinct extinction, then the individuals in parallel.
            let terms: Vec<Arc<CloudTerms>> = batch.iter().map(|g| cache.get(g[0])).collect();
            let results: Vec<Evaluation> = batch
                .par_iter()
                .zip(terms.par_iter())
                .map(|(genes, terms)| ga_objective.evaluate(terms, genes[1], genes[2]))
                .collect();
            scoreboard
                .borrow_mut()
                .record(batch, &results, &terms, |genes, terms| {
                    if config.tuning.ga_metric == Metric::Similarity {
                        None
                    } else {
                        Some(
                            ga_paper_objective
                                .evaluate(terms, genes.albedo, genes.ambient)
                                .similarity,
                        )
                    }
                });
            results.iter().map(|e| e.similarity).collect()
        },
        &mut |generation, best, mean| {
            // The history holds eq. 5 similarities; the population mean only when the search
            // scores by eq. 5 itself.
            let paper_best = scoreboard
                .borrow()
                .best
                .as_ref()
                .map_or(best, |b| b.paper_similarity);
            let paper_mean = if config.tuning.ga_metric == Metric::Similarity {
                mean
            } else {
                f64::NAN
            };
            history.push(HistoryEntry {
                seconds: problem.start.elapsed().as_secs_f64(),
                generation,
                best: paper_best,
                mean: paper_mean,
                own: f64::NAN,
                phase: Phase::Genetic,
            });
            progress(&Progress {
                phase: Phase::Genetic,
                step: generation + 1,
                total: config.generations,
                best,
            });
        },
    )?;
    let Scoreboard {
        best,
        evaluated,
        evaluations,
    } = scoreboard.into_inner();
    let Some(best) = best else {
        return Err(EstimateError::Search(
            "the genetic search evaluated nothing".into(),
        ));
    };
    Ok(GeneticOutcome {
        best: best.genes,
        evaluated,
        generations: ga.generations,
        stop_reason: ga.stop_reason,
        evaluations,
        distinct_extinctions: cache.len(),
        seconds: problem.start.elapsed().as_secs_f64(),
    })
}

/// The genetic algorithm's settings under `config`.
fn ga_settings(config: &crate::SearchConfig) -> crate::ga_bridge::GaSettings {
    crate::ga_bridge::GaSettings {
        ranges: [
            config.ranges.extinction,
            config.ranges.albedo,
            config.ranges.ambient,
        ],
        bits: config.tuning.bits,
        population: config.population,
        generations: config.generations,
        stall_generations: config.tuning.stall_generations,
        target_fitness: config.tuning.target_similarity,
        seed: config.seed,
        gray: !config.tuning.paper_coding,
    }
}

/// Every individual's score and the best so far.
#[derive(Default)]
struct Scoreboard {
    best: Option<BestSeen>,
    evaluated: Vec<(Genes, f64)>,
    evaluations: usize,
}

impl Scoreboard {
    /// Records a batch's `results`; `paper_similarity` gives eq. 5 of a new best individual
    /// when the search scores by another metric (`None`: its score is eq. 5).
    fn record(
        &mut self,
        batch: &[[f64; 3]],
        results: &[Evaluation],
        terms: &[Arc<CloudTerms>],
        paper_similarity: impl Fn(Genes, &CloudTerms) -> Option<f64>,
    ) {
        self.evaluations += batch.len();
        for ((genes, evaluation), terms) in batch.iter().zip(results).zip(terms) {
            let genes = Genes::from_array(*genes);
            self.evaluated.push((genes, evaluation.similarity));
            if self
                .best
                .as_ref()
                .is_none_or(|b| evaluation.similarity > b.evaluation.similarity)
            {
                self.best = Some(BestSeen {
                    genes,
                    evaluation: *evaluation,
                    paper_similarity: paper_similarity(genes, terms)
                        .unwrap_or(evaluation.similarity),
                });
            }
        }
    }
}
