//! The scene file (`scene.json`): the volume, camera, sun, sky and air of one job.

use std::path::{Path, PathBuf};

use cloudfit_atmosphere::Sky;
use cloudfit_volume::{DensityGrid, read_volume};
use glam::DVec3;
use serde::de::{self as serde_de, Deserializer, MapAccess, Visitor, value::MapAccessDeserializer};
use serde::{Deserialize, Serialize};

use crate::de::{self, Check, Count, Number, Object, Triple, VoxelSize};
use crate::{MAX_PIXELS, SceneError, output};

/// Relative aspect-ratio difference above which a camera size and a photo size disagree.
const ASPECT_TOLERANCE: f64 = 1e-3;

/// `|forward x up|` (both unit) below which `up` counts as parallel to the view direction.
const PARALLEL_TOLERANCE: f64 = 1e-6;

/// A scene file parsed and checked, its volume not yet loaded.
///
/// Parsing needs no file system ([`parse_scene`]), so the JSON part can be tested and fuzzed on
/// its own; [`SceneFile::load`] then reads the volume.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneFile {
    /// The scene file, named in errors.
    pub path: PathBuf,
    /// The folder that relative paths in the file start from (the scene file's folder).
    pub base_dir: PathBuf,
    /// The `volume` object.
    pub volume: VolumeSpec,
    /// The `camera` object.
    pub camera: CameraSpec,
    /// The `sun` object.
    pub sun: SunSpec,
    /// The `sky` value.
    pub sky: SkySpec,
    /// `atmosphere.distance`, the camera-to-cloud distance d_c of paper eq. 4 (default 1.0).
    pub atmosphere_distance: f64,
    /// The `ranges` object: the ranges the estimate searches, each `[min, max]` (left out: the
    /// estimate's defaults).
    pub ranges: RangesSpec,
}

/// The `ranges` object: `[min, max]` per parameter, each optional. A volume with another
/// voxel size or density scale than the paper's needs another extinction range.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RangesSpec {
    /// `extinction`.
    pub extinction: Option<[f64; 2]>,
    /// `albedo`.
    pub albedo: Option<[f64; 2]>,
    /// `ambient`.
    pub ambient: Option<[f64; 2]>,
    /// `air_extinction`, for every channel.
    pub air_extinction: Option<[f64; 2]>,
}

/// The `volume` object: which file holds the density grid and how to place it.
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeSpec {
    /// `path`, as written: relative to the scene file's folder unless absolute.
    pub path: PathBuf,
    /// `grid`: the name of the grid to read from a file holding several (OpenVDB).
    pub grid: Option<String>,
    /// `voxel_size` (a number `h` is read as `[h, h, h]`); replaces the file's voxel size.
    pub voxel_size: Option<DVec3>,
    /// `origin`: the grid's minimum corner; replaces the file's.
    pub origin: Option<DVec3>,
    /// `density_scale`, multiplying every density (default 1.0).
    pub density_scale: f64,
}

/// The `camera` object: a pinhole camera (docs/CONVENTIONS.md section 3).
#[derive(Clone, Debug, PartialEq)]
pub struct CameraSpec {
    /// `position`: the pinhole, in world units.
    pub position: DVec3,
    /// `look_at`: a point the camera looks at (never equal to `position`).
    pub look_at: DVec3,
    /// `up`: the up hint (default `[0, 1, 0]`), never parallel to the view direction; not
    /// normalised.
    pub up: DVec3,
    /// `fov_y_deg`: the vertical field of view in degrees, in `(0, 180)`.
    pub fov_y_deg: f64,
    /// `width` in pixels; may be left out when a photo gives the size.
    pub width: Option<usize>,
    /// `height` in pixels; may be left out when a photo gives the size.
    pub height: Option<usize>,
}

/// The `sun` object: the paper's I_l and the direction it comes from.
#[derive(Clone, Debug, PartialEq)]
pub struct SunSpec {
    /// Unit vector from the scene toward the sun; `None` when the sun's direction is to be
    /// estimated. Written as `"direction": [x, y, z]` (normalised on load) or as
    /// `"azimuth_deg"` and `"elevation_deg"`, see [`sun_direction_from_angles`].
    pub direction: Option<DVec3>,
    /// `color`: the sun's linear RGB radiance.
    pub color: [f64; 3],
}

