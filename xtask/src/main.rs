//! Repository automation: `cargo xtask <task>`.
//!
//! - `synth --seed N --out DIR [--noisy-jpeg]`: write a complete synthetic case (volume, scene,
//!   truth, photo, mask); with `--noisy-jpeg` the photo is `photo.jpg`, with sensor noise and
//!   JPEG compression.
//! - `validate [--quick] [--set tuning|held-out|all] [--only TEXT] [--sub-pixels K]`: render
//!   seeded cases with the independent reference renderer, estimate them back with several masks
//!   and comparisons, print one table and fail over a bound (see `validate/mod.rs`).
//! - `model-check [--only TEXT] [--no-big]`: model the volume from photos (synthetic ones of known
//!   volumes, the shared real ones, a 12-megapixel one), estimate on it with the sun hidden, and
//!   print the render's error, eq. 5, the sun's error and the time (see `model_check.rs`).
//! - `mask-score --data DIR [--part tune|holdout|all] [--max-size N] [--only SET] [--dump DIR]`:
//!   score the automatic cloud mask against hand-made ground truth (see `mask_score.rs`).
//! - `render-bench [--cloudfit BIN[,BIN...]] [--only TEXT] [--repeats N]`: time `cloudfit render`
//!   on a small and a frame-filling paper-scale cloud, an empty sky and a 12-megapixel frame, with
//!   each image's error against the reference renderer (see `render_bench.rs`).

