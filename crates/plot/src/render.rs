//! Drawing a [`Figure`] with plotters into an RGB8 buffer.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontFamily;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::ranges::{Corner, emptiest_corner, finite_runs, is_visible, x_range, y_range};
use crate::{Figure, MAX_SIDE, MIN_PANEL_HEIGHT, MIN_WIDTH, Panel, PlotError, Series, font};

/// The drawing area over the caller's buffer.
type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Renders `figure`; returns its pixels as RGB8 bytes, row by row from the top-left corner
/// (`width * height * 3` bytes, pixel `(x, y)` at byte `3 * (y * width + x)`).
///
/// The same figure gives the same bytes on every call.
///
/// # Errors
///
/// [`PlotError::Size`] for a width below [`MIN_WIDTH`], a height below [`MIN_PANEL_HEIGHT`]
/// a panel, or a side above [`MAX_SIDE`]; [`PlotError::YRange`] for a
/// panel's `y_range` that is not finite and increasing; [`PlotError::Draw`] where plotters fails;
/// [`PlotError::Font`] if the bundled font cannot be read.
pub fn render_rgb(figure: &Figure) -> Result<Vec<u8>, PlotError> {
    // No panel at all still draws one empty pair of axes.
    let empty = [Panel {
        y_label: "",
        series: &[],
        y_range: None,
    }];
    let panels = if figure.panels.is_empty() {
        &empty[..]
    } else {
        figure.panels
    };
    let (width, height) = (figure.width, figure.height);
    let min_height = u32::try_from(panels.len())
        .unwrap_or(u32::MAX)
        .saturating_mul(MIN_PANEL_HEIGHT);
    if width < MIN_WIDTH || height < min_height || width > MAX_SIDE || height > MAX_SIDE {
        return Err(PlotError::Size {
            width,
            height,
            min_width: MIN_WIDTH,
            min_height,
            max: MAX_SIDE,
        });
    }
    font::register()?;
    let x = x_range(panels);
    let y_ranges = panels
        .iter()
        .enumerate()
        .map(|(index, panel)| y_range(panel, index))
        .collect::<Result<Vec<_>, _>>()?;

    let mut buffer = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        let sizes = Sizes::for_figure(width, height);
        root.fill(&WHITE).map_err(draw_error)?;
        let body = draw_title(&root, figure.title, &sizes)?;
        let areas = split_panels(&body, panels.len());
        for (index, ((panel, area), y)) in panels.iter().zip(&areas).zip(&y_ranges).enumerate() {
            let bottom = index + 1 == panels.len();
            draw_panel(
                area,
                panel,
                (&x, y),
                bottom.then_some(figure.x_label),
                &sizes,
            )?;
        }
        root.present().map_err(draw_error)?;
    }
    Ok(buffer)
}

/// Text and margin sizes in pixels, scaled with the figure from those that suit 800 x 500.
struct Sizes {
    /// The title's font size.
    title: f64,
    /// The font size of tick labels, axis descriptions and legends.
    text: f64,
    /// The width left of each plot area for the tick labels and the y description.
    y_label_area: u32,
    /// The height below the bottom plot area for its tick labels and the x description.
    x_label_area: u32,
    /// The height below any other plot area, for its tick labels only.
    x_tick_area: u32,
    /// The blank border around each panel.
    margin: u32,
    /// The width of the curves.
    line: u32,
}

impl Sizes {
    fn for_figure(width: u32, height: u32) -> Self {
        let scale = (f64::from(width) / 800.0)
            .min(f64::from(height) / 500.0)
            .clamp(0.5, 2.0);
        let pixels = |base: f64| (base * scale).round() as u32;
        Sizes {
            title: 22.0 * scale,
            text: 14.0 * scale,
            y_label_area: pixels(70.0),
            x_label_area: pixels(44.0),
            x_tick_area: pixels(26.0),
            margin: pixels(8.0),
            line: pixels(2.0).max(1),
        }
    }
}