/// The `sky` value: the radiance behind the cloud.
#[derive(Clone, Debug, PartialEq)]
pub enum SkySpec {
    /// `{"color": [r, g, b]}`: the same linear radiance in every direction.
    Constant([f64; 3]),
    /// `{"gradient": {"zenith": [..], "horizon": [..]}}`: `horizon + (zenith - horizon) *
    /// max(dir.y, 0)`.
    Gradient {
        /// Radiance straight up.
        zenith: [f64; 3],
        /// Radiance at and below the horizon.
        horizon: [f64; 3],
    },
    /// `"photo"`: the sky is estimated from the photo behind the cloud.
    Photo,
}

impl SkySpec {
    /// The sky model for the renderer, or `None` for [`SkySpec::Photo`] (whose sky comes from the
    /// photo).
    pub fn to_sky(&self) -> Option<Sky> {
        match *self {
            SkySpec::Constant(color) => Some(Sky::Constant(color)),
            SkySpec::Gradient { zenith, horizon } => Some(Sky::Gradient { zenith, horizon }),
            SkySpec::Photo => None,
        }
    }
}

/// A scene with its volume loaded and placed.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene file.
    pub path: PathBuf,
    /// The density grid, with the scene's `origin`, `voxel_size` and `density_scale` applied.
    pub volume: DensityGrid,
    /// The volume file, resolved against the scene file's folder.
    pub volume_path: PathBuf,
    /// The camera.
    pub camera: CameraSpec,
    /// The sun.
    pub sun: SunSpec,
    /// The sky.
    pub sky: SkySpec,
    /// The camera-to-cloud distance d_c of paper eq. 4.
    pub atmosphere_distance: f64,
    /// The ranges the estimate searches, where the scene gives them.
    pub ranges: RangesSpec,
}

impl Scene {
    /// [`CameraSpec::resolve_size`], with the scene file named in the error.
    ///
    /// # Errors
    /// As [`CameraSpec::resolve_size`].
    pub fn resolve_size(
        &self,
        photo_size: Option<(u32, u32)>,
    ) -> Result<(usize, usize), SceneError> {
        with_scene_path(self.camera.resolve_size(photo_size), &self.path)
    }
}

/// The unit vector toward the sun for an azimuth and an elevation in degrees:
/// `(cos(el) sin(az), sin(el), cos(el) cos(az))`.
///
/// Azimuth 0 looks toward +z, azimuth 90 toward +x; elevation 0 is the horizon, 90 straight up.
pub fn sun_direction_from_angles(azimuth_deg: f64, elevation_deg: f64) -> DVec3 {
    let (sin_az, cos_az) = azimuth_deg.to_radians().sin_cos();
    let (sin_el, cos_el) = elevation_deg.to_radians().sin_cos();
    DVec3::new(cos_el * sin_az, sin_el, cos_el * cos_az)
}

impl CameraSpec {
    /// The render size in pixels, `(width, height)`.
    ///
    /// Without a photo the camera must give both `width` and `height`. With one the photo's size
    /// wins; a camera `width` x `height` of the same aspect ratio (relative difference <= 1e-3) is
    /// accepted and overridden, one of another aspect ratio is an error.
    ///
    /// # Errors
    /// [`SceneError::ImageSize`] naming both sizes, or what is missing.
    pub fn resolve_size(
        &self,
        photo_size: Option<(u32, u32)>,
    ) -> Result<(usize, usize), SceneError> {
        let error = |message: String| SceneError::ImageSize {
            scene: None,
            message,
        };
        let Some((photo_width, photo_height)) = photo_size else {
            return match (self.width, self.height) {
                (Some(width), Some(height)) => Ok((width, height)),
                (width, height) => {
                    let missing: Vec<&str> = [("camera.width", width), ("camera.height", height)]
                        .into_iter()
                        .filter(|(_, value)| value.is_none())
                        .map(|(name, _)| name)
                        .collect();
                    Err(error(format!(
                        "{} missing: without a photo the camera must give the image size",
                        missing.join(" and ")
                    )))
                }
            };
        };
        if photo_width == 0 || photo_height == 0 {
            return Err(error(format!(
                "the photo's size {photo_width}x{photo_height} has no pixels"
            )));
        }
        let (photo_width, photo_height) = (photo_width as usize, photo_height as usize);
        if let (Some(width), Some(height)) = (self.width, self.height) {
            let photo_aspect = photo_width as f64 / photo_height as f64;
            let camera_aspect = width as f64 / height as f64;
            if ((camera_aspect - photo_aspect) / photo_aspect).abs() > ASPECT_TOLERANCE {
                return Err(error(format!(
                    "camera.width x camera.height is {width}x{height} (aspect {camera_aspect:.4}) \
                     but the photo is {photo_width}x{photo_height} (aspect {photo_aspect:.4}); \
                     give the photo's aspect ratio or leave width and height out"
                )));
            }
        }
        Ok((photo_width, photo_height))
    }

