//! The estimation of paper section 5: a genetic search over extinction, albedo and ambient, the
//! air search per channel for every individual, and a local refinement below the genes' grid.

use std::time::Instant;

use cloudfit_integrator::Params;
use serde::Serialize;

use crate::pixel_rays::{PixelEvaluator, PixelSamples};
use crate::{AirSearch, EstimateError, Evaluation, Metric, Objective};

mod config;
mod genetic;
mod pixels;
mod polish;
mod refine;
mod target;
mod terms;

pub use config::{PhotoFacts, Range, RangeOverrides, Ranges, SearchConfig, Tuning};
pub use target::PhotoTarget;

use terms::{PanelCache, TermCache};

pub(crate) use pixels::fit_ranges;
pub use pixels::search_pixels;

/// How the render is compared with the photo.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Comparison {
    /// Pixel by pixel when the photo shows the volume's own cloud through the scene's camera
    /// (at least [`PIXEL_MATCH_OVERLAP`] of the photo's cloud mask lies within a few pixels of
    /// the render's cloud, and of the render's within as few of the mask), by histograms
    /// otherwise. The sun's direction, when estimated, is always found pixel by pixel.
    Auto,
    /// Pixel by pixel (least squares, see [`crate::estimate_sun`]): right for a photo of the volume's own
    /// cloud, such as a synthetic one, whose every pixel the render should reproduce.
    Pixels,
    /// By histograms (the paper's way): the only comparison for a photo of other clouds,
    /// whose colours, not their places, are to be matched.
    Histograms,
}

/// Least fraction of the photo's cloud mask that lies within a few pixels of the render's cloud
/// pixels, and of the render's that lies as near the mask, at which the photo counts as showing
/// the volume's own cloud: [`Comparison::Auto`] then compares pixel by pixel, and a histogram
/// comparison compares the same pixels of both ([`PhotoTarget::SamePixels`]). Measured with a
/// tolerance, so that a mask drawn by hand or found in the photo, whose edge lies a pixel or two
/// from the render's, counts.
pub const PIXEL_MATCH_OVERLAP: f64 = 0.8;

/// Which phase of an estimate a history entry or a progress report belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Phase {
    /// The sun-direction search ([`crate::estimate_sun`]).
    #[serde(rename = "sun")]
    Sun,
    /// The pixel fit ([`search_pixels`]).
    #[serde(rename = "pixel fit")]
    PixelFit,
    /// The genetic search of the histogram comparison.
    #[serde(rename = "ga")]
    Genetic,
    /// The refinement of the histogram comparison.
    #[serde(rename = "refine")]
    Refinement,
    /// The polish on eq. 5 after the refinement.
    #[serde(rename = "polish")]
    Polish,
}

impl Phase {
    /// The phase's short name, as `report.json` writes it.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Sun => "sun",
            Phase::PixelFit => "pixel fit",
            Phase::Genetic => "ga",
            Phase::Refinement => "refine",
            Phase::Polish => "polish",
        }
    }
}

/// One line of the search's history.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct HistoryEntry {
    /// Seconds since the search began.
    pub seconds: f64,
    /// Generation number; refinement steps continue the count.
    pub generation: usize,
    /// Eq. 5 at the best parameters so far (NaN in the sun search, which fits pixels of other
    /// samples at every direction).
    pub best: f64,
    /// Mean similarity of the generation, when the genetic search scores by eq. 5 (else NaN).
    pub mean: f64,
    /// The phase's own measure of its best so far: [`emd_similarity`] in the refinement,
    /// `1 / (1 + 255 RMS)` of the residuals in the pixel fit and the sun search, NaN in the
    /// genetic search and the polish, which score by eq. 5.
    pub own: f64,
    /// The phase.
    pub phase: Phase,
}

