//! The default quadrature is converged: refining it changes the image by less than 1e-6.

use cloudfit_reference::{
    ReferenceCamera, ReferenceConfig, ReferenceImage, ReferenceParams, ReferenceScene,
    ReferenceSky, render,
};
use cloudfit_volume::DensityGrid;
use cloudfit_volume::procedural::{CumulusConfig, cumulus};
use glam::DVec3;

/// A small procedural cumulus framed by a camera on its -z side, sunlit from the side.
pub fn small_cumulus() -> DensityGrid {
    cumulus(&CumulusConfig {
        dims: [56, 20, 38],
        seed: 2,
        ..CumulusConfig::default()
    })
}

/// The scene of [`small_cumulus`] at `width x height` pixels, framed as cloudfit frames its
/// synthetic cases.
pub fn cumulus_scene(grid: &DensityGrid, width: usize, height: usize) -> ReferenceScene<'_> {
    let framing = cloudfit_estimate::framing_camera(grid, width, height);
    ReferenceScene {
        grid,
        camera: ReferenceCamera {
            position: framing.position,
            look_at: framing.look_at,
            up: framing.up,
            fov_y_deg: framing.fov_y_deg,
            width,
            height,
        },
        sun_direction: DVec3::new(0.55, 0.7, -0.45),
        sun_color: [1.0, 0.95, 0.9],
        sky: ReferenceSky::Gradient {
            zenith: [0.2, 0.4, 0.85],
            horizon: [0.6, 0.7, 0.9],
        },
        air_distance: 1.0,
    }
}

/// The largest relative difference of any channel of any cloud pixel, and the number of cloud
/// pixels.
fn worst_relative(a: &ReferenceImage, b: &ReferenceImage) -> (f64, usize) {
    let mask = a.cloud_mask();
    let mut worst: f64 = 0.0;
    for ((pa, pb), _) in a
        .radiance
        .iter()
        .zip(&b.radiance)
        .zip(&mask)
        .filter(|(_, m)| **m)
    {
        for c in 0..3 {
            worst = worst.max((pa[c] - pb[c]).abs() / pb[c]);
        }
    }
    (worst, mask.iter().filter(|&&m| m).count())
}

#[test]
fn refining_the_quadrature_changes_cloud_pixels_by_less_than_1e6() {
    let grid = small_cumulus();
    let scene = cumulus_scene(&grid, 64, 48);
    let params = ReferenceParams {
        extinction: 0.75,
        albedo: 0.7,
        ambient: 0.15,
        air_extinction: [0.3, 0.5, 0.9],
    };
    let one_ray = |gauss_order, max_piece_voxels| ReferenceConfig {
        subpixels: 1,
        gauss_order,
        max_piece_voxels,
    };
    let default = ReferenceConfig::default();
    let image = render(
        &scene,
        &params,
        &one_ray(default.gauss_order, default.max_piece_voxels),
    )
    .unwrap();
    let refined = render(&scene, &params, &one_ray(8, 0.125)).unwrap();
    let (worst, cloud) = worst_relative(&image, &refined);
    println!("default against refined: worst relative {worst:.2e} over {cloud} cloud pixels");
    assert!(cloud > 150, "{cloud} cloud pixels");
    assert!(worst < 1e-6, "worst relative difference {worst:.2e}");
    // A coarse rule is measurably off, so the comparison can tell.
    let coarse = render(&scene, &params, &one_ray(1, 1.0)).unwrap();
    let (coarse_worst, _) = worst_relative(&coarse, &refined);
    println!("order 1, pieces of 1 voxel: worst relative {coarse_worst:.2e}");
    assert!(coarse_worst > 1e-4, "{coarse_worst:.2e}");
}
