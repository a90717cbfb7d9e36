//! The whole jobs behind `cloudfit estimate` and `cloudfit render`: files in, files out.

use std::path::{Path, PathBuf};
use std::time::Instant;

use cloudfit_atmosphere::Sky;
use cloudfit_atmosphere::photo::{MaskConfig, cloud_mask, fill_sky_along};
use cloudfit_histogram::{ChannelHistogram, srgb_code, srgb_decode};
use cloudfit_integrator::{Image, Params, RenderConfig};
use cloudfit_scene::{Photo, Scene, SkySpec};
use glam::DVec3;
use serde::Serialize;

use crate::{
    EstimateError, PrecomputeConfig, Progress, SearchConfig, SearchResult, Stage, plot, search,
};

/// With an automatic mask, a pixel counts as visibly cloudy when one of its channels departs from
/// the sky behind it by at least this many code values (in the photo and in the render alike).
pub const VISIBILITY_THRESHOLD: f64 = 2.0;

/// Default longest side of the working image: larger photos are estimated at this size and the
/// outputs rendered at full size.
pub const DEFAULT_MAX_SIZE: usize = 800;

/// What `cloudfit estimate` needs.
#[derive(Clone, Debug)]
pub struct EstimateJob {
    /// The scene file.
    pub scene: PathBuf,
    /// The photo (PNG or JPEG).
    pub photo: PathBuf,
    /// A cloud mask (white = cloud) replacing the automatic one.
    pub mask: Option<PathBuf>,
    /// The folder to write into (created if missing).
    pub out_dir: PathBuf,
    /// The search.
    pub search: SearchConfig,
    /// The precomputation.
    pub precompute: PrecomputeConfig,
    /// Longest side of the working image.
    pub max_size: usize,
}

/// Seconds spent in each phase.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Reading the scene, volume, photo and mask.
    pub load: f64,
    /// Finding the cloud and the sky in the photo.
    pub photo: f64,
    /// Estimating the sun's direction (0 when the scene gives it).
    pub sun_search: f64,
    /// The sun depth lattice.
    pub sun_depth: f64,
    /// The view samples.
    pub view_samples: f64,
    /// The genetic search.
    pub ga: f64,
    /// The refinement.
    pub refine: f64,
    /// The final full-quality render(s).
    pub final_render: f64,
    /// Writing the outputs.
    pub write: f64,
    /// Everything.
    pub total: f64,
}

/// The report written as `report.json`.
#[derive(Clone, Debug, Serialize)]
pub struct EstimateReport {
    /// cloudfit's version.
    pub version: &'static str,
    /// The estimated parameters.
    pub params: Params,
    /// The similarity of eq. 5 at the estimate, on the working image.
    pub similarity: f64,
    /// Per channel.
    pub channel_similarity: [f64; 3],
    /// The search's history.
    pub history: Vec<crate::HistoryEntry>,
    /// Generations run and why the genetic search stopped.
    pub generations: usize,
    /// Why it stopped.
    pub stop_reason: String,
    /// Parameter sets evaluated.
    pub evaluations: usize,
    /// Distinct extinctions whose cloud terms were computed.
    pub distinct_extinctions: usize,
    /// Seconds per phase.
    pub timings: Timings,
    /// The search settings, seed included.
    pub settings: SearchConfig,
    /// Photo size, working size.
    pub photo_size: [usize; 2],
    /// The size the search compared at.
    pub working_size: [usize; 2],
    /// Cloud pixels of the photo's mask and of the render, at the working size.
    pub photo_cloud_pixels: usize,
    /// Render pixels that see the cloud.
    pub render_cloud_pixels: usize,
    /// Stored view samples.
    pub view_samples: usize,
    /// `"given"` (from `--mask`) or `"automatic"`.
    pub mask: &'static str,
    /// `"scene"` or `"photo"`.
    pub sky: &'static str,
    /// How the sun's direction was estimated, when it was (`null` when the scene gave it).
    pub sun: Option<crate::SunEstimate>,
    /// `"pixels"` or `"histograms"`: how the render was compared with the photo.
    pub comparison: &'static str,
    /// Intersection over union of the photo's compared cloud pixels and the render's cloud
    /// pixels, at the working size (what [`crate::Comparison::Auto`] decides by).
    pub mask_overlap: f64,
}