mod mask_score;
mod model_check;
mod probe_job;
mod render_bench;
#[cfg(test)]
mod tidy;
mod validate;

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use cloudfit_estimate::{
    Comparison, DEFAULT_MAX_SIZE, EstimateJob, PrecomputeConfig, SearchConfig, SynthCase,
    SynthSpec, compare, run_estimate, synth_case, write_synth_case,
};
use cloudfit_integrator::Params;
use cloudfit_scene::SkySpec;
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str| args.iter().any(|a| a == name);
    let value = |name: &str| -> Option<String> {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    match args.first().map(String::as_str) {
        Some("synth") => {
            let seed: u64 = value("--seed").unwrap_or_else(|| "1".into()).parse()?;
            let out = PathBuf::from(value("--out").context("synth needs --out DIR")?);
            let mut spec = case_spec(seed, flag("--paper-scale"));
            let numbers = |text: String| -> anyhow::Result<Vec<usize>> {
                text.split(',').map(|n| Ok(n.trim().parse()?)).collect()
            };
            if let Some(dims) = value("--dims") {
                let dims = numbers(dims)?;
                anyhow::ensure!(dims.len() == 3, "--dims takes NX,NY,NZ");
                spec.dims = [dims[0], dims[1], dims[2]];
            }
            if let Some(size) = value("--size") {
                let size = numbers(size)?;
                anyhow::ensure!(size.len() == 2, "--size takes WIDTH,HEIGHT");
                (spec.width, spec.height) = (size[0], size[1]);
            }
            let case = if value("--dims").is_some() || value("--size").is_some() {
                synth_case(&spec)?
            } else {
                well_exposed_case(seed, flag("--paper-scale"))?
            };
            let files = if flag("--noisy-jpeg") {
                case.write_noisy_jpeg(&out, flag("--sky-from-photo"), noise_seed(seed))?
            } else {
                write_synth_case(&case, &out, flag("--sky-from-photo"))?
            };
            println!(
                "wrote {} (truth in {})",
                out.display(),
                files.truth.display()
            );
            Ok(())
        }
        Some("validate") => validate::run(&validate::Options {
            quick: flag("--quick"),
            set: value("--set").unwrap_or_else(|| "all".into()),
            only: value("--only"),
            sub_pixels: value("--sub-pixels").map(|v| v.parse()).transpose()?,
        }),
        Some("model-check") => model_check::run(&model_check::Options {
            only: value("--only"),
            no_big: flag("--no-big"),
        }),
        Some("mask-score") => mask_score::run(&args[1..]),
        Some("render-bench") => render_bench::run(&render_bench::Options {
            binaries: value("--cloudfit").map_or_else(
                || vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/release/cloudfit")],
                |list| list.split(',').map(PathBuf::from).collect(),
            ),
            only: value("--only"),
            repeats: value("--repeats").map_or(Ok(3), |v| v.parse())?,
        }),
        Some("bench") => bench(flag("--quick"), value("--only").as_deref()),
        Some("bench-one") => bench_one(
            args.get(1).map(String::as_str).unwrap_or_default(),
            flag("--quick"),
        ),
        Some("noise-probe") => {
            let seed: u64 = value("--seed").unwrap_or_else(|| "1".into()).parse()?;
            let at = value("--at")
                .map(|v| {
                    v.split(',')
                        .map(|x| x.parse::<f64>())
                        .collect::<Result<Vec<_>, _>>()
                })
                .transpose()?;
            noise_probe(seed, at)
        }
        Some("probe-job") => {
            let triple = |name: &str| -> anyhow::Result<[f64; 3]> {
                let v: Vec<f64> = value(name)
                    .with_context(|| format!("probe-job needs {name} K,B,M"))?
                    .split(',')
                    .map(|x| x.trim().parse::<f64>())
                    .collect::<Result<_, _>>()?;
                anyhow::ensure!(v.len() == 3, "{name} takes three numbers");
                Ok([v[0], v[1], v[2]])
            };
            probe_job::probe_job(
                PathBuf::from(value("--scene").context("--scene")?),
                PathBuf::from(value("--photo").context("--photo")?),
                value("--mask").map(PathBuf::from),
                triple("--from")?,
                triple("--to")?,
                value("--steps").map_or(Ok(10), |s| s.parse())?,
            )
        }
        Some("probe") => {
            let seed: u64 = value("--seed").unwrap_or_else(|| "1".into()).parse()?;
            probe(&case_spec(seed, flag("--paper-scale")), flag("--emd"))
        }
        _ => {
            eprintln!(
                "usage: cargo xtask synth --seed N --out DIR [--sky-from-photo] [--paper-scale] [--dims NX,NY,NZ] [--size W,H] [--noisy-jpeg]"
            );
            eprintln!("       cargo xtask probe --seed N [--paper-scale] [--emd]");
            eprintln!(
                "       cargo xtask validate [--quick] [--set tuning|held-out|all] [--only TEXT] [--sub-pixels K]"
            );
            eprintln!("       cargo xtask bench [--quick] [--only TEXT]");
            eprintln!("       cargo xtask model-check [--only TEXT] [--no-big]");
            eprintln!(
                "       cargo xtask render-bench [--cloudfit BIN[,BIN...]] [--only TEXT] [--repeats N]"
            );
            eprintln!(
                "       cargo xtask mask-score --data DIR [--part tune|holdout|all] [--max-size N] [--only SET] [--dump DIR]"
            );
            bail!("unknown task")
        }
    }
}

/// Seeded case `seed`: truth values drawn from the middle of each range (off both search
/// grids), a sun direction, a sky model and a sun colour of its own; seed 0 is the paper-scale
/// case.
fn case_spec(seed: u64, paper_scale: bool) -> SynthSpec {
    case_spec_attempt(seed, 0, paper_scale)
}

/// Largest fraction of a synthetic photo's cloud pixels that may be clipped at code 255 in a
/// channel. A photo whose cloud is mostly white carries no information about the parameters
/// (every value above the clip looks the same), so such draws are redrawn, as a photographer
/// would expose for the cloud.
const MAX_CLIPPED: f64 = 0.02;

