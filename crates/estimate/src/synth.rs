//! Synthetic cases: a procedural cloud rendered with known parameters, as a photo to estimate
//! back. Used by `cloudfit demo` and `cargo xtask validate`.
//!
//! A case's photo is the render's exact sRGB codes (`photo.png`), each pixel the mean of
//! [`PHOTO_SUB_PIXELS`] x [`PHOTO_SUB_PIXELS`] rays over its area as a camera integrates it, or,
//! as a camera would deliver it, those codes with seeded Gaussian sensor noise and JPEG
//! compression (`photo.jpg`, [`SynthCase::write_noisy_jpeg`]). These photos come from cloudfit's
//! own renderer; `cargo xtask validate` renders its photos with an independent one.

use std::path::{Path, PathBuf};

use cloudfit_atmosphere::Sky;
use cloudfit_histogram::srgb_code;
use cloudfit_integrator::{Params, RenderConfig};
use cloudfit_scene::{CameraSpec, Scene, SceneFile, SkySpec, SunSpec, VolumeSpec};
use cloudfit_volume::{DensityGrid, procedural};
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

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
    /// The full-quality render's linear RGB radiance, row major (what `photo` encodes).
    pub radiance: Vec<[f32; 3]>,
    /// The render's cloud pixels (any of whose sub-pixel rays meets the cloud).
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

/// Sub-pixel rays a side of a synthetic photo's pixels.
pub const PHOTO_SUB_PIXELS: usize = 4;

/// Makes the case: the cloud, the scene, and the photo rendered at full quality over each
/// pixel's area.
///
/// # Errors
/// [`EstimateError::Setup`] when the render fails.
pub fn synth_case(spec: &SynthSpec) -> Result<SynthCase, EstimateError> {
    synth_case_sampled(spec, PHOTO_SUB_PIXELS)
}

/// [`synth_case`] with `sub_pixels x sub_pixels` rays a pixel (1: through each pixel's centre,
/// as the paper's own CG photos were made).
///
/// # Errors
/// [`EstimateError::Setup`] when the render fails.
pub fn synth_case_sampled(spec: &SynthSpec, sub_pixels: usize) -> Result<SynthCase, EstimateError> {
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
        ranges: Default::default(),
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
    let image = stage.render_area(
        &sun_depth,
        &spec.truth,
        &RenderConfig::default(),
        sub_pixels,
    )?;
    let photo = image.pixels.iter().map(|p| p.map(srgb_code)).collect();
    Ok(SynthCase {
        spec: spec.clone(),
        scene,
        photo,
        radiance: image.pixels,
        mask: image.cloud,
    })
}

/// `255 * sRGB(linear)` for `linear` clamped to [0, 1], not rounded: the code value before an
/// 8-bit writer rounds it.
fn encoded_code(linear: f32) -> f64 {
    255.0 * crate::transport::encode_exact(f64::from(linear))
}

/// One standard normal draw (Box-Muller; `1 - u` keeps the logarithm's argument in (0, 1]).
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u = 1.0 - rng.random::<f64>();
    let v = rng.random::<f64>();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

impl SynthCase {
    /// The sensor noise of [`SynthCase::write_noisy_jpeg`]: a standard deviation of 2 code
    /// values (2/255 of the sRGB-encoded range).
    pub const SENSOR_NOISE_CODES: f64 = 2.0;

    /// The JPEG quality of [`SynthCase::write_noisy_jpeg`] (libjpeg's scale, 1..=100).
    pub const JPEG_QUALITY: u8 = 85;

