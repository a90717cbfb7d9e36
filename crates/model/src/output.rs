//! Writing a modelled cloud as a scene folder, whole or not at all: the volume, the scene file,
//! the mask, a preview render and a report.

use std::path::{Path, PathBuf};
use std::time::Instant;

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Params, RenderConfig, Setup, render};
use cloudfit_lightpath::{Medium, SunDepth, SunDepthConfig};
use cloudfit_scene::{CameraSpec, Photo, RangesSpec, SceneFile, SkySpec, SunSpec, VolumeSpec};
use cloudfit_volume::Occupancy;
use glam::DVec3;
use serde::Serialize;

use crate::exif::{FovSource, exif_fov_y_deg};
use crate::model::{ModelTimings, ModelledCloud, Names, model_cloud};
use crate::{ModelConfig, ModelError};

/// The volume's file name in the scene folder.
pub const VOLUME_FILE: &str = "cloud.vdb";
/// The scene file's name.
pub const SCENE_FILE: &str = "scene.json";
/// The mask's file name (white = cloud, at the photo's size): not the estimate's `mask.png`,
/// so that the estimate can write its outputs into the scene's own folder.
pub const MASK_FILE: &str = "cloud-mask.png";
/// The preview render's file name.
pub const PREVIEW_FILE: &str = "preview.png";
/// The report's file name.
pub const REPORT_FILE: &str = "model.json";

/// Every file of a scene folder, in the order they are put in place.
const OUTPUT_FILES: [&str; 5] = [
    VOLUME_FILE,
    SCENE_FILE,
    MASK_FILE,
    PREVIEW_FILE,
    REPORT_FILE,
];

/// The sun of the preview: from behind the camera, a little to its left and 30 degrees up.
const PREVIEW_SUN: [f64; 3] = [0.25, 0.55, -0.8];

/// What `cloudfit model` does: the photo (and mask) files in, a scene folder out.
#[derive(Clone, Debug)]
pub struct ModelJob {
    /// The photo (PNG or JPEG).
    pub photo: PathBuf,
    /// A cloud mask (white = cloud) of the photo's size, instead of the automatic one.
    pub mask: Option<PathBuf>,
    /// The vertical field of view in degrees; `None` reads it from the photo's EXIF focal
    /// length, else takes [`ModelConfig::default_fov_y_deg`].
    pub fov_y_deg: Option<f64>,
    /// The folder to write the scene into (created if missing).
    pub out_dir: PathBuf,
    /// The settings.
    pub config: ModelConfig,
}

/// A scene folder written by [`model_scene`] or [`run_model`]: where its files are and what
/// was found.
#[derive(Clone, Debug, Serialize)]
pub struct ModelledScene {
    /// `scene.json`: the volume (relative path), the camera (without a size: the photo gives
    /// it), the sun's colour without a direction (so the sun is estimated), `"sky": "photo"`.
    pub scene_path: PathBuf,
    /// `cloud.vdb`: one float grid named `density`, with its voxel transform.
    pub volume_path: PathBuf,
    /// `cloud-mask.png`: the cloud mask the volume was built on, at the photo's size (give it to the
    /// estimate as its mask, so that it compares the same pixels).
    pub mask_path: PathBuf,
    /// `preview.png`: the modelled cloud rendered at the working size with default parameters,
    /// a sun from behind the camera, over the photo's sky.
    pub preview_path: PathBuf,
    /// `model.json`: this record.
    pub report_path: PathBuf,
    /// The vertical field of view used, degrees.
    pub fov_y_deg: f64,
    /// Where it came from.
    pub fov_source: FovSource,
    /// The photo's size.
    pub photo_size: (usize, usize),
    /// The working size the model was built at.
    pub working_size: (usize, usize),
    /// The grid's voxel counts.
    pub dims: [usize; 3],
    /// Voxels of non-zero density.
    pub cloud_voxels: usize,
    /// Working pixels one voxel spans at the cloud's mid-plane.
    pub pixels_per_voxel: f64,
    /// The mid-plane's distance from the camera, world units.
    pub mid_plane: f64,
    /// The factor the cloud's depth was scaled by to fit in front of the camera (1: none).
    pub thickness_scale: f64,
    /// The sun's colour read from the cloud (written into the scene).
    pub sun_color: [f64; 3],
    /// The haze's share of the photo's opacity: the opacity of the cloud's most opaque tenth.
    pub core_opacity: f64,
    /// Intersection over union of the volume's projection and the mask at the working size.
    pub footprint_iou: f64,
    /// Seconds per step.
    pub timings: ModelTimings,
    /// Seconds for the preview render.
    pub preview_seconds: f64,
    /// Seconds for writing the files.
    pub write_seconds: f64,
}

