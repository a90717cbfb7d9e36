//! A coarse grid of per-block density maxima, for skipping empty space.

use glam::DVec3;

use crate::{Aabb, DensityGrid};

/// Maximum density over blocks of `block x block x block` voxels (macrocells).
///
/// Block `(a, b, c)` covers the world region of voxels `[a*B, (a+1)*B)` on x (and likewise on y and
/// z). Because trilinear interpolation reaches one voxel centre beyond a region, the maximum is
/// taken over the block grown by one voxel on every side: a block whose maximum is 0 has density
/// exactly 0 at every point of its region, so a ray can skip it without changing any integral.
#[derive(Clone, Debug)]
pub struct Occupancy {
    block: usize,
    dims: [usize; 3],
    max_density: Vec<f32>,
    origin: DVec3,
    block_size: DVec3,
    /// The grid's [`DensityGrid::nonempty_bounds`], found once here so that every march over the
    /// grid need not scan it again.
    nonempty: Option<Aabb>,
}

impl Occupancy {
    /// Builds the occupancy of `grid` with blocks of `block` voxels per axis (at least 1).
    pub fn new(grid: &DensityGrid, block: usize) -> Self {
        let block = block.max(1);
        let [nx, ny, nz] = grid.dims();
        let dims = [nx.div_ceil(block), ny.div_ceil(block), nz.div_ceil(block)];
        let mut max_density = vec![0.0f32; dims[0] * dims[1] * dims[2]];
        // Each voxel raises the blocks whose grown region holds it: its own and, where it lies on
        // a block's edge, the neighbour across that edge.
        let span = |v: usize, n_blocks: usize| {
            let lo = v.saturating_sub(1) / block;
            let hi = ((v + 1) / block).min(n_blocks - 1);
            lo..=hi
        };
        for i in 0..nx {
            for j in 0..ny {
                for k in 0..nz {
                    let value = grid.get(i, j, k);
                    if value <= 0.0 {
                        continue;
                    }
                    for a in span(i, dims[0]) {
                        for b in span(j, dims[1]) {
                            for c in span(k, dims[2]) {
                                let cell = &mut max_density[(a * dims[1] + b) * dims[2] + c];
                                *cell = cell.max(value);
                            }
                        }
                    }
                }
            }
        }
        Self {
            block,
            dims,
            max_density,
            origin: grid.origin(),
            block_size: grid.voxel_size() * block as f64,
            nonempty: grid.nonempty_bounds(),
        }
    }

    /// The [`DensityGrid::nonempty_bounds`] of the grid this occupancy was built from.
    pub fn nonempty_bounds(&self) -> Option<Aabb> {
        self.nonempty
    }

    /// Voxels per block edge.
    pub fn block(&self) -> usize {
        self.block
    }

    /// Block counts per axis.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// World position of block `(0, 0, 0)`'s minimum corner (the grid's origin).
    pub fn origin(&self) -> DVec3 {
        self.origin
    }

    /// World edge lengths of one block.
    pub fn block_size(&self) -> DVec3 {
        self.block_size
    }

    /// Upper bound of the density anywhere in block `(a, b, c)`.
    #[inline]
    pub fn max_density(&self, a: usize, b: usize, c: usize) -> f32 {
        self.max_density[(a * self.dims[1] + b) * self.dims[2] + c]
    }

    /// Fraction of blocks that are empty.
    pub fn empty_fraction(&self) -> f64 {
        let empty = self.max_density.iter().filter(|&&m| m <= 0.0).count();
        empty as f64 / self.max_density.len() as f64
    }

    /// The sub-intervals of `[t_start, t_end]` along `origin + t * direction` that cross blocks
    /// whose maximum density is positive, merged where they touch, in increasing `t`.
    ///
    /// The walk visits each block the ray crosses once (a 3D DDA), so its cost grows with the
    /// number of blocks crossed, not voxels. `push` receives each interval.
    pub fn occupied_intervals(
        &self,
        origin: DVec3,
        direction: DVec3,
        t_start: f64,
        t_end: f64,
        mut push: impl FnMut(f64, f64),
    ) {
        if t_end <= t_start {
            return;
        }
        let n = self.dims.map(|d| d as i64);
        let local = |t: f64| (origin + direction * t - self.origin) / self.block_size;
        // Start in the block that holds a point just past t_start (avoids an edge ambiguity).
        let t_mid = t_start + (t_end - t_start) * 1e-9;
        let p = local(t_mid);
        let mut cell = [0usize; 3].map(|_| 0i64);
        let mut step = [0i64; 3];
        let mut t_next = [f64::INFINITY; 3];
        let mut t_delta = [f64::INFINITY; 3];
        for axis in 0..3 {
            cell[axis] = (p[axis].floor() as i64).clamp(0, n[axis] - 1);
            let d = direction[axis] / self.block_size[axis];
            if d > 0.0 {
                step[axis] = 1;
                t_delta[axis] = 1.0 / d;
                t_next[axis] = t_start + ((cell[axis] + 1) as f64 - local(t_start)[axis]) / d;
            } else if d < 0.0 {
                step[axis] = -1;
                t_delta[axis] = -1.0 / d;
                t_next[axis] = t_start + (cell[axis] as f64 - local(t_start)[axis]) / d;
            }
        }
        let mut t = t_start;
        let mut open: Option<f64> = None;
        loop {
            let axis = if t_next[0] <= t_next[1] && t_next[0] <= t_next[2] {
                0
            } else if t_next[1] <= t_next[2] {
                1
            } else {
                2
            };
            let t_leave = t_next[axis].min(t_end);
            let occupied =
                self.max_density(cell[0] as usize, cell[1] as usize, cell[2] as usize) > 0.0;
            match (occupied, open) {
                (true, None) => open = Some(t),
                (false, Some(t0)) => {
                    push(t0, t);
                    open = None;
                }
                _ => {}
            }
            if t_leave >= t_end {
                break;
            }
            t = t_leave;
            cell[axis] += step[axis];
            if cell[axis] < 0 || cell[axis] >= n[axis] {
                break;
            }
            t_next[axis] += t_delta[axis];
        }
        if let Some(t0) = open {
            push(t0, t_end);
        }
    }
}
