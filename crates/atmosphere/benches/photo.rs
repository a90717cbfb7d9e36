//! Benchmarks of the photo side: the cloud mask and the sky fill of synthetic photos, 640 x 480
//! and 2560 x 1600, a gradient sky behind a few soft clouds (about a fifth of the frame) with
//! Gaussian noise of 2 code values.

use std::hint::black_box;

use cloudfit_atmosphere::photo::{MaskConfig, cloud_mask, fill_sky};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn encoded(linear: f64) -> f64 {
    let v = linear.clamp(0.0, 1.0);
    if v <= 0.0031308 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

fn decoded(code: u8) -> f32 {
    let e = f64::from(code) / 255.0;
    (if e <= 0.04045 {
        e / 12.92
    } else {
        ((e + 0.055) / 1.055).powf(2.4)
    }) as f32
}

/// A synthetic photo: a sky brightening towards the bottom, soft round clouds (opacity
/// `peak (1 - r^2/R^2)^2`), noise of 2 codes, and the clouds' footprint.
fn synthetic(width: usize, height: usize) -> (Vec<[u8; 3]>, Vec<bool>) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let s = width as f64 / 320.0;
    let blobs = [
        ((110.0 * s, 100.0 * s), 70.0 * s, 0.95, [0.92, 0.93, 0.95]),
        ((150.0 * s, 130.0 * s), 40.0 * s, 0.8, [0.40, 0.42, 0.46]),
        ((250.0 * s, 60.0 * s), 25.0 * s, 0.35, [0.92, 0.93, 0.95]),
    ];
    let mut codes = Vec::with_capacity(width * height);
    let mut footprint = Vec::with_capacity(width * height);
    for y in 0..height {
        for x in 0..width {
            let t = y as f64 / height as f64;
            let mut colour = [0.2 + 0.4 * t, 0.4 + 0.35 * t, 0.85 + 0.1 * t];
            let mut covered = false;
            for &((cx, cy), radius, peak, cloud) in &blobs {
                let r2 = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2))
                    / (radius * radius);
                if r2 < 1.0 {
                    let alpha = peak * (1.0 - r2).powi(2);
                    colour = [0, 1, 2].map(|k| alpha * cloud[k] + (1.0 - alpha) * colour[k]);
                    covered = true;
                }
            }
            codes.push(colour.map(|c| {
                let u1: f64 = rng.random_range(f64::EPSILON..1.0);
                let u2: f64 = rng.random();
                let noise = 2.0 * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                (255.0 * encoded(c) + 0.5 + noise).floor().clamp(0.0, 255.0) as u8
            }));
            footprint.push(covered);
        }
    }
    (codes, footprint)
}

fn bench_photo(c: &mut Criterion) {
    let mut group = c.benchmark_group("photo");
    group.sample_size(10);
    let config = MaskConfig {
        find_ground: false,
        allow_overcast: false,
        ..MaskConfig::default()
    };
    for (width, height) in [(640, 480), (2560, 1600)] {
        let (codes, footprint) = synthetic(width, height);
        let linear: Vec<[f32; 3]> = codes.iter().map(|c| c.map(decoded)).collect();
        group.throughput(Throughput::Elements((width * height) as u64));
        group.bench_function(format!("cloud_mask {width}x{height}"), |b| {
            b.iter(|| cloud_mask(black_box(&codes), width, height, &config).expect("a cloud"))
        });
        group.bench_function(format!("fill_sky {width}x{height}"), |b| {
            b.iter(|| fill_sky(black_box(&linear), width, height, &footprint).expect("a sky"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_photo);
criterion_main!(benches);
