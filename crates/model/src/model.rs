//! From a photo's codes to the modelled cloud, in memory: the mask, the sky behind the cloud,
//! the cloud image, the shape and the voxels.

use std::time::Instant;

use cloudfit_atmosphere::photo::{MaskConfig, PhotoError, PixelClass, cloud_mask, fill_sky_along};
use cloudfit_histogram::srgb_decode;
use cloudfit_lightpath::{Camera, Medium, ViewConfig, cloud_pixels};
use cloudfit_scene::{Photo, resize_mask};
use cloudfit_volume::{DensityGrid, Occupancy};
use glam::DVec3;
use serde::Serialize;

use crate::cloud_image::{CloudImage, cloud_image};
use crate::distance::dilated;
use crate::shape::{ShapeSettings, shape};
use crate::volume::{Projection, voxelise};
use crate::{ModelConfig, ModelError};

/// Pixels the sky is filled from beyond an automatic mask (its faint rim may lie outside it).
const AUTO_SKY_MARGIN: usize = 2;
/// Pixels the sky is filled from beyond a given mask: a mask drawn by hand may leave the
/// cloud's faint rim outside it.
const GIVEN_SKY_MARGIN: usize = 3;

/// How the inputs are named in messages.
#[derive(Clone, Debug)]
pub(crate) struct Names {
    pub photo: String,
    pub mask: String,
}

/// The camera of a modelled scene: at the origin, looking along +z, +y up.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ModelCamera {
    /// The pinhole (the origin).
    pub position: [f64; 3],
    /// A point it looks at (on +z).
    pub look_at: [f64; 3],
    /// Up (+y).
    pub up: [f64; 3],
    /// The vertical field of view, degrees.
    pub fov_y_deg: f64,
}

impl ModelCamera {
    /// The camera for the photo's field of view.
    pub fn looking_along_z(fov_y_deg: f64) -> Self {
        Self {
            position: [0.0; 3],
            look_at: [0.0, 0.0, 1.0],
            up: [0.0, 1.0, 0.0],
            fov_y_deg,
        }
    }

    /// This camera for a `width x height` image.
    ///
    /// # Errors
    /// [`ModelError::Config`] for a field of view outside `(0, 180)` or a zero size.
    pub fn camera(&self, width: usize, height: usize) -> Result<Camera, ModelError> {
        Camera::new(
            DVec3::from_array(self.position),
            DVec3::from_array(self.look_at),
            DVec3::from_array(self.up),
            self.fov_y_deg,
            width,
            height,
        )
        .map_err(|e| ModelError::Config(e.to_string()))
    }
}

/// Seconds spent in each step of the modelling ([`crate::model_scene`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ModelTimings {
    /// Resizing the photo to the working size and finding (or scaling) the mask.
    pub mask: f64,
    /// Filling in the sky behind the cloud.
    pub sky: f64,
    /// The cloud image and the shape.
    pub shape: f64,
    /// Filling the voxels.
    pub voxels: f64,
    /// Projecting the volume to check its footprint.
    pub check: f64,
}

/// A cloud modelled from a photo, before anything is written.
#[derive(Clone, Debug)]
pub struct ModelledCloud {
    /// The density grid, in world units (one voxel is one unit), placed in front of
    /// [`ModelledCloud::camera`].
    pub grid: DensityGrid,
    /// The camera that sees the cloud as the photo does.
    pub camera: ModelCamera,
    /// The sun's colour read from the cloud (linear RGB, largest component 1).
    pub sun_color: [f64; 3],
    /// The working size `(width, height)` the model was built at.
    pub working_size: (usize, usize),
    /// The cloud mask at the working size.
    pub mask: Vec<bool>,
    /// The cloud mask at the photo's own size (the given one, or the working one scaled up).
    pub photo_mask: Vec<bool>,
    /// The sky behind every working pixel (linear RGB).
    pub sky: Vec<[f32; 3]>,
    /// The cloud image at the working size.
    pub cloud_image: CloudImage,
    /// The mid-plane's distance from the camera, in world units.
    pub mid_plane: f64,
    /// Working pixels one voxel spans at the mid-plane.
    pub pixels_per_voxel: f64,
    /// The factor the cloud's depth was scaled by to keep its near side at least 0.3 of the
    /// mid-plane's distance from the camera (1: not scaled).
    pub thickness_scale: f64,
    /// Intersection over union of the volume's projection (the rays that meet it) and the mask,
    /// at the working size.
    pub footprint_iou: f64,
    /// Seconds per step.
    pub timings: ModelTimings,
}

