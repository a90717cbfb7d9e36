//! Properties of the full-quality renderer over random small grids and hostile parameters:
//! every pixel finite and non-negative, more extinction never brightens the sky seen through the
//! cloud, and an empty cloud shows the sky exactly.

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Params, RenderConfig};
use cloudfit_lightpath::Camera;
use cloudfit_volume::{DensityGrid, Occupancy};
use glam::DVec3;
use proptest::prelude::*;

use crate::Scene;

/// The most voxels a random grid has (6 x 6 x 6).
const MAX_VOXELS: usize = 216;

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// A density: exact zeros, ordinary values, and values spread log-uniformly over `[1e-6, 1e6]`.
fn density() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(0.0f32),
        0.0f32..2.0,
        (-6.0f64..=6.0).prop_map(|e| 10f64.powf(e) as f32),
    ]
}

/// Grid dimensions from 1x1x1 to 6x6x6 and enough densities for the largest.
fn grid_input() -> impl Strategy<Value = ([usize; 3], Vec<f32>)> {
    (
        [1usize..=6, 1usize..=6, 1usize..=6],
        prop::collection::vec(density(), MAX_VOXELS),
    )
}

/// A unit-ish direction away from zero.
fn direction() -> impl Strategy<Value = DVec3> {
    [-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0].prop_filter_map("non-zero direction", |[x, y, z]| {
        let v = DVec3::new(x, y, z);
        (v.length() > 1e-3).then(|| v.normalize())
    })
}

fn rgb(max: f64) -> impl Strategy<Value = [f64; 3]> {
    [0.0..=max, 0.0..=max, 0.0..=max]
}

fn sky() -> impl Strategy<Value = Sky> {
    prop_oneof![
        rgb(2.0).prop_map(Sky::Constant),
        (rgb(2.0), rgb(2.0)).prop_map(|(zenith, horizon)| Sky::Gradient { zenith, horizon }),
    ]
}

fn params() -> impl Strategy<Value = Params> {
    (0.0f64..=1e4, 0.0f64..=10.0, 0.0f64..=10.0, rgb(50.0)).prop_map(
        |(extinction, albedo, ambient, air_extinction)| Params {
            extinction,
            albedo,
            ambient,
            air_extinction,
        },
    )
}

/// Everything but the parameters: grid, camera offset and size, sun, sky, haze distance.
#[derive(Clone, Debug)]
struct SceneInput {
    dims: [usize; 3],
    data: Vec<f32>,
    view_from: DVec3,
    size: (usize, usize),
    sun_direction: DVec3,
    sun_color: [f64; 3],
    sky: Sky,
    air_distance: f64,
}

fn scene_input() -> impl Strategy<Value = SceneInput> {
    (
        grid_input(),
        direction(),
        (4usize..=8, 4usize..=8),
        direction(),
        rgb(5.0),
        sky(),
        0.0f64..=100.0,
    )
        .prop_map(
            |((dims, data), view_from, size, sun_direction, sun_color, sky, air_distance)| {
                SceneInput {
                    dims,
                    data,
                    view_from,
                    size,
                    sun_direction,
                    sun_color,
                    sky,
                    air_distance,
                }
            },
        )
}

/// The scene of `input` with its grid's densities replaced by `zero` when asked; the camera
/// looks at the grid's centre from 4 grid diagonals away with a field of view that frames it.
fn build(input: &SceneInput, zero: bool) -> Scene {
    let n = input.dims.iter().product::<usize>();
    let data = if zero {
        vec![0.0; n]
    } else {
        input.data[..n].to_vec()
    };
    let grid = DensityGrid::new(input.dims, data).unwrap();
    let occupancy = Occupancy::new(&grid, 2);
    let bounds = grid.world_bounds();
    let centre = (bounds.min + bounds.max) * 0.5;
    let diagonal = (bounds.max - bounds.min).length();
    let position = centre + input.view_from * (4.0 * diagonal);
    // Pick an up hint that is not parallel to the view direction.
    let up = if input.view_from.cross(DVec3::Y).length() > 0.1 {
        DVec3::Y
    } else {
        DVec3::X
    };
    let camera = Camera::new(position, centre, up, 20.0, input.size.0, input.size.1).unwrap();
    Scene {
        grid,
        occupancy,
        camera,
        sun_direction: input.sun_direction,
        sun_color: input.sun_color,
        sky: input.sky.clone(),
        air_distance: input.air_distance,
    }
}

/// Coarser than the default step, to keep a case cheap; the properties hold for any step.
fn render_config() -> RenderConfig {
    RenderConfig {
        step: 0.25,
        ..RenderConfig::default()
    }
}

