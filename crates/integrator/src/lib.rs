//! Single-scattering cloud rendering (paper eq. 1-4).
#![deny(missing_docs)]

mod params;
pub use params::Params;
