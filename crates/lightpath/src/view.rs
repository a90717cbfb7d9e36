//! Each pixel's view samples: the parameter-free part of the view ray's integral.

use rayon::prelude::*;

use crate::{Camera, LightpathError, Medium, SunDepth};

/// A ray meets the cloud when its density depth exceeds this (DESIGN section 4); such pixels are
/// the render's cloud pixels.
pub const CLOUD_DEPTH_THRESHOLD: f64 = 1e-6;

/// How the view rays are sampled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewConfig {
    /// Longest segment along a view ray, in units of the smallest voxel edge.
    pub step: f64,
}

impl Default for ViewConfig {
    fn default() -> Self {
        Self { step: 0.5 }
    }
}

/// For one camera and one sun, every cloud pixel's samples along its view ray, front to back:
/// the density mass of each segment (`rho * length`, kappa-free) and the sun density depth at the
/// segment's two ends (between them it is taken as linear, so that a segment's integral is exact
/// for any extinction). Segments of zero density are not stored.
///
/// The view depth at a sample's start (tau(t), paper eq. 2) is the sum of the masses before it,
/// so it is not stored. Storage is contiguous: the samples of cloud pixel `c` are
/// `offsets[c]..offsets[c + 1]`.
#[derive(Clone, Debug, Default)]
pub struct ViewSamples {
    width: usize,
    height: usize,
    cloud_pixels: Vec<u32>,
    view_depth: Vec<f64>,
    offsets: Vec<u32>,
    mass: Vec<f32>,
    sun_start: Vec<f32>,
    sun_end: Vec<f32>,
}

/// One view sample: a segment of constant density.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewSample {
    /// Density mass `rho * length` (the segment's share of tau).
    pub mass: f32,
    /// Sun density depth at the segment's first point.
    pub sun_start: f32,
    /// Sun density depth at the segment's last point.
    pub sun_end: f32,
}

impl ViewSamples {
    /// Marches every pixel's ray of `camera` through `medium`, recording the samples of the
    /// pixels whose ray meets the cloud.
    ///
    /// # Errors
    /// [`LightpathError::TooLarge`] when the samples exceed 2^32.
    pub fn new(
        medium: &Medium<'_>,
        camera: &Camera,
        sun: &SunDepth,
        config: &ViewConfig,
    ) -> Result<Self, LightpathError> {
        let grid = medium.grid();
        let step = config.step.max(1e-3) * grid.voxel_size().min_element();
        let (width, height) = (camera.width(), camera.height());
        // Rows in parallel; each row's samples are gathered in pixel order, so the result does not
        // depend on the number of threads.
        let rows: Vec<RowSamples> = (0..height)
            .into_par_iter()
            .map(|y| {
                let mut row = RowSamples::default();
                for x in 0..width {
                    let direction = camera.ray_direction(x, y);
                    let first = row.mass.len();
                    let mut depth = 0.0f64;
                    // Consecutive segments share an end point: look its sun depth up once.
                    let mut last_end: Option<(f64, f64)> = None;
                    medium.march(
                        camera.position(),
                        direction,
                        0.0,
                        f64::INFINITY,
                        step,
                        |segment| {
                            let t_end = segment.t_start + segment.length;
                            if segment.mass <= 0.0 {
                                last_end = None;
                                return;
                            }
                            let sun_start = match last_end {
                                Some((t, depth)) if t == segment.t_start => depth,
                                _ => sun.at_refined(grid, segment.start),
                            };
                            let sun_end = sun.at_refined(grid, segment.end);
                            last_end = Some((t_end, sun_end));
                            depth += segment.mass;
                            row.mass.push(segment.mass as f32);
                            row.sun_start.push(sun_start as f32);
                            row.sun_end.push(sun_end as f32);
                        },
                    );
                    if depth > CLOUD_DEPTH_THRESHOLD {
                        row.pixels.push((y * width + x) as u32);
                        row.view_depth.push(depth);
                        row.counts.push((row.mass.len() - first) as u32);
                    } else {
                        row.mass.truncate(first);
                        row.sun_start.truncate(first);
                        row.sun_end.truncate(first);
                    }
                }
                row
            })
            .collect();
        let total: usize = rows.iter().map(|r| r.mass.len()).sum();
        if total > u32::MAX as usize {
            return Err(LightpathError::TooLarge(format!(
                "{total} samples; raise the view step"
            )));
        }
        let mut samples = Self {
            width,
            height,
            ..Self::default()
        };
        samples.offsets.push(0);
        samples.mass.reserve_exact(total);
        samples.sun_start.reserve_exact(total);
        samples.sun_end.reserve_exact(total);
        for row in rows {
            samples.cloud_pixels.extend_from_slice(&row.pixels);
            samples.view_depth.extend_from_slice(&row.view_depth);
            samples.mass.extend_from_slice(&row.mass);
            samples.sun_start.extend_from_slice(&row.sun_start);
            samples.sun_end.extend_from_slice(&row.sun_end);
            let mut offset = *samples.offsets.last().unwrap_or(&0);
            for count in row.counts {
                offset += count;
                samples.offsets.push(offset);
            }
        }
        Ok(samples)
    }

    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major indices (`y * width + x`) of the cloud pixels, increasing.
    pub fn cloud_pixels(&self) -> &[u32] {
        &self.cloud_pixels
    }

    /// Number of cloud pixels.
    pub fn cloud_pixel_count(&self) -> usize {
        self.cloud_pixels.len()
    }

    /// Total density depth tau(T) of each cloud pixel's ray.
    pub fn view_depths(&self) -> &[f64] {
        &self.view_depth
    }

    /// The density masses, sun depths at the starts and sun depths at the ends of the samples of
    /// cloud pixel number `cloud_idx` (an index into [`ViewSamples::cloud_pixels`]), front to back.
    #[inline]
    pub fn samples(&self, cloud_idx: usize) -> (&[f32], &[f32], &[f32]) {
        let range = self.offsets[cloud_idx] as usize..self.offsets[cloud_idx + 1] as usize;
        (
            &self.mass[range.clone()],
            &self.sun_start[range.clone()],
            &self.sun_end[range],
        )
    }

    /// The samples of cloud pixel number `cloud_idx`, front to back.
    pub fn pixel_samples(&self, cloud_idx: usize) -> impl Iterator<Item = ViewSample> + '_ {
        let (mass, sun_start, sun_end) = self.samples(cloud_idx);
        (0..mass.len()).map(move |i| ViewSample {
            mass: mass[i],
            sun_start: sun_start[i],
            sun_end: sun_end[i],
        })
    }

    /// Total number of stored samples.
    pub fn sample_count(&self) -> usize {
        self.mass.len()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        4 * (self.cloud_pixels.len() + self.offsets.len() + 3 * self.mass.len())
            + 8 * self.view_depth.len()
    }

    /// A cloud mask over the whole image, row major: `true` where the ray meets the cloud.
    pub fn cloud_mask(&self) -> Vec<bool> {
        let mut mask = vec![false; self.width * self.height];
        for &pixel in &self.cloud_pixels {
            mask[pixel as usize] = true;
        }
        mask
    }
}

#[derive(Default)]
struct RowSamples {
    pixels: Vec<u32>,
    view_depth: Vec<f64>,
    counts: Vec<u32>,
    mass: Vec<f32>,
    sun_start: Vec<f32>,
    sun_end: Vec<f32>,
}
