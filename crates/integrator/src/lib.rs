//! Single-scattering cloud rendering: paper eq. 1 through the cloud, eq. 4 through the air.
//!
//! The primary things provided by this crate are [`render`], the full-quality renderer for final
//! images and relighting, [`Evaluator`], which renders many parameter sets from precomputed view
//! samples, and [`Params`], the parameters the estimation searches for.
//! [`ray_terms`] splits one ray's integral into the parts that the albedo and the ambient term
//! multiply, which is what makes a search over many parameter sets cheap.
//!
//! For pixel p, with tau the view density depth and tau_s the sun density depth (both kappa-free,
//! from `cloudfit-lightpath`):
//!
//! ```text
//! I_c = I_l * integral_0^T rho e^(-kappa tau) (beta e^(-kappa tau_s) + I_m) dt + I_sky e^(-kappa tau(T))
//! I   = I_c e^(-kappa_s d_c) + (1 - e^(-kappa_s d_c)) I_sky
//! ```
//!
//! Each segment of constant density is integrated exactly (with `exp_m1`, exact for kappa = 0 and
//! kappa = 1e4 alike); the ambient integral telescopes to `(1 - e^(-kappa tau(T))) / kappa`.
//! Radiance is linear RGB.
//!
//! It is not for reading files or searching parameters.
//!
//! ```
//! use cloudfit_atmosphere::Sky;
//! use cloudfit_integrator::{Params, RenderConfig, Setup, render};
//! use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig};
//! use cloudfit_volume::{DensityGrid, Occupancy};
//! use glam::DVec3;
//!
//! let grid = DensityGrid::new([4, 4, 4], vec![0.5; 64])?;
//! let occupancy = Occupancy::new(&grid, 2);
//! let medium = Medium::new(&grid, Some(&occupancy));
//! let sun_depth = SunDepth::new(&medium, DVec3::Y, &SunDepthConfig::default())?;
//! let camera = Camera::new(DVec3::new(2.0, 2.0, -10.0), DVec3::new(2.0, 2.0, 0.0), DVec3::Y, 40.0, 8, 8)?;
//! let sky = Sky::Constant([0.3, 0.5, 0.85]);
//! let setup = Setup { medium: &medium, sun_depth: &sun_depth, camera: &camera,
//!                     sun_color: [1.0, 0.97, 0.92], sky: &sky, air_distance: 1.0 };
//! let params = Params { extinction: 0.4, albedo: 0.6, ambient: 0.2, air_extinction: [0.1, 0.2, 0.3] };
//! let image = render(&setup, &params, &RenderConfig::default())?;
//! assert!(image.cloud[4 * 8 + 4] && !image.cloud[0]);
//! assert_eq!(image.pixels[0], [0.3, 0.5, 0.85]); // a sky pixel is the sky
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod error;
mod evaluator;
mod params;
mod render;
mod segment;

pub use error::IntegratorError;
pub use evaluator::{
    CloudTerms, EARLY_EXIT_TRANSMITTANCE, Evaluator, EvaluatorConfig, MAX_PANEL_NODES, PANEL_NODES,
    PANEL_RATIO, TermPanel, seen_through_air,
};
pub use params::Params;
pub use render::{
    DARK_TRANSMITTANCE, DIM_TRANSMITTANCE, Image, RENDER_EXIT_TRANSMITTANCE, RayTerms,
    RenderConfig, Setup, ray_terms, render, render_samples,
};
pub use segment::{ambient_and_transmittance, attenuated_mass, sun_segment};
