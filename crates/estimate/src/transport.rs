//! The refinement's objective: the earth mover's distance between the photo's colour histogram and
//! the render's, per channel, in sRGB code units.
//!
//! By default the render's codes are rounded as a PNG writer would, so that at the true parameters
//! the distance is 0 (measured: a search from the genetic algorithm's best lands on the truth to
//! 0.01 %). Nelder-Mead copes with the distance being piecewise constant: with thousands of
//! pixels its steps are tiny. The soft variant below is smooth but biased, and kept switchable
//! for comparison ([`TransportObjective::hard`]):
//!
//! The histograms of eq. 5 are piecewise constant in the parameters (a pixel counts only when it
//! changes bin) and their L1 distance saturates away from the optimum. Here each render pixel's
//! unrounded code value `x` spreads its unit mass uniformly over `[x - 1/2, x + 1/2]`, that is
//! linearly over the two nearest codes: the histogram the render would have under uniform
//! dither, so it moves continuously with every parameter, and its expected difference from the
//! rounded histogram is zero (rounding does not bias the optimum, as comparing sorted values
//! would, which favours parameters that squeeze the values toward code centres). The earth
//! mover's distance then grows with how far the colours are off. No pixel correspondence is
//! needed: like eq. 5 it compares distributions only.
//!
//! A photo from a camera is not the noise-free render it is compared with: sensor noise moves
//! each pixel's code at random, so the photo's histogram is the true one blurred, and a
//! noise-free render matches a blurred histogram best with parameters that widen its own (more
//! contrast, less haze). [`PhotoBlur`] blurs the render's histogram by a Gaussian before
//! comparing; with [`PhotoBlur::Fitted`] its width per channel is the photo's noise level,
//! estimated from the histograms as the width that matches best, alongside the air extinction.
//! A noise-free photo fits a width of 0, so its distance at the truth stays 0. Measured with
//! `cargo xtask validate --only jpeg --compare histograms` on seeds 1, 4 and 7 (256 x 192, about
//! 4k cloud pixels), the worst parameter error per case:
//!
//! - Gaussian noise of 2 codes alone (the noisy photo as a PNG): 19.7, 17.1 and 6.2 % without
//!   the blur, 12.3, 2.4 and 3.7 % with the fitted blur. Seed 1's extinction, albedo and ambient
//!   lie in a valley where changes of 7 to 12 % move its histograms by 0.05 codes, less than the
//!   noise moves them.
//! - The noisy photo as a JPEG of quality 85: 27, 39 and 3.6 % without the blur, 37, 35 and 23 %
//!   with it (and the refinement 3 times slower), so the blur is off by default. JPEG is not a
//!   blur: quantising the chroma removes the colour detail of the cloud and bleeds the sky's
//!   colour into it (1.5 to 3.3 codes rms per channel, most in red and blue), a change of
//!   shape that needs the compression's 8 x 8 blocks, and so the pixels' places, to be undone.
//!   A photo of the volume's own cloud is therefore compared pixel by pixel
//!   ([`crate::Comparison`]), a JPEG by 4 x 4 block means, which keep 0.6 to 0.9 codes rms of
//!   the compression (worst errors 3.0, 3.8 and 1.4 % on the same cases).

use rayon::prelude::*;
use std::sync::LazyLock;

use cloudfit_histogram::ChannelHistogram;
use cloudfit_integrator::CloudTerms;

/// Entries of the encoding table over linear [0, 1].
const TABLE_SIZE: usize = 1 << 16;

/// The sRGB transfer function in code units (0..255, not rounded), sampled for interpolation.
static ENCODE_TABLE: LazyLock<Vec<f32>> = LazyLock::new(|| {
    (0..=TABLE_SIZE)
        .map(|i| (255.0 * encode_exact(i as f64 / TABLE_SIZE as f64)) as f32)
        .collect()
});

/// The sRGB transfer function of `linear` clamped to [0, 1], in [0, 1], exact.
pub(crate) fn encode_exact(linear: f64) -> f64 {
    let c = linear.clamp(0.0, 1.0);
    if c < 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// `255 * sRGB(linear)` clamped to [0, 255], unrounded, by linear interpolation in a table (error
/// below 1e-3 code values).
#[inline]
pub fn encode_continuous(linear: f32) -> f32 {
    let table = &*ENCODE_TABLE;
    let x = linear.clamp(0.0, 1.0) * TABLE_SIZE as f32;
    let i = (x as usize).min(TABLE_SIZE - 1);
    let f = x - i as f32;
    table[i] + (table[i + 1] - table[i]) * f
}

/// How the render's histogram is blurred before it is compared with the photo's, to account for
/// the photo's noise (sensor noise, compression) that a render does not have.
///
/// The blur is a Gaussian of standard deviation `sigma` code values, applied to the render's
/// rounded codes as a discrete kernel: a code `b` spreads over `b + d` with weight
/// `Phi((d + 1/2) / sigma) - Phi((d - 1/2) / sigma)`, what rounding `b + n` gives for Gaussian
/// `n`; what falls below 0 or above 255 stays at 0 or 255, as a clipped sensor value would, and
/// what the render itself clips to 0 or 255 stays there (it lies past the end by an unknown
/// amount). A `sigma` of 0 leaves the histogram as it is.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum PhotoBlur {
    /// No blur: the photo is taken to be noise-free (a lossless image of a render).
    None,
    /// A known noise level: `sigma` per channel, in code values (clamped to
    /// [0, [`MAX_BLUR_SIGMA`]]).
    Fixed([f64; 3]),
    /// The noise level estimated from the photo: per channel, the `sigma` in `[0, max]` (code
    /// values, at most [`MAX_BLUR_SIGMA`]) that minimises the distance, searched with the air
    /// extinction (golden-section search to 0.01 codes, and `sigma = 0` itself).
    Fitted {
        /// Largest noise level searched, in code values.
        max: f64,
    },
}

