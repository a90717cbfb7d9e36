//! Convergence plots, the paper's fig. 5: similarity against seconds, drawn into an RGB8 buffer.
//!
//! The primary thing provided by this module is [`render_plot`], which turns a [`PlotSpec`] (a
//! title, two axis labels and a few [`PlotSeries`]) into row-major RGB8 pixels. It needs nothing
//! but `std`: the text comes from a 5 x 9 bitmap font defined below as const data.
//!
//! Conventions: pixel `(0, 0)` is the top-left corner, pixels are stored row by row
//! (index `y * width + x`), colours are 8-bit sRGB triples `[r, g, b]`. Data coordinates grow to
//! the right (x, seconds) and upwards (y, similarity).
//!
//! What is drawn: a white background; a title (text scaled 2x); a framed plot area with light grid
//! lines and outward ticks at "nice" values (1, 2 or 5 x 10^k) labelled with as many decimals as the
//! tick step needs; the x label centred below the axis and the y label written vertically (reading
//! upwards) left of the tick labels; each series as a 2 px polyline (Bresenham with a 2 x 2 brush,
//! clipped to the plot area), a lone finite point as a small square; and a legend box with each
//! series' colour and label, put in the plot-area corner that covers the fewest curve pixels.
//!
//! Ranges: x runs from `min(0, smallest x)` to the largest x (seconds start at 0); y spans the data,
//! padded by 5 % of its span on both sides. Points with a NaN or infinite coordinate are skipped
//! (a polyline breaks there); empty, single-point and constant data get a sensible default range,
//! so nothing divides by zero and nothing panics.
//!
//! ```
//! use cloudfit_estimate::plot::{render_plot, PlotSeries, PlotSpec};
//! let history = [(0.0, 0.90), (1.5, 0.97), (4.0, 0.99), (9.0, 0.9995)];
//! let series = [PlotSeries { label: "GA", points: &history, color: [200, 30, 40] }];
//! let spec = PlotSpec {
//!     title: "Convergence",
//!     x_label: "time [s]",
//!     y_label: "similarity",
//!     series: &series,
//!     width: 640,
//!     height: 400,
//! };
//! let pixels = render_plot(&spec);
//! assert_eq!(pixels.len(), 640 * 400);
//! ```

/// One curve of the plot: a convergence history of `(seconds, similarity)` points in time order.
///
/// Consecutive finite points are joined by a line; a point with a NaN or infinite coordinate is
/// skipped and breaks the line.
#[derive(Debug, Clone, Copy)]
pub struct PlotSeries<'a> {
    /// Text shown in the legend next to the series' colour (ASCII; other characters show as `?`).
    pub label: &'a str,
    /// The points `(x, y)`: x in seconds since the start, y the similarity (eq. 5, in [1/3, 1]).
    pub points: &'a [(f64, f64)],
    /// The line colour, sRGB `[r, g, b]`.
    pub color: [u8; 3],
}

/// Everything [`render_plot`] draws: texts, series and the image size in pixels.
#[derive(Debug, Clone, Copy)]
pub struct PlotSpec<'a> {
    /// Title centred above the plot, drawn at twice the size of the other text.
    pub title: &'a str,
    /// Label centred below the x axis (e.g. `"time [s]"`).
    pub x_label: &'a str,
    /// Label of the y axis, written vertically (reading upwards) left of the tick labels.
    pub y_label: &'a str,
    /// The curves, drawn in order (later ones on top) and listed in the legend in that order.
    pub series: &'a [PlotSeries<'a>],
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
}

/// Renders the plot; returns row-major RGB8 pixels (`width * height` of them, index
/// `y * width + x`).
///
/// Any data is accepted: empty series, a single point, constant values, NaN and infinities give
/// a valid image. A size of zero gives an empty buffer; an image too small for the axes gets the
/// parts that fit (at worst a white image).
///
/// # Panics
///
/// Only where `width * height` pixels cannot be allocated (the product overflows `usize`, or
/// the memory is not there), as for any `Vec`.
#[must_use]
pub fn render_plot(spec: &PlotSpec) -> Vec<[u8; 3]> {
    let n_pixels = spec
        .width
        .checked_mul(spec.height)
        .expect("plot size: width * height overflows usize");
    let mut canvas = Canvas::new(spec.width, spec.height, n_pixels);
    if n_pixels == 0 {
        return canvas.pixels;
    }
    let layout = Layout::new(spec);
    draw_frame_and_texts(&mut canvas, spec, &layout);
    if let Some(plot) = &layout.plot {
        for series in spec.series {
            draw_series(&mut canvas, plot, series);
        }
        draw_legend(&mut canvas, spec, plot, layout.text_scale);
    }
    canvas.pixels
}

/// Background colour.
const WHITE: [u8; 3] = [255, 255, 255];
/// Colour of the frame, the ticks and all text.
const INK: [u8; 3] = [0, 0, 0];
/// Colour of the grid lines at the ticks.
const GRID: [u8; 3] = [228, 228, 228];
/// Colour of the legend's border.
const LEGEND_BORDER: [u8; 3] = [140, 140, 140];

/// At most this many tick intervals on the y axis (the spacing check may allow fewer).
const MAX_TICK_INTERVALS: usize = 7;
/// At most this many tick intervals on the x axis, as far as the labels fit side by side.
const MAX_X_TICK_INTERVALS: usize = 10;
/// Fraction of the y data span added below and above the data.
const Y_PADDING_FRACTION: f64 = 0.05;
/// Data values beyond this magnitude are clamped when choosing the range, so spans stay finite.
const RANGE_LIMIT: f64 = f64::MAX / 4.0;

/// Pixel rectangle, bounds inclusive: `left..=right` by `top..=bottom`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    left: i64,
    top: i64,
    right: i64,
    bottom: i64,
}

impl Rect {
    /// Whether pixel `(x, y)` lies inside.
    fn contains(&self, x: i64, y: i64) -> bool {
        x >= self.left && x <= self.right && y >= self.top && y <= self.bottom
    }

    /// Width in pixels.
    fn width(&self) -> i64 {
        self.right - self.left + 1
    }

    /// Height in pixels.
    fn height(&self) -> i64 {
        self.bottom - self.top + 1
    }
}

/// The pixel buffer with bounds-checked drawing primitives.
struct Canvas {
    /// Width in pixels.
    width: i64,
    /// Height in pixels.
    height: i64,
    /// Row-major RGB8 pixels.
    pixels: Vec<[u8; 3]>,
    /// Row-major flags of the pixels a series has drawn (for the legend placement).
    curve_mask: Vec<bool>,
}

impl Canvas {
    /// A white canvas of `n_pixels = width * height` pixels.
    fn new(width: usize, height: usize, n_pixels: usize) -> Self {
        Self {
            width: i64::try_from(width).unwrap_or(i64::MAX),
            height: i64::try_from(height).unwrap_or(i64::MAX),
            pixels: vec![WHITE; n_pixels],
            curve_mask: vec![false; n_pixels],
        }
    }

    /// Buffer index of pixel `(x, y)`, `None` outside the canvas.
    fn index(&self, x: i64, y: i64) -> Option<usize> {
        if x < 0 || y < 0 || x >= self.width || y >= self.height {
            return None;
        }
        usize::try_from(y * self.width + x).ok()
    }

    /// Sets pixel `(x, y)`; pixels outside the canvas are ignored.
    fn set(&mut self, x: i64, y: i64, color: [u8; 3]) {
        if let Some(index) = self.index(x, y) {
            self.pixels[index] = color;
        }
    }

