//! The density field on its lattice of voxel centres, its own trilinear evaluation and cell walk.

use cloudfit_volume::DensityGrid;
use glam::DVec3;

use crate::ReferenceError;
use crate::error::finite_vector;

/// The density field of a [`DensityGrid`] as the reference renderer reads it: the voxel values
/// copied onto the lattice of voxel centres with a ring of zero centres around it, so that every
/// cell of the walk has its eight corners in memory and none needs a bounds test. The values
/// stay f32 as stored (half the memory and cache of f64); all arithmetic on them is f64.
///
/// Lattice coordinates: `L = (p - origin) / voxel_size - 0.5`, in which voxel `(i, j, k)`'s centre
/// is the integer point `(i, j, k)`, the grid's box is `[-0.5, n - 0.5]` on each axis, and the
/// cell `(a, b, c)` (corners `a..=a+1`, `b..=b+1`, `c..=c+1`) holds the trilinear piece of the
/// density. Cells `-1..=n-1` on each axis cover the box; corner `-1` and corner `n` are the zero
/// ring.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceVolume {
    dims: [usize; 3],
    origin: DVec3,
    voxel_size: DVec3,
    /// Centre values with the zero ring, `(nx + 2) x (ny + 2) x (nz + 2)`, x slowest.
    padded: Vec<f32>,
    /// Offsets in `padded` of one step along x, y and z.
    strides: [usize; 3],
    /// Offsets in `padded` of a cell's eight corners from its lowest, corner `(di, dj, dk)` at
    /// `di * 4 + dj * 2 + dk`.
    corner_offsets: [usize; 8],
}

/// A direction in lattice coordinates with what the cell walk needs of it: `L(t) = start + t *
/// slope` for the world arclength `t` along a unit world direction.
#[derive(Clone, Copy, Debug)]
pub(crate) struct WalkDirection {
    /// Lattice units per world unit along the ray: `direction / voxel_size`.
    pub(crate) slope: DVec3,
    /// `1 / slope` per axis (infinite where the slope is 0).
    inverse: DVec3,
    /// Cell step per axis: +1, -1, or 0 where the ray never crosses that axis's planes.
    step: [i64; 3],
    /// Lattice units per world unit along the ray (`|slope|`), to measure pieces in voxels.
    pub(crate) voxels_per_unit: f64,
}

impl WalkDirection {
    /// The walk direction of the unit world direction `direction` in `volume`'s lattice.
    pub(crate) fn new(volume: &ReferenceVolume, direction: DVec3) -> Self {
        let slope = direction / volume.voxel_size;
        let step = [0, 1, 2].map(|axis| {
            if slope[axis] > 0.0 {
                1
            } else if slope[axis] < 0.0 {
                -1
            } else {
                0
            }
        });
        Self {
            slope,
            inverse: DVec3::ONE / slope,
            step,
            voxels_per_unit: slope.length(),
        }
    }
}

/// One cell on a walk: where its corners are, its lattice position, and the stretch of the ray
/// inside it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CellPiece {
    /// Index of the cell's lowest corner in the padded values.
    pub(crate) base: usize,
    /// The cell's lowest corner in lattice coordinates.
    pub(crate) corner: DVec3,
    /// Ray parameter where the ray enters the cell.
    pub(crate) t_start: f64,
    /// Ray parameter where it leaves the cell (or the walk ends).
    pub(crate) t_end: f64,
}

