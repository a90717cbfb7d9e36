//! An estimate in phases: the inputs read and the photo's cloud and sky found
//! ([`EstimateInputs`]), then the sun found, the light paths traced and the comparison chosen
//! ([`EstimateSetup`]), then the search; [`crate::run_estimate`] runs them all and writes the
//! outputs.

use std::time::Instant;

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Image, Params};
use cloudfit_lightpath::{SunDepth, ViewConfig, ViewSamples};
use cloudfit_scene::{Photo, Scene, SkySpec};
use glam::DVec3;

use crate::masks::{MaskAlignment, mask_pixels, visible_in_photo};
use crate::pipeline::{
    VISIBILITY_THRESHOLD, check_outputs, decode, final_similarity, is_jpeg, photo_mask_and_sky,
    scene_error, target_histograms, upscale_bilinear, upscale_nearest,
};
use crate::pixel_rays::PixelSamples;
use crate::{
    Comparison, EstimateError, EstimateJob, PhotoFacts, PhotoTarget, Progress, SearchConfig,
    SearchResult, Stage, SunEstimate, Timings,
};

/// An estimate's inputs, read and checked, with the photo's cloud mask and sky found at the
/// working size.
pub struct EstimateInputs {
    /// The scene, its volume loaded.
    pub scene: Scene,
    /// The photo at its own size.
    pub photo: Photo,
    /// The photo at the working size.
    pub work_photo: Photo,
    /// The photo's cloud mask at the working size.
    pub work_mask: Vec<bool>,
    /// The photo's cloud mask at its own size (the given one, or the working one scaled up).
    pub full_mask: Vec<bool>,
    /// The sky behind every working pixel.
    work_sky: Sky,
    /// The sky read from the photo, at its own size (`None` when the scene gives the sky).
    pub full_sky: Option<Vec<[f32; 3]>>,
    /// The sun's direction, unless it is to be estimated.
    given_sun: Option<DVec3>,
    /// Seconds spent reading (`load`) and on the photo (`photo`).
    timings: Timings,
}

impl EstimateInputs {
    /// Reads `job`'s scene, photo and mask, and finds the photo's cloud and sky at the working
    /// size.
    ///
    /// # Errors
    /// An [`EstimateError`] naming the file and the problem.
    pub fn load(job: &EstimateJob) -> Result<Self, EstimateError> {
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
        // Without a direction in the scene (or when asked), the sun's direction is estimated.
        let given_sun = scene.sun.direction.filter(|_| !job.search.estimate_sun);
        let given_mask = match &job.mask {
            Some(path) => Some(load_given_mask(path, full_w, full_h)?),
            None => None,
        };
        timings.load = start.elapsed().as_secs_f64();

        // The photo's cloud and sky are found at the working size (the sky is smooth, the mask
        // only feeds the comparison) and scaled up for the full-size outputs.
        let t = Instant::now();
        let sky_from_photo = matches!(scene.sky, SkySpec::Photo);
        let work_photo = photo.resized(job.max_size);
        let (w, h) = (work_photo.width, work_photo.height);
        let (work_mask, work_sky_radiance) = photo_mask_and_sky(
            &work_photo,
            &job.photo,
            given_mask
                .as_ref()
                .map(|m| cloudfit_scene::resize_mask(m, full_w, full_h, w, h)),
            sky_from_photo,
            &scene,
            given_sun,
        )?;
        if !work_mask.iter().any(|&m| m) {
            return Err(EstimateError::Input(format!(
                "{}: the cloud mask is empty at the working size {w}x{h}",
                job.mask.as_deref().unwrap_or(&job.photo).display()
            )));
        }
        let full_mask =
            given_mask.unwrap_or_else(|| upscale_nearest(&work_mask, w, h, full_w, full_h));
        let full_sky = work_sky_radiance
            .as_ref()
            .map(|sky| upscale_bilinear(sky, w, h, full_w, full_h));
        let work_sky = match work_sky_radiance {
            Some(radiance) => Sky::Image {
                width: w,
                height: h,
                radiance,
            },
            None => scene.sky.to_sky().unwrap_or(Sky::Constant([0.0; 3])),
        };
        timings.photo = t.elapsed().as_secs_f64();
        Ok(Self {
            scene,
            photo,
            work_photo,
            work_mask,
            full_mask,
            work_sky,
            full_sky,
            given_sun,
            timings,
        })
    }