    /// Fills `rect`, clipped to the canvas.
    fn fill_rect(&mut self, rect: Rect, color: [u8; 3]) {
        let left = rect.left.max(0);
        let right = rect.right.min(self.width - 1);
        let top = rect.top.max(0);
        let bottom = rect.bottom.min(self.height - 1);
        for y in top..=bottom {
            for x in left..=right {
                self.set(x, y, color);
            }
        }
    }

    /// Draws the one-pixel outline of `rect`.
    fn outline_rect(&mut self, rect: Rect, color: [u8; 3]) {
        self.fill_rect(
            Rect {
                bottom: rect.top,
                ..rect
            },
            color,
        );
        self.fill_rect(
            Rect {
                top: rect.bottom,
                ..rect
            },
            color,
        );
        self.fill_rect(
            Rect {
                right: rect.left,
                ..rect
            },
            color,
        );
        self.fill_rect(
            Rect {
                left: rect.right,
                ..rect
            },
            color,
        );
    }

    /// Sets pixel `(x, y)` with a series colour, if it lies in `clip`, and marks it as curve.
    fn set_curve(&mut self, x: i64, y: i64, color: [u8; 3], clip: &Rect) {
        if clip.contains(x, y)
            && let Some(index) = self.index(x, y)
        {
            self.pixels[index] = color;
            self.curve_mask[index] = true;
        }
    }

    /// Number of curve pixels inside `rect`.
    fn curve_pixels_in(&self, rect: Rect) -> usize {
        let mut count = 0;
        for y in rect.top.max(0)..=rect.bottom.min(self.height - 1) {
            for x in rect.left.max(0)..=rect.right.min(self.width - 1) {
                if let Some(index) = self.index(x, y) {
                    count += usize::from(self.curve_mask[index]);
                }
            }
        }
        count
    }
}

/// Width in pixels of a glyph bitmap.
const GLYPH_WIDTH: i64 = 5;
/// Rows of a glyph bitmap: 7 from the cap line to the baseline, then 2 for descenders.
const GLYPH_HEIGHT: i64 = 9;
/// Horizontal advance from one character to the next, in unscaled pixels.
const GLYPH_ADVANCE: i64 = 6;

/// Bitmap font for ASCII 32 (`' '`) to 126 (`'~'`), one glyph per entry, drawn for this module.
///
/// Each glyph is 9 rows of 5 pixels, top row first; in a row, bit 4 (0x10) is the leftmost pixel
/// and bit 0 the rightmost. Rows 0..=6 run from the cap line to the baseline, rows 7 and 8 hold
/// descenders (g, j, p, q, y, the comma and the underscore).
const FONT: [[u8; 9]; 95] = [
    [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00], // ' '
    [0x04, 0x04, 0x04, 0x04, 0x04, 0x00, 0x04, 0x00, 0x00], // '!'
    [0x0A, 0x0A, 0x0A, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00], // '"'
    [0x0A, 0x0A, 0x1F, 0x0A, 0x1F, 0x0A, 0x0A, 0x00, 0x00], // '#'
    [0x04, 0x0F, 0x14, 0x0E, 0x05, 0x1E, 0x04, 0x00, 0x00], // '$'
    [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03, 0x00, 0x00], // '%'
    [0x0C, 0x12, 0x14, 0x08, 0x15, 0x12, 0x0D, 0x00, 0x00], // '&'
    [0x04, 0x04, 0x08, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00], // '\''
    [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02, 0x00, 0x00], // '('
    [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08, 0x00, 0x00], // ')'
    [0x00, 0x04, 0x15, 0x0E, 0x15, 0x04, 0x00, 0x00, 0x00], // '*'
    [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00, 0x00, 0x00], // '+'
    [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C, 0x04, 0x08], // ','
    [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00, 0x00, 0x00], // '-'
    [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C, 0x00, 0x00], // '.'
    [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00, 0x00, 0x00], // '/'
    [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E, 0x00, 0x00], // '0'
    [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E, 0x00, 0x00], // '1'
    [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F, 0x00, 0x00], // '2'
    [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E, 0x00, 0x00], // '3'
    [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02, 0x00, 0x00], // '4'
    [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E, 0x00, 0x00], // '5'
    [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E, 0x00, 0x00], // '6'
    [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08, 0x00, 0x00], // '7'
    [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E, 0x00, 0x00], // '8'
    [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C, 0x00, 0x00], // '9'
    [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00, 0x00, 0x00], // ':'
    [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x04, 0x08, 0x00], // ';'
    [0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02, 0x00, 0x00], // '<'
    [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00, 0x00, 0x00], // '='
    [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08, 0x00, 0x00], // '>'
    [0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04, 0x00, 0x00], // '?'
    [0x0E, 0x11, 0x01, 0x0D, 0x15, 0x15, 0x0E, 0x00, 0x00], // '@'
    [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11, 0x00, 0x00], // 'A'
    [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E, 0x00, 0x00], // 'B'
    [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E, 0x00, 0x00], // 'C'
    [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C, 0x00, 0x00], // 'D'
    [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F, 0x00, 0x00], // 'E'
    [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10, 0x00, 0x00], // 'F'
    [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F, 0x00, 0x00], // 'G'
    [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11, 0x00, 0x00], // 'H'
    [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E, 0x00, 0x00], // 'I'
    [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C, 0x00, 0x00], // 'J'
    [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11, 0x00, 0x00], // 'K'
    [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F, 0x00, 0x00], // 'L'
    [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11, 0x00, 0x00], // 'M'
    [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11, 0x00, 0x00], // 'N'
    [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E, 0x00, 0x00], // 'O'
    [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10, 0x00, 0x00], // 'P'
    [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D, 0x00, 0x00], // 'Q'
    [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11, 0x00, 0x00], // 'R'
    [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E, 0x00, 0x00], // 'S'
    [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x00, 0x00], // 'T'
    [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E, 0x00, 0x00], // 'U'
    [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04, 0x00, 0x00], // 'V'
    [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A, 0x00, 0x00], // 'W'
    [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11, 0x00, 0x00], // 'X'
    [0x11, 0x11, 0x0A, 0x04, 0x04, 0x04, 0x04, 0x00, 0x00], // 'Y'
    [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F, 0x00, 0x00], // 'Z'
    [0x0E, 0x08, 0x08, 0x08, 0x08, 0x08, 0x0E, 0x00, 0x00], // '['
    [0x00, 0x10, 0x08, 0x04, 0x02, 0x01, 0x00, 0x00, 0x00], // '\\'
    [0x0E, 0x02, 0x02, 0x02, 0x02, 0x02, 0x0E, 0x00, 0x00], // ']'
    [0x04, 0x0A, 0x11, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00], // '^'
    [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F, 0x00], // '_'
    [0x08, 0x04, 0x02, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00], // '`'
    [0x00, 0x00, 0x0E, 0x01, 0x0F, 0x11, 0x0F, 0x00, 0x00], // 'a'
    [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x1E, 0x00, 0x00], // 'b'
    [0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E, 0x00, 0x00], // 'c'
    [0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F, 0x00, 0x00], // 'd'
    [0x00, 0x00, 0x0E, 0x11, 0x1F, 0x10, 0x0E, 0x00, 0x00], // 'e'
    [0x06, 0x09, 0x08, 0x1C, 0x08, 0x08, 0x08, 0x00, 0x00], // 'f'
    [0x00, 0x00, 0x0F, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x0E], // 'g'
    [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11, 0x00, 0x00], // 'h'
    [0x04, 0x00, 0x0C, 0x04, 0x04, 0x04, 0x0E, 0x00, 0x00], // 'i'
    [0x02, 0x00, 0x06, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C], // 'j'
    [0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12, 0x00, 0x00], // 'k'
    [0x0C, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E, 0x00, 0x00], // 'l'
    [0x00, 0x00, 0x1A, 0x15, 0x15, 0x15, 0x15, 0x00, 0x00], // 'm'
    [0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11, 0x00, 0x00], // 'n'
    [0x00, 0x00, 0x0E, 0x11, 0x11, 0x11, 0x0E, 0x00, 0x00], // 'o'
    [0x00, 0x00, 0x1E, 0x11, 0x11, 0x11, 0x1E, 0x10, 0x10], // 'p'
    [0x00, 0x00, 0x0F, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x01], // 'q'
    [0x00, 0x00, 0x16, 0x19, 0x10, 0x10, 0x10, 0x00, 0x00], // 'r'
    [0x00, 0x00, 0x0F, 0x10, 0x0E, 0x01, 0x1E, 0x00, 0x00], // 's'
    [0x08, 0x08, 0x1C, 0x08, 0x08, 0x09, 0x06, 0x00, 0x00], // 't'
    [0x00, 0x00, 0x11, 0x11, 0x11, 0x13, 0x0D, 0x00, 0x00], // 'u'
    [0x00, 0x00, 0x11, 0x11, 0x11, 0x0A, 0x04, 0x00, 0x00], // 'v'
    [0x00, 0x00, 0x11, 0x11, 0x15, 0x15, 0x0A, 0x00, 0x00], // 'w'
    [0x00, 0x00, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x00, 0x00], // 'x'
    [0x00, 0x00, 0x11, 0x11, 0x11, 0x11, 0x0F, 0x01, 0x0E], // 'y'
    [0x00, 0x00, 0x1F, 0x02, 0x04, 0x08, 0x1F, 0x00, 0x00], // 'z'
    [0x03, 0x04, 0x04, 0x08, 0x04, 0x04, 0x03, 0x00, 0x00], // '{'
    [0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04, 0x00], // '|'
    [0x18, 0x04, 0x04, 0x02, 0x04, 0x04, 0x18, 0x00, 0x00], // '}'
    [0x00, 0x00, 0x08, 0x15, 0x02, 0x00, 0x00, 0x00, 0x00], // '~'
];

