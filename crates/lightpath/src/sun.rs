//! The sun density depth tau_s: how much density lies between a point and the sun.

use cloudfit_volume::{Aabb, DensityGrid};
use glam::DVec3;
use rayon::prelude::*;

use crate::{
    Camera, LightpathError, Medium,
    cells::{CellPolynomial, CellWalk, LineSlope, lattice_point},
    march::line_density_depth_along,
};

/// How finely [`SunDepth`] samples the light's paths.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunDepthConfig {
    /// Spacing of the sun rays across the sun direction, in units of the smallest voxel edge.
    /// The interpolation error across rays falls with about its cube; the cost and the memory
    /// grow with its inverse square.
    pub lattice_spacing: f64,
    /// Planes of stored depths per lattice spacing along the sun rays (at least 1). More planes
    /// shorten the stretch toward the sun that [`SunDepth::at_refined`] integrates directly, for
    /// more memory.
    pub substeps: usize,
    /// Length, in units of the smallest voxel edge, of the stretch toward the sun that
    /// [`SunDepth::at_refined`] integrates directly (at least; up to one plane spacing more)
    /// before it reads the lattice. The depth grows from 0 at a sun-facing surface, where it
    /// bends most across rays; integrating the first voxel or so directly makes it exact there.
    pub near_field: f64,
}

impl Default for SunDepthConfig {
    fn default() -> Self {
        Self {
            lattice_spacing: 0.5,
            substeps: 1,
            near_field: 1.0,
        }
    }
}

/// The kappa-free sun density depth `tau_s(p) = integral_0^inf rho(p + s * sun) ds` (paper eq. 3)
/// for one sun direction, precomputed on a lattice of parallel sun rays.
///
/// Method: a lattice of rays parallel to the sun direction, `lattice_spacing` apart, covers the
/// non-empty box's shadow; each ray is walked once from the sun's side cell by cell of the
/// lattice of voxel centres, and on planes across the sun direction it stores its depth and the
/// depth's exact derivatives across the rays (`d/da`, `d/db` and `d2/da db`, integrals of the
/// trilinear density's derivatives along the ray, with the jumps of its gradient at the cell
/// faces). [`SunDepth::at_refined`] integrates from the point up to a plane exactly, then reads
/// the plane with bicubic Hermite interpolation of those four values at the four nearest rays:
/// exact along the ray, and across it the error of a cubic that matches the depth and its
/// slopes at the rays. Nothing accumulates from ray to ray. Only the part of each ray inside the
/// occupied box is stored: before it the depth is 0, after it the ray's last values hold.
#[derive(Clone, Debug)]
pub struct SunDepth {
    direction: DVec3,
    axis_a: DVec3,
    axis_b: DVec3,
    /// Lattice coordinate of ray `(0, 0)`: minimum along `axis_a` and `axis_b`.
    corner: [f64; 2],
    /// Per transverse axis, whether it is a grid axis across which the sun's rays run parallel
    /// to the planes of voxel centres: then the depth is exactly piecewise linear across it,
    /// with its kinks on those planes, and the rays are placed on them and read linearly.
    linear: [bool; 2],
    /// Coordinate along `direction` of plane 0 (above the sun-side top of the box).
    top: f64,
    /// `1 / spacing` (the rays' spacing across the sun direction), so that a lookup multiplies instead of dividing.
    inverse_spacing: f64,
    /// Spacing of the planes along the sun direction, and its inverse.
    plane_spacing: f64,
    inverse_plane_spacing: f64,
    near_field: f64,
    /// The sun direction's slope in the grid, for the near field's line integrals.
    near_line: Option<LineSlope>,
    /// The grid's origin and `1 / voxel size`, to sample its density without dividing.
    grid_origin: DVec3,
    inverse_voxel: DVec3,
    rays: [usize; 2],
    /// Per ray, `rays[1]` consecutive rays per step along `axis_a`.
    ray_spans: Vec<RaySpan>,
    /// Per stored plane of a ray, ray after ray: the depth, and `spacing` times its derivatives
    /// across the rays, `[tau, h tau_a, h tau_b, h^2 tau_ab]`.
    nodes: Vec<[f32; 4]>,
}

