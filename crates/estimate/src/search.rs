//! The estimation of paper section 5: a genetic search over extinction, albedo and ambient, the
//! air search per channel for every individual, and a local refinement below the genes' grid.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

use cloudfit_histogram::ChannelHistogram;
use cloudfit_integrator::{
    CloudTerms, Evaluator, EvaluatorConfig, PANEL_NODES, PANEL_RATIO, Params, TermPanel,
};
use cloudfit_lightpath::ViewSamples;
use rayon::prelude::*;
use serde::Serialize;

use crate::{AirSearch, EstimateError, Evaluation, Metric, Objective};

/// A closed interval a parameter is searched in.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Range {
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Range {
    /// The interval `[min, max]`.
    pub const fn new(min: f64, max: f64) -> Self {
        Self { min, max }
    }

    fn clamp(&self, v: f64) -> f64 {
        v.clamp(self.min, self.max)
    }

    pub(crate) fn width(&self) -> f64 {
        self.max - self.min
    }
}

/// Settings of the estimation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SearchConfig {
    /// Range of the extinction kappa (the paper: 0..1).
    pub extinction: Range,
    /// Range of the albedo beta (the paper: 0..1).
    pub albedo: Range,
    /// Range of the ambient term I_m (the paper: 0..1).
    pub ambient: Range,
    /// Bits per parameter in the genome (the paper: 8).
    pub bits: u32,
    /// Individuals per generation.
    pub population: usize,
    /// Most generations.
    pub generations: usize,
    /// Stop when the best individual has not improved for this many generations.
    pub stall_generations: usize,
    /// Stop when the best similarity reaches this.
    pub target_similarity: f64,
    /// Seed of every random choice.
    pub seed: u64,
    /// What the genetic search maximises: eq. 5 (the paper), or minus the earth mover's distance,
    /// which keeps pointing toward the photo where eq. 5 is flat (far from it, histograms that do
    /// not overlap all score the same).
    pub ga_metric: Metric,
    /// Refinements started from this many distinct good individuals of the genetic search; the
    /// best is kept.
    pub refine_starts: usize,
    /// The air search for the individuals of the genetic search.
    pub air: AirSearch,
    /// At most this many cloud pixels (a stratified subset) are compared during the genetic
    /// search; 0 compares all. The default, 4 000, gave the same worst error as 12 000 on
    /// `cargo xtask validate --only mask --compare histograms` (0.031 % against 0.028 %) and the
    /// same failing seeds in the histogram modes with the sky or the mask found from the photo,
    /// for a genetic search 0.6 s shorter at paper scale.
    pub ga_pixels: usize,
    /// Refine below the genes' grid after the genetic search.
    pub refine: bool,
    /// With a refinement to follow, the genetic search sums every run of this many view samples
    /// of a pixel as one ([`cloudfit_lightpath::ViewSamples::merged`]); 1 sums them all.
    pub ga_sample_merge: usize,
    /// With a refinement to follow, the genetic search reads the sun term from [`TermPanel`]s
    /// (as the refinement does, over its own pixels and samples) instead of summing the samples
    /// for every distinct extinction; `false` sums them.
    pub ga_term_panels: bool,
    /// At most this many cloud pixels (a stratified subset) are compared in the refinement; 0
    /// compares all.
    pub refine_pixels: usize,
    /// Compare the render over the pixels whose code departs from the sky's by at least this
    /// many code values in some channel (set when the photo's mask is automatic, so that both
    /// sides hold the visibly cloudy pixels); `None` compares every pixel that meets the cloud.
    pub visibility_threshold: Option<f64>,
    /// The photo's cloud pixel count, with an automatic mask: the genetic search then compares
    /// that many of the render's densest pixels.
    pub photo_cloud_pixels: Option<usize>,
    /// Let the refinement adjust each channel's sky level within 1.5 % (set when the sky is
    /// read from the photo, whose 8-bit codes fix it only to within half a code).
    pub fit_sky_level: bool,
    /// Largest number of objective evaluations of the refinement, per start and round.
    pub refine_evaluations: usize,
    /// Coarse to fine: when the refinement would compare more cloud pixels than this, the first
    /// start is refined on all `refine_pixels`, every other start on a stratified subset of this
    /// many, and one of those is polished on all of them (from a smaller simplex) only when it
    /// beats the best so far on the subset; 0 refines every start on all of them.
    pub refine_coarse_pixels: usize,
    /// Largest number of objective evaluations of the polish of a coarse start.
    pub refine_polish_evaluations: usize,
    /// The refinement's air search scans on a stratified subset of at least this many pixels
    /// before its golden-section search on all of them
    /// ([`crate::transport::TransportObjective::air_scan_pixels`]); 0 scans on every pixel.
    pub refine_air_scan_pixels: usize,
    /// The refinement's air search narrows its bracket on the scan's subset before searching
    /// on every pixel ([`crate::transport::TransportObjective::air_narrowing`]).
    pub refine_air_narrowing: bool,
    /// The refinement's Nelder-Mead stops when its simplex is smaller than this, in each
    /// parameter's range (1e-4 of a range 0..1 is 1e-4 in the parameter), and restarts from a
    /// fresh simplex while that improves. A finer tolerance spends the evaluation budget on
    /// the first descent and leaves none for the restarts that escape a flat region: with 1e-7,
    /// `cargo xtask validate --only mask --compare histograms` had seed 1 at 5.8 % and seed 5 at
    /// 1.6 %; with 1e-5 at 0.18 % and 0.08 %; with 1e-4 every case is within 0.03 %.
    pub refine_tolerance: f64,
    /// Plain binary genes as in the paper (otherwise Gray coding, whose neighbouring values are
    /// one bit flip apart).
    pub paper_coding: bool,
    /// The evaluator's shortcuts.
    #[serde(skip)]
    pub evaluator: EvaluatorConfig,
    /// Estimate the sun's direction even when the scene gives one (it is always estimated when
    /// the scene gives none).
    pub estimate_sun: bool,
    /// The sun-direction search.
    pub sun: crate::SunSearchConfig,
    /// How the render is compared with the photo.
    pub comparison: Comparison,
}

