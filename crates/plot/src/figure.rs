//! What a caller describes: a figure of stacked panels, each with its curves.

/// One curve: `(x, y)` points in x order, joined by a line, shown in the panel's legend.
///
/// A point with a NaN or infinite coordinate is not drawn and breaks the line there; a series
/// without one finite point is left out of the plot and of the legend.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// The text next to the series' colour in the legend.
    pub label: &'a str,
    /// The points `(x, y)`: for a convergence plot x is seconds since the start.
    pub points: &'a [(f64, f64)],
    /// The line colour, 8-bit sRGB `[r, g, b]`.
    pub color: [u8; 3],
}

/// One plot area with its own y axis; every panel of a figure shares the figure's x range.
#[derive(Debug, Clone, Copy)]
pub struct Panel<'a> {
    /// What the y axis measures, written vertically left of the tick labels.
    pub y_label: &'a str,
    /// The curves, drawn in order (later ones on top) and listed in the legend in that order.
    pub series: &'a [Series<'a>],
    /// The y axis range `(low, high)`; `None` spans the finite data, padded by 5 % of its span
    /// on both sides. A value outside a given range is drawn on the frame's edge.
    pub y_range: Option<(f64, f64)>,
}

/// A whole image: a title, panels stacked top to bottom over one x axis, and the size in pixels.
///
/// The first panel gets two thirds of the height below the title when there are several; the
/// others share the rest equally. The x range runs from 0 (or the smallest x, when negative) to
/// the largest finite x of any panel, plus 2 % of the span.
#[derive(Debug, Clone, Copy)]
pub struct Figure<'a> {
    /// The text centred above the panels.
    pub title: &'a str,
    /// What the shared x axis measures, written below the bottom panel (e.g. `"time (s)"`).
    pub x_label: &'a str,
    /// The panels, top to bottom. No panel at all draws one empty pair of axes.
    pub panels: &'a [Panel<'a>],
    /// The image width in pixels, [`MIN_WIDTH`] to [`MAX_SIDE`].
    pub width: u32,
    /// The image height in pixels, [`MIN_PANEL_HEIGHT`] a panel (at least one) to [`MAX_SIDE`].
    pub height: u32,
}

/// The smallest figure width: room for the y labels, a plot area and a legend at the smallest
/// text size.
pub const MIN_WIDTH: u32 = 160;

/// The smallest figure height a panel, so that every plot area keeps a few pixels between its
/// tick labels.
pub const MIN_PANEL_HEIGHT: u32 = 80;

/// The largest width or height [`render_rgb`](crate::render_rgb) accepts, so that a bad size
/// cannot ask for more than 192 MiB of pixels.
pub const MAX_SIDE: u32 = 8192;