    /// The unit view direction, from `position` toward `look_at`.
    pub fn forward(&self) -> DVec3 {
        (self.look_at - self.position).normalize()
    }
}

impl SceneFile {
    /// The volume file: [`VolumeSpec::path`] resolved against [`SceneFile::base_dir`].
    pub fn volume_path(&self) -> PathBuf {
        self.base_dir.join(&self.volume.path)
    }

    /// Reads the volume file and applies the scene's overrides (see [`SceneFile::place_volume`]).
    ///
    /// # Errors
    /// [`SceneError::Volume`] naming the scene and the volume file.
    pub fn load_volume(&self) -> Result<DensityGrid, SceneError> {
        let volume_path = self.volume_path();
        let grid = read_volume(&volume_path, self.volume.grid.as_deref()).map_err(|error| {
            SceneError::Volume {
                scene: self.path.clone(),
                volume: volume_path.clone(),
                error,
            }
        })?;
        self.place_volume(grid)
    }

    /// Applies the scene's overrides to a grid as its file gave it: `origin` and `voxel_size` each
    /// replace that part of the grid's transform (the part not given stays as the file says;
    /// with neither the file's own transform, which for `.npy` is origin 0 and voxel size 1), and
    /// `density_scale` multiplies every density.
    ///
    /// # Errors
    /// [`SceneError::Volume`] when the scaled densities overflow f32.
    pub fn place_volume(&self, grid: DensityGrid) -> Result<DensityGrid, SceneError> {
        let volume_error = |error| SceneError::Volume {
            scene: self.path.clone(),
            volume: self.volume_path(),
            error,
        };
        let origin = self.volume.origin.unwrap_or_else(|| grid.origin());
        let voxel_size = self.volume.voxel_size.unwrap_or_else(|| grid.voxel_size());
        let mut grid = grid
            .with_transform(origin, voxel_size)
            .map_err(volume_error)?;
        if self.volume.density_scale != 1.0 {
            grid.scale_densities(self.volume.density_scale as f32)
                .map_err(volume_error)?;
        }
        Ok(grid)
    }

    /// The loaded scene around `grid`, a grid as its file gave it (the overrides are applied
    /// here). Lets a caller that already holds the grid skip the file.
    ///
    /// # Errors
    /// As [`SceneFile::place_volume`].
    pub fn with_volume(self, grid: DensityGrid) -> Result<Scene, SceneError> {
        let volume = self.place_volume(grid)?;
        let volume_path = self.volume_path();
        Ok(Scene {
            path: self.path,
            volume,
            volume_path,
            camera: self.camera,
            sun: self.sun,
            sky: self.sky,
            atmosphere_distance: self.atmosphere_distance,
            ranges: self.ranges,
        })
    }

    /// Reads the volume and returns the loaded scene.
    ///
    /// # Errors
    /// As [`SceneFile::load_volume`].
    pub fn load(self) -> Result<Scene, SceneError> {
        let grid = self.load_volume()?;
        let volume_path = self.volume_path();
        Ok(Scene {
            path: self.path,
            volume: grid,
            volume_path,
            camera: self.camera,
            sun: self.sun,
            sky: self.sky,
            atmosphere_distance: self.atmosphere_distance,
            ranges: self.ranges,
        })
    }

    /// [`CameraSpec::resolve_size`], with the scene file named in the error.
    ///
    /// # Errors
    /// As [`CameraSpec::resolve_size`].
    pub fn resolve_size(
        &self,
        photo_size: Option<(u32, u32)>,
    ) -> Result<(usize, usize), SceneError> {
        with_scene_path(self.camera.resolve_size(photo_size), &self.path)
    }