/// Largest blur standard deviation [`PhotoBlur`] applies, in code values.
pub const MAX_BLUR_SIGMA: f64 = 8.0;

/// A fitted blur up to 6 code values (three times the noise of a typical camera photo).
pub const FITTED_PHOTO_BLUR: PhotoBlur = PhotoBlur::Fitted { max: 6.0 };

/// Half-width, in codes, of the blur kernel: the Gaussian's mass beyond `5 sigma` (3e-7) is
/// dropped, and `5 * MAX_BLUR_SIGMA + 1` offsets either side suffice.
const BLUR_RADIUS: usize = 41;

/// The standard normal distribution function, by the complementary error function of Numerical
/// Recipes' Chebyshev fit (`erfc`, relative error below 1.2e-7 everywhere).
fn normal_cdf(x: f64) -> f64 {
    let z = x.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let erfc = t * poly.exp();
    if x >= 0.0 {
        1.0 - 0.5 * erfc
    } else {
        0.5 * erfc
    }
}

/// The earth mover's distance between `target` (a normalised cumulative histogram at codes
/// 0..=254) and the histogram `cdf` (cumulative, normalised, at codes 0..=254) blurred by a
/// Gaussian of `sigma` code values as [`PhotoBlur`] describes.
fn blurred_distance(cdf: &[f64; 255], target: &[f64], sigma: f64) -> f64 {
    let sigma = sigma.clamp(0.0, MAX_BLUR_SIGMA);
    let radius = ((5.0 * sigma).ceil() as usize + 1).min(BLUR_RADIUS);
    if sigma < 1e-3 || radius == 0 {
        return cdf.iter().zip(target).map(|(a, b)| (a - b).abs()).sum();
    }
    // weight[radius + d]: the probability that the noise rounds to offset d.
    let mut weight = [0.0f64; 2 * BLUR_RADIUS + 1];
    let mut below = normal_cdf((-(radius as f64) - 0.5) / sigma);
    for (i, w) in weight[..=2 * radius].iter_mut().enumerate() {
        let upper = normal_cdf((i as f64 - radius as f64 + 0.5) / sigma);
        *w = upper - below;
        below = upper;
    }
    // The mass beyond the kernel's ends, split evenly between them (3e-7 at most).
    let lost = 0.5 * (1.0 - weight[..=2 * radius].iter().sum::<f64>());
    weight[0] += lost;
    weight[2 * radius] += lost;
    // What lies at code 0 or 255 was clipped (by an unknown amount, most often more than the
    // noise) and stays there; the codes between spread: P(code <= k) = P(0) + sum_d weight(d)
    // P(0 < b <= k - d).
    let clipped_low = cdf[0];
    let between = |j: isize| -> f64 {
        if j < 1 {
            0.0
        } else {
            cdf[(j as usize).min(254)] - clipped_low
        }
    };
    let mut distance = 0.0;
    for (k, &t) in target.iter().enumerate().take(255) {
        let mut blurred = clipped_low;
        for (i, &w) in weight[..=2 * radius].iter().enumerate() {
            blurred += w * between(k as isize + radius as isize - i as isize);
        }
        distance += (blurred - t).abs();
    }
    distance
}

/// The photo's quantiles and the sky behind each compared render pixel, per channel.
#[derive(Clone, Debug)]
pub struct TransportObjective {
    /// For each channel, the photo's normalised cumulative histogram at codes 0..=255.
    target_cdf: [Vec<f64>; 3],
    /// Sky radiance behind each compared render pixel, per channel.
    sky: [Vec<f32>; 3],
    sun_color: [f64; 3],
    air_distance: f64,
    air_max: f64,
    /// Bin rounded codes instead of spreading each pixel over its two nearest codes.
    pub hard: bool,
    /// Let each channel's sky level float by [`SKY_LEVEL_RANGE`] (for a sky read from an 8-bit
    /// photo, known only to within half a code).
    pub fit_sky_level: bool,
    /// How the render's histogram is blurred for the photo's noise ([`PhotoBlur::None`] unless
    /// set; see the module's notes for what [`FITTED_PHOTO_BLUR`] does and does not fix).
    pub blur: PhotoBlur,
    /// The air search's scan (steps of 0.1) bins only every k-th pixel, at least this many,
    /// before the golden-section search on all of them; 0 scans on every pixel.
    pub air_scan_pixels: usize,
    /// After a scan on a subset, a golden-section search on the same subset narrows the
    /// bracket to [`NARROWING_HALF_WIDTH`] on either side of its best before the search on
    /// every pixel (which goes back to the wide bracket if it ends at a narrowed end).
    pub air_narrowing: bool,
}

