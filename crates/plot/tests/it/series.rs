//! Where a series lands, NaN breaks and series without data.

use cloudfit_plot::Panel;

use crate::{
    BLUE, GREEN, PURPLE, RED, WIDTH, figure, panel, pixels_of, render, row_and_columns, series,
};

/// The distinct columns of `pixels`, sorted, as runs of consecutive columns `(first, last)`.
fn column_runs(pixels: &[(u32, u32)]) -> Vec<(u32, u32)> {
    let mut columns: Vec<u32> = pixels.iter().map(|p| p.0).collect();
    columns.sort_unstable();
    columns.dedup();
    let mut runs: Vec<(u32, u32)> = Vec::new();
    for column in columns {
        match runs.last_mut() {
            Some(run) if run.1 + 1 == column => run.1 = column,
            _ => runs.push((column, column)),
        }
    }
    runs
}

#[test]
fn a_horizontal_line_at_one_half_crosses_the_middle_of_the_plot_area() {
    let points = [(0.0, 0.5), (10.0, 0.5)];
    let curves = [series(&points, RED)];
    let panels = [panel(&curves)];
    let rgb = render(&figure(&panels));
    let pixels = pixels_of(&rgb, WIDTH, RED);
    // The line is 2 px thick; the legend's sample adds a few more pixels of the colour.
    let rows: Vec<u32> = pixels.iter().map(|p| p.1).collect();
    let line_rows = rows
        .iter()
        .filter(|&&row| rows.iter().filter(|&&r| r == row).count() > 300);
    let line_rows: Vec<u32> = line_rows.copied().collect();
    assert!(!line_rows.is_empty(), "no row holds a long red run");
    // The constant data gets a symmetric range, so the line sits mid-height of the plot area,
    // which lies between the title (about 35 px) and the x labels (about 50 px).
    for row in line_rows {
        assert!((230..=250).contains(&row), "line row {row}");
    }
    let (_, left, right) = row_and_columns(&rgb, WIDTH, RED);
    assert!(
        left < 100 && right > 700,
        "line spans columns {left}..{right}"
    );
}

#[test]
fn lines_land_where_their_values_say() {
    // With y from 0 to 1, y = 0.5 lies midway between the rows of 0.25 and 0.75; x = 5 lies
    // midway between the columns of x = 0 and x = 10.
    let low = [(0.0, 0.25), (10.0, 0.25)];
    let high = [(0.0, 0.75), (10.0, 0.75)];
    let middle = [(0.0, 0.5), (10.0, 0.5)];
    let right_half = [(5.0, 0.1), (10.0, 0.1)];
    let curves = [
        series(&low, RED),
        series(&high, GREEN),
        series(&middle, BLUE),
        series(&right_half, PURPLE),
    ];
    let panels = [Panel {
        y_range: Some((0.0, 1.0)),
        ..panel(&curves)
    }];
    let rgb = render(&figure(&panels));
    let line_only = |color| {
        let pixels = pixels_of(&rgb, WIDTH, color);
        let mut rows: Vec<u32> = pixels.iter().map(|p| p.1).collect();
        rows.sort_unstable();
        // The row holding most pixels of the colour is the line's (the legend sample is short).
        let row = rows[rows.len() / 2];
        let on_line: Vec<&(u32, u32)> = pixels.iter().filter(|p| p.1.abs_diff(row) <= 1).collect();
        let left = on_line.iter().map(|p| p.0).min().unwrap_or(0);
        let right = on_line.iter().map(|p| p.0).max().unwrap_or(0);
        (f64::from(row), f64::from(left), f64::from(right))
    };
    let (row_low, left, right) = line_only(RED);
    let (row_high, _, _) = line_only(GREEN);
    let (row_middle, _, _) = line_only(BLUE);
    let (_, purple_left, purple_right) = line_only(PURPLE);
    assert!(
        row_low > row_high + 100.0,
        "0.25 at row {row_low}, 0.75 at {row_high}"
    );
    assert!(
        (row_middle - (row_low + row_high) / 2.0).abs() <= 1.5,
        "0.5 at row {row_middle}, between {row_low} and {row_high}"
    );
    assert!(
        (purple_left - (left + right) / 2.0).abs() <= 1.5,
        "x = 5 at column {purple_left}"
    );
    assert!((purple_right - right).abs() <= 1.0);
}

#[test]
fn a_nan_point_breaks_the_line() {
    let points = [
        (0.0, 0.5),
        (4.0, 0.5),
        (f64::NAN, 0.5),
        (6.0, 0.5),
        (10.0, 0.5),
    ];
    let curves = [series(&points, RED)];
    let panels = [panel(&curves)];
    let rgb = render(&figure(&panels));
    let on_line: Vec<(u32, u32)> = pixels_of(&rgb, WIDTH, RED)
        .into_iter()
        .filter(|p| (230..=250).contains(&p.1))
        .collect();
    let runs = column_runs(&on_line);
    assert_eq!(runs.len(), 2, "column runs {runs:?}");
    let span = f64::from(runs[1].1 - runs[0].0);
    let gap = f64::from(runs[1].0 - runs[0].1);
    assert!((gap / span - 0.2).abs() < 0.02, "gap {gap} of {span}");
}

#[test]
fn infinite_values_break_the_line_and_a_lone_point_shows_as_a_dot() {
    let points = [
        (0.0, 0.5),
        (3.0, 0.5),
        (f64::INFINITY, 0.5),
        (5.0, 0.5),
        (6.0, f64::NEG_INFINITY),
        (8.0, 0.5),
        (10.0, 0.5),
    ];
    let curves = [series(&points, RED)];
    let panels = [panel(&curves)];
    let rgb = render(&figure(&panels));
    let on_line: Vec<(u32, u32)> = pixels_of(&rgb, WIDTH, RED)
        .into_iter()
        .filter(|p| (230..=250).contains(&p.1))
        .collect();
    let runs = column_runs(&on_line);
    assert_eq!(runs.len(), 3, "column runs {runs:?}");
    let dot_width = runs[1].1 - runs[1].0 + 1;
    assert!((3..=7).contains(&dot_width), "dot {dot_width} px wide");
}

#[test]
fn series_without_a_finite_point_are_left_out_entirely() {
    let data = [(0.0, 0.6), (5.0, 0.9)];
    let nothing: [(f64, f64); 0] = [];
    let all_nan = [(f64::NAN, 0.5), (1.0, f64::NAN)];
    let with_empty = [
        series(&data, RED),
        series(&nothing, GREEN),
        series(&all_nan, BLUE),
    ];
    let without = [series(&data, RED)];
    let rgb_with = render(&figure(&[panel(&with_empty)]));
    let rgb_without = render(&figure(&[panel(&without)]));
    // Not even a legend entry: the image is the one without them.
    assert!(rgb_with == rgb_without, "empty series changed the image");
    assert!(pixels_of(&rgb_with, WIDTH, GREEN).is_empty());
    assert!(!pixels_of(&rgb_with, WIDTH, RED).is_empty());
}

#[test]
fn a_figure_without_data_still_draws_its_axes() {
    let nothing: [(f64, f64); 0] = [];
    let curves = [series(&nothing, RED)];
    for panels in [
        &[][..],
        &[panel(&[])][..],
        &[panel(&curves), panel(&curves)][..],
    ] {
        let rgb = render(&figure(panels));
        let dark = rgb
            .chunks_exact(3)
            .filter(|p| p.iter().all(|&c| c < 60))
            .count();
        assert!(
            dark > 1000,
            "{} panels: only {dark} dark pixels",
            panels.len()
        );
    }
}
