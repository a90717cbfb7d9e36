//! The harmonic (Laplace) fill behind [`super::fill_sky`]: a robust trend, plus the harmonic
//! interpolation of the known pixels' departures from it.
//!
//! The departures `u` of the unknown pixels solve the discrete Laplace equation `sum over the 4
//! neighbours q of (u_q - u_p) = 0`, with the known pixels as fixed (Dirichlet) values and a
//! reflecting (Neumann) image border: a neighbour outside the image is left out of the sum.
//!
//! The trend is a robust plane bent by a robust cubic, the bending limited to the range the
//! known pixels show. Subtracting it first makes the fill exact for any sky linear in the pixel
//! coordinates, nearly so for a smoothly curved one (a gradient seen through a pinhole camera),
//! and lets the fill follow the trend where the region reaches the image border.
//!
//! Solver: full multigrid, then conjugate gradients. The problem is restricted to a pyramid of
//! levels (a coarse cell is known when any of its children is, with their mean value); each
//! level's solution, interpolated, starts two CG iterations on the next finer level, and the
//! finest is iterated until no value moves by more than `STEP_TOLERANCE` of the largest known
//! one. CG is preconditioned by one symmetric V-cycle of a cell-centred multigrid: a forward
//! Gauss-Seidel sweep before the coarse-grid correction and a backward one after, bilinear
//! prolongation and its transpose as restriction, a coarse cell fixed (correction zero) when any
//! of its children is, and the coarsest level relaxed to convergence. The sweeps run in parallel
//! over bands of rows (Gauss-Seidel inside a band, the rows next to other bands taken from before
//! the sweep). All work is confined to the bounding box of the unknown pixels plus a one-pixel
//! ring of known ones.

use rayon::prelude::*;

use super::fit::{MAX_TERMS, PolyBasis, Sample, robust_fit};

/// Most samples the trend is fitted to; the known pixels are sampled on a regular grid.
const MAX_TREND_SAMPLES: usize = 8_192;
/// CG stops when every channel's residual norm is below this fraction of its right-hand side's.
const RELATIVE_TOLERANCE: f64 = 1e-10;
/// CG stops when no value moves by more than this fraction of the largest known value (so the
/// fill is good to about that fraction: 1e-4 of white, or 0.03 code values).
const STEP_TOLERANCE: f32 = 1e-4;
/// Most CG iterations (each one a V-cycle) on the finest level.
const MAX_ITERATIONS: usize = 30;
/// CG iterations on each coarser level of the full multigrid.
const COARSE_ITERATIONS: usize = 2;
/// Levels with fewer cells than this are worked on by one thread.
const PARALLEL_CELLS: usize = 32_768;

type Rgb = [f32; 3];

#[inline(always)]
fn add(a: Rgb, b: Rgb) -> Rgb {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline(always)]
fn scaled(a: Rgb, s: f32) -> Rgb {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// What the solver did, for tests and benches.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct FillReport {
    /// CG iterations run.
    pub iterations: usize,
    /// Largest over the channels of `|r| / |b|` at the end.
    pub relative_residual: f64,
}

/// Returns `values` with every pixel where `unknown` is true replaced by the fill. Unknown values
/// are ignored (they may be anything, NaN included). `clamp_at_zero` clamps filled values at 0.
/// Without `trend` there is no plane: the fill extends the known values flat towards a border
/// the region reaches.
///
/// The caller checks the buffer sizes and that at least one pixel is known.
pub(crate) fn harmonic_fill(
    values: &[Rgb],
    width: usize,
    height: usize,
    unknown: &[bool],
    clamp_at_zero: bool,
    trend: bool,
    smooth_radius: usize,
) -> (Vec<Rgb>, FillReport) {
    debug_assert_eq!(values.len(), width * height);
    debug_assert_eq!(unknown.len(), width * height);
    let mut out = values.to_vec();
    let Some((x0, y0, x1, y1)) = bounding_box(unknown, width, height) else {
        return (out, FillReport::default());
    };
    let trend = trend.then(|| fit_trend(values, width, height, unknown));
    let trend_row = |y: usize| trend.map(|t| t.row(y));
    let trend_at = |row: &Option<TrendRow>, x: usize| row.map_or([0.0; 3], |r| r.at(x));

    // The crop: the unknown pixels' bounding box and a ring of known pixels around it.
    let (x0, y0) = (x0.saturating_sub(1), y0.saturating_sub(1));
    let (x1, y1) = ((x1 + 1).min(width - 1), (y1 + 1).min(height - 1));
    let (crop_width, crop_height) = (x1 - x0 + 1, y1 - y0 + 1);
    let mut fixed = vec![false; crop_width * crop_height];
    let mut departure = vec![[0.0_f32; 3]; crop_width * crop_height];
    fixed
        .par_chunks_mut(crop_width)
        .zip(departure.par_chunks_mut(crop_width))
        .enumerate()
        .for_each(|(cy, (fixed_row, departure_row))| {
            let y = y0 + cy;
            let row = trend_row(y);
            for cx in 0..crop_width {
                let p = y * width + x0 + cx;
                if !unknown[p] {
                    fixed_row[cx] = true;
                    let t = trend_at(&row, x0 + cx);
                    departure_row[cx] = [0, 1, 2].map(|k| values[p][k] - t[k]);
                }
            }
        });

    if smooth_radius > 0 {
        // The boundary values: each known pixel's departure averaged over the known pixels of
        // a window around it (from the whole image, not only the crop), so that the steps of an
        // 8-bit photo's codes do not reach into the fill.
        let departure_at = |p: usize| -> [f64; 3] {
            let (x, y) = (p % width, p / width);
            let t = trend_at(&trend_row(y), x);
            [0, 1, 2].map(|k| f64::from(values[p][k] - t[k]))
        };
        let smoothed = box_mean_of_known(
            width,
            height,
            unknown,
            (x0, y0, x1, y1),
            smooth_radius,
            departure_at,
        );
        for (d, (f, m)) in departure.iter_mut().zip(fixed.iter().zip(&smoothed)) {
            if *f {
                *d = m.map(|v| v as f32);
            }
        }
    }

    // Solve to a precision relative to the data's own scale.
    let scale = values
        .iter()
        .zip(unknown)
        .filter(|(_, u)| !**u)
        .fold(0.0_f32, |m, (v, _)| {
            m.max(v[0].abs()).max(v[1].abs()).max(v[2].abs())
        });
    let step_tolerance = STEP_TOLERANCE * scale.max(f32::MIN_POSITIVE);
    let report = solve_laplace(
        &mut departure,
        &fixed,
        crop_width,
        crop_height,
        step_tolerance,
    );

    out[y0 * width..(y1 + 1) * width]
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(cy, row)| {
            let y = y0 + cy;
            let trend = trend_row(y);
            for cx in 0..crop_width {
                let x = x0 + cx;
                if unknown[y * width + x] {
                    let t = trend_at(&trend, x);
                    let d = departure[cy * crop_width + cx];
                    row[x] = [0, 1, 2].map(|k| {
                        let v = t[k] + d[k];
                        if clamp_at_zero { v.max(0.0) } else { v }
                    });
                }
            }
        });
    (out, report)
}

