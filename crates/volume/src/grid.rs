//! The dense density grid and its trilinear sampling.

use glam::DVec3;

use crate::{Aabb, VolumeError};

/// Hard ceiling on the number of voxels any grid may hold (2^31, 8 GiB of f32).
///
/// Readers check a file's claimed dimensions against this before they allocate, so a hostile
/// header cannot make the process allocate without bound.
pub const MAX_VOXELS: usize = 1 << 31;

/// A dense grid of non-negative, finite densities (the paper's rho) with its place in the world.
///
/// Voxel `(i, j, k)` is stored at `data[(i * ny + j) * nz + k]` (x slowest, z fastest: the C order
/// of a `(nx, ny, nz)` NumPy array). The grid covers the world box `[origin, origin + voxel_size *
/// dims]`; voxel `(i, j, k)` has its centre at `origin + voxel_size * (i + 0.5, j + 0.5, k + 0.5)`.
#[derive(Clone, Debug, PartialEq)]
pub struct DensityGrid {
    dims: [usize; 3],
    origin: DVec3,
    voxel_size: DVec3,
    data: Vec<f32>,
}

impl DensityGrid {
    /// A grid from its dimensions and values (C order, see the type's docs), at the origin with
    /// voxel size 1.
    ///
    /// # Errors
    /// [`VolumeError::Shape`] when `data.len()` is not `nx * ny * nz` or a dimension is zero or the
    /// product exceeds [`MAX_VOXELS`]; [`VolumeError::BadDensity`] for a negative, NaN or infinite
    /// value.
    pub fn new(dims: [usize; 3], data: Vec<f32>) -> Result<Self, VolumeError> {
        let expected = checked_voxel_count(dims)?;
        if data.len() != expected {
            return Err(VolumeError::Shape(format!(
                "{} values for a {}x{}x{} grid, which needs {expected}",
                data.len(),
                dims[0],
                dims[1],
                dims[2]
            )));
        }
        // Chunk by chunk without an early exit inside a chunk, so that the check vectorises;
        // only a failing chunk is searched for its first bad value.
        let good = |v: &f32| v.is_finite() & (*v >= 0.0);
        let first_bad = data
            .chunks(4096)
            .enumerate()
            .find(|(_, chunk)| !chunk.iter().fold(true, |ok, v| ok & good(v)))
            .and_then(|(chunk_idx, chunk)| {
                let offset = chunk.iter().position(|v| !good(v))?;
                Some((chunk_idx * 4096 + offset, &chunk[offset]))
            });
        if let Some((index, &value)) = first_bad {
            let nz = dims[2];
            let ny = dims[1];
            return Err(VolumeError::BadDensity {
                voxel: [index / (ny * nz), (index / nz) % ny, index % nz],
                value,
            });
        }
        Ok(Self {
            dims,
            origin: DVec3::ZERO,
            voxel_size: DVec3::ONE,
            data,
        })
    }

    /// A grid whose voxel `(i, j, k)` holds `density(i, j, k)`.
    ///
    /// # Errors
    /// As [`DensityGrid::new`].
    pub fn from_fn(
        dims: [usize; 3],
        mut density: impl FnMut(usize, usize, usize) -> f32,
    ) -> Result<Self, VolumeError> {
        let count = checked_voxel_count(dims)?;
        let mut data = Vec::with_capacity(count);
        for i in 0..dims[0] {
            for j in 0..dims[1] {
                for k in 0..dims[2] {
                    data.push(density(i, j, k));
                }
            }
        }
        Self::new(dims, data)
    }

    /// The same grid placed with its minimum corner at `origin` and voxels of `voxel_size`.
    ///
    /// # Errors
    /// [`VolumeError::Transform`] when a component is not finite or a voxel size is not positive.
    pub fn with_transform(mut self, origin: DVec3, voxel_size: DVec3) -> Result<Self, VolumeError> {
        if !origin.is_finite() {
            return Err(VolumeError::Transform(format!(
                "origin {origin} is not finite"
            )));
        }
        if !(voxel_size.is_finite() && voxel_size.min_element() > 0.0) {
            return Err(VolumeError::Transform(format!(
                "voxel size {voxel_size} must be finite and positive"
            )));
        }
        self.origin = origin;
        self.voxel_size = voxel_size;
        Ok(self)
    }

