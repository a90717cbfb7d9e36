//! Integration tests of the estimation: small synthetic cases estimated back.

use std::path::PathBuf;

use cloudfit_estimate::{
    Comparison, DEFAULT_MAX_SIZE, EstimateJob, PrecomputeConfig, RenderJob, SearchConfig,
    SynthSpec, compare, run_estimate, run_render, synth_case, synth_case_sampled, write_synth_case,
};
use cloudfit_integrator::Params;
use cloudfit_scene::SkySpec;
use cloudfit_scene::read_exr;
use glam::DVec3;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cloudfit-estimate-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn small_spec(truth: Params) -> SynthSpec {
    SynthSpec {
        seed: 3,
        dims: [70, 26, 46],
        width: 160,
        height: 120,
        sun_direction: DVec3::new(0.5, 0.7, -0.5),
        sun_color: [1.0, 0.95, 0.88],
        sky: SkySpec::Constant([0.28, 0.48, 0.86]),
        truth,
    }
}

/// Prints each parameter's error and asserts it is under 2 %.
fn assert_within_two_percent(truth: &Params, estimate: &Params) {
    for (name, t, e, error) in compare(truth, estimate) {
        println!(
            "{name}: truth {t:.4} estimate {e:.4} error {:.3}%",
            100.0 * error
        );
        assert!(error < 0.02, "{name}: truth {t} estimate {e}");
    }
}

/// The convergence plot has a panel for each measure in the history: eq. 5 for every phase
/// that reports it (the pixel fit, the genetic search, the refinement, the polish), the pixel
/// RMS of the pixel fits, the refinement's EMD; the refinement's colour is drawn in two panels
/// (eq. 5 above, its EMD below), never on one axis.
fn check_convergence_plot(path: &std::path::Path, history: &[cloudfit_estimate::HistoryEntry]) {
    use cloudfit_estimate::Phase;
    let has = |phase: Phase| history.iter().any(|e| e.phase == phase);
    let measures = [
        has(Phase::Genetic) || has(Phase::Refinement) || has(Phase::PixelFit),
        has(Phase::PixelFit) || has(Phase::Sun),
        has(Phase::Refinement),
    ];
    let panels = measures.iter().filter(|&&m| m).count();
    let plot = image::open(path).unwrap().to_rgb8();
    let expected_height = if panels > 1 { 600 } else { 500 };
    assert_eq!(plot.dimensions(), (800, expected_height), "{panels} panels");
    let rows_of = |color: [u8; 3]| -> Vec<u32> {
        let pixels = plot.enumerate_pixels();
        let mut rows: Vec<u32> = pixels
            .filter(|(_, _, p)| p.0 == color)
            .map(|(_, y, _)| y)
            .collect();
        rows.sort_unstable();
        rows
    };
    // The colours of the genetic search's best and of the refinement.
    let (ga_rows, refine_rows) = (rows_of([200, 40, 40]), rows_of([30, 150, 60]));
    assert_eq!(!ga_rows.is_empty(), has(Phase::Genetic));
    assert_eq!(!refine_rows.is_empty(), has(Phase::Refinement));
    if has(Phase::Refinement) {
        // The first panel takes the upper two thirds: the refinement's colour is drawn in both
        // (eq. 5 above, its EMD below), the genetic search's in the first only.
        let first_panel_end = 2 * expected_height / 3;
        assert!(refine_rows.iter().any(|&r| r < first_panel_end), "eq. 5");
        assert!(refine_rows.iter().any(|&r| r > first_panel_end), "EMD");
        assert!(
            ga_rows.iter().all(|&r| r < first_panel_end),
            "the GA above the EMD panel"
        );
    }
}

fn estimate(spec: &SynthSpec, search: SearchConfig, name: &str) -> Params {
    estimate_case(synth_case(spec).unwrap(), search, name)
}

