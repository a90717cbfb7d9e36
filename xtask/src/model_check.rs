//! `cargo xtask model-check`: model the cloud's volume from a photo (`cloudfit-model`), estimate
//! the parameters and the sun on it (`cloudfit estimate`, the sun hidden), and measure how well
//! the render matches the photo.
//!
//! - Synthetic photos of known procedural cumulus volumes, rendered by the independent reference
//!   renderer (cached as `cargo xtask validate` caches its photos): the render's relative RMSE
//!   over the cloud against the photo, eq. 5 similarity, the estimated sun's error in degrees,
//!   the time; and the modelled cloud relit by two other suns against the true volume's
//!   reference render under the same suns.
//! - The shared real photos with cumulus (`kde_Kite_2560x1600.jpg`, `humus_Meadow_negz.jpg`,
//!   beside the repository): the same figures but the sun's error (there is no truth).
//! - The time of model plus estimate for a 12-megapixel photo (the Kite photo upscaled to
//!   4000 x 3000 in a temporary JPEG), not relit.
//!
//! Everything is written under `target/model-check/<case>/`: `photo.png` (or the photo's own
//! file), `model/` (the modelled scene), `estimate/` (the estimate's outputs), `relit-*.png`
//! and, for the synthetic cases, `truth-relit-*.png`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use cloudfit_estimate::{
    DEFAULT_MAX_SIZE, EstimateJob, EstimateReport, PrecomputeConfig, RenderJob, SearchConfig,
    run_estimate, run_render,
};
use cloudfit_histogram::srgb_decode;
use cloudfit_integrator::{Params, RenderConfig};
use cloudfit_model::{ModelConfig, ModelJob, ModelledScene, run_model};
use glam::DVec3;

use crate::validate::cases::{Case, Framing, Set, SkyKind, VolumeKind, volume_grid};
use crate::validate::photo::{case_photo, srgb_code};

/// What `cargo xtask model-check` was asked for.
pub struct Options {
    /// Only the cases whose name starts with this (`m1`, `m`, `photo-kite`, `photo`).
    pub only: Option<String>,
    /// Skip the 12-megapixel timing.
    pub no_big: bool,
}

/// Two suns to relight with, in the camera's frame (it looks along +z; its right is -x): from
/// the right and a little behind the camera, and from behind the cloud.
const RELIGHT_SUNS: [(&str, [f64; 3]); 2] =
    [("right", [-0.8, 0.45, -0.4]), ("back", [0.25, 0.4, 0.88])];

/// One row of the table.
struct Row {
    name: String,
    /// RMSE of the estimate's render over the cloud, over the RMS of the photo there.
    relative_rmse: f64,
    /// The same RMSE over the RMS of the photo's departure from the sky behind the cloud.
    contrast_rmse: f64,
    similarity: f64,
    sun_error_deg: Option<f64>,
    model_seconds: f64,
    estimate_seconds: f64,
    iou: f64,
    params: Params,
    /// Relit: RMSE of the modelled cloud's relit render against the true volume's, relative,
    /// per relighting sun.
    relit: Vec<f64>,
}

/// Runs the check.
pub fn run(options: &Options) -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/model-check");
    let cache = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/validate/cache");
    let wanted = |name: &str| {
        options
            .only
            .as_ref()
            .is_none_or(|t| name.starts_with(t.as_str()))
    };
    let mut rows = Vec::new();
    for case in synthetic_cases() {
        if wanted(&case.name) {
            rows.push(synthetic_row(&case, &root.join(&case.name), &cache)?);
            print_row(rows.last().context("a row")?);
        }
    }
    let photos = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/photos");
    for (name, file, fov) in [
        ("photo-kite", "kde_Kite_2560x1600.jpg", None),
        ("photo-meadow", "humus_Meadow_negz.jpg", Some(90.0)),
    ] {
        if !wanted(name) {
            continue;
        }
        let path = photos.join(file);
        if !path.is_file() {
            eprintln!("note: {} is absent; skipping {name}", path.display());
            continue;
        }
        rows.push(photo_row(name, &path, fov, &root.join(name), true)?);
        print_row(rows.last().context("a row")?);
    }
    if !options.no_big && wanted("photo-12mp") {
        let source = photos.join("kde_Kite_2560x1600.jpg");
        if source.is_file() {
            let dir = root.join("photo-12mp");
            let big = upscaled_jpeg(&source, 4000, 3000, &dir)?;
            // Timed only: relighting 12 MP twice would take longer than the model and the estimate.
            rows.push(photo_row("photo-12mp", &big, None, &dir, false)?);
            print_row(rows.last().context("a row")?);
        }
    }
    println!();
    print_header();
    for row in &rows {
        print_row(row);
    }
    Ok(())
}

