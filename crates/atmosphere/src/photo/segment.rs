//! The segmentation behind [`super::cloud_mask`]; the method is described there.

use rayon::prelude::*;

use super::colour::{SkyColour, sky_colour};
use super::fill::harmonic_fill;
use super::fit::median;
use super::ground::{find_other, looks_like_vegetation};
use super::morph::{Connectivity, components, dilate, small_components, small_holes};
use super::{MaskConfig, PixelClass};

/// A photo bigger than this goes through the rounds reduced by a power of two ...
const MAX_ROUND_PIXELS: usize = 400_000;
/// ... and then through this many rounds at full size.
const FULL_SIZE_ROUNDS: usize = 1;
/// A photo is overcast when the median sky saturation of what passes for sky is below this ...
const MIN_SKY_SATURATION: f32 = 0.06;
/// ... or when the least colourful quarter of the cloud has at least this fraction of the
/// chroma of the median sky pixel ...
const OVERCAST_CHROMA_RATIO: f32 = 0.75;
/// ... and the cloud is at least this fraction of the sky and cloud.
const OVERCAST_MIN_CLOUD_SHARE: f32 = 0.25;
/// The rounds stop when fewer than this fraction of the usable pixels change class.
const SETTLED_FRACTION: f64 = 1e-3;
/// Cross-validation of the sky model: side, in cells, of the blocks left out ...
const HOLDOUT_BLOCK: usize = 4;
/// ... and the fewest cells left out for the cross-validation to count.
const MIN_HOLDOUT_CELLS: usize = 32;
/// The most the sky model's own (cross-validated) error may add to the noise, in code values.
const MAX_MODEL_SIGMA: f32 = 3.0;
/// A pixel within this many of the sky's noise sigmas of the model is sky whatever its colour.
const TIGHT_SIGMAS: f32 = 2.5;
/// A pixel near the model but not within the sky's noise of it, and paler than sky-coloured, is
/// sky the model explains ([`Trust::BelowTrusted`]) when it has lost no more of the model's sky
/// saturation than this many robust standard deviations of the sky's own saturation about the
/// model (see [`saturation_noise`]) ...
const TRUSTED_LOSS_SIGMAS: f32 = 1.0;
/// ... and untrusted sky when it has lost no more than this fraction of the model's saturation
/// ...
const SATURATION_LOSS: f32 = 0.10;
/// ... or this many of those standard deviations, whichever is more; beyond that it is cloud
/// when its colour looks like cloud.
const LOSS_NOISE_SIGMAS: f32 = 4.0;
/// A cloud component is sky again when its least sky-coloured tenth has lost no more than this
/// fraction of the bordering sky's saturation (see [`keep_sky_coloured`]).
const COMPONENT_SATURATION_LOSS: f32 = 0.15;
/// The saturation noise is measured on every this many pixels along both axes.
const NOISE_SAMPLE_STEP: usize = 3;
/// Fraction of a model cell's pixels that must be sky for the cell to count as known sky.
const KNOWN_CELL_FRACTION: f32 = 0.75;
/// Bins a code value is split into by the residual histograms (for their medians).
const BINS_PER_CODE: f32 = 32.0;
/// Largest absolute residual, in code values, the histograms resolve.
const HISTOGRAM_RANGE: f32 = 64.0;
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

    /// The mean code of the pixels in the 3 x 3 window around `(x, y)` (clipped at the border).
    fn mean_3x3(&self, x: usize, y: usize) -> [f32; 3] {
        let (mut sum, mut n) = ([0.0_f32; 3], 0.0_f32);
        for ny in y.saturating_sub(1)..(y + 2).min(self.height) {
            for nx in x.saturating_sub(1)..(x + 2).min(self.width) {
                let c = self.codes[ny * self.width + nx];
                for k in 0..3 {
                    sum[k] += f32::from(c[k]);
                }
                n += 1.0;
            }
        }
        sum.map(|v| v / n)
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

/// The first sky guess: the usable pixels whose sky saturation reaches the photo's threshold.
fn sky_coloured(photo: &Photo, usable: &[bool], colour: &SkyColour) -> Vec<bool> {
    photo
        .codes
        .iter()
        .zip(usable)
        .map(|(code, &ok)| ok && colour.saturation(as_f32(*code)) >= colour.threshold)
        .collect()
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
) -> Vec<Departure> {
    let (model_sigma, model) = (model.sigma, &model.colours[..]);
    let (width, height) = (photo.width, photo.height);
    let residuals = residuals(photo, model, usable);
    let sigma = robust_sigmas(photo, &residuals, sky);
    let Residuals { residual, smoothed } = residuals;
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
    let tight = |noise: f32| (TIGHT_SIGMAS * noise).max(config.min_threshold);
    let pixel_tight: [f32; 3] = [0, 1, 2].map(|k| tight(sigma[k]));
    let smoothed_tight: [f32; 3] = [0, 1, 2].map(|k| tight(sigma[3 + k]));
    let mut departing = vec![Departure::Explained; width * height];
    departing
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, d) in row.iter_mut().enumerate() {
                let p = y * width + x;
                if usable[p] {
                    let (r, s) = (residual[p], smoothed[p]);
                    let beyond = |pl: &[f32; 3], sl: &[f32; 3]| {
                        (0..3).any(|k| r[k].abs() > pl[k] || s[k].abs() > sl[k])
                    };
                    *d = if beyond(&pixel_limit, &smoothed_limit) {
                        Departure::Departs
                    } else if beyond(&pixel_tight, &smoothed_tight) {
                        Departure::Loose
                    } else {
                        Departure::Explained
                    };
                }
            }
        });
    departing
}

