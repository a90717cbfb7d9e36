//! Sizes and ranges that are errors, and data that must not break the axes.

use cloudfit_plot::{Figure, MAX_SIDE, Panel, PlotError, render_rgb};

use crate::{RED, figure, panel, pixels_of, render, series};

#[test]
fn a_zero_or_huge_size_is_an_error() {
    let panels = [panel(&[])];
    for (width, height) in [
        (0, 100),
        (100, 0),
        (0, 0),
        (MAX_SIDE + 1, 10),
        (10, u32::MAX),
    ] {
        let figure = Figure {
            width,
            height,
            ..figure(&panels)
        };
        let error = render_rgb(&figure).expect_err("a bad size");
        assert!(matches!(error, PlotError::Size { .. }), "{error}");
    }
}

#[test]
fn a_bad_y_range_is_an_error_naming_the_panel() {
    let points = [(0.0, 0.5), (1.0, 0.6)];
    let curves = [series(&points, RED)];
    for range in [
        (1.0, 1.0),
        (1.0, 0.0),
        (f64::NAN, 1.0),
        (0.0, f64::INFINITY),
    ] {
        let panels = [
            panel(&curves),
            Panel {
                y_label: "distance",
                y_range: Some(range),
                ..panel(&curves)
            },
        ];
        let error = render_rgb(&figure(&panels)).expect_err("a bad range");
        assert!(
            matches!(error, PlotError::YRange { panel: 1, .. }),
            "{error}"
        );
        assert!(error.to_string().contains("distance"), "{error}");
    }
}

#[test]
fn extreme_values_draw_without_panicking() {
    let huge = [(0.0, -1e300), (1.0, 1e300)];
    let tiny_span = [(0.0, 1.0), (1.0, 1.0 + 1e-15)];
    let constant_zero = [(0.0, 0.0), (1.0, 0.0)];
    let far_x = [(1e12, 0.5), (2e12, 0.6)];
    let negative_x = [(-5.0, 0.5), (5.0, 0.6)];
    let single = [(3.0, 0.7)];
    for points in [
        &huge[..],
        &tiny_span,
        &constant_zero,
        &far_x,
        &negative_x,
        &single,
    ] {
        let curves = [series(points, RED)];
        let rgb = render(&figure(&[panel(&curves)]));
        assert!(
            !pixels_of(&rgb, crate::WIDTH, RED).is_empty(),
            "{points:?} drew nothing"
        );
    }
}
