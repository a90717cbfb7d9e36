//! Benchmarks of the integrator at the paper's scale, the procedural cumulus on a 280 x 100 x 186
//! grid seen at 640 x 480 pixels: the sun-depth lattice, the full-quality render, the view
//! samples, and the evaluator's terms for a new extinction (what each one of a search costs) and
//! for an extinction inside a term panel (what each refinement step costs).

use std::hint::black_box;

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{
    Evaluator, EvaluatorConfig, PANEL_NODES, PANEL_RATIO, Params, RenderConfig, Setup, render,
};
use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig, ViewConfig, ViewSamples};
use cloudfit_volume::{Occupancy, procedural};
use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;

fn benches(c: &mut Criterion) {
    let grid = procedural::cumulus(&procedural::CumulusConfig {
        dims: [280, 100, 186],
        ..procedural::CumulusConfig::default()
    });
    let occupancy = Occupancy::new(&grid, 8);
    let medium = Medium::new(&grid, Some(&occupancy));
    let sun = DVec3::new(0.45, 0.8, -0.4);
    let sun_depth = SunDepth::new(&medium, sun, &SunDepthConfig::default()).unwrap();
    let camera = Camera::new(
        DVec3::new(140.0, 50.0, -320.0),
        DVec3::new(140.0, 50.0, 93.0),
        DVec3::Y,
        40.0,
        640,
        480,
    )
    .unwrap();
    let sky = Sky::Constant([0.3, 0.5, 0.85]);
    let setup = Setup {
        medium: &medium,
        sun_depth: &sun_depth,
        camera: &camera,
        sun_color: [1.0, 0.97, 0.92],
        sky: &sky,
        air_distance: 1.0,
    };
    let params = Params {
        extinction: 0.42,
        albedo: 0.61,
        ambient: 0.18,
        air_extinction: [0.35, 0.62, 1.13],
    };
    let mut group = c.benchmark_group("integrator");
    group.sample_size(10);
    group.bench_function("sun depth lattice", |b| {
        b.iter(|| SunDepth::new(&medium, black_box(sun), &SunDepthConfig::default()).unwrap())
    });
    group.bench_function("full-quality render 640x480", |b| {
        b.iter(|| render(&setup, black_box(&params), &RenderConfig::default()).unwrap())
    });
    let samples =
        ViewSamples::new(&medium, &camera, &sun_depth, &ViewConfig { step: 0.125 }).unwrap();
    group.bench_function("view samples 640x480", |b| {
        b.iter(|| {
            ViewSamples::new(&medium, &camera, &sun_depth, &ViewConfig { step: 0.125 }).unwrap()
        })
    });
    let evaluator = Evaluator::new(&samples, EvaluatorConfig::default());
    group.bench_function("evaluator terms, one new extinction", |b| {
        b.iter(|| evaluator.terms(black_box(0.42)))
    });
    group.bench_function("evaluator panel, 7 nodes", |b| {
        b.iter(|| evaluator.panel(black_box(0.4), 0.4 * PANEL_RATIO, PANEL_NODES))
    });
    let panel = evaluator.panel(0.4, 0.4 * PANEL_RATIO, PANEL_NODES);
    group.bench_function("evaluator terms, extinction inside a panel", |b| {
        b.iter(|| evaluator.terms_from_panel(&panel, black_box(0.42)))
    });
    group.finish();
}

criterion_group!(integrator, benches);
criterion_main!(integrator);