/// For every pixel of the inclusive box `(x0, y0, x1, y1)`, row major, the mean of `value` over
/// the known pixels of the `(2 radius + 1)^2` window around it (clipped to the image); zero where
/// the window holds none. Summed-area tables over the box grown by `radius`.
fn box_mean_of_known(
    width: usize,
    height: usize,
    unknown: &[bool],
    (x0, y0, x1, y1): (usize, usize, usize, usize),
    radius: usize,
    value: impl Fn(usize) -> [f64; 3],
) -> Vec<[f64; 3]> {
    let (gx0, gy0) = (x0.saturating_sub(radius), y0.saturating_sub(radius));
    let (gx1, gy1) = ((x1 + radius).min(width - 1), (y1 + radius).min(height - 1));
    let (gw, gh) = (gx1 - gx0 + 1, gy1 - gy0 + 1);
    // Tables with a leading row and column of zeros: sum over [0, i) x [0, j).
    let stride = gw + 1;
    let mut sums = vec![[0.0f64; 4]; stride * (gh + 1)];
    for j in 0..gh {
        let mut row = [0.0f64; 4];
        for i in 0..gw {
            let p = (gy0 + j) * width + gx0 + i;
            if !unknown[p] {
                let v = value(p);
                row[0] += v[0];
                row[1] += v[1];
                row[2] += v[2];
                row[3] += 1.0;
            }
            let above = sums[j * stride + i + 1];
            sums[(j + 1) * stride + i + 1] = [0, 1, 2, 3].map(|k| above[k] + row[k]);
        }
    }
    let mut out = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
    for y in y0..=y1 {
        let (ja, jb) = (
            y.saturating_sub(radius) - gy0,
            (y + radius).min(gy1) - gy0 + 1,
        );
        for x in x0..=x1 {
            let (ia, ib) = (
                x.saturating_sub(radius) - gx0,
                (x + radius).min(gx1) - gx0 + 1,
            );
            let total = [0, 1, 2, 3].map(|k| {
                sums[jb * stride + ib][k] - sums[ja * stride + ib][k] - sums[jb * stride + ia][k]
                    + sums[ja * stride + ia][k]
            });
            out.push(if total[3] > 0.0 {
                [
                    total[0] / total[3],
                    total[1] / total[3],
                    total[2] / total[3],
                ]
            } else {
                [0.0; 3]
            });
        }
    }
    out
}

/// A fitted polynomial: its basis and coefficients.
#[derive(Clone, Copy, Debug)]
struct Fitted {
    basis: PolyBasis,
    coefficients: [[f64; MAX_TERMS]; 3],
}

impl Fitted {
    /// The polynomial along row `y` (pixel centres at `+ 0.5`).
    #[inline]
    fn row(&self, y: usize) -> FittedRow {
        FittedRow {
            basis: self.basis,
            powers: self
                .basis
                .row_coefficients(&self.coefficients, y as f64 + 0.5),
        }
    }
}

/// A fitted polynomial restricted to one row: a cubic (at most) in the normalised x.
#[derive(Clone, Copy, Debug)]
struct FittedRow {
    basis: PolyBasis,
    powers: [[f64; 4]; 3],
}

impl FittedRow {
    #[inline]
    fn at(&self, x: usize) -> [f64; 3] {
        let xn = self.basis.normalised_x(x as f64 + 0.5);
        self.powers
            .map(|p| ((p[3] * xn + p[2]) * xn + p[1]) * xn + p[0])
    }
}

/// The trend the fill adds its harmonic part to: a robust plane, bent by a robust cubic within
/// the range of bending the known pixels show (so that it follows a curved sky inside the known
/// region but cannot run away where it is extrapolated far beyond it).
#[derive(Clone, Copy, Debug)]
struct Trend {
    plane: Fitted,
    cubic: Fitted,
    /// Per channel, the least and greatest `cubic - plane` allowed.
    low: [f64; 3],
    high: [f64; 3],
}

