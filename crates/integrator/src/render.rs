//! The full-quality renderer: paper eq. 1-4 per pixel, integrated cell by cell.

use cloudfit_atmosphere::{Sky, through_air};
use cloudfit_lightpath::{
    CLOUD_DEPTH_THRESHOLD, Camera, CellPiece, Medium, SunDepth, ViewConfig, ViewSamples,
};
use glam::DVec3;
use rayon::prelude::*;

use crate::{
    Evaluator, EvaluatorConfig, IntegratorError, Params, ambient_and_transmittance, attenuated_mass,
};

/// Past this exponent `e^(-x)` is 0 in f64 (its smallest subnormal is about `e^(-745)`).
const NEGLIGIBLE_EXPONENT: f64 = 746.0;

/// What a render needs besides the parameters: the cloud, its sun depths, the camera and the light.
#[derive(Clone, Debug)]
pub struct Setup<'a> {
    /// The density grid and its empty-space structure.
    pub medium: &'a Medium<'a>,
    /// The sun density depth for the sun direction of the scene.
    pub sun_depth: &'a SunDepth,
    /// The camera.
    pub camera: &'a Camera,
    /// Linear RGB sun radiance I_l (isotropic phase function folded in).
    pub sun_color: [f64; 3],
    /// The sky behind each pixel, I_sky.
    pub sky: &'a Sky,
    /// Camera-to-cloud distance d_c of eq. 4.
    pub air_distance: f64,
}

impl Setup<'_> {
    /// Checks the light and the sky against the camera.
    ///
    /// # Errors
    /// [`IntegratorError::Setup`] for a negative or non-finite sun colour or distance, or an image
    /// sky whose size differs from the camera's.
    pub fn validate(&self) -> Result<(), IntegratorError> {
        if !self.sun_color.iter().all(|c| c.is_finite() && *c >= 0.0) {
            return Err(IntegratorError::Setup(format!(
                "sun colour {:?} must be finite and >= 0",
                self.sun_color
            )));
        }
        if !(self.air_distance.is_finite() && self.air_distance >= 0.0) {
            return Err(IntegratorError::Setup(format!(
                "atmosphere distance {} must be finite and >= 0",
                self.air_distance
            )));
        }
        if let Sky::Image {
            width,
            height,
            radiance,
        } = self.sky
            && ((*width, *height) != (self.camera.width(), self.camera.height())
                || radiance.len() != width * height)
        {
            return Err(IntegratorError::Setup(format!(
                "sky image of {width}x{height} for a camera of {}x{}",
                self.camera.width(),
                self.camera.height()
            )));
        }
        Ok(())
    }
}

/// Settings of the full-quality renderer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderConfig {
    /// Mean spacing of the quadrature nodes along a view ray, in units of the smallest voxel
    /// edge: each ray's stretch inside a cell of the lattice of voxel centres is cut into pieces
    /// of at most three times this, each integrated with three Gauss-Legendre nodes (the same
    /// rule as [`ViewConfig::step`]).
    pub step: f64,
    /// A view ray stops once its transmittance through the cloud, `e^(-kappa tau)`, falls below
    /// this. The light left out is then at most this fraction of what an opaque, fully lit cloud
    /// sends (`I_l (albedo + ambient) / extinction`), and the sky seen through the rest of the
    /// cloud is overstated by at most this fraction of the sky. 0 marches every ray to its end.
    pub exit_transmittance: f64,
    /// Place the nodes where the light comes from: once a ray's transmittance through the cloud
    /// is below [`DIM_TRANSMITTANCE`], three nodes per cell instead of three per piece, and
    /// below [`DARK_TRANSMITTANCE`] one (the light from behind those depths is at most that
    /// fraction of the pixel's, so the coarser rule's error counts for that much less); and
    /// where the extinction is large, more pieces, so that the view attenuation changes by at
    /// most about e over one. `false` samples every cell at `step`, as [`ViewSamples`] do.
    pub adaptive_nodes: bool,
}

/// Transmittance below which [`RenderConfig::adaptive_nodes`] integrates each cell's stretch
/// with one three-node rule.
pub const DIM_TRANSMITTANCE: f64 = 0.05;

/// Transmittance below which [`RenderConfig::adaptive_nodes`] integrates each cell's stretch
/// with one node.
pub const DARK_TRANSMITTANCE: f64 = 0.002;

/// [`RenderConfig::exit_transmittance`] by default: 1e-5, some 200 times below half a code of
/// an 8-bit photo at white. Past it a ray's march would cost a fifth more for nothing a photo
/// can show (`cargo xtask bench` and docs/PERFORMANCE.md have the figures).
pub const RENDER_EXIT_TRANSMITTANCE: f64 = 1e-5;

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            step: 0.125,
            exit_transmittance: RENDER_EXIT_TRANSMITTANCE,
            adaptive_nodes: true,
        }
    }
}

