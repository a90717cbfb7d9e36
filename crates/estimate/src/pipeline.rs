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

use crate::{EstimateError, PrecomputeConfig, Progress, SearchConfig, SearchResult, Stage};

/// With an automatic mask, a pixel counts as visibly cloudy when one of its channels departs from
/// the sky behind it by at least this many code values (in the photo and in the render alike).
pub const VISIBILITY_THRESHOLD: f64 = 2.0;

/// How many pixels beyond a given cloud mask the sky behind the cloud is filled (read from the
/// photo only further out).
pub const SKY_FILL_MARGIN: usize = 3;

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
    /// What the photo made of them.
    pub photo_facts: crate::PhotoFacts,
    /// The parameters that ended within one step of the search's grid of a bound of their
    /// range, with what to change.
    pub pinned: Vec<Pinned>,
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
    /// Over which pixels the similarity compares the photo and the render: `"same pixels"`
    /// (the photo's cloud mask, in both) or `"own cloud pixels"` (each image's cloud).
    pub compared: &'static str,
    /// Intersection over union of the photo's cloud mask and the render's cloud pixels, at the
    /// working size.
    pub mask_overlap: f64,
    /// The smaller of the fractions of the photo's and the render's cloud pixels that lie
    /// within [`crate::ALIGNED_WITHIN_PIXELS`] of the other's (what [`crate::Comparison::Auto`]
    /// decides by: the photo shows the volume's own cloud from at least
    /// [`crate::PIXEL_MATCH_OVERLAP`] on).
    pub mask_alignment: f64,
}

pub(crate) fn scene_error(e: cloudfit_scene::SceneError) -> EstimateError {
    EstimateError::Scene(e)
}

/// Linear radiance of a photo's codes.
pub(crate) fn decode(codes: &[[u8; 3]]) -> Vec<[f32; 3]> {
    codes.iter().map(|c| c.map(srgb_decode)).collect()
}

/// The photo's cloud mask and, when asked for, the sky behind it.
type MaskAndSky = (Vec<bool>, Option<Vec<[f32; 3]>>);

