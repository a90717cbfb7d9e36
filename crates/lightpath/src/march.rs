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
            bounds: grid.nonempty_bounds(),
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

/// The exact density depth `integral_0^length rho(origin + s * direction) ds` of the trilinear
/// density along a straight line (unit `direction`).
///
/// Between the points where the line crosses a plane of voxel centres or a face of the grid's
/// box, the trilinear density is a cubic polynomial of `s`; two-point Gauss-Legendre is exact
/// for cubics, so integrating each such piece with it is exact up to rounding.
pub fn line_density_depth(grid: &DensityGrid, origin: DVec3, direction: DVec3, length: f64) -> f64 {
    if length <= 0.0 {
        return 0.0;
    }
    // A piece of at most four voxels crosses at most 15 centre planes and 2 faces per axis,
    // which the fixed breakpoint buffer below holds; longer lines go piece by piece.
    let piece = 4.0 * grid.voxel_size().min_element();
    if length > piece {
        let n_pieces = (length / piece).ceil();
        let piece = length / n_pieces;
        return (0..n_pieces as usize)
            .map(|i| {
                line_density_depth(
                    grid,
                    origin + direction * (piece * i as f64),
                    direction,
                    piece,
                )
            })
            .sum();
    }
    let start = grid.grid_from_world(origin);
    let slope = direction / grid.voxel_size();
    let dims = grid.dims();
    // Breakpoints: crossings of centre planes (half-integers) and box faces (integers 0 and n).
    let mut breaks = [0.0f64; 64];
    let mut n_breaks = 0;
    breaks[n_breaks] = 0.0;
    n_breaks += 1;
    for axis in 0..3 {
        let (g0, d) = (start[axis], slope[axis]);
        if d == 0.0 {
            continue;
        }
        let g1 = g0 + d * length;
        let (lo, hi) = if g0 < g1 { (g0, g1) } else { (g1, g0) };
        let lo = lo.max(0.0);
        let hi = hi.min(dims[axis] as f64);
        // Half-integer centre planes and the two faces inside (lo, hi).
        let mut plane = (lo - 0.5).floor() + 0.5;
        while plane < hi && n_breaks < breaks.len() - 2 {
            if plane > lo {
                breaks[n_breaks] = (plane - g0) / d;
                n_breaks += 1;
            }
            plane += 1.0;
        }
        for face in [0.0, dims[axis] as f64] {
            let s = (face - g0) / d;
            if s > 0.0 && s < length && n_breaks < breaks.len() - 1 {
                breaks[n_breaks] = s;
                n_breaks += 1;
            }
        }
    }
    breaks[n_breaks] = length;
    n_breaks += 1;
    let breaks = &mut breaks[..n_breaks];
    breaks.sort_unstable_by(f64::total_cmp);
    let density = |s: f64| f64::from(grid.sample_grid(start + slope * s));
    // Two-point Gauss-Legendre nodes on [-1, 1]: exact for cubics, like Simpson's rule, with
    // one sample fewer, and both strictly inside the piece (a face's jump is seen from inside).
    let node = 0.5 / 3f64.sqrt();
    let mut depth = 0.0;
    for pair in breaks.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        if b - a <= 0.0 {
            continue;
        }
        let (mid, length) = (0.5 * (a + b), b - a);
        depth += 0.5 * length * (density(mid - node * length) + density(mid + node * length));
    }
    depth
}
