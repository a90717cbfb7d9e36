//! What can go wrong while drawing a figure.

/// Why [`render_rgb`](crate::render_rgb) drew nothing.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// The figure is too small for its panels' axes and texts, or a side is above
    /// [`MAX_SIDE`](crate::MAX_SIDE).
    #[error(
        "figure size {width} x {height}: needs {min_width} x {min_height} to {max} x {max} pixels"
    )]
    Size {
        /// The figure's width.
        width: u32,
        /// The figure's height.
        height: u32,
        /// The smallest width accepted.
        min_width: u32,
        /// The smallest height accepted for this many panels.
        min_height: u32,
        /// The largest side accepted.
        max: u32,
    },
    /// A panel's `y_range` is not two finite numbers with low < high.
    #[error("panel {panel} ({y_label:?}): y_range {low}..{high} must be finite with low < high")]
    YRange {
        /// The panel's index, 0 at the top.
        panel: usize,
        /// The panel's y label.
        y_label: String,
        /// The range's low end.
        low: f64,
        /// The range's high end.
        high: f64,
    },
    /// The bundled font could not be registered with plotters.
    #[error("the bundled font DejaVu Sans cannot be read")]
    Font,
    /// plotters failed while drawing.
    #[error("drawing the figure: {0}")]
    Draw(String),
}
