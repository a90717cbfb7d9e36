//! What the renderer refuses, its camera against cloudfit's, determinism and progress.

use cloudfit_lightpath::Camera;
use cloudfit_reference::{
    MAX_RAYS, ReferenceCamera, ReferenceConfig, ReferenceError, ReferenceSky, render,
    render_with_progress,
};
use cloudfit_volume::DensityGrid;
use glam::DVec3;

use crate::convergence::{cumulus_scene, small_cumulus};
use crate::{params, scene};

fn camera() -> ReferenceCamera {
    ReferenceCamera {
        position: DVec3::new(2.0, 2.0, -10.0),
        look_at: DVec3::new(2.0, 2.0, 2.0),
        up: DVec3::Y,
        fov_y_deg: 30.0,
        width: 4,
        height: 3,
    }
}

/// The error of rendering a small box with the inputs `edit` makes.
fn error_of(
    edit: impl FnOnce(
        &mut cloudfit_reference::ReferenceScene<'_>,
        &mut cloudfit_reference::ReferenceParams,
        &mut ReferenceConfig,
    ),
) -> String {
    let grid = DensityGrid::new([4, 4, 4], vec![0.5; 64]).unwrap();
    let mut scene = scene(&grid, camera(), DVec3::Y);
    let mut p = params(0.5, 0.5, 0.2);
    let mut config = ReferenceConfig::default();
    edit(&mut scene, &mut p, &mut config);
    render(&scene, &p, &config).unwrap_err().to_string()
}

#[track_caller]
fn check_refused(message: &str, expected: &str) {
    assert!(
        message.contains(expected),
        "{message:?} should mention {expected:?}"
    );
}

#[test]
fn bad_inputs_are_refused_with_the_field_named() {
    check_refused(
        &error_of(|_, p, _| p.extinction = f64::NAN),
        "params.extinction is NaN",
    );
    check_refused(
        &error_of(|_, p, _| p.albedo = -0.1),
        "params.albedo is -0.1",
    );
    check_refused(
        &error_of(|_, p, _| p.ambient = f64::INFINITY),
        "params.ambient",
    );
    check_refused(
        &error_of(|_, p, _| p.air_extinction[2] = -1.0),
        "params.air_extinction",
    );
    check_refused(&error_of(|s, _, _| s.camera.up = DVec3::Z), "parallel");
    check_refused(&error_of(|s, _, _| s.camera.up = DVec3::ZERO), "parallel");
    check_refused(
        &error_of(|s, _, _| s.camera.look_at = s.camera.position),
        "same point",
    );
    check_refused(
        &error_of(|s, _, _| s.camera.fov_y_deg = 180.0),
        "camera.fov_y_deg",
    );
    check_refused(&error_of(|s, _, _| s.camera.width = 0), "camera.width is 0");
    check_refused(
        &error_of(|s, _, _| s.camera.position.x = f64::NAN),
        "camera.position",
    );
    check_refused(
        &error_of(|s, _, _| s.sun_direction = DVec3::ZERO),
        "scene.sun_direction",
    );
    check_refused(
        &error_of(|s, _, _| s.sun_color = [1.0, -1.0, 1.0]),
        "scene.sun_color",
    );
    check_refused(
        &error_of(|s, _, _| s.air_distance = -2.0),
        "scene.air_distance",
    );
    check_refused(
        &error_of(|s, _, _| {
            s.sky = ReferenceSky::Gradient {
                zenith: [f64::NAN; 3],
                horizon: [0.5; 3],
            }
        }),
        "sky.zenith",
    );
    check_refused(
        &error_of(|_, _, c| c.subpixels = 0),
        "config.subpixels is 0",
    );
    check_refused(
        &error_of(|_, _, c| c.gauss_order = 33),
        "config.gauss_order is 33",
    );
    check_refused(
        &error_of(|_, _, c| c.max_piece_voxels = 0.0),
        "config.max_piece_voxels",
    );
    check_refused(
        &error_of(|s, _, c| {
            s.camera.width = 100_000;
            s.camera.height = 100_000;
            c.subpixels = 1;
        }),
        "exceed the limit",
    );
    let rays_side = (MAX_RAYS as f64).sqrt() as usize;
    check_refused(
        &error_of(|s, _, c| {
            s.camera.width = rays_side / 4;
            s.camera.height = rays_side / 4;
            c.subpixels = 5;
        }),
        "exceed the limit",
    );
    check_refused(
        &error_of(|s, _, _| {
            s.camera.width = usize::MAX;
            s.camera.height = 3;
        }),
        "exceed the limit",
    );
}

#[test]
fn a_camera_is_checked_on_its_own() {
    assert!(camera().validate().is_ok());
    assert!(matches!(
        ReferenceCamera {
            width: 0,
            ..camera()
        }
        .validate(),
        Err(ReferenceError::Value {
            field: "camera.width",
            ..
        })
    ));
    assert!(matches!(
        ReferenceCamera {
            up: DVec3::Z,
            ..camera()
        }
        .direction(0.5, 0.5),
        Err(ReferenceError::UpParallel { .. })
    ));
}

#[test]
fn rays_go_through_the_image_points_that_cloudfit_cameras_use() {
    let ours = ReferenceCamera {
        position: DVec3::new(3.0, -1.0, 2.0),
        look_at: DVec3::new(-4.0, 5.0, 20.0),
        up: DVec3::new(0.1, 1.0, 0.2),
        fov_y_deg: 47.0,
        width: 13,
        height: 7,
    };
    let theirs = Camera::new(ours.position, ours.look_at, ours.up, ours.fov_y_deg, 13, 7).unwrap();
    for y in 0..7 {
        for x in 0..13 {
            let direction = ours.direction(x as f64 + 0.5, y as f64 + 0.5).unwrap();
            let error = (direction - theirs.ray_direction(x, y)).length();
            assert!(error < 1e-15, "pixel ({x}, {y}): {error:.1e}");
        }
    }
    // The image's top-left corner looks up and to the left of the view direction.
    let corner = ours.direction(0.0, 0.0).unwrap();
    let forward = (ours.look_at - ours.position).normalize();
    let right = forward.cross(ours.up).normalize();
    assert!(corner.dot(right) < 0.0 && corner.dot(right.cross(forward)) > 0.0);
}

#[test]
fn the_image_is_the_same_on_any_number_of_threads_and_reports_progress() {
    let grid = small_cumulus();
    let scene = cumulus_scene(&grid, 24, 18);
    let p = params(0.5, 0.6, 0.2);
    let config = ReferenceConfig {
        subpixels: 2,
        ..ReferenceConfig::default()
    };
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut reports = Vec::new();
        let image = pool.install(|| {
            render_with_progress(&scene, &p, &config, &mut |done, total| {
                reports.push((done, total))
            })
            .unwrap()
        });
        (image, reports)
    };
    let (one, reports) = on(1);
    let (three, _) = on(3);
    assert_eq!(one, three);
    assert!(one.cloud_mask().iter().any(|&m| m));
    assert_eq!(reports.last(), Some(&(18, 18)));
    assert!(reports.windows(2).all(|w| w[0].0 < w[1].0), "{reports:?}");
}
