//! The parameter-free part of a cloud's light paths, computed once per scene.
//!
//! The paper's key speed-up (section 5): the view density depth tau(t) and the sun density depth
//! tau_s(t) do not depend on any rendering parameter, because the extinction kappa multiplies
//! them. This crate computes them once. The primary things it provides are [`SunDepth`], tau_s
//! everywhere in the cloud for one sun direction, and [`ViewSamples`], each pixel's samples along
//! its view ray for one [`Camera`]. [`Medium`] marches rays through a
//! [`cloudfit_volume::DensityGrid`], skipping empty space with its
//! [`cloudfit_volume::Occupancy`].
//!
//! It is not a renderer: it knows no extinction, albedo or colour (see `cloudfit-integrator`).
//!
//! Conventions: world space right-handed, y up; directions are unit vectors; the sun direction
//! points from the scene toward the sun; pixel `(x, y)` has `y = 0` at the top.
//!
//! ```
//! use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig, ViewConfig, ViewSamples};
//! use cloudfit_volume::{DensityGrid, Occupancy};
//! use glam::DVec3;
//!
//! // A 4^3 box of density 1, seen head-on along +z, lit from behind the camera.
//! let grid = DensityGrid::new([4, 4, 4], vec![1.0; 64])?;
//! let occupancy = Occupancy::new(&grid, 2);
//! let medium = Medium::new(&grid, Some(&occupancy));
//! let sun = SunDepth::new(&medium, DVec3::NEG_Z, &SunDepthConfig::default())?;
//! let camera = Camera::new(DVec3::new(2.0, 2.0, -10.0), DVec3::new(2.0, 2.0, 0.0), DVec3::Y, 5.0, 3, 3)?;
//! let samples = ViewSamples::new(&medium, &camera, &sun, &ViewConfig::default())?;
//! // The central pixel crosses the whole box: density depth 4 (the face fades over half a voxel).
//! let centre = samples.cloud_pixels().iter().position(|&p| p == 4).unwrap();
//! assert!((samples.view_depths()[centre] - 3.75).abs() < 1e-3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod camera;
mod cells;
mod error;
mod march;
mod sun;
mod view;

pub use camera::Camera;
pub use error::LightpathError;
pub use march::{CellPiece, GAUSS3, Medium, Segment, line_density_depth};
pub use sun::{SunDepth, SunDepthConfig, SunDepthCursor};
pub use view::{
    CLOUD_DEPTH_THRESHOLD, ViewConfig, ViewPaths, ViewSample, ViewSamples, cloud_pixels,
};