impl Trend {
    /// The trend along row `y`.
    #[inline]
    fn row(&self, y: usize) -> TrendRow {
        TrendRow {
            plane: self.plane.row(y),
            cubic: self.cubic.row(y),
            low: self.low,
            high: self.high,
        }
    }
}

/// The trend restricted to one row.
#[derive(Clone, Copy, Debug)]
struct TrendRow {
    plane: FittedRow,
    cubic: FittedRow,
    low: [f64; 3],
    high: [f64; 3],
}

impl TrendRow {
    #[inline]
    fn at(&self, x: usize) -> Rgb {
        let (plane, cubic) = (self.plane.at(x), self.cubic.at(x));
        [0, 1, 2]
            .map(|k| (plane[k] + (cubic[k] - plane[k]).clamp(self.low[k], self.high[k])) as f32)
    }
}

/// The trend through the known pixels (Tukey's biweight, three reweightings, for the plane and
/// for the cubic), or None for no trend at all. The bending allowed is the range seen at the
/// samples, widened by a quarter on each side.
fn fit_trend(values: &[Rgb], width: usize, height: usize, unknown: &[bool]) -> Trend {
    let samples = trend_samples(values, width, height, unknown);
    let fit = |degree: usize| {
        let basis = PolyBasis::new(width, height, degree).centred_on(&samples);
        Fitted {
            basis,
            coefficients: robust_fit(&samples, &basis, 3),
        }
    };
    let (plane, cubic) = (fit(1), fit(3));
    let (mut low, mut high) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for sample in &samples {
        let (x, y) = (f64::from(sample.x), f64::from(sample.y));
        let (p, c) = (
            plane.basis.eval_f64(&plane.coefficients, x, y),
            cubic.basis.eval_f64(&cubic.coefficients, x, y),
        );
        for k in 0..3 {
            low[k] = low[k].min(c[k] - p[k]);
            high[k] = high[k].max(c[k] - p[k]);
        }
    }
    for k in 0..3 {
        let margin = 0.25 * (high[k] - low[k]).max(0.0);
        (low[k], high[k]) = (low[k] - margin, high[k] + margin);
        if !(low[k].is_finite() && high[k].is_finite() && low[k] <= high[k]) {
            (low[k], high[k]) = (0.0, 0.0);
        }
    }
    Trend {
        plane,
        cubic,
        low,
        high,
    }
}

/// Inclusive bounding box `(x0, y0, x1, y1)` of the true pixels, or None when there are none.
fn bounding_box(
    mask: &[bool],
    width: usize,
    height: usize,
) -> Option<(usize, usize, usize, usize)> {
    let mut bounds: Option<(usize, usize, usize, usize)> = None;
    for y in 0..height {
        let row = &mask[y * width..(y + 1) * width];
        let Some(first) = row.iter().position(|&m| m) else {
            continue;
        };
        let last = row.iter().rposition(|&m| m).unwrap_or(first);
        bounds = Some(match bounds {
            None => (first, y, last, y),
            Some((bx0, by0, bx1, _)) => (bx0.min(first), by0, bx1.max(last), y),
        });
    }
    bounds
}

/// Known pixels on a regular grid coarse enough to give at most about
/// [`MAX_TREND_SAMPLES`]; all known pixels when the grid catches too few of them.
fn trend_samples(values: &[Rgb], width: usize, height: usize, unknown: &[bool]) -> Vec<Sample> {
    let collect = |step: usize| -> Vec<Sample> {
        let mut samples = Vec::new();
        for y in (step / 2..height).step_by(step) {
            for x in (step / 2..width).step_by(step) {
                let p = y * width + x;
                if !unknown[p] {
                    samples.push(Sample {
                        x: x as f32 + 0.5,
                        y: y as f32 + 0.5,
                        value: values[p],
                        prior: 1.0,
                    });
                }
            }
        }
        samples
    };
    let n_pixels = width * height;
    let step = ((n_pixels as f64 / MAX_TREND_SAMPLES as f64).sqrt().ceil() as usize).max(1);
    let samples = collect(step);
    if step > 1 && samples.len() < 256 {
        collect(1)
    } else {
        samples
    }
}

/// One level of the multigrid hierarchy. Vectors on a level hold zero at its fixed cells.
struct Level {
    width: usize,
    height: usize,
    /// Cells whose value is held at zero (the known pixels on the finest level).
    fixed: Vec<bool>,
    /// The level's correction (coarser levels only; the finest level's lives with the caller).
    u: Vec<Rgb>,
    /// The level's right-hand side (coarser levels only).
    f: Vec<Rgb>,
    /// Residual scratch.
    scratch: Vec<Rgb>,
    /// Restriction scratch: the residual restricted along x only (coarse width x this height).
    half_restricted: Vec<Rgb>,
}

