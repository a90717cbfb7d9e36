//! Exact, fast sRGB 8-bit encoding of linear values, and its inverse.
//!
//! The definition (docs/CONVENTIONS.md section 6) is the f64 formula in [`srgb_code_reference`]: clamp the
//! linear value to [0, 1], apply the piecewise sRGB curve, round to `floor(255 v + 0.5)`. The fast
//! path never evaluates the curve: at first use it finds, by bisection over the floating-point
//! numbers, the 255 linear thresholds where the code steps up (the smallest f32 and the smallest
//! f64 whose reference code is at least `k`, for `k` in 1..=255). A code is then the number of
//! thresholds at or below the value. To find it without a search, the value's exponent and top
//! mantissa bits pick a bucket whose lowest code is tabulated; at most [`MAX_STEPS`] thresholds fall
//! inside one bucket, so [`MAX_STEPS`] branch-free comparisons finish the job.

use std::sync::LazyLock;

/// Values below 2^-13 all encode to code 0 (code 1 starts at about 1.52e-4).
const BUCKET_LOW_F32: f32 = 1.0 / 8192.0;
/// [`BUCKET_LOW_F32`] as f64 (exact).
const BUCKET_LOW_F64: f64 = 1.0 / 8192.0;
/// The largest f32 below 1; values at or above it encode to 255.
const BELOW_ONE_F32: f32 = 1.0 - f32::EPSILON / 2.0;
/// The largest f64 below 1.
const BELOW_ONE_F64: f64 = 1.0 - f64::EPSILON / 2.0;
/// Mantissa bits (below the exponent) that select a bucket: each binade [2^e, 2^(e+1)) is cut into
/// 2^BUCKET_MANTISSA_BITS buckets of equal width.
const BUCKET_MANTISSA_BITS: u32 = 7;
/// Binades covered by buckets: [2^-13, 2^-12) up to [2^-1, 1).
const BUCKET_BINADES: usize = 13;
/// Number of buckets.
const BUCKETS: usize = BUCKET_BINADES << BUCKET_MANTISSA_BITS;
/// The most thresholds strictly inside one bucket (checked when the tables are built and by a
/// test): the number of comparisons after the bucket lookup.
const MAX_STEPS: usize = 1;
/// Threshold table length: index 0 unused, 1..=255 thresholds, then +inf padding for the
/// comparisons that run past code 255.
const THRESHOLD_SLOTS: usize = 256 + MAX_STEPS;

/// The precomputed tables, built once per process on first use (a few thousand `powf` calls).
struct Tables {
    /// `thresholds_f32[k]`: the smallest f32 whose reference code is >= k (k in 1..=255).
    thresholds_f32: [f32; THRESHOLD_SLOTS],
    /// `thresholds_f64[k]`: the smallest f64 whose reference code is >= k (k in 1..=255).
    thresholds_f64: [f64; THRESHOLD_SLOTS],
    /// The code of each f32 bucket's lowest value.
    bucket_start_f32: [u8; BUCKETS],
    /// The code of each f64 bucket's lowest value.
    bucket_start_f64: [u8; BUCKETS],
    /// `decoded[k]`: [`srgb_decode`] of code k.
    decoded: [f32; 256],
}

static TABLES: LazyLock<Tables> = LazyLock::new(Tables::build);

/// The definition of the 8-bit sRGB code of a linear value, evaluated in f64: clamp to [0, 1]
/// (NaN counts as 0), piecewise sRGB curve (`12.92 c` below 0.0031308, else
/// `1.055 c^(1/2.4) - 0.055`), then `floor(255 v + 0.5)`.
///
/// This is the slow reference that [`srgb_code`] and [`srgb_code_f64`] reproduce exactly.
pub fn srgb_code_reference(linear: f64) -> u8 {
    // `!(x > 0)` also catches NaN.
    let clamped = if linear > 0.0 { linear.min(1.0) } else { 0.0 };
    let encoded = if clamped < 0.0031308 {
        12.92 * clamped
    } else {
        1.055 * clamped.powf(1.0 / 2.4) - 0.055
    };
    // `as u8` saturates; `encoded` is in [0, 1], so the value is in [0.5, 255.5].
    (255.0 * encoded + 0.5).floor() as u8
}