/// Width to which the subset's golden-section search brackets the air extinction when
/// [`TransportObjective::air_narrowing`] is on.
pub const NARROWING_TOLERANCE: f64 = 1e-3;

/// Half-width of the bracket that the subset's search leaves for the search on every pixel.
pub const NARROWING_HALF_WIDTH: f64 = 0.01;

/// Width to which [`TransportObjective::best_air`]'s golden-section search brackets the air
/// extinction: finer costs histograms in every step and moves no estimate beyond the search's
/// own error (docs/PERFORMANCE.md).
pub const AIR_TOLERANCE: f64 = 1e-5;

/// For the air searches' tests: `n` pixels of random cloud terms (seeded) in front of a sky that
/// ramps from 0.1 to 0.6.
#[cfg(test)]
pub(crate) fn air_search_case(seed: u64, n: usize) -> (CloudTerms, Vec<f32>) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut draw = || -> Vec<f32> { (0..n).map(|_| rng.random_range(0.0..1.0)).collect() };
    let terms = CloudTerms {
        extinction: 0.5,
        sun: draw(),
        ambient: draw(),
        transmittance: draw(),
    };
    let sky = (0..n).map(|i| 0.1 + 0.5 * i as f32 / n as f32).collect();
    (terms, sky)
}

/// Width to which [`TransportObjective::best_air`] brackets the sky's relative level when
/// [`TransportObjective::fit_sky_level`] lets it float: an 8-bit sky fixes its level only to
/// about 0.5 %, so a finer bracket buys nothing.
pub const SKY_LEVEL_TOLERANCE: f64 = 1e-4;

/// From this many pixels on, [`TransportObjective`] bins a histogram in two halves in parallel.
const PARALLEL_BINNING_PIXELS: usize = 8192;

/// The default of [`TransportObjective::air_scan_pixels`] (the refinement's scan): the scan
/// only brackets the air, so a subset of the cloud pixels finds the same bracket for less
/// (docs/PERFORMANCE.md has the timings).
pub const AIR_SCAN_PIXELS: usize = 4000;

/// The default of the genetic search's [`crate::AirSearch::scan_pixels`], which only has to find
/// the refinement's basin, so fewer pixels than the refinement's scan suffice
/// (docs/PERFORMANCE.md has the timings).
pub const GA_AIR_SCAN_PIXELS: usize = 2000;

/// The counts of `n` pixels that `bin(first, last, counts)` bins into four interleaved
/// histograms: from [`PARALLEL_BINNING_PIXELS`] on in two halves at once, since the three
/// channels alone would keep two cores busy only two thirds of the time. Integer counts, so the
/// sum does not depend on the split.
fn count_in_halves(
    n: usize,
    bin: impl Fn(usize, usize, &mut [[u32; 256]; 4]) + Sync,
) -> [[u32; 256]; 4] {
    let mut counts = [[0u32; 256]; 4];
    if n >= PARALLEL_BINNING_PIXELS {
        let mut upper = [[0u32; 256]; 4];
        rayon::join(|| bin(0, n / 2, &mut counts), || bin(n / 2, n, &mut upper));
        for (total, half) in counts.iter_mut().zip(&upper) {
            for (t, h) in total.iter_mut().zip(half) {
                *t += h;
            }
        }
    } else {
        bin(0, n, &mut counts);
    }
    counts
}

/// The normalised cumulative histogram at codes 0..=254 of `n` pixels binned into four
/// interleaved histograms.
fn cumulative_of(counts: &[[u32; 256]; 4], n: usize) -> [f64; 255] {
    let n = n.max(1) as f64;
    let mut cdf = [0.0f64; 255];
    let mut cumulative = 0u64;
    for (code, c) in cdf.iter_mut().enumerate() {
        cumulative += counts.iter().map(|h| u64::from(h[code])).sum::<u64>();
        *c = cumulative as f64 / n;
    }
    cdf
}

/// How far, relatively, [`TransportObjective::fit_sky_level`] lets the sky's level move.
pub const SKY_LEVEL_RANGE: f64 = 0.015;

/// Golden-section search for the minimum of `f` on `[lo, hi]` to width `tolerance`; returns the
/// best point seen and its value.
pub(crate) fn golden(
    mut lo: f64,
    mut hi: f64,
    tolerance: f64,
    mut f: impl FnMut(f64) -> f64,
) -> (f64, f64) {
    let ratio = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = hi - ratio * (hi - lo);
    let mut x2 = lo + ratio * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    while hi - lo > tolerance {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - ratio * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + ratio * (hi - lo);
            f2 = f(x2);
        }
    }
    if f1 <= f2 { (x1, f1) } else { (x2, f2) }
}

