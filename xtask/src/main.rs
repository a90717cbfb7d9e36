//! Repository automation: `cargo xtask <task>`.
//!
//! - `synth --seed N --out DIR`: write a complete synthetic case (volume, scene, truth, photo,
//!   mask).
//! - `validate [--quick]`: estimate seeded synthetic cases back, print a table of truth, estimate
//!   and relative error, and fail when any parameter is off by more than 2 %.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use cloudfit_estimate::{
    DEFAULT_MAX_SIZE, EstimateJob, PrecomputeConfig, SearchConfig, SynthSpec, compare,
    run_estimate, synth_case, write_synth_case,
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
            let files = write_synth_case(&case, &out, flag("--sky-from-photo"))?;
            println!(
                "wrote {} (truth in {})",
                out.display(),
                files.truth.display()
            );
            Ok(())
        }
        Some("validate") => validate(flag("--quick")),
        Some("bench") => bench(flag("--quick")),
        Some("probe") => {
            let seed: u64 = value("--seed").unwrap_or_else(|| "1".into()).parse()?;
            probe(&case_spec(seed, flag("--paper-scale")), flag("--emd"))
        }
        _ => {
            eprintln!(
                "usage: cargo xtask synth --seed N --out DIR [--sky-from-photo] [--paper-scale] [--dims NX,NY,NZ] [--size W,H]"
            );
            eprintln!("       cargo xtask probe --seed N [--paper-scale] [--emd]");
            eprintln!("       cargo xtask validate [--quick]");
            eprintln!("       cargo xtask bench [--quick]");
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

/// Runs the paper-scale case (or, with `quick`, a small one) under several configurations and
/// prints a table of wall time per phase against the worst parameter error.
fn bench(quick: bool) -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let work = root.join("target").join("bench");
    let case = well_exposed_case(if quick { 2 } else { 11 }, !quick)?;
    let files = write_synth_case(&case, &work.join("input"), false)?;
    let base = EstimateJob {
        scene: files.scene,
        photo: files.photo,
        mask: Some(files.mask),
        out_dir: work.join("output"),
        search: SearchConfig::default_with_seed(case.spec.seed),
        precompute: PrecomputeConfig::default(),
        max_size: DEFAULT_MAX_SIZE,
    };
    type Tweak = fn(&mut EstimateJob);
    let configs: [(&str, Tweak); 6] = [
        ("default", |_| {}),
        ("view step 0.25 voxel", |j| j.precompute.view.step = 0.25),
        ("refine on 12k pixels", |j| j.search.refine_pixels = 12_000),
        ("one refinement start", |j| j.search.refine_starts = 1),
        ("no empty-space skipping", |j| {
            j.precompute.skip_empty = false
        }),
        ("no early ray exit", |j| {
            j.search.evaluator.early_exit = false
        }),
    ];
    println!(
        "{:<26} {:>8} {:>8} {:>8} {:>8} {:>8} {:>10}",
        "configuration", "total s", "sun s", "view s", "ga s", "refine s", "worst err"
    );
    for (name, tweak) in configs {
        let mut job = base.clone();
        tweak(&mut job);
        let report = run_estimate(&job, &mut |_| {})?;
        let worst = compare(&case.spec.truth, &report.params)
            .into_iter()
            .map(|row| row.3)
            .fold(0.0, f64::max);
        let t = &report.timings;
        println!(
            "{name:<26} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>9.3}%",
            t.total,
            t.sun_depth,
            t.view_samples,
            t.ga,
            t.refine,
            100.0 * worst
        );
    }
    Ok(())
}

fn validate(quick: bool) -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let work = root.join("target").join("validate");
    let mut cases: Vec<(String, u64, bool)> = (1..=10)
        .map(|seed| (format!("seed {seed}"), seed, false))
        .collect();
    cases.push(("paper scale".into(), 11, true));
    if quick {
        cases = vec![cases[0].clone(), cases[1].clone()];
    }
    println!(
        "{:<12} {:<9} {:<18} {:>9} {:>9} {:>8} {:>7}",
        "case", "mode", "parameter", "truth", "estimate", "error", "time"
    );
    let mut worst: f64 = 0.0;
    let mut failures = Vec::new();
    for (name, seed, paper_scale) in &cases {
        let case = well_exposed_case(*seed, *paper_scale)?;
        let spec = &case.spec;
        for as_user in [false, true] {
            let mode = if as_user { "auto" } else { "mask" };
            let dir = work.join(format!("{}-{mode}", name.replace(' ', "-")));
            let files = write_synth_case(&case, &dir.join("input"), as_user)?;
            let job = EstimateJob {
                scene: files.scene,
                photo: files.photo,
                mask: (!as_user).then_some(files.mask),
                out_dir: dir.join("output"),
                search: SearchConfig::default_with_seed(spec.seed),
                precompute: PrecomputeConfig::default(),
                max_size: DEFAULT_MAX_SIZE,
            };
            let t = Instant::now();
            let report =
                run_estimate(&job, &mut |_| {}).with_context(|| format!("case {name} ({mode})"))?;
            let seconds = t.elapsed().as_secs_f64();
            for (param, truth, estimate, error) in compare(&spec.truth, &report.params) {
                println!(
                    "{name:<12} {mode:<9} {param:<18} {truth:>9.4} {estimate:>9.4} {:>7.3}% {seconds:>6.1}s",
                    100.0 * error
                );
                worst = worst.max(error);
                if error > 0.02 {
                    failures.push(format!("{name} ({mode}) {param}: {:.3}%", 100.0 * error));
                }
            }
            let t = &report.timings;
            println!(
                "{name:<12} {mode:<9} similarity {:.5}; sun depth {:.2}s, view samples {:.2}s, ga {:.2}s, refine {:.2}s, final render {:.2}s",
                report.similarity, t.sun_depth, t.view_samples, t.ga, t.refine, t.final_render
            );
        }
    }
    println!("worst relative error {:.3}%", 100.0 * worst);
    if !failures.is_empty() {
        bail!(
            "{} parameters over 2 %:\n{}",
            failures.len(),
            failures.join("\n")
        );
    }
    Ok(())
}
