//! The renderer: every sub-pixel ray integrated through the cloud and the air.

use glam::DVec3;
use rayon::prelude::*;

use crate::camera::CameraFrame;
use crate::quadrature::GaussLegendre;
use crate::volume::{CellCubic, WalkDirection};
use crate::{
    ReferenceConfig, ReferenceError, ReferenceParams, ReferenceScene, ReferenceSky, ReferenceVolume,
};

/// The most pixels an image may have (8.4 million).
pub const MAX_PIXELS: usize = 1 << 23;

/// The most rays (pixels times sub-pixel rays) a render may trace (268 million).
pub const MAX_RAYS: usize = 1 << 28;

/// The integrals of the cloud model along one view ray, from its origin to where it leaves the
/// grid's box (kappa applied, the light and the sky not).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayIntegrals {
    /// `integral rho e^(-kappa tau(t)) e^(-kappa tau_s(x(t))) dt`, the sum that the albedo and
    /// the sun colour multiply.
    pub sun: f64,
    /// `integral rho e^(-kappa tau(t)) dt`, the sum that the ambient term and the sun colour
    /// multiply.
    pub ambient: f64,
    /// tau(T), the ray's density depth through the whole box (kappa-free).
    pub depth: f64,
}

impl RayIntegrals {
    /// The radiance `I` of eq. 1 and 4 for one channel, given that channel's sun colour and
    /// sky radiance.
    pub fn radiance(
        &self,
        params: &ReferenceParams,
        channel: usize,
        sun_color: f64,
        sky: f64,
        air_distance: f64,
    ) -> f64 {
        let transmittance = (-params.extinction * self.depth).exp();
        let cloud = sun_color * (params.albedo * self.sun + params.ambient * self.ambient)
            + sky * transmittance;
        let air = (-params.air_extinction[channel] * air_distance).exp();
        cloud * air + (1.0 - air) * sky
    }
}

/// A rendered image, row major (`y * width + x`, `y = 0` at the top).
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Linear RGB radiance I, the mean over the pixel's sub-pixel rays.
    pub radiance: Vec<[f64; 3]>,
    /// Fraction of the pixel's sub-pixel rays that meet the cloud (tau(T) > 0).
    pub coverage: Vec<f32>,
    /// Mean over the sub-pixel rays of the cloud's opacity `1 - e^(-kappa tau(T))`.
    pub opacity: Vec<f64>,
    /// Mean over the sub-pixel rays of the density depth tau(T).
    pub mean_depth: Vec<f64>,
}

impl ReferenceImage {
    /// The exact cloud mask: `true` where at least one sub-pixel ray meets the cloud (tau(T) > 0;
    /// cloudfit's estimator counts a ray only above a depth of 1e-6, so a silhouette pixel whose
    /// rays barely graze the cloud may be in this mask and not in its).
    pub fn cloud_mask(&self) -> Vec<bool> {
        self.coverage.iter().map(|&c| c > 0.0).collect()
    }

    /// `true` where every sub-pixel ray meets the cloud: pixels away from its silhouette.
    pub fn interior_mask(&self) -> Vec<bool> {
        self.coverage.iter().map(|&c| c >= 1.0).collect()
    }
}

/// A scene made ready to trace: its inputs checked, its lattice built, its quadrature computed.
#[derive(Clone, Debug)]
pub struct ReferenceRenderer {
    volume: ReferenceVolume,
    camera: CameraFrame,
    width: usize,
    height: usize,
    sun_walk: WalkDirection,
    sun_color: [f64; 3],
    sky: ReferenceSky,
    air_distance: f64,
    params: ReferenceParams,
    subpixels: usize,
    rule: GaussLegendre,
    max_piece_voxels: f64,
}

/// One sub-pixel ray's contribution to its pixel.
#[derive(Clone, Copy, Debug, Default)]
struct PixelSum {
    radiance: [f64; 3],
    covered: usize,
    opacity: f64,
    depth: f64,
}

