//! The sun density depth tau_s: how much density lies between a point and the sun.

use cloudfit_volume::DensityGrid;
use glam::DVec3;
use rayon::prelude::*;

use crate::{
    LightpathError, Medium,
    march::{LineSlope, line_density_depth, line_density_depth_along, march_interval},
};

/// How finely [`SunDepth`] samples the light's paths.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunDepthConfig {
    /// Spacing of the sun rays, across and along the sun direction, in units of the smallest voxel
    /// edge. Smaller is more accurate and costs its inverse cube.
    pub lattice_spacing: f64,
    /// Midpoint-rule steps per lattice spacing along each sun ray.
    pub substeps: usize,
    /// Length, in units of the smallest voxel edge, of the stretch toward the sun that
    /// [`SunDepth::at_refined`] integrates directly before it reads the lattice. Interpolation
    /// errs most where the depth grows from 0 at a sun-facing surface; integrating the first
    /// voxel or so directly makes the depth there exact, which matters for large extinctions.
    pub near_field: f64,
}

impl Default for SunDepthConfig {
    fn default() -> Self {
        Self {
            lattice_spacing: 0.5,
            substeps: 2,
            near_field: 1.0,
        }
    }
}

/// The kappa-free sun density depth `tau_s(p) = integral_0^inf rho(p + s * sun) ds` (paper eq. 3)
/// for one sun direction, precomputed on a lattice of parallel sun rays.
///
/// Method: a lattice of rays parallel to the sun direction, `lattice_spacing` apart, covers the
/// non-empty box's shadow; each ray is marched once from the sun's side with the midpoint rule,
/// storing its running depth every `lattice_spacing` along the ray. [`SunDepth::at`] interpolates
/// trilinearly in that light-aligned lattice. Nothing accumulates from ray to ray, so the error is
/// the interpolation error of a smooth function (second order in the spacing) plus the midpoint
/// rule's; the tests measure it against a fine-step march from each point. Only the part of each
/// ray inside the non-empty box is stored: before it the depth is 0, after it the ray's total.
#[derive(Clone, Debug)]
pub struct SunDepth {
    direction: DVec3,
    axis_a: DVec3,
    axis_b: DVec3,
    /// Lattice coordinate of ray `(0, 0)`: minimum along `axis_a` and `axis_b`.
    corner: [f64; 2],
    /// Coordinate along `direction` of depth index 0 (the sun-side top of the box).
    top: f64,
    spacing: f64,
    /// `1 / spacing`, so that a lookup multiplies instead of dividing.
    inverse_spacing: f64,
    near_field: f64,
    /// The sun direction's slope in the grid, for the near field's line integrals.
    near_line: Option<LineSlope>,
    rays: [usize; 2],
    /// Per ray, `rays[1]` consecutive rays per step along `axis_a`.
    ray_spans: Vec<RaySpan>,
    /// Depth and density at each stored lattice point, ray after ray; the density is the slope
    /// of the depth along the ray.
    points: Vec<[f32; 2]>,
}