/// Case `seed` drawn until its photo is well exposed (deterministic: attempt `k` uses its own
/// seeded stream).
fn well_exposed_case(seed: u64, paper_scale: bool) -> anyhow::Result<cloudfit_estimate::SynthCase> {
    for attempt in 0..50 {
        let case = synth_case(&case_spec_attempt(seed, attempt, paper_scale))?;
        let cloud: Vec<&[u8; 3]> = case
            .photo
            .iter()
            .zip(&case.mask)
            .filter(|(_, m)| **m)
            .map(|(p, _)| p)
            .collect();
        let clipped = (0..3)
            .map(|c| {
                cloud.iter().filter(|p| p[c] == 255).count() as f64 / cloud.len().max(1) as f64
            })
            .fold(0.0, f64::max);
        if clipped <= MAX_CLIPPED {
            return Ok(case);
        }
    }
    bail!("no well-exposed draw for case {seed}")
}

fn case_spec_attempt(seed: u64, attempt: u64, paper_scale: bool) -> SynthSpec {
    let mut rng = ChaCha8Rng::seed_from_u64(0x0C10_DF17 ^ seed ^ (attempt << 32));
    let mut draw = |lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
    let truth = Params {
        extinction: draw(0.25, 0.75),
        albedo: draw(0.3, 0.8),
        ambient: draw(0.1, 0.4),
        air_extinction: [draw(0.2, 1.6), draw(0.2, 1.6), draw(0.2, 1.6)],
    };
    let azimuth = draw(-120.0, 120.0).to_radians();
    let elevation = draw(20.0, 70.0).to_radians();
    let sun_direction = DVec3::new(
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
        -elevation.cos() * azimuth.cos(),
    );
    let sun_color = [1.0, draw(0.85, 1.0), draw(0.7, 1.0)];
    let sky = if seed.is_multiple_of(2) {
        SkySpec::Constant([draw(0.2, 0.4), draw(0.4, 0.6), draw(0.75, 0.95)])
    } else {
        SkySpec::Gradient {
            zenith: [draw(0.15, 0.3), draw(0.35, 0.5), draw(0.75, 0.95)],
            horizon: [draw(0.55, 0.75), draw(0.65, 0.8), draw(0.8, 0.95)],
        }
    };
    let (dims, width, height) = if paper_scale {
        ([280, 100, 186], 640, 480)
    } else {
        ([112, 40, 74], 256, 192)
    };
    SynthSpec {
        seed,
        dims,
        width,
        height,
        sun_direction,
        sun_color,
        sky,
        truth,
    }
}

/// Prints the similarity at the truth and around it: how sharp the optimum is, and how close to
/// 1 the evaluator gets on the full-quality photo.
fn probe(spec: &SynthSpec, flag_emd: bool) -> anyhow::Result<()> {
    let spec = &well_exposed_case(spec.seed, spec.dims[0] > 200)?.spec;
    use cloudfit_estimate::{AirSearch, Metric, Objective, Stage};
    use cloudfit_histogram::ChannelHistogram;
    use cloudfit_integrator::{Evaluator, EvaluatorConfig};
    let case = synth_case(spec)?;
    let config = PrecomputeConfig::default();
    let sky = case.scene.sky.to_sky().context("sky")?;
    let stage = Stage::new(&case.scene, spec.width, spec.height, sky, &config)?;
    let sun = stage.sun_depth(spec.sun_direction, &config.sun)?;
    let samples = stage.view_samples(&sun, &config.view)?;
    let sky_image = stage.sky_image();
    let channel = |c: usize| {
        ChannelHistogram::from_codes(
            case.photo
                .iter()
                .zip(&case.mask)
                .filter(|(_, m)| **m)
                .map(|(p, _)| p[c]),
            256,
        )
    };
    let objective = Objective {
        target: [channel(0)?, channel(1)?, channel(2)?],
        sky: [0, 1, 2].map(|c| {
            samples
                .cloud_pixels()
                .iter()
                .map(|&p| sky_image[p as usize][c])
                .collect()
        }),
        sun_color: stage.sun_color,
        air_distance: stage.air_distance,
        air: AirSearch {
            min: 0.0,
            max: 2.0,
            step: 0.05,
            refine_iterations: 24,
            scan_pixels: 0,
        },
        metric: if flag_emd {
            Metric::EarthMover
        } else {
            Metric::Similarity
        },
    };
    let evaluator = Evaluator::new(&samples, EvaluatorConfig::default());
    let t = spec.truth;
    println!(
        "cloud pixels {}, samples {}",
        samples.cloud_pixel_count(),
        samples.sample_count()
    );
    let show = |label: &str, k: f64, b: f64, m: f64| {
        let e = objective.evaluate(&evaluator.terms(k), b, m);
        println!(
            "{label:<22} similarity {:.5} air [{:.4} {:.4} {:.4}]",
            e.similarity, e.air_extinction[0], e.air_extinction[1], e.air_extinction[2]
        );
    };
    show("truth", t.extinction, t.albedo, t.ambient);
    let transport = cloudfit_estimate::transport::TransportObjective::new(
        &objective.target,
        objective.sky.clone(),
        objective.sun_color,
        objective.air_distance,
        2.0,
    );
    let w2 = |k: f64, b: f64, m: f64| transport.evaluate(&evaluator.terms(k), b, m);
    println!(
        "transport at truth {:?}",
        w2(t.extinction, t.albedo, t.ambient)
    );
    if let Some(other) = std::env::args().skip_while(|a| a != "--at").nth(1) {
        let v: Vec<f64> = other.split(',').map(|x| x.parse().unwrap_or(0.0)).collect();
        println!("transport at {v:?}: {:?}", w2(v[0], v[1], v[2]));
    }
    for f in [0.99, 1.01, 0.98, 1.02] {
        show(
            &format!("extinction x{f}"),
            t.extinction * f,
            t.albedo,
            t.ambient,
        );
        show(
            &format!("albedo x{f}"),
            t.extinction,
            t.albedo * f,
            t.ambient,
        );
        show(
            &format!("ambient x{f}"),
            t.extinction,
            t.albedo,
            t.ambient * f,
        );
    }
    Ok(())
}