/// The glyph of `character`; characters outside ASCII 32..=126 show as `?`.
fn glyph(character: char) -> &'static [u8; 9] {
    let code = u32::from(character);
    let index = if (32..=126).contains(&code) {
        code - 32
    } else {
        u32::from('?') - 32
    };
    &FONT[index as usize]
}

/// Width in pixels of `text` at integer `scale` (no spacing after the last character).
fn text_width(text: &str, scale: i64) -> i64 {
    let n_chars = i64::try_from(text.chars().count()).unwrap_or(i64::MAX / 64);
    if n_chars == 0 {
        0
    } else {
        (n_chars * GLYPH_ADVANCE - 1) * scale
    }
}

/// Height in pixels of a line of text at integer `scale`, descenders included.
fn text_height(scale: i64) -> i64 {
    GLYPH_HEIGHT * scale
}

/// Draws `text` horizontally with its top-left corner at `(left, top)`.
fn draw_text(canvas: &mut Canvas, left: i64, top: i64, text: &str, scale: i64, color: [u8; 3]) {
    for (char_idx, character) in text.chars().enumerate() {
        let char_left =
            left + i64::try_from(char_idx).unwrap_or(i64::MAX / 64) * GLYPH_ADVANCE * scale;
        // Everything further right is off the canvas.
        if char_left >= canvas.width {
            break;
        }
        for_each_glyph_pixel(character, scale, |u, v| {
            canvas.set(char_left + u, top + v, color)
        });
    }
}

/// Draws `text` rotated a quarter turn anticlockwise (reading upwards): the tops of the glyphs
/// face left, the text starts at the bottom-left corner `(left, bottom)`.
fn draw_text_upwards(
    canvas: &mut Canvas,
    left: i64,
    bottom: i64,
    text: &str,
    scale: i64,
    color: [u8; 3],
) {
    for (char_idx, character) in text.chars().enumerate() {
        let char_start = i64::try_from(char_idx).unwrap_or(i64::MAX / 64) * GLYPH_ADVANCE * scale;
        // Everything further along is above the canvas.
        if bottom - char_start < 0 {
            break;
        }
        // Unrotated (u, v) = (along the text, down the glyph) maps to (left + v, bottom - u).
        for_each_glyph_pixel(character, scale, |u, v| {
            canvas.set(left + v, bottom - (char_start + u), color);
        });
    }
}

/// Calls `plot(u, v)` for every set pixel of the glyph of `character` at integer `scale`, with
/// `u` to the right and `v` down from the glyph's top-left corner.
fn for_each_glyph_pixel(character: char, scale: i64, mut plot: impl FnMut(i64, i64)) {
    for (row_idx, &row) in glyph(character).iter().enumerate() {
        let row_idx = row_idx as i64;
        for col_idx in 0..GLYPH_WIDTH {
            // Bit 4 is the leftmost column.
            if row & (0x10 >> col_idx) == 0 {
                continue;
            }
            for sub_v in 0..scale {
                for sub_u in 0..scale {
                    plot(col_idx * scale + sub_u, row_idx * scale + sub_v);
                }
            }
        }
    }
}

/// Tick positions along one axis.
#[derive(Debug, Clone, PartialEq)]
struct Ticks {
    /// Distance between neighbouring ticks, a "nice" number 1, 2 or 5 x 10^k (0 for no ticks).
    step: f64,
    /// Tick values, increasing, all within the range asked for.
    values: Vec<f64>,
}

impl Ticks {
    /// The tick labels, each with the decimals the step needs.
    fn labels(&self) -> Vec<String> {
        let decimals = decimals_for_step(self.step);
        self.values
            .iter()
            .map(|&value| format_tick(value, self.step, decimals))
            .collect()
    }
}

/// Ticks at the multiples of the smallest nice step (1, 2 or 5 x 10^k) that splits `lo..=hi`
/// into at most `max_intervals` intervals; e.g. `0..7.3` with 7 intervals gives 0, 2, 4, 6.
/// Where that step leaves fewer than two ticks in the range, a smaller nice step gives two or more
/// (up to 6).
///
/// An empty, reversed or non-finite range, or `max_intervals == 0`, gives no ticks.
fn nice_ticks(lo: f64, hi: f64, max_intervals: usize) -> Ticks {
    let none = Ticks {
        step: 0.0,
        values: Vec::new(),
    };
    let span = hi - lo;
    if max_intervals == 0 || !span.is_finite() || span <= 0.0 {
        return none;
    }
    let raw_step = span / max_intervals as f64;
    let magnitude = 10f64.powf(raw_step.log10().floor());
    if !magnitude.is_finite() || magnitude <= 0.0 {
        return none;
    }
    // The first nice step not below the raw step (a little slack for rounding in the division).
    let mut step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|mantissa| mantissa * magnitude)
        .find(|&step| step >= raw_step * (1.0 - 1e-9))
        .unwrap_or(10.0 * magnitude);
    let mut values = multiples_within(lo, hi, step);
    // A range that holds fewer than two multiples (0.97..0.9995 in steps of 0.05) gets the next
    // smaller nice steps, which needs at most three: two steps down at least halve the step.
    for _ in 0..4 {
        if values.len() >= 2 {
            break;
        }
        step = next_smaller_nice(step);
        values = multiples_within(lo, hi, step);
    }
    if values.is_empty() {
        return none;
    }
    Ticks { step, values }
}