    /// The scene as the JSON text [`write_scene`] writes (pretty, keys in the order of docs/CONVENTIONS.md section 8).
    ///
    /// # Errors
    /// [`SceneError::InvalidValue`] when the volume path is not UTF-8 or a value cannot be
    /// written as JSON (a non-finite number).
    pub fn to_json(&self) -> Result<String, SceneError> {
        let path_text = self
            .volume
            .path
            .to_str()
            .ok_or_else(|| SceneError::InvalidValue {
                path: self.path.clone(),
                field: "volume.path".into(),
                message: format!("{} is not valid UTF-8", self.volume.path.display()),
            })?;
        let out = SceneOut {
            volume: VolumeOut {
                path: path_text,
                grid: self.volume.grid.as_deref(),
                voxel_size: self.volume.voxel_size.map(|h| {
                    if h.x == h.y && h.y == h.z {
                        VoxelSizeOut::Uniform(h.x)
                    } else {
                        VoxelSizeOut::PerAxis(h.to_array())
                    }
                }),
                origin: self.volume.origin.map(|v| v.to_array()),
                density_scale: self.volume.density_scale,
            },
            camera: CameraOut {
                position: self.camera.position.to_array(),
                look_at: self.camera.look_at.to_array(),
                up: self.camera.up.to_array(),
                fov_y_deg: self.camera.fov_y_deg,
                width: self.camera.width,
                height: self.camera.height,
            },
            sun: SunOut {
                direction: self.sun.direction.map(|v| v.to_array()),
                color: self.sun.color,
            },
            sky: match self.sky {
                SkySpec::Constant(color) => SkyOut::Color(color),
                SkySpec::Gradient { zenith, horizon } => SkyOut::Gradient { zenith, horizon },
                SkySpec::Photo => SkyOut::Photo,
            },
            atmosphere: AtmosphereOut {
                distance: self.atmosphere_distance,
            },
            ranges: (self.ranges != RangesSpec::default()).then_some(RangesOut {
                extinction: self.ranges.extinction,
                albedo: self.ranges.albedo,
                ambient: self.ranges.ambient,
                air_extinction: self.ranges.air_extinction,
            }),
        };
        let mut text = serde_json::to_string_pretty(&out).map_err(|error| SceneError::Json {
            path: self.path.clone(),
            error,
        })?;
        text.push('\n');
        Ok(text)
    }
}

fn with_scene_path<T>(result: Result<T, SceneError>, scene: &Path) -> Result<T, SceneError> {
    result.map_err(|error| match error {
        SceneError::ImageSize {
            scene: None,
            message,
        } => SceneError::ImageSize {
            scene: Some(scene.to_path_buf()),
            message,
        },
        other => other,
    })
}

/// Reads a scene file and its volume.
///
/// Relative paths in the file start from the file's folder.
///
/// # Errors
/// A [`SceneError`] naming the scene file (or the volume file) and the problem: unreadable file,
/// invalid JSON, an unknown or missing key, a wrong type or out-of-range value, an unreadable
/// volume.
pub fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    let text = de::read_text(path)?;
    let base_dir = match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    parse_scene(&text, base_dir, path)?.load()
}

/// Parses and checks scene JSON without touching the file system.
///
/// `base_dir` is where relative paths start; `path_for_errors` is the name errors give the file.
///
/// Checks: every key is known, every required key is present, every value has its type and range
/// (finite numbers; `fov_y_deg` in (0, 180); sizes, voxel sizes >= 1 / > 0; colours >= 0; non-zero
/// directions; `position != look_at`; `up` not parallel to the view direction; at most
/// [`MAX_PIXELS`] pixels).
///
/// # Errors
/// A [`SceneError`] naming `path_for_errors`, the key or field, and the problem.
pub fn parse_scene(
    json_text: &str,
    base_dir: &Path,
    path_for_errors: &Path,
) -> Result<SceneFile, SceneError> {
    let file: SceneJson = de::from_json(json_text, path_for_errors)?;
    let check = Check {
        file: path_for_errors,
    };
    let atmosphere_distance = match file.atmosphere.and_then(|Object(a)| a.distance) {
        None => 1.0,
        Some(Number(distance)) => check.non_negative("atmosphere.distance", distance)?,
    };
    let ranges = match file.ranges {
        None => RangesSpec::default(),
        Some(Object(ranges)) => ranges.check(&check)?,
    };
    Ok(SceneFile {
        path: path_for_errors.to_path_buf(),
        base_dir: base_dir.to_path_buf(),
        volume: file.volume.0.check(&check)?,
        camera: file.camera.0.check(&check)?,
        sun: file.sun.0.check(&check)?,
        sky: file.sky.check(&check)?,
        atmosphere_distance,
        ranges,
    })
}

