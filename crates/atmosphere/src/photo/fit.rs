//! Robust least-squares fits of low-order polynomials in the pixel coordinates.
//!
//! Used twice: the trend (a plane) that [`super::fill_sky`] extrapolates where the fill region
//! reaches the image border, and the first, global sky model of the segmentation (a quadratic).

/// Weighted sample: the pixel centre `(x, y)`, its colour and a prior weight in `[0, 1]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Sample {
    pub x: f32,
    pub y: f32,
    pub value: [f32; 3],
    pub prior: f32,
}

/// The monomials `xn^i yn^j` with `i + j <= degree` in coordinates normalised to about `[-1, 1]`
/// (so that the normal equations stay well conditioned).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PolyBasis {
    degree: usize,
    centre_x: f64,
    centre_y: f64,
    inv_scale: f64,
}

/// At most degree 3: ten terms.
pub(crate) const MAX_TERMS: usize = 10;

impl PolyBasis {
    /// A basis for a `width x height` image; `degree <= 3`.
    pub fn new(width: usize, height: usize, degree: usize) -> Self {
        debug_assert!(degree <= 3);
        let half = 0.5 * width.max(height).max(1) as f64;
        Self {
            degree,
            centre_x: 0.5 * width as f64,
            centre_y: 0.5 * height as f64,
            inv_scale: 1.0 / half,
        }
    }

    /// The same basis centred on the prior-weighted centroid of `samples`, so that a direction the
    /// samples do not span (all on one row) has all-zero terms and gets a zero coefficient.
    pub fn centred_on(mut self, samples: &[Sample]) -> Self {
        let (mut sum_w, mut sum_x, mut sum_y) = (0.0_f64, 0.0_f64, 0.0_f64);
        for sample in samples {
            let w = f64::from(sample.prior);
            sum_w += w;
            sum_x += w * f64::from(sample.x);
            sum_y += w * f64::from(sample.y);
        }
        if sum_w > 0.0 {
            self.centre_x = sum_x / sum_w;
            self.centre_y = sum_y / sum_w;
        }
        self
    }

    /// For row `y`, the coefficients (per channel) of the polynomial in the normalised x: entry
    /// `i` multiplies `xn^i`. With [`Self::normalised_x`] this evaluates a whole row cheaply.
    pub fn row_coefficients(&self, coefficients: &[[f64; MAX_TERMS]; 3], y: f64) -> [[f64; 4]; 3] {
        let yn = (y - self.centre_y) * self.inv_scale;
        let mut out = [[0.0; 4]; 3];
        let mut k = 0;
        for total in 0..=self.degree {
            for power_y in 0..=total {
                let power_x = total - power_y;
                let weight = yn.powi(power_y as i32);
                for (channel, coefficient) in coefficients.iter().enumerate() {
                    out[channel][power_x] += coefficient[k] * weight;
                }
                k += 1;
            }
        }
        out
    }

    /// The normalised coordinate of pixel coordinate `x`.
    #[inline]
    pub fn normalised_x(&self, x: f64) -> f64 {
        (x - self.centre_x) * self.inv_scale
    }

    /// Number of terms, `(degree + 1)(degree + 2) / 2`.
    pub fn n_terms(&self) -> usize {
        (self.degree + 1) * (self.degree + 2) / 2
    }

    /// The terms at pixel coordinates `(x, y)` (a pixel centre is `x + 0.5`), written to `out`.
    #[inline]
    pub fn terms(&self, x: f64, y: f64, out: &mut [f64; MAX_TERMS]) {
        let xn = (x - self.centre_x) * self.inv_scale;
        let yn = (y - self.centre_y) * self.inv_scale;
        let mut k = 0;
        for total in 0..=self.degree {
            for power_y in 0..=total {
                let power_x = total - power_y;
                out[k] = xn.powi(power_x as i32) * yn.powi(power_y as i32);
                k += 1;
            }
        }
    }