/// What the search found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SearchResult {
    /// The best parameters.
    pub params: Params,
    /// Their similarity over all compared pixels.
    pub similarity: f64,
    /// Each channel's similarity.
    pub channel_similarity: [f64; 3],
    /// The history, one entry a generation or refinement step.
    pub history: Vec<HistoryEntry>,
    /// Generations run.
    pub generations: usize,
    /// Why the genetic search stopped.
    pub stop_reason: String,
    /// Parameter sets evaluated.
    pub evaluations: usize,
    /// Distinct extinctions whose cloud terms were computed.
    pub distinct_extinctions: usize,
    /// Seconds in the genetic search.
    pub ga_seconds: f64,
    /// Seconds in the refinement.
    pub refine_seconds: f64,
}

/// Where the search is, for progress display.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// The phase.
    pub phase: Phase,
    /// Step within the phase.
    pub step: usize,
    /// Most steps of the phase.
    pub total: usize,
    /// Best similarity so far.
    pub best: f64,
}

/// Extinction, albedo and ambient: what the genetic search and the refinement move (the air
/// extinction is searched inside every evaluation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Genes {
    /// kappa.
    pub extinction: f64,
    /// beta.
    pub albedo: f64,
    /// I_m.
    pub ambient: f64,
}

impl Genes {
    /// From `[extinction, albedo, ambient]`.
    pub(crate) fn from_array(values: [f64; 3]) -> Self {
        let [extinction, albedo, ambient] = values;
        Self {
            extinction,
            albedo,
            ambient,
        }
    }

    /// As `[extinction, albedo, ambient]`, the order of the genome and of the simplex axes.
    pub(crate) fn to_array(self) -> [f64; 3] {
        [self.extinction, self.albedo, self.ambient]
    }
}

/// What every phase of the histogram search reads: the render's compared pixels, the photo's
/// histograms, the light and the settings.
pub(crate) struct Problem<'a> {
    /// The view samples of the render's compared pixels.
    pub samples: &'a PixelSamples,
    /// The sky behind each of them.
    pub sky_per_cloud_pixel: &'a [[f32; 3]],
    /// The photo's side of the comparison.
    pub photo: &'a PhotoTarget,
    /// Sun radiance I_l.
    pub sun_color: [f64; 3],
    /// Camera-to-cloud distance d_c.
    pub air_distance: f64,
    /// What the photo makes of the settings.
    pub facts: PhotoFacts,
    /// The settings.
    pub config: &'a SearchConfig,
    /// When the search began.
    pub start: Instant,
}

impl Problem<'_> {
    /// The ranges of extinction, albedo and ambient.
    fn ranges(&self) -> [Range; 3] {
        [
            self.config.ranges.extinction,
            self.config.ranges.albedo,
            self.config.ranges.ambient,
        ]
    }

    /// One step of the genes' grid, as a fraction of a range.
    fn grid_step(&self) -> f64 {
        1.0 / ((1u64 << self.config.tuning.bits) - 1) as f64
    }

    /// How many times each start is refined: twice when the compared pixels are chosen by
    /// visibility at the current estimate (chosen, refined, chosen again), else once.
    fn rounds(&self) -> usize {
        if self.facts.visibility_threshold.is_some() {
            2
        } else {
            1
        }
    }
}

/// The skies behind `pixels` (indices into the cloud pixels; all of them when `None`), per
/// channel.
fn sky_of(sky_per_cloud_pixel: &[[f32; 3]], pixels: Option<&[u32]>) -> [Vec<f32>; 3] {
    [0, 1, 2].map(|c| match pixels {
        Some(p) => p
            .iter()
            .map(|&i| sky_per_cloud_pixel[i as usize][c])
            .collect(),
        None => sky_per_cloud_pixel.iter().map(|s| s[c]).collect(),
    })
}

