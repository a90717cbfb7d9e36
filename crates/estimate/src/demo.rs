//! `cloudfit demo`: the whole job on a procedural cloud and a synthetic photo with known
//! parameters.

use std::path::Path;

use cloudfit_integrator::Params;
use cloudfit_scene::SkySpec;
use glam::DVec3;

use crate::{
    DEFAULT_MAX_SIZE, EstimateError, EstimateJob, EstimateReport, PrecomputeConfig, Progress,
    SearchConfig, SynthSpec, run_estimate, synth_case, write_synth_case,
};

/// The demo's case: half the paper's grid, a 400 x 300 photo, values off the 8-bit grid.
pub fn demo_spec() -> SynthSpec {
    SynthSpec {
        seed: 7,
        dims: [140, 50, 93],
        width: 400,
        height: 300,
        sun_direction: DVec3::new(0.45, 0.8, -0.4),
        sun_color: [1.0, 0.96, 0.9],
        sky: SkySpec::Gradient {
            zenith: [0.22, 0.42, 0.85],
            horizon: [0.62, 0.72, 0.88],
        },
        truth: Params {
            extinction: 0.4237,
            albedo: 0.6113,
            ambient: 0.1781,
            air_extinction: [0.3512, 0.6227, 1.1349],
        },
    }
}

/// What the demo found, against the truth.
#[derive(Clone, Debug)]
pub struct DemoOutcome {
    /// The true parameters.
    pub truth: Params,
    /// The estimate's report.
    pub report: EstimateReport,
}

impl DemoOutcome {
    /// Rows of (name, truth, estimate, relative error).
    pub fn table(&self) -> Vec<(&'static str, f64, f64, f64)> {
        compare(&self.truth, &self.report.params)
    }
}

/// Rows of (name, truth, estimate, relative error) for every parameter.
pub fn compare(truth: &Params, estimate: &Params) -> Vec<(&'static str, f64, f64, f64)> {
    let rows = [
        ("extinction", truth.extinction, estimate.extinction),
        ("albedo", truth.albedo, estimate.albedo),
        ("ambient", truth.ambient, estimate.ambient),
        (
            "air_extinction.r",
            truth.air_extinction[0],
            estimate.air_extinction[0],
        ),
        (
            "air_extinction.g",
            truth.air_extinction[1],
            estimate.air_extinction[1],
        ),
        (
            "air_extinction.b",
            truth.air_extinction[2],
            estimate.air_extinction[2],
        ),
    ];
    rows.into_iter()
        .map(|(name, t, e)| (name, t, e, (e - t).abs() / t.abs().max(1e-12)))
        .collect()
}

/// Writes the synthetic case into `out_dir/input`, estimates it into `out_dir`, and returns the
/// comparison.
///
/// # Errors
/// As [`run_estimate`].
pub fn run_demo(
    out_dir: &Path,
    seed: u64,
    progress: &mut dyn FnMut(&Progress),
) -> Result<DemoOutcome, EstimateError> {
    let spec = demo_spec();
    let case = synth_case(&spec)?;
    let files = write_synth_case(&case, &out_dir.join("input"), false)?;
    let job = EstimateJob {
        scene: files.scene,
        photo: files.photo,
        mask: Some(files.mask),
        out_dir: out_dir.to_path_buf(),
        search: SearchConfig::default_with_seed(seed),
        precompute: PrecomputeConfig::default(),
        max_size: DEFAULT_MAX_SIZE,
    };
    let report = run_estimate(&job, progress)?;
    Ok(DemoOutcome {
        truth: spec.truth,
        report,
    })
}