    /// The polynomial with coefficients `coefficients` (per channel) at `(x, y)`.
    #[inline]
    pub fn eval_f64(&self, coefficients: &[[f64; MAX_TERMS]; 3], x: f64, y: f64) -> [f64; 3] {
        let mut terms = [0.0; MAX_TERMS];
        self.terms(x, y, &mut terms);
        let n = self.n_terms();
        coefficients.map(|coefficient| (0..n).map(|k| coefficient[k] * terms[k]).sum())
    }
}

/// Robust fit, per channel, of `basis` to `samples`: a least-squares fit weighted by the priors,
/// then `reweightings` rounds of Tukey's biweight (cut-off 4.685 robust sigmas, the sigma being
/// 1.4826 times the median absolute residual of the samples whose prior is at least 0.5).
///
/// A direction the samples do not determine (all samples on one row, say) gets a zero coefficient
/// through a tiny ridge term, so the fit degrades to a lower order instead of failing.
pub(crate) fn robust_fit(
    samples: &[Sample],
    basis: &PolyBasis,
    reweightings: usize,
) -> [[f64; MAX_TERMS]; 3] {
    let n_terms = basis.n_terms();
    let terms: Vec<[f64; MAX_TERMS]> = samples
        .iter()
        .map(|sample| {
            let mut t = [0.0; MAX_TERMS];
            basis.terms(f64::from(sample.x), f64::from(sample.y), &mut t);
            t
        })
        .collect();
    let mut coefficients = [[0.0; MAX_TERMS]; 3];
    let mut weights: Vec<f64> = samples.iter().map(|s| f64::from(s.prior)).collect();
    let mut abs_residuals: Vec<f32> = Vec::with_capacity(samples.len());
    for (channel, coefficient) in coefficients.iter_mut().enumerate() {
        weights
            .iter_mut()
            .zip(samples)
            .for_each(|(w, s)| *w = f64::from(s.prior));
        for round in 0..=reweightings {
            *coefficient = weighted_least_squares(&terms, samples, &weights, channel, n_terms);
            if round == reweightings {
                break;
            }
            // The robust scale of the residuals of the samples believed to be sky.
            abs_residuals.clear();
            abs_residuals.extend(
                samples
                    .iter()
                    .zip(&terms)
                    .filter(|(s, _)| s.prior >= 0.5)
                    .map(|(s, t)| {
                        let model: f64 = (0..n_terms).map(|k| coefficient[k] * t[k]).sum();
                        (f64::from(s.value[channel]) - model).abs() as f32
                    }),
            );
            let sigma = 1.4826 * f64::from(median(&mut abs_residuals)).max(1e-6);
            let cut = 4.685 * sigma;
            for ((w, s), t) in weights.iter_mut().zip(samples).zip(&terms) {
                let model: f64 = (0..n_terms).map(|k| coefficient[k] * t[k]).sum();
                let u = (f64::from(s.value[channel]) - model) / cut;
                let tukey = if u.abs() < 1.0 {
                    (1.0 - u * u).powi(2)
                } else {
                    0.0
                };
                *w = tukey * f64::from(s.prior.max(0.05));
            }
        }
    }
    coefficients
}

/// Median of `values` (reordered); 0 for an empty slice.
pub(crate) fn median(values: &mut [f32]) -> f32 {
    if values.is_empty() {
        return 0.0;
    }
    let middle = values.len() / 2;
    let (_, value, _) = values.select_nth_unstable_by(middle, f32::total_cmp);
    *value
}

