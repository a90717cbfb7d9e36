//! The search by pixels: the photo matched pixel by pixel (the pixel fit of [`crate::sun`]),
//! for a photo of the volume's own cloud.

use std::time::Instant;

use cloudfit_histogram::ChannelHistogram;
use cloudfit_integrator::Params;

use super::{Compared, HistoryEntry, Phase, PhotoFacts, Range, SearchConfig, SearchResult, sky_of};
use crate::pixel_rays::PixelEvaluator;
use crate::{EstimateError, Metric, Objective};

/// The ranges the pixel fit keeps to under `config` and `facts`, with the air's extinction
/// turned into optical depth over `air_distance`.
pub(crate) fn fit_ranges(
    config: &SearchConfig,
    facts: &PhotoFacts,
    air_distance: f64,
) -> crate::FitRanges {
    let air = config.ranges.air_extinction;
    crate::FitRanges {
        extinction: config.ranges.extinction,
        albedo: config.ranges.albedo,
        ambient: config.ranges.ambient,
        air_depth: Range::new(air.min * air_distance, air.max * air_distance),
        sky_scale: sky_scale_range(facts.fit_sky_level && facts.pixel_block <= 1),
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
/// channel's air extinction (and sky scale, with [`PhotoFacts::fit_sky_level`]) by least
/// squares in closed form, over at most [`crate::SunSearchConfig::final_pixels`] of the photo's
/// unclipped cloud pixels that the compared samples hold (block means when
/// [`PhotoFacts::pixel_block`] says so); eq. 5 is reported over those pixels.
///
/// `photo` is the photo's linear radiance over the whole image, `photo_mask` its cloud pixels.
///
/// # Errors
/// [`EstimateError::Input`] when too few of the photo's cloud pixels see the volume's cloud.
pub fn search_pixels(
    compared: &Compared<'_>,
    photo: &[[f32; 3]],
    photo_mask: &[bool],
    target: [ChannelHistogram; 3],
    config: &SearchConfig,
) -> Result<SearchResult, EstimateError> {
    let start = Instant::now();
    let Compared {
        samples,
        sky: sky_per_cloud_pixel,
        sun_color,
        air_distance,
        facts,
        ..
    } = *compared;
    let ranges = fit_ranges(config, &facts, air_distance);
    let sun_config = crate::SunSearchConfig {
        pixel_block: facts.pixel_block,
        ..config.tuning.sun.clone()
    };
    let (params, fit_history) = crate::sun::fit_pixels(
        samples,
        sky_per_cloud_pixel,
        photo,
        photo_mask,
        sun_color,
        air_distance,
        &ranges,
        &sun_config,
    )?;
    let objective = Objective {
        target,
        sky: sky_of(sky_per_cloud_pixel, None),
        sun_color,
        air_distance,
        air: config.air_search(),
        metric: Metric::Similarity,
    };
    let evaluator = PixelEvaluator::new(samples, config.tuning.evaluator);
    // Eq. 5 over the fitted pixels at a fit's parameters (each distinct one computed once).
    let mut known: Vec<(Params, f64, [f64; 3])> = Vec::new();
    let mut eq5 = |p: &Params| -> (f64, [f64; 3]) {
        if let Some(hit) = known.iter().find(|k| k.0 == *p) {
            return (hit.1, hit.2);
        }
        let terms = evaluator.terms(p.extinction);
        let channel = [0, 1, 2].map(|c| {
            objective.channel_similarity_at(&terms, p.albedo, p.ambient, c, p.air_extinction[c])
        });
        let similarity = channel.iter().sum::<f64>() / 3.0;
        known.push((*p, similarity, channel));
        (similarity, channel)
    };
    let history: Vec<HistoryEntry> = fit_history
        .iter()
        .enumerate()
        .map(|(i, step)| HistoryEntry {
            seconds: step.seconds,
            generation: i,
            best: eq5(&step.params).0,
            mean: f64::NAN,
            own: 1.0 / (1.0 + 255.0 * step.rms),
            phase: Phase::PixelFit,
        })
        .collect();
    let (similarity, channel_similarity) = eq5(&params);
    let seconds = start.elapsed().as_secs_f64();
    Ok(SearchResult {
        params,
        similarity,
        channel_similarity,
        history,
        generations: 0,
        stop_reason: "compared pixel by pixel: parameters from the pixel fit".into(),
        evaluations: fit_history.len(),
        distinct_extinctions: fit_history.len(),
        ga_seconds: 0.0,
        refine_seconds: seconds,
    })
}
