//! The pixels that are neither sky nor cloud: the dark border of a lens or a silhouette, ground
//! below a horizon, vegetation, and the sun's glare. The method is described in
//! [`super::cloud_mask`].

use rayon::prelude::*;

use super::srgb::decode_table;

/// A pixel no brighter (largest code) than this fraction of the photo's bright reference (the
/// 99th percentile of the largest codes) is dark ...
const DARK_FRACTION: f32 = 0.1;
/// ... or than this many code values, whichever is more.
const DARK_MIN_CODE: u8 = 16;
/// A cell whose pixels differ from their neighbours' mean by more than this many code values on
/// average is rough (gravel, grass, foliage, ripples) ...
const ROUGH_TEXTURE: f32 = 6.0;
/// ... and ground-like unless it is brighter than this fraction of the reference luminance (a
/// cloud).
const ROUGH_MAX_LUMINANCE: f32 = 0.4;
/// A cell darker than this fraction of the reference luminance is ground-like.
const DARK_CELL_FRACTION: f32 = 0.04;
/// A column's part below a horizon that starts no band must be this much ground-like ...
const GROUND_FRACTION: f32 = 0.6;
/// ... and below a band this much, unless the bottom of the column is ground-like.
const BAND_GROUND_FRACTION: f32 = 0.25;
/// Half the width, in cells, of the running median that smooths the horizon.
const HORIZON_MEDIAN_HALF_WIDTH: usize = 3;
/// The horizon is placed to the pixel within this many cells of its cell row.
const EDGE_BAND_CELLS: usize = 2;
/// Clipped: every code at least this.
const CLIPPED_CODE: u8 = 250;
/// The sun is a clipped blob of at least this fraction of the pixels ...
const MIN_SUN_FRACTION: f64 = 2e-4;
/// ... filling at least this fraction of its bounding box (a disc fills 0.79; the clipped top of
/// a cumulus is ragged) ...
const MIN_SUN_FILL: f64 = 0.5;
/// ... and its glare reaches out to where the mean luminance of a ring around it has fallen to
/// this fraction of the way from the disc's to the photo's median.
const GLARE_FALLOFF: f32 = 0.5;

/// Per-cell statistics for the ground search.
struct Cells {
    cells_x: usize,
    cells_y: usize,
    /// Mean code values.
    colour: Vec<[f32; 3]>,
    /// Mean linear luminance.
    luminance: Vec<f32>,
    /// Mean texture, over the 3 x 3 cells around.
    texture: Vec<f32>,
    /// Whether most of the cell's pixels are in the dark region reaching the border.
    surround: Vec<bool>,
    /// The 95th percentile of the cells' luminance.
    reference: f32,
}

/// Vegetation (or soil) colour: green above blue, green not far below red, and not bright.
/// Skies and clouds have blue at least as high as green unless they are lit red-orange by a low
/// sun, and then red is well above green.
#[inline]
pub(super) fn looks_like_vegetation(c: [f32; 3]) -> bool {
    c[1] > c[2] + 12.0 && c[1] + 10.0 >= c[0] && c[0].max(c[1]).max(c[2]) <= 190.0
}

/// The pixels that are neither sky nor cloud, row major: the dark region reaching the border
/// (a fisheye's surround, a silhouette), everything below the horizon when ground is found,
/// vegetation colours, and the sun's disc with its glare.
pub(super) fn find_other(codes: &[[u8; 3]], width: usize, height: usize, cell: usize) -> Vec<bool> {
    let mut other = dark_border(codes, width, height);
    let cells = Cells::new(codes, width, height, cell, &other);
    let ground = ground_cells(&cells);
    let horizon = column_horizons(&cells, &ground);
    let horizon = smooth_horizon(&horizon, cells.cells_y);
    let horizon = pixel_horizon(&horizon, width, cell, height);
    let refined = refine_horizon(codes, width, height, &horizon, cell);
    other
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let c = codes[y * width + x].map(f32::from);
                *o = *o || y >= refined[x] || looks_like_vegetation(c);
            }
        });
    mark_glare(codes, width, height, &mut other);
    other
}

