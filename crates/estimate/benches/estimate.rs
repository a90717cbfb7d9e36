//! Benchmarks of the estimate's search pieces at the paper's scale (the procedural cumulus on a
//! 280 x 100 x 186 grid, 640 x 480 pixels): the evaluator's terms for a new extinction, one
//! individual of the genetic search with a cached extinction (its air search on histograms, the
//! paper's and the default search's), one refinement step's air search, the pixel fit, and a sun
//! search over a few directions.

use std::hint::black_box;

use cloudfit_estimate::{
    AirSearch, FitRanges, Metric, Objective, PrecomputeConfig, Range, SearchConfig, Stage,
    SunSearchConfig, SynthSpec, estimate_sun, search_pixels, synth_case,
    transport::TransportObjective,
};
use cloudfit_histogram::{ChannelHistogram, srgb_decode};
use cloudfit_integrator::{Evaluator, EvaluatorConfig, Params};
use cloudfit_lightpath::ViewConfig;
use cloudfit_scene::SkySpec;
use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;

fn benches(c: &mut Criterion) {
    let truth = Params {
        extinction: 0.4237,
        albedo: 0.6113,
        ambient: 0.1781,
        air_extinction: [0.3512, 0.6227, 1.1349],
    };
    let case = synth_case(&SynthSpec {
        seed: 11,
        dims: [280, 100, 186],
        width: 640,
        height: 480,
        sun_direction: DVec3::new(0.45, 0.8, -0.4).normalize(),
        sun_color: [1.0, 0.96, 0.9],
        sky: SkySpec::Constant([0.3, 0.5, 0.85]),
        truth,
    })
    .expect("the synthetic case renders");
    let spec = &case.spec;
    let config = PrecomputeConfig::default();
    let sky = case.scene.sky.to_sky().expect("a constant sky");
    let stage = Stage::new(&case.scene, spec.width, spec.height, sky, &config).expect("stage");
    let sun = stage
        .sun_depth(spec.sun_direction, &config.sun)
        .expect("sun depth");
    let samples = stage.view_samples(&sun, &config.view).expect("samples");
    let sky_image = stage.sky_image();
    let sky_per_cloud: Vec<[f32; 3]> = samples
        .cloud_pixels()
        .iter()
        .map(|&p| sky_image[p as usize])
        .collect();
    let histogram = |c: usize| {
        ChannelHistogram::from_codes(
            case.photo
                .iter()
                .zip(&case.mask)
                .filter(|(_, m)| **m)
                .map(|(p, _)| p[c]),
            256,
        )
        .expect("histogram")
    };
    let target = [histogram(0), histogram(1), histogram(2)];
    let objective = Objective {
        target: target.clone(),
        sky: [0, 1, 2].map(|c| sky_per_cloud.iter().map(|s| s[c]).collect()),
        sun_color: stage.sun_color,
        air_distance: stage.air_distance,
        air: AirSearch::PAPER,
        metric: Metric::Similarity,
    };
    let evaluator = Evaluator::new(&samples, EvaluatorConfig::default());
    let terms = evaluator.terms(truth.extinction);
    let photo: Vec<[f32; 3]> = case.photo.iter().map(|c| c.map(srgb_decode)).collect();
    let search = SearchConfig::default_with_seed(1);
    let fit_pixels: Vec<u32> = (0..case.mask.len() as u32)
        .filter(|&p| case.mask[p as usize])
        .step_by(3)
        .take(search.tuning.sun.final_pixels)
        .collect();
    let fit_samples = stage
        .view_samples_of(
            &sun,
            &fit_pixels,
            &ViewConfig {
                step: search.tuning.sun.fit_view_step,
            },
        )
        .expect("fit samples");
    let fit_sky: Vec<[f32; 3]> = fit_samples
        .cloud_pixels()
        .iter()
        .map(|&p| sky_image[p as usize])
        .collect();

    let mut group = c.benchmark_group("estimate (paper scale)");
    group.sample_size(10);
    group.bench_function("evaluator terms, new extinction, all cloud pixels", |b| {
        b.iter(|| evaluator.terms(black_box(0.37)))
    });
    group.bench_function(
        "one individual, cached extinction: air search (eq. 5)",
        |b| b.iter(|| objective.evaluate(&terms, black_box(0.6), black_box(0.2))),
    );
    // The default search's air searches: a genetic individual on 12k pixels and a refinement
    // step on all of them, each with its scan on a subset (the default) and on every pixel.
    let search_defaults = SearchConfig::default_with_seed(1);
    let n_cloud = samples.cloud_pixel_count();
    let ga_pixels: Vec<usize> = (0..search_defaults.tuning.ga_pixels.min(n_cloud))
        .map(|i| i * n_cloud / search_defaults.tuning.ga_pixels.min(n_cloud))
        .collect();
    let ga_terms = cloudfit_integrator::CloudTerms {
        extinction: terms.extinction,
        sun: ga_pixels.iter().map(|&i| terms.sun[i]).collect(),
        ambient: ga_pixels.iter().map(|&i| terms.ambient[i]).collect(),
        transmittance: ga_pixels.iter().map(|&i| terms.transmittance[i]).collect(),
    };
    for scan_pixels in [search_defaults.air_search().scan_pixels, 0] {
        let ga_objective = Objective {
            sky: [0, 1, 2].map(|c| ga_pixels.iter().map(|&i| sky_per_cloud[i][c]).collect()),
            air: AirSearch {
                scan_pixels,
                ..search_defaults.air_search()
            },
            metric: search_defaults.tuning.ga_metric,
            ..objective.clone()
        };
        let name = format!(
            "one individual of the default GA, {} pixels: air search, scan on {}",
            ga_pixels.len(),
            if scan_pixels > 0 { "a subset" } else { "all" }
        );
        group.bench_function(name, |b| {
            b.iter(|| ga_objective.evaluate(&ga_terms, black_box(0.6), black_box(0.2)))
        });
    }
    for scan_pixels in [search_defaults.tuning.refine_air_scan_pixels, 0] {
        let mut transport = TransportObjective::new(
            &target,
            [0, 1, 2].map(|c| sky_per_cloud.iter().map(|s| s[c]).collect()),
            stage.sun_color,
            stage.air_distance,
            search_defaults.air_search().max,
        );
        transport.air_scan_pixels = scan_pixels;
        let name = format!(
            "one refinement step, all cloud pixels: air search, scan on {}",
            if scan_pixels > 0 { "a subset" } else { "all" }
        );
        group.bench_function(name, |b| {
            b.iter(|| transport.evaluate(&terms, black_box(0.6), black_box(0.2)))
        });
    }
    let fit_pixel_samples = cloudfit_estimate::PixelSamples::centre_rays(fit_samples.clone());
    let fit_target = cloudfit_estimate::PhotoTarget::Histograms(target.clone());
    let fit_compared = cloudfit_estimate::Compared {
        samples: &fit_pixel_samples,
        sky: &fit_sky,
        photo: &fit_target,
        sun_color: stage.sun_color,
        air_distance: stage.air_distance,
        facts: cloudfit_estimate::PhotoFacts {
            pixel_block: 1,
            ..Default::default()
        },
    };
    group.bench_function("pixel fit of every parameter, 12k pixels", |b| {
        b.iter(|| {
            search_pixels(&fit_compared, &photo, &case.mask, target.clone(), &search).expect("fit")
        })
    });
    let ranges = FitRanges {
        extinction: Range::new(0.0, 1.0),
        albedo: Range::new(0.0, 1.0),
        ambient: Range::new(0.0, 1.0),
        air_depth: Range::new(0.0, 2.0),
        sky_scale: Range::new(1.0, 1.0),
    };
    let four_directions = SunSearchConfig {
        coarse_directions: 4,
        stages: Vec::new(),
        pixel_block: 1,
        ..SunSearchConfig::default()
    };
    group.bench_function(
        "sun search: 4 coarse directions (paths marched once)",
        |b| {
            b.iter(|| {
                estimate_sun(
                    &stage,
                    &photo,
                    &case.mask,
                    &sky_image,
                    &ranges,
                    &four_directions,
                    &mut |_, _| {},
                )
                .expect("sun")
            })
        },
    );
    group.finish();
}

criterion_group!(estimate, benches);
criterion_main!(estimate);