/// The integer multiples of `step` within `lo..=hi` (a little slack for rounding), at most 1001.
fn multiples_within(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    // Integer multiples, so that rounding errors do not accumulate.
    let first = (lo / step - 1e-9).ceil();
    let last = (hi / step + 1e-9).floor();
    if !(first.is_finite() && last.is_finite()) || last < first || last - first > 1000.0 {
        return Vec::new();
    }
    (0..=(last - first) as i64)
        .map(|k| (first + k as f64) * step)
        .collect()
}

/// The nice number (1, 2 or 5 x 10^k) below the nice number `step`.
fn next_smaller_nice(step: f64) -> f64 {
    let magnitude = 10f64.powf((step.log10() + 1e-9).floor());
    let mantissa = step / magnitude;
    if mantissa > 3.0 {
        2.0 * magnitude
    } else if mantissa > 1.5 {
        magnitude
    } else {
        0.5 * magnitude
    }
}

/// Decimals that show a tick step exactly: 0 for steps of 1 and above, 3 for 0.005, 2 for 0.01.
fn decimals_for_step(step: f64) -> usize {
    if !(step.is_finite() && step > 0.0) {
        return 0;
    }
    // The slack keeps exact powers of ten (log10 may land a hair off an integer) in place.
    let decimals = -(step.log10() + 1e-9).floor();
    decimals.clamp(0.0, 15.0) as usize
}

/// Formats a tick value with `decimals` decimals, without a "-0" for a zero tick.
fn format_tick(value: f64, step: f64, decimals: usize) -> String {
    let value = if value.abs() < step * 1e-6 {
        0.0
    } else {
        value
    };
    format!("{value:.decimals$}")
}

/// Data range of one axis, `lo < hi`, both finite.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisRange {
    /// Data value at the left or bottom edge of the plot area.
    lo: f64,
    /// Data value at the right or top edge of the plot area.
    hi: f64,
}

impl AxisRange {
    /// `lo..hi` where that is a finite non-empty range; otherwise a small range around `lo`.
    fn widened(lo: f64, hi: f64) -> Self {
        let lo = lo.clamp(-RANGE_LIMIT, RANGE_LIMIT);
        let hi = hi.clamp(-RANGE_LIMIT, RANGE_LIMIT);
        if hi > lo && (hi - lo).is_finite() {
            return Self { lo, hi };
        }
        let half_width = if lo.abs() > 1e-300 {
            0.05 * lo.abs()
        } else {
            0.5
        };
        Self {
            lo: lo - half_width,
            hi: lo + half_width,
        }
    }
}

/// The x and y ranges of the plot from the finite points of all series.
///
/// x runs from `min(0, smallest x)` to `max(0, largest x)` (0..1 when every x is 0); y from the
/// smallest to the largest y, padded by [`Y_PADDING_FRACTION`] of the span on both sides. Without
/// any finite point both ranges are 0..1.
fn data_ranges(series: &[PlotSeries]) -> (AxisRange, AxisRange) {
    let mut x_min = f64::INFINITY;
    let mut x_max = f64::NEG_INFINITY;
    let mut y_min = f64::INFINITY;
    let mut y_max = f64::NEG_INFINITY;
    for &(x, y) in series.iter().flat_map(|series| series.points) {
        if x.is_finite() && y.is_finite() {
            x_min = x_min.min(x.clamp(-RANGE_LIMIT, RANGE_LIMIT));
            x_max = x_max.max(x.clamp(-RANGE_LIMIT, RANGE_LIMIT));
            y_min = y_min.min(y.clamp(-RANGE_LIMIT, RANGE_LIMIT));
            y_max = y_max.max(y.clamp(-RANGE_LIMIT, RANGE_LIMIT));
        }
    }
    if x_min > x_max {
        let unit = AxisRange { lo: 0.0, hi: 1.0 };
        return (unit, unit);
    }
    // Both ends are clamped to the range limit, so the span is finite; it is empty only when every
    // x is zero.
    let (x_lo, x_hi) = (x_min.min(0.0), x_max.max(0.0));
    let x_range = AxisRange {
        lo: x_lo,
        hi: if x_hi > x_lo { x_hi } else { x_lo + 1.0 },
    };
    let y_pad = Y_PADDING_FRACTION * (y_max - y_min);
    let y_range = AxisRange::widened(y_min - y_pad, y_max + y_pad);
    (x_range, y_range)
}

/// The plot area in pixels and the data ranges it shows.
#[derive(Debug, Clone)]
struct PlotArea {
    /// Pixels where data is drawn; the frame lies one pixel outside.
    rect: Rect,
    /// Data range across the area, left to right.
    x_range: AxisRange,
    /// Data range across the area, bottom to top.
    y_range: AxisRange,
    /// Ticks of the x axis.
    x_ticks: Ticks,
    /// Ticks of the y axis.
    y_ticks: Ticks,
}

impl PlotArea {
    /// Pixel column (fractional) of data value `x`.
    fn column(&self, x: f64) -> f64 {
        let t = (x - self.x_range.lo) / (self.x_range.hi - self.x_range.lo);
        self.rect.left as f64 + t * (self.rect.width() - 1) as f64
    }

    /// Pixel row (fractional) of data value `y`.
    fn row(&self, y: f64) -> f64 {
        let t = (y - self.y_range.lo) / (self.y_range.hi - self.y_range.lo);
        self.rect.bottom as f64 - t * (self.rect.height() - 1) as f64
    }
}

/// Positions of everything but the curves and the legend.
#[derive(Debug, Clone)]
struct Layout {
    /// Scale of the ordinary text (the title uses twice this).
    text_scale: i64,
    /// Gap between elements, in pixels.
    gap: i64,
    /// Length of a tick mark, in pixels.
    tick_length: i64,
    /// The plot area, `None` when the image is too small for one.
    plot: Option<PlotArea>,
}

impl Layout {
    /// Lays out the plot of `spec`, whose width and height are not zero.
    fn new(spec: &PlotSpec) -> Self {
        let width = i64::try_from(spec.width).unwrap_or(i64::MAX / 4);
        let height = i64::try_from(spec.height).unwrap_or(i64::MAX / 4);
        // Text grows with the image: 1x up to 1279 x 799, 2x up to 1919 x 1199, and so on.
        let text_scale = (width / 640).min(height / 400).clamp(1, 4);
        let gap = 4 * text_scale;
        let tick_length = 4 * text_scale;
        let line = text_height(text_scale);
        let title_height = if spec.title.is_empty() {
            0
        } else {
            text_height(2 * text_scale) + gap
        };
        let x_label_height = if spec.x_label.is_empty() {
            0
        } else {
            line + gap
        };
        let y_label_width = if spec.y_label.is_empty() {
            0
        } else {
            line + gap
        };
        // Vertical layout first: it fixes the plot height, which the y ticks depend on.
        let top = gap + title_height + line / 2 + gap;
        let bottom = height - 1 - (gap + x_label_height + line + gap + tick_length);
        let (x_range, y_range) = data_ranges(spec.series);
        let plot_height = bottom - top + 1;
        let max_y_intervals = usize::try_from(plot_height / (3 * line)).unwrap_or(0);
        let y_ticks = nice_ticks(
            y_range.lo,
            y_range.hi,
            max_y_intervals.clamp(1, MAX_TICK_INTERVALS),
        );
        let y_label_max = y_ticks
            .labels()
            .iter()
            .map(|label| text_width(label, text_scale))
            .max()
            .unwrap_or(0);
        let left = gap + y_label_width + y_label_max + gap + tick_length;
        let right = width - 1 - (gap + 3 * GLYPH_ADVANCE * text_scale);
        let plot_width = right - left + 1;
        if plot_width < 2 || plot_height < 2 {
            return Self {
                text_scale,
                gap,
                tick_length,
                plot: None,
            };
        }
        // The most x intervals whose labels fit side by side with two characters between them.
        let x_ticks = (1..=MAX_X_TICK_INTERVALS)
            .rev()
            .map(|max_intervals| nice_ticks(x_range.lo, x_range.hi, max_intervals))
            .find(|ticks| {
                let labels = ticks.labels();
                let widest = labels
                    .iter()
                    .map(|l| text_width(l, text_scale))
                    .max()
                    .unwrap_or(0);
                let needed = (widest + 2 * GLYPH_ADVANCE * text_scale) * labels.len() as i64;
                needed <= plot_width
            })
            .unwrap_or_else(|| nice_ticks(x_range.lo, x_range.hi, 1));
        let rect = Rect {
            left,
            top,
            right,
            bottom,
        };
        Self {
            text_scale,
            gap,
            tick_length,
            plot: Some(PlotArea {
                rect,
                x_range,
                y_range,
                x_ticks,
                y_ticks,
            }),
        }
    }
}

