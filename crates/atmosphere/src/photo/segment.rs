//! The segmentation behind [`super::cloud_mask`]; the method is described there.

use rayon::prelude::*;

use super::fill::harmonic_fill;
use super::morph::{dilate, small_components, small_holes};
use super::srgb::decode_table;
use super::{MaskConfig, PixelClass};

/// A photo bigger than this goes through the rounds reduced by a power of two ...
const MAX_ROUND_PIXELS: usize = 400_000;
/// ... and then through this many rounds at full size.
const FULL_SIZE_ROUNDS: usize = 1;
/// A photo is overcast when the chroma of its cloud's least colourful quarter is at least this
/// fraction of its sky's median chroma.
const OVERCAST_CHROMA_RATIO: f32 = 0.65;
/// The rounds stop when fewer than this fraction of the usable pixels change class.
const SETTLED_FRACTION: f64 = 1e-3;
/// Cross-validation of the sky model: side, in cells, of the blocks left out ...
const HOLDOUT_BLOCK: usize = 4;
/// ... and the fewest cells left out for the cross-validation to count.
const MIN_HOLDOUT_CELLS: usize = 32;
/// The most the sky model's own (cross-validated) error may add to the noise, in code values.
const MAX_MODEL_SIGMA: f32 = 3.0;
/// Fraction of a model cell's pixels that must be sky for the cell to count as known sky.
const KNOWN_CELL_FRACTION: f32 = 0.75;
/// Bins a code value is split into by the residual histograms (for their medians).
const BINS_PER_CODE: f32 = 32.0;
/// Largest absolute residual, in code values, the histograms resolve.
const HISTOGRAM_RANGE: f32 = 64.0;
/// Ground detection: a column's part below a horizon that starts no band must be this much
/// ground-like ...
const GROUND_FRACTION: f32 = 0.6;
/// ... and below a band this much, unless the bottom of the column is ground-like.
const BAND_GROUND_FRACTION: f32 = 0.25;
/// Ground detection: a cell darker than this fraction of the bright reference is ground-like.
const DARK_FRACTION: f32 = 0.04;
/// Ground detection: a cell whose pixels differ from their neighbours' mean by more than this
/// many code values on average is rough (gravel, grass, foliage, ripples) ...
const ROUGH_TEXTURE: f32 = 6.0;
/// ... and ground-like unless it is brighter than this fraction of the reference (a cloud).
const ROUGH_MAX_LUMINANCE: f32 = 0.4;
/// Ground detection: half the width, in cells, of the running median that smooths the horizon.
const HORIZON_MEDIAN_HALF_WIDTH: usize = 3;

/// Row-major code values as f32, with the image size and the model cell size.
struct Photo<'a> {
    codes: &'a [[u8; 3]],
    width: usize,
    height: usize,
    cell: usize,
    cells_x: usize,
    cells_y: usize,
}

impl<'a> Photo<'a> {
    fn new(codes: &'a [[u8; 3]], width: usize, height: usize, cell: usize) -> Self {
        Self {
            codes,
            width,
            height,
            cell,
            cells_x: width.div_ceil(cell),
            cells_y: height.div_ceil(cell),
        }
    }

    /// The pixels of cell `(cx, cy)` as ranges of x and y.
    fn cell_ranges(
        &self,
        cx: usize,
        cy: usize,
    ) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let x0 = cx * self.cell;
        let y0 = cy * self.cell;
        (
            x0..(x0 + self.cell).min(self.width),
            y0..(y0 + self.cell).min(self.height),
        )
    }

    /// The bilinear interpolation taps between cell centres along one axis, for every pixel
    /// index: the two cells and the weight of the second, clamped at the border.
    fn taps(&self, len: usize, cells: usize) -> Vec<(usize, usize, f32)> {
        let inv_cell = 1.0 / self.cell as f32;
        (0..len)
            .map(|i| {
                let f = ((i as f32 + 0.5) * inv_cell - 0.5).clamp(0.0, (cells - 1) as f32);
                let i0 = f.floor() as usize;
                (i0, (i0 + 1).min(cells - 1), f - i0 as f32)
            })
            .collect()
    }

    /// The sky model (a coarse image, one colour in code values per cell) at every pixel of a
    /// row whose vertical tap is `tap_y`, bilinear between cell centres, written to `out`.
    fn model_row(
        &self,
        model: &[[f32; 3]],
        taps_x: &[(usize, usize, f32)],
        tap_y: (usize, usize, f32),
        out: &mut [[f32; 3]],
    ) {
        let w = self.cells_x;
        let (y0, y1, ty) = tap_y;
        let (upper, lower) = (&model[y0 * w..(y0 + 1) * w], &model[y1 * w..(y1 + 1) * w]);
        for (value, &(x0, x1, tx)) in out.iter_mut().zip(taps_x) {
            let (a, b, c, d) = (upper[x0], upper[x1], lower[x0], lower[x1]);
            *value = [0, 1, 2].map(|k| {
                let top = a[k] + (b[k] - a[k]) * tx;
                let bottom = c[k] + (d[k] - c[k]) * tx;
                top + (bottom - top) * ty
            });
        }
    }
}

