//! The full-quality renderer on grazing rays: cameras that look along a face, an edge, a voxel
//! face or a plane of voxel centres of the grid, just past its box, or along a diagonal through
//! its corners, with suns along axes and faces too, and hostile parameters.
//!
//! Every pixel is finite and within its physical bounds (eq. 1 and 4), given the cloud's
//! transmittance `T = e^(-kappa tau)` along it: at least the sky through the cloud and the haze,
//! `a I_sky T + (1 - a) I_sky`, at most that plus `a I_l (beta + I_m) (1 - T) / kappa`, with
//! `a = e^(-kappa_s d_c)`: the integral of `rho e^(-kappa tau)` is `(1 - T) / kappa` (at most
//! `tau_max`, the largest density times the ray's chord through the grid's box), and
//! `e^(-kappa tau_s) <= 1`. `T` itself is at least `e^(-kappa tau_max)`. A pixel that misses the
//! cloud shows the sky exactly. The centre pixel of an axis-aligned view runs exactly along its
//! line: the render's view depth there equals [`line_density_depth`] and its transmittance
//! `e^(-kappa tau)`.

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Params, RenderConfig, ray_terms};
use cloudfit_lightpath::{
    CLOUD_DEPTH_THRESHOLD, Camera, Medium, SunDepth, SunDepthConfig, line_density_depth,
};
use cloudfit_volume::{DensityGrid, Occupancy};
use glam::DVec3;
use proptest::prelude::*;

use crate::Scene;

/// The most voxels a random grid has (6 x 6 x 6).
const MAX_VOXELS: usize = 216;

/// Twice the rounding of an f32 near 1.
const F32_ULP: f64 = 1.2e-7;

/// How far "just outside" a face is, in voxels: 2^-20, exactly representable.
const JUST_OUTSIDE: f64 = 1.0 / 1_048_576.0;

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

fn rgb(max: f64) -> impl Strategy<Value = [f64; 3]> {
    [0.0..=max, 0.0..=max, 0.0..=max]
}

/// The hostile ranges of the issue: extinction in `[0, 1e4]` (exact 0 and small values too),
/// albedo and ambient in `[0, 10]`, air extinction in `[0, 50]`.
fn params() -> impl Strategy<Value = Params> {
    let extinction = prop_oneof![
        Just(0.0f64),
        0.0f64..=1e4,
        (-6.0f64..=4.0).prop_map(|e| 10f64.powf(e)),
    ];
    (extinction, 0.0f64..=10.0, 0.0f64..=10.0, rgb(50.0)).prop_map(
        |(extinction, albedo, ambient, air_extinction)| Params {
            extinction,
            albedo,
            ambient,
            air_extinction,
        },
    )
}

fn sky() -> impl Strategy<Value = Sky> {
    prop_oneof![
        rgb(2.0).prop_map(Sky::Constant),
        (rgb(2.0), rgb(2.0)).prop_map(|(zenith, horizon)| Sky::Gradient { zenith, horizon }),
    ]
}

/// Toward the sun: along an axis (grazing the faces parallel to it), along a face diagonal, or
/// anywhere.
fn sun_direction() -> impl Strategy<Value = DVec3> {
    let sign = |positive: bool| if positive { 1.0 } else { -1.0 };
    let axis = (0usize..3, any::<bool>()).prop_map(move |(axis, up)| {
        let mut v = DVec3::ZERO;
        v[axis] = sign(up);
        v
    });
    let face_diagonal =
        (0usize..3, any::<bool>(), any::<bool>()).prop_map(move |(normal, a, b)| {
            let mut v = DVec3::ZERO;
            v[(normal + 1) % 3] = sign(a);
            v[(normal + 2) % 3] = sign(b);
            v.normalize()
        });
    let any_direction =
        [-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0].prop_filter_map("non-zero", |[x, y, z]| {
            let v = DVec3::new(x, y, z);
            (v.length() > 1e-3).then(|| v.normalize())
        });
    prop_oneof![axis, face_diagonal, any_direction]
}

