//! Synthetic cases: a procedural cloud rendered with known parameters, as a photo to estimate
//! back. Used by `cloudfit demo` and `cargo xtask validate`.

use std::path::{Path, PathBuf};

use cloudfit_atmosphere::Sky;
use cloudfit_histogram::srgb_code;
use cloudfit_integrator::{Params, RenderConfig};
use cloudfit_scene::{CameraSpec, Scene, SceneFile, SkySpec, SunSpec, VolumeSpec};
use cloudfit_volume::{DensityGrid, procedural};
use glam::DVec3;

use crate::{EstimateError, PrecomputeConfig, Stage};

/// What a synthetic case is made of.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthSpec {
    /// Seed of the procedural cloud.
    pub seed: u64,
    /// Voxel counts of the cloud's grid (x, y, z; y up).
    pub dims: [usize; 3],
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Unit vector toward the sun.
    pub sun_direction: DVec3,
    /// Linear RGB sun radiance.
    pub sun_color: [f64; 3],
    /// The sky model (constant or gradient).
    pub sky: SkySpec,
    /// The true parameters the photo is rendered with.
    pub truth: Params,
}

/// A synthetic case in memory.
#[derive(Clone, Debug)]
pub struct SynthCase {
    /// The spec it was made from.
    pub spec: SynthSpec,
    /// The scene (its volume loaded), with the camera framing the cloud.
    pub scene: Scene,
    /// The photo: the full-quality render's sRGB codes, row major.
    pub photo: Vec<[u8; 3]>,
    /// The render's cloud pixels.
    pub mask: Vec<bool>,
}

/// A camera looking along +z at the middle of `grid`, framing its box with a margin.
pub fn framing_camera(grid: &DensityGrid, width: usize, height: usize) -> CameraSpec {
    let bounds = grid.world_bounds();
    let centre = 0.5 * (bounds.min + bounds.max);
    let size = bounds.size();
    let fov_y_deg: f64 = 40.0;
    let half_tan = (fov_y_deg.to_radians() / 2.0).tan();
    let aspect = width as f64 / height as f64;
    // Far enough that the box's width and height both fit, with 10% margin.
    let distance_for_height = 0.55 * size.y / half_tan;
    let distance_for_width = 0.55 * size.x / (half_tan * aspect);
    let distance = distance_for_height.max(distance_for_width) + 0.5 * size.z;
    CameraSpec {
        position: DVec3::new(centre.x, centre.y, bounds.min.z - distance + 0.5 * size.z),
        look_at: centre,
        up: DVec3::Y,
        fov_y_deg,
        width: Some(width),
        height: Some(height),
    }
}

/// Makes the case: the cloud, the scene, and the photo rendered at full quality.
///
/// # Errors
/// [`EstimateError::Setup`] when the render fails.
pub fn synth_case(spec: &SynthSpec) -> Result<SynthCase, EstimateError> {
    let grid = procedural::cumulus(&procedural::CumulusConfig {
        dims: spec.dims,
        seed: spec.seed,
        ..procedural::CumulusConfig::default()
    });
    let camera = framing_camera(&grid, spec.width, spec.height);
    let scene = Scene {
        path: PathBuf::from("synthetic scene.json"),
        volume: grid,
        volume_path: PathBuf::from("volume.npy"),
        camera,
        sun: SunSpec {
            direction: Some(spec.sun_direction.normalize()),
            color: spec.sun_color,
        },
        sky: spec.sky.clone(),
        atmosphere_distance: 1.0,
    };
    let sky = spec.sky.to_sky().unwrap_or(Sky::Constant([0.3, 0.5, 0.85]));
    let stage = Stage::new(
        &scene,
        spec.width,
        spec.height,
        sky,
        &PrecomputeConfig::default(),
    )?;
    let sun_depth = stage.sun_depth(spec.sun_direction, &PrecomputeConfig::default().sun)?;
    let image = stage.render(&sun_depth, &spec.truth, &RenderConfig::default())?;
    let photo = image.pixels.iter().map(|p| p.map(srgb_code)).collect();
    Ok(SynthCase {
        spec: spec.clone(),
        scene,
        photo,
        mask: image.cloud,
    })
}

/// The paths of a case written by [`write_synth_case`].
#[derive(Clone, Debug)]
pub struct SynthFiles {
    /// `scene.json`.
    pub scene: PathBuf,
    /// `photo.png`.
    pub photo: PathBuf,
    /// `mask.png`.
    pub mask: PathBuf,
    /// `truth.json`.
    pub truth: PathBuf,
    /// `volume.npy`.
    pub volume: PathBuf,
}

/// Writes the case into `dir`: `volume.npy`, `scene.json` (with the sky as given, or `"photo"`
/// when `sky_from_photo`), `truth.json`, `photo.png` and `mask.png`.
///
/// # Errors
/// [`EstimateError::Scene`] or [`EstimateError::Setup`] when a file cannot be written.
pub fn write_synth_case(
    case: &SynthCase,
    dir: &Path,
    sky_from_photo: bool,
) -> Result<SynthFiles, EstimateError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| EstimateError::Setup(format!("{}: {e}", dir.display())))?;
    let files = SynthFiles {
        scene: dir.join("scene.json"),
        photo: dir.join("photo.png"),
        mask: dir.join("mask.png"),
        truth: dir.join("truth.json"),
        volume: dir.join("volume.npy"),
    };
    cloudfit_volume::write_volume(&files.volume, &case.scene.volume)
        .map_err(|e| EstimateError::Setup(e.to_string()))?;
    let scene_file = SceneFile {
        path: files.scene.clone(),
        base_dir: dir.to_path_buf(),
        volume: VolumeSpec {
            path: PathBuf::from("volume.npy"),
            grid: None,
            voxel_size: None,
            origin: None,
            density_scale: 1.0,
        },
        camera: case.scene.camera.clone(),
        sun: case.scene.sun.clone(),
        sky: if sky_from_photo {
            SkySpec::Photo
        } else {
            case.scene.sky.clone()
        },
        atmosphere_distance: case.scene.atmosphere_distance,
    };
    cloudfit_scene::write_scene(&files.scene, &scene_file)?;
    cloudfit_scene::write_params(&files.truth, &case.spec.truth, None)?;
    let (w, h) = (case.spec.width, case.spec.height);
    cloudfit_scene::write_png_codes(&files.photo, w, h, &case.photo)?;
    cloudfit_scene::write_mask_png(&files.mask, w, h, &case.mask)?;
    Ok(files)
}