/// The configurations `cargo xtask bench` measures, each a change to the default estimate of
/// the bench's case (`input`: the case as written; `hidden`: its scene without the sun's
/// direction; `padded`: its volume in a grid twice as large on each axis, empty around it).
const BENCH_CONFIGS: [&str; 25] = [
    "pixels (default)",
    "pixels, fit view step 0.125",
    "pixels, fit view step 0.5",
    "pixels, 30k fit pixels",
    "pixels, sun hidden",
    "pixels, padded 2x",
    "pixels, no empty-space skipping",
    "pixels, no early exit in the render",
    "histograms",
    "histograms, final render marched again",
    "histograms, view step 0.25",
    "histograms, refine on 12k pixels",
    "histograms, one refinement start",
    "histograms, refine tolerance 1e-7",
    "histograms, air scan on every pixel",
    "histograms, refine air bracket not narrowed",
    "histograms, GA on 12k pixels",
    "histograms, GA scan on every pixel",
    "histograms, GA on unmerged samples",
    "histograms, GA terms summed",
    "histograms, no early ray exit",
    "histograms, no extinction panels",
    "histograms, padded 2x",
    "histograms, no empty-space skipping",
    "histograms, --paper",
];

/// Prepares the bench's inputs under `target/bench`, then runs every configuration in a process
/// of its own (so that each one's peak memory is its own) and prints the table.
fn bench(quick: bool, only: Option<&str>) -> anyhow::Result<()> {
    let work = bench_dir();
    let case = well_exposed_case(if quick { 2 } else { 11 }, !quick)?;
    write_synth_case(&case, &work.join("input"), false)?;
    let mut hidden = case.clone();
    hidden.scene.sun.direction = None;
    write_synth_case(&hidden, &work.join("hidden"), false)?;
    write_padded(&case, &work.join("padded"))?;
    println!(
        "{:<36} {:>7} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>8} {:>9} {:>9}",
        "configuration",
        "total s",
        "sun s",
        "lat s",
        "view s",
        "ga s",
        "fit s",
        "rend s",
        "peak MB",
        "worst err",
        "render err"
    );
    let exe = std::env::current_exe()?;
    for name in BENCH_CONFIGS
        .iter()
        .filter(|name| only.is_none_or(|text| name.contains(text)))
    {
        let mut command = std::process::Command::new(&exe);
        command.arg("bench-one").arg(name);
        if quick {
            command.arg("--quick");
        }
        let output = command.output()?;
        if !output.status.success() {
            bail!(
                "bench {name:?} failed: {}",
                String::from_utf8_lossy(&output.stderr)
            );
        }
        let stdout = String::from_utf8_lossy(&output.stdout);
        let line = stdout.lines().last().context("bench-one printed nothing")?;
        let row: serde_json::Value = serde_json::from_str(line)?;
        let number = |key: &str| row[key].as_f64().unwrap_or(f64::NAN);
        println!(
            "{name:<36} {:>7.2} {:>6.2} {:>6.2} {:>6.2} {:>6.2} {:>6.2} {:>6.2} {:>8.0} {:>8.3}% {:>9.2e}",
            number("total"),
            number("sun_search"),
            number("sun_depth"),
            number("view_samples"),
            number("ga"),
            number("refine"),
            number("final_render"),
            number("peak_mb"),
            number("worst_error_percent"),
            number("render_rmse")
        );
    }
    Ok(())
}