/// Saturation `(max - min) / max` of a colour (0 for black).
#[inline]
fn saturation(c: [f32; 3]) -> f32 {
    let max = c[0].max(c[1]).max(c[2]);
    let min = c[0].min(c[1]).min(c[2]);
    if max > 0.0 { (max - min) / max } else { 0.0 }
}

/// Chroma `max - min` of a colour, in code values. Unlike saturation it is small for dark
/// colours, so a dark blue-grey cloud base does not look like clear sky.
#[inline]
fn chroma(c: [f32; 3]) -> f32 {
    c[0].max(c[1]).max(c[2]) - c[0].min(c[1]).min(c[2])
}

#[inline]
fn as_f32(code: [u8; 3]) -> [f32; 3] {
    code.map(f32::from)
}

/// Vegetation (or soil) colour: green above blue, green not far below red, and not bright.
/// Skies and clouds have blue at least as high as green unless they are lit red-orange by a low
/// sun, and then red is well above green.
#[inline]
fn looks_like_vegetation(c: [f32; 3]) -> bool {
    c[1] > c[2] + 12.0 && c[1] + 10.0 >= c[0] && c[0].max(c[1]).max(c[2]) <= 190.0
}

/// Otsu's threshold of values in `[0, 1]` from their 256-bin histogram: the bin boundary that
/// maximises the between-class variance. None when all values fall in one bin.
fn otsu_threshold(histogram: &[u64; 256]) -> Option<f32> {
    let total: u64 = histogram.iter().sum();
    let occupied = histogram.iter().filter(|&&n| n > 0).count();
    if total == 0 || occupied < 2 {
        return None;
    }
    let sum_all: f64 = histogram
        .iter()
        .enumerate()
        .map(|(i, &n)| i as f64 * n as f64)
        .sum();
    let (mut below, mut sum_below) = (0.0_f64, 0.0_f64);
    let mut best = (0.0_f64, 0_usize);
    for (i, &n) in histogram.iter().enumerate().take(255) {
        below += n as f64;
        sum_below += i as f64 * n as f64;
        let above = total as f64 - below;
        if below == 0.0 || above == 0.0 {
            continue;
        }
        let mean_below = sum_below / below;
        let mean_above = (sum_all - sum_below) / above;
        let between = below * above * (mean_below - mean_above).powi(2);
        if between > best.0 {
            best = (between, i);
        }
    }
    Some((best.1 as f32 + 1.0) / 256.0)
}

/// Median of the values a histogram of `BINS_PER_CODE` bins per code value counts.
fn histogram_median(histogram: &[u64]) -> f32 {
    let total: u64 = histogram.iter().sum();
    if total == 0 {
        return 0.0;
    }
    let half = total.div_ceil(2);
    let mut seen = 0;
    for (bin, &n) in histogram.iter().enumerate() {
        seen += n;
        if seen >= half {
            return (bin as f32 + 0.5) / BINS_PER_CODE;
        }
    }
    HISTOGRAM_RANGE
}

