//! `cargo xtask validate`: estimate photos that cloudfit did not render back, and check the
//! errors.
//!
//! Every photo is rendered by the independent reference renderer (`cloudfit-reference`: f64,
//! the sun depth marched from every quadrature node, 4 x 4 sub-pixel rays a pixel), from a
//! seeded case that varies the volume, the framing, the sun, the sky, the haze and the
//! parameters ([`cases`]). Each case is estimated with the automatic mask and with its true
//! mask eroded and dilated by 2 pixels, by histograms and pixel by pixel, and once by the
//! paper's algorithm with the true mask. Bounds: by histograms every parameter within 2 % and
//! eq. 5 at the estimate at least the truth's; pixel by pixel every parameter within 1 % and
//! the median error under 0.3 %; where the sky is read from the photo (a sky outside the scene's
//! models), 5 % and 2 %; the paper's algorithm is reported, not bounded.

pub(crate) mod cases;
pub(crate) mod photo;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::bail;
use cloudfit_estimate::{
    Comparison, DEFAULT_MAX_SIZE, EstimateInputs, EstimateJob, EstimateSetup, PrecomputeConfig,
    SearchConfig, compare,
};
use cloudfit_integrator::Params;

use cases::{Case, HELD_OUT_SEEDS, QUICK_SEEDS, TUNING_SEEDS, VolumeKind};
use photo::{CaseFiles, CasePhoto};

/// Largest relative error of any parameter by histograms.
const HISTOGRAM_BOUND: f64 = 0.02;
/// Largest relative error of any parameter pixel by pixel.
const PIXEL_BOUND: f64 = 0.01;
/// The bounds when the sky is read from the photo (a sky outside the scene's models): the sky
/// behind a translucent cloud is not seen, only filled in, and a cloud nearly the sky's colour
/// turns the fill's error into the air's.
const PHOTO_SKY_BOUNDS: (f64, f64) = (0.05, 0.02);
/// Largest median, over the pixel rows, of their worst relative error.
const PIXEL_MEDIAN_BOUND: f64 = 0.003;

/// What `cargo xtask validate` was asked for.
pub struct Options {
    /// Three cases instead of sixteen.
    pub quick: bool,
    /// `tuning`, `held-out` or `all`.
    pub set: String,
    /// Only the rows whose case, volume, mask or comparison contains this.
    pub only: Option<String>,
    /// Sub-pixel rays a side for every estimate (`None`: each estimate's own choice).
    pub sub_pixels: Option<usize>,
}

/// How a row's estimate was made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Method {
    Histograms,
    Pixels,
    Paper,
}

impl Method {
    fn label(self) -> &'static str {
        match self {
            Method::Histograms => "histograms",
            Method::Pixels => "pixels",
            Method::Paper => "paper",
        }
    }
}

/// One row of the table.
struct Row {
    case: String,
    set: &'static str,
    volume: String,
    framing: String,
    light: String,
    fill: f64,
    mask: &'static str,
    method: Method,
    worst: f64,
    worst_param: &'static str,
    similarity: f64,
    truth_similarity: f64,
    seconds: f64,
    /// The sky was read from the photo.
    photo_sky: bool,
    /// Why the estimate failed, when it did (the row then counts as over its bound).
    error: Option<String>,
}

/// Runs the validation and prints its table; fails when a bound is broken.
pub fn run(options: &Options) -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/validate");
    let seeds: Vec<u64> = if options.quick {
        QUICK_SEEDS.to_vec()
    } else {
        match options.set.as_str() {
            "tuning" => TUNING_SEEDS.to_vec(),
            "held-out" => HELD_OUT_SEEDS.to_vec(),
            "all" => TUNING_SEEDS
                .iter()
                .chain(&HELD_OUT_SEEDS)
                .copied()
                .collect(),
            other => bail!("--set takes tuning, held-out or all, not {other:?}"),
        }
    };
    let start = Instant::now();
    let mut rows = Vec::new();
    let mut skipped = Vec::new();
    print_header();
    for seed in seeds {
        let Some((case, grid)) = case_of(seed, &mut skipped)? else {
            continue;
        };
        if !mask_runs_of(&case).iter().any(|label| {
            options
                .only
                .as_ref()
                .is_none_or(|t| label.contains(t.as_str()))
        }) {
            continue;
        }
        let photo = photo::case_photo(&case, &grid, &root.join("cache"))?;
        let dir = root.join("cases").join(&case.name);
        let files = photo::write_inputs(&case, &grid, &photo, &dir.join("input"))?;
        let (disagreement, k) =
            render_disagreement(&case, &photo, &files, &dir, options.sub_pixels)?;
        println!(
            "{:<5} reference photo {}; cloudfit's render at the truth ({k}x{k} rays a pixel) differs from it by {:.2e} relative RMS over the cloud",
            case.name,
            if photo.render_seconds > 0.0 {
                format!("rendered in {:.0} s", photo.render_seconds)
            } else {
                "from the cache".to_string()
            },
            disagreement
        );
        for row in case_rows(&case, &photo, &files, &dir, options)? {
            print_row(&row);
            rows.push(row);
        }
    }
    for note in &skipped {
        println!("SKIPPED {note}");
    }
    let failures = check(&rows);
    println!(
        "{} rows in {:.0} s; {} over a bound",
        rows.len(),
        start.elapsed().as_secs_f64(),
        failures.len()
    );
    if !failures.is_empty() {
        bail!("{}", failures.join("\n"));
    }
    Ok(())
}