/// Where one lattice ray's stored stretch lies: one record, so that a lookup touches one cache
/// line for it.
#[derive(Clone, Copy, Debug, Default)]
struct RaySpan {
    /// Plane index of the first stored node (where the depth and its derivatives are still 0).
    first: u32,
    /// Offset of that node in [`SunDepth::nodes`].
    offset: u32,
    /// Number of stored nodes (0 for a ray that misses the cloud); the last one holds past it.
    len: u32,
}

/// The frame and spacings a lattice ray is integrated in.
struct RayFrame {
    /// `axis_a`, `axis_b` and the walk direction `-direction`, each divided by the voxel size:
    /// centre-lattice units per unit of world length.
    a: DVec3,
    b: DVec3,
    walk: LineSlope,
    plane_spacing: f64,
    spacing: f64,
}

impl SunDepth {
    /// Precomputes the sun depth of `medium` for the unit vector `direction` pointing toward the
    /// sun.
    ///
    /// # Errors
    /// [`LightpathError::Sun`] when `direction` is zero or not finite, or the lattice would need
    /// more than 2^32 entries.
    pub fn new(
        medium: &Medium<'_>,
        direction: DVec3,
        config: &SunDepthConfig,
    ) -> Result<Self, LightpathError> {
        Self::build(medium, direction, config, None)
    }

    /// [`SunDepth::new`] for the points that `view`'s rays can reach: only the lattice rays
    /// whose shadow column holds an occupied block in the view frustum are walked; the others
    /// read 0. Every depth at a point of such a block is [`SunDepth::new`]'s, bit for bit (the
    /// rays stay where they were), and a frame that shows no cloud costs no walk.
    ///
    /// # Errors
    /// As [`SunDepth::new`].
    pub fn new_in_view(
        medium: &Medium<'_>,
        direction: DVec3,
        config: &SunDepthConfig,
        view: &Camera,
    ) -> Result<Self, LightpathError> {
        Self::build(medium, direction, config, Some(view))
    }

    fn build(
        medium: &Medium<'_>,
        direction: DVec3,
        config: &SunDepthConfig,
        view: Option<&Camera>,
    ) -> Result<Self, LightpathError> {
        if !(direction.is_finite() && direction.length() > 0.0) {
            return Err(LightpathError::Sun(format!(
                "sun direction {direction} must be finite and non-zero"
            )));
        }
        let direction = direction.normalize();
        let (axis_a, axis_b, linear) = light_frame(direction);
        let grid = medium.grid();
        let voxel = grid.voxel_size().min_element();
        let spacing = config.lattice_spacing.max(1e-3) * voxel;
        let plane_spacing = spacing / config.substeps.max(1) as f64;
        let mut lattice = Self {
            direction,
            axis_a,
            axis_b,
            corner: [0.0; 2],
            linear,
            top: 0.0,
            inverse_spacing: 1.0 / spacing,
            plane_spacing,
            inverse_plane_spacing: 1.0 / plane_spacing,
            near_field: config.near_field.max(0.0) * voxel,
            near_line: Some(LineSlope::new(grid, direction)),
            grid_origin: grid.origin(),
            inverse_voxel: 1.0 / grid.voxel_size(),
            rays: [0, 0],
            ray_spans: Vec::new(),
            nodes: Vec::new(),
        };
        let Some(bounds) = medium.bounds() else {
            return Ok(lattice);
        };
        let n_rays = lattice.place_rays(grid, &bounds, spacing)?;
        let frame = RayFrame {
            a: axis_a / grid.voxel_size(),
            b: axis_b / grid.voxel_size(),
            walk: LineSlope::new(grid, -direction),
            plane_spacing,
            spacing,
        };
        let needed = view.map(|camera| lattice.rays_in_view(medium, camera));
        // Rays are independent, so the result does not depend on the threads.
        let per_ray: Vec<(u32, Vec<[f32; 4]>)> = (0..n_rays)
            .into_par_iter()
            .map_init(Vec::new, |intervals: &mut Vec<(f64, f64)>, ray_idx| {
                if needed.as_ref().is_some_and(|needed| !needed[ray_idx]) {
                    return (0, Vec::new());
                }
                let (ia, ib) = (ray_idx / lattice.rays[1], ray_idx % lattice.rays[1]);
                let origin = axis_a * (lattice.corner[0] + ia as f64 * spacing)
                    + axis_b * (lattice.corner[1] + ib as f64 * spacing)
                    + direction * lattice.top;
                intervals.clear();
                medium.occupied_intervals(origin, -direction, 0.0, f64::INFINITY, |t0, t1| {
                    intervals.push((t0, t1))
                });
                integrate_ray(grid, &frame, origin, intervals)
            })
            .collect();
        lattice.ray_spans.reserve_exact(n_rays);
        lattice
            .nodes
            .reserve_exact(per_ray.iter().map(|r| r.1.len()).sum());
        for (first, ray_nodes) in per_ray {
            lattice.ray_spans.push(RaySpan {
                first,
                offset: lattice.nodes.len() as u32,
                len: ray_nodes.len() as u32,
            });
            lattice.nodes.extend_from_slice(&ray_nodes);
        }
        Ok(lattice)
    }