/// The 8-bit sRGB code of a linear value, exactly as [`srgb_code_reference`] computes it for
/// `f64::from(linear)`.
///
/// Values at or below 0 (and -inf) give 0, values at or above 1 (and +inf) give 255, and NaN gives
/// 0. About a nanosecond: a bucket lookup and one comparison, no `powf`.
///
/// ```
/// use cloudfit_histogram::{srgb_code, srgb_decode};
///
/// assert_eq!(srgb_code(0.0), 0);
/// assert_eq!(srgb_code(0.5), 188);
/// assert_eq!(srgb_code(1.0), 255);
/// assert_eq!(srgb_code(f32::NAN), 0);
/// assert_eq!(srgb_code(srgb_decode(100)), 100);
/// ```
#[inline]
#[expect(
    clippy::manual_clamp,
    reason = "clamp keeps NaN; max/min turn it into the low end"
)]
pub fn srgb_code(linear: f32) -> u8 {
    let tables = &*TABLES;
    // `f32::max` returns the other operand when one is NaN, so NaN becomes the low end (code 0).
    let value = linear.max(BUCKET_LOW_F32).min(BELOW_ONE_F32);
    let bucket =
        ((value.to_bits() - BUCKET_LOW_F32.to_bits()) >> (23 - BUCKET_MANTISSA_BITS)) as usize;
    let start = tables.bucket_start_f32[bucket] as usize;
    // Count the thresholds inside the bucket that the value reaches; the table is sorted.
    let mut code = start;
    for step in 1..=MAX_STEPS {
        code += usize::from(value >= tables.thresholds_f32[start + step]);
    }
    code as u8
}

/// The 8-bit sRGB code of a linear f64 value, exactly as [`srgb_code_reference`] computes it.
///
/// Same conventions as [`srgb_code`]: NaN and values at or below 0 give 0, values at or above 1
/// give 255.
///
/// ```
/// use cloudfit_histogram::srgb_code_f64;
///
/// assert_eq!(srgb_code_f64(0.2140), 127);
/// assert_eq!(srgb_code_f64(-3.0), 0);
/// ```
#[inline]
#[expect(
    clippy::manual_clamp,
    reason = "clamp keeps NaN; max/min turn it into the low end"
)]
pub fn srgb_code_f64(linear: f64) -> u8 {
    let tables = &*TABLES;
    let value = linear.max(BUCKET_LOW_F64).min(BELOW_ONE_F64);
    let bucket =
        ((value.to_bits() - BUCKET_LOW_F64.to_bits()) >> (52 - BUCKET_MANTISSA_BITS)) as usize;
    let start = tables.bucket_start_f64[bucket] as usize;
    let mut code = start;
    for step in 1..=MAX_STEPS {
        code += usize::from(value >= tables.thresholds_f64[start + step]);
    }
    code as u8
}

/// The linear value of an 8-bit sRGB code: the standard inverse curve of `v = code / 255`
/// (`v / 12.92` up to 0.04045, else `((v + 0.055) / 1.055)^2.4`), evaluated in f64 and rounded to
/// f32. [`srgb_code`] maps it back to `code`.
///
/// ```
/// use cloudfit_histogram::srgb_decode;
///
/// assert_eq!(srgb_decode(0), 0.0);
/// assert_eq!(srgb_decode(255), 1.0);
/// assert!((srgb_decode(188) - 0.5).abs() < 0.003);
/// ```
#[inline]
pub fn srgb_decode(code: u8) -> f32 {
    TABLES.decoded[usize::from(code)]
}

/// [`srgb_decode`] computed from the formula.
fn decode_formula(code: u8) -> f32 {
    let encoded = f64::from(code) / 255.0;
    let linear = if encoded <= 0.04045 {
        encoded / 12.92
    } else {
        ((encoded + 0.055) / 1.055).powf(2.4)
    };
    linear as f32
}

