//! The search's settings in three layers: what a user sets ([`SearchConfig`]), the knobs a
//! benchmark turns ([`Tuning`], hidden), and what the photo makes of them ([`PhotoFacts`],
//! computed per photo, never configured).

use cloudfit_integrator::EvaluatorConfig;
use serde::Serialize;

use super::Comparison;
use crate::{AirSearch, Metric};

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

    pub(crate) fn clamp(&self, v: f64) -> f64 {
        v.clamp(self.min, self.max)
    }

    pub(crate) fn width(&self) -> f64 {
        self.max - self.min
    }
}

/// The ranges the parameters are searched in. Their scale is the volume's: the extinction is
/// per unit density and unit length, so a volume with another `voxel_size` or `density_scale`
/// needs another range.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Ranges {
    /// The extinction kappa (the paper: 0..1).
    pub extinction: Range,
    /// The albedo beta (the paper: 0..1).
    pub albedo: Range,
    /// The ambient term I_m (the paper: 0..1).
    pub ambient: Range,
    /// Each channel's air extinction kappa_s (the paper: 0..2).
    pub air_extinction: Range,
}

impl Default for Ranges {
    /// The paper's ranges.
    fn default() -> Self {
        Self {
            extinction: Range::new(0.0, 1.0),
            albedo: Range::new(0.0, 1.0),
            ambient: Range::new(0.0, 1.0),
            air_extinction: Range::new(0.0, 2.0),
        }
    }
}

/// Ranges that win over the scene file's (the command line's), each where given.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RangeOverrides {
    /// The extinction's.
    pub extinction: Option<Range>,
    /// The albedo's.
    pub albedo: Option<Range>,
    /// The ambient term's.
    pub ambient: Option<Range>,
    /// Every channel's air extinction's.
    pub air_extinction: Option<Range>,
}

/// What a user sets for an estimate.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SearchConfig {
    /// The ranges searched where the scene file gives none (the paper's by default).
    pub ranges: Ranges,
    /// Ranges that win over the scene file's.
    pub range_overrides: RangeOverrides,
    /// Seed of every random choice.
    pub seed: u64,
    /// Individuals per generation of the genetic search.
    pub population: usize,
    /// Most generations of the genetic search.
    pub generations: usize,
    /// How the render is compared with the photo.
    pub comparison: Comparison,
    /// Estimate the sun's direction even when the scene gives one (it is always estimated when
    /// the scene gives none).
    pub estimate_sun: bool,
    /// The paper's algorithm exactly ([`SearchConfig::paper`]): each image's cloud pixels
    /// compared by histograms, all of them, with no rule of visibility.
    pub paper: bool,
    /// The knobs `cargo xtask bench` turns.
    #[doc(hidden)]
    pub tuning: Tuning,
}

/// The search's inner settings, each there because a benchmark row measures it
/// (docs/PERFORMANCE.md): not a user's business.
#[doc(hidden)]
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Tuning {
    /// Bits per parameter in the genome (the paper: 8).
    pub bits: u32,
    /// Stop when the best individual has not improved for this many generations.
    pub stall_generations: usize,
    /// Stop when the best similarity reaches this.
    pub target_similarity: f64,
    /// What the genetic search maximises: eq. 5 (the paper), or minus the earth mover's distance,
    /// which keeps pointing toward the photo where eq. 5 is flat.
    pub ga_metric: Metric,
    /// Refinements started from this many distinct good individuals of the genetic search.
    pub refine_starts: usize,
    /// The air search of the genetic search's individuals (its range is
    /// [`Ranges::air_extinction`]).
    pub air: AirSearch,
    /// At most this many pixels (a stratified subset) compared in the genetic search; 0: all.
    pub ga_pixels: usize,
    /// Refine below the genes' grid after the genetic search.
    pub refine: bool,
    /// With a refinement to follow, the genetic search sums every run of this many view samples
    /// of a pixel as one ([`cloudfit_lightpath::ViewSamples::merged`]); 1 sums them all.
    pub ga_sample_merge: usize,
    /// With a refinement to follow, the genetic search reads the sun term from term panels
    /// (as the refinement does) instead of summing the samples for every distinct extinction.
    pub ga_term_panels: bool,
    /// At most this many pixels (a stratified subset) compared in the refinement; 0: all.
    pub refine_pixels: usize,
    /// Largest number of objective evaluations of the refinement, per start and round.
    pub refine_evaluations: usize,
    /// The refinement's air search scans on a stratified subset of at least this many pixels
    /// before its golden-section search on all of them; 0 scans on every pixel.
    pub refine_air_scan_pixels: usize,
    /// The refinement's air search narrows its bracket on the scan's subset first.
    pub refine_air_narrowing: bool,
    /// The refinement's Nelder-Mead stops when its simplex is smaller than this, in each
    /// parameter's range, and restarts from a fresh simplex while that improves.
    pub refine_tolerance: f64,
    /// Plain binary genes as in the paper (otherwise Gray coding).
    pub paper_coding: bool,
    /// The evaluator's shortcuts.
    #[serde(skip)]
    pub evaluator: EvaluatorConfig,
    /// The sun-direction search and the pixel fit.
    pub sun: crate::SunSearchConfig,
    /// Largest number of evaluations of the polish on eq. 5; 0 leaves the refinement's point.
    pub polish_evaluations: usize,
    /// Sub-pixel rays a side each compared pixel is the mean of; `None` chooses from how many
    /// voxels a pixel spans at the cloud ([`crate::supersampling`]).
    pub sub_pixels: Option<usize>,
}

