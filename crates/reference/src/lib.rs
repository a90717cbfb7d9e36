//! An independent, slow and careful renderer of the cloud model, for validation photos.
//!
//! The primary thing provided by this crate is [`render`]: the image of a density grid under the
//! single-scattering model that cloudfit estimates the parameters of, computed by code that shares
//! nothing with the estimator's renderer (no sun-depth lattice, no cached or interpolated sun
//! depths, no early ray exit, no empty-space structure, its own camera, cell walk and trilinear
//! evaluation). A photo rendered here and estimated back tests the estimator's approximations
//! instead of repeating them. [`ReferenceRenderer::trace`] gives one ray's integrals, and
//! [`ReferenceVolume`] the density and its depth along a ray, for tests against closed forms.
//!
//! It is not for speed or for production renders: every sub-pixel ray is marched through the
//! whole box, and every quadrature node walks to the sun again.
//!
//! # The model
//! Per RGB channel, with rho the density, kappa the extinction, beta the albedo, I_m the ambient
//! term, I_l the sun colour, I_sky the sky, kappa_s the air's extinction and d_c the air distance,
//! along a view ray `x(t)` that leaves the grid's box at `t = T`:
//!
//! ```text
//! tau(t)   = integral_0^t rho(x(t')) dt'                       (density depth along the view ray)
//! tau_s(x) = integral_0^inf rho(x + s * sun) ds                (toward the sun, to the box's face)
//! I_c = I_l * integral_0^T rho e^(-kappa tau(t)) (beta e^(-kappa tau_s(x(t))) + I_m) dt
//!       + I_sky e^(-kappa tau(T))
//! I   = I_c e^(-kappa_s d_c) + (1 - e^(-kappa_s d_c)) I_sky
//! ```
//!
//! The phase function is isotropic and folded into I_l; beta is not multiplied by kappa.
//!
//! # Conventions
//! World space is right-handed with y up. A grid of `nx x ny x nz` voxels of size `h` (per axis)
//! at origin `o` spans the box `[o, o + h * (nx, ny, nz)]`. Voxel `(i, j, k)` is the value at the
//! point `o + h * (i + 0.5, j + 0.5, k + 0.5)` and sits at index `(i * ny + j) * nz + k` of the
//! grid's data (x slowest). Between these centres the density is trilinear; centres outside the
//! grid are 0, so within half a voxel of a face the density falls linearly toward 0 and at the
//! face itself it is half the edge voxel's value; beyond the box it is 0.
//!
//! The camera is a pinhole (see [`ReferenceCamera`]); `sun_direction` points from the cloud
//! toward the sun; the sky is a constant or a gradient in the ray's direction, evaluated for each
//! sub-pixel ray. A ray meets the cloud when its tau(T) is above 0. Radiance is linear RGB.
//!
//! # Method
//! Each pixel is the plain mean of `subpixels x subpixels` rays through the centres of its
//! sub-cells (a box filter over its area). Along a ray a 3D DDA walks the cells of the lattice
//! of centres; in a cell the density is a cubic in the ray parameter, integrated exactly for tau.
//! The scattering integral is summed by Gauss-Legendre on pieces of each cell's stretch, and at
//! every node with density tau_s is a fresh walk to the box's face, each cell's piece integrated
//! exactly. Everything is f64; rows run in parallel and each pixel depends on nothing else, so
//! the image is the same on any number of threads.
//!
//! ```
//! use cloudfit_reference::{
//!     ReferenceCamera, ReferenceConfig, ReferenceParams, ReferenceScene, ReferenceSky, render,
//! };
//! use cloudfit_volume::DensityGrid;
//! use glam::DVec3;
//!
//! let grid = DensityGrid::new([4, 4, 4], vec![0.5; 64])?;
//! let camera = ReferenceCamera {
//!     position: DVec3::new(2.0, 2.0, -10.0),
//!     look_at: DVec3::new(2.0, 2.0, 0.0),
//!     up: DVec3::Y,
//!     fov_y_deg: 40.0,
//!     width: 8,
//!     height: 8,
//! };
//! let scene = ReferenceScene {
//!     grid: &grid,
//!     camera,
//!     sun_direction: DVec3::new(0.3, 1.0, -0.2),
//!     sun_color: [1.0, 0.97, 0.92],
//!     sky: ReferenceSky::Constant([0.3, 0.5, 0.85]),
//!     air_distance: 1.0,
//! };
//! let params = ReferenceParams {
//!     extinction: 0.4,
//!     albedo: 0.6,
//!     ambient: 0.2,
//!     air_extinction: [0.0; 3],
//! };
//! let config = ReferenceConfig { subpixels: 2, ..ReferenceConfig::default() };
//! let image = render(&scene, &params, &config)?;
//! let mask = image.cloud_mask();
//! assert!(mask[4 * 8 + 4] && !mask[0]);
//! assert_eq!(image.radiance[0], [0.3, 0.5, 0.85]); // a pixel beside the cloud shows the sky
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod camera;
mod error;
mod quadrature;
mod render;
mod scene;
mod volume;

pub use camera::ReferenceCamera;
pub use error::ReferenceError;
pub use quadrature::{GaussLegendre, MAX_GAUSS_ORDER};
pub use render::{
    MAX_PIXELS, MAX_RAYS, RayIntegrals, ReferenceImage, ReferenceRenderer, render,
    render_with_progress,
};
pub use scene::{
    MAX_SUBPIXELS, MIN_PIECE_VOXELS, ReferenceConfig, ReferenceParams, ReferenceScene, ReferenceSky,
};
pub use volume::ReferenceVolume;
