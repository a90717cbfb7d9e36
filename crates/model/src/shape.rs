//! The cloud's shape in the image: per working pixel, where the silhouette's edge lies (a signed
//! distance), how deep the cloud is along the view axis, and how much of its full density a
//! column carries; per cloud (connected component), the row of its flat base.

use crate::cloud_image::CloudImage;
use crate::distance::{components, distance_to, masked_box_mean};

/// Opacity from which a column is taken as fully dense: above it the photo cannot tell optical
/// depths apart (an opacity of 0.97 is an optical depth of 3.5).
const OPAQUE_FROM: f64 = 0.8;
/// Opacity below which a column's mass follows the photo's opacity alone; between this and
/// [`OPAQUE_FROM`] the two blend smoothly.
const TRANSLUCENT_BELOW: f64 = 0.5;
/// The least fraction of the full density a column of the cloud keeps, so that every pixel of
/// the mask stays cloud in the render.
const MIN_MASS_FACTOR: f32 = 0.02;
/// The thickness modulation by the photo's intensity stays within these factors.
const DETAIL_RANGE: (f64, f64) = (0.6, 1.4);

/// The shape's settings, in the units of the working image.
pub(crate) struct ShapeSettings {
    /// Pixels per voxel at the cloud's mid-plane.
    pub pixels_per_voxel: f64,
    /// The extinction at which a translucent column's opacity equals the photo's.
    pub reference_extinction: f64,
    /// The density of an opaque column.
    pub core_density: f64,
    /// How strongly the intensity modulates the thickness (0: not at all).
    pub detail: f64,
}

/// The shape on the working image, row major.
pub(crate) struct Shape {
    pub width: usize,
    pub height: usize,
    /// Distance in pixels to the silhouette's edge: positive inside the mask, negative outside;
    /// the edge (0) lies half a pixel beyond the last cloud pixel's centre.
    pub signed_distance: Vec<f32>,
    /// The cloud's depth along the view axis at its mid-plane, in pixels of that plane; 0 off
    /// the cloud.
    pub thickness: Vec<f32>,
    /// The fraction of the full density a column carries, in `(0, 1]` on the cloud.
    pub mass_factor: Vec<f32>,
    /// The component (cloud) of each pixel, `u32::MAX` off the cloud.
    pub label: Vec<u32>,
    /// Per component, its lowest row (the largest `y`): where its flat base lies.
    pub base_row: Vec<usize>,
}

/// The shape of the cloud `mask` (with `other` marking pixels that hide the sky without being
/// cloud: ground, trees; they are no edge of the cloud's shape) from its cloud image.
pub(crate) fn shape(
    mask: &[bool],
    other: &[bool],
    image: &CloudImage,
    settings: &ShapeSettings,
) -> Shape {
    let (width, height) = (image.width, image.height);
    let (label, sizes) = components(mask, width, height);
    let count = sizes.len();
    let mut base_row = vec![0usize; count];
    let mut columns = vec![(usize::MAX, 0usize); count];
    for (p, &l) in label.iter().enumerate() {
        if l != u32::MAX {
            let (x, y) = (p % width, p / width);
            let c = l as usize;
            base_row[c] = base_row[c].max(y);
            columns[c] = (columns[c].0.min(x), columns[c].1.max(x));
        }
    }
    // The sky is the only edge of the shape: not ground, not the frame.
    let sky: Vec<bool> = (0..mask.len()).map(|p| !mask[p] && !other[p]).collect();
    let plain = distance_to(&sky, width, height);
    let radius = per_component_max(&plain, &label, count);
    // A flat base: the sky just below each cloud's lowest row is no edge either, for as far
    // as the cloud's radius, so that the cloud keeps its full depth down to its base.
    let mut edge = sky;
    for c in 0..count {
        let band = radius[c].min(height as f64).ceil() as usize;
        let (x0, x1) = columns[c];
        for y in base_row[c] + 1..(base_row[c] + 1 + band).min(height) {
            for flag in &mut edge[y * width + x0..=y * width + x1] {
                *flag = false;
            }
        }
    }
    let inner = distance_to(&edge, width, height);
    let radius = per_component_max(&inner, &label, count);
    let mut thickness = vec![0.0f32; mask.len()];
    for (p, &l) in label.iter().enumerate() {
        if l == u32::MAX {
            continue;
        }
        // A round profile: a sphere of the cloud's radius R seen from the side is
        // 2 sqrt(d (2R - d)) deep at distance d from its outline.
        let r = radius[l as usize];
        let d = (f64::from(inner[p]) - 0.5).clamp(0.0, r);
        thickness[p] = (2.0 * (d * (2.0 * r - d)).max(0.0).sqrt()) as f32;
    }
    apply_detail(&mut thickness, mask, image, &radius, settings.detail);
    let mass_factor = mass_factors(&thickness, image, settings);
    let signed_distance = signed_distance(mask, width, height);
    Shape {
        width,
        height,
        signed_distance,
        thickness,
        mass_factor,
        label,
        base_row,
    }
}