    /// Places the lattice's rays over the shadow of `bounds` (the occupied box), `spacing`
    /// apart, and its first plane above the box's sun-side top: sets `corner`, `rays` and `top`
    /// and returns the number of rays.
    ///
    /// # Errors
    /// [`LightpathError::Sun`] when the lattice would need more than 2^32 entries.
    fn place_rays(
        &mut self,
        grid: &DensityGrid,
        bounds: &Aabb,
        spacing: f64,
    ) -> Result<usize, LightpathError> {
        // The box's extent in the light frame.
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for corner in bounds.corners() {
            for (axis_idx, axis) in [self.axis_a, self.axis_b, self.direction]
                .into_iter()
                .enumerate()
            {
                let c = corner.dot(axis);
                lo[axis_idx] = lo[axis_idx].min(c);
                hi[axis_idx] = hi[axis_idx].max(c);
            }
        }
        // One spare ray on each side, so that interpolation near the shadow's edge sees zeros.
        self.corner = [0, 1].map(|i| {
            let corner = lo[i] - spacing;
            let axis = [self.axis_a, self.axis_b][i];
            match (self.linear[i], grid_axis(axis)) {
                // Move the first ray down onto a plane of voxel centres, so that the planes
                // every voxel hold rays (when the spacing divides the voxel).
                (true, Some(m)) => {
                    let sign = axis[m];
                    let (origin, size) = (grid.origin()[m] * sign, grid.voxel_size()[m]);
                    let planes = ((corner - origin) / size - 0.5).floor() - 1.0;
                    origin + size * (planes + 0.5)
                }
                _ => corner,
            }
        });
        self.rays = [0, 1].map(|a| ((hi[a] - self.corner[a]) / spacing).ceil() as usize + 2);
        self.top = hi[2] + self.plane_spacing;
        let n_rays = self.rays[0] * self.rays[1];
        let planes = ((self.top - lo[2]) / self.plane_spacing).ceil() as usize + 2;
        if n_rays.saturating_mul(planes) > u32::MAX as usize {
            return Err(LightpathError::Sun(format!(
                "sun lattice of {n_rays} rays x {planes} planes is too large; raise lattice_spacing"
            )));
        }
        Ok(n_rays)
    }

    /// Per lattice ray, whether a point of an occupied block that `camera` may see lies in the
    /// lattice cells around it, which a lookup there reads (with one spare ray on each side).
    fn rays_in_view(&self, medium: &Medium<'_>, camera: &Camera) -> Vec<bool> {
        let [na, nb] = self.rays;
        let mut needed = vec![false; na * nb];
        medium.occupied_boxes(|block| {
            if !camera.may_see(&block) {
                return;
            }
            let mut lo = [f64::INFINITY; 2];
            let mut hi = [f64::NEG_INFINITY; 2];
            for corner in block.corners() {
                for (axis_idx, axis) in [self.axis_a, self.axis_b].into_iter().enumerate() {
                    let f = (corner.dot(axis) - self.corner[axis_idx]) * self.inverse_spacing;
                    lo[axis_idx] = lo[axis_idx].min(f);
                    hi[axis_idx] = hi[axis_idx].max(f);
                }
            }
            let range = |axis: usize, n: usize| {
                let first = (lo[axis].floor() - 1.0).max(0.0) as usize;
                let last = (hi[axis].floor() + 2.0).clamp(0.0, n as f64 - 1.0) as usize;
                first..=last
            };
            for ia in range(0, na) {
                needed[ia * nb..(ia + 1) * nb][range(1, nb)].fill(true);
            }
        });
        needed
    }

    /// The unit direction toward the sun.
    pub fn direction(&self) -> DVec3 {
        self.direction
    }

