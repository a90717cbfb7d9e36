//! A homogeneous cube seen head-on, where tau, tau_s and every pixel have closed forms.
//!
//! Along an axis through a cube of n voxels with density rho0, the trilinear density ramps from
//! rho0/2 at a face to rho0 half a voxel in (the centres outside count as 0); the density depth
//! through the cube is rho0 (n - 1/4).

use cloudfit_atmosphere::{Sky, through_air};
use cloudfit_integrator::{Params, RenderConfig};
use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig};
use cloudfit_volume::Occupancy;
use glam::DVec3;

use crate::{Scene, homogeneous_cube};

const N: usize = 8;
const RHO: f64 = 0.5;

/// The 1D density profile across the cube at distance `u` from a face (in voxels).
fn profile(u: f64) -> f64 {
    let n = N as f64;
    if !(0.0..=n).contains(&u) {
        0.0
    } else if u < 0.5 {
        0.5 + u
    } else if u > n - 0.5 {
        0.5 + (n - u)
    } else {
        1.0
    }
}

/// `integral_0^u profile`.
fn profile_integral(u: f64) -> f64 {
    let n = N as f64;
    let u = u.clamp(0.0, n);
    let ramp = |x: f64| 0.5 * x + 0.5 * x * x; // integral of 0.5 + x
    if u <= 0.5 {
        ramp(u)
    } else if u <= n - 0.5 {
        ramp(0.5) + (u - 0.5)
    } else {
        ramp(0.5) + (n - 1.0) + (ramp(0.5) - ramp(n - u))
    }
}

fn scene(sun_direction: DVec3) -> Scene {
    let grid = homogeneous_cube(N, RHO as f32);
    let occupancy = Occupancy::new(&grid, 4);
    let c = N as f64 / 2.0;
    // Odd image sizes: the centre pixel's ray runs exactly along +z through (c, c).
    let camera = Camera::new(
        DVec3::new(c, c, -20.0),
        DVec3::new(c, c, 0.0),
        DVec3::Y,
        20.0,
        5,
        5,
    )
    .unwrap();
    Scene {
        grid,
        occupancy,
        camera,
        sun_direction,
        sun_color: [1.0, 0.9, 0.8],
        sky: Sky::Constant([0.3, 0.5, 0.85]),
        air_distance: 1.0,
    }
}

const PARAMS: Params = Params {
    extinction: 0.4,
    albedo: 0.6,
    ambient: 0.2,
    air_extinction: [0.1, 0.3, 0.7],
};

fn check_relative(actual: f64, expected: f64, tolerance: f64, what: &str) {
    let error = (actual - expected).abs() / expected.abs().max(1e-300);
    assert!(
        error <= tolerance,
        "{what}: {actual} against {expected} (relative error {error:e})"
    );
}

#[test]
fn sun_depth_matches_the_closed_form_inside_the_cube() {
    let scene = scene(DVec3::Y);
    let medium = Medium::new(&scene.grid, Some(&scene.occupancy));
    let sun = SunDepth::new(&medium, DVec3::Y, &SunDepthConfig::default()).unwrap();
    let n = N as f64;
    for &(x, y, z) in &[
        (4.0, 4.0, 4.0),
        (3.3, 0.2, 5.1),
        (4.0, 7.9, 0.25),
        (1.7, 6.6, 2.2),
    ] {
        let expected = RHO * profile(x) * profile(z) * (profile_integral(n) - profile_integral(y));
        let actual = sun.at_refined(&scene.grid, DVec3::new(x, y, z));
        check_relative(actual, expected, 1e-4, &format!("tau_s at ({x}, {y}, {z})"));
    }
}

#[test]
fn sun_behind_the_camera() {
    // The sun path from every point retraces the view ray: tau_s = tau, so the single scattering
    // integral is beta (1 - e^(-2 kappa tau(T))) / (2 kappa).
    let scene = scene(DVec3::NEG_Z);
    let image = scene.render(&PARAMS, &RenderConfig::default());
    let centre = 2 * 5 + 2;
    assert!(image.cloud[centre]);
    let kappa = PARAMS.extinction;
    let tau = RHO * (N as f64 - 0.25);
    for c in 0..3 {
        let sky = [0.3, 0.5, 0.85][c];
        let cloud = scene.sun_color[c]
            * (PARAMS.albedo * (1.0 - (-2.0 * kappa * tau).exp()) / (2.0 * kappa)
                + PARAMS.ambient * (1.0 - (-kappa * tau).exp()) / kappa)
            + sky * (-kappa * tau).exp();
        let expected = through_air(cloud, sky, PARAMS.air_extinction[c], 1.0);
        check_relative(f64::from(image.pixels[centre][c]), expected, 1e-4, "pixel");
    }
}

#[test]
fn sun_overhead() {
    // tau_s(z) = rho0 profile(z) S along the central ray, with S the depth above its height.
    let scene = scene(DVec3::Y);
    let image = scene.render(&PARAMS, &RenderConfig::default());
    let centre = 2 * 5 + 2;
    let kappa = PARAMS.extinction;
    let n = N as f64;
    let above = RHO * (profile_integral(n) - profile_integral(n / 2.0));
    // The remaining 1D integral over z of an analytic integrand, by composite Simpson.
    let integrand = |z: f64| {
        RHO * profile(z)
            * (-kappa * RHO * profile_integral(z)).exp()
            * (-kappa * above * profile(z)).exp()
    };
    let steps = 200_000;
    let h = n / steps as f64;
    let mut sun_term = integrand(0.0) + integrand(n);
    for i in 1..steps {
        sun_term += integrand(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    sun_term *= h / 3.0;
    let tau = RHO * (n - 0.25);
    for c in 0..3 {
        let sky = [0.3, 0.5, 0.85][c];
        let cloud = scene.sun_color[c]
            * (PARAMS.albedo * sun_term + PARAMS.ambient * (1.0 - (-kappa * tau).exp()) / kappa)
            + sky * (-kappa * tau).exp();
        let expected = through_air(cloud, sky, PARAMS.air_extinction[c], 1.0);
        let actual = f64::from(image.pixels[centre][c]);
        println!(
            "sun overhead, channel {c}: relative error {:.2e}",
            (actual - expected).abs() / expected
        );
        check_relative(actual, expected, 1e-4, "pixel");
    }
}

#[test]
fn view_depth_through_the_cube() {
    use cloudfit_lightpath::{ViewConfig, ViewSamples};
    let scene = scene(DVec3::Y);
    let medium = Medium::new(&scene.grid, Some(&scene.occupancy));
    let sun = SunDepth::new(&medium, DVec3::Y, &SunDepthConfig::default()).unwrap();
    let samples = ViewSamples::new(&medium, &scene.camera, &sun, &ViewConfig::default()).unwrap();
    let centre = samples
        .cloud_pixels()
        .iter()
        .position(|&p| p == 12)
        .unwrap();
    check_relative(
        samples.view_depths()[centre],
        RHO * (N as f64 - 0.25),
        1e-6,
        "tau(T)",
    );
}

#[test]
fn sky_pixels_are_the_sky_exactly() {
    let mut scene = scene(DVec3::Y);
    scene.camera = Camera::new(
        DVec3::new(4.0, 4.0, -20.0),
        DVec3::new(4.0, 4.0, 0.0),
        DVec3::Y,
        60.0,
        9,
        9,
    )
    .unwrap();
    let image = scene.render(&PARAMS, &RenderConfig::default());
    assert!(!image.cloud[0] && image.cloud[4 * 9 + 4]);
    assert_eq!(image.pixels[0], [0.3, 0.5, 0.85]);
}
