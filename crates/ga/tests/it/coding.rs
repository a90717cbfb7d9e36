//! Parameter coding: grids, round trips, genome layout.

use cloudfit_ga::{Coding, GaConfig, GaError, Genome, ParamSpec};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Round trips and spacing of one spec over the codes to check.
fn check_grid(min: f64, max: f64, bits: u32) {
    let spec = ParamSpec::new(min, max, bits).expect("valid spec");
    let top = spec.top_code();
    assert_eq!(top, (1u64 << bits) - 1);
    assert_eq!(spec.decode(0), min);
    assert_eq!(spec.decode(top), max);
    assert_eq!(spec.decode(top + 10), max);
    assert_eq!(spec.step(), (max - min) / top as f64);
    let mut rng = ChaCha8Rng::seed_from_u64(u64::from(bits));
    let mut codes: Vec<u64> = (0..top.min(600)).chain([top - 1, top]).collect();
    codes.extend((0..1000).map(|_| rng.random_range(0..=top)));
    for code in codes {
        let value = spec.decode(code);
        assert_eq!(
            spec.encode(value),
            code,
            "[{min}, {max}] {bits} bits, code {code}"
        );
        assert!((min..=max).contains(&value));
        if code < top {
            let gap = spec.decode(code + 1) - value;
            assert!(
                (gap - spec.step()).abs() <= 1e-9 * spec.step().max(max.abs()),
                "gap {gap}"
            );
        }
    }
}

#[test]
fn grids_round_trip_and_are_evenly_spaced() {
    check_grid(0.0, 1.0, 1);
    check_grid(0.0, 1.0, 8);
    check_grid(-5.12, 5.12, 8);
    check_grid(-3.0, 1e4, 13);
    check_grid(0.0, 2.0, 16);
    check_grid(-1.0, 1.0, 31);
    check_grid(1e-3, 7.5, 32);
}

#[test]
fn encoding_picks_the_nearest_grid_point_and_clamps() {
    let spec = ParamSpec::new(0.0, 10.0, 2).expect("valid"); // 0, 10/3, 20/3, 10
    assert_eq!(spec.encode(1.6), 0);
    assert_eq!(spec.encode(1.7), 1);
    assert_eq!(spec.encode(5.0), 2); // halfway rounds up
    assert_eq!(spec.encode(-4.0), 0);
    assert_eq!(spec.encode(11.0), 3);
    assert_eq!(spec.encode(f64::INFINITY), 3);
    assert_eq!(spec.encode(f64::NAN), 0);
    assert_eq!(spec.step(), 10.0 / 3.0);
}

#[test]
fn fixed_parameters_take_no_bits() {
    let fixed = ParamSpec::new(0.25, 0.25, 8).expect("valid");
    assert!(fixed.is_fixed());
    assert_eq!(fixed.bits(), 0);
    assert_eq!(fixed.step(), 0.0);
    assert_eq!(fixed.decode(0), 0.25);
    assert_eq!(fixed.encode(3.0), 0);
    assert_eq!(ParamSpec::fixed(0.25), Ok(fixed));
    let config = GaConfig::builder(vec![
        ParamSpec::new(0.0, 1.0, 5).expect("valid"),
        fixed,
        ParamSpec::new(0.0, 1.0, 3).expect("valid"),
    ])
    .build()
    .expect("valid");
    assert_eq!(config.genome_len(), 8);
}