fn bench_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("target")
        .join("bench")
}

/// The case with its cloud in the middle of a grid twice as large on each axis, empty around
/// it, placed (by the scene's `origin`) where the cloud was: the same photo, the same camera.
fn write_padded(case: &cloudfit_estimate::SynthCase, dir: &Path) -> anyhow::Result<()> {
    let files = write_synth_case(case, dir, false)?;
    let grid = &case.scene.volume;
    let [nx, ny, nz] = grid.dims();
    let offset = [nx / 2, ny / 2, nz / 2];
    let data = grid.data();
    let padded = cloudfit_volume::DensityGrid::from_fn([2 * nx, 2 * ny, 2 * nz], |i, j, k| {
        let (i, j, k) = (
            i.wrapping_sub(offset[0]),
            j.wrapping_sub(offset[1]),
            k.wrapping_sub(offset[2]),
        );
        if i < nx && j < ny && k < nz {
            data[(i * ny + j) * nz + k]
        } else {
            0.0
        }
    })?;
    cloudfit_volume::write_volume(&dir.join("volume.npy"), &padded)?;
    let voxel = grid.voxel_size();
    let origin = grid.world_bounds().min
        - DVec3::new(
            offset[0] as f64 * voxel.x,
            offset[1] as f64 * voxel.y,
            offset[2] as f64 * voxel.z,
        );
    let text = std::fs::read_to_string(&files.scene)?;
    let mut scene: serde_json::Value = serde_json::from_str(&text)?;
    scene["volume"]["origin"] = serde_json::json!([origin.x, origin.y, origin.z]);
    cloudfit_scene::write_bytes(
        &files.scene,
        serde_json::to_string_pretty(&scene)?.as_bytes(),
    )?;
    Ok(())
}