    /// Bytes held by the lattice.
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of_val(self.nodes.as_slice())
            + std::mem::size_of_val(self.ray_spans.as_slice())
    }

    /// Number of stored nodes (four values each).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The trilinear density of `grid` (the lattice's own) at world point `world`; 0 outside
    /// its box.
    #[inline(always)]
    fn density(&self, grid: &DensityGrid, world: DVec3) -> f64 {
        let lattice = (world - self.grid_origin) * self.inverse_voxel - 0.5;
        let dims = grid.dims();
        let upper = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) - 0.5;
        if !(lattice.cmpge(DVec3::splat(-0.5)).all() && lattice.cmple(upper).all()) {
            return 0.0;
        }
        let base = lattice.floor();
        let f = lattice - base;
        let corners = grid
            .cell_corners([base.x as isize, base.y as isize, base.z as isize])
            .map(f64::from);
        cloudfit_volume::trilinear(&corners, f)
    }

    /// The interpolation bases across transverse axis `axis` at `t`: cubic Hermite, or linear
    /// (no slopes) across the planes of a [`SunDepth::linear`] axis.
    #[inline(always)]
    fn basis(&self, axis: usize, t: f64) -> ([f64; 2], [f64; 2]) {
        if self.linear[axis] {
            ([1.0 - t, t], [0.0, 0.0])
        } else {
            hermite_basis(t)
        }
    }

    /// The nodes of ray `(ia, ib)` on planes `k` and `k + 1`: zeros outside the lattice and
    /// before the ray's stored stretch, its last node after it.
    #[inline(always)]
    fn node_pair(&self, ia: isize, ib: isize, k: isize) -> [[f32; 4]; 2] {
        if ia < 0 || ib < 0 || ia >= self.rays[0] as isize || ib >= self.rays[1] as isize {
            return [[0.0; 4]; 2];
        }
        let span = self.ray_spans[ia as usize * self.rays[1] + ib as usize];
        let index = k - span.first as isize;
        let len = span.len as isize;
        if index + 1 < 0 || len == 0 {
            return [[0.0; 4]; 2];
        }
        let offset = span.offset as usize;
        let second = self.nodes[offset + (index + 1).min(len - 1) as usize];
        let first = if index < 0 {
            [0.0; 4]
        } else {
            self.nodes[offset + index.min(len - 1) as usize]
        };
        [first, second]
    }

    /// The nodes of the four rays around lattice cell `(a0, b0)` on planes `k` and `k + 1`.
    #[inline]
    fn block(&self, a0: isize, b0: isize, k: isize) -> NodeBlock {
        let mut nodes = [[[0.0f32; 4]; 2]; 4];
        for (corner, pair) in nodes.iter_mut().enumerate() {
            *pair = self.node_pair(a0 + (corner >> 1) as isize, b0 + (corner & 1) as isize, k);
        }
        NodeBlock {
            key: [a0, b0, k],
            nodes,
        }
    }

    /// The depths on the two planes of `block` at fractions `(ta, tb)` of its lattice cell:
    /// bicubic Hermite interpolation of the depths and their derivatives at its four rays.
    #[inline(always)]
    fn block_depths(&self, block: &NodeBlock, ta: f64, tb: f64) -> [f64; 2] {
        let (pa, qa) = self.basis(0, ta);
        let (pb, qb) = self.basis(1, tb);
        let mut upper = 0.0;
        let mut lower = 0.0;
        for (corner, [first, second]) in block.nodes.iter().enumerate() {
            let (da, db) = (corner >> 1, corner & 1);
            let weights = [
                pa[da] * pb[db],
                qa[da] * pb[db],
                pa[da] * qb[db],
                qa[da] * qb[db],
            ];
            for i in 0..4 {
                upper += weights[i] * f64::from(first[i]);
                lower += weights[i] * f64::from(second[i]);
            }
        }
        [upper.max(0.0), lower.max(0.0)]
    }

    /// A cursor for many lookups in a row (along one view ray, say): it keeps the last lattice
    /// cell's nodes, which the next lookups mostly need again. The values are
    /// [`SunDepth::at_refined`]'s, bit for bit.
    pub fn cursor<'a>(&'a self, grid: &'a DensityGrid) -> SunDepthCursor<'a> {
        SunDepthCursor {
            sun: self,
            grid,
            block: None,
        }
    }

    /// The sun density depth at `point`; `grid` is the lattice's own.
    ///
    /// With a near field ([`SunDepthConfig::near_field`] above 0), the stretch toward the sun up
    /// to the first plane at least that far away is integrated exactly
    /// ([`crate::line_density_depth`]) and the rest read from that plane. Without, the depths on
    /// the two planes around the point are read, and joined along the ray by the cubic Hermite
    /// whose slopes are the densities at the two plane points (the depth's derivative along the
    /// ray is the density): no walk, two density samples.
    #[inline]
    pub fn at_refined(&self, grid: &DensityGrid, point: DVec3) -> f64 {
        self.depth_with(grid, point, &mut None)
    }

    /// [`SunDepth::at_refined`], reading the lattice's nodes from `cache` when it holds the
    /// point's, and leaving them there.
    #[inline]
    fn depth_with(&self, grid: &DensityGrid, point: DVec3, cache: &mut Option<NodeBlock>) -> f64 {
        if self.rays[0] == 0 {
            return 0.0;
        }
        let fk = (self.top - point.dot(self.direction)) * self.inverse_plane_spacing;
        if fk.is_nan() || fk <= 0.0 {
            return 0.0;
        }
        let fa = (point.dot(self.axis_a) - self.corner[0]) * self.inverse_spacing;
        let fb = (point.dot(self.axis_b) - self.corner[1]) * self.inverse_spacing;
        let (a0, b0) = (fa.floor(), fb.floor());
        let (ta, tb) = (fa - a0, fb - b0);
        let (a0, b0) = (a0 as isize, b0 as isize);
        if self.near_field <= 0.0 {
            let plane = fk.floor();
            let t = fk - plane;
            let [upper, lower] = self.block_depths(self.cached(cache, a0, b0, plane), ta, tb);
            let on_upper = point + self.direction * (t * self.plane_spacing);
            let on_lower = on_upper - self.direction * self.plane_spacing;
            let slope_upper = self.plane_spacing * self.density(grid, on_upper);
            let slope_lower = self.plane_spacing * self.density(grid, on_lower);
            let (p, q) = hermite_basis(t);
            let along = p[0] * upper + p[1] * lower + q[0] * slope_upper + q[1] * slope_lower;
            // The depth never decreases away from the sun: keep the cubic between its ends.
            return along.clamp(upper, lower.max(upper));
        }
        let plane = (fk - self.near_field * self.inverse_plane_spacing)
            .floor()
            .max(0.0);
        let length = (fk - plane) * self.plane_spacing;
        let near = match &self.near_line {
            Some(line) if line.fits(grid) => line_density_depth_along(grid, point, line, length),
            _ => crate::line_density_depth(grid, point, self.direction, length),
        };
        near + self.block_depths(self.cached(cache, a0, b0, plane), ta, tb)[0]
    }

    /// The block of lattice cell `(a0, b0)` on plane `k` from `cache`, read in first when the
    /// cache holds another.
    #[inline(always)]
    fn cached<'c>(
        &self,
        cache: &'c mut Option<NodeBlock>,
        a0: isize,
        b0: isize,
        k: f64,
    ) -> &'c NodeBlock {
        let key = [a0, b0, k as isize];
        if cache.as_ref().is_none_or(|block| block.key != key) {
            *cache = Some(self.block(a0, b0, key[2]));
        }
        cache.get_or_insert_with(|| self.block(a0, b0, key[2]))
    }
}

