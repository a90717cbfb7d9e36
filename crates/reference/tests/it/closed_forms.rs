//! The renderer against the model's closed forms.

use cloudfit_reference::{
    ReferenceCamera, ReferenceConfig, ReferenceParams, ReferenceRenderer, ReferenceSky,
    ReferenceVolume, render,
};
use cloudfit_volume::DensityGrid;
use glam::DVec3;

use crate::{check_close, one_ray, params, pinhole, random_grid, renderer, scene};

const ORIGIN: DVec3 = DVec3::new(1.0, -2.0, 0.5);
const VOXEL: DVec3 = DVec3::new(1.0, 0.75, 1.25);

/// A random grid and an oblique ray through it from outside: the camera's position and the
/// ray's unit direction.
fn oblique_case() -> (DensityGrid, DVec3, DVec3) {
    let grid = random_grid([7, 6, 8], 3, ORIGIN, VOXEL);
    let position = ORIGIN + DVec3::new(-6.0, 9.0, -7.0);
    let look_at = ORIGIN + DVec3::new(4.0, 2.0, 5.0);
    (grid, position, (look_at - position).normalize())
}

#[test]
fn sun_behind_the_camera_gives_twice_the_extinction() {
    // The sun ray from every point retraces the view ray: tau_s(x(t)) = tau(t), so the sun
    // term is integral rho e^(-2 kappa tau) = (1 - e^(-2 kappa tau(T))) / (2 kappa).
    let (grid, position, direction) = oblique_case();
    for extinction in [0.05, 0.6, 3.0] {
        let scene = scene(&grid, pinhole(position, position + direction), -direction);
        let integrals = renderer(&scene, &params(extinction, 0.7, 0.3)).trace(position, direction);
        let depth = integrals.depth;
        assert!(depth > 2.0, "depth {depth}");
        let sun = -(-2.0 * extinction * depth).exp_m1() / (2.0 * extinction);
        let ambient = -(-extinction * depth).exp_m1() / extinction;
        check_close(
            integrals.sun,
            sun,
            1e-8,
            &format!("sun, kappa {extinction}"),
        );
        check_close(
            integrals.ambient,
            ambient,
            1e-8,
            &format!("ambient, kappa {extinction}"),
        );
        let volume = ReferenceVolume::new(&grid).unwrap();
        check_close(
            depth,
            volume.depth_to_exit(position, direction),
            1e-14,
            "depth",
        );
    }
}

#[test]
fn sun_behind_the_cloud_gives_the_whole_depth() {
    // The sun ray from every point runs on along the view ray: tau_s = tau(T) - tau(t), so the
    // sun term is integral rho e^(-kappa tau(T)) = tau(T) e^(-kappa tau(T)).
    let (grid, position, direction) = oblique_case();
    for extinction in [0.05, 0.6, 3.0] {
        let scene = scene(&grid, pinhole(position, position + direction), direction);
        let integrals = renderer(&scene, &params(extinction, 0.7, 0.3)).trace(position, direction);
        let depth = integrals.depth;
        let sun = depth * (-extinction * depth).exp();
        check_close(
            integrals.sun,
            sun,
            1e-8,
            &format!("sun, kappa {extinction}"),
        );
    }
}

#[test]
fn without_extinction_both_terms_are_the_depth() {
    let (grid, position, direction) = oblique_case();
    let sun_direction = DVec3::new(0.3, 0.8, -0.5);
    let scene = scene(
        &grid,
        pinhole(position, position + direction),
        sun_direction,
    );
    let exact = renderer(&scene, &params(0.0, 0.7, 0.3)).trace(position, direction);
    check_close(exact.sun, exact.depth, 1e-13, "sun at kappa 0");
    check_close(exact.ambient, exact.depth, 1e-13, "ambient at kappa 0");
    // The limit kappa -> 0: the terms approach the depth, first order in kappa tau.
    let tiny = renderer(&scene, &params(1e-9, 0.7, 0.3)).trace(position, direction);
    check_close(tiny.sun, exact.depth, 1e-7, "sun at kappa 1e-9");
    check_close(tiny.ambient, exact.depth, 1e-7, "ambient at kappa 1e-9");
}

#[test]
fn ambient_only_is_its_closed_form_whatever_the_sun() {
    // albedo 0: I_c = I_l I_m (1 - e^(-kappa tau)) / kappa + I_sky e^(-kappa tau).
    let (grid, position, direction) = oblique_case();
    let scene = scene(
        &grid,
        pinhole(position, position + direction),
        DVec3::new(-0.4, 0.5, 0.9),
    );
    let (extinction, ambient) = (0.8, 0.35);
    let image = render(&scene, &params(extinction, 0.0, ambient), &one_ray()).unwrap();
    let depth = image.mean_depth[0];
    let transmittance = (-extinction * depth).exp();
    for c in 0..3 {
        let expected = scene.sun_color[c] * ambient * (1.0 - transmittance) / extinction
            + [0.3, 0.5, 0.85][c] * transmittance;
        check_close(
            image.radiance[0][c],
            expected,
            1e-9,
            &format!("channel {c}"),
        );
    }
    check_close(image.opacity[0], 1.0 - transmittance, 1e-14, "opacity");
}

