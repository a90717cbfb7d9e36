//! Times a reference render of the validation-sized procedural cumulus (112 x 40 x 74 voxels,
//! 256 x 192 pixels, framed as cloudfit's synthetic cases frame it; with `paper`, the paper-scale
//! 280 x 100 x 186 at 640 x 480) and prints its figures.
//!
//! `cargo run --release -p cloudfit-reference --example reference_cumulus [-- SUBPIXELS [ORDER
//! [PIECE_VOXELS [paper]]]]`

use std::time::Instant;

use cloudfit_reference::{
    ReferenceCamera, ReferenceConfig, ReferenceParams, ReferenceScene, ReferenceSky, render,
};
use cloudfit_volume::procedural::{CumulusConfig, cumulus};
use glam::DVec3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let defaults = ReferenceConfig::default();
    let config = ReferenceConfig {
        subpixels: args.first().map_or(Ok(defaults.subpixels), |a| a.parse())?,
        gauss_order: args
            .get(1)
            .map_or(Ok(defaults.gauss_order), |a| a.parse())?,
        max_piece_voxels: args
            .get(2)
            .map_or(Ok(defaults.max_piece_voxels), |a| a.parse())?,
    };
    let paper = args.get(3).is_some_and(|a| a == "paper");
    let (dims, width, height) = if paper {
        ([280, 100, 186], 640, 480)
    } else {
        ([112, 40, 74], 256, 192)
    };
    let grid = cumulus(&CumulusConfig {
        dims,
        seed: 1,
        ..CumulusConfig::default()
    });
    let framing = cloudfit_estimate::framing_camera(&grid, width, height);
    let scene = ReferenceScene {
        grid: &grid,
        camera: ReferenceCamera {
            position: framing.position,
            look_at: framing.look_at,
            up: framing.up,
            fov_y_deg: framing.fov_y_deg,
            width,
            height,
        },
        sun_direction: DVec3::new(0.4, 0.8, -0.45),
        sun_color: [1.0, 0.95, 0.9],
        sky: ReferenceSky::Constant([0.3, 0.5, 0.85]),
        air_distance: 1.0,
    };
    let params = ReferenceParams {
        extinction: 0.5,
        albedo: 0.6,
        ambient: 0.2,
        air_extinction: [0.4, 0.7, 1.1],
    };
    let started = Instant::now();
    let image = render(&scene, &params, &config)?;
    let seconds = started.elapsed().as_secs_f64();
    let cloud = image.cloud_mask().iter().filter(|&&c| c).count();
    let mean: f64 = image
        .radiance
        .iter()
        .map(|p| p[0] + p[1] + p[2])
        .sum::<f64>()
        / (3 * image.radiance.len()) as f64;
    println!(
        "{dims:?}, {width}x{height}, {}x{} sub-pixels, order {}, pieces of {} voxels, {} threads: \
         {seconds:.2} s, {cloud} cloud pixels, mean radiance {mean:.9}",
        config.subpixels,
        config.subpixels,
        config.gauss_order,
        config.max_piece_voxels,
        rayon::current_num_threads()
    );
    Ok(())
}