/// The dark pixels connected (4-neighbours) to the image border through dark pixels.
fn dark_border(codes: &[[u8; 3]], width: usize, height: usize) -> Vec<bool> {
    let brightest = |c: &[u8; 3]| c[0].max(c[1]).max(c[2]);
    let mut counts = [0_usize; 256];
    for c in codes {
        counts[usize::from(brightest(c))] += 1;
    }
    let mut seen = 0;
    let mut reference = 255_u8;
    for (value, &n) in counts.iter().enumerate() {
        seen += n;
        if seen * 100 >= codes.len() * 99 {
            reference = value as u8;
            break;
        }
    }
    let level = DARK_MIN_CODE.max((DARK_FRACTION * f32::from(reference)) as u8);
    let dark = |p: usize| brightest(&codes[p]) <= level;
    let mut marked = vec![false; codes.len()];
    let mut stack: Vec<usize> = (0..width)
        .flat_map(|x| [x, (height - 1) * width + x])
        .chain((0..height).flat_map(|y| [y * width, y * width + width - 1]))
        .filter(|&p| dark(p))
        .collect();
    while let Some(p) = stack.pop() {
        if marked[p] {
            continue;
        }
        marked[p] = true;
        let (x, y) = (p % width, p / width);
        let neighbours = [
            (x > 0).then(|| p - 1),
            (x + 1 < width).then(|| p + 1),
            (y > 0).then(|| p - width),
            (y + 1 < height).then(|| p + width),
        ];
        stack.extend(
            neighbours
                .into_iter()
                .flatten()
                .filter(|&q| !marked[q] && dark(q)),
        );
    }
    marked
}

impl Cells {
    fn new(codes: &[[u8; 3]], width: usize, height: usize, cell: usize, border: &[bool]) -> Self {
        let table = decode_table();
        let luminance = |c: [u8; 3]| {
            0.2126 * table[usize::from(c[0])]
                + 0.7152 * table[usize::from(c[1])]
                + 0.0722 * table[usize::from(c[2])]
        };
        // Fine texture of a pixel: the green code's distance from the mean of its 4 neighbours.
        let texture = |x: usize, y: usize| -> f32 {
            let g = |x: usize, y: usize| f32::from(codes[y * width + x][1]);
            let (l, r) = (x.saturating_sub(1), (x + 1).min(width - 1));
            let (u, d) = (y.saturating_sub(1), (y + 1).min(height - 1));
            (g(x, y) - 0.25 * (g(l, y) + g(r, y) + g(x, u) + g(x, d))).abs()
        };
        let (cells_x, cells_y) = (width.div_ceil(cell), height.div_ceil(cell));
        let n_cells = cells_x * cells_y;
        let (mut colour, mut mean_luminance, mut mean_texture) = (
            vec![[0.0_f32; 3]; n_cells],
            vec![0.0_f32; n_cells],
            vec![0.0_f32; n_cells],
        );
        for i in 0..n_cells {
            let (x0, y0) = ((i % cells_x) * cell, (i / cells_x) * cell);
            let (mut sum, mut sum_y, mut sum_t, mut n) = ([0.0_f32; 3], 0.0, 0.0, 0.0);
            for y in y0..(y0 + cell).min(height) {
                for x in x0..(x0 + cell).min(width) {
                    let c = codes[y * width + x];
                    for k in 0..3 {
                        sum[k] += f32::from(c[k]);
                    }
                    sum_y += luminance(c);
                    sum_t += texture(x, y);
                    n += 1.0;
                }
            }
            colour[i] = sum.map(|s| s / n);
            mean_luminance[i] = sum_y / n;
            mean_texture[i] = sum_t / n;
        }
        // Texture over 3 x 3 cells: single cells are too few pixels to judge.
        let texture = (0..n_cells)
            .map(|i| {
                let (cx, cy) = (i % cells_x, i / cells_x);
                let (mut sum, mut n) = (0.0, 0.0);
                for ny in cy.saturating_sub(1)..(cy + 2).min(cells_y) {
                    for nx in cx.saturating_sub(1)..(cx + 2).min(cells_x) {
                        sum += mean_texture[ny * cells_x + nx];
                        n += 1.0;
                    }
                }
                sum / n
            })
            .collect();
        let surround = (0..n_cells)
            .map(|i| {
                let (x0, y0) = ((i % cells_x) * cell, (i / cells_x) * cell);
                let (mut n, mut dark) = (0, 0);
                for y in y0..(y0 + cell).min(height) {
                    for x in x0..(x0 + cell).min(width) {
                        n += 1;
                        dark += usize::from(border[y * width + x]);
                    }
                }
                2 * dark > n
            })
            .collect();
        let mut sorted = mean_luminance.clone();
        let index = ((sorted.len() as f32 * 0.95) as usize).min(sorted.len() - 1);
        let (_, reference, _) = sorted.select_nth_unstable_by(index, f32::total_cmp);
        Self {
            cells_x,
            cells_y,
            colour,
            luminance: mean_luminance,
            texture,
            reference: *reference,
            surround,
        }
    }
}

