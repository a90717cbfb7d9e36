//! Benchmarks: a 640 x 480 histogram, one similarity, the raw-counts hot path and sRGB encoding.

use std::hint::black_box;

use cloudfit_histogram::{
    ChannelHistogram, Histogram, similarity, srgb_code, srgb_code_f64, srgb_code_reference,
};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const WIDTH: usize = 640;
const HEIGHT: usize = 480;

/// A smooth "sky" gradient with noise: realistic runs of equal codes.
fn test_image(seed: u64) -> Vec<[u8; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..WIDTH * HEIGHT)
        .map(|i| {
            let (x, y) = (i % WIDTH, i / WIDTH);
            let base = (y * 200 / HEIGHT + x * 40 / WIDTH) as u8;
            let noise: u8 = rng.random_range(0..8);
            [base.saturating_add(noise), base / 2 + noise, 255 - base]
        })
        .collect()
}

fn bench_histogram(c: &mut Criterion) {
    let image = test_image(1);
    let mask: Vec<bool> = (0..image.len()).map(|i| (i / 7) % 2 == 0).collect();
    let mut group = c.benchmark_group("build 640x480");
    group.throughput(Throughput::Elements(image.len() as u64));
    group.bench_function("all pixels", |b| {
        b.iter(|| Histogram::from_rgb(black_box(&image), None, 256))
    });
    group.bench_function("masked", |b| {
        b.iter(|| Histogram::from_rgb(black_box(&image), Some(black_box(&mask)), 256))
    });
    group.finish();

    let a = Histogram::from_rgb(&image, None, 256).expect("valid");
    let other = Histogram::from_rgb(&test_image(2), None, 256).expect("valid");
    c.bench_function("similarity (3 x 256 levels)", |b| {
        b.iter(|| similarity(black_box(&a), black_box(&other)))
    });
    let photo: &ChannelHistogram = &a.channels()[0];
    let render = other.channels()[0].clone();
    c.bench_function("l1_distance_counts (256 levels)", |b| {
        b.iter(|| photo.l1_distance_counts(black_box(render.counts()), black_box(render.total())))
    });
}

fn bench_srgb(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let linear: Vec<f32> = (0..4096).map(|_| rng.random_range(-0.05..1.05)).collect();
    let linear64: Vec<f64> = linear.iter().map(|&x| f64::from(x)).collect();
    let mut group = c.benchmark_group("srgb encode");
    group.throughput(Throughput::Elements(linear.len() as u64));
    group.bench_function("srgb_code (f32)", |b| {
        b.iter(|| {
            black_box(&linear)
                .iter()
                .map(|&x| u32::from(srgb_code(x)))
                .sum::<u32>()
        })
    });
    group.bench_function("srgb_code_f64", |b| {
        b.iter(|| {
            black_box(&linear64)
                .iter()
                .map(|&x| u32::from(srgb_code_f64(x)))
                .sum::<u32>()
        })
    });
    group.bench_function("formula (powf)", |b| {
        b.iter(|| {
            black_box(&linear64)
                .iter()
                .map(|&x| u32::from(srgb_code_reference(x)))
                .sum::<u32>()
        })
    });
    group.finish();
}

criterion_group!(benches, bench_histogram, bench_srgb);
criterion_main!(benches);