#[test]
fn codes_are_laid_out_side_by_side_most_significant_bit_first() {
    let nibble = ParamSpec::new(0.0, 15.0, 4).expect("valid");
    let params = vec![nibble, ParamSpec::fixed(-1.0).expect("valid"), nibble];
    let binary = GaConfig::builder(params.clone())
        .coding(Coding::Binary)
        .build()
        .expect("valid");
    let genome = Genome::from_bits("00011000".chars().map(|c| c == '1'));
    assert_eq!(binary.decode(&genome), Ok(vec![1.0, -1.0, 8.0]));
    assert_eq!(
        binary.encode(&[1.0, 123.0, 8.0]).map(|g| g.to_string()),
        Ok("00011000".into())
    );
    // Gray: 1 = 0001, 8 = 1100, 15 = 1000, 10 = 1111.
    let config = GaConfig::builder(params).build().expect("valid");
    assert_eq!(config.coding(), Coding::Gray);
    assert_eq!(
        config.encode(&[1.0, 0.0, 8.0]).map(|g| g.to_string()),
        Ok("00011100".into())
    );
    assert_eq!(
        config.encode(&[15.0, 0.0, 10.0]).map(|g| g.to_string()),
        Ok("10001111".into())
    );
    let genome = Genome::from_bits("10001111".chars().map(|c| c == '1'));
    assert_eq!(config.decode(&genome), Ok(vec![15.0, -1.0, 10.0]));
    assert_eq!(
        config.decode(&Genome::from_bits([true; 7])),
        Err(GaError::GenomeLength {
            expected: 8,
            got: 7
        })
    );
    assert_eq!(
        config.encode(&[1.0]),
        Err(GaError::ValueCount {
            expected: 3,
            got: 1
        })
    );
}

#[test]
fn gray_neighbours_are_one_bit_apart() {
    for bits in [1, 5, 8, 12] {
        let spec = ParamSpec::new(0.0, 1.0, bits).expect("valid");
        let config = GaConfig::builder(vec![spec]).build().expect("valid");
        let mut previous = config.encode(&[spec.decode(0)]).expect("one value");
        assert!(previous.iter().all(|bit| !bit));
        let mut seen = std::collections::HashSet::new();
        for code in 1..=spec.top_code() {
            let genome = config.encode(&[spec.decode(code)]).expect("one value");
            let distance = genome
                .iter()
                .zip(previous.iter())
                .filter(|(a, b)| a != b)
                .count();
            assert_eq!(distance, 1, "{bits} bits, code {code}");
            assert_eq!(config.decode(&genome), Ok(vec![spec.decode(code)]));
            assert!(seen.insert(genome.clone()), "two codes share a genome");
            previous = genome;
        }
    }
}

#[test]
fn genomes_of_many_words_round_trip() {
    // 7 parameters of up to 32 bits: 150 bits, three storage words, codes across word edges.
    let bits = [32, 1, 31, 20, 32, 2, 32];
    let params: Vec<ParamSpec> = bits
        .iter()
        .enumerate()
        .map(|(i, &b)| ParamSpec::new(-(i as f64), 1.0 + i as f64, b).expect("valid"))
        .collect();
    for coding in [Coding::Binary, Coding::Gray] {
        let config = GaConfig::builder(params.clone())
            .coding(coding)
            .build()
            .expect("valid");
        assert_eq!(config.genome_len(), 150);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..200 {
            let values: Vec<f64> = params
                .iter()
                .map(|spec| spec.decode(rng.random_range(0..=spec.top_code())))
                .collect();
            let genome = config.encode(&values).expect("one value per parameter");
            assert_eq!(genome.len(), 150);
            assert_eq!(config.decode(&genome), Ok(values));
            let copy = Genome::from_bits(genome.iter());
            assert_eq!(copy, genome);
            assert_eq!(copy.to_string().len(), 150);
        }
    }
}

#[test]
fn bad_specs_are_errors() {
    assert_eq!(
        ParamSpec::new(1.0, 0.0, 8),
        Err(GaError::ParamRange { min: 1.0, max: 0.0 })
    );
    assert!(matches!(
        ParamSpec::new(f64::NAN, 1.0, 8),
        Err(GaError::ParamRange { .. })
    ));
    assert!(matches!(
        ParamSpec::new(0.0, f64::INFINITY, 8),
        Err(GaError::ParamRange { .. })
    ));
    assert!(matches!(
        ParamSpec::new(-f64::MAX, f64::MAX, 8),
        Err(GaError::ParamRange { .. })
    ));
    assert_eq!(
        ParamSpec::new(0.0, 1.0, 0),
        Err(GaError::ParamBits { bits: 0 })
    );
    assert_eq!(
        ParamSpec::new(0.0, 1.0, 33),
        Err(GaError::ParamBits { bits: 33 })
    );
    assert!(matches!(
        ParamSpec::fixed(f64::NAN),
        Err(GaError::ParamRange { .. })
    ));
}
