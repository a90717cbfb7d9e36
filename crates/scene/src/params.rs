//! The parameters file (`params.json`).

use std::path::Path;

use cloudfit_integrator::Params;
use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::SceneError;
use crate::de::{self, Check, Number, Triple};

/// `params.json` as written (docs/CONVENTIONS.md section 9), before its ranges are checked.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamsFile {
    extinction: Number,
    albedo: Number,
    ambient: Number,
    air_extinction: Triple,
    #[serde(default, deserialize_with = "de::present")]
    sun_direction: Option<Triple>,
}

/// Reads a params file: `{"extinction": .., "albedo": .., "ambient": .., "air_extinction": [r, g,
/// b]}` and optionally `"sun_direction": [x, y, z]` (written when the sun's direction was
/// estimated; returned normalised).
///
/// # Errors
/// A [`SceneError`] naming the file: unreadable, invalid JSON, an unknown or missing key, a wrong
/// type, or a value that `Params::validate` refuses (negative or not finite).
pub fn load_params(path: &Path) -> Result<(Params, Option<DVec3>), SceneError> {
    parse_params(&de::read_text(path)?, path)
}

/// Parses params JSON (see [`load_params`]); `path_for_errors` names the file in errors.
///
/// # Errors
/// As [`load_params`].
pub fn parse_params(
    json_text: &str,
    path_for_errors: &Path,
) -> Result<(Params, Option<DVec3>), SceneError> {
    let file: ParamsFile = de::from_json(json_text, path_for_errors)?;
    let params = Params {
        extinction: file.extinction.0,
        albedo: file.albedo.0,
        ambient: file.ambient.0,
        air_extinction: file.air_extinction.0,
    };
    params
        .validate()
        .map_err(|message| SceneError::InvalidParams {
            path: path_for_errors.to_path_buf(),
            message,
        })?;
    let check = Check {
        file: path_for_errors,
    };
    let sun_direction = file
        .sun_direction
        .map(|direction| check.direction("sun_direction", direction))
        .transpose()?;
    Ok((params, sun_direction))
}

/// Writes a params file whole: the keys `extinction`, `albedo`, `ambient`, `air_extinction` in
/// that order, then `sun_direction` only when given.
///
/// # Errors
/// [`SceneError::InvalidParams`] when `params` fails `Params::validate`;
/// [`SceneError::InvalidValue`] for a zero or non-finite sun direction; [`SceneError::Io`] when
/// writing fails.
pub fn write_params(
    path: &Path,
    params: &Params,
    sun_direction: Option<DVec3>,
) -> Result<(), SceneError> {
    params
        .validate()
        .map_err(|message| SceneError::InvalidParams {
            path: path.to_path_buf(),
            message,
        })?;
    if let Some(direction) = sun_direction
        && !(direction.is_finite() && direction.length() > 0.0)
    {
        return Err(SceneError::InvalidValue {
            path: path.to_path_buf(),
            field: "sun_direction".into(),
            message: format!("{direction} is not a usable direction"),
        });
    }
    let out = ParamsOut {
        extinction: params.extinction,
        albedo: params.albedo,
        ambient: params.ambient,
        air_extinction: params.air_extinction,
        sun_direction: sun_direction.map(|d| d.normalize().to_array()),
    };
    crate::write_json(path, &out)
}

#[derive(Serialize)]
struct ParamsOut {
    extinction: f64,
    albedo: f64,
    ambient: f64,
    air_extinction: [f64; 3],
    #[serde(skip_serializing_if = "Option::is_none")]
    sun_direction: Option<[f64; 3]>,
}