/// A rendered image: linear RGB radiance per pixel and which pixels see the cloud.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Linear RGB, row major (`y * width + x`), `y = 0` at the top.
    pub pixels: Vec<[f32; 3]>,
    /// `true` where the pixel's ray meets the cloud (density depth above
    /// [`CLOUD_DEPTH_THRESHOLD`]).
    pub cloud: Vec<bool>,
    /// The cloud's transmittance `e^(-kappa tau(T))` along each pixel's ray (1 where the ray
    /// misses the cloud): how much of what lies behind the cloud shows through it.
    pub transmittance: Vec<f32>,
}

impl Image {
    /// The image averaged over blocks of `k x k` pixels (its sides divided by `k`, rounding
    /// down): what a camera whose pixels are the blocks records, each pixel the mean over its
    /// area. A pixel is cloud when any of its block is.
    pub fn box_filtered(&self, k: usize) -> Image {
        let k = k.max(1);
        let (width, height) = (self.width / k, self.height / k);
        let n = width * height;
        let mut out = Image {
            width,
            height,
            pixels: vec![[0.0; 3]; n],
            cloud: vec![false; n],
            transmittance: vec![0.0; n],
        };
        let weight = 1.0 / (k * k) as f64;
        for p in 0..n {
            let (x, y) = (p % width, p / width);
            let mut sum = [0.0f64; 3];
            let mut transmittance = 0.0f64;
            for s in 0..k * k {
                let fine = (k * y + s / k) * self.width + k * x + s % k;
                for (total, &value) in sum.iter_mut().zip(&self.pixels[fine]) {
                    *total += f64::from(value);
                }
                transmittance += f64::from(self.transmittance[fine]);
                out.cloud[p] |= self.cloud[fine];
            }
            out.pixels[p] = sum.map(|v| (v * weight) as f32);
            out.transmittance[p] = (transmittance * weight) as f32;
        }
        out
    }
}

/// The cloud's own light along one view ray before the air (eq. 1), split into its
/// parameter-linear parts for one extinction: `I_c = I_l (albedo * sun + ambient * ambient_mass) +
/// I_sky * transmittance`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayTerms {
    /// `integral rho e^(-kappa tau) e^(-kappa tau_s) dt` (the term beta multiplies).
    pub sun: f64,
    /// `integral rho e^(-kappa tau) dt = (1 - e^(-kappa tau(T))) / kappa` (the term I_m
    /// multiplies).
    pub ambient: f64,
    /// `e^(-kappa tau(T))`, the view ray's transmittance through the cloud.
    pub transmittance: f64,
    /// tau(T), the view ray's density depth.
    pub view_depth: f64,
}

impl RayTerms {
    /// Combines the terms into the pixel radiance of eq. 1 and 4 for one channel.
    #[inline]
    pub fn radiance(
        &self,
        params: &Params,
        channel: usize,
        sun_color: f64,
        sky: f64,
        air_distance: f64,
    ) -> f64 {
        let cloud = sun_color * (params.albedo * self.sun + params.ambient * self.ambient)
            + sky * self.transmittance;
        through_air(cloud, sky, params.air_extinction[channel], air_distance)
    }
}