/// Where one lattice ray's stored stretch lies: one record, so that a lookup touches one cache
/// line for it.
#[derive(Clone, Copy, Debug, Default)]
struct RaySpan {
    /// Depth index of the first stored point.
    first: u32,
    /// Offset of that point in [`SunDepth::points`].
    offset: u32,
    /// Number of stored points (0 for a ray that misses the cloud).
    len: u32,
    /// The ray's total depth, the value past its stored stretch.
    total: f32,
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
        if !(direction.is_finite() && direction.length() > 0.0) {
            return Err(LightpathError::Sun(format!(
                "sun direction {direction} must be finite and non-zero"
            )));
        }
        let direction = direction.normalize();
        let axis_a = direction.any_orthonormal_vector();
        let axis_b = direction.cross(axis_a);
        let grid = medium.grid();
        let spacing = config.lattice_spacing.max(1e-3) * grid.voxel_size().min_element();
        let Some(bounds) = medium.bounds() else {
            return Ok(Self::empty(direction, axis_a, axis_b, spacing));
        };
        let near_field = config.near_field.max(0.0) * grid.voxel_size().min_element();
        // The box's extent in the light frame.
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for corner_idx in 0..8 {
            let corner = DVec3::new(
                if corner_idx & 1 == 0 {
                    bounds.min.x
                } else {
                    bounds.max.x
                },
                if corner_idx & 2 == 0 {
                    bounds.min.y
                } else {
                    bounds.max.y
                },
                if corner_idx & 4 == 0 {
                    bounds.min.z
                } else {
                    bounds.max.z
                },
            );
            for (axis_idx, axis) in [axis_a, axis_b, direction].into_iter().enumerate() {
                let c = corner.dot(axis);
                lo[axis_idx] = lo[axis_idx].min(c);
                hi[axis_idx] = hi[axis_idx].max(c);
            }
        }
        // One spare ray on each side, so that interpolation near the shadow's edge sees zeros.
        let corner = [lo[0] - spacing, lo[1] - spacing];
        let rays = [0, 1].map(|a| ((hi[a] - lo[a]) / spacing).ceil() as usize + 3);
        let top = hi[2] + spacing;
        let n_rays = rays[0] * rays[1];
        let depth_steps = ((top - lo[2]) / spacing).ceil() as usize + 2;
        if n_rays.saturating_mul(depth_steps) > u32::MAX as usize {
            return Err(LightpathError::Sun(format!(
                "sun lattice of {n_rays} rays x {depth_steps} steps is too large; raise lattice_spacing"
            )));
        }
        let substep = spacing / config.substeps.max(1) as f64;
        // March every ray; rays are independent, so the result does not depend on the threads.
        let per_ray: Vec<(u32, f32, Vec<f32>, Vec<f32>)> = (0..n_rays)
            .into_par_iter()
            .map_init(Vec::new, |intervals: &mut Vec<(f64, f64)>, ray_idx| {
                let (ia, ib) = (ray_idx / rays[1], ray_idx % rays[1]);
                let origin = axis_a * (corner[0] + ia as f64 * spacing)
                    + axis_b * (corner[1] + ib as f64 * spacing)
                    + direction * top;
                intervals.clear();
                medium.occupied_intervals(origin, -direction, 0.0, f64::INFINITY, |t0, t1| {
                    intervals.push((t0, t1))
                });
                let (Some(&(t_first, _)), Some(&(_, t_last))) =
                    (intervals.first(), intervals.last())
                else {
                    return (0, 0.0, Vec::new(), Vec::new());
                };
                let k_first = (t_first / spacing).floor() as usize;
                let k_last = (t_last / spacing).ceil() as usize;
                let mut depths = Vec::with_capacity(k_last - k_first + 1);
                let mut densities = Vec::with_capacity(k_last - k_first + 1);
                let density_at = |k: usize| grid.sample(origin - direction * (k as f64 * spacing));
                let mut depth = 0.0f64;
                let mut interval_idx = 0;
                depths.push(0.0);
                densities.push(density_at(k_first));
                for k in k_first..k_last {
                    let (s0, s1) = (k as f64 * spacing, (k + 1) as f64 * spacing);
                    // Integrate the occupied parts of [s0, s1].
                    while interval_idx < intervals.len() && intervals[interval_idx].1 <= s0 {
                        interval_idx += 1;
                    }
                    let mut idx = interval_idx;
                    while idx < intervals.len() && intervals[idx].0 < s1 {
                        let (a, b) = (intervals[idx].0.max(s0), intervals[idx].1.min(s1));
                        if b > a {
                            march_interval(grid, origin, -direction, a, b, substep, &mut |seg| {
                                depth += seg.mass;
                                true
                            });
                        }
                        idx += 1;
                    }
                    depths.push(depth as f32);
                    densities.push(density_at(k + 1));
                }
                (k_first as u32, depth as f32, depths, densities)
            })
            .collect();
        let mut ray_spans = Vec::with_capacity(n_rays);
        let stored = per_ray.iter().map(|r| r.2.len()).sum();
        let mut points = Vec::with_capacity(stored);
        for (first, total, ray_depths, ray_densities) in per_ray {
            ray_spans.push(RaySpan {
                first,
                offset: points.len() as u32,
                len: ray_depths.len() as u32,
                total,
            });
            points.extend(ray_depths.iter().zip(&ray_densities).map(|(&d, &r)| [d, r]));
        }
        Ok(Self {
            direction,
            axis_a,
            axis_b,
            corner,
            top,
            spacing,
            inverse_spacing: 1.0 / spacing,
            near_field,
            near_line: Some(LineSlope::new(grid, direction)),
            rays,
            ray_spans,
            points,
        })
    }

    fn empty(direction: DVec3, axis_a: DVec3, axis_b: DVec3, spacing: f64) -> Self {
        Self {
            direction,
            axis_a,
            axis_b,
            corner: [0.0; 2],
            top: 0.0,
            spacing,
            inverse_spacing: 1.0 / spacing,
            near_field: 1.0,
            near_line: None,
            rays: [0, 0],
            ray_spans: Vec::new(),
            points: Vec::new(),
        }
    }

    /// The unit direction toward the sun.
    pub fn direction(&self) -> DVec3 {
        self.direction
    }

    /// Bytes held by the lattice.
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of_val(self.points.as_slice())
            + std::mem::size_of_val(self.ray_spans.as_slice())
    }

    /// The stored stretch of ray `(ia, ib)`; an empty one (depth 0 everywhere) outside the
    /// lattice.
    #[inline]
    fn span(&self, ia: isize, ib: isize) -> RaySpan {
        if ia < 0 || ib < 0 || ia >= self.rays[0] as isize || ib >= self.rays[1] as isize {
            return RaySpan::default();
        }
        self.ray_spans[ia as usize * self.rays[1] + ib as usize]
    }

    /// Depth and density of lattice points `k` and `k + 1` on the ray of `span`: 0 before the
    /// ray's stored stretch, the ray's total after it.
    #[inline]
    fn lattice_pair(&self, span: RaySpan, k: isize) -> [(f64, f64); 2] {
        let (first, len) = (span.first as isize, span.len as isize);
        let point = |k: isize| {
            if k < first || len == 0 {
                (0.0, 0.0)
            } else if k >= first + len {
                (f64::from(span.total), 0.0)
            } else {
                let [depth, density] = self.points[span.offset as usize + (k - first) as usize];
                (f64::from(depth), f64::from(density))
            }
        };
        [point(k), point(k + 1)]
    }

    /// The sun density depth at world point `point`, from the lattice alone: along each of the
    /// four nearest sun rays a cubic Hermite interpolation between the two nearest stored depths,
    /// whose slopes are the densities there (exact where the density is linear along the ray),
    /// then bilinear across the rays.
    #[inline]
    pub fn at(&self, point: DVec3) -> f64 {
        if self.rays[0] == 0 {
            return 0.0;
        }
        let fa = (point.dot(self.axis_a) - self.corner[0]) * self.inverse_spacing;
        let fb = (point.dot(self.axis_b) - self.corner[1]) * self.inverse_spacing;
        let fk = (self.top - point.dot(self.direction)) * self.inverse_spacing;
        if fk < 0.0 {
            return 0.0;
        }
        let (a0, b0, k0) = (fa.floor(), fb.floor(), fk.floor());
        let (ta, tb, t) = (fa - a0, fb - b0, fk - k0);
        let (a0, b0, k0) = (a0 as isize, b0 as isize, k0 as isize);
        // Hermite basis on [0, 1].
        let t2 = t * t;
        let t3 = t2 * t;
        let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
        let h10 = t3 - 2.0 * t2 + t;
        let h01 = 3.0 * t2 - 2.0 * t3;
        let h11 = t3 - t2;
        // The four rays' records first, then their points: the reads can overlap.
        let spans = [(0, 0), (0, 1), (1, 0), (1, 1)].map(|(da, db)| self.span(a0 + da, b0 + db));
        let pairs = spans.map(|span| self.lattice_pair(span, k0));
        let mut value = 0.0;
        for (pair, (wa, wb)) in pairs.iter().zip([
            (1.0 - ta, 1.0 - tb),
            (1.0 - ta, tb),
            (ta, 1.0 - tb),
            (ta, tb),
        ]) {
            let w = wa * wb;
            if w == 0.0 {
                continue;
            }
            let [(d0, rho0), (d1, rho1)] = *pair;
            let along = h00 * d0 + h01 * d1 + self.spacing * (h10 * rho0 + h11 * rho1);
            // The depth never decreases along the ray: keep the cubic inside its end values.
            value += w * along.clamp(d0, d1.max(d0));
        }
        value
    }

    /// The sun density depth at `point`: the first [`SunDepthConfig::near_field`] toward the sun
    /// integrated exactly ([`crate::line_density_depth`]), the rest read from
    /// the lattice. More accurate than [`SunDepth::at`], and exact at sun-facing surfaces.
    #[inline]
    pub fn at_refined(&self, grid: &DensityGrid, point: DVec3) -> f64 {
        if self.near_field <= 0.0 {
            return self.at(point);
        }
        let near = match &self.near_line {
            Some(line) if line.fits(grid) => {
                line_density_depth_along(grid, point, line, self.near_field)
            }
            _ => line_density_depth(grid, point, self.direction, self.near_field),
        };
        near + self.at(point + self.direction * self.near_field)
    }

    /// The sun depth at every voxel centre of `grid`, in the grid's C order (x slowest).
    pub fn at_voxel_centres(&self, grid: &DensityGrid) -> Vec<f32> {
        let [nx, ny, nz] = grid.dims();
        (0..nx)
            .into_par_iter()
            .flat_map_iter(|i| {
                (0..ny).flat_map(move |j| {
                    (0..nz).map(move |k| self.at_refined(grid, grid.voxel_centre(i, j, k)) as f32)
                })
            })
            .collect()
    }
}
