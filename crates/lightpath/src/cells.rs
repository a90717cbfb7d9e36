//! The cells of the lattice of voxel centres: a line's walk through them, and the trilinear
//! polynomial inside one, with the derivatives the sun-depth lattice integrates.

use cloudfit_volume::DensityGrid;
use glam::DVec3;

/// A direction in the coordinates of the centre lattice (voxel centres at integers), with what a
/// walk divides by, computed once for the many lines that share a direction (a sun's, say).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LineSlope {
    /// The direction divided by the voxel size: the change of the centre-lattice coordinates
    /// per unit of length.
    pub(crate) slope: DVec3,
    /// `1 / slope` per axis, 0 where that is not finite (the line never leaves its cell there).
    pub(crate) inverse: [f64; 3],
    /// The voxel size it was made for.
    voxel_size: DVec3,
}

impl LineSlope {
    pub(crate) fn new(grid: &DensityGrid, direction: DVec3) -> Self {
        let slope = direction / grid.voxel_size();
        let inverse = [0, 1, 2].map(|axis| {
            let d = slope[axis];
            if d != 0.0 && (1.0 / d).is_finite() {
                1.0 / d
            } else {
                0.0
            }
        });
        Self {
            slope,
            inverse,
            voxel_size: grid.voxel_size(),
        }
    }

    /// Whether it was made for a grid of `grid`'s voxel size.
    pub(crate) fn fits(&self, grid: &DensityGrid) -> bool {
        self.voxel_size == grid.voxel_size()
    }
}

/// The centre-lattice coordinates of world point `world`: voxel `(i, j, k)`'s centre is the
/// integer point `(i, j, k)`, cell `(i, j, k)` spans `[i, i + 1]` on each axis, and the grid's
/// box is `[-0.5, n - 0.5]`.
#[inline]
pub(crate) fn lattice_point(grid: &DensityGrid, world: DVec3) -> DVec3 {
    grid.grid_from_world(world) - DVec3::splat(0.5)
}

/// The part `[s_min, s_max]` of `[0, length]` where `start + s * slope` (centre-lattice
/// coordinates) lies in the grid's box `[-0.5, n - 0.5]^3`; `None` when it misses the box.
pub(crate) fn clip_to_box(
    dims: [usize; 3],
    start: DVec3,
    slope: DVec3,
    length: f64,
) -> Option<(f64, f64)> {
    let (mut s_min, mut s_max) = (0.0f64, length);
    for axis in 0..3 {
        let (c, d) = (start[axis], slope[axis]);
        let (lo, hi) = (-0.5, dims[axis] as f64 - 0.5);
        if d == 0.0 {
            if !(lo..=hi).contains(&c) {
                return None;
            }
            continue;
        }
        let (a, b) = ((lo - c) / d, (hi - c) / d);
        s_min = s_min.max(a.min(b));
        s_max = s_max.min(a.max(b));
    }
    if s_min.is_nan() || s_max.is_nan() || s_max <= s_min {
        return None;
    }
    Some((s_min, s_max))
}

/// How far inside the box (in voxels) both ends of a line must lie for [`line_range`] to skip
/// clipping it: enough that rounding cannot put a clip point inside `[0, length]`.
pub(crate) const CLEAR_OF_FACE: f64 = 1e-6;

/// The stretch `[s_min, s_max]` of `[0, length]` of the line `start + s * slope` inside the
/// grid's box, without the clip where both ends lie clear of the faces.
#[inline]
pub(crate) fn line_range(
    dims: [usize; 3],
    start: DVec3,
    slope: DVec3,
    length: f64,
) -> Option<(f64, f64)> {
    let end = start + slope * length;
    let inside = (0..3).all(|axis| {
        let (lo, hi) = (
            -0.5 + CLEAR_OF_FACE,
            dims[axis] as f64 - 0.5 - CLEAR_OF_FACE,
        );
        start[axis].min(end[axis]) >= lo && start[axis].max(end[axis]) <= hi
    });
    if inside {
        Some((0.0, length))
    } else {
        clip_to_box(dims, start, slope, length)
    }
}

