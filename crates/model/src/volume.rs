//! The cloud placed in front of the camera and voxelised: the camera sits at the origin looking
//! along +z with +y up, the cloud's mid-plane lies at the distance where one voxel (one world
//! unit) spans the wanted number of working pixels, and every voxel takes the density of the
//! photo's pixel it projects onto.

use cloudfit_volume::DensityGrid;
use glam::DVec3;
use rayon::prelude::*;

use crate::ModelError;
use crate::shape::{Shape, smoothstep};

/// Width, in voxels, over which the density rises from 0 at the cloud's surface to its column's
/// full value: soft enough for the grid to resolve, sharp as a cumulus.
const SKIN_VOXELS: f64 = 1.5;
/// Width, in voxels, of the same rise across the silhouette's edge.
const EDGE_SKIN_VOXELS: f64 = 1.0;
/// How far inside the silhouette's edge and above the base, in voxels, a voxel centre must lie
/// to hold any density: trilinear sampling spreads each centre's density one voxel outward, so
/// the sampled field's edge then lies, on average, on the photo's.
const EDGE_INSET_VOXELS: f64 = 0.5;
/// The cloud's near side stays at least this fraction of the mid-plane's distance from the
/// camera (a cloud deeper than that is flattened to fit): the perspective stays moderate.
const MIN_NEAR_FRACTION: f64 = 0.3;
/// Empty voxels kept around the cloud on every side.
const MARGIN_VOXELS: f64 = 1.0;
/// Most voxels a modelled grid may have (2^26: 256 MiB of f32).
pub const MAX_MODEL_VOXELS: usize = 1 << 26;

/// A pinhole camera at the origin looking along +z, +y up, for a `width x height` image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Projection {
    /// `tan(fov_y / 2)`.
    pub tan_half_fov_y: f64,
    pub width: usize,
    pub height: usize,
}

impl Projection {
    /// The continuous pixel coordinates of world point `p` (pixel centres at integers): the
    /// inverse of the camera's ray through pixel `(x, y)`. The camera's right is -x.
    pub fn pixel_of(&self, p: DVec3) -> (f64, f64) {
        let (w, h) = (self.width as f64, self.height as f64);
        let u = -p.x / p.z;
        let v = p.y / p.z;
        let x = (u / (self.tan_half_fov_y * w / h) + 1.0) * 0.5 * w - 0.5;
        let y = (1.0 - v / self.tan_half_fov_y) * 0.5 * h - 0.5;
        (x, y)
    }

    /// `(u, v)` (the ray direction's components along right and up over its forward one) of
    /// continuous pixel `(x, y)`.
    fn tangent_of(&self, x: f64, y: f64) -> (f64, f64) {
        let (w, h) = (self.width as f64, self.height as f64);
        let u = (2.0 * (x + 0.5) / w - 1.0) * self.tan_half_fov_y * w / h;
        let v = (1.0 - 2.0 * (y + 0.5) / h) * self.tan_half_fov_y;
        (u, v)
    }

    /// The distance along +z at which one working pixel spans `1 / pixels_per_voxel` world
    /// units (one voxel spans `pixels_per_voxel` pixels).
    pub fn mid_plane(&self, pixels_per_voxel: f64) -> f64 {
        self.height as f64 / (2.0 * self.tan_half_fov_y * pixels_per_voxel)
    }
}

/// The voxelised cloud and where its parts lie.
pub(crate) struct Voxelised {
    pub grid: DensityGrid,
    /// The mid-plane's distance from the camera.
    pub mid_plane: f64,
    /// The factor every thickness was scaled by to keep the cloud's near side far enough.
    pub thickness_scale: f64,
}