fn scene_error(e: cloudfit_scene::SceneError) -> EstimateError {
    EstimateError::Scene(e)
}

/// Linear radiance of a photo's codes.
fn decode(codes: &[[u8; 3]]) -> Vec<[f32; 3]> {
    codes.iter().map(|c| c.map(srgb_decode)).collect()
}

/// The photo's cloud mask and, when asked for, the sky behind it.
type MaskAndSky = (Vec<bool>, Option<Vec<[f32; 3]>>);

/// The photo's cloud mask (given or automatic) and the sky behind it, at the photo's size.
fn photo_mask_and_sky(
    photo: &Photo,
    photo_path: &Path,
    given_mask: Option<Vec<bool>>,
    need_sky: bool,
    scene: &Scene,
) -> Result<MaskAndSky, EstimateError> {
    let (w, h) = (photo.width, photo.height);
    let photo_error = |source| EstimateError::Photo {
        path: photo_path.display().to_string(),
        source,
    };
    let (cloud, fill_region) = match given_mask {
        Some(mask) => (mask.clone(), mask),
        None => {
            // The sky is filled behind the grown mask (faint edges included); the histogram
            // compares the pixels that visibly depart from the sky, without growth.
            let grown =
                cloud_mask(&photo.codes, w, h, &MaskConfig::default()).map_err(photo_error)?;
            let tight = cloud_mask(
                &photo.codes,
                w,
                h,
                &MaskConfig {
                    grow: 0,
                    ..MaskConfig::default()
                },
            )
            .map_err(photo_error)?;
            (tight.cloud(), grown.fill_region())
        }
    };
    let sky = if need_sky {
        let linear = decode(&photo.codes);
        let spec = &scene.camera;
        let camera = cloudfit_lightpath::Camera::new(
            spec.position,
            spec.look_at,
            spec.up,
            spec.fov_y_deg,
            w,
            h,
        )
        .map_err(|e| EstimateError::Setup(format!("{}: {e}", scene.path.display())))?;
        let directions: Vec<[f32; 3]> = (0..w * h)
            .map(|p| camera.ray_direction(p % w, p / w).as_vec3().to_array())
            .collect();
        match fill_sky_along(&linear, w, h, &fill_region, &directions) {
            Ok(sky) => Some(sky),
            // An overcast photo shows no sky: what lies behind the cloud is the cloud deck
            // itself, so take its median colour as a constant sky.
            Err(cloudfit_atmosphere::photo::PhotoError::NoSky { .. }) => {
                Some(vec![median_colour(&linear, &cloud); w * h])
            }
            Err(e) => return Err(photo_error(e)),
        }
    } else {
        None
    };
    Ok((cloud, sky))
}

