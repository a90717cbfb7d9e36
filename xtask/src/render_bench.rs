//! `cargo xtask render-bench`: the wall time of `cloudfit render` on the scenes a user has, and
//! the error of its image against the independent reference renderer.
//!
//! Cases: the paper's grid (a procedural cumulus of 280 x 100 x 186 voxels) framed small and
//! framed to fill the frame at 640 x 480; the same camera turned away from the cloud (a frame of
//! empty sky); and the Disney cloud over about a third of a 12-megapixel frame (when
//! `../shared/data/volumes/wdas_cloud_sixteenth.vdb` is there). Each given `cloudfit` binary renders
//! each case, the binaries taking turns, and the best wall time of the repeats is printed with
//! its cost per cloud pixel. The error is the relative RMS over the cloud pixels against
//! `cloudfit-reference` at one ray a pixel (so that only the integrators differ), at the case's
//! size, or at 400 x 300 through the same camera for the 12-megapixel case. Reference images are
//! cached under `target/render-bench`, keyed by the case's full description.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, bail, ensure};
use cloudfit_reference::{
    ReferenceCamera, ReferenceConfig, ReferenceParams, ReferenceScene, ReferenceSky,
};
use cloudfit_volume::{DensityGrid, procedural};
use glam::DVec3;

const SKY: [f64; 3] = [0.3, 0.5, 0.85];
const SUN_COLOR: [f64; 3] = [1.0, 0.95, 0.9];
const SUN: [f64; 3] = [0.4, 0.8, -0.45];
const PARAMS: ReferenceParams = ReferenceParams {
    extinction: 0.42,
    albedo: 0.6,
    ambient: 0.2,
    air_extinction: [0.1, 0.15, 0.25],
};
const AIR_DISTANCE: f64 = 1.0;

/// What `cargo xtask render-bench` was asked for.
pub struct Options {
    /// The `cloudfit` binaries to time, in turn (default: this workspace's release build).
    pub binaries: Vec<PathBuf>,
    /// Only the cases whose name contains this.
    pub only: Option<String>,
    /// Timed renders of each case by each binary (the 12-megapixel case: one).
    pub repeats: usize,
}

/// One benchmark scene: a volume file, a camera and, for accuracy, a smaller camera through the
/// same frame when the timed one is too large for the reference.
struct Case {
    name: &'static str,
    volume: PathBuf,
    grid: DensityGrid,
    camera: ReferenceCamera,
    accuracy_size: (usize, usize),
}

/// Runs the benchmark and prints its table.
pub fn run(options: &Options) -> anyhow::Result<()> {
    let work = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/render-bench");
    std::fs::create_dir_all(&work)?;
    let cases = cases(&work)?;
    for (i, binary) in options.binaries.iter().enumerate() {
        println!("binary {}: {}", i + 1, binary.display());
    }
    println!(
        "{:<14} {:>10} {:>9} {:>6} {:>8} {:>12} {:>10}",
        "case", "pixels", "cloud px", "binary", "best s", "us/cloud px", "rel RMSE"
    );
    for case in cases
        .iter()
        .filter(|c| options.only.as_deref().is_none_or(|t| c.name.contains(t)))
    {
        let dir = work.join(case.name);
        write_scene(case, &dir, case.camera.width, case.camera.height, "scene")?;
        let (w, h) = case.accuracy_size;
        write_scene(case, &dir, w, h, "accuracy")?;
        let reference = reference_image(case, &dir, w, h)?;
        let repeats = if case.name.contains("12mp") {
            1
        } else {
            options.repeats
        };
        let best = time_binaries(&options.binaries, &dir, repeats)?;
        let cloud_pixels = if (w, h) == (case.camera.width, case.camera.height) {
            reference.iter().filter(|p| p.1).count()
        } else {
            count_cloud_pixels(&dir)?
        };
        for (i, (binary, seconds)) in options.binaries.iter().zip(&best).enumerate() {
            let error = accuracy(binary, &dir, &reference)?;
            println!(
                "{:<14} {:>10} {:>9} {:>6} {:>8.3} {:>12.2} {:>10.2e}",
                case.name,
                case.camera.width * case.camera.height,
                cloud_pixels,
                i + 1,
                seconds,
                1e6 * seconds / cloud_pixels.max(1) as f64,
                error
            );
        }
    }
    Ok(())
}