/// Writes a scene file whole (through a temporary file and a rename), after checking that it
/// parses back to the same scene.
///
/// The volume path is written as given in [`VolumeSpec::path`] (relative to the folder of
/// `path` unless absolute); a voxel size with three equal components is written as one number;
/// optional values that are `None` are left out.
///
/// # Errors
/// [`SceneError::InvalidValue`] (naming `path`) when the scene would not load back;
/// [`SceneError::Io`] when writing fails.
pub fn write_scene(path: &Path, scene: &SceneFile) -> Result<(), SceneError> {
    let text = scene.to_json()?;
    // Refuse to write what would not load: the parser holds every rule.
    parse_scene(&text, &scene.base_dir, path)?;
    output::write_bytes(path, text.as_bytes())
}

// `scene.json` as written (docs/CONVENTIONS.md section 8): serde checks the keys and the types,
// the `check` methods the ranges and the rules between keys. Field order is the order in which
// an unknown-key error lists the keys.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneJson {
    volume: Object<VolumeJson>,
    camera: Object<CameraJson>,
    sun: Object<SunJson>,
    sky: SkyJson,
    #[serde(default, deserialize_with = "de::present")]
    atmosphere: Option<Object<AtmosphereJson>>,
    #[serde(default, deserialize_with = "de::present")]
    ranges: Option<Object<RangesJson>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RangesJson {
    #[serde(default, deserialize_with = "de::present")]
    extinction: Option<[Number; 2]>,
    #[serde(default, deserialize_with = "de::present")]
    albedo: Option<[Number; 2]>,
    #[serde(default, deserialize_with = "de::present")]
    ambient: Option<[Number; 2]>,
    #[serde(default, deserialize_with = "de::present")]
    air_extinction: Option<[Number; 2]>,
}