impl ReferenceVolume {
    /// The lattice of `grid`: its centres copied with the zero ring added.
    ///
    /// # Errors
    /// [`ReferenceError::Value`] for a non-finite origin, or a voxel size that is not finite and
    /// positive on every axis.
    pub fn new(grid: &DensityGrid) -> Result<Self, ReferenceError> {
        let origin = grid.origin();
        let voxel_size = grid.voxel_size();
        finite_vector("grid.origin", origin)?;
        if !(voxel_size.is_finite() && voxel_size.min_element() > 0.0) {
            return Err(ReferenceError::Value {
                field: "grid.voxel_size",
                value: voxel_size.to_string(),
                requirement: "finite and > 0 on every axis",
            });
        }
        let dims = grid.dims();
        let [nx, ny, nz] = dims;
        let [px, py, pz] = dims.map(|n| n + 2);
        let mut padded = vec![0.0f32; px * py * pz];
        let data = grid.data();
        for i in 0..nx {
            for j in 0..ny {
                let source = &data[(i * ny + j) * nz..][..nz];
                padded[((i + 1) * py + j + 1) * pz + 1..][..nz].copy_from_slice(source);
            }
        }
        let strides = [py * pz, pz, 1];
        let corner_offsets = std::array::from_fn(|corner| {
            (corner >> 2) * strides[0] + ((corner >> 1) & 1) * strides[1] + (corner & 1)
        });
        Ok(Self {
            dims,
            origin,
            voxel_size,
            padded,
            strides,
            corner_offsets,
        })
    }

    /// Voxel counts `[nx, ny, nz]` of the grid.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Edge lengths of one voxel, per axis.
    pub fn voxel_size(&self) -> DVec3 {
        self.voxel_size
    }

    /// The lattice coordinate of world point `world` (see the type's docs).
    #[inline]
    pub fn lattice_from_world(&self, world: DVec3) -> DVec3 {
        (world - self.origin) / self.voxel_size - 0.5
    }

    /// The density rho at world point `world`: the trilinear interpolation of the eight nearest
    /// centres (the zero ring outside the grid), and 0 outside the grid's box (its faces count
    /// as inside).
    pub fn density(&self, world: DVec3) -> f64 {
        let lattice = self.lattice_from_world(world);
        let upper = self.upper();
        if !(lattice.cmpge(DVec3::splat(-0.5)).all() && lattice.cmple(upper).all()) {
            return 0.0;
        }
        let corner = lattice.floor().max(DVec3::splat(-1.0)).min(upper - 0.5);
        let corners = self.corners(self.base_of(corner));
        trilinear(&corners, lattice - corner)
    }

    /// The density depth `integral rho dl` along the ray from world point `origin` in world
    /// direction `direction` (normalised here) up to where it leaves the grid's box: the
    /// kappa-free optical depth, tau_s when `direction` points toward the sun. Each cell's piece
    /// is integrated exactly (the density is a cubic in the ray parameter within a cell, and
    /// two-point Gauss-Legendre is exact for cubics). 0 for a zero or non-finite direction.
    pub fn depth_to_exit(&self, origin: DVec3, direction: DVec3) -> f64 {
        let direction = direction.normalize_or_zero();
        if direction == DVec3::ZERO || !origin.is_finite() {
            return 0.0;
        }
        let walk = WalkDirection::new(self, direction);
        let start = self.lattice_from_world(origin);
        match self.clip(start, &walk) {
            Some((t_enter, t_exit)) => self.depth_between(start, &walk, t_enter, t_exit),
            None => 0.0,
        }
    }

    /// The density depth along `start + t * walk.slope` (lattice coordinates) for `t` from
    /// `t_start` to `t_end`, which must lie within the box: the sum over the cells of their
    /// pieces, each by two-point Gauss-Legendre (exact for the cubic), empty cells skipped.
    #[inline]
    pub(crate) fn depth_between(
        &self,
        start: DVec3,
        walk: &WalkDirection,
        t_start: f64,
        t_end: f64,
    ) -> f64 {
        // Gauss-Legendre nodes of order 2 on [0, 1].
        const LOW: f64 = 0.5 - 0.5 / 1.732_050_807_568_877_2;
        const HIGH: f64 = 0.5 + 0.5 / 1.732_050_807_568_877_2;
        let mut depth = 0.0;
        self.walk(start, walk, t_start, t_end, |piece| {
            let corners = self.corners(piece.base);
            if corners.iter().all(|&c| c == 0.0) {
                return;
            }
            let length = piece.t_end - piece.t_start;
            let local = start - piece.corner;
            let low = local + (piece.t_start + LOW * length) * walk.slope;
            let high = local + (piece.t_start + HIGH * length) * walk.slope;
            depth += 0.5 * length * (trilinear(&corners, low) + trilinear(&corners, high));
        });
        depth
    }