/// The nodes of the four rays around one lattice cell on two consecutive planes: what a lookup
/// reads, and a [`SunDepthCursor`] keeps.
#[derive(Clone, Copy, Debug)]
struct NodeBlock {
    /// `(a0, b0, k)`: the cell's first ray and the upper plane.
    key: [isize; 3],
    /// Rays `(a0, b0)`, `(a0, b0 + 1)`, `(a0 + 1, b0)`, `(a0 + 1, b0 + 1)`, each on planes `k`
    /// and `k + 1`.
    nodes: [[[f32; 4]; 2]; 4],
}

/// Lookups of one [`SunDepth`] that keep the last lattice cell's nodes
/// ([`SunDepth::cursor`]): for many lookups close together, such as the nodes along a view ray.
#[derive(Clone, Debug)]
pub struct SunDepthCursor<'a> {
    sun: &'a SunDepth,
    grid: &'a DensityGrid,
    block: Option<NodeBlock>,
}

impl SunDepthCursor<'_> {
    /// The sun density depth at `point`, as [`SunDepth::at_refined`].
    #[inline]
    pub fn at(&mut self, point: DVec3) -> f64 {
        self.sun.depth_with(self.grid, point, &mut self.block)
    }
}

/// The frame of the sun lattice for the unit `direction`: two unit axes across it, and for
/// each whether it is read linearly. A grid axis to which the sun's rays are perpendicular (a
/// zero component of `direction`) is taken as a transverse axis: across it the rays run inside
/// the planes of voxel centres, and the depth is piecewise linear with its kinks on those planes.
fn light_frame(direction: DVec3) -> (DVec3, DVec3, [bool; 2]) {
    let zeros: Vec<usize> = (0..3).filter(|&m| direction[m] == 0.0).collect();
    match zeros.as_slice() {
        [m, ..] => {
            let axis_a = DVec3::AXES[*m];
            let axis_b = direction.cross(axis_a);
            let linear_b = grid_axis(axis_b).is_some_and(|m| direction[m] == 0.0);
            (axis_a, axis_b, [true, linear_b])
        }
        [] => {
            let axis_a = direction.any_orthonormal_vector();
            (axis_a, direction.cross(axis_a), [false, false])
        }
    }
}

