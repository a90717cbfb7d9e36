//! Stop rules, elitism, the cache, determinism and configuration errors.

use std::collections::HashSet;

use cloudfit_ga::{Control, GaConfig, GaError, ParamSpec, Selection, StopReason, run, run_batch};
use proptest::prelude::*;

use crate::{builder, quiet_run, rastrigin};

#[test]
fn the_target_stops_a_run() {
    let config = builder(1, 0.0, 1.0)
        .target_fitness(-1e-3)
        .max_generations(100)
        .build()
        .expect("valid");
    let result = quiet_run(&config, |v| -(v[0] - 0.5).powi(2));
    assert_eq!(result.stop_reason, StopReason::TargetReached);
    assert!(result.best_fitness >= -1e-3);
    assert!(result.generations < 100);
    assert_eq!(result.history.len(), result.generations);
}

#[test]
fn the_generation_limit_stops_a_run() {
    let config = builder(2, -5.12, 5.12)
        .target_fitness(1.0)
        .max_generations(17)
        .build()
        .expect("valid");
    let result = quiet_run(&config, rastrigin);
    assert_eq!(result.stop_reason, StopReason::MaxGenerations);
    assert_eq!(result.generations, 17);
    let generations: Vec<usize> = result.history.iter().map(|s| s.generation).collect();
    assert_eq!(generations, (0..17).collect::<Vec<_>>());
}

#[test]
fn a_stall_stops_a_run() {
    // Constant fitness: generation 0 sets the best, then 5 generations without improvement.
    let config = builder(2, 0.0, 1.0)
        .stall_generations(5)
        .build()
        .expect("valid");
    let result = quiet_run(&config, |_| 1.0);
    assert_eq!(result.stop_reason, StopReason::Stalled);
    assert_eq!(result.generations, 6);
}

#[test]
fn the_callback_stops_a_run_and_sees_every_generation() {
    let config = builder(2, -5.12, 5.12)
        .max_generations(50)
        .build()
        .expect("valid");
    let mut seen = Vec::new();
    let result = run(&config, rastrigin, |report| {
        seen.push((
            report.stats,
            report.best_values.to_vec(),
            report.best_genome.clone(),
        ));
        if report.stats.generation == 3 {
            Control::Stop
        } else {
            Control::Continue
        }
    });
    assert_eq!(result.stop_reason, StopReason::Stopped);
    assert_eq!(result.generations, 4);
    assert_eq!(seen.len(), 4);
    let (last_stats, last_values, last_genome) = &seen[3];
    assert_eq!(*last_stats, result.history[3]);
    assert_eq!(*last_values, result.best_values);
    assert_eq!(*last_genome, result.best_genome);
    assert_eq!(config.decode(last_genome).as_ref(), Ok(last_values));
    assert_eq!(rastrigin(last_values), result.best_fitness);
}

#[test]
fn the_cache_skips_genomes_met_before() {
    // 2 x 3 bits: at most 64 distinct genomes, so a run of 40 x 30 individuals must hit.
    let spec = ParamSpec::new(0.0, 1.0, 3).expect("valid");
    let config = GaConfig::builder(vec![spec; 2])
        .population_size(40)
        .max_generations(30)
        .build()
        .expect("valid");
    let mut batches_seen = Vec::new();
    let result = run_batch(
        &config,
        |batch| {
            batches_seen.extend(batch.iter().map(|v| (v[0].to_bits(), v[1].to_bits())));
            batch.iter().map(|v| v[0] + v[1]).collect()
        },
        |_| Control::Continue,
    )
    .expect("right length");
    assert!(result.evaluations <= 64);
    assert_eq!(result.evaluations, batches_seen.len());
    let distinct: HashSet<_> = batches_seen.iter().collect();
    assert_eq!(
        distinct.len(),
        batches_seen.len(),
        "a genome was evaluated twice"
    );
    assert_eq!(result.evaluations + result.cache_hits, 40 * 30);
    assert_eq!(result.best_values, [1.0, 1.0]);
}

#[test]
fn a_converging_population_costs_fewer_evaluations_than_individuals() {
    // With the default rates (a child has one flipped bit on average), and with a gentler
    // mutation that lets the population settle.
    for (mutation_rate, most) in [(1.0 / 24.0, 0.9), (0.005, 0.4)] {
        let config = builder(3, -1.0, 1.0)
            .population_size(50)
            .mutation_rate(mutation_rate)
            .max_generations(60)
            .build()
            .expect("valid");
        let result = quiet_run(&config, |v| -v.iter().map(|x| x * x).sum::<f64>());
        let individuals = 50 * result.generations;
        let last = result.history.last().expect("a generation");
        assert_eq!(last.evaluations, result.evaluations);
        assert_eq!(result.evaluations + result.cache_hits, individuals);
        let fraction = result.evaluations as f64 / individuals as f64;
        println!(
            "mutation rate {mutation_rate}: {} evaluations for {individuals} individuals",
            result.evaluations
        );
        assert!(fraction < most, "{} of {individuals}", result.evaluations);
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let config = builder(2, -5.12, 5.12)
        .population_size(64)
        .selection(Selection::Roulette)
        .max_generations(40)
        .seed(99)
        .build()
        .expect("valid");
    let in_pool = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool")
            .install(|| quiet_run(&config, rastrigin))
    };
    let one = in_pool(1);
    assert_eq!(one, in_pool(2));
    assert_eq!(one, in_pool(3));
    let batch = run_batch(
        &config,
        |b| b.iter().map(|v| rastrigin(v)).collect(),
        |_| Control::Continue,
    );
    assert_eq!(batch, Ok(one.clone()));
    // A different seed gives a different run.
    let other = builder(2, -5.12, 5.12)
        .population_size(64)
        .selection(Selection::Roulette)
        .max_generations(40)
        .seed(100)
        .build()
        .expect("valid");
    assert_ne!(quiet_run(&other, rastrigin).history, one.history);
}

