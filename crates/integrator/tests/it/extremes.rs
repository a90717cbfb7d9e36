//! Extreme parameters: kappa = 0 and kappa = 1e4 give finite values equal to their limits.

use cloudfit_atmosphere::{Sky, through_air};
use cloudfit_integrator::{Params, RenderConfig, attenuated_mass, sun_segment};
use cloudfit_lightpath::Camera;
use cloudfit_volume::Occupancy;
use glam::DVec3;

use crate::{Scene, homogeneous_cube};

fn scene(sun_direction: DVec3, density: f32) -> Scene {
    let grid = homogeneous_cube(6, density);
    let occupancy = Occupancy::new(&grid, 2);
    let camera = Camera::new(
        DVec3::new(3.0, 3.0, -30.0),
        DVec3::new(3.0, 3.0, 0.0),
        DVec3::Y,
        10.0,
        3,
        3,
    )
    .unwrap();
    Scene {
        grid,
        occupancy,
        camera,
        sun_direction,
        sun_color: [1.0, 1.0, 1.0],
        sky: Sky::Constant([0.2, 0.4, 0.8]),
        air_distance: 1.0,
    }
}

#[test]
fn zero_extinction_is_the_kappa_to_zero_limit() {
    let scene = scene(DVec3::new(0.3, 0.8, -0.5), 0.7);
    let params = Params {
        extinction: 0.0,
        albedo: 0.5,
        ambient: 0.25,
        air_extinction: [0.0; 3],
    };
    let image = scene.render(&params, &RenderConfig::default());
    // No attenuation: I_c = I_l (beta + I_m) tau(T) + I_sky.
    let tau = 0.7 * (6.0 - 0.25);
    for c in 0..3 {
        let expected = (0.5 + 0.25) * tau + [0.2, 0.4, 0.8][c];
        let actual = f64::from(image.pixels[4][c]);
        assert!(
            (actual - expected).abs() <= 1e-5 * expected,
            "{actual} vs {expected}"
        );
    }
}

#[test]
fn huge_extinction_is_the_opaque_limit() {
    // Sun behind the camera: the sun term is beta / (2 kappa), the ambient I_m / kappa, no sky
    // (every ray walked to its end: the early exit would let 1e-5 of the sky through).
    let kappa = 1e4;
    let scene = scene(DVec3::NEG_Z, 1.0);
    let params = Params {
        extinction: kappa,
        albedo: 0.9,
        ambient: 0.3,
        air_extinction: [0.0, 1.0, 50.0],
    };
    let config = RenderConfig {
        exit_transmittance: 0.0,
        ..RenderConfig::default()
    };
    let image = scene.render(&params, &config);
    for c in 0..3 {
        let sky = [0.2, 0.4, 0.8][c];
        let cloud = 0.9 / (2.0 * kappa) + 0.3 / kappa;
        let expected = through_air(cloud, sky, params.air_extinction[c], 1.0);
        let actual = f64::from(image.pixels[4][c]);
        assert!(actual.is_finite());
        assert!(
            (actual - expected).abs() <= 1e-4 * expected,
            "channel {c}: {actual} vs {expected}"
        );
    }
}

#[test]
fn huge_density_and_extinction_stay_finite() {
    let scene = scene(DVec3::new(0.2, 0.9, 0.3), 1e6);
    for kappa in [0.0, 1e-8, 1.0, 1e4] {
        let params = Params {
            extinction: kappa,
            albedo: 10.0,
            ambient: 10.0,
            air_extinction: [50.0; 3],
        };
        let image = scene.render(&params, &RenderConfig::default());
        assert!(
            image
                .pixels
                .iter()
                .flatten()
                .all(|v| v.is_finite() && *v >= 0.0)
        );
    }
}

#[test]
fn segment_integrals_are_exact_and_finite() {
    // attenuated_mass: exact against the closed form, and its limits.
    assert_eq!(attenuated_mass(0.0, 2.5), 2.5);
    assert!((attenuated_mass(1e4, 2.5) - 1e-4).abs() < 1e-18);
    let exact = (1.0 - (-0.3f64 * 2.0).exp()) / 0.3;
    assert!((attenuated_mass(0.3, 2.0) - exact).abs() < 1e-15);
    // sun_segment: a backlit segment (sun depth falling as fast as the view depth grows) has a
    // constant integrand.
    let value = sun_segment(2.0, 1.0, 0.5, 3.0, 2.5);
    assert!((value - 0.5 * (-2.0f64 * 4.0).exp()).abs() < 1e-15);
    // Falling faster than that: the integrand grows along the segment, still finite.
    let grown = sun_segment(10.0, 0.0, 1.0, 5.0, 0.0);
    assert!(grown.is_finite() && grown > 0.0);
    let exact = ((-10.0f64).exp() - (-50.0f64).exp()) / 40.0;
    assert!((grown - exact).abs() <= 1e-12 * exact);
}

#[test]
fn the_early_exit_leaves_out_no_more_than_its_bound() {
    // A dense cube lit from the side: every ray through it passes a transmittance of 1e-5 long
    // before it leaves. What the exit leaves out is at most exit * (I_l (beta + I_m) / kappa +
    // I_sky) per channel (RenderConfig::exit_transmittance), and it must leave out something.
    let scene = scene(DVec3::new(1.0, 0.4, -0.2), 2.0);
    let params = Params {
        extinction: 3.0,
        albedo: 0.8,
        ambient: 0.3,
        air_extinction: [0.0; 3],
    };
    let full = scene.render(
        &params,
        &RenderConfig {
            exit_transmittance: 0.0,
            ..RenderConfig::default()
        },
    );
    let config = RenderConfig::default();
    let early = scene.render(&params, &config);
    let mut largest = 0.0f64;
    for (a, b) in full.pixels.iter().zip(&early.pixels) {
        for c in 0..3 {
            let sky = [0.2, 0.4, 0.8][c];
            let bound = config.exit_transmittance * ((0.8 + 0.3) / 3.0 + sky);
            let difference = (f64::from(a[c]) - f64::from(b[c])).abs();
            assert!(difference <= bound + 1e-7, "{difference} > {bound}");
            largest = largest.max(difference);
        }
    }
    assert!(full.cloud.iter().all(|&c| c));
    assert!(largest > 0.0, "the exit left out nothing: is it on?");
}

#[test]
fn an_exit_transmittance_outside_0_1_is_refused() {
    let scene = scene(DVec3::Y, 1.0);
    let medium = cloudfit_lightpath::Medium::new(&scene.grid, Some(&scene.occupancy));
    let sun_depth = cloudfit_lightpath::SunDepth::new(
        &medium,
        scene.sun_direction,
        &cloudfit_lightpath::SunDepthConfig::default(),
    )
    .unwrap();
    let setup = cloudfit_integrator::Setup {
        medium: &medium,
        sun_depth: &sun_depth,
        camera: &scene.camera,
        sun_color: scene.sun_color,
        sky: &scene.sky,
        air_distance: scene.air_distance,
    };
    let params = Params {
        extinction: 1.0,
        albedo: 0.5,
        ambient: 0.1,
        air_extinction: [0.0; 3],
    };
    for exit in [1.0, -0.1, f64::NAN] {
        let config = RenderConfig {
            exit_transmittance: exit,
            ..RenderConfig::default()
        };
        let error = cloudfit_integrator::render(&setup, &params, &config).unwrap_err();
        assert!(
            error.to_string().contains("exit transmittance"),
            "{exit}: {error}"
        );
    }
}