/// Draws `title` centred in a band at the top of `root`; returns the area below the band (all of
/// `root` for an empty title).
fn draw_title<'a>(root: &Area<'a>, title: &str, sizes: &Sizes) -> Result<Area<'a>, PlotError> {
    if title.is_empty() {
        return Ok(root.clone());
    }
    let band_height = (sizes.title * 1.6).round() as u32;
    let (band, body) = root.split_vertically(band_height);
    // plotters' ab_glyph text sits about a fifth of its size above the anchor it is given (its
    // own `titled` clips large titles at the top); anchoring lower leaves the glyphs room.
    let top = (sizes.title * 0.4).round() as i32;
    let centre = (band.dim_in_pixel().0 / 2) as i32;
    let style = text_style(sizes.title).pos(Pos::new(HPos::Center, VPos::Top));
    band.draw(&Text::new(title, (centre, top), style))
        .map_err(draw_error)?;
    Ok(body)
}

/// The areas of `count` panels stacked in `body`: the first gets two thirds of the height when
/// there are several, the others share the rest.
fn split_panels<'a>(body: &Area<'a>, count: usize) -> Vec<Area<'a>> {
    if count <= 1 {
        return vec![body.clone()];
    }
    // Signed, so that a body squeezed to nothing by the title cannot wrap around.
    let rows = body.get_pixel_range().1;
    let height = f64::from((rows.end - rows.start).max(0));
    let first = height * 2.0 / 3.0;
    let others = (height - first) / (count - 1) as f64;
    let breaks: Vec<i32> = (0..count - 1)
        .map(|index| (first + others * index as f64).round() as i32)
        .collect();
    body.split_by_breakpoints::<i32, i32, _, _>([], breaks)
}

/// The chart of one panel, over the caller's buffer.
type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One panel: frame, grid, tick labels, descriptions, curves and legend; `x_label` is `Some` for
/// the bottom panel, which alone describes the shared x axis.
fn draw_panel(
    area: &Area,
    panel: &Panel,
    (x, y): (&Range<f64>, &Range<f64>),
    x_label: Option<&str>,
    sizes: &Sizes,
) -> Result<(), PlotError> {
    let x_label_area = if x_label.is_some() {
        sizes.x_label_area
    } else {
        sizes.x_tick_area
    };
    let mut chart = ChartBuilder::on(area)
        .margin(sizes.margin)
        .x_label_area_size(x_label_area)
        .y_label_area_size(sizes.y_label_area)
        .build_cartesian_2d(x.clone(), y.clone())
        .map_err(draw_error)?;
    let plot_size = plot_area_size(area, x_label_area, sizes);
    let ticks = (
        tick_count(plot_size.0, 5.0 * sizes.text),
        tick_count(plot_size.1, 2.2 * sizes.text),
    );
    draw_axes(&mut chart, (x, y), ticks, (x_label, panel.y_label), sizes)?;
    let visible: Vec<&Series> = panel.series.iter().filter(|s| is_visible(s)).collect();
    if visible.is_empty() {
        return Ok(());
    }
    draw_curves(&mut chart, &visible, sizes)?;
    let corner = legend_corner(plot_size, &visible, (x, y), sizes);
    chart
        .configure_series_labels()
        .position(corner)
        .label_font(text_style(sizes.text))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .draw()
        .map_err(draw_error)
}

/// The plot area's width and height in pixels (at least 1), from the panel's area less the label
/// areas and margins.
fn plot_area_size(area: &Area, x_label_area: u32, sizes: &Sizes) -> (f64, f64) {
    let (width, height) = area.dim_in_pixel();
    let inner = |side: u32, labels: u32| f64::from(side.saturating_sub(labels + 2 * sizes.margin));
    (
        inner(width, sizes.y_label_area).max(1.0),
        inner(height, x_label_area).max(1.0),
    )
}

/// The most labelled ticks an axis of `length` pixels gets, a label every `spacing` pixels at
/// least; plotters then picks a 1, 2 or 5 step giving between about 40 % of that and all of it.
fn tick_count(length: f64, spacing: f64) -> usize {
    ((length / spacing) as usize).clamp(2, 12)
}

