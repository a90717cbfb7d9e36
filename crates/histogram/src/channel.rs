//! One channel's histogram and the per-channel term of eq. 5.

use crate::HistogramError;

/// The most levels a histogram can have: one per 8-bit code.
pub const MAX_LEVELS: usize = 256;

/// The paper's level count L: one level per 8-bit code.
pub const DEFAULT_LEVELS: usize = 256;

/// The level (bin) of an 8-bit code in a histogram of `levels` levels: `code * levels / 256`,
/// rounded down. With 256 levels a code is its own level.
///
/// `levels` must be in 1..=[`MAX_LEVELS`] (the constructors check it); the result is then below
/// `levels`.
///
/// ```
/// use cloudfit_histogram::bin_index;
///
/// assert_eq!(bin_index(200, 256), 200);
/// assert_eq!(bin_index(200, 16), 12);
/// assert_eq!(bin_index(255, 1), 0);
/// ```
#[inline]
pub fn bin_index(code: u8, levels: usize) -> usize {
    usize::from(code) * levels / 256
}

/// Checks a level count for the constructors.
pub(crate) fn check_levels(levels: usize) -> Result<(), HistogramError> {
    if (1..=MAX_LEVELS).contains(&levels) {
        Ok(())
    } else {
        Err(HistogramError::InvalidLevels { levels })
    }
}

/// A histogram of one colour channel: integer counts per level over the compared pixels.
///
/// The normalised histogram h(i) of the paper is `counts[i] / total`; it is never stored, the
/// comparisons work on the integer counts. Invariants (kept by every constructor): 1 to
/// [`MAX_LEVELS`] levels, and `total` is the sum of the counts and is at least 1.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ChannelHistogram {
    /// Pixels per level.
    counts: Vec<u32>,
    /// The sum of `counts`.
    total: u32,
}

impl ChannelHistogram {
    /// A histogram from counts per level (the level count is `counts.len()`).
    ///
    /// # Errors
    ///
    /// [`HistogramError::InvalidLevels`] unless there are 1 to [`MAX_LEVELS`] counts,
    /// [`HistogramError::Empty`] if they sum to 0, [`HistogramError::TooManyPixels`] if the sum
    /// exceeds `u32::MAX`.
    pub fn from_counts(counts: Vec<u32>) -> Result<Self, HistogramError> {
        check_levels(counts.len())?;
        let sum: u64 = counts.iter().map(|&count| u64::from(count)).sum();
        let total = checked_total(sum)?;
        Ok(Self { counts, total })
    }

    /// The histogram of a sequence of 8-bit codes (every code is one pixel), binned into `levels`
    /// levels with [`bin_index`].
    ///
    /// ```
    /// use cloudfit_histogram::ChannelHistogram;
    ///
    /// let pixels: [[u8; 3]; 3] = [[10, 0, 0], [10, 0, 0], [250, 0, 0]];
    /// let red = ChannelHistogram::from_codes(pixels.iter().map(|p| p[0]), 16)?;
    /// assert_eq!(red.counts()[0], 2);
    /// assert_eq!(red.counts()[15], 1);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    ///
    /// # Errors
    ///
    /// [`HistogramError::InvalidLevels`] unless `levels` is in 1..=[`MAX_LEVELS`],
    /// [`HistogramError::Empty`] for no codes, [`HistogramError::TooManyPixels`] for more than
    /// `u32::MAX` codes.
    pub fn from_codes<I>(codes: I, levels: usize) -> Result<Self, HistogramError>
    where
        I: IntoIterator<Item = u8>,
    {
        check_levels(levels)?;
        let mut per_code = [0u64; 256];
        for code in codes {
            per_code[usize::from(code)] += 1;
        }
        Self::from_code_counts(&per_code, levels)
    }

    /// Folds counts per 8-bit code into `levels` levels (already checked).
    pub(crate) fn from_code_counts(
        per_code: &[u64; 256],
        levels: usize,
    ) -> Result<Self, HistogramError> {
        let sum: u64 = per_code.iter().sum();
        let total = checked_total(sum)?;
        let mut counts = vec![0u32; levels];
        for (code, &count) in (0..=255u8).zip(per_code) {
            // No overflow: every level's count is at most `total`, which fits in u32.
            counts[bin_index(code, levels)] += count as u32;
        }
        Ok(Self { counts, total })
    }