impl RangesJson {
    fn check(self, check: &Check) -> Result<RangesSpec, SceneError> {
        let range = |name: &str, range: Option<[Number; 2]>| -> Result<_, SceneError> {
            let Some([Number(min), Number(max)]) = range else {
                return Ok(None);
            };
            let field = format!("ranges.{name}");
            if !(min >= 0.0 && min <= max) {
                return Err(
                    check.invalid(&field, format!("[{min}, {max}] must have 0 <= min <= max"))
                );
            }
            Ok(Some([min, max]))
        };
        Ok(RangesSpec {
            extinction: range("extinction", self.extinction)?,
            albedo: range("albedo", self.albedo)?,
            ambient: range("ambient", self.ambient)?,
            air_extinction: range("air_extinction", self.air_extinction)?,
        })
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VolumeJson {
    path: String,
    #[serde(default, deserialize_with = "de::present")]
    grid: Option<String>,
    #[serde(default, deserialize_with = "de::present")]
    voxel_size: Option<VoxelSize>,
    #[serde(default, deserialize_with = "de::present")]
    origin: Option<Triple>,
    #[serde(default, deserialize_with = "de::present")]
    density_scale: Option<Number>,
}

impl VolumeJson {
    fn check(self, check: &Check) -> Result<VolumeSpec, SceneError> {
        let path = PathBuf::from(check.non_empty("volume.path", self.path)?);
        let grid = self
            .grid
            .map(|grid| check.non_empty("volume.grid", grid))
            .transpose()?;
        let field = "volume.voxel_size";
        let voxel_size = match self.voxel_size {
            None => None,
            Some(VoxelSize::Uniform(h)) => Some(DVec3::splat(check.positive(field, h)?)),
            Some(VoxelSize::PerAxis(h)) => {
                for (axis, &edge) in h.iter().enumerate() {
                    check.positive(&format!("{field}[{axis}]"), edge)?;
                }
                Some(DVec3::from_array(h))
            }
        };
        let density_scale = match self.density_scale {
            None => 1.0,
            Some(Number(scale)) => {
                let field = "volume.density_scale";
                check.non_negative(field, scale)?;
                if !(scale as f32).is_finite() {
                    return Err(check.invalid(field, format!("{scale} overflows f32")));
                }
                scale
            }
        };
        Ok(VolumeSpec {
            path,
            grid,
            voxel_size,
            origin: self.origin.map(|Triple(origin)| DVec3::from_array(origin)),
            density_scale,
        })
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraJson {
    position: Triple,
    look_at: Triple,
    #[serde(default, deserialize_with = "de::present")]
    up: Option<Triple>,
    fov_y_deg: Number,
    #[serde(default, deserialize_with = "de::present")]
    width: Option<Count>,
    #[serde(default, deserialize_with = "de::present")]
    height: Option<Count>,
}

impl CameraJson {
    fn check(self, check: &Check) -> Result<CameraSpec, SceneError> {
        let position = DVec3::from_array(self.position.0);
        let look_at = DVec3::from_array(self.look_at.0);
        let up = match self.up {
            None => DVec3::Y,
            Some(up) => {
                check.direction("camera.up", up)?;
                DVec3::from_array(up.0)
            }
        };
        let Number(fov_y_deg) = self.fov_y_deg;
        if !(fov_y_deg > 0.0 && fov_y_deg < 180.0) {
            return Err(check.invalid(
                "camera.fov_y_deg",
                format!("{fov_y_deg} must lie in (0, 180) degrees"),
            ));
        }
        let width = self
            .width
            .map(|w| pixel_count(check, "camera.width", w))
            .transpose()?;
        let height = self
            .height
            .map(|h| pixel_count(check, "camera.height", h))
            .transpose()?;
        if let (Some(w), Some(h)) = (width, height)
            && w.checked_mul(h).is_none_or(|n| n > MAX_PIXELS)
        {
            return Err(check.invalid(
                "camera",
                format!(
                    "width x height = {w}x{h} exceeds the limit of {} megapixels",
                    MAX_PIXELS / 1_000_000
                ),
            ));
        }
        check_view(check, position, look_at, up)?;
        Ok(CameraSpec {
            position,
            look_at,
            up,
            fov_y_deg,
            width,
            height,
        })
    }
}

/// A side of the image: a whole number from 1 to [`MAX_PIXELS`].
fn pixel_count(check: &Check, field: &str, Count(count): Count) -> Result<usize, SceneError> {
    if count.fract() != 0.0 {
        return Err(check.invalid(field, format!("{count} is not a whole number")));
    }
    if count < 1.0 {
        return Err(check.invalid(field, format!("{count} must be >= 1")));
    }
    if count > MAX_PIXELS as f64 {
        return Err(check.invalid(
            field,
            format!(
                "{count:e} is too large (at most {} megapixels)",
                MAX_PIXELS / 1_000_000
            ),
        ));
    }
    Ok(count as usize)
}

/// The camera has a view direction, and `up` is not parallel to it.
fn check_view(check: &Check, position: DVec3, look_at: DVec3, up: DVec3) -> Result<(), SceneError> {
    let view = look_at - position;
    let view_length = view.length();
    if view_length == 0.0 {
        return Err(check.invalid(
            "camera.look_at",
            format!("{look_at} equals camera.position: the camera has no view direction"),
        ));
    }
    if !view_length.is_finite() {
        return Err(check.invalid(
            "camera.look_at",
            "look_at - position overflows: the view direction is not finite",
        ));
    }
    let forward = view / view_length;
    if forward.cross(up.normalize()).length() < PARALLEL_TOLERANCE {
        return Err(check.invalid(
            "camera.up",
            format!(
                "{up} is parallel to the view direction {forward}; give an up hint across the view"
            ),
        ));
    }
    Ok(())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SunJson {
    #[serde(default, deserialize_with = "de::present")]
    direction: Option<Triple>,
    #[serde(default, deserialize_with = "de::present")]
    azimuth_deg: Option<Number>,
    #[serde(default, deserialize_with = "de::present")]
    elevation_deg: Option<Number>,
    color: Triple,
}

impl SunJson {
    fn check(self, check: &Check) -> Result<SunSpec, SceneError> {
        let color = check.rgb("sun.color", self.color)?;
        let direction = match (self.direction, self.azimuth_deg, self.elevation_deg) {
            (None, None, None) => None,
            (Some(direction), None, None) => Some(check.direction("sun.direction", direction)?),
            (Some(_), _, _) => {
                return Err(check.invalid(
                    "sun",
                    "give either \"direction\" or \"azimuth_deg\" and \"elevation_deg\", not both",
                ));
            }
            (None, Some(Number(azimuth_deg)), Some(Number(elevation_deg))) => {
                if !(-90.0..=90.0).contains(&elevation_deg) {
                    return Err(check.invalid(
                        "sun.elevation_deg",
                        format!("{elevation_deg} must lie in [-90, 90] degrees"),
                    ));
                }
                Some(sun_direction_from_angles(azimuth_deg, elevation_deg))
            }
            (None, Some(_), None) => return Err(check.missing("elevation_deg", "sun")),
            (None, None, Some(_)) => return Err(check.missing("azimuth_deg", "sun")),
        };
        Ok(SunSpec { direction, color })
    }
}

/// The forms of `sky`, as the error for any other value lists them.
const SKY_FORMS: &str =
    "{\"color\": [r, g, b]}, {\"gradient\": {\"zenith\": [..], \"horizon\": [..]}} or \"photo\"";

/// `sky`: the string `"photo"` or an object.
enum SkyJson {
    Photo,
    Object(SkyObjectJson),
}

impl<'de> Deserialize<'de> for SkyJson {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct SkyVisitor;
        impl<'de> Visitor<'de> for SkyVisitor {
            type Value = SkyJson;
            fn expecting(&self, formatter: &mut std::fmt::Formatter) -> std::fmt::Result {
                formatter.write_str(SKY_FORMS)
            }
            fn visit_str<E: serde_de::Error>(self, text: &str) -> Result<SkyJson, E> {
                if text == "photo" {
                    Ok(SkyJson::Photo)
                } else {
                    Err(E::custom(format!("\"{text}\": expected {SKY_FORMS}")))
                }
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<SkyJson, A::Error> {
                SkyObjectJson::deserialize(MapAccessDeserializer::new(map)).map(SkyJson::Object)
            }
        }
        deserializer.deserialize_any(SkyVisitor)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SkyObjectJson {
    #[serde(default, deserialize_with = "de::present")]
    color: Option<Triple>,
    #[serde(default, deserialize_with = "de::present")]
    gradient: Option<Object<GradientJson>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GradientJson {
    zenith: Triple,
    horizon: Triple,
}

impl SkyJson {
    fn check(self, check: &Check) -> Result<SkySpec, SceneError> {
        let SkyJson::Object(sky) = self else {
            return Ok(SkySpec::Photo);
        };
        match (sky.color, sky.gradient) {
            (Some(color), None) => Ok(SkySpec::Constant(check.rgb("sky.color", color)?)),
            (None, Some(Object(gradient))) => Ok(SkySpec::Gradient {
                zenith: check.rgb("sky.gradient.zenith", gradient.zenith)?,
                horizon: check.rgb("sky.gradient.horizon", gradient.horizon)?,
            }),
            (Some(_), Some(_)) => {
                Err(check.invalid("sky", "give either \"color\" or \"gradient\", not both"))
            }
            (None, None) => {
                Err(check.invalid("sky", format!("the object is empty: expected {SKY_FORMS}")))
            }
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AtmosphereJson {
    #[serde(default, deserialize_with = "de::present")]
    distance: Option<Number>,
}

#[derive(Serialize)]
struct SceneOut<'a> {
    volume: VolumeOut<'a>,
    camera: CameraOut,
    sun: SunOut,
    sky: SkyOut,
    atmosphere: AtmosphereOut,
    #[serde(skip_serializing_if = "Option::is_none")]
    ranges: Option<RangesOut>,
}

#[derive(Serialize)]
struct RangesOut {
    #[serde(skip_serializing_if = "Option::is_none")]
    extinction: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    albedo: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ambient: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    air_extinction: Option<[f64; 2]>,
}

#[derive(Serialize)]
struct VolumeOut<'a> {
    path: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    grid: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    voxel_size: Option<VoxelSizeOut>,
    #[serde(skip_serializing_if = "Option::is_none")]
    origin: Option<[f64; 3]>,
    density_scale: f64,
}

#[derive(Serialize)]
#[serde(untagged)]
enum VoxelSizeOut {
    Uniform(f64),
    PerAxis([f64; 3]),
}

#[derive(Serialize)]
struct CameraOut {
    position: [f64; 3],
    look_at: [f64; 3],
    up: [f64; 3],
    fov_y_deg: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    width: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    height: Option<usize>,
}

#[derive(Serialize)]
struct SunOut {
    #[serde(skip_serializing_if = "Option::is_none")]
    direction: Option<[f64; 3]>,
    color: [f64; 3],
}

#[derive(Serialize)]
#[serde(rename_all = "lowercase")]
enum SkyOut {
    Color([f64; 3]),
    Gradient { zenith: [f64; 3], horizon: [f64; 3] },
    Photo,
}

#[derive(Serialize)]
struct AtmosphereOut {
    distance: f64,
}