/// Models the cloud of `photo` and writes the scene folder `out_dir`: [`VOLUME_FILE`],
/// [`SCENE_FILE`], [`MASK_FILE`], [`PREVIEW_FILE`] and [`REPORT_FILE`].
///
/// `mask` is the cloud mask at the photo's size (`None`: found automatically); `fov_y_deg` the
/// camera's vertical field of view. The folder is written whole or not at all: the files are
/// written into a temporary folder inside `out_dir` and renamed into place only once all of
/// them are there; on an error nothing of them is left (files of the same names already in
/// `out_dir` are replaced only when everything succeeded).
///
/// # Errors
/// [`ModelError::NoCloud`] for a photo without cloud, [`ModelError::EmptyMask`] for a mask
/// without cloud pixels, [`ModelError::CloudAtEdge`] for a cloud touching the frame's edge
/// (unless [`ModelConfig::allow_cut`]), [`ModelError::NoSky`] for a photo without clear sky,
/// [`ModelError::Config`] for a bad setting, and errors writing the files.
pub fn model_scene(
    photo: &Photo,
    mask: Option<&[bool]>,
    fov_y_deg: f64,
    out_dir: &Path,
    config: &ModelConfig,
) -> Result<ModelledScene, ModelError> {
    let names = Names {
        photo: "the photo".into(),
        mask: "the mask".into(),
    };
    let cloud = model_cloud(photo, mask, fov_y_deg, config, &names)?;
    write_folder(photo, &cloud, FovSource::Given, config, out_dir)
}

/// Reads the photo (and mask) of `job`, takes the field of view from the job, else the photo's
/// EXIF focal length, else the default, and writes the scene folder as [`model_scene`] does.
///
/// # Errors
/// As [`model_scene`], each naming the photo or mask file; [`ModelError::Scene`] when the photo
/// or mask cannot be read, and when an output would overwrite an input.
pub fn run_model(job: &ModelJob) -> Result<ModelledScene, ModelError> {
    let photo = cloudfit_scene::load_photo(&job.photo)?;
    let mask = match &job.mask {
        Some(path) => Some(cloudfit_scene::load_mask(path, photo.width, photo.height)?),
        None => None,
    };
    let (fov_y_deg, source) = match job.fov_y_deg {
        Some(fov) => (fov, FovSource::Given),
        None => std::fs::read(&job.photo)
            .ok()
            .and_then(|bytes| exif_fov_y_deg(&bytes, photo.width, photo.height))
            .unwrap_or((job.config.default_fov_y_deg, FovSource::Default)),
    };
    let mut inputs = vec![job.photo.as_path()];
    inputs.extend(job.mask.as_deref());
    for name in [
        VOLUME_FILE,
        SCENE_FILE,
        MASK_FILE,
        PREVIEW_FILE,
        REPORT_FILE,
    ] {
        cloudfit_scene::check_output_not_input(&job.out_dir.join(name), &inputs)?;
    }
    let names = Names {
        photo: job.photo.display().to_string(),
        mask: job
            .mask
            .as_deref()
            .map_or_else(|| "the mask".into(), |p| p.display().to_string()),
    };
    let cloud = model_cloud(&photo, mask.as_deref(), fov_y_deg, &job.config, &names)?;
    write_folder(&photo, &cloud, source, &job.config, &job.out_dir)
}

/// The scene file of a modelled cloud in `out_dir`.
fn scene_file(cloud: &ModelledCloud, out_dir: &Path) -> SceneFile {
    let camera = &cloud.camera;
    SceneFile {
        path: out_dir.join(SCENE_FILE),
        base_dir: out_dir.to_path_buf(),
        volume: VolumeSpec {
            path: PathBuf::from(VOLUME_FILE),
            grid: None,
            voxel_size: None,
            origin: None,
            density_scale: 1.0,
        },
        camera: CameraSpec {
            position: DVec3::from_array(camera.position),
            look_at: DVec3::from_array(camera.look_at),
            up: DVec3::from_array(camera.up),
            fov_y_deg: camera.fov_y_deg,
            width: None,
            height: None,
        },
        sun: SunSpec {
            direction: None,
            color: cloud.sun_color,
        },
        sky: SkySpec::Photo,
        atmosphere_distance: 1.0,
        ranges: RangesSpec::default(),
    }
}

