//! The similarity of a parameter set to the photo, with the per-channel air search (paper
//! section 5): the part of the search that runs for every individual.

use cloudfit_histogram::{ChannelHistogram, srgb_code};
use cloudfit_integrator::{CloudTerms, seen_through_air};

/// How the air extinction kappa_s of each channel is searched.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AirSearch {
    /// Smallest value searched.
    pub min: f64,
    /// Largest value searched.
    pub max: f64,
    /// Step of the exhaustive scan (the paper: 0.1 over 0..2).
    pub step: f64,
    /// Golden-section iterations after the scan, around its best value (0: the paper's scan
    /// alone).
    pub refine_iterations: usize,
    /// With golden-section iterations to follow, the scan bins only every k-th pixel, at least
    /// this many (the golden-section search then bins all of them, on a bracket two steps wide
    /// on either side of the scan's best); 0 scans every pixel.
    pub scan_pixels: usize,
}

impl AirSearch {
    /// The paper's search: 0..2 in steps of 0.1, no refinement.
    pub const PAPER: AirSearch = AirSearch {
        min: 0.0,
        max: 2.0,
        step: 0.1,
        refine_iterations: 0,
        scan_pixels: 0,
    };

    /// The scan's values.
    fn grid(&self) -> impl Iterator<Item = f64> + '_ {
        let n = ((self.max - self.min) / self.step + 1e-9).floor() as usize;
        (0..=n).map(move |i| (self.min + i as f64 * self.step).min(self.max))
    }
}

/// The cloud's radiance (eq. 1, before the air) of every pixel of `terms` in one channel, in
/// front of that channel's `sky`: what every try of an air search passes through the air.
pub(crate) fn channel_cloud_radiances(
    terms: &CloudTerms,
    sun_color: [f64; 3],
    sky: &[Vec<f32>; 3],
    albedo: f64,
    ambient: f64,
    channel: usize,
) -> Vec<f32> {
    let mut cloud = Vec::new();
    terms.cloud_radiances_into(
        sun_color[channel] as f32,
        albedo as f32,
        ambient as f32,
        &sky[channel],
        &mut cloud,
    );
    cloud
}

/// Every how many of `n` pixels an air scan bins one, so that at least `scan_pixels` are binned
/// (1, all of them, when `scan_pixels` is 0 or `n` is under twice it).
pub(crate) fn scan_stride(n: usize, scan_pixels: usize) -> usize {
    if scan_pixels == 0 || n < 2 * scan_pixels {
        1
    } else {
        n / scan_pixels
    }
}

/// What a channel's render histogram is scored by against the photo's (higher is better).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Metric {
    /// The paper's eq. 5 term, `1 / (L1 + 1)`.
    Similarity,
    /// Minus the earth mover's distance in code values: proportional to how far the colours are
    /// off, so it keeps pointing at the optimum where eq. 5 is nearly flat.
    EarthMover,
}

/// The outcome of one parameter set: the similarity of eq. 5 with the best air extinction per
/// channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    /// Mean of the channel scores (for [`Metric::Similarity`], the similarity of eq. 5).
    pub similarity: f64,
    /// Each channel's score at its best air extinction.
    pub channel_similarity: [f64; 3],
    /// The best air extinction per channel.
    pub air_extinction: [f64; 3],
}

/// The photo's histograms and, per compared render pixel, the sky behind it: what the
/// similarity of a render needs besides the cloud terms.
#[derive(Clone, Debug)]
pub struct Objective {
    /// The photo's histogram per channel over its cloud pixels.
    pub target: [ChannelHistogram; 3],
    /// The sky radiance behind each compared render pixel, per channel.
    pub sky: [Vec<f32>; 3],
    /// Sun radiance I_l.
    pub sun_color: [f64; 3],
    /// Camera-to-cloud distance d_c.
    pub air_distance: f64,
    /// The per-channel air search.
    pub air: AirSearch,
    /// How a channel is scored.
    pub metric: Metric,
}

