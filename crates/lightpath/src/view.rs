//! Each pixel's view samples: the parameter-free part of the view ray's integral.

use rayon::prelude::*;

use cloudfit_volume::DensityGrid;
use glam::DVec3;

use crate::{Camera, LightpathError, Medium, SunDepth};

/// A ray meets the cloud when its density depth exceeds this (docs/CONVENTIONS.md section 3); such pixels are
/// the render's cloud pixels.
pub const CLOUD_DEPTH_THRESHOLD: f64 = 1e-6;

/// How the view rays are sampled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewConfig {
    /// Mean spacing of the samples along a view ray, in units of the smallest voxel edge: each
    /// ray's stretch inside a cell of the lattice of voxel centres is cut into pieces of at most
    /// three times this, each integrated with three Gauss-Legendre nodes ([`crate::GAUSS3`]).
    pub step: f64,
}

impl ViewConfig {
    /// The longest piece, in world units, for a grid whose smallest voxel edge is `voxel`.
    pub fn max_piece(&self, voxel: f64) -> f64 {
        3.0 * self.step.max(1e-3) * voxel
    }
}

impl Default for ViewConfig {
    fn default() -> Self {
        Self { step: 0.5 }
    }
}

/// For one camera and one sun, every cloud pixel's samples along its view ray, front to back:
/// the nodes of a quadrature of the single-scattering integral, each with its quadrature mass
/// (the Gauss weight times the piece's length times the density there, kappa-free) and the
/// density depth of the light's path through it, toward the sun plus toward the camera
/// (`tau_s + tau`). For any extinction the sun term `integral rho e^(-kappa tau) e^(-kappa
/// tau_s) dt` is then `sum mass e^(-kappa path_depth)`. Nodes of zero density are not stored.
///
/// A ray's masses sum to its density depth tau(T), exactly: the density is a cubic inside each
/// cell, and the rule integrates cubics exactly. Storage is contiguous: the samples of cloud
/// pixel `c` are `offsets[c]..offsets[c + 1]`.
#[derive(Clone, Debug, Default)]
pub struct ViewSamples {
    width: usize,
    height: usize,
    cloud_pixels: Vec<u32>,
    view_depth: Vec<f64>,
    offsets: Vec<u32>,
    mass: Vec<f32>,
    path_depth: Vec<f32>,
}

/// One view sample: a node of the view ray's quadrature.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewSample {
    /// Quadrature mass: the node's weight times the density there (its share of tau).
    pub mass: f32,
    /// Density depth of the light's path through the node: toward the sun plus toward the camera.
    pub path_depth: f32,
}

