//! The crate's error type.

/// What can go wrong when building or comparing histograms.
///
/// Every variant carries the numbers needed to see the mistake; none of them is a panic.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum HistogramError {
    /// A mask's length differs from the number of pixels.
    #[error("the mask has {mask_len} entries but the image has {pixel_count} pixels")]
    MaskLength {
        /// Entries in the mask.
        mask_len: usize,
        /// Pixels in the image.
        pixel_count: usize,
    },
    /// A pixel index points past the end of the image.
    #[error("pixel index {index} is outside an image of {pixel_count} pixels")]
    IndexOutOfRange {
        /// The offending index.
        index: usize,
        /// Pixels in the image.
        pixel_count: usize,
    },
    /// No pixel to compare: an empty image, a mask that selects none, counts that sum to 0. A
    /// normalised histogram of no pixels does not exist (it would be 0/0).
    #[error("no pixels to compare (an empty image, or a mask that selects none)")]
    Empty,
    /// A level count outside what the constructor accepts.
    #[error("a histogram needs {min} to {max} levels, got {levels}", min = 1, max = crate::MAX_LEVELS)]
    InvalidLevels {
        /// The level count asked for.
        levels: usize,
    },
    /// Two histograms (or a histogram and raw counts) with different level counts.
    #[error("histograms of {left} and {right} levels cannot be compared")]
    LevelMismatch {
        /// Levels of the first operand.
        left: usize,
        /// Levels of the second operand.
        right: usize,
    },
    /// Raw counts that do not sum to the total given with them.
    #[error("the counts sum to {sum} but the total given is {total}")]
    TotalMismatch {
        /// The actual sum of the counts.
        sum: u64,
        /// The total the caller gave.
        total: u32,
    },
    /// More pixels than a `u32` count holds.
    #[error("{count} pixels is more than the {max} a histogram can count", max = u32::MAX)]
    TooManyPixels {
        /// The number of pixels (or the sum of the counts).
        count: u64,
    },
}