/// The preview: the modelled cloud at the working size with the default parameters, the sun
/// from behind the camera, over the photo's sky.
fn preview(cloud: &ModelledCloud, config: &ModelConfig) -> Result<Vec<[f32; 3]>, ModelError> {
    let (w, h) = cloud.working_size;
    let camera = cloud.camera.camera(w, h)?;
    let occupancy = Occupancy::new(&cloud.grid, 4);
    let medium = Medium::new(&cloud.grid, Some(&occupancy));
    let render_error = |e: &dyn std::fmt::Display| ModelError::Render(e.to_string());
    let sun_depth = SunDepth::new(
        &medium,
        DVec3::from_array(PREVIEW_SUN),
        &SunDepthConfig::default(),
    )
    .map_err(|e| render_error(&e))?;
    let sky = Sky::Image {
        width: w,
        height: h,
        radiance: cloud.sky.clone(),
    };
    let setup = Setup {
        medium: &medium,
        sun_depth: &sun_depth,
        camera: &camera,
        sun_color: cloud.sun_color,
        sky: &sky,
        air_distance: 1.0,
    };
    let params = Params {
        extinction: config.reference_extinction,
        albedo: 0.8,
        ambient: 0.25,
        air_extinction: [0.0; 3],
    };
    let render_config = RenderConfig {
        step: 0.5,
        ..RenderConfig::default()
    };
    let image = render(&setup, &params, &render_config).map_err(|e| render_error(&e))?;
    Ok(image.pixels)
}

/// Renders the preview and writes every file into a temporary folder inside `out_dir`, then
/// renames them into `out_dir`.
fn write_folder(
    photo: &Photo,
    cloud: &ModelledCloud,
    fov_source: FovSource,
    config: &ModelConfig,
    out_dir: &Path,
) -> Result<ModelledScene, ModelError> {
    let started = Instant::now();
    let preview_pixels = preview(cloud, config)?;
    let preview_seconds = started.elapsed().as_secs_f64();
    let scene = scene_file(cloud, out_dir);
    let scene_text = scene.to_json()?;
    // Refuse to write what would not load back.
    cloudfit_scene::parse_scene(&scene_text, out_dir, &scene.path)?;
    let started = Instant::now();
    let mut report = ModelledScene {
        scene_path: out_dir.join(SCENE_FILE),
        volume_path: out_dir.join(VOLUME_FILE),
        mask_path: out_dir.join(MASK_FILE),
        preview_path: out_dir.join(PREVIEW_FILE),
        report_path: out_dir.join(REPORT_FILE),
        fov_y_deg: cloud.camera.fov_y_deg,
        fov_source,
        photo_size: (photo.width, photo.height),
        working_size: cloud.working_size,
        dims: cloud.grid.dims(),
        cloud_voxels: cloud.grid.data().iter().filter(|&&v| v > 0.0).count(),
        pixels_per_voxel: cloud.pixels_per_voxel,
        mid_plane: cloud.mid_plane,
        thickness_scale: cloud.thickness_scale,
        sun_color: cloud.sun_color,
        core_opacity: cloud.cloud_image.core_opacity,
        footprint_iou: cloud.footprint_iou,
        timings: cloud.timings.clone(),
        preview_seconds,
        write_seconds: 0.0,
    };
    refuse_folders_in_the_way(out_dir)?;
    let created = !out_dir.exists();
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ModelError::Io { path, source }
    };
    std::fs::create_dir_all(out_dir).map_err(io(out_dir))?;
    let staging = out_dir.join(format!(".cloudfit-model-{}", std::process::id()));
    let result = (|| -> Result<(), ModelError> {
        std::fs::create_dir_all(&staging).map_err(io(&staging))?;
        let (w, h) = cloud.working_size;
        cloudfit_volume::vdb::write_vdb(&staging.join(VOLUME_FILE), &cloud.grid, "density")?;
        cloudfit_scene::write_bytes(&staging.join(SCENE_FILE), scene_text.as_bytes())?;
        cloudfit_scene::write_mask_png(
            &staging.join(MASK_FILE),
            photo.width,
            photo.height,
            &cloud.photo_mask,
        )?;
        cloudfit_scene::write_png_linear(&staging.join(PREVIEW_FILE), w, h, &preview_pixels)?;
        report.write_seconds = started.elapsed().as_secs_f64();
        cloudfit_scene::write_json(&staging.join(REPORT_FILE), &report)?;
        for name in OUTPUT_FILES {
            let target = out_dir.join(name);
            std::fs::rename(staging.join(name), &target).map_err(io(&target))?;
        }
        Ok(())
    })();
    // Best effort: the staging folder is empty after a success.
    let _ = std::fs::remove_dir_all(&staging);
    if result.is_err() && created {
        let _ = std::fs::remove_dir(out_dir);
    }
    result.map(|()| report)
}

/// Refuses a folder in the place of an output file: it would stop the renames half-way.
fn refuse_folders_in_the_way(out_dir: &Path) -> Result<(), ModelError> {
    for name in OUTPUT_FILES {
        let target = out_dir.join(name);
        if target.is_dir() {
            return Err(ModelError::Io {
                path: target,
                source: std::io::Error::new(
                    std::io::ErrorKind::IsADirectory,
                    "a folder is in the way of the output file",
                ),
            });
        }
    }
    Ok(())
}