/// Draws the title, and where there is a plot area its grid, frame, ticks, tick labels and axis
/// labels.
fn draw_frame_and_texts(canvas: &mut Canvas, spec: &PlotSpec, layout: &Layout) {
    let scale = layout.text_scale;
    let gap = layout.gap;
    let line = text_height(scale);
    let title_width = text_width(spec.title, 2 * scale);
    // Centred; a title wider than the image starts at its left edge.
    let title_left = ((canvas.width - title_width) / 2).max(0);
    draw_text(canvas, title_left, gap, spec.title, 2 * scale, INK);
    let Some(plot) = &layout.plot else {
        return;
    };
    let rect = plot.rect;
    let frame = Rect {
        left: rect.left - 1,
        top: rect.top - 1,
        right: rect.right + 1,
        bottom: rect.bottom + 1,
    };
    // Grid lines, ticks and tick labels of the x axis.
    for (value, label) in plot.x_ticks.values.iter().zip(plot.x_ticks.labels()) {
        let column = plot.column(*value).round();
        if !(column >= rect.left as f64 - 0.5 && column <= rect.right as f64 + 0.5) {
            continue;
        }
        let column = column as i64;
        canvas.fill_rect(
            Rect {
                left: column,
                right: column,
                ..rect
            },
            GRID,
        );
        let tick_bottom = frame.bottom + layout.tick_length;
        canvas.fill_rect(
            Rect {
                left: column,
                top: frame.bottom,
                right: column,
                bottom: tick_bottom,
            },
            INK,
        );
        let label_width = text_width(&label, scale);
        let label_left = (column - label_width / 2).clamp(0, (canvas.width - label_width).max(0));
        draw_text(canvas, label_left, tick_bottom + gap, &label, scale, INK);
    }
    // Grid lines, ticks and tick labels of the y axis.
    for (value, label) in plot.y_ticks.values.iter().zip(plot.y_ticks.labels()) {
        let row = plot.row(*value).round();
        if !(row >= rect.top as f64 - 0.5 && row <= rect.bottom as f64 + 0.5) {
            continue;
        }
        let row = row as i64;
        canvas.fill_rect(
            Rect {
                top: row,
                bottom: row,
                ..rect
            },
            GRID,
        );
        let tick_left = frame.left - layout.tick_length;
        canvas.fill_rect(
            Rect {
                left: tick_left,
                top: row,
                right: frame.left,
                bottom: row,
            },
            INK,
        );
        let label_width = text_width(&label, scale);
        // Centred on the tick by the cap height (the 7 rows above the baseline).
        draw_text(
            canvas,
            tick_left - gap - label_width,
            row - 7 * scale / 2,
            &label,
            scale,
            INK,
        );
    }
    canvas.outline_rect(frame, INK);
    // Axis labels: x centred below the tick labels, y upwards at the left edge.
    let x_label_width = text_width(spec.x_label, scale);
    let x_label_left = (rect.left + (rect.width() - x_label_width) / 2)
        .clamp(0, (canvas.width - x_label_width).max(0));
    let x_label_top = frame.bottom + layout.tick_length + gap + line + gap;
    draw_text(canvas, x_label_left, x_label_top, spec.x_label, scale, INK);
    let y_label_length = text_width(spec.y_label, scale);
    let y_label_bottom = (rect.top + (rect.height() + y_label_length) / 2).min(canvas.height - 1);
    draw_text_upwards(canvas, gap, y_label_bottom, spec.y_label, scale, INK);
}

/// Draws one series: its polylines 2 px thick, and a small square for a point with no finite
/// neighbour, all clipped to the plot area.
fn draw_series(canvas: &mut Canvas, plot: &PlotArea, series: &PlotSeries) {
    let finite = |&(x, y): &(f64, f64)| x.is_finite() && y.is_finite();
    let pixel = |&(x, y): &(f64, f64)| (plot.column(x), plot.row(y));
    let points = series.points;
    for (point_idx, point) in points.iter().enumerate() {
        if !finite(point) {
            continue;
        }
        let next = points.get(point_idx + 1).filter(|next| finite(next));
        if let Some(next) = next {
            draw_thick_segment(canvas, &plot.rect, pixel(point), pixel(next), series.color);
        }
        let has_previous = point_idx > 0 && finite(&points[point_idx - 1]);
        if next.is_none() && !has_previous {
            let (column, row) = pixel(point);
            if let (Some(column), Some(row)) = (to_pixel(column), to_pixel(row)) {
                for y in row - 1..=row + 2 {
                    for x in column - 1..=column + 2 {
                        canvas.set_curve(x, y, series.color, &plot.rect);
                    }
                }
            }
        }
    }
}

/// Nearest pixel index of a fractional coordinate that lies near the canvas, `None` otherwise.
fn to_pixel(coordinate: f64) -> Option<i64> {
    // Anything farther out than this cannot touch an image that fits in memory.
    let limit = 1e15;
    (coordinate.is_finite() && coordinate.abs() < limit).then(|| coordinate.round() as i64)
}

/// Draws the segment from `start` to `end` (fractional pixels) 2 px thick, clipped to `clip`.
fn draw_thick_segment(
    canvas: &mut Canvas,
    clip: &Rect,
    start: (f64, f64),
    end: (f64, f64),
    color: [u8; 3],
) {
    // Clip in floating point first, so that the integer line never runs far outside.
    let bounds = (
        clip.left as f64 - 1.0,
        clip.top as f64 - 1.0,
        clip.right as f64 + 1.0,
        clip.bottom as f64 + 1.0,
    );
    let Some((start, end)) = clip_segment(start, end, bounds) else {
        return;
    };
    // The 2 x 2 brush covers (x, y)..=(x + 1, y + 1): shift by half a pixel to centre it.
    let (Some(x0), Some(y0), Some(x1), Some(y1)) = (
        to_pixel(start.0 - 0.5),
        to_pixel(start.1 - 0.5),
        to_pixel(end.0 - 0.5),
        to_pixel(end.1 - 0.5),
    ) else {
        return;
    };
    bresenham(x0, y0, x1, y1, |x, y| {
        canvas.set_curve(x, y, color, clip);
        canvas.set_curve(x + 1, y, color, clip);
        canvas.set_curve(x, y + 1, color, clip);
        canvas.set_curve(x + 1, y + 1, color, clip);
    });
}