/// The pixels that are neither sky nor cloud: ground below a per-column horizon, and vegetation
/// colours anywhere. See the method notes in [`super::cloud_mask`].
fn find_other(photo: &Photo) -> Vec<bool> {
    let (width, height) = (photo.width, photo.height);
    let table = decode_table();
    let luminance = |c: [u8; 3]| {
        0.2126 * table[usize::from(c[0])]
            + 0.7152 * table[usize::from(c[1])]
            + 0.0722 * table[usize::from(c[2])]
    };
    // Fine texture of a pixel: the green code's distance from the mean of its 4 neighbours.
    let texture = |x: usize, y: usize| -> f32 {
        let g = |x: usize, y: usize| f32::from(photo.codes[y * width + x][1]);
        let (l, r) = (x.saturating_sub(1), (x + 1).min(width - 1));
        let (u, d) = (y.saturating_sub(1), (y + 1).min(height - 1));
        (g(x, y) - 0.25 * (g(l, y) + g(r, y) + g(x, u) + g(x, d))).abs()
    };
    // Cell means of the codes, of the linear luminance and of the texture.
    let (cells_x, cells_y) = (photo.cells_x, photo.cells_y);
    let n_cells = cells_x * cells_y;
    let mut cell_colour = vec![[0.0_f32; 3]; n_cells];
    let mut cell_luminance = vec![0.0_f32; n_cells];
    let mut cell_texture = vec![0.0_f32; n_cells];
    for cy in 0..cells_y {
        for cx in 0..cells_x {
            let (xs, ys) = photo.cell_ranges(cx, cy);
            let (mut sum, mut sum_y, mut sum_t, mut n) = ([0.0_f32; 3], 0.0_f32, 0.0_f32, 0.0_f32);
            for y in ys {
                for x in xs.clone() {
                    let c = photo.codes[y * width + x];
                    for k in 0..3 {
                        sum[k] += f32::from(c[k]);
                    }
                    sum_y += luminance(c);
                    sum_t += texture(x, y);
                    n += 1.0;
                }
            }
            let i = cy * cells_x + cx;
            cell_colour[i] = sum.map(|s| s / n);
            cell_luminance[i] = sum_y / n;
            cell_texture[i] = sum_t / n;
        }
    }
    // Texture over 3 x 3 cells: single cells are too few pixels to judge.
    let smooth_texture: Vec<f32> = (0..n_cells)
        .map(|i| {
            let (cx, cy) = (i % cells_x, i / cells_x);
            let (mut sum, mut n) = (0.0, 0.0);
            for ny in cy.saturating_sub(1)..(cy + 2).min(cells_y) {
                for nx in cx.saturating_sub(1)..(cx + 2).min(cells_x) {
                    sum += cell_texture[ny * cells_x + nx];
                    n += 1.0;
                }
            }
            sum / n
        })
        .collect();
    // The reference brightness: the 95th percentile of the cells' luminance.
    let mut sorted = cell_luminance.clone();
    let index = ((sorted.len() as f32 * 0.95) as usize).min(sorted.len() - 1);
    let (_, reference, _) = sorted.select_nth_unstable_by(index, f32::total_cmp);
    let reference = *reference;
    let ground_cell: Vec<bool> = (0..n_cells)
        .map(|i| {
            let (c, l) = (cell_colour[i], cell_luminance[i]);
            let vegetation = looks_like_vegetation(c);
            let dark = l < DARK_FRACTION * reference && saturation(c) < 0.45;
            let rough = smooth_texture[i] > ROUGH_TEXTURE && l < ROUGH_MAX_LUMINANCE * reference;
            vegetation || dark || rough
        })
        .collect();
    // Ground is ground-like on the whole: a cell counts when half the cells of the 7 x 3 window
    // around it do (wide, since ground lies in horizontal bands).
    let ground_like: Vec<bool> = (0..n_cells)
        .map(|i| {
            let (cx, cy) = (i % cells_x, i / cells_x);
            let (mut count, mut n) = (0, 0);
            for ny in cy.saturating_sub(1)..(cy + 2).min(cells_y) {
                for nx in cx.saturating_sub(3)..(cx + 4).min(cells_x) {
                    count += usize::from(ground_cell[ny * cells_x + nx]);
                    n += 1;
                }
            }
            2 * count >= n
        })
        .collect();
    // Per column, the horizon: the top of the highest band of ground-like cells (a ridge, a tree
    // line) when the bottom of the column is ground too or 25 % of the column below is, so that
    // water, boats and roads between the two count as ground; failing that, the highest ground-like cell below which most of the
    // column is ground-like (a strip of ground at the bottom).
    let run_length = (cells_y / 100).max(2);
    let bottom_rows = (cells_y / 10).max(1);
    let mut horizon = vec![cells_y; cells_x];
    for (cx, h) in horizon.iter_mut().enumerate() {
        let ground = |cy: usize| ground_like[cy * cells_x + cx];
        // Ground-like cells from row cy down, and the length of the ground-like run at cy.
        let mut ground_below = vec![0_usize; cells_y + 1];
        let mut run = vec![0_usize; cells_y + 1];
        for cy in (0..cells_y).rev() {
            ground_below[cy] = ground_below[cy + 1] + usize::from(ground(cy));
            run[cy] = if ground(cy) { run[cy + 1] + 1 } else { 0 };
        }
        let fraction = |cy: usize| ground_below[cy] as f32 / (cells_y - cy) as f32;
        let bottom_is_ground = 2 * ground_below[cells_y - bottom_rows] >= bottom_rows;
        let band = (0..cells_y).find(|&cy| {
            run[cy] >= run_length && (bottom_is_ground || fraction(cy) >= BAND_GROUND_FRACTION)
        });
        let strip = (0..cells_y).find(|&cy| ground(cy) && fraction(cy) >= GROUND_FRACTION);
        *h = band.into_iter().chain(strip).min().unwrap_or(cells_y);
    }
    // A running median across columns removes isolated spikes ...
    let median: Vec<usize> = (0..cells_x)
        .map(|cx| {
            let lo = cx.saturating_sub(HORIZON_MEDIAN_HALF_WIDTH);
            let hi = (cx + HORIZON_MEDIAN_HALF_WIDTH + 1).min(cells_x);
            let mut window: Vec<usize> = horizon[lo..hi].to_vec();
            window.sort_unstable();
            window[window.len() / 2]
        })
        .collect();
    // ... and a closing along the rows fills deep notches in the ground narrower than a sixth of
    // the width (columns whose foot is no ground: a boat, a jetty, the sun's reflection): a cell
    // becomes ground when there is ground at its height within that span on both sides, or on
    // the one side there is when the image ends on the other.
    let span = (cells_x / 6).max(1);
    let min_notch_depth = (cells_y / 20).max(1);
    let smoothed: Vec<usize> = (0..cells_x)
        .map(|cx| {
            let left = (cx >= span)
                .then(|| median[cx - span..=cx].iter().copied().min())
                .flatten();
            let right = (cx + span < cells_x)
                .then(|| median[cx..=cx + span].iter().copied().min())
                .flatten();
            let left =
                left.unwrap_or_else(|| median[..=cx].iter().copied().min().unwrap_or(cells_y));
            let right =
                right.unwrap_or_else(|| median[cx..].iter().copied().min().unwrap_or(cells_y));
            let closed = match (cx >= span, cx + span < cells_x) {
                (true, true) | (false, false) => left.max(right),
                (false, true) => right,
                (true, false) => left,
            };
            // Only deep notches are filled: shallow ones are the gaps between tree tops.
            if median[cx].saturating_sub(closed) >= min_notch_depth {
                closed
            } else {
                median[cx]
            }
        })
        .collect();
    let mut other = vec![false; width * height];
    other
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let below_horizon = y >= smoothed[x / photo.cell] * photo.cell;
                *o = below_horizon || looks_like_vegetation(as_f32(photo.codes[y * width + x]));
            }
        });
    other
}

