//! Cloud density volumes: the grid type, trilinear sampling, empty-space structure and readers.
//!
//! The primary thing provided by this crate is [`DensityGrid`], a dense grid of finite,
//! non-negative densities (the paper's rho) with an origin and a per-axis voxel size. Around it:
//! [`Occupancy`], a coarse grid of per-block maxima that lets a ray skip empty space exactly;
//! readers and writers for NumPy `.npy`, Mitsuba `.vol` and OpenVDB `.vdb` files ([`read_volume`]
//! and [`write_volume`] pick by extension); and seeded generators of clouds, [`procedural::cumulus`] and a broken
//! stratocumulus layer, [`procedural::stratocumulus`].
//!
//! It is not a renderer and knows nothing of cameras, light or parameters.
//!
//! Conventions (fixed for the whole workspace): world space is right-handed with y up, lengths in
//! world units. A grid of `nx x ny x nz` voxels with voxel size `h` and origin `o` covers
//! `[o, o + h * (nx, ny, nz)]`; voxel `(i, j, k)` has its centre at `o + h * (i + 0.5, j + 0.5,
//! k + 0.5)`. The density at a point is the trilinear interpolation of the eight nearest centres,
//! where a centre outside the grid counts as 0; outside the grid's box the density is 0.
//!
//! ```
//! use cloudfit_volume::{DensityGrid, Occupancy};
//! use glam::DVec3;
//!
//! let grid = DensityGrid::from_fn([4, 4, 4], |i, _, _| if i == 1 { 2.0 } else { 0.0 })?;
//! assert_eq!(grid.sample(DVec3::new(1.5, 2.0, 2.0)), 2.0); // voxel (1, j, k)'s centre plane
//! assert_eq!(grid.sample(DVec3::new(2.0, 2.0, 2.0)), 1.0); // halfway to an empty centre
//! let occupancy = Occupancy::new(&grid, 2);
//! assert!(occupancy.max_density(0, 0, 0) > 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod aabb;
mod error;
mod grid;
mod occupancy;

pub use aabb::Aabb;
pub use error::VolumeError;
pub use grid::{DensityGrid, GridStats, MAX_VOXELS, VoxelBox, checked_voxel_count, trilinear};
pub use occupancy::Occupancy;
mod io;
pub mod npy;
pub mod procedural;
pub mod vdb;
pub mod vol;

pub use io::{read_volume, write_volume};