    /// The photo as a sensor with Gaussian noise would record it: every channel of every pixel
    /// (cloud and sky) gets `sigma_codes * z` added to its sRGB-encoded value `255 sRGB(I)`
    /// before it is rounded and clamped to 0..=255, `z` standard normal, drawn in pixel order
    /// (row major, then r, g, b) from a `ChaCha8Rng` seeded with `seed`.
    ///
    /// The noise is added in code space, after the transfer curve: a camera's noise arises
    /// before its tone curve, but added after it the noise is the same `sigma_codes` at every
    /// brightness of the 8-bit file, a known amount by which the photo's codes and histogram are
    /// spread. With `sigma_codes = 0` the result is [`SynthCase::photo`].
    pub fn noisy_codes(&self, sigma_codes: f64, seed: u64) -> Vec<[u8; 3]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.radiance
            .iter()
            .map(|pixel| {
                pixel.map(|linear| {
                    let code = encoded_code(linear) + sigma_codes * standard_normal(&mut rng);
                    (code + 0.5).floor().clamp(0.0, 255.0) as u8
                })
            })
            .collect()
    }

    /// [`SynthCase::noisy_codes`] encoded as a baseline JPEG of `quality` (1..=100) by the
    /// `image` crate's encoder (no chroma subsampling), as the bytes of the file.
    ///
    /// # Errors
    /// [`EstimateError::Setup`] when the image cannot be encoded (a side over 65535 pixels).
    pub fn noisy_jpeg(
        &self,
        sigma_codes: f64,
        quality: u8,
        seed: u64,
    ) -> Result<Vec<u8>, EstimateError> {
        let (w, h) = (self.spec.width, self.spec.height);
        let too_large = || EstimateError::Setup(format!("a {w}x{h} photo is too large for JPEG"));
        let width = u32::try_from(w).map_err(|_| too_large())?;
        let height = u32::try_from(h).map_err(|_| too_large())?;
        let codes = self.noisy_codes(sigma_codes, seed);
        if codes.len() != w * h {
            return Err(EstimateError::Setup(format!(
                "{} pixels rendered for a {w}x{h} photo",
                codes.len()
            )));
        }
        let flat: Vec<u8> = codes.iter().flatten().copied().collect();
        let mut bytes = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality)
            .encode(&flat, width, height, image::ExtendedColorType::Rgb8)
            .map_err(|e| EstimateError::Setup(format!("cannot encode the JPEG photo: {e}")))?;
        Ok(bytes)
    }

    /// Writes the case as [`write_synth_case`] does, but with the photo as a camera delivers it:
    /// `photo.jpg`, [`SynthCase::noisy_jpeg`] with [`SynthCase::SENSOR_NOISE_CODES`] and
    /// [`SynthCase::JPEG_QUALITY`], the noise drawn from `noise_seed`. The mask and the truth
    /// are the noise-free render's. The JPEG is written whole or not at all (a temporary file
    /// renamed into place).
    ///
    /// # Errors
    /// As [`write_synth_case`]; [`EstimateError::Setup`] when the JPEG cannot be encoded.
    pub fn write_noisy_jpeg(
        &self,
        dir: &Path,
        sky_from_photo: bool,
        noise_seed: u64,
    ) -> Result<SynthFiles, EstimateError> {
        let bytes = self.noisy_jpeg(Self::SENSOR_NOISE_CODES, Self::JPEG_QUALITY, noise_seed)?;
        write_case_files(self, dir, sky_from_photo, "photo.jpg", &|path| {
            Ok(cloudfit_scene::write_bytes(path, &bytes)?)
        })
    }
}

/// The paths of a case written by [`write_synth_case`].
#[derive(Clone, Debug)]
pub struct SynthFiles {
    /// `scene.json`.
    pub scene: PathBuf,
    /// `photo.png` (`photo.jpg` for [`SynthCase::write_noisy_jpeg`]).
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
    let (w, h) = (case.spec.width, case.spec.height);
    write_case_files(case, dir, sky_from_photo, "photo.png", &|path| {
        Ok(cloudfit_scene::write_png_codes(path, w, h, &case.photo)?)
    })
}

