//! The final image from view samples against the full-quality render that marches its rays.

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Params, RenderConfig, Setup, render, render_samples};
use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig, ViewConfig, ViewSamples};
use cloudfit_volume::Occupancy;
use glam::DVec3;

use crate::puffs;

#[test]
fn an_image_from_the_samples_is_the_render_of_the_same_paths() {
    let grid = puffs([24, 20, 22]);
    let occupancy = Occupancy::new(&grid, 4);
    let medium = Medium::new(&grid, Some(&occupancy));
    let sun_depth = SunDepth::new(
        &medium,
        DVec3::new(0.5, 0.8, -0.3).normalize(),
        &SunDepthConfig::default(),
    )
    .unwrap();
    let camera = Camera::new(
        DVec3::new(12.0, 14.0, -40.0),
        DVec3::new(12.0, 10.0, 11.0),
        DVec3::Y,
        35.0,
        40,
        30,
    )
    .unwrap();
    let sky = Sky::Gradient {
        zenith: [0.2, 0.4, 0.9],
        horizon: [0.7, 0.75, 0.8],
    };
    let setup = Setup {
        medium: &medium,
        sun_depth: &sun_depth,
        camera: &camera,
        sun_color: [1.0, 0.95, 0.85],
        sky: &sky,
        air_distance: 1.3,
    };
    // The render's own nodes, as the samples hold them (no adaptive placement).
    let same_nodes = RenderConfig {
        adaptive_nodes: false,
        ..RenderConfig::default()
    };
    let no_exit = RenderConfig {
        exit_transmittance: 0.0,
        ..same_nodes
    };
    let samples = ViewSamples::new(
        &medium,
        &camera,
        &sun_depth,
        &ViewConfig {
            step: RenderConfig::default().step,
        },
    )
    .unwrap();
    for (extinction, albedo, ambient) in [(0.05, 0.9, 0.1), (0.4, 0.6, 0.2), (3.0, 0.3, 0.5)] {
        let params = Params {
            extinction,
            albedo,
            ambient,
            air_extinction: [0.3, 0.6, 1.1],
        };
        for config in [same_nodes, no_exit] {
            let marched = render(&setup, &params, &config).unwrap();
            let from_samples = render_samples(&setup, &samples, &params, &config).unwrap();
            assert_eq!(from_samples.cloud, marched.cloud);
            let covered = marched.cloud.iter().filter(|&&c| c).count();
            assert!(covered > 250, "{covered} cloud pixels");
            let largest = marched
                .pixels
                .iter()
                .flatten()
                .fold(0.0f32, |m, &v| m.max(v));
            let mut worst = 0.0f64;
            for (a, b) in from_samples.pixels.iter().zip(&marched.pixels) {
                for c in 0..3 {
                    let scale = f64::from(b[c].max(1e-3 * largest));
                    worst = worst.max(f64::from((a[c] - b[c]).abs()) / scale);
                }
            }
            // The same nodes, path depths rounded to f32; with the render's early exit, also
            // what it leaves out (at most 1e-5 of the sky).
            let bound = if config.exit_transmittance > 0.0 {
                2e-5
            } else {
                5e-7
            };
            assert!(
                worst < bound,
                "kappa {extinction}: worst relative {worst:.2e}"
            );
            for (a, b) in from_samples
                .transmittance
                .iter()
                .zip(&marched.transmittance)
            {
                assert!((a - b).abs() <= 1e-5 + 1e-5 * b, "{a} against {b}");
            }
        }
    }
    // Samples of another camera size are refused.
    let small = Camera::new(
        DVec3::new(12.0, 14.0, -40.0),
        DVec3::new(12.0, 10.0, 11.0),
        DVec3::Y,
        35.0,
        20,
        15,
    )
    .unwrap();
    let other = ViewSamples::new(&medium, &small, &sun_depth, &ViewConfig::default()).unwrap();
    let params = Params {
        extinction: 0.4,
        albedo: 0.6,
        ambient: 0.2,
        air_extinction: [0.3, 0.6, 1.1],
    };
    let error = render_samples(&setup, &other, &params, &RenderConfig::default()).unwrap_err();
    assert!(error.to_string().contains("20x15"), "{error}");
}