/// How the render is compared with the photo.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Comparison {
    /// Pixel by pixel when the photo shows the volume's own cloud through the scene's camera
    /// (its cloud mask and the render's cloud pixels overlap by at least
    /// [`PIXEL_MATCH_OVERLAP`], intersection over union), by histograms otherwise. The sun's
    /// direction, when estimated, is always found pixel by pixel.
    Auto,
    /// Pixel by pixel (least squares, see [`crate::estimate_sun`]): right for a photo of the volume's own
    /// cloud, such as a synthetic one, whose every pixel the render should reproduce.
    Pixels,
    /// By histograms (the paper's way): the only comparison for a photo of other clouds,
    /// whose colours, not their places, are to be matched.
    Histograms,
}

/// Least overlap (intersection over union) of the photo's cloud mask and the render's cloud
/// pixels at which [`Comparison::Auto`] compares pixel by pixel.
pub const PIXEL_MATCH_OVERLAP: f64 = 0.8;

impl SearchConfig {
    /// The paper's algorithm exactly: 8-bit genes over 0..1, air 0..2 in steps of 0.1, all
    /// pixels, no refinement.
    pub fn paper(seed: u64) -> Self {
        Self {
            air: AirSearch::PAPER,
            ga_pixels: 0,
            ga_metric: Metric::Similarity,
            population: 100,
            generations: 150,
            stall_generations: 40,
            refine: false,
            paper_coding: true,
            comparison: Comparison::Histograms,
            ..Self::default_with_seed(seed)
        }
    }

    /// The default: the paper's genetic search on a pixel subset, then a refinement of all six
    /// parameters below the grid.
    pub fn default_with_seed(seed: u64) -> Self {
        Self {
            extinction: Range::new(0.0, 1.0),
            albedo: Range::new(0.0, 1.0),
            ambient: Range::new(0.0, 1.0),
            bits: 8,
            population: 40,
            generations: 40,
            stall_generations: 12,
            target_similarity: 0.9999,
            seed,
            // Five golden-section iterations (0.2 * 0.618^5 = 0.018) are enough for the genetic
            // search, which only has to find the refinement's basin.
            air: AirSearch {
                refine_iterations: 5,
                scan_pixels: crate::transport::GA_AIR_SCAN_PIXELS,
                ..AirSearch::PAPER
            },
            ga_pixels: 4_000,
            ga_metric: Metric::EarthMover,
            refine_starts: 2,
            refine: true,
            ga_sample_merge: 4,
            ga_term_panels: true,
            refine_pixels: 30_000,
            refine_evaluations: 200,
            refine_coarse_pixels: 0,
            refine_polish_evaluations: 120,
            refine_tolerance: 1e-4,
            refine_air_scan_pixels: crate::transport::AIR_SCAN_PIXELS,
            refine_air_narrowing: true,
            visibility_threshold: None,
            photo_cloud_pixels: None,
            fit_sky_level: false,
            paper_coding: false,
            evaluator: EvaluatorConfig::default(),
            estimate_sun: false,
            sun: crate::SunSearchConfig::default(),
            comparison: Comparison::Auto,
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
    /// Best similarity so far: eq. 5 in the genetic search, [`emd_similarity`] in the refinement.
    pub best: f64,
    /// Mean similarity of the generation, when the genetic search scores by eq. 5 (else NaN).
    pub mean: f64,
    /// `"ga"` or `"refine"`.
    pub phase: &'static str,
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
    /// `"ga"` or `"refine"`.
    pub phase: &'static str,
    /// Step within the phase.
    pub step: usize,
    /// Most steps of the phase.
    pub total: usize,
    /// Best similarity so far.
    pub best: f64,
}

/// The cloud terms of every extinction evaluated so far, shared by the individuals.
struct TermCache<'a> {
    evaluator: Evaluator<'a>,
    terms: HashMap<u64, Arc<CloudTerms>>,
    /// Where the sun term is read from instead of summed, if anywhere.
    panels: Option<PanelCache>,
}

impl<'a> TermCache<'a> {
    fn new(evaluator: Evaluator<'a>) -> Self {
        Self {
            evaluator,
            terms: HashMap::new(),
            panels: None,
        }
    }

    /// A cache that reads the sun term from term panels over the evaluator's pixels.
    fn with_panels(evaluator: Evaluator<'a>) -> Self {
        Self {
            panels: Some(PanelCache::new(true)),
            ..Self::new(evaluator)
        }
    }

