//! The cloud image: each cloud pixel's opacity and the light the cloud itself sends, read from
//! the photo and the sky behind the cloud.

use serde::Serialize;

/// Below this squared sine of the angle between the cloud's colour and the sky's, the two
/// cannot be told apart (a grey sky behind a grey cloud) and the pixel counts as opaque.
const MIN_COLOUR_SEPARATION: f64 = 1e-4;

/// The weight of the opaque guess in the per-pixel fit, relative to the sky's radiance squared:
/// it keeps the fit stable where the cloud's colour is close to the sky's. It scales the sky's
/// share `1 - opacity` by `s / (s + OPAQUE_PRIOR)`, with `s` the squared sine of the angle
/// between the cloud's colour and the sky's (about 0.3 for a white cloud on a blue sky).
const OPAQUE_PRIOR: f64 = 0.002;

/// The fraction of the cloud's pixels taken as its most opaque (whose opacity all others are
/// measured against): the top tenth.
const OPAQUE_QUANTILE: f64 = 0.9;

/// The cloud image of ref. 11: per pixel of the photo, how much of the sky the cloud hides and
/// how much light it sends itself.
///
/// Under single scattering a cloud pixel's radiance is the cloud's own light plus the sky seen
/// through it, `photo = intensity * colour + (1 - opacity) * sky` (haze in front of the cloud
/// mixes in more sky, which only scales both terms). With the cloud's colour the same in every
/// pixel (the sun's colour: every term of the cloud's light is proportional to it), each pixel's
/// three channels give `intensity` and `opacity` by least squares.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CloudImage {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Opacity in `[0, 1]` per pixel, relative to the cloud's most opaque pixels (haze between
    /// the camera and the cloud lets some sky through everywhere; that part is divided out);
    /// 0 off the cloud.
    #[serde(skip)]
    pub opacity: Vec<f32>,
    /// The cloud's own radiance per pixel (linear, along [`CloudImage::colour`]); 0 off the cloud.
    #[serde(skip)]
    pub intensity: Vec<f32>,
    /// The cloud's colour: linear RGB of unit largest component.
    pub colour: [f64; 3],
    /// The opacity that the most opaque tenth of the cloud reaches before the division (the
    /// haze's transmittance, where the cloud's core is opaque).
    pub core_opacity: f64,
}

/// The cloud image of the `mask` pixels of `linear` (the photo's linear radiance) over `sky`.
pub fn cloud_image(
    linear: &[[f32; 3]],
    sky: &[[f32; 3]],
    mask: &[bool],
    width: usize,
    height: usize,
) -> CloudImage {
    // First with a grey cloud, then with the colour of the most opaque pixels' own light.
    let grey = [1.0; 3];
    let first = fit_all(linear, sky, mask, grey);
    let core = opaque_level(&first.0, mask);
    let mut own = [0.0f64; 3];
    for (p, &cloud) in mask.iter().enumerate() {
        if cloud && f64::from(first.0[p]) >= 0.95 * core {
            for (c, total) in own.iter_mut().enumerate() {
                let through = (1.0 - f64::from(first.0[p])) * f64::from(sky[p][c]);
                *total += (f64::from(linear[p][c]) - through).max(0.0);
            }
        }
    }
    let largest = own.iter().copied().fold(0.0, f64::max);
    let colour = if largest > 0.0 {
        own.map(|c| (c / largest).max(1e-3))
    } else {
        grey
    };
    let (mut opacity, intensity) = fit_all(linear, sky, mask, colour);
    let core_opacity = opaque_level(&opacity, mask);
    if core_opacity > 0.05 {
        for (o, &cloud) in opacity.iter_mut().zip(mask) {
            *o = if cloud {
                (f64::from(*o) / core_opacity).min(1.0) as f32
            } else {
                0.0
            };
        }
    } else {
        // Nothing in the photo tells the cloud from the sky: take the whole cloud as opaque.
        for (o, &cloud) in opacity.iter_mut().zip(mask) {
            *o = f32::from(u8::from(cloud));
        }
    }
    CloudImage {
        width,
        height,
        opacity,
        intensity,
        colour,
        core_opacity,
    }
}