/// The first sky guess: the usable pixels of more chroma than Otsu's threshold of the chroma.
fn chromatic_pixels(photo: &Photo, usable: &[bool]) -> Vec<bool> {
    let mut histogram = [0_u64; 256];
    for (code, &ok) in photo.codes.iter().zip(usable) {
        if ok {
            histogram[chroma(as_f32(*code)) as usize] += 1;
        }
    }
    match otsu_threshold(&histogram) {
        Some(threshold) => photo
            .codes
            .iter()
            .zip(usable)
            .map(|(code, &ok)| ok && chroma(as_f32(*code)) >= 256.0 * threshold)
            .collect(),
        None => usable.to_vec(),
    }
}

/// Per model cell: the mean colour of the pixels `select` picks, and their fraction of the cell.
fn cell_means(photo: &Photo, select: &[bool]) -> (Vec<[f32; 3]>, Vec<f32>) {
    let n_cells = photo.cells_x * photo.cells_y;
    let mut means = vec![[0.0_f32; 3]; n_cells];
    let mut fractions = vec![0.0_f32; n_cells];
    for cy in 0..photo.cells_y {
        for cx in 0..photo.cells_x {
            let (xs, ys) = photo.cell_ranges(cx, cy);
            let n_pixels = (xs.len() * ys.len()) as f32;
            let (mut sum, mut n) = ([0.0_f32; 3], 0.0_f32);
            for y in ys {
                for x in xs.clone() {
                    let p = y * photo.width + x;
                    if select[p] {
                        let c = as_f32(photo.codes[p]);
                        for k in 0..3 {
                            sum[k] += c[k];
                        }
                        n += 1.0;
                    }
                }
            }
            let i = cy * photo.cells_x + cx;
            if n > 0.0 {
                means[i] = sum.map(|s| s / n);
            }
            fractions[i] = n / n_pixels;
        }
    }
    (means, fractions)
}