/// Runs the estimation of `job`, writing into its folder: `params.json`, `render.png`,
/// `render.exr`, `composite.png`, `convergence.png`, `report.json`, `mask.png` and `sky.png`.
///
/// # Errors
/// An [`EstimateError`] naming the file and the problem; nothing is written before the inputs
/// have been read and checked.
pub fn run_estimate(
    job: &EstimateJob,
    progress: &mut dyn FnMut(&Progress),
) -> Result<EstimateReport, EstimateError> {
    let start = Instant::now();
    let mut timings = Timings::default();
    if job.max_size < 16 {
        return Err(EstimateError::Input(format!(
            "the working size (--max-size) is {} pixels; it must be at least 16",
            job.max_size
        )));
    }
    let scene = cloudfit_scene::load_scene(&job.scene).map_err(scene_error)?;
    let photo = cloudfit_scene::load_photo(&job.photo).map_err(scene_error)?;
    let (full_w, full_h) = scene
        .resolve_size(Some(photo.size()))
        .map_err(|e| EstimateError::Input(format!("{}: {e}", job.photo.display())))?;
    check_outputs(job, &scene)?;
    // Without a direction in the scene (or when asked), the sun's direction is estimated too.
    let given_sun = scene.sun.direction.filter(|_| !job.search.estimate_sun);
    timings.load = start.elapsed().as_secs_f64();

    // The working image.
    let t = Instant::now();
    let sky_from_photo = matches!(scene.sky, SkySpec::Photo);
    // The photo's cloud and sky are found at the working size (the sky is smooth, the mask only
    // feeds histograms) and scaled up for the full-size outputs.
    let work_photo = photo.resized(job.max_size);
    let (w, h) = (work_photo.width, work_photo.height);
    let given_mask = match &job.mask {
        Some(path) => {
            let mask = cloudfit_scene::load_mask(path, full_w, full_h).map_err(scene_error)?;
            if mask.iter().all(|&m| m) {
                return Err(EstimateError::Input(format!(
                    "{}: the mask is white everywhere, so no pixel is sky; a mask is white on the cloud and black elsewhere",
                    path.display()
                )));
            }
            Some(mask)
        }
        None => None,
    };
    let (work_mask, work_sky_radiance) = photo_mask_and_sky(
        &work_photo,
        &job.photo,
        given_mask
            .as_ref()
            .map(|m| cloudfit_scene::resize_mask(m, full_w, full_h, w, h)),
        sky_from_photo,
        &scene,
    )?;
    let full_mask = given_mask.unwrap_or_else(|| upscale_nearest(&work_mask, w, h, full_w, full_h));
    let full_sky = work_sky_radiance
        .as_ref()
        .map(|sky| upscale_bilinear(sky, w, h, full_w, full_h));
    let photo_cloud_pixels = work_mask.iter().filter(|&&m| m).count();
    if photo_cloud_pixels == 0 {
        return Err(EstimateError::Input(format!(
            "{}: the cloud mask is empty at the working size {w}x{h}",
            job.mask.as_deref().unwrap_or(&job.photo).display()
        )));
    }
    let work_sky = match work_sky_radiance {
        Some(radiance) => Sky::Image {
            width: w,
            height: h,
            radiance,
        },
        None => scene.sky.to_sky().unwrap_or(Sky::Constant([0.0; 3])),
    };
    timings.photo = t.elapsed().as_secs_f64();

    let mut search_config = job.search.clone();
    if search_config.sun.pixel_block == 0 {
        // A JPEG drops fine detail, and a photo shrunk to the working size holds area means
        // where the render holds point samples: both are compared by block means.
        let resized = (w, h) != (full_w, full_h);
        search_config.sun.pixel_block = if is_jpeg(&job.photo) || resized { 4 } else { 1 };
    }

    // Precompute once.
    let stage = Stage::new(&scene, w, h, work_sky, &job.precompute)?;
    let sky_image = stage.sky_image();
    let work_linear = decode(&work_photo.codes);
    search_config.fit_sky_level = sky_from_photo;
    let (sun_direction, sun_estimate) = match given_sun {
        Some(direction) => (direction, None),
        None => {
            let t = Instant::now();
            let config = &search_config;
            let estimate = crate::estimate_sun(
                &stage,
                &work_linear,
                &work_mask,
                &sky_image,
                &crate::search::fit_ranges(config, stage.air_distance),
                &config.sun,
                &mut |step, total| {
                    progress(&Progress {
                        phase: "sun",
                        step,
                        total,
                        best: f64::NAN,
                    })
                },
            )
            .map_err(|e| match e {
                EstimateError::Input(message) => {
                    EstimateError::Input(format!("{}: {message}", job.photo.display()))
                }
                other => other,
            })?;
            timings.sun_search = t.elapsed().as_secs_f64();
            (DVec3::from_array(estimate.direction), Some(estimate))
        }
    };
    let t = Instant::now();
    let sun_depth = stage.sun_depth(sun_direction, &job.precompute.sun)?;
    timings.sun_depth = t.elapsed().as_secs_f64();

    let mut compared_mask = work_mask.clone();
    if job.mask.is_none() {
        // An automatic mask holds what departs visibly from the sky, with holes filled; compare
        // the photo's pixels that depart from the render's sky by the visibility threshold, and
        // the render's likewise, so both sides hold the same kind of pixel.
        search_config.visibility_threshold = Some(VISIBILITY_THRESHOLD);
        for ((keep, code), sky) in compared_mask
            .iter_mut()
            .zip(&work_photo.codes)
            .zip(&sky_image)
        {
            if *keep {
                let departure = (0..3)
                    .map(|c| (i32::from(code[c]) - i32::from(srgb_code(sky[c]))).abs())
                    .max()
                    .unwrap_or(0);
                *keep = f64::from(departure) >= VISIBILITY_THRESHOLD;
            }
        }
        let compared = compared_mask.iter().filter(|&&m| m).count();
        if compared == 0 {
            return Err(EstimateError::Input(format!(
                "{}: no pixel of the cloud mask departs visibly from the sky",
                job.photo.display()
            )));
        }
        search_config.photo_cloud_pixels = Some(compared);
    }
    // The photo's histograms over its compared cloud pixels.
    let target = target_histograms(&work_photo.codes, &compared_mask)?;
    // Pixel by pixel when the photo shows the volume's own cloud (or when asked).
    let t = Instant::now();
    // Which pixels see the cloud, for the choice and the report: a coarser march suffices.
    let render_mask = stage.cloud_pixels(&cloudfit_lightpath::ViewConfig {
        step: job.precompute.view.step.max(0.5),
    });
    let overlap = mask_overlap(&compared_mask, &render_mask);
    let match_pixels = match search_config.comparison {
        crate::Comparison::Pixels => true,
        crate::Comparison::Histograms => false,
        crate::Comparison::Auto => sun_estimate.is_some() || overlap >= crate::PIXEL_MATCH_OVERLAP,
    };
    // The pixel fit needs the samples of the pixels it compares only.
    let samples = if match_pixels {
        let fitted = crate::sun::usable_pixels(
            &work_linear,
            &work_mask,
            search_config.sun.final_pixels,
            w,
            search_config.sun.pixel_block,
        );
        stage.view_samples_of(
            &sun_depth,
            &fitted,
            &cloudfit_lightpath::ViewConfig {
                step: search_config.sun.fit_view_step,
            },
        )?
    } else {
        stage.view_samples(&sun_depth, &job.precompute.view)?
    };
    timings.view_samples = t.elapsed().as_secs_f64();
    let sky_per_cloud: Vec<[f32; 3]> = samples
        .cloud_pixels()
        .iter()
        .map(|&p| sky_image[p as usize])
        .collect();
    let result: SearchResult = if match_pixels {
        let mut result = crate::search::search_pixels(
            &samples,
            &sky_per_cloud,
            &work_linear,
            &work_mask,
            target,
            stage.sun_color,
            stage.air_distance,
            &search_config,
        )?;
        // The sun search's progress, then the fit's, as similarities of their pixel residuals.
        let sun_seconds = sun_estimate.as_ref().map_or(0.0, |sun| sun.seconds);
        let fit_history = std::mem::take(&mut result.history);
        result.history = sun_estimate
            .iter()
            .flat_map(|sun| sun.history.iter())
            .enumerate()
            .map(|(i, &(seconds, rms))| crate::HistoryEntry {
                seconds,
                generation: i,
                best: 1.0 / (1.0 + 255.0 * rms),
                mean: f64::NAN,
                phase: "sun",
            })
            .collect();
        result
            .history
            .extend(fit_history.into_iter().map(|entry| crate::HistoryEntry {
                seconds: sun_seconds + entry.seconds,
                ..entry
            }));
        result
    } else {
        search(
            &samples,
            &sky_per_cloud,
            target,
            stage.sun_color,
            stage.air_distance,
            &search_config,
            progress,
        )?
    };
    timings.ga = result.ga_seconds;
    timings.refine = result.refine_seconds;

    // Final render at the photo's full size (with the working stage when that is the size: its
    // sky is then the full one too, and building a stage copies the grid).
    let t = Instant::now();
    let resized_stage;
    let full_stage = if (full_w, full_h) == (w, h) {
        &stage
    } else {
        resized_stage = Stage::new(
            &scene,
            full_w,
            full_h,
            match full_sky {
                Some(radiance) => Sky::Image {
                    width: full_w,
                    height: full_h,
                    radiance,
                },
                None => scene.sky.to_sky().unwrap_or(Sky::Constant([0.0; 3])),
            },
            &job.precompute,
        )?;
        &resized_stage
    };
    // The histogram search's samples are every pixel's light paths at the photo's size: when
    // they were marched at the render's step, the render is theirs.
    let from_samples = job.precompute.final_render_from_samples
        && !match_pixels
        && (full_w, full_h) == (w, h)
        && job.precompute.view.step == job.precompute.render.step;
    let image = if from_samples {
        stage.render_samples(&sun_depth, &samples, &result.params, &job.precompute.render)?
    } else {
        full_stage.render(&sun_depth, &result.params, &job.precompute.render)?
    };
    timings.final_render = t.elapsed().as_secs_f64();
    // The pixel fit saw only its pixels: report eq. 5 of the final render against the photo,
    // each over its own cloud pixels.
    let (similarity, channel_similarity) = if match_pixels {
        final_similarity(&photo.codes, &full_mask, &image)?
    } else {
        (result.similarity, result.channel_similarity)
    };

    let t = Instant::now();
    let report = EstimateReport {
        version: env!("CARGO_PKG_VERSION"),
        params: result.params,
        similarity,
        channel_similarity,
        history: result.history.clone(),
        generations: result.generations,
        stop_reason: result.stop_reason.clone(),
        evaluations: result.evaluations,
        distinct_extinctions: result.distinct_extinctions,
        timings: Timings::default(),
        settings: search_config.clone(),
        photo_size: [full_w, full_h],
        working_size: [w, h],
        photo_cloud_pixels,
        render_cloud_pixels: render_mask.iter().filter(|&&m| m).count(),
        view_samples: samples.sample_count(),
        mask: if job.mask.is_some() {
            "given"
        } else {
            "automatic"
        },
        sky: if sky_from_photo { "photo" } else { "scene" },
        sun: sun_estimate,
        comparison: if match_pixels { "pixels" } else { "histograms" },
        mask_overlap: overlap,
    };
    let estimated_sun = report.sun.as_ref().map(|_| sun_direction);
    write_outputs(
        job,
        &photo,
        &full_mask,
        full_stage,
        &image,
        &result,
        estimated_sun,
    )?;
    timings.write = t.elapsed().as_secs_f64();
    timings.total = start.elapsed().as_secs_f64();
    let report = EstimateReport { timings, ..report };
    cloudfit_scene::write_json(&job.out_dir.join("report.json"), &report).map_err(scene_error)?;
    Ok(report)
}