proptest! {
    #![proptest_config(config(64))]

    #[test]
    fn every_pixel_is_finite_and_non_negative(input in scene_input(), params in params()) {
        let image = build(&input, false).render(&params, &render_config());
        prop_assert_eq!(image.pixels.len(), input.size.0 * input.size.1);
        for (p, pixel) in image.pixels.iter().enumerate() {
            for value in pixel {
                prop_assert!(
                    value.is_finite() && *value >= 0.0,
                    "pixel {} = {:?} for {:?}", p, pixel, params
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(config(48))]

    #[test]
    fn more_extinction_never_brightens_the_sky_through_the_cloud(
        input in scene_input(),
        low in 0.0f64..=1e4,
        high in 0.0f64..=1e4,
        air_extinction in rgb(50.0),
    ) {
        // With albedo = ambient = 0 a pixel is the sky times e^(-kappa tau) seen through the haze,
        // which cannot grow with kappa.
        let (low, high) = (low.min(high), low.max(high));
        let scene = build(&input, false);
        let at = |extinction| {
            let params = Params { extinction, albedo: 0.0, ambient: 0.0, air_extinction };
            scene.render(&params, &render_config())
        };
        let (dim, bright) = (at(high), at(low));
        for (p, (d, b)) in dim.pixels.iter().zip(&bright.pixels).enumerate() {
            for c in 0..3 {
                let (d, b) = (f64::from(d[c]), f64::from(b[c]));
                // f32 rounding, and the early exit's remainder below 1e-7 of the sky.
                let slack = 1e-6 * b.abs() + 1e-6;
                prop_assert!(
                    d <= b + slack,
                    "pixel {} channel {}: kappa {} gives {} > {} at kappa {}", p, c, high, d, b, low
                );
            }
        }
        // The sky bounds every such pixel.
        for (x, y) in (0..input.size.1).flat_map(|y| (0..input.size.0).map(move |x| (x, y))) {
            let sky = scene.sky.radiance(x, y, scene.camera.ray_direction(x, y));
            let pixel = bright.pixels[y * input.size.0 + x];
            for c in 0..3 {
                prop_assert!(f64::from(pixel[c]) <= sky[c] * (1.0 + 1e-6) + 1e-6);
            }
        }
    }
}

proptest! {
    #![proptest_config(config(32))]

    #[test]
    fn zero_density_shows_the_sky_exactly(input in scene_input(), params in params()) {
        let scene = build(&input, true);
        let image = scene.render(&params, &render_config());
        prop_assert!(image.cloud.iter().all(|c| !c));
        for y in 0..input.size.1 {
            for x in 0..input.size.0 {
                let sky = scene.sky.radiance(x, y, scene.camera.ray_direction(x, y));
                prop_assert_eq!(image.pixels[y * input.size.0 + x], sky.map(|v| v as f32));
            }
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// The search's evaluator, fed view samples made at the renderer's step, reproduces the
    /// full-quality render with the same nodes (no adaptive placement): the bound is f32 storage of the samples and terms, 1e-4 relative
    /// (or 1e-6 absolute) per channel.
    #[test]
    fn evaluator_equals_the_full_quality_render(
        seed in 0u64..1000,
        extinction in 0.0f64..3.0,
        albedo in 0.0f64..2.0,
        ambient in 0.0f64..1.0,
        air in 0.0f64..3.0,
    ) {
        use cloudfit_atmosphere::Sky;
        use cloudfit_integrator::{Evaluator, EvaluatorConfig, Params, RenderConfig, Setup, render};
        use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig, ViewConfig, ViewSamples};
        use cloudfit_volume::{DensityGrid, Occupancy};
        use glam::DVec3;
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 33) as f64) / (1u64 << 31) as f64
        };
        let grid = DensityGrid::from_fn([6, 5, 7], |_, _, _| {
            let v = next();
            if v < 0.3 { 0.0 } else { (2.0 * v) as f32 }
        })
        .unwrap();
        let occupancy = Occupancy::new(&grid, 2);
        let medium = Medium::new(&grid, Some(&occupancy));
        let sun_direction = DVec3::new(next() - 0.5, 0.3 + next(), next() - 0.5);
        let sun_depth = SunDepth::new(&medium, sun_direction, &SunDepthConfig::default()).unwrap();
        let camera =
            Camera::new(DVec3::new(3.0, 2.5, -15.0), DVec3::new(3.0, 2.5, 3.5), DVec3::Y, 30.0, 8, 6)
                .unwrap();
        let sky = Sky::Constant([0.3, 0.5, 0.85]);
        let setup = Setup {
            medium: &medium,
            sun_depth: &sun_depth,
            camera: &camera,
            sun_color: [1.0, 0.9, 0.8],
            sky: &sky,
            air_distance: 1.0,
        };
        let params = Params { extinction, albedo, ambient, air_extinction: [air, 0.5 * air, 0.1] };
        let config = RenderConfig { adaptive_nodes: false, ..RenderConfig::default() };
        let image = render(&setup, &params, &config).unwrap();
        let samples =
            ViewSamples::new(&medium, &camera, &sun_depth, &ViewConfig { step: config.step }).unwrap();
        let evaluator = Evaluator::new(&samples, EvaluatorConfig::default());
        let terms = evaluator.terms(extinction);
        for (idx, &pixel) in samples.cloud_pixels().iter().enumerate() {
            for c in 0..3 {
                let air_transmittance = (-params.air_extinction[c]).exp() as f32;
                let sky_c = [0.3f32, 0.5, 0.85][c];
                let fast = terms.seen_radiance(
                    idx,
                    setup.sun_color[c] as f32,
                    albedo as f32,
                    ambient as f32,
                    sky_c,
                    air_transmittance,
                );
                let full = image.pixels[pixel as usize][c];
                let bound = 1e-4 * full.abs().max(fast.abs()) + 1e-6;
                proptest::prop_assert!((fast - full).abs() <= bound, "pixel {pixel} channel {c}: {fast} vs {full}");
            }
        }
        // The same pixels see the cloud.
        let render_cloud = image.cloud.iter().filter(|&&c| c).count();
        proptest::prop_assert_eq!(render_cloud, samples.cloud_pixel_count());
    }
}