/// The local sky model, a colour per cell: the mean sky colour of every cell that is mostly sky
/// and has no cloud in the cells around it (so that faint cloud edges not yet found do not leak
/// into it), and the harmonic fill of the other cells. The fill is made twice, with the trend
/// plane (right for a gradient) and without (right beyond a kink, such as the horizon, where
/// the sky stays the same), and each cell takes the one closer to its own mean colour. None
/// when no cell holds any sky.
fn local_model(
    photo: &Photo,
    sky: &[bool],
    cloud: &[bool],
    usable: &[bool],
    known_error: Option<[f32; 3]>,
) -> Option<SkyModel> {
    let (cells_x, cells_y) = (photo.cells_x, photo.cells_y);
    let (means, fractions) = cell_means(photo, sky);
    let (_, cloud_fractions) = cell_means(photo, cloud);
    let (usable_means, usable_fractions) = cell_means(photo, usable);
    let near_cloud = |i: usize| {
        let (cx, cy) = (i % cells_x, i / cells_x);
        (cy.saturating_sub(1)..(cy + 2).min(cells_y)).any(|ny| {
            (cx.saturating_sub(1)..(cx + 2).min(cells_x))
                .any(|nx| cloud_fractions[ny * cells_x + nx] > 0.0)
        })
    };
    let rules: [&dyn Fn(usize) -> bool; 3] = [
        &|i| fractions[i] >= KNOWN_CELL_FRACTION && !near_cloud(i),
        &|i| fractions[i] >= KNOWN_CELL_FRACTION,
        &|i| fractions[i] > 0.0,
    ];
    for known in rules {
        let unknown: Vec<bool> = (0..cells_x * cells_y).map(|i| !known(i)).collect();
        if unknown.iter().all(|&u| u) {
            continue;
        }
        let (with_trend, _) = harmonic_fill(&means, cells_x, cells_y, &unknown, false, true, 0);
        let (flat, _) = harmonic_fill(&means, cells_x, cells_y, &unknown, false, false, 0);
        let distance =
            |a: [f32; 3], b: [f32; 3]| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0_f32, f32::max);
        let model = (0..cells_x * cells_y)
            .map(|i| {
                if !unknown[i] || usable_fractions[i] == 0.0 {
                    with_trend[i]
                } else if distance(flat[i], usable_means[i])
                    < distance(with_trend[i], usable_means[i])
                {
                    flat[i]
                } else {
                    with_trend[i]
                }
            })
            .collect();
        let sigma = known_error.unwrap_or_else(|| model_error(photo, &means, &unknown));
        return Some(SkyModel {
            colours: model,
            sigma,
        });
    }
    None
}

/// A sky model: a colour per cell (code values) and the model's own error.
struct SkyModel {
    colours: Vec<[f32; 3]>,
    /// Robust standard deviation, per channel, of the model's error in predicting a sky cell
    /// from sky one or two cells away (cross-validated).
    sigma: [f32; 3],
}

/// Cross-validates the model: blocks of 4 x 4 known cells, one in every 12 x 12, are left out,
/// filled from the rest, and compared with their own mean colour. Returns 1.4826 times the median
/// absolute difference per channel, or zero when too few cells can be left out.
fn model_error(photo: &Photo, means: &[[f32; 3]], unknown: &[bool]) -> [f32; 3] {
    let (cells_x, cells_y) = (photo.cells_x, photo.cells_y);
    let left_out = |i: usize| {
        let (cx, cy) = (i % cells_x, i / cells_x);
        !unknown[i] && (cx / HOLDOUT_BLOCK) % 3 == 1 && (cy / HOLDOUT_BLOCK) % 3 == 1
    };
    let held: Vec<usize> = (0..cells_x * cells_y).filter(|&i| left_out(i)).collect();
    if held.len() < MIN_HOLDOUT_CELLS {
        return [0.0; 3];
    }
    let mut holdout_unknown = unknown.to_vec();
    for &i in &held {
        holdout_unknown[i] = true;
    }
    if holdout_unknown.iter().all(|&u| u) {
        return [0.0; 3];
    }
    let (predicted, _) = harmonic_fill(means, cells_x, cells_y, &holdout_unknown, false, true, 0);
    let mut errors: Vec<f32> = Vec::with_capacity(held.len());
    [0, 1, 2].map(|k| {
        errors.clear();
        errors.extend(held.iter().map(|&i| (means[i][k] - predicted[i][k]).abs()));
        let middle = errors.len() / 2;
        let (_, median, _) = errors.select_nth_unstable_by(middle, f32::total_cmp);
        1.4826 * *median
    })
}