impl Level {
    fn new(width: usize, height: usize, fixed: Vec<bool>) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            fixed,
            u: vec![[0.0; 3]; n],
            f: vec![[0.0; 3]; n],
            scratch: vec![[0.0; 3]; n],
            half_restricted: Vec::new(),
        }
    }

    /// The next coarser level, half the size rounded up, or None when it would have no free cell.
    /// A coarse cell is fixed when any child is: the coarse boundary lies a little inside the
    /// fine one, which keeps every coarse problem well posed (a level without fixed cells would
    /// be singular).
    fn coarser(&self) -> Option<Self> {
        let (width, height) = (self.width.div_ceil(2), self.height.div_ceil(2));
        let mut fixed = vec![false; width * height];
        for y in 0..self.height {
            for x in 0..self.width {
                if self.fixed[y * self.width + x] {
                    fixed[(y / 2) * width + x / 2] = true;
                }
            }
        }
        fixed
            .iter()
            .any(|&f| !f)
            .then(|| Self::new(width, height, fixed))
    }

    fn is_parallel(&self) -> bool {
        self.width * self.height >= PARALLEL_CELLS
    }

    /// Rows per parallel task for row-wise passes.
    fn rows_per_task(&self) -> usize {
        if self.is_parallel() {
            (8_192 / self.width.max(1)).max(1)
        } else {
            self.height.max(1)
        }
    }
}

/// `A v` at free cell `(x, y)`: `degree * v_p - sum of the in-image neighbours' v_q` (fixed
/// neighbours hold zero).
#[inline(always)]
fn laplacian_at(v: &[Rgb], width: usize, height: usize, x: usize, y: usize) -> Rgb {
    let p = y * width + x;
    let mut sum = [0.0_f32; 3];
    let mut degree = 0.0_f32;
    if x > 0 {
        sum = add(sum, v[p - 1]);
        degree += 1.0;
    }
    if x + 1 < width {
        sum = add(sum, v[p + 1]);
        degree += 1.0;
    }
    if y > 0 {
        sum = add(sum, v[p - width]);
        degree += 1.0;
    }
    if y + 1 < height {
        sum = add(sum, v[p + width]);
        degree += 1.0;
    }
    let centre = v[p];
    [
        degree * centre[0] - sum[0],
        degree * centre[1] - sum[1],
        degree * centre[2] - sum[2],
    ]
}

/// How a Gauss-Seidel sweep runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Sweep {
    /// Rows and columns increasing.
    Forward,
    /// Rows and columns decreasing.
    Backward,
    /// Forward from `u = 0`: whatever `u` holds is ignored (cells not yet visited count as zero)
    /// and every cell is written, which saves clearing `u` first.
    ForwardFromZero,
}

/// The row above and the row below a band of rows, as they were before a sweep (None at the
/// image border).
type GhostRows = (Option<Vec<Rgb>>, Option<Vec<Rgb>>);

/// One Gauss-Seidel sweep for `A u = f`. Runs in parallel over bands of rows; the rows just
/// outside a band are read from before the sweep.
fn sweep(
    fixed: &[bool],
    width: usize,
    height: usize,
    u: &mut [Rgb],
    f: &[Rgb],
    order: Sweep,
    parallel: bool,
) {
    let forward = order != Sweep::Backward;
    let from_zero = order == Sweep::ForwardFromZero;
    let n_bands = if parallel {
        (rayon::current_num_threads() * 2).min(height)
    } else {
        1
    };
    let band_rows = height.div_ceil(n_bands.max(1));
    // The ghost rows: the row above and the row below each band, before the sweep.
    let ghosts: Vec<GhostRows> = (0..height.div_ceil(band_rows))
        .map(|b| {
            let first = b * band_rows;
            let last = ((b + 1) * band_rows).min(height) - 1;
            let above =
                (first > 0 && !from_zero).then(|| u[(first - 1) * width..first * width].to_vec());
            let below = (last + 1 < height && !from_zero)
                .then(|| u[(last + 1) * width..(last + 2) * width].to_vec());
            (above, below)
        })
        .collect();
    let work = |(b, band): (usize, &mut [Rgb])| {
        let (above, below) = &ghosts[b];
        let first_row = b * band_rows;
        let rows = band.len() / width;
        let mut relax_row = |r: usize| {
            let y = first_row + r;
            for column in 0..width {
                let x = if forward { column } else { width - 1 - column };
                let p = y * width + x;
                let i = r * width + x;
                if fixed[p] {
                    if from_zero {
                        band[i] = [0.0; 3];
                    }
                    continue;
                }
                // The degree counts every in-image neighbour; in a sweep from zero the ones not
                // yet visited (right, below, and the rows outside the band) add nothing.
                let mut sum = f[p];
                let mut degree = 0.0_f32;
                if x > 0 {
                    sum = add(sum, band[i - 1]);
                    degree += 1.0;
                }
                if x + 1 < width {
                    if !from_zero {
                        sum = add(sum, band[i + 1]);
                    }
                    degree += 1.0;
                }
                if r > 0 {
                    sum = add(sum, band[i - width]);
                    degree += 1.0;
                } else if y > 0 {
                    if let Some(row) = above {
                        sum = add(sum, row[x]);
                    }
                    degree += 1.0;
                }
                if r + 1 < rows {
                    if !from_zero {
                        sum = add(sum, band[i + width]);
                    }
                    degree += 1.0;
                } else if y + 1 < height {
                    if let Some(row) = below {
                        sum = add(sum, row[x]);
                    }
                    degree += 1.0;
                }
                band[i] = scaled(sum, 1.0 / degree);
            }
        };
        if forward {
            (0..rows).for_each(&mut relax_row);
        } else {
            (0..rows).rev().for_each(&mut relax_row);
        }
    };
    if parallel {
        u.par_chunks_mut(band_rows * width)
            .enumerate()
            .for_each(work);
    } else {
        u.chunks_mut(band_rows * width).enumerate().for_each(work);
    }
}

