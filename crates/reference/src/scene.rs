//! What a reference render is made of: the scene, the parameters and the accuracy settings.

use cloudfit_volume::DensityGrid;
use glam::DVec3;

use crate::error::{finite_vector, non_negative, non_negative_rgb};
use crate::{MAX_GAUSS_ORDER, ReferenceCamera, ReferenceError};

/// The sky radiance I_sky behind the cloud, a function of the ray's unit direction only.
#[derive(Clone, Debug, PartialEq)]
pub enum ReferenceSky {
    /// The same linear RGB radiance in every direction.
    Constant([f64; 3]),
    /// `horizon + (zenith - horizon) * max(direction.y, 0)`.
    Gradient {
        /// Radiance straight up.
        zenith: [f64; 3],
        /// Radiance at and below the horizon.
        horizon: [f64; 3],
    },
}

impl ReferenceSky {
    /// The radiance seen along the unit direction `direction`.
    #[inline]
    pub fn radiance(&self, direction: DVec3) -> [f64; 3] {
        match self {
            Self::Constant(color) => *color,
            Self::Gradient { zenith, horizon } => {
                let up = direction.y.max(0.0);
                [0, 1, 2].map(|c| horizon[c] + (zenith[c] - horizon[c]) * up)
            }
        }
    }

    fn validate(&self) -> Result<(), ReferenceError> {
        match self {
            Self::Constant(color) => non_negative_rgb("sky.color", *color),
            Self::Gradient { zenith, horizon } => {
                non_negative_rgb("sky.zenith", *zenith)?;
                non_negative_rgb("sky.horizon", *horizon)
            }
        }
    }
}

/// Everything a reference render needs besides the parameters.
#[derive(Clone, Debug)]
pub struct ReferenceScene<'a> {
    /// The cloud's density rho (read for its values, size and place only).
    pub grid: &'a DensityGrid,
    /// The camera.
    pub camera: ReferenceCamera,
    /// Direction from the scene toward the sun (normalised by the renderer).
    pub sun_direction: DVec3,
    /// Linear RGB sun radiance I_l, the isotropic phase function folded in.
    pub sun_color: [f64; 3],
    /// The sky I_sky.
    pub sky: ReferenceSky,
    /// Camera-to-cloud distance d_c of the air term.
    pub air_distance: f64,
}

impl ReferenceScene<'_> {
    /// Checks the camera, light, sky and distance (the grid is checked when its lattice is
    /// built).
    ///
    /// # Errors
    /// The errors of [`ReferenceCamera::validate`]; [`ReferenceError::Value`] for a zero or
    /// non-finite sun direction, or a negative or non-finite colour or distance.
    pub fn validate(&self) -> Result<(), ReferenceError> {
        self.camera.validate()?;
        finite_vector("scene.sun_direction", self.sun_direction)?;
        if self.sun_direction.length() == 0.0 {
            return Err(ReferenceError::Value {
                field: "scene.sun_direction",
                value: self.sun_direction.to_string(),
                requirement: "non-zero",
            });
        }
        non_negative_rgb("scene.sun_color", self.sun_color)?;
        self.sky.validate()?;
        non_negative("scene.air_distance", self.air_distance)
    }
}

/// The rendering parameters of the model (the same four as the estimator's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceParams {
    /// Extinction kappa per unit density and world length.
    pub extinction: f64,
    /// Albedo beta: the weight of the sun term (not multiplied by kappa).
    pub albedo: f64,
    /// Ambient term I_m, the light scattered in from everywhere but the sun.
    pub ambient: f64,
    /// Extinction of the air kappa_s per RGB channel, per unit of `air_distance`.
    pub air_extinction: [f64; 3],
}

impl ReferenceParams {
    /// Checks that every parameter is finite and `>= 0`.
    ///
    /// # Errors
    /// [`ReferenceError::Value`] naming the first parameter that is not.
    pub fn validate(&self) -> Result<(), ReferenceError> {
        non_negative("params.extinction", self.extinction)?;
        non_negative("params.albedo", self.albedo)?;
        non_negative("params.ambient", self.ambient)?;
        non_negative_rgb("params.air_extinction", self.air_extinction)
    }
}

/// The reference renderer's accuracy settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceConfig {
    /// Sub-pixel rays per pixel side: `subpixels^2` rays at the centres of a regular grid of
    /// sub-cells, averaged with equal weights (a box filter). 1 to [`MAX_SUBPIXELS`]; default 4.
    pub subpixels: usize,
    /// Gauss-Legendre nodes per piece of the scattering integral along a view ray. 1 to
    /// [`MAX_GAUSS_ORDER`]; default 4.
    pub gauss_order: usize,
    /// Longest piece of the scattering integral, in voxel lengths (lattice units): a cell's
    /// stretch of view ray longer than this is cut into equal pieces. At least
    /// [`MIN_PIECE_VOXELS`]; default 0.5.
    pub max_piece_voxels: f64,
}

/// The most sub-pixel rays per pixel side.
pub const MAX_SUBPIXELS: usize = 64;

/// The shortest [`ReferenceConfig::max_piece_voxels`]: it bounds the work of one cell.
pub const MIN_PIECE_VOXELS: f64 = 0.01;

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self {
            subpixels: 4,
            gauss_order: 4,
            max_piece_voxels: 0.5,
        }
    }
}

impl ReferenceConfig {
    /// Checks the ranges given in the fields' docs.
    ///
    /// # Errors
    /// [`ReferenceError::Value`] naming the field out of its range.
    pub fn validate(&self) -> Result<(), ReferenceError> {
        if !(1..=MAX_SUBPIXELS).contains(&self.subpixels) {
            return Err(ReferenceError::Value {
                field: "config.subpixels",
                value: self.subpixels.to_string(),
                requirement: "between 1 and MAX_SUBPIXELS (64)",
            });
        }
        if !(1..=MAX_GAUSS_ORDER).contains(&self.gauss_order) {
            return Err(ReferenceError::Value {
                field: "config.gauss_order",
                value: self.gauss_order.to_string(),
                requirement: "between 1 and MAX_GAUSS_ORDER (32)",
            });
        }
        if !(self.max_piece_voxels.is_finite() && self.max_piece_voxels >= MIN_PIECE_VOXELS) {
            return Err(ReferenceError::Value {
                field: "config.max_piece_voxels",
                value: self.max_piece_voxels.to_string(),
                requirement: "finite and at least MIN_PIECE_VOXELS (0.01)",
            });
        }
        Ok(())
    }
}