/// Liang-Barsky clipping of the segment `start..end` to the box `(left, top, right, bottom)`;
/// `None` when nothing of it lies inside.
fn clip_segment(
    start: (f64, f64),
    end: (f64, f64),
    (left, top, right, bottom): (f64, f64, f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let dx = end.0 - start.0;
    let dy = end.1 - start.1;
    let mut t_enter: f64 = 0.0;
    let mut t_leave: f64 = 1.0;
    // Each edge as (p, q): inside where p * t <= q.
    for (p, q) in [
        (-dx, start.0 - left),
        (dx, right - start.0),
        (-dy, start.1 - top),
        (dy, bottom - start.1),
    ] {
        if !(p.is_finite() && q.is_finite()) {
            return None;
        }
        if p == 0.0 {
            // Parallel to this edge: entirely outside or irrelevant.
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t_enter = t_enter.max(t);
            } else {
                t_leave = t_leave.min(t);
            }
        }
    }
    if t_enter > t_leave {
        return None;
    }
    let at = |t: f64| (start.0 + t * dx, start.1 + t * dy);
    Some((at(t_enter), at(t_leave)))
}

/// Calls `plot(x, y)` for every pixel of the Bresenham line from `(x0, y0)` to `(x1, y1)`, ends
/// included.
fn bresenham(x0: i64, y0: i64, x1: i64, y1: i64, mut plot: impl FnMut(i64, i64)) {
    let dx = (x1 - x0).abs();
    let dy = -(y1 - y0).abs();
    let step_x = if x0 < x1 { 1 } else { -1 };
    let step_y = if y0 < y1 { 1 } else { -1 };
    let (mut x, mut y) = (x0, y0);
    // The error term tracks the distance to the ideal line in both axes at once.
    let mut error = dx + dy;
    loop {
        plot(x, y);
        if x == x1 && y == y1 {
            break;
        }
        let doubled = 2 * error;
        if doubled >= dy {
            error += dy;
            x += step_x;
        }
        if doubled <= dx {
            error += dx;
            y += step_y;
        }
    }
}

/// Size and content of the legend box.
struct LegendBox {
    /// Width in pixels.
    width: i64,
    /// Height in pixels.
    height: i64,
    /// Height of one entry.
    row_height: i64,
    /// Length of the colour swatch line.
    swatch_length: i64,
    /// Inner padding.
    padding: i64,
}

impl LegendBox {
    /// The legend box of `series` at text `scale`.
    fn new(series: &[PlotSeries], scale: i64) -> Self {
        let padding = 4 * scale;
        let row_height = text_height(scale) + 2 * scale;
        let swatch_length = 16 * scale;
        let widest = series
            .iter()
            .map(|series| text_width(series.label, scale))
            .max()
            .unwrap_or(0);
        let n_rows = i64::try_from(series.len())
            .unwrap_or(i64::MAX / 1024)
            .min(1 << 20);
        Self {
            width: padding + swatch_length + padding + widest + padding,
            height: padding + n_rows * row_height - 2 * scale + padding,
            row_height,
            swatch_length,
            padding,
        }
    }
}