impl ViewSamples {
    /// Marches every pixel's ray of `camera` through `medium` cell by cell, recording the
    /// samples of the pixels whose ray meets the cloud.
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
        let max_piece = config.max_piece(grid.voxel_size().min_element());
        let (width, height) = (camera.width(), camera.height());
        let march_pixel = |x: usize, y: usize, chunk: &mut ChunkSamples| {
            let direction = camera.ray_direction(x, y);
            let first = chunk.mass.len();
            let origin = camera.position();
            let mut cursor = sun.cursor(grid);
            let depth = march_nodes(medium, origin, direction, max_piece, |t, mass, view| {
                let sun_depth = cursor.at(origin + direction * t);
                chunk.mass.push(mass as f32);
                chunk.path_depth.push((view + sun_depth) as f32);
            });
            if depth > CLOUD_DEPTH_THRESHOLD {
                chunk.pixels.push((y * width + x) as u32);
                chunk.view_depth.push(depth);
                chunk.counts.push((chunk.mass.len() - first) as u32);
            } else {
                chunk.mass.truncate(first);
                chunk.path_depth.truncate(first);
            }
        };
        // Square tiles in parallel: the rays of a tile stay close together, so their sun-depth
        // lookups find the lattice in cache. The pixels are put back in row-major order after,
        // so the result does not depend on the tiling or the threads.
        let tiles_x = width.div_ceil(VIEW_TILE);
        let tiles_y = height.div_ceil(VIEW_TILE);
        let chunks: Vec<ChunkSamples> = (0..tiles_x * tiles_y)
            .into_par_iter()
            .map(|tile| {
                let (x0, y0) = ((tile % tiles_x) * VIEW_TILE, (tile / tiles_x) * VIEW_TILE);
                let mut chunk = ChunkSamples::default();
                for y in y0..(y0 + VIEW_TILE).min(height) {
                    for x in x0..(x0 + VIEW_TILE).min(width) {
                        march_pixel(x, y, &mut chunk);
                    }
                }
                chunk
            })
            .collect();
        Self::from_chunks(width, height, &chunks)
    }

    /// The samples gathered by tiles, put in row-major order of their pixels.
    fn from_chunks(
        width: usize,
        height: usize,
        chunks: &[ChunkSamples],
    ) -> Result<Self, LightpathError> {
        let total: usize = chunks.iter().map(|r| r.mass.len()).sum();
        if total > u32::MAX as usize {
            return Err(LightpathError::TooLarge(format!(
                "{total} samples; raise the view step"
            )));
        }
        // (pixel, chunk, index in the chunk, first sample in the chunk), in row-major order.
        let mut order: Vec<(u32, usize, usize, usize)> = Vec::new();
        for (chunk_idx, chunk) in chunks.iter().enumerate() {
            let mut first = 0usize;
            for (idx, (&pixel, &count)) in chunk.pixels.iter().zip(&chunk.counts).enumerate() {
                order.push((pixel, chunk_idx, idx, first));
                first += count as usize;
            }
        }
        order.sort_unstable_by_key(|entry| entry.0);
        let mut samples = Self {
            width,
            height,
            ..Self::default()
        };
        samples.offsets.reserve_exact(order.len() + 1);
        samples.offsets.push(0);
        samples.mass.reserve_exact(total);
        samples.path_depth.reserve_exact(total);
        for (pixel, chunk_idx, idx, first) in order {
            let chunk = &chunks[chunk_idx];
            let range = first..first + chunk.counts[idx] as usize;
            samples.cloud_pixels.push(pixel);
            samples.view_depth.push(chunk.view_depth[idx]);
            samples.mass.extend_from_slice(&chunk.mass[range.clone()]);
            samples
                .path_depth
                .extend_from_slice(&chunk.path_depth[range]);
            samples.offsets.push(samples.mass.len() as u32);
        }
        Ok(samples)
    }

    /// The samples of the cloud pixels numbered `pixels` (indices into
    /// [`ViewSamples::cloud_pixels`], in that order; all of them when `None`), with every run of
    /// `factor` consecutive samples of a pixel merged into one: masses summed, the path depth
    /// their mass-weighted mean. Like sampling at `factor` times the step, for a fraction of the
    /// cost and no new march: what a coarse search needs before a fine one. `factor` 0 or 1
    /// copies the samples unmerged.
    ///
    /// # Panics
    /// When a number in `pixels` is not a cloud pixel's.
    pub fn merged(&self, pixels: Option<&[u32]>, factor: usize) -> ViewSamples {
        let factor = factor.max(1);
        let picked: Vec<usize> = match pixels {
            Some(p) => p.iter().map(|&i| i as usize).collect(),
            None => (0..self.cloud_pixels.len()).collect(),
        };
        let mut out = ViewSamples {
            width: self.width,
            height: self.height,
            cloud_pixels: picked.iter().map(|&i| self.cloud_pixels[i]).collect(),
            view_depth: picked.iter().map(|&i| self.view_depth[i]).collect(),
            offsets: Vec::with_capacity(picked.len() + 1),
            ..ViewSamples::default()
        };
        out.offsets.push(0);
        for &idx in &picked {
            let (mass, path_depth) = self.samples(idx);
            if factor == 1 {
                out.mass.extend_from_slice(mass);
                out.path_depth.extend_from_slice(path_depth);
            } else {
                for (run_mass, run_depth) in mass.chunks(factor).zip(path_depth.chunks(factor)) {
                    let total: f64 = run_mass.iter().map(|&m| f64::from(m)).sum();
                    let weighted: f64 = run_mass
                        .iter()
                        .zip(run_depth)
                        .map(|(&m, &d)| f64::from(m) * f64::from(d))
                        .sum();
                    out.mass.push(total as f32);
                    out.path_depth.push(if total > 0.0 {
                        (weighted / total) as f32
                    } else {
                        run_depth[0]
                    });
                }
            }
            out.offsets.push(out.mass.len() as u32);
        }
        out
    }

    /// The samples of the image pixels `pixels` (row-major indices), in that order: a cloud
    /// pixel's own samples, and none for a pixel whose ray misses the cloud (its view depth is
    /// 0, so its render is the sky behind it). A comparison over the pixels of another image
    /// (a photo's cloud mask, which need not match the render's cloud pixel for pixel) holds
    /// them all.
    ///
    /// # Panics
    /// When a pixel lies outside the image.
    pub fn of_pixels(&self, pixels: &[u32]) -> ViewSamples {
        let n = self.width * self.height;
        let mut index_of = vec![u32::MAX; n];
        for (idx, &pixel) in self.cloud_pixels.iter().enumerate() {
            index_of[pixel as usize] = idx as u32;
        }
        let mut out = ViewSamples {
            width: self.width,
            height: self.height,
            cloud_pixels: pixels.to_vec(),
            view_depth: Vec::with_capacity(pixels.len()),
            offsets: Vec::with_capacity(pixels.len() + 1),
            ..ViewSamples::default()
        };
        out.offsets.push(0);
        for &pixel in pixels {
            let idx = index_of[pixel as usize];
            if idx != u32::MAX {
                let (mass, path_depth) = self.samples(idx as usize);
                out.mass.extend_from_slice(mass);
                out.path_depth.extend_from_slice(path_depth);
                out.view_depth.push(self.view_depth[idx as usize]);
            } else {
                out.view_depth.push(0.0);
            }
            out.offsets.push(out.mass.len() as u32);
        }
        out
    }

    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row-major indices (`y * width + x`) of the pixels held: the cloud pixels, increasing,
    /// unless the samples were made for chosen pixels ([`ViewSamples::of_pixels`],
    /// [`ViewSamples::merged`], [`ViewPaths::samples`]).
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

    /// The quadrature masses and the path depths of the samples of cloud pixel number
    /// `cloud_idx` (an index into [`ViewSamples::cloud_pixels`]), front to back.
    #[inline]
    pub fn samples(&self, cloud_idx: usize) -> (&[f32], &[f32]) {
        let range = self.offsets[cloud_idx] as usize..self.offsets[cloud_idx + 1] as usize;
        (&self.mass[range.clone()], &self.path_depth[range])
    }

    /// The samples of cloud pixel number `cloud_idx`, front to back.
    pub fn pixel_samples(&self, cloud_idx: usize) -> impl Iterator<Item = ViewSample> + '_ {
        let (mass, path_depth) = self.samples(cloud_idx);
        mass.iter()
            .zip(path_depth)
            .map(|(&mass, &path_depth)| ViewSample { mass, path_depth })
    }

    /// Total number of stored samples.
    pub fn sample_count(&self) -> usize {
        self.mass.len()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        4 * (self.cloud_pixels.len() + self.offsets.len() + 2 * self.mass.len())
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

/// Calls `node(t, mass, view_depth)` for the quadrature nodes of non-zero density along
/// `origin + t * direction` (pieces of at most `max_piece`, [`crate::GAUSS3`] on each): the
/// node's ray parameter, its quadrature mass, and the exact view depth tau up to it. Returns the
/// ray's density depth tau(T), the sum of its pieces' exact masses.
#[inline]
fn march_nodes(
    medium: &Medium<'_>,
    origin: DVec3,
    direction: DVec3,
    max_piece: f64,
    mut node: impl FnMut(f64, f64, f64),
) -> f64 {
    let mut depth = 0.0f64;
    medium.march_cells(origin, direction, 0.0, f64::INFINITY, max_piece, |piece| {
        for (u, mass, to) in piece.gauss_nodes() {
            if mass > 0.0 {
                node(piece.t_start + u, mass, depth + to);
            }
        }
        depth += piece.mass();
        true
    });
    depth
}

/// Side of the square pixel tiles [`ViewSamples::new`] hands to its threads.
const VIEW_TILE: usize = 16;

/// The samples of some pixels, gathered by one thread.
#[derive(Default)]
struct ChunkSamples {
    pixels: Vec<u32>,
    view_depth: Vec<f64>,
    counts: Vec<u32>,
    mass: Vec<f32>,
    path_depth: Vec<f32>,
}

/// Which pixels of `camera` see the cloud (row major): the rays whose density depth, summed
/// over the pieces [`ViewSamples::new`] makes at `config.step`, exceeds
/// [`CLOUD_DEPTH_THRESHOLD`]. Each ray stops as soon as it does, so this costs far less than
/// [`ViewSamples::new`]; at the same step it gives the same pixels.
pub fn cloud_pixels(medium: &Medium<'_>, camera: &Camera, config: &ViewConfig) -> Vec<bool> {
    let grid = medium.grid();
    let max_piece = config.max_piece(grid.voxel_size().min_element());
    let (width, height) = (camera.width(), camera.height());
    (0..width * height)
        .into_par_iter()
        .with_min_len(width.max(1))
        .map(|p| {
            let direction = camera.ray_direction(p % width, p / width);
            let mut depth = 0.0f64;
            medium.march_cells(
                camera.position(),
                direction,
                0.0,
                f64::INFINITY,
                max_piece,
                |piece| {
                    depth += piece.mass();
                    depth <= CLOUD_DEPTH_THRESHOLD
                },
            );
            depth > CLOUD_DEPTH_THRESHOLD
        })
        .collect()
}

/// The sun-independent part of [`ViewSamples`] for chosen pixels: where each view sample lies,
/// its quadrature mass and the view depth up to it. A search over sun directions marches the
/// view rays once, keeps their paths, and only looks up the sun depth along them for each
/// direction it tries ([`ViewPaths::samples`]), which gives exactly what [`ViewSamples::new`]
/// gives for those pixels.
#[derive(Clone, Debug, Default)]
pub struct ViewPaths {
    width: usize,
    height: usize,
    origin: DVec3,
    cloud_pixels: Vec<u32>,
    directions: Vec<DVec3>,
    view_depth: Vec<f64>,
    offsets: Vec<u32>,
    t: Vec<f64>,
    node_depth: Vec<f64>,
    mass: Vec<f32>,
}

impl ViewPaths {
    /// Marches the rays of `camera` through the pixels `pixels` (row-major indices `y * width +
    /// x`; out-of-image indices are skipped) and keeps the paths of those whose ray meets the
    /// cloud, in the order given.
    ///
    /// # Errors
    /// [`LightpathError::TooLarge`] when the samples exceed 2^32.
    pub fn new(
        medium: &Medium<'_>,
        camera: &Camera,
        pixels: &[u32],
        config: &ViewConfig,
    ) -> Result<Self, LightpathError> {
        let grid = medium.grid();
        let max_piece = config.max_piece(grid.voxel_size().min_element());
        let (width, height) = (camera.width(), camera.height());
        type Path = (u32, DVec3, f64, Vec<(f64, f64, f32)>);
        let paths: Vec<Option<Path>> = pixels
            .par_iter()
            .map(|&pixel| {
                let index = pixel as usize;
                if index >= width * height {
                    return None;
                }
                let direction = camera.ray_direction(index % width, index / width);
                let mut nodes = Vec::new();
                let depth = march_nodes(
                    medium,
                    camera.position(),
                    direction,
                    max_piece,
                    |t, mass, view| nodes.push((t, view, mass as f32)),
                );
                (depth > CLOUD_DEPTH_THRESHOLD).then_some((pixel, direction, depth, nodes))
            })
            .collect();
        let total: usize = paths.iter().flatten().map(|p| p.3.len()).sum();
        if total > u32::MAX as usize {
            return Err(LightpathError::TooLarge(format!(
                "{total} samples; raise the view step"
            )));
        }
        let mut out = Self {
            width,
            height,
            origin: camera.position(),
            ..Self::default()
        };
        out.offsets.push(0);
        for (pixel, direction, depth, nodes) in paths.into_iter().flatten() {
            out.cloud_pixels.push(pixel);
            out.directions.push(direction);
            out.view_depth.push(depth);
            for (t, view, mass) in nodes {
                out.t.push(t);
                out.node_depth.push(view);
                out.mass.push(mass);
            }
            out.offsets.push(out.mass.len() as u32);
        }
        Ok(out)
    }

    /// Row-major indices of the kept pixels (those whose ray meets the cloud), in the order given.
    pub fn cloud_pixels(&self) -> &[u32] {
        &self.cloud_pixels
    }

    /// Number of stored samples.
    pub fn segment_count(&self) -> usize {
        self.mass.len()
    }

    /// The view samples of the kept pixels under `sun`: the sun depth looked up at every
    /// sample, as [`ViewSamples::new`] does. The result's cloud pixels are
    /// [`ViewPaths::cloud_pixels`], in their order.
    pub fn samples(&self, grid: &DensityGrid, sun: &SunDepth) -> ViewSamples {
        let mut path_depth = vec![0.0f32; self.mass.len()];
        let mut rest = path_depth.as_mut_slice();
        let mut per_pixel = Vec::with_capacity(self.cloud_pixels.len());
        for idx in 0..self.cloud_pixels.len() {
            let len = (self.offsets[idx + 1] - self.offsets[idx]) as usize;
            let (mine, others) = rest.split_at_mut(len);
            per_pixel.push((idx, mine));
            rest = others;
        }
        per_pixel.into_par_iter().for_each(|(idx, out)| {
            let first = self.offsets[idx] as usize;
            let direction = self.directions[idx];
            let mut cursor = sun.cursor(grid);
            for (offset, value) in out.iter_mut().enumerate() {
                let s = first + offset;
                let point = self.origin + direction * self.t[s];
                *value = (self.node_depth[s] + cursor.at(point)) as f32;
            }
        });
        ViewSamples {
            width: self.width,
            height: self.height,
            cloud_pixels: self.cloud_pixels.clone(),
            view_depth: self.view_depth.clone(),
            offsets: self.offsets.clone(),
            mass: self.mass.clone(),
            path_depth,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SunDepthConfig;
    use cloudfit_volume::Occupancy;

    /// Two overlapping soft blobs in an 20 x 12 x 16 grid, with empty space around them.
    fn blobs() -> DensityGrid {
        let dims = [20, 12, 16];
        let mut data = vec![0.0f32; dims[0] * dims[1] * dims[2]];
        for i in 0..dims[0] {
            for j in 0..dims[1] {
                for k in 0..dims[2] {
                    let p = DVec3::new(i as f64, j as f64, k as f64);
                    let a = (p - DVec3::new(7.0, 6.0, 8.0)).length() / 4.5;
                    let b = (p - DVec3::new(12.0, 5.0, 7.0)).length() / 3.5;
                    let v = (1.0 - a * a).max(0.0) + 0.6 * (1.0 - b * b).max(0.0);
                    data[(i * dims[1] + j) * dims[2] + k] = v as f32;
                }
            }
        }
        DensityGrid::new(dims, data).unwrap()
    }

    #[test]
    fn paths_give_the_samples_of_a_full_march() {
        let grid = blobs();
        let occupancy = Occupancy::new(&grid, 4);
        let medium = Medium::new(&grid, Some(&occupancy));
        let camera = Camera::new(
            DVec3::new(10.0, 6.0, -30.0),
            DVec3::new(10.0, 6.0, 8.0),
            DVec3::Y,
            30.0,
            24,
            16,
        )
        .unwrap();
        let config = ViewConfig { step: 0.25 };
        let sun = SunDepth::new(
            &medium,
            DVec3::new(0.5, 0.7, -0.3).normalize(),
            &SunDepthConfig::default(),
        )
        .unwrap();
        let full = ViewSamples::new(&medium, &camera, &sun, &config).unwrap();
        // Every third pixel, one outside the image, in reverse order.
        let mut pixels: Vec<u32> = (0..24 * 16).step_by(3).rev().collect();
        pixels.push(24 * 16 + 5);
        let paths = ViewPaths::new(&medium, &camera, &pixels, &config).unwrap();
        let samples = paths.samples(&grid, &sun);
        assert!(samples.cloud_pixel_count() > 20);
        assert_eq!(samples.cloud_pixels(), paths.cloud_pixels());
        let mut seen = 0;
        for &pixel in &pixels {
            let in_full = full.cloud_pixels().iter().position(|&p| p == pixel);
            let in_paths = samples.cloud_pixels().iter().position(|&p| p == pixel);
            assert_eq!(in_full.is_some(), in_paths.is_some(), "pixel {pixel}");
            if let (Some(a), Some(b)) = (in_full, in_paths) {
                assert_eq!(full.samples(a), samples.samples(b), "pixel {pixel}");
                assert_eq!(full.view_depths()[a], samples.view_depths()[b]);
                seen += 1;
            }
        }
        assert_eq!(seen, samples.cloud_pixel_count());
        // The early-stopping march finds the same cloud pixels.
        assert_eq!(cloud_pixels(&medium, &camera, &config), full.cloud_mask());

        // Merging: a chosen subset in its order, runs of 3 summed, the depths their weighted
        // mean.
        let chosen: Vec<u32> = (0..full.cloud_pixel_count() as u32)
            .step_by(2)
            .rev()
            .collect();
        let merged = full.merged(Some(&chosen), 3);
        assert_eq!(merged.cloud_pixel_count(), chosen.len());
        for (m, &c) in chosen.iter().enumerate() {
            let c = c as usize;
            assert_eq!(merged.cloud_pixels()[m], full.cloud_pixels()[c]);
            assert_eq!(merged.view_depths()[m], full.view_depths()[c]);
            let (mass, depth) = full.samples(c);
            let (merged_mass, merged_depth) = merged.samples(m);
            assert_eq!(merged_mass.len(), mass.len().div_ceil(3));
            for (run, chunk) in mass.chunks(3).enumerate() {
                let total: f64 = chunk.iter().map(|&m| f64::from(m)).sum();
                assert!((f64::from(merged_mass[run]) - total).abs() <= 1e-6 * total);
                let lo = depth[3 * run..3 * run + chunk.len()]
                    .iter()
                    .fold(f32::MAX, |a, &b| a.min(b));
                let hi = depth[3 * run..3 * run + chunk.len()]
                    .iter()
                    .fold(0.0f32, |a, &b| a.max(b));
                assert!(
                    merged_depth[run] >= lo * (1.0 - 1e-6)
                        && merged_depth[run] <= hi * (1.0 + 1e-6)
                );
            }
            // The masses sum to the view depth (the rule is exact for the cubic in each cell).
            let total: f64 = mass.iter().map(|&m| f64::from(m)).sum();
            assert!((total - full.view_depths()[c]).abs() <= 1e-5 * total);
        }
        let unmerged = full.merged(None, 1);
        for c in 0..full.cloud_pixel_count() {
            assert_eq!(unmerged.samples(c), full.samples(c));
        }
    }
}