/// Models the cloud of `photo` (its mask `mask`, at the photo's size, or found automatically)
/// seen with a vertical field of view of `fov_y_deg` degrees.
///
/// # Errors
/// See [`crate::model_scene`].
pub(crate) fn model_cloud(
    photo: &Photo,
    mask: Option<&[bool]>,
    fov_y_deg: f64,
    config: &ModelConfig,
    names: &Names,
) -> Result<ModelledCloud, ModelError> {
    config.validate()?;
    if !(fov_y_deg.is_finite() && fov_y_deg > 0.0 && fov_y_deg < 180.0) {
        return Err(ModelError::Config(format!(
            "the field of view {fov_y_deg} degrees must lie strictly between 0 and 180"
        )));
    }
    let mut timings = ModelTimings::default();
    let started = Instant::now();
    let work = photo.resized(config.max_size);
    let (w, h) = (work.width, work.height);
    let (mask, other, photo_mask) = working_mask(photo, &work, mask, names)?;
    check_edges(&mask, w, h, config.allow_cut, names)?;
    timings.mask = started.elapsed().as_secs_f64();

    let started = Instant::now();
    let camera = ModelCamera::looking_along_z(fov_y_deg);
    let view = camera.camera(w, h)?;
    let margin = if other.is_some() {
        AUTO_SKY_MARGIN
    } else {
        GIVEN_SKY_MARGIN
    };
    let linear: Vec<[f32; 3]> = work.codes.iter().map(|c| c.map(srgb_decode)).collect();
    let other = other.unwrap_or_else(|| vec![false; w * h]);
    let sky = sky_behind(&linear, &view, &mask, &other, margin, names)?;
    timings.sky = started.elapsed().as_secs_f64();

    let started = Instant::now();
    let image = cloud_image(&linear, &sky, &mask, w, h);
    let pixels_per_voxel = pixels_per_voxel(&mask, w, config.resolution);
    let settings = ShapeSettings {
        pixels_per_voxel,
        reference_extinction: config.reference_extinction,
        core_density: f64::from(config.core_density),
        detail: config.detail,
    };
    let cloud_shape = shape(&mask, &other, &image, &settings);
    timings.shape = started.elapsed().as_secs_f64();

    let started = Instant::now();
    let projection = Projection {
        tan_half_fov_y: (0.5 * fov_y_deg.to_radians()).tan(),
        width: w,
        height: h,
    };
    let voxels = voxelise(
        &cloud_shape,
        &projection,
        pixels_per_voxel,
        settings.core_density,
    )?;
    timings.voxels = started.elapsed().as_secs_f64();

    let started = Instant::now();
    let footprint_iou = footprint_overlap(&voxels.grid, &view, &mask);
    timings.check = started.elapsed().as_secs_f64();
    Ok(ModelledCloud {
        grid: voxels.grid,
        camera,
        sun_color: image.colour,
        working_size: (w, h),
        mask,
        photo_mask,
        sky,
        cloud_image: image,
        mid_plane: voxels.mid_plane,
        pixels_per_voxel,
        thickness_scale: voxels.thickness_scale,
        footprint_iou,
        timings,
    })
}

/// The sky behind every working pixel: filled in from the clear sky beyond the `mask` grown by
/// `margin` pixels (and beyond the `other` pixels, which are no sky), along the rays of `view`.
fn sky_behind(
    linear: &[[f32; 3]],
    view: &Camera,
    mask: &[bool],
    other: &[bool],
    margin: usize,
    names: &Names,
) -> Result<Vec<[f32; 3]>, ModelError> {
    let (w, h) = (view.width(), view.height());
    let mut fill = dilated(mask, w, h, margin);
    for (f, &o) in fill.iter_mut().zip(other) {
        *f |= o;
    }
    let directions: Vec<[f32; 3]> = (0..w * h)
        .map(|p| view.ray_direction(p % w, p / w).as_vec3().to_array())
        .collect();
    fill_sky_along(linear, w, h, &fill, &directions).map_err(|e| match e {
        PhotoError::NoSky { .. } => ModelError::NoSky {
            photo: names.photo.clone(),
        },
        source => ModelError::Photo {
            photo: names.photo.clone(),
            source,
        },
    })
}

/// The cloud mask at the working size, the working pixels that are neither cloud nor sky
/// (automatic masks only) and the mask at the photo's size.
type WorkingMask = (Vec<bool>, Option<Vec<bool>>, Vec<bool>);