/// Ground-like cells: vegetation-coloured, dark (and not the deep blue of a clear zenith) or
/// rough and not bright; a cell counts when half of the 7 x 3 cells around it do (wide, since
/// ground lies in horizontal bands).
fn ground_cells(cells: &Cells) -> Vec<bool> {
    let (cells_x, cells_y) = (cells.cells_x, cells.cells_y);
    let saturation = |c: [f32; 3]| {
        let max = c[0].max(c[1]).max(c[2]);
        let min = c[0].min(c[1]).min(c[2]);
        if max > 0.0 { (max - min) / max } else { 0.0 }
    };
    let like: Vec<bool> = (0..cells_x * cells_y)
        .map(|i| {
            let (c, l) = (cells.colour[i], cells.luminance[i]);
            let dark = l < DARK_CELL_FRACTION * cells.reference && saturation(c) < 0.45;
            let rough =
                cells.texture[i] > ROUGH_TEXTURE && l < ROUGH_MAX_LUMINANCE * cells.reference;
            !cells.surround[i] && (looks_like_vegetation(c) || dark || rough)
        })
        .collect();
    (0..cells_x * cells_y)
        .map(|i| {
            let (cx, cy) = (i % cells_x, i / cells_x);
            let (mut count, mut n) = (0, 0);
            for ny in cy.saturating_sub(1)..(cy + 2).min(cells_y) {
                for nx in cx.saturating_sub(3)..(cx + 4).min(cells_x) {
                    count += usize::from(like[ny * cells_x + nx]);
                    n += 1;
                }
            }
            2 * count >= n
        })
        .collect()
}

/// Per cell column, the horizon's cell row (`cells_y` for none): the top of the highest band of
/// ground-like cells (a ridge, a tree line) when the bottom of the column is ground too or a
/// quarter of the column below is, so that water, boats and roads between the two count as
/// ground; failing that, the highest ground-like cell below which most of the column is
/// ground-like. Ground-like cells at the top of a column are skipped: ground lies below sky
/// (they are the surround of a fisheye, or trees hanging into the frame).
fn column_horizons(cells: &Cells, ground: &[bool]) -> Vec<usize> {
    let (cells_x, cells_y) = (cells.cells_x, cells.cells_y);
    let run_length = (cells_y / 100).max(2);
    let bottom_rows = (cells_y / 10).max(1);
    let mut ground_below = vec![0_usize; cells_y + 1];
    let mut run = vec![0_usize; cells_y + 1];
    (0..cells_x)
        .map(|cx| {
            let is_ground = |cy: usize| ground[cy * cells_x + cx];
            // A column without sky or cloud is the surround of a fisheye or a tree trunk at the
            // edge: its pixels are other by their own darkness or colour, and it has no horizon
            // to spread to its neighbours.
            let Some(first_sky) = (0..cells_y).find(|&cy| !is_ground(cy)) else {
                return cells_y;
            };
            for cy in (0..cells_y).rev() {
                ground_below[cy] = ground_below[cy + 1] + usize::from(is_ground(cy));
                run[cy] = if is_ground(cy) { run[cy + 1] + 1 } else { 0 };
            }
            let fraction = |cy: usize| ground_below[cy] as f32 / (cells_y - cy) as f32;
            let bottom_is_ground = 2 * ground_below[cells_y - bottom_rows] >= bottom_rows;
            let band = (first_sky..cells_y).find(|&cy| {
                run[cy] >= run_length && (bottom_is_ground || fraction(cy) >= BAND_GROUND_FRACTION)
            });
            let strip =
                (first_sky..cells_y).find(|&cy| is_ground(cy) && fraction(cy) >= GROUND_FRACTION);
            band.into_iter().chain(strip).min().unwrap_or(cells_y)
        })
        .collect()
}