/// The case of `seed` with its grid, drawn again until its photo is well exposed (judged on
/// cloudfit's own render, which is quick); `None` with a note when its volume is absent.
fn case_of(
    seed: u64,
    skipped: &mut Vec<String>,
) -> anyhow::Result<Option<(Case, cloudfit_volume::DensityGrid)>> {
    for attempt in 0..30 {
        let case = cases::draw_case(seed, attempt);
        let grid = match cases::volume_grid(&case.volume) {
            Ok(grid) => grid,
            Err(e) if matches!(case.volume, VolumeKind::Disney { .. }) => {
                let note = format!("{} ({}): {e:#}", case.name, case.volume.label());
                if std::env::var_os("CI").is_some() {
                    bail!("{note}");
                }
                skipped.push(note);
                return Ok(None);
            }
            Err(e) => return Err(e),
        };
        if well_exposed(&case, &grid)? {
            return Ok(Some((case, grid)));
        }
    }
    bail!("no well-exposed draw for seed {seed}")
}

/// Whether cloudfit's render of `case` shows its cloud (at least 3 % of the frame, departing
/// from the sky by 6 codes on average) without clipping more than 2 % of it in any channel.
fn well_exposed(case: &Case, grid: &cloudfit_volume::DensityGrid) -> anyhow::Result<bool> {
    let (position, look_at, up) = photo::camera_of(case, grid)?;
    let scene = cloudfit_scene::Scene {
        path: PathBuf::from(format!("case {}", case.name)),
        volume: grid.clone(),
        volume_path: PathBuf::from("volume.npy"),
        camera: cloudfit_scene::CameraSpec {
            position,
            look_at,
            up,
            fov_y_deg: case.framing.fov_y_deg,
            width: Some(case.width),
            height: Some(case.height),
        },
        sun: cloudfit_scene::SunSpec {
            direction: Some(glam::DVec3::from_array(case.sun_direction)),
            color: case.sun_color,
        },
        sky: cloudfit_scene::SkySpec::Constant([0.0; 3]),
        atmosphere_distance: case.air_distance,
        ranges: Default::default(),
    };
    let sky = match &case.sky {
        cases::SkyKind::Constant(c) => cloudfit_atmosphere::Sky::Constant(*c),
        cases::SkyKind::Gradient { zenith, horizon }
        | cases::SkyKind::FromPhoto {
            zenith, horizon, ..
        } => cloudfit_atmosphere::Sky::Gradient {
            zenith: *zenith,
            horizon: *horizon,
        },
    };
    let config = PrecomputeConfig::default();
    let stage = cloudfit_estimate::Stage::new(&scene, case.width, case.height, sky, &config)?;
    let sun = stage.sun_depth(scene.sun.direction.unwrap_or(glam::DVec3::Y), &config.sun)?;
    let image = stage.render(&sun, &case.truth, &config.render)?;
    let sky_image = stage.sky_image();
    let (mut cloud, mut clipped, mut departure) = (0usize, [0usize; 3], 0.0f64);
    for ((pixel, &is_cloud), sky) in image.pixels.iter().zip(&image.cloud).zip(&sky_image) {
        if !is_cloud {
            continue;
        }
        cloud += 1;
        let codes = pixel.map(|v| photo::srgb_code(f64::from(v)));
        let sky_codes = sky.map(|v| photo::srgb_code(f64::from(v)));
        for c in 0..3 {
            clipped[c] += usize::from(codes[c] == 255);
            departure += (f64::from(codes[c]) - f64::from(sky_codes[c])).abs() / 3.0;
        }
    }
    let n = cloud.max(1) as f64;
    Ok(cloud as f64 >= 0.03 * (case.width * case.height) as f64
        && clipped.iter().all(|&k| k as f64 <= 0.02 * n)
        && departure / n >= 6.0)
}

