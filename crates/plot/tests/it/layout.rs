//! Stacked panels and deterministic output.

use cloudfit_plot::{Figure, MIN_PANEL_HEIGHT, MIN_WIDTH, PlotError, render_rgb};

use crate::{GREEN, HEIGHT, RED, WIDTH, figure, panel, pixels_of, render, row_and_columns, series};

/// The rows holding an x axis: a black run of at least 60 % of the width (axis lines are black,
/// grid lines grey, text is short).
fn axis_rows(rgb: &[u8], width: u32) -> Vec<u32> {
    let row_bytes = width as usize * 3;
    let mut rows = Vec::new();
    for (row, line) in rgb.chunks_exact(row_bytes).enumerate() {
        let mut longest = 0;
        let mut current = 0;
        for pixel in line.chunks_exact(3) {
            current = if pixel == [0, 0, 0] { current + 1 } else { 0 };
            longest = longest.max(current);
        }
        if longest * 10 >= width * 6 {
            rows.push(row as u32);
        }
    }
    rows
}

#[test]
fn each_panel_gets_its_own_plot_area_and_the_first_most_of_the_height() {
    let points = [(0.0, 0.5), (10.0, 0.7)];
    let curves = [series(&points, RED)];
    let lower_curves = [series(&points, GREEN)];
    let one = [panel(&curves)];
    let two = [panel(&curves), panel(&lower_curves)];
    let three = [panel(&curves), panel(&lower_curves), panel(&lower_curves)];
    assert_eq!(axis_rows(&render(&figure(&one)), WIDTH).len(), 1);
    let rgb = render(&figure(&two));
    let rows = axis_rows(&rgb, WIDTH);
    assert_eq!(rows.len(), 2, "axis rows {rows:?}");
    // The first panel's axis lies below 55 % of the height: it has two thirds of the body.
    assert!(
        rows[0] > HEIGHT * 55 / 100 && rows[1] > rows[0] + 80,
        "axis rows {rows:?}"
    );
    // Each panel's curve lies inside its own area.
    let (red_row, _, _) = row_and_columns(&rgb, WIDTH, RED);
    let (green_row, _, _) = row_and_columns(&rgb, WIDTH, GREEN);
    assert!(red_row < f64::from(rows[0]), "red at {red_row}");
    assert!(
        green_row > f64::from(rows[0]) && green_row < f64::from(rows[1]),
        "green at {green_row}"
    );
    assert_eq!(axis_rows(&render(&figure(&three)), WIDTH).len(), 3);
}

#[test]
fn panels_share_the_x_axis() {
    // The upper panel's data ends at x = 5, the lower one's at 10: the upper line ends halfway.
    let long = [(0.0, 0.5), (10.0, 0.5)];
    let short = [(0.0, 0.5), (5.0, 0.5)];
    let upper = [series(&short, RED)];
    let lower = [series(&long, GREEN)];
    let rgb = render(&figure(&[panel(&upper), panel(&lower)]));
    let line_columns = |color| {
        let pixels = pixels_of(&rgb, WIDTH, color);
        let mut rows: Vec<u32> = pixels.iter().map(|p| p.1).collect();
        rows.sort_unstable();
        let row = rows[rows.len() / 2];
        let on_line = pixels.iter().filter(|p| p.1.abs_diff(row) <= 1);
        let columns: Vec<u32> = on_line.map(|p| p.0).collect();
        let left = columns.iter().copied().min().unwrap_or(0);
        let right = columns.iter().copied().max().unwrap_or(0);
        (f64::from(left), f64::from(right))
    };
    let (red_left, red_right) = line_columns(RED);
    let (green_left, green_right) = line_columns(GREEN);
    assert!((green_left - red_left).abs() <= 1.0);
    assert!(
        (red_right - (green_left + green_right) / 2.0).abs() <= 1.5,
        "x = 5 at {red_right}"
    );
}

#[test]
fn the_same_figure_gives_the_same_bytes_on_every_call_and_thread() {
    let points: Vec<(f64, f64)> = (0..200)
        .map(|i| {
            (
                f64::from(i) * 0.05,
                1.0 - 0.5 * (-f64::from(i) / 40.0).exp(),
            )
        })
        .collect();
    let curves = [series(&points, RED)];
    let panels = [panel(&curves), panel(&curves)];
    let first = render(&figure(&panels));
    let second = render(&figure(&panels));
    assert!(first == second);
    let from_threads: Vec<Vec<u8>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..3)
            .map(|_| scope.spawn(|| render(&figure(&panels))))
            .collect();
        handles.into_iter().filter_map(|h| h.join().ok()).collect()
    });
    assert_eq!(from_threads.len(), 3);
    assert!(from_threads.iter().all(|rgb| *rgb == first));
}

#[test]
fn every_size_from_the_minimum_up_renders() {
    let points = [(0.0, 0.5), (10.0, 0.7)];
    let curves = [series(&points, RED)];
    let panels = [panel(&curves), panel(&curves), panel(&curves)];
    for count in 1..=3 {
        let panels = &panels[..count];
        let min_height = MIN_PANEL_HEIGHT * count as u32;
        for width in (MIN_WIDTH..MIN_WIDTH + 240).step_by(17).chain([1000, 3000]) {
            for height in (min_height..min_height + 200)
                .step_by(23)
                .chain([90 * count as u32 + 600])
            {
                let figure = Figure {
                    width,
                    height,
                    ..figure(panels)
                };
                if let Err(error) = render_rgb(&figure) {
                    panic!("{count} panels at {width} x {height}: {error}");
                }
            }
        }
    }
}

#[test]
fn a_figure_below_the_minimum_size_is_an_error() {
    let panels = [panel(&[]), panel(&[])];
    for (width, height) in [
        (1, 1),
        (MIN_WIDTH - 1, 400),
        (400, 2 * MIN_PANEL_HEIGHT - 1),
    ] {
        let figure = Figure {
            width,
            height,
            ..figure(&panels)
        };
        let error = render_rgb(&figure).expect_err("too small");
        assert!(matches!(error, PlotError::Size { .. }), "{error}");
    }
}
