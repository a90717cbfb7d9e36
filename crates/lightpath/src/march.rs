//! Marching a ray through a density grid, skipping empty space.

use cloudfit_volume::{Aabb, DensityGrid, Occupancy};
use glam::DVec3;

/// A piece of a ray over which the density is taken as constant (its value at the midpoint).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Ray parameter (distance, for a unit direction) where the segment starts.
    pub t_start: f64,
    /// Length of the segment.
    pub length: f64,
    /// The segment's first point in world space.
    pub start: DVec3,
    /// The segment's last point in world space.
    pub end: DVec3,
    /// Density mass `rho(midpoint) * length`: the segment's share of the density depth tau.
    pub mass: f64,
}

/// The grid, its empty-space structure and the box outside which its density is 0: what every
/// march needs. Build it once per volume.
#[derive(Clone, Debug)]
pub struct Medium<'a> {
    grid: &'a DensityGrid,
    occupancy: Option<&'a Occupancy>,
    bounds: Option<Aabb>,
}

impl<'a> Medium<'a> {
    /// A medium over `grid`; `occupancy` (built from the same grid) lets marches skip empty blocks,
    /// `None` marches every step.
    pub fn new(grid: &'a DensityGrid, occupancy: Option<&'a Occupancy>) -> Self {
        Self {
            grid,
            occupancy,
            // The occupancy found the bounds once when it was built; without it, scan.
            bounds: occupancy.map_or_else(|| grid.nonempty_bounds(), Occupancy::nonempty_bounds),
        }
    }

    /// The density grid.
    pub fn grid(&self) -> &'a DensityGrid {
        self.grid
    }

    /// The world box outside which the density is exactly 0; `None` for an empty grid.
    pub fn bounds(&self) -> Option<Aabb> {
        self.bounds
    }

    /// Calls `push(t0, t1)` for the sub-intervals of `[t_min, t_max]` along `origin + t *
    /// direction` that lie in the non-empty box and cross blocks the occupancy marks occupied, in
    /// increasing `t`. Outside them the density is exactly 0.
    pub fn occupied_intervals(
        &self,
        origin: DVec3,
        direction: DVec3,
        t_min: f64,
        t_max: f64,
        mut push: impl FnMut(f64, f64),
    ) {
        let Some(bounds) = self.bounds else { return };
        let Some((t_enter, t_exit)) = bounds.clip_ray(origin, direction) else {
            return;
        };
        let (t0, t1) = (t_enter.max(t_min), t_exit.min(t_max));
        if t1 <= t0 {
            return;
        }
        match self.occupancy {
            Some(occupancy) => occupancy.occupied_intervals(origin, direction, t0, t1, push),
            None => push(t0, t1),
        }
    }

    /// Calls `visit` for the segments of `origin + t * direction` (unit `direction`) with `t` in
    /// `[t_min, t_max]`, inside the non-empty region, in increasing `t`, each at most `step` long;
    /// empty blocks are skipped (their density is exactly 0).
    ///
    /// Midpoint rule: each segment's mass is the density at its midpoint times its length, so the
    /// sum of masses converges to the density depth with the square of `step`.
    pub fn march(
        &self,
        origin: DVec3,
        direction: DVec3,
        t_min: f64,
        t_max: f64,
        step: f64,
        mut visit: impl FnMut(&Segment),
    ) {
        self.march_while(origin, direction, t_min, t_max, step, |segment| {
            visit(segment);
            true
        });
    }

    /// [`Medium::march`] that stops at the first segment for which `visit` returns `false` (for
    /// example once the ray's transmittance is negligible).
    pub fn march_while(
        &self,
        origin: DVec3,
        direction: DVec3,
        t_min: f64,
        t_max: f64,
        step: f64,
        mut visit: impl FnMut(&Segment) -> bool,
    ) {
        let mut going = true;
        self.occupied_intervals(origin, direction, t_min, t_max, |t0, t1| {
            if going {
                going = march_interval(self.grid, origin, direction, t0, t1, step, &mut visit);
            }
        });
    }
}

/// Midpoint-rule segments of `[t0, t1]`, of equal length at most `step`, until `visit` returns
/// `false`; returns whether it never did.
#[inline]
pub(crate) fn march_interval(
    grid: &DensityGrid,
    origin: DVec3,
    direction: DVec3,
    t0: f64,
    t1: f64,
    step: f64,
    visit: &mut impl FnMut(&Segment) -> bool,
) -> bool {
    let n_steps = ((t1 - t0) / step).ceil().max(1.0);
    let length = (t1 - t0) / n_steps;
    for step_idx in 0..n_steps as usize {
        let t_start = t0 + length * step_idx as f64;
        let start = origin + direction * t_start;
        let end = origin + direction * (t_start + length);
        let density = f64::from(grid.sample(0.5 * (start + end)));
        let going = visit(&Segment {
            t_start,
            length,
            start,
            end,
            mass: density * length,
        });
        if !going {
            return false;
        }
    }
    true
}