impl Objective {
    /// The similarity of the render with `albedo` and `ambient` on `terms`, each channel's air
    /// extinction chosen to maximise that channel's similarity.
    ///
    /// The render is never recomputed for an air value: eq. 4 is applied to the cloud radiance
    /// on the fly while binning.
    pub fn evaluate(&self, terms: &CloudTerms, albedo: f64, ambient: f64) -> Evaluation {
        let mut evaluation = Evaluation {
            similarity: 0.0,
            channel_similarity: [0.0; 3],
            air_extinction: [0.0; 3],
        };
        for channel in 0..3 {
            let (air, similarity) = self.search_channel(terms, albedo, ambient, channel);
            evaluation.air_extinction[channel] = air;
            evaluation.channel_similarity[channel] = similarity;
        }
        evaluation.similarity = evaluation.channel_similarity.iter().sum::<f64>() / 3.0;
        evaluation
    }

    /// The similarity of one channel with all parameters given.
    pub fn channel_similarity_at(
        &self,
        terms: &CloudTerms,
        albedo: f64,
        ambient: f64,
        channel: usize,
        air_extinction: f64,
    ) -> f64 {
        let mut counts = [0u32; 256];
        let cloud =
            channel_cloud_radiances(terms, self.sun_color, &self.sky, albedo, ambient, channel);
        self.channel_l1(
            &self.sky[channel],
            &cloud,
            channel,
            air_extinction,
            &mut counts,
        )
    }

    /// One channel's best similarity with the air extinction searched in `[around - half_width,
    /// around + half_width]` (within the air's range) by golden section to `tolerance`, and
    /// that air extinction; `around` itself is kept when nothing in the bracket scores higher.
    #[allow(clippy::too_many_arguments)]
    pub fn best_air_near(
        &self,
        terms: &CloudTerms,
        albedo: f64,
        ambient: f64,
        channel: usize,
        around: f64,
        half_width: f64,
        tolerance: f64,
    ) -> (f64, f64) {
        let mut counts = [0u32; 256];
        let cloud =
            channel_cloud_radiances(terms, self.sun_color, &self.sky, albedo, ambient, channel);
        let sky = &self.sky[channel];
        let mut score = |air: f64| self.channel_l1(sky, &cloud, channel, air, &mut counts);
        let at_start = (around, score(around));
        let (lo, hi) = (
            (around - half_width).max(self.air.min),
            (around + half_width).min(self.air.max),
        );
        let (air, negative) = crate::transport::golden(lo, hi, tolerance, |air| -score(air));
        if -negative > at_start.1 {
            (air, -negative)
        } else {
            at_start
        }
    }

    fn search_channel(
        &self,
        terms: &CloudTerms,
        albedo: f64,
        ambient: f64,
        channel: usize,
    ) -> (f64, f64) {
        let mut counts = [0u32; 256];
        // The cloud's radiance does not depend on the air: compute it once for every try.
        let cloud =
            channel_cloud_radiances(terms, self.sun_color, &self.sky, albedo, ambient, channel);
        let stride = if self.air.refine_iterations > 0 {
            scan_stride(self.sky[channel].len(), self.air.scan_pixels)
        } else {
            1
        };
        let sky = &self.sky[channel];
        // The scan's subset, copied once so that each of its histograms reads it in order.
        let (scan_sky, scan_cloud): (Vec<f32>, Vec<f32>) = if stride > 1 {
            sky.iter().zip(&cloud).step_by(stride).unzip()
        } else {
            (Vec::new(), Vec::new())
        };
        let mut score = |air: f64, stride: usize| {
            if stride > 1 {
                self.channel_l1(&scan_sky, &scan_cloud, channel, air, &mut counts)
            } else {
                self.channel_l1(sky, &cloud, channel, air, &mut counts)
            }
        };
        let mut best = (self.air.min, f64::NEG_INFINITY);
        for air in self.air.grid() {
            let s = score(air, stride);
            if s > best.1 {
                best = (air, s);
            }
        }
        if self.air.refine_iterations > 0 {
            // Golden-section search on the bracket around the best scanned value, for the
            // given number of iterations (each shrinks the bracket by the golden ratio).
            let half_width = if stride > 1 {
                // The scan saw a subset: its best may be a neighbour of the best on all pixels.
                best.1 = score(best.0, 1);
                2.0 * self.air.step
            } else {
                self.air.step
            };
            let (lo, hi) = (
                (best.0 - half_width).max(self.air.min),
                (best.0 + half_width).min(self.air.max),
            );
            let ratio: f64 = 0.5 * (5f64.sqrt() - 1.0);
            // The width the iterations would leave of a bracket one step on either side.
            let width = if stride > 1 {
                2.0 * self.air.step
            } else {
                hi - lo
            };
            let tolerance = width * ratio.powi(self.air.refine_iterations as i32);
            let (x, f) = crate::transport::golden(lo, hi, tolerance, |x| -score(x, 1));
            if -f > best.1 {
                best = (x, -f);
            }
        }
        best
    }

