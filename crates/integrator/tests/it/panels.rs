//! Term panels: the sun term interpolated in the extinction against the exact sum of samples.

use cloudfit_integrator::{Evaluator, EvaluatorConfig, PANEL_NODES, PANEL_RATIO};
use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig, ViewConfig, ViewSamples};
use cloudfit_volume::Occupancy;
use glam::DVec3;

use crate::puffs;

#[test]
fn a_panel_matches_the_exact_sun_term_inside_and_falls_back_outside() {
    let grid = puffs([24, 20, 22]);
    let occupancy = Occupancy::new(&grid, 4);
    let medium = Medium::new(&grid, Some(&occupancy));
    let sun = SunDepth::new(
        &medium,
        DVec3::new(0.5, 0.8, -0.3),
        &SunDepthConfig::default(),
    )
    .unwrap();
    let camera = Camera::new(
        DVec3::new(12.0, 10.0, -40.0),
        DVec3::new(12.0, 10.0, 11.0),
        DVec3::Y,
        35.0,
        32,
        32,
    )
    .unwrap();
    let samples = ViewSamples::new(&medium, &camera, &sun, &ViewConfig::default()).unwrap();
    let evaluator = Evaluator::new(&samples, EvaluatorConfig::default());
    assert!(evaluator.len() > 100);
    // Densities up to about 2 over some 20 voxels: optical depths up to 40 at kappa 1.
    for lo in [0.02, 0.3, 1.0] {
        let hi = lo * PANEL_RATIO;
        let panel = evaluator.panel(lo, hi, PANEL_NODES);
        assert_eq!(panel.interval(), (lo, hi));
        let mut worst = 0.0f64;
        for i in 0..=10 {
            let extinction = lo + (hi - lo) * f64::from(i) / 10.0;
            let exact = evaluator.terms(extinction);
            let interpolated = evaluator.terms_from_panel(&panel, extinction);
            assert_eq!(exact.ambient, interpolated.ambient);
            assert_eq!(exact.transmittance, interpolated.transmittance);
            let largest = exact.sun.iter().copied().fold(0.0f32, f32::max);
            for (a, b) in exact.sun.iter().zip(&interpolated.sun) {
                let scale = f64::from(a.max(1e-3 * largest));
                worst = worst.max(f64::from((a - b).abs()) / scale);
            }
        }
        assert!(
            worst < 2e-5,
            "panel [{lo}, {hi}]: worst relative error {worst:.2e}"
        );
        // Outside its interval the panel is not used.
        let outside = hi * 1.5;
        assert_eq!(
            evaluator.terms_from_panel(&panel, outside),
            evaluator.terms(outside)
        );
    }
}

#[test]
fn a_panel_holds_the_exact_sun_term_at_its_nodes() {
    let grid = puffs([24, 20, 22]);
    let occupancy = Occupancy::new(&grid, 4);
    let medium = Medium::new(&grid, Some(&occupancy));
    let sun = SunDepth::new(
        &medium,
        DVec3::new(-0.3, 0.9, 0.4),
        &SunDepthConfig::default(),
    )
    .unwrap();
    let camera = Camera::new(
        DVec3::new(12.0, 10.0, -40.0),
        DVec3::new(12.0, 10.0, 11.0),
        DVec3::Y,
        35.0,
        32,
        32,
    )
    .unwrap();
    let samples = ViewSamples::new(&medium, &camera, &sun, &ViewConfig::default()).unwrap();
    // Without the early exit both sum every sample, so the one pass over the samples for all
    // nodes (weights by repeated multiplication) must give each node's own sum, up to the f32
    // the terms are stored in.
    let evaluator = Evaluator::new(
        &samples,
        EvaluatorConfig {
            early_exit: false,
            ..EvaluatorConfig::default()
        },
    );
    for (lo, hi, nodes) in [
        (0.05, 0.0625, PANEL_NODES),
        (0.8, 1.0, PANEL_NODES),
        (0.3, 0.6, 11),
    ] {
        let panel = evaluator.panel(lo, hi, nodes);
        let spacing = (hi - lo) / (nodes - 1) as f64;
        for j in 0..nodes {
            let node = if j == nodes - 1 {
                hi
            } else {
                lo + spacing * j as f64
            };
            let exact = evaluator.terms(node);
            let read = evaluator.terms_from_panel(&panel, node);
            for (a, b) in exact.sun.iter().zip(&read.sun) {
                assert!(
                    (a - b).abs() <= 3e-7 * a.abs().max(1e-30),
                    "[{lo}, {hi}] node {j}: {a} against {b}"
                );
            }
        }
    }
}