impl TransportObjective {
    /// Builds the objective for render pixels with skies `sky`, against the photo's histograms.
    pub fn new(
        target: &[ChannelHistogram; 3],
        sky: [Vec<f32>; 3],
        sun_color: [f64; 3],
        air_distance: f64,
        air_max: f64,
    ) -> Self {
        let target_cdf = [0, 1, 2].map(|c| {
            let total = f64::from(target[c].total().max(1));
            let mut cumulative = 0.0;
            target[c]
                .counts()
                .iter()
                .map(|&count| {
                    cumulative += f64::from(count);
                    cumulative / total
                })
                .collect()
        });
        Self {
            target_cdf,
            sky,
            sun_color,
            air_distance,
            air_max,
            hard: true,
            fit_sky_level: false,
            blur: PhotoBlur::None,
            air_scan_pixels: AIR_SCAN_PIXELS,
            air_narrowing: true,
        }
    }

    /// Every how many pixels the air scan bins one, for `n` pixels.
    fn air_scan_stride(&self, n: usize) -> usize {
        crate::objective::scan_stride(n, self.air_scan_pixels)
    }

    /// The earth mover's distance, in code values, between the photo's histogram and the
    /// render's soft histogram, for one channel at one air extinction. `scratch` holds the soft
    /// histogram (257 entries, reused).
    pub fn channel_distance(
        &self,
        terms: &CloudTerms,
        albedo: f64,
        ambient: f64,
        channel: usize,
        air_extinction: f64,
        scratch: &mut Vec<f32>,
    ) -> f64 {
        self.channel_distance_scaled(
            terms,
            albedo,
            ambient,
            channel,
            air_extinction,
            1.0,
            scratch,
        )
    }

    /// [`TransportObjective::channel_distance`] with the sky's radiance multiplied by
    /// `sky_scale`.
    #[allow(clippy::too_many_arguments)]
    pub fn channel_distance_scaled(
        &self,
        terms: &CloudTerms,
        albedo: f64,
        ambient: f64,
        channel: usize,
        air_extinction: f64,
        sky_scale: f64,
        scratch: &mut Vec<f32>,
    ) -> f64 {
        let cdf = self.render_cdf(
            terms,
            albedo,
            ambient,
            channel,
            air_extinction,
            sky_scale,
            scratch,
        );
        self.blurred_channel_distance(&cdf, channel).0
    }

    /// The distance of one channel's cumulative render histogram `cdf` from the photo's under
    /// [`TransportObjective::blur`], and the blur's width (in code values) that gives it.
    fn blurred_channel_distance(&self, cdf: &[f64; 255], channel: usize) -> (f64, f64) {
        let target = &self.target_cdf[channel];
        match self.blur {
            PhotoBlur::None => (blurred_distance(cdf, target, 0.0), 0.0),
            PhotoBlur::Fixed(sigma) => {
                let sigma = sigma[channel].clamp(0.0, MAX_BLUR_SIGMA);
                (blurred_distance(cdf, target, sigma), sigma)
            }
            PhotoBlur::Fitted { max } => {
                let max = max.clamp(0.0, MAX_BLUR_SIGMA);
                let sharp = blurred_distance(cdf, target, 0.0);
                let (sigma, blurred) =
                    golden(0.0, max, 1e-2, |sigma| blurred_distance(cdf, target, sigma));
                if blurred < sharp {
                    (blurred, sigma)
                } else {
                    (sharp, 0.0)
                }
            }
        }
    }

    /// The render's normalised cumulative histogram of one channel at codes 0..=254.
    #[allow(clippy::too_many_arguments)]
    fn render_cdf(
        &self,
        terms: &CloudTerms,
        albedo: f64,
        ambient: f64,
        channel: usize,
        air_extinction: f64,
        sky_scale: f64,
        scratch: &mut Vec<f32>,
    ) -> [f64; 255] {
        let sky_scale = sky_scale as f32;
        let sky = &self.sky[channel];
        let sun = self.sun_color[channel] as f32;
        let (albedo, ambient) = (albedo as f32, ambient as f32);
        let air = (-air_extinction * self.air_distance).exp() as f32;
        let n = sky.len().max(1) as f64;
        let mut cdf = [0.0f64; 255];
        if self.hard {
            // Integer counts in four interleaved histograms: consecutive pixels often fall in
            // the same bin, and one histogram would make each count wait for the previous one.
            let mut counts = [[0u32; 256]; 4];
            for (i, &sky) in sky.iter().enumerate() {
                let linear = terms.seen_radiance(i, sun, albedo, ambient, sky * sky_scale, air);
                counts[i & 3][usize::from(cloudfit_histogram::srgb_code(linear))] += 1;
            }
            return cumulative_of(&counts, sky.len());
        }
        scratch.clear();
        scratch.resize(257, 0.0);
        for (i, &sky) in sky.iter().enumerate() {
            let sky = sky * sky_scale;
            let linear = terms.seen_radiance(i, sun, albedo, ambient, sky, air);
            let x = encode_continuous(linear);
            let low = (x as usize).min(255);
            let frac = x - low as f32;
            scratch[low] += 1.0 - frac;
            scratch[low + 1] += frac;
        }
        // Mass past 255 stays at 255 (the clip).
        scratch[255] += scratch[256];
        let mut cumulative = 0.0f64;
        for (c, &count) in cdf.iter_mut().zip(scratch.iter()) {
            cumulative += f64::from(count);
            *c = cumulative / n;
        }
        cdf
    }