#[test]
fn nan_fitness_counts_as_minus_infinity() {
    let config = builder(1, 0.0, 1.0)
        .max_generations(20)
        .build()
        .expect("valid");
    let result = quiet_run(&config, |v| if v[0] < 0.5 { f64::NAN } else { v[0] });
    assert_eq!(result.best_values, [1.0]);
    assert!(result.history.iter().all(|s| !s.best_fitness.is_nan()));
    let roulette = builder(1, 0.0, 1.0)
        .selection(Selection::Roulette)
        .max_generations(20)
        .build()
        .expect("valid");
    let result = quiet_run(&roulette, |v| if v[0] < 0.5 { f64::NAN } else { v[0] });
    assert_eq!(result.best_values, [1.0]);
}

#[test]
fn every_parameter_fixed_is_a_single_evaluation() {
    let fixed = ParamSpec::fixed(2.5).expect("valid");
    let config = GaConfig::builder(vec![fixed; 2])
        .max_generations(5)
        .build()
        .expect("valid");
    assert_eq!(config.genome_len(), 0);
    let result = quiet_run(&config, |v| v[0] * v[1]);
    assert_eq!(result.best_values, [2.5, 2.5]);
    assert_eq!(result.best_fitness, 6.25);
    assert_eq!(result.evaluations, 1);
    assert_eq!(result.generations, 5);
}

#[test]
fn a_batch_of_the_wrong_length_is_an_error() {
    let config = builder(2, 0.0, 1.0).build().expect("valid");
    let result = run_batch(
        &config,
        |batch| vec![0.0; batch.len() - 1],
        |_| Control::Continue,
    );
    assert_eq!(
        result,
        Err(GaError::BatchLength {
            expected: 50,
            got: 49
        })
    );
}

#[test]
fn bad_configurations_are_errors() {
    let check = |builder: cloudfit_ga::GaConfigBuilder, expected: GaError| {
        assert_eq!(builder.build(), Err(expected));
    };
    check(
        builder(1, 0.0, 1.0).population_size(1),
        GaError::PopulationSize { size: 1 },
    );
    check(
        builder(1, 0.0, 1.0).selection(Selection::Tournament { size: 0 }),
        GaError::TournamentSize {
            size: 0,
            population: 50,
        },
    );
    check(
        builder(1, 0.0, 1.0)
            .population_size(4)
            .selection(Selection::Tournament { size: 5 }),
        GaError::TournamentSize {
            size: 5,
            population: 4,
        },
    );
    check(
        builder(1, 0.0, 1.0).crossover_rate(1.5),
        GaError::Rate {
            name: "crossover rate",
            value: 1.5,
        },
    );
    check(
        builder(1, 0.0, 1.0).mutation_rate(-0.1),
        GaError::Rate {
            name: "mutation rate",
            value: -0.1,
        },
    );
    assert!(matches!(
        builder(1, 0.0, 1.0).mutation_rate(f64::NAN).build(),
        Err(GaError::Rate { .. })
    ));
    check(
        builder(1, 0.0, 1.0).population_size(10).elitism(10),
        GaError::Elitism {
            elitism: 10,
            population: 10,
        },
    );
    check(
        builder(1, 0.0, 1.0).max_generations(0),
        GaError::MaxGenerations,
    );
    check(
        builder(1, 0.0, 1.0).stall_generations(0),
        GaError::StallGenerations,
    );
    check(
        builder(1, 0.0, 1.0).target_fitness(f64::NAN),
        GaError::TargetFitness,
    );
    assert_eq!(
        GaError::Elitism {
            elitism: 10,
            population: 10
        }
        .to_string(),
        "elitism keeps 10 individuals but the population has only 10"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn elitism_keeps_the_generation_best_non_decreasing(seed in any::<u64>(), elitism in 1usize..4, roulette in any::<bool>()) {
        let selection = if roulette { Selection::Roulette } else { Selection::Tournament { size: 2 } };
        let config = builder(2, -5.12, 5.12)
            .population_size(30)
            .selection(selection)
            .mutation_rate(0.1)
            .elitism(elitism)
            .max_generations(40)
            .seed(seed)
            .build()
            .expect("valid");
        let result = quiet_run(&config, rastrigin);
        let mut running_max = f64::NEG_INFINITY;
        for pair in result.history.windows(2) {
            prop_assert!(pair[1].generation_best_fitness >= pair[0].generation_best_fitness);
        }
        for stats in &result.history {
            running_max = running_max.max(stats.generation_best_fitness);
            prop_assert_eq!(stats.best_fitness, running_max);
            prop_assert!(stats.mean_fitness <= stats.generation_best_fitness);
        }
        prop_assert_eq!(result.best_fitness, running_max);
    }
}
