//! The full-quality renderer against the independent reference renderer (one ray a pixel):
//! relative RMS error and mean error over the cloud pixels, and the time of each, for several
//! scenes and settings.
//!
//! `cargo run --release -p cloudfit-integrator --example render_accuracy -- [SCENE ...]
//! [--spacing S] [--near R] [--step S] [--substeps N]`; scenes: `cumulus` (112 x 40 x 74 at
//! extinctions 0.2, 0.6 and 1.0, sun in front, at the side and behind), `strato`, `disney` (when
//! ../shared/data/volumes/wdas_cloud_sixteenth.vdb is there). Reference images are cached under
//! target/render-accuracy.

use std::path::{Path, PathBuf};
use std::time::Instant;

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Params, RenderConfig, Setup, render};
use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig};
use cloudfit_reference::{
    ReferenceCamera, ReferenceConfig, ReferenceParams, ReferenceScene, ReferenceSky,
};
use cloudfit_volume::{DensityGrid, Occupancy, procedural};
use glam::DVec3;

const SKY: [f64; 3] = [0.3, 0.5, 0.85];
const SUN_COLOR: [f64; 3] = [1.0, 0.95, 0.9];

fn framing(grid: &DensityGrid, width: usize, height: usize) -> ReferenceCamera {
    let bounds = grid.world_bounds();
    let centre = 0.5 * (bounds.min + bounds.max);
    let size = bounds.size();
    let half_tan = 20f64.to_radians().tan();
    let aspect = width as f64 / height as f64;
    let distance =
        (0.55 * size.y / half_tan).max(0.55 * size.x / (half_tan * aspect)) + 0.5 * size.z;
    ReferenceCamera {
        position: DVec3::new(centre.x, centre.y, bounds.min.z - distance + 0.5 * size.z),
        look_at: centre,
        up: DVec3::Y,
        fov_y_deg: 40.0,
        width,
        height,
    }
}

struct Case {
    name: String,
    grid: DensityGrid,
    camera: ReferenceCamera,
    sun: DVec3,
    extinction: f64,
}