    /// The level count L.
    pub fn levels(&self) -> usize {
        self.counts.len()
    }

    /// Pixels per level.
    pub fn counts(&self) -> &[u32] {
        &self.counts
    }

    /// The number of pixels counted (the sum of [`counts`](Self::counts), at least 1).
    pub fn total(&self) -> u32 {
        self.total
    }

    /// The normalised histogram h(i) = `counts[i] / total` for every level; it sums to 1.
    pub fn frequencies(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        let total = f64::from(self.total);
        self.counts
            .iter()
            .map(move |&count| f64::from(count) / total)
    }

    /// The L1 distance `sum_i |h_self(i) - h_other(i)|` between the normalised histograms, in
    /// [0, 2] (0: the same distribution; 2: no level in common).
    ///
    /// Computed exactly in integers (`sum_i |a_i T_b - b_i T_a|`) and divided once by
    /// `T_a T_b` in f64, so it is exactly symmetric and exactly 0 for proportional counts.
    ///
    /// # Errors
    ///
    /// [`HistogramError::LevelMismatch`] if the level counts differ.
    pub fn l1_distance(&self, other: &Self) -> Result<f64, HistogramError> {
        self.l1_distance_counts(&other.counts, other.total)
    }

    /// The L1 distance between this normalised histogram and raw `counts` that sum to `total`,
    /// without building a histogram: the allocation-free hot path for comparing many renders
    /// against one fixed photo histogram (about 0.1 to 0.2 microseconds for 256 levels).
    ///
    /// ```
    /// use cloudfit_histogram::ChannelHistogram;
    ///
    /// let photo = ChannelHistogram::from_counts(vec![1, 1, 0, 0])?;
    /// let mut render = [0u32; 4];
    /// render[1] = 3;
    /// assert_eq!(photo.l1_distance_counts(&render, 3)?, 1.0);
    /// assert_eq!(photo.similarity_counts(&render, 3)?, 0.5);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    ///
    /// # Errors
    ///
    /// [`HistogramError::LevelMismatch`] if `counts.len()` differs from [`levels`](Self::levels),
    /// [`HistogramError::Empty`] if `total` is 0, [`HistogramError::TotalMismatch`] if the counts
    /// do not sum to `total`.
    pub fn l1_distance_counts(&self, counts: &[u32], total: u32) -> Result<f64, HistogramError> {
        if counts.len() != self.counts.len() {
            return Err(HistogramError::LevelMismatch {
                left: self.counts.len(),
                right: counts.len(),
            });
        }
        if total == 0 {
            return Err(HistogramError::Empty);
        }
        let (self_total, other_total) = (u64::from(self.total), u64::from(total));
        let mut other_sum = 0u64;
        // Each term is at most T_a T_b and the terms sum to at most 2 T_a T_b when the counts
        // really sum to `total`; u64 holds that unless both totals exceed about 2^31.5.
        let numerator = if self_total * other_total <= u64::MAX / 2 {
            let mut sum = 0u64;
            for (&mine, &theirs) in self.counts.iter().zip(counts) {
                let term = (u64::from(mine) * other_total).abs_diff(u64::from(theirs) * self_total);
                // Wrapping only happens for counts that do not sum to `total`, rejected below.
                sum = sum.wrapping_add(term);
                other_sum += u64::from(theirs);
            }
            sum as f64
        } else {
            let mut sum = 0u128;
            for (&mine, &theirs) in self.counts.iter().zip(counts) {
                let term = (u64::from(mine) * other_total).abs_diff(u64::from(theirs) * self_total);
                sum += u128::from(term);
                other_sum += u64::from(theirs);
            }
            sum as f64
        };
        if other_sum != other_total {
            return Err(HistogramError::TotalMismatch {
                sum: other_sum,
                total,
            });
        }
        Ok(numerator / (self_total as f64 * other_total as f64))
    }

