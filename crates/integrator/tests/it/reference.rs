//! The renderer against a plain fine-step reference, written independently here.

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Params, RenderConfig};
use cloudfit_lightpath::Camera;
use cloudfit_volume::{DensityGrid, Occupancy};
use glam::DVec3;

use crate::{Scene, puffs, relative_rmse};

/// Eq. 1 + 4 by brute force: march the whole box with a fixed small step, and at every step march
/// toward the sun again. The midpoint rule on both; nothing precomputed, nothing skipped.
fn reference_pixel(
    scene: &Scene,
    params: &Params,
    origin: DVec3,
    dir: DVec3,
    sky: [f64; 3],
) -> [f64; 3] {
    let grid: &DensityGrid = &scene.grid;
    let bounds = grid.world_bounds();
    let Some((t0, t1)) = bounds.clip_ray(origin, dir) else {
        return sky;
    };
    let sun = scene.sun_direction.normalize();
    let dt: f64 = 0.05;
    let ds: f64 = 0.1;
    let mut tau = 0.0f64;
    let mut sun_sum = 0.0f64;
    let mut ambient_sum = 0.0f64;
    let mut t = t0;
    while t < t1 {
        let step = dt.min(t1 - t);
        let p = origin + dir * (t + 0.5 * step);
        let rho = f64::from(grid.sample(p));
        if rho > 0.0 {
            let tau_mid = tau + 0.5 * rho * step;
            // March to the sun.
            let mut tau_s = 0.0;
            if let Some((_, s1)) = bounds.clip_ray(p, sun) {
                let mut s = 0.0;
                while s < s1 {
                    let sstep = ds.min(s1 - s);
                    tau_s += f64::from(grid.sample(p + sun * (s + 0.5 * sstep))) * sstep;
                    s += sstep;
                }
            }
            let attenuation = (-params.extinction * tau_mid).exp();
            sun_sum += rho * attenuation * (-params.extinction * tau_s).exp() * step;
            ambient_sum += rho * attenuation * step;
            tau += rho * step;
        }
        t += step;
    }
    let transmittance = (-params.extinction * tau).exp();
    [0, 1, 2].map(|c| {
        let cloud = scene.sun_color[c] * (params.albedo * sun_sum + params.ambient * ambient_sum)
            + sky[c] * transmittance;
        let air = (-params.air_extinction[c] * scene.air_distance).exp();
        cloud * air + (1.0 - air) * sky[c]
    })
}

fn check_against_reference(sun_direction: DVec3, params: Params, sky: Sky) {
    let grid = puffs([40, 28, 32]);
    let occupancy = Occupancy::new(&grid, 8);
    let camera = Camera::new(
        DVec3::new(20.0, 16.0, -60.0),
        DVec3::new(20.0, 14.0, 16.0),
        DVec3::Y,
        30.0,
        24,
        18,
    )
    .unwrap();
    let scene = Scene {
        grid,
        occupancy,
        camera,
        sun_direction,
        sun_color: [1.0, 0.95, 0.9],
        sky,
        air_distance: 1.0,
    };
    let image = scene.render(&params, &RenderConfig::default());
    let mut reference = Vec::new();
    for y in 0..18 {
        for x in 0..24 {
            let dir = scene.camera.ray_direction(x, y);
            let sky = scene.sky.radiance(x, y, dir);
            reference.push(reference_pixel(
                &scene,
                &params,
                scene.camera.position(),
                dir,
                sky,
            ));
        }
    }
    let cloud_pixels = image.cloud.iter().filter(|&&c| c).count();
    assert!(cloud_pixels > 100, "the cloud covers {cloud_pixels} pixels");
    let rmse = relative_rmse(&image.pixels, &reference, &image.cloud);
    println!("sun {sun_direction}: relative RMSE {rmse:.2e} over {cloud_pixels} cloud pixels");
    assert!(rmse < 0.005, "relative RMSE {rmse}");
    // Sky pixels are the sky.
    for ((&cloud, r), pixel) in image.cloud.iter().zip(&reference).zip(&image.pixels) {
        if !cloud {
            for (&value, &expected) in pixel.iter().zip(r) {
                assert!((f64::from(value) - expected).abs() < 1e-4);
            }
        }
    }
}

#[test]
fn default_render_matches_a_fine_step_reference_side_lit() {
    check_against_reference(
        DVec3::new(0.6, 0.6, -0.5),
        Params {
            extinction: 0.5,
            albedo: 0.7,
            ambient: 0.15,
            air_extinction: [0.2, 0.4, 0.9],
        },
        Sky::Gradient {
            zenith: [0.2, 0.4, 0.9],
            horizon: [0.7, 0.8, 0.95],
        },
    );
}

#[test]
fn default_render_matches_a_fine_step_reference_backlit() {
    check_against_reference(
        DVec3::new(-0.2, 0.3, 0.93),
        Params {
            extinction: 0.9,
            albedo: 0.9,
            ambient: 0.05,
            air_extinction: [0.0, 0.1, 0.2],
        },
        Sky::Constant([0.3, 0.5, 0.85]),
    );
}