impl Default for Tuning {
    fn default() -> Self {
        Self {
            bits: 8,
            stall_generations: 12,
            target_similarity: 0.9999,
            // Five golden-section iterations (0.2 * 0.618^5 = 0.018) are enough for the genetic
            // search, which only has to find the refinement's basin.
            air: AirSearch {
                refine_iterations: 5,
                scan_pixels: crate::transport::GA_AIR_SCAN_PIXELS,
                ..AirSearch::PAPER
            },
            ga_pixels: 4_000,
            ga_metric: Metric::EarthMover,
            refine_starts: 4,
            refine: true,
            ga_sample_merge: 4,
            ga_term_panels: true,
            refine_pixels: 30_000,
            refine_evaluations: 200,
            refine_tolerance: 1e-4,
            refine_air_scan_pixels: crate::transport::AIR_SCAN_PIXELS,
            refine_air_narrowing: true,
            paper_coding: false,
            evaluator: EvaluatorConfig::default(),
            sun: crate::SunSearchConfig::default(),
            polish_evaluations: 60,
            sub_pixels: None,
        }
    }
}

impl SearchConfig {
    /// The paper's algorithm exactly: 8-bit genes over the ranges, air in steps of 0.1, every
    /// pixel, one ray a pixel, no refinement.
    pub fn paper(seed: u64) -> Self {
        Self {
            population: 100,
            generations: 150,
            comparison: Comparison::Histograms,
            paper: true,
            tuning: Tuning {
                air: AirSearch::PAPER,
                ga_pixels: 0,
                ga_metric: Metric::Similarity,
                stall_generations: 40,
                refine: false,
                paper_coding: true,
                sub_pixels: Some(1),
                ..Tuning::default()
            },
            ..Self::default_with_seed(seed)
        }
    }

    /// The default: the paper's genetic search on a pixel subset, then a refinement of all six
    /// parameters below the grid and a polish on eq. 5.
    pub fn default_with_seed(seed: u64) -> Self {
        Self {
            ranges: Ranges::default(),
            range_overrides: RangeOverrides::default(),
            seed,
            population: 40,
            generations: 40,
            comparison: Comparison::Auto,
            estimate_sun: false,
            paper: false,
            tuning: Tuning::default(),
        }
    }

    /// The genetic search's air search over [`Ranges::air_extinction`].
    pub fn air_search(&self) -> AirSearch {
        AirSearch {
            min: self.ranges.air_extinction.min,
            max: self.ranges.air_extinction.max,
            ..self.tuning.air
        }
    }
}

/// What a photo makes of the settings: facts computed from it, not configured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PhotoFacts {
    /// Compare the render over the pixels whose code departs from the sky's by at least this
    /// many code values in some channel (another cloud, an automatic mask: both sides then hold
    /// the visibly cloudy pixels); `None` compares every pixel that meets the cloud.
    pub visibility_threshold: Option<f64>,
    /// The photo's compared cloud pixels, with an automatic mask: the genetic search then
    /// compares that many of the render's densest pixels.
    pub photo_cloud_pixels: Option<usize>,
    /// The sky was read from the photo: each channel's sky level may float within 1.5 % (its
    /// 8-bit codes fix it only to within half a code).
    pub fit_sky_level: bool,
    /// The pixel fit compares the means of `pixel_block x pixel_block` squares (4 for a JPEG,
    /// whose compression drops fine detail, or a photo shrunk to the working size), else
    /// single pixels.
    pub pixel_block: usize,
    /// Sub-pixel rays a side each compared pixel is the mean of.
    pub sub_pixels: usize,
}