/// The objective over `pixels` (indices into the samples' cloud pixels; all when `None`).
fn objective_for(
    problem: &Problem<'_>,
    pixels: Option<&[u32]>,
    air: AirSearch,
    metric: Metric,
) -> Objective {
    Objective {
        target: problem.photo.over(pixels),
        sky: sky_of(problem.sky_per_cloud_pixel, pixels),
        sun_color: problem.sun_color,
        air_distance: problem.air_distance,
        air,
        metric,
    }
}

/// At most `max` of `candidates` (indices into the compared pixels; every one of the `n` when
/// `None`), stratified as [`stratified_subset`] picks them; `None` when all `n` are kept.
fn stratified_pixels(candidates: Option<&[u32]>, n: usize, max: usize) -> Option<Vec<u32>> {
    match candidates {
        Some(c) => Some(match stratified_subset(c.len(), max) {
            Some(picked) => picked.iter().map(|&i| c[i as usize]).collect(),
            None => c.to_vec(),
        }),
        None => stratified_subset(n, max),
    }
}

/// A stratified subset of at most `max` of `n` cloud pixels: every k-th, so that the subset
/// covers the image evenly (`None` when all are kept).
pub(crate) fn stratified_subset(n: usize, max: usize) -> Option<Vec<u32>> {
    if max == 0 || n <= max {
        return None;
    }
    Some(
        (0..max)
            .map(|i| ((i as u128 * n as u128) / max as u128) as u32)
            .collect(),
    )
}

/// What a search compares: the render's compared pixels and the sky behind each, the photo's
/// side, the light, and what the photo makes of the settings.
#[derive(Clone, Copy, Debug)]
pub struct Compared<'a> {
    /// The compared pixels' rays (for [`PhotoTarget::SamePixels`], the photo's pixels, in the
    /// order of its codes).
    pub samples: &'a PixelSamples,
    /// The sky behind each compared pixel.
    pub sky: &'a [[f32; 3]],
    /// The photo's side.
    pub photo: &'a PhotoTarget,
    /// Sun radiance I_l.
    pub sun_color: [f64; 3],
    /// Camera-to-cloud distance d_c.
    pub air_distance: f64,
    /// What the photo makes of the settings.
    pub facts: PhotoFacts,
}

