//! The sun depth lattice against a fine-step integral, and the camera's conventions.

mod grazing;

use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig, line_density_depth};
use cloudfit_volume::{DensityGrid, Occupancy};
use glam::DVec3;

/// A heterogeneous cloud of Gaussian puffs with sharp-ish edges and empty margins.
fn puffs() -> DensityGrid {
    let dims = [48, 32, 40];
    DensityGrid::from_fn(dims, |i, j, k| {
        let p = DVec3::new(i as f64 / 48.0, j as f64 / 32.0, k as f64 / 40.0);
        let mut d = 0.0;
        for (c, r, peak) in [
            (DVec3::new(0.4, 0.45, 0.5), 0.2, 1.0),
            (DVec3::new(0.62, 0.5, 0.45), 0.16, 0.8),
            (DVec3::new(0.5, 0.65, 0.55), 0.12, 1.3),
        ] {
            d += peak * (-(p - c).length_squared() / (r * r)).exp();
        }
        if d < 0.08 { 0.0 } else { d as f32 }
    })
    .unwrap()
}

/// The sun depth by brute force: march toward the sun with a tiny fixed step.
fn fine_sun_depth(grid: &DensityGrid, point: DVec3, sun: DVec3) -> f64 {
    let Some((_, t1)) = grid.world_bounds().clip_ray(point, sun) else {
        return 0.0;
    };
    let step: f64 = 0.005;
    let mut t = 0.0;
    let mut depth = 0.0;
    while t < t1 {
        let h = step.min(t1 - t);
        depth += f64::from(grid.sample(point + sun * (t + 0.5 * h))) * h;
        t += h;
    }
    depth
}

#[test]
fn sun_depth_matches_a_fine_step_integral() {
    let grid = puffs();
    let occupancy = Occupancy::new(&grid, 8);
    let medium = Medium::new(&grid, Some(&occupancy));
    for sun in [
        DVec3::Y,
        DVec3::new(0.5, 0.7, -0.4).normalize(),
        DVec3::new(-0.3, 0.2, 0.93).normalize(),
    ] {
        let sun_depth = SunDepth::new(&medium, sun, &SunDepthConfig::default()).unwrap();
        let (mut worst, mut sum_sq, mut norm_sq, mut n) = (0.0f64, 0.0, 0.0, 0);
        // Points on a lattice through the cloud, where the density is non-zero.
        for i in 0..24 {
            for j in 0..16 {
                for k in 0..20 {
                    let p = DVec3::new(
                        2.0 * i as f64 + 0.37,
                        2.0 * j as f64 + 0.61,
                        2.0 * k as f64 + 0.13,
                    );
                    if grid.sample(p) <= 0.0 {
                        continue;
                    }
                    let reference = fine_sun_depth(&grid, p, sun);
                    let actual = sun_depth.at_refined(&grid, p);
                    worst = worst.max((actual - reference).abs());
                    sum_sq += (actual - reference).powi(2);
                    norm_sq += reference * reference;
                    n += 1;
                }
            }
        }
        let rel_rmse = (sum_sq / norm_sq).sqrt();
        println!(
            "sun {sun}: {n} points, relative RMSE {rel_rmse:.2e}, worst absolute error {worst:.2e}"
        );
        assert!(n > 500);
        // Measured: 1.5e-8 overhead (the depth is piecewise bilinear across axis-aligned rays,
        // read linearly), 4.2e-5 and 1.1e-4 oblique.
        assert!(rel_rmse < 2.5e-4, "relative RMSE {rel_rmse}");
        // The worst points sit on shadow edges, where the depth changes sharply across sun
        // rays (measured: 4.1e-3 for the low oblique sun).
        assert!(worst < 1e-2, "worst absolute error {worst}");
    }
}

#[test]
fn exact_line_integral_of_the_trilinear_density() {
    let grid = puffs();
    for (origin, dir) in [
        (DVec3::new(3.3, 14.2, 2.1), DVec3::new(0.6, 0.1, 0.79)),
        (DVec3::new(40.0, 1.0, 39.0), DVec3::new(-0.5, 0.7, -0.5)),
    ] {
        let dir = dir.normalize();
        let length = 25.0;
        let exact = line_density_depth(&grid, origin, dir, length);
        let mut fine = 0.0;
        let n = 200_000;
        for s in 0..n {
            let t = (s as f64 + 0.5) * length / n as f64;
            fine += f64::from(grid.sample(origin + dir * t)) * length / n as f64;
        }
        assert!(
            (exact - fine).abs() < 1e-6 * fine.max(1.0),
            "{exact} vs {fine}"
        );
    }
}

