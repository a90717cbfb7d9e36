//! Integration tests of cloudfit-ga: coding, finding known optima, stop rules, the cache and
//! determinism.

mod coding;
mod rules;
mod search;

use cloudfit_ga::{Control, GaConfig, GaConfigBuilder, GaResult, ParamSpec, run};

/// An `n`-parameter config on 8-bit grids over [lo, hi].
fn builder(n: usize, lo: f64, hi: f64) -> GaConfigBuilder {
    let spec = ParamSpec::new(lo, hi, 8).expect("valid range");
    GaConfig::builder(vec![spec; n])
}

/// The 2D Rastrigin function, negated (maximum 0 at the origin, many local maxima).
fn rastrigin(values: &[f64]) -> f64 {
    let sum: f64 = values
        .iter()
        .map(|&x| x * x - 10.0 * (2.0 * std::f64::consts::PI * x).cos())
        .sum();
    -(10.0 * values.len() as f64 + sum)
}

/// A run that ignores its reports.
fn quiet_run(config: &GaConfig, fitness: impl Fn(&[f64]) -> f64 + Sync) -> GaResult {
    run(config, fitness, |_| Control::Continue)
}