fn reference_image(case: &Case, cache: &Path) -> Vec<[f64; 3]> {
    let file = cache.join(format!("{}.bin", case.name));
    if let Ok(bytes) = std::fs::read(&file)
        && bytes.len() == case.camera.width * case.camera.height * 24
    {
        {
            return bytes
                .chunks_exact(24)
                .map(|c| {
                    [0, 1, 2].map(|i| f64::from_le_bytes(c[8 * i..8 * i + 8].try_into().unwrap()))
                })
                .collect();
        }
    }
    let scene = ReferenceScene {
        grid: &case.grid,
        camera: case.camera.clone(),
        sun_direction: case.sun,
        sun_color: SUN_COLOR,
        sky: ReferenceSky::Constant(SKY),
        air_distance: 0.0,
    };
    let params = ReferenceParams {
        extinction: case.extinction,
        albedo: 0.6,
        ambient: 0.2,
        air_extinction: [0.0; 3],
    };
    let config = ReferenceConfig {
        subpixels: 1,
        ..ReferenceConfig::default()
    };
    let started = Instant::now();
    let image = cloudfit_reference::render(&scene, &params, &config).unwrap();
    eprintln!(
        "  reference {}: {:.1} s",
        case.name,
        started.elapsed().as_secs_f64()
    );
    let bytes: Vec<u8> = image
        .radiance
        .iter()
        .flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes()))
        .collect();
    std::fs::create_dir_all(cache).unwrap();
    std::fs::write(&file, bytes).unwrap();
    image.radiance
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let option = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map(|v| v.parse::<f64>().unwrap())
    };
    let defaults = SunDepthConfig::default();
    let sun_config = SunDepthConfig {
        lattice_spacing: option("--spacing").unwrap_or(defaults.lattice_spacing),
        near_field: option("--near").unwrap_or(defaults.near_field),
        substeps: option("--substeps").map_or(defaults.substeps, |v| v as usize),
    };
    let render_config = RenderConfig {
        step: option("--step").unwrap_or(RenderConfig::default().step),
        exit_transmittance: 0.0,
        ..RenderConfig::default()
    };
    let mut scenes: Vec<&str> = args
        .iter()
        .take_while(|a| !a.starts_with("--"))
        .map(String::as_str)
        .collect();
    if scenes.is_empty() {
        scenes = vec!["cumulus", "strato", "disney"];
    }
    let cache = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/render-accuracy");
    let mut cases = Vec::new();
    for scene in scenes {
        match scene {
            "cumulus" => {
                let grid = procedural::cumulus(&procedural::CumulusConfig {
                    dims: [112, 40, 74],
                    ..procedural::CumulusConfig::default()
                });
                for (sun_name, sun) in [
                    ("front", DVec3::new(0.4, 0.8, -0.45)),
                    ("side", DVec3::new(0.9, 0.4, 0.1)),
                    ("behind", DVec3::new(-0.2, 0.5, 0.85)),
                ] {
                    for extinction in [0.2, 0.6, 1.0] {
                        cases.push(Case {
                            name: format!("cumulus-{sun_name}-{extinction}"),
                            grid: grid.clone(),
                            camera: framing(&grid, 128, 96),
                            sun: sun.normalize(),
                            extinction,
                        });
                    }
                }
            }
            "strato" => {
                let grid = procedural::stratocumulus(&procedural::StratocumulusConfig::default());
                for (sun_name, sun) in [
                    ("front", DVec3::new(0.4, 0.8, -0.45)),
                    ("side", DVec3::new(0.9, 0.4, 0.1)),
                ] {
                    cases.push(Case {
                        name: format!("strato-{sun_name}-0.6"),
                        grid: grid.clone(),
                        camera: framing(&grid, 128, 96),
                        sun: sun.normalize(),
                        extinction: 0.6,
                    });
                }
            }
            "disney" => {
                let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                    .join("../../../shared/data/volumes/wdas_cloud_sixteenth.vdb");
                let Ok(grid) = cloudfit_volume::read_volume(&path, None) else {
                    eprintln!("no Disney cloud at {}: skipped", path.display());
                    continue;
                };
                for (sun_name, sun) in [
                    ("front", DVec3::new(0.4, 0.8, -0.45)),
                    ("side", DVec3::new(0.9, 0.4, 0.1)),
                ] {
                    cases.push(Case {
                        name: format!("disney-{sun_name}-0.6"),
                        grid: grid.clone(),
                        camera: framing(&grid, 128, 96),
                        sun: sun.normalize(),
                        extinction: 0.6,
                    });
                }
            }
            other => panic!("unknown scene {other}"),
        }
    }
    println!(
        "spacing {} substeps {} near {} step {}",
        sun_config.lattice_spacing, sun_config.substeps, sun_config.near_field, render_config.step
    );
    for case in &cases {
        let reference = reference_image(case, &cache);
        let occupancy = Occupancy::new(&case.grid, 8);
        let medium = Medium::new(&case.grid, Some(&occupancy));
        let started = Instant::now();
        let sun_depth = SunDepth::new(&medium, case.sun, &sun_config).unwrap();
        let lattice_s = started.elapsed().as_secs_f64();
        let c = &case.camera;
        let camera =
            Camera::new(c.position, c.look_at, c.up, c.fov_y_deg, c.width, c.height).unwrap();
        let sky = Sky::Constant(SKY);
        let setup = Setup {
            medium: &medium,
            sun_depth: &sun_depth,
            camera: &camera,
            sun_color: SUN_COLOR,
            sky: &sky,
            air_distance: 0.0,
        };
        let params = Params {
            extinction: case.extinction,
            albedo: 0.6,
            ambient: 0.2,
            air_extinction: [0.0; 3],
        };
        let started = Instant::now();
        let image = render(&setup, &params, &render_config).unwrap();
        let render_s = started.elapsed().as_secs_f64();
        let (mut e2, mut n2, mut bias, mut norm, mut pixels) = (0.0, 0.0, 0.0, 0.0, 0);
        for (i, (a, b)) in image.pixels.iter().zip(&reference).enumerate() {
            let cloud = image.cloud[i] || (0..3).any(|k| (b[k] - SKY[k]).abs() > 1e-12);
            if !cloud {
                continue;
            }
            pixels += 1;
            for k in 0..3 {
                let d = f64::from(a[k]) - b[k];
                e2 += d * d;
                n2 += b[k] * b[k];
                bias += d;
                norm += b[k];
            }
        }
        println!(
            "{:<24} {pixels:>6} px  rel rms {:.2e}  mean {:+.1e}  lattice {:.3} s ({} MB)  render {:.3} s",
            case.name,
            (e2 / n2).sqrt(),
            bias / norm,
            lattice_s,
            sun_depth.memory_bytes() >> 20,
            render_s
        );
    }
}