    /// Whether the sky is read from the photo.
    pub fn sky_from_photo(&self) -> bool {
        self.full_sky.is_some()
    }
}

/// A mask given by the user, at the photo's size, refused when it marks every pixel.
fn load_given_mask(
    path: &std::path::Path,
    width: usize,
    height: usize,
) -> Result<Vec<bool>, EstimateError> {
    let mask = cloudfit_scene::load_mask(path, width, height).map_err(scene_error)?;
    if mask.iter().all(|&m| m) {
        return Err(EstimateError::Input(format!(
            "{}: the mask is white everywhere, so no pixel is sky; a mask is white on the cloud and black elsewhere",
            path.display()
        )));
    }
    Ok(mask)
}

/// How the render is compared with the photo, as decided for this photo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ComparisonChoice {
    /// Pixel by pixel (else by histograms).
    pub pixels: bool,
    /// Over the same pixels of photo and render (the photo's cloud mask), else each image over
    /// its own cloud.
    pub same_pixels: bool,
    /// How well the photo's mask and the render's cloud agree.
    pub alignment: MaskAlignment,
}

/// An estimate ready to search: the sun's direction known, the light paths traced, the
/// comparison chosen.
pub struct EstimateSetup<'a> {
    /// The inputs.
    pub inputs: &'a EstimateInputs,
    /// The scene at the working size.
    pub stage: Stage<'a>,
    /// The search's settings.
    pub config: SearchConfig,
    /// What this photo makes of them.
    pub facts: PhotoFacts,
    /// The sun's direction (given or estimated).
    pub sun_direction: DVec3,
    /// How it was estimated, when it was.
    pub sun_estimate: Option<SunEstimate>,
    /// The sun depth for that direction.
    pub sun_depth: SunDepth,
    /// How the render is compared with the photo.
    pub choice: ComparisonChoice,
    /// The render's cloud pixels at the working size.
    pub render_mask: Vec<bool>,
    /// The photo's pixels the comparison holds (the mask, or its visibly cloudy part).
    pub compared_mask: Vec<bool>,
    /// Every pixel's centre rays, when the histogram search traced them at one ray a pixel
    /// (the final render is made from them).
    pub every_pixel: Option<ViewSamples>,
    /// The rays of the compared pixels.
    pub compared: PixelSamples,
    /// The stage `k` times the working size on each side, and `k`, when each pixel is seen
    /// as the mean of `k x k` rays.
    fine: Option<(Stage<'a>, usize)>,
    /// The sky behind each pixel of the search's samples.
    sky_per_cloud: Vec<[f32; 3]>,
    /// The photo's side of the histogram comparison.
    photo_target: PhotoTarget,
    /// The photo's linear radiance at the working size.
    work_linear: Vec<[f32; 3]>,
    /// Seconds so far, phase by phase.
    pub timings: Timings,
}

/// The facts of the photo known before anything is traced: whether the sky level is fitted,
/// and the block size by which pixels are compared.
fn first_facts(job: &EstimateJob, inputs: &EstimateInputs, config: &SearchConfig) -> PhotoFacts {
    let (w, h) = (inputs.work_photo.width, inputs.work_photo.height);
    let resized = (w, h) != (inputs.photo.width, inputs.photo.height);
    PhotoFacts {
        fit_sky_level: inputs.sky_from_photo(),
        // A JPEG drops fine detail, and a photo shrunk to the working size holds area
        // means: both are compared by block means.
        pixel_block: match config.tuning.sun.pixel_block {
            0 if is_jpeg(&job.photo) || resized => 4,
            0 => 1,
            block => block,
        },
        ..PhotoFacts::default()
    }
}