/// The synthetic cases: a procedural cumulus seen level from the side, whole in the frame,
/// with the sun in front, at the side and behind, light haze and a gradient sky.
fn synthetic_cases() -> Vec<Case> {
    let suns: [(&str, [f64; 3]); 4] = [
        ("front", [0.3, 0.6, -0.74]),
        ("side", [-0.85, 0.45, -0.27]),
        ("high", [0.35, 0.85, -0.4]),
        ("back", [0.45, 0.5, 0.74]),
    ];
    suns.iter()
        .enumerate()
        .map(|(n, (label, sun))| Case {
            name: format!("m{}-{label}", n + 1),
            seed: 900 + n as u64,
            attempt: 0,
            set: Set::HeldOut,
            volume: VolumeKind::Cumulus {
                seed: 4242 + 17 * n as u64,
                dims: [112, 40, 74],
            },
            width: 320,
            height: 240,
            framing: Framing {
                fov_y_deg: 40.0,
                yaw_deg: 0.0,
                pitch_deg: 4.0,
                roll_deg: 0.0,
                offset: [0.0, 0.0],
                extent: 0.75,
            },
            sun_direction: DVec3::from_array(*sun).normalize().to_array(),
            sun_label: (*label).into(),
            sun_color: [1.0, 0.95, 0.88],
            sky: SkyKind::Gradient {
                zenith: [0.2, 0.38, 0.85],
                horizon: [0.6, 0.72, 0.88],
            },
            air_distance: 1.0,
            truth: Params {
                extinction: 0.5,
                albedo: 0.7,
                ambient: 0.2,
                air_extinction: [0.08, 0.14, 0.25],
            },
        })
        .collect()
}

/// Models, estimates and relights one synthetic case.
fn synthetic_row(case: &Case, dir: &Path, cache: &Path) -> anyhow::Result<Row> {
    std::fs::create_dir_all(dir)?;
    let grid = volume_grid(&case.volume)?;
    let photo = case_photo(case, &grid, cache)?;
    let photo_path = dir.join("photo.png");
    cloudfit_scene::write_png_codes(&photo_path, photo.width, photo.height, &photo.codes)?;
    let (scene, model_seconds) = model(&photo_path, Some(case.framing.fov_y_deg), dir)?;
    let (report, estimate_seconds) = estimate(&photo_path, &scene, dir)?;
    let mut row = measure(case.name.clone(), &photo_path, &scene, &report, dir)?;
    row.model_seconds = model_seconds;
    row.estimate_seconds = estimate_seconds;
    let truth = DVec3::from_array(case.sun_direction);
    row.sun_error_deg = report.sun.as_ref().map(|sun| {
        DVec3::from_array(sun.direction)
            .angle_between(truth)
            .to_degrees()
    });
    for (label, sun) in RELIGHT_SUNS {
        let relit = relight(&scene, &report, &photo_path, sun, label, dir)?;
        let relit_case = Case {
            sun_direction: DVec3::from_array(sun).normalize().to_array(),
            ..case.clone()
        };
        let truth_photo = case_photo(&relit_case, &grid, cache)?;
        let truth_path = dir.join(format!("truth-relit-{label}.png"));
        cloudfit_scene::write_png_codes(
            &truth_path,
            truth_photo.width,
            truth_photo.height,
            &truth_photo.codes,
        )?;
        let mask = load_mask(&scene.mask_path, photo.width, photo.height)?;
        let relit_linear = decoded(&cloudfit_scene::load_photo(&relit)?.codes);
        let truth_linear: Vec<[f64; 3]> = truth_photo
            .radiance
            .iter()
            .map(|p| p.map(|v| f64::from(srgb_decode(srgb_code(v)))))
            .collect();
        row.relit
            .push(relative_rmse(&relit_linear, &truth_linear, &mask, None));
    }
    Ok(row)
}

/// Models, estimates and (with `relit`) relights one photo without truth.
fn photo_row(
    name: &str,
    photo: &Path,
    fov: Option<f64>,
    dir: &Path,
    relit: bool,
) -> anyhow::Result<Row> {
    std::fs::create_dir_all(dir)?;
    let (scene, model_seconds) = model(photo, fov, dir)?;
    let (report, estimate_seconds) = estimate(photo, &scene, dir)?;
    let mut row = measure(name.into(), photo, &scene, &report, dir)?;
    row.model_seconds = model_seconds;
    row.estimate_seconds = estimate_seconds;
    if relit {
        for (label, sun) in RELIGHT_SUNS {
            relight(&scene, &report, photo, sun, label, dir)?;
        }
    }
    Ok(row)
}