/// Runs the estimation on precomputed view samples against the photo's histograms: the genetic
/// phase, then (with [`Tuning::refine`]) the refinement from its best distinct individuals and
/// the polish on eq. 5.
///
/// # Errors
/// [`EstimateError::Search`] for an unusable configuration, [`EstimateError::Input`] when no
/// pixel of the render sees the cloud.
pub fn search(
    compared: &Compared<'_>,
    config: &SearchConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<SearchResult, EstimateError> {
    let samples = compared.samples;
    if samples.is_empty() {
        return Err(EstimateError::Input(
            "no pixel of the camera sees the cloud: check the camera and the volume's placement"
                .into(),
        ));
    }
    let problem = Problem {
        samples,
        sky_per_cloud_pixel: compared.sky,
        photo: compared.photo,
        sun_color: compared.sun_color,
        air_distance: compared.air_distance,
        facts: compared.facts,
        config,
        start: Instant::now(),
    };
    let mut history = Vec::new();
    let mut genetic = genetic::run(&problem, &mut history, progress)?;

    // The GA's best on every pixel (with the refinement's air search when refining).
    let paper_objective = objective_for(&problem, None, config.air_search(), Metric::Similarity);
    let mut full_cache = TermCache::new(PixelEvaluator::new(samples, config.tuning.evaluator));
    let mut evaluate_full = |g: Genes| -> Evaluation {
        let terms = full_cache.get(g.extinction);
        paper_objective.evaluate(&terms, g.albedo, g.ambient)
    };
    let mut genes = genetic.best;
    let mut best = evaluate_full(genes);
    let mut evaluations = genetic.evaluations + 1;
    let mut refined_extinctions = 0;
    if config.tuning.refine {
        let starts: Vec<refine::Refined> =
            refine::choose_starts(&problem, genetic.best, &mut genetic.evaluated)
                .into_iter()
                .map(|genes| refine::Refined {
                    genes,
                    air_extinction: evaluate_full(genes).air_extinction,
                    evaluations: 0,
                    distance: f64::INFINITY,
                })
                .collect();
        let fallback = refine::Refined {
            genes,
            air_extinction: best.air_extinction,
            evaluations: 0,
            distance: f64::INFINITY,
        };
        let finished = refine_and_polish(
            &problem,
            &paper_objective,
            starts,
            fallback,
            &mut full_cache,
            genetic.generations,
            &mut history,
            progress,
        );
        (genes, best) = (finished.genes, finished.evaluation);
        evaluations += finished.evaluations;
        refined_extinctions = full_cache.len();
    } else {
        refined_extinctions += full_cache.len();
    }
    let total_seconds = problem.start.elapsed().as_secs_f64();
    Ok(SearchResult {
        params: Params {
            extinction: genes.extinction,
            albedo: genes.albedo,
            ambient: genes.ambient,
            air_extinction: best.air_extinction,
        },
        similarity: best.similarity,
        channel_similarity: best.channel_similarity,
        history,
        generations: genetic.generations,
        stop_reason: genetic.stop_reason,
        evaluations,
        distinct_extinctions: genetic.distinct_extinctions + refined_extinctions,
        ga_seconds: genetic.seconds,
        refine_seconds: total_seconds - genetic.seconds,
    })
}

/// What the refinement and the polish end at.
struct Finished {
    genes: Genes,
    evaluation: Evaluation,
    evaluations: usize,
}

/// The refinement from `starts` (or `fallback` when none converges), eq. 5 at its end with its
/// own air extinctions, then the polish on eq. 5 where it is switched on and does better.
#[allow(clippy::too_many_arguments)]
fn refine_and_polish(
    problem: &Problem<'_>,
    paper_objective: &Objective,
    starts: Vec<refine::Refined>,
    fallback: refine::Refined,
    full_cache: &mut TermCache<'_>,
    generations: usize,
    history: &mut Vec<HistoryEntry>,
    progress: &mut dyn FnMut(&Progress),
) -> Finished {
    let config = problem.config;
    let full_panels = PanelCache::new(config.tuning.evaluator.interpolate_extinction);
    let outcome = refine::run(
        problem,
        starts,
        full_cache,
        &full_panels,
        generations,
        history,
        progress,
    );
    let refined = outcome.winner.unwrap_or(fallback);
    let mut evaluations = outcome.evaluations;
    let mut genes = refined.genes;
    // Eq. 5 at the refined parameters, with the refined air extinctions.
    let terms = full_cache.get(genes.extinction);
    let channel_similarity = [0, 1, 2].map(|c| {
        paper_objective.channel_similarity_at(
            &terms,
            genes.albedo,
            genes.ambient,
            c,
            refined.air_extinction[c],
        )
    });
    let mut best = Evaluation {
        similarity: channel_similarity.iter().sum::<f64>() / 3.0,
        channel_similarity,
        air_extinction: refined.air_extinction,
    };
    if config.tuning.polish_evaluations > 0 {
        let steps = generations + outcome.evaluations;
        let polished = polish::run(
            problem,
            &refined,
            full_cache,
            &full_panels,
            steps,
            history,
            progress,
        );
        evaluations += polished.evaluations;
        if polished.evaluation.similarity > best.similarity {
            genes = polished.genes;
            best = polished.evaluation;
        }
    }
    Finished {
        genes,
        evaluation: best,
        evaluations,
    }
}

/// The refinement's distance (the earth mover's distance summed over the channels, in code
/// values) as a similarity in (0, 1]: `1 / (1 + mean EMD per channel)`, 1 for identical
/// histograms.
pub fn emd_similarity(distance: f64) -> f64 {
    1.0 / (1.0 + distance / 3.0)
}