/// The part `[s_min, s_max]` of `[0, length]` where `start + s * slope` (centre-lattice
/// coordinates) lies in the grid's box `[-0.5, n - 0.5]^3`; `None` when it misses the box.
fn clip_to_box(dims: [usize; 3], start: DVec3, slope: DVec3, length: f64) -> Option<(f64, f64)> {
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

/// How far inside the box (in voxels) both ends of a line must lie for
/// [`line_density_depth_along`] to skip clipping it: enough that rounding cannot put a clip
/// point inside `[0, length]`.
const CLEAR_OF_FACE: f64 = 1e-6;

/// The exact density depth `integral_0^length rho(origin + s * direction) ds` of the trilinear
/// density along a straight line (unit `direction`).
///
/// The line is clipped to the grid's box (outside it the density is 0), then walked cell by cell
/// of the lattice of voxel centres. Inside one such cell the trilinear density is one cubic
/// polynomial of `s`; two-point Gauss-Legendre is exact for cubics, so integrating each piece
/// with it, both nodes evaluated from the cell's eight corners, is exact up to rounding.
pub fn line_density_depth(grid: &DensityGrid, origin: DVec3, direction: DVec3, length: f64) -> f64 {
    line_density_depth_along(grid, origin, &LineSlope::new(grid, direction), length)
}

/// A direction in the coordinates of [`line_density_depth`]'s walk, with what the walk divides
/// by, computed once for the many lines that share a direction (a sun's, say).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LineSlope {
    /// The direction divided by the voxel size: the change of the centre-lattice coordinates
    /// per unit of length.
    slope: DVec3,
    /// `1 / slope` per axis, 0 where that is not finite (the line never leaves its cell there).
    inverse: [f64; 3],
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

/// [`line_density_depth`] for a precomputed [`LineSlope`] (the same bits).
pub(crate) fn line_density_depth_along(
    grid: &DensityGrid,
    origin: DVec3,
    line: &LineSlope,
    length: f64,
) -> f64 {
    if length.is_nan() || length <= 0.0 {
        return 0.0;
    }
    let dims = grid.dims();
    // Coordinates in which the voxel centres sit at integers: cell (i, j, k) spans [i, i + 1]
    // on each axis, and the grid's box is [-0.5, n - 0.5].
    let start = grid.grid_from_world(origin) - DVec3::splat(0.5);
    let slope = line.slope;
    // A line whose both ends lie inside the box, clear of its faces, needs no clipping: the
    // clip would give exactly [0, length].
    let end = start + slope * length;
    let inside = (0..3).all(|axis| {
        let (lo, hi) = (
            -0.5 + CLEAR_OF_FACE,
            dims[axis] as f64 - 0.5 - CLEAR_OF_FACE,
        );
        start[axis].min(end[axis]) >= lo && start[axis].max(end[axis]) <= hi
    });
    let (s_min, s_max) = if inside {
        (0.0, length)
    } else {
        match clip_to_box(dims, start, slope, length) {
            Some(range) => range,
            None => return 0.0,
        }
    };
    let entry = start + slope * s_min;
    let mut cell = [0isize; 3];
    let mut next = [f64::INFINITY; 3];
    let inverse = line.inverse;
    for axis in 0..3 {
        let c = entry[axis].clamp(-0.5, dims[axis] as f64 - 0.5);
        cell[axis] = c.floor() as isize;
        let d = slope[axis];
        if inverse[axis] != 0.0 {
            let boundary = if d > 0.0 {
                cell[axis] as f64 + 1.0
            } else {
                cell[axis] as f64
            };
            next[axis] = (boundary - start[axis]) * inverse[axis];
        }
    }
    let node = 0.5 / 3f64.sqrt();
    let mut s = s_min;
    let mut depth = 0.0f64;
    loop {
        let axis = if next[0] <= next[1] && next[0] <= next[2] {
            0
        } else if next[1] <= next[2] {
            1
        } else {
            2
        };
        let end = next[axis].min(s_max);
        if end > s {
            let corners = grid.cell_corners(cell).map(f64::from);
            let base = DVec3::new(cell[0] as f64, cell[1] as f64, cell[2] as f64);
            let (mid, piece) = (0.5 * (s + end), end - s);
            let mut sum = 0.0;
            for at in [mid - node * piece, mid + node * piece] {
                let f = (start + slope * at - base).clamp(DVec3::ZERO, DVec3::ONE);
                sum += cloudfit_volume::trilinear(&corners, f);
            }
            depth += 0.5 * piece * sum;
        }
        // `end` is never NaN: `min` drops a NaN operand and s_max is a number.
        if end >= s_max {
            break;
        }
        s = end;
        if inverse[axis] > 0.0 {
            cell[axis] += 1;
            next[axis] = (cell[axis] as f64 + 1.0 - start[axis]) * inverse[axis];
        } else {
            cell[axis] -= 1;
            next[axis] = (cell[axis] as f64 - start[axis]) * inverse[axis];
        }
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
}