/// A voxel coordinate across a view line on an axis of `n` voxels, by kind: 0 the low face, 1 the
/// high face, 2 a voxel face (`index % (n + 1)`), 3 a centre plane (`index % n + 1/2`), 4 anywhere
/// inside (`fraction * n`), 5 and 6 2^-20 voxels below and above the box.
#[derive(Clone, Copy, Debug)]
struct Offset {
    kind: u8,
    index: usize,
    fraction: f64,
}

fn offset() -> impl Strategy<Value = Offset> {
    // On or inside the box in 6 cases out of 7 per axis.
    (
        prop_oneof![6 => 0u8..5, 1 => 5u8..7],
        0usize..7,
        0.0f64..=1.0,
    )
        .prop_map(|(kind, index, fraction)| Offset {
            kind,
            index,
            fraction,
        })
}

impl Offset {
    fn resolve(self, n: usize) -> f64 {
        let n_f = n as f64;
        match self.kind {
            0 => 0.0,
            1 => n_f,
            2 => (self.index % (n + 1)) as f64,
            3 => (self.index % n) as f64 + 0.5,
            4 => self.fraction * n_f,
            5 => -JUST_OUTSIDE,
            _ => n_f + JUST_OUTSIDE,
        }
    }
}

/// Where the camera looks from, in voxel coordinates of the grid.
#[derive(Clone, Copy, Debug)]
enum View {
    /// Along `axis` (toward +axis when `forward`) from 3 voxels outside, the centre pixel's ray on
    /// the line at the two offsets across it.
    Axis {
        axis: usize,
        forward: bool,
        offsets: [Offset; 2],
    },
    /// At the box corner `corner` (bit a set: the high side on axis a) from 2 voxels outside,
    /// along the box diagonal or, with `face_normal`, along the diagonal of a face through it.
    Diagonal {
        corner: usize,
        face_normal: Option<usize>,
    },
}

fn view() -> impl Strategy<Value = View> {
    prop_oneof![
        3 => (0usize..3, any::<bool>(), [offset(), offset()]).prop_map(
            |(axis, forward, offsets)| View::Axis { axis, forward, offsets }
        ),
        1 => (0usize..8, prop::option::of(0usize..3))
            .prop_map(|(corner, face_normal)| View::Diagonal { corner, face_normal }),
    ]
}

#[derive(Clone, Debug)]
struct SceneInput {
    dims: [usize; 3],
    data: Vec<f32>,
    /// Index into `[0.5, 1, 2]` per axis.
    voxel_size: [usize; 3],
    view: View,
    /// Image size `(2 w + 1) x (2 h + 1)`: odd, so that a centre pixel exists.
    half_size: (usize, usize),
    fov_y_deg: f64,
    sun_direction: DVec3,
    sun_color: [f64; 3],
    sky: Sky,
    air_distance: f64,
}

fn scene_input() -> impl Strategy<Value = SceneInput> {
    (
        (
            [1usize..=6, 1usize..=6, 1usize..=6],
            prop::collection::vec(density(), MAX_VOXELS),
            [0usize..3, 0usize..3, 0usize..3],
        ),
        view(),
        (0usize..4, 0usize..4),
        1.0f64..40.0,
        sun_direction(),
        rgb(5.0),
        sky(),
        0.0f64..=100.0,
    )
        .prop_map(
            |(
                (dims, data, voxel_size),
                view,
                half_size,
                fov_y_deg,
                sun_direction,
                sun_color,
                sky,
                air_distance,
            )| SceneInput {
                dims,
                data,
                voxel_size,
                view,
                half_size,
                fov_y_deg,
                sun_direction,
                sun_color,
                sky,
                air_distance,
            },
        )
}