/// The masks a case is estimated with: the automatic one (`None`), the true one eroded and
/// dilated by 2 pixels; the true one for the paper's algorithm (not with `quick`).
fn mask_runs(files: &CaseFiles, quick: bool) -> Vec<(&'static str, Option<PathBuf>, Method)> {
    let mut runs = Vec::new();
    for method in [Method::Histograms, Method::Pixels] {
        runs.push(("auto", None, method));
        runs.push(("eroded", Some(files.masks[1].clone()), method));
        runs.push(("dilated", Some(files.masks[2].clone()), method));
    }
    // The paper's algorithm is slow (100 individuals, 150 generations on every pixel): not in
    // the quick run.
    if !quick {
        runs.push(("true", Some(files.masks[0].clone()), Method::Paper));
    }
    runs
}

/// The labels of a case's rows, as `--only` matches them.
fn mask_runs_of(case: &Case) -> Vec<String> {
    let mut labels = Vec::new();
    for method in [Method::Histograms, Method::Pixels, Method::Paper] {
        for mask in ["auto", "eroded", "dilated", "true"] {
            labels.push(row_label(case, mask, method));
        }
    }
    labels
}

fn row_label(case: &Case, mask: &str, method: Method) -> String {
    format!(
        "{} {} {mask} {}",
        case.name,
        case.volume.label(),
        method.label()
    )
}

/// The relative RMS difference, over the true mask's pixels and the channels, between the
/// reference photo's radiance and cloudfit's full-quality render at the truth, as the estimate
/// renders it (its sub-pixel rays, or `sub_pixels` a side); and that number of rays a side.
fn render_disagreement(
    case: &Case,
    photo: &CasePhoto,
    files: &CaseFiles,
    dir: &Path,
    sub_pixels: Option<usize>,
) -> anyhow::Result<(f64, usize)> {
    let mut job = EstimateJob {
        scene: files.scene.clone(),
        photo: files.photo.clone(),
        mask: Some(files.masks[0].clone()),
        out_dir: dir.join("output-disagreement"),
        search: SearchConfig {
            comparison: Comparison::Pixels,
            ..SearchConfig::default_with_seed(case.seed)
        },
        precompute: PrecomputeConfig::default(),
        max_size: DEFAULT_MAX_SIZE,
    };
    job.search.tuning.sub_pixels = sub_pixels;
    let inputs = EstimateInputs::load(&job)?;
    let setup = EstimateSetup::new(&job, &inputs, &mut |_| {})?;
    let image = setup.render(&case.truth)?;
    let (mut squares, mut count) = (0.0, 0usize);
    for ((reference, ours), &cloud) in photo
        .radiance
        .iter()
        .zip(&image.pixels)
        .zip(&photo.true_mask)
    {
        if cloud {
            for c in 0..3 {
                let relative = (f64::from(ours[c]) - reference[c]) / reference[c].max(1e-6);
                squares += relative * relative;
                count += 1;
            }
        }
    }
    Ok((
        (squares / count.max(1) as f64).sqrt(),
        setup.facts.sub_pixels,
    ))
}

/// Every row of one case.
fn case_rows(
    case: &Case,
    photo: &CasePhoto,
    files: &CaseFiles,
    dir: &Path,
    options: &Options,
) -> anyhow::Result<Vec<Row>> {
    let fill =
        photo.true_mask.iter().filter(|&&m| m).count() as f64 / (photo.width * photo.height) as f64;
    let mut rows = Vec::new();
    for (mask, mask_path, method) in mask_runs(files, options.quick) {
        let label = row_label(case, mask, method);
        if options
            .only
            .as_ref()
            .is_some_and(|text| !label.contains(text.as_str()))
        {
            continue;
        }
        let search = match method {
            Method::Paper => SearchConfig::paper(case.seed),
            Method::Histograms => SearchConfig {
                comparison: Comparison::Histograms,
                ..SearchConfig::default_with_seed(case.seed)
            },
            Method::Pixels => SearchConfig {
                comparison: Comparison::Pixels,
                ..SearchConfig::default_with_seed(case.seed)
            },
        };
        let mut search = search;
        if options.sub_pixels.is_some() {
            search.tuning.sub_pixels = options.sub_pixels;
        }
        let job = EstimateJob {
            scene: files.scene.clone(),
            photo: files.photo.clone(),
            mask: mask_path,
            out_dir: dir.join(format!("output-{mask}-{}", method.label())),
            search,
            precompute: PrecomputeConfig::default(),
            max_size: DEFAULT_MAX_SIZE,
        };
        let t = Instant::now();
        // A failed estimate is a row of the table (over every bound), not the end of the run.
        let (worst_param, worst, similarity, truth_similarity, error) =
            match estimate(&job, &case.truth) {
                Ok((estimate, similarity, truth_similarity)) => {
                    let (worst_param, worst) = compare(&case.truth, &estimate)
                        .into_iter()
                        .map(|(name, _, _, error)| (name, error))
                        .fold(("", 0.0), |a, b| if b.1 > a.1 { b } else { a });
                    (worst_param, worst, similarity, truth_similarity, None)
                }
                Err(e) => (
                    "-",
                    f64::INFINITY,
                    f64::NAN,
                    f64::NAN,
                    Some(format!("{e:#}")),
                ),
            };
        let seconds = t.elapsed().as_secs_f64();
        rows.push(Row {
            case: case.name.clone(),
            set: case.set.label(),
            volume: case.volume.label(),
            framing: case.framing.label(),
            light: format!("{}/{}", case.sun_label, case.sky.label()),
            fill,
            mask,
            method,
            worst,
            worst_param,
            similarity,
            truth_similarity,
            seconds,
            photo_sky: matches!(case.sky, cases::SkyKind::FromPhoto { .. }),
            error,
        });
    }
    Ok(rows)
}