/// The photo's cloud mask (given or automatic) and the sky behind it, at the photo's size; with
/// `sun` (the unit vector toward it, when known) the sky's model has a glow around it.
pub(crate) fn photo_mask_and_sky(
    photo: &Photo,
    photo_path: &Path,
    given_mask: Option<Vec<bool>>,
    need_sky: bool,
    scene: &Scene,
    sun: Option<DVec3>,
) -> Result<MaskAndSky, EstimateError> {
    let (w, h) = (photo.width, photo.height);
    let photo_error = |source| EstimateError::Photo {
        path: photo_path.display().to_string(),
        source,
    };
    let (cloud, fill_region) = match given_mask {
        Some(mask) => {
            // A mask drawn by hand may leave the cloud's faint rim outside it: the sky is
            // filled from pixels a few pixels further out.
            let fill = crate::masks::grown(&mask, w, h, SKY_FILL_MARGIN);
            (mask, fill)
        }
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
        let filled = match sun {
            Some(sun) => cloudfit_atmosphere::photo::fill_sky_around_sun(
                &linear,
                w,
                h,
                &fill_region,
                &directions,
                sun.as_vec3().to_array(),
            ),
            None => fill_sky_along(&linear, w, h, &fill_region, &directions),
        };
        match filled {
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
    let inputs = crate::EstimateInputs::load(job)?;
    let setup = crate::EstimateSetup::new(job, &inputs, progress)?;
    let result = setup.search(progress)?;
    let mut timings = setup.timings.clone();
    timings.ga = result.ga_seconds;
    timings.refine = result.refine_seconds;

    let t = Instant::now();
    let (full_stage, image) = final_render(job, &setup, &result.params)?;
    let full_stage = full_stage.as_ref().unwrap_or(&setup.stage);
    timings.final_render = t.elapsed().as_secs_f64();
    // The pixel fit saw only its pixels: report eq. 5 of the final render against the photo.
    let choice = &setup.choice;
    let same_pixels = choice.same_pixels || choice.pixels && choice.alignment.aligned();
    let (similarity, channel_similarity) = if choice.pixels {
        final_similarity(&inputs.photo.codes, &inputs.full_mask, &image, same_pixels)?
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
        settings: setup.config.clone(),
        photo_facts: setup.facts,
        pinned: pinned_parameters(&result.params, &setup.config),
        photo_size: [inputs.photo.width, inputs.photo.height],
        working_size: [inputs.work_photo.width, inputs.work_photo.height],
        photo_cloud_pixels: inputs.work_mask.iter().filter(|&&m| m).count(),
        render_cloud_pixels: setup.render_mask.iter().filter(|&&m| m).count(),
        view_samples: setup.compared.sample_count(),
        mask: if job.mask.is_some() {
            "given"
        } else {
            "automatic"
        },
        sky: if inputs.sky_from_photo() {
            "photo"
        } else {
            "scene"
        },
        sun: setup.sun_estimate.clone(),
        comparison: if choice.pixels {
            "pixels"
        } else {
            "histograms"
        },
        compared: if same_pixels {
            "same pixels"
        } else {
            "own cloud pixels"
        },
        mask_overlap: choice.alignment.iou,
        mask_alignment: choice.alignment.within,
    };
    let estimated_sun = report.sun.as_ref().map(|_| setup.sun_direction);
    write_outputs(
        job,
        &inputs.photo,
        &inputs.full_mask,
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

/// The final full-quality render at the photo's full size, and the stage of that size when it
/// is not the working one. The histogram search's samples are every pixel's light paths at the
/// working size: when that is the photo's size and they were marched at the render's step, the
/// render is theirs.
fn final_render<'a>(
    job: &EstimateJob,
    setup: &crate::EstimateSetup<'a>,
    params: &cloudfit_integrator::Params,
) -> Result<(Option<Stage<'a>>, Image), EstimateError> {
    let inputs = setup.inputs;
    let full = (inputs.photo.width, inputs.photo.height);
    let working = (inputs.work_photo.width, inputs.work_photo.height);
    let render = &job.precompute.render;
    if full == working {
        let every_pixel = setup
            .every_pixel
            .as_ref()
            .filter(|_| job.precompute.final_render_from_samples)
            .filter(|_| job.precompute.view.step == render.step);
        let image = match every_pixel {
            Some(samples) => {
                setup
                    .stage
                    .render_samples(&setup.sun_depth, samples, params, render)?
            }
            None => setup.stage.render(&setup.sun_depth, params, render)?,
        };
        return Ok((None, image));
    }
    let sky = match &inputs.full_sky {
        Some(radiance) => Sky::Image {
            width: full.0,
            height: full.1,
            radiance: radiance.clone(),
        },
        None => inputs.scene.sky.to_sky().unwrap_or(Sky::Constant([0.0; 3])),
    };
    let stage = Stage::new(&inputs.scene, full.0, full.1, sky, &job.precompute)?;
    let image = stage.render(&setup.sun_depth, params, render)?;
    Ok((Some(stage), image))
}

/// A parameter that ended at a bound of its range: the estimate there says only that the best
/// lies at or past the bound.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Pinned {
    /// The parameter's name, as `params.json` writes it.
    pub parameter: &'static str,
    /// Its estimate.
    pub value: f64,
    /// The bound it ended at.
    pub bound: f64,
    /// What to change.
    pub advice: &'static str,
}

/// The parameters of `params` that lie within one step of the search's grid (a 255th of the
/// range for the genes, a 20th for the air, the paper's 0.1 of 0..2) of a bound.
pub fn pinned_parameters(params: &Params, config: &SearchConfig) -> Vec<Pinned> {
    let ranges = &config.ranges;
    let checks = [
        ("extinction", params.extinction, ranges.extinction, 255.0),
        ("albedo", params.albedo, ranges.albedo, 255.0),
        ("ambient", params.ambient, ranges.ambient, 255.0),
        (
            "air_extinction[0]",
            params.air_extinction[0],
            ranges.air_extinction,
            20.0,
        ),
        (
            "air_extinction[1]",
            params.air_extinction[1],
            ranges.air_extinction,
            20.0,
        ),
        (
            "air_extinction[2]",
            params.air_extinction[2],
            ranges.air_extinction,
            20.0,
        ),
    ];
    let mut pinned = Vec::new();
    for (parameter, value, range, steps) in checks {
        let step = (range.max - range.min) / steps;
        if step.is_nan() || step <= 0.0 {
            continue;
        }
        let (bound, at_max) = if value - range.min < step {
            (range.min, false)
        } else if range.max - value < step {
            (range.max, true)
        } else {
            continue;
        };
        pinned.push(Pinned {
            parameter,
            value,
            bound,
            advice: pin_advice(parameter, at_max),
        });
    }
    pinned
}

/// What to change when `parameter` ends at its range's maximum (`at_max`) or minimum.
fn pin_advice(parameter: &str, at_max: bool) -> &'static str {
    match (parameter, at_max) {
        ("extinction", true) => {
            "raise the extinction range's maximum, or the scene's density_scale (the extinction is per unit density and length)"
        }
        ("extinction", false) => {
            "lower the extinction range's minimum or the scene's density_scale; a cloud this thin may also mean the mask holds sky"
        }
        ("ambient", false) => {
            "the photo's cloud is darker than the render's with no ambient light: check that the mask holds only cloud (not ground or shadowed terrain) and the sun's colour"
        }
        (_, false) if parameter.starts_with("air") => {
            "no haze fits: check the sky behind the cloud (sky.png) and the atmosphere distance, or lower the air range's minimum"
        }
        (_, true) if parameter.starts_with("air") => {
            "raise the air range's maximum, or the atmosphere distance; check that the mask holds cloud and not haze"
        }
        (_, true) => "raise the range's maximum, or check the mask and the sun's colour",
        (_, false) => "lower the range's minimum, or check the mask and the sun's colour",
    }
}

/// Puts the sun search's progress before the pixel fit's in `result`'s history, as
/// similarities of their pixel residuals, the fit's seconds counted from the sun search's start.
pub(crate) fn prepend_sun_history(result: &mut SearchResult, sun: Option<&crate::SunEstimate>) {
    let sun_seconds = sun.map_or(0.0, |sun| sun.seconds);
    let fit_history = std::mem::take(&mut result.history);
    result.history = sun
        .iter()
        .flat_map(|sun| sun.history.iter())
        .enumerate()
        .map(|(i, &(seconds, rms))| crate::HistoryEntry {
            seconds,
            generation: i,
            best: f64::NAN,
            mean: f64::NAN,
            own: 1.0 / (1.0 + 255.0 * rms),
            phase: crate::Phase::Sun,
        })
        .collect();
    result
        .history
        .extend(fit_history.into_iter().map(|entry| crate::HistoryEntry {
            seconds: sun_seconds + entry.seconds,
            ..entry
        }));
}

/// Whether the file at `path` is a JPEG (it starts with the JPEG start-of-image marker).
pub(crate) fn is_jpeg(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 3];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok()
        && magic == [0xFF, 0xD8, 0xFF]
}