/// Smooths the horizon: a running median across columns removes isolated spikes, and a closing
/// along the rows fills deep notches in the ground narrower than a sixth of the width (columns
/// whose foot is no ground: a boat, a jetty, the sun's reflection): a cell becomes ground when
/// there is ground at its height within that span on both sides, or on the one side there is
/// when the image ends on the other. Shallow notches are left: they are the gaps between tree
/// tops.
fn smooth_horizon(horizon: &[usize], cells_y: usize) -> Vec<usize> {
    let cells_x = horizon.len();
    let median: Vec<usize> = (0..cells_x)
        .map(|cx| {
            let lo = cx.saturating_sub(HORIZON_MEDIAN_HALF_WIDTH);
            let hi = (cx + HORIZON_MEDIAN_HALF_WIDTH + 1).min(cells_x);
            let mut window: Vec<usize> = horizon[lo..hi].to_vec();
            window.sort_unstable();
            window[window.len() / 2]
        })
        .collect();
    let span = (cells_x / 6).max(1);
    let min_notch_depth = (cells_y / 20).max(1);
    let lowest = |range: &[usize]| range.iter().copied().min().unwrap_or(cells_y);
    (0..cells_x)
        .map(|cx| {
            let (has_left, has_right) = (cx >= span, cx + span < cells_x);
            let left = if has_left {
                lowest(&median[cx - span..=cx])
            } else {
                lowest(&median[..=cx])
            };
            let right = if has_right {
                lowest(&median[cx..=cx + span])
            } else {
                lowest(&median[cx..])
            };
            let closed = match (has_left, has_right) {
                (true, true) | (false, false) => left.max(right),
                (false, true) => right,
                (true, false) => left,
            };
            if median[cx].saturating_sub(closed) >= min_notch_depth {
                closed
            } else {
                median[cx]
            }
        })
        .collect()
}

/// The horizon's row in pixels for every pixel column, linear between the centres of the cell
/// columns (so that a sloping horizon has no steps); `height` where there is none.
fn pixel_horizon(horizon: &[usize], width: usize, cell: usize, height: usize) -> Vec<usize> {
    let rows: Vec<f32> = horizon
        .iter()
        .map(|&cy| (cy * cell).min(height) as f32)
        .collect();
    (0..width)
        .map(|x| {
            let f = ((x as f32 + 0.5) / cell as f32 - 0.5).clamp(0.0, (rows.len() - 1) as f32);
            let i = f.floor() as usize;
            let j = (i + 1).min(rows.len() - 1);
            let (a, b) = (rows[i], rows[j]);
            // No ground on one side: the horizon ends at this column's own cell.
            if a >= height as f32 || b >= height as f32 {
                return rows[(x / cell).min(rows.len() - 1)] as usize;
            }
            (a + (b - a) * (f - i as f32)).round() as usize
        })
        .collect()
}

/// Places the horizon to the pixel: in each column, within [`EDGE_BAND_CELLS`] cells of the
/// cell horizon, the row that best splits the column's pixels into what is above (like the sky
/// or cloud a few cells higher) and what is below (like the ground a few cells lower), by the
/// least summed squared distance of the codes to the two reference colours.
fn refine_horizon(
    codes: &[[u8; 3]],
    width: usize,
    height: usize,
    horizon: &[usize],
    cell: usize,
) -> Vec<usize> {
    let band = EDGE_BAND_CELLS * cell;
    (0..width)
        .into_par_iter()
        .map(|x| {
            let h = horizon[x];
            if h >= height || h < band || h + band >= height {
                return h;
            }
            let (lo, hi) = (h - band, h + band);
            let mean = |rows: std::ops::Range<usize>| {
                let mut sum = [0.0_f32; 3];
                let n = rows.len().max(1) as f32;
                for y in rows {
                    for (s, &v) in sum.iter_mut().zip(&codes[y * width + x]) {
                        *s += f32::from(v);
                    }
                }
                sum.map(|s| s / n)
            };
            let above = mean(lo.saturating_sub(band)..lo);
            let below = mean(hi..(hi + band).min(height));
            let distance = |y: usize, c: [f32; 3]| {
                let v = codes[y * width + x];
                (0..3)
                    .map(|k| (f32::from(v[k]) - c[k]).powi(2))
                    .sum::<f32>()
            };
            // Cost of the split at row s: rows lo..s against `above`, s..hi against `below`.
            let mut cost: f32 = (lo..hi).map(|y| distance(y, below)).sum();
            let (mut best, mut best_cost) = (lo, cost);
            for s in lo..hi {
                cost += distance(s, above) - distance(s, below);
                if cost < best_cost {
                    (best, best_cost) = (s + 1, cost);
                }
            }
            best
        })
        .collect()
}