    /// [`TransportObjective::render_cdf`] with hard bins, the sky at its own level and the
    /// cloud's radiance given per pixel (the same values, bin for bin), over the pixels with
    /// skies `sky` and cloud radiances `cloud`: one channel's all, or its scan subset
    /// ([`TransportObjective::scan_subset`]).
    fn cloud_cdf(&self, sky: &[f32], cloud: &[f32], air_extinction: f64) -> [f64; 255] {
        let air = (-air_extinction * self.air_distance).exp() as f32;
        let n = sky.len().min(cloud.len());
        let bin = |first: usize, last: usize, counts: &mut [[u32; 256]; 4]| {
            let pixels = sky[first..last].iter().zip(&cloud[first..last]);
            for (i, (&sky, &cloud)) in pixels.enumerate() {
                let linear = cloudfit_integrator::seen_through_air(cloud, sky, air);
                counts[(first + i) & 3][usize::from(cloudfit_histogram::srgb_code(linear))] += 1;
            }
        };
        cumulative_of(&count_in_halves(n, bin), n)
    }

    /// Every `stride`-th pixel of one channel: its skies and `cloud`'s radiances, copied once
    /// so that each histogram of the scan reads them in order (a strided read of the whole
    /// channel costs about as much as reading all of it).
    fn scan_subset(&self, channel: usize, cloud: &[f32], stride: usize) -> (Vec<f32>, Vec<f32>) {
        self.sky[channel]
            .iter()
            .zip(cloud)
            .step_by(stride.max(1))
            .unzip()
    }

    /// [`TransportObjective::render_cdf`] with hard bins and the sky scaled by `sky_scale`, the
    /// same values bin for bin, from each pixel's own radiance `own` (the cloud's, without the
    /// sky seen through it: `sun (albedo A + ambient B)`) and the cloud's `transmittance`.
    fn scaled_cdf(
        &self,
        own: &[f32],
        transmittance: &[f32],
        channel: usize,
        air_extinction: f64,
        sky_scale: f64,
    ) -> [f64; 255] {
        let sky = &self.sky[channel];
        let sky_scale = sky_scale as f32;
        let air = (-air_extinction * self.air_distance).exp() as f32;
        let n = sky.len().min(own.len()).min(transmittance.len());
        let bin = |first: usize, last: usize, counts: &mut [[u32; 256]; 4]| {
            let pixels = sky[first..last]
                .iter()
                .zip(&own[first..last])
                .zip(&transmittance[first..last]);
            for (i, ((&sky, &own), &transmittance)) in pixels.enumerate() {
                // CloudTerms::cloud_radiance and seen_radiance, operation for operation.
                let sky = sky * sky_scale;
                let cloud = own + sky * transmittance;
                let linear = cloudfit_integrator::seen_through_air(cloud, sky, air);
                counts[(first + i) & 3][usize::from(cloudfit_histogram::srgb_code(linear))] += 1;
            }
        };
        cumulative_of(&count_in_halves(n, bin), n)
    }

    /// The blur width (code values) that one channel's distance uses at the given parameters:
    /// the photo's noise level as [`PhotoBlur::Fitted`] estimates it, the fixed one, or 0.
    pub fn channel_blur(
        &self,
        terms: &CloudTerms,
        albedo: f64,
        ambient: f64,
        channel: usize,
        air_extinction: f64,
    ) -> f64 {
        let mut scratch = Vec::with_capacity(257);
        let cdf = self.render_cdf(
            terms,
            albedo,
            ambient,
            channel,
            air_extinction,
            1.0,
            &mut scratch,
        );
        self.blurred_channel_distance(&cdf, channel).1
    }

