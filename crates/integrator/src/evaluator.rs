//! The fast evaluator: renders from precomputed view samples, for many parameter sets.

use cloudfit_lightpath::ViewSamples;
use rayon::prelude::*;

use crate::{RayTerms, ambient_and_transmittance};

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
        seen_through_air(
            self.cloud_radiance(idx, sun_color, albedo, ambient, sky),
            sky,
            air_transmittance,
        )
    }

    /// The cloud's own radiance `I_c` of covered pixel `idx` for one channel (eq. 1, before the
    /// air): what [`CloudTerms::seen_radiance`] passes through the air.
    #[inline]
    pub fn cloud_radiance(
        &self,
        idx: usize,
        sun_color: f32,
        albedo: f32,
        ambient: f32,
        sky: f32,
    ) -> f32 {
        self.own_radiance(idx, sun_color, albedo, ambient) + sky * self.transmittance[idx]
    }

    /// The part of [`CloudTerms::cloud_radiance`] that the cloud scatters itself, without the
    /// sky seen through it: `I_l (beta A_p + I_m B_p)`. Adding `sky * transmittance` to it gives
    /// `cloud_radiance` bit for bit.
    #[inline]
    pub fn own_radiance(&self, idx: usize, sun_color: f32, albedo: f32, ambient: f32) -> f32 {
        sun_color * (albedo * self.sun[idx] + ambient * self.ambient[idx])
    }

    /// [`CloudTerms::cloud_radiance`] of every covered pixel, in front of `sky` (one value per
    /// pixel), into `out`: for a search that tries many air extinctions with the rest fixed and
    /// then needs only [`seen_through_air`] per pixel and try.
    pub fn cloud_radiances_into(
        &self,
        sun_color: f32,
        albedo: f32,
        ambient: f32,
        sky: &[f32],
        out: &mut Vec<f32>,
    ) {
        out.clear();
        out.extend(
            sky.iter()
                .enumerate()
                .map(|(idx, &sky)| self.cloud_radiance(idx, sun_color, albedo, ambient, sky)),
        );
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        4 * (self.sun.len() + self.ambient.len() + self.transmittance.len())
    }
}

/// Eq. 4 in f32: the cloud radiance `cloud` seen through air of transmittance
/// `air_transmittance` in front of `sky`, as [`CloudTerms::seen_radiance`] computes it.
#[inline]
pub fn seen_through_air(cloud: f32, sky: f32, air_transmittance: f32) -> f32 {
    sky + (cloud - sky) * air_transmittance
}

/// Settings of the evaluator (each shortcut can be switched off to measure it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvaluatorConfig {
    /// Stop a ray's sum at [`EARLY_EXIT_TRANSMITTANCE`].
    pub early_exit: bool,
    /// Let a search read the sun term between extinctions from a [`TermPanel`] (interpolation
    /// in the extinction) rather than sum every sample again; `false` sums every time.
    pub interpolate_extinction: bool,
}

impl Default for EvaluatorConfig {
    fn default() -> Self {
        Self {
            early_exit: true,
            interpolate_extinction: true,
        }
    }
}

/// The sun term `A_p(kappa)` of every covered pixel at equally spaced nodes of one extinction
/// interval `[lo, hi]`, from which [`Evaluator::terms_from_panel`] interpolates it anywhere
/// inside (barycentric Lagrange interpolation).
///
/// `A_p(kappa) = sum_i m_i e^(-kappa a_i) phi(kappa q_i)` is a sum of decaying exponentials whose
/// rates `a_i` matter only up to about `16 / lo` (past it a sample's weight is below 1e-7), so on
/// an interval with `hi / lo = r` each is, in the scaled variable, `e^(-x)` over a width of at
/// most about `16 (r - 1)`, and the interpolation error falls like `(4 (r - 1))^n / n!` with the
/// number of nodes n. Equally spaced nodes (rather than Chebyshev's) let one pass over the
/// samples give every node ([`Evaluator::panel`]). Measured on the paper-scale case against the
/// exact sum (worst over the pixels and 17 extinctions per interval, relative to the larger of
/// the term and 1e-3 of the image's largest): [`PANEL_RATIO`] 1.25 with [`PANEL_NODES`] 7 nodes
/// gives 3.0e-6 on [0.41, 0.51], 3.5e-6 on [0.51, 0.64] and 2.4e-7 on [0.044, 0.055]; most of
/// that is the early exit of the exact sum, which moves with the extinction, the rest the f32 the
/// terms are stored in (1.2e-7). Seven Chebyshev-Lobatto nodes, each summed on its own, gave
/// 8.7e-6 and 1.3e-7 on the first and the last.
#[derive(Clone, Debug, PartialEq)]
pub struct TermPanel {
    lo: f64,
    hi: f64,
    nodes: Vec<f64>,
    /// Barycentric weights of the nodes.
    weights: Vec<f64>,
    /// `A_p` at the nodes, pixel after pixel (`nodes.len()` values each).
    values: Vec<f32>,
}

