//! Integration tests of the reference renderer: closed forms, convergence, agreement with
//! cloudfit's own renderer, input checks.
#![allow(missing_docs)]

mod against_integrator;
mod closed_forms;
mod convergence;
mod inputs;
mod volume;

use cloudfit_reference::{
    ReferenceCamera, ReferenceConfig, ReferenceParams, ReferenceRenderer, ReferenceScene,
    ReferenceSky,
};
use cloudfit_volume::DensityGrid;
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A grid of seeded random densities in `[0, 1)`, about a quarter of them zero, at `origin` with
/// voxel size `voxel_size`.
pub fn random_grid(dims: [usize; 3], seed: u64, origin: DVec3, voxel_size: DVec3) -> DensityGrid {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let data = (0..dims[0] * dims[1] * dims[2])
        .map(|_| {
            let value: f32 = rng.random_range(0.0..1.0);
            if value < 0.25 { 0.0 } else { value }
        })
        .collect();
    DensityGrid::new(dims, data)
        .unwrap()
        .with_transform(origin, voxel_size)
        .unwrap()
}

/// A one-pixel camera at `position` whose single centre ray points at `look_at`.
pub fn pinhole(position: DVec3, look_at: DVec3) -> ReferenceCamera {
    ReferenceCamera {
        position,
        look_at,
        up: DVec3::Y,
        fov_y_deg: 10.0,
        width: 1,
        height: 1,
    }
}

/// A scene of `grid` seen by `camera`, sunlit from `sun_direction`, with a constant sky.
pub fn scene(
    grid: &DensityGrid,
    camera: ReferenceCamera,
    sun_direction: DVec3,
) -> ReferenceScene<'_> {
    ReferenceScene {
        grid,
        camera,
        sun_direction,
        sun_color: [1.0, 0.9, 0.8],
        sky: ReferenceSky::Constant([0.3, 0.5, 0.85]),
        air_distance: 1.0,
    }
}

/// Parameters with no air.
pub fn params(extinction: f64, albedo: f64, ambient: f64) -> ReferenceParams {
    ReferenceParams {
        extinction,
        albedo,
        ambient,
        air_extinction: [0.0; 3],
    }
}

/// One sub-pixel ray a pixel, the default quadrature.
pub fn one_ray() -> ReferenceConfig {
    ReferenceConfig {
        subpixels: 1,
        ..ReferenceConfig::default()
    }
}

/// The renderer of `scene` with `params` and one ray a pixel.
pub fn renderer(scene: &ReferenceScene<'_>, params: &ReferenceParams) -> ReferenceRenderer {
    ReferenceRenderer::new(scene, params, &one_ray()).unwrap()
}

/// Asserts `actual` is within `relative * |expected|` of `expected` (or within 1e-15 of it).
#[track_caller]
pub fn check_close(actual: f64, expected: f64, relative: f64, what: &str) {
    let error = (actual - expected).abs() / expected.abs().max(1e-15);
    assert!(
        error <= relative,
        "{what}: {actual} against {expected} (relative error {error:.2e}, allowed {relative:.0e})"
    );
}
