//! A smooth objective for the refinement: the squared Wasserstein-2 distance between the photo's
//! colour distribution and the render's, per channel, in sRGB code units.
//!
//! The histograms of eq. 5 are piecewise constant in the parameters (a pixel counts only when it
//! changes bin), which leaves the optimum flat at the scale of a few per cent. Comparing the
//! *sorted* values instead, with the render's values encoded but not rounded, gives a distance that
//! moves smoothly with every parameter and still needs no pixel correspondence: like a histogram,
//! it only compares distributions. At the true parameters it is about 1/12 (the photo's rounding).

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
    /// For each channel, the photo's code at the quantile `(i + 0.5) / n` for `i` in `0..n`,
    /// with `n` the number of compared render pixels.
    quantiles: [Vec<f32>; 3],
    /// Sky radiance behind each compared render pixel, per channel.
    sky: [Vec<f32>; 3],
    sun_color: [f64; 3],
    air_distance: f64,
    air_max: f64,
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
        let n = sky[0].len();
        let quantiles = [0, 1, 2].map(|c| photo_quantiles(&target[c], n));
        Self {
            quantiles,
            sky,
            sun_color,
            air_distance,
            air_max,
        }
    }

    /// Mean squared difference of sorted values, for one channel at one air extinction.
    pub fn channel_distance(
        &self,
        terms: &CloudTerms,
        albedo: f64,
        ambient: f64,
        channel: usize,
        air_extinction: f64,
        scratch: &mut Vec<f32>,
    ) -> f64 {
        let sky = &self.sky[channel];
        let sun = self.sun_color[channel] as f32;
        let (albedo, ambient) = (albedo as f32, ambient as f32);
        let air = (-air_extinction * self.air_distance).exp() as f32;
        scratch.clear();
        scratch.extend((0..sky.len()).map(|i| {
            let cloud = sun * (albedo * terms.sun[i] + ambient * terms.ambient[i])
                + sky[i] * terms.transmittance[i];
            encode_continuous(sky[i] + (cloud - sky[i]) * air)
        }));
        // Nearly sorted from one call to the next: the stable merge sort is near linear then.
        scratch.sort_by(f32::total_cmp);
        let q = &self.quantiles[channel];
        let sum: f64 = scratch
            .iter()
            .zip(q)
            .map(|(&v, &p)| f64::from(v - p).powi(2))
            .sum();
        sum / scratch.len().max(1) as f64
    }

    /// The air extinction minimising one channel's distance: a scan in steps of 0.1 over
    /// `[0, air_max]`, then golden-section search around the best step. Returns (air, distance).
    pub fn best_air(
        &self,
        terms: &CloudTerms,
        albedo: f64,
        ambient: f64,
        channel: usize,
        scratch: &mut Vec<f32>,
    ) -> (f64, f64) {
        let mut f = |air: f64| self.channel_distance(terms, albedo, ambient, channel, air, scratch);
        let step = 0.1;
        let n = (self.air_max / step).round() as usize;
        let mut best = (0.0, f64::INFINITY);
        for i in 0..=n {
            let air = (i as f64 * step).min(self.air_max);
            let d = f(air);
            if d < best.1 {
                best = (air, d);
            }
        }
        let (mut lo, mut hi) = ((best.0 - step).max(0.0), (best.0 + step).min(self.air_max));
        let ratio = 0.5 * (5f64.sqrt() - 1.0);
        let mut x1 = hi - ratio * (hi - lo);
        let mut x2 = lo + ratio * (hi - lo);
        let (mut f1, mut f2) = (f(x1), f(x2));
        while hi - lo > 1e-6 {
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
        for (x, d) in [(x1, f1), (x2, f2)] {
            if d < best.1 {
                best = (x, d);
            }
        }
        best
    }

    /// The summed distance of all channels, each at its best air extinction, and those airs.
    pub fn evaluate(&self, terms: &CloudTerms, albedo: f64, ambient: f64) -> (f64, [f64; 3]) {
        let mut scratch = Vec::with_capacity(self.sky[0].len());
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

/// The photo's code at quantiles `(i + 0.5) / n`, `i` in `0..n`.
fn photo_quantiles(histogram: &ChannelHistogram, n: usize) -> Vec<f32> {
    let counts = histogram.counts();
    let total = f64::from(histogram.total().max(1));
    let mut out = Vec::with_capacity(n);
    let mut level = 0usize;
    let mut cumulative = f64::from(counts[0]);
    for i in 0..n {
        let u = (i as f64 + 0.5) / n as f64 * total;
        while cumulative < u && level + 1 < counts.len() {
            level += 1;
            cumulative += f64::from(counts[level]);
        }
        out.push(level as f32);
    }
    out
}