/// Nodes of a [`TermPanel`] made by a search.
pub const PANEL_NODES: usize = 7;

/// The most nodes [`Evaluator::panel`] takes.
pub const MAX_PANEL_NODES: usize = 16;

/// Ratio of the ends of the extinction intervals a search covers with [`TermPanel`]s.
pub const PANEL_RATIO: f64 = 1.25;

impl TermPanel {
    /// The interval `[lo, hi]` covered.
    pub fn interval(&self) -> (f64, f64) {
        (self.lo, self.hi)
    }

    /// Whether `extinction` lies in the interval.
    pub fn contains(&self, extinction: f64) -> bool {
        (self.lo..=self.hi).contains(&extinction)
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        4 * self.values.len() + 16 * self.nodes.len()
    }

    /// The normalised barycentric coefficients at `extinction`: the interpolant is
    /// `sum_j coefficient_j * value_j`.
    fn coefficients(&self, extinction: f64) -> Vec<f64> {
        if let Some(exact) = self.nodes.iter().position(|&node| node == extinction) {
            let mut coefficients = vec![0.0; self.nodes.len()];
            coefficients[exact] = 1.0;
            return coefficients;
        }
        let raw: Vec<f64> = self
            .nodes
            .iter()
            .zip(&self.weights)
            .map(|(&node, &weight)| weight / (extinction - node))
            .collect();
        let total: f64 = raw.iter().sum();
        raw.into_iter().map(|c| c / total).collect()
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

    /// The sun term of every covered pixel at `nodes` equally spaced nodes of `[lo, hi]` (both
    /// ends included; 2 to [`MAX_PANEL_NODES`] nodes; `0 < lo < hi`), for
    /// [`Evaluator::terms_from_panel`].
    ///
    /// Equal spacing lets one pass over each pixel's samples give every node's sum: at node
    /// `kappa_j = lo + j delta` a sample's weight `e^(-kappa_j x)` is `e^(-lo x) (e^(-delta x))^j`,
    /// two exponentials a sample for all the nodes instead of one a node. Each sum runs to the
    /// early exit of `lo`, the smallest extinction, which every node's own would stop before.
    ///
    /// # Panics
    /// When `lo <= 0`, `lo >= hi`, either is not finite, or `nodes` is outside
    /// `2..=MAX_PANEL_NODES`: the caller picks the interval.
    pub fn panel(&self, lo: f64, hi: f64, nodes: usize) -> TermPanel {
        assert!(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi);
        assert!((2..=MAX_PANEL_NODES).contains(&nodes));
        let last = nodes - 1;
        let spacing = (hi - lo) / last as f64;
        let node_values: Vec<f64> = (0..nodes)
            .map(|j| {
                if j == last {
                    hi
                } else {
                    lo + spacing * j as f64
                }
            })
            .collect();
        // Barycentric weights of equally spaced nodes: (-1)^j binomial(last, j).
        let mut binomial = 1.0f64;
        let weights = (0..nodes)
            .map(|j| {
                if j > 0 {
                    binomial = binomial * (last + 1 - j) as f64 / j as f64;
                }
                if j % 2 == 0 { binomial } else { -binomial }
            })
            .collect();
        let mut values = vec![0.0f32; self.len() * nodes];
        let early_exit = self.config.early_exit;
        values
            .par_chunks_mut(nodes)
            .enumerate()
            .with_min_len(64)
            .for_each(|(idx, out)| {
                sun_terms_at_nodes(
                    self.samples,
                    self.cloud_index(idx),
                    &node_values,
                    spacing,
                    early_exit,
                    out,
                );
            });
        TermPanel {
            lo,
            hi,
            nodes: node_values,
            weights,
            values,
        }
    }

    /// [`Evaluator::terms`] with the sun term interpolated from `panel` (made by this evaluator's
    /// [`Evaluator::panel`]) and the other terms exact; `extinction` outside the panel's interval
    /// falls back to [`Evaluator::terms`].
    pub fn terms_from_panel(&self, panel: &TermPanel, extinction: f64) -> CloudTerms {
        let nodes = panel.nodes.len();
        if !panel.contains(extinction) || panel.values.len() != self.len() * nodes {
            return self.terms(extinction);
        }
        let coefficients = panel.coefficients(extinction);
        let mut terms = self.closed_form_terms(extinction);
        terms
            .sun
            .par_iter_mut()
            .zip(panel.values.par_chunks(nodes))
            .with_min_len(256)
            .for_each(|(sun, values)| {
                let mut sum = 0.0f64;
                for (&c, &v) in coefficients.iter().zip(values) {
                    sum += c * f64::from(v);
                }
                *sun = sum as f32;
            });
        terms
    }

    /// [`CloudTerms`] at `extinction` with the exact ambient and transmittance terms and the sun
    /// term still 0.
    fn closed_form_terms(&self, extinction: f64) -> CloudTerms {
        let n = self.len();
        let mut terms = CloudTerms {
            extinction,
            sun: vec![0.0; n],
            ambient: vec![0.0; n],
            transmittance: vec![0.0; n],
        };
        terms
            .ambient
            .par_iter_mut()
            .zip(terms.transmittance.par_iter_mut())
            .enumerate()
            .with_min_len(2048)
            .for_each(|(idx, (ambient, transmittance))| {
                let view_depth = self.samples.view_depths()[self.cloud_index(idx)];
                let (a, t) = ambient_and_transmittance(extinction, view_depth);
                (*ambient, *transmittance) = (a as f32, t as f32);
            });
        terms
    }

    /// The terms of eq. 1 of covered pixel `idx` at `extinction`, in f64 as [`crate::ray_terms`]
    /// gives them for a marched ray (the view depth is the whole ray's).
    pub fn ray_terms(&self, idx: usize, extinction: f64) -> RayTerms {
        let cloud_idx = self.cloud_index(idx);
        let view_depth = self.samples.view_depths()[cloud_idx];
        let (ambient, transmittance) = ambient_and_transmittance(extinction, view_depth);
        RayTerms {
            sun: sun_term(self.samples, cloud_idx, extinction, self.config.early_exit),
            ambient,
            transmittance,
            view_depth,
        }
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
                let (a, t) = ambient_and_transmittance(extinction, view_depth);
                (*ambient, *transmittance) = (a as f32, t as f32);
            });
        terms
    }
}