/// The scene, and the centre pixel's line when it is axis-aligned (its world direction).
fn build(input: &SceneInput) -> (Scene, Option<DVec3>) {
    let n = input.dims.iter().product::<usize>();
    let sizes = [0.5, 1.0, 2.0];
    let grid = DensityGrid::new(input.dims, input.data[..n].to_vec())
        .unwrap()
        .with_transform(
            DVec3::new(1.0, -2.0, 0.0),
            DVec3::from(input.voxel_size.map(|i| sizes[i])),
        )
        .unwrap();
    let dims = input.dims.map(|d| d as f64);
    let (from, toward, up, axis_direction) = match input.view {
        View::Axis {
            axis,
            forward,
            offsets,
        } => {
            let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
            let mut at = DVec3::ZERO;
            at[b] = offsets[0].resolve(input.dims[b]);
            at[c] = offsets[1].resolve(input.dims[c]);
            at[axis] = if forward { -3.0 } else { dims[axis] + 3.0 };
            let mut direction = DVec3::ZERO;
            direction[axis] = if forward { 1.0 } else { -1.0 };
            let mut up = DVec3::ZERO;
            up[b] = 1.0;
            (at, at + direction, up, Some(direction))
        }
        View::Diagonal {
            corner,
            face_normal,
        } => {
            let high = DVec3::new(
                (corner & 1) as f64,
                ((corner >> 1) & 1) as f64,
                ((corner >> 2) & 1) as f64,
            );
            let at = high * DVec3::from(dims);
            let mut inward = DVec3::ONE - 2.0 * high;
            if let Some(normal) = face_normal {
                inward[normal] = 0.0;
            }
            // Two non-zero components: never parallel to y or to x.
            let up = if inward.x == 0.0 { DVec3::X } else { DVec3::Y };
            (at - 2.0 * inward, at, up, None)
        }
    };
    let camera = Camera::new(
        grid.world_from_grid(from),
        grid.world_from_grid(toward),
        up,
        input.fov_y_deg,
        2 * input.half_size.0 + 1,
        2 * input.half_size.1 + 1,
    )
    .unwrap();
    let occupancy = Occupancy::new(&grid, 2);
    let scene = Scene {
        grid,
        occupancy,
        camera,
        sun_direction: input.sun_direction,
        sun_color: input.sun_color,
        sky: input.sky.clone(),
        air_distance: input.air_distance,
    };
    let axis_direction = axis_direction.map(|d| (d * scene.grid.voxel_size()).normalize());
    (scene, axis_direction)
}