impl ReferenceRenderer {
    /// Checks `scene`, `params` and `config`, and prepares the render.
    ///
    /// # Errors
    /// The errors of [`ReferenceScene::validate`], [`ReferenceParams::validate`],
    /// [`ReferenceConfig::validate`] and [`ReferenceVolume::new`]; [`ReferenceError::TooLarge`]
    /// for more than [`MAX_PIXELS`] pixels or [`MAX_RAYS`] rays.
    pub fn new(
        scene: &ReferenceScene<'_>,
        params: &ReferenceParams,
        config: &ReferenceConfig,
    ) -> Result<Self, ReferenceError> {
        scene.validate()?;
        params.validate()?;
        config.validate()?;
        let (width, height) = (scene.camera.width, scene.camera.height);
        let pixels = width.checked_mul(height);
        let rays = pixels.and_then(|p| p.checked_mul(config.subpixels * config.subpixels));
        if !matches!((pixels, rays), (Some(p), Some(r)) if p <= MAX_PIXELS && r <= MAX_RAYS) {
            return Err(ReferenceError::TooLarge {
                width,
                height,
                subpixels: config.subpixels,
                max_pixels: MAX_PIXELS,
                max_rays: MAX_RAYS,
            });
        }
        let volume = ReferenceVolume::new(scene.grid)?;
        let sun_walk = WalkDirection::new(&volume, scene.sun_direction.normalize());
        Ok(Self {
            camera: scene.camera.frame()?,
            width,
            height,
            sun_walk,
            volume,
            sun_color: scene.sun_color,
            sky: scene.sky.clone(),
            air_distance: scene.air_distance,
            params: *params,
            subpixels: config.subpixels,
            rule: GaussLegendre::new(config.gauss_order),
            max_piece_voxels: config.max_piece_voxels,
        })
    }

    /// The density lattice the renderer reads.
    pub fn volume(&self) -> &ReferenceVolume {
        &self.volume
    }

    /// The integrals along the ray from world point `origin` in the unit world direction
    /// `direction` (see [`RayIntegrals`]).
    ///
    /// Method: a cell walk along the ray; in each cell the density is a cubic in the ray
    /// parameter, so tau is its exact integral; the cell's stretch is cut into pieces of at most
    /// `max_piece_voxels` and each piece integrated with the Gauss-Legendre rule, walking afresh
    /// from every node with density toward the sun for tau_s. Cells whose eight corners are all
    /// zero add exactly nothing and are passed over.
    pub fn trace(&self, origin: DVec3, direction: DVec3) -> RayIntegrals {
        let volume = &self.volume;
        let view = WalkDirection::new(volume, direction);
        let start = volume.lattice_from_world(origin);
        let mut integrals = RayIntegrals {
            sun: 0.0,
            ambient: 0.0,
            depth: 0.0,
        };
        let Some((t_enter, t_exit)) = volume.clip(start, &view) else {
            return integrals;
        };
        let extinction = self.params.extinction;
        let rule = &self.rule;
        volume.walk(start, &view, t_enter, t_exit, |piece| {
            let corners = volume.corners(piece.base);
            if corners.iter().all(|&c| c == 0.0) {
                return;
            }
            let local = start - piece.corner + piece.t_start * view.slope;
            let cubic = CellCubic::new(&corners, local, view.slope);
            let length = piece.t_end - piece.t_start;
            let pieces = (length * view.voxels_per_unit / self.max_piece_voxels)
                .ceil()
                .max(1.0);
            let piece_length = length / pieces;
            for piece_idx in 0..pieces as usize {
                let s_start = piece_idx as f64 * piece_length;
                for (&node, &weight) in rule.nodes.iter().zip(&rule.weights) {
                    let s = s_start + node * piece_length;
                    let density = cubic.value(s);
                    if density <= 0.0 {
                        continue;
                    }
                    let attenuation = (-extinction * (integrals.depth + cubic.integral(s))).exp();
                    let at = start + (piece.t_start + s) * view.slope;
                    let sun_depth = volume.depth_between(
                        at,
                        &self.sun_walk,
                        0.0,
                        volume.exit(at, &self.sun_walk),
                    );
                    let mass = weight * piece_length * density * attenuation;
                    integrals.ambient += mass;
                    integrals.sun += mass * (-extinction * sun_depth).exp();
                }
            }
            integrals.depth += cubic.integral(length);
        });
        integrals
    }