fn estimate_case(case: cloudfit_estimate::SynthCase, search: SearchConfig, name: &str) -> Params {
    let dir = temp_dir(name);
    let files = write_synth_case(&case, &dir.join("input"), false).unwrap();
    let job = EstimateJob {
        scene: files.scene,
        photo: files.photo,
        mask: Some(files.mask),
        out_dir: dir.join("output"),
        search,
        precompute: PrecomputeConfig::default(),
        max_size: DEFAULT_MAX_SIZE,
    };
    let report = run_estimate(&job, &mut |_| {}).unwrap();
    if report.comparison == "histograms" {
        // The final image came from the search's view samples: it is the image that marching
        // every ray again gives for the same parameters.
        let marched = dir.join("marched.exr");
        run_render(&RenderJob {
            scene: job.scene.clone(),
            params: job.out_dir.join("params.json"),
            out: marched.clone(),
            photo: Some(job.photo.clone()),
            mask: job.mask.clone(),
            render: PrecomputeConfig::default().render,
        })
        .unwrap();
        let (_, _, reference) = read_exr(&marched).unwrap();
        let (_, _, from_samples) = read_exr(&job.out_dir.join("render.exr")).unwrap();
        let largest = reference.iter().flatten().fold(0.0f32, |m, &v| m.max(v));
        for (a, b) in from_samples.iter().zip(&reference) {
            for c in 0..3 {
                let scale = b[c].max(1e-3 * largest);
                assert!((a[c] - b[c]).abs() <= 2e-5 * scale, "{a:?} against {b:?}");
            }
        }
    }
    for name in [
        "params.json",
        "render.png",
        "render.exr",
        "composite.png",
        "convergence.png",
        "report.json",
        "mask.png",
        "sky.png",
    ] {
        assert!(dir.join("output").join(name).is_file(), "{name} written");
    }
    check_convergence_plot(&dir.join("output").join("convergence.png"), &report.history);
    let _ = std::fs::remove_dir_all(&dir);
    report.params
}

#[test]
fn recovers_a_small_synthetic_case_within_two_percent() {
    let truth = Params {
        extinction: 0.4613,
        albedo: 0.5372,
        ambient: 0.2231,
        air_extinction: [0.4177, 0.7362, 1.2519],
    };
    let spec = small_spec(truth);
    // The histogram search (the photo's mask and the render's agree, so the automatic choice
    // would compare pixels).
    let search = SearchConfig {
        comparison: Comparison::Histograms,
        ..SearchConfig::default_with_seed(5)
    };
    let estimate = estimate(&spec, search, "default");
    assert_within_two_percent(&truth, &estimate);
}

#[test]
fn pixel_comparison_recovers_a_small_synthetic_case_within_two_percent() {
    let truth = Params {
        extinction: 0.3821,
        albedo: 0.7012,
        ambient: 0.1544,
        air_extinction: [0.2977, 0.8362, 1.4519],
    };
    let spec = small_spec(truth);
    let search = SearchConfig {
        comparison: Comparison::Pixels,
        ..SearchConfig::default_with_seed(5)
    };
    let estimate = estimate(&spec, search, "pixels");
    assert_within_two_percent(&truth, &estimate);
}

#[test]
fn paper_mode_recovers_on_grid_truth() {
    // Every value on the paper's grids: 8-bit genes over 0..1, air in steps of 0.1. The paper's
    // algorithm returns grid values within its claimed 2 % (the photo is rounded to 8 bits, so a
    // neighbouring grid point can score as well as the truth: it lands within two steps).
    let truth = Params {
        extinction: 110.0 / 255.0,
        albedo: 150.0 / 255.0,
        ambient: 80.0 / 255.0,
        air_extinction: [0.4, 0.7, 1.2],
    };
    let spec = small_spec(truth);
    // A photo through the pixels' centres, as the paper's CG photos were rendered.
    let case = synth_case_sampled(&spec, 1).unwrap();
    let estimate = estimate_case(case, SearchConfig::paper(2), "paper");
    for (i, (name, t, e, error)) in compare(&truth, &estimate).into_iter().enumerate() {
        println!(
            "{name}: truth {t:.4} estimate {e:.4} error {:.3}%",
            100.0 * error
        );
        let grid_step = if i < 3 { 1.0 / 255.0 } else { 0.1 };
        assert!(
            (e - t).abs() <= 2.0 * grid_step + 1e-9,
            "{name}: truth {t} estimate {e}"
        );
        assert!(error < 0.02, "{name}: truth {t} estimate {e}");
        let steps = e / grid_step;
        assert!(
            (steps - steps.round()).abs() < 1e-6,
            "{name}: {e} is off the grid"
        );
    }
}