/// The pixels that depart from the sky model, by the noise-adaptive test in the method notes.
fn departures(
    photo: &Photo,
    model: &SkyModel,
    usable: &[bool],
    sky: &[bool],
    config: &MaskConfig,
) -> Vec<bool> {
    let (model_sigma, model) = (model.sigma, &model.colours[..]);
    let (width, height) = (photo.width, photo.height);
    // Residuals, code minus model, of the usable pixels (zero elsewhere).
    let (taps_x, taps_y) = (
        photo.taps(width, photo.cells_x),
        photo.taps(height, photo.cells_y),
    );
    let mut residual = vec![[0.0_f32; 3]; width * height];
    residual
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            photo.model_row(model, &taps_x, taps_y[y], row);
            for (x, r) in row.iter_mut().enumerate() {
                let p = y * width + x;
                let c = as_f32(photo.codes[p]);
                *r = if usable[p] {
                    [c[0] - r[0], c[1] - r[1], c[2] - r[2]]
                } else {
                    [0.0; 3]
                };
            }
        });
    // The 3 x 3 mean residual over usable pixels.
    let mut smoothed = vec![[0.0_f32; 3]; width * height];
    smoothed
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            let rows = y.saturating_sub(1)..(y + 2).min(height);
            for (x, out) in row.iter_mut().enumerate() {
                let (mut sum, mut n) = ([0.0_f32; 3], 0.0_f32);
                for ny in rows.clone() {
                    for nx in x.saturating_sub(1)..(x + 2).min(width) {
                        let q = ny * width + nx;
                        if usable[q] {
                            let r = residual[q];
                            sum = [sum[0] + r[0], sum[1] + r[1], sum[2] + r[2]];
                            n += 1.0;
                        }
                    }
                }
                let inv = 1.0 / n.max(1.0);
                *out = [sum[0] * inv, sum[1] * inv, sum[2] * inv];
            }
        });
    // Robust sigmas of both residuals over the sky: 1.4826 x the median absolute residual.
    let n_bins = (HISTOGRAM_RANGE * BINS_PER_CODE) as usize + 1;
    let bin = |r: f32| ((r.abs() * BINS_PER_CODE) as usize).min(n_bins - 1);
    let histograms = (0..height)
        .into_par_iter()
        .fold(
            || vec![0_u64; 6 * n_bins],
            |mut h, y| {
                for p in y * width..(y + 1) * width {
                    if sky[p] {
                        for k in 0..3 {
                            h[k * n_bins + bin(residual[p][k])] += 1;
                            h[(3 + k) * n_bins + bin(smoothed[p][k])] += 1;
                        }
                    }
                }
                h
            },
        )
        .reduce(
            || vec![0_u64; 6 * n_bins],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                a
            },
        );
    let sigma: Vec<f32> = (0..6)
        .map(|i| 1.4826 * histogram_median(&histograms[i * n_bins..(i + 1) * n_bins]))
        .collect();
    // The model's own error adds to the noise. The cross-validation compared cell means, whose
    // noise (the pixels' over the square root of the cell's pixel count) the residuals above
    // already hold: only the rest is the model's. It counts up to a cap: a sky the model
    // predicts worse than that (a sunset's glow) must not widen the test so far that the clouds
    // in it pass for sky.
    let cell_noise = |k: usize| sigma[k] / photo.cell as f32;
    let model_only: [f32; 3] = [0, 1, 2].map(|k| {
        (model_sigma[k].powi(2) - cell_noise(k).powi(2))
            .max(0.0)
            .sqrt()
            .min(MAX_MODEL_SIGMA)
    });
    let limit = |noise: f32, k: usize| {
        (config.noise_sigmas * noise.hypot(model_only[k])).max(config.min_threshold)
    };
    let pixel_limit: [f32; 3] = [0, 1, 2].map(|k| limit(sigma[k], k));
    let smoothed_limit: [f32; 3] = [0, 1, 2].map(|k| limit(sigma[3 + k], k));
    let mut departing = vec![false; width * height];
    departing
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, d) in row.iter_mut().enumerate() {
                let p = y * width + x;
                if usable[p] {
                    let (r, s) = (residual[p], smoothed[p]);
                    *d = (0..3)
                        .any(|k| r[k].abs() > pixel_limit[k] || s[k].abs() > smoothed_limit[k]);
                }
            }
        });
    departing
}

/// Splits the departing pixels into cloud (colours between white or black and the sky's: no
/// more chroma than the sky model plus a margin, and no vegetation colour) and other.
fn split_departures(
    photo: &Photo,
    model: &[[f32; 3]],
    departing: &[bool],
    classes: &mut [PixelClass],
    config: &MaskConfig,
) {
    let width = photo.width;
    let (taps_x, taps_y) = (
        photo.taps(width, photo.cells_x),
        photo.taps(photo.height, photo.cells_y),
    );
    classes.par_chunks_mut(width).enumerate().for_each_init(
        || vec![[0.0_f32; 3]; width],
        |sky_row, (y, row)| {
            photo.model_row(model, &taps_x, taps_y[y], sky_row);
            for (x, class) in row.iter_mut().enumerate() {
                let p = y * width + x;
                if *class == PixelClass::Other {
                    continue;
                }
                *class = if !departing[p] {
                    PixelClass::Sky
                } else {
                    let c = as_f32(photo.codes[p]);
                    let cloud_like = chroma(c) <= chroma(sky_row[x]) + config.chroma_margin;
                    if cloud_like && !looks_like_vegetation(c) {
                        PixelClass::Cloud
                    } else {
                        PixelClass::Other
                    }
                };
            }
        },
    );
}

