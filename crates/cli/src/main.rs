//! The `cloudfit` command-line tool: parse, call one library function, print.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use cloudfit_estimate::{
    Comparison, DEFAULT_MAX_SIZE, EstimateJob, MaskJob, Phase, PrecomputeConfig, Progress, Range,
    RenderJob, SearchConfig,
};
use cloudfit_integrator::RenderConfig;

/// Estimate the rendering parameters of a volumetric cloud from one photograph.
#[derive(Parser)]
#[command(name = "cloudfit", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the whole job on a built-in procedural cloud and a synthetic photo with known
    /// parameters, and print truth against estimate.
    Demo {
        /// Folder for the inputs and outputs.
        #[arg(long, default_value = "cloudfit-demo")]
        out: PathBuf,
        /// Seed of every random choice.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Estimate extinction, albedo, ambient and air extinction from a photo.
    Estimate {
        /// The scene file (scene.json). Without one, the volume is first modelled from the
        /// photo's cloud (as `cloudfit model` does, into the output folder) and the sun's
        /// direction is estimated with the rest.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// The photo (PNG or JPEG); its size is the image size.
        #[arg(long)]
        photo: PathBuf,
        /// A cloud mask (white = cloud) to use instead of the automatic one.
        #[arg(long)]
        mask: Option<PathBuf>,
        /// Seed of every random choice.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Individuals per generation (at least 2).
        #[arg(long, value_parser = at_least(2))]
        population: Option<usize>,
        /// Most generations (at least 1).
        #[arg(long, value_parser = at_least(1))]
        generations: Option<usize>,
        /// Run the paper's algorithm exactly, without refinements.
        #[arg(long)]
        paper: bool,
        /// Estimate the sun's direction from the photo even if the scene gives one (it is
        /// estimated whenever the scene's sun has no direction).
        #[arg(long)]
        estimate_sun: bool,
        /// How to compare the render with the photo: `pixels` (a photo of the volume's own cloud,
        /// such as a synthetic one), `histograms` (the paper's way, for a photo of other clouds),
        /// or `auto`: pixels when the photo's cloud and the render's overlap.
        #[arg(long, value_enum, default_value_t = CompareArg::Auto)]
        compare: CompareArg,
        /// Longest side of the working image (larger photos are estimated at this size).
        #[arg(long, default_value_t = DEFAULT_MAX_SIZE)]
        max_size: usize,
        /// The extinction's range, MIN,MAX (default 0,1): it scales with the volume's voxel
        /// size and density_scale.
        #[arg(long, value_parser = range_arg)]
        extinction_range: Option<Range>,
        /// The albedo's range, MIN,MAX (default 0,1).
        #[arg(long, value_parser = range_arg)]
        albedo_range: Option<Range>,
        /// The ambient term's range, MIN,MAX (default 0,1).
        #[arg(long, value_parser = range_arg)]
        ambient_range: Option<Range>,
        /// Each channel's air extinction's range, MIN,MAX (default 0,2).
        #[arg(long, value_parser = range_arg)]
        air_range: Option<Range>,
        /// The folder to write the results into.
        #[arg(long)]
        out: PathBuf,
    },
    /// Render a scene with given parameters into an EXR (linear float) or PNG (sRGB 8-bit).
    Render {
        /// The scene file (scene.json).
        #[arg(long)]
        scene: PathBuf,
        /// The parameters file (params.json).
        #[arg(long)]
        params: PathBuf,
        /// The image to write, ending in .exr or .png.
        #[arg(long)]
        out: PathBuf,
        /// The photo whose sky to use when the scene's sky is "photo".
        #[arg(long)]
        photo: Option<PathBuf>,
        /// A cloud mask for that photo.
        #[arg(long)]
        mask: Option<PathBuf>,
        /// Longest step along a view ray, in voxels: 0.125 is the full quality; 0.25 renders
        /// about 1.7 times faster at an RMSE of 2e-5 (docs/PERFORMANCE.md).
        #[arg(long, default_value_t = RenderConfig::default().step, value_parser = positive_step)]
        step: f64,
    },
    /// Model a cumulus volume from a photo's cloud: writes cloud.vdb, scene.json (for
    /// `estimate`), cloud-mask.png, preview.png and model.json into the folder.
    Model {
        /// The photo (PNG or JPEG).
        #[arg(long)]
        photo: PathBuf,
        /// A cloud mask (white = cloud) to use instead of the automatic one.
        #[arg(long)]
        mask: Option<PathBuf>,
        /// The camera's vertical field of view in degrees (default: from the photo's EXIF
        /// focal length, else 50).
        #[arg(long, value_parser = fov_degrees)]
        fov_deg: Option<f64>,
        /// Longest side of the working image the cloud is modelled at.
        #[arg(long, default_value_t = cloudfit_model::ModelConfig::default().max_size, value_parser = at_least(16))]
        max_size: usize,
        /// The cloud's longer side, in voxels.
        #[arg(long, default_value_t = cloudfit_model::ModelConfig::default().resolution)]
        resolution: usize,
        /// Model a cloud that touches the frame's edge as the frame cuts it (instead of
        /// refusing it).
        #[arg(long)]
        allow_cut: bool,
        /// The folder to write the scene into.
        #[arg(long)]
        out: PathBuf,
    },
    /// Find the cloud in a photo and write it as the mask `estimate --mask` takes.
    Mask {
        /// The photo (PNG or JPEG).
        #[arg(long)]
        photo: PathBuf,
        /// The mask to write: a PNG at the photo's size, white = cloud, black = the rest.
        #[arg(long)]
        out: PathBuf,
        /// A PNG of the three classes to write too: sky blue, cloud white, other (ground, the
        /// sun, a kite) brown.
        #[arg(long)]
        classes: Option<PathBuf>,
        /// Longest side of the working image the cloud is found at (as `estimate` does); the
        /// outputs are scaled back up to the photo's size.
        #[arg(long, default_value_t = DEFAULT_MAX_SIZE)]
        max_size: usize,
    },
    /// Print a volume's dimensions, bounds and density statistics.
    Info {
        /// The volume (.npy, .vol or .vdb).
        volume: PathBuf,
        /// The grid to read from a file holding several (OpenVDB).
        #[arg(long)]
        grid: Option<String>,
    },
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {}", error_chain(&error));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes joined by ": ", leaving out a cause whose text the message before
/// it already holds (library errors name their source in their own message).
fn error_chain(error: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in error.chain() {
        let message = cause.to_string();
        if !text.contains(&message) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&message);
        }
    }
    text
}