    fn get(&mut self, extinction: f64) -> Arc<CloudTerms> {
        let (evaluator, panels) = (&self.evaluator, &self.panels);
        self.terms
            .entry(extinction.to_bits())
            .or_insert_with(|| {
                Arc::new(match panels {
                    Some(panels) => panels.terms(evaluator, extinction),
                    None => evaluator.terms(extinction),
                })
            })
            .clone()
    }
}

/// The [`TermPanel`]s a refinement has made, one per extinction interval `[r^k, r^(k+1)]` of
/// ratio `r` = [`PANEL_RATIO`]: every Nelder-Mead step moves the extinction, and reading the sun
/// term from a panel costs [`PANEL_NODES`] multiply-adds a pixel where summing its samples again
/// costs hundreds of exponentials.
///
/// The panels hold the pixels of one subset: starts and rounds that compare the same pixels
/// share them, and a refinement over other pixels empties the cache first. Starts refined at
/// the same time over the same pixels share it too; a panel depends on its interval alone, so
/// which start makes it does not change it.
struct PanelCache {
    enabled: bool,
    /// The subset the panels cover (`None`: every cloud pixel).
    subset: Mutex<Option<Vec<u32>>>,
    panels: Mutex<HashMap<i64, Arc<OnceLock<TermPanel>>>>,
}

/// The value behind `mutex`, also when a thread panicked while holding it (the caches it guards
/// hold only finished entries).
fn locked<T>(mutex: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl PanelCache {
    fn new(enabled: bool) -> Self {
        Self {
            enabled,
            subset: Mutex::new(None),
            panels: Mutex::new(HashMap::new()),
        }
    }

    /// Keeps the panels if they cover `subset`, else empties the cache for it.
    fn cover(&self, subset: &Option<Vec<u32>>) {
        let mut covered = locked(&self.subset);
        if &*covered != subset {
            covered.clone_from(subset);
            locked(&self.panels).clear();
        }
    }

    /// The terms at `extinction`: from its panel (made on first use) when enabled and the
    /// extinction is positive, summed exactly otherwise.
    fn terms(&self, evaluator: &Evaluator<'_>, extinction: f64) -> CloudTerms {
        if !(self.enabled && extinction > 0.0 && extinction.is_finite()) {
            return evaluator.terms(extinction);
        }
        let ends = |index: i64| {
            let lo = PANEL_RATIO.powf(index as f64);
            (lo, lo * PANEL_RATIO)
        };
        let mut index = (extinction.ln() / PANEL_RATIO.ln()).floor() as i64;
        // The logarithm's rounding may put the extinction a hair outside its interval.
        if extinction < ends(index).0 {
            index -= 1;
        } else if extinction > ends(index).1 {
            index += 1;
        }
        let cell = locked(&self.panels).entry(index).or_default().clone();
        let panel = match cell.get() {
            Some(panel) => panel,
            None => {
                // Made without holding anything: a start never waits for another (two that
                // need a new panel at once both make it, the same values).
                let (lo, hi) = ends(index);
                let made = evaluator.panel(lo, hi, PANEL_NODES);
                cell.get_or_init(|| made)
            }
        };
        evaluator.terms_from_panel(panel, extinction)
    }
}

/// The objective over `pixels` (indices into the samples' cloud pixels).
fn objective_for(
    base: &Objective,
    sky_per_cloud_pixel: &[[f32; 3]],
    pixels: Option<&[u32]>,
    air: AirSearch,
    metric: Metric,
) -> Objective {
    let pick = |c: usize| -> Vec<f32> {
        match pixels {
            Some(p) => p
                .iter()
                .map(|&i| sky_per_cloud_pixel[i as usize][c])
                .collect(),
            None => sky_per_cloud_pixel.iter().map(|s| s[c]).collect(),
        }
    };
    Objective {
        target: base.target.clone(),
        sky: [pick(0), pick(1), pick(2)],
        sun_color: base.sun_color,
        air_distance: base.air_distance,
        air,
        metric,
    }
}

/// A stratified subset of at most `max` of `n` cloud pixels: every k-th, so that the subset
/// covers the image evenly (`None` when all are kept).
fn stratified_subset(n: usize, max: usize) -> Option<Vec<u32>> {
    if max == 0 || n <= max {
        return None;
    }
    Some(
        (0..max)
            .map(|i| ((i as u128 * n as u128) / max as u128) as u32)
            .collect(),
    )
}

/// Runs the estimation on precomputed view samples against the photo's histograms.
///
/// `sky_per_cloud_pixel` is the sky behind each cloud pixel of `samples`, in their order.
///
/// # Errors
/// [`EstimateError::Search`] for an unusable configuration, [`EstimateError::Input`] when no
/// pixel of the render sees the cloud.
pub fn search(
    samples: &ViewSamples,
    sky_per_cloud_pixel: &[[f32; 3]],
    target: [ChannelHistogram; 3],
    sun_color: [f64; 3],
    air_distance: f64,
    config: &SearchConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<SearchResult, EstimateError> {
    let n_cloud = samples.cloud_pixel_count();
    if n_cloud == 0 {
        return Err(EstimateError::Input(
            "no pixel of the camera sees the cloud: check the camera and the volume's placement"
                .into(),
        ));
    }
    let start = Instant::now();
    let base = Objective {
        target,
        sky: [Vec::new(), Vec::new(), Vec::new()],
        sun_color,
        air_distance,
        air: config.air,
        metric: Metric::Similarity,
    };
    // With an automatic mask, the genetic search compares the render's densest pixels, as many
    // as the photo's mask holds: the faint rims that the photo's mask cannot see are left out.
    let candidates: Option<Vec<u32>> =
        match (config.visibility_threshold, config.photo_cloud_pixels) {
            (Some(_), Some(count)) if count < n_cloud => {
                let depths = samples.view_depths();
                let mut order: Vec<u32> = (0..n_cloud as u32).collect();
                order.sort_by(|&a, &b| depths[b as usize].total_cmp(&depths[a as usize]));
                order.truncate(count.max(1));
                order.sort_unstable();
                Some(order)
            }
            _ => None,
        };
    let subset = match &candidates {
        Some(c) => Some(match stratified_subset(c.len(), config.ga_pixels) {
            Some(picked) => picked.iter().map(|&i| c[i as usize]).collect(),
            None => c.clone(),
        }),
        None => stratified_subset(n_cloud, config.ga_pixels),
    };
    let ga_objective = objective_for(
        &base,
        sky_per_cloud_pixel,
        subset.as_deref(),
        config.air,
        config.ga_metric,
    );
    // Eq. 5 of the best individual, for the history, when the search scores by another metric.
    let ga_paper_objective = objective_for(
        &base,
        sky_per_cloud_pixel,
        subset.as_deref(),
        config.air,
        Metric::Similarity,
    );
    // Before a refinement the genetic search only has to find the right basin: it may sum
    // merged samples, as if marched at a coarser step.
    let merge = if config.refine {
        config.ga_sample_merge
    } else {
        1
    };
    let merged_samples = (merge > 1).then(|| samples.merged(subset.as_deref(), merge));
    let ga_evaluator = match (&merged_samples, &subset) {
        (Some(merged), _) => Evaluator::new(merged, config.evaluator),
        (None, Some(s)) => Evaluator::with_subset(samples, s.clone(), config.evaluator),
        (None, None) => Evaluator::new(samples, config.evaluator),
    };
    let mut ga_cache =
        if config.refine && config.ga_term_panels && config.evaluator.interpolate_extinction {
            TermCache::with_panels(ga_evaluator)
        } else {
            TermCache::new(ga_evaluator)
        };
    let mut history = Vec::new();
    let mut evaluations = 0usize;

    let ga_config = crate::ga_bridge::GaSettings {
        ranges: [config.extinction, config.albedo, config.ambient],
        bits: config.bits,
        population: config.population,
        generations: config.generations,
        stall_generations: config.stall_generations,
        target_fitness: config.target_similarity,
        seed: config.seed,
        gray: !config.paper_coding,
    };
    let best_seen: std::cell::RefCell<Option<([f64; 3], Evaluation, f64)>> =
        std::cell::RefCell::new(None);
    let mut evaluated: Vec<([f64; 3], f64)> = Vec::new();
    let ga = crate::ga_bridge::run(
        &ga_config,
        &mut |batch: &[[f64; 3]]| {
            // Cloud terms once per distinct extinction, then the individuals in parallel.
            let terms: Vec<Arc<CloudTerms>> = batch.iter().map(|g| ga_cache.get(g[0])).collect();
            let results: Vec<Evaluation> = batch
                .par_iter()
                .zip(terms.par_iter())
                .map(|(genes, terms)| ga_objective.evaluate(terms, genes[1], genes[2]))
                .collect();
            evaluations += batch.len();
            let mut best_seen = best_seen.borrow_mut();
            for ((genes, evaluation), terms) in batch.iter().zip(&results).zip(&terms) {
                evaluated.push((*genes, evaluation.similarity));
                if best_seen
                    .as_ref()
                    .is_none_or(|(_, b, _)| evaluation.similarity > b.similarity)
                {
                    let paper = if config.ga_metric == Metric::Similarity {
                        evaluation.similarity
                    } else {
                        ga_paper_objective
                            .evaluate(terms, genes[1], genes[2])
                            .similarity
                    };
                    *best_seen = Some((*genes, *evaluation, paper));
                }
            }
            results.iter().map(|e| e.similarity).collect()
        },
        &mut |generation, best, mean| {
            // The history holds eq. 5 similarities; the population mean only when the search
            // scores by eq. 5 itself.
            let paper_best = best_seen.borrow().as_ref().map_or(best, |b| b.2);
            let paper_mean = if config.ga_metric == Metric::Similarity {
                mean
            } else {
                f64::NAN
            };
            history.push(HistoryEntry {
                seconds: start.elapsed().as_secs_f64(),
                generation,
                best: paper_best,
                mean: paper_mean,
                phase: "ga",
            });
            progress(&Progress {
                phase: "ga",
                step: generation + 1,
                total: config.generations,
                best,
            });
        },
    )?;
    let ga_seconds = start.elapsed().as_secs_f64();
    let distinct_ga = ga_cache.terms.len();
    drop(ga_cache);
    let Some((mut genes, _, _)) = best_seen.into_inner() else {
        return Err(EstimateError::Search(
            "the genetic search evaluated nothing".into(),
        ));
    };

    // Evaluate the GA's best on every pixel (with the refinement's air search when refining).
    let paper_objective = objective_for(
        &base,
        sky_per_cloud_pixel,
        None,
        config.air,
        Metric::Similarity,
    );
    let mut full_cache = TermCache::new(Evaluator::new(samples, config.evaluator));
    let evaluate_full = |g: [f64; 3], cache: &mut TermCache<'_>| -> Evaluation {
        let terms = cache.get(g[0]);
        paper_objective.evaluate(&terms, g[1], g[2])
    };
    let mut best = evaluate_full(genes, &mut full_cache);
    evaluations += 1;
    let generation_count = ga.generations;

    if config.refine {
        // With an automatic mask the photo's cloud is what departs visibly from its sky, so the
        // render is compared over the pixels that do so too: chosen at the current estimate,
        // refined, chosen again.
        let rounds = if config.visibility_threshold.is_some() {
            2
        } else {
            1
        };
        // Starts: the best individual, then the next best ones that lie at least eight grid
        // steps away from every start already taken (other basins of a rugged landscape).
        evaluated.sort_by(|x, y| y.1.total_cmp(&x.1));
        let ranges = [config.extinction, config.albedo, config.ambient];
        let grid_step = 1.0 / ((1u64 << config.bits) - 1) as f64;
        let mut starts: Vec<[f64; 3]> = vec![genes];
        for (candidate, _) in &evaluated {
            if starts.len() >= config.refine_starts.max(1) {
                break;
            }
            let far = starts.iter().all(|s| {
                (0..3).any(|a| {
                    (candidate[a] - s[a]).abs() / ranges[a].width().max(1e-300) >= 8.0 * grid_step
                })
            });
            if far {
                starts.push(*candidate);
            }
        }
        // Coarse to fine: the first start on every pixel; the others on a subset, and only one
        // that beats the best so far on that subset is polished on every pixel.
        let fine_pixels = if config.refine_pixels == 0 {
            n_cloud
        } else {
            config.refine_pixels.min(n_cloud)
        };
        let coarse = config.refine_coarse_pixels > 0 && config.refine_coarse_pixels < fine_pixels;
        let full_stage = RefineStage {
            max_pixels: config.refine_pixels,
            budget: config.refine_evaluations,
            simplex_scale: 1.0,
        };
        let coarse_stage = RefineStage {
            max_pixels: config.refine_coarse_pixels,
            budget: config.refine_evaluations,
            simplex_scale: 1.0,
        };
        let polish_stage = RefineStage {
            max_pixels: config.refine_pixels,
            budget: config.refine_polish_evaluations,
            simplex_scale: POLISH_SIMPLEX_SCALE,
        };
        let total_steps = config.refine_evaluations * rounds * starts.len();
        let full_panels = PanelCache::new(config.evaluator.interpolate_extinction);
        let mut winner: Option<Refined> = None;
        // The best distance over all pixels so far, for the history.
        let mut best_distance = f64::INFINITY;
        let mut spent_total = 0usize;
        // One stage of one start, round after round; `report` gets each step's evaluations so
        // far in the stage and its distance.
        let run_stage = |stage: &RefineStage,
                         mut refined: Refined,
                         full_cache: &mut TermCache<'_>,
                         panels: &PanelCache,
                         report: &mut dyn FnMut(usize, f64)|
         -> Refined {
            for _ in 0..rounds {
                let candidates = config.visibility_threshold.map(|threshold| {
                    let terms = full_cache.get(refined.genes[0]);
                    visible_pixels(
                        &terms,
                        sky_per_cloud_pixel,
                        sun_color,
                        air_distance,
                        refined.genes,
                        refined.air_extinction,
                        threshold,
                    )
                });
                let before = refined.evaluations;
                refined = refine(
                    samples,
                    sky_per_cloud_pixel,
                    &base.target,
                    sun_color,
                    air_distance,
                    config,
                    stage,
                    refined.genes,
                    candidates.as_deref(),
                    panels,
                    &mut |step, distance| report(before + step, distance),
                );
                refined.evaluations += before;
            }
            refined
        };
        let starts: Vec<Refined> = starts
            .into_iter()
            .map(|genes| Refined {
                genes,
                air_extinction: evaluate_full(genes, &mut full_cache).air_extinction,
                evaluations: 0,
                distance: f64::INFINITY,
            })
            .collect();
        // Without coarse to fine the starts are independent: they are refined side by side
        // (each one's steps are sequential, and two keep both cores busier than one's three
        // channels), then taken in order, as one after the other would.
        let side_by_side = !coarse && starts.len() > 1;
        let mut starts = starts.into_iter();
        if side_by_side {
            let steps_done = AtomicUsize::new(0);
            // The smallest distance so far, as the bits of a non-negative f64 (ordered alike).
            let best_bits = AtomicU64::new(f64::INFINITY.to_bits());
            let first = starts.next();
            let others: Vec<Refined> = starts.by_ref().collect();
            let mut outcomes: Vec<(Refined, Vec<StepRecord>)> = Vec::new();
            std::thread::scope(|scope| {
                let handles: Vec<_> = others
                    .into_iter()
                    .map(|refined| {
                        let (run_stage, full_stage, steps_done, best_bits) =
                            (&run_stage, &full_stage, &steps_done, &best_bits);
                        let full_panels = &full_panels;
                        scope.spawn(move || {
                            // Each start compares its own visible pixels, when it chooses them.
                            let own_panels = config
                                .visibility_threshold
                                .map(|_| PanelCache::new(config.evaluator.interpolate_extinction));
                            let panels = own_panels.as_ref().unwrap_or(full_panels);
                            let mut cache =
                                TermCache::new(Evaluator::new(samples, config.evaluator));
                            let mut steps = Vec::new();
                            let refined = run_stage(
                                full_stage,
                                refined,
                                &mut cache,
                                panels,
                                &mut |step, distance| {
                                    steps.push((start.elapsed().as_secs_f64(), step, distance));
                                    steps_done.fetch_add(1, Ordering::Relaxed);
                                    best_bits.fetch_min(distance.to_bits(), Ordering::Relaxed);
                                },
                            );
                            (refined, steps)
                        })
                    })
                    .collect();
                // The first start on this thread, which shows the progress of all.
                if let Some(refined) = first {
                    let mut steps = Vec::new();
                    let refined = run_stage(
                        &full_stage,
                        refined,
                        &mut full_cache,
                        &full_panels,
                        &mut |step, distance| {
                            steps.push((start.elapsed().as_secs_f64(), step, distance));
                            let done = steps_done.fetch_add(1, Ordering::Relaxed) + 1;
                            let best = best_bits
                                .fetch_min(distance.to_bits(), Ordering::Relaxed)
                                .min(distance.to_bits());
                            progress(&Progress {
                                phase: "refine",
                                step: done,
                                total: total_steps,
                                best: emd_similarity(f64::from_bits(best)),
                            });
                        },
                    );
                    outcomes.push((refined, steps));
                }
                for handle in handles {
                    match handle.join() {
                        Ok(outcome) => outcomes.push(outcome),
                        Err(panic) => std::panic::resume_unwind(panic),
                    }
                }
            });
            // In the order of the starts: the same history and winner as one after the other.
            for (refined, steps) in outcomes {
                for (seconds, step, distance) in steps {
                    best_distance = best_distance.min(distance);
                    history.push(HistoryEntry {
                        seconds,
                        generation: generation_count + spent_total + step,
                        best: emd_similarity(best_distance),
                        mean: f64::NAN,
                        phase: "refine",
                    });
                }
                spent_total += refined.evaluations;
                keep_closer(&mut winner, refined);
            }
        }
        // A stage's steps into the history and the progress, `spent` evaluations into the
        // refinement; `track`: its distances are over every pixel, the history's.
        let mut log = |spent: usize, track: bool, step: usize, distance: f64| {
            if track {
                best_distance = best_distance.min(distance);
            }
            history.push(HistoryEntry {
                seconds: start.elapsed().as_secs_f64(),
                generation: generation_count + spent + step,
                best: emd_similarity(best_distance),
                mean: f64::NAN,
                phase: "refine",
            });
            progress(&Progress {
                phase: "refine",
                step: spent + step,
                total: total_steps,
                best: emd_similarity(best_distance),
            });
        };
        let coarse_panels = PanelCache::new(config.evaluator.interpolate_extinction);
        // The winner's distance over the coarse subset, refined there, once it is needed.
        let mut winner_on_coarse: Option<f64> = None;
        for (index, start) in starts.enumerate() {
            let Some(best_so_far) = winner.as_ref().filter(|_| coarse && index > 0) else {
                let refined = run_stage(
                    &full_stage,
                    start,
                    &mut full_cache,
                    &full_panels,
                    &mut |step, distance| log(spent_total, true, step, distance),
                );
                spent_total += refined.evaluations;
                if keep_closer(&mut winner, refined) {
                    winner_on_coarse = None;
                }
                continue;
            };
            let candidate = run_stage(
                &coarse_stage,
                start,
                &mut full_cache,
                &coarse_panels,
                &mut |step, distance| log(spent_total, false, step, distance),
            );
            spent_total += candidate.evaluations;
            // A start that ends near the winner found the same basin, which the winner has
            // already refined on every pixel.
            let far = (0..3).any(|a| {
                (candidate.genes[a] - best_so_far.genes[a]).abs() / ranges[a].width().max(1e-300)
                    >= 8.0 * grid_step
            });
            if !far {
                continue;
            }
            let on_coarse = match winner_on_coarse {
                Some(distance) => distance,
                None => {
                    // Refined on the subset too, so that both are compared at the subset's own
                    // optimum of their basin (the subset's optimum is not all pixels' one).
                    let scored = run_stage(
                        &coarse_stage,
                        Refined {
                            evaluations: 0,
                            distance: f64::INFINITY,
                            ..*best_so_far
                        },
                        &mut full_cache,
                        &coarse_panels,
                        &mut |step, distance| log(spent_total, false, step, distance),
                    );
                    spent_total += scored.evaluations;
                    *winner_on_coarse.insert(scored.distance)
                }
            };
            if candidate.distance < on_coarse {
                let polished = run_stage(
                    &polish_stage,
                    Refined {
                        evaluations: 0,
                        distance: f64::INFINITY,
                        ..candidate
                    },
                    &mut full_cache,
                    &full_panels,
                    &mut |step, distance| log(spent_total, true, step, distance),
                );
                spent_total += polished.evaluations;
                if keep_closer(&mut winner, polished) {
                    winner_on_coarse = None;
                }
            }
        }
        let mut refined = winner.unwrap_or(Refined {
            genes,
            air_extinction: best.air_extinction,
            evaluations: 0,
            distance: f64::INFINITY,
        });
        refined.evaluations = spent_total;
        evaluations += refined.evaluations;
        genes = refined.genes;
        // Report eq. 5 at the refined parameters, with the refined air extinctions.
        let terms = full_cache.get(genes[0]);
        let mut channel_similarity = [0.0; 3];
        for (c, s) in channel_similarity.iter_mut().enumerate() {
            *s = paper_objective.channel_similarity_at(
                &terms,
                genes[1],
                genes[2],
                c,
                refined.air_extinction[c],
            );
        }
        best = Evaluation {
            similarity: channel_similarity.iter().sum::<f64>() / 3.0,
            channel_similarity,
            air_extinction: refined.air_extinction,
        };
    }
    let total_seconds = start.elapsed().as_secs_f64();
    Ok(SearchResult {
        params: Params {
            extinction: genes[0],
            albedo: genes[1],
            ambient: genes[2],
            air_extinction: best.air_extinction,
        },
        similarity: best.similarity,
        channel_similarity: best.channel_similarity,
        history,
        generations: generation_count,
        stop_reason: ga.stop_reason,
        evaluations,
        distinct_extinctions: distinct_ga + full_cache.terms.len(),
        ga_seconds,
        refine_seconds: total_seconds - ga_seconds,
    })
}

/// The refinement's distance (the earth mover's distance summed over the channels, in code
/// values) as a similarity in (0, 1]: `1 / (1 + mean EMD per channel)`, 1 for identical
/// histograms.
pub fn emd_similarity(distance: f64) -> f64 {
    1.0 / (1.0 + distance / 3.0)
}

/// One refinement step of a start refined beside others, for the history: seconds since the
/// search began, evaluations into the stage, distance.
type StepRecord = (f64, usize, f64);

/// What the refinement found.
struct Refined {
    genes: [f64; 3],
    air_extinction: [f64; 3],
    evaluations: usize,
    /// The transport distance at `genes`.
    distance: f64,
}

/// Makes `refined` the winner when there is none or it is closer to the photo; returns whether
/// it did.
fn keep_closer(winner: &mut Option<Refined>, refined: Refined) -> bool {
    let closer = winner
        .as_ref()
        .is_none_or(|w| refined.distance < w.distance);
    if closer {
        *winner = Some(refined);
    }
    closer
}

/// One stage of the refinement: on how many pixels, for how many evaluations, from how large a
/// simplex.
struct RefineStage {
    /// At most this many cloud pixels (a stratified subset); 0 for all.
    max_pixels: usize,
    /// Largest number of objective evaluations.
    budget: usize,
    /// The initial simplexes' edges, relative to those of a refinement from the genetic search.
    simplex_scale: f64,
}

/// The polish after a coarse refinement starts within a fraction of a percent of its optimum:
/// its simplexes are a quarter of a first refinement's (1.5 to 6 grid steps of the genes).
const POLISH_SIMPLEX_SCALE: f64 = 0.25;

/// Nelder-Mead over (extinction, albedo, ambient), in coordinates scaled by each range, on the
/// smooth transport distance, each channel's air extinction optimised inside every evaluation.
#[allow(clippy::too_many_arguments)]
fn refine(
    samples: &ViewSamples,
    sky_per_cloud_pixel: &[[f32; 3]],
    target: &[ChannelHistogram; 3],
    sun_color: [f64; 3],
    air_distance: f64,
    config: &SearchConfig,
    stage: &RefineStage,
    start: [f64; 3],
    candidates: Option<&[u32]>,
    panels: &PanelCache,
    on_step: &mut dyn FnMut(usize, f64),
) -> Refined {
    let subset = match candidates {
        Some(c) => Some(match stratified_subset(c.len(), stage.max_pixels) {
            Some(picked) => picked.iter().map(|&i| c[i as usize]).collect(),
            None => c.to_vec(),
        }),
        None => stratified_subset(samples.cloud_pixel_count(), stage.max_pixels),
    };
    let pick = |c: usize| -> Vec<f32> {
        match &subset {
            Some(p) => p
                .iter()
                .map(|&i| sky_per_cloud_pixel[i as usize][c])
                .collect(),
            None => sky_per_cloud_pixel.iter().map(|s| s[c]).collect(),
        }
    };
    let mut objective = crate::transport::TransportObjective::new(
        target,
        [pick(0), pick(1), pick(2)],
        sun_color,
        air_distance,
        config.air.max,
    );
    objective.fit_sky_level = config.fit_sky_level;
    objective.air_scan_pixels = config.refine_air_scan_pixels;
    objective.air_narrowing = config.refine_air_narrowing;
    let evaluator = match &subset {
        Some(s) => Evaluator::with_subset(samples, s.clone(), config.evaluator),
        None => Evaluator::new(samples, config.evaluator),
    };
    let ranges = [config.extinction, config.albedo, config.ambient];
    let to_params = |x: &[f64; 3]| -> [f64; 3] {
        [0, 1, 2].map(|a| ranges[a].clamp(ranges[a].min + x[a] * ranges[a].width()))
    };
    let evaluations = std::cell::Cell::new(0usize);
    panels.cover(&subset);
    let mut cache: HashMap<[u64; 3], (f64, [f64; 3])> = HashMap::new();
    let mut f = |x: &[f64; 3]| -> (f64, [f64; 3]) {
        let p = to_params(x);
        let key = p.map(f64::to_bits);
        if let Some(&hit) = cache.get(&key) {
            return hit;
        }
        evaluations.set(evaluations.get() + 1);
        let terms = panels.terms(&evaluator, p[0]);
        let result = objective.evaluate(&terms, p[1], p[2]);
        cache.insert(key, result);
        result
    };
    let scale = |a: usize, v: f64| (v - ranges[a].min) / ranges[a].width().max(1e-300);
    let x0 = [scale(0, start[0]), scale(1, start[1]), scale(2, start[2])];
    // Initial simplex: a few grid steps along each axis (fixed ranges stay put).
    let grid_step = 1.0 / ((1u64 << config.bits) - 1) as f64;
    let clamp01 = |x: [f64; 3]| x.map(|v| v.clamp(0.0, 1.0));
    let mut iteration = 0usize;
    let mut best_point = (x0, f(&x0).0);

    // Nelder-Mead stalls on the plateaus of a piecewise-constant distance: restart it from its
    // best point with a fresh, larger simplex until a restart no longer improves.
    for restart in 0..4 {
        let step = grid_step * stage.simplex_scale * [6.0, 12.0, 6.0, 24.0][restart];
        let x0 = best_point.0;
        let mut simplex: Vec<([f64; 3], f64)> = Vec::with_capacity(4);
        simplex.push(best_point);
        for axis in 0..3 {
            let mut x = x0;
            if ranges[axis].width() > 0.0 {
                x[axis] = if x[axis] + step <= 1.0 {
                    x[axis] + step
                } else {
                    x[axis] - step
                };
            }
            simplex.push((x, f(&x).0));
        }
        crate::simplex::minimise(
            &mut simplex,
            &mut |x| f(x).0,
            &clamp01,
            config.refine_tolerance,
            &mut |_, best| {
                if evaluations.get() >= stage.budget {
                    return false;
                }
                iteration += 1;
                on_step(iteration, best);
                true
            },
        );
        let improved = simplex[0].1 < best_point.1;
        if simplex[0].1 <= best_point.1 {
            best_point = simplex[0];
        }
        if (!improved && restart > 0) || evaluations.get() >= stage.budget {
            break;
        }
    }
    let best = best_point.0;
    let (distance, air_extinction) = f(&best);

    Refined {
        genes: to_params(&best),
        air_extinction,
        evaluations: evaluations.get(),
        distance,
    }
}

/// The cloud pixels (indices into the samples' cloud pixels) whose render at `genes` and `air`
/// departs from the sky behind it by at least `threshold` code values in some channel.
fn visible_pixels(
    terms: &CloudTerms,
    sky_per_cloud_pixel: &[[f32; 3]],
    sun_color: [f64; 3],
    air_distance: f64,
    genes: [f64; 3],
    air: [f64; 3],
    threshold: f64,
) -> Vec<u32> {
    use cloudfit_histogram::srgb_code;
    let transmittance = air.map(|a| (-a * air_distance).exp());
    (0..sky_per_cloud_pixel.len())
        .filter(|&i| {
            (0..3).any(|c| {
                let sky = sky_per_cloud_pixel[i][c];
                let seen = terms.seen_radiance(
                    i,
                    sun_color[c] as f32,
                    genes[1] as f32,
                    genes[2] as f32,
                    sky,
                    transmittance[c] as f32,
                );
                let departure = (i32::from(srgb_code(seen)) - i32::from(srgb_code(sky))).abs();
                f64::from(departure) >= threshold
            })
        })
        .map(|i| i as u32)
        .collect()
}

/// The ranges the pixel fit keeps to under `config`, with the air's extinction turned into
/// optical depth over `air_distance`.
pub(crate) fn fit_ranges(config: &SearchConfig, air_distance: f64) -> crate::FitRanges {
    crate::FitRanges {
        extinction: config.extinction,
        albedo: config.albedo,
        ambient: config.ambient,
        air_depth: Range::new(config.air.min * air_distance, config.air.max * air_distance),
        sky_scale: sky_scale_range(config.fit_sky_level && config.sun.pixel_block <= 1),
    }
}

/// How far the pixel fit may scale each channel's sky: within 1.5 % when it was read from the
/// photo (whose 8-bit codes fix it only to within half a code), not at all otherwise. Block
/// means (a JPEG, a shrunk photo) keep it fixed: the blocks lie inside the cloud, where the sky
/// scale and the air trade off (on the noisy JPEGs with the sky from the photo, fitting it gave
/// 3.8 / 5.4 / 12.5 % worst errors on seeds 1, 4, 7, fixing it 4.6 / 4.5 / 2.4 %).
fn sky_scale_range(sky_from_photo: bool) -> Range {
    if sky_from_photo {
        Range::new(0.985, 1.015)
    } else {
        Range::new(1.0, 1.0)
    }
}

/// The estimate by the pixel fit (the photo matched pixel by pixel, as [`crate::estimate_sun`]
/// does): the extinction by a scan and a golden-section search, albedo, ambient and each
/// channel's air extinction (and sky scale, with [`SearchConfig::fit_sky_level`]) by least
/// squares in closed form, over at most `config.sun.final_pixels` of the photo's unclipped cloud
/// pixels that `samples` holds (4 x 4 block means when `config.sun.pixel_block` says so);
/// eq. 5 is reported over those pixels.
///
/// `photo` is the photo's linear radiance over the whole image, `photo_mask` its cloud pixels.
///
/// # Errors
/// [`EstimateError::Input`] when too few of the photo's cloud pixels see the volume's cloud.
#[allow(clippy::too_many_arguments)]
pub fn search_pixels(
    samples: &ViewSamples,
    sky_per_cloud_pixel: &[[f32; 3]],
    photo: &[[f32; 3]],
    photo_mask: &[bool],
    target: [ChannelHistogram; 3],
    sun_color: [f64; 3],
    air_distance: f64,
    config: &SearchConfig,
) -> Result<SearchResult, EstimateError> {
    let start = Instant::now();
    let ranges = fit_ranges(config, air_distance);
    let (params, fit_history) = crate::sun::fit_pixels(
        samples,
        sky_per_cloud_pixel,
        photo,
        photo_mask,
        sun_color,
        air_distance,
        &ranges,
        &config.sun,
    )?;
    let base = Objective {
        target,
        sky: [Vec::new(), Vec::new(), Vec::new()],
        sun_color,
        air_distance,
        air: config.air,
        metric: Metric::Similarity,
    };
    let objective = objective_for(
        &base,
        sky_per_cloud_pixel,
        None,
        config.air,
        Metric::Similarity,
    );
    let terms = Evaluator::new(samples, config.evaluator).terms(params.extinction);
    let channel_similarity = [0, 1, 2].map(|c| {
        objective.channel_similarity_at(
            &terms,
            params.albedo,
            params.ambient,
            c,
            params.air_extinction[c],
        )
    });
    let seconds = start.elapsed().as_secs_f64();
    Ok(SearchResult {
        params,
        similarity: channel_similarity.iter().sum::<f64>() / 3.0,
        channel_similarity,
        history: fit_history
            .iter()
            .enumerate()
            .map(|(i, &(seconds, rms))| HistoryEntry {
                seconds,
                generation: i,
                best: 1.0 / (1.0 + 255.0 * rms),
                mean: f64::NAN,
                phase: "pixel fit",
            })
            .collect(),
        generations: 0,
        stop_reason: "compared pixel by pixel: parameters from the pixel fit".into(),
        evaluations: fit_history.len(),
        distinct_extinctions: fit_history.len(),
        ga_seconds: 0.0,
        refine_seconds: seconds,
    })
}