/// Whether the file at `path` is a JPEG (it starts with the JPEG start-of-image marker).
fn is_jpeg(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 3];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok()
        && magic == [0xFF, 0xD8, 0xFF]
}

/// Intersection over union of two masks (1 when both are empty).
fn mask_overlap(a: &[bool], b: &[bool]) -> f64 {
    let (mut both, mut either) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        both += usize::from(x && y);
        either += usize::from(x || y);
    }
    if either == 0 {
        1.0
    } else {
        both as f64 / either as f64
    }
}

/// Refuses an output folder that is a file, or whose files would overwrite an input.
fn check_outputs(job: &EstimateJob, scene: &Scene) -> Result<(), EstimateError> {
    if job.out_dir.exists() && !job.out_dir.is_dir() {
        return Err(EstimateError::Input(format!(
            "{}: the output folder is an existing file",
            job.out_dir.display()
        )));
    }
    let inputs: Vec<&Path> = [
        Some(job.scene.as_path()),
        Some(job.photo.as_path()),
        job.mask.as_deref(),
        Some(scene.volume_path.as_path()),
    ]
    .into_iter()
    .flatten()
    .collect();
    for name in OUTPUT_NAMES {
        cloudfit_scene::check_output_not_input(&job.out_dir.join(name), &inputs)
            .map_err(scene_error)?;
    }
    Ok(())
}