/// `out = f - A u` at free cells, zero at fixed ones.
fn residual(level: &Level, u: &[Rgb], f: &[Rgb], out: &mut [Rgb]) {
    let (width, height) = (level.width, level.height);
    let fixed = &level.fixed;
    out.par_chunks_mut(width)
        .with_min_len(level.rows_per_task())
        .enumerate()
        .for_each(|(y, row)| {
            for (x, r) in row.iter_mut().enumerate() {
                let p = y * width + x;
                *r = if fixed[p] {
                    [0.0; 3]
                } else {
                    let a = laplacian_at(u, width, height, x, y);
                    [f[p][0] - a[0], f[p][1] - a[1], f[p][2] - a[2]]
                };
            }
        });
}

/// `out = A v` at free cells, zero at fixed ones; returns the per-channel `v . A v`.
fn apply(level: &Level, v: &[Rgb], out: &mut [Rgb]) -> [f64; 3] {
    let (width, height) = (level.width, level.height);
    let fixed = &level.fixed;
    out.par_chunks_mut(width)
        .with_min_len(level.rows_per_task())
        .enumerate()
        .map(|(y, row)| {
            let mut product = [0.0_f64; 3];
            for (x, a) in row.iter_mut().enumerate() {
                let p = y * width + x;
                *a = if fixed[p] {
                    [0.0; 3]
                } else {
                    laplacian_at(v, width, height, x, y)
                };
                for k in 0..3 {
                    product[k] += f64::from(v[p][k]) * f64::from(a[k]);
                }
            }
            product
        })
        .reduce(|| [0.0; 3], add_f64)
}

/// Bilinear (cell-centred) interpolation taps along one axis for fine index `i`: the two coarse
/// indices and their weights, clamped at the border.
#[inline]
fn prolongation_taps(i: usize, coarse_len: usize) -> [(usize, f32); 2] {
    let centre = i / 2;
    let other = if i.is_multiple_of(2) {
        centre.saturating_sub(1)
    } else {
        (centre + 1).min(coarse_len - 1)
    };
    [(centre, 0.75), (other, 0.25)]
}

/// For every coarse index, the fine indices that interpolate from it and their weights: the
/// rows of `P^T` along one axis (at most four entries each).
fn restriction_taps(fine_len: usize, coarse_len: usize) -> Vec<[(usize, f32); 4]> {
    let mut taps = vec![[(0_usize, 0.0_f32); 4]; coarse_len];
    let mut counts = vec![0_usize; coarse_len];
    for i in 0..fine_len {
        for (c, w) in prolongation_taps(i, coarse_len) {
            // Both taps of a border cell may name the same coarse cell: merge them.
            let entries = &mut taps[c][..counts[c]];
            if let Some(entry) = entries.iter_mut().find(|(fine, _)| *fine == i) {
                entry.1 += w;
            } else {
                taps[c][counts[c]] = (i, w);
                counts[c] += 1;
            }
        }
    }
    taps
}

/// `coarse.f = P^T r`, the transpose of the bilinear prolongation, separably: along x, then y.
fn restrict(fine: &mut Level, coarse: &mut Level) {
    let (fine_width, fine_height) = (fine.width, fine.height);
    let (coarse_width, coarse_height) = (coarse.width, coarse.height);
    let taps_x = restriction_taps(fine_width, coarse_width);
    let taps_y = restriction_taps(fine_height, coarse_height);
    let residual = &fine.scratch;
    fine.half_restricted
        .resize(coarse_width * fine_height, [0.0; 3]);
    let rows = fine.rows_per_task();
    fine.half_restricted
        .par_chunks_mut(coarse_width)
        .with_min_len(rows)
        .enumerate()
        .for_each(|(y, row)| {
            let fine_row = &residual[y * fine_width..(y + 1) * fine_width];
            for (out, taps) in row.iter_mut().zip(&taps_x) {
                let mut sum = [0.0_f32; 3];
                for &(x, w) in taps {
                    sum = add(sum, scaled(fine_row[x], w));
                }
                *out = sum;
            }
        });
    let half = &fine.half_restricted;
    let coarse_fixed = &coarse.fixed;
    let coarse_rows = coarse.rows_per_task();
    coarse
        .f
        .par_chunks_mut(coarse_width)
        .with_min_len(coarse_rows)
        .enumerate()
        .for_each(|(cy, row)| {
            for (cx, out) in row.iter_mut().enumerate() {
                if coarse_fixed[cy * coarse_width + cx] {
                    *out = [0.0; 3];
                    continue;
                }
                let mut sum = [0.0_f32; 3];
                for &(y, w) in &taps_y[cy] {
                    sum = add(sum, scaled(half[y * coarse_width + cx], w));
                }
                *out = sum;
            }
        });
}

/// `u += P e` at the free cells of `fine`, `P` the bilinear prolongation.
fn prolong_and_correct(fine: &Level, u: &mut [Rgb], coarse: &Level) {
    let width = fine.width;
    let (coarse_u, coarse_width, coarse_height) = (&coarse.u, coarse.width, coarse.height);
    let taps_x: Vec<[(usize, f32); 2]> = (0..width)
        .map(|x| prolongation_taps(x, coarse_width))
        .collect();
    let fixed = &fine.fixed;
    u.par_chunks_mut(width)
        .with_min_len(fine.rows_per_task())
        .enumerate()
        .for_each(|(y, row)| {
            let [(y0, wy0), (y1, wy1)] = prolongation_taps(y, coarse_height);
            let (row0, row1) = (
                &coarse_u[y0 * coarse_width..],
                &coarse_u[y1 * coarse_width..],
            );
            for (x, value) in row.iter_mut().enumerate() {
                if fixed[y * width + x] {
                    continue;
                }
                let [(x0, wx0), (x1, wx1)] = taps_x[x];
                let top = add(scaled(row0[x0], wx0), scaled(row0[x1], wx1));
                let bottom = add(scaled(row1[x0], wx0), scaled(row1[x1], wx1));
                *value = add(*value, add(scaled(top, wy0), scaled(bottom, wy1)));
            }
        });
}