/// The largest finite `distance` per component (its inscribed radius), at least one pixel;
/// a component with no edge in reach gets its pixel count's square root.
fn per_component_max(distance: &[f32], label: &[u32], count: usize) -> Vec<f64> {
    let mut radius = vec![0.0f64; count];
    let mut pixels = vec![0usize; count];
    for (p, &l) in label.iter().enumerate() {
        if l != u32::MAX {
            let c = l as usize;
            pixels[c] += 1;
            if distance[p].is_finite() {
                radius[c] = radius[c].max(f64::from(distance[p]) - 0.5);
            }
        }
    }
    radius
        .iter()
        .zip(&pixels)
        .map(|(&r, &n)| {
            if r > 0.0 {
                r.max(1.0)
            } else {
                (n as f64).sqrt().max(1.0)
            }
        })
        .collect()
}

/// Thicker where the photo is brighter than around it, thinner where darker (ref. 11's rule
/// that a cumulus is thick where it is bright): the surface detail.
fn apply_detail(
    thickness: &mut [f32],
    mask: &[bool],
    image: &CloudImage,
    radius: &[f64],
    detail: f64,
) {
    if detail <= 0.0 {
        return;
    }
    let largest = radius.iter().copied().fold(1.0, f64::max);
    let blur = (largest / 3.0).clamp(2.0, 40.0) as usize;
    let weight: Vec<f32> = mask.iter().map(|&m| f32::from(u8::from(m))).collect();
    let local = masked_box_mean(&image.intensity, &weight, image.width, image.height, blur);
    for p in 0..thickness.len() {
        if mask[p] && local[p] > 0.0 {
            let relative = f64::from(image.intensity[p] / local[p]);
            let factor = (1.0 + detail * (relative - 1.0)).clamp(DETAIL_RANGE.0, DETAIL_RANGE.1);
            thickness[p] = (f64::from(thickness[p]) * factor) as f32;
        }
    }
}

/// Per column, the fraction of the full density that gives the photo's opacity at the
/// reference extinction where the photo shows the cloud translucent, and 1 where opaque.
fn mass_factors(thickness: &[f32], image: &CloudImage, settings: &ShapeSettings) -> Vec<f32> {
    thickness
        .iter()
        .zip(&image.opacity)
        .map(|(&t, &opacity)| {
            if t <= 0.0 {
                return 0.0;
            }
            let opacity = f64::from(opacity).clamp(0.0, 0.999);
            let depth_voxels = f64::from(t) / settings.pixels_per_voxel;
            let full_mass = settings.core_density * depth_voxels;
            let photo_mass = -(1.0 - opacity).ln() / settings.reference_extinction;
            let translucent = (photo_mass / full_mass).min(1.0);
            let w = smoothstep((opacity - TRANSLUCENT_BELOW) / (OPAQUE_FROM - TRANSLUCENT_BELOW));
            ((1.0 - w) * translucent + w).max(f64::from(MIN_MASS_FACTOR)) as f32
        })
        .collect()
}

/// The signed distance of [`Shape::signed_distance`].
fn signed_distance(mask: &[bool], width: usize, height: usize) -> Vec<f32> {
    let outside: Vec<bool> = mask.iter().map(|&m| !m).collect();
    let to_outside = distance_to(&outside, width, height);
    let to_inside = distance_to(mask, width, height);
    (0..mask.len())
        .map(|p| {
            if mask[p] {
                // No outside pixel at all (a mask of the whole frame): far inside.
                (to_outside[p] - 0.5).min(1e6)
            } else {
                -(to_inside[p] - 0.5).min(1e6)
            }
        })
        .collect()
}

/// `3x^2 - 2x^3` on `[0, 1]`, 0 below, 1 above.
pub(crate) fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}