const OUTPUT_NAMES: [&str; 8] = [
    "params.json",
    "render.png",
    "render.exr",
    "composite.png",
    "convergence.png",
    "report.json",
    "mask.png",
    "sky.png",
];

/// Writes every output of `run_estimate` but `report.json` (written last, with the timings).
fn write_outputs(
    job: &EstimateJob,
    photo: &Photo,
    photo_mask: &[bool],
    stage: &Stage,
    image: &Image,
    result: &SearchResult,
    estimated_sun: Option<DVec3>,
) -> Result<(), EstimateError> {
    let dir = &job.out_dir;
    std::fs::create_dir_all(dir)
        .map_err(|e| EstimateError::Setup(format!("{}: cannot create: {e}", dir.display())))?;
    let (w, h) = (image.width, image.height);
    cloudfit_scene::write_params(&dir.join("params.json"), &result.params, estimated_sun)
        .map_err(scene_error)?;
    cloudfit_scene::write_png_linear(&dir.join("render.png"), w, h, &image.pixels)
        .map_err(scene_error)?;
    cloudfit_scene::write_exr(&dir.join("render.exr"), w, h, &image.pixels).map_err(scene_error)?;
    // The render over the photo: where the cloud lets the background through (transmittance E),
    // the photo replaces the sky the render put there: composite = render + (photo - sky) E, in
    // linear light. Opaque pixels are the render, faint rims fade into the photo without a halo.
    let sky_image = stage.sky_image();
    let composite: Vec<[u8; 3]> = image
        .pixels
        .iter()
        .zip(&image.cloud)
        .zip(&image.transmittance)
        .zip(photo.codes.iter().zip(&sky_image))
        .map(|(((p, &cloud), &e), (code, sky))| {
            if cloud {
                [0, 1, 2].map(|c| srgb_code(p[c] + (srgb_decode(code[c]) - sky[c]) * e))
            } else {
                *code
            }
        })
        .collect();
    cloudfit_scene::write_png_codes(&dir.join("composite.png"), w, h, &composite)
        .map_err(scene_error)?;
    cloudfit_scene::write_mask_png(&dir.join("mask.png"), w, h, photo_mask).map_err(scene_error)?;
    cloudfit_scene::write_png_linear(&dir.join("sky.png"), w, h, &sky_image)
        .map_err(scene_error)?;
    let phase = |name: &str, value: fn(&crate::HistoryEntry) -> f64| -> Vec<(f64, f64)> {
        result
            .history
            .iter()
            .filter(|e| e.phase == name)
            .map(|e| (e.seconds, value(e)))
            .collect()
    };
    let ga_best = phase("ga", |e| e.best);
    let ga_mean = phase("ga", |e| e.mean);
    let refine_best = phase("refine", |e| e.best);
    let sun_best = phase("sun", |e| e.best);
    let fit_best = phase("pixel fit", |e| e.best);
    let all_series = [
        plot::PlotSeries {
            label: "sun search: 1 / (1 + 255 RMS)",
            points: &sun_best,
            color: [200, 140, 20],
        },
        plot::PlotSeries {
            label: "pixel fit: 1 / (1 + 255 RMS)",
            points: &fit_best,
            color: [130, 40, 160],
        },
        plot::PlotSeries {
            label: "genetic search: best (eq. 5)",
            points: &ga_best,
            color: [200, 40, 40],
        },
        plot::PlotSeries {
            label: "genetic search: mean (eq. 5)",
            points: &ga_mean,
            color: [40, 90, 200],
        },
        plot::PlotSeries {
            label: "refinement: 1 / (1 + EMD)",
            points: &refine_best,
            color: [30, 150, 60],
        },
    ];
    // Only the curves that have a point (the mean exists when the search scores by eq. 5).
    let series: Vec<plot::PlotSeries<'_>> = all_series
        .into_iter()
        .filter(|s| s.points.iter().any(|p| p.1.is_finite()))
        .collect();
    let (pw, ph) = (800, 500);
    let pixels = plot::render_plot(&plot::PlotSpec {
        title: "Similarity to the photo",
        x_label: "time (s)",
        y_label: "similarity",
        series: &series,
        width: pw,
        height: ph,
    });
    cloudfit_scene::write_png_codes(&dir.join("convergence.png"), pw, ph, &pixels)
        .map_err(scene_error)?;
    Ok(())
}