#[test]
fn estimates_the_sun_when_the_scene_hides_it() {
    let truth = Params {
        extinction: 0.5371,
        albedo: 0.6142,
        ambient: 0.1733,
        air_extinction: [0.3817, 0.6962, 1.1219],
    };
    let spec = small_spec(truth);
    let mut case = synth_case(&spec).unwrap();
    case.scene.sun.direction = None;
    let dir = temp_dir("hidden-sun");
    let files = write_synth_case(&case, &dir.join("input"), false).unwrap();
    let job = EstimateJob {
        scene: files.scene,
        photo: files.photo,
        mask: Some(files.mask),
        out_dir: dir.join("output"),
        search: SearchConfig::default_with_seed(5),
        precompute: PrecomputeConfig::default(),
        max_size: DEFAULT_MAX_SIZE,
    };
    let report = run_estimate(&job, &mut |_| {}).unwrap();
    let sun = report.sun.as_ref().expect("the sun was estimated");
    let error_deg = DVec3::from_array(sun.direction)
        .angle_between(spec.sun_direction.normalize())
        .to_degrees();
    println!("sun direction off by {error_deg:.3} degrees");
    assert!(error_deg < 2.0, "{error_deg} degrees");
    // params.json carries the direction found.
    let (_, written_sun) =
        cloudfit_scene::load_params(&dir.join("output").join("params.json")).unwrap();
    let written_sun = written_sun.expect("params.json has sun_direction");
    assert!(written_sun.angle_between(DVec3::from_array(sun.direction)) < 1e-9);
    assert_within_two_percent(&truth, &report.params);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_histogram_search_gives_the_same_estimate_on_any_thread_count() {
    let truth = Params {
        extinction: 0.3817,
        albedo: 0.6423,
        ambient: 0.1572,
        air_extinction: [0.3311, 0.6932, 1.0817],
    };
    let spec = small_spec(truth);
    // Two refinement starts, refined side by side.
    let mut search = SearchConfig {
        comparison: Comparison::Histograms,
        ..SearchConfig::default_with_seed(9)
    };
    search.tuning.refine_starts = 2;
    let on_threads = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| estimate(&spec, search.clone(), &format!("threads-{threads}")))
    };
    let one = on_threads(1);
    assert_eq!(one, on_threads(3));
    assert_within_two_percent(&truth, &one);
}

#[test]
fn parameters_at_a_bound_of_their_range_are_reported_with_advice() {
    let mut config = SearchConfig::default_with_seed(1);
    config.ranges.ambient = cloudfit_estimate::Range::new(0.0, 0.5);
    let params = Params {
        extinction: 0.5,
        albedo: 0.999,
        ambient: 0.001,
        air_extinction: [0.05, 1.0, 1.96],
    };
    let pinned = cloudfit_estimate::pinned_parameters(&params, &config);
    let names: Vec<&str> = pinned.iter().map(|p| p.parameter).collect();
    assert_eq!(
        names,
        [
            "albedo",
            "ambient",
            "air_extinction[0]",
            "air_extinction[2]"
        ]
    );
    assert_eq!(pinned[1].bound, 0.0);
    assert!(pinned[1].advice.contains("mask"), "{}", pinned[1].advice);
    assert_eq!(pinned[3].bound, 2.0);
    // Half a step inside the bounds is not pinned.
    let inside = Params {
        albedo: 1.0 - 1.5 / 255.0,
        ambient: 0.5 * 1.5 / 255.0 + 0.001,
        air_extinction: [0.15, 1.0, 1.85],
        ..params
    };
    let names: Vec<&str> = cloudfit_estimate::pinned_parameters(&inside, &config)
        .iter()
        .map(|p| p.parameter)
        .collect();
    assert!(names.is_empty(), "{names:?}");
}