/// The photo's pixels that are compared: the working mask, or, for another cloud under an
/// automatic mask, its pixels that depart visibly from the sky (noted in `facts`).
///
/// # Errors
/// [`EstimateError::Input`] when no pixel of the mask departs visibly from the sky.
fn compared_photo_mask(
    job: &EstimateJob,
    inputs: &EstimateInputs,
    config: &SearchConfig,
    choice: &ComparisonChoice,
    sky_image: &[[f32; 3]],
    facts: &mut PhotoFacts,
) -> Result<Vec<bool>, EstimateError> {
    if job.mask.is_some() || choice.pixels || choice.same_pixels || config.paper {
        return Ok(inputs.work_mask.clone());
    }
    // Another cloud, an automatic mask: it holds what departs visibly from the sky, with holes
    // filled; compare the photo's pixels that depart from the render's sky by the visibility
    // threshold, and the render's likewise, so both sides hold the same kind of pixel.
    let compared_mask = visible_in_photo(&inputs.work_mask, &inputs.work_photo.codes, sky_image);
    let compared = compared_mask.iter().filter(|&&m| m).count();
    if compared == 0 {
        return Err(EstimateError::Input(format!(
            "{}: no pixel of the cloud mask departs visibly from the sky",
            job.photo.display()
        )));
    }
    facts.visibility_threshold = Some(VISIBILITY_THRESHOLD);
    facts.photo_cloud_pixels = Some(compared);
    Ok(compared_mask)
}

impl<'a> EstimateSetup<'a> {
    /// Finds the sun (when the scene gives none, or when asked), traces the light paths and
    /// chooses how to compare.
    ///
    /// # Errors
    /// An [`EstimateError`] naming the file and the problem.
    pub fn new(
        job: &EstimateJob,
        inputs: &'a EstimateInputs,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<Self, EstimateError> {
        let mut timings = inputs.timings.clone();
        let (w, h) = (inputs.work_photo.width, inputs.work_photo.height);
        let mut config = job.search.clone();
        config.ranges = resolved_ranges(&config, &inputs.scene.ranges);
        let mut facts = first_facts(job, inputs, &config);
        let stage = Stage::new(
            &inputs.scene,
            w,
            h,
            inputs.work_sky.clone(),
            &job.precompute,
        )?;
        let sky_image = stage.sky_image();
        let work_linear = decode(&inputs.work_photo.codes);
        let t = Instant::now();
        let (sun_direction, sun_estimate) = match inputs.given_sun {
            Some(direction) => (direction, None),
            None => {
                let estimate =
                    find_sun(job, &stage, &config, &facts, inputs, &work_linear, progress)?;
                (DVec3::from_array(estimate.direction), Some(estimate))
            }
        };
        timings.sun_search = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let sun_depth = stage.sun_depth(sun_direction, &job.precompute.sun)?;
        timings.sun_depth = t.elapsed().as_secs_f64();

        let t = Instant::now();
        // Which pixels see the cloud, for the choice and the report: a coarser march suffices.
        let render_mask = stage.cloud_pixels(&ViewConfig {
            step: job.precompute.view.step.max(0.5),
        });
        let sun_estimated = sun_estimate.is_some();
        let choice = choose_comparison(
            &config,
            &inputs.work_mask,
            &render_mask,
            w,
            h,
            sun_estimated,
        );
        let compared_mask =
            compared_photo_mask(job, inputs, &config, &choice, &sky_image, &mut facts)?;
        let k = config.tuning.sub_pixels.unwrap_or_else(|| {
            crate::supersampling(
                &stage.camera,
                stage.grid,
                inputs.scene.camera.fov_y_deg,
                choice.pixels || choice.same_pixels,
            )
        });
        facts.sub_pixels = k;
        let fine = if k > 1 {
            let sky = repeated_sky(&sky_image, w, h, k);
            Some((stage.scaled(k, sky)?, k))
        } else {
            None
        };
        let photo_facts = (&compared_mask[..], &sky_image[..], &work_linear[..]);
        let fine_ref = fine.as_ref().map(|(stage, k)| (stage, *k));
        let tracer = Tracer {
            stage: &stage,
            fine: fine_ref,
            sun_depth: &sun_depth,
        };
        let sun_config = sun_config(&config, &facts);
        let traced = Traced::new(job, tracer, &sun_config, &choice, inputs, photo_facts)?;
        timings.view_samples = t.elapsed().as_secs_f64();
        Ok(Self {
            inputs,
            stage,
            config,
            facts,
            sun_direction,
            sun_estimate,
            sun_depth,
            choice,
            render_mask,
            compared_mask,
            every_pixel: traced.every_pixel,
            compared: traced.compared,
            fine,
            sky_per_cloud: traced.sky_per_cloud,
            photo_target: traced.photo_target,
            work_linear,
            timings,
        })
    }