/// `cloudfit model` on `photo` into `dir/model`, clouds cut by the frame allowed; its wall
/// time.
fn model(photo: &Path, fov: Option<f64>, dir: &Path) -> anyhow::Result<(ModelledScene, f64)> {
    let started = Instant::now();
    let scene = run_model(&ModelJob {
        photo: photo.to_path_buf(),
        mask: None,
        fov_y_deg: fov,
        out_dir: dir.join("model"),
        config: ModelConfig {
            allow_cut: true,
            ..ModelConfig::default()
        },
    })
    .with_context(|| format!("modelling {}", photo.display()))?;
    Ok((scene, started.elapsed().as_secs_f64()))
}

/// `cloudfit estimate` on the modelled scene, with the model's mask, into `dir/estimate`; its
/// wall time.
fn estimate(
    photo: &Path,
    scene: &ModelledScene,
    dir: &Path,
) -> anyhow::Result<(EstimateReport, f64)> {
    let started = Instant::now();
    let job = EstimateJob {
        scene: scene.scene_path.clone(),
        photo: photo.to_path_buf(),
        mask: Some(scene.mask_path.clone()),
        out_dir: dir.join("estimate"),
        search: SearchConfig::default_with_seed(1),
        precompute: PrecomputeConfig::default(),
        max_size: DEFAULT_MAX_SIZE,
    };
    let report = run_estimate(&job, &mut |_| {})
        .with_context(|| format!("estimating {}", photo.display()))?;
    Ok((report, started.elapsed().as_secs_f64()))
}

/// The estimate's figures: its render against the photo over the model's mask.
fn measure(
    name: String,
    photo: &Path,
    scene: &ModelledScene,
    report: &EstimateReport,
    dir: &Path,
) -> anyhow::Result<Row> {
    let photo_image = cloudfit_scene::load_photo(photo)?;
    let (w, h) = (photo_image.width, photo_image.height);
    let mask = load_mask(&scene.mask_path, w, h)?;
    let (rw, rh, render) = cloudfit_scene::read_exr(&dir.join("estimate/render.exr"))?;
    anyhow::ensure!(
        (rw, rh) == (w, h),
        "the render is {rw}x{rh}, the photo {w}x{h}"
    );
    let render: Vec<[f64; 3]> = render.iter().map(|p| p.map(f64::from)).collect();
    let photo_linear = decoded(&photo_image.codes);
    let sky = decoded(&cloudfit_scene::load_photo(&dir.join("estimate/sky.png"))?.codes);
    Ok(Row {
        name,
        relative_rmse: relative_rmse(&render, &photo_linear, &mask, None),
        contrast_rmse: relative_rmse(&render, &photo_linear, &mask, Some(&sky)),
        similarity: report.similarity,
        sun_error_deg: None,
        model_seconds: 0.0,
        estimate_seconds: 0.0,
        iou: scene.footprint_iou,
        params: report.params,
        relit: Vec::new(),
    })
}

/// `cloudfit render` of the modelled scene with the estimated parameters and the sun `sun`
/// into `dir/relit-<label>.png`.
fn relight(
    scene: &ModelledScene,
    report: &EstimateReport,
    photo: &Path,
    sun: [f64; 3],
    label: &str,
    dir: &Path,
) -> anyhow::Result<PathBuf> {
    let model_dir = scene.scene_path.parent().context("the scene's folder")?;
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&scene.scene_path)?)?;
    json["sun"]["direction"] = serde_json::json!(sun);
    let relit_scene = model_dir.join(format!("scene-relit-{label}.json"));
    std::fs::write(&relit_scene, serde_json::to_string_pretty(&json)?)?;
    // Parameters without the estimated sun, so that the scene's sun lights the cloud.
    let params = model_dir.join("params-no-sun.json");
    cloudfit_scene::write_params(&params, &report.params, None)?;
    let out = dir.join(format!("relit-{label}.png"));
    run_render(&RenderJob {
        scene: relit_scene,
        params,
        out: out.clone(),
        photo: Some(photo.to_path_buf()),
        mask: Some(scene.mask_path.clone()),
        render: RenderConfig::default(),
    })?;
    Ok(out)
}

