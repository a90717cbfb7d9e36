//! Convergence plots as PNG-ready pixels: one quantity against seconds, drawn with plotters.
//!
//! The primary thing provided by this crate is [`render_rgb`], which draws a [`Figure`] (a
//! title, an x label and [`Panel`]s stacked over one shared x axis, each with its y label, its
//! [`Series`] and a legend) into an RGB8 buffer. The caller encodes and writes the image with its
//! own writer, so the crate needs no image encoder.
//!
//! It is not a general plotting library (no scatter, bars or log axes; use plotters for those)
//! and knows nothing of clouds: the estimate pipeline decides what the curves are.
//!
//! Conventions: pixel `(0, 0)` is the top-left corner; pixels are stored row by row, three bytes
//! (red, green, blue) each; colours are 8-bit sRGB. Data x grows to the right, y upwards. Points
//! with a NaN or infinite coordinate are skipped and break their line; a series without a finite
//! point is left out (legend included); a figure without data still draws its axes.
//!
//! Text is drawn in DejaVu Sans (version 2.37), bundled in the crate (`fonts/DejaVuSans.ttf`)
//! under the Bitstream Vera licence with its Arev addendum (`fonts/LICENSE`): free to use,
//! copy and redistribute, also within other software, as long as the licence text goes with it;
//! a modified font must be renamed.
//!
//! ```
//! use cloudfit_plot::{Figure, Panel, Series, render_rgb};
//!
//! let history = [(0.0, 0.90), (1.5, 0.97), (4.0, 0.99), (9.0, 0.9995)];
//! let series = [Series { label: "genetic search: best", points: &history, color: [200, 40, 40] }];
//! let panels = [Panel { y_label: "similarity (eq. 5)", series: &series, y_range: None }];
//! let figure = Figure {
//!     title: "Similarity to the photo",
//!     x_label: "time (s)",
//!     panels: &panels,
//!     width: 640,
//!     height: 400,
//! };
//! let rgb = render_rgb(&figure)?;
//! assert_eq!(rgb.len(), 640 * 400 * 3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod error;
mod figure;
mod font;
mod ranges;
mod render;

pub use error::PlotError;
pub use figure::{Figure, MAX_SIDE, MIN_PANEL_HEIGHT, MIN_WIDTH, Panel, Series};
pub use render::render_rgb;