/// The photo's histogram per channel over the mask's pixels.
fn target_histograms(
    codes: &[[u8; 3]],
    mask: &[bool],
) -> Result<[ChannelHistogram; 3], EstimateError> {
    let channel = |c: usize| {
        ChannelHistogram::from_codes(
            codes
                .iter()
                .zip(mask)
                .filter(|(_, m)| **m)
                .map(|(code, _)| code[c]),
            256,
        )
        .map_err(|e| EstimateError::Input(format!("photo histogram: {e}")))
    };
    Ok([channel(0)?, channel(1)?, channel(2)?])
}

/// Eq. 5 between the photo over `photo_mask` and `image` over its cloud pixels, and per channel.
fn final_similarity(
    codes: &[[u8; 3]],
    photo_mask: &[bool],
    image: &Image,
) -> Result<(f64, [f64; 3]), EstimateError> {
    let target = target_histograms(codes, photo_mask)?;
    let rendered: Vec<[u8; 3]> = image.pixels.iter().map(|p| p.map(srgb_code)).collect();
    let render = target_histograms(&rendered, &image.cloud)?;
    let mut channel = [0.0; 3];
    for c in 0..3 {
        channel[c] = target[c]
            .similarity_counts(render[c].counts(), render[c].total())
            .map_err(|e| EstimateError::Input(format!("render histogram: {e}")))?;
    }
    Ok((channel.iter().sum::<f64>() / 3.0, channel))
}