/// Removes cloud specks and fills small sky holes in the cloud. A speck becomes sky, or other
/// when it touches other (the rim of a kite is part of the kite, not a bit of sky).
fn clean_up(classes: &mut [PixelClass], width: usize, height: usize, config: &MaskConfig) {
    let cloud: Vec<bool> = classes.iter().map(|&c| c == PixelClass::Cloud).collect();
    let specks = small_components(&cloud, width, height, config.min_cloud_pixels);
    // A speck's new class: other if any of its pixels has an other neighbour.
    let mut touches_other = vec![false; specks.count];
    for (p, &label) in specks.labels.iter().enumerate() {
        if label != 0 && !touches_other[label as usize - 1] {
            let (x, y) = (p % width, p / width);
            let near = |q: usize| classes[q] == PixelClass::Other;
            touches_other[label as usize - 1] = (x > 0 && near(p - 1))
                || (x + 1 < width && near(p + 1))
                || (y > 0 && near(p - width))
                || (y + 1 < height && near(p + width));
        }
    }
    for (class, &label) in classes.iter_mut().zip(&specks.labels) {
        if label != 0 {
            *class = if touches_other[label as usize - 1] {
                PixelClass::Other
            } else {
                PixelClass::Sky
            };
        }
    }
    let cloud: Vec<bool> = classes.iter().map(|&c| c == PixelClass::Cloud).collect();
    let sky: Vec<bool> = classes.iter().map(|&c| c == PixelClass::Sky).collect();
    let holes = small_holes(&sky, &cloud, width, height, config.max_hole_pixels);
    for (class, &hole) in classes.iter_mut().zip(&holes) {
        if hole {
            *class = PixelClass::Cloud;
        }
    }
}

/// Rounds of the local sky model from the sky guess `sky`, at most `max_rounds`, until the
/// classes settle; `other` pixels stay other. The model's error is cross-validated each round,
/// unless `known_error` gives it. Returns the classes (before the final growth) and the last
/// model error.
fn rounds(
    photo: &Photo,
    other: &[bool],
    mut sky: Vec<bool>,
    max_rounds: usize,
    known_error: Option<[f32; 3]>,
    config: &MaskConfig,
) -> (Vec<PixelClass>, [f32; 3]) {
    let (width, height) = (photo.width, photo.height);
    let usable: Vec<bool> = other.iter().map(|o| !o).collect();
    let n_usable = usable.iter().filter(|&&u| u).count();
    let mut classes: Vec<PixelClass> = other
        .iter()
        .map(|&o| {
            if o {
                PixelClass::Other
            } else {
                PixelClass::Sky
            }
        })
        .collect();
    // Before the first round, everything usable that is not sky counts as cloud.
    let mut cloud: Vec<bool> = sky.iter().zip(&usable).map(|(&s, &u)| u && !s).collect();
    let mut model_error = known_error.unwrap_or_default();
    for _ in 0..max_rounds {
        let Some(model) = local_model(photo, &sky, &cloud, &usable, known_error) else {
            // No sky at all: the usable part is overcast.
            for (class, &u) in classes.iter_mut().zip(&usable) {
                if u {
                    *class = PixelClass::Cloud;
                }
            }
            return (classes, model_error);
        };
        model_error = model.sigma;
        for (class, &o) in classes.iter_mut().zip(other) {
            *class = if o {
                PixelClass::Other
            } else {
                PixelClass::Sky
            };
        }
        let departing = departures(photo, &model, &usable, &sky, config);
        split_departures(photo, &model.colours, &departing, &mut classes, config);
        clean_up(&mut classes, width, height, config);
        let new_sky: Vec<bool> = classes.iter().map(|&c| c == PixelClass::Sky).collect();
        cloud = classes.iter().map(|&c| c == PixelClass::Cloud).collect();
        let changed = new_sky.iter().zip(&sky).filter(|(a, b)| a != b).count();
        sky = new_sky;
        if (changed as f64) <= SETTLED_FRACTION * n_usable as f64 {
            break;
        }
    }
    (classes, model_error)
}

/// A photo reduced by `factor` (box means of the codes, rounded) and its `other` mask (a reduced
/// pixel is other when most of its block is).
fn reduce(photo: &Photo, other: &[bool], factor: usize) -> (Vec<[u8; 3]>, Vec<bool>, usize, usize) {
    let (width, height) = (photo.width.div_ceil(factor), photo.height.div_ceil(factor));
    let mut codes = vec![[0_u8; 3]; width * height];
    let mut reduced_other = vec![false; width * height];
    codes
        .par_chunks_mut(width)
        .zip(reduced_other.par_chunks_mut(width))
        .enumerate()
        .for_each(|(y, (code_row, other_row))| {
            for x in 0..width {
                let (mut sum, mut n, mut n_other) = ([0_u32; 3], 0_u32, 0_u32);
                for fy in y * factor..((y + 1) * factor).min(photo.height) {
                    for fx in x * factor..((x + 1) * factor).min(photo.width) {
                        let p = fy * photo.width + fx;
                        let c = photo.codes[p];
                        for k in 0..3 {
                            sum[k] += u32::from(c[k]);
                        }
                        n += 1;
                        n_other += u32::from(other[p]);
                    }
                }
                code_row[x] = sum.map(|s| ((s + n / 2) / n) as u8);
                other_row[x] = 2 * n_other > n;
            }
        });
    (codes, reduced_other, width, height)
}

