//! Colour evidence for the segmentation: how much of the clear sky's colour a pixel keeps.
//!
//! Clear sky is coloured (blue by day, orange at sunset) and cloud is nearly neutral (white,
//! grey or black), so a pixel's saturation along the sky's hue separates the two whatever the
//! exposure: the normalised blue-red ratio of the colour-ratio methods, turned toward whichever
//! hue the sky has.

/// Bins of the sky-saturation histogram, over [`HISTOGRAM_LOW`, `HISTOGRAM_HIGH`).
const BINS: usize = 512;
const HISTOGRAM_LOW: f32 = -0.5;
const HISTOGRAM_HIGH: f32 = 1.5;
/// Code values added to a pixel's mean before dividing by it, so that dark colours (a slate-grey
/// cloud base, noise over a mean of a few codes) count as less saturated than the same hue in
/// daylight.
const DARK_OFFSET: f32 = 64.0;
/// The sky's hue is the mean chroma direction of the most colourful fifth of the usable pixels.
const HUE_QUANTILE: f64 = 0.8;
/// The histogram of the sky saturation is called two-class when Otsu's split explains at least
/// this fraction of its variance ...
const MIN_SEPARATION: f64 = 0.6;
/// ... and then the threshold is Otsu's, held within these bounds; a one-class histogram (a
/// clear or an overcast sky) is cut at the fixed threshold.
const MIN_THRESHOLD: f32 = 0.075;
const MAX_THRESHOLD: f32 = 0.26;
const FIXED_THRESHOLD: f32 = 0.16;

/// The sky's hue and the threshold of sky saturation between cloud and sky for one photo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SkyColour {
    /// Unit vector in RGB along which the sky departs from grey.
    pub hue: [f32; 3],
    /// Pixels of lower sky saturation than this look like cloud.
    pub threshold: f32,
}

impl SkyColour {
    /// The sky saturation `s = ((c - m) . hue) / (m + 64)` of code values `c` with mean `m`: 0
    /// for grey, about 0.2 to 0.6 for a clear blue sky, negative for colours opposite the sky's.
    #[inline]
    pub fn saturation(&self, c: [f32; 3]) -> f32 {
        let mean = (c[0] + c[1] + c[2]) / 3.0;
        let along =
            (c[0] - mean) * self.hue[0] + (c[1] - mean) * self.hue[1] + (c[2] - mean) * self.hue[2];
        along / (mean + DARK_OFFSET)
    }
}

/// The sky colour of the usable pixels of a photo: the hue of its most colourful pixels and the
/// threshold between its two populations of sky saturation (see the module docs). None when no
/// pixel is usable.
pub(crate) fn sky_colour(codes: &[[u8; 3]], usable: &[bool]) -> Option<SkyColour> {
    let hue = sky_hue(codes, usable)?;
    let mut colour = SkyColour {
        hue,
        threshold: FIXED_THRESHOLD,
    };
    let mut histogram = vec![0_u64; BINS];
    for (code, _) in codes.iter().zip(usable).filter(|(_, u)| **u) {
        histogram[bin(colour.saturation(code.map(f32::from)))] += 1;
    }
    if let Some((split, separation)) = otsu(&histogram)
        && separation >= MIN_SEPARATION
    {
        colour.threshold = value_of_bin(split).clamp(MIN_THRESHOLD, MAX_THRESHOLD);
    }
    Some(colour)
}

