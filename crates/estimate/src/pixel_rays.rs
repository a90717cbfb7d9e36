//! The rays of the compared pixels: each pixel as a camera records it, the mean over its area of
//! `k x k` sub-pixel rays (a box filter), or, where the cloud's detail is coarser than a pixel,
//! its centre ray alone.
//!
//! A photo's pixel integrates the light over its area; a render through pixel centres samples
//! it. Where a pixel spans several voxels the two differ pixel by pixel (1 % RMS on a far
//! cumulus), and a fit that compares them reads the difference as noise in its regressors,
//! which biases it (regression dilution: the albedo came out 5.7 % low). The eq. 1 terms are
//! linear in what is integrated, so a pixel's terms are the mean of its rays' terms: the search
//! evaluates rays and averages them, and nothing else changes.

use cloudfit_integrator::{CloudTerms, Evaluator, EvaluatorConfig, TermPanel};
use cloudfit_lightpath::{Camera, ViewSamples};
use cloudfit_volume::DensityGrid;

/// The view samples of the pixels a search compares: `rays_per_pixel` consecutive rays a
/// pixel (its sub-pixel rays, row by row), whose terms are averaged into the pixel's.
#[derive(Clone, Debug)]
pub struct PixelSamples {
    /// The rays' samples, pixel after pixel (a ray that misses the cloud holds none).
    pub rays: ViewSamples,
    /// Row-major indices of the compared pixels at the working size.
    pub pixels: Vec<u32>,
    /// Rays a pixel: 1 (the centre ray) or `k * k`.
    pub rays_per_pixel: usize,
    /// Width of the image the pixels lie in.
    pub width: usize,
}

impl PixelSamples {
    /// One ray a pixel, through its centre: the samples' own pixels.
    pub fn centre_rays(samples: ViewSamples) -> Self {
        Self {
            pixels: samples.cloud_pixels().to_vec(),
            width: samples.width(),
            rays: samples,
            rays_per_pixel: 1,
        }
    }

    /// Number of compared pixels.
    pub fn len(&self) -> usize {
        self.pixels.len()
    }

    /// Whether no pixel is compared.
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// Each pixel's mean density depth tau(T) over its rays.
    pub fn view_depths(&self) -> Vec<f64> {
        let rays = self.rays_per_pixel.max(1);
        self.rays
            .view_depths()
            .chunks(rays)
            .map(|d| d.iter().sum::<f64>() / rays as f64)
            .collect()
    }

    /// The indices of the rays of `pixels` (indices into [`PixelSamples::pixels`]), pixel
    /// after pixel.
    pub fn ray_indices(&self, pixels: &[u32]) -> Vec<u32> {
        let rays = self.rays_per_pixel.max(1) as u32;
        pixels
            .iter()
            .flat_map(|&p| (p * rays)..(p + 1) * rays)
            .collect()
    }

    /// The index of the middle ray of each of `pixels` (indices into [`PixelSamples::pixels`]):
    /// the one through the pixel's centre for an odd number a side.
    pub fn middle_ray_indices(&self, pixels: &[u32]) -> Vec<u32> {
        let rays = self.rays_per_pixel.max(1);
        let k = (rays as f64).sqrt().round() as usize;
        let middle = ((k / 2) * k + k / 2).min(rays - 1) as u32;
        pixels.iter().map(|&p| p * rays as u32 + middle).collect()
    }

    /// The pixels one of whose rays meets the cloud, with their rays: the pixels a fit of
    /// the cloud's own light compares.
    pub fn seeing_the_cloud(self) -> Self {
        let rays = self.rays_per_pixel.max(1);
        let depths = self.rays.view_depths();
        let kept: Vec<u32> = (0..self.pixels.len() as u32)
            .filter(|&p| {
                depths[p as usize * rays..(p as usize + 1) * rays]
                    .iter()
                    .any(|&d| d > 0.0)
            })
            .collect();
        if kept.len() == self.pixels.len() {
            return self;
        }
        let ray_pixels: Vec<u32> = self
            .ray_indices(&kept)
            .iter()
            .map(|&r| self.rays.cloud_pixels()[r as usize])
            .collect();
        Self {
            rays: self.rays.of_pixels(&ray_pixels),
            pixels: kept.iter().map(|&p| self.pixels[p as usize]).collect(),
            ..self
        }
    }

    /// Stored view samples.
    pub fn sample_count(&self) -> usize {
        self.rays.sample_count()
    }
}

/// Terms of consecutive groups of `rays` rays averaged into one per group.
pub(crate) fn averaged(fine: CloudTerms, rays: usize) -> CloudTerms {
    if rays <= 1 {
        return fine;
    }
    let mean = |values: &[f32]| -> Vec<f32> {
        values
            .chunks(rays)
            .map(|group| (group.iter().map(|&v| f64::from(v)).sum::<f64>() / rays as f64) as f32)
            .collect()
    };
    CloudTerms {
        extinction: fine.extinction,
        sun: mean(&fine.sun),
        ambient: mean(&fine.ambient),
        transmittance: mean(&fine.transmittance),
    }
}

/// The terms of compared pixels: an [`Evaluator`] over their rays, its terms averaged per
/// pixel.
#[derive(Clone, Debug)]
pub(crate) struct PixelEvaluator<'a> {
    inner: Evaluator<'a>,
    rays: usize,
}

