//! Integration tests of cloudfit-plot: buffer size, where the curves land, NaN breaks, empty
//! data, stacked panels, bad input and deterministic bytes.

mod bad_input;
mod layout;
mod series;

use cloudfit_plot::{Figure, Panel, Series, render_rgb};

/// Width of the test figures.
const WIDTH: u32 = 800;
/// Height of the test figures.
const HEIGHT: u32 = 500;

/// A figure of `panels` at the test size.
fn figure<'a>(panels: &'a [Panel<'a>]) -> Figure<'a> {
    Figure {
        title: "Similarity to the photo",
        x_label: "time (s)",
        panels,
        width: WIDTH,
        height: HEIGHT,
    }
}

/// A panel with automatic y range.
fn panel<'a>(series: &'a [Series<'a>]) -> Panel<'a> {
    Panel {
        y_label: "similarity",
        series,
        y_range: None,
    }
}

/// A series in `color`.
fn series<'a>(points: &'a [(f64, f64)], color: [u8; 3]) -> Series<'a> {
    Series {
        label: "curve",
        points,
        color,
    }
}

/// Renders `figure`, which must succeed, and checks the buffer's size.
fn render(figure: &Figure) -> Vec<u8> {
    let rgb = render_rgb(figure).expect("the figure renders");
    assert_eq!(
        rgb.len(),
        figure.width as usize * figure.height as usize * 3
    );
    rgb
}

/// The `(x, y)` of every pixel of exactly `color`.
fn pixels_of(rgb: &[u8], width: u32, color: [u8; 3]) -> Vec<(u32, u32)> {
    rgb.chunks_exact(3)
        .enumerate()
        .filter(|(_, pixel)| *pixel == color)
        .map(|(index, _)| (index as u32 % width, index as u32 / width))
        .collect()
}

/// The mean row and the column span of the pixels of `color`; panics when there is none.
fn row_and_columns(rgb: &[u8], width: u32, color: [u8; 3]) -> (f64, u32, u32) {
    let pixels = pixels_of(rgb, width, color);
    assert!(!pixels.is_empty(), "no pixel of colour {color:?}");
    let mean_row = pixels.iter().map(|p| f64::from(p.1)).sum::<f64>() / pixels.len() as f64;
    let left = pixels.iter().map(|p| p.0).min().unwrap_or(0);
    let right = pixels.iter().map(|p| p.0).max().unwrap_or(0);
    (mean_row, left, right)
}

/// Red, green and blue test colours, none used by plotters' frame, grid or text.
const RED: [u8; 3] = [200, 30, 40];
const GREEN: [u8; 3] = [30, 150, 60];
const BLUE: [u8; 3] = [40, 80, 210];
const PURPLE: [u8; 3] = [130, 40, 160];