/// One cell on a walk: the cell, the stretch `[s_start, s_end]` of the line inside it (possibly
/// of zero length where the line crosses an edge), and the axis whose plane the line crossed to
/// enter it (`None` for the walk's first cell).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CellStretch {
    pub(crate) cell: [isize; 3],
    pub(crate) s_start: f64,
    pub(crate) s_end: f64,
    pub(crate) entered: Option<usize>,
}

/// The cells of the centre lattice that the line `start + s * slope` passes for `s` in
/// `[s_min, s_max]` (a stretch inside the grid's box), in order: a 3D DDA.
#[derive(Clone, Debug)]
pub(crate) struct CellWalk {
    start: DVec3,
    inverse: [f64; 3],
    cell: [isize; 3],
    next: [f64; 3],
    s: f64,
    s_max: f64,
    entered: Option<usize>,
    done: bool,
}

impl CellWalk {
    /// The walk of `start + s * line.slope` from `s_min` to `s_max`, both within the box.
    #[inline]
    pub(crate) fn new(
        dims: [usize; 3],
        start: DVec3,
        line: &LineSlope,
        s_min: f64,
        s_max: f64,
    ) -> Self {
        let entry = start + line.slope * s_min;
        let mut cell = [0isize; 3];
        let mut next = [f64::INFINITY; 3];
        for axis in 0..3 {
            let c = entry[axis].clamp(-0.5, dims[axis] as f64 - 0.5);
            cell[axis] = c.floor() as isize;
            if line.inverse[axis] != 0.0 {
                let boundary = if line.slope[axis] > 0.0 {
                    cell[axis] as f64 + 1.0
                } else {
                    cell[axis] as f64
                };
                next[axis] = (boundary - start[axis]) * line.inverse[axis];
            }
        }
        Self {
            start,
            inverse: line.inverse,
            cell,
            next,
            s: s_min,
            s_max,
            entered: None,
            done: s_max.is_nan() || s_min.is_nan() || s_max < s_min,
        }
    }
}

impl Iterator for CellWalk {
    type Item = CellStretch;

    #[inline]
    fn next(&mut self) -> Option<CellStretch> {
        if self.done {
            return None;
        }
        let next = self.next;
        let axis = if next[0] <= next[1] && next[0] <= next[2] {
            0
        } else if next[1] <= next[2] {
            1
        } else {
            2
        };
        // `end` is never NaN: `min` drops a NaN operand and s_max is a number.
        let end = next[axis].min(self.s_max).max(self.s);
        let stretch = CellStretch {
            cell: self.cell,
            s_start: self.s,
            s_end: end,
            entered: self.entered,
        };
        if end >= self.s_max {
            self.done = true;
        } else {
            self.s = end;
            self.entered = Some(axis);
            if self.inverse[axis] > 0.0 {
                self.cell[axis] += 1;
                self.next[axis] =
                    (self.cell[axis] as f64 + 1.0 - self.start[axis]) * self.inverse[axis];
            } else {
                self.cell[axis] -= 1;
                self.next[axis] = (self.cell[axis] as f64 - self.start[axis]) * self.inverse[axis];
            }
        }
        Some(stretch)
    }
}

/// Gauss-Legendre nodes of order 2 on `[0, 1]`: exact for cubics.
pub(crate) const GAUSS2: [f64; 2] = [
    0.5 - 0.5 / 1.732_050_807_568_877_2,
    0.5 + 0.5 / 1.732_050_807_568_877_2,
];

/// The trilinear density of one cell as a polynomial in the cell's local coordinates `(x, y,
/// z)` in `[0, 1]^3`: `c + kx x + ky y + kz z + kxy xy + kxz xz + kyz yz + kxyz xyz`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CellPolynomial {
    pub(crate) c: f64,
    pub(crate) kx: f64,
    pub(crate) ky: f64,
    pub(crate) kz: f64,
    pub(crate) kxy: f64,
    pub(crate) kxz: f64,
    pub(crate) kyz: f64,
    pub(crate) kxyz: f64,
}

