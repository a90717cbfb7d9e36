//! The data's extent: axis ranges, the finite stretches of a series, and where the legend covers
//! the fewest curve points.

use std::ops::Range;

use crate::{Panel, PlotError, Series};

/// Whether both coordinates of a point are finite (such points are drawn; others break a line).
pub(crate) fn is_finite(point: &(f64, f64)) -> bool {
    point.0.is_finite() && point.1.is_finite()
}

/// The stretches of consecutive finite points, each drawn as one polyline.
pub(crate) fn finite_runs(points: &[(f64, f64)]) -> impl Iterator<Item = &[(f64, f64)]> {
    points
        .split(|point| !is_finite(point))
        .filter(|run| !run.is_empty())
}

/// Whether a series has something to draw; those that have not are left out of the legend too.
pub(crate) fn is_visible(series: &Series) -> bool {
    series.points.iter().any(is_finite)
}

/// The smallest and largest value `coordinate` picks from the finite points of `series`.
fn extent<'a>(
    series: impl Iterator<Item = &'a Series<'a>>,
    coordinate: fn(&(f64, f64)) -> f64,
) -> Option<(f64, f64)> {
    series
        .flat_map(|series| series.points.iter().filter(|p| is_finite(p)))
        .map(coordinate)
        .fold(None, |range, value| match range {
            None => Some((value, value)),
            Some((low, high)) => Some((value.min(low), value.max(high))),
        })
}

/// The shared x range: from 0 (or the smallest x, when negative) to the largest x plus 2 % of the
/// span; 0..1 without data.
pub(crate) fn x_range(panels: &[Panel]) -> Range<f64> {
    let all_series = panels.iter().flat_map(|panel| panel.series.iter());
    let Some((smallest, largest)) = extent(all_series, |p| p.0) else {
        return 0.0..1.0;
    };
    let low = smallest.min(0.0);
    let high = if largest > low { largest } else { low + 1.0 };
    pad(low, high, 0.0, 0.02)
}

/// A panel's y range: the one it gives (checked), else its finite data padded by 5 % of the span
/// on both sides; constant data gets 5 % of its magnitude (at least 0.05) either side, no data 0..1.
pub(crate) fn y_range(panel: &Panel, index: usize) -> Result<Range<f64>, PlotError> {
    if let Some((low, high)) = panel.y_range {
        if !(low.is_finite() && high.is_finite() && low < high) {
            return Err(PlotError::YRange {
                panel: index,
                y_label: panel.y_label.to_owned(),
                low,
                high,
            });
        }
        return Ok(low..high);
    }
    let Some((low, high)) = extent(panel.series.iter(), |p| p.1) else {
        return Ok(0.0..1.0);
    };
    if high > low {
        return Ok(pad(low, high, 0.05, 0.05));
    }
    let half_width = (low.abs() * 0.05).max(0.05);
    Ok(pad(low - half_width, high + half_width, 0.0, 0.0))
}

/// `low..high` widened by the fractions of its span below and above; unpadded where the padding
/// would overflow.
fn pad(low: f64, high: f64, below: f64, above: f64) -> Range<f64> {
    // The span from halves, so that two huge values of opposite sign do not overflow.
    let span = (high / 2.0 - low / 2.0) * 2.0;
    let padded = (low - span * below, high + span * above);
    if padded.0.is_finite() && padded.1.is_finite() && padded.0 < padded.1 {
        padded.0..padded.1
    } else if low < high {
        low..high
    } else {
        0.0..1.0
    }
}

/// A corner of a plot area, where the legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Corner {
    /// Top right.
    UpperRight,
    /// Bottom right.
    LowerRight,
    /// Top left.
    UpperLeft,
    /// Bottom left.
    LowerLeft,
}

/// The corner whose legend box (`box_size`, as fractions of the plot area's width and height)
/// covers the fewest points sampled along the curves; ties go to the earlier of upper right,
/// lower right, upper left, lower left.
pub(crate) fn emptiest_corner(
    series: &[&Series],
    x: &Range<f64>,
    y: &Range<f64>,
    box_size: (f64, f64),
) -> Corner {
    const CORNERS: [Corner; 4] = [
        Corner::UpperRight,
        Corner::LowerRight,
        Corner::UpperLeft,
        Corner::LowerLeft,
    ];
    // Samples per segment: enough that a steep segment through a box is seen.
    const STEPS: usize = 16;
    let (box_width, box_height) = (box_size.0.clamp(0.0, 1.0), box_size.1.clamp(0.0, 1.0));
    let inside = |corner: Corner, u: f64, v: f64| {
        let in_u = match corner {
            Corner::UpperRight | Corner::LowerRight => u >= 1.0 - box_width,
            Corner::UpperLeft | Corner::LowerLeft => u <= box_width,
        };
        let in_v = match corner {
            Corner::UpperRight | Corner::UpperLeft => v >= 1.0 - box_height,
            Corner::LowerRight | Corner::LowerLeft => v <= box_height,
        };
        in_u && in_v
    };
    let mut covered = [0usize; 4];
    let normalise = |p: &(f64, f64)| {
        (
            (p.0 - x.start) / (x.end - x.start),
            (p.1 - y.start) / (y.end - y.start),
        )
    };
    for run in series.iter().flat_map(|s| finite_runs(s.points)) {
        for pair in run.windows(2).chain(std::iter::once(&run[..1])) {
            let (u0, v0) = normalise(&pair[0]);
            let (u1, v1) = normalise(pair.last().unwrap_or(&pair[0]));
            for step in 0..=STEPS {
                let t = step as f64 / STEPS as f64;
                let (u, v) = (u0 + (u1 - u0) * t, v0 + (v1 - v0) * t);
                for (count, corner) in covered.iter_mut().zip(CORNERS) {
                    *count += usize::from(inside(corner, u, v));
                }
            }
        }
    }
    let best = (0..4).min_by_key(|&i| covered[i]).unwrap_or(0);
    CORNERS[best]
}
