//! The overhead of one generation with a trivial fitness: selection, crossover, mutation, the
//! cache and decoding (the throughput figure is generations per second).

use std::hint::black_box;

use cloudfit_ga::{Control, GaConfig, ParamSpec, run, run_batch};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

/// Generations per measured run.
const GENERATIONS: usize = 50;

fn config(population: usize) -> GaConfig {
    let spec = ParamSpec::new(-1.0, 1.0, 8).expect("valid");
    GaConfig::builder(vec![spec; 3])
        .population_size(population)
        .max_generations(GENERATIONS)
        .seed(1)
        .build()
        .expect("valid")
}

/// A fitness that costs nothing.
fn trivial(values: &[f64]) -> f64 {
    -values.iter().map(|x| x * x).sum::<f64>()
}

fn bench_generation(c: &mut Criterion) {
    let mut group = c.benchmark_group("one generation, trivial fitness");
    group.throughput(Throughput::Elements(GENERATIONS as u64));
    for population in [50, 500] {
        let config = config(population);
        group.bench_function(format!("run_batch, population {population}"), |b| {
            b.iter(|| {
                run_batch(
                    black_box(&config),
                    |batch| batch.iter().map(|v| trivial(v)).collect(),
                    |_| Control::Continue,
                )
            })
        });
        group.bench_function(format!("run (rayon), population {population}"), |b| {
            b.iter(|| run(black_box(&config), trivial, |_| Control::Continue))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_generation);
criterion_main!(benches);
