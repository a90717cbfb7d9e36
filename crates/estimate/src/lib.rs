//! The estimation pipeline of paper section 5: from a cloud volume and one photo to the rendering
//! parameters that make the render's colours match the photo.
//!
//! The primary thing provided by this crate is [`run_estimate`], the whole job of
//! `cloudfit estimate`: it precomputes the parameter-free light paths once ([`Stage`]), compares
//! histograms of renders with the photo's ([`Objective`], eq. 5, with the per-channel air search
//! of eq. 4), searches extinction, albedo and ambient with a binary genetic algorithm and then
//! refines all six parameters below the genes' grid ([`search()`]), and writes the parameters, the
//! render, the composite, the convergence plot and a report. When the photo shows the volume's
//! own cloud through the scene's camera, it compares pixel by pixel instead ([`search_pixels`],
//! [`Comparison`]), and it can estimate the sun's direction that way ([`estimate_sun`]).
//! [`run_render`] is `cloudfit render`, [`run_demo`] is `cloudfit demo`, and [`synth_case`]
//! makes the synthetic photos that the demo and `cargo xtask validate` estimate back.
//!
//! It is not a renderer (see `cloudfit-integrator`) nor a command-line tool (see `cloudfit`).
//!
//! ```no_run
//! use cloudfit_estimate::{EstimateJob, PrecomputeConfig, SearchConfig, run_estimate};
//!
//! let job = EstimateJob {
//!     scene: "scene.json".into(),
//!     photo: "photo.jpg".into(),
//!     mask: None,
//!     out_dir: "result".into(),
//!     search: SearchConfig::default_with_seed(1),
//!     precompute: PrecomputeConfig::default(),
//!     max_size: cloudfit_estimate::DEFAULT_MAX_SIZE,
//! };
//! let report = run_estimate(&job, &mut |_| {})?;
//! println!("extinction {}", report.params.extinction);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod demo;
mod error;
mod ga_bridge;
mod masks;
mod objective;
mod pipeline;
mod pixel_rays;
mod prepare;
mod search;
mod setup;
mod simplex;
mod sun;
mod synth;
pub mod transport;

pub use demo::{DemoOutcome, compare, demo_spec, run_demo};
pub use error::EstimateError;
pub use masks::{ALIGNED_WITHIN_PIXELS, MaskAlignment};
pub use objective::{AirSearch, Evaluation, Metric, Objective};
pub use pipeline::{
    DEFAULT_MAX_SIZE, EstimateJob, EstimateReport, Pinned, RenderJob, Timings, pinned_parameters,
    run_estimate, run_render,
};
pub use pixel_rays::{MAX_SUPERSAMPLING, PixelSamples, sub_pixels, supersampling};
pub use prepare::{PrecomputeConfig, Stage, volume_info};
pub use search::{
    Compared, Comparison, HistoryEntry, PIXEL_MATCH_OVERLAP, Phase, PhotoFacts, PhotoTarget,
    Progress, Range, RangeOverrides, Ranges, SearchConfig, SearchResult, Tuning, emd_similarity,
    search, search_pixels,
};
pub use setup::{ComparisonChoice, EstimateInputs, EstimateSetup};
pub use sun::{FitRanges, SunEstimate, SunSearchConfig, SunStage, angles_of, estimate_sun};
pub use synth::{
    PHOTO_SUB_PIXELS, SynthCase, SynthFiles, SynthSpec, framing_camera, synth_case,
    synth_case_sampled, write_synth_case,
};
