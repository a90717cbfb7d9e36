//! The sky behind a cloud when the sun's direction is known: the gradient model of
//! [`super::fill_sky_along`] plus a glow around the sun, fitted to the sky the photo shows.
//!
//! Near the sun the sky brightens (circumsolar light, forward scattering by haze), and a cloud in
//! front of that glow hides its peak. The glow is not harmonic, so the harmonic fill of the
//! departures from a gradient alone flattens it where the cloud hides it, and a translucent cloud
//! seen against the glow then looks as if the air before it were hazier. A radial term around the
//! sun, fitted where the glow shows, carries its shape behind the cloud.

use super::{PhotoError, check_size, model_plus_filled_residual};

/// Angular widths, in degrees, of the glows `exp(-(angle to the sun / width)^2)` of the model.
const GLOW_WIDTHS_DEG: [f64; 3] = [10.0, 20.0, 40.0];

/// Terms of the model: horizon weight, zenith weight, and the glows.
const TERMS: usize = 2 + GLOW_WIDTHS_DEG.len();

/// The model's terms in the unit direction `direction`, for the unit vector toward the sun.
fn basis(direction: [f32; 3], sun: [f64; 3]) -> [f64; TERMS] {
    let d = direction.map(f64::from);
    let up = d[1].max(0.0);
    let cosine = (d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2]).clamp(-1.0, 1.0);
    let angle = cosine.acos().to_degrees();
    let glow = |width: f64| (-(angle / width).powi(2)).exp();
    [
        1.0 - up,
        up,
        glow(GLOW_WIDTHS_DEG[0]),
        glow(GLOW_WIDTHS_DEG[1]),
        glow(GLOW_WIDTHS_DEG[2]),
    ]
}

/// Solves `m x = b` by Gaussian elimination with partial pivoting, after adding `ridge` times the
/// largest diagonal entry to the diagonal (a term the sky does not pin down gets a small
/// coefficient rather than a huge one).
fn solve(mut m: [[f64; TERMS]; TERMS], mut b: [f64; TERMS], ridge: f64) -> [f64; TERMS] {
    let largest = (0..TERMS).map(|i| m[i][i]).fold(0.0, f64::max).max(1e-300);
    for (i, row) in m.iter_mut().enumerate() {
        row[i] += ridge * largest;
    }
    for col in 0..TERMS {
        let pivot = (col..TERMS).fold(col, |best, row| {
            if m[row][col].abs() > m[best][col].abs() {
                row
            } else {
                best
            }
        });
        m.swap(col, pivot);
        b.swap(col, pivot);
        if m[col][col].abs() < 1e-300 {
            continue;
        }
        let pivot_row = m[col];
        for row in col + 1..TERMS {
            let factor = m[row][col] / pivot_row[col];
            for (value, &above) in m[row][col..].iter_mut().zip(&pivot_row[col..]) {
                *value -= factor * above;
            }
            b[row] -= factor * b[col];
        }
    }
    let mut x = [0.0; TERMS];
    for row in (0..TERMS).rev() {
        let rest: f64 = (row + 1..TERMS).map(|k| m[row][k] * x[k]).sum();
        x[row] = if m[row][row].abs() < 1e-300 {
            0.0
        } else {
            (b[row] - rest) / m[row][row]
        };
    }
    x
}