/// The classes of every pixel; the arguments are checked by the caller.
pub(crate) fn segment(
    codes: &[[u8; 3]],
    width: usize,
    height: usize,
    config: &MaskConfig,
) -> Vec<PixelClass> {
    let cell = config.model_cell.max(1);
    let photo = Photo::new(codes, width, height, cell);
    let other = if config.find_ground {
        find_other(&photo)
    } else {
        vec![false; width * height]
    };
    let usable: Vec<bool> = other.iter().map(|o| !o).collect();
    if !usable.iter().any(|&u| u) {
        return vec![PixelClass::Other; width * height];
    }
    // The colour guess, then rounds of the local model until the classes settle. A big photo
    // goes through its rounds reduced, and then through one at full size to place the edges.
    let mut factor = 1;
    while (width / factor) * (height / factor) > MAX_ROUND_PIXELS {
        factor *= 2;
    }
    let mut classes = if factor == 1 {
        let sky = chromatic_pixels(&photo, &usable);
        rounds(&photo, &other, sky, config.max_iterations, None, config).0
    } else {
        let (small_codes, small_other, small_width, small_height) = reduce(&photo, &other, factor);
        let small = Photo::new(&small_codes, small_width, small_height, cell);
        let small_usable: Vec<bool> = small_other.iter().map(|o| !o).collect();
        let area = factor * factor;
        let small_config = MaskConfig {
            min_cloud_pixels: config.min_cloud_pixels.div_ceil(area),
            max_hole_pixels: config.max_hole_pixels.div_ceil(area),
            ..config.clone()
        };
        let sky = chromatic_pixels(&small, &small_usable);
        let (small_classes, model_error) = rounds(
            &small,
            &small_other,
            sky,
            config.max_iterations,
            None,
            &small_config,
        );
        let sky: Vec<bool> = (0..width * height)
            .map(|p| {
                let (x, y) = (p % width, p / width);
                usable[p]
                    && small_classes[(y / factor) * small_width + x / factor] == PixelClass::Sky
            })
            .collect();
        // The reduced rounds' model error stands in for the full size's: it is measured a few
        // times farther out, so it errs on the wide side, and it saves a fill.
        rounds(
            &photo,
            &other,
            sky,
            FULL_SIZE_ROUNDS,
            Some(model_error),
            config,
        )
        .0
    };
    // An overcast photo: what passes for sky is no more colourful than the cloud.
    if config.allow_overcast && is_overcast(&photo, &classes) {
        for class in classes.iter_mut() {
            if *class == PixelClass::Sky {
                *class = PixelClass::Cloud;
            }
        }
        return classes;
    }
    // Grow the cloud into the sky to catch the faintest edges.
    let mut cloud: Vec<bool> = classes.iter().map(|&c| c == PixelClass::Cloud).collect();
    let sky: Vec<bool> = classes.iter().map(|&c| c == PixelClass::Sky).collect();
    dilate(&mut cloud, &sky, width, height, config.grow);
    for (class, &c) in classes.iter_mut().zip(&cloud) {
        if c {
            *class = PixelClass::Cloud;
        }
    }
    classes
}

/// Whether the sky found is not clear sky: the least colourful quarter of the cloud (its
/// cores, away from the sky it veils) has at least [`OVERCAST_CHROMA_RATIO`] times the chroma of
/// the median sky pixel. Clear sky, blue or sunset orange, is far more colourful than the cores
/// of the clouds in it; the lighter and darker parts of an overcast deck are about equally so.
fn is_overcast(photo: &Photo, classes: &[PixelClass]) -> bool {
    let mut histograms = [[0_u64; 256]; 2];
    for (code, class) in photo.codes.iter().zip(classes) {
        let c = chroma(as_f32(*code)) as usize;
        match class {
            PixelClass::Sky => histograms[0][c] += 1,
            PixelClass::Cloud => histograms[1][c] += 1,
            PixelClass::Other => {}
        }
    }
    let quantile = |h: &[u64; 256], q: f64| -> Option<f32> {
        let total: u64 = h.iter().sum();
        let mut seen = 0;
        for (value, &n) in h.iter().enumerate() {
            seen += n;
            if total > 0 && seen as f64 >= q * total as f64 {
                return Some(value as f32);
            }
        }
        None
    };
    match (
        quantile(&histograms[0], 0.5),
        quantile(&histograms[1], 0.25),
    ) {
        (Some(sky), Some(cloud_core)) => cloud_core >= OVERCAST_CHROMA_RATIO * sky,
        _ => false,
    }
}