/// The residuals, code minus model, of the usable pixels (zero elsewhere), and their 3 x 3
/// means over the usable pixels.
fn residuals(photo: &Photo, model: &[[f32; 3]], usable: &[bool]) -> Residuals {
    let (width, height) = (photo.width, photo.height);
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
    Residuals { residual, smoothed }
}

/// Per pixel: the residual from the sky model and its 3 x 3 mean, code values per channel.
struct Residuals {
    residual: Vec<[f32; 3]>,
    smoothed: Vec<[f32; 3]>,
}

/// Robust standard deviations over the sky pixels, 1.4826 times the median absolute value: of
/// the residual (channels 0 to 2) and of its 3 x 3 mean (3 to 5).
fn robust_sigmas(photo: &Photo, residuals: &Residuals, sky: &[bool]) -> [f32; 6] {
    let (width, height) = (photo.width, photo.height);
    let (residual, smoothed) = (&residuals.residual, &residuals.smoothed);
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
    std::array::from_fn(|i| 1.4826 * histogram_median(&histograms[i * n_bins..(i + 1) * n_bins]))
}

/// How far a pixel is from the sky model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Departure {
    /// Within the sky's noise: sky.
    Explained,
    /// Beyond the noise alone but within what the model's own error allows: sky when it has
    /// the sky's colour, cloud when it looks like cloud.
    Loose,
    /// Beyond both: not sky.
    Departs,
}