fn load_mask(path: &Path, width: usize, height: usize) -> anyhow::Result<Vec<bool>> {
    Ok(cloudfit_scene::load_mask(path, width, height)?)
}

fn decoded(codes: &[[u8; 3]]) -> Vec<[f64; 3]> {
    codes
        .iter()
        .map(|c| c.map(|v| f64::from(srgb_decode(v))))
        .collect()
}

/// RMSE of `render - photo` over the `mask` pixels (all channels), over the RMS of `photo`
/// there, or, with `sky`, of `photo - sky` (the cloud's departure from the sky behind it).
fn relative_rmse(
    render: &[[f64; 3]],
    photo: &[[f64; 3]],
    mask: &[bool],
    sky: Option<&[[f64; 3]]>,
) -> f64 {
    let (mut error, mut scale, mut n) = (0.0, 0.0, 0usize);
    for p in (0..mask.len()).filter(|&p| mask[p]) {
        for c in 0..3 {
            error += (render[p][c] - photo[p][c]).powi(2);
            let reference = sky.map_or(0.0, |s| s[p][c]);
            scale += (photo[p][c] - reference).powi(2);
        }
        n += 1;
    }
    if n == 0 || scale == 0.0 {
        return f64::NAN;
    }
    (error / scale).sqrt()
}

/// `source` scaled (bilinear, in code values) to `width x height` and saved as a JPEG in `dir`.
fn upscaled_jpeg(
    source: &Path,
    width: usize,
    height: usize,
    dir: &Path,
) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(dir)?;
    let path = dir.join(format!("photo-{width}x{height}.jpg"));
    if path.is_file() {
        return Ok(path);
    }
    let photo = cloudfit_scene::load_photo(source)?;
    let (sw, sh) = (photo.width as f64, photo.height as f64);
    let mut bytes = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        let fy = ((y as f64 + 0.5) * sh / height as f64 - 0.5).clamp(0.0, sh - 1.0);
        for x in 0..width {
            let fx = ((x as f64 + 0.5) * sw / width as f64 - 0.5).clamp(0.0, sw - 1.0);
            let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
            let (x1, y1) = (
                (x0 + 1).min(photo.width - 1),
                (y0 + 1).min(photo.height - 1),
            );
            let (tx, ty) = (fx - x0 as f64, fy - y0 as f64);
            for c in 0..3 {
                let at = |xx: usize, yy: usize| f64::from(photo.code(xx, yy)[c]);
                let top = at(x0, y0) * (1.0 - tx) + at(x1, y0) * tx;
                let bottom = at(x0, y1) * (1.0 - tx) + at(x1, y1) * tx;
                bytes.push((top * (1.0 - ty) + bottom * ty).round() as u8);
            }
        }
    }
    let file = std::io::BufWriter::new(std::fs::File::create(&path)?);
    image::codecs::jpeg::JpegEncoder::new_with_quality(file, 92).encode(
        &bytes,
        width as u32,
        height as u32,
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(path)
}

fn print_header() {
    println!(
        "{:<10} {:>8} {:>8} {:>7} {:>7} {:>6} {:>7} {:>7} {:>7}  {:<34} relit rel. RMSE (right, back)",
        "case",
        "rel RMSE",
        "contrast",
        "eq. 5",
        "sun deg",
        "IoU",
        "model s",
        "est. s",
        "total s",
        "estimate (kappa, beta, I_m, air)"
    );
}

fn print_row(row: &Row) {
    let p = &row.params;
    let sun = row
        .sun_error_deg
        .map_or_else(|| "-".to_string(), |e| format!("{e:.2}"));
    let relit: Vec<String> = row.relit.iter().map(|r| format!("{r:.3}")).collect();
    println!(
        "{:<10} {:>8.4} {:>8.4} {:>7.4} {:>7} {:>6.3} {:>7.2} {:>7.2} {:>7.2}  {:<34} {}",
        row.name,
        row.relative_rmse,
        row.contrast_rmse,
        row.similarity,
        sun,
        row.iou,
        row.model_seconds,
        row.estimate_seconds,
        row.model_seconds + row.estimate_seconds,
        format!(
            "{:.3} {:.3} {:.3} [{:.2} {:.2} {:.2}]",
            p.extinction,
            p.albedo,
            p.ambient,
            p.air_extinction[0],
            p.air_extinction[1],
            p.air_extinction[2]
        ),
        if relit.is_empty() {
            "-".to_string()
        } else {
            relit.join(", ")
        }
    );
}
