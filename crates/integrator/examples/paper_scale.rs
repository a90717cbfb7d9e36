//! The full-quality renderer on a frame-filling paper-scale cumulus (280 x 100 x 186 voxels,
//! 640 x 480 pixels): the lattice's and the render's times, and the render's error against the
//! reference renderer on a regular subset of the cloud pixels.
//!
//! `cargo run --release -p cloudfit-integrator --example paper_scale -- [--spacing S] [--near R]
//! [--step S] [--every N] [--distance D] [--no-exit]`

use std::time::Instant;

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Params, RenderConfig, Setup, render};
use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig};
use cloudfit_reference::{
    ReferenceCamera, ReferenceConfig, ReferenceParams, ReferenceRenderer, ReferenceScene,
    ReferenceSky,
};
use cloudfit_volume::{Occupancy, procedural};
use glam::DVec3;
use rayon::prelude::*;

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
        exit_transmittance: if args.iter().any(|a| a == "--no-exit") {
            0.0
        } else {
            RenderConfig::default().exit_transmittance
        },
        adaptive_nodes: !args.iter().any(|a| a == "--uniform"),
    };
    let every = option("--every").unwrap_or(0.0) as usize;
    let distance = option("--distance").unwrap_or(150.0);
    let t = Instant::now();
    let grid = procedural::cumulus(&procedural::CumulusConfig::default());
    let occupancy = Occupancy::new(&grid, 8);
    let medium = Medium::new(&grid, Some(&occupancy));
    println!("grid and occupancy {:.2} s", t.elapsed().as_secs_f64());
    let bounds = grid.world_bounds();
    let centre = 0.5 * (bounds.min + bounds.max);
    let position = DVec3::new(centre.x, centre.y + 10.0, bounds.min.z - distance);
    let (width, height) = (640, 480);
    let camera = Camera::new(position, centre, DVec3::Y, 40.0, width, height).unwrap();
    let sun = DVec3::new(0.45, 0.8, -0.4).normalize();
    let (t, cpu) = (Instant::now(), cpu_seconds());
    let sun_depth = SunDepth::new(&medium, sun, &sun_config).unwrap();
    let lattice_s = t.elapsed().as_secs_f64();
    let lattice_cpu = cpu_seconds() - cpu;
    let sky = Sky::Constant([0.3, 0.5, 0.85]);
    let setup = Setup {
        medium: &medium,
        sun_depth: &sun_depth,
        camera: &camera,
        sun_color: [1.0, 0.97, 0.92],
        sky: &sky,
        air_distance: 0.0,
    };
    let params = Params {
        extinction: 0.42,
        albedo: 0.61,
        ambient: 0.18,
        air_extinction: [0.0; 3],
    };
    let mut best = f64::INFINITY;
    let mut image = None;
    let cpu = cpu_seconds();
    for _ in 0..3 {
        let t = Instant::now();
        image = Some(render(&setup, &params, &render_config).unwrap());
        best = best.min(t.elapsed().as_secs_f64());
    }
    let render_cpu = (cpu_seconds() - cpu) / 3.0;
    let image = image.unwrap();
    let cloud = image.cloud.iter().filter(|&&c| c).count();
    println!(
        "spacing {} near {} step {}: lattice {lattice_s:.2} s, {lattice_cpu:.2} s CPU ({} MB, {} nodes), render best of 3 {best:.3} s, {render_cpu:.2} s CPU, {cloud} cloud pixels, {:.2} us CPU a cloud pixel",
        sun_config.lattice_spacing,
        sun_config.near_field,
        render_config.step,
        sun_depth.memory_bytes() >> 20,
        sun_depth.node_count(),
        1e6 * render_cpu / cloud as f64
    );
    {
        // Nodes per cloud pixel before the early exit, and the cost of one sun-depth lookup.
        let limit = -render_config.exit_transmittance.max(1e-300).ln() / params.extinction;
        let max_piece = cloudfit_lightpath::ViewConfig {
            step: render_config.step,
        }
        .max_piece(1.0);
        let mut points = Vec::new();
        let (mut nodes, mut pieces, mut pixels) = (0usize, 0usize, 0usize);
        for p in (0..width * height).step_by(97) {
            if !image.cloud[p] {
                continue;
            }
            pixels += 1;
            let direction = camera.ray_direction(p % width, p / width);
            let mut depth = 0.0;
            medium.march_cells(
                position,
                direction,
                0.0,
                f64::INFINITY,
                max_piece,
                |piece| {
                    if depth > limit {
                        return false;
                    }
                    pieces += 1;
                    for (u, m, _) in piece.gauss_nodes() {
                        if m > 0.0 {
                            nodes += 1;
                            points.push(position + direction * (piece.t_start + u));
                        }
                    }
                    depth += piece.mass();
                    true
                },
            );
        }
        let cpu = cpu_seconds();
        let mut sum = 0.0;
        for _ in 0..5 {
            for &q in &points {
                sum += sun_depth.at_refined(&grid, q);
            }
        }
        let per_lookup = (cpu_seconds() - cpu) / (5 * points.len()) as f64;
        println!(
            "{:.0} pieces and {:.0} nodes a cloud pixel; one lookup {:.1} ns CPU ( {sum:.3e})",
            pieces as f64 / pixels as f64,
            nodes as f64 / pixels as f64,
            per_lookup * 1e9
        );
    }
    if every == 0 {
        return;
    }
    let scene = ReferenceScene {
        grid: &grid,
        camera: ReferenceCamera {
            position,
            look_at: centre,
            up: DVec3::Y,
            fov_y_deg: 40.0,
            width,
            height,
        },
        sun_direction: sun,
        sun_color: [1.0, 0.97, 0.92],
        sky: ReferenceSky::Constant([0.3, 0.5, 0.85]),
        air_distance: 0.0,
    };
    let reference = ReferenceRenderer::new(
        &scene,
        &ReferenceParams {
            extinction: params.extinction,
            albedo: params.albedo,
            ambient: params.ambient,
            air_extinction: [0.0; 3],
        },
        &ReferenceConfig {
            subpixels: 1,
            ..ReferenceConfig::default()
        },
    )
    .unwrap();
    let chosen: Vec<usize> = (0..width * height)
        .filter(|&p| image.cloud[p] && (p % width) % every == 0 && (p / width) % every == 0)
        .collect();
    let t = Instant::now();
    let sky = [0.3, 0.5, 0.85];
    let reference_params = scene_params(&params);
    let sums: Vec<(f64, f64, f64)> = chosen
        .par_iter()
        .map(|&p| {
            let direction = camera.ray_direction(p % width, p / width);
            let ray = reference.trace(position, direction);
            let mut out = (0.0, 0.0, 0.0);
            for (c, &sky) in sky.iter().enumerate() {
                let expected = ray.radiance(&reference_params, c, setup.sun_color[c], sky, 0.0);
                let d = f64::from(image.pixels[p][c]) - expected;
                out.0 += d * d;
                out.1 += expected * expected;
                out.2 += d;
            }
            out
        })
        .collect();
    let (e2, n2, bias) = sums
        .iter()
        .fold((0.0, 0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2));
    println!(
        "reference on {} pixels ({:.1} s): rel rms {:.2e}, mean {:+.1e}",
        chosen.len(),
        t.elapsed().as_secs_f64(),
        (e2 / n2).sqrt(),
        bias / n2.sqrt() / (chosen.len() as f64 * 3.0).sqrt()
    );
}

/// User plus system CPU seconds of this process so far (Linux), for timings on a shared machine.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .map_or("", |(_, rest)| rest)
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

fn scene_params(params: &Params) -> ReferenceParams {
    ReferenceParams {
        extinction: params.extinction,
        albedo: params.albedo,
        ambient: params.ambient,
        air_extinction: [0.0; 3],
    }
}