    /// One channel's score at one air extinction, over the pixels with skies `sky` and cloud
    /// radiances `cloud` (all of them, or the scan's subset).
    #[inline]
    fn channel_l1(
        &self,
        sky: &[f32],
        cloud: &[f32],
        channel: usize,
        air_extinction: f64,
        counts: &mut [u32; 256],
    ) -> f64 {
        let air = (-air_extinction * self.air_distance).exp() as f32;
        // Four interleaved histograms: consecutive pixels often fall in the same bin, and one
        // histogram would make each count wait for the previous one.
        let mut partial = [[0u32; 256]; 4];
        for (i, (&sky, &cloud)) in sky.iter().zip(cloud).enumerate() {
            partial[i & 3][usize::from(srgb_code(seen_through_air(cloud, sky, air)))] += 1;
        }
        let total = sky.len().min(cloud.len()) as u32;
        for (code, count) in counts.iter_mut().enumerate() {
            *count = partial.iter().map(|h| h[code]).sum();
        }
        let target = &self.target[channel];
        // Both histograms are over the same 256 codes and the counts sum to the pixel count.
        match self.metric {
            Metric::Similarity => target.similarity_counts(counts, total),
            Metric::EarthMover => target.emd_counts(counts, total).map(|d| -d),
        }
        .unwrap_or(f64::NEG_INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scan_on_a_subset_finds_the_air_of_the_scan_on_every_pixel() {
        let n = 12_000;
        let (terms, sky) = crate::transport::air_search_case(5, n);
        for truth in [0.0, 0.37, 1.18, 1.93] {
            let air = (-truth * 0.8f64).exp() as f32;
            let mut cloud = Vec::new();
            terms.cloud_radiances_into(0.9, 0.6, 0.2, &sky, &mut cloud);
            let histogram = ChannelHistogram::from_codes(
                cloud
                    .iter()
                    .zip(&sky)
                    .map(|(&c, &s)| srgb_code(seen_through_air(c, s, air))),
                256,
            )
            .unwrap();
            let objective = |scan_pixels: usize| Objective {
                target: [histogram.clone(), histogram.clone(), histogram.clone()],
                sky: [sky.clone(), sky.clone(), sky.clone()],
                sun_color: [0.9; 3],
                air_distance: 0.8,
                air: AirSearch {
                    refine_iterations: 8,
                    scan_pixels,
                    ..AirSearch::PAPER
                },
                metric: Metric::EarthMover,
            };
            let subset = objective(3000).search_channel(&terms, 0.6, 0.2, 0);
            let every = objective(0).search_channel(&terms, 0.6, 0.2, 0);
            // Both within the golden-section search's last bracket (0.2 * 0.618^8 = 0.004) of
            // the truth, at a distance of a few pixels' worth of code values.
            for (found, score) in [subset, every] {
                assert!((found - truth).abs() < 5e-3, "truth {truth}: {found}");
                assert!(score > -1e-2, "truth {truth}: {score}");
            }
        }
    }
}