/// The grid axis `m` that the unit vector `axis` is (`+-e_m`), if it is one.
fn grid_axis(axis: DVec3) -> Option<usize> {
    (0..3).find(|&m| axis[m].abs() == 1.0 && axis.length_squared() == 1.0)
}

/// The cubic Hermite bases on `[0, 1]` at `t`: for the values at the ends, `[2t^3 - 3t^2 + 1,
/// 3t^2 - 2t^3]`, and for the slopes at the ends, `[t^3 - 2t^2 + t, t^3 - t^2]`.
#[inline]
fn hermite_basis(t: f64) -> ([f64; 2], [f64; 2]) {
    let t2 = t * t;
    let t3 = t2 * t;
    (
        [2.0 * t3 - 3.0 * t2 + 1.0, 3.0 * t2 - 2.0 * t3],
        [t3 - 2.0 * t2 + t, t3 - t2],
    )
}

/// One lattice ray from `origin` (on plane 0) down along the walk direction through the
/// occupied `intervals`: the plane index of its first node and its nodes up to the plane past
/// the last interval. Each cell's piece is integrated with two-point Gauss-Legendre, exact for
/// the trilinear density (a cubic along the ray), its gradient (a quadratic) and its mixed
/// second derivatives (linear); where the ray crosses a face the jump of the density's normal
/// derivative adds its share to the twist `d2 tau / da db`.
fn integrate_ray(
    grid: &DensityGrid,
    frame: &RayFrame,
    origin: DVec3,
    intervals: &[(f64, f64)],
) -> (u32, Vec<[f32; 4]>) {
    let (Some(&(t_first, _)), Some(&(_, t_last))) = (intervals.first(), intervals.last()) else {
        return (0, Vec::new());
    };
    let h = frame.plane_spacing;
    let k_first = (t_first / h).floor() as usize;
    let k_last = ((t_last / h).ceil() as usize).max(k_first + 1);
    let mut nodes = Vec::with_capacity(k_last - k_first + 1);
    nodes.push([0.0f32; 4]);
    let mut next_plane = k_first + 1;
    // Running [tau, tau_a, tau_b, tau_ab] in world units.
    let mut sums = [0.0f64; 4];
    let scale = [
        1.0,
        frame.spacing,
        frame.spacing,
        frame.spacing * frame.spacing,
    ];
    let record =
        |sums: &[f64; 4]| -> [f32; 4] { [0, 1, 2, 3].map(|i| (sums[i] * scale[i]) as f32) };
    let start = lattice_point(grid, origin);
    let slope = frame.walk.slope;
    let (a, b) = (frame.a, frame.b);
    // Mixed-derivative weights: A^T H B = h_yz (ay bz + az by) + h_xz (ax bz + az bx) + ...
    let mixed_weights = DVec3::new(
        a.y * b.z + a.z * b.y,
        a.x * b.z + a.z * b.x,
        a.x * b.y + a.y * b.x,
    );
    let dims = grid.dims();
    for &(t0, t1) in intervals {
        while next_plane as f64 * h <= t0 && next_plane <= k_last {
            nodes.push(record(&sums));
            next_plane += 1;
        }
        let mut previous: Option<[f32; 8]> = None;
        for stretch in CellWalk::new(dims, start, &frame.walk, t0, t1) {
            let corners = grid.cell_corners(stretch.cell);
            let base = DVec3::new(
                stretch.cell[0] as f64,
                stretch.cell[1] as f64,
                stretch.cell[2] as f64,
            );
            if let (Some(axis), Some(before)) = (stretch.entered, previous) {
                let at = (start + slope * stretch.s_start - base).clamp(DVec3::ZERO, DVec3::ONE);
                let jump = normal_derivative_jump(&before, &corners, axis, slope[axis] > 0.0, at);
                sums[3] += a[axis] * b[axis] * jump / slope[axis].abs();
            }
            previous = Some(corners);
            // The four integrands along the stretch as polynomials of u = s - s_start: the
            // density (a cubic), its derivatives across the rays (quadratics) and the twist's
            // mixed term (linear); each sub-piece adds their exact integrals.
            let empty = corners == [0.0; 8];
            let cell = CellPolynomial::new(&corners);
            let local = start + slope * stretch.s_start - base;
            let density = cell.along(local, slope);
            let [g0, g1, g2] = cell.gradient_along(local, slope);
            let slopes = [a, b].map(|axis| [axis.dot(g0), axis.dot(g1), axis.dot(g2)]);
            let twist = [
                mixed_weights.dot(cell.mixed(local)),
                cell.kxyz * mixed_weights.dot(slope),
            ];
            let integrals = |u: f64| -> [f64; 4] {
                let [c0, c1, c2, c3] = density;
                let quadratic = |q: [f64; 3]| u * (q[0] + u * (0.5 * q[1] + u * q[2] / 3.0));
                [
                    u * (c0 + u * (0.5 * c1 + u * (c2 / 3.0 + u * 0.25 * c3))),
                    quadratic(slopes[0]),
                    quadratic(slopes[1]),
                    u * (twist[0] + 0.5 * u * twist[1]),
                ]
            };
            // Split the stretch at the planes it crosses.
            let mut s = stretch.s_start;
            let mut below = [0.0f64; 4];
            loop {
                let plane_at = next_plane as f64 * h;
                let end = plane_at.min(stretch.s_end);
                if end > s && !empty {
                    let above = integrals(end - stretch.s_start);
                    for i in 0..4 {
                        sums[i] += above[i] - below[i];
                    }
                    below = above;
                }
                s = s.max(end);
                if plane_at <= stretch.s_end && next_plane <= k_last {
                    nodes.push(record(&sums));
                    next_plane += 1;
                } else {
                    break;
                }
            }
        }
    }
    while next_plane <= k_last {
        nodes.push(record(&sums));
        next_plane += 1;
    }
    (k_first as u32, nodes)
}