    /// Runs the search the comparison asks for: the pixel fit, or the genetic search and the
    /// refinement on histograms.
    ///
    /// # Errors
    /// [`EstimateError::Search`] for an unusable configuration, [`EstimateError::Input`] when
    /// the photo's cloud and the render's do not meet.
    pub fn search(
        &self,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<SearchResult, EstimateError> {
        let compared = crate::search::Compared {
            samples: &self.compared,
            sky: &self.sky_per_cloud,
            photo: &self.photo_target,
            sun_color: self.stage.sun_color,
            air_distance: self.stage.air_distance,
            facts: self.facts,
        };
        if self.choice.pixels {
            let target = target_histograms(&self.inputs.work_photo.codes, &self.compared_mask)?;
            let mut result = crate::search::search_pixels(
                &compared,
                &self.work_linear,
                &self.inputs.work_mask,
                target,
                &self.config,
            )?;
            crate::pipeline::prepend_sun_history(&mut result, self.sun_estimate.as_ref());
            Ok(result)
        } else {
            crate::search::search(&compared, &self.config, progress)
        }
    }

    /// Eq. 5 of the full-quality render at `params` against the photo, at the working size, over
    /// the pixels the comparison holds (the same pixels in both, or each image's cloud), and per
    /// channel: how [`crate::EstimateReport::similarity`] scores an estimate, for any
    /// parameters (the truth's, in a validation).
    ///
    /// # Errors
    /// [`EstimateError::Setup`] for parameters the renderer refuses.
    pub fn similarity_of(&self, params: &Params) -> Result<(f64, [f64; 3]), EstimateError> {
        let image = self.render(params)?;
        final_similarity(
            &self.inputs.work_photo.codes,
            &self.compared_mask,
            &image,
            self.choice.same_pixels || self.choice.pixels && self.choice.alignment.aligned(),
        )
    }

    /// The full-quality render at the working size.
    ///
    /// # Errors
    /// [`EstimateError::Setup`] for parameters the renderer refuses.
    pub fn render(&self, params: &Params) -> Result<Image, EstimateError> {
        let config = cloudfit_integrator::RenderConfig::default();
        match &self.fine {
            None => self.stage.render(&self.sun_depth, params, &config),
            Some((fine, k)) => {
                let image = fine.render(&self.sun_depth, params, &config)?;
                Ok(image.box_filtered(*k))
            }
        }
    }

    /// The refinement's distance (summed over the channels, each at its best air extinction)
    /// and those air extinctions, at `extinction`, `albedo` and `ambient`, over every compared
    /// pixel: for probing the landscape the histogram search walks.
    #[doc(hidden)]
    pub fn refinement_distance(
        &self,
        extinction: f64,
        albedo: f64,
        ambient: f64,
    ) -> (f64, [f64; 3]) {
        let evaluator =
            crate::pixel_rays::PixelEvaluator::new(&self.compared, self.config.tuning.evaluator);
        let sky = [0, 1, 2].map(|c| self.sky_per_cloud.iter().map(|s| s[c]).collect());
        let mut objective = crate::transport::TransportObjective::new(
            &self.photo_target.over(None),
            sky,
            self.stage.sun_color,
            self.stage.air_distance,
            self.config.air_search().max,
        );
        objective.fit_sky_level = self.facts.fit_sky_level;
        objective.evaluate(&evaluator.terms(extinction), albedo, ambient)
    }
}

/// The light paths a comparison reads, and the photo's side of it.
struct Traced {
    every_pixel: Option<ViewSamples>,
    compared: PixelSamples,
    sky_per_cloud: Vec<[f32; 3]>,
    photo_target: PhotoTarget,
}

/// Where rays are traced: the working stage, the stage `k` times as large and `k` when pixels
/// are seen as the mean of sub-pixel rays, and the sun depth.
#[derive(Clone, Copy)]
struct Tracer<'s> {
    stage: &'s Stage<'s>,
    fine: Option<(&'s Stage<'s>, usize)>,
    sun_depth: &'s SunDepth,
}