/// One configuration of [`bench()`], in its own process: prints one JSON line with the
/// estimate's phase timings, the peak memory, the worst parameter error and the RMSE of its
/// render against the full-quality render of the truth (the photo before rounding).
fn bench_one(name: &str, quick: bool) -> anyhow::Result<()> {
    let work = bench_dir();
    let case = well_exposed_case(if quick { 2 } else { 11 }, !quick)?;
    let input = if name.contains("sun hidden") {
        "hidden"
    } else if name.contains("padded") {
        "padded"
    } else {
        "input"
    };
    let dir = work.join(input);
    let mut job = EstimateJob {
        scene: dir.join("scene.json"),
        photo: dir.join("photo.png"),
        mask: Some(dir.join("mask.png")),
        out_dir: work.join("output").join(name.replace([' ', ',', '.'], "-")),
        search: SearchConfig::default_with_seed(case.spec.seed),
        precompute: PrecomputeConfig::default(),
        max_size: DEFAULT_MAX_SIZE,
    };
    if name.starts_with("histograms") {
        job.search.comparison = Comparison::Histograms;
    }
    match name {
        "pixels, fit view step 0.125" => job.search.tuning.sun.fit_view_step = 0.125,
        "pixels, fit view step 0.5" => job.search.tuning.sun.fit_view_step = 0.5,
        "pixels, 30k fit pixels" => job.search.tuning.sun.final_pixels = 30_000,
        "histograms, final render marched again" => {
            job.precompute.final_render_from_samples = false;
        }
        "histograms, view step 0.25" => job.precompute.view.step = 0.25,
        "histograms, refine on 12k pixels" => job.search.tuning.refine_pixels = 12_000,
        "histograms, one refinement start" => job.search.tuning.refine_starts = 1,
        "histograms, refine tolerance 1e-7" => job.search.tuning.refine_tolerance = 1e-7,
        "histograms, air scan on every pixel" => {
            job.search.tuning.refine_air_scan_pixels = 0;
            job.search.air_search().scan_pixels = 0;
        }
        "histograms, refine air bracket not narrowed" => {
            job.search.tuning.refine_air_narrowing = false
        }
        "histograms, no early ray exit" => job.search.tuning.evaluator.early_exit = false,
        "histograms, GA on 12k pixels" => job.search.tuning.ga_pixels = 12_000,
        "histograms, GA scan on every pixel" => job.search.air_search().scan_pixels = 0,
        "histograms, GA on unmerged samples" => job.search.tuning.ga_sample_merge = 1,
        "histograms, GA terms summed" => job.search.tuning.ga_term_panels = false,
        "histograms, no extinction panels" => {
            job.search.tuning.evaluator.interpolate_extinction = false
        }
        "pixels, no early exit in the render" => job.precompute.render.exit_transmittance = 0.0,
        "histograms, --paper" => job.search = SearchConfig::paper(case.spec.seed),
        _ if name.ends_with("no empty-space skipping") => job.precompute.skip_empty = false,
        _ => {}
    }
    let report = run_estimate(&job, &mut |_| {})?;
    let worst = compare(&case.spec.truth, &report.params)
        .into_iter()
        .map(|row| row.3)
        .fold(0.0, f64::max);
    // The estimate's render against the truth's, both at full quality (render.exr is linear).
    let truth_render = read_exr_rgb(&job.out_dir.join("render.exr"))
        .ok()
        .zip(Some(&case.radiance))
        .map(|(estimate, truth)| {
            let n = estimate.len().min(truth.len()).max(1);
            let sum: f64 = estimate
                .iter()
                .zip(truth)
                .map(|(a, b)| (0..3).map(|c| f64::from(a[c] - b[c]).powi(2)).sum::<f64>())
                .sum();
            (sum / (3 * n) as f64).sqrt()
        })
        .unwrap_or(f64::NAN);
    let t = &report.timings;
    println!(
        "{}",
        serde_json::json!({
            "total": t.total,
            "sun_search": t.sun_search,
            "sun_depth": t.sun_depth,
            "view_samples": t.view_samples,
            "ga": t.ga,
            "refine": t.refine,
            "final_render": t.final_render,
            "peak_mb": peak_memory_mb(),
            "worst_error_percent": 100.0 * worst,
            "render_rmse": truth_render,
        })
    );
    Ok(())
}