    /// Multiplies every density by `scale` (the scene's `density_scale`).
    ///
    /// # Errors
    /// [`VolumeError::BadDensity`] when `scale` is negative or not finite, or makes a value
    /// overflow to infinity.
    pub fn scale_densities(&mut self, scale: f32) -> Result<(), VolumeError> {
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(VolumeError::BadDensity {
                voxel: [0, 0, 0],
                value: scale,
            });
        }
        for value in &mut self.data {
            *value *= scale;
        }
        if let Some(index) = self.data.iter().position(|v| !v.is_finite()) {
            let [_, ny, nz] = self.dims;
            return Err(VolumeError::BadDensity {
                voxel: [index / (ny * nz), (index / nz) % ny, index % nz],
                value: self.data[index],
            });
        }
        Ok(())
    }

    /// Voxel counts `[nx, ny, nz]`.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// World position of the grid's minimum corner.
    pub fn origin(&self) -> DVec3 {
        self.origin
    }

    /// Edge lengths of one voxel, per axis.
    pub fn voxel_size(&self) -> DVec3 {
        self.voxel_size
    }

    /// The densities in C order (see the type's docs).
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// Consumes the grid, returning its densities in C order.
    pub fn into_data(self) -> Vec<f32> {
        self.data
    }

    /// Linear index of voxel `(i, j, k)` into [`DensityGrid::data`].
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (i * self.dims[1] + j) * self.dims[2] + k
    }

    /// Density of voxel `(i, j, k)`.
    ///
    /// # Panics
    /// When the voxel is outside the grid.
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> f32 {
        self.data[self.index(i, j, k)]
    }

    /// The world box the grid covers.
    pub fn world_bounds(&self) -> Aabb {
        Aabb::new(
            self.origin,
            self.origin + self.voxel_size * dims_f64(self.dims),
        )
    }

    /// World position of voxel `(i, j, k)`'s centre.
    pub fn voxel_centre(&self, i: usize, j: usize, k: usize) -> DVec3 {
        self.origin + self.voxel_size * (DVec3::new(i as f64, j as f64, k as f64) + 0.5)
    }

    /// The continuous voxel coordinate of a world point, in which voxel `(i, j, k)` spans
    /// `[i, i + 1] x [j, j + 1] x [k, k + 1]`.
    #[inline]
    pub fn grid_from_world(&self, world: DVec3) -> DVec3 {
        (world - self.origin) / self.voxel_size
    }

    /// The world point of a continuous voxel coordinate (inverse of
    /// [`DensityGrid::grid_from_world`]).
    #[inline]
    pub fn world_from_grid(&self, grid: DVec3) -> DVec3 {
        self.origin + grid * self.voxel_size
    }

    /// Density at a world point: the trilinear interpolation of the eight nearest voxel centres,
    /// where a centre outside the grid counts as 0; 0 outside the grid's box.
    #[inline]
    pub fn sample(&self, world: DVec3) -> f32 {
        self.sample_grid(self.grid_from_world(world))
    }

    /// Density at a continuous voxel coordinate (see [`DensityGrid::grid_from_world`]).
    #[inline]
    pub fn sample_grid(&self, grid: DVec3) -> f32 {
        let [nx, ny, nz] = self.dims;
        // Outside the box the density is 0 by convention (not the fade of the outer centres).
        if !(grid.x >= 0.0
            && grid.y >= 0.0
            && grid.z >= 0.0
            && grid.x <= nx as f64
            && grid.y <= ny as f64
            && grid.z <= nz as f64)
        {
            return 0.0;
        }
        // Centres sit at half-integers: shift so that they sit at integers.
        let c = grid - 0.5;
        let base = c.floor();
        let f = c - base;
        let corners = self
            .cell_corners([base.x as isize, base.y as isize, base.z as isize])
            .map(f64::from);
        trilinear(&corners, f) as f32
    }

    /// The densities at the eight voxel centres `(i0 + di, j0 + dj, k0 + dk)` for `di, dj, dk` in
    /// `{0, 1}`, indexed `di * 4 + dj * 2 + dk`; 0 for a centre outside the grid. Between these
    /// centres [`DensityGrid::sample_grid`] is one trilinear polynomial, which a caller that
    /// samples the same cell several times can evaluate from them directly.
    #[inline]
    pub fn cell_corners(&self, base: [isize; 3]) -> [f32; 8] {
        let [nx, ny, nz] = self.dims;
        let [i0, j0, k0] = base;
        if i0 >= 0
            && j0 >= 0
            && k0 >= 0
            && ((i0 + 1) as usize) < nx
            && ((j0 + 1) as usize) < ny
            && ((k0 + 1) as usize) < nz
        {
            let first = (i0 as usize * ny + j0 as usize) * nz + k0 as usize;
            let (sx, sy) = (ny * nz, nz);
            let cell = &self.data[first..=first + sx + sy + 1];
            return [
                cell[0],
                cell[1],
                cell[sy],
                cell[sy + 1],
                cell[sx],
                cell[sx + 1],
                cell[sx + sy],
                cell[sx + sy + 1],
            ];
        }
        let mut corners = [0.0f32; 8];
        for (idx, corner) in corners.iter_mut().enumerate() {
            let (i, j, k) = (
                i0 + (idx >> 2) as isize,
                j0 + ((idx >> 1) & 1) as isize,
                k0 + (idx & 1) as isize,
            );
            if i >= 0
                && j >= 0
                && k >= 0
                && (i as usize) < nx
                && (j as usize) < ny
                && (k as usize) < nz
            {
                *corner = self.data[(i as usize * ny + j as usize) * nz + k as usize];
            }
        }
        corners
    }

    /// The smallest voxel box holding every voxel of non-zero density, or `None` for an empty grid.
    pub fn nonempty_voxels(&self) -> Option<VoxelBox> {
        let [nx, ny, nz] = self.dims;
        let mut min = [usize::MAX; 3];
        let mut max = [0usize; 3];
        let mut any = false;
        for i in 0..nx {
            for j in 0..ny {
                let row = &self.data[(i * ny + j) * nz..(i * ny + j + 1) * nz];
                let Some(first) = row.iter().position(|&v| v > 0.0) else {
                    continue;
                };
                let last = row.iter().rposition(|&v| v > 0.0).unwrap_or(first);
                any = true;
                min = [min[0].min(i), min[1].min(j), min[2].min(first)];
                max = [max[0].max(i), max[1].max(j), max[2].max(last)];
            }
        }
        any.then_some(VoxelBox {
            min,
            max_inclusive: max,
        })
    }

    /// The world box outside which the density is exactly 0: the non-empty voxels grown by the
    /// half voxel over which trilinear interpolation fades their centres out. `None` for an empty
    /// grid.
    pub fn nonempty_bounds(&self) -> Option<Aabb> {
        let voxels = self.nonempty_voxels()?;
        let lo = DVec3::new(
            voxels.min[0] as f64,
            voxels.min[1] as f64,
            voxels.min[2] as f64,
        ) - 0.5;
        let hi = DVec3::new(
            voxels.max_inclusive[0] as f64,
            voxels.max_inclusive[1] as f64,
            voxels.max_inclusive[2] as f64,
        ) + 1.5;
        let lo = lo.max(DVec3::ZERO);
        let hi = hi.min(dims_f64(self.dims));
        Some(Aabb::new(
            self.world_from_grid(lo),
            self.world_from_grid(hi),
        ))
    }

    /// Summary statistics of the densities.
    pub fn stats(&self) -> GridStats {
        let mut min = f32::INFINITY;
        let mut max = 0.0f32;
        let mut sum = 0.0f64;
        let mut empty = 0usize;
        for &v in &self.data {
            min = min.min(v);
            max = max.max(v);
            sum += f64::from(v);
            if v == 0.0 {
                empty += 1;
            }
        }
        let n = self.data.len() as f64;
        GridStats {
            min,
            max,
            mean: sum / n,
            sum,
            empty_fraction: empty as f64 / n,
        }
    }
}