/// The photo's facts a comparison's tracing reads: its compared mask, the sky behind every
/// pixel and its linear radiance, at the working size.
type TraceFacts<'f> = (&'f [bool], &'f [[f32; 3]], &'f [[f32; 3]]);

impl Traced {
    /// Traces the rays `choice` compares: the fitted pixels' for the pixel fit, the photo's
    /// mask's when the histograms compare the same pixels, the render's cloud pixels' else;
    /// `k x k` rays a pixel with `fine` (the stage `k` times as large on each side), the
    /// centre rays without.
    fn new(
        job: &EstimateJob,
        tracer: Tracer<'_>,
        sun_config: &crate::SunSearchConfig,
        choice: &ComparisonChoice,
        inputs: &EstimateInputs,
        facts: TraceFacts<'_>,
    ) -> Result<Self, EstimateError> {
        let (compared_mask, sky_image, work_linear) = facts;
        let Tracer {
            stage,
            fine,
            sun_depth,
        } = tracer;
        let w = inputs.work_photo.width;
        let (every_pixel, compared) = if choice.pixels {
            // The pixel fit needs the samples of the pixels it compares only.
            let fitted = crate::sun::usable_pixels(
                work_linear,
                &inputs.work_mask,
                sun_config.final_pixels,
                w,
                sun_config.pixel_block,
            );
            let view = ViewConfig {
                step: sun_config.fit_view_step,
            };
            let compared = match fine {
                None => {
                    PixelSamples::centre_rays(stage.view_samples_of(sun_depth, &fitted, &view)?)
                }
                Some((fine, k)) => {
                    let all = sub_pixel_samples(fine, k, sun_depth, &fitted, w, &view)?;
                    all.seeing_the_cloud()
                }
            };
            (None, compared)
        } else {
            match fine {
                None => {
                    let every = stage.view_samples(sun_depth, &job.precompute.view)?;
                    let compared = if choice.same_pixels {
                        PixelSamples::centre_rays(every.of_pixels(&mask_pixels(&inputs.work_mask)))
                    } else {
                        PixelSamples::centre_rays(every.clone())
                    };
                    (Some(every), compared)
                }
                Some((fine_stage, k)) => {
                    let pixels = if choice.same_pixels {
                        mask_pixels(&inputs.work_mask)
                    } else {
                        // The pixels any of whose rays meets the cloud.
                        let fine_mask = fine_stage.cloud_pixels(&job.precompute.view);
                        (0..(w * inputs.work_photo.height) as u32)
                            .filter(|&p| {
                                crate::sub_pixels(&[p], w, k)
                                    .iter()
                                    .any(|&f| fine_mask[f as usize])
                            })
                            .collect()
                    };
                    let pixels = at_most_compared(pixels);
                    let compared = sub_pixel_samples(
                        fine_stage,
                        k,
                        sun_depth,
                        &pixels,
                        w,
                        &job.precompute.view,
                    )?;
                    (None, compared)
                }
            }
        };
        let sky_per_cloud: Vec<[f32; 3]> = compared
            .pixels
            .iter()
            .map(|&p| sky_image[p as usize])
            .collect();
        let photo_target = if choice.same_pixels {
            let codes = compared.pixels.iter();
            PhotoTarget::same_pixels(
                codes
                    .map(|&p| inputs.work_photo.codes[p as usize])
                    .collect(),
            )?
        } else {
            PhotoTarget::Histograms(target_histograms(&inputs.work_photo.codes, compared_mask)?)
        };
        Ok(Self {
            every_pixel,
            compared,
            sky_per_cloud,
            photo_target,
        })
    }
}

/// The most pixels a histogram search traces sub-pixel rays for: a regular subset of that many
/// fixes each channel's 256-bin histogram to well under a code, while a frame-filling cloud at
/// the working size holds ten times as many (docs/PERFORMANCE.md, "Sub-pixel rays").
pub(crate) const MAX_COMPARED_PIXELS: usize = 40_000;

/// `pixels`, or an evenly spread [`MAX_COMPARED_PIXELS`] of them.
fn at_most_compared(pixels: Vec<u32>) -> Vec<u32> {
    match crate::search::stratified_subset(pixels.len(), MAX_COMPARED_PIXELS) {
        Some(picked) => picked.iter().map(|&i| pixels[i as usize]).collect(),
        None => pixels,
    }
}

