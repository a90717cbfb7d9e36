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

fn encode_exact(linear: f64) -> f64 {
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
        }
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
        let sky_scale = sky_scale as f32;
        let sky = &self.sky[channel];
        let sun = self.sun_color[channel] as f32;
        let (albedo, ambient) = (albedo as f32, ambient as f32);
        let air = (-air_extinction * self.air_distance).exp() as f32;
        scratch.clear();
        scratch.resize(257, 0.0);
        for (i, &sky) in sky.iter().enumerate() {
            let sky = sky * sky_scale;
            let linear = terms.seen_radiance(i, sun, albedo, ambient, sky, air);
            if self.hard {
                scratch[usize::from(cloudfit_histogram::srgb_code(linear))] += 1.0;
            } else {
                let x = encode_continuous(linear);
                let low = (x as usize).min(255);
                let frac = x - low as f32;
                scratch[low] += 1.0 - frac;
                scratch[low + 1] += frac;
            }
        }
        // Mass past 255 stays at 255 (the clip).
        scratch[255] += scratch[256];
        let n = sky.len().max(1) as f64;
        let target = &self.target_cdf[channel];
        let mut cumulative = 0.0f64;
        let mut distance = 0.0f64;
        for level in 0..255 {
            cumulative += f64::from(scratch[level]);
            distance += (cumulative / n - target[level]).abs();
        }
        distance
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
        let mut f = |air: f64, sky_scale: f64| {
            self.channel_distance_scaled(terms, albedo, ambient, channel, air, sky_scale, scratch)
        };
        let step = 0.1;
        let n = (self.air_max / step).round() as usize;
        let mut best = (0.0, f64::INFINITY);
        for i in 0..=n {
            let air = (i as f64 * step).min(self.air_max);
            let d = f(air, 1.0);
            if d < best.1 {
                best = (air, d);
            }
        }
        let bracket = |centre: f64, half: f64, lo: f64, hi: f64| {
            ((centre - half).max(lo), (centre + half).min(hi))
        };
        let (lo, hi) = bracket(best.0, step, 0.0, self.air_max);
        let (air, d) = golden(lo, hi, 1e-6, |air| f(air, 1.0));
        if d < best.1 {
            best = (air, d);
        }
        if self.fit_sky_level {
            // An 8-bit sky is known only to within half a code: let its level float by up to
            // 1.5 % and keep what matches best.
            let mut scale = 1.0;
            for _ in 0..2 {
                let (s, d) = golden(1.0 - SKY_LEVEL_RANGE, 1.0 + SKY_LEVEL_RANGE, 1e-6, |s| {
                    f(best.0, s)
                });
                if d < best.1 {
                    best.1 = d;
                    scale = s;
                }
                let (lo, hi) = bracket(best.0, 0.05, 0.0, self.air_max);
                let (air, d) = golden(lo, hi, 1e-6, |air| f(air, scale));
                if d < best.1 {
                    best = (air, d);
                }
            }
        }
        best
    }

    /// The summed distance of all channels, each at its best air extinction, and those airs.
    pub fn evaluate(&self, terms: &CloudTerms, albedo: f64, ambient: f64) -> (f64, [f64; 3]) {
        let mut scratch = Vec::with_capacity(257);
        let mut total = 0.0;
        let mut airs = [0.0; 3];
        for (channel, air) in airs.iter_mut().enumerate() {
            let (a, d) = self.best_air(terms, albedo, ambient, channel, &mut scratch);
            *air = a;
            total += d;
        }
        (total, airs)
    }
}