/// `integral rho e^(-kappa tau) e^(-kappa tau_s) dt` of one cloud pixel from its samples: the
/// quadrature `sum mass e^(-kappa path_depth)`, one `exp` per sample, stopped once the view depth
/// (the running sum of the masses) passes the early-exit bound.
#[inline]
fn sun_term(samples: &ViewSamples, cloud_idx: usize, extinction: f64, early_exit: bool) -> f64 {
    let (mass, path_depth) = samples.samples(cloud_idx);
    // Past this view depth the transmittance is below the early-exit bound.
    let depth_limit = if early_exit && extinction > 0.0 {
        -EARLY_EXIT_TRANSMITTANCE.ln() / extinction
    } else {
        f64::INFINITY
    };
    let mut view_depth = 0.0f64;
    let mut sum = 0.0f64;
    for (&m, &x) in mass.iter().zip(path_depth) {
        let m = f64::from(m);
        sum += m * (-extinction * f64::from(x)).exp();
        view_depth += m;
        if view_depth > depth_limit {
            break;
        }
    }
    sum
}

/// [`sun_term`] of one cloud pixel at every one of the equally spaced `nodes` (`spacing`
/// apart, the first the smallest and positive), into `out`, in one pass over its samples.
///
/// Per sample the weight at the first node comes from `exp`, the others by multiplying by
/// `e^(-spacing x)` (a relative error of a few ulp after 15 nodes).
fn sun_terms_at_nodes(
    samples: &ViewSamples,
    cloud_idx: usize,
    nodes: &[f64],
    spacing: f64,
    early_exit: bool,
    out: &mut [f32],
) {
    let (mass, path_depth) = samples.samples(cloud_idx);
    let n = nodes.len();
    let lo = nodes[0];
    let depth_limit = if early_exit {
        -EARLY_EXIT_TRANSMITTANCE.ln() / lo
    } else {
        f64::INFINITY
    };
    let mut sums = [0.0f64; MAX_PANEL_NODES];
    let mut view_depth = 0.0f64;
    for (&m, &x) in mass.iter().zip(path_depth) {
        let (m, x) = (f64::from(m), f64::from(x));
        let ratio = (-spacing * x).exp();
        let mut weight = m * (-lo * x).exp();
        for sum in sums.iter_mut().take(n) {
            *sum += weight;
            weight *= ratio;
        }
        view_depth += m;
        if view_depth > depth_limit {
            break;
        }
    }
    for (value, &sum) in out.iter_mut().zip(&sums) {
        *value = sum as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficients_reproduce_a_polynomial_of_the_panel_degree() {
        let nodes = 5;
        let (lo, hi) = (0.3, 0.7);
        let centre = 0.5 * (lo + hi);
        let half = 0.5 * (hi - lo);
        let node_values: Vec<f64> = (0..nodes)
            .map(|j| centre - half * (std::f64::consts::PI * j as f64 / 4.0).cos())
            .collect();
        let polynomial = |x: f64| 2.0 - 3.0 * x + 0.5 * x.powi(3) + 1.5 * x.powi(4);
        let panel = TermPanel {
            lo,
            hi,
            weights: vec![0.5, -1.0, 1.0, -1.0, 0.5],
            values: node_values.iter().map(|&x| polynomial(x) as f32).collect(),
            nodes: node_values.clone(),
        };
        for x in [0.3, 0.31, 0.45, 0.5, 0.62, 0.7, node_values[1]] {
            let c = panel.coefficients(x);
            let value: f64 = c
                .iter()
                .zip(&panel.values)
                .map(|(c, &v)| c * f64::from(v))
                .sum();
            assert!((value - polynomial(x)).abs() < 1e-6, "{x}: {value}");
        }
    }
}