/// [`super::fill_sky_along`] with a glow around the sun in the model: the sky behind
/// `fill_region` is the model fitted (least squares, per channel) to the pixels outside it, plus
/// the harmonic fill of their departures from it. `sun` is the unit vector toward the sun, in
/// the frame of `directions` (each pixel's unit ray direction). Pixels outside the region are
/// returned unchanged; filled values are clamped at 0.
///
/// # Errors
/// As [`super::fill_sky_along`].
pub fn fill_sky_around_sun(
    linear: &[[f32; 3]],
    width: usize,
    height: usize,
    fill_region: &[bool],
    directions: &[[f32; 3]],
    sun: [f32; 3],
) -> Result<Vec<[f32; 3]>, PhotoError> {
    check_size("linear", width, height, linear.len())?;
    check_size("fill_region", width, height, fill_region.len())?;
    check_size("directions", width, height, directions.len())?;
    // Validates the rest (an empty sky, non-finite values) before anything is fitted.
    super::fill_sky(linear, width, height, fill_region)?;
    let norm = sun
        .iter()
        .map(|&v| f64::from(v).powi(2))
        .sum::<f64>()
        .sqrt();
    let sun = sun.map(|v| f64::from(v) / norm.max(1e-300));
    let mut gram = [[0.0f64; TERMS]; TERMS];
    let mut cross = [[0.0f64; TERMS]; 3];
    for p in (0..width * height).filter(|&p| !fill_region[p]) {
        let phi = basis(directions[p], sun);
        for i in 0..TERMS {
            for j in 0..TERMS {
                gram[i][j] += phi[i] * phi[j];
            }
            for c in 0..3 {
                cross[c][i] += phi[i] * f64::from(linear[p][c]);
            }
        }
    }
    let model = [0, 1, 2].map(|c| solve(gram, cross[c], 1e-9));
    let model_at = |p: usize| -> [f32; 3] {
        let phi = basis(directions[p], sun);
        [0, 1, 2].map(|c| (0..TERMS).map(|i| model[c][i] * phi[i]).sum::<f64>() as f32)
    };
    Ok(model_plus_filled_residual(
        linear,
        width,
        height,
        fill_region,
        model_at,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Unit ray directions of a pinhole camera looking along +z, `fov` radians high.
    fn directions(width: usize, height: usize, fov: f32) -> Vec<[f32; 3]> {
        let t = (fov / 2.0).tan();
        (0..width * height)
            .map(|p| {
                let u = (2.0 * ((p % width) as f32 + 0.5) / width as f32 - 1.0) * t;
                let v = (1.0 - 2.0 * ((p / width) as f32 + 0.5) / height as f32) * t;
                let n = (u * u + v * v + 1.0).sqrt();
                [u / n, v / n, 1.0 / n]
            })
            .collect()
    }

    #[test]
    fn a_glow_hidden_behind_the_region_is_carried_into_it() {
        let (width, height) = (80, 60);
        let rays = directions(width, height, 0.9);
        let sun = [0.05f32, 0.12, 1.0];
        let norm = (sun.iter().map(|v| v * v).sum::<f32>()).sqrt();
        let sun_unit = sun.map(|v| f64::from(v / norm));
        // A gradient sky with a glow 20 degrees wide centred in the frame, where the hole is.
        let sky: Vec<[f32; 3]> = rays
            .iter()
            .map(|&d| {
                let cosine: f64 = (0..3).map(|i| f64::from(d[i]) * sun_unit[i]).sum();
                let angle = cosine.clamp(-1.0, 1.0).acos().to_degrees();
                let glow = (-(angle / 27.0).powi(2)).exp();
                let up = f64::from(d[1]).max(0.0);
                [(0.3 + 0.2 * (1.0 - up) + 0.25 * glow) as f32, 0.5, 0.9]
            })
            .collect();
        let hole: Vec<bool> = (0..width * height)
            .map(|p| (25..55).contains(&(p % width)) && (15..45).contains(&(p / width)))
            .collect();
        let with_sun = fill_sky_around_sun(&sky, width, height, &hole, &rays, sun).unwrap();
        let without = super::super::fill_sky_along(&sky, width, height, &hole, &rays).unwrap();
        let error = |filled: &[[f32; 3]]| -> f32 {
            (0..width * height)
                .filter(|&p| hole[p])
                .map(|p| (filled[p][0] - sky[p][0]).abs())
                .fold(0.0, f32::max)
        };
        let (ours, theirs) = (error(&with_sun), error(&without));
        assert!(
            ours < 0.25 * theirs,
            "with the sun {ours}, without {theirs}"
        );
        assert!(ours < 0.01, "worst error {ours}");
    }

    #[test]
    fn the_solver_solves_and_tolerates_a_null_direction() {
        let mut m = [[0.0; TERMS]; TERMS];
        for (i, row) in m.iter_mut().enumerate() {
            row[i] = (i + 1) as f64;
        }
        m[3][3] = 0.0;
        let x = solve(m, [1.0, 2.0, 3.0, 0.0, 5.0], 0.0);
        assert_eq!(x, [1.0, 1.0, 1.0, 0.0, 1.0]);
    }
}