/// The mean chroma direction `c - mean(c)` of the usable pixels whose chroma (`max - min`) is
/// in the top fifth, normalised; blue `(-1, 0, 1) / sqrt 2` when they are all grey.
fn sky_hue(codes: &[[u8; 3]], usable: &[bool]) -> Option<[f32; 3]> {
    let chroma = |c: &[u8; 3]| c.iter().max().unwrap_or(&0) - c.iter().min().unwrap_or(&0);
    let mut counts = [0_u64; 256];
    for (code, _) in codes.iter().zip(usable).filter(|(_, u)| **u) {
        counts[usize::from(chroma(code))] += 1;
    }
    let total: u64 = counts.iter().sum();
    if total == 0 {
        return None;
    }
    let mut seen = 0;
    let mut cut = 0;
    for (value, &n) in counts.iter().enumerate() {
        seen += n;
        if seen as f64 >= HUE_QUANTILE * total as f64 {
            cut = value as u8;
            break;
        }
    }
    let mut sum = [0.0_f64; 3];
    for (code, _) in codes.iter().zip(usable).filter(|(_, u)| **u) {
        if chroma(code) >= cut {
            let mean = code.iter().map(|&v| f64::from(v)).sum::<f64>() / 3.0;
            for k in 0..3 {
                sum[k] += f64::from(code[k]) - mean;
            }
        }
    }
    let norm = sum.iter().map(|s| s * s).sum::<f64>().sqrt();
    if norm < 1e-6 {
        let h = std::f32::consts::FRAC_1_SQRT_2;
        return Some([-h, 0.0, h]);
    }
    Some(sum.map(|s| (s / norm) as f32))
}

#[inline]
fn bin(value: f32) -> usize {
    let t = (value - HISTOGRAM_LOW) / (HISTOGRAM_HIGH - HISTOGRAM_LOW);
    ((t * BINS as f32).max(0.0) as usize).min(BINS - 1)
}

/// The value at the upper edge of bin `i`.
fn value_of_bin(i: usize) -> f32 {
    HISTOGRAM_LOW + (i + 1) as f32 * (HISTOGRAM_HIGH - HISTOGRAM_LOW) / BINS as f32
}

/// Otsu's split of a histogram: the last bin of the lower class, and the fraction of the
/// variance the split explains (between-class over total). None for fewer than two occupied
/// bins.
pub(crate) fn otsu(histogram: &[u64]) -> Option<(usize, f64)> {
    let total: f64 = histogram.iter().map(|&n| n as f64).sum();
    if histogram.iter().filter(|&&n| n > 0).count() < 2 {
        return None;
    }
    let sum: f64 = histogram
        .iter()
        .enumerate()
        .map(|(i, &n)| i as f64 * n as f64)
        .sum();
    let mean = sum / total;
    let variance = histogram
        .iter()
        .enumerate()
        .map(|(i, &n)| n as f64 * (i as f64 - mean).powi(2))
        .sum::<f64>()
        / total;
    let (mut below, mut sum_below) = (0.0_f64, 0.0_f64);
    let mut best = (0.0_f64, 0_usize);
    for (i, &n) in histogram.iter().enumerate().take(histogram.len() - 1) {
        below += n as f64;
        sum_below += i as f64 * n as f64;
        let above = total - below;
        if below == 0.0 || above == 0.0 {
            continue;
        }
        let (w0, w1) = (below / total, above / total);
        let between = w0 * w1 * (sum_below / below - (sum - sum_below) / above).powi(2);
        if between > best.0 {
            best = (between, i);
        }
    }
    (variance > 0.0).then(|| (best.1, best.0 / variance))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blue_sky_and_white_cloud_are_split_between_them() {
        let mut codes = vec![[90_u8, 140, 220]; 600];
        codes.extend(vec![[230_u8, 232, 236]; 400]);
        let usable = vec![true; codes.len()];
        let colour = sky_colour(&codes, &usable).unwrap();
        let sky = colour.saturation([90.0, 140.0, 220.0]);
        let cloud = colour.saturation([230.0, 232.0, 236.0]);
        assert!(sky > 0.4 && cloud.abs() < 0.03, "{sky} {cloud}");
        assert!(cloud < colour.threshold && colour.threshold < sky);
        // An orange sunset sky turns the hue around.
        let sunset = vec![[240_u8, 150, 80]; 10];
        let colour = sky_colour(&sunset, &[true; 10]).unwrap();
        assert!(colour.hue[0] > 0.5 && colour.hue[2] < -0.5);
        assert!(colour.saturation([240.0, 150.0, 80.0]) > 0.4);
    }

    #[test]
    fn otsu_splits_two_humps_and_measures_their_separation() {
        let mut histogram = vec![0_u64; 16];
        histogram[2] = 50;
        histogram[12] = 50;
        let (split, separation) = otsu(&histogram).unwrap();
        assert!((2..12).contains(&split));
        assert!((separation - 1.0).abs() < 1e-9);
        assert!(otsu(&[0, 5, 0]).is_none());
    }
}