/// The estimate of `job`, and eq. 5 at it and at `truth`, both scored alike.
fn estimate(job: &EstimateJob, truth: &Params) -> anyhow::Result<(Params, f64, f64)> {
    let inputs = EstimateInputs::load(job)?;
    let setup = EstimateSetup::new(job, &inputs, &mut |_| {})?;
    let result = setup.search(&mut |_| {})?;
    let (similarity, _) = setup.similarity_of(&result.params)?;
    let (truth_similarity, _) = setup.similarity_of(truth)?;
    Ok((result.params, similarity, truth_similarity))
}

fn print_header() {
    println!(
        "{:<5} {:<8} {:<11} {:<22} {:<12} {:>5} {:<7} {:<10} {:>8} {:<17} {:>8} {:>8} {:>6}",
        "case",
        "set",
        "volume",
        "framing",
        "sun/sky",
        "fill",
        "mask",
        "compare",
        "worst",
        "(parameter)",
        "eq5 est",
        "eq5 true",
        "s"
    );
}

fn print_row(row: &Row) {
    let what = format!(
        "{:<5} {:<8} {:<11} {:<22} {:<12} {:>4.0}% {:<7} {:<10}",
        row.case,
        row.set,
        row.volume,
        row.framing,
        row.light,
        100.0 * row.fill,
        row.mask,
        row.method.label(),
    );
    match &row.error {
        Some(error) => println!("{what} failed: {error}"),
        None => println!(
            "{what} {:>7.3}% {:<17} {:>8.5} {:>8.5} {:>6.1}",
            100.0 * row.worst,
            row.worst_param,
            row.similarity,
            row.truth_similarity,
            row.seconds
        ),
    }
}

/// The broken bounds, one line each.
fn check(rows: &[Row]) -> Vec<String> {
    let mut failures = Vec::new();
    for row in rows {
        let name = format!("{} {} {}", row.case, row.mask, row.method.label());
        if let Some(error) = &row.error {
            failures.push(format!("{name}: failed: {error}"));
            continue;
        }
        let (histogram_bound, pixel_bound) = if row.photo_sky {
            PHOTO_SKY_BOUNDS
        } else {
            (HISTOGRAM_BOUND, PIXEL_BOUND)
        };
        match row.method {
            Method::Histograms => {
                if row.worst > histogram_bound {
                    failures.push(format!(
                        "{name}: {} off by {:.3} % (bound {} %)",
                        row.worst_param,
                        100.0 * row.worst,
                        100.0 * histogram_bound
                    ));
                }
                if row.similarity < row.truth_similarity {
                    failures.push(format!(
                        "{name}: eq. 5 {:.5} at the estimate, below the truth's {:.5}",
                        row.similarity, row.truth_similarity
                    ));
                }
            }
            Method::Pixels if row.worst > pixel_bound => failures.push(format!(
                "{name}: {} off by {:.3} % (bound {} %)",
                row.worst_param,
                100.0 * row.worst,
                100.0 * pixel_bound
            )),
            _ => {}
        }
    }
    let mut pixel: Vec<f64> = rows
        .iter()
        .filter(|r| r.method == Method::Pixels)
        .map(|r| r.worst)
        .collect();
    pixel.sort_by(f64::total_cmp);
    if let Some(&median) = pixel.get(pixel.len() / 2)
        && median > PIXEL_MEDIAN_BOUND
    {
        failures.push(format!(
            "pixel rows: median worst error {:.3} % (bound 0.3 %)",
            100.0 * median
        ));
    }
    failures
}
