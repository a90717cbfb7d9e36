//! Known optima found.

use cloudfit_ga::{Crossover, ParamSpec, Selection, StopReason};

use crate::{builder, quiet_run, rastrigin};

/// A separable quadratic with its maximum (0) at grid points of three 8-bit parameters over
/// [-2, 3]: codes 37, 200 and 128.
fn quadratic_target() -> [f64; 3] {
    let spec = ParamSpec::new(-2.0, 3.0, 8).expect("valid");
    [spec.decode(37), spec.decode(200), spec.decode(128)]
}

/// The negated squared distance to the quadratic's optimum.
fn quadratic(values: &[f64]) -> f64 {
    let target = quadratic_target();
    -values
        .iter()
        .zip(target)
        .map(|(x, t)| (x - t).powi(2))
        .sum::<f64>()
}

/// With the default Gray coding. (Plain binary coding reaches the exact optimum in only about half
/// of the runs of this set-up: code 128 = 10000000 is a Hamming cliff away from 127 = 01111111.)
#[test]
fn finds_a_separable_quadratic_optimum_exactly_with_every_operator() {
    let selections = [
        Selection::Tournament { size: 2 },
        Selection::Tournament { size: 4 },
        Selection::Roulette,
    ];
    let crossovers = [Crossover::OnePoint, Crossover::TwoPoint, Crossover::Uniform];
    for (s, selection) in selections.into_iter().enumerate() {
        for (c, crossover) in crossovers.into_iter().enumerate() {
            let config = builder(3, -2.0, 3.0)
                .population_size(60)
                .selection(selection)
                .crossover(crossover)
                .elitism(2)
                .target_fitness(0.0)
                .max_generations(400)
                .seed(10 * s as u64 + c as u64)
                .build()
                .expect("valid");
            let result = quiet_run(&config, quadratic);
            assert_eq!(
                result.stop_reason,
                StopReason::TargetReached,
                "{selection:?} {crossover:?}"
            );
            assert_eq!(
                result.best_values,
                quadratic_target(),
                "{selection:?} {crossover:?}"
            );
            assert_eq!(result.best_fitness, 0.0);
            println!(
                "{selection:?} {crossover:?}: {} generations, {} evaluations",
                result.generations, result.evaluations
            );
        }
    }
}

#[test]
fn finds_the_rastrigin_optimum_to_a_grid_step() {
    let spec = ParamSpec::new(-5.12, 5.12, 8).expect("valid");
    // The best grid points, by brute force over the 256 x 256 grid.
    let mut grid_best = f64::NEG_INFINITY;
    for i in 0..=255 {
        for j in 0..=255 {
            grid_best = grid_best.max(rastrigin(&[spec.decode(i), spec.decode(j)]));
        }
    }
    for seed in [1, 2, 3] {
        let config = builder(2, -5.12, 5.12)
            .population_size(80)
            .elitism(2)
            .target_fitness(grid_best)
            .max_generations(300)
            .seed(seed)
            .build()
            .expect("valid");
        let result = quiet_run(&config, rastrigin);
        assert_eq!(
            result.stop_reason,
            StopReason::TargetReached,
            "seed {seed}: {result:?}"
        );
        for x in &result.best_values {
            assert!(
                x.abs() <= spec.step(),
                "seed {seed}: {:?}",
                result.best_values
            );
        }
        println!(
            "Rastrigin seed {seed}: {} generations, {} evaluations",
            result.generations, result.evaluations
        );
    }
}