/// Draws the legend in the plot-area corner that covers the fewest curve pixels (ties: top right,
/// bottom right, top left, bottom left).
fn draw_legend(canvas: &mut Canvas, spec: &PlotSpec, plot: &PlotArea, scale: i64) {
    if spec.series.is_empty() {
        return;
    }
    let legend = LegendBox::new(spec.series, scale);
    let rect = plot.rect;
    let inset = 6 * scale;
    let lefts = [rect.right - inset - legend.width + 1, rect.left + inset];
    let tops = [rect.top + inset, rect.bottom - inset - legend.height + 1];
    let candidates = [
        (lefts[0], tops[0]),
        (lefts[0], tops[1]),
        (lefts[1], tops[0]),
        (lefts[1], tops[1]),
    ]
    .map(|(left, top)| Rect {
        left,
        top,
        right: left + legend.width - 1,
        bottom: top + legend.height - 1,
    });
    // A legend larger than the plot area goes top right, whatever it hides.
    let fits =
        legend.width + 2 * inset <= rect.width() && legend.height + 2 * inset <= rect.height();
    let mut best = candidates[0];
    if fits {
        let mut best_count = usize::MAX;
        for candidate in candidates {
            let count = canvas.curve_pixels_in(candidate);
            if count < best_count {
                best = candidate;
                best_count = count;
            }
        }
    }
    canvas.fill_rect(best, WHITE);
    canvas.outline_rect(best, LEGEND_BORDER);
    for (series_idx, series) in spec.series.iter().enumerate() {
        let row_top = best.top + legend.padding + series_idx as i64 * legend.row_height;
        if row_top > best.bottom {
            break;
        }
        // A 2 px line, as in the plot, at the middle of the cap height.
        let swatch_left = best.left + legend.padding;
        let swatch_row = row_top + 7 * scale / 2 - 1;
        canvas.fill_rect(
            Rect {
                left: swatch_left,
                top: swatch_row,
                right: swatch_left + legend.swatch_length - 1,
                bottom: swatch_row + 1,
            },
            series.color,
        );
        let label_left = swatch_left + legend.swatch_length + legend.padding;
        draw_text(canvas, label_left, row_top, series.label, scale, INK);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RED: [u8; 3] = [200, 30, 40];
    const BLUE: [u8; 3] = [30, 60, 200];

    /// A 640 x 400 spec with the usual texts around `series`.
    fn spec<'a>(series: &'a [PlotSeries<'a>]) -> PlotSpec<'a> {
        PlotSpec {
            title: "Convergence",
            x_label: "time [s]",
            y_label: "similarity",
            series,
            width: 640,
            height: 400,
        }
    }

    fn pixel(pixels: &[[u8; 3]], width: usize, x: i64, y: i64) -> [u8; 3] {
        pixels[y as usize * width + x as usize]
    }

    /// Renders `points` as one red series and checks the buffer size and the white corners.
    fn check_renders(points: &[(f64, f64)]) -> Vec<[u8; 3]> {
        let series = [PlotSeries {
            label: "GA",
            points,
            color: RED,
        }];
        let spec = spec(&series);
        let pixels = render_plot(&spec);
        assert_eq!(pixels.len(), spec.width * spec.height);
        assert_eq!(pixels[0], WHITE);
        assert_eq!(pixels[pixels.len() - 1], WHITE);
        pixels
    }

    fn check_ticks(lo: f64, hi: f64, step: f64, values: &[f64]) {
        let ticks = nice_ticks(lo, hi, MAX_TICK_INTERVALS);
        assert!(
            (ticks.step - step).abs() <= step * 1e-12,
            "{lo}..{hi}: {ticks:?}"
        );
        assert_eq!(ticks.values.len(), values.len(), "{lo}..{hi}: {ticks:?}");
        for (got, want) in ticks.values.iter().zip(values) {
            assert!((got - want).abs() <= step * 1e-9, "{lo}..{hi}: {ticks:?}");
        }
    }

    #[test]
    fn nice_ticks_cases() {
        check_ticks(0.0, 7.3, 2.0, &[0.0, 2.0, 4.0, 6.0]);
        check_ticks(
            0.97,
            0.9995,
            0.005,
            &[0.97, 0.975, 0.98, 0.985, 0.99, 0.995],
        );
        check_ticks(0.0, 1.0, 0.2, &[0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        check_ticks(1.0 / 3.0, 1.0, 0.1, &[0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]);
        check_ticks(0.0, 900.0, 200.0, &[0.0, 200.0, 400.0, 600.0, 800.0]);
        check_ticks(-3.0, 3.0, 1.0, &[-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0]);
        check_ticks(12.0, 13.0, 0.2, &[12.0, 12.2, 12.4, 12.6, 12.8, 13.0]);
    }

    #[test]
    fn nice_ticks_respect_the_interval_limit() {
        for max_intervals in 1..=10 {
            for &(lo, hi) in &[(0.0, 7.3), (0.97, 0.9995), (0.0, 1e6), (-1e-9, 3e-9)] {
                let ticks = nice_ticks(lo, hi, max_intervals);
                // At least two ticks, even where the limit alone would leave fewer.
                assert!(
                    ticks.values.len() >= 2,
                    "{lo}..{hi} / {max_intervals}: {ticks:?}"
                );
                assert!(
                    ticks.values.len() <= (max_intervals + 1).max(6),
                    "{ticks:?}"
                );
                assert!(
                    ticks
                        .values
                        .iter()
                        .all(|&v| v >= lo - 1e-12 && v <= hi + 1e-12)
                );
                let mantissa = ticks.step / 10f64.powf(ticks.step.log10().floor());
                assert!(
                    [1.0, 2.0, 5.0, 10.0]
                        .iter()
                        .any(|m| (mantissa - m).abs() < 1e-9),
                    "{ticks:?}"
                );
            }
        }
    }

    #[test]
    fn nice_ticks_of_degenerate_ranges_are_empty() {
        for (lo, hi, n) in [
            (1.0, 1.0, 7),
            (2.0, 1.0, 7),
            (0.0, 1.0, 0),
            (f64::NAN, 1.0, 7),
            (0.0, f64::INFINITY, 7),
            (-f64::MAX, f64::MAX, 7),
        ] {
            assert!(nice_ticks(lo, hi, n).values.is_empty(), "{lo}..{hi} / {n}");
        }
    }

    #[test]
    fn tick_decimals_follow_the_step() {
        for (step, decimals) in [
            (0.005, 3),
            (0.01, 2),
            (0.001, 3),
            (0.2, 1),
            (0.5, 1),
            (1.0, 0),
            (2.0, 0),
            (50.0, 0),
            (1e-7, 7),
            (0.0, 0),
            (f64::NAN, 0),
        ] {
            assert_eq!(decimals_for_step(step), decimals, "step {step}");
        }
        let ticks = nice_ticks(0.97, 0.9995, MAX_TICK_INTERVALS);
        assert_eq!(
            ticks.labels(),
            ["0.970", "0.975", "0.980", "0.985", "0.990", "0.995"]
        );
        // No "-0.0" at zero however the multiple rounds.
        assert_eq!(
            nice_ticks(-0.3, 0.3, 6).labels(),
            ["-0.3", "-0.2", "-0.1", "0.0", "0.1", "0.2", "0.3"]
        );
    }

    #[test]
    fn data_ranges_pad_y_and_start_x_at_zero() {
        let points = [(2.0, 0.97), (10.0, 0.9995)];
        let series = [PlotSeries {
            label: "a",
            points: &points,
            color: RED,
        }];
        let (x, y) = data_ranges(&series);
        assert_eq!(x, AxisRange { lo: 0.0, hi: 10.0 });
        let pad = 0.05 * (0.9995 - 0.97);
        assert!((y.lo - (0.97 - pad)).abs() < 1e-15 && (y.hi - (0.9995 + pad)).abs() < 1e-15);
    }

    #[test]
    fn data_ranges_of_degenerate_data_are_non_empty() {
        let cases: [&[(f64, f64)]; 6] = [
            &[],
            &[(0.0, 0.5)],
            &[(3.0, 0.8), (3.0, 0.8)],
            &[(f64::NAN, 0.5), (1.0, f64::NAN), (f64::INFINITY, 1.0)],
            &[(0.0, 0.0)],
            &[(-f64::MAX, -f64::MAX), (f64::MAX, f64::MAX)],
        ];
        for points in cases {
            let series = [PlotSeries {
                label: "a",
                points,
                color: RED,
            }];
            let (x, y) = data_ranges(&series);
            for range in [x, y] {
                assert!(
                    range.lo.is_finite() && range.hi.is_finite(),
                    "{points:?}: {range:?}"
                );
                assert!(range.hi > range.lo, "{points:?}: {range:?}");
                assert!((range.hi - range.lo).is_finite(), "{points:?}: {range:?}");
            }
        }
        let at_zero = [(0.0, 0.8)];
        let series = [PlotSeries {
            label: "a",
            points: &at_zero,
            color: RED,
        }];
        assert_eq!(data_ranges(&series).0, AxisRange { lo: 0.0, hi: 1.0 });
        let constant = [(3.0, 0.8), (5.0, 0.8)];
        let series = [PlotSeries {
            label: "a",
            points: &constant,
            color: RED,
        }];
        let (_, y) = data_ranges(&series);
        assert!(y.lo < 0.8 && y.hi > 0.8);
    }

    #[test]
    fn buffer_size_and_white_corners() {
        let points = [(0.0, 0.5), (1.0, 0.9)];
        let pixels = check_renders(&points);
        assert_eq!(pixel(&pixels, 640, 639, 0), WHITE);
        assert_eq!(pixel(&pixels, 640, 0, 399), WHITE);
    }

    #[test]
    fn zero_sized_images_are_empty() {
        let series = [];
        for (width, height) in [(0, 0), (0, 10), (10, 0)] {
            let spec = PlotSpec {
                width,
                height,
                ..spec(&series)
            };
            assert!(render_plot(&spec).is_empty());
        }
    }

    #[test]
    fn series_pixels_lie_on_the_data_and_inside_the_plot_area() {
        let points = [(0.0, 0.4), (5.0, 0.9), (10.0, 0.95)];
        let series = [PlotSeries {
            label: "GA",
            points: &points,
            color: RED,
        }];
        let spec = spec(&series);
        let pixels = render_plot(&spec);
        let plot = Layout::new(&spec).plot.expect("a plot area");
        // The middle point is drawn where the mapping puts it.
        let (column, row) = (
            plot.column(5.0).round() as i64,
            plot.row(0.9).round() as i64,
        );
        assert_eq!(pixel(&pixels, 640, column, row), RED);
        // The line passes halfway between the first two points.
        let (column, row) = (
            plot.column(2.5).round() as i64,
            plot.row(0.65).round() as i64,
        );
        assert_eq!(pixel(&pixels, 640, column, row), RED);
        // Red appears in the plot area only (the legend lies inside it too).
        let mut n_red = 0;
        for (index, &color) in pixels.iter().enumerate() {
            if color == RED {
                let (x, y) = ((index % 640) as i64, (index / 640) as i64);
                assert!(plot.rect.contains(x, y), "red at {x}, {y}");
                n_red += 1;
            }
        }
        assert!(n_red > 100, "{n_red} red pixels");
    }

    #[test]
    fn every_series_colour_is_drawn_and_the_line_is_two_pixels_thick() {
        let flat = [(0.0, 0.5), (10.0, 0.5)];
        let rising = [(0.0, 0.4), (10.0, 0.6)];
        let series = [
            PlotSeries {
                label: "flat",
                points: &flat,
                color: RED,
            },
            PlotSeries {
                label: "rising",
                points: &rising,
                color: BLUE,
            },
        ];
        let spec = spec(&series);
        let pixels = render_plot(&spec);
        assert!(pixels.contains(&RED) && pixels.contains(&BLUE));
        // A horizontal line: a column through it (away from the legend and the crossing) has
        // exactly two red pixels.
        let plot = Layout::new(&spec).plot.expect("a plot area");
        let column = plot.column(1.0).round() as i64;
        let n_red = (plot.rect.top..=plot.rect.bottom)
            .filter(|&y| pixel(&pixels, 640, column, y) == RED)
            .count();
        assert_eq!(n_red, 2);
    }

    #[test]
    fn legend_avoids_the_curve() {
        // A convergence curve: fast rise, then a plateau along the top; the legend goes bottom right.
        let points = [(0.0, 0.4), (1.0, 0.9), (2.0, 0.97), (10.0, 0.99)];
        let series = [PlotSeries {
            label: "GA",
            points: &points,
            color: RED,
        }];
        let spec = spec(&series);
        let pixels = render_plot(&spec);
        let plot = Layout::new(&spec).plot.expect("a plot area");
        let legend = LegendBox::new(&series, 1);
        // The legend's border runs along its bottom edge, 6 px above the plot area's bottom.
        let border_row = plot.rect.bottom - 6;
        let border_column = plot.rect.right - 6 - legend.width / 2;
        assert_eq!(
            pixel(&pixels, 640, border_column, border_row),
            LEGEND_BORDER
        );
    }

    #[test]
    fn no_panic_on_degenerate_data() {
        let cases: [&[(f64, f64)]; 9] = [
            &[],
            &[(0.0, 0.5)],
            &[(4.0, 0.7)],
            &[(1.0, 0.8), (2.0, 0.8), (3.0, 0.8)],
            &[(f64::NAN, f64::NAN)],
            &[
                (0.0, 0.5),
                (f64::NAN, 0.6),
                (2.0, 0.7),
                (3.0, f64::INFINITY),
                (4.0, 0.9),
            ],
            &[(f64::NEG_INFINITY, 0.5), (1.0, f64::NEG_INFINITY)],
            &[
                (0.0, -f64::MAX),
                (f64::MAX, f64::MAX),
                (f64::MIN_POSITIVE, 5e-324),
            ],
            &[(0.0, 5e-324), (1e-300, 5e-324)],
        ];
        for points in cases {
            check_renders(points);
        }
        let no_series = spec(&[]);
        assert_eq!(render_plot(&no_series).len(), 640 * 400);
    }

    #[test]
    fn a_single_point_is_visible() {
        let points = [(3.0, 0.8)];
        let pixels = check_renders(&points);
        let n_red = pixels.iter().filter(|&&c| c == RED).count();
        // The 4 x 4 marker (part of it may sit on the frame's edge) and the legend swatch.
        assert!(n_red >= 8 + 32, "{n_red} red pixels");
    }

    #[test]
    fn no_panic_at_any_small_size_or_with_odd_texts() {
        let points = [(0.0, 0.4), (f64::NAN, 0.2), (1.0, 0.9), (2.0, 0.95)];
        let series = [
            PlotSeries {
                label: "GA ü",
                points: &points,
                color: RED,
            },
            PlotSeries {
                label: "",
                points: &[],
                color: BLUE,
            },
        ];
        for width in 0..48 {
            for height in 0..48 {
                let spec = PlotSpec {
                    width,
                    height,
                    ..spec(&series)
                };
                assert_eq!(render_plot(&spec).len(), width * height);
            }
        }
        let long = "a very long title ".repeat(200);
        let spec = PlotSpec {
            title: &long,
            x_label: &long,
            y_label: &long,
            ..spec(&series)
        };
        assert_eq!(render_plot(&spec).len(), 640 * 400);
    }

    #[test]
    fn font_covers_printable_ascii() {
        for (glyph_idx, rows) in FONT.iter().enumerate() {
            assert!(
                rows.iter().all(|&row| row < 0x20),
                "glyph {glyph_idx} wider than 5 px"
            );
            // Only the space is blank.
            assert_eq!(
                rows.iter().all(|&row| row == 0),
                glyph_idx == 0,
                "glyph {glyph_idx}"
            );
        }
        assert_eq!(
            glyph('A'),
            &[0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11, 0x00, 0x00]
        );
        assert_eq!(glyph('é'), glyph('?'));
    }

    #[test]
    fn text_is_drawn_at_its_scale() {
        // 'L' is a 7 px stem and a 5 px foot sharing a corner: 11 pixels, 44 at twice the size.
        let mut canvas = Canvas::new(40, 40, 1600);
        draw_text(&mut canvas, 3, 5, "L", 2, INK);
        assert_eq!(canvas.pixels.iter().filter(|&&c| c == INK).count(), 44);
        assert_eq!(canvas.pixels[5 * 40 + 3], INK);
        assert_eq!(canvas.pixels[(5 + 13) * 40 + 3 + 9], INK);
        assert_eq!(text_width("L", 2), 10);
        assert_eq!(text_width("ab", 1), 11);
        assert_eq!(text_width("", 3), 0);
        // Upwards, the stem of an 'I' becomes a horizontal run on the glyph's middle column.
        let mut canvas = Canvas::new(20, 20, 400);
        draw_text_upwards(&mut canvas, 2, 15, "I", 1, INK);
        // Glyph column 2 lands on row 15 - 2; glyph rows 0..=6 on columns 2..=8.
        let row = 15 - 2;
        assert!((2..=8).all(|x| canvas.pixels[row * 20 + x] == INK));
        assert_eq!(canvas.pixels[row * 20 + 1], WHITE);
        assert_eq!(canvas.pixels[row * 20 + 9], WHITE);
        // The serifs run along glyph columns 1 and 3, i.e. rows 14 and 12, at columns 2 and 8.
        for (x, y) in [(2, 14), (2, 12), (8, 14), (8, 12)] {
            assert_eq!(canvas.pixels[y * 20 + x], INK, "{x}, {y}");
        }
    }

    #[test]
    fn clipping_keeps_the_inside_part_of_a_segment() {
        let bounds = (0.0, 0.0, 10.0, 10.0);
        let clipped = clip_segment((-10.0, 5.0), (20.0, 5.0), bounds).expect("crosses the box");
        assert_eq!(clipped, ((0.0, 5.0), (10.0, 5.0)));
        assert!(clip_segment((-10.0, -5.0), (20.0, -5.0), bounds).is_none());
        assert!(clip_segment((f64::NAN, 1.0), (2.0, 3.0), bounds).is_none());
        let inside = ((1.0, 2.0), (3.0, 4.0));
        assert_eq!(clip_segment(inside.0, inside.1, bounds), Some(inside));
    }

    #[test]
    fn bresenham_joins_the_end_points() {
        let mut visited = Vec::new();
        bresenham(0, 0, 5, 2, |x, y| visited.push((x, y)));
        assert_eq!(visited.first(), Some(&(0, 0)));
        assert_eq!(visited.last(), Some(&(5, 2)));
        assert_eq!(visited.len(), 6);
        // Consecutive pixels touch (8-connected).
        assert!(
            visited
                .windows(2)
                .all(|w| (w[0].0 - w[1].0).abs() <= 1 && (w[0].1 - w[1].1).abs() <= 1)
        );
        let mut visited = Vec::new();
        bresenham(3, 3, 3, 3, |x, y| visited.push((x, y)));
        assert_eq!(visited, [(3, 3)]);
    }
}
