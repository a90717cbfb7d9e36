//! `srgb_code` against the f64 definition, everywhere it can change its mind.

use cloudfit_histogram::{srgb_code, srgb_code_f64, srgb_code_reference, srgb_decode};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// docs/CONVENTIONS.md section 6, written out again independently of the crate.
fn formula(linear: f64) -> u8 {
    let clamped = if linear.is_nan() {
        0.0
    } else {
        linear.clamp(0.0, 1.0)
    };
    let encoded = if clamped < 0.0031308 {
        12.92 * clamped
    } else {
        1.055 * clamped.powf(1.0 / 2.4) - 0.055
    };
    (255.0 * encoded + 0.5).floor() as u8
}

/// The smallest f32 whose formula code is at least `code`, by bisection over bit patterns.
fn threshold_f32(code: u8) -> u32 {
    let (mut lo, mut hi) = (0u32, 1.0f32.to_bits());
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if formula(f64::from(f32::from_bits(mid))) >= code {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// The smallest f64 whose formula code is at least `code`.
fn threshold_f64(code: u8) -> u64 {
    let (mut lo, mut hi) = (0u64, 1.0f64.to_bits());
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if formula(f64::from_bits(mid)) >= code {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// One f32 through both paths.
fn check_f32(value: f32) {
    assert_eq!(
        srgb_code(value),
        formula(f64::from(value)),
        "f32 {value:e} ({:#x})",
        value.to_bits()
    );
}

/// One f64 through both paths.
fn check_f64(value: f64) {
    assert_eq!(
        srgb_code_f64(value),
        formula(value),
        "f64 {value:e} ({:#x})",
        value.to_bits()
    );
}

#[test]
fn the_crate_reference_is_the_documented_formula() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..100_000 {
        let value: f64 = rng.random_range(-0.1..1.1);
        assert_eq!(srgb_code_reference(value), formula(value), "{value:e}");
    }
}

#[test]
fn every_code_switches_exactly_at_its_threshold_f32() {
    for code in 1..=255u8 {
        let threshold = threshold_f32(code);
        assert_eq!(srgb_code(f32::from_bits(threshold)), code, "code {code}");
        assert_eq!(
            srgb_code(f32::from_bits(threshold - 1)),
            code - 1,
            "below code {code}"
        );
        // 2000 neighbouring floats on each side.
        for bits in threshold - 2000..threshold + 2000 {
            check_f32(f32::from_bits(bits));
        }
    }
}

#[test]
fn every_code_switches_exactly_at_its_threshold_f64() {
    for code in 1..=255u8 {
        let threshold = threshold_f64(code);
        assert_eq!(
            srgb_code_f64(f64::from_bits(threshold)),
            code,
            "code {code}"
        );
        assert_eq!(
            srgb_code_f64(f64::from_bits(threshold - 1)),
            code - 1,
            "below code {code}"
        );
        for bits in threshold - 2000..threshold + 2000 {
            check_f64(f64::from_bits(bits));
        }
    }
}

#[test]
fn a_sweep_of_every_37th_f32_in_0_1_matches() {
    // 29 million values of the 1.07 billion f32 in [0, 1]. (Every f32 in [0, 1] was checked once
    // outside the test suite.)
    for bits in (0..=1.0f32.to_bits()).step_by(37) {
        check_f32(f32::from_bits(bits));
    }
}

#[test]
fn random_f64_values_match() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..1_000_000 {
        check_f64(rng.random_range(-0.01..1.01));
        // Also log-uniform values, to reach the linear segment densely.
        check_f64(10f64.powf(rng.random_range(-6.0..0.0)));
    }
}

#[test]
fn special_values() {
    for value in [
        f32::NAN,
        -f32::NAN,
        f32::NEG_INFINITY,
        -1.0,
        -0.0,
        0.0,
        f32::MIN_POSITIVE,
        1e-40, // subnormal
        0.0031308,
        1.0,
        1.0 + f32::EPSILON,
        2.0,
        f32::MAX,
        f32::INFINITY,
    ] {
        check_f32(value);
    }
    assert_eq!(srgb_code(f32::NAN), 0);
    assert_eq!(srgb_code(f32::INFINITY), 255);
    assert_eq!(srgb_code(f32::NEG_INFINITY), 0);
    for value in [
        f64::NAN,
        f64::NEG_INFINITY,
        -0.0,
        5e-324,
        1.0,
        1.5,
        f64::INFINITY,
    ] {
        check_f64(value);
    }
    assert_eq!(srgb_code_f64(f64::NAN), 0);
}

#[test]
fn decode_inverts_encode() {
    assert_eq!(srgb_decode(0), 0.0);
    assert_eq!(srgb_decode(255), 1.0);
    for code in 0..=255u8 {
        assert_eq!(srgb_code(srgb_decode(code)), code, "code {code}");
        if code > 0 {
            assert!(srgb_decode(code) > srgb_decode(code - 1));
        }
    }
    // The curve's two pieces at known points: v = 0.04045 is linear / 12.92; 0.5 is in the power
    // part.
    assert!((f64::from(srgb_decode(10)) - 10.0 / 255.0 / 12.92).abs() < 1e-9);
    let v = 128.0 / 255.0;
    let expected = ((v + 0.055) / 1.055f64).powf(2.4);
    assert!((f64::from(srgb_decode(128)) - expected).abs() < 1e-7);
}