    /// The air extinction minimising one channel's distance: a scan in steps of 0.1 over
    /// `[0, air_max]`, then golden-section search around the best step; with
    /// [`TransportObjective::fit_sky_level`], then alternately the sky's level and the air again.
    /// Returns (air, distance).
    pub fn best_air(
        &self,
        terms: &CloudTerms,
        albedo: f64,
        ambient: f64,
        channel: usize,
        scratch: &mut Vec<f32>,
    ) -> (f64, f64) {
        // The cloud's radiance at the sky's own level does not depend on the air: compute it
        // once for every try at that level.
        let cloud = crate::objective::channel_cloud_radiances(
            terms,
            self.sun_color,
            &self.sky,
            albedo,
            ambient,
            channel,
        );
        // With the sky's level free, the cloud's own radiance (the sky seen through it apart)
        // too.
        let own: Vec<f32> = if self.fit_sky_level && self.hard {
            let (sun, albedo, ambient) = (
                self.sun_color[channel] as f32,
                albedo as f32,
                ambient as f32,
            );
            (0..cloud.len())
                .map(|i| terms.own_radiance(i, sun, albedo, ambient))
                .collect()
        } else {
            Vec::new()
        };
        let mut f = |air: f64, sky_scale: f64| {
            if sky_scale == 1.0 && self.hard {
                let cdf = self.cloud_cdf(&self.sky[channel], &cloud, air);
                self.blurred_channel_distance(&cdf, channel).0
            } else if self.hard && !own.is_empty() {
                let cdf = self.scaled_cdf(&own, &terms.transmittance, channel, air, sky_scale);
                self.blurred_channel_distance(&cdf, channel).0
            } else {
                self.channel_distance_scaled(
                    terms, albedo, ambient, channel, air, sky_scale, scratch,
                )
            }
        };
        let step = 0.1;
        let n = (self.air_max / step).round() as usize;
        // The scan only has to find the bracket: with hard bins it bins a stratified subset
        // (every `stride`-th pixel, at least AIR_SCAN_PIXELS of them), and the bracket is two
        // steps wide on either side so that the subset's histogram may pick a neighbour.
        let stride = if self.hard {
            self.air_scan_stride(cloud.len())
        } else {
            1
        };
        let (scan_sky, scan_cloud) = if stride > 1 {
            self.scan_subset(channel, &cloud, stride)
        } else {
            (Vec::new(), Vec::new())
        };
        let mut scanned = (0.0, f64::INFINITY);
        for i in 0..=n {
            let air = (i as f64 * step).min(self.air_max);
            let d = if stride > 1 {
                let cdf = self.cloud_cdf(&scan_sky, &scan_cloud, air);
                self.blurred_channel_distance(&cdf, channel).0
            } else {
                f(air, 1.0)
            };
            if d < scanned.1 {
                scanned = (air, d);
            }
        }
        let bracket = |centre: f64, half: f64, lo: f64, hi: f64| {
            ((centre - half).max(lo), (centre + half).min(hi))
        };
        let half_width = if stride > 1 { 2.0 * step } else { step };
        let mut best = if stride > 1 {
            (scanned.0, f(scanned.0, 1.0))
        } else {
            scanned
        };
        let (lo, hi) = bracket(best.0, half_width, 0.0, self.air_max);
        let (air, d) = if stride > 1 && self.air_narrowing {
            // The subset's golden-section search narrows the bracket for the one on every
            // pixel; if that one ends at an end of the narrowed bracket that is not an end of
            // the wide one, the subset misled it, and it searches the wide one.
            let (near, _) = golden(lo, hi, NARROWING_TOLERANCE, |air| {
                let cdf = self.cloud_cdf(&scan_sky, &scan_cloud, air);
                self.blurred_channel_distance(&cdf, channel).0
            });
            let (narrow_lo, narrow_hi) = bracket(near, NARROWING_HALF_WIDTH, lo, hi);
            let (air, d) = golden(narrow_lo, narrow_hi, AIR_TOLERANCE, |air| f(air, 1.0));
            let at_an_end = (narrow_lo > lo && air - narrow_lo <= 2.0 * AIR_TOLERANCE)
                || (narrow_hi < hi && narrow_hi - air <= 2.0 * AIR_TOLERANCE);
            if at_an_end {
                golden(lo, hi, AIR_TOLERANCE, |air| f(air, 1.0))
            } else {
                (air, d)
            }
        } else {
            golden(lo, hi, AIR_TOLERANCE, |air| f(air, 1.0))
        };
        if d < best.1 {
            best = (air, d);
        }
        if self.fit_sky_level {
            // An 8-bit sky is known only to within half a code: let its level float by up to
            // 1.5 % and keep what matches best.
            let mut scale = 1.0;
            for _ in 0..2 {
                let (s, d) = golden(
                    1.0 - SKY_LEVEL_RANGE,
                    1.0 + SKY_LEVEL_RANGE,
                    SKY_LEVEL_TOLERANCE,
                    |s| f(best.0, s),
                );
                if d < best.1 {
                    best.1 = d;
                    scale = s;
                }
                let (lo, hi) = bracket(best.0, 0.05, 0.0, self.air_max);
                let (air, d) = golden(lo, hi, AIR_TOLERANCE, |air| f(air, scale));
                if d < best.1 {
                    best = (air, d);
                }
            }
        }
        best
    }

