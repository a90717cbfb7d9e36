//! Marching a ray through a density grid, skipping empty space.

use cloudfit_volume::{Aabb, DensityGrid, Occupancy};
use glam::DVec3;

use crate::cells::{CellPolynomial, CellWalk, LineSlope, lattice_point, line_range, walk_depth};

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

/// A piece of a ray inside one cell of the lattice of voxel centres, where the trilinear density
/// is one cubic polynomial of the ray parameter: what [`Medium::march_cells`] hands out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellPiece {
    /// Ray parameter (distance, for a unit direction) where the piece starts.
    pub t_start: f64,
    /// Length of the piece.
    pub length: f64,
    /// The density along the piece: `rho(t_start + u) = c0 + c1 u + c2 u^2 + c3 u^3` for `u` in
    /// `[0, length]`.
    pub density: [f64; 4],
}

/// Three-point Gauss-Legendre on `[0, 1]`: `(node, weight)` pairs, exact for polynomials up to
/// degree 5. The renderer and the view samples integrate each [`CellPiece`] with it.
pub const GAUSS3: [(f64, f64); 3] = [
    (0.5 - 0.387_298_334_620_741_7, 5.0 / 18.0),
    (0.5, 8.0 / 18.0),
    (0.5 + 0.387_298_334_620_741_7, 5.0 / 18.0),
];

impl CellPiece {
    /// The density at `u` along the piece.
    #[inline]
    pub fn density_at(&self, u: f64) -> f64 {
        let [c0, c1, c2, c3] = self.density;
        c0 + u * (c1 + u * (c2 + u * c3))
    }

    /// The density mass `integral_0^u rho` from the piece's start, exactly.
    #[inline]
    pub fn mass_to(&self, u: f64) -> f64 {
        let [c0, c1, c2, c3] = self.density;
        u * (c0 + u * (0.5 * c1 + u * (c2 / 3.0 + u * 0.25 * c3)))
    }

    /// The piece's density mass, its share of the density depth tau.
    #[inline]
    pub fn mass(&self) -> f64 {
        self.mass_to(self.length)
    }

    /// The part `[u0, u0 + length]` of the piece, as a piece of its own.
    #[inline]
    pub fn part(&self, u0: f64, length: f64) -> CellPiece {
        CellPiece {
            t_start: self.t_start + u0,
            length,
            density: shift_cubic(self.density, u0),
        }
    }

    /// The piece's [`GAUSS3`] nodes: for each, its position `u` along the piece, its
    /// quadrature mass `weight * length * rho(u)` and the exact mass from the piece's start to
    /// it. `integral_piece rho f dt` is about the sum of `quadrature mass * f(u)`, to the
    /// sixth order in the length for a smooth `f`.
    #[inline]
    pub fn gauss_nodes(&self) -> [(f64, f64, f64); 3] {
        GAUSS3.map(|(node, weight)| {
            let u = node * self.length;
            (
                u,
                weight * self.length * self.density_at(u),
                self.mass_to(u),
            )
        })
    }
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