/// The opacity reached by the most opaque [`OPAQUE_QUANTILE`] of the cloud's pixels.
fn opaque_level(opacity: &[f32], mask: &[bool]) -> f64 {
    let mut values: Vec<f32> = opacity
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .map(|(o, _)| *o)
        .collect();
    if values.is_empty() {
        return 1.0;
    }
    let at = ((values.len() - 1) as f64 * OPAQUE_QUANTILE).round() as usize;
    let (_, value, _) = values.select_nth_unstable_by(at, f32::total_cmp);
    f64::from(*value)
}

/// Opacity and intensity of every mask pixel for a cloud of colour `colour`.
fn fit_all(
    linear: &[[f32; 3]],
    sky: &[[f32; 3]],
    mask: &[bool],
    colour: [f64; 3],
) -> (Vec<f32>, Vec<f32>) {
    let mut opacity = vec![0.0f32; mask.len()];
    let mut intensity = vec![0.0f32; mask.len()];
    for p in 0..mask.len() {
        if mask[p] {
            let (o, i) = fit_pixel(linear[p].map(f64::from), sky[p].map(f64::from), colour);
            opacity[p] = o as f32;
            intensity[p] = i as f32;
        }
    }
    (opacity, intensity)
}

/// `photo = a * colour + b * sky` by least squares with `a >= 0`, `b` in `[0, 1]` and a weak
/// pull of `b` toward 0 (opaque): returns `(1 - b, a)`.
fn fit_pixel(photo: [f64; 3], sky: [f64; 3], colour: [f64; 3]) -> (f64, f64) {
    let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
    let (cc, ss, cs) = (dot(colour, colour), dot(sky, sky), dot(colour, sky));
    let (pc, ps) = (dot(photo, colour), dot(photo, sky));
    let own_only = || (1.0, (pc / cc).max(0.0));
    if ss <= 0.0 || 1.0 - cs * cs / (cc * ss) < MIN_COLOUR_SEPARATION {
        return own_only();
    }
    // Normal equations of |photo - a c - b s|^2 + prior * |s|^2 b^2.
    let s_weight = ss * (1.0 + OPAQUE_PRIOR);
    let det = cc * s_weight - cs * cs;
    let mut a = (pc * s_weight - cs * ps) / det;
    let mut b = (cc * ps - cs * pc) / det;
    if b < 0.0 {
        return own_only();
    }
    if b > 1.0 {
        b = 1.0;
        a = ((pc - cs) / cc).max(0.0);
    }
    if a < 0.0 {
        // No light of its own: only the sky, dimmed.
        a = 0.0;
        b = (ps / s_weight).clamp(0.0, 1.0);
    }
    (1.0 - b, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pixel_of_known_opacity_and_intensity_is_read_back() {
        let sky = [0.2, 0.35, 0.8];
        let colour = [1.0, 0.95, 0.85];
        for (opacity, intensity) in [(1.0, 0.7), (0.6, 0.4), (0.2, 0.1), (0.9, 0.05)] {
            let photo: [f64; 3] =
                std::array::from_fn(|c| intensity * colour[c] + (1.0 - opacity) * sky[c]);
            let (o, i) = fit_pixel(photo, sky, colour);
            // The opaque prior scales the sky's share by s / (s + prior), s = 0.30 here.
            assert!((o - opacity).abs() < 0.02, "{o} against {opacity}");
            assert!((i - intensity).abs() < 0.02, "{i} against {intensity}");
        }
    }

    #[test]
    fn a_grey_sky_behind_a_grey_cloud_is_opaque() {
        let (o, i) = fit_pixel([0.5; 3], [0.4; 3], [1.0; 3]);
        assert_eq!(o, 1.0);
        assert!((i - 0.5).abs() < 1e-12);
    }
}