#[test]
fn a_homogeneous_box_seen_along_its_axis_with_the_sun_behind_the_camera() {
    // A constant box of density c, n voxels of edge h deep: tau(T) = c (n - 1/4) h, and with
    // the sun straight behind the camera the pixel is eq. 1 and 4 in closed form.
    let (n, c, h) = (12usize, 0.6f32, 1.5);
    let grid = DensityGrid::new([n, n, n], vec![c; n * n * n])
        .unwrap()
        .with_transform(DVec3::ZERO, DVec3::splat(h))
        .unwrap();
    let middle = 0.5 * n as f64 * h;
    let position = DVec3::new(middle + 0.2, middle - 0.3, -40.0);
    let mut scene = scene(&grid, pinhole(position, position + DVec3::Z), -DVec3::Z);
    scene.air_distance = 2.0;
    let p = ReferenceParams {
        extinction: 0.3,
        albedo: 0.65,
        ambient: 0.25,
        air_extinction: [0.1, 0.4, 0.9],
    };
    let image = render(&scene, &p, &one_ray()).unwrap();
    let depth = f64::from(c) * (n as f64 - 0.25) * h;
    check_close(image.mean_depth[0], depth, 1e-14, "depth");
    let sun = -(-2.0 * p.extinction * depth).exp_m1() / (2.0 * p.extinction);
    let ambient = -(-p.extinction * depth).exp_m1() / p.extinction;
    let transmittance = (-p.extinction * depth).exp();
    for channel in 0..3 {
        let sky = [0.3, 0.5, 0.85][channel];
        let cloud =
            scene.sun_color[channel] * (p.albedo * sun + p.ambient * ambient) + sky * transmittance;
        let air = (-p.air_extinction[channel] * scene.air_distance).exp();
        let expected = cloud * air + (1.0 - air) * sky;
        check_close(
            image.radiance[0][channel],
            expected,
            1e-10,
            &format!("channel {channel}"),
        );
    }
}

#[test]
fn the_sky_shows_through_by_the_transmittance() {
    let (grid, position, direction) = oblique_case();
    let scene = scene(&grid, pinhole(position, position + direction), DVec3::Y);
    let extinction = 0.4;
    let image = render(&scene, &params(extinction, 0.0, 0.0), &one_ray()).unwrap();
    let transmittance = (-extinction * image.mean_depth[0]).exp();
    assert!(
        transmittance < 0.5 && transmittance > 1e-3,
        "{transmittance}"
    );
    for (c, sky) in [0.3, 0.5, 0.85].into_iter().enumerate() {
        check_close(
            image.radiance[0][c],
            sky * transmittance,
            1e-14,
            "sky through",
        );
    }
    check_close(1.0 - image.opacity[0], transmittance, 1e-12, "opacity");
    assert_eq!(image.coverage[0], 1.0);
}

#[test]
fn the_air_mixes_the_cloud_with_the_sky() {
    // Eq. 4: I = I_c e^(-kappa_s d_c) + (1 - e^(-kappa_s d_c)) I_sky, pixel by pixel.
    let grid = random_grid([6, 6, 6], 4, DVec3::ZERO, DVec3::ONE);
    let camera = ReferenceCamera {
        position: DVec3::new(3.0, 4.0, -12.0),
        look_at: DVec3::new(3.0, 3.0, 3.0),
        up: DVec3::Y,
        fov_y_deg: 40.0,
        width: 9,
        height: 7,
    };
    let mut scene = scene(&grid, camera, DVec3::new(0.5, 0.7, -0.2));
    scene.air_distance = 1.7;
    let config = ReferenceConfig {
        subpixels: 2,
        ..ReferenceConfig::default()
    };
    let clear = render(&scene, &params(0.5, 0.6, 0.2), &config).unwrap();
    let air_extinction = [0.2, 0.6, 1.4];
    let hazy_params = ReferenceParams {
        air_extinction,
        ..params(0.5, 0.6, 0.2)
    };
    let hazy = render(&scene, &hazy_params, &config).unwrap();
    assert!(clear.cloud_mask().iter().filter(|&&m| m).count() > 20);
    for (a, b) in clear.radiance.iter().zip(&hazy.radiance) {
        for c in 0..3 {
            let sky = [0.3, 0.5, 0.85][c];
            let air = (-air_extinction[c] * scene.air_distance).exp();
            check_close(b[c], a[c] * air + (1.0 - air) * sky, 1e-14, "air");
        }
    }
}