/// This process's peak resident memory in MiB (Linux's `VmHWM`), NaN elsewhere.
fn peak_memory_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|status| {
            status
                .lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// The linear RGB pixels of an EXR written by cloudfit.
fn read_exr_rgb(path: &Path) -> anyhow::Result<Vec<[f32; 3]>> {
    let (_, _, pixels) = cloudfit_scene::read_exr(path)?;
    Ok(pixels)
}

/// The seed of case `seed`'s sensor noise (its own stream, apart from the case's draws).
fn noise_seed(seed: u64) -> u64 {
    0x0015_E5E0 ^ seed
}

/// Diagnostic of the noisy JPEG photo of case `seed` (`cargo xtask noise-probe --seed N [--at
/// EXTINCTION,ALBEDO,AMBIENT]`): how far its codes lie from the exact photo's (cloud and sky,
/// the cloud's interior and rim, and averaged over k x k blocks), with and without the sensor
/// noise, and the refinement's histogram distance at the truth (and at `at`) against the
/// exact, the noisy, the noisy JPEG and the noise-free JPEG photo under each
/// [`cloudfit_estimate::transport::PhotoBlur`].
fn noise_probe(seed: u64, at: Option<Vec<f64>>) -> anyhow::Result<()> {
    use cloudfit_estimate::Stage;
    use cloudfit_histogram::ChannelHistogram;
    use cloudfit_integrator::{Evaluator, EvaluatorConfig};
    let case = well_exposed_case(seed, false)?;
    let spec = &case.spec;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/noise-probe");
    let files = case.write_noisy_jpeg(&dir, false, noise_seed(seed))?;
    let photo = cloudfit_scene::load_photo(&files.photo)?;
    let noisy = case.noisy_codes(SynthCase::SENSOR_NOISE_CODES, noise_seed(seed));
    for (label, want_cloud) in [("cloud", true), ("sky", false)] {
        // Per channel: count, sum and sum of squares of (jpeg - exact), sums of squares of
        // (noisy - exact) and (jpeg - noisy).
        let mut sums = [[0.0f64; 5]; 3];
        for (((exact, jpeg), noisy), &cloud) in case
            .photo
            .iter()
            .zip(&photo.codes)
            .zip(&noisy)
            .zip(&case.mask)
        {
            if cloud != want_cloud {
                continue;
            }
            for (c, sum) in sums.iter_mut().enumerate() {
                let (exact, jpeg, noisy) =
                    (f64::from(exact[c]), f64::from(jpeg[c]), f64::from(noisy[c]));
                sum[0] += 1.0;
                sum[1] += jpeg - exact;
                sum[2] += (jpeg - exact).powi(2);
                sum[3] += (noisy - exact).powi(2);
                sum[4] += (jpeg - noisy).powi(2);
            }
        }
        for (c, [n, d, d2, noise2, jn2]) in sums.into_iter().enumerate() {
            println!(
                "{label:<6} channel {c}: n {n}, jpeg-exact mean {:+.3} rms {:.3}; noise rms {:.3}; jpeg-noisy rms {:.3}",
                d / n,
                (d2 / n).sqrt(),
                (noise2 / n).sqrt(),
                (jn2 / n).sqrt()
            );
        }
    }
    let (w, h) = (spec.width, spec.height);
    let clean_jpeg_path = dir.join("clean.jpg");
    cloudfit_scene::write_bytes(
        &clean_jpeg_path,
        &case.noisy_jpeg(0.0, SynthCase::JPEG_QUALITY, 0)?,
    )?;
    let clean_jpeg = cloudfit_scene::load_photo(&clean_jpeg_path)?;
    // Interior: every pixel within 2 (a 5 x 5 square) is cloud.
    let interior: Vec<bool> = (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            (-2..=2).all(|dy| {
                (-2..=2).all(|dx| {
                    let (xx, yy) = (x + dx, y + dy);
                    xx >= 0
                        && yy >= 0
                        && (xx as usize) < w
                        && (yy as usize) < h
                        && case.mask[yy as usize * w + xx as usize]
                })
            })
        })
        .collect();
    for (label, codes) in [("jpeg", &photo.codes), ("clean jpeg", &clean_jpeg.codes)] {
        for (region, keep) in [("interior", true), ("rim", false)] {
            let rms: Vec<f64> = (0..3)
                .map(|c| {
                    let (mut n, mut s2) = (0.0, 0.0);
                    for i in 0..w * h {
                        if case.mask[i] && interior[i] == keep {
                            let d = f64::from(codes[i][c]) - f64::from(case.photo[i][c]);
                            n += 1.0;
                            s2 += d * d;
                        }
                    }
                    (s2 / n).sqrt()
                })
                .collect();
            let count = (0..w * h)
                .filter(|&i| case.mask[i] && interior[i] == keep)
                .count();
            println!("{label:<10} {region:<8} ({count} pixels): rms error {rms:.3?}");
        }
    }
    for k in [1usize, 2, 3, 4, 8] {
        for (label, codes) in [("jpeg", &photo.codes), ("clean jpeg", &clean_jpeg.codes)] {
            let mut n = 0.0;
            let mut s2 = [0.0f64; 3];
            for by in 0..h / k {
                for bx in 0..w / k {
                    let idx: Vec<usize> = (0..k * k)
                        .map(|j| (by * k + j / k) * w + bx * k + j % k)
                        .collect();
                    if !idx.iter().any(|&i| case.mask[i]) {
                        continue;
                    }
                    n += 1.0;
                    for c in 0..3 {
                        let d: f64 = idx
                            .iter()
                            .map(|&i| f64::from(codes[i][c]) - f64::from(case.photo[i][c]))
                            .sum::<f64>()
                            / (k * k) as f64;
                        s2[c] += d * d;
                    }
                }
            }
            println!(
                "blocks {k}x{k} {label:<10} ({n} blocks meeting the mask): rms error {:.3?}",
                s2.map(|v| (v / n).sqrt())
            );
        }
    }
    let config = PrecomputeConfig::default();
    let sky = case.scene.sky.to_sky().context("sky")?;
    let stage = Stage::new(&case.scene, spec.width, spec.height, sky, &config)?;
    let sun = stage.sun_depth(spec.sun_direction, &config.sun)?;
    let samples = stage.view_samples(&sun, &config.view)?;
    let sky_image = stage.sky_image();
    let histograms = |codes: &[[u8; 3]]| -> anyhow::Result<[ChannelHistogram; 3]> {
        let channel = |c: usize| {
            ChannelHistogram::from_codes(
                codes
                    .iter()
                    .zip(&case.mask)
                    .filter(|(_, m)| **m)
                    .map(|(p, _)| p[c]),
                256,
            )
        };
        Ok([channel(0)?, channel(1)?, channel(2)?])
    };
    let sky_per: [Vec<f32>; 3] = [0, 1, 2].map(|c| {
        samples
            .cloud_pixels()
            .iter()
            .map(|&p| sky_image[p as usize][c])
            .collect()
    });
    let evaluator = Evaluator::new(&samples, EvaluatorConfig::default());
    let t = spec.truth;
    let mut points = vec![("truth", vec![t.extinction, t.albedo, t.ambient])];
    if let Some(p) = at {
        points.push(("at", p));
    }
    use cloudfit_estimate::transport::{FITTED_PHOTO_BLUR, PhotoBlur};
    for (target_label, codes) in [
        ("exact", &case.photo),
        ("noisy", &noisy),
        ("jpeg", &photo.codes),
        ("cjpeg", &clean_jpeg.codes),
    ] {
        let target = histograms(codes)?;
        for blur in [
            PhotoBlur::None,
            PhotoBlur::Fixed([SynthCase::SENSOR_NOISE_CODES; 3]),
            FITTED_PHOTO_BLUR,
        ] {
            let mut transport = cloudfit_estimate::transport::TransportObjective::new(
                &target,
                sky_per.clone(),
                stage.sun_color,
                stage.air_distance,
                2.0,
            );
            transport.blur = blur;
            for (label, p) in &points {
                let terms = evaluator.terms(p[0]);
                let (d, air) = transport.evaluate(&terms, p[1], p[2]);
                let sigma: Vec<f64> = (0..3)
                    .map(|c| transport.channel_blur(&terms, p[1], p[2], c, air[c]))
                    .collect();
                println!(
                    "target {target_label:<6} {blur:<28} {label:<6} {p:.4?}: distance {d:.4} air {air:.4?} sigma {sigma:.3?}",
                    blur = format!("{blur:?}")
                );
            }
        }
    }
    println!("truth air {:.4?}", t.air_extinction);
    Ok(())
}