/// The terms of eq. 1 along the ray `origin + t * direction` for `extinction`: the ray is
/// walked cell by cell of the lattice of voxel centres, where the density is a cubic of the ray
/// parameter, so that tau and the ambient term are exact; each cell's stretch is cut into
/// pieces of at most three times `config.step` voxels, and the sun term is three-point
/// Gauss-Legendre on each piece with the sun depth looked up at every node (coarser behind
/// dim depths with [`RenderConfig::adaptive_nodes`]). Where the extinction is large, pieces are
/// cut further so that the view attenuation changes by at most about e over one. The walk stops
/// once the ray's transmittance is below [`RenderConfig::exit_transmittance`] (0 never stops).
pub fn ray_terms(
    medium: &Medium<'_>,
    sun_depth: &SunDepth,
    origin: DVec3,
    direction: DVec3,
    extinction: f64,
    config: &RenderConfig,
) -> RayTerms {
    let grid = medium.grid();
    let max_piece = ViewConfig { step: config.step }.max_piece(grid.voxel_size().min_element());
    let inverse_piece = 1.0 / max_piece;
    // The view depths at which the transmittance falls below each bound (infinite for no
    // extinction, or for a bound switched off).
    let depth_at = |bound: f64, on: bool| {
        if extinction > 0.0 && bound > 0.0 && on {
            -bound.ln() / extinction
        } else {
            f64::INFINITY
        }
    };
    let depth_limit = depth_at(config.exit_transmittance, true);
    let dim = depth_at(DIM_TRANSMITTANCE, config.adaptive_nodes);
    let dark = depth_at(DARK_TRANSMITTANCE, config.adaptive_nodes);
    let mut view_depth = 0.0f64;
    let mut sun = 0.0f64;
    let mut stopped_early = false;
    let mut cursor = sun_depth.cursor(grid);
    let mut sun_at =
        |piece: &CellPiece, u: f64| cursor.at(origin + direction * (piece.t_start + u));
    medium.march_cells(
        origin,
        direction,
        0.0,
        f64::INFINITY,
        f64::INFINITY,
        |cell| {
            if view_depth > depth_limit {
                stopped_early = true;
                return false;
            }
            let mass = cell.mass();
            if extinction * view_depth > NEGLIGIBLE_EXPONENT {
                // e^(-kappa tau) is 0 in f64 from here on: only tau(T) is left to sum.
                view_depth += mass;
                return true;
            }
            // Parts over which the view attenuation changes by at most about e (a large
            // extinction), and no longer than the pieces of the depth's tier.
            let stiff = if config.adaptive_nodes {
                (extinction * mass).ceil()
            } else {
                1.0
            };
            let tier = if view_depth > dim {
                1.0
            } else {
                (cell.length * inverse_piece).ceil()
            };
            let parts = stiff.max(tier).max(1.0);
            let length = cell.length / parts;
            // tau(T) sums whole cells, so that it does not depend on how finely a cell is cut
            // (the parts' masses add up to the cell's only to rounding).
            let cell_end_depth = view_depth + mass;
            for part_idx in 0..parts as usize {
                if view_depth > depth_limit {
                    stopped_early = true;
                    return false;
                }
                let piece = cell.part(part_idx as f64 * length, length);
                let piece_mass = piece.mass();
                if extinction * view_depth > NEGLIGIBLE_EXPONENT {
                    view_depth += piece_mass;
                    continue;
                }
                if view_depth > dark {
                    // One node at the middle; the view attenuation integrated exactly over the
                    // piece's mass, the sun depth taken as the middle's.
                    let tau_s = sun_at(&piece, 0.5 * length);
                    sun += (-extinction * (view_depth + tau_s)).exp()
                        * attenuated_mass(extinction, piece_mass);
                } else {
                    for (u, node_mass, to) in piece.gauss_nodes() {
                        if node_mass > 0.0 {
                            let tau = view_depth + to;
                            sun += node_mass * (-extinction * (tau + sun_at(&piece, u))).exp();
                        }
                    }
                }
                view_depth += piece_mass;
            }
            view_depth = cell_end_depth;
            true
        },
    );
    if stopped_early {
        // The rest of the ray is opaque at this extinction: its density depth only enters
        // through e^(-kappa tau(T)), already below exit_transmittance; finish tau(T) coarsely.
        view_depth = view_depth.max(depth_limit);
    }
    let (ambient, transmittance) = ambient_and_transmittance(extinction, view_depth);
    RayTerms {
        sun,
        ambient,
        transmittance,
        view_depth,
    }
}

/// What [`render`] and [`render_samples`] refuse: bad parameters, a bad setup, an exit
/// transmittance outside `[0, 1)`.
fn check_inputs(
    setup: &Setup<'_>,
    params: &Params,
    config: &RenderConfig,
) -> Result<(), IntegratorError> {
    params.validate().map_err(IntegratorError::Params)?;
    setup.validate()?;
    if !(0.0..1.0).contains(&config.exit_transmittance) {
        return Err(IntegratorError::Setup(format!(
            "render exit transmittance {} must be in [0, 1)",
            config.exit_transmittance
        )));
    }
    Ok(())
}

