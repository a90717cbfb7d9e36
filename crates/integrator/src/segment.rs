//! Exact integrals over a segment of constant density.

/// `(1 - e^(-x)) / x`, with its limit 1 at `x = 0`; finite and positive for every finite `x >= 0`.
#[inline]
fn relative_attenuation(x: f64) -> f64 {
    if x.abs() < 1e-12 {
        1.0 - 0.5 * x
    } else {
        -(-x).exp_m1() / x
    }
}

/// `integral_0^mass e^(-extinction * u) du = (1 - e^(-extinction * mass)) / extinction`: the
/// attenuated density mass of a segment whose density is constant, measured from the segment's
/// start (DESIGN section 7). Exact for every `extinction >= 0`, including 0 (where it is `mass`)
/// and huge values (where it is `1 / extinction`).
#[inline]
pub fn attenuated_mass(extinction: f64, mass: f64) -> f64 {
    mass * relative_attenuation(extinction * mass)
}

/// The single-scattering integral `integral rho e^(-kappa tau) e^(-kappa tau_s) dt` over one
/// segment of constant density whose density mass is `mass`, entered at view density depth
/// `view_depth`, along which the sun density depth runs linearly from `sun_start` to `sun_end`.
///
/// In the segment's mass coordinate u in `[0, mass]` the exponent is `kappa (view_depth + u +
/// sun_start + (sun_end - sun_start) u / mass)`, linear in u, so the integral is exact:
/// `mass e^(-a) (1 - e^(-q)) / q` with `a` the exponent at the start and `q` its change over the
/// segment. When the exponent falls along the segment (q < 0, a backlit segment) the same value is
/// computed from the end, so nothing overflows; every result is finite for finite inputs.
#[inline]
pub fn sun_segment(
    extinction: f64,
    view_depth: f64,
    mass: f64,
    sun_start: f64,
    sun_end: f64,
) -> f64 {
    let exponent_start = extinction * (view_depth + sun_start);
    let change = extinction * (mass + sun_end - sun_start);
    if change >= 0.0 {
        mass * (-exponent_start).exp() * relative_attenuation(change)
    } else {
        mass * (-(exponent_start + change)).exp() * relative_attenuation(-change)
    }
}
