//! The air between the camera and the cloud (paper eq. 4), the sky models, and the sky and cloud
//! mask of a photograph.
//!
//! The primary things provided by this crate are [`Sky`], the radiance behind each pixel, and
//! [`through_air`], eq. 4: the cloud's radiance attenuated by uniform haze plus the haze's own
//! in-scattered light, which the paper takes to be the sky's radiance. The [`photo`] module finds
//! the cloud in a photograph and fills in the sky behind it: [`cloud_mask`] sorts its pixels into
//! sky, cloud and neither, [`fill_sky`] fills a region smoothly from the pixels around it, and
//! [`sky_from_photo`] returns the sky behind the cloud as a [`Sky::Image`].
//!
//! It is not for the cloud's own light transport (that is `cloudfit-integrator`) and it reads no
//! files: images come in as plain pixel buffers.
//!
//! Conventions: radiance is linear RGB; pixel `(x, y)` has `y = 0` at the top and buffers are row
//! major (`y * width + x`).
//!
//! ```
//! use cloudfit_atmosphere::{Sky, through_air};
//! use glam::DVec3;
//!
//! let sky = Sky::Gradient { zenith: [0.2, 0.4, 0.9], horizon: [0.8, 0.9, 1.0] };
//! let up = sky.radiance(0, 0, DVec3::Y);
//! assert!((up[0] - 0.2).abs() < 1e-12 && (up[2] - 0.9).abs() < 1e-12);
//! // With no haze the cloud is seen as it is; with thick haze only the sky remains.
//! assert_eq!(through_air(0.7, 0.3, 0.0, 1.0), 0.7);
//! assert!((through_air(0.7, 0.3, 50.0, 1.0) - 0.3).abs() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

use glam::DVec3;

pub mod photo;

pub use photo::{
    ClassCounts, CloudMask, MaskConfig, PhotoError, PixelClass, cloud_mask, fill_sky,
    fill_sky_along, sky_from_photo,
};

/// The sky's linear RGB radiance behind each pixel (the paper's I_sky(p, lambda)).
#[derive(Clone, Debug, PartialEq)]
pub enum Sky {
    /// The same radiance in every direction.
    Constant([f64; 3]),
    /// `horizon + (zenith - horizon) * max(direction.y, 0)` for the pixel's unit ray direction.
    Gradient {
        /// Radiance straight up.
        zenith: [f64; 3],
        /// Radiance at and below the horizon.
        horizon: [f64; 3],
    },
    /// A radiance per pixel, row major, for example the sky filled in behind a photo's cloud.
    Image {
        /// Image width in pixels.
        width: usize,
        /// Image height in pixels.
        height: usize,
        /// `width * height` linear RGB values, row major.
        radiance: Vec<[f32; 3]>,
    },
}

impl Sky {
    /// The sky radiance behind pixel `(x, y)` whose unit ray direction is `direction`.
    ///
    /// # Panics
    /// For [`Sky::Image`], when `(x, y)` lies outside the image.
    #[inline]
    pub fn radiance(&self, x: usize, y: usize, direction: DVec3) -> [f64; 3] {
        match self {
            Sky::Constant(color) => *color,
            Sky::Gradient { zenith, horizon } => {
                let up = direction.y.max(0.0);
                [0, 1, 2].map(|c| horizon[c] + (zenith[c] - horizon[c]) * up)
            }
            Sky::Image {
                width, radiance, ..
            } => radiance[y * width + x].map(f64::from),
        }
    }

    /// Whether the radiance depends on the pixel (an image) rather than only on the direction.
    pub fn is_image(&self) -> bool {
        matches!(self, Sky::Image { .. })
    }
}

/// Paper eq. 4 for one channel: `cloud * e^(-air_extinction * distance) + (1 - e^(-air_extinction
/// * distance)) * sky`.
///
/// `air_extinction` is the haze's extinction kappa_s(lambda) and `distance` the camera-to-cloud
/// distance d_c; both must be `>= 0`. The result lies between `cloud` and `sky`.
#[inline]
pub fn through_air(cloud: f64, sky: f64, air_extinction: f64, distance: f64) -> f64 {
    let transmittance = (-air_extinction * distance).exp();
    sky + (cloud - sky) * transmittance
}

/// The air's transmittance `e^(-air_extinction * distance)` (the weight of the cloud in eq. 4).
#[inline]
pub fn air_transmittance(air_extinction: f64, distance: f64) -> f64 {
    (-air_extinction * distance).exp()
}