/// The smallest f32 in [0, 1] whose reference code is at least `code` (`code >= 1`), by bisection
/// over the bit patterns (ordered like the values for non-negative floats).
fn threshold_f32(code: u8) -> f32 {
    // Invariant: reference(lo) < code <= reference(hi).
    let (mut lo, mut hi) = (0.0f32.to_bits(), 1.0f32.to_bits());
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if srgb_code_reference(f64::from(f32::from_bits(mid))) >= code {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    f32::from_bits(hi)
}

/// The smallest f64 in [0, 1] whose reference code is at least `code` (`code >= 1`).
fn threshold_f64(code: u8) -> f64 {
    let (mut lo, mut hi) = (0.0f64.to_bits(), 1.0f64.to_bits());
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if srgb_code_reference(f64::from_bits(mid)) >= code {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    f64::from_bits(hi)
}

impl Tables {
    /// Bisects every threshold and tabulates the buckets.
    fn build() -> Self {
        let mut thresholds_f32 = [f32::INFINITY; THRESHOLD_SLOTS];
        let mut thresholds_f64 = [f64::INFINITY; THRESHOLD_SLOTS];
        thresholds_f32[0] = 0.0;
        thresholds_f64[0] = 0.0;
        for code in 1..=255u8 {
            thresholds_f32[usize::from(code)] = threshold_f32(code);
            thresholds_f64[usize::from(code)] = threshold_f64(code);
        }
        let mut bucket_start_f32 = [0u8; BUCKETS];
        let mut bucket_start_f64 = [0u8; BUCKETS];
        for (bucket, (start_f32, start_f64)) in bucket_start_f32
            .iter_mut()
            .zip(bucket_start_f64.iter_mut())
            .enumerate()
        {
            let low_f32 = bucket_low_f32(bucket);
            let low_f64 = bucket_low_f64(bucket);
            *start_f32 = count_at_or_below(&thresholds_f32[1..=255], low_f32);
            *start_f64 = count_at_or_below(&thresholds_f64[1..=255], low_f64);
        }
        let mut decoded = [0.0f32; 256];
        for (code, value) in (0..=255u8).zip(decoded.iter_mut()) {
            *value = decode_formula(code);
        }
        let tables = Self {
            thresholds_f32,
            thresholds_f64,
            bucket_start_f32,
            bucket_start_f64,
            decoded,
        };
        debug_assert!(tables.max_thresholds_in_a_bucket() <= MAX_STEPS);
        tables
    }

    /// The most thresholds that fall strictly above a bucket's lowest value and below the next
    /// bucket's (or 1 for the last bucket), over both tables.
    fn max_thresholds_in_a_bucket(&self) -> usize {
        let mut most = 0;
        for bucket in 0..BUCKETS {
            let next_f32 = self
                .bucket_start_f32
                .get(bucket + 1)
                .copied()
                .unwrap_or(255);
            let next_f64 = self
                .bucket_start_f64
                .get(bucket + 1)
                .copied()
                .unwrap_or(255);
            most = most
                .max(usize::from(next_f32 - self.bucket_start_f32[bucket]))
                .max(usize::from(next_f64 - self.bucket_start_f64[bucket]));
        }
        most
    }
}

/// The lowest f32 of a bucket.
fn bucket_low_f32(bucket: usize) -> f32 {
    f32::from_bits(BUCKET_LOW_F32.to_bits() + ((bucket as u32) << (23 - BUCKET_MANTISSA_BITS)))
}

/// The lowest f64 of a bucket (the same number as [`bucket_low_f32`]).
fn bucket_low_f64(bucket: usize) -> f64 {
    f64::from_bits(BUCKET_LOW_F64.to_bits() + ((bucket as u64) << (52 - BUCKET_MANTISSA_BITS)))
}

/// How many entries of a sorted slice are at or below `value`, as a code (at most 255 entries).
fn count_at_or_below<T: PartialOrd + Copy>(sorted: &[T], value: T) -> u8 {
    sorted.partition_point(|&threshold| threshold <= value) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_hold_at_most_max_steps_thresholds() {
        assert!(TABLES.max_thresholds_in_a_bucket() <= MAX_STEPS);
        assert_eq!(bucket_low_f32(BUCKETS).to_bits(), 1.0f32.to_bits());
        assert_eq!(bucket_low_f64(BUCKETS).to_bits(), 1.0f64.to_bits());
        assert_eq!(TABLES.bucket_start_f32[0], 0);
        assert!(TABLES.thresholds_f32[1] > BUCKET_LOW_F32);
        assert!(TABLES.thresholds_f32[255] <= BELOW_ONE_F32);
    }
}