proptest! {
    #![proptest_config(config(64))]

    #[test]
    fn grazing_pixels_are_finite_and_within_their_physical_bounds(
        input in scene_input(),
        params in params(),
    ) {
        let (scene, _) = build(&input);
        let config = RenderConfig::default();
        let image = scene.render(&params, &config);
        let camera = &scene.camera;
        let (width, height) = (camera.width(), camera.height());
        let bounds = scene.grid.world_bounds();
        let max_density = f64::from(scene.grid.data().iter().copied().fold(0.0f32, f32::max));
        let kappa = params.extinction;
        for y in 0..height {
            for x in 0..width {
                let p = y * width + x;
                let direction = camera.ray_direction(x, y);
                let sky = scene.sky.radiance(x, y, direction);
                let pixel = image.pixels[p];
                if !image.cloud[p] {
                    prop_assert_eq!(pixel, sky.map(|v| v as f32), "pixel ({}, {})", x, y);
                    continue;
                }
                let chord = bounds
                    .clip_ray(camera.position(), direction)
                    .map_or(0.0, |(t0, t1)| t1 - t0);
                prop_assert!(chord > 0.0, "pixel ({}, {}) sees a cloud but misses the box", x, y);
                let tau_max = max_density * chord;
                // The render's own transmittance T = e^(-kappa tau) gives its ambient integral
                // (1 - T) / kappa; T is stored as f32.
                let transmittance = f64::from(image.transmittance[p]);
                prop_assert!((0.0..=1.0).contains(&transmittance));
                prop_assert!(transmittance >= (-kappa * tau_max).exp() * (1.0 - 1e-6) - F32_ULP);
                let attenuated = if kappa > 0.0 {
                    tau_max.min((1.0 - transmittance + F32_ULP) / kappa)
                } else {
                    tau_max
                };
                let t_low = (transmittance - F32_ULP).max(0.0);
                let t_high = (transmittance + F32_ULP).min(1.0);
                for c in 0..3 {
                    let value = f64::from(pixel[c]);
                    let a = (-params.air_extinction[c] * scene.air_distance).exp();
                    let lower = a * sky[c] * t_low + (1.0 - a) * sky[c];
                    let light = scene.sun_color[c] * (params.albedo + params.ambient) * attenuated;
                    let upper = a * (light + sky[c] * t_high) + (1.0 - a) * sky[c];
                    // f32 output and f64 sums.
                    let slack = 1e-6 * upper + 1e-30;
                    prop_assert!(
                        value.is_finite() && value >= lower - slack && value <= upper + slack,
                        "pixel ({}, {}) channel {}: {} outside [{}, {}] for {:?}",
                        x, y, c, value, lower, upper, params
                    );
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(config(64))]

    #[test]
    fn an_axis_aligned_centre_ray_has_the_exact_depth_and_transmittance(
        input in scene_input(),
        extinction in prop_oneof![
            Just(0.0f64),
            0.0f64..=1e4,
            (-6.0f64..=2.0).prop_map(|e| 10f64.powf(e)),
        ],
    ) {
        let (scene, Some(direction)) = build(&input) else {
            return Ok(());
        };
        let camera = &scene.camera;
        let (width, height) = (camera.width(), camera.height());
        let (cx, cy) = (width / 2, height / 2);
        prop_assert_eq!(camera.ray_direction(cx, cy), direction);
        let exact = scene
            .grid
            .world_bounds()
            .clip_ray(camera.position(), direction)
            .map_or(0.0, |(_, t_exit)| {
                line_density_depth(&scene.grid, camera.position(), direction, t_exit)
            });

        // The render's walk at its default step, without the early exit (kappa = 0): each
        // cell's piece is integrated exactly.
        let config = RenderConfig::default();
        let medium = Medium::new(&scene.grid, Some(&scene.occupancy));
        let sun_depth =
            SunDepth::new(&medium, scene.sun_direction, &SunDepthConfig::default()).unwrap();
        let terms = ray_terms(
            &medium,
            &sun_depth,
            camera.position(),
            direction,
            0.0,
            &config,
        );
        prop_assert!(
            (terms.view_depth - exact).abs() <= 2e-7 * exact,
            "view depth {} vs line_density_depth {}", terms.view_depth, exact
        );

        let params = Params { extinction, albedo: 1.0, ambient: 1.0, air_extinction: [0.5; 3] };
        let image = scene.render(&params, &config);
        let centre = cy * width + cx;
        if exact > CLOUD_DEPTH_THRESHOLD * (1.0 + 1e-6) {
            prop_assert!(image.cloud[centre], "depth {} but not a cloud pixel", exact);
            let expected = (-extinction * exact).exp();
            let actual = f64::from(image.transmittance[centre]);
            // The depth to f32 rounding, kappa times it in the exponent, and the render's early
            // exit below its exit transmittance.
            let slack =
                2e-7 * (1.0 + extinction * exact) * expected + 1.1 * config.exit_transmittance;
            prop_assert!(
                (actual - expected).abs() <= slack,
                "transmittance {} vs e^(-{} * {}) = {}", actual, extinction, exact, expected
            );
        } else if exact < CLOUD_DEPTH_THRESHOLD * (1.0 - 1e-6) {
            prop_assert!(!image.cloud[centre], "depth {} but a cloud pixel", exact);
            prop_assert_eq!(image.transmittance[centre], 1.0);
        }
    }
}