impl CellPolynomial {
    /// The polynomial of the cell with the eight corner values `corners` (indexed as
    /// [`DensityGrid::cell_corners`]: corner `(di, dj, dk)` at `di * 4 + dj * 2 + dk`).
    #[inline]
    pub(crate) fn new(corners: &[f32; 8]) -> Self {
        let [c000, c001, c010, c011, c100, c101, c110, c111] = corners.map(f64::from);
        Self {
            c: c000,
            kx: c100 - c000,
            ky: c010 - c000,
            kz: c001 - c000,
            kxy: c110 - c100 - c010 + c000,
            kxz: c101 - c100 - c001 + c000,
            kyz: c011 - c010 - c001 + c000,
            kxyz: c111 - c110 - c101 - c011 + c100 + c010 + c001 - c000,
        }
    }

    /// The density at local coordinates `f`.
    #[inline]
    pub(crate) fn value(&self, f: DVec3) -> f64 {
        self.c
            + self.kx * f.x
            + (self.ky + self.kxy * f.x) * f.y
            + (self.kz + self.kxz * f.x + (self.kyz + self.kxyz * f.x) * f.y) * f.z
    }

    /// The gradient (in lattice units) at local coordinates `f`.
    #[inline]
    pub(crate) fn gradient(&self, f: DVec3) -> DVec3 {
        DVec3::new(
            self.kx + self.kxy * f.y + self.kxz * f.z + self.kxyz * f.y * f.z,
            self.ky + self.kxy * f.x + self.kyz * f.z + self.kxyz * f.x * f.z,
            self.kz + self.kxz * f.x + self.kyz * f.y + self.kxyz * f.x * f.y,
        )
    }

    /// The mixed second derivatives `(d2/dydz, d2/dxdz, d2/dxdy)` at local coordinates `f` (the
    /// trilinear's pure second derivatives are 0).
    #[inline]
    pub(crate) fn mixed(&self, f: DVec3) -> DVec3 {
        DVec3::new(
            self.kyz + self.kxyz * f.x,
            self.kxz + self.kxyz * f.y,
            self.kxy + self.kxyz * f.z,
        )
    }

    /// The density along `f + u * d` (local coordinates) as the coefficients of a cubic in `u`.
    #[inline]
    pub(crate) fn along(&self, f: DVec3, d: DVec3) -> [f64; 4] {
        let c1 = self.kx * d.x
            + self.ky * d.y
            + self.kz * d.z
            + self.kxy * (f.x * d.y + f.y * d.x)
            + self.kxz * (f.x * d.z + f.z * d.x)
            + self.kyz * (f.y * d.z + f.z * d.y)
            + self.kxyz * (d.x * f.y * f.z + f.x * d.y * f.z + f.x * f.y * d.z);
        let c2 = self.kxy * d.x * d.y
            + self.kxz * d.x * d.z
            + self.kyz * d.y * d.z
            + self.kxyz * (f.x * d.y * d.z + d.x * f.y * d.z + d.x * d.y * f.z);
        let c3 = self.kxyz * d.x * d.y * d.z;
        [self.value(f), c1, c2, c3]
    }

    /// The gradient along `f + u * d` as the coefficients `[g0, g1, g2]` of `g0 + u g1 + u^2
    /// g2`.
    #[inline]
    pub(crate) fn gradient_along(&self, f: DVec3, d: DVec3) -> [DVec3; 3] {
        let k = self.kxyz;
        [
            self.gradient(f),
            DVec3::new(
                self.kxy * d.y + self.kxz * d.z + k * (f.y * d.z + f.z * d.y),
                self.kxy * d.x + self.kyz * d.z + k * (f.x * d.z + f.z * d.x),
                self.kxz * d.x + self.kyz * d.y + k * (f.x * d.y + f.y * d.x),
            ),
            DVec3::new(k * d.y * d.z, k * d.x * d.z, k * d.x * d.y),
        ]
    }
}

