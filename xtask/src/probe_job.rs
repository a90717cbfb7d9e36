//! `cargo xtask probe-job`: the refinement's distance along the line from one parameter set to
//! another, for a job as `cloudfit estimate` would run it (what the histogram search sees).

use std::path::PathBuf;

use anyhow::Context;
use cloudfit_estimate::{
    Comparison, DEFAULT_MAX_SIZE, EstimateInputs, EstimateJob, EstimateSetup, PrecomputeConfig,
    SearchConfig,
};

/// Prints the distance at `steps + 1` points from `from` to `to` (extinction, albedo, ambient).
pub fn probe_job(
    scene: PathBuf,
    photo: PathBuf,
    mask: Option<PathBuf>,
    from: [f64; 3],
    to: [f64; 3],
    steps: usize,
) -> anyhow::Result<()> {
    let job = EstimateJob {
        scene,
        photo,
        mask,
        out_dir: std::env::temp_dir().join("cloudfit-probe-job"),
        search: SearchConfig {
            comparison: Comparison::Histograms,
            ..SearchConfig::default_with_seed(1)
        },
        precompute: PrecomputeConfig::default(),
        max_size: DEFAULT_MAX_SIZE,
    };
    let inputs = EstimateInputs::load(&job).context("inputs")?;
    let setup = EstimateSetup::new(&job, &inputs, &mut |_| {})?;
    println!("same pixels: {}", setup.choice.same_pixels);
    for i in 0..=steps {
        let f = i as f64 / steps.max(1) as f64;
        let p: [f64; 3] = std::array::from_fn(|a| from[a] + f * (to[a] - from[a]));
        let (distance, air) = setup.refinement_distance(p[0], p[1], p[2]);
        println!("{f:5.2} {p:.5?} distance {distance:.5} air {air:.4?}");
    }
    Ok(())
}