    /// The earth mover's distance (Wasserstein-1) between this histogram and raw counts summing
    /// to `total`, in levels: `sum_i |H_a(i) - H_b(i)|` over the normalised cumulative
    /// histograms. Unlike the L1 distance of eq. 5 it grows in proportion to how far the values
    /// moved, not only to how many changed level, so it stays informative near an optimum: a
    /// whole histogram shifted by `s` levels is at distance exactly `s`.
    ///
    /// ```
    /// use cloudfit_histogram::ChannelHistogram;
    ///
    /// let photo = ChannelHistogram::from_counts(vec![0, 2, 0, 0])?;
    /// assert_eq!(photo.emd_counts(&[0, 0, 0, 5], 5)?, 2.0);
    /// assert_eq!(photo.emd_counts(&[0, 7, 0, 0], 7)?, 0.0);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    ///
    /// # Errors
    ///
    /// As [`l1_distance_counts`](Self::l1_distance_counts).
    pub fn emd_counts(&self, counts: &[u32], total: u32) -> Result<f64, HistogramError> {
        if counts.len() != self.counts.len() {
            return Err(HistogramError::LevelMismatch {
                left: self.counts.len(),
                right: counts.len(),
            });
        }
        if total == 0 {
            return Err(HistogramError::Empty);
        }
        // Integer cumulative sums scaled to a common denominator T_a T_b: exact and symmetric.
        let (self_total, other_total) = (i128::from(self.total), i128::from(total));
        let (mut cum_self, mut cum_other, mut sum) = (0i128, 0i128, 0i128);
        for (&mine, &theirs) in self.counts.iter().zip(counts) {
            cum_self += i128::from(mine);
            cum_other += i128::from(theirs);
            sum += (cum_self * other_total - cum_other * self_total).abs();
        }
        if cum_other != other_total {
            return Err(HistogramError::TotalMismatch {
                sum: cum_other as u64,
                total,
            });
        }
        Ok(sum as f64 / (self_total as f64 * other_total as f64))
    }

    /// The per-channel similarity of eq. 5, `1 / (L1 + 1)`, of this histogram and raw counts
    /// summing to `total`; in [1/3, 1]. See [`l1_distance_counts`](Self::l1_distance_counts).
    ///
    /// # Errors
    ///
    /// As [`l1_distance_counts`](Self::l1_distance_counts).
    #[inline]
    pub fn similarity_counts(&self, counts: &[u32], total: u32) -> Result<f64, HistogramError> {
        Ok(similarity_from_l1(self.l1_distance_counts(counts, total)?))
    }
}

/// The per-channel term of eq. 5: `1 / (sum_i |h_a(i) - h_b(i)| + 1)`, in [1/3, 1]; 1 for equal
/// normalised histograms, 1/3 for histograms with no level in common.
///
/// ```
/// use cloudfit_histogram::{ChannelHistogram, channel_similarity};
///
/// let a = ChannelHistogram::from_counts(vec![2, 0])?;
/// let b = ChannelHistogram::from_counts(vec![1, 1])?;
/// assert_eq!(channel_similarity(&a, &b)?, 0.5); // L1 = |1 - 0.5| + |0 - 0.5| = 1
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
///
/// [`HistogramError::LevelMismatch`] if the level counts differ.
pub fn channel_similarity(
    a: &ChannelHistogram,
    b: &ChannelHistogram,
) -> Result<f64, HistogramError> {
    Ok(similarity_from_l1(a.l1_distance(b)?))
}

/// `1 / (l1 + 1)`.
#[inline]
fn similarity_from_l1(l1: f64) -> f64 {
    1.0 / (l1 + 1.0)
}

/// A pixel count as a histogram total: at least 1 and at most `u32::MAX`.
fn checked_total(sum: u64) -> Result<u32, HistogramError> {
    match u32::try_from(sum) {
        Ok(0) => Err(HistogramError::Empty),
        Ok(total) => Ok(total),
        Err(_) => Err(HistogramError::TooManyPixels { count: sum }),
    }
}