/// The per-channel median of the pixels where `mask` holds (of all pixels when none does).
fn median_colour(pixels: &[[f32; 3]], mask: &[bool]) -> [f32; 3] {
    let chosen: Vec<&[f32; 3]> = if mask.iter().any(|&m| m) {
        pixels
            .iter()
            .zip(mask)
            .filter(|(_, m)| **m)
            .map(|(p, _)| p)
            .collect()
    } else {
        pixels.iter().collect()
    };
    [0, 1, 2].map(|c| {
        let mut values: Vec<f32> = chosen.iter().map(|p| p[c]).collect();
        values.sort_by(f32::total_cmp);
        values.get(values.len() / 2).copied().unwrap_or(0.0)
    })
}

/// Nearest-neighbour resampling of a mask (or any per-pixel label) to another size.
pub(crate) fn upscale_nearest<T: Copy>(
    mask: &[T],
    width: usize,
    height: usize,
    new_width: usize,
    new_height: usize,
) -> Vec<T> {
    if (width, height) == (new_width, new_height) {
        return mask.to_vec();
    }
    let mut out = Vec::with_capacity(new_width * new_height);
    for y in 0..new_height {
        let sy = (y * height / new_height).min(height - 1);
        for x in 0..new_width {
            let sx = (x * width / new_width).min(width - 1);
            out.push(mask[sy * width + sx]);
        }
    }
    out
}

/// Bilinear resampling of a linear image to another size (pixel centres aligned).
fn upscale_bilinear(
    pixels: &[[f32; 3]],
    width: usize,
    height: usize,
    new_width: usize,
    new_height: usize,
) -> Vec<[f32; 3]> {
    if (width, height) == (new_width, new_height) {
        return pixels.to_vec();
    }
    let source = |new: usize, old: usize, i: usize| -> (usize, usize, f32) {
        let x = ((i as f64 + 0.5) * old as f64 / new as f64 - 0.5).clamp(0.0, (old - 1) as f64);
        let x0 = x.floor() as usize;
        (x0, (x0 + 1).min(old - 1), (x - x0 as f64) as f32)
    };
    let mut out = Vec::with_capacity(new_width * new_height);
    for y in 0..new_height {
        let (y0, y1, fy) = source(new_height, height, y);
        for x in 0..new_width {
            let (x0, x1, fx) = source(new_width, width, x);
            let at = |xx: usize, yy: usize| pixels[yy * width + xx];
            let (a, b, c, d) = (at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1));
            out.push([0, 1, 2].map(|ch| {
                let top = a[ch] + (b[ch] - a[ch]) * fx;
                let bottom = c[ch] + (d[ch] - c[ch]) * fx;
                top + (bottom - top) * fy
            }));
        }
    }
    out
}