    /// The sums of pixel `(x, y)`'s sub-pixel rays.
    fn pixel(&self, x: usize, y: usize) -> PixelSum {
        let mut sum = PixelSum::default();
        let n = self.subpixels;
        for sub_y in 0..n {
            for sub_x in 0..n {
                let px = x as f64 + (sub_x as f64 + 0.5) / n as f64;
                let py = y as f64 + (sub_y as f64 + 0.5) / n as f64;
                let direction = self.camera.direction(px, py);
                let sky = self.sky.radiance(direction);
                let integrals = self.trace(self.camera.position, direction);
                for (c, value) in sum.radiance.iter_mut().enumerate() {
                    *value += integrals.radiance(
                        &self.params,
                        c,
                        self.sun_color[c],
                        sky[c],
                        self.air_distance,
                    );
                }
                sum.covered += usize::from(integrals.depth > 0.0);
                sum.opacity += -(-self.params.extinction * integrals.depth).exp_m1();
                sum.depth += integrals.depth;
            }
        }
        sum
    }

    /// Renders the image, rows in parallel, calling `progress(rows_done, rows_total)` on the
    /// calling thread after each band of rows.
    pub fn render(&self, progress: &mut dyn FnMut(usize, usize)) -> ReferenceImage {
        let (width, height) = (self.width, self.height);
        let mut sums = vec![PixelSum::default(); width * height];
        // Bands of a few rows a thread: enough to balance the threads, few enough to report.
        let band_rows = 4 * rayon::current_num_threads().max(1);
        for (band_idx, band) in sums.chunks_mut(band_rows * width).enumerate() {
            band.par_chunks_mut(width)
                .enumerate()
                .for_each(|(row_in_band, row)| {
                    let y = band_idx * band_rows + row_in_band;
                    for (x, sum) in row.iter_mut().enumerate() {
                        *sum = self.pixel(x, y);
                    }
                });
            progress(((band_idx + 1) * band_rows).min(height), height);
        }
        let rays = (self.subpixels * self.subpixels) as f64;
        ReferenceImage {
            width,
            height,
            radiance: sums.iter().map(|s| s.radiance.map(|v| v / rays)).collect(),
            coverage: sums
                .iter()
                .map(|s| (s.covered as f64 / rays) as f32)
                .collect(),
            opacity: sums.iter().map(|s| s.opacity / rays).collect(),
            mean_depth: sums.iter().map(|s| s.depth / rays).collect(),
        }
    }
}

/// Renders `scene` with `params` at the accuracy of `config` (see [`ReferenceRenderer`]).
///
/// # Errors
/// As [`ReferenceRenderer::new`].
pub fn render(
    scene: &ReferenceScene<'_>,
    params: &ReferenceParams,
    config: &ReferenceConfig,
) -> Result<ReferenceImage, ReferenceError> {
    render_with_progress(scene, params, config, &mut |_, _| {})
}

/// [`render`], calling `progress(rows_done, rows_total)` on the calling thread as rows finish.
///
/// # Errors
/// As [`ReferenceRenderer::new`].
pub fn render_with_progress(
    scene: &ReferenceScene<'_>,
    params: &ReferenceParams,
    config: &ReferenceConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ReferenceImage, ReferenceError> {
    Ok(ReferenceRenderer::new(scene, params, config)?.render(progress))
}