/// Refuses an output folder that is a file, or whose files would overwrite an input.
pub(crate) fn check_outputs(job: &EstimateJob, scene: &Scene) -> Result<(), EstimateError> {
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
    write_convergence_plot(&dir.join("convergence.png"), &result.history)
}

/// What a convergence curve measures; each measure gets its own panel of `convergence.png`, eq. 5
/// the first and largest, so that no axis mixes two measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Measure {
    /// Eq. 5, the colour-histogram similarity (1/3 to 1).
    Eq5,
    /// The pixel fits' `1 / (1 + 255 RMS)` of the linear residuals.
    PixelRms,
    /// The refinement's `1 / (1 + EMD)`.
    Emd,
}

impl Measure {
    /// The panels, top to bottom.
    const ALL: [Measure; 3] = [Measure::Eq5, Measure::PixelRms, Measure::Emd];

    /// The panel's y label.
    fn y_label(self) -> &'static str {
        match self {
            Measure::Eq5 => "similarity (eq. 5)",
            Measure::PixelRms => "1 / (1 + 255 RMS)",
            Measure::Emd => "1 / (1 + EMD)",
        }
    }
}

/// One curve of `convergence.png`: a history value of one phase.
struct Curve {
    /// The history entries' phase.
    phase: crate::Phase,
    /// The value drawn against seconds.
    value: fn(&crate::HistoryEntry) -> f64,
    /// The legend text.
    label: &'static str,
    /// The line colour, sRGB.
    color: [u8; 3],
    /// The panel it is drawn in: once a phase reports eq. 5, its line says `Measure::Eq5`.
    measure: Measure,
}

/// The curves in the order the phases run, one line each.
#[rustfmt::skip]
const CURVES: [Curve; 8] = [
    Curve { phase: crate::Phase::PixelFit, value: |e| e.best, label: "pixel fit", color: [130, 40, 160], measure: Measure::Eq5 },
    Curve { phase: crate::Phase::Genetic, value: |e| e.best, label: "genetic search: best", color: [200, 40, 40], measure: Measure::Eq5 },
    Curve { phase: crate::Phase::Genetic, value: |e| e.mean, label: "genetic search: mean", color: [40, 90, 200], measure: Measure::Eq5 },
    Curve { phase: crate::Phase::Refinement, value: |e| e.best, label: "refinement", color: [30, 150, 60], measure: Measure::Eq5 },
    Curve { phase: crate::Phase::Polish, value: |e| e.best, label: "polish", color: [230, 120, 0], measure: Measure::Eq5 },
    Curve { phase: crate::Phase::Sun, value: |e| e.own, label: "sun search", color: [200, 140, 20], measure: Measure::PixelRms },
    Curve { phase: crate::Phase::PixelFit, value: |e| e.own, label: "pixel fit", color: [130, 40, 160], measure: Measure::PixelRms },
    Curve { phase: crate::Phase::Refinement, value: |e| e.own, label: "refinement", color: [30, 150, 60], measure: Measure::Emd },
];