/// What `cloudfit render` needs.
#[derive(Clone, Debug)]
pub struct RenderJob {
    /// The scene file.
    pub scene: PathBuf,
    /// The parameters file.
    pub params: PathBuf,
    /// The output image: `.exr` (linear float) or `.png` (sRGB 8-bit).
    pub out: PathBuf,
    /// A photo whose sky to use when the scene's sky is `"photo"` (its size is the image size).
    pub photo: Option<PathBuf>,
    /// A cloud mask for that photo.
    pub mask: Option<PathBuf>,
    /// Renderer settings.
    pub render: RenderConfig,
}

/// Renders `job.scene` with `job.params` into `job.out`; returns the image's size and the
/// number of cloud pixels.
///
/// # Errors
/// An [`EstimateError`] naming the file and the problem.
pub fn run_render(job: &RenderJob) -> Result<(usize, usize, usize), EstimateError> {
    let scene = cloudfit_scene::load_scene(&job.scene).map_err(scene_error)?;
    let (params, sun_override) = cloudfit_scene::load_params(&job.params).map_err(scene_error)?;
    let extension = job
        .out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(extension.as_deref(), Some("exr" | "png")) {
        return Err(EstimateError::Input(format!(
            "{}: the output must end in .exr or .png",
            job.out.display()
        )));
    }
    let mut inputs = vec![
        job.scene.as_path(),
        job.params.as_path(),
        scene.volume_path.as_path(),
    ];
    inputs.extend(job.photo.as_deref());
    inputs.extend(job.mask.as_deref());
    cloudfit_scene::check_output_not_input(&job.out, &inputs).map_err(scene_error)?;
    let sun_direction: DVec3 = sun_override.or(scene.sun.direction).ok_or_else(|| {
        EstimateError::Input(format!(
            "{}: the sun has no direction, and {} gives no \"sun_direction\"",
            job.scene.display(),
            job.params.display()
        ))
    })?;
    let (width, height, sky) = match (&scene.sky, &job.photo) {
        (SkySpec::Photo, None) => {
            return Err(EstimateError::Input(format!(
                "{}: the sky is \"photo\": give the photo with --photo",
                job.scene.display()
            )));
        }
        (spec, Some(photo_path)) => {
            let photo = cloudfit_scene::load_photo(photo_path).map_err(scene_error)?;
            let (w, h) = scene
                .resolve_size(Some(photo.size()))
                .map_err(|e| EstimateError::Input(format!("{}: {e}", photo_path.display())))?;
            match spec.to_sky() {
                Some(sky) => (w, h, sky),
                None => {
                    let given = match &job.mask {
                        Some(path) => {
                            Some(cloudfit_scene::load_mask(path, w, h).map_err(scene_error)?)
                        }
                        None => None,
                    };
                    let (_, sky) = photo_mask_and_sky(&photo, photo_path, given, true, &scene)?;
                    let radiance = sky.unwrap_or_default();
                    (
                        w,
                        h,
                        Sky::Image {
                            width: w,
                            height: h,
                            radiance,
                        },
                    )
                }
            }
        }
        (spec, None) => {
            let (w, h) = scene.resolve_size(None).map_err(scene_error)?;
            (w, h, spec.to_sky().unwrap_or(Sky::Constant([0.0; 3])))
        }
    };
    let precompute = PrecomputeConfig::default();
    let stage = Stage::new(&scene, width, height, sky, &precompute)?;
    let sun_depth = stage.sun_depth(sun_direction, &precompute.sun)?;
    let image = stage.render(&sun_depth, &params, &job.render)?;
    if extension.as_deref() == Some("exr") {
        cloudfit_scene::write_exr(&job.out, width, height, &image.pixels).map_err(scene_error)?;
    } else {
        cloudfit_scene::write_png_linear(&job.out, width, height, &image.pixels)
            .map_err(scene_error)?;
    }
    Ok((width, height, image.cloud.iter().filter(|&&c| c).count()))
}
