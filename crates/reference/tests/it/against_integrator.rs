//! The reference renderer against cloudfit's own renderer at one ray a pixel: they agree to
//! within the estimator's approximations, which catches any mismatch of conventions (camera,
//! sun direction, sky, air).

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Image, Params, RenderConfig, Setup};
use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig};
use cloudfit_reference::{
    ReferenceConfig, ReferenceImage, ReferenceParams, ReferenceScene, ReferenceSky, render,
};
use cloudfit_volume::Occupancy;
use glam::DVec3;

use crate::convergence::{cumulus_scene, small_cumulus};

/// Relative RMS and worst relative difference, over the channels of the pixels that
/// `cloudfit_integrator::render` calls cloud, between its image and ours; and the number of those
/// pixels. Checks on the way that the two agree on which pixels see the cloud and on the sky.
fn compare(reference: &ReferenceImage, image: &Image) -> (f64, f64, usize) {
    let mut squares = 0.0;
    let mut worst: f64 = 0.0;
    let mut count = 0usize;
    for (pixel, (ours, theirs)) in reference.radiance.iter().zip(&image.pixels).enumerate() {
        let theirs = theirs.map(f64::from);
        if image.cloud[pixel] {
            assert!(
                reference.coverage[pixel] == 1.0,
                "pixel {pixel} in their mask only"
            );
            for c in 0..3 {
                let relative = (ours[c] - theirs[c]).abs() / ours[c];
                squares += relative * relative;
                worst = worst.max(relative);
            }
            count += 1;
        } else {
            // Sky, or a ray whose depth is below their threshold: the same to f32.
            assert!(
                reference.mean_depth[pixel] < 1e-5,
                "pixel {pixel} in our mask only"
            );
            for c in 0..3 {
                assert!((ours[c] - theirs[c]).abs() < 1e-5, "sky pixel {pixel}");
            }
        }
    }
    ((squares / (3 * count.max(1)) as f64).sqrt(), worst, count)
}

/// cloudfit's render of `scene` with its sun-depth lattice at `lattice_spacing` (and `substeps`
/// planes a spacing) and its view rays sampled at `step`.
fn cloudfit_render(
    scene: &ReferenceScene<'_>,
    params: &ReferenceParams,
    lattice_spacing: f64,
    substeps: usize,
    step: f64,
) -> Image {
    let occupancy = Occupancy::new(scene.grid, 8);
    let medium = Medium::new(scene.grid, Some(&occupancy));
    let sun_config = SunDepthConfig {
        lattice_spacing,
        substeps,
        ..SunDepthConfig::default()
    };
    let sun_depth = SunDepth::new(&medium, scene.sun_direction, &sun_config).unwrap();
    let c = &scene.camera;
    let camera = Camera::new(c.position, c.look_at, c.up, c.fov_y_deg, c.width, c.height).unwrap();
    let sky = match scene.sky {
        ReferenceSky::Constant(color) => Sky::Constant(color),
        ReferenceSky::Gradient { zenith, horizon } => Sky::Gradient { zenith, horizon },
    };
    let setup = Setup {
        medium: &medium,
        sun_depth: &sun_depth,
        camera: &camera,
        sun_color: scene.sun_color,
        sky: &sky,
        air_distance: scene.air_distance,
    };
    let params = Params {
        extinction: params.extinction,
        albedo: params.albedo,
        ambient: params.ambient,
        air_extinction: params.air_extinction,
    };
    let config = RenderConfig {
        step,
        ..RenderConfig::default()
    };
    cloudfit_integrator::render(&setup, &params, &config).unwrap()
}

#[test]
fn agrees_with_cloudfit_render_and_its_refinement_converges_to_it() {
    let grid = small_cumulus();
    let params = ReferenceParams {
        extinction: 0.6,
        albedo: 0.65,
        ambient: 0.2,
        air_extinction: [0.1, 0.2, 0.3],
    };
    let one_ray = ReferenceConfig {
        subpixels: 1,
        ..ReferenceConfig::default()
    };
    for sun_direction in [DVec3::new(0.55, 0.7, -0.45), DVec3::new(-0.3, 0.5, 0.8)] {
        let mut scene = cumulus_scene(&grid, 96, 72);
        scene.sun_direction = sun_direction;
        let reference = render(&scene, &params, &one_ray).unwrap();
        let default = SunDepthConfig::default();
        let image = cloudfit_render(
            &scene,
            &params,
            default.lattice_spacing,
            default.substeps,
            0.125,
        );
        let (rms, worst, count) = compare(&reference, &image);
        println!(
            "sun {sun_direction}, cloudfit defaults: {count} cloud pixels, relative RMS {rms:.2e}, worst {worst:.2e}"
        );
        assert!(count > 300, "{count} cloud pixels");
        assert!(rms < 6e-3, "relative RMS {rms:.2e}");
        assert!(worst < 4e-2, "worst relative {worst:.2e}");
        // Half the lattice spacing, a quarter of the step: cloudfit's image closes in on ours.
        let fine = cloudfit_render(&scene, &params, 0.25, 1, 0.03125);
        let (fine_rms, fine_worst, _) = compare(&reference, &fine);
        println!(
            "sun {sun_direction}, cloudfit refined 4x: relative RMS {fine_rms:.2e}, worst {fine_worst:.2e}"
        );
        assert!(fine_rms < 0.25 * rms, "refined relative RMS {fine_rms:.2e}");
    }
}