/// A curve's `(seconds, value)` points in history order. Where the seconds go back (the
/// refinement's starts run side by side and report one after the other) a NaN point breaks the
/// line, so that no line runs backwards in time.
fn curve_points(history: &[crate::HistoryEntry], curve: &Curve) -> Vec<(f64, f64)> {
    let mut points: Vec<(f64, f64)> = Vec::new();
    for entry in history.iter().filter(|e| e.phase == curve.phase) {
        if points.last().is_some_and(|last| entry.seconds < last.0) {
            points.push((f64::NAN, f64::NAN));
        }
        points.push((entry.seconds, (curve.value)(entry)));
    }
    points
}

/// Draws the history against seconds, one panel a measure that has a curve, and writes the PNG.
fn write_convergence_plot(
    path: &Path,
    history: &[crate::HistoryEntry],
) -> Result<(), EstimateError> {
    let points: Vec<Vec<(f64, f64)>> = CURVES
        .iter()
        .map(|curve| curve_points(history, curve))
        .collect();
    let series_of = |measure: Measure| -> Vec<cloudfit_plot::Series<'_>> {
        CURVES
            .iter()
            .zip(&points)
            .filter(|(curve, _)| curve.measure == measure)
            .map(|(curve, points)| cloudfit_plot::Series {
                label: curve.label,
                points,
                color: curve.color,
            })
            // A curve without a finite point (the mean, when the search scores by EMD) is left out.
            .filter(|series| {
                series
                    .points
                    .iter()
                    .any(|p| p.0.is_finite() && p.1.is_finite())
            })
            .collect()
    };
    let series: Vec<(Measure, Vec<cloudfit_plot::Series<'_>>)> = Measure::ALL
        .iter()
        .map(|&measure| (measure, series_of(measure)))
        .filter(|(_, series)| !series.is_empty())
        .collect();
    let panels: Vec<cloudfit_plot::Panel<'_>> = series
        .iter()
        .map(|(measure, series)| cloudfit_plot::Panel {
            y_label: measure.y_label(),
            series,
            y_range: None,
        })
        .collect();
    let (width, height) = (800, if panels.len() > 1 { 600 } else { 500 });
    let rgb = cloudfit_plot::render_rgb(&cloudfit_plot::Figure {
        title: "Similarity to the photo",
        x_label: "time (s)",
        panels: &panels,
        width,
        height,
    })
    .map_err(|source| EstimateError::Plot {
        path: path.display().to_string(),
        source,
    })?;
    let pixels: Vec<[u8; 3]> = rgb
        .chunks_exact(3)
        .map(|pixel| [pixel[0], pixel[1], pixel[2]])
        .collect();
    cloudfit_scene::write_png_codes(path, width as usize, height as usize, &pixels)
        .map_err(scene_error)
}

/// The photo's histogram per channel over the mask's pixels.
pub(crate) fn target_histograms(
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

/// Eq. 5 between the photo over `photo_mask` and `image` over the same pixels (`same_pixels`)
/// or over its own cloud pixels, and per channel.
pub(crate) fn final_similarity(
    codes: &[[u8; 3]],
    photo_mask: &[bool],
    image: &Image,
    same_pixels: bool,
) -> Result<(f64, [f64; 3]), EstimateError> {
    let target = target_histograms(codes, photo_mask)?;
    let rendered: Vec<[u8; 3]> = image.pixels.iter().map(|p| p.map(srgb_code)).collect();
    let render_mask = if same_pixels {
        photo_mask
    } else {
        &image.cloud
    };
    let render = target_histograms(&rendered, render_mask)?;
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

/// Nearest-neighbour resampling of a mask to another size.
pub(crate) fn upscale_nearest(
    mask: &[bool],
    width: usize,
    height: usize,
    new_width: usize,
    new_height: usize,
) -> Vec<bool> {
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
pub(crate) fn upscale_bilinear(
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
                    let (_, sky) = photo_mask_and_sky(
                        &photo,
                        photo_path,
                        given,
                        true,
                        &scene,
                        Some(sun_direction),
                    )?;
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