/// A progress display: a bar on a terminal, a line every few steps otherwise.
/// `--compare`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum CompareArg {
    /// Pixels when the photo's cloud and the render's overlap, histograms otherwise.
    Auto,
    /// Pixel by pixel.
    Pixels,
    /// By histograms (the paper's way).
    Histograms,
}

/// A parser of the render step: a finite number in [0.01, 16] voxels.
fn positive_step(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if !(0.01..=16.0).contains(&value) {
        return Err(format!("must lie in [0.01, 16] voxels, got {value}"));
    }
    Ok(value)
}

/// A parser of a field of view: a finite number of degrees strictly between 0 and 180.
fn fov_degrees(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if !(value > 0.0 && value < 180.0) {
        return Err(format!(
            "must lie strictly between 0 and 180 degrees, got {value}"
        ));
    }
    Ok(value)
}

/// A parser of a range `MIN,MAX`: two finite numbers, `0 <= MIN <= MAX`.
fn range_arg(text: &str) -> Result<Range, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [min, max] = parts[..] else {
        return Err(format!("{text:?} is not MIN,MAX"));
    };
    let number = |s: &str| -> Result<f64, String> {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{s:?} is not a finite number"))
    };
    let (min, max) = (number(min)?, number(max)?);
    if !(0.0 <= min && min <= max) {
        return Err(format!("{text:?}: needs 0 <= MIN <= MAX"));
    }
    Ok(Range::new(min, max))
}

/// A parser of whole numbers no smaller than `min`, for clap.
fn at_least(min: usize) -> impl Fn(&str) -> Result<usize, String> + Clone {
    move |text: &str| {
        let value: usize = text
            .parse()
            .map_err(|_| format!("{text:?} is not a whole number"))?;
        if value < min {
            return Err(format!("must be at least {min}, got {value}"));
        }
        Ok(value)
    }
}

/// Where the field of view came from, for the summary line.
fn fov_source_text(source: &cloudfit_model::FovSource) -> String {
    match source {
        cloudfit_model::FovSource::Given => "given".into(),
        cloudfit_model::FovSource::Exif35mm(f) => format!("EXIF: {f:.0} mm equivalent"),
        cloudfit_model::FovSource::ExifFocalPlane(f) => format!("EXIF: {f:.1} mm focal length"),
        cloudfit_model::FovSource::Default => "default: no EXIF focal length".into(),
    }
}

