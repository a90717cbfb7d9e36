//! Image tools the shape is built from: the exact Euclidean distance transform, connected
//! components and a masked box mean. Images are row major, `y * width + x`.

/// `f64` large enough to stand for "no feature" in a squared distance, yet finite.
const FAR: f64 = 1e12;

/// The exact Euclidean distance, in pixels, from each pixel's centre to the centre of the nearest
/// pixel where `feature` is true (`f64::INFINITY` in an image without features).
///
/// Separable: the squared distance along each row, then, per column, the lower envelope of the
/// parabolas `(y - q)^2 + row(q)` (Felzenszwalb and Huttenlocher's method, linear time).
pub fn distance_to(feature: &[bool], width: usize, height: usize) -> Vec<f32> {
    let mut squared = vec![FAR; width * height];
    // Rows: the distance to the nearest feature on the row, as a squared distance.
    let mut line = vec![0.0; width.max(height)];
    let mut out = vec![0.0; width.max(height)];
    let mut scratch = Envelope::new(width.max(height));
    for y in 0..height {
        for x in 0..width {
            line[x] = if feature[y * width + x] { 0.0 } else { FAR };
        }
        scratch.transform(&line[..width], &mut out[..width]);
        squared[y * width..(y + 1) * width].copy_from_slice(&out[..width]);
    }
    // Columns: the envelope of the rows' squared distances.
    for x in 0..width {
        for y in 0..height {
            line[y] = squared[y * width + x];
        }
        scratch.transform(&line[..height], &mut out[..height]);
        for y in 0..height {
            squared[y * width + x] = out[y];
        }
    }
    squared
        .iter()
        .map(|&d| {
            if d >= FAR * 0.5 {
                f32::INFINITY
            } else {
                d.sqrt() as f32
            }
        })
        .collect()
}

/// The lower envelope of parabolas, reused across lines.
struct Envelope {
    vertices: Vec<usize>,
    bounds: Vec<f64>,
}

impl Envelope {
    fn new(n: usize) -> Self {
        Self {
            vertices: vec![0; n],
            bounds: vec![0.0; n + 1],
        }
    }

    /// `out[q] = min_p (q - p)^2 + f[p]`.
    fn transform(&mut self, f: &[f64], out: &mut [f64]) {
        let n = f.len();
        if n == 0 {
            return;
        }
        let (v, z) = (&mut self.vertices, &mut self.bounds);
        // Where the parabolas of vertices q and p meet.
        let meet = |q: usize, p: usize| {
            let (qf, pf) = (q as f64, p as f64);
            ((f[q] + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf))
        };
        let mut k = 0usize;
        v[0] = 0;
        z[0] = f64::NEG_INFINITY;
        z[1] = f64::INFINITY;
        for q in 1..n {
            let mut s = meet(q, v[k]);
            // z[0] is minus infinity, so this stops at k = 0 at the latest.
            while s <= z[k] {
                k -= 1;
                s = meet(q, v[k]);
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
        }
        let mut k = 0;
        for (q, value) in out.iter_mut().enumerate() {
            while z[k + 1] < q as f64 {
                k += 1;
            }
            let d = q as f64 - v[k] as f64;
            *value = (d * d + f[v[k]]).min(FAR);
        }
    }
}

/// The 8-connected components of `mask`: a label per pixel (`u32::MAX` off the mask) and, per
/// label, its pixel count.
pub fn components(mask: &[bool], width: usize, height: usize) -> (Vec<u32>, Vec<usize>) {
    let mut labels = vec![u32::MAX; mask.len()];
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || labels[start] != u32::MAX {
            continue;
        }
        let label = sizes.len() as u32;
        labels[start] = label;
        stack.push(start);
        let mut size = 0;
        while let Some(p) = stack.pop() {
            size += 1;
            let (x, y) = ((p % width) as isize, (p / width) as isize);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= width as isize || ny >= height as isize {
                        continue;
                    }
                    let n = ny as usize * width + nx as usize;
                    if mask[n] && labels[n] == u32::MAX {
                        labels[n] = label;
                        stack.push(n);
                    }
                }
            }
        }
        sizes.push(size);
    }
    (labels, sizes)
}

/// The mean of `values` over the pixels of `weight > 0` in the `(2 radius + 1)^2` box around
/// each pixel, weighted by `weight`; 0 where the box holds no weight. Summed-area tables in f64.
pub fn masked_box_mean(
    values: &[f32],
    weight: &[f32],
    width: usize,
    height: usize,
    radius: usize,
) -> Vec<f32> {
    let stride = width + 1;
    let mut sum = vec![0.0f64; stride * (height + 1)];
    let mut total = vec![0.0f64; stride * (height + 1)];
    for y in 0..height {
        let (mut row_sum, mut row_total) = (0.0, 0.0);
        for x in 0..width {
            let p = y * width + x;
            row_sum += f64::from(values[p] * weight[p]);
            row_total += f64::from(weight[p]);
            let at = (y + 1) * stride + x + 1;
            sum[at] = sum[at - stride] + row_sum;
            total[at] = total[at - stride] + row_total;
        }
    }
    let boxed = |table: &[f64], x0: usize, y0: usize, x1: usize, y1: usize| {
        table[y1 * stride + x1] - table[y0 * stride + x1] - table[y1 * stride + x0]
            + table[y0 * stride + x0]
    };
    (0..width * height)
        .map(|p| {
            let (x, y) = (p % width, p / width);
            let (x0, y0) = (x.saturating_sub(radius), y.saturating_sub(radius));
            let (x1, y1) = ((x + radius + 1).min(width), (y + radius + 1).min(height));
            let w = boxed(&total, x0, y0, x1, y1);
            if w > 1e-9 {
                (boxed(&sum, x0, y0, x1, y1) / w) as f32
            } else {
                0.0
            }
        })
        .collect()
}

/// `mask` grown by `radius` pixels (a square of side `2 radius + 1`).
pub fn dilated(mask: &[bool], width: usize, height: usize, radius: usize) -> Vec<bool> {
    let ones: Vec<f32> = mask.iter().map(|&m| f32::from(u8::from(m))).collect();
    let all = vec![1.0f32; mask.len()];
    masked_box_mean(&ones, &all, width, height, radius)
        .iter()
        .map(|&m| m > 0.0)
        .collect()
}