/// Solves the weighted normal equations for one channel by Gaussian elimination with partial
/// pivoting, after adding a ridge of `1e-9` times the mean diagonal.
// Index loops, as in the textbook algorithm, read better here than iterator chains.
#[allow(clippy::needless_range_loop)]
fn weighted_least_squares(
    terms: &[[f64; MAX_TERMS]],
    samples: &[Sample],
    weights: &[f64],
    channel: usize,
    n_terms: usize,
) -> [f64; MAX_TERMS] {
    let mut normal = [[0.0_f64; MAX_TERMS + 1]; MAX_TERMS];
    for ((t, s), &w) in terms.iter().zip(samples).zip(weights) {
        if w <= 0.0 {
            continue;
        }
        let value = f64::from(s.value[channel]);
        for i in 0..n_terms {
            let wt = w * t[i];
            for j in i..n_terms {
                normal[i][j] += wt * t[j];
            }
            normal[i][n_terms] += wt * value;
        }
    }
    for i in 0..n_terms {
        for j in 0..i {
            normal[i][j] = normal[j][i];
        }
    }
    let trace: f64 = (0..n_terms).map(|i| normal[i][i]).sum();
    let ridge = 1e-9 * (trace / n_terms as f64).max(1e-30);
    for (i, row) in normal.iter_mut().enumerate().take(n_terms) {
        row[i] += ridge;
    }
    // Forward elimination.
    for column in 0..n_terms {
        let pivot = (column..n_terms)
            .max_by(|&a, &b| normal[a][column].abs().total_cmp(&normal[b][column].abs()))
            .unwrap_or(column);
        normal.swap(column, pivot);
        let diagonal = normal[column][column];
        if diagonal.abs() < 1e-300 {
            continue;
        }
        for row in column + 1..n_terms {
            let factor = normal[row][column] / diagonal;
            if factor != 0.0 {
                for k in column..=n_terms {
                    normal[row][k] -= factor * normal[column][k];
                }
            }
        }
    }
    // Back substitution.
    let mut solution = [0.0; MAX_TERMS];
    for row in (0..n_terms).rev() {
        let mut rhs = normal[row][n_terms];
        for k in row + 1..n_terms {
            rhs -= normal[row][k] * solution[k];
        }
        let diagonal = normal[row][row];
        solution[row] = if diagonal.abs() < 1e-300 {
            0.0
        } else {
            rhs / diagonal
        };
    }
    solution
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadratic_fit_recovers_a_quadratic_despite_outliers() {
        let basis = PolyBasis::new(40, 30, 2);
        let truth = |x: f32, y: f32| 0.2 + 0.01 * x - 0.003 * y + 1e-4 * x * y - 2e-4 * y * y;
        let mut samples = Vec::new();
        for y in 0..30 {
            for x in 0..40 {
                let (xc, yc) = (x as f32 + 0.5, y as f32 + 0.5);
                let mut v = truth(xc, yc);
                // A bright blob: 10 % of the samples, far off the surface.
                if (x - 10) * (x - 10) + (y - 10) * (y - 10) < 40 {
                    v += 5.0;
                }
                samples.push(Sample {
                    x: xc,
                    y: yc,
                    value: [v; 3],
                    prior: 1.0,
                });
            }
        }
        let coefficients = robust_fit(&samples, &basis, 4);
        for (x, y) in [(0.5, 0.5), (20.0, 15.0), (39.5, 29.5), (10.0, 10.0)] {
            let fitted = basis.eval_f64(&coefficients, x as f64, y as f64)[0] as f32;
            assert!(
                (fitted - truth(x, y)).abs() < 1e-4,
                "{fitted} vs {}",
                truth(x, y)
            );
        }
    }

    #[test]
    fn samples_on_one_row_give_a_fit_flat_in_y() {
        let samples: Vec<Sample> = (0..10)
            .map(|x| Sample {
                x: x as f32 + 0.5,
                y: 0.5,
                value: [x as f32; 3],
                prior: 1.0,
            })
            .collect();
        let basis = PolyBasis::new(10, 10, 1).centred_on(&samples);
        let coefficients = robust_fit(&samples, &basis, 0);
        let top = basis.eval_f64(&coefficients, 3.5, 0.5)[0];
        let bottom = basis.eval_f64(&coefficients, 3.5, 9.5)[0];
        assert!((top - 3.0).abs() < 1e-4);
        assert!((top - bottom).abs() < 1e-3);
    }
}