/// One symmetric V-cycle for `A u = f` on `level`, from `u = 0`, recursing into `coarser`.
/// `u` and `f` are passed in, so that the finest level's vectors can live with the caller.
fn v_cycle(level: &mut Level, coarser: &mut [Level], u: &mut [Rgb], f: &[Rgb]) {
    let (width, height, parallel) = (level.width, level.height, level.is_parallel());
    sweep(
        &level.fixed,
        width,
        height,
        u,
        f,
        Sweep::ForwardFromZero,
        parallel,
    );
    let Some((coarse, rest)) = coarser.split_first_mut() else {
        // The coarsest level is small: symmetric sweeps to convergence.
        sweep(&level.fixed, width, height, u, f, Sweep::Backward, parallel);
        let pairs = (4 * (width + height) + 20).min(2_000);
        for _ in 1..pairs {
            sweep(&level.fixed, width, height, u, f, Sweep::Forward, parallel);
            sweep(&level.fixed, width, height, u, f, Sweep::Backward, parallel);
        }
        return;
    };
    let mut scratch = std::mem::take(&mut level.scratch);
    residual(level, u, f, &mut scratch);
    level.scratch = scratch;
    restrict(level, coarse);
    let (mut coarse_u, coarse_f) = (std::mem::take(&mut coarse.u), std::mem::take(&mut coarse.f));
    v_cycle(coarse, rest, &mut coarse_u, &coarse_f);
    coarse.u = coarse_u;
    coarse.f = coarse_f;
    prolong_and_correct(level, u, coarse);
    sweep(&level.fixed, width, height, u, f, Sweep::Backward, parallel);
}

/// Per-channel dot product of two vectors, summed in f64.
fn dot(a: &[Rgb], b: &[Rgb]) -> [f64; 3] {
    a.par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(a, b)| {
            let mut sum = [0.0_f64; 3];
            for (x, y) in a.iter().zip(b) {
                for k in 0..3 {
                    sum[k] += f64::from(x[k]) * f64::from(y[k]);
                }
            }
            sum
        })
        .reduce(|| [0.0; 3], add_f64)
}

#[inline]
fn add_f64(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Elements per parallel task of the vector operations.
const CHUNK: usize = 16_384;

/// `b`: for every free cell, the sum of its fixed neighbours' `values` (the Dirichlet data of
/// `A x = b`).
fn dirichlet_rhs(level: &Level, values: &[Rgb]) -> Vec<Rgb> {
    let (width, height) = (level.width, level.height);
    let fixed = &level.fixed;
    let mut b = vec![[0.0_f32; 3]; width * height];
    b.par_chunks_mut(width)
        .with_min_len(level.rows_per_task())
        .enumerate()
        .for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let p = y * width + x;
                if fixed[p] {
                    continue;
                }
                let mut sum = [0.0_f32; 3];
                if x > 0 && fixed[p - 1] {
                    sum = add(sum, values[p - 1]);
                }
                if x + 1 < width && fixed[p + 1] {
                    sum = add(sum, values[p + 1]);
                }
                if y > 0 && fixed[p - width] {
                    sum = add(sum, values[p - width]);
                }
                if y + 1 < height && fixed[p + width] {
                    sum = add(sum, values[p + width]);
                }
                *out = sum;
            }
        });
    b
}