/// [`render`]'s image from view samples that hold the render's own light paths: `samples` made
/// by [`ViewSamples::new`] with `setup`'s medium, camera and sun depth, at `config.step`. No ray
/// is traced again: each cloud pixel's quadrature is summed from the samples exactly as
/// [`render`] sums the nodes it walks (the same pieces, the same nodes and sun depths, stored in
/// f32), so the image agrees with [`render`]'s to about 1e-7 relative.
/// A search keeps such samples anyway, and its final image then costs one evaluator pass.
///
/// `config.exit_transmittance` 0 sums every sample; otherwise a ray's sum stops at the
/// evaluator's [`crate::EARLY_EXIT_TRANSMITTANCE`] (below the render's bound), and the view depth
/// is always the whole ray's.
///
/// # Errors
/// As [`render`], and [`IntegratorError::Setup`] when the samples are not of the camera's size.
pub fn render_samples(
    setup: &Setup<'_>,
    samples: &ViewSamples,
    params: &Params,
    config: &RenderConfig,
) -> Result<Image, IntegratorError> {
    check_inputs(setup, params, config)?;
    let camera = setup.camera;
    let (width, height) = (camera.width(), camera.height());
    if (samples.width(), samples.height()) != (width, height) {
        return Err(IntegratorError::Setup(format!(
            "view samples of {}x{} pixels for a camera of {width}x{height}",
            samples.width(),
            samples.height()
        )));
    }
    let sky_at = |pixel: usize| {
        let (x, y) = (pixel % width, pixel / width);
        setup.sky.radiance(x, y, camera.ray_direction(x, y))
    };
    let mut pixels: Vec<[f32; 3]> = (0..width * height)
        .into_par_iter()
        .with_min_len(1024)
        .map(|pixel| sky_at(pixel).map(|v| v as f32))
        .collect();
    let mut cloud = vec![false; width * height];
    let mut transmittance = vec![1.0f32; width * height];
    let evaluator = Evaluator::new(
        samples,
        EvaluatorConfig {
            early_exit: config.exit_transmittance > 0.0,
            ..EvaluatorConfig::default()
        },
    );
    let rendered: Vec<([f32; 3], f32)> = (0..samples.cloud_pixel_count())
        .into_par_iter()
        .with_min_len(64)
        .map(|idx| {
            let sky = sky_at(samples.cloud_pixels()[idx] as usize);
            let terms = evaluator.ray_terms(idx, params.extinction);
            let value = [0, 1, 2].map(|c| {
                terms.radiance(params, c, setup.sun_color[c], sky[c], setup.air_distance) as f32
            });
            (value, terms.transmittance as f32)
        })
        .collect();
    for (&pixel, (value, through)) in samples.cloud_pixels().iter().zip(rendered) {
        let pixel = pixel as usize;
        pixels[pixel] = value;
        cloud[pixel] = true;
        transmittance[pixel] = through;
    }
    Ok(Image {
        width,
        height,
        pixels,
        cloud,
        transmittance,
    })
}

/// Side of the square pixel tiles the renderer hands to its threads.
const RENDER_TILE: usize = 16;

/// One pixel of a rendered tile: its index, radiance, cloud flag and transmittance.
type RenderedPixel = (usize, [f32; 3], bool, f32);

/// Renders the image of eq. 1 and 4 for `params`, tiles of pixels in parallel.
///
/// Pixels whose ray misses the cloud show the sky exactly.
///
/// # Errors
/// [`IntegratorError::Params`] for a negative or non-finite parameter, the errors of
/// [`Setup::validate`], and [`IntegratorError::Setup`] for an exit transmittance outside
/// `[0, 1)`.
pub fn render(
    setup: &Setup<'_>,
    params: &Params,
    config: &RenderConfig,
) -> Result<Image, IntegratorError> {
    check_inputs(setup, params, config)?;
    let camera = setup.camera;
    let (width, height) = (camera.width(), camera.height());
    let mut pixels = vec![[0.0f32; 3]; width * height];
    let mut cloud = vec![false; width * height];
    let mut transmittance = vec![1.0f32; width * height];
    // Square tiles rather than rows: the rays of a tile stay close together all the way through
    // the cloud, so their sun-depth lookups hit the same part of the lattice while it is in cache.
    let tiles_x = width.div_ceil(RENDER_TILE);
    let tiles_y = height.div_ceil(RENDER_TILE);
    let rendered: Vec<Vec<RenderedPixel>> = (0..tiles_x * tiles_y)
        .into_par_iter()
        .map(|tile| {
            let (x0, y0) = (
                (tile % tiles_x) * RENDER_TILE,
                (tile / tiles_x) * RENDER_TILE,
            );
            let mut out = Vec::with_capacity(RENDER_TILE * RENDER_TILE);
            for y in y0..(y0 + RENDER_TILE).min(height) {
                for x in x0..(x0 + RENDER_TILE).min(width) {
                    let direction = camera.ray_direction(x, y);
                    let sky = setup.sky.radiance(x, y, direction);
                    let terms = ray_terms(
                        setup.medium,
                        setup.sun_depth,
                        camera.position(),
                        direction,
                        params.extinction,
                        config,
                    );
                    let pixel = y * width + x;
                    if terms.view_depth > CLOUD_DEPTH_THRESHOLD {
                        let value = [0, 1, 2].map(|c| {
                            terms.radiance(
                                params,
                                c,
                                setup.sun_color[c],
                                sky[c],
                                setup.air_distance,
                            ) as f32
                        });
                        out.push((pixel, value, true, terms.transmittance as f32));
                    } else {
                        out.push((pixel, sky.map(|v| v as f32), false, 1.0));
                    }
                }
            }
            out
        })
        .collect();
    for (pixel, value, is_cloud, through) in rendered.into_iter().flatten() {
        pixels[pixel] = value;
        cloud[pixel] = is_cloud;
        transmittance[pixel] = through;
    }
    Ok(Image {
        width,
        height,
        pixels,
        cloud,
        transmittance,
    })
}
