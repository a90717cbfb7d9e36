//! The full-quality renderer against the independent reference renderer at one ray a pixel, on
//! a procedural cumulus lit from three sides: the relative RMS error over the cloud pixels, at
//! the default sun lattice and at a finer one.

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Params, RenderConfig, Setup, render};
use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig};
use cloudfit_reference::{
    ReferenceCamera, ReferenceConfig, ReferenceParams, ReferenceScene, ReferenceSky,
};
use cloudfit_volume::{DensityGrid, Occupancy, procedural};
use glam::DVec3;

const SKY: [f64; 3] = [0.3, 0.5, 0.85];
const SUN_COLOR: [f64; 3] = [1.0, 0.95, 0.9];

/// A camera that frames the whole grid from the front (-z), with a tenth of margin.
fn framing(grid: &DensityGrid, width: usize, height: usize) -> ReferenceCamera {
    let bounds = grid.world_bounds();
    let centre = 0.5 * (bounds.min + bounds.max);
    let size = bounds.size();
    let half_tan = 20f64.to_radians().tan();
    let aspect = width as f64 / height as f64;
    let distance =
        (0.55 * size.y / half_tan).max(0.55 * size.x / (half_tan * aspect)) + 0.5 * size.z;
    ReferenceCamera {
        position: DVec3::new(centre.x, centre.y, bounds.min.z - distance + 0.5 * size.z),
        look_at: centre,
        up: DVec3::Y,
        fov_y_deg: 40.0,
        width,
        height,
    }
}

/// Relative RMS error `sqrt(sum (ours - theirs)^2 / sum theirs^2)` over the channels of the
/// pixels either renderer sees cloud in, and the number of those pixels.
fn relative_rms(
    grid: &DensityGrid,
    camera: &ReferenceCamera,
    sun: DVec3,
    extinction: f64,
    lattice: &SunDepthConfig,
) -> (f64, usize) {
    let scene = ReferenceScene {
        grid,
        camera: camera.clone(),
        sun_direction: sun,
        sun_color: SUN_COLOR,
        sky: ReferenceSky::Constant(SKY),
        air_distance: 0.0,
    };
    let reference_params = ReferenceParams {
        extinction,
        albedo: 0.6,
        ambient: 0.2,
        air_extinction: [0.0; 3],
    };
    let one_ray = ReferenceConfig {
        subpixels: 1,
        ..ReferenceConfig::default()
    };
    let reference = cloudfit_reference::render(&scene, &reference_params, &one_ray).unwrap();
    let occupancy = Occupancy::new(grid, 8);
    let medium = Medium::new(grid, Some(&occupancy));
    let sun_depth = SunDepth::new(&medium, sun, lattice).unwrap();
    let c = camera;
    let camera = Camera::new(c.position, c.look_at, c.up, c.fov_y_deg, c.width, c.height).unwrap();
    let sky = Sky::Constant(SKY);
    let setup = Setup {
        medium: &medium,
        sun_depth: &sun_depth,
        camera: &camera,
        sun_color: SUN_COLOR,
        sky: &sky,
        air_distance: 0.0,
    };
    let params = Params {
        extinction,
        albedo: 0.6,
        ambient: 0.2,
        air_extinction: [0.0; 3],
    };
    let config = RenderConfig {
        exit_transmittance: 0.0,
        ..RenderConfig::default()
    };
    let image = render(&setup, &params, &config).unwrap();
    let (mut squares, mut norm, mut pixels) = (0.0, 0.0, 0);
    for (pixel, (ours, theirs)) in image.pixels.iter().zip(&reference.radiance).enumerate() {
        if !(image.cloud[pixel] || reference.coverage[pixel] > 0.0) {
            continue;
        }
        pixels += 1;
        for k in 0..3 {
            squares += (f64::from(ours[k]) - theirs[k]).powi(2);
            norm += theirs[k] * theirs[k];
        }
    }
    ((squares / norm).sqrt(), pixels)
}

#[test]
fn the_render_matches_the_reference_renderer() {
    let grid = procedural::cumulus(&procedural::CumulusConfig {
        dims: [112, 40, 74],
        ..procedural::CumulusConfig::default()
    });
    let camera = framing(&grid, 128, 96);
    let fine = SunDepthConfig {
        lattice_spacing: 0.25,
        ..SunDepthConfig::default()
    };
    for (name, sun) in [
        ("front", DVec3::new(0.4, 0.8, -0.45)),
        ("side", DVec3::new(0.9, 0.4, 0.1)),
        ("behind", DVec3::new(-0.2, 0.5, 0.85)),
    ] {
        let sun = sun.normalize();
        let (default_rms, pixels) =
            relative_rms(&grid, &camera, sun, 0.6, &SunDepthConfig::default());
        let (fine_rms, _) = relative_rms(&grid, &camera, sun, 0.6, &fine);
        println!(
            "sun {name}: {pixels} cloud pixels, relative RMS {default_rms:.2e} (lattice 0.5), {fine_rms:.2e} (0.25)"
        );
        assert!(pixels > 1000, "{pixels} cloud pixels");
        // Measured 1.2e-4 to 3.3e-4 at the default lattice, 1.2e-5 to 6.2e-5 at 0.25: this
        // cloud's edges are about a voxel wide, its sharpest case.
        assert!(default_rms < 4e-4, "default lattice: {default_rms:.2e}");
        assert!(fine_rms < 8e-5, "lattice 0.25: {fine_rms:.2e}");
    }
}