/// The [`WorkingMask`] of `work` (the photo reduced to the working size).
fn working_mask(
    photo: &Photo,
    work: &Photo,
    given: Option<&[bool]>,
    names: &Names,
) -> Result<WorkingMask, ModelError> {
    let (w, h) = (work.width, work.height);
    let (full_w, full_h) = (photo.width, photo.height);
    match given {
        Some(given) => {
            if given.len() != full_w * full_h {
                return Err(ModelError::Config(format!(
                    "{}: the mask holds {} values, but the photo has {full_w} x {full_h} pixels",
                    names.mask,
                    given.len()
                )));
            }
            if !given.iter().any(|&m| m) {
                return Err(ModelError::EmptyMask {
                    mask: names.mask.clone(),
                    detail: String::new(),
                });
            }
            let mask = resize_mask(given, full_w, full_h, w, h);
            if !mask.iter().any(|&m| m) {
                return Err(ModelError::EmptyMask {
                    mask: names.mask.clone(),
                    detail: format!(
                        "; its cloud covers less than half a pixel of the {w}x{h} working image"
                    ),
                });
            }
            Ok((mask, None, given.to_vec()))
        }
        None => {
            let config = MaskConfig {
                grow: 0,
                ..MaskConfig::default()
            };
            let classes = cloud_mask(&work.codes, w, h, &config).map_err(|e| match e {
                PhotoError::NoCloud { .. } => ModelError::NoCloud {
                    photo: names.photo.clone(),
                },
                source => ModelError::Photo {
                    photo: names.photo.clone(),
                    source,
                },
            })?;
            let mask = classes.cloud();
            if !mask.iter().any(|&m| m) {
                return Err(ModelError::NoCloud {
                    photo: names.photo.clone(),
                });
            }
            let other = classes
                .classes
                .iter()
                .map(|&c| c == PixelClass::Other)
                .collect();
            let photo_mask = resize_mask(&mask, w, h, full_w, full_h);
            Ok((mask, Some(other), photo_mask))
        }
    }
}

/// Refuses a cloud that touches the frame's edge, unless cut clouds are allowed.
fn check_edges(
    mask: &[bool],
    width: usize,
    height: usize,
    allow_cut: bool,
    names: &Names,
) -> Result<(), ModelError> {
    if allow_cut {
        return Ok(());
    }
    let row = |y: usize| (0..width).any(|x| mask[y * width + x]);
    let column = |x: usize| (0..height).any(|y| mask[y * width + x]);
    let touched: Vec<&str> = [
        ("left", column(0)),
        ("top", row(0)),
        ("right", column(width - 1)),
        ("bottom", row(height - 1)),
    ]
    .into_iter()
    .filter(|(_, hit)| *hit)
    .map(|(name, _)| name)
    .collect();
    if touched.is_empty() {
        return Ok(());
    }
    let edges = match touched.as_slice() {
        [one] => (*one).to_owned(),
        [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
        [] => String::new(),
    };
    Err(ModelError::CloudAtEdge {
        photo: names.photo.clone(),
        edges,
    })
}

/// Working pixels per voxel: the cloud's bounding box's longer side spans `resolution` voxels,
/// but a voxel spans at least one pixel (finer than the photo's pixels the shape has no detail).
fn pixels_per_voxel(mask: &[bool], width: usize, resolution: usize) -> f64 {
    let (mut x0, mut x1, mut y0, mut y1) = (usize::MAX, 0, usize::MAX, 0);
    for (p, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = (p % width, p / width);
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    let longer = (x1 - x0 + 1).max(y1 - y0 + 1) as f64;
    (longer / resolution as f64).max(1.0)
}

/// Intersection over union of the pixels whose ray meets `grid` (seen by `camera`) and `mask`.
pub(crate) fn footprint_overlap(grid: &DensityGrid, camera: &Camera, mask: &[bool]) -> f64 {
    let occupancy = Occupancy::new(grid, 4);
    let medium = Medium::new(grid, Some(&occupancy));
    let seen = cloud_pixels(&medium, camera, &ViewConfig::default());
    let both = seen.iter().zip(mask).filter(|(a, b)| **a && **b).count();
    let either = seen.iter().zip(mask).filter(|(a, b)| **a || **b).count();
    if either == 0 {
        0.0
    } else {
        both as f64 / either as f64
    }
}