/// Writes the case's files into `dir`, the photo as `photo_name` by `write_photo`.
fn write_case_files(
    case: &SynthCase,
    dir: &Path,
    sky_from_photo: bool,
    photo_name: &str,
    write_photo: &dyn Fn(&Path) -> Result<(), EstimateError>,
) -> Result<SynthFiles, EstimateError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| EstimateError::Setup(format!("{}: {e}", dir.display())))?;
    let files = SynthFiles {
        scene: dir.join("scene.json"),
        photo: dir.join(photo_name),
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
        ranges: Default::default(),
    };
    cloudfit_scene::write_scene(&files.scene, &scene_file)?;
    cloudfit_scene::write_params(&files.truth, &case.spec.truth, None)?;
    let (w, h) = (case.spec.width, case.spec.height);
    write_photo(&files.photo)?;
    cloudfit_scene::write_mask_png(&files.mask, w, h, &case.mask)?;
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small_case() -> SynthCase {
        synth_case(&SynthSpec {
            seed: 2,
            dims: [40, 16, 28],
            width: 64,
            height: 48,
            sun_direction: DVec3::new(0.4, 0.8, -0.45),
            sun_color: [1.0, 0.95, 0.9],
            sky: SkySpec::Constant([0.3, 0.5, 0.85]),
            truth: Params {
                extinction: 0.45,
                albedo: 0.6,
                ambient: 0.2,
                air_extinction: [0.4, 0.7, 1.1],
            },
        })
        .unwrap()
    }

    #[test]
    fn noise_of_zero_is_the_exact_photo() {
        let case = small_case();
        assert_eq!(case.noisy_codes(0.0, 3), case.photo);
    }

    #[test]
    fn sensor_noise_is_seeded_and_has_its_sigma_in_code_values() {
        let case = small_case();
        let noisy = case.noisy_codes(SynthCase::SENSOR_NOISE_CODES, 5);
        assert_eq!(noisy, case.noisy_codes(SynthCase::SENSOR_NOISE_CODES, 5));
        assert_ne!(noisy, case.noisy_codes(SynthCase::SENSOR_NOISE_CODES, 6));
        // Against the unrounded codes, away from the clip: mean 0, variance 4 + 1/12 (rounding).
        let (mut n, mut sum, mut sum2) = (0.0, 0.0, 0.0);
        for (pixel, linear) in noisy.iter().zip(&case.radiance) {
            for c in 0..3 {
                let exact = encoded_code(linear[c]);
                if (10.0..245.0).contains(&exact) {
                    let d = f64::from(pixel[c]) - exact;
                    n += 1.0;
                    sum += d;
                    sum2 += d * d;
                }
            }
        }
        assert!(n > 5000.0, "{n} values");
        let mean = sum / n;
        let sd = (sum2 / n - mean * mean).sqrt();
        assert!(mean.abs() < 0.1, "mean {mean}");
        assert!((sd - (4.0f64 + 1.0 / 12.0).sqrt()).abs() < 0.1, "sd {sd}");
    }

    #[test]
    fn the_noisy_jpeg_case_is_written_whole() {
        let case = small_case();
        let dir = std::env::temp_dir().join(format!("cloudfit-synth-jpeg-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let files = case.write_noisy_jpeg(&dir, false, 9).unwrap();
        assert_eq!(files.photo, dir.join("photo.jpg"));
        for path in [&files.scene, &files.mask, &files.truth, &files.volume] {
            assert!(path.is_file(), "{} written", path.display());
        }
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names,
            [
                "mask.png",
                "photo.jpg",
                "scene.json",
                "truth.json",
                "volume.npy"
            ],
            "no temporary file left"
        );
        let bytes = std::fs::read(&files.photo).unwrap();
        assert_eq!(bytes[..2], [0xFF, 0xD8], "a JPEG");
        let photo = cloudfit_scene::load_photo(&files.photo).unwrap();
        assert_eq!((photo.width, photo.height), (64, 48));
        // The decoded JPEG is the noisy photo up to its compression: a few codes rms.
        let noisy = case.noisy_codes(SynthCase::SENSOR_NOISE_CODES, 9);
        let squares: f64 = photo
            .codes
            .iter()
            .zip(&noisy)
            .flat_map(|(a, b)| (0..3).map(move |c| (f64::from(a[c]) - f64::from(b[c])).powi(2)))
            .sum();
        let rms = (squares / (3 * noisy.len()) as f64).sqrt();
        assert!(rms > 0.1 && rms < 4.0, "rms {rms}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