    /// The stretch `[t_enter, t_exit]`, `t >= 0`, of the ray `start + t * walk.slope` (lattice
    /// coordinates) inside the grid's box, or `None` where it misses the box or only touches it.
    pub(crate) fn clip(&self, start: DVec3, walk: &WalkDirection) -> Option<(f64, f64)> {
        let upper = self.upper();
        let (mut t_enter, mut t_exit) = (0.0f64, f64::INFINITY);
        for axis in 0..3 {
            if walk.step[axis] == 0 {
                if start[axis] < -0.5 || start[axis] > upper[axis] {
                    return None;
                }
                continue;
            }
            let to_low = (-0.5 - start[axis]) * walk.inverse[axis];
            let to_high = (upper[axis] - start[axis]) * walk.inverse[axis];
            t_enter = t_enter.max(to_low.min(to_high));
            t_exit = t_exit.min(to_low.max(to_high));
        }
        (t_exit > t_enter).then_some((t_enter, t_exit))
    }

    /// The ray parameter at which `start + t * walk.slope`, a point inside the box, leaves it.
    #[inline]
    pub(crate) fn exit(&self, start: DVec3, walk: &WalkDirection) -> f64 {
        let upper = self.upper();
        let mut t_exit = f64::INFINITY;
        for axis in 0..3 {
            let face = match walk.step[axis] {
                1 => upper[axis],
                -1 => -0.5,
                _ => continue,
            };
            t_exit = t_exit.min((face - start[axis]) * walk.inverse[axis]);
        }
        t_exit.max(0.0)
    }

    /// Calls `visit` with every cell that the ray `start + t * walk.slope` passes for `t` from
    /// `t_start` to `t_end` (both within the box), in order, with the stretch inside it: a 3D
    /// DDA over the lattice of centres. Stretches of zero length are left out.
    #[inline]
    pub(crate) fn walk(
        &self,
        start: DVec3,
        walk: &WalkDirection,
        t_start: f64,
        t_end: f64,
        mut visit: impl FnMut(CellPiece),
    ) {
        let upper_cell = self.upper() - 0.5;
        let entry = start + t_start * walk.slope;
        // The cell holding the entry point; rounding may put it a hair outside, so clamp.
        let mut corner = entry.floor().max(DVec3::splat(-1.0)).min(upper_cell);
        let mut base = self.base_of(corner);
        // Ray parameter at which the ray crosses the next plane of centres on each axis.
        let mut next_crossing = [0, 1, 2].map(|axis| match walk.step[axis] {
            1 => (corner[axis] + 1.0 - start[axis]) * walk.inverse[axis],
            -1 => (corner[axis] - start[axis]) * walk.inverse[axis],
            _ => f64::INFINITY,
        });
        let mut t = t_start;
        loop {
            let axis = if next_crossing[0] <= next_crossing[1] {
                if next_crossing[0] <= next_crossing[2] {
                    0
                } else {
                    2
                }
            } else if next_crossing[1] <= next_crossing[2] {
                1
            } else {
                2
            };
            let t_next = next_crossing[axis].min(t_end);
            if t_next > t {
                visit(CellPiece {
                    base,
                    corner,
                    t_start: t,
                    t_end: t_next,
                });
                t = t_next;
            }
            if next_crossing[axis] >= t_end {
                return;
            }
            // Step into the neighbouring cell; stop where the walk would leave the lattice
            // (rounding at the box's faces).
            let step = walk.step[axis];
            corner[axis] += step as f64;
            if corner[axis] < -1.0 || corner[axis] > upper_cell[axis] {
                return;
            }
            if step > 0 {
                base += self.strides[axis];
                next_crossing[axis] = (corner[axis] + 1.0 - start[axis]) * walk.inverse[axis];
            } else {
                base -= self.strides[axis];
                next_crossing[axis] = (corner[axis] - start[axis]) * walk.inverse[axis];
            }
        }
    }