/// The trilinear polynomial of a cell's eight corner values (indexed as
/// [`DensityGrid::cell_corners`]) at the fractional position `f` in `[0, 1]^3` inside the cell:
/// x first, then y, then z, the order [`DensityGrid::sample_grid`] uses.
#[inline]
pub fn trilinear(corners: &[f64; 8], f: DVec3) -> f64 {
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let c00 = lerp(corners[0], corners[4], f.x);
    let c10 = lerp(corners[2], corners[6], f.x);
    let c01 = lerp(corners[1], corners[5], f.x);
    let c11 = lerp(corners[3], corners[7], f.x);
    let c0 = lerp(c00, c10, f.y);
    let c1 = lerp(c01, c11, f.y);
    lerp(c0, c1, f.z)
}

/// A box of voxels, both corners included.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VoxelBox {
    /// Smallest voxel index on each axis.
    pub min: [usize; 3],
    /// Largest voxel index on each axis (inclusive).
    pub max_inclusive: [usize; 3],
}

impl VoxelBox {
    /// Voxel counts along each axis.
    pub fn dims(&self) -> [usize; 3] {
        [0, 1, 2].map(|a| self.max_inclusive[a] + 1 - self.min[a])
    }
}

/// Summary of a grid's densities, as `cloudfit info` prints it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridStats {
    /// Smallest density.
    pub min: f32,
    /// Largest density.
    pub max: f32,
    /// Mean density over all voxels.
    pub mean: f64,
    /// Sum of all densities.
    pub sum: f64,
    /// Fraction of voxels whose density is exactly 0.
    pub empty_fraction: f64,
}

/// `nx * ny * nz`, refusing zero dimensions and counts over [`MAX_VOXELS`].
///
/// # Errors
/// [`VolumeError::Shape`] naming the dimensions.
pub fn checked_voxel_count(dims: [usize; 3]) -> Result<usize, VolumeError> {
    let [nx, ny, nz] = dims;
    if nx == 0 || ny == 0 || nz == 0 {
        return Err(VolumeError::Shape(format!(
            "dimensions {nx}x{ny}x{nz} have a zero axis"
        )));
    }
    nx.checked_mul(ny)
        .and_then(|n| n.checked_mul(nz))
        .filter(|&n| n <= MAX_VOXELS)
        .ok_or_else(|| {
            VolumeError::Shape(format!(
                "dimensions {nx}x{ny}x{nz} exceed the limit of {MAX_VOXELS} voxels"
            ))
        })
}

fn dims_f64(dims: [usize; 3]) -> DVec3 {
    DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64)
}
