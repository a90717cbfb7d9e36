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
/// start. Exact for every `extinction >= 0`, including 0 (where it is `mass`)
/// and huge values (where it is `1 / extinction`).
#[inline]
pub fn attenuated_mass(extinction: f64, mass: f64) -> f64 {
    mass * relative_attenuation(extinction * mass)
}

/// The closed-form terms of a view ray of density depth `view_depth` at `extinction`, from one
/// exponential: `(attenuated_mass(extinction, view_depth), e^(-extinction * view_depth))`, the
/// ambient term B_p and the transmittance E_p. Both are exact to a few ulp for every
/// `extinction >= 0` and `view_depth >= 0` (the transmittance from `exp_m1` where the ambient
/// term would cancel, from `exp` where the transmittance is small).
#[inline]
pub fn ambient_and_transmittance(extinction: f64, view_depth: f64) -> (f64, f64) {
    let x = extinction * view_depth;
    if x > 0.5 {
        let transmittance = (-x).exp();
        ((1.0 - transmittance) / extinction, transmittance)
    } else if x.abs() < 1e-12 {
        (view_depth * (1.0 - 0.5 * x), 1.0 - x)
    } else {
        let below_one = (-x).exp_m1();
        (-below_one / extinction, 1.0 + below_one)
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_exponential_gives_both_closed_form_terms() {
        for extinction in [0.0, 1e-9, 0.01, 0.3, 1.0, 7.0, 1e4] {
            for view_depth in [0.0, 1e-6, 0.05, 0.49, 0.5, 0.51, 2.0, 40.0, 1e3] {
                let (ambient, transmittance) = ambient_and_transmittance(extinction, view_depth);
                let expected_ambient = attenuated_mass(extinction, view_depth);
                let expected_transmittance = (-extinction * view_depth).exp();
                let close = |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON * b.abs();
                assert!(
                    close(ambient, expected_ambient),
                    "{extinction} {view_depth}: {ambient} against {expected_ambient}"
                );
                assert!(
                    close(transmittance, expected_transmittance),
                    "{extinction} {view_depth}: {transmittance} against {expected_transmittance}"
                );
            }
        }
    }
}