/// Marks the sun and its glare as other: the largest compact blob of clipped pixels (every code
/// at least [`CLIPPED_CODE`]), and the disc around its centre out to where the glare has faded
/// (see [`GLARE_FALLOFF`]).
fn mark_glare(codes: &[[u8; 3]], width: usize, height: usize, other: &mut [bool]) {
    let clipped: Vec<bool> = codes
        .iter()
        .map(|c| c.iter().all(|&v| v >= CLIPPED_CODE))
        .collect();
    let (labels, sizes) =
        super::morph::components(&clipped, width, height, super::morph::Connectivity::Eight);
    let Some((index, &size)) = sizes.iter().enumerate().max_by_key(|(_, s)| **s) else {
        return;
    };
    if (size as f64) < MIN_SUN_FRACTION * (width * height) as f64 {
        return;
    }
    let label = index as u32 + 1;
    let (mut x0, mut x1, mut y0, mut y1) = (width, 0, height, 0);
    let (mut sx, mut sy) = (0.0_f64, 0.0_f64);
    for (p, _) in labels.iter().enumerate().filter(|(_, l)| **l == label) {
        let (x, y) = (p % width, p / width);
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        sx += x as f64;
        sy += y as f64;
    }
    let box_area = ((x1 - x0 + 1) * (y1 - y0 + 1)) as f64;
    if (size as f64) < MIN_SUN_FILL * box_area {
        return;
    }
    let (cx, cy) = (sx / size as f64, sy / size as f64);
    let disc_radius = ((size as f64) / std::f64::consts::PI).sqrt();
    // A blob whose surround stays bright is the clipped top of a cloud, not the sun.
    let Some(radius) = glare_radius(codes, width, height, (cx, cy), disc_radius) else {
        return;
    };
    for (p, o) in other.iter_mut().enumerate() {
        let (dx, dy) = ((p % width) as f64 - cx, (p / width) as f64 - cy);
        if dx * dx + dy * dy <= radius * radius {
            *o = true;
        }
    }
}

/// How far the glare around a sun disc at `centre` reaches: the first ring (one disc radius
/// wide steps) whose mean code has fallen [`GLARE_FALLOFF`] of the way from the clipped level to
/// the photo's median. None when no ring within a quarter of the frame's short side has: the
/// glare of the sun fades, the bright cloud around a clipped cloud top does not.
fn glare_radius(
    codes: &[[u8; 3]],
    width: usize,
    height: usize,
    centre: (f64, f64),
    disc_radius: f64,
) -> Option<f64> {
    let mean_code = |c: &[u8; 3]| (f32::from(c[0]) + f32::from(c[1]) + f32::from(c[2])) / 3.0;
    let mut levels: Vec<f32> = codes.iter().step_by(7).map(mean_code).collect();
    let median = super::fit::median(&mut levels);
    let target = f32::from(CLIPPED_CODE) - GLARE_FALLOFF * (f32::from(CLIPPED_CODE) - median);
    let step = disc_radius.max(2.0);
    let max_radius = 0.25 * width.min(height) as f64;
    let mut inner = disc_radius;
    while inner < max_radius {
        let outer = inner + step;
        let (mut sum, mut n) = (0.0_f32, 0.0_f32);
        let (xa, xb) = (
            (centre.0 - outer).max(0.0) as usize,
            ((centre.0 + outer) as usize).min(width - 1),
        );
        let (ya, yb) = (
            (centre.1 - outer).max(0.0) as usize,
            ((centre.1 + outer) as usize).min(height - 1),
        );
        for y in ya..=yb {
            for x in xa..=xb {
                let (dx, dy) = (x as f64 - centre.0, y as f64 - centre.1);
                let r2 = dx * dx + dy * dy;
                if r2 >= inner * inner && r2 < outer * outer {
                    sum += mean_code(&codes[y * width + x]);
                    n += 1.0;
                }
            }
        }
        if n > 0.0 && sum / n <= target {
            return Some(inner);
        }
        inner = outer;
    }
    None
}