/// The `k x k` sub-pixel rays of `pixels` (row-major at `width`), traced on `fine`, every one of
/// them (those that miss the cloud hold no samples).
fn sub_pixel_samples(
    fine: &Stage<'_>,
    k: usize,
    sun_depth: &SunDepth,
    pixels: &[u32],
    width: usize,
    view: &ViewConfig,
) -> Result<PixelSamples, EstimateError> {
    let rays = crate::sub_pixels(pixels, width, k);
    let traced = fine.view_samples_of(sun_depth, &rays, view)?;
    Ok(PixelSamples {
        rays: traced.of_pixels(&rays),
        pixels: pixels.to_vec(),
        rays_per_pixel: k * k,
        width,
    })
}

/// The working stage's sky, pixel by pixel, repeated over each pixel's `k x k` sub-pixels: the
/// sky of the stage `k` times as large (the search takes the sky as constant over a pixel).
fn repeated_sky(sky: &[[f32; 3]], width: usize, height: usize, k: usize) -> Sky {
    let fine_width = width * k;
    let radiance = (0..fine_width * height * k)
        .map(|f| sky[(f / fine_width / k) * width + (f % fine_width) / k])
        .collect();
    Sky::Image {
        width: fine_width,
        height: height * k,
        radiance,
    }
}

/// `config`'s ranges with the scene file's where it gives them, and then the overrides' (the
/// command line's) where they do.
fn resolved_ranges(config: &SearchConfig, scene: &cloudfit_scene::RangesSpec) -> crate::Ranges {
    let mut ranges = config.ranges;
    let overrides = &config.range_overrides;
    let from_scene = |given: Option<[f64; 2]>| given.map(|[min, max]| crate::Range::new(min, max));
    for (range, scene, given) in [
        (
            &mut ranges.extinction,
            from_scene(scene.extinction),
            overrides.extinction,
        ),
        (
            &mut ranges.albedo,
            from_scene(scene.albedo),
            overrides.albedo,
        ),
        (
            &mut ranges.ambient,
            from_scene(scene.ambient),
            overrides.ambient,
        ),
        (
            &mut ranges.air_extinction,
            from_scene(scene.air_extinction),
            overrides.air_extinction,
        ),
    ] {
        if let Some(chosen) = given.or(scene) {
            *range = chosen;
        }
    }
    ranges
}

/// The pixel fit's and the sun search's settings with the photo's block size.
fn sun_config(config: &SearchConfig, facts: &PhotoFacts) -> crate::SunSearchConfig {
    crate::SunSearchConfig {
        pixel_block: facts.pixel_block,
        ..config.tuning.sun.clone()
    }
}

/// The sun's direction estimated from the photo, pixel by pixel.
fn find_sun(
    job: &EstimateJob,
    stage: &Stage<'_>,
    config: &SearchConfig,
    facts: &PhotoFacts,
    inputs: &EstimateInputs,
    work_linear: &[[f32; 3]],
    progress: &mut dyn FnMut(&Progress),
) -> Result<SunEstimate, EstimateError> {
    crate::estimate_sun(
        stage,
        work_linear,
        &inputs.work_mask,
        &stage.sky_image(),
        &crate::search::fit_ranges(config, facts, stage.air_distance),
        &sun_config(config, facts),
        &mut |step, total| {
            progress(&Progress {
                phase: crate::Phase::Sun,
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
    })
}

/// Pixel by pixel when the photo shows the volume's own cloud (or when asked); histograms over
/// the same pixels when it does but histograms are asked for, except by the paper's algorithm.
fn choose_comparison(
    config: &SearchConfig,
    photo_mask: &[bool],
    render_mask: &[bool],
    width: usize,
    height: usize,
    sun_estimated: bool,
) -> ComparisonChoice {
    let alignment = MaskAlignment::of(photo_mask, render_mask, width, height);
    let aligned = alignment.aligned();
    let pixels = match config.comparison {
        Comparison::Pixels => true,
        Comparison::Histograms => false,
        Comparison::Auto => sun_estimated || aligned,
    };
    ComparisonChoice {
        pixels,
        same_pixels: !pixels && aligned && !config.paper,
        alignment,
    }
}