/// The benchmark's cases, their volumes written under `work`.
fn cases(work: &Path) -> anyhow::Result<Vec<Case>> {
    let paper = procedural::cumulus(&procedural::CumulusConfig::default());
    let volume = work.join("paper-cumulus.npy");
    if !volume.exists() {
        cloudfit_volume::write_volume(&volume, &paper)?;
    }
    let close = framing(&paper, 640, 480, 0.5);
    let mut away = close.clone();
    away.look_at = 2.0 * away.position - close.look_at;
    let mut cases = vec![
        Case {
            name: "paper-small",
            volume: volume.clone(),
            grid: paper.clone(),
            camera: framing(&paper, 640, 480, 1.6),
            accuracy_size: (640, 480),
        },
        Case {
            name: "paper-fill",
            volume: volume.clone(),
            grid: paper.clone(),
            camera: close,
            accuracy_size: (640, 480),
        },
        Case {
            name: "empty-sky",
            volume,
            grid: paper,
            camera: away,
            accuracy_size: (640, 480),
        },
    ];
    let disney = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/volumes/wdas_cloud_sixteenth.vdb");
    if disney.exists() {
        let grid = cloudfit_volume::read_volume(&disney, None)?;
        cases.push(Case {
            name: "disney-12mp",
            camera: framing(&grid, 4000, 3000, 1.05),
            volume: disney.canonicalize()?,
            grid,
            accuracy_size: (400, 300),
        });
    } else {
        eprintln!(
            "render-bench: {} is absent, so the 12-megapixel case is left out",
            disney.display()
        );
    }
    Ok(cases)
}

/// A camera in front of the grid (looking along +z, fov 40 degrees) at which the grid's box spans
/// `span` of the frame's height or width, whichever is tighter (below 1: the box overfills it).
fn framing(grid: &DensityGrid, width: usize, height: usize, span: f64) -> ReferenceCamera {
    let bounds = grid.world_bounds();
    let centre = 0.5 * (bounds.min + bounds.max);
    let size = bounds.size();
    let half_tan = 20f64.to_radians().tan();
    let aspect = width as f64 / height as f64;
    let distance = span * (0.5 * size.y / half_tan).max(0.5 * size.x / (half_tan * aspect));
    ReferenceCamera {
        position: DVec3::new(centre.x, centre.y, bounds.min.z - distance),
        look_at: centre,
        up: DVec3::Y,
        fov_y_deg: 40.0,
        width,
        height,
    }
}

/// Writes `name.json` (the scene at `width x height`) and `params.json` into `dir`.
fn write_scene(
    case: &Case,
    dir: &Path,
    width: usize,
    height: usize,
    name: &str,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    let c = &case.camera;
    let scene = serde_json::json!({
        "volume": { "path": case.volume, "density_scale": 1.0 },
        "camera": {
            "position": c.position.to_array(),
            "look_at": c.look_at.to_array(),
            "up": c.up.to_array(),
            "fov_y_deg": c.fov_y_deg,
            "width": width,
            "height": height,
        },
        "sun": { "direction": DVec3::from(SUN).normalize().to_array(), "color": SUN_COLOR },
        "sky": { "color": SKY },
        "atmosphere": { "distance": AIR_DISTANCE },
    });
    std::fs::write(
        dir.join(format!("{name}.json")),
        serde_json::to_string_pretty(&scene)?,
    )?;
    let params = serde_json::json!({
        "extinction": PARAMS.extinction,
        "albedo": PARAMS.albedo,
        "ambient": PARAMS.ambient,
        "air_extinction": PARAMS.air_extinction,
    });
    std::fs::write(
        dir.join("params.json"),
        serde_json::to_string_pretty(&params)?,
    )?;
    Ok(())
}