/// The exact density depth `integral rho ds` of the trilinear density along `start + s * slope`
/// (centre-lattice coordinates) for `s` in `[s_min, s_max]` (inside the box), cell by cell, each
/// cell's piece by two-point Gauss-Legendre (exact for the cubic it is).
#[inline]
pub(crate) fn walk_depth(
    grid: &DensityGrid,
    start: DVec3,
    line: &LineSlope,
    s_min: f64,
    s_max: f64,
) -> f64 {
    let mut depth = 0.0f64;
    for stretch in CellWalk::new(grid.dims(), start, line, s_min, s_max) {
        let piece = stretch.s_end - stretch.s_start;
        if piece <= 0.0 {
            continue;
        }
        let corners = grid.cell_corners(stretch.cell);
        if corners == [0.0; 8] {
            continue;
        }
        let cell = CellPolynomial::new(&corners);
        let base = DVec3::new(
            stretch.cell[0] as f64,
            stretch.cell[1] as f64,
            stretch.cell[2] as f64,
        );
        let mut sum = 0.0;
        for node in GAUSS2 {
            let at = stretch.s_start + node * piece;
            let f = (start + line.slope * at - base).clamp(DVec3::ZERO, DVec3::ONE);
            sum += cell.value(f);
        }
        depth += 0.5 * piece * sum;
    }
    depth
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4096))]
        /// What the walk's shortcut relies on: where both ends of a line lie inside the box by
        /// at least CLEAR_OF_FACE, clipping gives exactly [0, length].
        #[test]
        fn a_line_clear_of_the_faces_clips_to_itself(
            from in (-0.499_999f64..6.499_999, -0.499_999f64..2.499_999, -0.499_999f64..10.499_999),
            to in (-0.499_999f64..6.499_999, -0.499_999f64..2.499_999, -0.499_999f64..10.499_999),
            tiny in any::<bool>(),
            length in 1e-9f64..3.0,
        ) {
            // Both ends inside the box [-0.5, n - 0.5] of a 7 x 3 x 11 grid, some within 1e-6.
            let dims = [7, 3, 11];
            let start = DVec3::new(from.0, from.1, from.2);
            let mut to = DVec3::new(to.0, to.1, to.2);
            if tiny {
                to = start + (to - start) * 1e-9;
            }
            let slope = (to - start) / length;
            let end = start + slope * length;
            let clear = (0..3).all(|axis| {
                let (lo, hi) = (-0.5 + CLEAR_OF_FACE, dims[axis] as f64 - 0.5 - CLEAR_OF_FACE);
                start[axis].min(end[axis]) >= lo && start[axis].max(end[axis]) <= hi
            });
            prop_assume!(clear);
            prop_assert_eq!(clip_to_box(dims, start, slope, length), Some((0.0, length)));
        }
    }

    #[test]
    fn the_polynomial_is_the_grids_trilinear() {
        let corners = [0.3f32, 0.9, 0.1, 0.7, 0.5, 0.2, 0.8, 0.6];
        let cell = CellPolynomial::new(&corners);
        let wide = corners.map(f64::from);
        for f in [
            DVec3::new(0.2, 0.7, 0.4),
            DVec3::new(0.9, 0.1, 0.6),
            DVec3::ZERO,
            DVec3::ONE,
        ] {
            let expected = cloudfit_volume::trilinear(&wide, f);
            assert!((cell.value(f) - expected).abs() < 1e-12);
            // Gradient and mixed derivatives by central differences.
            let e = 1e-5;
            for axis in 0..3 {
                let step = DVec3::AXES[axis] * e;
                let fd = (cell.value(f + step) - cell.value(f - step)) / (2.0 * e);
                assert!((cell.gradient(f)[axis] - fd).abs() < 1e-8);
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let gu = |g: DVec3| cell.gradient(g)[u];
                let fd = (gu(f + DVec3::AXES[v] * e) - gu(f - DVec3::AXES[v] * e)) / (2.0 * e);
                assert!((cell.mixed(f)[axis] - fd).abs() < 1e-8);
            }
        }
    }
}
