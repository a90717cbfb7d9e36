//! Three-channel histograms of 8-bit RGB images and the similarity of eq. 5.

use crate::channel::check_levels;
use crate::{ChannelHistogram, HistogramError, channel_similarity};

/// The histograms of the red, green and blue channels of the same pixels.
///
/// Built from 8-bit codes: a photo's own code values, or a render encoded with
/// [`srgb_code`](crate::srgb_code). All three channels have the same level count.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Histogram {
    /// Red, green, blue.
    channels: [ChannelHistogram; 3],
}

impl Histogram {
    /// The histogram of the pixels whose `mask` entry is `true` (all pixels when `mask` is
    /// `None`), binned into `levels` levels per channel with [`bin_index`](crate::bin_index).
    ///
    /// # Errors
    ///
    /// [`HistogramError::InvalidLevels`] unless `levels` is in 1..=[`MAX_LEVELS`](crate::MAX_LEVELS),
    /// [`HistogramError::MaskLength`] if the mask's length is not the pixel count,
    /// [`HistogramError::Empty`] if no pixel is selected, [`HistogramError::TooManyPixels`] over
    /// `u32::MAX` selected pixels.
    pub fn from_rgb(
        pixels: &[[u8; 3]],
        mask: Option<&[bool]>,
        levels: usize,
    ) -> Result<Self, HistogramError> {
        check_levels(levels)?;
        let mut counts = CodeCounts::new();
        match mask {
            None => counts.count_all(pixels),
            Some(mask) => {
                if mask.len() != pixels.len() {
                    return Err(HistogramError::MaskLength {
                        mask_len: mask.len(),
                        pixel_count: pixels.len(),
                    });
                }
                counts.count_masked(pixels, mask);
            }
        }
        Self::from_code_counts(&counts.merge(), levels)
    }

    /// The histogram of the pixels at `indices` (an index listed twice counts twice), binned into
    /// `levels` levels per channel.
    ///
    /// # Errors
    ///
    /// [`HistogramError::InvalidLevels`], [`HistogramError::Empty`] (no index),
    /// [`HistogramError::TooManyPixels`] as [`from_rgb`](Self::from_rgb), and
    /// [`HistogramError::IndexOutOfRange`] for an index past the end of `pixels`.
    pub fn from_rgb_indices(
        pixels: &[[u8; 3]],
        indices: &[usize],
        levels: usize,
    ) -> Result<Self, HistogramError> {
        check_levels(levels)?;
        let mut counts = CodeCounts::new();
        counts.count_indices(pixels, indices)?;
        Self::from_code_counts(&counts.merge(), levels)
    }

    /// Three channel histograms (red, green, blue) as one; they may count different pixels.
    ///
    /// # Errors
    ///
    /// [`HistogramError::LevelMismatch`] if the channels' level counts differ.
    pub fn from_channels(channels: [ChannelHistogram; 3]) -> Result<Self, HistogramError> {
        for channel in &channels[1..] {
            if channel.levels() != channels[0].levels() {
                return Err(HistogramError::LevelMismatch {
                    left: channels[0].levels(),
                    right: channel.levels(),
                });
            }
        }
        Ok(Self { channels })
    }

    /// Folds per-code counts of the three channels into histograms.
    fn from_code_counts(per_code: &[[u64; 256]; 3], levels: usize) -> Result<Self, HistogramError> {
        Ok(Self {
            channels: [
                ChannelHistogram::from_code_counts(&per_code[0], levels)?,
                ChannelHistogram::from_code_counts(&per_code[1], levels)?,
                ChannelHistogram::from_code_counts(&per_code[2], levels)?,
            ],
        })
    }

    /// The red, green and blue histograms.
    pub fn channels(&self) -> &[ChannelHistogram; 3] {
        &self.channels
    }

    /// The level count L of every channel.
    pub fn levels(&self) -> usize {
        self.channels[0].levels()
    }
}

/// Per-code counts of the three channels, in two sets: alternate pixels go to alternate sets, so
/// that a run of equal codes (a flat sky) does not serialise every increment behind the previous
/// store to the same counter. [`merge`](Self::merge) adds the sets.
struct CodeCounts {
    /// `sets[parity][channel][code]`.
    sets: [[[u64; 256]; 3]; 2],
}

impl CodeCounts {
    /// All zeros.
    fn new() -> Self {
        Self {
            sets: [[[0; 256]; 3]; 2],
        }
    }

    /// Counts every pixel.
    fn count_all(&mut self, pixels: &[[u8; 3]]) {
        let [even, odd] = &mut self.sets;
        let mut pairs = pixels.chunks_exact(2);
        for pair in &mut pairs {
            add_pixel(even, pair[0]);
            add_pixel(odd, pair[1]);
        }
        if let [last] = pairs.remainder() {
            add_pixel(even, *last);
        }
    }

    /// Counts the pixels whose mask entry is `true` (the lengths are equal).
    fn count_masked(&mut self, pixels: &[[u8; 3]], mask: &[bool]) {
        let mut parity = 0;
        for (&pixel, &keep) in pixels.iter().zip(mask) {
            if keep {
                add_pixel(&mut self.sets[parity], pixel);
                parity ^= 1;
            }
        }
    }

    /// Counts the pixels at `indices`.
    fn count_indices(
        &mut self,
        pixels: &[[u8; 3]],
        indices: &[usize],
    ) -> Result<(), HistogramError> {
        let mut parity = 0;
        for &index in indices {
            let pixel = pixels.get(index).ok_or(HistogramError::IndexOutOfRange {
                index,
                pixel_count: pixels.len(),
            })?;
            add_pixel(&mut self.sets[parity], *pixel);
            parity ^= 1;
        }
        Ok(())
    }

    /// The counts per channel and code.
    fn merge(&self) -> [[u64; 256]; 3] {
        let mut merged = self.sets[0];
        for (channel, odd_channel) in merged.iter_mut().zip(&self.sets[1]) {
            for (count, odd_count) in channel.iter_mut().zip(odd_channel) {
                *count += odd_count;
            }
        }
        merged
    }
}

/// Counts one pixel's three codes.
#[inline]
fn add_pixel(counts: &mut [[u64; 256]; 3], [r, g, b]: [u8; 3]) {
    counts[0][usize::from(r)] += 1;
    counts[1][usize::from(g)] += 1;
    counts[2][usize::from(b)] += 1;
}

/// The similarity of eq. 5: `d = (1/3) sum over r, g, b of 1 / (sum_i |h_a(i) - h_b(i)| + 1)`, in
/// [1/3, 1]; exactly 1 for equal normalised histograms, exactly 1/3 when no channel shares a level.
///
/// Symmetric, and independent of pixel order and of image size at equal content.
///
/// # Errors
///
/// [`HistogramError::LevelMismatch`] if the level counts differ.
pub fn similarity(a: &Histogram, b: &Histogram) -> Result<f64, HistogramError> {
    let [ra, ga, ba] = &a.channels;
    let [rb, gb, bb] = &b.channels;
    let sum =
        channel_similarity(ra, rb)? + channel_similarity(ga, gb)? + channel_similarity(ba, bb)?;
    Ok(sum / 3.0)
}
