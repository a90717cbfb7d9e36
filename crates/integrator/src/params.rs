//! The rendering parameters that cloudfit estimates.

use serde::{Deserialize, Serialize};

/// The parameters of paper eq. 1 and 4 that the estimation searches for; `params.json` holds
/// exactly these keys.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Extinction per unit density per unit length (kappa).
    pub extinction: f64,
    /// Scattering per unit density, not multiplied by the extinction (beta).
    pub albedo: f64,
    /// Constant multiple-scattering term (I_m).
    pub ambient: f64,
    /// Extinction of the air between camera and cloud per RGB channel (kappa_s(lambda)).
    pub air_extinction: [f64; 3],
}

impl Params {
    /// Checks that every value is finite and non-negative, naming the first that is not.
    ///
    /// # Errors
    /// A message naming the key and its value.
    pub fn validate(&self) -> Result<(), String> {
        let named = [
            ("extinction", self.extinction),
            ("albedo", self.albedo),
            ("ambient", self.ambient),
            ("air_extinction[0]", self.air_extinction[0]),
            ("air_extinction[1]", self.air_extinction[1]),
            ("air_extinction[2]", self.air_extinction[2]),
        ];
        for (name, value) in named {
            if !(value.is_finite() && value >= 0.0) {
                return Err(format!("{name} = {value}: must be finite and >= 0"));
            }
        }
        Ok(())
    }
}