/// Models the volume of `photo`'s cloud into `out` for an estimate without a scene: the
/// modelled scene and its mask, which the estimate then reads.
fn model_for_estimate(
    photo: &std::path::Path,
    mask: Option<PathBuf>,
    max_size: usize,
    out: &std::path::Path,
) -> anyhow::Result<(PathBuf, Option<PathBuf>)> {
    let job = cloudfit_model::ModelJob {
        photo: photo.to_path_buf(),
        mask,
        fov_y_deg: None,
        out_dir: out.to_path_buf(),
        config: cloudfit_model::ModelConfig {
            max_size: max_size.max(16),
            ..cloudfit_model::ModelConfig::default()
        },
    };
    let scene = cloudfit_model::run_model(&job)?;
    let [nx, ny, nz] = scene.dims;
    eprintln!(
        "modelled the cloud: {nx} x {ny} x {nz} voxels, field of view {:.2} deg ({}), footprint IoU {:.3}; scene in {}",
        scene.fov_y_deg,
        fov_source_text(&scene.fov_source),
        scene.footprint_iou,
        scene.scene_path.display()
    );
    Ok((scene.scene_path, Some(scene.mask_path)))
}

fn progress_reporter() -> impl FnMut(&Progress) {
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{prefix:>7} [{bar:40}] {pos}/{len} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let mut last_phase: Option<Phase> = None;
    move |p: &Progress| match &bar {
        Some(bar) => {
            if last_phase != Some(p.phase) {
                last_phase = Some(p.phase);
                bar.set_prefix(p.phase.name());
                bar.set_length(p.total.max(1) as u64);
                bar.set_position(0);
            }
            if p.total == 0 {
                bar.set_length(p.step as u64);
            }
            bar.set_position(p.step as u64);
            bar.set_message(format!("best similarity {:.5}", p.best));
        }
        None => {
            if last_phase != Some(p.phase) || p.step.is_multiple_of(10) {
                last_phase = Some(p.phase);
                eprintln!(
                    "{} step {}: best similarity {:.5}",
                    p.phase.name(),
                    p.step,
                    p.best
                );
            }
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo { out, seed } => {
            let outcome = cloudfit_estimate::run_demo(&out, seed, &mut progress_reporter())
                .context("demo failed")?;
            print_demo(&outcome, &out);
        }
        Command::Estimate {
            scene,
            photo,
            mask,
            seed,
            population,
            generations,
            paper,
            estimate_sun,
            compare,
            max_size,
            extinction_range,
            albedo_range,
            ambient_range,
            air_range,
            out,
        } => {
            let search = search_config(SearchArgs {
                seed,
                population,
                generations,
                paper,
                estimate_sun,
                compare,
                ranges: cloudfit_estimate::RangeOverrides {
                    extinction: extinction_range,
                    albedo: albedo_range,
                    ambient: ambient_range,
                    air_extinction: air_range,
                },
            });
            let (scene, mask) = match scene {
                Some(scene) => (scene, mask),
                None => model_for_estimate(&photo, mask, max_size, &out)?,
            };
            let job = EstimateJob {
                scene,
                photo,
                mask,
                out_dir: out.clone(),
                search,
                precompute: PrecomputeConfig::default(),
                max_size,
            };
            let report = cloudfit_estimate::run_estimate(&job, &mut progress_reporter())?;
            print_estimate(&report, &out);
        }
        Command::Render {
            scene,
            params,
            out,
            photo,
            mask,
            step,
        } => {
            let job = RenderJob {
                scene,
                params,
                out: out.clone(),
                photo,
                mask,
                render: RenderConfig {
                    step,
                    ..RenderConfig::default()
                },
            };
            let (w, h, cloud) = cloudfit_estimate::run_render(&job)?;
            println!("wrote {} ({w}x{h}, {cloud} cloud pixels)", out.display());
        }
        Command::Model {
            photo,
            mask,
            fov_deg,
            max_size,
            resolution,
            allow_cut,
            out,
        } => {
            let job = cloudfit_model::ModelJob {
                photo,
                mask,
                fov_y_deg: fov_deg,
                out_dir: out.clone(),
                config: cloudfit_model::ModelConfig {
                    max_size,
                    resolution,
                    allow_cut,
                    ..cloudfit_model::ModelConfig::default()
                },
            };
            let scene = cloudfit_model::run_model(&job)?;
            print_model(&scene, &job, &out);
        }
        Command::Mask {
            photo,
            out,
            classes,
            max_size,
        } => {
            let job = MaskJob {
                photo,
                out: out.clone(),
                classes: classes.clone(),
                max_size,
            };
            let report = cloudfit_estimate::run_mask(&job)?;
            print_mask(&report, &out, classes.as_deref());
        }
        Command::Info { volume, grid } => {
            let data = cloudfit_volume::read_volume(&volume, grid.as_deref())?;
            print!("{}", cloudfit_estimate::volume_info(&data));
        }
    }
    Ok(())
}

/// The estimate's search options from the command line.
struct SearchArgs {
    seed: u64,
    population: Option<usize>,
    generations: Option<usize>,
    paper: bool,
    estimate_sun: bool,
    compare: CompareArg,
    ranges: cloudfit_estimate::RangeOverrides,
}

/// The search configuration the estimate's options ask for.
fn search_config(args: SearchArgs) -> SearchConfig {
    let SearchArgs {
        seed,
        population,
        generations,
        paper,
        estimate_sun,
        compare,
        ranges,
    } = args;
    let mut search = if paper {
        SearchConfig::paper(seed)
    } else {
        SearchConfig::default_with_seed(seed)
    };
    if let Some(population) = population {
        search.population = population;
    }
    if let Some(generations) = generations {
        search.generations = generations;
    }
    search.estimate_sun = estimate_sun;
    search.range_overrides = ranges;
    match compare {
        CompareArg::Auto => {}
        CompareArg::Pixels => search.comparison = Comparison::Pixels,
        CompareArg::Histograms => search.comparison = Comparison::Histograms,
    }
    search
}

/// The demo's table of truth against estimate, and its timings.
fn print_demo(outcome: &cloudfit_estimate::DemoOutcome, out: &Path) {
    println!(
        "{:<18} {:>10} {:>10} {:>9}",
        "parameter", "truth", "estimate", "error"
    );
    for (name, truth, estimate, error) in outcome.table() {
        println!(
            "{name:<18} {truth:>10.4} {estimate:>10.4} {:>8.3}%",
            100.0 * error
        );
    }
    let t = &outcome.report.timings;
    println!(
        "similarity {:.5}; {:.2} s in all (precompute {:.2} s, search {:.2} s, final render {:.2} s)",
        outcome.report.similarity,
        t.total,
        t.sun_depth + t.view_samples,
        t.ga + t.refine,
        t.final_render
    );
    println!("outputs in {}", out.display());
}

/// The estimate's parameters, pinned parameters (on stderr), sun and similarity.
fn print_estimate(report: &cloudfit_estimate::EstimateReport, out: &Path) {
    let p = &report.params;
    println!(
        "extinction {:.5}  albedo {:.5}  ambient {:.5}  air_extinction [{:.4}, {:.4}, {:.4}]",
        p.extinction,
        p.albedo,
        p.ambient,
        p.air_extinction[0],
        p.air_extinction[1],
        p.air_extinction[2]
    );
    for pinned in &report.pinned {
        eprintln!(
            "warning: {} ended at {} ({}, a bound of its range): {}",
            pinned.parameter, pinned.value, pinned.bound, pinned.advice
        );
    }
    if let Some(sun) = &report.sun {
        println!(
            "sun direction [{:.4}, {:.4}, {:.4}] (azimuth {:.2} deg, elevation {:.2} deg), estimated in {:.2} s",
            sun.direction[0],
            sun.direction[1],
            sun.direction[2],
            sun.azimuth_deg,
            sun.elevation_deg,
            sun.seconds
        );
    }
    let search = if report.generations == 0 {
        "a pixel fit".to_string()
    } else {
        format!("{} generations", report.generations)
    };
    println!(
        "similarity {:.5} after {search}, {:.2} s; results in {}",
        report.similarity,
        report.timings.total,
        out.display()
    );
}

/// What `cloudfit model` made, and how to estimate on it.
fn print_model(scene: &cloudfit_model::ModelledScene, job: &cloudfit_model::ModelJob, out: &Path) {
    let [nx, ny, nz] = scene.dims;
    let t = &scene.timings;
    println!(
        "modelled {nx} x {ny} x {nz} voxels ({} with cloud) at {}x{}, field of view {:.2} deg ({}); footprint IoU {:.3}; {:.2} s",
        scene.cloud_voxels,
        scene.working_size.0,
        scene.working_size.1,
        scene.fov_y_deg,
        fov_source_text(&scene.fov_source),
        scene.footprint_iou,
        t.mask + t.sky + t.shape + t.voxels + t.check + scene.preview_seconds + scene.write_seconds
    );
    println!(
        "scene in {}; estimate with: cloudfit estimate --scene {} --photo {} --mask {} --out DIR",
        out.display(),
        scene.scene_path.display(),
        job.photo.display(),
        scene.mask_path.display()
    );
}

/// What `cloudfit mask` wrote and the classes' shares.
fn print_mask(report: &cloudfit_estimate::MaskReport, out: &Path, classes: Option<&Path>) {
    let (w, h) = report.size;
    let (ww, wh) = report.working_size;
    let c = report.counts;
    let n = (c.sky + c.cloud + c.other).max(1) as f64;
    println!(
        "wrote {} ({w}x{h}); found at {ww}x{wh}: cloud {:.1} %, sky {:.1} %, other {:.1} %",
        out.display(),
        100.0 * c.cloud as f64 / n,
        100.0 * c.sky as f64 / n,
        100.0 * c.other as f64 / n
    );
    if let Some(classes) = classes {
        println!("wrote {}", classes.display());
    }
}
