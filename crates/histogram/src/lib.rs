//! Colour histograms over a pixel mask and the histogram similarity of Iwasaki, Dobashi and
//! Yamamoto (eq. 5), with exact sRGB 8-bit encoding.
//!
//! The primary thing provided by this crate is [`Histogram`]: per-channel counts of the 8-bit
//! codes of an RGB image over the compared pixels, with L levels per channel (the paper's L = 256
//! by default, [`DEFAULT_LEVELS`]; any L in 1..=256 bins code `c` into level `c * L / 256`).
//! [`similarity`] is eq. 5,
//!
//! ```text
//! d = (1/3) sum over r, g, b of 1 / (sum_i |h_a(i) - h_b(i)| + 1),    1/3 <= d <= 1,
//! ```
//!
//! where `h(i)` is a channel's histogram normalised to sum 1 over the compared pixels. Channels are
//! independent, so [`ChannelHistogram`] and [`channel_similarity`] work on one channel, and
//! [`ChannelHistogram::l1_distance_counts`] compares raw counts against a fixed histogram without
//! allocating: the hot path of a search that re-bins a render millions of times against one photo.
//! [`srgb_code`] turns linear radiance into the code a PNG writer would store (exactly the f64
//! formula of [`srgb_code_reference`], about a nanosecond a value), [`srgb_decode`] goes back.
//!
//! Conventions: codes are sRGB-encoded 8-bit values; linear values are linear RGB, 1.0 = white.
//! Counts are integers; normalisation and comparison happen in f64, exactly enough that the
//! similarity is symmetric and independent of pixel order and image size at equal content. An
//! empty selection is an error ([`HistogramError::Empty`]), never a NaN.
//!
//! It is not an image loader, a colour-management library or a renderer: it takes 8-bit codes (or
//! linear values to encode) and knows nothing of clouds, cameras or files.
//!
//! ```
//! use cloudfit_histogram::{Histogram, similarity, srgb_code};
//!
//! // A "photo" and a "render" (linear radiance, encoded as a PNG writer would).
//! let photo: Vec<[u8; 3]> = vec![[200, 210, 230], [90, 100, 140], [200, 210, 230]];
//! let render_linear: [[f32; 3]; 3] = [[0.58, 0.64, 0.79], [0.10, 0.13, 0.26], [0.58, 0.64, 0.79]];
//! let render: Vec<[u8; 3]> = render_linear.iter().map(|p| p.map(srgb_code)).collect();
//! let mask = [true, true, false]; // compare the first two pixels only
//!
//! let h_photo = Histogram::from_rgb(&photo, Some(&mask), 256)?;
//! let h_render = Histogram::from_rgb(&render, Some(&mask), 256)?;
//! let d = similarity(&h_photo, &h_render)?;
//! assert!((1.0 / 3.0..=1.0).contains(&d));
//! assert_eq!(similarity(&h_photo, &h_photo)?, 1.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod channel;
mod error;
mod rgb;
mod srgb;

pub use channel::{ChannelHistogram, DEFAULT_LEVELS, MAX_LEVELS, bin_index, channel_similarity};
pub use error::HistogramError;
pub use rgb::{Histogram, similarity};
pub use srgb::{srgb_code, srgb_code_f64, srgb_code_reference, srgb_decode};
