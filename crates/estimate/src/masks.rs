//! Cloud masks compared: how well the photo's and the render's agree, and which of the photo's
//! cloud pixels depart visibly from the sky.

use cloudfit_histogram::srgb_code;

use crate::pipeline::VISIBILITY_THRESHOLD;

/// The row-major indices of the pixels where `mask` holds.
pub(crate) fn mask_pixels(mask: &[bool]) -> Vec<u32> {
    (0..mask.len() as u32)
        .filter(|&p| mask[p as usize])
        .collect()
}

/// The pixels of `mask` whose code departs from the sky behind it by at least
/// [`VISIBILITY_THRESHOLD`] in some channel.
pub(crate) fn visible_in_photo(mask: &[bool], codes: &[[u8; 3]], sky: &[[f32; 3]]) -> Vec<bool> {
    mask.iter()
        .zip(codes)
        .zip(sky)
        .map(|((&keep, code), sky)| {
            let departure = (0..3)
                .map(|c| (i32::from(code[c]) - i32::from(srgb_code(sky[c]))).abs())
                .max()
                .unwrap_or(0);
            keep && f64::from(departure) >= VISIBILITY_THRESHOLD
        })
        .collect()
}

/// How far apart two cloud masks lie, up to [`ALIGNED_WITHIN_PIXELS`] (their edges may differ
/// by that much, as a mask drawn by hand or found in the photo does from the render's cloud).
pub const ALIGNED_WITHIN_PIXELS: usize = 3;

/// How well the photo's cloud mask and the render's cloud pixels agree.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaskAlignment {
    /// Intersection over union.
    pub iou: f64,
    /// The smaller of the fractions of either mask's pixels that lie within
    /// [`ALIGNED_WITHIN_PIXELS`] (in both axes) of a pixel of the other.
    pub within: f64,
}

impl MaskAlignment {
    /// How well `photo` (the photo's cloud mask) and `render` (the render's cloud pixels) agree,
    /// both row major over `width x height`.
    pub(crate) fn of(photo: &[bool], render: &[bool], width: usize, height: usize) -> Self {
        let near_render = grown(render, width, height, ALIGNED_WITHIN_PIXELS);
        let near_photo = grown(photo, width, height, ALIGNED_WITHIN_PIXELS);
        let fraction_near = |mask: &[bool], near: &[bool]| {
            let total = mask.iter().filter(|&&m| m).count();
            let close = mask.iter().zip(near).filter(|&(&m, &n)| m && n).count();
            if total == 0 {
                0.0
            } else {
                close as f64 / total as f64
            }
        };
        Self {
            iou: mask_overlap(photo, render),
            within: fraction_near(photo, &near_render).min(fraction_near(render, &near_photo)),
        }
    }

    /// Whether the photo shows the volume's own cloud through the scene's camera.
    pub fn aligned(&self) -> bool {
        self.within >= crate::PIXEL_MATCH_OVERLAP
    }
}

/// `mask` grown by `radius` pixels in both axes (a square of side `2 radius + 1`), by a
/// running maximum along rows, then along columns.
pub(crate) fn grown(mask: &[bool], width: usize, height: usize, radius: usize) -> Vec<bool> {
    let run = |line: &[bool]| -> Vec<bool> {
        let n = line.len();
        let mut out = vec![false; n];
        let mut last_set: Option<usize> = None;
        // Forward: within `radius` after a set pixel; backward: within `radius` before one.
        for i in 0..n {
            if line[i] {
                last_set = Some(i);
            }
            out[i] = last_set.is_some_and(|j| i - j <= radius);
        }
        let mut next_set: Option<usize> = None;
        for i in (0..n).rev() {
            if line[i] {
                next_set = Some(i);
            }
            out[i] |= next_set.is_some_and(|j| j - i <= radius);
        }
        out
    };
    let mut rows = Vec::with_capacity(mask.len());
    for y in 0..height {
        rows.extend(run(&mask[y * width..(y + 1) * width]));
    }
    let mut out = rows.clone();
    for x in 0..width {
        let column: Vec<bool> = (0..height).map(|y| rows[y * width + x]).collect();
        for (y, v) in run(&column).into_iter().enumerate() {
            out[y * width + x] = v;
        }
    }
    out
}

/// Intersection over union of two masks (1 when both are empty).
fn mask_overlap(a: &[bool], b: &[bool]) -> f64 {
    let (mut both, mut either) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        both += usize::from(x && y);
        either += usize::from(x || y);
    }
    if either == 0 {
        1.0
    } else {
        both as f64 / either as f64
    }
}