/// Classifies the usable pixels by their departure from the sky model and their colour: sky
/// (explained, or near the model and keeping its saturation), cloud (colours between white or
/// black and the sky's: no more chroma than the sky model plus a margin, and no vegetation
/// colour) and other. Returns, per pixel, whether the next model may be built from it.
fn split_departures(
    photo: &Photo,
    model: &[[f32; 3]],
    departing: &[Departure],
    sky: &[bool],
    colour: &SkyColour,
    classes: &mut [PixelClass],
    config: &MaskConfig,
) -> Vec<Trust> {
    let width = photo.width;
    let mut model_sky = vec![Trust::Untrusted; width * photo.height];
    let (taps_x, taps_y) = (
        photo.taps(width, photo.cells_x),
        photo.taps(photo.height, photo.cells_y),
    );
    let noise = saturation_noise(photo, model, sky, colour);
    classes
        .par_chunks_mut(width)
        .zip(model_sky.par_chunks_mut(width))
        .enumerate()
        .for_each_init(
            || vec![[0.0_f32; 3]; width],
            |sky_row, (y, (row, model_row))| {
                photo.model_row(model, &taps_x, taps_y[y], sky_row);
                for (x, (class, in_model)) in row.iter_mut().zip(model_row.iter_mut()).enumerate() {
                    let p = y * width + x;
                    *in_model = Trust::Untrusted;
                    if *class == PixelClass::Other {
                        continue;
                    }
                    let c = as_f32(photo.codes[p]);
                    // Sky, and whether the next model may be built from it: sky-coloured sky
                    // may; sky the model explains but that does not look like sky (a pale
                    // horizon) only when it hangs below trusted sky; sky kept only for holding
                    // most of the model's saturation may not.
                    let sky_coloured = colour.saturation(c) >= colour.threshold;
                    let (sky_like, trust) = match departing[p] {
                        Departure::Explained if sky_coloured => (true, Trust::Trusted),
                        Departure::Explained => (true, Trust::BelowTrusted),
                        Departure::Loose => {
                            let s = colour.saturation(photo.mean_3x3(x, y));
                            let model_s = colour.saturation(sky_row[x]);
                            let loss = model_s - s;
                            if s >= colour.threshold {
                                (true, Trust::Trusted)
                            } else if loss <= TRUSTED_LOSS_SIGMAS * noise {
                                (true, Trust::BelowTrusted)
                            } else {
                                (
                                    loss <= (SATURATION_LOSS * model_s)
                                        .max(LOSS_NOISE_SIGMAS * noise),
                                    Trust::Untrusted,
                                )
                            }
                        }
                        Departure::Departs => (false, Trust::Untrusted),
                    };
                    *in_model = if sky_like { trust } else { Trust::Untrusted };
                    *class = if sky_like {
                        PixelClass::Sky
                    } else {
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
    model_sky
}

/// How far the sky saturation of the sky pixels' 3 x 3 means strays from the model's: one
/// robust standard deviation (1.4826 times the median absolute difference over a sample of the
/// sky pixels).
fn saturation_noise(photo: &Photo, model: &[[f32; 3]], sky: &[bool], colour: &SkyColour) -> f32 {
    let (width, height) = (photo.width, photo.height);
    let (taps_x, taps_y) = (
        photo.taps(width, photo.cells_x),
        photo.taps(height, photo.cells_y),
    );
    let mut sky_row = vec![[0.0_f32; 3]; width];
    let mut differences = Vec::new();
    for y in (0..height).step_by(NOISE_SAMPLE_STEP) {
        photo.model_row(model, &taps_x, taps_y[y], &mut sky_row);
        for x in (0..width).step_by(NOISE_SAMPLE_STEP) {
            if sky[y * width + x] {
                let s = colour.saturation(photo.mean_3x3(x, y));
                differences.push((s - colour.saturation(sky_row[x])).abs());
            }
        }
    }
    if differences.is_empty() {
        return 0.0;
    }
    1.4826 * median(&mut differences)
}

/// Whether a sky pixel may enter the next round's sky model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Trust {
    /// Not sky, or sky kept only for holding most of the model's saturation.
    Untrusted,
    /// Sky that looks like sky.
    Trusted,
    /// Sky the model explains although it does not look like sky: trusted where it lies below
    /// trusted sky (a clear sky grows paler toward the horizon, down the frame).
    BelowTrusted,
}

/// The sky the next round's model is built from: the trusted sky pixels, and the pixels of
/// [`Trust::BelowTrusted`] in model cells that are mostly sky the model explains and lie below
/// trusted sky (judged by cells, so that the noise of single pixels does not matter). Pixels no
/// longer sky after the clean-up are left out.
fn model_sky(trust: &[Trust], classes: &[PixelClass], photo: &Photo) -> Vec<bool> {
    let (cells_x, cells_y) = (photo.cells_x, photo.cells_y);
    let is_sky = |p: usize| classes[p] == PixelClass::Sky;
    // Per cell: the fractions of trusted and of merely explained sky pixels.
    let mut trusted = vec![0.0_f32; cells_x * cells_y];
    let mut explained = vec![0.0_f32; cells_x * cells_y];
    for cy in 0..cells_y {
        for cx in 0..cells_x {
            let (xs, ys) = photo.cell_ranges(cx, cy);
            let n = (xs.len() * ys.len()) as f32;
            let (mut t, mut e) = (0.0_f32, 0.0_f32);
            for y in ys {
                for x in xs.clone() {
                    let p = y * photo.width + x;
                    match trust[p] {
                        Trust::Trusted if is_sky(p) => t += 1.0,
                        Trust::BelowTrusted if is_sky(p) => e += 1.0,
                        _ => {}
                    }
                }
            }
            trusted[cy * cells_x + cx] = t / n;
            explained[cy * cells_x + cx] = e / n;
        }
    }
    // A cell is reached when it is mostly trusted sky, or mostly sky the model explains with
    // trusted sky somewhere above it (in its column or the next ones): clouds in between do not
    // matter, the sky below them is as far from the horizon as theirs.
    let mut trusted_above = vec![false; cells_x];
    let mut reached = vec![false; cells_x * cells_y];
    for cy in 0..cells_y {
        let row = cy * cells_x;
        for cx in 0..cells_x {
            let i = row + cx;
            let above = (cx.saturating_sub(1)..(cx + 2).min(cells_x)).any(|nx| trusted_above[nx]);
            reached[i] = trusted[i] >= 0.5 || (above && trusted[i] + explained[i] >= 0.5);
        }
        for cx in 0..cells_x {
            trusted_above[cx] |= trusted[row + cx] >= 0.5;
        }
    }
    (0..trust.len())
        .map(|p| {
            let cell = (p / photo.width / photo.cell) * cells_x + (p % photo.width) / photo.cell;
            is_sky(p)
                && (trust[p] == Trust::Trusted
                    || (trust[p] == Trust::BelowTrusted && reached[cell]))
        })
        .collect()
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
    colour: &SkyColour,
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
        let trust = split_departures(
            photo,
            &model.colours,
            &departing,
            &sky,
            colour,
            &mut classes,
            config,
        );
        clean_up(&mut classes, width, height, config);
        let new_sky = model_sky(&trust, &classes, photo);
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

/// The rounds of a big photo: at `1 / factor` of its size until the classes settle, then one
/// at full size from the sky found, to place the edges. The reduced rounds' model error stands
/// in for the full size's: it is measured a few times farther out, so it errs on the wide side,
/// and it saves a fill.
fn reduced_rounds(
    photo: &Photo,
    other: &[bool],
    usable: &[bool],
    factor: usize,
    colour: &SkyColour,
    config: &MaskConfig,
) -> Vec<PixelClass> {
    let (width, height, cell) = (photo.width, photo.height, photo.cell);
    let (small_codes, small_other, small_width, small_height) = reduce(photo, other, factor);
    let small = Photo::new(&small_codes, small_width, small_height, cell);
    let small_usable: Vec<bool> = small_other.iter().map(|o| !o).collect();
    let area = factor * factor;
    let small_config = MaskConfig {
        min_cloud_pixels: config.min_cloud_pixels.div_ceil(area),
        max_hole_pixels: config.max_hole_pixels.div_ceil(area),
        ..config.clone()
    };
    let sky = sky_coloured(&small, &small_usable, colour);
    let (small_classes, model_error) = rounds(
        &small,
        &small_other,
        sky,
        config.max_iterations,
        None,
        colour,
        &small_config,
    );
    let sky: Vec<bool> = (0..width * height)
        .map(|p| {
            let (x, y) = (p % width, p / width);
            usable[p] && small_classes[(y / factor) * small_width + x / factor] == PixelClass::Sky
        })
        .collect();
    rounds(
        photo,
        other,
        sky,
        FULL_SIZE_ROUNDS,
        Some(model_error),
        colour,
        config,
    )
    .0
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
        find_other(codes, width, height, cell)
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
    let Some(colour) = sky_colour(codes, &usable) else {
        return vec![PixelClass::Other; width * height];
    };
    let mut classes = if factor == 1 {
        let sky = sky_coloured(&photo, &usable, &colour);
        rounds(
            &photo,
            &other,
            sky,
            config.max_iterations,
            None,
            &colour,
            config,
        )
        .0
    } else {
        reduced_rounds(&photo, &other, &usable, factor, &colour, config)
    };
    keep_sky_coloured(&photo, &mut classes, &colour);
    // An overcast photo: what passes for sky is no more colourful than the cloud.
    if config.allow_overcast && is_overcast(&photo, &classes, &colour) {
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

/// Gives back to the sky every cloud component (8-connected) that has kept the colour of the
/// sky around it: even its least sky-coloured tenth (of the pixels' 3 x 3 means, so that noise
/// does not count) keeps `1 - COMPONENT_SATURATION_LOSS` of the median sky saturation of the sky pixels
/// bordering it. Cloud turns the sky toward white, grey or black, at least in its core; a
/// region that only departs from a sky model extrapolated too far (the flat sky below a
/// horizon's kink) does not.
fn keep_sky_coloured(photo: &Photo, classes: &mut [PixelClass], colour: &SkyColour) {
    let (width, height) = (photo.width, photo.height);
    let cloud: Vec<bool> = classes.iter().map(|&c| c == PixelClass::Cloud).collect();
    let (labels, sizes) = components(&cloud, width, height, Connectivity::Eight);
    if sizes.is_empty() {
        return;
    }
    let saturation = |p: usize| colour.saturation(as_f32(photo.codes[p]));
    let mean_saturation = |p: usize| colour.saturation(photo.mean_3x3(p % width, p / width));
    let mut inside: Vec<Vec<f32>> = vec![Vec::new(); sizes.len()];
    let mut border: Vec<Vec<f32>> = vec![Vec::new(); sizes.len()];
    for p in 0..width * height {
        match classes[p] {
            PixelClass::Cloud => inside[labels[p] as usize - 1].push(mean_saturation(p)),
            PixelClass::Sky => {
                let (x, y) = (p % width, p / width);
                let neighbours = [
                    (x > 0).then(|| p - 1),
                    (x + 1 < width).then(|| p + 1),
                    (y > 0).then(|| p - width),
                    (y + 1 < height).then(|| p + width),
                ];
                let mut seen = [0_u32; 4];
                for (slot, q) in neighbours.into_iter().flatten().enumerate() {
                    let label = labels[q];
                    if label != 0 && !seen.contains(&label) {
                        seen[slot] = label;
                        border[label as usize - 1].push(saturation(p));
                    }
                }
            }
            PixelClass::Other => {}
        }
    }
    let sky_coloured: Vec<bool> = inside
        .iter_mut()
        .zip(border.iter_mut())
        .map(|(inside, border)| {
            let tenth = inside.len() / 10;
            let (_, least, _) = inside.select_nth_unstable_by(tenth, f32::total_cmp);
            !border.is_empty()
                && *least >= (1.0 - COMPONENT_SATURATION_LOSS) * median(border).max(0.0)
        })
        .collect();
    for (class, &label) in classes.iter_mut().zip(&labels) {
        if label != 0 && sky_coloured[label as usize - 1] {
            *class = PixelClass::Sky;
        }
    }
}

/// Whether the sky found is not clear sky (the lighter and darker parts of a cloud deck): what
/// passes for sky is grey (its median sky saturation below [`MIN_SKY_SATURATION`]), or the
/// cloud found is as colourful as it (the least colourful quarter of the cloud keeps
/// [`OVERCAST_CHROMA_RATIO`] of the sky's median chroma: a colour cast over the whole frame,
/// as under a storm) and is no mere fringe (at least [`OVERCAST_MIN_CLOUD_SHARE`] of the sky and
/// cloud).
fn is_overcast(photo: &Photo, classes: &[PixelClass], colour: &SkyColour) -> bool {
    let mut saturations = Vec::new();
    let mut chroma_histograms = [[0_u64; 256]; 2];
    for (code, class) in photo.codes.iter().zip(classes) {
        let c = as_f32(*code);
        let bin = (chroma(c) as usize).min(255);
        match class {
            PixelClass::Sky => {
                saturations.push(colour.saturation(c));
                chroma_histograms[0][bin] += 1;
            }
            PixelClass::Cloud => chroma_histograms[1][bin] += 1,
            PixelClass::Other => {}
        }
    }
    if saturations.is_empty() {
        return false;
    }
    if median(&mut saturations) < MIN_SKY_SATURATION {
        return true;
    }
    let (n_sky, n_cloud) = (
        chroma_histograms[0].iter().sum::<u64>(),
        chroma_histograms[1].iter().sum::<u64>(),
    );
    if (n_cloud as f64) < f64::from(OVERCAST_MIN_CLOUD_SHARE) * (n_sky + n_cloud) as f64 {
        return false;
    }
    let sky_chroma = quantile(&chroma_histograms[0], 0.5);
    let cloud_chroma = quantile(&chroma_histograms[1], 0.25);
    cloud_chroma >= OVERCAST_CHROMA_RATIO * sky_chroma
}

/// The value below which a fraction `q` of what a histogram of code values counts lies.
fn quantile(histogram: &[u64; 256], q: f64) -> f32 {
    let total: u64 = histogram.iter().sum();
    let mut seen = 0;
    for (value, &n) in histogram.iter().enumerate() {
        seen += n;
        if seen as f64 >= q * total as f64 {
            return value as f32;
        }
    }
    255.0
}