/// The jump of the density's derivative along `axis` across the face between the cell with
/// corners `before` and the next one, `after`, entered upward (`upward`, toward larger
/// coordinates) or downward, at the face point whose local coordinates in `after` are `at`: the
/// second difference of the three layers of corners, interpolated bilinearly on the face.
fn normal_derivative_jump(
    before: &[f32; 8],
    after: &[f32; 8],
    axis: usize,
    upward: bool,
    at: DVec3,
) -> f64 {
    let bit = 4 >> axis;
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let (u, v) = (u.min(v), u.max(v));
    let (bit_u, bit_v) = (4 >> u, 4 >> v);
    let face = |corners: &[f32; 8], high: bool| -> f64 {
        let layer = if high { bit } else { 0 };
        let value = |du: bool, dv: bool| {
            let index = layer + if du { bit_u } else { 0 } + if dv { bit_v } else { 0 };
            f64::from(corners[index])
        };
        let (fu, fv) = (at[u], at[v]);
        (1.0 - fu) * ((1.0 - fv) * value(false, false) + fv * value(false, true))
            + fu * ((1.0 - fv) * value(true, false) + fv * value(true, true))
    };
    // c[n + 1] - 2 c[n] + c[n - 1] across the layers n - 1, n, n + 1 of the two cells: the
    // derivative's growth toward larger coordinates, whichever way the line travels.
    if upward {
        face(after, true) - 2.0 * face(after, false) + face(before, false)
    } else {
        face(before, true) - 2.0 * face(after, true) + face(after, false)
    }
}