/// The reference image at `width x height` through the case's camera, one ray a pixel: each
/// pixel's radiance and whether its ray meets the cloud. Cached in `dir`, keyed by a hash of
/// the case's description.
fn reference_image(
    case: &Case,
    dir: &Path,
    width: usize,
    height: usize,
) -> anyhow::Result<Vec<([f64; 3], bool)>> {
    // Keyed by the scene and parameters the reference is rendered from, so that a changed case
    // is rendered again.
    let description = std::fs::read(dir.join("accuracy.json"))?;
    let key = description
        .iter()
        .chain(format!("{PARAMS:?}").as_bytes())
        .fold(0xcbf2_9ce4_8422_2325u64, |hash, &byte| {
            (hash ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3)
        });
    let file = dir.join(format!("reference-{key:016x}.bin"));
    if let Ok(bytes) = std::fs::read(&file)
        && bytes.len() == width * height * 25
    {
        return Ok(bytes
            .chunks_exact(25)
            .map(|c| {
                let value = |i: usize| f64::from_le_bytes(c[8 * i..8 * i + 8].try_into().unwrap());
                ([value(0), value(1), value(2)], c[24] == 1)
            })
            .collect());
    }
    let started = Instant::now();
    let image = render_reference(case, width, height)?;
    eprintln!(
        "render-bench: reference {} at {width} x {height}: {:.1} s",
        case.name,
        started.elapsed().as_secs_f64()
    );
    let pixels: Vec<_> = image
        .radiance
        .iter()
        .zip(&image.coverage)
        .map(|(p, &c)| (*p, c > 0.0))
        .collect();
    let bytes: Vec<u8> = pixels
        .iter()
        .flat_map(|(p, cloud)| {
            p.iter()
                .flat_map(|v| v.to_le_bytes())
                .chain([u8::from(*cloud)])
        })
        .collect();
    std::fs::write(&file, bytes)?;
    Ok(pixels)
}

fn render_reference(
    case: &Case,
    width: usize,
    height: usize,
) -> anyhow::Result<cloudfit_reference::ReferenceImage> {
    let scene = ReferenceScene {
        grid: &case.grid,
        camera: ReferenceCamera {
            width,
            height,
            ..case.camera.clone()
        },
        sun_direction: DVec3::from(SUN).normalize(),
        sun_color: SUN_COLOR,
        sky: ReferenceSky::Constant(SKY),
        air_distance: AIR_DISTANCE,
    };
    let config = ReferenceConfig {
        subpixels: 1,
        ..ReferenceConfig::default()
    };
    Ok(cloudfit_reference::render(&scene, &PARAMS, &config)?)
}

/// The pixels of the timed render that are not the plain sky (where the air leaves the sky as
/// it is), for the 12-megapixel case whose reference is made at a smaller size.
fn count_cloud_pixels(dir: &Path) -> anyhow::Result<usize> {
    let (_, _, pixels) = cloudfit_scene::read_exr(&dir.join("timed.exr"))?;
    Ok(pixels
        .iter()
        .filter(|p| (0..3).any(|k| (f64::from(p[k]) - SKY[k]).abs() > 1e-6 * SKY[k]))
        .count())
}

/// The best wall time of `repeats` renders of `dir/scene.json` by each binary, the binaries
/// taking turns.
fn time_binaries(binaries: &[PathBuf], dir: &Path, repeats: usize) -> anyhow::Result<Vec<f64>> {
    let mut best = vec![f64::INFINITY; binaries.len()];
    for _ in 0..repeats {
        for (binary, best) in binaries.iter().zip(&mut best) {
            let started = Instant::now();
            render_with(binary, dir, "scene", &dir.join("timed.exr"))?;
            *best = best.min(started.elapsed().as_secs_f64());
        }
    }
    Ok(best)
}

fn render_with(binary: &Path, dir: &Path, scene: &str, out: &Path) -> anyhow::Result<()> {
    let output = Command::new(binary)
        .arg("render")
        .arg("--scene")
        .arg(dir.join(format!("{scene}.json")))
        .arg("--params")
        .arg(dir.join("params.json"))
        .arg("--out")
        .arg(out)
        .output()
        .with_context(|| format!("running {}", binary.display()))?;
    if !output.status.success() {
        bail!(
            "{} render failed: {}",
            binary.display(),
            String::from_utf8_lossy(&output.stderr)
        );
    }
    Ok(())
}

/// Relative RMS over the reference's cloud pixels of the binary's render of `accuracy.json`.
fn accuracy(binary: &Path, dir: &Path, reference: &[([f64; 3], bool)]) -> anyhow::Result<f64> {
    let out = dir.join("accuracy.exr");
    render_with(binary, dir, "accuracy", &out)?;
    let (_, _, pixels) = cloudfit_scene::read_exr(&out)?;
    ensure!(
        pixels.len() == reference.len(),
        "{}: {} pixels, the reference has {}",
        out.display(),
        pixels.len(),
        reference.len()
    );
    let (mut error, mut norm) = (0.0, 0.0);
    for (rendered, (truth, cloud)) in pixels.iter().zip(reference) {
        if !cloud {
            continue;
        }
        for k in 0..3 {
            error += (f64::from(rendered[k]) - truth[k]).powi(2);
            norm += truth[k] * truth[k];
        }
    }
    Ok(if norm > 0.0 {
        (error / norm).sqrt()
    } else {
        0.0
    })
}