/// Conjugate gradients for `A x = b` on `levels[0]`, preconditioned by a V-cycle over `levels`,
/// from the `x` given (zero at fixed cells). Stops after `max_iterations`, or when the largest
/// step falls below `step_tolerance`, or the residual below `RELATIVE_TOLERANCE` of `b`.
/// Returns the iterations run and the final relative residual.
fn conjugate_gradients(
    levels: &mut [Level],
    x: &mut [Rgb],
    b: &[Rgb],
    max_iterations: usize,
    step_tolerance: f32,
) -> (usize, f64) {
    let (finest, coarser) = levels.split_first_mut().expect("one level");
    let n = finest.width * finest.height;
    let b_norm = dot(b, b).map(f64::sqrt);
    let relative = |r_squared: [f64; 3]| {
        (0..3)
            .map(|k| {
                if b_norm[k] > 0.0 {
                    r_squared[k].sqrt() / b_norm[k]
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max)
    };
    let mut r = vec![[0.0_f32; 3]; n];
    residual(finest, x, b, &mut r);
    let mut worst = relative(dot(&r, &r));
    if worst <= RELATIVE_TOLERANCE || max_iterations == 0 {
        return (0, worst);
    }
    let mut z = vec![[0.0_f32; 3]; n];
    v_cycle(finest, coarser, &mut z, &r);
    let mut direction = z.clone();
    let mut rz = dot(&r, &z);
    let mut q = vec![[0.0_f32; 3]; n];
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        // q = A p, and p . q.
        let pq = apply(finest, &direction, &mut q);
        let alpha = [0, 1, 2].map(|k| {
            if pq[k] > 0.0 {
                (rz[k] / pq[k]) as f32
            } else {
                0.0
            }
        });
        // x += alpha p, r -= alpha q, with |r|^2 and the largest step.
        let (r_squared, step) = x
            .par_chunks_mut(CHUNK)
            .zip(r.par_chunks_mut(CHUNK))
            .zip(direction.par_chunks(CHUNK).zip(q.par_chunks(CHUNK)))
            .map(|((x, r), (p, q))| {
                let mut r_squared = [0.0_f64; 3];
                let mut step = 0.0_f32;
                for (((x, r), p), q) in x.iter_mut().zip(r.iter_mut()).zip(p).zip(q) {
                    for k in 0..3 {
                        let delta = alpha[k] * p[k];
                        x[k] += delta;
                        r[k] -= alpha[k] * q[k];
                        r_squared[k] += f64::from(r[k]) * f64::from(r[k]);
                        step = step.max(delta.abs());
                    }
                }
                (r_squared, step)
            })
            .reduce(|| ([0.0; 3], 0.0), |a, b| (add_f64(a.0, b.0), a.1.max(b.1)));
        worst = relative(r_squared);
        if worst <= RELATIVE_TOLERANCE || step <= step_tolerance || iterations == max_iterations {
            break;
        }
        v_cycle(finest, coarser, &mut z, &r);
        let rz_new = dot(&r, &z);
        let beta = [0, 1, 2].map(|k| {
            if rz[k] > 0.0 {
                (rz_new[k] / rz[k]) as f32
            } else {
                0.0
            }
        });
        rz = rz_new;
        direction
            .par_chunks_mut(CHUNK)
            .zip(z.par_chunks(CHUNK))
            .for_each(|(p, z)| {
                for (p, z) in p.iter_mut().zip(z) {
                    *p = add(*z, [beta[0] * p[0], beta[1] * p[1], beta[2] * p[2]]);
                }
            });
    }
    (iterations, worst)
}

/// Solves the Laplace equation for the free cells of `u`; the fixed cells hold the known values.
/// Only the free cells of `u` are meaningful on return.
///
/// Full multigrid: the problem is restricted to every level (a coarse cell is known when any
/// child is, with their mean value), solved on the coarsest, and each solution, interpolated,
/// starts a few CG iterations on the next finer level; the finest is iterated to convergence.
fn solve_laplace(
    u: &mut [Rgb],
    fixed: &[bool],
    width: usize,
    height: usize,
    step_tolerance: f32,
) -> FillReport {
    let mut levels = vec![Level::new(width, height, fixed.to_vec())];
    while let Some(last) = levels.last()
        && last.width.min(last.height) > 2
        && let Some(coarser) = last.coarser()
    {
        levels.push(coarser);
    }
    let n_levels = levels.len();
    // The known values of every coarser level: the mean of the known children.
    let mut known: Vec<Vec<Rgb>> = Vec::with_capacity(n_levels);
    for l in 1..n_levels {
        let fine_values: &[Rgb] = if l == 1 { u } else { &known[l - 2] };
        let (fine, coarse) = (&levels[l - 1], &levels[l]);
        let mut sums = vec![[0.0_f32; 4]; coarse.width * coarse.height];
        for y in 0..fine.height {
            for x in 0..fine.width {
                let p = y * fine.width + x;
                if fine.fixed[p] {
                    let s = &mut sums[(y / 2) * coarse.width + x / 2];
                    let v = fine_values[p];
                    *s = [s[0] + v[0], s[1] + v[1], s[2] + v[2], s[3] + 1.0];
                }
            }
        }
        known.push(
            sums.iter()
                .map(|s| {
                    if s[3] > 0.0 {
                        [s[0] / s[3], s[1] / s[3], s[2] / s[3]]
                    } else {
                        [0.0; 3]
                    }
                })
                .collect(),
        );
    }
    let mut report = FillReport::default();
    // The solution of the level above (free and known cells), interpolated to start each level.
    let mut coarse_solution: Option<Vec<Rgb>> = None;
    for l in (0..n_levels).rev() {
        let (width, height) = (levels[l].width, levels[l].height);
        let values: Vec<Rgb> = if l == 0 {
            Vec::new()
        } else {
            known[l - 1].clone()
        };
        let values: &[Rgb] = if l == 0 { u } else { &values };
        let b = dirichlet_rhs(&levels[l], values);
        let mut x = vec![[0.0_f32; 3]; width * height];
        if let Some(coarse_values) = &coarse_solution {
            let coarse = &levels[l + 1];
            let taps_x: Vec<[(usize, f32); 2]> = (0..width)
                .map(|cx| prolongation_taps(cx, coarse.width))
                .collect();
            let fixed = &levels[l].fixed;
            x.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
                let [(y0, wy0), (y1, wy1)] = prolongation_taps(y, coarse.height);
                let (row0, row1) = (
                    &coarse_values[y0 * coarse.width..],
                    &coarse_values[y1 * coarse.width..],
                );
                for (cx, value) in row.iter_mut().enumerate() {
                    if fixed[y * width + cx] {
                        continue;
                    }
                    let [(x0, wx0), (x1, wx1)] = taps_x[cx];
                    let top = add(scaled(row0[x0], wx0), scaled(row0[x1], wx1));
                    let bottom = add(scaled(row1[x0], wx0), scaled(row1[x1], wx1));
                    *value = add(scaled(top, wy0), scaled(bottom, wy1));
                }
            });
        }
        let max_iterations = if l == 0 {
            MAX_ITERATIONS
        } else {
            COARSE_ITERATIONS
        };
        let (iterations, relative_residual) =
            conjugate_gradients(&mut levels[l..], &mut x, &b, max_iterations, step_tolerance);
        if l == 0 {
            report.iterations = iterations;
            report.relative_residual = relative_residual;
            for ((u, x), &f) in u.iter_mut().zip(&x).zip(fixed) {
                if !f {
                    *u = *x;
                }
            }
        } else {
            // The full solution of this level: x at free cells, the known values elsewhere.
            let fixed = &levels[l].fixed;
            for ((x, v), &f) in x.iter_mut().zip(values).zip(fixed) {
                if f {
                    *x = *v;
                }
            }
            coarse_solution = Some(x);
        }
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An exactly harmonic function of the discrete 5-point Laplacian that no cubic trend
    /// captures: `cosh(a x) cos(b y)` with `cosh(a) + cos(b) = 2`, so that the neighbours' sum is
    /// `(2 cosh(a) + 2 cos(b)) u = 4 u`; one period of the cosine across `size`, plus a harmonic
    /// polynomial. The fill of an interior hole must reproduce it.
    fn harmonic(x: usize, y: usize, size: usize) -> f32 {
        let b = std::f64::consts::TAU / size as f64;
        let a = (2.0 - b.cos()).acosh();
        let (xc, yc) = (x as f64 - 0.4 * size as f64, y as f64 - 0.3 * size as f64);
        let (xn, yn) = (xc / size as f64, yc / size as f64);
        let wave = 0.05 * (a * xc).cosh() * (b * yc).cos();
        (0.4 + wave + 0.3 * (xn * xn - yn * yn) + 0.2 * xn * yn) as f32
    }

    /// Solves for an ellipse-shaped hole in `harmonic` (the multigrid alone, no trend): the
    /// largest error and the CG iterations on the finest level.
    fn solve_ellipse(width: usize, height: usize, rx: f64, ry: f64) -> (f32, FillReport) {
        let mut values = vec![[0.0_f32; 3]; width * height];
        let mut fixed = vec![true; width * height];
        for y in 0..height {
            for x in 0..width {
                let p = y * width + x;
                values[p] = [harmonic(x, y, width), 0.5 * harmonic(y, x, width), 0.3];
                let dx = (x as f64 - 0.5 * width as f64) / rx;
                let dy = (y as f64 - 0.5 * height as f64) / ry;
                fixed[p] = dx * dx + dy * dy >= 1.0;
            }
        }
        let mut solution = values.clone();
        for (value, &f) in solution.iter_mut().zip(&fixed) {
            if !f {
                *value = [0.0; 3];
            }
        }
        let report = solve_laplace(&mut solution, &fixed, width, height, 1e-6);
        let error = solution
            .iter()
            .zip(&values)
            .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0_f32, f32::max))
            .fold(0.0, f32::max);
        (error, report)
    }

    #[test]
    fn discrete_harmonic_functions_are_reproduced_in_big_holes() {
        for (width, height, rx, ry) in [(96, 64, 40.0, 25.0), (400, 300, 190.0, 140.0)] {
            let (error, report) = solve_ellipse(width, height, rx, ry);
            assert!(
                error < 2e-5,
                "{width} x {height}: error {error:e}, {report:?}"
            );
            assert!(report.iterations <= 12, "{report:?}");
        }
    }

    /// Over-relaxed Gauss-Seidel run to convergence: the reference solution of a small problem
    /// (one channel), with the same reflecting border.
    fn reference(values: &[Rgb], fixed: &[bool], width: usize, height: usize) -> Vec<f64> {
        let mut u: Vec<f64> = values
            .iter()
            .zip(fixed)
            .map(|(v, &f)| if f { f64::from(v[0]) } else { 0.0 })
            .collect();
        for _ in 0..20_000 {
            for y in 0..height {
                for x in 0..width {
                    let p = y * width + x;
                    if fixed[p] {
                        continue;
                    }
                    let (mut sum, mut count) = (0.0, 0.0);
                    for (inside, q) in [
                        (x > 0, p.wrapping_sub(1)),
                        (x + 1 < width, p + 1),
                        (y > 0, p.wrapping_sub(width)),
                        (y + 1 < height, p + width),
                    ] {
                        if inside {
                            sum += u[q];
                            count += 1.0;
                        }
                    }
                    u[p] += 1.9 * (sum / count - u[p]);
                }
            }
        }
        u
    }

    #[test]
    fn multigrid_matches_converged_gauss_seidel_with_the_region_on_the_border() {
        let (width, height) = (70, 50);
        let mut values = vec![[0.0_f32; 3]; width * height];
        let mut fixed = vec![true; width * height];
        for y in 0..height {
            for x in 0..width {
                let p = y * width + x;
                // Not harmonic, and a region that reaches the right and bottom borders.
                let v = ((x as f32 * 0.13).sin() + (y as f32 * 0.07).cos() * 0.5) * 0.1 + 0.5;
                values[p] = [v, 0.5 * v, 0.25];
                let (dx, dy) = (x as f32 - 45.0, y as f32 - 22.0);
                fixed[p] = !(dx * dx / 600.0 + dy * dy / 200.0 < 1.0 || (x > 60 && y > 30));
            }
        }
        let expected = reference(&values, &fixed, width, height);
        let mut solution = values.clone();
        let report = solve_laplace(&mut solution, &fixed, width, height, 1e-7);
        let error = solution
            .iter()
            .zip(&expected)
            .map(|(a, b)| (f64::from(a[0]) - b).abs())
            .fold(0.0, f64::max);
        assert!(error < 2e-6, "error {error:e} after {report:?}");
    }
}
