//! The fast evaluator: renders from precomputed view samples, for many parameter sets.

use cloudfit_lightpath::ViewSamples;
use rayon::prelude::*;

use crate::{attenuated_mass, sun_segment};

/// Stop summing a ray's single scattering once its view transmittance at the current extinction
/// falls below this. What is left out is at most `EARLY_EXIT_TRANSMITTANCE / extinction` of
/// density mass-equivalent (the whole remaining attenuated mass), so the error of the sun term is
/// below `1e-7 / extinction` in absolute terms.
pub const EARLY_EXIT_TRANSMITTANCE: f64 = 1e-7;

/// The parts of eq. 1 at one extinction for every cloud pixel:
/// `I_c = I_l (albedo * sun + ambient * ambient_mass) + I_sky * transmittance`. Depends on the extinction alone, so a search computes
/// it once per distinct extinction.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CloudTerms {
    /// The extinction these terms are for.
    pub extinction: f64,
    /// `integral rho e^(-kappa tau) e^(-kappa tau_s) dt` per cloud pixel (the paper's A_p).
    pub sun: Vec<f32>,
    /// `(1 - e^(-kappa tau(T))) / kappa` per cloud pixel (B_p).
    pub ambient: Vec<f32>,
    /// `e^(-kappa tau(T))` per cloud pixel (E_p).
    pub transmittance: Vec<f32>,
}

impl CloudTerms {
    /// The radiance of covered pixel `idx` as the camera sees it, for one channel: eq. 1 with
    /// `albedo` and `ambient` under a sun of radiance `sun_color`, in front of `sky`, then eq. 4
    /// through air of transmittance `air_transmittance` (`e^(-kappa_s d_c)`).
    #[inline]
    pub fn seen_radiance(
        &self,
        idx: usize,
        sun_color: f32,
        albedo: f32,
        ambient: f32,
        sky: f32,
        air_transmittance: f32,
    ) -> f32 {
        let cloud = sun_color * (albedo * self.sun[idx] + ambient * self.ambient[idx])
            + sky * self.transmittance[idx];
        sky + (cloud - sky) * air_transmittance
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        4 * (self.sun.len() + self.ambient.len() + self.transmittance.len())
    }
}

/// Settings of the evaluator (each shortcut can be switched off to measure it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvaluatorConfig {
    /// Stop a ray's sum at [`EARLY_EXIT_TRANSMITTANCE`].
    pub early_exit: bool,
}

impl Default for EvaluatorConfig {
    fn default() -> Self {
        Self { early_exit: true }
    }
}

/// Computes [`CloudTerms`] from the samples of every cloud pixel (or of a subset of them).
#[derive(Clone, Debug)]
pub struct Evaluator<'a> {
    samples: &'a ViewSamples,
    /// Indices into the samples' cloud pixels that this evaluator covers.
    subset: Option<Vec<u32>>,
    config: EvaluatorConfig,
}

impl<'a> Evaluator<'a> {
    /// An evaluator over all cloud pixels of `samples`.
    pub fn new(samples: &'a ViewSamples, config: EvaluatorConfig) -> Self {
        Self {
            samples,
            subset: None,
            config,
        }
    }

    /// An evaluator over the cloud pixels numbered `subset` (indices into
    /// [`ViewSamples::cloud_pixels`]), in that order.
    pub fn with_subset(
        samples: &'a ViewSamples,
        subset: Vec<u32>,
        config: EvaluatorConfig,
    ) -> Self {
        Self {
            samples,
            subset: Some(subset),
            config,
        }
    }

    /// Number of pixels covered.
    pub fn len(&self) -> usize {
        self.subset
            .as_ref()
            .map_or(self.samples.cloud_pixel_count(), Vec::len)
    }

    /// Whether no pixel is covered.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cloud-pixel number (index into [`ViewSamples::cloud_pixels`]) of covered pixel `idx`.
    #[inline]
    pub fn cloud_index(&self, idx: usize) -> usize {
        self.subset.as_ref().map_or(idx, |s| s[idx] as usize)
    }

    /// The terms of eq. 1 at `extinction` for every covered pixel, in parallel.
    pub fn terms(&self, extinction: f64) -> CloudTerms {
        let n = self.len();
        let mut terms = CloudTerms {
            extinction,
            sun: vec![0.0; n],
            ambient: vec![0.0; n],
            transmittance: vec![0.0; n],
        };
        let early_exit = self.config.early_exit;
        terms
            .sun
            .par_iter_mut()
            .zip(terms.ambient.par_iter_mut())
            .zip(terms.transmittance.par_iter_mut())
            .enumerate()
            .with_min_len(64)
            .for_each(|(idx, ((sun, ambient), transmittance))| {
                let cloud_idx = self.cloud_index(idx);
                let view_depth = self.samples.view_depths()[cloud_idx];
                *sun = sun_term(self.samples, cloud_idx, extinction, early_exit) as f32;
                *ambient = attenuated_mass(extinction, view_depth) as f32;
                *transmittance = (-extinction * view_depth).exp() as f32;
            });
        terms
    }
}

/// `integral rho e^(-kappa tau) e^(-kappa tau_s) dt` of one cloud pixel from its samples.
#[inline]
fn sun_term(samples: &ViewSamples, cloud_idx: usize, extinction: f64, early_exit: bool) -> f64 {
    let (mass, sun_start, sun_end) = samples.samples(cloud_idx);
    // Past this view depth the transmittance is below the early-exit bound.
    let depth_limit = if early_exit && extinction > 0.0 {
        -EARLY_EXIT_TRANSMITTANCE.ln() / extinction
    } else {
        f64::INFINITY
    };
    let mut view_depth = 0.0f64;
    let mut sum = 0.0f64;
    for i in 0..mass.len() {
        let w = f64::from(mass[i]);
        sum += sun_segment(
            extinction,
            view_depth,
            w,
            f64::from(sun_start[i]),
            f64::from(sun_end[i]),
        );
        view_depth += w;
        if view_depth > depth_limit {
            break;
        }
    }
    sum
}