    /// The eight corner values of the cell whose lowest corner's padded index is `base`, corner
    /// `(di, dj, dk)` at `di * 4 + dj * 2 + dk`.
    #[inline]
    pub(crate) fn corners(&self, base: usize) -> [f64; 8] {
        let cell = &self.padded[base..=base + self.corner_offsets[7]];
        self.corner_offsets.map(|offset| f64::from(cell[offset]))
    }

    /// Upper face of the box on each axis, in lattice coordinates (`n - 0.5`).
    #[inline]
    fn upper(&self) -> DVec3 {
        DVec3::new(
            self.dims[0] as f64,
            self.dims[1] as f64,
            self.dims[2] as f64,
        ) - 0.5
    }

    /// Padded index of the lattice point `corner` (integer coordinates from -1 to n).
    #[inline]
    fn base_of(&self, corner: DVec3) -> usize {
        let [i, j, k] = [0, 1, 2].map(|axis| (corner[axis] + 1.0) as usize);
        i * self.strides[0] + j * self.strides[1] + k
    }
}

/// The trilinear interpolation of a cell's `corners` (ordered as [`ReferenceVolume::corners`])
/// at local coordinates `local` in `[0, 1]^3`.
#[inline]
pub(crate) fn trilinear(corners: &[f64; 8], local: DVec3) -> f64 {
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let x00 = lerp(corners[0], corners[4], local.x);
    let x01 = lerp(corners[1], corners[5], local.x);
    let x10 = lerp(corners[2], corners[6], local.x);
    let x11 = lerp(corners[3], corners[7], local.x);
    lerp(lerp(x00, x10, local.y), lerp(x01, x11, local.y), local.z)
}

/// The density along a ray within one cell as a cubic in the ray parameter `s` from a point:
/// `rho(s) = c0 + c1 s + c2 s^2 + c3 s^3`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CellCubic {
    coefficients: [f64; 4],
}

impl CellCubic {
    /// The cubic of the cell with `corners` along `local + s * slope` (local coordinates).
    #[inline]
    pub(crate) fn new(corners: &[f64; 8], local: DVec3, slope: DVec3) -> Self {
        let [c000, c001, c010, c011, c100, c101, c110, c111] = *corners;
        // The trilinear as a polynomial in the local coordinates (x, y, z).
        let kx = c100 - c000;
        let ky = c010 - c000;
        let kz = c001 - c000;
        let kxy = c110 - c100 - c010 + c000;
        let kxz = c101 - c100 - c001 + c000;
        let kyz = c011 - c010 - c001 + c000;
        let kxyz = c111 - c110 - c101 - c011 + c100 + c010 + c001 - c000;
        let (p, d) = (local, slope);
        let c1 = kx * d.x
            + ky * d.y
            + kz * d.z
            + kxy * (p.x * d.y + p.y * d.x)
            + kxz * (p.x * d.z + p.z * d.x)
            + kyz * (p.y * d.z + p.z * d.y)
            + kxyz * (d.x * p.y * p.z + p.x * d.y * p.z + p.x * p.y * d.z);
        let c2 = kxy * d.x * d.y
            + kxz * d.x * d.z
            + kyz * d.y * d.z
            + kxyz * (p.x * d.y * d.z + d.x * p.y * d.z + d.x * d.y * p.z);
        let c3 = kxyz * d.x * d.y * d.z;
        Self {
            coefficients: [trilinear(corners, local), c1, c2, c3],
        }
    }

    /// rho(s).
    #[inline]
    pub(crate) fn value(&self, s: f64) -> f64 {
        let [c0, c1, c2, c3] = self.coefficients;
        c0 + s * (c1 + s * (c2 + s * c3))
    }

    /// `integral_0^s rho`, exactly.
    #[inline]
    pub(crate) fn integral(&self, s: f64) -> f64 {
        let [c0, c1, c2, c3] = self.coefficients;
        s * (c0 + s * (0.5 * c1 + s * (c2 / 3.0 + s * 0.25 * c3)))
    }
}