#[test]
fn a_pixel_half_covered_by_an_opaque_face_is_half_sky() {
    // The face x = 8 of an opaque box seen edge-on splits the middle pixel down its centre:
    // half its sub-pixel rays see black cloud, half the sky.
    let grid = DensityGrid::new([8, 8, 8], vec![1.0; 512]).unwrap();
    let camera = ReferenceCamera {
        position: DVec3::new(8.0, 4.0, -20.0),
        look_at: DVec3::new(8.0, 4.0, 0.0),
        up: DVec3::Y,
        fov_y_deg: 5.0,
        width: 3,
        height: 3,
    };
    let scene = scene(&grid, camera, DVec3::Y);
    let config = ReferenceConfig {
        subpixels: 4,
        ..ReferenceConfig::default()
    };
    let image = render(&scene, &params(1e3, 0.0, 0.0), &config).unwrap();
    let middle = 4;
    assert_eq!(image.coverage[middle], 0.5);
    for (c, sky) in [0.3, 0.5, 0.85].into_iter().enumerate() {
        check_close(image.radiance[middle][c], 0.5 * sky, 1e-15, "half sky");
    }
    check_close(image.opacity[middle], 0.5, 1e-15, "half opaque");
    // Its neighbours: one wholly in the cloud, one wholly beside it.
    let (left, right) = (image.coverage[3], image.coverage[5]);
    assert!(
        (left, right) == (1.0, 0.0) || (left, right) == (0.0, 1.0),
        "{left}, {right}"
    );
}

#[test]
fn each_sub_pixel_ray_sees_its_own_sky() {
    // No cloud in view: a pixel is the mean of the gradient over its sub-pixel rays' directions,
    // the directions written out here from the pinhole model.
    let grid = DensityGrid::new([2, 2, 2], vec![1.0; 8]).unwrap();
    let camera = ReferenceCamera {
        position: DVec3::new(50.0, 0.0, 0.0),
        look_at: DVec3::new(50.0, 5.0, 10.0),
        up: DVec3::Y,
        fov_y_deg: 60.0,
        width: 4,
        height: 3,
    };
    let (zenith, horizon) = ([0.1, 0.3, 0.9], [0.7, 0.8, 0.95]);
    let mut scene = scene(&grid, camera.clone(), DVec3::Y);
    scene.sky = ReferenceSky::Gradient { zenith, horizon };
    let config = ReferenceConfig {
        subpixels: 3,
        ..ReferenceConfig::default()
    };
    let image = render(&scene, &params(0.5, 0.5, 0.5), &config).unwrap();
    assert!(image.coverage.iter().all(|&c| c == 0.0));
    let forward = (camera.look_at - camera.position).normalize();
    let right = forward.cross(camera.up).normalize();
    let up = right.cross(forward);
    let tan = (camera.fov_y_deg.to_radians() / 2.0).tan();
    for y in 0..3 {
        for x in 0..4 {
            let mut expected = [0.0; 3];
            for sub in 0..9 {
                let px = x as f64 + ((sub % 3) as f64 + 0.5) / 3.0;
                let py = y as f64 + ((sub / 3) as f64 + 0.5) / 3.0;
                let u = (2.0 * px / 4.0 - 1.0) * tan * 4.0 / 3.0;
                let v = (1.0 - 2.0 * py / 3.0) * tan;
                let direction = (forward + u * right + v * up).normalize();
                for (c, value) in expected.iter_mut().enumerate() {
                    *value += (horizon[c] + (zenith[c] - horizon[c]) * direction.y.max(0.0)) / 9.0;
                }
            }
            for (&actual, expected) in image.radiance[y * 4 + x].iter().zip(expected) {
                check_close(actual, expected, 1e-14, "sky");
            }
        }
    }
}

#[test]
fn a_renderer_traces_the_pixels_it_renders() {
    let (grid, position, direction) = oblique_case();
    let scene = scene(&grid, pinhole(position, position + direction), DVec3::Y);
    let p = params(0.5, 0.6, 0.2);
    let integrals = ReferenceRenderer::new(&scene, &p, &one_ray())
        .unwrap()
        .trace(position, direction);
    let image = render(&scene, &p, &one_ray()).unwrap();
    for (c, sky) in [0.3, 0.5, 0.85].into_iter().enumerate() {
        let expected = integrals.radiance(&p, c, scene.sun_color[c], sky, scene.air_distance);
        check_close(image.radiance[0][c], expected, 1e-13, "pixel");
    }
}