    /// Calls `visit` with the world box of every occupied block of the occupancy (density
    /// may be above 0 only inside them), or once with [`Medium::bounds`] without an occupancy.
    pub fn occupied_boxes(&self, mut visit: impl FnMut(Aabb)) {
        let Some(occupancy) = self.occupancy else {
            if let Some(bounds) = self.bounds {
                visit(bounds);
            }
            return;
        };
        let [na, nb, nc] = occupancy.dims();
        let size = occupancy.block_size();
        for a in 0..na {
            for b in 0..nb {
                for c in 0..nc {
                    if occupancy.max_density(a, b, c) > 0.0 {
                        let min =
                            occupancy.origin() + size * DVec3::new(a as f64, b as f64, c as f64);
                        visit(Aabb::new(min, min + size));
                    }
                }
            }
        }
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

impl Medium<'_> {
    /// Calls `visit` for the pieces of `origin + t * direction` (unit `direction`) with `t` in
    /// `[t_min, t_max]` where the density is not exactly 0, in increasing `t`: each inside one
    /// cell of the lattice of voxel centres (a 3D walk over that lattice), and cut into equal
    /// parts of at most `max_piece`. Empty blocks and cells whose eight corners are 0 are
    /// skipped. Stops at the first piece for which `visit` returns `false`. An infinite
    /// `max_piece` hands out every cell's stretch whole.
    pub fn march_cells(
        &self,
        origin: DVec3,
        direction: DVec3,
        t_min: f64,
        t_max: f64,
        max_piece: f64,
        mut visit: impl FnMut(&CellPiece) -> bool,
    ) {
        let grid = self.grid;
        let dims = grid.dims();
        let line = LineSlope::new(grid, direction);
        let start = lattice_point(grid, origin);
        let inverse_piece = 1.0 / max_piece.max(1e-9);
        debug_assert!(inverse_piece.is_finite());
        let mut going = true;
        self.occupied_intervals(origin, direction, t_min, t_max, |t0, t1| {
            if !going {
                return;
            }
            // The interval lies in the box; clip against rounding at its faces.
            let Some((s0, s1)) = line_range(dims, start + line.slope * t0, line.slope, t1 - t0)
            else {
                return;
            };
            for stretch in CellWalk::new(dims, start, &line, t0 + s0, t0 + s1) {
                let length = stretch.s_end - stretch.s_start;
                if length <= 0.0 {
                    continue;
                }
                let corners = grid.cell_corners(stretch.cell);
                if corners == [0.0; 8] {
                    continue;
                }
                let base = DVec3::new(
                    stretch.cell[0] as f64,
                    stretch.cell[1] as f64,
                    stretch.cell[2] as f64,
                );
                let local = start + line.slope * stretch.s_start - base;
                let cubic = CellPolynomial::new(&corners).along(local, line.slope);
                let parts = (length * inverse_piece).ceil().max(1.0);
                let part = length / parts;
                let whole = CellPiece {
                    t_start: stretch.s_start,
                    length,
                    density: cubic,
                };
                for part_idx in 0..parts as usize {
                    let piece = whole.part(part_idx as f64 * part, part);
                    if !visit(&piece) {
                        going = false;
                        return;
                    }
                }
            }
        });
    }
}

/// The cubic `p(u0 + u)` of `u`, from `p(u)`'s coefficients.
#[inline]
fn shift_cubic(c: [f64; 4], u0: f64) -> [f64; 4] {
    if u0 == 0.0 {
        return c;
    }
    let [c0, c1, c2, c3] = c;
    [
        c0 + u0 * (c1 + u0 * (c2 + u0 * c3)),
        c1 + u0 * (2.0 * c2 + 3.0 * u0 * c3),
        c2 + 3.0 * u0 * c3,
        c3,
    ]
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
/// The line is clipped to the grid's box (outside it the density is 0), then walked cell by cell
/// of the lattice of voxel centres. Inside one such cell the trilinear density is one cubic
/// polynomial of `s`; two-point Gauss-Legendre is exact for cubics, so integrating each piece
/// with it, both nodes evaluated from the cell's eight corners, is exact up to rounding.
pub fn line_density_depth(grid: &DensityGrid, origin: DVec3, direction: DVec3, length: f64) -> f64 {
    line_density_depth_along(grid, origin, &LineSlope::new(grid, direction), length)
}

/// [`line_density_depth`] for a precomputed [`LineSlope`] (the same bits).
#[inline(never)]
pub(crate) fn line_density_depth_along(
    grid: &DensityGrid,
    origin: DVec3,
    line: &LineSlope,
    length: f64,
) -> f64 {
    if length.is_nan() || length <= 0.0 {
        return 0.0;
    }
    let start = lattice_point(grid, origin);
    match line_range(grid.dims(), start, line.slope, length) {
        Some((s_min, s_max)) => walk_depth(grid, start, line, s_min, s_max),
        None => 0.0,
    }
}