impl<'a> PixelEvaluator<'a> {
    /// Over every pixel of `samples`.
    pub(crate) fn new(samples: &'a PixelSamples, config: EvaluatorConfig) -> Self {
        Self {
            inner: Evaluator::new(&samples.rays, config),
            rays: samples.rays_per_pixel,
        }
    }

    /// Over the pixels `subset` (indices into [`PixelSamples::pixels`]), in that order.
    pub(crate) fn with_subset(
        samples: &'a PixelSamples,
        subset: &[u32],
        config: EvaluatorConfig,
    ) -> Self {
        Self {
            inner: Evaluator::with_subset(&samples.rays, samples.ray_indices(subset), config),
            rays: samples.rays_per_pixel,
        }
    }

    /// One ray a pixel: `inner`'s own terms.
    pub(crate) fn centre(inner: Evaluator<'a>) -> Self {
        Self { inner, rays: 1 }
    }

    /// Over rays already gathered pixel after pixel, `rays` a pixel (merged samples).
    pub(crate) fn of_rays(
        rays: &'a ViewSamples,
        rays_per_pixel: usize,
        config: EvaluatorConfig,
    ) -> Self {
        Self {
            inner: Evaluator::new(rays, config),
            rays: rays_per_pixel,
        }
    }

    /// The pixels' terms at `extinction`.
    pub(crate) fn terms(&self, extinction: f64) -> CloudTerms {
        averaged(self.inner.terms(extinction), self.rays)
    }

    /// The rays' sun term at `nodes` equally spaced extinctions of `[lo, hi]`.
    pub(crate) fn panel(&self, lo: f64, hi: f64, nodes: usize) -> TermPanel {
        self.inner.panel(lo, hi, nodes)
    }

    /// The pixels' terms at `extinction`, the sun term read from `panel`.
    pub(crate) fn terms_from_panel(&self, panel: &TermPanel, extinction: f64) -> CloudTerms {
        averaged(self.inner.terms_from_panel(panel, extinction), self.rays)
    }
}

/// How many sub-pixel rays a side a pixel needs: as many as the voxels one pixel spans at the
/// cloud, doubled (two rays a voxel resolve the trilinear density's detail), up to
/// [`MAX_SUPERSAMPLING`]; at least `MIN_SUPERSAMPLING` (3) when `pixel_by_pixel` (the photo's
/// pixels are compared with the render's one by one, and the cloud's silhouette crosses pixels
/// however coarse its detail), at least 1 when only the distributions are compared.
pub fn supersampling(
    camera: &Camera,
    grid: &DensityGrid,
    fov_y_deg: f64,
    pixel_by_pixel: bool,
) -> usize {
    let Some(bounds) = grid.nonempty_bounds() else {
        return 1;
    };
    let distance = (0.5 * (bounds.min + bounds.max) - camera.position()).length();
    let pixel = distance * 2.0 * (0.5 * fov_y_deg.to_radians()).tan() / camera.height() as f64;
    let voxels_per_pixel = pixel / grid.voxel_size().min_element().max(1e-300);
    let least = if pixel_by_pixel { MIN_SUPERSAMPLING } else { 1 };
    ((2.0 * voxels_per_pixel).ceil() as usize).clamp(least, MAX_SUPERSAMPLING)
}

/// The fewest sub-pixel rays a side [`supersampling`] asks for when pixels are compared one by
/// one: where the silhouette crosses a pixel, 2 x 2 rays misjudge its covered share, which the
/// fit reads as regressor noise (docs/PERFORMANCE.md, "Sub-pixel rays").
pub const MIN_SUPERSAMPLING: usize = 3;

/// The most sub-pixel rays a side [`supersampling`] asks for.
pub const MAX_SUPERSAMPLING: usize = 4;

/// The sub-pixel rays of `pixels` (row-major at `width`), `k x k` each, as row-major indices
/// into the image `k` times as large on each side, pixel after pixel, row by row within it.
pub fn sub_pixels(pixels: &[u32], width: usize, k: usize) -> Vec<u32> {
    let fine_width = width * k;
    pixels
        .iter()
        .flat_map(|&p| {
            let (x, y) = (p as usize % width, p as usize / width);
            (0..k * k).map(move |s| ((k * y + s / k) * fine_width + k * x + s % k) as u32)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sub_pixels_are_the_blocks_of_the_finer_image() {
        // Pixel (1, 0) of a 3-wide image: (2..4, 0..2) of the 6-wide one.
        assert_eq!(sub_pixels(&[1], 3, 2), vec![2, 3, 8, 9]);
        assert_eq!(sub_pixels(&[4], 3, 1), vec![4]);
    }

    #[test]
    fn terms_are_averaged_per_pixel() {
        let fine = CloudTerms {
            extinction: 0.5,
            sun: vec![1.0, 3.0, 0.0, 0.0],
            ambient: vec![2.0, 2.0, 0.0, 4.0],
            transmittance: vec![0.0, 0.5, 1.0, 1.0],
        };
        let coarse = averaged(fine, 2);
        assert_eq!(coarse.sun, vec![2.0, 0.0]);
        assert_eq!(coarse.ambient, vec![2.0, 2.0]);
        assert_eq!(coarse.transmittance, vec![0.25, 1.0]);
    }
}