/// Bilinear interpolation of a row-major field at continuous pixel `(x, y)`, clamped to the
/// image's edge pixels.
fn bilinear(field: &[f32], width: usize, height: usize, x: f64, y: f64) -> f64 {
    let x = x.clamp(0.0, (width - 1) as f64);
    let y = y.clamp(0.0, (height - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(width - 1), (y0 + 1).min(height - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let at = |xx: usize, yy: usize| f64::from(field[yy * width + xx]);
    let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
    let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// Voxelises `shape` seen through `projection` with voxels spanning `pixels_per_voxel` working
/// pixels at the mid-plane, each column of the cloud symmetric about the mid-plane.
pub(crate) fn voxelise(
    shape: &Shape,
    projection: &Projection,
    pixels_per_voxel: f64,
    core_density: f64,
) -> Result<Voxelised, ModelError> {
    let mid_plane = projection.mid_plane(pixels_per_voxel);
    let deepest = shape.thickness.iter().copied().fold(0.0f32, f32::max);
    let half_depth = f64::from(deepest) / pixels_per_voxel / 2.0;
    let thickness_scale = if half_depth > (1.0 - MIN_NEAR_FRACTION) * mid_plane {
        (1.0 - MIN_NEAR_FRACTION) * mid_plane / half_depth
    } else {
        1.0
    };
    let half_depth = half_depth * thickness_scale;
    let (near, far) = (
        mid_plane - half_depth - MARGIN_VOXELS,
        mid_plane + half_depth + MARGIN_VOXELS,
    );
    let (lo, hi) = grid_bounds(shape, projection, near, far)?;
    let dims = (hi - lo).to_array().map(|e| e.max(1.0) as usize);
    let count = dims.iter().try_fold(1usize, |acc, &n| acc.checked_mul(n));
    if count.is_none_or(|n| n > MAX_MODEL_VOXELS) {
        return Err(ModelError::Config(format!(
            "the modelled grid would be {} x {} x {} voxels, over the limit of {MAX_MODEL_VOXELS}; \
             lower the resolution",
            dims[0], dims[1], dims[2]
        )));
    }
    // Each cloud's flat base: the plane y = v z through the camera and its lowest row's lower
    // edge, so that the base projects onto that row from near and far side alike.
    let base_slope: Vec<f64> = shape
        .base_row
        .iter()
        .map(|&row| projection.tangent_of(0.0, row as f64 + 0.5).1)
        .collect();
    let [_, ny, nz] = dims;
    let mut data = vec![0.0f32; dims[0] * ny * nz];
    data.par_chunks_mut(ny * nz)
        .enumerate()
        .for_each(|(i, slab)| {
            for j in 0..ny {
                for k in 0..nz {
                    let centre = lo + DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5);
                    slab[j * nz + k] = density_at(
                        centre,
                        shape,
                        projection,
                        &Column {
                            pixels_per_voxel,
                            mid_plane,
                            thickness_scale,
                            core_density,
                            base_slope: &base_slope,
                        },
                    );
                }
            }
        });
    let grid = DensityGrid::new(dims, data)?.with_transform(lo, DVec3::ONE)?;
    Ok(Voxelised {
        grid,
        mid_plane,
        thickness_scale,
    })
}

/// The grid's corners (whole world units): the silhouette's pixel box, as tangents, swept from
/// `near` to `far` along +z, with a margin.
fn grid_bounds(
    shape: &Shape,
    projection: &Projection,
    near: f64,
    far: f64,
) -> Result<(DVec3, DVec3), ModelError> {
    let w = shape.width;
    // The silhouette's pixel box, as tangents, swept over the cloud's depth.
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (usize::MAX, 0, usize::MAX, 0);
    for (p, &t) in shape.thickness.iter().enumerate() {
        if t > 0.0 {
            x_lo = x_lo.min(p % w);
            x_hi = x_hi.max(p % w);
            y_lo = y_lo.min(p / w);
            y_hi = y_hi.max(p / w);
        }
    }
    if x_lo == usize::MAX {
        return Err(ModelError::Config(
            "the cloud has no pixels to model".into(),
        ));
    }
    let (u_left, v_top) = projection.tangent_of(x_lo as f64 - 0.5, y_lo as f64 - 0.5);
    let (u_right, v_bottom) = projection.tangent_of(x_hi as f64 + 0.5, y_hi as f64 + 0.5);
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for z in [near, far] {
        for (u, v) in [(u_left, v_top), (u_right, v_bottom)] {
            let p = DVec3::new(-u * z, v * z, z);
            lo = lo.min(p);
            hi = hi.max(p);
        }
    }
    Ok(((lo - MARGIN_VOXELS).floor(), (hi + MARGIN_VOXELS).ceil()))
}

/// What a voxel's density depends on besides its pixel.
struct Column<'a> {
    pixels_per_voxel: f64,
    mid_plane: f64,
    thickness_scale: f64,
    core_density: f64,
    /// Per cloud, the tangent `v` of its base plane `y = v z`.
    base_slope: &'a [f64],
}

/// The density at world point `centre`: its column's density, times the rise across the
/// silhouette's edge, across the front and back surfaces, and above the base.
fn density_at(centre: DVec3, shape: &Shape, projection: &Projection, column: &Column<'_>) -> f32 {
    let (w, h) = (shape.width, shape.height);
    let (x, y) = projection.pixel_of(centre);
    // Outside the frame nothing is seen, and nothing is modelled.
    if x < -0.5 || y < -0.5 || x > w as f64 - 0.5 || y > h as f64 - 0.5 {
        return 0.0;
    }
    let inside =
        bilinear(&shape.signed_distance, w, h, x, y) / column.pixels_per_voxel - EDGE_INSET_VOXELS;
    if inside <= 0.0 {
        return 0.0;
    }
    let half = bilinear(&shape.thickness, w, h, x, y) / column.pixels_per_voxel / 2.0
        * column.thickness_scale;
    let depth = half - (centre.z - column.mid_plane).abs();
    if depth <= 0.0 {
        return 0.0;
    }
    let nearest = (y.round() as usize).min(h - 1) * w + (x.round() as usize).min(w - 1);
    let base = match shape.label[nearest] {
        u32::MAX => 1.0,
        l => {
            let above = centre.y - column.base_slope[l as usize] * centre.z;
            smoothstep((above - EDGE_INSET_VOXELS) / SKIN_VOXELS)
        }
    };
    let mass = bilinear(&shape.mass_factor, w, h, x, y);
    let rise = smoothstep(inside / EDGE_SKIN_VOXELS) * smoothstep(depth / SKIN_VOXELS);
    (column.core_density * mass * rise * base) as f32
}