/// The frame, grid lines, tick labels (at most `ticks` on x and y) and axis descriptions.
fn draw_axes(
    chart: &mut Chart,
    (x, y): (&Range<f64>, &Range<f64>),
    (x_ticks, y_ticks): (usize, usize),
    (x_label, y_label): (Option<&str>, &str),
    sizes: &Sizes,
) -> Result<(), PlotError> {
    let x_format = TickFormat::new(x, x_ticks);
    let y_format = TickFormat::new(y, y_ticks);
    let x_formatter = |value: &f64| x_format.format(*value);
    let y_formatter = |value: &f64| y_format.format(*value);
    let mut mesh = chart.configure_mesh();
    mesh.label_style(text_style(sizes.text))
        .axis_desc_style(text_style(sizes.text))
        .light_line_style(RGBColor(242, 242, 242))
        .bold_line_style(RGBColor(215, 215, 215))
        .max_light_lines(1)
        .x_labels(x_ticks)
        .y_labels(y_ticks)
        .x_label_formatter(&x_formatter)
        .y_label_formatter(&y_formatter);
    if let Some(x_label) = x_label.filter(|label| !label.is_empty()) {
        mesh.x_desc(x_label);
    }
    if !y_label.is_empty() {
        mesh.y_desc(y_label);
    }
    mesh.draw().map_err(draw_error)
}

/// Each series as polylines over its finite runs (a lone point as a dot), with a legend entry.
fn draw_curves(chart: &mut Chart, visible: &[&Series], sizes: &Sizes) -> Result<(), PlotError> {
    for series in visible {
        let [r, g, b] = series.color;
        let style = ShapeStyle::from(RGBColor(r, g, b)).stroke_width(sizes.line);
        let mut labelled = false;
        for run in finite_runs(series.points) {
            let annotation = if let [point] = run {
                let dot = Circle::new(*point, sizes.line + 1, style.filled());
                chart.draw_series(std::iter::once(dot))
            } else {
                chart.draw_series(LineSeries::new(run.iter().copied(), style))
            }
            .map_err(draw_error)?;
            if !labelled {
                annotation
                    .label(series.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
                labelled = true;
            }
        }
    }
    Ok(())
}

/// How an axis writes its tick labels: every label with the decimals its tick step needs, so that
/// 0.70 and 0.75 line up (plotters' own labels drop trailing zeros one by one).
struct TickFormat {
    /// The distance between labelled ticks, as plotters chooses it for this range.
    step: f64,
    /// Decimals after the point.
    decimals: usize,
    /// Whether the numbers are too large or small for plain decimals.
    scientific: bool,
}

impl TickFormat {
    fn new(range: &Range<f64>, max_ticks: usize) -> Self {
        let ticks = RangedCoordf64::from(range.clone()).key_points(max_ticks);
        let step = match ticks.as_slice() {
            [first, second, ..] => second - first,
            _ => range.end - range.start,
        };
        let largest = ticks.iter().fold(0.0f64, |m, t| m.max(t.abs()));
        let decimals = (-step.log10() - 1e-9).ceil().max(0.0);
        TickFormat {
            step,
            decimals: decimals.min(9.0) as usize,
            scientific: !(step.is_finite() && step > 0.0) || largest >= 1e7 || decimals > 9.0,
        }
    }

    fn format(&self, value: f64) -> String {
        // A tick that should be 0 but carries rounding noise would print as "-0.00".
        let value = if value.abs() < self.step.abs() * 1e-6 {
            0.0
        } else {
            value
        };
        if self.scientific {
            format!("{value:.2e}")
        } else {
            format!("{value:.*}", self.decimals)
        }
    }
}

/// Where the legend hides the least of the curves, from an estimate of its size in pixels.
fn legend_corner(
    (plot_width, plot_height): (f64, f64),
    visible: &[&Series],
    (x, y): (&Range<f64>, &Range<f64>),
    sizes: &Sizes,
) -> SeriesLabelPosition {
    let longest = visible.iter().map(|s| s.label.chars().count()).max();
    // DejaVu Sans averages about 0.55 em a character; the legend adds a line sample and padding.
    let box_width = longest.unwrap_or(0) as f64 * 0.55 * sizes.text + 45.0;
    let box_height = visible.len() as f64 * (sizes.text + 6.0) + 12.0;
    let box_size = (box_width / plot_width, box_height / plot_height);
    match emptiest_corner(visible, x, y, box_size) {
        Corner::UpperRight => SeriesLabelPosition::UpperRight,
        Corner::LowerRight => SeriesLabelPosition::LowerRight,
        Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
        Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
    }
}

/// Black text in the bundled font at `size` pixels.
fn text_style(size: f64) -> TextStyle<'static> {
    TextStyle::from((FontFamily::Name(font::FAMILY), size).into_font()).color(&BLACK)
}

/// A plotters error as this crate's.
fn draw_error(error: impl std::fmt::Display) -> PlotError {
    PlotError::Draw(error.to_string())
}