    /// The summed distance of all channels, each at its best air extinction, and those airs.
    ///
    /// The channels are searched in parallel (each on its own; the sum is taken in channel
    /// order, so the result does not depend on the threads).
    pub fn evaluate(&self, terms: &CloudTerms, albedo: f64, ambient: f64) -> (f64, [f64; 3]) {
        let per_channel: Vec<(f64, f64)> = (0..3usize)
            .into_par_iter()
            .map(|channel| {
                let mut scratch = Vec::with_capacity(257);
                self.best_air(terms, albedo, ambient, channel, &mut scratch)
            })
            .collect();
        let mut total = 0.0;
        let mut airs = [0.0; 3];
        for (air, (a, d)) in airs.iter_mut().zip(per_channel) {
            *air = a;
            total += d;
        }
        (total, airs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn normal_cdf_matches_tabulated_values() {
        for (x, phi) in [
            (0.0, 0.5),
            (1.0, 0.841_344_746_068_543),
            (-1.959_963_984_540_054, 0.025),
            (3.0, 0.998_650_101_968_37),
            (-4.5, 3.397_673_124_730_06e-6),
        ] {
            assert!(
                (normal_cdf(x) - phi).abs() < 2e-7,
                "Phi({x}) = {}",
                normal_cdf(x)
            );
        }
    }

    /// Cloud terms whose seen radiance (albedo 1, no ambient, black sky, no air) is `linear`.
    fn terms_for(linear: &[f32]) -> CloudTerms {
        CloudTerms {
            extinction: 1.0,
            sun: linear.to_vec(),
            ambient: vec![0.0; linear.len()],
            transmittance: vec![0.0; linear.len()],
        }
    }

    /// 40k pixels at codes 80, 100, 120 and 140 (within 0.2), and the same pixels with Gaussian
    /// noise of `sigma` codes added before rounding.
    fn spread(sigma: f64) -> (Vec<f32>, [ChannelHistogram; 3]) {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let decode = |code: f64| -> f64 {
            let v = code / 255.0;
            if v <= 0.04045 {
                v / 12.92
            } else {
                ((v + 0.055) / 1.055).powf(2.4)
            }
        };
        let codes: Vec<f64> = (0..40_000)
            .map(|i| 80.0 + 20.0 * (i % 4) as f64 + 0.4 * (rng.random::<f64>() - 0.5))
            .collect();
        let linear = codes.iter().map(|&c| decode(c) as f32).collect();
        let noisy: Vec<u8> = codes
            .iter()
            .map(|&c| {
                let u = 1.0 - rng.random::<f64>();
                let z =
                    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * rng.random::<f64>()).cos();
                (c + sigma * z + 0.5).floor().clamp(0.0, 255.0) as u8
            })
            .collect();
        let histogram = ChannelHistogram::from_codes(noisy.iter().copied(), 256).unwrap();
        (linear, [histogram.clone(), histogram.clone(), histogram])
    }

    fn objective(target: &[ChannelHistogram; 3], n: usize, blur: PhotoBlur) -> TransportObjective {
        let mut objective = TransportObjective::new(
            target,
            [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
            [1.0; 3],
            1.0,
            2.0,
        );
        objective.blur = blur;
        objective
    }

    #[test]
    fn the_precomputed_cloud_bins_as_the_full_render_does() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // Enough pixels to be binned in two halves in parallel.
        let n = PARALLEL_BINNING_PIXELS + 1001;
        let terms = CloudTerms {
            extinction: 0.5,
            sun: (0..n).map(|_| rng.random_range(0.0..2.0)).collect(),
            ambient: (0..n).map(|_| rng.random_range(0.0..1.5)).collect(),
            transmittance: (0..n).map(|_| rng.random_range(0.0..1.0)).collect(),
        };
        let sky: Vec<f32> = (0..n).map(|_| rng.random_range(0.05..0.9)).collect();
        let target = spread(1.0).1;
        let objective =
            TransportObjective::new(&target, [sky.clone(), sky.clone(), sky], [0.9; 3], 1.3, 2.0);
        let mut cloud = Vec::new();
        let mut scratch = Vec::new();
        for air in [0.0, 0.37, 1.2, 2.0] {
            terms.cloud_radiances_into(0.9, 0.6, 0.2, &objective.sky[1], &mut cloud);
            let fast = objective.cloud_cdf(&objective.sky[1], &cloud, air);
            let full = objective.render_cdf(&terms, 0.6, 0.2, 1, air, 1.0, &mut scratch);
            assert_eq!(fast, full, "air {air}");
            // The sky's level moved: from the cloud's own radiance and its transmittance.
            let own: Vec<f32> = (0..n)
                .map(|i| terms.own_radiance(i, 0.9, 0.6, 0.2))
                .collect();
            for scale in [0.985, 1.0, 1.0071, 1.015] {
                assert_eq!(
                    objective.scaled_cdf(&own, &terms.transmittance, 1, air, scale),
                    objective.render_cdf(&terms, 0.6, 0.2, 1, air, scale, &mut scratch),
                    "air {air} scale {scale}"
                );
            }
            // Every third pixel: the histogram of an objective that holds only those.
            let every_third = |v: &[f32]| v.iter().step_by(3).copied().collect::<Vec<f32>>();
            let sky = every_third(&objective.sky[1]);
            let thinned = TransportObjective::new(
                &target,
                [sky.clone(), sky.clone(), sky],
                [0.9; 3],
                1.3,
                2.0,
            );
            let (scan_sky, scan_cloud) = objective.scan_subset(1, &cloud, 3);
            assert_eq!(
                objective.cloud_cdf(&scan_sky, &scan_cloud, air),
                thinned.render_cdf(
                    &CloudTerms {
                        extinction: 0.5,
                        sun: every_third(&terms.sun),
                        ambient: every_third(&terms.ambient),
                        transmittance: every_third(&terms.transmittance),
                    },
                    0.6,
                    0.2,
                    1,
                    air,
                    1.0,
                    &mut scratch
                ),
                "air {air}"
            );
        }
    }

    #[test]
    fn the_air_scan_on_a_subset_finds_the_air_of_the_full_scan() {
        let n = 20_000;
        let (terms, sky) = air_search_case(11, n);
        for truth in [0.0, 0.23, 0.97, 1.64] {
            // The photo: the render at air extinction `truth`, in every channel.
            let air = (-truth * 1.3f64).exp() as f32;
            let codes: Vec<u8> = (0..n)
                .map(|i| {
                    let cloud = terms.seen_radiance(i, 0.9, 0.6, 0.2, sky[i], 1.0);
                    cloudfit_histogram::srgb_code(cloudfit_integrator::seen_through_air(
                        cloud, sky[i], air,
                    ))
                })
                .collect();
            let histogram = ChannelHistogram::from_codes(codes.iter().copied(), 256).unwrap();
            let target = [histogram.clone(), histogram.clone(), histogram];
            let mut objective = TransportObjective::new(
                &target,
                [sky.clone(), sky.clone(), sky.clone()],
                [0.9; 3],
                1.3,
                2.0,
            );
            assert!(objective.air_scan_stride(n) > 1);
            let mut scratch = Vec::new();
            // The default: the bracket narrowed on the subset first.
            let narrowed = objective.best_air(&terms, 0.6, 0.2, 0, &mut scratch);
            objective.air_narrowing = false;
            let subset = objective.best_air(&terms, 0.6, 0.2, 0, &mut scratch);
            objective.air_scan_pixels = 0;
            let every = objective.best_air(&terms, 0.6, 0.2, 0, &mut scratch);
            // All land where at most two of the 20 000 pixels sit in another bin than the
            // photo's, next to the truth.
            for found in [narrowed, subset, every] {
                assert!(found.1 <= 1e-4, "truth {truth}: {found:?}");
                assert!((found.0 - truth).abs() < 1e-3, "truth {truth}: {found:?}");
            }
        }
    }

    #[test]
    fn a_fitted_blur_keeps_a_noise_free_match_exact() {
        let (linear, target) = spread(0.0);
        let terms = terms_for(&linear);
        let objective = objective(&target, linear.len(), FITTED_PHOTO_BLUR);
        let mut scratch = Vec::new();
        let distance = objective.channel_distance(&terms, 1.0, 0.0, 0, 0.0, &mut scratch);
        // The target rounds `c + 0.5` in f64, the render its f32 radiance: a few pixels lying
        // within 1e-5 codes of a half may round the other way.
        assert!(distance < 1e-3, "distance {distance}");
        assert_eq!(objective.channel_blur(&terms, 1.0, 0.0, 0, 0.0), 0.0);
    }

    #[test]
    fn a_fitted_blur_finds_the_photo_noise() {
        let (linear, target) = spread(2.0);
        let terms = terms_for(&linear);
        let mut scratch = Vec::new();
        let sharp = objective(&target, linear.len(), PhotoBlur::None).channel_distance(
            &terms,
            1.0,
            0.0,
            0,
            0.0,
            &mut scratch,
        );
        let fitted = objective(&target, linear.len(), FITTED_PHOTO_BLUR);
        let blurred = fitted.channel_distance(&terms, 1.0, 0.0, 0, 0.0, &mut scratch);
        let sigma = fitted.channel_blur(&terms, 1.0, 0.0, 0, 0.0);
        assert!((sigma - 2.0).abs() < 0.1, "sigma {sigma}");
        assert!(blurred < 0.1 * sharp, "blurred {blurred}, sharp {sharp}");
        let fixed = objective(&target, linear.len(), PhotoBlur::Fixed([sigma; 3]))
            .channel_distance(&terms, 1.0, 0.0, 0, 0.0, &mut scratch);
        assert!((fixed - blurred).abs() < 1e-12);
    }

    #[test]
    fn the_blur_keeps_the_mass_at_the_clip() {
        // Every pixel at code 255 (or 0) stays there however wide the blur.
        let mut cdf = [0.0; 255];
        let mut target = vec![0.0; 256];
        assert!(blurred_distance(&cdf, &target, 3.0) < 1e-12);
        cdf = [1.0; 255];
        target = vec![1.0; 256];
        assert!(blurred_distance(&cdf, &target, 3.0) < 1e-12);
        // One code blurred is the discrete Gaussian around it; what the render clips stays.
        let mut one = [0.0; 255];
        one[100..].fill(1.0);
        let expected: Vec<f64> = (0..255)
            .map(|k| normal_cdf((k as f64 - 100.0 + 0.5) / 2.0))
            .collect();
        assert!(blurred_distance(&one, &expected, 2.0) < 1e-5);
    }
}