#[test]
fn camera_follows_the_design_conventions() {
    let camera = Camera::new(
        DVec3::ZERO,
        DVec3::new(0.0, 0.0, 10.0),
        DVec3::Y,
        90.0,
        4,
        2,
    )
    .unwrap();
    // Pixel (0, 0) is at the top left: x to the left of the view (right = forward x up = -x).
    let top_left = camera.ray_direction(0, 0);
    assert!(top_left.y > 0.0 && top_left.x > 0.0, "{top_left}");
    // u = (2 * 0.5 / 4 - 1) * tan(45) * 4 / 2 = -1.5; v = (1 - 2 * 0.5 / 2) * 1 = 0.5.
    let expected = (DVec3::Z + -1.5 * DVec3::NEG_X + 0.5 * DVec3::Y).normalize();
    assert!((top_left - expected).length() < 1e-12);
    assert!(Camera::new(DVec3::ZERO, DVec3::Y, DVec3::Y, 40.0, 4, 4).is_err());
    assert!(Camera::new(DVec3::ZERO, DVec3::Z, DVec3::Y, 180.0, 4, 4).is_err());
    assert!(Camera::new(DVec3::ZERO, DVec3::ZERO, DVec3::Y, 40.0, 4, 4).is_err());
}

#[test]
fn samples_of_chosen_pixels_are_the_cloud_pixels_own_and_none_for_the_sky() {
    use cloudfit_lightpath::{ViewConfig, ViewSamples};
    let grid = puffs();
    let medium = Medium::new(&grid, None);
    let camera = Camera::new(
        DVec3::new(24.0, 16.0, -60.0),
        DVec3::new(24.0, 16.0, 20.0),
        DVec3::Y,
        40.0,
        32,
        24,
    )
    .unwrap();
    let sun_depth = SunDepth::new(&medium, DVec3::Y, &SunDepthConfig::default()).unwrap();
    let all = ViewSamples::new(&medium, &camera, &sun_depth, &ViewConfig::default()).unwrap();
    let cloud = all.cloud_mask();
    let sky_pixel = cloud.iter().position(|&c| !c).unwrap() as u32;
    let picked: Vec<u32> = [all.cloud_pixels()[5], sky_pixel, all.cloud_pixels()[0]].to_vec();
    let some = all.of_pixels(&picked);
    assert_eq!(some.cloud_pixels(), &picked[..]);
    assert_eq!(some.view_depths()[0], all.view_depths()[5]);
    assert_eq!(some.view_depths()[1], 0.0);
    assert_eq!(some.view_depths()[2], all.view_depths()[0]);
    assert_eq!(some.samples(0), all.samples(5));
    assert_eq!(some.samples(1).0.len(), 0, "a sky pixel holds no samples");
    assert_eq!(some.samples(2), all.samples(0));
    assert_eq!(
        some.sample_count(),
        all.samples(5).0.len() + all.samples(0).0.len()
    );
}

/// The lattice built for a view walks only the rays behind what the view holds: the depths
/// there are the whole lattice's to the bit, and a view of empty sky walks none.
#[test]
fn sun_depth_in_view_is_the_whole_lattice_where_the_view_sees() {
    let grid = puffs();
    let occupancy = Occupancy::new(&grid, 4);
    let medium = Medium::new(&grid, Some(&occupancy));
    let sun = DVec3::new(0.3, 0.8, -0.5).normalize();
    let config = SunDepthConfig::default();
    let whole = SunDepth::new(&medium, sun, &config).unwrap();
    // A narrow camera on the cloud's left part, looking along +z: the blocks it sees, at every
    // depth, cast a band of the sun's shadow plane (here about two thirds of the lattice).
    let (eye, target) = (DVec3::new(14.0, 16.0, -60.0), DVec3::new(14.0, 16.0, 20.0));
    let narrow = Camera::new(eye, target, DVec3::Y, 8.0, 64, 48).unwrap();
    let in_view = SunDepth::new_in_view(&medium, sun, &config, &narrow).unwrap();
    assert!(
        4 * in_view.node_count() < 3 * whole.node_count(),
        "{} of {} nodes",
        in_view.node_count(),
        whole.node_count()
    );
    // Along every third pixel's ray, every point with density reads the same depth.
    let mut compared = 0;
    for y in (0..48).step_by(3) {
        for x in (0..64).step_by(3) {
            let direction = narrow.ray_direction(x, y);
            for step in 0..400 {
                let point = eye + direction * (40.0 + 0.25 * f64::from(step));
                if grid.sample(point) <= 0.0 {
                    continue;
                }
                compared += 1;
                assert_eq!(
                    in_view.at_refined(&grid, point).to_bits(),
                    whole.at_refined(&grid, point).to_bits(),
                    "at {point}"
                );
            }
        }
    }
    assert!(compared > 1000, "{compared} points compared");
    // Turned away from the cloud, the camera sees none of it and nothing is walked.
    let away = Camera::new(eye, 2.0 * eye - target, DVec3::Y, 40.0, 64, 48).unwrap();
    let empty = SunDepth::new_in_view(&medium, sun, &config, &away).unwrap();
    assert_eq!(empty.node_count(), 0);
}
